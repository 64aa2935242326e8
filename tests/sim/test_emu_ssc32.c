/* SSC-32 emulator against /work/shared/protocols/ssc32.md (S vectors), in
 * process and over a pty. Requests are given as ASCII and sent as bytes. */
#include "simclient.h"

#include "sim/endpoint.h"

#include <math.h>

/* ASCII -> hex for SC_EXPECT. */
static const char *asc(const char *s) {
  static char out[8][1024];
  static int k;
  char *o = out[k++ & 7];
  size_t n = 0;
  for (; *s && n + 4 < 1024; s++)
    n += (size_t)snprintf(o + n, 1024 - n, "%02X ", (unsigned char)*s);
  o[n ? n - 1 : 0] = '\0';
  return o;
}

static void test_vectors(void **state) {
  (void)state;
  tn_emu *e = sc_emu("ssc32", "baud=115200");
  tn_ns t = 0;
  SC_EXPECT(e, &t, asc("#5P1500S750\r"), ""); /* S1 */
  SC_EXPECT(e, &t, asc("QP5\r"), "96");       /* S8: 1500 us -> 150 */
  SC_EXPECT(e, &t, asc("#3P1600T1000\r"), ""); /* S2 */
  SC_EXPECT(e, &t, asc("QP3\r"), "A0");
  SC_EXPECT(e, &t, asc("#5 P1600 #10 P750 T2500\r"), ""); /* S3 */
  t += SC_MS(3000);
  SC_EXPECT(e, &t, asc("QP 5 QP 10\r"), "A0 4B");
  SC_EXPECT(e, &t, asc("Q\r"), "2E"); /* S7: done */
  SC_EXPECT(e, &t, asc("VER\r"), asc("SSC32-V2.50USB\r")); /* S11 */
  SC_EXPECT(e, &t, asc("#0P0\r"), ""); /* S10 */
  SC_EXPECT(e, &t, asc("QP0\r"), "00");
  /* Lower case, and ESC cancelling a line. */
  SC_EXPECT(e, &t, asc("#7p1200\r"), "");
  SC_EXPECT(e, &t, asc("qp7\r"), "78");
  SC_EXPECT(e, &t, asc("#7P2000\x1b\r"), "");
  SC_EXPECT(e, &t, asc("QP7\r"), "78");
  tn_emu_free(e);
}

static int qp(tn_emu *e, int ch, tn_ns t) {
  char line[16];
  snprintf(line, sizeof line, "QP%d\r", ch);
  tn_emu_write(e, (const uint8_t *)line, strlen(line), t);
  uint8_t b;
  if (tn_emu_read(e, &b, 1, t + SC_MS(10)) != 1)
    return -1;
  return b * 10;
}

static int query(tn_emu *e, tn_ns t) {
  tn_emu_write(e, (const uint8_t *)"Q\r", 2, t);
  uint8_t b;
  return tn_emu_read(e, &b, 1, t + SC_MS(10)) == 1 ? b : -1;
}

static void test_group_move(void **state) {
  (void)state;
  tn_emu *e = sc_emu("ssc32", "baud=115200");
  const char *a = "#0P1000 #1P2000\r";
  tn_emu_write(e, (const uint8_t *)a, strlen(a), 0);
  /* S5-style timed group, with a per-servo speed limit making it longer:
   * ch 0 1000 -> 1500 (T = 1 s), ch 1 2000 -> 1000 at S500 needs 2 s, so
   * the whole group takes 2 s and ch 0 moves at 250 us/s. */
  const char *g = "#0 P1500 #1 P1000 S500 T1000\r";
  tn_ns t0 = SC_MS(100);
  tn_emu_write(e, (const uint8_t *)g, strlen(g), t0);
  tn_ns t_exec = t0 + (tn_ns)strlen(g) * 10 * TN_NS_PER_S / 115200;
  assert_int_equal(qp(e, 0, t_exec + SC_MS(1000)), 1250);
  assert_int_equal(qp(e, 1, t_exec + SC_MS(1100)), 1450);
  assert_int_equal(query(e, t_exec + SC_MS(1500)), '+');
  assert_int_equal(query(e, t_exec + SC_MS(2100)), '.');
  assert_int_equal(qp(e, 0, t_exec + SC_MS(2200)), 1500);
  /* STOP freezes a servo mid-move. */
  const char *m = "#0P2000T1000\r";
  tn_ns t1 = SC_S(3);
  tn_emu_write(e, (const uint8_t *)m, strlen(m), t1);
  tn_emu_write(e, (const uint8_t *)"STOP0\r", 6, t1 + SC_MS(500));
  int here = qp(e, 0, t1 + SC_MS(600));
  assert_true(here > 1600 && here < 1900);
  assert_int_equal(qp(e, 0, t1 + SC_MS(1500)), here);
  /* The physical servo on pin 0 follows within its own speed. */
  assert_true(fabs(tn_emu_channel_pos(e, 0, t1 + SC_MS(2500)) - here) < 10);
  tn_emu_free(e);
}

static void test_over_pty(void **state) {
  (void)state;
  tn_emu *e = sc_emu("ssc32", "baud=115200");
  tn_sim_endpoint *ep;
  assert_int_equal(tn_sim_endpoint_open_pty(&ep, e, NULL, NULL), 0);
  int fd = sc_open(tn_sim_endpoint_path(ep));
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, asc("#5P1500S750\r"), "", 30);
  SC_PTY_EXPECT(fd, asc("QP5\r"), "96", 0);
  SC_PTY_EXPECT(fd, asc("Q\r"), "2E", 0);
  SC_PTY_EXPECT(fd, asc("VER\r"), asc("SSC32-V2.50USB\r"), 0);
  close(fd);
  tn_sim_endpoint_close(ep);
  tn_emu_free(e);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_group_move),
      cmocka_unit_test(test_over_pty),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
