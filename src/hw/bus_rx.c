/* Frame reassembly for the bus-servo drivers (see bus_rx.h). Why a gap ends
 * the wait: tn_link_read returns only when the line has been quiet for
 * interbyte_ns (or at the deadline), so a partial frame at that point will
 * not be completed; waiting on to the deadline would only turn a clear
 * "short reply" into a vague timeout. */
#include "hw/bus_rx.h"

#include "core/err.h"

#include <string.h>

void tn_bus_rx_init(tn_bus_rx *rx, tn_bus_find_fn find,
                    tn_bus_valid_fn valid) {
  rx->find = find;
  rx->valid = valid;
  rx->n = 0;
}

void tn_bus_rx_reset(tn_bus_rx *rx) { rx->n = 0; }

static void consume(tn_bus_rx *rx, size_t k) {
  if (k >= rx->n) {
    rx->n = 0;
    return;
  }
  memmove(rx->buf, rx->buf + k, rx->n - k);
  rx->n -= k;
}

/* Scan the buffer: 1 with a valid frame at the front (after dropping what
 * precedes it), 0 when none is complete. *bad gets the validator's code of
 * any candidate rejected on the way. */
static int scan(tn_bus_rx *rx, size_t *flen, int *bad) {
  for (;;) {
    size_t off, fl;
    if (rx->find(rx->buf, rx->n, &off, &fl) != 1) {
      consume(rx, off);
      return 0;
    }
    int rc = rx->valid ? rx->valid(rx->buf + off, fl) : 0;
    if (rc == 0) {
      consume(rx, off);
      *flen = fl;
      return 1;
    }
    /* Resynchronise one byte past the false or damaged header. */
    *bad = rc;
    consume(rx, off + 1);
  }
}

int tn_bus_rx_frame(tn_bus_rx *rx, tn_link *link, tn_ns deadline,
                    tn_ns interbyte_ns, uint8_t *frame, size_t cap) {
  int bad = 0;
  for (;;) {
    size_t fl;
    if (scan(rx, &fl, &bad)) {
      if (fl > cap) {
        consume(rx, fl);
        return TN_ELONG;
      }
      memcpy(frame, rx->buf, fl);
      consume(rx, fl);
      return (int)fl;
    }
    if (rx->n == sizeof rx->buf)
      rx->n = 0; /* cannot hold a frame the finder would accept: noise */
    int r = tn_link_read(link, rx->buf + rx->n, sizeof rx->buf - rx->n,
                         deadline, interbyte_ns);
    if (r == TN_ETIMEOUT)
      return rx->n ? TN_ESHORT : bad ? bad : TN_ETIMEOUT;
    if (r < 0)
      return r;
    rx->n += (size_t)r;
    if (scan(rx, &fl, &bad)) {
      if (fl > cap) {
        consume(rx, fl);
        return TN_ELONG;
      }
      memcpy(frame, rx->buf, fl);
      consume(rx, fl);
      return (int)fl;
    }
    /* The line went quiet (or the deadline came) without a whole frame. */
    if (rx->n)
      return TN_ESHORT;
    if (bad)
      return bad;
    if (tn_clock_now() >= deadline)
      return TN_ETIMEOUT;
  }
}
