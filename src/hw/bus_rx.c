/* Frame reassembly for the bus-servo drivers (see bus_rx.h). Why a gap ends
 * the wait: tn_link_read returns only when the line has been quiet for
 * interbyte_ns (or at the deadline), so a partial frame at that point will
 * not be completed; waiting on to the deadline would only turn a clear
 * "short reply" into a vague timeout. */
#include "hw/bus_rx.h"

#include "core/err.h"

#include <string.h>

static void clear_bad(tn_bus_rx *rx) {
  rx->bad = 0;
  rx->bad_end = 0;
  rx->bad_alone = 0;
}

void tn_bus_rx_init(tn_bus_rx *rx, tn_bus_find_fn find, tn_bus_valid_fn valid) {
  rx->find = find;
  rx->valid = valid;
  tn_bus_rx_reset(rx);
}

void tn_bus_rx_reset(tn_bus_rx *rx) {
  rx->n = 0;
  rx->got = 0;
  rx->dropping = 0;
  rx->skipped = 0;
  clear_bad(rx);
}

static void consume(tn_bus_rx *rx, size_t k) {
  if (rx->bad_end) {
    if (k >= rx->bad_end) {
      rx->bad_end = 0;
      rx->bad_alone = 1;
    } else {
      rx->bad_end -= k;
    }
  }
  if (k >= rx->n) {
    rx->n = 0;
    return;
  }
  memmove(rx->buf, rx->buf + k, rx->n - k);
  rx->n -= k;
}

/* Bytes that are not part of a frame handed out. */
static void drop(tn_bus_rx *rx, size_t k) {
  rx->dropping += k < rx->n ? k : rx->n;
  consume(rx, k);
}

/* Hand out the valid frame of fl bytes at the buffer's start. */
static int hand_out(tn_bus_rx *rx, uint8_t *frame, size_t cap, size_t fl) {
  if (fl > cap) {
    drop(rx, fl);
    return TN_ELONG;
  }
  memcpy(frame, rx->buf, fl);
  consume(rx, fl);
  rx->skipped = rx->dropping;
  rx->dropping = 0;
  return (int)fl;
}

size_t tn_bus_rx_feed(tn_bus_rx *rx, const uint8_t *data, size_t n) {
  size_t room = sizeof rx->buf - rx->n;
  size_t k = n < room ? n : room;
  if (k)
    memcpy(rx->buf + rx->n, data, k);
  rx->n += k;
  return k;
}

int tn_bus_rx_next(tn_bus_rx *rx, uint8_t *frame, size_t cap) {
  for (;;) {
    size_t off, fl;
    if (rx->find(rx->buf, rx->n, &off, &fl) != 1) {
      drop(rx, off);
      /* A full buffer the finder cannot use can never become a frame. */
      if (rx->n == sizeof rx->buf)
        drop(rx, rx->n);
      return 0;
    }
    int rc = rx->valid ? rx->valid(rx->buf + off, fl) : 0;
    if (rc < 0) {
      /* Resynchronise one byte past the false or damaged header. */
      rx->bad = rc;
      rx->bad_alone = 0;
      if (off + fl > rx->bad_end)
        rx->bad_end = off + fl;
      drop(rx, off + 1);
      continue;
    }
    if (rx->bad_end && off < rx->bad_end) {
      /* Inside the rejected candidate's bytes: that was a false header. */
      clear_bad(rx);
    } else if (rx->bad_end || rx->bad_alone) {
      /* The rejected candidate ended before this frame: a damaged frame
       * of its own, reported before the frame after it. */
      int bad = rx->bad;
      drop(rx, off);
      clear_bad(rx);
      rx->dropping = 0; /* reported: what follows starts afresh */
      return bad;
    }
    drop(rx, off);
    return hand_out(rx, frame, cap, fl);
  }
}

/* Only the remains of a damaged frame are buffered (or nothing after it). */
static int only_damage(const tn_bus_rx *rx) {
  return rx->bad && (rx->bad_alone || (rx->bad_end && rx->n <= rx->bad_end));
}

static int take_damage(tn_bus_rx *rx) {
  int bad = rx->bad;
  rx->n = 0;
  rx->dropping = 0;
  clear_bad(rx);
  return bad;
}

int tn_bus_rx_pause(tn_bus_rx *rx, uint8_t *frame, size_t cap) {
  if (only_damage(rx))
    return take_damage(rx);
  size_t i = 1;
  while (i < rx->n) {
    size_t off, fl;
    if (rx->find(rx->buf + i, rx->n - i, &off, &fl) != 1) {
      /* Another incomplete header (or none): try past it too. */
      i += off + 1;
      continue;
    }
    i += off;
    if (rx->valid && rx->valid(rx->buf + i, fl) < 0) {
      i++;
      continue;
    }
    drop(rx, i);
    return hand_out(rx, frame, cap, fl);
  }
  return 0;
}

int tn_bus_rx_gap(tn_bus_rx *rx, uint8_t *frame, size_t cap) {
  if (only_damage(rx))
    return take_damage(rx);
  int partial = rx->n > 0;
  while (rx->n) {
    drop(rx, 1);
    int r = tn_bus_rx_next(rx, frame, cap);
    if (r != 0)
      return r;
  }
  if (partial)
    return TN_ESHORT;
  return rx->bad;
}

int tn_bus_rx_frame(tn_bus_rx *rx, tn_link *link, tn_ns deadline,
                    tn_ns interbyte_ns, uint8_t *frame, size_t cap) {
  /* Bytes left from the read that brought the last frame are this
   * reply's first ones. */
  rx->got = rx->n;
  if (!rx->bad_end && !rx->bad_alone)
    rx->bad = 0;
  int r = tn_bus_rx_next(rx, frame, cap);
  if (r != 0)
    return r;
  for (;;) {
    int k = tn_link_read(link, rx->buf + rx->n, sizeof rx->buf - rx->n,
                         deadline, interbyte_ns);
    if (k < 0 && k != TN_ETIMEOUT)
      return k;
    if (k > 0) {
      rx->n += (size_t)k;
      rx->got += (size_t)k;
      if ((r = tn_bus_rx_next(rx, frame, cap)) != 0)
        return r;
    }
    if (k == TN_ETIMEOUT || tn_link_now(link) >= deadline) {
      r = tn_bus_rx_gap(rx, frame, cap);
      return r != 0 ? r : rx->got ? TN_ECRC : TN_ETIMEOUT;
    }
    /* A pause: keep waiting for the rest unless a frame hides behind a
     * false header, or all there is are the remains of a complete frame
     * that failed its check (waiting cannot mend it). */
    if ((r = tn_bus_rx_pause(rx, frame, cap)) != 0)
      return r;
  }
}
