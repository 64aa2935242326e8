/* A motion clip: a skeleton and, for every frame, every joint's local
 * rotation (unit quaternion, relative to the parent) and local translation
 * (metres, in the parent's frame; equal to the joint's offset when it has no
 * position channels, otherwise offset + channels or the channels alone,
 * following its pos_mode). Data are contiguous, frame-major:
 * rot[f * n_joints + j]. End Sites have identity rotation and their offset.
 * A clip owns its skeleton and arrays. Once built it is read-only and may be
 * shared between threads. */
#ifndef TN_MOTION_CLIP_H
#define TN_MOTION_CLIP_H

#include "motion/skeleton.h"

#include <stddef.h>

#define TN_CLIP_MAX_FRAMES 10000000

typedef struct tn_clip {
  tn_skeleton *skel; /* owned */
  int n_frames;
  double frame_time_s; /* > 0 */
  tn_quat *rot;        /* n_frames * skel->n_joints, owned */
  tn_vec3 *pos;        /* n_frames * skel->n_joints, owned */
} tn_clip;

/* A clip over skel (ownership passes to the clip, even on failure) with
 * n_frames frames, rotations identity and translations the offsets.
 * 0, TN_EINVAL, TN_EOVERFLOW, TN_ENOMEM. */
int tn_clip_new(tn_clip **out, tn_skeleton *skel, int n_frames,
                double frame_time_s);
void tn_clip_free(tn_clip *c);
/* Deep copy. */
int tn_clip_copy(const tn_clip *c, tn_clip **out);

static inline tn_quat *tn_clip_rot(const tn_clip *c, int frame) {
  return c->rot + (size_t)frame * (size_t)c->skel->n_joints;
}
static inline tn_vec3 *tn_clip_pos(const tn_clip *c, int frame) {
  return c->pos + (size_t)frame * (size_t)c->skel->n_joints;
}
/* Duration in seconds: (n_frames - 1) * frame_time_s. */
double tn_clip_duration(const tn_clip *c);

/* A bound on the frames an operation may make, so that a long frame time,
 * a tiny speed factor or a high rate cannot turn a small clip into millions
 * of frames (and gigabytes). Operations that make new frames count their
 * output first and, above max_frames, return TN_ELIMIT before allocating
 * anything, with the count in frames and a sentence in msg for the caller to
 * print. Owned by the caller; written by the call, so one per thread. */
typedef struct tn_clip_limit {
  long max_frames; /* 0 (or above TN_CLIP_MAX_FRAMES): TN_CLIP_MAX_FRAMES */
  double frames;   /* on TN_ELIMIT: the output frames asked for */
  char msg[128];   /* on TN_ELIMIT: "24000001 output frames, more than the
                      limit of 1000000"; "" otherwise */
} tn_clip_limit;

void tn_clip_limit_init(tn_clip_limit *l, long max_frames);
/* 0 when an output of `frames` frames is within l (NULL: within
 * TN_CLIP_MAX_FRAMES); else TN_ELIMIT with l's frames and msg set. A count
 * that is not a finite number is over any limit. */
int tn_clip_limit_check(tn_clip_limit *l, double frames);
/* The frames at frame_time_s that cover duration_s, as tn_clip_resample
 * makes them: floor(duration_s / frame_time_s + 1e-4) + 1, as a double so
 * that a count too large for an int can still be reported. */
double tn_clip_frames_for(double duration_s, double frame_time_s);

/* Pose at time t_s (clamped to the clip): slerp between the neighbouring
 * frames' rotations, lerp of translations. rot and pos hold n_joints each. */
void tn_clip_sample(const tn_clip *c, double t_s, tn_quat *rot, tn_vec3 *pos);
/* A new clip at frame_time_s, sampled with tn_clip_sample over the same
 * duration (the last frame lands on or before the end). */
int tn_clip_resample(const tn_clip *c, double frame_time_s, tn_clip **out);
/* The same within lim (may be NULL): TN_ELIMIT before allocating. */
int tn_clip_resample_limited(const tn_clip *c, double frame_time_s,
                             tn_clip_limit *lim, tn_clip **out);
/* A new clip of the frames whose times lie in [t0_s, t1_s]. TN_ERANGE when
 * no frame does. */
int tn_clip_trim(const tn_clip *c, double t0_s, double t1_s, tn_clip **out);
/* A new clip of frames [f0, f1) (clamped). TN_ERANGE when empty. */
int tn_clip_slice(const tn_clip *c, int f0, int f1, tn_clip **out);

#endif
