/* Filters and multiresolution bands: Butterworth design against the analytic
 * response, filtered sinusoids against |H|^2 computed here from the closed
 * form, zero phase, rotations through +-180 degrees, Gaussian and
 * Savitzky-Golay against their own closed forms, band recombination against
 * the pyramid's transfer function worked out independently. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/filter.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void assert_near(double a, double b, double eps) {
  if (!(fabs(a - b) <= eps)) {
    fprintf(stderr, "%.17g != %.17g (eps %g)\n", a, b, eps);
    fail();
  }
}

/* Root "hips" (6 channels) and "arm" (ZXY) with an End Site. */
static tn_clip *make_clip(int n, double ft) {
  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "hips", -1, tn_v3(0, 1, 0)), 0);
  assert_int_equal(tn_skeleton_add(s, "arm", 0, tn_v3(0, 0.5, 0)), 1);
  assert_int_equal(tn_skeleton_add(s, "arm_end", 1, tn_v3(0.3, 0, 0)), 2);
  const uint8_t root_ch[6] = {TN_CH_XPOS, TN_CH_YPOS, TN_CH_ZPOS,
                              TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
  memcpy(s->joints[0].channels, root_ch, 6);
  s->joints[0].n_channels = 6;
  const uint8_t arm_ch[3] = {TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
  memcpy(s->joints[1].channels, arm_ch, 3);
  s->joints[1].n_channels = 3;
  s->joints[2].end_site = 1;
  assert_int_equal(tn_skeleton_finish(s), 0);
  tn_clip *c;
  assert_int_equal(tn_clip_new(&c, s, n, ft), 0);
  for (int f = 0; f < n; f++)
    tn_clip_pos(c, f)[0] = tn_v3(0, 1, 0);
  return c;
}

static tn_quat axis_rot(int axis, double a) {
  tn_vec3 v = tn_v3(axis == 0, axis == 1, axis == 2);
  return tn_q_axis_angle(v, a);
}

/* Signed angle of a rotation known to be about `axis`. */
static double axis_angle(tn_quat q, int axis) {
  double s = axis == 0 ? q.x : axis == 1 ? q.y : q.z;
  return 2 * atan2(s, q.w);
}

/* Least-squares amplitude of sin and cos at frequency f_hz over samples
 * [i0, i1) of x (integer periods, so the two are orthogonal). */
static void fit(const double *x, int i0, int i1, double f_hz, double rate,
                double *a_sin, double *a_cos) {
  double ss = 0, sc = 0, nn = 0, cc = 0;
  for (int i = i0; i < i1; i++) {
    double w = 2 * TN_PI * f_hz * i / rate;
    ss += x[i] * sin(w);
    sc += x[i] * cos(w);
    nn += sin(w) * sin(w);
    cc += cos(w) * cos(w);
  }
  *a_sin = ss / nn;
  *a_cos = sc / cc;
}

/* |H| of a digital Butterworth designed by the prewarped bilinear transform:
 * the analog 1 / sqrt(1 + (w / wc)^2n) at w = tan(pi f / fs) (the bilinear
 * frequency map). At f = fc it is 1/sqrt(2) whatever the order. */
static double butter_mag(double f, double fc, double fs, int order) {
  double r = tan(TN_PI * f / fs) / tan(TN_PI * fc / fs);
  return 1 / sqrt(1 + pow(r, 2 * order));
}

static void test_butter_design(void **state) {
  (void)state;
  tn_biquad sos[(TN_FILTER_MAX_ORDER + 1) / 2];
  for (int order = 1; order <= 8; order++) {
    int ns = tn_filter_butter_design(order, 6, 120, sos);
    assert_int_equal(ns, (order + 1) / 2);
    double freqs[] = {0, 1, 3, 6, 10, 20, 40};
    for (size_t k = 0; k < sizeof freqs / sizeof freqs[0]; k++) {
      /* |H(e^jw)| = prod |b0 + b1 z^-1 + b2 z^-2| / |1 + a1 z^-1 + a2 z^-2|
       * with z^-k = cos(k w) - j sin(k w). */
      double w = 2 * TN_PI * freqs[k] / 120, h = 1;
      for (int s = 0; s < ns; s++) {
        double nr = sos[s].b0 + sos[s].b1 * cos(w) + sos[s].b2 * cos(2 * w);
        double ni = -sos[s].b1 * sin(w) - sos[s].b2 * sin(2 * w);
        double dr = 1 + sos[s].a1 * cos(w) + sos[s].a2 * cos(2 * w);
        double di = -sos[s].a1 * sin(w) - sos[s].a2 * sin(2 * w);
        h *= sqrt((nr * nr + ni * ni) / (dr * dr + di * di));
      }
      assert_near(h, butter_mag(freqs[k], 6, 120, order), 1e-10);
    }
  }
  /* At the cutoff a single pass is -3 dB for any order. */
  assert_near(butter_mag(6, 6, 120, 5), 1 / sqrt(2.0), 1e-15);
  assert_int_equal(tn_filter_butter_design(4, 60, 120, sos), TN_ERANGE);
  assert_int_equal(tn_filter_butter_design(4, 0, 120, sos), TN_ERANGE);
  assert_int_equal(tn_filter_butter_design(0, 6, 120, sos), TN_EINVAL);
  assert_int_equal(tn_filter_butter_design(TN_FILTER_MAX_ORDER + 1, 6, 120, sos),
                   TN_EINVAL);
}

/* A single-axis rotation of the arm carrying three sinusoids (well below,
 * at, and above the cutoff): after the zero-phase filter each keeps its
 * phase and is scaled by |H|^2, and the pass-band one passes at ~1. */
static void test_butter_sinusoids(void **state) {
  (void)state;
  const double fs = 100, fc = 5;
  const int n = 2001, order = 4;
  const double f[3] = {0.5, 5, 10}, amp[3] = {0.4, 0.2, 0.1};
  for (int axis = 0; axis < 3; axis++) {
    tn_clip *c = make_clip(n, 1 / fs);
    for (int i = 0; i < n; i++) {
      double a = 0;
      for (int k = 0; k < 3; k++)
        a += amp[k] * sin(2 * TN_PI * f[k] * i / fs);
      tn_clip_rot(c, i)[1] = axis_rot(axis, a);
    }
    tn_filter_spec sp = {.kind = TN_FILTER_BUTTER, .cutoff_hz = fc, .order = order};
    tn_clip *o;
    assert_int_equal(tn_filter_clip(c, &sp, NULL, 1, &o), 0);
    double *x = calloc(n, sizeof *x);
    for (int i = 0; i < n; i++)
      x[i] = axis_angle(tn_clip_rot(o, i)[1], axis);
    for (int k = 0; k < 3; k++) {
      double as, ac;
      fit(x, 400, 1600, f[k], fs, &as, &ac);
      double h = butter_mag(f[k], fc, fs, order);
      assert_near(as / amp[k], h * h, 2e-4);
      assert_near(ac / amp[k], 0, 2e-4); /* zero phase: no cosine part */
    }
    double as, ac;
    fit(x, 400, 1600, 5, fs, &as, &ac);
    assert_near(as / 0.2, 0.5, 2e-4); /* filtfilt at the cutoff */
    fit(x, 400, 1600, 0.5, fs, &as, &ac);
    assert_near(as / 0.4, 1, 1e-3); /* pass band */
    /* The analog formula 1 / (1 + (f / fc)^2n), squared, agrees where the
     * bilinear frequency warping is negligible (well below fs / 2). */
    assert_near(as / 0.4, 1 / (1 + pow(0.5 / fc, 2 * order)), 1e-3);
    /* The root did not move and was not touched. */
    assert_true(tn_q_angle(tn_clip_rot(o, 1000)[0]) < 1e-12);
    free(x);
    tn_clip_free(c);
    tn_clip_free(o);
  }
}

/* A bump centred on frame 300: the filtered peak is on the same frame (a
 * causal filter of this order would put it several frames later). */
static void test_zero_phase_peak(void **state) {
  (void)state;
  const int n = 601;
  tn_clip *c = make_clip(n, 0.01);
  for (int i = 0; i < n; i++) {
    double t = (i - 300) * 0.01;
    tn_clip_rot(c, i)[1] = axis_rot(2, 0.8 * exp(-t * t / (2 * 0.05 * 0.05)));
    tn_clip_pos(c, i)[0] = tn_v3(0, 1 + 0.1 * exp(-t * t / 0.005), 0);
  }
  tn_filter_spec sp = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 3, .order = 6};
  tn_clip *o;
  assert_int_equal(tn_filter_clip(c, &sp, NULL, 1, &o), 0);
  int best = 0, bestp = 0;
  for (int i = 0; i < n; i++) {
    if (axis_angle(tn_clip_rot(o, i)[1], 2) > axis_angle(tn_clip_rot(o, best)[1], 2))
      best = i;
    if (tn_clip_pos(o, i)[0].y > tn_clip_pos(o, bestp)[0].y)
      bestp = i;
  }
  assert_int_equal(best, 300);
  assert_int_equal(bestp, 300);
  /* It did filter: the peak is lower and wider. */
  assert_true(axis_angle(tn_clip_rot(o, 300)[1], 2) < 0.6);
  tn_clip_free(c);
  tn_clip_free(o);
}

/* Root yaw oscillating about 180 degrees, so its Euler angle would jump
 * between +180 and -180 every half period: the filtered rotation follows
 * the smooth expected one with no flip. */
static void test_cross_180(void **state) {
  (void)state;
  const int n = 1001;
  const double fs = 100;
  tn_clip *c = make_clip(n, 1 / fs);
  for (int i = 0; i < n; i++) {
    double a = TN_PI + 0.3 * sin(2 * TN_PI * 1 * i / fs) +
               0.05 * sin(2 * TN_PI * 25 * i / fs);
    tn_clip_rot(c, i)[0] = axis_rot(1, a);
  }
  tn_filter_spec sp = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 6, .order = 4};
  unsigned char mask[3] = {1, 0, 0};
  tn_clip *o;
  assert_int_equal(tn_filter_clip(c, &sp, mask, 1, &o), 0);
  double h1 = butter_mag(1, 6, fs, 4), h25 = butter_mag(25, 6, fs, 4);
  for (int i = 100; i < n - 100; i++) {
    double a = TN_PI + 0.3 * h1 * h1 * sin(2 * TN_PI * i / fs) +
               0.05 * h25 * h25 * sin(2 * TN_PI * 25 * i / fs);
    assert_true(tn_q_angle_between(tn_clip_rot(o, i)[0], axis_rot(1, a)) < 1e-3);
  }
  for (int i = 1; i < n; i++)
    assert_true(tn_q_angle_between(tn_clip_rot(o, i)[0],
                                   tn_clip_rot(o, i - 1)[0]) < 0.03);
  tn_clip_free(c);
  tn_clip_free(o);
}

/* A root spinning through several turns about a wobbling axis takes the
 * quaternion path: the spin survives and the wobble noise is removed. */
static void test_spin_quaternion_path(void **state) {
  (void)state;
  const int n = 1201;
  const double fs = 120;
  tn_clip *c = make_clip(n, 1 / fs);
  for (int i = 0; i < n; i++) {
    double t = i / fs;
    tn_quat spin = axis_rot(1, 2 * TN_PI * 0.5 * t); /* 5 turns in 10 s */
    tn_quat noise = axis_rot(0, 0.02 * sin(2 * TN_PI * 40 * t));
    tn_clip_rot(c, i)[0] = tn_q_mul(spin, noise);
  }
  tn_filter_spec sp = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 5, .order = 4};
  tn_clip *o;
  assert_int_equal(tn_filter_clip(c, &sp, NULL, 0, &o), 0);
  for (int i = 60; i < n - 60; i++) {
    tn_quat want = axis_rot(1, 2 * TN_PI * 0.5 * i / fs);
    assert_true(tn_q_angle_between(tn_clip_rot(o, i)[0], want) < 2e-3);
  }
  tn_clip_free(c);
  tn_clip_free(o);
}

/* Gaussian: a sinusoid is scaled by exp(-(w sigma)^2 / 2), the transform of
 * the Gaussian (the sampled kernel's aliasing is below 1e-8 at 2 samples of
 * sigma). */
static void test_gauss(void **state) {
  (void)state;
  const int n = 2001;
  const double fs = 100, sigma = 0.02;
  double *x = calloc(n, sizeof *x);
  for (int i = 0; i < n; i++)
    x[i] = sin(2 * TN_PI * 5 * i / fs);
  tn_filter_spec sp = {.kind = TN_FILTER_GAUSS, .sigma_s = sigma};
  assert_int_equal(tn_filter_signal(&sp, fs, x, n, 1), 0);
  double as, ac;
  fit(x, 200, 1800, 5, fs, &as, &ac);
  double w = 2 * TN_PI * 5;
  assert_near(as, exp(-0.5 * w * w * sigma * sigma), 1e-4); /* 4-sigma truncation */
  assert_near(ac, 0, 1e-9);
  sp.sigma_s = 0;
  assert_int_equal(tn_filter_signal(&sp, fs, x, n, 1), TN_EINVAL);
  free(x);
}

/* Savitzky-Golay of order p reproduces any polynomial of degree <= p
 * everywhere, ends included; a parabola through order 1 is not reproduced
 * (the test can fail). Strided signals work in place. */
static void test_savgol(void **state) {
  (void)state;
  const int n = 50;
  double x[2 * 50];
  for (int i = 0; i < n; i++) {
    double t = i * 0.1;
    x[2 * i] = 1 - 2 * t + 0.5 * t * t - 0.1 * t * t * t;
    x[2 * i + 1] = -7;
  }
  tn_filter_spec sp = {.kind = TN_FILTER_SAVGOL, .window = 11, .poly_order = 3};
  assert_int_equal(tn_filter_signal(&sp, 10, x, n, 2), 0);
  for (int i = 0; i < n; i++) {
    double t = i * 0.1;
    assert_near(x[2 * i], 1 - 2 * t + 0.5 * t * t - 0.1 * t * t * t, 1e-9);
    assert_near(x[2 * i + 1], -7, 0);
  }
  double y[50];
  for (int i = 0; i < n; i++)
    y[i] = (i - 25.0) * (i - 25.0);
  sp.poly_order = 1;
  assert_int_equal(tn_filter_signal(&sp, 10, y, n, 1), 0);
  /* The mean of (k)^2 over k = -5..5 is 10: a line fit lifts the parabola's
   * centre by exactly that. */
  assert_near(y[25], 10, 1e-9);
  sp.window = 10;
  assert_int_equal(tn_filter_signal(&sp, 10, y, n, 1), TN_EINVAL);
  sp.window = 51;
  assert_int_equal(tn_filter_signal(&sp, 10, y, n, 1), TN_ERANGE);
}

/* ---- bands ------------------------------------------------------------------ */

/* The pyramid's transfer function, from its definition: G0 = 1 and
 * G(k+1) = G(k) (6 + 8 cos(2^k w) + 2 cos(2^(k+1) w)) / 16; band k passes
 * G(k) - G(k+1), the last band G(L). */
static double bands_gain(double w, int levels, const double *g, int ng) {
  double h = 1, sum = 0;
  for (int k = 0; k < levels; k++) {
    double s = ldexp(1, k);
    double next = h * (6 + 8 * cos(s * w) + 2 * cos(2 * s * w)) / 16;
    sum += (k < ng ? g[k] : 1) * (h - next);
    h = next;
  }
  return sum + (levels < ng ? g[levels] : 1) * h;
}

static void test_band_count(void **state) {
  (void)state;
  assert_int_equal(tn_filter_band_count(1), 1);
  assert_int_equal(tn_filter_band_count(2), 1);
  assert_int_equal(tn_filter_band_count(3), 2);   /* 2^1 <= 2 */
  assert_int_equal(tn_filter_band_count(1025), 11); /* 2^10 <= 1024 */
  assert_int_equal(tn_filter_band_count(1024), 10);
}

/* Every gain 1: the clip comes back to rounding, for arbitrary 3-D
 * rotations and translations. */
static void test_bands_identity(void **state) {
  (void)state;
  const int n = 777;
  tn_clip *c = make_clip(n, 1 / 120.0);
  tn_test_rng r;
  tn_test_rng_seed(&r, 42);
  for (int i = 0; i < n; i++) {
    double t = i / 120.0;
    tn_clip_rot(c, i)[0] = tn_q_normalize(
        tn_q(1, 0.3 * sin(t), 2 * sin(0.7 * t), tn_test_rng_uniform(&r, -0.1, 0.1)));
    tn_clip_rot(c, i)[1] = tn_q_normalize(tn_q(
        tn_test_rng_uniform(&r, -1, 1), tn_test_rng_uniform(&r, -1, 1),
        tn_test_rng_uniform(&r, -1, 1), tn_test_rng_uniform(&r, -1, 1)));
    tn_clip_pos(c, i)[0] = tn_v3(t, 1 + tn_test_rng_uniform(&r, -0.1, 0.1), -t * t);
  }
  double gains[10] = {1, 1, 1, 1, 1, 1, 1, 1, 1, 1};
  tn_clip *o;
  assert_int_equal(tn_filter_bands_clip(c, gains, 10, NULL, 1, &o), 0);
  for (int i = 0; i < n; i++) {
    for (int j = 0; j < 2; j++)
      assert_true(tn_q_angle_between(tn_clip_rot(o, i)[j], tn_clip_rot(c, i)[j]) <= 1e-9);
    tn_vec3 d = tn_v3_sub(tn_clip_pos(o, i)[0], tn_clip_pos(c, i)[0]);
    assert_true(tn_v3_len(d) <= 1e-9);
  }
  tn_clip_free(o);
  assert_int_equal(tn_filter_bands_clip(c, NULL, 0, NULL, 1, &o), 0);
  tn_clip_free(o);
  double many[20] = {0};
  assert_int_equal(tn_filter_bands_clip(c, many, 20, NULL, 1, &o), TN_ERANGE);
  assert_null(o);
  tn_clip_free(c);
}

/* A slow and a fast sinusoid on one axis (integer periods starting at phase
 * zero, so odd reflection continues them exactly and even the widest levels
 * see no edge): each comes out scaled by the pyramid's gain at its
 * frequency, worked out above, for several gain settings. */
static void test_bands_two_frequencies(void **state) {
  (void)state;
  const int n = 1025, levels = 10;
  const double fs = 1024, f_slow = 4, f_fast = 128, a_slow = 0.5, a_fast = 0.05;
  const double settings[3][11] = {
      {0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1}, /* remove the finest three bands */
      {1, 1, 1, 1, 1, 2, 2, 2, 1, 1, 1}, /* exaggerate the broad motion */
      {3, 2, 0.5, 1, 1, 1, 0.5, 1, 1, 1, 1},
  };
  for (int s = 0; s < 3; s++) {
    tn_clip *c = make_clip(n, 1 / fs);
    for (int i = 0; i < n; i++) {
      double a = a_slow * sin(2 * TN_PI * f_slow * i / fs) +
                 a_fast * sin(2 * TN_PI * f_fast * i / fs);
      tn_clip_rot(c, i)[1] = axis_rot(0, a);
    }
    tn_clip *o;
    assert_int_equal(tn_filter_bands_clip(c, settings[s], 11, NULL, 1, &o), 0);
    double *x = calloc(n, sizeof *x);
    for (int i = 0; i < n; i++)
      x[i] = axis_angle(tn_clip_rot(o, i)[1], 0);
    double as, ac;
    fit(x, 0, n - 1, f_slow, fs, &as, &ac);
    double want = bands_gain(2 * TN_PI * f_slow / fs, levels, settings[s], 11);
    assert_near(as, a_slow * want, 1e-6);
    fit(x, 0, n - 1, f_fast, fs, &as, &ac);
    want = bands_gain(2 * TN_PI * f_fast / fs, levels, settings[s], 11);
    assert_near(as, a_fast * want, 1e-6);
    /* The gains did something measurable in each setting. */
    assert_true(fabs(want - 1) > 0.05 ||
                fabs(bands_gain(2 * TN_PI * f_slow / fs, levels, settings[s], 11) - 1) > 0.05);
    free(x);
    tn_clip_free(c);
    tn_clip_free(o);
  }
  /* Removing the finest three bands deletes the fast one (1/8 of the rate):
   * the third level's kernel, taps 4 apart, has a zero at w = pi / 4. */
  assert_true(fabs(bands_gain(2 * TN_PI / 8, levels, settings[0], 11)) < 1e-12);
}

static void test_bad_args(void **state) {
  (void)state;
  tn_clip *c = make_clip(10, 0.01), *o = (tn_clip *)1;
  tn_filter_spec sp = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 60, .order = 2};
  assert_int_equal(tn_filter_clip(c, &sp, NULL, 1, &o), TN_ERANGE);
  assert_null(o);
  assert_int_equal(tn_filter_clip(NULL, &sp, NULL, 1, &o), TN_EINVAL);
  sp.kind = (tn_filter_kind)99;
  assert_int_equal(tn_filter_clip(c, &sp, NULL, 1, &o), TN_EINVAL);
  /* One frame: nothing to filter, a copy comes back. */
  tn_clip *one = make_clip(1, 0.01);
  sp = (tn_filter_spec){.kind = TN_FILTER_BUTTER, .cutoff_hz = 6, .order = 2};
  assert_int_equal(tn_filter_clip(one, &sp, NULL, 1, &o), 0);
  assert_int_equal(o->n_frames, 1);
  tn_clip_free(o);
  tn_clip_free(one);
  tn_clip_free(c);
}

/* Filters and bands fail cleanly at each allocation, then succeed. */
static void test_alloc_failures(void **state) {
  (void)state;
  tn_clip *c = make_clip(200, 0.01);
  for (int i = 0; i < 200; i++)
    tn_clip_rot(c, i)[1] = axis_rot(2, sin(0.1 * i));
  tn_filter_spec specs[3] = {
      {.kind = TN_FILTER_BUTTER, .cutoff_hz = 5, .order = 3},
      {.kind = TN_FILTER_GAUSS, .sigma_s = 0.05},
      {.kind = TN_FILTER_SAVGOL, .window = 7, .poly_order = 2},
  };
  double g[3] = {0.5, 1, 2};
  for (int which = 0; which < 4; which++) {
    for (long k = 0;; k++) {
      tn_clip *o = (tn_clip *)1;
      tn_alloc_fail_after(k);
      int r = which < 3 ? tn_filter_clip(c, &specs[which], NULL, 1, &o)
                        : tn_filter_bands_clip(c, g, 3, NULL, 1, &o);
      tn_alloc_fail_after(-1);
      if (r == 0) {
        tn_clip_free(o);
        break;
      }
      assert_int_equal(r, TN_ENOMEM);
      assert_null(o);
      assert_true(k < 100);
    }
  }
  tn_clip_free(c);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_butter_design),
      cmocka_unit_test(test_butter_sinusoids),
      cmocka_unit_test(test_zero_phase_peak),
      cmocka_unit_test(test_cross_180),
      cmocka_unit_test(test_spin_quaternion_path),
      cmocka_unit_test(test_gauss),
      cmocka_unit_test(test_savgol),
      cmocka_unit_test(test_band_count),
      cmocka_unit_test(test_bands_identity),
      cmocka_unit_test(test_bands_two_frequencies),
      cmocka_unit_test(test_bad_args),
      cmocka_unit_test(test_alloc_failures),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
