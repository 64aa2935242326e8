/* The servo dynamics model (see servo.h). The profile generator is the
 * discrete form of "go as fast as you may and still stop at the goal": the
 * velocity wanted is min(v_max, sqrt(2 a |e|)), reached at no more than a per
 * step. It does not plan jerk-limited (S-curve) profiles, which no protocol
 * tendon speaks can ask for. */
#include "sim/servo.h"

#include "core/err.h"

#include <math.h>

void tn_sim_servo_params_init(tn_sim_servo_params *p, double min, double max,
                              double initial) {
  *p = (tn_sim_servo_params){.min = min, .max = max, .initial = initial};
}

static double clampd(double v, double lo, double hi) {
  return v < lo ? lo : v > hi ? hi : v;
}

int tn_sim_servo_init(tn_sim_servo *s, const tn_sim_servo_params *p, tn_ns t0) {
  if (!(p->min < p->max) || p->max_vel < 0 || p->max_acc < 0 ||
      p->tau_s < 0 || p->deadband < 0 || p->quantum < 0 || p->period_s < 0 ||
      p->step_s < 0)
    return TN_EINVAL;
  s->p = *p;
  double step = p->step_s > 0 && p->step_s < 1e-3 ? p->step_s : 1e-3;
  s->step_ns = (tn_ns)llround(step * 1e9);
  if (s->step_ns < 1)
    s->step_ns = 1;
  s->t = t0 - t0 % s->step_ns;
  double x = clampd(p->initial, p->min, p->max);
  s->goal = s->commanded = s->ref = s->pos = x;
  s->ref_vel = s->vel = 0;
  s->apply_at = -1;
  s->enabled = 1;
  s->stalled = 0;
  return 0;
}

static void profile_step(tn_sim_servo *s, double dt) {
  double e = s->goal - s->ref;
  double vmax = s->p.max_vel > 0 ? s->p.max_vel : (double)INFINITY;
  double a = s->p.max_acc;
  if (e == 0 && s->ref_vel == 0)
    return;
  if (isinf(vmax) && a == 0) {
    s->ref = s->goal;
    s->ref_vel = 0;
    return;
  }
  double dir = e > 0 ? 1 : e < 0 ? -1 : 0;
  double v_new;
  if (a > 0) {
    /* The end-of-step velocity from which braking at a still stops exactly
     * at the goal, counting the distance this step covers (trapezoidal
     * integration): v'^2 = 2 a (|e| - (|v| + v') dt / 2). */
    double v0 = s->ref_vel * dir;
    double rem = fabs(e) - 0.5 * v0 * dt;
    double v_brake =
        rem > 0 ? 0.5 * (-a * dt + sqrt(a * a * dt * dt + 8 * a * rem)) : 0;
    double v_des = dir * fmin(vmax, v_brake);
    double dv = clampd(v_des - s->ref_vel, -a * dt, a * dt);
    v_new = s->ref_vel + dv;
  } else {
    v_new = dir * fmin(vmax, fabs(e) / dt);
  }
  double next = s->ref + 0.5 * (s->ref_vel + v_new) * dt;
  double e_next = s->goal - next;
  /* Crossing the goal, or closer than one step's worth of braking: arrive.
   * This is what ends the sqrt tail, which would otherwise creep. */
  if ((e_next * e <= 0) || (a > 0 && fabs(e_next) <= 0.5 * a * dt * dt) ||
      fabs(e_next) < 1e-9) {
    s->ref = s->goal;
    s->ref_vel = 0;
  } else {
    s->ref = next;
    s->ref_vel = v_new;
  }
}

static void one_step(tn_sim_servo *s) {
  double dt = (double)s->step_ns * 1e-9;
  if (s->apply_at >= 0 && s->apply_at <= s->t) {
    if (s->enabled)
      s->goal = s->commanded;
    s->apply_at = -1;
  }
  double prev = s->pos;
  if (s->enabled) {
    profile_step(s, dt);
    if (!s->stalled) {
      if (s->p.tau_s > 0)
        s->pos += (s->ref - s->pos) * (1 - exp(-dt / s->p.tau_s));
      else
        s->pos = s->ref;
      s->pos = clampd(s->pos, s->p.min, s->p.max);
    }
  }
  s->vel = (s->pos - prev) / dt;
  s->t += s->step_ns;
}

void tn_sim_servo_step(tn_sim_servo *s, tn_ns t) {
  while (s->t + s->step_ns <= t)
    one_step(s);
}

double tn_sim_servo_set_target(tn_sim_servo *s, tn_ns t, double target) {
  tn_sim_servo_step(s, t);
  double q = target;
  if (s->p.quantum > 0)
    q = round(q / s->p.quantum) * s->p.quantum;
  q = clampd(q, s->p.min, s->p.max);
  double base = s->apply_at >= 0 ? s->commanded : s->goal;
  if (s->p.deadband > 0 && fabs(q - base) < s->p.deadband)
    return base;
  s->commanded = q;
  if (s->p.period_s > 0) {
    tn_ns per = (tn_ns)llround(s->p.period_s * 1e9);
    tn_ns k = (t + per - 1) / per;
    s->apply_at = k * per;
  } else {
    s->apply_at = s->t;
  }
  return q;
}

void tn_sim_servo_set_limits(tn_sim_servo *s, tn_ns t, double max_vel,
                             double max_acc) {
  tn_sim_servo_step(s, t);
  s->p.max_vel = max_vel > 0 ? max_vel : 0;
  s->p.max_acc = max_acc > 0 ? max_acc : 0;
}

void tn_sim_servo_set_enabled(tn_sim_servo *s, tn_ns t, int on) {
  tn_sim_servo_step(s, t);
  on = on != 0;
  if (on == s->enabled)
    return;
  s->enabled = on;
  s->goal = s->commanded = s->ref = s->pos;
  s->ref_vel = 0;
  s->apply_at = -1;
}

void tn_sim_servo_place(tn_sim_servo *s, double pos) {
  double x = clampd(pos, s->p.min, s->p.max);
  s->p.initial = x;
  s->goal = s->commanded = s->ref = s->pos = x;
  s->ref_vel = s->vel = 0;
  s->apply_at = -1;
}

void tn_sim_servo_stop(tn_sim_servo *s, tn_ns t) {
  tn_sim_servo_step(s, t);
  s->goal = s->commanded = s->ref = s->pos;
  s->ref_vel = s->vel = 0;
  s->apply_at = -1;
}

void tn_sim_servo_set_stalled(tn_sim_servo *s, tn_ns t, int stalled) {
  tn_sim_servo_step(s, t);
  s->stalled = stalled != 0;
  if (s->stalled)
    s->vel = 0;
}

int tn_sim_servo_moving(const tn_sim_servo *s) {
  if (s->apply_at >= 0 || s->ref != s->goal || s->ref_vel != 0)
    return 1;
  if (s->stalled)
    return 0;
  return fabs(s->pos - s->ref) > 0.5;
}
