/* CLOCK_MONOTONIC and the manual test clock. */
#include "core/clock.h"

#include "core/err.h"

#include <errno.h>
#include <time.h>

tn_ns tn_clock_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (tn_ns)ts.tv_sec * TN_NS_PER_S + ts.tv_nsec;
}

int tn_clock_sleep_until(tn_ns deadline, volatile int *stop) {
  struct timespec ts = {.tv_sec = (time_t)(deadline / TN_NS_PER_S),
                        .tv_nsec = (long)(deadline % TN_NS_PER_S)};
  for (;;) {
    int rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
    if (rc == 0)
      return 0;
    if (rc != EINTR)
      return TN_EINVAL;
    if (stop && *stop)
      return TN_EINTR;
  }
}

static tn_ns sys_now(void *user) {
  (void)user;
  return tn_clock_now();
}
static int sys_sleep(void *user, tn_ns deadline) {
  (void)user;
  return tn_clock_sleep_until(deadline, NULL);
}
static const tn_clock system_clock = {sys_now, sys_sleep, NULL};

const tn_clock *tn_clock_system(void) { return &system_clock; }

static tn_ns manual_now(void *user) { return ((tn_clock_manual *)user)->t; }
static int manual_sleep(void *user, tn_ns deadline) {
  tn_clock_manual *c = user;
  if (deadline > c->t)
    c->t = deadline;
  return 0;
}

void tn_clock_manual_init(tn_clock_manual *c, tn_ns start) {
  c->clock.now = manual_now;
  c->clock.sleep_until = manual_sleep;
  c->clock.user = c;
  c->t = start;
}

void tn_clock_manual_advance(tn_clock_manual *c, tn_ns dt) { c->t += dt; }
