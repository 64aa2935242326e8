/* The output limiter (safety.h): a discrete-time, acceleration-limited
 * follower with exact braking for position limits. It does not know time,
 * devices or trajectories; the streamer feeds it one target per tick. */
#include "hw/safety.h"

#include "core/err.h"

#include <math.h>
#include <stdio.h>

int tn_safety_limits_check(const tn_safety_limits *l) {
  if (!l || !isfinite(l->min_rad) || !isfinite(l->max_rad) ||
      !(l->min_rad <= l->max_rad) || !isfinite(l->vel_rad_s) ||
      !(l->vel_rad_s > 0) || !isfinite(l->acc_rad_s2) || !(l->acc_rad_s2 > 0))
    return -1;
  return 0;
}

static double clampd(double x, double lo, double hi) {
  return x < lo ? lo : x > hi ? hi : x;
}

void tn_safety_follower_init(tn_safety_follower *f, const tn_safety_limits *l,
                             double x0) {
  f->x = isfinite(x0) ? clampd(x0, l->min_rad, l->max_rad)
                      : clampd(0.0, l->min_rad, l->max_rad);
  f->v = 0;
}

/* Largest speed towards a point d >= 0 away that can still stop on it (or
 * before it) braking by a * dt per tick: sqrt(2 a d) - a dt / 2 (see the
 * header), but never more than d / dt (no overshoot in one step) and at
 * least min(d / dt, a dt) (from that speed one tick of braking stops). */
static double v_cap(double d, double a, double dt) {
  if (!(d > 0))
    return 0;
  double vs = sqrt(2 * a * d) - 0.5 * a * dt;
  double adt = a * dt;
  if (vs < adt)
    vs = adt;
  double land = d / dt;
  return vs < land ? vs : land;
}

unsigned tn_safety_follower_step(tn_safety_follower *f,
                                 const tn_safety_limits *l, double target,
                                 double target_vel, double dt) {
  const double vmax = l->vel_rad_s * (1 - TN_SAFETY_MARGIN);
  const double a = l->acc_rad_s2 * (1 - TN_SAFETY_MARGIN);
  const double lo = l->min_rad, hi = l->max_rad;
  unsigned flags = 0;
  double x = f->x, v = f->v;
  if (!isfinite(target)) {
    target = x;
    target_vel = 0;
  }
  if (!isfinite(target_vel))
    target_vel = 0;
  if (target < lo || target > hi) {
    flags |= TN_SAFETY_POS;
    target = clampd(target, lo, hi);
    target_vel = 0; /* a clamped target stands still at the limit */
  }
  target_vel = clampd(target_vel, -vmax, vmax);

  /* In the target's moving frame: close the gap to where the target was
   * one tick ago, braking so as not to overshoot it, then add its motion. */
  double e = (target - target_vel * dt) - x;
  double u = e >= 0 ? v_cap(e, a, dt) : -v_cap(-e, a, dt);
  double want = target_vel + u;

  double lo_v = v - a * dt, hi_v = v + a * dt;
  unsigned lo_bit = TN_SAFETY_ACC, hi_bit = TN_SAFETY_ACC;
  if (-vmax > lo_v) {
    lo_v = -vmax;
    lo_bit = TN_SAFETY_VEL;
  }
  if (vmax < hi_v) {
    hi_v = vmax;
    hi_bit = TN_SAFETY_VEL;
  }
  double bl = -v_cap(x - lo, a, dt), bh = v_cap(hi - x, a, dt);
  if (bl > lo_v) {
    lo_v = bl;
    lo_bit = TN_SAFETY_BRAKE;
  }
  if (bh < hi_v) {
    hi_v = bh;
    hi_bit = TN_SAFETY_BRAKE;
  }
  double vn = want;
  if (vn < lo_v) {
    vn = lo_v;
    flags |= lo_bit;
  }
  /* Checked last: should rounding ever make the window empty, the
   * position side (hi_v holds the braking bound) wins. */
  if (vn > hi_v) {
    vn = hi_v;
    flags |= hi_bit;
  }
  double xn = clampd(x + vn * dt, lo, hi);
  f->v = (xn - x) / dt;
  f->x = xn;
  return flags;
}

double tn_safety_stop_point(const tn_safety_follower *f,
                            const tn_safety_limits *l) {
  double d = f->v * fabs(f->v) / (2 * l->acc_rad_s2);
  return clampd(f->x + d, l->min_rad, l->max_rad);
}

double tn_safety_move_time(double d, double vel, double acc) {
  if (!(d > 0))
    return 0;
  if (d <= vel * vel / acc)
    return 2 * sqrt(d / acc);
  return d / vel + vel / acc;
}

long tn_safety_settle_ticks(const tn_safety_limits *l, double dt) {
  /* Brake from full speed, travel the whole range, plus the discrete
   * landing steps and rounding slack. */
  double t = l->vel_rad_s / l->acc_rad_s2 +
             tn_safety_move_time(l->max_rad - l->min_rad, l->vel_rad_s,
                                 l->acc_rad_s2);
  double ticks = t / dt;
  if (ticks > 1e9)
    ticks = 1e9;
  return (long)ceil(ticks) + 8;
}

#define RAD2DEG (180.0 / 3.14159265358979323846)

int tn_safety_limits_streamable(const tn_safety_limits *l, double rate_hz,
                                unsigned *culprit, char *why, size_t n) {
  char dummy[4];
  if (!why || n == 0) {
    why = dummy;
    n = sizeof dummy;
  }
  why[0] = '\0';
  unsigned blame = 0;
  if (tn_safety_limits_check(l)) {
    blame = TN_SAFETY_POS;
    snprintf(why, n,
             "limits need finite min <= max and velocity and acceleration "
             "> 0");
  } else if (!isfinite(rate_hz) || !(rate_hz > 0)) {
    snprintf(why, n, "the stream rate must be finite and > 0 Hz, not %g",
             rate_hz);
  } else {
    double dt = 1 / rate_hz;
    /* tn_safety_settle_ticks in seconds, without its cap of 1e9 ticks, so
     * the message says how long it really would be. */
    double t = l->vel_rad_s / l->acc_rad_s2 +
               tn_safety_move_time(l->max_rad - l->min_rad, l->vel_rad_s,
                                   l->acc_rad_s2);
    double settle = (ceil(t / dt) + 8) * dt;
    if (!(settle <= TN_SAFETY_MAX_SETTLE_S)) {
      /* Blame the term that dominates: crossing the range at full speed
       * (velocity), or getting to and from speed (acceleration). */
      double range = l->max_rad - l->min_rad;
      double cross = range / l->vel_rad_s;
      double speed = 2 * l->vel_rad_s / l->acc_rad_s2;
      double tri = 2 * sqrt(range / l->acc_rad_s2);
      double ramp = speed < tri ? speed : tri;
      double ticks = 8 * dt;
      if (ticks > cross && ticks > ramp)
        blame = 0;
      else
        blame = cross >= ramp ? TN_SAFETY_VEL : TN_SAFETY_ACC;
      snprintf(why, n,
               "settling from full speed across its range takes %.3g s at "
               "%g Hz (vel %.3g rad/s = %.3g deg/s, acc %.3g rad/s^2 = %.3g "
               "deg/s^2, range %.3g deg); at most %g s can be streamed",
               settle, rate_hz, l->vel_rad_s, l->vel_rad_s * RAD2DEG,
               l->acc_rad_s2, l->acc_rad_s2 * RAD2DEG, range * RAD2DEG,
               TN_SAFETY_MAX_SETTLE_S);
    } else {
      if (culprit)
        *culprit = 0;
      return 0;
    }
  }
  if (culprit)
    *culprit = blame;
  return TN_EINVAL;
}
