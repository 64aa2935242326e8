/* Dynamixel emulator (Protocol 2.0 and 1.0) against the vectors of
 * /work/shared/protocols/dynamixel.md, in process with an injected clock and
 * over a real pty with a documentation-written client. Packets the doc does
 * not list are built here with the doc's table-driven CRC (§2.1), a second
 * method next to the emulator's bitwise one. */
#include "simclient.h"

#include "sim/endpoint.h"
#include "sim/fault.h"

#include <math.h>

#define D2 "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"
#define D4 "FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D"
#define D6 "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"
#define D8 "FF FF FD 00 01 04 00 55 00 A1 0C"
#define D15 "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"

static uint16_t table[256];

static void make_table(void) {
  /* table[i] = CRC of the single byte i (dynamixel.md §2.1). */
  for (int i = 0; i < 256; i++) {
    uint16_t c = (uint16_t)(i << 8);
    for (int k = 0; k < 8; k++)
      c = (uint16_t)(c & 0x8000 ? (c << 1) ^ 0x8005 : c << 1);
    table[i] = c;
  }
}

static uint16_t crc_table(const uint8_t *d, size_t n) {
  uint16_t crc = 0;
  for (size_t i = 0; i < n; i++)
    crc = (uint16_t)((crc << 8) ^ table[((crc >> 8) ^ d[i]) & 0xFF]);
  return crc;
}

/* Build a 2.0 packet (stuffed) as hex into s. */
static void pkt2(char *s, size_t cap, int id, int inst, const uint8_t *p,
                 size_t n) {
  uint8_t b[512];
  size_t k = 0;
  b[k++] = 0xFF, b[k++] = 0xFF, b[k++] = 0xFD, b[k++] = 0x00;
  b[k++] = (uint8_t)id;
  k += 2;
  b[k++] = (uint8_t)inst;
  for (size_t i = 0; i < n; i++) {
    b[k++] = p[i];
    if (k >= 11 && b[k - 1] == 0xFD && b[k - 2] == 0xFF && b[k - 3] == 0xFF)
      b[k++] = 0xFD;
  }
  size_t len = k - 7 + 2;
  b[5] = (uint8_t)len;
  b[6] = (uint8_t)(len >> 8);
  uint16_t c = crc_table(b, k);
  b[k++] = (uint8_t)c;
  b[k++] = (uint8_t)(c >> 8);
  sc_hexstr(b, k, s, cap);
}

static void write4(char *s, size_t cap, int id, int addr, int32_t v) {
  uint8_t p[6] = {(uint8_t)addr, (uint8_t)(addr >> 8), (uint8_t)v,
                  (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
  pkt2(s, cap, id, 0x03, p, 6);
}

static void write1(char *s, size_t cap, int id, int addr, int v) {
  uint8_t p[3] = {(uint8_t)addr, (uint8_t)(addr >> 8), (uint8_t)v};
  pkt2(s, cap, id, 0x03, p, 3);
}

static void read_req(char *s, size_t cap, int id, int addr, int len) {
  uint8_t p[4] = {(uint8_t)addr, (uint8_t)(addr >> 8), (uint8_t)len, 0};
  pkt2(s, cap, id, 0x02, p, 4);
}

/* A status packet from id with error err and params p (hex). */
static void status2(char *s, size_t cap, int id, int err, const uint8_t *p,
                    size_t n) {
  uint8_t q[64];
  q[0] = (uint8_t)err;
  if (n)
    memcpy(q + 1, p, n);
  pkt2(s, cap, id, 0x55, q, n + 1);
}

static void test_ping_read_write(void **state) {
  (void)state;
  make_table();
  tn_emu *e = sc_emu("dynamixel", "ids=1,2;baud=1000000");
  tn_ns t = 0;
  char req[512], want[512];
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 01 19 4E", D2);      /* D1 */
  SC_EXPECT(e, &t, "FF FF FD 00 FE 03 00 01 31 42", D2 " " D4); /* D3 */
  SC_EXPECT(e, &t, "FF FF FD 00 01 06 00 03 40 00 01 DB 66", D8); /* D20 */
  write4(req, sizeof req, 1, 116, 166);
  SC_EXPECT(e, &t, req, D8);
  write1(req, sizeof req, 2, 64, 1);
  status2(want, sizeof want, 2, 0, NULL, 0);
  SC_EXPECT(e, &t, req, want);
  write4(req, sizeof req, 2, 116, 2079);
  SC_EXPECT(e, &t, req, want);
  t += SC_MS(1000); /* both arrive (velocity limit 330 = 5159 ticks/s) */
  SC_EXPECT(e, &t, "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", D6); /* D5 */
  /* D14 sync read from IDs 1, 2: ID 1's status, then D15. */
  SC_EXPECT(e, &t, "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA",
            D6 " " D15);
  /* D17 bulk read: input voltage 11.9 V of ID 1, temperature 36 C of 2. */
  SC_EXPECT(e, &t,
            "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05",
            "FF FF FD 00 01 06 00 55 00 77 00 C3 69 "
            "FF FF FD 00 02 05 00 55 00 24 8B A9");
  /* D7 goal 512, D9 reg write, D10 action: each answered by D8. */
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E", D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 05 02 CE", D8);
  /* Action with nothing registered: instruction error. */
  status2(want, sizeof want, 1, 0x02, NULL, 0);
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 05 02 CE", want);
  /* D16 and D27 sync writes, D19 bulk write: no replies. */
  SC_EXPECT(e, &t,
            "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 "
            "00 82 87",
            "");
  t += SC_MS(1000);
  read_req(req, sizeof req, 2, 132, 4);
  uint8_t p170[4] = {0xAA, 0, 0, 0};
  status2(want, sizeof want, 2, 0, p170, 4);
  SC_EXPECT(e, &t, req, want); /* ID 2 went to 170 */
  /* D26 hardware error status: 0. */
  uint8_t zero = 0;
  status2(want, sizeof want, 1, 0, &zero, 1);
  SC_EXPECT(e, &t, "FF FF FD 00 01 07 00 02 46 00 01 00 3C A3", want);
  /* D31: a packet with a bad CRC is answered with result code 3. */
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 01 19 4F",
            "FF FF FD 00 01 04 00 55 03 AB 0C");
  /* Packets for IDs not on the bus are ignored. */
  SC_EXPECT(e, &t, "FF FF FD 00 07 03 00 01 00 00", "");
  tn_emu_free(e);
}

static void test_table_rules(void **state) {
  (void)state;
  make_table();
  tn_emu *e = sc_emu("dynamixel", "ids=1;baud=1000000");
  tn_ns t = 0;
  char req[512], want[512];
  /* D32: stuffed write of FF FF FD 00 at address 0 (Model Number, read
   * only): the unstuffed packet is understood and refused, access error. */
  status2(want, sizeof want, 1, 0x07, NULL, 0);
  SC_EXPECT(e, &t, "FF FF FD 00 01 0A 00 03 00 00 FF FF FD FD 00 61 94", want);
  /* A reply whose data holds FF FF FD is stuffed: Max Position Limit (48)
   * set to 0x00FDFFFF, read back. */
  write4(req, sizeof req, 1, 48, 0x00FDFFFF);
  SC_EXPECT(e, &t, req, D8);
  read_req(req, sizeof req, 1, 48, 4);
  uint8_t lim[4] = {0xFF, 0xFF, 0xFD, 0x00};
  status2(want, sizeof want, 1, 0, lim, 4);
  assert_non_null(strstr(want, "FF FF FD FD 00")); /* the builder stuffed */
  SC_EXPECT(e, &t, req, want);
  /* Writing 2 bytes of the 4-byte Goal Position: data length error. */
  uint8_t half[4] = {116, 0, 0, 2};
  pkt2(req, sizeof req, 1, 0x03, half, 4);
  status2(want, sizeof want, 1, 0x05, NULL, 0);
  SC_EXPECT(e, &t, req, want);
  /* EEPROM (Operating Mode) while torque is on: access error. */
  SC_EXPECT(e, &t, "FF FF FD 00 01 06 00 03 40 00 01 DB 66", D8);
  status2(want, sizeof want, 1, 0x07, NULL, 0);
  SC_EXPECT(e, &t, "FF FF FD 00 01 06 00 03 0B 00 03 48 E3", want); /* D25 */
  /* A goal outside the position limits: data limit error. */
  write4(req, sizeof req, 1, 52, 100); /* min limit: EEPROM, torque on */
  status2(want, sizeof want, 1, 0x07, NULL, 0);
  SC_EXPECT(e, &t, req, want);
  write4(req, sizeof req, 1, 116, -5);
  status2(want, sizeof want, 1, 0x06, NULL, 0);
  SC_EXPECT(e, &t, req, want);
  /* Status Return Level 0: only Ping answers. */
  write1(req, sizeof req, 1, 68, 0); /* its own status is already off */
  SC_EXPECT(e, &t, req, "");
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", "");
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 01 19 4E", D2);
  /* D12 reboot restores RAM: Status Return Level back to 2. */
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 08 2F 4E", "");
  SC_EXPECT(e, &t, "FF FF FD 00 01 03 00 08 2F 4E", D8);
  /* D11 factory reset (all but ID) and D13 clear answer D8. */
  SC_EXPECT(e, &t, "FF FF FD 00 01 04 00 06 01 A1 E6", D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC", D8);
  tn_emu_free(e);
}

static void test_wire_time(void **state) {
  (void)state;
  tn_emu *e = sc_emu("dynamixel", "ids=1,2;baud=1000000");
  uint8_t b[64];
  size_t n = sc_hex("FF FF FD 00 01 03 00 01 19 4E", b);
  /* 10 bytes at 1 Mbit/s end at 100 us; Return Delay 250 = 500 us; the
   * 14-byte status starts at 600 us, its first byte is in at 610 us and
   * its last at 740 us. */
  tn_emu_write(e, b, n, 0);
  assert_int_equal(tn_emu_next_ready(e), SC_US(610));
  assert_int_equal(tn_emu_read(e, b, sizeof b, SC_US(739)), 13);
  assert_int_equal(tn_emu_read(e, b, sizeof b, SC_US(740)), 1);
  assert_int_equal(tn_emu_next_ready(e), -1);
  /* Sync read of two: the second status waits for the first one, then its
   * own return delay: 14 + 2 bytes request (160 us), ID 1 at 660..810,
   * ID 2 at 1310..1460 us. */
  n = sc_hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA", b);
  tn_ns t0 = SC_MS(10);
  tn_emu_write(e, b, n, t0);
  assert_int_equal(tn_emu_read(e, b, sizeof b, t0 + SC_US(809)), 14);
  assert_int_equal(tn_emu_read(e, b, sizeof b, t0 + SC_US(810)), 1);
  assert_int_equal(tn_emu_read(e, b, sizeof b, t0 + SC_US(1459)), 14);
  assert_int_equal(tn_emu_read(e, b, sizeof b, t0 + SC_US(1460)), 1);
  tn_emu_free(e);
}

static void test_profile_motion(void **state) {
  (void)state;
  make_table();
  /* No lag, so the shaft is the profile: velocity 100 (22.9 rpm = 1563.3
   * ticks/s), acceleration 50 (10728.9 rev/min^2 = 12207 ticks/s^2). */
  tn_emu *e = sc_emu("dynamixel", "ids=1;baud=1000000;tau_ms=0;initial=2048");
  tn_ns t = 0;
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 03 70 00 64 00 00 00 F5 39", D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 03 6C 00 32 00 00 00 F3 A1", D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 06 00 03 40 00 01 DB 66", D8);
  tn_ns start = t;
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", D8);
  /* 2048 -> 512: 1536 ticks. v = 1563.3, a = 12207: ramps of 0.128 s
   * (100.1 ticks each), cruise 1335.8 ticks in 0.8545 s: 1.1106 s. */
  double v = 100 * 0.229 * 4096 / 60, a = 50 * 214.577 * 4096 / 3600;
  double ta = v / a, da = 0.5 * a * ta * ta, T = 2 * ta + (1536 - 2 * da) / v;
  double tm = 0.5; /* mid-cruise */
  double want = 2048 - (da + v * (tm - ta));
  double got = tn_emu_channel_pos(e, 0, start + (tn_ns)(tm * 1e9));
  assert_true(fabs(got - want) < 3);
  assert_true(tn_emu_channel_pos(e, 0, start + (tn_ns)((T - 0.01) * 1e9)) >
              512);
  assert_true(tn_emu_channel_pos(e, 0, start + (tn_ns)((T + 0.01) * 1e9)) ==
              512);
  tn_emu_free(e);
}

/* The bus watchdog as the e-Manual (control_table_buswatchdog) describes
 * it: no instruction within 98 x 20 ms while torque is on, and the servo
 * stops where it is at once, torque staying on; 98 reads -1 (255); writes
 * to the goal values answer Data Range Error (4) until 98 is written 0. */
static void test_bus_watchdog(void **state) {
  (void)state;
  make_table();
  tn_emu *e =
      sc_emu("dynamixel", "ids=1,2;baud=1000000;initial=1000;tau_ms=0");
  tn_ns t = 0;
  char req[512], want[512];
  uint8_t one = 1, ff = 0xFF, zero = 0;
  char ok[128], range[128];
  status2(ok, sizeof ok, 1, 0, NULL, 0);
  status2(range, sizeof range, 1, 4, NULL, 0);
  assert_string_equal(ok, D8);
  /* A slow move (profile velocity 20 = 312.7 ticks/s, no acceleration
   * limit) from 1000 to 3000 under a 100 ms watchdog. */
  write4(req, sizeof req, 1, 112, 20);
  SC_EXPECT(e, &t, req, ok);
  SC_EXPECT(e, &t, "FF FF FD 00 01 06 00 03 40 00 01 DB 66", ok);
  write1(req, sizeof req, 1, 98, 5);
  SC_EXPECT(e, &t, req, ok);
  write4(req, sizeof req, 1, 116, 3000);
  uint8_t b[64];
  size_t n = sc_hex(req, b);
  /* The goal packet (16 bytes at 1 Mbit/s) is complete at t + 160 us: the
   * last instruction, so the watchdog expires 100 ms after it. */
  tn_ns t_goal = t;
  assert_int_equal(tn_emu_write(e, b, n, t_goal), 0);
  tn_ns t_exp = t_goal + SC_US(160) + SC_MS(100);
  assert_int_equal(tn_emu_read(e, b, sizeof b, t_goal + SC_MS(5)), 11);
  double v = 20 * 0.229 * 4096 / 60;
  /* Still moving just before expiry, stopped at once after it. */
  double p_before = tn_emu_channel_pos(e, 0, t_exp - SC_MS(2));
  double p_exp = tn_emu_channel_pos(e, 0, t_exp + SC_MS(1));
  assert_true(fabs(p_before - (1000 + v * 0.098)) < 3);
  assert_true(p_exp - p_before < v * 0.004);
  assert_true(tn_emu_channel_pos(e, 0, t_exp + SC_MS(500)) == p_exp);
  assert_int_equal(tn_emu_channel_holding(e, 0, t_exp + SC_MS(500)), 1);
  t = t_exp + SC_MS(500);
  /* Torque is still on; 98 reads 255 (-1). */
  read_req(req, sizeof req, 1, 64, 1);
  status2(want, sizeof want, 1, 0, &one, 1);
  SC_EXPECT(e, &t, req, want);
  read_req(req, sizeof req, 1, 98, 1);
  status2(want, sizeof want, 1, 0, &ff, 1);
  SC_EXPECT(e, &t, req, want);
  /* The goal values are read-only: Goal Position, Goal Velocity, Goal PWM
   * answer Data Range Error and the shaft stays; a profile write is not a
   * goal value and is taken. */
  write4(req, sizeof req, 1, 116, 2000);
  SC_EXPECT(e, &t, req, range);
  write4(req, sizeof req, 1, 104, 50);
  SC_EXPECT(e, &t, req, range);
  uint8_t pwm[4] = {100, 0, 0x10, 0};
  pkt2(req, sizeof req, 1, 0x03, pwm, 4);
  SC_EXPECT(e, &t, req, range);
  write4(req, sizeof req, 1, 112, 0);
  SC_EXPECT(e, &t, req, ok);
  assert_true(tn_emu_channel_pos(e, 0, t + SC_MS(300)) == p_exp);
  t += SC_MS(300);
  /* Re-arming without clearing first is refused; 0 clears. */
  write1(req, sizeof req, 1, 98, 50);
  SC_EXPECT(e, &t, req, range);
  write1(req, sizeof req, 1, 98, 0);
  SC_EXPECT(e, &t, req, ok);
  read_req(req, sizeof req, 1, 98, 1);
  status2(want, sizeof want, 1, 0, &zero, 1);
  SC_EXPECT(e, &t, req, want);
  /* 1..127 arm it, anything else is out of range. */
  write1(req, sizeof req, 1, 98, 128);
  SC_EXPECT(e, &t, req, range);
  /* The goal is writable again and the servo moves (profile velocity 0:
   * the Velocity Limit, 5159 ticks/s). */
  write4(req, sizeof req, 1, 116, 2000);
  SC_EXPECT(e, &t, req, ok);
  assert_true(fabs(tn_emu_channel_pos(e, 0, t + SC_MS(500)) - 2000) < 0.5);
  /* Torque off: the watchdog does not count (servo 2 never had torque). */
  assert_int_equal(tn_emu_channel_holding(e, 1, t), 0);
  write1(req, sizeof req, 1, 64, 0);
  SC_EXPECT(e, &t, req, ok);
  write1(req, sizeof req, 1, 98, 1);
  SC_EXPECT(e, &t, req, ok);
  t += SC_MS(200);
  read_req(req, sizeof req, 1, 98, 1);
  status2(want, sizeof want, 1, 0, &one, 1);
  SC_EXPECT(e, &t, req, want);
  tn_emu_free(e);
}

static void test_watchdog_and_faults(void **state) {
  (void)state;
  make_table();
  tn_emu *e = sc_emu("dynamixel", "ids=1,2;baud=1000000");
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse("overload:2@0.5s", &f), 0);
  tn_emu_add_fault(e, &f);
  tn_ns t = 0;
  char req[512], want[512];
  uint8_t off = 0;
  /* ID 2 overloads at 0.5 s: Alert bit on every status, error bit 5 in
   * Hardware Error Status, torque off by the default Shutdown mask. */
  t = SC_MS(600);
  write1(req, sizeof req, 2, 64, 1);
  status2(want, sizeof want, 2, 0x80, NULL, 0);
  SC_EXPECT(e, &t, req, want);
  uint8_t ov = 0x20;
  read_req(req, sizeof req, 2, 70, 1);
  status2(want, sizeof want, 2, 0x80, &ov, 1);
  SC_EXPECT(e, &t, req, want);
  /* Reboot clears it. */
  pkt2(req, sizeof req, 2, 0x08, NULL, 0);
  status2(want, sizeof want, 2, 0x80, NULL, 0);
  SC_EXPECT(e, &t, req, want);
  read_req(req, sizeof req, 2, 70, 1);
  status2(want, sizeof want, 2, 0, &off, 1);
  SC_EXPECT(e, &t, req, want);
  tn_emu_free(e);
}

static void test_stall_and_brownout(void **state) {
  (void)state;
  make_table();
  tn_emu *e = sc_emu("dynamixel", "ids=1;baud=1000000;initial=2048");
  tn_sim_fault f;
  assert_int_equal(tn_sim_fault_parse("stall:1@0.2s", &f), 0);
  tn_emu_add_fault(e, &f);
  assert_int_equal(tn_sim_fault_parse("brownout@2s", &f), 0);
  tn_emu_add_fault(e, &f);
  tn_ns t = 0;
  char req[512], want[512];
  write4(req, sizeof req, 1, 112, 100); /* profile velocity */
  SC_EXPECT(e, &t, req, D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 06 00 03 40 00 01 DB 66", D8);
  SC_EXPECT(e, &t, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", D8);
  t = SC_MS(1000);
  double stuck = tn_emu_channel_pos(e, 0, t);
  assert_true(stuck > 1800 && stuck < 2048);
  assert_true(tn_emu_channel_pos(e, 0, SC_MS(1500)) == stuck);
  /* The stall shows on the wire: the overload bit, with the Alert flag in
   * the status (the default Shutdown mask then turned torque off). */
  uint8_t ov = 0x20;
  read_req(req, sizeof req, 1, 70, 1);
  status2(want, sizeof want, 1, 0x80, &ov, 1);
  SC_EXPECT(e, &t, req, want);
  /* After the brown-out at 2 s: torque off, profile velocity lost. */
  t = SC_MS(2100);
  uint8_t zero4[4] = {0};
  read_req(req, sizeof req, 1, 112, 4);
  status2(want, sizeof want, 1, 0, zero4, 4);
  SC_EXPECT(e, &t, req, want);
  read_req(req, sizeof req, 1, 64, 1);
  status2(want, sizeof want, 1, 0, zero4, 1);
  SC_EXPECT(e, &t, req, want);
  tn_emu_free(e);
}

static void test_protocol1(void **state) {
  (void)state;
  tn_emu *e = sc_emu("dynamixel", "protocol=1;ids=0-2;baud=1000000;initial=512");
  tn_ns t = 0;
  SC_EXPECT(e, &t, "FF FF 01 02 01 FB", "FF FF 01 02 00 FC");       /* P2 */
  SC_EXPECT(e, &t, "FF FF 01 04 02 2B 01 CC", "FF FF 01 03 00 20 DB"); /* P3 */
  /* Torque on ID 1 (24 := 1), then P5 reg write goal 500, P6 action. */
  SC_EXPECT(e, &t, "FF FF 01 04 03 18 01 DE", "FF FF 01 02 00 FC");
  SC_EXPECT(e, &t, "FF FF 01 05 04 1E F4 01 E2", "FF FF 01 02 00 FC");
  SC_EXPECT(e, &t, "FF FF FE 02 05 FA", "");
  t += SC_MS(1000);
  /* Present position (36) is 500 = F4 01. */
  SC_EXPECT(e, &t, "FF FF 01 04 02 24 02 D2", "FF FF 01 04 00 F4 01 05");
  /* P8 sync write goal+speed to IDs 0 and 1: no reply; then read ID 1's
   * goal back: 0x220 = 544. */
  SC_EXPECT(e, &t,
            "FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67", "");
  SC_EXPECT(e, &t, "FF FF 01 04 02 1E 02 D8", "FF FF 01 04 00 20 02 D8");
  /* P9 bulk read ID 1 goal (30/2), ID 2 present position (36/2 = 512). */
  SC_EXPECT(e, &t, "FF FF FE 09 92 00 02 01 1E 02 02 24 1D",
            "FF FF 01 04 00 20 02 D8 FF FF 02 04 00 00 02 F7");
  /* Checksum error: status with bit 4. */
  SC_EXPECT(e, &t, "FF FF 01 02 01 FA", "FF FF 01 02 10 EC");
  /* P11: overload and overheat on ID 1 show as 0x24 in every status. */
  tn_sim_fault f;
  tn_sim_fault_parse("overload:1@3s", &f);
  tn_emu_add_fault(e, &f);
  tn_sim_fault_parse("overheat:1@3s", &f);
  tn_emu_add_fault(e, &f);
  t = SC_MS(3500);
  SC_EXPECT(e, &t, "FF FF 01 02 01 FB", "FF FF 01 02 24 D8");
  /* P7 factory reset ID 0 (it comes back as ID 1, so it goes last). */
  SC_EXPECT(e, &t, "FF FF 00 02 06 F7", "FF FF 00 02 00 FD");
  /* P4: broadcast write ID := 1 gets no reply. */
  SC_EXPECT(e, &t, "FF FF FE 04 03 03 01 F6", "");
  tn_emu_free(e);
}

static void test_over_pty(void **state) {
  (void)state;
  tn_emu *e = sc_emu("dynamixel", "ids=1,2;baud=1000000;initial=166");
  tn_sim_endpoint *ep;
  assert_int_equal(tn_sim_endpoint_open_pty(&ep, e, NULL, NULL), 0);
  const char *path = tn_sim_endpoint_path(ep);
  assert_non_null(path);
  assert_true(strncmp(path, "/dev/pts/", 9) == 0);
  int fd = sc_open(path);
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 01 03 00 01 19 4E", D2, 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 FE 03 00 01 31 42", D2 " " D4, 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", D6, 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 01 06 00 03 40 00 01 DB 66", D8, 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 "
                    "AA 00 00 00 82 87",
                "", 50);
  close(fd);
  /* A second client after the first one left is served as well. */
  fd = sc_open(path);
  assert_true(fd >= 0);
  SC_PTY_EXPECT(fd, "FF FF FD 00 01 03 00 01 19 4E", D2, 0);
  close(fd);
  tn_sim_endpoint_close(ep);
  tn_emu_free(e);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_ping_read_write),
      cmocka_unit_test(test_table_rules),
      cmocka_unit_test(test_wire_time),
      cmocka_unit_test(test_profile_motion),
      cmocka_unit_test(test_bus_watchdog),
      cmocka_unit_test(test_watchdog_and_faults),
      cmocka_unit_test(test_stall_and_brownout),
      cmocka_unit_test(test_protocol1),
      cmocka_unit_test(test_over_pty),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
