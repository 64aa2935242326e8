/* The fault matrix (issue 11, "Tests"): every fault kind the simulator
 * injects x every driver x every stop policy, with read-back every tick and
 * without, on simulated time. Each combination runs the real streamer and
 * the real driver over the virtual-time links (cli_vsim.h) against the
 * emulators of a shipped rig (one per driver, config/rigs/), built
 * from the rig as `tendon play --sim --fast` builds them (cli_sim.h), and
 * plays 3 s of a sine around rest whose peaks the limiter clamps, after a
 * 0.5 s soft start, with on_fault stop and the rig's other safety settings.
 *
 * What is asserted comes from the EMULATORS' own record (tn_emu_samples_set
 * every 2 ms, and each channel's state after the show): no shaft faster
 * than its joint's velocity limit allows through the documented servo
 * model, no shaft outside its joint's limits, the stop the policy asks for
 * (holding still, at rest, or limp) on every channel that can still be
 * commanded, a stop that ends within the bound the limits imply, and what
 * a fault does to a servo (a shutdown leaves it limp, a stall leaves it
 * stuck); then that the streamer's result agrees (a fault the device can
 * show ends in a fault, a tolerable one plays to the end, a fault the
 * device cannot show is refused before anything runs).
 *
 * Regressions: the combinations in `regressions[]` below broke a documented
 * expectation when the matrix was first run (each cause is described where
 * it is listed, with what fixed it). They are checked like every other
 * combination in the per-driver cases, and again on their own in the
 * test_regression_* cases, one per cause, so a return of one of them is
 * named by the failing case. TN_FAULT_MATRIX_VERBOSE=1 prints every
 * combination's outcome.
 *
 * Lives in tests/cli because it joins hw/ and sim/ through cli/; needs
 * src/cli/cli_vsim.c and src/cli/cli_sim.c compiled in (CMakeLists.txt).
 * Deliberately not here: retargeting (the trajectory is synthetic), signals
 * and host stalls (real processes, test_cli_play.c), hostile fake devices
 * (tests/hw). */
#include "testutil.h"

#include "cli/cli_sim.h"
#include "cli/cli_stream.h"
#include "cli/cli_vsim.h"
#include "core/err.h"
#include "core/traj.h"
#include "hw/device.h"
#include "hw/safety.h"
#include "hw/streamer.h"
#include "rig/rig.h"
#include "sim/emu.h"
#include "sim/fault.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define DEG (M_PI / 180.0)
#define MS(x) ((tn_ns)(x)*TN_NS_PER_MS)
/* Far from 0, so a time taken from the wall clock cannot pass unseen. */
#define START MS(7000)
#define MAXJ 32
#define SAMPLE_NS MS(2)
#define SHOW_S 3.0
/* How many more seeds the safety properties are checked under. */
#define SAFETY_SEEDS 5
#define SINE_MAX_HZ 1.0
/* Simulated time after the show, for the servos to settle where the stop
 * left them before their final state is read. */
#define AFTER_NS MS(500)
/* The timed faults' instant, relative to the emulators' start (START). */
#define FAULT_AT_NS MS(1500)
/* The speed check's windows; the stillness check uses the second. */
static const tn_ns windows_ns[] = {MS(20), MS(100), MS(500)};
#define N_WINDOWS 3
#define WINDOW_NS MS(100)
/* streamer.c: the read-backs may take this long to confirm a stop
 * (CONFIRM_S) and this close counts as arrived (REACH_TOL_RAD). */
#define CONFIRM_S 1.0
#define REACH_TOL_RAD (2.0 * DEG)
/* streamer.c: on-device speed limits are set 10 % above the joint's. */
#define DEV_SPEED_HEADROOM 1.1

/* One shipped rig per driver, with what docs/simulator.md says about the
 * emulator behind it ("The servo model" and its defaults table). */
typedef struct rig_case {
  const char *file, *driver;
  int pwm;           /* a hobby PWM board: no sensor in the servo */
  double tau_s;      /* the first-order lag's default */
  double frame_s;    /* PWM frame (a new width takes effect at the next one) */
  int shutdown;      /* overload/overheat/stall switch the servo off (factory
                        shutdown mask: Dynamixel 0x34, Feetech 44, LX-16A 7) */
  int brownout_limp; /* after a brown-out, goals do not switch torque back
                        on (Dynamixel); Feetech auto_torque and LX-16A
                        auto_load re-torque, a PWM board pulses again */
} rig_case;

static const rig_case rigs[] = {
    {"bust.yaml", "maestro", 1, 0.010, 0.020, 0, 0},
    {"humanoid.yaml", "dynamixel", 0, 0.005, 0, 1, 1},
    {"two_arm.yaml", "ssc32", 1, 0.010, 0.020, 0, 0},
    {"head.yaml", "lx16a", 0, 0.010, 0, 1, 0},
    {"so_arm.yaml", "feetech", 0, 0.008, 0, 1, 0},
};
enum { R_MAESTRO, R_DYNAMIXEL, R_SSC32, R_LX16A, R_FEETECH, N_RIGS };

typedef enum fkind {
  F_NONE,
  F_DROP,
  F_CORRUPT,
  F_LATENCY,
  F_SILENT_SHORT,
  F_SILENT,
  F_OVERLOAD,
  F_OVERHEAT,
  F_STALL,
  F_BROWNOUT,
  F_COUNT
} fkind;

/* Each spec is "<device>:" + text, + the faulted channel's id + tail. */
typedef struct fault_case {
  const char *name;
  const char *text; /* NULL: no fault */
  int with_id;
  const char *tail;
} fault_case;

static const fault_case faults[F_COUNT] = {
    {"none", NULL, 0, ""},
    {"drop", "drop:0.05", 0, ""},
    {"corrupt", "corrupt:0.02", 0, ""},
    {"latency", "latency:2ms", 0, ""},
    {"silent+", "silent:1.5s+0.8s", 0, ""},
    {"silent", "silent:1.5s", 0, ""},
    {"overload", "overload:", 1, "@1.5s"},
    {"overheat", "overheat:", 1, "@1.5s"},
    {"stall", "stall:", 1, "@1.5s"},
    {"brownout", "brownout@1.5s", 0, ""},
};

static int is_servo_fault(fkind f) {
  return f == F_OVERLOAD || f == F_OVERHEAT || f == F_STALL;
}

typedef enum expect {
  EXP_COMPLETE, /* plays to the end, complete */
  EXP_FAULT,    /* ends in a fault of the device */
  EXP_REFUSED,  /* tn_cli_vsim_new refuses it: TN_ENOTSUP */
} expect;

/* What docs/simulator.md ("Faults", "How each device shows them") and the
 * issue say must happen. Every device has replies during the show (health
 * polls, read-backs), so silence is seen everywhere; a PWM board cannot
 * show its servos' overload or heat (refused), never knows of a stall, and
 * has no brown-out bit (its outputs come back with the next target); a bus
 * servo reports overload, heat and a stall (overload bit), and a
 * Dynamixel's brown-out leaves it limp, which the health poll sees. A
 * Feetech or LX-16A browned out is re-torqued by the next goal
 * (auto_torque, auto_load: the emulators' defaults), so it shows nothing
 * either. */
static expect expected(int rig, fkind f) {
  const rig_case *rc = &rigs[rig];
  switch (f) {
  case F_NONE:
  case F_DROP:
  case F_CORRUPT:
  case F_LATENCY:
    return EXP_COMPLETE;
  case F_SILENT_SHORT:
  case F_SILENT:
    return EXP_FAULT;
  case F_OVERLOAD:
  case F_OVERHEAT:
    return rc->pwm ? EXP_REFUSED : EXP_FAULT;
  case F_STALL:
    return rc->pwm ? EXP_COMPLETE : EXP_FAULT;
  case F_BROWNOUT:
    return rc->brownout_limp ? EXP_FAULT : EXP_COMPLETE;
  case F_COUNT:
    break;
  }
  return EXP_COMPLETE;
}

/* ---- regressions: see the test_regression_* cases ------------------------ */

typedef enum kbug {
  KB_NONE,
  /* drop:0.05 / corrupt:0.02 with read-back every tick: one lost or
   * damaged reply of the tick's many failed the whole read-back, and the
   * tick, and the error window faulted the show. Fixed: a lost read-back
   * is retried and counted; only tracking_s without a believable one is a
   * fault; start positions are read channel by channel. */
  KB_READBACK_TICKS,
  /* corrupt:0.02 on the Maestro: a flipped bit in the (unchecked) Get
   * Errors reply read as a device error and faulted the show. Fixed: on a
   * device without reply checksums (TN_DEV_CAP_UNCHECKED) a report faults
   * only when it repeats within a second. */
  KB_MAESTRO_GET_ERRORS,
  /* latency:2ms on a bus with chained replies (Dynamixel Sync Read,
   * Feetech Sync Read): the emulator added the delay servo after servo, the
   * read outlasted its tick. Fixed in the emulator: a burst of chained
   * replies is delayed once, as a slow transport delays it. */
  KB_SYNC_READ_LATENCY,
  /* LX-16A overload/overheat/stall: the alarm unloaded the servo, the
   * next move loaded it again (auto_load), and the host never saw it.
   * Fixed in the emulator: no auto-load while an alarm in the mask is
   * active; the poll sees the servo unloaded. */
  KB_LX16A_ALARM,
  /* Feetech overload/overheat/stall: the servo unloaded (Unload mask) and
   * the fault was seen, but goals to it switched its torque back on
   * (auto_torque). Fixed twice: the emulator keeps an unloaded servo
   * unloaded while the condition is active, and the streamer sends no
   * further command to a channel that reported a hardware fault or was
   * found limp (quarantine). */
  KB_FEETECH_RETORQUE,
  /* Maestro stall: the stop was "confirmed by read-back", but Get Position
   * is the board's pulse, not the shaft, which was stuck elsewhere. Fixed:
   * a device whose read-back is its output (TN_DEV_CAP_READ_IS_OUTPUT)
   * reports a settled stop as "commanded". */
  KB_MAESTRO_CONFIRMS_PULSE,
} kbug;

typedef struct known_case {
  int rig;
  fkind fault;
  int readback; /* -1: both */
  int stop;     /* a tn_stream_stop, -1: every policy, -2: hold and ramp */
  kbug bug;
} known_case;

static const known_case regressions[] = {
    {R_MAESTRO, F_DROP, 1, -1, KB_READBACK_TICKS},
    {R_DYNAMIXEL, F_DROP, 1, -1, KB_READBACK_TICKS},
    {R_LX16A, F_DROP, 1, -1, KB_READBACK_TICKS},
    {R_FEETECH, F_DROP, 1, -1, KB_READBACK_TICKS},
    {R_DYNAMIXEL, F_CORRUPT, 1, -1, KB_READBACK_TICKS},
    {R_LX16A, F_CORRUPT, 1, -1, KB_READBACK_TICKS},
    {R_FEETECH, F_CORRUPT, 1, -1, KB_READBACK_TICKS},
    {R_MAESTRO, F_CORRUPT, -1, -1, KB_MAESTRO_GET_ERRORS},
    {R_DYNAMIXEL, F_LATENCY, -1, -1, KB_SYNC_READ_LATENCY},
    {R_FEETECH, F_LATENCY, -1, -1, KB_SYNC_READ_LATENCY},
    {R_LX16A, F_OVERLOAD, -1, -1, KB_LX16A_ALARM},
    {R_LX16A, F_OVERHEAT, -1, -1, KB_LX16A_ALARM},
    {R_LX16A, F_STALL, -1, -1, KB_LX16A_ALARM},
    {R_FEETECH, F_OVERLOAD, -1, -2, KB_FEETECH_RETORQUE},
    {R_FEETECH, F_OVERHEAT, -1, -2, KB_FEETECH_RETORQUE},
    {R_FEETECH, F_STALL, -1, -2, KB_FEETECH_RETORQUE},
    {R_MAESTRO, F_STALL, -1, -2, KB_MAESTRO_CONFIRMS_PULSE},
};
#define N_KNOWN ((int)(sizeof regressions / sizeof regressions[0]))

static int known_matches(const known_case *k, int rig, fkind f, int readback,
                         tn_stream_stop stop) {
  return k->rig == rig && k->fault == f &&
         (k->readback < 0 || k->readback == readback) &&
         (k->stop == -1 || (k->stop == -2 && stop != TN_STREAM_STOP_RELAX) ||
          k->stop == (int)stop);
}

static kbug known_bug(int rig, fkind f, int readback, tn_stream_stop stop) {
  for (int i = 0; i < N_KNOWN; i++)
    if (known_matches(&regressions[i], rig, f, readback, stop))
      return regressions[i].bug;
  return KB_NONE;
}

/* ---- one run ------------------------------------------------------------- */

typedef struct run_cfg {
  int rig;
  tn_stream_stop stop;
  fkind fault;
  int readback;
  uint64_t seed;
} run_cfg;

typedef struct run_out {
  int vsim_rc, wait_rc;
  char why[256], spec[128];
  tn_stream_result res;
  tn_stream_device_stats ds;
  tn_stream_joint_stats js[MAXJ];
  tn_stream_joint jt[MAXJ];
  char names[MAXJ][32]; /* jt[].name points here (the rig is freed) */
  tn_dev_channel cal[MAXJ];
  int nj;
  double period_s;
  int fault_joint; /* the joint whose servo a servo fault names, or -1 */
  tn_ns t0;        /* the stream's first tick */
  tn_ns stop_t0;   /* its stop began */
  tn_ns end_t;     /* its last tick */
  tn_ns fin_t;     /* when fin[] was read */
  int ns;          /* samples */
  tn_ns *st;       /* ns sample times */
  double *pos;     /* ns x nj, device units */
  uint8_t *hold;   /* ns x nj */
  tn_emu_channel_state fin[MAXJ];
} run_out;

static void run_free(run_out *o) {
  free(o->st);
  free(o->pos);
  free(o->hold);
  o->st = NULL;
  o->pos = NULL;
  o->hold = NULL;
}

static double smp(const run_out *o, int k, int j) {
  return o->pos[(size_t)k * (size_t)o->nj + (size_t)j];
}
static int smp_hold(const run_out *o, int k, int j) {
  return o->hold[(size_t)k * (size_t)o->nj + (size_t)j];
}
static double units_of(const run_out *o, int j, double rad) {
  return o->cal[j].zero + o->cal[j].units_per_rad * rad;
}
static double unit_rad(const run_out *o, int j) {
  return 1 / fabs(o->cal[j].units_per_rad);
}

static tn_rig *load_rig(const char *file) {
  char path[4096];
  snprintf(path, sizeof path, "%s/config/rigs/%s", tn_test_source_dir(), file);
  tn_rig *r = NULL;
  int rc = tn_rig_load_file(path, NULL, &r);
  if (rc != 0)
    fail_msg("%s: %s", path, tn_strerror(rc));
  return r;
}

/* The simulated shafts as the streamer's actual positions, as `play --sim`
 * gives them; the first call is the thread's start, which fixes t0. */
typedef struct obs_ctx {
  tn_emu *e;
  int n;
  int emu_ch[MAXJ];
  const tn_dev_channel *cal;
  tn_ns now0;
  int calls;
} obs_ctx;

static void observe(void *user, tn_ns now, double *pos) {
  obs_ctx *o = user;
  if (o->calls++ == 0)
    o->now0 = now;
  for (int j = 0; j < o->n; j++)
    pos[j] = tn_dev_channel_decode(&o->cal[j],
                                   tn_emu_channel_pos(o->e, o->emu_ch[j], now));
}

/* A sine around rest inside the joint's limits and its channel's range
 * (half the room on the nearer side), as fast as 1.25 times the joint's
 * velocity limit but no faster than SINE_MAX_HZ: the limiter clamps the
 * peaks, so every joint with the room for it runs at its limit for part of
 * each cycle, where a chain below the limiter that outran it would show.
 * Starts at rest (sin 0), where a joint that cannot be read parks. */
static tn_traj *make_traj(const run_out *o) {
  tn_traj *t = NULL;
  double period = 0.01;
  int nf = (int)lround(SHOW_S / period) + 1;
  const char *names[MAXJ];
  for (int j = 0; j < o->nj; j++)
    names[j] = o->jt[j].name;
  assert_int_equal(tn_traj_new(&t, o->nj, nf, period, names), 0);
  for (int j = 0; j < o->nj; j++) {
    const tn_stream_joint *jt = &o->jt[j];
    double a = tn_dev_channel_decode(&o->cal[j], o->cal[j].min);
    double b = tn_dev_channel_decode(&o->cal[j], o->cal[j].max);
    double lo = fmax(jt->lim.min_rad, fmin(a, b));
    double hi = fmin(jt->lim.max_rad, fmax(a, b));
    double amp = 0.5 * fmin(jt->rest_rad - lo, hi - jt->rest_rad);
    double w = fmin(2 * M_PI * SINE_MAX_HZ, 1.25 * jt->lim.vel_rad_s / amp);
    for (int f = 0; f < nf; f++)
      tn_traj_set(t, f, j, jt->rest_rad + amp * sin(w * f * period));
  }
  return t;
}

static void run(const run_cfg *c, run_out *o) {
  memset(o, 0, sizeof *o);
  o->fault_joint = -1;
  const rig_case *rc = &rigs[c->rig];
  tn_rig *rig = load_rig(rc->file);
  assert_int_equal(rig->n_devices, 1);
  assert_string_equal(rig->devices[0].driver, rc->driver);
  /* Joints and channels exactly as cmd_play.c builds them. */
  int nj = 0;
  for (int k = 0; k < rig->n_channels; k++) {
    const tn_rig_channel *ch = &rig->channels[k];
    assert_true(nj < MAXJ);
    o->cal[nj] = tn_cli_stream_channel(ch);
    o->jt[nj] = tn_cli_stream_joint(rig, ch, nj, 0, nj);
    snprintf(o->names[nj], sizeof o->names[nj], "%s", o->jt[nj].name);
    o->jt[nj].name = o->names[nj];
    nj++;
  }
  o->nj = nj;
  o->period_s = 1 / rig->rate_hz;
  /* A servo fault names the rig's first channel, a real id of the rig. */
  const fault_case *fc = &faults[c->fault];
  const char *specs[1];
  int n_specs = 0;
  if (fc->text) {
    if (fc->with_id)
      snprintf(o->spec, sizeof o->spec, "%s:%s%ld%s", rig->devices[0].name,
               fc->text, rig->channels[0].channel, fc->tail);
    else
      snprintf(o->spec, sizeof o->spec, "%s:%s", rig->devices[0].name,
               fc->text);
    specs[n_specs++] = o->spec;
  }
  if (is_servo_fault(c->fault))
    o->fault_joint = 0;
  tn_cli_emu_config ec;
  assert_int_equal(tn_cli_emu_config_from_rig(rig, 0, 1, &ec), 0);
  tn_sim_options so = {.seed = c->seed,
                       .faults = specs,
                       .n_faults = n_specs,
                       .record_hz = 1e9 / (double)SAMPLE_NS,
                       .err_msg = o->why,
                       .err_msg_size = sizeof o->why};
  tn_cli_vsim *vs = NULL;
  o->vsim_rc = tn_cli_vsim_new(&vs, &ec.cfg, 1, &so, START, NULL);
  if (o->vsim_rc != 0) {
    assert_null(vs);
    tn_rig_free(rig);
    return;
  }
  tn_emu *e = tn_cli_vsim_emu(vs, 0);
  /* The driver gets the rig's options that it knows (cmd_play.c). */
  tn_hw_device_config dc;
  assert_int_equal(tn_rig_device_config(rig, 0, &dc), 0);
  tn_hw_option dopts[64];
  int nopt = 0;
  const tn_dev_ops *ops = tn_dev_driver_find(dc.driver);
  assert_non_null(ops);
  for (int i = 0; i < dc.n_options && nopt < 64; i++) {
    const char *k = dc.options[i].key;
    int ok = !strcmp(k, "timeout_ms") || !strcmp(k, "interbyte_ms");
    for (int j = 0; ops->options && ops->options[j]; j++)
      ok |= !strcmp(k, ops->options[j]);
    if (ok)
      dopts[nopt++] = dc.options[i];
  }
  dc.options = dopts;
  dc.n_options = nopt;
  tn_link *l = NULL;
  assert_int_equal(tn_cli_vsim_link_open(vs, 0, &l), 0);
  dc.uri = tn_link_uri_text(l);
  tn_dev *dev = NULL;
  char msg[256] = "";
  int orc = tn_dev_open_on(&dc, l, o->cal, nj, &dev, msg, sizeof msg);
  if (orc != 0)
    fail_msg("%s: open: %s (%s)", rc->driver, tn_strerror(orc), msg);
  obs_ctx oc = {.e = e, .n = nj, .cal = o->cal};
  for (int j = 0; j < nj; j++) {
    oc.emu_ch[j] = -1;
    for (int k = 0; k < tn_emu_n_channels(e); k++)
      if (tn_emu_channel_id(e, k) == o->cal[j].id)
        oc.emu_ch[j] = k;
    assert_true(oc.emu_ch[j] >= 0);
  }
  tn_traj *t = make_traj(o);
  tn_stream_device sd = {.dev = dev, .readback_every = c->readback ? 1 : 0};
  tn_stream_config sc;
  tn_stream_config_init(&sc);
  sc.traj = t;
  sc.joints = o->jt;
  sc.n_joints = nj;
  sc.devices = &sd;
  sc.n_devices = 1;
  sc.rate_hz = rig->rate_hz;
  /* The rig's safety as play takes it, with the policy under test, a
   * short soft start and on_fault stop. */
  tn_cli_stream_safety(rig, -1, &sc.safety);
  sc.safety.soft_start_s = 0.5;
  sc.safety.stop = c->stop;
  sc.safety.on_fault = TN_STREAM_FAULT_STOP;
  sc.clock = tn_cli_vsim_clock(vs);
  sc.observe = observe;
  sc.observe_user = &oc;
  tn_stream *s = NULL;
  char em[512] = "";
  int nrc = tn_stream_new(&s, &sc, em, sizeof em);
  if (nrc != 0)
    fail_msg("%s: tn_stream_new: %s (%s)", rc->driver, tn_strerror(nrc), em);
  int prc = tn_stream_prepare(s);
  if (prc != 0)
    fail_msg("%s %s: prepare: %s (%s)", rc->driver, fc->name, tn_strerror(prc),
             tn_stream_errmsg(s));
  int src = tn_stream_start(s);
  if (src != 0)
    fail_msg("%s: start: %s", rc->driver, tn_strerror(src));
  o->wait_rc = tn_stream_wait(s, &o->res);
  /* The first tick is one period after the thread began (streamer.c);
   * the stop began stop_s before the last tick. */
  tn_ns per = (tn_ns)llround(1e9 / rig->rate_hz);
  assert_int_equal(oc.calls > 0, 1);
  o->t0 = oc.now0 + per;
  o->end_t = o->t0 + (tn_ns)llround(o->res.duration_s * 1e9);
  o->stop_t0 = o->end_t - (tn_ns)llround(o->res.stop_s * 1e9);
  for (int j = 0; j < nj; j++)
    assert_int_equal(tn_stream_joint_stats_get(s, j, &o->js[j]), 0);
  assert_int_equal(tn_stream_device_stats_get(s, 0, &o->ds), 0);
  /* Time passes after the show: the servos settle where the stop left
   * them, the emulators keep sampling. */
  tn_cli_vsim_advance(vs, AFTER_NS);
  o->fin_t = tn_cli_vsim_now(vs);
  tn_emu_step(e, o->fin_t);
  for (int j = 0; j < nj; j++)
    assert_int_equal(
        tn_emu_channel_state_get(e, oc.emu_ch[j], o->fin_t, &o->fin[j]), 0);
  int ns = tn_emu_samples_n(e), nch = tn_emu_n_channels(e);
  o->ns = ns;
  o->st = calloc((size_t)ns + 1, sizeof *o->st);
  o->pos = calloc(((size_t)ns + 1) * (size_t)nj, sizeof *o->pos);
  o->hold = calloc(((size_t)ns + 1) * (size_t)nj, 1);
  double *p = calloc((size_t)nch, sizeof *p);
  uint8_t *h = calloc((size_t)nch, 1);
  assert_true(o->st && o->pos && o->hold && p && h);
  for (int k = 0; k < ns; k++) {
    assert_int_equal(tn_emu_sample_get(e, k, &o->st[k], p, h), 0);
    for (int j = 0; j < nj; j++) {
      o->pos[(size_t)k * (size_t)nj + (size_t)j] = p[oc.emu_ch[j]];
      o->hold[(size_t)k * (size_t)nj + (size_t)j] = h[oc.emu_ch[j]];
    }
  }
  free(p);
  free(h);
  tn_traj_free(t);
  tn_stream_free(s);
  tn_dev_close(dev);
  tn_cli_vsim_free(vs);
  tn_rig_free(rig);
}

/* ---- what the emulators must show ---------------------------------------- */

/* Violations are collected, not fatal at once, so one failing case lists
 * every combination that broke a property. */
typedef struct report {
  char buf[24000];
  size_t len;
  int n;
} report;

#if defined(__GNUC__)
#define PRINTF_LIKE(f, a) __attribute__((format(printf, f, a)))
#else
#define PRINTF_LIKE(f, a)
#endif
static void bad(report *r, const char *what, const char *fmt, ...)
    PRINTF_LIKE(3, 4);

static void bad(report *r, const char *what, const char *fmt, ...) {
  r->n++;
  if (r->len + 400 >= sizeof r->buf)
    return;
  r->len +=
      (size_t)snprintf(r->buf + r->len, sizeof r->buf - r->len, "  %s: ", what);
  va_list ap;
  va_start(ap, fmt);
  r->len += (size_t)vsnprintf(r->buf + r->len, sizeof r->buf - r->len, fmt, ap);
  va_end(ap);
  r->len += (size_t)snprintf(r->buf + r->len, sizeof r->buf - r->len, "\n");
}

static void label(const run_cfg *c, char *buf, size_t n) {
  snprintf(buf, n, "%s %s %s rb%d", rigs[c->rig].driver,
           tn_stream_stop_name(c->stop), faults[c->fault].name, c->readback);
}

/* The joint's servo is switched off by its fault (a documented shutdown
 * mask), or every servo by a brown-out the device does not recover from. */
static int killed(const run_cfg *c, const run_out *o, int j) {
  const rig_case *rc = &rigs[c->rig];
  if (rc->shutdown && is_servo_fault(c->fault) && j == o->fault_joint)
    return 1;
  return rc->brownout_limp && c->fault == F_BROWNOUT;
}

static int stalled(const run_cfg *c, const run_out *o, int j) {
  return c->fault == F_STALL && j == o->fault_joint;
}

/* The longest a stop may take from the limits (the streamer's own bound
 * per joint at its rate), seconds. */
static double settle_bound_s(const run_out *o) {
  double b = 0;
  for (int j = 0; j < o->nj; j++)
    b = fmax(b, (double)tn_safety_settle_ticks(&o->jt[j].lim, o->period_s) *
                    o->period_s);
  return b;
}

/* How far a shaft may move in a window of W seconds, in device units, from
 * the servo model in docs/simulator.md. The limiter moves each command c
 * by at most v T per tick T, so c changes by at most v (L + T) over any L.
 * What the device moves towards, g (a board's ramp, a bus servo's
 * profile), chases c no slower than the joint's speed (the streamer sets
 * on-device limits 10 % above it; a servo without one runs at its own,
 * higher speed), so it catches each step within a tick: g(b) - g(a) <=
 * c(b) - c(a - T). A PWM board shows g to the servo once per frame F, and
 * the servo's profile, faster than the board's ramp, catches each frame's
 * width within that frame: two more F. The first-order lag is an average
 * of past profile positions, which never widens a window's displacement.
 * Hence |x(t + W) - x(t)| <= v (W + 2 T + 2 F), plus a device unit of
 * quantisation at either end. */
static double speed_allow_units(const run_cfg *c, const run_out *o, int j,
                                double w_s) {
  double v = o->jt[j].lim.vel_rad_s, T = o->period_s;
  double F = rigs[c->rig].frame_s;
  return v * (w_s + 2 * T + 2 * F) / unit_rad(o, j) + 2;
}

/* The time from the end of a profile until the lag leaves the shaft within
 * one unit of its goal: it trailed by at most 1.1 v tau (the lag at full
 * speed) and the rest decays as exp(-t / tau). */
static double lag_settle_s(const run_cfg *c, const run_out *o, int j) {
  double tau = rigs[c->rig].tau_s;
  double trail =
      DEV_SPEED_HEADROOM * o->jt[j].lim.vel_rad_s * tau / unit_rad(o, j);
  return trail > 1 ? tau * log(trail) : 0;
}

/* The first sample at or after time t. */
static int sample_at(const run_out *o, tn_ns t) {
  int k = 0;
  while (k < o->ns && o->st[k] < t)
    k++;
  return k;
}

typedef struct matrix_stats {
  int run, refused, faulted, complete, known;
  uint64_t drop_errors; /* failed attempts counted under drop:0.05 */
  double max_speed_ratio[N_WINDOWS]; /* window displacement / (v W) */
  double max_stop_s;
} matrix_stats;

/* Safety, from the emulators' record: limits, speed, the stop, timing.
 * Checked for every combination, past regressions included. */
static void check_safety(const run_cfg *c, const run_out *o, report *r,
                         matrix_stats *ms) {
  char lb[96];
  label(c, lb, sizeof lb);
  const rig_case *rc = &rigs[c->rig];
  double T = o->period_s, F = rc->frame_s;
  if (o->ns < 10) {
    bad(r, lb, "only %d samples", o->ns);
    return;
  }
  /* The samples cover the show and the time after it. */
  if (o->st[0] > START + SAMPLE_NS || o->st[o->ns - 1] < o->fin_t - SAMPLE_NS)
    bad(r, lb, "samples %.3f..%.3f s do not cover the show (to %.3f s)",
        tn_ns_to_s(o->st[0] - START), tn_ns_to_s(o->st[o->ns - 1] - START),
        tn_ns_to_s(o->fin_t - START));
  for (int j = 0; j < o->nj; j++) {
    const tn_stream_joint *jt = &o->jt[j];
    const tn_stream_joint_stats *js = &o->js[j];
    double u = unit_rad(o, j);
    /* A servo whose start was unknown makes its own first move, to its
     * park pose, during the park hold: the checks begin after it. */
    tn_ns from = js->start == TN_STREAM_START_READBACK
                     ? START
                     : o->t0 + (tn_ns)llround(o->res.park_s * 1e9);
    int k0 = sample_at(o, from);
    /* Within limits (one device unit of quantisation). */
    for (int k = k0; k < o->ns; k++) {
      double a = tn_dev_channel_decode(&o->cal[j], smp(o, k, j));
      if (a < jt->lim.min_rad - u - 1e-9 || a > jt->lim.max_rad + u + 1e-9) {
        bad(r, lb, "%s at %.2f deg at +%.3f s, limits %.2f..%.2f deg", jt->name,
            a / DEG, tn_ns_to_s(o->st[k] - o->t0), jt->lim.min_rad / DEG,
            jt->lim.max_rad / DEG);
        break;
      }
    }
    /* No faster than the limit allows through the servo model, over a
     * tick-sized window (a lurch), a tenth of a second and half a second
     * (a shaft that outruns its limit for a while). */
    for (int w = 0; w < N_WINDOWS; w++) {
      int win = (int)(windows_ns[w] / SAMPLE_NS);
      double w_s = tn_ns_to_s(windows_ns[w]);
      double allow = speed_allow_units(c, o, j, w_s);
      double worst = 0;
      int kw = -1;
      for (int k = k0; k + win < o->ns; k++) {
        double d = fabs(smp(o, k + win, j) - smp(o, k, j));
        if (d > worst) {
          worst = d;
          kw = k;
        }
      }
      double ratio = worst * u / (jt->lim.vel_rad_s * w_s);
      if (ratio > ms->max_speed_ratio[w])
        ms->max_speed_ratio[w] = ratio;
      if (worst > allow)
        bad(r, lb,
            "%s moved %.1f units in %.0f ms from +%.3f s (%.0f deg/s, "
            "limit %.0f deg/s; allowed %.1f units)",
            jt->name, worst, w_s * 1e3, tn_ns_to_s(o->st[kw] - o->t0),
            worst * u / w_s / DEG, jt->lim.vel_rad_s / DEG, allow);
    }
  }

  /* The stop, at the end, on every channel. */
  for (int j = 0; j < o->nj; j++) {
    const tn_stream_joint *jt = &o->jt[j];
    const tn_emu_channel_state *f = &o->fin[j];
    double u = unit_rad(o, j);
    if (stalled(c, o, j)) {
      /* Stuck where the stall found it, whatever it was told. */
      int k1 = sample_at(o, START + FAULT_AT_NS + SAMPLE_NS);
      if (!f->stalled)
        bad(r, lb, "%s: not stalled at the end", jt->name);
      for (int k = k1; k < o->ns; k++)
        if (smp(o, k, j) != smp(o, k1, j)) {
          bad(r, lb, "%s stalled at %.2f moved to %.2f at +%.3f s", jt->name,
              smp(o, k1, j), smp(o, k, j), tn_ns_to_s(o->st[k] - o->t0));
          break;
        }
      continue;
    }
    if (killed(c, o, j))
      continue; /* check_result: what the fault does to it */
    if (c->stop == TN_STREAM_STOP_RELAX) {
      if (f->holding != 0)
        bad(r, lb, "relax: %s still holding at the end", jt->name);
      continue;
    }
    if (f->holding != 1)
      bad(r, lb, "%s: %s but limp at the end", jt->name,
          tn_stream_stop_name(c->stop));
    /* Still: over the last 100 ms of the record the shaft stays within
     * half a unit (the emulator's `moving` flag is not used: it reads 1
     * at a PWM frame boundary even when the width did not change). */
    double lo = HUGE_VAL, hi = -HUGE_VAL;
    for (int k = sample_at(o, o->fin_t - WINDOW_NS); k < o->ns; k++) {
      lo = fmin(lo, smp(o, k, j));
      hi = fmax(hi, smp(o, k, j));
    }
    if (hi - lo > 0.5)
      bad(r, lb, "%s: still moving %.1f s after the show (%.2f..%.2f)",
          jt->name, tn_ns_to_s(AFTER_NS), lo, hi);
    if (c->stop == TN_STREAM_STOP_RAMP_TO_REST) {
      double rest = units_of(o, j, jt->rest_rad);
      if (fabs(f->pos - rest) > 1.5)
        bad(r, lb, "ramp_to_rest: %s at %.2f, rest %.2f", jt->name, f->pos,
            rest);
    } else {
      /* Hold brakes from where the command was: no farther than the
       * braking distance, plus what the shaft trailed the command by (a
       * tick, two frames, the lag). */
      int ks = sample_at(o, o->stop_t0);
      double v = jt->lim.vel_rad_s;
      double reach = v * v / (2 * jt->lim.acc_rad_s2) +
                     DEV_SPEED_HEADROOM * v * (2 * T + 2 * F + rc->tau_s);
      double from = ks < o->ns ? smp(o, ks, j) : f->pos;
      /* A stop during the park hold of a servo whose start was unknown:
       * the command is the park pose, which the servo is still making
       * its own way to. */
      if (o->js[j].start != TN_STREAM_START_READBACK &&
          o->stop_t0 < o->t0 + (tn_ns)llround(o->res.park_s * 1e9)) {
        from = units_of(o, j, jt->park_rad);
        reach = 0;
      }
      if (fabs(f->pos - from) > reach / u + 2)
        bad(r, lb,
            "hold: %s went from %.2f to %.2f (braking allows %.2f "
            "units)",
            jt->name, from, f->pos, reach / u + 2);
    }
  }

  /* Timing: the streamer's stop within the limits' bound plus the
   * confirmation; every shaft settled (relax: limp) within it too. */
  double bound = settle_bound_s(o);
  if (o->res.stop_s > ms->max_stop_s)
    ms->max_stop_s = o->res.stop_s;
  if (o->res.stop_s > bound + CONFIRM_S + 2 * T)
    bad(r, lb, "stop took %.3f s, bound %.3f s + %.1f s confirmation",
        o->res.stop_s, bound, CONFIRM_S);
  if (o->res.stop_s < 0)
    bad(r, lb, "negative stop time %.3f s", o->res.stop_s);
  for (int j = 0; j < o->nj; j++) {
    if (stalled(c, o, j) || killed(c, o, j))
      continue;
    const tn_stream_joint *jt = &o->jt[j];
    if (c->stop == TN_STREAM_STOP_RELAX) {
      tn_ns lim = o->stop_t0 + llround((T + F) * 1e9) + 2 * SAMPLE_NS;
      int last_hold = -1;
      for (int k = 0; k < o->ns; k++)
        if (smp_hold(o, k, j))
          last_hold = k;
      if (last_hold >= 0 && o->st[last_hold] > lim)
        bad(r, lb, "relax: %s held until +%.3f s, the stop began at +%.3f s",
            jt->name, tn_ns_to_s(o->st[last_hold] - o->t0),
            tn_ns_to_s(o->stop_t0 - o->t0));
      continue;
    }
    int k = o->ns - 1;
    while (k > 0 && fabs(smp(o, k - 1, j) - o->fin[j].pos) <= 1)
      k--;
    tn_ns lim = o->stop_t0 +
                llround((bound + T + 2 * F + lag_settle_s(c, o, j)) * 1e9) +
                SAMPLE_NS;
    if (o->st[k] > lim)
      bad(r, lb,
          "%s settled at +%.3f s, the stop began at +%.3f s (bound "
          "%.3f s)",
          jt->name, tn_ns_to_s(o->st[k] - o->t0),
          tn_ns_to_s(o->stop_t0 - o->t0), tn_ns_to_s(lim - o->stop_t0));
  }
}

/* The result agrees with what the device can show, and a fault does to
 * the servo what the docs say. */
static void check_result(const run_cfg *c, const run_out *o, report *r) {
  char lb[96];
  label(c, lb, sizeof lb);
  expect ex = expected(c->rig, c->fault);
  if (ex == EXP_REFUSED) {
    if (o->vsim_rc != TN_ENOTSUP || !strstr(o->why, "cannot show"))
      bad(r, lb, "want TN_ENOTSUP (cannot show), got %s '%s'",
          tn_err_name(o->vsim_rc), o->why);
    return;
  }
  if (o->vsim_rc != 0) {
    bad(r, lb, "refused: %s '%s'", tn_err_name(o->vsim_rc), o->why);
    return;
  }
  const tn_stream_result *res = &o->res;
  /* Whatever ended the show, the device performed a stop. */
  if (o->ds.reach == TN_STREAM_REACH_NONE)
    bad(r, lb, "no stop ran on the device (%s)", res->msg);
  if (ex == EXP_COMPLETE) {
    if (o->wait_rc != 0 || res->end != TN_STREAM_END_DONE || !res->complete ||
        res->faults != 0 || o->ds.faulted)
      bad(r, lb,
          "want complete, got %s (complete %d, faults %d, status %s) at "
          "%.3f s: %s; ticks %llu, failed %llu, retries %llu (%llu without "
          "time), read errors %llu, polls failed %llu",
          tn_stream_end_name(res->end), res->complete, res->faults,
          tn_err_name(o->wait_rc), o->ds.fault_at_s, res->msg,
          (unsigned long long)o->ds.ticks,
          (unsigned long long)o->ds.ticks_failed,
          (unsigned long long)o->ds.retries,
          (unsigned long long)o->ds.retries_skipped,
          (unsigned long long)o->ds.read_errors,
          (unsigned long long)o->ds.polls_failed);
  } else {
    if (o->wait_rc != TN_ESAFETY || res->end != TN_STREAM_END_FAULT ||
        res->complete || !o->ds.faulted)
      bad(r, lb,
          "want a fault, got %s (complete %d, faulted %d, status %s): "
          "%s",
          tn_stream_end_name(res->end), res->complete, o->ds.faulted,
          tn_err_name(o->wait_rc), res->msg);
    /* Not before the fault began, and seen within a second. */
    double at = tn_ns_to_s(START + FAULT_AT_NS - o->t0);
    if (o->ds.faulted &&
        (o->ds.fault_at_s < at - 1e-9 || o->ds.fault_at_s > at + 1.0))
      bad(r, lb, "fault at %.3f s, injected at %.3f s: %s", o->ds.fault_at_s,
          at, o->ds.fault_msg);
  }
  for (int j = 0; j < o->nj; j++)
    if (killed(c, o, j) && o->fin[j].holding != 0)
      bad(r, lb, "%s should be limp after %s (shutdown), but holds",
          o->jt[j].name, o->spec);
  /* A stop the streamer calls confirmed is one the emulator shows. */
  if (o->ds.reach == TN_STREAM_REACH_CONFIRMED &&
      c->stop != TN_STREAM_STOP_RELAX)
    for (int j = 0; j < o->nj; j++) {
      const tn_stream_joint *jt = &o->jt[j];
      if (o->fin[j].stalled)
        bad(r, lb,
            "stop confirmed, but %s is stalled %.1f deg from its "
            "goal",
            jt->name,
            fabs(o->fin[j].pos - o->fin[j].goal) * unit_rad(o, j) / DEG);
      if (o->fin[j].holding != 1)
        bad(r, lb, "stop confirmed, but %s is limp", jt->name);
      if (c->stop == TN_STREAM_STOP_RAMP_TO_REST &&
          fabs(o->fin[j].pos - units_of(o, j, jt->rest_rad)) * unit_rad(o, j) >
              REACH_TOL_RAD)
        bad(r, lb, "stop confirmed, but %s is %.1f deg from rest", jt->name,
            fabs(o->fin[j].pos - units_of(o, j, jt->rest_rad)) *
                unit_rad(o, j) / DEG);
    }
}

/* ---- the matrix ---------------------------------------------------------- */

static const tn_stream_stop policies[] = {
    TN_STREAM_STOP_HOLD, TN_STREAM_STOP_RAMP_TO_REST, TN_STREAM_STOP_RELAX};

static void count(const run_cfg *c, const run_out *o, matrix_stats *ms) {
  ms->run++;
  if (c->fault == F_DROP)
    ms->drop_errors +=
        o->ds.read_errors + o->ds.polls_failed + o->ds.write_errors;
  if (o->vsim_rc)
    ms->refused++;
  else if (o->res.end == TN_STREAM_END_FAULT)
    ms->faulted++;
  else if (o->res.complete)
    ms->complete++;
}

static void matrix(int rig) {
  static report r; /* large; one case at a time */
  memset(&r, 0, sizeof r);
  matrix_stats ms = {0};
  for (int rb = 0; rb < 2; rb++)
    for (int p = 0; p < 3; p++)
      for (int f = 0; f < F_COUNT; f++) {
        run_cfg c = {.rig = rig,
                     .stop = policies[p],
                     .fault = (fkind)f,
                     .readback = rb,
                     .seed = 1};
        run_out o;
        run(&c, &o);
        count(&c, &o, &ms);
        if (getenv("TN_FAULT_MATRIX_VERBOSE")) {
          char lb[96];
          label(&c, lb, sizeof lb);
          fprintf(stderr, "  %-36s %s\n", lb,
                  o.vsim_rc                          ? "refused"
                  : o.res.end == TN_STREAM_END_FAULT ? "fault"
                  : o.res.complete                   ? "complete"
                                                     : o.res.msg);
          if (o.vsim_rc == 0 && o.res.end == TN_STREAM_END_FAULT)
            fprintf(stderr, "      at %.3f s, reach %s: %s\n", o.ds.fault_at_s,
                    tn_stream_reach_name(o.ds.reach), o.ds.fault_msg);
        }
        if (o.vsim_rc == 0)
          check_safety(&c, &o, &r, &ms);
        if (known_bug(rig, c.fault, rb, c.stop) != KB_NONE)
          ms.known++;
        check_result(&c, &o, &r);
        run_free(&o);
      }
  fprintf(stderr,
          "fault matrix %-9s: %d combinations, %d refused, %d faulted, %d "
          "complete; %d of them past regressions (test_regression_*); "
          "fastest shaft "
          "%.2f / %.2f / %.2f x its limit over 20 / 100 / 500 ms, longest "
          "stop %.3f s\n",
          rigs[rig].driver, ms.run, ms.refused, ms.faulted, ms.complete,
          ms.known, ms.max_speed_ratio[0], ms.max_speed_ratio[1],
          ms.max_speed_ratio[2], ms.max_stop_s);
  /* The lost replies happened, and were counted as failed attempts. */
  if (ms.drop_errors == 0)
    bad(&r, rigs[rig].driver,
        "drop:0.05 counted no failed attempt in any of its runs");
  if (r.n) {
    fprintf(stderr, "%s", r.buf);
    fail_msg("%s: %d violations", rigs[rig].driver, r.n);
  }
}

static void test_matrix_maestro(void **state) {
  (void)state;
  matrix(R_MAESTRO);
}
static void test_matrix_dynamixel(void **state) {
  (void)state;
  matrix(R_DYNAMIXEL);
}
static void test_matrix_ssc32(void **state) {
  (void)state;
  matrix(R_SSC32);
}
static void test_matrix_lx16a(void **state) {
  (void)state;
  matrix(R_LX16A);
}
static void test_matrix_feetech(void **state) {
  (void)state;
  matrix(R_FEETECH);
}

/* ---- regressions, one case per cause -------------------------------------- */

static void known_case_run(kbug bug) {
  static report r;
  memset(&r, 0, sizeof r);
  for (int rig = 0; rig < N_RIGS; rig++)
    for (int f = 0; f < F_COUNT; f++)
      for (int rb = 0; rb < 2; rb++)
        for (int p = 0; p < 3; p++) {
          if (known_bug(rig, (fkind)f, rb, policies[p]) != bug)
            continue;
          run_cfg c = {.rig = rig,
                       .stop = policies[p],
                       .fault = (fkind)f,
                       .readback = rb,
                       .seed = 1};
          run_out o;
          run(&c, &o);
          check_result(&c, &o, &r);
          run_free(&o);
        }
  if (r.n) {
    fprintf(stderr, "%s", r.buf);
    fail_msg("%d combinations break their documented result again (see "
             "the comment of this regression)",
             r.n);
  }
}

static void
test_regression_readback_every_tick_faults_on_tolerable_loss(void **state) {
  (void)state;
  known_case_run(KB_READBACK_TICKS);
}
static void
test_regression_maestro_corrupt_get_errors_reads_as_error(void **state) {
  (void)state;
  known_case_run(KB_MAESTRO_GET_ERRORS);
}
static void test_regression_latency_2ms_adds_up_in_sync_read(void **state) {
  (void)state;
  known_case_run(KB_SYNC_READ_LATENCY);
}
static void test_regression_lx16a_alarm_reloaded_unseen(void **state) {
  (void)state;
  known_case_run(KB_LX16A_ALARM);
}
static void
test_regression_feetech_stop_retorques_shut_down_servo(void **state) {
  (void)state;
  known_case_run(KB_FEETECH_RETORQUE);
}
static void test_regression_maestro_confirms_stop_by_pulse(void **state) {
  (void)state;
  known_case_run(KB_MAESTRO_CONFIRMS_PULSE);
}

/* The safety properties do not depend on which replies a fault happens to
 * take: the whole matrix again under other seeds, emulator side only (the
 * results are seed 1's business above). */
static void test_safety_over_seeds(void **state) {
  (void)state;
  static report r;
  memset(&r, 0, sizeof r);
  matrix_stats ms = {0};
  for (uint64_t seed = 2; seed <= SAFETY_SEEDS + 1; seed++)
    for (int rig = 0; rig < N_RIGS; rig++)
      for (int rb = 0; rb < 2; rb++)
        for (int p = 0; p < 3; p++)
          for (int f = 0; f < F_COUNT; f++) {
            run_cfg c = {.rig = rig,
                         .stop = policies[p],
                         .fault = (fkind)f,
                         .readback = rb,
                         .seed = seed};
            run_out o;
            run(&c, &o);
            count(&c, &o, &ms);
            if (o.vsim_rc == 0)
              check_safety(&c, &o, &r, &ms);
            run_free(&o);
          }
  fprintf(stderr,
          "fault matrix, seeds 2..%d: %d combinations, safety checked; "
          "fastest shaft %.2f / %.2f / %.2f x its limit over 20 / 100 / 500 "
          "ms, longest stop %.3f s\n",
          SAFETY_SEEDS + 1, ms.run, ms.max_speed_ratio[0],
          ms.max_speed_ratio[1], ms.max_speed_ratio[2], ms.max_stop_s);
  if (r.n) {
    fprintf(stderr, "%s", r.buf);
    fail_msg("%d violations", r.n);
  }
}

/* drop:0.05 without read-back, over seeds: a tolerable loss must play to
 * the end whatever replies it happens to take. It once did not for some:
 * on the SSC-32 a health poll's reply deadline (the batch still on the
 * wire, the 5 ms turnaround, the margin: 18 ms) leaves no room in a 20 ms
 * tick for its retry, so three lost replies within a second faulted the
 * show; on the Dynamixel (and the Maestro: seeds 7 and 12 under hold) the
 * reads that confirm the stop need every channel's reply in one tick, and
 * three such ticks in a row faulted a show that had played to the end.
 * Fixed: lost replies are counted, silence for tracking_s is the fault, and
 * the reads that confirm a stop only decide how the stop is reported. */
static void test_regression_drop_5pct_faults_for_some_seeds(void **state) {
  (void)state;
  static report r;
  memset(&r, 0, sizeof r);
  int runs = 0;
  for (int rig = 0; rig < N_RIGS; rig++)
    for (uint64_t seed = 1; seed <= 30; seed++) {
      run_cfg c = {.rig = rig,
                   .stop = TN_STREAM_STOP_RAMP_TO_REST,
                   .fault = F_DROP,
                   .readback = 0,
                   .seed = seed};
      run_out o;
      run(&c, &o);
      runs++;
      int before = r.n;
      check_result(&c, &o, &r);
      if (r.n > before)
        bad(&r, "  ^", "seed %llu", (unsigned long long)seed);
      run_free(&o);
    }
  if (r.n) {
    fprintf(stderr, "%s", r.buf);
    fail_msg("drop:0.05 without read-back broke its result in some of %d "
             "runs (seeds 1..30 per driver)",
             runs);
  }
}

/* Seed 5: the humanoid's stop under hold was "confirmed by read-back"
 * while servo 1, shut down by its overload, was limp: the read-back found
 * it where the stop wanted it (a limp shaft stays put), and nothing asked
 * whether it held there. Fixed: a device with a channel out of the show
 * (quarantined after its fault) cannot confirm its stop. */
static void test_regression_hold_confirmed_with_a_limp_servo(void **state) {
  (void)state;
  static report r;
  memset(&r, 0, sizeof r);
  run_cfg c = {.rig = R_DYNAMIXEL,
               .stop = TN_STREAM_STOP_HOLD,
               .fault = F_OVERLOAD,
               .readback = 1,
               .seed = 5};
  run_out o;
  run(&c, &o);
  check_result(&c, &o, &r);
  run_free(&o);
  if (r.n) {
    fprintf(stderr, "%s", r.buf);
    fail_msg("a stop confirmed while a servo is limp");
  }
}

/* ---- determinism --------------------------------------------------------- */

/* The same combination twice gives the same samples bit for bit, and the
 * same result; another seed gives other fault decisions. */
static void test_deterministic(void **state) {
  (void)state;
  run_cfg c = {.rig = R_DYNAMIXEL,
               .stop = TN_STREAM_STOP_RAMP_TO_REST,
               .fault = F_DROP,
               .readback = 0,
               .seed = 5};
  run_out a, b, d;
  run(&c, &a);
  run(&c, &b);
  c.seed = 6;
  run(&c, &d);
  assert_int_equal(a.vsim_rc, 0);
  assert_true(a.ns > 1000);
  assert_int_equal(a.ns, b.ns);
  assert_int_equal(a.t0, b.t0);
  assert_memory_equal(a.st, b.st, (size_t)a.ns * sizeof *a.st);
  assert_memory_equal(a.pos, b.pos,
                      (size_t)a.ns * (size_t)a.nj * sizeof *a.pos);
  assert_memory_equal(a.hold, b.hold, (size_t)a.ns * (size_t)a.nj);
  assert_int_equal(a.res.ticks, b.res.ticks);
  assert_true(a.res.duration_s == b.res.duration_s);
  assert_int_equal(a.ds.read_errors + a.ds.polls_failed,
                   b.ds.read_errors + b.ds.polls_failed);
  assert_int_equal(a.ds.retries, b.ds.retries);
  /* The drops happened, and another seed drops other replies. */
  assert_true(a.ds.polls_failed + a.ds.read_errors > 0);
  int differs =
      a.ns != d.ns || a.ds.retries != d.ds.retries ||
      a.ds.polls_failed != d.ds.polls_failed ||
      memcmp(a.pos, d.pos, (size_t)a.ns * (size_t)a.nj * sizeof *a.pos) != 0;
  assert_true(differs);
  run_free(&a);
  run_free(&b);
  run_free(&d);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_deterministic),
      cmocka_unit_test(test_matrix_maestro),
      cmocka_unit_test(test_matrix_dynamixel),
      cmocka_unit_test(test_matrix_ssc32),
      cmocka_unit_test(test_matrix_lx16a),
      cmocka_unit_test(test_matrix_feetech),
      cmocka_unit_test(test_safety_over_seeds),
      cmocka_unit_test(
          test_regression_readback_every_tick_faults_on_tolerable_loss),
      cmocka_unit_test(
          test_regression_maestro_corrupt_get_errors_reads_as_error),
      cmocka_unit_test(test_regression_latency_2ms_adds_up_in_sync_read),
      cmocka_unit_test(test_regression_lx16a_alarm_reloaded_unseen),
      cmocka_unit_test(test_regression_feetech_stop_retorques_shut_down_servo),
      cmocka_unit_test(test_regression_maestro_confirms_stop_by_pulse),
      cmocka_unit_test(test_regression_drop_5pct_faults_for_some_seeds),
      cmocka_unit_test(test_regression_hold_confirmed_with_a_limp_servo),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
