/* Retargeting: a mocap clip (any skeleton, any up axis, any rest pose) onto a
 * servo rig's revolute joints, as a joint trajectory that stays inside the
 * rig's position, velocity and acceleration limits.
 *
 * The rig and the mapping arrive as the plain motion-side types below; the
 * YAML loader in rig/ fills them (motion/ never sees YAML). This header does
 * no IK and knows nothing about devices or wires.
 *
 * Frames. The canonical body layout is BVH's: right-handed, +Y up, the body
 * faces +Z, the performer's (and the puppet's) left is +X. A rig is described
 * in that layout: its joints' offsets and axes are given with the puppet
 * standing upright, facing +Z, its left hand side at +X.
 *
 * How one rig joint is computed, per frame (docs/retarget.md has the long
 * version):
 *  1. Source world rotations come from FK. Each mapped bone's motion is its
 *     world rotation relative to its own rest orientation, where the rest pose
 *     (zero pose, a named frame, or a reference clip) is first aligned to the
 *     canonical layout globally (body up and left axes) and then, for limb
 *     bones only, per bone (the bone's rest direction onto the canonical
 *     direction, so A-pose and T-pose arms mean the same thing). Trunk bones
 *     (hips to head) get the global alignment alone: their rest "direction"
 *     is skeleton construction (a pelvis link leaning back, a short head link
 *     pointing at the nose), not posture.
 *  2. The same per-bone limb alignment is computed for the rig from its own
 *     rest geometry (all joints at their rest angles), so a rig whose arms
 *     hang down at rest still follows a T-posed performer correctly.
 *  3. The mapped bones' rotation relative to the reference bone (default: the
 *     nearest mapped canonical ancestor of bones[0]) is projected onto the
 *     joint: the twist about the joint's axis (swing-twist), or angle k of an
 *     Euler decomposition (continuous from frame to frame).
 *  4. angle = rest + offset + gain * component, resampled to the rig rate, then
 *     clamped to position limits and passed through a velocity- and
 *     acceleration-limited tracker run forwards and backwards in time and
 *     averaged (zero lag; the limits are convex so the average obeys them).
 *
 * Everything here is reentrant; objects are owned by the caller unless a
 * comment says otherwise. */
#ifndef TN_MOTION_RETARGET_H
#define TN_MOTION_RETARGET_H

#include "core/traj.h"
#include "motion/clip.h"

/* ---- canonical bones -------------------------------------------------------
 * A bone is named after the joint at its proximal end, as in BVH: l_upper_arm
 * is the joint at the shoulder whose rotation swings the upper arm. */
typedef enum tn_bone {
  TN_BONE_HIPS,
  TN_BONE_SPINE,
  TN_BONE_CHEST,
  TN_BONE_NECK,
  TN_BONE_HEAD,
  TN_BONE_L_CLAVICLE,
  TN_BONE_L_UPPER_ARM,
  TN_BONE_L_FOREARM,
  TN_BONE_L_HAND,
  TN_BONE_L_THIGH,
  TN_BONE_L_SHIN,
  TN_BONE_L_FOOT,
  TN_BONE_L_TOE,
  TN_BONE_R_CLAVICLE,
  TN_BONE_R_UPPER_ARM,
  TN_BONE_R_FOREARM,
  TN_BONE_R_HAND,
  TN_BONE_R_THIGH,
  TN_BONE_R_SHIN,
  TN_BONE_R_FOOT,
  TN_BONE_R_TOE,
} tn_bone;
#define TN_BONE_COUNT 21
#define TN_BONE_NONE (-1)

/* "hips", "l_upper_arm", ...; NULL for an out-of-range value. Static. */
const char *tn_bone_name(int bone);
/* The bone called name (exact, lower case), or TN_ENOENT. */
int tn_bone_parse(const char *name);
/* Canonical parent (spine -> hips, l_upper_arm -> l_clavicle, l_thigh ->
 * hips, ...); TN_BONE_NONE for hips and out-of-range values. */
int tn_bone_parent(int bone);
/* Unit direction of the bone (proximal joint towards the next joint) in the
 * canonical T-pose layout: +Y for the spine and head, +X for the left arm,
 * -X for the right arm, -Y for the legs, +Z for the feet and toes. */
tn_vec3 tn_bone_rest_dir(int bone);

/* ---- the target rig --------------------------------------------------------- */
typedef enum tn_retarget_joint_type {
  TN_RT_REVOLUTE, /* one rotation about `axis` */
  TN_RT_FIXED,    /* a rigid link: no angle, not in the trajectory */
} tn_retarget_joint_type;

typedef struct tn_retarget_joint {
  const char *name; /* borrowed; must outlive the calls that use the rig */
  int parent;       /* index into the rig's joints (parents first), -1 root */
  tn_vec3 offset;   /* metres, from the parent joint, in the parent's frame */
  tn_retarget_joint_type type;
  tn_vec3 axis;     /* revolute: unit axis in the parent's frame (the joint
                       rotates its own frame about it) */
  double min, max;  /* position limits, rad, min <= max */
  double vel_max;   /* rad/s; 0 = no velocity limit */
  double acc_max;   /* rad/s^2; 0 = no acceleration limit */
  double rest;      /* rad, inside [min, max]: the pose the puppet takes when
                       the performer is in the canonical rest pose */
} tn_retarget_joint;

typedef enum tn_retarget_component {
  TN_RT_TWIST, /* twist about the rig joint's axis (swing-twist) */
  TN_RT_EULER, /* angle euler_index of an euler_order decomposition */
} tn_retarget_component;

#define TN_RT_MAX_MAP_BONES 4

/* How one revolute rig joint follows the performer. */
typedef struct tn_retarget_map {
  int joint;   /* index of the rig joint it drives (revolute) */
  int n_bones; /* 1..TN_RT_MAX_MAP_BONES */
  /* Canonical bones (tn_bone). bones[0] is taken relative to `reference`,
   * each further bone relative to its own canonical parent; the rotations
   * are raised to their weights (slerp from identity) and composed in list
   * order, so {spine, chest} with weights 1 drives a waist servo with the
   * whole chest-over-hips rotation. Bones the source lacks are left out. */
  int bones[TN_RT_MAX_MAP_BONES];
  double weights[TN_RT_MAX_MAP_BONES]; /* usually 1 */
  int reference; /* tn_bone, or TN_BONE_NONE = canonical parent of bones[0]
                    (then its nearest ancestor the source has); the reference
                    of hips is the world */
  tn_retarget_component component;
  tn_euler_order euler_order; /* TN_RT_EULER: e.g. TN_EULER_YXZ for a neck
                                 pan (Y) -> tilt (X) -> roll (Z) chain */
  int euler_index;            /* TN_RT_EULER: 0, 1 or 2 */
  double gain;                /* multiplies the component; 1 = follow */
  double offset;              /* rad, added after the gain */
} tn_retarget_map;

typedef struct tn_retarget_rig {
  int n_joints;
  const tn_retarget_joint *joints; /* borrowed, n_joints */
  int n_maps;
  const tn_retarget_map *maps; /* borrowed; at most one per rig joint;
                                  unmapped revolute joints hold `rest` */
  double rate_hz;              /* output sample rate, > 0 */
} tn_retarget_rig;

/* Sanity checks the retargeter relies on (parents before children, unit
 * axes, min <= rest <= max, limits >= 0 and finite, maps on revolute joints,
 * known bones, euler_index 0..2, at most one map per joint). For a loader
 * that has already reported file errors with line numbers this is a last
 * line of defence. 0 or TN_EINVAL; on TN_EINVAL, *bad_joint (may be NULL) is
 * the offending joint index or -1. */
int tn_retarget_rig_check(const tn_retarget_rig *rig, int *bad_joint);

/* ---- the source ------------------------------------------------------------- */
/* Which joint of the source skeleton plays each canonical bone. */
typedef struct tn_retarget_source_map {
  const char *name;          /* e.g. "cmu-mb", for the report; may be NULL */
  int joint[TN_BONE_COUNT];  /* joint index in the clip's skeleton, or -1 */
} tn_retarget_source_map;

/* Every entry -1, name NULL. */
void tn_retarget_source_map_init(tn_retarget_source_map *m);

/* ---- options and report ---------------------------------------------------- */
typedef enum tn_retarget_rest {
  TN_RT_REST_AUTO,  /* the source's zero pose, aligned to the layout; if
                       no standing performer could hold it, the frame of
                       the clip nearest the canonical layout */
  TN_RT_REST_FRAME, /* frame rest_frame of the clip itself */
  TN_RT_REST_CLIP,  /* frame rest_frame of rest_clip (same skeleton) */
} tn_retarget_rest;

typedef struct tn_retarget_opts {
  tn_retarget_rest rest;
  int rest_frame;           /* for TN_RT_REST_FRAME / _CLIP */
  const tn_clip *rest_clip; /* borrowed, for TN_RT_REST_CLIP */
  int align_bones;          /* per-bone rest alignment (1, the default) */
  int limits;               /* enforce position/velocity/acceleration (1) */
  double rate_hz;           /* 0 = the rig's rate_hz */
  /* The report's per-frame counters (frames clamped, velocity and
   * acceleration limited) cover output times [report_from_s,
   * report_to_s] only: the part of the clip that will be played. The
   * whole clip is still retargeted and limited. report_to_s <= 0: to the
   * end. */
  double report_from_s, report_to_s;
} tn_retarget_opts;

/* rest AUTO, rest_frame 0, align_bones 1, limits 1, rate_hz 0, the report
 * over the whole clip. */
void tn_retarget_opts_init(tn_retarget_opts *o);

typedef struct tn_retarget_joint_report {
  int driven;               /* 1 when the source had a mapped bone for it */
  double raw_min, raw_max;  /* rad, before limits */
  double min, max;          /* rad, the range the output uses */
  int frames_clamped;       /* raw value outside [min, max] */
  int frames_vel_limited;   /* clamped input stepped faster than vel_max */
  int frames_acc_limited;   /* clamped input's acceleration above acc_max */
  double max_correction;    /* rad, max |output - raw| */
} tn_retarget_joint_report;

typedef struct tn_retarget_report {
  int n_joints;                      /* = rig n_joints (fixed ones too) */
  tn_retarget_joint_report *joints;  /* owned; tn_retarget_report_free */
  const char *source_map;            /* the map's name (borrowed) or NULL */
  int n_bones_mapped;                /* bones the source map resolves */
  tn_vec3 up;        /* detected world up of the source motion (unit) */
  tn_vec3 forward;   /* detected facing of the source at its first frame */
  char up_axis[3];   /* nearest principal axis of up: "+Y", "+Z", "-X", ... */
  tn_vec3 rest_up;   /* body up of the rest pose in source coordinates */
  int rest_frame;    /* frame used as rest; -1 for the zero pose */
  int rest_from_clip; /* 1 when rest_frame is a frame of opts->rest_clip */
  int rest_auto_frame; /* 1 when AUTO found the zero pose implausible (limbs
                          along the spine, say) and took rest_frame, the
                          frame nearest the canonical layout, instead */
  int tpose_frame0;  /* 1 when frame 0 is a T-pose (offer --rest-frame 0) */
  int rest_arms_deg; /* rest-pose arm angle below horizontal, degrees
                        (about 0 for a T-pose, 30..60 for an A-pose) */
} tn_retarget_report;

/* Free the report's arrays (not the struct); accepts NULL. */
void tn_retarget_report_free(tn_retarget_report *r);

/* ---- running it ------------------------------------------------------------ */
/* Retarget src onto rig. The output trajectory has one entry per REVOLUTE
 * rig joint (in rig order, named like them), period 1 / rate_hz, covering
 * the clip's duration, angles in radians with velocities filled in.
 * report may be NULL; otherwise it is filled (and must be freed with
 * tn_retarget_report_free, also after an error).
 * Returns 0; TN_EINVAL (bad rig, map, options, rest frame out of range,
 * rest clip of another skeleton, no mapped bone at all), TN_ENOMEM. *out is
 * NULL after an error. */
int tn_retarget_run(const tn_clip *src, const tn_retarget_source_map *map,
                    const tn_retarget_rig *rig, const tn_retarget_opts *opts,
                    tn_traj **out, tn_retarget_report *report);

/* The puppet itself as a clip, for viewing (tn_bvh_write): one BVH joint per
 * rig joint (fixed ones too) with ZXY rotation channels, an End Site on every
 * leaf, the root at its rig offset, Y up, facing +Z, unit_m 0.01 (cm in
 * the file). traj must hold the rig's revolute joints by name (as
 * tn_retarget_run makes it); joints it lacks hold rest.
 * 0, TN_EINVAL, TN_ENOMEM (*out NULL). */
int tn_retarget_puppet(const tn_retarget_rig *rig, const tn_traj *traj,
                       tn_clip **out);

/* ---- the limiter on its own --------------------------------------------------
 * Limits one joint's samples in place: x[i * stride], i < n, sample period
 * h > 0. Clamps to [j->min, j->max], then runs the velocity/acceleration-
 * limited tracker forwards and backwards and averages the two passes.
 * Guarantee (tested): every output lies in [min, max] and, computed in
 * double, |x[i+1] - x[i]| / h <= vel_max and
 * |x[i+1] - 2 x[i] + x[i-1]| / h^2 <= acc_max (limits 0 = unlimited); the
 * filter works to limits shrunk by TN_RT_LIMIT_MARGIN (relative) so rounding
 * cannot push a difference past them. rep (may be NULL) gets the counts,
 * the ranges and the correction (rep->driven is kept). Returns 0, TN_EINVAL
 * (bad arguments, min > max) or TN_ENOMEM; x is unchanged after an error. */
#define TN_RT_LIMIT_MARGIN 1e-9
int tn_retarget_limit(double *x, int n, int stride, double h,
                      const tn_retarget_joint *j,
                      tn_retarget_joint_report *rep);
/* The same, with the counters of rep covering samples [i0, i1) only (the
 * played range; the whole signal is limited). */
int tn_retarget_limit_range(double *x, int n, int stride, double h,
                            const tn_retarget_joint *j,
                            tn_retarget_joint_report *rep, int i0, int i1);
/* The sample range [*i0, *i1) of o's report window for n samples of
 * period h. */
void tn_retarget_report_range(const tn_retarget_opts *o, int n, double h,
                              int *i0, int *i1);

#endif
