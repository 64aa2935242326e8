/* Monotonic time in nanoseconds, and an injectable clock so that tests and
 * the simulator can run time without sleeping. tn_ns is signed so that
 * differences are natural; 2^63 ns is 292 years. */
#ifndef TN_CORE_CLOCK_H
#define TN_CORE_CLOCK_H

#include <stdint.h>

typedef int64_t tn_ns;

#define TN_NS_PER_S INT64_C(1000000000)
#define TN_NS_PER_MS INT64_C(1000000)
#define TN_NS_PER_US INT64_C(1000)

/* CLOCK_MONOTONIC now. Thread-safe. */
tn_ns tn_clock_now(void);
/* Sleep until the absolute CLOCK_MONOTONIC time `deadline` (retrying EINTR
 * unless *stop becomes non-zero; stop may be NULL). Returns 0, or TN_EINTR when
 * stopped early. */
int tn_clock_sleep_until(tn_ns deadline, volatile int *stop);

/* A clock object: the system clock or a test's own. Shared read-only. */
typedef struct tn_clock {
  tn_ns (*now)(void *user);
  /* Block until now() >= deadline; 0 or a negative TN_E code. */
  int (*sleep_until)(void *user, tn_ns deadline);
  void *user;
} tn_clock;

/* The process-wide CLOCK_MONOTONIC clock. */
const tn_clock *tn_clock_system(void);

/* A manual clock for tests: time advances only when sleep_until is called
 * (it jumps to the deadline) or by tn_clock_manual_advance. */
typedef struct tn_clock_manual {
  tn_clock clock;
  tn_ns t;
} tn_clock_manual;
void tn_clock_manual_init(tn_clock_manual *c, tn_ns start);
void tn_clock_manual_advance(tn_clock_manual *c, tn_ns dt);

static inline double tn_ns_to_s(tn_ns t) { return (double)t * 1e-9; }
static inline tn_ns tn_s_to_ns(double s) { return (tn_ns)(s * 1e9); }

#endif
