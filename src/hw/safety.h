/* The safety limiter at the streamer's output: a per-tick follower that moves
 * one joint towards whatever target it is given while never leaving its
 * position range, never exceeding its velocity limit and never changing
 * velocity by more than acc * dt per tick, braking early enough that it can
 * always stop before a position limit. The streamer runs every commanded
 * angle through it, whatever the trajectory says, so a bad clip, a loop
 * seam, a soft start from a strange pose or a stop request can never make a
 * joint jump.
 *
 * Guarantee (for limits > 0 and a constant dt from the first step): every
 * output x_k lies in [min, max], |x_k - x_{k-1}| <= vel * dt and
 * |x_k - 2 x_{k-1} + x_{k-2}| <= acc * dt^2 (up to rounding in double,
 * which the follower absorbs with a relative margin of TN_SAFETY_MARGIN).
 * The braking rule is exact in discrete time: v_stop(d) = sqrt(2 a d) -
 * a dt / 2 is the largest speed from which steps shrinking by a dt each tick
 * cover at most d, and taking it at one tick leaves exactly v_stop - a dt
 * allowed at the next, so the three bounds never conflict.
 *
 * What it deliberately does not do: timing, devices, allocation; it is
 * plain arithmetic on caller-owned state (one tn_safety_follower per joint,
 * not shared between threads). */
#ifndef TN_HW_SAFETY_H
#define TN_HW_SAFETY_H

#include <stddef.h>

/* A joint's limits, SI units. vel and acc must be > 0 and finite;
 * min <= max. */
typedef struct tn_safety_limits {
  double min_rad, max_rad;
  double vel_rad_s;
  double acc_rad_s2;
} tn_safety_limits;

/* Relative shrink of vel and acc so rounding cannot push a difference past
 * the configured limit. */
#define TN_SAFETY_MARGIN 1e-9

typedef struct tn_safety_follower {
  double x; /* last output, rad */
  double v; /* last output velocity (x - x_prev) / dt, rad/s */
} tn_safety_follower;

/* What a step had to do (bits of the return of tn_safety_follower_step). */
enum {
  TN_SAFETY_POS = 1u << 0,   /* the target was outside [min, max] */
  TN_SAFETY_VEL = 1u << 1,   /* the velocity limit bit */
  TN_SAFETY_ACC = 1u << 2,   /* the acceleration limit bit */
  TN_SAFETY_BRAKE = 1u << 3, /* braking for a position limit bit */
};

/* 0 when l is usable (min <= max, all finite, vel and acc > 0), else -1. */
int tn_safety_limits_check(const tn_safety_limits *l);

/* Longest a joint may take to settle from anywhere: brake from full speed,
 * then cross its whole range (tn_safety_settle_ticks at the stream's rate,
 * which is also what the streamer allows a stop). Ten minutes: a stop that
 * may take longer is not a stop, and a soft start (at most about 1.5 times
 * this) that long is not a show. 1 deg/s over 360 deg (6 min) still
 * passes; 1e-9 deg/s, or an acceleration of 1e-9 deg/s^2, does not. */
#define TN_SAFETY_MAX_SETTLE_S 600.0

/* Whether a joint with limits l can be streamed at rate_hz: l passes
 * tn_safety_limits_check, rate_hz is finite and > 0, and the settle time
 * (tn_safety_settle_ticks(l, 1 / rate_hz) ticks) is at most
 * TN_SAFETY_MAX_SETTLE_S. The one rule for `tendon rig check` and the
 * streamer, so a rig the checker passes is never refused at play and a rig
 * that would make play wait forever is refused before it starts.
 * Returns 0, or TN_EINVAL with a one-line reason in why (SI units with
 * degrees beside them; may be NULL) and in *culprit (may be NULL) the limit
 * to blame: TN_SAFETY_VEL (too slow to cross the range), TN_SAFETY_ACC
 * (too little acceleration to reach or leave speed), TN_SAFETY_POS (the
 * limits themselves are unusable), or 0 (the rate: too few ticks). */
int tn_safety_limits_streamable(const tn_safety_limits *l, double rate_hz,
                                unsigned *culprit, char *why, size_t why_size);

/* Start at x0 (clamped into [min, max]) at rest. */
void tn_safety_follower_init(tn_safety_follower *f, const tn_safety_limits *l,
                             double x0);

/* One tick of length dt > 0 towards target, which moves at about
 * target_vel (rad/s; 0 for a fixed target: the follower then stops on it
 * exactly). Non-finite targets hold the present position. Updates f and
 * returns TN_SAFETY_* bits of the limits that acted (0: the target was
 * reached as asked). */
unsigned tn_safety_follower_step(tn_safety_follower *f,
                                 const tn_safety_limits *l, double target,
                                 double target_vel, double dt);

/* Where a joint moving at v comes to rest braking at acc (x + sign(v) *
 * v^2 / (2 acc)), clamped into [min, max]. */
double tn_safety_stop_point(const tn_safety_follower *f,
                            const tn_safety_limits *l);

/* Shortest rest-to-rest time over distance d >= 0 under vel and acc
 * (trapezoid or triangle profile), seconds. */
double tn_safety_move_time(double d, double vel, double acc);

/* An upper bound on the ticks of length dt the follower needs to come to
 * rest on a fixed target inside the limits from any state it can be in. */
long tn_safety_settle_ticks(const tn_safety_limits *l, double dt);

#endif
