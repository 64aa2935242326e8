/* Editing: time operations (speed, shift, trim, warp, events, resample) and
 * value operations (angle scaling, offsets, layers, root path) against frames
 * worked out by hand on a clip whose root moves 1 m per frame along X and
 * whose arm turns 0.1 rad per frame about Z, so that every sample time can
 * be read back from the pose. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/edit.h"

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

static tn_skeleton *make_skel(void) {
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
  return s;
}

static tn_quat rz(double a) { return tn_q_axis_angle(tn_v3(0, 0, 1), a); }
static tn_quat rx(double a) { return tn_q_axis_angle(tn_v3(1, 0, 0), a); }

/* 11 frames at 0.1 s: root at (f, 1, 0), arm Rz(0.1 f). */
static tn_clip *make_clip(void) {
  tn_clip *c;
  assert_int_equal(tn_clip_new(&c, make_skel(), 11, 0.1), 0);
  for (int f = 0; f < 11; f++) {
    tn_clip_pos(c, f)[0] = tn_v3(f, 1, 0);
    tn_clip_rot(c, f)[1] = rz(0.1 * f);
  }
  return c;
}

/* The source time a frame shows, read from the root's x (1 m per frame). */
static double shown(const tn_clip *c, int f) { return tn_clip_pos(c, f)[0].x * 0.1; }

/* The arm's rotation must be Rz(angle) for the source time shown, too. */
static void check_consistent(const tn_clip *c) {
  for (int f = 0; f < c->n_frames; f++) {
    double t = shown(c, f);
    assert_true(tn_q_angle_between(tn_clip_rot(c, f)[1], rz(t)) < 1e-12);
  }
}

static void test_speed(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  assert_int_equal(tn_edit_speed(c, 2, &o), 0);
  assert_int_equal(o->n_frames, 6); /* 1 s / 2 = 0.5 s: frames 0..5 */
  assert_near(o->frame_time_s, 0.1, 0);
  assert_near(tn_clip_duration(o), tn_clip_duration(c) / 2, 1e-12);
  for (int f = 0; f < 6; f++)
    assert_near(shown(o, f), 0.2 * f, 1e-12);
  check_consistent(o);
  tn_clip_free(o);
  assert_int_equal(tn_edit_speed(c, 0.5, &o), 0);
  assert_int_equal(o->n_frames, 21);
  assert_near(shown(o, 3), 0.15, 1e-12); /* between frames: interpolated */
  check_consistent(o);
  tn_clip_free(o);
  assert_int_equal(tn_edit_speed(c, 0, &o), TN_EINVAL);
  assert_null(o);
  assert_int_equal(tn_edit_speed(c, nan(""), &o), TN_EINVAL);
  tn_clip_free(c);
}

static void test_shift(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  assert_int_equal(tn_edit_shift(c, 0.25, &o), 0);
  assert_int_equal(o->n_frames, 13); /* 1.25 s */
  for (int f = 0; f < 13; f++)
    assert_near(shown(o, f), fmax(0.1 * f - 0.25, 0), 1e-12);
  check_consistent(o);
  tn_clip_free(o);
  assert_int_equal(tn_edit_shift(c, -0.3, &o), 0);
  assert_int_equal(o->n_frames, 8);
  for (int f = 0; f < 8; f++)
    assert_near(shown(o, f), 0.1 * f + 0.3, 1e-12);
  tn_clip_free(o);
  assert_int_equal(tn_edit_shift(c, -2, &o), TN_ERANGE);
  tn_clip_free(c);
}

static void test_trim(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  /* On frame times: the frames themselves. */
  assert_int_equal(tn_edit_trim(c, 0.2, 0.5, &o), 0);
  assert_int_equal(o->n_frames, 4);
  for (int f = 0; f < 4; f++)
    assert_near(shown(o, f), 0.2 + 0.1 * f, 1e-12);
  tn_clip_free(o);
  /* Between frames: sampled from exactly t0. */
  assert_int_equal(tn_edit_trim(c, 0.25, 0.75, &o), 0);
  assert_int_equal(o->n_frames, 6);
  for (int f = 0; f < 6; f++)
    assert_near(shown(o, f), 0.25 + 0.1 * f, 1e-12);
  check_consistent(o);
  tn_clip_free(o);
  assert_int_equal(tn_edit_trim(c, 2, 3, &o), TN_ERANGE);
  tn_clip_free(c);
}

static void test_warp_eval(void **state) {
  (void)state;
  /* (0, 0) is implicit; PCHIP through (0,0) (0.2,0.5) (0.8,0.7): interior
   * slope 2.4 / (1.4 / 2.5 + 1.0 * 3) = 0.67415730..., end slopes 3.0416...
   * and 0 (the three-point estimate is negative, so it is clamped); values at
   * 0.1 and 0.5 from the Hermite basis by hand. */
  tn_warp_key k[2] = {{0.5, 0.2}, {0.7, 0.8}};
  double t[6] = {0, 0.1, 0.2, 0.5, 0.8, 1.3}, s[6];
  assert_int_equal(tn_edit_warp_eval(k, 2, t, s, 6), 0);
  assert_near(s[0], 0, 1e-15);
  assert_near(s[1], 0.309187734082397, 1e-12);
  assert_near(s[2], 0.5, 1e-15);
  assert_near(s[3], 0.650561797752809, 1e-12);
  assert_near(s[4], 0.7, 1e-15);
  assert_near(s[5], 1.2, 1e-12); /* slope 1 after the last key */
  /* Monotone on a fine grid. */
  double prev = -1;
  for (int i = 0; i <= 1000; i++) {
    double ti = i * 0.001, si;
    assert_int_equal(tn_edit_warp_eval(k, 2, &ti, &si, 1), 0);
    assert_true(si >= prev - 1e-15);
    prev = si;
  }
  /* A single key is a shift. */
  tn_warp_key one = {0.3, 0.5};
  double ti = 0.9, si;
  assert_int_equal(tn_edit_warp_eval(&one, 1, &ti, &si, 1), 0);
  assert_near(si, 0.7, 1e-15);
  tn_warp_key bad[2] = {{0.5, 0.2}, {0.4, 0.8}};
  assert_int_equal(tn_edit_warp_eval(bad, 2, t, s, 6), TN_EINVAL);
  assert_int_equal(tn_edit_warp_eval(k, 0, t, s, 6), TN_EINVAL);
}

static void test_warp_clip(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  tn_warp_key k[2] = {{0.5, 0.2}, {0.7, 0.8}};
  assert_int_equal(tn_edit_warp(c, k, 2, &o), 0);
  /* Ends 0.3 s after the last key at normal speed: 1.1 s. */
  assert_int_equal(o->n_frames, 12);
  assert_near(shown(o, 2), 0.5, 1e-12); /* the keys are hit exactly */
  assert_near(shown(o, 8), 0.7, 1e-12);
  assert_near(shown(o, 11), 1.0, 1e-12);
  for (int f = 1; f < 12; f++)
    assert_true(shown(o, f) >= shown(o, f - 1));
  check_consistent(o);
  tn_clip_free(o);
  /* The same warp as events given out of order. */
  double src[2] = {0.7, 0.5}, dst[2] = {0.8, 0.2};
  assert_int_equal(tn_edit_align_events(c, src, dst, 2, &o), 0);
  assert_int_equal(o->n_frames, 12);
  assert_near(shown(o, 2), 0.5, 1e-12);
  assert_near(shown(o, 8), 0.7, 1e-12);
  tn_clip_free(o);
  /* A key from source 0 to output 0.3 holds the first pose until then. */
  tn_warp_key hold = {0, 0.3};
  assert_int_equal(tn_edit_warp(c, &hold, 1, &o), 0);
  assert_int_equal(o->n_frames, 14);
  assert_near(shown(o, 2), 0, 1e-12);
  assert_near(shown(o, 5), 0.2, 1e-12);
  tn_clip_free(o);
  tn_clip_free(c);
}

static void test_resample(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  assert_int_equal(tn_edit_resample(c, 20, &o), 0);
  assert_int_equal(o->n_frames, 21);
  assert_near(o->frame_time_s, 0.05, 1e-15);
  for (int f = 0; f < 21; f++)
    assert_near(shown(o, f), 0.05 * f, 1e-12);
  check_consistent(o);
  tn_clip_free(o);
  assert_int_equal(tn_edit_resample(c, -1, &o), TN_EINVAL);
  tn_clip_free(c);
}

static void test_scale_angles(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  tn_clip_rot(c, 4)[0] = rz(0.4); /* the root turns once; it must stay */
  assert_int_equal(tn_edit_scale_angles(c, 2, TN_EDIT_REF_REST, NULL, &o), 0);
  for (int f = 0; f < 11; f++)
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[1], rz(0.2 * f)) < 1e-12);
  assert_true(tn_q_angle_between(tn_clip_rot(o, 4)[0], rz(0.4)) < 1e-15);
  tn_clip_free(o);
  /* About the mean (0.5 rad): 0.5 + 0.5 (0.1 f - 0.5). */
  tn_quat m;
  assert_int_equal(tn_edit_mean_rotation(c, 1, &m), 0);
  assert_true(tn_q_angle_between(m, rz(0.5)) < 1e-12);
  assert_int_equal(tn_edit_scale_angles(c, 0.5, TN_EDIT_REF_MEAN, NULL, &o), 0);
  for (int f = 0; f < 11; f++)
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[1],
                                   rz(0.5 + 0.5 * (0.1 * f - 0.5))) < 1e-12);
  tn_clip_free(o);
  /* The mask selects the root too. */
  unsigned char mask[3] = {1, 0, 0};
  assert_int_equal(tn_edit_scale_angles(c, 3, TN_EDIT_REF_REST, mask, &o), 0);
  assert_true(tn_q_angle_between(tn_clip_rot(o, 4)[0], rz(1.2)) < 1e-12);
  assert_true(tn_q_angle_between(tn_clip_rot(o, 4)[1], rz(0.4)) < 1e-15);
  tn_clip_free(o);
  tn_clip_free(c);
}

static void test_offset(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  /* ZXY order: the first angle is about Z, applied in the parent's frame. */
  double e[3] = {0.3, 0, 0};
  assert_int_equal(tn_edit_offset(c, 1, e, &o), 0);
  for (int f = 0; f < 11; f++)
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[1], rz(0.1 * f + 0.3)) < 1e-12);
  tn_clip_free(o);
  /* An X offset composes on the parent side: o * q. */
  double ex[3] = {0, 0.2, 0};
  assert_int_equal(tn_edit_offset(c, 1, ex, &o), 0);
  assert_true(tn_q_angle_between(tn_clip_rot(o, 5)[1], tn_q_mul(rx(0.2), rz(0.5))) < 1e-12);
  tn_clip_free(o);
  assert_int_equal(tn_edit_offset(c, 2, e, &o), TN_EINVAL); /* End Site */
  tn_clip_free(c);
}

static void test_layer(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *layer, *o;
  /* The layer: the arm nods about X 0.05 rad per frame from a first frame
   * of Rx(0.2); its root drifts up 0.01 m per frame. 6 frames only. */
  assert_int_equal(tn_clip_new(&layer, make_skel(), 6, 0.1), 0);
  for (int f = 0; f < 6; f++) {
    tn_clip_rot(layer, f)[1] = rx(0.2 + 0.05 * f);
    tn_clip_pos(layer, f)[0] = tn_v3(7, 2 + 0.01 * f, 0);
  }
  assert_int_equal(tn_edit_layer(c, layer, 0.5, TN_LAYER_FIRST_FRAME, &o), 0);
  for (int f = 0; f < 11; f++) {
    int lf = f < 5 ? f : 5; /* the layer holds its last deviation */
    tn_quat want = tn_q_mul(rz(0.1 * f), rx(0.5 * 0.05 * lf));
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[1], want) < 1e-12);
    assert_near(tn_clip_pos(o, f)[0].y, 1 + 0.5 * 0.01 * lf, 1e-12);
    assert_near(tn_clip_pos(o, f)[0].x, f, 1e-12);
  }
  tn_clip_free(o);
  /* From the rest pose the layer's first-frame rotation counts too. */
  assert_int_equal(tn_edit_layer(c, layer, 1, TN_LAYER_REST, &o), 0);
  assert_true(tn_q_angle_between(tn_clip_rot(o, 0)[1], rx(0.2)) < 1e-12);
  tn_clip_free(o);
  tn_clip_free(layer);
  tn_clip_free(c);
}

static void test_root_path(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o;
  for (int f = 0; f < 11; f++)
    tn_clip_pos(c, f)[0] = tn_v3(1 + f, 1 + 0.1 * f, -0.5 * f);
  assert_int_equal(tn_edit_scale_root_path(c, 2, 0, &o), 0);
  for (int f = 0; f < 11; f++) {
    tn_vec3 p = tn_clip_pos(o, f)[0];
    assert_near(p.x, 1 + 2 * f, 1e-12);
    assert_near(p.y, 1, 1e-12);
    assert_near(p.z, -1.0 * f, 1e-12);
  }
  tn_clip_free(o);
  tn_clip_free(c);
}

/* Every operation fails cleanly (TN_ENOMEM, *out NULL, nothing leaked under
 * ASan) at each allocation it makes, then succeeds. */
static int op_edit(int which, const tn_clip *c, const tn_clip *layer,
                   tn_clip **o) {
  tn_warp_key k[2] = {{0.5, 0.2}, {0.7, 0.8}};
  double e[3] = {0.1, 0.2, 0.3}, src[2] = {0.7, 0.5}, dst[2] = {0.8, 0.2};
  switch (which) {
  case 0: return tn_edit_speed(c, 2, o);
  case 1: return tn_edit_shift(c, 0.25, o);
  case 2: return tn_edit_trim(c, 0.25, 0.75, o);
  case 3: return tn_edit_warp(c, k, 2, o);
  case 4: return tn_edit_align_events(c, src, dst, 2, o);
  case 5: return tn_edit_resample(c, 20, o);
  case 6: return tn_edit_scale_angles(c, 2, TN_EDIT_REF_MEAN, NULL, o);
  case 7: return tn_edit_offset(c, 1, e, o);
  case 8: return tn_edit_layer(c, layer, 0.5, TN_LAYER_FIRST_FRAME, o);
  default: return tn_edit_scale_root_path(c, 2, 1, o);
  }
}

static void test_alloc_failures(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *layer = make_clip();
  for (int which = 0; which < 10; which++) {
    for (long k = 0;; k++) {
      tn_clip *o = (tn_clip *)1;
      tn_alloc_fail_after(k);
      int r = op_edit(which, c, layer, &o);
      tn_alloc_fail_after(-1);
      if (r == 0) {
        assert_non_null(o);
        tn_clip_free(o);
        break;
      }
      assert_int_equal(r, TN_ENOMEM);
      assert_null(o);
      assert_true(k < 100);
    }
  }
  tn_clip_free(layer);
  tn_clip_free(c);
}

/* Every time operation that can grow a clip counts its output against the
 * caller's limit before allocating: over it, TN_ELIMIT with the count and
 * no allocation at all; at it, the clip is made. The counts are worked out
 * from the 1 s, 11-frame clip at 0.1 s. */
static void test_frame_limits(void **state) {
  (void)state;
  tn_clip *c = make_clip(), *o = (tn_clip *)1;
  tn_clip_limit l;
  tn_warp_key slow[2] = {{0, 0}, {1, 1e6}};
  double src[1] = {1}, dst[1] = {1e6};
  struct {
    const char *what;
    double frames; /* the output they ask for */
  } cases[] = {
      {"speed 1e-9", 1e10 + 1}, /* 1 s / 1e-9 at 0.1 s */
      {"shift 1e9", 1e10 + 11}, /* (1e9 + 1) s at 0.1 s */
      {"warp", 1e7 + 1},        /* source 1 s shown at 1e6 s */
      {"align", 1e7 + 1},       /* the same warp as event pairs */
      {"resample 1e7", 1e7 + 1}, /* 1 s at 1e-7 s */
  };
  for (int i = 0; i < 5; i++) {
    tn_clip_limit_init(&l, 1000000);
    unsigned long before = tn_alloc_count();
    int r = i == 0   ? tn_edit_speed_limited(c, 1e-9, &l, &o)
            : i == 1 ? tn_edit_shift_limited(c, 1e9, &l, &o)
            : i == 2 ? tn_edit_warp_limited(c, slow, 2, &l, &o)
            : i == 3 ? tn_edit_align_events_limited(c, src, dst, 1, &l, &o)
                     : tn_edit_resample_limited(c, 1e7, &l, &o);
    if (r != TN_ELIMIT || l.frames != cases[i].frames)
      fail_msg("%s: %s, %.17g frames", cases[i].what, tn_err_name(r), l.frames);
    assert_null(o);
    /* align sorts a copy of its keys; nothing else allocates */
    assert_true(tn_alloc_count() - before <= (i == 3 ? 2u : 1u));
    assert_non_null(strstr(l.msg, "more than the limit of 1000000"));
  }
  /* At the limit: speed 0.5 makes 21 frames, shift 0.5 makes 16. */
  tn_clip_limit_init(&l, 21);
  assert_int_equal(tn_edit_speed_limited(c, 0.5, &l, &o), 0);
  assert_int_equal(o->n_frames, 21);
  tn_clip_free(o);
  tn_clip_limit_init(&l, 20);
  assert_int_equal(tn_edit_speed_limited(c, 0.5, &l, &o), TN_ELIMIT);
  assert_true(l.frames == 21);
  assert_string_equal(l.msg, "21 output frames, more than the limit of 20");
  tn_clip_limit_init(&l, 16);
  assert_int_equal(tn_edit_shift_limited(c, 0.5, &l, &o), 0);
  assert_int_equal(o->n_frames, 16);
  tn_clip_free(o);
  tn_clip_limit_init(&l, 15);
  assert_int_equal(tn_edit_shift_limited(c, 0.5, &l, &o), TN_ELIMIT);
  /* The plain forms keep the hard cap. */
  assert_int_equal(tn_edit_speed(c, 1e-9, &o), TN_ELIMIT);
  assert_int_equal(tn_edit_resample(c, 2e7, &o), TN_ELIMIT);
  tn_clip_free(c);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_speed),
      cmocka_unit_test(test_shift),
      cmocka_unit_test(test_trim),
      cmocka_unit_test(test_warp_eval),
      cmocka_unit_test(test_warp_clip),
      cmocka_unit_test(test_resample),
      cmocka_unit_test(test_scale_angles),
      cmocka_unit_test(test_offset),
      cmocka_unit_test(test_layer),
      cmocka_unit_test(test_root_path),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_frame_limits),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
