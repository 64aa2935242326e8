/* Driver "lx16a" over a real pseudo-terminal against servos played by a
 * responder thread in this file (position, load and voltage per ID, not an
 * emulator): timed moves one frame per joint, the synced variant with its
 * broadcast MOVE_START, clamping on the wire, read-back, load/unload, ping,
 * and every fault (silence within the deadline, bad checksum, wrong ID,
 * short reply, a reply to another command, unplug), each counted by kind.
 * Timing is asserted as bounds only. */
#include "hwtest.c"
#include "hwtest_dev.h"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/lx16a_proto.h"

#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#define SLACK_NS (1000 * TN_NS_PER_MS)

enum fault {
  F_NONE,
  F_SILENT,
  F_BAD_CRC,
  F_WRONG_ID,
  F_SHORT,
  F_WRONG_CMD,
  F_SPLIT /* the reply arrives in two parts 10 ms apart */
};

typedef struct servo {
  int present;
  int16_t pos, pending;
  int loaded;
  uint16_t vin_mv;
} servo;

typedef struct bus {
  servo sv[8];
  atomic_int fault;
  tn_hwtest_pty *pty;
} bus;

static bus B;

static void answer(bus *b, uint8_t id, uint8_t cmd, const uint8_t *data,
                   size_t n, uint8_t *tx, size_t cap, size_t *tx_len) {
  int f = atomic_load(&b->fault);
  if (f == F_SILENT)
    return;
  uint8_t *out = tx + *tx_len;
  int k =
      tn_lx_encode(out, cap - *tx_len, f == F_WRONG_ID ? (uint8_t)(id + 1) : id,
                   f == F_WRONG_CMD ? TN_LX_VIN_READ : cmd, data, n);
  assert_true(k > 0);
  if (f == F_BAD_CRC)
    out[k - 1] ^= 0x01;
  if (f == F_SHORT)
    k -= 2;
  if (f == F_SPLIT) {
    /* The device side's own timing (a USB adapter's latency timer), not a
     * test waiting for an event: 10 ms is five times the inter-byte gap. */
    tn_hwtest_master_write(b->pty, out, 3);
    struct timespec ts = {0, 10 * 1000 * 1000};
    nanosleep(&ts, NULL);
    memmove(out, out + 3, (size_t)k - 3);
    k -= 3;
  }
  *tx_len += (size_t)k;
}

static size_t servo_bus(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                        size_t cap, size_t *tx_len) {
  bus *b = user;
  size_t off, fl;
  if (!tn_lx_frame_find(rx, n, &off, &fl))
    return off;
  tn_lx_packet pk;
  if (tn_lx_packet_decode(rx + off, fl, &pk))
    return off + 1;
  servo *s = pk.id < 8 && b->sv[pk.id].present ? &b->sv[pk.id] : NULL;
  const uint8_t *q = pk.params;
  switch (pk.cmd) {
  case TN_LX_MOVE_TIME_WRITE:
    if (s)
      s->pos = (int16_t)tn_lx_get_u16(q);
    break;
  case TN_LX_MOVE_TIME_WAIT_WRITE:
    if (s)
      s->pending = (int16_t)tn_lx_get_u16(q);
    break;
  case TN_LX_MOVE_START:
    for (int i = 0; i < 8; i++)
      if (b->sv[i].present && (pk.id == TN_LX_BROADCAST_ID || pk.id == i))
        b->sv[i].pos = b->sv[i].pending;
    break;
  case TN_LX_LOAD_OR_UNLOAD_WRITE:
    if (s)
      s->loaded = q[0];
    break;
  case TN_LX_POS_READ:
    if (s) {
      uint8_t p[2] = {(uint8_t)(s->pos & 0xFF),
                      (uint8_t)((uint16_t)s->pos >> 8)};
      answer(b, pk.id, pk.cmd, p, 2, tx, cap, tx_len);
    }
    break;
  case TN_LX_ID_READ:
    if (s)
      answer(b, pk.id, pk.cmd, &pk.id, 1, tx, cap, tx_len);
    break;
  case TN_LX_VIN_READ:
    if (s) {
      uint8_t p[2] = {(uint8_t)(s->vin_mv & 0xFF), (uint8_t)(s->vin_mv >> 8)};
      answer(b, pk.id, pk.cmd, p, 2, tx, cap, tx_len);
    }
    break;
  default:
    break;
  }
  return off + fl;
}

typedef hwfx fx;

static const double UPR = 1000.0 / (240.0 * M_PI / 180.0);

static const tn_dev_channel CH[2] = {
    {1, 500, 1000.0 / (240.0 * M_PI / 180.0), 0, 1000},
    {2, 500, 1000.0 / (240.0 * M_PI / 180.0), 100, 900},
};

static void fx_open(fx *f, const char *const *kv, int n_kv,
                    const tn_dev_channel *ch, int n_ch, int want) {
  memset(f, 0, sizeof *f);
  memset(&B, 0, sizeof B);
  atomic_store(&B.fault, F_NONE);
  for (int id = 1; id <= 2; id++)
    B.sv[id] = (servo){1, 500, 500, 0, 7400};
  f->p = tn_hwtest_pty_open(115200);
  assert_non_null(f->p);
  B.pty = f->p;
  assert_int_equal(tn_hwtest_responder_start(f->p, servo_bus, &B), 0);
  hwfx_open_dev(f, "head", "lx16a", kv, n_kv, ch, n_ch, want);
}

static void test_round_trip_and_clamp(void **state) {
  (void)state;
  fx f;
  fx_open(&f, NULL, 0, CH, 2, 0);
  tn_hwtest_received_clear(f.p);
  /* 0.5 rad = 619.4 -> 619; 3 rad = 1216 -> channel 2's max 900; 500 ms. */
  const double a[2] = {0.5, 3.0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 2, 500 * TN_NS_PER_MS),
                   0);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 1);
  assert_int_equal(st.frames_tx, 2); /* one frame per joint */
  hwfx_expect_wire(&f,
                   "55 55 01 07 01 6B 02 F4 01 94 55 55 02 07 01 84 03 F4 01 "
                   "79");
  tn_hwtest_received_clear(f.p);
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  uint8_t got[32], l3[6];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 12);
  tn_hwtest_hex("55 55 01 03 1C DF", l3, 6); /* vector L3 */
  assert_memory_equal(got, l3, 6);
  assert_true(fabs(r[0] - 0.5) <= 0.5 / UPR);
  assert_true(fabs(r[1] - 400 / UPR) < 1e-9);
  /* A servo pushed below 0 reads negative (two's complement). */
  B.sv[1].pos = -10;
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 1), 0);
  assert_true(fabs(r[0] - (-510) / UPR) < 1e-9);
  /* Load (torque) on both, one frame each (vector L7 for id 1). */
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_set_torque(f.d, -1, 1), 0);
  hwfx_expect_wire(&f, "55 55 01 04 1F 01 DA 55 55 02 04 1F 01 D9");
  assert_int_equal(B.sv[1].loaded, 1);
  assert_int_equal(B.sv[2].loaded, 1);
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1.0), TN_ENOTSUP);
  hwfx_close(&f);
}

static void test_synced_moves(void **state) {
  (void)state;
  static const char *const kv[] = {"move", "synced"};
  fx f;
  fx_open(&f, kv, 1, CH, 2, 0);
  tn_hwtest_received_clear(f.p);
  const double a[2] = {0.5, -0.5}; /* 619, 380.6 -> 381; no time: 0 ms */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 2, 0), 0);
  hwfx_expect_wire(&f,
                   "55 55 01 07 07 6B 02 00 00 83 55 55 02 07 07 7D 01 00 00 "
                   "71 55 55 FE 03 0B F3");
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  assert_true(fabs(r[1] + 0.5) <= 0.5 / UPR);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 12, 0, &w), 0);
  /* lx16a.md section 4: 12 servos, 126 bytes = 10.9 ms at 115200. */
  assert_int_equal(w.tx_bytes, 126);
  assert_int_equal(w.frames, 13);
  tn_ns t = tn_dev_wire_time_ns(f.d, &w);
  assert_true(t > 10900 * TN_NS_PER_US && t < 11000 * TN_NS_PER_US);
  /* Longer than 30 s is capped, not refused. */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 1, 40 * TN_NS_PER_S), 0);
  hwfx_close(&f);
}

static void test_ping(void **state) {
  (void)state;
  fx f;
  fx_open(&f, NULL, 0, CH, 2, 0);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 2, &info), 0);
  assert_int_equal(info.id, 2);
  assert_string_equal(info.model, "LX-16A-compatible (7.40 V)");
  assert_int_equal(tn_dev_ping(f.d, 7, &info), TN_ETIMEOUT);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 2, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 20 + 12);
  assert_int_equal(w.rx_bytes, 16);
  assert_int_equal(w.replies, 2);
  hwfx_close(&f);
}

static void expect_fault(int fault, int want, int kind) {
  static const char *const kv[] = {"timeout_ms", "100"};
  fx f;
  fx_open(&f, kv, 1, CH, 2, 0);
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  atomic_store(&B.fault, fault);
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), want);
  tn_ns el = tn_clock_now() - t0;
  if (want == TN_ETIMEOUT)
    assert_true(el >= 100 * TN_NS_PER_MS);
  assert_true(el < 100 * TN_NS_PER_MS + SLACK_NS);
  hwfx_expect_one_err(&f, kind);
  atomic_store(&B.fault, F_NONE);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  hwfx_close(&f);
}

static void test_faults(void **state) {
  (void)state;
  expect_fault(F_SILENT, TN_ETIMEOUT, TN_DEV_ERR_TIMEOUT);
  expect_fault(F_BAD_CRC, TN_ECRC, TN_DEV_ERR_CRC);
  expect_fault(F_WRONG_ID, TN_EBADID, TN_DEV_ERR_BADID);
  expect_fault(F_SHORT, TN_ESHORT, TN_DEV_ERR_SHORT);
  expect_fault(F_WRONG_CMD, TN_EPROTO, TN_DEV_ERR_PROTO);
}

static void test_split_reply(void **state) {
  (void)state;
  /* The split is the adapter's latency: the margin (or the link's
   * latency) must cover it. */
  static const char *const kv[] = {"timeout_ms", "50"};
  fx f;
  fx_open(&f, kv, 1, CH, 2, 0);
  B.sv[2].pos = 123;
  atomic_store(&B.fault, F_SPLIT);
  double r[2];
  /* A pause inside a reply is not its end while the deadline lasts. */
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  assert_true(fabs(r[1] - (123 - 500) / UPR) < 1e-9);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_SHORT], 0);
  hwfx_close(&f);
}

static void test_unplug(void **state) {
  (void)state;
  fx f;
  fx_open(&f, NULL, 0, CH, 2, 0);
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  tn_hwtest_pty_hangup(f.p);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), TN_EGONE);
  const double a[2] = {0, 0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 2, 0), TN_EGONE);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_GONE], 2);
  hwfx_close(&f);
}

static void test_open_checks(void **state) {
  (void)state;
  fx f;
  static const char *const mv[] = {"move", "later"};
  fx_open(&f, mv, 1, CH, 2, TN_EINVAL);
  hwfx_close(&f);
  /* Channel limits past 1000 are clamped to the servo's range. */
  const tn_dev_channel wide[1] = {{1, 500, UPR, 0, 1023}};
  fx_open(&f, NULL, 0, wide, 1, 0);
  const double big[1] = {3.0}; /* 1216 -> channel 1023 -> servo 1000 */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, big, 1, 0), 0);
  double r[1];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 1), 0);
  assert_true(fabs(r[0] - 500 / UPR) < 1e-9);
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
      cmocka_unit_test(test_round_trip_and_clamp),
      cmocka_unit_test(test_synced_moves),
      cmocka_unit_test(test_ping),
      cmocka_unit_test(test_faults),
      cmocka_unit_test(test_split_reply),
      cmocka_unit_test(test_unplug),
      cmocka_unit_test(test_open_checks),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
