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

/* Hand the frame at the front of the buffer to the caller. */
static int take(tn_bus_rx *rx, size_t fl, uint8_t *frame, size_t cap) {
  if (fl > cap) {
    consume(rx, fl);
    return TN_ELONG;
  }
  memcpy(frame, rx->buf, fl);
  consume(rx, fl);
  return (int)fl;
}

int tn_bus_rx_frame(tn_bus_rx *rx, tn_link *link, tn_ns deadline,
                    tn_ns interbyte_ns, uint8_t *frame, size_t cap) {
  int bad = 0;
  size_t fl;
  if (scan(rx, &fl, &bad))
    return take(rx, fl, frame, cap);
  for (;;) {
    if (rx->n == sizeof rx->buf)
      rx->n = 0; /* cannot hold a frame the finder would accept: noise */
    int r = tn_link_read(link, rx->buf + rx->n, sizeof rx->buf - rx->n,
                         deadline, interbyte_ns);
    if (r < 0 && r != TN_ETIMEOUT)
      return r;
    if (r > 0) {
      rx->n += (size_t)r;
      if (scan(rx, &fl, &bad))
        return take(rx, fl, frame, cap);
    }
    /* The line went quiet (or the deadline came) without a whole frame.
     * What is left starts with a header whose LEN wants more bytes; it may
     * be noise that looks like a header, with a real frame inside what it
     * would swallow, so look for one past it before calling it short. */
    int partial = rx->n > 0;
    while (rx->n) {
      consume(rx, 1);
      if (scan(rx, &fl, &bad))
        return take(rx, fl, frame, cap);
    }
    if (partial)
      return TN_ESHORT;
    if (bad)
      return bad;
    if (r == TN_ETIMEOUT || tn_clock_now() >= deadline)
      return TN_ETIMEOUT;
  }
}
