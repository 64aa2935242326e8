/* Fault specs, and every reply-side fault visible in the bytes a client
 * receives and reproducible by seed. Timed device faults (overload, stall,
 * brown-out) are checked in each emulator's own suite. */
#include "simclient.h"

#include "sim/fault.h"

#define D1 "FF FF FD 00 01 03 00 01 19 4E"
#define D2 "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"

static void test_parse(void **state) {
  (void)state;
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse("drop:0.05", &f), 0);
  assert_int_equal(f.kind, TN_SIM_FAULT_DROP);
  assert_true(f.prob == 0.05);
  assert_string_equal(f.device, "");
  assert_int_equal(tn_sim_fault_parse("corrupt:0.01", &f), 0);
  assert_int_equal(f.kind, TN_SIM_FAULT_CORRUPT);
  assert_int_equal(tn_sim_fault_parse("latency:5ms", &f), 0);
  assert_int_equal(f.delay_ns, 5 * TN_NS_PER_MS);
  assert_int_equal(tn_sim_fault_parse("latency:250us", &f), 0);
  assert_int_equal(f.delay_ns, 250 * TN_NS_PER_US);
  assert_int_equal(tn_sim_fault_parse("silent:2s+1s", &f), 0);
  assert_int_equal(f.at_ns, 2 * TN_NS_PER_S);
  assert_int_equal(f.dur_ns, 1 * TN_NS_PER_S);
  assert_int_equal(tn_sim_fault_parse("silent:1.5", &f), 0);
  assert_int_equal(f.at_ns, 1500 * TN_NS_PER_MS);
  assert_int_equal(f.dur_ns, -1);
  assert_int_equal(tn_sim_fault_parse("overload:3@3s", &f), 0);
  assert_int_equal(f.kind, TN_SIM_FAULT_OVERLOAD);
  assert_int_equal(f.id, 3);
  assert_int_equal(f.at_ns, 3 * TN_NS_PER_S);
  assert_int_equal(tn_sim_fault_parse("stall:*@1s", &f), 0);
  assert_int_equal(f.id, TN_SIM_FAULT_ALL_IDS);
  assert_int_equal(tn_sim_fault_parse("arms:brownout@4s", &f), 0);
  assert_int_equal(f.kind, TN_SIM_FAULT_BROWNOUT);
  assert_string_equal(f.device, "arms");
  assert_int_equal(f.at_ns, 4 * TN_NS_PER_S);
  assert_int_equal(tn_sim_fault_parse("bus:overheat:2@500ms", &f), 0);
  assert_string_equal(f.device, "bus");
  assert_int_equal(f.id, 2);
  const char *bad[] = {"",           "drop",          "drop:1.5",
                       "drop:-0.1",  "drop:0.1@2s",   "latency:5xs",
                       "latency:",   "silent:2s+",    "overload:1",
                       "overload:x@1s", "stall:1@",   "brownout",
                       "brownout:1@2s", "bogus:1",    "a:b:c",
                       "overload:300@1s"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
    if (tn_sim_fault_parse(bad[i], &f) == 0)
      fail_msg("'%s' parsed", bad[i]);
  assert_string_equal(tn_sim_fault_kind_name(TN_SIM_FAULT_STALL), "stall");
}

/* Ping n times, 10 ms apart; all reply bytes into out. */
static size_t pings(tn_emu *e, int n, uint8_t *out, size_t cap) {
  uint8_t req[16];
  size_t rn = sc_hex(D1, req), got = 0;
  for (int i = 0; i < n; i++) {
    tn_ns t = SC_MS(10) * i;
    tn_emu_write(e, req, rn, t);
    got += tn_emu_read(e, out + got, cap - got, t + SC_MS(9));
  }
  return got;
}

static tn_emu *faulty(const char *spec, uint64_t seed) {
  tn_emu *e = sc_emu("dynamixel", "ids=1;baud=1000000");
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse(spec, &f), 0);
  assert_int_equal(tn_emu_add_fault(e, &f), 0);
  tn_emu_set_seed(e, seed);
  return e;
}

static void test_drop_reproducible(void **state) {
  (void)state;
  static uint8_t a[200 * 14], b[200 * 14], c[200 * 14];
  tn_emu *e1 = faulty("drop:0.3", 42), *e2 = faulty("drop:0.3", 42),
         *e3 = faulty("drop:0.3", 43);
  size_t na = pings(e1, 200, a, sizeof a), nb = pings(e2, 200, b, sizeof b),
         nc = pings(e3, 200, c, sizeof c);
  /* Same seed, same bytes; another seed, another pattern. */
  assert_int_equal(na, nb);
  assert_memory_equal(a, b, na);
  assert_true(na != nc || memcmp(a, c, na) != 0);
  /* What arrives is whole replies, about 70 % of them. */
  assert_int_equal(na % 14, 0);
  int kept = (int)(na / 14);
  assert_true(kept > 110 && kept < 170);
  uint8_t d2[14];
  sc_hex(D2, d2);
  for (size_t i = 0; i < na; i += 14)
    assert_memory_equal(a + i, d2, 14);
  tn_emu_free(e1);
  tn_emu_free(e2);
  tn_emu_free(e3);
}

static void test_corrupt_visible(void **state) {
  (void)state;
  static uint8_t a[50 * 14], b[50 * 14];
  tn_emu *e1 = faulty("corrupt:1", 7), *e2 = faulty("corrupt:1", 7);
  size_t na = pings(e1, 50, a, sizeof a), nb = pings(e2, 50, b, sizeof b);
  assert_int_equal(na, 50 * 14);
  assert_int_equal(nb, na);
  assert_memory_equal(a, b, na);
  uint8_t d2[14];
  sc_hex(D2, d2);
  int positions = 0, last = -1;
  for (size_t i = 0; i < na; i += 14) {
    /* Exactly one bit differs from the true reply. */
    int bits = 0, where = -1;
    for (int k = 0; k < 14; k++) {
      int x = a[i + k] ^ d2[k];
      bits += __builtin_popcount((unsigned)x);
      if (x)
        where = k;
    }
    assert_int_equal(bits, 1);
    positions += where != last;
    last = where;
  }
  assert_true(positions > 10); /* the flipped byte moves around */
  tn_emu_free(e1);
  tn_emu_free(e2);
}

static void test_latency_and_silence(void **state) {
  (void)state;
  uint8_t req[16], out[64];
  size_t rn = sc_hex(D1, req);
  tn_emu *e = faulty("latency:5ms", 0);
  tn_emu_write(e, req, rn, 0);
  /* Without the fault the first byte is in at 610 us (test_emu_dynamixel). */
  assert_int_equal(tn_emu_next_ready(e), SC_US(610) + SC_MS(5));
  assert_int_equal(tn_emu_read(e, out, sizeof out, SC_US(5739)), 13);
  tn_emu_free(e);
  e = faulty("silent:1s+0.5s", 0);
  tn_emu_write(e, req, rn, SC_MS(900));
  assert_int_equal(tn_emu_read(e, out, sizeof out, SC_MS(950)), 14);
  tn_emu_write(e, req, rn, SC_MS(1200));
  assert_int_equal(tn_emu_read(e, out, sizeof out, SC_MS(1300)), 0);
  tn_emu_write(e, req, rn, SC_MS(1600));
  assert_int_equal(tn_emu_read(e, out, sizeof out, SC_MS(1700)), 14);
  tn_emu_free(e);
}

static void test_device_filter(void **state) {
  (void)state;
  tn_emu *e = sc_emu("dynamixel", "ids=1"); /* named "dev" */
  tn_sim_fault f;
  tn_sim_fault_parse("other:drop:1", &f);
  tn_emu_add_fault(e, &f);
  uint8_t out[64];
  assert_int_equal(pings(e, 3, out, sizeof out), 42);
  tn_sim_fault_parse("dev:drop:1", &f);
  tn_emu_add_fault(e, &f);
  assert_int_equal(pings(e, 3, out, sizeof out), 0);
  tn_emu_free(e);
}

static void test_trace_format(void **state) {
  (void)state;
  tn_emu *e = sc_emu("dynamixel", "ids=1;baud=1000000");
  char *buf = NULL;
  size_t len = 0;
  FILE *f = open_memstream(&buf, &len);
  tn_emu_set_trace(e, f);
  uint8_t req[16], out[64];
  size_t rn = sc_hex(D1, req);
  tn_emu_write(e, req, rn, SC_MS(1500));
  tn_emu_read(e, out, sizeof out, SC_MS(1600));
  tn_emu_set_trace(e, NULL);
  fclose(f);
  assert_string_equal(buf, "1.500000 > " D1 "\n"
                           "1.500600 < " D2 "\n");
  free(buf);
  tn_emu_free(e);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_parse),
      cmocka_unit_test(test_drop_reproducible),
      cmocka_unit_test(test_corrupt_visible),
      cmocka_unit_test(test_latency_and_silence),
      cmocka_unit_test(test_device_filter),
      cmocka_unit_test(test_trace_format),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
