/* BVH reader and writer: every shared file loads with the counts SOURCES.md
 * gives; values read back against the file text (parsed here with sscanf);
 * a small hand-made file whose FK positions are worked out by hand; write ->
 * read round trips of every shared file, in their own and in other rotation
 * orders, with identical FK; the add/replace position conventions; the unit
 * guess; the decimal parser against strtod; a table of malformed files with
 * the line and column of each error; allocation failures; hostile sizes;
 * bounded reading (devices refused, size caps on files, FIFOs and pipes),
 * the Frame Time bound, and other formats (C3D, ASF, AMC) named as such. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/bvh.h"
#include "motion/fk.h"

#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

static void assert_near(double a, double b, double eps) {
  if (!(fabs(a - b) <= eps)) {
    fprintf(stderr, "%.17g != %.17g (eps %g)\n", a, b, eps);
    fail();
  }
}

static void assert_vec_near(tn_vec3 a, tn_vec3 b, double eps) {
  if (!(tn_v3_len(tn_v3_sub(a, b)) <= eps)) {
    fprintf(stderr, "(%.12g %.12g %.12g) != (%.12g %.12g %.12g)\n", a.x, a.y,
            a.z, b.x, b.y, b.z);
    fail();
  }
}

/* Rotation angle between unit quaternions, from the chord (acos of the dot
 * product loses half the digits near 0): |a - b| = 2 sin(angle / 4). */
static double quat_dist(tn_quat a, tn_quat b) {
  double d1 = sqrt(tn_q_dot(tn_q(a.w - b.w, a.x - b.x, a.y - b.y, a.z - b.z),
                            tn_q(a.w - b.w, a.x - b.x, a.y - b.y, a.z - b.z)));
  double d2 = sqrt(tn_q_dot(tn_q(a.w + b.w, a.x + b.x, a.y + b.y, a.z + b.z),
                            tn_q(a.w + b.w, a.x + b.x, a.y + b.y, a.z + b.z)));
  return 4 * asin(fmin(1.0, fmin(d1, d2) / 2));
}

static const char *diag_text(const tn_diag *d) {
  static char buf[1024];
  buf[0] = 0;
  if (d->n > 0)
    tn_diag_format(&d->msgs[0], buf, sizeof buf);
  return buf;
}

static tn_clip *read_text(const char *text, const tn_bvh_read_opts *o,
                          tn_bvh_info *info, tn_diag *d) {
  tn_clip *c = NULL;
  int err = tn_bvh_read_mem(text, strlen(text), "t.bvh", o, &c, info, d);
  if (err) {
    fprintf(stderr, "read failed: %s: %s\n", tn_err_name(err), diag_text(d));
    fail();
  }
  return c;
}

static tn_clip *read_shared(const char *rel, const tn_bvh_read_opts *o,
                            tn_bvh_info *info, tn_diag *d) {
  char *p = tn_test_mocap_path(rel);
  if (!p) {
    fprintf(stderr, "missing %s\n", rel);
    fail();
  }
  tn_clip *c = NULL;
  int err = tn_bvh_read_file(p, o, &c, info, d);
  if (err) {
    fprintf(stderr, "%s: %s: %s\n", rel, tn_err_name(err), diag_text(d));
    fail();
  }
  free(p);
  return c;
}

/* All frames' world positions (metres). */
static tn_vec3 *fk_all(const tn_clip *c) {
  size_t n = (size_t)c->n_frames * (size_t)c->skel->n_joints;
  tn_vec3 *w = malloc((n ? n : 1) * sizeof *w);
  assert_non_null(w);
  assert_int_equal(tn_fk_frames(c, 0, c->n_frames, NULL, w), 0);
  return w;
}

/* Write c to memory and read it back (unit forced to the written one, so the
 * round trip tests the data, not the guess; the guess is checked apart). */
static tn_clip *round_trip(const tn_clip *c, const tn_bvh_write_opts *wo,
                           char **text_out) {
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  assert_non_null(f);
  assert_int_equal(tn_bvh_write(c, wo, f), 0);
  fclose(f);
  tn_bvh_read_opts ro;
  tn_bvh_read_opts_init(&ro);
  ro.unit_m = wo && wo->unit_m > 0 ? wo->unit_m : c->skel->unit_m;
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *r = NULL;
  int err = tn_bvh_read_mem(buf, len, "rt.bvh", &ro, &r, NULL, &d);
  if (err) {
    fprintf(stderr, "re-read failed: %s\n", diag_text(&d));
    fail();
  }
  assert_int_equal(d.n_warnings, 0);
  tn_diag_free(&d);
  if (text_out)
    *text_out = buf;
  else
    free(buf);
  return r;
}

/* Largest FK position difference over all frames and joints, relative to the
 * skeleton height. Joint indices may differ if the writer reordered a
 * non-depth-first skeleton, so joints are matched by name. */
static double fk_diff(const tn_clip *a, const tn_clip *b) {
  assert_int_equal(a->n_frames, b->n_frames);
  assert_int_equal(a->skel->n_joints, b->skel->n_joints);
  int nj = a->skel->n_joints;
  int *map = malloc(sizeof *map * (size_t)nj);
  for (int j = 0; j < nj; j++) {
    map[j] = tn_skeleton_find(b->skel, a->skel->joints[j].name);
    assert_true(map[j] >= 0);
  }
  tn_vec3 *wa = fk_all(a), *wb = fk_all(b);
  double worst = 0;
  for (int f = 0; f < a->n_frames; f++)
    for (int j = 0; j < nj; j++) {
      double e = tn_v3_len(
          tn_v3_sub(wa[(size_t)f * nj + j], wb[(size_t)f * nj + map[j]]));
      if (e > worst)
        worst = e;
    }
  free(wa);
  free(wb);
  free(map);
  double h = tn_skeleton_height(a->skel);
  return worst / (h > 0 ? h : 1);
}

/* ---- every shared file --------------------------------------------------- */

typedef struct shared_file {
  const char *rel;
  int joints, end_sites, channels, frames;
  double frame_time;
  const char *root;
  tn_euler_order root_order;
  tn_bvh_root_mode root_mode;
  double unit_m;
} shared_file;

#define CMU_UNIT (0.0254 / 0.45)
/* From SOURCES.md's table (joints = ROOT + JOINT entries). Units: CMU cgspeed
 * files in 1/0.45 inch, DAZ/Rokoko/Boxing centimetres, ReActIdle metres; the
 * fair1 skeleton is ~46 units tall, which only inches make human-sized. */
static const shared_file shared[] = {
    {"animated-drawings/cmu1/jumping_jacks.bvh", 31, 7, 96, 125, 0.03333,
     "Hips", TN_EULER_ZYX, TN_BVH_ROOT_ADD, CMU_UNIT},
    {"animated-drawings/fair1/dab.bvh", 27, 7, 84, 339, 0.0333333, "Hips",
     TN_EULER_XYZ, TN_BVH_ROOT_ADD, 0.0254},
    {"animated-drawings/fair1/jumping.bvh", 27, 7, 84, 654, 0.008342, "Hips",
     TN_EULER_XYZ, TN_BVH_ROOT_ADD, 0.0254},
    {"animated-drawings/fair1/wave_hello.bvh", 27, 7, 84, 839, 0.008342, "Hips",
     TN_EULER_XYZ, TN_BVH_ROOT_ADD, 0.0254},
    {"animated-drawings/fair1/zombie.bvh", 27, 7, 84, 779, 0.0333333, "Hips",
     TN_EULER_XYZ, TN_BVH_ROOT_ADD, 0.0254},
    {"animated-drawings/rokoko/jesse_dance.bvh", 60, 13, 183, 1007, 0.01,
     "Hips", TN_EULER_YXZ, TN_BVH_ROOT_REPLACE, 0.01},
    {"assimp/01_01.bvh", 31, 7, 96, 2752, 0.0083333, "Hips", TN_EULER_ZYX,
     TN_BVH_ROOT_ADD, CMU_UNIT},
    {"assimp/Boxing_Toes.bvh", 21, 5, 66, 3069, 0.01, "Hips", TN_EULER_ZXY,
     TN_BVH_ROOT_ADD, 0.01},
    {"bvh11/131_01.bvh", 31, 7, 96, 994, 0.0083333, "Hips", TN_EULER_ZYX,
     TN_BVH_ROOT_ADD, CMU_UNIT},
    {"bvh11/131_03.bvh", 31, 7, 96, 1102, 0.0083333, "Hips", TN_EULER_ZYX,
     TN_BVH_ROOT_ADD, CMU_UNIT},
    {"creativeinquiry/05_20-daz.bvh", 43, 14, 132, 1096, 0.00833333, "hip",
     TN_EULER_ZYX, TN_BVH_ROOT_ADD, 0.01},
    {"creativeinquiry/05_20-mb.bvh", 31, 7, 96, 1096, 0.0083333, "Hips",
     TN_EULER_ZYX, TN_BVH_ROOT_ADD, CMU_UNIT},
    {"creativeinquiry/94_01.bvh", 31, 7, 96, 3602, 0.0083333, "Hips",
     TN_EULER_ZYX, TN_BVH_ROOT_ADD, CMU_UNIT},
    {"creativeinquiry/pirouette.bvh", 43, 14, 132, 592, 0.00833333, "hip",
     TN_EULER_ZYX, TN_BVH_ROOT_ADD, 0.01},
    {"reactidle/003_genuine.bvh", 19, 7, 111, 918, 0.041667, "pelvis",
     TN_EULER_XYZ, TN_BVH_ROOT_ADD, 1.0},
};
#define N_SHARED ((int)(sizeof shared / sizeof shared[0]))

static void test_shared_files_load(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  /* The table must cover the folder: a new file gets a row. */
  int n;
  char **list = tn_test_list_files(".bvh", &n);
  assert_int_equal(n, N_SHARED);
  for (int i = 0; i < n; i++) {
    int found = 0;
    for (int k = 0; k < N_SHARED; k++) {
      size_t a = strlen(list[i]), b = strlen(shared[k].rel);
      found |= a > b && strcmp(list[i] + a - b, shared[k].rel) == 0;
    }
    if (!found)
      fprintf(stderr, "%s is not in the table\n", list[i]);
    assert_true(found);
  }
  tn_test_free_list(list);

  for (int k = 0; k < N_SHARED; k++) {
    const shared_file *e = &shared[k];
    tn_diag d;
    tn_diag_init(&d);
    tn_bvh_info info;
    tn_clip *c = read_shared(e->rel, NULL, &info, &d);
    const tn_skeleton *s = c->skel;
    fprintf(stderr,
            "  %-42s %2d joints %2d end sites %3d channels %4d frames "
            "unit %.4g %s\n",
            e->rel, tn_skeleton_count_joints(s),
            s->n_joints - tn_skeleton_count_joints(s), s->n_channels,
            c->n_frames, info.unit_m,
            info.root_mode == TN_BVH_ROOT_ADD ? "add" : "replace");
    assert_int_equal(tn_skeleton_count_joints(s), e->joints);
    assert_int_equal(s->n_joints - tn_skeleton_count_joints(s), e->end_sites);
    assert_int_equal(s->n_channels, e->channels);
    assert_int_equal(c->n_frames, e->frames);
    assert_int_equal(info.frames_declared, e->frames);
    assert_near(c->frame_time_s, e->frame_time, 1e-15);
    assert_string_equal(s->joints[0].name, e->root);
    assert_int_equal(s->joints[0].parent, -1);
    assert_true(s->joints[0].has_pos && s->joints[0].has_rot);
    assert_int_equal(s->joints[0].rot_order, e->root_order);
    assert_int_equal(info.root_mode, e->root_mode);
    assert_true(info.root_mode_detected);
    assert_true(info.unit_guessed);
    assert_near(info.unit_m, e->unit_m, 1e-15);
    assert_near(s->unit_m, e->unit_m, 1e-15);
    /* Adult skeletons: 1-1.8 m joint to joint in metres after the guess. */
    double h = tn_skeleton_height(s);
    assert_true(h > 1.0 && h < 1.8);
    /* End Sites are leaves named after their parent; the channel layout
     * adds up. */
    int ch = 0;
    for (int j = 0; j < s->n_joints; j++) {
      const tn_joint *jt = &s->joints[j];
      assert_true(jt->parent < j);
      assert_int_equal(jt->first_channel, ch);
      ch += jt->n_channels;
      if (jt->end_site) {
        assert_int_equal(jt->n_channels, 0);
        assert_non_null(strstr(jt->name, "_end"));
        assert_int_equal(strncmp(jt->name, s->joints[jt->parent].name,
                                 strlen(s->joints[jt->parent].name)),
                         0);
      }
      for (int f = 0; f < c->n_frames; f += 97) {
        tn_quat q = tn_clip_rot(c, f)[j];
        assert_near(tn_q_dot(q, q), 1, 1e-12);
      }
    }
    assert_int_equal(ch, s->n_channels);
    if (strstr(e->rel, "Boxing_Toes")) {
      assert_int_equal(d.n_warnings, 1);
      assert_int_equal(info.frame_lines, 3070);
    } else {
      assert_int_equal(d.n, 0);
      assert_int_equal(info.frame_lines, e->frames);
    }
    tn_diag_free(&d);
    tn_clip_free(c);
  }
}

/* Mixed orders and mixed channel counts, as SOURCES.md lists them. */
static void test_shared_quirks(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  tn_clip *c = read_shared("bvh11/131_01.bvh", NULL, NULL, NULL);
  int zyx = 0, zxy = 0;
  for (int j = 0; j < c->skel->n_joints; j++) {
    const tn_joint *jt = &c->skel->joints[j];
    if (!jt->has_rot)
      continue;
    zyx += jt->rot_order == TN_EULER_ZYX;
    zxy += jt->rot_order == TN_EULER_ZXY;
  }
  assert_int_equal(zyx, 19); /* the root and 18 joints */
  assert_int_equal(zxy, 12);
  tn_clip_free(c);

  c = read_shared("reactidle/003_genuine.bvh", NULL, NULL, NULL);
  int six = 0;
  for (int j = 0; j < c->skel->n_joints; j++)
    six += c->skel->joints[j].n_channels == 6;
  assert_int_equal(six, 18);
  tn_clip_free(c);
}

/* Frame 100 of 01_01, every joint, against the file text read with sscanf
 * and Euler angles turned into quaternions by the math module. */
static void test_values_01_01(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  char *path = tn_test_mocap_path("assimp/01_01.bvh");
  size_t len;
  char *text = tn_test_read_file(path, &len);
  assert_non_null(text);
  tn_clip *c = read_shared("assimp/01_01.bvh", NULL, NULL, NULL);
  const tn_skeleton *s = c->skel;
  char *line = strstr(text, "Frame Time:");
  assert_non_null(line);
  line = strchr(line, '\n') + 1;
  for (int i = 0; i < 100; i++)
    line = strchr(line, '\n') + 1;
  double v[96];
  const char *p = line;
  for (int k = 0; k < 96; k++) {
    int used = 0;
    assert_int_equal(sscanf(p, "%lf%n", &v[k], &used), 1);
    p += used;
  }
  assert_true(*p == '\n' || *p == '\r' || *p == ' ');
  /* The root: OFFSET + channels (add convention), metres. */
  tn_vec3 want = tn_v3_add(s->joints[0].offset,
                           tn_v3_scale(tn_v3(v[0], v[1], v[2]), CMU_UNIT));
  assert_vec_near(tn_clip_pos(c, 100)[0], want, 1e-15);
  for (int j = 0; j < s->n_joints; j++) {
    const tn_joint *jt = &s->joints[j];
    if (!jt->has_rot) {
      assert_true(quat_dist(tn_clip_rot(c, 100)[j], tn_q_identity()) == 0);
      continue;
    }
    double a[3];
    int n = 0;
    for (int k = 0; k < jt->n_channels; k++)
      if (jt->channels[k] >= TN_CH_XROT)
        a[n++] = v[jt->first_channel + k] * TN_DEG;
    tn_quat q = tn_quat_from_euler(a, jt->rot_order);
    assert_true(quat_dist(tn_clip_rot(c, 100)[j], q) < 1e-13);
  }
  /* Frame 0 is cgspeed's T-pose frame: integer angles, e.g. LeftUpLeg. */
  tn_clip_free(c);
  free(text);
  free(path);
}

/* ---- a small file worked out by hand ------------------------------------- */

static const char small_bvh[] =
    "HIERARCHY\n"
    "ROOT Hips\n"
    "{\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
    "Yrotation\n"
    "  JOINT Chest\n"
    "  {\n"
    "    OFFSET 0 10 0\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 5 0\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 2\n"
    "Frame Time: 0.04\n"
    "1 2 3 0 0 0 0 0 0\n"
    "4 5 6 90 0 0 0 90 0\n";

static void test_small_by_hand(void **state) {
  (void)state;
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.unit_m = 1;
  tn_diag d;
  tn_diag_init(&d);
  tn_bvh_info info;
  tn_clip *c = read_text(small_bvh, &o, &info, &d);
  assert_int_equal(d.n, 0);
  assert_int_equal(c->skel->n_joints, 3);
  assert_string_equal(c->skel->joints[2].name, "Chest_end");
  assert_true(c->skel->joints[2].end_site);
  assert_int_equal(c->skel->n_channels, 9);
  assert_near(c->frame_time_s, 0.04, 0);
  assert_false(info.unit_guessed);
  tn_vec3 w[6];
  assert_int_equal(tn_fk_frames(c, 0, 2, NULL, w), 0);
  /* Frame 0: no rotation, root at (1,2,3). */
  assert_vec_near(w[0], tn_v3(1, 2, 3), 1e-12);
  assert_vec_near(w[1], tn_v3(1, 12, 3), 1e-12);
  assert_vec_near(w[2], tn_v3(1, 17, 3), 1e-12);
  /* Frame 1: root Rz(90) takes +Y to -X, so the chest is 10 along -X from
   * (4,5,6). The chest's Rx(90) takes the end's +Y offset to +Z, and Rz(90)
   * leaves +Z alone: the end is 5 above the chest in Z. */
  assert_vec_near(w[3], tn_v3(4, 5, 6), 1e-12);
  assert_vec_near(w[4], tn_v3(-6, 5, 6), 1e-12);
  assert_vec_near(w[5], tn_v3(-6, 5, 11), 1e-12);
  tn_clip_free(c);

  /* The same skeleton with the unit guessed: 15 units tall, which 1/0.45
   * inch makes 0.85 m (inch: 0.38 m, cm: 0.15 m). */
  c = read_text(small_bvh, NULL, &info, &d);
  assert_true(info.unit_guessed);
  assert_near(info.unit_m, CMU_UNIT, 1e-15);
  assert_vec_near(tn_clip_pos(c, 1)[0], tn_v3_scale(tn_v3(4, 5, 6), CMU_UNIT),
                  1e-15);
  assert_vec_near(c->skel->joints[1].offset, tn_v3(0, 10 * CMU_UNIT, 0), 1e-15);
  tn_clip_free(c);
  tn_diag_free(&d);
}

/* Layout quirks of real exporters: CRLF, tabs, leading spaces, trailing
 * blanks, "{" on the name line, names with spaces, glued "Frames:2", a BOM,
 * lower-case keywords, blank lines between frames, no final newline. */
static void test_layout_quirks(void **state) {
  (void)state;
  static const char quirky[] =
      "\xef\xbb\xbfhierarchy\r\n"
      "ROOT Hips {\r\n"
      "\tOFFSET\t0.0\t+0\t-0 \r\n"
      "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
      "Yrotation   \r\n"
      "    JOINT Left Upper Chest\r\n"
      "    {\r\n"
      "        offset 0 1.0e1 0\r\n"
      "        CHANNELS 3 zrotation xrotation yrotation\r\n"
      "        End Site\r\n"
      "        {OFFSET 0 5 0\r\n"
      "        }\r\n"
      "    }\r\n"
      "}\r\n"
      "MOTION\r\n"
      "Frames:2\r\n"
      "Frame Time:\t.04\r\n"
      " 1    2    3 0 0 0 0 0 0 \r\n"
      "\r\n"
      "\t4e0 5.000 +6 450 -0 0 -720 90 0.0E+0";
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.unit_m = 1;
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = read_text(quirky, &o, NULL, &d);
  assert_int_equal(d.n, 0);
  assert_string_equal(c->skel->joints[1].name, "Left Upper Chest");
  tn_vec3 w[6];
  assert_int_equal(tn_fk_frames(c, 0, 2, NULL, w), 0);
  assert_vec_near(w[2], tn_v3(1, 17, 3), 1e-12);
  /* 450 deg = 90 deg and -720 deg = 0: the same pose as small_bvh. */
  assert_vec_near(w[4], tn_v3(-6, 5, 6), 1e-12);
  assert_vec_near(w[5], tn_v3(-6, 5, 11), 1e-12);
  tn_clip_free(c);
  tn_diag_free(&d);
}

/* Several End Sites under one joint get distinct names, also when a joint
 * already holds the first choice. */
static void test_end_site_names(void **state) {
  (void)state;
  static const char text[] = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\n"
                             "CHANNELS 3 Xrotation Yrotation Zrotation\n"
                             "JOINT Hips_end2\n{\nOFFSET 0 1 0\n}\n"
                             "End Site\n{\nOFFSET 0 2 0\n}\n"
                             "End Site\n{\nOFFSET 0 3 0\n}\n"
                             "}\nMOTION\nFrames: 1\nFrame Time: 1\n0 0 0\n";
  tn_clip *c = read_text(text, NULL, NULL, NULL);
  assert_int_equal(c->skel->n_joints, 4);
  assert_string_equal(c->skel->joints[1].name, "Hips_end2");
  assert_string_equal(c->skel->joints[2].name, "Hips_end");
  assert_string_equal(c->skel->joints[3].name, "Hips_end3");
  assert_true(c->skel->joints[3].end_site);
  tn_clip *r = round_trip(c, NULL, NULL);
  assert_string_equal(r->skel->joints[3].name, "Hips_end3");
  assert_true(fk_diff(c, r) == 0);
  tn_clip_free(r);
  tn_clip_free(c);
}

/* ---- the position-channel conventions ------------------------------------ */

static void test_root_modes(void **state) {
  (void)state;
  /* Hand-made: OFFSET (0,90,0); channels near 90 replace, near 0 add. */
  static const char rep[] = "HIERARCHY\nROOT r\n{\nOFFSET 0 90 0\n"
                            "CHANNELS 3 Xposition Yposition Zposition\n"
                            "End Site\n{\nOFFSET 0 10 0\n}\n}\nMOTION\n"
                            "Frames: 2\nFrame Time: 0.1\n"
                            "5 88 0\n100 92 1\n";
  static const char add[] = "HIERARCHY\nROOT r\n{\nOFFSET 0 90 0\n"
                            "CHANNELS 3 Xposition Yposition Zposition\n"
                            "End Site\n{\nOFFSET 0 10 0\n}\n}\nMOTION\n"
                            "Frames: 2\nFrame Time: 0.1\n"
                            "5 -2 0\n100 3 1\n";
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.unit_m = 1;
  tn_bvh_info info;
  tn_clip *c = read_text(rep, &o, &info, NULL);
  assert_int_equal(info.root_mode, TN_BVH_ROOT_REPLACE);
  assert_true(info.root_mode_detected);
  assert_vec_near(tn_clip_pos(c, 1)[0], tn_v3(100, 92, 1), 0);
  tn_clip_free(c);
  /* Walking 100 units along X, perpendicular to the offset, must not turn
   * an add-style file into a replace one. */
  c = read_text(add, &o, &info, NULL);
  assert_int_equal(info.root_mode, TN_BVH_ROOT_ADD);
  assert_vec_near(tn_clip_pos(c, 1)[0], tn_v3(100, 93, 1), 0);
  tn_clip_free(c);
  o.root_mode = TN_BVH_ROOT_ADD;
  c = read_text(rep, &o, &info, NULL);
  assert_int_equal(info.root_mode, TN_BVH_ROOT_ADD);
  assert_false(info.root_mode_detected);
  assert_vec_near(tn_clip_pos(c, 1)[0], tn_v3(100, 182, 1), 0);
  assert_int_equal(c->skel->joints[0].pos_mode, TN_POS_ADD);
  tn_clip_free(c);
  o.root_mode = TN_BVH_ROOT_REPLACE;
  c = read_text(add, &o, &info, NULL);
  assert_int_equal(info.root_mode, TN_BVH_ROOT_REPLACE);
  assert_vec_near(tn_clip_pos(c, 0)[0], tn_v3(5, -2, 0), 0);
  tn_clip_free(c);
}

static void test_root_modes_shared(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  /* jesse_dance: OFFSET (0,94,0), first frame Y channel 87.7332: absolute. */
  tn_bvh_info info;
  tn_clip *c = read_shared("animated-drawings/rokoko/jesse_dance.bvh", NULL,
                           &info, NULL);
  assert_int_equal(info.root_mode, TN_BVH_ROOT_REPLACE);
  assert_vec_near(tn_clip_pos(c, 0)[0], tn_v3(-0.062023, 0.877332, -1.616986),
                  1e-15);
  tn_clip_free(c);
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.root_mode = TN_BVH_ROOT_ADD;
  c = read_shared("animated-drawings/rokoko/jesse_dance.bvh", &o, &info, NULL);
  assert_vec_near(tn_clip_pos(c, 0)[0],
                  tn_v3(-0.062023, 0.94 + 0.877332, -1.616986), 1e-15);
  tn_clip_free(c);
  /* ReActIdle: the root adds (OFFSET y 0.727, channels ~0.01), the
   * non-root joints' channels repeat their OFFSETs (replace). */
  c = read_shared("reactidle/003_genuine.bvh", NULL, &info, NULL);
  assert_int_equal(info.root_mode, TN_BVH_ROOT_ADD);
  assert_near(info.unit_m, 1.0, 0);
  assert_vec_near(tn_clip_pos(c, 0)[0],
                  tn_v3(0.006299, 0.727022 + 0.003206, 0.007599), 1e-15);
  int neck = tn_skeleton_find(c->skel, "neck");
  assert_true(neck > 0);
  assert_int_equal(c->skel->joints[neck].pos_mode, TN_POS_REPLACE);
  assert_vec_near(tn_clip_pos(c, 0)[neck], tn_v3(0, 0.205797, -0.025269),
                  1e-15);
  tn_clip_free(c);
}

/* ---- FK invariants and cross-file checks --------------------------------- */

static void test_bone_lengths_constant(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  for (int k = 0; k < N_SHARED; k++) {
    tn_clip *c = read_shared(shared[k].rel, NULL, NULL, NULL);
    const tn_skeleton *s = c->skel;
    int nj = s->n_joints;
    tn_vec3 *w = fk_all(c);
    double h = tn_skeleton_height(s), worst = 0;
    for (int f = 0; f < c->n_frames; f++)
      for (int j = 1; j < nj; j++) {
        if (s->joints[j].has_pos)
          continue;
        double len = tn_v3_len(tn_v3_sub(
            w[(size_t)f * nj + j], w[(size_t)f * nj + s->joints[j].parent]));
        double e = fabs(len - tn_v3_len(s->joints[j].offset));
        if (e > worst)
          worst = e;
      }
    assert_true(worst <= 1e-12 * h);
    free(w);
    tn_clip_free(c);
  }
}

static void test_05_20_pair(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  tn_clip *mb = read_shared("creativeinquiry/05_20-mb.bvh", NULL, NULL, NULL);
  tn_clip *daz = read_shared("creativeinquiry/05_20-daz.bvh", NULL, NULL, NULL);
  assert_int_equal(mb->n_frames, daz->n_frames);
  double worst = 0;
  for (int f = 0; f < mb->n_frames; f++) {
    double e = quat_dist(tn_clip_rot(mb, f)[0], tn_clip_rot(daz, f)[0]);
    if (e > worst)
      worst = e;
  }
  assert_true(worst < 1e-9);
  /* Not trivially equal: the root does turn during the clip. */
  assert_true(quat_dist(tn_clip_rot(mb, 0)[0], tn_clip_rot(mb, 600)[0]) > 0.1);
  tn_clip_free(mb);
  tn_clip_free(daz);
}

/* ---- the writer ---------------------------------------------------------- */

static void test_round_trip_all(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  for (int k = 0; k < N_SHARED; k++) {
    tn_clip *c = read_shared(shared[k].rel, NULL, NULL, NULL);
    char *text;
    tn_clip *r = round_trip(c, NULL, &text);
    double e = fk_diff(c, r);
    fprintf(stderr, "  %-42s round trip: max FK error %.2g x height\n",
            shared[k].rel, e);
    assert_true(e <= 1e-6);
    /* Same channel layout, orders and conventions. */
    for (int j = 0; j < c->skel->n_joints; j++) {
      const tn_joint *a = &c->skel->joints[j], *b = &r->skel->joints[j];
      assert_string_equal(a->name, b->name);
      assert_int_equal(a->has_rot, b->has_rot);
      assert_int_equal(a->has_pos, b->has_pos);
      if (a->has_rot)
        assert_int_equal(a->rot_order, b->rot_order);
      if (a->has_pos)
        assert_int_equal(a->pos_mode, b->pos_mode);
    }
    /* The written text is guessed as the same unit. */
    tn_clip *g = NULL;
    tn_bvh_info info;
    assert_int_equal(
        tn_bvh_read_mem(text, strlen(text), "rt", NULL, &g, &info, NULL), 0);
    assert_near(info.unit_m, c->skel->unit_m, 0);
    tn_clip_free(g);
    free(text);
    tn_clip_free(r);
    tn_clip_free(c);
  }
}

/* Written in its own orders, a file's angles come back wherever the source
 * is continuous: frames after the first are unwrapped against their
 * predecessor, so each channel differs from the source by one constant
 * multiple of 360 degrees. Where the source itself jumps to the other Euler
 * branch near gimbal lock (131_03 frame 243: the middle angle goes from -81
 * to +84 degrees), the writer stays on the closer branch, so its step from
 * frame to frame is never larger than the source's. */
static double *values_after_header(const char *text, int frames, int nch) {
  const char *p = strchr(strstr(text, "Frame Time:"), '\n') + 1;
  double *v = malloc(sizeof *v * (size_t)frames * (size_t)nch);
  for (int i = 0; i < frames * nch; i++) {
    int used;
    assert_int_equal(sscanf(p, "%lf%n", &v[i], &used), 1);
    p += used;
  }
  return v;
}

static void test_write_reproduces_angles(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  tn_clip *c = read_shared("bvh11/131_03.bvh", NULL, NULL, NULL);
  char *text;
  tn_clip *r = round_trip(c, NULL, &text);
  char *path = tn_test_mocap_path("bvh11/131_03.bvh");
  char *orig = tn_test_read_file(path, NULL);
  int nf = c->n_frames, nch = c->skel->n_channels;
  double *src = values_after_header(orig, nf, nch);
  double *out = values_after_header(text, nf, nch);
  long same = 0, total = 0;
  for (int j = 0; j < c->skel->n_joints; j++) {
    const tn_joint *jt = &c->skel->joints[j];
    if (!jt->has_rot)
      continue;
    /* The writer puts positions first and keeps the order: same layout. */
    int k0 = jt->first_channel + (jt->has_pos ? 3 : 0);
    double turns[3];
    for (int i = 0; i < 3; i++)
      turns[i] = round((src[k0 + i] - out[k0 + i]) / 360) * 360;
    for (int f = 0; f < nf; f++) {
      const double *s = &src[(size_t)f * nch + k0],
                   *o = &out[(size_t)f * nch + k0];
      int eq = 1;
      for (int i = 0; i < 3; i++)
        eq &= fabs(s[i] - o[i] - turns[i]) < 1e-5;
      same += eq;
      total++;
      if (f == 0)
        continue;
      double ds = 0, dw = 0;
      for (int i = 0; i < 3; i++) {
        ds += (s[i] - s[i - nch]) * (s[i] - s[i - nch]);
        dw += (o[i] - o[i - nch]) * (o[i] - o[i - nch]);
      }
      assert_true(dw <= ds + 1e-6);
    }
  }
  fprintf(stderr,
          "  131_03 rewritten: %ld of %ld rotation triples as in the "
          "source\n",
          same, total);
  assert_true(same >= total * 95 / 100);
  free(src);
  free(out);
  free(orig);
  free(path);
  free(text);
  tn_clip_free(r);
  tn_clip_free(c);
}

static void test_reorder_keeps_fk(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  static const char *const files[] = {
      "bvh11/131_01.bvh", "animated-drawings/rokoko/jesse_dance.bvh",
      "reactidle/003_genuine.bvh", "creativeinquiry/pirouette.bvh"};
  for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
    tn_clip *c = read_shared(files[i], NULL, NULL, NULL);
    double worst = 0;
    for (int order = 0; order < TN_EULER_ORDER_COUNT; order++) {
      tn_bvh_write_opts wo;
      tn_bvh_write_opts_init(&wo);
      wo.order = order;
      tn_clip *r = round_trip(c, &wo, NULL);
      for (int j = 0; j < r->skel->n_joints; j++)
        if (r->skel->joints[j].has_rot)
          assert_int_equal(r->skel->joints[j].rot_order, order);
      double e = fk_diff(c, r);
      if (e > worst)
        worst = e;
      assert_true(e <= 1e-6);
      tn_clip_free(r);
    }
    fprintf(stderr, "  %-42s all six orders: max FK error %.2g x height\n",
            files[i], worst);
    tn_clip_free(c);
  }
}

static void test_write_units_and_precision(void **state) {
  (void)state;
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.unit_m = 0.01;
  tn_clip *c = read_text(small_bvh, &o, NULL, NULL);
  /* Written in metres: the chest OFFSET becomes 0.1. */
  tn_bvh_write_opts wo;
  tn_bvh_write_opts_init(&wo);
  wo.unit_m = 1;
  char *text;
  tn_clip *r = round_trip(c, &wo, &text);
  assert_non_null(strstr(text, "OFFSET 0 0.1 0\n"));
  assert_non_null(strstr(text, "Frame Time: 0.04\n"));
  assert_non_null(strstr(text, "\n0.04 0.05 0.06 90 0 0 0 90 0\n"));
  assert_true(fk_diff(c, r) < 1e-15);
  free(text);
  tn_clip_free(r);
  /* Three significant digits. */
  wo.unit_m = 0;
  wo.precision = 3;
  c->skel->joints[1].offset.y = 0.123456;
  r = round_trip(c, &wo, &text);
  assert_non_null(strstr(text, "OFFSET 0 12.3 0\n"));
  free(text);
  tn_clip_free(r);
  tn_clip_free(c);
}

/* An edited clip may move a joint that had no position channels, or rotate
 * one that had none: the writer adds the channels it needs. */
static void test_write_adds_channels(void **state) {
  (void)state;
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.unit_m = 1;
  tn_clip *c = read_text(small_bvh, &o, NULL, NULL);
  tn_clip_pos(c, 1)[1] = tn_v3(1, 9, 0);
  tn_clip *r = round_trip(c, NULL, NULL);
  assert_true(r->skel->joints[1].has_pos);
  assert_true(fk_diff(c, r) < 1e-15);
  tn_clip_free(r);
  tn_clip_free(c);
}

/* Names BVH cannot carry are refused rather than written wrong. */
static void test_write_refuses_bad_names(void **state) {
  (void)state;
  static const char *const bad_names[] = {"",     " lead", "trail ", "a\nb",
                                          "x {y", "{x",    "a\x01"};
  tn_clip *c = read_text(small_bvh, NULL, NULL, NULL);
  FILE *f = fopen("/dev/null", "w");
  assert_non_null(f);
  for (size_t i = 0; i < sizeof bad_names / sizeof bad_names[0]; i++) {
    char *keep = c->skel->joints[1].name;
    c->skel->joints[1].name = (char *)bad_names[i];
    assert_int_equal(tn_bvh_write(c, NULL, f), TN_EINVAL);
    c->skel->joints[1].name = keep;
  }
  /* Spaces, tabs, dots, colons and braces not after a blank are fine. */
  char *keep = c->skel->joints[1].name;
  c->skel->joints[1].name = (char *)"mixamorig:Left Up\tLeg.001{x}";
  tn_clip *r = round_trip(c, NULL, NULL);
  assert_string_equal(r->skel->joints[1].name, "mixamorig:Left Up\tLeg.001{x}");
  tn_clip_free(r);
  c->skel->joints[1].name = keep;
  fclose(f);
  tn_clip_free(c);
}

/* ---- the number parser against strtod ------------------------------------ */

static void test_numbers_vs_strtod(void **state) {
  (void)state;
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 42);
  enum { N = 3000 };
  static char strs[N][64];
  size_t cap = (size_t)N * 66 + 512, len = 0;
  char *text = malloc(cap);
  len += (size_t)snprintf(text, cap,
                          "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 "
                          "Xposition Yposition Zposition\n}\nMOTION\n"
                          "Frames: %d\nFrame Time: 1\n",
                          N / 3);
  for (int i = 0; i < N; i++) {
    char *s = strs[i];
    int o = 0;
    uint64_t r = tn_test_rng_u64(&rng);
    if (r & 1)
      s[o++] = '-';
    else if (r & 2)
      s[o++] = '+';
    int nint = (int)((r >> 2) % 8), nfrac = (int)((r >> 5) % 14);
    if (i % 10 == 0) /* long mantissas, beyond 19 digits */
      nint = 12, nfrac = 14;
    if (nint == 0 && nfrac == 0)
      nint = 1;
    for (int k = 0; k < nint; k++)
      s[o++] = (char)('0' + tn_test_rng_u64(&rng) % 10);
    if (nfrac || (r >> 9) % 4 == 0)
      s[o++] = '.';
    for (int k = 0; k < nfrac; k++)
      s[o++] = (char)('0' + tn_test_rng_u64(&rng) % 10);
    if (i % 37 == 0) /* extreme exponents, into the subnormals; values
                        beyond 1e100 are rejected by design */
      o += snprintf(s + o, 12, "e%d", (int)((r >> 13) % 400) - 320);
    else if ((r >> 11) % 3 == 0)
      o += snprintf(s + o, 12, "%c%d", (r >> 40) & 1 ? 'e' : 'E',
                    (int)((r >> 13) % 80) - 40);
    s[o] = 0;
    static const char *const fixed[] = {
        ".0083333",
        "-5.48723e-09",
        "+.5",
        "5.",
        "-0",
        "0.0E+0",
        "0.000000000000000000000000000001234",
        "1e-320",
        "2.2250738585072014e-308",
        "123456789012345678901234567890",
        "9007199254740993",
        "0.1",
        "1e22",
        "1e23",
        "8.98846567431158e99",
        "-999999999999999999999.5e-3",
        "3.14159265358979323846264338327950288"};
    if (i < (int)(sizeof fixed / sizeof fixed[0]))
      snprintf(s, 64, "%s", fixed[i]);
    len += (size_t)snprintf(text + len, cap - len, "%s%s", s,
                            i % 3 == 2 ? "\n" : " ");
  }
  tn_bvh_read_opts ro;
  tn_bvh_read_opts_init(&ro);
  ro.unit_m = 1;
  ro.root_mode = TN_BVH_ROOT_ADD;
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = read_text(text, &ro, NULL, &d);
  int exact = 0;
  double worst = 0;
  for (int i = 0; i < N; i++) {
    tn_vec3 p = tn_clip_pos(c, i / 3)[0];
    double got = i % 3 == 0 ? p.x : i % 3 == 1 ? p.y : p.z;
    double want = strtod(strs[i], NULL);
    if (got == want) {
      exact++;
      continue;
    }
    double rel = fabs(got - want) / fmax(fabs(want), DBL_MIN);
    if (rel > worst)
      worst = rel;
    if (rel > 1e-15)
      fprintf(stderr, "%s: got %.17g want %.17g\n", strs[i], got, want);
  }
  fprintf(stderr,
          "  %d of %d numbers equal to strtod's, worst relative "
          "error %.2g\n",
          exact, N, worst);
  assert_true(worst <= 1e-15);
  assert_true(exact > N * 9 / 10);
  tn_clip_free(c);
  tn_diag_free(&d);
  free(text);
}

/* Rotation angles through a single Xrotation channel, against libm on the
 * angle reduced exactly in degrees (fmod is exact), over quadrant edges,
 * large and tiny angles. */
static void test_angles_vs_libm(void **state) {
  (void)state;
  static const double deg[] = {0,
                               90,
                               180,
                               270,
                               360,
                               -90,
                               -180,
                               45,
                               44.99999999,
                               45.00000001,
                               89.999999999,
                               135,
                               225,
                               315,
                               548,
                               -720,
                               573.2,
                               1e-10,
                               -3e-300,
                               1000000.123,
                               123456789.5,
                               -987654321.25,
                               2.5e9,
                               12345.678901234};
  int n = (int)(sizeof deg / sizeof deg[0]);
  char text[4096];
  int len = snprintf(text, sizeof text,
                     "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 "
                     "Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: "
                     "%d\nFrame Time: 1\n",
                     n);
  for (int i = 0; i < n; i++)
    len +=
        snprintf(text + len, sizeof text - (size_t)len, "%.17g 0 0\n", deg[i]);
  tn_clip *c = read_text(text, NULL, NULL, NULL);
  for (int i = 0; i < n; i++) {
    double h = fmod(deg[i] / 2, 360.0); /* deg/2 is exact */
    tn_quat want = tn_q(cos(h * TN_DEG), sin(h * TN_DEG), 0, 0);
    tn_quat got = tn_clip_rot(c, i)[0];
    double e = fmax(fabs(got.w - want.w), fabs(got.x - want.x));
    if (e > 1e-15)
      fprintf(stderr, "%.17g deg: (%.17g %.17g) want (%.17g %.17g)\n", deg[i],
              got.w, got.x, want.w, want.x);
    assert_true(e <= 1e-15);
    assert_true(got.y == 0 && got.z == 0);
  }
  tn_clip_free(c);
}

/* ---- malformed input ----------------------------------------------------- */

#define L1_5                                                                   \
  "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition "           \
  "Yposition Zposition Zrotation Xrotation Yrotation\n"
#define L6_9                                                                   \
  "  JOINT Chest\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation "           \
  "Xrotation Yrotation\n"
#define L10_13 "    End Site\n    {\n      OFFSET 0 5 0\n    }\n"
#define L14_15 "  }\n}\n"
#define HIER L1_5 L6_9 L10_13 L14_15
#define L16_18 "MOTION\nFrames: 2\nFrame Time: 0.04\n"
#define L19 "1 2 3 0 0 0 0 0 0\n"
#define L20 "4 5 6 90 0 0 0 90 0\n"

typedef struct bad_case {
  const char *name;
  const char *text;
  size_t len; /* 0 = strlen */
  int err, line, col;
  const char *msg; /* substring of the message */
} bad_case;

static const bad_case bad[] = {
    {"empty file", "", 0, TN_EPARSE, 1, 1,
     "unexpected end of file: expected 'HIERARCHY'"},
    {"only blanks", " \n\n  ", 0, TN_EPARSE, 3, 3, "expected 'HIERARCHY'"},
    {"binary junk",
     "\x7f"
     "ELF\x02\x01\x01",
     0, TN_EPARSE, 1, 1, "found '\\x7fELF\\x02\\x01\\x01'"},
    {"NUL bytes", "\0\0\0\0", 4, TN_EPARSE, 1, 1, "found '\\x00\\x00"},
    {"truncated after HIERARCHY", "HIERARCHY\n", 0, TN_EPARSE, 2, 1,
     "expected 'ROOT'"},
    {"ROOT without name", "HIERARCHY\nROOT\n{\n", 0, TN_EPARSE, 2, 5,
     "expected a joint name after 'ROOT'"},
    {"truncated after ROOT", "HIERARCHY\nROOT Hips\n", 0, TN_EPARSE, 3, 1,
     "expected '{'"},
    {"truncated after {", "HIERARCHY\nROOT Hips\n{\n", 0, TN_EPARSE, 4, 1,
     "unexpected end of file in HIERARCHY: expected '}' to close 'Hips'"},
    {"OFFSET short",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n  CHANNELS 3 "
     "Xrotation Yrotation Zrotation\n}\n",
     0, TN_EPARSE, 5, 3, "expected a number after 'OFFSET', found 'CHANNELS'"},
    {"OFFSET word", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 abc 0\n", 0, TN_EPARSE,
     4, 12, "found 'abc'"},
    {"OFFSET nan", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 nan 0\n", 0, TN_EPARSE,
     4, 12, "found 'nan'"},
    {"OFFSET -inf", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 -inf 0\n", 0,
     TN_EPARSE, 4, 12, "found '-inf'"},
    {"OFFSET overflow", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 1e999 0\n", 0,
     TN_EPARSE, 4, 12, "found '1e999'"},
    {"OFFSET bare exponent", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 1e 0\n", 0,
     TN_EPARSE, 4, 12, "found '1e'"},
    {"OFFSET two points", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 1.2.3 0\n", 0,
     TN_EPARSE, 4, 12, "found '1.2.3'"},
    {"OFFSET decimal comma", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 1,5 0\n", 0,
     TN_EPARSE, 4, 12, "found '1,5'"},
    {"CHANNELS 4",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 4 "
     "Xposition Yposition Zposition Zrotation\n",
     0, TN_EPARSE, 5, 12, "CHANNELS count must be 3 or 6"},
    {"CHANNELS 7", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 7\n", 0,
     TN_EPARSE, 5, 12, "CHANNELS count must be 3 or 6"},
    {"CHANNELS huge",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS "
     "99999999999\n",
     0, TN_EPARSE, 5, 12, "expected a channel count"},
    {"CHANNELS not a count",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  "
     "CHANNELS x\n",
     0, TN_EPARSE, 5, 12, "expected a channel count after 'CHANNELS'"},
    {"CHANNELS names short",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  "
     "CHANNELS 6 Xposition Yposition Zposition "
     "Zrotation Xrotation\n" L6_9,
     0, TN_EPARSE, 5, 3, "CHANNELS 6 lists only 5 channel name(s)"},
    {"CHANNELS duplicate",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  "
     "CHANNELS 3 Xrotation Xrotation Yrotation\n",
     0, TN_EPARSE, 5, 24, "duplicate channel 'Xrotation' in joint 'Hips'"},
    {"CHANNELS mixed",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  "
     "CHANNELS 3 Xposition Yrotation Zrotation\n",
     0, TN_EPARSE, 5, 3, "has 2 rotation and 1 position channels"},
    {"CHANNELS unknown name",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  "
     "CHANNELS 3 Wrotation Yrotation Zrotation\n",
     0, TN_EPARSE, 5, 14, "expected a channel name"},
    {"missing OFFSET",
     "HIERARCHY\nROOT Hips\n{\n  CHANNELS 3 Xrotation "
     "Yrotation Zrotation\n",
     0, TN_EPARSE, 4, 3, "expected 'OFFSET', found 'CHANNELS'"},
    {"second OFFSET",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  OFFSET 1 "
     "1 1\n",
     0, TN_EPARSE, 5, 3, "second OFFSET in joint 'Hips'"},
    {"second CHANNELS", L1_5 "  CHANNELS 3 Xrotation Yrotation Zrotation\n", 0,
     TN_EPARSE, 6, 3, "second CHANNELS in joint 'Hips'"},
    {"CHANNELS after a child",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n" L6_9 L10_13
     "  }\n  CHANNELS 3 Xrotation Yrotation Zrotation\n}\n",
     0, TN_EPARSE, 14, 3,
     "CHANNELS of joint 'Hips' must come before its children"},
    {"joint without OFFSET", L1_5 "  JOINT Chest\n  {\n  }\n", 0, TN_EPARSE, 8,
     3, "expected 'OFFSET', found '}'"},
    {"duplicate joint name", L1_5 "  JOINT Hips\n", 0, TN_EPARSE, 6, 9,
     "duplicate joint name 'Hips'"},
    {"unexpected word in joint", L1_5 "  BONE Chest\n", 0, TN_EPARSE, 6, 3,
     "expected 'JOINT', 'End Site' or '}', found 'BONE'"},
    {"extra {", "HIERARCHY\nROOT Hips\n{\n{\n", 0, TN_EPARSE, 4, 1,
     "expected 'OFFSET', found '{'"},
    {"End without Site", L1_5 L6_9 "    End\n    {\n", 0, TN_EPARSE, 11, 5,
     "expected 'Site' after 'End', found '{'"},
    {"End Site without {", L1_5 L6_9 "    End Site\n      OFFSET 0 5 0\n", 0,
     TN_EPARSE, 11, 7, "expected '{', found 'OFFSET'"},
    {"End Site with CHANNELS",
     L1_5 L6_9 "    End Site\n    {\n      OFFSET 0 5 0\n      CHANNELS 3 "
               "Xrotation Yrotation Zrotation\n",
     0, TN_EPARSE, 13, 7, "an End Site has no CHANNELS"},
    {"JOINT in End Site",
     L1_5 L6_9 "    End Site\n    {\n      OFFSET 0 5 0\n      JOINT x\n", 0,
     TN_EPARSE, 13, 7, "expected '}' to close the End Site, found 'JOINT'"},
    {"unbalanced: missing }", L1_5 L6_9 L10_13 "  }\n" L16_18 L19 L20, 0,
     TN_EPARSE, 15, 1, "expected 'JOINT', 'End Site' or '}', found 'MOTION'"},
    {"unbalanced: extra }", HIER "}\n" L16_18 L19 L20, 0, TN_EPARSE, 16, 1,
     "expected 'MOTION', found '}'"},
    {"truncated in HIERARCHY", L1_5 L6_9 "    End Site\n", 0, TN_EPARSE, 11, 1,
     "unexpected end of file: expected '{'"},
    {"second ROOT", HIER "ROOT Other\n", 0, TN_EPARSE, 16, 1,
     "several ROOT hierarchies are not supported"},
    {"control byte in name", "HIERARCHY\nROOT Hi\x01ps\n", 0, TN_EPARSE, 2, 8,
     "invalid byte 0x01 in joint name"},
    {"no channels at all",
     "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n}\n"
     "MOTION\nFrames: 1\nFrame Time: 0.1\n\n",
     0, TN_EPARSE, 5, 2, "the hierarchy declares no CHANNELS"},
    {"missing MOTION", HIER "Frames: 2\n", 0, TN_EPARSE, 16, 1,
     "expected 'MOTION', found 'Frames:'"},
    {"truncated after HIERARCHY section", HIER, 0, TN_EPARSE, 16, 1,
     "unexpected end of file: expected 'MOTION'"},
    {"truncated after MOTION", HIER "MOTION\n", 0, TN_EPARSE, 17, 1,
     "unexpected end of file: expected 'Frames:'"},
    {"Frames: word", HIER "MOTION\nFrames: abc\n", 0, TN_EPARSE, 17, 9,
     "expected a number after 'Frames:', found 'abc'"},
    {"Frames: negative", HIER "MOTION\nFrames: -1\nFrame Time: 0.1\n", 0,
     TN_EPARSE, 17, 9, "Frames: must be a whole number"},
    {"Frames: fraction", HIER "MOTION\nFrames: 1.5\nFrame Time: 0.1\n", 0,
     TN_EPARSE, 17, 9, "Frames: must be a whole number"},
    {"Frames: 1e12", HIER "MOTION\nFrames: 1e12\nFrame Time: 0.1\n" L19, 0,
     TN_ELIMIT, 17, 9, "Frames: 1000000000000 exceeds the limit of 10000000"},
    {"Frames: more than the file holds",
     HIER "MOTION\nFrames: 10000000\nFrame Time: 0.1\n" L19, 0, TN_EPARSE, 17,
     9, "Frames: says 10000000 frames of 9 values, but the 19 bytes left"},
    {"missing Frame Time", HIER "MOTION\nFrames: 2\n" L19 L20, 0, TN_EPARSE, 18,
     1, "expected 'Frame Time:', found '1'"},
    {"Frame without Time", HIER "MOTION\nFrames: 2\nFrame Rate: 30\n", 0,
     TN_EPARSE, 18, 7, "expected 'Time:' after 'Frame', found 'Rate:'"},
    {"Frame Time: zero", HIER "MOTION\nFrames: 2\nFrame Time: 0\n" L19 L20, 0,
     TN_EPARSE, 18, 13, "Frame Time must be a positive number"},
    {"Frame Time: negative",
     HIER "MOTION\nFrames: 2\nFrame Time: -0.04\n" L19 L20, 0, TN_EPARSE, 18,
     13, "Frame Time must be a positive number"},
    {"Frame Time: nan", HIER "MOTION\nFrames: 2\nFrame Time: nan\n" L19 L20, 0,
     TN_EPARSE, 18, 13, "found 'nan'"},
    {"Frame Time: missing value", HIER "MOTION\nFrames: 2\nFrame Time:\n", 0,
     TN_EPARSE, 19, 1,
     "unexpected end of file: expected a number after 'Frame Time:'"},
    {"Frame Time: 100000 s",
     HIER "MOTION\nFrames: 2\nFrame Time: 100000\n" L19 L20, 0, TN_EPARSE, 18,
     13, "Frame Time 100000 s is longer than the 10 s limit"},
    {"Frame Time: just above 10 s",
     HIER "MOTION\nFrames: 2\nFrame Time: 10.000001\n" L19 L20, 0, TN_EPARSE,
     18, 13, "Frame Time 10 s is longer than the 10 s limit"},
    {"Frame Time: trailing junk",
     HIER "MOTION\nFrames: 2\nFrame Time: 0.04 junk\n" L19 L20, 0, TN_EPARSE,
     18, 18, "expected the end of the 'Frame Time:' line, found 'junk'"},
    {"no data lines", HIER L16_18, 0, TN_EPARSE, 19, 1,
     "unexpected end of file in MOTION data: expected 2 frames, found 0"},
    {"truncated mid-line", HIER L16_18 L19 "4 5 6 90", 0, TN_EPARSE, 20, 9,
     "unexpected end of file in MOTION data: expected 9 values on line 20, "
     "found 4"},
    {"short data line", HIER L16_18 "1 2 3\n" L20, 0, TN_EPARSE, 19, 6,
     "expected 9 values on line 19, found 3"},
    {"long data line", HIER L16_18 "1 2 3 0 0 0 0 0 0 7\n" L20, 0, TN_EPARSE,
     19, 19, "expected 9 values on line 19, found 10"},
    {"word in data", HIER L16_18 "1 2 x 0 0 0 0 0 0\n" L20, 0, TN_EPARSE, 19, 5,
     "expected a number (value 3 of 9 on line 19), found 'x'"},
    {"nan in data", HIER L16_18 "1 2 3 nan 0 0 0 0 0\n" L20, 0, TN_EPARSE, 19,
     7, "found 'nan'"},
    {"inf in data", HIER L16_18 L19 "4 5 6 90 0 inf 0 90 0\n", 0, TN_EPARSE, 20,
     12, "found 'inf'"},
    {"overflow in data", HIER L16_18 L19 "4 5 6 90 0 0 0 90 1e400\n", 0,
     TN_EPARSE, 20, 19, "found '1e400'"},
    {"huge value in data", HIER L16_18 L19 "4 5 6 90 0 0 0 90 -2e100\n", 0,
     TN_EPARSE, 20, 19, "found '-2e100' (beyond +-1e100)"},
    {"huge OFFSET", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 1e101 0\n", 0,
     TN_EPARSE, 4, 12,
     "expected a number after 'OFFSET' within +-1e100, found '1e101'"},
    {"NUL in data", HIER L16_18 "1 2 \0 0 0 0 0 0 0\n" L20,
     sizeof(HIER L16_18 "1 2 \0 0 0 0 0 0 0\n" L20) - 1, TN_EPARSE, 19, 5,
     "found '\\x00'"},
    {"missing frame", HIER "MOTION\nFrames: 3\nFrame Time: 0.04\n" L19 L20, 0,
     TN_EPARSE, 21, 1,
     "unexpected end of file in MOTION data: expected 3 frames, found 2"},
};

static void check_bad(const char *name, const char *text, size_t len,
                      const tn_bvh_read_opts *o, int err, int line, int col,
                      const char *msg) {
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = (tn_clip *)1;
  int r = tn_bvh_read_mem(text, len, "bad.bvh", o, &c, NULL, &d);
  int ok = r == err && c == NULL && d.n_errors == 1 && d.n == 1 &&
           d.msgs[0].line == line && (col == 0 || d.msgs[0].col == col) &&
           strstr(d.msgs[0].text, msg) != NULL &&
           strcmp(d.msgs[0].path, "bad.bvh") == 0;
  if (!ok) {
    fprintf(stderr,
            "case '%s': got %s, %d message(s), \"%s\"\n  want %s at %d:%d "
            "containing \"%s\"\n",
            name, tn_err_name(r), d.n, diag_text(&d), tn_err_name(err), line,
            col, msg);
  }
  tn_diag_free(&d);
  if (!ok)
    fail();
}

static void test_bad_input_table(void **state) {
  (void)state;
  int n = (int)(sizeof bad / sizeof bad[0]);
  assert_true(n >= 30);
  for (int i = 0; i < n; i++) {
    const bad_case *b = &bad[i];
    check_bad(b->name, b->text, b->len ? b->len : strlen(b->text), NULL, b->err,
              b->line, b->col, b->msg);
  }
  /* Every prefix of a good file either fails with a message or, for the
   * prefixes that end after the last value, succeeds. */
  size_t full = strlen(small_bvh);
  for (size_t cut = 0; cut < full; cut++) {
    tn_diag d;
    tn_diag_init(&d);
    tn_clip *c = NULL;
    int r = tn_bvh_read_mem(small_bvh, cut, "cut", NULL, &c, NULL, &d);
    if (cut >= full - 1) {
      assert_int_equal(r, 0);
    } else {
      assert_int_equal(r, TN_EPARSE);
      assert_int_equal(d.n_errors, 1);
      assert_true(d.msgs[0].line >= 1 && d.msgs[0].col >= 1);
    }
    tn_clip_free(c);
    tn_diag_free(&d);
  }
}

/* Limits: generated texts too big to write out in the table. */
static void test_limits(void **state) {
  (void)state;
  size_t cap = 1 << 20, len;
  char *t = malloc(cap);
  /* 300 levels of nesting: the 256th JOINT (line 3*256+3) is one too deep. */
  len = (size_t)snprintf(t, cap,
                         "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n"
                         "CHANNELS 3 Xrotation Yrotation Zrotation\n");
  for (int i = 1; i <= 300; i++)
    len +=
        (size_t)snprintf(t + len, cap - len, "JOINT j%d\n{\nOFFSET 0 1 0\n", i);
  check_bad("too deep", t, len, NULL, TN_ELIMIT, 3 * 256 + 3, 1,
            "hierarchy nested deeper than 256 levels");
  /* 1100 sibling joints: the 1024th (line 4*1024+2) exceeds the limit. */
  len = (size_t)snprintf(t, cap,
                         "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n"
                         "CHANNELS 3 Xrotation Yrotation Zrotation\n");
  for (int i = 1; i <= 1100; i++)
    len += (size_t)snprintf(t + len, cap - len,
                            "JOINT j%d\n{\nOFFSET 0 1 0\n}\n", i);
  check_bad("too many joints", t, len, NULL, TN_ELIMIT, 4 * 1024 + 2, 7,
            "more than 1024 joints and end sites");
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  o.max_joints = 10;
  check_bad("too many joints for opts", t, len, &o, TN_ELIMIT, 4 * 10 + 2, 7,
            "more than 10 joints");
  /* A 256-byte name; 255 is the longest allowed. */
  char name[300];
  memset(name, 'n', 256);
  name[256] = 0;
  len = (size_t)snprintf(t, cap, "HIERARCHY\nROOT %s\n{\n", name);
  check_bad("name too long", t, len, NULL, TN_ELIMIT, 2, 6,
            "joint name is longer than 255 bytes");
  name[255] = 0;
  len = (size_t)snprintf(t, cap,
                         "HIERARCHY\nROOT %s\n{\nOFFSET 0 0 0\nCHANNELS 3 "
                         "Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: "
                         "1\nFrame Time: 1\n0 0 0\n",
                         name);
  tn_clip *c = NULL;
  assert_int_equal(tn_bvh_read_mem(t, len, "x", NULL, &c, NULL, NULL), 0);
  assert_int_equal(strlen(c->skel->joints[0].name), 255);
  tn_clip_free(c);
  /* max_frames from the options. */
  o.max_joints = 0;
  o.max_frames = 1;
  check_bad("max_frames", small_bvh, strlen(small_bvh), &o, TN_ELIMIT, 17, 9,
            "Frames: 2 exceeds the limit of 1 frames");
  free(t);
}

/* The largest single allocation, recorded by a test allocator. */
static size_t biggest;
static void *rec_malloc(void *u, size_t n) {
  (void)u;
  if (n > biggest)
    biggest = n;
  return malloc(n);
}
static void *rec_realloc(void *u, void *p, size_t n) {
  (void)u;
  if (n > biggest)
    biggest = n;
  return realloc(p, n);
}
static void rec_free(void *u, void *p) {
  (void)u;
  free(p);
}

static void test_hostile_sizes_do_not_allocate(void **state) {
  (void)state;
  static const char *const texts[] = {
      HIER "MOTION\nFrames: 1e12\nFrame Time: 0.1\n" L19,
      HIER "MOTION\nFrames: 9999999\nFrame Time: 0.1\n" L19,
      HIER "MOTION\nFrames: 1e300\nFrame Time: 0.1\n" L19,
  };
  tn_allocator a = {rec_malloc, rec_realloc, rec_free, NULL};
  tn_alloc_set(&a);
  for (size_t i = 0; i < sizeof texts / sizeof texts[0]; i++) {
    biggest = 0;
    tn_clip *c = NULL;
    int r =
        tn_bvh_read_mem(texts[i], strlen(texts[i]), "h", NULL, &c, NULL, NULL);
    assert_true(r == TN_ELIMIT || r == TN_EPARSE);
    assert_null(c);
    assert_true(biggest < 4096);
  }
  tn_alloc_set(NULL);
}

static void test_alloc_failures(void **state) {
  (void)state;
  int done = 0;
  for (long k = 0; k < 1000 && !done; k++) {
    tn_diag d;
    tn_diag_init(&d);
    tn_clip *c = NULL;
    tn_alloc_fail_after(k);
    int r =
        tn_bvh_read_mem(small_bvh, strlen(small_bvh), "a", NULL, &c, NULL, &d);
    tn_alloc_fail_after(-1);
    if (r == 0) {
      done = 1;
      assert_non_null(c);
      /* The writer too. */
      for (long w = 0;; w++) {
        FILE *f = fopen("/dev/null", "w");
        assert_non_null(f);
        tn_alloc_fail_after(w);
        int wr = tn_bvh_write(c, NULL, f);
        tn_alloc_fail_after(-1);
        fclose(f);
        if (wr == 0)
          break;
        assert_int_equal(wr, TN_ENOMEM);
        assert_true(w < 100);
      }
    } else {
      assert_int_equal(r, TN_ENOMEM);
      assert_null(c);
    }
    tn_clip_free(c);
    tn_diag_free(&d);
  }
  assert_true(done);
}

static void test_read_file_errors(void **state) {
  (void)state;
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = (tn_clip *)1;
  assert_int_equal(tn_bvh_read_file("/nonexistent/x.bvh", NULL, &c, NULL, &d),
                   TN_ENOENT);
  assert_null(c);
  assert_int_equal(d.n_errors, 1);
  assert_non_null(strstr(d.msgs[0].text, "cannot open"));
  assert_string_equal(d.msgs[0].path, "/nonexistent/x.bvh");
  tn_diag_free(&d);
  /* A folder is refused unread. */
  assert_int_equal(tn_bvh_read_file("/", NULL, &c, NULL, &d), TN_EINVAL);
  assert_int_equal(d.n_errors, 1);
  assert_non_null(strstr(d.msgs[0].text, "is a folder, not a file"));
  tn_diag_free(&d);
  /* A real file through the wrapper, with a path in the warning. */
  char *dir = tn_test_tmpdir();
  char path[4096];
  snprintf(path, sizeof path, "%s/extra.bvh", dir);
  char text[2048];
  snprintf(text, sizeof text, "%s%s", small_bvh, "7 8 9 0 0 0 0 0 0\n\n");
  assert_int_equal(tn_test_write_file(path, text, strlen(text)), 0);
  tn_bvh_info info;
  assert_int_equal(tn_bvh_read_file(path, NULL, &c, &info, &d), 0);
  assert_int_equal(c->n_frames, 2);
  assert_int_equal(info.frames_declared, 2);
  assert_int_equal(info.frame_lines, 3);
  assert_int_equal(d.n_warnings, 1);
  assert_int_equal(d.msgs[0].level, TN_DIAG_WARNING);
  assert_int_equal(d.msgs[0].line, 21);
  assert_string_equal(d.msgs[0].path, path);
  assert_non_null(strstr(d.msgs[0].text, "Frames: says 2 but 1 more"));
  tn_clip_free(c);
  tn_diag_free(&d);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_boxing_toes_warning(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  char *path = tn_test_mocap_path("assimp/Boxing_Toes.bvh");
  char *text = tn_test_read_file(path, NULL);
  /* The line of "Frame Time:", counted here; data follow it. */
  int ft_line = 1;
  for (const char *p = text; p < strstr(text, "Frame Time:"); p++)
    ft_line += *p == '\n';
  tn_diag d;
  tn_diag_init(&d);
  tn_bvh_info info;
  tn_clip *c = read_shared("assimp/Boxing_Toes.bvh", NULL, &info, &d);
  assert_int_equal(c->n_frames, 3069);
  assert_int_equal(info.frame_lines, 3070);
  assert_int_equal(d.n, 1);
  assert_int_equal(d.n_errors, 0);
  assert_int_equal(d.msgs[0].level, TN_DIAG_WARNING);
  assert_int_equal(d.msgs[0].line, ft_line + 3070);
  assert_non_null(strstr(d.msgs[0].text, "Frames: says 3069 but 1 more"));
  tn_clip_free(c);
  tn_diag_free(&d);
  free(text);
  free(path);
}

/* Frame Time 10 s is the longest accepted, and the writer never writes a
 * clip the reader would refuse (nothing at all reaches the stream). */
static void test_frame_time_bound(void **state) {
  (void)state;
  static const char ten[] = HIER "MOTION\nFrames: 2\nFrame Time: 10\n" L19 L20;
  tn_clip *c = NULL;
  assert_int_equal(
      tn_bvh_read_mem(ten, strlen(ten), "ten.bvh", NULL, &c, NULL, NULL), 0);
  assert_true(c->frame_time_s == 10.0);
  c->frame_time_s = 10.5;
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  assert_non_null(f);
  assert_int_equal(tn_bvh_write(c, NULL, f), TN_EINVAL);
  fclose(f);
  assert_int_equal(len, 0);
  free(buf);
  tn_clip_free(c);
}

/* A C3D header block and a parameter block header: block 2, key 0x50,
 * processor byte `proc` (84 = Intel). */
static size_t fake_c3d(unsigned char *b, size_t cap, unsigned char proc) {
  assert_true(cap >= 1024);
  memset(b, 0, 1024);
  b[0] = 2;
  b[1] = 0x50;
  b[2] = 12; /* points */
  b[512] = 1;
  b[513] = 0x50;
  b[514] = 3;
  b[515] = proc;
  return 1024;
}

static void test_other_formats_by_content(void **state) {
  (void)state;
  unsigned char b[1024];
  size_t n = fake_c3d(b, sizeof b, 84);
  assert_string_equal(tn_bvh_guess_format((const char *)b, n), "C3D");
  fake_c3d(b, sizeof b, 85);
  assert_string_equal(tn_bvh_guess_format((const char *)b, n), "C3D");
  /* The key alone, without a parameter section behind it, is not C3D:
   * "SPINE" starts with 0x53 0x50. */
  fake_c3d(b, sizeof b, 0);
  assert_null(tn_bvh_guess_format((const char *)b, n));
  assert_null(tn_bvh_guess_format((const char *)b, 600));
  static const char spine[] = "SPINE 1 2 3\n";
  assert_null(tn_bvh_guess_format(spine, strlen(spine)));
  static const char asf[] = "# AST/ASF file generated using VICON\n"
                            ":version 1.10\n:name VICON\n:units\n  mass 1.0\n";
  assert_string_equal(tn_bvh_guess_format(asf, strlen(asf)), "ASF");
  static const char asf2[] = "\n  :bonedata\n  begin\n";
  assert_string_equal(tn_bvh_guess_format(asf2, strlen(asf2)), "ASF");
  static const char amc[] = "#!OML:ASF x.ASF\n:FULLY-SPECIFIED\n:DEGREES\n1\n"
                            "root 1 2 3 4 5 6\nlowerback 1 2 3\n";
  assert_string_equal(tn_bvh_guess_format(amc, strlen(amc)), "AMC");
  /* No header keywords: a frame number, then "bone v v v" lines. */
  static const char amc2[] = "1\r\nroot 22.6 17.5 23.9 -174 -44 172\r\n"
                             "lowerback 11.6 1.3 -1.4\r\n2\r\n";
  assert_string_equal(tn_bvh_guess_format(amc2, strlen(amc2)), "AMC");
  static const char notamc[] = "1\nroot x y\n";
  assert_null(tn_bvh_guess_format(notamc, strlen(notamc)));
  assert_null(tn_bvh_guess_format(small_bvh, strlen(small_bvh)));
  assert_null(tn_bvh_guess_format("", 0));
  assert_null(tn_bvh_guess_format(NULL, 0));
  /* The reader says which format it is, in one message at no line. */
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = (tn_clip *)1;
  fake_c3d(b, sizeof b, 84);
  assert_int_equal(
      tn_bvh_read_mem((const char *)b, n, "x.c3d", NULL, &c, NULL, &d),
      TN_ENOTSUP);
  assert_null(c);
  assert_int_equal(d.n, 1);
  assert_int_equal(d.msgs[0].line, 0);
  assert_string_equal(d.msgs[0].text,
                      "not a BVH file (looks like C3D; supported: BVH)");
  tn_diag_free(&d);
  assert_int_equal(
      tn_bvh_read_mem(amc, strlen(amc), "x.amc", NULL, &c, NULL, &d),
      TN_ENOTSUP);
  assert_string_equal(d.msgs[0].text,
                      "not a BVH file (looks like AMC; supported: BVH)");
  tn_diag_free(&d);
  /* Junk that is no known format stays a parse error at 1:1. */
  check_bad("junk", "\x01\x02junk", 6, NULL, TN_EPARSE, 1, 1,
            "expected 'HIERARCHY'");
}

/* The shared C3D, ASF and AMC files are each named as what they are, and
 * no shared BVH file is taken for another format. */
static void test_other_formats_shared(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  static const char *const kinds[][2] = {
      {".c3d", "C3D"}, {".asf", "ASF"}, {".amc", "AMC"}, {".bvh", NULL}};
  int seen[4] = {0};
  for (int k = 0; k < 4; k++) {
    int n = 0;
    char **list = tn_test_list_files(kinds[k][0], &n);
    for (int i = 0; i < n; i++) {
      tn_diag d;
      tn_diag_init(&d);
      tn_clip *c = NULL;
      int r = tn_bvh_read_file(list[i], NULL, &c, NULL, &d);
      if (kinds[k][1]) {
        char want[96];
        snprintf(want, sizeof want,
                 "not a BVH file (looks like %s; supported: BVH)", kinds[k][1]);
        if (r != TN_ENOTSUP || d.n != 1 || strcmp(d.msgs[0].text, want))
          fail_msg("%s: got %s, %s", list[i], tn_err_name(r),
                   d.n ? d.msgs[0].text : "no message");
      } else if (r != 0) {
        fail_msg("%s: %s", list[i], d.n ? d.msgs[0].text : tn_err_name(r));
      }
      tn_clip_free(c);
      tn_diag_free(&d);
      seen[k]++;
    }
    tn_test_free_list(list);
  }
  /* SOURCES.md lists 9 C3D, 4 ASF and 5 AMC files; a folder given by
   * TN_MOCAP_DIR may hold others, but some of each. */
  for (int k = 0; k < 4; k++)
    assert_true(seen[k] >= 1);
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Write an endless stream of "0 " to fd until the reader goes away (EPIPE).
 * Runs in a child process. */
_Noreturn static void endless_writer(int fd) {
  signal(SIGPIPE, SIG_IGN);
  char chunk[4096];
  for (size_t i = 0; i < sizeof chunk; i += 2)
    memcpy(chunk + i, "0 ", 2);
  const char *head = "HIERARCHY\n";
  if (write(fd, head, strlen(head)) < 0)
    _exit(1);
  for (;;)
    if (write(fd, chunk, sizeof chunk) < 0)
      _exit(errno == EPIPE ? 0 : 1);
}

/* Reading is bounded: devices are refused unread, a regular file above the
 * limit before it is read, and streams (a FIFO, a pipe on stdin) that never
 * end once they pass the limit. */
static void test_read_file_bounds(void **state) {
  (void)state;
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = NULL;
  const char *devs[] = {"/dev/zero", "/dev/urandom"};
  for (int i = 0; i < 2; i++) {
    double t0 = now_s();
    assert_int_equal(tn_bvh_read_file(devs[i], NULL, &c, NULL, &d), TN_EINVAL);
    assert_true(now_s() - t0 < 1.0);
    assert_null(c);
    assert_int_equal(d.n, 1);
    assert_string_equal(d.msgs[0].path, devs[i]);
    assert_non_null(
        strstr(d.msgs[0].text, "is a character device, not a file"));
    tn_diag_free(&d);
  }
  char *dir = tn_test_tmpdir();
  char path[4096];
  snprintf(path, sizeof path, "%s/small.bvh", dir);
  /* small_bvh and 200000 blank lines after its last frame. */
  size_t len = strlen(small_bvh) + 200000;
  char *big = malloc(len);
  assert_non_null(big);
  memcpy(big, small_bvh, strlen(small_bvh));
  memset(big + strlen(small_bvh), '\n', 200000);
  assert_int_equal(tn_test_write_file(path, big, len), 0);
  free(big);
  tn_bvh_read_opts o;
  tn_bvh_read_opts_init(&o);
  /* Exactly at the limit reads; one byte under refuses without reading it
   * (no allocation near its size). */
  o.max_input_bytes = len;
  assert_int_equal(tn_bvh_read_file(path, &o, &c, NULL, &d), 0);
  tn_clip_free(c);
  c = NULL;
  o.max_input_bytes = len - 1;
  biggest = 0;
  tn_allocator rec = {rec_malloc, rec_realloc, rec_free, NULL};
  tn_alloc_set(&rec);
  int r = tn_bvh_read_file(path, &o, &c, NULL, &d);
  tn_alloc_set(NULL);
  assert_int_equal(r, TN_ELIMIT);
  assert_true(biggest < 4096);
  char want[160];
  snprintf(want, sizeof want,
           "the file is %zu bytes, more than the input limit of %zu bytes", len,
           len - 1);
  assert_string_equal(d.msgs[0].text, want);
  tn_diag_free(&d);
  /* A FIFO whose writer never stops: 1 MiB is read, then refused. */
  snprintf(path, sizeof path, "%s/fifo", dir);
  assert_int_equal(mkfifo(path, 0600), 0);
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    int fd = open(path, O_WRONLY);
    endless_writer(fd);
  }
  o.max_input_bytes = (size_t)1 << 20;
  double t0 = now_s();
  assert_int_equal(tn_bvh_read_file(path, &o, &c, NULL, &d), TN_ELIMIT);
  assert_true(now_s() - t0 < 5.0);
  assert_string_equal(d.msgs[0].text,
                      "the input is larger than the input limit of 1 MiB");
  tn_diag_free(&d);
  int st;
  assert_int_equal(waitpid(pid, &st, 0), pid);
  assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0); /* it saw EPIPE */
  /* The same on stdin ("-"), from a pipe. */
  int p[2];
  assert_int_equal(pipe(p), 0);
  pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    close(p[0]);
    endless_writer(p[1]);
  }
  close(p[1]);
  int saved = dup(0);
  dup2(p[0], 0);
  close(p[0]);
  o.max_input_bytes = 100000;
  r = tn_bvh_read_file("-", &o, &c, NULL, &d);
  dup2(saved, 0);
  close(saved);
  assert_int_equal(r, TN_ELIMIT);
  assert_string_equal(
      d.msgs[0].text,
      "the input is larger than the input limit of 100000 bytes");
  tn_diag_free(&d);
  assert_int_equal(waitpid(pid, &st, 0), pid);
  assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
  /* stdin from /dev/zero is a device too. */
  int z = open("/dev/zero", O_RDONLY);
  assert_true(z >= 0);
  saved = dup(0);
  dup2(z, 0);
  close(z);
  r = tn_bvh_read_file("-", NULL, &c, NULL, &d);
  dup2(saved, 0);
  close(saved);
  assert_int_equal(r, TN_EINVAL);
  assert_non_null(strstr(d.msgs[0].text, "stdin is a character device"));
  tn_diag_free(&d);
  tn_test_rmdir(dir);
  free(dir);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_shared_files_load),
      cmocka_unit_test(test_shared_quirks),
      cmocka_unit_test(test_values_01_01),
      cmocka_unit_test(test_small_by_hand),
      cmocka_unit_test(test_layout_quirks),
      cmocka_unit_test(test_end_site_names),
      cmocka_unit_test(test_root_modes),
      cmocka_unit_test(test_root_modes_shared),
      cmocka_unit_test(test_bone_lengths_constant),
      cmocka_unit_test(test_05_20_pair),
      cmocka_unit_test(test_round_trip_all),
      cmocka_unit_test(test_write_reproduces_angles),
      cmocka_unit_test(test_reorder_keeps_fk),
      cmocka_unit_test(test_write_units_and_precision),
      cmocka_unit_test(test_write_adds_channels),
      cmocka_unit_test(test_write_refuses_bad_names),
      cmocka_unit_test(test_numbers_vs_strtod),
      cmocka_unit_test(test_angles_vs_libm),
      cmocka_unit_test(test_bad_input_table),
      cmocka_unit_test(test_limits),
      cmocka_unit_test(test_hostile_sizes_do_not_allocate),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_read_file_errors),
      cmocka_unit_test(test_boxing_toes_warning),
      cmocka_unit_test(test_frame_time_bound),
      cmocka_unit_test(test_other_formats_by_content),
      cmocka_unit_test(test_other_formats_shared),
      cmocka_unit_test(test_read_file_bounds),
  };
  return cmocka_run_group_tests_name("bvh", tests, NULL, NULL);
}
