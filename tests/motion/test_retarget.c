/* Retargeting, analytically: skeletons and clips are built here with
 * tn_skeleton_add / tn_clip_new (no files), driven by known rotations, and
 * the rig angles are compared with the angles that went in. Also the
 * limiter's guarantees as a property test over random motions. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/err.h"
#include "core/traj.h"
#include "motion/clip.h"
#include "motion/fk.h"
#include "motion/retarget.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define DEG TN_DEG

/* ---- a source humanoid ------------------------------------------------------ */

enum {
  S_HIPS, S_SPINE, S_CHEST, S_NECK, S_HEAD, S_HEAD_END,
  S_LCLAV, S_LUA, S_LFA, S_LHAND, S_LHAND_END,
  S_RCLAV, S_RUA, S_RFA, S_RHAND, S_RHAND_END,
  S_LTHIGH, S_LSHIN, S_LFOOT, S_LFOOT_END,
  S_RTHIGH, S_RSHIN, S_RFOOT, S_RFOOT_END,
  S_N
};

typedef enum variant {
  V_Y_UP,  /* upright, +Y up (CMU-like) */
  V_Z_UP,  /* the same, everything turned so +Z is up (fair1-like) */
  V_LYING, /* zero pose lies along +X; the root stands it up (jesse-like) */
} variant;

typedef struct src_desc {
  double arm_down; /* rest-pose arm angle below horizontal, rad (0 = T) */
  variant var;
  int trunk_quirks; /* 1: hips -> spine leans 35 deg back and spine -> chest
                       forward again (fair1's root behind the spine), and
                       the head ends in a stub pointing at the nose
                       (Blender's "face"); the rest pose is still upright */
} src_desc;

/* The motion, as local rotations of the Y-up T-pose skeleton. */
typedef void (*motion_fn)(double t, tn_quat *loc, tn_vec3 *root, void *u);

static tn_quat qz(double a) { return tn_q_axis_angle(tn_v3(0, 0, 1), a); }
static tn_quat qx(double a) { return tn_q_axis_angle(tn_v3(1, 0, 0), a); }
static tn_quat qy(double a) { return tn_q_axis_angle(tn_v3(0, 1, 0), a); }
static tn_quat qconj3(tn_quat k, tn_quat q) {
  return tn_q_mul(k, tn_q_mul(q, tn_q_conj(k)));
}

/* The whole-skeleton turn of a variant (Y-up -> its own frame). */
static tn_quat variant_turn(variant v) {
  switch (v) {
  case V_Z_UP:
    return qx(TN_PI / 2); /* +Y -> +Z */
  case V_LYING:
    return qz(-TN_PI / 2); /* +Y -> +X */
  case V_Y_UP:
    break;
  }
  return tn_q_identity();
}

static tn_clip *make_source(const src_desc *d, int n_frames, double ft,
                            motion_fn fn, void *u) {
  tn_skeleton *s = NULL;
  assert_int_equal(tn_skeleton_new(&s), 0);
  double a = d->arm_down;
  tn_vec3 dl = tn_v3(cos(a), -sin(a), 0), dr = tn_v3(-cos(a), -sin(a), 0);
  struct {
    const char *name;
    int parent;
    tn_vec3 off;
    int end;
  } J[S_N] = {
      {"hips", -1, {0, 1, 0}, 0},
      {"spine", S_HIPS, {0, 0.1, 0}, 0},
      {"chest", S_SPINE, {0, 0.2, 0}, 0},
      {"neck", S_CHEST, {0, 0.2, 0}, 0},
      {"head", S_NECK, {0, 0.1, 0}, 0},
      {"head_end", S_HEAD, {0, 0.15, 0}, 1},
      {"lclav", S_CHEST, {0.05, 0.15, 0}, 0},
      {"lua", S_LCLAV, {0.12, 0, 0}, 0},
      {"lfa", S_LUA, tn_v3_scale(dl, 0.28), 0},
      {"lhand", S_LFA, tn_v3_scale(dl, 0.25), 0},
      {"lhand_end", S_LHAND, tn_v3_scale(dl, 0.1), 1},
      {"rclav", S_CHEST, {-0.05, 0.15, 0}, 0},
      {"rua", S_RCLAV, {-0.12, 0, 0}, 0},
      {"rfa", S_RUA, tn_v3_scale(dr, 0.28), 0},
      {"rhand", S_RFA, tn_v3_scale(dr, 0.25), 0},
      {"rhand_end", S_RHAND, tn_v3_scale(dr, 0.1), 1},
      {"lthigh", S_HIPS, {0.1, -0.05, 0}, 0},
      {"lshin", S_LTHIGH, {0, -0.45, 0}, 0},
      {"lfoot", S_LSHIN, {0, -0.45, 0}, 0},
      {"lfoot_end", S_LFOOT, {0, -0.05, 0.15}, 1},
      {"rthigh", S_HIPS, {-0.1, -0.05, 0}, 0},
      {"rshin", S_RTHIGH, {0, -0.45, 0}, 0},
      {"rfoot", S_RSHIN, {0, -0.45, 0}, 0},
      {"rfoot_end", S_RFOOT, {0, -0.05, 0.15}, 1},
  };
  if (d->trunk_quirks) {
    J[S_SPINE].off = tn_v3(0, 0.1, -0.07);
    J[S_CHEST].off = tn_v3(0, 0.2, 0.07);
    J[S_HEAD_END].off = tn_v3(0, -0.05, 0.13);
  }
  tn_quat K = variant_turn(d->var);
  for (int j = 0; j < S_N; j++) {
    tn_vec3 off = tn_q_rotate(K, J[j].off);
    if (d->var == V_LYING && j == S_HIPS)
      off = J[j].off; /* the root stays where it is; its rotation turns */
    int idx = tn_skeleton_add(s, J[j].name, J[j].parent, off);
    assert_int_equal(idx, j);
    tn_joint *jt = &s->joints[idx];
    if (J[j].end) {
      jt->end_site = 1;
      continue;
    }
    static const uint8_t ch[6] = {TN_CH_XPOS, TN_CH_YPOS, TN_CH_ZPOS,
                                  TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
    int n = j == 0 ? 6 : 3;
    memcpy(jt->channels, j == 0 ? ch : ch + 3, (size_t)n);
    jt->n_channels = n;
  }
  assert_int_equal(tn_skeleton_finish(s), 0);
  s->unit_m = 1;
  tn_clip *c = NULL;
  assert_int_equal(tn_clip_new(&c, s, n_frames, ft), 0);
  /* Arm rest corrections: the A-pose bone's world rotation is the T-pose
   * one times Ka^-1, so it points where the T-pose bone points. */
  tn_quat kl = qz(-a), kr = qz(a);
  for (int f = 0; f < n_frames; f++) {
    tn_quat loc[S_N];
    for (int j = 0; j < S_N; j++)
      loc[j] = tn_q_identity();
    tn_vec3 root = tn_v3(0, 1, 0);
    if (fn)
      fn(f * ft, loc, &root, u);
    loc[S_LUA] = tn_q_mul(loc[S_LUA], tn_q_conj(kl));
    loc[S_LFA] = qconj3(kl, loc[S_LFA]);
    loc[S_LHAND] = qconj3(kl, loc[S_LHAND]);
    loc[S_RUA] = tn_q_mul(loc[S_RUA], tn_q_conj(kr));
    loc[S_RFA] = qconj3(kr, loc[S_RFA]);
    loc[S_RHAND] = qconj3(kr, loc[S_RHAND]);
    tn_quat *r = tn_clip_rot(c, f);
    tn_vec3 *p = tn_clip_pos(c, f);
    for (int j = 0; j < S_N; j++) {
      if (d->var == V_LYING)
        r[j] = j == 0 ? tn_q_mul(loc[j], tn_q_conj(K)) : qconj3(K, loc[j]);
      else
        r[j] = qconj3(K, loc[j]);
    }
    p[0] = d->var == V_LYING ? root : tn_q_rotate(K, root);
  }
  return c;
}

static void source_map(tn_retarget_source_map *m) {
  tn_retarget_source_map_init(m);
  m->name = "test";
  int b2j[][2] = {
      {TN_BONE_HIPS, S_HIPS},        {TN_BONE_SPINE, S_SPINE},
      {TN_BONE_CHEST, S_CHEST},      {TN_BONE_NECK, S_NECK},
      {TN_BONE_HEAD, S_HEAD},        {TN_BONE_L_CLAVICLE, S_LCLAV},
      {TN_BONE_L_UPPER_ARM, S_LUA},  {TN_BONE_L_FOREARM, S_LFA},
      {TN_BONE_L_HAND, S_LHAND},     {TN_BONE_R_CLAVICLE, S_RCLAV},
      {TN_BONE_R_UPPER_ARM, S_RUA},  {TN_BONE_R_FOREARM, S_RFA},
      {TN_BONE_R_HAND, S_RHAND},     {TN_BONE_L_THIGH, S_LTHIGH},
      {TN_BONE_L_SHIN, S_LSHIN},     {TN_BONE_L_FOOT, S_LFOOT},
      {TN_BONE_R_THIGH, S_RTHIGH},   {TN_BONE_R_SHIN, S_RSHIN},
      {TN_BONE_R_FOOT, S_RFOOT},
  };
  for (size_t i = 0; i < sizeof b2j / sizeof b2j[0]; i++)
    m->joint[b2j[i][0]] = b2j[i][1];
}

/* ---- a test rig ----------------------------------------------------------------- */

enum {
  R_TORSO, R_WAIST, R_CHEST, R_NPAN, R_NTILT, R_NROLL, R_HEAD,
  R_LSH, R_LEL, R_LHAND, R_RSH, R_REL, R_RHAND, R_N
};

typedef struct rig_fix {
  tn_retarget_joint j[R_N];
  tn_retarget_map m[R_N];
  tn_retarget_rig rig;
} rig_fix;

static tn_retarget_joint rj(const char *name, int parent, tn_vec3 off,
                            int revolute, tn_vec3 axis) {
  tn_retarget_joint j;
  memset(&j, 0, sizeof j);
  j.name = name;
  j.parent = parent;
  j.offset = off;
  j.type = revolute ? TN_RT_REVOLUTE : TN_RT_FIXED;
  j.axis = axis;
  j.min = -TN_PI;
  j.max = TN_PI;
  return j;
}

static tn_retarget_map rmap(int joint, int bone, tn_retarget_component c,
                            tn_euler_order o, int idx) {
  tn_retarget_map m;
  memset(&m, 0, sizeof m);
  m.joint = joint;
  m.n_bones = 1;
  m.bones[0] = bone;
  m.weights[0] = 1;
  m.reference = TN_BONE_NONE;
  m.component = c;
  m.euler_order = o;
  m.euler_index = idx;
  m.gain = 1;
  return m;
}

/* A bust: waist (Y twist of spine+chest), neck pan/tilt/roll (YXZ Euler of
 * the head over the chest), shoulders raising the arms sideways (Z twist),
 * elbows bending about Y. arms_down puts the rig's arms along -Y at rest. */
static void make_rig(rig_fix *r, int arms_down) {
  tn_vec3 X = tn_v3(1, 0, 0), Y = tn_v3(0, 1, 0), Z = tn_v3(0, 0, 1);
  tn_vec3 dl = arms_down ? tn_v3(0, -1, 0) : X;
  tn_vec3 dr = arms_down ? tn_v3(0, -1, 0) : tn_v3(-1, 0, 0);
  r->j[R_TORSO] = rj("torso", -1, tn_v3(0, 0, 0), 0, Y);
  r->j[R_WAIST] = rj("waist", R_TORSO, tn_v3(0, 0.1, 0), 1, Y);
  r->j[R_CHEST] = rj("chest", R_WAIST, tn_v3(0, 0.3, 0), 0, Y);
  r->j[R_NPAN] = rj("neck_pan", R_CHEST, tn_v3(0, 0.1, 0), 1, Y);
  r->j[R_NTILT] = rj("neck_tilt", R_NPAN, tn_v3(0, 0, 0), 1, X);
  r->j[R_NROLL] = rj("neck_roll", R_NTILT, tn_v3(0, 0, 0), 1, Z);
  r->j[R_HEAD] = rj("head", R_NROLL, tn_v3(0, 0.12, 0), 0, Y);
  r->j[R_LSH] = rj("l_shoulder", R_CHEST, tn_v3(0.15, 0, 0), 1, Z);
  r->j[R_LEL] = rj("l_elbow", R_LSH, tn_v3_scale(dl, 0.2), 1, Y);
  r->j[R_LHAND] = rj("l_hand", R_LEL, tn_v3_scale(dl, 0.2), 0, Y);
  r->j[R_RSH] = rj("r_shoulder", R_CHEST, tn_v3(-0.15, 0, 0), 1, Z);
  r->j[R_REL] = rj("r_elbow", R_RSH, tn_v3_scale(dr, 0.2), 1, Y);
  r->j[R_RHAND] = rj("r_hand", R_REL, tn_v3_scale(dr, 0.2), 0, Y);
  int n = 0;
  r->m[n] = rmap(R_WAIST, TN_BONE_SPINE, TN_RT_TWIST, TN_EULER_XYZ, 0);
  r->m[n].n_bones = 2;
  r->m[n].bones[1] = TN_BONE_CHEST;
  r->m[n].weights[1] = 1;
  n++;
  r->m[n++] = rmap(R_NPAN, TN_BONE_HEAD, TN_RT_EULER, TN_EULER_YXZ, 0);
  r->m[n++] = rmap(R_NTILT, TN_BONE_HEAD, TN_RT_EULER, TN_EULER_YXZ, 1);
  r->m[n++] = rmap(R_NROLL, TN_BONE_HEAD, TN_RT_EULER, TN_EULER_YXZ, 2);
  for (int i = 1; i <= 3; i++)
    r->m[n - i].reference = TN_BONE_CHEST;
  r->m[n++] = rmap(R_LSH, TN_BONE_L_UPPER_ARM, TN_RT_TWIST, TN_EULER_XYZ, 0);
  r->m[n++] = rmap(R_LEL, TN_BONE_L_FOREARM, TN_RT_TWIST, TN_EULER_XYZ, 0);
  r->m[n++] = rmap(R_RSH, TN_BONE_R_UPPER_ARM, TN_RT_TWIST, TN_EULER_XYZ, 0);
  r->m[n++] = rmap(R_REL, TN_BONE_R_FOREARM, TN_RT_TWIST, TN_EULER_XYZ, 0);
  r->rig.n_joints = R_N;
  r->rig.joints = r->j;
  r->rig.n_maps = n;
  r->rig.maps = r->m;
  r->rig.rate_hz = 100;
}

static tn_traj *run(const tn_clip *c, const tn_retarget_rig *rig,
                    const tn_retarget_opts *o, tn_retarget_report *rep) {
  tn_retarget_source_map m;
  source_map(&m);
  tn_traj *t = NULL;
  int err = tn_retarget_run(c, &m, rig, o, &t, rep);
  assert_int_equal(err, 0);
  assert_non_null(t);
  return t;
}

static double col(const tn_traj *t, int f, const char *name) {
  int c = tn_traj_find(t, name);
  assert_true(c >= 0);
  return tn_traj_get(t, f, c);
}

/* ---- motions -------------------------------------------------------------------- */

static void m_elbow_sine(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)root;
  double amp = *(double *)u;
  loc[S_LFA] = qy(amp * sin(2 * TN_PI * 0.7 * t));
}

static void m_elbow_ortho(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)root;
  (void)u;
  loc[S_LFA] = qz(70 * DEG * sin(2 * TN_PI * 0.5 * t));
}

/* Everything moves: hips turn and sway, spine, neck and head, both arms in
 * all three axes, legs. */
static void m_busy(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)u;
  double w = 2 * TN_PI * 0.4;
  root->x = 0.1 * sin(w * t);
  loc[S_HIPS] = tn_q_mul(qy(0.6 * sin(0.5 * w * t)), qx(0.1 * sin(w * t)));
  loc[S_SPINE] = tn_q_mul(qy(0.2 * sin(w * t)), qx(0.1 * cos(w * t)));
  loc[S_CHEST] = tn_q_mul(qy(0.15 * cos(w * t)), qz(0.1 * sin(w * t)));
  loc[S_NECK] = qx(0.1 * sin(1.3 * w * t));
  loc[S_HEAD] = tn_q_mul(qy(0.5 * sin(w * t)), qx(0.3 * cos(0.7 * w * t)));
  loc[S_LUA] = tn_q_mul(qz(-1.0 * (0.5 + 0.5 * sin(w * t))),
                        qy(0.4 * cos(w * t)));
  loc[S_LFA] = tn_q_mul(qy(-0.8 * (0.5 + 0.5 * cos(w * t))), qx(0.2));
  loc[S_RUA] = tn_q_mul(qz(0.9 * (0.5 + 0.5 * cos(w * t))),
                        qy(-0.3 * sin(w * t)));
  loc[S_RFA] = qy(0.7 * (0.5 + 0.5 * sin(1.5 * w * t)));
  loc[S_LTHIGH] = qx(-0.5 * sin(w * t));
  loc[S_LSHIN] = qx(0.6 * (0.5 + 0.5 * sin(w * t)));
  loc[S_RTHIGH] = qx(0.5 * sin(w * t));
}

/* ---- tests ------------------------------------------------------------------------ */

static void test_bones(void **state) {
  (void)state;
  assert_int_equal(tn_bone_parse("hips"), TN_BONE_HIPS);
  assert_int_equal(tn_bone_parse("r_toe"), TN_BONE_R_TOE);
  assert_int_equal(tn_bone_parse("l_forearm"), TN_BONE_L_FOREARM);
  assert_int_equal(tn_bone_parse("Hips"), TN_ENOENT);
  assert_string_equal(tn_bone_name(TN_BONE_R_UPPER_ARM), "r_upper_arm");
  assert_null(tn_bone_name(TN_BONE_COUNT));
  assert_int_equal(tn_bone_parent(TN_BONE_L_UPPER_ARM), TN_BONE_L_CLAVICLE);
  assert_int_equal(tn_bone_parent(TN_BONE_R_CLAVICLE), TN_BONE_CHEST);
  assert_int_equal(tn_bone_parent(TN_BONE_R_THIGH), TN_BONE_HIPS);
  assert_int_equal(tn_bone_parent(TN_BONE_HIPS), TN_BONE_NONE);
  for (int b = 0; b < TN_BONE_COUNT; b++) {
    assert_int_equal(tn_bone_parse(tn_bone_name(b)), b);
    assert_true(tn_bone_parent(b) < b);
  }
  assert_true(tn_bone_rest_dir(TN_BONE_R_FOREARM).x == -1);
  assert_true(tn_bone_rest_dir(TN_BONE_L_SHIN).y == -1);
}

/* A source elbow rotating about its hinge by a known sine gives the rig
 * elbow exactly that sine. */
static void test_elbow_sine(void **state) {
  (void)state;
  double amp = 60 * DEG;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 301, 0.01, m_elbow_sine, &amp);
  rig_fix r;
  make_rig(&r, 0);
  tn_traj *t = run(c, &r.rig, NULL, NULL);
  assert_int_equal(t->n_frames, 301);
  assert_int_equal(t->n_joints, 8); /* the revolute joints */
  double worst = 0;
  for (int f = 0; f < t->n_frames; f++) {
    double want = amp * sin(2 * TN_PI * 0.7 * f * 0.01);
    worst = fmax(worst, fabs(col(t, f, "l_elbow") - want));
    assert_true(fabs(col(t, f, "r_elbow")) < 1e-9);
    assert_true(fabs(col(t, f, "l_shoulder")) < 1e-9);
  }
  assert_true(worst < 0.01 * DEG);
  tn_traj_free(t);
  tn_clip_free(c);
}

static void test_orthogonal_gives_zero_twist(void **state) {
  (void)state;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 200, 0.01, m_elbow_ortho, NULL);
  rig_fix r;
  make_rig(&r, 0);
  tn_traj *t = run(c, &r.rig, NULL, NULL);
  for (int f = 0; f < t->n_frames; f++)
    assert_true(fabs(col(t, f, "l_elbow")) < 1e-9);
  /* ... while the same motion does move a joint whose axis is Z: swap the
   * elbow axis and it follows the full angle. */
  r.j[R_LEL].axis = tn_v3(0, 0, 1);
  tn_traj_free(t);
  t = run(c, &r.rig, NULL, NULL);
  assert_true(fabs(col(t, 50, "l_elbow") - 70 * DEG * sin(2 * TN_PI * 0.25)) <
              1e-9);
  tn_traj_free(t);
  tn_clip_free(c);
}

static void assert_same_traj(const tn_traj *a, const tn_traj *b, double tol) {
  assert_int_equal(a->n_frames, b->n_frames);
  assert_int_equal(a->n_joints, b->n_joints);
  double worst = 0;
  for (size_t i = 0; i < (size_t)a->n_frames * (size_t)a->n_joints; i++)
    worst = fmax(worst, fabs(a->pos[i] - b->pos[i]));
  if (worst > tol)
    fprintf(stderr, "max difference %g rad\n", worst);
  assert_true(worst <= tol);
}

/* The same motion on a T-pose and on an A-pose skeleton gives the same rig
 * angles, and the arms really move (the comparison is not of zeros). */
static void test_tpose_apose_same(void **state) {
  (void)state;
  src_desc dt = {0, V_Y_UP, 0}, da = {40 * DEG, V_Y_UP, 0};
  tn_clip *ct = make_source(&dt, 250, 0.01, m_busy, NULL);
  tn_clip *ca = make_source(&da, 250, 0.01, m_busy, NULL);
  rig_fix r;
  make_rig(&r, 0);
  tn_retarget_report rt, ra;
  tn_traj *tt = run(ct, &r.rig, NULL, &rt);
  tn_traj *ta = run(ca, &r.rig, NULL, &ra);
  assert_same_traj(tt, ta, 1e-9);
  assert_int_equal(rt.rest_arms_deg, 0);
  assert_int_equal(ra.rest_arms_deg, 40);
  assert_int_equal(rt.tpose_frame0, 0); /* frame 0 of m_busy: arms not out */
  double lo = 0, hi = 0;
  for (int f = 0; f < tt->n_frames; f++) {
    lo = fmin(lo, col(tt, f, "l_shoulder"));
    hi = fmax(hi, col(tt, f, "l_shoulder"));
  }
  assert_true(hi - lo > 0.9); /* the sideways swing of m_busy, ~1 rad */
  /* Without per-bone alignment the A-pose reads as arms lowered by 40 deg. */
  tn_retarget_opts o;
  tn_retarget_opts_init(&o);
  o.align_bones = 0;
  o.limits = 0;
  tn_traj *tn = run(ca, &r.rig, &o, NULL);
  tn_traj *tn0 = run(ct, &r.rig, &o, NULL); /* a T-pose needs none */
  assert_true(fabs(col(tn, 0, "l_shoulder") - (col(tn0, 0, "l_shoulder") +
                                               40 * DEG)) < 1e-6);
  tn_traj_free(tn);
  tn_traj_free(tn0);
  tn_traj_free(tt);
  tn_traj_free(ta);
  tn_retarget_report_free(&rt);
  tn_retarget_report_free(&ra);
  tn_clip_free(ct);
  tn_clip_free(ca);
}

/* Z-up and lying-down-zero-pose copies of a Y-up source retarget the same,
 * and the report names the up axis. */
static void test_up_axis_variants(void **state) {
  (void)state;
  src_desc dy = {0, V_Y_UP, 0}, dz = {0, V_Z_UP, 0}, dl = {0, V_LYING, 0};
  tn_clip *cy = make_source(&dy, 200, 0.01, m_busy, NULL);
  tn_clip *cz = make_source(&dz, 200, 0.01, m_busy, NULL);
  tn_clip *cl = make_source(&dl, 200, 0.01, m_busy, NULL);
  rig_fix r;
  make_rig(&r, 0);
  tn_retarget_report ry, rz, rl;
  tn_traj *ty = run(cy, &r.rig, NULL, &ry);
  tn_traj *tz = run(cz, &r.rig, NULL, &rz);
  tn_traj *tl = run(cl, &r.rig, NULL, &rl);
  assert_same_traj(ty, tz, 1e-9);
  assert_same_traj(ty, tl, 1e-9);
  assert_string_equal(ry.up_axis, "+Y");
  assert_string_equal(rz.up_axis, "+Z");
  assert_string_equal(rl.up_axis, "+Y"); /* the motion is upright */
  assert_true(rl.rest_up.x > 0.99);      /* the zero pose is not */
  assert_true(rz.up.z > 0.95);
  tn_traj_free(ty);
  tn_traj_free(tz);
  tn_traj_free(tl);
  tn_retarget_report_free(&ry);
  tn_retarget_report_free(&rz);
  tn_retarget_report_free(&rl);
  tn_clip_free(cy);
  tn_clip_free(cz);
  tn_clip_free(cl);
}

typedef struct ptr {
  double pan, tilt, roll; /* amplitudes */
} ptr;

static void m_head_euler(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)root;
  const ptr *p = u;
  double a[3] = {p->pan * sin(2 * TN_PI * 0.3 * t),
                 p->tilt * sin(2 * TN_PI * 0.5 * t + 1),
                 p->roll * sin(2 * TN_PI * 0.7 * t + 2)};
  loc[S_HEAD] = tn_quat_from_euler(a, TN_EULER_YXZ);
  /* The neck moves too; the head is measured over the chest, so the rig
   * sees neck * head. Keep the neck still here so the triple is known. */
}

static void test_euler_chain(void **state) {
  (void)state;
  ptr p = {70 * DEG, 35 * DEG, 25 * DEG};
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 300, 0.01, m_head_euler, &p);
  rig_fix r;
  make_rig(&r, 0);
  /* A tilt servo mounted the other way round sees the opposite sign. */
  r.j[R_NTILT].axis = tn_v3(-1, 0, 0);
  tn_traj *t = run(c, &r.rig, NULL, NULL);
  for (int f = 0; f < t->n_frames; f++) {
    double tt = f * 0.01;
    assert_true(fabs(col(t, f, "neck_pan") - p.pan * sin(2 * TN_PI * 0.3 * tt)) < 1e-9);
    assert_true(fabs(col(t, f, "neck_tilt") +
                     p.tilt * sin(2 * TN_PI * 0.5 * tt + 1)) < 1e-9);
    assert_true(fabs(col(t, f, "neck_roll") -
                     p.roll * sin(2 * TN_PI * 0.7 * tt + 2)) < 1e-9);
  }
  tn_traj_free(t);
  tn_clip_free(c);
}

static void m_head_lean(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  m_head_euler(t, loc, root, u);
  loc[S_CHEST] = qx(0.3 * sin(2 * TN_PI * 0.4 * t));
}

/* Trunk geometry is not posture: a skeleton whose hips -> spine link leans
 * back (fair1) and whose head ends in a forward stub (Blender's "face"),
 * Z-up, standing upright at rest, gives the same lean and neck angles as
 * the plain one: exactly the rotations that went in. Before the trunk was
 * exempted from per-bone alignment this read a constant ~35 degree lean
 * and a ~111 degree head tilt. */
static void test_trunk_geometry_is_not_posture(void **state) {
  (void)state;
  ptr p = {30 * DEG, 20 * DEG, 10 * DEG};
  for (int v = 0; v < 2; v++) {
    src_desc d = {0, v ? V_Z_UP : V_Y_UP, 1};
    tn_clip *c = make_source(&d, 200, 0.01, m_head_lean, &p);
    rig_fix r;
    make_rig(&r, 0);
    /* The waist servo as a lean joint: chest over hips, about X. */
    r.j[R_WAIST].axis = tn_v3(1, 0, 0);
    r.m[0] = rmap(R_WAIST, TN_BONE_CHEST, TN_RT_TWIST, TN_EULER_XYZ, 0);
    r.m[0].reference = TN_BONE_HIPS;
    tn_traj *t = run(c, &r.rig, NULL, NULL);
    for (int f = 0; f < t->n_frames; f++) {
      double tt = f * 0.01;
      assert_true(fabs(col(t, f, "waist") - 0.3 * sin(2 * TN_PI * 0.4 * tt)) <
                  1e-6);
      assert_true(fabs(col(t, f, "neck_pan") -
                       p.pan * sin(2 * TN_PI * 0.3 * tt)) < 1e-6);
      assert_true(fabs(col(t, f, "neck_tilt") -
                       p.tilt * sin(2 * TN_PI * 0.5 * tt + 1)) < 1e-6);
      assert_true(fabs(col(t, f, "neck_roll") -
                       p.roll * sin(2 * TN_PI * 0.7 * tt + 2)) < 1e-6);
    }
    tn_traj_free(t);
    tn_clip_free(c);
  }
}

typedef struct twoang {
  double a, b;
} twoang;

static void m_spine_chest(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)root;
  const twoang *k = u;
  loc[S_SPINE] = qy(k->a * sin(2 * TN_PI * 0.5 * t));
  loc[S_CHEST] = qy(k->b * sin(2 * TN_PI * 0.5 * t));
}

/* Many-to-one: spine and chest both onto the waist servo, composed; with
 * weights, scaled; gain and offset on top. */
static void test_many_to_one_gain_offset(void **state) {
  (void)state;
  twoang k = {20 * DEG, 15 * DEG};
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 101, 0.01, m_spine_chest, &k);
  rig_fix r;
  make_rig(&r, 0);
  tn_traj *t = run(c, &r.rig, NULL, NULL);
  double s = sin(2 * TN_PI * 0.5 * 0.25);
  assert_true(fabs(col(t, 25, "waist") - (k.a + k.b) * s) < 1e-9);
  tn_traj_free(t);
  r.m[0].weights[0] = 0.5;
  r.m[0].weights[1] = 0.5;
  r.m[0].gain = 2.0;
  r.m[0].offset = 5 * DEG;
  r.j[R_WAIST].rest = -3 * DEG;
  t = run(c, &r.rig, NULL, NULL);
  assert_true(fabs(col(t, 25, "waist") -
                   (-3 * DEG + 5 * DEG + 2.0 * 0.5 * (k.a + k.b) * s)) < 1e-9);
  tn_traj_free(t);
  tn_clip_free(c);
}

/* A rig whose arms hang down at rest follows a T-posed performer by raising
 * them 90 degrees, and an A-posed rest (40 deg down) by 50; and the
 * T-pose/A-pose equivalence holds on this rig too. */
static void test_rig_rest_alignment(void **state) {
  (void)state;
  src_desc dt = {0, V_Y_UP, 0}, da = {40 * DEG, V_Y_UP, 0};
  tn_clip *ct = make_source(&dt, 50, 0.02, NULL, NULL);
  rig_fix r;
  make_rig(&r, 1);
  tn_traj *t = run(ct, &r.rig, NULL, NULL);
  assert_true(fabs(col(t, 10, "l_shoulder") - 90 * DEG) < 1e-9);
  assert_true(fabs(col(t, 10, "r_shoulder") + 90 * DEG) < 1e-9);
  assert_true(fabs(col(t, 10, "l_elbow")) < 1e-9);
  tn_traj_free(t);
  tn_clip_free(ct);
  /* The A-posed performer standing still in their rest pose. */
  tn_clip *ca = make_source(&da, 50, 0.02, NULL, NULL);
  t = run(ca, &r.rig, NULL, NULL);
  /* aligned: rest pose = canonical T, so standing in it reads as T */
  assert_true(fabs(col(t, 10, "l_shoulder") - 90 * DEG) < 1e-9);
  tn_traj_free(t);
  tn_clip_free(ca);
  /* A performer holding the arms 40 deg down, on a T-pose skeleton. */
  ct = make_source(&dt, 50, 0.02, NULL, NULL);
  for (int f = 0; f < ct->n_frames; f++) {
    tn_clip_rot(ct, f)[S_LUA] = qz(-40 * DEG);
    tn_clip_rot(ct, f)[S_RUA] = qz(40 * DEG);
  }
  t = run(ct, &r.rig, NULL, NULL);
  assert_true(fabs(col(t, 10, "l_shoulder") - 50 * DEG) < 1e-9);
  assert_true(fabs(col(t, 10, "r_shoulder") + 50 * DEG) < 1e-9);
  tn_traj_free(t);
  tn_clip_free(ct);
}

/* A T-pose frame 0 is detected and can be used as the rest frame; a named
 * rest frame in an A-pose makes that pose the reference. */
static void test_rest_frame(void **state) {
  (void)state;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 100, 0.01, m_busy, NULL);
  /* Frame 0 becomes a T-pose standing still. */
  for (int j = 0; j < S_N; j++)
    tn_clip_rot(c, 0)[j] = tn_q_identity();
  rig_fix r;
  make_rig(&r, 0);
  tn_retarget_report rep;
  tn_traj *ta = run(c, &r.rig, NULL, &rep);
  assert_int_equal(rep.tpose_frame0, 1);
  assert_int_equal(rep.rest_frame, -1);
  tn_retarget_report_free(&rep);
  tn_retarget_opts o;
  tn_retarget_opts_init(&o);
  o.rest = TN_RT_REST_FRAME;
  o.rest_frame = 0;
  tn_traj *tb = run(c, &r.rig, &o, &rep);
  assert_int_equal(rep.rest_frame, 0);
  assert_same_traj(ta, tb, 1e-9);
  tn_retarget_report_free(&rep);
  tn_traj_free(tb);
  /* A reference clip whose frame 0 is the same T-pose: the same again. */
  tn_clip *ref = NULL;
  assert_int_equal(tn_clip_slice(c, 0, 1, &ref), 0);
  o.rest = TN_RT_REST_CLIP;
  o.rest_clip = ref;
  tb = run(c, &r.rig, &o, NULL);
  assert_same_traj(ta, tb, 1e-9);
  tn_traj_free(tb);
  /* Another frame as rest keeps every bone's direction (the per-bone
   * alignment puts each rest direction on the canonical one) and changes
   * only the twist reference, so a hinge that moves only with its bone's
   * direction, the shoulder here, gives the same angles. */
  o.rest = TN_RT_REST_FRAME;
  o.rest_frame = 40;
  tb = run(c, &r.rig, &o, NULL);
  assert_true(fabs(col(tb, 70, "l_shoulder") - col(ta, 70, "l_shoulder")) < 0.2);
  tn_traj_free(tb);
  o.rest = TN_RT_REST_CLIP;
  o.rest_frame = 0;
  o.rest_frame = 1; /* out of range of the one-frame reference */
  tn_retarget_source_map m;
  source_map(&m);
  tn_traj *bad = (tn_traj *)&m;
  assert_int_equal(tn_retarget_run(c, &m, &r.rig, &o, &bad, NULL), TN_EINVAL);
  assert_null(bad);
  tn_clip_free(ref);
  tn_traj_free(ta);
  tn_clip_free(c);
}

static void test_resample_rate(void **state) {
  (void)state;
  double amp = 30 * DEG;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 241, 1.0 / 120, m_elbow_sine, &amp); /* 2 s */
  rig_fix r;
  make_rig(&r, 0);
  r.rig.rate_hz = 50;
  tn_traj *t = run(c, &r.rig, NULL, NULL);
  assert_int_equal(t->n_frames, 101);
  assert_true(fabs(t->period_s - 0.02) < 1e-15);
  /* Linear interpolation of a 0.7 Hz sine sampled at 120 Hz: error below
   * amp * (w h)^2 / 8 = 0.005 deg. */
  for (int f = 0; f < t->n_frames; f++)
    assert_true(fabs(col(t, f, "l_elbow") -
                     amp * sin(2 * TN_PI * 0.7 * f * 0.02)) < 0.006 * DEG);
  assert_non_null(t->vel);
  /* central-difference velocity at f = 50 (t = 1 s) */
  double v = amp * 2 * TN_PI * 0.7 * cos(2 * TN_PI * 0.7 * 1.0);
  assert_true(fabs(t->vel[50 * t->n_joints + tn_traj_find(t, "l_elbow")] - v) <
              0.01 * fabs(v) + 1e-3);
  tn_traj_free(t);
  tn_clip_free(c);
}

/* The puppet clip: one joint per rig joint plus End Sites, and FK puts the
 * left hand where the elbow angle says. */
static void test_puppet(void **state) {
  (void)state;
  double amp = 60 * DEG;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 101, 0.01, m_elbow_sine, &amp);
  rig_fix r;
  make_rig(&r, 0);
  tn_traj *t = run(c, &r.rig, NULL, NULL);
  tn_clip *p = NULL;
  assert_int_equal(tn_retarget_puppet(&r.rig, t, &p), 0);
  assert_int_equal(p->n_frames, t->n_frames);
  assert_int_equal(tn_skeleton_count_joints(p->skel), R_N);
  assert_int_equal(p->skel->n_joints, R_N + 3); /* head, both hands */
  assert_true(p->skel->joints[0].has_pos);
  tn_vec3 *wp = calloc((size_t)p->skel->n_joints, sizeof *wp);
  int f = 36; /* 0.36 s */
  tn_fk_pose(p->skel, tn_clip_rot(p, f), tn_clip_pos(p, f), NULL, wp);
  double a = col(t, f, "l_elbow");
  /* elbow at (0.15, 0.4, 0); forearm 0.2 along X turned about +Y by a */
  tn_vec3 want = tn_v3(0.15 + 0.2 + 0.2 * cos(a), 0.4, -0.2 * sin(a));
  tn_vec3 got = wp[R_LHAND];
  assert_true(tn_v3_len(tn_v3_sub(got, want)) < 1e-9);
  assert_true(wp[R_HEAD].y > wp[R_TORSO].y);
  free(wp);
  tn_clip_free(p);
  tn_traj_free(t);
  tn_clip_free(c);
}

static void test_rig_check(void **state) {
  (void)state;
  rig_fix r;
  make_rig(&r, 0);
  int bad = 99;
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), 0);
  assert_int_equal(bad, -1);
  r.j[R_LEL].min = 1;
  r.j[R_LEL].max = 0;
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), TN_EINVAL);
  assert_int_equal(bad, R_LEL);
  make_rig(&r, 0);
  r.j[R_NTILT].axis = tn_v3(1, 1, 0);
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), TN_EINVAL);
  assert_int_equal(bad, R_NTILT);
  make_rig(&r, 0);
  r.m[1].joint = R_HEAD; /* a fixed joint */
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), TN_EINVAL);
  assert_int_equal(bad, R_HEAD);
  make_rig(&r, 0);
  r.m[2].joint = r.m[1].joint; /* twice */
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), TN_EINVAL);
  make_rig(&r, 0);
  r.m[1].euler_index = 3;
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), TN_EINVAL);
  make_rig(&r, 0);
  r.j[R_LEL].rest = 4; /* outside [-pi, pi] */
  assert_int_equal(tn_retarget_rig_check(&r.rig, &bad), TN_EINVAL);
}

/* Bones the source lacks: joints mapped only to them hold rest and say so. */
static void test_missing_bones(void **state) {
  (void)state;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 50, 0.01, m_busy, NULL);
  rig_fix r;
  make_rig(&r, 0);
  r.j[R_LEL].rest = 0.3;
  tn_retarget_source_map m;
  source_map(&m);
  m.joint[TN_BONE_L_FOREARM] = -1;
  tn_traj *t = NULL;
  tn_retarget_report rep;
  assert_int_equal(tn_retarget_run(c, &m, &r.rig, NULL, &t, &rep), 0);
  assert_int_equal(rep.joints[R_LEL].driven, 0);
  assert_int_equal(rep.joints[R_REL].driven, 1);
  for (int f = 0; f < t->n_frames; f++)
    assert_true(col(t, f, "l_elbow") == 0.3);
  tn_retarget_report_free(&rep);
  tn_traj_free(t);
  /* A map that points at an End Site is refused. */
  m.joint[TN_BONE_L_FOREARM] = S_LHAND_END;
  assert_int_equal(tn_retarget_run(c, &m, &r.rig, NULL, &t, NULL), TN_EINVAL);
  tn_clip_free(c);
}

/* A skeleton like jesse_dance.bvh: every joint's local frame turned by its
 * own arbitrary rotation Q_j (OFFSETs expressed in those frames), so the
 * zero pose is a tangle no one could stand in, while every frame's world
 * pose is exactly the T-pose skeleton's. */
static tn_clip *scramble(const tn_clip *c, tn_test_rng *rng) {
  tn_clip *o = NULL;
  assert_int_equal(tn_clip_copy(c, &o), 0);
  int n = c->skel->n_joints;
  tn_quat *Q = calloc((size_t)n, sizeof *Q);
  for (int j = 0; j < n; j++)
    Q[j] = tn_q_exp(tn_v3(tn_test_rng_uniform(rng, -3, 3),
                          tn_test_rng_uniform(rng, -3, 3),
                          tn_test_rng_uniform(rng, -3, 3)));
  for (int j = 0; j < n; j++) {
    int p = c->skel->joints[j].parent;
    if (p >= 0)
      o->skel->joints[j].offset =
          tn_q_rotate(tn_q_conj(Q[p]), c->skel->joints[j].offset);
  }
  for (int f = 0; f < c->n_frames; f++) {
    const tn_quat *r = tn_clip_rot(c, f);
    tn_quat *ro = tn_clip_rot(o, f);
    tn_vec3 *po = tn_clip_pos(o, f);
    for (int j = 0; j < n; j++) {
      int p = c->skel->joints[j].parent;
      tn_quat qp = p >= 0 ? Q[p] : tn_q_identity();
      ro[j] = c->skel->joints[j].end_site
                  ? tn_q_identity()
                  : tn_q_mul(tn_q_conj(qp), tn_q_mul(r[j], Q[j]));
      if (p >= 0)
        po[j] = o->skel->joints[j].offset;
    }
  }
  free(Q);
  return o;
}

/* Elbows bending forward one way (as elbows do), arms moving. */
static void m_arms(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)root;
  (void)u;
  double w = 2 * TN_PI * 0.5;
  loc[S_LUA] = tn_q_mul(qz(-0.9 * (0.5 + 0.5 * sin(w * t))), qy(-0.3 * cos(w * t)));
  loc[S_RUA] = tn_q_mul(qz(0.7 * (0.5 + 0.5 * cos(w * t))), qy(0.4 * sin(w * t)));
  loc[S_LFA] = qy(-(0.2 + 0.9 * (0.5 + 0.5 * sin(1.3 * w * t))));
  loc[S_RFA] = qy(0.1 + 1.1 * (0.5 + 0.5 * cos(0.8 * w * t)));
}

static void test_tangled_zero_pose(void **state) {
  (void)state;
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 99);
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 300, 0.01, m_arms, NULL);
  tn_clip *sc = scramble(c, &rng);
  rig_fix r;
  make_rig(&r, 0);
  tn_retarget_report rep;
  tn_traj *t0 = run(c, &r.rig, NULL, NULL);
  tn_traj *t1 = run(sc, &r.rig, NULL, &rep);
  assert_int_equal(rep.rest_auto_frame, 1);
  assert_true(rep.rest_frame >= 0 && rep.rest_frame < 300);
  double worst = 0;
  for (int f = 0; f < t0->n_frames; f++) {
    worst = fmax(worst, fabs(col(t0, f, "l_elbow") - col(t1, f, "l_elbow")));
    worst = fmax(worst, fabs(col(t0, f, "r_elbow") - col(t1, f, "r_elbow")));
    /* the forward bend: the rig elbows turn about +Y, so left negative */
    assert_true(col(t1, f, "l_elbow") < -0.19 && col(t1, f, "r_elbow") > 0.09);
  }
  if (worst > 1e-6)
    fprintf(stderr, "elbow difference %g rad\n", worst);
  assert_true(worst < 1e-6);
  tn_retarget_report_free(&rep);
  tn_traj_free(t0);
  tn_traj_free(t1);
  tn_clip_free(sc);
  tn_clip_free(c);
}

/* ---- the limiter ---------------------------------------------------------------- */

static void check_limits(const double *x, int n, int stride, double h,
                         const tn_retarget_joint *j) {
  for (int i = 0; i < n; i++) {
    double v = x[(long)i * stride];
    assert_true(v >= j->min && v <= j->max);
    if (i >= 1 && j->vel_max > 0)
      assert_true(fabs(v - x[(long)(i - 1) * stride]) / h <= j->vel_max);
    if (i >= 2 && j->acc_max > 0)
      assert_true(fabs(v - 2 * x[(long)(i - 1) * stride] +
                       x[(long)(i - 2) * stride]) /
                      (h * h) <=
                  j->acc_max);
  }
}

static void test_limit_step(void **state) {
  (void)state;
  tn_retarget_joint j = rj("j", -1, tn_v3(0, 0, 0), 1, tn_v3(0, 1, 0));
  j.min = -1;
  j.max = 1;
  j.vel_max = 2;
  j.acc_max = 10;
  enum { N = 300 };
  double x[N];
  for (int i = 0; i < N; i++)
    x[i] = i < 100 ? -0.5 : 0.8; /* a jump of 1.3 rad at t = 1 s */
  tn_retarget_joint_report rep = {0};
  double h = 0.01;
  assert_int_equal(tn_retarget_limit(x, N, 1, h, &j, &rep), 0);
  check_limits(x, N, 1, h, &j);
  /* It settles on both levels, and the move is centred on the jump (the
   * backward pass removes the forward pass's lag). */
  assert_true(fabs(x[0] + 0.5) < 1e-12);
  assert_true(fabs(x[N - 1] - 0.8) < 1e-12);
  assert_true(fabs(x[100] - 0.15) < 0.05);
  assert_int_equal(rep.frames_vel_limited, 1);
  assert_int_equal(rep.frames_acc_limited, 2);
  assert_int_equal(rep.frames_clamped, 0);
  assert_true(rep.max_correction > 0.5);
  /* A 1.3 rad move at 2 rad/s and 10 rad/s^2 needs at least
   * 1.3/2 + 2/10 = 0.85 s. */
  int first = -1, last = -1;
  for (int i = 0; i < N; i++) {
    if (first < 0 && x[i] > -0.5 + 1e-9)
      first = i;
    if (x[i] < 0.8 - 1e-9)
      last = i;
  }
  assert_true((last - first) * h > 0.84);
  /* The mean of a lagging and a leading move: symmetric about the jump, and
   * at most twice as long as the fastest move (0.85 s). */
  assert_true((last - first) * h < 2 * 0.85 + 0.05);
  assert_true(abs((first + last) / 2 - 100) <= 1);
}

/* The report window: a signal clamped in its first second and its last
 * half second (1.5 above max), played only from 1 s to 2 s: the counters
 * see the played part only. By hand, on the clamped input c: none of
 * frames 100..200 is clamped; the steps into frames 100 (1 -> -0.5) and
 * 150 (-0.5 -> 0.8) are too fast; second differences at frames 100, 149
 * and 150 too large (frame 99's is outside the window). The signal itself
 * is limited everywhere, the same either way. */
static void test_limit_report_window(void **state) {
  (void)state;
  tn_retarget_joint j = rj("j", -1, tn_v3(0, 0, 0), 1, tn_v3(0, 1, 0));
  j.min = -1;
  j.max = 1;
  j.vel_max = 2;
  j.acc_max = 10;
  enum { N = 301 };
  double x[N], y[N];
  for (int i = 0; i < N; i++) {
    x[i] = i < 100 || i > 250 ? 1.5 : i < 150 ? -0.5 : 0.8;
    y[i] = x[i];
  }
  tn_retarget_opts o;
  tn_retarget_opts_init(&o);
  o.report_from_s = 1.0;
  o.report_to_s = 2.0;
  int i0, i1;
  tn_retarget_report_range(&o, N, 0.01, &i0, &i1);
  assert_int_equal(i0, 100);
  assert_int_equal(i1, 201);
  tn_retarget_joint_report all = {0}, win = {0};
  assert_int_equal(tn_retarget_limit(x, N, 1, 0.01, &j, &all), 0);
  assert_int_equal(tn_retarget_limit_range(y, N, 1, 0.01, &j, &win, i0, i1), 0);
  assert_int_equal(all.frames_clamped, 100 + 50);
  assert_int_equal(win.frames_clamped, 0);
  assert_int_equal(win.frames_vel_limited, 2);
  assert_int_equal(win.frames_acc_limited, 3);
  /* the whole signal is limited the same way either way */
  for (int i = 0; i < N; i++)
    assert_true(x[i] == y[i]);
  check_limits(y, N, 1, 0.01, &j);
}

static void test_limit_feasible_unchanged(void **state) {
  (void)state;
  tn_retarget_joint j = rj("j", -1, tn_v3(0, 0, 0), 1, tn_v3(0, 1, 0));
  j.min = -2;
  j.max = 2;
  j.vel_max = 3;
  j.acc_max = 20;
  enum { N = 500 };
  double x[N], y[N];
  for (int i = 0; i < N; i++) /* starts and ends at rest, within limits */
    x[i] = y[i] = 0.5 * (1 - cos(2 * TN_PI * i / (N - 1.0)));
  tn_retarget_joint_report rep = {0};
  assert_int_equal(tn_retarget_limit(y, N, 1, 0.01, &j, &rep), 0);
  for (int i = 0; i < N; i++)
    assert_true(fabs(x[i] - y[i]) < 1e-12);
  assert_int_equal(rep.frames_vel_limited + rep.frames_acc_limited, 0);
  assert_true(fabs(rep.max - 1.0) < 1e-4 && rep.max <= 1.0);
}

/* Property: random signals (noise, steps, out-of-range excursions) through
 * random limits never leave the position limits or exceed the velocity and
 * acceleration limits, checked on the finite differences with no tolerance. */
static void test_limit_property(void **state) {
  (void)state;
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 12345);
  enum { N = 400 };
  double x[N * 2];
  for (int trial = 0; trial < 300; trial++) {
    tn_retarget_joint j = rj("j", -1, tn_v3(0, 0, 0), 1, tn_v3(0, 1, 0));
    j.min = tn_test_rng_uniform(&rng, -3, 0);
    j.max = j.min + tn_test_rng_uniform(&rng, 0, 4);
    j.vel_max = trial % 7 == 0 ? 0 : tn_test_rng_uniform(&rng, 0.1, 10);
    j.acc_max = trial % 5 == 0 ? 0 : tn_test_rng_uniform(&rng, 0.5, 200);
    double h = tn_test_rng_uniform(&rng, 0.002, 0.05);
    double level = 0;
    for (int i = 0; i < N; i++) {
      if (tn_test_rng_uniform(&rng, 0, 1) < 0.05)
        level = tn_test_rng_uniform(&rng, -6, 6);
      x[2 * i] = level + tn_test_rng_uniform(&rng, -0.5, 0.5) * (trial % 3);
      x[2 * i + 1] = 12345.0; /* the other column is not touched */
    }
    assert_int_equal(tn_retarget_limit(x, N, 2, h, &j, NULL), 0);
    check_limits(x, N, 2, h, &j);
    for (int i = 0; i < N; i++)
      assert_true(x[2 * i + 1] == 12345.0);
  }
}

/* Property through the whole retargeter: random motions on a limited rig. */
static void m_random(double t, tn_quat *loc, tn_vec3 *root, void *u) {
  (void)root;
  (void)t;
  tn_test_rng *rng = u;
  for (int j = 0; j < S_N; j++) {
    tn_vec3 r = tn_v3(tn_test_rng_uniform(rng, -1.5, 1.5),
                      tn_test_rng_uniform(rng, -1.5, 1.5),
                      tn_test_rng_uniform(rng, -1.5, 1.5));
    loc[j] = tn_q_exp(r);
  }
}

static void test_retarget_property(void **state) {
  (void)state;
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 777);
  for (int trial = 0; trial < 20; trial++) {
    src_desc d = {tn_test_rng_uniform(&rng, 0, 50 * DEG),
                  (variant)(trial % 3), 0};
    tn_clip *c = make_source(&d, 150, 1.0 / 120, m_random, &rng);
    rig_fix r;
    make_rig(&r, trial % 2);
    for (int k = 0; k < R_N; k++) {
      if (r.j[k].type != TN_RT_REVOLUTE)
        continue;
      r.j[k].min = tn_test_rng_uniform(&rng, -2, -0.1);
      r.j[k].max = tn_test_rng_uniform(&rng, 0.1, 2);
      r.j[k].vel_max = tn_test_rng_uniform(&rng, 0.5, 8);
      r.j[k].acc_max = tn_test_rng_uniform(&rng, 2, 80);
    }
    r.rig.rate_hz = trial % 2 ? 50 : 60;
    tn_retarget_report rep;
    tn_traj *t = run(c, &r.rig, NULL, &rep);
    for (int k = 0, cidx = 0; k < R_N; k++) {
      if (r.j[k].type != TN_RT_REVOLUTE)
        continue;
      check_limits(t->pos + cidx, t->n_frames, t->n_joints, t->period_s,
                   &r.j[k]);
      assert_true(rep.joints[k].min >= r.j[k].min);
      assert_true(rep.joints[k].max <= r.j[k].max);
      cidx++;
    }
    tn_retarget_report_free(&rep);
    tn_traj_free(t);
    tn_clip_free(c);
  }
}

/* Every allocation failure is reported as TN_ENOMEM with nothing leaked
 * (ASan checks the leaks) and no output; then it succeeds. */
static void test_alloc_failures(void **state) {
  (void)state;
  src_desc d = {0, V_Y_UP, 0};
  tn_clip *c = make_source(&d, 40, 0.01, m_busy, NULL);
  rig_fix r;
  make_rig(&r, 1);
  tn_retarget_source_map m;
  source_map(&m);
  int ok = 0;
  for (long k = 0; k < 200 && !ok; k++) {
    tn_traj *t = NULL;
    tn_clip *p = NULL;
    tn_retarget_report rep;
    tn_alloc_fail_after(k);
    int err = tn_retarget_run(c, &m, &r.rig, NULL, &t, &rep);
    if (err == 0)
      err = tn_retarget_puppet(&r.rig, t, &p);
    tn_alloc_fail_after(-1);
    if (err == 0) {
      ok = 1;
      assert_non_null(p);
    } else {
      assert_int_equal(err, TN_ENOMEM);
      assert_null(p);
    }
    tn_retarget_report_free(&rep);
    tn_clip_free(p);
    tn_traj_free(t);
  }
  assert_true(ok);
  tn_clip_free(c);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_bones),
      cmocka_unit_test(test_elbow_sine),
      cmocka_unit_test(test_orthogonal_gives_zero_twist),
      cmocka_unit_test(test_tpose_apose_same),
      cmocka_unit_test(test_up_axis_variants),
      cmocka_unit_test(test_euler_chain),
      cmocka_unit_test(test_trunk_geometry_is_not_posture),
      cmocka_unit_test(test_many_to_one_gain_offset),
      cmocka_unit_test(test_rig_rest_alignment),
      cmocka_unit_test(test_rest_frame),
      cmocka_unit_test(test_resample_rate),
      cmocka_unit_test(test_puppet),
      cmocka_unit_test(test_rig_check),
      cmocka_unit_test(test_missing_bones),
      cmocka_unit_test(test_limit_step),
      cmocka_unit_test(test_limit_report_window),
      cmocka_unit_test(test_limit_feasible_unchanged),
      cmocka_unit_test(test_limit_property),
      cmocka_unit_test(test_retarget_property),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_tangled_zero_pose),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
