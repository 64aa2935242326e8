/* Dynamixel Protocol 2.0 / 1.0 codecs against every vector in
 * /work/shared/protocols/dynamixel.md (D1-D32, P1-P12): each is produced byte
 * for byte by an encoder and parsed back by a decoder. Plus every error bit,
 * every malformed-reply class, stuffing round trips and the frame finder. */
#include "testhex.h"
#include "testutil.h"

#include "core/err.h"
#include "hw/dxl_proto.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define EXPECT_ENC(call, vec) TN_EXPECT_ENC(call, vec, 512)

static tn_dxl_packet pk;

/* Decode a P2 instruction vector and compare id, inst and params. */
static void dec2_inst(const char *vec, uint8_t id, uint8_t inst,
                      const char *params) {
  uint8_t b[512], pe[512];
  size_t n = tn_test_hex(vec, b), np = tn_test_hex(params, pe);
  assert_int_equal(tn_dxl2_packet_decode(b, n, &pk), 0);
  assert_int_equal(pk.id, id);
  assert_int_equal(pk.inst, inst);
  assert_int_equal(pk.n_params, np);
  assert_memory_equal(pk.params, pe, np);
  size_t off, fl;
  assert_int_equal(tn_dxl2_frame_find(b, n, &off, &fl), 1);
  assert_int_equal(off, 0);
  assert_int_equal(fl, n);
}

/* Decode a P2 status vector as the reply to a request for n data bytes. */
static void dec2_status(const char *vec, uint8_t id, uint8_t err,
                        const char *params, int want) {
  uint8_t b[512], pe[512];
  size_t n = tn_test_hex(vec, b), np = tn_test_hex(params, pe);
  assert_int_equal(tn_dxl2_reply_decode(b, n, id, (int)np, &pk), want);
  assert_int_equal(pk.id, id);
  assert_int_equal(pk.inst, TN_DXL_INST_STATUS);
  assert_int_equal(pk.error, err);
  assert_int_equal(pk.n_params, np);
  assert_memory_equal(pk.params, pe, np);
  /* Re-encoding the decoded status gives the same bytes back. */
  uint8_t p2[520], out[520];
  p2[0] = err;
  memcpy(p2 + 1, pe, np);
  assert_int_equal(
      tn_dxl2_encode(out, sizeof out, id, TN_DXL_INST_STATUS, p2, np + 1),
      (int)n);
  assert_memory_equal(out, b, n);
}

static void test_crc16(void **state) {
  (void)state;
  assert_int_equal(tn_dxl2_crc16(0, (const uint8_t *)"123456789", 9), 0xFEE8);
  /* Table entries of ROBOTIS's update_crc(): CRC of the single byte i. */
  uint8_t b = 1;
  assert_int_equal(tn_dxl2_crc16(0, &b, 1), 0x8005);
  b = 2;
  assert_int_equal(tn_dxl2_crc16(0, &b, 1), 0x800F);
  b = 255;
  assert_int_equal(tn_dxl2_crc16(0, &b, 1), 0x0202);
  /* Continuing a CRC equals computing it over the concatenation. */
  const uint8_t *s = (const uint8_t *)"123456789";
  assert_int_equal(tn_dxl2_crc16(tn_dxl2_crc16(0, s, 4), s + 4, 5), 0xFEE8);
}

static void test_p2_encoders(void **state) {
  (void)state;
  uint8_t d[16];
  EXPECT_ENC(tn_dxl2_ping_encode(out, cap, 1), "FF FF FD 00 01 03 00 01 19 4E");
  EXPECT_ENC(tn_dxl2_ping_encode(out, cap, TN_DXL_BROADCAST_ID),
             "FF FF FD 00 FE 03 00 01 31 42");
  EXPECT_ENC(tn_dxl2_read_encode(out, cap, 1, TN_DXL_X_PRESENT_POSITION, 4),
             "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15");
  tn_dxl_put_u32(d, 512);
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_GOAL_POSITION, d, 4),
             "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89");
  tn_dxl_put_u32(d, 200);
  EXPECT_ENC(
      tn_dxl2_reg_write_encode(out, cap, 1, TN_DXL_X_GOAL_VELOCITY, d, 4),
      "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E");
  EXPECT_ENC(tn_dxl2_action_encode(out, cap, 1),
             "FF FF FD 00 01 03 00 05 02 CE");
  EXPECT_ENC(tn_dxl2_factory_reset_encode(out, cap, 1, TN_DXL_RESET_KEEP_ID),
             "FF FF FD 00 01 04 00 06 01 A1 E6");
  EXPECT_ENC(tn_dxl2_reboot_encode(out, cap, 1),
             "FF FF FD 00 01 03 00 08 2F 4E");
  EXPECT_ENC(tn_dxl2_clear_multiturn_encode(out, cap, 1),
             "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC");
  const uint8_t ids12[] = {1, 2}, ids123[] = {1, 2, 3};
  EXPECT_ENC(tn_dxl2_sync_read_encode(out, cap, 132, 4, ids12, 2),
             "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA");
  uint8_t sw[12];
  tn_dxl_put_u32(sw, 150);
  tn_dxl_put_u32(sw + 4, 170);
  EXPECT_ENC(tn_dxl2_sync_write_encode(out, cap, 116, 4, ids12, sw, 2),
             "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 "
             "00 82 87");
  tn_dxl_bulk_item br[2] = {{1, 144, 2, NULL}, {2, 146, 1, NULL}};
  EXPECT_ENC(tn_dxl2_bulk_read_encode(out, cap, br, 2),
             "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05");
  const uint8_t v160[2] = {0xA0, 0x00}, v80[1] = {0x50};
  tn_dxl_bulk_item bw[2] = {{1, 32, 2, v160}, {2, 31, 1, v80}};
  EXPECT_ENC(tn_dxl2_bulk_write_encode(out, cap, bw, 2),
             "FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 "
             "B7 68");
  d[0] = 1;
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_TORQUE_ENABLE, d, 1),
             "FF FF FD 00 01 06 00 03 40 00 01 DB 66");
  d[0] = 0;
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_TORQUE_ENABLE, d, 1),
             "FF FF FD 00 01 06 00 03 40 00 00 DE E6");
  tn_dxl_put_u32(d, 2048);
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_GOAL_POSITION, d, 4),
             "FF FF FD 00 01 09 00 03 74 00 00 08 00 00 42 89");
  tn_dxl_put_u32(d, 100);
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_PROFILE_VELOCITY, d, 4),
             "FF FF FD 00 01 09 00 03 70 00 64 00 00 00 F5 39");
  tn_dxl_put_u32(d, 50);
  EXPECT_ENC(
      tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_PROFILE_ACCELERATION, d, 4),
      "FF FF FD 00 01 09 00 03 6C 00 32 00 00 00 F3 A1");
  d[0] = 3;
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, TN_DXL_X_OPERATING_MODE, d, 1),
             "FF FF FD 00 01 06 00 03 0B 00 03 48 E3");
  EXPECT_ENC(
      tn_dxl2_read_encode(out, cap, 1, TN_DXL_X_HARDWARE_ERROR_STATUS, 1),
      "FF FF FD 00 01 07 00 02 46 00 01 00 3C A3");
  tn_dxl_put_u32(sw, 1024);
  tn_dxl_put_u32(sw + 4, 2048);
  tn_dxl_put_u32(sw + 8, 3072);
  EXPECT_ENC(tn_dxl2_sync_write_encode(out, cap, 116, 4, ids123, sw, 3),
             "FF FF FD 00 FE 16 00 83 74 00 04 00 01 00 04 00 00 02 00 08 00 "
             "00 03 00 0C 00 00 24 49");
  EXPECT_ENC(tn_dxl2_sync_read_encode(out, cap, 132, 4, ids123, 3),
             "FF FF FD 00 FE 0A 00 82 84 00 04 00 01 02 03 2A 6C");
  /* D32: the body's FF FF FD gets an FD inserted; LEN counts it. */
  const uint8_t st[4] = {0xFF, 0xFF, 0xFD, 0x00};
  EXPECT_ENC(tn_dxl2_write_encode(out, cap, 1, 0, st, 4),
             "FF FF FD 00 01 0A 00 03 00 00 FF FF FD FD 00 61 94");
  /* Status packets go through the generic encoder (for emulators, fuzz). */
  const uint8_t ping_reply[4] = {0x00, 0x06, 0x04, 0x26};
  EXPECT_ENC(tn_dxl2_encode(out, cap, 1, TN_DXL_INST_STATUS, ping_reply, 4),
             "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D");
}

static void test_p2_decode_instructions(void **state) {
  (void)state;
  dec2_inst("FF FF FD 00 01 03 00 01 19 4E", 1, 0x01, "");
  dec2_inst("FF FF FD 00 FE 03 00 01 31 42", 0xFE, 0x01, "");
  dec2_inst("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", 1, 0x02,
            "84 00 04 00");
  dec2_inst("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", 1, 0x03,
            "74 00 00 02 00 00");
  dec2_inst("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E", 1, 0x04,
            "68 00 C8 00 00 00");
  dec2_inst("FF FF FD 00 01 03 00 05 02 CE", 1, 0x05, "");
  dec2_inst("FF FF FD 00 01 04 00 06 01 A1 E6", 1, 0x06, "01");
  dec2_inst("FF FF FD 00 01 03 00 08 2F 4E", 1, 0x08, "");
  dec2_inst("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC", 1, 0x10,
            "01 44 58 4C 22");
  dec2_inst("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA", 0xFE, 0x82,
            "84 00 04 00 01 02");
  dec2_inst("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 "
            "00 82 87",
            0xFE, 0x83, "74 00 04 00 01 96 00 00 00 02 AA 00 00 00");
  dec2_inst("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05", 0xFE,
            0x92, "01 90 00 02 00 02 92 00 01 00");
  dec2_inst("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 "
            "B7 68",
            0xFE, 0x93, "01 20 00 02 00 A0 00 02 1F 00 01 00 50");
  dec2_inst("FF FF FD 00 01 06 00 03 40 00 01 DB 66", 1, 0x03, "40 00 01");
  dec2_inst("FF FF FD 00 01 06 00 03 40 00 00 DE E6", 1, 0x03, "40 00 00");
  dec2_inst("FF FF FD 00 01 09 00 03 74 00 00 08 00 00 42 89", 1, 0x03,
            "74 00 00 08 00 00");
  dec2_inst("FF FF FD 00 01 09 00 03 70 00 64 00 00 00 F5 39", 1, 0x03,
            "70 00 64 00 00 00");
  dec2_inst("FF FF FD 00 01 09 00 03 6C 00 32 00 00 00 F3 A1", 1, 0x03,
            "6C 00 32 00 00 00");
  dec2_inst("FF FF FD 00 01 06 00 03 0B 00 03 48 E3", 1, 0x03, "0B 00 03");
  dec2_inst("FF FF FD 00 01 07 00 02 46 00 01 00 3C A3", 1, 0x02,
            "46 00 01 00");
  dec2_inst("FF FF FD 00 FE 16 00 83 74 00 04 00 01 00 04 00 00 02 00 08 00 "
            "00 03 00 0C 00 00 24 49",
            0xFE, 0x83,
            "74 00 04 00 01 00 04 00 00 02 00 08 00 00 03 00 0C 00 00");
  dec2_inst("FF FF FD 00 FE 0A 00 82 84 00 04 00 01 02 03 2A 6C", 0xFE, 0x82,
            "84 00 04 00 01 02 03");
  /* D32 unstuffed: the data is FF FF FD 00 again. */
  dec2_inst("FF FF FD 00 01 0A 00 03 00 00 FF FF FD FD 00 61 94", 1, 0x03,
            "00 00 FF FF FD 00");
}

static void test_p2_decode_status(void **state) {
  (void)state;
  /* D2 / D4: ping replies, model 1030 and firmware 38. */
  dec2_status("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", 1, 0, "06 04 26", 0);
  assert_int_equal(tn_dxl_get_u16(pk.params), 1030);
  assert_int_equal(pk.params[2], 38);
  dec2_status("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D", 2, 0, "06 04 26", 0);
  /* D6: Present Position 166. */
  dec2_status("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0", 1, 0,
              "A6 00 00 00", 0);
  assert_int_equal(tn_dxl_get_s32(pk.params), 166);
  dec2_status("FF FF FD 00 01 04 00 55 00 A1 0C", 1, 0, "", 0); /* D8 */
  /* D15: 2079. */
  dec2_status("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE", 2, 0,
              "1F 08 00 00", 0);
  assert_int_equal(tn_dxl_get_s32(pk.params), 2079);
  /* D18: bulk read replies, voltage 11.9 V (0x77) and 36 degC (0x24). */
  dec2_status("FF FF FD 00 01 06 00 55 00 77 00 C3 69", 1, 0, "77 00", 0);
  assert_int_equal(tn_dxl_get_u16(pk.params), 119);
  dec2_status("FF FF FD 00 02 05 00 55 00 24 8B A9", 2, 0, "24", 0);
  /* D29: 2048. */
  dec2_status("FF FF FD 00 01 08 00 55 00 00 08 00 00 1C 38", 1, 0,
              "00 08 00 00", 0);
  assert_int_equal(tn_dxl_get_s32(pk.params), 2048);
  /* D30: Alert alone is not a failed instruction. */
  dec2_status("FF FF FD 00 01 04 00 55 80 A2 8F", 1, 0x80, "", 0);
  assert_true(pk.error & TN_DXL2_ERR_ALERT);
  /* D31: the servo saw a CRC error in our packet. */
  dec2_status("FF FF FD 00 01 04 00 55 03 AB 0C", 1, 0x03, "", TN_EDEVICE);
  assert_int_equal(pk.error & TN_DXL2_ERR_RESULT_MASK, TN_DXL2_RESULT_CRC);
}

static void test_p2_error_bits(void **state) {
  (void)state;
  static const char *names[8] = {"ok",
                                 "result fail",
                                 "instruction error",
                                 "CRC error",
                                 "data range error",
                                 "data length error",
                                 "data limit error",
                                 "access error"};
  for (int alert = 0; alert <= 1; alert++) {
    for (int code = 0; code <= 7; code++) {
      uint8_t err = (uint8_t)(code | (alert ? 0x80 : 0));
      uint8_t p[3] = {err, 0x12, 0x34}, b[32];
      int n = tn_dxl2_encode(b, sizeof b, 7, TN_DXL_INST_STATUS, p, 3);
      assert_int_equal(n, 13);
      int rc = tn_dxl2_reply_decode(b, (size_t)n, 7, 2, &pk);
      assert_int_equal(rc, code ? TN_EDEVICE : 0);
      assert_int_equal(pk.error, err);
      assert_int_equal(pk.n_params, 2);
      assert_int_equal(pk.params[1], 0x34);
      assert_string_equal(tn_dxl2_result_name(err), names[code]);
    }
  }
  assert_string_equal(tn_dxl2_result_name(0x08), "unknown");
  /* Result codes are distinct named constants matching the e-Manual. */
  assert_int_equal(TN_DXL2_RESULT_DATA_LIMIT, 6);
  assert_int_equal(TN_DXL2_RESULT_ACCESS, 7);
}

static void test_p2_malformed(void **state) {
  (void)state;
  uint8_t b[64], c[64];
  size_t n = tn_test_hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0", b);
  /* Every truncation is short, never read past len (ASan watches). */
  for (size_t k = 0; k < n; k++) {
    uint8_t *t = malloc(k ? k : 1);
    memcpy(t, b, k);
    assert_int_equal(tn_dxl2_reply_decode(t, k, 1, 4, &pk), TN_ESHORT);
    free(t);
  }
  /* One byte too many. */
  memcpy(c, b, n);
  c[n] = 0x00;
  assert_int_equal(tn_dxl2_reply_decode(c, n + 1, 1, 4, &pk), TN_ELONG);
  /* Corrupt each CRC byte, then each data byte. */
  for (size_t k = 7; k < n; k++) {
    memcpy(c, b, n);
    c[k] ^= 0x01;
    assert_int_equal(tn_dxl2_reply_decode(c, n, 1, 4, &pk), TN_ECRC);
  }
  /* Header damage is a protocol error, not a CRC one. */
  for (size_t k = 0; k < 4; k++) {
    memcpy(c, b, n);
    c[k] ^= 0x01;
    assert_int_equal(tn_dxl2_reply_decode(c, n, 1, 4, &pk), TN_EPROTO);
  }
  /* Wrong servo, wrong data count. */
  assert_int_equal(tn_dxl2_reply_decode(b, n, 2, 4, &pk), TN_EBADID);
  assert_int_equal(tn_dxl2_reply_decode(b, n, 1, 5, &pk), TN_ESHORT);
  assert_int_equal(tn_dxl2_reply_decode(b, n, 1, 2, &pk), TN_ELONG);
  assert_int_equal(tn_dxl2_reply_decode(b, n, 1, -1, &pk), 0);
  /* An instruction packet where a status was expected (our own echo). */
  n = tn_test_hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", c);
  assert_int_equal(tn_dxl2_reply_decode(c, n, 1, 4, &pk), TN_EPROTO);
  /* LEN below the minimum. */
  uint8_t m[10] = {0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x02, 0x00, 0x55, 0, 0};
  uint16_t crc = tn_dxl2_crc16(0, m, 8);
  tn_dxl_put_u16(m + 8, crc);
  assert_int_equal(tn_dxl2_packet_decode(m, 10, &pk), TN_EPROTO);
  /* A status with no ERR byte (LEN 3, INST 0x55). */
  uint8_t e[3] = {0}, o[16];
  int k = tn_dxl2_encode(o, sizeof o, 1, TN_DXL_INST_STATUS, e, 0);
  assert_int_equal(k, 10);
  assert_int_equal(tn_dxl2_status_decode(o, 10, &pk), TN_ESHORT);
  /* Missing stuffing: a body FF FF FD 00 with a CRC that is right for it. */
  uint8_t s[16] = {0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x08, 0x00,
                   0x55, 0x00, 0xFF, 0xFF, 0xFD, 0x00};
  crc = tn_dxl2_crc16(0, s, 13);
  tn_dxl_put_u16(s + 13, crc);
  assert_int_equal(tn_dxl2_status_decode(s, 15, &pk), TN_EPROTO);
  /* ... and at the very end of the body. */
  s[5] = 0x07;
  crc = tn_dxl2_crc16(0, s, 12);
  tn_dxl_put_u16(s + 12, crc);
  assert_int_equal(tn_dxl2_status_decode(s, 14, &pk), TN_EPROTO);
  /* IDs 0xFD and 0xFF are not servos. */
  e[0] = 0;
  assert_int_equal(tn_dxl2_encode(o, sizeof o, 0xFD, 1, NULL, 0), TN_EINVAL);
  assert_int_equal(tn_dxl2_encode(o, sizeof o, 0xFF, 1, NULL, 0), TN_EINVAL);
  /* Too many parameters to hold. */
  static uint8_t big[TN_DXL_MAX_PARAMS + 1], bo[TN_DXL_MAX_PARAMS + 32];
  k = tn_dxl2_encode(bo, sizeof bo, 1, TN_DXL_INST_STATUS, big, sizeof big);
  assert_true(k > 0);
  assert_int_equal(tn_dxl2_status_decode(bo, (size_t)k, &pk), TN_ELONG);
}

static void test_p2_small_buffers(void **state) {
  (void)state;
  uint8_t sw[8] = {1, 2, 3, 4, 5, 6, 7, 8}, ids[2] = {1, 2};
  uint8_t full[64];
  int n = tn_dxl2_sync_write_encode(full, sizeof full, 116, 4, ids, sw, 2);
  assert_int_equal(n, 24);
  for (int cap = 0; cap < n; cap++) {
    uint8_t o[64];
    memset(o, 0x5A, sizeof o);
    assert_int_equal(
        tn_dxl2_sync_write_encode(o, (size_t)cap, 116, 4, ids, sw, 2),
        TN_ELIMIT);
    for (int i = cap; i < 64; i++)
      assert_int_equal(o[i], 0x5A);
  }
  assert_int_equal(tn_dxl2_factory_reset_encode(full, 64, 1, 0x05), TN_EINVAL);
  assert_int_equal(tn_dxl2_sync_read_encode(full, 64, 132, 4, ids, 0),
                   TN_EINVAL);
}

static void test_p2_stuffing_roundtrip(void **state) {
  (void)state;
  tn_test_rng r;
  tn_test_rng_seed(&r, 5);
  static const uint8_t alphabet[4] = {0xFF, 0xFD, 0x00, 0x55};
  for (int it = 0; it < 3000; it++) {
    uint8_t p[64], out[128];
    size_t n = tn_test_rng_u64(&r) % 40;
    for (size_t i = 0; i < n; i++)
      p[i] = alphabet[tn_test_rng_u64(&r) % 4];
    int k = tn_dxl2_encode(out, sizeof out, 3, TN_DXL_INST_WRITE, p, n);
    assert_true(k >= (int)(n + 10));
    /* No unstuffed FF FF FD may remain in the body. */
    for (int i = TN_DXL2_HEADER_LEN; i + 3 < k - 2; i++)
      if (out[i] == 0xFF && out[i + 1] == 0xFF && out[i + 2] == 0xFD)
        assert_int_equal(out[i + 3], 0xFD);
    assert_int_equal(tn_dxl2_packet_decode(out, (size_t)k, &pk), 0);
    assert_int_equal(pk.n_params, n);
    assert_memory_equal(pk.params, p, n);
    /* The finder must not take a stuffed body for a header. */
    size_t off, fl;
    assert_int_equal(tn_dxl2_frame_find(out, (size_t)k, &off, &fl), 1);
    assert_int_equal(off, 0);
    assert_int_equal(fl, (size_t)k);
  }
}

static void test_p2_frame_finder(void **state) {
  (void)state;
  uint8_t s[128];
  size_t n = 0;
  n += tn_test_hex("00 FF 12 FF FF FD 07", s + n); /* garbage */
  size_t a = n;
  n += tn_test_hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0",
                   s + n); /* D6 */
  n += tn_test_hex("FF FF", s + n);
  size_t b = n;
  n += tn_test_hex("FF FF FD 00 01 04 00 55 00 A1 0C", s + n); /* D8 */
  size_t off, fl;
  assert_int_equal(tn_dxl2_frame_find(s, n, &off, &fl), 1);
  assert_int_equal(off, a);
  assert_int_equal(fl, 15);
  assert_int_equal(tn_dxl2_reply_decode(s + off, fl, 1, 4, &pk), 0);
  size_t pos = off + fl;
  assert_int_equal(tn_dxl2_frame_find(s + pos, n - pos, &off, &fl), 1);
  assert_int_equal(pos + off, b);
  assert_int_equal(tn_dxl2_reply_decode(s + pos + off, fl, 1, 0, &pk), 0);
  /* Byte-at-a-time arrival: incomplete until the last byte. */
  for (size_t k = a; k < a + 15; k++) {
    int f = tn_dxl2_frame_find(s, k, &off, &fl);
    assert_int_equal(f, 0);
    assert_true(off <= a);
  }
  /* Pure garbage can all be dropped; a trailing FF FF FD is kept. */
  uint8_t g[6] = {1, 2, 3, 0xFF, 0xFF, 0xFD};
  assert_int_equal(tn_dxl2_frame_find(g, 6, &off, &fl), 0);
  assert_int_equal(off, 3);
  /* A false header with an impossible LEN is skipped. */
  uint8_t f[32];
  size_t m = tn_test_hex("FF FF FD 00 01 FF FF", f);
  m += tn_test_hex("FF FF FD 00 01 04 00 55 00 A1 0C", f + m);
  assert_int_equal(tn_dxl2_frame_find(f, m, &off, &fl), 1);
  assert_int_equal(off, 7);
  /* A corrupt candidate: decode fails with CRC, resuming at off+1 finds the
   * real frame that followed the false header. */
  m = tn_test_hex("FF FF FD 00 02 04 00", f);
  m += tn_test_hex("FF FF FD 00 01 04 00 55 00 A1 0C", f + m);
  assert_int_equal(tn_dxl2_frame_find(f, m, &off, &fl), 1);
  assert_int_equal(off, 0);
  assert_int_equal(tn_dxl2_packet_decode(f, fl, &pk), TN_ECRC);
  assert_int_equal(tn_dxl2_frame_find(f + 1, m - 1, &off, &fl), 1);
  assert_int_equal(off + 1, 7);
  assert_int_equal(tn_dxl2_reply_decode(f + 7, fl, 1, 0, &pk), 0);
}

/* ---- Protocol 1.0 ---- */

static void dec1(const char *vec, int status, uint8_t id, uint8_t b4,
                 const char *params) {
  uint8_t b[64], pe[64];
  size_t n = tn_test_hex(vec, b), np = tn_test_hex(params, pe);
  if (status) {
    assert_int_equal(tn_dxl1_status_decode(b, n, &pk), 0);
    assert_int_equal(pk.error, b4);
    /* The status vector is reproduced by the encoder too. */
    uint8_t out[64];
    assert_int_equal(tn_dxl1_encode(out, sizeof out, id, b4, pe, np), (int)n);
    assert_memory_equal(out, b, n);
  } else {
    assert_int_equal(tn_dxl1_packet_decode(b, n, &pk), 0);
    assert_int_equal(pk.inst, b4);
  }
  assert_int_equal(pk.id, id);
  assert_int_equal(pk.n_params, np);
  assert_memory_equal(pk.params, pe, np);
  size_t off, fl;
  assert_int_equal(tn_dxl1_frame_find(b, n, &off, &fl), 1);
  assert_int_equal(off, 0);
  assert_int_equal(fl, n);
}

static void test_p1_vectors(void **state) {
  (void)state;
  const uint8_t p1[3] = {0x0C, 0x64, 0xAA};
  EXPECT_ENC(tn_dxl1_encode(out, cap, 1, 0x03, p1, 3),
             "FF FF 01 05 03 0C 64 AA DC");
  dec1("FF FF 01 05 03 0C 64 AA DC", 0, 1, 3, "0C 64 AA");
  EXPECT_ENC(tn_dxl1_ping_encode(out, cap, 1), "FF FF 01 02 01 FB");
  dec1("FF FF 01 02 01 FB", 0, 1, 1, "");
  dec1("FF FF 01 02 00 FC", 1, 1, 0, "");
  EXPECT_ENC(tn_dxl1_read_encode(out, cap, 1, TN_DXL_AX_PRESENT_TEMPERATURE, 1),
             "FF FF 01 04 02 2B 01 CC");
  dec1("FF FF 01 04 02 2B 01 CC", 0, 1, 2, "2B 01");
  dec1("FF FF 01 03 00 20 DB", 1, 1, 0, "20");
  assert_int_equal(pk.params[0], 32);
  const uint8_t one = 1;
  EXPECT_ENC(tn_dxl1_write_encode(out, cap, TN_DXL_BROADCAST_ID, TN_DXL_AX_ID,
                                  &one, 1),
             "FF FF FE 04 03 03 01 F6");
  dec1("FF FF FE 04 03 03 01 F6", 0, 0xFE, 3, "03 01");
  const uint8_t g500[2] = {0xF4, 0x01};
  EXPECT_ENC(
      tn_dxl1_reg_write_encode(out, cap, 1, TN_DXL_AX_GOAL_POSITION, g500, 2),
      "FF FF 01 05 04 1E F4 01 E2");
  dec1("FF FF 01 05 04 1E F4 01 E2", 0, 1, 4, "1E F4 01");
  EXPECT_ENC(tn_dxl1_action_encode(out, cap, TN_DXL_BROADCAST_ID),
             "FF FF FE 02 05 FA");
  dec1("FF FF FE 02 05 FA", 0, 0xFE, 5, "");
  EXPECT_ENC(tn_dxl1_factory_reset_encode(out, cap, 0), "FF FF 00 02 06 F7");
  dec1("FF FF 00 02 06 F7", 0, 0, 6, "");
  dec1("FF FF 00 02 00 FD", 1, 0, 0, "");
  const uint8_t ids[2] = {0, 1};
  const uint8_t data[8] = {0x10, 0x00, 0x50, 0x01, 0x20, 0x02, 0x60, 0x03};
  EXPECT_ENC(tn_dxl1_sync_write_encode(out, cap, TN_DXL_AX_GOAL_POSITION, 4,
                                       ids, data, 2),
             "FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67");
  dec1("FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67", 0, 0xFE, 0x83,
       "1E 04 00 10 00 50 01 01 20 02 60 03");
  tn_dxl_bulk_item br[2] = {{1, 30, 2, NULL}, {2, 36, 2, NULL}};
  EXPECT_ENC(tn_dxl1_bulk_read_encode(out, cap, br, 2),
             "FF FF FE 09 92 00 02 01 1E 02 02 24 1D");
  dec1("FF FF FE 09 92 00 02 01 1E 02 02 24 1D", 0, 0xFE, 0x92,
       "00 02 01 1E 02 02 24");
  dec1("FF FF 01 04 00 00 80 7A", 1, 1, 0, "00 80");
  assert_int_equal(tn_dxl_get_u16(pk.params), 0x8000);
  dec1("FF FF 02 04 00 00 80 79", 1, 2, 0, "00 80");
  dec1("FF FF 01 02 24 D8", 1, 1, 0x24, "");
  assert_true(pk.error & TN_DXL1_ERR_OVERLOAD);
  assert_true(pk.error & TN_DXL1_ERR_OVERHEATING);
  const uint8_t g512[2] = {0x00, 0x02};
  EXPECT_ENC(
      tn_dxl1_write_encode(out, cap, 1, TN_DXL_AX_GOAL_POSITION, g512, 2),
      "FF FF 01 05 03 1E 00 02 D6");
  dec1("FF FF 01 05 03 1E 00 02 D6", 0, 1, 3, "1E 00 02");
  /* Status encoder check: P11 via the generic encoder. */
  EXPECT_ENC(tn_dxl1_encode(out, cap, 1, 0x24, NULL, 0), "FF FF 01 02 24 D8");
}

static void test_p1_error_bits(void **state) {
  (void)state;
  static const uint8_t bits[7] = {
      TN_DXL1_ERR_VOLTAGE,    TN_DXL1_ERR_ANGLE_LIMIT, TN_DXL1_ERR_OVERHEATING,
      TN_DXL1_ERR_RANGE,      TN_DXL1_ERR_CHECKSUM,    TN_DXL1_ERR_OVERLOAD,
      TN_DXL1_ERR_INSTRUCTION};
  for (int i = 0; i < 7; i++) {
    assert_int_equal(bits[i], 1 << i);
    uint8_t b[16], d[2] = {0x34, 0x12};
    int n = tn_dxl1_encode(b, sizeof b, 9, bits[i], d, 2);
    assert_int_equal(n, 8);
    assert_int_equal(tn_dxl1_reply_decode(b, 8, 9, 2, &pk), TN_EDEVICE);
    assert_int_equal(pk.error, bits[i]);
    assert_int_equal(tn_dxl_get_u16(pk.params), 0x1234);
  }
  /* Bit 7 is never set by a servo. */
  uint8_t b[8];
  int n = tn_dxl1_encode(b, sizeof b, 9, 0x80, NULL, 0);
  assert_int_equal(tn_dxl1_status_decode(b, (size_t)n, &pk), TN_EPROTO);
}

static void test_p1_malformed(void **state) {
  (void)state;
  uint8_t b[16], c[16];
  size_t n = tn_test_hex("FF FF 01 03 00 20 DB", b);
  for (size_t k = 0; k < n; k++)
    assert_int_equal(tn_dxl1_reply_decode(b, k, 1, 1, &pk), TN_ESHORT);
  memcpy(c, b, n);
  c[n] = 0;
  assert_int_equal(tn_dxl1_reply_decode(c, n + 1, 1, 1, &pk), TN_ELONG);
  for (size_t k = 4; k < n; k++) {
    memcpy(c, b, n);
    c[k] ^= 0x40;
    assert_int_equal(tn_dxl1_reply_decode(c, n, 1, 1, &pk), TN_ECRC);
  }
  memcpy(c, b, n);
  c[1] = 0xFE;
  assert_int_equal(tn_dxl1_reply_decode(c, n, 1, 1, &pk), TN_EPROTO);
  assert_int_equal(tn_dxl1_reply_decode(b, n, 2, 1, &pk), TN_EBADID);
  assert_int_equal(tn_dxl1_reply_decode(b, n, 1, 2, &pk), TN_ESHORT);
  assert_int_equal(tn_dxl1_reply_decode(b, n, 1, 0, &pk), TN_ELONG);
  /* LEN 1 would leave no room for the ERR byte. */
  uint8_t l1[6] = {0xFF, 0xFF, 0x01, 0x01, 0x00, 0x00};
  l1[5] = tn_dxl1_checksum(l1, 5);
  assert_int_equal(tn_dxl1_packet_decode(l1, 6, &pk), TN_EPROTO);
  uint8_t o[8];
  assert_int_equal(tn_dxl1_ping_encode(o, 5, 1), TN_ELIMIT);
  assert_int_equal(tn_dxl1_ping_encode(o, 8, 0xFF), TN_EINVAL);
}

static void test_p1_frame_finder(void **state) {
  (void)state;
  uint8_t s[64];
  size_t n = tn_test_hex(
      "FF 00 FF FF FF 01 04 00 00 80 7A FF FF 02 04 00 00 80 79", s);
  size_t off, fl;
  assert_int_equal(tn_dxl1_frame_find(s, n, &off, &fl), 1);
  assert_int_equal(off, 3);
  assert_int_equal(fl, 8);
  assert_int_equal(tn_dxl1_reply_decode(s + off, fl, 1, 2, &pk), 0);
  size_t pos = off + fl;
  assert_int_equal(tn_dxl1_frame_find(s + pos, n - pos, &off, &fl), 1);
  assert_int_equal(tn_dxl1_reply_decode(s + pos + off, fl, 2, 2, &pk), 0);
  for (size_t k = 3; k < 11; k++) {
    assert_int_equal(tn_dxl1_frame_find(s, k, &off, &fl), 0);
    assert_true(off <= 3);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_crc16),
      cmocka_unit_test(test_p2_encoders),
      cmocka_unit_test(test_p2_decode_instructions),
      cmocka_unit_test(test_p2_decode_status),
      cmocka_unit_test(test_p2_error_bits),
      cmocka_unit_test(test_p2_malformed),
      cmocka_unit_test(test_p2_small_buffers),
      cmocka_unit_test(test_p2_stuffing_roundtrip),
      cmocka_unit_test(test_p2_frame_finder),
      cmocka_unit_test(test_p1_vectors),
      cmocka_unit_test(test_p1_error_bits),
      cmocka_unit_test(test_p1_malformed),
      cmocka_unit_test(test_p1_frame_finder),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
