/* The device front end: opening a driver from configuration, the channel
 * calibration (encode = round and clamp, decode), the tn_dev_* wrappers that
 * check arguments and optional slots and count errors by kind, and the
 * transaction helpers drivers share. No protocol lives here. */
#define TN_LOG_TAG "dev"
#include "hw/device.h"

#include "core/alloc.h"
#include "core/err.h"

#include <math.h>
#include <stdalign.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_CHANNELS 256

/* The response margin when the rig gives no timeout_ms: how late beyond
 * its computed time (wire time of request and reply, the device's return
 * delay, the transport's latency) a reply may still come. 3 ms covers a
 * full-speed USB frame (1 ms: a CDC-ACM reply waits for the next IN token)
 * and the 1-2 ms a host thread may wait for a CPU on a busy machine, while
 * a failed transaction and its retry still fit a 20 ms tick (50 Hz) beside
 * the tick's writes: a 20-servo Dynamixel Sync Read at 1 Mbit/s is 3.3 ms
 * of wire, so try + retry = 2 x 6.3 ms. The old fixed 50 ms outlasted
 * every tick, so no timeout was ever retried. */
#define DEFAULT_MARGIN_MS 3

struct tn_dev {
  const tn_dev_ops *ops;
  const tn_hw_device_config *cfg;
  tn_link *link;
  tn_dev_channel *ch;
  int n_ch;
  unsigned caps;
  tn_ns timeout_ns;
  tn_ns interbyte_ns;
  tn_dev_stats stats;
  tn_ns deadline_cap; /* 0: none */
  tn_ns return_delay_ns;
  size_t last_tx_len; /* bytes of the last frame tn_dev_xfer sent */
  tn_ns wire_free_at; /* when the bytes written so far have left the wire
                         (the OS takes them at once; the UART sends them at
                         the line rate) */
  uint32_t pending_faults;
  int pending_ch;
  char errmsg[192];
  alignas(max_align_t) unsigned char priv[];
};

/* ---- error kinds ----------------------------------------------------------- */

const char *tn_dev_err_kind_name(int kind) {
  static const char *const names[] = {
#define TN_DEV_ERR_NAME(name, text) text,
      TN_DEV_ERR_KINDS(TN_DEV_ERR_NAME)
#undef TN_DEV_ERR_NAME
  };
  if (kind < 0 || kind >= TN_DEV_ERR_COUNT)
    return "unknown";
  return names[kind];
}

int tn_dev_err_kind_of(int err) {
  switch (err) {
  case TN_ETIMEOUT:
    return TN_DEV_ERR_TIMEOUT;
  case TN_ECRC:
    return TN_DEV_ERR_CRC;
  case TN_ESHORT:
    return TN_DEV_ERR_SHORT;
  case TN_ELONG:
    return TN_DEV_ERR_LONG;
  case TN_EBADID:
    return TN_DEV_ERR_BADID;
  case TN_EDEVICE:
    return TN_DEV_ERR_DEVICE;
  case TN_EPROTO:
  case TN_EPARSE:
    return TN_DEV_ERR_PROTO;
  case TN_EGONE:
  case TN_ECLOSED:
    return TN_DEV_ERR_GONE;
  case TN_EIO:
  case TN_EACCESS:
  case TN_EBUSY:
  case TN_EINTR:
  case TN_EAGAIN:
    return TN_DEV_ERR_IO;
  default:
    return -1;
  }
}

static int count(tn_dev *d, int rc) {
  if (rc < 0) {
    int k = tn_dev_err_kind_of(rc);
    if (k >= 0)
      d->stats.err[k]++;
  }
  return rc;
}

int tn_dev_fail(tn_dev *d, int code, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  if (vsnprintf(d->errmsg, sizeof d->errmsg, fmt, ap) < 0)
    d->errmsg[0] = '\0';
  va_end(ap);
  return code;
}

/* ---- calibration ------------------------------------------------------------ */

int tn_dev_channel_encode(const tn_dev_channel *c, double angle_rad,
                          long *out) {
  if (!isfinite(angle_rad))
    return TN_EINVAL;
  double lo = ceil(c->min), hi = floor(c->max);
  double v = nearbyint(c->zero + angle_rad * c->units_per_rad);
  int clamped = 0;
  /* Compare as doubles before converting: an angle of 1e300 must clamp, not
   * overflow the conversion to long. !(v >= lo) also catches NaN from
   * inf * 0 style inputs that slipped past isfinite. */
  if (!(v >= lo)) {
    v = lo;
    clamped = 1;
  } else if (v > hi) {
    v = hi;
    clamped = 1;
  }
  *out = (long)v;
  return clamped;
}

double tn_dev_channel_decode(const tn_dev_channel *c, double units) {
  return (units - c->zero) / c->units_per_rad;
}

/* ---- open / close ------------------------------------------------------------ */

static void set_msg(char *errmsg, size_t errlen, const char *msg) {
  if (errmsg && errlen)
    snprintf(errmsg, errlen, "%s", msg);
}

static int check_options(const tn_hw_device_config *cfg, const tn_dev_ops *ops,
                         char *msg, size_t n) {
  for (int i = 0; i < cfg->n_options; i++) {
    const char *k = cfg->options[i].key;
    if (!k || !cfg->options[i].value) {
      snprintf(msg, n, "option %d has no key or value", i + 1);
      return TN_EINVAL;
    }
    int ok = !strcmp(k, "timeout_ms") || !strcmp(k, "interbyte_ms");
    for (int j = 0; ops->options && ops->options[j]; j++)
      ok |= !strcmp(k, ops->options[j]);
    if (!ok) {
      int w = snprintf(msg, n, "unknown option '%s' for driver %s (known: "
                       "timeout_ms, interbyte_ms", k, ops->name);
      for (int j = 0; ops->options && ops->options[j] && w >= 0 &&
                      (size_t)w < n;
           j++)
        w += snprintf(msg + w, n - (size_t)w, ", %s", ops->options[j]);
      if (w >= 0 && (size_t)w < n)
        snprintf(msg + w, n - (size_t)w, ")");
      return TN_EINVAL;
    }
  }
  return 0;
}

int tn_dev_open(const tn_hw_device_config *cfg, const tn_dev_channel *channels,
                int n_channels, tn_dev **out, char *errmsg, size_t errlen) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!cfg || !cfg->driver) {
    set_msg(errmsg, errlen, "no driver named");
    return TN_EINVAL;
  }
  const tn_dev_ops *ops = tn_dev_driver_find(cfg->driver);
  if (!ops) {
    char m[128];
    snprintf(m, sizeof m, "unknown driver '%s'", cfg->driver);
    set_msg(errmsg, errlen, m);
    return TN_ENOENT;
  }
  tn_link *link = NULL;
  tn_link_err le;
  int rc = tn_link_open(cfg->uri, &ops->line_default, 2000, &link, &le);
  if (rc < 0) {
    set_msg(errmsg, errlen, le.msg);
    return rc;
  }
  return tn_dev_open_on(cfg, link, channels, n_channels, out, errmsg, errlen);
}

int tn_dev_open_on(const tn_hw_device_config *cfg, tn_link *link,
                   const tn_dev_channel *channels, int n_channels,
                   tn_dev **out, char *errmsg, size_t errlen) {
  const tn_dev_ops *ops = cfg && cfg->driver ? tn_dev_driver_find(cfg->driver)
                                             : NULL;
  return tn_dev_open_with(ops, cfg, link, channels, n_channels, out, errmsg,
                          errlen);
}

int tn_dev_open_with(const tn_dev_ops *ops, const tn_hw_device_config *cfg,
                     tn_link *link, const tn_dev_channel *channels,
                     int n_channels, tn_dev **out, char *errmsg,
                     size_t errlen) {
  char m[192] = "";
  int rc = 0;
  if (!out || !cfg) {
    tn_link_close(link);
    return TN_EINVAL;
  }
  *out = NULL;
  if (ops && (!ops->open || !ops->write_targets || !ops->wire)) {
    snprintf(m, sizeof m, "driver %s lacks a required slot", ops->name);
    rc = TN_EINVAL;
    goto fail;
  }
  if (!link || !ops) {
    snprintf(m, sizeof m, "%s", !link ? "no link" : "unknown driver");
    rc = !link ? TN_EINVAL : TN_ENOENT;
    goto fail;
  }
  if ((rc = check_options(cfg, ops, m, sizeof m)) < 0)
    goto fail;
  if (n_channels < 1 || n_channels > MAX_CHANNELS || !channels) {
    snprintf(m, sizeof m, "%d channels (expected 1..%d)", n_channels,
             MAX_CHANNELS);
    rc = TN_EINVAL;
    goto fail;
  }
  for (int i = 0; i < n_channels; i++) {
    const tn_dev_channel *c = &channels[i];
    const char *why = NULL;
    if (c->id < 0 || c->id > ops->max_id)
      why = "id out of range";
    else if (!isfinite(c->units_per_rad) || c->units_per_rad == 0)
      why = "units_per_rad must be finite and non-zero";
    else if (!isfinite(c->zero) || !isfinite(c->min) || !isfinite(c->max))
      why = "zero, min and max must be finite";
    else if (c->min > c->max || ceil(c->min) > floor(c->max))
      why = "min is above max (no whole device value between them)";
    if (why) {
      snprintf(m, sizeof m, "channel %d (id %d): %s (ids 0..%d for %s)", i,
               c->id, why, ops->max_id, ops->name);
      rc = TN_EINVAL;
      goto fail;
    }
  }
  size_t priv = (ops->priv_size + alignof(max_align_t) - 1) &
                ~(alignof(max_align_t) - 1);
  size_t chbytes = (size_t)n_channels * sizeof(tn_dev_channel);
  tn_dev *d = tn_calloc(1, sizeof *d + priv + chbytes);
  if (!d) {
    snprintf(m, sizeof m, "out of memory");
    rc = TN_ENOMEM;
    goto fail;
  }
  d->ops = ops;
  d->cfg = cfg;
  d->link = link;
  d->ch = (tn_dev_channel *)(void *)(d->priv + priv);
  memcpy(d->ch, channels, chbytes);
  d->n_ch = n_channels;
  d->caps = ops->caps;
  long v;
  if ((rc = tn_dev_option_int(
           d, "timeout_ms", 1, 60000,
           ops->timeout_ms > 0 ? ops->timeout_ms : DEFAULT_MARGIN_MS, &v)) < 0)
    goto fail_dev;
  d->timeout_ns = v * TN_NS_PER_MS;
  tn_ns bt = tn_link_byte_time_ns(link);
  tn_ns ib = 20 * bt > 2 * TN_NS_PER_MS ? 20 * bt : 2 * TN_NS_PER_MS;
  if ((rc = tn_dev_option_int(d, "interbyte_ms", 1, 10000,
                              (long)((ib + TN_NS_PER_MS - 1) / TN_NS_PER_MS),
                              &v)) < 0)
    goto fail_dev;
  d->interbyte_ns = tn_hw_config_option(cfg, "interbyte_ms") ? v * TN_NS_PER_MS
                                                             : ib;
  if ((rc = ops->open(d)) < 0)
    goto fail_dev;
  *out = d;
  return 0;
fail_dev:
  snprintf(m, sizeof m, "%s", d->errmsg[0] ? d->errmsg : tn_strerror(rc));
  tn_free(d);
fail:
  if (errmsg && errlen)
    snprintf(errmsg, errlen, "%s%s%s", cfg && cfg->name ? cfg->name : "",
             cfg && cfg->name ? ": " : "", m);
  tn_link_close(link);
  return rc;
}

void tn_dev_close(tn_dev *d) {
  if (!d)
    return;
  if (d->ops->close)
    d->ops->close(d);
  tn_link_close(d->link);
  tn_free(d);
}

/* ---- wrappers ---------------------------------------------------------------- */

static int check_ch(const tn_dev *d, int ch, int allow_all) {
  if (ch < 0)
    return allow_all ? 0 : TN_EINVAL;
  return ch < d->n_ch ? 0 : TN_EINVAL;
}

static int check_list(const tn_dev *d, const int *ch, int n) {
  if (n < 1 || n > d->n_ch)
    return TN_EINVAL;
  for (int i = 0; ch && i < n; i++)
    if (ch[i] < 0 || ch[i] >= d->n_ch)
      return TN_EINVAL;
  return 0;
}

int tn_dev_set_torque(tn_dev *d, int ch, int on) {
  if (!d || check_ch(d, ch, 1))
    return TN_EINVAL;
  if (!d->ops->set_torque)
    return TN_ENOTSUP;
  return count(d, d->ops->set_torque(d, ch, on != 0));
}

int tn_dev_write_targets(tn_dev *d, const int *ch, const double *angle_rad,
                         int n, tn_ns move_ns) {
  if (!d || !angle_rad || check_list(d, ch, n) || move_ns < 0)
    return TN_EINVAL;
  for (int i = 0; i < n; i++)
    if (!isfinite(angle_rad[i]))
      return TN_EINVAL;
  return count(d, d->ops->write_targets(d, ch, angle_rad, n, move_ns));
}

int tn_dev_set_speed(tn_dev *d, int ch, double speed_rad_s) {
  if (!d || check_ch(d, ch, 1) || !isfinite(speed_rad_s) || speed_rad_s < 0)
    return TN_EINVAL;
  if (!d->ops->set_speed)
    return TN_ENOTSUP;
  return count(d, d->ops->set_speed(d, ch, speed_rad_s));
}

int tn_dev_set_accel(tn_dev *d, int ch, double accel_rad_s2) {
  if (!d || check_ch(d, ch, 1) || !isfinite(accel_rad_s2) || accel_rad_s2 < 0)
    return TN_EINVAL;
  if (!d->ops->set_accel)
    return TN_ENOTSUP;
  return count(d, d->ops->set_accel(d, ch, accel_rad_s2));
}

int tn_dev_read_positions(tn_dev *d, const int *ch, double *angle_rad, int n) {
  if (!d || !angle_rad || check_list(d, ch, n))
    return TN_EINVAL;
  if (!d->ops->read_positions)
    return TN_ENOTSUP;
  return count(d, d->ops->read_positions(d, ch, angle_rad, n));
}

int tn_dev_read_status(tn_dev *d, int ch, tn_dev_status *out) {
  if (!d || !out || check_ch(d, ch, 1))
    return TN_EINVAL;
  if (!d->ops->read_status)
    return TN_ENOTSUP;
  out->error_bits = 0;
  out->moving = -1;
  out->torque = -1;
  int rc = count(d, d->ops->read_status(d, ch, out));
  if (rc == 0) {
    /* Drivers report each channel's bits as they read them; this catches
     * what a driver did not attribute (-1: the device). */
    tn_dev_report_error_bits(d, ch, out->error_bits);
    if (out->error_bits)
      d->stats.err[TN_DEV_ERR_DEVICE]++;
  }
  return rc;
}

int tn_dev_ping(tn_dev *d, int id, tn_dev_info *out) {
  if (!d || !out || id > 253)
    return TN_EINVAL;
  if (!d->ops->ping)
    return TN_ENOTSUP;
  memset(out, 0, sizeof *out);
  out->id = id;
  return count(d, d->ops->ping(d, id, out));
}

int tn_dev_arm_watchdog(tn_dev *d, tn_ns timeout_ns) {
  if (!d || timeout_ns < 0)
    return TN_EINVAL;
  if (!d->ops->arm_watchdog)
    return TN_ENOTSUP;
  return count(d, d->ops->arm_watchdog(d, timeout_ns));
}

int tn_dev_go_home(tn_dev *d) {
  if (!d)
    return TN_EINVAL;
  if (!d->ops->go_home)
    return TN_ENOTSUP;
  return count(d, d->ops->go_home(d));
}

int tn_dev_wire_get(const tn_dev *d, int n, unsigned flags, tn_dev_wire *out) {
  if (!d || !out || n < 1)
    return TN_EINVAL;
  memset(out, 0, sizeof *out);
  return d->ops->wire(d, n, flags, out);
}

tn_ns tn_dev_wire_time_ns(const tn_dev *d, const tn_dev_wire *w) {
  tn_ns bt = tn_link_byte_time_ns(d->link);
  return bt * (tn_ns)(w->tx_bytes + w->rx_bytes);
}

int tn_dev_error_bits_describe(const tn_dev *d, uint32_t bits, char *buf,
                               size_t n) {
  int w = 0;
  if (n)
    buf[0] = '\0';
  for (int b = 0; b < 32; b++) {
    if (!(bits & (UINT32_C(1) << b)))
      continue;
    const char *name = d->ops->error_bit_name ? d->ops->error_bit_name(b)
                                              : NULL;
    char tmp[16];
    if (!name) {
      snprintf(tmp, sizeof tmp, "bit %d", b);
      name = tmp;
    }
    size_t off = (size_t)w < n ? (size_t)w : n;
    int k = snprintf(buf + off, n - off, "%s%s", w ? ", " : "", name);
    if (k < 0)
      return k;
    w += k;
  }
  return w;
}

/* ---- accessors ----------------------------------------------------------------- */

unsigned tn_dev_caps(const tn_dev *d) { return d->caps; }
const tn_dev_ops *tn_dev_get_ops(const tn_dev *d) { return d->ops; }
void tn_dev_stats_get(const tn_dev *d, tn_dev_stats *out) {
  *out = d->stats;
}
const char *tn_dev_errmsg(const tn_dev *d) { return d->errmsg; }
void *tn_dev_priv(tn_dev *d) { return d->priv; }
const void *tn_dev_priv_const(const tn_dev *d) { return d->priv; }
tn_link *tn_dev_link(tn_dev *d) { return d->link; }
const tn_link *tn_dev_link_const(const tn_dev *d) { return d->link; }
const tn_hw_device_config *tn_dev_config(const tn_dev *d) { return d->cfg; }
const tn_dev_channel *tn_dev_channel_get(const tn_dev *d, int index) {
  return index >= 0 && index < d->n_ch ? &d->ch[index] : NULL;
}
int tn_dev_n_channels(const tn_dev *d) { return d->n_ch; }
tn_ns tn_dev_timeout_ns(const tn_dev *d) { return d->timeout_ns; }
tn_ns tn_dev_interbyte_ns(const tn_dev *d) { return d->interbyte_ns; }
void tn_dev_caps_set(tn_dev *d, unsigned caps) { d->caps = caps & d->ops->caps; }
void tn_dev_count_frame(tn_dev *d) { d->stats.frames_tx++; }
void tn_dev_count_reply(tn_dev *d) { d->stats.replies++; }
void tn_dev_count_clamped(tn_dev *d) { d->stats.err[TN_DEV_ERR_CLAMPED]++; }
void tn_dev_set_error_bits(tn_dev *d, uint32_t bits) {
  d->stats.last_error_bits = bits;
}
uint32_t tn_dev_fault_mask(const tn_dev *d) {
  return d->ops->fault_mask ? d->ops->fault_mask : UINT32_MAX;
}
void tn_dev_report_error_bits(tn_dev *d, int ch, uint32_t bits) {
  d->stats.last_error_bits = bits;
  bits &= tn_dev_fault_mask(d);
  if (!bits)
    return;
  if (!d->pending_faults)
    d->pending_ch = ch;
  d->pending_faults |= bits;
}
void tn_dev_status_add(tn_dev *d, int ch, tn_dev_status *out, uint32_t bits,
                       int torque, int torque_on) {
  if (torque_on && !torque)
    bits |= TN_DEV_FAULT_TORQUE_OFF;
  if (bits)
    tn_dev_report_error_bits(d, ch, bits);
  out->error_bits |= bits;
  out->torque = out->torque == 0 ? 0 : torque;
}
uint32_t tn_dev_faults_take(tn_dev *d, int *channel) {
  uint32_t b = d->pending_faults;
  if (channel)
    *channel = b ? d->pending_ch : -1;
  d->pending_faults = 0;
  d->pending_ch = -1;
  return b;
}
tn_ns tn_dev_now(const tn_dev *d) { return tn_link_now(d->link); }
void tn_dev_set_deadline(tn_dev *d, tn_ns deadline) {
  d->deadline_cap = deadline > 0 ? deadline : 0;
}
tn_ns tn_dev_deadline_get(const tn_dev *d) { return d->deadline_cap; }

/* ---- deadlines ----------------------------------------------------------- */

void tn_dev_return_delay_set(tn_dev *d, tn_ns delay_ns) {
  d->return_delay_ns = delay_ns > 0 ? delay_ns : 0;
}
tn_ns tn_dev_return_delay_ns(const tn_dev *d) {
  return d->return_delay_ns;
}
tn_ns tn_dev_reply_wait_ns(const tn_dev *d) {
  return d->return_delay_ns + tn_link_latency_ns(d->link);
}

tn_ns tn_dev_deadline_capped(const tn_dev *d, tn_ns deadline) {
  return d->deadline_cap && deadline > d->deadline_cap ? d->deadline_cap
                                                       : deadline;
}

tn_ns tn_dev_reply_deadline(const tn_dev *d, size_t tx_bytes,
                            size_t rx_bytes) {
  tn_ns bt = tn_link_byte_time_ns(d->link), now = tn_dev_now(d);
  /* The request leaves the wire behind whatever was written before it and
   * is still being sent (a batch of targets just handed to the OS): the
   * reply cannot start earlier. */
  tn_ns out = bt * (tn_ns)tx_bytes, queued = d->wire_free_at - now;
  /* More than a serial driver's output buffer (4 KiB) cannot be queued:
   * such a value comes from another clock (the link's was set after a
   * write) and means nothing. */
  if (queued > out && queued <= bt * 4096)
    out = queued;
  tn_ns t = now + out + bt * (tn_ns)rx_bytes + tn_dev_reply_wait_ns(d) +
            d->timeout_ns;
  return tn_dev_deadline_capped(d, t);
}

/* A write hands its bytes to the OS at once unless the OS buffer is full;
 * then it may take their wire time, and the margin on top. */
static tn_ns write_deadline(const tn_dev *d, size_t tx_bytes) {
  tn_ns bt = tn_link_byte_time_ns(d->link);
  return tn_dev_deadline_capped(d, tn_dev_now(d) + bt * (tn_ns)tx_bytes +
                                       tn_link_latency_ns(d->link) +
                                       d->timeout_ns);
}

static int no_reply(tn_dev *d, tn_ns waited) {
  if (d->deadline_cap && tn_dev_now(d) >= d->deadline_cap)
    return tn_dev_fail(d, TN_ETIMEOUT,
                       "%s: no reply before the tick's "
                       "deadline (%.1f ms)",
                       tn_link_uri_text(d->link), (double)waited / 1e6);
  return tn_dev_fail(d, TN_ETIMEOUT, "%s: no reply within %.1f ms",
                     tn_link_uri_text(d->link), (double)waited / 1e6);
}

/* ---- presence check ------------------------------------------------------ */

static const char *check_hint(int rc) {
  switch (rc) {
  case TN_ETIMEOUT:
    return "wrong port or baud, no power, or no return line?";
  case TN_ECRC:
  case TN_EPROTO:
  case TN_ESHORT:
  case TN_ELONG:
    return "something answers but garbled: wrong baud or protocol, or noise "
           "on the line?";
  case TN_EBADID:
    return "another id answered: two servos sharing an id, or ids not as "
           "the rig says?";
  case TN_EDEVICE:
    return "the device answered with an error";
  default:
    return "is the device still connected?";
  }
}

/* "on serial:/dev/ttyUSB0 at 1000000 baud" (the baud only for links that
 * have a line). */
static void where(const tn_dev *d, char *buf, size_t n) {
  uint32_t baud = tn_link_line(d->link)->baud;
  if (baud)
    snprintf(buf, n, "on %s at %u baud", tn_link_uri_text(d->link),
             (unsigned)baud);
  else
    snprintf(buf, n, "on %s", tn_link_uri_text(d->link));
}

/* The device's last message without the "<uri>: " it may begin with (the
 * check's message names the port already). */
static const char *reason(const tn_dev *d, int rc) {
  const char *m = d->errmsg;
  const char *uri = tn_link_uri_text(d->link);
  size_t k = strlen(uri);
  if (!m[0])
    return tn_strerror(rc);
  if (!strncmp(m, uri, k) && m[k] == ':' && m[k + 1] == ' ')
    return m + k + 2;
  return m;
}

/* A failure of ping rc stops the check at once when no other id could
 * answer either: the port itself failed. */
static int port_failed(int rc) {
  return rc == TN_EGONE || rc == TN_ECLOSED || rc == TN_EIO ||
         rc == TN_EACCESS || rc == TN_ENOMEM || rc == TN_EINVAL;
}

/* One lost or damaged reply does not make a device missing: a ping is
 * asked up to CHECK_TRIES times before the id is called absent (unless the
 * port itself failed). */
#define CHECK_TRIES 3
static int ping_retried(tn_dev *d, int id, tn_dev_info *info) {
  int rc = TN_ETIMEOUT;
  for (int a = 0; a < CHECK_TRIES; a++) {
    rc = tn_dev_ping(d, id, info);
    if (rc >= 0 || port_failed(rc))
      break;
  }
  return rc;
}

int tn_dev_check(tn_dev *d, char *msg, size_t n) {
  char tmp[8];
  if (!msg || !n) {
    msg = tmp;
    n = sizeof tmp;
  }
  msg[0] = '\0';
  if (!d)
    return TN_EINVAL;
  /* "arm: ..." names the rig's device; a device opened without a name
   * (hw ping) is the port, which the message names anyway. */
  char name[80] = "";
  if (d->cfg->name && d->cfg->name[0])
    snprintf(name, sizeof name, "%s: ", d->cfg->name);
  char at[TN_LINK_URI_MAX + 48];
  where(d, at, sizeof at);
  if (!d->ops->ping || !(d->caps & TN_DEV_CAP_PING)) {
    snprintf(msg, n,
             "%sthe %s driver as configured cannot ask the device "
             "whether it is there (a write-only protocol); not checked",
             name, d->ops->name);
    return TN_ENOTSUP;
  }
  tn_dev_info info;
  if (!(d->caps & TN_DEV_CAP_BUS_IDS)) {
    int rc = ping_retried(d, -1, &info);
    if (rc < 0)
      snprintf(msg, n, "%sthe %s did not answer %s: %s (%s)", name,
               d->ops->name, at, reason(d, rc), check_hint(rc));
    return rc;
  }
  /* Every id is asked even after one failed, so the message names all the
   * missing ones: "ids 3, 5" says more about the wiring than "id 3". */
  int first = 0, missing = 0, first_id = -1;
  char why[192] = "", ids[96] = "";
  size_t w = 0;
  for (int i = 0; i < d->n_ch; i++) {
    int rc = ping_retried(d, d->ch[i].id, &info);
    if (rc >= 0)
      continue;
    if (!first) {
      first = rc;
      first_id = d->ch[i].id;
      snprintf(why, sizeof why, "%s", reason(d, rc));
    }
    missing++;
    if (w < sizeof ids) {
      int k = snprintf(ids + w, sizeof ids - w, "%s%d", missing > 1 ? ", " : "",
                       d->ch[i].id);
      w = k < 0 ? sizeof ids : w + (size_t)k;
    }
    if (port_failed(rc))
      break;
  }
  if (!first)
    return 0;
  if (w >= sizeof ids)
    snprintf(ids + sizeof ids - 5, 5, "...");
  if (missing == 1)
    snprintf(msg, n, "%sid %d did not answer a ping %s: %s (%s)", name,
             first_id, at, why, check_hint(first));
  else if (missing == d->n_ch)
    snprintf(msg, n, "%snone of ids %s answered a ping %s: %s (%s)", name, ids,
             at, why, check_hint(first));
  else
    snprintf(msg, n, "%sids %s of %d did not answer a ping %s: %s (%s)", name,
             ids, d->n_ch, at, why, check_hint(first));
  return first;
}

/* ---- transactions ---------------------------------------------------------------- */

int tn_dev_xfer(tn_dev *d, const uint8_t *tx, size_t tx_len, uint8_t *rx,
                size_t reply_len) {
  int rc;
  if (reply_len && (rc = tn_link_flush(d->link)) < 0)
    return tn_dev_fail(d, rc, "%s", tn_link_last_err(d->link)->msg);
  rc = tn_link_write(d->link, tx, tx_len, write_deadline(d, tx_len));
  if (rc < 0)
    return tn_dev_fail(d, rc, "%s", tn_link_last_err(d->link)->msg);
  d->stats.frames_tx++;
  d->last_tx_len = tx_len;
  {
    tn_ns now = tn_dev_now(d), bt = tn_link_byte_time_ns(d->link);
    d->wire_free_at =
        (d->wire_free_at > now ? d->wire_free_at : now) + bt * (tn_ns)tx_len;
  }
  if (!reply_len)
    return 0;
  /* The command is still on the wire when write returns (the OS buffers
   * it), so the reply's time counts the request's bytes too. */
  tn_ns t0 = tn_dev_now(d);
  tn_ns deadline = tn_dev_reply_deadline(d, tx_len, reply_len);
  /* The reply's length is known, so only the deadline ends the wait: a
   * USB-serial adapter (or a loaded host) can split a reply by more than the
   * inter-byte gap, and ending early would call a good reply short. A short
   * reply is still one, found at the deadline. */
  rc = tn_link_read(d->link, rx, reply_len, deadline, 0);
  if (rc == TN_ETIMEOUT)
    return no_reply(d, deadline - t0);
  if (rc < 0)
    return tn_dev_fail(d, rc, "%s", tn_link_last_err(d->link)->msg);
  if ((size_t)rc < reply_len)
    return tn_dev_fail(d, TN_ESHORT, "%s: reply of %d bytes, expected %zu",
                       tn_link_uri_text(d->link), rc, reply_len);
  /* A reply with trailing bytes is a different reply (or two devices
   * answering): look for bytes following within two byte times. */
  tn_ns bt = tn_link_byte_time_ns(d->link);
  uint8_t extra[64];
  int x = tn_link_read(d->link, extra, sizeof extra,
                       tn_dev_deadline_capped(d, tn_dev_now(d) + 2 * bt),
                       bt > 0 ? 2 * bt : 0);
  if (x > 0) {
    tn_link_flush(d->link);
    return tn_dev_fail(d, TN_ELONG, "%s: reply longer than %zu bytes",
                       tn_link_uri_text(d->link), reply_len);
  }
  if (x < 0 && x != TN_ETIMEOUT)
    return tn_dev_fail(d, x, "%s", tn_link_last_err(d->link)->msg);
  return rc;
}

int tn_dev_read_reply(tn_dev *d, uint8_t *rx, size_t cap) {
  tn_ns t0 = tn_dev_now(d);
  tn_ns deadline = tn_dev_reply_deadline(d, d->last_tx_len, cap);
  int rc = tn_link_read(d->link, rx, cap, deadline, d->interbyte_ns);
  if (rc == TN_ETIMEOUT)
    return no_reply(d, deadline - t0);
  if (rc < 0)
    return tn_dev_fail(d, rc, "%s", tn_link_last_err(d->link)->msg);
  return rc;
}

int tn_dev_option_int(tn_dev *d, const char *key, long lo, long hi, long def,
                      long *out) {
  const char *v = tn_hw_config_option(d->cfg, key);
  if (!v) {
    *out = def;
    return 0;
  }
  char *end;
  long x = strtol(v, &end, 0);
  if (end == v || *end || x < lo || x > hi)
    return tn_dev_fail(d, TN_EINVAL, "option %s: '%s' is not an integer in "
                       "%ld..%ld", key, v, lo, hi);
  *out = x;
  return 0;
}
