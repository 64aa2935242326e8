/* Driver "dynamixel": ROBOTIS Dynamixel bus servos over a half-duplex TTL or
 * RS-485 adapter. Protocol 2.0 (X series, default) with Sync Write of goal
 * positions, Sync Read or Bulk Read of present positions, profile velocity
 * and acceleration as on-device limits, bus watchdog, hardware error status;
 * Protocol 1.0 (`protocol: 1`, AX or MX series) with Sync Write, single or
 * (MX) Bulk Read, Moving Speed.
 *
 * Setting commands (torque, limits, watchdog) go out as Sync Write too: it
 * never draws a status packet, so the driver works whatever the servos'
 * Status Return Level is, and costs no turnaround. The price is that a
 * refused write is only seen in read_status. Deliberately not here: changing
 * IDs or baud rates, operating modes (the servos are expected in position
 * mode), EEPROM writes other than the Return Delay Time option. */
#include "hw/bus_opts.h"
#include "hw/bus_reply.h"
#include "hw/bus_rx.h"
#include "hw/device.h"
#include "hw/dxl_proto.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Servos per Sync Write / Sync Read frame. 64 keeps a Protocol 1.0 frame
 * under its one-byte LEN ((2 + 1) * 64 + 4 = 196) and a 2.0 frame small
 * enough that one CRC error loses little. */
#define MAX_BATCH 64
#define TX_CAP 512

/* Unit conversions from the e-Manual, in the servo's own pulses:
 * X series 4096 pulses/rev, profile velocity 0.229 rev/min, profile
 * acceleration 214.577 rev/min^2; AX 1024 pulses per 300 deg (1228.8/rev)
 * and 0.111 rev/min Moving Speed; MX 4096/rev and 0.114 rev/min. */
#define X_VEL_UNIT_PPS (0.229 * 4096.0 / 60.0)
#define X_ACC_UNIT_PPS2 (214.577 * 4096.0 / 3600.0)
#define X_PROFILE_MAX 32767
#define AX_VEL_UNIT_PPS (0.111 * 1228.8 / 60.0)
#define MX_VEL_UNIT_PPS (0.114 * 4096.0 / 60.0)
#define P1_SPEED_MAX 1023
#define WATCHDOG_UNIT_NS (20 * TN_NS_PER_MS)
#define WATCHDOG_MAX 127
/* error_bits bit for a status packet's Alert flag (Protocol 2.0). */
#define ALERT_BIT 0x80u
/* Protocol 1.0 error byte bits that say an instruction was refused (the
 * reply's data is not to be trusted); the others (voltage, angle limit,
 * overheating, overload) are the servo's state, carried by every status
 * packet, and reported as device faults without failing the read. */
#define P1_COMMAND_ERRORS                                                      \
  (TN_DXL1_ERR_RANGE | TN_DXL1_ERR_CHECKSUM | TN_DXL1_ERR_INSTRUCTION)
/* How long a rebooting servo may stay silent (X series: well under 1 s). */
#define REBOOT_WAIT_NS (2 * TN_NS_PER_S)
/* Return Delay Time as the servos leave the factory: 250 units of 2 us on
 * the X series, the AX-12A and the MX series alike (e-Manual, address 9 /
 * 5), unless the rig's return_delay_us says what they are set to. */
#define FACTORY_RETURN_DELAY_US 500
/* read_status reads Torque Enable (64) through Hardware Error Status (70)
 * in one Read: torque, and the error register, for 7 bytes. */
#define X_STATUS_LEN                                                           \
  (TN_DXL_X_HARDWARE_ERROR_STATUS - TN_DXL_X_TORQUE_ENABLE + 1)

enum read_mode { READ_SYNC, READ_BULK, READ_SINGLE };

typedef struct dxl {
  int proto;              /* 1 or 2 */
  int mx;                 /* Protocol 1.0 series: 1 MX, 0 AX */
  int read;               /* enum read_mode */
  size_t tx_pending;      /* bytes of the request the next reply answers */
  uint8_t torque_on[256]; /* per channel index: the host switched it on */
  tn_bus_rx rx;
  uint8_t tx[TX_CAP];
  uint8_t frame[TN_DXL2_MAX_LEN + TN_DXL2_HEADER_LEN];
  uint8_t ids[MAX_BATCH];
  uint8_t data[MAX_BATCH * 4];
  tn_dxl_packet pk;
} dxl;

static const char *const options[] = {
    "protocol",        "series", "read", "return_delay_us",
    "reboot_on_error", "ids",    NULL};

/* ---- frames on the wire ------------------------------------------------ */

static int valid2(const uint8_t *f, size_t n) {
  return tn_dxl2_crc16(0, f, n - 2) == tn_dxl_get_u16(f + n - 2) ? 0 : TN_ECRC;
}

static int valid1(const uint8_t *f, size_t n) {
  return tn_dxl1_checksum(f, n - 1) == f[n - 1] ? 0 : TN_ECRC;
}

static int send(tn_dev *d, const uint8_t *tx, int n) {
  if (n < 0)
    return tn_dev_fail(d, n, "dynamixel: cannot encode packet: %s",
                       tn_strerror(n));
  return tn_dev_xfer(d, tx, (size_t)n, NULL, 0);
}

/* Send a request that will be answered: stale input is dropped first, so a
 * late reply to an abandoned request cannot pass for this one's. */
static int request(tn_dev *d, const uint8_t *tx, int n) {
  dxl *s = tn_dev_priv(d);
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

/* Receive and judge the status packet of servo id carrying n_params data
 * bytes (n_params < 0: any). Each reply gets its own deadline from the
 * wire (the request's bytes for the first reply after it, then this
 * reply's), the Return Delay Time and the margin: in a Sync Read each
 * servo answers after the one before it. TN_EDEVICE leaves the packet in
 * s->pk. */
static int status(tn_dev *d, uint8_t id, int n_params) {
  dxl *s = tn_dev_priv(d);
  tn_link *l = tn_dev_link(d);
  size_t expect =
      (s->proto == 2 ? TN_DXL2_MIN_STATUS_LEN : TN_DXL1_MIN_STATUS_LEN) +
      (size_t)(n_params > 0 ? n_params : 0);
  tn_ns deadline = tn_dev_reply_deadline(d, s->tx_pending, expect);
  s->tx_pending = 0;
  int r = tn_bus_reply_read_n(d, &s->rx, deadline, s->frame, sizeof s->frame,
                              n_params >= 0 ? expect : 0, "dynamixel", id,
                              "status packet");
  if (r < 0)
    return r;
  int rc =
      s->proto == 2
          ? tn_dxl2_reply_decode(s->frame, (size_t)r, id, n_params, &s->pk)
          : tn_dxl1_reply_decode(s->frame, (size_t)r, id, n_params, &s->pk);
  /* The Alert bit rides on every status packet of a servo with a latched
   * hardware error, and a Protocol 1.0 error byte on every status packet
   * of a servo in trouble: report them at once rather than at the next
   * status read. */
  if (s->proto == 2 && (rc == 0 || rc == TN_EDEVICE) &&
      (s->pk.error & TN_DXL2_ERR_ALERT))
    tn_dev_report_error_bits(d, channel_of(d, id), ALERT_BIT);
  if (s->proto == 1 && rc == TN_EDEVICE) {
    tn_dev_report_error_bits(d, channel_of(d, id), (uint32_t)s->pk.error << 8);
    if (!(s->pk.error & P1_COMMAND_ERRORS))
      rc = 0; /* the servo's state, not a refused instruction */
  }
  if (rc == 0) {
    tn_dev_count_reply(d);
    return 0;
  }
  if (rc == TN_EDEVICE) {
    if (s->proto == 2)
      return tn_dev_fail(d, rc, "dynamixel: id %u: %s", id,
                         tn_dxl2_result_name(s->pk.error));
    return tn_dev_fail(d, rc, "dynamixel: id %u: error byte 0x%02X", id,
                       s->pk.error);
  }
  size_t skipped = s->rx.skipped;
  tn_link_flush(l);
  tn_bus_rx_reset(&s->rx);
  /* Another servo's reply after bytes that were no frame: this servo's
   * reply was there, damaged (its header), and the next one's came. */
  if (rc == TN_EBADID && skipped)
    return tn_dev_fail(d, TN_ECRC,
                       "dynamixel: id %u: damaged status packet "
                       "(%zu bytes that were no frame, then id %u's)",
                       id, skipped, s->pk.id);
  if (rc == TN_EBADID)
    return tn_dev_fail(d, rc, "dynamixel: status from id %u, expected %u",
                       s->pk.id, id);
  return tn_dev_fail(d, rc, "dynamixel: id %u: %s", id, tn_strerror(rc));
}

/* One Sync Write of len bytes at addr to n servos (ids/data in s). */
static int sync_write(tn_dev *d, uint16_t addr, uint16_t len, int n) {
  dxl *s = tn_dev_priv(d);
  int k =
      s->proto == 2
          ? tn_dxl2_sync_write_encode(s->tx, sizeof s->tx, addr, len, s->ids,
                                      s->data, (size_t)n)
          : tn_dxl1_sync_write_encode(s->tx, sizeof s->tx, (uint8_t)addr,
                                      (uint8_t)len, s->ids, s->data, (size_t)n);
  return send(d, s->tx, k);
}

static void put_value(uint8_t *p, uint16_t len, long v) {
  if (len == 4)
    tn_dxl_put_u32(p, (uint32_t)v);
  else if (len == 2)
    tn_dxl_put_u16(p, (uint16_t)v);
  else
    p[0] = (uint8_t)v;
}

typedef long (*value_fn)(tn_dev *d, const tn_dev_channel *c, double arg);

/* Write a per-channel value (computed by fn) to channel ch, or all when
 * ch < 0, in as few Sync Writes as the batch size allows. */
static int write_each(tn_dev *d, int ch, uint16_t addr, uint16_t len,
                      value_fn fn, double arg) {
  dxl *s = tn_dev_priv(d);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  while (first < last) {
    int k = 0;
    for (; k < MAX_BATCH && first + k < last; k++) {
      const tn_dev_channel *c = tn_dev_channel_get(d, first + k);
      s->ids[k] = (uint8_t)c->id;
      put_value(s->data + (size_t)k * len, len, fn(d, c, arg));
    }
    int rc = sync_write(d, addr, len, k);
    if (rc < 0)
      return rc;
    first += k;
  }
  return 0;
}

/* ---- options and open ---------------------------------------------------- */

static long p1_max_position(const dxl *s) {
  return s->mx ? 4095 : 1023;
}

static long lit(tn_dev *d, const tn_dev_channel *c, double v) {
  (void)d;
  (void)c;
  return (long)v;
}

/* X-series hardware errors (overload, overheating, ...) latch and keep
 * torque off until a Reboot. With reboot_on_error, open reboots each servo
 * that reports one and waits for it to answer again, so a rig that tripped
 * last session starts clean; an error that persists fails the open. */
static int read_one(tn_dev *d, uint8_t id, uint16_t addr, uint16_t len);

static int reboot_if_latched(tn_dev *d, uint8_t id) {
  dxl *s = tn_dev_priv(d);
  int rc = read_one(d, id, TN_DXL_X_HARDWARE_ERROR_STATUS, 1);
  if (rc < 0 || s->pk.params[0] == 0)
    return rc;
  uint8_t bits = s->pk.params[0];
  /* Reboot is answered before the servo goes quiet, but only at Status
   * Return Level 2; at 0 or 1 the wait below simply times out. */
  if ((rc = request(d, s->tx, tn_dxl2_reboot_encode(s->tx, sizeof s->tx, id))) <
      0)
    return rc;
  rc = status(d, id, 0);
  if (rc < 0 && rc != TN_ETIMEOUT)
    return rc;
  tn_ns end = tn_dev_deadline_capped(d, tn_dev_now(d) + REBOOT_WAIT_NS);
  do {
    rc = request(d, s->tx, tn_dxl2_ping_encode(s->tx, sizeof s->tx, id));
    if (rc == 0)
      rc = status(d, id, 3);
  } while (rc == TN_ETIMEOUT && tn_dev_now(d) < end);
  if (rc < 0)
    return tn_dev_fail(d, rc,
                       "dynamixel: id %u did not come back after "
                       "reboot: %s",
                       id, tn_strerror(rc));
  if ((rc = read_one(d, id, TN_DXL_X_HARDWARE_ERROR_STATUS, 1)) < 0)
    return rc;
  if (s->pk.params[0])
    return tn_dev_fail(d, TN_EDEVICE,
                       "dynamixel: id %u: hardware error "
                       "0x%02X persists after reboot (was 0x%02X)",
                       id, s->pk.params[0], bits);
  /* The Alert seen before the reboot is history now. */
  (void)tn_dev_faults_take(d, NULL);
  return 0;
}

static int dxl_open(tn_dev *d) {
  dxl *s = tn_dev_priv(d);
  long proto, delay_us, reboot;
  int rc;
  if ((rc = tn_dev_option_int(d, "protocol", 1, 2, 2, &proto)) < 0)
    return rc;
  s->proto = (int)proto;
  static const char *const series[] = {"ax", "mx", NULL};
  static const char *const reads[] = {"sync", "bulk", "single", NULL};
  if ((rc = tn_bus_opt_choice(d, "series", series, 0, &s->mx)) < 0)
    return rc;
  if ((rc = tn_bus_opt_choice(d, "read", reads,
                              s->proto == 2 ? READ_SYNC : READ_SINGLE,
                              &s->read)) < 0)
    return rc;
  if (s->proto == 1 && s->read == READ_SYNC)
    return tn_dev_fail(d, TN_EINVAL,
                       "dynamixel: Protocol 1.0 has no Sync "
                       "Read (use read: single, or bulk on MX)");
  if (s->proto == 1 && s->read == READ_BULK && !s->mx)
    return tn_dev_fail(d, TN_EINVAL,
                       "dynamixel: Bulk Read needs MX servos "
                       "(series: mx); AX answers only single reads");
  if ((rc = tn_dev_option_int(d, "return_delay_us", 0, 508, -1, &delay_us)) < 0)
    return rc;
  /* Written as 2 us units, so the servo's delay is the option rounded
   * down to even. */
  tn_dev_return_delay_set(
      d, (delay_us >= 0 ? delay_us / 2 * 2 : FACTORY_RETURN_DELAY_US) *
             TN_NS_PER_US);
  if ((rc = tn_dev_option_int(d, "reboot_on_error", 0, 1, 0, &reboot)) < 0)
    return rc;
  if (reboot && s->proto != 2)
    return tn_dev_fail(d, TN_EINVAL,
                       "dynamixel: reboot_on_error needs "
                       "Protocol 2.0 (1.0 servos have no Reboot)");
  if ((rc = tn_bus_check_channels(d)) < 0)
    return rc;
  int n = tn_dev_n_channels(d);
  tn_bus_rx_init(&s->rx,
                 s->proto == 2 ? tn_dxl2_frame_find : tn_dxl1_frame_find,
                 s->proto == 2 ? valid2 : valid1);
  unsigned caps = tn_dev_get_ops(d)->caps;
  if (s->proto == 1)
    caps &= ~(unsigned)(TN_DEV_CAP_ACCEL | TN_DEV_CAP_WATCHDOG);
  tn_dev_caps_set(d, caps);
  for (int i = 0; reboot && i < n; i++)
    if ((rc = reboot_if_latched(d, (uint8_t)tn_dev_channel_get(d, i)->id)) < 0)
      return rc;
  if (delay_us >= 0) {
    /* Return Delay Time is EEPROM: the servo refuses it while torque is
     * on, so torque goes off first (the caller enables it afterwards). */
    uint16_t torque =
        s->proto == 2 ? TN_DXL_X_TORQUE_ENABLE : TN_DXL_AX_TORQUE_ENABLE;
    if ((rc = write_each(d, -1, torque, 1, lit, 0)) < 0)
      return rc;
    if ((rc = write_each(d, -1,
                         s->proto == 2 ? TN_DXL_X_RETURN_DELAY_TIME
                                       : TN_DXL_AX_RETURN_DELAY_TIME,
                         1, lit, (double)(delay_us / 2))) < 0)
      return rc;
  }
  return 0;
}

/* ---- commands ------------------------------------------------------------ */

static void torque_mark(tn_dev *d, int ch, int on) {
  dxl *s = tn_dev_priv(d);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = first; i < last; i++)
    s->torque_on[i] = (uint8_t)(on != 0);
}

static int dxl_set_torque(tn_dev *d, int ch, int on) {
  dxl *s = tn_dev_priv(d);
  int rc = write_each(
      d, ch, s->proto == 2 ? TN_DXL_X_TORQUE_ENABLE : TN_DXL_AX_TORQUE_ENABLE,
      1, lit, on ? 1 : 0);
  /* A Sync Write is never answered: whether the servo took it shows in
   * read_status, which compares with what was asked here. */
  if (rc == 0)
    torque_mark(d, ch, on);
  return rc;
}

static int dxl_write_targets(tn_dev *d, const int *ch, const double *angle_rad,
                             int n, tn_ns move_ns) {
  dxl *s = tn_dev_priv(d);
  uint16_t len = s->proto == 2 ? 4 : 2;
  uint16_t addr =
      s->proto == 2 ? TN_DXL_X_GOAL_POSITION : TN_DXL_AX_GOAL_POSITION;
  (void)move_ns;
  for (int first = 0; first < n;) {
    int k = 0;
    for (; k < MAX_BATCH && first + k < n; k++) {
      int idx = ch ? ch[first + k] : first + k;
      const tn_dev_channel *c = tn_dev_channel_get(d, idx);
      long v;
      int rc = tn_bus_encode(
          d, c, angle_rad[first + k], s->proto == 2 ? INT32_MIN : 0,
          s->proto == 2 ? INT32_MAX : p1_max_position(s), &v);
      if (rc < 0)
        return rc;
      s->ids[k] = (uint8_t)c->id;
      put_value(s->data + (size_t)k * len, len, v);
    }
    int rc = sync_write(d, addr, len, k);
    if (rc < 0)
      return rc;
    first += k;
  }
  return 0;
}

/* A limit in rad/s (or rad/s^2) as a count of `unit` device pulses per
 * second, rounded, never turning a non-zero request into 0 ("unlimited"),
 * capped at max. */
static long limit_value(double rad, const tn_dev_channel *c, double unit,
                        long max) {
  if (rad <= 0)
    return 0;
  double v = nearbyint(rad * fabs(c->units_per_rad) / unit);
  if (v < 1)
    return 1;
  return v > (double)max ? max : (long)v;
}

static long speed_value(tn_dev *d, const tn_dev_channel *c, double rad_s) {
  const dxl *s = tn_dev_priv(d);
  if (s->proto == 2)
    return limit_value(rad_s, c, X_VEL_UNIT_PPS, X_PROFILE_MAX);
  return limit_value(rad_s, c, s->mx ? MX_VEL_UNIT_PPS : AX_VEL_UNIT_PPS,
                     P1_SPEED_MAX);
}

static long accel_value(tn_dev *d, const tn_dev_channel *c, double rad_s2) {
  (void)d;
  return limit_value(rad_s2, c, X_ACC_UNIT_PPS2, X_PROFILE_MAX);
}

static int dxl_set_speed(tn_dev *d, int ch, double speed_rad_s) {
  dxl *s = tn_dev_priv(d);
  if (s->proto == 2)
    return write_each(d, ch, TN_DXL_X_PROFILE_VELOCITY, 4, speed_value,
                      speed_rad_s);
  return write_each(d, ch, TN_DXL_AX_MOVING_SPEED, 2, speed_value, speed_rad_s);
}

static int dxl_set_accel(tn_dev *d, int ch, double accel_rad_s2) {
  dxl *s = tn_dev_priv(d);
  if (s->proto != 2)
    return tn_dev_fail(d, TN_ENOTSUP,
                       "dynamixel: Protocol 1.0 servos have "
                       "no profile acceleration");
  return write_each(d, ch, TN_DXL_X_PROFILE_ACCELERATION, 4, accel_value,
                    accel_rad_s2);
}

/* Read len bytes at addr from servo id with one Read and wait for it. */
static int read_one(tn_dev *d, uint8_t id, uint16_t addr, uint16_t len) {
  dxl *s = tn_dev_priv(d);
  int k = s->proto == 2
              ? tn_dxl2_read_encode(s->tx, sizeof s->tx, id, addr, len)
              : tn_dxl1_read_encode(s->tx, sizeof s->tx, id, (uint8_t)addr,
                                    (uint8_t)len);
  int rc = request(d, s->tx, k);
  return rc < 0 ? rc : status(d, id, len);
}

static int dxl_read_positions(tn_dev *d, const int *ch, double *angle_rad,
                              int n) {
  dxl *s = tn_dev_priv(d);
  uint16_t addr =
      s->proto == 2 ? TN_DXL_X_PRESENT_POSITION : TN_DXL_AX_PRESENT_POSITION;
  uint16_t len = s->proto == 2 ? 4 : 2;
  for (int first = 0; first < n;) {
    int k = s->read == READ_SINGLE
                ? 1
                : (n - first < MAX_BATCH ? n - first : MAX_BATCH);
    tn_dxl_bulk_item items[MAX_BATCH];
    for (int i = 0; i < k; i++) {
      const tn_dev_channel *c =
          tn_dev_channel_get(d, ch ? ch[first + i] : first + i);
      s->ids[i] = (uint8_t)c->id;
      items[i] = (tn_dxl_bulk_item){(uint8_t)c->id, addr, len, NULL};
    }
    int rc = 0, enc = 0;
    switch (s->read) {
    case READ_SYNC:
      enc = tn_dxl2_sync_read_encode(s->tx, sizeof s->tx, addr, len, s->ids,
                                     (size_t)k);
      break;
    case READ_BULK:
      enc =
          s->proto == 2
              ? tn_dxl2_bulk_read_encode(s->tx, sizeof s->tx, items, (size_t)k)
              : tn_dxl1_bulk_read_encode(s->tx, sizeof s->tx, items, (size_t)k);
      break;
    default:
      enc = s->proto == 2
                ? tn_dxl2_read_encode(s->tx, sizeof s->tx, s->ids[0], addr, len)
                : tn_dxl1_read_encode(s->tx, sizeof s->tx, s->ids[0],
                                      (uint8_t)addr, (uint8_t)len);
      break;
    }
    if ((rc = request(d, s->tx, enc)) < 0)
      return rc;
    /* Replies come one per servo, in the order listed. */
    for (int i = 0; i < k; i++) {
      if ((rc = status(d, s->ids[i], len)) < 0)
        return rc;
      double units = s->proto == 2 ? (double)tn_dxl_get_s32(s->pk.params)
                                   : (double)tn_dxl_get_u16(s->pk.params);
      const tn_dev_channel *c =
          tn_dev_channel_get(d, ch ? ch[first + i] : first + i);
      angle_rad[first + i] = tn_dev_channel_decode(c, units);
    }
    first += k;
  }
  return 0;
}

/* The health poll of channel i: one Read. Protocol 2.0: Torque Enable
 * through Hardware Error Status (64..70), so torque and the latched errors
 * come together; the status packet's Alert flag is reported by status().
 * Protocol 1.0 has no error register: the status packet's error byte is
 * the servo's state, read with Torque Enable (24). Torque found off on a
 * servo the host switched on is a reset (brown-out: Torque Enable is 0 at
 * power-up) or a shutdown. Moving is not read (it lies 50 bytes further
 * on): out->moving stays -1. */
static int status_one(tn_dev *d, int i, tn_dev_status *out) {
  dxl *s = tn_dev_priv(d);
  uint8_t id = (uint8_t)tn_dev_channel_get(d, i)->id;
  uint32_t bits;
  int torque, rc;
  if (s->proto == 2) {
    if ((rc = read_one(d, id, TN_DXL_X_TORQUE_ENABLE, X_STATUS_LEN)) < 0)
      return rc;
    torque = s->pk.params[0] != 0;
    bits = s->pk.params[X_STATUS_LEN - 1];
    if (s->pk.error & TN_DXL2_ERR_ALERT)
      bits |= ALERT_BIT;
  } else {
    if ((rc = read_one(d, id, TN_DXL_AX_TORQUE_ENABLE, 1)) < 0)
      return rc;
    torque = s->pk.params[0] != 0;
    bits = (uint32_t)s->pk.error << 8;
  }
  tn_dev_status_add(d, i, out, bits, torque, s->torque_on[i]);
  return 0;
}

static int dxl_read_status(tn_dev *d, int ch, tn_dev_status *out) {
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = first; i < last; i++) {
    int rc = status_one(d, i, out);
    if (rc < 0)
      return rc;
  }
  return 0;
}

/* Bits 0..5: X-series Hardware Error Status; bit 7: a status packet's
 * Alert flag; bits 8..14: the Protocol 1.0 status error byte (the two
 * overlap in meaning but not in position). */
static const char *dxl_error_bit_name(int bit) {
  switch (bit) {
  case 0:
    return "input voltage";
  case 2:
    return "overheating";
  case 3:
    return "motor encoder";
  case 4:
    return "electrical shock";
  case 5:
    return "overload";
  case 7:
    return "alert";
  case 8:
    return "input voltage";
  case 9:
    return "angle limit";
  case 10:
    return "overheating";
  case 11:
    return "range";
  case 12:
    return "checksum";
  case 13:
    return "overload";
  case 14:
    return "instruction";
  case TN_DEV_FAULT_TORQUE_OFF_BIT:
    return "torque off (reset, brown-out or shutdown)";
  default:
    return NULL;
  }
}

/* Model numbers from the ROBOTIS e-Manual pages of each model. */
static const char *model_name(uint32_t m) {
  switch (m) {
  case 12:
    return "AX-12A";
  case 1020:
    return "XM430-W350";
  case 1030:
    return "XM430-W210";
  case 1060:
    return "XL430-W250";
  default:
    return NULL;
  }
}

static int dxl_ping(tn_dev *d, int id, tn_dev_info *out) {
  dxl *s = tn_dev_priv(d);
  if (id < 0)
    return tn_dev_fail(d, TN_EINVAL, "dynamixel: ping needs a servo id");
  int rc;
  unsigned fw;
  if (s->proto == 2) {
    rc = request(d, s->tx,
                 tn_dxl2_ping_encode(s->tx, sizeof s->tx, (uint8_t)id));
    if (rc < 0 || (rc = status(d, (uint8_t)id, 3)) < 0)
      return rc;
    out->model_number = tn_dxl_get_u16(s->pk.params);
    fw = s->pk.params[2];
  } else {
    rc = request(d, s->tx,
                 tn_dxl1_ping_encode(s->tx, sizeof s->tx, (uint8_t)id));
    if (rc < 0 || (rc = status(d, (uint8_t)id, 0)) < 0)
      return rc;
    /* 1.0's ping says nothing; model (0, 2 bytes) and firmware (2). */
    if ((rc = read_one(d, (uint8_t)id, TN_DXL_AX_MODEL_NUMBER, 3)) < 0)
      return rc;
    out->model_number = tn_dxl_get_u16(s->pk.params);
    fw = s->pk.params[2];
  }
  out->id = id;
  const char *name = model_name(out->model_number);
  if (name)
    snprintf(out->model, sizeof out->model, "%s", name);
  else
    snprintf(out->model, sizeof out->model, "Dynamixel model %u",
             (unsigned)out->model_number);
  snprintf(out->firmware, sizeof out->firmware, "%u", fw);
  return 0;
}

static int dxl_arm_watchdog(tn_dev *d, tn_ns timeout_ns) {
  dxl *s = tn_dev_priv(d);
  if (s->proto != 2)
    return tn_dev_fail(d, TN_ENOTSUP,
                       "dynamixel: Protocol 1.0 servos have "
                       "no bus watchdog");
  /* Rounded up so the servo never trips earlier than asked. */
  tn_ns units = (timeout_ns + WATCHDOG_UNIT_NS - 1) / WATCHDOG_UNIT_NS;
  if (units > WATCHDOG_MAX)
    units = WATCHDOG_MAX;
  return write_each(d, -1, TN_DXL_X_BUS_WATCHDOG, 1, lit, (double)units);
}

static int dxl_wire(const tn_dev *d, int n, unsigned flags, tn_dev_wire *w) {
  const dxl *s = tn_dev_priv_const(d);
  if (flags & TN_DEV_WIRE_STATUS) {
    /* One Read (2.0: 14 bytes, 1.0: 8) and its status packet of 7 bytes
     * (2.0: 11 + 7) or 1 (1.0: 6 + 1). */
    w->tx_bytes = s->proto == 2 ? 14 : 8;
    w->rx_bytes = s->proto == 2 ? TN_DXL2_MIN_STATUS_LEN + X_STATUS_LEN
                                : TN_DXL1_MIN_STATUS_LEN + 1;
    w->frames = 1;
    w->replies = 1;
    return 0;
  }
  for (int first = 0; first < n; first += MAX_BATCH) {
    size_t k = (size_t)(n - first < MAX_BATCH ? n - first : MAX_BATCH);
    /* Sync Write of goal positions (stuffing ignored: goal values in
     * position mode never hold FF FF FD). */
    w->tx_bytes += s->proto == 2 ? 14 + 5 * k : 8 + 3 * k;
    w->frames++;
    if (!(flags & TN_DEV_WIRE_READBACK))
      continue;
    size_t reply = s->proto == 2 ? 15 : 8;
    w->rx_bytes += reply * k;
    w->replies += (int)k;
    switch (s->read) {
    case READ_SYNC:
      w->tx_bytes += 14 + k;
      w->frames++;
      break;
    case READ_BULK:
      w->tx_bytes += s->proto == 2 ? 10 + 5 * k : 7 + 3 * k;
      w->frames++;
      break;
    default:
      w->tx_bytes += (s->proto == 2 ? 14 : 8) * k;
      w->frames += (int)k;
      break;
    }
  }
  return 0;
}

const tn_dev_ops tn_drv_dynamixel = {
    .name = "dynamixel",
    .description = "ROBOTIS Dynamixel bus servos, Protocol 2.0 (X series) or "
                   "1.0 (AX/MX)",
    .caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_SPEED |
            TN_DEV_CAP_ACCEL | TN_DEV_CAP_BATCH | TN_DEV_CAP_TORQUE |
            TN_DEV_CAP_WATCHDOG | TN_DEV_CAP_PING | TN_DEV_CAP_BUS_IDS,
    .priv_size = sizeof(dxl),
    .max_id = TN_DXL2_MAX_ID,
    .max_batch = MAX_BATCH,
    .max_frame = TX_CAP,
    /* X-series factory baud; AX ships at 1 Mbps and needs ?baud=1000000. */
    .line_default = {.baud = 57600,
                     .data_bits = 8,
                     .stop_bits = 1,
                     .parity = TN_PARITY_NONE},
    /* The margin beyond wire time and Return Delay (device.c says why 3). */
    .timeout_ms = 3,
    .options = options,
    .open = dxl_open,
    .set_torque = dxl_set_torque,
    .write_targets = dxl_write_targets,
    .set_speed = dxl_set_speed,
    .set_accel = dxl_set_accel,
    .read_positions = dxl_read_positions,
    .read_status = dxl_read_status,
    .error_bit_name = dxl_error_bit_name,
    /* X series: input voltage, overheating, motor encoder, electrical
     * shock, overload, the Alert flag; 1.0: voltage, overheating,
     * overload; both: torque found off. Angle limit, range, checksum and
     * instruction errors are about a command, not the servo. */
    .fault_mask = TN_DXL_HWERR_INPUT_VOLTAGE | TN_DXL_HWERR_OVERHEATING |
                  TN_DXL_HWERR_MOTOR_ENCODER | TN_DXL_HWERR_ELECTRICAL_SHOCK |
                  TN_DXL_HWERR_OVERLOAD | ALERT_BIT |
                  ((uint32_t)(TN_DXL1_ERR_VOLTAGE | TN_DXL1_ERR_OVERHEATING |
                              TN_DXL1_ERR_OVERLOAD)
                   << 8) |
                  TN_DEV_FAULT_TORQUE_OFF,
    .ping = dxl_ping,
    .arm_watchdog = dxl_arm_watchdog,
    .wire = dxl_wire,
};
