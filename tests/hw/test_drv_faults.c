/* What the drivers make of bad replies and of what servos report
 * (issue 11, items 4 and 10), against devices played in this file over
 * ptys.
 *
 * Error kinds: every byte of a valid reply corrupted in turn, for each
 * protocol with a checksum (Dynamixel 2.0 and 1.0, Feetech, LX-16A), is
 * counted as a CRC error, never as a timeout, a short reply or another
 * servo's wrong id, whether the byte is in the header, the length, the
 * data or the checksum; a valid reply from another id is bad_id; the
 * first reply of a Sync Read damaged is CRC, not the second servo's reply
 * taken for the first. Maestro and SSC-32 replies carry no checksum: an
 * impossible value is "protocol".
 *
 * Device faults: an overload bit, a voltage error, a constant Alert flag
 * and torque found off each come out of tn_dev_faults_take as named bits
 * with the channel that carried them; bits that are about a command (a
 * Protocol 1.0 angle limit error) do not. */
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

/* ---- one canned reply, one byte corrupted ------------------------------- */

typedef struct canned {
  char proto; /* '2' dynamixel 2.0, '1' 1.0, 'f' feetech, 'l' lx16a,
                 'm' maestro, 's' ssc32 */
  uint8_t reply[64];
  size_t n;
  atomic_int flip;    /* byte index to corrupt, -1: none */
  uint8_t mask;       /* XORed into it */
  uint8_t reply2[64]; /* a second reply after the first (Sync Read) */
  size_t n2;
} canned;

/* A request is complete: the protocol's frame, a Maestro Get Position
 * (2 bytes), an SSC-32 line. Returns its length, 0 when incomplete. */
static size_t request_len(const canned *c, const uint8_t *rx, size_t n,
                          size_t *skip) {
  size_t off = 0, fl = 0;
  *skip = 0;
  switch (c->proto) {
  case '2':
    if (!tn_dxl2_frame_find(rx, n, &off, &fl))
      break;
    *skip = off;
    return fl;
  case '1':
  case 'f':
    if (!tn_ft_frame_find(rx, n, &off, &fl))
      break;
    *skip = off;
    return fl;
  case 'l':
    if (!tn_lx_frame_find(rx, n, &off, &fl))
      break;
    *skip = off;
    return fl;
  case 'm':
    return n >= 2 ? 2 : 0;
  default: {
    const uint8_t *cr = memchr(rx, '\r', n);
    return cr ? (size_t)(cr - rx) + 1 : 0;
  }
  }
  *skip = off;
  return 0;
}

static size_t canned_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                          size_t cap, size_t *tx_len) {
  canned *c = user;
  size_t skip;
  size_t len = request_len(c, rx, n, &skip);
  if (!len)
    return skip;
  memcpy(tx, c->reply, c->n);
  int k = atomic_load(&c->flip);
  if (k >= 0 && (size_t)k < c->n)
    tx[k] ^= c->mask;
  if (c->n2 && c->n + c->n2 <= cap)
    memcpy(tx + c->n, c->reply2, c->n2);
  *tx_len = c->n + c->n2;
  return skip + len;
}

typedef struct rig1 {
  tn_hwtest_pty *p;
  tn_hw_option o[2];
  tn_hw_device_config cfg;
  tn_dev *d;
} rig1;

static void rig_up(rig1 *r, canned *c, const char *driver,
                   const tn_hw_option *extra, const tn_dev_channel *ch,
                   int n_ch) {
  memset(r, 0, sizeof *r);
  r->p = tn_hwtest_pty_open(1000000);
  assert_non_null(r->p);
  assert_int_equal(tn_hwtest_responder_start(r->p, canned_side, c), 0);
  /* A margin for a loaded machine; a damaged reply still fails. */
  r->o[0] = (tn_hw_option){"timeout_ms", "20"};
  int no = 1;
  if (extra)
    r->o[no++] = *extra;
  r->cfg = (tn_hw_device_config){.name = "d",
                                 .driver = driver,
                                 .uri = r->p->uri,
                                 .options = r->o,
                                 .n_options = no};
  char msg[256];
  int rc = tn_dev_open(&r->cfg, ch, n_ch, &r->d, msg, sizeof msg);
  if (rc)
    fail_msg("open %s: %s", driver, msg);
}

static void rig_down(rig1 *r) {
  tn_dev_close(r->d);
  tn_hwtest_pty_close(r->p);
}

/* Read channel 0 once; the kind counted (exactly one), or -1 for none. */
static int counted_kind(tn_dev *d, int *rc_out) {
  tn_dev_stats a, b;
  tn_dev_stats_get(d, &a);
  double pos[2];
  *rc_out = tn_dev_read_positions(d, NULL, pos, 1);
  tn_dev_stats_get(d, &b);
  int kind = -1;
  for (int k = 0; k < TN_DEV_ERR_COUNT; k++) {
    uint64_t dk = b.err[k] - a.err[k];
    if (!dk)
      continue;
    if (dk != 1 || kind >= 0)
      fail_msg("more than one error counted (%s)", tn_dev_err_kind_name(k));
    kind = k;
  }
  return kind;
}

/* Every byte of c->reply corrupted in turn is counted as `kind`; the clean
 * reply reads. */
static void every_byte(const char *name, canned *c, const char *driver,
                       const tn_hw_option *extra, const tn_dev_channel *ch,
                       int kind) {
  rig1 r;
  rig_up(&r, c, driver, extra, ch, 1);
  int rc;
  atomic_store(&c->flip, -1);
  if (counted_kind(r.d, &rc) != -1 || rc != 0)
    fail_msg("%s: the clean reply fails: %s (%s)", name, tn_strerror(rc),
             tn_dev_errmsg(r.d));
  for (size_t i = 0; i < c->n; i++) {
    atomic_store(&c->flip, (int)i);
    int k = counted_kind(r.d, &rc);
    if (k != kind)
      fail_msg("%s: byte %zu of %zu corrupted: counted %s, want %s (%s)", name,
               i, c->n, tn_dev_err_kind_name(k), tn_dev_err_kind_name(kind),
               tn_dev_errmsg(r.d));
    assert_int_equal(tn_dev_err_kind_of(rc), kind);
  }
  rig_down(&r);
}

static int hex(const char *s, uint8_t *out) {
  int n = tn_hwtest_hex(s, out, 64);
  assert_true(n > 0);
  return n;
}

static const tn_dev_channel BUS1[2] = {{1, 2048, 651.9, -1e6, 1e6},
                                       {2, 2048, 651.9, -1e6, 1e6}};

static void test_checksum_protocols_count_crc(void **state) {
  (void)state;
  static canned c;
  /* D6: Present Position 166 from id 1 (the answer to a Sync Read of one
   * servo). Two masks: a low bit, and one that turns a byte into FF. */
  for (int m = 0; m < 2; m++) {
    memset(&c, 0, sizeof c);
    c.proto = '2';
    c.n = (size_t)hex("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0", c.reply);
    c.mask = m ? 0x5A : 0x01;
    every_byte("dynamixel 2.0", &c, "dynamixel", NULL, BUS1, TN_DEV_ERR_CRC);
  }
  /* P10: id 1's 2-byte read reply, answering a single Read (1.0). */
  memset(&c, 0, sizeof c);
  c.proto = '1';
  c.n = (size_t)hex("FF FF 01 04 00 00 80 7A", c.reply);
  c.mask = 0x01;
  const tn_hw_option p1 = {"protocol", "1"};
  every_byte("dynamixel 1.0", &c, "dynamixel", &p1, BUS1, TN_DEV_ERR_CRC);
  /* F3: position 1304 from id 1. */
  memset(&c, 0, sizeof c);
  c.proto = 'f';
  c.n = (size_t)hex("FF FF 01 04 00 18 05 DD", c.reply);
  c.mask = 0x01;
  every_byte("feetech", &c, "feetech", NULL, BUS1, TN_DEV_ERR_CRC);
  c.mask = 0x80;
  every_byte("feetech", &c, "feetech", NULL, BUS1, TN_DEV_ERR_CRC);
  /* L4: position 500 from id 1. */
  memset(&c, 0, sizeof c);
  c.proto = 'l';
  c.n = (size_t)hex("55 55 01 05 1C F4 01 E8", c.reply);
  c.mask = 0x01;
  const tn_dev_channel lx[1] = {{1, 500, 238.7, 0, 1000}};
  every_byte("lx16a", &c, "lx16a", NULL, lx, TN_DEV_ERR_CRC);
  c.mask = 0x40;
  every_byte("lx16a", &c, "lx16a", NULL, lx, TN_DEV_ERR_CRC);
}

/* A valid reply from another servo is bad_id, and nothing else. */
static void test_wrong_id_is_bad_id(void **state) {
  (void)state;
  static canned c;
  int rc;
  rig1 r;
  static const struct {
    char proto;
    const char *driver, *reply;
  } v[] = {
      /* D15: id 2's reply where id 1's was asked */
      {'2', "dynamixel", "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"},
      {'f', "feetech", "FF FF 02 04 00 18 05 DC"},
      {'l', "lx16a", "55 55 02 05 1C F4 01 E7"},
  };
  for (size_t i = 0; i < sizeof v / sizeof v[0]; i++) {
    memset(&c, 0, sizeof c);
    c.proto = v[i].proto;
    c.n = (size_t)hex(v[i].reply, c.reply);
    atomic_store(&c.flip, -1);
    const tn_dev_channel lx[1] = {{1, 500, 238.7, 0, 1000}};
    rig_up(&r, &c, v[i].driver, NULL, v[i].proto == 'l' ? lx : BUS1, 1);
    assert_int_equal(counted_kind(r.d, &rc), TN_DEV_ERR_BADID);
    assert_int_equal(rc, TN_EBADID);
    rig_down(&r);
  }
}

/* A Sync Read of ids 1 and 2 whose first reply is damaged: that is a CRC
 * error of id 1, not id 2's good reply taken for id 1's (a bad_id) — the
 * misreport a frame finder that resynchronises past the damage makes. */
static void test_sync_read_damaged_first_reply(void **state) {
  (void)state;
  static canned c;
  int rc;
  rig1 r;
  static const struct {
    char proto;
    const char *driver, *r1, *r2;
  } v[] = {
      {'2', "dynamixel", "FF FF FD 00 01 08 00 55 00 00 08 00 00 1C 38",
       "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"},
      {'f', "feetech", "FF FF 01 04 00 18 05 DD", "FF FF 02 04 00 18 05 DC"},
  };
  for (size_t i = 0; i < sizeof v / sizeof v[0]; i++) {
    for (int mask = 1; mask <= 3; mask++) {
      memset(&c, 0, sizeof c);
      c.proto = v[i].proto;
      c.n = (size_t)hex(v[i].r1, c.reply);
      c.n2 = (size_t)hex(v[i].r2, c.reply2);
      rig_up(&r, &c, v[i].driver, NULL, BUS1, 2);
      double pos[2];
      atomic_store(&c.flip, -1);
      assert_int_equal(tn_dev_read_positions(r.d, NULL, pos, 2), 0);
      /* A data byte; the checksum's last byte made FF (a possible frame
       * start inside the damaged frame); the header's first byte (no
       * frame at all before id 2's). */
      c.mask = mask == 2 ? (uint8_t)(c.reply[c.n - 1] ^ 0xFF) : 0x01;
      atomic_store(&c.flip, mask == 1   ? (int)c.n - 3
                            : mask == 2 ? (int)c.n - 1
                                        : 0);
      tn_dev_stats a, b;
      tn_dev_stats_get(r.d, &a);
      rc = tn_dev_read_positions(r.d, NULL, pos, 2);
      tn_dev_stats_get(r.d, &b);
      if (rc != TN_ECRC)
        fail_msg("%s mask %d: %s (%s)", v[i].driver, mask, tn_strerror(rc),
                 tn_dev_errmsg(r.d));
      assert_int_equal(b.err[TN_DEV_ERR_CRC] - a.err[TN_DEV_ERR_CRC], 1);
      assert_int_equal(b.err[TN_DEV_ERR_BADID], a.err[TN_DEV_ERR_BADID]);
      assert_non_null(strstr(tn_dev_errmsg(r.d), "id 1"));
      rig_down(&r);
    }
  }
}

/* No checksum: a corrupted Maestro position above the 14-bit range, an
 * SSC-32 QP byte under 500 us, are the only damage the driver can see,
 * and they count as protocol errors, not timeouts. */
static void test_unchecked_protocols_count_protocol(void **state) {
  (void)state;
  static canned c;
  int rc;
  rig1 r;
  memset(&c, 0, sizeof c);
  c.proto = 'm';
  c.n = (size_t)hex("70 17", c.reply); /* 6000 */
  c.mask = 0x40;                       /* high byte 0x57: 22384 */
  atomic_store(&c.flip, 1);
  const tn_dev_channel m[1] = {{0, 6000, 1000, 4000, 8000}};
  rig_up(&r, &c, "maestro", NULL, m, 1);
  assert_int_equal(counted_kind(r.d, &rc), TN_DEV_ERR_PROTO);
  rig_down(&r);
  memset(&c, 0, sizeof c);
  c.proto = 's';
  c.n = (size_t)hex("96", c.reply); /* 1500 us */
  c.mask = 0xB6;                    /* 0x20: 320 us */
  atomic_store(&c.flip, 0);
  const tn_dev_channel s[1] = {{0, 1500, 500, 900, 2100}};
  rig_up(&r, &c, "ssc32", NULL, s, 1);
  assert_int_equal(counted_kind(r.d, &rc), TN_DEV_ERR_PROTO);
  rig_down(&r);
}

/* ---- device faults: a small Dynamixel bus ------------------------------- */

typedef struct xbus {
  int proto;
  uint8_t table[4][160];
  atomic_int alert[4]; /* the Alert flag on every status packet */
  atomic_int p1err[4]; /* Protocol 1.0 error byte */
} xbus;

static void xstatus(xbus *b, uint8_t id, const uint8_t *data, size_t n,
                    uint8_t *tx, size_t cap, size_t *tx_len) {
  uint8_t p[64];
  int k;
  if (b->proto == 2) {
    p[0] = atomic_load(&b->alert[id]) ? TN_DXL2_ERR_ALERT : 0;
    memcpy(p + 1, data, n);
    k = tn_dxl2_encode(tx + *tx_len, cap - *tx_len, id, TN_DXL_INST_STATUS, p,
                       n + 1);
  } else {
    k = tn_dxl1_encode(tx + *tx_len, cap - *tx_len, id,
                       (uint8_t)atomic_load(&b->p1err[id]), data, n);
  }
  assert_true(k > 0);
  *tx_len += (size_t)k;
}

static size_t xbus_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                        size_t cap, size_t *tx_len) {
  xbus *b = user;
  size_t off, fl;
  int two = b->proto == 2;
  if (!(two ? tn_dxl2_frame_find(rx, n, &off, &fl)
            : tn_dxl1_frame_find(rx, n, &off, &fl)))
    return off;
  static tn_dxl_packet pk;
  if (two ? tn_dxl2_packet_decode(rx + off, fl, &pk)
          : tn_dxl1_packet_decode(rx + off, fl, &pk))
    return off + 1;
  const uint8_t *q = pk.params;
  switch (pk.inst) {
  case TN_DXL_INST_PING:
    if (pk.id >= 1 && pk.id <= 3)
      xstatus(b, pk.id, (const uint8_t[]){0x06, 0x04, 38}, two ? 3 : 0, tx, cap,
              tx_len);
    break;
  case TN_DXL_INST_READ: {
    unsigned a = two ? tn_dxl_get_u16(q) : q[0];
    unsigned l = two ? tn_dxl_get_u16(q + 2) : q[1];
    if (pk.id >= 1 && pk.id <= 3 && a + l <= 160)
      xstatus(b, pk.id, b->table[pk.id] + a, l, tx, cap, tx_len);
    break;
  }
  case TN_DXL_INST_SYNC_WRITE: {
    unsigned a = two ? tn_dxl_get_u16(q) : q[0];
    unsigned l = two ? tn_dxl_get_u16(q + 2) : q[1];
    for (size_t i = two ? 4 : 2; i + 1 + l <= pk.n_params; i += 1 + l)
      if (q[i] >= 1 && q[i] <= 3 && a + l <= 160)
        memcpy(b->table[q[i]] + a, q + i + 1, l);
    break;
  }
  case TN_DXL_INST_SYNC_READ: {
    unsigned a = tn_dxl_get_u16(q), l = tn_dxl_get_u16(q + 2);
    for (size_t i = 4; i < pk.n_params; i++)
      if (q[i] >= 1 && q[i] <= 3 && a + l <= 160)
        xstatus(b, q[i], b->table[q[i]] + a, l, tx, cap, tx_len);
    break;
  }
  default:
    break;
  }
  return off + fl;
}

static const tn_dev_channel X3[3] = {{1, 2048, 651.9, 0, 4095},
                                     {2, 2048, 651.9, 0, 4095},
                                     {3, 2048, 651.9, 0, 4095}};

static tn_dev *xbus_open(xbus *b, int proto, tn_hwtest_pty **pp,
                         tn_hw_device_config *cfg, tn_hw_option *o) {
  memset(b, 0, sizeof *b);
  b->proto = proto;
  tn_hwtest_pty *p = tn_hwtest_pty_open(1000000);
  assert_non_null(p);
  assert_int_equal(tn_hwtest_responder_start(p, xbus_side, b), 0);
  o[0] = (tn_hw_option){"timeout_ms", "40"};
  o[1] = (tn_hw_option){"protocol", proto == 2 ? "2" : "1"};
  *cfg = (tn_hw_device_config){.name = "arm",
                               .driver = "dynamixel",
                               .uri = p->uri,
                               .options = o,
                               .n_options = 2};
  tn_dev *d = NULL;
  char msg[256];
  if (tn_dev_open(cfg, X3, 3, &d, msg, sizeof msg))
    fail_msg("open: %s", msg);
  *pp = p;
  return d;
}

static void expect_faults(tn_dev *d, uint32_t bits, int ch, const char *names) {
  int got_ch = -2;
  uint32_t got = tn_dev_faults_take(d, &got_ch);
  char text[256];
  tn_dev_error_bits_describe(d, got, text, sizeof text);
  if (got != bits || got_ch != ch || strcmp(text, names))
    fail_msg("faults 0x%x '%s' on channel %d, want 0x%x '%s' on %d", got, text,
             got_ch, bits, names, ch);
  /* Taken: the next call has none. */
  assert_int_equal(tn_dev_faults_take(d, &got_ch), 0);
  assert_int_equal(got_ch, -1);
}

static void test_dynamixel_x_faults(void **state) {
  (void)state;
  xbus b;
  tn_hwtest_pty *p;
  tn_hw_device_config cfg;
  tn_hw_option o[2];
  tn_dev *d = xbus_open(&b, 2, &p, &cfg, o);
  tn_dev_status st;
  double pos[3];
  assert_int_equal(tn_dev_set_torque(d, -1, 1), 0);
  /* Nothing wrong: no faults, torque holding. */
  assert_int_equal(tn_dev_read_status(d, 1, &st), 0);
  assert_int_equal(st.torque, 1);
  assert_int_equal(tn_dev_faults_take(d, NULL), 0);
  /* An overload latched on servo 2: Hardware Error Status and the Alert
   * flag, and (its Shutdown mask) torque off. */
  b.table[2][TN_DXL_X_HARDWARE_ERROR_STATUS] = TN_DXL_HWERR_OVERLOAD;
  atomic_store(&b.alert[2], 1);
  b.table[2][TN_DXL_X_TORQUE_ENABLE] = 0;
  assert_int_equal(tn_dev_read_status(d, 1, &st), 0);
  assert_int_equal(st.torque, 0);
  expect_faults(d, TN_DXL_HWERR_OVERLOAD | 0x80 | TN_DEV_FAULT_TORQUE_OFF, 1,
                "overload, alert, torque off (reset, brown-out or shutdown)");
  /* The Alert flag alone on every status packet of servo 3 (a latched
   * error nobody read yet): seen on an ordinary position read. */
  atomic_store(&b.alert[2], 0);
  b.table[2][TN_DXL_X_HARDWARE_ERROR_STATUS] = 0;
  b.table[2][TN_DXL_X_TORQUE_ENABLE] = 1;
  atomic_store(&b.alert[3], 1);
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), 0);
  expect_faults(d, 0x80, 2, "alert");
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), 0);
  expect_faults(d, 0x80, 2, "alert"); /* constant: every time */
  atomic_store(&b.alert[3], 0);
  /* An input voltage error on servo 1. */
  b.table[1][TN_DXL_X_HARDWARE_ERROR_STATUS] = TN_DXL_HWERR_INPUT_VOLTAGE;
  assert_int_equal(tn_dev_read_status(d, 0, &st), 0);
  expect_faults(d, TN_DXL_HWERR_INPUT_VOLTAGE, 0, "input voltage");
  b.table[1][TN_DXL_X_HARDWARE_ERROR_STATUS] = 0;
  /* A brown-out reset servo 3: its RAM is back to power-up, torque off. */
  memset(b.table[3], 0, sizeof b.table[3]);
  assert_int_equal(tn_dev_read_status(d, 2, &st), 0);
  expect_faults(d, TN_DEV_FAULT_TORQUE_OFF, 2,
                "torque off (reset, brown-out or shutdown)");
  /* Torque off asked by the host is not a fault. */
  assert_int_equal(tn_dev_set_torque(d, 2, 0), 0);
  assert_int_equal(tn_dev_read_status(d, 2, &st), 0);
  assert_int_equal(st.torque, 0);
  assert_int_equal(st.error_bits, 0);
  assert_int_equal(tn_dev_faults_take(d, NULL), 0);
  /* The poll's wire cost: one Read and one 18-byte status packet. */
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(d, 1, TN_DEV_WIRE_STATUS, &w), 0);
  assert_int_equal(w.tx_bytes, 14);
  assert_int_equal(w.rx_bytes, 18);
  assert_int_equal(w.replies, 1);
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

static void test_dynamixel_p1_faults(void **state) {
  (void)state;
  xbus b;
  tn_hwtest_pty *p;
  tn_hw_device_config cfg;
  tn_hw_option o[2];
  tn_dev *d = xbus_open(&b, 1, &p, &cfg, o);
  double pos[3];
  /* A voltage error and an overload in servo 2's error byte: on every
   * status packet, so on a position read, which still succeeds. */
  atomic_store(&b.p1err[2], TN_DXL1_ERR_VOLTAGE | TN_DXL1_ERR_OVERLOAD);
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), 0);
  expect_faults(d, (TN_DXL1_ERR_VOLTAGE | TN_DXL1_ERR_OVERLOAD) << 8, 1,
                "input voltage, overload");
  /* An angle limit error is about the command, not the servo: recorded,
   * not a fault. */
  atomic_store(&b.p1err[2], TN_DXL1_ERR_ANGLE_LIMIT);
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), 0);
  assert_int_equal(tn_dev_faults_take(d, NULL), 0);
  tn_dev_stats s;
  tn_dev_stats_get(d, &s);
  assert_int_equal(s.last_error_bits, TN_DXL1_ERR_ANGLE_LIMIT << 8);
  /* An instruction error fails the read: the reply is not data. */
  atomic_store(&b.p1err[2], TN_DXL1_ERR_INSTRUCTION);
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), TN_EDEVICE);
  atomic_store(&b.p1err[2], 0);
  /* Torque found off on a servo switched on: AX Torque Enable at 24. */
  assert_int_equal(tn_dev_set_torque(d, -1, 1), 0);
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(d, 0, &st), 0);
  assert_int_equal(st.torque, 1);
  b.table[1][TN_DXL_AX_TORQUE_ENABLE] = 0;
  assert_int_equal(tn_dev_read_status(d, 0, &st), 0);
  assert_int_equal(st.torque, 0);
  expect_faults(d, TN_DEV_FAULT_TORQUE_OFF, 0,
                "torque off (reset, brown-out or shutdown)");
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

/* ---- device faults: Feetech, LX-16A, Maestro ---------------------------- */

typedef struct ftbus {
  uint8_t table[4][80];
} ftbus;

static size_t ftbus_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                         size_t cap, size_t *tx_len) {
  ftbus *b = user;
  size_t off, fl;
  if (!tn_ft_frame_find(rx, n, &off, &fl))
    return off;
  tn_ft_packet pk;
  if (tn_ft_packet_decode(rx + off, fl, &pk))
    return off + 1;
  const uint8_t *q = pk.params;
  if (pk.inst == TN_FT_INST_READ && pk.id >= 1 && pk.id <= 3 &&
      q[0] + q[1] <= 80)
    *tx_len =
        (size_t)tn_ft_encode(tx, cap, pk.id, b->table[pk.id][TN_FT_STS_STATUS],
                             b->table[pk.id] + q[0], q[1]);
  if (pk.inst == TN_FT_INST_SYNC_READ)
    for (size_t i = 2; i < pk.n_params; i++)
      if (q[i] >= 1 && q[i] <= 3 && q[0] + q[1] <= 80 && *tx_len < cap - 16)
        *tx_len += (size_t)tn_ft_encode(tx + *tx_len, cap - *tx_len, q[i],
                                        b->table[q[i]][TN_FT_STS_STATUS],
                                        b->table[q[i]] + q[0], q[1]);
  if (pk.inst == TN_FT_INST_SYNC_WRITE)
    for (size_t i = 2; i + 1 + q[1] <= pk.n_params; i += 1 + q[1])
      if (q[i] >= 1 && q[i] <= 3 && q[0] + q[1] <= 80)
        memcpy(b->table[q[i]] + q[0], q + i + 1, q[1]);
  return off + fl;
}

static void test_feetech_faults(void **state) {
  (void)state;
  static ftbus b;
  memset(&b, 0, sizeof b);
  tn_hwtest_pty *p = tn_hwtest_pty_open(1000000);
  assert_int_equal(tn_hwtest_responder_start(p, ftbus_side, &b), 0);
  tn_hw_option o[] = {{"timeout_ms", "40"}};
  tn_hw_device_config cfg = {.name = "arm",
                             .driver = "feetech",
                             .uri = p->uri,
                             .options = o,
                             .n_options = 1};
  tn_dev *d = NULL;
  char msg[256];
  assert_int_equal(tn_dev_open(&cfg, X3, 3, &d, msg, sizeof msg), 0);
  assert_int_equal(tn_dev_set_torque(d, -1, 1), 0);
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(d, 0, &st), 0);
  assert_int_equal(st.torque, 1);
  assert_int_equal(tn_dev_faults_take(d, NULL), 0);
  /* A voltage error on servo 3 (its status byte on every reply). */
  b.table[3][TN_FT_STS_STATUS] = TN_FT_ERR_VOLTAGE;
  double pos[3];
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 3), 0);
  expect_faults(d, TN_FT_ERR_VOLTAGE, 2, "voltage");
  /* An overload that unloaded servo 2. */
  b.table[3][TN_FT_STS_STATUS] = 0;
  b.table[2][TN_FT_STS_STATUS] = TN_FT_ERR_OVERLOAD;
  b.table[2][TN_FT_STS_TORQUE_ENABLE] = 0;
  assert_int_equal(tn_dev_read_status(d, 1, &st), 0);
  assert_int_equal(st.torque, 0);
  expect_faults(d, TN_FT_ERR_OVERLOAD | TN_DEV_FAULT_TORQUE_OFF, 1,
                "overload, torque off (reset, brown-out or protection)");
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

typedef struct lxbus {
  atomic_int load[4];
} lxbus;

static size_t lxbus_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                         size_t cap, size_t *tx_len) {
  lxbus *b = user;
  size_t off, fl;
  if (!tn_lx_frame_find(rx, n, &off, &fl))
    return off;
  tn_lx_packet pk;
  if (tn_lx_packet_decode(rx + off, fl, &pk))
    return off + 1;
  if (pk.id >= 1 && pk.id <= 3) {
    if (pk.cmd == TN_LX_LOAD_OR_UNLOAD_WRITE)
      atomic_store(&b->load[pk.id], pk.params[0]);
    if (pk.cmd == TN_LX_LOAD_OR_UNLOAD_READ) {
      uint8_t v = (uint8_t)atomic_load(&b->load[pk.id]);
      *tx_len = (size_t)tn_lx_encode(tx, cap, pk.id, pk.cmd, &v, 1);
    }
  }
  return off + fl;
}

static void test_lx16a_unloaded_is_a_fault(void **state) {
  (void)state;
  static lxbus b;
  memset(&b, 0, sizeof b);
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_int_equal(tn_hwtest_responder_start(p, lxbus_side, &b), 0);
  tn_hw_option o[] = {{"timeout_ms", "40"}};
  tn_hw_device_config cfg = {.name = "head",
                             .driver = "lx16a",
                             .uri = p->uri,
                             .options = o,
                             .n_options = 1};
  const tn_dev_channel ch[2] = {{1, 500, 238.7, 0, 1000},
                                {2, 500, 238.7, 0, 1000}};
  tn_dev *d = NULL;
  char msg[256];
  assert_int_equal(tn_dev_open(&cfg, ch, 2, &d, msg, sizeof msg), 0);
  tn_dev_status st;
  /* Unloaded at power-up, before the host loads it: the truth, no fault. */
  assert_int_equal(tn_dev_read_status(d, 1, &st), 0);
  assert_int_equal(st.torque, 0);
  assert_int_equal(tn_dev_faults_take(d, NULL), 0);
  assert_int_equal(tn_dev_set_torque(d, -1, 1), 0);
  assert_int_equal(tn_dev_read_status(d, 1, &st), 0);
  assert_int_equal(st.torque, 1);
  /* An alarm (over-temperature, locked rotor) or a reset unloads it. */
  atomic_store(&b.load[2], 0);
  tn_hwtest_received_clear(p);
  assert_int_equal(tn_dev_read_status(d, 1, &st), 0);
  /* LOAD_OR_UNLOAD_READ of id 2: 55 55 02 03 20 DA */
  uint8_t got[16], want[6];
  assert_int_equal(tn_hwtest_received(p, got, sizeof got), 6);
  tn_hwtest_hex("55 55 02 03 20 DA", want, 6);
  assert_memory_equal(got, want, 6);
  assert_int_equal(st.torque, 0);
  int fch;
  assert_int_equal(tn_dev_faults_take(d, &fch), TN_DEV_FAULT_TORQUE_OFF);
  assert_int_equal(fch, 1);
  char text[160];
  tn_dev_error_bits_describe(d, st.error_bits, text, sizeof text);
  assert_non_null(strstr(text, "unloaded (an alarm"));
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

typedef struct mfake {
  uint16_t pos[6];
  atomic_int errors;
} mfake;

static size_t maestro_side(void *user, const uint8_t *rx, size_t n, uint8_t *tx,
                           size_t cap, size_t *tx_len) {
  mfake *m = user;
  (void)cap;
  size_t len = rx[0] == 0x84 ? 4 : rx[0] == 0x90 ? 2 : 1;
  if (n < len)
    return 0;
  if (rx[0] == 0x84)
    m->pos[rx[1] % 6] = (uint16_t)(rx[2] | rx[3] << 7);
  if (rx[0] == 0x90) {
    tx[0] = (uint8_t)(m->pos[rx[1] % 6] & 0xFF);
    tx[1] = (uint8_t)(m->pos[rx[1] % 6] >> 8);
    *tx_len = 2;
  }
  if (rx[0] == 0xA1) {
    int e = atomic_exchange(&m->errors, 0);
    tx[0] = (uint8_t)(e & 0xFF);
    tx[1] = (uint8_t)(e >> 8);
    *tx_len = 2;
  }
  return len;
}

static void test_maestro_errors_and_pulses_lost(void **state) {
  (void)state;
  static mfake m;
  memset(&m, 0, sizeof m);
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_int_equal(tn_hwtest_responder_start(p, maestro_side, &m), 0);
  tn_hw_option o[] = {{"timeout_ms", "40"}};
  tn_hw_device_config cfg = {.name = "face",
                             .driver = "maestro",
                             .uri = p->uri,
                             .options = o,
                             .n_options = 1};
  const tn_dev_channel ch[2] = {{0, 6000, 1000, 4000, 8000},
                                {1, 6000, 1000, 4000, 8000}};
  tn_dev *d = NULL;
  char msg[256];
  assert_int_equal(tn_dev_open(&cfg, ch, 2, &d, msg, sizeof msg), 0);
  const double a[2] = {0.1, -0.1};
  assert_int_equal(tn_dev_write_targets(d, NULL, a, 2, 0), 0);
  /* Two Set Targets (8 bytes) reached the device before the poll. */
  assert_int_equal(tn_hwtest_wait_received(p, 8, 2000), 8);
  tn_dev_status st;
  tn_hwtest_received_clear(p);
  assert_int_equal(tn_dev_read_status(d, -1, &st), 0);
  /* One write: Get Errors and Get Position of channel 0. */
  uint8_t got[16];
  assert_int_equal(tn_hwtest_received(p, got, sizeof got), 3);
  assert_memory_equal(got, "\xA1\x90\x00", 3);
  assert_int_equal(st.torque, 1);
  assert_int_equal(tn_dev_faults_take(d, NULL), 0);
  /* A serial error sends the servos home: a fault of the controller. */
  atomic_store(&m.errors, 0x0004);
  assert_int_equal(tn_dev_read_status(d, -1, &st), 0); /* polls channel 1 */
  expect_faults(d, 0x0004, -1, "serial RX buffer full");
  /* A reset (brown-out): the Maestro starts with every output off. */
  m.pos[0] = m.pos[1] = 0;
  assert_int_equal(tn_dev_read_status(d, -1, &st), 0); /* channel 0 again */
  assert_int_equal(st.torque, 0);
  expect_faults(d, TN_DEV_FAULT_TORQUE_OFF, 0,
                "pulses off (reset, brown-out, or sent home)");
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_checksum_protocols_count_crc),
      cmocka_unit_test(test_wrong_id_is_bad_id),
      cmocka_unit_test(test_sync_read_damaged_first_reply),
      cmocka_unit_test(test_unchecked_protocols_count_protocol),
      cmocka_unit_test(test_dynamixel_x_faults),
      cmocka_unit_test(test_dynamixel_p1_faults),
      cmocka_unit_test(test_feetech_faults),
      cmocka_unit_test(test_lx16a_unloaded_is_a_fault),
      cmocka_unit_test(test_maestro_errors_and_pulses_lost),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
