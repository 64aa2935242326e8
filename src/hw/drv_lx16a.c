/* Driver "lx16a": Hiwonder / LewanSoul LX-16A (and LX-224, HTD-45H) bus
 * servos at 115200 bit/s. The protocol has no multi-servo write, so every
 * joint costs one 10-byte frame: MOVE_TIME_WRITE (starts at once), or with
 * `move: synced` MOVE_TIME_WAIT_WRITE per joint and one broadcast
 * MOVE_START so all joints set off together. Moves are timed: move_ns is
 * the move's duration (the servo has no speed or acceleration setting).
 * Positions are read one servo at a time (POS_READ); torque is LOAD/UNLOAD.
 *
 * Status: the servo has no error register. LED_ERROR_READ returns the
 * alarm mask (which conditions flash the LED and unload the motor), not
 * which alarm is active, so polling it tells nothing. What can be seen is
 * the effect: an alarm in the mask (over-temperature, over-voltage, locked
 * rotor) unloads the motor, and so does a reset after a brown-out (the
 * servo powers up unloaded). read_status therefore reads the load state
 * (LOAD_OR_UNLOAD_READ), and a servo the host loaded that reads unloaded
 * is a fault (TN_DEV_FAULT_TORQUE_OFF); which alarm it was, the protocol
 * cannot say.
 *
 * Deliberately not here: ID, offset and limit writes (they are saved in the
 * servo) and motor (wheel) mode. */
#include "hw/bus_opts.h"
#include "hw/bus_reply.h"
#include "hw/bus_rx.h"
#include "hw/device.h"
#include "hw/lx16a_proto.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

typedef struct lx {
  int synced;
  uint8_t torque_on[256]; /* per channel index: the host loaded it */
  tn_bus_rx rx;
  uint8_t tx[TN_LX_MAX_FRAME];
  uint8_t frame[TN_LX_MAX_FRAME];
  tn_lx_packet pk;
} lx;

static const char *const options[] = {"move", "ids", "return_delay_us", NULL};

static int valid(const uint8_t *f, size_t n) {
  return tn_lx_checksum(f, n - 1) == f[n - 1] ? 0 : TN_ECRC;
}

static int send(tn_dev *d, int n) {
  lx *s = tn_dev_priv(d);
  if (n < 0)
    return tn_dev_fail(d, n, "lx16a: cannot encode frame: %s", tn_strerror(n));
  return tn_dev_xfer(d, s->tx, (size_t)n, NULL, 0);
}

/* Ask servo id a *_READ command and judge its reply of n_params bytes. */
static int query(tn_dev *d, uint8_t id, uint8_t cmd, int n_params) {
  lx *s = tn_dev_priv(d);
  tn_link *l = tn_dev_link(d);
  tn_link_flush(l);
  tn_bus_rx_reset(&s->rx);
  int k = tn_lx_read_encode(s->tx, sizeof s->tx, id, cmd);
  int rc = send(d, k);
  if (rc < 0)
    return rc;
  /* The 6-byte request is still leaving; the reply is 6 + n_params. */
  tn_ns deadline = tn_dev_reply_deadline(d, (size_t)k, (size_t)(6 + n_params));
  int r = tn_bus_reply_read_n(d, &s->rx, deadline, s->frame, sizeof s->frame,
                              (size_t)(6 + n_params), "lx16a", id, "reply");
  if (r < 0)
    return r;
  rc = tn_lx_reply_decode(s->frame, (size_t)r, id, cmd, n_params, &s->pk);
  if (rc == 0) {
    tn_dev_count_reply(d);
    return 0;
  }
  size_t skipped = s->rx.skipped;
  tn_link_flush(l);
  tn_bus_rx_reset(&s->rx);
  if (rc == TN_EBADID && skipped)
    return tn_dev_fail(d, TN_ECRC,
                       "lx16a: id %u: damaged reply (%zu bytes "
                       "that were no frame, then id %u's)",
                       id, skipped, s->pk.id);
  if (rc == TN_EBADID)
    return tn_dev_fail(d, rc, "lx16a: reply from id %u, expected %u", s->pk.id,
                       id);
  if (rc == TN_EPROTO && s->pk.cmd != cmd)
    return tn_dev_fail(d, rc,
                       "lx16a: id %u: reply to command %u, expected "
                       "%u",
                       id, s->pk.cmd, cmd);
  return tn_dev_fail(d, rc, "lx16a: id %u: %s", id, tn_strerror(rc));
}

static int lx_open(tn_dev *d) {
  lx *s = tn_dev_priv(d);
  static const char *const moves[] = {"immediate", "synced", NULL};
  int rc = tn_bus_opt_choice(d, "move", moves, 0, &s->synced);
  if (rc < 0)
    return rc;
  if ((rc = tn_bus_check_channels(d)) < 0)
    return rc;
  /* lx16a.md states no turnaround; the rig may say what its servos take. */
  long delay_us;
  if ((rc = tn_dev_option_int(d, "return_delay_us", 0, 100000, 0, &delay_us)) <
      0)
    return rc;
  tn_dev_return_delay_set(d, delay_us * TN_NS_PER_US);
  tn_bus_rx_init(&s->rx, tn_lx_frame_find, valid);
  return 0;
}

static int lx_set_torque(tn_dev *d, int ch, int on) {
  lx *s = tn_dev_priv(d);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = first; i < last; i++) {
    uint8_t id = (uint8_t)tn_dev_channel_get(d, i)->id;
    int rc = send(d, tn_lx_load_write_encode(s->tx, sizeof s->tx, id, on));
    if (rc < 0)
      return rc;
    s->torque_on[i] = (uint8_t)(on != 0);
  }
  return 0;
}

static int lx_write_targets(tn_dev *d, const int *ch, const double *angle_rad,
                            int n, tn_ns move_ns) {
  lx *s = tn_dev_priv(d);
  /* Rounded to the nearest ms; longer than the servo allows means "as
   * slowly as it can", not an error. */
  tn_ns ms = (move_ns + TN_NS_PER_MS / 2) / TN_NS_PER_MS;
  uint16_t time_ms =
      (uint16_t)(ms > TN_LX_TIME_MAX_MS ? TN_LX_TIME_MAX_MS : ms);
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    long v;
    int rc = tn_bus_encode(d, c, angle_rad[i], 0, TN_LX_POS_MAX, &v);
    if (rc < 0)
      return rc;
    int k =
        s->synced
            ? tn_lx_move_time_wait_write_encode(
                  s->tx, sizeof s->tx, (uint8_t)c->id, (uint16_t)v, time_ms)
            : tn_lx_move_time_write_encode(s->tx, sizeof s->tx, (uint8_t)c->id,
                                           (uint16_t)v, time_ms);
    if ((rc = send(d, k)) < 0)
      return rc;
  }
  if (s->synced)
    return send(
        d, tn_lx_move_start_encode(s->tx, sizeof s->tx, TN_LX_BROADCAST_ID));
  return 0;
}

static int lx_read_positions(tn_dev *d, const int *ch, double *angle_rad,
                             int n) {
  lx *s = tn_dev_priv(d);
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    int rc = query(d, (uint8_t)c->id, TN_LX_POS_READ, 2);
    if (rc < 0)
      return rc;
    /* Signed: a servo pushed past its end reads below 0. */
    angle_rad[i] = tn_dev_channel_decode(c, tn_lx_get_s16(s->pk.params));
  }
  return 0;
}

/* The health poll of one servo: LOAD_OR_UNLOAD_READ, 6 bytes out and 7
 * back (see the file comment for why not LED_ERROR_READ). */
static int lx_read_status(tn_dev *d, int ch, tn_dev_status *out) {
  lx *s = tn_dev_priv(d);
  int first = ch < 0 ? 0 : ch, last = ch < 0 ? tn_dev_n_channels(d) : ch + 1;
  for (int i = first; i < last; i++) {
    uint8_t id = (uint8_t)tn_dev_channel_get(d, i)->id;
    int rc = query(d, id, TN_LX_LOAD_OR_UNLOAD_READ, 1);
    if (rc < 0)
      return rc;
    tn_dev_status_add(d, i, out, 0, s->pk.params[0] != 0, s->torque_on[i]);
  }
  return 0;
}

static const char *lx_error_bit_name(int bit) {
  return bit == TN_DEV_FAULT_TORQUE_OFF_BIT
             ? "unloaded (an alarm: over-temperature, over-voltage or locked "
               "rotor; or a reset after a brown-out)"
             : NULL;
}

static int lx_ping(tn_dev *d, int id, tn_dev_info *out) {
  lx *s = tn_dev_priv(d);
  if (id < 0)
    return tn_dev_fail(d, TN_EINVAL, "lx16a: ping needs a servo id");
  int rc = query(d, (uint8_t)id, TN_LX_ID_READ, 1);
  if (rc < 0)
    return rc;
  if (s->pk.params[0] != id)
    return tn_dev_fail(d, TN_EBADID, "lx16a: id %d says it is %u", id,
                       s->pk.params[0]);
  /* The protocol names no model and no firmware; the supply voltage is
   * what tells a live servo from a dead one on the bench. */
  if ((rc = query(d, (uint8_t)id, TN_LX_VIN_READ, 2)) < 0)
    return rc;
  out->id = id;
  out->model_number = 0;
  snprintf(out->model, sizeof out->model, "LX-16A-compatible (%.2f V)",
           tn_lx_get_u16(s->pk.params) / 1000.0);
  out->firmware[0] = '\0';
  return 0;
}

static int lx_wire(const tn_dev *d, int n, unsigned flags, tn_dev_wire *w) {
  const lx *s = tn_dev_priv_const(d);
  if (flags & TN_DEV_WIRE_STATUS) {
    w->tx_bytes = 6; /* LOAD_OR_UNLOAD_READ */
    w->rx_bytes = 7;
    w->frames = 1;
    w->replies = 1;
    return 0;
  }
  w->tx_bytes = 10 * (size_t)n + (s->synced ? 6 : 0);
  w->frames = n + (s->synced ? 1 : 0);
  if (flags & TN_DEV_WIRE_READBACK) {
    w->tx_bytes += 6 * (size_t)n;
    w->rx_bytes += 8 * (size_t)n;
    w->frames += n;
    w->replies += n;
  }
  return 0;
}

const tn_dev_ops tn_drv_lx16a = {
    .name = "lx16a",
    .description = "Hiwonder/LewanSoul LX-16A bus servos (timed moves, one "
                   "frame per joint)",
    .caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_TORQUE |
            TN_DEV_CAP_PING | TN_DEV_CAP_MOVE_TIME | TN_DEV_CAP_BUS_IDS,
    .priv_size = sizeof(lx),
    .max_id = TN_LX_MAX_ID,
    .max_batch = 1,
    .max_frame = TN_LX_MAX_FRAME,
    .line_default = {.baud = 115200,
                     .data_bits = 8,
                     .stop_bits = 1,
                     .parity = TN_PARITY_NONE},
    /* The margin beyond wire time (device.c says why 3). */
    .timeout_ms = 3,
    .options = options,
    .open = lx_open,
    .set_torque = lx_set_torque,
    .write_targets = lx_write_targets,
    .read_positions = lx_read_positions,
    .read_status = lx_read_status,
    .error_bit_name = lx_error_bit_name,
    .fault_mask = TN_DEV_FAULT_TORQUE_OFF,
    .ping = lx_ping,
    .wire = lx_wire,
};
