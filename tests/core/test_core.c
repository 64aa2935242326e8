/* Core: error table, diagnostics, allocation hooks, log sink, clock, traj. */
#include "testutil.h"

#include "core/alloc.h"
#include "core/clock.h"
#include "core/diag.h"
#include "core/err.h"
#include "core/log.h"
#include "core/traj.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void test_err_table(void **state) {
  (void)state;
  assert_string_equal(tn_err_name(TN_ENOMEM), "NOMEM");
  assert_string_equal(tn_strerror(TN_ENOMEM), "out of memory");
  assert_string_equal(tn_err_name(0), "OK");
  assert_string_equal(tn_err_name(-9999), "UNKNOWN");
  /* Every code in the table has a distinct name and a non-default message. */
  int codes[] = {
#define C(n, c, m) c,
      TN_ERRNO_MAP(C)
#undef C
  };
  size_t n = sizeof codes / sizeof codes[0];
  for (size_t i = 0; i < n; i++) {
    assert_true(codes[i] < 0);
    assert_string_not_equal(tn_strerror(codes[i]), "unknown error");
    for (size_t k = i + 1; k < n; k++) {
      assert_int_not_equal(codes[i], codes[k]);
      assert_string_not_equal(tn_err_name(codes[i]), tn_err_name(codes[k]));
    }
  }
}

static void test_diag_format(void **state) {
  (void)state;
  tn_diag d;
  tn_diag_init(&d);
  tn_diag_error(&d, "a.bvh", 3, 7, "expected '%s'", "{");
  tn_diag_add(&d, TN_DIAG_WARNING, "a.bvh", 9, 0, "extra line");
  assert_int_equal(d.n, 2);
  assert_int_equal(d.n_errors, 1);
  assert_int_equal(d.n_warnings, 1);
  char buf[128];
  tn_diag_format(&d.msgs[0], buf, sizeof buf);
  assert_string_equal(buf, "a.bvh:3:7: error: expected '{'");
  tn_diag_format(&d.msgs[1], buf, sizeof buf);
  assert_string_equal(buf, "a.bvh:9: warning: extra line");
  tn_diag_free(&d);
  assert_int_equal(d.n, 0);
  tn_diag_error(NULL, "x", 1, 1, "ignored"); /* NULL diag is allowed */
}

static void test_diag_cap_and_locate(void **state) {
  (void)state;
  tn_diag d;
  tn_diag_init(&d);
  d.max_msgs = 3;
  for (int i = 0; i < 5; i++)
    tn_diag_error(&d, "p", i + 1, 1, "e%d", i);
  assert_int_equal(d.n, 3);
  assert_int_equal(d.n_errors, 5);
  assert_int_equal(d.n_dropped, 2);
  tn_diag_free(&d);
  const char *txt = "ab\r\ncd\nefg";
  int line, col;
  tn_diag_locate(txt, strlen(txt), 8, &line, &col); /* 'f' */
  assert_int_equal(line, 3);
  assert_int_equal(col, 2);
  tn_diag_locate(txt, strlen(txt), 0, &line, &col);
  assert_int_equal(line, 1);
  assert_int_equal(col, 1);
}

static void test_alloc_fail_after(void **state) {
  (void)state;
  tn_alloc_fail_after(2);
  void *a = tn_malloc(8), *b = tn_malloc(8), *c = tn_malloc(8);
  assert_non_null(a);
  assert_non_null(b);
  assert_null(c);
  tn_alloc_fail_after(-1);
  c = tn_malloc(8);
  assert_non_null(c);
  tn_free(a);
  tn_free(b);
  tn_free(c);
  size_t out;
  assert_int_equal(tn_mul_size((size_t)-1, 2, &out), TN_EOVERFLOW);
  assert_null(tn_calloc((size_t)-1 / 2, 4));
}

/* Every allocation inside tn_traj_new can fail without leaking or crashing
 * (ASan checks the leaks); the count of allocations is found by running it. */
static void test_traj_alloc_failures(void **state) {
  (void)state;
  const char *names[] = {"a", "b", "c"};
  int failures = 0;
  for (long k = 0; k < 50; k++) {
    tn_traj *t = NULL;
    tn_alloc_fail_after(k);
    int rc = tn_traj_new(&t, 3, 10, 0.02, names);
    tn_alloc_fail_after(-1);
    if (rc == 0) {
      assert_non_null(t);
      tn_traj_free(t);
      break;
    }
    assert_int_equal(rc, TN_ENOMEM);
    assert_null(t);
    failures++;
  }
  assert_int_equal(failures, 6); /* struct, names, pos, 3 strings */
}

static int log_calls;
static char log_last[128];
static void sink(void *user, tn_log_level lv, const char *tag, const char *msg) {
  (void)user;
  log_calls++;
  snprintf(log_last, sizeof log_last, "%d %s %s", (int)lv, tag, msg);
}

static void test_log_sink(void **state) {
  (void)state;
  tn_log(TN_LOG_ERROR, "t", "dropped without sink");
  assert_int_equal(log_calls, 0);
  tn_log_set_sink(sink, NULL);
  tn_log_set_level(TN_LOG_WARN);
  tn_log(TN_LOG_WARN, "link.serial", "n=%d", 3);
  tn_log(TN_LOG_DEBUG, "link.serial", "too verbose");
  assert_int_equal(log_calls, 1);
  assert_string_equal(log_last, "1 link.serial n=3");
  tn_log_set_sink(NULL, NULL);
}

static void test_clock(void **state) {
  (void)state;
  tn_ns a = tn_clock_now();
  assert_int_equal(tn_clock_sleep_until(a + 2 * TN_NS_PER_MS, NULL), 0);
  tn_ns b = tn_clock_now();
  assert_true(b - a >= 2 * TN_NS_PER_MS);
  tn_clock_manual m;
  tn_clock_manual_init(&m, 100);
  assert_int_equal(m.clock.now(m.clock.user), 100);
  m.clock.sleep_until(m.clock.user, 5000);
  assert_int_equal(m.clock.now(m.clock.user), 5000);
  tn_clock_manual_advance(&m, 10);
  assert_int_equal(m.clock.now(m.clock.user), 5010);
}

static void test_traj(void **state) {
  (void)state;
  const char *names[] = {"pan", "tilt"};
  tn_traj *t;
  assert_int_equal(tn_traj_new(&t, 2, 3, 0.5, names), 0);
  assert_int_equal(tn_traj_find(t, "tilt"), 1);
  assert_int_equal(tn_traj_find(t, "roll"), TN_ENOENT);
  assert_true(fabs(tn_traj_duration(t) - 1.0) < 1e-12);
  tn_traj_set(t, 0, 0, 0.0);
  tn_traj_set(t, 1, 0, 1.0);
  tn_traj_set(t, 2, 0, 3.0);
  double out[2];
  tn_traj_sample(t, 0.75, out); /* halfway between frames 1 and 2 */
  assert_true(fabs(out[0] - 2.0) < 1e-12);
  tn_traj_sample(t, 9.0, out); /* clamped to the end */
  assert_true(fabs(out[0] - 3.0) < 1e-12);
  tn_traj_sample(t, -1.0, out);
  assert_true(fabs(out[0]) < 1e-12);
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  tn_traj_set(t, 1, 1, M_PI / 2);
  assert_int_equal(tn_traj_write_csv(t, f), 0);
  fclose(f);
  assert_string_equal(buf, "time,pan,tilt\n"
                           "0.000000,0.0000,0.0000\n"
                           "0.500000,57.2958,90.0000\n"
                           "1.000000,171.8873,0.0000\n");
  free(buf);
  tn_traj_free(t);
  assert_int_equal(tn_traj_new(&t, 0, 3, 0.5, NULL), TN_EINVAL);
  assert_int_equal(tn_traj_new(&t, 2, 3, 0.0, NULL), TN_EINVAL);
  tn_traj_free(NULL);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_err_table),
      cmocka_unit_test(test_diag_format),
      cmocka_unit_test(test_diag_cap_and_locate),
      cmocka_unit_test(test_alloc_fail_after),
      cmocka_unit_test(test_traj_alloc_failures),
      cmocka_unit_test(test_log_sink),
      cmocka_unit_test(test_clock),
      cmocka_unit_test(test_traj),
  };
  return cmocka_run_group_tests_name("core", tests, NULL, NULL);
}
