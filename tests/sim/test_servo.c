/* The servo model against closed forms computed here, independently of the
 * model's own discrete profile generator. */
#include "testutil.h"

#include "sim/servo.h"

#include <math.h>

#define MS(x) ((tn_ns)(x) * TN_NS_PER_MS)

/* Closed-form position of a rest-to-rest move of distance D with velocity
 * limit v and acceleration limit a (trapezoid, or triangle when D is too
 * short to reach v). */
static double trapezoid(double D, double v, double a, double t) {
  double ta = v / a, da = 0.5 * a * ta * ta;
  if (2 * da > D) { /* triangle */
    double tp = sqrt(D / a);
    if (t <= 0)
      return 0;
    if (t < tp)
      return 0.5 * a * t * t;
    if (t < 2 * tp)
      return D - 0.5 * a * (2 * tp - t) * (2 * tp - t);
    return D;
  }
  double tc = (D - 2 * da) / v, T = 2 * ta + tc;
  if (t <= 0)
    return 0;
  if (t < ta)
    return 0.5 * a * t * t;
  if (t < ta + tc)
    return da + v * (t - ta);
  if (t < T)
    return D - 0.5 * a * (T - t) * (T - t);
  return D;
}

static void check_profile(double D, double v, double a) {
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, -1e6, 1e6, 0);
  p.max_vel = v;
  p.max_acc = a;
  tn_sim_servo s;
  assert_int_equal(tn_sim_servo_init(&s, &p, 0), 0);
  tn_sim_servo_set_target(&s, 0, D);
  double worst = 0;
  for (int ms = 0; ms <= 3000; ms++) {
    tn_sim_servo_step(&s, MS(ms));
    double want = trapezoid(D, v, a, ms * 1e-3);
    double err = fabs(s.pos - want);
    if (err > worst)
      worst = err;
  }
  /* The generator brakes onto the exact stopping curve at every 1 ms step;
   * what remains is the corner at the end of each ramp, under a * dt^2. */
  double tol = a * 1e-6;
  if (worst > tol)
    fail_msg("D=%g v=%g a=%g: worst error %g > %g", D, v, a, worst, tol);
  assert_true(fabs(s.pos - D) < 1e-9);
  assert_false(tn_sim_servo_moving(&s));
}

static void test_trapezoid(void **state) {
  (void)state;
  check_profile(1000, 1000, 5000); /* 0.2 s ramps, 0.8 s cruise */
  check_profile(50, 1000, 5000);   /* triangle: peak at 0.1 s */
  check_profile(4000, 9000, 20000);
}

static void test_total_time(void **state) {
  (void)state;
  /* The move of D=1000 at v=1000, a=5000 lasts 1.2 s: still moving at
   * 1.19 s, arrived by 1.21 s. */
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, -1e6, 1e6, 0);
  p.max_vel = 1000;
  p.max_acc = 5000;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  tn_sim_servo_set_target(&s, 0, 1000);
  tn_sim_servo_step(&s, MS(1190));
  assert_true(s.pos < 1000);
  assert_true(tn_sim_servo_moving(&s));
  tn_sim_servo_step(&s, MS(1210));
  assert_true(s.pos == 1000);
}

static void test_velocity_only(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, -1e6, 1e6, 100);
  p.max_vel = 500;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  tn_sim_servo_set_target(&s, 0, -400); /* 500 units at 500/s: 1 s */
  tn_sim_servo_step(&s, MS(500));
  assert_true(fabs(s.pos - (100 - 250)) <= 0.5);
  tn_sim_servo_step(&s, MS(1001));
  assert_true(s.pos == -400);
}

static void test_quantisation_and_end_stops(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, 4095, 2048);
  p.quantum = 4;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  assert_true(tn_sim_servo_set_target(&s, 0, 1001) == 1000);
  assert_true(tn_sim_servo_set_target(&s, 0, 1003) == 1004);
  tn_sim_servo_step(&s, MS(2));
  assert_true(s.pos == 1004);
  /* Past the end stop: the shaft stops at the stop, not beyond. */
  assert_true(tn_sim_servo_set_target(&s, MS(2), 9000) == 4095);
  tn_sim_servo_step(&s, MS(10));
  assert_true(s.pos == 4095);
  tn_sim_servo_set_target(&s, MS(10), -50);
  tn_sim_servo_step(&s, MS(20));
  assert_true(s.pos == 0);
}

static void test_lag(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, -1e6, 1e6, 0);
  p.tau_s = 0.1;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  tn_sim_servo_set_target(&s, 0, 100);
  tn_sim_servo_step(&s, MS(100));
  /* 1 - 1/e = 63.2 % at t = tau, 86.5 % at 2 tau. */
  assert_true(fabs(s.pos - 100 * (1 - exp(-1.0))) < 0.2);
  tn_sim_servo_step(&s, MS(200));
  assert_true(fabs(s.pos - 100 * (1 - exp(-2.0))) < 0.2);
}

static void test_pwm_period(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, 10000, 6000);
  p.period_s = 0.020;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  tn_sim_servo_set_target(&s, MS(5), 7000);
  tn_sim_servo_step(&s, MS(19));
  assert_true(s.pos == 6000); /* the pulse has not been sent yet */
  tn_sim_servo_step(&s, MS(21));
  assert_true(s.pos == 7000);
  /* Two commands within one period: only the last one is ever seen. */
  tn_sim_servo_set_target(&s, MS(25), 8000);
  tn_sim_servo_set_target(&s, MS(30), 6500);
  tn_sim_servo_step(&s, MS(39));
  assert_true(s.pos == 7000);
  tn_sim_servo_step(&s, MS(41));
  assert_true(s.pos == 6500);
}

static void test_deadband(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, 1000, 500);
  p.deadband = 5;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  assert_true(tn_sim_servo_set_target(&s, 0, 503) == 500);
  tn_sim_servo_step(&s, MS(5));
  assert_true(s.pos == 500);
  assert_true(tn_sim_servo_set_target(&s, MS(5), 506) == 506);
  tn_sim_servo_step(&s, MS(10));
  assert_true(s.pos == 506);
}

static void test_stall_and_torque(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, 4000, 0);
  p.max_vel = 1000;
  tn_sim_servo s;
  tn_sim_servo_init(&s, &p, 0);
  tn_sim_servo_set_target(&s, 0, 4000);
  tn_sim_servo_set_stalled(&s, MS(500), 1);
  double stuck = s.pos;
  assert_true(fabs(stuck - 500) <= 1);
  tn_sim_servo_step(&s, MS(3000));
  assert_true(s.pos == stuck);
  assert_true(s.vel == 0);
  tn_sim_servo_set_stalled(&s, MS(3000), 0);
  tn_sim_servo_step(&s, MS(3100));
  assert_true(s.pos > stuck); /* the lag-free shaft catches the profile up */
  /* Torque off: commands do not move the shaft. */
  tn_sim_servo_set_enabled(&s, MS(3100), 0);
  double here = s.pos;
  tn_sim_servo_set_target(&s, MS(3100), 0);
  tn_sim_servo_step(&s, MS(4000));
  assert_true(s.pos == here);
}

static void test_deterministic(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, 4096, 100);
  p.max_vel = 3000;
  p.max_acc = 20000;
  p.tau_s = 0.01;
  tn_sim_servo a, b;
  tn_sim_servo_init(&a, &p, 0);
  tn_sim_servo_init(&b, &p, 0);
  tn_test_rng r;
  tn_test_rng_seed(&r, 7);
  for (int i = 0; i < 200; i++) {
    double tgt = tn_test_rng_uniform(&r, 0, 4096);
    tn_ns t = MS(i * 13);
    tn_sim_servo_set_target(&a, t, tgt);
    /* b is stepped in uneven pieces: the result must not depend on it. */
    tn_sim_servo_step(&b, t - MS(3));
    tn_sim_servo_set_target(&b, t, tgt);
  }
  tn_sim_servo_step(&a, MS(3000));
  tn_sim_servo_step(&b, MS(3000));
  assert_memory_equal(&a.pos, &b.pos, sizeof a.pos);
}

static void test_bad_params(void **state) {
  (void)state;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 10, 10, 0);
  tn_sim_servo s;
  assert_int_equal(tn_sim_servo_init(&s, &p, 0), -1);
  tn_sim_servo_params_init(&p, 0, 10, 0);
  p.max_vel = -1;
  assert_int_equal(tn_sim_servo_init(&s, &p, 0), -1);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_trapezoid),
      cmocka_unit_test(test_total_time),
      cmocka_unit_test(test_velocity_only),
      cmocka_unit_test(test_quantisation_and_end_stops),
      cmocka_unit_test(test_lag),
      cmocka_unit_test(test_pwm_period),
      cmocka_unit_test(test_deadband),
      cmocka_unit_test(test_stall_and_torque),
      cmocka_unit_test(test_deterministic),
      cmocka_unit_test(test_bad_params),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
