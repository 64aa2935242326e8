/* `tendon rig check|show|detect` run as a program: exit codes, the error
 * format on stderr, and JSON values checked by hand against the YAML of
 * config/rigs/bust.yaml. */
#include "testutil.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *src_path(const char *rel) {
  const char *s = tn_test_source_dir();
  size_t n = strlen(s) + strlen(rel) + 2;
  char *p = malloc(n);
  snprintf(p, n, "%s/%s", s, rel);
  return p;
}

static void test_check_ok(void **state) {
  (void)state;
  static const char *const rigs[] = {"bust", "humanoid", "two_arm", "head",
                                     "so_arm"};
  for (int i = 0; i < 5; i++) {
    char rel[64];
    snprintf(rel, sizeof rel, "config/rigs/%s.yaml", rigs[i]);
    char *p = src_path(rel);
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, "rig", "check", p, NULL);
    if (rc)
      fprintf(stderr, "%s", err);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, ": OK: rig '"));
    assert_non_null(strstr(out, rigs[i]));
    /* one line */
    assert_non_null(strchr(out, '\n'));
    assert_null(strchr(strchr(out, '\n') + 1, '\n'));
    assert_string_equal(err, "");
    free(out);
    free(err);
    free(p);
  }
  char *p = src_path("config/rigs/bust.yaml");
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "check", p, NULL), 0);
  assert_non_null(strstr(out, "12 joints (11 revolute), 11 retargeted, 0 IK "
                              "groups, 1 devices, 11 channels, 50 Hz"));
  free(out);
  free(err);
  free(p);
}

static void test_check_errors(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char path[512];
  snprintf(path, sizeof path, "%s/bad.yaml", dir);
  const char *text = "name: bad\n"
                     "rate_hz: fast\n"
                     "joints:\n"
                     "  - name: neck\n"
                     "    axis: y\n"
                     "    limts: {min: -10, max: 10}\n"
                     "devices:\n"
                     "  - {name: d, driver: maestor, uri: sim}\n";
  assert_int_equal(tn_test_write_file(path, text, strlen(text)), 0);
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "check", path, NULL), 1);
  assert_string_equal(out, "");
  char want[4096];
  snprintf(want, sizeof want,
           "tendon: %s:2:10: error: 'rate_hz' must be a number, not 'fast'\n"
           "tendon: %s:4:5: error: revolute joint 'neck' needs 'limits' {min, "
           "max} in degrees\n"
           "tendon: %s:6:5: error: unknown key 'limts' in joint 'neck'; did "
           "you mean 'limits'?\n"
           "tendon: %s:8:23: error: unknown driver 'maestor'; did you mean "
           "'maestro'?\n"
           "tendon: %s: 4 errors\n",
           path, path, path, path, path);
  assert_string_equal(err, want);
  free(out);
  free(err);

  /* A file that does not exist, and usage errors. */
  assert_int_equal(
      tn_test_tendon(&out, &err, "rig", "check", "/nonexistent/x.yaml", NULL),
      1);
  assert_non_null(strstr(err, "tendon: /nonexistent/x.yaml: "));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "rig", NULL), 2);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "frobnicate", path, NULL),
                   2);
  assert_non_null(strstr(err, "unknown rig command 'frobnicate'"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "check", NULL), 2);
  free(out);
  free(err);
  assert_int_equal(
      tn_test_tendon(&out, &err, "rig", "check", "--bogus", path, NULL), 2);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "--help", NULL), 0);
  assert_non_null(strstr(out, "tendon rig check FILE"));
  free(out);
  free(err);
  tn_test_rmdir(dir);
  free(dir);
}

/* Whitespace-insensitive search, so the test does not depend on layout. */
static char *squeeze(const char *s) {
  char *r = malloc(strlen(s) + 1);
  size_t k = 0;
  for (; *s; s++)
    if (*s != ' ' && *s != '\n')
      r[k++] = *s;
  r[k] = '\0';
  return r;
}

static int has(const char *json, const char *frag) {
  char *a = squeeze(json), *b = squeeze(frag);
  int r = strstr(a, b) != NULL;
  if (!r)
    fprintf(stderr, "not found: %s\n", frag);
  free(a);
  free(b);
  return r;
}

static void test_show_json(void **state) {
  (void)state;
  char *p = src_path("config/rigs/bust.yaml");
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "show", p, "--json", NULL),
                   0);
  /* Values as bust.yaml writes them. */
  assert_true(has(out, "\"name\": \"bust\""));
  assert_true(has(out, "\"rate_hz\": 50"));
  /* waist: parent base, axis y, limits -60..60, vel 120, acc 600 */
  assert_true(has(out, "{\"name\": \"waist\", \"parent\": \"base\", \"type\": "
                       "\"revolute\", \"offset_m\": [0, 0.08, 0], \"axis\": "
                       "[0, 1, 0], \"limits\": {\"min_deg\": -60, "
                       "\"max_deg\": 60, \"vel_deg_s\": 120, \"acc_deg_s2\": "
                       "600, \"track_deg\": 20}, \"rest_deg\": 0}"));
  /* neck_roll: axis z, -25..25 */
  assert_true(has(out, "\"name\": \"neck_roll\", \"parent\": \"neck_tilt\""));
  assert_true(has(out, "\"axis\": [0, 0, 1], \"limits\": {\"min_deg\": -25, "
                       "\"max_deg\": 25, \"vel_deg_s\": 200, \"acc_deg_s2\": "
                       "1500, \"track_deg\": 20}"));
  assert_true(has(out, "{\"name\": \"base\", \"parent\": null, \"type\": "
                       "\"fixed\""));
  assert_true(has(out, "{\"joint\": \"neck_pan\", \"bones\": [\"head\"], "
                       "\"relative_to\": \"chest\", \"component\": "
                       "\"euler:YXZ:0\", \"gain\": 1, \"offset_deg\": 0}"));
  assert_true(has(out, "{\"joint\": \"torso_lean\", \"bones\": [\"chest\"], "
                       "\"relative_to\": \"hips\", \"component\": "
                       "\"euler:YXZ:1\", \"gain\": 0.8"));
  assert_true(has(out, "{\"name\": \"maestro\", \"driver\": \"maestro\", "
                       "\"uri\": \"serial:/dev/ttyACM0\", \"options\": "
                       "{\"model\": \"mini12\", \"protocol\": \"compact\"}}"));
  assert_true(has(out, "{\"joint\": \"waist\", \"device\": \"maestro\", "
                       "\"channel\": 0, \"zero\": 6000, \"units_per_deg\": 30, "
                       "\"min\": 3968, \"max\": 8000, \"park\": 6000, "
                       "\"park_deg\": 0}"));
  /* park: the file sets none, so the rest angle (0) encoded: the zero */
  assert_true(has(out, "{\"joint\": \"r_elbow\", \"device\": \"maestro\", "
                       "\"channel\": 10, \"zero\": 4200, \"units_per_deg\": "
                       "-38, \"min\": 3968, \"max\": 8000, \"park\": 4200, "
                       "\"park_deg\": 0}"));
  assert_true(has(out, "\"safety\": {\"soft_start_s\": 3, \"stop\": "
                       "\"ramp_to_rest\", \"watchdog_ms\": 200, \"on_fault\": "
                       "\"stop\", \"max_errors\": 3, \"error_rate\": 0.05, "
                       "\"error_window_s\": 1, \"tracking_deg\": 20, "
                       "\"tracking_s\": 0.25, \"park_s\": 0.5}"));
  /* Balanced braces and brackets: a cheap well-formedness check. */
  int br = 0, sq = 0;
  for (const char *c = out; *c; c++) {
    br += (*c == '{') - (*c == '}');
    sq += (*c == '[') - (*c == ']');
    assert_true(br >= 0 && sq >= 0);
  }
  assert_int_equal(br, 0);
  assert_int_equal(sq, 0);
  free(out);
  free(err);
  /* The text form too. */
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "show", p, NULL), 0);
  assert_non_null(strstr(out, "rig bust: 11-servo upper-body bust"));
  assert_non_null(strstr(out, "maestro ch 0 zero 6000, 30 units/deg, range "
                              "3968..8000"));
  free(out);
  free(err);
  free(p);
}

static void test_detect(void **state) {
  (void)state;
  char *dir = src_path("config/skeletons");
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "rig", "detect", TN_DEMO_CLIP,
                          "--skeletons", dir, "--json", NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_true(has(out, "\"map\": \"cmu_mb\", \"found\": 17"));
  assert_true(has(out, "\"l_forearm\": \"LeftForeArm\""));
  assert_true(has(out, "\"l_clavicle\": null"));
  assert_true(has(out, "{\"map\": \"mixamo\", \"found\": 16}"));
  free(out);
  free(err);
  /* --source-map forces one map. */
  char *daz = src_path("config/skeletons/daz.yaml");
  rc = tn_test_tendon(&out, &err, "rig", "detect", TN_DEMO_CLIP, "--source-map",
                      daz, NULL);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(err, "no skeleton map fits"));
  free(out);
  free(err);
  free(daz);
  free(dir);
}

/* rig check takes the link layer's word on URIs: what a link opens passes
 * (null:, parity, stop bits, latency_ms), the planned schemes are refused
 * as not implemented, and limits too small to stream are refused with
 * their position, by the streamer's rule; the same file fails `play` the
 * same way instead of starting a soft start that never ends. */
static void test_check_links_and_limits(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char path[512];
  snprintf(path, sizeof path, "%s/links.yaml", dir);
  const char *good =
      "name: links\n"
      "joints:\n"
      "  - {name: a, axis: y, limits: {min: -10, max: 10}}\n"
      "  - {name: b, parent: a, axis: y, limits: {min: -10, max: 10}}\n"
      "  - {name: c, parent: b, axis: y, limits: {min: -10, max: 10}}\n"
      "devices:\n"
      "  - {name: d1, driver: ssc32, uri: 'null:?baud=115200'}\n"
      "  - {name: d2, driver: feetech, uri: "
      "'serial:/dev/ttyUSB0?baud=1000000&parity=even&stop=2'}\n"
      "  - {name: d3, driver: lx16a, uri: "
      "'tcp:127.0.0.1:4000?baud=115200&latency_ms=3'}\n"
      "channels:\n"
      "  a: {device: d1, channel: 0, zero: 1500, units_per_deg: 10, min: 500, "
      "max: 2500}\n"
      "  b: {device: d2, channel: 1, zero: 2048, units_per_deg: 11.378, min: "
      "0, max: 4095}\n"
      "  c: {device: d3, channel: 1, zero: 500, units_per_deg: 4.1667, min: "
      "0, max: 1000}\n";
  assert_int_equal(tn_test_write_file(path, good, strlen(good)), 0);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "rig", "check", path, NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(out, ": OK: rig 'links'"));
  assert_string_equal(err, "");
  free(out);
  free(err);

  const char *bad =
      "name: bad\n"                                                      /* 1 */
      "joints:\n"                                                        /* 2 */
      "  - {name: a, axis: y, limits: {min: -90, max: 90, vel: 1e-9}}\n" /* 3 */
      "devices:\n"                                                       /* 4 */
      "  - {name: d, driver: cia402, uri: 'can:can0'}\n";                /* 5 */
  assert_int_equal(tn_test_write_file(path, bad, strlen(bad)), 0);
  assert_int_equal(tn_test_tendon(&out, &err, "rig", "check", path, NULL), 1);
  assert_string_equal(out, "");
  char want[1024];
  snprintf(want, sizeof want,
           "tendon: %s:3:57: error: limits of joint 'a' are too small to "
           "stream: ",
           path);
  assert_non_null(strstr(err, want));
  assert_non_null(strstr(err, "raise 'vel'\n"));
  snprintf(want, sizeof want,
           "tendon: %s:5:36: error: bad URI 'can:can0': link scheme 'can' is "
           "not implemented yet (known: serial, tcp, ",
           path);
  assert_non_null(strstr(err, want));
  snprintf(want, sizeof want, "tendon: %s: 2 errors\n", path);
  assert_non_null(strstr(err, want));
  free(out);
  free(err);

  /* play refuses the same file at load, before any soft start. */
  const char *slow =
      "name: slow\n"
      "joints:\n"
      "  - {name: a, axis: y, limits: {min: -90, max: 90, vel: 1e-9}}\n"
      "devices:\n"
      "  - {name: d, driver: maestro, uri: sim}\n"
      "channels:\n"
      "  a: {channel: 0, zero: 6000, units_per_deg: 40, min: 2000, max: "
      "10000}\n";
  assert_int_equal(tn_test_write_file(path, slow, strlen(slow)), 0);
  rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", path, "--sim",
                      NULL);
  assert_int_equal(rc, 1);
  snprintf(want, sizeof want,
           "%s:3:57: error: limits of joint 'a' are too "
           "small to stream",
           path);
  assert_non_null(strstr(err, want));
  free(out);
  free(err);
  tn_test_rmdir(dir);
  free(dir);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_check_ok),
      cmocka_unit_test(test_check_errors),
      cmocka_unit_test(test_check_links_and_limits),
      cmocka_unit_test(test_show_json),
      cmocka_unit_test(test_detect),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
