/* Feetech SCS/STS codecs against every vector in
 * /work/shared/protocols/feetech_scs.md (F1-F13): encoded byte for byte and
 * decoded back; the per-family byte order, sign-magnitude values, every
 * status bit, malformed replies and the frame finder. */
#include "testhex.h"
#include "testutil.h"

#include "core/err.h"
#include "hw/feetech_proto.h"

#include <stdio.h>
#include <string.h>

#define EXPECT_ENC(call, vec) TN_EXPECT_ENC(call, vec, 300)

static tn_ft_packet pk;

static void dec_inst(const char *vec, uint8_t id, uint8_t inst,
                     const char *params) {
  uint8_t b[300], pe[300];
  size_t n = tn_test_hex(vec, b), np = tn_test_hex(params, pe);
  assert_int_equal(tn_ft_packet_decode(b, n, &pk), 0);
  assert_int_equal(pk.id, id);
  assert_int_equal(pk.inst, inst);
  assert_int_equal(pk.n_params, np);
  assert_memory_equal(pk.params, pe, np);
  size_t off, fl;
  assert_int_equal(tn_ft_frame_find(b, n, &off, &fl), 1);
  assert_int_equal(off, 0);
  assert_int_equal(fl, n);
}

static void test_vectors(void **state) {
  (void)state;
  /* F1 */
  EXPECT_ENC(tn_ft_ping_encode(out, cap, 1), "FF FF 01 02 01 FB");
  dec_inst("FF FF 01 02 01 FB", 1, TN_FT_INST_PING, "");
  uint8_t b[64];
  size_t n = tn_test_hex("FF FF 01 02 00 FC", b);
  assert_int_equal(tn_ft_reply_decode(b, n, 1, 0, &pk), 0);
  assert_int_equal(pk.status, 0);
  EXPECT_ENC(tn_ft_encode(out, cap, 1, 0, NULL, 0), "FF FF 01 02 00 FC");
  /* F2, F3: present position 1304 from a little-endian STS reply. */
  EXPECT_ENC(tn_ft_read_encode(out, cap, 1, TN_FT_STS_PRESENT_POSITION, 2),
             "FF FF 01 04 02 38 02 BE");
  dec_inst("FF FF 01 04 02 38 02 BE", 1, TN_FT_INST_READ, "38 02");
  n = tn_test_hex("FF FF 01 04 00 18 05 DD", b);
  assert_int_equal(tn_ft_reply_decode(b, n, 1, 2, &pk), 0);
  assert_int_equal(tn_ft_position_get(TN_FT_STS, pk.params), 1304);
  /* Read as SCS it would be 0x1805: the family matters. */
  assert_int_equal(tn_ft_position_get(TN_FT_SCS, pk.params), 0x1805);
  /* The reply is reproduced by the encoder (status 0, data 18 05). */
  const uint8_t f3[2] = {0x18, 0x05};
  EXPECT_ENC(tn_ft_encode(out, cap, 1, 0, f3, 2), "FF FF 01 04 00 18 05 DD");
  /* F4 */
  EXPECT_ENC(tn_ft_write_pos_encode(out, cap, TN_FT_STS, 1, 2048, 0, 1000),
             "FF FF 01 09 03 2A 00 08 00 00 E8 03 D5");
  dec_inst("FF FF 01 09 03 2A 00 08 00 00 E8 03 D5", 1, TN_FT_INST_WRITE,
           "2A 00 08 00 00 E8 03");
  /* F5, F6 */
  EXPECT_ENC(tn_ft_action_encode(out, cap, TN_FT_BROADCAST_ID),
             "FF FF FE 02 05 FA");
  dec_inst("FF FF FE 02 05 FA", 0xFE, TN_FT_INST_ACTION, "");
  EXPECT_ENC(tn_ft_reset_encode(out, cap, 1), "FF FF 01 02 0A F2");
  dec_inst("FF FF 01 02 0A F2", 1, TN_FT_INST_RESET, "");
  /* F7 */
  tn_ft_pos items[4];
  for (int i = 0; i < 4; i++)
    items[i] = (tn_ft_pos){(uint8_t)(i + 1), 2048, 0, 1000};
  const char *f7 = "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 "
                   "E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58";
  EXPECT_ENC(tn_ft_sync_write_pos_encode(out, cap, TN_FT_STS, items, 4), f7);
  dec_inst(f7, 0xFE, TN_FT_INST_SYNC_WRITE,
           "2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 "
           "E8 03 04 00 08 00 00 E8 03");
  /* F8, F9 */
  EXPECT_ENC(tn_ft_torque_encode(out, cap, 1, 1), "FF FF 01 04 03 28 01 CE");
  dec_inst("FF FF 01 04 03 28 01 CE", 1, TN_FT_INST_WRITE, "28 01");
  EXPECT_ENC(tn_ft_torque_encode(out, cap, 1, 0), "FF FF 01 04 03 28 00 CF");
  dec_inst("FF FF 01 04 03 28 00 CF", 1, TN_FT_INST_WRITE, "28 00");
  /* F10 */
  EXPECT_ENC(
      tn_ft_write_pos_ex_encode(out, cap, TN_FT_STS, 1, 50, 2048, 0, 2400),
      "FF FF 01 0A 03 29 32 00 08 00 00 60 09 25");
  dec_inst("FF FF 01 0A 03 29 32 00 08 00 00 60 09 25", 1, TN_FT_INST_WRITE,
           "29 32 00 08 00 00 60 09");
  /* F11 */
  const uint8_t ids[3] = {1, 2, 3};
  EXPECT_ENC(
      tn_ft_sync_read_encode(out, cap, TN_FT_STS_PRESENT_POSITION, 2, ids, 3),
      "FF FF FE 07 82 38 02 01 02 03 38");
  dec_inst("FF FF FE 07 82 38 02 01 02 03 38", 0xFE, TN_FT_INST_SYNC_READ,
           "38 02 01 02 03");
  /* F12 */
  EXPECT_ENC(tn_ft_read_encode(out, cap, 1, TN_FT_STS_STATUS, 1),
             "FF FF 01 04 02 41 01 B6");
  dec_inst("FF FF 01 04 02 41 01 B6", 1, TN_FT_INST_READ, "41 01");
  /* F13: the same write on a big-endian SCS servo. */
  EXPECT_ENC(tn_ft_write_pos_encode(out, cap, TN_FT_SCS, 1, 512, 0, 1000),
             "FF FF 01 09 03 2A 02 00 00 00 03 E8 DB");
  dec_inst("FF FF 01 09 03 2A 02 00 00 00 03 E8 DB", 1, TN_FT_INST_WRITE,
           "2A 02 00 00 00 03 E8");
  assert_int_equal(tn_ft_get_u16(TN_FT_SCS, pk.params + 1), 512);
  assert_int_equal(tn_ft_get_u16(TN_FT_SCS, pk.params + 5), 1000);
  /* Generic sync write gives F7 from raw register bytes, too. */
  uint8_t raw[24];
  for (int i = 0; i < 4; i++)
    tn_test_hex("00 08 00 00 E8 03", raw + 6 * i);
  const uint8_t ids4[4] = {1, 2, 3, 4};
  EXPECT_ENC(tn_ft_sync_write_encode(out, cap, 0x2A, 6, ids4, raw, 4), f7);
}

static void test_sign_magnitude(void **state) {
  (void)state;
  uint16_t r;
  assert_int_equal(tn_ft_sm_encode(-100, 15, &r), 0);
  assert_int_equal(r, 0x8064); /* ServoUtils::encodeSignedValue */
  assert_int_equal(tn_ft_sm_decode(0x8064, 15), -100);
  assert_int_equal(tn_ft_sm_encode(-5, 10, &r), 0);
  assert_int_equal(r, 0x0405);
  assert_int_equal(tn_ft_sm_decode(0x0405, 10), -5);
  assert_int_equal(tn_ft_sm_encode(32767, 15, &r), 0);
  assert_int_equal(tn_ft_sm_encode(32768, 15, &r), TN_ERANGE);
  assert_int_equal(tn_ft_sm_encode(-1024, 10, &r), TN_ERANGE);
  assert_int_equal(tn_ft_sm_encode(INT32_MIN, 15, &r), TN_ERANGE);
  /* A negative multi-turn goal on the wire: -100 little-endian 64 80. */
  uint8_t o[32];
  int n = tn_ft_write_pos_encode(o, sizeof o, TN_FT_STS, 1, -100, 0, 0);
  assert_int_equal(n, 13);
  assert_int_equal(o[6], 0x64);
  assert_int_equal(o[7], 0x80);
  assert_int_equal(tn_ft_position_get(TN_FT_STS, o + 6), -100);
  assert_int_equal(
      tn_ft_write_pos_encode(o, sizeof o, TN_FT_STS, 1, 40000, 0, 0),
      TN_ERANGE);
}

static void test_status_bits(void **state) {
  (void)state;
  static const uint8_t bits[] = {TN_FT_ERR_VOLTAGE, TN_FT_ERR_ENCODER,
                                 TN_FT_ERR_TEMPERATURE, TN_FT_ERR_CURRENT,
                                 TN_FT_ERR_OVERLOAD};
  static const uint8_t want[] = {0x01, 0x02, 0x04, 0x08, 0x20};
  for (size_t i = 0; i < sizeof bits; i++) {
    assert_int_equal(bits[i], want[i]);
    uint8_t b[16], d[2] = {0x18, 0x05};
    int n = tn_ft_encode(b, sizeof b, 3, bits[i], d, 2);
    assert_int_equal(n, 8);
    assert_int_equal(tn_ft_reply_decode(b, 8, 3, 2, &pk), TN_EDEVICE);
    assert_int_equal(pk.status, bits[i]);
    assert_int_equal(tn_ft_position_get(TN_FT_STS, pk.params), 1304);
  }
}

static void test_malformed(void **state) {
  (void)state;
  uint8_t b[16], c[16];
  size_t n = tn_test_hex("FF FF 01 04 00 18 05 DD", b);
  for (size_t k = 0; k < n; k++)
    assert_int_equal(tn_ft_reply_decode(b, k, 1, 2, &pk), TN_ESHORT);
  memcpy(c, b, n);
  c[n] = 0xFF;
  assert_int_equal(tn_ft_reply_decode(c, n + 1, 1, 2, &pk), TN_ELONG);
  for (size_t k = 4; k < n; k++) {
    memcpy(c, b, n);
    c[k] ^= 0x10;
    assert_int_equal(tn_ft_reply_decode(c, n, 1, 2, &pk), TN_ECRC);
  }
  memcpy(c, b, n);
  c[2] = 2; /* ID changed: the checksum no longer fits */
  assert_int_equal(tn_ft_reply_decode(c, n, 2, 2, &pk), TN_ECRC);
  c[n - 1] = tn_ft_checksum(c, n - 1);
  assert_int_equal(tn_ft_reply_decode(c, n, 1, 2, &pk), TN_EBADID);
  assert_int_equal(tn_ft_reply_decode(b, n, 1, 3, &pk), TN_ESHORT);
  assert_int_equal(tn_ft_reply_decode(b, n, 1, 1, &pk), TN_ELONG);
  memcpy(c, b, n);
  c[0] = 0xFE;
  assert_int_equal(tn_ft_reply_decode(c, n, 1, 2, &pk), TN_EPROTO);
  uint8_t l1[6] = {0xFF, 0xFF, 0x01, 0x01, 0x00, 0x00};
  l1[5] = tn_ft_checksum(l1, 5);
  assert_int_equal(tn_ft_packet_decode(l1, 6, &pk), TN_EPROTO);
  uint8_t o[8];
  assert_int_equal(tn_ft_ping_encode(o, 5, 1), TN_ELIMIT);
  assert_int_equal(tn_ft_ping_encode(o, 8, 0xFF), TN_EINVAL);
  const uint8_t bad_ids[1] = {0xFE};
  assert_int_equal(tn_ft_sync_read_encode(o, 8, 0x38, 2, bad_ids, 1),
                   TN_EINVAL);
}

static void test_frame_finder(void **state) {
  (void)state;
  uint8_t s[64];
  size_t n =
      tn_test_hex("12 FF FF FF 01 04 00 18 05 DD 00 FF FF 02 02 00 FB", s);
  size_t off, fl;
  assert_int_equal(tn_ft_frame_find(s, n, &off, &fl), 1);
  assert_int_equal(off, 2);
  assert_int_equal(fl, 8);
  assert_int_equal(tn_ft_reply_decode(s + off, fl, 1, 2, &pk), 0);
  size_t pos = off + fl;
  assert_int_equal(tn_ft_frame_find(s + pos, n - pos, &off, &fl), 1);
  assert_int_equal(tn_ft_reply_decode(s + pos + off, fl, 2, 0, &pk), 0);
  for (size_t k = 0; k < 10; k++) {
    assert_int_equal(tn_ft_frame_find(s, k, &off, &fl), 0);
    assert_true(off <= 2);
  }
  /* LEN 0 or 1 cannot be a frame: skipped. */
  n = tn_test_hex("FF FF 01 01 FF FF 01 02 00 FC", s);
  assert_int_equal(tn_ft_frame_find(s, n, &off, &fl), 1);
  assert_int_equal(off, 4);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_sign_magnitude),
      cmocka_unit_test(test_status_bits),
      cmocka_unit_test(test_malformed),
      cmocka_unit_test(test_frame_finder),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
