/* Maestro tests: every vector of shared/protocols/maestro.md reproduced byte
 * for byte by the encoders and parsed back by the decoders; decoder faults;
 * and the driver end to end over a pty against a small device responder
 * (a few lines of the Maestro's side of the protocol, not the simulator). */
#include "hwtest.c"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/maestro_proto.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static void expect_bytes(const uint8_t *got, int n, const char *hex) {
  uint8_t want[64];
  int wn = tn_hwtest_hex(hex, want, sizeof want);
  assert_true(wn > 0);
  if (n != wn) {
    fprintf(stderr, "length %d, expected %d for %s\n", n, wn, hex);
    fail();
  }
  assert_memory_equal(got, want, (size_t)wn);
}

static const tn_maestro_framing compact = {TN_MAESTRO_COMPACT, 12, 0};
static const tn_maestro_framing pololu12 = {TN_MAESTRO_POLOLU, 12, 0};
static const tn_maestro_framing compact_crc = {TN_MAESTRO_COMPACT, 12, 1};
static const tn_maestro_framing pololu12_crc = {TN_MAESTRO_POLOLU, 12, 1};

/* ---- encoders: vectors M1..M16 and the USB setup packets --------------- */

static void test_vectors_serial(void **state) {
  (void)state;
  uint8_t b[64];
  expect_bytes(b, tn_maestro_set_target(&compact, 2, 6000, b, sizeof b),
               "84 02 70 2E"); /* M1 */
  expect_bytes(b, tn_maestro_set_target(&compact, 0, 6000, b, sizeof b),
               "84 00 70 2E"); /* M2 */
  expect_bytes(b, tn_maestro_set_target(&pololu12, 0, 6000, b, sizeof b),
               "AA 0C 04 00 70 2E"); /* M3 */
  expect_bytes(b, tn_maestro_set_speed(&compact, 5, 140, b, sizeof b),
               "87 05 0C 01"); /* M4 */
  const uint16_t m5[] = {0, 6000};
  expect_bytes(b, tn_maestro_set_multiple(&compact, 3, m5, 2, b, sizeof b),
               "9F 02 03 00 00 70 2E"); /* M5 */
  expect_bytes(b, tn_maestro_minissc(0, 127, b, sizeof b), "FF 00 7F"); /* M6 */
  const uint8_t d1 = 0x01;
  expect_bytes(b, tn_maestro_frame(&compact_crc, 0x83, &d1, 1, b, sizeof b),
               "83 01 17"); /* M7 */
  expect_bytes(b, tn_maestro_set_target(&compact_crc, 0, 6000, b, sizeof b),
               "84 00 70 2E 2B"); /* M8 */
  expect_bytes(b, tn_maestro_set_target(&pololu12_crc, 0, 6000, b, sizeof b),
               "AA 0C 04 00 70 2E 22"); /* M9 */
  expect_bytes(b, tn_maestro_set_accel(&compact, 1, 4, b, sizeof b),
               "89 01 04 00"); /* M10 */
  const uint16_t m11[] = {4000, 6000, 8000};
  expect_bytes(b, tn_maestro_set_multiple(&compact, 0, m11, 3, b, sizeof b),
               "9F 03 00 20 1F 70 2E 40 3E"); /* M11 */
  expect_bytes(b, tn_maestro_get_position(&compact, 1, b, sizeof b),
               "90 01"); /* M12 TX */
  expect_bytes(b, tn_maestro_get_position(&pololu12, 1, b, sizeof b),
               "AA 0C 10 01"); /* M13 */
  expect_bytes(b, tn_maestro_get_errors(&compact, b, sizeof b), "A1"); /* M14 */
  expect_bytes(b, tn_maestro_get_moving(&compact, b, sizeof b), "93"); /* M15 */
  expect_bytes(b, tn_maestro_go_home(&compact, b, sizeof b), "A2"); /* M16 */
  /* Mini SSC neutral from a pulse: 6000 qus = 1500 us -> 127 (M6 again) */
  assert_int_equal(tn_maestro_minissc_target8(6000, 1500, 476.25), 127);
  assert_int_equal(tn_maestro_minissc_target8(4 * 1023.75, 1500, 476.25), 0);
  assert_int_equal(tn_maestro_minissc_target8(4 * 1976.25, 1500, 476.25), 254);
  assert_int_equal(tn_maestro_minissc_target8(16000, 1500, 476.25), 254);
}

static void test_crc7(void **state) {
  (void)state;
  assert_int_equal(tn_maestro_crc7((const uint8_t *)"\x83\x01", 2), 0x17);
  assert_int_equal(tn_maestro_crc7((const uint8_t *)"123456789", 9), 0x25);
  /* bit 7 of a CRC byte is always clear, so it can never look like a
   * command byte */
  tn_test_rng r;
  tn_test_rng_seed(&r, 7);
  for (int i = 0; i < 1000; i++) {
    uint8_t buf[8];
    for (int k = 0; k < 8; k++)
      buf[k] = (uint8_t)tn_test_rng_u64(&r);
    assert_int_equal(tn_maestro_crc7(buf, 8) & 0x80, 0);
  }
}

static void test_encoder_limits(void **state) {
  (void)state;
  uint8_t b[64];
  assert_int_equal(tn_maestro_set_target(&compact, 24, 6000, b, sizeof b),
                   TN_EINVAL);
  assert_int_equal(tn_maestro_set_target(&compact, 0, 16384, b, sizeof b),
                   TN_EINVAL);
  assert_int_equal(tn_maestro_set_target(&compact, 0, 16383, b, sizeof b), 4);
  assert_int_equal(b[2], 0x7F);
  assert_int_equal(b[3], 0x7F);
  assert_int_equal(tn_maestro_set_accel(&compact, 0, 256, b, sizeof b),
                   TN_EINVAL);
  assert_int_equal(tn_maestro_set_target(&compact, 0, 6000, b, 3), TN_ELIMIT);
  const uint16_t t[2] = {6000, 6000};
  assert_int_equal(tn_maestro_set_multiple(&compact, 23, t, 2, b, sizeof b),
                   TN_EINVAL);
  const uint8_t high = 0x80;
  assert_int_equal(tn_maestro_frame(&compact, 0x84, &high, 1, b, sizeof b),
                   TN_EINVAL);
  tn_maestro_framing bad = {TN_MAESTRO_POLOLU, 128, 0};
  assert_int_equal(tn_maestro_get_errors(&bad, b, sizeof b), TN_EINVAL);
  assert_int_equal(tn_maestro_minissc(255, 0, b, sizeof b), TN_EINVAL);
  assert_int_equal(tn_maestro_minissc(0, 255, b, sizeof b), TN_EINVAL);
}

static void test_vectors_usb(void **state) {
  (void)state;
  tn_link_setup s;
  uint8_t b[8];
  assert_int_equal(tn_maestro_usb_set_target(0, 6000, &s), 0);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "40 85 70 17 00 00 00 00");
  assert_int_equal(tn_maestro_usb_set_speed(1, 140, &s), 0);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "40 84 8C 00 01 00 00 00");
  assert_int_equal(tn_maestro_usb_set_accel(1, 4, &s), 0);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "40 84 04 00 81 00 00 00");
  tn_maestro_usb_clear_errors(&s);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "40 86 00 00 00 00 00 00");
  tn_maestro_usb_get_variables(1, &s);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "C0 83 00 00 00 00 8C 00");
  assert_int_equal(tn_maestro_usb_get_servo_settings(12, &s), 0);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "C0 87 00 00 00 00 54 00");
  /* serial timeout 1 s = 100 x 10 ms: wIndex (2 << 8) + 6 */
  assert_int_equal(tn_maestro_usb_set_parameter(6, 2, 100, &s), 0);
  tn_maestro_usb_setup_bytes(&s, b);
  expect_bytes(b, 8, "40 82 64 00 06 02 00 00");
  assert_int_equal(tn_maestro_usb_servo_count(0x0089), 6);
  assert_int_equal(tn_maestro_usb_servo_count(0x008C), 24);
  assert_int_equal(tn_maestro_usb_servo_count(0x1234), 0);
  assert_string_equal(tn_maestro_usb_model(0x008A), "Mini Maestro 12");
}

/* ---- decoders ------------------------------------------------------------ */

static void test_decoders(void **state) {
  (void)state;
  uint16_t v = 0xBEEF;
  /* M12 reply: position 6000 */
  assert_int_equal(tn_maestro_decode_position((const uint8_t *)"\x70\x17", 2,
                                              &v),
                   0);
  assert_int_equal(v, 6000);
  /* M14 reply: protocol error */
  assert_int_equal(tn_maestro_decode_errors((const uint8_t *)"\x10\x00", 2,
                                            &v),
                   0);
  assert_int_equal(v, 0x0010);
  assert_string_equal(tn_maestro_error_name(4), "serial protocol error");
  /* M15 reply: not moving */
  int m = -1;
  assert_int_equal(tn_maestro_decode_moving((const uint8_t *)"\x00", 1, &m),
                   0);
  assert_int_equal(m, 0);
  assert_int_equal(tn_maestro_decode_moving((const uint8_t *)"\x01", 1, &m),
                   0);
  assert_int_equal(m, 1);
  /* short, long, impossible values; output untouched */
  v = 1234;
  assert_int_equal(tn_maestro_decode_position((const uint8_t *)"\x70", 1, &v),
                   TN_ESHORT);
  assert_int_equal(tn_maestro_decode_position((const uint8_t *)"", 0, &v),
                   TN_ESHORT);
  assert_int_equal(
      tn_maestro_decode_position((const uint8_t *)"\x70\x17\x00", 3, &v),
      TN_ELONG);
  assert_int_equal(tn_maestro_decode_position((const uint8_t *)"\x00\x40", 2,
                                              &v),
                   TN_EPROTO); /* 16384 */
  assert_int_equal(tn_maestro_decode_position((const uint8_t *)"\xFF\x3F", 2,
                                              &v),
                   0);
  assert_int_equal(v, 16383);
  v = 1234;
  assert_int_equal(tn_maestro_decode_errors((const uint8_t *)"\x00\x02", 2,
                                            &v),
                   TN_EPROTO); /* bit 9 */
  assert_int_equal(tn_maestro_decode_errors((const uint8_t *)"\x10", 1, &v),
                   TN_ESHORT);
  assert_int_equal(
      tn_maestro_decode_errors((const uint8_t *)"\x10\x00\x00", 3, &v),
      TN_ELONG);
  assert_int_equal(v, 1234);
  assert_int_equal(tn_maestro_decode_moving((const uint8_t *)"\x02", 1, &m),
                   TN_EPROTO);
  assert_int_equal(tn_maestro_decode_moving((const uint8_t *)"\x00\x00", 2,
                                            &m),
                   TN_ELONG);
  assert_int_equal(tn_maestro_decode_moving((const uint8_t *)"", 0, &m),
                   TN_ESHORT);
}

static void test_error_bits(void **state) {
  (void)state;
  static const char *const names[9] = {
      "serial signal error",     "serial overrun error",
      "serial RX buffer full",   "serial CRC error",
      "serial protocol error",   "serial timeout error",
      "script stack error",      "script call stack error",
      "script program counter error"};
  for (int bit = 0; bit < 9; bit++) {
    uint8_t rx[2] = {(uint8_t)((1u << bit) & 0xFF),
                     (uint8_t)((1u << bit) >> 8)};
    uint16_t v = 0;
    assert_int_equal(tn_maestro_decode_errors(rx, 2, &v), 0);
    assert_int_equal(v, 1u << bit);
    assert_string_equal(tn_maestro_error_name(bit), names[bit]);
  }
  for (int bit = 9; bit < 16; bit++) {
    uint8_t rx[2] = {0, (uint8_t)((1u << bit) >> 8)};
    uint16_t v = 0;
    assert_int_equal(tn_maestro_decode_errors(rx, 2, &v), TN_EPROTO);
    assert_null(tn_maestro_error_name(bit));
  }
  assert_null(tn_maestro_error_name(-1));
}

static void test_usb_decoders(void **state) {
  (void)state;
  uint8_t var[140] = {0};
  var[2] = 0x08; /* errors: serial CRC error */
  /* servo 1 record at 98 + 7: position 6000, target 6400, speed 140, acc 4 */
  const uint8_t rec[7] = {0x70, 0x17, 0x00, 0x19, 0x8C, 0x00, 0x04};
  memcpy(var + 98 + 7, rec, 7);
  tn_maestro_servo s;
  assert_int_equal(tn_maestro_usb_decode_servo(var, 140, 1, 1, &s), 0);
  assert_int_equal(s.position_qus, 6000);
  assert_int_equal(s.target_qus, 6400);
  assert_int_equal(s.speed, 140);
  assert_int_equal(s.accel, 4);
  assert_int_equal(tn_maestro_usb_decode_servo(var, 139, 1, 5, &s), TN_ESHORT);
  uint16_t e;
  assert_int_equal(tn_maestro_usb_decode_errors(var, 140, 1, &e), 0);
  assert_int_equal(e, 0x0008);
  assert_int_equal(tn_maestro_usb_decode_errors(var, 97, 1, &e), TN_ESHORT);
  assert_int_equal(tn_maestro_usb_decode_errors(var, 8, 0, &e), 0);
  /* Mini servo settings: records from offset 0 */
  assert_int_equal(tn_maestro_usb_decode_servo(rec, 7, 0, 0, &s), 0);
  assert_int_equal(s.target_qus, 6400);
  assert_int_equal(tn_maestro_usb_decode_servo(rec, 7, 0, 1, &s), TN_ESHORT);
}

/* ---- the driver over a pty ----------------------------------------------- */

typedef enum fault {
  F_NONE,
  F_SILENT,
  F_SHORT,
  F_LONG,
  F_BADPOS,
} fault;

typedef struct fake_maestro {
  int device; /* Pololu device number it answers to */
  int crc;
  uint16_t target[24];
  uint16_t errors;
  int moving;
  fault f;
  int frames;
  int crc_errors;
} fake_maestro;

/* The Maestro's side: parse one packet from the start of rx. */
static size_t maestro_side(void *user, const uint8_t *rx, size_t n,
                           uint8_t *tx, size_t cap, size_t *tx_len) {
  fake_maestro *m = user;
  if (rx[0] == 0xFF) { /* Mini SSC: no CRC */
    if (n < 3)
      return 0;
    m->target[rx[1] % 24] = (uint16_t)(4 * (1500 + (rx[2] - 127) * 476.25 / 127));
    m->frames++;
    return 3;
  }
  size_t hdr = rx[0] == 0xAA ? 2 : 0;
  if (n < hdr + 1)
    return 0;
  uint8_t cmd = (uint8_t)(rx[hdr] | 0x80);
  size_t data;
  switch (cmd) {
  case 0x84:
  case 0x87:
  case 0x89:
    data = 3;
    break;
  case 0x90:
    data = 1;
    break;
  case 0x9F:
    if (n < hdr + 2)
      return 0;
    data = 2 + 2 * (size_t)rx[hdr + 1];
    break;
  default:
    data = 0;
  }
  size_t len = hdr + 1 + data + (m->crc ? 1 : 0);
  if (n < len)
    return 0;
  m->frames++;
  if (m->crc && tn_maestro_crc7(rx, len - 1) != rx[len - 1]) {
    m->crc_errors++;
    m->errors |= 1u << 3;
    return len;
  }
  if (hdr && rx[1] != m->device)
    return len; /* another device's packet: silently ignored */
  const uint8_t *d = rx + hdr + 1;
  uint8_t out[4];
  size_t k = 0;
  switch (cmd) {
  case 0x84:
    m->target[d[0]] = (uint16_t)(d[1] | d[2] << 7);
    break;
  case 0x9F:
    for (int i = 0; i < d[0]; i++)
      m->target[d[1] + i] = (uint16_t)(d[2 + 2 * i] | d[3 + 2 * i] << 7);
    break;
  case 0x90: {
    uint16_t p = m->f == F_BADPOS ? 0xFFFF : m->target[d[0]];
    out[k++] = (uint8_t)(p & 0xFF);
    out[k++] = (uint8_t)(p >> 8);
    break;
  }
  case 0xA1:
    out[k++] = (uint8_t)(m->errors & 0xFF);
    out[k++] = (uint8_t)(m->errors >> 8);
    m->errors = 0;
    break;
  case 0x93:
    out[k++] = (uint8_t)m->moving;
    break;
  case 0xA2:
    for (int i = 0; i < 24; i++)
      m->target[i] = 0;
    break;
  default:
    break;
  }
  if (k && m->f != F_SILENT && k <= cap) {
    if (m->f == F_SHORT)
      k = 1;
    if (m->f == F_LONG)
      out[k++] = 0x00;
    memcpy(tx, out, k);
    *tx_len = k;
  }
  return len;
}

typedef struct rigdev {
  tn_hwtest_pty *pty;
  fake_maestro fake;
  tn_hw_option opts[8];
  tn_hw_device_config cfg;
  tn_dev *dev;
} rigdev;

/* 1000 qus per radian, zero at 6000 (1500 us), limits 4000..8000. */
static const tn_dev_channel chans[3] = {
    {.id = 0, .zero = 6000, .units_per_rad = 1000, .min = 4000, .max = 8000},
    {.id = 1, .zero = 6000, .units_per_rad = -1000, .min = 4000, .max = 8000},
    {.id = 2, .zero = 6000, .units_per_rad = 1000, .min = 4000, .max = 8000},
};

static rigdev *rig_open(const char *const *kv, int n_chan) {
  rigdev *r = calloc(1, sizeof *r);
  assert_non_null(r);
  r->pty = tn_hwtest_pty_open(115200);
  assert_non_null(r->pty);
  r->fake.device = 12;
  int n = 0, margin = 0;
  for (; kv && kv[2 * n]; n++) {
    r->opts[n].key = kv[2 * n];
    r->opts[n].value = kv[2 * n + 1];
    if (!strcmp(kv[2 * n], "crc"))
      r->fake.crc = atoi(kv[2 * n + 1]);
    margin |= !strcmp(kv[2 * n], "timeout_ms");
  }
  /* The reply margin: 3 ms by default is for a wire; this device is a
   * thread that a loaded machine may keep waiting longer. */
  if (!margin)
    r->opts[n++] = (tn_hw_option){"timeout_ms", "40"};
  r->cfg = (tn_hw_device_config){.name = "arms",
                                 .driver = "maestro",
                                 .uri = r->pty->uri,
                                 .options = r->opts,
                                 .n_options = n};
  assert_int_equal(tn_hwtest_responder_start(r->pty, maestro_side, &r->fake),
                   0);
  char msg[256];
  int rc = tn_dev_open(&r->cfg, chans, n_chan, &r->dev, msg, sizeof msg);
  if (rc)
    fprintf(stderr, "open: %s\n", msg);
  assert_int_equal(rc, 0);
  return r;
}

static void rig_close(rigdev *r) {
  tn_dev_close(r->dev);
  tn_hwtest_pty_close(r->pty);
  free(r);
}

static void expect_wire(rigdev *r, const char *hex) {
  uint8_t want[256], got[256];
  int wn = tn_hwtest_hex(hex, want, sizeof want);
  size_t n = tn_hwtest_wait_received(r->pty, (size_t)wn, 2000);
  tn_hwtest_received(r->pty, got, sizeof got);
  if (n != (size_t)wn) {
    fprintf(stderr, "device got %zu bytes, expected %d (%s)\n", n, wn, hex);
    fail();
  }
  assert_memory_equal(got, want, (size_t)wn);
  tn_hwtest_received_clear(r->pty);
}

static void test_driver_targets_compact(void **state) {
  (void)state;
  rigdev *r = rig_open(NULL, 3);
  assert_true(tn_dev_caps(r->dev) & TN_DEV_CAP_READ_POS);
  assert_false(tn_dev_caps(r->dev) & TN_DEV_CAP_BATCH); /* model unknown */
  const double a[3] = {0.5, 0.25, 0.0};
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, a, 3, 0), 0);
  /* 6500 = 50*128 + 100; ch1 reversed: 5750 = 44*128 + 118; ch2 6000 */
  expect_wire(r, "84 00 64 32 84 01 76 2C 84 02 70 2E");
  /* clamped at the device-side limits whatever the angle */
  const double big[2] = {10.0, 10.0};
  const int idx[2] = {0, 1};
  assert_int_equal(tn_dev_write_targets(r->dev, idx, big, 2, 0), 0);
  expect_wire(r, "84 00 40 3E 84 01 20 1F"); /* 8000, 4000 */
  tn_dev_stats st;
  tn_dev_stats_get(r->dev, &st);
  assert_int_equal(st.err[TN_DEV_ERR_CLAMPED], 2);
  assert_int_equal(st.frames_tx, 5);
  /* read back what the device holds: 8000 -> +2 rad, 4000 on the reversed
   * channel -> +2 rad, 6000 -> 0 */
  double pos[3] = {0};
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 3), 0);
  expect_wire(r, "90 00 90 01 90 02");
  assert_true(fabs(pos[0] - 2.0) < 1e-12);
  assert_true(fabs(pos[1] - 2.0) < 1e-12);
  assert_true(fabs(pos[2]) < 1e-12);
  /* non-finite angles never reach the wire */
  const double bad[1] = {NAN};
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, bad, 1, 0), TN_EINVAL);
  const int oob[1] = {3};
  assert_int_equal(tn_dev_write_targets(r->dev, oob, a, 1, 0), TN_EINVAL);
  rig_close(r);
}

static void test_driver_batch_pololu_crc(void **state) {
  (void)state;
  const char *const kv[] = {"model", "mini12", "protocol", "pololu",
                            "crc",   "1",      NULL};
  rigdev *r = rig_open(kv, 3);
  assert_true(tn_dev_caps(r->dev) & TN_DEV_CAP_BATCH);
  const double a[3] = {-2.0, 0.0, 2.0};
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, a, 3, 0), 0);
  /* M11's body in Pololu framing for device 12, with its CRC */
  uint8_t f[16];
  const uint16_t t[3] = {4000, 6000, 8000};
  tn_maestro_framing pf = {TN_MAESTRO_POLOLU, 12, 1};
  int n = tn_maestro_set_multiple(&pf, 0, t, 3, f, sizeof f);
  assert_int_equal(n, 12);
  assert_int_equal(f[0], 0xAA);
  assert_int_equal(f[1], 0x0C);
  assert_int_equal(f[2], 0x1F);
  assert_int_equal(f[11], tn_maestro_crc7(f, 11));
  char hex[64] = "";
  for (int i = 0; i < n; i++)
    snprintf(hex + 3 * i, sizeof hex - 3 * (size_t)i, "%02X ", f[i]);
  expect_wire(r, hex);
  assert_int_equal(r->fake.crc_errors, 0);
  assert_int_equal(r->fake.target[2], 8000);
  /* wire budget for 3 channels: one 9F frame, 3 + 2 + 6 + CRC = 12 bytes;
   * read-back adds 3 x (AA 0C 10 ch CRC) and 3 x 2 reply bytes */
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(r->dev, 3, 0, &w), 0);
  assert_int_equal(w.tx_bytes, 12);
  assert_int_equal(w.frames, 1);
  assert_int_equal(w.rx_bytes, 0);
  assert_int_equal(tn_dev_wire_get(r->dev, 3, TN_DEV_WIRE_READBACK, &w), 0);
  assert_int_equal(w.tx_bytes, 12 + 15);
  assert_int_equal(w.rx_bytes, 6);
  assert_int_equal(w.replies, 3);
  /* status through the Pololu protocol */
  r->fake.errors = 0x0020;
  r->fake.moving = 1;
  tn_dev_status s;
  assert_int_equal(tn_dev_read_status(r->dev, -1, &s), 0);
  assert_int_equal(s.error_bits, 0x0020);
  assert_int_equal(s.moving, 1);
  char text[128];
  tn_dev_error_bits_describe(r->dev, 0x0028, text, sizeof text);
  assert_string_equal(text, "serial CRC error, serial timeout error");
  tn_dev_stats st;
  tn_dev_stats_get(r->dev, &st);
  assert_int_equal(st.err[TN_DEV_ERR_DEVICE], 1);
  assert_int_equal(st.last_error_bits, 0x0020);
  rig_close(r);
}

static void test_driver_budget_matches_guide(void **state) {
  (void)state;
  /* maestro.md section 5, every cell: N servos as individual compact Set
   * Targets, compact 9F and Pololu 9F, bytes and ms at 115200 8N1. */
  static const struct {
    int n;
    size_t bytes[3];
    double ms[3];
  } table[] = {
      {6, {24, 15, 17}, {2.08, 1.30, 1.48}},
      {12, {48, 27, 29}, {4.17, 2.34, 2.52}},
      {24, {96, 51, 53}, {8.33, 4.43, 4.60}},
  };
  const char *const individual[] = {NULL};
  const char *const compact9f[] = {"model", "mini24", NULL};
  const char *const pololu9f[] = {"model", "mini24", "protocol", "pololu",
                                  NULL};
  const char *const *cfgs[3] = {individual, compact9f, pololu9f};
  for (int c = 0; c < 3; c++) {
    rigdev *r = rig_open(cfgs[c][0] ? cfgs[c] : NULL, 1);
    for (int row = 0; row < 3; row++) {
      tn_dev_wire w;
      assert_int_equal(tn_dev_wire_get(r->dev, table[row].n, 0, &w), 0);
      if (w.tx_bytes != table[row].bytes[c])
        fprintf(stderr, "N=%d column %d: %zu bytes\n", table[row].n, c,
                w.tx_bytes);
      assert_int_equal(w.tx_bytes, table[row].bytes[c]);
      double ms = (double)tn_dev_wire_time_ns(r->dev, &w) / 1e6;
      assert_true(fabs(ms - table[row].ms[c]) < 0.006);
    }
    rig_close(r);
  }
}

static void test_driver_speed_accel_home_torque(void **state) {
  (void)state;
  rigdev *r = rig_open(NULL, 1);
  /* 1.4 rad/s x 1000 qus/rad = 1400 qus/s = 14 per 10 ms */
  assert_int_equal(tn_dev_set_speed(r->dev, 0, 1.4), 0);
  expect_wire(r, "87 00 0E 00");
  /* 5 rad/s^2 x 1000 = 5000 qus/s^2 x 0.01 s x 0.08 s = 4 (M10's unit) */
  assert_int_equal(tn_dev_set_accel(r->dev, 0, 5.0), 0);
  expect_wire(r, "89 00 04 00");
  /* 0 = unlimited; a tiny non-zero limit is the smallest limit, not 0 */
  assert_int_equal(tn_dev_set_speed(r->dev, -1, 1e-9), 0);
  expect_wire(r, "87 00 01 00");
  assert_int_equal(tn_dev_set_speed(r->dev, 0, 0), 0);
  expect_wire(r, "87 00 00 00");
  assert_int_equal(tn_dev_set_speed(r->dev, 0, -1), TN_EINVAL);
  assert_int_equal(tn_dev_go_home(r->dev), 0);
  expect_wire(r, "A2");
  assert_int_equal(tn_dev_set_torque(r->dev, -1, 0), 0);
  expect_wire(r, "84 00 00 00");
  const double a[1] = {0.5};
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, a, 1, 0), 0);
  expect_wire(r, "84 00 64 32");
  assert_int_equal(tn_dev_set_torque(r->dev, 0, 0), 0);
  assert_int_equal(tn_dev_set_torque(r->dev, 0, 1), 0);
  expect_wire(r, "84 00 00 00 84 00 64 32");
  assert_int_equal(tn_dev_arm_watchdog(r->dev, TN_NS_PER_S), TN_ENOTSUP);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(r->dev, -1, &info), 0);
  expect_wire(r, "A1");
  assert_string_equal(info.model, "Pololu Maestro");
  rig_close(r);
}

static void test_driver_minissc(void **state) {
  (void)state;
  const char *const kv[] = {"protocol", "minissc", "minissc_offset", "8",
                            NULL};
  rigdev *r = rig_open(kv, 2);
  const double a[2] = {0.0, 0.0};
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, a, 2, 0), 0);
  expect_wire(r, "FF 08 7F FF 09 7F"); /* M6 at servo 0 + offset 8 */
  /* read-back still works: the other commands go in Compact form */
  double pos[1];
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 1), 0);
  expect_wire(r, "90 00");
  rig_close(r);
}

static void test_driver_faults(void **state) {
  (void)state;
  const char *const kv[] = {"timeout_ms", "40", NULL};
  rigdev *r = rig_open(kv, 2);
  double pos[2];
  tn_dev_stats st;
  /* silent device: a timeout inside the configured deadline, not a hang */
  r->fake.f = F_SILENT;
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 1), TN_ETIMEOUT);
  tn_ns dt = tn_clock_now() - t0;
  assert_true(dt >= 39 * TN_NS_PER_MS);
  assert_true(dt < 40 * TN_NS_PER_MS + 500 * TN_NS_PER_MS);
  /* 40 ms margin + 4 bytes of wire (0.35 ms) at 115200 */
  assert_non_null(strstr(tn_dev_errmsg(r->dev), "no reply within 40.3 ms"));
  /* short reply */
  r->fake.f = F_SHORT;
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 1), TN_ESHORT);
  /* long reply */
  r->fake.f = F_LONG;
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 1), TN_ELONG);
  /* a position no Maestro reports */
  r->fake.f = F_BADPOS;
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 1), TN_EPROTO);
  r->fake.f = F_NONE;
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 2), 0);
  tn_dev_stats_get(r->dev, &st);
  assert_int_equal(st.err[TN_DEV_ERR_TIMEOUT], 1);
  assert_int_equal(st.err[TN_DEV_ERR_SHORT], 1);
  assert_int_equal(st.err[TN_DEV_ERR_LONG], 1);
  assert_int_equal(st.err[TN_DEV_ERR_PROTO], 1);
  assert_int_equal(st.replies, 2);
  assert_string_equal(tn_dev_err_kind_name(TN_DEV_ERR_LONG), "long");
  /* unplugged: reported as gone, quickly */
  tn_hwtest_pty_hangup(r->pty);
  const double a[2] = {0, 0};
  t0 = tn_clock_now();
  assert_int_equal(tn_dev_write_targets(r->dev, NULL, a, 2, 0), TN_EGONE);
  assert_int_equal(tn_dev_read_positions(r->dev, NULL, pos, 1), TN_EGONE);
  assert_true(tn_clock_now() - t0 < 500 * TN_NS_PER_MS);
  tn_dev_stats_get(r->dev, &st);
  assert_int_equal(st.err[TN_DEV_ERR_GONE], 2);
  rig_close(r);
}

static void test_open_errors(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_dev *d = NULL;
  char msg[256];
  tn_hw_option o[2] = {{"model", "micro6"}, {"protocol", "ascii"}};
  tn_hw_device_config cfg = {.name = "arms", .driver = "maestro",
                             .uri = p->uri, .options = o, .n_options = 1};
  tn_dev_channel c = {.id = 7, .zero = 6000, .units_per_rad = 1000,
                      .min = 4000, .max = 8000};
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_EINVAL);
  assert_null(d);
  assert_non_null(strstr(msg, "Micro Maestro 6 has channels 0..5"));
  cfg.options = o + 1;
  c.id = 0;
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "protocol"));
  tn_hw_option unk = {"baud", "9600"};
  cfg.options = &unk;
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "unknown option 'baud' for driver maestro"));
  cfg.n_options = 0;
  c.units_per_rad = 0;
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_EINVAL);
  assert_non_null(strstr(msg, "units_per_rad"));
  c.units_per_rad = 1000;
  c.id = 24;
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_EINVAL);
  c.id = 0;
  cfg.driver = "nosuch";
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_ENOENT);
  assert_string_equal(msg, "unknown driver 'nosuch'");
  cfg.driver = "maestro";
  cfg.uri = "serial:/dev/tendon-no-such-port";
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), TN_ENOENT);
  assert_string_equal(msg,
                      "open /dev/tendon-no-such-port: No such file or directory");
  /* the port is still free afterwards: every failed open closed it */
  cfg.uri = p->uri;
  assert_int_equal(tn_dev_open(&cfg, &c, 1, &d, msg, sizeof msg), 0);
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

static void test_calibration(void **state) {
  (void)state;
  tn_dev_channel c = {.id = 0, .zero = 6000, .units_per_rad = -1000.4,
                      .min = 3999.5, .max = 8000.5};
  long u;
  assert_int_equal(tn_dev_channel_encode(&c, 0.0, &u), 0);
  assert_int_equal(u, 6000);
  assert_int_equal(tn_dev_channel_encode(&c, 1.0, &u), 0);
  assert_int_equal(u, 5000); /* 6000 - 1000.4 = 4999.6 -> 5000 */
  assert_int_equal(tn_dev_channel_encode(&c, -3.0, &u), 1);
  assert_int_equal(u, 8000); /* floor(max) */
  assert_int_equal(tn_dev_channel_encode(&c, 3.0, &u), 1);
  assert_int_equal(u, 4000); /* ceil(min) */
  assert_int_equal(tn_dev_channel_encode(&c, 1e300, &u), 1);
  assert_int_equal(u, 4000);
  u = 77;
  assert_int_equal(tn_dev_channel_encode(&c, INFINITY, &u), TN_EINVAL);
  assert_int_equal(tn_dev_channel_encode(&c, NAN, &u), TN_EINVAL);
  assert_int_equal(u, 77);
  assert_true(fabs(tn_dev_channel_decode(&c, 4999.6) - 1.0) < 1e-12);
}


/* ---- the native USB path, over a fake control-transfer link ------------ */

typedef struct fake_usb {
  uint8_t setups[32][8];
  int n;
  int gone;
  uint16_t pos[24];
  uint16_t errors;
} fake_usb;
static fake_usb usb_state;

static int fusb_open(tn_link *l, const tn_link_uri *uri,
                     const tn_line_settings *line, tn_ns deadline) {
  return 0;
}
static void fusb_close(tn_link *l) {}
static int fusb_control(tn_link *l, const tn_link_setup *c, uint8_t *data,
                        tn_ns deadline) {
  fake_usb *f = &usb_state;
  if (f->gone)
    return tn_link_fail(l, TN_EGONE, 0, "usb: unplugged");
  if (f->n < 32)
    tn_maestro_usb_setup_bytes(c, f->setups[f->n++]);
  if (c->request == TN_MAESTRO_REQ_GET_VARIABLES) {
    memset(data, 0, c->length);
    data[2] = (uint8_t)(f->errors & 0xFF);
    data[3] = (uint8_t)(f->errors >> 8);
    for (int i = 0; c->length >= 140 && i < 6; i++) {
      data[98 + 7 * i] = (uint8_t)(f->pos[i] & 0xFF);
      data[99 + 7 * i] = (uint8_t)(f->pos[i] >> 8);
    }
    return c->length;
  }
  if (c->request == TN_MAESTRO_REQ_GET_SERVO_SETTINGS) {
    memset(data, 0, c->length);
    for (int i = 0; i < c->length / 7; i++) {
      data[7 * i] = (uint8_t)(f->pos[i] & 0xFF);
      data[7 * i + 1] = (uint8_t)(f->pos[i] >> 8);
    }
    return c->length;
  }
  return 0;
}
static const tn_link_ops fake_usb_ops = {
    .scheme = "usb",
    .description = "fake Maestro USB interface",
    .caps = TN_LINK_CAP_CONTROL,
    .open = fusb_open,
    .close = fusb_close,
    .control = fusb_control,
};

static tn_dev *usb_open(const char *uri, int n_ch) {
  memset(&usb_state, 0, sizeof usb_state);
  static tn_hw_device_config cfg;
  cfg = (tn_hw_device_config){.name = "usb", .driver = "maestro", .uri = uri};
  tn_link *l = NULL;
  assert_int_equal(tn_link_open_with(&fake_usb_ops, uri, NULL, 100, &l, NULL),
                   0);
  tn_dev *d = NULL;
  char msg[200];
  int rc = tn_dev_open_on(&cfg, l, chans, n_ch, &d, msg, sizeof msg);
  if (rc)
    fprintf(stderr, "%s\n", msg);
  assert_int_equal(rc, 0);
  return d;
}

static void expect_setup(int i, const char *hex) {
  assert_true(usb_state.n > i);
  expect_bytes(usb_state.setups[i], 8, hex);
}

static void test_driver_usb_micro(void **state) {
  (void)state;
  tn_dev *d = usb_open("usb:1ffb:0089", 3);
  assert_true(tn_dev_caps(d) & TN_DEV_CAP_WATCHDOG);
  assert_false(tn_dev_caps(d) & TN_DEV_CAP_BATCH);
  const double a[1] = {0.5};
  assert_int_equal(tn_dev_write_targets(d, NULL, a, 1, 0), 0);
  expect_setup(0, "40 85 64 19 00 00 00 00"); /* 6500 on channel 0 */
  assert_int_equal(tn_dev_set_speed(d, 0, 1.4), 0);
  expect_setup(1, "40 84 0E 00 00 00 00 00");
  assert_int_equal(tn_dev_set_accel(d, 0, 5.0), 0);
  expect_setup(2, "40 84 04 00 80 00 00 00");
  usb_state.pos[0] = 6500;
  usb_state.pos[1] = 5000;
  double pos[3];
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), 0);
  expect_setup(3, "C0 83 00 00 00 00 8C 00");
  assert_true(fabs(pos[0] - 0.5) < 1e-12);
  assert_true(fabs(pos[1] - 1.0) < 1e-12); /* reversed channel */
  assert_true(isnan(pos[2]));              /* channel 2 off: position 0 */
  usb_state.errors = 0x0020;
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(d, -1, &st), 0);
  assert_int_equal(st.error_bits, 0x0020);
  /* watchdog: serial timeout 1 s = 100 x 10 ms, then REINITIALIZE */
  assert_int_equal(tn_dev_arm_watchdog(d, TN_NS_PER_S), 0);
  expect_setup(5, "40 82 64 00 06 02 00 00");
  expect_setup(6, "40 90 00 00 00 00 00 00");
  assert_int_equal(tn_dev_go_home(d), TN_ENOTSUP);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(d, -1, &info), 0);
  assert_string_equal(info.model, "Micro Maestro 6");
  usb_state.gone = 1;
  assert_int_equal(tn_dev_write_targets(d, NULL, a, 1, 0), TN_EGONE);
  tn_dev_stats s;
  tn_dev_stats_get(d, &s);
  assert_int_equal(s.err[TN_DEV_ERR_GONE], 1);
  tn_dev_close(d);
}

static void test_driver_usb_mini(void **state) {
  (void)state;
  tn_dev *d = usb_open("usb:1ffb:008a", 2);
  usb_state.pos[1] = 7000;
  double pos[1];
  const int idx[1] = {1};
  assert_int_equal(tn_dev_read_positions(d, idx, pos, 1), 0);
  expect_setup(0, "C0 87 00 00 00 00 54 00"); /* 12 x 7 bytes */
  assert_true(fabs(pos[0] + 1.0) < 1e-12);
  /* 2 channels, one SET_TARGET setup packet each */
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(d, 2, 0, &w), 0);
  assert_int_equal(w.frames, 2);
  tn_dev_close(d);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_vectors_serial),
      cmocka_unit_test(test_crc7),
      cmocka_unit_test(test_encoder_limits),
      cmocka_unit_test(test_vectors_usb),
      cmocka_unit_test(test_decoders),
      cmocka_unit_test(test_error_bits),
      cmocka_unit_test(test_usb_decoders),
      cmocka_unit_test(test_calibration),
      cmocka_unit_test(test_driver_targets_compact),
      cmocka_unit_test(test_driver_batch_pololu_crc),
      cmocka_unit_test(test_driver_budget_matches_guide),
      cmocka_unit_test(test_driver_speed_accel_home_torque),
      cmocka_unit_test(test_driver_minissc),
      cmocka_unit_test(test_driver_faults),
      cmocka_unit_test(test_open_errors),
      cmocka_unit_test(test_driver_usb_micro),
      cmocka_unit_test(test_driver_usb_mini),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
