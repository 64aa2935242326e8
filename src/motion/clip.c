/* The motion clip: construction, copying, sampling at any time and the
 * time-axis edits (resample, trim, slice) that produce new clips. It does no
 * filtering or blending (motion editing lives elsewhere) and never modifies a
 * clip in place. */
#include "motion/clip.h"

#include "core/alloc.h"
#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Frame times are f * frame_time_s; a boundary time typed by a user (or
 * computed from another clip) that lies within this fraction of a frame of a
 * frame time counts as that frame, so trim(0.1, 0.2) at 100 fps keeps frames
 * 10..20 despite 0.1 / 0.01 being 9.999999999999998. It is 1e-4, not less,
 * because BVH files round Frame Time (60 fps is written 0.01666667): frame
 * 90 of such a file lies 4.5e-5 frames past 1.5 s, and a user asking for
 * 0.5:1.5 means frames 30..90. */
#define FRAME_EPS 1e-4

void tn_clip_free(tn_clip *c) {
  if (!c)
    return;
  tn_skeleton_free(c->skel);
  tn_free(c->rot);
  tn_free(c->pos);
  tn_free(c);
}

int tn_clip_new(tn_clip **out, tn_skeleton *skel, int n_frames,
                double frame_time_s) {
  if (!out) {
    tn_skeleton_free(skel);
    return TN_EINVAL;
  }
  *out = NULL;
  if (!skel || skel->n_joints <= 0 || n_frames < 0 ||
      n_frames > TN_CLIP_MAX_FRAMES || !(frame_time_s > 0) ||
      !isfinite(frame_time_s)) {
    tn_skeleton_free(skel);
    return TN_EINVAL;
  }
  size_t n, bytes_q, bytes_v;
  if (tn_mul_size((size_t)n_frames, (size_t)skel->n_joints, &n) ||
      tn_mul_size(n, sizeof(tn_quat), &bytes_q) ||
      tn_mul_size(n, sizeof(tn_vec3), &bytes_v)) {
    tn_skeleton_free(skel);
    return TN_EOVERFLOW;
  }
  tn_clip *c = tn_calloc(1, sizeof *c);
  if (!c) {
    tn_skeleton_free(skel);
    return TN_ENOMEM;
  }
  c->skel = skel;
  c->n_frames = n_frames;
  c->frame_time_s = frame_time_s;
  c->rot = tn_malloc(bytes_q);
  c->pos = tn_malloc(bytes_v);
  if (!c->rot || !c->pos) {
    tn_clip_free(c);
    return TN_ENOMEM;
  }
  int nj = skel->n_joints;
  for (int f = 0; f < n_frames; f++) {
    tn_quat *r = tn_clip_rot(c, f);
    tn_vec3 *p = tn_clip_pos(c, f);
    for (int j = 0; j < nj; j++) {
      r[j] = tn_q_identity();
      p[j] = skel->joints[j].offset;
    }
  }
  *out = c;
  return 0;
}

int tn_clip_copy(const tn_clip *c, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!c)
    return TN_EINVAL;
  tn_skeleton *s;
  int err = tn_skeleton_copy(c->skel, &s);
  if (err)
    return err;
  tn_clip *n;
  err = tn_clip_new(&n, s, c->n_frames, c->frame_time_s);
  if (err)
    return err;
  size_t cnt = (size_t)c->n_frames * (size_t)c->skel->n_joints;
  if (cnt) {
    memcpy(n->rot, c->rot, cnt * sizeof *n->rot);
    memcpy(n->pos, c->pos, cnt * sizeof *n->pos);
  }
  *out = n;
  return 0;
}

double tn_clip_duration(const tn_clip *c) {
  if (!c || c->n_frames < 2)
    return 0;
  return (double)(c->n_frames - 1) * c->frame_time_s;
}

void tn_clip_sample(const tn_clip *c, double t_s, tn_quat *rot, tn_vec3 *pos) {
  int nj = c->skel->n_joints;
  if (c->n_frames <= 0) {
    for (int j = 0; j < nj; j++) {
      if (rot)
        rot[j] = tn_q_identity();
      if (pos)
        pos[j] = c->skel->joints[j].offset;
    }
    return;
  }
  /* NaN compares false everywhere, so it lands on frame 0 like t <= 0. */
  double u = t_s / c->frame_time_s;
  int f0;
  double a;
  if (!(u > 0)) {
    f0 = 0;
    a = 0;
  } else if (u >= (double)(c->n_frames - 1)) {
    f0 = c->n_frames - 1;
    a = 0;
  } else {
    double fl = floor(u);
    f0 = (int)fl;
    a = u - fl;
  }
  int f1 = f0 + 1 < c->n_frames ? f0 + 1 : f0;
  const tn_quat *r0 = tn_clip_rot(c, f0), *r1 = tn_clip_rot(c, f1);
  const tn_vec3 *p0 = tn_clip_pos(c, f0), *p1 = tn_clip_pos(c, f1);
  for (int j = 0; j < nj; j++) {
    if (rot)
      rot[j] = a == 0 ? r0[j] : tn_q_slerp(r0[j], r1[j], a);
    if (pos)
      pos[j] = a == 0 ? p0[j] : tn_v3_lerp(p0[j], p1[j], a);
  }
}

void tn_clip_limit_init(tn_clip_limit *l, long max_frames) {
  memset(l, 0, sizeof *l);
  l->max_frames = max_frames;
}

int tn_clip_limit_check(tn_clip_limit *l, double frames) {
  long max = l && l->max_frames > 0 && l->max_frames < TN_CLIP_MAX_FRAMES
                 ? l->max_frames
                 : TN_CLIP_MAX_FRAMES;
  if (frames <= (double)max) {
    if (l)
      l->msg[0] = '\0';
    return 0;
  }
  if (l) {
    l->frames = frames;
    if (frames < 1e15)
      snprintf(l->msg, sizeof l->msg,
               "%.0f output frames, more than the limit of %ld", frames, max);
    else
      snprintf(l->msg, sizeof l->msg,
               "%g output frames, more than the limit of %ld", frames, max);
  }
  return TN_ELIMIT;
}

double tn_clip_frames_for(double duration_s, double frame_time_s) {
  return floor(duration_s / frame_time_s + FRAME_EPS) + 1;
}

int tn_clip_resample(const tn_clip *c, double frame_time_s, tn_clip **out) {
  return tn_clip_resample_limited(c, frame_time_s, NULL, out);
}

int tn_clip_resample_limited(const tn_clip *c, double frame_time_s,
                             tn_clip_limit *lim, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!c || !(frame_time_s > 0) || !isfinite(frame_time_s))
    return TN_EINVAL;
  double frames = tn_clip_frames_for(tn_clip_duration(c), frame_time_s);
  if (c->n_frames == 0)
    frames = 0;
  if (tn_clip_limit_check(lim, frames))
    return TN_ELIMIT;
  tn_skeleton *s;
  int err = tn_skeleton_copy(c->skel, &s);
  if (err)
    return err;
  tn_clip *n;
  err = tn_clip_new(&n, s, (int)frames, frame_time_s);
  if (err)
    return err;
  double end = tn_clip_duration(c);
  for (int f = 0; f < n->n_frames; f++) {
    /* The last frame may overshoot the end by FRAME_EPS of a frame; clamp so
     * that it is exactly the source's last pose. */
    double t = fmin((double)f * frame_time_s, end);
    tn_clip_sample(c, t, tn_clip_rot(n, f), tn_clip_pos(n, f));
  }
  *out = n;
  return 0;
}

int tn_clip_slice(const tn_clip *c, int f0, int f1, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!c)
    return TN_EINVAL;
  if (f0 < 0)
    f0 = 0;
  if (f1 > c->n_frames)
    f1 = c->n_frames;
  if (f1 <= f0)
    return TN_ERANGE;
  tn_skeleton *s;
  int err = tn_skeleton_copy(c->skel, &s);
  if (err)
    return err;
  tn_clip *n;
  err = tn_clip_new(&n, s, f1 - f0, c->frame_time_s);
  if (err)
    return err;
  size_t cnt = (size_t)(f1 - f0) * (size_t)c->skel->n_joints;
  memcpy(n->rot, tn_clip_rot(c, f0), cnt * sizeof *n->rot);
  memcpy(n->pos, tn_clip_pos(c, f0), cnt * sizeof *n->pos);
  *out = n;
  return 0;
}

int tn_clip_trim(const tn_clip *c, double t0_s, double t1_s, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!c || isnan(t0_s) || isnan(t1_s))
    return TN_EINVAL;
  double lo = ceil(t0_s / c->frame_time_s - FRAME_EPS);
  double hi = floor(t1_s / c->frame_time_s + FRAME_EPS);
  if (lo < 0)
    lo = 0;
  if (hi > (double)(c->n_frames - 1))
    hi = (double)(c->n_frames - 1);
  if (hi < lo)
    return TN_ERANGE;
  return tn_clip_slice(c, (int)lo, (int)hi + 1, out);
}
