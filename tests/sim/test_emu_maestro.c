/* Maestro emulator against /work/shared/protocols/maestro.md: the M vectors
 * in process (injected time) and over a pty with a documentation-written
 * client. CRC bytes the doc does not list are computed here with the doc's
 * CRC-7 formula. */
#include "simclient.h"

#include "sim/endpoint.h"

#include <math.h>

static uint8_t crc7(const uint8_t *d, size_t n) {
  unsigned crc = 0;
  for (size_t i = 0; i < n; i++) {
    crc ^= d[i];
    for (int k = 0; k < 8; k++) {
      if (crc & 1)
        crc ^= 0x91;
      crc >>= 1;
    }
  }
  return (uint8_t)(crc & 0x7F);
}

static void test_crc_check_values(void **state) {
  (void)state;
  /* The doc's check values, to be sure this test's CRC is the doc's. */
  assert_int_equal(crc7((const uint8_t *)"\x83\x01", 2), 0x17);
  assert_int_equal(crc7((const uint8_t *)"123456789", 9), 0x25);
}

static void test_vectors(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "channels=12");
  tn_ns t = 0;
  SC_EXPECT(e, &t, "84 02 70 2E", ""); /* M1 */
  SC_EXPECT(e, &t, "90 02", "70 17");
  SC_EXPECT(e, &t, "84 01 70 2E", "");
  SC_EXPECT(e, &t, "90 01", "70 17");       /* M12 */
  SC_EXPECT(e, &t, "AA 0C 04 00 70 2E", ""); /* M3 */
  SC_EXPECT(e, &t, "AA 0C 10 01", "70 17");  /* M13 */
  SC_EXPECT(e, &t, "90 00", "70 17");
  SC_EXPECT(e, &t, "9F 02 03 00 00 70 2E", ""); /* M5: ch3 off, ch4 6000 */
  SC_EXPECT(e, &t, "90 03", "00 00");
  SC_EXPECT(e, &t, "90 04", "70 17");
  SC_EXPECT(e, &t, "9F 03 00 20 1F 70 2E 40 3E", ""); /* M11 */
  SC_EXPECT(e, &t, "90 00", "A0 0F");                 /* 4000 */
  SC_EXPECT(e, &t, "90 01", "70 17");
  SC_EXPECT(e, &t, "90 02", "40 1F"); /* 8000 */
  SC_EXPECT(e, &t, "FF 00 7F", "");    /* M6: Mini-SSC neutral */
  SC_EXPECT(e, &t, "90 00", "70 17");
  SC_EXPECT(e, &t, "FF 00 FE", ""); /* 254: +127 * 15 qus = 7905 */
  SC_EXPECT(e, &t, "90 00", "E1 1E");
  SC_EXPECT(e, &t, "93", "00"); /* M15 */
  SC_EXPECT(e, &t, "A1", "00 00");
  /* Targets are clamped to the channel's min (factory 992 us). */
  SC_EXPECT(e, &t, "84 05 50 0F", ""); /* 2000 */
  SC_EXPECT(e, &t, "90 05", "80 0F");  /* 3968 */
  /* Another device number: consumed silently, no error. */
  SC_EXPECT(e, &t, "AA 0D 10 01", "");
  SC_EXPECT(e, &t, "A1", "00 00");
  /* M14: a stray data byte is a protocol error; Get Errors clears. */
  SC_EXPECT(e, &t, "05", "");
  SC_EXPECT(e, &t, "A1", "10 00");
  SC_EXPECT(e, &t, "A1", "00 00");
  /* A packet interrupted by a command byte: error, and the new command
   * still runs. */
  SC_EXPECT(e, &t, "84 01 A1", "10 00");
  SC_EXPECT(e, &t, "AE", "01"); /* no script: stopped */
  SC_EXPECT(e, &t, "A2", "");   /* M16 Go Home: every channel off */
  SC_EXPECT(e, &t, "90 01", "00 00");
  tn_emu_free(e);
}

static void test_crc_mode(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "crc=1");
  tn_ns t = 0;
  char req[64];
  SC_EXPECT(e, &t, "84 00 70 2E 2B", "");       /* M8 */
  SC_EXPECT(e, &t, "AA 0C 04 00 70 2E 22", ""); /* M9 */
  uint8_t q[2] = {0x90, 0x00};
  snprintf(req, sizeof req, "90 00 %02X", crc7(q, 2));
  SC_EXPECT(e, &t, req, "70 17"); /* replies carry no CRC */
  /* A bad CRC: the command is ignored, error bit 3 is set, and like every
   * error it sends the channels home: factory home is off. */
  SC_EXPECT(e, &t, "84 00 20 1F 00", "");
  snprintf(req, sizeof req, "90 00 %02X", crc7(q, 2));
  SC_EXPECT(e, &t, req, "00 00");
  uint8_t ge = 0xA1;
  snprintf(req, sizeof req, "A1 %02X", crc7(&ge, 1));
  SC_EXPECT(e, &t, req, "08 00");
  tn_emu_free(e);
}

static void test_speed_ramp(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "");
  tn_ns t = 0;
  SC_EXPECT(e, &t, "84 05 20 1F", "");  /* 4000 = 1000 us (from off: jump) */
  SC_EXPECT(e, &t, "87 05 0C 01", "");  /* M4: speed 140 = 3.5 us/ms */
  tn_ns t_move = t;
  SC_EXPECT(e, &t, "84 05 18 2A", "");  /* 5400 = 1350 us */
  /* "1000 -> 1350 us takes 100 ms" (maestro.md): half way at 50 ms. */
  uint8_t req[2] = {0x90, 0x05}, r[2];
  tn_emu_write(e, req, 2, t_move + SC_MS(50));
  assert_int_equal(tn_emu_read(e, r, 2, t_move + SC_MS(60)), 2);
  int pos = r[0] | r[1] << 8;
  assert_true(abs(pos - 4700) <= 10);
  tn_emu_write(e, req, 2, t_move + SC_MS(101));
  assert_int_equal(tn_emu_read(e, r, 2, t_move + SC_MS(110)), 2);
  assert_int_equal(r[0] | r[1] << 8, 5400);
  t = t_move + SC_MS(200);
  SC_EXPECT(e, &t, "89 05 04 00", ""); /* M10-style acceleration 4 */
  tn_emu_free(e);
}

static void test_physical_servo(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "initial_qus=6000");
  uint8_t b[8];
  size_t n = sc_hex("84 00 40 3E", b); /* 8000 at 5 ms */
  tn_emu_write(e, b, n, SC_MS(5));
  /* The servo sees the pulse at the next 20 ms frame, not before. */
  assert_true(tn_emu_channel_pos(e, 0, SC_MS(19)) == 6000);
  assert_true(tn_emu_channel_pos(e, 0, SC_MS(40)) > 6000);
  assert_true(fabs(tn_emu_channel_pos(e, 0, SC_MS(1000)) - 8000) < 0.5);
  tn_emu_free(e);
}

static void test_over_pty(void **state) {
  (void)state;
  tn_emu *e = sc_emu("maestro", "channels=6");
  tn_sim_endpoint *ep;
  assert_int_equal(tn_sim_endpoint_open_pty(&ep, e, NULL, NULL), 0);
  int fd = sc_open(tn_sim_endpoint_path(ep));
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "84 02 70 2E", "", 30);
  SC_PTY_EXPECT(fd, "90 02", "70 17", 0);
  SC_PTY_EXPECT(fd, "AA 0C 10 02", "70 17", 0);
  SC_PTY_EXPECT(fd, "05", "", 30);
  SC_PTY_EXPECT(fd, "A1", "10 00", 0);
  close(fd);
  tn_sim_endpoint_close(ep);
  tn_emu_free(e);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_crc_check_values),
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_crc_mode),
      cmocka_unit_test(test_speed_ramp),
      cmocka_unit_test(test_physical_servo),
      cmocka_unit_test(test_over_pty),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
