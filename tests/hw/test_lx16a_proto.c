/* LX-16A codecs against every vector in /work/shared/protocols/lx16a.md
 * (L1-L11): encoded byte for byte and decoded back; the range checks the
 * PDF's typos would hide; malformed replies and the frame finder. */
#include "testhex.h"
#include "testutil.h"

#include "core/err.h"
#include "hw/lx16a_proto.h"

#include <stdio.h>
#include <string.h>

#define EXPECT_ENC(call, vec) TN_EXPECT_ENC(call, vec, 64)

static tn_lx_packet pk;

static void dec(const char *vec, uint8_t id, uint8_t cmd, const char *params) {
  uint8_t b[64], pe[64];
  size_t n = tn_test_hex(vec, b), np = tn_test_hex(params, pe);
  assert_int_equal(tn_lx_packet_decode(b, n, &pk), 0);
  assert_int_equal(pk.id, id);
  assert_int_equal(pk.cmd, cmd);
  assert_int_equal(pk.n_params, np);
  assert_memory_equal(pk.params, pe, np);
  size_t off, fl;
  assert_int_equal(tn_lx_frame_find(b, n, &off, &fl), 1);
  assert_int_equal(off, 0);
  assert_int_equal(fl, n);
}

static void test_vectors(void **state) {
  (void)state;
  EXPECT_ENC(tn_lx_move_time_write_encode(out, cap, 1, 500, 1000),
             "55 55 01 07 01 F4 01 E8 03 16"); /* L1 */
  dec("55 55 01 07 01 F4 01 E8 03 16", 1, TN_LX_MOVE_TIME_WRITE, "F4 01 E8 03");
  EXPECT_ENC(tn_lx_move_time_write_encode(out, cap, 1, 0, 0),
             "55 55 01 07 01 00 00 00 00 F6"); /* L2 */
  dec("55 55 01 07 01 00 00 00 00 F6", 1, TN_LX_MOVE_TIME_WRITE, "00 00 00 00");
  EXPECT_ENC(tn_lx_read_encode(out, cap, 1, TN_LX_POS_READ),
             "55 55 01 03 1C DF"); /* L3 */
  dec("55 55 01 03 1C DF", 1, TN_LX_POS_READ, "");
  uint8_t b[32];
  size_t n = tn_test_hex("55 55 01 05 1C F4 01 E8", b); /* L4 */
  assert_int_equal(tn_lx_reply_decode(b, n, 1, TN_LX_POS_READ, 2, &pk), 0);
  assert_int_equal(tn_lx_get_s16(pk.params), 500);
  n = tn_test_hex("55 55 01 05 1C F6 FF E8", b); /* L5 */
  assert_int_equal(tn_lx_reply_decode(b, n, 1, TN_LX_POS_READ, 2, &pk), 0);
  assert_int_equal(tn_lx_get_s16(pk.params), -10);
  /* The encoder reproduces the replies too (same frame both ways). */
  const uint8_t m10[2] = {0xF6, 0xFF};
  EXPECT_ENC(tn_lx_encode(out, cap, 1, TN_LX_POS_READ, m10, 2),
             "55 55 01 05 1C F6 FF E8");
  const uint8_t p500[2] = {0xF4, 0x01};
  EXPECT_ENC(tn_lx_encode(out, cap, 1, TN_LX_POS_READ, p500, 2),
             "55 55 01 05 1C F4 01 E8");
  EXPECT_ENC(tn_lx_read_encode(out, cap, TN_LX_BROADCAST_ID, TN_LX_ID_READ),
             "55 55 FE 03 0E F0"); /* L6 */
  dec("55 55 FE 03 0E F0", 0xFE, TN_LX_ID_READ, "");
  EXPECT_ENC(tn_lx_load_write_encode(out, cap, 1, 1),
             "55 55 01 04 1F 01 DA"); /* L7 */
  dec("55 55 01 04 1F 01 DA", 1, TN_LX_LOAD_OR_UNLOAD_WRITE, "01");
  EXPECT_ENC(tn_lx_load_write_encode(out, cap, 1, 0), "55 55 01 04 1F 00 DB");
  dec("55 55 01 04 1F 00 DB", 1, TN_LX_LOAD_OR_UNLOAD_WRITE, "00");
  EXPECT_ENC(tn_lx_move_time_wait_write_encode(out, cap, 2, 300, 500),
             "55 55 02 07 07 2C 01 F4 01 CD"); /* L8 */
  dec("55 55 02 07 07 2C 01 F4 01 CD", 2, TN_LX_MOVE_TIME_WAIT_WRITE,
      "2C 01 F4 01");
  EXPECT_ENC(tn_lx_move_start_encode(out, cap, TN_LX_BROADCAST_ID),
             "55 55 FE 03 0B F3"); /* L9 */
  dec("55 55 FE 03 0B F3", 0xFE, TN_LX_MOVE_START, "");
  EXPECT_ENC(tn_lx_read_encode(out, cap, 1, TN_LX_VIN_READ),
             "55 55 01 03 1B E0"); /* L10 */
  dec("55 55 01 03 1B E0", 1, TN_LX_VIN_READ, "");
  EXPECT_ENC(tn_lx_read_encode(out, cap, 1, TN_LX_TEMP_READ),
             "55 55 01 03 1A E1");
  dec("55 55 01 03 1A E1", 1, TN_LX_TEMP_READ, "");
  EXPECT_ENC(tn_lx_read_encode(out, cap, 1, TN_LX_LED_ERROR_READ),
             "55 55 01 03 24 D7");
  dec("55 55 01 03 24 D7", 1, TN_LX_LED_ERROR_READ, "");
  EXPECT_ENC(tn_lx_motor_mode_write_encode(out, cap, 1, 1, -500),
             "55 55 01 07 1D 01 00 0C FE CF"); /* L11 */
  dec("55 55 01 07 1D 01 00 0C FE CF", 1, TN_LX_OR_MOTOR_MODE_WRITE,
      "01 00 0C FE");
  assert_int_equal(tn_lx_get_s16(pk.params + 2), -500);
  /* The PDF's typo'd command numbers are the corrected ones here. */
  assert_int_equal(TN_LX_ANGLE_OFFSET_READ, 19);
}

static void test_ranges(void **state) {
  (void)state;
  uint8_t o[16];
  assert_int_equal(tn_lx_move_time_write_encode(o, sizeof o, 1, 1000, 30000),
                   10);
  /* 0..1000, not the PDF's "0~100": 101..1000 are valid. */
  assert_int_equal(tn_lx_move_time_write_encode(o, sizeof o, 1, 101, 0), 10);
  assert_int_equal(tn_lx_move_time_write_encode(o, sizeof o, 1, 1001, 0),
                   TN_ERANGE);
  assert_int_equal(tn_lx_move_time_write_encode(o, sizeof o, 1, 0, 30001),
                   TN_ERANGE);
  assert_int_equal(tn_lx_motor_mode_write_encode(o, sizeof o, 1, 1, 1001),
                   TN_ERANGE);
  assert_int_equal(tn_lx_motor_mode_write_encode(o, sizeof o, 1, 2, 0),
                   TN_ERANGE);
  assert_int_equal(tn_lx_move_time_write_encode(o, 9, 1, 0, 0), TN_ELIMIT);
  assert_int_equal(tn_lx_read_encode(o, sizeof o, 0xFF, TN_LX_POS_READ),
                   TN_EINVAL);
  const uint8_t five[5] = {0};
  assert_int_equal(tn_lx_encode(o, sizeof o, 1, 1, five, 5), TN_ERANGE);
}

static void test_malformed(void **state) {
  (void)state;
  uint8_t b[16], c[16];
  size_t n = tn_test_hex("55 55 01 05 1C F4 01 E8", b);
  for (size_t k = 0; k < n; k++)
    assert_int_equal(tn_lx_reply_decode(b, k, 1, TN_LX_POS_READ, 2, &pk),
                     TN_ESHORT);
  memcpy(c, b, n);
  c[n] = 0;
  assert_int_equal(tn_lx_reply_decode(c, n + 1, 1, TN_LX_POS_READ, 2, &pk),
                   TN_ELONG);
  for (size_t k = 4; k < n; k++) {
    memcpy(c, b, n);
    c[k] ^= 0x02;
    assert_int_equal(tn_lx_reply_decode(c, n, 1, TN_LX_POS_READ, 2, &pk),
                     TN_ECRC);
  }
  assert_int_equal(tn_lx_reply_decode(b, n, 2, TN_LX_POS_READ, 2, &pk),
                   TN_EBADID);
  assert_int_equal(
      tn_lx_reply_decode(b, n, TN_LX_BROADCAST_ID, TN_LX_POS_READ, 2, &pk), 0);
  assert_int_equal(tn_lx_reply_decode(b, n, 1, TN_LX_VIN_READ, 2, &pk),
                   TN_EPROTO);
  assert_int_equal(tn_lx_reply_decode(b, n, 1, TN_LX_POS_READ, 4, &pk),
                   TN_ESHORT);
  assert_int_equal(tn_lx_reply_decode(b, n, 1, TN_LX_POS_READ, 1, &pk),
                   TN_ELONG);
  memcpy(c, b, n);
  c[1] = 0x54;
  assert_int_equal(tn_lx_reply_decode(c, n, 1, TN_LX_POS_READ, 2, &pk),
                   TN_EPROTO);
  /* LEN 8 is longer than any command. */
  uint8_t l8[11] = {0x55, 0x55, 0x01, 0x08, 0x1C, 0, 0, 0, 0, 0, 0};
  l8[10] = tn_lx_checksum(l8, 10);
  assert_int_equal(tn_lx_packet_decode(l8, 11, &pk), TN_EPROTO);
}

static void test_frame_finder(void **state) {
  (void)state;
  uint8_t s[64];
  size_t n =
      tn_test_hex("00 55 55 55 01 05 1C F4 01 E8 55 55 01 05 1C F6 FF E8", s);
  size_t off, fl;
  /* 55 55 55 01: LEN 1 is impossible, so the frame starts one later. */
  assert_int_equal(tn_lx_frame_find(s, n, &off, &fl), 1);
  assert_int_equal(off, 2);
  assert_int_equal(fl, 8);
  assert_int_equal(tn_lx_reply_decode(s + off, fl, 1, TN_LX_POS_READ, 2, &pk),
                   0);
  size_t pos = off + fl;
  assert_int_equal(tn_lx_frame_find(s + pos, n - pos, &off, &fl), 1);
  assert_int_equal(
      tn_lx_reply_decode(s + pos + off, fl, 1, TN_LX_POS_READ, 2, &pk), 0);
  assert_int_equal(tn_lx_get_s16(pk.params), -10);
  for (size_t k = 0; k < 10; k++) {
    assert_int_equal(tn_lx_frame_find(s, k, &off, &fl), 0);
    assert_true(off <= 2);
  }
  /* A servo with ID 0x55 is addressable: its frame is found. */
  uint8_t o[16];
  int k = tn_lx_read_encode(o, sizeof o, 0x55, TN_LX_POS_READ);
  assert_int_equal(tn_lx_frame_find(o, (size_t)k, &off, &fl), 1);
  assert_int_equal(off, 0);
  assert_int_equal(tn_lx_packet_decode(o, fl, &pk), 0);
  assert_int_equal(pk.id, 0x55);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_ranges),
      cmocka_unit_test(test_malformed),
      cmocka_unit_test(test_frame_finder),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
