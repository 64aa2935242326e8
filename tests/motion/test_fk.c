/* Forward kinematics: hand-built skeletons and clips whose world positions
 * are worked out by hand, and random poses checked against a second method
 * (chaining 4x4 rigid transforms). */
#include "testutil.h"

#include "core/err.h"
#include "motion/clip.h"
#include "motion/fk.h"
#include "motion/skeleton.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static void assert_vec_near(tn_vec3 a, tn_vec3 b, double eps) {
  if (fabs(a.x - b.x) > eps || fabs(a.y - b.y) > eps || fabs(a.z - b.z) > eps) {
    fprintf(stderr, "got (%.12g %.12g %.12g) want (%.12g %.12g %.12g)\n", a.x,
            a.y, a.z, b.x, b.y, b.z);
    fail();
  }
}

static void set_channels(tn_skeleton *s, int j, int n, const int *ch) {
  s->joints[j].n_channels = n;
  for (int i = 0; i < n; i++)
    s->joints[j].channels[i] = (uint8_t)ch[i];
}

static const int ch6[6] = {TN_CH_XPOS, TN_CH_YPOS, TN_CH_ZPOS,
                           TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};
static const int ch3[3] = {TN_CH_ZROT, TN_CH_XROT, TN_CH_YROT};

/* root (6 channels) -> a (offset 1,0,0) -> b (offset 0,1,0) -> b_end
 * (offset 0,0,1), two frames. */
static tn_clip *chain_clip(void) {
  tn_skeleton *s = NULL;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "root", -1, tn_v3(0, 0, 0)), 0);
  assert_int_equal(tn_skeleton_add(s, "a", 0, tn_v3(1, 0, 0)), 1);
  assert_int_equal(tn_skeleton_add(s, "b", 1, tn_v3(0, 1, 0)), 2);
  assert_int_equal(tn_skeleton_add(s, "b_end", 2, tn_v3(0, 0, 1)), 3);
  set_channels(s, 0, 6, ch6);
  set_channels(s, 1, 3, ch3);
  set_channels(s, 2, 3, ch3);
  s->joints[3].end_site = 1;
  assert_int_equal(tn_skeleton_finish(s), 0);
  tn_clip *c = NULL;
  assert_int_equal(tn_clip_new(&c, s, 2, 1.0 / 30), 0);
  /* Frame 0: root Rz(90) at (1,2,3); a Rx(90); b Ry(90). Frame 1 stays the
   * zero pose from tn_clip_new (identity, translations = offsets). */
  tn_quat *r = tn_clip_rot(c, 0);
  tn_vec3 *p = tn_clip_pos(c, 0);
  r[0] = tn_q_axis_angle(tn_v3(0, 0, 1), TN_PI / 2);
  p[0] = tn_v3(1, 2, 3);
  r[1] = tn_q_axis_angle(tn_v3(1, 0, 0), TN_PI / 2);
  r[2] = tn_q_axis_angle(tn_v3(0, 1, 0), TN_PI / 2);
  return c;
}

static void test_chain_by_hand(void **state) {
  (void)state;
  tn_clip *c = chain_clip();
  tn_vec3 wp[8];
  tn_quat wr[8];
  assert_int_equal(tn_fk_frames(c, 0, 2, wr, wp), 0);
  /* Frame 0 by hand:
   *   root = (1,2,3)
   *   a    = root + Rz90 (1,0,0) = (1,2,3) + (0,1,0) = (1,3,3)
   *   b    = a + Rz90 Rx90 (0,1,0) = a + Rz90 (0,0,1) = (1,3,4)
   *   end  = b + Rz90 Rx90 Ry90 (0,0,1) = b + Rz90 Rx90 (1,0,0)
   *        = b + Rz90 (1,0,0) = b + (0,1,0) = (1,4,4) */
  assert_vec_near(wp[0], tn_v3(1, 2, 3), 1e-15);
  assert_vec_near(wp[1], tn_v3(1, 3, 3), 1e-15);
  assert_vec_near(wp[2], tn_v3(1, 3, 4), 1e-15);
  assert_vec_near(wp[3], tn_v3(1, 4, 4), 1e-15);
  /* World rotation of b, Rz90 Rx90 Ry90, maps X to -X (Ry90 X = -Z,
   * Rx90 -Z = Y, Rz90 Y = -X) and Z to Y (as used above). */
  assert_vec_near(tn_q_rotate(wr[2], tn_v3(1, 0, 0)), tn_v3(-1, 0, 0), 1e-15);
  assert_vec_near(tn_q_rotate(wr[2], tn_v3(0, 0, 1)), tn_v3(0, 1, 0), 1e-15);
  /* The End Site has identity local rotation: same world rotation as b. */
  assert_true(fabs(tn_q_dot(wr[3], wr[2]) - 1) < 1e-15);
  /* Frame 1, zero pose: offsets add up. */
  assert_vec_near(wp[4], tn_v3(0, 0, 0), 0);
  assert_vec_near(wp[5], tn_v3(1, 0, 0), 0);
  assert_vec_near(wp[6], tn_v3(1, 1, 0), 0);
  assert_vec_near(wp[7], tn_v3(1, 1, 1), 0);

  /* A sub-range writes from the start of the output; world_rot optional. */
  tn_vec3 one[4];
  assert_int_equal(tn_fk_frames(c, 1, 2, NULL, one), 0);
  assert_vec_near(one[3], tn_v3(1, 1, 1), 0);
  assert_int_equal(tn_fk_frames(c, 0, 1, NULL, one), 0);
  assert_vec_near(one[3], tn_v3(1, 4, 4), 1e-15);
  /* Bad ranges. */
  assert_int_equal(tn_fk_frames(c, -1, 1, NULL, one), TN_ERANGE);
  assert_int_equal(tn_fk_frames(c, 0, 3, NULL, one), TN_ERANGE);
  assert_int_equal(tn_fk_frames(c, 2, 1, NULL, one), TN_ERANGE);
  assert_int_equal(tn_fk_frames(c, 1, 1, NULL, one), 0); /* empty is fine */
  tn_clip_free(c);
}

static void test_pose_branches(void **state) {
  (void)state;
  /* A root with two arms: the left arm's rotation must not leak into the
   * right arm (siblings share only the parent's frame). */
  tn_skeleton *s = NULL;
  assert_int_equal(tn_skeleton_new(&s), 0);
  assert_int_equal(tn_skeleton_add(s, "hips", -1, tn_v3(0, 1, 0)), 0);
  assert_int_equal(tn_skeleton_add(s, "l_arm", 0, tn_v3(0.2, 0.5, 0)), 1);
  assert_int_equal(tn_skeleton_add(s, "l_hand", 1, tn_v3(0.3, 0, 0)), 2);
  assert_int_equal(tn_skeleton_add(s, "r_arm", 0, tn_v3(-0.2, 0.5, 0)), 3);
  assert_int_equal(tn_skeleton_add(s, "r_hand", 3, tn_v3(-0.3, 0, 0)), 4);
  tn_quat rot[5];
  tn_vec3 pos[5], wp[5];
  for (int j = 0; j < 5; j++) {
    rot[j] = tn_q_identity();
    pos[j] = s->joints[j].offset;
  }
  rot[0] = tn_q_axis_angle(tn_v3(0, 1, 0), TN_PI); /* hips turn around */
  rot[1] = tn_q_axis_angle(tn_v3(0, 0, 1), -TN_PI / 2); /* left arm down */
  tn_fk_pose(s, rot, pos, NULL, wp);
  /* Ry(180) maps (x,y,z) to (-x,y,-z). hips (0,1,0); l_arm (0,1,0) +
   * (-0.2,0.5,0) = (-0.2,1.5,0); l_hand: Ry180 Rz(-90) (0.3,0,0) =
   * Ry180 (0,-0.3,0) = (0,-0.3,0) -> (-0.2,1.2,0); r_arm (0.2,1.5,0);
   * r_hand: Ry180 (-0.3,0,0) = (0.3,0,0) -> (0.5,1.5,0). */
  assert_vec_near(wp[0], tn_v3(0, 1, 0), 1e-15);
  assert_vec_near(wp[1], tn_v3(-0.2, 1.5, 0), 1e-15);
  assert_vec_near(wp[2], tn_v3(-0.2, 1.2, 0), 1e-15);
  assert_vec_near(wp[3], tn_v3(0.2, 1.5, 0), 1e-15);
  assert_vec_near(wp[4], tn_v3(0.5, 1.5, 0), 1e-15);
  tn_skeleton_free(s);
}

static tn_quat rand_q(tn_test_rng *r) {
  return tn_q_normalize(tn_q(tn_test_rng_uniform(r, -1, 1),
                             tn_test_rng_uniform(r, -1, 1),
                             tn_test_rng_uniform(r, -1, 1),
                             tn_test_rng_uniform(r, -1, 1)));
}

static void test_random_tree_vs_matrices(void **state) {
  (void)state;
  enum { NJ = 40 };
  tn_test_rng r;
  tn_test_rng_seed(&r, 2024);
  tn_skeleton *s = NULL;
  assert_int_equal(tn_skeleton_new(&s), 0);
  int parent[NJ];
  for (int j = 0; j < NJ; j++) {
    char name[16];
    snprintf(name, sizeof name, "j%d", j);
    parent[j] = j == 0 ? -1 : (int)(tn_test_rng_u64(&r) % (uint64_t)j);
    tn_vec3 off = tn_v3(tn_test_rng_uniform(&r, -1, 1),
                        tn_test_rng_uniform(&r, -1, 1),
                        tn_test_rng_uniform(&r, -1, 1));
    assert_int_equal(tn_skeleton_add(s, name, parent[j], off), j);
  }
  tn_quat rot[NJ], wr[NJ];
  tn_vec3 pos[NJ], wp[NJ], wp2[NJ];
  tn_mat4 m[NJ];
  for (int trial = 0; trial < 50; trial++) {
    for (int j = 0; j < NJ; j++) {
      rot[j] = rand_q(&r);
      pos[j] = tn_v3_add(s->joints[j].offset,
                         tn_v3(tn_test_rng_uniform(&r, -0.1, 0.1), 0, 0));
    }
    tn_fk_pose(s, rot, pos, wr, wp);
    tn_fk_pose(s, rot, pos, NULL, wp2);
    for (int j = 0; j < NJ; j++) {
      tn_mat4 local = tn_m4_from_rt(rot[j], pos[j]);
      m[j] = parent[j] < 0 ? local : tn_m4_mul(&m[parent[j]], &local);
      tn_vec3 want = tn_m4_apply_point(&m[j], tn_v3(0, 0, 0));
      assert_vec_near(wp[j], want, 1e-12);
      assert_vec_near(wp2[j], wp[j], 0);
      /* world rotation applied to a vector agrees with the matrix */
      tn_vec3 v = tn_v3(0.3, -0.4, 0.5);
      tn_vec3 mv = tn_v3_sub(tn_m4_apply_point(&m[j], v), want);
      assert_vec_near(tn_q_rotate(wr[j], v), mv, 1e-12);
    }
  }
  tn_skeleton_free(s);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_chain_by_hand),
      cmocka_unit_test(test_pose_branches),
      cmocka_unit_test(test_random_tree_vs_matrices),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
