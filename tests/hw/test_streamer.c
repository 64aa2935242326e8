/* Streamer, limiter and bus-budget tests. The limiter is checked on its own
 * with random targets; the streamer plays through the real Maestro driver
 * over a pty to a small responder that records every Set Target it decodes,
 * so the limits are checked on the bytes that reached the "device": every
 * command inside the position range, every step within vel * dt and every
 * second difference within acc * dt^2 (plus the rounding of one device
 * unit). Stops at random times from another thread, a device that goes
 * quiet, a pty that hangs up, a link that fails reads with CRC errors at a
 * set rate, and the budget refusal for 30 Dynamixel servos at 57600 baud. */
#include "../common/hwtest.c"

#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "core/traj.h"
#include "hw/budget.h"
#include "hw/device.h"
#include "hw/safety.h"
#include "hw/streamer.h"

#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#define DEG (M_PI / 180.0)
/* This cmocka has no assert_double_equal. */
#define assert_near(a, b, tol)                                                 \
  do {                                                                         \
    double a_ = (a), b_ = (b);                                                 \
    if (!(fabs(a_ - b_) <= (tol))) {                                           \
      fprintf(stderr, "%s = %.12g, expected %.12g (+-%g)\n", #a, a_, b_,      \
              (double)(tol));                                                  \
      fail();                                                                  \
    }                                                                          \
  } while (0)
#define MAXCMD 4096
#define NCH 3

/* ---- the limiter on its own -------------------------------------------- */

static void check_follower_run(tn_test_rng *rng, const tn_safety_limits *l,
                               double dt, int steps) {
  tn_safety_follower f;
  tn_safety_follower_init(&f, l, tn_test_rng_uniform(rng, l->min_rad,
                                                      l->max_rad));
  double x1 = f.x, x2 = f.x;
  double target = 0, tv = 0;
  for (int k = 0; k < steps; k++) {
    int kind = (int)(tn_test_rng_u64(rng) % 10);
    if (kind == 0) /* a jump, often far outside the range */
      target = tn_test_rng_uniform(rng, l->min_rad - 2, l->max_rad + 2);
    else if (kind == 1)
      target = (double)NAN;
    else if (kind == 2)
      tv = tn_test_rng_uniform(rng, -10, 10);
    else if (isfinite(target))
      target += tv * dt;
    tn_safety_follower_step(&f, l, target, tv, dt);
    assert_true(f.x >= l->min_rad && f.x <= l->max_rad);
    double v = (f.x - x1) / dt;
    assert_true(fabs(v) <= l->vel_rad_s * (1 + 1e-12));
    if (k >= 1) {
      double a = (f.x - 2 * x1 + x2) / (dt * dt);
      assert_true(fabs(a) <= l->acc_rad_s2 * (1 + 1e-6));
    }
    x2 = x1;
    x1 = f.x;
  }
}

static void test_limiter_random(void **state) {
  (void)state;
  tn_test_rng rng;
  for (int seed = 1; seed <= 60; seed++) {
    tn_test_rng_seed(&rng, (uint64_t)seed);
    tn_safety_limits l = {
        .min_rad = -tn_test_rng_uniform(&rng, 0.01, 2),
        .max_rad = tn_test_rng_uniform(&rng, 0.01, 2),
        .vel_rad_s = tn_test_rng_uniform(&rng, 0.1, 10),
        .acc_rad_s2 = tn_test_rng_uniform(&rng, 0.5, 100)};
    double dt = 1.0 / tn_test_rng_uniform(&rng, 20, 1000);
    check_follower_run(&rng, &l, dt, 3000);
  }
}

/* From full speed straight at a limit with the target beyond it: the
 * follower must brake in time and come to rest exactly on the limit. */
static void test_limiter_brakes_at_limit(void **state) {
  (void)state;
  tn_safety_limits l = {-1, 1, 4, 10};
  double dt = 0.01;
  tn_safety_follower f;
  tn_safety_follower_init(&f, &l, -1);
  int braked = 0;
  for (int k = 0; k < 400; k++) {
    unsigned fl = tn_safety_follower_step(&f, &l, 5, 0, dt);
    braked |= (fl & TN_SAFETY_BRAKE) != 0;
    assert_true(f.x <= 1);
  }
  assert_true(braked);
  assert_near(f.x, 1, 1e-12);
  assert_near(f.v, 0, 1e-9);
  /* Rest-to-rest over 2 rad at 4 rad/s, 10 rad/s^2: 2/4 + 4/10 = 0.9 s
   * (trapezoid), the follower's discrete version within two ticks. */
  assert_near(tn_safety_move_time(2, 4, 10), 0.9, 1e-12);
  tn_safety_follower_init(&f, &l, -1);
  int k = 0;
  while (k < 1000 && !(fabs(f.x - 1) < 1e-12 && fabs(f.v) < 1e-12)) {
    tn_safety_follower_step(&f, &l, 1, 0, dt);
    k++;
  }
  assert_true(k * dt >= 0.9 - 1e-9 && k * dt <= 0.9 + 2 * dt + 1e-9);
  assert_true(k <= tn_safety_settle_ticks(&l, dt));
}

/* A trajectory already inside the limits comes out unchanged (no lag). */
static void test_limiter_transparent(void **state) {
  (void)state;
  tn_safety_limits l = {-1, 1, 2, 20};
  double dt = 0.01, w = 2.0; /* 0.5 (1 - cos 2t): v <= 1, a <= 2 */
  tn_safety_follower f;
  tn_safety_follower_init(&f, &l, 0);
  for (int k = 1; k < 500; k++) {
    double t = k * dt;
    unsigned fl = tn_safety_follower_step(&f, &l, 0.5 * (1 - cos(w * t)),
                                          0.5 * w * sin(w * t), dt);
    assert_int_equal(fl, 0);
    assert_near(f.x, 0.5 * (1 - cos(w * t)), 1e-12);
  }
}

/* ---- sampling ------------------------------------------------------------ */

static void test_sample(void **state) {
  (void)state;
  /* x = t^3 at 0.1 s frames with exact velocities 3 t^2: the cubic Hermite
   * reproduces a cubic exactly, derivative included. */
  tn_traj *t;
  assert_int_equal(tn_traj_new(&t, 1, 11, 0.1, NULL), 0);
  assert_int_equal(tn_traj_alloc_vel(t), 0);
  for (int f = 0; f < 11; f++) {
    double x = f * 0.1;
    t->pos[f] = x * x * x;
    t->vel[f] = 3 * x * x;
  }
  double v;
  assert_near(tn_stream_sample(t, 0, 0.437, &v), 0.437 * 0.437 * 0.437,
                      1e-12);
  assert_near(v, 3 * 0.437 * 0.437, 1e-9);
  /* Clamped at the ends. */
  assert_near(tn_stream_sample(t, 0, 5, &v), 1, 1e-12);
  assert_near(v, 0, 0);
  assert_near(tn_stream_sample(t, 0, -1, NULL), 0, 0);
  /* Without velocities: Catmull-Rom; a straight line stays straight and
   * passes through every frame. */
  tn_free(t->vel);
  t->vel = NULL;
  for (int f = 0; f < 11; f++)
    t->pos[f] = 2 * f * 0.1 - 0.3;
  assert_near(tn_stream_sample(t, 0, 0.55, &v), 2 * 0.55 - 0.3, 1e-12);
  assert_near(v, 2, 1e-9);
  assert_near(tn_stream_sample(t, 0, 0.3, NULL), 0.3, 1e-12);
  tn_traj_free(t);
}

/* ---- a Maestro on the other side of a pty -------------------------------- */

typedef struct mdev {
  pthread_mutex_t mu;
  pthread_cond_t cv;
  size_t consumed;    /* bytes parsed, to know when all have arrived */
  int mute;           /* consume, never answer */
  int mute_after;     /* go quiet after this many commands on channel 0 */
  uint16_t pos[24];   /* what Get Position answers */
  int n[24];
  uint16_t cmd[24][MAXCMD];
  int off_after[24];  /* index of the first Set Target 0 (pulses off), -1 */
  int speed[24];      /* last Set Speed, -1 none */
  int speed_at[24];   /* Set Targets on that channel before it */
} mdev;

static void mdev_init(mdev *m, const uint16_t *initial) {
  memset(m, 0, sizeof *m);
  pthread_mutex_init(&m->mu, NULL);
  pthread_condattr_t ca;
  pthread_condattr_init(&ca);
  pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
  pthread_cond_init(&m->cv, &ca);
  pthread_condattr_destroy(&ca);
  for (int i = 0; i < 24; i++) {
    m->pos[i] = initial ? initial[i % NCH] : 0;
    m->off_after[i] = -1;
    m->speed[i] = -1;
  }
}

static size_t mdev_fn(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                      size_t cap, size_t *tx_len) {
  mdev *m = user;
  (void)cap;
  size_t need;
  switch (rx[0]) {
  case 0x84: case 0x87: case 0x89: need = 4; break;
  case 0x90: need = 2; break;
  case 0xA1: case 0x93: case 0xA2: need = 1; break;
  case 0x9F: need = n >= 2 ? 3 + 2 * (size_t)rx[1] : 2; break;
  default:
    pthread_mutex_lock(&m->mu);
    m->consumed++;
    pthread_cond_broadcast(&m->cv);
    pthread_mutex_unlock(&m->mu);
    return 1;
  }
  if (n < need)
    return 0;
  pthread_mutex_lock(&m->mu);
  m->consumed += need;
  pthread_cond_broadcast(&m->cv);
  if (rx[0] == 0x87 && rx[1] < 24) {
    m->speed[rx[1]] = rx[2] | (rx[3] << 7);
    m->speed_at[rx[1]] = m->n[rx[1]];
  } else if (rx[0] == 0x84 && rx[1] < 24) {
    int c = rx[1];
    uint16_t v = (uint16_t)(rx[2] | (rx[3] << 7));
    if (v == 0) {
      if (m->off_after[c] < 0)
        m->off_after[c] = m->n[c];
    } else {
      if (m->n[c] < MAXCMD)
        m->cmd[c][m->n[c]++] = v;
      m->pos[c] = v;
      if (m->mute_after > 0 && c == 0 && m->n[0] >= m->mute_after)
        m->mute = 1;
    }
  } else if (rx[0] == 0x90 && !m->mute && rx[1] < 24) {
    tx[0] = (uint8_t)(m->pos[rx[1]] & 0xFF);
    tx[1] = (uint8_t)(m->pos[rx[1]] >> 8);
    *tx_len = 2;
  } else if (rx[0] == 0xA1 && !m->mute) {
    tx[0] = tx[1] = 0;
    *tx_len = 2;
  } else if (rx[0] == 0x93 && !m->mute) {
    tx[0] = 0;
    *tx_len = 1;
  }
  pthread_mutex_unlock(&m->mu);
  return need;
}

#define UPD 30.0 /* quarter-microseconds per degree */
static const tn_dev_channel chans[NCH] = {
    {0, 6000, UPD / DEG, 3968, 8000},
    {1, 6100, -UPD / DEG, 3968, 8000},
    {2, 5900, UPD / DEG, 3968, 8000},
};
static const tn_hw_option mopts[] = {{"timeout_ms", "20"}};

typedef struct rigfix {
  tn_hwtest_pty *p;
  mdev m;
  tn_dev *dev;
  tn_hw_device_config cfg;
  tn_stream_joint joints[NCH];
  tn_traj *traj;
} rigfix;

/* A square-ish wave far beyond the limits, with jumps: the trajectory asks
 * for everything the limiter must refuse. */
static tn_traj *wild_traj(double dur_s, double period_s, uint64_t seed) {
  tn_test_rng rng;
  tn_test_rng_seed(&rng, seed);
  int nf = (int)(dur_s / period_s) + 1;
  tn_traj *t;
  assert_int_equal(tn_traj_new(&t, NCH, nf, period_s, NULL), 0);
  for (int j = 0; j < NCH; j++) {
    double v = 0;
    for (int f = 0; f < nf; f++) {
      if (f % 7 == 0)
        v = tn_test_rng_uniform(&rng, -90, 90) * DEG;
      tn_traj_set(t, f, j, v);
    }
  }
  return t;
}

static void rig_open(rigfix *r, const uint16_t *initial, double dur_s,
                     uint64_t seed) {
  memset(r, 0, sizeof *r);
  r->p = tn_hwtest_pty_open(115200);
  assert_non_null(r->p);
  mdev_init(&r->m, initial);
  assert_int_equal(tn_hwtest_responder_start(r->p, mdev_fn, &r->m), 0);
  r->cfg = (tn_hw_device_config){.name = "arms", .driver = "maestro",
                                 .uri = r->p->uri, .options = mopts,
                                 .n_options = 1};
  char msg[256];
  int rc = tn_dev_open(&r->cfg, chans, NCH, &r->dev, msg, sizeof msg);
  if (rc)
    fprintf(stderr, "open: %s\n", msg);
  assert_int_equal(rc, 0);
  static const char *const names[NCH] = {"a", "b", "c"};
  for (int j = 0; j < NCH; j++)
    r->joints[j] = (tn_stream_joint){
        .name = names[j],
        .lim = {-40 * DEG, (30 + 5 * j) * DEG, 200 * DEG, 2000 * DEG},
        .rest_rad = (j - 1) * 10 * DEG,
        .traj_index = j,
        .device = 0,
        .channel = j};
  r->traj = wild_traj(dur_s, 0.02, seed);
}

/* Wait (2 s deadline) until the responder has parsed every byte the host
 * sent, so the command record is complete. */
static void rig_sync(rigfix *r) {
  tn_link_stats ls;
  tn_link_stats_get(tn_dev_link_const(r->dev), &ls);
  struct timespec dl;
  clock_gettime(CLOCK_MONOTONIC, &dl);
  dl.tv_sec += 2;
  pthread_mutex_lock(&r->m.mu);
  while (r->m.consumed < ls.bytes_tx)
    if (pthread_cond_timedwait(&r->m.cv, &r->m.mu, &dl) != 0)
      break;
  size_t got = r->m.consumed;
  pthread_mutex_unlock(&r->m.mu);
  assert_int_equal(got, ls.bytes_tx);
}

static void rig_close(rigfix *r) {
  tn_dev_close(r->dev);
  tn_hwtest_responder_stop(r->p);
  tn_hwtest_pty_close(r->p);
  tn_traj_free(r->traj);
}

static void base_config(rigfix *r, tn_stream_config *c, tn_stream_device *dv,
                        double rate) {
  tn_stream_config_init(c);
  *dv = (tn_stream_device){.dev = r->dev};
  c->traj = r->traj;
  c->joints = r->joints;
  c->n_joints = NCH;
  c->devices = dv;
  c->n_devices = 1;
  c->rate_hz = rate;
  c->safety.soft_start_s = 0.1;
  c->safety.watchdog_ms = 0; /* a loaded CI host must not fail the test */
}

/* Device units of joint j at angle x, unrounded. */
static double units(int j, double x) {
  return chans[j].zero + chans[j].units_per_rad * x;
}

/* Every recorded command of channel j: inside the joint's range (one unit
 * of rounding), steps within vel*dt, second differences within acc*dt^2
 * (two units of rounding). Returns the count. */
static int check_commands(rigfix *r, int j, double dt) {
  rig_sync(r);
  const tn_stream_joint *jt = &r->joints[j];
  double upr = fabs(chans[j].units_per_rad);
  double lo = fmin(units(j, jt->lim.min_rad), units(j, jt->lim.max_rad));
  double hi = fmax(units(j, jt->lim.min_rad), units(j, jt->lim.max_rad));
  pthread_mutex_lock(&r->m.mu);
  int n = r->m.n[j];
  const uint16_t *u = r->m.cmd[j];
  for (int k = 0; k < n; k++) {
    if (!(u[k] >= lo - 0.5 && u[k] <= hi + 0.5)) {
      fprintf(stderr, "joint %d cmd %d: %u outside %g..%g\n", j, k, u[k], lo,
              hi);
      fail();
    }
    if (k >= 1) {
      double dv = fabs((double)u[k] - u[k - 1]);
      if (dv > jt->lim.vel_rad_s * dt * upr + 1) {
        fprintf(stderr, "joint %d cmd %d: step %g > %g\n", j, k, dv,
                jt->lim.vel_rad_s * dt * upr + 1);
        fail();
      }
    }
    if (k >= 2) {
      double da = fabs((double)u[k] - 2.0 * u[k - 1] + u[k - 2]);
      if (da > jt->lim.acc_rad_s2 * dt * dt * upr + 2) {
        fprintf(stderr, "joint %d cmd %d: 2nd difference %g > %g\n", j, k, da,
                jt->lim.acc_rad_s2 * dt * dt * upr + 2);
        fail();
      }
    }
  }
  pthread_mutex_unlock(&r->m.mu);
  return n;
}

static void test_play_within_limits(void **state) {
  (void)state;
  /* The device reads back a pose away from rest and the first frame: the
   * soft start must begin there, not jump. */
  const uint16_t initial[NCH] = {5000, 6700, 6200};
  rigfix r;
  rig_open(&r, initial, 0.8, 7);
  tn_stream_config c;
  tn_stream_device dv;
  base_config(&r, &c, &dv, 100);
  c.log_capacity = 1000;
  tn_stream *s;
  char msg[512];
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), 0);
  tn_stream_result res;
  assert_int_equal(tn_stream_run(s, &res), 0);
  assert_int_equal(res.end, TN_STREAM_END_DONE);
  assert_int_equal(res.n_start_readback, NCH);
  assert_true(res.stop_settled);
  assert_true(res.soft_start_s >= 0.1);
  for (int j = 0; j < NCH; j++) {
    int n = check_commands(&r, j, 0.01);
    assert_true(n > 80);
    /* First command: one tick of acceleration from the read-back pose. */
    double upr = fabs(chans[j].units_per_rad);
    assert_true(fabs((double)r.m.cmd[j][0] - initial[j]) <=
                r.joints[j].lim.acc_rad_s2 * 1e-4 * upr + 1);
    /* Set Speed (0.25 us per 10 ms) from the joint's velocity limit plus
     * 10 %, before the first target, and never slower than the limit. */
    double lim = r.joints[j].lim.vel_rad_s * upr * 0.01;
    assert_int_equal(r.m.speed_at[j], 0);
    assert_true(r.m.speed[j] >= lim);
    assert_true(fabs(r.m.speed[j] - 1.1 * lim) <= 1);
    /* Ramped to rest at the end. */
    long want;
    tn_dev_channel_encode(&chans[j], r.joints[j].rest_rad, &want);
    assert_int_equal(r.m.cmd[j][n - 1], want);
    tn_stream_joint_stats js;
    assert_int_equal(tn_stream_joint_stats_get(s, j, &js), 0);
    assert_true(js.start_readback);
    assert_near(js.start_rad,
                        ((double)initial[j] - chans[j].zero) /
                            chans[j].units_per_rad,
                        1e-9);
    /* The wild trajectory must have hit the limiter. */
    assert_true(js.pos_limited + js.vel_limited + js.acc_limited > 0);
  }
  long dropped;
  long rows = tn_stream_log_rows(s, &dropped);
  assert_int_equal(dropped, 0);
  assert_int_equal((uint64_t)rows, res.ticks);
  tn_stream_device_stats ds;
  assert_int_equal(tn_stream_device_stats_get(s, 0, &ds), 0);
  assert_true(ds.tx_bytes_per_s > 0);
  assert_int_equal(ds.write_errors, 0);
  tn_stream_free(s);
  rig_close(&r);
}

/* ---- stop requests at random times ---------------------------------------- */

typedef struct stopper {
  volatile sig_atomic_t *flag;
  tn_ns at;
} stopper;

static void *stopper_main(void *arg) {
  stopper *st = arg;
  struct timespec ts = {.tv_sec = (time_t)(st->at / TN_NS_PER_S),
                        .tv_nsec = (long)(st->at % TN_NS_PER_S)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0)
    ;
  *st->flag = 1;
  return NULL;
}

static void test_stop_random(void **state) {
  (void)state;
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 4242);
  for (int trial = 0; trial < 12; trial++) {
    rigfix r;
    rig_open(&r, NULL, 1.0, 100 + (uint64_t)trial);
    tn_stream_config c;
    tn_stream_device dv;
    base_config(&r, &c, &dv, 200);
    tn_stream_stop how = (tn_stream_stop)(trial % 3);
    c.safety.stop = how;
    c.play.hold_end = trial % 4 == 1; /* some stops come while holding */
    static volatile sig_atomic_t flag;
    flag = 0;
    c.stop_flag = &flag;
    tn_stream *s;
    assert_int_equal(tn_stream_new(&s, &c, NULL, 0), 0);
    stopper st = {&flag, tn_clock_now() + (tn_ns)(tn_test_rng_uniform(
                                              &rng, 0.02, 0.9) * 1e9)};
    pthread_t th;
    assert_int_equal(tn_stream_start(s), 0);
    assert_int_equal(pthread_create(&th, NULL, stopper_main, &st), 0);
    tn_stream_result res;
    int rc = tn_stream_wait(s, &res);
    pthread_join(th, NULL);
    if (res.end == TN_STREAM_END_DONE) {
      /* The stop came after the clip had ended by itself. */
      assert_int_equal(rc, 0);
    } else {
      assert_int_equal(res.end, TN_STREAM_END_STOPPED);
      assert_int_equal(rc, TN_EINTR);
    }
    /* Prompt: the stop behaviour took no longer than its bound. */
    double bound = 0;
    for (int j = 0; j < NCH; j++) {
      double b = (double)tn_safety_settle_ticks(&r.joints[j].lim, 1.0 / 200) /
                 200;
      bound = fmax(bound, b);
    }
    assert_true(res.stop_s <= bound + 0.01);
    assert_true(res.stop_settled);
    for (int j = 0; j < NCH; j++) {
      int n = check_commands(&r, j, 1.0 / 200);
      if (how == TN_STREAM_STOP_RELAX) {
        assert_true(r.m.off_after[j] >= 0); /* pulses off */
        assert_int_equal(r.m.off_after[j], n);
      } else if (n >= 2) {
        assert_int_equal(r.m.off_after[j], -1);
        if (how == TN_STREAM_STOP_RAMP_TO_REST) {
          long want;
          tn_dev_channel_encode(&chans[j], r.joints[j].rest_rad, &want);
          assert_int_equal(r.m.cmd[j][n - 1], want);
        }
        /* Came to rest: the last two commands are equal. */
        if (r.m.cmd[j][n - 1] != r.m.cmd[j][n - 2])
          fprintf(stderr, "trial %d how %d end %d j %d n %d: %u %u %u\n",
                  trial, how, res.end, j, n, r.m.cmd[j][n - 3],
                  r.m.cmd[j][n - 2], r.m.cmd[j][n - 1]);
        assert_int_equal(r.m.cmd[j][n - 1], r.m.cmd[j][n - 2]);
      }
    }
    tn_stream_free(s);
    rig_close(&r);
  }
}

/* ---- faults ---------------------------------------------------------------- */

/* A device that stops answering mid-play (read-back on): after max_errors
 * timeouts, a fault; both devices, the quiet one included, ramp to rest (or,
 * under relax, get pulses off and nothing after them); non-zero result. */
static void quiet_run(tn_stream_stop how) {
  rigfix a, b;
  rig_open(&a, NULL, 1.5, 11);
  rig_open(&b, NULL, 1.5, 12);
  tn_stream_joint joints[2 * NCH];
  for (int j = 0; j < NCH; j++) {
    joints[j] = a.joints[j];
    joints[NCH + j] = b.joints[j];
    joints[NCH + j].device = 1;
  }
  tn_stream_device dv[2];
  tn_stream_config c;
  base_config(&a, &c, &dv[0], 50);
  dv[0] = (tn_stream_device){.dev = a.dev, .readback_every = 1};
  dv[1] = (tn_stream_device){.dev = b.dev};
  c.devices = dv;
  c.n_devices = 2;
  c.joints = joints;
  c.n_joints = 2 * NCH;
  /* The same trajectory columns drive both devices. */
  for (int j = 0; j < NCH; j++)
    joints[NCH + j].traj_index = j;
  c.safety.max_errors = 2;
  c.safety.stop = how;
  tn_stream *s;
  char msg[512];
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), 0);
  a.m.mute_after = 20;
  tn_stream_result res;
  assert_int_equal(tn_stream_run(s, &res), TN_ESAFETY);
  assert_int_equal(res.end, TN_STREAM_END_FAULT);
  assert_int_equal(res.faults, 1);
  assert_non_null(strstr(res.msg, "device 'arms' fault"));
  tn_stream_device_stats ds;
  assert_int_equal(tn_stream_device_stats_get(s, 0, &ds), 0);
  assert_int_equal(ds.faulted, 1);
  assert_int_equal(ds.fault_code, TN_ETIMEOUT);
  assert_true(ds.dev.err[TN_DEV_ERR_TIMEOUT] >= 2);
  /* The quiet device still listens: it got the stop too, beyond the
   * fault's tick, and ended where the other one did (it never answers
   * again, so its arrival is not confirmed). */
  rig_sync(&a);
  assert_true(a.m.n[0] > 20 + 1 || how == TN_STREAM_STOP_RELAX);
  assert_int_equal(ds.reach, how == TN_STREAM_STOP_RELAX
                                 ? TN_STREAM_REACH_COMMANDED
                                 : TN_STREAM_REACH_NOT_REACHED);
  for (int j = 0; j < NCH; j++) {
    rigfix *both[2] = {&a, &b};
    for (int k = 0; k < 2; k++) {
      rigfix *r = both[k];
      int n = check_commands(r, j, 0.02);
      if (how == TN_STREAM_STOP_RELAX) {
        assert_int_equal(r->m.off_after[j], n);
      } else {
        long want;
        tn_dev_channel_encode(&chans[j], r->joints[j].rest_rad, &want);
        assert_int_equal(r->m.cmd[j][n - 1], want);
        assert_int_equal(r->m.off_after[j], -1);
      }
    }
  }
  tn_stream_free(s);
  rig_close(&a);
  rig_close(&b);
}

static void test_device_goes_quiet(void **state) {
  (void)state;
  quiet_run(TN_STREAM_STOP_RAMP_TO_REST);
  quiet_run(TN_STREAM_STOP_RELAX);
}

/* Two devices at different rates (100 Hz and 40 Hz) on one thread: each
 * gets its own deadlines, its own dt in the limiter, and the same clip. */
static void test_two_rates(void **state) {
  (void)state;
  rigfix a, b;
  rig_open(&a, NULL, 1.0, 41);
  rig_open(&b, NULL, 1.0, 42);
  tn_stream_joint joints[2 * NCH];
  for (int j = 0; j < NCH; j++) {
    joints[j] = a.joints[j];
    joints[NCH + j] = b.joints[j];
    joints[NCH + j].device = 1;
  }
  tn_stream_device dv[2];
  tn_stream_config c;
  base_config(&a, &c, &dv[0], 100);
  dv[0] = (tn_stream_device){.dev = a.dev};
  dv[1] = (tn_stream_device){.dev = b.dev, .rate_hz = 40};
  c.devices = dv;
  c.n_devices = 2;
  c.joints = joints;
  c.n_joints = 2 * NCH;
  tn_stream *s;
  assert_int_equal(tn_stream_new(&s, &c, NULL, 0), 0);
  tn_stream_result res;
  assert_int_equal(tn_stream_run(s, &res), 0);
  tn_stream_device_stats da, db;
  tn_stream_device_stats_get(s, 0, &da);
  tn_stream_device_stats_get(s, 1, &db);
  assert_near(da.rate_hz, 100, 0);
  assert_near(db.rate_hz, 40, 0);
  /* Over the same span, 100 Hz ticks 2.5 times as often as 40 Hz (each
   * also settles its own stop, so allow a few ticks either way). */
  assert_near((double)da.ticks / (double)db.ticks, 2.5, 0.25);
  for (int j = 0; j < NCH; j++) {
    check_commands(&a, j, 0.01);
    check_commands(&b, j, 0.025);
  }
  tn_stream_free(s);
  rig_close(&a);
  rig_close(&b);
}

typedef struct hanger {
  rigfix *r;
  int after;
} hanger;

static void *hanger_main(void *arg) {
  hanger *h = arg;
  for (;;) {
    pthread_mutex_lock(&h->r->m.mu);
    int n = h->r->m.n[0];
    pthread_mutex_unlock(&h->r->m.mu);
    if (n >= h->after) {
      tn_hwtest_pty_hangup(h->r->p);
      return NULL;
    }
    uint8_t none[1];
    tn_hwtest_wait_received(h->r->p, tn_hwtest_received(h->r->p, none, 0) + 1,
                            50);
  }
}

/* The link goes away (USB unplugged): a fault at once, whatever max_errors. */
static void test_lost_link(void **state) {
  (void)state;
  rigfix r;
  rig_open(&r, NULL, 2.0, 13);
  tn_stream_config c;
  tn_stream_device dv;
  base_config(&r, &c, &dv, 100);
  c.safety.max_errors = 1000;
  tn_stream *s;
  assert_int_equal(tn_stream_new(&s, &c, NULL, 0), 0);
  hanger h = {&r, 15};
  pthread_t th;
  assert_int_equal(pthread_create(&th, NULL, hanger_main, &h), 0);
  tn_stream_result res;
  assert_int_equal(tn_stream_run(s, &res), TN_ESAFETY);
  pthread_join(th, NULL);
  assert_int_equal(res.end, TN_STREAM_END_FAULT);
  tn_stream_device_stats ds;
  assert_int_equal(tn_stream_device_stats_get(s, 0, &ds), 0);
  assert_int_equal(ds.fault_code, TN_EGONE);
  assert_int_equal(ds.write_errors, 1);
  assert_true(res.duration_s < 1.5);
  tn_stream_free(s);
  tn_dev_close(r.dev);
  tn_hwtest_pty_close(r.p);
  tn_traj_free(r.traj);
}

/* Reads fail on every 12th link read (the link's fault hook; a Maestro
 * read-back of 3 channels is 3 reads, so a retry starts clear of the next
 * failure), `burst` reads in a row (12: every read): with TN_ECRC a
 * corrupted reply, with TN_ETIMEOUT a dropped one (the hook fails the read
 * at once, so the tick has time left for the retry). burst 1: the
 * streamer's retry reads the next reply, which is good, so no read-back is
 * lost; burst 2: the retry fails too, and that read-back is lost, counted,
 * and the show goes on; burst 12: no read-back for tracking_s is a
 * fault. */
typedef struct crcfault {
  int reads, injected, burst, code;
} crcfault;

static int crc_hook(void *user, tn_link_op op, uint8_t *buf, size_t *len) {
  crcfault *cf = user;
  (void)buf;
  (void)len;
  if (op != TN_LINK_OP_READ)
    return 0;
  if (cf->burst >= 12 || ++cf->reads % 12 < cf->burst || cf->reads % 12 == 0) {
    cf->reads += cf->burst >= 12;
    cf->injected++;
    return cf->code;
  }
  return 0;
}

static void crc_run(tn_stream_fault_policy pol, int max_errors, int burst,
                    int code, int expect_rc) {
  rigfix r;
  /* 50 Hz for 1.5 s: 20 ms ticks leave a retry room even when a loaded
   * machine under ASan takes several milliseconds over the failed try. */
  rig_open(&r, NULL, 1.5, 21);
  crcfault cf = {0, 0, burst, code};
  tn_stream_config c;
  tn_stream_device dv;
  base_config(&r, &c, &dv, 50);
  dv.readback_every = 1;
  /* Only the read-backs' reads meet the injected failures: no health
   * polls, and the hook goes on after the presence check and the start
   * reads. */
  dv.status_every = -1;
  c.safety.on_fault = pol;
  c.safety.max_errors = max_errors;
  c.safety.soft_start_s = 0;
  tn_stream *s;
  assert_int_equal(tn_stream_new(&s, &c, NULL, 0), 0);
  assert_int_equal(tn_stream_prepare(s), 0);
  tn_link_set_fault(tn_dev_link(r.dev), crc_hook, &cf);
  tn_stream_result res;
  int got_rc = tn_stream_run(s, &res);
  tn_stream_device_stats ds;
  assert_int_equal(tn_stream_device_stats_get(s, 0, &ds), 0);
  if (got_rc != expect_rc || cf.injected == 0)
    fprintf(stderr,
            "crc_run(%d, %d, %d, %d): rc %d %s; reads %d, skipped %llu; "
            "%llu read-backs lost\n",
            pol, max_errors, burst, code, got_rc, res.msg, cf.reads,
            (unsigned long long)ds.readbacks_skipped,
            (unsigned long long)ds.readbacks_failed);
  assert_int_equal(got_rc, expect_rc);
  assert_true(cf.injected >= 1);
  int kind = code == TN_ECRC ? TN_DEV_ERR_CRC : TN_DEV_ERR_TIMEOUT;
  /* Every failed attempt is an error of its kind, retries included (a
   * dropped reply may also leave the Maestro driver one late reply behind,
   * which times out a read of its own). */
  if (code == TN_ECRC)
    assert_int_equal(ds.dev.err[kind], (uint64_t)cf.injected);
  else
    assert_true(ds.dev.err[kind] >= (uint64_t)cf.injected);
  assert_true(ds.read_errors >= 1);
  assert_int_equal(ds.write_errors, 0);
  assert_int_equal(ds.ticks_failed, 0); /* writes never failed */
  assert_true(ds.retries >= 1);
  if (burst == 1 && code == TN_ECRC) {
    /* every injected failure retried, and saved by its retry */
    assert_int_equal(ds.retries + ds.retries_skipped, (uint64_t)cf.injected);
    assert_int_equal(ds.readbacks_failed, 0);
  }
  if (burst == 2)
    assert_true(ds.readbacks_failed >= 1);
  if (burst < 12) {
    assert_int_equal(res.end, TN_STREAM_END_DONE);
    assert_true(res.complete);
    /* Read-back worked on the other reads (and on the retries): tracked. */
    tn_stream_joint_stats js;
    tn_stream_joint_stats_get(s, 0, &js);
    assert_true(js.track_n > 0);
  } else if (pol == TN_STREAM_FAULT_IGNORE) {
    /* Played to the end, every fault counted, and the result says so. */
    assert_int_equal(res.end, TN_STREAM_END_DONE);
    assert_false(res.complete);
    assert_true(res.faults >= 1);
    assert_non_null(strstr(res.msg, "played to the end, but with"));
  } else {
    assert_int_equal(res.end, TN_STREAM_END_FAULT);
    assert_int_equal(ds.fault_code, code);
    assert_non_null(strstr(ds.fault_msg, "no read-back"));
    assert_int_equal(ds.faulted, 1);
  }
  for (int j = 0; j < NCH; j++)
    check_commands(&r, j, 0.02);
  tn_stream_free(s);
  rig_close(&r);
}

static void test_crc_errors_policy(void **state) {
  (void)state;
  /* isolated errors, each saved by its retry: play on */
  crc_run(TN_STREAM_FAULT_STOP, 3, 1, TN_ECRC, 0);
  crc_run(TN_STREAM_FAULT_STOP, 1, 1, TN_ECRC, 0);
  crc_run(TN_STREAM_FAULT_STOP, 3, 1, TN_ETIMEOUT, 0);
  /* the retry fails too: that read-back is lost and counted; isolated
   * losses are no fault, even at max_errors 1 */
  crc_run(TN_STREAM_FAULT_STOP, 1, 2, TN_ECRC, 0);
  crc_run(TN_STREAM_FAULT_STOP, 1, 2, TN_ETIMEOUT, 0);
  /* no read-back at all: a fault after tracking_s */
  crc_run(TN_STREAM_FAULT_STOP, 3, 12, TN_ECRC, TN_ESAFETY);
  crc_run(TN_STREAM_FAULT_STOP, 3, 12, TN_ETIMEOUT, TN_ESAFETY);
  /* counted, ignored, and still not a success */
  crc_run(TN_STREAM_FAULT_IGNORE, 3, 12, TN_ECRC, TN_ESAFETY);
}

/* The host itself stalls (here: the observe hook blocks 150 ms once, on the
 * streaming thread): a tick later than watchdog_ms stops the rig with the
 * stop behaviour, and nothing beyond limits reaches the device. */
typedef struct staller {
  int calls;
} staller;

static void stall_observe(void *user, tn_ns now, double *pos) {
  staller *st = user;
  (void)now;
  (void)pos;
  if (++st->calls == 20) {
    struct timespec ts = {0, 150 * 1000 * 1000};
    nanosleep(&ts, NULL);
  }
}

static void test_host_watchdog(void **state) {
  (void)state;
  rigfix r;
  rig_open(&r, NULL, 2.0, 31);
  tn_stream_config c;
  tn_stream_device dv;
  base_config(&r, &c, &dv, 100);
  c.safety.watchdog_ms = 50;
  c.safety.stop = TN_STREAM_STOP_RAMP_TO_REST;
  staller st = {0};
  c.observe = stall_observe;
  c.observe_user = &st;
  tn_stream *s;
  assert_int_equal(tn_stream_new(&s, &c, NULL, 0), 0);
  tn_stream_result res;
  assert_int_equal(tn_stream_run(s, &res), TN_ESAFETY);
  assert_int_equal(res.end, TN_STREAM_END_WATCHDOG);
  assert_non_null(strstr(res.msg, "host watchdog"));
  assert_true(res.late_max_ns >= 100 * TN_NS_PER_MS);
  assert_true(res.missed >= 9); /* the stalled deadlines were skipped */
  assert_true(res.stop_settled);
  for (int j = 0; j < NCH; j++) {
    int n = check_commands(&r, j, 0.01);
    long want;
    tn_dev_channel_encode(&chans[j], r.joints[j].rest_rad, &want);
    assert_int_equal(r.m.cmd[j][n - 1], want);
  }
  tn_stream_free(s);
  rig_close(&r);
}

/* ---- a Dynamixel bus that lies --------------------------------------------- */

/* A fake Protocol 2.0 bus written here from the e-Manual's packet layout
 * (not the emulator, not the driver's codec): it answers pings, Reads and
 * Sync Reads with valid CRCs, records every Sync Write of Goal Position,
 * and reports Present Position values it is told to (the defect: 50000,
 * far outside 0..4095, drove 17 of 20 humanoid joints to their limits in
 * the first tick). */
#define LIAR_N 6
typedef struct liar {
  pthread_mutex_t mu;
  int32_t present[LIAR_N]; /* what Present Position reads */
  int n_goal;
  int32_t goal[2000][LIAR_N];
  int torque;
} liar;

static uint16_t crc16_8005(const uint8_t *p, size_t n) {
  uint16_t crc = 0;
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)(p[i] << 8);
    for (int b = 0; b < 8; b++)
      crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x8005)
                           : (uint16_t)(crc << 1);
  }
  return crc;
}

/* A status packet from id with params (no stuffing needed: the values used
 * here hold no FF FF FD). */
static size_t status_packet(uint8_t *tx, uint8_t id, const uint8_t *prm,
                            size_t np) {
  size_t len = np + 4;
  uint8_t *t = tx;
  *t++ = 0xFF, *t++ = 0xFF, *t++ = 0xFD, *t++ = 0x00, *t++ = id;
  *t++ = (uint8_t)len, *t++ = (uint8_t)(len >> 8), *t++ = 0x55, *t++ = 0;
  memcpy(t, prm, np);
  t += np;
  uint16_t c = crc16_8005(tx, (size_t)(t - tx));
  *t++ = (uint8_t)c, *t++ = (uint8_t)(c >> 8);
  return (size_t)(t - tx);
}

static void put32(uint8_t *p, int32_t v) {
  for (int i = 0; i < 4; i++)
    p[i] = (uint8_t)((uint32_t)v >> (8 * i));
}

static size_t liar_fn(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                      size_t cap, size_t *tx_len) {
  liar *L = user;
  if (n >= 1 && rx[0] != 0xFF)
    return 1; /* resynchronise on the header */
  if (n < 10)
    return 0;
  if (rx[1] != 0xFF || rx[2] != 0xFD)
    return 1;
  size_t len = (size_t)rx[5] | (size_t)rx[6] << 8, total = 7 + len;
  if (n < total)
    return 0;
  uint8_t id = rx[4], inst = rx[7];
  const uint8_t *prm = rx + 8;
  size_t np = len - 3;
  pthread_mutex_lock(&L->mu);
  size_t w = 0;
  if (inst == 0x01 && id >= 1 && id <= LIAR_N) { /* ping */
    uint8_t m[3] = {0x06, 0x04, 0x2A}; /* XM430-W350 (1030), fw 42 */
    w = status_packet(tx, id, m, 3);
  } else if (inst == 0x02 && id >= 1 && id <= LIAR_N && np == 4) { /* read */
    unsigned addr = prm[0] | prm[1] << 8, cnt = prm[2] | prm[3] << 8;
    uint8_t d[64] = {0};
    if (addr <= 64 && addr + cnt > 64)
      d[64 - addr] = (uint8_t)L->torque; /* Torque Enable */
    if (addr == 132 && cnt == 4)
      put32(d, L->present[id - 1]);
    if (cnt <= sizeof d)
      w = status_packet(tx, id, d, cnt);
  } else if (inst == 0x82 && id == 0xFE && np >= 4) { /* sync read */
    unsigned addr = prm[0] | prm[1] << 8, cnt = prm[2] | prm[3] << 8;
    for (size_t k = 4; k < np && w + 20 < cap; k++) {
      uint8_t sid = prm[k], d[4] = {0};
      if (sid >= 1 && sid <= LIAR_N && addr == 132 && cnt == 4)
        put32(d, L->present[sid - 1]);
      w += status_packet(tx + w, sid, d, 4);
    }
  } else if (inst == 0x83 && id == 0xFE && np >= 4) { /* sync write */
    unsigned addr = prm[0] | prm[1] << 8, cnt = prm[2] | prm[3] << 8;
    if (addr == 116 && cnt == 4 && L->n_goal < 2000) {
      for (size_t k = 4; k + 5 <= np; k += 5) {
        int sid = prm[k];
        int32_t v = (int32_t)((uint32_t)prm[k + 1] | (uint32_t)prm[k + 2] << 8 |
                              (uint32_t)prm[k + 3] << 16 |
                              (uint32_t)prm[k + 4] << 24);
        if (sid >= 1 && sid <= LIAR_N)
          L->goal[L->n_goal][sid - 1] = v;
      }
      L->n_goal++;
    } else if (addr == 64 && cnt == 1 && np >= 6) {
      L->torque = prm[5];
    }
  }
  pthread_mutex_unlock(&L->mu);
  *tx_len = w;
  return total;
}

static void test_lying_dynamixel_bus(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(1000000);
  assert_non_null(p);
  static liar L;
  memset(&L, 0, sizeof L);
  pthread_mutex_init(&L.mu, NULL);
  for (int i = 0; i < LIAR_N; i++)
    L.present[i] = 50000; /* a valid reply, an impossible position */
  assert_int_equal(tn_hwtest_responder_start(p, liar_fn, &L), 0);
  tn_dev_channel ch[LIAR_N];
  tn_stream_joint j[LIAR_N];
  const double upr = 4096 / (2 * M_PI);
  static const char *const names[LIAR_N] = {"a", "b", "c", "d", "e", "f"};
  for (int i = 0; i < LIAR_N; i++) {
    ch[i] = (tn_dev_channel){i + 1, 2048, upr, 0, 4095};
    j[i] = (tn_stream_joint){.name = names[i],
                             .lim = {-60 * DEG, 60 * DEG, 120 * DEG,
                                     1000 * DEG},
                             .rest_rad = 0,
                             .park_rad = (i - 2) * 5 * DEG,
                             .traj_index = i % NCH,
                             .device = 0,
                             .channel = i};
  }
  /* timeout_ms: the pty's responder thread on a loaded host */
  tn_hw_option o[] = {{"timeout_ms", "20"}};
  tn_hw_device_config cfg = {.name = "legs", .driver = "dynamixel",
                             .uri = p->uri, .options = o, .n_options = 1};
  tn_dev *d;
  char msg[256];
  assert_int_equal(tn_dev_open(&cfg, ch, LIAR_N, &d, msg, sizeof msg), 0);
  tn_traj *t = wild_traj(0.6, 0.02, 99);
  tn_stream_device dv = {.dev = d};
  tn_stream_config c;
  tn_stream_config_init(&c);
  c.traj = t;
  c.joints = j;
  c.n_joints = LIAR_N;
  c.devices = &dv;
  c.n_devices = 1;
  c.rate_hz = 50;
  c.safety.soft_start_s = 0.2;
  c.safety.park_s = 0.2;
  c.safety.watchdog_ms = 0;
  tn_stream *s;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), 0);
  tn_stream_result res;
  tn_stream_run(s, &res);
  /* Nothing believed the lie: every joint started from its park pose. */
  assert_int_equal(res.n_start_failed, LIAR_N);
  assert_int_equal(res.n_start_readback, 0);
  pthread_mutex_lock(&L.mu);
  assert_true(L.n_goal > 20);
  for (int i = 0; i < LIAR_N; i++) {
    long park;
    tn_dev_channel_encode(&ch[i], j[i].park_rad, &park);
    /* The first goal on the wire is the park pose, exactly. */
    assert_int_equal(L.goal[0][i], park);
    /* Every goal within the joint's range and one tick's step of the one
     * before (plus a device unit of rounding). */
    double step = j[i].lim.vel_rad_s * 0.02 * upr + 1;
    for (int g = 1; g < L.n_goal; g++) {
      assert_true(abs(L.goal[g][i] - L.goal[g - 1][i]) <= step);
      assert_true(L.goal[g][i] >= 2048 - 60 * DEG * upr - 1 &&
                  L.goal[g][i] <= 2048 + 60 * DEG * upr + 1);
    }
  }
  pthread_mutex_unlock(&L.mu);
  tn_stream_free(s);
  tn_dev_close(d);
  tn_hwtest_responder_stop(p);
  tn_hwtest_pty_close(p);
  tn_traj_free(t);
}

/* ---- the bus budget -------------------------------------------------------- */

static void test_budget_refusal(void **state) {
  (void)state;
  if (!tn_dev_driver_find("dynamixel")) {
    fprintf(stderr, "SKIP %s: no dynamixel driver compiled in\n", __func__);
    skip();
  }
  tn_hwtest_pty *p = tn_hwtest_pty_open(57600);
  assert_non_null(p);
  tn_dev_channel ch[30];
  for (int i = 0; i < 30; i++)
    ch[i] = (tn_dev_channel){i + 1, 2048, 4096 / (2 * M_PI), 0, 4095};
  tn_hw_device_config cfg = {.name = "bus", .driver = "dynamixel",
                             .uri = p->uri};
  tn_dev *d;
  char msg[512];
  assert_int_equal(tn_dev_open(&cfg, ch, 30, &d, msg, sizeof msg), 0);
  /* Hand count, Protocol 2.0: Sync Write of Goal Position to 30 ids is
   * header 4 + id 1 + length 2 + instruction 1 + address 2 + data length 2
   * + 30 * (id + 4 bytes) + CRC 2 = 164 bytes; Sync Read of 30 ids is
   * 14 + 30 = 44 bytes out and 30 status packets of 15 bytes back. */
  tn_budget_report b;
  assert_int_equal(tn_budget_check(d, 30, 0, 100, 0, 0, &b), 0);
  assert_int_equal(b.wire.tx_bytes, 164);
  assert_int_equal(tn_budget_check(d, 30, 1, 1000, 0, 0, &b), 0);
  assert_int_equal(b.wire.tx_bytes, 164 + 44);
  assert_int_equal(b.wire.rx_bytes, 450);
  /* 658 bytes of 10 bits at 57600 baud: 114.24 ms per tick on the wire,
   * and 30 replies each after the X series' factory Return Delay Time of
   * 500 us (the rig sets none): 15 ms more, 129.24 ms; 90 % of a second
   * over that is 6.96 Hz. */
  assert_true(b.checked);
  assert_false(b.fits);
  assert_true(llabs(b.wire_ns - (tn_ns)(658 * 1e10 / 57600)) < 700 * 1000);
  assert_int_equal(b.reply_ns, 30 * 500 * TN_NS_PER_US);
  assert_near(b.max_rate_hz, 0.9 * 1e9 / (double)b.tick_ns, 1e-9);
  assert_true(b.max_rate_hz > 6.9 && b.max_rate_hz < 7.0);

  tn_traj *t;
  assert_int_equal(tn_traj_new(&t, 30, 10, 0.001, NULL), 0);
  tn_stream_joint j[30];
  for (int i = 0; i < 30; i++)
    j[i] = (tn_stream_joint){.name = "j", .lim = {-1, 1, 5, 50},
                             .traj_index = i, .device = 0, .channel = i};
  tn_stream_device dv = {.dev = d, .readback_every = 1};
  tn_stream_config c;
  tn_stream_config_init(&c);
  c.traj = t;
  c.joints = j;
  c.n_joints = 30;
  c.devices = &dv;
  c.n_devices = 1;
  c.rate_hz = 1000;
  tn_stream *s = NULL;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), TN_EBUDGET);
  assert_null(s);
  fprintf(stderr, "budget refusal: %s\n", msg);
  assert_non_null(strstr(msg, "device 'bus' (dynamixel at 57600 baud)"));
  assert_non_null(strstr(msg, "30 channels with read-back"));
  assert_non_null(strstr(msg, "208 bytes out and 450 back"));
  assert_non_null(strstr(msg, "at 1000 Hz"));
  assert_non_null(strstr(msg, "the bus cannot carry it: at most 7.0 Hz"));
  /* Lowering instead: the device runs at what the bus carries. */
  c.budget = TN_STREAM_BUDGET_LOWER;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), 0);
  tn_stream_device_stats ds;
  assert_int_equal(tn_stream_device_stats_get(s, 0, &ds), 0);
  assert_true(ds.rate_lowered);
  assert_true(ds.rate_hz <= b.max_rate_hz && ds.rate_hz > b.max_rate_hz - 0.2);
  tn_stream_free(s);
  /* Without read-back, 164 bytes at 57600: 28.5 ms; 30 Hz fits (85 %). */
  dv.readback_every = 0;
  c.rate_hz = 30;
  c.budget = TN_STREAM_BUDGET_REFUSE;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), 0);
  tn_stream_free(s);
  tn_traj_free(t);
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

static void test_config_errors(void **state) {
  (void)state;
  rigfix r;
  rig_open(&r, NULL, 0.2, 1);
  tn_stream_config c;
  tn_stream_device dv;
  base_config(&r, &c, &dv, 50);
  char msg[256];
  tn_stream *s = NULL;
  r.joints[1].lim.vel_rad_s = 0;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "joint 'b'"));
  r.joints[1].lim.vel_rad_s = 1;
  r.joints[2].channel = 1;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "share a channel"));
  r.joints[2].channel = 2;
  r.joints[0].rest_rad = 2;
  assert_int_equal(tn_stream_new(&s, &c, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "rest outside"));
  assert_null(s);
  rig_close(&r);
}

/* Every allocation of tn_stream_new failing in turn: TN_ENOMEM, nothing
 * leaked (ASan), and the first k that succeeds gives a working stream. */
static void test_alloc_failures(void **state) {
  (void)state;
  rigfix r;
  rig_open(&r, NULL, 0.2, 51);
  tn_stream_config c;
  tn_stream_device dv;
  base_config(&r, &c, &dv, 100);
  c.log_capacity = 100;
  int k;
  for (k = 0; k < 200; k++) {
    tn_stream *s = NULL;
    tn_alloc_fail_after(k);
    int rc = tn_stream_new(&s, &c, NULL, 0);
    tn_alloc_fail_after(-1);
    if (rc == 0) {
      tn_stream_result res;
      assert_int_equal(tn_stream_run(s, &res), 0);
      tn_stream_free(s);
      break;
    }
    assert_int_equal(rc, TN_ENOMEM);
    assert_null(s);
  }
  assert_true(k > 5 && k < 200);
  rig_close(&r);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_limiter_random),
      cmocka_unit_test(test_limiter_brakes_at_limit),
      cmocka_unit_test(test_limiter_transparent),
      cmocka_unit_test(test_sample),
      cmocka_unit_test(test_play_within_limits),
      cmocka_unit_test(test_stop_random),
      cmocka_unit_test(test_device_goes_quiet),
      cmocka_unit_test(test_two_rates),
      cmocka_unit_test(test_lost_link),
      cmocka_unit_test(test_crc_errors_policy),
      cmocka_unit_test(test_host_watchdog),
      cmocka_unit_test(test_lying_dynamixel_bus),
      cmocka_unit_test(test_budget_refusal),
      cmocka_unit_test(test_config_errors),
      cmocka_unit_test(test_alloc_failures),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
