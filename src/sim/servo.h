/* The simulated servo: one channel's physical motion, in the device's own
 * units (Maestro quarter-microseconds, Dynamixel ticks, ...), driven by the
 * time the caller injects. There is no wall clock and no randomness in here:
 * the same commands at the same times give the same positions, bit for bit.
 *
 * The chain per channel is
 *   command -> quantise -> (PWM: wait for the next period boundary)
 *           -> deadband -> velocity/acceleration-limited profile
 *           -> first-order lag -> mechanical end stops -> position
 * integrated with a fixed step (default 1 ms, never coarser). A stalled servo
 * (fault injection) keeps its position whatever it is told.
 *
 * What it deliberately does not do: torque, load or thermal dynamics; the
 * emulators fake the error bits those would raise. A tn_sim_servo is plain
 * data owned by its emulator and is not thread-safe. */
#ifndef TN_SIM_SERVO_H
#define TN_SIM_SERVO_H

#include "core/clock.h"

typedef struct tn_sim_servo_params {
  double min, max;    /* mechanical end stops, device units (min < max) */
  double max_vel;     /* device units per second; 0 = unlimited */
  double max_acc;     /* device units per second squared; 0 = unlimited */
  double tau_s;       /* first-order lag time constant; 0 = none */
  double deadband;    /* targets closer than this to the current goal are
                         ignored (device units); 0 = none */
  double quantum;     /* command resolution (device units); 0 = continuous */
  double period_s;    /* PWM frame period: a new target takes effect at the
                         next multiple of it; 0 = immediately (bus servos) */
  double step_s;      /* integration step; 0 means 1 ms; capped at 1 ms */
  double initial;     /* position at t = 0 */
} tn_sim_servo_params;

typedef struct tn_sim_servo {
  tn_sim_servo_params p;
  tn_ns t;          /* time integrated up to (a multiple of the step) */
  tn_ns step_ns;
  double goal;      /* the target the profile is heading to (after deadband) */
  double commanded; /* last quantised command, before the period boundary */
  tn_ns apply_at;   /* when `commanded` becomes the goal; -1 when none */
  double ref, ref_vel; /* profile generator output */
  double pos, vel;     /* physical position and velocity after the lag */
  int enabled;         /* torque on: 0 holds nothing and the shaft stays put */
  int stalled;         /* blocked by an obstacle: position frozen */
} tn_sim_servo;

/* Default parameters: range [min, max], start at `initial`, everything else
 * unlimited/off, step 1 ms. */
void tn_sim_servo_params_init(tn_sim_servo_params *p, double min, double max,
                              double initial);

/* Initialise a servo at time t0 with torque on. Returns 0, or TN_EINVAL when
 * the parameters are inconsistent (min >= max, negative limits). */
int tn_sim_servo_init(tn_sim_servo *s, const tn_sim_servo_params *p, tn_ns t0);

/* Integrate up to time t (no-op when t is not after the servo's time). */
void tn_sim_servo_step(tn_sim_servo *s, tn_ns t);

/* Command a new target at time t (the servo is first stepped to t). The
 * target is quantised and clamped to the end stops; returns the value
 * actually commanded. */
double tn_sim_servo_set_target(tn_sim_servo *s, tn_ns t, double target);

/* Change the profile limits (the device's own speed/acceleration settings);
 * takes effect from time t. 0 = unlimited. */
void tn_sim_servo_set_limits(tn_sim_servo *s, tn_ns t, double max_vel,
                             double max_acc);

/* Torque on/off at time t. Turning torque off stops the shaft where it is
 * (the model has no gravity) and makes the goal follow the shaft; turning it
 * on holds the present position until a new target arrives. */
void tn_sim_servo_set_enabled(tn_sim_servo *s, tn_ns t, int on);

/* Put the shaft at pos (clamped to the end stops), at rest, with no motion
 * pending and every setting kept: where it happens to be at power-on. */
void tn_sim_servo_place(tn_sim_servo *s, double pos);

/* Stop at time t where the shaft is, at once (no braking ramp), torque
 * unchanged: a "stop now" command or a watchdog's stop. */
void tn_sim_servo_stop(tn_sim_servo *s, tn_ns t);

/* Stall at time t: the shaft stops where it is and stays until un-stalled. */
void tn_sim_servo_set_stalled(tn_sim_servo *s, tn_ns t, int stalled);

/* 1 while the profile or the lag has not settled on the goal. */
int tn_sim_servo_moving(const tn_sim_servo *s);

#endif
