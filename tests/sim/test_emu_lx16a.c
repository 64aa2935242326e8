/* LX-16A emulator against /work/shared/protocols/lx16a.md (L vectors), in
 * process and over a pty. Replies the doc does not list are built here with
 * the doc's rule: 55 55 ID LEN CMD params ~(ID + LEN + CMD + sum P). */
#include "simclient.h"

#include "sim/endpoint.h"
#include "sim/fault.h"

#include <math.h>

static const char *lx(int id, int cmd, const char *params_hex) {
  return sc_sum_frame(0x55, 3, id, cmd, params_hex);
}

static void test_vectors(void **state) {
  (void)state;
  tn_emu *e = sc_emu("lx16a", "ids=1,2;initial=500");
  tn_ns t = 0;
  SC_EXPECT(e, &t, "55 55 01 03 1C DF", "55 55 01 05 1C F4 01 E8"); /* L3/L4 */
  SC_EXPECT(e, &t, "55 55 01 07 01 00 00 00 00 F6", ""); /* L2 */
  t += SC_MS(1000);
  SC_EXPECT(e, &t, "55 55 01 03 1C DF", lx(1, 28, "00 00"));
  SC_EXPECT(e, &t, "55 55 01 07 01 F4 01 E8 03 16", ""); /* L1 */
  tn_ns t_move = t - SC_MS(50) + 10 * 10 * TN_NS_PER_S / 115200;
  /* Linear over 1000 ms: half way (250) at 500 ms. */
  assert_true(fabs(tn_emu_channel_pos(e, 0, t_move + SC_MS(500)) - 250) < 8);
  t = t_move + SC_MS(1100);
  SC_EXPECT(e, &t, "55 55 01 03 1C DF", "55 55 01 05 1C F4 01 E8");
  SC_EXPECT(e, &t, lx(1, 2, ""), lx(1, 2, "F4 01 E8 03")); /* MOVE_TIME_READ */
  /* L6: ID_READ broadcast, here with two servos: both answer. */
  char both[128];
  snprintf(both, sizeof both, "%s %s", lx(1, 14, "01"), lx(2, 14, "02"));
  SC_EXPECT(e, &t, "55 55 FE 03 0E F0", both);
  /* L7 load / unload, read back. */
  SC_EXPECT(e, &t, "55 55 01 04 1F 01 DA", "");
  SC_EXPECT(e, &t, lx(1, 32, ""), lx(1, 32, "01"));
  SC_EXPECT(e, &t, "55 55 01 04 1F 00 DB", "");
  SC_EXPECT(e, &t, lx(1, 32, ""), lx(1, 32, "00"));
  /* L8 pre-load ID 2 to 300 in 500 ms, L9 MOVE_START broadcast. */
  SC_EXPECT(e, &t, "55 55 02 07 07 2C 01 F4 01 CD", "");
  SC_EXPECT(e, &t, lx(2, 28, ""), lx(2, 28, "F4 01")); /* not started */
  SC_EXPECT(e, &t, "55 55 FE 03 0B F3", "");
  t += SC_MS(600);
  SC_EXPECT(e, &t, lx(2, 28, ""), lx(2, 28, "2C 01"));
  /* L10 VIN / TEMP / LED_ERROR reads. */
  SC_EXPECT(e, &t, "55 55 01 03 1B E0", lx(1, 27, "E8 1C")); /* 7400 mV */
  SC_EXPECT(e, &t, "55 55 01 03 1A E1", lx(1, 26, "1E"));    /* 30 C */
  SC_EXPECT(e, &t, "55 55 01 03 24 D7", lx(1, 36, "07"));
  SC_EXPECT(e, &t, "55 55 01 07 1D 01 00 0C FE CF", ""); /* L11 */
  SC_EXPECT(e, &t, lx(1, 30, ""), lx(1, 30, "01 00 0C FE"));
  SC_EXPECT(e, &t, "55 55 01 03 1C DE", ""); /* bad checksum: dropped */
  tn_emu_free(e);
}

static void test_negative_and_overheat(void **state) {
  (void)state;
  tn_emu *e = sc_emu("lx16a", "initial=-10");
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse("overheat:1@1s", &f), 0);
  tn_emu_add_fault(e, &f);
  tn_ns t = 0;
  SC_EXPECT(e, &t, "55 55 01 03 1C DF", "55 55 01 05 1C F6 FF E8"); /* L5 */
  t = SC_MS(1500);
  SC_EXPECT(e, &t, "55 55 01 03 1A E1", lx(1, 26, "56")); /* 86 > 85 C */
  tn_emu_free(e);
}

static void test_over_pty(void **state) {
  (void)state;
  tn_emu *e = sc_emu("lx16a", "initial=500");
  tn_sim_endpoint *ep;
  assert_int_equal(tn_sim_endpoint_open_pty(&ep, e, NULL, NULL), 0);
  int fd = sc_open(tn_sim_endpoint_path(ep));
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "55 55 01 03 1C DF", "55 55 01 05 1C F4 01 E8", 0);
  SC_PTY_EXPECT(fd, "55 55 FE 03 0E F0", lx(1, 14, "01"), 0);
  SC_PTY_EXPECT(fd, "55 55 01 07 01 F4 01 E8 03 16", "", 30);
  close(fd);
  tn_sim_endpoint_close(ep);
  tn_emu_free(e);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_negative_and_overheat),
      cmocka_unit_test(test_over_pty),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
