/* A joint-space trajectory: where the retargeter and the streamer meet.
 * n_frames samples of n_joints angles (radians; metres for a prismatic joint),
 * one sample every period_s seconds starting at t = 0, stored frame-major
 * (pos[f * n_joints + j]). Optional velocities (rad/s) have the same layout.
 * The streamer never sees mocap and the retargeter never sees wires; this type
 * is all they share. A tn_traj is owned by its creator; it may be read by
 * several threads at once once it is no longer written. */
#ifndef TN_CORE_TRAJ_H
#define TN_CORE_TRAJ_H

#include <stdio.h>

typedef struct tn_traj {
  int n_joints;
  int n_frames;
  double period_s;
  char **names; /* n_joints owned strings */
  double *pos;  /* n_frames * n_joints */
  double *vel;  /* NULL, or n_frames * n_joints */
} tn_traj;

/* Limits the constructor enforces on sizes that may come from files. */
#define TN_TRAJ_MAX_JOINTS 4096
#define TN_TRAJ_MAX_FRAMES 100000000

/* Make a zero-filled trajectory. names may be NULL (joints named "j0".."jN").
 * Returns 0 and sets *out, or TN_EINVAL (bad sizes or period), TN_EOVERFLOW,
 * TN_ENOMEM; *out is NULL after an error. */
int tn_traj_new(tn_traj **out, int n_joints, int n_frames, double period_s,
                const char *const *names);
/* Free a trajectory; accepts NULL. */
void tn_traj_free(tn_traj *t);
/* Allocate (zeroed) velocities if absent. 0 or TN_ENOMEM. */
int tn_traj_alloc_vel(tn_traj *t);

/* Index of the joint called name, or TN_ENOENT. */
int tn_traj_find(const tn_traj *t, const char *name);
/* Duration in seconds: (n_frames - 1) * period_s, 0 for < 2 frames. */
double tn_traj_duration(const tn_traj *t);

static inline double tn_traj_get(const tn_traj *t, int frame, int joint) {
  return t->pos[(size_t)frame * (size_t)t->n_joints + (size_t)joint];
}
static inline void tn_traj_set(tn_traj *t, int frame, int joint, double v) {
  t->pos[(size_t)frame * (size_t)t->n_joints + (size_t)joint] = v;
}

/* Linear interpolation of every joint at time t_s (clamped to the ends) into
 * out[n_joints]. */
void tn_traj_sample(const tn_traj *t, double t_s, double *out);

/* Write "time,<joint>,..." CSV, time in seconds, angles in degrees, to f.
 * Returns 0 or TN_EIO. */
int tn_traj_write_csv(const tn_traj *t, FILE *f);

#endif
