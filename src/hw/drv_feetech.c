/* Driver "feetech": Feetech SCS / STS / SMS bus servos (STS3215 and kin)
 * over a half-duplex TTL adapter. Goal positions, torque, goal speed and
 * acceleration go out as Sync Write (broadcast: no reply whatever the
 * servos' Response Level, no turnaround); present positions come back by
 * Sync Read (STS) or one Read per servo. 16-bit registers follow the
 * family's byte order (`family: sts` little-endian, `scs` big-endian) and
 * STS positions are sign-magnitude (feetech_proto.h).
 *
 * Deliberately not here: EEPROM writes (IDs, limits, offsets need the lock
 * dance at address 55), wheel and PWM modes, and on SCS parts goal speed and
 * acceleration, whose units the sources do not pin down. */
#include "hw/bus_opts.h"
#include "hw/bus_reply.h"
#include "hw/bus_rx.h"
#include "hw/device.h"
#include "hw/feetech_proto.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* (2 + 1) * 64 + 4 = 196 fits the one-byte LEN of a Sync Write. */
#define MAX_BATCH 64
#define TX_CAP 300
#define STS_POS_MAX 32767 /* sign-magnitude, bit 15 is the sign */
#define SCS_POS_MAX 1023
#define SPEED_MAX 32767
#define ACC_UNIT 100.0 /* steps/s^2 per unit of register 41 */
#define ACC_MAX 254
/* Every status bit feetech_scs.md names (voltage, angle sensor,
 * temperature, current, overload): each means the servo is not doing what
 * it is told (most unload the motor, per the Unload conditions at 19). */
#define FT_ERR_ALL                                                             \
  (TN_FT_ERR_VOLTAGE | TN_FT_ERR_ENCODER | TN_FT_ERR_TEMPERATURE |             \
   TN_FT_ERR_CURRENT | TN_FT_ERR_OVERLOAD)

typedef struct ft {
  tn_ft_family fam;
  int sync_read;
  size_t tx_pending;      /* bytes of the request the next reply answers */
  uint8_t torque_on[256]; /* per channel index: the host switched it on */
  tn_bus_rx rx;
  uint8_t tx[TX_CAP];
  uint8_t frame[TN_FT_HEADER_LEN + 256];
  uint8_t ids[MAX_BATCH];
  uint8_t data[MAX_BATCH * 2];
  tn_ft_packet pk;
} ft;

static const char *const options[] = {"family", "read", "ids",
                                      "return_delay_us", NULL};

static int valid(const uint8_t *f, size_t n) {
  return tn_ft_checksum(f, n - 1) == f[n - 1] ? 0 : TN_ECRC;
}

static int send(tn_dev *d, const uint8_t *tx, int n) {
  if (n < 0)
    return tn_dev_fail(d, n, "feetech: cannot encode frame: %s",
                       tn_strerror(n));
  return tn_dev_xfer(d, tx, (size_t)n, NULL, 0);
}

/* Stale input goes first, so a late reply cannot pass for this one's. */
static int request(tn_dev *d, const uint8_t *tx, int n) {
  ft *s = tn_dev_priv(d);
  tn_link_flush(tn_dev_link(d));
  tn_bus_rx_reset(&s->rx);
  s->tx_pending = n > 0 ? (size_t)n : 0;
  return send(d, tx, n);
}

/* The channel index of servo id, -1 when the table has none (a scan). */
static int channel_of(const tn_dev *d, unsigned id) {
  for (int i = 0; i < tn_dev_n_channels(d); i++)
    if (tn_dev_channel_get(d, i)->id == (int)id)
      return i;
  return -1;
}

/* Receive and judge servo id's reply with n_params data bytes, by its own
 * deadline (a Sync Read's servos answer one after another). The status
 * byte every reply carries is the servo's error state: reported as a
 * device fault, and not a failure of the read (the data is good). */
static int reply(tn_dev *d, uint8_t id, int n_params) {
  ft *s = tn_dev_priv(d);
  tn_link *l = tn_dev_link(d);
  tn_ns deadline = tn_dev_reply_deadline(
      d, s->tx_pending, (size_t)(TN_FT_MIN_REPLY_LEN + n_params));
  s->tx_pending = 0;
  int r = tn_bus_reply_read_n(d, &s->rx, deadline, s->frame, sizeof s->frame,
                              (size_t)(TN_FT_MIN_REPLY_LEN + n_params),
                              "feetech", id, "reply");
  if (r < 0)
    return r;
  int rc = tn_ft_reply_decode(s->frame, (size_t)r, id, n_params, &s->pk);
  if (rc == TN_EDEVICE) {
    tn_dev_report_error_bits(d, channel_of(d, id), s->pk.status);
    rc = 0;
  }
  if (rc == 0) {
    tn_dev_count_reply(d);
    return 0;
  }
  size_t skipped = s->rx.skipped;
  tn_link_flush(l);
  tn_bus_rx_reset(&s->rx);
  /* Another servo's reply after bytes that were no frame: this servo's
   * reply was there, damaged (its header), and the next one's came. */
  if (rc == TN_EBADID && skipped)
    return tn_dev_fail(d, TN_ECRC,
                       "feetech: id %u: damaged reply (%zu bytes "
                       "that were no frame, then id %u's)",
                       id, skipped, s->pk.id);
  if (rc == TN_EBADID)
    return tn_dev_fail(d, rc, "feetech: reply from id %u, expected %u",
                       s->pk.id, id);
  return tn_dev_fail(d, rc, "feetech: id %u: %s", id, tn_strerror(rc));
}

typedef long (*value_fn)(const tn_dev_channel *c, double arg);

/* A per-channel register value (fn) to channel ch, or all when ch < 0. */
static int write_each(tn_dev *d, int ch, uint8_t addr, uint8_t len, value_fn fn,
                      double arg) {
  ft *s = tn_dev_priv(d);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  while (first < last) {
    int k = 0;
    for (; k < MAX_BATCH && first + k < last; k++) {
      const tn_dev_channel *c = tn_dev_channel_get(d, first + k);
      long v = fn(c, arg);
      s->ids[k] = (uint8_t)c->id;
      if (len == 2)
        tn_ft_put_u16(s->fam, s->data + 2 * k, (uint16_t)v);
      else
        s->data[k] = (uint8_t)v;
    }
    int rc = send(d, s->tx,
                  tn_ft_sync_write_encode(s->tx, sizeof s->tx, addr, len,
                                          s->ids, s->data, (size_t)k));
    if (rc < 0)
      return rc;
    first += k;
  }
  return 0;
}

static long lit(const tn_dev_channel *c, double v) {
  (void)c;
  return (long)v;
}

static int ft_open(tn_dev *d) {
  ft *s = tn_dev_priv(d);
  static const char *const families[] = {"sts", "scs", NULL};
  static const char *const reads[] = {"sync", "single", NULL};
  int fam, rd, rc;
  if ((rc = tn_bus_opt_choice(d, "family", families, 0, &fam)) < 0)
    return rc;
  s->fam = fam ? TN_FT_SCS : TN_FT_STS;
  /* SCS parts predate Sync Read in some firmware: single reads there. */
  if ((rc = tn_bus_opt_choice(d, "read", reads, fam ? 1 : 0, &rd)) < 0)
    return rc;
  s->sync_read = rd == 0;
  if ((rc = tn_bus_check_channels(d)) < 0)
    return rc;
  long delay_us;
  /* What the servos' Return Delay (7) is set to; the driver does not
   * write it (EEPROM needs the lock dance). Factory 0 (feetech_scs.md). */
  if ((rc = tn_dev_option_int(d, "return_delay_us", 0, 508, 0, &delay_us)) < 0)
    return rc;
  tn_dev_return_delay_set(d, delay_us * TN_NS_PER_US);
  tn_bus_rx_init(&s->rx, tn_ft_frame_find, valid);
  if (s->fam == TN_FT_SCS)
    tn_dev_caps_set(d, tn_dev_get_ops(d)->caps &
                           ~(unsigned)(TN_DEV_CAP_SPEED | TN_DEV_CAP_ACCEL));
  return 0;
}

static int ft_set_torque(tn_dev *d, int ch, int on) {
  ft *s = tn_dev_priv(d);
  int rc = write_each(d, ch, TN_FT_STS_TORQUE_ENABLE, 1, lit, on ? 1 : 0);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = first; rc == 0 && i < last; i++)
    s->torque_on[i] = (uint8_t)(on != 0);
  return rc;
}

static int ft_write_targets(tn_dev *d, const int *ch, const double *angle_rad,
                            int n, tn_ns move_ns) {
  ft *s = tn_dev_priv(d);
  (void)move_ns;
  for (int first = 0; first < n;) {
    int k = 0;
    for (; k < MAX_BATCH && first + k < n; k++) {
      const tn_dev_channel *c =
          tn_dev_channel_get(d, ch ? ch[first + k] : first + k);
      long v;
      int rc = tn_bus_encode(
          d, c, angle_rad[first + k], s->fam == TN_FT_STS ? -STS_POS_MAX : 0,
          s->fam == TN_FT_STS ? STS_POS_MAX : SCS_POS_MAX, &v);
      if (rc < 0)
        return rc;
      uint16_t raw;
      tn_ft_sm_encode((int32_t)v, 15, &raw); /* in range by the clamp */
      s->ids[k] = (uint8_t)c->id;
      tn_ft_put_u16(s->fam, s->data + 2 * k, raw);
    }
    int rc = send(d, s->tx,
                  tn_ft_sync_write_encode(s->tx, sizeof s->tx,
                                          TN_FT_STS_GOAL_POSITION, 2, s->ids,
                                          s->data, (size_t)k));
    if (rc < 0)
      return rc;
    first += k;
  }
  return 0;
}

/* rad/s or rad/s^2 into register units: rounded, a non-zero request never
 * becomes 0 (which means "as fast as possible"), capped at max. */
static long limit_value(double rad, const tn_dev_channel *c, double unit,
                        long max) {
  if (rad <= 0)
    return 0;
  double v = nearbyint(rad * fabs(c->units_per_rad) / unit);
  if (v < 1)
    return 1;
  return v > (double)max ? max : (long)v;
}

static long speed_value(const tn_dev_channel *c, double rad_s) {
  return limit_value(rad_s, c, 1.0, SPEED_MAX);
}

static long accel_value(const tn_dev_channel *c, double rad_s2) {
  return limit_value(rad_s2, c, ACC_UNIT, ACC_MAX);
}

static int ft_set_speed(tn_dev *d, int ch, double speed_rad_s) {
  const ft *s = tn_dev_priv(d);
  if (s->fam != TN_FT_STS)
    return tn_dev_fail(d, TN_ENOTSUP, "feetech: goal speed only on STS");
  return write_each(d, ch, TN_FT_STS_GOAL_SPEED, 2, speed_value, speed_rad_s);
}

static int ft_set_accel(tn_dev *d, int ch, double accel_rad_s2) {
  const ft *s = tn_dev_priv(d);
  if (s->fam != TN_FT_STS)
    return tn_dev_fail(d, TN_ENOTSUP, "feetech: acceleration only on STS");
  return write_each(d, ch, TN_FT_STS_ACCELERATION, 1, accel_value,
                    accel_rad_s2);
}

static int read_one(tn_dev *d, uint8_t id, uint8_t addr, uint8_t len) {
  ft *s = tn_dev_priv(d);
  int rc =
      request(d, s->tx, tn_ft_read_encode(s->tx, sizeof s->tx, id, addr, len));
  return rc < 0 ? rc : reply(d, id, len);
}

static int ft_read_positions(tn_dev *d, const int *ch, double *angle_rad,
                             int n) {
  ft *s = tn_dev_priv(d);
  for (int first = 0; first < n;) {
    int k = !s->sync_read ? 1 : (n - first < MAX_BATCH ? n - first : MAX_BATCH);
    for (int i = 0; i < k; i++)
      s->ids[i] =
          (uint8_t)tn_dev_channel_get(d, ch ? ch[first + i] : first + i)->id;
    int enc = s->sync_read ? tn_ft_sync_read_encode(s->tx, sizeof s->tx,
                                                    TN_FT_STS_PRESENT_POSITION,
                                                    2, s->ids, (size_t)k)
                           : tn_ft_read_encode(s->tx, sizeof s->tx, s->ids[0],
                                               TN_FT_STS_PRESENT_POSITION, 2);
    int rc = request(d, s->tx, enc);
    if (rc < 0)
      return rc;
    /* One normal Read reply per servo, in the order listed. */
    for (int i = 0; i < k; i++) {
      if ((rc = reply(d, s->ids[i], 2)) < 0) {
        /* A servo that is not there is skipped by the others (they do not
         * wait for it), so a later one's reply means this one is silent. */
        for (int j = i + 1; rc == TN_EBADID && j < k; j++)
          if (s->pk.id == s->ids[j])
            return tn_dev_fail(d, TN_ETIMEOUT,
                               "feetech: id %u: no reply "
                               "(id %u answered in its place)",
                               s->ids[i], s->pk.id);
        return rc;
      }
      const tn_dev_channel *c =
          tn_dev_channel_get(d, ch ? ch[first + i] : first + i);
      angle_rad[first + i] = tn_dev_channel_decode(
          c, (double)tn_ft_position_get(s->fam, s->pk.params));
    }
    first += k;
  }
  return 0;
}

/* The health poll of one servo: a Read of Torque Enable (40), one byte.
 * Every reply's status byte is the servo's error state (the Status
 * register, 65, in the same bits), so the reply carries both: 8 bytes
 * out, 7 back. Torque found off (0, or 2: damping, which does not hold) on
 * a servo the host switched on is a reset (a brown-out) or a protection
 * that unloaded the motor. Moving (66) is not read: out->moving stays -1. */
static int ft_read_status(tn_dev *d, int ch, tn_dev_status *out) {
  ft *s = tn_dev_priv(d);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = first; i < last; i++) {
    uint8_t id = (uint8_t)tn_dev_channel_get(d, i)->id;
    int rc = read_one(d, id, TN_FT_STS_TORQUE_ENABLE, 1);
    if (rc < 0)
      return rc;
    tn_dev_status_add(d, i, out, s->pk.status, s->pk.params[0] == 1,
                      s->torque_on[i]);
  }
  return 0;
}

static const char *ft_error_bit_name(int bit) {
  switch (bit) {
  case 0:
    return "voltage";
  case 1:
    return "magnetic encoder";
  case 2:
    return "temperature";
  case 3:
    return "current";
  case 5:
    return "overload";
  case TN_DEV_FAULT_TORQUE_OFF_BIT:
    return "torque off (reset, brown-out or protection)";
  default:
    return NULL;
  }
}

static int ft_ping(tn_dev *d, int id, tn_dev_info *out) {
  ft *s = tn_dev_priv(d);
  if (id < 0)
    return tn_dev_fail(d, TN_EINVAL, "feetech: ping needs a servo id");
  int rc =
      request(d, s->tx, tn_ft_ping_encode(s->tx, sizeof s->tx, (uint8_t)id));
  if (rc < 0 || (rc = reply(d, (uint8_t)id, 0)) < 0)
    return rc;
  /* Firmware major/minor (0, 1), END (2), model major/minor (3, 4). */
  if ((rc = read_one(d, (uint8_t)id, TN_FT_STS_FIRMWARE_MAJOR, 5)) < 0)
    return rc;
  const uint8_t *p = s->pk.params;
  out->id = id;
  out->model_number = (uint32_t)(p[3] << 8 | p[4]);
  snprintf(out->model, sizeof out->model, "Feetech %s model %u.%u",
           p[2] ? "SCS" : "STS", p[3], p[4]);
  snprintf(out->firmware, sizeof out->firmware, "%u.%u", p[0], p[1]);
  return 0;
}

static int ft_wire(const tn_dev *d, int n, unsigned flags, tn_dev_wire *w) {
  const ft *s = tn_dev_priv_const(d);
  if (flags & TN_DEV_WIRE_STATUS) {
    w->tx_bytes = 8; /* Read 40, 1 */
    w->rx_bytes = TN_FT_MIN_REPLY_LEN + 1;
    w->frames = 1;
    w->replies = 1;
    return 0;
  }
  for (int first = 0; first < n; first += MAX_BATCH) {
    size_t k = (size_t)(n - first < MAX_BATCH ? n - first : MAX_BATCH);
    w->tx_bytes += 8 + 3 * k; /* Sync Write, L = 2 */
    w->frames++;
    if (!(flags & TN_DEV_WIRE_READBACK))
      continue;
    w->rx_bytes += 8 * k;
    w->replies += (int)k;
    w->tx_bytes += s->sync_read ? 8 + k : 8 * k;
    w->frames += s->sync_read ? 1 : (int)k;
  }
  return 0;
}

const tn_dev_ops tn_drv_feetech = {
    .name = "feetech",
    .description = "Feetech SCS/STS/SMS bus servos (STS little-endian, SCS "
                   "big-endian)",
    .caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_SPEED |
            TN_DEV_CAP_ACCEL | TN_DEV_CAP_BATCH | TN_DEV_CAP_TORQUE |
            TN_DEV_CAP_PING | TN_DEV_CAP_BUS_IDS,
    .priv_size = sizeof(ft),
    .max_id = TN_FT_MAX_ID,
    .max_batch = MAX_BATCH,
    .max_frame = TX_CAP,
    /* STS factory baud. */
    .line_default = {.baud = 1000000,
                     .data_bits = 8,
                     .stop_bits = 1,
                     .parity = TN_PARITY_NONE},
    /* The margin beyond wire time (device.c says why 3). */
    .timeout_ms = 3,
    .options = options,
    .open = ft_open,
    .set_torque = ft_set_torque,
    .write_targets = ft_write_targets,
    .set_speed = ft_set_speed,
    .set_accel = ft_set_accel,
    .read_positions = ft_read_positions,
    .read_status = ft_read_status,
    .error_bit_name = ft_error_bit_name,
    .fault_mask = FT_ERR_ALL | TN_DEV_FAULT_TORQUE_OFF,
    .ping = ft_ping,
    .wire = ft_wire,
};
