/* Filters for motion clips that respect rotations: a joint's rotations are
 * never filtered per Euler channel. Each joint's sequence is turned into a
 * continuous Euclidean signal, filtered linearly and turned back:
 *   - when every frame lies within 0.9 pi of the joint's (chordal) mean
 *     rotation m, the signal is the rotation vector v = log(m^-1 q) (a smooth
 *     chart: a single-axis rotation is filtered exactly as its angle would be,
 *     and a rotation crossing +-180 degrees does not flip);
 *   - otherwise (a root that spins through several turns) it is the
 *     quaternion made continuous by sign alignment (each frame in the
 *     hemisphere of the previous one), filtered per component and
 *     renormalised.
 * Translations of joints with position channels are filtered alongside.
 * Butterworth filters run forward and backward (zero phase) with odd-
 * reflection padding and steady-state initial conditions (as scipy's
 * filtfilt); Gaussian and Savitzky-Golay filters are symmetric FIR filters.
 * Multiresolution filtering (Bruderlin & Williams 1995) splits each signal
 * into band-pass bands with a Gaussian pyramid and recombines them with
 * per-band gains.
 *
 * All functions are pure; clip functions return a new clip the caller owns
 * (free with tn_clip_free, *out NULL on error). Thread-safe on distinct
 * outputs. */
#ifndef TN_MOTION_FILTER_H
#define TN_MOTION_FILTER_H

#include "motion/clip.h"

typedef enum tn_filter_kind {
  TN_FILTER_BUTTER, /* zero-phase Butterworth low-pass */
  TN_FILTER_GAUSS,  /* Gaussian kernel */
  TN_FILTER_SAVGOL, /* Savitzky-Golay smoothing */
} tn_filter_kind;

#define TN_FILTER_MAX_ORDER 16      /* Butterworth order */
#define TN_FILTER_MAX_SAVGOL_WIN 513 /* Savitzky-Golay window, frames */
#define TN_FILTER_MAX_SAVGOL_ORDER 12

typedef struct tn_filter_spec {
  tn_filter_kind kind;
  /* Butterworth: the cutoff is where one pass has |H| = 1/sqrt(2), so the
   * forward-backward result has gain 1/2 there; 0 < cutoff < rate / 2.
   * Order 1..TN_FILTER_MAX_ORDER. */
  double cutoff_hz;
  int order;
  /* Gaussian: standard deviation in seconds (> 0); the kernel reaches
   * 4 sigma either side. */
  double sigma_s;
  /* Savitzky-Golay: odd window in frames (3..TN_FILTER_MAX_SAVGOL_WIN, at
   * most the clip's length) and polynomial order (< window, at most
   * TN_FILTER_MAX_SAVGOL_ORDER). The ends are fitted with the polynomial of
   * the first and last window (scipy's mode 'interp'). */
  int window;
  int poly_order;
} tn_filter_spec;

/* One second-order section, a0 = 1:
 * y = b0 x + b1 x[-1] + b2 x[-2] - a1 y[-1] - a2 y[-2]. */
typedef struct tn_biquad {
  double b0, b1, b2, a1, a2;
} tn_biquad;

/* Design a digital Butterworth low-pass by the bilinear transform with the
 * cutoff prewarped (so |H| = 1/sqrt(2) exactly at cutoff_hz), as cascaded
 * sections each with unit gain at DC. sos needs (order + 1) / 2 entries; an
 * odd order's last section is first order (b2 = a2 = 0). Returns the number
 * of sections, or TN_EINVAL (order out of range) / TN_ERANGE (cutoff not in
 * (0, rate/2)). */
int tn_filter_butter_design(int order, double cutoff_hz, double rate_hz,
                            tn_biquad *sos);

/* Filter one signal in place: n samples at x[0], x[stride], ... sampled at
 * rate_hz. Signals of 1 sample are unchanged. 0, TN_EINVAL, TN_ERANGE (see
 * tn_filter_spec), TN_ENOMEM. */
int tn_filter_signal(const tn_filter_spec *spec, double rate_hz, double *x,
                     int n, int stride);

/* Filter a clip: every joint with rotation channels that joint_mask selects
 * (n_joints entries, nonzero = filter; NULL = all), and, when translations
 * is nonzero, the translations of the selected joints with position
 * channels. Errors as tn_filter_signal. */
int tn_filter_clip(const tn_clip *c, const tn_filter_spec *spec,
                   const unsigned char *joint_mask, int translations,
                   tn_clip **out);

/* ---- multiresolution bands (Bruderlin & Williams 1995) ---------------------
 * G0 is the signal; G(k+1) is G(k) convolved with the B-spline kernel
 * [1 4 6 4 1] / 16 whose taps are 2^k samples apart (the pyramid is not
 * subsampled, so every band keeps the clip's frame rate). Band k < L is
 * G(k) - G(k+1), band L is G(L), the smooth residual; their sum is the
 * signal again. L = floor(log2(n - 1)) for n >= 2 samples, so the widest
 * kernel still fits in the clip. Gains are listed finest band first. */

/* The number of bands (L + 1) for n samples: 1 for n <= 2. */
int tn_filter_band_count(int n);

/* Recombine one signal in place with gains[0..n_gains): missing gains are 1.
 * TN_ERANGE when n_gains exceeds tn_filter_band_count(n). */
int tn_filter_bands_signal(double *x, int n, int stride, const double *gains,
                           int n_gains);

/* tn_filter_bands_signal on every selected joint of a clip (selection and
 * translations as tn_filter_clip). With every gain 1 the clip is reproduced
 * to rounding. */
int tn_filter_bands_clip(const tn_clip *c, const double *gains, int n_gains,
                         const unsigned char *joint_mask, int translations,
                         tn_clip **out);

#endif
