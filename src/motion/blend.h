/* Combining clips and cleaning them up: per-frame weighted blends of two
 * clips (slerp of rotations, lerp of translations), optionally after aligning
 * the second clip's timing to the first by dynamic time warping; transitions
 * that append one clip to another (or loop a clip onto itself) over a blend
 * window with the roots aligned in the floor plane; foot-through-floor
 * correction and single-frame spike repair.
 *
 * Clips combined here must share a skeleton: the same joints, by name, in the
 * same order (TN_EINVAL otherwise). Every function reads const clips and
 * returns a new clip in *out that the caller owns (free with tn_clip_free);
 * on error *out is NULL. The vertical axis is +Y, the skeleton's own up.
 * Pure and thread-safe on distinct outputs. */
#ifndef TN_MOTION_BLEND_H
#define TN_MOTION_BLEND_H

#include "motion/clip.h"

#include <stddef.h>

/* ---- dynamic time warping ---------------------------------------------------- */

typedef enum tn_dtw_metric {
  /* Sum of squared distances between joint world positions, each taken
   * relative to its own frame's root position (so a clip's place in the room
   * does not count). */
  TN_DTW_POSITIONS,
  /* Sum over joints with rotation channels of 1 - (q_a . q_b)^2, the squared
   * sine of half the angle between the local rotations. */
  TN_DTW_ROTATIONS,
} tn_dtw_metric;

typedef struct tn_dtw_opts {
  tn_dtw_metric metric;
  /* Sakoe-Chiba band: cells farther than this many frames of b from the
   * diagonal (scaled to the clips' lengths) are not considered. 0 = 10% of
   * the longer clip. Raised to what keeps the path connected when smaller. */
  int band;
  /* Upper bound on band cells (a frames x band width); 0 = 1 << 26
   * (about 0.6 GB would be needed beyond that). TN_ELIMIT when exceeded. */
  size_t max_cells;
} tn_dtw_opts;

void tn_dtw_opts_init(tn_dtw_opts *o);

/* Align b's timing to a's: for each frame i of a, b_frame[i] (a->n_frames
 * entries) gets the fractional frame of b that matches it (the mean of the
 * b frames the optimal monotone path pairs with i). *cost (may be NULL) gets
 * the path's total cost. o may be NULL for the defaults. 0, TN_EINVAL,
 * TN_ELIMIT, TN_EOVERFLOW, TN_ENOMEM. */
int tn_dtw_align(const tn_clip *a, const tn_clip *b, const tn_dtw_opts *o,
                 double *b_frame, double *cost);

/* ---- blending ---------------------------------------------------------------- */

typedef struct tn_blend_opts {
  int align;       /* nonzero: time-align b to a by DTW before blending */
  tn_dtw_opts dtw; /* used when align is set */
} tn_blend_opts;

void tn_blend_opts_init(tn_blend_opts *o);

/* out(f) = (1 - w) a(f) + w b(t_f) for every frame f of a: rotations by
 * slerp, translations by lerp. t_f is a's frame time (b clamped to its end),
 * or the DTW match when o->align is set. w is weights[f] when weights (a's
 * n_frames entries) is not NULL, else weight. w = 0 reproduces a exactly and
 * w = 1 gives b's poses. o may be NULL (no alignment). */
int tn_blend_clips(const tn_clip *a, const tn_clip *b, double weight,
                   const double *weights, const tn_blend_opts *o,
                   tn_clip **out);

/* ---- transitions ------------------------------------------------------------- */

/* The heading of a root rotation: the angle about +Y of its forward (+Z)
 * axis projected onto the floor (of its +X axis when forward is vertical),
 * in (-pi, pi]. */
double tn_blend_heading(tn_quat root_rot);

/* Append b to a over k = max(1, round(blend_s / frame_time)) frames: b is
 * resampled to a's frame time if needed, rotated about +Y and moved in the
 * floor plane so that its first frame's root has the heading and horizontal
 * position of a's frame n_a - k (heights stay b's own); the k frames then
 * blend a's last k frames into b's first k with a smoothstep weight (root
 * position by lerp, every rotation by slerp). The output has n_a + n_b - k
 * frames. TN_ERANGE when either clip is shorter than k frames. */
int tn_blend_append(const tn_clip *a, const tn_clip *b, double blend_s,
                    tn_clip **out);

/* Make a clip loop: its last k frames (k as above) are aligned to its first
 * frame in the floor plane and blended into its first k frames; the output
 * has n - k frames, and playing it again from frame 0 after its last frame
 * continues every joint rotation and the root height without a jump (the
 * root's horizontal travel and turn about +Y over one cycle are left for a
 * player to accumulate, so in-place motions loop best). TN_ERANGE when
 * k > n / 2. */
int tn_blend_loop(const tn_clip *c, double blend_s, tn_clip **out);

/* ---- clean-up ---------------------------------------------------------------- */

/* Raise the root in every frame where the lowest contact point is below
 * floor_y (metres) so that it rests on it. Contact points are the End Sites
 * and the joints whose names contain "foot", "toe" or "ankle" (any case); a
 * skeleton with none uses every joint. *n_fixed (may be NULL) gets the
 * number of frames raised. TN_EINVAL when the root has no position
 * channels. */
int tn_clean_floor(const tn_clip *c, double floor_y, tn_clip **out,
                   int *n_fixed);

typedef struct tn_despike_opts {
  /* A frame is a spike for a joint when its rotation is more than angle_rad
   * from the slerp midpoint of its neighbours and more than ratio times the
   * angle between those neighbours (a single-frame jump out and back, not a
   * fast motion); likewise for translations with dist_m. */
  double angle_rad; /* default 15 degrees */
  double dist_m;    /* default 0.05 m */
  double ratio;     /* default 2 */
} tn_despike_opts;

void tn_despike_opts_init(tn_despike_opts *o);

/* Replace each spike (found in the input, first and last frames excluded)
 * by the interpolation of its neighbours. *n_fixed (may be NULL) gets the
 * number of joint-frames repaired. o may be NULL for the defaults. */
int tn_clean_despike(const tn_clip *c, const tn_despike_opts *o,
                     tn_clip **out, int *n_fixed);

#endif
