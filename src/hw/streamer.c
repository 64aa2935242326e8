/* The streaming thread and its bookkeeping (streamer.h). One thread wakes at
 * the earliest device deadline, advances the playback phase (soft start,
 * play, hold at the end, stop behaviour), runs each due device's joints
 * through the limiter and sends one batch per device. Deliberately not here:
 * the limiter's arithmetic (safety.c), the budget's (budget.c), protocol
 * bytes (the drivers), anything about rigs or the simulator. */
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
/* Settled means within this of the stop target and this slow (rad, rad/s):
 * the follower lands exactly, so only rounding is left. */
#define SETTLE_EPS 1e-9

typedef enum phase {
  PH_SOFT,
  PH_PLAY,
  PH_HOLD_END,
  PH_STOP,
  PH_DONE,
} phase;

typedef struct dev_state {
  tn_dev *dev;
  tn_ns period_ns;
  double period_s;
  tn_ns next;
  int n;        /* joints on this device */
  int *jidx;    /* n joint indexes */
  int *ch;      /* n channel indexes */
  double *cmd;  /* n */
  double *pos;  /* n */
  int active;
  int consec;
  int readback_every;
  tn_stream_device_stats st;
} dev_state;

struct tn_stream {
  tn_stream_config cfg;
  tn_stream_joint *joints;
  tn_stream_device *devices;
  int nj, nd;
  dev_state *ds;
  tn_safety_follower *fol;
  double *p0, *q0, *stop_target, *cmd, *pos, *track_sq;
  tn_stream_joint_stats *jst;
  double *log_t, *log_cmd, *log_pos;
  long log_cap, log_n, log_dropped;
  uint64_t hist[TN_STREAM_HIST_BINS];
  /* playback in trajectory time */
  double from_s, to_s, seg_s, speed, play_total_s; /* total < 0: forever */
  double soft_s;
  tn_ns t0, play_t0, stop_t0, last_tick;
  tn_ns stop_bound_ns;
  phase ph;
  tn_stream_end end;
  double cpu_sum_us;
  pthread_t th;
  int started, joined;
  volatile sig_atomic_t stop_req;
  tn_stream_result res;
};

static const char *const stop_names[] = {"hold", "ramp_to_rest", "relax"};
static const char *const end_names[] = {"done", "stopped", "fault",
                                        "watchdog"};

const char *tn_stream_stop_name(tn_stream_stop s) {
  return (unsigned)s < 3 ? stop_names[s] : "unknown";
}
const char *tn_stream_end_name(tn_stream_end e) {
  return (unsigned)e < 4 ? end_names[e] : "unknown";
}

void tn_stream_config_init(tn_stream_config *c) {
  memset(c, 0, sizeof *c);
  c->rate_hz = 50;
  c->safety.soft_start_s = 2;
  c->safety.stop = TN_STREAM_STOP_RAMP_TO_REST;
  c->safety.watchdog_ms = 250;
  c->safety.on_fault = TN_STREAM_FAULT_STOP;
  c->safety.max_errors = 3;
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
      tn_free(s->ds[k].jidx);
      tn_free(s->ds[k].ch);
      tn_free(s->ds[k].cmd);
      tn_free(s->ds[k].pos);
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
  tn_free(s->track_sq);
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
  if (!(cfg->rate_hz > 0) || cfg->rate_hz > 100000)
    return fail(errmsg, errlen, "stream: rate %g Hz (0..100000)",
                cfg->rate_hz);
  const tn_stream_safety *sf = &cfg->safety;
  if (!(sf->soft_start_s >= 0) || !isfinite(sf->soft_start_s) ||
      sf->watchdog_ms < 0 || sf->max_errors < 1)
    return fail(errmsg, errlen, "stream: bad safety settings (soft start "
                                "%g s, watchdog %d ms, max errors %d)",
                sf->soft_start_s, sf->watchdog_ms, sf->max_errors);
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
  s->track_sq = alloc_n(nj, sizeof(double), &bad);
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
             dv->readback_every < 0 || dv->turnaround_ns < 0)
      rc = fail(errmsg, errlen, "stream: device %d: bad rate or read-back", k);
  }
  for (int j = 0; j < s->nj && !rc; j++) {
    const tn_stream_joint *jt = &s->joints[j];
    const char *nm = jt->name ? jt->name : "?";
    if (tn_safety_limits_check(&jt->lim))
      rc = fail(errmsg, errlen, "joint '%s': limits need min <= max and "
                                "velocity and acceleration > 0", nm);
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
    for (int i = 0; i < j && !rc; i++)
      if (s->joints[i].device == jt->device &&
          s->joints[i].channel == jt->channel)
        rc = fail(errmsg, errlen, "joints '%s' and '%s' share a channel",
                  s->joints[i].name ? s->joints[i].name : "?", nm);
  }
  if (rc) {
    tn_stream_free(s);
    return rc;
  }
  /* Per-device joint lists and the budget. */
  for (int k = 0; k < s->nd && !rc; k++) {
    dev_state *d = &s->ds[k];
    const tn_stream_device *dv = &s->devices[k];
    d->dev = dv->dev;
    for (int j = 0; j < s->nj; j++)
      if (s->joints[j].device == k)
        d->n++;
    d->jidx = alloc_n((size_t)d->n, sizeof(int), &bad);
    d->ch = alloc_n((size_t)d->n, sizeof(int), &bad);
    d->cmd = alloc_n((size_t)d->n, sizeof(double), &bad);
    d->pos = alloc_n((size_t)d->n, sizeof(double), &bad);
    if (bad) {
      rc = TN_ENOMEM;
      break;
    }
    int i = 0;
    for (int j = 0; j < s->nj; j++)
      if (s->joints[j].device == k) {
        d->jidx[i] = j;
        d->ch[i] = s->joints[j].channel;
        i++;
      }
    double rate = dv->rate_hz > 0 ? dv->rate_hz : cfg->rate_hz;
    d->readback_every = dv->readback_every;
    if (d->readback_every &&
        !(tn_dev_caps(d->dev) & TN_DEV_CAP_READ_POS))
      d->readback_every = 0;
    d->active = d->n > 0;
    if (d->n > 0) {
      int br = tn_budget_check(d->dev, d->n, d->readback_every > 0, rate,
                               dv->turnaround_ns, cfg->max_load,
                               &d->st.budget);
      if (br) {
        rc = fail(errmsg, errlen, "device %d: the driver cannot size a batch "
                                  "of %d channels", k, d->n);
        break;
      }
      if (!d->st.budget.fits) {
        if (cfg->budget == TN_STREAM_BUDGET_REFUSE ||
            !(d->st.budget.max_rate_hz >= 1)) {
          if (errmsg && errlen)
            snprintf(errmsg, errlen, "%s", d->st.budget.text);
          rc = TN_EBUDGET;
          break;
        }
        rate = floor(d->st.budget.max_rate_hz * 10) / 10;
        d->st.rate_lowered = 1;
      }
    }
    d->st.rate_hz = rate;
    d->period_ns = (tn_ns)llround(1e9 / rate);
    d->period_s = (double)d->period_ns * 1e-9;
  }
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
  /* How long a stop behaviour may take before it is called unsettled. */
  for (int j = 0; j < s->nj; j++) {
    const dev_state *d = &s->ds[s->joints[j].device];
    tn_ns b = (tn_ns)tn_safety_settle_ticks(&s->joints[j].lim, d->period_s) *
              d->period_ns;
    if (b > s->stop_bound_ns)
      s->stop_bound_ns = b;
  }
  *out = s;
  return 0;
}

const tn_budget_report *tn_stream_budget(const tn_stream *s, int device) {
  if (!s || device < 0 || device >= s->nd)
    return NULL;
  return &s->ds[device].st.budget;
}

/* ---- the thread --------------------------------------------------------- */

static int stop_requested(const tn_stream *s) {
  return s->stop_req || (s->cfg.stop_flag && *s->cfg.stop_flag);
}

static void enter_stop(tn_stream *s, tn_ns t, tn_stream_end why) {
  if (s->ph == PH_STOP || s->ph == PH_DONE)
    return;
  s->end = why;
  s->stop_t0 = t;
  for (int j = 0; j < s->nj; j++) {
    const tn_stream_joint *jt = &s->joints[j];
    s->stop_target[j] =
        s->cfg.safety.stop == TN_STREAM_STOP_RAMP_TO_REST
            ? clampd(jt->rest_rad, jt->lim.min_rad, jt->lim.max_rad)
            : tn_safety_stop_point(&s->fol[j], &jt->lim);
  }
  if (s->cfg.safety.stop == TN_STREAM_STOP_RELAX) {
    /* Best effort on every device, the faulted ones too: a servo that
     * still listens should not keep pushing. */
    for (int k = 0; k < s->nd; k++)
      if (s->ds[k].n > 0)
        (void)tn_dev_set_torque(s->ds[k].dev, -1, 0);
    s->ph = PH_DONE;
    return;
  }
  s->ph = PH_STOP;
}

static void device_fault(tn_stream *s, dev_state *d, int code, tn_ns t) {
  d->st.faulted++;
  d->st.fault_code = code;
  const char *m = tn_dev_errmsg(d->dev);
  snprintf(d->st.fault_msg, sizeof d->st.fault_msg, "%s%s%s",
           tn_strerror(code), m && *m ? ": " : "", m ? m : "");
  s->res.faults++;
  if (s->res.msg[0] == '\0') {
    const tn_hw_device_config *c = tn_dev_config(d->dev);
    snprintf(s->res.msg, sizeof s->res.msg, "device '%s' fault: %s",
             c && c->name ? c->name : "?", d->st.fault_msg);
  }
  switch (s->cfg.safety.on_fault) {
  case TN_STREAM_FAULT_IGNORE:
    d->consec = 0;
    return;
  case TN_STREAM_FAULT_DISABLE:
    d->active = 0;
    for (int k = 0; k < s->nd; k++)
      if (s->ds[k].active)
        return;
    enter_stop(s, t, TN_STREAM_END_FAULT);
    return;
  case TN_STREAM_FAULT_STOP:
    d->active = 0;
    enter_stop(s, t, TN_STREAM_END_FAULT);
    return;
  }
}

/* The target of joint j at nominal time t for the current phase, and its
 * velocity. */
static double joint_target(const tn_stream *s, int j, tn_ns t, double *tv) {
  const tn_stream_joint *jt = &s->joints[j];
  *tv = 0;
  switch (s->ph) {
  case PH_SOFT: {
    double T = s->soft_s;
    double tau = clampd((double)(t - s->t0) * 1e-9 / T, 0, 1);
    double d = s->q0[j] - s->p0[j];
    *tv = d * (6 * tau - 6 * tau * tau) / T;
    return s->p0[j] + d * (3 * tau * tau - 2 * tau * tau * tau);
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

/* One write (read = 0) or read-back (read = 1) of a tick, retried once
 * when it fails with anything but a lost link and the tick has time left
 * for a second attempt as long as the first took. Targets are absolute, so
 * sending them twice is harmless; a read is side-effect free. Every failed
 * attempt counts in write_errors / read_errors; max_errors counts failed
 * ticks (the retry failed too, or there was no time for one). */
static int transact(dev_state *d, tn_ns t, int read) {
  uint64_t *errs = read ? &d->st.read_errors : &d->st.write_errors;
  tn_ns a = tn_clock_now();
  int rc = read ? tn_dev_read_positions(d->dev, d->ch, d->pos, d->n)
                : tn_dev_write_targets(d->dev, d->ch, d->cmd, d->n, 0);
  if (rc >= 0)
    return rc;
  (*errs)++;
  if (rc == TN_EGONE || rc == TN_ECLOSED)
    return rc;
  tn_ns b = tn_clock_now();
  if (b + (b - a) > t + d->period_ns) {
    d->st.retries_skipped++;
    return rc;
  }
  d->st.retries++;
  rc = read ? tn_dev_read_positions(d->dev, d->ch, d->pos, d->n)
            : tn_dev_write_targets(d->dev, d->ch, d->cmd, d->n, 0);
  if (rc < 0)
    (*errs)++;
  return rc;
}

static void device_tick(tn_stream *s, dev_state *d, tn_ns t) {
  for (int i = 0; i < d->n; i++) {
    int j = d->jidx[i];
    double tv;
    double r = joint_target(s, j, t, &tv);
    unsigned f = tn_safety_follower_step(&s->fol[j], &s->joints[j].lim, r, tv,
                                         d->period_s);
    tn_stream_joint_stats *js = &s->jst[j];
    if (s->ph == PH_PLAY || s->ph == PH_HOLD_END) {
      js->pos_limited += (f & TN_SAFETY_POS) != 0;
      js->vel_limited += (f & TN_SAFETY_VEL) != 0;
      js->acc_limited += (f & TN_SAFETY_ACC) != 0;
      js->braked += (f & TN_SAFETY_BRAKE) != 0;
    }
    d->cmd[i] = s->fol[j].x;
    s->cmd[j] = s->fol[j].x;
  }
  d->st.ticks++;
  int rc = transact(d, t, 0);
  if (rc < 0) {
    d->consec++;
    if (rc == TN_EGONE || rc == TN_ECLOSED ||
        d->consec >= s->cfg.safety.max_errors)
      device_fault(s, d, rc, t);
    return;
  }
  if (d->readback_every > 0 && d->st.ticks % (uint64_t)d->readback_every == 0) {
    rc = transact(d, t, 1);
    if (rc < 0) {
      d->consec++;
      if (rc == TN_EGONE || rc == TN_ECLOSED ||
          d->consec >= s->cfg.safety.max_errors)
        device_fault(s, d, rc, t);
      return;
    }
    for (int i = 0; i < d->n; i++)
      s->pos[d->jidx[i]] = d->pos[i];
  }
  d->consec = 0;
}

static int settled(const tn_stream *s) {
  for (int k = 0; k < s->nd; k++) {
    const dev_state *d = &s->ds[k];
    if (!d->active)
      continue;
    for (int i = 0; i < d->n; i++) {
      int j = d->jidx[i];
      if (fabs(s->fol[j].x - s->stop_target[j]) > SETTLE_EPS ||
          fabs(s->fol[j].v) > SETTLE_EPS)
        return 0;
    }
  }
  return 1;
}

static tn_ns cpu_now(void) {
  struct timespec ts;
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0)
    return 0;
  return (tn_ns)ts.tv_sec * TN_NS_PER_S + ts.tv_nsec;
}

static void sleep_until(tn_ns t) {
  struct timespec ts = {.tv_sec = (time_t)(t / TN_NS_PER_S),
                        .tv_nsec = (long)(t % TN_NS_PER_S)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
    ;
}

static void *stream_thread(void *arg) {
  tn_stream *s = arg;
  const tn_ns wd = (tn_ns)s->cfg.safety.watchdog_ms * TN_NS_PER_MS;
  tn_ns first = INT64_MAX;
  for (int k = 0; k < s->nd; k++)
    if (s->ds[k].active && s->ds[k].period_ns < first)
      first = s->ds[k].period_ns;
  if (first == INT64_MAX)
    first = TN_NS_PER_MS;
  /* One period of lead so the first deadline is not already late, unless
   * the caller chose the start (to run beside another clock). */
  tn_ns now0 = tn_clock_now();
  s->t0 = s->cfg.start_at_ns > now0 ? s->cfg.start_at_ns : now0 + first;
  s->play_t0 = s->t0 + (tn_ns)llround(s->soft_s * 1e9);
  s->ph = s->soft_s > 0 ? PH_SOFT : PH_PLAY;
  for (int k = 0; k < s->nd; k++)
    s->ds[k].next = s->t0;
  int any = 0;
  for (int k = 0; k < s->nd; k++)
    any |= s->ds[k].active;
  if (!any) {
    s->end = TN_STREAM_END_FAULT;
    snprintf(s->res.msg, sizeof s->res.msg, "no device has a joint to play");
    s->ph = PH_DONE;
  }
  while (s->ph != PH_DONE) {
    tn_ns D = INT64_MAX;
    for (int k = 0; k < s->nd; k++)
      if (s->ds[k].active && s->ds[k].next < D)
        D = s->ds[k].next;
    if (D == INT64_MAX)
      break;
    sleep_until(D);
    tn_ns now = tn_clock_now();
    tn_ns c0 = cpu_now();
    tn_ns late = now - D;
    s->hist[hist_bin(late)]++;
    if (late > s->res.late_max_ns)
      s->res.late_max_ns = late;
    s->res.ticks++;
    s->last_tick = D;

    /* Phase changes happen at wake-ups, before any device ticks. */
    if (wd > 0 && late > wd && s->ph != PH_STOP) {
      if (s->res.msg[0] == '\0')
        snprintf(s->res.msg, sizeof s->res.msg,
                 "host watchdog: a tick was %.1f ms late (limit %d ms)",
                 (double)late * 1e-6, s->cfg.safety.watchdog_ms);
      enter_stop(s, D, TN_STREAM_END_WATCHDOG);
    }
    if ((s->ph == PH_SOFT || s->ph == PH_PLAY || s->ph == PH_HOLD_END) &&
        stop_requested(s))
      enter_stop(s, D, TN_STREAM_END_STOPPED);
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

    for (int j = 0; j < s->nj; j++)
      s->pos[j] = (double)NAN;
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      /* A fault under relax ends the run inside this loop: after torque
       * off, nothing more may be sent (a target would switch it on). */
      if (s->ph == PH_DONE)
        break;
      if (!d->active || d->next > now)
        continue;
      /* A late host skips deadlines rather than sending a burst; the
       * limiter still steps once per command, so every command-to-command
       * change stays within the limits. */
      while (d->next + d->period_ns <= now) {
        d->next += d->period_ns;
        s->res.missed++;
      }
      device_tick(s, d, d->next);
      d->next += d->period_ns;
    }
    if (s->cfg.observe)
      s->cfg.observe(s->cfg.observe_user, now, s->pos);
    /* Tracking counts while playing: the soft start's first command is a
     * jump for a servo that cannot report where it is, and saying so in
     * the tracking error would hide how well the clip is followed. */
    int tracking = s->ph == PH_PLAY || s->ph == PH_HOLD_END;
    for (int j = 0; tracking && j < s->nj; j++) {
      double p = s->pos[j];
      if (!isfinite(p))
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
    if (s->ph == PH_STOP) {
      if (settled(s)) {
        s->res.stop_settled = 1;
        s->ph = PH_DONE;
      } else if (D - s->stop_t0 > s->stop_bound_ns) {
        s->ph = PH_DONE;
      }
    }
    tn_ns c1 = cpu_now();
    double us = (double)(c1 - c0) * 1e-3;
    s->cpu_sum_us += us;
    if (us > s->res.cpu_max_us)
      s->res.cpu_max_us = us;
  }
  if (s->ph == PH_DONE && s->stop_t0 == 0)
    s->stop_t0 = s->last_tick;
  return NULL;
}

/* ---- control ------------------------------------------------------------ */

static void start_poses(tn_stream *s) {
  for (int j = 0; j < s->nj; j++) {
    s->p0[j] = s->joints[j].rest_rad;
    s->jst[j].start_readback = 0;
  }
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active || !(tn_dev_caps(d->dev) & TN_DEV_CAP_READ_POS))
      continue;
    if (tn_dev_read_positions(d->dev, d->ch, d->pos, d->n) != 0)
      continue;
    for (int i = 0; i < d->n; i++)
      if (isfinite(d->pos[i])) {
        s->p0[d->jidx[i]] = d->pos[i];
        s->jst[d->jidx[i]].start_readback = 1;
      }
  }
  double T = s->cfg.safety.soft_start_s;
  for (int j = 0; j < s->nj; j++) {
    const tn_stream_joint *jt = &s->joints[j];
    tn_safety_follower_init(&s->fol[j], &jt->lim, s->p0[j]);
    /* A read-back outside the range starts from the nearest limit. */
    s->p0[j] = s->fol[j].x;
    s->jst[j].start_rad = s->p0[j];
    s->res.n_start_readback += s->jst[j].start_readback;
    double q = jt->traj_index >= 0
                   ? tn_stream_sample(s->cfg.traj, jt->traj_index, s->from_s,
                                      NULL)
                   : jt->rest_rad;
    s->q0[j] = clampd(q, jt->lim.min_rad, jt->lim.max_rad);
    s->cmd[j] = s->p0[j];
    /* The smoothstep's peak speed is 1.5 d / T and its peak acceleration
     * 6 d / T^2: stretch the ramp until both fit, so the limiter has
     * nothing to correct and every joint arrives together. */
    double d = fabs(s->q0[j] - s->p0[j]);
    double tv = 1.5 * d / jt->lim.vel_rad_s;
    double ta = sqrt(6 * d / jt->lim.acc_rad_s2);
    if (tv > T)
      T = tv;
    if (ta > T)
      T = ta;
  }
  s->soft_s = T;
}

int tn_stream_start(tn_stream *s) {
  if (!s)
    return TN_EINVAL;
  if (s->started)
    return TN_ESTATE;
  start_poses(s);
  /* Where the device has its own speed limit (Maestro Set Speed, Dynamixel
   * profile velocity, Feetech goal speed...), set it from each joint's
   * velocity limit before the first command, so even the first move of a
   * servo that was not where the soft start assumed (a hobby servo at
   * power-on) is speed-limited on the device. 10 % above the limit: the
   * protocol's rounding must never make the device lag the limiter, whose
   * every step is already within the limit. Best effort: a device that
   * refuses keeps its own setting. */
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active || !(tn_dev_caps(d->dev) & TN_DEV_CAP_SPEED))
      continue;
    for (int i = 0; i < d->n; i++) {
      double v = s->joints[d->jidx[i]].lim.vel_rad_s;
      if (v > 0 && isfinite(v))
        (void)tn_dev_set_speed(d->dev, d->ch[i], 1.1 * v);
    }
  }
  /* Bus servos power up limp (Dynamixel torque off): switch them on after
   * reading where they are, so they hold that pose until the soft start
   * moves them. */
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (d->active && (tn_dev_caps(d->dev) & TN_DEV_CAP_TORQUE))
      (void)tn_dev_set_torque(d->dev, -1, 1);
  }
  tn_ns wd = (tn_ns)s->cfg.safety.watchdog_ms * TN_NS_PER_MS;
  for (int k = 0; k < s->nd; k++) {
    dev_state *d = &s->ds[k];
    if (!d->active || wd <= 0 ||
        !(tn_dev_caps(d->dev) & TN_DEV_CAP_WATCHDOG))
      continue;
    int rc = tn_dev_arm_watchdog(d->dev, wd);
    d->st.watchdog = rc == 0 ? 1 : rc;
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
  if (prc != 0)
    return TN_EIO;
  s->res.rt_active = rt;
  s->started = 1;
  return 0;
}

void tn_stream_request_stop(tn_stream *s) {
  if (s)
    s->stop_req = 1;
}

int tn_stream_wait(tn_stream *s, tn_stream_result *res) {
  if (!s || !s->started)
    return TN_ESTATE;
  if (!s->joined) {
    pthread_join(s->th, NULL);
    s->joined = 1;
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      /* The devices' own watchdogs only guard a running stream: a held
       * pose must not drop when the host goes quiet afterwards. */
      if (d->st.watchdog == 1 && (!d->st.faulted || d->active))
        (void)tn_dev_arm_watchdog(d->dev, 0);
    }
    tn_stream_result *r = &s->res;
    r->end = s->end;
    r->duration_s = (double)(s->last_tick - s->t0) * 1e-9;
    if (r->duration_s < 0)
      r->duration_s = 0;
    r->soft_start_s = s->soft_s;
    r->stop_s = s->stop_t0 ? (double)(s->last_tick - s->stop_t0) * 1e-9 : 0;
    if (s->cfg.safety.stop == TN_STREAM_STOP_RELAX && s->stop_t0)
      r->stop_settled = 1;
    r->late_p50_ns = hist_pct(s, 0.50, r->late_max_ns);
    r->late_p99_ns = hist_pct(s, 0.99, r->late_max_ns);
    r->cpu_mean_us = r->ticks ? s->cpu_sum_us / (double)r->ticks : 0;
    for (int j = 0; j < s->nj; j++)
      s->jst[j].track_rms_rad =
          s->jst[j].track_n
              ? sqrt(s->track_sq[j] / (double)s->jst[j].track_n)
              : 0;
    for (int k = 0; k < s->nd; k++) {
      dev_state *d = &s->ds[k];
      tn_dev_stats_get(d->dev, &d->st.dev);
      tn_link_stats ls;
      tn_link_stats_get(tn_dev_link_const(d->dev), &ls);
      double dur = r->duration_s > 0 ? r->duration_s : 1;
      d->st.tx_bytes_per_s = (double)ls.bytes_tx / dur;
      d->st.rx_bytes_per_s = (double)ls.bytes_rx / dur;
    }
    switch (s->end) {
    case TN_STREAM_END_DONE:
      r->status = 0;
      if (r->msg[0] == '\0')
        snprintf(r->msg, sizeof r->msg, "played to the end");
      break;
    case TN_STREAM_END_STOPPED:
      r->status = TN_EINTR;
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
