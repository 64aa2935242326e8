/* `tendon hw` end to end: the real binary talks to devices played on the
 * other end of a pseudo-terminal (ping, move with a rig written by the
 * test): the presence check first (nothing answering: exit 1 naming port
 * and baud; --no-check skips it), the warning for a start position that
 * cannot be read, plus usage errors and `hw list`. The devices are
 * threads that a loaded machine may leave waiting longer than the drivers'
 * 3 ms reply margin (made for wires), so rigs and pings here give 40 ms. */
#include "hwtest.c"

#include "testutil.h"

#include "core/clock.h"
#include "sim/sim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct fake {
  uint16_t target[24];
  uint16_t errors;
} fake;

/* The Maestro's side, Compact protocol only: targets, speed (ignored),
 * Get Position, Get Errors. */
static size_t maestro_side(void *user, const uint8_t *rx, size_t n,
                           uint8_t *tx, size_t cap, size_t *tx_len) {
  fake *f = user;
  size_t len = rx[0] == 0x84 || rx[0] == 0x87 || rx[0] == 0x89 ? 4
               : rx[0] == 0x90                                 ? 2
                                                               : 1;
  if (n < len)
    return 0;
  if (rx[0] == 0x84)
    f->target[rx[1] % 24] = (uint16_t)(rx[2] | rx[3] << 7);
  if (rx[0] == 0x90 && cap >= 2) {
    tx[0] = (uint8_t)(f->target[rx[1] % 24] & 0xFF);
    tx[1] = (uint8_t)(f->target[rx[1] % 24] >> 8);
    *tx_len = 2;
  }
  if (rx[0] == 0xA1 && cap >= 2) {
    tx[0] = (uint8_t)(f->errors & 0xFF);
    tx[1] = (uint8_t)(f->errors >> 8);
    *tx_len = 2;
    f->errors = 0;
  }
  return len;
}

static void test_usage(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "--help", NULL), 0);
  assert_non_null(strstr(out, "tendon hw ping URI --driver NAME"));
  assert_non_null(strstr(out, "maestro"));
  assert_non_null(strstr(out, "ssc32"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "hw", NULL), 2);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "ping", NULL), 2);
  assert_non_null(strstr(err, "needs a URI and --driver"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "ping", "serial:/dev/x",
                                  "--driver", "nosuch", NULL),
                   2);
  assert_non_null(strstr(err, "unknown driver 'nosuch'"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "ping",
                                  "serial:/dev/tendon-no-such-port",
                                  "--driver", "maestro", NULL),
                   1);
  assert_non_null(strstr(
      err, "open /dev/tendon-no-such-port: No such file or directory"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "frobnicate", NULL), 2);
  free(out);
  free(err);
}

static void test_list(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "list", NULL), 0);
  assert_non_null(strstr(out, "serial ports:"));
  assert_non_null(strstr(out, "usb devices"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "hw", "list", "--json", NULL),
                   0);
  assert_non_null(strstr(out, "\"serial\": ["));
  assert_non_null(strstr(out, "\"usb\": ["));
  free(out);
  free(err);
}

static void test_ping_maestro(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  fake f = {.errors = 0x0010};
  f.target[0] = 6000;
  assert_int_equal(tn_hwtest_responder_start(p, maestro_side, &f), 0);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "hw", "ping", p->uri, "--driver",
                          "maestro", "--option", "timeout_ms=40", NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_string_equal(out, "Pololu Maestro, channel 0 at 6000, errors: serial "
                           "protocol error\n");
  free(out);
  free(err);
  /* Pololu protocol: --ids are device numbers on a daisy chain. This
   * responder speaks only Compact, so nobody answers: exit 1 after asking
   * device 10 and device 11 with Get Errors (AA 0A 21, AA 0B 21). */
  tn_hwtest_received_clear(p);
  rc = tn_test_tendon(&out, &err, "hw", "ping", p->uri, "--driver", "maestro",
                      "--option", "protocol=pololu", "--option",
                      "model=mini12", "--option", "timeout_ms=20", "--ids",
                      "10-11", NULL);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(err, "0 device(s) answered on IDs 10-11"));
  free(out);
  free(err);
  uint8_t got[64];
  size_t n = tn_hwtest_received(p, got, sizeof got);
  assert_int_equal(n, 6);
  assert_memory_equal(got, "\xAA\x0A\x21\xAA\x0B\x21", 6);
  tn_hwtest_pty_close(p);
}

static void test_move_joint(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  fake f = {0};
  assert_int_equal(tn_hwtest_responder_start(p, maestro_side, &f), 0);
  char *dir = tn_test_tmpdir();
  char path[512], yaml[2048];
  snprintf(path, sizeof path, "%s/cal.yaml", dir);
  snprintf(yaml, sizeof yaml,
           "name: cal\n"
           "rate_hz: 50\n"
           "joints:\n"
           "  - name: base\n"
           "    type: fixed\n"
           "  - name: elbow\n"
           "    parent: base\n"
           "    offset: [0, 0.1, 0]\n"
           "    axis: x\n"
           "    limits: { min: -45, max: 45, vel: 90, acc: 500 }\n"
           "retarget:\n"
           "  joints:\n"
           "    elbow: { bone: l_forearm, relative_to: l_upper_arm, "
           "component: \"euler:YXZ:1\" }\n"
           "devices:\n"
           "  - name: arm\n"
           "    driver: maestro\n"
           "    uri: %s\n"
           "    options: { timeout_ms: 40 }\n"
           "channels:\n"
           "  elbow: { device: arm, channel: 0, zero: 6000, units_per_deg: "
           "20, min: 4000, max: 8000 }\n",
           p->uri);
  assert_int_equal(tn_test_write_file(path, yaml, strlen(yaml)), 0);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                          "elbow", "--deg", "30", NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(out, "elbow -> 30 deg"));
  /* The channel is off (position 0): nobody knows where the shaft is, and
   * the Maestro sends the first pulse without a ramp. */
  assert_non_null(strstr(err, "elbow: the start position is unknown (the "
                              "channel is off); the servo will move at its "
                              "own speed to the first target"));
  free(out);
  free(err);
  /* Get Errors (the presence check), Get Position of channel 0, speed: 90
   * deg/s x 20 qus/deg = 1800 qus/s = 18 per 10 ms; then target 6000 + 30
   * x 20 = 6600 = 51 x 128 + 72 */
  uint8_t want[] = {0xA1, 0x90, 0x00, 0x87, 0x00, 0x12,
                    0x00, 0x84, 0x00, 0x48, 0x33};
  uint8_t got[64];
  assert_int_equal(tn_hwtest_wait_received(p, sizeof want, 2000),
                   sizeof want);
  tn_hwtest_received(p, got, sizeof got);
  assert_memory_equal(got, want, sizeof want);
  tn_hwtest_received_clear(p);
  /* outside the joint's limits: clamped to 45 deg = 6900, at 30 deg/s;
   * the Maestro now reports the pulse it puts out: a known start */
  rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                      "elbow", "--deg", "60", "--speed", "30", NULL);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(err, "outside the joint's limits"));
  assert_null(strstr(err, "start position is unknown"));
  free(out);
  free(err);
  uint8_t want2[] = {0xA1, 0x90, 0x00, 0x87, 0x00, 0x06,
                     0x00, 0x84, 0x00, 0x74, 0x35};
  assert_int_equal(tn_hwtest_wait_received(p, sizeof want2, 2000),
                   sizeof want2);
  tn_hwtest_received(p, got, sizeof got);
  assert_memory_equal(got, want2, sizeof want2);
  assert_int_equal(f.target[0], 6900);
  rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                      "wrist", "--deg", "0", NULL);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(err, "no joint 'wrist'"));
  free(out);
  free(err);
  tn_test_rmdir(dir);
  free(dir);
  tn_hwtest_pty_close(p);
}

/* An LX-16A on the other end of the pty: answers POS_READ (28) with pos,
 * swallows everything else (the host bytes are kept by hwtest). */
typedef struct lxfake {
  int pos;
  int silent; /* no answer to POS_READ */
  int mute;   /* no answer at all */
} lxfake;

static size_t lx_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                      size_t cap, size_t *tx_len) {
  lxfake *f = user;
  if (rx[0] != 0x55)
    return 1;
  if (n < 4)
    return 0;
  size_t len = (size_t)rx[3] + 3;
  if (n < len)
    return 0;
  /* POS_READ (28) with pos; ID_READ (14) and VIN_READ (27, 7.4 V) for
   * the presence check's ping. */
  int v = rx[4] == 28 ? f->pos : rx[4] == 27 ? 7400 : rx[2];
  int nv = rx[4] == 14 ? 1 : 2;
  if ((rx[4] == 14 || rx[4] == 27 || (rx[4] == 28 && !f->silent)) && !f->mute &&
      cap >= 8) {
    uint8_t r[8] = {0x55,
                    0x55,
                    rx[2],
                    (uint8_t)(3 + nv),
                    rx[4],
                    (uint8_t)(v & 0xFF),
                    (uint8_t)((v >> 8) & 0xFF),
                    0};
    unsigned sum = 0;
    for (int i = 2; i < 5 + nv; i++)
      sum += r[i];
    r[5 + nv] = (uint8_t)~sum;
    memcpy(tx, r, (size_t)(6 + nv));
    *tx_len = (size_t)(6 + nv);
  }
  return len;
}

/* The MOVE_TIME_WRITE frame (55 55 id 07 01 posL posH timeL timeH chk)
 * in what the host sent; its time in ms, -1 when there is none. */
static int lx_move_time(const uint8_t *b, size_t n, int id, int *pos) {
  for (size_t i = 0; i + 10 <= n; i++)
    if (b[i] == 0x55 && b[i + 1] == 0x55 && b[i + 2] == id &&
        b[i + 3] == 7 && b[i + 4] == 1) {
      unsigned sum = 0;
      for (size_t k = 2; k < 9; k++)
        sum += b[i + k];
      assert_int_equal(b[i + 9], (uint8_t)~sum);
      *pos = b[i + 5] | b[i + 6] << 8;
      return b[i + 7] | b[i + 8] << 8;
    }
  return -1;
}

/* LX-16A cannot limit speed but times its moves: hw move reads the
 * present position and sends distance / speed as the move time, the speed
 * capped at the joint's velocity limit (90 deg/s). 4 units per degree,
 * zero 500. */
static void test_move_lx16a_time(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  lxfake f = {.pos = 420}; /* (420 - 500) / 4 = -20 deg */
  assert_int_equal(tn_hwtest_responder_start(p, lx_side, &f), 0);
  char *dir = tn_test_tmpdir();
  char path[512], yaml[2048];
  snprintf(path, sizeof path, "%s/lx.yaml", dir);
  snprintf(yaml, sizeof yaml,
           "name: lx\n"
           "rate_hz: 40\n"
           "joints:\n"
           "  - name: base\n"
           "    type: fixed\n"
           "  - name: neck_pan\n"
           "    parent: base\n"
           "    offset: [0, 0.1, 0]\n"
           "    axis: y\n"
           "    limits: { min: -80, max: 80, vel: 90, acc: 500 }\n"
           "retarget:\n"
           "  joints:\n"
           "    neck_pan: { bone: head, relative_to: neck, "
           "component: \"euler:YXZ:0\" }\n"
           "devices:\n"
           "  - name: bus\n"
           "    driver: lx16a\n"
           "    uri: %s\n"
           "    options: { timeout_ms: 40 }\n"
           "channels:\n"
           "  neck_pan: { device: bus, channel: 2, zero: 500, units_per_deg: "
           "4, min: 0, max: 1000 }\n",
           p->uri);
  assert_int_equal(tn_test_write_file(path, yaml, strlen(yaml)), 0);
  struct {
    const char *deg, *speed;
    int silent, want_ms, want_pos;
  } cases[] = {
      /* 50 deg at 25 deg/s = 2000 ms, target 500 + 30 x 4 = 620 */
      {"30", "25", 0, 2000, 620},
      /* --speed 500 is above the joint's 90 deg/s: 50 / 90 s = 556 ms */
      {"30", "500", 0, 556, 620},
      /* -60 deg from -20: 40 deg at 20 deg/s = 2000 ms, 500 - 240 = 260 */
      {"-60", "20", 0, 2000, 260},
      /* no reply to POS_READ: timed from the farther limit, 80 + 30 = 110
       * deg at 55 deg/s = 2000 ms */
      {"30", "55", 1, 2000, 620},
  };
  for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
    f.silent = cases[c].silent;
    tn_hwtest_received_clear(p);
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                        "neck_pan", "--deg", cases[c].deg, "--speed",
                        cases[c].speed, NULL);
    if (rc)
      fprintf(stderr, "%s", err);
    assert_int_equal(rc, 0);
    assert_null(strstr(err, "cannot limit speed"));
    char want[64];
    snprintf(want, sizeof want, "(move time %d ms)", cases[c].want_ms);
    assert_non_null(strstr(out, want));
    free(out);
    free(err);
    /* The presence check's ID_READ and VIN_READ (6 + 6 bytes), the
     * POS_READ request (6), then the move (10) */
    assert_int_equal(tn_hwtest_wait_received(p, 28, 2000), 28);
    uint8_t got[256];
    size_t n = tn_hwtest_received(p, got, sizeof got);
    int pos = -1;
    assert_int_equal(lx_move_time(got, n, 2, &pos), cases[c].want_ms);
    assert_int_equal(pos, cases[c].want_pos);
  }
  tn_test_rmdir(dir);
  free(dir);
  tn_hwtest_pty_close(p);
}

/* `hw ping --ids 1-2` against the simulator's emulator of a bus driver,
 * started in process: each servo's line carries the present position the
 * emulator holds (its `initial`, no move was commanded). */
static void ping_bus(const char *driver, const char *initial,
                     const char *model) {
  tn_hw_option opts[] = {{"ids", "1-2"}, {"initial", initial}};
  tn_hw_device_config cfg = {.name = "bus", .driver = driver, .uri = "sim",
                             .options = opts, .n_options = 2};
  tn_sim_options so = {.seed = 1};
  tn_sim *sim = NULL;
  assert_int_equal(tn_sim_new(&sim, &cfg, 1, &so, NULL), 0);
  assert_int_equal(tn_sim_start(sim, NULL), 0);
  const char *uri = tn_sim_uri(sim, 0);
  assert_non_null(uri);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "hw", "ping", uri, "--driver", driver,
                          "--ids", "1-2", "--option", "timeout_ms=40", NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  tn_emu *e = tn_sim_emu(sim, 0);
  assert_int_equal(tn_emu_n_channels(e), 2);
  for (int i = 0; i < 2; i++) {
    double held = tn_emu_channel_pos(e, i, tn_clock_now());
    assert_true(fabs(held - atof(initial)) < 0.5);
    char want[128];
    snprintf(want, sizeof want, "id %d: %s", tn_emu_channel_id(e, i), model);
    char *line = strstr(out, want);
    assert_non_null(line);
    char pos[64];
    snprintf(pos, sizeof pos, ", position %.0f", held);
    char *nl = strchr(line, '\n');
    assert_non_null(nl);
    char *p = strstr(line, pos);
    assert_non_null(p);
    assert_true(p < nl);
  }
  assert_non_null(strstr(err, "2 device(s) answered on IDs 1-2"));
  free(out);
  free(err);
  /* Without --ids a bus driver cannot ping: the message names the URI and
   * nothing glued onto it. */
  rc = tn_test_tendon(&out, &err, "hw", "ping", uri, "--driver", driver,
                      NULL);
  assert_int_equal(rc, 1);
  char want[512];
  snprintf(want, sizeof want, "tendon: ping %s: %s", uri, driver);
  assert_non_null(strstr(err, want));
  free(out);
  free(err);
  tn_sim_stop(sim);
  tn_sim_free(sim);
}

static void test_ping_dynamixel(void **state) {
  (void)state;
  ping_bus("dynamixel", "1234", "XM430-W210");
}

static void test_ping_feetech(void **state) {
  (void)state;
  ping_bus("feetech", "3000", "");
}

static void test_ping_lx16a(void **state) {
  (void)state;
  ping_bus("lx16a", "700", "");
}

/* ---- the presence check ---------------------------------------------- */

/* A device that never answers (unpowered, wrong port, wrong baud). */
static size_t mute_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                        size_t cap, size_t *tx_len) {
  (void)user, (void)rx, (void)tx, (void)cap, (void)tx_len;
  return n;
}

/* An SSC-32: VER and group moves (kept for the test to look at). */
static size_t ssc32_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                         size_t cap, size_t *tx_len) {
  (void)user;
  const uint8_t *cr = memchr(rx, '\r', n);
  if (!cr)
    return 0;
  size_t len = (size_t)(cr - rx) + 1;
  if (len == 4 && !memcmp(rx, "VER\r", 4) && cap >= 15) {
    memcpy(tx, "SSC32-V2.50USB\r", 15);
    *tx_len = 15;
  }
  return len;
}

/* A one-joint rig on driver at uri (channel line as the rig writes it);
 * the path is written into path. */
static void one_joint_rig(const char *dir, const char *driver, const char *uri,
                          const char *channel, char *path, size_t n) {
  char yaml[2048];
  snprintf(path, n, "%s/%s.yaml", dir, driver);
  snprintf(yaml, sizeof yaml,
           "name: one\n"
           "rate_hz: 50\n"
           "joints:\n"
           "  - name: base\n"
           "    type: fixed\n"
           "  - name: elbow\n"
           "    parent: base\n"
           "    offset: [0, 0.1, 0]\n"
           "    axis: x\n"
           "    limits: { min: -45, max: 45, vel: 90, acc: 500 }\n"
           "retarget:\n"
           "  joints:\n"
           "    elbow: { bone: l_forearm, relative_to: l_upper_arm, "
           "component: \"euler:YXZ:1\" }\n"
           "devices:\n"
           "  - name: arm\n"
           "    driver: %s\n"
           "    uri: %s\n"
           "    options: { timeout_ms: 40 }\n"
           "channels:\n"
           "  elbow: { device: arm, %s }\n",
           driver, uri, channel);
  assert_int_equal(tn_test_write_file(path, yaml, strlen(yaml)), 0);
}

/* Nothing answers: ping fails (exit 1) with the check's message, which
 * names the port and the baud; --no-check asks anyway and fails with the
 * plain timeout. */
static void test_ping_nothing_answers(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  assert_int_equal(tn_hwtest_responder_start(p, mute_side, NULL), 0);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "hw", "ping", p->uri, "--driver",
                          "maestro", NULL);
  assert_int_equal(rc, 1);
  char want[512];
  snprintf(want, sizeof want,
           "the maestro did not answer on %s at 115200 "
           "baud",
           p->uri);
  if (!strstr(err, want))
    fail_msg("'%s' lacks '%s'", err, want);
  assert_non_null(strstr(err, "(wrong port or baud, no power, or no return "
                              "line?)"));
  assert_string_equal(out, "");
  free(out);
  free(err);
  rc = tn_test_tendon(&out, &err, "hw", "ping", p->uri, "--driver", "maestro",
                      "--no-check", NULL);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(err, "no reply within"));
  free(out);
  free(err);
  /* A bus scan that finds nobody says where it looked. */
  rc = tn_test_tendon(&out, &err, "hw", "ping", p->uri, "--driver", "lx16a",
                      "--ids", "1-2", NULL);
  assert_int_equal(rc, 1);
  snprintf(want, sizeof want,
           "nothing answered on %s at 115200 baud (wrong "
           "port or baud",
           p->uri);
  assert_non_null(strstr(err, want));
  free(out);
  free(err);
  tn_hwtest_pty_close(p);
}

/* hw move on a device that does not answer: exit 1 before any target goes
 * out, with the device, the port and the baud named. --no-check (write-only
 * wiring) sends the move, and says the start position is unknown. */
static void test_move_checks_presence(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  assert_int_equal(tn_hwtest_responder_start(p, mute_side, NULL), 0);
  char *dir = tn_test_tmpdir();
  char path[512];
  one_joint_rig(dir, "maestro", p->uri,
                "channel: 0, zero: 6000, units_per_deg: 20, min: 4000, max: "
                "8000",
                path, sizeof path);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                          "elbow", "--deg", "30", NULL);
  assert_int_equal(rc, 1);
  char want[512];
  snprintf(want, sizeof want,
           "arm: the maestro did not answer on %s at "
           "115200 baud",
           p->uri);
  if (!strstr(err, want))
    fail_msg("'%s' lacks '%s'", err, want);
  assert_null(strstr(out, "elbow ->"));
  free(out);
  free(err);
  /* Only the check's Get Errors went out (asked three times before the
   * board is called missing): no speed, no target. */
  uint8_t got[64];
  assert_int_equal(tn_hwtest_wait_received(p, 3, 2000), 3);
  assert_int_equal(tn_hwtest_received(p, got, sizeof got), 3);
  for (int i = 0; i < 3; i++)
    assert_int_equal(got[i], 0xA1);
  tn_hwtest_received_clear(p);
  rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                      "elbow", "--deg", "30", "--no-check", NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(err, "elbow: the start position is unknown"));
  assert_non_null(strstr(err, "the servo will move at its own speed to the "
                              "first target"));
  assert_non_null(strstr(out, "elbow -> 30 deg"));
  free(out);
  free(err);
  /* Get Position (no answer), Set Speed, Set Target 6600 */
  const uint8_t want2[] = {0x90, 0x00, 0x87, 0x00, 0x12,
                           0x00, 0x84, 0x00, 0x48, 0x33};
  assert_int_equal(tn_hwtest_wait_received(p, sizeof want2, 2000),
                   sizeof want2);
  tn_hwtest_received(p, got, sizeof got);
  assert_memory_equal(got, want2, sizeof want2);
  tn_test_rmdir(dir);
  free(dir);
  tn_hwtest_pty_close(p);
}

/* An SSC-32 answers VER (present) but cannot read positions: the move
 * goes out, with the warning. An LX-16A bus without the servo: exit 1
 * naming the missing id. */
static void test_move_ssc32_and_missing_servo(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  assert_int_equal(tn_hwtest_responder_start(p, ssc32_side, NULL), 0);
  char *dir = tn_test_tmpdir();
  char path[512];
  one_joint_rig(dir, "ssc32", p->uri,
                "channel: 3, zero: 1500, units_per_deg: 10, min: 900, max: "
                "2100",
                path, sizeof path);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                          "elbow", "--deg", "20", NULL);
  if (rc)
    fprintf(stderr, "%s", err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(err, "elbow: the start position is unknown (the "
                              "device cannot read positions); the servo will "
                              "move at its own speed"));
  free(out);
  free(err);
  /* VER, then the move: 1700 us at 90 deg/s x 10 us/deg = 900 us/s */
  const char *want = "VER\r#3P1700S900\r";
  uint8_t got[64];
  assert_int_equal(tn_hwtest_wait_received(p, strlen(want), 2000),
                   strlen(want));
  tn_hwtest_received(p, got, sizeof got);
  assert_memory_equal(got, want, strlen(want));
  tn_hwtest_pty_close(p);
  p = tn_hwtest_pty_open(115200);
  lxfake f = {.pos = 500, .mute = 1};
  assert_int_equal(tn_hwtest_responder_start(p, lx_side, &f), 0);
  one_joint_rig(dir, "lx16a", p->uri,
                "channel: 2, zero: 500, units_per_deg: 4, min: 0, max: 1000",
                path, sizeof path);
  rc = tn_test_tendon(&out, &err, "hw", "move", "--rig", path, "--joint",
                      "elbow", "--deg", "20", NULL);
  assert_int_equal(rc, 1);
  char w2[512];
  snprintf(w2, sizeof w2,
           "arm: id 2 did not answer a ping on %s at 115200 "
           "baud",
           p->uri);
  if (!strstr(err, w2))
    fail_msg("'%s' lacks '%s'", err, w2);
  free(out);
  free(err);
  tn_test_rmdir(dir);
  free(dir);
  tn_hwtest_pty_close(p);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_usage),
      cmocka_unit_test(test_list),
      cmocka_unit_test(test_ping_maestro),
      cmocka_unit_test(test_move_joint),
      cmocka_unit_test(test_move_lx16a_time),
      cmocka_unit_test(test_ping_dynamixel),
      cmocka_unit_test(test_ping_feetech),
      cmocka_unit_test(test_ping_lx16a),
      cmocka_unit_test(test_ping_nothing_answers),
      cmocka_unit_test(test_move_checks_presence),
      cmocka_unit_test(test_move_ssc32_and_missing_servo),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
