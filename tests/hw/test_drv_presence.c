/* The presence check before the first command (issue 11, item 9):
 * tn_dev_check against devices played in this file over ptys. Nothing
 * answering, for each of the five drivers: TN_ETIMEOUT and a message that
 * names the device, what did not answer, the port and the baud, and a
 * hint. One of six bus ids missing (Dynamixel, Feetech, LX-16A): that id
 * named, the others not, every id asked on the wire. A bus answering
 * garbage: a garbled-reply hint, not "no reply". Maestro in Mini SSC mode
 * (write-only wiring): TN_ENOTSUP. */
#include "hwtest.c"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/dxl_proto.h"
#include "hw/feetech_proto.h"
#include "hw/lx16a_proto.h"

#include <stdatomic.h>
#include <stdio.h>
#include <string.h>

/* ---- nothing answers ---------------------------------------------------- */

static size_t mute(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                   size_t cap, size_t *tx_len) {
  (void)user, (void)rx, (void)tx, (void)cap, (void)tx_len;
  return n;
}

static void test_nothing_answers(void **state) {
  (void)state;
  static const struct {
    const char *driver, *what;
    tn_dev_channel ch;
    unsigned baud;
  } drv[] = {
      {"dynamixel",
       "id 3 did not answer a ping",
       {3, 2048, 651.9, 0, 4095},
       57600},
      {"feetech",
       "id 3 did not answer a ping",
       {3, 2048, 651.9, 0, 4095},
       1000000},
      {"lx16a", "id 3 did not answer a ping", {3, 500, 238.7, 0, 1000}, 115200},
      {"maestro",
       "the maestro did not answer",
       {0, 6000, 1000, 4000, 8000},
       115200},
      {"ssc32", "the ssc32 did not answer", {0, 1500, 500, 900, 2100}, 9600},
  };
  for (size_t i = 0; i < sizeof drv / sizeof drv[0]; i++) {
    tn_hwtest_pty *p = tn_hwtest_pty_open(drv[i].baud);
    assert_non_null(p);
    assert_int_equal(tn_hwtest_responder_start(p, mute, NULL), 0);
    tn_hw_device_config cfg = {
        .name = "neck", .driver = drv[i].driver, .uri = p->uri};
    tn_dev *d = NULL;
    char msg[512];
    assert_int_equal(tn_dev_open(&cfg, &drv[i].ch, 1, &d, msg, sizeof msg), 0);
    tn_hwtest_received_clear(p);
    int rc = tn_dev_check(d, msg, sizeof msg);
    if (rc != TN_ETIMEOUT)
      fail_msg("%s: %s (%s)", drv[i].driver, tn_strerror(rc), msg);
    char want[256];
    snprintf(want, sizeof want, "neck: %s on %s at %u baud", drv[i].what,
             p->uri, drv[i].baud);
    if (!strstr(msg, want))
      fail_msg("%s: '%s' lacks '%s'", drv[i].driver, msg, want);
    assert_non_null(strstr(msg, "(wrong port or baud, no power, or no "
                                "return line?)"));
    /* It did ask: something went out (Maestro Get Errors is one byte). */
    assert_true(tn_hwtest_wait_received(p, 1, 2000) >= 1);
    tn_dev_close(d);
    tn_hwtest_pty_close(p);
  }
}

/* Mini SSC framing is for wiring without a return line: the check cannot
 * expect an answer and says so, without sending anything. */
static void test_write_only_is_not_checked(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_int_equal(tn_hwtest_responder_start(p, mute, NULL), 0);
  tn_hw_option o[] = {{"protocol", "minissc"}};
  tn_hw_device_config cfg = {.name = "eyes",
                             .driver = "maestro",
                             .uri = p->uri,
                             .options = o,
                             .n_options = 1};
  const tn_dev_channel ch = {0, 6000, 1000, 4000, 8000};
  tn_dev *d = NULL;
  char msg[512];
  assert_int_equal(tn_dev_open(&cfg, &ch, 1, &d, msg, sizeof msg), 0);
  assert_int_equal(tn_dev_check(d, msg, sizeof msg), TN_ENOTSUP);
  assert_non_null(strstr(msg, "eyes: "));
  assert_non_null(strstr(msg, "write-only"));
  uint8_t got[8];
  assert_int_equal(tn_hwtest_received(p, got, sizeof got), 0);
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

/* ---- a bus with some ids missing ---------------------------------------- */

typedef struct bus {
  int proto; /* 'd' dynamixel 2.0, 'f' feetech, 'l' lx16a */
  unsigned char present[16];
  atomic_int garbage; /* answer every request with line noise */
} bus;

static size_t dxl_side(bus *b, const uint8_t *rx, size_t n, uint8_t *tx,
                       size_t cap, size_t *tx_len) {
  size_t off, fl;
  if (!tn_dxl2_frame_find(rx, n, &off, &fl))
    return off;
  static tn_dxl_packet pk;
  if (tn_dxl2_packet_decode(rx + off, fl, &pk))
    return off + 1;
  if (pk.inst == TN_DXL_INST_PING && pk.id < 16 && b->present[pk.id]) {
    const uint8_t p[4] = {0, 0x06, 0x04, 38};
    int k = tn_dxl2_encode(tx, cap, pk.id, TN_DXL_INST_STATUS, p, 4);
    *tx_len = (size_t)k;
  }
  return off + fl;
}

static size_t ft_side(bus *b, const uint8_t *rx, size_t n, uint8_t *tx,
                      size_t cap, size_t *tx_len) {
  size_t off, fl;
  if (!tn_ft_frame_find(rx, n, &off, &fl))
    return off;
  tn_ft_packet pk;
  if (tn_ft_packet_decode(rx + off, fl, &pk))
    return off + 1;
  if (pk.id < 16 && b->present[pk.id]) {
    static const uint8_t table[8] = {3, 10, 0, 9, 3, 0, 0, 0};
    if (pk.inst == TN_FT_INST_PING)
      *tx_len = (size_t)tn_ft_encode(tx, cap, pk.id, 0, NULL, 0);
    else if (pk.inst == TN_FT_INST_READ && pk.params[0] + pk.params[1] <= 8)
      *tx_len = (size_t)tn_ft_encode(tx, cap, pk.id, 0, table + pk.params[0],
                                     pk.params[1]);
  }
  return off + fl;
}

static size_t lx_side(bus *b, const uint8_t *rx, size_t n, uint8_t *tx,
                      size_t cap, size_t *tx_len) {
  size_t off, fl;
  if (!tn_lx_frame_find(rx, n, &off, &fl))
    return off;
  tn_lx_packet pk;
  if (tn_lx_packet_decode(rx + off, fl, &pk))
    return off + 1;
  if (pk.id < 16 && b->present[pk.id]) {
    uint8_t v[2] = {0xE8, 0x1C}; /* 7400 mV */
    if (pk.cmd == TN_LX_ID_READ)
      *tx_len = (size_t)tn_lx_encode(tx, cap, pk.id, pk.cmd, &pk.id, 1);
    else if (pk.cmd == TN_LX_VIN_READ)
      *tx_len = (size_t)tn_lx_encode(tx, cap, pk.id, pk.cmd, v, 2);
  }
  return off + fl;
}

static size_t bus_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                       size_t cap, size_t *tx_len) {
  bus *b = user;
  size_t used = b->proto == 'd'   ? dxl_side(b, rx, n, tx, cap, tx_len)
                : b->proto == 'f' ? ft_side(b, rx, n, tx, cap, tx_len)
                                  : lx_side(b, rx, n, tx, cap, tx_len);
  if (*tx_len && atomic_load(&b->garbage)) {
    /* What a servo at another baud looks like: bytes, never a frame. */
    for (size_t i = 0; i < *tx_len; i++)
      tx[i] = (uint8_t)(0x80 | (i * 37));
  }
  return used;
}

static tn_dev *open_bus(const char *driver, bus *b, tn_hwtest_pty **pp,
                        tn_hw_device_config *cfg, tn_hw_option *o,
                        tn_dev_channel *ch) {
  tn_hwtest_pty *p = tn_hwtest_pty_open(1000000);
  assert_non_null(p);
  assert_int_equal(tn_hwtest_responder_start(p, bus_side, b), 0);
  /* The servos that are there answer at once; a loaded machine may delay
   * the thread playing them, so more margin than a wire needs. */
  o[0] = (tn_hw_option){"timeout_ms", "40"};
  for (int i = 0; i < 6; i++)
    ch[i] = (tn_dev_channel){i + 1, 500, 200, 0, 1000};
  *cfg = (tn_hw_device_config){.name = "legs",
                               .driver = driver,
                               .uri = p->uri,
                               .options = o,
                               .n_options = 1};
  tn_dev *d = NULL;
  char msg[256];
  int rc = tn_dev_open(cfg, ch, 6, &d, msg, sizeof msg);
  if (rc)
    fail_msg("open %s: %s", driver, msg);
  *pp = p;
  return d;
}

static void one_missing(const char *driver, int proto) {
  bus b = {.proto = proto};
  for (int id = 1; id <= 6; id++)
    b.present[id] = id != 4;
  tn_hwtest_pty *p;
  tn_hw_device_config cfg;
  tn_hw_option o[2];
  tn_dev_channel ch[6];
  tn_dev *d = open_bus(driver, &b, &p, &cfg, o, ch);
  char msg[512];
  int rc = tn_dev_check(d, msg, sizeof msg);
  if (rc != TN_ETIMEOUT)
    fail_msg("%s: %s (%s)", driver, tn_strerror(rc), msg);
  char want[256];
  snprintf(want, sizeof want,
           "legs: id 4 did not answer a ping on %s at "
           "1000000 baud",
           p->uri);
  if (!strstr(msg, want))
    fail_msg("%s: '%s' lacks '%s'", driver, msg, want);
  for (int id = 1; id <= 6; id++) {
    char other[16];
    snprintf(other, sizeof other, "id %d ", id);
    assert_true((strstr(msg, other) != NULL) == (id == 4));
  }
  /* Every id was asked, in order, after the missing one too: the first
   * byte after each header is the id (2.0: offset 4; 1.0-style: 2). */
  uint8_t got[512];
  size_t n = tn_hwtest_received(p, got, sizeof got);
  int next = 1;
  size_t off, fl;
  for (size_t i = 0; i < n && next <= 6;) {
    int f = proto == 'd'   ? tn_dxl2_frame_find(got + i, n - i, &off, &fl)
            : proto == 'f' ? tn_ft_frame_find(got + i, n - i, &off, &fl)
                           : tn_lx_frame_find(got + i, n - i, &off, &fl);
    if (!f)
      break;
    int id = got[i + off + (proto == 'd' ? 4 : 2)];
    if (id == next)
      next++;
    else
      assert_true(id == next - 1); /* a second request of the same ping */
    i += off + fl;
  }
  assert_int_equal(next, 7);
  /* Two missing: both named. */
  b.present[2] = 0;
  rc = tn_dev_check(d, msg, sizeof msg);
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_non_null(strstr(msg, "legs: ids 2, 4 of 6 did not answer"));
  /* All there: 0, no message. */
  b.present[2] = b.present[4] = 1;
  rc = tn_dev_check(d, msg, sizeof msg);
  if (rc)
    fail_msg("%s: %s", driver, msg);
  assert_string_equal(msg, "");
  /* Garbage on the line (another baud): a garbled reply, not silence. */
  atomic_store(&b.garbage, 1);
  rc = tn_dev_check(d, msg, sizeof msg);
  if (rc != TN_ECRC)
    fail_msg("%s garbage: %s (%s)", driver, tn_strerror(rc), msg);
  assert_non_null(strstr(msg, "legs: none of ids 1, 2, 3, 4, 5, 6 answered"));
  assert_non_null(strstr(msg, "garbled: wrong baud"));
  tn_dev_stats st;
  tn_dev_stats_get(d, &st);
  /* each id asked three times before it is called missing */
  assert_int_equal(st.err[TN_DEV_ERR_CRC], 6 * 3);
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

static void test_one_of_six_missing_dynamixel(void **state) {
  (void)state;
  one_missing("dynamixel", 'd');
}

static void test_one_of_six_missing_feetech(void **state) {
  (void)state;
  one_missing("feetech", 'f');
}

static void test_one_of_six_missing_lx16a(void **state) {
  (void)state;
  one_missing("lx16a", 'l');
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_nothing_answers),
      cmocka_unit_test(test_write_only_is_not_checked),
      cmocka_unit_test(test_one_of_six_missing_dynamixel),
      cmocka_unit_test(test_one_of_six_missing_feetech),
      cmocka_unit_test(test_one_of_six_missing_lx16a),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
