/* `tendon edit` run as the real binary on the bundled demo clip (6 s at
 * 60 fps, 361 frames) and on a shared mocap file (skipped visibly when
 * absent): frame counts worked out by hand for the time operations, and the
 * written files read back and compared with the library's own result for
 * the value operations, so the command and the API cannot drift apart. */
#include "testutil.h"

#include "core/err.h"
#include "motion/blend.h"
#include "motion/bvh.h"
#include "motion/edit.h"
#include "motion/filter.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TN_DEMO_CLIP
#error "TN_DEMO_CLIP must name the generated demo clip"
#endif

static char *tmp;

static int setup(void **state) {
  (void)state;
  tmp = tn_test_tmpdir();
  return tmp ? 0 : -1;
}

static int teardown(void **state) {
  (void)state;
  tn_test_rmdir(tmp);
  free(tmp);
  return 0;
}

static char *out_path(const char *name) {
  static char buf[4096];
  snprintf(buf, sizeof buf, "%s/%s", tmp, name);
  return buf;
}

static tn_clip *load(const char *path) {
  tn_clip *c = NULL;
  tn_diag d;
  tn_diag_init(&d);
  int r = tn_bvh_read_file(path, NULL, &c, NULL, &d);
  if (r) {
    tn_diag_print(&d, stderr, "load: ");
    fail();
  }
  tn_diag_free(&d);
  return c;
}

/* Run `tendon edit IN -o OUT ops...` (NULL-terminated), expect status 0 and
 * return the loaded output. */
static tn_clip *run_edit(const char *in, const char *out, ...) {
  char *argv[32];
  int n = 0;
  argv[n++] = (char *)tn_test_tendon_bin();
  argv[n++] = "edit";
  argv[n++] = (char *)in;
  argv[n++] = "-o";
  argv[n++] = (char *)out;
  va_list ap;
  va_start(ap, out);
  const char *a;
  while ((a = va_arg(ap, const char *)) && n < 31)
    argv[n++] = (char *)a;
  va_end(ap);
  argv[n] = NULL;
  char *err = NULL;
  int st = tn_test_run(argv, NULL, NULL, &err, 120);
  if (st != 0) {
    fprintf(stderr, "tendon edit exit %d: %s\n", st, err ? err : "");
    fail();
  }
  free(err);
  return load(out);
}

/* Largest rotation difference between two clips of the same shape. */
static double max_rot_diff(const tn_clip *a, const tn_clip *b) {
  assert_int_equal(a->n_frames, b->n_frames);
  assert_int_equal(a->skel->n_joints, b->skel->n_joints);
  double m = 0;
  size_t n = (size_t)a->n_frames * (size_t)a->skel->n_joints;
  for (size_t i = 0; i < n; i++)
    m = fmax(m, tn_q_angle_between(a->rot[i], b->rot[i]));
  return m;
}

static double max_pos_diff(const tn_clip *a, const tn_clip *b) {
  double m = 0;
  size_t n = (size_t)a->n_frames * (size_t)a->skel->n_joints;
  for (size_t i = 0; i < n; i++)
    m = fmax(m, tn_v3_len(tn_v3_sub(a->pos[i], b->pos[i])));
  return m;
}

/* Values go through 9 significant digits of degrees and file units. */
#define FILE_EPS 1e-6

static void test_usage(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "edit", "--help", NULL), 0);
  assert_non_null(strstr(out, "--filter butter:CUTOFF_HZ"));
  free(out);
  free(err);
  const char *bad[][2] = {
      {"--speed", "-1"},       {"--speed", "x"},
      {"--filter", "foo:1"},   {"--filter", "savgol:4:2"},
      {"--warp", "1:2,0.5:3"}, {"--bands", "1,,2"},
      {"--offset", "Head:1,2"}, {"--blend", "x.bvh"},
      {"--frobnicate", "1"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    err = NULL;
    int st = tn_test_tendon(NULL, &err, "edit", TN_DEMO_CLIP, "-o",
                            out_path("x.bvh"), bad[i][0], bad[i][1], NULL);
    if (st != 2)
      fprintf(stderr, "%s %s: exit %d\n", bad[i][0], bad[i][1], st);
    assert_int_equal(st, 2);
    assert_non_null(strstr(err, "tendon: "));
    free(err);
  }
  assert_int_equal(tn_test_tendon(NULL, NULL, "edit", NULL), 2);
  assert_int_equal(tn_test_tendon(NULL, NULL, "edit", "/nonexistent.bvh", "-o",
                                  out_path("x.bvh"), NULL),
                   1);
  /* Well-formed but impossible for this clip: failure, not usage. */
  assert_int_equal(tn_test_tendon(NULL, NULL, "edit", TN_DEMO_CLIP, "-o",
                                  out_path("x.bvh"), "--filter", "butter:40",
                                  NULL),
                   1);
  assert_int_equal(tn_test_tendon(NULL, NULL, "edit", TN_DEMO_CLIP, "-o",
                                  out_path("x.bvh"), "--offset", "Nose:1,2,3",
                                  NULL),
                   1);
}

static void test_time_ops(void **state) {
  (void)state;
  tn_clip *in = load(TN_DEMO_CLIP);
  assert_int_equal(in->n_frames, 361);
  double ft = in->frame_time_s, len = in->n_frames * ft;
  /* --speed 2 halves Frames * Frame Time (to within a frame). */
  tn_clip *o = run_edit(TN_DEMO_CLIP, out_path("speed.bvh"), "--speed", "2", NULL);
  assert_int_equal(o->n_frames, 181);
  assert_true(fabs(o->n_frames * o->frame_time_s - len / 2) <= ft);
  tn_clip *lib;
  assert_int_equal(tn_edit_speed(in, 2, &lib), 0);
  assert_true(max_rot_diff(o, lib) < FILE_EPS);
  tn_clip_free(lib);
  tn_clip_free(o);
  o = run_edit(TN_DEMO_CLIP, out_path("trim.bvh"), "--trim", "1:3", NULL);
  assert_int_equal(o->n_frames, 121);
  tn_clip_free(o);
  o = run_edit(TN_DEMO_CLIP, out_path("rs.bvh"), "--resample", "30", NULL);
  assert_int_equal(o->n_frames, 181);
  assert_true(fabs(o->frame_time_s - 1 / 30.0) < 1e-6);
  tn_clip_free(o);
  /* Warp 1 s to 2 s: the rest follows at speed 1, so 7 s, 421 frames. */
  o = run_edit(TN_DEMO_CLIP, out_path("warp.bvh"), "--warp", "1:2", NULL);
  assert_int_equal(o->n_frames, 421);
  tn_clip_free(o);
  /* Operations run in order: trim to 2 s, then speed 2, then shift 0.5. */
  o = run_edit(TN_DEMO_CLIP, out_path("chain.bvh"), "--trim", "0:2", "--speed",
               "2", "--shift", "0.5", NULL);
  assert_int_equal(o->n_frames, 91); /* 1 s + 0.5 s at 60 fps */
  tn_clip_free(o);
  tn_clip_free(in);
}

static void test_value_ops(void **state) {
  (void)state;
  tn_clip *in = load(TN_DEMO_CLIP), *lib, *o;
  tn_filter_spec sp = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 3, .order = 4};
  o = run_edit(TN_DEMO_CLIP, out_path("f.bvh"), "--filter", "butter:3", NULL);
  assert_int_equal(tn_filter_clip(in, &sp, NULL, 1, &lib), 0);
  assert_true(max_rot_diff(o, lib) < FILE_EPS);
  assert_true(max_pos_diff(o, lib) < FILE_EPS);
  assert_true(max_rot_diff(o, in) > 1e-3); /* it did filter */
  tn_clip_free(lib);
  tn_clip_free(o);
  /* --joints limits the filter: the other joints are bit-for-bit input. */
  o = run_edit(TN_DEMO_CLIP, out_path("fj.bvh"), "--joints", "RightForeArm",
               "--filter", "gauss:0.1", NULL);
  int j = tn_skeleton_find(in->skel, "RightForeArm");
  assert_true(j >= 0);
  double other = 0, sel = 0;
  for (int f = 0; f < in->n_frames; f++)
    for (int k = 0; k < in->skel->n_joints; k++) {
      double d = tn_q_angle_between(tn_clip_rot(o, f)[k], tn_clip_rot(in, f)[k]);
      if (k == j)
        sel = fmax(sel, d);
      else
        other = fmax(other, d);
    }
  assert_true(other < FILE_EPS);
  assert_true(sel > 1e-3);
  tn_clip_free(o);
  double g[4] = {1, 0.5, 1, 2};
  o = run_edit(TN_DEMO_CLIP, out_path("b.bvh"), "--bands", "1,0.5,1,2", NULL);
  assert_int_equal(tn_filter_bands_clip(in, g, 4, NULL, 1, &lib), 0);
  assert_true(max_rot_diff(o, lib) < FILE_EPS);
  tn_clip_free(lib);
  tn_clip_free(o);
  o = run_edit(TN_DEMO_CLIP, out_path("s.bvh"), "--scale-angles", "1.5:mean", NULL);
  assert_int_equal(tn_edit_scale_angles(in, 1.5, TN_EDIT_REF_MEAN, NULL, &lib), 0);
  assert_true(max_rot_diff(o, lib) < FILE_EPS);
  tn_clip_free(lib);
  tn_clip_free(o);
  /* --offset Head:10,0,0 (ZXY: 10 degrees about Z, parent side). */
  o = run_edit(TN_DEMO_CLIP, out_path("o.bvh"), "--offset", "Head:10,0,0", NULL);
  int h = tn_skeleton_find(in->skel, "Head");
  for (int f = 0; f < in->n_frames; f += 60) {
    tn_quat want = tn_q_mul(tn_q_axis_angle(tn_v3(0, 0, 1), 10 * TN_DEG),
                            tn_clip_rot(in, f)[h]);
    assert_true(tn_q_angle_between(tn_clip_rot(o, f)[h], want) < FILE_EPS);
  }
  tn_clip_free(o);
  /* Layering a clip's own motion at weight 1 doubles its deviation from
   * the first frame; the library agrees. */
  o = run_edit(TN_DEMO_CLIP, out_path("l.bvh"), "--layer",
               TN_DEMO_CLIP ":1", NULL);
  assert_int_equal(tn_edit_layer(in, in, 1, TN_LAYER_FIRST_FRAME, &lib), 0);
  assert_true(max_rot_diff(o, lib) < FILE_EPS);
  tn_clip_free(lib);
  tn_clip_free(o);
  o = run_edit(TN_DEMO_CLIP, out_path("lr.bvh"), "--layer",
               TN_DEMO_CLIP ":0.5:rest", NULL);
  assert_int_equal(tn_edit_layer(in, in, 0.5, TN_LAYER_REST, &lib), 0);
  assert_true(max_rot_diff(o, lib) < FILE_EPS);
  tn_clip_free(lib);
  tn_clip_free(o);
  tn_clip_free(in);
}

static void test_combine_ops(void **state) {
  (void)state;
  tn_clip *in = load(TN_DEMO_CLIP), *o;
  /* Blending a clip with itself, aligned or not, gives the clip. */
  o = run_edit(TN_DEMO_CLIP, out_path("bl.bvh"), "--blend",
               TN_DEMO_CLIP ":0.5:align", NULL);
  assert_true(max_rot_diff(o, in) < FILE_EPS);
  tn_clip_free(o);
  o = run_edit(TN_DEMO_CLIP, out_path("ap.bvh"), "--append",
               TN_DEMO_CLIP ":0.5", NULL);
  assert_int_equal(o->n_frames, 361 + 361 - 30);
  tn_clip_free(o);
  o = run_edit(TN_DEMO_CLIP, out_path("lp.bvh"), "--loop", "0.5", NULL);
  assert_int_equal(o->n_frames, 331);
  tn_clip_free(o);
  /* Clean-up on a clip that needs none changes nothing. */
  o = run_edit(TN_DEMO_CLIP, out_path("cl.bvh"), "--despike", NULL);
  assert_true(max_rot_diff(o, in) < FILE_EPS);
  tn_clip_free(o);
  /* A floor 1 m up lifts the root of every frame. */
  o = run_edit(TN_DEMO_CLIP, out_path("fl.bvh"), "--fix-floor=1", NULL);
  assert_int_equal(o->n_frames, 361);
  for (int f = 0; f < 361; f += 30)
    assert_true(tn_clip_pos(o, f)[0].y > tn_clip_pos(in, f)[0].y + 0.1);
  tn_clip_free(o);
  tn_clip_free(in);
}

static void test_shared_file(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  char *path = tn_test_mocap_path("creativeinquiry/94_01.bvh");
  if (!path) {
    fprintf(stderr, "SKIP %s: creativeinquiry/94_01.bvh not found\n", __func__);
    skip();
  }
  tn_clip *in = load(path);
  tn_clip *o = run_edit(path, out_path("m.bvh"), "--speed", "2", "--filter",
                        "butter:6:2", "--bands", "1,1,1.5", "--despike",
                        "--fix-floor", NULL);
  assert_true(fabs(o->n_frames * o->frame_time_s -
                   in->n_frames * in->frame_time_s / 2) <= in->frame_time_s);
  assert_int_equal(o->skel->n_joints, in->skel->n_joints);
  tn_clip_free(o);
  o = run_edit(path, out_path("m2.bvh"), "--trim", "2:6", "--loop", "0.5",
               "--append", path, NULL);
  assert_true(o->n_frames > in->n_frames);
  tn_clip_free(o);
  tn_clip_free(in);
  free(path);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_usage),       cmocka_unit_test(test_time_ops),
      cmocka_unit_test(test_value_ops),   cmocka_unit_test(test_combine_ops),
      cmocka_unit_test(test_shared_file),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
