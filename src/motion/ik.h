/* Inverse kinematics over a chain or tree of revolute joints: the classic
 * solvers side by side (analytic two-bone, CCD, Jacobian transpose,
 * pseudo-inverse, damped least squares with adaptive damping, finite-
 * difference gradient descent, FABRIK), with joint limits in every one of
 * them, several weighted effectors, position or position+orientation targets,
 * and a null-space bias toward a reference pose (Gleicher 1998: change as
 * little of the performer's motion as the constraints allow).
 *
 * It deliberately knows nothing of rigs or mocap: a tn_ik_chain is a plain
 * list of joints, and angles are the joints' own revolute angles in radians.
 * Solving allocates nothing: all scratch space lives in a tn_ik_work made once
 * per chain. A chain is read-only while solving and may be shared between
 * threads; a tn_ik_work belongs to one thread. */
#ifndef TN_MOTION_IK_H
#define TN_MOTION_IK_H

#include "motion/math.h"

#define TN_IK_MAX_JOINTS 64
#define TN_IK_MAX_EFFECTORS 8

/* One revolute joint: its frame is the parent's frame translated by offset
 * and then rotated by angle about axis (unit, in the joint's own frame, which
 * is the parent's frame before the joint's rotation). */
typedef struct tn_ik_joint {
  int parent;     /* index of an earlier joint, or -1 for the chain's base */
  tn_vec3 offset; /* metres, in the parent's frame */
  tn_vec3 axis;   /* unit */
  double min, max; /* limits, radians (min <= max) */
} tn_ik_joint;

typedef struct tn_ik_chain {
  int n_joints;
  const tn_ik_joint *joints; /* borrowed; parents before children */
} tn_ik_chain;

/* A target for a point fixed in one joint's frame. */
typedef struct tn_ik_effector {
  int joint;        /* the joint that carries the point */
  tn_vec3 point;    /* in that joint's frame (after its rotation) */
  tn_vec3 target;   /* wanted position, in the chain's base frame */
  tn_quat target_rot; /* wanted orientation of the joint's frame (use_rot) */
  int use_rot;      /* 1: match orientation too */
  double weight;    /* relative weight (> 0); 0 is taken as 1 */
} tn_ik_effector;

typedef enum tn_ik_solver {
  TN_IK_ANALYTIC, /* two-bone: co-located base axes + one hinge */
  TN_IK_CCD,      /* cyclic coordinate descent */
  TN_IK_JT,       /* Jacobian transpose, Buss's step length */
  TN_IK_PINV,     /* pseudo-inverse (SVD-free: J^T (J J^T + eps I)^-1) */
  TN_IK_DLS,      /* damped least squares, adaptive damping, box limits */
  TN_IK_GD,       /* gradient descent, finite-difference derivatives */
  TN_IK_FABRIK,   /* FABRIK with hinge projection and limits per pass */
} tn_ik_solver;
#define TN_IK_SOLVER_COUNT 7

typedef struct tn_ik_opts {
  tn_ik_solver solver;
  int max_iter;        /* iterations (sweeps for CCD/FABRIK); 0 = default */
  double tol_pos_m;    /* success when every position error <= this */
  double tol_rot_rad;  /* ... and every rotation error <= this */
  double rot_scale_m;  /* metres that one radian of orientation error counts
                          as when errors are combined (0 = 0.1 m) */
  const double *ref;   /* reference pose for the null-space bias, or NULL */
  double ref_gain;     /* strength of that bias per iteration (0..1) */
  int restarts;        /* random restarts when stuck (all but ANALYTIC) */
  unsigned long seed;  /* for the restarts; deterministic */
  tn_vec3 pole;        /* ANALYTIC: bend direction hint in the base frame
                          (zero vector: keep the current bend plane) */
} tn_ik_opts;

typedef struct tn_ik_result {
  double err_pos_m;   /* largest effector position error after solving */
  double err_rot_rad; /* largest orientation error (effectors with use_rot) */
  int iterations;     /* iterations used, restarts included */
  int ok;             /* 1 when the tolerances were met */
} tn_ik_result;

typedef struct tn_ik_work tn_ik_work;

/* Default options for a solver: 100 iterations (500 for JT/GD, 50 sweeps for
 * CCD/FABRIK), tolerances 1e-5 m and 1e-5 rad, no bias, 20 restarts. */
void tn_ik_opts_init(tn_ik_opts *o, tn_ik_solver solver);
/* Parse "analytic", "ccd", "jt", "pinv", "dls", "gd", "fabrik". TN_EINVAL. */
int tn_ik_solver_parse(const char *name);
const char *tn_ik_solver_name(tn_ik_solver s);

/* Check a chain (parents before children, unit axes, min <= max, size) and
 * make its scratch space. 0, TN_EINVAL, TN_ELIMIT, TN_ENOMEM. */
int tn_ik_work_new(const tn_ik_chain *chain, tn_ik_work **out);
void tn_ik_work_free(tn_ik_work *w);

/* Forward kinematics of the chain: world (base-frame) rotation and position
 * of every joint's frame for angles q. Either output may be NULL. */
void tn_ik_fk(const tn_ik_chain *chain, const double *q, tn_quat *rot,
              tn_vec3 *pos);
/* Base-frame position of an effector point for angles q. */
tn_vec3 tn_ik_effector_pos(const tn_ik_chain *chain, const double *q,
                           int joint, tn_vec3 point);

/* Solve for angles q[n_joints] (in: warm start, clamped into the limits
 * first; out: the solution, always within the limits and finite, even when
 * the target is unreachable, in which case it is the closest point the solver
 * found). Returns 0 when it ran (look at res->ok for success), TN_EINVAL for
 * bad arguments, TN_ENOTSUP when the analytic solver does not fit the chain
 * (it needs one effector on a chain of 1-3 co-located base joints whose axes
 * are distinct coordinate axes, then one hinge) or FABRIK is given more than
 * one effector. */
int tn_ik_solve(const tn_ik_chain *chain, tn_ik_work *w,
                const tn_ik_effector *eff, int n_eff, const tn_ik_opts *opts,
                double *q, tn_ik_result *res);

#endif
