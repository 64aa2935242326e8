/* Receive side shared by the half-duplex bus-servo drivers (Dynamixel,
 * Feetech, LX-16A): a small stream buffer that turns whatever the link
 * delivers into whole frames with the protocol's frame finder, skipping
 * garbage and false headers, and tells a silent bus (TN_ETIMEOUT) from a
 * frame cut short (TN_ESHORT) from a corrupt one (the validator's code).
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
  size_t n;
  uint8_t buf[TN_BUS_RX_CAP];
} tn_bus_rx;

void tn_bus_rx_init(tn_bus_rx *rx, tn_bus_find_fn find, tn_bus_valid_fn valid);
/* Forget buffered bytes (before a new request, after an error). */
void tn_bus_rx_reset(tn_bus_rx *rx);

/* The next valid frame, copied into frame[0..cap); returns its length.
 * Reads from link until deadline (absolute CLOCK_MONOTONIC), each read ending
 * at a gap of interbyte_ns. Errors: TN_ETIMEOUT (nothing, or only noise,
 * arrived), TN_ESHORT (the start of a frame, then silence), the validator's
 * code (a candidate failed it and nothing valid followed before a gap),
 * TN_ELONG (a frame larger than cap), link errors (TN_EGONE ...). Frames
 * already buffered are returned without reading. */
int tn_bus_rx_frame(tn_bus_rx *rx, tn_link *link, tn_ns deadline,
                    tn_ns interbyte_ns, uint8_t *frame, size_t cap);

#endif
