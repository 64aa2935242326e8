/* The simulator as a whole: one emulator per device configuration, each
 * served over its own pseudo-terminal, with faults, an optional recording of
 * every channel's physical position and optional byte traces per link. This
 * is what `tendon sim` runs and what `tendon play --sim` will start in
 * process.
 *
 * Lifetime: tn_sim_new builds the emulators (nothing runs yet),
 * tn_sim_start opens the ptys and starts the threads, tn_sim_stop stops them
 * (the recording stays available), tn_sim_free releases everything.
 * Functions are called from one thread; the serving threads are internal.
 * What it deliberately does not do: load rig files (the caller turns a rig
 * into device configs and calibrations). */
#ifndef TN_SIM_SIM_H
#define TN_SIM_SIM_H

#include "core/clock.h"
#include "hw/config.h"
#include "sim/emu.h"
#include "sim/record.h"

#include <stdint.h>
#include <stdio.h>

typedef struct tn_sim tn_sim;

typedef struct tn_sim_options {
  uint64_t seed;             /* for every fault decision */
  const char *const *faults; /* fault specs (fault.h), may be NULL */
  int n_faults;
  double record_hz;          /* 0 = no recording; else samples per second */
  const char *trace_dir;     /* NULL = no traces; else DIR/<device>.trace */
  const tn_clock *clock;     /* NULL = system clock (must be real time) */
  char *err_msg;             /* optional: on failure, what went wrong, e.g.
                                "fault 'head:overload:3@1s': device 'head'
                                (maestro) cannot show overload: ..." */
  size_t err_msg_size;
} tn_sim_options;

/* Build the emulators for devs[0..n) (configs are copied by the emulators;
 * names must be unique). Returns 0, TN_EINVAL (bad option, duplicate names,
 * or a fault naming no device), TN_EPARSE (bad fault spec), TN_ENOTSUP (a
 * driver without an emulator, or a fault kind its device cannot show: named
 * for that device, or named for no device and shown by none), TN_ENOMEM.
 * A fault without a device goes to every device that can show it.
 * *err_index, when not NULL, gets the device index, or for a fault's error
 * (TN_EPARSE, and TN_EINVAL/TN_ENOTSUP with opt->err_msg starting
 * "fault") the fault's index; opt->err_msg says which in words. */
int tn_sim_new(tn_sim **out, const tn_hw_device_config *devs, int n,
               const tn_sim_options *opt, int *err_index);
void tn_sim_free(tn_sim *s);

/* Calibrate recording of channel `name` ("<device>.<id>") before start:
 * written in degrees. TN_ENOENT for an unknown channel (or no recording),
 * TN_ESTATE once started. */
int tn_sim_set_calib(tn_sim *s, const char *name, tn_sim_calib c);
/* The same, and write the column as `label` (a joint name); once any
 * column has a label, tn_sim_write_csv leaves unlabelled ones out. */
int tn_sim_set_column(tn_sim *s, const char *name, const char *label,
                      tn_sim_calib c);

/* Open the ptys, trace files and threads. TN_EIO (errno in *os_errno when
 * not NULL), TN_ENOMEM, TN_ESTATE when already started. */
int tn_sim_start(tn_sim *s, int *os_errno);
/* Stop serving and recording; idempotent. */
void tn_sim_stop(tn_sim *s);

int tn_sim_n_devices(const tn_sim *s);
const char *tn_sim_device_name(const tn_sim *s, int i);
/* "serial:/dev/pts/7?baud=1000000" once started, else NULL. Owned by s. */
const char *tn_sim_uri(const tn_sim *s, int i);
/* The emulator of device i (owned by s). */
tn_emu *tn_sim_emu(tn_sim *s, int i);

/* Write the recording as CSV (record.h). TN_ESTATE when recording was off;
 * TN_EIO. */
int tn_sim_write_csv(tn_sim *s, FILE *f);

#endif
