/* What every emulator shows from the device's side of the wire: the
 * power-on state of the real boards (outputs or torque off, shafts at an
 * option's or a seeded pose, nothing moving before the first pulse), the
 * Maestro's home settings, errors and serial timeout (Maestro User's Guide
 * 4.e), brown-outs, faults as each protocol reports them, the fault kinds a
 * PWM board cannot show, silence that still obeys, and the observation API
 * (holding state, the sampler). Request frames are written here from the
 * vendor docs (Dynamixel CRC-16 poly 0x8005 computed bitwise below, the
 * Feetech/LX-16A ~sum checksum via simclient.h), never by tendon's
 * drivers. */
#include "simclient.h"

#include "core/err.h"
#include "sim/fault.h"

#include <math.h>

/* --- frames ---------------------------------------------------------------- */

static uint16_t crc16(const uint8_t *d, size_t n) {
  uint16_t crc = 0;
  for (size_t i = 0; i < n; i++)
    for (int b = 7; b >= 0; b--) {
      int bit = ((crc >> 15) ^ (d[i] >> b)) & 1;
      crc = (uint16_t)(crc << 1);
      if (bit)
        crc ^= 0x8005;
    }
  return crc;
}

/* A Dynamixel 2.0 packet (no byte stuffing needed for the values here):
 * id, instruction (0x55 for a status, then err as the first param) and
 * params as hex. Rotating static buffers. */
static const char *dx(int id, int inst, const char *params_hex) {
  static char out[8][512];
  static int k;
  char *o = out[k++ & 7];
  uint8_t p[128], b[160];
  size_t n = sc_hex(params_hex, p), m = 0;
  b[m++] = 0xFF, b[m++] = 0xFF, b[m++] = 0xFD, b[m++] = 0x00;
  b[m++] = (uint8_t)id;
  b[m++] = (uint8_t)(n + 3), b[m++] = 0;
  b[m++] = (uint8_t)inst;
  memcpy(b + m, p, n);
  m += n;
  uint16_t c = crc16(b, m);
  b[m++] = (uint8_t)c, b[m++] = (uint8_t)(c >> 8);
  sc_hexstr(b, m, o, 512);
  return o;
}

static const char *ft(int id, int code, const char *p) {
  return sc_sum_frame(0xFF, 2, id, code, p);
}
static const char *lx(int id, int cmd, const char *p) {
  return sc_sum_frame(0x55, 3, id, cmd, p);
}
static const char *asc(const char *s) {
  static char out[4][512];
  static int k;
  char *o = out[k++ & 3];
  sc_hexstr((const uint8_t *)s, strlen(s), o, 512);
  return o;
}

static void add_fault(tn_emu *e, const char *spec) {
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse(spec, &f), 0);
  assert_int_equal(tn_emu_add_fault(e, &f), 0);
}

/* Send req at t; the reply must be want, byte for byte, taken as each byte
 * arrives (so the emulator's time goes no further than the reply's last
 * byte); want "" means nothing at all is queued. Times passed in must not
 * go back. */
static void at(tn_emu *e, tn_ns t, const char *req, const char *want) {
  uint8_t got[256], w[256], b[256];
  size_t n = sc_hex(req, b), ng = 0;
  assert_int_equal(tn_emu_write(e, b, n, t), 0);
  tn_ns nr;
  while ((nr = tn_emu_next_ready(e)) >= 0 && nr <= t + SC_MS(20) &&
         ng < sizeof got)
    ng += tn_emu_read(e, got + ng, sizeof got - ng, nr);
  size_t nw = sc_hex(want, w);
  if (nw == 0 && tn_emu_next_ready(e) >= 0)
    fail_msg("at %.3f s, %s: a reply is queued", (double)t * 1e-9, req);
  char gs[800];
  sc_hexstr(got, ng, gs, sizeof gs);
  if (ng != nw || memcmp(got, w, nw) != 0)
    fail_msg("at %.3f s, %s: got [%s], want [%s]", (double)t * 1e-9, req, gs,
             want);
}

static double pos(tn_emu *e, int ch, tn_ns t) {
  return tn_emu_channel_pos(e, ch, t);
}

/* --- power-on -------------------------------------------------------------- */

static void test_maestro_power_on(void **state) {
  (void)state;
  const char *opts = "channels=6;tau_ms=0;pose_range=4000:4000,,7000:7100";
  tn_emu *e = sc_emu("maestro", opts);
  /* No pulses: every channel reports 0 and every servo is limp; the shafts
   * are where the pose range and the seed put them. */
  assert_true(pos(e, 0, 0) == 4000);
  double p1 = pos(e, 1, 0), p2 = pos(e, 2, 0);
  assert_true(p1 >= 3968 && p1 <= 8000 && p1 == round(p1));
  assert_true(p2 >= 7000 && p2 <= 7100 && p2 == round(p2));
  for (int ch = 0; ch < 6; ch++) {
    char q[8];
    snprintf(q, sizeof q, "90 %02X", ch);
    at(e, SC_MS(10 + 20 * ch), q, "00 00");
  }
  for (int ch = 0; ch < 6; ch++)
    assert_int_equal(tn_emu_channel_holding(e, ch, SC_MS(150)), 0);
  /* Nothing moves a limp shaft. */
  assert_true(pos(e, 1, SC_MS(300)) == p1);
  /* The first pulse, commanded mid-frame at 310 ms, reaches the servo at
   * the 320 ms frame, which then jumps at its full 16000 qus/s. */
  at(e, SC_MS(310), "84 00 70 2E", "");
  assert_true(pos(e, 0, SC_MS(319)) == 4000);
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(319)), 0);
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(320)), 1);
  double p = pos(e, 0, SC_MS(330));
  assert_true(fabs(p - 4160) <= 17);
  assert_true(pos(e, 0, SC_MS(500)) == 6000);
  tn_emu_free(e);
  /* The same seed, the same poses; another seed set before the first byte
   * draws again; after it, nothing moves. */
  tn_emu *a = sc_emu("maestro", opts), *b = sc_emu("maestro", opts);
  assert_true(pos(a, 1, 0) == p1);
  tn_emu_set_seed(b, 99);
  double q1 = pos(b, 1, 0);
  assert_true(q1 != p1 && q1 >= 3968 && q1 <= 8000);
  assert_true(pos(b, 0, 0) == 4000);
  at(b, 0, "A1", "00 00");
  tn_emu_set_seed(b, 5);
  assert_true(pos(b, 1, SC_MS(100)) == q1);
  tn_emu_free(a);
  tn_emu_free(b);
}

static void test_ssc32_power_on(void **state) {
  (void)state;
  tn_emu *e = sc_emu("ssc32", "baud=115200;tau_ms=0;initial_us=1000,,1400");
  assert_true(pos(e, 0, 0) == 1000);
  assert_true(pos(e, 2, 0) == 1400);
  double p1 = pos(e, 1, 0);
  assert_true(p1 >= 500 && p1 <= 2500 && p1 == round(p1));
  at(e, SC_MS(1), asc("QP0\r"), "00"); /* no pulse */
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(21)), 0);
  at(e, SC_MS(25), asc("#0P1500\r"), "");
  assert_true(pos(e, 0, SC_MS(39)) == 1000);
  assert_true(fabs(pos(e, 0, SC_MS(50)) - 1040) <= 5); /* 4000 us/s */
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(50)), 1);
  tn_emu_free(e);
  /* initial_us has one entry per pin at most. */
  tn_hw_option o[] = {{"initial_us", "1,2,3,4,5,6,7,8,9,10,11,12,13,14,15,16,"
                                     "17,18,19,20,21,22,23,24,25,26,27,28,29,"
                                     "30,31,32,33"}};
  tn_hw_device_config c = {.name = "s", .driver = "ssc32", .options = o,
                           .n_options = 1};
  assert_int_equal(tn_emu_new(&e, &c, 0), TN_EINVAL);
}

static void test_bus_power_on(void **state) {
  (void)state;
  tn_emu *d = sc_emu("dynamixel",
                     "ids=1-3;baud=1000000;pose_range=1000:1100,,3000:3000");
  double p0 = pos(d, 0, 0), p1 = pos(d, 1, 0);
  assert_true(p0 >= 1000 && p0 <= 1100 && p1 >= 0 && p1 <= 4095);
  assert_true(pos(d, 2, 0) == 3000);
  /* Present Position 3000 = B8 0B 00 00; Torque Enable 0. */
  at(d, SC_MS(1), dx(3, 0x02, "84 00 04 00"), dx(3, 0x55, "00 B8 0B 00 00"));
  at(d, SC_MS(30), dx(3, 0x02, "40 00 01 00"), dx(3, 0x55, "00 00"));
  for (int i = 0; i < 3; i++)
    assert_int_equal(tn_emu_channel_holding(d, i, SC_MS(50)), 0);
  assert_true(pos(d, 0, SC_MS(2000)) == p0);
  tn_emu_free(d);
  tn_emu *f = sc_emu("feetech", "ids=1,2;pose_range=,2500:2500");
  assert_true(pos(f, 1, 0) == 2500);
  at(f, SC_MS(1), ft(2, 0x02, "38 02"), ft(2, 0, "C4 09"));
  at(f, SC_MS(30), ft(2, 0x02, "28 01"), ft(2, 0, "00"));
  tn_emu_free(f);
  tn_emu *l = sc_emu("lx16a", "ids=1;pose_range=700:700");
  at(l, SC_MS(1), lx(1, 28, ""), lx(1, 28, "BC 02"));
  at(l, SC_MS(30), lx(1, 32, ""), lx(1, 32, "00"));
  at(l, SC_MS(60), lx(1, 2, ""), lx(1, 2, "BC 02 00 00"));
  tn_emu_free(l);
  /* pose_range: at most one lo:hi per channel, lo <= hi, numbers. */
  static const char *const bad[] = {"1:2,3:4", "5:4", "abc", "1:", ":2",
                                    "1:2;"};
  for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
    tn_hw_option o[] = {{"ids", "1"}, {"pose_range", bad[k]}};
    tn_hw_device_config c = {.name = "b", .driver = "dynamixel", .options = o,
                             .n_options = 2};
    tn_emu *x = NULL;
    if (tn_emu_new(&x, &c, 0) != TN_EINVAL)
      fail_msg("pose_range '%s' accepted", bad[k]);
    assert_null(x);
  }
}

/* --- the Maestro's home settings, errors, timeout, brown-out -------------- */

static void test_maestro_home_and_errors(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "channels=3;tau_ms=0;home_qus=0,7000,ignore;"
                                "initial_qus=5000,5000,5000");
  /* "On startup or error": ch 1 starts pulsing at its home, 7000. */
  at(e, SC_MS(1), "90 01", "58 1B");
  at(e, SC_MS(2), "90 00", "00 00");
  assert_int_equal(tn_emu_channel_holding(e, 1, SC_MS(5)), 1);
  assert_true(pos(e, 1, SC_MS(200)) == 7000);
  at(e, SC_MS(300), "9F 03 00 7C 2A 70 2E 64 32", ""); /* 5500 6000 6500 */
  at(e, SC_MS(310), "90 02", "64 19");
  /* A stray data byte: protocol error, and every channel goes home: 0 off,
   * 1 to 7000, 2 ("ignore") stays. */
  at(e, SC_MS(320), "05", "");
  at(e, SC_MS(330), "90 00", "00 00");
  at(e, SC_MS(340), "90 01", "58 1B");
  at(e, SC_MS(350), "90 02", "64 19");
  at(e, SC_MS(360), "A1", "10 00");
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(400)), 0);
  /* Go Home does the same without an error. */
  at(e, SC_MS(500), "84 01 70 2E", "");
  at(e, SC_MS(510), "A2", "");
  at(e, SC_MS(520), "90 01", "58 1B");
  at(e, SC_MS(530), "A1", "00 00");
  tn_emu_free(e);
  /* One entry per channel at most (12 by default). */
  tn_hw_option o[] = {{"home_qus", "0,1,2,3,4,5,6,7,8,9,10,11,12"}};
  tn_hw_device_config c = {.name = "m", .driver = "maestro", .options = o,
                           .n_options = 1};
  assert_int_equal(tn_emu_new(&e, &c, 0), TN_EINVAL);
  o[0].value = "0,x";
  assert_int_equal(tn_emu_new(&e, &c, 0), TN_EINVAL);
}

static void test_maestro_serial_timeout(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "channels=2;tau_ms=0;serial_timeout_ms=100;"
                                "initial_qus=5000,5000");
  /* Each valid command restarts the 100 ms timer (4 bytes, 347 us; 2 bytes
   * 174 us at 115200 baud). */
  at(e, 0, "84 00 70 2E", "");
  at(e, SC_MS(60), "90 00", "70 17");
  at(e, SC_MS(150), "90 00", "70 17");
  /* Silent from 150.17 ms: at 250.17 ms the timeout (bit 5) sends the
   * channels home (off); the servo goes limp at the next frame. */
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(250)), 1);
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(261)), 0);
  at(e, SC_MS(300), "90 00", "00 00");
  at(e, SC_MS(310), "A1", "20 00");
  assert_true(pos(e, 0, SC_MS(1000)) == 6000);
  tn_emu_free(e);
  /* Off by default (factory): a minute of silence changes nothing. */
  e = sc_emu("maestro", "channels=2");
  at(e, 0, "84 00 70 2E", "");
  at(e, SC_S(60), "90 00", "70 17");
  at(e, SC_S(61), "A1", "00 00");
  tn_emu_free(e);
}

static void test_maestro_brownout(void **state) {
  (void)state;
  /* Home "ignore", so that the error below leaves the outputs alone. */
  tn_emu *e = sc_emu("maestro", "channels=2;tau_ms=0;initial_qus=5000,5000;"
                                "home_qus=ignore,ignore");
  add_fault(e, "brownout@1s");
  at(e, 0, "87 00 0A 00", "");         /* speed 10: 1000 qus/s */
  at(e, SC_MS(10), "84 00 70 2E", ""); /* from off: jumps to 6000 */
  at(e, SC_MS(40), "90 00", "70 17");
  at(e, SC_MS(100), "84 00 58 36", ""); /* 7000, ramping for 1 s */
  at(e, SC_MS(620), "05", "");          /* error bit 4, to see it cleared */
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(1000) - 1), 1);
  double p = pos(e, 0, SC_MS(1000));
  assert_true(p > 6700 && p < 7000);
  /* At 1 s the board resets: no pulses (even on "ignore" channels), the
   * error register clear, the speed lost; the shaft stays where the power
   * left it. */
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(1001)), 0);
  at(e, SC_MS(1050), "90 00", "00 00");
  at(e, SC_MS(1080), "A1", "00 00");
  assert_true(pos(e, 0, SC_MS(1500)) == p);
  at(e, SC_MS(1600), "84 00 70 2E", "");
  at(e, SC_MS(1630), "84 00 58 36", ""); /* no speed limit any more */
  at(e, SC_MS(1660), "90 00", "58 1B");
  tn_emu_free(e);
}

/* --- faults ---------------------------------------------------------------- */

static void test_pwm_boards_refuse_what_they_cannot_show(void **state) {
  (void)state;
  static const char *const drivers[] = {"maestro", "ssc32", "dynamixel",
                                        "feetech", "lx16a"};
  static const char *const specs[] = {"drop:0.5",     "corrupt:0.5",
                                      "latency:1ms",  "silent:1s+1s",
                                      "overload:1@1s", "overheat:1@1s",
                                      "stall:1@1s",   "brownout@1s"};
  for (int d = 0; d < 5; d++) {
    tn_emu *e = sc_emu(drivers[d], "ids=1");
    for (int k = 0; k < 8; k++) {
      tn_sim_fault f;
      assert_int_equal(tn_sim_fault_parse(specs[k], &f), 0);
      int pwm = d < 2;
      int cannot = pwm && (f.kind == TN_SIM_FAULT_OVERLOAD ||
                           f.kind == TN_SIM_FAULT_OVERHEAT);
      assert_int_equal(tn_emu_add_fault(e, &f), cannot ? TN_ENOTSUP : 0);
      const char *why = tn_emu_fault_refusal(e, f.kind);
      if (cannot)
        assert_non_null(strstr(why, "PWM board"));
      else
        assert_null(why);
    }
    tn_emu_free(e);
  }
}

/* Silence drops the replies only: the device hears, obeys and feeds its
 * watchdog, and answers again when the silence ends. */
static void test_silent_device_still_acts(void **state) {
  (void)state;
  tn_emu *m = sc_emu("maestro", "channels=2;tau_ms=0;initial_qus=5000");
  add_fault(m, "silent:0s+1s");
  at(m, SC_MS(1), "84 00 70 2E", "");
  at(m, SC_MS(500), "90 00", "");
  assert_true(pos(m, 0, SC_MS(900)) == 6000);
  at(m, SC_MS(1200), "90 00", "70 17");
  tn_emu_free(m);

  tn_emu *s = sc_emu("ssc32", "baud=115200;tau_ms=0;initial_us=1000");
  add_fault(s, "silent:0s+1s");
  at(s, SC_MS(1), asc("#0P1500\r"), "");
  at(s, SC_MS(500), asc("QP0\r"), "");
  assert_true(pos(s, 0, SC_MS(900)) == 1500);
  at(s, SC_MS(1200), asc("QP0\r"), "96");
  tn_emu_free(s);

  tn_emu *d = sc_emu("dynamixel", "ids=1;baud=1000000;initial=1000;tau_ms=0");
  add_fault(d, "silent:0s+1s");
  at(d, SC_MS(1), dx(1, 0x03, "40 00 01"), "");    /* torque on */
  at(d, SC_MS(2), dx(1, 0x03, "62 00 05"), "");    /* watchdog 100 ms */
  at(d, SC_MS(3), dx(1, 0x03, "74 00 D0 07 00 00"), ""); /* goal 2000 */
  for (int k = 1; k <= 19; k++) /* an instruction every 50 ms */
    at(d, SC_MS(3 + 50 * k), dx(1, 0x01, ""), "");
  assert_true(pos(d, 0, SC_MS(990)) == 2000);
  /* Answering again; the watchdog never expired. */
  at(d, SC_MS(1010), dx(1, 0x02, "62 00 01 00"), dx(1, 0x55, "00 05"));
  at(d, SC_MS(1030), dx(1, 0x02, "84 00 04 00"),
     dx(1, 0x55, "00 D0 07 00 00"));
  tn_emu_free(d);

  tn_emu *f = sc_emu("feetech", "ids=1;initial=1000;tau_ms=0");
  add_fault(f, "silent:0s+1s");
  at(f, SC_MS(1), ft(1, 0x03, "2A D0 07"), ""); /* goal 2000 */
  at(f, SC_MS(500), ft(1, 0x02, "38 02"), "");
  assert_true(pos(f, 0, SC_MS(900)) == 2000);
  at(f, SC_MS(1200), ft(1, 0x02, "38 02"), ft(1, 0, "D0 07"));
  tn_emu_free(f);

  tn_emu *l = sc_emu("lx16a", "ids=1;initial=200;tau_ms=0");
  add_fault(l, "silent:0s+1s");
  at(l, SC_MS(1), lx(1, 1, "20 03 2C 01"), ""); /* 800 in 300 ms */
  at(l, SC_MS(500), lx(1, 28, ""), "");
  assert_true(pos(l, 0, SC_MS(900)) == 800);
  at(l, SC_MS(1200), lx(1, 28, ""), lx(1, 28, "20 03"));
  tn_emu_free(l);
}

static void test_dynamixel_faults(void **state) {
  (void)state;
  tn_emu *e = sc_emu("dynamixel", "ids=1,2;baud=1000000;initial=2048");
  add_fault(e, "overheat:1@0.1s");
  add_fault(e, "overload:2@0.1s");
  at(e, SC_MS(1), dx(1, 0x03, "40 00 01"), dx(1, 0x55, "00"));
  /* Servo 2's Shutdown mask (63, EEPROM) cleared before torque on: its
   * overload is reported but does not cut torque. */
  at(e, SC_MS(2), dx(2, 0x03, "3F 00 00"), dx(2, 0x55, "00"));
  at(e, SC_MS(3), dx(2, 0x03, "40 00 01"), dx(2, 0x55, "00"));
  /* Overheating (bit 2) on servo 1: Alert in every status, temperature
   * above the limit (80 -> 81), torque off by the factory mask (0x34). */
  at(e, SC_MS(200), dx(1, 0x01, ""), dx(1, 0x55, "80 06 04 26"));
  at(e, SC_MS(210), dx(1, 0x02, "46 00 01 00"), dx(1, 0x55, "80 04"));
  at(e, SC_MS(220), dx(1, 0x02, "92 00 01 00"), dx(1, 0x55, "80 51"));
  at(e, SC_MS(230), dx(1, 0x02, "40 00 01 00"), dx(1, 0x55, "80 00"));
  assert_int_equal(tn_emu_channel_holding(e, 0, SC_MS(240)), 0);
  /* Overload (bit 5) on servo 2: Alert, and torque stays on. */
  at(e, SC_MS(250), dx(2, 0x02, "46 00 01 00"), dx(2, 0x55, "80 20"));
  at(e, SC_MS(260), dx(2, 0x02, "40 00 01 00"), dx(2, 0x55, "80 01"));
  assert_int_equal(tn_emu_channel_holding(e, 1, SC_MS(270)), 1);
  tn_emu_free(e);
  /* Protocol 1.0 (AX-12A): the error byte of every status carries the
   * overload bit (5), and the Alarm Shutdown default (0x24) cuts torque. */
  e = sc_emu("dynamixel", "protocol=1;ids=1;baud=1000000;initial=512");
  add_fault(e, "stall:1@0.1s");
  at(e, SC_MS(1), "FF FF 01 04 03 18 01 DE", "FF FF 01 02 00 FC");
  at(e, SC_MS(200), "FF FF 01 02 01 FB", "FF FF 01 02 20 DC");
  at(e, SC_MS(210), "FF FF 01 04 02 18 01 DF", "FF FF 01 03 20 00 DB");
  tn_emu_free(e);
}

static void test_feetech_and_lx16a_faults(void **state) {
  (void)state;
  tn_emu *f = sc_emu("feetech", "ids=1,2;initial=1000;tau_ms=0");
  add_fault(f, "overload:1@0.1s");
  add_fault(f, "brownout@0.5s");
  at(f, SC_MS(1), ft(1, 0x03, "28 01"), ft(1, 0, ""));
  at(f, SC_MS(2), ft(2, 0x03, "28 01"), ft(2, 0, ""));
  assert_int_equal(tn_emu_channel_holding(f, 0, SC_MS(50)), 1);
  /* Overload: status bit 5 in every reply, torque cut by the Unload mask
   * (19, default 44 = temperature, current, overload). */
  at(f, SC_MS(200), ft(1, 0x01, ""), ft(1, 0x20, ""));
  at(f, SC_MS(210), ft(1, 0x02, "28 01"), ft(1, 0x20, "00"));
  assert_int_equal(tn_emu_channel_holding(f, 0, SC_MS(220)), 0);
  assert_int_equal(tn_emu_channel_holding(f, 1, SC_MS(220)), 1);
  /* Brown-out: both reset, status clear, torque off. */
  at(f, SC_MS(600), ft(1, 0x01, ""), ft(1, 0, ""));
  at(f, SC_MS(610), ft(2, 0x02, "28 01"), ft(2, 0, "00"));
  assert_int_equal(tn_emu_channel_holding(f, 1, SC_MS(620)), 0);
  tn_emu_free(f);

  tn_emu *l = sc_emu("lx16a", "ids=1,2;initial=200;tau_ms=0");
  add_fault(l, "stall:1@0.1s");
  add_fault(l, "overheat:2@0.1s");
  at(l, SC_MS(1), "55 55 02 04 23 00 D6", ""); /* servo 2: LED/alarm mask 0 */
  at(l, SC_MS(2), lx(1, 1, "20 03 E8 03"), ""); /* 800 in 1 s */
  at(l, SC_MS(3), lx(2, 1, "20 03 E8 03"), "");
  /* Servo 1 blocked at 0.1 s (about 260): locked rotor unloads it. */
  double stuck = pos(l, 0, SC_MS(100));
  assert_true(stuck > 240 && stuck < 280);
  assert_true(pos(l, 0, SC_MS(900)) == stuck);
  at(l, SC_MS(200), lx(1, 32, ""), lx(1, 32, "00"));
  /* Servo 2 over temperature (85 -> 86) but its mask is 0: it keeps its
   * load and arrives. */
  at(l, SC_MS(210), lx(2, 26, ""), lx(2, 26, "56"));
  at(l, SC_MS(220), lx(2, 32, ""), lx(2, 32, "01"));
  assert_true(pos(l, 1, SC_MS(1500)) == 800);
  tn_emu_free(l);
}

/* A stalled hobby servo is invisible to its board: Get Position, Get
 * Errors and QP report what was commanded, only the shaft is stuck. */
static void test_pwm_stall_is_invisible(void **state) {
  (void)state;
  tn_emu *m = sc_emu("maestro", "channels=2;tau_ms=0;initial_qus=5000");
  add_fault(m, "stall:0@0.05s");
  at(m, SC_MS(1), "84 00 70 2E", "");
  double p = pos(m, 0, SC_MS(50));
  assert_true(p > 5000 && p < 6000);
  assert_true(pos(m, 0, SC_MS(500)) == p);
  at(m, SC_MS(510), "90 00", "70 17");
  at(m, SC_MS(520), "A1", "00 00");
  tn_emu_free(m);
  tn_emu *s = sc_emu("ssc32", "baud=115200;tau_ms=0;initial_us=1000");
  add_fault(s, "stall:*@0.05s");
  at(s, SC_MS(1), asc("#0P2000\r"), "");
  p = pos(s, 0, SC_MS(50));
  assert_true(p > 1000 && p < 2000);
  assert_true(pos(s, 0, SC_MS(500)) == p);
  at(s, SC_MS(510), asc("QP0\r"), "C8");
  tn_emu_free(s);
}

/* --- observation ----------------------------------------------------------- */

static void test_sampler(void **state) {
  (void)state;
  const char *o = "ids=1,2;baud=1000000;initial=1000;tau_ms=0";
  tn_emu *a = sc_emu("dynamixel", o), *b = sc_emu("dynamixel", o);
  assert_int_equal(tn_emu_samples_set(a, 100), TN_EINVAL);
  assert_int_equal(tn_emu_samples_set(a, SC_MS(10)), 0);
  assert_int_equal(tn_emu_samples_set(b, SC_MS(10)), 0);
  for (int k = 0; k < 2; k++) {
    tn_emu *e = k ? b : a;
    at(e, SC_MS(5), dx(1, 0x03, "40 00 01"), dx(1, 0x55, "00"));
    at(e, SC_MS(26), dx(1, 0x03, "74 00 D0 07 00 00"), dx(1, 0x55, "00"));
  }
  /* a is looked at every millisecond, b once at the end: the samples are
   * the same, on the same grid. */
  for (tn_ns t = SC_MS(50); t <= SC_MS(400); t += SC_MS(1))
    (void)pos(a, 0, t);
  tn_emu_step(b, SC_MS(400));
  int n = tn_emu_samples_n(a);
  assert_int_equal(n, 41); /* 0, 10, ..., 400 ms */
  assert_int_equal(tn_emu_samples_n(b), n);
  tn_emu *ref = sc_emu("dynamixel", o);
  at(ref, SC_MS(5), dx(1, 0x03, "40 00 01"), dx(1, 0x55, "00"));
  at(ref, SC_MS(26), dx(1, 0x03, "74 00 D0 07 00 00"), dx(1, 0x55, "00"));
  for (int k = 0; k < n; k++) {
    tn_ns ta = 0, tb;
    double pa[2], pb[2];
    uint8_t ha[2], hb[2];
    assert_int_equal(tn_emu_sample_get(a, k, &ta, pa, ha), 0);
    assert_int_equal(tn_emu_sample_get(b, k, &tb, pb, hb), 0);
    assert_int_equal(ta, SC_MS(10) * k);
    assert_int_equal(tb, ta);
    assert_true(pa[0] == pb[0] && pa[1] == pb[1]);
    if (ta >= SC_MS(50)) /* ref has been driven to 46 ms already */
      assert_true(pa[0] == pos(ref, 0, ta));
    /* Torque went on when the packet at 5 ms was complete. */
    assert_int_equal(ha[0], ta >= SC_MS(10));
    assert_int_equal(ha[1], 0);
    assert_true(pa[1] == 1000);
  }
  /* The move: 5159 ticks/s from 26 ms, there by about 220 ms. */
  double p100[2]; /* one per channel */
  assert_int_equal(tn_emu_sample_get(a, 10, NULL, p100, NULL), 0);
  assert_true(fabs(p100[0] - (1000 + 5159.0 * (0.100 - 0.0262))) < 7);
  double last[2];
  assert_int_equal(tn_emu_sample_get(a, n - 1, NULL, last, NULL), 0);
  assert_true(last[0] == 2000);
  assert_int_equal(tn_emu_sample_get(a, n, NULL, last, NULL), TN_EINVAL);
  /* Stopped: no more samples; the ones taken stay. */
  assert_int_equal(tn_emu_samples_set(a, 0), 0);
  tn_emu_step(a, SC_MS(900));
  assert_int_equal(tn_emu_samples_n(a), n);
  tn_emu_channel_state st;
  assert_int_equal(tn_emu_channel_state_get(a, 0, SC_MS(900), &st), 0);
  assert_true(st.pos == 2000 && st.goal == 2000 && st.initial == 1000);
  assert_int_equal(st.holding, 1);
  assert_int_equal(st.moving, 0);
  assert_int_equal(st.stalled, 0);
  assert_int_equal(tn_emu_channel_state_get(a, 2, 0, &st), TN_EINVAL);
  assert_int_equal(tn_emu_channel_holding(a, -1, 0), -1);
  tn_emu_free(a);
  tn_emu_free(b);
  tn_emu_free(ref);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_maestro_power_on),
      cmocka_unit_test(test_ssc32_power_on),
      cmocka_unit_test(test_bus_power_on),
      cmocka_unit_test(test_maestro_home_and_errors),
      cmocka_unit_test(test_maestro_serial_timeout),
      cmocka_unit_test(test_maestro_brownout),
      cmocka_unit_test(test_pwm_boards_refuse_what_they_cannot_show),
      cmocka_unit_test(test_silent_device_still_acts),
      cmocka_unit_test(test_dynamixel_faults),
      cmocka_unit_test(test_feetech_and_lx16a_faults),
      cmocka_unit_test(test_pwm_stall_is_invisible),
      cmocka_unit_test(test_sampler),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
