/* Retargeting a clip onto a rig: canonical bones, source up/forward and
 * rest-pose detection, per-bone rest alignment of both the source and the
 * rig, DOF projection (swing-twist or a continuous Euler decomposition),
 * resampling to the rig's rate, and the limiter (retarget_limit.c). Also the
 * puppet clip for viewing. It does no IK, no smoothing beyond the limits,
 * and never looks at joint names (the source map says which joint is which).
 * The maths is in docs/retarget.md. */
#include "motion/retarget.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/fk.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ---- canonical bones ------------------------------------------------------- */

static const char *const BONE_NAMES[TN_BONE_COUNT] = {
    "hips",        "spine",      "chest",       "neck",        "head",
    "l_clavicle",  "l_upper_arm", "l_forearm",  "l_hand",      "l_thigh",
    "l_shin",      "l_foot",     "l_toe",       "r_clavicle",  "r_upper_arm",
    "r_forearm",   "r_hand",     "r_thigh",     "r_shin",      "r_foot",
    "r_toe",
};

/* Parents always have smaller indices, so one pass in enum order sees every
 * parent before its children. */
static const signed char BONE_PARENT[TN_BONE_COUNT] = {
    TN_BONE_NONE,        TN_BONE_HIPS,        TN_BONE_SPINE,
    TN_BONE_CHEST,       TN_BONE_NECK,        TN_BONE_CHEST,
    TN_BONE_L_CLAVICLE,  TN_BONE_L_UPPER_ARM, TN_BONE_L_FOREARM,
    TN_BONE_HIPS,        TN_BONE_L_THIGH,     TN_BONE_L_SHIN,
    TN_BONE_L_FOOT,      TN_BONE_CHEST,       TN_BONE_R_CLAVICLE,
    TN_BONE_R_UPPER_ARM, TN_BONE_R_FOREARM,   TN_BONE_HIPS,
    TN_BONE_R_THIGH,     TN_BONE_R_SHIN,      TN_BONE_R_FOOT,
};

/* The bone that continues this one along the body (its direction points
 * there); NONE for the ends. */
static const signed char BONE_NEXT[TN_BONE_COUNT] = {
    TN_BONE_SPINE,       TN_BONE_CHEST,     TN_BONE_NECK,
    TN_BONE_HEAD,        TN_BONE_NONE,      TN_BONE_L_UPPER_ARM,
    TN_BONE_L_FOREARM,   TN_BONE_L_HAND,    TN_BONE_NONE,
    TN_BONE_L_SHIN,      TN_BONE_L_FOOT,    TN_BONE_L_TOE,
    TN_BONE_NONE,        TN_BONE_R_UPPER_ARM, TN_BONE_R_FOREARM,
    TN_BONE_R_HAND,      TN_BONE_NONE,      TN_BONE_R_SHIN,
    TN_BONE_R_FOOT,      TN_BONE_R_TOE,     TN_BONE_NONE,
};

const char *tn_bone_name(int bone) {
  return bone >= 0 && bone < TN_BONE_COUNT ? BONE_NAMES[bone] : NULL;
}

int tn_bone_parse(const char *name) {
  if (!name)
    return TN_ENOENT;
  for (int b = 0; b < TN_BONE_COUNT; b++)
    if (strcmp(name, BONE_NAMES[b]) == 0)
      return b;
  return TN_ENOENT;
}

int tn_bone_parent(int bone) {
  return bone >= 0 && bone < TN_BONE_COUNT ? BONE_PARENT[bone] : TN_BONE_NONE;
}

tn_vec3 tn_bone_rest_dir(int bone) {
  switch (bone) {
  case TN_BONE_L_CLAVICLE:
  case TN_BONE_L_UPPER_ARM:
  case TN_BONE_L_FOREARM:
  case TN_BONE_L_HAND:
    return tn_v3(1, 0, 0);
  case TN_BONE_R_CLAVICLE:
  case TN_BONE_R_UPPER_ARM:
  case TN_BONE_R_FOREARM:
  case TN_BONE_R_HAND:
    return tn_v3(-1, 0, 0);
  case TN_BONE_L_THIGH:
  case TN_BONE_L_SHIN:
  case TN_BONE_R_THIGH:
  case TN_BONE_R_SHIN:
    return tn_v3(0, -1, 0);
  case TN_BONE_L_FOOT:
  case TN_BONE_L_TOE:
  case TN_BONE_R_FOOT:
  case TN_BONE_R_TOE:
    return tn_v3(0, 0, 1);
  default:
    return tn_v3(0, 1, 0);
  }
}

void tn_retarget_source_map_init(tn_retarget_source_map *m) {
  if (!m)
    return;
  m->name = NULL;
  for (int b = 0; b < TN_BONE_COUNT; b++)
    m->joint[b] = -1;
}

void tn_retarget_opts_init(tn_retarget_opts *o) {
  if (!o)
    return;
  memset(o, 0, sizeof *o);
  o->rest = TN_RT_REST_AUTO;
  o->align_bones = 1;
  o->limits = 1;
  o->report_to_s = -1;
}

void tn_retarget_report_free(tn_retarget_report *r) {
  if (!r)
    return;
  tn_free(r->joints);
  r->joints = NULL;
  r->n_joints = 0;
}

/* ---- rig checks -------------------------------------------------------------- */

static int finite3(tn_vec3 v) {
  return isfinite(v.x) && isfinite(v.y) && isfinite(v.z);
}

int tn_retarget_rig_check(const tn_retarget_rig *rig, int *bad_joint) {
  int dummy;
  int *bad = bad_joint ? bad_joint : &dummy;
  *bad = -1;
  if (!rig || rig->n_joints <= 0 || !rig->joints ||
      rig->n_joints > TN_TRAJ_MAX_JOINTS || (rig->n_maps > 0 && !rig->maps) ||
      rig->n_maps < 0 || !(rig->rate_hz > 0) || !isfinite(rig->rate_hz))
    return TN_EINVAL;
  for (int k = 0; k < rig->n_joints; k++) {
    const tn_retarget_joint *j = &rig->joints[k];
    *bad = k;
    if (!j->name || j->parent >= k || j->parent < -1 || !finite3(j->offset))
      return TN_EINVAL;
    if (j->type == TN_RT_REVOLUTE) {
      double l = tn_v3_len(j->axis);
      if (!finite3(j->axis) || fabs(l - 1.0) > 1e-6)
        return TN_EINVAL;
      if (!isfinite(j->min) || !isfinite(j->max) || !(j->min <= j->max) ||
          !isfinite(j->rest) || j->rest < j->min || j->rest > j->max)
        return TN_EINVAL;
      if (!(j->vel_max >= 0) || !isfinite(j->vel_max) ||
          !(j->acc_max >= 0) || !isfinite(j->acc_max))
        return TN_EINVAL;
    } else if (j->type != TN_RT_FIXED) {
      return TN_EINVAL;
    }
  }
  for (int m = 0; m < rig->n_maps; m++) {
    const tn_retarget_map *mp = &rig->maps[m];
    *bad = -1;
    if (mp->joint < 0 || mp->joint >= rig->n_joints)
      return TN_EINVAL;
    *bad = mp->joint;
    if (rig->joints[mp->joint].type != TN_RT_REVOLUTE)
      return TN_EINVAL;
    if (mp->n_bones < 1 || mp->n_bones > TN_RT_MAX_MAP_BONES)
      return TN_EINVAL;
    for (int i = 0; i < mp->n_bones; i++)
      if (mp->bones[i] < 0 || mp->bones[i] >= TN_BONE_COUNT ||
          !isfinite(mp->weights[i]))
        return TN_EINVAL;
    if (mp->reference < TN_BONE_NONE || mp->reference >= TN_BONE_COUNT)
      return TN_EINVAL;
    if (mp->component == TN_RT_EULER) {
      if ((int)mp->euler_order < 0 ||
          (int)mp->euler_order >= TN_EULER_ORDER_COUNT ||
          mp->euler_index < 0 || mp->euler_index > 2)
        return TN_EINVAL;
    } else if (mp->component != TN_RT_TWIST) {
      return TN_EINVAL;
    }
    if (!isfinite(mp->gain) || !isfinite(mp->offset))
      return TN_EINVAL;
    for (int o = 0; o < m; o++)
      if (rig->maps[o].joint == mp->joint)
        return TN_EINVAL;
  }
  *bad = -1;
  return 0;
}

/* ---- helpers -------------------------------------------------------------------- */

/* The rotation taking the orthonormal frame (x', y', z' = x' cross y') built
 * from `up` and `left` onto the canonical axes (left -> +X, up -> +Y). With no
 * usable left vector only the up axis is aligned. */
static tn_quat frame_to_canonical(tn_vec3 up, tn_vec3 left) {
  tn_vec3 y = tn_v3_normalize(up);
  if (!(tn_v3_len(y) > 0.5))
    return tn_q_identity();
  tn_vec3 x = tn_v3_sub(left, tn_v3_scale(y, tn_v3_dot(left, y)));
  if (!(tn_v3_len(x) > 1e-6 * (tn_v3_len(left) + 1e-300)) ||
      !(tn_v3_len(x) > 0))
    return tn_q_from_to(y, tn_v3(0, 1, 0));
  x = tn_v3_normalize(x);
  tn_vec3 z = tn_v3_cross(x, y);
  /* Rows are the frame's axes: M v gives v's coordinates in that frame, which
   * are its canonical coordinates. */
  tn_mat3 m = {{{x.x, x.y, x.z}, {y.x, y.y, y.z}, {z.x, z.y, z.z}}};
  return tn_q_normalize(tn_quat_from_m3(&m));
}

static int is_ancestor(const tn_skeleton *s, int anc, int j) {
  for (int k = s->joints[j].parent; k >= 0; k = s->joints[k].parent)
    if (k == anc)
      return 1;
  return 0;
}

/* World-space direction of a source bone in a pose given by world positions:
 * towards the next mapped bone along the body that lies below it in the
 * tree, else the mean of its children. Zero when there is none. */
static tn_vec3 src_bone_dir(const tn_skeleton *s, const int *map, int b,
                            const tn_vec3 *P) {
  int j = map[b];
  for (int nb = BONE_NEXT[b]; nb != TN_BONE_NONE; nb = BONE_NEXT[nb]) {
    int k = map[nb];
    if (k < 0 || !is_ancestor(s, j, k))
      continue;
    tn_vec3 d = tn_v3_sub(P[k], P[j]);
    if (tn_v3_len(d) > 1e-9)
      return tn_v3_normalize(d);
  }
  /* The mean direction to the children; a child at the same place (CMU's
   * LeftWrist -> lhand) is looked through to its own children. */
  int stack[64], n = 0;
  stack[n++] = j;
  tn_vec3 sum = tn_v3(0, 0, 0);
  for (int depth = 0; depth < 4 && n > 0 && tn_v3_len(sum) < 1e-9; depth++) {
    int next[64], m = 0;
    for (int i = 0; i < n; i++)
      for (int k = stack[i] + 1; k < s->n_joints; k++) {
        if (s->joints[k].parent != stack[i])
          continue;
        tn_vec3 d = tn_v3_sub(P[k], P[j]);
        if (tn_v3_len(d) > 1e-9)
          sum = tn_v3_add(sum, tn_v3_normalize(d));
        else if (m < 64)
          next[m++] = k;
      }
    memcpy(stack, next, (size_t)m * sizeof next[0]);
    n = m;
  }
  return tn_v3_normalize(sum);
}

static void body_axes(const int *map, const tn_vec3 *P, tn_vec3 *up,
                      tn_vec3 *left);

/* How far a pose (world positions) is from the canonical layout once its
 * body frame is turned upright: the sum over limb bones of 1 - cos(angle to
 * the canonical direction). *plausible (may be NULL) is cleared when a
 * standing performer could not hold it: an upper arm or forearm pointing up
 * more than 45 degrees or across the body, a thigh or shin not pointing
 * down. */
static double pose_score(const tn_skeleton *s, const int *map,
                         const tn_vec3 *P, int *plausible) {
  static const int limbs[] = {
      TN_BONE_L_UPPER_ARM, TN_BONE_L_FOREARM, TN_BONE_R_UPPER_ARM,
      TN_BONE_R_FOREARM,   TN_BONE_L_THIGH,   TN_BONE_L_SHIN,
      TN_BONE_R_THIGH,     TN_BONE_R_SHIN,
  };
  tn_vec3 up, left;
  body_axes(map, P, &up, &left);
  tn_quat g = frame_to_canonical(up, left);
  double score = 0;
  for (size_t i = 0; i < sizeof limbs / sizeof limbs[0]; i++) {
    int b = limbs[i];
    if (map[b] < 0)
      continue;
    tn_vec3 d = src_bone_dir(s, map, b, P);
    if (tn_v3_len(d) < 0.5)
      continue;
    d = tn_q_rotate(g, d);
    tn_vec3 c = tn_bone_rest_dir(b);
    score += 1.0 - tn_v3_dot(d, c);
    if (!plausible)
      continue;
    if (i < 4) {
      if (d.y > cos(45 * TN_DEG) || tn_v3_dot(d, c) < -cos(45 * TN_DEG))
        *plausible = 0;
    } else if (-d.y < cos(60 * TN_DEG)) {
      *plausible = 0;
    }
  }
  return score;
}

/* Body up (hips to the highest mapped spine bone) and left (left minus right
 * of the hips and shoulders) in a pose. Zero vectors when not available. */
static void body_axes(const int *map, const tn_vec3 *P, tn_vec3 *up,
                      tn_vec3 *left) {
  *up = tn_v3(0, 0, 0);
  *left = tn_v3(0, 0, 0);
  int top = -1;
  for (int b = TN_BONE_HEAD; b >= TN_BONE_SPINE && top < 0; b--)
    if (map[b] >= 0)
      top = map[b];
  if (map[TN_BONE_HIPS] >= 0 && top >= 0)
    *up = tn_v3_normalize(tn_v3_sub(P[top], P[map[TN_BONE_HIPS]]));
  static const int pairs[][2] = {
      {TN_BONE_L_THIGH, TN_BONE_R_THIGH},
      {TN_BONE_L_UPPER_ARM, TN_BONE_R_UPPER_ARM},
      {TN_BONE_L_CLAVICLE, TN_BONE_R_CLAVICLE},
      {TN_BONE_L_SHIN, TN_BONE_R_SHIN},
  };
  for (size_t i = 0; i < sizeof pairs / sizeof pairs[0]; i++) {
    int l = map[pairs[i][0]], r = map[pairs[i][1]];
    if (l >= 0 && r >= 0)
      *left = tn_v3_add(*left, tn_v3_normalize(tn_v3_sub(P[l], P[r])));
  }
}

static tn_quat q_pow(tn_quat q, double w) {
  if (w == 1.0)
    return q;
  if (q.w < 0)
    q = tn_q_neg(q);
  return tn_q_exp(tn_v3_scale(tn_q_log(q), w));
}

static void axis_name(tn_vec3 v, char out[3]) {
  double c[3] = {v.x, v.y, v.z};
  int best = 0;
  for (int i = 1; i < 3; i++)
    if (fabs(c[i]) > fabs(c[best]))
      best = i;
  out[0] = c[best] < 0 ? '-' : '+';
  out[1] = (char)('X' + best);
  out[2] = '\0';
}

/* Per mapped rig joint, everything the per-frame loop needs. */
typedef struct plan {
  int rev;              /* column in the output */
  int n;                /* present source bones */
  int bone[TN_RT_MAX_MAP_BONES];
  int rel[TN_RT_MAX_MAP_BONES]; /* bone it is taken relative to, or NONE */
  double w[TN_RT_MAX_MAP_BONES];
  tn_quat e_ref, e_term_inv; /* rig alignment of reference / terminal bone */
  tn_vec3 axis;              /* rig joint axis, world, rig rest pose */
  tn_retarget_component comp;
  tn_euler_order order;
  int index;
  double sign;               /* of the axis against the Euler axis */
  double gain, base;         /* base = rest + offset */
  double lo, hi;             /* position limits, or +-inf without limits */
  int leader;                /* Euler: first plan with the same rotation and
                                order (it decomposes for the whole chain) */
  double prev[3];            /* leader: last Euler triple (continuity) */
  double cur[3];             /* leader: this frame's chosen triple */
  double prev_angle;
  int started;
} plan;

static double outside(double v, double lo, double hi) {
  return v < lo ? lo - v : v > hi ? v - hi : 0.0;
}

/* The rig value for component angle a: of the equivalent angles a + 2 pi k,
 * the one whose value lies inside the joint's limits or nearest to them;
 * among those inside, the one nearest a itself (the continuous one). A servo
 * with a limited range cannot use a continuous angle that has wound past a
 * full turn, but it can use the same orientation one turn back. */
static double fit_value(const plan *p, double a, double *viol) {
  double v = p->base + p->gain * a;
  double P = 2 * TN_PI * fabs(p->gain);
  double o = outside(v, p->lo, p->hi);
  if (o > 0 && P > 0 && isfinite(p->lo) && isfinite(p->hi)) {
    double kl = ceil((p->lo - v) / P), kh = floor((p->hi - v) / P);
    if (kl <= kh) {
      /* Some turns land inside: the one nearest the continuous value. */
      double k = fabs(kl) < fabs(kh) ? kl : kh;
      if (kl <= 0 && kh >= 0)
        k = 0;
      v += k * P;
      o = 0;
    } else {
      /* None does (range under a turn): the lesser miss. */
      double below = v + kh * P, above = v + kl * P;
      double ob = p->lo - below, oa = above - p->hi;
      if (ob < o || oa < o) {
        v = ob <= oa ? below : above;
        o = ob <= oa ? ob : oa;
      }
    }
  }
  if (viol)
    *viol = o;
  return v;
}

static int same_rotation(const plan *a, const plan *b) {
  if (a->n != b->n || a->order != b->order)
    return 0;
  for (int i = 0; i < a->n; i++)
    if (a->bone[i] != b->bone[i] || a->rel[i] != b->rel[i] || a->w[i] != b->w[i])
      return 0;
  return memcmp(&a->e_ref, &b->e_ref, sizeof a->e_ref) == 0 &&
         memcmp(&a->e_term_inv, &b->e_term_inv, sizeof a->e_term_inv) == 0;
}

/* Nearest angle to ref among a + 2 pi k. */
static double near_angle(double a, double ref) {
  return a + 2 * TN_PI * round((ref - a) / (2 * TN_PI));
}

/* A chain leader's Euler triple for this frame: of the two branches of the
 * decomposition (a, b, c) and (a + pi, pi - b, c + pi), both continued from
 * the previous frame, the one whose chain values fit the limits best, and
 * among equally good ones the nearer to the previous frame. */
static void choose_triple(plan *plans, int n_plans, int li, tn_quat Lr) {
  plan *p = &plans[li];
  double a[2][3];
  if (p->started)
    tn_euler_from_quat_near(Lr, p->order, p->prev, a[0]);
  else
    tn_euler_from_quat(Lr, p->order, a[0]);
  a[1][0] = a[0][0] + TN_PI;
  a[1][1] = TN_PI - a[0][1];
  a[1][2] = a[0][2] + TN_PI;
  for (int i = 0; i < 3; i++)
    a[1][i] = near_angle(a[1][i], p->started ? p->prev[i] : a[0][i]);
  double cost[2];
  for (int c = 0; c < 2; c++) {
    double viol = 0, dist = 0;
    for (int i = li; i < n_plans; i++) {
      if (plans[i].comp != TN_RT_EULER || plans[i].leader != li)
        continue;
      double v;
      fit_value(&plans[i], plans[i].sign * a[c][plans[i].index], &v);
      viol += v;
    }
    if (p->started)
      for (int i = 0; i < 3; i++)
        dist += fabs(a[c][i] - p->prev[i]);
    cost[c] = viol + 1e-3 * dist;
  }
  int pick = cost[1] < cost[0] - 1e-9 ? 1 : 0;
  memcpy(p->cur, a[pick], sizeof p->cur);
  memcpy(p->prev, a[pick], sizeof p->prev);
  p->started = 1;
}

static int rig_is_ancestor(const tn_retarget_rig *rig, int anc, int k) {
  for (int a = rig->joints[k].parent; a >= 0; a = rig->joints[a].parent)
    if (a == anc)
      return 1;
  return 0;
}

/* The rest direction (world) of the rig's bone b, whose first joint is k,
 * for the rig's own per-bone alignment: towards the first rig joint below it
 * that plays a bone further along the body (shoulder -> elbow), else towards
 * the leaf reached through first children, else along the link that leads
 * to k. Small offsets between the joints of one servo stack (pitch -> roll)
 * therefore do not decide which way the arm points. */
static tn_vec3 rig_bone_dir(const tn_retarget_rig *rig, const tn_quat *Rg,
                            const tn_vec3 *Pg, const int *first_of_bone,
                            int b, int k) {
  for (int nb = BONE_NEXT[b]; nb != TN_BONE_NONE; nb = BONE_NEXT[nb]) {
    int kk = first_of_bone[nb];
    if (kk < 0 || !rig_is_ancestor(rig, k, kk))
      continue;
    tn_vec3 d = tn_v3_sub(Pg[kk], Pg[k]);
    if (tn_v3_len(d) > 1e-9)
      return tn_v3_normalize(d);
  }
  /* Without a joint further along, the geometry below k says which way the
   * bone points only if the bone continues its parent's line (forearm after
   * upper arm, shin after thigh); a foot's servo stack ends in a sole plate
   * or nothing, so a foot inherits its shin's alignment instead. */
  int p = BONE_PARENT[b];
  if (p == TN_BONE_NONE ||
      tn_v3_dot(tn_bone_rest_dir(b), tn_bone_rest_dir(p)) < 0.99)
    return tn_v3(0, 0, 0);
  int cur = k;
  for (;;) {
    int first = -1;
    for (int c = cur + 1; c < rig->n_joints && first < 0; c++)
      if (rig->joints[c].parent == cur)
        first = c;
    if (first < 0)
      break;
    cur = first;
  }
  tn_vec3 d = tn_v3_sub(Pg[cur], Pg[k]);
  if (tn_v3_len(d) > 1e-9)
    return tn_v3_normalize(d);
  /* A leaf: the link that leads to it. */
  for (int a = k; a >= 0; a = rig->joints[a].parent) {
    if (tn_v3_len(rig->joints[a].offset) > 1e-9) {
      int q = rig->joints[a].parent;
      tn_quat rq = q >= 0 ? Rg[q] : tn_q_identity();
      return tn_v3_normalize(tn_q_rotate(rq, rig->joints[a].offset));
    }
  }
  return tn_v3(0, 0, 0);
}

/* Nearest canonical bone at or above b that the source has; NONE if none. */
static int present_at_or_above(const int *map, int b) {
  while (b != TN_BONE_NONE && map[b] < 0)
    b = BONE_PARENT[b];
  return b;
}

/* ---- the run -------------------------------------------------------------------- */

typedef struct work {
  tn_quat *wr;      /* n_joints world rotations, one frame */
  tn_vec3 *wp;      /* n_joints world positions, one frame */
  tn_quat *rest_r;  /* n_joints local rotations of the rest pose */
  tn_vec3 *rest_p;  /* n_joints local translations of the rest pose */
  double *raw;      /* n_frames * n_rev */
  int *rev_of;      /* rig joint -> output column or -1 */
  plan *plans;
  const char **names;
} work;

static void work_free(work *w) {
  tn_free(w->wr);
  tn_free(w->wp);
  tn_free(w->rest_r);
  tn_free(w->rest_p);
  tn_free(w->raw);
  tn_free(w->rev_of);
  tn_free(w->plans);
  tn_free((void *)w->names);
}

/* The roll of a limb's rest alignment, from the motion. Aligning a bone's
 * rest direction fixes where it points but not its roll about itself, and
 * the roll decides which way the elbow's hinge faces: a zero pose with the
 * arms along the spine (jesse_dance) or a rest frame with the palms forward
 * leaves it a quarter or half turn off, and a hinge servo then sees the
 * bend in the wrong plane. The hinge shows in the data: the rotation axis of
 * the forearm relative to the upper arm keeps to one line. So turn the
 * limb's alignment about the bone (upper bone and everything below it that
 * is mapped, together, so their relative rest is kept) until that line is
 * the canonical hinge: elbows bend forward (about -Y for the left arm, +Y
 * for the right, in the T-pose), knees backward (about +X). When the bends
 * go mostly one way the sign is taken from them too; otherwise only the line
 * is aligned (at most a quarter turn). */
static void align_hinges(const tn_clip *src, const int *map, work *w,
                         tn_quat *C, tn_quat gz, const tn_quat *Rrest,
                         tn_quat *M) {
  static const struct {
    int upper, lower, extra, extra2;
    tn_vec3 hinge;
  } H[] = {
      {TN_BONE_L_UPPER_ARM, TN_BONE_L_FOREARM, TN_BONE_L_HAND, TN_BONE_L_HAND,
       {0, -1, 0}},
      {TN_BONE_R_UPPER_ARM, TN_BONE_R_FOREARM, TN_BONE_R_HAND, TN_BONE_R_HAND,
       {0, 1, 0}},
      {TN_BONE_L_THIGH, TN_BONE_L_SHIN, TN_BONE_L_FOOT, TN_BONE_L_TOE,
       {1, 0, 0}},
      {TN_BONE_R_THIGH, TN_BONE_R_SHIN, TN_BONE_R_FOOT, TN_BONE_R_TOE,
       {1, 0, 0}},
  };
  enum { NH = sizeof H / sizeof H[0] };
  double S[NH][3][3];
  tn_vec3 sum[NH];
  double abs_sum[NH];
  memset(S, 0, sizeof S);
  memset(abs_sum, 0, sizeof abs_sum);
  for (int h = 0; h < NH; h++)
    sum[h] = tn_v3(0, 0, 0);
  const tn_skeleton *s = src->skel;
  int step = src->n_frames > 512 ? src->n_frames / 512 : 1;
  int n = 0;
  for (int f = 0; f < src->n_frames; f += step, n++) {
    tn_fk_pose(s, tn_clip_rot(src, f), tn_clip_pos(src, f), w->wr, w->wp);
    for (int h = 0; h < NH; h++) {
      int u = H[h].upper, l = H[h].lower;
      if (map[u] < 0 || map[l] < 0)
        continue;
      tn_quat wu = tn_q_mul(w->wr[map[u]], M[u]);
      tn_quat wl = tn_q_mul(w->wr[map[l]], M[l]);
      tn_vec3 r = tn_q_log(tn_q_mul(tn_q_conj(wu), wl));
      tn_vec3 c = tn_bone_rest_dir(u);
      r = tn_v3_sub(r, tn_v3_scale(c, tn_v3_dot(r, c)));
      double rv[3] = {r.x, r.y, r.z};
      for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
          S[h][i][k] += rv[i] * rv[k];
      sum[h] = tn_v3_add(sum[h], r);
      abs_sum[h] += tn_v3_len(r);
    }
  }
  for (int h = 0; h < NH; h++) {
    int u = H[h].upper;
    if (map[u] < 0 || map[H[h].lower] < 0 || n == 0)
      continue;
    /* The hinge is the line the bend moves along, so look at the bend's
     * spread about its mean: a bend that barely changes (a standing idle,
     * or a fixed offset between the skeleton's rest and the T-pose) says
     * nothing about the hinge and would turn the limb by noise. Too little
     * motion (0.05 rad rms about the mean): leave it. */
    tn_vec3 mean = tn_v3_scale(sum[h], 1.0 / n);
    double mv[3] = {mean.x, mean.y, mean.z};
    for (int i = 0; i < 3; i++)
      for (int k = 0; k < 3; k++)
        S[h][i][k] -= n * mv[i] * mv[k];
    double tr = S[h][0][0] + S[h][1][1] + S[h][2][2];
    if (!(tr > n * 0.05 * 0.05))
      continue;
    tn_vec3 e = H[h].hinge;
    for (int it = 0; it < 50; it++) {
      double v[3] = {e.x, e.y, e.z}, o[3];
      for (int i = 0; i < 3; i++)
        o[i] = S[h][i][0] * v[0] + S[h][i][1] * v[1] + S[h][i][2] * v[2];
      e = tn_v3_normalize(tn_v3(o[0], o[1], o[2]));
    }
    tn_vec3 c = tn_bone_rest_dir(u);
    e = tn_v3_normalize(tn_v3_sub(e, tn_v3_scale(c, tn_v3_dot(e, c))));
    if (tn_v3_len(e) < 0.5)
      continue;
    int decisive = fabs(tn_v3_dot(sum[h], e)) > 0.6 * abs_sum[h];
    if (decisive && tn_v3_dot(sum[h], e) < 0)
      e = tn_v3_scale(e, -1);
    double ang = atan2(tn_v3_dot(c, tn_v3_cross(e, H[h].hinge)),
                       tn_v3_dot(e, H[h].hinge));
    if (!decisive && fabs(ang) > TN_PI / 2)
      ang -= ang > 0 ? TN_PI : -TN_PI;
    tn_quat T = tn_q_axis_angle(c, ang);
    int bones[4] = {u, H[h].lower, H[h].extra, H[h].extra2};
    for (int i = 0; i < 4; i++) {
      int b = bones[i];
      if (map[b] < 0 || (i == 3 && b == bones[2]))
        continue;
      C[b] = tn_q_mul(T, C[b]);
      M[b] = tn_q_conj(tn_q_normalize(tn_q_mul(tn_q_mul(C[b], gz), Rrest[b])));
    }
  }
}

/* Source-side setup: rest alignment M_b = (A_b R_rest_b)^-1, the motion's
 * global alignment G, and what the report says about the source. */
static void source_setup(const tn_clip *src, const int *map,
                         const tn_retarget_opts *o, work *w, tn_quat *M,
                         tn_quat *G, tn_retarget_report *rep) {
  const tn_skeleton *s = src->skel;
  tn_fk_pose(s, w->rest_r, w->rest_p, w->wr, w->wp);
  tn_vec3 up_r, left_r;
  body_axes(map, w->wp, &up_r, &left_r);
  tn_quat gz = frame_to_canonical(up_r, left_r);
  if (rep) {
    rep->rest_up = up_r;
    double sum = 0;
    int cnt = 0;
    for (int b = TN_BONE_L_UPPER_ARM; b <= TN_BONE_R_UPPER_ARM;
         b += TN_BONE_R_UPPER_ARM - TN_BONE_L_UPPER_ARM) {
      if (map[b] < 0 || tn_v3_len(up_r) < 0.5)
        continue;
      tn_vec3 d = src_bone_dir(s, map, b, w->wp);
      if (tn_v3_len(d) < 0.5)
        continue;
      sum += asin(fmax(-1.0, fmin(1.0, -tn_v3_dot(d, up_r))));
      cnt++;
    }
    rep->rest_arms_deg = cnt ? (int)lround(sum / cnt / TN_DEG) : 0;
  }
  /* C_b, the per-bone alignment, in enum order so parents come first: a
   * bone whose direction cannot be measured (no child anywhere below it)
   * keeps the alignment of its nearest measured ancestor.
   * The trunk (hips to head) is not aligned per bone: the rest pose is an
   * upright performer, and the direction from a trunk joint to the next one
   * is skeleton geometry, not posture. fair1's Hips -> Spine OFFSET leans 34
   * degrees back (the root sits behind the spine), and a Blender head
   * ("face") ends in a short link pointing at the nose; aligning those onto +Y
   * read as a constant 38 degree lean and a 136 degree head tilt. The global
   * body alignment gz already stands the trunk up, as the rig side takes the
   * rig's torso as built upright. */
  tn_quat C[TN_BONE_COUNT];
  for (int b = 0; b < TN_BONE_COUNT; b++) {
    int p = BONE_PARENT[b];
    C[b] = p != TN_BONE_NONE ? C[p] : tn_q_identity();
    if (map[b] < 0 || !o->align_bones || b <= TN_BONE_HEAD)
      continue;
    tn_vec3 d = src_bone_dir(s, map, b, w->wp);
    if (tn_v3_len(d) < 0.5)
      continue;
    tn_vec3 c = tn_bone_rest_dir(b);
    if (p != TN_BONE_NONE && tn_v3_dot(c, tn_bone_rest_dir(p)) > 0.99)
      /* A bone continuing its parent's line (forearm after upper arm) is
       * straightened from where the parent's alignment left it, so its roll
       * follows the parent's and a bent rest elbow stays a pure hinge. */
      C[b] = tn_q_mul(tn_q_from_to(tn_q_rotate(tn_q_mul(C[p], gz), d), c), C[p]);
    else
      C[b] = tn_q_from_to(tn_q_rotate(gz, d), c);
  }
  tn_quat Rrest[TN_BONE_COUNT];
  for (int b = 0; b < TN_BONE_COUNT; b++) {
    Rrest[b] = map[b] >= 0 ? w->wr[map[b]] : tn_q_identity();
    if (map[b] >= 0)
      M[b] = tn_q_conj(tn_q_normalize(tn_q_mul(tn_q_mul(C[b], gz), Rrest[b])));
  }
  if (o->align_bones)
    align_hinges(src, map, w, C, gz, Rrest, M);

  /* The motion's up is the mean hips-to-head direction over (a sample of)
   * the frames, so a skeleton whose zero pose lies down but whose root stands
   * it up in every frame reads as upright. Facing comes from the first
   * frame's left-right axis. */
  int step = src->n_frames > 256 ? src->n_frames / 256 : 1;
  tn_vec3 up_sum = tn_v3(0, 0, 0), left0 = tn_v3(0, 0, 0);
  for (int f = 0; f < src->n_frames; f += step) {
    tn_fk_pose(s, tn_clip_rot(src, f), tn_clip_pos(src, f), w->wr, w->wp);
    tn_vec3 u, l;
    body_axes(map, w->wp, &u, &l);
    up_sum = tn_v3_add(up_sum, u);
    if (f == 0)
      left0 = l;
  }
  tn_vec3 up = tn_v3_len(up_sum) > 1e-9 ? tn_v3_normalize(up_sum)
                                        : tn_v3(0, 1, 0);
  *G = frame_to_canonical(up, left0);
  if (rep) {
    rep->up = up;
    axis_name(up, rep->up_axis);
    rep->forward = tn_q_rotate(tn_q_conj(*G), tn_v3(0, 0, 1));
    /* Frame 0 as a T-pose: both upper arms and forearms horizontal and
     * pointing outwards, thighs pointing down. */
    tn_fk_pose(s, tn_clip_rot(src, 0), tn_clip_pos(src, 0), w->wr, w->wp);
    tn_vec3 lf = tn_v3_normalize(
        tn_v3_sub(left0, tn_v3_scale(up, tn_v3_dot(left0, up))));
    int ok = tn_v3_len(lf) > 0.5;
    static const int arms[] = {TN_BONE_L_UPPER_ARM, TN_BONE_L_FOREARM,
                               TN_BONE_R_UPPER_ARM, TN_BONE_R_FOREARM};
    for (int i = 0; i < 4 && ok; i++) {
      int b = arms[i];
      if (map[b] < 0) {
        ok = 0;
        break;
      }
      tn_vec3 d = src_bone_dir(s, map, b, w->wp);
      double out = tn_v3_dot(d, lf) * (i < 2 ? 1.0 : -1.0);
      if (fabs(tn_v3_dot(d, up)) > sin(15 * TN_DEG) || out < cos(20 * TN_DEG))
        ok = 0;
    }
    for (int b = TN_BONE_L_THIGH; ok && b <= TN_BONE_R_THIGH;
         b += TN_BONE_R_THIGH - TN_BONE_L_THIGH) {
      if (map[b] < 0)
        continue;
      if (tn_v3_dot(src_bone_dir(s, map, b, w->wp), up) > -cos(20 * TN_DEG))
        ok = 0;
    }
    rep->tpose_frame0 = ok;
  }
}

int tn_retarget_run(const tn_clip *src, const tn_retarget_source_map *smap,
                    const tn_retarget_rig *rig, const tn_retarget_opts *opts,
                    tn_traj **out, tn_retarget_report *report) {
  if (out)
    *out = NULL;
  if (report)
    memset(report, 0, sizeof *report);
  tn_retarget_opts defaults;
  tn_retarget_opts_init(&defaults);
  const tn_retarget_opts *o = opts ? opts : &defaults;
  if (!src || !src->skel || src->n_frames < 1 || !smap || !rig || !out)
    return TN_EINVAL;
  if (tn_retarget_rig_check(rig, NULL) != 0)
    return TN_EINVAL;
  const tn_skeleton *s = src->skel;
  int nj = s->n_joints;
  int map[TN_BONE_COUNT];
  int n_mapped = 0;
  for (int b = 0; b < TN_BONE_COUNT; b++) {
    int j = smap->joint[b];
    if (j < -1 || j >= nj || (j >= 0 && s->joints[j].end_site))
      return TN_EINVAL;
    map[b] = j;
    n_mapped += j >= 0;
  }
  if (n_mapped == 0)
    return TN_EINVAL;
  const tn_clip *rest_src = NULL;
  int rest_frame = -1;
  if (o->rest == TN_RT_REST_FRAME) {
    rest_src = src;
    rest_frame = o->rest_frame;
  } else if (o->rest == TN_RT_REST_CLIP) {
    rest_src = o->rest_clip;
    rest_frame = o->rest_frame;
    if (!rest_src || rest_src->skel->n_joints != nj)
      return TN_EINVAL;
  } else if (o->rest != TN_RT_REST_AUTO) {
    return TN_EINVAL;
  }
  if (rest_src && (rest_frame < 0 || rest_frame >= rest_src->n_frames))
    return TN_EINVAL;
  double rate = o->rate_hz > 0 ? o->rate_hz : rig->rate_hz;
  if (!(rate > 0) || !isfinite(rate))
    return TN_EINVAL;

  int nr = rig->n_joints;
  int n_rev = 0;
  for (int k = 0; k < nr; k++)
    n_rev += rig->joints[k].type == TN_RT_REVOLUTE;
  if (n_rev == 0)
    return TN_EINVAL;

  work w = {0};
  int err = TN_ENOMEM;
  tn_traj *t = NULL;
  size_t n_raw;
  if (tn_mul_size((size_t)src->n_frames, (size_t)n_rev, &n_raw) != 0)
    return TN_EOVERFLOW;
  w.wr = tn_calloc((size_t)nj, sizeof *w.wr);
  w.wp = tn_calloc((size_t)nj, sizeof *w.wp);
  w.rest_r = tn_calloc((size_t)nj, sizeof *w.rest_r);
  w.rest_p = tn_calloc((size_t)nj, sizeof *w.rest_p);
  w.raw = tn_calloc(n_raw, sizeof *w.raw);
  w.rev_of = tn_calloc((size_t)nr, sizeof *w.rev_of);
  w.plans = tn_calloc((size_t)(rig->n_maps > 0 ? rig->n_maps : 1),
                      sizeof *w.plans);
  w.names = tn_calloc((size_t)n_rev, sizeof *w.names);
  if (report) {
    report->joints = tn_calloc((size_t)nr, sizeof *report->joints);
    if (!report->joints)
      goto done;
    report->n_joints = nr;
    report->source_map = smap->name;
    report->n_bones_mapped = n_mapped;
    report->rest_frame = rest_src ? rest_frame : -1;
    report->rest_from_clip = rest_src && rest_src != src;
  }
  if (!w.wr || !w.wp || !w.rest_r || !w.rest_p || !w.raw || !w.rev_of ||
      !w.plans || !w.names)
    goto done;
  for (int k = 0, c = 0; k < nr; k++) {
    w.rev_of[k] = rig->joints[k].type == TN_RT_REVOLUTE ? c : -1;
    if (w.rev_of[k] >= 0)
      w.names[c++] = rig->joints[k].name;
  }

  /* The rest pose: zero rotations and offsets, or a frame of a clip. A zero
   * pose that no performer could stand in (jesse_dance's, where every OFFSET
   * points along its own bone's +X, so arms and legs lie along the spine)
   * says nothing about which way a bone's twist is zero; then the frame of
   * the motion nearest the canonical layout serves, as a rest frame would. */
  if (!rest_src) {
    for (int j = 0; j < nj; j++) {
      w.rest_r[j] = tn_q_identity();
      w.rest_p[j] = s->joints[j].offset;
    }
    tn_fk_pose(s, w.rest_r, w.rest_p, w.wr, w.wp);
    int plausible = 1;
    pose_score(s, map, w.wp, &plausible);
    if (!plausible) {
      int step = src->n_frames > 512 ? src->n_frames / 512 : 1;
      double best = HUGE_VAL;
      for (int f = 0; f < src->n_frames; f += step) {
        tn_fk_pose(s, tn_clip_rot(src, f), tn_clip_pos(src, f), w.wr, w.wp);
        double sc = pose_score(s, map, w.wp, NULL);
        if (sc < best) {
          best = sc;
          rest_frame = f;
        }
      }
      rest_src = src;
      if (report) {
        report->rest_frame = rest_frame;
        report->rest_auto_frame = 1;
      }
    }
  }
  for (int j = 0; j < nj; j++) {
    w.rest_r[j] = rest_src ? tn_clip_rot(rest_src, rest_frame)[j]
                           : tn_q_identity();
    w.rest_p[j] = rest_src ? tn_clip_pos(rest_src, rest_frame)[j]
                           : s->joints[j].offset;
  }
  tn_quat M[TN_BONE_COUNT], G;
  for (int b = 0; b < TN_BONE_COUNT; b++)
    M[b] = tn_q_identity();
  source_setup(src, map, o, &w, M, &G, report);

  /* Rig rest pose and the rig's per-bone alignment E_b: from the canonical
   * direction onto the rig's link direction, taken at the first (most
   * proximal) rig joint whose mapping ends in that bone; bones the rig does
   * not drive inherit their parent's. Only limbs are aligned: a rig is
   * described upright, and a neck mounted 1 cm forward of the waist is a
   * build detail, not a lean the performer should be measured against. */
  tn_quat *Rg = tn_calloc((size_t)nr, sizeof *Rg);
  tn_vec3 *Pg = tn_calloc((size_t)nr, sizeof *Pg);
  if (!Rg || !Pg) {
    tn_free(Rg);
    tn_free(Pg);
    goto done;
  }
  for (int k = 0; k < nr; k++) {
    const tn_retarget_joint *j = &rig->joints[k];
    tn_quat loc = j->type == TN_RT_REVOLUTE ? tn_q_axis_angle(j->axis, j->rest)
                                            : tn_q_identity();
    if (j->parent >= 0) {
      Rg[k] = tn_q_mul(Rg[j->parent], loc);
      Pg[k] = tn_v3_add(Pg[j->parent], tn_q_rotate(Rg[j->parent], j->offset));
    } else {
      Rg[k] = loc;
      Pg[k] = j->offset;
    }
  }
  int first_of_bone[TN_BONE_COUNT];
  for (int b = 0; b < TN_BONE_COUNT; b++)
    first_of_bone[b] = -1;
  for (int m = 0; m < rig->n_maps; m++) {
    const tn_retarget_map *mp = &rig->maps[m];
    int b = mp->bones[mp->n_bones - 1];
    if (first_of_bone[b] < 0 || mp->joint < first_of_bone[b])
      first_of_bone[b] = mp->joint;
  }
  tn_quat E[TN_BONE_COUNT];
  int have_e[TN_BONE_COUNT] = {0};
  for (int b = TN_BONE_L_CLAVICLE; b < TN_BONE_COUNT && o->align_bones; b++) {
    if (first_of_bone[b] < 0)
      continue;
    tn_vec3 d = rig_bone_dir(rig, Rg, Pg, first_of_bone, b, first_of_bone[b]);
    if (tn_v3_len(d) > 0.5) {
      E[b] = tn_q_from_to(tn_bone_rest_dir(b), d);
      have_e[b] = 1;
    }
  }
  tn_free(Pg);
  for (int b = 0; b < TN_BONE_COUNT; b++) {
    if (have_e[b])
      continue;
    int p = BONE_PARENT[b];
    E[b] = p != TN_BONE_NONE ? E[p] : tn_q_identity();
  }

  /* Plans: which present source bones, relative to what. */
  int n_plans = 0;
  for (int m = 0; m < rig->n_maps; m++) {
    const tn_retarget_map *mp = &rig->maps[m];
    const tn_retarget_joint *j = &rig->joints[mp->joint];
    plan *p = &w.plans[n_plans];
    memset(p, 0, sizeof *p);
    int ref_decl = mp->reference != TN_BONE_NONE ? mp->reference
                                                 : BONE_PARENT[mp->bones[0]];
    int ref = ref_decl != TN_BONE_NONE ? present_at_or_above(map, ref_decl)
                                       : TN_BONE_NONE;
    for (int i = 0; i < mp->n_bones; i++) {
      int b = mp->bones[i];
      if (map[b] < 0)
        continue;
      int rel = p->n == 0 ? ref : present_at_or_above(map, BONE_PARENT[b]);
      if (rel == b)
        continue;
      p->bone[p->n] = b;
      p->rel[p->n] = rel;
      p->w[p->n] = mp->weights[i];
      p->n++;
    }
    if (report)
      report->joints[mp->joint].driven = p->n > 0;
    if (p->n == 0)
      continue;
    p->rev = w.rev_of[mp->joint];
    p->e_ref = ref_decl != TN_BONE_NONE ? E[ref_decl] : tn_q_identity();
    p->e_term_inv = tn_q_conj(E[mp->bones[mp->n_bones - 1]]);
    tn_quat rp = j->parent >= 0 ? Rg[j->parent] : tn_q_identity();
    p->axis = tn_v3_normalize(tn_q_rotate(rp, j->axis));
    p->comp = mp->component;
    p->order = mp->euler_order;
    p->index = mp->euler_index;
    if (p->comp == TN_RT_EULER) {
      int ax[3];
      tn_euler_axes(p->order, ax);
      double c[3] = {p->axis.x, p->axis.y, p->axis.z};
      p->sign = c[ax[p->index]] < 0 ? -1.0 : 1.0;
    }
    p->gain = mp->gain;
    p->base = j->rest + mp->offset;
    p->lo = o->limits ? j->min : -HUGE_VAL;
    p->hi = o->limits ? j->max : HUGE_VAL;
    p->leader = n_plans;
    if (p->comp == TN_RT_EULER)
      for (int q = 0; q < n_plans; q++)
        if (w.plans[q].comp == TN_RT_EULER && w.plans[q].leader == q &&
            same_rotation(&w.plans[q], p)) {
          p->leader = q;
          break;
        }
    n_plans++;
  }

  /* Unmapped and undriven joints hold rest. */
  for (int f = 0; f < src->n_frames; f++) {
    double *row = w.raw + (size_t)f * (size_t)n_rev;
    for (int k = 0; k < nr; k++)
      if (w.rev_of[k] >= 0)
        row[w.rev_of[k]] = rig->joints[k].rest;
  }

  /* The per-frame loop: world rotations of the source (rotation-only FK),
   * canonical deltas W_b = G R_b M_b, relative rotations, projection. */
  int need = 0;
  for (int b = 0; b < TN_BONE_COUNT; b++)
    if (map[b] + 1 > need)
      need = map[b] + 1;
  tn_quat W[TN_BONE_COUNT];
  for (int f = 0; f < src->n_frames; f++) {
    const tn_quat *lr = tn_clip_rot(src, f);
    for (int j = 0; j < need; j++) {
      int par = s->joints[j].parent;
      w.wr[j] = par >= 0 ? tn_q_mul(w.wr[par], lr[j]) : lr[j];
    }
    for (int b = 0; b < TN_BONE_COUNT; b++)
      if (map[b] >= 0)
        W[b] = tn_q_mul(G, tn_q_mul(w.wr[map[b]], M[b]));
    double *row = w.raw + (size_t)f * (size_t)n_rev;
    for (int i = 0; i < n_plans; i++) {
      plan *p = &w.plans[i];
      if (p->comp == TN_RT_EULER && p->leader != i) {
        row[p->rev] =
            fit_value(p, p->sign * w.plans[p->leader].cur[p->index], NULL);
        continue;
      }
      tn_quat L = tn_q_identity();
      for (int k = 0; k < p->n; k++) {
        tn_quat Wb = W[p->bone[k]];
        tn_quat l = p->rel[k] != TN_BONE_NONE
                        ? tn_q_mul(tn_q_conj(W[p->rel[k]]), Wb)
                        : Wb;
        L = tn_q_mul(L, q_pow(l, p->w[k]));
      }
      tn_quat Lr = tn_q_mul(p->e_ref, tn_q_mul(L, p->e_term_inv));
      if (p->comp == TN_RT_EULER) {
        choose_triple(w.plans, n_plans, i, Lr);
        row[p->rev] = fit_value(p, p->sign * p->cur[p->index], NULL);
      } else {
        double ang = tn_q_swing_twist(Lr, p->axis, NULL, NULL);
        if (p->started)
          ang = near_angle(ang, p->prev_angle);
        p->prev_angle = ang;
        p->started = 1;
        row[p->rev] = fit_value(p, ang, NULL);
      }
    }
  }
  tn_free(Rg);

  /* Resample to the rig's rate (angles are continuous, so linear
   * interpolation is right), then limit each joint. */
  double dur = (src->n_frames - 1) * src->frame_time_s;
  double n_out_d = floor(dur * rate + 1e-6) + 1;
  if (n_out_d > TN_TRAJ_MAX_FRAMES) {
    err = TN_ELIMIT;
    goto done;
  }
  int n_out = (int)n_out_d;
  err = tn_traj_new(&t, n_rev, n_out, 1.0 / rate, w.names);
  if (err)
    goto done;
  err = TN_ENOMEM;
  if (tn_traj_alloc_vel(t) != 0)
    goto done;
  for (int f = 0; f < n_out; f++) {
    double ts = f / rate;
    double fi = ts / src->frame_time_s;
    int f0 = (int)floor(fi);
    if (f0 > src->n_frames - 1)
      f0 = src->n_frames - 1;
    if (f0 < 0)
      f0 = 0;
    int f1 = f0 + 1 < src->n_frames ? f0 + 1 : f0;
    double a = fi - f0;
    if (a < 0)
      a = 0;
    if (a > 1)
      a = 1;
    const double *r0 = w.raw + (size_t)f0 * (size_t)n_rev;
    const double *r1 = w.raw + (size_t)f1 * (size_t)n_rev;
    for (int c = 0; c < n_rev; c++)
      t->pos[(size_t)f * (size_t)n_rev + (size_t)c] =
          r0[c] + (r1[c] - r0[c]) * a;
  }
  for (int k = 0; k < nr; k++) {
    int c = w.rev_of[k];
    if (c < 0)
      continue;
    tn_retarget_joint lim = rig->joints[k];
    if (!o->limits) {
      lim.min = -HUGE_VAL;
      lim.max = HUGE_VAL;
      lim.vel_max = 0;
      lim.acc_max = 0;
    }
    tn_retarget_joint_report jr = {0};
    if (report)
      jr.driven = report->joints[k].driven;
    int i0, i1;
    tn_retarget_report_range(o, n_out, t->period_s, &i0, &i1);
    int e = tn_retarget_limit_range(t->pos + c, n_out, n_rev, t->period_s,
                                    &lim, &jr, i0, i1);
    if (e) {
      err = e;
      goto done;
    }
    if (report)
      report->joints[k] = jr;
  }
  double h = t->period_s;
  for (int f = 0; f < n_out; f++) {
    int a = f > 0 ? f - 1 : f, b = f + 1 < n_out ? f + 1 : f;
    for (int c = 0; c < n_rev; c++)
      t->vel[(size_t)f * (size_t)n_rev + (size_t)c] =
          b > a ? (tn_traj_get(t, b, c) - tn_traj_get(t, a, c)) /
                      ((b - a) * h)
                : 0.0;
  }
  *out = t;
  t = NULL;
  err = 0;
done:
  tn_traj_free(t);
  work_free(&w);
  return err;
}

/* ---- the puppet as a clip --------------------------------------------------- */

int tn_retarget_puppet(const tn_retarget_rig *rig, const tn_traj *traj,
                       tn_clip **out) {
  if (out)
    *out = NULL;
  if (!out || !traj || tn_retarget_rig_check(rig, NULL) != 0)
    return TN_EINVAL;
  tn_skeleton *s = NULL;
  int err = tn_skeleton_new(&s);
  if (err)
    return err;
  int nr = rig->n_joints;
  for (int k = 0; k < nr; k++) {
    const tn_retarget_joint *j = &rig->joints[k];
    int idx = tn_skeleton_add(s, j->name, j->parent, j->offset);
    if (idx < 0) {
      tn_skeleton_free(s);
      return idx;
    }
    tn_joint *sj = &s->joints[idx];
    static const uint8_t root_ch[6] = {TN_CH_XPOS, TN_CH_YPOS, TN_CH_ZPOS,
                                       TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
    int nc = j->parent < 0 ? 6 : 3;
    memcpy(sj->channels, j->parent < 0 ? root_ch : root_ch + 3, (size_t)nc);
    sj->n_channels = nc;
  }
  /* End Sites on leaves, a quarter of the incoming link long (or 2 cm), so a
   * viewer draws the last link with a visible short end. */
  for (int k = 0; k < nr; k++) {
    int leaf = 1;
    for (int c = k + 1; c < nr && leaf; c++)
      leaf = rig->joints[c].parent != k;
    if (!leaf)
      continue;
    tn_vec3 off = rig->joints[k].offset;
    double l = tn_v3_len(off);
    tn_vec3 tip = l > 1e-9 ? tn_v3_scale(off, 0.25) : tn_v3(0, 0.02, 0);
    char name[TN_SKEL_MAX_NAME + 1];
    snprintf(name, sizeof name, "%.200s_end", rig->joints[k].name);
    int idx = tn_skeleton_add(s, name, k, tip);
    if (idx < 0) {
      tn_skeleton_free(s);
      return idx;
    }
    s->joints[idx].end_site = 1;
    s->joints[idx].n_channels = 0;
  }
  err = tn_skeleton_finish(s);
  if (err) {
    tn_skeleton_free(s);
    return err;
  }
  s->unit_m = 0.01;
  tn_clip *c = NULL;
  err = tn_clip_new(&c, s, traj->n_frames, traj->period_s);
  if (err)
    return err;
  int *col = tn_calloc((size_t)nr, sizeof *col);
  if (!col) {
    tn_clip_free(c);
    return TN_ENOMEM;
  }
  for (int k = 0; k < nr; k++)
    col[k] = rig->joints[k].type == TN_RT_REVOLUTE
                 ? tn_traj_find(traj, rig->joints[k].name)
                 : -1;
  for (int f = 0; f < traj->n_frames; f++) {
    tn_quat *r = tn_clip_rot(c, f);
    for (int k = 0; k < nr; k++) {
      const tn_retarget_joint *j = &rig->joints[k];
      if (j->type != TN_RT_REVOLUTE)
        continue;
      double a = col[k] >= 0 ? tn_traj_get(traj, f, col[k]) : j->rest;
      r[k] = tn_q_axis_angle(j->axis, a);
    }
  }
  tn_free(col);
  *out = c;
  return 0;
}
