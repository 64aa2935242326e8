/* The simulator front (sim.h) and the recording (record.h): devices served
 * over ptys, URIs, traces per link, CSV in raw units and degrees. */
#include "simclient.h"

#include "core/alloc.h"
#include "core/err.h"
#include "sim/endpoint.h"
#include "sim/record.h"
#include "sim/sim.h"

static void test_record_csv(void **state) {
  (void)state;
  const char *names[] = {"arm.0", "arm.1"};
  tn_sim_calib cal[2] = {{0, 0}, {6000, -40}}; /* raw, then degrees */
  tn_sim_record *r;
  assert_int_equal(tn_sim_record_new(&r, 2, names, cal), 0);
  double a[2] = {6000, 6000}, b[2] = {6100.5, 6400};
  assert_int_equal(tn_sim_record_add(r, 0, a), 0);
  assert_int_equal(tn_sim_record_add(r, 0.01, b), 0);
  assert_int_equal(tn_sim_record_n_rows(r), 2);
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  assert_int_equal(tn_sim_record_write_csv(r, f), 0);
  fclose(f);
  assert_string_equal(buf, "time,arm.0,arm.1\n"
                           "0.000000,6000.00,0.000\n"
                           "0.010000,6100.50,-10.000\n");
  free(buf);
  tn_sim_record_free(r);
}

static void test_sim_over_ptys(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  tn_hw_option bus_opt[] = {
      {"ids", "1-2"}, {"baud", "1000000"}, {"initial", "2048"}};
  tn_hw_option arm_opt[] = {{"channels", "6"}};
  tn_hw_device_config devs[] = {
      {.name = "bus", .driver = "dynamixel", .uri = "sim",
       .options = bus_opt, .n_options = 3},
      {.name = "arms", .driver = "maestro", .uri = "sim",
       .options = arm_opt, .n_options = 1},
  };
  const char *faults[] = {"bus:latency:1ms"};
  tn_sim_options o = {.seed = 1, .faults = faults, .n_faults = 1,
                      .record_hz = 100, .trace_dir = dir};
  tn_sim *s;
  assert_int_equal(tn_sim_new(&s, devs, 2, &o, NULL), 0);
  assert_int_equal(tn_sim_n_devices(s), 2);
  assert_null(tn_sim_uri(s, 0));
  assert_int_equal(tn_sim_set_calib(s, "arms.0", (tn_sim_calib){6000, 40}),
                   0);
  assert_int_equal(tn_sim_set_calib(s, "arms.9", (tn_sim_calib){6000, 40}),
                   TN_ENOENT);
  assert_int_equal(tn_sim_start(s, NULL), 0);
  const char *uri = tn_sim_uri(s, 0);
  assert_non_null(uri);
  assert_true(strncmp(uri, "serial:/dev/pts/", 16) == 0);
  assert_non_null(strstr(uri, "?baud=1000000"));
  char path[128];
  snprintf(path, sizeof path, "%.*s", (int)(strchr(uri, '?') - uri - 7),
           uri + 7);
  int fd = sc_open(path);
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 01 03 00 01 19 4E",
                "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", 0);
  close(fd);
  uri = tn_sim_uri(s, 1);
  snprintf(path, sizeof path, "%.*s", (int)(strchr(uri, '?') - uri - 7),
           uri + 7);
  fd = sc_open(path);
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "84 00 40 3E", "", 30); /* arms.0 to 8000 = +50 deg */
  SC_PTY_EXPECT(fd, "90 00", "40 1F", 0);
  /* Wait (with a deadline) until the recorded shaft has got there. */
  tn_ns deadline = sc_now() + SC_S(5);
  while (sc_now() < deadline &&
         tn_emu_channel_pos(tn_sim_emu(s, 1), 0, sc_now()) < 7999) {
    struct pollfd none;
    poll(&none, 0, 10);
  }
  close(fd);
  tn_ns end = sc_now() + SC_MS(50);
  while (sc_now() < end) {
    struct pollfd none;
    poll(&none, 0, 10);
  }
  tn_sim_stop(s);
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  assert_int_equal(tn_sim_write_csv(s, f), 0);
  fclose(f);
  assert_true(strncmp(buf, "time,bus.1,bus.2,arms.0,arms.1,", 31) == 0);
  /* The last row has arms.0 at 50 degrees, and the bus at 2048 ticks. */
  char *last = buf + len - 2;
  while (last > buf && *last != '\n')
    last--;
  double tt, b1, b2, a0;
  assert_int_equal(sscanf(last + 1, "%lf,%lf,%lf,%lf", &tt, &b1, &b2, &a0), 4);
  assert_true(b1 == 2048 && b2 == 2048);
  assert_true(a0 > 49.9 && a0 < 50.1);
  free(buf);
  /* The trace of the bus: the ping, and its reply 1 ms late. */
  char tp[4096];
  snprintf(tp, sizeof tp, "%s/bus.trace", dir);
  char *tr = tn_test_read_file(tp, NULL);
  assert_non_null(tr);
  assert_non_null(strstr(tr, " > FF FF FD 00 01 03 00 01 19 4E\n"));
  assert_non_null(strstr(tr, " < FF FF FD 00 01 07 00 55 00 06 04 26 65 5D\n"));
  free(tr);
  tn_sim_free(s);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_socketpair_endpoint(void **state) {
  (void)state;
  /* The in-process pair: a socketpair(AF_UNIX, SOCK_STREAM) served by the
   * same thread as a pty, wire-time model included. */
  tn_emu *e = sc_emu("lx16a", "initial=500");
  tn_sim_endpoint *ep;
  int fd = -1;
  assert_int_equal(tn_sim_endpoint_open_pair(&ep, e, NULL, &fd), 0);
  assert_true(fd >= 0);
  assert_null(tn_sim_endpoint_path(ep));
  SC_PTY_EXPECT(fd, "55 55 01 03 1C DF", "55 55 01 05 1C F4 01 E8", 0);
  SC_PTY_EXPECT(fd, "55 55 01 07 01 F4 01 E8 03 16", "", 30);
  close(fd);
  tn_sim_endpoint_close(ep);
  tn_emu_free(e);
}

static void test_alloc_failures(void **state) {
  (void)state;
  /* Fail the k-th allocation for every k: each failure is a clean
   * TN_ENOMEM (ASan sees no leak), and some k finally succeeds. */
  tn_hw_option o[] = {{"ids", "1-3"}};
  tn_hw_device_config devs[] = {
      {.name = "bus", .driver = "dynamixel", .options = o, .n_options = 1},
      {.name = "pwm", .driver = "ssc32"}};
  const char *faults[] = {"bus:drop:0.1", "stall:1@1s"};
  tn_sim_options so = {.faults = faults, .n_faults = 2, .record_hz = 50};
  int ok = 0;
  for (long k = 0; k < 500 && !ok; k++) {
    tn_alloc_fail_after(k);
    tn_sim *s = NULL;
    int rc = tn_sim_new(&s, devs, 2, &so, NULL);
    tn_alloc_fail_after(-1);
    if (rc == 0) {
      ok = 1;
      tn_sim_free(s);
    } else {
      assert_int_equal(rc, TN_ENOMEM);
      assert_null(s);
    }
  }
  assert_true(ok);
}

static void test_sim_errors(void **state) {
  (void)state;
  tn_hw_device_config dev = {.name = "bus", .driver = "dynamixel"};
  tn_hw_device_config two[2] = {dev, dev};
  tn_sim *s;
  int where = -1;
  assert_int_equal(tn_sim_new(&s, two, 2, NULL, &where), TN_EINVAL);
  assert_int_equal(where, 1); /* duplicate name */
  tn_hw_device_config odrive = {.name = "x", .driver = "odrive"};
  assert_int_equal(tn_sim_new(&s, &odrive, 1, NULL, NULL), TN_ENOTSUP);
  const char *bad[] = {"drop:2"};
  tn_sim_options o = {.faults = bad, .n_faults = 1};
  assert_int_equal(tn_sim_new(&s, &dev, 1, &o, &where), TN_EPARSE);
  assert_int_equal(where, 0);
  const char *nodev[] = {"arms:drop:0.1"};
  o.faults = nodev;
  assert_int_equal(tn_sim_new(&s, &dev, 1, &o, NULL), TN_EINVAL);
  tn_hw_option badopt[] = {{"ids", "5-2"}};
  tn_hw_device_config d2 = {.name = "bus", .driver = "dynamixel",
                            .options = badopt, .n_options = 1};
  assert_int_equal(tn_sim_new(&s, &d2, 1, NULL, NULL), TN_EINVAL);
  /* The message names what was refused; a fault without a device goes to
   * those that can show it. */
  char msg[256] = "";
  tn_hw_device_config rig[] = {{.name = "head", .driver = "maestro"},
                               {.name = "bus", .driver = "dynamixel"}};
  tn_sim_options m = {.err_msg = msg, .err_msg_size = sizeof msg};
  m.faults = bad, m.n_faults = 1;
  assert_int_equal(tn_sim_new(&s, rig, 2, &m, &where), TN_EPARSE);
  assert_non_null(strstr(msg, "fault 'drop:2': expected"));
  m.faults = nodev;
  assert_int_equal(tn_sim_new(&s, rig, 2, &m, &where), TN_EINVAL);
  assert_string_equal(msg, "fault 'arms:drop:0.1': no device named 'arms' "
                           "(devices: head, bus)");
  const char *heat[] = {"head:overheat:2@1s"};
  m.faults = heat;
  assert_int_equal(tn_sim_new(&s, rig, 2, &m, &where), TN_ENOTSUP);
  assert_int_equal(where, 0);
  assert_non_null(strstr(msg, "fault 'head:overheat:2@1s': device 'head' "
                              "(maestro) cannot show overheat: a PWM board"));
  const char *any[] = {"overheat:*@1s", "stall:*@2s"};
  m.faults = any, m.n_faults = 2;
  assert_int_equal(tn_sim_new(&s, rig, 2, &m, &where), 0);
  tn_sim_free(s);
  assert_int_equal(tn_sim_new(&s, rig, 1, &m, &where), TN_ENOTSUP);
  assert_non_null(strstr(msg, "no device can show overheat"));
  m.faults = NULL, m.n_faults = 0;
  assert_int_equal(tn_sim_new(&s, &odrive, 1, &m, &where), TN_ENOTSUP);
  assert_string_equal(msg, "device 'x': no emulator for driver 'odrive'");
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_record_csv),
      cmocka_unit_test(test_sim_over_ptys),
      cmocka_unit_test(test_socketpair_endpoint),
      cmocka_unit_test(test_alloc_failures),
      cmocka_unit_test(test_sim_errors),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
