/* Skeleton and clip: building, channel bookkeeping, sampling between frames,
 * resampling, trimming and slicing, with values worked out by hand; the
 * output frame bound (counted before allocating). */
#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/clip.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define EPS 1e-12

/* cmocka's assert_float_equal compares floats; these checks need doubles. */
static void assert_near(double a, double b, double eps) {
  if (!(fabs(a - b) <= eps)) {
    fprintf(stderr, "%.17g != %.17g (eps %g)\n", a, b, eps);
    fail();
  }
}

static void assert_quat_near(tn_quat a, tn_quat b, double eps) {
  /* q and -q are the same rotation. */
  double d = fmin(
      fabs(a.w - b.w) + fabs(a.x - b.x) + fabs(a.y - b.y) + fabs(a.z - b.z),
      fabs(a.w + b.w) + fabs(a.x + b.x) + fabs(a.y + b.y) + fabs(a.z + b.z));
  if (d > eps) {
    fprintf(stderr, "quat (%g %g %g %g) != (%g %g %g %g)\n", a.w, a.x, a.y, a.z,
            b.w, b.x, b.y, b.z);
    fail();
  }
}

static void assert_vec_near(tn_vec3 a, tn_vec3 b, double eps) {
  if (fabs(a.x - b.x) > eps || fabs(a.y - b.y) > eps || fabs(a.z - b.z) > eps) {
    fprintf(stderr, "vec (%g %g %g) != (%g %g %g)\n", a.x, a.y, a.z, b.x, b.y,
            b.z);
    fail();
  }
}

static tn_quat rz(double deg) {
  return tn_q(cos(deg * TN_DEG / 2), 0, 0, sin(deg * TN_DEG / 2));
}

/* Root + child; frames: identity/(0,0,0), Rz(90)/(1,2,3), Rz(180)/(3,2,1). */
static tn_clip *make_clip(void) {
  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "root", -1, tn_v3(0, 0, 0)), 0);
  assert_int_equal(tn_skeleton_add(s, "child", 0, tn_v3(0, 1, 0)), 1);
  tn_clip *c;
  assert_int_equal(tn_clip_new(&c, s, 3, 0.1), 0);
  tn_clip_rot(c, 1)[0] = rz(90);
  tn_clip_rot(c, 2)[0] = rz(180);
  tn_clip_pos(c, 1)[0] = tn_v3(1, 2, 3);
  tn_clip_pos(c, 2)[0] = tn_v3(3, 2, 1);
  return c;
}

static void test_skeleton_build(void **state) {
  (void)state;
  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  /* The first joint must be the root. */
  assert_int_equal(tn_skeleton_add(s, "x", 0, tn_v3(0, 0, 0)), TN_EINVAL);
  assert_int_equal(tn_skeleton_add(s, "hips", -1, tn_v3(0, 1, 0)), 0);
  assert_int_equal(tn_skeleton_add(s, "x", -1, tn_v3(0, 0, 0)), TN_EINVAL);
  assert_int_equal(tn_skeleton_add(s, "x", 5, tn_v3(0, 0, 0)), TN_EINVAL);
  char longname[TN_SKEL_MAX_NAME + 2];
  memset(longname, 'a', sizeof longname - 1);
  longname[sizeof longname - 1] = 0;
  assert_int_equal(tn_skeleton_add(s, longname, 0, tn_v3(0, 0, 0)), TN_ELIMIT);
  /* Enough joints to grow the array several times. */
  char name[32];
  for (int i = 1; i < 40; i++) {
    snprintf(name, sizeof name, "j%d", i);
    assert_int_equal(tn_skeleton_add(s, name, i - 1, tn_v3(0, 0.5, 0)), i);
  }
  s->joints[0].n_channels = 6;
  memcpy(s->joints[0].channels,
         (uint8_t[]){TN_CH_XPOS, TN_CH_YPOS, TN_CH_ZPOS, TN_CH_ZROT, TN_CH_XROT,
                     TN_CH_YROT},
         6);
  s->joints[1].n_channels = 3;
  memcpy(s->joints[1].channels, (uint8_t[]){TN_CH_YROT, TN_CH_XROT, TN_CH_ZROT},
         3);
  s->joints[39].end_site = 1;
  assert_int_equal(tn_skeleton_finish(s), 0);
  assert_int_equal(s->n_channels, 9);
  assert_true(s->joints[0].has_pos && s->joints[0].has_rot);
  assert_int_equal(s->joints[0].rot_order, TN_EULER_ZXY);
  assert_int_equal(s->joints[1].rot_order, TN_EULER_YXZ);
  assert_int_equal(s->joints[1].first_channel, 6);
  assert_int_equal(s->joints[2].first_channel, 9);
  assert_false(s->joints[1].has_pos);
  assert_int_equal(tn_skeleton_find(s, "j7"), 7);
  assert_int_equal(tn_skeleton_find(s, "nope"), TN_ENOENT);
  assert_int_equal(tn_skeleton_count_joints(s), 39);
  /* Zero pose: hips at y=1, then 39 steps of 0.5 up: extent 19.5. */
  assert_near(tn_skeleton_height(s), 19.5, EPS);

  tn_skeleton *c;
  assert_int_equal(tn_skeleton_copy(s, &c), 0);
  assert_int_equal(c->n_joints, 40);
  assert_string_equal(c->joints[39].name, "j39");
  assert_ptr_not_equal(c->joints[39].name, s->joints[39].name);
  /* A copy can keep growing. */
  assert_int_equal(tn_skeleton_add(c, "more", 39, tn_v3(0, 0, 0)), 40);
  assert_int_equal(tn_skeleton_find(c, "more"), 40);
  tn_skeleton_free(c);

  /* Two rotation channels, or a repeated axis, are rejected. */
  s->joints[1].n_channels = 2;
  assert_int_equal(tn_skeleton_finish(s), TN_EINVAL);
  s->joints[1].n_channels = 3;
  s->joints[1].channels[2] = TN_CH_XROT;
  assert_int_equal(tn_skeleton_finish(s), TN_EINVAL);
  tn_skeleton_free(s);
  tn_skeleton_free(NULL);
}

static void test_skeleton_alloc_failures(void **state) {
  (void)state;
  for (long k = 0;; k++) {
    tn_alloc_fail_after(k);
    tn_skeleton *s = NULL, *c = NULL;
    int err = tn_skeleton_new(&s);
    for (int i = 0; !err && i < 10; i++) {
      char name[8];
      snprintf(name, sizeof name, "j%d", i);
      int r = tn_skeleton_add(s, name, i - 1, tn_v3(0, 1, 0));
      err = r < 0 ? r : 0;
    }
    if (!err)
      err = tn_skeleton_copy(s, &c);
    tn_alloc_fail_after(-1);
    tn_skeleton_free(s);
    tn_skeleton_free(c);
    if (!err)
      break;
    assert_int_equal(err, TN_ENOMEM);
    assert_true(k < 100);
  }
}

static void test_clip_new_and_copy(void **state) {
  (void)state;
  tn_clip *c = make_clip();
  assert_near(tn_clip_duration(c), 0.2, EPS);
  /* Untouched entries are identity rotations and the offsets. */
  assert_quat_near(tn_clip_rot(c, 2)[1], tn_q_identity(), 0);
  assert_vec_near(tn_clip_pos(c, 2)[1], tn_v3(0, 1, 0), 0);
  tn_clip *d;
  assert_int_equal(tn_clip_copy(c, &d), 0);
  assert_ptr_not_equal(d->skel, c->skel);
  assert_int_equal(d->n_frames, 3);
  assert_quat_near(tn_clip_rot(d, 1)[0], rz(90), 0);
  assert_vec_near(tn_clip_pos(d, 2)[0], tn_v3(3, 2, 1), 0);
  tn_clip_free(d);
  tn_clip_free(c);
  tn_clip_free(NULL);

  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_clip_new(&c, s, 3, 0), TN_EINVAL); /* s freed */
  assert_null(c);
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_clip_new(&c, s, 3, 0.1), TN_EINVAL); /* no joints */
  assert_int_equal(tn_clip_new(&c, NULL, 3, 0.1), TN_EINVAL);
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "r", -1, tn_v3(0, 0, 0)), 0);
  assert_int_equal(tn_clip_new(&c, s, TN_CLIP_MAX_FRAMES + 1, 0.1), TN_EINVAL);
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "r", -1, tn_v3(0, 0, 0)), 0);
  assert_int_equal(tn_clip_new(&c, s, 1, (double)NAN), TN_EINVAL);
}

static void test_clip_sample(void **state) {
  (void)state;
  tn_clip *c = make_clip();
  tn_quat r[2];
  tn_vec3 p[2];
  /* Halfway between frames 0 and 1: Rz(45), positions averaged. */
  tn_clip_sample(c, 0.05, r, p);
  assert_quat_near(r[0], tn_q(cos(M_PI / 8), 0, 0, sin(M_PI / 8)), 1e-12);
  assert_vec_near(p[0], tn_v3(0.5, 1, 1.5), 1e-12);
  assert_quat_near(r[1], tn_q_identity(), 1e-15);
  assert_vec_near(p[1], tn_v3(0, 1, 0), 0);
  /* A quarter of the way from frame 1 to 2: Rz(112.5). */
  tn_clip_sample(c, 0.125, r, p);
  assert_quat_near(r[0], rz(112.5), 1e-12);
  assert_vec_near(p[0], tn_v3(1.5, 2, 2.5), 1e-12);
  /* Exactly on a frame, and clamped at both ends. */
  tn_clip_sample(c, 0.1, r, p);
  assert_quat_near(r[0], rz(90), 1e-12);
  tn_clip_sample(c, -3, r, p);
  assert_quat_near(r[0], tn_q_identity(), 0);
  assert_vec_near(p[0], tn_v3(0, 0, 0), 0);
  tn_clip_sample(c, 99, r, p);
  assert_quat_near(r[0], rz(180), 1e-15);
  assert_vec_near(p[0], tn_v3(3, 2, 1), 0);
  tn_clip_sample(c, (double)NAN, r, p);
  assert_vec_near(p[0], tn_v3(0, 0, 0), 0);
  tn_clip_free(c);
}

static void test_clip_resample(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *r;
  /* 0.2 s at 0.05 s: frames at 0, .05, .1, .15, .2. */
  assert_int_equal(tn_clip_resample(c, 0.05, &r), 0);
  assert_int_equal(r->n_frames, 5);
  assert_near(r->frame_time_s, 0.05, 0);
  assert_quat_near(tn_clip_rot(r, 1)[0], rz(45), 1e-12);
  assert_quat_near(tn_clip_rot(r, 3)[0], rz(135), 1e-12);
  assert_vec_near(tn_clip_pos(r, 3)[0], tn_v3(2, 2, 2), 1e-12);
  assert_vec_near(tn_clip_pos(r, 4)[0], tn_v3(3, 2, 1), 1e-12);
  tn_clip_free(r);
  /* 0.07 s: 0, .07, .14 (the last frame lands before the end). */
  assert_int_equal(tn_clip_resample(c, 0.07, &r), 0);
  assert_int_equal(r->n_frames, 3);
  assert_vec_near(tn_clip_pos(r, 2)[0], tn_v3(1 + 0.4 * 2, 2, 3 - 0.4 * 2),
                  1e-12);
  assert_quat_near(tn_clip_rot(r, 2)[0], rz(90 + 0.4 * 90), 1e-12);
  tn_clip_free(r);
  /* Longer than the clip: one frame. */
  assert_int_equal(tn_clip_resample(c, 1.0, &r), 0);
  assert_int_equal(r->n_frames, 1);
  tn_clip_free(r);
  assert_int_equal(tn_clip_resample(c, 0, &r), TN_EINVAL);
  assert_null(r);
  assert_int_equal(tn_clip_resample(c, 1e-12, &r), TN_ELIMIT);
  tn_clip_free(c);
}

static void test_clip_trim_slice(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *t;
  /* Boundaries that fall on frame times keep those frames. */
  assert_int_equal(tn_clip_trim(c, 0.1, 0.2, &t), 0);
  assert_int_equal(t->n_frames, 2);
  assert_quat_near(tn_clip_rot(t, 0)[0], rz(90), 1e-15);
  assert_vec_near(tn_clip_pos(t, 1)[0], tn_v3(3, 2, 1), 0);
  tn_clip_free(t);
  assert_int_equal(tn_clip_trim(c, 0.1, 0.1, &t), 0);
  assert_int_equal(t->n_frames, 1);
  tn_clip_free(t);
  assert_int_equal(tn_clip_trim(c, -5, 0.15, &t), 0);
  assert_int_equal(t->n_frames, 2);
  tn_clip_free(t);
  assert_int_equal(tn_clip_trim(c, 0.03, 0.07, &t), TN_ERANGE);
  assert_null(t);
  assert_int_equal(tn_clip_trim(c, 0.5, 0.7, &t), TN_ERANGE);
  assert_int_equal(tn_clip_slice(c, -4, 2, &t), 0);
  assert_int_equal(t->n_frames, 2);
  assert_vec_near(tn_clip_pos(t, 1)[0], tn_v3(1, 2, 3), 0);
  tn_clip_free(t);
  assert_int_equal(tn_clip_slice(c, 2, 99, &t), 0);
  assert_int_equal(t->n_frames, 1);
  assert_quat_near(tn_clip_rot(t, 0)[0], rz(180), 0);
  tn_clip_free(t);
  assert_int_equal(tn_clip_slice(c, 2, 2, &t), TN_ERANGE);
  tn_clip_free(c);
}

static void test_clip_alloc_failures(void **state) {
  (void)state;
  tn_clip *c = make_clip();
  for (long k = 0;; k++) {
    tn_clip *a = NULL, *b = NULL, *d = NULL;
    tn_alloc_fail_after(k);
    int err = tn_clip_copy(c, &a);
    if (!err)
      err = tn_clip_resample(c, 0.05, &b);
    if (!err)
      err = tn_clip_trim(c, 0.1, 0.2, &d);
    tn_alloc_fail_after(-1);
    tn_clip_free(a);
    tn_clip_free(b);
    tn_clip_free(d);
    if (!err)
      break;
    assert_int_equal(err, TN_ENOMEM);
    assert_true(k < 200);
  }
  tn_clip_free(c);
}

/* The frame bound: counts at and over the limit, the hard cap for NULL or
 * out-of-range limits, counts that are not finite numbers. */
static void test_clip_limit(void **state) {
  (void)state;
  assert_true(tn_clip_frames_for(1.0, 0.1) == 11);
  assert_true(tn_clip_frames_for(0.3, 0.1) == 4); /* 2.9999999999999996 */
  assert_true(tn_clip_frames_for(0.0, 0.1) == 1);
  tn_clip_limit l;
  tn_clip_limit_init(&l, 10);
  assert_int_equal(tn_clip_limit_check(&l, 10), 0);
  assert_string_equal(l.msg, "");
  assert_int_equal(tn_clip_limit_check(&l, 11), TN_ELIMIT);
  assert_true(l.frames == 11);
  assert_string_equal(l.msg, "11 output frames, more than the limit of 10");
  assert_int_equal(tn_clip_limit_check(&l, HUGE_VAL), TN_ELIMIT);
  assert_int_equal(tn_clip_limit_check(&l, nan("")), TN_ELIMIT);
  assert_int_equal(tn_clip_limit_check(&l, 3e20), TN_ELIMIT);
  assert_string_equal(l.msg, "3e+20 output frames, more than the limit of 10");
  /* 0, NULL and limits beyond the cap mean the cap. */
  tn_clip_limit_init(&l, 0);
  assert_int_equal(tn_clip_limit_check(&l, TN_CLIP_MAX_FRAMES), 0);
  assert_int_equal(tn_clip_limit_check(&l, TN_CLIP_MAX_FRAMES + 1.0),
                   TN_ELIMIT);
  tn_clip_limit_init(&l, 2L * TN_CLIP_MAX_FRAMES);
  assert_int_equal(tn_clip_limit_check(&l, TN_CLIP_MAX_FRAMES + 1.0),
                   TN_ELIMIT);
  assert_int_equal(tn_clip_limit_check(NULL, TN_CLIP_MAX_FRAMES), 0);
  assert_int_equal(tn_clip_limit_check(NULL, TN_CLIP_MAX_FRAMES + 1.0),
                   TN_ELIMIT);
}

/* Resampling 3 frames 10 s apart at a microsecond asks for 20000001 frames:
 * refused with that count before a single allocation. At the limit it is
 * made. */
static void test_clip_resample_limited(void **state) {
  (void)state;
  tn_clip *c = make_clip();
  c->frame_time_s = 10;
  tn_clip_limit l;
  tn_clip_limit_init(&l, 1000000);
  tn_clip *out = (tn_clip *)1;
  unsigned long before = tn_alloc_count();
  assert_int_equal(tn_clip_resample_limited(c, 1e-6, &l, &out), TN_ELIMIT);
  assert_int_equal(tn_alloc_count(), before);
  assert_null(out);
  assert_true(l.frames == 20000001);
  assert_string_equal(l.msg,
                      "20000001 output frames, more than the limit of 1000000");
  /* 20 s at 0.5 s is 41 frames. */
  tn_clip_limit_init(&l, 41);
  assert_int_equal(tn_clip_resample_limited(c, 0.5, &l, &out), 0);
  assert_int_equal(out->n_frames, 41);
  tn_clip_free(out);
  tn_clip_limit_init(&l, 40);
  assert_int_equal(tn_clip_resample_limited(c, 0.5, &l, &out), TN_ELIMIT);
  assert_true(l.frames == 41);
  /* Without a limit, the hard cap: 20000001 > TN_CLIP_MAX_FRAMES. */
  assert_int_equal(tn_clip_resample(c, 1e-6, &out), TN_ELIMIT);
  tn_clip_free(c);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_skeleton_build),
      cmocka_unit_test(test_skeleton_alloc_failures),
      cmocka_unit_test(test_clip_new_and_copy),
      cmocka_unit_test(test_clip_sample),
      cmocka_unit_test(test_clip_resample),
      cmocka_unit_test(test_clip_trim_slice),
      cmocka_unit_test(test_clip_alloc_failures),
      cmocka_unit_test(test_clip_limit),
      cmocka_unit_test(test_clip_resample_limited),
  };
  return cmocka_run_group_tests_name("clip", tests, NULL, NULL);
}
