/* Pololu Maestro driver (Micro Maestro 6, Mini Maestro 12/18/24): over a
 * serial link (the Command Port /dev/ttyACM0, the TTL port, or a TCP bridge)
 * in Compact, Pololu (device number) or Mini SSC framing with optional CRC-7,
 * or over the native USB interface (usb:1ffb:00XX) with vendor control
 * requests. Byte layouts are in maestro_proto.c; this file decides which
 * frames to send. It does not change the Maestro's stored settings except
 * the serial timeout, and only when arm_watchdog is asked over USB.
 *
 * Options: protocol (compact|pololu|minissc), device (0..127, factory 12),
 * crc (0|1), model (micro6|mini12|mini18|mini24: Set Multiple Targets and
 * Get Moving State are Mini-only, so without a Mini model every target goes
 * out as its own Set Target), minissc_offset, neutral_us, range_us (the
 * Mini SSC 8-bit mapping). */
#define TN_LOG_TAG "drv.maestro"
#include "hw/device.h"
#include "hw/maestro_proto.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_IDS TN_MAESTRO_MAX_CHANNELS
/* Largest Set Target frame: Pololu + CRC. */
#define TARGET_FRAME 7
#define TX_CAP (256 * TARGET_FRAME)

typedef struct maestro_priv {
  tn_maestro_framing f;
  int usb;
  int micro;    /* Micro Maestro: Micro's USB variables layout */
  int mini;     /* Mini Maestro known: batch and moving state allowed */
  int n_servos; /* outputs of the model; MAX_IDS when unknown */
  const char *model;
  int minissc_offset;
  double neutral_us, range_us;
  int last_target[MAX_IDS]; /* qus, -1 before the first write */
  uint8_t pulses_on[MAX_IDS]; /* by id: the host's last word was a target */
  int poll_next;              /* channel index read_status(-1) polls next */
} maestro_priv;

static const char *const options[] = {"protocol", "device",     "crc",
                                      "model",    "minissc_offset",
                                      "neutral_us", "range_us",   NULL};

static int option_double(tn_dev *d, const char *key, double lo, double hi,
                         double def, double *out) {
  const char *v = tn_hw_config_option(tn_dev_config(d), key);
  if (!v) {
    *out = def;
    return 0;
  }
  char *end;
  double x = strtod(v, &end);
  if (end == v || *end || !(x >= lo && x <= hi))
    return tn_dev_fail(d, TN_EINVAL, "option %s: '%s' is not a number in "
                       "%g..%g", key, v, lo, hi);
  *out = x;
  return 0;
}

static const struct {
  const char *name, *model;
  int servos;
  int mini;
  uint16_t pid;
} models[] = {
    {"micro6", "Micro Maestro 6", 6, 0, TN_MAESTRO_PID_MICRO6},
    {"mini12", "Mini Maestro 12", 12, 1, TN_MAESTRO_PID_MINI12},
    {"mini18", "Mini Maestro 18", 18, 1, TN_MAESTRO_PID_MINI18},
    {"mini24", "Mini Maestro 24", 24, 1, TN_MAESTRO_PID_MINI24},
};

static void set_model(maestro_priv *p, int i) {
  p->model = models[i].model;
  p->n_servos = models[i].servos;
  p->mini = models[i].mini;
  p->micro = !models[i].mini;
}

static int maestro_open(tn_dev *d) {
  maestro_priv *p = tn_dev_priv(d);
  const tn_hw_device_config *cfg = tn_dev_config(d);
  const tn_link *link = tn_dev_link_const(d);
  p->model = "Pololu Maestro";
  p->n_servos = MAX_IDS;
  for (int i = 0; i < MAX_IDS; i++)
    p->last_target[i] = -1;
  p->usb = (tn_link_get_ops(link)->caps & TN_LINK_CAP_CONTROL) != 0;
  if (p->usb) {
    tn_link_uri u;
    unsigned vid = 0, pid = 0;
    if (tn_link_uri_parse(tn_link_uri_text(link), &u) == 0 &&
        sscanf(u.target, "%x:%x", &vid, &pid) == 2)
      for (int i = 0; i < 4; i++)
        if (models[i].pid == pid)
          set_model(p, i);
  }
  const char *v = tn_hw_config_option(cfg, "model");
  if (v) {
    int found = -1;
    for (int i = 0; i < 4; i++)
      if (!strcmp(v, models[i].name))
        found = i;
    if (found < 0)
      return tn_dev_fail(d, TN_EINVAL, "option model: '%s' (expected micro6, "
                         "mini12, mini18 or mini24)", v);
    set_model(p, found);
  }
  v = tn_hw_config_option(cfg, "protocol");
  p->f.protocol = TN_MAESTRO_COMPACT;
  if (v && !strcmp(v, "pololu"))
    p->f.protocol = TN_MAESTRO_POLOLU;
  else if (v && !strcmp(v, "minissc"))
    p->f.protocol = TN_MAESTRO_MINISSC;
  else if (v && strcmp(v, "compact"))
    return tn_dev_fail(d, TN_EINVAL, "option protocol: '%s' (expected "
                       "compact, pololu or minissc)", v);
  long x;
  int rc;
  if ((rc = tn_dev_option_int(d, "device", 0, 127, 12, &x)) < 0)
    return rc;
  p->f.device = (int)x;
  if ((rc = tn_dev_option_int(d, "crc", 0, 1, 0, &x)) < 0)
    return rc;
  p->f.crc = (int)x;
  if ((rc = tn_dev_option_int(d, "minissc_offset", 0, 254, 0, &x)) < 0)
    return rc;
  p->minissc_offset = (int)x;
  if ((rc = option_double(d, "neutral_us", 500, 2500, 1500, &p->neutral_us)) <
          0 ||
      (rc = option_double(d, "range_us", 1, 2000, 476.25, &p->range_us)) < 0)
    return rc;
  for (int i = 0; i < tn_dev_n_channels(d); i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, i);
    if (c->id >= p->n_servos)
      return tn_dev_fail(d, TN_EINVAL, "channel %d: id %d, but a %s has "
                         "channels 0..%d", i, c->id, p->model,
                         p->n_servos - 1);
    if (p->f.protocol == TN_MAESTRO_MINISSC &&
        c->id + p->minissc_offset > 254)
      return tn_dev_fail(d, TN_EINVAL, "channel %d: id %d + minissc_offset "
                         "%d is above 254", i, c->id, p->minissc_offset);
  }
  /* Mini SSC framing is for write-only wiring (an SSC-era host with no
   * return line): the presence check cannot expect an answer, so no PING
   * capability. The other commands still go in Compact form. */
  /* Get Position is the pulse the board puts out (after its own speed and
   * acceleration limits), not where the shaft is. Serial replies carry no
   * CRC (the optional CRC-7 covers commands only); USB transfers do. */
  unsigned caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS |
                  TN_DEV_CAP_SPEED | TN_DEV_CAP_ACCEL |
                  TN_DEV_CAP_READ_IS_OUTPUT;
  if (!p->usb)
    caps |= TN_DEV_CAP_UNCHECKED;
  if (p->f.protocol != TN_MAESTRO_MINISSC)
    caps |= TN_DEV_CAP_PING;
  if (p->usb)
    caps |= TN_DEV_CAP_WATCHDOG;
  else if (p->mini && p->f.protocol != TN_MAESTRO_MINISSC)
    caps |= TN_DEV_CAP_BATCH;
  tn_dev_caps_set(d, caps);
  return 0;
}

/* Frames for targets[i] on ids[i], concatenated into buf; Set Multiple
 * Targets for each run of consecutive ids when batching. Returns the byte
 * count; *frames gets the frame count. */
static int build_targets(const maestro_priv *p, int batch, const int *ids,
                         const int *qus, int n, uint8_t *buf, size_t cap,
                         int *frames) {
  size_t k = 0;
  int nf = 0, rc;
  if (batch) {
    int want[MAX_IDS];
    for (int i = 0; i < MAX_IDS; i++)
      want[i] = -1;
    for (int i = 0; i < n; i++)
      want[ids[i]] = qus[i]; /* a repeated id: the last one wins */
    for (int i = 0; i < MAX_IDS;) {
      if (want[i] < 0) {
        i++;
        continue;
      }
      uint16_t run[MAX_IDS];
      int first = i, cnt = 0;
      while (i < MAX_IDS && want[i] >= 0)
        run[cnt++] = (uint16_t)want[i++];
      rc = cnt == 1 ? tn_maestro_set_target(&p->f, first, run[0], buf + k,
                                            cap - k)
                    : tn_maestro_set_multiple(&p->f, first, run, cnt, buf + k,
                                              cap - k);
      if (rc < 0)
        return rc;
      k += (size_t)rc;
      nf++;
    }
  } else {
    for (int i = 0; i < n; i++) {
      if (p->f.protocol == TN_MAESTRO_MINISSC)
        rc = tn_maestro_minissc(
            ids[i] + p->minissc_offset,
            tn_maestro_minissc_target8(qus[i], p->neutral_us, p->range_us),
            buf + k, cap - k);
      else
        rc = tn_maestro_set_target(&p->f, ids[i], qus[i], buf + k, cap - k);
      if (rc < 0)
        return rc;
      k += (size_t)rc;
      nf++;
    }
  }
  *frames = nf;
  return (int)k;
}

static int usb_ctl(tn_dev *d, const tn_link_setup *s, uint8_t *data) {
  /* A control transfer has no byte time: the margin (and the cap). */
  int rc =
      tn_link_control(tn_dev_link(d), s, data, tn_dev_reply_deadline(d, 0, 0));
  if (rc < 0)
    return tn_dev_fail(d, rc, "%s", tn_link_last_err(tn_dev_link(d))->msg);
  tn_dev_count_frame(d);
  return rc;
}

static int send_frames(tn_dev *d, const uint8_t *buf, size_t len, int frames) {
  int rc = tn_dev_xfer(d, buf, len, NULL, 0);
  for (int i = 1; rc == 0 && i < frames; i++)
    tn_dev_count_frame(d); /* xfer counted one write; it carried several */
  return rc;
}

static int maestro_write_targets(tn_dev *d, const int *ch,
                                 const double *angle_rad, int n,
                                 tn_ns move_ns) {
  maestro_priv *p = tn_dev_priv(d);
  int ids[256], qus[256];
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    long u;
    int r = tn_dev_channel_encode(c, angle_rad[i], &u);
    if (r < 0)
      return r;
    if (r == 1)
      tn_dev_count_clamped(d);
    /* The calibration may allow more than the 14-bit field (a rig with
     * max: 20000); the protocol cannot, and 0 would mean "off". */
    if (u < 1)
      u = 1;
    if (u > TN_MAESTRO_MAX_VALUE)
      u = TN_MAESTRO_MAX_VALUE;
    ids[i] = c->id;
    qus[i] = (int)u;
  }
  int rc = 0;
  if (p->usb) {
    for (int i = 0; i < n && rc >= 0; i++) {
      tn_link_setup s;
      tn_maestro_usb_set_target(ids[i], qus[i], &s);
      rc = usb_ctl(d, &s, NULL);
    }
  } else {
    uint8_t buf[TX_CAP];
    int frames = 0;
    int len = build_targets(p, (tn_dev_caps(d) & TN_DEV_CAP_BATCH) != 0, ids,
                            qus, n, buf, sizeof buf, &frames);
    if (len < 0)
      return tn_dev_fail(d, len, "maestro: cannot frame targets");
    rc = send_frames(d, buf, (size_t)len, frames);
  }
  if (rc < 0)
    return rc;
  for (int i = 0; i < n; i++) {
    p->last_target[ids[i]] = qus[i];
    p->pulses_on[ids[i]] = 1;
  }
  return 0;
}

/* Send one 3-data-byte command (speed/accel/target) to channel index ch or
 * to every channel when ch < 0. */
typedef int (*frame_fn)(const tn_maestro_framing *f, int ch, int v,
                        uint8_t *out, size_t cap);
typedef int (*setup_fn)(int ch, int v, tn_link_setup *out);

static int per_channel(tn_dev *d, int ch, int value, frame_fn ff,
                       setup_fn sf) {
  maestro_priv *p = tn_dev_priv(d);
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  uint8_t buf[TX_CAP];
  size_t k = 0;
  /* Mini SSC framing has no speed/accel/off: those go as Compact. */
  tn_maestro_framing f = p->f;
  if (f.protocol == TN_MAESTRO_MINISSC)
    f.protocol = TN_MAESTRO_COMPACT;
  for (int i = lo; i < hi; i++) {
    int id = tn_dev_channel_get(d, i)->id;
    if (p->usb) {
      tn_link_setup s;
      if (sf(id, value, &s) < 0)
        return TN_EINVAL;
      int rc = usb_ctl(d, &s, NULL);
      if (rc < 0)
        return rc;
      continue;
    }
    int rc = ff(&f, id, value, buf + k, sizeof buf - k);
    if (rc < 0)
      return tn_dev_fail(d, rc, "maestro: cannot frame command");
    k += (size_t)rc;
  }
  return p->usb ? 0 : send_frames(d, buf, k, hi - lo);
}

/* rad/s -> (0.25 us)/(10 ms): units per second times 0.01 s. */
static int speed_units(const tn_dev_channel *c, double speed_rad_s) {
  if (speed_rad_s == 0)
    return 0;
  double v = ceil(speed_rad_s * fabs(c->units_per_rad) * 0.01);
  if (v < 1)
    return 1;
  return v > TN_MAESTRO_MAX_VALUE ? TN_MAESTRO_MAX_VALUE : (int)v;
}

/* rad/s^2 -> (0.25 us)/(10 ms)/(80 ms): units per s^2 times 0.01 * 0.08. */
static int accel_units(const tn_dev_channel *c, double accel_rad_s2) {
  if (accel_rad_s2 == 0)
    return 0;
  double v = ceil(accel_rad_s2 * fabs(c->units_per_rad) * 0.0008);
  if (v < 1)
    return 1;
  return v > TN_MAESTRO_MAX_ACCEL ? TN_MAESTRO_MAX_ACCEL : (int)v;
}

static int maestro_set_speed(tn_dev *d, int ch, double speed_rad_s) {
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = lo; i < hi; i++) {
    int rc = per_channel(d, i, speed_units(tn_dev_channel_get(d, i),
                                           speed_rad_s),
                         tn_maestro_set_speed, tn_maestro_usb_set_speed);
    if (rc < 0)
      return rc;
  }
  return 0;
}

static int maestro_set_accel(tn_dev *d, int ch, double accel_rad_s2) {
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = lo; i < hi; i++) {
    int rc = per_channel(d, i, accel_units(tn_dev_channel_get(d, i),
                                           accel_rad_s2),
                         tn_maestro_set_accel, tn_maestro_usb_set_accel);
    if (rc < 0)
      return rc;
  }
  return 0;
}

/* Torque off is "target 0": the Maestro stops sending pulses and the servo
 * goes limp. That 0 is a command, not a position, so it is not subject to
 * the channel limits. Torque on restores the last target we sent. */
static int off_frame(const tn_maestro_framing *f, int ch, int v, uint8_t *out,
                     size_t cap) {
  return tn_maestro_set_target(f, ch, v, out, cap);
}

static void pulses_mark(tn_dev *d, int ch, int on) {
  maestro_priv *p = tn_dev_priv(d);
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = lo; i < hi; i++)
    p->pulses_on[tn_dev_channel_get(d, i)->id] = (uint8_t)(on != 0);
}

static int maestro_set_torque(tn_dev *d, int ch, int on) {
  maestro_priv *p = tn_dev_priv(d);
  if (!on) {
    int rc = per_channel(d, ch, 0, off_frame, tn_maestro_usb_set_target);
    if (rc == 0)
      pulses_mark(d, ch, 0);
    return rc;
  }
  int lo = ch < 0 ? 0 : ch, hi = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = lo; i < hi; i++) {
    int id = tn_dev_channel_get(d, i)->id;
    int t = p->last_target[id];
    if (t < 0)
      continue; /* pulses start with the first write_targets */
    int rc = per_channel(d, i, t, off_frame, tn_maestro_usb_set_target);
    if (rc < 0)
      return rc;
    p->pulses_on[id] = 1;
  }
  return 0;
}

static int usb_variables(tn_dev *d, uint8_t *buf, size_t cap, int *n) {
  maestro_priv *p = tn_dev_priv(d);
  tn_link_setup s;
  tn_maestro_usb_get_variables(p->micro, &s);
  if (s.length > cap)
    return TN_ELIMIT;
  int rc = usb_ctl(d, &s, buf);
  if (rc < 0)
    return rc;
  *n = rc;
  tn_dev_count_reply(d);
  return 0;
}

static int maestro_read_positions(tn_dev *d, const int *ch, double *angle_rad,
                                  int n) {
  maestro_priv *p = tn_dev_priv(d);
  if (p->usb) {
    uint8_t buf[TN_MAESTRO_MICRO_HEADER + MAX_IDS * TN_MAESTRO_SERVO_RECORD];
    int got = 0, rc;
    if (p->micro) {
      if ((rc = usb_variables(d, buf, sizeof buf, &got)) < 0)
        return rc;
    } else {
      tn_link_setup s;
      tn_maestro_usb_get_servo_settings(p->n_servos, &s);
      if ((rc = usb_ctl(d, &s, buf)) < 0)
        return rc;
      got = rc;
      tn_dev_count_reply(d);
    }
    for (int i = 0; i < n; i++) {
      const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
      tn_maestro_servo sv;
      if ((rc = tn_maestro_usb_decode_servo(buf, (size_t)got, p->micro, c->id,
                                            &sv)) < 0)
        return tn_dev_fail(d, rc, "maestro: servo status of %d bytes lacks "
                           "channel %d", got, c->id);
      angle_rad[i] = sv.position_qus ? tn_dev_channel_decode(c,
                                                             sv.position_qus)
                                     : (double)NAN;
    }
    return 0;
  }
  tn_maestro_framing f = p->f;
  if (f.protocol == TN_MAESTRO_MINISSC)
    f.protocol = TN_MAESTRO_COMPACT;
  uint8_t tx[256 * 5], rx[512];
  size_t k = 0;
  /* All requests in one write, then all replies: the Maestro answers each
   * in order, and one turnaround is cheaper than n. */
  for (int i = 0; i < n; i++) {
    int rc = tn_maestro_get_position(&f, tn_dev_channel_get(d, ch ? ch[i] : i)
                                             ->id,
                                     tx + k, sizeof tx - k);
    if (rc < 0)
      return tn_dev_fail(d, rc, "maestro: cannot frame Get Position");
    k += (size_t)rc;
  }
  int rc = tn_dev_xfer(d, tx, k, rx, 2 * (size_t)n);
  if (rc < 0)
    return rc;
  for (int i = 1; i < n; i++)
    tn_dev_count_frame(d);
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    uint16_t pos;
    if ((rc = tn_maestro_decode_position(rx + 2 * i, 2, &pos)) < 0)
      return tn_dev_fail(d, rc, "maestro: channel %d reported position %u, "
                         "above the 14-bit range", c->id,
                         (unsigned)(rx[2 * i] | rx[2 * i + 1] << 8));
    tn_dev_count_reply(d);
    angle_rad[i] = pos ? tn_dev_channel_decode(c, pos) : (double)NAN;
  }
  return 0;
}

static int serial_errors(tn_dev *d, const tn_maestro_framing *f,
                         uint16_t *bits) {
  uint8_t tx[8], rx[2];
  int len = tn_maestro_get_errors(f, tx, sizeof tx);
  if (len < 0)
    return tn_dev_fail(d, len, "maestro: cannot frame Get Errors");
  int rc = tn_dev_xfer(d, tx, (size_t)len, rx, 2);
  if (rc < 0)
    return rc;
  if ((rc = tn_maestro_decode_errors(rx, 2, bits)) < 0)
    return tn_dev_fail(d, rc, "maestro: error register 0x%02x%02x has bits "
                       "no Maestro sets", rx[1], rx[0]);
  tn_dev_count_reply(d);
  return 0;
}

/* Torque from a polled position: 0 is "no pulses". A channel the host
 * gave a target that reads 0 lost its pulses behind the host's back: the
 * Maestro reset (a brown-out: servos are off at start-up) or a serial
 * error sent it home to "off". */
static void torque_from(tn_dev *d, int idx, uint16_t pos_qus,
                        tn_dev_status *out) {
  maestro_priv *p = tn_dev_priv(d);
  out->torque = pos_qus != 0;
  if (p->pulses_on[tn_dev_channel_get(d, idx)->id] && pos_qus == 0)
    out->error_bits |= TN_DEV_FAULT_TORQUE_OFF;
}

/* The health poll, one request and one reply: Get Errors (which also
 * clears them), Get Position of one channel (ch, or for ch < 0 the next
 * channel in turn, so every channel is seen over n polls) and, on a Mini,
 * Get Moving State, sent as one write and answered in order: 4 bytes out
 * and 5 back in Compact form. Over USB, GET_VARIABLES: the Micro's holds
 * the servo records too; the Mini's header has none, so torque stays -1
 * there. Every error bit is a fault: any of them sends the servos home. */
static int maestro_read_status(tn_dev *d, int ch, tn_dev_status *out) {
  maestro_priv *p = tn_dev_priv(d);
  uint16_t bits = 0;
  int rc;
  int idx = ch >= 0 ? ch : p->poll_next++ % tn_dev_n_channels(d);
  if (p->poll_next >= tn_dev_n_channels(d))
    p->poll_next = 0;
  int id = tn_dev_channel_get(d, idx)->id;
  if (p->usb) {
    uint8_t buf[TN_MAESTRO_MICRO_HEADER + MAX_IDS * TN_MAESTRO_SERVO_RECORD];
    int got = 0;
    if ((rc = usb_variables(d, buf, sizeof buf, &got)) < 0)
      return rc;
    if ((rc = tn_maestro_usb_decode_errors(buf, (size_t)got, p->micro,
                                           &bits)) < 0)
      return tn_dev_fail(d, rc, "maestro: variables reply of %d bytes", got);
    out->error_bits = bits;
    tn_maestro_servo sv;
    if (p->micro &&
        tn_maestro_usb_decode_servo(buf, (size_t)got, 1, id, &sv) == 0) {
      out->moving = sv.position_qus != sv.target_qus;
      torque_from(d, idx, sv.position_qus, out);
    }
    if (out->error_bits)
      tn_dev_report_error_bits(d, ch < 0 ? -1 : idx, out->error_bits);
    return 0;
  }
  tn_maestro_framing f = p->f;
  if (f.protocol == TN_MAESTRO_MINISSC)
    f.protocol = TN_MAESTRO_COMPACT;
  uint8_t tx[24], rx[5];
  size_t k = 0;
  int len = tn_maestro_get_errors(&f, tx, sizeof tx);
  if (len > 0) {
    k += (size_t)len;
    len = tn_maestro_get_position(&f, id, tx + k, sizeof tx - k);
  }
  if (len > 0 && p->mini) {
    k += (size_t)len;
    len = tn_maestro_get_moving(&f, tx + k, sizeof tx - k);
    if (len > 0)
      k += (size_t)len;
  } else if (len > 0) {
    k += (size_t)len;
  }
  if (len < 0)
    return tn_dev_fail(d, len, "maestro: cannot frame the status poll");
  size_t want = p->mini ? 5 : 4;
  if ((rc = tn_dev_xfer(d, tx, k, rx, want)) < 0)
    return rc;
  tn_dev_count_frame(d); /* xfer counted one; the write held 2 or 3 */
  if (p->mini)
    tn_dev_count_frame(d);
  if ((rc = tn_maestro_decode_errors(rx, 2, &bits)) < 0)
    return tn_dev_fail(d, rc,
                       "maestro: error register 0x%02x%02x has bits "
                       "no Maestro sets",
                       rx[1], rx[0]);
  uint16_t pos;
  if ((rc = tn_maestro_decode_position(rx + 2, 2, &pos)) < 0)
    return tn_dev_fail(d, rc,
                       "maestro: channel %d reported position %u, "
                       "above the 14-bit range",
                       id, (unsigned)(rx[2] | rx[3] << 8));
  int moving = -1;
  if (p->mini && (rc = tn_maestro_decode_moving(rx + 4, 1, &moving)) < 0)
    return tn_dev_fail(d, rc, "maestro: moving state 0x%02x", rx[4]);
  tn_dev_count_reply(d);
  tn_dev_count_reply(d);
  if (p->mini)
    tn_dev_count_reply(d);
  out->error_bits = bits;
  out->moving = moving;
  torque_from(d, idx, pos, out);
  /* The error register is the controller's; torque off is the channel's. */
  if (bits)
    tn_dev_report_error_bits(d, -1, bits);
  if (out->error_bits & TN_DEV_FAULT_TORQUE_OFF)
    tn_dev_report_error_bits(d, idx, TN_DEV_FAULT_TORQUE_OFF);
  return 0;
}

static int maestro_ping(tn_dev *d, int id, tn_dev_info *out) {
  maestro_priv *p = tn_dev_priv(d);
  int rc;
  snprintf(out->model, sizeof out->model, "%s", p->model);
  out->firmware[0] = '\0';
  if (p->usb) {
    uint8_t buf[TN_MAESTRO_MICRO_HEADER + MAX_IDS * TN_MAESTRO_SERVO_RECORD];
    int got = 0;
    return usb_variables(d, buf, sizeof buf, &got);
  }
  /* Get Errors is the one command every Maestro answers; with the Pololu
   * protocol the id picks a device number on a daisy chain, which is how
   * `tendon hw ping --ids` finds them. */
  tn_maestro_framing f = p->f;
  if (f.protocol == TN_MAESTRO_MINISSC)
    f.protocol = TN_MAESTRO_COMPACT;
  if (f.protocol == TN_MAESTRO_POLOLU && id >= 0) {
    if (id > 127)
      return tn_dev_fail(d, TN_EINVAL, "maestro: device numbers are 0..127");
    f.device = id;
  } else if (id > 0) {
    return tn_dev_fail(d, TN_EINVAL, "maestro: device numbers need "
                       "protocol: pololu");
  }
  out->id = f.protocol == TN_MAESTRO_POLOLU ? f.device : 0;
  uint16_t bits;
  if ((rc = serial_errors(d, &f, &bits)) < 0)
    return rc;
  tn_dev_set_error_bits(d, bits);
  return 0;
}

static int maestro_go_home(tn_dev *d) {
  maestro_priv *p = tn_dev_priv(d);
  if (p->usb)
    return tn_dev_fail(d, TN_ENOTSUP, "maestro: Go Home is a serial command; "
                       "the USB interface has none");
  tn_maestro_framing f = p->f;
  if (f.protocol == TN_MAESTRO_MINISSC)
    f.protocol = TN_MAESTRO_COMPACT;
  uint8_t tx[8];
  int len = tn_maestro_go_home(&f, tx, sizeof tx);
  if (len < 0)
    return tn_dev_fail(d, len, "maestro: cannot frame Go Home");
  int rc = tn_dev_xfer(d, tx, (size_t)len, NULL, 0);
  /* Home may be "off" per channel (a stored setting): from here a channel
   * reading 0 is no surprise. */
  if (rc == 0)
    memset(p->pulses_on, 0, sizeof p->pulses_on);
  return rc;
}

/* The serial timeout is a stored setting: the Maestro only takes it through
 * SET_PARAMETER on the USB interface, and applies it on REINITIALIZE. Over
 * a serial link it must be set once in Maestro Control Center. */
static int maestro_arm_watchdog(tn_dev *d, tn_ns timeout_ns) {
  maestro_priv *p = tn_dev_priv(d);
  if (!p->usb)
    return tn_dev_fail(d, TN_ENOTSUP, "maestro: the serial timeout can only "
                       "be set over usb: (or in Maestro Control Center)");
  tn_ns units = (timeout_ns + 10 * TN_NS_PER_MS - 1) / (10 * TN_NS_PER_MS);
  if (units > 65535)
    return tn_dev_fail(d, TN_ERANGE, "maestro: serial timeout above 655 s");
  tn_link_setup s;
  tn_maestro_usb_set_parameter(TN_MAESTRO_PARAM_SERIAL_TIMEOUT, 2, (int)units,
                               &s);
  int rc = usb_ctl(d, &s, NULL);
  if (rc < 0)
    return rc;
  tn_maestro_usb_reinitialize(&s);
  rc = usb_ctl(d, &s, NULL);
  return rc < 0 ? rc : 0;
}

static const char *maestro_error_bit_name(int bit) {
  if (bit == TN_DEV_FAULT_TORQUE_OFF_BIT)
    return "pulses off (reset, brown-out, or sent home)";
  return tn_maestro_error_name(bit);
}

static int maestro_wire(const tn_dev *d, int n, unsigned flags,
                        tn_dev_wire *out) {
  const maestro_priv *p = tn_dev_priv_const(d);
  if (n < 1 || n > 256)
    return TN_EINVAL;
  if (flags & TN_DEV_WIRE_STATUS) {
    if (p->usb) {
      out->tx_bytes = 8; /* the setup packet */
      out->rx_bytes =
          p->micro ? TN_MAESTRO_MICRO_HEADER + 6 * TN_MAESTRO_SERVO_RECORD
                   : TN_MAESTRO_MINI_HEADER;
      out->frames = 1;
      out->replies = 1;
      return 0;
    }
    /* Get Errors, Get Position, (Mini) Get Moving State in one write. */
    int pololu = p->f.protocol == TN_MAESTRO_POLOLU, crc = p->f.crc;
    int per = pololu ? 3 : 1;
    out->tx_bytes =
        (size_t)((per + crc) + (per + 1 + crc) + (p->mini ? per + crc : 0));
    out->rx_bytes = p->mini ? 5 : 4;
    out->frames = p->mini ? 3 : 2;
    out->replies = 1;
    return 0;
  }
  int ids[256], qus[256];
  int n_ch = tn_dev_n_channels(d);
  for (int i = 0; i < n; i++) {
    /* The real ids when the table has n channels, else as if 0..n-1. */
    ids[i] = n <= n_ch ? tn_dev_channel_get(d, i)->id : i % MAX_IDS;
    qus[i] = 6000;
  }
  if (p->usb) {
    out->tx_bytes = 8 * (size_t)n;
    out->frames = n;
    if (flags & TN_DEV_WIRE_READBACK) {
      out->tx_bytes += 8;
      out->rx_bytes = p->micro ? TN_MAESTRO_MICRO_HEADER +
                                     6 * TN_MAESTRO_SERVO_RECORD
                               : (size_t)p->n_servos * TN_MAESTRO_SERVO_RECORD;
      out->frames++;
      out->replies = 1;
    }
    return 0;
  }
  uint8_t buf[TX_CAP];
  int frames = 0;
  int len = build_targets(p, (tn_dev_caps(d) & TN_DEV_CAP_BATCH) != 0, ids,
                          qus, n, buf, sizeof buf, &frames);
  if (len < 0)
    return len;
  out->tx_bytes = (size_t)len;
  out->frames = frames;
  if (flags & TN_DEV_WIRE_READBACK) {
    int per = (p->f.protocol == TN_MAESTRO_POLOLU ? 4 : 2) + (p->f.crc ? 1 : 0);
    out->tx_bytes += (size_t)(per * n);
    out->rx_bytes += 2 * (size_t)n;
    out->frames += n;
    out->replies += n;
  }
  return 0;
}

const tn_dev_ops tn_drv_maestro = {
    .name = "maestro",
    .description = "Pololu Maestro servo controller (serial Compact/Pololu/"
                   "Mini SSC, CRC-7; native USB)",
    .caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_SPEED |
            TN_DEV_CAP_ACCEL | TN_DEV_CAP_BATCH | TN_DEV_CAP_WATCHDOG |
            TN_DEV_CAP_PING | TN_DEV_CAP_UNCHECKED |
            TN_DEV_CAP_READ_IS_OUTPUT,
    .priv_size = sizeof(maestro_priv),
    .max_id = TN_MAESTRO_MAX_CHANNELS - 1,
    .max_batch = TN_MAESTRO_MAX_CHANNELS,
    .max_frame = TN_MAESTRO_MAX_FRAME,
    /* The Command Port ignores the baud; the TTL port's factory mode
     * detects it, and 115200 is the fastest common rate under its 200k
     * limit. */
    .line_default = {.baud = 115200,
                     .data_bits = 8,
                     .stop_bits = 1,
                     .parity = TN_PARITY_NONE},
    /* The margin beyond wire time (device.c says why 3); replies come at
     * once (maestro.md section 8), so there is no return delay. */
    .timeout_ms = 3,
    .options = options,
    .open = maestro_open,
    .close = NULL,
    .set_torque = maestro_set_torque,
    .write_targets = maestro_write_targets,
    .set_speed = maestro_set_speed,
    .set_accel = maestro_set_accel,
    .read_positions = maestro_read_positions,
    .read_status = maestro_read_status,
    .error_bit_name = maestro_error_bit_name,
    /* Every error register bit: any of them sends the servos home. */
    .fault_mask = TN_MAESTRO_ERROR_BITS | TN_DEV_FAULT_TORQUE_OFF,
    .ping = maestro_ping,
    .arm_watchdog = maestro_arm_watchdog,
    .go_home = maestro_go_home,
    .wire = maestro_wire,
};
