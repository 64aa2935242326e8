/* Motion editing: time operations that resample a clip through a map from
 * output time to source time (speed, shift, trim, PCHIP time warps) and value
 * operations on rotations as rotations (scaling in rotation-vector space about
 * a reference, offsets, additive layers) and on the root path. It does no
 * filtering (filter.c) and no blending of two clips (blend.c). */
#include "motion/edit.h"

#include "core/alloc.h"
#include "core/err.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* A time that lies within this fraction of a frame of a frame time counts as
 * that frame, so durations typed by a user give whole frame counts although
 * BVH files round their frame time (60 fps is written 0.01666667, which puts
 * 3 s at frame 179.99996). */
#define FRAME_EPS 1e-4

/* A new clip over a copy of c's skeleton. */
static int clip_like(const tn_clip *c, int n_frames, double frame_time_s,
                     tn_clip **out) {
  tn_skeleton *s;
  int err = tn_skeleton_copy(c->skel, &s);
  if (err)
    return err;
  return tn_clip_new(out, s, n_frames, frame_time_s);
}

static int check_in_out(const tn_clip *c, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!c || !c->skel || c->n_frames < 1)
    return TN_EINVAL;
  return 0;
}

/* Frame count for an output of duration d_s at frame time ft, checked
 * against lim before anything is allocated. A duration that is not a
 * number (inf from an overflow) is over any limit. */
static int frames_for(double d_s, double ft, tn_clip_limit *lim, int *n) {
  double frames = isnan(d_s) ? HUGE_VAL : tn_clip_frames_for(d_s, ft);
  if (!(frames >= 1))
    frames = 1;
  if (tn_clip_limit_check(lim, frames))
    return TN_ELIMIT;
  *n = (int)frames;
  return 0;
}

int tn_edit_speed(const tn_clip *c, double k, tn_clip **out) {
  return tn_edit_speed_limited(c, k, NULL, out);
}

int tn_edit_speed_limited(const tn_clip *c, double k, tn_clip_limit *lim,
                          tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!(k > 0) || !isfinite(k))
    return TN_EINVAL;
  double d = tn_clip_duration(c), ft = c->frame_time_s;
  int n;
  if ((err = frames_for(d / k, ft, lim, &n)) ||
      (err = clip_like(c, n, ft, out)))
    return err;
  for (int f = 0; f < n; f++)
    tn_clip_sample(c, fmin(k * (double)f * ft, d), tn_clip_rot(*out, f),
                   tn_clip_pos(*out, f));
  return 0;
}

int tn_edit_shift(const tn_clip *c, double s, tn_clip **out) {
  return tn_edit_shift_limited(c, s, NULL, out);
}

int tn_edit_shift_limited(const tn_clip *c, double s, tn_clip_limit *lim,
                          tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!isfinite(s))
    return TN_EINVAL;
  double d = tn_clip_duration(c), ft = c->frame_time_s;
  if (d + s < -FRAME_EPS * ft)
    return TN_ERANGE;
  int n;
  if ((err = frames_for(fmax(d + s, 0), ft, lim, &n)) ||
      (err = clip_like(c, n, ft, out)))
    return err;
  for (int f = 0; f < n; f++)
    tn_clip_sample(c, fmin((double)f * ft - s, d), tn_clip_rot(*out, f),
                   tn_clip_pos(*out, f));
  return 0;
}

int tn_edit_trim(const tn_clip *c, double t0_s, double t1_s, tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (isnan(t0_s) || isnan(t1_s))
    return TN_EINVAL;
  double d = tn_clip_duration(c), ft = c->frame_time_s;
  double t0 = fmax(t0_s, 0), t1 = fmin(t1_s, d);
  if (t1 < t0 - FRAME_EPS * ft)
    return TN_ERANGE;
  double u = t0 / ft;
  if (fabs(u - nearbyint(u)) <= FRAME_EPS) {
    double hi = floor(t1 / ft + FRAME_EPS);
    return tn_clip_slice(c, (int)nearbyint(u), (int)hi + 1, out);
  }
  int n;
  if ((err = frames_for(fmax(t1 - t0, 0), ft, NULL, &n)) ||
      (err = clip_like(c, n, ft, out)))
    return err;
  for (int f = 0; f < n; f++)
    tn_clip_sample(c, fmin(t0 + (double)f * ft, d), tn_clip_rot(*out, f),
                   tn_clip_pos(*out, f));
  return 0;
}

/* ---- monotone warps --------------------------------------------------------
 * The keys are points (x = output time, y = source time) of an increasing
 * function; PCHIP slopes keep every Hermite piece increasing (Fritsch and
 * Carlson 1980, with the three-point end slopes of Fritsch-Butland that
 * scipy's PchipInterpolator also uses). */

typedef struct warp {
  int n;
  const double *x, *y;
  double *d; /* slopes at the keys */
} warp;

static int warp_check(const tn_warp_key *k, int n) {
  if (!k || n < 1)
    return TN_EINVAL;
  for (int i = 0; i < n; i++) {
    if (!isfinite(k[i].src_s) || !isfinite(k[i].out_s) || k[i].src_s < 0 ||
        k[i].out_s < 0)
      return TN_EINVAL;
    if (i > 0 && !(k[i].src_s > k[i - 1].src_s && k[i].out_s > k[i - 1].out_s))
      return TN_EINVAL;
  }
  return 0;
}

static double end_slope(double h0, double h1, double m0, double m1) {
  double d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1);
  if (d * m0 <= 0)
    return 0;
  if (m0 * m1 < 0 && fabs(d) > 3 * fabs(m0))
    return 3 * m0;
  return d;
}

/* Builds x/y arrays (with the implicit (0, 0) key) and slopes in one
 * allocation that the caller frees as w->d's block (*block). */
static int warp_build(const tn_warp_key *keys, int n, warp *w, double **block) {
  int err = warp_check(keys, n);
  if (err)
    return err;
  int lead = keys[0].src_s > 0 && keys[0].out_s > 0;
  int m = n + lead;
  double *b = tn_calloc((size_t)m, 3 * sizeof(double));
  if (!b)
    return TN_ENOMEM;
  double *x = b, *y = b + m, *d = b + 2 * m;
  if (lead)
    x[0] = y[0] = 0;
  for (int i = 0; i < n; i++) {
    x[i + lead] = keys[i].out_s;
    y[i + lead] = keys[i].src_s;
  }
  if (m == 1) {
    d[0] = 1;
  } else if (m == 2) {
    d[0] = d[1] = (y[1] - y[0]) / (x[1] - x[0]);
  } else {
    for (int i = 1; i < m - 1; i++) {
      double h0 = x[i] - x[i - 1], h1 = x[i + 1] - x[i];
      double m0 = (y[i] - y[i - 1]) / h0, m1 = (y[i + 1] - y[i]) / h1;
      double w1 = 2 * h1 + h0, w2 = h1 + 2 * h0;
      d[i] = (w1 + w2) / (w1 / m0 + w2 / m1);
    }
    d[0] = end_slope(x[1] - x[0], x[2] - x[1], (y[1] - y[0]) / (x[1] - x[0]),
                     (y[2] - y[1]) / (x[2] - x[1]));
    int e = m - 1;
    d[e] = end_slope(x[e] - x[e - 1], x[e - 1] - x[e - 2],
                     (y[e] - y[e - 1]) / (x[e] - x[e - 1]),
                     (y[e - 1] - y[e - 2]) / (x[e - 1] - x[e - 2]));
  }
  w->n = m;
  w->x = x;
  w->y = y;
  w->d = d;
  *block = b;
  return 0;
}

static double warp_at(const warp *w, double t) {
  int n = w->n;
  if (t <= w->x[0])
    return w->y[0] + (t - w->x[0]);
  if (t >= w->x[n - 1])
    return w->y[n - 1] + (t - w->x[n - 1]);
  int lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    int mid = lo + (hi - lo) / 2;
    if (w->x[mid] <= t)
      lo = mid;
    else
      hi = mid;
  }
  double h = w->x[hi] - w->x[lo], s = (t - w->x[lo]) / h;
  double s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * w->y[lo] + (s3 - 2 * s2 + s) * h * w->d[lo] +
         (-2 * s3 + 3 * s2) * w->y[hi] + (s3 - s2) * h * w->d[hi];
}

int tn_edit_warp_eval(const tn_warp_key *keys, int n, const double *t,
                      double *src, int n_t) {
  if ((n_t > 0 && (!t || !src)) || n_t < 0)
    return TN_EINVAL;
  warp w;
  double *block;
  int err = warp_build(keys, n, &w, &block);
  if (err)
    return err;
  for (int i = 0; i < n_t; i++)
    src[i] = warp_at(&w, t[i]);
  tn_free(block);
  return 0;
}

int tn_edit_warp(const tn_clip *c, const tn_warp_key *keys, int n,
                 tn_clip **out) {
  return tn_edit_warp_limited(c, keys, n, NULL, out);
}

int tn_edit_warp_limited(const tn_clip *c, const tn_warp_key *keys, int n,
                         tn_clip_limit *lim, tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  warp w;
  double *block;
  if ((err = warp_build(keys, n, &w, &block)))
    return err;
  double d = tn_clip_duration(c), ft = c->frame_time_s;
  double t_end;
  if (w.y[w.n - 1] <= d) {
    t_end = w.x[w.n - 1] + (d - w.y[w.n - 1]);
  } else if (warp_at(&w, 0) >= d) {
    t_end = 0;
  } else {
    /* The source ends inside the keys: the map is increasing, so bisect. */
    double lo = 0, hi = w.x[w.n - 1];
    for (int i = 0; i < 200 && hi - lo > 1e-12 * (1 + hi); i++) {
      double mid = 0.5 * (lo + hi);
      if (warp_at(&w, mid) >= d)
        hi = mid;
      else
        lo = mid;
    }
    t_end = hi;
  }
  int nf;
  if ((err = frames_for(t_end, ft, lim, &nf)) ||
      (err = clip_like(c, nf, ft, out))) {
    tn_free(block);
    return err;
  }
  for (int f = 0; f < nf; f++) {
    double s = warp_at(&w, (double)f * ft);
    tn_clip_sample(c, fmin(fmax(s, 0), d), tn_clip_rot(*out, f),
                   tn_clip_pos(*out, f));
  }
  tn_free(block);
  return 0;
}

static int key_cmp(const void *a, const void *b) {
  double x = ((const tn_warp_key *)a)->src_s, y = ((const tn_warp_key *)b)->src_s;
  return (x > y) - (x < y);
}

int tn_edit_align_events(const tn_clip *c, const double *src_s,
                         const double *out_s, int n, tn_clip **out) {
  return tn_edit_align_events_limited(c, src_s, out_s, n, NULL, out);
}

int tn_edit_align_events_limited(const tn_clip *c, const double *src_s,
                                 const double *out_s, int n, tn_clip_limit *lim,
                                 tn_clip **out) {
  if (out)
    *out = NULL;
  if (!src_s || !out_s || n < 1 || n > TN_CLIP_MAX_FRAMES)
    return TN_EINVAL;
  tn_warp_key *k = tn_calloc((size_t)n, sizeof *k);
  if (!k)
    return TN_ENOMEM;
  for (int i = 0; i < n; i++) {
    k[i].src_s = src_s[i];
    k[i].out_s = out_s[i];
  }
  qsort(k, (size_t)n, sizeof *k, key_cmp);
  int err = tn_edit_warp_limited(c, k, n, lim, out);
  tn_free(k);
  return err;
}

int tn_edit_resample(const tn_clip *c, double rate_hz, tn_clip **out) {
  return tn_edit_resample_limited(c, rate_hz, NULL, out);
}

int tn_edit_resample_limited(const tn_clip *c, double rate_hz,
                             tn_clip_limit *lim, tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!(rate_hz > 0) || !isfinite(rate_hz))
    return TN_EINVAL;
  return tn_clip_resample_limited(c, 1.0 / rate_hz, lim, out);
}

/* ---- values ----------------------------------------------------------------- */

/* exp(k log q): the rotation about q's axis by k times its angle. */
static tn_quat q_pow(tn_quat q, double k) {
  return tn_q_exp(tn_v3_scale(tn_q_log(q), k));
}

int tn_edit_mean_rotation(const tn_clip *c, int joint, tn_quat *out) {
  if (!c || !c->skel || !out || joint < 0 || joint >= c->skel->n_joints)
    return TN_EINVAL;
  int nj = c->skel->n_joints;
  *out = tn_q_identity();
  if (c->n_frames < 1)
    return 0;
  tn_quat first = c->rot[joint], s = tn_q(0, 0, 0, 0);
  for (int f = 0; f < c->n_frames; f++) {
    tn_quat q = c->rot[(size_t)f * (size_t)nj + (size_t)joint];
    if (tn_q_dot(q, first) < 0)
      q = tn_q_neg(q);
    s = tn_q(s.w + q.w, s.x + q.x, s.y + q.y, s.z + q.z);
  }
  tn_quat m = tn_q_normalize(s);
  /* The normalised sum is the chordal mean; a few Gauss-Newton steps in the
   * tangent space turn it into the geodesic mean (they converge in two or
   * three steps for any spread a joint has in practice). */
  for (int it = 0; it < 8; it++) {
    tn_quat mi = tn_q_conj(m);
    tn_vec3 v = tn_v3(0, 0, 0);
    for (int f = 0; f < c->n_frames; f++)
      v = tn_v3_add(v, tn_q_log(tn_q_mul(
                           mi, c->rot[(size_t)f * (size_t)nj + (size_t)joint])));
    v = tn_v3_scale(v, 1.0 / (double)c->n_frames);
    m = tn_q_normalize(tn_q_mul(m, tn_q_exp(v)));
    if (tn_v3_len(v) < 1e-13)
      break;
  }
  *out = m;
  return 0;
}

int tn_edit_scale_angles(const tn_clip *c, double k, tn_edit_ref ref,
                         const unsigned char *joint_mask, tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!isfinite(k) || (ref != TN_EDIT_REF_REST && ref != TN_EDIT_REF_MEAN))
    return TN_EINVAL;
  if ((err = tn_clip_copy(c, out)))
    return err;
  int nj = c->skel->n_joints;
  for (int j = 0; j < nj; j++) {
    if (!c->skel->joints[j].has_rot)
      continue;
    if (joint_mask ? !joint_mask[j] : j == 0)
      continue;
    tn_quat r = tn_q_identity();
    if (ref == TN_EDIT_REF_MEAN)
      tn_edit_mean_rotation(c, j, &r);
    tn_quat ri = tn_q_conj(r);
    for (int f = 0; f < c->n_frames; f++) {
      tn_quat *q = &tn_clip_rot(*out, f)[j];
      *q = tn_q_normalize(tn_q_mul(r, q_pow(tn_q_mul(ri, *q), k)));
    }
  }
  return 0;
}

int tn_edit_offset(const tn_clip *c, int joint, const double euler[3],
                   tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!euler || joint < 0 || joint >= c->skel->n_joints ||
      !c->skel->joints[joint].has_rot || !isfinite(euler[0]) ||
      !isfinite(euler[1]) || !isfinite(euler[2]))
    return TN_EINVAL;
  if ((err = tn_clip_copy(c, out)))
    return err;
  tn_quat o = tn_quat_from_euler(euler, c->skel->joints[joint].rot_order);
  for (int f = 0; f < c->n_frames; f++) {
    tn_quat *q = &tn_clip_rot(*out, f)[joint];
    *q = tn_q_normalize(tn_q_mul(o, *q));
  }
  return 0;
}

int tn_edit_layer(const tn_clip *c, const tn_clip *layer, double weight,
                  tn_layer_ref ref, tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!layer || !layer->skel || layer->n_frames < 1 || !isfinite(weight) ||
      (ref != TN_LAYER_FIRST_FRAME && ref != TN_LAYER_REST))
    return TN_EINVAL;
  const tn_skeleton *s = c->skel, *ls = layer->skel;
  int nj = s->n_joints, lnj = ls->n_joints;
  int *map = tn_calloc((size_t)nj, sizeof *map);
  tn_quat *lr = tn_calloc((size_t)lnj, sizeof *lr);
  tn_vec3 *lp = tn_calloc((size_t)lnj, sizeof *lp);
  if (!map || !lr || !lp) {
    err = TN_ENOMEM;
    goto done;
  }
  int matched = 0;
  for (int j = 0; j < nj; j++) {
    int k = tn_skeleton_find(ls, s->joints[j].name);
    map[j] = -1;
    if (k < 0)
      continue;
    const tn_joint *a = &s->joints[j], *b = &ls->joints[k];
    if ((a->has_rot && b->has_rot) || (a->has_pos && b->has_pos)) {
      map[j] = k;
      matched++;
    }
  }
  if (!matched) {
    err = TN_EINVAL;
    goto done;
  }
  if ((err = tn_clip_copy(c, out)))
    goto done;
  for (int f = 0; f < c->n_frames; f++) {
    tn_clip_sample(layer, (double)f * c->frame_time_s, lr, lp);
    tn_quat *q = tn_clip_rot(*out, f);
    tn_vec3 *p = tn_clip_pos(*out, f);
    for (int j = 0; j < nj; j++) {
      int k = map[j];
      if (k < 0)
        continue;
      if (s->joints[j].has_rot && ls->joints[k].has_rot) {
        tn_quat r0 = ref == TN_LAYER_REST ? tn_q_identity() : layer->rot[k];
        tn_quat d = tn_q_mul(tn_q_conj(r0), lr[k]);
        q[j] = tn_q_normalize(tn_q_mul(q[j], q_pow(d, weight)));
      }
      if (s->joints[j].has_pos && ls->joints[k].has_pos) {
        tn_vec3 p0 = ref == TN_LAYER_REST ? ls->joints[k].offset : layer->pos[k];
        p[j] = tn_v3_add(p[j], tn_v3_scale(tn_v3_sub(lp[k], p0), weight));
      }
    }
  }
done:
  tn_free(map);
  tn_free(lr);
  tn_free(lp);
  return err;
}

int tn_edit_scale_root_path(const tn_clip *c, double k_horiz, double k_vert,
                            tn_clip **out) {
  int err = check_in_out(c, out);
  if (err)
    return err;
  if (!isfinite(k_horiz) || !isfinite(k_vert) || !c->skel->joints[0].has_pos)
    return TN_EINVAL;
  if ((err = tn_clip_copy(c, out)))
    return err;
  tn_vec3 p0 = c->pos[0];
  for (int f = 0; f < c->n_frames; f++) {
    tn_vec3 *p = &tn_clip_pos(*out, f)[0];
    tn_vec3 d = tn_v3_sub(*p, p0);
    *p = tn_v3_add(p0, tn_v3(d.x * k_horiz, d.y * k_vert, d.z * k_horiz));
  }
  return 0;
}
