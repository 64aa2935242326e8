/* The streaming thread and its bookkeeping (streamer.h). One thread wakes at
 * the earliest device deadline (and at least every WAKE_NS to look at the
 * stop flag), advances the playback phase (park, soft start, play, hold at
 * the end, stop), runs each due device's joints through the limiter, sends
 * one batch per device, reads back and polls health in the tick's spare
 * time, and turns what comes back into faults. Deliberately not here: the
 * limiter's arithmetic (safety.c), the budget's (budget.c), protocol bytes
 * (the drivers), anything about rigs or the simulator. */
#include "hw/streamer.h"

#include "core/alloc.h"
#include "core/err.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#define MAX_DEVICES 64
#define DEG (3.14159265358979323846 / 180.0)
/* Settled means within this of the stop target and this slow (rad, rad/s):
 * the follower lands exactly, so only rounding is left. */
#define SETTLE_EPS 1e-9
/* The longest the thread sleeps without looking at the stop flag, and the
 * longest one tick may spend talking to its devices: a signal is acted on
 * within 100 ms at any rate, and a slow, silent or flooding device cannot
 * hold the thread past its tick. */
#define WAKE_NS (50 * TN_NS_PER_MS)
#define TICK_CAP_NS (100 * TN_NS_PER_MS)
/* Start positions: at most this many reads per channel to find two alike,
 * each bounded; the presence check's own bound. */
#define START_READS 6
#define START_CAP_NS (300 * TN_NS_PER_MS)
#define CHECK_CAP_NS (2 * TN_NS_PER_S)
/* Two start reads agree within this (plus three device units): a limp arm
 * may sag a little between them, a corrupt byte moves it by far more. */
#define START_AGREE_RAD (1.0 * DEG)
/* After the stop's commands have settled, read-backs may take this long to
 * show the servos there, within this tolerance. */
#define CONFIRM_S 1.0
#define REACH_TOL_RAD (2.0 * DEG)
/* Health polls about this often where the device has them. */
#define POLL_HZ 10.0
/* The lowest rate: below it a stop would wait most of a second for its
 * first command. */
#define MIN_RATE_HZ 1.0
#define MAX_WINDOW 8192

typedef enum phase {
  PH_PARK,
  PH_SOFT,
  PH_PLAY,
  PH_HOLD_END,
  PH_STOP,
  PH_DONE,
} phase;

/* A device's own state in the show: playing with the rest, performing its
 * stop (the whole rig's, or its own under on_fault disable), or finished. */
typedef enum dmode {
  DM_PLAY,
  DM_STOP,
  DM_IDLE,
} dmode;

typedef struct dev_state {
  tn_dev *dev;
  tn_ns period_ns;
  double period_s;
  tn_ns next;
  int n;            /* joints on this device */
  int *jidx;        /* n joint indexes */
  int *ch;          /* n channel indexes */
  double *cmd;      /* n */
  double *pos;      /* n, the last read-back */
  double *rb_last;  /* n, the last believed read-back (NaN: none) */
  tn_ns *rb_last_t; /* n, when */
  double *ang_lo, *ang_hi; /* n, the channel's device range as angles */
  double *unit_rad; /* n, one device unit as an angle */
  int active;       /* has joints: part of the show */
  dmode mode;
  int in_fault;     /* faulted: its errors make no further faults */
  int consec;
  uint8_t *win;     /* failed ticks in the error window (ring) */
  int win_n, win_pos, win_fail;
  int readback_every;
  int readback_asked; /* the caller asked for read-back */
  int can_read;     /* the device reads positions and has a return line */
  int status_every, status_count, status_rr;
  tn_ns poll_ns;    /* one health poll that is answered, its reply
                       included: the room it needs in a tick */
  tn_ns rb_ns;      /* the same for one read-back */
  long stop_ticks, stop_bound, confirm_ticks, confirm_max;
  int cmd_settled;
  uint8_t *confirmed; /* n: read back at its stop target */
  uint8_t *quar;    /* n: out of the show (a hardware fault, found limp) */
  int n_quar;
  int *wch;         /* the channels a write goes to (not quarantined) */
  double *wcmd;
  int wn;
  int rb_consec, poll_consec; /* read-backs lost in a row; ticks with a
                                 lost poll and no answer at all in a row */
  tn_ns rb_lost_t, poll_lost_t; /* the first of each run of losses */
  uint32_t pend_bits; /* an unchecked device's report, not yet repeated */
  tn_ns pend_t;
  int conf_next;    /* the next channel the confirmation reads */
  int rd_k, rd_m;   /* the channels [rd_k, rd_k + rd_m) a read covers */
  int last_write_ok;
  tn_ns last_write_t; /* the last tick a write got out */
  int expect_holding; /* outputs are on: a limp status is a fault */
  tn_ns wd_ns;      /* the device watchdog armed, 0 none */
  tn_stream_device_stats st;
} dev_state;

struct tn_stream {
  tn_stream_config cfg;
  const tn_clock *clk;
  tn_stream_joint *joints;
  tn_stream_device *devices;
  int nj, nd;
  dev_state *ds;
  tn_safety_follower *fol;
  double *p0, *q0, *stop_target, *cmd, *pos, *rb, *track_sq, *track_lim;
  double *fm_pos;
  tn_ns *fm_t, *track_since;
  tn_stream_joint_stats *jst;
  double *log_t, *log_cmd, *log_pos;
  long log_cap, log_n, log_dropped;
  uint64_t hist[TN_STREAM_HIST_BINS];
  /* playback in trajectory time */
  double from_s, to_s, seg_s, speed, play_total_s; /* total < 0: forever */
  double park_s, soft_s;
  /* t0 is the first tick (the log's origin, never moved); the phase
   * origins move forward by a stall so playback resumes where it paused. */
  tn_ns t0, soft_t0, play_t0, stop_t0, last_tick;
  tn_ns min_period;
  phase ph;
  tn_stream_end end;
  int hurried;
  double cpu_sum_us;
  long cpu_n;
  pthread_t th;
  int prepared, started, joined;
  volatile sig_atomic_t stop_req;
  char errmsg[256];
  tn_stream_result res;
};

static const char *const stop_names[] = {"hold", "ramp_to_rest", "relax"};
static const char *const end_names[] = {"done", "stopped", "fault",
                                        "watchdog"};
static const char *const start_names[] = {"readback", "no_readback", "off",
                                          "failed"};
static const char *const reach_names[] = {"none", "confirmed", "commanded",
                                          "not_reached"};

const char *tn_stream_stop_name(tn_stream_stop s) {
  return (unsigned)s < 3 ? stop_names[s] : "unknown";
}
const char *tn_stream_end_name(tn_stream_end e) {
  return (unsigned)e < 4 ? end_names[e] : "unknown";
}
const char *tn_stream_start_name(tn_stream_start_kind k) {
  return (unsigned)k < 4 ? start_names[k] : "unknown";
}
const char *tn_stream_reach_name(tn_stream_reach r) {
  return (unsigned)r < 4 ? reach_names[r] : "unknown";
}

void tn_stream_config_init(tn_stream_config *c) {
  memset(c, 0, sizeof *c);
  c->rate_hz = 50;
  c->safety.soft_start_s = 2;
  c->safety.stop = TN_STREAM_STOP_RAMP_TO_REST;
  c->safety.watchdog_ms = 250;
  c->safety.on_fault = TN_STREAM_FAULT_STOP;
  c->safety.max_errors = 3;
  c->safety.error_rate = 0.05;
  c->safety.error_window_s = 1;
  c->safety.tracking_rad = 20 * DEG;
  c->safety.tracking_s = 0.25;
  c->safety.park_s = 0.5;
  c->safety.readback_margin_rad = 5 * DEG;
  c->play.speed = 1;
  c->play.loops = 1;
  c->play.to_s = -1;
  c->budget = TN_STREAM_BUDGET_REFUSE;
}

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static int fail(char *errmsg, size_t errlen, const char *fmt, ...) {
  if (errmsg && errlen) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(errmsg, errlen, fmt, ap);
    va_end(ap);
  }
  return TN_EINVAL;
}

static tn_ns clk_now(const tn_stream *s) { return s->clk->now(s->clk->user); }

/* ---- trajectory sampling ------------------------------------------------ */

double tn_stream_sample(const tn_traj *t, int j, double t_s, double *vel) {
  const int nf = t->n_frames, nj = t->n_joints;
  const double h = t->period_s;
  if (nf < 2 || !(t_s > 0)) {
    if (vel)
      *vel = 0;
    return t->pos[j];
  }
  double fpos = t_s / h;
  if (fpos >= (double)(nf - 1)) {
    if (vel)
      *vel = 0;
    return t->pos[(size_t)(nf - 1) * (size_t)nj + (size_t)j];
  }
  int i = (int)fpos;
  double u = fpos - i;
  const double *P = t->pos;
  double p0 = P[(size_t)i * (size_t)nj + (size_t)j];
  double p1 = P[(size_t)(i + 1) * (size_t)nj + (size_t)j];
  double m0, m1; /* tangents, units per frame */
  if (t->vel) {
    m0 = t->vel[(size_t)i * (size_t)nj + (size_t)j] * h;
    m1 = t->vel[(size_t)(i + 1) * (size_t)nj + (size_t)j] * h;
  } else if (nf >= 3) {
    double pm = i > 0 ? P[(size_t)(i - 1) * (size_t)nj + (size_t)j] : p0;
    double pp = i + 2 < nf ? P[(size_t)(i + 2) * (size_t)nj + (size_t)j] : p1;
    m0 = i > 0 ? 0.5 * (p1 - pm) : p1 - p0;
    m1 = i + 2 < nf ? 0.5 * (pp - p0) : p1 - p0;
  } else {
    /* Two frames carry no curvature: linear. */
    if (vel)
      *vel = (p1 - p0) / h;
    return p0 + u * (p1 - p0);
  }
  double u2 = u * u, u3 = u2 * u;
  double x = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 +
             (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * m1;
  if (vel)
    *vel = ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * m0 +
            (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * m1) /
           h;
  return x;
}

/* ---- lateness histogram ------------------------------------------------- */

/* 1 us bins below 1024 us; above, each octave [2^k, 2^(k+1)) us split into
 * 64 bins (1.6 % resolution) up to 2^20 us (about 1 s); one overflow bin. */
#define HIST_LINEAR 1024
#define HIST_SUB 64

static int hist_bin(tn_ns late) {
  if (late < 0)
    late = 0;
  uint64_t us = (uint64_t)(late / TN_NS_PER_US);
  if (us < HIST_LINEAR)
    return (int)us;
  int k = 63 - __builtin_clzll(us); /* 10.. */
  if (k >= 20)
    return TN_STREAM_HIST_BINS - 1;
  uint64_t sub = (us - ((uint64_t)1 << k)) >> (k - 6);
  return HIST_LINEAR + (k - 10) * HIST_SUB + (int)sub;
}

/* Upper edge of a bin, ns: a percentile never reads better than it was. */
static tn_ns hist_upper(int b) {
  if (b < HIST_LINEAR)
    return (tn_ns)(b + 1) * TN_NS_PER_US;
  if (b >= TN_STREAM_HIST_BINS - 1)
    return INT64_MAX;
  int k = 10 + (b - HIST_LINEAR) / HIST_SUB, sub = (b - HIST_LINEAR) % HIST_SUB;
  uint64_t us = ((uint64_t)1 << k) + ((uint64_t)(sub + 1) << (k - 6));
  return (tn_ns)us * TN_NS_PER_US;
}

static tn_ns hist_pct(const tn_stream *s, double q, tn_ns max) {
  uint64_t n = 0;
  for (int b = 0; b < TN_STREAM_HIST_BINS; b++)
    n += s->hist[b];
  if (n == 0)
    return 0;
  uint64_t want = (uint64_t)ceil(q * (double)n), c = 0;
  if (want < 1)
    want = 1;
  for (int b = 0; b < TN_STREAM_HIST_BINS; b++) {
    c += s->hist[b];
    if (c >= want) {
      tn_ns u = hist_upper(b);
      return u < max ? u : max;
    }
  }
  return max;
}

/* ---- setup -------------------------------------------------------------- */

static double clampd(double x, double lo, double hi) {
  return x < lo ? lo : x > hi ? hi : x;
}

static const char *dev_name(const dev_state *d) {
  const tn_hw_device_config *c = tn_dev_config(d->dev);
  return c && c->name ? c->name : "?";
}

void tn_stream_free(tn_stream *s) {
  if (!s)
    return;
  if (s->started && !s->joined) {
    tn_stream_request_stop(s);
    pthread_join(s->th, NULL);
    s->joined = 1;
  }
  if (s->ds)
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      tn_free(d->jidx);
      tn_free(d->ch);
      tn_free(d->cmd);
      tn_free(d->pos);
      tn_free(d->rb_last);
      tn_free(d->rb_last_t);
      tn_free(d->ang_lo);
      tn_free(d->ang_hi);
      tn_free(d->unit_rad);
      tn_free(d->confirmed);
      tn_free(d->quar);
      tn_free(d->wch);
      tn_free(d->wcmd);
      tn_free(d->win);
    }
  tn_free(s->ds);
  tn_free(s->joints);
  tn_free(s->devices);
  tn_free(s->fol);
  tn_free(s->p0);
  tn_free(s->q0);
  tn_free(s->stop_target);
  tn_free(s->cmd);
  tn_free(s->pos);
  tn_free(s->rb);
  tn_free(s->track_sq);
  tn_free(s->track_lim);
  tn_free(s->fm_pos);
  tn_free(s->fm_t);
  tn_free(s->track_since);
  tn_free(s->jst);
  tn_free(s->log_t);
  tn_free(s->log_cmd);
  tn_free(s->log_pos);
  tn_free(s);
}

static void *alloc_n(size_t n, size_t size, int *bad) {
  if (n == 0)
    n = 1;
  void *p = tn_calloc(n, size);
  if (!p)
    *bad = 1;
  return p;
}

/* Zero means "the default" for the settings where zero means nothing. */
static void safety_defaults(tn_stream_safety *sf) {
  if (sf->error_rate == 0)
    sf->error_rate = 0.05;
  if (sf->error_window_s == 0)
    sf->error_window_s = 1;
  if (sf->tracking_rad == 0)
    sf->tracking_rad = 20 * DEG;
  if (sf->tracking_s == 0)
    sf->tracking_s = 0.25;
  if (sf->readback_margin_rad == 0)
    sf->readback_margin_rad = 5 * DEG;
}

/* The budget of device k at rate, into d->st.budget. */
static int run_budget(tn_stream *s, dev_state *d, int k, double rate) {
  const tn_stream_device *dv = &s->devices[k];
  return tn_budget_check(d->dev, d->n, d->readback_every > 0, rate,
                         dv->turnaround_ns, s->cfg.max_load, &d->st.budget);
}

int tn_stream_new(tn_stream **out, const tn_stream_config *cfg, char *errmsg,
                  size_t errlen) {
  if (errmsg && errlen)
    errmsg[0] = '\0';
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!cfg || !cfg->traj || !cfg->joints || !cfg->devices)
    return fail(errmsg, errlen, "stream: missing trajectory, joints or "
                                "devices");
  const tn_traj *tr = cfg->traj;
  if (tr->n_frames < 1 || tr->n_joints < 1 || !(tr->period_s > 0) || !tr->pos)
    return fail(errmsg, errlen, "stream: empty trajectory");
  if (cfg->n_joints < 1 || cfg->n_joints > TN_TRAJ_MAX_JOINTS)
    return fail(errmsg, errlen, "stream: %d joints (1..%d)", cfg->n_joints,
                TN_TRAJ_MAX_JOINTS);
  if (cfg->n_devices < 1 || cfg->n_devices > MAX_DEVICES)
    return fail(errmsg, errlen, "stream: %d devices (1..%d)", cfg->n_devices,
                MAX_DEVICES);
  if (!(cfg->rate_hz >= MIN_RATE_HZ) || cfg->rate_hz > 100000)
    return fail(errmsg, errlen,
                "stream: rate %g Hz (%g..100000: below %g Hz a stop would "
                "wait most of a tick for its first command)",
                cfg->rate_hz, MIN_RATE_HZ, MIN_RATE_HZ);
  tn_stream_safety sf = cfg->safety;
  safety_defaults(&sf);
  if (!(sf.soft_start_s >= 0) || !isfinite(sf.soft_start_s) ||
      sf.watchdog_ms < 0 || sf.max_errors < 1 || !(sf.park_s >= 0) ||
      !isfinite(sf.park_s) || !(sf.error_rate > 0 && sf.error_rate <= 1) ||
      !(sf.error_window_s > 0 && sf.error_window_s <= 3600) ||
      !(sf.tracking_s > 0 && sf.tracking_s <= 3600) ||
      !(sf.readback_margin_rad > 0) || !isfinite(sf.readback_margin_rad) ||
      isnan(sf.tracking_rad))
    return fail(errmsg, errlen,
                "stream: bad safety settings (soft start %g s, park %g s, "
                "watchdog %d ms, max errors %d, error rate %g over %g s, "
                "tracking %g rad for %g s)",
                sf.soft_start_s, sf.park_s, sf.watchdog_ms, sf.max_errors,
                sf.error_rate, sf.error_window_s, sf.tracking_rad,
                sf.tracking_s);
  const tn_stream_play *pl = &cfg->play;
  double speed = pl->speed == 0 ? 1 : pl->speed;
  if (!(speed > 0) || !isfinite(speed) || pl->loops < 0 ||
      !(pl->from_s >= 0) || !isfinite(pl->from_s) || !isfinite(pl->to_s))
    return fail(errmsg, errlen, "stream: bad playback controls (speed %g, "
                                "loops %d, from %g s)",
                pl->speed, pl->loops, pl->from_s);
  double dur = tn_traj_duration(tr);
  double to = pl->to_s < 0 || pl->to_s > dur ? dur : pl->to_s;
  if (pl->from_s > to)
    return fail(errmsg, errlen, "stream: from %g s is after to %g s",
                pl->from_s, to);
  if (!(cfg->max_load >= 0) || cfg->max_load > 1)
    return fail(errmsg, errlen, "stream: max load %g (0..1)", cfg->max_load);

  tn_stream *s = tn_calloc(1, sizeof *s);
  if (!s)
    return TN_ENOMEM;
  s->cfg = *cfg;
  s->cfg.safety = sf;
  s->clk = cfg->clock ? cfg->clock : tn_clock_system();
  s->nj = cfg->n_joints;
  s->nd = cfg->n_devices;
  s->from_s = pl->from_s;
  s->to_s = to;
  s->seg_s = to - pl->from_s;
  s->speed = speed;
  s->play_total_s = pl->loops == 0 ? -1 : s->seg_s * pl->loops;
  int bad = 0;
  size_t nj = (size_t)s->nj, nd = (size_t)s->nd;
  s->joints = alloc_n(nj, sizeof *s->joints, &bad);
  s->devices = alloc_n(nd, sizeof *s->devices, &bad);
  s->ds = alloc_n(nd, sizeof *s->ds, &bad);
  s->fol = alloc_n(nj, sizeof *s->fol, &bad);
  s->p0 = alloc_n(nj, sizeof(double), &bad);
  s->q0 = alloc_n(nj, sizeof(double), &bad);
  s->stop_target = alloc_n(nj, sizeof(double), &bad);
  s->cmd = alloc_n(nj, sizeof(double), &bad);
  s->pos = alloc_n(nj, sizeof(double), &bad);
  s->rb = alloc_n(nj, sizeof(double), &bad);
  s->track_sq = alloc_n(nj, sizeof(double), &bad);
  s->track_lim = alloc_n(nj, sizeof(double), &bad);
  s->fm_pos = alloc_n(nj, sizeof(double), &bad);
  s->fm_t = alloc_n(nj, sizeof(tn_ns), &bad);
  s->track_since = alloc_n(nj, sizeof(tn_ns), &bad);
  s->jst = alloc_n(nj, sizeof *s->jst, &bad);
  if (bad) {
    tn_stream_free(s);
    return TN_ENOMEM;
  }
  memcpy(s->joints, cfg->joints, nj * sizeof *s->joints);
  memcpy(s->devices, cfg->devices, nd * sizeof *s->devices);
  s->cfg.joints = s->joints;
  s->cfg.devices = s->devices;
  int rc = 0;
  for (int k = 0; k < s->nd && !rc; k++) {
    const tn_stream_device *dv = &s->devices[k];
    if (!dv->dev)
      rc = fail(errmsg, errlen, "stream: device %d is not open", k);
    else if (!(dv->rate_hz >= 0) || dv->rate_hz > 100000 ||
             (dv->rate_hz > 0 && dv->rate_hz < MIN_RATE_HZ) ||
             dv->readback_every < 0 || dv->turnaround_ns < 0)
      rc = fail(errmsg, errlen, "stream: device %d: bad rate or read-back", k);
    else if (tn_link_clock(tn_dev_link_const(dv->dev)) != s->clk)
      rc = fail(errmsg, errlen,
                "stream: device %d's link runs on another clock than the "
                "stream (tn_link_set_clock)", k);
  }
  for (int j = 0; j < s->nj && !rc; j++) {
    tn_stream_joint *jt = &s->joints[j];
    const char *nm = jt->name ? jt->name : "?";
    char why[160];
    const tn_stream_device *jd =
        jt->device >= 0 && jt->device < s->nd ? &s->devices[jt->device] : NULL;
    double jrate = jd && jd->rate_hz > 0 ? jd->rate_hz : cfg->rate_hz;
    if (tn_safety_limits_check(&jt->lim))
      rc = fail(errmsg, errlen, "joint '%s': limits need min <= max and "
                                "velocity and acceleration > 0", nm);
    else if (tn_safety_limits_streamable(&jt->lim, jrate, NULL, why,
                                         sizeof why))
      rc = fail(errmsg, errlen, "joint '%s': %s", nm, why);
    else if (!(jt->rest_rad >= jt->lim.min_rad &&
               jt->rest_rad <= jt->lim.max_rad))
      rc = fail(errmsg, errlen, "joint '%s': rest outside its limits", nm);
    else if (jt->traj_index >= tr->n_joints || jt->traj_index < -1)
      rc = fail(errmsg, errlen, "joint '%s': trajectory column %d of %d", nm,
                jt->traj_index, tr->n_joints);
    else if (jt->device < 0 || jt->device >= s->nd)
      rc = fail(errmsg, errlen, "joint '%s': device %d of %d", nm, jt->device,
                s->nd);
    else if (jt->channel < 0 ||
             jt->channel >= tn_dev_n_channels(s->devices[jt->device].dev))
      rc = fail(errmsg, errlen, "joint '%s': channel %d, device has %d", nm,
                jt->channel, tn_dev_n_channels(s->devices[jt->device].dev));
    else if (isnan(jt->track_rad))
      rc = fail(errmsg, errlen, "joint '%s': tracking limit is NaN", nm);
    for (int i = 0; i < j && !rc; i++)
      if (s->joints[i].device == jt->device &&
          s->joints[i].channel == jt->channel)
        rc = fail(errmsg, errlen, "joints '%s' and '%s' share a channel",
                  s->joints[i].name ? s->joints[i].name : "?", nm);
    if (rc)
      break;
    /* A park pose outside the limits is no park pose: rest instead. */
    if (!(jt->park_rad >= jt->lim.min_rad && jt->park_rad <= jt->lim.max_rad))
      jt->park_rad = jt->rest_rad;
    s->track_lim[j] = jt->track_rad > 0   ? jt->track_rad
                      : jt->track_rad < 0 ? -1
                                          : sf.tracking_rad;
  }
  if (rc) {
    tn_stream_free(s);
    return rc;
  }
  /* Per-device joint lists and the budget. */
  s->min_period = INT64_MAX;
  for (int k = 0; k < s->nd && !rc; k++) {
    dev_state *d = &s->ds[k];
    const tn_stream_device *dv = &s->devices[k];
    d->dev = dv->dev;
    for (int j = 0; j < s->nj; j++)
      if (s->joints[j].device == k)
        d->n++;
    size_t n = (size_t)d->n;
    d->jidx = alloc_n(n, sizeof(int), &bad);
    d->ch = alloc_n(n, sizeof(int), &bad);
    d->cmd = alloc_n(n, sizeof(double), &bad);
    d->pos = alloc_n(n, sizeof(double), &bad);
    d->rb_last = alloc_n(n, sizeof(double), &bad);
    d->rb_last_t = alloc_n(n, sizeof(tn_ns), &bad);
    d->ang_lo = alloc_n(n, sizeof(double), &bad);
    d->ang_hi = alloc_n(n, sizeof(double), &bad);
    d->unit_rad = alloc_n(n, sizeof(double), &bad);
    d->confirmed = alloc_n(n, 1, &bad);
    d->quar = alloc_n(n, 1, &bad);
    d->wch = alloc_n(n, sizeof(int), &bad);
    d->wcmd = alloc_n(n, sizeof(double), &bad);
    if (bad) {
      rc = TN_ENOMEM;
      break;
    }
    int i = 0;
    for (int j = 0; j < s->nj; j++)
      if (s->joints[j].device == k) {
        d->jidx[i] = j;
        d->ch[i] = s->joints[j].channel;
        const tn_dev_channel *c = tn_dev_channel_get(d->dev, d->ch[i]);
        double a = tn_dev_channel_decode(c, c->min);
        double b = tn_dev_channel_decode(c, c->max);
        d->ang_lo[i] = fmin(a, b);
        d->ang_hi[i] = fmax(a, b);
        d->unit_rad[i] = 1 / fabs(c->units_per_rad);
        d->rb_last[i] = (double)NAN;
        i++;
      }
    double rate = dv->rate_hz > 0 ? dv->rate_hz : cfg->rate_hz;
    d->readback_asked = dv->readback_every > 0;
    d->readback_every = dv->readback_every;
    d->can_read = !dv->no_check && (tn_dev_caps(d->dev) & TN_DEV_CAP_READ_POS);
    if (!d->can_read)
      d->readback_every = 0;
    d->active = d->n > 0;
    d->mode = d->active ? DM_PLAY : DM_IDLE;
    if (d->n > 0) {
      if (run_budget(s, d, k, rate)) {
        rc = fail(errmsg, errlen, "device %d: the driver cannot size a batch "
                                  "of %d channels", k, d->n);
        break;
      }
      if (!d->st.budget.fits) {
        if (cfg->budget == TN_STREAM_BUDGET_REFUSE ||
            !(d->st.budget.max_rate_hz >= MIN_RATE_HZ)) {
          if (errmsg && errlen)
            snprintf(errmsg, errlen, "%s", d->st.budget.text);
          rc = TN_EBUDGET;
          break;
        }
        rate = floor(d->st.budget.max_rate_hz * 10) / 10;
        d->st.rate_lowered = 1;
        /* The report describes the rate the device will run at. */
        if (run_budget(s, d, k, rate)) {
          rc = TN_EINVAL;
          break;
        }
      }
    }
    d->st.rate_hz = rate;
    d->period_ns = (tn_ns)llround(1e9 / rate);
    d->period_s = (double)d->period_ns * 1e-9;
    if (d->active && d->period_ns < s->min_period)
      s->min_period = d->period_ns;
    /* The error window in ticks (the two rules are independent: a
     * window's share can fault before max_errors in a row do). */
    double w = ceil(sf.error_window_s * rate);
    d->win_n = w < 1 ? 1 : w > MAX_WINDOW ? MAX_WINDOW : (int)w;
    d->win = alloc_n((size_t)d->win_n, 1, &bad);
    if (bad) {
      rc = TN_ENOMEM;
      break;
    }
    /* Health polls about POLL_HZ, never more often than every tick. */
    if (dv->no_check)
      d->status_every = 0;
    else if (dv->status_every > 0)
      d->status_every = dv->status_every;
    else if (dv->status_every == 0 &&
             (tn_dev_caps(d->dev) & TN_DEV_CAP_READ_STATUS))
      d->status_every = (int)fmax(1, floor(rate / POLL_HZ));
    else
      d->status_every = 0;
    /* The room a read-back or a poll needs in a tick when it is answered:
     * its bytes, and per reply the device's turnaround, the link's latency
     * and the caller's; one more millisecond for the host. Without that
     * room (another device's timeouts used the tick) it waits for the next
     * tick rather than failing for want of time. */
    if (d->n > 0) {
      tn_ns turn = dv->turnaround_ns;
      tn_dev_wire w0, w1;
      if (tn_dev_wire_get(d->dev, d->n, 0, &w0) == 0 &&
          tn_dev_wire_get(d->dev, d->n, TN_DEV_WIRE_READBACK, &w1) == 0) {
        tn_dev_wire r = {w1.tx_bytes - w0.tx_bytes, w1.rx_bytes - w0.rx_bytes,
                         w1.frames - w0.frames, w1.replies - w0.replies};
        d->rb_ns =
            tn_dev_wire_time_ns(d->dev, &r) +
            tn_budget_reply_ns(d->dev, r.replies > 0 ? r.replies : 1, turn) +
            TN_NS_PER_MS;
      }
      if (d->status_every &&
          tn_dev_wire_get(d->dev, 1, TN_DEV_WIRE_STATUS, &w1) == 0)
        d->poll_ns =
            tn_dev_wire_time_ns(d->dev, &w1) +
            tn_budget_reply_ns(d->dev, w1.replies > 0 ? w1.replies : 1, turn) +
            TN_NS_PER_MS;
    }
  }
  if (s->min_period == INT64_MAX)
    s->min_period = TN_NS_PER_MS;
  if (!rc && cfg->log_capacity > 0) {
    size_t rows = (size_t)cfg->log_capacity, cells;
    if (rows > (size_t)1 << 40 || tn_mul_size(rows, nj, &cells) != 0 ||
        cells > ((size_t)1 << 40)) {
      rc = fail(errmsg, errlen, "stream: log of %ld rows is too large",
                cfg->log_capacity);
    } else {
      s->log_t = alloc_n(rows, sizeof(double), &bad);
      s->log_cmd = alloc_n(cells, sizeof(double), &bad);
      s->log_pos = alloc_n(cells, sizeof(double), &bad);
      s->log_cap = bad ? 0 : cfg->log_capacity;
      if (bad)
        rc = TN_ENOMEM;
    }
  }
  if (rc) {
    tn_stream_free(s);
    return rc;
  }
  /* How many ticks a stop may take before it is called unsettled, and how
   * long its arrival may take to show in the read-backs. */
  for (int j = 0; j < s->nj; j++) {
    dev_state *d = &s->ds[s->joints[j].device];
    long b = tn_safety_settle_ticks(&s->joints[j].lim, d->period_s);
    if (b > d->stop_bound)
      d->stop_bound = b;
  }
  for (int k = 0; k < s->nd; k++)
    s->ds[k].confirm_max = (long)ceil(CONFIRM_S / s->ds[k].period_s);
  *out = s;
  return 0;
}

const tn_budget_report *tn_stream_budget(const tn_stream *s, int device) {
  if (!s || device < 0 || device >= s->nd)
    return NULL;
  return &s->ds[device].st.budget;
}

/* ---- the thread --------------------------------------------------------- */

static int stop_level(const tn_stream *s) {
  int f = s->cfg.stop_flag ? (int)*s->cfg.stop_flag : 0;
  int r = (int)s->stop_req;
  return f > r ? f : r;
}

/* The stop target of joint j under the stop policy (hold: where braking at
 * the acceleration limit ends; ramp: rest). */
static double stop_target_of(const tn_stream *s, int j, int hurry) {
  const tn_stream_joint *jt = &s->joints[j];
  if (s->cfg.safety.stop == TN_STREAM_STOP_RAMP_TO_REST && !hurry)
    return clampd(jt->rest_rad, jt->lim.min_rad, jt->lim.max_rad);
  return tn_safety_stop_point(&s->fol[j], &jt->lim);
}

/* Device d's stop has ended, with what is known of where it ended. */
static void stop_done(dev_state *d, tn_stream_reach reach) {
  d->st.reach = reach;
  d->mode = DM_IDLE;
}

/* A bounded attempt at torque off, for relax: the device may be the one
 * that faulted, so it gets its deadline and a second try, not more. */
static void relax_device(tn_stream *s, dev_state *d) {
  int rc = TN_ETIMEOUT;
  for (int a = 0; a < 2 && rc < 0; a++) {
    tn_dev_set_deadline(d->dev, clk_now(s) + TICK_CAP_NS);
    rc = tn_dev_set_torque(d->dev, -1, 0);
    tn_dev_set_deadline(d->dev, 0);
    if (rc == TN_EGONE || rc == TN_ECLOSED)
      break;
  }
  d->expect_holding = 0;
  stop_done(d,
            rc == 0 ? TN_STREAM_REACH_COMMANDED : TN_STREAM_REACH_NOT_REACHED);
}

/* Aim device d's joints at their stop targets; nothing of the new stop is
 * settled or confirmed yet. */
static void aim_stop(tn_stream *s, dev_state *d, int hurry) {
  for (int i = 0; i < d->n; i++)
    s->stop_target[d->jidx[i]] = stop_target_of(s, d->jidx[i], hurry);
  d->cmd_settled = 0;
  d->conf_next = 0;
  memset(d->confirmed, 0, (size_t)d->n);
}

/* Device d begins its stop (the rig's, or its own under disable). */
static void device_begin_stop(tn_stream *s, dev_state *d) {
  if (d->mode != DM_PLAY)
    return;
  if (s->cfg.safety.stop == TN_STREAM_STOP_RELAX) {
    relax_device(s, d);
    return;
  }
  aim_stop(s, d, s->hurried);
  d->mode = DM_STOP;
  d->stop_ticks = d->confirm_ticks = 0;
}

static void enter_stop(tn_stream *s, tn_ns t, tn_stream_end why) {
  if (s->ph == PH_STOP || s->ph == PH_DONE)
    return;
  s->end = why;
  s->stop_t0 = t;
  /* Every device performs the stop, the faulted one included: it gets the
   * stop's commands every tick within its deadline, and a device that
   * never answers is reported as not reached. */
  for (int k = 0; k < s->nd; k++)
    device_begin_stop(s, &s->ds[k]);
  s->ph = s->cfg.safety.stop == TN_STREAM_STOP_RELAX ? PH_DONE : PH_STOP;
}

/* A second stop request: the shortest stop the limits allow (braking now,
 * at the acceleration limit), never no stop. */
static void hurry_stop(tn_stream *s) {
  if (s->hurried)
    return;
  s->hurried = 1;
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (d->mode == DM_STOP)
      aim_stop(s, d, 1);
  }
}

static int any_playing(const tn_stream *s) {
  for (int k = 0; k < s->nd; k++)
    if (s->ds[k].mode == DM_PLAY)
      return 1;
  return 0;
}

/* The joint of device d on channel index ch, for messages. */
static const char *joint_on(const tn_stream *s, const dev_state *d, int ch) {
  for (int i = 0; i < d->n; i++)
    if (d->ch[i] == ch)
      return s->joints[d->jidx[i]].name ? s->joints[d->jidx[i]].name : "?";
  return NULL;
}

#if defined(__GNUC__)
__attribute__((format(printf, 6, 7)))
#endif
static void device_fault(tn_stream *s, dev_state *d, int code, uint32_t bits,
                         tn_ns t, const char *fmt, ...) {
  d->st.faulted++;
  d->st.fault_code = code;
  d->st.fault_bits = bits;
  d->st.fault_at_s = (double)(t - s->t0) * 1e-9;
  if (d->st.fault_at_s < 0)
    d->st.fault_at_s = 0;
  if (fmt) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(d->st.fault_msg, sizeof d->st.fault_msg, fmt, ap);
    va_end(ap);
  } else {
    const char *m = tn_dev_errmsg(d->dev);
    snprintf(d->st.fault_msg, sizeof d->st.fault_msg, "%s%s%s",
             tn_strerror(code), m && *m ? ": " : "", m ? m : "");
  }
  s->res.faults++;
  if (s->res.msg[0] == '\0')
    snprintf(s->res.msg, sizeof s->res.msg, "device '%s' fault: %s",
             dev_name(d), d->st.fault_msg);
  switch (s->cfg.safety.on_fault) {
  case TN_STREAM_FAULT_IGNORE:
    d->consec = 0;
    memset(d->win, 0, (size_t)d->win_n);
    d->win_fail = 0;
    return;
  case TN_STREAM_FAULT_DISABLE:
    d->in_fault = 1;
    d->st.disabled = 1;
    device_begin_stop(s, d);
    if (!any_playing(s))
      enter_stop(s, t, TN_STREAM_END_FAULT);
    return;
  case TN_STREAM_FAULT_STOP:
    d->in_fault = 1;
    enter_stop(s, t, TN_STREAM_END_FAULT);
    return;
  }
}

/* The target of joint j at nominal time t for the current phase, and its
 * velocity. */
static double joint_target(const tn_stream *s, int j, tn_ns t, double *tv) {
  const tn_stream_joint *jt = &s->joints[j];
  const dev_state *d = &s->ds[jt->device];
  *tv = 0;
  if (d->mode != DM_PLAY)
    return s->stop_target[j];
  switch (s->ph) {
  case PH_PARK:
    return s->p0[j];
  case PH_SOFT: {
    double T = s->soft_s;
    double tau = clampd((double)(t - s->soft_t0) * 1e-9 / T, 0, 1);
    double dd = s->q0[j] - s->p0[j];
    *tv = dd * (6 * tau - 6 * tau * tau) / T;
    return s->p0[j] + dd * (3 * tau * tau - 2 * tau * tau * tau);
  }
  case PH_PLAY: {
    if (jt->traj_index < 0)
      return jt->rest_rad;
    double tp = (double)(t - s->play_t0) * 1e-9 * s->speed, tt;
    if (tp < 0)
      tp = 0;
    if (s->play_total_s >= 0 && tp >= s->play_total_s)
      tt = s->to_s;
    else
      tt = s->seg_s > 0 ? s->from_s + fmod(tp, s->seg_s) : s->from_s;
    double v;
    double x = tn_stream_sample(s->cfg.traj, jt->traj_index, tt, &v);
    *tv = v * s->speed;
    return x;
  }
  case PH_HOLD_END:
    if (jt->traj_index < 0)
      return jt->rest_rad;
    return tn_stream_sample(s->cfg.traj, jt->traj_index, s->to_s, NULL);
  case PH_STOP:
  case PH_DONE:
    return s->stop_target[j];
  }
  return s->fol[j].x;
}

enum { OP_WRITE, OP_READ, OP_POLL };

static int plausible(const tn_stream *s, const dev_state *d, int i, double v,
                     tn_ns t);

/* A read-back is one read whose every value the joint could have produced;
 * one that is not counts its lies and fails with TN_ERANGE, so it is
 * retried like a lost reply. */
static int read_checked(tn_stream *s, dev_state *d) {
  int k0 = d->rd_k, m = d->rd_m;
  int rc = tn_dev_read_positions(d->dev, d->ch + k0, d->pos + k0, m);
  if (rc < 0)
    return rc;
  tn_ns now = clk_now(s);
  int lies = 0;
  for (int i = k0; i < k0 + m; i++)
    if (!isnan(d->pos[i]) && !plausible(s, d, i, d->pos[i], now))
      lies++;
  if (!lies)
    return 0;
  d->st.readback_rejected += (uint64_t)lies;
  return tn_dev_fail(d->dev, TN_ERANGE,
                     "%d read-back%s outside what the joint can do (the "
                     "channel's range, its limits, its speed)",
                     lies, lies == 1 ? "" : "s");
}

static int attempt(tn_stream *s, dev_state *d, int op, int poll_ch,
                   tn_dev_status *st) {
  switch (op) {
  case OP_WRITE:
    return tn_dev_write_targets(d->dev, d->wch, d->wcmd, d->wn, 0);
  case OP_READ:
    return read_checked(s, d);
  default:
    return tn_dev_read_status(d->dev, poll_ch, st);
  }
}

/* One write, read-back or health poll of a tick, retried once when it
 * fails with anything but a lost link and the tick's deadline leaves room
 * for a second attempt as long as the first took. Targets are absolute, so
 * sending them twice is harmless; reads are side-effect free. Every failed
 * attempt is counted; the caller counts failed ticks. */
static int transact(tn_stream *s, dev_state *d, int op, int poll_ch,
                    tn_dev_status *st) {
  uint64_t *errs = op == OP_WRITE  ? &d->st.write_errors
                   : op == OP_READ ? &d->st.read_errors
                                   : &d->st.polls_failed;
  tn_ns a = clk_now(s);
  int rc = attempt(s, d, op, poll_ch, st);
  if (rc >= 0 || rc == TN_ENOTSUP)
    return rc;
  (*errs)++;
  if (rc == TN_EGONE || rc == TN_ECLOSED)
    return rc;
  tn_ns b = clk_now(s), cap = tn_dev_deadline_get(d->dev);
  if (cap > 0 && b + (b - a) > cap) {
    d->st.retries_skipped++;
    return rc;
  }
  d->st.retries++;
  rc = attempt(s, d, op, poll_ch, st);
  if (rc < 0)
    (*errs)++;
  return rc;
}

/* Arm (or re-arm) device d's own watchdog. Re-arming writes 0 first: a
 * Dynamixel whose bus watchdog tripped refuses goals until it is cleared. */
static void arm_device_watchdog(tn_stream *s, dev_state *d, int rearm) {
  if (!d->wd_ns)
    return;
  tn_dev_set_deadline(d->dev, clk_now(s) + TICK_CAP_NS);
  if (rearm)
    (void)tn_dev_arm_watchdog(d->dev, 0);
  int rc = tn_dev_arm_watchdog(d->dev, d->wd_ns);
  tn_dev_set_deadline(d->dev, 0);
  if (!rearm)
    d->st.watchdog = rc == 0 ? 1 : rc;
}

/* A read-back the joint could have produced: inside the channel's range
 * (a few device units of margin) and, at start (t == 0), inside the
 * joint's limits with the read-back margin; later, when there is an
 * earlier believed value, no farther from it than the joint's speed allows
 * (with the same margin). A servo on its way back from outside its limits
 * (where it was found, or pushed) is believed while it moves plausibly. */
static int plausible(const tn_stream *s, const dev_state *d, int i, double v,
                     tn_ns t) {
  const tn_stream_joint *jt = &s->joints[d->jidx[i]];
  double m = s->cfg.safety.readback_margin_rad;
  double u = 3 * d->unit_rad[i];
  if (!isfinite(v) || v < d->ang_lo[i] - u || v > d->ang_hi[i] + u)
    return 0;
  if (t == 0 && (v < jt->lim.min_rad - m || v > jt->lim.max_rad + m))
    return 0;
  if (isfinite(d->rb_last[i])) {
    double dt = (double)(t - d->rb_last_t[i]) * 1e-9;
    if (dt < 0)
      dt = 0;
    if (fabs(v - d->rb_last[i]) > 1.5 * jt->lim.vel_rad_s * dt + m + u)
      return 0;
  }
  return 1;
}

/* Record one tick's outcome in d's error budget; 1 when it makes a fault. */
static int count_tick(tn_stream *s, dev_state *d, int failed) {
  uint8_t old = d->win[d->win_pos];
  d->win[d->win_pos] = (uint8_t)(failed != 0);
  d->win_pos = (d->win_pos + 1) % d->win_n;
  d->win_fail += (failed != 0) - old;
  if (!failed) {
    d->consec = 0;
    return 0;
  }
  d->st.ticks_failed++;
  d->consec++;
  /* The window's share never faults on fewer failures than max_errors: at
   * 10 Hz, 5 % of a second's ticks is half a tick. */
  return d->consec >= s->cfg.safety.max_errors ||
         ((double)d->win_fail > s->cfg.safety.error_rate * d->win_n &&
          d->win_fail >= s->cfg.safety.max_errors);
}

static void describe_bits(const dev_state *d, uint32_t bits, char *buf,
                          size_t n) {
  tn_dev_error_bits_describe(d->dev, bits, buf, n);
}

/* "id 3 (r_elbow)" or "the device". */
static void where(const tn_stream *s, const dev_state *d, int ch, char *buf,
                  size_t n) {
  const tn_dev_channel *c = ch >= 0 ? tn_dev_channel_get(d->dev, ch) : NULL;
  const char *jn = c ? joint_on(s, d, ch) : NULL;
  if (!c)
    snprintf(buf, n, "the device");
  else if (tn_dev_caps(d->dev) & TN_DEV_CAP_BUS_IDS)
    snprintf(buf, n, "id %d%s%s%s", c->id, jn ? " (" : "", jn ? jn : "",
             jn ? ")" : "");
  else
    snprintf(buf, n, "channel %d%s%s%s", c->id, jn ? " (" : "", jn ? jn : "",
             jn ? ")" : "");
}

/* Channel index ch (-1: the device) of d out of the show: a servo that
 * reported a hardware fault or was found limp gets no further commands and
 * is left as its device put it (a command could re-energise a servo that
 * shut itself down, or move a reset one at full speed from where it fell).
 * Its joints' stop cannot be confirmed. */
static void quarantine(dev_state *d, int ch) {
  for (int i = 0; i < d->n; i++)
    if (d->ch[i] == ch && !d->quar[i]) {
      d->quar[i] = 1;
      d->n_quar++;
    }
}

static int is_quarantined(const dev_state *d, int ch) {
  for (int i = 0; i < d->n; i++)
    if (d->ch[i] == ch)
      return d->quar[i];
  return 0;
}

/* Device-reported trouble (error bits, or a limp servo) on channel ch:
 * 1 when it makes a fault now. Replies without a checksum (Maestro, SSC-32
 * over serial) can turn one flipped bit into an error report, so there a
 * report faults only when it repeats within a second; a real condition
 * keeps reporting. */
static int report_counts(tn_stream *s, dev_state *d, int ch, uint32_t bits,
                         tn_ns t) {
  (void)s;
  if (d->in_fault || (ch >= 0 && is_quarantined(d, ch)))
    return 0;
  if (!(tn_dev_caps(d->dev) & TN_DEV_CAP_UNCHECKED))
    return 1;
  if (d->pend_t && t - d->pend_t <= TN_NS_PER_S && (d->pend_bits & bits))
    return 1;
  d->pend_bits = bits;
  d->pend_t = t;
  d->st.reports_unconfirmed++;
  return 0;
}

/* Device d's part of the tick at nominal time t: commands through the
 * limiter, one write, then in the tick's spare time a read-back and a
 * health poll; what came back decides faults. A failed write fails the
 * tick (max_errors in a row, or the error window, make a fault); lost
 * replies are retried and counted, and a device that answers none of its
 * read-backs and polls for tracking_s (at least max_errors in a row) is
 * faulted: a lossy bus plays on, a silent one does not. */
static void device_tick(tn_stream *s, dev_state *d, tn_ns t) {
  tn_ns cap = t + (d->period_ns < TICK_CAP_NS ? d->period_ns : TICK_CAP_NS);
  int stopping = d->mode == DM_STOP;
  unsigned caps = tn_dev_caps(d->dev);
  int counting = !stopping && (s->ph == PH_PLAY || s->ph == PH_HOLD_END);
  int nw = 0;
  for (int i = 0; i < d->n; i++) {
    int j = d->jidx[i];
    double tv;
    double r = joint_target(s, j, t, &tv);
    unsigned f = tn_safety_follower_step(&s->fol[j], &s->joints[j].lim, r, tv,
                                         d->period_s);
    tn_stream_joint_stats *js = &s->jst[j];
    if (counting) {
      js->pos_limited += (f & TN_SAFETY_POS) != 0;
      js->vel_limited += (f & TN_SAFETY_VEL) != 0;
      js->acc_limited += (f & TN_SAFETY_ACC) != 0;
      js->braked += (f & TN_SAFETY_BRAKE) != 0;
    }
    d->cmd[i] = s->fol[j].x;
    s->cmd[j] = s->fol[j].x;
    if (!d->quar[i]) {
      d->wch[nw] = d->ch[i];
      d->wcmd[nw] = d->cmd[i];
      nw++;
    }
  }
  d->wn = nw;
  tn_dev_set_deadline(d->dev, cap);
  d->st.ticks++;
  int failed = 0, code = 0, reply_code = 0;
  int rb_lost = 0, poll_ok = 0, poll_lost = 0;
  int rc = nw > 0 ? transact(s, d, OP_WRITE, -1, NULL) : 0;
  d->last_write_ok = rc >= 0;
  if (rc < 0) {
    failed = 1;
    code = rc;
  } else {
    /* Writes were failing for longer than the device's watchdog: it may
     * have tripped (a Dynamixel then refuses goals): clear and re-arm. */
    if (d->wd_ns && d->last_write_t && t - d->last_write_t > d->wd_ns)
      arm_device_watchdog(s, d, 1);
    d->last_write_t = t;
    d->expect_holding = 1;
  }
  int gone = rc == TN_EGONE || rc == TN_ECLOSED;
  /* Read back when asked (every channel), and while a stop waits for its
   * confirmation (as many channels as the tick has room for, in turn: a
   * Maestro answers one channel per request). */
  int confirming = stopping && d->cmd_settled;
  int rb_due = !gone && d->can_read &&
               ((d->readback_every > 0 &&
                 d->st.ticks % (uint64_t)d->readback_every == 0) ||
                confirming);
  int rb_ok = 0;
  d->rd_k = 0;
  d->rd_m = d->n;
  if (rb_due && confirming) {
    tn_ns per = d->rb_ns / d->n > 0 ? d->rb_ns / d->n : 1;
    tn_ns room = cap - clk_now(s) - TN_NS_PER_MS;
    long m = room > 0 ? (long)(room / per) : 0;
    d->rd_k = d->conf_next;
    d->rd_m = (int)(m < d->n - d->rd_k ? m : d->n - d->rd_k);
    if (d->rd_m < 1) {
      d->st.readbacks_skipped++;
      rb_due = 0;
    }
  } else if (rb_due && clk_now(s) + d->rb_ns > cap) {
    d->st.readbacks_skipped++;
    rb_due = 0;
  }
  if (rb_due) {
    rc = transact(s, d, OP_READ, -1, NULL);
    gone |= rc == TN_EGONE || rc == TN_ECLOSED;
    if (rc < 0) {
      rb_lost = 1;
      reply_code = rc;
      d->st.readbacks_failed++;
    } else {
      tn_ns now = clk_now(s);
      for (int i = d->rd_k; i < d->rd_k + d->rd_m; i++) {
        int j = d->jidx[i];
        double v = d->pos[i];
        if (isnan(v))
          continue; /* the device says this output has no position */
        d->rb_last[i] = v;
        d->rb_last_t[i] = now;
        s->rb[j] = v;
        s->pos[j] = v;
      }
      rb_ok = 1;
    }
  }
  /* The health poll, when due and the tick has room for it. */
  if (!gone && d->status_every > 0 && d->mode != DM_IDLE &&
      ++d->status_count >= d->status_every) {
    if (clk_now(s) + d->poll_ns <= cap) {
      d->status_count = 0;
      int pch = (caps & TN_DEV_CAP_BUS_IDS) ? d->ch[d->status_rr++ % d->n]
                                             : -1;
      tn_dev_status st;
      d->st.polls++;
      rc = transact(s, d, OP_POLL, pch, &st);
      gone |= rc == TN_EGONE || rc == TN_ECLOSED;
      if (rc == TN_ENOTSUP) {
        d->status_every = 0;
      } else if (rc < 0) {
        poll_lost = 1;
        reply_code = rc;
      } else {
        poll_ok = 1;
        /* The poll's bits are pending in the device (tn_dev_faults_take,
         * below). A limp servo whose device names why (overload, overheating)
         * is reported below by those bits; a limp one without a reason here. */
        if (st.torque == 0 && d->expect_holding &&
            !(st.error_bits & tn_dev_fault_mask(d->dev) &
              ~TN_DEV_FAULT_TORQUE_OFF) &&
            report_counts(s, d, pch, TN_DEV_FAULT_TORQUE_OFF, t)) {
          char w[96];
          where(s, d, pch, w, sizeof w);
          tn_dev_set_deadline(d->dev, 0);
          (void)tn_dev_faults_take(d->dev, NULL);
          quarantine(d, pch);
          device_fault(s, d, TN_EDEVICE, TN_DEV_FAULT_TORQUE_OFF, t,
                       "%s is limp (torque off): a reset, a brown-out or a "
                       "shutdown", w);
          return;
        }
      }
    } else {
      d->st.polls_skipped++;
    }
  }
  tn_dev_set_deadline(d->dev, 0);
  /* Error bits that any reply carried. */
  int fch;
  uint32_t bits = tn_dev_faults_take(d->dev, &fch);
  if (bits && report_counts(s, d, fch, bits, t)) {
    char w[96], b[160];
    where(s, d, fch, w, sizeof w);
    describe_bits(d, bits, b, sizeof b);
    quarantine(d, fch);
    device_fault(s, d, TN_EDEVICE, bits, t, "%s reports %s", w, b);
    return;
  }
  /* Read-backs and polls each keep their own count: a bus whose polls
   * answer while every read-back lies is as broken as a silent one. */
  /* Silence is measured from the first of the losses in a row. The reads
   * that confirm a stop only decide how that stop is reported. */
  if (rb_ok) {
    d->rb_consec = 0;
  } else if (rb_lost && !confirming) {
    if (!d->rb_consec++)
      d->rb_lost_t = t;
  }
  /* A read-back that lied still answered. */
  int heard = poll_ok || rb_ok || (rb_lost && reply_code == TN_ERANGE);
  if (heard) {
    d->poll_consec = 0;
  } else if (poll_lost) {
    if (!d->poll_consec++)
      d->poll_lost_t = t;
  }
  const tn_stream_safety *sf = &s->cfg.safety;
  int rb_silent = rb_lost && !confirming && d->rb_consec >= sf->max_errors &&
                  (double)(t - d->rb_lost_t) * 1e-9 >= sf->tracking_s;
  int poll_silent = poll_lost && !heard && d->poll_consec >= sf->max_errors &&
                    (double)(t - d->poll_lost_t) * 1e-9 >= sf->tracking_s;
  int silent = rb_silent || poll_silent;
  int fault = count_tick(s, d, failed);
  if (!d->in_fault && (gone || fault || silent)) {
    const char *m = tn_dev_errmsg(d->dev);
    if (gone) {
      device_fault(s, d, failed ? code : reply_code, 0, t, NULL);
    } else if (fault && d->consec < s->cfg.safety.max_errors) {
      device_fault(s, d, code, 0, t,
                   "%d of the last %d ticks failed (limit %.0f %% over %g "
                   "s); last: %s%s%s",
                   d->win_fail, d->win_n, s->cfg.safety.error_rate * 100,
                   s->cfg.safety.error_window_s, tn_strerror(code),
                   m[0] ? ": " : "", m);
    } else if (fault) {
      device_fault(s, d, code, 0, t, NULL);
    } else {
      device_fault(s, d, reply_code, 0, t,
                   "no %s for %.2f s (%d in a row lost); last: %s%s%s",
                   rb_silent ? "read-back that could be believed"
                             : "answer to health polls or read-backs",
                   (double)(t - (rb_silent ? d->rb_lost_t : d->poll_lost_t)) *
                       1e-9,
                   rb_silent ? d->rb_consec : d->poll_consec,
                   tn_strerror(reply_code), m[0] ? ": " : "", m);
    }
    if (d->mode == DM_IDLE)
      return;
  }
  /* A lost link cannot be retried into a stop: the device is out of reach
   * (the OS says so), and every further write would fail the same way. */
  if (gone && d->mode == DM_STOP) {
    stop_done(d, TN_STREAM_REACH_NOT_REACHED);
    return;
  }
  /* A joint that cannot follow: stalled, overloaded, limp, or a
   * calibration that does not match the servo. Not on a board whose
   * read-back is its own output (its pulse follows its speed limit, not
   * the shaft). */
  if (counting && rb_ok && !d->in_fault && !(caps & TN_DEV_CAP_READ_IS_OUTPUT)) {
    for (int i = 0; i < d->n; i++) {
      int j = d->jidx[i];
      double lim = s->track_lim[j];
      if (!(lim > 0) || !isfinite(s->rb[j]) || d->quar[i])
        continue;
      double e = fabs(s->cmd[j] - s->rb[j]);
      if (e <= lim) {
        s->track_since[j] = 0;
        continue;
      }
      if (!s->track_since[j])
        s->track_since[j] = t;
      else if ((double)(t - s->track_since[j]) * 1e-9 >=
               s->cfg.safety.tracking_s) {
        device_fault(s, d, TN_ESAFETY, 0, t,
                     "joint '%s' is %.1f deg from its command for %.2f s "
                     "(limit %.1f deg): stalled, overloaded, limp or "
                     "miscalibrated",
                     s->joints[j].name ? s->joints[j].name : "?", e / DEG,
                     (double)(t - s->track_since[j]) * 1e-9, lim / DEG);
        return;
      }
    }
  }
  if (d->mode != DM_STOP)
    return;
  /* The stop: commands until they settle, then the read-back's word. */
  d->stop_ticks++;
  if (!d->cmd_settled) {
    int ok = 1;
    for (int i = 0; i < d->n && ok; i++) {
      int j = d->jidx[i];
      ok = fabs(s->fol[j].x - s->stop_target[j]) <= SETTLE_EPS &&
           fabs(s->fol[j].v) <= SETTLE_EPS;
    }
    d->cmd_settled = ok;
    if (ok && !d->can_read) {
      stop_done(d, d->last_write_ok && !d->n_quar
                       ? TN_STREAM_REACH_COMMANDED
                       : TN_STREAM_REACH_NOT_REACHED);
    }
    if (!ok && d->stop_ticks > d->stop_bound) {
      stop_done(d, TN_STREAM_REACH_NOT_REACHED);
    }
    return;
  }
  if (rb_ok) {
    for (int i = d->rd_k; i < d->rd_k + d->rd_m; i++) {
      int j = d->jidx[i];
      double e = isfinite(s->rb[j]) ? fabs(s->rb[j] - s->stop_target[j])
                                    : (double)NAN;
      if (isfinite(e))
        s->jst[j].stop_error_rad = e;
      d->confirmed[i] = e <= REACH_TOL_RAD;
    }
    d->conf_next = (d->rd_k + d->rd_m) % d->n;
  }
  int there = 1;
  for (int i = 0; i < d->n && there; i++)
    there = d->confirmed[i] || d->quar[i];
  if (there) {
    /* A servo out of the show (limp, shut down) did not stop where the
     * stop wanted it, whatever its shaft reads; a board whose read-back is
     * its own pulse confirms only what it was told. */
    stop_done(d, d->n_quar ? TN_STREAM_REACH_NOT_REACHED
                 : (caps & TN_DEV_CAP_READ_IS_OUTPUT)
                     ? TN_STREAM_REACH_COMMANDED
                     : TN_STREAM_REACH_CONFIRMED);
  } else if (++d->confirm_ticks > d->confirm_max) {
    stop_done(d, TN_STREAM_REACH_NOT_REACHED);
  }
}

static tn_ns cpu_now(void) {
  struct timespec ts;
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0)
    return 0;
  return (tn_ns)ts.tv_sec * TN_NS_PER_S + ts.tv_nsec;
}

/* Stop requests: the first begins the stop, a later one hurries it. */
static void handle_requests(tn_stream *s, tn_ns t) {
  int lvl = stop_level(s);
  if (!lvl)
    return;
  if (s->ph == PH_PARK || s->ph == PH_SOFT || s->ph == PH_PLAY ||
      s->ph == PH_HOLD_END) {
    enter_stop(s, t, TN_STREAM_END_STOPPED);
    if (lvl >= 2)
      hurry_stop(s);
  } else if (s->ph == PH_STOP && lvl >= 2) {
    hurry_stop(s);
  }
}

/* After the host was away for `late` (a stall, SIGSTOP, a swap storm):
 * no catching up. Playback resumes where it paused, each device's next
 * deadline is its first one in the future, and device watchdogs that may
 * have expired meanwhile are cleared and re-armed. */
static void reestablish_time(tn_stream *s, tn_ns now, tn_ns late) {
  if (s->ph == PH_PARK || s->ph == PH_SOFT) {
    s->soft_t0 += late;
    s->play_t0 += late;
  } else if (s->ph == PH_PLAY) {
    s->play_t0 += late;
  }
  double st = (double)late * 1e-9;
  if (st > s->res.stall_max_s)
    s->res.stall_max_s = st;
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (d->mode == DM_IDLE)
      continue;
    if (d->next + d->period_ns <= now) {
      tn_ns m = (now - d->next) / d->period_ns;
      d->next += m * d->period_ns;
      s->res.missed += (uint64_t)m;
    }
    if (d->wd_ns && late >= d->wd_ns)
      arm_device_watchdog(s, d, 1);
  }
}

static void *stream_thread(void *arg) {
  tn_stream *s = arg;
  const tn_ns wd = (tn_ns)s->cfg.safety.watchdog_ms * TN_NS_PER_MS;
  /* One period of lead so the first deadline is not already late, unless
   * the caller chose the start (to run beside another clock). */
  tn_ns now0 = clk_now(s);
  s->t0 = s->cfg.start_at_ns > now0 ? s->cfg.start_at_ns
                                    : now0 + s->min_period;
  s->soft_t0 = s->t0 + (tn_ns)llround(s->park_s * 1e9);
  s->play_t0 = s->soft_t0 + (tn_ns)llround(s->soft_s * 1e9);
  s->ph = s->park_s > 0 ? PH_PARK : s->soft_s > 0 ? PH_SOFT : PH_PLAY;
  s->last_tick = s->t0;
  for (int k = 0; k < s->nd; k++) {
    s->ds[k].next = s->t0;
  }
  if (!any_playing(s)) {
    s->end = TN_STREAM_END_FAULT;
    snprintf(s->res.msg, sizeof s->res.msg, "no device has a joint to play");
    s->ph = PH_DONE;
  }
  while (s->ph != PH_DONE) {
    tn_ns D = INT64_MAX;
    for (int k = 0; k < s->nd; k++)
      if (s->ds[k].mode != DM_IDLE && s->ds[k].next < D)
        D = s->ds[k].next;
    if (D == INT64_MAX) {
      /* Every device is done: the stop is complete (or, with every device
       * disabled, begins and ends here). */
      if (s->ph != PH_STOP)
        enter_stop(s, s->last_tick, TN_STREAM_END_FAULT);
      break;
    }
    /* Sleep to the deadline, looking at the stop flag at least every
     * WAKE_NS: a stop request is acted on at once (its first command goes
     * out at the deadline, so command spacing stays one period). */
    tn_ns now;
    for (;;) {
      now = clk_now(s);
      if (now >= D)
        break;
      int lvl = stop_level(s);
      if (lvl && (s->ph < PH_STOP || (lvl >= 2 && !s->hurried))) {
        handle_requests(s, now);
        if (s->ph == PH_DONE)
          break;
      }
      tn_ns until = D < now + WAKE_NS ? D : now + WAKE_NS;
      s->clk->sleep_until(s->clk->user, until);
    }
    if (s->ph == PH_DONE)
      break;
    tn_ns c0 = cpu_now();
    tn_ns late = now - D;
    s->hist[hist_bin(late)]++;
    if (late > s->res.late_max_ns)
      s->res.late_max_ns = late;
    s->res.ticks++;

    /* Phase changes happen at wake-ups, before any device ticks. */
    if (late >= s->min_period) {
      if (wd > 0 && late > wd && s->ph < PH_STOP) {
        if (s->res.msg[0] == '\0')
          snprintf(s->res.msg, sizeof s->res.msg,
                   "host watchdog: a tick was %.1f ms late (limit %d ms)",
                   (double)late * 1e-6, s->cfg.safety.watchdog_ms);
        enter_stop(s, D, TN_STREAM_END_WATCHDOG);
      }
      reestablish_time(s, now, late);
    }
    handle_requests(s, D);
    if (s->ph == PH_PARK && D >= s->soft_t0)
      s->ph = s->soft_s > 0 ? PH_SOFT : PH_PLAY;
    if (s->ph == PH_SOFT && D >= s->play_t0)
      s->ph = PH_PLAY;
    if (s->ph == PH_PLAY && s->play_total_s >= 0 &&
        (double)(D - s->play_t0) * 1e-9 * s->speed >= s->play_total_s) {
      if (s->cfg.play.hold_end)
        s->ph = PH_HOLD_END;
      else
        enter_stop(s, D, TN_STREAM_END_DONE);
    }
    if (s->ph == PH_DONE)
      break;
    s->last_tick = D;
    int show_tick = s->ph != PH_STOP;

    if (s->res.ticks == 1) {
      /* Where everything is just before the first command, for the
       * first-move speed: the start read-backs, and what the caller can
       * observe. */
      for (int j = 0; j < s->nj; j++)
        s->pos[j] = s->jst[j].start_readback ? s->p0[j] : (double)NAN;
      if (s->cfg.observe)
        s->cfg.observe(s->cfg.observe_user, now, s->pos);
      for (int j = 0; j < s->nj; j++)
        if (isfinite(s->pos[j])) {
          s->fm_pos[j] = s->pos[j];
          s->fm_t[j] = now;
        }
    }
    for (int j = 0; j < s->nj; j++) {
      s->pos[j] = (double)NAN;
      s->rb[j] = (double)NAN;
    }
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      /* A fault under relax ends the run inside this loop: after torque
       * off, nothing more may be sent (a target would switch it on). */
      if (s->ph == PH_DONE)
        break;
      if (d->mode == DM_IDLE || d->next > now)
        continue;
      /* A late host skips deadlines rather than sending a burst; the
       * limiter steps once per command, so every command-to-command change
       * stays within the limits. */
      while (d->next + d->period_ns <= now) {
        d->next += d->period_ns;
        s->res.missed++;
      }
      device_tick(s, d, d->next);
      d->next += d->period_ns;
    }
    tn_ns tobs = clk_now(s);
    if (s->cfg.observe)
      s->cfg.observe(s->cfg.observe_user, tobs, s->pos);
    /* The first move: how fast each joint actually went while parking and
     * in the soft start. For a servo whose start was unknown the move to
     * its first command is its own, at its own speed; this says how fast. */
    if (s->ph == PH_PARK || s->ph == PH_SOFT)
      for (int j = 0; j < s->nj; j++) {
        double p = s->pos[j];
        if (!isfinite(p))
          continue;
        if (s->fm_t[j] && tobs > s->fm_t[j]) {
          double v = fabs(p - s->fm_pos[j]) /
                     ((double)(tobs - s->fm_t[j]) * 1e-9);
          double *fm = &s->jst[j].first_move_rad_s;
          if (isnan(*fm) || v > *fm)
            *fm = v;
        }
        s->fm_pos[j] = p;
        s->fm_t[j] = tobs;
      }
    /* Tracking counts while playing: the soft start's first command is a
     * jump for a servo that cannot report where it is, and saying so in
     * the tracking error would hide how well the clip is followed. */
    int tracking = s->ph == PH_PLAY || s->ph == PH_HOLD_END;
    for (int j = 0; tracking && j < s->nj; j++) {
      double p = s->pos[j];
      if (!isfinite(p) || s->ds[s->joints[j].device].mode != DM_PLAY)
        continue;
      double e = fabs(s->cmd[j] - p);
      tn_stream_joint_stats *js = &s->jst[j];
      if (e > js->track_max_rad)
        js->track_max_rad = e;
      s->track_sq[j] += e * e;
      js->track_n++;
    }
    if (s->log_n < s->log_cap) {
      size_t row = (size_t)s->log_n * (size_t)s->nj;
      s->log_t[s->log_n] = (double)(D - s->t0) * 1e-9;
      memcpy(s->log_cmd + row, s->cmd, (size_t)s->nj * sizeof(double));
      memcpy(s->log_pos + row, s->pos, (size_t)s->nj * sizeof(double));
      s->log_n++;
    } else if (s->log_cap > 0) {
      s->log_dropped++;
    }
    tn_ns c1 = cpu_now();
    double us = (double)(c1 - c0) * 1e-3;
    if (show_tick) {
      /* The stop's confirming read-backs are not the show's cost. */
      s->cpu_sum_us += us;
      s->cpu_n++;
      if (us > s->res.cpu_max_us)
        s->res.cpu_max_us = us;
    }
  }
  s->ph = PH_DONE;
  return NULL;
}

/* ---- control ------------------------------------------------------------ */

/* Start positions of device d's joints, read back and checked: a value is
 * believed when it lies inside the channel's range and the joint's limits
 * (each with its margin) and a second read agrees with it; up to
 * START_READS reads look for two alike (a lost reply or a lie between
 * them does not matter; two good reads that disagree start over). Each channel is read on its own,
 * so one lost reply of a bus costs that channel a read, not every
 * channel's. Joints left undecided start from their park pose. */
static void read_start(tn_stream *s, dev_state *d, double *got, int *kind) {
  for (int i = 0; i < d->n; i++) {
    kind[i] = -1;
    double prev = (double)NAN;
    for (int r = 0; r < START_READS && kind[i] < 0; r++) {
      tn_dev_set_deadline(d->dev, clk_now(s) + START_CAP_NS);
      int rc = tn_dev_read_positions(d->dev, d->ch + i, d->pos + i, 1);
      tn_dev_set_deadline(d->dev, 0);
      /* A lost or impossible reply does not spoil the last good one: the
       * two that agree need not be consecutive. */
      if (rc < 0) {
        d->st.read_errors++;
        if (rc == TN_EGONE || rc == TN_ECLOSED)
          break;
        continue;
      }
      double v = d->pos[i];
      if (isnan(v)) {
        kind[i] = TN_STREAM_START_OFF;
      } else if (!plausible(s, d, i, v, 0)) {
        d->st.readback_rejected++;
      } else if (isfinite(prev) &&
                 fabs(v - prev) <= START_AGREE_RAD + 3 * d->unit_rad[i]) {
        kind[i] = TN_STREAM_START_READBACK;
        got[i] = v;
      } else {
        prev = v;
      }
    }
    if (kind[i] < 0)
      kind[i] = TN_STREAM_START_FAILED;
  }
}

static void start_poses(tn_stream *s) {
  double got[TN_TRAJ_MAX_JOINTS];
  int kind[TN_TRAJ_MAX_JOINTS];
  tn_ns now = clk_now(s);
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active)
      continue;
    if (d->can_read) {
      read_start(s, d, got, kind);
    } else {
      for (int i = 0; i < d->n; i++)
        kind[i] = TN_STREAM_START_NO_READBACK;
    }
    for (int i = 0; i < d->n; i++) {
      int j = d->jidx[i];
      tn_stream_joint_stats *js = &s->jst[j];
      js->start = (tn_stream_start_kind)kind[i];
      js->start_readback = kind[i] == TN_STREAM_START_READBACK;
      s->p0[j] = js->start_readback ? got[i] : s->joints[j].park_rad;
      if (js->start_readback) {
        d->rb_last[i] = got[i];
        d->rb_last_t[i] = now;
        s->res.n_start_readback++;
      } else {
        s->res.n_start_unknown++;
        if (kind[i] == TN_STREAM_START_FAILED)
          s->res.n_start_failed++;
      }
    }
  }
  double T = s->cfg.safety.soft_start_s;
  for (int j = 0; j < s->nj; j++) {
    const tn_stream_joint *jt = &s->joints[j];
    tn_safety_follower_init(&s->fol[j], &jt->lim, s->p0[j]);
    /* A read-back a little outside the range starts from the limit. */
    s->p0[j] = s->fol[j].x;
    s->jst[j].start_rad = s->p0[j];
    s->jst[j].first_move_rad_s = (double)NAN;
    s->jst[j].stop_error_rad = (double)NAN;
    double q = jt->traj_index >= 0
                   ? tn_stream_sample(s->cfg.traj, jt->traj_index, s->from_s,
                                      NULL)
                   : jt->rest_rad;
    s->q0[j] = clampd(q, jt->lim.min_rad, jt->lim.max_rad);
    s->cmd[j] = s->p0[j];
    /* The smoothstep's peak speed is 1.5 d / T and its peak acceleration
     * 6 d / T^2: stretch the ramp until both fit, so the limiter has
     * nothing to correct and every joint arrives together. */
    double dd = fabs(s->q0[j] - s->p0[j]);
    double tv = 1.5 * dd / jt->lim.vel_rad_s;
    double ta = sqrt(6 * dd / jt->lim.acc_rad_s2);
    if (tv > T)
      T = tv;
    if (ta > T)
      T = ta;
  }
  s->soft_s = T;
  s->park_s = s->res.n_start_unknown > 0 ? s->cfg.safety.park_s : 0;
}

/* Every device answers before anything is commanded. */
static int check_devices(tn_stream *s) {
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active)
      continue;
    if (s->devices[k].no_check)
      continue;
    char m[224];
    m[0] = '\0';
    tn_dev_set_deadline(d->dev, clk_now(s) + CHECK_CAP_NS);
    int rc = tn_dev_check(d->dev, m, sizeof m);
    tn_dev_set_deadline(d->dev, 0);
    if (rc == TN_ENOTSUP)
      continue;
    d->st.check = rc == 0 ? 1 : rc;
    if (rc < 0) {
      snprintf(s->errmsg, sizeof s->errmsg, "device '%s': %s", dev_name(d),
               m[0] ? m : tn_strerror(rc));
      return rc;
    }
  }
  return 0;
}

int tn_stream_prepare(tn_stream *s) {
  if (!s)
    return TN_EINVAL;
  if (s->started || s->prepared)
    return TN_ESTATE;
  s->errmsg[0] = '\0';
  int rc = check_devices(s);
  if (rc < 0)
    return rc;
  start_poses(s);
  /* Where the device has its own speed limit (Maestro Set Speed, Dynamixel
   * profile velocity, Feetech goal speed...), set it from each joint's
   * velocity limit before the first command, so even the first move of a
   * servo whose start was unknown (a hobby servo at power-on) is
   * speed-limited on the device. 10 % above the limit: the protocol's
   * rounding must never make the device lag the limiter, whose every step
   * is already within the limit. Best effort: a device that refuses keeps
   * its own setting. */
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active || !(tn_dev_caps(d->dev) & TN_DEV_CAP_SPEED))
      continue;
    tn_dev_set_deadline(d->dev, clk_now(s) + START_CAP_NS);
    for (int i = 0; i < d->n; i++) {
      double v = s->joints[d->jidx[i]].lim.vel_rad_s;
      if (v > 0 && isfinite(v))
        (void)tn_dev_set_speed(d->dev, d->ch[i], 1.1 * v);
    }
    tn_dev_set_deadline(d->dev, 0);
  }
  /* Bus servos power up limp (Dynamixel torque off): switch them on after
   * reading where they are, so they hold that pose until the soft start
   * moves them. */
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (d->active && (tn_dev_caps(d->dev) & TN_DEV_CAP_TORQUE)) {
      tn_dev_set_deadline(d->dev, clk_now(s) + START_CAP_NS);
      if (tn_dev_set_torque(d->dev, -1, 1) == 0)
        d->expect_holding = 1;
      tn_dev_set_deadline(d->dev, 0);
    }
  }
  tn_ns wd = (tn_ns)s->cfg.safety.watchdog_ms * TN_NS_PER_MS;
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active || wd <= 0 ||
        !(tn_dev_caps(d->dev) & TN_DEV_CAP_WATCHDOG))
      continue;
    d->wd_ns = wd;
    arm_device_watchdog(s, d, 0);
    if (d->st.watchdog != 1)
      d->wd_ns = 0;
  }
  s->prepared = 1;
  return 0;
}

int tn_stream_start(tn_stream *s) {
  if (!s)
    return TN_EINVAL;
  if (s->started)
    return TN_ESTATE;
  if (!s->prepared) {
    int rc = tn_stream_prepare(s);
    if (rc < 0)
      return rc;
  }
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  int rt = 0;
  s->res.rt_msg[0] = '\0';
  if (s->cfg.realtime) {
#if defined(__SANITIZE_ADDRESS__)
    snprintf(s->res.rt_msg, sizeof s->res.rt_msg,
             "mlockall skipped: AddressSanitizer's shadow memory cannot be "
             "locked");
#else
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
      snprintf(s->res.rt_msg, sizeof s->res.rt_msg, "mlockall: %s",
               strerror(errno));
#endif
    struct sched_param sp = {.sched_priority = s->cfg.rt_priority > 0
                                                   ? s->cfg.rt_priority
                                                   : 50};
    if (pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED) == 0 &&
        pthread_attr_setschedpolicy(&attr, SCHED_FIFO) == 0 &&
        pthread_attr_setschedparam(&attr, &sp) == 0)
      rt = 1;
  }
  int prc = pthread_create(&s->th, &attr, stream_thread, s);
  if (prc != 0 && rt) {
    size_t l = strlen(s->res.rt_msg);
    snprintf(s->res.rt_msg + l, sizeof s->res.rt_msg - l,
             "%sSCHED_FIFO refused (%s); normal scheduling", l ? "; " : "",
             strerror(prc));
    rt = 0;
    pthread_attr_destroy(&attr);
    pthread_attr_init(&attr);
    prc = pthread_create(&s->th, &attr, stream_thread, s);
  }
  pthread_attr_destroy(&attr);
  if (prc != 0) {
    snprintf(s->errmsg, sizeof s->errmsg, "cannot start the streaming "
             "thread: %s", strerror(prc));
    return TN_EIO;
  }
  s->res.rt_active = rt;
  s->started = 1;
  return 0;
}

const char *tn_stream_errmsg(const tn_stream *s) { return s ? s->errmsg : ""; }

int tn_stream_realtime(const tn_stream *s, const char **why) {
  if (why)
    *why = s ? s->res.rt_msg : "";
  return s ? s->res.rt_active : 0;
}

void tn_stream_request_stop(tn_stream *s) {
  if (s && s->stop_req < 100)
    s->stop_req++;
}

int tn_stream_wait(tn_stream *s, tn_stream_result *res) {
  if (!s || !s->started)
    return TN_ESTATE;
  if (!s->joined) {
    pthread_join(s->th, NULL);
    s->joined = 1;
    /* The devices' own watchdogs only guard a running stream: a held pose
     * must not drop when the host goes quiet afterwards. */
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      if (!d->wd_ns)
        continue;
      tn_dev_set_deadline(d->dev, clk_now(s) + TICK_CAP_NS);
      (void)tn_dev_arm_watchdog(d->dev, 0);
      tn_dev_set_deadline(d->dev, 0);
    }
    tn_stream_result *r = &s->res;
    r->end = s->end;
    r->duration_s = (double)(s->last_tick - s->t0) * 1e-9;
    if (r->duration_s < 0)
      r->duration_s = 0;
    r->park_s = s->park_s;
    r->soft_start_s = s->soft_s;
    r->stop_s = s->stop_t0 && s->last_tick > s->stop_t0
                    ? (double)(s->last_tick - s->stop_t0) * 1e-9
                    : 0;
    r->stop_hurried = s->hurried;
    r->stop_settled = s->stop_t0 != 0;
    int disabled = 0, unestablished = 0;
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      if (!d->active)
        continue;
      if (s->cfg.safety.stop != TN_STREAM_STOP_RELAX && !d->cmd_settled)
        r->stop_settled = 0;
      disabled += d->st.disabled;
      if (d->readback_asked)
        for (int i = 0; i < d->n; i++)
          unestablished += s->jst[d->jidx[i]].start == TN_STREAM_START_FAILED;
    }
    r->late_p50_ns = hist_pct(s, 0.50, r->late_max_ns);
    r->late_p99_ns = hist_pct(s, 0.99, r->late_max_ns);
    r->cpu_mean_us = s->cpu_n ? s->cpu_sum_us / (double)s->cpu_n : 0;
    for (int j = 0; j < s->nj; j++)
      s->jst[j].track_rms_rad =
          s->jst[j].track_n
              ? sqrt(s->track_sq[j] / (double)s->jst[j].track_n)
              : 0;
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      d->st.quarantined = d->n_quar;
      tn_dev_stats_get(d->dev, &d->st.dev);
      tn_link_stats ls;
      tn_link_stats_get(tn_dev_link_const(d->dev), &ls);
      double dur = r->duration_s > 0 ? r->duration_s : 1;
      d->st.tx_bytes_per_s = (double)ls.bytes_tx / dur;
      d->st.rx_bytes_per_s = (double)ls.bytes_rx / dur;
    }
    r->complete = s->end == TN_STREAM_END_DONE && r->faults == 0 &&
                  disabled == 0 && unestablished == 0;
    switch (s->end) {
    case TN_STREAM_END_DONE:
      if (r->complete) {
        r->status = 0;
        snprintf(r->msg, sizeof r->msg, "played to the end");
      } else {
        r->status = TN_ESAFETY;
        char first[200];
        snprintf(first, sizeof first, "%.199s", r->msg);
        if (r->faults)
          snprintf(r->msg, sizeof r->msg, "played to the end, but with %d "
                   "fault%s%s%s", r->faults, r->faults == 1 ? "" : "s",
                   first[0] ? "; first: " : "", first);
        else
          snprintf(r->msg, sizeof r->msg,
                   "played to the end, but the start position of %d joint%s "
                   "could not be read back (they started from their park "
                   "pose)",
                   unestablished, unestablished == 1 ? "" : "s");
      }
      break;
    case TN_STREAM_END_STOPPED:
      r->status = TN_EINTR;
      if (r->faults == 0)
        snprintf(r->msg, sizeof r->msg, "stopped on request");
      break;
    case TN_STREAM_END_FAULT:
    case TN_STREAM_END_WATCHDOG:
      r->status = TN_ESAFETY;
      break;
    }
  }
  if (res)
    *res = s->res;
  return s->res.status;
}

int tn_stream_run(tn_stream *s, tn_stream_result *res) {
  int rc = tn_stream_start(s);
  if (rc)
    return rc;
  return tn_stream_wait(s, res);
}

int tn_stream_joint_stats_get(const tn_stream *s, int j,
                              tn_stream_joint_stats *out) {
  if (!s || !out || j < 0 || j >= s->nj)
    return TN_EINVAL;
  *out = s->jst[j];
  return 0;
}

int tn_stream_device_stats_get(const tn_stream *s, int k,
                               tn_stream_device_stats *out) {
  if (!s || !out || k < 0 || k >= s->nd)
    return TN_EINVAL;
  *out = s->ds[k].st;
  return 0;
}

long tn_stream_log_rows(const tn_stream *s, long *dropped) {
  if (dropped)
    *dropped = s ? s->log_dropped : 0;
  return s ? s->log_n : 0;
}

int tn_stream_log_row(const tn_stream *s, long i, double *t_s,
                      const double **cmd_rad, const double **pos_rad) {
  if (!s || i < 0 || i >= s->log_n)
    return TN_EINVAL;
  size_t row = (size_t)i * (size_t)s->nj;
  if (t_s)
    *t_s = s->log_t[i];
  if (cmd_rad)
    *cmd_rad = s->log_cmd + row;
  if (pos_rad)
    *pos_rad = s->log_pos + row;
  return 0;
}
