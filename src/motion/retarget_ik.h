/* IK-based retargeting (issue 4): after the rotation mapping has given every
 * rig joint an angle, IK groups move chains of rig joints so that an
 * effector reaches where the performer's limb end is (scaled to the puppet),
 * staying as close to the rotation-mapped pose as the targets allow (the
 * mapped pose is the IK's reference, Gleicher 1998), and feet (or hands)
 * that the performer plants stay planted on the puppet.
 *
 * Frames. Targets are taken in the performer's body frame: origin at the
 * hips, axes from the hips' left-right line and the spine (built from joint
 * positions, so it works whatever the source's rest pose or up axis). The
 * puppet's root frame plays that body frame. For contacts the puppet gets a
 * virtual world in which its root moves like the performer's hips (their
 * translation scaled like the legs); a planted foot keeps its world position
 * there, so the legs absorb the hips' motion instead of the feet skating.
 *
 * What it does not do: limits over time (velocity, acceleration). The
 * caller runs tn_retarget_limit afterwards (tn_retarget_run_ik does both),
 * so IK results pass the same limiter as the mapped angles. */
#ifndef TN_MOTION_RETARGET_IK_H
#define TN_MOTION_RETARGET_IK_H

#include "core/traj.h"
#include "motion/clip.h"
#include "motion/ik.h"
#include "motion/retarget.h"

#define TN_RT_IK_MAX_GROUPS 8
#define TN_RT_IK_MAX_CHAIN 16

/* One IK group, in rig terms. */
typedef struct tn_retarget_ik_group {
  int n_chain;                     /* 1..TN_RT_IK_MAX_CHAIN */
  int chain[TN_RT_IK_MAX_CHAIN];   /* rig joint indices, each the parent of
                                      the next */
  tn_vec3 effector;  /* point in the last chain joint's frame, metres */
  int target_bone;   /* tn_bone whose position the effector follows */
  int base_bone;     /* tn_bone the target is measured from */
  int scale_auto;    /* 1: scale by rig chain length / source limb length */
  double scale;      /* used when !scale_auto */
  double weight;     /* 0..1: blend between the mapped pose (0) and IK (1) */
  int contacts;      /* 1: detect contacts of target_bone and hold them
                        (default for feet and toes) */
} tn_retarget_ik_group;

typedef struct tn_retarget_ik_opts {
  tn_ik_solver solver; /* default DLS */
  double tol_m;        /* IK position tolerance (default 1e-4 m: a tenth of a
                          millimetre, finer than a hobby servo can place a
                          foot) */
  /* Contact detection on the performer: a bone is in contact while it is
   * within height_m of the floor (the lowest height the bone reaches in the
   * clip) and slower than speed_m_s; it leaves contact only above
   * hysteresis times either threshold. */
  double height_m;     /* default 0.04 */
  double speed_m_s;    /* default 0.25 */
  double hysteresis;   /* default 1.5 */
  int min_frames;      /* shorter contacts are ignored (default 3) */
  double blend_s;      /* after a contact, blend from the held target back to
                          the followed one over this long (default 0.2) */
  /* Optional outputs: for group g, a caller-owned array of the
   * trajectory's n_frames, set to 1 on frames where the target is held (the
   * landing ease included) and 0 elsewhere. NULL entries are skipped. */
  unsigned char *contact_mask[TN_RT_IK_MAX_GROUPS];
} tn_retarget_ik_opts;

void tn_retarget_ik_opts_init(tn_retarget_ik_opts *o);

typedef struct tn_retarget_ik_group_report {
  double scale;        /* the scale used */
  int frames;          /* frames solved */
  int frames_ok;       /* frames that met the tolerance */
  double max_err_m;    /* largest residual */
  double mean_err_m;
  int contacts;        /* contacts held */
  int contact_frames;  /* frames inside a contact */
} tn_retarget_ik_group_report;

typedef struct tn_retarget_ik_report {
  int n_groups;
  tn_retarget_ik_group_report groups[TN_RT_IK_MAX_GROUPS];
  double root_scale;   /* scale applied to the hips' translation */
} tn_retarget_ik_report;

/* The puppet's root in its virtual world at time t_s (see above): rotation
 * and position. Needs the clip and map that tn_retarget_ik_apply used and the
 * root scale it reported. For tests and viewers. */
int tn_retarget_ik_root(const tn_clip *src, const tn_retarget_source_map *map,
                        double root_scale, double t_s, tn_quat *rot,
                        tn_vec3 *pos);

/* Apply the groups to traj in place: traj holds the rig's revolute joints by
 * name (as tn_retarget_run makes it, preferably with limits off) at its own
 * period; frames are taken at t = f * period in src. Returns 0, TN_EINVAL
 * (bad group, joints missing from traj, bones the source lacks), TN_ENOMEM.
 * report may be NULL. */
int tn_retarget_ik_apply(const tn_clip *src, const tn_retarget_source_map *map,
                         const tn_retarget_rig *rig,
                         const tn_retarget_ik_group *groups, int n_groups,
                         const tn_retarget_ik_opts *opts, tn_traj *traj,
                         tn_retarget_ik_report *report);

/* The whole pipeline: tn_retarget_run without limits, the IK groups, then
 * tn_retarget_limit on every joint (when opts->limits), filling the joint
 * reports as tn_retarget_run would. n_groups 0 is plain tn_retarget_run.
 * ik_report may be NULL. */
int tn_retarget_run_ik(const tn_clip *src, const tn_retarget_source_map *map,
                       const tn_retarget_rig *rig, const tn_retarget_opts *opts,
                       const tn_retarget_ik_group *groups, int n_groups,
                       const tn_retarget_ik_opts *ik_opts, tn_traj **out,
                       tn_retarget_report *report,
                       tn_retarget_ik_report *ik_report);

#endif
