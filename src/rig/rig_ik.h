/* A rig's IK groups as the IK solvers take them (motion/ik.h): the chain of
 * rig joints from the group's first joint to its tip, in the frame of the
 * first joint's parent (the chain's base), with the rig's limits. Fixed
 * joints in a chain become joints whose range is a single angle. */
#ifndef TN_RIG_RIG_IK_H
#define TN_RIG_RIG_IK_H

#include "motion/ik.h"
#include "motion/retarget_ik.h"
#include "rig/rig.h"

/* The IK group whose name matches: its target bone ("l_hand") or the name of
 * its tip joint. Returns the group index or TN_ENOENT. */
int tn_rig_ik_find(const tn_rig *r, const char *name);
/* A short name for group g: its target bone's name. Static string. */
const char *tn_rig_ik_name(const tn_rig *r, int g);

/* Fill joints[0..n_chain) (caller's array, at least TN_RIG_MAX_IK_CHAIN) and
 * *chain (borrowing joints) for group g. Returns the joint count or
 * TN_EINVAL. */
int tn_rig_ik_chain(const tn_rig *r, int g, tn_ik_joint *joints,
                    tn_ik_chain *chain);

/* The rig's IK groups as tn_retarget_run_ik takes them (at most cap, and at
 * most TN_RT_IK_MAX_GROUPS). Contacts are on for groups whose target is a
 * foot or a toe. Returns the count or TN_ELIMIT. */
int tn_rig_ik_groups(const tn_rig *r, tn_retarget_ik_group *out, int cap);

#endif
