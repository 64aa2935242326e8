/* The driver a new one starts from: copy it to drv_<name>.c, rename the
 * table to tn_drv_<name>, replace the protocol, and add TN_DRIVER(<name>) to
 * drivers.def once it compiles. It is a complete, working driver for a
 * deliberately tiny ASCII protocol, so every slot shown here runs as it
 * stands (tests/hw/test_template.c drives it over a pty):
 *
 *   host -> device  "T<id>=<value>\n" ...   move (several in one write)
 *   host -> device  "P<id>\n"               ask a position
 *   device -> host  "<value>\n"             the answer
 *   host -> device  "V\n"                   identify
 *   device -> host  "<model> <firmware>\n"
 *
 * It is not listed in drivers.def, so tendon never offers it; open it with
 * tn_dev_open_with(&tn_drv_template, ...). Protocol work that is more than
 * a few lines belongs in <name>_proto.c/.h (pure encoders and decoders, fuzz
 * target per decoder), as maestro_proto.c does; the driver decides which
 * frames to send. Slots the device cannot do are left NULL: the wrappers
 * answer TN_ENOTSUP for them. */
#define TN_LOG_TAG "drv.template"
#include "hw/device.h"

#include "core/err.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Driver state lives in the device's own allocation (priv_size). */
typedef struct template_priv {
  long max_value; /* the protocol's range, from the "max_value" option */
} template_priv;

/* Every option the driver reads; tn_dev_open rejects any other key. */
static const char *const options[] = {"max_value", NULL};

static int template_open(tn_dev *d) {
  template_priv *p = tn_dev_priv(d);
  int rc = tn_dev_option_int(d, "max_value", 1, 1000000, 4095, &p->max_value);
  if (rc < 0)
    return rc;
  /* Check the channel table against what the protocol can carry, with a
   * message that names the channel. */
  for (int i = 0; i < tn_dev_n_channels(d); i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, i);
    if (c->min < 0 || c->max > (double)p->max_value)
      return tn_dev_fail(d, TN_EINVAL, "channel %d: limits %g..%g outside "
                         "the protocol's 0..%ld", i, c->min, c->max,
                         p->max_value);
  }
  return 0;
}

static int template_write_targets(tn_dev *d, const int *ch,
                                  const double *angle_rad, int n,
                                  tn_ns move_ns) {
  char buf[256 * 16];
  size_t k = 0;
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    long v;
    /* The one rule every driver keeps: convert with the calibration and
     * clamp to the channel's limits before anything goes on the wire. */
    int r = tn_dev_channel_encode(c, angle_rad[i], &v);
    if (r < 0)
      return r;
    if (r == 1)
      tn_dev_count_clamped(d);
    int w = snprintf(buf + k, sizeof buf - k, "T%d=%ld\n", c->id, v);
    if (w < 0 || (size_t)w >= sizeof buf - k)
      return tn_dev_fail(d, TN_ELIMIT, "template: frame too long");
    k += (size_t)w;
  }
  /* One write for the whole batch: fewer syscalls and no gaps on the wire. */
  return tn_dev_xfer(d, (const uint8_t *)buf, k, NULL, 0);
}

/* A reply of digits and '\n' into *value; the error kinds the wrappers
 * count: TN_ESHORT (no newline yet), TN_EPROTO (not a number). */
static int parse_value(const uint8_t *rx, int n, long *value) {
  if (n < 2 || rx[n - 1] != '\n')
    return TN_ESHORT;
  char tmp[32];
  if (n - 1 >= (int)sizeof tmp)
    return TN_ELONG;
  memcpy(tmp, rx, (size_t)(n - 1));
  tmp[n - 1] = '\0';
  char *end;
  long v = strtol(tmp, &end, 10);
  if (end == tmp || *end)
    return TN_EPROTO;
  *value = v;
  return 0;
}

static int template_read_positions(tn_dev *d, const int *ch,
                                   double *angle_rad, int n) {
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, ch ? ch[i] : i);
    char q[16];
    int len = snprintf(q, sizeof q, "P%d\n", c->id);
    /* Flush first: a late answer to an abandoned request must not be taken
     * for this one. */
    int rc = tn_link_flush(tn_dev_link(d));
    if (rc < 0)
      return rc;
    if ((rc = tn_dev_xfer(d, (const uint8_t *)q, (size_t)len, NULL, 0)) < 0)
      return rc;
    uint8_t rx[32];
    int got = tn_dev_read_reply(d, rx, sizeof rx);
    if (got < 0)
      return got;
    long v;
    if ((rc = parse_value(rx, got, &v)) < 0)
      return tn_dev_fail(d, rc, "template: bad position reply from id %d",
                         c->id);
    tn_dev_count_reply(d);
    angle_rad[i] = tn_dev_channel_decode(c, (double)v);
  }
  return 0;
}

static int template_ping(tn_dev *d, int id, tn_dev_info *out) {
  int rc = tn_link_flush(tn_dev_link(d));
  if (rc < 0)
    return rc;
  if ((rc = tn_dev_xfer(d, (const uint8_t *)"V\n", 2, NULL, 0)) < 0)
    return rc;
  uint8_t rx[96];
  int got = tn_dev_read_reply(d, rx, sizeof rx - 1);
  if (got < 0)
    return got;
  if (rx[got - 1] != '\n')
    return tn_dev_fail(d, TN_ESHORT, "template: identity without newline");
  rx[got - 1] = '\0';
  char *sp = strchr((char *)rx, ' ');
  if (!sp)
    return tn_dev_fail(d, TN_EPROTO, "template: identity '%s' has no "
                       "firmware part", (char *)rx);
  *sp = '\0';
  tn_dev_count_reply(d);
  if (snprintf(out->model, sizeof out->model, "%s", (char *)rx) >=
          (int)sizeof out->model ||
      snprintf(out->firmware, sizeof out->firmware, "%s", sp + 1) >=
          (int)sizeof out->firmware)
    return tn_dev_fail(d, TN_ELONG, "template: identity too long");
  out->id = id;
  return 0;
}

/* Wire bytes without touching the device: build the same text the write
 * would (worst case: values of the protocol's full width). */
static int template_wire(const tn_dev *d, int n, unsigned flags,
                         tn_dev_wire *out) {
  const template_priv *p = tn_dev_priv_const(d);
  if (n < 1 || n > tn_dev_n_channels(d))
    return TN_EINVAL;
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, i);
    char tmp[32];
    out->tx_bytes +=
        (size_t)snprintf(tmp, sizeof tmp, "T%d=%ld\n", c->id, p->max_value);
    if (flags & TN_DEV_WIRE_READBACK) {
      out->tx_bytes += (size_t)snprintf(tmp, sizeof tmp, "P%d\n", c->id);
      out->rx_bytes += (size_t)snprintf(tmp, sizeof tmp, "%ld\n",
                                        p->max_value);
      out->frames++;
      out->replies++;
    }
  }
  out->frames++;
  return 0;
}

const tn_dev_ops tn_drv_template = {
    .name = "template",
    .description = "starting point for new drivers (tiny ASCII protocol)",
    .caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_BATCH | TN_DEV_CAP_PING,
    .priv_size = sizeof(template_priv),
    .max_id = 99,
    .max_batch = 100,
    .max_frame = 16,
    .line_default = {.baud = 115200, .data_bits = 8, .stop_bits = 1,
                     .parity = TN_PARITY_NONE},
    /* The response margin beyond the computed wire time of request and
     * reply (tn_dev_reply_deadline); device.c says why 3 ms. A device
     * with a turnaround of its own says so at open with
     * tn_dev_return_delay_set. */
    .timeout_ms = 3,
    .options = options,
    .open = template_open,
    .close = NULL,
    .set_torque = NULL,
    .write_targets = template_write_targets,
    .set_speed = NULL,
    .set_accel = NULL,
    .read_positions = template_read_positions,
    .read_status = NULL,
    .error_bit_name = NULL,
    .ping = template_ping,
    .arm_watchdog = NULL,
    .go_home = NULL,
    .wire = template_wire,
};
