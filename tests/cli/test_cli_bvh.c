/* The BVH subcommands (info, fk, convert) run as the real `tendon` binary on
 * the bundled demo clip (tools/gen_clip.c: its offsets and angles are known,
 * so positions are checked against hand calculation), on small files written
 * here, and on shared mocap files (skipped visibly when absent). */
#include "testutil.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TN_DEMO_CLIP
#error "TN_DEMO_CLIP must name the generated demo clip"
#endif

#define DEG (3.14159265358979323846 / 180.0)

/* ---- helpers -------------------------------------------------------------- */

typedef struct row {
  int frame;
  char joint[128];
  double x, y, z;
} row;

typedef struct rows {
  row *v;
  int n;
} rows;

/* Parse `tendon fk` CSV; fails the test on a malformed line. */
static rows parse_csv(const char *text) {
  rows r = {NULL, 0};
  const char *nl = strchr(text, '\n');
  assert_non_null(nl);
  assert_true(!strncmp(text, "frame,joint,x,y,z\n", 18));
  int cap = 0;
  for (const char *p = nl + 1; *p;) {
    const char *e = strchr(p, '\n');
    assert_non_null(e);
    if (r.n == cap) {
      cap = cap ? 2 * cap : 256;
      r.v = realloc(r.v, (size_t)cap * sizeof *r.v);
      assert_non_null(r.v);
    }
    row *w = &r.v[r.n++];
    char line[512];
    size_t len = (size_t)(e - p);
    assert_true(len < sizeof line);
    memcpy(line, p, len);
    line[len] = '\0';
    assert_int_equal(sscanf(line, "%d,%127[^,],%lf,%lf,%lf", &w->frame, w->joint,
                            &w->x, &w->y, &w->z),
                     5);
    p = e + 1;
  }
  return r;
}

static const row *find_row(const rows *r, int frame, const char *joint) {
  for (int i = 0; i < r->n; i++)
    if (r->v[i].frame == frame && !strcmp(r->v[i].joint, joint))
      return &r->v[i];
  fprintf(stderr, "no row for frame %d joint %s\n", frame, joint);
  fail();
  return NULL;
}

static void assert_pos(const rows *r, int frame, const char *joint, double x,
                       double y, double z, double eps) {
  const row *w = find_row(r, frame, joint);
  if (fabs(w->x - x) > eps || fabs(w->y - y) > eps || fabs(w->z - z) > eps) {
    fprintf(stderr, "%s frame %d: got (%.6f %.6f %.6f) want (%.6f %.6f %.6f)\n",
            joint, frame, w->x, w->y, w->z, x, y, z);
    fail();
  }
}

/* The number after "key": in a JSON text, or fail. */
static double json_num(const char *json, const char *key) {
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  const char *p = strstr(json, pat);
  if (!p) {
    fprintf(stderr, "no key %s in\n%s\n", key, json);
    fail();
  }
  char *end;
  double v = strtod(p + strlen(pat), &end);
  assert_true(end != p + strlen(pat));
  return v;
}

static void assert_json_str(const char *json, const char *key, const char *val) {
  char pat[256];
  snprintf(pat, sizeof pat, "\"%s\": \"%s\"", key, val);
  if (!strstr(json, pat)) {
    fprintf(stderr, "expected %s in\n%s\n", pat, json);
    fail();
  }
}

/* Maximum coordinate difference between two fk outputs with equal rows. */
static double max_diff(const rows *a, const rows *b) {
  assert_int_equal(a->n, b->n);
  double d = 0;
  for (int i = 0; i < a->n; i++) {
    assert_int_equal(a->v[i].frame, b->v[i].frame);
    assert_string_equal(a->v[i].joint, b->v[i].joint);
    d = fmax(d, fabs(a->v[i].x - b->v[i].x));
    d = fmax(d, fabs(a->v[i].y - b->v[i].y));
    d = fmax(d, fabs(a->v[i].z - b->v[i].z));
  }
  return d;
}

static rows run_fk(const char *path, const char *a1, const char *a2) {
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "fk", path, a1, a2, NULL);
  if (rc != 0)
    fprintf(stderr, "fk %s: %s", path, err ? err : "");
  assert_int_equal(rc, 0);
  rows r = parse_csv(out);
  free(out);
  free(err);
  return r;
}

/* A tiny BVH, hand-checkable: root at OFFSET (0,100,0) with position
 * channels, one joint 10 units up, an End Site 5 units along X. */
static const char tiny_bvh[] =
    "HIERARCHY\n"
    "ROOT Root\n"
    "{\n"
    "  OFFSET 0 100 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Mid\n"
    "  {\n"
    "    OFFSET 0 10 0\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 5 0 0\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 2\n"
    "Frame Time: 0.04\n"
    "1 2 3 90 0 0 0 0 90\n"
    "0 0 0 0 0 0 0 0 0\n";

/* dir/name, malloc'ed. */
static char *join(const char *dir, const char *name) {
  size_t n = strlen(dir) + strlen(name) + 2;
  char *p = malloc(n);
  assert_non_null(p);
  snprintf(p, n, "%s/%s", dir, name);
  return p;
}

static char *write_tmp(const char *dir, const char *name, const char *text) {
  char *p = join(dir, name);
  assert_int_equal(tn_test_write_file(p, text, strlen(text)), 0);
  return p;
}

/* ---- info ----------------------------------------------------------------- */

static void test_info_demo(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "info", "--json", TN_DEMO_CLIP, NULL), 0);
  /* tools/gen_clip.c: 17 joints, 5 End Sites, 6 + 16 * 3 channels, 6 s at
   * 60 fps plus the frame at t = 0, centimetres. */
  assert_int_equal((int)json_num(out, "joints"), 17);
  assert_int_equal((int)json_num(out, "end_sites"), 5);
  assert_int_equal((int)json_num(out, "channels"), 54);
  assert_int_equal((int)json_num(out, "frames"), 361);
  assert_true(fabs(json_num(out, "frame_time") - 0.01666667) < 1e-12);
  assert_true(fabs(json_num(out, "duration") - 360 * 0.01666667) < 1e-9);
  assert_json_str(out, "root", "Hips");
  assert_json_str(out, "unit", "cm");
  assert_json_str(out, "root_position", "add");
  assert_json_str(out, "root_position_source", "detected");
  /* Head_end 175 cm above the floor-level feet tip: the extent is Y. */
  assert_true(fabs(json_num(out, "height_m") - json_num(out, "height") * 0.01) < 1e-9);
  assert_non_null(strstr(out, "\"joint_names\": [\"Hips\", \"Spine\", \"Spine1\""));
  assert_non_null(strstr(out, "\"RightFoot\"]"));
  assert_non_null(strstr(out, "\"rotation_orders\": [\"ZXY\", \"ZXY\""));
  assert_non_null(strstr(out, "\"Head_end\""));
  free(out);
  free(err);

  /* Text form. */
  assert_int_equal(tn_test_tendon(&out, &err, "info", TN_DEMO_CLIP, NULL), 0);
  assert_non_null(strstr(out, "joints:        17"));
  assert_non_null(strstr(out, "end sites:     5"));
  assert_non_null(strstr(out, "frames:        361"));
  assert_non_null(strstr(out, "(60 fps)"));
  free(out);
  free(err);
}

static void test_info_forced_options(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *p = write_tmp(dir, "tiny.bvh", tiny_bvh);
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "info", p, "--json", "--unit", "mm",
                                  "--root-offset", "replace", NULL),
                   0);
  assert_true(fabs(json_num(out, "unit_m") - 0.001) < 1e-15);
  assert_json_str(out, "unit", "mm");
  assert_non_null(strstr(out, "\"unit_guessed\": false"));
  assert_json_str(out, "root_position", "replace");
  assert_non_null(strstr(out, "\"root_position_detected\": false"));
  assert_json_str(out, "root_position_source", "forced");
  assert_int_equal((int)json_num(out, "joints"), 2);
  assert_int_equal((int)json_num(out, "end_sites"), 1);
  assert_int_equal((int)json_num(out, "channels"), 9);
  assert_int_equal((int)json_num(out, "frames"), 2);
  assert_true(fabs(json_num(out, "duration") - 0.04) < 1e-15);
  free(out);
  free(err);
  /* A factor in metres per unit. */
  assert_int_equal(tn_test_tendon(&out, &err, "info", p, "--json", "--unit",
                                  "0.5", NULL),
                   0);
  assert_true(fabs(json_num(out, "unit_m") - 0.5) < 1e-15);
  assert_non_null(strstr(out, "\"unit\": null"));
  free(out);
  free(err);
  free(p);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_stdin(void **state) {
  (void)state;
  /* '-' reads standard input for every command; diagnostics name it '-'. */
  char *argv[] = {(char *)tn_test_tendon_bin(), "fk", "-", "--frames", "0:1",
                  NULL};
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_run(argv, tiny_bvh, &out, &err, 60), 0);
  rows r = parse_csv(out);
  assert_int_equal(r.n, 3);
  assert_pos(&r, 0, "Mid_end", -9, 102, -2, 1e-6);
  free(r.v);
  free(out);
  free(err);
  char *argv2[] = {(char *)tn_test_tendon_bin(), "info", "-", NULL};
  assert_int_equal(tn_test_run(argv2, "HIERARCHY\nROOT", &out, &err, 60), 1);
  assert_non_null(strstr(err, "tendon: -:2:"));
  free(out);
  free(err);
}

static void test_info_cmu_01_01(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  char *p = tn_test_mocap_path("assimp/01_01.bvh");
  assert_non_null(p);
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "info", "--json", p, NULL), 0);
  /* SOURCES.md: 31 joints, 7 End Sites, 96 channels, 2752 frames at
   * Frame Time .0083333, root Hips. */
  assert_int_equal((int)json_num(out, "joints"), 31);
  assert_int_equal((int)json_num(out, "end_sites"), 7);
  assert_int_equal((int)json_num(out, "channels"), 96);
  assert_int_equal((int)json_num(out, "frames"), 2752);
  assert_true(fabs(json_num(out, "frame_time") - 0.0083333) < 1e-12);
  assert_true(fabs(json_num(out, "duration") - 2751 * 0.0083333) < 1e-6);
  assert_json_str(out, "root", "Hips");
  assert_non_null(strstr(out, "\"joint_names\": [\"Hips\", \"LHipJoint\""));
  assert_non_null(strstr(out, "\"rotation_orders\": [\"ZYX\""));
  free(out);
  free(err);
  free(p);
}

/* ---- fk ------------------------------------------------------------------- */

static void test_fk_demo_frame0_by_hand(void **state) {
  (void)state;
  rows r = run_fk(TN_DEMO_CLIP, "--frames", "0:1");
  /* 17 joints + 5 End Sites, frame 0 only (B exclusive). */
  assert_int_equal(r.n, 22);
  for (int i = 0; i < r.n; i++)
    assert_int_equal(r.v[i].frame, 0);
  /* gen_clip.c at t = 0: root (0, 95, 0), every sine is 0; LeftArm and
   * RightArm Z = +75 deg, LeftForeArm X = -10, both knees X = 3. */
  const double e = 2e-6;
  assert_pos(&r, 0, "Hips", 0, 95, 0, e);
  assert_pos(&r, 0, "Spine1", 0, 125, 0, e);
  assert_pos(&r, 0, "Head", 0, 157, 0, e);
  assert_pos(&r, 0, "Head_end", 0, 175, 0, e);
  /* LeftArm at Spine1 + (18,18,0); the forearm bone (28,0,0) turned by
   * Rz(-75): (28 cos75, -28 sin75, 0). Rx(-10) of the forearm leaves the
   * X-axis bone alone, so the hand and its End Site continue the line. */
  double c75 = cos(75 * DEG), s75 = sin(75 * DEG);
  assert_pos(&r, 0, "LeftArm", 18, 143, 0, e);
  assert_pos(&r, 0, "LeftForeArm", 18 + 28 * c75, 143 - 28 * s75, 0, e);
  assert_pos(&r, 0, "LeftHand", 18 + 53 * c75, 143 - 53 * s75, 0, e);
  assert_pos(&r, 0, "LeftHand_end", 18 + 68 * c75, 143 - 68 * s75, 0, e);
  /* Rz(+75) on (-28,0,0) gives (-28 cos75, -28 sin75, 0): the arm hangs. */
  assert_pos(&r, 0, "RightForeArm", -18 - 28 * c75, 143 - 28 * s75, 0, e);
  assert_pos(&r, 0, "RightHand_end", -18 - 68 * c75, 143 - 68 * s75, 0, e);
  /* Leg: LeftLeg at (9, 48, 0); its X = 3 deg turns the shin (0,-42,0) to
   * (0, -42 cos3, -42 sin3) and the foot's End Site (0,-6,14) to
   * (0, -6 cos3 - 14 sin3, -6 sin3 + 14 cos3). */
  double c3 = cos(3 * DEG), s3 = sin(3 * DEG);
  assert_pos(&r, 0, "LeftUpLeg", 9, 90, 0, e);
  assert_pos(&r, 0, "LeftLeg", 9, 48, 0, e);
  assert_pos(&r, 0, "LeftFoot", 9, 48 - 42 * c3, -42 * s3, e);
  assert_pos(&r, 0, "LeftFoot_end", 9, 48 - 42 * c3 - 6 * c3 - 14 * s3,
             -42 * s3 - 6 * s3 + 14 * c3, e);
  assert_pos(&r, 0, "RightFoot_end", -9, 48 - 42 * c3 - 6 * c3 - 14 * s3,
             -42 * s3 - 6 * s3 + 14 * c3, e);
  free(r.v);
}

static void test_fk_frames_and_joints(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "fk", TN_DEMO_CLIP, "--frames",
                                  "10:12", "--joints", "Hips,Head_end", NULL),
                   0);
  rows r = parse_csv(out);
  assert_int_equal(r.n, 4);
  assert_int_equal(r.v[0].frame, 10);
  assert_string_equal(r.v[0].joint, "Hips");
  assert_string_equal(r.v[1].joint, "Head_end");
  assert_int_equal(r.v[3].frame, 11);
  /* Root position at frame f is the generator's formula, printed with four
   * decimals: x = 1.5 sin(2 pi 0.1 t), y = 95 + 0.4 sin(2 pi 0.25 t). */
  for (int f = 10; f <= 11; f++) {
    double t = f / 60.0;
    double x = round(1e4 * 1.5 * sin(2 * 3.14159265358979323846 * 0.1 * t)) / 1e4;
    double y = round(1e4 * (95 + 0.4 * sin(2 * 3.14159265358979323846 * 0.25 * t))) /
               1e4;
    assert_pos(&r, f, "Hips", x, y, 0, 2e-6);
  }
  free(r.v);
  free(out);
  free(err);

  /* Open-ended range: 360: is the last frame only. */
  r = run_fk(TN_DEMO_CLIP, "--frames", "360:");
  assert_int_equal(r.n, 22);
  assert_int_equal(r.v[0].frame, 360);
  free(r.v);

  /* JSON: parallel joint list and positions. */
  assert_int_equal(tn_test_tendon(&out, &err, "fk", TN_DEMO_CLIP, "--format",
                                  "json", "--frames", "0:2", "--joints",
                                  "Head_end", NULL),
                   0);
  assert_non_null(strstr(out, "\"joints\": [\"Head_end\"]"));
  assert_non_null(strstr(out, "{\"frame\": 0, \"time\": 0, \"positions\": "
                              "[[0.000000, 175.000000, 0.000000]]}"));
  assert_non_null(strstr(out, "{\"frame\": 1,"));
  assert_null(strstr(out, "{\"frame\": 2,"));
  free(out);
  free(err);

  /* -o writes the same CSV to a file. */
  char *dir = tn_test_tmpdir();
  char *p = NULL;
  p = join(dir, "out.csv");
  assert_int_equal(tn_test_tendon(&out, &err, "fk", TN_DEMO_CLIP, "--frames",
                                  "0:1", "-o", p, NULL),
                   0);
  assert_string_equal(out, "");
  char *file = tn_test_read_file(p, NULL);
  assert_non_null(file);
  rows rf = parse_csv(file);
  assert_int_equal(rf.n, 22);
  free(rf.v);
  free(file);
  free(out);
  free(err);
  free(p);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_fk_tiny_root_modes(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *p = write_tmp(dir, "tiny.bvh", tiny_bvh);
  /* add: root at OFFSET (0,100,0) + (1,2,3) = (1,102,3), turned Rz(90);
   * Mid = root + Rz90 (0,10,0) = root + (-10,0,0) = (-9,102,3);
   * its End Site (5,0,0) goes through Rz90 Ry90: Ry90 (5,0,0) = (0,0,-5), Rz90 (0,0,-5) = (0,0,-5), so
   * Mid_end = (-9,102,-2). */
  rows r = run_fk(p, "--root-offset", "add");
  assert_int_equal(r.n, 6);
  assert_pos(&r, 0, "Root", 1, 102, 3, 1e-6);
  assert_pos(&r, 0, "Mid", -9, 102, 3, 1e-6);
  assert_pos(&r, 0, "Mid_end", -9, 102, -2, 1e-6);
  assert_pos(&r, 1, "Root", 0, 100, 0, 1e-6);
  assert_pos(&r, 1, "Mid_end", 5, 110, 0, 1e-6);
  free(r.v);
  /* replace: the channels are the root's position. */
  r = run_fk(p, "--root-offset", "replace");
  assert_pos(&r, 0, "Root", 1, 2, 3, 1e-6);
  assert_pos(&r, 0, "Mid_end", -9, 2, -2, 1e-6);
  assert_pos(&r, 1, "Root", 0, 0, 0, 1e-6);
  free(r.v);
  free(p);
  tn_test_rmdir(dir);
  free(dir);
}

/* ---- convert -------------------------------------------------------------- */

static void test_convert_order_keeps_fk(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *p = NULL;
  p = join(dir, "xyz.bvh");
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "convert", TN_DEMO_CLIP, "--order",
                                  "XYZ", "-o", p, NULL),
                   0);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "info", "--json", p, NULL), 0);
  assert_non_null(strstr(out, "\"rotation_orders\": [\"XYZ\", \"XYZ\""));
  assert_null(strstr(out, "\"ZXY\""));
  assert_int_equal((int)json_num(out, "frames"), 361);
  free(out);
  free(err);
  rows a = run_fk(TN_DEMO_CLIP, NULL, NULL);
  rows b = run_fk(p, NULL, NULL);
  assert_int_equal(a.n, 361 * 22);
  /* CSV has 6 decimals; the writer's 9 significant digits add less. */
  assert_true(max_diff(&a, &b) < 1e-5);
  free(a.v);
  free(b.v);
  free(p);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_convert_scale_fps_trim(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *p = NULL;
  p = join(dir, "c.bvh");
  char *out = NULL, *err = NULL;
  rows a = run_fk(TN_DEMO_CLIP, NULL, NULL);

  /* --scale 2: every position doubles (in file units). */
  assert_int_equal(tn_test_tendon(&out, &err, "convert", TN_DEMO_CLIP, "--scale",
                                  "2", "-o", p, NULL),
                   0);
  free(out);
  free(err);
  rows b = run_fk(p, NULL, NULL);
  assert_int_equal(a.n, b.n);
  for (int i = 0; i < a.n; i++) {
    assert_true(fabs(2 * a.v[i].x - b.v[i].x) < 1e-5);
    assert_true(fabs(2 * a.v[i].y - b.v[i].y) < 1e-5);
    assert_true(fabs(2 * a.v[i].z - b.v[i].z) < 1e-5);
  }
  free(b.v);

  /* --fps 30: 181 frames; frame k is the source's frame 2k (the file's frame
   * time 0.01666667 puts them 1e-8 s apart per frame, far below 1e-3 cm). */
  assert_int_equal(tn_test_tendon(&out, &err, "convert", TN_DEMO_CLIP, "--fps",
                                  "30", "-o", p, NULL),
                   0);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "info", "--json", p, NULL), 0);
  assert_int_equal((int)json_num(out, "frames"), 181);
  assert_true(fabs(json_num(out, "frame_time") - 1.0 / 30) < 1e-9);
  free(out);
  free(err);
  b = run_fk(p, NULL, NULL);
  assert_int_equal(b.n, 181 * 22);
  for (int i = 0; i < b.n; i++) {
    const row *src = &a.v[2 * b.v[i].frame * 22 + i % 22];
    assert_string_equal(src->joint, b.v[i].joint);
    assert_true(fabs(src->x - b.v[i].x) < 1e-3);
    assert_true(fabs(src->y - b.v[i].y) < 1e-3);
    assert_true(fabs(src->z - b.v[i].z) < 1e-3);
  }
  free(b.v);

  /* --trim 0.5:1.5: source frames 30..90, 61 frames. The file's Frame Time
   * is 1/60 rounded to 0.01666667, so frame 90 lies at 1.5000003 s; the
   * clip's frame tolerance (1e-4 of a frame) still counts it as 1.5 s. */
  assert_int_equal(tn_test_tendon(&out, &err, "convert", TN_DEMO_CLIP, "--trim",
                                  "0.5:1.5", "-o", p, NULL),
                   0);
  free(out);
  free(err);
  b = run_fk(p, NULL, NULL);
  assert_int_equal(b.n, 61 * 22);
  for (int i = 0; i < b.n; i++) {
    const row *src = &a.v[(30 + b.v[i].frame) * 22 + i % 22];
    assert_true(fabs(src->x - b.v[i].x) < 1e-5);
    assert_true(fabs(src->y - b.v[i].y) < 1e-5);
    assert_true(fabs(src->z - b.v[i].z) < 1e-5);
  }
  free(b.v);
  free(a.v);

  /* A trim that keeps nothing fails (exit 1) and leaves no output. */
  remove(p);
  assert_int_equal(tn_test_tendon(&out, &err, "convert", TN_DEMO_CLIP, "--trim",
                                  "100:200", "-o", p, NULL),
                   1);
  assert_non_null(strstr(err, "tendon: "));
  assert_null(tn_test_read_file(p, NULL));
  free(out);
  free(err);
  free(p);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_convert_cmu_keeps_fk(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  char *src = tn_test_mocap_path("assimp/01_01.bvh");
  assert_non_null(src);
  char *dir = tn_test_tmpdir();
  char *p = NULL;
  p = join(dir, "01_01_xyz.bvh");
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "convert", src, "--order", "XYZ",
                                  "-o", p, NULL),
                   0);
  free(out);
  free(err);
  rows a = run_fk(src, NULL, NULL);
  rows b = run_fk(p, NULL, NULL);
  assert_int_equal(a.n, 2752 * 38);
  /* File units are 1/0.45 inch; 1e-4 units is 6 micrometres. */
  double d = max_diff(&a, &b);
  if (d >= 1e-4)
    fprintf(stderr, "max fk difference %g\n", d);
  assert_true(d < 1e-4);
  free(a.v);
  free(b.v);
  free(p);
  free(src);
  tn_test_rmdir(dir);
  free(dir);
}

/* ---- errors --------------------------------------------------------------- */

static void test_bad_file(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  struct {
    const char *text;
    const char *where; /* ":LINE:COL: error: " expected after the path */
  } cases[] = {
      {"HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 x\n", ":4:"},
      {"", ":1:"},
      {"HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 2 Xrotation Yrotation "
       "Zrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0\n",
       ":"},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    char name[32];
    snprintf(name, sizeof name, "bad%zu.bvh", i);
    char *p = write_tmp(dir, name, cases[i].text);
    const char *cmds[] = {"info", "fk", "convert"};
    for (int c = 0; c < 3; c++) {
      char *out = NULL, *err = NULL;
      int rc = tn_test_tendon(&out, &err, cmds[c], p, NULL);
      assert_int_equal(rc, 1);
      char want[512];
      snprintf(want, sizeof want, "tendon: %s%s", p, cases[i].where);
      if (!strstr(err, want) || !strstr(err, ": error: ")) {
        fprintf(stderr, "%s %s: stderr was:\n%s\n", cmds[c], name, err);
        fail();
      }
      free(out);
      free(err);
    }
    free(p);
  }
  /* The first case names the line and column exactly: line 4, col 14 is
   * the 'x'. */
  char *p = NULL;
  p = join(dir, "bad0.bvh");
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "info", p, NULL), 1);
  char want[512];
  snprintf(want, sizeof want, "tendon: %s:4:14: error: ", p);
  assert_non_null(strstr(err, want));
  free(out);
  free(err);
  free(p);
  /* A missing file fails with a message naming it. */
  p = join(dir, "absent.bvh");
  assert_int_equal(tn_test_tendon(&out, &err, "fk", p, NULL), 1);
  assert_non_null(strstr(err, "tendon: "));
  assert_non_null(strstr(err, "absent.bvh"));
  free(out);
  free(err);
  free(p);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_usage_errors(void **state) {
  (void)state;
  const char *demo = TN_DEMO_CLIP;
  const char *bad[][8] = {
      {"info", NULL},
      {"info", demo, "--bogus", NULL},
      {"info", demo, demo, NULL},
      {"info", demo, "--unit", "parsec", NULL},
      {"info", demo, "--unit", "-1", NULL},
      {"info", demo, "--root-offset", "sideways", NULL},
      {"info", demo, "--unit", NULL},
      {"fk", NULL},
      {"fk", demo, "--format", "xml", NULL},
      {"fk", demo, "--frames", "abc", NULL},
      {"fk", demo, "--frames", "5:2", NULL},
      {"fk", demo, "--frames", "0:9999", NULL},
      {"fk", demo, "--frames", "1.5:3", NULL},
      {"fk", demo, "--joints", "Nobody", NULL},
      {"fk", demo, "--joints", "Hips,,Spine", NULL},
      {"convert", NULL},
      {"convert", demo, "--order", "ABC", NULL},
      {"convert", demo, "--fps", "-30", NULL},
      {"convert", demo, "--fps", "fast", NULL},
      {"convert", demo, "--scale", "0", NULL},
      {"convert", demo, "--trim", "3:1", NULL},
      {"convert", demo, "--precision", "40", NULL},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, bad[i][0], bad[i][1], bad[i][2],
                            bad[i][3], bad[i][4], NULL);
    if (rc != 2 || strncmp(err, "tendon: ", 8) != 0) {
      fprintf(stderr, "case %zu (%s %s %s): rc %d, stderr:\n%s\n", i, bad[i][0],
              bad[i][2] ? bad[i][2] : "", bad[i][3] ? bad[i][3] : "", rc, err);
      fail();
    }
    free(out);
    free(err);
  }
  /* --help on each command succeeds and documents its options. */
  const char *helps[][2] = {{"info", "--json"}, {"fk", "exclusive"},
                            {"convert", "--order"}};
  for (int i = 0; i < 3; i++) {
    char *out = NULL, *err = NULL;
    assert_int_equal(tn_test_tendon(&out, &err, helps[i][0], "--help", NULL), 0);
    assert_non_null(strstr(out, "usage: tendon "));
    assert_non_null(strstr(out, helps[i][1]));
    free(out);
    free(err);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_info_demo),
      cmocka_unit_test(test_info_forced_options),
      cmocka_unit_test(test_stdin),
      cmocka_unit_test(test_info_cmu_01_01),
      cmocka_unit_test(test_fk_demo_frame0_by_hand),
      cmocka_unit_test(test_fk_frames_and_joints),
      cmocka_unit_test(test_fk_tiny_root_modes),
      cmocka_unit_test(test_convert_order_keeps_fk),
      cmocka_unit_test(test_convert_scale_fps_trim),
      cmocka_unit_test(test_convert_cmu_keeps_fk),
      cmocka_unit_test(test_bad_file),
      cmocka_unit_test(test_usage_errors),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
