/* Every hw driver against its sim emulator over a real pty: the driver
 * written from the host side of the docs, the emulator from the device
 * side, meeting only on the wire. Targets are written in radians, positions
 * read back converge under the servo model, and faults injected in the
 * emulator show up as the driver's errors. Lives in tests/cli because it
 * links both hw/ and sim/. */
#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "sim/emu.h"
#include "sim/endpoint.h"
#include "sim/fault.h"

#include <math.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#define DEG (M_PI / 180.0)
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

typedef struct rigdev {
  tn_emu *emu;
  tn_sim_endpoint *ep;
  tn_dev *dev;
  char uri[256];
  tn_hw_device_config cfg;
} rigdev;

static tn_ns now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (tn_ns)ts.tv_sec * TN_NS_PER_S + ts.tv_nsec;
}

static void pause_ms(int ms) {
  tn_ns end = now_ns() + ms * TN_NS_PER_MS;
  while (now_ns() < end) {
    struct pollfd none;
    poll(&none, 0, 5);
  }
}

/* Start the emulator (emu_opts) on a pty and open the driver on it. */
static void up(rigdev *r, const char *driver, long baud,
               const tn_hw_option *emu_opts, int n_emu,
               const tn_hw_option *drv_opts, int n_drv,
               const tn_dev_channel *ch, int n_ch, const char *fault) {
  memset(r, 0, sizeof *r);
  tn_hw_device_config ec = {.name = "dev", .driver = driver, .uri = "sim",
                            .options = emu_opts, .n_options = n_emu};
  assert_int_equal(tn_emu_new(&r->emu, &ec, now_ns()), 0);
  if (fault) {
    tn_sim_fault f;
    assert_int_equal(tn_sim_fault_parse(fault, &f), 0);
    tn_emu_add_fault(r->emu, &f);
  }
  assert_int_equal(tn_sim_endpoint_open_pty(&r->ep, r->emu, NULL, NULL), 0);
  /* The emulator thread behind the pty answers when the host schedules
   * it, milliseconds late on a loaded machine, as a USB adapter's latency
   * timer would delay a reply: the link says so (latency_ms), so the
   * drivers' wire-derived deadlines allow for it. */
  snprintf(r->uri, sizeof r->uri, "serial:%s?baud=%ld&latency_ms=10",
           tn_sim_endpoint_path(r->ep), baud);
  r->cfg = (tn_hw_device_config){.name = "dev", .driver = driver,
                                 .uri = r->uri, .options = drv_opts,
                                 .n_options = n_drv};
  char msg[256] = "";
  int rc = tn_dev_open(&r->cfg, ch, n_ch, &r->dev, msg, sizeof msg);
  if (rc != 0)
    fail_msg("open %s: %s (%s)", driver, tn_strerror(rc), msg);
}

static void down(rigdev *r) {
  tn_dev_close(r->dev);
  tn_sim_endpoint_close(r->ep);
  tn_emu_free(r->emu);
}

/* Write angles, then read positions until all are within tol (deadline). */
static void move_and_converge(rigdev *r, const double *ang, int n, double tol,
                              int read_back) {
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, ang, n, 0), 0);
  tn_ns deadline = now_ns() + 5 * TN_NS_PER_S;
  double pos[8];
  for (;;) {
    int ok = 1;
    if (read_back) {
      int rc = tn_dev_read_positions(r->dev, NULL, pos, n);
      if (rc != 0)
        fail_msg("read_positions: %s (%s)", tn_strerror(rc),
                 tn_dev_errmsg(r->dev));
      for (int i = 0; i < n; i++)
        ok &= fabs(pos[i] - ang[i]) <= tol;
    }
    /* The emulator's shaft, whatever the protocol can report. */
    for (int i = 0; i < n; i++) {
      const tn_dev_channel *c = tn_dev_channel_get(r->dev, i);
      int k = 0;
      while (k < tn_emu_n_channels(r->emu) &&
             tn_emu_channel_id(r->emu, k) != c->id)
        k++;
      double shaft = tn_emu_channel_pos(r->emu, k, now_ns());
      pos[i] = read_back ? pos[i] : (shaft - c->zero) / c->units_per_rad;
      ok &= fabs((shaft - c->zero) / c->units_per_rad - ang[i]) <= tol;
    }
    if (ok)
      return;
    if (now_ns() > deadline)
      fail_msg("no convergence: channel 0 at %g rad, want %g", pos[0],
               ang[0]);
    pause_ms(10);
  }
}

/* A fresh emulator (emu_opts) and the driver on it; `fault` is added after
 * open, so open's own exchanges succeed. Twenty reads then all fail: with
 * "drop:1" each is TN_ETIMEOUT and counted so; with "corrupt:1" a flipped
 * bit lands anywhere (header, length, data), so a read may also be called
 * short or malformed, but a bit in the data fails the checksum, and at
 * least one TN_ECRC is counted. Controllers without read-back are probed
 * with read_status. */
static void faulty_reads(const char *driver, long baud,
                         const tn_hw_option *emu_opts, int n_emu,
                         const tn_hw_option *drv_opts, int n_drv,
                         const tn_dev_channel *ch, int n_ch,
                         const char *fault) {
  rigdev r;
  up(&r, driver, baud, emu_opts, n_emu, drv_opts, n_drv, ch, n_ch, NULL);
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse(fault, &f), 0);
  assert_int_equal(tn_emu_add_fault(r.emu, &f), 0);
  int drop = f.kind == TN_SIM_FAULT_DROP;
  int rb = (tn_dev_caps(r.dev) & TN_DEV_CAP_READ_POS) != 0;
  double pos[8];
  for (int i = 0; i < 20; i++) {
    tn_dev_status st;
    int rc = rb ? tn_dev_read_positions(r.dev, NULL, pos, n_ch)
                : tn_dev_read_status(r.dev, -1, &st);
    if (rc >= 0)
      fail_msg("%s %s: read %d succeeded", driver, fault, i);
    if (drop && rc != TN_ETIMEOUT)
      fail_msg("%s %s: read %d: %s, want a timeout", driver, fault, i,
               tn_strerror(rc));
  }
  tn_dev_stats s;
  tn_dev_stats_get(r.dev, &s);
  if (drop)
    assert_true(s.err[TN_DEV_ERR_TIMEOUT] >= 20);
  else
    assert_true(s.err[TN_DEV_ERR_CRC] >= 1);
  down(&r);
}

static void test_dynamixel(void **state) {
  (void)state;
  tn_hw_option eo[] = {{"ids", "1,2"}, {"baud", "1000000"}};
  tn_hw_option dop[] = {{"protocol", "2"}};
  double upr = 4096 / (2 * M_PI);
  tn_dev_channel ch[] = {{1, 2048, upr, 0, 4095}, {2, 2048, -upr, 0, 4095}};
  rigdev r;
  up(&r, "dynamixel", 1000000, eo, 2, dop, 1, ch, 2, NULL);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(r.dev, 1, &info), 0);
  assert_int_equal(info.model_number, 1030);
  assert_int_equal(tn_dev_set_torque(r.dev, -1, 1), 0);
  double a[2] = {20 * DEG, -35 * DEG};
  move_and_converge(&r, a, 2, 0.2 * DEG, 1);
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(r.dev, 0, &st), 0);
  assert_int_equal(st.error_bits, 0);
  down(&r);
  /* An overload at once: the driver sees the hardware error bits. */
  up(&r, "dynamixel", 1000000, eo, 2, dop, 1, ch, 2, "overload:2@0s");
  pause_ms(20);
  int rc = tn_dev_read_status(r.dev, 1, &st);
  assert_true(rc == 0 || rc == TN_EDEVICE);
  assert_true(st.error_bits & 0x20);
  down(&r);
  /* Every reply corrupted: CRC errors; every reply dropped: timeouts. */
  tn_hw_option eo2[] = {{"ids", "1,2"}, {"baud", "1000000"}};
  memset(&r, 0, sizeof r);
  tn_hw_device_config ec = {.name = "dev", .driver = "dynamixel",
                            .options = eo2, .n_options = 2};
  for (int k = 0; k < 2; k++) {
    assert_int_equal(tn_emu_new(&r.emu, &ec, now_ns()), 0);
    assert_int_equal(tn_sim_endpoint_open_pty(&r.ep, r.emu, NULL, NULL), 0);
    snprintf(r.uri, sizeof r.uri, "serial:%s?baud=1000000&latency_ms=10",
             tn_sim_endpoint_path(r.ep));
    r.cfg = (tn_hw_device_config){.name = "dev", .driver = "dynamixel",
                                  .uri = r.uri, .options = dop,
                                  .n_options = 1};
    assert_int_equal(tn_dev_open(&r.cfg, ch, 2, &r.dev, NULL, 0), 0);
    /* Faults added after open, so that open's own pings succeed. */
    tn_sim_fault f;
    tn_sim_fault_parse(k == 0 ? "corrupt:1" : "drop:1", &f);
    tn_emu_add_fault(r.emu, &f);
    /* A flipped bit lands anywhere (header, length, data), so the driver
     * may call a reply short or malformed too; but every read fails, and
     * a bit in the data shows as a CRC error. */
    double pos[2];
    for (int i = 0; i < 20; i++) {
      rc = tn_dev_read_positions(r.dev, NULL, pos, 2);
      assert_true(rc < 0);
      if (k == 1)
        assert_int_equal(rc, TN_ETIMEOUT);
    }
    tn_dev_stats s;
    tn_dev_stats_get(r.dev, &s);
    assert_true(s.err[k == 0 ? TN_DEV_ERR_CRC : TN_DEV_ERR_TIMEOUT] >= 1);
    down(&r);
  }
}

static void test_maestro(void **state) {
  (void)state;
  tn_hw_option eo[] = {{"channels", "6"}};
  double upr = 30 / DEG; /* 30 qus per degree */
  tn_dev_channel ch[] = {{0, 6000, upr, 3968, 8000},
                         {1, 6000, -upr, 3968, 8000}};
  rigdev r;
  up(&r, "maestro", 115200, eo, 1, NULL, 0, ch, 2, NULL);
  double a[2] = {30 * DEG, 15 * DEG};
  move_and_converge(&r, a, 2, 0.1 * DEG, 1);
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(r.dev, -1, &st), 0);
  assert_int_equal(st.error_bits, 0);
  down(&r);
  /* The Compact protocol has no checksum: dropped replies only. */
  faulty_reads("maestro", 115200, eo, 1, NULL, 0, ch, 2, "drop:1");
}

static void test_ssc32(void **state) {
  (void)state;
  double upr = 10 / DEG; /* 10 us per degree */
  tn_dev_channel ch[] = {{0, 1500, upr, 700, 2300}, {5, 1500, upr, 700, 2300}};
  rigdev r;
  up(&r, "ssc32", 115200, NULL, 0, NULL, 0, ch, 2, NULL);
  double a[2] = {-40 * DEG, 25 * DEG};
  int rb = (tn_dev_caps(r.dev) & TN_DEV_CAP_READ_POS) != 0;
  move_and_converge(&r, a, 2, 0.6 * DEG, rb);
  down(&r);
  /* ASCII replies without a checksum: dropped replies only. */
  faulty_reads("ssc32", 115200, NULL, 0, NULL, 0, ch, 2, "drop:1");
}

static void test_feetech(void **state) {
  (void)state;
  tn_hw_option eo[] = {{"ids", "1,2"}};
  double upr = 4096 / (2 * M_PI);
  tn_dev_channel ch[] = {{1, 2048, upr, 0, 4095}, {2, 2048, upr, 0, 4095}};
  rigdev r;
  up(&r, "feetech", 1000000, eo, 1, NULL, 0, ch, 2, NULL);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(r.dev, 2, &info), 0);
  assert_int_equal(tn_dev_set_torque(r.dev, -1, 1), 0);
  double a[2] = {45 * DEG, -10 * DEG};
  move_and_converge(&r, a, 2, 0.2 * DEG, 1);
  down(&r);
  faulty_reads("feetech", 1000000, eo, 1, NULL, 0, ch, 2, "drop:1");
  faulty_reads("feetech", 1000000, eo, 1, NULL, 0, ch, 2, "corrupt:1");
}

static void test_lx16a(void **state) {
  (void)state;
  tn_hw_option eo[] = {{"ids", "1,2"}};
  double upr = 1 / (0.24 * DEG);
  tn_dev_channel ch[] = {{1, 500, upr, 0, 1000}, {2, 500, -upr, 0, 1000}};
  rigdev r;
  up(&r, "lx16a", 115200, eo, 1, NULL, 0, ch, 2, NULL);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(r.dev, 1, &info), 0);
  assert_int_equal(tn_dev_set_torque(r.dev, -1, 1), 0);
  double a[2] = {30 * DEG, -20 * DEG};
  move_and_converge(&r, a, 2, 0.5 * DEG, 1);
  down(&r);
  faulty_reads("lx16a", 115200, eo, 1, NULL, 0, ch, 2, "drop:1");
  faulty_reads("lx16a", 115200, eo, 1, NULL, 0, ch, 2, "corrupt:1");
}

/* Convergence at the modelled speed (docs/simulator.md, sim/servo.h): the
 * Feetech STS emulator moves at its hardware speed V = 3400 steps/s when
 * the goal speed is 0 (what the driver sends), with no acceleration limit,
 * a first-order lag tau (set to 8 ms here) and a 1 ms integration step.
 * Such a shaft trails the ramp V t by at most V tau (the lag's steady
 * state) plus one step of the integrator. Each read is bracketed by host
 * times: the command reached the emulator after tw0, the reply was taken
 * after tr0 and before tr1, so the distance lies in
 *   [V (tr0 - tw1 - tau - step), V (tr1 - tw0)]
 * widened by one step of quantisation and SCHED of thread wake-up delay
 * (the endpoint thread stamps a request when it reads it). Samples stop
 * a lag's worth before arrival. A wrong model speed (unlimited, the
 * Dynamixel's 5159/s, the SCS family's 3000/s) falls outside. */
static void test_feetech_speed(void **state) {
  (void)state;
  const double v = 3400, tau_s = 0.008, step_s = 0.001, sched_s = 0.010;
  /* The shaft is placed at 2048: the emulator otherwise powers up at a
   * seeded pose, as a real servo is wherever it was left. */
  tn_hw_option eo[] = {
      {"ids", "1"}, {"tau_ms", "8"}, {"max_acc", "0"}, {"initial", "2048"}};
  double upr = 4096 / (2 * M_PI);
  tn_dev_channel ch[] = {{1, 2048, upr, 0, 4095}};
  rigdev r;
  up(&r, "feetech", 1000000, eo, 4, NULL, 0, ch, 1, NULL);
  assert_int_equal(tn_dev_set_torque(r.dev, -1, 1), 0);
  /* 2048 -> 3748: 1700 steps, 0.5 s at V */
  const double dist = 1700;
  double target = dist / upr;
  tn_ns tw0 = now_ns();
  assert_int_equal(tn_dev_write_targets(r.dev, NULL, &target, 1, 0), 0);
  tn_ns tw1 = now_ns();
  int samples = 0;
  for (;;) {
    double pos;
    tn_ns tr0 = now_ns();
    int rc = tn_dev_read_positions(r.dev, NULL, &pos, 1);
    tn_ns tr1 = now_ns();
    if (rc != 0)
      fail_msg("read_positions: %s (%s)", tn_strerror(rc),
               tn_dev_errmsg(r.dev));
    double hi_t = (double)(tr1 - tw0) / 1e9;
    if (v * hi_t > dist - v * tau_s)
      break;
    double lo_t = (double)(tr0 - tw1) / 1e9 - tau_s - step_s - sched_s;
    double moved = pos * upr; /* steps from 2048 */
    double lo = v * lo_t - 1, hi = v * hi_t + 1;
    if (moved < lo || moved > hi)
      fail_msg("at %.1f..%.1f ms: moved %.1f steps, want %.1f..%.1f",
               (double)(tr0 - tw1) / 1e6, hi_t * 1e3, moved, lo, hi);
    samples++;
    pause_ms(20);
  }
  assert_true(samples >= 5);
  down(&r);
}

/* Protocol 1.0 both ends (an AX-12A: 1024 ticks over 300 deg, 512 at the
 * centre): ping, torque, a move read back, a status read, and the
 * protocol's checksum catching corrupted replies. */
static void test_dynamixel_p1(void **state) {
  (void)state;
  tn_hw_option eo[] = {{"ids", "3,4"}, {"baud", "1000000"},
                       {"protocol", "1"}};
  tn_hw_option dop[] = {{"protocol", "1"}};
  double upr = 1024 / (300 * DEG);
  tn_dev_channel ch[] = {{3, 512, upr, 0, 1023}, {4, 512, -upr, 0, 1023}};
  rigdev r;
  up(&r, "dynamixel", 1000000, eo, 3, dop, 1, ch, 2, NULL);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(r.dev, 3, &info), 0);
  assert_int_equal(info.model_number, 12);
  assert_int_equal(tn_dev_set_torque(r.dev, -1, 1), 0);
  double a[2] = {40 * DEG, -25 * DEG};
  move_and_converge(&r, a, 2, 0.3 * DEG, 1);
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(r.dev, 1, &st), 0);
  assert_int_equal(st.error_bits, 0);
  down(&r);
  faulty_reads("dynamixel", 1000000, eo, 3, dop, 1, ch, 2, "drop:1");
  faulty_reads("dynamixel", 1000000, eo, 3, dop, 1, ch, 2, "corrupt:1");
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_dynamixel), cmocka_unit_test(test_maestro),
      cmocka_unit_test(test_ssc32),     cmocka_unit_test(test_feetech),
      cmocka_unit_test(test_lx16a),     cmocka_unit_test(test_dynamixel_p1),
      cmocka_unit_test(test_feetech_speed),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
