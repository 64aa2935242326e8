/* Virtual time: real hw drivers talking to sim emulators in process, on a
 * manual clock (core/clock.h) instead of the wall clock, so a run with
 * timeouts, stalls and watchdogs takes no real time and gives the same
 * bytes at the same simulated instants on any machine, however loaded.
 *
 * One tn_cli_vsim holds the emulators (built and given their faults exactly
 * as tn_sim_new does: same specs, same errors) and one tn_clock_manual.
 * tn_cli_vsim_link_open gives a tn_link (backend "vsim") to emulator i with
 * that clock set, ready for tn_dev_open_on; the streamer takes the same
 * clock, so its ticks, its sleeps and every driver deadline are simulated
 * time. Time moves only when someone waits:
 *   write  hands the bytes to the emulator at the clock's now (the wire-time
 *          model delays them there); never blocks
 *   read   takes the reply bytes that have arrived by now, then moves the
 *          clock to each later byte's arrival while it comes before the
 *          deadline and within interbyte_ns of the previous byte (as
 *          tn_link_ops.read says); when nothing comes it moves the clock
 *          to the deadline (or to the end of the inter-byte gap) and
 *          returns TN_ETIMEOUT (or the bytes it has)
 *   flush  discards the reply bytes that have arrived by now; bytes still
 *          in flight arrive later, as on a real port
 *   drain  returns at once (the emulator models the wire)
 *   the streamer's sleep_until jumps the clock to its deadline.
 * The clock never goes backwards.
 *
 * It lives in cli/ because it joins hw/ (link.h) and sim/ (emu.h), which
 * may not include each other. What it deliberately does not do: threads,
 * ptys or any OS object (tn_sim serves emulators over ptys in real time).
 *
 * Threads: none; everything here, the links it opened and the streamer
 * using its clock must run on one thread. */
#ifndef TN_CLI_VSIM_H
#define TN_CLI_VSIM_H

#include "core/clock.h"
#include "hw/config.h"
#include "hw/link.h"
#include "sim/emu.h"
#include "sim/sim.h"

typedef struct tn_cli_vsim tn_cli_vsim;

/* Build the emulators for cfgs[0..n) with opt's seed and faults (opt may be
 * NULL: seed 0, no faults), with the clock and every emulator starting at
 * start_ns. opt->trace_dir, when set, gets DIR/<device>.trace (the
 * emulator's byte trace, times relative to start_ns); opt->record_hz > 0
 * starts every emulator's sampler (tn_emu_samples_set) at that rate;
 * opt->clock is ignored (the clock is the vsim's own); opt->err_msg gets the
 * reason of a failure. Returns 0 or tn_sim_new's codes (TN_EINVAL,
 * TN_EPARSE, TN_ENOTSUP, TN_ENOMEM, with *err_index as there), or TN_EIO
 * when a trace file cannot be created. *out is NULL after an error. */
int tn_cli_vsim_new(tn_cli_vsim **out, const tn_hw_device_config *cfgs, int n,
                    const tn_sim_options *opt, tn_ns start_ns,
                    int *err_index);
/* Free the emulators and close the traces. Close every link opened from vs
 * (tn_dev_close) first. Accepts NULL. */
void tn_cli_vsim_free(tn_cli_vsim *vs);

/* The manual clock, for the streamer and anything else that must share the
 * simulated time. Owned by vs. */
const tn_clock *tn_cli_vsim_clock(tn_cli_vsim *vs);
tn_ns tn_cli_vsim_now(const tn_cli_vsim *vs);
/* Move the clock forward by dt >= 0 (a test's "time passes"). */
void tn_cli_vsim_advance(tn_cli_vsim *vs, tn_ns dt);

int tn_cli_vsim_n_devices(const tn_cli_vsim *vs);
/* Emulator i (owned by vs), NULL for a bad index. */
tn_emu *tn_cli_vsim_emu(tn_cli_vsim *vs, int i);

/* Open a link to emulator i: URI "vsim:<device>?baud=<the emulator's
 * baud>", so drivers compute wire times at the emulator's rate, with
 * tn_link_set_clock already done. Several links to one emulator share its
 * wire. The caller owns *out (tn_link_close, or tn_dev_open_on takes it).
 * Returns 0, TN_EINVAL (bad index), TN_ENOMEM. */
int tn_cli_vsim_link_open(tn_cli_vsim *vs, int i, tn_link **out);

/* The deadline the last read on any of vs's links waited for, and how that
 * read ended (bytes returned, or a TN_E code): lets a test check that a
 * timeout happened exactly at the deadline its driver computed. */
tn_ns tn_cli_vsim_last_deadline(const tn_cli_vsim *vs);
int tn_cli_vsim_last_read(const tn_cli_vsim *vs);

#endif
