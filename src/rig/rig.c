/* The rig file loader: YAML (through rig_yaml.c) into a tn_rig in SI units,
 * validating as it goes and reporting every problem it can find in one pass.
 * Each section is read even when an earlier one failed, so a file with five
 * mistakes shows five messages. Names are resolved against the joints as
 * written; the joints are sorted parents-first only at the end, when the
 * tree is known to be sound. It does not open devices or check driver
 * options (each driver owns its own option names). */
#include "rig/rig.h"

#include "core/alloc.h"
#include "core/err.h"
#include "hw/device.h"
#include "hw/link.h"
#include "hw/safety.h"
#include "rig/rig_yaml.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG (M_PI / 180.0)
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* Defaults where the file says nothing; docs/rig-file.md lists them. A hobby
 * servo turns 60 degrees in 0.1-0.2 s unloaded, so 300 deg/s is a safe
 * fraction of that; 3000 deg/s^2 reaches it in 0.1 s. */
#define DEFAULT_RATE_HZ 50.0
#define DEFAULT_VEL_DEG_S 300.0
#define DEFAULT_ACC_DEG_S2 3000.0
#define MAX_NAME 63
/* The fault thresholds of the safety section. A hobby servo under load lags
 * its command by a few degrees and a bus servo by less, so 20 degrees held
 * for a quarter second is a servo that is stalled, limp or disconnected,
 * not one that is slow. 5 % of the ticks in a second (3 at 50 Hz) is where
 * retries stop hiding a bad cable. */
#define DEFAULT_TRACKING_DEG 20.0
#define DEFAULT_TRACKING_S 0.25
#define DEFAULT_PARK_S 0.5
#define DEFAULT_ERROR_RATE 0.05
#define DEFAULT_ERROR_WINDOW_S 1.0

/* The canonical bone names as a NULL-terminated list for did-you-mean. */
static void bone_list(const char *names[TN_BONE_COUNT + 1]) {
  for (int i = 0; i < TN_BONE_COUNT; i++)
    names[i] = tn_bone_name(i);
  names[TN_BONE_COUNT] = NULL;
}

static const char *const stop_names[] = {"hold", "ramp_to_rest", "relax", NULL};
static const char *const fault_names[] = {"stop", "disable", "ignore", NULL};

const char *tn_rig_stop_name(tn_rig_stop s) {
  return (unsigned)s < 3 ? stop_names[s] : "?";
}
const char *tn_rig_fault_name(tn_rig_fault f) {
  return (unsigned)f < 3 ? fault_names[f] : "?";
}

/* --- URIs ------------------------------------------------------------------
 */

/* The link layer is the only judge of a URI: tn_link_uri_check runs the same
 * parser, scheme table and backend checks as tn_link_open, so a rig that
 * passes `rig check` never fails to open for its URI's form, and a URI
 * that cannot open is refused here with the link layer's own words. `sim`
 * is the one URI of the rig file that is not a link: the device exists
 * only in the simulator. */
int tn_rig_uri_check(const char *uri, char *why, size_t ws) {
  char dummy[8];
  if (!why || ws == 0) {
    why = dummy;
    ws = sizeof dummy;
  }
  why[0] = '\0';
  if (uri && !strcmp(uri, "sim"))
    return 0;
  return tn_link_uri_check(uri, NULL, why, ws) ? TN_EINVAL : 0;
}

/* --- loader state ------------------------------------------------------------
 */

typedef struct jtmp {
  struct fy_node *node; /* the joint's mapping */
  struct fy_node *name_node;
  struct fy_node *parent_node; /* NULL when absent or null */
  const char *parent_name;     /* NULL for the root */
  int ok;                      /* its name was read */
  int track_set;               /* limits.track given: no safety default */
} jtmp;

typedef struct loader {
  tn_rig_yaml y;
  tn_rig *r;
  jtmp *jt;
  const char **jnames; /* NULL-terminated, file order, for did-you-mean */
  const char **dnames;
  int joints_sound; /* tree checks passed: sorting is safe */
} loader;

static int valid_name(const char *s) {
  size_t n = strlen(s);
  if (n == 0 || n > MAX_NAME)
    return 0;
  for (size_t i = 0; i < n; i++) {
    char c = s[i];
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
          (c >= '0' && c <= '9') || c == '_' || c == '-' || c == '.'))
      return 0;
  }
  return 1;
}

/* Read a name value: string, valid characters. */
static int read_name(loader *L, struct fy_node *v, struct fy_node *at,
                     const char *what, const char **out) {
  if (tn_rig_yaml_str(&L->y, v, at, what, out))
    return -1;
  if (!valid_name(*out)) {
    tn_rig_yaml_error(&L->y, v, at,
                      "%s must be 1..%d letters, digits, '_', '-' or '.'", what,
                      MAX_NAME);
    return -1;
  }
  return 0;
}

static int find_joint_tmp(loader *L, const char *name) {
  for (int i = 0; i < L->r->n_joints; i++)
    if (L->jt[i].ok && !strcmp(L->r->joints[i].name, name))
      return i;
  return -1;
}

static void unknown_ref(loader *L, struct fy_node *at, const char *kind,
                        const char *name, const char *const *cands) {
  const char *near = cands ? tn_rig_did_you_mean(name, cands) : NULL;
  if (near)
    tn_rig_yaml_error(&L->y, at, NULL, "unknown %s '%s'; did you mean '%s'?",
                      kind, name, near);
  else
    tn_rig_yaml_error(&L->y, at, NULL, "unknown %s '%s'", kind, name);
}

/* A joint reference by name: index (file order) or -1 (reported). */
static int ref_joint(loader *L, struct fy_node *v, struct fy_node *at,
                     const char *what) {
  const char *s;
  if (tn_rig_yaml_str(&L->y, v, at, what, &s))
    return -1;
  int j = find_joint_tmp(L, s);
  if (j < 0)
    unknown_ref(L, v ? v : at, "joint", s, L->jnames);
  return j;
}

static int ref_bone(loader *L, struct fy_node *v, struct fy_node *at,
                    const char *what) {
  const char *s;
  if (tn_rig_yaml_str(&L->y, v, at, what, &s))
    return -1;
  int b = tn_bone_parse(s);
  if (b < 0) {
    const char *bone_names[TN_BONE_COUNT + 1];
    bone_list(bone_names);
    const char *near = tn_rig_did_you_mean(s, bone_names);
    if (near)
      tn_rig_yaml_error(&L->y, v, at,
                        "unknown source bone '%s'; did you mean '%s'?", s,
                        near);
    else
      tn_rig_yaml_error(&L->y, v, at,
                        "unknown source bone '%s' (canonical bones: hips, "
                        "spine, chest, neck, head, l_/r_ clavicle, upper_arm, "
                        "forearm, hand, thigh, shin, foot, toe)",
                        s);
    return -1;
  }
  return b;
}

/* --- joints ----------------------------------------------------------------
 */

static const char *const joint_keys[] = {"name", "parent", "offset", "type",
                                         "axis", "limits", "rest",   NULL};
static const char *const limit_keys[] = {"min", "max",   "vel",
                                         "acc", "track", NULL};
static const char *const type_names[] = {"revolute", "fixed", NULL};

static void read_axis(loader *L, struct fy_node *v, struct fy_node *at,
                      tn_rig_joint *j) {
  tn_rig_yaml *y = &L->y;
  const char *s = tn_rig_yaml_text(y, v);
  if (s && !tn_rig_yaml_is_null(v)) {
    static const char *const names[] = {"x", "y", "z", "-x", "-y", "-z", NULL};
    int k;
    if (tn_rig_yaml_word(y, v, at, "axis", names, &k))
      return;
    double sgn = k >= 3 ? -1.0 : 1.0;
    j->axis =
        tn_v3(k % 3 == 0 ? sgn : 0, k % 3 == 1 ? sgn : 0, k % 3 == 2 ? sgn : 0);
    return;
  }
  double a[3];
  if (!tn_rig_yaml_is_seq(v)) {
    tn_rig_yaml_error(y, v, at,
                      "'axis' must be x, y, z, -x, -y, -z or [x, y, z], not %s",
                      tn_rig_yaml_kind(tn_rig_yaml_is_null(v) ? NULL : v));
    return;
  }
  if (tn_rig_yaml_vec3(y, v, at, "axis", a))
    return;
  double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  if (!(n > 1e-9) || !isfinite(n)) {
    tn_rig_yaml_error(y, v, at, "'axis' must not be the zero vector");
    return;
  }
  j->axis = tn_v3(a[0] / n, a[1] / n, a[2] / n);
}

static void read_limits(loader *L, struct fy_node *v, struct fy_node *at,
                        tn_rig_joint *j, const char *jname, int *have,
                        int *track_set) {
  tn_rig_yaml *y = &L->y;
  *have = 0;
  *track_set = 0;
  if (!tn_rig_yaml_is_map(v)) {
    tn_rig_yaml_error(y, v, at,
                      "'limits' must be a mapping {min, max, vel, acc, "
                      "track} in degrees, not %s",
                      tn_rig_yaml_kind(tn_rig_yaml_is_null(v) ? NULL : v));
    return;
  }
  char what[96];
  snprintf(what, sizeof what, "the limits of joint '%s'", jname);
  tn_rig_yaml_keys(y, v, what, limit_keys);
  struct fy_node *kn;
  double mn = 0, mx = 0, vel = DEFAULT_VEL_DEG_S, acc = DEFAULT_ACC_DEG_S2;
  int bad = 0;
  struct fy_node *n_min = tn_rig_yaml_get(y, v, "min", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, v, at, "limits of joint '%s' need 'min' (degrees)",
                      jname);
    bad = 1;
  } else if (tn_rig_yaml_num(y, n_min, kn, "min", &mn)) {
    bad = 1;
  }
  struct fy_node *n_max = tn_rig_yaml_get(y, v, "max", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, v, at, "limits of joint '%s' need 'max' (degrees)",
                      jname);
    bad = 1;
  } else if (tn_rig_yaml_num(y, n_max, kn, "max", &mx)) {
    bad = 1;
  }
  struct fy_node *n = tn_rig_yaml_get(y, v, "vel", &kn);
  if (kn && !tn_rig_yaml_num(y, n, kn, "vel", &vel) && !(vel > 0)) {
    tn_rig_yaml_error(y, n, kn, "'vel' must be greater than 0 deg/s");
    bad = 1;
  }
  struct fy_node *n_vel = kn ? n : NULL;
  n = tn_rig_yaml_get(y, v, "acc", &kn);
  if (kn && !tn_rig_yaml_num(y, n, kn, "acc", &acc) && !(acc > 0)) {
    tn_rig_yaml_error(y, n, kn, "'acc' must be greater than 0 deg/s^2");
    bad = 1;
  }
  struct fy_node *n_acc = kn ? n : NULL;
  double track;
  n = tn_rig_yaml_get(y, v, "track", &kn);
  if (kn && !tn_rig_yaml_num(y, n, kn, "track", &track)) {
    if (!(track > 0 && track <= 360)) {
      tn_rig_yaml_error(y, n, kn,
                        "'track' (the tracking error that faults joint "
                        "'%s') must lie within (0, 360] degrees, not %g",
                        jname, track);
    } else {
      j->track_rad = track * DEG;
      *track_set = 1;
    }
  }
  if (bad)
    return;
  if (fabs(mn) > 360 || fabs(mx) > 360) {
    tn_rig_yaml_error(y, fabs(mn) > 360 ? n_min : n_max, v,
                      "limits of joint '%s' must lie within -360..360 degrees",
                      jname);
    return;
  }
  if (!(mn < mx)) {
    tn_rig_yaml_error(y, n_min, v,
                      "joint '%s': min %g must be less than max %g", jname, mn,
                      mx);
    return;
  }
  j->min_rad = mn * DEG;
  j->max_rad = mx * DEG;
  j->vel_rad_s = vel * DEG;
  j->acc_rad_s2 = acc * DEG;
  /* The streamer's rule (hw/safety.h), checked here so that a rig the
   * checker passes is never refused at play, and a joint so slow that a
   * soft start or a stop would never end is refused before play begins.
   * rate_hz is read before the joints. */
  tn_safety_limits lim = {.min_rad = j->min_rad,
                          .max_rad = j->max_rad,
                          .vel_rad_s = j->vel_rad_s,
                          .acc_rad_s2 = j->acc_rad_s2};
  unsigned culprit = 0;
  char why[240];
  if (tn_safety_limits_streamable(&lim, L->r->rate_hz, &culprit, why,
                                  sizeof why)) {
    struct fy_node *at_node = v;
    const char *hint = "raise 'rate_hz'";
    if (culprit == TN_SAFETY_VEL) {
      at_node = n_vel ? n_vel : v;
      hint = n_vel ? "raise 'vel'" : "give 'vel'";
    } else if (culprit == TN_SAFETY_ACC) {
      at_node = n_acc ? n_acc : v;
      hint = n_acc ? "raise 'acc'" : "give 'acc'";
    }
    tn_rig_yaml_error(y, at_node, v,
                      "limits of joint '%s' are too small to stream: %s; %s",
                      jname, why, hint);
    return;
  }
  *have = 1;
}

static void read_joint(loader *L, struct fy_node *item, int idx) {
  tn_rig_yaml *y = &L->y;
  tn_rig_joint *j = &L->r->joints[idx];
  jtmp *t = &L->jt[idx];
  t->node = item;
  j->parent = -1;
  j->vel_rad_s = DEFAULT_VEL_DEG_S * DEG;
  j->acc_rad_s2 = DEFAULT_ACC_DEG_S2 * DEG;
  tn_rig_yaml_loc(&L->y, item, &j->line, &j->col);
  if (!tn_rig_yaml_is_map(item)) {
    tn_rig_yaml_error(y, item, NULL,
                      "each joint must be a mapping with name, parent, offset, "
                      "axis, limits; not %s",
                      tn_rig_yaml_kind(item));
    return;
  }
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, item, "name", &kn);
  const char *name = NULL;
  char what[96];
  if (!kn) {
    tn_rig_yaml_error(y, item, NULL, "joint needs a 'name'");
  } else if (!read_name(L, v, kn, "joint name", &name)) {
    int dup = find_joint_tmp(L, name);
    if (dup >= 0) {
      tn_rig_yaml_error(y, v, kn,
                        "duplicate joint name '%s' (first declared at %d:%d)",
                        name, L->r->joints[dup].line, L->r->joints[dup].col);
    } else {
      j->name = tn_rig_yaml_strdup(y, name);
      t->ok = j->name != NULL;
      t->name_node = v;
      L->jnames[idx] = j->name;
    }
  }
  snprintf(what, sizeof what, "joint '%s'", name ? name : "?");
  tn_rig_yaml_keys(y, item, what, joint_keys);
  if (!name)
    name = "?";

  v = tn_rig_yaml_get(y, item, "parent", &kn);
  if (kn && !tn_rig_yaml_is_null(v)) {
    const char *p;
    if (!tn_rig_yaml_str(y, v, kn, "parent", &p)) {
      t->parent_name = p;
      t->parent_node = v;
    }
  }
  v = tn_rig_yaml_get(y, item, "offset", &kn);
  if (kn) {
    double o[3];
    if (!tn_rig_yaml_vec3(y, v, kn, "offset", o)) {
      if (fabs(o[0]) > 100 || fabs(o[1]) > 100 || fabs(o[2]) > 100)
        tn_rig_yaml_error(y, v, kn,
                          "'offset' of joint '%s' is over 100 m; offsets are "
                          "metres",
                          name);
      else
        j->offset = tn_v3(o[0], o[1], o[2]);
    }
  }
  int type = TN_RIG_REVOLUTE;
  v = tn_rig_yaml_get(y, item, "type", &kn);
  if (kn && tn_rig_yaml_word(y, v, kn, "joint type", type_names, &type))
    type = TN_RIG_REVOLUTE;
  j->type = (tn_rig_joint_type)type;

  struct fy_node *axn, *lin, *ren;
  struct fy_node *ax = tn_rig_yaml_get(y, item, "axis", &axn);
  struct fy_node *li = tn_rig_yaml_get(y, item, "limits", &lin);
  struct fy_node *re = tn_rig_yaml_get(y, item, "rest", &ren);
  if (j->type == TN_RIG_FIXED) {
    struct fy_node *extra = axn ? axn : lin ? lin : ren;
    if (extra)
      tn_rig_yaml_error(y, extra, NULL,
                        "fixed joint '%s' takes no '%s' (only revolute joints "
                        "move)",
                        name, tn_rig_yaml_text(y, extra));
    return;
  }
  if (!axn)
    tn_rig_yaml_error(
        y, item, NULL,
        "revolute joint '%s' needs an 'axis' (x, y, z or [x, y, z])", name);
  else
    read_axis(L, ax, axn, j);
  int have_limits = 0;
  if (!lin)
    tn_rig_yaml_error(
        y, item, NULL,
        "revolute joint '%s' needs 'limits' {min, max} in degrees", name);
  else
    read_limits(L, li, lin, j, name, &have_limits, &t->track_set);
  double rest = 0;
  int rest_ok = 1;
  if (ren)
    rest_ok = !tn_rig_yaml_num(y, re, ren, "rest", &rest);
  if (rest_ok && have_limits) {
    double mn = j->min_rad / DEG, mx = j->max_rad / DEG;
    if (rest < mn - 1e-9 || rest > mx + 1e-9) {
      if (ren)
        tn_rig_yaml_error(y, re, ren,
                          "rest angle %g of joint '%s' is outside its limits "
                          "[%g, %g]",
                          rest, name, mn, mx);
      else
        tn_rig_yaml_error(y, li, lin,
                          "limits [%g, %g] of joint '%s' do not contain its "
                          "rest angle (0 when 'rest' is not given)",
                          mn, mx, name);
    }
  }
  j->rest_rad = rest * DEG;
}

/* Resolve parents, find roots and cycles. */
static void link_joints(loader *L, struct fy_node *seq_key) {
  tn_rig *r = L->r;
  tn_rig_yaml *y = &L->y;
  int n = r->n_joints, sound = 1, root = -1;
  for (int i = 0; i < n; i++) {
    jtmp *t = &L->jt[i];
    if (!t->ok) {
      sound = 0;
      continue;
    }
    if (!t->parent_name) {
      if (root >= 0) {
        tn_rig_yaml_error(y, t->name_node, NULL,
                          "joint '%s' has no parent, but '%s' (%d:%d) is "
                          "already the root; a rig has one root",
                          r->joints[i].name, r->joints[root].name,
                          r->joints[root].line, r->joints[root].col);
        sound = 0;
      } else {
        root = i;
      }
      continue;
    }
    int p = find_joint_tmp(L, t->parent_name);
    if (p < 0) {
      unknown_ref(L, t->parent_node, "parent joint", t->parent_name, L->jnames);
      sound = 0;
    } else if (p == i) {
      tn_rig_yaml_error(y, t->parent_node, NULL, "joint '%s' is its own parent",
                        t->parent_name);
      sound = 0;
    } else {
      r->joints[i].parent = p;
    }
  }
  /* A joint whose parent chain does not end within n steps is on a cycle or
   * hangs off one; report each cycle once, at its first joint in the file. */
  char *on_cycle = tn_calloc((size_t)n + 1, 1);
  if (!on_cycle) {
    y->nomem = 1;
    return;
  }
  for (int i = 0; i < n; i++) {
    int k = i, steps = 0;
    while (k >= 0 && steps <= n) {
      k = r->joints[k].parent;
      steps++;
    }
    if (k < 0)
      continue;
    sound = 0;
    /* Walk n steps to land on the cycle itself, then collect it. */
    k = i;
    for (int s = 0; s < n; s++)
      k = r->joints[k].parent;
    if (on_cycle[k])
      continue;
    int first = k;
    char path[300];
    size_t len = 0;
    int m = k;
    do {
      on_cycle[m] = 1;
      if (m < first)
        first = m;
      m = r->joints[m].parent;
    } while (m != k);
    m = first;
    do {
      if (len < sizeof path - 80)
        len += (size_t)snprintf(path + len, sizeof path - len, "%s -> ",
                                r->joints[m].name);
      m = r->joints[m].parent;
    } while (m != first);
    snprintf(path + len, sizeof path - len, "%s", r->joints[first].name);
    tn_rig_yaml_error(y, L->jt[first].parent_node, NULL,
                      "joint parents form a cycle: %s", path);
  }
  tn_free(on_cycle);
  if (n > 0 && root < 0 && sound) {
    tn_rig_yaml_error(y, seq_key, NULL,
                      "no root joint (one joint has no parent)");
    sound = 0;
  }
  L->joints_sound = sound;
}

static void read_joints(loader *L, struct fy_node *seq, struct fy_node *key) {
  tn_rig_yaml *y = &L->y;
  if (!tn_rig_yaml_is_seq(seq)) {
    tn_rig_yaml_error(y, seq, key, "'joints' must be a list of joints, not %s",
                      tn_rig_yaml_kind(tn_rig_yaml_is_null(seq) ? NULL : seq));
    return;
  }
  int n = fy_node_sequence_item_count(seq);
  if (n > TN_RIG_MAX_JOINTS) {
    tn_rig_yaml_error(y, seq, key, "too many joints (%d; at most %d)", n,
                      TN_RIG_MAX_JOINTS);
    return;
  }
  if (n <= 0) {
    tn_rig_yaml_error(y, seq, key, "'joints' is empty; a rig needs a joint");
    return;
  }
  L->r->joints = tn_calloc((size_t)n, sizeof *L->r->joints);
  L->jt = tn_calloc((size_t)n, sizeof *L->jt);
  L->jnames = tn_calloc((size_t)n + 1, sizeof *L->jnames);
  if (!L->r->joints || !L->jt || !L->jnames) {
    y->nomem = 1;
    return;
  }
  void *it = NULL;
  struct fy_node *item;
  int i = 0;
  while (i < n && (item = tn_rig_yaml_next_item(y, seq, &it)) != NULL) {
    L->r->n_joints = i + 1;
    read_joint(L, tn_rig_yaml_deref(y, item), i);
    i++;
  }
  /* jnames must stay NULL-terminated for did-you-mean even with gaps. */
  int w = 0;
  for (int k = 0; k < L->r->n_joints; k++)
    if (L->jt[k].ok)
      L->jnames[w++] = L->r->joints[k].name;
  L->jnames[w] = NULL;
  link_joints(L, key);
}

/* --- devices ---------------------------------------------------------------
 */

static const char *const device_keys[] = {"name", "driver", "uri", "options",
                                          NULL};

static void read_device(loader *L, struct fy_node *item, int idx) {
  tn_rig_yaml *y = &L->y;
  tn_rig_device *dv = &L->r->devices[idx];
  tn_rig_yaml_loc(&L->y, item, &dv->line, &dv->col);
  if (!tn_rig_yaml_is_map(item)) {
    tn_rig_yaml_error(y, item, NULL,
                      "each device must be a mapping {name, driver, uri, "
                      "options}, not %s",
                      tn_rig_yaml_kind(item));
    return;
  }
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, item, "name", &kn);
  const char *name = NULL;
  if (!kn) {
    tn_rig_yaml_error(y, item, NULL, "device needs a 'name'");
  } else if (!read_name(L, v, kn, "device name", &name)) {
    for (int k = 0; k < idx; k++)
      if (L->r->devices[k].name && !strcmp(L->r->devices[k].name, name)) {
        tn_rig_yaml_error(
            y, v, kn, "duplicate device name '%s' (first declared at %d:%d)",
            name, L->r->devices[k].line, L->r->devices[k].col);
        name = NULL;
        break;
      }
    if (name)
      dv->name = tn_rig_yaml_strdup(y, name);
  }
  char what[96];
  snprintf(what, sizeof what, "device '%s'", name ? name : "?");
  tn_rig_yaml_keys(y, item, what, device_keys);
  v = tn_rig_yaml_get(y, item, "driver", &kn);
  int drv;
  if (!kn)
    tn_rig_yaml_error(y, item, NULL, "device '%s' needs a 'driver'",
                      name ? name : "?");
  else if (!tn_rig_yaml_word(y, v, kn, "driver", tn_hw_driver_names(), &drv))
    dv->driver = tn_rig_yaml_strdup(y, tn_hw_driver_names()[drv]);
  v = tn_rig_yaml_get(y, item, "uri", &kn);
  const char *uri;
  if (!kn) {
    tn_rig_yaml_error(y, item, NULL,
                      "device '%s' needs a 'uri' (serial:/dev/ttyACM0, "
                      "tcp:HOST:PORT, can:can0, usb:VID:PID, sim ...)",
                      name ? name : "?");
  } else if (!tn_rig_yaml_str(y, v, kn, "uri", &uri)) {
    char why[200];
    if (tn_rig_uri_check(uri, why, sizeof why))
      tn_rig_yaml_error(y, v, kn, "bad URI '%.60s': %s", uri, why);
    else
      dv->uri = tn_rig_yaml_strdup(y, uri);
  }
  v = tn_rig_yaml_get(y, item, "options", &kn);
  if (!kn || tn_rig_yaml_is_null(v))
    return;
  if (!tn_rig_yaml_is_map(v)) {
    tn_rig_yaml_error(y, v, kn, "'options' must be a mapping of key: value");
    return;
  }
  int n = fy_node_mapping_item_count(v);
  if (n > TN_RIG_MAX_OPTIONS) {
    tn_rig_yaml_error(y, v, kn, "too many options (%d; at most %d)", n,
                      TN_RIG_MAX_OPTIONS);
    return;
  }
  if (n <= 0)
    return;
  dv->options = tn_calloc((size_t)n, sizeof *dv->options);
  if (!dv->options) {
    y->nomem = 1;
    return;
  }
  void *it = NULL;
  struct fy_node_pair *p;
  while (dv->n_options < n && (p = tn_rig_yaml_next_pair(y, v, &it)) != NULL) {
    struct fy_node *k = fy_node_pair_key(p);
    struct fy_node *val = tn_rig_yaml_deref(y, fy_node_pair_value(p));
    const char *ks, *vs;
    if (tn_rig_yaml_str(y, k, NULL, "option key", &ks))
      continue;
    if (tn_rig_yaml_is_null(val)) {
      tn_rig_yaml_error(y, k, NULL, "option '%s' has no value", ks);
      continue;
    }
    if (!tn_rig_yaml_text(y, val)) {
      tn_rig_yaml_error(y, val, k, "option '%s' must be a single value, not %s",
                        ks, tn_rig_yaml_kind(val));
      continue;
    }
    vs = tn_rig_yaml_text(y, val);
    /* Option names belong to the driver; when it is built in, check the
     * key here so the mistake gets a line number (values are checked when
     * the device opens). */
    const tn_dev_ops *ops = dv->driver ? tn_dev_driver_find(dv->driver) : NULL;
    if (ops) {
      const char *known[TN_RIG_MAX_OPTIONS + 3];
      int nk = 0;
      known[nk++] = "timeout_ms";
      known[nk++] = "interbyte_ms";
      for (int q = 0;
           ops->options && ops->options[q] && nk < TN_RIG_MAX_OPTIONS; q++)
        known[nk++] = ops->options[q];
      known[nk] = NULL;
      int ok = 0;
      for (int q = 0; q < nk && !ok; q++)
        ok = !strcmp(ks, known[q]);
      if (!ok) {
        const char *near = tn_rig_did_you_mean(ks, known);
        char list[256];
        size_t w = 0;
        list[0] = '\0';
        for (int q = 0; q < nk && w < sizeof list - 40; q++)
          w += (size_t)snprintf(list + w, sizeof list - w, "%s%s",
                                q ? ", " : "", known[q]);
        if (near)
          tn_rig_yaml_error(y, k, NULL,
                            "unknown option '%s' for driver %s; did you mean "
                            "'%s'?",
                            ks, dv->driver, near);
        else
          tn_rig_yaml_error(y, k, NULL,
                            "unknown option '%s' for driver %s (known: %s)", ks,
                            dv->driver, list);
        continue;
      }
    }
    tn_hw_option *o = &dv->options[dv->n_options++];
    o->key = tn_rig_yaml_strdup(y, ks);
    o->value = tn_rig_yaml_strdup(y, vs);
  }
}

static void read_devices(loader *L, struct fy_node *seq, struct fy_node *key) {
  tn_rig_yaml *y = &L->y;
  if (tn_rig_yaml_is_null(seq))
    return;
  if (!tn_rig_yaml_is_seq(seq)) {
    tn_rig_yaml_error(y, seq, key,
                      "'devices' must be a list of devices, not %s",
                      tn_rig_yaml_kind(seq));
    return;
  }
  int n = fy_node_sequence_item_count(seq);
  if (n > TN_RIG_MAX_DEVICES) {
    tn_rig_yaml_error(y, seq, key, "too many devices (%d; at most %d)", n,
                      TN_RIG_MAX_DEVICES);
    return;
  }
  if (n <= 0)
    return;
  L->r->devices = tn_calloc((size_t)n, sizeof *L->r->devices);
  L->dnames = tn_calloc((size_t)n + 1, sizeof *L->dnames);
  if (!L->r->devices || !L->dnames) {
    y->nomem = 1;
    return;
  }
  void *it = NULL;
  struct fy_node *item;
  while (L->r->n_devices < n &&
         (item = tn_rig_yaml_next_item(y, seq, &it)) != NULL) {
    int i = L->r->n_devices++;
    read_device(L, tn_rig_yaml_deref(y, item), i);
  }
  int w = 0;
  for (int k = 0; k < L->r->n_devices; k++)
    if (L->r->devices[k].name)
      L->dnames[w++] = L->r->devices[k].name;
  L->dnames[w] = NULL;
}

/* --- channels --------------------------------------------------------------
 */

static const char *const channel_keys[] = {
    "device", "channel", "zero", "units_per_deg", "min", "max", "park", NULL};

static int req_num(loader *L, struct fy_node *map, const char *key,
                   const char *owner, double *out) {
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(&L->y, map, key, &kn);
  if (!kn) {
    tn_rig_yaml_error(&L->y, map, NULL, "%s needs '%s'", owner, key);
    return -1;
  }
  return tn_rig_yaml_num(&L->y, v, kn, key, out);
}

static void read_channel(loader *L, struct fy_node *key, struct fy_node *spec) {
  tn_rig_yaml *y = &L->y;
  tn_rig *r = L->r;
  const char *jn;
  if (tn_rig_yaml_str(y, key, spec, "channel joint", &jn))
    return;
  int j = find_joint_tmp(L, jn);
  if (j < 0)
    unknown_ref(L, key, "joint", jn, L->jnames);
  else if (r->joints[j].type == TN_RIG_FIXED) {
    tn_rig_yaml_error(y, key, NULL,
                      "joint '%s' is fixed and cannot have a "
                      "channel",
                      jn);
    j = -1;
  }
  char owner[96];
  snprintf(owner, sizeof owner, "channel of joint '%s'", jn);
  if (!tn_rig_yaml_is_map(spec)) {
    tn_rig_yaml_error(y, spec, key,
                      "%s must be a mapping {device, channel, zero, "
                      "units_per_deg, min, max}, not %s",
                      owner, tn_rig_yaml_kind(spec));
    return;
  }
  tn_rig_yaml_keys(y, spec, owner, channel_keys);
  tn_rig_channel c;
  memset(&c, 0, sizeof c);
  c.joint = j;
  c.device = -1;
  tn_rig_yaml_loc(&L->y, key, &c.line, &c.col);
  int bad = j < 0;
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, spec, "device", &kn);
  if (!kn) {
    if (r->n_devices == 1 && r->devices[0].name) {
      c.device = 0; /* one device: naming it would be noise */
    } else {
      tn_rig_yaml_error(y, spec, key, "%s needs 'device'", owner);
      bad = 1;
    }
  } else {
    const char *dn;
    if (tn_rig_yaml_str(y, v, kn, "device", &dn)) {
      bad = 1;
    } else {
      c.device = tn_rig_find_device(r, dn);
      if (c.device < 0) {
        unknown_ref(L, v, "device", dn, L->dnames);
        bad = 1;
      }
    }
  }
  struct fy_node *chn = tn_rig_yaml_get(y, spec, "channel", &kn);
  struct fy_node *chk = kn;
  if (!kn) {
    tn_rig_yaml_error(y, spec, key, "%s needs 'channel' (number or bus ID)",
                      owner);
    bad = 1;
  } else if (tn_rig_yaml_int(y, chn, kn, "channel", 0, 0x1FFFFFFF,
                             &c.channel)) {
    bad = 1;
  }
  double upd = 0;
  struct fy_node *zn = tn_rig_yaml_get(y, spec, "zero", NULL);
  struct fy_node *mnn = tn_rig_yaml_get(y, spec, "min", NULL);
  int zero_ok = !req_num(L, spec, "zero", owner, &c.zero);
  if (!zero_ok)
    bad = 1;
  if (req_num(L, spec, "units_per_deg", owner, &upd))
    bad = 1;
  else if (upd == 0) {
    tn_rig_yaml_error(y, tn_rig_yaml_get(y, spec, "units_per_deg", NULL), spec,
                      "'units_per_deg' must not be 0 (its sign gives the "
                      "direction)");
    bad = 1;
  }
  int mm_ok = !req_num(L, spec, "min", owner, &c.min);
  mm_ok &= !req_num(L, spec, "max", owner, &c.max);
  if (!mm_ok) {
    bad = 1;
  } else if (!(c.min < c.max)) {
    tn_rig_yaml_error(y, mnn, spec, "%s: min %g must be less than max %g",
                      owner, c.min, c.max);
    bad = 1;
  } else if (zero_ok && (c.zero < c.min || c.zero > c.max)) {
    tn_rig_yaml_error(y, zn, spec,
                      "%s: range [%g, %g] does not contain zero %g", owner,
                      c.min, c.max, c.zero);
    bad = 1;
  }
  struct fy_node *pkk;
  struct fy_node *pkn = tn_rig_yaml_get(y, spec, "park", &pkk);
  double park = 0;
  if (pkk && tn_rig_yaml_num(y, pkn, pkk, "park", &park))
    bad = 1;
  if (bad)
    return;
  c.units_per_rad = upd / DEG;
  const tn_rig_joint *jp = &r->joints[j];
  if (pkk) {
    /* Where the servo is left when the figure is switched off, and so the
     * first command of the next show for a servo that cannot say where it
     * is: it must be a value the streamer may send. */
    if (park < c.min || park > c.max) {
      tn_rig_yaml_error(y, pkn, pkk,
                        "%s: park %g is outside the channel range [%g, %g]",
                        owner, park, c.min, c.max);
      return;
    }
    double a = (park - c.zero) / c.units_per_rad;
    if (jp->max_rad > jp->min_rad &&
        (a < jp->min_rad - 1e-9 || a > jp->max_rad + 1e-9)) {
      tn_rig_yaml_error(y, pkn, pkk,
                        "%s: park %g is %g deg, outside the joint's limits "
                        "[%g, %g] (nothing may command a joint outside them)",
                        owner, park, a / DEG, jp->min_rad / DEG,
                        jp->max_rad / DEG);
      return;
    }
    c.park = park;
  } else {
    /* The rest pose, where the figure is parked unless the file says
     * otherwise; clamped as the driver would clamp it. */
    double at_rest = c.zero + c.units_per_rad * jp->rest_rad;
    c.park = at_rest < c.min ? c.min : at_rest > c.max ? c.max : at_rest;
  }
  c.park_rad = (c.park - c.zero) / c.units_per_rad;
  for (int k = 0; k < r->n_channels; k++)
    if (r->channels[k].device == c.device &&
        r->channels[k].channel == c.channel) {
      tn_rig_yaml_error(y, chn, chk,
                        "channel %ld of device '%s' is already used by joint "
                        "'%s' (%d:%d)",
                        c.channel, r->devices[c.device].name,
                        r->joints[r->channels[k].joint].name,
                        r->channels[k].line, r->channels[k].col);
      return;
    }
  /* The joint limits should fit the servo's range; if not, the device range
   * wins and the joint cannot reach its limit. Worth saying, not fatal. */
  const tn_rig_joint *jj = &r->joints[j];
  if (jj->max_rad > jj->min_rad) {
    double a = c.zero + c.units_per_rad * jj->min_rad;
    double b = c.zero + c.units_per_rad * jj->max_rad;
    double lo = a < b ? a : b, hi = a < b ? b : a;
    if (lo < c.min - 0.5 || hi > c.max + 0.5)
      tn_rig_yaml_warning(y, key, NULL,
                          "joint '%s' limits [%g, %g] deg map to [%g, %g], "
                          "outside the channel range [%g, %g]; the channel "
                          "range will clip",
                          jn, jj->min_rad / DEG, jj->max_rad / DEG, lo, hi,
                          c.min, c.max);
  }
  r->channels[r->n_channels++] = c;
}

static void read_channels(loader *L, struct fy_node *map, struct fy_node *key) {
  tn_rig_yaml *y = &L->y;
  if (tn_rig_yaml_is_null(map))
    return;
  if (!tn_rig_yaml_is_map(map)) {
    tn_rig_yaml_error(y, map, key,
                      "'channels' must be a mapping of joint: {device, "
                      "channel, ...}, not %s",
                      tn_rig_yaml_kind(map));
    return;
  }
  int n = fy_node_mapping_item_count(map);
  if (n <= 0)
    return;
  if (n > TN_RIG_MAX_JOINTS) {
    tn_rig_yaml_error(y, map, key, "too many channels (%d; at most %d)", n,
                      TN_RIG_MAX_JOINTS);
    return;
  }
  L->r->channels = tn_calloc((size_t)n, sizeof *L->r->channels);
  if (!L->r->channels) {
    y->nomem = 1;
    return;
  }
  void *it = NULL;
  struct fy_node_pair *p;
  while ((p = tn_rig_yaml_next_pair(y, map, &it)) != NULL &&
         L->r->n_channels < n)
    read_channel(L, fy_node_pair_key(p),
                 tn_rig_yaml_deref(y, fy_node_pair_value(p)));
}

/* --- retarget --------------------------------------------------------------
 */

static const char *const retarget_keys[] = {"source_map", "joints", "ik", NULL};
static const char *const map_keys[] = {
    "bone", "weights", "relative_to", "component", "gain", "offset_deg", NULL};
static const char *const ik_keys[] = {"chain", "effector", "target", "base",
                                      "scale", "weight",   NULL};

/* "twist" or "euler:ZXY:0". */
static int parse_component(const char *s, tn_rig_map *m) {
  if (!strcmp(s, "twist")) {
    m->component = TN_RIG_TWIST;
    return 0;
  }
  static const char *const orders[] = {"XYZ", "XZY", "YXZ",
                                       "YZX", "ZXY", "ZYX"};
  if (strncmp(s, "euler:", 6) || strlen(s) != 11 || s[9] != ':')
    return -1;
  for (int o = 0; o < 6; o++)
    if (!strncmp(s + 6, orders[o], 3) && s[10] >= '0' && s[10] <= '2') {
      m->component = TN_RIG_EULER;
      m->order = (tn_euler_order)o;
      m->euler_index = s[10] - '0';
      return 0;
    }
  return -1;
}

static void read_map(loader *L, struct fy_node *key, struct fy_node *spec) {
  tn_rig_yaml *y = &L->y;
  tn_rig *r = L->r;
  const char *jn;
  if (tn_rig_yaml_str(y, key, spec, "retargeted joint", &jn))
    return;
  int j = find_joint_tmp(L, jn);
  int bad = 0;
  if (j < 0) {
    unknown_ref(L, key, "joint", jn, L->jnames);
    bad = 1;
  } else if (r->joints[j].type == TN_RIG_FIXED) {
    tn_rig_yaml_error(y, key, NULL,
                      "joint '%s' is fixed and cannot be "
                      "retargeted",
                      jn);
    bad = 1;
  }
  char owner[96];
  snprintf(owner, sizeof owner, "retarget of joint '%s'", jn);
  if (!tn_rig_yaml_is_map(spec)) {
    tn_rig_yaml_error(y, spec, key,
                      "%s must be a mapping {bone, component, gain, "
                      "offset_deg}, not %s",
                      owner, tn_rig_yaml_kind(spec));
    return;
  }
  tn_rig_yaml_keys(y, spec, owner, map_keys);
  tn_rig_map m;
  memset(&m, 0, sizeof m);
  m.joint = j;
  m.relative_to = TN_BONE_NONE;
  m.gain = 1.0;
  for (int q = 0; q < TN_RIG_MAX_SOURCES; q++)
    m.weights[q] = 1.0;
  tn_rig_yaml_loc(&L->y, key, &m.line, &m.col);
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, spec, "bone", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, spec, key,
                      "%s needs 'bone' (a canonical source bone "
                      "or a list of them)",
                      owner);
    bad = 1;
  } else if (tn_rig_yaml_is_seq(v)) {
    int cnt = fy_node_sequence_item_count(v);
    if (cnt < 1 || cnt > TN_RIG_MAX_SOURCES) {
      tn_rig_yaml_error(y, v, kn, "'bone' lists 1..%d bones, not %d",
                        TN_RIG_MAX_SOURCES, cnt);
      bad = 1;
    } else {
      void *it = NULL;
      struct fy_node *c;
      while (m.n_sources < cnt && (c = tn_rig_yaml_next_item(y, v, &it))) {
        int b = ref_bone(L, tn_rig_yaml_deref(y, c), c, "bone");
        if (b < 0)
          bad = 1;
        for (int q = 0; b >= 0 && q < m.n_sources; q++)
          if (m.sources[q] == b) {
            tn_rig_yaml_error(y, c, NULL, "bone '%s' is listed twice",
                              tn_bone_name(b));
            bad = 1;
          }
        m.sources[m.n_sources++] = b;
      }
    }
  } else {
    int b = ref_bone(L, v, kn, "bone");
    if (b < 0)
      bad = 1;
    m.sources[0] = b;
    m.n_sources = 1;
  }
  v = tn_rig_yaml_get(y, spec, "weights", &kn);
  if (kn) {
    int cnt = tn_rig_yaml_is_seq(v) ? fy_node_sequence_item_count(v) : -1;
    if (cnt != m.n_sources) {
      tn_rig_yaml_error(y, v, kn,
                        "'weights' must be a list of %d numbers, one per bone",
                        m.n_sources);
      bad = 1;
    } else {
      void *it = NULL;
      struct fy_node *c;
      int q = 0;
      while (q < cnt && (c = tn_rig_yaml_next_item(y, v, &it))) {
        double w = 1;
        if (tn_rig_yaml_num(y, tn_rig_yaml_deref(y, c), c, "weight", &w)) {
          bad = 1;
        } else if (w < -4 || w > 4) {
          tn_rig_yaml_error(y, c, NULL, "a bone weight must lie within -4..4");
          bad = 1;
        }
        m.weights[q++] = w;
      }
    }
  }
  v = tn_rig_yaml_get(y, spec, "relative_to", &kn);
  if (kn && !tn_rig_yaml_is_null(v)) {
    m.relative_to = ref_bone(L, v, kn, "relative_to");
    if (m.relative_to < 0)
      bad = 1;
    for (int q = 0; q < m.n_sources; q++)
      if (m.relative_to >= 0 && m.sources[q] == m.relative_to) {
        tn_rig_yaml_error(y, v, kn,
                          "'relative_to' names bone '%s', which is also the "
                          "source; the angle would always be 0",
                          tn_bone_name(m.relative_to));
        bad = 1;
      }
  }
  v = tn_rig_yaml_get(y, spec, "component", &kn);
  if (kn) {
    const char *cs;
    if (tn_rig_yaml_str(y, v, kn, "component", &cs)) {
      bad = 1;
    } else if (parse_component(cs, &m)) {
      tn_rig_yaml_error(y, v, kn,
                        "bad component '%.40s': expected 'twist' or "
                        "'euler:ORDER:INDEX' (ORDER one of XYZ XZY YXZ YZX ZXY "
                        "ZYX, INDEX 0..2), as in euler:YXZ:0",
                        cs);
      bad = 1;
    } else if (m.component == TN_RIG_EULER && j >= 0) {
      /* An Euler angle about one axis driving a servo that turns about
       * another is almost always a copy-paste slip in a chain. */
      char want = cs[6 + m.euler_index];
      const tn_vec3 a = r->joints[j].axis;
      char have = fabs(a.x) == 1   ? 'X'
                  : fabs(a.y) == 1 ? 'Y'
                  : fabs(a.z) == 1 ? 'Z'
                                   : 0;
      if (have && have != want)
        tn_rig_yaml_warning(y, v, kn,
                            "joint '%s' turns about %c, but '%s' is the angle "
                            "about %c",
                            jn, have, cs, want);
    }
  }
  v = tn_rig_yaml_get(y, spec, "gain", &kn);
  if (kn && tn_rig_yaml_num(y, v, kn, "gain", &m.gain))
    bad = 1;
  else if (kn && fabs(m.gain) > 100) {
    tn_rig_yaml_error(y, v, kn, "'gain' must lie within -100..100");
    bad = 1;
  }
  double off = 0;
  v = tn_rig_yaml_get(y, spec, "offset_deg", &kn);
  if (kn && tn_rig_yaml_num(y, v, kn, "offset_deg", &off))
    bad = 1;
  else if (fabs(off) > 360) {
    tn_rig_yaml_error(y, v, kn, "'offset_deg' must lie within -360..360");
    bad = 1;
  }
  m.offset_rad = off * DEG;
  if (!bad)
    r->maps[r->n_maps++] = m;
}

static void read_ik(loader *L, struct fy_node *item) {
  tn_rig_yaml *y = &L->y;
  tn_rig *r = L->r;
  if (!tn_rig_yaml_is_map(item)) {
    tn_rig_yaml_error(y, item, NULL,
                      "each IK group must be a mapping {chain, effector, "
                      "target, base, scale, weight}, not %s",
                      tn_rig_yaml_kind(item));
    return;
  }
  tn_rig_yaml_keys(y, item, "IK group", ik_keys);
  tn_rig_ik g;
  memset(&g, 0, sizeof g);
  g.scale_auto = 1;
  g.scale = 1.0;
  g.weight = 1.0;
  g.target_bone = g.base_bone = -1;
  tn_rig_yaml_loc(&L->y, item, &g.line, &g.col);
  int bad = 0;
  int chain[TN_RIG_MAX_IK_CHAIN];
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, item, "chain", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, item, NULL,
                      "IK group needs 'chain' (a list of rig "
                      "joints, root to tip)");
    bad = 1;
  } else if (!tn_rig_yaml_is_seq(v) || fy_node_sequence_item_count(v) < 1 ||
             fy_node_sequence_item_count(v) > TN_RIG_MAX_IK_CHAIN) {
    tn_rig_yaml_error(y, v, kn, "'chain' must list 1..%d rig joints",
                      TN_RIG_MAX_IK_CHAIN);
    bad = 1;
  } else {
    void *it = NULL;
    struct fy_node *c, *prev_node = NULL;
    int cnt = fy_node_sequence_item_count(v);
    while (g.n_chain < cnt && (c = tn_rig_yaml_next_item(y, v, &it))) {
      struct fy_node *cv = tn_rig_yaml_deref(y, c);
      int j = ref_joint(L, cv, c, "chain joint");
      if (j < 0) {
        bad = 1;
      } else if (g.n_chain > 0 && chain[g.n_chain - 1] >= 0 &&
                 r->joints[j].parent != chain[g.n_chain - 1]) {
        tn_rig_yaml_error(y, cv, c,
                          "IK chain: '%s' is not a child of '%s'; list the "
                          "chain root to tip along parent links",
                          r->joints[j].name,
                          r->joints[chain[g.n_chain - 1]].name);
        bad = 1;
      }
      (void)prev_node;
      prev_node = cv;
      chain[g.n_chain++] = j;
    }
    int movable = 0;
    for (int q = 0; q < g.n_chain; q++)
      movable |= chain[q] >= 0 && r->joints[chain[q]].type == TN_RIG_REVOLUTE;
    if (!bad && !movable) {
      tn_rig_yaml_error(y, v, kn, "IK chain has no revolute joint");
      bad = 1;
    }
  }
  v = tn_rig_yaml_get(y, item, "effector", &kn);
  double e[3] = {0, 0, 0};
  if (kn && tn_rig_yaml_vec3(y, v, kn, "effector", e))
    bad = 1;
  g.effector = tn_v3(e[0], e[1], e[2]);
  v = tn_rig_yaml_get(y, item, "target", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, item, NULL, "IK group needs 'target' (a source bone)");
    bad = 1;
  } else if ((g.target_bone = ref_bone(L, v, kn, "target")) < 0) {
    bad = 1;
  }
  v = tn_rig_yaml_get(y, item, "base", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, item, NULL, "IK group needs 'base' (a source bone)");
    bad = 1;
  } else if ((g.base_bone = ref_bone(L, v, kn, "base")) < 0) {
    bad = 1;
  } else if (g.base_bone == g.target_bone) {
    tn_rig_yaml_error(y, v, kn, "IK 'base' and 'target' are the same bone");
    bad = 1;
  }
  v = tn_rig_yaml_get(y, item, "scale", &kn);
  if (kn) {
    const char *s = tn_rig_yaml_text(y, v);
    if (s && !strcmp(s, "auto")) {
      g.scale_auto = 1;
    } else if (tn_rig_yaml_num(y, v, kn, "scale", &g.scale)) {
      bad = 1;
    } else if (!(g.scale > 0)) {
      tn_rig_yaml_error(y, v, kn, "'scale' must be 'auto' or a number > 0");
      bad = 1;
    } else {
      g.scale_auto = 0;
    }
  }
  v = tn_rig_yaml_get(y, item, "weight", &kn);
  if (kn) {
    if (tn_rig_yaml_num(y, v, kn, "weight", &g.weight)) {
      bad = 1;
    } else if (g.weight < 0 || g.weight > 1) {
      tn_rig_yaml_error(y, v, kn, "'weight' must lie within 0..1");
      bad = 1;
    }
  }
  if (bad)
    return;
  g.chain = tn_calloc((size_t)g.n_chain, sizeof *g.chain);
  if (!g.chain) {
    y->nomem = 1;
    return;
  }
  memcpy(g.chain, chain, (size_t)g.n_chain * sizeof *chain);
  r->ik[r->n_ik++] = g;
}

static void read_retarget(loader *L, struct fy_node *map, struct fy_node *key) {
  tn_rig_yaml *y = &L->y;
  tn_rig *r = L->r;
  if (tn_rig_yaml_is_null(map))
    return;
  if (!tn_rig_yaml_is_map(map)) {
    tn_rig_yaml_error(y, map, key,
                      "'retarget' must be a mapping {source_map, joints, ik}, "
                      "not %s",
                      tn_rig_yaml_kind(map));
    return;
  }
  tn_rig_yaml_keys(y, map, "retarget", retarget_keys);
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, map, "source_map", &kn);
  const char *s;
  if (kn && !tn_rig_yaml_is_null(v) && !read_name(L, v, kn, "'source_map'", &s))
    r->source_map = tn_rig_yaml_strdup(y, s);
  v = tn_rig_yaml_get(y, map, "joints", &kn);
  if (kn && !tn_rig_yaml_is_null(v)) {
    if (!tn_rig_yaml_is_map(v)) {
      tn_rig_yaml_error(y, v, kn,
                        "'retarget.joints' must be a mapping of rig joint: "
                        "{bone, component, ...}, not %s",
                        tn_rig_yaml_kind(v));
    } else {
      int n = fy_node_mapping_item_count(v);
      if (n > TN_RIG_MAX_JOINTS) {
        tn_rig_yaml_error(y, v, kn, "too many retargeted joints");
      } else if (n > 0) {
        r->maps = tn_calloc((size_t)n, sizeof *r->maps);
        if (!r->maps) {
          y->nomem = 1;
          return;
        }
        void *it = NULL;
        struct fy_node_pair *p;
        while (r->n_maps < n && (p = tn_rig_yaml_next_pair(y, v, &it)) != NULL)
          read_map(L, fy_node_pair_key(p),
                   tn_rig_yaml_deref(y, fy_node_pair_value(p)));
      }
    }
  }
  v = tn_rig_yaml_get(y, map, "ik", &kn);
  if (kn && !tn_rig_yaml_is_null(v)) {
    if (!tn_rig_yaml_is_seq(v)) {
      tn_rig_yaml_error(y, v, kn, "'ik' must be a list of IK groups, not %s",
                        tn_rig_yaml_kind(v));
      return;
    }
    int n = fy_node_sequence_item_count(v);
    if (n > TN_RIG_MAX_JOINTS) {
      tn_rig_yaml_error(y, v, kn, "too many IK groups");
      return;
    }
    if (n <= 0)
      return;
    r->ik = tn_calloc((size_t)n, sizeof *r->ik);
    if (!r->ik) {
      y->nomem = 1;
      return;
    }
    void *it = NULL;
    struct fy_node *item;
    int seen = 0;
    while (seen++ < n && (item = tn_rig_yaml_next_item(y, v, &it)) != NULL)
      read_ik(L, tn_rig_yaml_deref(y, item));
  }
}

/* --- safety ----------------------------------------------------------------
 */

static const char *const safety_keys[] = {
    "soft_start_s", "stop",           "watchdog_ms", "on_fault",
    "max_errors",   "tracking_deg",   "tracking_s",  "park_s",
    "error_rate",   "error_window_s", NULL};

/* A number under key within [lo, hi] (lo excluded when lo_open): 0 with *out
 * set, or -1 (absent, or reported with its range and unit). */
static int safety_num(loader *L, struct fy_node *map, const char *key,
                      double lo, int lo_open, double hi, const char *unit,
                      double *out) {
  tn_rig_yaml *y = &L->y;
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, map, key, &kn);
  double d;
  if (!kn || tn_rig_yaml_num(y, v, kn, key, &d))
    return -1;
  if (!((lo_open ? d > lo : d >= lo) && d <= hi)) {
    tn_rig_yaml_error(y, v, kn, "'%s' must lie within %c%g, %g] %s, not %g",
                      key, lo_open ? '(' : '[', lo, hi, unit, d);
    return -1;
  }
  *out = d;
  return 0;
}

static void read_safety(loader *L, struct fy_node *map, struct fy_node *key) {
  tn_rig_yaml *y = &L->y;
  tn_rig_safety *s = &L->r->safety;
  if (tn_rig_yaml_is_null(map))
    return;
  if (!tn_rig_yaml_is_map(map)) {
    tn_rig_yaml_error(y, map, key, "'safety' must be a mapping, not %s",
                      tn_rig_yaml_kind(map));
    return;
  }
  tn_rig_yaml_keys(y, map, "safety", safety_keys);
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, map, "soft_start_s", &kn);
  double d;
  if (kn && !tn_rig_yaml_num(y, v, kn, "soft_start_s", &d)) {
    if (d < 0 || d > 60)
      tn_rig_yaml_error(y, v, kn, "'soft_start_s' must lie within 0..60 s");
    else
      s->soft_start_s = d;
  }
  int w;
  v = tn_rig_yaml_get(y, map, "stop", &kn);
  if (kn && !tn_rig_yaml_word(y, v, kn, "stop behaviour", stop_names, &w))
    s->stop = (tn_rig_stop)w;
  v = tn_rig_yaml_get(y, map, "on_fault", &kn);
  if (kn && !tn_rig_yaml_word(y, v, kn, "fault policy", fault_names, &w))
    s->on_fault = (tn_rig_fault)w;
  long l;
  v = tn_rig_yaml_get(y, map, "watchdog_ms", &kn);
  if (kn && !tn_rig_yaml_int(y, v, kn, "watchdog_ms", 1, 60000, &l))
    s->watchdog_ms = (int)l;
  v = tn_rig_yaml_get(y, map, "max_errors", &kn);
  if (kn && !tn_rig_yaml_int(y, v, kn, "max_errors", 1, 1000, &l))
    s->max_errors = (int)l;
  if (!safety_num(L, map, "tracking_deg", 0, 1, 360, "degrees", &d))
    s->tracking_rad = d * DEG;
  /* tracking_s 0 would fault on a single tick's lag, which is noise (and
   * the streamer reads 0 as "the default"): the range starts above 0. */
  if (!safety_num(L, map, "tracking_s", 0, 1, 10, "s", &d))
    s->tracking_s = d;
  if (!safety_num(L, map, "park_s", 0, 0, 10, "s", &d))
    s->park_s = d;
  int rate_ok = !safety_num(L, map, "error_rate", 0, 1, 1,
                            "(a share of the "
                            "ticks)",
                            &d);
  if (rate_ok)
    s->error_rate = d;
  int window_ok = !safety_num(L, map, "error_window_s", 0, 1, 60, "s", &d);
  v = tn_rig_yaml_get(y, map, "error_window_s", &kn);
  if (window_ok && d * L->r->rate_hz < 1) {
    tn_rig_yaml_error(y, v, kn,
                      "'error_window_s' %g s holds no whole tick at %g Hz "
                      "(at least %g s)",
                      d, L->r->rate_hz, 1 / L->r->rate_hz);
    window_ok = 0;
  }
  if (window_ok)
    s->error_window_s = d;
  else if (s->error_window_s * L->r->rate_hz < 1)
    s->error_window_s = 1 / L->r->rate_hz; /* the default, below 1 Hz */
  /* A share so small that the window holds less than one failed tick makes
   * every single failure a fault, whatever max_errors says: legal, but
   * rarely what was meant. */
  double ticks = floor(s->error_window_s * L->r->rate_hz + 1e-9);
  if ((rate_ok || window_ok) && s->error_rate * ticks < 1) {
    struct fy_node *at = NULL;
    if (rate_ok)
      at = tn_rig_yaml_get(y, map, "error_rate", &kn);
    if (!at)
      at = v;
    tn_rig_yaml_warning(y, at, map,
                        "error_rate %g of a %g s window is less than one of "
                        "its %.0f ticks at %g Hz: a single failed tick will be "
                        "a fault",
                        s->error_rate, s->error_window_s, ticks, L->r->rate_hz);
  }
}

/* --- the whole file --------------------------------------------------------
 */

static const char *const top_keys[] = {"name",     "description", "rate_hz",
                                       "joints",   "retarget",    "devices",
                                       "channels", "safety",      NULL};

/* Order joints parents-first (stable) and renumber every reference. */
static int sort_joints(tn_rig *r) {
  int n = r->n_joints;
  int *order = tn_calloc((size_t)n, sizeof *order);
  int *newidx = tn_calloc((size_t)n, sizeof *newidx);
  tn_rig_joint *nj = tn_calloc((size_t)n, sizeof *nj);
  if (!order || !newidx || !nj) {
    tn_free(order);
    tn_free(newidx);
    tn_free(nj);
    return TN_ENOMEM;
  }
  for (int i = 0; i < n; i++)
    newidx[i] = -1;
  int placed = 0;
  while (placed < n) {
    int progress = 0;
    for (int i = 0; i < n; i++) {
      if (newidx[i] >= 0)
        continue;
      int p = r->joints[i].parent;
      if (p < 0 || newidx[p] >= 0) {
        newidx[i] = placed;
        order[placed++] = i;
        progress = 1;
      }
    }
    if (!progress)
      break; /* unreachable: cycles were rejected */
  }
  for (int k = 0; k < placed; k++) {
    nj[k] = r->joints[order[k]];
    if (nj[k].parent >= 0)
      nj[k].parent = newidx[nj[k].parent];
  }
  tn_free(r->joints);
  r->joints = nj;
  for (int i = 0; i < r->n_maps; i++)
    r->maps[i].joint = newidx[r->maps[i].joint];
  for (int i = 0; i < r->n_channels; i++)
    r->channels[i].joint = newidx[r->channels[i].joint];
  for (int i = 0; i < r->n_ik; i++)
    for (int k = 0; k < r->ik[i].n_chain; k++)
      r->ik[i].chain[k] = newidx[r->ik[i].chain[k]];
  tn_free(order);
  tn_free(newidx);
  return 0;
}

/* The retargeter's view, built once the joints are sorted. */
static int build_rt(tn_rig *r) {
  if (r->n_joints > 0) {
    r->rt_joints = tn_calloc((size_t)r->n_joints, sizeof *r->rt_joints);
    if (!r->rt_joints)
      return TN_ENOMEM;
  }
  if (r->n_maps > 0) {
    r->rt_maps = tn_calloc((size_t)r->n_maps, sizeof *r->rt_maps);
    if (!r->rt_maps)
      return TN_ENOMEM;
  }
  for (int i = 0; i < r->n_joints; i++) {
    const tn_rig_joint *j = &r->joints[i];
    tn_retarget_joint *o = &r->rt_joints[i];
    o->name = j->name;
    o->parent = j->parent;
    o->offset = j->offset;
    o->type = j->type == TN_RIG_FIXED ? TN_RT_FIXED : TN_RT_REVOLUTE;
    o->axis = j->axis;
    o->min = j->min_rad;
    o->max = j->max_rad;
    o->vel_max = j->vel_rad_s;
    o->acc_max = j->acc_rad_s2;
    o->rest = j->rest_rad;
  }
  for (int i = 0; i < r->n_maps; i++) {
    const tn_rig_map *m = &r->maps[i];
    tn_retarget_map *o = &r->rt_maps[i];
    o->joint = m->joint;
    o->n_bones = m->n_sources;
    for (int k = 0; k < m->n_sources; k++) {
      o->bones[k] = m->sources[k];
      o->weights[k] = m->weights[k];
    }
    o->reference = m->relative_to;
    o->component = m->component == TN_RIG_EULER ? TN_RT_EULER : TN_RT_TWIST;
    o->euler_order = m->order;
    o->euler_index = m->euler_index;
    o->gain = m->gain;
    o->offset = m->offset_rad;
  }
  r->rt.n_joints = r->n_joints;
  r->rt.joints = r->rt_joints;
  r->rt.n_maps = r->n_maps;
  r->rt.maps = r->rt_maps;
  r->rt.rate_hz = r->rate_hz;
  return 0;
}

const tn_retarget_rig *tn_rig_retarget(const tn_rig *r) {
  return r ? &r->rt : NULL;
}

static void read_root(loader *L, struct fy_node *root) {
  tn_rig_yaml *y = &L->y;
  tn_rig *r = L->r;
  if (!tn_rig_yaml_is_map(root)) {
    tn_rig_yaml_error(y, root, NULL,
                      "a rig file is a mapping with name, joints, devices, "
                      "channels ...; this document is %s",
                      tn_rig_yaml_kind(root));
    return;
  }
  tn_rig_yaml_keys(y, root, "the rig file", top_keys);
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, root, "name", &kn);
  const char *s;
  if (!kn)
    tn_rig_yaml_error(y, root, NULL, "the rig needs a 'name'");
  else if (!read_name(L, v, kn, "rig name", &s))
    r->name = tn_rig_yaml_strdup(y, s);
  v = tn_rig_yaml_get(y, root, "description", &kn);
  if (kn && !tn_rig_yaml_is_null(v) &&
      !tn_rig_yaml_str(y, v, kn, "description", &s)) {
    tn_free(r->description);
    r->description = tn_rig_yaml_strdup(y, s);
  }
  v = tn_rig_yaml_get(y, root, "rate_hz", &kn);
  double hz;
  if (kn && !tn_rig_yaml_num(y, v, kn, "rate_hz", &hz)) {
    /* Below 1 Hz a stop would wait most of a second for its first command;
     * the streamer refuses such a rate, so the file does too. */
    if (!(hz >= 1 && hz <= 1000))
      tn_rig_yaml_error(y, v, kn, "'rate_hz' must lie within [1, 1000], not %g",
                        hz);
    else
      r->rate_hz = hz;
  }
  v = tn_rig_yaml_get(y, root, "joints", &kn);
  if (!kn)
    tn_rig_yaml_error(y, root, NULL, "the rig needs 'joints'");
  else
    read_joints(L, v, kn);
  v = tn_rig_yaml_get(y, root, "devices", &kn);
  if (kn)
    read_devices(L, v, kn);
  v = tn_rig_yaml_get(y, root, "channels", &kn);
  if (kn)
    read_channels(L, v, kn);
  v = tn_rig_yaml_get(y, root, "retarget", &kn);
  if (kn)
    read_retarget(L, v, kn);
  v = tn_rig_yaml_get(y, root, "safety", &kn);
  if (kn)
    read_safety(L, v, kn);
  /* A window of at least one tick, also at rates below 1 Hz. */
  if (r->safety.error_window_s * r->rate_hz < 1)
    r->safety.error_window_s = 1 / r->rate_hz;
  /* Joints without limits.track fault at the rig's threshold. */
  for (int i = 0; i < r->n_joints; i++)
    if (!L->jt[i].track_set)
      r->joints[i].track_rad =
          r->joints[i].type == TN_RIG_FIXED ? 0 : r->safety.tracking_rad;
}

/* Sections are checked in dependency order (joints, devices, channels,
 * retarget), not file order; people read messages top to bottom, so the
 * ones this load added are put in line order (stable, few messages). */
static void sort_msgs(tn_diag *d, int from) {
  if (!d)
    return;
  for (int i = from + 1; i < d->n; i++) {
    tn_diag_msg m = d->msgs[i];
    int k = i;
    while (k > from &&
           (d->msgs[k - 1].line > m.line ||
            (d->msgs[k - 1].line == m.line && d->msgs[k - 1].col > m.col))) {
      d->msgs[k] = d->msgs[k - 1];
      k--;
    }
    d->msgs[k] = m;
  }
}

static int load_mem(const char *buf, size_t len, const char *path, tn_diag *d,
                    tn_rig **out);

int tn_rig_load_mem(const char *buf, size_t len, const char *path, tn_diag *d,
                    tn_rig **out) {
  int from = d ? d->n : 0;
  int rc = load_mem(buf, len, path, d, out);
  sort_msgs(d, from);
  return rc;
}

static int load_mem(const char *buf, size_t len, const char *path, tn_diag *d,
                    tn_rig **out) {
  *out = NULL;
  if (!buf && len)
    return TN_EINVAL;
  if (len > TN_RIG_MAX_FILE_BYTES) {
    tn_diag_error(d, path, 0, 0, "file larger than %u bytes",
                  TN_RIG_MAX_FILE_BYTES);
    return TN_ELIMIT;
  }
  loader L;
  memset(&L, 0, sizeof L);
  tn_rig *r = tn_calloc(1, sizeof *r);
  if (!r)
    return TN_ENOMEM;
  r->rate_hz = DEFAULT_RATE_HZ;
  r->safety.soft_start_s = 2.0;
  r->safety.stop = TN_RIG_STOP_RAMP_TO_REST;
  r->safety.watchdog_ms = 250;
  r->safety.on_fault = TN_RIG_FAULT_STOP;
  r->safety.max_errors = 3;
  r->safety.tracking_rad = DEFAULT_TRACKING_DEG * DEG;
  r->safety.tracking_s = DEFAULT_TRACKING_S;
  r->safety.park_s = DEFAULT_PARK_S;
  r->safety.error_rate = DEFAULT_ERROR_RATE;
  r->safety.error_window_s = DEFAULT_ERROR_WINDOW_S;
  r->description = tn_strdup("");
  r->path = tn_strdup(path ? path : "");
  L.r = r;
  if (!r->description || !r->path) {
    tn_rig_free(r);
    return TN_ENOMEM;
  }
  int rc = tn_rig_yaml_parse(&L.y, path, d, buf ? buf : "", len);
  if (rc == 0) {
    struct fy_node *root = fy_document_root(L.y.doc);
    if (!root)
      tn_rig_yaml_error(&L.y, NULL, NULL, "empty rig file");
    else
      read_root(&L, tn_rig_yaml_deref(&L.y, root));
    if (!L.y.errors && !L.y.nomem && L.joints_sound &&
        (sort_joints(r) || build_rt(r)))
      L.y.nomem = 1;
    rc = L.y.nomem ? TN_ENOMEM : L.y.errors ? TN_EPARSE : 0;
  }
  tn_rig_yaml_done(&L.y);
  tn_free(L.jt);
  tn_free(L.jnames);
  tn_free(L.dnames);
  if (rc == 0 && !L.joints_sound)
    rc = TN_EPARSE; /* every tree problem was reported already */
  if (rc) {
    tn_rig_free(r);
    return rc;
  }
  *out = r;
  return 0;
}

int tn_rig_load_file(const char *path, tn_diag *d, tn_rig **out) {
  *out = NULL;
  char *buf;
  size_t len;
  int rc = tn_rig_yaml_read_file(path, TN_RIG_MAX_FILE_BYTES, d, &buf, &len);
  if (rc)
    return rc;
  rc = tn_rig_load_mem(buf, len, path, d, out);
  tn_free(buf);
  return rc;
}

void tn_rig_free(tn_rig *r) {
  if (!r)
    return;
  for (int i = 0; i < r->n_joints; i++)
    tn_free(r->joints[i].name);
  tn_free(r->joints);
  tn_free(r->maps);
  tn_free(r->rt_joints);
  tn_free(r->rt_maps);
  for (int i = 0; i < r->n_ik; i++)
    tn_free(r->ik[i].chain);
  tn_free(r->ik);
  for (int i = 0; i < r->n_devices; i++) {
    tn_rig_device *dv = &r->devices[i];
    tn_free(dv->name);
    tn_free(dv->driver);
    tn_free(dv->uri);
    for (int k = 0; k < dv->n_options; k++) {
      tn_free((char *)dv->options[k].key);
      tn_free((char *)dv->options[k].value);
    }
    tn_free(dv->options);
  }
  tn_free(r->devices);
  tn_free(r->channels);
  tn_free(r->source_map);
  tn_free(r->name);
  tn_free(r->description);
  tn_free(r->path);
  tn_free(r);
}

int tn_rig_find_joint(const tn_rig *r, const char *name) {
  for (int i = 0; r && name && i < r->n_joints; i++)
    if (r->joints[i].name && !strcmp(r->joints[i].name, name))
      return i;
  return TN_ENOENT;
}

int tn_rig_find_device(const tn_rig *r, const char *name) {
  for (int i = 0; r && name && i < r->n_devices; i++)
    if (r->devices[i].name && !strcmp(r->devices[i].name, name))
      return i;
  return TN_ENOENT;
}

const tn_rig_channel *tn_rig_joint_channel(const tn_rig *r, int j) {
  for (int i = 0; r && i < r->n_channels; i++)
    if (r->channels[i].joint == j)
      return &r->channels[i];
  return NULL;
}

int tn_rig_device_config(const tn_rig *r, int i, tn_hw_device_config *out) {
  if (!r || !out || i < 0 || i >= r->n_devices)
    return TN_EINVAL;
  const tn_rig_device *dv = &r->devices[i];
  out->name = dv->name;
  out->driver = dv->driver;
  out->uri = dv->uri;
  out->options = dv->options;
  out->n_options = dv->n_options;
  return 0;
}
