/* `tendon ik` end to end: a planar two-link rig written by the test, targets
 * from the closed form, every solver, bad targets files and usage errors. */
#include "testutil.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *rig_yaml =
    "name: planar\n"
    "joints:\n"
    "  - name: base\n"
    "    type: fixed\n"
    "  - name: shoulder\n"
    "    parent: base\n"
    "    axis: z\n"
    "    limits: { min: -180, max: 180, vel: 100, acc: 500 }\n"
    "  - name: elbow\n"
    "    parent: shoulder\n"
    "    offset: [0.3, 0, 0]\n"
    "    axis: z\n"
    "    rest: 90\n"
    "    limits: { min: 1, max: 179, vel: 100, acc: 500 }\n"
    "retarget:\n"
    "  ik:\n"
    "    - { chain: [shoulder, elbow], effector: [0.25, 0, 0], target: l_hand,\n"
    "        base: l_upper_arm, scale: auto, weight: 1 }\n";

typedef struct fixture {
  char *dir, rig[512], targets[512], out[512];
} fixture;

static int setup(void **state) {
  fixture *f = calloc(1, sizeof *f);
  f->dir = tn_test_tmpdir();
  snprintf(f->rig, sizeof f->rig, "%s/planar.yaml", f->dir);
  snprintf(f->targets, sizeof f->targets, "%s/t.csv", f->dir);
  snprintf(f->out, sizeof f->out, "%s/out.csv", f->dir);
  assert_int_equal(tn_test_write_file(f->rig, rig_yaml, strlen(rig_yaml)), 0);
  *state = f;
  return 0;
}

static int teardown(void **state) {
  fixture *f = *state;
  tn_test_rmdir(f->dir);
  free(f->dir);
  free(f);
  return 0;
}

/* Closed form of the planar arm (links 0.30 and 0.25, elbow in (0, pi)). */
static void closed_form(double x, double y, double *t1, double *t2) {
  double c2 = (x * x + y * y - 0.09 - 0.0625) / (2 * 0.3 * 0.25);
  *t2 = acos(c2);
  *t1 = atan2(y, x) - atan2(0.25 * sin(*t2), 0.3 + 0.25 * cos(*t2));
}

static void test_every_solver_matches_closed_form(void **state) {
  fixture *f = *state;
  double xs[8], ys[8];
  char csv[1024] = "x,y,z\n";
  for (int i = 0; i < 8; i++) {
    double a1 = -2.5 + 0.7 * i, a2 = 0.4 + 0.3 * i;
    xs[i] = 0.3 * cos(a1) + 0.25 * cos(a1 + a2);
    ys[i] = 0.3 * sin(a1) + 0.25 * sin(a1 + a2);
    char line[128];
    snprintf(line, sizeof line, "%.12f,%.12f,0\n", xs[i], ys[i]);
    strcat(csv, line);
  }
  assert_int_equal(tn_test_write_file(f->targets, csv, strlen(csv)), 0);
  const char *solvers[] = {"analytic", "ccd", "jt", "pinv", "dls", "gd", "fabrik"};
  for (int s = 0; s < 7; s++) {
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, "ik", "--rig", f->rig, "--chain", "l_hand",
                            "--targets", f->targets, "--solver", solvers[s],
                            "--max-iter", "5000", "-o", f->out, NULL);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(err, "8/8 solved"));
    size_t len;
    char *res = tn_test_read_file(f->out, &len);
    assert_non_null(res);
    char *line = strtok(res, "\n");
    assert_string_equal(line, "shoulder,elbow,err_pos_m,err_rot_rad,iterations,ok");
    for (int i = 0; i < 8; i++) {
      line = strtok(NULL, "\n");
      assert_non_null(line);
      double q1, q2, ep, er;
      int it, ok;
      assert_int_equal(sscanf(line, "%lf,%lf,%lf,%lf,%d,%d", &q1, &q2, &ep, &er, &it, &ok), 6);
      double c1, c2;
      closed_form(xs[i], ys[i], &c1, &c2);
      double d1 = fmod(q1 * M_PI / 180 - c1 + 3 * M_PI, 2 * M_PI) - M_PI;
      assert_true(fabs(d1) < 1e-3);
      assert_true(fabs(q2 * M_PI / 180 - c2) < 1e-3);
      assert_int_equal(ok, 1);
      assert_true(ep <= 1e-5);
    }
    free(res);
    free(out);
    free(err);
  }
}

static void test_unreachable_row_is_reported_not_fatal(void **state) {
  fixture *f = *state;
  const char *csv = "2.0,0,0\n0.3,0.25,0\n";
  assert_int_equal(tn_test_write_file(f->targets, csv, strlen(csv)), 0);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "ik", "--rig", f->rig, "--chain", "elbow",
                          "--targets", f->targets, NULL);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(err, "1/2 solved"));
  /* Stretched toward (2, 0): shoulder 0, elbow at its 1-degree limit. */
  double q1, q2, ep;
  const char *row = strchr(out, '\n') + 1;
  assert_int_equal(sscanf(row, "%lf,%lf,%lf", &q1, &q2, &ep), 3);
  assert_true(fabs(q2 - 1.0) < 1e-6);
  assert_true(fabs(q1) < 1.0);
  assert_true(fabs(ep - (2.0 - 0.55)) < 1e-3);
  free(out);
  free(err);
}

static void test_bad_inputs(void **state) {
  fixture *f = *state;
  struct {
    const char *csv, *msg;
  } bad[] = {
      {"0.1,0.2\n", "t.csv:1:1: error: expected 3 or 7 values, found 2"},
      {"0.1,x,0\n", "t.csv:1:5: error: expected a number"},
      {"0.1,0.2,0\n0.1;0.2,0\n", "t.csv:2:4: error: expected ',' or end of line"},
      {"0.1,0.2,0,0,0,0,0\n", "t.csv:1:1: error: orientation quaternion is zero"},
      {"1,2,3,1,0,0,0,5\n", "t.csv:1:15: error: expected 3 or 7 values"},
      {"x,y,z\n", "error: no targets"},
      {"nan,0,0\n", "t.csv:1:1: error: expected a number"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    assert_int_equal(tn_test_write_file(f->targets, bad[i].csv, strlen(bad[i].csv)), 0);
    char *err = NULL;
    int rc = tn_test_tendon(NULL, &err, "ik", "--rig", f->rig, "--chain", "l_hand",
                            "--targets", f->targets, NULL);
    if (rc != 1 || !strstr(err, bad[i].msg))
      fprintf(stderr, "case %zu: rc %d, stderr: %s", i, rc, err);
    assert_int_equal(rc, 1);
    assert_non_null(strstr(err, bad[i].msg));
    free(err);
  }
  char *err = NULL;
  /* /dev/zero would read as endless blank lines: refused unread (the
   * 120 s harness timeout would catch a loop). */
  assert_int_equal(tn_test_tendon(NULL, &err, "ik", "--rig", f->rig, "--chain",
                                  "l_hand", "--targets", "/dev/zero", NULL),
                   1);
  assert_non_null(strstr(err, "tendon: /dev/zero: error: is a device or a "
                              "folder, not a file"));
  free(err);
  assert_int_equal(tn_test_tendon(NULL, &err, "ik", "--rig", f->rig, "--chain", "nose",
                                  "--targets", f->targets, NULL), 1);
  assert_non_null(strstr(err, "has no IK group 'nose' (it has: l_hand)"));
  free(err);
  assert_int_equal(tn_test_tendon(NULL, NULL, "ik", "--rig", f->rig, NULL), 2);
  assert_int_equal(tn_test_tendon(NULL, NULL, "ik", "--rig", f->rig, "--chain", "l_hand",
                                  "--targets", f->targets, "--solver", "magic", NULL), 2);
  assert_int_equal(tn_test_tendon(NULL, NULL, "ik", "--rig", f->rig, "--chain", "l_hand",
                                  "--targets", f->targets, "--tol-mm", "-1", NULL), 2);
  /* FABRIK takes no orientation targets: it says so once, solves the
   * positions, and reports the orientation error left. Target (0.3, 0.25)
   * is reached with shoulder 0, elbow 90 deg, so the tip frame is turned 90
   * deg about Z: against an identity orientation the error is pi/2. */
  const char *pose = "0.3,0.25,0,1,0,0,0\n0.3,0.25,0,0.70710678,0,0,0.70710678\n";
  assert_int_equal(tn_test_write_file(f->targets, pose, strlen(pose)), 0);
  char *out = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "ik", "--rig", f->rig, "--chain", "l_hand",
                                  "--targets", f->targets, "--solver", "fabrik", NULL), 0);
  assert_non_null(strstr(err, "takes position targets only"));
  double q1, q2, ep, er;
  const char *row = strchr(out, '\n') + 1;
  assert_int_equal(sscanf(row, "%lf,%lf,%lf,%lf", &q1, &q2, &ep, &er), 4);
  assert_true(ep <= 1e-5 && fabs(er - M_PI / 2) < 1e-3);
  row = strchr(row, '\n') + 1;
  assert_int_equal(sscanf(row, "%lf,%lf,%lf,%lf", &q1, &q2, &ep, &er), 4);
  assert_true(ep <= 1e-5 && er < 1e-3); /* the 90-degree target is met */
  free(out);
  free(err);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test_setup_teardown(test_every_solver_matches_closed_form, setup, teardown),
      cmocka_unit_test_setup_teardown(test_unreachable_row_is_reported_not_fatal, setup, teardown),
      cmocka_unit_test_setup_teardown(test_bad_inputs, setup, teardown),
  };
  return cmocka_run_group_tests_name("cli_ik", tests, NULL, NULL);
}
