/* Conversion of a rig's IK groups into IK chains. The rig loader has already
 * checked that each chain is a parent-to-child sequence of rig joints. */
#include "rig/rig_ik.h"

#include "core/err.h"

#include <string.h>

int tn_rig_ik_find(const tn_rig *r, const char *name) {
  for (int g = 0; g < r->n_ik; g++) {
    const tn_rig_ik *k = &r->ik[g];
    const char *bone = tn_bone_name(k->target_bone);
    if (bone && strcmp(bone, name) == 0)
      return g;
    if (k->n_chain > 0 && strcmp(r->joints[k->chain[k->n_chain - 1]].name, name) == 0)
      return g;
  }
  return TN_ENOENT;
}

const char *tn_rig_ik_name(const tn_rig *r, int g) {
  const char *s = tn_bone_name(r->ik[g].target_bone);
  return s ? s : "?";
}

int tn_rig_ik_chain(const tn_rig *r, int g, tn_ik_joint *joints,
                    tn_ik_chain *chain) {
  if (g < 0 || g >= r->n_ik)
    return TN_EINVAL;
  const tn_rig_ik *k = &r->ik[g];
  if (k->n_chain < 1 || k->n_chain > TN_RIG_MAX_IK_CHAIN)
    return TN_EINVAL;
  for (int i = 0; i < k->n_chain; i++) {
    const tn_rig_joint *j = &r->joints[k->chain[i]];
    if (i > 0 && j->parent != k->chain[i - 1])
      return TN_EINVAL;
    tn_ik_joint *o = &joints[i];
    o->parent = i - 1;
    o->offset = j->offset;
    if (j->type == TN_RIG_REVOLUTE) {
      o->axis = j->axis;
      o->min = j->min_rad;
      o->max = j->max_rad;
    } else {
      o->axis = tn_v3(0, 0, 1);
      o->min = o->max = 0;
    }
  }
  chain->n_joints = k->n_chain;
  chain->joints = joints;
  return k->n_chain;
}

int tn_rig_ik_groups(const tn_rig *r, tn_retarget_ik_group *out, int cap) {
  if (r->n_ik > cap || r->n_ik > TN_RT_IK_MAX_GROUPS)
    return TN_ELIMIT;
  for (int g = 0; g < r->n_ik; g++) {
    const tn_rig_ik *k = &r->ik[g];
    tn_retarget_ik_group *o = &out[g];
    memset(o, 0, sizeof *o);
    if (k->n_chain < 1 || k->n_chain > TN_RT_IK_MAX_CHAIN)
      return TN_ELIMIT;
    o->n_chain = k->n_chain;
    memcpy(o->chain, k->chain, sizeof *k->chain * (size_t)k->n_chain);
    o->effector = k->effector;
    o->target_bone = k->target_bone;
    o->base_bone = k->base_bone;
    o->scale_auto = k->scale_auto;
    o->scale = k->scale;
    o->weight = k->weight;
    o->contacts = k->target_bone == TN_BONE_L_FOOT || k->target_bone == TN_BONE_R_FOOT ||
                  k->target_bone == TN_BONE_L_TOE || k->target_bone == TN_BONE_R_TOE;
  }
  return r->n_ik;
}
