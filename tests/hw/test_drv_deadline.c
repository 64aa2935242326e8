/* Reply deadlines derived from the wire (issue 11, item 8) and the tick's
 * cap over every driver (item 7's "20 replies at 45 ms each blocked one
 * tick for 897 ms"). The arithmetic of tn_dev_reply_deadline is checked
 * exactly on a null link with a manual clock, per driver (return delay,
 * margin, cap); then over real ptys with devices played in this file: a
 * reply later than wire + margin is a timeout (the old fixed 50 ms would
 * have taken it), a 20-servo Sync Read whose servos each answer 45 ms late
 * ends at a cap of now + 2 ms, and every driver's transactions stop at the
 * cap however long its margin. Times on the real clock are asserted as
 * bounds with room for a loaded machine. */
#include "hwtest.c"

#include "testutil.h"

#include "core/clock.h"
#include "core/err.h"
#include "hw/device.h"
#include "hw/dxl_proto.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define MS TN_NS_PER_MS
#define US TN_NS_PER_US

static const tn_dev_channel ONE[1] = {{1, 2048, 651.9, 0, 4095}};

/* Open driver on "null:?baud=1000000" (10 us a byte) with options. */
static tn_dev *open_null(const char *driver, const tn_hw_option *o, int n_o,
                         tn_hw_device_config *cfg) {
  *cfg = (tn_hw_device_config){.name = "d",
                               .driver = driver,
                               .uri = "null:?baud=1000000",
                               .options = o,
                               .n_options = n_o};
  tn_dev *d = NULL;
  char msg[256] = "";
  int rc = tn_dev_open(cfg, ONE, 1, &d, msg, sizeof msg);
  if (rc)
    fail_msg("open %s: %s (%s)", driver, tn_strerror(rc), msg);
  return d;
}

static void test_deadline_arithmetic(void **state) {
  (void)state;
  static const struct {
    const char *driver;
    tn_ns delay; /* the device's documented turnaround */
  } drv[] = {
      {"dynamixel", 500 * US}, /* Return Delay Time 250 x 2 us, factory */
      {"feetech", 0},          /* register 7, factory 0 */
      {"lx16a", 0},            /* lx16a.md states none */
      {"maestro", 0},          /* replies at once */
      {"ssc32", 5 * MS},       /* "50 us to 5 ms after the CR" */
  };
  tn_clock_manual mc;
  for (size_t i = 0; i < sizeof drv / sizeof drv[0]; i++) {
    tn_hw_device_config cfg;
    tn_dev *d = open_null(drv[i].driver, NULL, 0, &cfg);
    tn_clock_manual_init(&mc, 1000 * TN_NS_PER_S);
    tn_link_set_clock(tn_dev_link(d), &mc.clock);
    tn_ns t = 1000 * TN_NS_PER_S;
    assert_int_equal(tn_dev_now(d), t);
    assert_int_equal(tn_dev_return_delay_ns(d), drv[i].delay);
    /* The margin is 3 ms unless the rig says (timeout_ms). */
    assert_int_equal(tn_dev_timeout_ns(d), 3 * MS);
    /* 10 bytes out, 14 back at 10 us each + delay + 3 ms margin */
    tn_ns want = t + 24 * 10 * US + drv[i].delay + 3 * MS;
    assert_int_equal(tn_dev_reply_deadline(d, 10, 14), want);
    /* The tick's cap wins when it comes first, and only then. */
    tn_dev_set_deadline(d, t + 2 * MS);
    assert_int_equal(tn_dev_deadline_get(d), t + 2 * MS);
    assert_int_equal(tn_dev_reply_deadline(d, 10, 14), t + 2 * MS);
    assert_int_equal(tn_dev_deadline_capped(d, t + 5 * MS), t + 2 * MS);
    assert_int_equal(tn_dev_deadline_capped(d, t + 1 * MS), t + 1 * MS);
    tn_dev_set_deadline(d, t + TN_NS_PER_S);
    assert_int_equal(tn_dev_reply_deadline(d, 10, 14), want);
    tn_dev_set_deadline(d, 0);
    /* The deadline moves with the link's clock. */
    tn_clock_manual_advance(&mc, 7 * MS);
    assert_int_equal(tn_dev_reply_deadline(d, 0, 0),
                     t + 7 * MS + drv[i].delay + 3 * MS);
    tn_dev_close(d);
  }
  /* timeout_ms is the margin beyond the wire; return_delay_us is what the
   * Dynamixel servos are set to (written to them at open). */
  const tn_hw_option o[] = {{"timeout_ms", "7"}, {"return_delay_us", "0"}};
  tn_hw_device_config cfg;
  tn_dev *d = open_null("dynamixel", o, 2, &cfg);
  tn_clock_manual_init(&mc, 5 * TN_NS_PER_S);
  tn_link_set_clock(tn_dev_link(d), &mc.clock);
  assert_int_equal(tn_dev_return_delay_ns(d), 0);
  assert_int_equal(tn_dev_reply_deadline(d, 14, 19),
                   5 * TN_NS_PER_S + 33 * 10 * US + 7 * MS);
  tn_dev_close(d);
  const tn_hw_option o2[] = {{"return_delay_us", "120"}};
  d = open_null("feetech", o2, 1, &cfg);
  assert_int_equal(tn_dev_return_delay_ns(d), 120 * US);
  tn_dev_close(d);
}

/* ---- a Dynamixel 2.0 bus whose servos answer late ----------------------- */

typedef struct slow_bus {
  tn_hwtest_pty *p;
  int n_servos;    /* ids 1..n */
  int64_t late_ns; /* each servo's reply comes this long after the last */
} slow_bus;

static size_t slow_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                        size_t cap, size_t *tx_len) {
  slow_bus *b = user;
  (void)tx;
  (void)cap;
  (void)tx_len;
  size_t off, fl;
  if (!tn_dxl2_frame_find(rx, n, &off, &fl))
    return off;
  static tn_dxl_packet pk;
  if (tn_dxl2_packet_decode(rx + off, fl, &pk))
    return off + 1;
  uint8_t out[32];
  uint8_t p[8] = {0};
  if (pk.inst == TN_DXL_INST_PING && pk.id >= 1 && pk.id <= b->n_servos) {
    p[1] = 0x06, p[2] = 0x04, p[3] = 38; /* ERR 0, model 1030, fw 38 */
    int k = tn_dxl2_encode(out, sizeof out, pk.id, TN_DXL_INST_STATUS, p, 4);
    tn_hwtest_send_later(b->p, out, (size_t)k, b->late_ns);
  } else if (pk.inst == TN_DXL_INST_SYNC_READ) {
    /* Each listed servo answers late_ns after the one before it. */
    for (size_t i = 4; i < pk.n_params; i++) {
      tn_dxl_put_u32(p + 1, 2048);
      int k = tn_dxl2_encode(out, sizeof out, pk.params[i], TN_DXL_INST_STATUS,
                             p, 5);
      tn_hwtest_send_later(b->p, out, (size_t)k, (int64_t)(i - 3) * b->late_ns);
    }
  }
  return off + fl;
}

static tn_dev *open_bus(slow_bus *b, int n, const char *timeout_ms,
                        tn_hw_device_config *cfg, tn_hw_option *opt,
                        tn_dev_channel *ch) {
  b->p = tn_hwtest_pty_open(1000000);
  assert_non_null(b->p);
  b->n_servos = n;
  assert_int_equal(tn_hwtest_responder_start(b->p, slow_side, b), 0);
  int no = 0;
  if (timeout_ms)
    opt[no++] = (tn_hw_option){"timeout_ms", timeout_ms};
  for (int i = 0; i < n; i++)
    ch[i] = (tn_dev_channel){i + 1, 2048, 651.9, 0, 4095};
  *cfg = (tn_hw_device_config){.name = "bus",
                               .driver = "dynamixel",
                               .uri = b->p->uri,
                               .options = opt,
                               .n_options = no};
  tn_dev *d = NULL;
  char msg[256];
  int rc = tn_dev_open(cfg, ch, n, &d, msg, sizeof msg);
  if (rc)
    fail_msg("open: %s", msg);
  return d;
}

/* A reply later than wire + return delay + margin is a timeout, and the
 * driver does not wait for it: with the default 3 ms margin a ping
 * answered 45 ms late (which the old fixed 50 ms accepted) fails well
 * before the reply comes. A reply inside its margin is taken. */
static void test_late_reply_is_a_timeout(void **state) {
  (void)state;
  slow_bus b = {0};
  tn_hw_device_config cfg;
  tn_hw_option opt[2];
  tn_dev_channel ch[1];
  tn_dev *d = open_bus(&b, 1, NULL, &cfg, opt, ch);
  tn_dev_info info;
  b.late_ns = 45 * MS;
  tn_ns t0 = tn_clock_now();
  int rc = tn_dev_ping(d, 1, &info);
  tn_ns el = tn_clock_now() - t0;
  assert_int_equal(rc, TN_ETIMEOUT);
  /* 10 + 14 bytes (0.24 ms) + 0.5 ms return delay + 3 ms margin */
  assert_true(el >= 3740 * US);
  assert_true(el < 44 * MS); /* returned before the reply */
  assert_non_null(strstr(tn_dev_errmsg(d), "within 3.7 ms"));
  tn_dev_stats st;
  tn_dev_stats_get(d, &st);
  assert_int_equal(st.err[TN_DEV_ERR_TIMEOUT], 1);
  tn_dev_close(d);
  tn_hwtest_pty_close(b.p);
  /* The same device with a 60 ms margin takes the 45 ms reply. */
  d = open_bus(&b, 1, "60", &cfg, opt, ch);
  b.late_ns = 45 * MS;
  t0 = tn_clock_now();
  assert_int_equal(tn_dev_ping(d, 1, &info), 0);
  assert_true(tn_clock_now() - t0 >= 44 * MS);
  assert_int_equal(info.model_number, 1030);
  tn_dev_close(d);
  tn_hwtest_pty_close(b.p);
}

/* The defect: 20 servos each answering 45 ms late held one tick for 897
 * ms. With the tick's cap at now + 2 ms, the Sync Read ends there, whatever
 * the per-reply deadlines (a 100 ms margin here) would allow. */
static void test_cap_bounds_a_slow_sync_read(void **state) {
  (void)state;
  slow_bus b = {0};
  tn_hw_device_config cfg;
  tn_hw_option opt[2];
  tn_dev_channel ch[20];
  tn_dev *d = open_bus(&b, 20, "100", &cfg, opt, ch);
  b.late_ns = 45 * MS;
  double pos[20];
  tn_ns t0 = tn_dev_now(d);
  tn_dev_set_deadline(d, t0 + 2 * MS);
  int rc = tn_dev_read_positions(d, NULL, pos, 20);
  tn_ns el = tn_dev_now(d) - t0;
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_true(el >= 2 * MS);
  /* cap + scheduling slack, far below the first reply at 45 ms (and the
   * 900 ms of all twenty) */
  assert_true(el < 25 * MS);
  assert_non_null(strstr(tn_dev_errmsg(d), "tick's deadline"));
  /* The Sync Read went out (one frame for the 20), so the bus was asked. */
  uint8_t got[64];
  assert_int_equal(tn_hwtest_wait_received(b.p, 34, 2000), 34);
  tn_hwtest_received(b.p, got, sizeof got);
  assert_int_equal(got[7], TN_DXL_INST_SYNC_READ);
  /* Without a cap the same read waits per reply; each deadline is wire +
   * delay + margin, so with this margin it takes every late reply in
   * turn: proof that the cap, not a short margin, bounded the call. */
  tn_dev_set_deadline(d, 0);
  /* A fresh responder: the first read's twenty late replies are dropped. */
  tn_hwtest_responder_stop(b.p);
  b.late_ns = 5 * MS;
  assert_int_equal(tn_hwtest_responder_start(b.p, slow_side, &b), 0);
  t0 = tn_dev_now(d);
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 20), 0);
  assert_true(tn_dev_now(d) - t0 >= 100 * MS);
  assert_true(fabs(pos[19]) < 1e-9);
  tn_dev_close(d);
  tn_hwtest_pty_close(b.p);
}

/* ---- every driver stops at the cap -------------------------------------- */

/* A device that never answers. */
static size_t mute(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                   size_t cap, size_t *tx_len) {
  (void)user, (void)rx, (void)tx, (void)cap, (void)tx_len;
  return n;
}

static void test_every_driver_stops_at_the_cap(void **state) {
  (void)state;
  static const struct {
    const char *driver;
    tn_dev_channel ch;
  } drv[] = {
      {"dynamixel", {1, 2048, 651.9, 0, 4095}},
      {"feetech", {1, 2048, 651.9, 0, 4095}},
      {"lx16a", {1, 500, 238.7, 0, 1000}},
      {"maestro", {0, 6000, 1000, 4000, 8000}},
      {"ssc32", {0, 1500, 500, 900, 2100}},
  };
  for (size_t i = 0; i < sizeof drv / sizeof drv[0]; i++) {
    tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
    assert_non_null(p);
    assert_int_equal(tn_hwtest_responder_start(p, mute, NULL), 0);
    /* A margin of a second: only the cap can end these calls early. */
    tn_hw_option o[] = {{"timeout_ms", "1000"}};
    tn_hw_device_config cfg = {.name = "d",
                               .driver = drv[i].driver,
                               .uri = p->uri,
                               .options = o,
                               .n_options = 1};
    tn_dev *d = NULL;
    char msg[256];
    int rc = tn_dev_open(&cfg, &drv[i].ch, 1, &d, msg, sizeof msg);
    if (rc)
      fail_msg("open %s: %s", drv[i].driver, msg);
    for (int op = 0; op < 3; op++) {
      tn_ns t0 = tn_dev_now(d);
      tn_dev_set_deadline(d, t0 + 2 * MS);
      tn_dev_info info;
      tn_dev_status st;
      double pos;
      int id = (tn_dev_caps(d) & TN_DEV_CAP_BUS_IDS) ? 1 : -1;
      rc = op == 0   ? tn_dev_ping(d, id, &info)
           : op == 1 ? tn_dev_read_status(d, 0, &st)
                     : tn_dev_read_positions(d, NULL, &pos, 1);
      tn_ns el = tn_dev_now(d) - t0;
      if (rc == TN_ENOTSUP)
        continue; /* SSC-32 claims no read-back; QP still answers it */
      if (rc != TN_ETIMEOUT || el > 25 * MS)
        fail_msg("%s op %d: %s after %.1f ms (%s)", drv[i].driver, op,
                 tn_strerror(rc), (double)el / 1e6, tn_dev_errmsg(d));
    }
    tn_dev_close(d);
    tn_hwtest_pty_close(p);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_deadline_arithmetic),
      cmocka_unit_test(test_late_reply_is_a_timeout),
      cmocka_unit_test(test_cap_bounds_a_slow_sync_read),
      cmocka_unit_test(test_every_driver_stops_at_the_cap),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
