/* Hex byte vectors for the protocol codec suites (header-only, static
 * inline, so each test_*.c stays one executable): "FF FF FD 00" to bytes
 * with a failing assertion on a bad digit, and the encoder check that an
 * output equals a vector exactly, length included. Not a general parser:
 * vectors are trusted test text and the caller's buffer must fit them. */
#ifndef TN_TEST_TESTHEX_H
#define TN_TEST_TESTHEX_H

#include "testutil.h"

#include <stdio.h>
#include <string.h>

/* "FF FF FD 00" -> bytes; returns the count. */
static inline size_t tn_test_hex(const char *s, uint8_t *out) {
  size_t n = 0;
  while (*s) {
    if (*s == ' ') {
      s++;
      continue;
    }
    unsigned v;
    assert_int_equal(sscanf(s, "%2x", &v), 1);
    out[n++] = (uint8_t)v;
    s += 2;
  }
  return n;
}

/* Encoder output must equal the vector exactly, including its length: call
 * writes into `out` (capacity `cap`, both named so by this macro) and the
 * byte after the vector must stay untouched. buf_size bounds vector and
 * output alike. */
#define TN_EXPECT_ENC(call, vec, buf_size)                                     \
  do {                                                                         \
    uint8_t out_[buf_size], exp_[buf_size];                                    \
    memset(out_, 0xAA, sizeof out_);                                           \
    size_t n_ = tn_test_hex(vec, exp_);                                        \
    uint8_t *out = out_;                                                       \
    size_t cap = sizeof out_;                                                  \
    int r_ = (call);                                                           \
    assert_int_equal(r_, (int)n_);                                             \
    assert_memory_equal(out_, exp_, n_);                                       \
    assert_int_equal(out_[n_], 0xAA);                                          \
    (void)out;                                                                 \
    (void)cap;                                                                 \
  } while (0)

#endif
