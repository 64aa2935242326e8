/* The feasibility filter of the retargeter: one joint's sampled angles are
 * clamped to the position limits and then tracked by a discrete time-optimal
 * velocity- and acceleration-limited follower, once forwards and once
 * backwards in time, and the two passes are averaged.
 *
 * Why this shape: a per-frame clamp on velocity creates the very jumps in
 * acceleration that make servos chatter, and a single forward tracker lags
 * behind every fast move. The backward pass leads by as much as the forward
 * pass lags, so their mean has no lag; and because "inside [min, max]",
 * "|step| <= V h" and "|second difference| <= A h^2" are all convex
 * constraints, the mean of two trajectories that obey them obeys them too.
 * It deliberately does no smoothing beyond what the limits force: a target
 * that is already feasible passes through unchanged. */
#include "motion/retarget.h"

#include "core/alloc.h"
#include "core/err.h"

#include <float.h>
#include <math.h>

/* The largest velocity v >= 0 from which the follower can move v*h in this
 * step and then still stop, braking by a = A*h per step, within distance d:
 * v*h + D(v) <= d with D(v) = h * sum_{k>=1} max(0, v - k*a). On
 * v in [n a, (n+1) a], v h + D(v) = h ((n+1) v - a n (n+1) / 2), a continuous
 * increasing function that equals h a n (n+1) / 2 at v = n a. */
static double vmax_stop(double d, double a, double h) {
  if (!(d > 0))
    return 0.0;
  if (!(a < DBL_MAX))
    return d / h;
  double q = d / (h * a); /* = n (n+1) / 2 at the breakpoints */
  double n = floor((-1.0 + sqrt(1.0 + 8.0 * q)) * 0.5);
  if (n < 0)
    n = 0;
  /* Correct the floor for rounding in the square root. */
  while (n > 0 && n * (n + 1) * 0.5 > q)
    n -= 1;
  while ((n + 1) * (n + 2) * 0.5 <= q)
    n += 1;
  return (d / h + a * n * (n + 1) * 0.5) / (n + 1);
}

static double clampd(double x, double lo, double hi) {
  return x < lo ? lo : x > hi ? hi : x;
}

/* One pass over x[0..n) (stride s) in the direction dir (+1 or -1), writing
 * y (contiguous, in the same index order as x). */
static void track(const double *x, int n, int s, int dir, double h, double lo,
                  double hi, double vmax, double amax, double *y) {
  int i0 = dir > 0 ? 0 : n - 1;
  double p = x[(long)i0 * s];
  double v = 0.0;
  double a = amax < DBL_MAX ? amax * h : DBL_MAX;
  y[i0] = p;
  double xprev = p;
  for (int k = 1; k < n; k++) {
    int i = dir > 0 ? k : n - 1 - k;
    double xi = x[(long)i * s];
    double u = (xi - xprev) / h;
    double err = xprev - p; /* error before this step */
    double want = u + (err >= 0 ? vmax_stop(err, a, h)
                                : -vmax_stop(-err, a, h));
    double vlo = -vmax, vhi = vmax;
    if (a < DBL_MAX) {
      vlo = fmax(vlo, v - a);
      vhi = fmin(vhi, v + a);
    }
    /* The braking distance D(v) is at most v^2 / (2 amax), so a limit
     * farther away than v h + v^2 / (2 amax) for the fastest allowed v
     * cannot bind, and the square root is skipped (most steps); nor can
     * it bind when the fastest allowed v already moves away from it. */
    if (vhi > 0 && !(vhi * h + vhi * vhi / (2 * amax) <= hi - p))
      vhi = fmin(vhi, vmax_stop(hi - p, a, h));
    if (vlo < 0 && !(-vlo * h + vlo * vlo / (2 * amax) <= p - lo))
      vlo = fmax(vlo, -vmax_stop(p - lo, a, h));
    double vn;
    if (vlo <= vhi) {
      vn = clampd(want, vlo, vhi);
    } else {
      /* Only rounding can get here (the braking velocity is always in the
       * interval, see docs/retarget.md): brake as hard as allowed. */
      vn = v > 0 ? fmax(v - a, 0.0) : fmin(v + a, 0.0);
    }
    double pn = clampd(p + vn * h, lo, hi);
    v = (pn - p) / h;
    p = pn;
    y[i] = p;
    xprev = xi;
  }
}

int tn_retarget_limit(double *x, int n, int stride, double h,
                      const tn_retarget_joint *j,
                      tn_retarget_joint_report *rep) {
  return tn_retarget_limit_range(x, n, stride, h, j, rep, 0, n);
}

void tn_retarget_report_range(const tn_retarget_opts *o, int n, double h,
                              int *i0, int *i1) {
  *i0 = 0;
  *i1 = n;
  if (!o || !(h > 0))
    return;
  if (o->report_from_s > 0)
    *i0 = (int)fmin((double)n, floor(o->report_from_s / h + 1e-6));
  if (o->report_to_s > 0)
    *i1 = (int)fmin((double)n, floor(o->report_to_s / h + 1e-6) + 1);
  if (*i1 < *i0)
    *i1 = *i0;
}

int tn_retarget_limit_range(double *x, int n, int stride, double h,
                            const tn_retarget_joint *j,
                            tn_retarget_joint_report *rep, int i0, int i1) {
  if (!x || n <= 0 || stride <= 0 || !j || !(h > 0) || !(j->min <= j->max))
    return TN_EINVAL;
  if (i0 < 0)
    i0 = 0;
  if (i1 > n)
    i1 = n;
  double lo = j->min, hi = j->max;
  double vlim = j->vel_max > 0 ? j->vel_max : DBL_MAX;
  double alim = j->acc_max > 0 ? j->acc_max : DBL_MAX;
  double keep = 1.0 - TN_RT_LIMIT_MARGIN;
  double vm = vlim < DBL_MAX ? vlim * keep : DBL_MAX;
  double am = alim < DBL_MAX ? alim * keep : DBL_MAX;

  tn_retarget_joint_report r = {0};
  r.driven = rep ? rep->driven : 0;
  r.raw_min = r.raw_max = x[0];
  for (int i = 0; i < n; i++) {
    double v = x[(long)i * stride];
    r.raw_min = fmin(r.raw_min, v);
    r.raw_max = fmax(r.raw_max, v);
    /* Rounding noise at a limit (a twist of 1e-17 on a joint whose range
     * ends at 0) is not worth a count. */
    if ((v < lo - 1e-9 || v > hi + 1e-9) && i >= i0 && i < i1)
      r.frames_clamped++;
  }

  /* The raw values stay in x until the end so the correction can be
   * measured; the clamped input and both passes share one allocation. */
  double *c = tn_calloc((size_t)n, 3 * sizeof *c);
  if (!c)
    return TN_ENOMEM;
  double *yf = c + n, *yb = c + 2 * (size_t)n;
  for (int i = 0; i < n; i++)
    c[i] = clampd(x[(long)i * stride], lo, hi);
  for (int i = 1; i < n; i++) {
    if (i < i0 || i >= i1)
      continue;
    if (vlim < DBL_MAX && fabs(c[i] - c[i - 1]) / h > vlim)
      r.frames_vel_limited++;
    if (alim < DBL_MAX && i + 1 < n &&
        fabs(c[i + 1] - 2 * c[i] + c[i - 1]) / (h * h) > alim)
      r.frames_acc_limited++;
  }
  if (vlim < DBL_MAX || alim < DBL_MAX) {
    track(c, n, 1, 1, h, lo, hi, vm, am, yf);
    track(c, n, 1, -1, h, lo, hi, vm, am, yb);
    for (int i = 0; i < n; i++)
      yf[i] = clampd(0.5 * (yf[i] + yb[i]), lo, hi);
  } else {
    for (int i = 0; i < n; i++)
      yf[i] = c[i];
  }
  r.min = r.max = yf[0];
  for (int i = 0; i < n; i++) {
    double *xi = &x[(long)i * stride];
    r.max_correction = fmax(r.max_correction, fabs(yf[i] - *xi));
    *xi = yf[i];
    r.min = fmin(r.min, yf[i]);
    r.max = fmax(r.max, yf[i]);
  }
  tn_free(c);
  if (rep)
    *rep = r;
  return 0;
}
