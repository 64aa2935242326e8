/* Blending, DTW alignment, transitions, loops and clean-up on synthetic
 * clips whose right answers are known: weights 0 and 1 give the inputs, DTW
 * recovers a warp the test applied, transitions stay within stated velocity
 * bounds where a plain cut would jump, floor and spike repairs land where
 * worked out by hand. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/blend.h"
#include "motion/edit.h"
#include "motion/filter.h"
#include "motion/fk.h"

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

/* hips (6 ch) > arm (ZXY) > arm_end; hips > foot (ZXY) > foot_end. */
static tn_skeleton *make_skel(void) {
  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "hips", -1, tn_v3(0, 0, 0)), 0);
  assert_int_equal(tn_skeleton_add(s, "arm", 0, tn_v3(0, 0.5, 0)), 1);
  assert_int_equal(tn_skeleton_add(s, "arm_end", 1, tn_v3(0.3, 0, 0)), 2);
  assert_int_equal(tn_skeleton_add(s, "LeftFoot", 0, tn_v3(0.1, -0.9, 0)), 3);
  assert_int_equal(tn_skeleton_add(s, "LeftFoot_end", 3, tn_v3(0, -0.05, 0.1)), 4);
  const uint8_t root_ch[6] = {TN_CH_XPOS, TN_CH_YPOS, TN_CH_ZPOS,
                              TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
  memcpy(s->joints[0].channels, root_ch, 6);
  s->joints[0].n_channels = 6;
  const uint8_t rot_ch[3] = {TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
  memcpy(s->joints[1].channels, rot_ch, 3);
  s->joints[1].n_channels = 3;
  memcpy(s->joints[3].channels, rot_ch, 3);
  s->joints[3].n_channels = 3;
  s->joints[2].end_site = 1;
  s->joints[4].end_site = 1;
  assert_int_equal(tn_skeleton_finish(s), 0);
  return s;
}

static tn_quat rz(double a) { return tn_q_axis_angle(tn_v3(0, 0, 1), a); }
static tn_quat ry(double a) { return tn_q_axis_angle(tn_v3(0, 1, 0), a); }

static tn_clip *new_clip(int n, double ft) {
  tn_clip *c;
  assert_int_equal(tn_clip_new(&c, make_skel(), n, ft), 0);
  for (int f = 0; f < n; f++)
    tn_clip_pos(c, f)[0] = tn_v3(0, 1, 0);
  return c;
}

static void test_weights(void **state) {
  (void)state;
  tn_clip *a = new_clip(30, 0.01), *b = new_clip(30, 0.01), *o;
  for (int f = 0; f < 30; f++) {
    tn_clip_rot(a, f)[1] = rz(0.01 * f);
    tn_clip_rot(b, f)[1] = rz(0.4 + 0.02 * f);
    tn_clip_rot(b, f)[3] = ry(0.3);
    tn_clip_pos(a, f)[0] = tn_v3(f, 1, 0);
    tn_clip_pos(b, f)[0] = tn_v3(0, 2, f);
  }
  assert_int_equal(tn_blend_clips(a, b, 0, NULL, NULL, &o), 0);
  assert_memory_equal(o->rot, a->rot, 30 * 5 * sizeof *a->rot);
  assert_memory_equal(o->pos, a->pos, 30 * 5 * sizeof *a->pos);
  tn_clip_free(o);
  assert_int_equal(tn_blend_clips(a, b, 1, NULL, NULL, &o), 0);
  assert_memory_equal(o->rot, b->rot, 30 * 5 * sizeof *b->rot);
  assert_memory_equal(o->pos, b->pos, 30 * 5 * sizeof *b->pos);
  tn_clip_free(o);
  /* Per-frame weights ramping 0..1: slerp halfway at 0.5. */
  double w[30];
  for (int f = 0; f < 30; f++)
    w[f] = f / 29.0;
  assert_int_equal(tn_blend_clips(a, b, 0, w, NULL, &o), 0);
  for (int f = 0; f < 30; f++) {
    double want = (1 - w[f]) * 0.01 * f + w[f] * (0.4 + 0.02 * f);
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[1], rz(want)) < 1e-12);
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[3], ry(0.3 * w[f])) < 1e-12);
    assert_near(tn_clip_pos(o, f)[0].x, (1 - w[f]) * f, 1e-12);
    assert_near(tn_clip_pos(o, f)[0].z, w[f] * f, 1e-12);
  }
  tn_clip_free(o);
  /* Different skeletons do not blend. */
  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "other", -1, tn_v3(0, 0, 0)), 0);
  tn_clip *x;
  assert_int_equal(tn_clip_new(&x, s, 30, 0.01), 0);
  assert_int_equal(tn_blend_clips(a, x, 0.5, NULL, NULL, &o), TN_EINVAL);
  assert_null(o);
  tn_clip_free(x);
  tn_clip_free(a);
  tn_clip_free(b);
}

/* a: the arm sweeps 0.02 rad per frame and the foot swings; b is a played
 * back through the warp g(j) = 119 (j / 149)^1.5 (slow start, fast end), so
 * a's frame i is b's frame 149 (i / 119)^(2/3). */
static void make_warp_pair(tn_clip **pa, tn_clip **pb) {
  tn_clip *a = new_clip(120, 1 / 60.0), *b = new_clip(150, 1 / 60.0);
  for (int i = 0; i < 120; i++) {
    tn_clip_rot(a, i)[1] = rz(0.02 * i);
    tn_clip_rot(a, i)[3] = tn_q_axis_angle(tn_v3(1, 0, 0), 0.4 * sin(0.05 * i));
    tn_clip_pos(a, i)[0] = tn_v3(0.01 * i, 1, 0);
  }
  tn_quat r[5];
  tn_vec3 p[5];
  for (int j = 0; j < 150; j++) {
    double g = 119 * pow(j / 149.0, 1.5);
    tn_clip_sample(a, g / 60.0, r, p);
    memcpy(tn_clip_rot(b, j), r, sizeof r);
    memcpy(tn_clip_pos(b, j), p, sizeof p);
  }
  *pa = a;
  *pb = b;
}

static void test_dtw(void **state) {
  (void)state;
  tn_clip *a, *b;
  make_warp_pair(&a, &b);
  double bf[120];
  for (int metric = 0; metric < 2; metric++) {
    tn_dtw_opts o;
    tn_dtw_opts_init(&o);
    o.metric = metric ? TN_DTW_ROTATIONS : TN_DTW_POSITIONS;
    o.band = 40;
    double cost;
    assert_int_equal(tn_dtw_align(a, b, &o, bf, &cost), 0);
    assert_true(cost >= 0);
    /* The error is measured as the frame of a that the matched time of b
     * shows, g(bf[i]) - i: in b's frames the warp is infinitely steep at the
     * start, where a's frame 0 is nearest to b's frames 0..3 alike. */
    double worst = 0, worst_b = 0;
    for (int i = 0; i < 120; i++) {
      assert_true(bf[i] >= 0 && bf[i] <= 149);
      assert_true(i == 0 || bf[i] >= bf[i - 1]);
      worst = fmax(worst, fabs(119 * pow(bf[i] / 149, 1.5) - i));
      if (i >= 10)
        worst_b = fmax(worst_b, fabs(bf[i] - 149 * pow(i / 119.0, 2.0 / 3.0)));
    }
    fprintf(stderr, "dtw metric %d: worst error %.3f frames of a, %.3f of b "
                    "after a's frame 10\n", metric, worst, worst_b);
    assert_true(worst <= 1.0);
    assert_true(worst_b <= 1.0);
  }
  /* A band too narrow for the warp still finds a path, only a worse one;
   * too many cells is refused rather than allocated. */
  tn_dtw_opts o;
  tn_dtw_opts_init(&o);
  o.band = 1;
  assert_int_equal(tn_dtw_align(a, b, &o, bf, NULL), 0);
  o.max_cells = 100;
  assert_int_equal(tn_dtw_align(a, b, &o, bf, NULL), TN_ELIMIT);
  /* One frame of a matches the middle of b on average. */
  tn_clip *one;
  assert_int_equal(tn_clip_slice(a, 0, 1, &one), 0);
  assert_int_equal(tn_dtw_align(one, b, NULL, bf, NULL), 0);
  assert_near(bf[0], 74.5, 1e-12);
  tn_clip_free(one);
  /* Aligned blending of a with its own warp gives back (nearly) a; the
   * unaligned blend is far off in the middle. */
  tn_blend_opts bo;
  tn_blend_opts_init(&bo);
  bo.align = 1;
  bo.dtw.band = 40;
  tn_clip *al, *un;
  assert_int_equal(tn_blend_clips(a, b, 0.5, NULL, &bo, &al), 0);
  assert_int_equal(tn_blend_clips(a, b, 0.5, NULL, NULL, &un), 0);
  double worst_al = 0, worst_un = 0;
  for (int i = 0; i < 120; i++) {
    worst_al = fmax(worst_al, tn_q_angle_between(tn_clip_rot(al, i)[1],
                                                  tn_clip_rot(a, i)[1]));
    worst_un = fmax(worst_un, tn_q_angle_between(tn_clip_rot(un, i)[1],
                                                  tn_clip_rot(a, i)[1]));
  }
  assert_true(worst_al < 0.02); /* within one frame's sweep */
  assert_true(worst_un > 0.2);
  tn_clip_free(al);
  tn_clip_free(un);
  tn_clip_free(a);
  tn_clip_free(b);
}

/* A walks along +Z at 1 m/s facing +Z; B faces +X (yaw 90 degrees) and walks
 * that way at 1.5 m/s from (5, 0.95, -2). Appended over 0.25 s (15 frames),
 * B is turned to A's heading and placed at A's position. The bounds: the
 * root's speed stays below 1.85 m/s (the lerp of two roots that started
 * together and drift apart overshoots the faster clip's 1.5 by about a fifth)
 * and changes by at most 0.15 m/s per frame, and the arm turns at most 0.09
 * rad per frame; a plain cut would jump 5 m, change speed by 0.5 m/s and
 * turn the arm 0.65 rad in one frame. */
static void test_append(void **state) {
  (void)state;
  const double ft = 1 / 60.0;
  tn_clip *a = new_clip(120, ft), *b = new_clip(120, ft), *o;
  for (int f = 0; f < 120; f++) {
    double t = f * ft;
    tn_clip_pos(a, f)[0] = tn_v3(0, 0.9, 1.0 * t);
    tn_clip_rot(a, f)[1] = rz(0.5 * sin(TN_PI * t));
    tn_clip_pos(b, f)[0] = tn_v3(5 + 1.5 * t, 0.95, -2);
    tn_clip_rot(b, f)[0] = ry(TN_PI / 2);
    tn_clip_rot(b, f)[1] = rz(0.3 + 0.2 * sin(2 * TN_PI * t));
  }
  assert_near(tn_blend_heading(ry(TN_PI / 2)), TN_PI / 2, 1e-12);
  assert_near(tn_blend_heading(ry(-2.0)), -2.0, 1e-12);
  assert_int_equal(tn_blend_append(a, b, 0.25, &o), 0);
  assert_int_equal(o->n_frames, 225);
  assert_memory_equal(o->rot, a->rot, 105 * 5 * sizeof *a->rot);
  assert_memory_equal(o->pos, a->pos, 105 * 5 * sizeof *a->pos);
  double max_dv = 0, max_speed = 0, max_turn = 0;
  for (int f = 0; f < 225; f++)
    assert_true(fabs(tn_blend_heading(tn_clip_rot(o, f)[0])) < 1e-9);
  for (int f = 1; f < 225; f++) {
    tn_vec3 v = tn_v3_scale(tn_v3_sub(tn_clip_pos(o, f)[0], tn_clip_pos(o, f - 1)[0]), 60);
    max_speed = fmax(max_speed, tn_v3_len(v));
    max_turn = fmax(max_turn, tn_q_angle_between(tn_clip_rot(o, f)[1],
                                                 tn_clip_rot(o, f - 1)[1]));
    if (f >= 2) {
      tn_vec3 v0 = tn_v3_scale(
          tn_v3_sub(tn_clip_pos(o, f - 1)[0], tn_clip_pos(o, f - 2)[0]), 60);
      max_dv = fmax(max_dv, tn_v3_len(tn_v3_sub(v, v0)));
    }
  }
  fprintf(stderr, "append: max speed %.3f m/s, max dv %.4f m/s/frame, max "
                  "turn %.4f rad/frame\n", max_speed, max_dv, max_turn);
  assert_true(max_dv <= 0.15);
  assert_true(max_speed <= 1.85);
  assert_true(max_turn <= 0.09);
  /* After the window: B's frames, turned onto +Z from A's frame 105. */
  for (int f = 120; f < 225; f++) {
    tn_vec3 p = tn_clip_pos(o, f)[0];
    assert_near(p.x, 0, 1e-12);
    assert_near(p.y, 0.95, 1e-12);
    assert_near(p.z, 105 * ft + 1.5 * (f - 105) * ft, 1e-12);
  }
  tn_clip_free(o);
  assert_int_equal(tn_blend_append(a, b, 10, &o), TN_ERANGE);
  tn_clip_free(a);
  tn_clip_free(b);
}

/* An in-place clip whose arm swing (0.7 Hz) does not fit its 200 frames:
 * played from the end back to frame 0 it jumps 0.4 rad; looped over 0.3 s it
 * moves no more at the wrap than within the clip. */
static void test_loop(void **state) {
  (void)state;
  const double ft = 1 / 60.0;
  tn_clip *c = new_clip(200, ft), *o;
  double max_step = 0;
  for (int f = 0; f < 200; f++) {
    double t = f * ft;
    tn_clip_pos(c, f)[0] = tn_v3(0.01 * sin(t), 0.9 + 0.02 * sin(3 * t), 0);
    tn_clip_rot(c, f)[1] = rz(0.5 * sin(2 * TN_PI * 0.7 * t));
    if (f)
      max_step = fmax(max_step, tn_q_angle_between(tn_clip_rot(c, f)[1],
                                                   tn_clip_rot(c, f - 1)[1]));
  }
  assert_true(tn_q_angle_between(tn_clip_rot(c, 199)[1], c->rot[1]) > 0.4);
  assert_int_equal(tn_blend_loop(c, 0.3, &o), 0);
  assert_int_equal(o->n_frames, 182);
  double wrap = tn_q_angle_between(tn_clip_rot(o, 181)[1], o->rot[1]);
  fprintf(stderr, "loop: wrap step %.4f rad (largest step in the clip %.4f)\n",
          wrap, max_step);
  assert_true(wrap <= 1.05 * max_step);
  assert_true(fabs(tn_clip_pos(o, 181)[0].y - o->pos[0].y) < 0.002);
  for (int f = 18; f < 182; f++)
    assert_memory_equal(tn_clip_rot(o, f), tn_clip_rot(c, f), 5 * sizeof(tn_quat));
  tn_clip_free(o);
  assert_int_equal(tn_blend_loop(c, 3, &o), TN_ERANGE);
  tn_clip_free(c);
}

static void test_floor(void **state) {
  (void)state;
  tn_clip *c = new_clip(3, 0.1), *o;
  /* The foot's End Site is 0.95 m below the hips: at hips height 1.0 it is
   * 5 cm up; at 0.9 it is 5 cm under; tilted forward 90 degrees about X,
   * the end site's forward 0.1 points down and it sits lower still. */
  tn_clip_pos(c, 0)[0] = tn_v3(0, 1.0, 0);
  tn_clip_pos(c, 1)[0] = tn_v3(0, 0.9, 0);
  tn_clip_pos(c, 2)[0] = tn_v3(0, 0.9, 0);
  tn_clip_rot(c, 2)[3] = tn_q_axis_angle(tn_v3(1, 0, 0), TN_PI / 2);
  int fixed;
  assert_int_equal(tn_clean_floor(c, 0, &o, &fixed), 0);
  assert_int_equal(fixed, 2);
  assert_memory_equal(tn_clip_pos(o, 0), tn_clip_pos(c, 0), 5 * sizeof(tn_vec3));
  assert_near(tn_clip_pos(o, 1)[0].y, 0.95, 1e-12);
  /* Rx(90) turns the end site's (0, -0.05, 0.1) into (0, -0.1, -0.05). */
  assert_near(tn_clip_pos(o, 2)[0].y, 1.0, 1e-12); /* raised by 0.1 */
  tn_vec3 wp[5];
  for (int f = 1; f < 3; f++) {
    tn_fk_pose(o->skel, tn_clip_rot(o, f), tn_clip_pos(o, f), NULL, wp);
    assert_near(fmin(wp[4].y, wp[3].y), 0, 1e-12);
  }
  tn_clip_free(o);
  /* A floor 10 cm up lifts every frame. */
  assert_int_equal(tn_clean_floor(c, 0.1, &o, &fixed), 0);
  assert_int_equal(fixed, 3);
  assert_near(tn_clip_pos(o, 0)[0].y, 1.05, 1e-12);
  tn_clip_free(o);
  tn_clip_free(c);
}

static void test_despike(void **state) {
  (void)state;
  tn_clip *c = new_clip(100, 1 / 60.0), *o;
  for (int f = 0; f < 100; f++) {
    tn_clip_rot(c, f)[1] = rz(0.01 * f);
    tn_clip_rot(c, f)[3] = rz(0.3 * f); /* fast but smooth: not a spike */
    tn_clip_pos(c, f)[0] = tn_v3(0.01 * f, 1, 0);
  }
  tn_clip_rot(c, 50)[1] = rz(0.5 + 0.5);
  tn_clip_pos(c, 70)[0].y += 0.2;
  int fixed;
  assert_int_equal(tn_clean_despike(c, NULL, &o, &fixed), 0);
  assert_int_equal(fixed, 2);
  assert_true(tn_q_angle_between(tn_clip_rot(o, 50)[1], rz(0.5)) < 1e-12);
  assert_near(tn_clip_pos(o, 70)[0].y, 1, 1e-12);
  assert_near(tn_clip_pos(o, 70)[0].x, 0.7, 1e-12);
  for (int f = 0; f < 100; f++) {
    if (f == 50 || f == 70)
      continue;
    assert_memory_equal(tn_clip_rot(o, f), tn_clip_rot(c, f), 5 * sizeof(tn_quat));
    assert_memory_equal(tn_clip_pos(o, f), tn_clip_pos(c, f), 5 * sizeof(tn_vec3));
  }
  tn_clip_free(o);
  /* A higher threshold keeps the 0.5 rad spike. */
  tn_despike_opts d;
  tn_despike_opts_init(&d);
  d.angle_rad = 0.6;
  d.dist_m = 1;
  assert_int_equal(tn_clean_despike(c, &d, &o, &fixed), 0);
  assert_int_equal(fixed, 0);
  tn_clip_free(o);
  tn_clip_free(c);
}

/* Every operation fails cleanly at each allocation it makes, then
 * succeeds; b has another frame time so append resamples. */
static void test_alloc_failures(void **state) {
  (void)state;
  tn_clip *a, *b;
  make_warp_pair(&a, &b);
  tn_clip *b2 = new_clip(50, 1 / 30.0);
  tn_blend_opts bo;
  tn_blend_opts_init(&bo);
  bo.align = 1;
  for (int which = 0; which < 5; which++) {
    for (long k = 0;; k++) {
      tn_clip *o = (tn_clip *)1;
      tn_alloc_fail_after(k);
      int r = which == 0   ? tn_blend_clips(a, b, 0.5, NULL, &bo, &o)
              : which == 1 ? tn_blend_append(a, b2, 0.2, &o)
              : which == 2 ? tn_blend_loop(a, 0.2, &o)
              : which == 3 ? tn_clean_floor(a, 0, &o, NULL)
                           : tn_clean_despike(a, NULL, &o, NULL);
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
  double bf[120];
  for (long k = 0;; k++) {
    tn_alloc_fail_after(k);
    int r = tn_dtw_align(a, b, NULL, bf, NULL);
    tn_alloc_fail_after(-1);
    if (r == 0)
      break;
    assert_int_equal(r, TN_ENOMEM);
  }
  tn_clip_free(b2);
  tn_clip_free(a);
  tn_clip_free(b);
}

static void assert_clip_sane(const tn_clip *c) {
  size_t n = (size_t)c->n_frames * (size_t)c->skel->n_joints;
  for (size_t i = 0; i < n; i++) {
    tn_quat q = c->rot[i];
    assert_true(isfinite(q.w) && isfinite(q.x) && isfinite(q.y) && isfinite(q.z));
    assert_true(fabs(tn_q_dot(q, q) - 1) < 1e-9);
    assert_true(isfinite(c->pos[i].x) && isfinite(c->pos[i].y) &&
                isfinite(c->pos[i].z));
  }
}

/* Property test: random clips (rotations anywhere, including half turns and
 * sign flips between frames) through every operation stay finite and unit,
 * and End Sites keep identity rotations. */
static void test_random_clips(void **state) {
  (void)state;
  tn_test_rng r;
  tn_test_rng_seed(&r, 7);
  for (int trial = 0; trial < 20; trial++) {
    int n = 2 + (int)(tn_test_rng_u64(&r) % 300);
    tn_clip *c = new_clip(n, 1 / 60.0);
    for (int f = 0; f < n; f++)
      for (int j = 0; j < 5; j++) {
        if (c->skel->joints[j].end_site)
          continue;
        tn_quat q = tn_q_normalize(tn_q(tn_test_rng_uniform(&r, -1, 1),
                                        tn_test_rng_uniform(&r, -1, 1),
                                        tn_test_rng_uniform(&r, -1, 1),
                                        tn_test_rng_uniform(&r, -1, 1)));
        /* Half the trials smooth, half noise. */
        if (trial % 2 == 0)
          q = tn_q_axis_angle(tn_v3(0, 1, 0), 0.05 * f * (j + 1));
        tn_clip_rot(c, f)[j] = q;
        tn_clip_pos(c, f)[0] = tn_v3(tn_test_rng_uniform(&r, -1, 1), 1, 0.01 * f);
      }
    tn_clip *o;
    tn_filter_spec specs[3] = {
        {.kind = TN_FILTER_BUTTER, .cutoff_hz = 5, .order = 1 + trial % 8},
        {.kind = TN_FILTER_GAUSS, .sigma_s = 0.01 + 0.01 * trial},
        {.kind = TN_FILTER_SAVGOL, .window = 3, .poly_order = 1},
    };
    for (int k = 0; k < 3; k++) {
      assert_int_equal(tn_filter_clip(c, &specs[k], NULL, 1, &o), 0);
      assert_clip_sane(o);
      tn_clip_free(o);
    }
    double g[2] = {2, 0.5};
    assert_int_equal(tn_filter_bands_clip(c, g, n > 2 ? 2 : 1, NULL, 1, &o), 0);
    assert_clip_sane(o);
    tn_clip_free(o);
    assert_int_equal(tn_edit_scale_angles(c, 1.7, TN_EDIT_REF_MEAN, NULL, &o), 0);
    assert_clip_sane(o);
    tn_clip_free(o);
    assert_int_equal(tn_edit_speed(c, 0.37, &o), 0);
    assert_clip_sane(o);
    tn_clip_free(o);
    assert_int_equal(tn_blend_clips(c, c, 0.3, NULL, NULL, &o), 0);
    assert_clip_sane(o);
    tn_clip_free(o);
    assert_int_equal(tn_blend_append(c, c, 0.01, &o), 0);
    assert_clip_sane(o);
    assert_true(tn_q_angle(tn_clip_rot(o, o->n_frames - 1)[2]) == 0);
    tn_clip_free(o);
    assert_int_equal(tn_clean_despike(c, NULL, &o, NULL), 0);
    assert_clip_sane(o);
    tn_clip_free(o);
    tn_clip_free(c);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_weights), cmocka_unit_test(test_dtw),
      cmocka_unit_test(test_append),  cmocka_unit_test(test_loop),
      cmocka_unit_test(test_floor),   cmocka_unit_test(test_despike),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_random_clips),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
