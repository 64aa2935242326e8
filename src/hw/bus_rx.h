/* Receive side shared by the half-duplex bus-servo drivers (Dynamixel,
 * Feetech, LX-16A): a small stream buffer that turns whatever the link
 * delivers into whole frames with the protocol's frame finder, skipping
 * garbage and false headers, and tells a silent bus (TN_ETIMEOUT) from a
 * frame cut short (TN_ESHORT) from a corrupt one (the validator's code).
 *
 * The byte-level part (feed, next, gap) is pure and is what the fuzz target
 * drives; tn_bus_rx_frame adds the link reads and the deadline.
 *
 * Not here: protocol knowledge (the finder and validator are passed in),
 * retries, error counting (the tn_dev wrappers count what drivers return).
 * One tn_bus_rx belongs to one device and is used by one thread. */
#ifndef TN_HW_BUS_RX_H
#define TN_HW_BUS_RX_H

#include "core/clock.h"
#include "hw/link.h"

#include <stddef.h>
#include <stdint.h>

/* A frame finder with tn_dxl2_frame_find's contract. */
typedef int (*tn_bus_find_fn)(const uint8_t *buf, size_t len, size_t *off,
                              size_t *frame_len);
/* Checks a candidate frame's checksum: 0 or a negative TN_E code. */
typedef int (*tn_bus_valid_fn)(const uint8_t *frame, size_t len);

#define TN_BUS_RX_CAP 2048

typedef struct tn_bus_rx {
  tn_bus_find_fn find;
  tn_bus_valid_fn valid;
  int bad; /* validator code of the last rejected candidate, or 0 */
  /* The rejected candidate's end in buf (0 once consumed), and whether it
   * was consumed without a valid frame inside it: then it was a damaged
   * frame of its own, not a false header in front of a real one. */
  size_t bad_end;
  int bad_alone;
  size_t got; /* bytes tn_bus_rx_frame had for this frame: those left
                 buffered when it was called and those it read */
  /* Bytes dropped as noise before the frame last handed out, and since:
   * a frame from the wrong servo after dropped bytes means the right
   * servo's reply was there, damaged past recognition. */
  size_t skipped, dropping;
  size_t n;
  uint8_t buf[TN_BUS_RX_CAP];
} tn_bus_rx;

/* valid may be NULL (every candidate the finder proposes is taken). */
void tn_bus_rx_init(tn_bus_rx *rx, tn_bus_find_fn find, tn_bus_valid_fn valid);
/* Forget buffered bytes and the last rejection (before a new request,
 * after an error). */
void tn_bus_rx_reset(tn_bus_rx *rx);

/* Append received bytes; returns how many fitted (the rest is dropped:
 * a buffer this full holds only noise the finder could not use). */
size_t tn_bus_rx_feed(tn_bus_rx *rx, const uint8_t *data, size_t n);
/* The next valid frame among the buffered bytes, copied into frame[0..cap):
 * its length (> 0), 0 when none is complete yet, TN_ELONG when it is larger
 * than cap (it is dropped). Noise and rejected candidates are dropped. A
 * rejected candidate with a valid frame inside its bytes was a false
 * header and is skipped silently; one that ended before the next valid
 * frame began was a damaged frame (a reply whose checksum failed), and its
 * validator code (TN_ECRC) is returned first, the frame after it on the
 * next call: a Sync Read's second reply must not pass for the first. */
int tn_bus_rx_next(tn_bus_rx *rx, uint8_t *frame, size_t cap);
/* The line paused with a frame incomplete. A pause is no proof the rest
 * will not come (a USB-serial adapter's latency timer splits replies), so
 * nothing is dropped here; but if the incomplete "frame" is noise that
 * looks like a header, a valid frame may lie inside the bytes it claims:
 * that one is returned (length as tn_bus_rx_next, bytes before it dropped),
 * else 0. When all that is left are the bytes of a complete candidate that
 * failed its check, waiting cannot mend it: its validator code, the
 * buffer emptied. */
int tn_bus_rx_pause(tn_bus_rx *rx, uint8_t *frame, size_t cap);
/* The line went quiet: no more bytes will complete what is buffered. Looks
 * past a false header that wanted more bytes for a valid frame inside them;
 * returns a frame length as tn_bus_rx_next, or TN_ESHORT (the start of a
 * frame was there), or the last validator code, or 0 (nothing at all).
 * The buffer is empty afterwards unless a frame was returned. */
int tn_bus_rx_gap(tn_bus_rx *rx, uint8_t *frame, size_t cap);

/* The next valid frame, reading from link until deadline (absolute, on the
 * link's clock), each read ending at a gap of interbyte_ns; returns its
 * length. Errors: TN_ETIMEOUT (nothing arrived), TN_ESHORT (the start of a
 * frame, not completed by the deadline), the validator's code (a complete
 * candidate failed it: returned at the next pause, or before the frame
 * that follows it), TN_ECRC also when bytes arrived but none of them began
 * a frame by the deadline (a reply whose header was damaged, or a wrong
 * baud: garbage is corruption, not silence), TN_ELONG (a frame larger
 * than cap), link errors (TN_EGONE ...). Frames already buffered are
 * returned without reading. */
int tn_bus_rx_frame(tn_bus_rx *rx, tn_link *link, tn_ns deadline,
                    tn_ns interbyte_ns, uint8_t *frame, size_t cap);

#endif
