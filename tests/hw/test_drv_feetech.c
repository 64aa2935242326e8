/* Driver "feetech" over a real pseudo-terminal against servos played by a
 * responder thread in this file (a memory table per ID, not an emulator):
 * round trips in both byte orders, the exact Sync Write / Sync Read bytes,
 * sign-magnitude negative positions, clamping on the wire, speed and
 * acceleration registers, ping and status, and every fault (silence within
 * the deadline, bad checksum, wrong ID, short reply, status bits, unplug),
 * each counted by kind. Timing is asserted as bounds only. */
#include "hwtest.c"
#include "hwtest_dev.h"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/feetech_proto.h"

#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>

#define SLACK_NS (1000 * TN_NS_PER_MS)

enum fault { F_NONE, F_SILENT, F_BAD_CRC, F_WRONG_ID, F_SHORT, F_STATUS };

typedef struct bus {
  int present[8];
  uint8_t table[8][128];
  atomic_int fault;
  atomic_int fault_id;
} bus;

static bus B;

static int faulty(bus *b, uint8_t id, int f) {
  int fid = atomic_load(&b->fault_id);
  return atomic_load(&b->fault) == f && (fid < 0 || fid == id);
}

static void answer(bus *b, uint8_t id, const uint8_t *data, size_t n,
                   uint8_t *tx, size_t cap, size_t *tx_len) {
  if (faulty(b, id, F_SILENT))
    return;
  uint8_t *out = tx + *tx_len;
  /* Every reply's status byte is the Status register (65). */
  uint8_t st = (uint8_t)(b->table[id][TN_FT_STS_STATUS] |
                         (faulty(b, id, F_STATUS) ? TN_FT_ERR_OVERLOAD : 0));
  uint8_t rid = faulty(b, id, F_WRONG_ID) ? (uint8_t)(id + 1) : id;
  int k = tn_ft_encode(out, cap - *tx_len, rid, st, data, n);
  assert_true(k > 0);
  if (faulty(b, id, F_BAD_CRC))
    out[k - 1] ^= 0x33;
  if (faulty(b, id, F_SHORT))
    k -= 2;
  *tx_len += (size_t)k;
}

static void table_write(bus *b, uint8_t id, unsigned addr, const uint8_t *v,
                        size_t n) {
  if (id >= 8 || !b->present[id] || addr + n > 128)
    return;
  memcpy(b->table[id] + addr, v, n);
  if (addr == TN_FT_STS_GOAL_POSITION)
    memcpy(b->table[id] + TN_FT_STS_PRESENT_POSITION, v, 2);
}

static size_t servo_bus(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                        size_t cap, size_t *tx_len) {
  bus *b = user;
  size_t off, fl;
  if (!tn_ft_frame_find(rx, n, &off, &fl))
    return off;
  tn_ft_packet pk;
  if (tn_ft_packet_decode(rx + off, fl, &pk))
    return off + 1;
  const uint8_t *q = pk.params;
  int mine = pk.id < 8 && b->present[pk.id];
  switch (pk.inst) {
  case TN_FT_INST_PING:
    if (mine)
      answer(b, pk.id, NULL, 0, tx, cap, tx_len);
    break;
  case TN_FT_INST_READ:
    if (mine && q[0] + q[1] <= 128)
      answer(b, pk.id, b->table[pk.id] + q[0], q[1], tx, cap, tx_len);
    break;
  case TN_FT_INST_SYNC_WRITE:
    for (size_t i = 2; i + 1 + q[1] <= pk.n_params; i += 1 + q[1])
      table_write(b, q[i], q[0], q + i + 1, q[1]);
    break;
  case TN_FT_INST_SYNC_READ:
    for (size_t i = 2; i < pk.n_params; i++)
      if (q[i] < 8 && b->present[q[i]])
        answer(b, q[i], b->table[q[i]] + q[0], q[1], tx, cap, tx_len);
    break;
  default:
    break;
  }
  return off + fl;
}

typedef hwfx fx;

static const double UPR = 4096.0 / (2.0 * M_PI);

static void fx_open(fx *f, const char *const *kv, int n_kv,
                    const tn_dev_channel *ch, int n_ch, int want) {
  memset(f, 0, sizeof *f);
  memset(&B, 0, sizeof B);
  atomic_store(&B.fault, F_NONE);
  atomic_store(&B.fault_id, -1);
  for (int id = 1; id <= 3; id++) {
    B.present[id] = 1;
    B.table[id][TN_FT_STS_FIRMWARE_MAJOR] = 3;
    B.table[id][TN_FT_STS_FIRMWARE_MINOR] = 10;
    B.table[id][TN_FT_STS_MODEL_MAJOR] = 9;
    B.table[id][TN_FT_STS_MODEL_MINOR] = 3;
  }
  f->p = tn_hwtest_pty_open(1000000);
  assert_non_null(f->p);
  assert_int_equal(tn_hwtest_responder_start(f->p, servo_bus, &B), 0);
  hwfx_open_dev(f, "legs", "feetech", kv, n_kv, ch, n_ch, want);
}

/* A ping is answered only after the frames before it were processed. */
static void sync_point(fx *f) {
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f->d, 1, &info), 0);
}

static const tn_dev_channel CH[3] = {
    {1, 2048, 4096.0 / (2.0 * M_PI), 0, 4095},
    {2, 2048, 4096.0 / (2.0 * M_PI), 0, 4095},
    {3, 2048, 4096.0 / (2.0 * M_PI), 1000, 2500},
};

static void test_sts_round_trip_and_clamp(void **state) {
  (void)state;
  fx f;
  fx_open(&f, NULL, 0, CH, 3, 0);
  tn_hwtest_received_clear(f.p);
  const double a[3] = {0.5, -0.25, 1.0}; /* 2374, 1885, 2700 -> 2500 */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 3, 0), 0);
  hwfx_expect_wire(&f, "FF FF FE 0D 83 2A 02 01 46 09 02 5D 07 03 C4 09 BF");
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 1);
  tn_hwtest_received_clear(f.p);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  /* Sync Read request: the bytes of vector F11. */
  uint8_t got[32], f11[11];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 11);
  tn_hwtest_hex("FF FF FE 07 82 38 02 01 02 03 38", f11, 11);
  assert_memory_equal(got, f11, 11);
  assert_true(fabs(r[0] - 0.5) <= 0.5 / UPR);
  assert_true(fabs(r[1] + 0.25) <= 0.5 / UPR);
  assert_true(fabs(r[2] - (2500 - 2048) / UPR) < 1e-9);
  hwfx_close(&f);
}

static void test_sts_negative_and_limits(void **state) {
  (void)state;
  /* Multi-turn style channel around 0: negative goals in sign-magnitude. */
  const tn_dev_channel ch[1] = {{1, 0, 4096.0 / (2.0 * M_PI), -4095, 4095}};
  fx f;
  fx_open(&f, NULL, 0, ch, 1, 0);
  tn_hwtest_received_clear(f.p);
  const double a[1] = {-0.5}; /* -325.9 -> -326 = 0x8146 */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 1, 0), 0);
  hwfx_expect_wire(&f, "FF FF FE 07 83 2A 02 01 46 81 83");
  double r[1];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 1), 0);
  assert_true(fabs(r[0] + 326 / UPR) < 1e-9);
  /* Torque on: Sync Write of 40. 1 rad/s = 652 steps/s at 46; 1000 rad/s^2
   * = 6519 units of 100 steps/s^2, capped at 254. */
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_set_torque(f.d, -1, 1), 0);
  hwfx_expect_wire(&f, "FF FF FE 06 83 28 01 01 01 4D");
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1.0), 0);
  assert_int_equal(tn_dev_set_accel(f.d, 0, 1000.0), 0);
  sync_point(&f);
  assert_int_equal(B.table[1][TN_FT_STS_TORQUE_ENABLE], 1);
  assert_int_equal(tn_ft_get_u16(TN_FT_STS, B.table[1] + TN_FT_STS_GOAL_SPEED),
                   652);
  assert_int_equal(B.table[1][TN_FT_STS_ACCELERATION], 254);
  assert_int_equal(tn_dev_set_accel(f.d, 0, 1.0), 0); /* 6.5 -> 7 */
  sync_point(&f);
  assert_int_equal(B.table[1][TN_FT_STS_ACCELERATION], 7);
  hwfx_close(&f);
}

static void test_scs_big_endian(void **state) {
  (void)state;
  static const char *const kv[] = {"family", "scs"};
  const double upr = 1023.0 / (200.0 * M_PI / 180.0);
  const tn_dev_channel ch[2] = {{1, 512, upr, 0, 1023}, {2, 512, upr, 0, 1023}};
  fx f;
  fx_open(&f, kv, 1, ch, 2, 0);
  tn_hwtest_received_clear(f.p);
  const double a[2] = {0.3, -0.3}; /* 599.9 -> 600, 424.1 -> 424 */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 2, 0), 0);
  hwfx_expect_wire(&f, "FF FF FE 0A 83 2A 02 01 02 58 02 01 A8 42");
  tn_hwtest_received_clear(f.p);
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  /* SCS reads one servo at a time (no Sync Read by default). */
  uint8_t got[32], f2[8];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 16);
  tn_hwtest_hex("FF FF 01 04 02 38 02 BE", f2, 8);
  assert_memory_equal(got, f2, 8);
  assert_true(fabs(r[0] - 0.3) <= 0.5 / upr);
  assert_true(fabs(r[1] + 0.3) <= 0.5 / upr);
  assert_false(tn_dev_caps(f.d) & TN_DEV_CAP_SPEED);
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1.0), TN_ENOTSUP);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 2, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 14 + 16);
  assert_int_equal(w.rx_bytes, 16);
  hwfx_close(&f);
}

static void test_ping_status_wire(void **state) {
  (void)state;
  tn_dev_wire w0;
  fx f;
  fx_open(&f, NULL, 0, CH, 3, 0);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 2, &info), 0);
  assert_int_equal(info.model_number, 0x0903);
  assert_string_equal(info.model, "Feetech STS model 9.3");
  assert_string_equal(info.firmware, "3.10");
  assert_int_equal(tn_dev_ping(f.d, 6, &info), TN_ETIMEOUT);
  B.table[3][TN_FT_STS_STATUS] = TN_FT_ERR_OVERLOAD | TN_FT_ERR_TEMPERATURE;
  B.table[1][TN_FT_STS_TORQUE_ENABLE] = 1;
  tn_dev_status s;
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_read_status(f.d, 2, &s), 0);
  /* The health poll: one Read of Torque Enable (40, 1 byte); the reply's
   * status byte carries the errors. */
  uint8_t got[32], want[8];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 8);
  tn_hwtest_hex("FF FF 03 04 02 28 01 CD", want, 8);
  assert_memory_equal(got, want, 8);
  assert_int_equal(s.error_bits, 0x24);
  assert_int_equal(s.moving, -1);
  assert_int_equal(s.torque, 0);
  char text[96];
  tn_dev_error_bits_describe(f.d, s.error_bits, text, sizeof text);
  assert_string_equal(text, "temperature, overload");
  int fch = -2;
  assert_int_equal(tn_dev_faults_take(f.d, &fch), 0x24);
  assert_int_equal(fch, 2);
  assert_int_equal(tn_dev_read_status(f.d, 0, &s), 0);
  assert_int_equal(s.error_bits, 0);
  assert_int_equal(s.torque, 1);
  assert_int_equal(tn_dev_wire_get(f.d, 1, TN_DEV_WIRE_STATUS, &w0), 0);
  assert_int_equal(w0.tx_bytes, 8);
  assert_int_equal(w0.rx_bytes, 7);
  assert_int_equal(w0.replies, 1);
  /* feetech_scs.md section 5: Sync Write L = 2 is 8 + 3n; 12 servos 44 B. */
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 12, 0, &w), 0);
  assert_int_equal(w.tx_bytes, 44);
  assert_int_equal(tn_dev_wire_time_ns(f.d, &w), 440000);
  assert_int_equal(tn_dev_wire_get(f.d, 3, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 17 + 11);
  assert_int_equal(w.rx_bytes, 24);
  assert_int_equal(w.frames, 2);
  assert_int_equal(w.replies, 3);
  hwfx_close(&f);
}

static void expect_fault(int fault, int fault_id, int want, int kind) {
  static const char *const kv[] = {"timeout_ms", "100"};
  fx f;
  fx_open(&f, kv, 1, CH, 3, 0);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  atomic_store(&B.fault_id, fault_id);
  atomic_store(&B.fault, fault);
  tn_ns t0 = tn_clock_now();
  int rc = tn_dev_read_positions(f.d, NULL, r, 3);
  tn_ns el = tn_clock_now() - t0;
  assert_int_equal(rc, want);
  hwfx_expect_one_err(&f, kind);
  if (want == TN_ETIMEOUT && fault_id < 0)
    assert_true(el >= 100 * TN_NS_PER_MS);
  assert_true(el < 100 * TN_NS_PER_MS + SLACK_NS);
  atomic_store(&B.fault, F_NONE);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  hwfx_close(&f);
}

static void test_faults(void **state) {
  (void)state;
  expect_fault(F_SILENT, -1, TN_ETIMEOUT, TN_DEV_ERR_TIMEOUT);
  /* Feetech servos skip an absent one and the next answers at once: the
   * driver names the silent servo rather than calling id 3 a wrong ID. */
  expect_fault(F_SILENT, 2, TN_ETIMEOUT, TN_DEV_ERR_TIMEOUT);
  expect_fault(F_BAD_CRC, -1, TN_ECRC, TN_DEV_ERR_CRC);
  expect_fault(F_WRONG_ID, 3, TN_EBADID, TN_DEV_ERR_BADID);
  expect_fault(F_SHORT, 3, TN_ESHORT, TN_DEV_ERR_SHORT);
}

/* A status byte on a position reply is the servo's state, not a failed
 * read: the positions come back, the bits reach the fault queue with the
 * channel that carried them, and no error kind is counted. */
static void test_status_byte_is_a_fault(void **state) {
  (void)state;
  fx f;
  fx_open(&f, NULL, 0, CH, 3, 0);
  atomic_store(&B.fault_id, 2);
  atomic_store(&B.fault, F_STATUS);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  int fch = -2;
  assert_int_equal(tn_dev_faults_take(f.d, &fch), TN_FT_ERR_OVERLOAD);
  assert_int_equal(fch, 1);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  for (int k = 0; k < TN_DEV_ERR_COUNT; k++)
    assert_int_equal(st.err[k], 0);
  assert_int_equal(st.last_error_bits, TN_FT_ERR_OVERLOAD);
  hwfx_close(&f);
}

static void test_unplug(void **state) {
  (void)state;
  fx f;
  fx_open(&f, NULL, 0, CH, 3, 0);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  tn_hwtest_pty_hangup(f.p);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), TN_EGONE);
  const double a[3] = {0, 0, 0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 3, 0), TN_EGONE);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_GONE], 2);
  hwfx_close(&f);
}

static void test_open_checks(void **state) {
  (void)state;
  fx f;
  static const char *const fam[] = {"family", "hls2"};
  fx_open(&f, fam, 1, CH, 3, TN_EINVAL);
  hwfx_close(&f);
  static const char *const rd[] = {"read", "bulk"};
  fx_open(&f, rd, 1, CH, 3, TN_EINVAL);
  hwfx_close(&f);
  /* Channel limits past SCS's 1023 are clamped to the servo's range. */
  static const char *const scs[] = {"family", "scs"};
  fx_open(&f, scs, 1, CH, 3, 0);
  const double big[1] = {1.0}; /* 2700 */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, big, 1, 0), 0);
  sync_point(&f);
  assert_int_equal(
      tn_ft_get_u16(TN_FT_SCS, B.table[1] + TN_FT_STS_GOAL_POSITION), 1023);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 1);
  hwfx_close(&f);
  const tn_dev_channel dup[2] = {CH[0], CH[0]};
  fx_open(&f, NULL, 0, dup, 2, TN_EINVAL);
  hwfx_close(&f);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_sts_round_trip_and_clamp),
      cmocka_unit_test(test_sts_negative_and_limits),
      cmocka_unit_test(test_scs_big_endian),
      cmocka_unit_test(test_ping_status_wire),
      cmocka_unit_test(test_faults),
      cmocka_unit_test(test_status_byte_is_a_fault),
      cmocka_unit_test(test_unplug),
      cmocka_unit_test(test_open_checks),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
