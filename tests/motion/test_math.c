/* 3-D math: Euler angles in all six orders (round trips, gimbal lock, branch
 * and 2 pi selection), quaternion <-> matrix, slerp, log/exp, swing-twist.
 * Expected values come from hand calculation or from an independent method
 * (elementary rotation matrices written out here, not taken from math.c). */
#include "testutil.h"

#include "core/err.h"
#include "motion/math.h"

#include <math.h>
#include <stdio.h>

#define N_RANDOM 2000

/* ---- an independent reference: elementary rotation matrices -------------- */

static tn_mat3 ref_rot(int axis, double a) {
  double c = cos(a), s = sin(a);
  tn_mat3 m;
  if (axis == 0) {
    tn_mat3 r = {{{1, 0, 0}, {0, c, -s}, {0, s, c}}};
    m = r;
  } else if (axis == 1) {
    tn_mat3 r = {{{c, 0, s}, {0, 1, 0}, {-s, 0, c}}};
    m = r;
  } else {
    tn_mat3 r = {{{c, -s, 0}, {s, c, 0}, {0, 0, 1}}};
    m = r;
  }
  return m;
}

static tn_mat3 ref_mul(tn_mat3 a, tn_mat3 b) {
  tn_mat3 r;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      r.m[i][j] = 0;
      for (int k = 0; k < 3; k++)
        r.m[i][j] += a.m[i][k] * b.m[k][j];
    }
  return r;
}

static tn_mat3 ref_euler(const double a[3], tn_euler_order o) {
  int ax[3];
  tn_euler_axes(o, ax);
  return ref_mul(ref_mul(ref_rot(ax[0], a[0]), ref_rot(ax[1], a[1])),
                 ref_rot(ax[2], a[2]));
}

static double mat_diff(const tn_mat3 *a, const tn_mat3 *b) {
  double d = 0;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      d = fmax(d, fabs(a->m[i][j] - b->m[i][j]));
  return d;
}

/* Distance between two rotations given as quaternions (q and -q equal). */
static double q_diff(tn_quat a, tn_quat b) {
  double d1 = fabs(a.w - b.w) + fabs(a.x - b.x) + fabs(a.y - b.y) +
              fabs(a.z - b.z);
  double d2 = fabs(a.w + b.w) + fabs(a.x + b.x) + fabs(a.y + b.y) +
              fabs(a.z + b.z);
  return fmin(d1, d2);
}

static void assert_vec_near(tn_vec3 a, tn_vec3 b, double eps) {
  if (fabs(a.x - b.x) > eps || fabs(a.y - b.y) > eps || fabs(a.z - b.z) > eps) {
    fprintf(stderr, "got (%.12g %.12g %.12g) want (%.12g %.12g %.12g)\n", a.x,
            a.y, a.z, b.x, b.y, b.z);
    fail();
  }
}

static tn_quat random_quat(tn_test_rng *r) {
  double a[3] = {tn_test_rng_uniform(r, -TN_PI, TN_PI),
                 tn_test_rng_uniform(r, -TN_PI / 2, TN_PI / 2),
                 tn_test_rng_uniform(r, -TN_PI, TN_PI)};
  return tn_quat_from_euler(a, TN_EULER_ZXY);
}

/* ---- tests ---------------------------------------------------------------- */

static void test_known_rotations(void **state) {
  (void)state;
  double a90[3] = {90 * TN_DEG, 0, 0};
  /* Rz(90) maps X to Y, Rx(90) maps Y to Z, Ry(90) maps Z to X. */
  tn_quat rz = tn_quat_from_euler(a90, TN_EULER_ZXY);
  assert_vec_near(tn_q_rotate(rz, tn_v3(1, 0, 0)), tn_v3(0, 1, 0), 1e-15);
  tn_quat rx = tn_quat_from_euler(a90, TN_EULER_XYZ);
  assert_vec_near(tn_q_rotate(rx, tn_v3(0, 1, 0)), tn_v3(0, 0, 1), 1e-15);
  tn_quat ry = tn_quat_from_euler(a90, TN_EULER_YZX);
  assert_vec_near(tn_q_rotate(ry, tn_v3(0, 0, 1)), tn_v3(1, 0, 0), 1e-15);

  /* ZXY with (90, 90, 0) degrees: R = Rz(90) Rx(90). By hand:
   * Rz(90) = [0 -1 0; 1 0 0; 0 0 1], Rx(90) = [1 0 0; 0 0 -1; 0 1 0],
   * product = [0 0 1; 1 0 0; 0 1 0]: X -> Y, Y -> Z, Z -> X. */
  double zxy[3] = {90 * TN_DEG, 90 * TN_DEG, 0};
  tn_quat q = tn_quat_from_euler(zxy, TN_EULER_ZXY);
  tn_mat3 m = tn_m3_from_quat(q);
  tn_mat3 hand = {{{0, 0, 1}, {1, 0, 0}, {0, 1, 0}}};
  assert_true(mat_diff(&m, &hand) < 1e-15);
  assert_vec_near(tn_q_rotate(q, tn_v3(1, 0, 0)), tn_v3(0, 1, 0), 1e-15);
  assert_vec_near(tn_q_rotate(q, tn_v3(0, 1, 0)), tn_v3(0, 0, 1), 1e-15);

  /* ZXY (30, 45, 60) degrees against the hand-multiplied matrix
   * Rz(30) Rx(45) Ry(60), entries worked out with c/s of each angle:
   * [cz cy - sz sx sy, -sz cx, cz sy + sz sx cy;
   *  sz cy + cz sx sy,  cz cx, sz sy - cz sx cy;
   *  -cx sy,            sx,    cx cy]. */
  double t[3] = {30 * TN_DEG, 45 * TN_DEG, 60 * TN_DEG};
  double cz = cos(t[0]), sz = sin(t[0]), cx = cos(t[1]), sx = sin(t[1]),
         cy = cos(t[2]), sy = sin(t[2]);
  tn_mat3 h2 = {{{cz * cy - sz * sx * sy, -sz * cx, cz * sy + sz * sx * cy},
                 {sz * cy + cz * sx * sy, cz * cx, sz * sy - cz * sx * cy},
                 {-cx * sy, sx, cx * cy}}};
  tn_mat3 m2 = tn_m3_from_quat(tn_quat_from_euler(t, TN_EULER_ZXY));
  assert_true(mat_diff(&m2, &h2) < 1e-15);
  /* Spot value: the middle row's middle entry is cos30 cos45 = 0.6123724357 */
  assert_true(fabs(m2.m[1][1] - 0.61237243569579452) < 1e-15);
}

static void test_from_euler_matches_matrices(void **state) {
  (void)state;
  tn_test_rng r;
  tn_test_rng_seed(&r, 1);
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++)
    for (int n = 0; n < 200; n++) {
      double a[3] = {tn_test_rng_uniform(&r, -7, 7),
                     tn_test_rng_uniform(&r, -7, 7),
                     tn_test_rng_uniform(&r, -7, 7)};
      tn_mat3 want = ref_euler(a, (tn_euler_order)o);
      tn_mat3 got = tn_m3_from_quat(tn_quat_from_euler(a, (tn_euler_order)o));
      assert_true(mat_diff(&want, &got) < 1e-14);
    }
}

static void test_euler_round_trip_random(void **state) {
  (void)state;
  tn_test_rng r;
  tn_test_rng_seed(&r, 42);
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++)
    for (int n = 0; n < N_RANDOM; n++) {
      double a[3] = {tn_test_rng_uniform(&r, -TN_PI, TN_PI),
                     tn_test_rng_uniform(&r, -TN_PI / 2 + 1e-3,
                                         TN_PI / 2 - 1e-3),
                     tn_test_rng_uniform(&r, -TN_PI, TN_PI)};
      tn_quat q = tn_quat_from_euler(a, (tn_euler_order)o);
      double e[3];
      tn_euler_from_quat(q, (tn_euler_order)o, e);
      for (int i = 0; i < 3; i++)
        if (fabs(e[i] - a[i]) > 1e-9) {
          fprintf(stderr, "order %s n %d: a %.17g %.17g %.17g e %.17g %.17g %.17g\n",
                  tn_euler_order_name((tn_euler_order)o), n, a[0], a[1], a[2],
                  e[0], e[1], e[2]);
          fail();
        }
      /* And from an arbitrary rotation: the angles are in range and
       * reproduce it. */
      tn_quat p = random_quat(&r);
      tn_euler_from_quat(p, (tn_euler_order)o, e);
      assert_true(e[0] > -TN_PI && e[0] <= TN_PI);
      assert_true(e[1] >= -TN_PI / 2 && e[1] <= TN_PI / 2);
      assert_true(e[2] > -TN_PI && e[2] <= TN_PI);
      assert_true(q_diff(tn_quat_from_euler(e, (tn_euler_order)o), p) < 1e-12);
      /* q and -q are one rotation: the same angles. */
      double en[3];
      tn_euler_from_quat(tn_q_neg(p), (tn_euler_order)o, en);
      for (int i = 0; i < 3; i++)
        assert_true(fabs(tn_wrap_pi(en[i] - e[i])) < 1e-12);
    }
}

static void test_euler_gimbal_lock(void **state) {
  (void)state;
  tn_test_rng r;
  tn_test_rng_seed(&r, 7);
  const double deltas[] = {0, 1e-15, 1e-12, 1e-9, 1e-8, 1e-7, 2e-7, 1e-6,
                           1e-5, 1e-3};
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++)
    for (size_t d = 0; d < sizeof deltas / sizeof deltas[0]; d++)
      for (int sign = -1; sign <= 1; sign += 2)
        for (int n = 0; n < 50; n++) {
          double a[3] = {tn_test_rng_uniform(&r, -TN_PI, TN_PI),
                         sign * (TN_PI / 2 - deltas[d]),
                         tn_test_rng_uniform(&r, -TN_PI, TN_PI)};
          tn_quat q = tn_quat_from_euler(a, (tn_euler_order)o);
          double e[3];
          tn_euler_from_quat(q, (tn_euler_order)o, e);
          /* The rotation is reproduced to double precision, except inside
           * the lock band (cos b < 1e-7) where fixing the first angle at 0
           * costs up to about pi * cos b. */
          tn_quat back = tn_quat_from_euler(e, (tn_euler_order)o);
          double tol = 1e-12 + (deltas[d] <= 1e-7 ? 4 * deltas[d] : 0);
          if (q_diff(back, q) > tol) {
            fprintf(stderr, "order %s delta %g: diff %g\n",
                    tn_euler_order_name((tn_euler_order)o), deltas[d],
                    q_diff(back, q));
            fail();
          }
          assert_true(fabs(e[1] - a[1]) < 1e-6);
          if (deltas[d] == 0) {
            /* Exactly locked: first angle 0 by contract, and the third
             * absorbs the rotation about the locked axis. */
            assert_true(e[0] == 0.0);
            assert_true(fabs(e[1] - sign * TN_PI / 2) < 1e-15);
          }
        }
  /* ZXY, X = 90 deg: the lock couples Z and Y. By hand,
   * Rx(-90) Rz(a) Rx(90) is a rotation by a about Rx(-90) Z = Y, so
   * Rz(a) Rx(90) Ry(c) = Rx(90) Ry(a + c): (30, 90, 20) is (0, 90, 50). */
  double a[3] = {30 * TN_DEG, 90 * TN_DEG, 20 * TN_DEG};
  double e[3];
  tn_euler_from_quat(tn_quat_from_euler(a, TN_EULER_ZXY), TN_EULER_ZXY, e);
  assert_true(e[0] == 0.0);
  assert_true(fabs(e[1] - 90 * TN_DEG) < 1e-15);
  assert_true(fabs(e[2] - 50 * TN_DEG) < 1e-12);
}

static void test_euler_near(void **state) {
  (void)state;
  /* 2 pi multiples: the triple closest to ref is the shifted one. */
  double a[3] = {0.1, 0.2, 0.3};
  tn_quat q = tn_quat_from_euler(a, TN_EULER_ZXY);
  double ref[3] = {2 * TN_PI + 0.12, 0.19, -2 * TN_PI + 0.25};
  double e[3];
  tn_euler_from_quat_near(q, TN_EULER_ZXY, ref, e);
  assert_true(fabs(e[0] - (2 * TN_PI + 0.1)) < 1e-12);
  assert_true(fabs(e[1] - 0.2) < 1e-12);
  assert_true(fabs(e[2] - (-2 * TN_PI + 0.3)) < 1e-12);

  /* The other branch (a + pi, pi - b, c + pi) when ref is near it. */
  double ref2[3] = {0.1 + TN_PI - 0.05, TN_PI - 0.2 + 0.03, 0.3 + TN_PI};
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++) {
    q = tn_quat_from_euler(a, (tn_euler_order)o);
    tn_euler_from_quat_near(q, (tn_euler_order)o, ref2, e);
    assert_true(fabs(e[0] - (0.1 + TN_PI)) < 1e-12);
    assert_true(fabs(e[1] - (TN_PI - 0.2)) < 1e-12);
    assert_true(fabs(e[2] - (0.3 + TN_PI)) < 1e-12);
    assert_true(q_diff(tn_quat_from_euler(e, (tn_euler_order)o), q) < 1e-12);
  }

  /* Gimbal lock: the first angle stays at ref's. */
  double lock[3] = {0.4, TN_PI / 2, -0.9};
  q = tn_quat_from_euler(lock, TN_EULER_YXZ);
  double ref3[3] = {0.7, 1.5, 0.0};
  tn_euler_from_quat_near(q, TN_EULER_YXZ, ref3, e);
  assert_true(e[0] == 0.7);
  assert_true(fabs(e[1] - TN_PI / 2) < 1e-15);
  assert_true(q_diff(tn_quat_from_euler(e, TN_EULER_YXZ), q) < 1e-12);

  /* Unwrapping a sequence frame by frame: a Y spin past 720 degrees with a
   * wobble in X and Z comes back exactly as generated. */
  double prev[3] = {0, 0, 0};
  for (int f = 0; f <= 400; f++) {
    double t = f / 400.0;
    double g[3] = {0.3 * sin(7 * t), 0.4 * cos(5 * t), 4.2 * TN_PI * t};
    q = tn_quat_from_euler(g, TN_EULER_ZXY);
    tn_euler_from_quat_near(q, TN_EULER_ZXY, prev, e);
    for (int i = 0; i < 3; i++) {
      if (fabs(e[i] - g[i]) > 1e-9) {
        fprintf(stderr, "frame %d angle %d: %.12g vs %.12g\n", f, i, e[i], g[i]);
        fail();
      }
      prev[i] = e[i];
    }
  }

  /* Random refs: the chosen triple is never farther from ref than the plain
   * decomposition shifted by 2 pi per angle, and reproduces q. */
  tn_test_rng r;
  tn_test_rng_seed(&r, 99);
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++)
    for (int n = 0; n < 500; n++) {
      tn_quat p = random_quat(&r);
      double rf[3] = {tn_test_rng_uniform(&r, -10, 10),
                      tn_test_rng_uniform(&r, -10, 10),
                      tn_test_rng_uniform(&r, -10, 10)};
      double plain[3];
      tn_euler_from_quat(p, (tn_euler_order)o, plain);
      tn_euler_from_quat_near(p, (tn_euler_order)o, rf, e);
      assert_true(q_diff(tn_quat_from_euler(e, (tn_euler_order)o), p) < 1e-11);
      double dn = 0, dp = 0;
      for (int i = 0; i < 3; i++) {
        double sh = plain[i] + 2 * TN_PI * round((rf[i] - plain[i]) / (2 * TN_PI));
        dp += (sh - rf[i]) * (sh - rf[i]);
        dn += (e[i] - rf[i]) * (e[i] - rf[i]);
      }
      assert_true(dn <= dp + 1e-9);
    }
}

static void test_order_names(void **state) {
  (void)state;
  assert_int_equal(tn_euler_order_parse("zxy"), TN_EULER_ZXY);
  assert_int_equal(tn_euler_order_parse("XYZ"), TN_EULER_XYZ);
  assert_int_equal(tn_euler_order_parse("YzX"), TN_EULER_YZX);
  assert_int_equal(tn_euler_order_parse("XXY"), TN_EINVAL);
  assert_int_equal(tn_euler_order_parse("XY"), TN_EINVAL);
  assert_int_equal(tn_euler_order_parse("XYZW"), TN_EINVAL);
  assert_int_equal(tn_euler_order_parse("ABC"), TN_EINVAL);
  assert_int_equal(tn_euler_order_parse(NULL), TN_EINVAL);
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++) {
    int ax[3];
    tn_euler_axes((tn_euler_order)o, ax);
    assert_int_equal(tn_euler_order_from_axes(ax), o);
    assert_int_equal(tn_euler_order_parse(tn_euler_order_name((tn_euler_order)o)), o);
    const char *nm = tn_euler_order_name((tn_euler_order)o);
    for (int i = 0; i < 3; i++)
      assert_int_equal(nm[i] - 'X', ax[i]);
  }
  int bad[3] = {0, 0, 1};
  assert_int_equal(tn_euler_order_from_axes(bad), TN_EINVAL);
}

static void test_wrap_unwrap(void **state) {
  (void)state;
  assert_true(tn_wrap_pi(TN_PI) == TN_PI);
  assert_true(fabs(tn_wrap_pi(-TN_PI) - TN_PI) < 1e-15);
  assert_true(fabs(tn_wrap_pi(3 * TN_PI / 2) + TN_PI / 2) < 1e-15);
  assert_true(fabs(tn_wrap_pi(-7 * TN_PI / 2) - TN_PI / 2) < 1e-14);
  assert_true(tn_wrap_pi(0.5) == 0.5);
  assert_true(fabs(tn_wrap_pi(720 * TN_DEG + 0.25) - 0.25) < 1e-13);

  /* Interleaved pairs (stride 2): the first series wraps at +-180 deg. */
  double a[] = {170 * TN_DEG, 1, -170 * TN_DEG, 2, -150 * TN_DEG, 3,
                179 * TN_DEG, 4};
  tn_unwrap_angles(a, 4, 2);
  assert_true(fabs(a[0] - 170 * TN_DEG) < 1e-15);
  assert_true(fabs(a[2] - 190 * TN_DEG) < 1e-13);
  assert_true(fabs(a[4] - 210 * TN_DEG) < 1e-13);
  assert_true(fabs(a[6] - 179 * TN_DEG) < 1e-13);
  assert_true(a[1] == 1 && a[3] == 2 && a[5] == 3 && a[7] == 4);
}

static void test_slerp(void **state) {
  (void)state;
  tn_quat id = tn_q_identity();
  tn_quat rz90 = tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI / 2);
  assert_true(q_diff(tn_q_slerp(id, rz90, 0), id) < 1e-15);
  assert_true(q_diff(tn_q_slerp(id, rz90, 1), rz90) < 1e-15);
  /* Midpoint is Rz(45); a quarter is Rz(22.5). */
  tn_quat mid = tn_q_slerp(id, rz90, 0.5);
  assert_true(q_diff(mid, tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI / 4)) < 1e-15);
  assert_vec_near(tn_q_rotate(mid, tn_v3(1, 0, 0)),
                  tn_v3(sqrt(0.5), sqrt(0.5), 0), 1e-15);
  tn_quat quarter = tn_q_slerp(id, rz90, 0.25);
  assert_true(fabs(tn_q_angle(quarter) - TN_PI / 8) < 1e-15);
  /* q and -q give the same path. */
  assert_true(q_diff(tn_q_slerp(id, tn_q_neg(rz90), 0.5), mid) < 1e-15);
  /* Shortest path: Rz(300) is -60 about Z, so half way is Rz(-30), not
   * Rz(150). */
  tn_quat rz300 = tn_q_axis_angle(tn_v3(0, 0, 1), 300 * TN_DEG);
  tn_quat h = tn_q_slerp(id, rz300, 0.5);
  assert_true(fabs(tn_q_angle(h) - 30 * TN_DEG) < 1e-14);
  assert_vec_near(tn_q_rotate(h, tn_v3(1, 0, 0)),
                  tn_v3(cos(-30 * TN_DEG), sin(-30 * TN_DEG), 0), 1e-14);
  /* Nearly equal inputs use the lerp fallback and stay unit length. */
  tn_quat e1 = tn_q_axis_angle(tn_v3(0, 1, 0), 1e-7);
  tn_quat m = tn_q_slerp(id, e1, 0.5);
  assert_true(fabs(tn_q_dot(m, m) - 1) < 1e-15);
  assert_true(fabs(tn_q_angle(m) - 0.5e-7) < 1e-15);
  /* Random pairs: the slerp angle is linear in t. */
  tn_test_rng r;
  tn_test_rng_seed(&r, 5);
  for (int n = 0; n < 500; n++) {
    tn_quat a = random_quat(&r), b = random_quat(&r);
    double t = tn_test_rng_uniform(&r, 0, 1);
    tn_quat s = tn_q_slerp(a, b, t);
    double total = tn_q_angle_between(a, b);
    assert_true(fabs(tn_q_angle_between(a, s) - t * total) < 1e-9);
    assert_true(fabs(tn_q_angle_between(s, b) - (1 - t) * total) < 1e-9);
  }
}

static void test_log_exp(void **state) {
  (void)state;
  tn_quat rz90 = tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI / 2);
  assert_vec_near(tn_q_log(rz90), tn_v3(0, 0, TN_PI / 2), 1e-15);
  assert_vec_near(tn_q_log(tn_q_neg(rz90)), tn_v3(0, 0, TN_PI / 2), 1e-15);
  /* Rz(270) is the longer way round: log gives the shorter -90. */
  tn_quat rz270 = tn_q_axis_angle(tn_v3(0, 0, 1), 270 * TN_DEG);
  assert_vec_near(tn_q_log(rz270), tn_v3(0, 0, -TN_PI / 2), 1e-14);
  assert_vec_near(tn_q_log(tn_q_identity()), tn_v3(0, 0, 0), 0);
  assert_true(q_diff(tn_q_exp(tn_v3(0, 0, 0)), tn_q_identity()) == 0);
  /* Small angles: no division by zero, and exact to first order. */
  tn_vec3 tiny = tn_v3(1e-9, -2e-9, 3e-9);
  assert_vec_near(tn_q_log(tn_q_exp(tiny)), tiny, 1e-22);
  tn_quat qt = tn_q_exp(tiny);
  assert_true(fabs(qt.x - 0.5e-9) < 1e-24);
  tn_test_rng r;
  tn_test_rng_seed(&r, 11);
  for (int n = 0; n < 2000; n++) {
    tn_vec3 axis = tn_v3_normalize(tn_v3(tn_test_rng_uniform(&r, -1, 1),
                                         tn_test_rng_uniform(&r, -1, 1),
                                         tn_test_rng_uniform(&r, -1, 1)));
    double ang = n < 1000 ? tn_test_rng_uniform(&r, 0, TN_PI - 1e-6)
                          : pow(10, tn_test_rng_uniform(&r, -12, -3));
    tn_vec3 v = tn_v3_scale(axis, ang);
    tn_quat q = tn_q_exp(v);
    assert_true(fabs(tn_q_dot(q, q) - 1) < 1e-14);
    assert_true(q_diff(q, tn_q_axis_angle(axis, ang)) < 1e-15);
    assert_vec_near(tn_q_log(q), v, 1e-12 * (ang > 1 ? ang : 1));
  }
}

static void test_swing_twist(void **state) {
  (void)state;
  /* By hand: Rx(40) Ry(25) about Y is swing Rx(40), twist Ry(25). */
  tn_quat rx = tn_q_axis_angle(tn_v3(1, 0, 0), 40 * TN_DEG);
  tn_quat ry = tn_q_axis_angle(tn_v3(0, 1, 0), 25 * TN_DEG);
  tn_quat sw, tw;
  double ang = tn_q_swing_twist(tn_q_mul(rx, ry), tn_v3(0, 1, 0), &sw, &tw);
  assert_true(fabs(ang - 25 * TN_DEG) < 1e-14);
  assert_true(q_diff(sw, rx) < 1e-14);
  assert_true(q_diff(tw, ry) < 1e-14);
  /* Negative twist. */
  ang = tn_q_swing_twist(tn_q_axis_angle(tn_v3(0, 0, 1), -100 * TN_DEG),
                         tn_v3(0, 0, 1), &sw, NULL);
  assert_true(fabs(ang + 100 * TN_DEG) < 1e-14);
  assert_true(q_diff(sw, tn_q_identity()) < 1e-14);
  /* Half turn about a perpendicular axis: twist is the identity. */
  ang = tn_q_swing_twist(tn_q_axis_angle(tn_v3(1, 0, 0), TN_PI),
                         tn_v3(0, 1, 0), &sw, &tw);
  assert_true(ang == 0.0);
  assert_true(q_diff(tw, tn_q_identity()) == 0.0);
  assert_true(q_diff(sw, tn_q_axis_angle(tn_v3(1, 0, 0), TN_PI)) < 1e-15);

  tn_test_rng r;
  tn_test_rng_seed(&r, 3);
  for (int n = 0; n < 2000; n++) {
    tn_quat q = random_quat(&r);
    tn_vec3 axis = tn_v3_normalize(tn_v3(tn_test_rng_uniform(&r, -1, 1),
                                         tn_test_rng_uniform(&r, -1, 1),
                                         tn_test_rng_uniform(&r, -1, 1)));
    ang = tn_q_swing_twist(q, axis, &sw, &tw);
    assert_true(ang > -TN_PI && ang <= TN_PI);
    tn_quat back = tn_q_mul(sw, tw);
    assert_true(q_diff(back, q) < 1e-14);
    tn_vec3 tv = tn_v3(tw.x, tw.y, tw.z), sv = tn_v3(sw.x, sw.y, sw.z);
    /* twist axis parallel, swing axis perpendicular */
    assert_true(tn_v3_len(tn_v3_cross(tv, axis)) < 1e-14);
    assert_true(fabs(tn_v3_dot(sv, axis)) < 1e-14);
    assert_true(fabs(tn_q_dot(sw, sw) - 1) < 1e-14);
    /* the returned angle is the twist's */
    assert_true(q_diff(tw, tn_q_axis_angle(axis, ang)) < 1e-13);
  }
}

static void test_mat3(void **state) {
  (void)state;
  /* Every Shepperd branch: identity (trace), half turns about X, Y, Z
   * (trace -1, one diagonal term largest), and random rotations. */
  tn_quat cases[] = {
      tn_q_identity(),
      tn_q_axis_angle(tn_v3(1, 0, 0), TN_PI),
      tn_q_axis_angle(tn_v3(0, 1, 0), TN_PI),
      tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI),
      tn_q_axis_angle(tn_v3_normalize(tn_v3(1, 1, 1)), 179.9 * TN_DEG),
      tn_q_axis_angle(tn_v3(1, 0, 0), 170 * TN_DEG),
      tn_q_axis_angle(tn_v3(0, 1, 0), -170 * TN_DEG),
      tn_q_axis_angle(tn_v3(0, 0, 1), 175 * TN_DEG),
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    tn_mat3 m = tn_m3_from_quat(cases[i]);
    tn_quat q = tn_quat_from_m3(&m);
    assert_true(q.w >= 0);
    assert_true(q_diff(q, cases[i]) < 1e-15);
  }
  tn_mat3 rz = ref_rot(2, TN_PI / 2);
  tn_quat qz = tn_quat_from_m3(&rz);
  assert_true(fabs(qz.w - sqrt(0.5)) < 1e-15 && fabs(qz.z - sqrt(0.5)) < 1e-15);
  tn_test_rng r;
  tn_test_rng_seed(&r, 17);
  for (int n = 0; n < 2000; n++) {
    tn_quat q = random_quat(&r);
    tn_mat3 m = tn_m3_from_quat(q);
    tn_mat3 mt = tn_m3_transpose(&m);
    tn_mat3 i3 = tn_m3_mul(&m, &mt), id = tn_m3_identity();
    assert_true(mat_diff(&i3, &id) < 1e-14);
    assert_true(q_diff(tn_quat_from_m3(&m), q) < 1e-14);
    tn_vec3 v = tn_v3(tn_test_rng_uniform(&r, -2, 2),
                      tn_test_rng_uniform(&r, -2, 2),
                      tn_test_rng_uniform(&r, -2, 2));
    assert_vec_near(tn_m3_apply(&m, v), tn_q_rotate(q, v), 1e-14);
    /* Products agree: matrix of q1 q2 = matrix(q1) matrix(q2). */
    tn_quat p = random_quat(&r);
    tn_mat3 mp = tn_m3_from_quat(p);
    tn_mat3 prod = tn_m3_mul(&m, &mp);
    tn_mat3 mq = tn_m3_from_quat(tn_q_mul(q, p));
    assert_true(mat_diff(&prod, &mq) < 1e-14);
  }
}

static void test_mat4(void **state) {
  (void)state;
  tn_quat rz = tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI / 2);
  tn_mat4 a = tn_m4_from_rt(rz, tn_v3(1, 2, 3));
  /* Rz(90) (1,0,0) = (0,1,0), plus (1,2,3). */
  assert_vec_near(tn_m4_apply_point(&a, tn_v3(1, 0, 0)), tn_v3(1, 3, 3), 1e-15);
  tn_mat4 b = tn_m4_from_rt(tn_q_identity(), tn_v3(0, 0, 5));
  tn_mat4 ab = tn_m4_mul(&a, &b);
  /* b first: (1,0,5); then a: (0,1,5) + (1,2,3) = (1,3,8). */
  assert_vec_near(tn_m4_apply_point(&ab, tn_v3(1, 0, 0)), tn_v3(1, 3, 8), 1e-15);
  tn_mat4 id = tn_m4_identity();
  tn_mat4 ai = tn_m4_mul(&a, &id);
  for (int i = 0; i < 4; i++)
    for (int j = 0; j < 4; j++)
      assert_true(ai.m[i][j] == a.m[i][j]);
  assert_true(a.m[3][0] == 0 && a.m[3][3] == 1);
}

static void test_angles_from_to(void **state) {
  (void)state;
  tn_quat q = tn_q_axis_angle(tn_v3(0, 1, 0), 100 * TN_DEG);
  assert_true(fabs(tn_q_angle(q) - 100 * TN_DEG) < 1e-14);
  assert_true(fabs(tn_q_angle(tn_q_neg(q)) - 100 * TN_DEG) < 1e-14);
  /* 300 deg is 60 the other way. */
  assert_true(fabs(tn_q_angle(tn_q_axis_angle(tn_v3(0, 1, 0), 300 * TN_DEG)) -
                   60 * TN_DEG) < 1e-14);
  tn_quat p = tn_q_axis_angle(tn_v3(0, 1, 0), 30 * TN_DEG);
  assert_true(fabs(tn_q_angle_between(p, q) - 70 * TN_DEG) < 1e-14);

  tn_quat ft = tn_q_from_to(tn_v3(1, 0, 0), tn_v3(0, 1, 0));
  assert_true(q_diff(ft, tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI / 2)) < 1e-15);
  const tn_vec3 froms[] = {tn_v3(1, 0, 0), tn_v3(0, 1, 0), tn_v3(0, 0, 1),
                           tn_v3_normalize(tn_v3(1, -2, 3))};
  for (size_t i = 0; i < sizeof froms / sizeof froms[0]; i++) {
    tn_vec3 f = froms[i], t = tn_v3_scale(f, -1);
    tn_quat h = tn_q_from_to(f, t);
    assert_vec_near(tn_q_rotate(h, f), t, 1e-15);
    assert_true(fabs(tn_q_angle(h) - TN_PI) < 1e-15);
  }
  tn_test_rng r;
  tn_test_rng_seed(&r, 23);
  for (int n = 0; n < 500; n++) {
    tn_vec3 f = tn_v3_normalize(tn_v3(tn_test_rng_uniform(&r, -1, 1),
                                      tn_test_rng_uniform(&r, -1, 1),
                                      tn_test_rng_uniform(&r, -1, 1)));
    tn_vec3 t = tn_v3_normalize(tn_v3(tn_test_rng_uniform(&r, -1, 1),
                                      tn_test_rng_uniform(&r, -1, 1),
                                      tn_test_rng_uniform(&r, -1, 1)));
    tn_quat h = tn_q_from_to(f, t);
    assert_vec_near(tn_q_rotate(h, f), t, 1e-13);
    /* smallest: the angle is the angle between the vectors */
    assert_true(fabs(tn_q_angle(h) - acos(fmax(-1, fmin(1, tn_v3_dot(f, t))))) <
                1e-7);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_known_rotations),
      cmocka_unit_test(test_from_euler_matches_matrices),
      cmocka_unit_test(test_euler_round_trip_random),
      cmocka_unit_test(test_euler_gimbal_lock),
      cmocka_unit_test(test_euler_near),
      cmocka_unit_test(test_order_names),
      cmocka_unit_test(test_wrap_unwrap),
      cmocka_unit_test(test_slerp),
      cmocka_unit_test(test_log_exp),
      cmocka_unit_test(test_swing_twist),
      cmocka_unit_test(test_mat3),
      cmocka_unit_test(test_mat4),
      cmocka_unit_test(test_angles_from_to),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
