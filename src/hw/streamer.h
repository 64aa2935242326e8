/* The real-time streamer: plays a joint trajectory (core/traj.h) on open
 * devices from one thread per rig, at absolute CLOCK_MONOTONIC deadlines
 * (per device where the devices' rates differ), sampling the trajectory
 * between its frames (cubic Hermite with its velocities, Catmull-Rom
 * without, linear at the ends), sending one batched write_targets per device
 * per tick, and running every command through the safety limiter
 * (safety.h) first, whatever the trajectory says. Around playback: a bus
 * budget before it starts (budget.h), a soft start from the read-back or
 * rest pose, the device watchdogs armed, and a stop behaviour (hold, ramp to
 * rest, relax) on the end, a stop request, a device fault or a late host.
 * Telemetry (lateness percentiles from a fixed histogram, missed deadlines,
 * bytes per second, errors by kind, tracking error per joint) and an
 * optional preallocated log of every tick.
 *
 * The streamer takes plain types: the caller (the CLI) turns a rig into
 * tn_stream_joint / tn_stream_device and opens the devices. It does not
 * know mocap, rig files or the simulator.
 *
 * Real time: everything is allocated in tn_stream_new; the thread does not
 * allocate, print or take locks of ours (the observe hook is the caller's).
 *
 * Threads: tn_stream_* functions are called from one controlling thread.
 * While the stream runs, the devices belong to its thread; the stop flag
 * (a sig_atomic_t the caller may set from a signal handler or any thread)
 * and tn_stream_request_stop are the only ways to talk to it. Results are
 * read after tn_stream_wait. */
#ifndef TN_HW_STREAMER_H
#define TN_HW_STREAMER_H

#include "core/clock.h"
#include "core/traj.h"
#include "hw/budget.h"
#include "hw/device.h"
#include "hw/safety.h"

#include <signal.h>
#include <stddef.h>
#include <stdint.h>

typedef struct tn_stream tn_stream;

/* What "stop" means (the rig's safety.stop). */
typedef enum tn_stream_stop {
  TN_STREAM_STOP_HOLD,         /* brake within the limits, hold there */
  TN_STREAM_STOP_RAMP_TO_REST, /* move every joint to rest within limits */
  TN_STREAM_STOP_RELAX,        /* torque (pulses) off at once */
} tn_stream_stop;

/* What a device fault does (the rig's safety.on_fault). A fault is
 * max_errors consecutive failed ticks, or a lost link (TN_EGONE,
 * TN_ECLOSED) at once. A failed write or read-back (other than a lost link)
 * is retried once within its tick when the time left in the tick is at
 * least what the failed attempt took; the tick fails only when the retry
 * fails too or there was no time for it. */
typedef enum tn_stream_fault_policy {
  TN_STREAM_FAULT_STOP,    /* the whole rig stops (stop behaviour) */
  TN_STREAM_FAULT_DISABLE, /* drop that device, the others play on */
  TN_STREAM_FAULT_IGNORE,  /* count it and keep trying */
} tn_stream_fault_policy;

/* What tn_stream_new does when a device's bus cannot carry its rate. */
typedef enum tn_stream_budget_policy {
  TN_STREAM_BUDGET_REFUSE, /* TN_EBUDGET with the explanation in errmsg */
  TN_STREAM_BUDGET_LOWER,  /* run that device at the rate it can carry */
} tn_stream_budget_policy;

/* One joint: its limits, rest angle, where it comes from and goes to. */
typedef struct tn_stream_joint {
  const char *name;     /* borrowed, for messages and the log */
  tn_safety_limits lim; /* rad, rad/s, rad/s^2 */
  double rest_rad;      /* inside lim */
  int traj_index;       /* column in the trajectory, or -1: hold rest */
  int device;           /* index into tn_stream_config.devices */
  int channel;          /* index into that device's channel table */
} tn_stream_joint;

typedef struct tn_stream_device {
  tn_dev *dev;          /* borrowed, open; used by the stream's thread only
                           between tn_stream_start and tn_stream_wait */
  double rate_hz;       /* 0: the stream's rate_hz */
  int readback_every;   /* read positions every N ticks (0: never) */
  tn_ns turnaround_ns;  /* per reply, for the budget (USB-serial latency) */
} tn_stream_device;

typedef struct tn_stream_safety {
  double soft_start_s;    /* shortest ramp to the first frame (>= 0) */
  tn_stream_stop stop;
  int watchdog_ms;        /* a tick this late stops the rig; also the
                             timeout armed in devices that have one; 0 off */
  tn_stream_fault_policy on_fault;
  int max_errors;         /* consecutive failures that make a fault (>= 1) */
} tn_stream_safety;

typedef struct tn_stream_play {
  double speed;  /* trajectory seconds per second (> 0; 0 means 1) */
  int loops;     /* times to play [from, to]; 0 = until stopped */
  double from_s; /* start of the played segment, trajectory time */
  double to_s;   /* end; < 0 or beyond the end = the end */
  int hold_end;  /* after the last loop hold the last frame until stopped */
} tn_stream_play;

typedef struct tn_stream_config {
  const tn_traj *traj; /* borrowed, read-only while streaming */
  const tn_stream_joint *joints; /* copied */
  int n_joints;                  /* 1..TN_TRAJ_MAX_JOINTS */
  const tn_stream_device *devices; /* copied */
  int n_devices;                   /* 1..64 */
  double rate_hz;                  /* > 0 */
  tn_stream_safety safety;
  tn_stream_play play;
  tn_stream_budget_policy budget;
  double max_load;      /* bus share allowed (0 < x <= 1; 0 = 0.9) */
  int realtime;         /* try SCHED_FIFO (rt_priority, 0 = 50) and
                           mlockall; falls back with a message */
  int rt_priority;
  volatile sig_atomic_t *stop_flag; /* may be NULL; non-zero = stop */
  tn_ns start_at_ns;    /* CLOCK_MONOTONIC time of the first tick; 0 (or a
                           time already past) = one period after start */
  long log_capacity;    /* rows to preallocate for the tick log (0: none);
                           rows beyond it are counted, not kept */
  /* Optional, called on the streaming thread after every tick's writes:
   * fill pos_rad[n_joints] with each joint's actual position (NaN where
   * unknown; read-back values are already there). Must not block for long.
   * A simulator's physical state is the usual source. */
  void (*observe)(void *user, tn_ns now, double *pos_rad);
  void *observe_user;
} tn_stream_config;

/* Safety 2 s, ramp to rest, 250 ms watchdog, fault stops, 3 errors; play
 * speed 1, one loop, whole trajectory; refuse over budget; 50 Hz. */
void tn_stream_config_init(tn_stream_config *c);

/* Why the stream ended. */
typedef enum tn_stream_end {
  TN_STREAM_END_DONE,     /* played to the end */
  TN_STREAM_END_STOPPED,  /* a stop request */
  TN_STREAM_END_FAULT,    /* a device fault under the stop policy, or no
                             device left under disable */
  TN_STREAM_END_WATCHDOG, /* the host was later than watchdog_ms */
} tn_stream_end;

/* Lateness histogram: 1 us bins to 1024 us, then 64 bins per octave (1.6 %
 * resolution) to about 1 s, one overflow bin. Percentiles read the upper
 * edge of their bin. */
#define TN_STREAM_HIST_BINS (1024 + 10 * 64 + 1)

typedef struct tn_stream_result {
  tn_stream_end end;
  int status;          /* what tn_stream_wait returned */
  double duration_s;   /* first tick to last */
  double soft_start_s; /* the ramp actually used */
  double stop_s;       /* time spent in the stop behaviour */
  int stop_settled;    /* 1 when every joint came to rest in time */
  uint64_t ticks;      /* wake-ups */
  uint64_t missed;     /* deadlines passed without a write (late host) */
  tn_ns late_p50_ns, late_p99_ns, late_max_ns; /* tick lateness */
  double cpu_mean_us, cpu_max_us; /* thread CPU time per tick */
  int n_start_readback; /* joints whose soft start began at a read-back */
  int faults;          /* device faults (under the ignore policy one device
                          may fault more than once) */
  int rt_active;       /* SCHED_FIFO in force */
  char rt_msg[192];    /* why not, or "" */
  char msg[256];       /* the end in words ("device 'bus' fault: ...") */
} tn_stream_result;

typedef struct tn_stream_joint_stats {
  uint64_t pos_limited, vel_limited, acc_limited, braked; /* ticks */
  double track_max_rad; /* max |command - actual| while playing (the soft
                           start and the stop are not counted) */
  double track_rms_rad;
  uint64_t track_n;     /* ticks with an actual position */
  double start_rad;     /* where the soft start began */
  int start_readback;   /* 1: start_rad was read back */
} tn_stream_joint_stats;

typedef struct tn_stream_device_stats {
  double rate_hz;        /* the rate it ran at (after the budget) */
  int rate_lowered;      /* 1: the budget lowered it */
  tn_budget_report budget;
  uint64_t ticks;        /* write_targets calls */
  uint64_t write_errors, read_errors; /* failed attempts, retries included */
  uint64_t retries;         /* second attempts within the same tick */
  uint64_t retries_skipped; /* failures with no time left in the tick for one */
  double tx_bytes_per_s, rx_bytes_per_s; /* link counters over duration */
  tn_dev_stats dev;      /* the device's own counters (errors by kind) */
  int watchdog;          /* 1 armed, 0 none, < 0 the arm error */
  int faulted;           /* times this device faulted (0: never) */
  int fault_code;        /* TN_E code that made the last fault */
  char fault_msg[192];
} tn_stream_device_stats;

/* Check the configuration, copy it, run the bus budget for every device and
 * preallocate everything. Returns 0 and *out, or TN_EINVAL (message in
 * errmsg: which joint or device, why), TN_EBUDGET (the budget's
 * explanation in errmsg, refuse policy), TN_ENOMEM. errmsg may be NULL. */
int tn_stream_new(tn_stream **out, const tn_stream_config *cfg, char *errmsg,
                  size_t errlen);
/* Free; accepts NULL. A running stream is stopped and joined first. */
void tn_stream_free(tn_stream *s);

/* Budget reports are available right after tn_stream_new. */
const tn_budget_report *tn_stream_budget(const tn_stream *s, int device);

/* Read start poses, switch torque on where the device has torque control,
 * arm the watchdogs and start the thread. 0, TN_ESTATE
 * (already started), TN_EIO (thread creation failed). */
int tn_stream_start(tn_stream *s);
/* Ask the thread to stop (stop behaviour follows). Any thread. */
void tn_stream_request_stop(tn_stream *s);
/* Wait for the end (the stop behaviour included), disarm the watchdogs.
 * Returns 0 when played to the end, TN_EINTR after a stop request,
 * TN_ESAFETY after a fault or the watchdog, TN_ESTATE when not started.
 * res (may be NULL) gets the result. */
int tn_stream_wait(tn_stream *s, tn_stream_result *res);
/* start + wait. */
int tn_stream_run(tn_stream *s, tn_stream_result *res);

/* After tn_stream_wait (or tn_stream_new for the rates): 0 or TN_EINVAL. */
int tn_stream_joint_stats_get(const tn_stream *s, int j,
                              tn_stream_joint_stats *out);
int tn_stream_device_stats_get(const tn_stream *s, int k,
                               tn_stream_device_stats *out);

/* The tick log, after tn_stream_wait: rows kept (<= log_capacity), rows
 * dropped; row i's time (s since the first tick), commands and actual
 * positions (n_joints each, rad, NaN where unknown). Pointers are owned by
 * the stream. */
long tn_stream_log_rows(const tn_stream *s, long *dropped);
int tn_stream_log_row(const tn_stream *s, long i, double *t_s,
                      const double **cmd_rad, const double **pos_rad);

/* Sample joint column j of t at time t_s: cubic Hermite between frames
 * with the trajectory's velocities (Catmull-Rom tangents when it has none),
 * clamped at the ends. *vel (may be NULL) gets the derivative. */
double tn_stream_sample(const tn_traj *t, int j, double t_s, double *vel);

/* "hold", "ramp_to_rest", "relax"; "done", "stopped", "fault",
 * "watchdog". Static. */
const char *tn_stream_stop_name(tn_stream_stop s);
const char *tn_stream_end_name(tn_stream_end e);

#endif
