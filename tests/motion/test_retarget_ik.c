/* IK retargeting: a synthetic walk whose planted feet drift by 2 cm during
 * each stance is retargeted onto a small two-legged rig; with contacts the
 * puppet's feet stay within 1 mm of where they landed, without them they
 * drift like the performer's (scaled), and the legs reach the scaled
 * targets. */
#include "testutil.h"

#include "core/err.h"
#include "motion/clip.h"
#include "motion/retarget_ik.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define FPS 100.0
#define SECONDS 3.0
#define LEG 0.45  /* performer thigh = shin */
#define HIP_Y 0.85
#define SPEED 0.6 /* m/s forward (+Z) */
#define CYCLE 1.0
#define STANCE 0.6
#define DRIFT 0.02 /* metres the planted foot slides per stance */

enum { S_HIPS, S_SPINE, S_CHEST, S_LTHIGH, S_LSHIN, S_LFOOT, S_RTHIGH, S_RSHIN, S_RFOOT, S_N };

/* Where the performer's ankle is at time t (side 0 left, 1 right), and
 * whether it is planted. Each stance starts where the last swing ended. */
static tn_vec3 ankle_at(int side, double t, int *planted) {
  double ph = t / CYCLE + (side ? 0.5 : 0.0);
  double k = floor(ph), u = (ph - k) * CYCLE; /* time into this cycle */
  double x = side ? -0.1 : 0.1;
  /* Stance k: the foot lands 0.18 m ahead of the hips at z_k and slides
   * DRIFT over the stance while the hips pass over it. */
  double z_k = SPEED * CYCLE * k - (side ? 0.5 * SPEED * CYCLE : 0) + 0.18;
  if (u < STANCE) {
    *planted = 1;
    return tn_v3(x, 0.0, z_k + DRIFT * u / STANCE);
  }
  *planted = 0;
  double s = (u - STANCE) / (CYCLE - STANCE); /* 0..1 through the swing */
  double z_next = z_k + SPEED * CYCLE;
  double z0 = z_k + DRIFT;
  double e = 0.5 - 0.5 * cos(M_PI * s);
  return tn_v3(x, 0.08 * sin(M_PI * s), z0 + (z_next - z0) * e);
}

/* Two-link leg in the sagittal plane (rotations about X), knee bending
 * backward (b >= 0), as in tn_q_axis_angle(X, a). */
static void leg_angles(tn_vec3 hip, tn_vec3 ankle, double *a, double *b) {
  double dy = ankle.y - hip.y, dz = ankle.z - hip.z;
  double D2 = dy * dy + dz * dz;
  double cb = (D2 - 2 * LEG * LEG) / (2 * LEG * LEG);
  *b = acos(cb > 1 ? 1 : cb < -1 ? -1 : cb);
  double phi = atan2(-dz, -dy);
  *a = phi - *b / 2;
}

static tn_clip *make_walk(tn_retarget_source_map *map) {
  tn_skeleton *s;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "Hips", -1, tn_v3(0, 0, 0)), S_HIPS);
  assert_int_equal(tn_skeleton_add(s, "Spine", S_HIPS, tn_v3(0, 0.1, 0)), S_SPINE);
  assert_int_equal(tn_skeleton_add(s, "Chest", S_SPINE, tn_v3(0, 0.25, 0)), S_CHEST);
  assert_int_equal(tn_skeleton_add(s, "LeftUpLeg", S_HIPS, tn_v3(0.1, 0, 0)), S_LTHIGH);
  assert_int_equal(tn_skeleton_add(s, "LeftLeg", S_LTHIGH, tn_v3(0, -LEG, 0)), S_LSHIN);
  assert_int_equal(tn_skeleton_add(s, "LeftFoot", S_LSHIN, tn_v3(0, -LEG, 0)), S_LFOOT);
  assert_int_equal(tn_skeleton_add(s, "RightUpLeg", S_HIPS, tn_v3(-0.1, 0, 0)), S_RTHIGH);
  assert_int_equal(tn_skeleton_add(s, "RightLeg", S_RTHIGH, tn_v3(0, -LEG, 0)), S_RSHIN);
  assert_int_equal(tn_skeleton_add(s, "RightFoot", S_RSHIN, tn_v3(0, -LEG, 0)), S_RFOOT);
  for (int j = 0; j < S_N; j++) {
    tn_joint *J = &s->joints[j];
    int k = 0;
    if (j == S_HIPS) {
      J->channels[k++] = TN_CH_XPOS;
      J->channels[k++] = TN_CH_YPOS;
      J->channels[k++] = TN_CH_ZPOS;
    }
    J->channels[k++] = TN_CH_ZROT;
    J->channels[k++] = TN_CH_XROT;
    J->channels[k++] = TN_CH_YROT;
    J->n_channels = k;
  }
  assert_int_equal(tn_skeleton_finish(s), 0);
  s->unit_m = 1.0;
  tn_clip *c;
  int nf = (int)(SECONDS * FPS) + 1;
  assert_int_equal(tn_clip_new(&c, s, nf, 1.0 / FPS), 0);
  for (int f = 0; f < nf; f++) {
    double t = f / FPS;
    tn_quat *r = tn_clip_rot(c, f);
    tn_vec3 *p = tn_clip_pos(c, f);
    tn_vec3 hips = tn_v3(0, HIP_Y, SPEED * t);
    p[S_HIPS] = hips;
    for (int side = 0; side < 2; side++) {
      int planted;
      tn_vec3 an = ankle_at(side, t, &planted);
      tn_vec3 hip = tn_v3_add(hips, tn_v3(side ? -0.1 : 0.1, 0, 0));
      double a, b;
      leg_angles(hip, an, &a, &b);
      r[side ? S_RTHIGH : S_LTHIGH] = tn_q_axis_angle(tn_v3(1, 0, 0), a);
      r[side ? S_RSHIN : S_LSHIN] = tn_q_axis_angle(tn_v3(1, 0, 0), b);
    }
  }
  tn_retarget_source_map_init(map);
  map->name = "walk";
  map->joint[TN_BONE_HIPS] = S_HIPS;
  map->joint[TN_BONE_SPINE] = S_SPINE;
  map->joint[TN_BONE_CHEST] = S_CHEST;
  map->joint[TN_BONE_L_THIGH] = S_LTHIGH;
  map->joint[TN_BONE_L_SHIN] = S_LSHIN;
  map->joint[TN_BONE_L_FOOT] = S_LFOOT;
  map->joint[TN_BONE_R_THIGH] = S_RTHIGH;
  map->joint[TN_BONE_R_SHIN] = S_RSHIN;
  map->joint[TN_BONE_R_FOOT] = S_RFOOT;
  return c;
}

/* The puppet: pelvis, and per leg hip pitch (X), hip roll (Z), knee (X),
 * thigh and shin 0.2 m. */
static tn_retarget_joint rj[7];
static tn_retarget_map rm[6];
static tn_retarget_rig rig;

static void make_rig(void) {
  static const char *names[7] = {"pelvis", "l_hip_pitch", "l_hip_roll", "l_knee",
                                 "r_hip_pitch", "r_hip_roll", "r_knee"};
  const double big = 170 * TN_DEG;
  memset(rj, 0, sizeof rj);
  rj[0] = (tn_retarget_joint){names[0], -1, {0, 0, 0}, TN_RT_FIXED, {0, 0, 0}, 0, 0, 0, 0, 0};
  for (int side = 0; side < 2; side++) {
    int b = 1 + 3 * side;
    double x = side ? -0.06 : 0.06;
    rj[b] = (tn_retarget_joint){names[b], 0, {x, 0, 0}, TN_RT_REVOLUTE, {1, 0, 0},
                                -big, big, 40, 4000, 0};
    rj[b + 1] = (tn_retarget_joint){names[b + 1], b, {0, 0, 0}, TN_RT_REVOLUTE, {0, 0, 1},
                                    -big, big, 40, 4000, 0};
    rj[b + 2] = (tn_retarget_joint){names[b + 2], b + 1, {0, -0.2, 0}, TN_RT_REVOLUTE,
                                    {1, 0, 0}, 0, big, 40, 4000, 0};
    int thigh = side ? TN_BONE_R_THIGH : TN_BONE_L_THIGH;
    int shin = side ? TN_BONE_R_SHIN : TN_BONE_L_SHIN;
    rm[3 * side] = (tn_retarget_map){b, 1, {thigh}, {1}, TN_BONE_HIPS, TN_RT_EULER,
                                     TN_EULER_XZY, 0, 1, 0};
    rm[3 * side + 1] = (tn_retarget_map){b + 1, 1, {thigh}, {1}, TN_BONE_HIPS, TN_RT_EULER,
                                         TN_EULER_XZY, 1, 1, 0};
    rm[3 * side + 2] = (tn_retarget_map){b + 2, 1, {shin}, {1}, TN_BONE_NONE, TN_RT_TWIST,
                                         TN_EULER_XYZ, 0, 1, 0};
  }
  rig = (tn_retarget_rig){7, rj, 6, rm, FPS};
}

static tn_retarget_ik_group leg_group(int side, int contacts) {
  tn_retarget_ik_group g;
  memset(&g, 0, sizeof g);
  g.n_chain = 3;
  g.chain[0] = 1 + 3 * side;
  g.chain[1] = 2 + 3 * side;
  g.chain[2] = 3 + 3 * side;
  g.effector = tn_v3(0, -0.2, 0);
  g.target_bone = side ? TN_BONE_R_FOOT : TN_BONE_L_FOOT;
  g.base_bone = side ? TN_BONE_R_THIGH : TN_BONE_L_THIGH;
  g.scale_auto = 1;
  g.weight = 1;
  g.contacts = contacts;
  return g;
}

/* The puppet's ankle in its virtual world at frame f. */
static tn_vec3 rig_ankle_world(const tn_clip *src, const tn_retarget_source_map *map,
                               const tn_traj *t, int f, int side, double root_scale) {
  tn_quat R[7];
  tn_vec3 P[7];
  for (int j = 0; j < 7; j++) {
    const tn_retarget_joint *J = &rj[j];
    tn_quat rp = J->parent >= 0 ? R[J->parent] : tn_q_identity();
    tn_vec3 pp = J->parent >= 0 ? P[J->parent] : tn_v3(0, 0, 0);
    P[j] = tn_v3_add(pp, tn_q_rotate(rp, J->offset));
    double q = 0;
    if (J->type == TN_RT_REVOLUTE)
      q = tn_traj_get(t, f, tn_traj_find(t, J->name));
    R[j] = J->type == TN_RT_REVOLUTE ? tn_q_mul(rp, tn_q_axis_angle(J->axis, q)) : rp;
  }
  int knee = 3 + 3 * side;
  tn_vec3 ankle = tn_v3_add(P[knee], tn_q_rotate(R[knee], tn_v3(0, -0.2, 0)));
  tn_quat hr;
  tn_vec3 hp;
  assert_int_equal(tn_retarget_ik_root(src, map, root_scale, f * t->period_s, &hr, &hp), 0);
  return tn_v3_add(tn_q_rotate(hr, ankle), hp);
}

/* Largest movement of the puppet's ankle within the interior of each
 * stance (2 frames in from each end, so detection edges do not count). */
static double max_stance_slide(const tn_clip *src, const tn_retarget_source_map *map,
                               const tn_traj *t, double root_scale, int *stances) {
  double worst = 0;
  *stances = 0;
  for (int side = 0; side < 2; side++) {
    int f = 0;
    while (f < t->n_frames) {
      int planted;
      ankle_at(side, f / FPS, &planted);
      if (!planted) {
        f++;
        continue;
      }
      int e = f;
      while (e < t->n_frames && (ankle_at(side, e / FPS, &planted), planted))
        e++;
      if (e - f > 10) {
        (*stances)++;
        tn_vec3 a0 = rig_ankle_world(src, map, t, f + 2, side, root_scale);
        for (int k = f + 3; k < e - 2; k++) {
          double d = tn_v3_len(tn_v3_sub(rig_ankle_world(src, map, t, k, side, root_scale), a0));
          if (d > worst)
            worst = d;
        }
      }
      f = e;
    }
  }
  return worst;
}

static void test_planted_feet_are_held(void **state) {
  (void)state;
  tn_retarget_source_map map;
  tn_clip *src = make_walk(&map);
  make_rig();
  tn_retarget_ik_group g[2] = {leg_group(0, 1), leg_group(1, 1)};
  tn_retarget_opts o;
  tn_retarget_opts_init(&o);
  tn_retarget_ik_opts io;
  tn_retarget_ik_opts_init(&io);
  tn_traj *t = NULL;
  tn_retarget_report rep;
  memset(&rep, 0, sizeof rep);
  tn_retarget_ik_report irep;
  int rc = tn_retarget_run_ik(src, &map, &rig, &o, g, 2, &io, &t, &rep, &irep);
  assert_int_equal(rc, 0);
  /* Scale: puppet leg 0.4 m over performer leg 0.9 m. */
  assert_true(fabs(irep.groups[0].scale - 0.4 / 0.9) < 1e-9);
  assert_true(fabs(irep.root_scale - 0.4 / 0.9) < 1e-9);
  /* 3 s at one stance per second per foot: 2-3 stances each. */
  assert_true(irep.groups[0].contacts >= 2 && irep.groups[1].contacts >= 2);
  int stances;
  double slide = max_stance_slide(src, &map, t, irep.root_scale, &stances);
  fprintf(stderr, "contacts: %d+%d held, worst slide %.3f mm over %d stances\n",
          irep.groups[0].contacts, irep.groups[1].contacts, slide * 1e3, stances);
  assert_true(stances >= 4);
  assert_true(slide <= 1e-3);
  /* No pop where a hold starts or ends: the puppet's ankle has no larger
   * second difference than the performer's ankle scaled to the puppet (its
   * largest is the landing, where the swing's 0.63 m/s downward speed stops
   * at once). Releasing a 9 mm hold in one frame would add about 9 mm. */
  double worst_dd = 0, src_dd = 0;
  for (int side = 0; side < 2; side++)
    for (int f = 1; f + 1 < t->n_frames; f++) {
      tn_vec3 a = rig_ankle_world(src, &map, t, f - 1, side, irep.root_scale);
      tn_vec3 b = rig_ankle_world(src, &map, t, f, side, irep.root_scale);
      tn_vec3 c = rig_ankle_world(src, &map, t, f + 1, side, irep.root_scale);
      double dd = tn_v3_len(tn_v3_add(tn_v3_sub(a, tn_v3_scale(b, 2)), c));
      if (dd > worst_dd)
        worst_dd = dd;
      int pl;
      tn_vec3 sa = ankle_at(side, (f - 1) / FPS, &pl), sb = ankle_at(side, f / FPS, &pl),
              sc = ankle_at(side, (f + 1) / FPS, &pl);
      double sdd = irep.root_scale *
                   tn_v3_len(tn_v3_add(tn_v3_sub(sa, tn_v3_scale(sb, 2)), sc));
      if (sdd > src_dd)
        src_dd = sdd;
    }
  fprintf(stderr, "worst ankle second difference %.3f mm per frame^2 (performer, "
                  "scaled: %.3f)\n", worst_dd * 1e3, src_dd * 1e3);
  assert_true(worst_dd <= 1.05 * src_dd + 2e-4);
  /* The limits still hold after IK (the limiter ran last). */
  for (int f = 1; f < t->n_frames; f++)
    for (int j = 0; j < t->n_joints; j++) {
      int rjn = j == 0 ? 1 : j == 1 ? 2 : j == 2 ? 3 : j + 1; /* revolute order */
      double v = fabs(tn_traj_get(t, f, j) - tn_traj_get(t, f - 1, j)) * FPS;
      assert_true(v <= rj[rjn].vel_max * (1 + 1e-6));
      assert_true(tn_traj_get(t, f, j) >= rj[rjn].min - 1e-12);
    }
  tn_traj_free(t);
  tn_retarget_report_free(&rep);

  /* Without contacts the puppet's foot slides like the performer's, scaled:
   * about 0.44 * 2 cm. The test above would have failed. */
  tn_retarget_ik_group g2[2] = {leg_group(0, 0), leg_group(1, 0)};
  memset(&rep, 0, sizeof rep);
  assert_int_equal(tn_retarget_run_ik(src, &map, &rig, &o, g2, 2, &io, &t, &rep, &irep), 0);
  double slide2 = max_stance_slide(src, &map, t, 0.4 / 0.9, &stances);
  fprintf(stderr, "without contacts: worst slide %.3f mm\n", slide2 * 1e3);
  assert_true(slide2 > 5e-3);
  /* And the legs follow the scaled targets: the IK residual is tiny. */
  assert_true(irep.groups[0].max_err_m < 1e-4);
  assert_int_equal(irep.groups[0].frames, t->n_frames);
  tn_traj_free(t);
  tn_retarget_report_free(&rep);
  tn_clip_free(src);
}

static void test_bad_groups(void **state) {
  (void)state;
  tn_retarget_source_map map;
  tn_clip *src = make_walk(&map);
  make_rig();
  tn_retarget_opts o;
  tn_retarget_opts_init(&o);
  tn_traj *t = NULL;
  tn_retarget_ik_group g = leg_group(0, 1);
  g.chain[1] = 5; /* not the child of chain[0] */
  assert_int_equal(tn_retarget_run_ik(src, &map, &rig, &o, &g, 1, NULL, &t, NULL, NULL),
                   TN_EINVAL);
  assert_null(t);
  g = leg_group(0, 1);
  g.target_bone = TN_BONE_L_HAND; /* the source has no hands */
  assert_int_equal(tn_retarget_run_ik(src, &map, &rig, &o, &g, 1, NULL, &t, NULL, NULL),
                   TN_EINVAL);
  g = leg_group(0, 1);
  g.base_bone = TN_BONE_R_THIGH; /* not above the left foot */
  assert_int_equal(tn_retarget_run_ik(src, &map, &rig, &o, &g, 1, NULL, &t, NULL, NULL),
                   TN_EINVAL);
  tn_clip_free(src);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_planted_feet_are_held),
      cmocka_unit_test(test_bad_groups),
  };
  return cmocka_run_group_tests_name("retarget_ik", tests, NULL, NULL);
}
