/* The bus budget: before playback, whether each device's link can carry one
 * batch of targets (and, with read-back, one read of the positions) every
 * tick. Bytes come from the driver's wire slot, their time from the link's
 * byte time at its baud, plus per reply the device's return delay
 * (tn_dev_return_delay_ns: the rig's "return_delay_us" or the protocol's
 * factory default), the link's latency (tn_link_latency_ns: a USB-serial
 * adapter's latency timer) and a caller-given host turnaround. The result says, in a sentence a user can
 * act on, why a rate is impossible and what rate the bus can carry.
 *
 * What it deliberately does not do: talk to the device (wire() never does)
 * or measure anything; links without a line rate (TCP, USB) are reported as
 * unchecked, not as free. Pure function of its arguments; thread-safe. */
#ifndef TN_HW_BUDGET_H
#define TN_HW_BUDGET_H

#include "core/clock.h"
#include "hw/device.h"

#include <stddef.h>

typedef struct tn_budget_report {
  tn_dev_wire wire;     /* bytes and frames per tick */
  tn_ns byte_ns;        /* one byte on the wire, 0 without a line rate */
  tn_ns wire_ns;        /* (tx + rx bytes) * byte_ns */
  tn_ns reply_ns;       /* replies * (return delay + latency + turnaround) */
  tn_ns tick_ns;        /* wire_ns + reply_ns: bus time per tick */
  tn_ns period_ns;      /* the requested tick period */
  double load;          /* tick_ns / period_ns (0 unchecked) */
  double max_rate_hz;   /* the highest rate within max_load (0: unbounded) */
  int checked;          /* 0 when the link has no line rate */
  int fits;             /* 1 when load <= max_load (or unchecked) */
  char text[512];       /* one line: the arithmetic, and the verdict */
} tn_budget_report;

/* Compute device d's budget for n channels at rate_hz (> 0), with read-back
 * of the same n channels every tick when readback is set, turnaround_ns
 * added per reply, and max_load (0 < max_load <= 1; 0 means 0.9) the share
 * of the period the bus may be busy. Returns 0 (see out->fits) or
 * TN_EINVAL (bad arguments, or the driver's wire slot refused n). */
int tn_budget_check(const tn_dev *d, int n, int readback, double rate_hz,
                    tn_ns turnaround_ns, double max_load,
                    tn_budget_report *out);

/* What `replies` replies of device d wait beyond their bytes: each the
 * device's return delay, the link's latency and turnaround_ns. */
tn_ns tn_budget_reply_ns(const tn_dev *d, int replies, tn_ns turnaround_ns);

#endif
