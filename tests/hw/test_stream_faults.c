/* The streamer under faults, on simulated time. Every case runs the real
 * streamer (its thread, limiter, budget, error accounting) against fake
 * devices written here (not the emulators, not the drivers): each fake
 * records every command it receives with the simulated time it arrived,
 * models a servo that follows its command (or is stalled, limp, silent,
 * lying), and spends simulated time on each transaction, honouring the
 * streamer's per-tick deadline the way a real driver must. The clock is a
 * tn_clock_manual shared by the stream and the fakes' links, so every run
 * is bit-for-bit the same however loaded the machine is; stalls are the
 * observe hook jumping the clock.
 *
 * What is asserted is what reached the fake device: the first command of a
 * joint whose start was unknown, every command-to-command step against the
 * joint's velocity limit, where the stop left each servo, which devices got
 * the stop, torque off, watchdog arming; and the result's status. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/clock.h"
#include "core/err.h"
#include "core/traj.h"
#include "hw/device.h"
#include "hw/link.h"
#include "hw/streamer.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180.0)
#define MAXW 20000
#define MAXCH 8
#define assert_near(a, b, tol)                                                 \
  do {                                                                         \
    double a_ = (a), b_ = (b);                                                 \
    if (!(fabs(a_ - b_) <= (tol))) {                                           \
      fprintf(stderr, "%s = %.12g, expected %.12g (+-%g)\n", #a, a_, b_,      \
              (double)(tol));                                                  \
      fail();                                                                  \
    }                                                                          \
  } while (0)

/* ---- the fake device ---------------------------------------------------- */

typedef struct fake fake;
struct fake {
  const char *name;
  unsigned caps;
  int n;
  tn_clock_manual *clk;
  tn_ns write_ns, read_ns, poll_ns, timeout_ns;
  /* the servo */
  double shaft[MAXCH];
  int holding;           /* torque (pulses) on */
  int powered_off_pos;   /* reads report no position until the first write
                            (a Maestro output that is off) */
  int written;
  tn_ns stall_at;        /* from then on the shafts stay where they are */
  tn_ns limp_at;         /* torque drops (a brown-out) */
  /* scripted trouble */
  tn_ns silent_from, silent_to; /* replies are lost (commands still act) */
  tn_ns deaf_from, deaf_to;     /* writes fail too (a cable pulled) */
  tn_ns gone_at;                /* the link is gone (USB unplugged) */
  int missing;                  /* never answers a ping */
  double drop_p;                /* each reply lost with this probability */
  double write_drop_p;          /* each write fails with this probability
                                   (a bridge whose buffer is full) */
  uint64_t rng;
  double (*lie)(fake *f, int ch, int call, double truth);
  int lie_calls;
  uint32_t bits; tn_ns bits_at; int bits_ch; /* status error bits */
  tn_ns read_slow_ns;           /* each channel's reply this late */
  /* what reached it */
  int nw;
  tn_ns wt[MAXW];
  double wa[MAXW][MAXCH];
  int reads, polls, pings, torque_on, torque_off, speeds;
  int wd_arms, wd_disarms;
  tn_ns wd_last;
  tn_ns first_write_t;
};

static fake *g_fakes[4];

static uint64_t rng_next(uint64_t *s) {
  uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

static fake *fk(tn_dev *d) { return *(fake **)tn_dev_priv(d); }

/* Spend ns of simulated time, never past the streamer's deadline: 0, or
 * TN_ETIMEOUT when the deadline came first (the clock is left there). */
static int spend(tn_dev *d, tn_ns ns) {
  fake *f = fk(d);
  tn_ns cap = tn_dev_deadline_get(d), t = f->clk->t + ns;
  if (cap && t > cap) {
    if (cap > f->clk->t)
      f->clk->t = cap;
    return TN_ETIMEOUT;
  }
  f->clk->t = t;
  return 0;
}

static int in(tn_ns t, tn_ns a, tn_ns b) { return a && t >= a && t < b; }

/* A reply that does not come costs the reply timeout. */
static int lost(tn_dev *d) {
  fake *f = fk(d);
  spend(d, f->timeout_ns);
  return tn_dev_fail(d, TN_ETIMEOUT, "%s: no reply", f->name);
}

static int replies(tn_dev *d) {
  fake *f = fk(d);
  tn_ns t = f->clk->t;
  if (f->gone_at && t >= f->gone_at)
    return TN_EGONE;
  if (in(t, f->silent_from, f->silent_to) || in(t, f->deaf_from, f->deaf_to))
    return lost(d);
  if (f->drop_p > 0 &&
      (double)(rng_next(&f->rng) >> 11) * 0x1.0p-53 < f->drop_p)
    return lost(d);
  return 0;
}

static int fk_open(tn_dev *d) {
  fake **pp = tn_dev_priv(d);
  const char *name = tn_dev_config(d)->name;
  for (int i = 0; i < 4; i++)
    if (g_fakes[i] && !strcmp(g_fakes[i]->name, name))
      *pp = g_fakes[i];
  if (!*pp)
    return TN_EINVAL;
  tn_dev_caps_set(d, (*pp)->caps);
  return 0;
}

static void physics(fake *f) {
  tn_ns t = f->clk->t;
  if (f->limp_at && t >= f->limp_at)
    f->holding = 0;
}

static int fk_write(tn_dev *d, const int *ch, const double *a, int n,
                    tn_ns move_ns) {
  (void)move_ns;
  fake *f = fk(d);
  tn_ns t = f->clk->t;
  if (f->gone_at && t >= f->gone_at)
    return TN_EGONE;
  if (in(t, f->deaf_from, f->deaf_to))
    return lost(d);
  if (f->write_drop_p > 0 &&
      (double)(rng_next(&f->rng) >> 11) * 0x1.0p-53 < f->write_drop_p)
    return lost(d);
  int rc = spend(d, f->write_ns);
  if (rc)
    return rc;
  physics(f);
  if (f->nw < MAXW) {
    f->wt[f->nw] = t;
    for (int i = 0; i < n; i++)
      f->wa[f->nw][ch ? ch[i] : i] = a[i];
    f->nw++;
  }
  if (!f->written)
    f->first_write_t = t;
  f->written = 1;
  if (!(f->caps & TN_DEV_CAP_TORQUE) && !(f->limp_at && t >= f->limp_at))
    f->holding = 1; /* pulses on */
  for (int i = 0; i < n; i++)
    if (f->holding && !(f->stall_at && t >= f->stall_at))
      f->shaft[ch ? ch[i] : i] = a[i];
  return 0;
}

static int fk_read(tn_dev *d, const int *ch, double *out, int n) {
  fake *f = fk(d);
  int rc = replies(d);
  if (rc)
    return rc;
  f->reads++;
  for (int i = 0; i < n; i++) {
    if (f->read_slow_ns && (rc = spend(d, f->read_slow_ns)) != 0)
      return tn_dev_fail(d, rc, "%s: channel %d answered too late", f->name,
                         i);
  }
  if ((rc = spend(d, f->read_ns)) != 0)
    return rc;
  physics(f);
  for (int i = 0; i < n; i++) {
    int c = ch ? ch[i] : i;
    double v = f->shaft[c];
    if (f->powered_off_pos && !f->written)
      v = (double)NAN;
    else if (f->lie)
      v = f->lie(f, c, f->lie_calls, v);
    out[i] = v;
  }
  f->lie_calls++;
  return 0;
}

static int fk_status(tn_dev *d, int ch, tn_dev_status *st) {
  fake *f = fk(d);
  int rc = replies(d);
  if (rc)
    return rc;
  if ((rc = spend(d, f->poll_ns)) != 0)
    return rc;
  physics(f);
  f->polls++;
  if (f->bits && f->clk->t >= f->bits_at && (ch < 0 || ch == f->bits_ch))
    st->error_bits = f->bits;
  st->torque = (f->caps & TN_DEV_CAP_TORQUE) ? f->holding : -1;
  return 0;
}

static int fk_ping(tn_dev *d, int id, tn_dev_info *info) {
  fake *f = fk(d);
  (void)info;
  f->pings++;
  if (f->missing)
    return lost(d);
  (void)id;
  return spend(d, f->poll_ns);
}

static int fk_torque(tn_dev *d, int ch, int on) {
  fake *f = fk(d);
  (void)ch;
  if (f->gone_at && f->clk->t >= f->gone_at)
    return TN_EGONE;
  if (in(f->clk->t, f->deaf_from, f->deaf_to))
    return lost(d);
  f->holding = on;
  if (on)
    f->torque_on++;
  else
    f->torque_off++;
  return spend(d, f->write_ns);
}

static int fk_speed(tn_dev *d, int ch, double v) {
  (void)ch;
  (void)v;
  fk(d)->speeds++;
  return 0;
}

static int fk_wd(tn_dev *d, tn_ns timeout_ns) {
  fake *f = fk(d);
  if (timeout_ns) {
    f->wd_arms++;
    f->wd_last = f->clk->t;
  } else {
    f->wd_disarms++;
  }
  return 0;
}

static int fk_wire(const tn_dev *d, int n, unsigned flags, tn_dev_wire *w) {
  (void)d;
  w->tx_bytes = (size_t)(4 + 3 * n);
  w->frames = 1;
  if (flags & TN_DEV_WIRE_READBACK) {
    w->rx_bytes = (size_t)(2 * n);
    w->replies = 1;
  }
  return 0;
}

static const char *fk_bit(int bit) {
  switch (bit) {
  case 0: return "overload";
  case 1: return "input voltage";
  case 4: return "a harmless note";
  default: return NULL;
  }
}

static const tn_dev_ops fake_ops = {
    .name = "fake",
    .description = "a test's servo controller",
    .caps = TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_SPEED |
            TN_DEV_CAP_TORQUE | TN_DEV_CAP_WATCHDOG | TN_DEV_CAP_PING |
            TN_DEV_CAP_BUS_IDS | TN_DEV_CAP_BATCH,
    .priv_size = sizeof(fake *),
    .max_id = 253,
    .max_batch = MAXCH,
    .max_frame = 64,
    .timeout_ms = 3,
    .open = fk_open,
    .set_torque = fk_torque,
    .write_targets = fk_write,
    .set_speed = fk_speed,
    .read_positions = fk_read,
    .read_status = fk_status,
    .error_bit_name = fk_bit,
    .fault_mask = 0x3, /* bit 4 is not a fault */
    .ping = fk_ping,
    .arm_watchdog = fk_wd,
    .wire = fk_wire,
};

/* ---- a rig of fakes ------------------------------------------------------- */

#define NJ 3
static const double PARK[NJ] = {10 * DEG, -5 * DEG, 0};
static const double VEL = 120 * DEG, ACC = 1000 * DEG;

typedef struct rig {
  tn_clock_manual clk;
  fake f[2];
  tn_dev *dev[2];
  tn_hw_device_config cfg[2];
  int nd;
  tn_stream_joint j[2 * NJ];
  tn_stream_device sd[2];
  tn_traj *traj;
  tn_stream_config c;
  tn_stream *s;
  tn_stream_result res;
  int rc;
  /* observe hook scripting */
  tn_ns stall_at, stall_ns;
  int stalled;
  tn_ns stop_at[2];
  volatile sig_atomic_t flag;
  int observe_sim;  /* report the fakes' shafts as the actual positions */
} rig;

static rig *g_rig;

static void observe(void *user, tn_ns now, double *pos) {
  rig *r = user;
  if (r->stall_at && !r->stalled && now >= r->stall_at) {
    r->stalled = 1;
    r->clk.t += r->stall_ns; /* the host was away */
  }
  for (int k = 0; k < 2; k++)
    if (r->stop_at[k] && now >= r->stop_at[k] && r->flag <= k)
      r->flag = (sig_atomic_t)(k + 1);
  if (r->observe_sim)
    for (int k = 0; k < r->nd; k++)
      for (int i = 0; i < NJ; i++)
        pos[k * NJ + i] = r->f[k].shaft[i];
}

/* A 3 s clip: each joint a sine of amplitude 30 deg (phase per joint),
 * slow enough for the limits, 100 frames a second. */
static tn_traj *sine_traj(double dur_s) {
  int nf = (int)(dur_s * 100) + 1;
  tn_traj *t;
  assert_int_equal(tn_traj_new(&t, NJ, nf, 0.01, NULL), 0);
  for (int f = 0; f < nf; f++)
    for (int j = 0; j < NJ; j++)
      tn_traj_set(t, f, j, 30 * DEG * sin(2 * M_PI * 0.5 * f * 0.01 + j));
  return t;
}

static void fake_init(fake *f, const char *name, unsigned caps,
                      tn_clock_manual *clk) {
  memset(f, 0, sizeof *f);
  f->name = name;
  f->caps = caps;
  f->n = NJ;
  f->clk = clk;
  f->write_ns = 200 * TN_NS_PER_US;
  f->read_ns = 500 * TN_NS_PER_US;
  f->poll_ns = 300 * TN_NS_PER_US;
  f->timeout_ns = 3 * TN_NS_PER_MS;
  f->rng = 12345;
  for (int i = 0; i < NJ; i++)
    f->shaft[i] = (i - 1) * 7 * DEG; /* where the figure was left */
}

#define CAPS_BUS                                                               \
  (TN_DEV_CAP_READ_POS | TN_DEV_CAP_READ_STATUS | TN_DEV_CAP_SPEED |          \
   TN_DEV_CAP_TORQUE | TN_DEV_CAP_WATCHDOG | TN_DEV_CAP_PING |                \
   TN_DEV_CAP_BUS_IDS | TN_DEV_CAP_BATCH)
/* A PWM board that can say nothing back (SSC-32-like). */
#define CAPS_PWM (TN_DEV_CAP_PING | TN_DEV_CAP_BATCH)

static void rig_init(rig *r, int nd, unsigned caps0, unsigned caps1,
                     double dur_s) {
  memset(r, 0, sizeof *r);
  g_rig = r;
  tn_clock_manual_init(&r->clk, 1000 * TN_NS_PER_S);
  r->nd = nd;
  static const char *const names[2] = {"front", "back"};
  static const char *const jn[2 * NJ] = {"a0", "a1", "a2", "b0", "b1", "b2"};
  for (int k = 0; k < nd; k++) {
    fake_init(&r->f[k], names[k], k ? caps1 : caps0, &r->clk);
    g_fakes[k] = &r->f[k];
  }
  for (int k = nd; k < 4; k++)
    g_fakes[k] = NULL;
  for (int k = 0; k < nd; k++)
    for (int i = 0; i < NJ; i++)
      r->j[k * NJ + i] = (tn_stream_joint){
          .name = jn[k * NJ + i],
          .lim = {-60 * DEG, 60 * DEG, VEL, ACC},
          .rest_rad = 0,
          .park_rad = PARK[i],
          .traj_index = i,
          .device = k,
          .channel = i};
  r->traj = sine_traj(dur_s);
  tn_stream_config_init(&r->c);
  r->c.traj = r->traj;
  r->c.joints = r->j;
  r->c.n_joints = nd * NJ;
  r->c.devices = r->sd;
  r->c.n_devices = nd;
  r->c.rate_hz = 50;
  r->c.clock = &r->clk.clock;
  r->c.safety.soft_start_s = 0.5;
  r->c.safety.watchdog_ms = 250;
  r->c.stop_flag = &r->flag;
  r->c.observe = observe;
  r->c.observe_user = r;
}

static void rig_open(rig *r) {
  tn_dev_channel ch[NJ];
  for (int i = 0; i < NJ; i++)
    ch[i] = (tn_dev_channel){i + 1, 0, 1000, -3000, 3000}; /* +-3 rad */
  for (int k = 0; k < r->nd; k++) {
    r->cfg[k] = (tn_hw_device_config){.name = r->f[k].name, .driver = "fake",
                                      .uri = "null:"};
    tn_link *l;
    tn_link_err le;
    assert_int_equal(tn_link_open("null:", NULL, 0, &l, &le), 0);
    tn_link_set_clock(l, &r->clk.clock);
    char msg[256];
    int rc = tn_dev_open_with(&fake_ops, &r->cfg[k], l, ch, NJ, &r->dev[k],
                              msg, sizeof msg);
    if (rc)
      fprintf(stderr, "open: %s\n", msg);
    assert_int_equal(rc, 0);
    r->sd[k].dev = r->dev[k];
  }
}

static void rig_run(rig *r) {
  char msg[512];
  int rc = tn_stream_new(&r->s, &r->c, msg, sizeof msg);
  if (rc)
    fprintf(stderr, "stream: %s\n", msg);
  assert_int_equal(rc, 0);
  r->rc = tn_stream_run(r->s, &r->res);
}

static void rig_free(rig *r) {
  tn_stream_free(r->s);
  for (int k = 0; k < r->nd; k++)
    tn_dev_close(r->dev[k]);
  tn_traj_free(r->traj);
  g_rig = NULL;
}

/* Every command the fake received: inside the limits, each step within the
 * joint's velocity over the ticks since the one before (one tick at the
 * stream's rate, more where a write was lost). */
static void check_steps(const fake *f, double dt) {
  for (int w = 0; w < f->nw; w++)
    for (int i = 0; i < NJ; i++) {
      double x = f->wa[w][i];
      if (!(x >= -60 * DEG - 1e-12 && x <= 60 * DEG + 1e-12)) {
        fprintf(stderr, "%s write %d ch %d: %g deg outside\n", f->name, w, i,
                x / DEG);
        fail();
      }
      double ticks =
          w > 0 ? fmax(1, round((double)(f->wt[w] - f->wt[w - 1]) * 1e-9 / dt))
                : 1;
      if (w > 0 && fabs(x - f->wa[w - 1][i]) > VEL * dt * ticks * (1 + 1e-9)) {
        fprintf(stderr, "%s write %d ch %d: step %g deg > %g\n", f->name, w,
                i, fabs(x - f->wa[w - 1][i]) / DEG, VEL * dt / DEG);
        fail();
      }
    }
}

/* ---- item 1: read-backs that cannot be true -------------------------------- */

/* Valid replies (CRC fine) with positions far outside the channel's range:
 * none is believed, every joint starts from its park pose, the first
 * command is exactly the park pose, nothing is faster than the limit, and
 * because read-back was asked the result is not a success. */
static double lie_far(fake *f, int ch, int call, double truth) {
  (void)f;
  (void)call;
  (void)truth;
  return 40.0 + ch; /* radians: 2300 deg */
}

static void test_lying_start(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 1.0);
  r.f[0].lie = lie_far;
  r.sd[0].readback_every = 1;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.n_start_failed, NJ);
  assert_int_equal(r.res.n_start_readback, 0);
  /* Four reads looked for two alike. */
  assert_true(r.f[0].lie_calls >= 4);
  for (int i = 0; i < NJ; i++) {
    assert_near(r.f[0].wa[0][i], PARK[i], 1e-12);
    tn_stream_joint_stats js;
    tn_stream_joint_stats_get(r.s, i, &js);
    assert_int_equal(js.start, TN_STREAM_START_FAILED);
  }
  check_steps(&r.f[0], 0.02);
  /* The lies go on while playing: rejected, and with no read-back to
   * believe for tracking_s the device is faulted (its polls answer, which
   * does not make its positions true). */
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_true(ds.readback_rejected > 0);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  assert_non_null(strstr(ds.fault_msg, "no read-back that could be believed"));
  assert_int_equal(r.rc, TN_ESAFETY);
  assert_false(r.res.complete);
  rig_free(&r);
}

/* One corrupted reply at start (a Maestro reply has no CRC: one bad byte
 * reads as -70 deg while the shaft is at 0): the second read disagrees, a
 * third agrees with it, and the soft start begins where the shaft is. */
static double lie_once(fake *f, int ch, int call, double truth) {
  (void)f;
  return call == 0 && ch == 0 ? -70 * DEG : truth;
}

static void test_corrupt_start_read(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 0.5);
  r.f[0].lie = lie_once;
  r.f[0].shaft[0] = 0;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.rc, 0);
  assert_int_equal(r.res.n_start_readback, NJ);
  tn_stream_joint_stats js;
  tn_stream_joint_stats_get(r.s, 0, &js);
  assert_int_equal(js.start, TN_STREAM_START_READBACK);
  assert_near(js.start_rad, 0, 1e-12);
  /* No park hold: every start was known. */
  assert_near(r.res.park_s, 0, 0);
  /* The first command is one tick of acceleration from the shaft, not a
   * step towards -70 deg. */
  assert_true(fabs(r.f[0].wa[0][0]) <= ACC * 0.02 * 0.02 + 1e-12);
  check_steps(&r.f[0], 0.02);
  rig_free(&r);
}

/* Reads that never agree (a wire that garbles every reply differently):
 * unknown, so park; without read-back asked that is a note, not a
 * failure. */
static double lie_noise(fake *f, int ch, int call, double truth) {
  (void)truth;
  (void)ch;
  (void)f;
  return (call % 2 ? 0.4 : -0.4) + 0.01 * (call % 7);
}

static void test_noisy_start_read(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 0.5);
  r.f[0].lie = lie_noise;
  rig_open(&r);
  /* lie only at start: switch it off once the thread runs (first write) */
  rig_run(&r);
  assert_int_equal(r.res.n_start_failed, NJ);
  for (int i = 0; i < NJ; i++)
    assert_near(r.f[0].wa[0][i], PARK[i], 1e-12);
  rig_free(&r);
}

/* A plausible start, then one read-back mid-play far from where the joint
 * could have got: rejected (not used for tracking, not a fault on its
 * own), and the commands do not notice. */
static double lie_mid(fake *f, int ch, int call, double truth) {
  (void)f;
  return call == 30 && ch == 1 ? truth + 50 * DEG : truth;
}

static void test_implausible_readback_rejected(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 1.0);
  r.f[0].lie = lie_mid;
  r.sd[0].readback_every = 1;
  rig_open(&r);
  rig_run(&r);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_int_equal(ds.readback_rejected, 1);
  assert_int_equal(ds.ticks_failed, 0); /* the retry read the truth */
  assert_int_equal(r.rc, 0);
  assert_true(r.res.complete);
  check_steps(&r.f[0], 0.02);
  rig_free(&r);
}

/* Reads that lie only at start (before the first command), then tell the
 * truth: the
 * joints start from their park pose and the show plays to the end; with
 * read-back asked the result is incomplete (the start could not be
 * established), without it a success. */
static double lie_at_start(fake *f, int ch, int call, double truth) {
  (void)call;
  return !f->written ? 40.0 + ch : truth;
}

static void test_start_unestablished(void **state) {
  (void)state;
  for (int asked = 0; asked < 2; asked++) {
    rig r;
    rig_init(&r, 1, CAPS_BUS, 0, 1.0);
    r.f[0].lie = lie_at_start;
    r.sd[0].readback_every = asked;
    rig_open(&r);
    rig_run(&r);
    assert_int_equal(r.res.end, TN_STREAM_END_DONE);
    assert_int_equal(r.res.n_start_failed, NJ);
    if (asked) {
      assert_false(r.res.complete);
      assert_int_equal(r.rc, TN_ESAFETY);
      assert_non_null(strstr(r.res.msg, "could not be read back"));
    } else {
      assert_true(r.res.complete);
      assert_int_equal(r.rc, 0);
    }
    check_steps(&r.f[0], 0.02);
    rig_free(&r);
  }
}

/* ---- item 2: servos without feedback ---------------------------------------- */

/* A PWM board: the first command of every joint is its park pose, sent
 * and held for park_s, then the soft start ramps from it; the simulated
 * servo jumps there at its own speed and the result says how fast. */
static void test_unknown_start_parks(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_PWM, 0, 1.0);
  r.c.safety.park_s = 0.3;
  r.observe_sim = 1;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.rc, 0);
  assert_int_equal(r.res.n_start_unknown, NJ);
  assert_int_equal(r.res.n_start_failed, 0);
  assert_near(r.res.park_s, 0.3, 0);
  /* 0.3 s at 50 Hz: 15 ticks of exactly the park pose. */
  for (int w = 0; w < 15; w++)
    for (int i = 0; i < NJ; i++)
      assert_near(r.f[0].wa[w][i], PARK[i], 1e-12);
  assert_true(fabs(r.f[0].wa[16][0] - PARK[0]) > 0 ||
              fabs(r.f[0].wa[20][0] - PARK[0]) > 0);
  check_steps(&r.f[0], 0.02);
  for (int i = 0; i < NJ; i++) {
    tn_stream_joint_stats js;
    tn_stream_joint_stats_get(r.s, i, &js);
    assert_int_equal(js.start, TN_STREAM_START_NO_READBACK);
    /* The fake shaft jumped from (i-1)*7 deg to park within one tick. */
    double jump = fabs(PARK[i] - (i - 1) * 7 * DEG);
    if (jump > 0)
      assert_true(js.first_move_rad_s >= jump / 0.03);
  }
  /* No read-back, no presence check possible? It pings: checked. */
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_int_equal(ds.check, 1);
  assert_int_equal(ds.reach, TN_STREAM_REACH_COMMANDED);
  rig_free(&r);
}

/* An output that reports no position (a Maestro channel that is off) is
 * unknown too, but not a failed read-back. */
static void test_output_off_is_unknown(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS & ~(unsigned)TN_DEV_CAP_TORQUE, 0, 0.5);
  r.f[0].powered_off_pos = 1;
  r.sd[0].readback_every = 1;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.n_start_unknown, NJ);
  assert_int_equal(r.res.n_start_failed, 0);
  assert_int_equal(r.rc, 0);
  tn_stream_joint_stats js;
  tn_stream_joint_stats_get(r.s, 2, &js);
  assert_int_equal(js.start, TN_STREAM_START_OFF);
  rig_free(&r);
}

/* ---- item 3: the faulted device gets its stop --------------------------------- */

/* Two boards; "front" stops answering at 1.0 s for 0.5 s (its commands
 * still act, as on a bus whose return line broke). Under on_fault stop
 * and stop ramp_to_rest, BOTH boards ramp to rest: the faulted one keeps
 * getting the stop's commands, and, once it answers again, the read-back
 * confirms it arrived. */
static void faulted_gets_stop(tn_stream_stop how) {
  rig r;
  rig_init(&r, 2, CAPS_BUS, CAPS_BUS, 3.0);
  r.sd[0].readback_every = 1;
  r.c.safety.stop = how;
  r.f[0].silent_from = r.clk.t + (tn_ns)(1.5 * 1e9);
  r.f[0].silent_to = r.f[0].silent_from + (tn_ns)(0.5 * 1e9);
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  assert_int_equal(r.rc, TN_ESAFETY);
  assert_non_null(strstr(r.res.msg, "device 'front' fault"));
  tn_stream_device_stats d0, d1;
  tn_stream_device_stats_get(r.s, 0, &d0);
  tn_stream_device_stats_get(r.s, 1, &d1);
  assert_int_equal(d0.faulted, 1);
  assert_int_equal(d1.faulted, 0);
  for (int k = 0; k < 2; k++) {
    fake *f = &r.f[k];
    check_steps(f, 0.02);
    if (how == TN_STREAM_STOP_RELAX) {
      assert_true(f->torque_off >= 1);
      continue;
    }
    /* The faulted board got commands after its fault, ending at rest (or
     * braked to a hold). */
    assert_true(f->wt[f->nw - 1] > r.f[0].silent_from + 100 * TN_NS_PER_MS);
    if (how == TN_STREAM_STOP_RAMP_TO_REST)
      for (int i = 0; i < NJ; i++)
        assert_near(f->wa[f->nw - 1][i], 0, 1e-12);
    /* Held still at the end. */
    for (int i = 0; i < NJ; i++)
      assert_near(f->wa[f->nw - 1][i], f->wa[f->nw - 2][i], 1e-12);
  }
  if (how != TN_STREAM_STOP_RELAX) {
    /* front answered again 0.5 s after going quiet: confirmed. */
    assert_int_equal(d0.reach, TN_STREAM_REACH_CONFIRMED);
    assert_int_equal(d1.reach, TN_STREAM_REACH_CONFIRMED);
    assert_true(r.res.stop_settled);
  }
  rig_free(&r);
}

static void test_faulted_device_gets_stop(void **state) {
  (void)state;
  faulted_gets_stop(TN_STREAM_STOP_RAMP_TO_REST);
  faulted_gets_stop(TN_STREAM_STOP_HOLD);
  faulted_gets_stop(TN_STREAM_STOP_RELAX);
}

/* A device that never answers again: its stop is still sent, and it is
 * reported as not reached. */
static void test_stop_not_reached(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 2, CAPS_BUS, CAPS_BUS, 3.0);
  r.sd[0].readback_every = 1;
  r.f[0].silent_from = r.clk.t + TN_NS_PER_S;
  r.f[0].silent_to = INT64_MAX;
  rig_open(&r);
  rig_run(&r);
  tn_stream_device_stats d0, d1;
  tn_stream_device_stats_get(r.s, 0, &d0);
  tn_stream_device_stats_get(r.s, 1, &d1);
  assert_int_equal(d0.reach, TN_STREAM_REACH_NOT_REACHED);
  assert_int_equal(d1.reach, TN_STREAM_REACH_CONFIRMED);
  for (int i = 0; i < NJ; i++)
    assert_near(r.f[0].wa[r.f[0].nw - 1][i], 0, 1e-12);
  assert_true(r.res.stop_s >= 0);
  rig_free(&r);
}

/* on_fault disable: the faulted board performs its own stop and is left
 * alone; the other plays to the end; the result is still not a success. */
static void test_disable_policy(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 2, CAPS_BUS, CAPS_BUS, 3.0);
  r.sd[0].readback_every = 1;
  r.c.safety.on_fault = TN_STREAM_FAULT_DISABLE;
  r.f[0].silent_from = r.clk.t + TN_NS_PER_S;
  r.f[0].silent_to = INT64_MAX;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_DONE);
  assert_false(r.res.complete);
  assert_int_equal(r.rc, TN_ESAFETY);
  tn_stream_device_stats d0;
  tn_stream_device_stats_get(r.s, 0, &d0);
  assert_int_equal(d0.disabled, 1);
  /* front ramped to rest long before back finished. */
  for (int i = 0; i < NJ; i++)
    assert_near(r.f[0].wa[r.f[0].nw - 1][i], 0, 1e-12);
  assert_true(r.f[0].wt[r.f[0].nw - 1] < r.f[1].wt[r.f[1].nw - 1] - TN_NS_PER_S);
  check_steps(&r.f[0], 0.02);
  check_steps(&r.f[1], 0.02);
  rig_free(&r);
}

/* ---- item 4: what the device says about itself ------------------------------------ */

static void test_device_error_bits(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 3.0);
  r.f[0].bits = 0x11; /* overload + a bit that is no fault */
  r.f[0].bits_ch = 2;
  r.f[0].bits_at = r.clk.t + TN_NS_PER_S;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_int_equal(ds.fault_code, TN_EDEVICE);
  assert_int_equal(ds.fault_bits, 0x1);
  assert_non_null(strstr(ds.fault_msg, "id 3 (a2) reports overload"));
  assert_null(strstr(ds.fault_msg, "harmless"));
  /* Found by the health poll within a poll period (10 Hz) of appearing. */
  assert_true(ds.fault_at_s < 1.0 - 0.02 + 0.5 + 0.15 + 0.12);
  rig_free(&r);
}

/* A brown-out: torque drops; the health poll sees the limp servo. */
static void test_limp_servo(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 3.0);
  r.f[0].limp_at = r.clk.t + (tn_ns)(1.2 * 1e9);
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_non_null(strstr(ds.fault_msg, "limp"));
  rig_free(&r);
}

/* A stalled servo: read-backs stay put while the commands go on; beyond
 * 20 deg for 0.25 s is a fault. */
static void test_tracking_fault(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 4.0);
  r.sd[0].readback_every = 1;
  r.f[0].stall_at = r.clk.t + (tn_ns)(1.5 * 1e9);
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_int_equal(ds.fault_code, TN_ESAFETY);
  assert_non_null(strstr(ds.fault_msg, "from its command for"));
  rig_free(&r);
}

/* ---- item 5: stalls ------------------------------------------------------------------ */

/* The host stops for 2 s mid-play (SIGSTOP, a swap storm). With the host
 * watchdog on, the stop runs to its end, every command within one tick's
 * step of the previous one, finishing at rest. */
static void test_stall_then_full_stop(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 4.0);
  r.stall_at = r.clk.t + (tn_ns)(1.8 * 1e9);
  r.stall_ns = 2 * TN_NS_PER_S;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_WATCHDOG);
  assert_true(r.res.stall_max_s >= 1.95);
  fake *f = &r.f[0];
  check_steps(f, 0.02);
  for (int i = 0; i < NJ; i++)
    assert_near(f->wa[f->nw - 1][i], 0, 1e-12);
  assert_true(r.res.stop_settled);
  /* The stop took as long as the limits need, not 2 ticks. */
  double far = 0;
  int w = 0;
  while (w < f->nw && f->wt[w] < r.stall_at)
    w++;
  for (int i = 0; i < NJ; i++)
    far = fmax(far, fabs(f->wa[w][i]));
  assert_true(r.res.stop_s >= tn_safety_move_time(far, VEL, ACC) - 0.05);
  /* The device watchdog may have expired meanwhile: re-armed. */
  assert_true(f->wd_arms >= 2);
  rig_free(&r);
}

/* Without the host watchdog, playback resumes where it paused: the whole
 * clip still plays, no command jumps, and the play phase is as long as the
 * clip (the stall is not skipped over). */
static void test_stall_resumes(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 2.0);
  r.c.safety.watchdog_ms = 0;
  r.stall_at = r.clk.t + TN_NS_PER_S;
  r.stall_ns = 3 * TN_NS_PER_S;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.rc, 0);
  assert_int_equal(r.res.end, TN_STREAM_END_DONE);
  check_steps(&r.f[0], 0.02);
  /* soft start 0.5 + 2 s of clip + the stall + the stop */
  assert_true(r.res.duration_s >= 0.5 + 2.0 + 3.0);
  rig_free(&r);
}

/* ---- item 6: a second stop request hurries, never abandons ------------------------------ */

static void test_second_stop_hurries(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 4.0);
  r.stop_at[0] = r.clk.t + (tn_ns)(1.3 * 1e9);
  r.stop_at[1] = r.stop_at[0] + 40 * TN_NS_PER_MS;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_STOPPED);
  assert_int_equal(r.rc, TN_EINTR);
  assert_true(r.res.stop_hurried);
  assert_true(r.res.stop_settled);
  fake *f = &r.f[0];
  check_steps(f, 0.02);
  /* Braked where it was instead of ramping to rest: at least one joint
   * ends away from rest, all at a standstill. */
  int away = 0;
  for (int i = 0; i < NJ; i++) {
    away |= fabs(f->wa[f->nw - 1][i]) > 1 * DEG;
    assert_near(f->wa[f->nw - 1][i], f->wa[f->nw - 2][i], 1e-12);
  }
  assert_true(away);
  rig_free(&r);
}

/* ---- item 7: nothing blocks past its tick ---------------------------------------------- */

/* Twenty replies that each come 45 ms late: capped at the tick. No wake-up
 * is later than one period plus the tick's own cap. */
static void test_slow_device_capped(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 1.0);
  r.sd[0].readback_every = 1;
  r.f[0].read_slow_ns = 45 * TN_NS_PER_MS;
  r.c.safety.max_errors = 1000;
  r.c.safety.error_rate = 1;
  rig_open(&r);
  rig_run(&r);
  fake *f = &r.f[0];
  /* Writes go out every 20 ms however slow the replies are (until the
   * stop has settled: then nothing moves, and the read-back that confirms
   * the arrival may take up to 100 ms). */
  tn_ns moving_until =
      f->first_write_t + (tn_ns)((r.res.duration_s - r.res.stop_s) * 1e9);
  int checked = 0;
  for (int w = 1; w < f->nw && f->wt[w] <= moving_until; w++, checked++)
    assert_true(f->wt[w] - f->wt[w - 1] <= 20 * TN_NS_PER_MS + 1);
  assert_true(checked > 40);
  assert_true(r.res.late_max_ns <= 2 * TN_NS_PER_MS);
  rig_free(&r);
}

/* ---- item 8: retries that happen, and an error budget over a window ------------------- */

/* 5 % of replies lost at random over 10 s with read-back every tick: the
 * retries save them, the show plays to the end, retries counted. */
static void test_drop_5_percent_plays(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 10.0);
  r.sd[0].readback_every = 1;
  r.f[0].drop_p = 0.05;
  rig_open(&r);
  rig_run(&r);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  if (r.rc)
    fprintf(stderr, "drop 5%%: %s\n", r.res.msg);
  assert_int_equal(r.rc, 0);
  assert_true(ds.retries > 10);
  assert_true(ds.read_errors > 10);
  assert_int_equal(ds.retries_skipped, 0);
  rig_free(&r);
}

/* 30 % of the writes fail (a bridge whose buffer is full): with the retry
 * 9 % of the ticks fail, seldom three in a row, but far more than 5 % of a
 * second's ticks: a fault by the window rule (this seed's run never has
 * three failures in a row first). */
static void test_error_window(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 10.0);
  r.f[0].write_drop_p = 0.3;
  r.c.safety.max_errors = 3;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_non_null(strstr(ds.fault_msg, "of the last 50 ticks failed"));
  check_steps(&r.f[0], 0.02);
  rig_free(&r);
}

/* At 10 Hz 5 % of a second is half a tick: the window rule never faults
 * on fewer failures than max_errors, so one failed write (its retry too)
 * is counted and the show goes on. */
static void test_error_window_low_rate(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 3.0);
  r.c.rate_hz = 10;
  r.sd[0].status_every = -1;
  r.f[0].deaf_from = r.clk.t + (tn_ns)(1.95 * 1e9);
  r.f[0].deaf_to = r.f[0].deaf_from + 60 * TN_NS_PER_MS;
  rig_open(&r);
  rig_run(&r);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  assert_int_equal(ds.ticks_failed, 1);
  assert_int_equal(ds.faulted, 0);
  assert_int_equal(r.rc, 0);
  rig_free(&r);
}

/* A lossy bus: 30 % of the replies lost, read-back every tick. Lost
 * read-backs are retried and counted, never three in a row for a quarter
 * of a second: the show plays to the end, the tracking still works on the
 * read-backs that came. */
static void test_lossy_replies_play_on(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 10.0);
  r.sd[0].readback_every = 1;
  r.f[0].drop_p = 0.3;
  rig_open(&r);
  rig_run(&r);
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(r.s, 0, &ds);
  if (r.rc)
    fprintf(stderr, "lossy: %s\n", r.res.msg);
  assert_int_equal(r.rc, 0);
  assert_true(ds.readbacks_failed > 10);
  assert_true(ds.retries > 100);
  assert_int_equal(ds.ticks_failed, 0);
  tn_stream_joint_stats js;
  tn_stream_joint_stats_get(r.s, 0, &js);
  assert_true(js.track_n > 300);
  rig_free(&r);
}

/* Read-backs that stop coming (the polls too): after tracking_s of
 * silence, a fault; the polls alone (no read-back asked) likewise. */
static void test_silent_replies_fault(void **state) {
  (void)state;
  for (int rb = 0; rb < 2; rb++) {
    rig r;
    rig_init(&r, 1, CAPS_BUS, 0, 4.0);
    r.sd[0].readback_every = rb;
    r.f[0].silent_from = r.clk.t + (tn_ns)(1.5 * 1e9);
    r.f[0].silent_to = INT64_MAX;
    rig_open(&r);
    rig_run(&r);
    assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
    tn_stream_device_stats ds;
    tn_stream_device_stats_get(r.s, 0, &ds);
    if (!strstr(ds.fault_msg, rb ? "no read-back" : "health poll"))
      fprintf(stderr, "silent (read-back %d): %s\n", rb, ds.fault_msg);
    assert_non_null(strstr(ds.fault_msg, rb ? "no read-back" : "health poll"));
    /* Seen once the silence has lasted tracking_s (0.25 s): the silence
     * starts 1.5 s after the clock's start, a little less after the first
     * tick (the checks and start reads came first); with polls only, the
     * first lost poll may come up to a poll period (0.1 s) later. */
    double silent_at = 1.5 - 0.1;
    if (ds.fault_at_s < silent_at + 0.25 ||
        ds.fault_at_s > 1.5 + 0.25 + (rb ? 0.04 : 0.14))
      fprintf(stderr, "silent rb %d: fault at %.3f s: %s\n", rb,
              ds.fault_at_s, ds.fault_msg);
    assert_true(ds.fault_at_s >= silent_at + 0.25);
    assert_true(ds.fault_at_s <= 1.5 + 0.25 + (rb ? 0.04 : 0.14));
    rig_free(&r);
  }
}

/* ---- item 9: a device that is not there ----------------------------------------------------- */

static void test_missing_device(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 2, CAPS_BUS, CAPS_PWM, 1.0);
  r.f[1].missing = 1;
  rig_open(&r);
  char msg[256];
  assert_int_equal(tn_stream_new(&r.s, &r.c, msg, sizeof msg), 0);
  int rc = tn_stream_start(r.s);
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_non_null(strstr(tn_stream_errmsg(r.s), "device 'back'"));
  /* Nothing was commanded to either device. */
  assert_int_equal(r.f[0].nw, 0);
  assert_int_equal(r.f[1].nw, 0);
  assert_int_equal(r.f[0].torque_on, 0);
  /* no_check skips it. */
  tn_stream_free(r.s);
  r.s = NULL;
  r.sd[1].no_check = 1;
  rig_run(&r);
  assert_int_equal(r.rc, 0);
  rig_free(&r);
}

/* A lost link during play faults at once, and no stop is hammered onto it. */
static void test_gone(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 2, CAPS_BUS, CAPS_BUS, 3.0);
  r.f[0].gone_at = r.clk.t + TN_NS_PER_S;
  rig_open(&r);
  rig_run(&r);
  assert_int_equal(r.res.end, TN_STREAM_END_FAULT);
  tn_stream_device_stats d0, d1;
  tn_stream_device_stats_get(r.s, 0, &d0);
  tn_stream_device_stats_get(r.s, 1, &d1);
  assert_int_equal(d0.fault_code, TN_EGONE);
  assert_int_equal(d0.reach, TN_STREAM_REACH_NOT_REACHED);
  assert_true(d0.write_errors <= 2);
  assert_int_equal(d1.reach, TN_STREAM_REACH_CONFIRMED);
  rig_free(&r);
}

/* Determinism: the same scenario twice gives the same commands at the same
 * simulated times. */
static void test_deterministic(void **state) {
  (void)state;
  static fake first;
  for (int run = 0; run < 2; run++) {
    rig r;
    rig_init(&r, 1, CAPS_BUS, 0, 2.0);
    r.sd[0].readback_every = 1;
    r.f[0].drop_p = 0.1;
    rig_open(&r);
    rig_run(&r);
    if (run == 0) {
      first = r.f[0];
    } else {
      assert_int_equal(first.nw, r.f[0].nw);
      for (int w = 0; w < first.nw; w++) {
        assert_int_equal(first.wt[w] - first.first_write_t,
                         r.f[0].wt[w] - r.f[0].first_write_t);
        for (int i = 0; i < NJ; i++)
          assert_true(first.wa[w][i] == r.f[0].wa[w][i]);
      }
    }
    rig_free(&r);
  }
}

static void test_low_rate_refused(void **state) {
  (void)state;
  rig r;
  rig_init(&r, 1, CAPS_BUS, 0, 1.0);
  rig_open(&r);
  r.c.rate_hz = 0.5;
  char msg[256];
  assert_int_equal(tn_stream_new(&r.s, &r.c, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "below 1 Hz"));
  rig_free(&r);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_lying_start),
      cmocka_unit_test(test_corrupt_start_read),
      cmocka_unit_test(test_noisy_start_read),
      cmocka_unit_test(test_implausible_readback_rejected),
      cmocka_unit_test(test_start_unestablished),
      cmocka_unit_test(test_unknown_start_parks),
      cmocka_unit_test(test_output_off_is_unknown),
      cmocka_unit_test(test_faulted_device_gets_stop),
      cmocka_unit_test(test_stop_not_reached),
      cmocka_unit_test(test_disable_policy),
      cmocka_unit_test(test_device_error_bits),
      cmocka_unit_test(test_limp_servo),
      cmocka_unit_test(test_tracking_fault),
      cmocka_unit_test(test_stall_then_full_stop),
      cmocka_unit_test(test_stall_resumes),
      cmocka_unit_test(test_second_stop_hurries),
      cmocka_unit_test(test_slow_device_capped),
      cmocka_unit_test(test_drop_5_percent_plays),
      cmocka_unit_test(test_error_window),
      cmocka_unit_test(test_error_window_low_rate),
      cmocka_unit_test(test_lossy_replies_play_on),
      cmocka_unit_test(test_silent_replies_fault),
      cmocka_unit_test(test_missing_device),
      cmocka_unit_test(test_gone),
      cmocka_unit_test(test_deterministic),
      cmocka_unit_test(test_low_rate_refused),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
