/* Motion editing on tn_clip: time operations (speed, shift, trim, monotone
 * time warps and event alignment, resampling) and value operations (angle
 * scaling about the rest pose or the mean, per-joint offsets, additive
 * layers, root-path scaling). Rotations are edited as rotations (quaternion
 * products and rotation vectors), never per Euler channel. Filters live in
 * motion/filter.h, blending, transitions and clean-up in motion/blend.h.
 *
 * Every function reads a const clip and returns a new clip in *out that the
 * caller owns (free with tn_clip_free); on error *out is NULL and the input
 * is untouched. Only joints with rotation channels get new rotations and only
 * joints with position channels get new translations, so a BVH writer can
 * represent every result. Functions are pure and thread-safe on distinct
 * outputs. Times are seconds, angles radians, lengths metres.
 *
 * The time operations that can make more frames than they were given
 * (speed, shift, warp, align, resample) count their output first and return
 * TN_ELIMIT before allocating it: above TN_CLIP_MAX_FRAMES, or in their
 * _limited forms above the caller's tn_clip_limit (clip.h; NULL = the hard
 * cap), which then holds the count and a message. */
#ifndef TN_MOTION_EDIT_H
#define TN_MOTION_EDIT_H

#include "motion/clip.h"

/* ---- time ----------------------------------------------------------------- */

/* m(t) = m0(k t) at the same frame time: k = 2 plays twice as fast (half the
 * duration), k = 0.5 half as fast. The output has floor(D / (k ft)) + 1
 * frames (D the input duration); its last frame is clamped to the input's
 * end. TN_EINVAL for k <= 0 or not finite, TN_ELIMIT if too many frames. */
int tn_edit_speed(const tn_clip *c, double k, tn_clip **out);
int tn_edit_speed_limited(const tn_clip *c, double k, tn_clip_limit *lim,
                          tn_clip **out);

/* m(t) = m0(t - s): s > 0 delays the motion by s seconds, holding the first
 * pose before it; s < 0 advances it, dropping the first |s| seconds. Output
 * frames are at the input's frame time; poses between input frames are
 * interpolated (slerp / lerp). TN_ERANGE when s <= -duration leaves nothing,
 * TN_ELIMIT if too many frames. */
int tn_edit_shift(const tn_clip *c, double s, tn_clip **out);
int tn_edit_shift_limited(const tn_clip *c, double s, tn_clip_limit *lim,
                          tn_clip **out);

/* The part of the clip between t0 and t1 (clamped to the clip), starting
 * exactly at t0: when t0 is a frame time (to within 1e-4 frame, the rounding
 * of a BVH Frame Time) the frames are copied unchanged, otherwise every
 * output frame is sampled at t0 + f * frame_time. Frame counts in this file
 * use the same tolerance. TN_ERANGE when the interval holds no time of the
 * clip. */
int tn_edit_trim(const tn_clip *c, double t0_s, double t1_s, tn_clip **out);

/* A time-warp key: the source pose at src_s is shown at output time out_s. */
typedef struct tn_warp_key {
  double src_s;
  double out_s;
} tn_warp_key;

/* Evaluate the monotone map from output time to source time defined by n keys
 * (strictly increasing in both src_s and out_s). Between keys it is the
 * piecewise cubic Hermite interpolant with Fritsch-Carlson (PCHIP) slopes, so
 * it never runs backwards; outside the keys it continues with slope 1. Keys
 * are hit exactly. An implicit key (0, 0) is added first when both the first
 * key's times are > 0. TN_EINVAL for bad keys (n < 1, not finite, out_s < 0
 * or src_s < 0, not strictly increasing). n_t times t[] map into src[]. */
int tn_edit_warp_eval(const tn_warp_key *keys, int n, const double *t,
                      double *src, int n_t);

/* Time warp: output frame f (time f * frame_time) shows the source at
 * warp(f * frame_time), clamped to the source (so before a first key that
 * maps output time d > 0 to source 0, the first pose is held). The output
 * ends where the warp reaches the source's end. Errors as tn_edit_warp_eval,
 * TN_ELIMIT for too many frames. */
int tn_edit_warp(const tn_clip *c, const tn_warp_key *keys, int n,
                 tn_clip **out);
int tn_edit_warp_limited(const tn_clip *c, const tn_warp_key *keys, int n,
                         tn_clip_limit *lim, tn_clip **out);

/* Event alignment: make the events that happen at src_s[i] in the clip happen
 * at out_s[i]. The pairs may come in any order; they are sorted by src_s and
 * must then be strictly increasing in both. Equivalent to tn_edit_warp. */
int tn_edit_align_events(const tn_clip *c, const double *src_s,
                         const double *out_s, int n, tn_clip **out);
int tn_edit_align_events_limited(const tn_clip *c, const double *src_s,
                                 const double *out_s, int n, tn_clip_limit *lim,
                                 tn_clip **out);

/* Resample to rate_hz frames per second over the same duration
 * (tn_clip_resample_limited with frame time 1 / rate_hz). */
int tn_edit_resample(const tn_clip *c, double rate_hz, tn_clip **out);
int tn_edit_resample_limited(const tn_clip *c, double rate_hz,
                             tn_clip_limit *lim, tn_clip **out);

/* ---- values --------------------------------------------------------------- */

/* What angle scaling scales about. */
typedef enum tn_edit_ref {
  TN_EDIT_REF_REST, /* the zero pose: identity local rotations */
  TN_EDIT_REF_MEAN, /* each joint's mean rotation over the clip */
} tn_edit_ref;

/* The mean rotation of joint j over the clip: the Karcher (geodesic) mean,
 * found by a few Gauss-Newton steps from the sign-aligned normalised sum.
 * Identity for an empty clip. TN_EINVAL for a bad joint. */
int tn_edit_mean_rotation(const tn_clip *c, int joint, tn_quat *out);

/* Scale each selected joint's rotation about its reference r by k in
 * rotation-vector space: q' = r * exp(k * log(r^-1 q)). k > 1 exaggerates,
 * 0 < k < 1 calms, k = 0 freezes at the reference. joint_mask (n_joints
 * entries, nonzero = edit) may be NULL for every joint with rotation channels
 * except the root (so the heading of the performer is kept). */
int tn_edit_scale_angles(const tn_clip *c, double k, tn_edit_ref ref,
                         const unsigned char *joint_mask, tn_clip **out);

/* Rotate joint j by a fixed offset in its parent's frame, q' = o * q, where o
 * is given as Euler angles (radians) in the joint's own channel order.
 * TN_EINVAL when the joint has no rotation channels. */
int tn_edit_offset(const tn_clip *c, int joint, const double euler[3],
                   tn_clip **out);

/* What an additive layer's deviation is measured from. */
typedef enum tn_layer_ref {
  TN_LAYER_FIRST_FRAME, /* the layer's own first frame */
  TN_LAYER_REST,        /* the layer's zero pose (identity, offsets) */
} tn_layer_ref;

/* Additive layer m(t) + w a(t): for every joint of c with rotation channels
 * that the layer also has (matched by name), q' = q * d^w with
 * d = ref^-1 * a(t), the layer's local deviation; for joints with position
 * channels p' = p + w (a_p(t) - ref_p). The layer is sampled at the output's
 * frame times and holds its last deviation past its end. w may be any finite
 * number (negative subtracts). TN_EINVAL when no joint matches. */
int tn_edit_layer(const tn_clip *c, const tn_clip *layer, double weight,
                  tn_layer_ref ref, tn_clip **out);

/* Scale the root's path about its first-frame position: horizontal (X, Z)
 * displacement by k_horiz, vertical (Y) by k_vert. TN_EINVAL when the root
 * has no position channels. */
int tn_edit_scale_root_path(const tn_clip *c, double k_horiz, double k_vert,
                            tn_clip **out);

#endif
