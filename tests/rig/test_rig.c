/* rig: the rig file loader (every error class with its line and column, all
 * errors in one pass, did-you-mean, units), the example rigs, the skeleton
 * naming maps and their detection on every shared BVH. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/diag.h"
#include "core/err.h"
#include "hw/link.h"
#include "hw/safety.h"
#include "motion/bvh.h"
#include "motion/retarget.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180.0)

static char *src_path(const char *rel) {
  const char *s = tn_test_source_dir();
  size_t n = strlen(s) + strlen(rel) + 2;
  char *p = malloc(n);
  snprintf(p, n, "%s/%s", s, rel);
  return p;
}

static int load_text(const char *text, tn_diag *d, tn_rig **r) {
  return tn_rig_load_mem(text, strlen(text), "t.yaml", d, r);
}

/* True when d holds an error at line:col whose text contains frag. */
static int has_error(const tn_diag *d, int line, int col, const char *frag) {
  for (int i = 0; i < d->n; i++)
    if (d->msgs[i].level == TN_DIAG_ERROR && d->msgs[i].line == line &&
        d->msgs[i].col == col && strstr(d->msgs[i].text, frag))
      return 1;
  return 0;
}

static void dump(const tn_diag *d) {
  tn_diag_print(d, stderr, "  got: ");
}

/* ---- the example rigs ------------------------------------------------------
 */

static const char *const example_rigs[] = {"bust", "humanoid", "two_arm",
                                           "head", "so_arm"};

static void test_examples_load_clean(void **state) {
  (void)state;
  for (size_t i = 0; i < sizeof example_rigs / sizeof *example_rigs; i++) {
    char rel[64];
    snprintf(rel, sizeof rel, "config/rigs/%s.yaml", example_rigs[i]);
    char *p = src_path(rel);
    tn_diag d;
    tn_diag_init(&d);
    tn_rig *r = NULL;
    int rc = tn_rig_load_file(p, &d, &r);
    if (rc || d.n)
      dump(&d);
    assert_int_equal(rc, 0);
    assert_int_equal(d.n, 0); /* no warnings either */
    assert_string_equal(r->name, example_rigs[i]);
    assert_true(r->n_devices >= 1);
    /* Every revolute joint is driven and retargeted; limits contain rest;
     * parents come first. */
    int revolute = 0;
    for (int j = 0; j < r->n_joints; j++) {
      const tn_rig_joint *jj = &r->joints[j];
      assert_true(jj->parent < j);
      if (jj->type != TN_RIG_REVOLUTE)
        continue;
      revolute++;
      assert_non_null(tn_rig_joint_channel(r, j));
      assert_true(jj->min_rad <= jj->rest_rad && jj->rest_rad <= jj->max_rad);
      double n = sqrt(jj->axis.x * jj->axis.x + jj->axis.y * jj->axis.y +
                      jj->axis.z * jj->axis.z);
      assert_true(fabs(n - 1) < 1e-12);
    }
    assert_int_equal(r->n_channels, revolute);
    assert_int_equal(r->n_maps, revolute);
    /* The retargeter accepts the converted rig. */
    int bad = -2;
    assert_int_equal(tn_retarget_rig_check(tn_rig_retarget(r), &bad), 0);
    tn_rig_free(r);
    tn_diag_free(&d);
    free(p);
  }
}

static void test_bust_values(void **state) {
  (void)state;
  char *p = src_path("config/rigs/bust.yaml");
  tn_rig *r;
  assert_int_equal(tn_rig_load_file(p, NULL, &r), 0);
  free(p);
  assert_int_equal(r->n_joints, 12);
  assert_true(r->rate_hz == 50);
  int w = tn_rig_find_joint(r, "waist");
  assert_true(w >= 0);
  const tn_rig_joint *j = &r->joints[w];
  assert_string_equal(r->joints[j->parent].name, "base");
  assert_true(fabs(j->min_rad - -60 * DEG) < 1e-12);
  assert_true(fabs(j->max_rad - 60 * DEG) < 1e-12);
  assert_true(fabs(j->vel_rad_s - 120 * DEG) < 1e-12);
  assert_true(fabs(j->acc_rad_s2 - 600 * DEG) < 1e-12);
  assert_true(fabs(j->offset.y - 0.08) < 1e-15);
  assert_true(j->axis.y == 1 && j->axis.x == 0 && j->axis.z == 0);
  const tn_rig_channel *c = tn_rig_joint_channel(r, w);
  assert_non_null(c);
  assert_int_equal(c->channel, 0);
  assert_true(c->zero == 6000 && c->min == 3968 && c->max == 8000);
  /* 30 units per degree is 30 * 180 / pi per radian. */
  assert_true(fabs(c->units_per_rad - 30 / DEG) < 1e-9);
  /* The retarget view: neck_pan follows the head relative to the chest, the
   * first angle of a YXZ decomposition. */
  int np = tn_rig_find_joint(r, "neck_pan");
  const tn_retarget_rig *rt = tn_rig_retarget(r);
  int found = 0;
  for (int i = 0; i < rt->n_maps; i++)
    if (rt->maps[i].joint == np) {
      found = 1;
      assert_int_equal(rt->maps[i].bones[0], TN_BONE_HEAD);
      assert_int_equal(rt->maps[i].reference, TN_BONE_CHEST);
      assert_int_equal(rt->maps[i].component, TN_RT_EULER);
      assert_int_equal(rt->maps[i].euler_order, TN_EULER_YXZ);
      assert_int_equal(rt->maps[i].euler_index, 0);
    }
  assert_true(found);
  assert_string_equal(rt->joints[np].name, "neck_pan");
  assert_true(rt->rate_hz == 50);
  tn_hw_device_config cfg;
  assert_int_equal(tn_rig_device_config(r, 0, &cfg), 0);
  assert_string_equal(cfg.driver, "maestro");
  assert_string_equal(cfg.uri, "serial:/dev/ttyACM0");
  assert_string_equal(tn_hw_config_option(&cfg, "model"), "mini12");
  assert_string_equal(tn_hw_config_option(&cfg, "protocol"), "compact");
  assert_int_equal(cfg.n_options, 2);
  assert_int_equal(tn_rig_device_config(r, 1, &cfg), TN_EINVAL);
  assert_int_equal(r->safety.stop, TN_RIG_STOP_RAMP_TO_REST);
  assert_int_equal(r->safety.watchdog_ms, 200);
  assert_true(r->safety.soft_start_s == 3);
  tn_rig_free(r);
}

/* ---- units, defaults, ordering ----------------------------------------------
 */

static void test_units_defaults_and_order(void **state) {
  (void)state;
  /* Child listed before its parent; a diagonal axis; defaults for vel/acc,
   * rest, rate_hz and safety; a hex channel number; weights. */
  const char *text = "name: t\n"
                     "joints:\n"
                     "  - name: tip\n"
                     "    parent: root\n"
                     "    offset: [0.1, 0.2, 0.3]\n"
                     "    axis: [1, 1, 0]\n"
                     "    limits: {min: -45, max: 90}\n"
                     "    rest: 30\n"
                     "  - name: root\n"
                     "    axis: -z\n"
                     "    limits: {min: -10, max: 10}\n"
                     "devices:\n"
                     "  - {name: d, driver: dynamixel, uri: "
                     "'serial:/dev/ttyUSB0?baud=1000000'}\n"
                     "channels:\n"
                     "  tip: {channel: 0x10, zero: 2048, units_per_deg: "
                     "-11.378, min: 0, max: 4095}\n"
                     "retarget:\n"
                     "  joints:\n"
                     "    tip: {bone: [spine, chest], weights: [0.5, 1]}\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  int rc = load_text(text, &d, &r);
  if (rc)
    dump(&d);
  assert_int_equal(rc, 0);
  assert_string_equal(r->joints[0].name, "root");
  assert_string_equal(r->joints[1].name, "tip");
  assert_int_equal(r->joints[1].parent, 0);
  assert_int_equal(r->joints[0].parent, -1);
  assert_true(r->joints[0].axis.z == -1);
  assert_true(fabs(r->joints[1].axis.x - sqrt(0.5)) < 1e-15);
  assert_true(fabs(r->joints[1].axis.y - sqrt(0.5)) < 1e-15);
  assert_true(fabs(r->joints[1].rest_rad - 30 * DEG) < 1e-15);
  assert_true(fabs(r->joints[1].vel_rad_s - 300 * DEG) < 1e-12);
  assert_true(fabs(r->joints[1].acc_rad_s2 - 3000 * DEG) < 1e-9);
  assert_true(r->joints[1].offset.z == 0.3);
  assert_true(r->rate_hz == 50);
  assert_true(r->safety.soft_start_s == 2);
  assert_int_equal(r->safety.stop, TN_RIG_STOP_RAMP_TO_REST);
  assert_int_equal(r->safety.watchdog_ms, 250);
  assert_int_equal(r->safety.on_fault, TN_RIG_FAULT_STOP);
  assert_int_equal(r->safety.max_errors, 3);
  /* The channel's joint index follows the sort; one device is implied. */
  assert_int_equal(r->n_channels, 1);
  assert_int_equal(r->channels[0].joint, 1);
  assert_int_equal(r->channels[0].device, 0);
  assert_int_equal(r->channels[0].channel, 16);
  assert_int_equal(r->maps[0].joint, 1);
  assert_int_equal(r->maps[0].n_sources, 2);
  assert_int_equal(r->maps[0].sources[1], TN_BONE_CHEST);
  assert_true(r->maps[0].weights[0] == 0.5);
  assert_int_equal(r->maps[0].relative_to, TN_BONE_NONE);
  assert_int_equal(r->maps[0].component, TN_RIG_TWIST);
  assert_true(r->maps[0].gain == 1);
  const tn_retarget_rig *rt = tn_rig_retarget(r);
  assert_int_equal(rt->n_joints, 2);
  assert_int_equal(rt->maps[0].joint, 1);
  assert_int_equal(rt->joints[1].parent, 0);
  assert_true(rt->joints[1].min == r->joints[1].min_rad);
  tn_rig_free(r);
  tn_diag_free(&d);
}

static void test_ik_parsed(void **state) {
  (void)state;
  const char *text = "name: t\n"
                     "joints:\n"
                     "  - {name: a, axis: x, limits: {min: -90, max: 90}}\n"
                     "  - {name: b, parent: a, axis: x, limits: {min: -90, "
                     "max: 90}}\n"
                     "retarget:\n"
                     "  ik:\n"
                     "    - chain: [a, b]\n"
                     "      effector: [0, -0.12, 0]\n"
                     "      target: l_hand\n"
                     "      base: l_upper_arm\n"
                     "      scale: 0.5\n"
                     "      weight: 0.75\n"
                     "    - {chain: [b], target: r_hand, base: r_upper_arm}\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  int rc = load_text(text, &d, &r);
  if (rc)
    dump(&d);
  assert_int_equal(rc, 0);
  assert_int_equal(r->n_ik, 2);
  assert_int_equal(r->ik[0].n_chain, 2);
  assert_int_equal(r->ik[0].chain[0], tn_rig_find_joint(r, "a"));
  assert_int_equal(r->ik[0].chain[1], tn_rig_find_joint(r, "b"));
  assert_true(r->ik[0].effector.y == -0.12);
  assert_int_equal(r->ik[0].target_bone, TN_BONE_L_HAND);
  assert_int_equal(r->ik[0].base_bone, TN_BONE_L_UPPER_ARM);
  assert_int_equal(r->ik[0].scale_auto, 0);
  assert_true(r->ik[0].scale == 0.5 && r->ik[0].weight == 0.75);
  assert_int_equal(r->ik[1].scale_auto, 1);
  assert_true(r->ik[1].weight == 1);
  tn_rig_free(r);
  tn_diag_free(&d);
}

static void test_aliases(void **state) {
  (void)state;
  const char *text = "name: t\n"
                     "joints:\n"
                     "  - {name: a, axis: x, limits: &servo {min: -90, max: "
                     "90, vel: 100}}\n"
                     "  - {name: b, parent: a, axis: x, limits: *servo}\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  int rc = load_text(text, &d, &r);
  if (rc)
    dump(&d);
  assert_int_equal(rc, 0);
  assert_true(fabs(r->joints[1].max_rad - 90 * DEG) < 1e-12);
  assert_true(fabs(r->joints[1].vel_rad_s - 100 * DEG) < 1e-12);
  tn_rig_free(r);
  tn_diag_free(&d);
}

/* Single-quoted text is unescaped by the loader itself (libfyaml 0.7.12
 * leaks on runs of ''); check the YAML rules it implements. */
static void test_single_quoted(void **state) {
  (void)state;
  const char *text = "name: 'quote''s'\n"
                     "description: 'it''s a ''''''''bust''''''''\n"
                     "  folded  \n"
                     "\n"
                     "  line'\n"
                     "joints:\n"
                     "  - {name: 'a''''''''b', axis: y, limits: {min: -1, "
                     "max: 1}}\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  /* quote's is not a valid rig name, the rest loads */
  assert_int_equal(load_text(text, &d, &r), TN_EPARSE);
  assert_int_equal(d.n_errors, 2);
  assert_true(has_error(&d, 1, 7, "rig name must be"));
  assert_true(has_error(&d, 7, 12, "joint name must be"));
  tn_diag_free(&d);
  const char *ok = "name: t\n"
                   "description: 'it''s a ''''''''bust''''''''\n"
                   "  folded  \n"
                   "\n"
                   "  line'\n"
                   "joints:\n"
                   "  - {name: a, axis: y, limits: {min: -1, max: 1}}\n";
  tn_diag_init(&d);
  assert_int_equal(load_text(ok, &d, &r), 0);
  assert_string_equal(r->description, "it's a ''''bust'''' folded\nline");
  tn_rig_free(r);
  tn_diag_free(&d);
}

/* ---- every error class, with its position ----------------------------------
 */

typedef struct err_case {
  const char *name;
  const char *text;
  int line, col;
  const char *frag;
} err_case;

/* A valid base: a fixed root, one revolute joint, one device. Cases that
 * add sections start at line 11. */
#define BASE                                                                   \
  "name: t\n"                                    /* 1 */                       \
  "joints:\n"                                    /* 2 */                       \
  "  - name: base\n"                             /* 3 */                       \
  "    type: fixed\n"                            /* 4 */                       \
  "  - name: neck\n"                             /* 5 */                       \
  "    parent: base\n"                           /* 6 */                       \
  "    axis: y\n"                                /* 7 */                       \
  "    limits: {min: -10, max: 10}\n"            /* 8 */                       \
  "devices:\n"                                   /* 9 */                       \
  "  - {name: dev, driver: maestro, uri: sim}\n" /* 10 */

#define CH_OK                                                                  \
  "{device: dev, channel: 0, zero: 6000, units_per_deg: 40, min: 3968, max: "  \
  "8000}"

static const err_case cases[] = {
    /* YAML syntax, positions from libfyaml */
    {"syntax: unclosed flow", "name: t\njoints: [\n  {name: a\n", 4, 1, "flow"},
    {"syntax: duplicate key", "name: t\nname: u\n", 2, 1, "duplicate key"},
    {"syntax: bad indent", "name: t\njoints:\n  - name: a\n   axis: y\n", 4, 4,
     "did not find expected '-' indicator"},
    {"empty file", "", 1, 1, "empty file"},
    {"not UTF-8", "name: t\nrate_hz: \xb6\n", 2, 10,
     "byte 0xb6 is not UTF-8 text"},
    {"control character", "name: t\nrate_hz: 5\x01\n", 2, 11,
     "byte 0x01 is a control character"},
    {"tab", "name: t\njoints:\n\t- name: a\n", 3, 1,
     "byte 0x09 is a tab; rig files use spaces"},
    {"libfyaml crash guard", "? a:\t-\n", 1, 5, "is a tab"},
    {"libfyaml hang guard", "%A\xb6 1\n", 1, 3, "not UTF-8"},
    {"only a comment", "# nothing\n", 1, 1, "empty"},
    {"not a mapping", "- a\n- b\n", 1, 1, "this document is a sequence"},
    /* keys */
    {"unknown key, near miss", BASE "chanels: {}\n", 11, 1,
     "unknown key 'chanels' in the rig file; did you mean 'channels'?"},
    {"unknown key, no near miss", BASE "colour: red\n", 11, 1,
     "unknown key 'colour' in the rig file (expected: name, description"},
    {"unknown joint key",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, max: 1}\n    rets: 0\n",
     6, 5, "unknown key 'rets' in joint 'a'; did you mean 'rest'?"},
    {"unknown limits key",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, maxx: 1}\n",
     5, 23, "did you mean 'max'?"},
    /* missing required keys */
    {"missing name",
     "joints:\n  - name: a\n    axis: y\n    limits: {min: -1, "
     "max: 1}\n",
     1, 1, "the rig needs a 'name'"},
    {"missing joints", "name: t\n", 1, 1, "the rig needs 'joints'"},
    {"joint without name",
     "name: t\njoints:\n  - axis: y\n    limits: {min: "
     "-1, max: 1}\n",
     3, 5, "joint needs a 'name'"},
    {"revolute without axis",
     "name: t\njoints:\n  - name: a\n    limits: "
     "{min: -1, max: 1}\n",
     3, 5, "revolute joint 'a' needs an 'axis'"},
    {"revolute without limits", "name: t\njoints:\n  - name: a\n    axis: y\n",
     3, 5, "revolute joint 'a' needs 'limits'"},
    {"limits without max",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1}\n",
     5, 13, "need 'max'"},
    {"channel without zero",
     BASE "channels:\n  neck: {device: dev, channel: "
          "0, units_per_deg: 40, min: 3968, max: 8000}\n",
     12, 9, "needs 'zero'"},
    {"device without driver",
     "name: t\njoints:\n  - {name: a, axis: y, "
     "limits: {min: -1, max: 1}}\ndevices:\n  - {name: "
     "d, uri: sim}\n",
     5, 5, "device 'd' needs a 'driver'"},
    /* wrong types */
    {"rate_hz not a number", "name: t\nrate_hz: fast\n", 2, 10,
     "'rate_hz' must be a number, not 'fast'"},
    {"rate_hz a list", "name: t\nrate_hz: [50]\n", 2, 10,
     "'rate_hz' must be a number, not a sequence"},
    {"joints not a list", "name: t\njoints: 5\n", 2, 9,
     "'joints' must be a list of joints"},
    {"joint not a mapping", "name: t\njoints:\n  - neck\n", 3, 5,
     "each joint must be a mapping"},
    {"offset of two numbers",
     "name: t\njoints:\n  - name: a\n    offset: [1, "
     "2]\n    axis: y\n    limits: {min: -1, max: 1}\n",
     4, 13, "'offset' must be a list of three numbers"},
    {"channel not integer",
     BASE "channels:\n  neck: {device: dev, channel: "
          "1.5, zero: 6000, units_per_deg: 40, min: 3968, "
          "max: 8000}\n",
     12, 32, "'channel' must be an integer, not '1.5'"},
    {"bad axis word",
     "name: t\njoints:\n  - name: a\n    axis: w\n    limits: "
     "{min: -1, max: 1}\n",
     4, 11, "unknown axis 'w'"},
    {"zero axis",
     "name: t\njoints:\n  - name: a\n    axis: [0, 0, 0]\n    "
     "limits: {min: -1, max: 1}\n",
     4, 11, "'axis' must not be the zero vector"},
    {"bad joint type", "name: t\njoints:\n  - name: a\n    type: prismatic\n",
     4, 11, "unknown joint type 'prismatic'"},
    {"bad joint name",
     "name: t\njoints:\n  - name: 'left arm'\n    axis: y\n"
     "    limits: {min: -1, max: 1}\n",
     3, 11, "joint name must be 1..63 letters"},
    /* non-finite numbers */
    {"nan", "name: t\nrate_hz: .nan\n", 2, 10, "must be a finite number"},
    {"inf",
     "name: t\njoints:\n  - name: a\n    axis: y\n    limits: {min: "
     "-.inf, max: 1}\n",
     5, 19, "must be a finite number"},
    {"overflow", "name: t\nrate_hz: 1e999\n", 2, 10, "must be a finite number"},
    /* ranges */
    {"rate_hz range", "name: t\nrate_hz: 0\n", 2, 10, "[1, 1000]"},
    {"rate_hz below 1 Hz", "name: t\nrate_hz: 0.5\n", 2, 10, "[1, 1000]"},
    {"min > max",
     "name: t\njoints:\n  - name: a\n    axis: y\n    limits: "
     "{min: 20, max: -20}\n",
     5, 19, "min 20 must be less than max -20"},
    {"rest outside",
     "name: t\njoints:\n  - name: a\n    axis: y\n    limits: "
     "{min: -20, max: 20}\n    rest: 25\n",
     6, 11, "rest angle 25 of joint 'a' is outside its limits [-20, 20]"},
    {"default rest outside",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: 10, max: 20}\n",
     5, 13, "do not contain its rest angle"},
    {"vel not positive",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, max: 1, vel: 0}\n",
     5, 36, "'vel' must be greater than 0"},
    /* tree */
    {"unknown parent, near miss",
     "name: t\njoints:\n  - {name: neck, axis: y, "
     "limits: {min: -1, max: 1}}\n  - {name: head, "
     "parent: nek, axis: x, limits: {min: -1, max: "
     "1}}\n",
     4, 26, "unknown parent joint 'nek'; did you mean 'neck'?"},
    {"cycle",
     "name: t\njoints:\n  - {name: r, axis: y, limits: {min: -1, max: "
     "1}}\n  - {name: a, parent: b, axis: y, limits: {min: -1, max: "
     "1}}\n  - {name: b, parent: a, axis: y, limits: {min: -1, max: "
     "1}}\n",
     4, 23, "cycle: a -> b -> a"},
    {"own parent",
     "name: t\njoints:\n  - {name: r, axis: y, limits: {min: -1, "
     "max: 1}}\n  - {name: a, parent: a, axis: y, limits: {min: "
     "-1, max: 1}}\n",
     4, 23, "joint 'a' is its own parent"},
    {"two roots",
     "name: t\njoints:\n  - {name: r, axis: y, limits: {min: -1, "
     "max: 1}}\n  - {name: s, axis: y, limits: {min: -1, max: "
     "1}}\n",
     4, 12, "joint 's' has no parent, but 'r' (3:5) is already the root"},
    {"duplicate joint",
     "name: t\njoints:\n  - {name: r, axis: y, limits: "
     "{min: -1, max: 1}}\n  - {name: r, parent: r, axis: y, "
     "limits: {min: -1, max: 1}}\n",
     4, 12, "duplicate joint name 'r' (first declared at 3:5)"},
    {"fixed joint with limits",
     "name: t\njoints:\n  - name: a\n    type: "
     "fixed\n    limits: {min: -1, max: 1}\n",
     5, 5, "fixed joint 'a' takes no 'limits'"},
    /* devices */
    {"unknown driver, near miss",
     "name: t\njoints:\n  - {name: a, axis: y, "
     "limits: {min: -1, max: 1}}\ndevices:\n  - "
     "{name: d, driver: dynamixle, uri: sim}\n",
     5, 23, "unknown driver 'dynamixle'; did you mean 'dynamixel'?"},
    {"unknown driver",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: "
     "-1, max: 1}}\ndevices:\n  - {name: d, driver: "
     "hexapod, uri: sim}\n",
     5, 23, "unknown driver 'hexapod' (expected one of: maestro, dynamixel"},
    {"duplicate device", BASE "  - {name: dev, driver: ssc32, uri: sim}\n", 11,
     12, "duplicate device name 'dev' (first declared at 10:5)"},
    {"uri: tcp without port",
     "name: t\njoints:\n  - {name: a, axis: y, "
     "limits: {min: -1, max: 1}}\ndevices:\n  - {name: "
     "d, driver: modbus, uri: 'tcp:10.0.0.5'}\n",
     5, 36, "expected tcp:HOST:PORT"},
    {"uri: usb pid",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: "
     "-1, max: 1}}\ndevices:\n  - {name: d, driver: maestro, "
     "uri: 'usb:1ffb:12345'}\n",
#ifdef TN_HAVE_LIBUSB
     5, 37, "expected usb:VID:PID[:SERIAL] in hex"},
#else
     5, 37, "built without libusb"},
#endif
    {"uri: baud",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: -1, "
     "max: 1}}\ndevices:\n  - {name: d, driver: maestro, uri: "
     "'serial:/dev/ttyACM0?baud=fast'}\n",
     5, 37,
     "bad URI 'serial:/dev/ttyACM0?baud=fast': bad baud 'fast' (a whole "
     "number 50..12000000)"},
    {"uri: scheme",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: -1, "
     "max: 1}}\ndevices:\n  - {name: d, driver: maestro, uri: "
     "'bluetooth:00:11'}\n",
     5, 37, "unknown link scheme 'bluetooth' (known: serial, tcp"},
    {"uri: planned scheme",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: -1, "
     "max: 1}}\ndevices:\n  - {name: d, driver: cia402, uri: "
     "'can:can0'}\n",
     5, 36, "link scheme 'can' is not implemented yet (known: serial, tcp"},
    {"uri: serial parameter",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: -1, "
     "max: 1}}\ndevices:\n  - {name: d, driver: maestro, uri: "
     "'serial:/dev/ttyACM0?bitrate=9600'}\n",
     5, 37,
     "unknown parameter 'bitrate' (known: baud, data, parity, stop, "
     "latency_ms)"},
    {"uri: latency",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: -1, "
     "max: 1}}\ndevices:\n  - {name: d, driver: maestro, uri: "
     "'tcp:10.0.0.5:4000?latency_ms=fast'}\n",
     5, 37, "bad latency_ms 'fast' (a whole number 0..10000)"},
    {"options not scalars",
     BASE "  - name: d2\n    driver: ssc32\n    uri: "
          "sim\n    options: {a: [1, 2]}\n",
     14, 18, "option 'a' must be a single value, not a sequence"},
    {"driver option, near miss",
     BASE "  - name: d2\n    driver: dynamixel\n    "
          "uri: sim\n    options: {protocl: 2}\n",
     14, 15,
     "unknown option 'protocl' for driver dynamixel; did you mean "
     "'protocol'?"},
    /* channels */
    {"channel: unknown joint", BASE "channels:\n  nekc: " CH_OK "\n", 12, 3,
     "unknown joint 'nekc'; did you mean 'neck'?"},
    {"channel: unknown device",
     BASE "channels:\n  neck: {device: deb, "
          "channel: 0, zero: 6000, units_per_deg: "
          "40, min: 3968, max: 8000}\n",
     12, 18, "unknown device 'deb'; did you mean 'dev'?"},
    {"channel used twice",
     "name: t\njoints:\n  - {name: a, axis: y, limits: {min: -1, max: 1}}\n"
     "  - {name: b, parent: a, axis: y, limits: {min: -1, max: 1}}\n"
     "devices:\n  - {name: dev, driver: maestro, uri: sim}\n"
     "channels:\n  a: " CH_OK "\n  b: " CH_OK "\n",
     9, 29, "channel 0 of device 'dev' is already used by joint 'a' (8:3)"},
    {"channel range without zero",
     BASE "channels:\n  neck: {device: dev, "
          "channel: 0, zero: 3000, "
          "units_per_deg: 40, min: 3968, max: "
          "8000}\n",
     12, 41, "range [3968, 8000] does not contain zero 3000"},
    {"channel min > max",
     BASE "channels:\n  neck: {device: dev, channel: 0, "
          "zero: 6000, units_per_deg: 40, min: 8000, max: "
          "3968}\n",
     12, 71, "min 8000 must be less than max 3968"},
    {"channel zero units",
     BASE "channels:\n  neck: {device: dev, channel: 0, "
          "zero: 6000, units_per_deg: 0, min: 3968, max: "
          "8000}\n",
     12, 62, "'units_per_deg' must not be 0"},
    {"channel on fixed joint", BASE "channels:\n  base: " CH_OK "\n", 12, 3,
     "joint 'base' is fixed"},
    /* retarget */
    {"retarget: unknown joint",
     BASE "retarget:\n  joints:\n    nekc: {bone: "
          "head}\n",
     13, 5, "unknown joint 'nekc'; did you mean 'neck'?"},
    {"retarget: unknown bone, near miss",
     BASE "retarget:\n  joints:\n    "
          "neck: {bone: l_forarm}\n",
     13, 18, "unknown source bone 'l_forarm'; did you mean 'l_forearm'?"},
    {"retarget: unknown bone",
     BASE "retarget:\n  joints:\n    neck: {bone: "
          "tail}\n",
     13, 18, "unknown source bone 'tail' (canonical bones"},
    {"retarget: bad component",
     BASE "retarget:\n  joints:\n    neck: {bone: "
          "head, component: 'euler:YXW:0'}\n",
     13, 35, "bad component 'euler:YXW:0'"},
    {"retarget: euler index",
     BASE "retarget:\n  joints:\n    neck: {bone: "
          "head, component: 'euler:YXZ:3'}\n",
     13, 35, "INDEX 0..2"},
    {"retarget: key typo",
     BASE "retarget:\n  joints:\n    neck: {bone: head, "
          "gian: 2}\n",
     13, 24,
     "unknown key 'gian' in retarget of joint 'neck'; did you mean "
     "'gain'?"},
    {"retarget: section typo", BASE "retarget:\n  jionts: {}\n", 12, 3,
     "did you mean 'joints'?"},
    {"retarget: relative to itself",
     BASE "retarget:\n  joints:\n    neck: "
          "{bone: head, relative_to: head}\n",
     13, 37, "also the source"},
    {"retarget: weights count",
     BASE "retarget:\n  joints:\n    neck: {bone: "
          "[spine, chest], weights: [1]}\n",
     13, 43, "'weights' must be a list of 2 numbers"},
    {"retarget: fixed joint",
     BASE "retarget:\n  joints:\n    base: {bone: "
          "head}\n",
     13, 5, "joint 'base' is fixed and cannot be retargeted"},
    {"ik: not a child",
     BASE "retarget:\n  ik:\n    - {chain: [neck, base], "
          "target: head, base: chest}\n",
     13, 22, "'base' is not a child of 'neck'"},
    {"ik: weight",
     BASE "retarget:\n  ik:\n    - {chain: [neck], target: head, "
          "base: chest, weight: 2}\n",
     13, 58, "'weight' must lie within 0..1"},
    {"ik: missing target",
     BASE "retarget:\n  ik:\n    - {chain: [neck], base: "
          "chest}\n",
     13, 7, "IK group needs 'target'"},
    {"ik: unknown target bone",
     BASE "retarget:\n  ik:\n    - {chain: [neck], "
          "target: hed, base: chest}\n",
     13, 31, "unknown source bone 'hed'; did you mean 'head'?"},
    /* safety */
    {"safety: stop, near miss", BASE "safety:\n  stop: ramp_to_reset\n", 12, 9,
     "unknown stop behaviour 'ramp_to_reset'; did you mean 'ramp_to_rest'?"},
    {"safety: watchdog range", BASE "safety:\n  watchdog_ms: 0\n", 12, 16,
     "'watchdog_ms' must be in 1..60000, not 0"},
    {"safety: fault policy", BASE "safety:\n  on_fault: panic\n", 12, 13,
     "unknown fault policy 'panic'"},
    /* the fault-safe streamer's keys */
    {"safety: tracking_deg 0", BASE "safety:\n  tracking_deg: 0\n", 12, 17,
     "'tracking_deg' must lie within (0, 360] degrees, not 0"},
    {"safety: tracking_deg 361", BASE "safety:\n  tracking_deg: 361\n", 12, 17,
     "'tracking_deg' must lie within (0, 360] degrees, not 361"},
    {"safety: tracking_deg text", BASE "safety:\n  tracking_deg: far\n", 12, 17,
     "'tracking_deg' must be a number, not 'far'"},
    {"safety: tracking_s", BASE "safety:\n  tracking_s: -0.1\n", 12, 15,
     "'tracking_s' must lie within (0, 10] s, not -0.1"},
    {"safety: tracking_s 0", BASE "safety:\n  tracking_s: 0\n", 12, 15,
     "'tracking_s' must lie within (0, 10] s, not 0"},
    {"safety: park_s", BASE "safety:\n  park_s: 11\n", 12, 11,
     "'park_s' must lie within [0, 10] s, not 11"},
    {"safety: error_rate 0", BASE "safety:\n  error_rate: 0\n", 12, 15,
     "'error_rate' must lie within (0, 1] (a share of the ticks), not 0"},
    {"safety: error_rate 1.5", BASE "safety:\n  error_rate: 1.5\n", 12, 15,
     "'error_rate' must lie within (0, 1]"},
    {"safety: error_window_s 0", BASE "safety:\n  error_window_s: 0\n", 12, 19,
     "'error_window_s' must lie within (0, 60] s, not 0"},
    {"safety: error_window_s 61", BASE "safety:\n  error_window_s: 61\n", 12,
     19, "'error_window_s' must lie within (0, 60] s, not 61"},
    {"safety: error_window_s below a tick",
     "rate_hz: 4\n" BASE "safety:\n  error_window_s: 0.2\n", 13, 19,
     "'error_window_s' 0.2 s holds no whole tick at 4 Hz (at least 0.25 s)"},
    {"safety: key near miss", BASE "safety:\n  tracking_dg: 5\n", 12, 3,
     "did you mean 'tracking_deg'?"},
    {"limits: track 0",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, max: 1, track: 0}\n",
     5, 38,
     "'track' (the tracking error that faults joint 'a') must lie within "
     "(0, 360] degrees, not 0"},
    {"limits: track 400",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, max: 1, track: 400}\n",
     5, 38, "not 400"},
    {"limits: track text",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, max: 1, track: near}\n",
     5, 38, "'track' must be a number, not 'near'"},
    {"limits: key near miss",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -1, max: 1, trak: 5}\n",
     5, 31, "did you mean 'track'?"},
    {"channel: park outside the channel",
     BASE "channels:\n  neck: {device: dev, channel: 0, zero: 6000, "
          "units_per_deg: 40, min: 3968, max: 8000, park: 9000}\n",
     12, 94,
     "channel of joint 'neck': park 9000 is outside the channel range "
     "[3968, 8000]"},
    {"channel: park outside the joint",
     BASE "channels:\n  neck: {device: dev, channel: 0, zero: 6000, "
          "units_per_deg: 40, min: 3968, max: 8000, park: 7000}\n",
     12, 94,
     "channel of joint 'neck': park 7000 is 25 deg, outside the joint's "
     "limits [-10, 10]"},
    {"channel: park text",
     BASE "channels:\n  neck: {device: dev, channel: 0, zero: 6000, "
          "units_per_deg: 40, min: 3968, max: 8000, park: off}\n",
     12, 94, "'park' must be a number, not 'off'"},
    /* limits too small to stream, by the streamer's rule (hw/safety.h) */
    {"limits: vel too small to stream",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -90, max: 90, vel: 1e-9}\n",
     5, 38,
     "limits of joint 'a' are too small to stream: settling from full speed "
     "across its range takes "},
    {"limits: vel too small, hint",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -90, max: 90, vel: 1e-9}\n",
     5, 38, "at most 600 s can be streamed; raise 'vel'"},
    {"limits: acc too small to stream",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -90, max: 90, vel: 100, acc: 1e-9}\n",
     5, 48, "too small to stream"},
    {"limits: acc too small, hint",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -90, max: 90, vel: 100, acc: 1e-9}\n",
     5, 48, "raise 'acc'"},
    {"limits: a full turn at 1 deg/s both ways",
     "name: t\njoints:\n  - name: a\n    axis: y\n"
     "    limits: {min: -360, max: 360, vel: 1}\n",
     5, 40, "takes 720 s at 50 Hz (vel 0.0175 rad/s = 1 deg/s"},
};

static void test_error_table(void **state) {
  (void)state;
  int failures = 0;
  for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
    const err_case *c = &cases[i];
    tn_diag d;
    tn_diag_init(&d);
    tn_rig *r = (tn_rig *)&d; /* must be reset to NULL on failure */
    int rc = load_text(c->text, &d, &r);
    int ok =
        rc == TN_EPARSE && r == NULL && has_error(&d, c->line, c->col, c->frag);
    if (!ok) {
      fprintf(stderr,
              "case '%s': rc %d, want error at %d:%d containing "
              "\"%s\"\n",
              c->name, rc, c->line, c->col, c->frag);
      dump(&d);
      failures++;
    }
    /* Every message carries the path and a position. */
    for (int k = 0; k < d.n; k++) {
      assert_string_equal(d.msgs[k].path, "t.yaml");
      assert_true(d.msgs[k].line >= 1 && d.msgs[k].col >= 1);
    }
    if (rc == 0)
      tn_rig_free(r);
    tn_diag_free(&d);
  }
  assert_int_equal(failures, 0);
}

static void test_all_errors_in_one_pass(void **state) {
  (void)state;
  const char *text =
      "name: t\n"                                          /* 1 */
      "rate_hz: fast\n"                                    /* 2 */
      "joints:\n"                                          /* 3 */
      "  - name: base\n"                                   /* 4 */
      "    type: fixed\n"                                  /* 5 */
      "  - name: neck\n"                                   /* 6 */
      "    parnet: base\n"                                 /* 7 */
      "    axis: y\n"                                      /* 8 */
      "    limits: {min: 30, max: -30}\n"                  /* 9 */
      "devices:\n"                                         /* 10 */
      "  - {name: dev, driver: maestor, uri: 'serial:'}\n" /* 11 */
      "channels:\n"                                        /* 12 */
      "  jaw: {device: dev, channel: 0, zero: 0, units_per_deg: 1, "
      "min: -1, max: 1}\n" /* 13 */
      "safety:\n"          /* 14 */
      "  stop: relaxx\n";  /* 15 */
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  assert_int_equal(load_text(text, &d, &r), TN_EPARSE);
  assert_null(r);
  struct {
    int line, col;
    const char *frag;
  } want[] = {
      {2, 10, "'rate_hz' must be a number"},
      {6, 11,
       "joint 'neck' has no parent, but 'base' (4:5) is already the root"},
      {7, 5, "unknown key 'parnet' in joint 'neck'; did you mean 'parent'?"},
      {9, 19, "min 30 must be less than max -30"},
      {11, 25, "did you mean 'maestro'?"},
      {11, 39, "bad URI 'serial:': names no port"},
      {13, 3, "unknown joint 'jaw'"},
      {15, 9, "did you mean 'relax'?"},
  };
  int n = (int)(sizeof want / sizeof *want);
  if (d.n_errors != n)
    dump(&d);
  assert_int_equal(d.n_errors, n);
  for (int i = 0; i < n; i++) {
    if (!has_error(&d, want[i].line, want[i].col, want[i].frag)) {
      fprintf(stderr, "missing %d:%d %s\n", want[i].line, want[i].col,
              want[i].frag);
      dump(&d);
      fail();
    }
  }
  /* Messages come out in file order. */
  for (int i = 1; i < d.n; i++)
    assert_true(d.msgs[i - 1].line < d.msgs[i].line ||
                (d.msgs[i - 1].line == d.msgs[i].line &&
                 d.msgs[i - 1].col <= d.msgs[i].col));
  tn_diag_free(&d);
}

static void test_channel_range_warning(void **state) {
  (void)state;
  /* +-10 deg at 40 units/deg from 6000 is 5600..6400: fits [5800, 8000]? No:
   * 5600 < 5800, so a warning, and the rig still loads. */
  const char *text = BASE "channels:\n  neck: {device: dev, channel: 0, zero: "
                          "6000, units_per_deg: 40, min: 5800, max: 8000}\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  assert_int_equal(load_text(text, &d, &r), 0);
  assert_int_equal(d.n_errors, 0);
  assert_int_equal(d.n_warnings, 1);
  assert_int_equal(d.msgs[0].line, 12);
  assert_int_equal(d.msgs[0].col, 3);
  assert_non_null(strstr(d.msgs[0].text, "map to [5600, 6400]"));
  tn_rig_free(r);
  tn_diag_free(&d);
}

static void test_euler_axis_warning(void **state) {
  (void)state;
  /* neck turns about y; angle 1 of YXZ is about X. */
  const char *text = BASE "retarget:\n  joints:\n    neck: {bone: head, "
                          "component: 'euler:YXZ:1'}\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  assert_int_equal(load_text(text, &d, &r), 0);
  assert_int_equal(d.n_warnings, 1);
  assert_int_equal(d.msgs[0].line, 13);
  assert_int_equal(d.msgs[0].col, 35);
  assert_non_null(strstr(d.msgs[0].text, "turns about Y, but 'euler:YXZ:1' is "
                                         "the angle about X"));
  tn_rig_free(r);
  tn_diag_free(&d);
}

static void test_did_you_mean(void **state) {
  (void)state;
  static const char *const words[] = {"maestro", "dynamixel", "ssc32",
                                      "feetech", "lx16a",     NULL};
  assert_string_equal(tn_rig_did_you_mean("maestor", words), "maestro");
  assert_string_equal(tn_rig_did_you_mean("dynamixle", words), "dynamixel");
  assert_string_equal(tn_rig_did_you_mean("ssc-32", words), "ssc32");
  assert_string_equal(tn_rig_did_you_mean("LX16A", words), "lx16a");
  assert_null(tn_rig_did_you_mean("servo", words));
  assert_null(tn_rig_did_you_mean("ab", words));
  assert_int_equal(tn_rig_edit_distance("kitten", "sitting", 5), 3);
  assert_int_equal(tn_rig_edit_distance("kitten", "sitting", 2), 3); /* cap+1 */
  assert_int_equal(tn_rig_edit_distance("", "abc", 5), 3);
  assert_int_equal(tn_rig_edit_distance("same", "same", 0), 0);
}

/* The rig accepts exactly what the link layer accepts, plus `sim`: every
 * URI here gets the same verdict from tn_rig_uri_check and
 * tn_link_uri_check (which tests/hw/test_link.c holds to tn_link_open), and
 * the reason is the link layer's. */
static void test_uri_check(void **state) {
  (void)state;
  static const char *const good[] = {
      "sim",
      "null:",
      "null:?baud=1000000",
      "serial:/dev/ttyACM0",
      "serial:/dev/ttyUSB0?baud=1000000",
      "serial:/dev/ttyUSB0?baud=115200&parity=even",
      "serial:/dev/ttyUSB0?stop=2",
      "serial:/dev/ttyUSB0?parity=odd&data=7&stop=2&latency_ms=16",
      "tcp:127.0.0.1:502",
      "tcp:[::1]:8080",
      "tcp:robot.local:5000?baud=115200&latency_ms=4",
#ifdef TN_HAVE_LIBUSB
      "usb:1ffb:0089",
      "usb:1ffb:89",
      "usb:1ffb:008a:00123456",
#endif
  };
  static const char *const bad[] = {"",
                                    "simulator",
                                    "sim:",
                                    "serial:",
                                    "serial:?baud=9600",
                                    "serial:/dev/x?baud=0",
                                    "serial:/dev/x?speed=9600",
                                    "serial:/dev/x?baud",
                                    "serial:/dev/x?parity=mark",
                                    "serial:/dev/x?stop=3",
                                    "serial:/dev/x?baud=9600&baud=9600",
                                    "tcp:host",
                                    "tcp::502",
                                    "tcp:host:0",
                                    "tcp:host:65536",
                                    "tcp:host:80x",
                                    "tcp:host:80?stop=2",
                                    "null:/dev/x",
                                    "can:can0",
                                    "can:vcan1",
                                    "slcan:/dev/ttyACM1?bitrate=1000000",
                                    "hid:04D8:00dd",
                                    "usb:1ffb",
                                    "usb:1ffb:12345",
                                    "ftp:host",
                                    "serial:/dev/tty ACM0"};
  char why[200], lwhy[200];
  for (size_t i = 0; i < sizeof good / sizeof *good; i++) {
    if (tn_rig_uri_check(good[i], why, sizeof why))
      fprintf(stderr, "%s: %s\n", good[i], why);
    assert_int_equal(tn_rig_uri_check(good[i], why, sizeof why), 0);
    if (strcmp(good[i], "sim") != 0)
      assert_int_equal(tn_link_uri_check(good[i], NULL, lwhy, sizeof lwhy), 0);
  }
  for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
    if (!tn_rig_uri_check(bad[i], why, sizeof why))
      fprintf(stderr, "accepted: '%s'\n", bad[i]);
    assert_int_equal(tn_rig_uri_check(bad[i], why, sizeof why), TN_EINVAL);
    assert_true(why[0] != '\0');
    assert_true(tn_link_uri_check(bad[i], NULL, lwhy, sizeof lwhy) < 0);
    assert_string_equal(why, lwhy);
  }
  assert_int_equal(tn_rig_uri_check("can:can0", why, sizeof why), TN_EINVAL);
  assert_string_equal(why, "link scheme 'can' is not implemented yet (known: "
                           "serial, tcp, "
#ifdef TN_HAVE_LIBUSB
                           "usb, "
#endif
                           "null)");
  assert_int_equal(tn_rig_uri_check(NULL, why, sizeof why), TN_EINVAL);
  assert_int_equal(tn_rig_uri_check("sim", NULL, 0), 0);
}

/* Fail the k-th allocation for every k until a load succeeds: each failure
 * must come back as TN_ENOMEM (or a reported error) without leaking
 * (ASan in CI) or crashing. */
static void test_alloc_failures(void **state) {
  (void)state;
  char *p = src_path("config/rigs/humanoid.yaml");
  size_t len;
  char *text = tn_test_read_file(p, &len);
  free(p);
  assert_non_null(text);
  int ok = 0;
  for (long k = 0; k < 5000 && !ok; k++) {
    tn_diag d;
    tn_diag_init(&d);
    tn_rig *r = NULL;
    tn_alloc_fail_after(k);
    int rc = tn_rig_load_mem(text, len, "h.yaml", &d, &r);
    tn_alloc_fail_after(-1);
    if (rc == 0) {
      ok = 1;
      assert_int_equal(r->n_joints, 21);
      tn_rig_free(r);
    } else {
      assert_true(rc == TN_ENOMEM || rc == TN_EPARSE);
      assert_null(r);
    }
    tn_diag_free(&d);
  }
  assert_true(ok);
  free(text);
}

static void test_hostile_inputs(void **state) {
  (void)state;
  /* Deep nesting, an alias bomb, binary junk, a NUL byte: all rejected
   * cleanly. */
  char deep[4096];
  size_t n = 0;
  n += (size_t)snprintf(deep, sizeof deep, "name: t\njoints: ");
  for (int i = 0; i < 1000 && n < sizeof deep - 2; i++)
    deep[n++] = '[';
  deep[n] = '\0';
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  assert_int_equal(tn_rig_load_mem(deep, n, "deep", &d, &r), TN_EPARSE);
  assert_null(r);
  tn_diag_free(&d);

  /* Each level lists the previous one nine times: 9^8 joints if expanded. */
  char bomb[2048];
  n = (size_t)snprintf(bomb, sizeof bomb,
                       "a0: &a0 {name: x, axis: y, "
                       "limits: {min: -1, max: 1}}\n");
  for (int i = 1; i <= 8; i++)
    n += (size_t)snprintf(bomb + n, sizeof bomb - n,
                          "a%d: &a%d [*a%d,*a%d,*a%d,*a%d,*a%d,*a%d,*a%d,*a%d,"
                          "*a%d]\n",
                          i, i, i - 1, i - 1, i - 1, i - 1, i - 1, i - 1, i - 1,
                          i - 1, i - 1);
  n += (size_t)snprintf(bomb + n, sizeof bomb - n, "name: t\njoints: *a8\n");
  tn_diag_init(&d);
  assert_int_equal(tn_rig_load_mem(bomb, n, "bomb", &d, &r), TN_EPARSE);
  assert_true(d.n_errors >= 1);
  tn_diag_free(&d);

  const char junk[] = "\x01\x02name: \xff\xfe\x00joints";
  tn_diag_init(&d);
  assert_int_equal(tn_rig_load_mem(junk, sizeof junk - 1, "junk", &d, &r),
                   TN_EPARSE);
  tn_diag_free(&d);

  const char nul[] = "name: \"a\\0b\"\njoints: []\n";
  tn_diag_init(&d);
  assert_int_equal(tn_rig_load_mem(nul, sizeof nul - 1, "nul", &d, &r),
                   TN_EPARSE);
  assert_true(has_error(&d, 1, 7, "must be a string"));
  tn_diag_free(&d);

  tn_diag_init(&d);
  assert_int_equal(tn_rig_load_file("/nonexistent/rig.yaml", &d, &r),
                   TN_ENOENT);
  assert_int_equal(d.n_errors, 1);
  tn_diag_free(&d);
}

/* ---- skeleton maps ------------------------------------------------------- */

static tn_skelmap_set *load_maps(void) {
  char *dir = src_path("config/skeletons");
  tn_diag d;
  tn_diag_init(&d);
  tn_skelmap_set *set = NULL;
  int n = tn_skelmap_set_load_dir(dir, &d, &set);
  if (d.n)
    dump(&d);
  assert_int_equal(d.n, 0);
  assert_int_equal(n, 6);
  tn_diag_free(&d);
  free(dir);
  return set;
}

static void test_skelmap_files(void **state) {
  (void)state;
  tn_skelmap_set *set = load_maps();
  static const char *const names[] = {"biovision", "blender", "cmu_max",
                                      "cmu_mb",    "daz",     "mixamo"};
  for (int i = 0; i < 6; i++) {
    assert_string_equal(set->maps[i]->name, names[i]); /* sorted by file */
    assert_int_equal(tn_skelmap_set_find(set, names[i]), i);
    assert_true(set->maps[i]->n_cand[TN_BONE_HIPS] >= 1);
  }
  assert_int_equal(tn_skelmap_set_find(set, "nope"), TN_ENOENT);
  int mb = tn_skelmap_set_find(set, "cmu_mb");
  assert_string_equal(set->maps[mb]->cand[TN_BONE_L_UPPER_ARM][0], "LeftArm");
  tn_skelmap_set_free(set);
}

static void test_skelmap_errors(void **state) {
  (void)state;
  const char *text = "name: x\n"
                     "detekt: [a]\n"
                     "bones:\n"
                     "  hips: Hips\n"
                     "  l_forarm: LeftForeArm\n"
                     "  head: [Head, 'bad name']\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_skelmap *m = NULL;
  assert_int_equal(tn_skelmap_load_mem(text, strlen(text), "m.yaml", &d, &m),
                   TN_EPARSE);
  assert_null(m);
  assert_int_equal(d.n_errors, 3);
  assert_true(has_error(&d, 2, 1, "did you mean 'detect'?"));
  assert_true(has_error(&d, 5, 3, "did you mean 'l_forearm'?"));
  assert_true(has_error(&d, 6, 16, "without spaces"));
  tn_diag_free(&d);

  const char *nohips = "name: x\nbones: {head: Head}\n";
  tn_diag_init(&d);
  assert_int_equal(
      tn_skelmap_load_mem(nohips, strlen(nohips), "m.yaml", &d, &m), TN_EPARSE);
  assert_true(has_error(&d, 2, 8, "must name the 'hips' joint"));
  tn_diag_free(&d);
}

static void test_skelmap_prefix_and_ties(void **state) {
  (void)state;
  tn_skelmap_set *set = load_maps();
  /* A Mixamo export with its namespace prefix. */
  const char *mix[] = {
      "mixamorig:Hips",         "mixamorig:Spine",     "mixamorig:Spine1",
      "mixamorig:Spine2",       "mixamorig:Neck",      "mixamorig:Head",
      "mixamorig:LeftShoulder", "mixamorig:LeftArm",   "mixamorig:LeftForeArm",
      "mixamorig:LeftHand",     "mixamorig:LeftUpLeg", "mixamorig:LeftLeg"};
  tn_skelmap_score sc;
  int i = tn_skelmap_detect(set, mix, 12, &sc);
  assert_true(i >= 0);
  assert_string_equal(set->maps[i]->name, "mixamo");
  assert_int_equal(sc.found, 11); /* Spine1 is no canonical bone */
  int jb[TN_BONE_COUNT];
  assert_int_equal(tn_skelmap_resolve(set->maps[i], mix, 12, jb), 11);
  assert_int_equal(jb[TN_BONE_CHEST], 3); /* Spine2: top of this spine */
  assert_int_equal(jb[TN_BONE_R_HAND], -1);
  /* A joint plays one bone: l_hand falls through to its second candidate. */
  const char *ov = "name: ov\nbones:\n  hips: [pelvis, spine]\n  spine: "
                   "[spine, spine.001]\n  l_upper_arm: LeftArm\n  l_hand: "
                   "[LeftArm, LeftHand]\n";
  tn_skelmap *om = NULL;
  assert_int_equal(tn_skelmap_load_mem(ov, strlen(ov), "ov.yaml", NULL, &om),
                   0);
  const char *sk1[] = {"spine", "spine.001", "LeftArm", "LeftHand"};
  assert_int_equal(tn_skelmap_resolve(om, sk1, 4, jb), 4);
  assert_int_equal(jb[TN_BONE_HIPS], 0);
  assert_int_equal(jb[TN_BONE_SPINE], 1);
  assert_int_equal(jb[TN_BONE_L_UPPER_ARM], 2);
  assert_int_equal(jb[TN_BONE_L_HAND], 3);
  const char *sk2[] = {"spine", "LeftArm"};
  assert_int_equal(tn_skelmap_resolve(om, sk2, 2, jb), 2);
  assert_int_equal(jb[TN_BONE_SPINE], -1);
  assert_int_equal(jb[TN_BONE_L_HAND], -1);
  tn_skelmap_free(om);
  /* Nothing like a skeleton. */
  const char *junk[] = {"foo", "bar"};
  assert_int_equal(tn_skelmap_detect(set, junk, 2, &sc), TN_ENOENT);
  tn_skelmap_set_free(set);
}

/* The BVH's joint names straight from the file (no BVH reader needed). */
static int scan_names(const char *path, char names[][64], int cap) {
  size_t len;
  char *t = tn_test_read_file(path, &len);
  if (!t)
    return -1;
  int n = 0;
  char *save = NULL;
  for (char *line = strtok_r(t, "\n", &save); line && n < cap;
       line = strtok_r(NULL, "\n", &save)) {
    char kw[16], name[64];
    if (sscanf(line, " %15s %63s", kw, name) == 2 &&
        (!strcmp(kw, "ROOT") || !strcmp(kw, "JOINT")))
      snprintf(names[n++], 64, "%s", name);
    if (strstr(line, "MOTION"))
      break;
  }
  free(t);
  return n;
}

static const struct {
  const char *file;
  const char *map;
  int min_found;
} expect_maps[] = {
    {"animated-drawings/cmu1/jumping_jacks.bvh", "cmu_max", 21},
    {"animated-drawings/fair1/dab.bvh", "mixamo", 21},
    {"animated-drawings/fair1/jumping.bvh", "mixamo", 21},
    {"animated-drawings/fair1/wave_hello.bvh", "mixamo", 21},
    {"animated-drawings/fair1/zombie.bvh", "mixamo", 21},
    {"animated-drawings/rokoko/jesse_dance.bvh", "mixamo", 21},
    {"assimp/01_01.bvh", "cmu_mb", 21},
    {"assimp/Boxing_Toes.bvh", "biovision", 21},
    {"bvh11/131_01.bvh", "cmu_max", 21},
    {"bvh11/131_03.bvh", "cmu_max", 21},
    {"creativeinquiry/05_20-daz.bvh", "daz", 19},
    {"creativeinquiry/05_20-mb.bvh", "cmu_mb", 21},
    {"creativeinquiry/94_01.bvh", "cmu_max", 21},
    {"creativeinquiry/pirouette.bvh", "daz", 19},
    {"reactidle/003_genuine.bvh", "blender", 17},
};

static void test_detect_shared_bvh(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  tn_skelmap_set *set = load_maps();
  int n_files = 0;
  char **files = tn_test_list_files("bvh", &n_files);
  assert_non_null(files);
  /* Every shared BVH is in the table, so a new file cannot slip past. */
  for (int f = 0; f < n_files; f++) {
    int known = 0;
    for (size_t k = 0; k < sizeof expect_maps / sizeof *expect_maps; k++)
      known |= strstr(files[f], expect_maps[k].file) != NULL;
    if (!known)
      fprintf(stderr, "no expected map for %s\n", files[f]);
    assert_true(known);
  }
  tn_test_free_list(files);
  for (size_t k = 0; k < sizeof expect_maps / sizeof *expect_maps; k++) {
    char *p = tn_test_mocap_path(expect_maps[k].file);
    assert_non_null(p);
    static char names[512][64];
    int n = scan_names(p, names, 512);
    assert_true(n > 10);
    const char *ptrs[512];
    for (int i = 0; i < n; i++)
      ptrs[i] = names[i];
    tn_skelmap_score sc;
    int i = tn_skelmap_detect(set, ptrs, n, &sc);
    assert_true(i >= 0);
    if (strcmp(set->maps[i]->name, expect_maps[k].map) ||
        sc.found < expect_maps[k].min_found)
      fprintf(stderr, "%s: got %s (%d bones), want %s\n", expect_maps[k].file,
              set->maps[i]->name, sc.found, expect_maps[k].map);
    assert_string_equal(set->maps[i]->name, expect_maps[k].map);
    assert_true(sc.found >= expect_maps[k].min_found);
    /* The same through the BVH reader and the retargeter's source map. */
    tn_clip *clip = NULL;
    assert_int_equal(tn_bvh_read_file(p, NULL, &clip, NULL, NULL), 0);
    tn_retarget_source_map sm;
    tn_skelmap_score sc2;
    int i2 = tn_skelmap_detect_source_map(set, clip->skel, &sm, &sc2);
    assert_int_equal(i2, i);
    assert_int_equal(sc2.found, sc.found);
    assert_string_equal(sm.name, expect_maps[k].map);
    assert_true(sm.joint[TN_BONE_HIPS] >= 0);
    assert_true(strcmp(clip->skel->joints[sm.joint[TN_BONE_HIPS]].name, "") !=
                0);
    tn_clip_free(clip);
    free(p);
  }
  /* Spot checks of what the 3ds-Max map means: LeftShoulder is the upper
   * arm there, the clavicle in MotionBuilder naming. */
  int mx = tn_skelmap_set_find(set, "cmu_max"),
      mb = tn_skelmap_set_find(set, "cmu_mb");
  assert_string_equal(set->maps[mx]->cand[TN_BONE_L_UPPER_ARM][0],
                      "LeftShoulder");
  assert_string_equal(set->maps[mb]->cand[TN_BONE_L_CLAVICLE][0],
                      "LeftShoulder");
  tn_skelmap_set_free(set);
}

static void test_detect_demo_clip(void **state) {
  (void)state;
  tn_skelmap_set *set = load_maps();
  static char names[64][64];
  int n = scan_names(TN_DEMO_CLIP, names, 64);
  if (n <= 0) {
    fprintf(stderr, "SKIP: demo clip %s not built\n", TN_DEMO_CLIP);
    tn_skelmap_set_free(set);
    skip();
  }
  const char *ptrs[64];
  for (int i = 0; i < n; i++)
    ptrs[i] = names[i];
  tn_skelmap_score sc;
  int i = tn_skelmap_detect(set, ptrs, n, &sc);
  assert_true(i >= 0);
  assert_string_equal(set->maps[i]->name, "cmu_mb");
  /* Hips, Spine, Spine1, Neck, Head and arms and legs without clavicles
   * or toes: 17 of 21. */
  assert_int_equal(sc.found, 17);
  int jb[TN_BONE_COUNT];
  tn_skelmap_resolve(set->maps[i], ptrs, n, jb);
  assert_string_equal(ptrs[jb[TN_BONE_SPINE]], "Spine");
  assert_string_equal(ptrs[jb[TN_BONE_CHEST]], "Spine1");
  assert_string_equal(ptrs[jb[TN_BONE_R_FOREARM]], "RightForeArm");
  tn_skelmap_set_free(set);
}

/* ---- the fault-safe streamer's keys ---------------------------------------
 */

static void test_fault_keys_defaults(void **state) {
  (void)state;
  /* BASE: neck [-10, 10], rest 0, on a Maestro channel at 6000 + 40/deg. */
  const char *text = BASE "channels:\n  neck: " CH_OK "\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  int rc = load_text(text, &d, &r);
  if (rc || d.n)
    dump(&d);
  assert_int_equal(rc, 0);
  assert_int_equal(d.n, 0);
  const tn_rig_safety *sf = &r->safety;
  assert_true(fabs(sf->tracking_rad - 20 * DEG) < 1e-15);
  assert_true(sf->tracking_s == 0.25);
  assert_true(sf->park_s == 0.5);
  assert_true(sf->error_rate == 0.05);
  assert_true(sf->error_window_s == 1);
  assert_int_equal(sf->max_errors, 3);
  int neck = tn_rig_find_joint(r, "neck"), base = tn_rig_find_joint(r, "base");
  assert_true(fabs(r->joints[neck].track_rad - 20 * DEG) < 1e-15);
  assert_true(r->joints[base].track_rad == 0); /* fixed: nothing to track */
  /* park defaults to the rest angle (0) encoded: the channel's zero */
  const tn_rig_channel *c = tn_rig_joint_channel(r, neck);
  assert_non_null(c);
  assert_true(c->park == 6000);
  assert_true(c->park_rad == 0);
  tn_rig_free(r);
  tn_diag_free(&d);

  /* A rest angle away from zero is encoded with the calibration, sign and
   * all; one that maps past the channel range is clamped into it, as the
   * driver would clamp it. */
  text = "name: t\n"
         "joints:\n"
         "  - {name: a, axis: y, limits: {min: -30, max: 30}, rest: 10}\n"
         "  - {name: b, parent: a, axis: y, limits: {min: -30, max: 30}, "
         "rest: -20}\n"
         "devices:\n  - {name: dev, driver: maestro, uri: sim}\n"
         "channels:\n"
         "  a: {channel: 0, zero: 6000, units_per_deg: -40, min: 3968, max: "
         "8000}\n"
         "  b: {channel: 1, zero: 6000, units_per_deg: 40, min: 5500, max: "
         "8000}\n";
  tn_diag_init(&d);
  rc = load_text(text, &d, &r);
  if (rc)
    dump(&d);
  assert_int_equal(rc, 0);
  c = tn_rig_joint_channel(r, tn_rig_find_joint(r, "a"));
  assert_true(fabs(c->park - 5600) < 1e-9); /* 6000 - 40 * 10 */
  assert_true(fabs(c->park_rad - 10 * DEG) < 1e-12);
  c = tn_rig_joint_channel(r, tn_rig_find_joint(r, "b"));
  assert_true(c->park == 5500); /* 6000 - 800 = 5200, clamped */
  assert_true(fabs(c->park_rad - -12.5 * DEG) < 1e-12);
  assert_true(d.n_warnings >= 1); /* b's limits map outside its range */
  tn_rig_free(r);
  tn_diag_free(&d);
}

static void test_fault_keys_values(void **state) {
  (void)state;
  const char *text = "name: t\n"
                     "rate_hz: 100\n"
                     "joints:\n"
                     "  - name: base\n"
                     "    type: fixed\n"
                     "  - name: neck\n"
                     "    parent: base\n"
                     "    axis: y\n"
                     "    limits: {min: -10, max: 10, track: 4.5}\n"
                     "  - name: tilt\n"
                     "    parent: neck\n"
                     "    axis: x\n"
                     "    limits: {min: -10, max: 10}\n"
                     "devices:\n"
                     "  - {name: dev, driver: maestro, uri: sim}\n"
                     "channels:\n"
                     "  neck: {channel: 0, zero: 6000, units_per_deg: 40, "
                     "min: 3968, max: 8000, park: 6200}\n"
                     "  tilt: {channel: 1, zero: 6000, units_per_deg: -40, "
                     "min: 3968, max: 8000, park: 6400}\n"
                     "safety:\n"
                     "  max_errors: 5\n"
                     "  tracking_deg: 30\n"
                     "  tracking_s: 0.1\n"
                     "  park_s: 2.5\n"
                     "  error_rate: 0.1\n"
                     "  error_window_s: 0.5\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  int rc = load_text(text, &d, &r);
  if (rc || d.n)
    dump(&d);
  assert_int_equal(rc, 0);
  assert_int_equal(d.n, 0);
  const tn_rig_safety *sf = &r->safety;
  assert_int_equal(sf->max_errors, 5);
  assert_true(fabs(sf->tracking_rad - 30 * DEG) < 1e-15);
  assert_true(sf->tracking_s == 0.1);
  assert_true(sf->park_s == 2.5);
  assert_true(sf->error_rate == 0.1);
  assert_true(sf->error_window_s == 0.5);
  int neck = tn_rig_find_joint(r, "neck"), tilt = tn_rig_find_joint(r, "tilt");
  /* its own track wins; the other takes the rig's threshold */
  assert_true(fabs(r->joints[neck].track_rad - 4.5 * DEG) < 1e-15);
  assert_true(fabs(r->joints[tilt].track_rad - 30 * DEG) < 1e-15);
  const tn_rig_channel *c = tn_rig_joint_channel(r, neck);
  assert_true(c->park == 6200);
  assert_true(fabs(c->park_rad - 5 * DEG) < 1e-12); /* 200 / 40 */
  c = tn_rig_joint_channel(r, tilt);
  assert_true(c->park == 6400);
  assert_true(fabs(c->park_rad - -10 * DEG) < 1e-12); /* at its limit */
  tn_rig_free(r);
  tn_diag_free(&d);
}

/* A share of the window under one tick: legal, but every failure faults,
 * which the file should hear about at the key that caused it. */
static void test_error_rate_warning(void **state) {
  (void)state;
  const char *text = BASE "safety:\n  error_rate: 0.01\n";
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  assert_int_equal(load_text(text, &d, &r), 0);
  assert_int_equal(d.n_errors, 0);
  assert_int_equal(d.n_warnings, 1);
  assert_int_equal(d.msgs[0].line, 12);
  assert_int_equal(d.msgs[0].col, 15);
  assert_non_null(strstr(d.msgs[0].text,
                         "error_rate 0.01 of a 1 s window is less than one of "
                         "its 50 ticks at 50 Hz: a single failed tick will be "
                         "a fault"));
  tn_rig_free(r);
  tn_diag_free(&d);
}

/* The loader refuses exactly what the streamer's rule refuses: right at the
 * bound and just past it. 600 s of settling at 50 Hz: vel/acc + range/vel
 * + vel/acc + 8 ticks. */
static void test_limits_streamable_bound(void **state) {
  (void)state;
  /* range 360 deg, acc 100 deg/s^2: settle = 2 v/a + 360/v + 0.16 s.
   * v = 0.6 deg/s: 0.012 + 600 + 0.16 > 600 (refused); v = 0.61: 590.3
   * (accepted). */
  static const struct {
    const char *vel;
    int ok;
  } vels[] = {{"0.6", 0}, {"0.61", 1}, {"300", 1}};
  for (size_t i = 0; i < 3; i++) {
    char text[512];
    snprintf(text, sizeof text,
             "name: t\njoints:\n  - name: a\n    axis: y\n"
             "    limits: {min: -180, max: 180, vel: %s, acc: 100}\n",
             vels[i].vel);
    tn_diag d;
    tn_diag_init(&d);
    tn_rig *r = NULL;
    int rc = load_text(text, &d, &r);
    tn_safety_limits lim = {-M_PI, M_PI, atof(vels[i].vel) * DEG, 100 * DEG};
    int rule = tn_safety_limits_streamable(&lim, 50, NULL, NULL, 0);
    if ((rc == 0) != vels[i].ok)
      dump(&d);
    assert_int_equal(rc == 0, vels[i].ok);
    assert_int_equal(rule == 0, vels[i].ok);
    tn_rig_free(r);
    tn_diag_free(&d);
  }
}

static void test_examples_streamable(void **state) {
  (void)state;
  /* Every bundled rig passes the streamer's rule at its own rate, so the
   * new check refuses none of them (test_examples_load_clean loads them). */
  for (size_t i = 0; i < sizeof example_rigs / sizeof *example_rigs; i++) {
    char rel[64];
    snprintf(rel, sizeof rel, "config/rigs/%s.yaml", example_rigs[i]);
    char *p = src_path(rel);
    tn_rig *r = NULL;
    assert_int_equal(tn_rig_load_file(p, NULL, &r), 0);
    for (int j = 0; j < r->n_joints; j++) {
      const tn_rig_joint *jj = &r->joints[j];
      if (jj->type != TN_RIG_REVOLUTE)
        continue;
      tn_safety_limits lim = {jj->min_rad, jj->max_rad, jj->vel_rad_s,
                              jj->acc_rad_s2};
      assert_int_equal(
          tn_safety_limits_streamable(&lim, r->rate_hz, NULL, NULL, 0), 0);
      /* and the new per-joint keys got their defaults */
      assert_true(jj->track_rad == r->safety.tracking_rad);
      const tn_rig_channel *c = tn_rig_joint_channel(r, j);
      assert_true(c->park >= c->min && c->park <= c->max);
      assert_true(c->park_rad >= jj->min_rad - 1e-9 &&
                  c->park_rad <= jj->max_rad + 1e-9);
    }
    tn_rig_free(r);
    free(p);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_examples_load_clean),
      cmocka_unit_test(test_bust_values),
      cmocka_unit_test(test_units_defaults_and_order),
      cmocka_unit_test(test_ik_parsed),
      cmocka_unit_test(test_aliases),
      cmocka_unit_test(test_single_quoted),
      cmocka_unit_test(test_error_table),
      cmocka_unit_test(test_all_errors_in_one_pass),
      cmocka_unit_test(test_channel_range_warning),
      cmocka_unit_test(test_euler_axis_warning),
      cmocka_unit_test(test_did_you_mean),
      cmocka_unit_test(test_uri_check),
      cmocka_unit_test(test_fault_keys_defaults),
      cmocka_unit_test(test_fault_keys_values),
      cmocka_unit_test(test_error_rate_warning),
      cmocka_unit_test(test_limits_streamable_bound),
      cmocka_unit_test(test_examples_streamable),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_hostile_inputs),
      cmocka_unit_test(test_skelmap_files),
      cmocka_unit_test(test_skelmap_errors),
      cmocka_unit_test(test_skelmap_prefix_and_ties),
      cmocka_unit_test(test_detect_shared_bvh),
      cmocka_unit_test(test_detect_demo_clip),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
