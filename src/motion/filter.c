/* Rotation-respecting filters for clips: the signal charts (rotation vectors
 * about the mean, or sign-continuous quaternions), zero-phase Butterworth by
 * bilinear design and forward-backward filtering, Gaussian and Savitzky-Golay
 * FIR smoothing, and the Bruderlin-Williams band pyramid. It does not filter
 * Euler channels, and it does not resample: every output has the input's
 * frames. */
#include "motion/filter.h"

#include "core/alloc.h"
#include "core/err.h"

#include <math.h>
#include <string.h>

/* ---- edge extension ----------------------------------------------------------
 * Odd reflection about the end samples (x(-k) = 2 x(0) - x(k)) keeps the
 * value and the slope continuous at the ends, so a filter sees neither a step
 * (as with zero padding) nor a kink (as with even reflection). Indices beyond
 * one reflection reflect again about the other end. */
static double ext_at(const double *x, int n, long i) {
  double add = 0, sign = 1;
  long last = n - 1;
  while (i < 0 || i > last) {
    if (i < 0) {
      add += sign * 2 * x[0];
      i = -i;
    } else {
      add += sign * 2 * x[last];
      i = 2 * last - i;
    }
    sign = -sign;
  }
  return add + sign * x[i];
}

/* E[0..n+2p) = x extended by p samples either side. */
static void extend(const double *x, int n, int p, double *e) {
  for (int i = 0; i < p; i++) {
    e[i] = ext_at(x, n, (long)i - p);
    e[p + n + i] = ext_at(x, n, (long)n + i);
  }
  memcpy(e + p, x, (size_t)n * sizeof *x);
}

/* ---- Butterworth ------------------------------------------------------------- */

int tn_filter_butter_design(int order, double cutoff_hz, double rate_hz,
                            tn_biquad *sos) {
  if (!sos || order < 1 || order > TN_FILTER_MAX_ORDER || !isfinite(rate_hz) ||
      !(rate_hz > 0))
    return TN_EINVAL;
  if (!(cutoff_hz > 0) || !(cutoff_hz < 0.5 * rate_hz))
    return TN_ERANGE;
  /* Analog prototype with its cutoff prewarped to tan(pi fc / fs) (the
   * bilinear transform with s = (z - 1) / (z + 1) maps that analog frequency
   * onto fc), poles on the left half of that circle. */
  double wc = tan(TN_PI * cutoff_hz / rate_hz);
  int ns = 0;
  for (int k = 0; k < order / 2; k++) {
    double phi = TN_PI * (double)(2 * k + order + 1) / (2.0 * order);
    double pr = wc * cos(phi), pi = wc * sin(phi);
    /* z = (1 + p) / (1 - p), multiplied out in real arithmetic. */
    double d = (1 - pr) * (1 - pr) + pi * pi;
    double zr = (1 - pr * pr - pi * pi) / d, zi = 2 * pi / d;
    tn_biquad *b = &sos[ns++];
    b->a1 = -2 * zr;
    b->a2 = zr * zr + zi * zi;
    double g = (1 + b->a1 + b->a2) / 4; /* unit gain at DC (z = 1) */
    b->b0 = g;
    b->b1 = 2 * g;
    b->b2 = g;
  }
  if (order % 2) {
    double z = (1 - wc) / (1 + wc); /* the real pole -wc */
    tn_biquad *b = &sos[ns++];
    b->a1 = -z;
    b->a2 = 0;
    double g = (1 + b->a1) / 2;
    b->b0 = g;
    b->b1 = g;
    b->b2 = 0;
  }
  return ns;
}

/* Direct form II transposed over e[0..n) (step dir, from `start`), starting
 * in the steady state of a constant input equal to the first sample, which
 * each unit-DC-gain section passes on unchanged. */
static void biquad_run(const tn_biquad *b, double *e, int n, int reverse) {
  double x0 = reverse ? e[n - 1] : e[0];
  double s2 = (b->b2 - b->a2) * x0;
  double s1 = (b->b1 - b->a1) * x0 + s2;
  double b0 = b->b0, b1 = b->b1, b2 = b->b2, a1 = b->a1, a2 = b->a2;
  if (!reverse) {
    for (int i = 0; i < n; i++) {
      double xi = e[i], yi = b0 * xi + s1;
      s1 = b1 * xi - a1 * yi + s2;
      s2 = b2 * xi - a2 * yi;
      e[i] = yi;
    }
  } else {
    for (int i = n - 1; i >= 0; i--) {
      double xi = e[i], yi = b0 * xi + s1;
      s1 = b1 * xi - a1 * yi + s2;
      s2 = b2 * xi - a2 * yi;
      e[i] = yi;
    }
  }
}

#define LANES 4

/* ---- plans: one filter prepared for signals of one length -------------------- */

typedef struct plan {
  tn_filter_kind kind;
  int n;                               /* signal length */
  int pad;                             /* samples of extension either side */
  int nsec;                            /* Butterworth sections */
  tn_biquad sos[(TN_FILTER_MAX_ORDER + 1) / 2];
  double *kern;                        /* Gaussian: 2 pad + 1 taps; SG: W x W */
  int win;                             /* Savitzky-Golay window */
  double *work;                        /* n + 2 pad (+ n for SG) */
} plan;

static void plan_free(plan *p) {
  tn_free(p->kern);
  tn_free(p->work);
  p->kern = p->work = NULL;
}

/* Savitzky-Golay: table[(k + m) * W + i] is the weight of window sample i
 * for the least-squares polynomial evaluated at offset k from the centre.
 * Abscissae are scaled to [-1, 1] so the normal equations stay well
 * conditioned up to the order limit. */
static int savgol_table(int w, int order, double *table) {
  int m = w / 2, q = order + 1;
  double g[TN_FILTER_MAX_SAVGOL_ORDER + 1][TN_FILTER_MAX_SAVGOL_ORDER + 1];
  double *x = tn_calloc((size_t)q * (size_t)w, sizeof *x); /* G^-1 A^T */
  if (!x)
    return TN_ENOMEM;
  for (int r = 0; r < q; r++)
    for (int c = 0; c < q; c++) {
      double s = 0;
      for (int i = 0; i < w; i++)
        s += pow((double)(i - m) / m, r + c);
      g[r][c] = s;
    }
  for (int r = 0; r < q; r++)
    for (int i = 0; i < w; i++)
      x[(size_t)r * w + i] = pow((double)(i - m) / m, r);
  /* Gauss-Jordan with partial pivoting on [G | A^T]. */
  for (int c = 0; c < q; c++) {
    int piv = c;
    for (int r = c + 1; r < q; r++)
      if (fabs(g[r][c]) > fabs(g[piv][c]))
        piv = r;
    if (piv != c) {
      for (int k = 0; k < q; k++) {
        double t = g[c][k];
        g[c][k] = g[piv][k];
        g[piv][k] = t;
      }
      for (int i = 0; i < w; i++) {
        double t = x[(size_t)c * w + i];
        x[(size_t)c * w + i] = x[(size_t)piv * w + i];
        x[(size_t)piv * w + i] = t;
      }
    }
    double d = g[c][c];
    for (int k = 0; k < q; k++)
      g[c][k] /= d;
    for (int i = 0; i < w; i++)
      x[(size_t)c * w + i] /= d;
    for (int r = 0; r < q; r++) {
      if (r == c || g[r][c] == 0)
        continue;
      double f = g[r][c];
      for (int k = 0; k < q; k++)
        g[r][k] -= f * g[c][k];
      for (int i = 0; i < w; i++)
        x[(size_t)r * w + i] -= f * x[(size_t)c * w + i];
    }
  }
  for (int k = -m; k <= m; k++)
    for (int i = 0; i < w; i++) {
      double s = 0, u = (double)k / m, up = 1;
      for (int r = 0; r < q; r++, up *= u)
        s += up * x[(size_t)r * w + i];
      table[(size_t)(k + m) * w + i] = s;
    }
  tn_free(x);
  return 0;
}

static int plan_make(plan *p, const tn_filter_spec *s, double rate_hz, int n) {
  memset(p, 0, sizeof *p);
  if (!s || !isfinite(rate_hz) || !(rate_hz > 0) || n < 0)
    return TN_EINVAL;
  p->kind = s->kind;
  p->n = n;
  switch (s->kind) {
  case TN_FILTER_BUTTER: {
    int ns = tn_filter_butter_design(s->order, s->cutoff_hz, rate_hz, p->sos);
    if (ns < 0)
      return ns;
    p->nsec = ns;
    /* Long enough for the start-up transient of the slowest pole to die
     * out (about three periods of the cutoff) but within one reflection. */
    double want = fmax(6.0 * ns + 3, ceil(3.0 * rate_hz / s->cutoff_hz));
    p->pad = n > 1 ? (int)fmin(want, (double)(n - 1)) : 0;
    break;
  }
  case TN_FILTER_GAUSS: {
    if (!(s->sigma_s > 0) || !isfinite(s->sigma_s))
      return TN_EINVAL;
    double sig = s->sigma_s * rate_hz, r = ceil(4 * sig);
    if (!(r <= (double)TN_CLIP_MAX_FRAMES))
      return TN_ERANGE;
    p->pad = (int)r;
    p->kern = tn_calloc((size_t)(2 * p->pad + 1), sizeof *p->kern);
    if (!p->kern)
      return TN_ENOMEM;
    double sum = 0;
    for (int k = -p->pad; k <= p->pad; k++)
      sum += p->kern[k + p->pad] = exp(-0.5 * (k / sig) * (k / sig));
    for (int k = 0; k <= 2 * p->pad; k++)
      p->kern[k] /= sum;
    break;
  }
  case TN_FILTER_SAVGOL: {
    int w = s->window;
    if (w < 3 || w > TN_FILTER_MAX_SAVGOL_WIN || w % 2 == 0 ||
        s->poly_order < 0 || s->poly_order >= w ||
        s->poly_order > TN_FILTER_MAX_SAVGOL_ORDER)
      return TN_EINVAL;
    if (n > 1 && w > n)
      return TN_ERANGE;
    p->win = w;
    p->kern = tn_calloc((size_t)w * (size_t)w, sizeof *p->kern);
    if (!p->kern)
      return TN_ENOMEM;
    int err = savgol_table(w, s->poly_order, p->kern);
    if (err) {
      plan_free(p);
      return err;
    }
    break;
  }
  default:
    return TN_EINVAL;
  }
  size_t len = ((size_t)n + 2 * (size_t)p->pad) * LANES + (size_t)n;
  p->work = tn_calloc(len ? len : 1, sizeof *p->work);
  if (!p->work) {
    plan_free(p);
    return TN_ENOMEM;
  }
  return 0;
}

/* Filter x[0..n) (contiguous, n == p->n) in place. */
static void plan_run(plan *p, double *x) {
  int n = p->n, pad = p->pad;
  if (n < 2)
    return;
  double *e = p->work;
  switch (p->kind) {
  case TN_FILTER_BUTTER: {
    int len = n + 2 * pad;
    extend(x, n, pad, e);
    for (int k = 0; k < p->nsec; k++)
      biquad_run(&p->sos[k], e, len, 0);
    for (int k = 0; k < p->nsec; k++)
      biquad_run(&p->sos[k], e, len, 1);
    memcpy(x, e + pad, (size_t)n * sizeof *x);
    break;
  }
  case TN_FILTER_GAUSS: {
    extend(x, n, pad, e);
    const double *w = p->kern;
    for (int i = 0; i < n; i++) {
      const double *s = e + i;
      double acc = 0;
      for (int k = 0; k <= 2 * pad; k++)
        acc += w[k] * s[k];
      x[i] = acc;
    }
    break;
  }
  case TN_FILTER_SAVGOL: {
    int w = p->win, m = w / 2;
    double *y = e;
    for (int i = 0; i < n; i++) {
      int start, k;
      if (i < m) {
        start = 0;
        k = i - m;
      } else if (i >= n - m) {
        start = n - w;
        k = i - (n - 1 - m);
      } else {
        start = i - m;
        k = 0;
      }
      const double *row = p->kern + (size_t)(k + m) * w;
      double acc = 0;
      for (int t = 0; t < w; t++)
        acc += row[t] * x[start + t];
      y[i] = acc;
    }
    memcpy(x, y, (size_t)n * sizeof *x);
    break;
  }
  default:
    break;
  }
}

/* Up to LANES channels of one joint through the Butterworth at once: the
 * recursion is latency-bound one channel at a time, and the independent
 * channels (and the sections, fused into one pass) overlap in the pipeline.
 * Measured on 94_01.bvh: 10% less CPU time at order 4, 20% at order 8 (the
 * rest is the rotation charts and the clip copy). Same arithmetic, so the
 * same result as plan_run channel by channel. */
static void butter_lanes(plan *p, double *const *ch, int nch) {
  int n = p->n, pad = p->pad, len = n + 2 * pad, ns = p->nsec;
  double *e = p->work;
  for (int c = 0; c < LANES; c++)
    for (int i = 0; i < len; i++)
      e[(size_t)i * LANES + c] =
          c < nch ? (i < pad || i >= pad + n ? ext_at(ch[c], n, (long)i - pad)
                                             : ch[c][i - pad])
                  : 0;
  double s1[(TN_FILTER_MAX_ORDER + 1) / 2][LANES];
  double s2[(TN_FILTER_MAX_ORDER + 1) / 2][LANES];
  for (int dir = 0; dir < 2; dir++) {
    const double *x0 = dir ? e + (size_t)(len - 1) * LANES : e;
    for (int k = 0; k < ns; k++)
      for (int c = 0; c < LANES; c++) {
        s2[k][c] = (p->sos[k].b2 - p->sos[k].a2) * x0[c];
        s1[k][c] = (p->sos[k].b1 - p->sos[k].a1) * x0[c] + s2[k][c];
      }
    for (int t = 0; t < len; t++) {
      double *v = e + (size_t)(dir ? len - 1 - t : t) * LANES;
      for (int k = 0; k < ns; k++) {
        const tn_biquad *b = &p->sos[k];
        for (int c = 0; c < LANES; c++) {
          double x = v[c], y = b->b0 * x + s1[k][c];
          s1[k][c] = b->b1 * x - b->a1 * y + s2[k][c];
          s2[k][c] = b->b2 * x - b->a2 * y;
          v[c] = y;
        }
      }
    }
  }
  for (int c = 0; c < nch; c++)
    for (int i = 0; i < n; i++)
      ch[c][i] = e[(size_t)(i + pad) * LANES + c];
}

int tn_filter_signal(const tn_filter_spec *spec, double rate_hz, double *x,
                     int n, int stride) {
  if ((n > 0 && !x) || n < 0 || stride < 1)
    return TN_EINVAL;
  plan p;
  int err = plan_make(&p, spec, rate_hz, n);
  if (err)
    return err;
  double *tmp = x;
  if (stride != 1 && n > 0) {
    tmp = tn_calloc((size_t)n, sizeof *tmp);
    if (!tmp) {
      plan_free(&p);
      return TN_ENOMEM;
    }
    for (int i = 0; i < n; i++)
      tmp[i] = x[(size_t)i * stride];
  }
  plan_run(&p, tmp);
  if (tmp != x) {
    for (int i = 0; i < n; i++)
      x[(size_t)i * stride] = tmp[i];
    tn_free(tmp);
  }
  plan_free(&p);
  return 0;
}

/* ---- bands -------------------------------------------------------------------- */

static int band_levels(int n) {
  int l = 0;
  while (l < 30 && (1L << (l + 1)) <= (long)n - 1)
    l++;
  return n >= 2 ? l : 0;
}

int tn_filter_band_count(int n) { return band_levels(n) + 1; }

/* work: 3 n + 2 (2^L) doubles. */
static void bands_run(double *x, int n, const double *gains, int n_gains,
                      double *work) {
  int levels = band_levels(n);
  if (n < 2)
    return;
  double *cur = work, *next = work + n, *acc = work + 2 * n, *e = work + 3 * n;
  memcpy(cur, x, (size_t)n * sizeof *x);
  memset(acc, 0, (size_t)n * sizeof *acc);
  for (int k = 0; k < levels; k++) {
    int s = 1 << k, pad = 2 * s;
    extend(cur, n, pad, e);
    for (int i = 0; i < n; i++) {
      const double *c = e + pad + i;
      next[i] = (6 * c[0] + 4 * (c[-s] + c[s]) + c[-2 * s] + c[2 * s]) / 16;
    }
    double g = k < n_gains ? gains[k] : 1;
    for (int i = 0; i < n; i++)
      acc[i] += g * (cur[i] - next[i]);
    double *t = cur;
    cur = next;
    next = t;
  }
  double g = levels < n_gains ? gains[levels] : 1;
  for (int i = 0; i < n; i++)
    x[i] = acc[i] + g * cur[i];
}

static size_t bands_work_len(int n) {
  int levels = band_levels(n);
  return 3 * (size_t)n + (size_t)n + 4 * ((size_t)1 << levels) + 1;
}

static int check_gains(int n, const double *gains, int n_gains) {
  if (n_gains < 0 || (n_gains > 0 && !gains))
    return TN_EINVAL;
  for (int i = 0; i < n_gains; i++)
    if (!isfinite(gains[i]))
      return TN_EINVAL;
  if (n_gains > tn_filter_band_count(n))
    return TN_ERANGE;
  return 0;
}

int tn_filter_bands_signal(double *x, int n, int stride, const double *gains,
                           int n_gains) {
  if ((n > 0 && !x) || n < 0 || stride < 1)
    return TN_EINVAL;
  int err = check_gains(n, gains, n_gains);
  if (err)
    return err;
  if (n < 2)
    return 0;
  double *w = tn_calloc(bands_work_len(n) + (size_t)n, sizeof *w);
  if (!w)
    return TN_ENOMEM;
  double *tmp = w + bands_work_len(n);
  for (int i = 0; i < n; i++)
    tmp[i] = x[(size_t)i * stride];
  bands_run(tmp, n, gains, n_gains, w);
  for (int i = 0; i < n; i++)
    x[(size_t)i * stride] = tmp[i];
  tn_free(w);
  return 0;
}

/* ---- clips -------------------------------------------------------------------- */

typedef struct chan_op {
  plan *p;            /* a filter, or NULL for bands */
  const double *gains;
  int n_gains;
  double *band_work;
} chan_op;

static void op_run(chan_op *op, double *const *ch, int nch, int n) {
  if (op->p && op->p->kind == TN_FILTER_BUTTER && n >= 2) {
    butter_lanes(op->p, ch, nch);
    return;
  }
  for (int c = 0; c < nch; c++) {
    if (op->p)
      plan_run(op->p, ch[c]);
    else
      bands_run(ch[c], n, op->gains, op->n_gains, op->band_work);
  }
}

/* The chart limit: rotation vectors about the mean stay a smooth chart well
 * inside pi (at pi the shorter rotation switches sides). */
#define CHART_MAX_ANGLE (0.9 * TN_PI)

static void filter_rotations(const tn_clip *c, int j, tn_clip *o, chan_op *op,
                             double *sig) {
  int n = c->n_frames, nj = c->skel->n_joints;
  const tn_quat *r = c->rot + j;
  tn_quat first = r[0], s = tn_q(0, 0, 0, 0);
  for (int f = 0; f < n; f++) {
    tn_quat q = r[(size_t)f * nj];
    if (tn_q_dot(q, first) < 0)
      q = tn_q_neg(q);
    s = tn_q(s.w + q.w, s.x + q.x, s.y + q.y, s.z + q.z);
  }
  tn_quat m = tn_q_normalize(s), mi = tn_q_conj(m);
  /* |dot| >= cos(limit / 2) is the same test as angle <= limit, without
   * an acos per frame. */
  double cos_half = cos(0.5 * CHART_MAX_ANGLE);
  int chart = 1;
  for (int f = 0; f < n && chart; f++)
    chart = fabs(tn_q_dot(m, r[(size_t)f * nj])) >= cos_half;
  double *a = sig, *b = sig + n, *cc = sig + 2 * n, *d = sig + 3 * n;
  if (chart) {
    for (int f = 0; f < n; f++) {
      tn_vec3 v = tn_q_log(tn_q_mul(mi, r[(size_t)f * nj]));
      a[f] = v.x;
      b[f] = v.y;
      cc[f] = v.z;
    }
    double *const ch[3] = {a, b, cc};
    op_run(op, ch, 3, n);
    for (int f = 0; f < n; f++)
      o->rot[(size_t)f * nj + j] =
          tn_q_normalize(tn_q_mul(m, tn_q_exp(tn_v3(a[f], b[f], cc[f]))));
    return;
  }
  tn_quat prev = r[0];
  for (int f = 0; f < n; f++) {
    tn_quat q = r[(size_t)f * nj];
    if (tn_q_dot(q, prev) < 0)
      q = tn_q_neg(q);
    prev = q;
    a[f] = q.w;
    b[f] = q.x;
    cc[f] = q.y;
    d[f] = q.z;
  }
  double *const ch[4] = {a, b, cc, d};
  op_run(op, ch, 4, n);
  for (int f = 0; f < n; f++)
    o->rot[(size_t)f * nj + j] = tn_q_normalize(tn_q(a[f], b[f], cc[f], d[f]));
}

static void filter_positions(const tn_clip *c, int j, tn_clip *o, chan_op *op,
                             double *sig) {
  int n = c->n_frames, nj = c->skel->n_joints;
  double *x = sig, *y = sig + n, *z = sig + 2 * n;
  for (int f = 0; f < n; f++) {
    tn_vec3 p = c->pos[(size_t)f * nj + j];
    x[f] = p.x;
    y[f] = p.y;
    z[f] = p.z;
  }
  double *const ch[3] = {x, y, z};
  op_run(op, ch, 3, n);
  for (int f = 0; f < n; f++)
    o->pos[(size_t)f * nj + j] = tn_v3(x[f], y[f], z[f]);
}

static int clip_apply(const tn_clip *c, chan_op *op,
                      const unsigned char *mask, int translations,
                      tn_clip **out) {
  int err = tn_clip_copy(c, out);
  if (err)
    return err;
  int n = c->n_frames;
  if (n < 2)
    return 0;
  double *sig = tn_calloc(4 * (size_t)n, sizeof *sig);
  if (!sig) {
    tn_clip_free(*out);
    *out = NULL;
    return TN_ENOMEM;
  }
  for (int j = 0; j < c->skel->n_joints; j++) {
    const tn_joint *jt = &c->skel->joints[j];
    if (mask && !mask[j])
      continue;
    if (jt->has_rot)
      filter_rotations(c, j, *out, op, sig);
    if (jt->has_pos && translations)
      filter_positions(c, j, *out, op, sig);
  }
  tn_free(sig);
  return 0;
}

static int check_clip(const tn_clip *c, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!c || !c->skel || c->n_frames < 1)
    return TN_EINVAL;
  return 0;
}

int tn_filter_clip(const tn_clip *c, const tn_filter_spec *spec,
                   const unsigned char *joint_mask, int translations,
                   tn_clip **out) {
  int err = check_clip(c, out);
  if (err)
    return err;
  plan p;
  if ((err = plan_make(&p, spec, 1.0 / c->frame_time_s, c->n_frames)))
    return err;
  chan_op op = {.p = &p};
  err = clip_apply(c, &op, joint_mask, translations, out);
  plan_free(&p);
  return err;
}

int tn_filter_bands_clip(const tn_clip *c, const double *gains, int n_gains,
                         const unsigned char *joint_mask, int translations,
                         tn_clip **out) {
  int err = check_clip(c, out);
  if (err)
    return err;
  if ((err = check_gains(c->n_frames, gains, n_gains)))
    return err;
  double *w = tn_calloc(bands_work_len(c->n_frames), sizeof *w);
  if (!w)
    return TN_ENOMEM;
  chan_op op = {.p = NULL, .gains = gains, .n_gains = n_gains, .band_work = w};
  err = clip_apply(c, &op, joint_mask, translations, out);
  tn_free(w);
  return err;
}
