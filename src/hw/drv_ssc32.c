/* Lynxmotion SSC-32 / SSC-32U driver: every write_targets is one command
 * group (all channels start and stop together), with the group time from
 * move_ns and each channel's speed limit as its S field. Channel units are
 * microseconds of pulse width. Read-back is QP, which reports the pulse the
 * board is putting out (10 us steps), not where the servo is, so the driver
 * does not claim TN_DEV_CAP_READ_POS. It does not use the digital/analog
 * inputs or the position-offset command. */
#define TN_LOG_TAG "drv.ssc32"
#include "hw/device.h"
#include "hw/ssc32_proto.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Query replies come "50 us to 5 ms after the CR" (ssc32.md section 2): the
 * board's turnaround, which every reply deadline adds. */
#define QUERY_DELAY_NS (5 * TN_NS_PER_MS)

typedef struct ssc32_priv {
  int speed[TN_SSC32_CHANNELS];         /* S field, us/s; 0 = none */
  int last_pw[TN_SSC32_CHANNELS];       /* last pulse sent; 0 = none yet */
  uint8_t pulses_on[TN_SSC32_CHANNELS]; /* the host's last word: a pulse */
  int poll_next;                        /* channel index polled next */
  int spaced;                           /* the guide's "#5 P1600" layout */
} ssc32_priv;

static const char *const options[] = {"spaced", NULL};

static int ssc32_open(tn_dev *d) {
  ssc32_priv *p = tn_dev_priv(d);
  long v;
  int rc = tn_dev_option_int(d, "spaced", 0, 1, 0, &v);
  if (rc < 0)
    return rc;
  p->spaced = (int)v;
  tn_dev_return_delay_set(d, QUERY_DELAY_NS);
  return 0;
}

static int pw_of(tn_dev *d, const tn_dev_channel *c, double rad) {
  long u;
  int r = tn_dev_channel_encode(c, rad, &u);
  if (r == 1)
    tn_dev_count_clamped(d);
  /* The calibration's limits come first; the board's 500..2500 us range is
   * a second fence for a rig file that asks for more. */
  if (u < TN_SSC32_PW_MIN)
    u = TN_SSC32_PW_MIN;
  if (u > TN_SSC32_PW_MAX)
    u = TN_SSC32_PW_MAX;
  return (int)u;
}

static int send_line(tn_dev *d, const char *line, int len) {
  if (len < 0)
    return tn_dev_fail(d, len, "ssc32: cannot format command");
  return tn_dev_xfer(d, (const uint8_t *)line, (size_t)len, NULL, 0);
}

static int time_ms_of(tn_ns move_ns) {
  if (move_ns <= 0)
    return 0;
  tn_ns ms = (move_ns + TN_NS_PER_MS / 2) / TN_NS_PER_MS;
  if (ms < 1)
    ms = 1;
  return ms > TN_SSC32_MAX_TIME_MS ? TN_SSC32_MAX_TIME_MS : (int)ms;
}

static int ssc32_write_targets(tn_dev *d, const int *ch,
                               const double *angle_rad, int n,
                               tn_ns move_ns) {
  ssc32_priv *p = tn_dev_priv(d);
  tn_ssc32_move m[TN_SSC32_CHANNELS];
  int k = 0;
  /* A group names each channel once; a channel listed twice keeps its last
   * target. */
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    int pw = pw_of(d, c, angle_rad[i]);
    int j = 0;
    while (j < k && m[j].ch != c->id)
      j++;
    if (j == k)
      k++;
    m[j] = (tn_ssc32_move){.ch = c->id, .pw_us = pw, .speed = p->speed[c->id]};
  }
  char line[TN_SSC32_MAX_LINE];
  int rc = send_line(d, line,
                     tn_ssc32_group(m, k, time_ms_of(move_ns), p->spaced, line,
                                    sizeof line));
  if (rc < 0)
    return rc;
  for (int i = 0; i < k; i++) {
    p->last_pw[m[i].ch] = m[i].pw_us;
    p->pulses_on[m[i].ch] = 1;
  }
  return 0;
}

static int ssc32_set_speed(tn_dev *d, int ch, double speed_rad_s) {
  ssc32_priv *p = tn_dev_priv(d);
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = lo; i < hi; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, i);
    double v = ceil(speed_rad_s * fabs(c->units_per_rad));
    int s = speed_rad_s == 0 ? 0
            : v < 1          ? 1
            : v > TN_SSC32_MAX_SPEED ? TN_SSC32_MAX_SPEED
                                     : (int)v;
    /* Kept and sent with every move: the SSC-32 has no stored speed. */
    p->speed[c->id] = s;
  }
  return 0;
}

static int ssc32_set_torque(tn_dev *d, int ch, int on) {
  ssc32_priv *p = tn_dev_priv(d);
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  tn_ssc32_move m[TN_SSC32_CHANNELS];
  int k = 0;
  for (int i = lo; i < hi; i++) {
    int id = tn_dev_channel_get(d, i)->id;
    int pw = on ? p->last_pw[id] : 0; /* P0: pulses off, servo limp */
    if (on && pw == 0)
      continue;
    int j = 0;
    while (j < k && m[j].ch != id)
      j++;
    if (j == k)
      k++;
    m[j] = (tn_ssc32_move){.ch = id, .pw_us = pw, .speed = 0};
  }
  if (k == 0)
    return 0;
  char line[TN_SSC32_MAX_LINE];
  int rc =
      send_line(d, line, tn_ssc32_group(m, k, 0, p->spaced, line, sizeof line));
  for (int i = 0; rc == 0 && i < k; i++)
    p->pulses_on[m[i].ch] = (uint8_t)(on != 0);
  return rc;
}

static int ssc32_read_positions(tn_dev *d, const int *ch, double *angle_rad,
                                int n) {
  int ids[256], pw[256];
  for (int i = 0; i < n; i++)
    ids[i] = tn_dev_channel_get(d, ch ? ch[i] : i)->id;
  char line[256 * 6];
  int len = tn_ssc32_query_pulse(ids, n, line, sizeof line);
  if (len < 0)
    return tn_dev_fail(d, len, "ssc32: cannot format QP");
  unsigned char rx[256];
  int rc = tn_dev_xfer(d, (const uint8_t *)line, (size_t)len, rx, (size_t)n);
  if (rc < 0)
    return rc;
  if ((rc = tn_ssc32_decode_pulses(rx, (size_t)n, n, pw)) < 0)
    return tn_dev_fail(d, rc, "ssc32: QP reply holds a pulse under 500 us");
  tn_dev_count_reply(d);
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    angle_rad[i] = pw[i] ? tn_dev_channel_decode(c, pw[i]) : (double)NAN;
  }
  return 0;
}

/* The health poll: QP of one channel (ch, or for ch < 0 the next one in
 * turn), 4 or 5 bytes out and 1 back. The board reports no errors, but the
 * pulse it is putting out tells whether it still holds: a channel the host
 * gave a pulse that reads 0 lost it, which after power-up (a brown-out
 * reset) is every channel. Q (moving) is not asked: out->moving stays -1,
 * and one command type per line is the board's rule. */
static int ssc32_read_status(tn_dev *d, int ch, tn_dev_status *out) {
  ssc32_priv *p = tn_dev_priv(d);
  int idx = ch >= 0 ? ch : p->poll_next++ % tn_dev_n_channels(d);
  if (p->poll_next >= tn_dev_n_channels(d))
    p->poll_next = 0;
  int id = tn_dev_channel_get(d, idx)->id;
  char line[16];
  unsigned char rx[1];
  int len = tn_ssc32_query_pulse(&id, 1, line, sizeof line);
  if (len < 0)
    return tn_dev_fail(d, len, "ssc32: cannot format QP");
  int rc = tn_dev_xfer(d, (const uint8_t *)line, (size_t)len, rx, 1);
  if (rc < 0)
    return rc;
  int pw;
  if ((rc = tn_ssc32_decode_pulses(rx, 1, 1, &pw)) < 0)
    return tn_dev_fail(d, rc, "ssc32: QP reply holds a pulse under 500 us");
  tn_dev_count_reply(d);
  tn_dev_status_add(d, idx, out, 0, pw != 0, p->pulses_on[id]);
  return 0;
}

static const char *ssc32_error_bit_name(int bit) {
  return bit == TN_DEV_FAULT_TORQUE_OFF_BIT
             ? "pulses off (the board reset: a brown-out?)"
             : NULL;
}

static int ssc32_ping(tn_dev *d, int id, tn_dev_info *out) {
  if (id > 0)
    return tn_dev_fail(d, TN_EINVAL, "ssc32: the board has no device IDs");
  char line[8];
  int len = tn_ssc32_version(line, sizeof line);
  int rc = tn_link_flush(tn_dev_link(d)); /* a late reply is not ours */
  if (rc < 0)
    return rc;
  rc = tn_dev_xfer(d, (const uint8_t *)line, (size_t)len, NULL, 0);
  if (rc < 0)
    return rc;
  unsigned char rx[TN_SSC32_VERSION_MAX + 2];
  /* The version string has no length field: it ends where the bytes stop. */
  int n = tn_dev_read_reply(d, rx, sizeof rx);
  if (n < 0)
    return n;
  char ver[TN_SSC32_VERSION_MAX + 1];
  if ((rc = tn_ssc32_decode_version(rx, (size_t)n, ver, sizeof ver)) < 0)
    return tn_dev_fail(d, rc, "ssc32: VER reply of %d bytes is not a version",
                       n);
  tn_dev_count_reply(d);
  out->id = 0;
  snprintf(out->firmware, sizeof out->firmware, "%s", ver);
  snprintf(out->model, sizeof out->model, "%s",
           strstr(ver, "USB") ? "SSC-32U" : "SSC-32");
  return 0;
}

/* STOP holds each servo where it is now, the nearest the SSC-32 has to a
 * safe stop (it has no stored home positions). */
static int ssc32_go_home(tn_dev *d) {
  char line[16 * TN_SSC32_CHANNELS];
  size_t k = 0;
  for (int i = 0; i < tn_dev_n_channels(d); i++) {
    int len = tn_ssc32_stop(tn_dev_channel_get(d, i)->id, line + k,
                            sizeof line - k);
    if (len < 0)
      return tn_dev_fail(d, len, "ssc32: cannot format STOP");
    k += (size_t)len;
  }
  return tn_dev_xfer(d, (const uint8_t *)line, k, NULL, 0);
}

static int ssc32_wire(const tn_dev *d, int n, unsigned flags,
                      tn_dev_wire *out) {
  const ssc32_priv *p = tn_dev_priv_const(d);
  if (n < 1 || n > TN_SSC32_CHANNELS)
    return TN_EINVAL;
  if (flags & TN_DEV_WIRE_STATUS) {
    /* "QP<ch>\r": 4 bytes for channels 0..9, 5 above; one byte back. */
    int widest = 0;
    for (int i = 0; i < tn_dev_n_channels(d); i++)
      if (tn_dev_channel_get(d, i)->id > widest)
        widest = tn_dev_channel_get(d, i)->id;
    out->tx_bytes = widest > 9 ? 5 : 4;
    out->rx_bytes = 1;
    out->frames = 1;
    out->replies = 1;
    return 0;
  }
  /* Pulses of four digits and a two-digit group time (the T of a 10..99 ms
   * streaming period), with the speed fields set now. */
  tn_ssc32_move m[TN_SSC32_CHANNELS];
  int ids[TN_SSC32_CHANNELS];
  int n_ch = tn_dev_n_channels(d);
  for (int i = 0; i < n; i++) {
    ids[i] = n <= n_ch ? tn_dev_channel_get(d, i)->id : i;
    m[i] = (tn_ssc32_move){.ch = ids[i], .pw_us = 1500,
                           .speed = p->speed[ids[i]]};
  }
  char line[TN_SSC32_MAX_LINE];
  int len = tn_ssc32_group(m, n, 20, p->spaced, line, sizeof line);
  if (len < 0)
    return len;
  out->tx_bytes = (size_t)len;
  out->frames = 1;
  if (flags & TN_DEV_WIRE_READBACK) {
    char q[TN_SSC32_CHANNELS * 6];
    int ql = tn_ssc32_query_pulse(ids, n, q, sizeof q);
    if (ql < 0)
      return ql;
    out->tx_bytes += (size_t)ql;
    out->rx_bytes = (size_t)n;
    out->frames++;
    out->replies = 1;
  }
  return 0;
}

const tn_dev_ops tn_drv_ssc32 = {
    .name = "ssc32",
    .description = "Lynxmotion SSC-32 / SSC-32U (ASCII command groups)",
    /* ASCII replies without a checksum: a pulse of 0 read once may be a
     * damaged byte. */
    .caps = TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_SPEED | TN_DEV_CAP_BATCH |
            TN_DEV_CAP_MOVE_TIME | TN_DEV_CAP_PING | TN_DEV_CAP_UNCHECKED,
    .priv_size = sizeof(ssc32_priv),
    .max_id = TN_SSC32_CHANNELS - 1,
    .max_batch = TN_SSC32_CHANNELS,
    .max_frame = TN_SSC32_MAX_LINE,
    /* The factory rate; boards moved to 115200 with the button say so in
     * the URI (?baud=115200), which streaming more than a few servos
     * needs. */
    .line_default = {.baud = 9600, .data_bits = 8, .stop_bits = 1,
                     .parity = TN_PARITY_NONE},
    /* The margin beyond wire time and the 5 ms query turnaround (device.c
     * says why 3). */
    .timeout_ms = 3,
    .options = options,
    .open = ssc32_open,
    .close = NULL,
    .set_torque = ssc32_set_torque,
    .write_targets = ssc32_write_targets,
    .set_speed = ssc32_set_speed,
    .set_accel = NULL,
    .read_positions = ssc32_read_positions,
    .read_status = ssc32_read_status,
    .error_bit_name = ssc32_error_bit_name,
    .fault_mask = TN_DEV_FAULT_TORQUE_OFF,
    .ping = ssc32_ping,
    .arm_watchdog = NULL,
    .go_home = ssc32_go_home,
    .wire = ssc32_wire,
};
