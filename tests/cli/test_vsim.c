/* The virtual-time bridge (src/cli/cli_vsim.c): the link's read/flush/
 * timeout semantics on the manual clock, checked against the emulators'
 * wire-time model; then every real hw driver (tn_dev_open_on) against its
 * emulator on virtual time: a target write moves the simulated shaft at
 * the servo model's speed at the simulated instants, a read-back returns
 * the simulated position, a dropped reply times out exactly at the
 * driver's deadline on the virtual clock, and two runs of the same script
 * and seed give bit-identical wire traces and results. Lives in tests/cli
 * because it links hw/ and sim/ through cli/. */
#include "testutil.h"

#include "cli/cli_vsim.h"
#include "core/err.h"
#include "hw/device.h"
#include "sim/emu.h"
#include "sim/fault.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define DEG (M_PI / 180.0)
#define MS(x) ((tn_ns)(x) * TN_NS_PER_MS)
#define US(x) ((tn_ns)(x) * TN_NS_PER_US)
/* Far from 0 and from CLOCK_MONOTONIC's usual range, so a deadline taken
 * from the wall clock instead of the link's clock cannot pass unseen. */
#define START MS(7000)

static size_t hex(const char *s, uint8_t *out) {
  size_t n = 0;
  unsigned v;
  while (*s && sscanf(s, "%2x", &v) == 1) {
    out[n++] = (uint8_t)v;
    s += 2;
    while (*s == ' ')
      s++;
  }
  return n;
}

static tn_cli_vsim *one(const char *driver, const tn_hw_option *o, int n_o,
                        const char *const *faults, int n_faults) {
  tn_hw_device_config c = {.name = "dev", .driver = driver, .uri = "sim",
                           .options = o, .n_options = n_o};
  tn_sim_options so = {.seed = 3, .faults = faults, .n_faults = n_faults};
  tn_cli_vsim *vs = NULL;
  int rc = tn_cli_vsim_new(&vs, &c, 1, &so, START, NULL);
  if (rc != 0)
    fail_msg("tn_cli_vsim_new(%s): %s", driver, tn_strerror(rc));
  return vs;
}

/* --- the link on its own, against the wire-time model ------------------- */

static void test_link_read_semantics(void **state) {
  (void)state;
  /* Dynamixel at 1 Mbit/s: 10 bits, 10 us a byte; factory Return Delay
   * 500 us. A ping (10 bytes) written at T is complete at T + 100 us, its
   * 14-byte status starts at T + 600 us, its first byte lands at T + 610 us
   * and its last at T + 740 us. */
  tn_hw_option o[] = {{"ids", "1"}, {"baud", "1000000"}, {"initial", "2048"}};
  tn_cli_vsim *vs = one("dynamixel", o, 3, NULL, 0);
  assert_int_equal(tn_cli_vsim_now(vs), START);
  tn_link *l;
  assert_int_equal(tn_cli_vsim_link_open(vs, 0, &l), 0);
  assert_string_equal(tn_link_uri_text(l), "vsim:dev?baud=1000000");
  assert_int_equal(tn_link_byte_time_ns(l), 10000);
  assert_ptr_equal(tn_link_clock(l), tn_cli_vsim_clock(vs));
  assert_int_equal(tn_link_now(l), START);
  uint8_t ping[16], got[64], want[16];
  size_t np = hex("FF FF FD 00 01 03 00 01 19 4E", ping);
  size_t nw = hex("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", want);
  tn_ns T = START, done = T + 10 * US(10), first = done + US(500) + US(10),
        last = done + US(500) + 14 * US(10);
  assert_int_equal(tn_link_write(l, ping, np, T + MS(10)), 0);
  assert_int_equal(tn_cli_vsim_now(vs), T); /* writing takes no time */
  /* Exactly len bytes: returns when the last one lands. */
  assert_int_equal(tn_link_read(l, got, nw, T + MS(10), 0), (int)nw);
  assert_memory_equal(got, want, nw);
  assert_int_equal(tn_cli_vsim_now(vs), last);
  /* Up to 64 bytes with a 50 us gap: the reply, then the gap. */
  T = tn_cli_vsim_now(vs);
  assert_int_equal(tn_link_write(l, ping, np, T + MS(10)), 0);
  assert_int_equal(tn_link_read(l, got, sizeof got, T + MS(10), US(50)),
                   (int)nw);
  assert_int_equal(tn_cli_vsim_now(vs), T + (last - START) + US(50));
  /* Without a gap rule, fewer bytes than asked wait until the deadline. */
  T = tn_cli_vsim_now(vs);
  assert_int_equal(tn_link_write(l, ping, np, T + MS(10)), 0);
  assert_int_equal(tn_link_read(l, got, sizeof got, T + MS(3), 0), (int)nw);
  assert_int_equal(tn_cli_vsim_now(vs), T + MS(3));
  /* A deadline before the first byte: nothing, the clock at the deadline. */
  T = tn_cli_vsim_now(vs);
  assert_int_equal(tn_link_write(l, ping, np, T + MS(10)), 0);
  assert_int_equal(tn_link_read(l, got, nw, T + (first - START) - 1, 0),
                   TN_ETIMEOUT);
  assert_int_equal(tn_cli_vsim_now(vs), T + (first - START) - 1);
  assert_int_equal(tn_cli_vsim_last_deadline(vs), T + (first - START) - 1);
  assert_int_equal(tn_cli_vsim_last_read(vs), TN_ETIMEOUT);
  /* Flush drops what has arrived (the first byte, 2 ns later), not what is
   * still in flight: the rest of this reply comes, and is taken now
   * although the deadline passed. */
  tn_cli_vsim_advance(vs, 2);
  assert_int_equal(tn_link_flush(l), 0);
  tn_cli_vsim_advance(vs, MS(1));
  tn_ns t_late = tn_cli_vsim_now(vs);
  assert_int_equal(tn_link_read(l, got, sizeof got, t_late - 1, 0),
                   (int)nw - 1);
  assert_memory_equal(got, want + 1, nw - 1);
  assert_int_equal(tn_cli_vsim_now(vs), t_late);
  /* A reply fully arrived, then flushed: gone. */
  assert_int_equal(tn_link_write(l, ping, np, t_late + MS(10)), 0);
  tn_cli_vsim_advance(vs, MS(2));
  assert_int_equal(tn_link_flush(l), 0);
  T = tn_cli_vsim_now(vs);
  assert_int_equal(tn_link_read(l, got, nw, T + MS(4), 0), TN_ETIMEOUT);
  assert_int_equal(tn_cli_vsim_now(vs), T + MS(4));
  /* Nothing asked, nothing comes: a timeout at the deadline; drain is
   * immediate. */
  assert_int_equal(tn_link_read(l, got, nw, T + MS(9), US(20)), TN_ETIMEOUT);
  assert_int_equal(tn_cli_vsim_now(vs), T + MS(9));
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_int_equal(st.timeouts, 3);
  tn_link_close(l);
  tn_cli_vsim_free(vs);
}

static void test_new_errors(void **state) {
  (void)state;
  tn_hw_option o[] = {{"channels", "6"}};
  tn_hw_device_config c[] = {
      {.name = "head", .driver = "maestro", .uri = "sim", .options = o,
       .n_options = 1},
      {.name = "bus", .driver = "dynamixel", .uri = "sim"}};
  char msg[256] = "";
  tn_sim_options so = {.err_msg = msg, .err_msg_size = sizeof msg};
  tn_cli_vsim *vs = NULL;
  int ei = -1;
  /* The same specs and errors as tn_sim_new. */
  const char *bad[] = {"dro:0.1"};
  so.faults = bad, so.n_faults = 1;
  assert_int_equal(tn_cli_vsim_new(&vs, c, 2, &so, 0, &ei), TN_EPARSE);
  assert_null(vs);
  assert_int_equal(ei, 0);
  const char *nodev[] = {"drop:0.1", "arms:drop:0.1"};
  so.faults = nodev, so.n_faults = 2;
  assert_int_equal(tn_cli_vsim_new(&vs, c, 2, &so, 0, &ei), TN_EINVAL);
  assert_int_equal(ei, 1);
  assert_non_null(strstr(msg, "no device named 'arms' (devices: head, bus)"));
  /* A PWM board cannot show overload: refused when named for it, given to
   * the devices that can when named for none. */
  const char *ov[] = {"head:overload:1@1s"};
  so.faults = ov, so.n_faults = 1;
  assert_int_equal(tn_cli_vsim_new(&vs, c, 2, &so, 0, &ei), TN_ENOTSUP);
  assert_non_null(strstr(msg, "device 'head' (maestro) cannot show overload"));
  const char *ov_all[] = {"overload:1@1s"};
  so.faults = ov_all;
  assert_int_equal(tn_cli_vsim_new(&vs, c, 2, &so, 0, &ei), 0);
  tn_cli_vsim_free(vs);
  assert_int_equal(tn_cli_vsim_new(&vs, c, 1, &so, 0, &ei), TN_ENOTSUP);
  assert_non_null(strstr(msg, "no device can show overload"));
  tn_cli_vsim_free(NULL);
}

/* --- real drivers on virtual time ---------------------------------------- */

typedef struct drv_case {
  const char *driver;
  tn_hw_option emu[6];
  int n_emu;
  tn_hw_option drv[2];
  int n_drv;
  tn_dev_channel ch[2];
  double start[2];  /* the shafts' power-on positions the options set */
  double target[2]; /* device units */
  double v;         /* the model's speed, units/s; 0: distance / move_ns */
  tn_ns move_ns;
  int pwm; /* the servo follows at the next 20 ms frame; limp until then */
} drv_case;

static const double DXL_V = 330 * 0.229 * 4096 / 60; /* Velocity Limit */

static const drv_case cases[] = {
    {.driver = "dynamixel",
     .emu = {{"ids", "1,2"}, {"baud", "1000000"}, {"tau_ms", "0"},
             {"initial", "1000"}},
     .n_emu = 4,
     .drv = {{"protocol", "2"}},
     .n_drv = 1,
     .ch = {{1, 2048, 4096 / (2 * M_PI), 0, 4095},
            {2, 2048, -4096 / (2 * M_PI), 0, 4095}},
     .start = {1000, 1000},
     .target = {3000, 1600},
     .v = DXL_V},
    {.driver = "feetech",
     .emu = {{"ids", "1,2"}, {"tau_ms", "0"}, {"initial", "1000"}},
     .n_emu = 3,
     .ch = {{1, 2048, 4096 / (2 * M_PI), 0, 4095},
            {2, 2048, 4096 / (2 * M_PI), 0, 4095}},
     .start = {1000, 1000},
     .target = {3000, 1600},
     .v = 3400},
    {.driver = "lx16a",
     .emu = {{"ids", "1,2"}, {"tau_ms", "0"}, {"initial", "200"}},
     .n_emu = 3,
     .ch = {{1, 500, 1 / (0.24 * DEG), 0, 1000},
            {2, 500, -1 / (0.24 * DEG), 0, 1000}},
     .start = {200, 200},
     .target = {800, 350},
     .move_ns = MS(400)},
    {.driver = "maestro",
     .emu = {{"channels", "6"}, {"tau_ms", "0"}, {"initial_qus", "5000,7000"}},
     .n_emu = 3,
     .ch = {{0, 6000, 30 / DEG, 3968, 8000}, {1, 6000, -30 / DEG, 3968, 8000}},
     .start = {5000, 7000},
     .target = {7600, 4400},
     .v = 16000,
     .pwm = 1},
    {.driver = "ssc32",
     .emu = {{"baud", "115200"}, {"tau_ms", "0"},
             {"initial_us", "1000,0,0,0,0,2000"}},
     .n_emu = 3,
     .ch = {{0, 1500, 10 / DEG, 700, 2300}, {5, 1500, 10 / DEG, 700, 2300}},
     .start = {1000, 2000},
     .target = {2200, 800},
     .v = 4000,
     .pwm = 1},
};
#define N_CASES ((int)(sizeof cases / sizeof cases[0]))

typedef struct rig1 {
  tn_cli_vsim *vs;
  tn_dev *dev;
  tn_hw_device_config cfg;
  int emu_ch[2];
} rig1;

static void rig_up(rig1 *r, const drv_case *c, const char *const *faults,
                   int n_faults) {
  memset(r, 0, sizeof *r);
  r->vs = one(c->driver, c->emu, c->n_emu, faults, n_faults);
  tn_link *l;
  assert_int_equal(tn_cli_vsim_link_open(r->vs, 0, &l), 0);
  r->cfg = (tn_hw_device_config){.name = "dev", .driver = c->driver,
                                 .uri = tn_link_uri_text(l),
                                 .options = c->drv, .n_options = c->n_drv};
  char msg[256] = "";
  int rc = tn_dev_open_on(&r->cfg, l, c->ch, 2, &r->dev, msg, sizeof msg);
  if (rc != 0)
    fail_msg("%s: open: %s (%s)", c->driver, tn_strerror(rc), msg);
  tn_emu *e = tn_cli_vsim_emu(r->vs, 0);
  for (int i = 0; i < 2; i++) {
    r->emu_ch[i] = -1;
    for (int k = 0; k < tn_emu_n_channels(e); k++)
      if (tn_emu_channel_id(e, k) == c->ch[i].id)
        r->emu_ch[i] = k;
    assert_true(r->emu_ch[i] >= 0);
  }
}

static void rig_down(rig1 *r) {
  tn_dev_close(r->dev);
  tn_cli_vsim_free(r->vs);
}

static double speed(const drv_case *c, int i) {
  return c->v > 0 ? c->v
                  : fabs(c->target[i] - c->start[i]) / tn_ns_to_s(c->move_ns);
}

/* Where channel i's shaft may be at time t: the start until the motion
 * begins somewhere in [b0, b1], then a ramp at the model's speed, widened
 * by one 1 ms integration step and one unit of quantisation. */
static void expect_ramp(const drv_case *c, int i, double pos, tn_ns t,
                        tn_ns b0, tn_ns b1) {
  double v = speed(c, i), dir = c->target[i] > c->start[i] ? 1 : -1;
  double far = fmax(0, tn_ns_to_s(t - b0)) * v + v * 1e-3 + 1;
  double near = fmax(0, tn_ns_to_s(t - b1)) * v - v * 1e-3 - 1;
  double d = (pos - c->start[i]) * dir;
  double span = fabs(c->target[i] - c->start[i]);
  if (d > fmin(far, span) + 0.5 || d < fmin(near, span) - 0.5)
    fail_msg("%s ch %d at +%.1f ms: moved %.2f, want %.2f..%.2f (v %.1f/s)",
             c->driver, i, tn_ns_to_s(t - b0) * 1e3, d, near, far, v);
}

static tn_ns next_frame(tn_ns t) {
  tn_ns k = (t - START + MS(20) - 1) / MS(20);
  return START + k * MS(20);
}

static void test_drivers_move_and_read_back(void **state) {
  (void)state;
  for (int k = 0; k < N_CASES; k++) {
    const drv_case *c = &cases[k];
    rig1 r;
    rig_up(&r, c, NULL, 0);
    tn_emu *e = tn_cli_vsim_emu(r.vs, 0);
    int rb = (tn_dev_caps(r.dev) & TN_DEV_CAP_READ_POS) != 0;
    int torque = (tn_dev_caps(r.dev) & TN_DEV_CAP_TORQUE) != 0;
    /* Power-on: limp, where the options put the shafts. */
    for (int i = 0; i < 2; i++) {
      assert_int_equal(tn_emu_channel_holding(e, r.emu_ch[i],
                                              tn_cli_vsim_now(r.vs)),
                       0);
      assert_true(tn_emu_channel_pos(e, r.emu_ch[i], tn_cli_vsim_now(r.vs)) ==
                  c->start[i]);
    }
    if (torque)
      assert_int_equal(tn_dev_set_torque(r.dev, -1, 1), 0);
    /* Mid-frame, so the PWM boards' "next frame" is seen to matter. */
    tn_ns now = tn_cli_vsim_now(r.vs);
    tn_cli_vsim_advance(r.vs, next_frame(now + MS(1)) + MS(7) - now);
    double ang[2];
    for (int i = 0; i < 2; i++)
      ang[i] = tn_dev_channel_decode(&c->ch[i], c->target[i]);
    tn_ns tw0 = tn_cli_vsim_now(r.vs);
    int rc = tn_dev_write_targets(r.dev, NULL, ang, 2, c->move_ns);
    if (rc != 0)
      fail_msg("%s: write_targets: %s (%s)", c->driver, tn_strerror(rc),
               tn_dev_errmsg(r.dev));
    /* The frame(s) are on the wire within 4 ms of the last write (three
     * LX-16A frames at 115200 baud take 2.3 ms). */
    tn_ns tw1 = tn_cli_vsim_now(r.vs) + MS(4);
    tn_ns b0 = c->pwm ? next_frame(tw0) : tw0;
    tn_ns b1 = c->pwm ? next_frame(tw1) : tw1;
    if (c->pwm) { /* no pulse reached the servo yet: still limp, still */
      for (int i = 0; i < 2; i++) {
        assert_true(tn_emu_channel_pos(e, r.emu_ch[i], b0 - MS(1)) ==
                    c->start[i]);
        assert_int_equal(tn_emu_channel_holding(e, r.emu_ch[i], b0 - MS(1)),
                         0);
      }
    }
    /* The ramp at the model's speed, sampled every 10 ms for 60 ms. */
    for (tn_ns t = tw0; t <= tw0 + MS(60); t += MS(10))
      for (int i = 0; i < 2; i++)
        expect_ramp(c, i, tn_emu_channel_pos(e, r.emu_ch[i], t), t, b0, b1);
    /* A read-back in mid-move reports the shaft as the transaction found
     * it. */
    tn_cli_vsim_advance(r.vs, tw0 + MS(60) - tn_cli_vsim_now(r.vs));
    if (rb && !c->pwm) {
      tn_ns r0 = tn_cli_vsim_now(r.vs);
      double got[2];
      rc = tn_dev_read_positions(r.dev, NULL, got, 2);
      if (rc != 0)
        fail_msg("%s: read_positions: %s (%s)", c->driver, tn_strerror(rc),
                 tn_dev_errmsg(r.dev));
      tn_ns r1 = tn_cli_vsim_now(r.vs);
      assert_true(r1 > r0); /* the reply took wire time */
      for (int i = 0; i < 2; i++) {
        double u = c->ch[i].zero + got[i] * c->ch[i].units_per_rad;
        double p0 = tn_emu_channel_pos(e, r.emu_ch[i], r0);
        double p1 = tn_emu_channel_pos(e, r.emu_ch[i], r1);
        if (u < fmin(p0, p1) - 1.01 || u > fmax(p0, p1) + 1.01)
          fail_msg("%s ch %d: read back %.2f, shaft %.2f..%.2f", c->driver,
                   i, u, p0, p1);
      }
    }
    /* Arrived, holding, and read back exactly. */
    tn_cli_vsim_advance(r.vs, MS(1500));
    for (int i = 0; i < 2; i++) {
      tn_emu_channel_state st;
      assert_int_equal(tn_emu_channel_state_get(e, r.emu_ch[i],
                                                tn_cli_vsim_now(r.vs), &st),
                       0);
      if (fabs(st.pos - c->target[i]) > 0.5)
        fail_msg("%s ch %d: at %.2f, want %.0f", c->driver, i, st.pos,
                 c->target[i]);
      assert_int_equal(st.holding, 1);
      assert_int_equal(st.moving, 0);
      assert_true(st.initial == c->start[i]);
    }
    if (rb) {
      double got[2];
      assert_int_equal(tn_dev_read_positions(r.dev, NULL, got, 2), 0);
      for (int i = 0; i < 2; i++)
        assert_true(fabs(c->ch[i].zero + got[i] * c->ch[i].units_per_rad -
                         c->target[i]) < 1.01);
    }
    rig_down(&r);
  }
}

/* Every reply dropped: the driver's read times out, and the virtual clock
 * stands exactly at the deadline that read waited for, a wire-time-sized
 * step after the request, not a wall-clock time. */
static void test_drop_times_out_at_the_deadline(void **state) {
  (void)state;
  for (int k = 0; k < N_CASES; k++) {
    const drv_case *c = &cases[k];
    rig1 r;
    rig_up(&r, c, NULL, 0);
    tn_sim_fault f;
    assert_int_equal(tn_sim_fault_parse("drop:1", &f), 0);
    assert_int_equal(tn_emu_add_fault(tn_cli_vsim_emu(r.vs, 0), &f), 0);
    int rb = (tn_dev_caps(r.dev) & TN_DEV_CAP_READ_POS) != 0;
    for (int n = 0; n < 3; n++) {
      tn_ns t0 = tn_cli_vsim_now(r.vs);
      double pos[2];
      tn_dev_status st;
      int rc = rb ? tn_dev_read_positions(r.dev, NULL, pos, 2)
                  : tn_dev_read_status(r.dev, -1, &st);
      if (rc != TN_ETIMEOUT)
        fail_msg("%s: read %d: %s, want a timeout", c->driver, n,
                 tn_strerror(rc));
      tn_ns t1 = tn_cli_vsim_now(r.vs);
      assert_int_equal(tn_cli_vsim_last_read(r.vs), TN_ETIMEOUT);
      if (t1 != tn_cli_vsim_last_deadline(r.vs))
        fail_msg("%s: clock %lld, deadline %lld", c->driver, (long long)t1,
                 (long long)tn_cli_vsim_last_deadline(r.vs));
      if (t1 <= t0 || t1 - t0 > MS(500))
        fail_msg("%s: timed out %lld ns after the request", c->driver,
                 (long long)(t1 - t0));
      tn_cli_vsim_advance(r.vs, MS(10));
    }
    tn_dev_stats s;
    tn_dev_stats_get(r.dev, &s);
    assert_true(s.err[TN_DEV_ERR_TIMEOUT] >= 3);
    rig_down(&r);
  }
}

/* --- determinism ---------------------------------------------------------- */

typedef struct run_out {
  char *trace[N_CASES];
  size_t trace_len[N_CASES];
  char *log;
  size_t log_len;
} run_out;

/* All five devices on one clock with reply faults and timed faults, a
 * 50 Hz loop of writes and read-backs for 1 s. */
static void scripted_run(uint64_t seed, run_out *out) {
  static const char *const names[N_CASES] = {"d", "f", "l", "m", "s"};
  tn_hw_device_config cfg[N_CASES];
  for (int k = 0; k < N_CASES; k++)
    cfg[k] = (tn_hw_device_config){.name = names[k],
                                   .driver = cases[k].driver, .uri = "sim",
                                   .options = cases[k].emu,
                                   .n_options = cases[k].n_emu};
  const char *faults[] = {"d:overload:2@0.4s", "m:brownout@0.5s",
                          "l:latency:2ms"};
  tn_sim_options so = {.seed = seed, .faults = faults, .n_faults = 3,
                       .record_hz = 200};
  tn_cli_vsim *vs;
  assert_int_equal(tn_cli_vsim_new(&vs, cfg, N_CASES, &so, START, NULL), 0);
  FILE *tf[N_CASES];
  tn_dev *dev[N_CASES];
  tn_hw_device_config dc[N_CASES];
  for (int k = 0; k < N_CASES; k++) {
    tf[k] = open_memstream(&out->trace[k], &out->trace_len[k]);
    tn_emu_set_trace(tn_cli_vsim_emu(vs, k), tf[k]);
    tn_link *l;
    assert_int_equal(tn_cli_vsim_link_open(vs, k, &l), 0);
    dc[k] = (tn_hw_device_config){.name = names[k], .driver = cases[k].driver,
                                  .uri = tn_link_uri_text(l),
                                  .options = cases[k].drv,
                                  .n_options = cases[k].n_drv};
    dev[k] = NULL;
    int rc = tn_dev_open_on(&dc[k], l, cases[k].ch, 2, &dev[k], NULL, 0);
    if (rc != 0)
      fail_msg("%s: open: %s", cases[k].driver, tn_strerror(rc));
    /* Reply faults after open, so that every device opens. */
    static const char *const reply_faults[] = {"drop:0.2", "corrupt:0.1"};
    for (int f = 0; f < 2; f++) {
      tn_sim_fault ft;
      assert_int_equal(tn_sim_fault_parse(reply_faults[f], &ft), 0);
      assert_int_equal(tn_emu_add_fault(tn_cli_vsim_emu(vs, k), &ft), 0);
    }
  }
  FILE *log = open_memstream(&out->log, &out->log_len);
  for (int tick = 0; tick < 50; tick++) {
    for (int k = 0; k < N_CASES; k++) {
      if (!dev[k]) {
        fprintf(log, "%d %d closed\n", tick, k);
        continue;
      }
      double a[2] = {0.3 * sin(tick * 0.2), -0.2 * sin(tick * 0.3)};
      int rw = tn_dev_write_targets(dev[k], NULL, a, 2, MS(20));
      double p[2] = {0, 0};
      int rr = (tn_dev_caps(dev[k]) & TN_DEV_CAP_READ_POS)
                   ? tn_dev_read_positions(dev[k], NULL, p, 2)
                   : 0;
      tn_emu *e = tn_cli_vsim_emu(vs, k);
      tn_ns now = tn_cli_vsim_now(vs);
      fprintf(log, "%d %d %d %d %lld %a %a %a %d\n", tick, k, rw, rr,
              (long long)now, p[0], p[1], tn_emu_channel_pos(e, 0, now),
              tn_emu_channel_holding(e, 0, now));
    }
    tn_ns now = tn_cli_vsim_now(vs);
    tn_cli_vsim_clock(vs)->sleep_until(tn_cli_vsim_clock(vs)->user,
                                       START + (tick + 1) * MS(20) > now
                                           ? START + (tick + 1) * MS(20)
                                           : now);
  }
  for (int k = 0; k < N_CASES; k++) {
    tn_emu *e = tn_cli_vsim_emu(vs, k);
    int n = tn_emu_samples_n(e);
    fprintf(log, "samples %d %d\n", k, n);
    for (int s = 0; s < n; s += 7) {
      tn_ns t;
      double pos[32];
      uint8_t hold[32];
      assert_int_equal(tn_emu_sample_get(e, s, &t, pos, hold), 0);
      fprintf(log, "%lld %a %d\n", (long long)t, pos[0], hold[0]);
    }
    tn_dev_close(dev[k]);
    tn_emu_set_trace(e, NULL);
    fclose(tf[k]);
  }
  fclose(log);
  tn_cli_vsim_free(vs);
}

static void run_free(run_out *o) {
  for (int k = 0; k < N_CASES; k++)
    free(o->trace[k]);
  free(o->log);
}

static void test_same_seed_same_bytes(void **state) {
  (void)state;
  run_out a, b, c;
  scripted_run(11, &a);
  scripted_run(11, &b);
  scripted_run(12, &c);
  int differs = 0;
  for (int k = 0; k < N_CASES; k++) {
    assert_true(a.trace_len[k] > 1000); /* the run talked */
    assert_int_equal(a.trace_len[k], b.trace_len[k]);
    assert_memory_equal(a.trace[k], b.trace[k], a.trace_len[k]);
    differs |= a.trace_len[k] != c.trace_len[k] ||
               memcmp(a.trace[k], c.trace[k], a.trace_len[k]) != 0;
  }
  assert_int_equal(a.log_len, b.log_len);
  assert_memory_equal(a.log, b.log, a.log_len);
  /* Another seed draws other faults: the comparison above can fail. */
  assert_true(differs);
  /* The faults did happen: some reads failed. */
  assert_non_null(strstr(a.log, " -10 ")); /* TN_ETIMEOUT */
  run_free(&a);
  run_free(&b);
  run_free(&c);
}

/* Power-on poses without options: drawn from the seed, inside the range,
 * the same for the same seed; a Maestro reports an off channel as no
 * position at all. */
static void test_seeded_power_on(void **state) {
  (void)state;
  tn_hw_option mo[] = {{"channels", "6"}, {"pose_range", "5000:5200,,7000:7001"}};
  tn_hw_option bo[] = {{"ids", "1-4"}};
  tn_hw_device_config c[] = {
      {.name = "m", .driver = "maestro", .uri = "sim", .options = mo,
       .n_options = 2},
      {.name = "b", .driver = "feetech", .uri = "sim", .options = bo,
       .n_options = 1}};
  double first[2][6];
  for (int run = 0; run < 3; run++) {
    tn_sim_options so = {.seed = run < 2 ? 5 : 6};
    tn_cli_vsim *vs;
    assert_int_equal(tn_cli_vsim_new(&vs, c, 2, &so, START, NULL), 0);
    int same = 1;
    for (int d = 0; d < 2; d++) {
      tn_emu *e = tn_cli_vsim_emu(vs, d);
      for (int i = 0; i < 4; i++) {
        double p = tn_emu_channel_pos(e, i, START);
        if (d == 0 && i == 0)
          assert_true(p >= 5000 && p <= 5200);
        else if (d == 0 && i == 2)
          assert_true(p >= 7000 && p <= 7001);
        else if (d == 0)
          assert_true(p >= 3968 && p <= 8000); /* the board's min..max */
        else
          assert_true(p >= 0 && p <= 4095);
        assert_true(p == round(p));
        if (run == 0)
          first[d][i] = p;
        same &= p == first[d][i];
        /* Still there a second later: nothing moves a limp shaft. */
        assert_true(tn_emu_channel_pos(e, i, START + MS(1000)) == p);
      }
    }
    assert_int_equal(same, run < 2);
    if (run == 0) {
      tn_cli_vsim_advance(vs, MS(1000));
      tn_link *l;
      assert_int_equal(tn_cli_vsim_link_open(vs, 0, &l), 0);
      tn_dev_channel ch = {0, 6000, 30 / DEG, 3968, 8000};
      tn_hw_device_config dc = {.name = "m", .driver = "maestro",
                                .uri = tn_link_uri_text(l)};
      tn_dev *dev;
      assert_int_equal(tn_dev_open_on(&dc, l, &ch, 1, &dev, NULL, 0), 0);
      double a = 0;
      assert_int_equal(tn_dev_read_positions(dev, NULL, &a, 1), 0);
      assert_true(isnan(a));
      tn_dev_close(dev);
    }
    tn_cli_vsim_free(vs);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_link_read_semantics),
      cmocka_unit_test(test_new_errors),
      cmocka_unit_test(test_seeded_power_on),
      cmocka_unit_test(test_drivers_move_and_read_back),
      cmocka_unit_test(test_drop_times_out_at_the_deadline),
      cmocka_unit_test(test_same_seed_same_bytes),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
