/* Forward kinematics: world-space rotations and positions of every joint
 * (End Sites included), for a range of frames, into caller-provided arrays.
 * Positions are metres; multiply by 1/skel->unit_m for the file's units. */
#ifndef TN_MOTION_FK_H
#define TN_MOTION_FK_H

#include "motion/clip.h"

/* One pose: local rot/pos (n_joints each) to world rot/pos (either may be
 * NULL... world_pos must not be NULL; world_rot may be NULL). */
void tn_fk_pose(const tn_skeleton *s, const tn_quat *rot, const tn_vec3 *pos,
                tn_quat *world_rot, tn_vec3 *world_pos);
/* Frames [f0, f1) of c: writes (f1 - f0) * n_joints entries, frame-major.
 * world_rot may be NULL. Returns 0 or TN_ERANGE for a bad frame range. */
int tn_fk_frames(const tn_clip *c, int f0, int f1, tn_quat *world_rot,
                 tn_vec3 *world_pos);

#endif
