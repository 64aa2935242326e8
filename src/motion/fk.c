/* Forward kinematics: local joint rotations and translations to world space,
 * one pass over the joints in storage order (parents come before children,
 * which the skeleton guarantees). No allocation and no state, so it may run
 * on the streaming thread. It does not interpolate between frames (that is
 * tn_clip_sample's job) and does not convert units. */
#include "motion/fk.h"

#include "core/err.h"

#include <stddef.h>

void tn_fk_pose(const tn_skeleton *s, const tn_quat *rot, const tn_vec3 *pos,
                tn_quat *world_rot, tn_vec3 *world_pos) {
  /* Children need their parent's world rotation even when the caller does not
   * want rotations; 32 KiB of stack is cheaper than an allocation here. */
  tn_quat scratch[TN_SKEL_MAX_JOINTS];
  tn_quat *wr = world_rot ? world_rot : scratch;
  int n = s->n_joints;
  /* tn_skeleton_add refuses joints beyond the maximum, so this only guards
   * the scratch array against a skeleton built by hand. */
  if (!world_rot && n > TN_SKEL_MAX_JOINTS)
    n = TN_SKEL_MAX_JOINTS;
  const tn_joint *jt = s->joints;
  for (int j = 0; j < n; j++) {
    int p = jt[j].parent;
    if (p < 0) {
      wr[j] = rot[j];
      world_pos[j] = pos[j];
    } else {
      wr[j] = tn_q_mul(wr[p], rot[j]);
      world_pos[j] = tn_v3_add(world_pos[p], tn_q_rotate(wr[p], pos[j]));
    }
  }
}

int tn_fk_frames(const tn_clip *c, int f0, int f1, tn_quat *world_rot,
                 tn_vec3 *world_pos) {
  if (!c || !world_pos || f0 < 0 || f1 < f0 || f1 > c->n_frames)
    return TN_ERANGE;
  size_t nj = (size_t)c->skel->n_joints;
  for (int f = f0; f < f1; f++) {
    size_t o = (size_t)(f - f0) * nj;
    tn_fk_pose(c->skel, tn_clip_rot(c, f), tn_clip_pos(c, f),
               world_rot ? world_rot + o : NULL, world_pos + o);
  }
  return 0;
}
