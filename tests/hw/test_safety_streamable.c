/* tn_safety_limits_streamable (hw/safety.h): the one rule, shared by `tendon
 * rig check` and the streamer, for limits too small to stream. Checked
 * against its own definition (the streamer's settle bound,
 * tn_safety_settle_ticks, at most TN_SAFETY_MAX_SETTLE_S), at the bound,
 * and for which limit it blames. Pure arithmetic: no devices, no time. */
#include "testutil.h"

#include "core/err.h"
#include "hw/safety.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define DEG (M_PI / 180.0)

static tn_safety_limits lim_deg(double mn, double mx, double vel, double acc) {
  return (tn_safety_limits){mn * DEG, mx * DEG, vel * DEG, acc * DEG};
}

static void test_usable_limits_pass(void **state) {
  (void)state;
  /* The bundled rigs' range of values, and a slow but real joint: 1 deg/s
   * over a full turn each way settles in 6 minutes. */
  const tn_safety_limits ok[] = {
      lim_deg(-90, 90, 300, 3000), lim_deg(-20, 25, 90, 500),
      lim_deg(-180, 180, 1, 10), lim_deg(0, 0, 1e-3, 1e-3),
      lim_deg(-1e-6, 1e-6, 1e-3, 1)};
  for (size_t i = 0; i < sizeof ok / sizeof *ok; i++) {
    unsigned culprit = 99;
    char why[200] = "untouched";
    assert_int_equal(
        tn_safety_limits_streamable(&ok[i], 50, &culprit, why, sizeof why), 0);
    assert_int_equal(culprit, 0);
    assert_string_equal(why, "");
  }
  assert_int_equal(tn_safety_limits_streamable(&ok[0], 1000, NULL, NULL, 0), 0);
}

static void test_blame(void **state) {
  (void)state;
  unsigned culprit;
  char why[300];
  tn_safety_limits l = lim_deg(-90, 90, 1e-9, 3000);
  assert_int_equal(
      tn_safety_limits_streamable(&l, 50, &culprit, why, sizeof why),
      TN_EINVAL);
  assert_int_equal(culprit, TN_SAFETY_VEL);
  /* 180 deg at 1e-9 deg/s: 1.8e11 s, said in seconds, SI and degrees */
  assert_non_null(strstr(why, "takes 1.8e+11 s at 50 Hz"));
  assert_non_null(strstr(why, "= 1e-09 deg/s"));
  assert_non_null(strstr(why, "at most 600 s can be streamed"));

  l = lim_deg(-90, 90, 300, 1e-9);
  assert_int_equal(
      tn_safety_limits_streamable(&l, 50, &culprit, why, sizeof why),
      TN_EINVAL);
  assert_int_equal(culprit, TN_SAFETY_ACC);

  /* Unusable limits: the position bit, whatever else. */
  const tn_safety_limits bad[] = {lim_deg(10, -10, 300, 3000),
                                  lim_deg(-10, 10, 0, 3000),
                                  lim_deg(-10, 10, 300, -1),
                                  {(double)NAN, 1, 1, 1},
                                  {0, 1, (double)INFINITY, 1}};
  for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
    culprit = 0;
    assert_int_equal(
        tn_safety_limits_streamable(&bad[i], 50, &culprit, why, sizeof why),
        TN_EINVAL);
    assert_int_equal(culprit, TN_SAFETY_POS);
    assert_non_null(strstr(why, "limits need"));
  }

  /* The rate: none, or so low that the 8 landing ticks alone exceed the
   * bound (0.01 Hz: 800 s), blames no limit. */
  l = lim_deg(-90, 90, 300, 3000);
  const double rates[] = {0, -5, (double)NAN, (double)INFINITY};
  for (size_t i = 0; i < sizeof rates / sizeof *rates; i++) {
    culprit = 99;
    assert_int_equal(
        tn_safety_limits_streamable(&l, rates[i], &culprit, why, sizeof why),
        TN_EINVAL);
    assert_int_equal(culprit, 0);
    assert_non_null(strstr(why, "stream rate"));
  }
  culprit = 99;
  assert_int_equal(
      tn_safety_limits_streamable(&l, 0.01, &culprit, why, sizeof why),
      TN_EINVAL);
  assert_int_equal(culprit, 0);
  assert_non_null(strstr(why, "at 0.01 Hz"));

  /* NULL outputs and a short buffer are fine. */
  assert_int_equal(tn_safety_limits_streamable(&bad[0], 50, NULL, NULL, 0),
                   TN_EINVAL);
  char small[6];
  memset(small, 'x', sizeof small);
  assert_int_equal(
      tn_safety_limits_streamable(&bad[0], 50, NULL, small, sizeof small),
      TN_EINVAL);
  assert_int_equal(small[5], '\0');
}

/* The rule is the streamer's stop bound: settle ticks times the period at
 * most TN_SAFETY_MAX_SETTLE_S. A deterministic sweep over many decades of
 * velocity, acceleration, range and rate, away from the tick cap of
 * tn_safety_settle_ticks (1e9 ticks), must agree case by case. */
static void test_agrees_with_settle_ticks(void **state) {
  (void)state;
  int refused = 0, passed = 0;
  for (int iv = -12; iv <= 4; iv++)
    for (int ia = -12; ia <= 5; ia++)
      for (int ir = 0; ir < 4; ir++)
        for (int ih = 0; ih < 3; ih++) {
          static const double range_deg[] = {1, 45, 180, 720};
          static const double hz[] = {1, 50, 1000};
          tn_safety_limits l = lim_deg(-range_deg[ir] / 2, range_deg[ir] / 2,
                                       3 * pow(10, iv), 7 * pow(10, ia));
          double dt = 1 / hz[ih];
          long ticks = tn_safety_settle_ticks(&l, dt);
          if (ticks >= 1000000000L)
            continue; /* capped: the bound is refused either way */
          int want = (double)ticks * dt <= TN_SAFETY_MAX_SETTLE_S;
          int got = tn_safety_limits_streamable(&l, hz[ih], NULL, NULL, 0) == 0;
          if (want != got)
            fprintf(stderr, "vel %g acc %g range %g at %g Hz: %ld ticks\n",
                    l.vel_rad_s, l.acc_rad_s2, range_deg[ir], hz[ih], ticks);
          assert_int_equal(got, want);
          refused += !got;
          passed += got;
        }
  /* the sweep covers both sides */
  assert_true(refused > 50);
  assert_true(passed > 50);
}

/* Right at the bound: a joint that needs just under 600 s passes, one that
 * needs just over is refused. 360 deg at v with a fast acceleration: about
 * 360 / v + 8 ticks. */
static void test_bound(void **state) {
  (void)state;
  tn_safety_limits l = lim_deg(-180, 180, 360.0 / 599.0, 1e5);
  assert_int_equal(tn_safety_limits_streamable(&l, 50, NULL, NULL, 0), 0);
  l = lim_deg(-180, 180, 360.0 / 600.5, 1e5);
  assert_int_equal(tn_safety_limits_streamable(&l, 50, NULL, NULL, 0),
                   TN_EINVAL);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_usable_limits_pass),
      cmocka_unit_test(test_blame),
      cmocka_unit_test(test_agrees_with_settle_ticks),
      cmocka_unit_test(test_bound),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
