/* Fixture helpers for the driver suites (test_drv_*.c) that talk to a
 * responder over a hwtest pty: open a tn_dev on the pty with key/value
 * options, wait for bytes to reach the device side, compare them with a hex
 * vector, and check that exactly one error kind was counted. Header-only
 * (static inline, prefix hwfx_ like simclient.h's sc_) because those suites
 * include hwtest.c themselves. It plays no device and knows no protocol:
 * that stays in each suite. */
#ifndef TN_TEST_HWTEST_DEV_H
#define TN_TEST_HWTEST_DEV_H

#include "hwtest.h"
#include "testutil.h"

#include "core/clock.h"
#include "core/err.h"
#include "hw/device.h"

#include <stdio.h>
#include <string.h>

typedef struct hwfx {
  tn_hwtest_pty *p;
  tn_hw_device_config cfg;
  tn_hw_option opts[8];
  tn_dev *d;
  char msg[256];
} hwfx;

/* The reply margin (timeout_ms) fixtures give a driver unless the test
 * names one: the drivers' default (3 ms beyond wire time) is for a device
 * on a wire, and a responder thread on a loaded 2-core machine may wait
 * longer than that for a CPU. Tests about the margin itself name theirs. */
#define HWFX_MARGIN_MS "40"

/* With f->p open and its responder started: open driver `driver` as device
 * `name` on the pty with options kv[0]=kv[1], ... (n_kv pairs, at most 7,
 * kv must outlive the device; timeout_ms is HWFX_MARGIN_MS unless kv says)
 * and assert the open returns want (printing the driver's message when it
 * does not). */
static inline void hwfx_open_dev(hwfx *f, const char *name, const char *driver,
                                 const char *const *kv, int n_kv,
                                 const tn_dev_channel *ch, int n_ch, int want) {
  int margin = 0;
  for (int i = 0; i < n_kv; i++) {
    f->opts[i] = (tn_hw_option){kv[2 * i], kv[2 * i + 1]};
    margin |= strcmp(kv[2 * i], "timeout_ms") == 0;
  }
  if (!margin)
    f->opts[n_kv++] = (tn_hw_option){"timeout_ms", HWFX_MARGIN_MS};
  f->cfg = (tn_hw_device_config){.name = name,
                                 .driver = driver,
                                 .uri = f->p->uri,
                                 .options = f->opts,
                                 .n_options = n_kv};
  int rc = tn_dev_open(&f->cfg, ch, n_ch, &f->d, f->msg, sizeof f->msg);
  if (rc != want)
    fprintf(stderr, "open: %s (%s)\n", tn_strerror(rc), f->msg);
  assert_int_equal(rc, want);
}

static inline void hwfx_close(hwfx *f) {
  tn_dev_close(f->d);
  tn_hwtest_pty_close(f->p);
}

/* Wait (2 s at most) until the device side has received n bytes; copies up
 * to cap of them into buf and returns the count. Writes without a reply
 * give no other sign of arrival, so this pings ID 1 meanwhile: a ping is
 * answered only after everything before it was processed. */
static inline size_t hwfx_wait_rx(hwfx *f, uint8_t *buf, size_t cap, size_t n) {
  tn_ns end = tn_clock_now() + 2 * TN_NS_PER_S;
  size_t got;
  while ((got = tn_hwtest_received(f->p, buf, cap)) < n &&
         tn_clock_now() < end) {
    tn_dev_info info;
    tn_dev_ping(f->d, 1, &info);
  }
  return got;
}

/* The device side's first bytes must be exactly the hex vector. */
static inline void hwfx_expect_wire(hwfx *f, const char *hexs) {
  uint8_t want[256], got[1024];
  int n = tn_hwtest_hex(hexs, want, sizeof want);
  assert_true(n > 0);
  size_t k = hwfx_wait_rx(f, got, sizeof got, (size_t)n);
  assert_true(k >= (size_t)n);
  assert_memory_equal(got, want, (size_t)n);
}

/* The device's error counters show one error of kind `kind` and none else. */
static inline void hwfx_expect_one_err(hwfx *f, int kind) {
  tn_dev_stats st;
  tn_dev_stats_get(f->d, &st);
  assert_int_equal(st.err[kind], 1);
  for (int k = 0; k < TN_DEV_ERR_COUNT; k++)
    if (k != kind)
      assert_int_equal(st.err[k], 0);
}

#endif
