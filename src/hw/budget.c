/* Bus budget arithmetic (budget.h). Bytes from the driver, time from the
 * link's line settings; the verdict in words. It never touches a device. */
#include "hw/budget.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

tn_ns tn_budget_reply_ns(const tn_dev *d, int replies, tn_ns turnaround_ns) {
  return (tn_ns)replies * (tn_dev_reply_wait_ns(d) + turnaround_ns);
}

int tn_budget_check(const tn_dev *d, int n, int readback, double rate_hz,
                    tn_ns turnaround_ns, double max_load,
                    tn_budget_report *out) {
  if (!d || !out || n < 1 || !(rate_hz > 0) || !isfinite(rate_hz) ||
      turnaround_ns < 0 || max_load < 0 || max_load > 1)
    return TN_EINVAL;
  memset(out, 0, sizeof *out);
  if (max_load == 0)
    max_load = 0.9;
  int rc = tn_dev_wire_get(d, n, readback ? TN_DEV_WIRE_READBACK : 0u,
                           &out->wire);
  if (rc)
    return TN_EINVAL;
  const tn_hw_device_config *cfg = tn_dev_config(d);
  const char *name = cfg && cfg->name ? cfg->name : "device";
  const char *drv = tn_dev_get_ops(d)->name;
  out->byte_ns = tn_link_byte_time_ns(tn_dev_link_const(d));
  out->period_ns = (tn_ns)llround(1e9 / rate_hz);
  out->wire_ns = tn_dev_wire_time_ns(d, &out->wire);
  /* Each reply waits for the device's own turnaround (its return delay,
   * which the driver knows from the rig or the protocol's default), the
   * transport's latency (a USB-serial adapter's latency timer) and the
   * caller's host turnaround. */
  out->reply_ns = tn_budget_reply_ns(d, out->wire.replies, turnaround_ns);
  out->tick_ns = out->wire_ns + out->reply_ns;
  const tn_line_settings *line = tn_link_line(tn_dev_link_const(d));
  if (out->byte_ns <= 0) {
    out->checked = 0;
    out->fits = 1;
    snprintf(out->text, sizeof out->text,
             "device '%s' (%s): %zu bytes out, %zu back per tick; the link "
             "has no line rate, so the budget is not checked",
             name, drv, out->wire.tx_bytes, out->wire.rx_bytes);
    return 0;
  }
  out->checked = 1;
  out->load = (double)out->tick_ns / (double)out->period_ns;
  out->max_rate_hz =
      out->tick_ns > 0 ? max_load * 1e9 / (double)out->tick_ns : 0;
  out->fits = out->load <= max_load;
  int len = snprintf(
      out->text, sizeof out->text,
      "device '%s' (%s at %lu baud): %d channel%s%s need %zu bytes out and "
      "%zu back in %d frame%s with %d repl%s per tick = %.3f ms on the wire"
      " + %.3f ms of replies' turnaround = %.3f ms, against a tick of %.3f "
      "ms at %g Hz "
      "(%.0f %% load)",
      name, drv, (unsigned long)(line ? line->baud : 0), n, n == 1 ? "" : "s",
      readback ? " with read-back" : "", out->wire.tx_bytes,
      out->wire.rx_bytes, out->wire.frames, out->wire.frames == 1 ? "" : "s",
      out->wire.replies, out->wire.replies == 1 ? "y" : "ies",
      (double)out->wire_ns * 1e-6, (double)out->reply_ns * 1e-6,
      (double)out->tick_ns * 1e-6, (double)out->period_ns * 1e-6, rate_hz,
      out->load * 100);
  if (len > 0 && (size_t)len < sizeof out->text)
    snprintf(out->text + len, sizeof out->text - (size_t)len,
             out->fits ? "; fits (at most %.1f Hz at %.0f %% load)"
                       : "; the bus cannot carry it: at most %.1f Hz at "
                         "%.0f %% load",
             out->max_rate_hz, max_load * 100);
  return 0;
}
