/* Driver "dynamixel" over a real pseudo-terminal against a few servos played
 * by a responder thread in this file (a control table per ID, not an
 * emulator): round trips of goal and present positions in Protocol 2.0 and
 * 1.0, the exact bytes of Sync Write / Sync Read / torque / limits /
 * watchdog, clamping on the wire, ping and status, and every fault: silence
 * (TN_ETIMEOUT within the deadline), corrupt CRC, wrong ID, short replies,
 * device error bits, unplugging (TN_EGONE), each counted by kind. Timing is
 * asserted as bounds only. */
#include "hwtest.c"
#include "hwtest_dev.h"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/dxl_proto.h"

#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>

#define SLACK_NS (1000 * TN_NS_PER_MS)

enum fault {
  F_NONE,
  F_SILENT,
  F_BAD_CRC,
  F_WRONG_ID,
  F_SHORT,
  F_RESULT,
  F_GARBAGE,
  F_ALERT
};

typedef struct bus {
  int proto;
  int present[8];
  uint8_t table[8][256];
  atomic_int fault;
  atomic_int fault_id; /* which servo misbehaves (-1: all) */
  atomic_int reboots[8];
} bus;

static bus B;

/* Append one status packet of servo id with data to tx. */
static void reply(bus *b, uint8_t id, uint8_t err, const uint8_t *data,
                  size_t n, uint8_t *tx, size_t cap, size_t *tx_len) {
  int f = atomic_load(&b->fault);
  int fid = atomic_load(&b->fault_id);
  if (fid >= 0 && fid != id)
    f = F_NONE;
  if (f == F_SILENT)
    return;
  uint8_t p[260];
  uint8_t *out = tx + *tx_len;
  size_t room = cap - *tx_len;
  int k;
  if (f == F_GARBAGE) {
    /* Line noise, including a false header whose LEN (18) would swallow
     * the real status packet that follows. */
    static const uint8_t noise[10] = {0x00, 0x13, 0xFF, 0xFF, 0xFD,
                                      0x00, 0x01, 0x12, 0x00, 0xFF};
    memcpy(out, noise, sizeof noise);
    out += sizeof noise;
    room -= sizeof noise;
    *tx_len += sizeof noise;
  }
  uint8_t rid = f == F_WRONG_ID ? (uint8_t)(id + 1) : id;
  if (f == F_RESULT)
    err = TN_DXL2_RESULT_DATA_LIMIT;
  /* A latched hardware error raises the Alert flag of every status packet
   * (e-Manual), as F_ALERT does on its own. */
  if (f == F_ALERT ||
      (b->proto == 2 && id < 8 && b->table[id][TN_DXL_X_HARDWARE_ERROR_STATUS]))
    err |= TN_DXL2_ERR_ALERT;
  if (b->proto == 2) {
    p[0] = err;
    if (n)
      memcpy(p + 1, data, n);
    k = tn_dxl2_encode(out, room, rid, TN_DXL_INST_STATUS, p, n + 1);
  } else {
    if (f == F_RESULT)
      err = TN_DXL1_ERR_OVERHEATING;
    k = tn_dxl1_encode(out, room, rid, err, data, n);
  }
  assert_true(k > 0);
  if (f == F_BAD_CRC)
    out[k - 1] ^= 0x5A;
  if (f == F_SHORT)
    k -= 3;
  *tx_len += (size_t)k;
}

static void table_write(bus *b, uint8_t id, unsigned addr, const uint8_t *v,
                        size_t n) {
  if (id >= 8 || !b->present[id] || addr + n > 256)
    return;
  memcpy(b->table[id] + addr, v, n);
  /* The servo "arrives" at once: present position follows goal. */
  unsigned goal =
      b->proto == 2 ? TN_DXL_X_GOAL_POSITION : TN_DXL_AX_GOAL_POSITION;
  unsigned pres =
      b->proto == 2 ? TN_DXL_X_PRESENT_POSITION : TN_DXL_AX_PRESENT_POSITION;
  if (addr == goal)
    memcpy(b->table[id] + pres, v, n);
}

/* A silent servo also silences the ones listed after it in a Sync or Bulk
 * Read: each waits for its predecessor's status packet. */
static int silent(bus *b, uint8_t id) {
  int fid = atomic_load(&b->fault_id);
  return atomic_load(&b->fault) == F_SILENT && (fid < 0 || fid == id);
}

static size_t servo_bus(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                        size_t cap, size_t *tx_len) {
  bus *b = user;
  size_t off, fl;
  int found = b->proto == 2 ? tn_dxl2_frame_find(rx, n, &off, &fl)
                            : tn_dxl1_frame_find(rx, n, &off, &fl);
  if (!found)
    return off;
  static tn_dxl_packet pk;
  int rc = b->proto == 2 ? tn_dxl2_packet_decode(rx + off, fl, &pk)
                         : tn_dxl1_packet_decode(rx + off, fl, &pk);
  if (rc)
    return off + 1;
  const uint8_t *q = pk.params;
  int bc = pk.id == TN_DXL_BROADCAST_ID;
  int mine = pk.id < 8 && b->present[pk.id];
  int two = b->proto == 2;
  switch (pk.inst) {
  case TN_DXL_INST_PING:
    if (mine) {
      if (two)
        reply(b, pk.id, 0, (const uint8_t[]){0x06, 0x04, 38}, 3, tx, cap,
              tx_len);
      else
        reply(b, pk.id, 0, NULL, 0, tx, cap, tx_len);
    }
    break;
  case TN_DXL_INST_READ: {
    unsigned addr = two ? tn_dxl_get_u16(q) : q[0];
    unsigned len = two ? tn_dxl_get_u16(q + 2) : q[1];
    if (mine && addr + len <= 256)
      reply(b, pk.id, 0, b->table[pk.id] + addr, len, tx, cap, tx_len);
    break;
  }
  case TN_DXL_INST_WRITE:
    if (mine || bc) {
      size_t h = two ? 2 : 1;
      table_write(b, pk.id, two ? tn_dxl_get_u16(q) : q[0], q + h,
                  pk.n_params - h);
      if (!bc)
        reply(b, pk.id, 0, NULL, 0, tx, cap, tx_len);
    }
    break;
  case TN_DXL_INST_SYNC_WRITE: {
    unsigned addr = two ? tn_dxl_get_u16(q) : q[0];
    unsigned len = two ? tn_dxl_get_u16(q + 2) : q[1];
    size_t h = two ? 4 : 2;
    for (size_t i = h; i + 1 + len <= pk.n_params; i += 1 + len)
      table_write(b, q[i], addr, q + i + 1, len);
    break;
  }
  case TN_DXL_INST_SYNC_READ: {
    unsigned addr = tn_dxl_get_u16(q), len = tn_dxl_get_u16(q + 2);
    for (size_t i = 4; i < pk.n_params && !silent(b, q[i]); i++)
      if (q[i] < 8 && b->present[q[i]])
        reply(b, q[i], 0, b->table[q[i]] + addr, len, tx, cap, tx_len);
    break;
  }
  case TN_DXL_INST_BULK_READ:
    if (two) {
      for (size_t i = 0; i + 5 <= pk.n_params; i += 5) {
        uint8_t id = q[i];
        unsigned addr = tn_dxl_get_u16(q + i + 1);
        unsigned len = tn_dxl_get_u16(q + i + 3);
        if (silent(b, id))
          break;
        if (id < 8 && b->present[id])
          reply(b, id, 0, b->table[id] + addr, len, tx, cap, tx_len);
      }
    } else {
      for (size_t i = 1; i + 3 <= pk.n_params; i += 3) {
        uint8_t id = q[i + 1];
        if (id < 8 && b->present[id])
          reply(b, id, 0, b->table[id] + q[i + 2], q[i], tx, cap, tx_len);
      }
    }
    break;
  case TN_DXL_INST_REBOOT:
    if (mine) {
      atomic_fetch_add(&b->reboots[pk.id], 1);
      b->table[pk.id][TN_DXL_X_HARDWARE_ERROR_STATUS] = 0;
      b->table[pk.id][TN_DXL_X_TORQUE_ENABLE] = 0;
      reply(b, pk.id, 0, NULL, 0, tx, cap, tx_len);
    }
    break;
  default:
    break;
  }
  return off + fl;
}

/* ---- fixture ---- */

typedef hwfx fx;

static const double UPR2 = 4096.0 / (2.0 * M_PI);
static const double UPR1 = 1023.0 / (300.0 * M_PI / 180.0);

static void bus_init(int proto) {
  memset(&B, 0, sizeof B);
  B.proto = proto;
  atomic_store(&B.fault, F_NONE);
  atomic_store(&B.fault_id, -1);
  for (int id = 1; id <= 3; id++) {
    B.present[id] = 1;
    if (proto == 2) {
      tn_dxl_put_u16(B.table[id] + TN_DXL_X_MODEL_NUMBER, 1030);
      B.table[id][TN_DXL_X_FIRMWARE_VERSION] = 38;
      tn_dxl_put_u32(B.table[id] + TN_DXL_X_PRESENT_POSITION, 2048);
    } else {
      tn_dxl_put_u16(B.table[id] + TN_DXL_AX_MODEL_NUMBER, 12);
      B.table[id][TN_DXL_AX_FIRMWARE_VERSION] = 24;
      tn_dxl_put_u16(B.table[id] + TN_DXL_AX_PRESENT_POSITION, 512);
    }
  }
}

/* Open "dynamixel" on a fresh pty with options "k=v" pairs. */
/* Set up before the device opens (open may talk to the servos). */
static void (*pre_open)(void);

static void fx_open(fx *f, int proto, const char *const *kv, int n_kv,
                    const tn_dev_channel *ch, int n_ch, int want) {
  memset(f, 0, sizeof *f);
  bus_init(proto);
  if (pre_open)
    pre_open();
  pre_open = NULL;
  f->p = tn_hwtest_pty_open(1000000);
  assert_non_null(f->p);
  assert_int_equal(tn_hwtest_responder_start(f->p, servo_bus, &B), 0);
  hwfx_open_dev(f, "arm", "dynamixel", kv, n_kv, ch, n_ch, want);
}

static const tn_dev_channel CH2[3] = {
    {1, 2048, 4096.0 / (2.0 * M_PI), 0, 4095},
    {2, 2048, 4096.0 / (2.0 * M_PI), 0, 4095},
    {3, 2048, 4096.0 / (2.0 * M_PI), 1000, 2500},
};

static const char *const TIMEOUT_100[] = {"timeout_ms", "100"};

/* ---- Protocol 2.0 ---- */

static void test_p2_round_trip_and_clamp(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, NULL, 0, CH2, 3, 0);
  tn_hwtest_received_clear(f.p);
  /* Channel 3 is limited to 1000..2500: 1.0 rad (2700) goes out as 2500. */
  const double a[3] = {0.5, -0.25, 1.0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 3, 0), 0);
  hwfx_expect_wire(&f,
                   "FF FF FD 00 FE 16 00 83 74 00 04 00 01 46 09 00 00 02 5D "
                   "07 00 00 03 C4 09 00 00 4C 00");
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 1);
  uint64_t replies0 = st.replies;
  assert_int_equal(tn_dxl_get_u32(B.table[1] + TN_DXL_X_GOAL_POSITION), 2374);
  assert_int_equal(tn_dxl_get_u32(B.table[3] + TN_DXL_X_GOAL_POSITION), 2500);
  /* Read back with one Sync Read (D28's bytes). */
  tn_hwtest_received_clear(f.p);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  uint8_t got[64];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 17);
  uint8_t d28[17];
  tn_hwtest_hex("FF FF FD 00 FE 0A 00 82 84 00 04 00 01 02 03 2A 6C", d28, 17);
  assert_memory_equal(got, d28, 17);
  assert_true(fabs(r[0] - 0.5) <= 0.5 / UPR2);
  assert_true(fabs(r[1] + 0.25) <= 0.5 / UPR2);
  assert_true(fabs(r[2] - (2500 - 2048) / UPR2) < 1e-9);
  /* A subset by channel index, in the caller's order. */
  const int idx[2] = {2, 0};
  assert_int_equal(tn_dev_read_positions(f.d, idx, r, 2), 0);
  assert_true(fabs(r[0] - (2500 - 2048) / UPR2) < 1e-9);
  assert_true(fabs(r[1] - 0.5) <= 0.5 / UPR2);
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.replies - replies0, 5);
  hwfx_close(&f);
}

static void test_p2_commands_on_the_wire(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, NULL, 0, CH2, 3, 0);
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_set_torque(f.d, -1, 1), 0);
  hwfx_expect_wire(
      &f, "FF FF FD 00 FE 0D 00 83 40 00 01 00 01 01 02 01 03 01 97 D1");
  for (int id = 1; id <= 3; id++)
    assert_int_equal(B.table[id][TN_DXL_X_TORQUE_ENABLE], 1);
  /* Torque off on one channel: a Sync Write for id 2 only. */
  assert_int_equal(tn_dev_set_torque(f.d, 1, 0), 0);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(B.table[2][TN_DXL_X_TORQUE_ENABLE], 0);
  assert_int_equal(B.table[1][TN_DXL_X_TORQUE_ENABLE], 1);
  /* 100 ms watchdog = 5 units of 20 ms. */
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_arm_watchdog(f.d, 100 * TN_NS_PER_MS), 0);
  hwfx_expect_wire(
      &f, "FF FF FD 00 FE 0D 00 83 62 00 01 00 01 05 02 05 03 05 BC 92");
  /* 30 ms rounds up to 2 units (never trips early). */
  assert_int_equal(tn_dev_arm_watchdog(f.d, 30 * TN_NS_PER_MS), 0);
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(B.table[3][TN_DXL_X_BUS_WATCHDOG], 2);
  /* 1 rad/s = 651.9 pulse/s = 41.7 units of 0.229 rev/min -> 42;
   * 10 rad/s^2 = 6519 pulse/s^2 = 26.7 units of 214.577 rev/min^2 -> 27. */
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1.0), 0);
  assert_int_equal(tn_dev_set_accel(f.d, -1, 10.0), 0);
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(tn_dxl_get_u32(B.table[1] + TN_DXL_X_PROFILE_VELOCITY), 42);
  assert_int_equal(tn_dxl_get_u32(B.table[2] + TN_DXL_X_PROFILE_VELOCITY), 0);
  for (int id = 1; id <= 3; id++)
    assert_int_equal(
        tn_dxl_get_u32(B.table[id] + TN_DXL_X_PROFILE_ACCELERATION), 27);
  /* Tiny non-zero limits stay limits; huge ones cap at 32767; 0 = none. */
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1e-6), 0);
  assert_int_equal(tn_dev_set_speed(f.d, 1, 1e9), 0);
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(tn_dxl_get_u32(B.table[1] + TN_DXL_X_PROFILE_VELOCITY), 1);
  assert_int_equal(tn_dxl_get_u32(B.table[2] + TN_DXL_X_PROFILE_VELOCITY),
                   32767);
  hwfx_close(&f);
}

static void test_p2_ping_status(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, NULL, 0, CH2, 3, 0);
  tn_hwtest_received_clear(f.p);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  uint8_t got[32], d1[10];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 10);
  tn_hwtest_hex("FF FF FD 00 01 03 00 01 19 4E", d1, 10);
  assert_memory_equal(got, d1, 10);
  assert_int_equal(info.id, 1);
  assert_int_equal(info.model_number, 1030);
  assert_string_equal(info.model, "XM430-W210");
  assert_string_equal(info.firmware, "38");
  /* No servo 5: a ping times out, which is how a scan tells. */
  assert_int_equal(tn_dev_ping(f.d, 5, &info), TN_ETIMEOUT);
  /* Hardware error status 0x24 on servo 2, torque on on servo 1. */
  B.table[2][TN_DXL_X_HARDWARE_ERROR_STATUS] = 0x24;
  B.table[1][TN_DXL_X_TORQUE_ENABLE] = 1;
  tn_dev_status s;
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_read_status(f.d, 1, &s), 0);
  /* The health poll is one Read of 64..70 (torque .. hardware error). */
  uint8_t poll[16];
  int pn = tn_dxl2_read_encode(poll, sizeof poll, 2, TN_DXL_X_TORQUE_ENABLE, 7);
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), pn);
  assert_memory_equal(got, poll, (size_t)pn);
  assert_int_equal(s.error_bits, 0xA4); /* and the Alert flag */
  assert_int_equal(s.moving, -1);       /* not part of the cheap poll */
  assert_int_equal(s.torque, 0);
  char text[128];
  tn_dev_error_bits_describe(f.d, s.error_bits, text, sizeof text);
  assert_string_equal(text, "overheating, overload, alert");
  int fch = -2;
  assert_int_equal(tn_dev_faults_take(f.d, &fch), 0xA4);
  assert_int_equal(fch, 1);
  assert_int_equal(tn_dev_read_status(f.d, 0, &s), 0);
  assert_int_equal(s.error_bits, 0);
  assert_int_equal(s.torque, 1);
  assert_int_equal(tn_dev_faults_take(f.d, &fch), 0);
  assert_int_equal(fch, -1);
  /* The device as a whole: every servo's bits ORed. */
  B.table[3][TN_DXL_X_HARDWARE_ERROR_STATUS] = TN_DXL_HWERR_INPUT_VOLTAGE;
  assert_int_equal(tn_dev_read_status(f.d, -1, &s), 0);
  assert_int_equal(s.error_bits, 0xA5);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.last_error_bits, 0xA5);
  unsigned caps = tn_dev_caps(f.d);
  assert_true(caps & TN_DEV_CAP_WATCHDOG);
  assert_true(caps & TN_DEV_CAP_ACCEL);
  assert_true(caps & TN_DEV_CAP_BATCH);
  hwfx_close(&f);
}

static void test_p2_bulk_read(void **state) {
  (void)state;
  static const char *const kv[] = {"read", "bulk"};
  fx f;
  fx_open(&f, 2, kv, 1, CH2, 3, 0);
  tn_dxl_put_u32(B.table[2] + TN_DXL_X_PRESENT_POSITION, 3000);
  tn_hwtest_received_clear(f.p);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  uint8_t got[64];
  size_t n = tn_hwtest_received(f.p, got, sizeof got);
  assert_int_equal(n, 25); /* 10 + 5 per servo */
  assert_int_equal(got[7], TN_DXL_INST_BULK_READ);
  assert_true(fabs(r[0]) < 1e-12);
  assert_true(fabs(r[1] - (3000 - 2048) / UPR2) < 1e-9);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 3, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, (14 + 15) + 25);
  assert_int_equal(w.rx_bytes, 45);
  hwfx_close(&f);
}

static void test_p2_wire_budget(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, NULL, 0, CH2, 3, 0);
  tn_dev_wire w;
  /* dynamixel.md section 4: Sync Write 14 + 5N, Sync Read 14 + N plus N
   * 15-byte replies. */
  assert_int_equal(tn_dev_wire_get(f.d, 3, 0, &w), 0);
  assert_int_equal(w.tx_bytes, 29);
  assert_int_equal(w.rx_bytes, 0);
  assert_int_equal(w.frames, 1);
  assert_int_equal(w.replies, 0);
  assert_int_equal(tn_dev_wire_get(f.d, 3, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 29 + 17);
  assert_int_equal(w.rx_bytes, 45);
  assert_int_equal(w.frames, 2);
  assert_int_equal(w.replies, 3);
  /* 12 servos at 1 Mbps (this pty's line): 74 bytes = 0.74 ms. */
  assert_int_equal(tn_dev_wire_get(f.d, 12, 0, &w), 0);
  assert_int_equal(w.tx_bytes, 74);
  assert_int_equal(tn_dev_wire_time_ns(f.d, &w), 740000);
  hwfx_close(&f);
}

static void expect_fault(int fault, int fault_id, int want, int kind) {
  fx f;
  fx_open(&f, 2, TIMEOUT_100, 1, CH2, 3, 0);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  atomic_store(&B.fault_id, fault_id);
  atomic_store(&B.fault, fault);
  tn_ns t0 = tn_clock_now();
  int rc = tn_dev_read_positions(f.d, NULL, r, 3);
  tn_ns el = tn_clock_now() - t0;
  assert_int_equal(rc, want);
  assert_true(strlen(tn_dev_errmsg(f.d)) > 0);
  hwfx_expect_one_err(&f, kind);
  if (want == TN_ETIMEOUT) {
    assert_true(el >= 100 * TN_NS_PER_MS);
    assert_true(el < 100 * TN_NS_PER_MS + SLACK_NS);
  } else {
    assert_true(el < 100 * TN_NS_PER_MS + SLACK_NS);
  }
  /* The bus recovers once the servo behaves again. */
  atomic_store(&B.fault, F_NONE);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  hwfx_close(&f);
}

static void test_p2_silent(void **state) {
  (void)state;
  expect_fault(F_SILENT, -1, TN_ETIMEOUT, TN_DEV_ERR_TIMEOUT);
  /* Only the middle servo silent: also a timeout, for that servo. */
  expect_fault(F_SILENT, 2, TN_ETIMEOUT, TN_DEV_ERR_TIMEOUT);
}

static void test_p2_bad_crc(void **state) {
  (void)state;
  expect_fault(F_BAD_CRC, -1, TN_ECRC, TN_DEV_ERR_CRC);
  expect_fault(F_BAD_CRC, 3, TN_ECRC, TN_DEV_ERR_CRC);
}

static void test_p2_wrong_id(void **state) {
  (void)state;
  expect_fault(F_WRONG_ID, 1, TN_EBADID, TN_DEV_ERR_BADID);
}

static void test_p2_short(void **state) {
  (void)state;
  expect_fault(F_SHORT, 3, TN_ESHORT, TN_DEV_ERR_SHORT);
}

static void test_p2_device_error(void **state) {
  (void)state;
  expect_fault(F_RESULT, 2, TN_EDEVICE, TN_DEV_ERR_DEVICE);
}

static void test_p2_noise_resync(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, TIMEOUT_100, 1, CH2, 3, 0);
  tn_dxl_put_u32(B.table[2] + TN_DXL_X_PRESENT_POSITION, 3000);
  atomic_store(&B.fault, F_GARBAGE);
  double r[3];
  /* All three replies at once (false headers resolved by the CRC) ... */
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  assert_true(fabs(r[1] - (3000 - 2048) / UPR2) < 1e-9);
  /* ... and one reply alone (the false header outlasts the data). */
  const int one[1] = {1};
  assert_int_equal(tn_dev_read_positions(f.d, one, r, 1), 0);
  assert_true(fabs(r[0] - (3000 - 2048) / UPR2) < 1e-9);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 3, &info), 0);
  assert_int_equal(info.model_number, 1030);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  for (int k = 0; k < TN_DEV_ERR_COUNT; k++)
    assert_int_equal(st.err[k], 0);
  hwfx_close(&f);
}

static void test_p2_alert_bit(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, NULL, 0, CH2, 3, 0);
  atomic_store(&B.fault_id, 3);
  atomic_store(&B.fault, F_ALERT);
  double r[3];
  /* Positions still read (Alert is not a failed instruction) but the
   * device's error bits show it at once. */
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.last_error_bits, 0x80);
  char text[32];
  tn_dev_error_bits_describe(f.d, st.last_error_bits, text, sizeof text);
  assert_string_equal(text, "alert");
  hwfx_close(&f);
}

static void latch_error_on_2(void) {
  B.table[2][TN_DXL_X_HARDWARE_ERROR_STATUS] = TN_DXL_HWERR_OVERLOAD;
}

static void test_p2_reboot_on_error(void **state) {
  (void)state;
  static const char *const kv[] = {"reboot_on_error", "1"};
  fx f;
  pre_open = latch_error_on_2;
  fx_open(&f, 2, kv, 1, CH2, 3, 0);
  /* Only the servo with a latched error was rebooted (vector D12's form
   * for id 2), and it is clean now. */
  assert_int_equal(atomic_load(&B.reboots[1]), 0);
  assert_int_equal(atomic_load(&B.reboots[2]), 1);
  assert_int_equal(atomic_load(&B.reboots[3]), 0);
  uint8_t got[512], want[10];
  size_t n = tn_hwtest_received(f.p, got, sizeof got);
  tn_dxl2_reboot_encode(want, sizeof want, 2);
  int seen = 0;
  for (size_t i = 0; i + 10 <= n; i++)
    seen |= memcmp(got + i, want, 10) == 0;
  assert_true(seen);
  tn_dev_status s;
  assert_int_equal(tn_dev_read_status(f.d, -1, &s), 0);
  assert_int_equal(s.error_bits, 0);
  /* The Alert the latched error raised before the reboot is no fault of
   * the show to come. */
  assert_int_equal(tn_dev_faults_take(f.d, NULL), 0);
  hwfx_close(&f);
  /* Without the option nothing is rebooted. */
  pre_open = latch_error_on_2;
  fx_open(&f, 2, NULL, 0, CH2, 3, 0);
  assert_int_equal(atomic_load(&B.reboots[2]), 0);
  hwfx_close(&f);
  static const char *const p1[] = {"protocol", "1", "reboot_on_error", "1"};
  const tn_dev_channel ax[1] = {{1, 512, 195.0, 0, 1023}};
  fx_open(&f, 1, p1, 2, ax, 1, TN_EINVAL);
  hwfx_close(&f);
}

static void test_p2_unplug(void **state) {
  (void)state;
  fx f;
  fx_open(&f, 2, TIMEOUT_100, 1, CH2, 3, 0);
  double r[3];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), 0);
  tn_hwtest_pty_hangup(f.p);
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 3), TN_EGONE);
  assert_true(tn_clock_now() - t0 < 100 * TN_NS_PER_MS + SLACK_NS);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_GONE], 1);
  const double a[3] = {0, 0, 0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 3, 0), TN_EGONE);
  hwfx_close(&f);
}

static void test_open_checks(void **state) {
  (void)state;
  fx f;
  static const char *const bad_proto[] = {"protocol", "3"};
  fx_open(&f, 2, bad_proto, 1, CH2, 3, TN_EINVAL);
  hwfx_close(&f);
  static const char *const bad_read[] = {"read", "fast"};
  fx_open(&f, 2, bad_read, 1, CH2, 3, TN_EINVAL);
  hwfx_close(&f);
  static const char *const p1_sync[] = {"protocol", "1", "read", "sync"};
  fx_open(&f, 1, p1_sync, 2, CH2, 3, TN_EINVAL);
  hwfx_close(&f);
  static const char *const ax_bulk[] = {"protocol", "1", "read", "bulk"};
  fx_open(&f, 1, ax_bulk, 2, CH2, 3, TN_EINVAL);
  hwfx_close(&f);
  /* Two channels on one ID would fight. */
  const tn_dev_channel dup[2] = {CH2[0], CH2[0]};
  fx_open(&f, 2, NULL, 0, dup, 2, TN_EINVAL);
  hwfx_close(&f);
  /* `ids` names the bus (as the simulator takes it): channels must be on
   * it, and the list must parse. */
  static const char *const ids_ok[] = {"ids", "1-3,7"};
  fx_open(&f, 2, ids_ok, 1, CH2, 3, 0);
  hwfx_close(&f);
  static const char *const ids_short[] = {"ids", "1-2"};
  fx_open(&f, 2, ids_short, 1, CH2, 3, TN_EINVAL);
  assert_non_null(strstr(f.msg, "id 3 is not on the bus"));
  hwfx_close(&f);
  static const char *const ids_bad[] = {"ids", "1-"};
  fx_open(&f, 2, ids_bad, 1, CH2, 3, TN_EINVAL);
  hwfx_close(&f);
  /* AX positions stop at 1023: channel limits wider than that (a scan
   * opens with "no limits") are clamped to the servo's range as well. */
  static const char *const p1[] = {"protocol", "1"};
  fx_open(&f, 1, p1, 1, CH2, 3, 0);
  const double big[1] = {1.0}; /* 2700 inside the channel, not the servo */
  assert_int_equal(tn_dev_write_targets(f.d, NULL, big, 1, 0), 0);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(tn_dxl_get_u16(B.table[1] + TN_DXL_AX_GOAL_POSITION), 1023);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 1);
  hwfx_close(&f);
}

static void test_return_delay_option(void **state) {
  (void)state;
  static const char *const kv[] = {"return_delay_us", "100"};
  fx f;
  fx_open(&f, 2, kv, 1, CH2, 3, 0);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  for (int id = 1; id <= 3; id++) {
    assert_int_equal(B.table[id][TN_DXL_X_RETURN_DELAY_TIME], 50);
    assert_int_equal(B.table[id][TN_DXL_X_TORQUE_ENABLE], 0);
  }
  hwfx_close(&f);
}

/* ---- Protocol 1.0 (AX) ---- */

static const tn_dev_channel CH1[2] = {
    {1, 512, 1023.0 / (300.0 * M_PI / 180.0), 0, 1023},
    {2, 512, 1023.0 / (300.0 * M_PI / 180.0), 0, 1023},
};

static void test_p1_round_trip(void **state) {
  (void)state;
  static const char *const kv[] = {"protocol", "1"};
  fx f;
  fx_open(&f, 1, kv, 1, CH1, 2, 0);
  tn_hwtest_received_clear(f.p);
  /* 0.5 rad = 609.7 -> 610; 3 rad = 1098 -> clamped to 1023. */
  const double a[2] = {0.5, 3.0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 2, 0), 0);
  hwfx_expect_wire(&f, "FF FF FE 0A 83 1E 02 01 62 02 02 FF 03 EB");
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 1);
  double r[2];
  tn_hwtest_received_clear(f.p);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  uint8_t got[32];
  /* Two single reads of Present Position (36, 2 bytes). */
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 16);
  uint8_t want[8];
  tn_hwtest_hex("FF FF 01 04 02 24 02 D2", want, 8);
  assert_memory_equal(got, want, 8);
  assert_true(fabs(r[0] - 0.5) <= 0.5 / UPR1);
  assert_true(fabs(r[1] - (1023 - 512) / UPR1) < 1e-9);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 2, &info), 0);
  assert_int_equal(info.model_number, 12);
  assert_string_equal(info.model, "AX-12A");
  assert_string_equal(info.firmware, "24");
  /* Protocol 1.0 has neither acceleration nor watchdog. */
  assert_false(tn_dev_caps(f.d) & TN_DEV_CAP_ACCEL);
  assert_false(tn_dev_caps(f.d) & TN_DEV_CAP_WATCHDOG);
  assert_int_equal(tn_dev_set_accel(f.d, -1, 1.0), TN_ENOTSUP);
  assert_int_equal(tn_dev_arm_watchdog(f.d, TN_NS_PER_S), TN_ENOTSUP);
  /* Moving Speed: 1 rad/s = 195.4 pulse/s / 2.273 = 86. */
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1.0), 0);
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(tn_dxl_get_u16(B.table[1] + TN_DXL_AX_MOVING_SPEED), 86);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 2, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 14 + 16);
  assert_int_equal(w.rx_bytes, 16);
  assert_int_equal(w.frames, 3);
  hwfx_close(&f);
}

static void test_p1_mx_bulk_read(void **state) {
  (void)state;
  static const char *const kv[] = {"protocol", "1",    "series",
                                   "mx",       "read", "bulk"};
  const tn_dev_channel mx[2] = {{1, 2048, UPR2, 0, 4095},
                                {2, 2048, UPR2, 0, 4095}};
  fx f;
  fx_open(&f, 1, kv, 3, mx, 2, 0);
  tn_dxl_put_u16(B.table[1] + TN_DXL_AX_PRESENT_POSITION, 3000);
  tn_dxl_put_u16(B.table[2] + TN_DXL_AX_PRESENT_POSITION, 1000);
  tn_hwtest_received_clear(f.p);
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  /* One Bulk Read in vector P9's layout: 00, then len, id, addr each. */
  uint8_t got[32], want[13];
  assert_int_equal(tn_hwtest_received(f.p, got, sizeof got), 13);
  tn_hwtest_hex("FF FF FE 09 92 00 02 01 24 02 02 24 17", want, 13);
  assert_memory_equal(got, want, 13);
  assert_true(fabs(r[0] - (3000 - 2048) / UPR2) < 1e-9);
  assert_true(fabs(r[1] - (1000 - 2048) / UPR2) < 1e-9);
  /* MX goals reach 4095; Moving Speed unit 0.114 rev/min: 1 rad/s = 651.9
   * pulse/s / 7.782 = 83.8 -> 84. */
  const double a[2] = {1.0, -10.0};
  assert_int_equal(tn_dev_write_targets(f.d, NULL, a, 2, 0), 0);
  assert_int_equal(tn_dev_set_speed(f.d, 0, 1.0), 0);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(f.d, 1, &info), 0);
  assert_int_equal(tn_dxl_get_u16(B.table[1] + TN_DXL_AX_GOAL_POSITION), 2700);
  assert_int_equal(tn_dxl_get_u16(B.table[2] + TN_DXL_AX_GOAL_POSITION), 0);
  assert_int_equal(tn_dxl_get_u16(B.table[1] + TN_DXL_AX_MOVING_SPEED), 84);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(f.d, 2, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 14 + 13);
  assert_int_equal(w.frames, 2);
  hwfx_close(&f);
}

static void test_p1_status_and_faults(void **state) {
  (void)state;
  static const char *const kv[] = {"protocol", "1", "timeout_ms", "100"};
  fx f;
  fx_open(&f, 1, kv, 2, CH1, 2, 0);
  /* The servo's error byte (overheating) is its status, not a failure. */
  atomic_store(&B.fault_id, 2);
  atomic_store(&B.fault, F_RESULT);
  tn_dev_status s;
  assert_int_equal(tn_dev_read_status(f.d, 1, &s), 0);
  assert_int_equal(s.error_bits, TN_DXL1_ERR_OVERHEATING << 8);
  char text[64];
  tn_dev_error_bits_describe(f.d, s.error_bits, text, sizeof text);
  assert_string_equal(text, "overheating");
  int fch = -2;
  assert_int_equal(tn_dev_faults_take(f.d, &fch), TN_DXL1_ERR_OVERHEATING << 8);
  assert_int_equal(fch, 1);
  /* A position read from an erring servo: the data is good (the error
   * byte is the servo's state, on every status packet), the state is a
   * device fault of that channel. */
  double r[2];
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  assert_int_equal(tn_dev_faults_take(f.d, &fch), TN_DXL1_ERR_OVERHEATING << 8);
  assert_int_equal(fch, 1);
  atomic_store(&B.fault, F_BAD_CRC);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), TN_ECRC);
  atomic_store(&B.fault, F_SILENT);
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), TN_ETIMEOUT);
  tn_ns el = tn_clock_now() - t0;
  assert_true(el >= 100 * TN_NS_PER_MS && el < 100 * TN_NS_PER_MS + SLACK_NS);
  tn_dev_stats st;
  tn_dev_stats_get(f.d, &st);
  /* One from the status with error bits set (the wrapper counts those);
   * the position read succeeded. */
  assert_int_equal(st.err[TN_DEV_ERR_DEVICE], 1);
  assert_int_equal(st.err[TN_DEV_ERR_CRC], 1);
  assert_int_equal(st.err[TN_DEV_ERR_TIMEOUT], 1);
  atomic_store(&B.fault, F_NONE);
  assert_int_equal(tn_dev_read_positions(f.d, NULL, r, 2), 0);
  hwfx_close(&f);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_p2_round_trip_and_clamp),
      cmocka_unit_test(test_p2_commands_on_the_wire),
      cmocka_unit_test(test_p2_ping_status),
      cmocka_unit_test(test_p2_bulk_read),
      cmocka_unit_test(test_p2_wire_budget),
      cmocka_unit_test(test_p2_silent),
      cmocka_unit_test(test_p2_bad_crc),
      cmocka_unit_test(test_p2_wrong_id),
      cmocka_unit_test(test_p2_short),
      cmocka_unit_test(test_p2_device_error),
      cmocka_unit_test(test_p2_noise_resync),
      cmocka_unit_test(test_p2_alert_bit),
      cmocka_unit_test(test_p2_reboot_on_error),
      cmocka_unit_test(test_p2_unplug),
      cmocka_unit_test(test_open_checks),
      cmocka_unit_test(test_return_delay_option),
      cmocka_unit_test(test_p1_round_trip),
      cmocka_unit_test(test_p1_mx_bulk_read),
      cmocka_unit_test(test_p1_status_and_faults),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
