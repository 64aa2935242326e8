/* Feetech SCS/STS emulator against /work/shared/protocols/feetech_scs.md (F
 * vectors), in process and over a pty. Frames the doc does not list are
 * built here with the doc's checksum ~(ID + LEN + INST + sum P). */
#include "simclient.h"

#include "sim/endpoint.h"
#include "sim/fault.h"

#define OK1 "FF FF 01 02 00 FC"

/* FF FF id len code params chk as hex. */
static const char *ff(int id, int code, const char *params_hex) {
  return sc_sum_frame(0xFF, 2, id, code, params_hex);
}

static void test_vectors(void **state) {
  (void)state;
  tn_emu *e = sc_emu("feetech", "ids=1-4;initial=1304");
  tn_ns t = 0;
  SC_EXPECT(e, &t, "FF FF 01 02 01 FB", OK1);                      /* F1 */
  SC_EXPECT(e, &t, "FF FF 01 04 02 38 02 BE", "FF FF 01 04 00 18 05 DD"); /* F2/F3 */
  /* F4: position 2048, time 0, speed 1000 steps/s: 744 steps in 0.744 s. */
  SC_EXPECT(e, &t, "FF FF 01 09 03 2A 00 08 00 00 E8 03 D5", OK1);
  t += SC_MS(1000);
  SC_EXPECT(e, &t, "FF FF 01 04 02 38 02 BE", ff(1, 0, "00 08"));
  SC_EXPECT(e, &t, "FF FF FE 02 05 FA", ""); /* F5 */
  SC_EXPECT(e, &t, "FF FF 01 02 0A F2", OK1); /* F6 */
  /* F7 sync write to IDs 1-4: no replies; ID 3's goal reads back. */
  SC_EXPECT(e, &t,
            "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 "
            "03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58",
            "");
  SC_EXPECT(e, &t, ff(3, 2, "2A 02"), ff(3, 0, "00 08"));
  SC_EXPECT(e, &t, "FF FF 01 04 03 28 01 CE", OK1); /* F8 */
  SC_EXPECT(e, &t, "FF FF 01 04 03 28 00 CF", OK1); /* F9 */
  SC_EXPECT(e, &t, "FF FF 01 0A 03 29 32 00 08 00 00 60 09 25", OK1); /* F10 */
  t += SC_MS(1000);
  /* F11: sync read of present position from 1, 2, 3, in that order. */
  SC_EXPECT(e, &t, "FF FF FE 07 82 38 02 01 02 03 38",
            "FF FF 01 04 00 00 08 F2 FF FF 02 04 00 00 08 F1 "
            "FF FF 03 04 00 00 08 F0");
  SC_EXPECT(e, &t, "FF FF 01 04 02 41 01 B6", ff(1, 0, "00")); /* F12 */
  /* A bad checksum is dropped silently. */
  SC_EXPECT(e, &t, "FF FF 01 02 01 FA", "");
  /* Response level 0: writes go unanswered, reads still answer. */
  SC_EXPECT(e, &t, ff(2, 3, "08 00"), ""); /* already level 0 */
  SC_EXPECT(e, &t, ff(2, 3, "28 01"), "");
  SC_EXPECT(e, &t, ff(2, 2, "28 01"), ff(2, 0, "01"));
  tn_emu_free(e);
}

static void test_faults(void **state) {
  (void)state;
  tn_emu *e = sc_emu("feetech", "ids=1,2");
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse("overload:2@1s", &f), 0);
  tn_emu_add_fault(e, &f);
  assert_int_equal(tn_sim_fault_parse("overheat:1@1s", &f), 0);
  tn_emu_add_fault(e, &f);
  tn_ns t = SC_MS(1500);
  /* Status register bit 5 (overload) on ID 2, bit 2 (temperature) on ID 1,
   * and every reply's status byte carries it. */
  SC_EXPECT(e, &t, ff(2, 2, "41 01"), ff(2, 0x20, "20"));
  SC_EXPECT(e, &t, ff(1, 1, ""), ff(1, 0x04, ""));
  /* Present temperature (63) is above the limit (13, default 70). */
  SC_EXPECT(e, &t, ff(1, 2, "3F 01"), ff(1, 0x04, "47"));
  tn_emu_free(e);
}

static void test_scs_big_endian(void **state) {
  (void)state;
  tn_emu *e = sc_emu("feetech", "family=scs");
  tn_ns t = 0;
  /* F13: position 512 big-endian, time 0, speed 1000. */
  SC_EXPECT(e, &t, "FF FF 01 09 03 2A 02 00 00 00 03 E8 DB", OK1);
  SC_EXPECT(e, &t, ff(1, 2, "2A 02"), ff(1, 0, "02 00"));
  SC_EXPECT(e, &t, ff(1, 2, "02 01"), ff(1, 0, "01")); /* END = 1 */
  tn_emu_free(e);
}

static void test_over_pty(void **state) {
  (void)state;
  tn_emu *e = sc_emu("feetech", "ids=1;initial=1304");
  tn_sim_endpoint *ep;
  assert_int_equal(tn_sim_endpoint_open_pty(&ep, e, NULL, NULL), 0);
  int fd = sc_open(tn_sim_endpoint_path(ep));
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "FF FF 01 02 01 FB", OK1, 0);
  SC_PTY_EXPECT(fd, "FF FF 01 04 02 38 02 BE", "FF FF 01 04 00 18 05 DD", 0);
  SC_PTY_EXPECT(fd, "FF FF FE 02 05 FA", "", 30);
  close(fd);
  tn_sim_endpoint_close(ep);
  tn_emu_free(e);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors),
      cmocka_unit_test(test_faults),
      cmocka_unit_test(test_scs_big_endian),
      cmocka_unit_test(test_over_pty),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
