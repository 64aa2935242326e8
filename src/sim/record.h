/* Recording the simulated physical state: one row per sample of every
 * channel's shaft position, kept in memory and written as CSV
 *   time,<name>,<name>,...
 * time in seconds; values in raw device units, or in degrees for a channel
 * given a calibration {zero, units_per_deg} (deg = (raw - zero) / upd).
 * The per-link byte trace is written by the emulator itself
 * (tn_emu_set_trace in emu.h); this file only opens the trace files.
 *
 * What it deliberately does not do: sample by itself (the simulator's
 * thread or a test calls tn_sim_record_add) or interpolate between samples.
 * A tn_sim_record is owned by one thread at a time. */
#ifndef TN_SIM_RECORD_H
#define TN_SIM_RECORD_H

#include <stdio.h>

typedef struct tn_sim_calib {
  double zero;          /* device value at the joint's zero */
  double units_per_deg; /* device units per degree (sign = direction); 0 =
                           no calibration, write raw units */
} tn_sim_calib;

typedef struct tn_sim_record tn_sim_record;

/* n_cols channels named names[] (copied); calib may be NULL (all raw) or
 * hold n_cols entries. Returns 0, TN_EINVAL or TN_ENOMEM. */
int tn_sim_record_new(tn_sim_record **out, int n_cols,
                      const char *const *names, const tn_sim_calib *calib);
void tn_sim_record_free(tn_sim_record *r);
/* Set column col's calibration. 0 or TN_EINVAL. */
int tn_sim_record_set_calib(tn_sim_record *r, int col, tn_sim_calib c);
/* Rename column col (copied); an empty name leaves the column out of the
 * CSV. 0, TN_EINVAL or TN_ENOMEM. */
int tn_sim_record_set_name(tn_sim_record *r, int col, const char *name);

/* Append one row: time t_s and raw[n_cols]. 0, TN_ENOMEM or TN_ELIMIT (more
 * than TN_SIM_RECORD_MAX_ROWS rows). */
#define TN_SIM_RECORD_MAX_ROWS 50000000
int tn_sim_record_add(tn_sim_record *r, double t_s, const double *raw);

int tn_sim_record_n_rows(const tn_sim_record *r);

/* Write the CSV (header + rows; 6 decimals for time, 3 for degrees, 2 for
 * raw units) to f. 0 or TN_EIO. */
int tn_sim_record_write_csv(const tn_sim_record *r, FILE *f);

#endif
