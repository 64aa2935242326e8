/* SSC-32 tests: vectors S1..S11 of shared/protocols/ssc32.md byte for byte,
 * the reply decoders with their faults, and the driver over a pty against a
 * responder playing the board (line parser, QP, Q, VER). */
#include "hwtest.c"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/ssc32_proto.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void expect_line(int n, const char *got, const char *want,
                        const char *hex) {
  if (n != (int)strlen(want))
    fprintf(stderr, "got %d bytes, expected '%s'\n", n, want);
  assert_int_equal(n, (int)strlen(want));
  assert_memory_equal(got, want, (size_t)n);
  if (hex) {
    uint8_t b[64];
    int k = tn_hwtest_hex(hex, b, sizeof b);
    assert_int_equal(k, n);
    assert_memory_equal(got, b, (size_t)k);
  }
}

static void test_vectors(void **state) {
  (void)state;
  char b[256];
  /* S1 */
  tn_ssc32_move s1 = {5, 1500, 750};
  expect_line(tn_ssc32_group(&s1, 1, 0, 0, b, sizeof b), b, "#5P1500S750\r",
              "23 35 50 31 35 30 30 53 37 35 30 0D");
  /* S2 */
  tn_ssc32_move s2 = {3, 1600, 0};
  expect_line(tn_ssc32_group(&s2, 1, 1000, 0, b, sizeof b), b,
              "#3P1600T1000\r", "23 33 50 31 36 30 30 54 31 30 30 30 0D");
  /* S3 */
  tn_ssc32_move s3[2] = {{5, 1600, 0}, {10, 750, 0}};
  expect_line(tn_ssc32_group(s3, 2, 2500, 1, b, sizeof b), b,
              "#5 P1600 #10 P750 T2500\r",
              "23 35 20 50 31 36 30 30 20 23 31 30 20 50 37 35 30 20 54 32 35 "
              "30 30 0D");
  /* S4 */
  tn_ssc32_move s4[3] = {{5, 1600, 0}, {17, 750, 500}, {2, 2250, 0}};
  expect_line(tn_ssc32_group(s4, 3, 2000, 1, b, sizeof b), b,
              "#5 P1600 #17 P750 S500 #2 P2250 T2000\r", NULL);
  /* S5 */
  tn_ssc32_move s5 = {0, 1500, 0};
  expect_line(tn_ssc32_group(&s5, 1, 1000, 1, b, sizeof b), b,
              "#0 P1500 T1000\r",
              "23 30 20 50 31 35 30 30 20 54 31 30 30 30 0D");
  /* S6 */
  const int och[2] = {3, 4}, hi[2] = {1, 0};
  expect_line(tn_ssc32_outputs(och, hi, 2, b, sizeof b), b, "#3H#4L\r", NULL);
  /* S7 */
  expect_line(tn_ssc32_query_moving(b, sizeof b), b, "Q\r", "51 0D");
  /* S8 */
  const int q5 = 5;
  expect_line(tn_ssc32_query_pulse(&q5, 1, b, sizeof b), b, "QP5\r",
              "51 50 35 0D");
  /* S9 */
  expect_line(tn_ssc32_stop(0, b, sizeof b), b, "STOP0\r",
              "53 54 4F 50 30 0D");
  /* S10 */
  tn_ssc32_move s10 = {0, 0, 0};
  expect_line(tn_ssc32_group(&s10, 1, 0, 0, b, sizeof b), b, "#0P0\r",
              "23 30 50 30 0D");
  /* S11 */
  expect_line(tn_ssc32_version(b, sizeof b), b, "VER\r", "56 45 52 0D");
  /* several queries in one line */
  const int qs[3] = {0, 12, 31};
  expect_line(tn_ssc32_query_pulse(qs, 3, b, sizeof b), b,
              "QP0 QP12 QP31\r", NULL);
}

static void test_encoder_limits(void **state) {
  (void)state;
  char b[256];
  tn_ssc32_move m = {32, 1500, 0};
  assert_int_equal(tn_ssc32_group(&m, 1, 0, 0, b, sizeof b), TN_EINVAL);
  m = (tn_ssc32_move){0, 499, 0};
  assert_int_equal(tn_ssc32_group(&m, 1, 0, 0, b, sizeof b), TN_EINVAL);
  m.pw_us = 2501;
  assert_int_equal(tn_ssc32_group(&m, 1, 0, 0, b, sizeof b), TN_EINVAL);
  m.pw_us = 2500;
  assert_int_equal(tn_ssc32_group(&m, 1, 65536, 0, b, sizeof b), TN_EINVAL);
  assert_int_equal(tn_ssc32_group(&m, 0, 0, 0, b, sizeof b), TN_EINVAL);
  /* "#0P2500\r" is 8 bytes: fits in 8, not in 7 */
  assert_int_equal(tn_ssc32_group(&m, 1, 0, 0, b, 8), 8);
  assert_memory_equal(b, "#0P2500\r", 8);
  assert_int_equal(tn_ssc32_group(&m, 1, 0, 0, b, 7), TN_ELIMIT);
  /* the largest group fits TN_SSC32_MAX_LINE */
  tn_ssc32_move all[32];
  for (int i = 0; i < 32; i++)
    all[i] = (tn_ssc32_move){i, 2500, 65535};
  char big[TN_SSC32_MAX_LINE];
  assert_true(tn_ssc32_group(all, 32, 65535, 1, big, sizeof big) > 0);
}

static void test_decoders(void **state) {
  (void)state;
  int mv = -1;
  /* S7 replies */
  assert_int_equal(tn_ssc32_decode_moving((const unsigned char *)".", 1, &mv),
                   0);
  assert_int_equal(mv, 0);
  assert_int_equal(tn_ssc32_decode_moving((const unsigned char *)"+", 1, &mv),
                   0);
  assert_int_equal(mv, 1);
  assert_int_equal(tn_ssc32_decode_moving((const unsigned char *)"", 0, &mv),
                   TN_ESHORT);
  assert_int_equal(tn_ssc32_decode_moving((const unsigned char *)"..", 2, &mv),
                   TN_ELONG);
  assert_int_equal(tn_ssc32_decode_moving((const unsigned char *)"x", 1, &mv),
                   TN_EPROTO);
  /* S8 reply: 0x96 = 150 -> 1500 us */
  int pw[3] = {0};
  assert_int_equal(tn_ssc32_decode_pulses((const unsigned char *)"\x96", 1, 1,
                                          pw),
                   0);
  assert_int_equal(pw[0], 1500);
  assert_int_equal(tn_ssc32_decode_pulses((const unsigned char *)"\x32\x00\xFA",
                                          3, 3, pw),
                   0);
  assert_int_equal(pw[0], 500);
  assert_int_equal(pw[1], 0); /* pulses off */
  assert_int_equal(pw[2], 2500);
  pw[0] = 7;
  assert_int_equal(tn_ssc32_decode_pulses((const unsigned char *)"\x96", 1, 2,
                                          pw),
                   TN_ESHORT);
  assert_int_equal(tn_ssc32_decode_pulses((const unsigned char *)"\x96\x96", 2,
                                          1, pw),
                   TN_ELONG);
  assert_int_equal(tn_ssc32_decode_pulses((const unsigned char *)"\x96\x31", 2,
                                          2, pw),
                   TN_EPROTO); /* 490 us */
  assert_int_equal(pw[0], 7);
  char v[64];
  assert_int_equal(tn_ssc32_decode_version(
                       (const unsigned char *)"SSC32-V2.50USB\r\n", 16, v,
                       sizeof v),
                   0);
  assert_string_equal(v, "SSC32-V2.50USB");
  assert_int_equal(tn_ssc32_decode_version((const unsigned char *)"\r", 1, v,
                                           sizeof v),
                   TN_ESHORT);
  assert_int_equal(tn_ssc32_decode_version((const unsigned char *)"SSC\x01", 4,
                                           v, sizeof v),
                   TN_EPROTO);
  unsigned char longv[80];
  memset(longv, 'A', sizeof longv);
  assert_int_equal(tn_ssc32_decode_version(longv, sizeof longv, v, sizeof v),
                   TN_ELONG);
}

/* ---- the board's side ------------------------------------------------------ */

typedef struct fake_ssc32 {
  int pw[32];
  int moving;
  int silent;
  int extra; /* append a stray byte to QP replies */
  char last[512];
} fake_ssc32;

static size_t ssc32_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                         size_t cap, size_t *tx_len) {
  fake_ssc32 *f = user;
  const uint8_t *cr = memchr(rx, '\r', n);
  if (!cr)
    return 0;
  size_t len = (size_t)(cr - rx);
  char line[512];
  size_t k = 0;
  for (size_t i = 0; i < len && k < sizeof line - 1; i++)
    if (rx[i] != ' ')
      line[k++] = (char)toupper(rx[i]);
  line[k] = '\0';
  snprintf(f->last, sizeof f->last, "%s", line);
  size_t o = 0;
  if (!strcmp(line, "VER")) {
    const char *v = "SSC32-V2.50USB";
    memcpy(tx, v, strlen(v));
    o = strlen(v);
  } else if (!strcmp(line, "Q")) {
    tx[o++] = f->moving ? '+' : '.';
  } else if (!strncmp(line, "QP", 2)) {
    for (char *s = line; (s = strstr(s, "QP")); s += 2)
      tx[o++] = (uint8_t)((f->pw[atoi(s + 2) % 32] + 5) / 10);
    if (f->extra)
      tx[o++] = 0x96;
  } else if (line[0] == '#') {
    for (char *s = line; (s = strchr(s, '#'));) {
      int ch = (int)strtol(s + 1, &s, 10);
      if (*s == 'P')
        f->pw[ch % 32] = (int)strtol(s + 1, &s, 10);
    }
  }
  if (!f->silent && o <= cap)
    *tx_len = o;
  return len + 1;
}

typedef struct board {
  tn_hwtest_pty *pty;
  fake_ssc32 fake;
  tn_hw_option opt[2];
  tn_hw_device_config cfg;
  tn_dev *dev;
} board;

/* Units are microseconds: 500 us per radian around 1500, limits 900..2100
 * (the second channel reversed). */
static const tn_dev_channel chans[2] = {
    {.id = 5, .zero = 1500, .units_per_rad = 500, .min = 900, .max = 2100},
    {.id = 10, .zero = 1500, .units_per_rad = -500, .min = 900, .max = 2100},
};

static board *board_open(int n_opt, const char *k, const char *v) {
  board *b = calloc(1, sizeof *b);
  b->pty = tn_hwtest_pty_open(115200);
  assert_non_null(b->pty);
  b->opt[0] = (tn_hw_option){"timeout_ms", "40"};
  b->opt[1] = (tn_hw_option){k, v};
  b->cfg = (tn_hw_device_config){.name = "arm", .driver = "ssc32",
                                 .uri = b->pty->uri, .options = b->opt,
                                 .n_options = n_opt};
  assert_int_equal(tn_hwtest_responder_start(b->pty, ssc32_side, &b->fake), 0);
  char msg[256];
  int rc = tn_dev_open(&b->cfg, chans, 2, &b->dev, msg, sizeof msg);
  if (rc)
    fprintf(stderr, "%s\n", msg);
  assert_int_equal(rc, 0);
  return b;
}

static void board_close(board *b) {
  tn_dev_close(b->dev);
  tn_hwtest_pty_close(b->pty);
  free(b);
}

static void expect_sent(board *b, const char *want) {
  char got[512] = "";
  size_t n = tn_hwtest_wait_received(b->pty, strlen(want), 2000);
  tn_hwtest_received(b->pty, (uint8_t *)got, sizeof got - 1);
  if (n != strlen(want) || memcmp(got, want, strlen(want)))
    fprintf(stderr, "sent %zu '%.*s', expected '%s'\n", n, (int)n, got, want);
  assert_int_equal(n, strlen(want));
  assert_memory_equal(got, want, strlen(want));
  tn_hwtest_received_clear(b->pty);
}

static void test_driver_group_move(void **state) {
  (void)state;
  board *b = board_open(1, NULL, NULL);
  assert_true(tn_dev_caps(b->dev) & TN_DEV_CAP_MOVE_TIME);
  assert_false(tn_dev_caps(b->dev) & TN_DEV_CAP_READ_POS);
  /* 0.2 rad -> 1600 us on ch 5; reversed ch 10: 1500 - 100 = 1400 */
  const double a[2] = {0.2, 0.2};
  assert_int_equal(tn_dev_write_targets(b->dev, NULL, a, 2,
                                        20 * TN_NS_PER_MS),
                   0);
  expect_sent(b, "#5P1600#10P1400T20\r");
  assert_int_equal(b->fake.pw[10], 1400);
  /* speed limit: 1.5 rad/s x 500 us/rad = 750 us/s, sent as S with moves */
  assert_int_equal(tn_dev_set_speed(b->dev, 0, 1.5), 0);
  const double c[2] = {0, 0};
  assert_int_equal(tn_dev_write_targets(b->dev, NULL, c, 2, 0), 0);
  expect_sent(b, "#5P1500S750#10P1500\r");
  /* clamped to [900, 2100] */
  const double far[2] = {5, 5};
  assert_int_equal(tn_dev_write_targets(b->dev, NULL, far, 2, 0), 0);
  expect_sent(b, "#5P2100S750#10P900\r");
  tn_dev_stats st;
  tn_dev_stats_get(b->dev, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 2);
  /* QP read-back: 2100 -> +1.2 rad, 900 reversed -> +1.2 rad */
  double pos[2];
  assert_int_equal(tn_dev_read_positions(b->dev, NULL, pos, 2), 0);
  expect_sent(b, "QP5 QP10\r");
  assert_true(fabs(pos[0] - 1.2) < 1e-12);
  assert_true(fabs(pos[1] - 1.2) < 1e-12);
  /* status: QP of one channel per poll, in turn; both hold */
  tn_dev_status s;
  assert_int_equal(tn_dev_read_status(b->dev, -1, &s), 0);
  expect_sent(b, "QP5\r");
  assert_int_equal(s.torque, 1);
  assert_int_equal(s.error_bits, 0);
  assert_int_equal(tn_dev_read_status(b->dev, -1, &s), 0);
  expect_sent(b, "QP10\r");
  assert_int_equal(s.torque, 1);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(b->dev, 1, TN_DEV_WIRE_STATUS, &w), 0);
  assert_int_equal(w.tx_bytes, 5); /* "QP10\r" */
  assert_int_equal(w.rx_bytes, 1);
  /* The board reset behind the host's back (a brown-out): pulses off on
   * a channel the host drives is a fault of that channel. */
  b->fake.pw[10] = 0;
  assert_int_equal(tn_dev_read_status(b->dev, 1, &s), 0);
  expect_sent(b, "QP10\r");
  assert_int_equal(s.torque, 0);
  assert_int_equal(s.error_bits, TN_DEV_FAULT_TORQUE_OFF);
  int fch = -2;
  assert_int_equal(tn_dev_faults_take(b->dev, &fch), TN_DEV_FAULT_TORQUE_OFF);
  assert_int_equal(fch, 1);
  char text[96];
  tn_dev_error_bits_describe(b->dev, s.error_bits, text, sizeof text);
  assert_non_null(strstr(text, "pulses off"));
  /* torque off: P0 for both; on: the last pulses again */
  assert_int_equal(tn_dev_set_torque(b->dev, -1, 0), 0);
  expect_sent(b, "#5P0#10P0\r");
  /* ... and limp on purpose is no fault */
  assert_int_equal(tn_dev_read_status(b->dev, 1, &s), 0);
  expect_sent(b, "QP10\r");
  assert_int_equal(s.torque, 0);
  assert_int_equal(s.error_bits, 0);
  assert_int_equal(tn_dev_set_torque(b->dev, -1, 1), 0);
  expect_sent(b, "#5P2100#10P900\r");
  assert_int_equal(tn_dev_go_home(b->dev), 0);
  expect_sent(b, "STOP5\rSTOP10\r");
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(b->dev, -1, &info), 0);
  expect_sent(b, "VER\r");
  assert_string_equal(info.firmware, "SSC32-V2.50USB");
  assert_string_equal(info.model, "SSC-32U");
  assert_int_equal(tn_dev_set_accel(b->dev, 0, 1), TN_ENOTSUP);
  assert_int_equal(tn_dev_arm_watchdog(b->dev, TN_NS_PER_S), TN_ENOTSUP);
  /* wire: "#5P1500S750#10P1500T20\r" = 23 bytes; QP adds "QP5 QP10\r" (9)
   * and 2 reply bytes */
  assert_int_equal(tn_dev_wire_get(b->dev, 2, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 23 + 9);
  assert_int_equal(w.rx_bytes, 2);
  board_close(b);
}

static void test_driver_spaced_and_faults(void **state) {
  (void)state;
  board *b = board_open(2, "spaced", "1");
  const double a[2] = {0, 0};
  assert_int_equal(tn_dev_write_targets(b->dev, NULL, a, 2,
                                        2500 * TN_NS_PER_MS),
                   0);
  expect_sent(b, "#5 P1500 #10 P1500 T2500\r");
  double pos[2];
  b->fake.extra = 1;
  assert_int_equal(tn_dev_read_positions(b->dev, NULL, pos, 2), TN_ELONG);
  b->fake.extra = 0;
  b->fake.silent = 1;
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_dev_read_positions(b->dev, NULL, pos, 2), TN_ETIMEOUT);
  assert_true(tn_clock_now() - t0 < 540 * TN_NS_PER_MS);
  b->fake.silent = 0;
  b->fake.pw[5] = 300; /* a stuck or corrupt byte: 30 */
  assert_int_equal(tn_dev_read_positions(b->dev, NULL, pos, 1), TN_EPROTO);
  b->fake.pw[5] = 1500;
  assert_int_equal(tn_dev_read_positions(b->dev, NULL, pos, 1), 0);
  tn_dev_stats st;
  tn_dev_stats_get(b->dev, &st);
  assert_int_equal(st.err[TN_DEV_ERR_LONG], 1);
  assert_int_equal(st.err[TN_DEV_ERR_TIMEOUT], 1);
  assert_int_equal(st.err[TN_DEV_ERR_PROTO], 1);
  tn_hwtest_pty_hangup(b->pty);
  assert_int_equal(tn_dev_write_targets(b->dev, NULL, a, 2, 0), TN_EGONE);
  board_close(b);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_encoder_limits),
      cmocka_unit_test(test_decoders),
      cmocka_unit_test(test_driver_group_move),
      cmocka_unit_test(test_driver_spaced_and_faults),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
