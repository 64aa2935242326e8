/* Waiting for a servo's reply frame and reporting why none came, for the
 * bus-servo drivers (see bus_reply.h). Frame contents are not looked at. */
#include "hw/bus_reply.h"

#include "core/err.h"

int tn_bus_reply_read_n(tn_dev *d, tn_bus_rx *rx, tn_ns deadline,
                        uint8_t *frame, size_t cap, size_t expect,
                        const char *drv, unsigned id, const char *what) {
  tn_link *l = tn_dev_link(d);
  tn_ns t0 = tn_dev_now(d);
  int r = tn_bus_rx_frame(rx, l, deadline, tn_dev_interbyte_ns(d), frame, cap);
  if (r >= 0)
    return r;
  size_t got = rx->got;
  if (r != TN_ETIMEOUT && r != TN_EGONE && r != TN_ECLOSED) {
    tn_link_flush(l);
    tn_bus_rx_reset(rx);
  }
  if (r == TN_ETIMEOUT) {
    tn_ns cap_t = tn_dev_deadline_get(d);
    return tn_dev_fail(d, r, "%s: id %u: no %s within %.1f ms%s", drv, id, what,
                       (double)(deadline - t0) / 1e6,
                       cap_t && deadline >= cap_t ? " (the tick's deadline)"
                                                  : "");
  }
  if (r == TN_ESHORT && expect && got >= expect)
    return tn_dev_fail(d, TN_ECRC,
                       "%s: id %u: %s of %zu bytes with a "
                       "damaged length field",
                       drv, id, what, got);
  return tn_dev_fail(d, r, "%s: id %u: %s", drv, id, tn_strerror(r));
}

int tn_bus_reply_read(tn_dev *d, tn_bus_rx *rx, tn_ns deadline, uint8_t *frame,
                      size_t cap, const char *drv, unsigned id,
                      const char *what) {
  return tn_bus_reply_read_n(d, rx, deadline, frame, cap, 0, drv, id, what);
}
