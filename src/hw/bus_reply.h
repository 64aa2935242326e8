/* The reply half of a request on a half-duplex servo bus, shared by the
 * Dynamixel, Feetech and LX-16A drivers: wait for one frame through the
 * device's tn_bus_rx, and on failure record it on the device in the one
 * wording all three use and resynchronise after garbage.
 *
 * Not here: sending, decoding or judging the frame (each driver's codec
 * does that, and what counts as a reply differs), retries. Called from the
 * thread that owns the device, like every tn_dev driver hook. */
#ifndef TN_HW_BUS_REPLY_H
#define TN_HW_BUS_REPLY_H

#include "hw/bus_rx.h"
#include "hw/device.h"

#include <stddef.h>
#include <stdint.h>

/* Read the next valid frame for a request to servo id from d's link
 * through rx before deadline (on the link's clock: tn_dev_reply_deadline),
 * with d's inter-byte gap; returns its length. On an error it returns the
 * negative TN_E* code of tn_bus_rx_frame after tn_dev_fail with "<drv>: id
 * <id>: no <what> within <waited> ms" (TN_ETIMEOUT) or "<drv>: id <id>:
 * <error>"; for anything but TN_ETIMEOUT, TN_EGONE and TN_ECLOSED the
 * link's input and rx are flushed first, so stale bytes cannot pass for
 * the next reply. */
int tn_bus_reply_read(tn_dev *d, tn_bus_rx *rx, tn_ns deadline, uint8_t *frame,
                      size_t cap, const char *drv, unsigned id,
                      const char *what);
/* The same for a reply whose length the request fixes (expect bytes; 0:
 * unknown): a frame still incomplete at the deadline although as many
 * bytes as the reply has came is one whose length field was damaged,
 * TN_ECRC rather than TN_ESHORT. */
int tn_bus_reply_read_n(tn_dev *d, tn_bus_rx *rx, tn_ns deadline,
                        uint8_t *frame, size_t cap, size_t expect,
                        const char *drv, unsigned id, const char *what);

#endif
