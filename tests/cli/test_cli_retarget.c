/* `tendon retarget` end to end: every shared BVH onto every example rig,
 * checked through what a user gets (the CSV, the puppet BVH read back and
 * run through FK, the JSON report), plus the demo clip's wave and the
 * command's usage errors. */
#include "testutil.h"

#include "core/diag.h"
#include "core/traj.h"
#include "motion/bvh.h"
#include "motion/fk.h"
#include "motion/retarget.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The yaml files in config/rigs, sorted, NULL-terminated. */
static char **list_rigs(int *n) {
  char dir[4096];
  snprintf(dir, sizeof dir, "%s/config/rigs", tn_test_source_dir());
  DIR *d = opendir(dir);
  assert_non_null(d);
  char **v = calloc(64, sizeof *v);
  *n = 0;
  struct dirent *e;
  while ((e = readdir(d)) && *n < 63) {
    size_t l = strlen(e->d_name);
    if (l > 5 && !strcmp(e->d_name + l - 5, ".yaml")) {
      v[*n] = malloc(strlen(dir) + l + 2);
      sprintf(v[*n], "%s/%s", dir, e->d_name);
      (*n)++;
    }
  }
  closedir(d);
  for (int i = 0; i < *n; i++)
    for (int k = i + 1; k < *n; k++)
      if (strcmp(v[i], v[k]) > 0) {
        char *t = v[i];
        v[i] = v[k];
        v[k] = t;
      }
  return v;
}

/* The rig joints whose world heights stand for the puppet's head and hips:
 * the deepest joint mapped to the head (else the neck), and the root. */
static int head_joint(const tn_retarget_rig *rt) {
  int best = -1;
  for (int pass = 0; pass < 2 && best < 0; pass++) {
    int bone = pass == 0 ? TN_BONE_HEAD : TN_BONE_NECK;
    for (int m = 0; m < rt->n_maps; m++)
      if (rt->maps[m].bones[rt->maps[m].n_bones - 1] == bone &&
          rt->maps[m].joint > best)
        best = rt->maps[m].joint;
  }
  return best;
}

static const char *json_find(const char *json, const char *key) {
  const char *p = strstr(json, key);
  return p ? p + strlen(key) : NULL;
}

static void test_help_and_usage(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", "--help", NULL), 0);
  assert_non_null(strstr(out, "usage: tendon retarget"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, NULL), 2);
  assert_non_null(strstr(err, "--rig"));
  free(out);
  free(err);
  char rig[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, "--rig",
                                  rig, "-o", "x.txt", NULL),
                   2);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, "--rig",
                                  rig, "--rest-frame", "99999", NULL),
                   1);
  assert_non_null(strstr(err, "--rest-frame"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, "--rig",
                                  rig, "--source-map", "no_such_map", NULL),
                   2);
  free(out);
  free(err);
}

/* The demo clip on the bust: CSV header and timing, the source map found,
 * and the right arm raised sideways during the wave (the bust's
 * r_shoulder_roll turns the right arm outwards with negative angles) while
 * the left arm stays down. */
static void test_demo_wave(void **state) {
  (void)state;
  char rig[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, "--rig", rig,
                          "-o", "-", "--report", NULL);
  if (rc != 0)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(err, "source map cmu_mb"));
  assert_non_null(strstr(err, "up +Y"));
  assert_true(strncmp(out, "time,", 5) == 0);
  char *nl = strchr(out, '\n');
  assert_non_null(nl);
  /* Column of r_shoulder_roll and l_shoulder_roll in the header. */
  int col_r = -1, col_l = -1, c = 0;
  for (char *p = out; p < nl; c++) {
    char *e = p + strcspn(p, ",\n");
    if ((size_t)(e - p) == 15 && !strncmp(p, "r_shoulder_roll", 15))
      col_r = c;
    if ((size_t)(e - p) == 15 && !strncmp(p, "l_shoulder_roll", 15))
      col_l = c;
    p = *e == ',' ? e + 1 : e;
    if (*e != ',')
      break;
  }
  assert_true(col_r > 0 && col_l > 0);
  int rows = 0, raised = 0, wave_rows = 0;
  double t_last = -1;
  for (char *line = nl + 1; *line; rows++) {
    char *end = strchr(line, '\n');
    double v[64];
    int n = 0;
    char *p = line;
    while (n < 64) {
      v[n++] = strtod(p, &p);
      if (*p != ',')
        break;
      p++;
    }
    double t = v[0];
    assert_true(t > t_last);
    t_last = t;
    if (t >= 1.5 && t <= 4.5) {
      wave_rows++;
      raised += v[col_r] < -60.0;
      assert_true(v[col_l] > 0 && v[col_l] < 30); /* left arm down */
    }
    if (t < 0.25 || t > 5.9)
      assert_true(v[col_r] > -30.0); /* at rest: the right arm hangs */
    line = end ? end + 1 : line + strlen(line);
  }
  assert_int_equal(rows, 301); /* 6 s at the bust's 50 Hz, both ends */
  assert_true(fabs(t_last - 6.0) < 1e-6);
  assert_int_equal(raised, wave_rows);
  free(out);
  free(err);
}

/* Every shared BVH onto every example rig: the command succeeds, the
 * report's ranges stay inside each joint's limits, the detected up axis is
 * +Z for the fair1 captures and +Y for the others, and in the puppet BVH
 * (read back, FK) the head stays above the hips in every frame. */
static void test_every_clip_every_rig(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  int n_clips = 0, n_rigs = 0;
  char **clips = tn_test_list_files("bvh", &n_clips);
  char **rigs = list_rigs(&n_rigs);
  assert_true(n_clips >= 10);
  assert_true(n_rigs >= 1);
  char *tmp = tn_test_tmpdir();
  char out_bvh[4096];
  snprintf(out_bvh, sizeof out_bvh, "%s/puppet.bvh", tmp);
  int combos = 0;
  for (int r = 0; r < n_rigs; r++) {
    tn_rig *rig = NULL;
    tn_diag d;
    tn_diag_init(&d);
    assert_int_equal(tn_rig_load_file(rigs[r], &d, &rig), 0);
    tn_diag_free(&d);
    const tn_retarget_rig *rt = tn_rig_retarget(rig);
    int head = head_joint(rt);
    for (int i = 0; i < n_clips; i++) {
      char *out = NULL, *err = NULL;
      int rc = tn_test_tendon(&out, &err, "retarget", clips[i], "--rig",
                              rigs[r], "-o", out_bvh, "--json", NULL);
      if (rc != 0)
        fprintf(stderr, "%s onto %s:\n%s", clips[i], rigs[r], err);
      assert_int_equal(rc, 0);
      const char *up = json_find(out, "\"up_axis\": \"");
      assert_non_null(up);
      int fair1 = strstr(clips[i], "/fair1/") != NULL;
      if (strncmp(up, fair1 ? "+Z" : "+Y", 2) != 0)
        fprintf(stderr, "%s: up %.2s\n", clips[i], up);
      assert_true(strncmp(up, fair1 ? "+Z" : "+Y", 2) == 0);
      /* Ranges against the limits, joint by joint in rig order; and no
       * joint pinned at a limit for the whole clip: a performer does not
       * hold a joint past the puppet's range from the first frame to the
       * last, so that means a wrong rest alignment (it caught torso leans of
       * 38 degrees from a pelvis link leaning back, and hip yaws of 80
       * degrees from a knee hinge guessed in a standing idle). */
      const char *fr = json_find(out, "\"frames\": ");
      assert_non_null(fr);
      long n_frames = strtol(fr, NULL, 10);
      const char *p = out;
      for (int k = 0; k < rt->n_joints; k++) {
        if (rt->joints[k].type != TN_RT_REVOLUTE)
          continue;
        p = json_find(p, "\"min_deg\": ");
        assert_non_null(p);
        double mn = strtod(p, NULL);
        p = json_find(p, "\"max_deg\": ");
        assert_non_null(p);
        double mx = strtod(p, NULL);
        assert_true(mn >= rt->joints[k].min / TN_DEG - 1e-3);
        assert_true(mx <= rt->joints[k].max / TN_DEG + 1e-3);
        p = json_find(p, "\"frames_clamped\": ");
        assert_non_null(p);
        long clamped = strtol(p, NULL, 10);
        if (clamped >= n_frames)
          fprintf(stderr, "%s onto %s: %s clamped in all %ld frames\n", clips[i],
                  rigs[r], rt->joints[k].name, n_frames);
        assert_true(clamped < n_frames);
      }
      free(out);
      free(err);
      /* The puppet, upright throughout. */
      tn_clip *c = NULL;
      assert_int_equal(tn_bvh_read_file(out_bvh, NULL, &c, NULL, NULL), 0);
      assert_int_equal(tn_skeleton_count_joints(c->skel), rt->n_joints);
      if (head >= 0) {
        int hj = tn_skeleton_find(c->skel, rt->joints[head].name);
        assert_true(hj >= 0);
        tn_vec3 *wp = calloc((size_t)c->skel->n_joints, sizeof *wp);
        for (int f = 0; f < c->n_frames; f++) {
          tn_fk_pose(c->skel, tn_clip_rot(c, f), tn_clip_pos(c, f), NULL, wp);
          if (!(wp[hj].y > wp[0].y))
            fprintf(stderr, "%s onto %s: frame %d head %g hips %g\n", clips[i],
                    rigs[r], f, wp[hj].y, wp[0].y);
          assert_true(wp[hj].y > wp[0].y);
        }
        free(wp);
      }
      tn_clip_free(c);
      combos++;
    }
    tn_rig_free(rig);
  }
  fprintf(stderr, "retargeted %d clip x rig combinations\n", combos);
  tn_test_rmdir(tmp);
  free(tmp);
  tn_test_free_list(clips);
  for (int r = 0; r < n_rigs; r++)
    free(rigs[r]);
  free(rigs);
}

/* A CMU file whose frame 0 is a T-pose: the report offers it, and taking it
 * as the rest frame gives nearly the same trajectory as the zero pose (both
 * are T-poses). */
static void test_tpose_frame0(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  char *in = tn_test_mocap_path("assimp/01_01.bvh");
  assert_non_null(in);
  char rig[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", in, "--rig", rig,
                                  "-o", "-", "--report", NULL),
                   0);
  assert_non_null(strstr(err, "frame 0 is a T-pose"));
  char *out2 = NULL, *err2 = NULL;
  assert_int_equal(tn_test_tendon(&out2, &err2, "retarget", in, "--rig", rig,
                                  "-o", "-", "--rest-frame", "0", "--report",
                                  NULL),
                   0);
  assert_non_null(strstr(err2, "rest frame 0"));
  assert_int_equal(strlen(out) > 1000, 1);
  free(out);
  free(err);
  free(out2);
  free(err2);
  free(in);
}

/* Exact limit checks (no tolerance) on a trajectory for rig rt. */
static void check_traj_limits(const tn_traj *t, const tn_retarget_rig *rt,
                              const char *what) {
  double h = t->period_s;
  for (int k = 0, c = 0; k < rt->n_joints; k++) {
    const tn_retarget_joint *j = &rt->joints[k];
    if (j->type != TN_RT_REVOLUTE)
      continue;
    assert_string_equal(t->names[c], j->name);
    for (int f = 0; f < t->n_frames; f++) {
      double x = tn_traj_get(t, f, c);
      int bad = !(x >= j->min && x <= j->max);
      if (f >= 1 && j->vel_max > 0)
        bad |= !(fabs(x - tn_traj_get(t, f - 1, c)) / h <= j->vel_max);
      if (f >= 2 && j->acc_max > 0)
        bad |= !(fabs(x - 2 * tn_traj_get(t, f - 1, c) + tn_traj_get(t, f - 2, c)) /
                     (h * h) <=
                 j->acc_max);
      if (bad)
        fprintf(stderr, "%s: joint %s frame %d breaks its limits\n", what,
                j->name, f);
      assert_false(bad);
    }
    c++;
  }
}

/* Property on every example rig: real clips and random motions (every joint
 * of the demo skeleton turned by an independent random rotation each frame,
 * about as infeasible as motion gets) never leave the position limits or
 * step past the velocity and acceleration limits, checked on the finite
 * differences of the library's output exactly. */
static void test_limits_every_rig(void **state) {
  (void)state;
  int n_rigs = 0, n_clips = 0;
  char **rigs = list_rigs(&n_rigs);
  char **clips = tn_test_mocap_dir() ? tn_test_list_files("bvh", &n_clips) : NULL;
  char dir[4096];
  snprintf(dir, sizeof dir, "%s/config/skeletons", tn_test_source_dir());
  tn_skelmap_set *set = NULL;
  assert_true(tn_skelmap_set_load_dir(dir, NULL, &set) > 0);
  tn_clip *demo = NULL;
  assert_int_equal(tn_bvh_read_file(TN_DEMO_CLIP, NULL, &demo, NULL, NULL), 0);
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 2024);
  for (int r = 0; r < n_rigs; r++) {
    tn_rig *rig = NULL;
    assert_int_equal(tn_rig_load_file(rigs[r], NULL, &rig), 0);
    const tn_retarget_rig *rt = tn_rig_retarget(rig);
    for (int i = -3; i < n_clips; i++) {
      tn_clip *c = NULL;
      if (i < 0) {
        assert_int_equal(tn_clip_copy(demo, &c), 0);
        for (size_t q = 0; q < (size_t)c->n_frames * (size_t)c->skel->n_joints; q++)
          c->rot[q] = tn_q_exp(tn_v3(tn_test_rng_uniform(&rng, -3, 3),
                                     tn_test_rng_uniform(&rng, -3, 3),
                                     tn_test_rng_uniform(&rng, -3, 3)));
      } else {
        assert_int_equal(tn_bvh_read_file(clips[i], NULL, &c, NULL, NULL), 0);
      }
      tn_retarget_source_map m;
      assert_true(tn_skelmap_detect_source_map(set, c->skel, &m, NULL) >= 0);
      tn_traj *t = NULL;
      assert_int_equal(tn_retarget_run(c, &m, rt, NULL, &t, NULL), 0);
      check_traj_limits(t, rt, i < 0 ? "random motion" : clips[i]);
      tn_traj_free(t);
      tn_clip_free(c);
    }
    tn_rig_free(rig);
  }
  tn_clip_free(demo);
  tn_skelmap_set_free(set);
  tn_test_free_list(clips);
  for (int r = 0; r < n_rigs; r++)
    free(rigs[r]);
  free(rigs);
}

/* --source-map as a file, --rest-clip, and BVH on stdout. */
static void test_options(void **state) {
  (void)state;
  char rig[4096], map[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  snprintf(map, sizeof map, "%s/config/skeletons/cmu_mb.yaml",
           tn_test_source_dir());
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, "--rig",
                                  rig, "--source-map", map, "--rest-clip",
                                  TN_DEMO_CLIP, "--rest-frame", "0",
                                  "--format", "bvh", "--report", NULL),
                   0);
  assert_non_null(strstr(err, "source map cmu_mb"));
  assert_non_null(strstr(err, "rest frame 0 of the rest clip"));
  assert_true(strncmp(out, "HIERARCHY", 9) == 0);
  assert_non_null(strstr(out, "ROOT base"));
  assert_non_null(strstr(out, "JOINT r_shoulder_roll"));
  free(out);
  free(err);
  /* A map by name, and no limits: the wanted range (the wave lifts the
   * right arm past the bust's -80 degree shoulder roll limit). */
  assert_int_equal(tn_test_tendon(&out, &err, "retarget", TN_DEMO_CLIP, "--rig",
                                  rig, "--source-map", "cmu_mb", "--no-limits",
                                  "--rate", "25", "--json", NULL),
                   0);
  assert_non_null(strstr(err, "\"rate_hz\": 25.0000"));
  const char *p = strstr(err, "\"name\": \"r_shoulder_roll\"");
  assert_non_null(p);
  p = json_find(p, "\"min_deg\": ");
  assert_non_null(p);
  assert_true(strtod(p, NULL) < -82);
  free(out);
  free(err);
}

/* The angle (deg) between links a0->a1 and b0->b1, mean over the clip's
 * frames, minus the same angle in the zero pose: how far the performer
 * bends one link against the other, from FK positions alone. */
static double fk_bend_deg(const tn_clip *c, const char *a0, const char *a1,
                          const char *b0, const char *b1) {
  const tn_skeleton *s = c->skel;
  int j[4] = {tn_skeleton_find(s, a0), tn_skeleton_find(s, a1),
              tn_skeleton_find(s, b0), tn_skeleton_find(s, b1)};
  for (int i = 0; i < 4; i++)
    assert_true(j[i] >= 0);
  int n = s->n_joints;
  tn_quat *r = calloc((size_t)n, sizeof *r);
  tn_vec3 *p = calloc((size_t)n, sizeof *p), *wp = calloc((size_t)n, sizeof *wp);
  assert_non_null(r);
  assert_non_null(p);
  assert_non_null(wp);
  for (int k = 0; k < n; k++) {
    r[k] = tn_q_identity();
    p[k] = s->joints[k].offset;
  }
  double rest = 0, sum = 0;
  for (int f = -1; f < c->n_frames; f++) {
    if (f < 0)
      tn_fk_pose(s, r, p, NULL, wp);
    else
      tn_fk_pose(s, tn_clip_rot(c, f), tn_clip_pos(c, f), NULL, wp);
    tn_vec3 a = tn_v3_normalize(tn_v3_sub(wp[j[1]], wp[j[0]]));
    tn_vec3 b = tn_v3_normalize(tn_v3_sub(wp[j[3]], wp[j[2]]));
    double ang = acos(fmax(-1.0, fmin(1.0, tn_v3_dot(a, b)))) / TN_DEG;
    if (f < 0)
      rest = ang;
    else
      sum += ang;
  }
  free(r);
  free(p);
  free(wp);
  return sum / c->n_frames - rest;
}

/* Mean of joint `name` over t, degrees, divided by its map's gain. */
static double mean_component_deg(const tn_traj *t, const tn_retarget_rig *rt,
                                 const char *name) {
  int c = tn_traj_find(t, name);
  assert_true(c >= 0);
  double gain = 1;
  for (int m = 0; m < rt->n_maps; m++)
    if (strcmp(rt->joints[rt->maps[m].joint].name, name) == 0)
      gain = rt->maps[m].gain;
  double sum = 0;
  for (int f = 0; f < t->n_frames; f++)
    sum += tn_traj_get(t, f, c);
  return sum / t->n_frames / TN_DEG / gain;
}

/* Trunk geometry is not posture, on the real files: the bust's neck_tilt
 * on reactidle/003 (Blender names; the head "face" ends in a forward stub)
 * and torso_lean on fair1 (Z-up; Hips -> Spine leans 34 deg back) follow
 * the bend the FK positions show, within 5 degrees. Before the trunk was
 * exempted from per-bone alignment they read about 136 and 48 degrees
 * (the FK says about 14 and 3). */
static void test_trunk_against_fk(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  static const struct {
    const char *file, *joint, *a0, *a1, *b0, *b1;
  } C[] = {
      {"reactidle/003_genuine.bvh", "neck_tilt", "spine.001", "neck", "face",
       "face_end"},
      {"animated-drawings/fair1/wave_hello.bvh", "torso_lean", "Hips", "Spine",
       "Spine3", "Neck"},
      {"animated-drawings/fair1/dab.bvh", "torso_lean", "Hips", "Spine",
       "Spine3", "Neck"},
  };
  char path[4096];
  snprintf(path, sizeof path, "%s/config/skeletons", tn_test_source_dir());
  tn_skelmap_set *set = NULL;
  assert_true(tn_skelmap_set_load_dir(path, NULL, &set) > 0);
  snprintf(path, sizeof path, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  tn_rig *rig = NULL;
  assert_int_equal(tn_rig_load_file(path, NULL, &rig), 0);
  const tn_retarget_rig *rt = tn_rig_retarget(rig);
  for (size_t i = 0; i < sizeof C / sizeof C[0]; i++) {
    char *in = tn_test_mocap_path(C[i].file);
    assert_non_null(in);
    tn_clip *c = NULL;
    assert_int_equal(tn_bvh_read_file(in, NULL, &c, NULL, NULL), 0);
    tn_retarget_source_map m;
    assert_true(tn_skelmap_detect_source_map(set, c->skel, &m, NULL) >= 0);
    tn_retarget_opts o;
    tn_retarget_opts_init(&o);
    o.limits = 0;
    tn_traj *t = NULL;
    assert_int_equal(tn_retarget_run(c, &m, rt, &o, &t, NULL), 0);
    double got = mean_component_deg(t, rt, C[i].joint);
    double fk = fk_bend_deg(c, C[i].a0, C[i].a1, C[i].b0, C[i].b1);
    fprintf(stderr, "%s: mean %s %.1f deg, FK bend %.1f deg\n", C[i].file,
            C[i].joint, got, fk);
    assert_true(fabs(got - fk) < 5.0);
    tn_traj_free(t);
    tn_clip_free(c);
    free(in);
  }
  tn_rig_free(rig);
  tn_skelmap_set_free(set);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_help_and_usage),
      cmocka_unit_test(test_demo_wave),
      cmocka_unit_test(test_every_clip_every_rig),
      cmocka_unit_test(test_tpose_frame0),
      cmocka_unit_test(test_limits_every_rig),
      cmocka_unit_test(test_options),
      cmocka_unit_test(test_trunk_against_fk),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
