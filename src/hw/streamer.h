/* The real-time streamer: plays a joint trajectory (core/traj.h) on open
 * devices from one thread per rig, at absolute deadlines on one clock (the
 * system's CLOCK_MONOTONIC, or an injected one for simulated time), per
 * device where the devices' rates differ, sampling the trajectory between
 * its frames (cubic Hermite with its velocities, Catmull-Rom without,
 * linear at the ends), sending one batched write_targets per device per
 * tick, and running every command through the safety limiter (safety.h)
 * first, whatever the trajectory says.
 *
 * Around playback:
 *  - before the first command: the bus budget (budget.h), a presence check
 *    of every device (tn_dev_check), start positions read back and
 *    validated (inside the channel's range and the joint's limits plus a
 *    margin, two reads alike; else re-read, else "unknown"), on-device speed
 *    limits, torque on, device watchdogs armed;
 *  - a joint whose start position is unknown (no read-back, an output that
 *    is off, a failed or implausible read) gets its park pose as its first
 *    command, held for park_s, and the soft start ramps from there: nothing
 *    can ramp a move whose start it does not know, so that one move is the
 *    servo's own and the result says so;
 *  - while playing: every transaction capped at the end of its tick
 *    (tn_dev_set_deadline), a failed write, read-back or health poll retried
 *    once when the tick has time left, read-backs checked for plausibility
 *    against the joint's speed, a health poll (read_status) about ten times
 *    a second, device-reported error bits, a limp servo and a tracking error
 *    beyond its limit turned into faults (on a device without reply
 *    checksums, a report must repeat within a second); a fault is also a
 *    lost link at once, max_errors failed writes in a row, more than
 *    error_rate of the ticks in the last error_window_s, or silence: no
 *    believable read-back, or no answer at all, for tracking_s (lost
 *    replies are retried and counted, not faults). A servo that reported a
 *    hardware fault or was found limp gets no further command;
 *  - a host stall re-establishes time instead of catching up: playback
 *    resumes where it paused, every command within one tick's step of the
 *    last one;
 *  - the stop (hold, ramp to rest, relax) on the end, a stop request, a
 *    device fault or a late host runs on EVERY device, the faulted one
 *    included (retried each tick within its deadline), to completion, then
 *    each device's arrival is confirmed by read-back where it can be.
 * Telemetry (lateness percentiles from a fixed histogram, missed deadlines,
 * bytes per second, errors by kind, tracking error per joint, first-move
 * speed, how each device started and stopped) and an optional preallocated
 * log of every tick.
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
 * and tn_stream_request_stop are the only ways to talk to it, and the
 * thread looks at them at least every 50 ms, whatever the rate. Results
 * are read after tn_stream_wait.
 *
 * Time: with cfg.clock set (a tn_clock_manual), the thread sleeps on that
 * clock and every device's link must run on the same clock
 * (tn_link_set_clock): the whole stream is then deterministic simulated
 * time, as the virtual-time simulator and the fault tests use it. */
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

/* What a device fault does (the rig's safety.on_fault). Whatever the
 * policy, a fault makes the result non-zero. */
typedef enum tn_stream_fault_policy {
  TN_STREAM_FAULT_STOP,    /* every device performs the stop behaviour */
  TN_STREAM_FAULT_DISABLE, /* that device performs the stop on its own and
                              is then left alone; the others play on */
  TN_STREAM_FAULT_IGNORE,  /* count it and keep playing */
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
  double park_rad;      /* where the figure is parked: the first command of
                           a joint whose start position is unknown; NaN (or
                           outside lim): rest_rad */
  double track_rad;     /* |command - read-back| beyond this for tracking_s
                           is a fault; 0: safety.tracking_rad; < 0: never */
  int traj_index;       /* column in the trajectory, or -1: hold rest */
  int device;           /* index into tn_stream_config.devices */
  int channel;          /* index into that device's channel table */
} tn_stream_joint;

typedef struct tn_stream_device {
  tn_dev *dev;          /* borrowed, open; used by the stream's thread only
                           between tn_stream_start and tn_stream_wait */
  double rate_hz;       /* 0: the stream's rate_hz */
  int readback_every;   /* read positions every N ticks (0: never; start
                           positions are read whenever the device can) */
  tn_ns turnaround_ns;  /* per reply, for the budget (USB-serial latency) */
  int status_every;     /* health poll (read_status) every N ticks, in the
                           tick's spare time; 0: about 10 Hz where the
                           device has one; < 0: never */
  int no_check;         /* 1: write-only wiring, no return line: no
                           presence check, no read-back (start positions
                           are unknown), no health polls */
} tn_stream_device;

typedef struct tn_stream_safety {
  double soft_start_s;    /* shortest ramp to the first frame (>= 0) */
  tn_stream_stop stop;
  int watchdog_ms;        /* a tick this late stops the rig; also the
                             timeout armed in devices that have one; 0 off */
  tn_stream_fault_policy on_fault;
  int max_errors;         /* failed ticks in a row that make a fault (>= 1) */
  double error_rate;      /* failed share of the ticks in the window that
                             makes a fault (0 < x <= 1); 0: 0.05 */
  double error_window_s;  /* that window; 0: 1 s */
  double tracking_rad;    /* default per-joint tracking limit; 0: 20 deg */
  double tracking_s;      /* how long it must persist; 0: 0.25 s */
  double park_s;          /* the park pose is held this long before the soft
                             start when a joint's start is unknown (>= 0) */
  double readback_margin_rad; /* a read-back may lie this far outside the
                                 joint's limits and still be believed; 0: 5
                                 deg */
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
  double rate_hz;                  /* 1..100000 */
  tn_stream_safety safety;
  tn_stream_play play;
  tn_stream_budget_policy budget;
  double max_load;      /* bus share allowed (0 < x <= 1; 0 = 0.9) */
  int realtime;         /* try SCHED_FIFO (rt_priority, 0 = 50) and
                           mlockall; falls back with a message */
  int rt_priority;
  /* Non-zero = stop; 2 or more (a second signal) also hurries the stop to
   * the shortest one the limits allow (ramp to rest becomes hold). May be
   * NULL. */
  volatile sig_atomic_t *stop_flag;
  const tn_clock *clock; /* NULL: the system clock; borrowed */
  tn_ns start_at_ns;    /* clock time of the first tick; 0 (or a time
                           already past) = one period after start */
  long log_capacity;    /* rows to preallocate for the tick log (0: none);
                           rows beyond it are counted, not kept */
  /* Optional, called on the streaming thread just before the first tick's
   * writes and after every tick's writes: fill pos_rad[n_joints] with each joint's
   * actual position (NaN where unknown; read-back values are already
   * there). Must not block for long. A simulator's physical state is the
   * usual source. */
  void (*observe)(void *user, tn_ns now, double *pos_rad);
  void *observe_user;
} tn_stream_config;

/* Safety 2 s, ramp to rest, 250 ms watchdog, fault stops, 3 errors in a
 * row or 5 % over 1 s, tracking 20 deg for 0.25 s, park 0.5 s; play speed
 * 1, one loop, whole trajectory; refuse over budget; 50 Hz; system clock. */
void tn_stream_config_init(tn_stream_config *c);

/* Why the stream ended. */
typedef enum tn_stream_end {
  TN_STREAM_END_DONE,     /* played to the end */
  TN_STREAM_END_STOPPED,  /* a stop request */
  TN_STREAM_END_FAULT,    /* a device fault under the stop policy, or no
                             device left under disable */
  TN_STREAM_END_WATCHDOG, /* the host was later than watchdog_ms */
} tn_stream_end;

/* How a joint's soft start began. */
typedef enum tn_stream_start_kind {
  TN_STREAM_START_READBACK,    /* read back: in range, two reads alike */
  TN_STREAM_START_NO_READBACK, /* the device cannot read positions: park */
  TN_STREAM_START_OFF,         /* the device reports no position (a Maestro
                                  output that is off): park */
  TN_STREAM_START_FAILED,      /* reads failed or were implausible after
                                  retries: park */
} tn_stream_start_kind;

/* How a device's stop ended. */
typedef enum tn_stream_reach {
  TN_STREAM_REACH_NONE,        /* no stop ran on it */
  TN_STREAM_REACH_CONFIRMED,   /* read back at the stop targets (relax: a
                                  status read says torque off) */
  TN_STREAM_REACH_COMMANDED,   /* sent and accepted; the device cannot say
                                  where it is */
  TN_STREAM_REACH_NOT_REACHED, /* it did not answer, or read back elsewhere */
} tn_stream_reach;

/* Lateness histogram: 1 us bins to 1024 us, then 64 bins per octave (1.6 %
 * resolution) to about 1 s, one overflow bin. Percentiles read the upper
 * edge of their bin. */
#define TN_STREAM_HIST_BINS (1024 + 10 * 64 + 1)

typedef struct tn_stream_result {
  tn_stream_end end;
  int status;          /* what tn_stream_wait returned */
  int complete;        /* 1: every device performed the whole requested
                          range (ended done, no fault, no device disabled,
                          every start position established where read-back
                          was asked) */
  double duration_s;   /* first tick to last */
  double park_s;       /* the park hold actually used (0: none) */
  double soft_start_s; /* the ramp actually used */
  double stop_s;       /* time spent in the stop behaviour (>= 0) */
  int stop_settled;    /* 1 when every command came to rest on its stop
                          target within the bound */
  int stop_hurried;    /* a second stop request shortened the stop */
  uint64_t ticks;      /* wake-ups */
  uint64_t missed;     /* deadlines passed without a write (late host) */
  double stall_max_s;  /* the longest host stall time was re-established
                          after (0: none) */
  tn_ns late_p50_ns, late_p99_ns, late_max_ns; /* tick lateness */
  /* Thread CPU time per tick, until the stop (whose confirming read-backs
   * are not the show's cost). */
  double cpu_mean_us, cpu_max_us;
  int n_start_readback; /* joints whose soft start began at a read-back */
  int n_start_unknown;  /* joints that began at their park pose */
  int n_start_failed;   /* of those, read-backs that failed or lied */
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
  tn_stream_start_kind start; /* how */
  double first_move_rad_s; /* the fastest observed speed while parking and
                              in the soft start (the move to the first
                              command of a servo whose start was unknown is
                              the servo's own); NaN when never observed */
  double stop_error_rad;   /* |read-back - stop target| at the end; NaN when
                              not read back */
} tn_stream_joint_stats;

typedef struct tn_stream_device_stats {
  double rate_hz;        /* the rate it ran at (after the budget) */
  int rate_lowered;      /* 1: the budget lowered it */
  tn_budget_report budget; /* at rate_hz */
  int check;             /* presence check: 1 answered, 0 skipped (no_check
                            or write-only protocol), < 0 the failure */
  uint64_t ticks;        /* write_targets calls */
  uint64_t write_errors, read_errors; /* failed attempts, retries included */
  uint64_t retries;         /* second attempts within the same tick */
  uint64_t retries_skipped; /* failures with no time left in the tick for one */
  uint64_t ticks_failed;    /* ticks whose write, read-back or poll failed
                               even after the retry */
  uint64_t readback_rejected; /* read-backs outside what the joint can do */
  uint64_t readbacks_skipped; /* due, but the tick had no room left (another
                                 device's timeouts used it) */
  uint64_t readbacks_failed;  /* read-backs lost even after the retry */
  uint64_t reports_unconfirmed; /* error reports of a device without reply
                                   checksums that did not repeat within a
                                   second (taken for noise) */
  int quarantined;       /* channels taken out of the show after a hardware
                            fault or found limp (no further commands) */
  uint64_t polls, polls_failed, polls_skipped; /* health polls; skipped: no
                                                  spare time in the tick */
  double tx_bytes_per_s, rx_bytes_per_s; /* link counters over duration */
  tn_dev_stats dev;      /* the device's own counters (errors by kind) */
  int watchdog;          /* 1 armed, 0 none, < 0 the arm error */
  int faulted;           /* times this device faulted (0: never) */
  int fault_code;        /* TN_E code that made the last fault */
  uint32_t fault_bits;   /* device-reported error bits of the last fault */
  double fault_at_s;     /* when (since the first tick) */
  int disabled;          /* 1: on_fault disable took it out of the show */
  tn_stream_reach reach; /* how its stop ended */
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

/* Everything before the first command, on the calling thread: check every
 * device's presence, read and validate start poses (tn_stream_joint_stats
 * then says how each joint will start), set on-device speed limits, switch
 * torque on, arm the watchdogs. 0, TN_ESTATE (already prepared or started),
 * or the presence check's error (TN_ETIMEOUT, ...) with tn_stream_errmsg
 * naming the device; after a failure nothing was sent but the checks. */
int tn_stream_prepare(tn_stream *s);
/* Prepare (when not done yet) and start the thread. 0, TN_ESTATE (already
 * started), TN_EIO (thread creation failed), or tn_stream_prepare's
 * errors. */
int tn_stream_start(tn_stream *s);
/* Why tn_stream_start failed ("" when it did not). */
const char *tn_stream_errmsg(const tn_stream *s);
/* After tn_stream_start: 1 when the thread runs SCHED_FIFO; *why (may be
 * NULL) gets what was refused ("" when nothing: SCHED_FIFO and locked
 * memory both in effect). Static storage of the stream. */
int tn_stream_realtime(const tn_stream *s, const char **why);
/* Ask the thread to stop (stop behaviour follows); a second call hurries
 * the stop. Any thread. */
void tn_stream_request_stop(tn_stream *s);
/* Wait for the end (the stop behaviour included), disarm the watchdogs.
 * Returns 0 only when the result is complete (played to the end, every
 * device, no fault), TN_EINTR after a stop request, TN_ESAFETY after a
 * fault, the watchdog or an incomplete show, TN_ESTATE when not started.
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
 * "watchdog"; "readback", "no_readback", "off", "failed"; "none",
 * "confirmed", "commanded", "not_reached". Static. */
const char *tn_stream_stop_name(tn_stream_stop s);
const char *tn_stream_end_name(tn_stream_end e);
const char *tn_stream_start_name(tn_stream_start_kind k);
const char *tn_stream_reach_name(tn_stream_reach r);

#endif
