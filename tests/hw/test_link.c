/* Link tests over real OS endpoints: pseudo-terminal pairs for serial:
 * (line settings read back from the kernel, exclusive open, deadlines,
 * inter-byte gaps, unplug) and a loopback listener for tcp:, hostile peers
 * (a TCP server that floods forever, a pty master that never reads), URI
 * validation that must agree with open, and the transport latency (URI
 * override, FTDI latency timer from a fake sysfs tree). Timing is asserted
 * only as bounds (never "took 50.0 ms"), so a loaded machine can make a
 * test slow but not wrong. */
#include "hwtest.c"

#include "testutil.h"

#include "core/err.h"
#include "hw/link.h"
#include "hw/link_list.h"
#include "hw/link_serial_os.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

/* Generous: CI machines under sanitizers stall for tens of milliseconds. */
#define SLACK_NS (500 * TN_NS_PER_MS)

static tn_link *open_ok(const char *uri) {
  tn_link *l = NULL;
  tn_link_err e;
  int rc = tn_link_open(uri, NULL, 1000, &l, &e);
  if (rc != 0)
    fprintf(stderr, "open %s: %s (%s)\n", uri, e.msg, tn_err_name(rc));
  assert_int_equal(rc, 0);
  assert_non_null(l);
  return l;
}

static void test_byte_time(void **state) {
  (void)state;
  tn_line_settings s = TN_LINE_DEFAULT;
  assert_int_equal(tn_line_bits_per_byte(&s), 10);
  /* 10 bits / 115200 bit/s = 86.805.. us */
  assert_int_equal(tn_line_byte_time_ns(&s), 86806);
  s.baud = 1000000;
  s.parity = TN_PARITY_EVEN;
  assert_int_equal(tn_line_byte_time_ns(&s), 11000);
  s.baud = 9600;
  s.data_bits = 7;
  s.stop_bits = 2;
  /* 1 + 7 + 1 + 2 = 11 bits at 9600: 1145.83 us */
  assert_int_equal(tn_line_byte_time_ns(&s), 1145833);
  s.baud = 0;
  assert_int_equal(tn_line_byte_time_ns(&s), 0);
}

static void test_uri_parse(void **state) {
  (void)state;
  tn_link_uri u;
  assert_int_equal(
      tn_link_uri_parse("serial:/dev/ttyACM0?baud=1000000&parity=none&stop=1"
                        "&data=8",
                        &u),
      0);
  assert_string_equal(u.scheme, "serial");
  assert_string_equal(u.target, "/dev/ttyACM0");
  assert_int_equal(u.n_params, 4);
  assert_string_equal(tn_link_uri_param(&u, "baud"), "1000000");
  assert_string_equal(tn_link_uri_param(&u, "data"), "8");
  assert_null(tn_link_uri_param(&u, "bitrate"));
  tn_line_settings s = TN_LINE_DEFAULT;
  assert_int_equal(tn_line_from_uri(&u, &s), 0);
  assert_int_equal(s.baud, 1000000);
  assert_int_equal(tn_link_uri_parse("tcp:127.0.0.1:5000", &u), 0);
  assert_string_equal(u.target, "127.0.0.1:5000");
  assert_int_equal(u.n_params, 0);
  assert_int_equal(tn_link_uri_parse("slcan:/dev/ttyACM1?bitrate=1000000", &u),
                   0);
  assert_string_equal(u.scheme, "slcan");
  assert_int_equal(tn_link_uri_parse("usb:1ffb:0089", &u), 0);
  assert_string_equal(u.target, "1ffb:0089");
  /* no scheme, empty scheme, a parameter without '=' */
  assert_int_equal(tn_link_uri_parse("/dev/ttyACM0", &u), TN_EINVAL);
  assert_int_equal(tn_link_uri_parse(":x", &u), TN_EINVAL);
  assert_int_equal(tn_link_uri_parse("serial:/dev/x?baud", &u), TN_EINVAL);
  assert_int_equal(tn_link_uri_parse("Serial:/dev/x", &u), TN_EINVAL);
}

static void expect_open_fails(const char *uri, int code, const char *needle) {
  tn_link *l = (tn_link *)0x1;
  tn_link_err e;
  int rc = tn_link_open(uri, NULL, 500, &l, &e);
  if (rc != code || (needle && !strstr(e.msg, needle)))
    fprintf(stderr, "%s -> %s: '%s'\n", uri, tn_err_name(rc), e.msg);
  assert_int_equal(rc, code);
  assert_int_equal(e.code, code);
  assert_null(l);
  if (needle)
    assert_non_null(strstr(e.msg, needle));
}

static void test_uri_errors(void **state) {
  (void)state;
  expect_open_fails("serial:/dev/null?baud=fast", TN_EINVAL, "baud");
  expect_open_fails("serial:/dev/null?baud=0", TN_EINVAL, "baud");
  expect_open_fails("serial:/dev/null?baud=99000000", TN_EINVAL, "baud");
  expect_open_fails("serial:/dev/null?parity=mark", TN_EINVAL, "parity");
  expect_open_fails("serial:/dev/null?data=9", TN_EINVAL, NULL);
  expect_open_fails("serial:/dev/null?speed=9600", TN_EINVAL, "'speed'");
  expect_open_fails("serial:", TN_EINVAL, "no port");
  expect_open_fails("foo:bar", TN_ENOTSUP, "unknown link scheme 'foo'");
  expect_open_fails("foo:bar", TN_ENOTSUP, "serial, tcp");
  expect_open_fails("/dev/ttyACM0", TN_EINVAL, "bad link URI");
  expect_open_fails("tcp:127.0.0.1", TN_EINVAL, "HOST:PORT");
  expect_open_fails("tcp:127.0.0.1:", TN_EINVAL, "HOST:PORT");
  expect_open_fails("tcp:127.0.0.1:0", TN_EINVAL, "HOST:PORT");
  expect_open_fails("tcp:127.0.0.1:65536", TN_EINVAL, "HOST:PORT");
  expect_open_fails("tcp::5000", TN_EINVAL, "HOST:PORT");
  expect_open_fails("tcp:127.0.0.1:5000?nodelay=0", TN_EINVAL, "nodelay");
}

static void test_open_errors_keep_errno(void **state) {
  (void)state;
  tn_link *l;
  tn_link_err e;
  int rc = tn_link_open("serial:/dev/tendon-no-such-port", NULL, 500, &l, &e);
  assert_int_equal(rc, TN_ENOENT);
  assert_int_equal(e.os_errno, ENOENT);
  assert_string_equal(e.msg,
                      "open /dev/tendon-no-such-port: No such file or directory");
  /* /dev/null opens but is not a terminal */
  rc = tn_link_open("serial:/dev/null", NULL, 500, &l, &e);
  assert_int_equal(rc, TN_EINVAL);
  assert_int_equal(e.os_errno, ENOTTY);
}

static void test_serial_line_settings(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  tn_link *l = open_ok(p->uri);
  struct termios t;
  assert_int_equal(tcgetattr(p->slave, &t), 0);
  assert_int_equal(cfgetospeed(&t), B115200);
  assert_int_equal(t.c_cflag & CSIZE, CS8);
  assert_int_equal(t.c_cflag & (PARENB | CSTOPB | CRTSCTS), 0);
  assert_int_equal(t.c_lflag & (ICANON | ECHO), 0);
  assert_int_equal(tn_link_line(l)->baud, 115200);
  assert_int_equal(tn_link_byte_time_ns(l), 86806);

  tn_line_settings s = {.baud = 1000000, .data_bits = 7, .stop_bits = 2,
                        .parity = TN_PARITY_ODD};
  assert_int_equal(tn_link_set_line(l, &s), 0);
  assert_int_equal(tcgetattr(p->slave, &t), 0);
  assert_int_equal(cfgetospeed(&t), B1000000);
  /* The pty driver forces CS8 and clears PARENB whatever is asked
   * (pty_set_termios), so framing bits cannot be read back here; stop bits
   * survive. */
  assert_int_equal(t.c_cflag & CSTOPB, CSTOPB);
  assert_int_equal(tn_link_line(l)->data_bits, 7);
  assert_int_equal(tn_link_line(l)->parity, TN_PARITY_ODD);
  /* 1 + 7 + 1 + 2 = 11 bits at 1 Mbit/s */
  assert_int_equal(tn_link_byte_time_ns(l), 11000);
  tn_link_close(l);

  /* Rates without a Bxxx constant go through termios2/BOTHER; read them
   * back with TCGETS2 from the other end of the pair. */
  static const unsigned other[] = {4500000, 250000};
  for (size_t i = 0; i < 2; i++) {
    char uri[256];
    snprintf(uri, sizeof uri, "serial:%s?baud=%u&parity=even", p->slave_path,
             other[i]);
    l = open_ok(uri);
    uint32_t is = 0, os = 0;
    assert_int_equal(tn_serial_get_baud2(p->master, &is, &os), 0);
    assert_int_equal(os, other[i]);
    assert_int_equal(is, other[i]);
    assert_int_equal(tn_link_line(l)->baud, other[i]);
    tn_link_close(l);
  }
  static const unsigned std[] = {2000000, 3000000, 4000000, 57600};
  static const speed_t codes[] = {B2000000, B3000000, B4000000, B57600};
  for (size_t i = 0; i < 4; i++) {
    char uri[256];
    snprintf(uri, sizeof uri, "serial:%s?baud=%u", p->slave_path, std[i]);
    l = open_ok(uri);
    assert_int_equal(tcgetattr(p->master, &t), 0);
    assert_int_equal(cfgetospeed(&t), codes[i]);
    tn_link_close(l);
  }
  tn_hwtest_pty_close(p);
}

static void test_serial_exclusive(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  tn_link *a = open_ok(p->uri), *b = NULL;
  tn_link_err e;
  assert_int_equal(tn_link_open(p->uri, NULL, 500, &b, &e), TN_EBUSY);
  assert_null(b);
  assert_non_null(strstr(e.msg, p->slave_path));
  tn_link_close(a);
  b = open_ok(p->uri); /* free again once the first is closed */
  tn_link_close(b);
  tn_hwtest_pty_close(p);
}

static void test_serial_write_read(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_link *l = open_ok(p->uri);
  const uint8_t cmd[] = {0x84, 0x02, 0x70, 0x2E, 0x00, 0xFF, 0x0A, 0x0D};
  assert_int_equal(
      tn_link_write(l, cmd, sizeof cmd, tn_clock_now() + TN_NS_PER_S), 0);
  uint8_t got[8];
  assert_int_equal(tn_hwtest_master_read(p, got, sizeof got, 1000), 8);
  /* raw mode: 0x0A and 0x0D arrive untranslated, 0xFF unstripped */
  assert_memory_equal(got, cmd, sizeof cmd);
  tn_hwtest_master_write(p, "\x70\x17\x11", 3);
  uint8_t r[3];
  assert_int_equal(tn_link_read(l, r, 3, tn_clock_now() + TN_NS_PER_S,
                                5 * TN_NS_PER_MS),
                   3);
  assert_memory_equal(r, "\x70\x17\x11", 3);
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_int_equal(st.bytes_tx, 8);
  assert_int_equal(st.bytes_rx, 3);
  assert_int_equal(st.timeouts, 0);
  /* flush discards what arrived unread */
  tn_hwtest_master_write(p, "\x55\x55", 2);
  uint8_t one;
  assert_int_equal(tn_link_read(l, &one, 1, tn_clock_now() + TN_NS_PER_S, 0),
                   1);
  assert_int_equal(one, 0x55);
  assert_int_equal(tn_link_flush(l), 0);
  assert_int_equal(tn_link_read(l, &one, 1,
                                tn_clock_now() + 20 * TN_NS_PER_MS, 0),
                   TN_ETIMEOUT);
  assert_int_equal(tn_link_drain(l, tn_clock_now() + TN_NS_PER_S), 0);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

static void test_serial_deadline(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_link *l = open_ok(p->uri);
  uint8_t buf[4];
  tn_ns t0 = tn_clock_now();
  int rc = tn_link_read(l, buf, sizeof buf, t0 + 60 * TN_NS_PER_MS,
                        2 * TN_NS_PER_MS);
  tn_ns dt = tn_clock_now() - t0;
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_true(dt >= 60 * TN_NS_PER_MS - TN_NS_PER_MS);
  assert_true(dt < 60 * TN_NS_PER_MS + SLACK_NS);
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_int_equal(st.timeouts, 1);
  assert_int_equal(tn_link_last_err(l)->code, TN_ETIMEOUT);
  /* a deadline already past returns at once */
  t0 = tn_clock_now();
  assert_int_equal(tn_link_read(l, buf, 1, t0 - TN_NS_PER_MS, 0), TN_ETIMEOUT);
  assert_true(tn_clock_now() - t0 < SLACK_NS);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

static void test_serial_interbyte(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_link *l = open_ok(p->uri);
  tn_hwtest_master_write(p, "\xAA\xBB\xCC", 3);
  uint8_t buf[16];
  tn_ns t0 = tn_clock_now();
  /* 16 asked for, 3 sent: the 20 ms gap ends the read long before the 5 s
   * deadline, with the partial frame. */
  int rc = tn_link_read(l, buf, sizeof buf, t0 + 5 * TN_NS_PER_S,
                        20 * TN_NS_PER_MS);
  tn_ns dt = tn_clock_now() - t0;
  assert_int_equal(rc, 3);
  assert_memory_equal(buf, "\xAA\xBB\xCC", 3);
  assert_true(dt >= 20 * TN_NS_PER_MS - TN_NS_PER_MS);
  assert_true(dt < 20 * TN_NS_PER_MS + SLACK_NS);
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_int_equal(st.partial_reads, 1);
  /* interbyte 0: wait for all bytes until the deadline, then partial */
  tn_hwtest_master_write(p, "\x01", 1);
  t0 = tn_clock_now();
  rc = tn_link_read(l, buf, 2, t0 + 40 * TN_NS_PER_MS, 0);
  assert_int_equal(rc, 1);
  assert_true(tn_clock_now() - t0 >= 40 * TN_NS_PER_MS - TN_NS_PER_MS);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

static void test_serial_unplug(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_link *l = open_ok(p->uri);
  tn_hwtest_pty_hangup(p); /* master closed: the device is gone */
  uint8_t buf[2];
  tn_ns t0 = tn_clock_now();
  int rc = tn_link_read(l, buf, 2, t0 + 5 * TN_NS_PER_S, 0);
  assert_int_equal(rc, TN_EGONE);
  /* reported, not waited out: well inside the 5 s deadline */
  assert_true(tn_clock_now() - t0 < SLACK_NS);
  rc = tn_link_write(l, "\x84", 1, tn_clock_now() + TN_NS_PER_S);
  assert_int_equal(rc, TN_EGONE);
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_int_equal(st.errors, 2);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

static int corrupt_fault(void *user, tn_link_op op, uint8_t *buf, size_t *len) {
  int *mode = user;
  if (*mode == 1 && op == TN_LINK_OP_WRITE && *len > 1) {
    buf[1] ^= 0x40;
    *len -= 1;
  }
  if (*mode == 2 && op == TN_LINK_OP_READ)
    return TN_ECRC;
  return 0;
}

static void test_fault_injection(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_link *l = open_ok(p->uri);
  int mode = 1;
  tn_link_set_fault(l, corrupt_fault, &mode);
  assert_int_equal(tn_link_write(l, "\x84\x02\x70", 3,
                                 tn_clock_now() + TN_NS_PER_S),
                   0);
  uint8_t got[3];
  assert_int_equal(tn_hwtest_master_read(p, got, 2, 1000), 2);
  assert_int_equal(got[0], 0x84);
  assert_int_equal(got[1], 0x42);
  assert_int_equal(tn_hwtest_master_read(p, got, 1, 30), 0); /* truncated */
  mode = 2;
  tn_hwtest_master_write(p, "\x10", 1);
  assert_int_equal(tn_link_read(l, got, 1, tn_clock_now() + TN_NS_PER_S, 0),
                   TN_ECRC);
  tn_link_set_fault(l, NULL, NULL);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

static void test_wrapper_checks(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  tn_link *l = open_ok(p->uri);
  uint8_t b;
  assert_int_equal(tn_link_write(l, NULL, 1, 0), TN_EINVAL);
  assert_int_equal(tn_link_write(l, NULL, 0, 0), 0);
  assert_int_equal(tn_link_read(l, &b, 0, 0, 0), TN_EINVAL);
  assert_int_equal(tn_link_read(l, NULL, 1, 0, 0), TN_EINVAL);
  tn_link_setup c = {.request_type = 0x40, .request = 0x85};
  assert_int_equal(tn_link_control(l, &c, NULL, 0), TN_ENOTSUP);
  tn_line_settings bad = TN_LINE_DEFAULT;
  bad.data_bits = 9;
  assert_int_equal(tn_link_set_line(l, &bad), TN_EINVAL);
  assert_string_equal(tn_link_get_ops(l)->scheme, "serial");
  assert_string_equal(tn_link_uri_text(l), p->uri);
  tn_link_close(l);
  tn_link_close(NULL);
  tn_hwtest_pty_close(p);
}

/* ---- tcp ----------------------------------------------------------------- */

static int listen_loopback(int *port) {
  int s = socket(AF_INET, SOCK_STREAM, 0);
  assert_true(s >= 0);
  struct sockaddr_in a = {.sin_family = AF_INET,
                          .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
  assert_int_equal(bind(s, (struct sockaddr *)&a, sizeof a), 0);
  assert_int_equal(listen(s, 4), 0);
  socklen_t al = sizeof a;
  assert_int_equal(getsockname(s, (struct sockaddr *)&a, &al), 0);
  *port = ntohs(a.sin_port);
  return s;
}

static void test_tcp_link(void **state) {
  (void)state;
  int port;
  int ls = listen_loopback(&port);
  char uri[64];
  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d?baud=1000000", port);
  tn_link *l = open_ok(uri);
  int peer = accept(ls, NULL, NULL);
  assert_true(peer >= 0);
  /* baud only informs the budget */
  assert_int_equal(tn_link_byte_time_ns(l), 10000);
  assert_int_equal(tn_link_write(l, "\xFF\xFF\x01", 3,
                                 tn_clock_now() + TN_NS_PER_S),
                   0);
  uint8_t got[3];
  assert_int_equal(recv(peer, got, 3, MSG_WAITALL), 3);
  assert_memory_equal(got, "\xFF\xFF\x01", 3);
  assert_int_equal(send(peer, "\x01\x02", 2, 0), 2);
  uint8_t r[8];
  assert_int_equal(tn_link_read(l, r, sizeof r, tn_clock_now() + TN_NS_PER_S,
                                10 * TN_NS_PER_MS),
                   2);
  assert_memory_equal(r, "\x01\x02", 2);
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_link_read(l, r, 1, t0 + 30 * TN_NS_PER_MS, 0),
                   TN_ETIMEOUT);
  assert_true(tn_clock_now() - t0 >= 29 * TN_NS_PER_MS);
  close(peer);
  assert_int_equal(tn_link_read(l, r, 1, tn_clock_now() + TN_NS_PER_S, 0),
                   TN_ECLOSED);
  tn_link_close(l);
  /* nothing listening any more: refused, reported with the errno */
  close(ls);
  tn_link_err e;
  l = NULL;
  int rc = tn_link_open(uri, NULL, 500, &l, &e);
  assert_true(rc < 0);
  assert_null(l);
  assert_int_equal(e.os_errno, ECONNREFUSED);
  assert_non_null(strstr(e.msg, "connect 127.0.0.1:"));

  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d", port);
  ls = listen_loopback(&port);
  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d", port);
  l = open_ok(uri);
  assert_int_equal(tn_link_byte_time_ns(l), 0); /* no line rate named */
  tn_link_close(l);
  close(ls);
}

/* ---- usb: (no device is plugged in here: only what fails before one) ---- */

static void test_usb_uri(void **state) {
  (void)state;
#ifdef TN_HAVE_LIBUSB
  expect_open_fails("usb:1ffb", TN_EINVAL, "VID:PID");
  expect_open_fails("usb:zz:0089", TN_EINVAL, "VID:PID");
  expect_open_fails("usb:1ffb:12345", TN_EINVAL, "VID:PID");
  expect_open_fails("usb:1ffb:0089?timeout=1", TN_EINVAL, "'timeout'");
  /* No such device: not found (or, in a sandbox without /dev/bus/usb, the
   * libusb error), never a crash or a hang. */
  tn_link *l = NULL;
  tn_link_err e;
  int rc = tn_link_open("usb:1ffb:00ff", NULL, 500, &l, &e);
  assert_true(rc < 0);
  assert_null(l);
  assert_true(e.msg[0] != '\0');
#else
  expect_open_fails("usb:1ffb:0089", TN_ENOTSUP, "unknown link scheme 'usb'");
#endif
}

/* ---- port listing over a fake sysfs tree --------------------------------- */

static void mkdirs(const char *root, const char *rel) {
  char p[1024];
  snprintf(p, sizeof p, "%s/%s", root, rel);
  for (char *s = p + strlen(root) + 1; *s; s++)
    if (*s == '/') {
      *s = '\0';
      mkdir(p, 0755);
      *s = '/';
    }
  mkdir(p, 0755);
}

static void put_file(const char *root, const char *rel, const char *text) {
  char p[1024];
  snprintf(p, sizeof p, "%s/%s", root, rel);
  assert_int_equal(tn_test_write_file(p, text, strlen(text)), 0);
}

static void put_link(const char *root, const char *rel, const char *target) {
  char p[1024], t[1024];
  snprintf(p, sizeof p, "%s/%s", root, rel);
  snprintf(t, sizeof t, "%s/%s", root, target);
  assert_int_equal(symlink(t, p), 0);
}

static void test_port_list(void **state) {
  (void)state;
  char *root = tn_test_tmpdir();
  assert_non_null(root);
  /* a Maestro's command port: USB device 1-1, interface 1-1:1.0 */
  mkdirs(root, "devices/usb1/1-1/1-1:1.0");
  mkdirs(root, "bus/usb/drivers/cdc_acm");
  put_file(root, "devices/usb1/1-1/idVendor", "1ffb\n");
  put_file(root, "devices/usb1/1-1/idProduct", "008a\n");
  put_file(root, "devices/usb1/1-1/manufacturer", "Pololu Corporation\n");
  put_file(root, "devices/usb1/1-1/product", "Mini Maestro 12\n");
  put_file(root, "devices/usb1/1-1/serial", "00123456\n");
  put_file(root, "devices/usb1/1-1/1-1:1.0/bInterfaceNumber", "00\n");
  put_link(root, "devices/usb1/1-1/1-1:1.0/driver", "bus/usb/drivers/cdc_acm");
  mkdirs(root, "class/tty/ttyACM0");
  put_link(root, "class/tty/ttyACM0/device", "devices/usb1/1-1/1-1:1.0");
  /* a board UART, a ttyS slot without a UART, a legacy placeholder, and a
   * virtual console without a device */
  mkdirs(root, "devices/pnp0/00:01");
  mkdirs(root, "devices/pnp0/00:02");
  mkdirs(root, "devices/platform/serial8250");
  mkdirs(root, "bus/platform/drivers/serial8250");
  put_link(root, "devices/platform/serial8250/driver",
           "bus/platform/drivers/serial8250");
  mkdirs(root, "class/tty/ttyS0");
  put_link(root, "class/tty/ttyS0/device", "devices/pnp0/00:01");
  put_file(root, "class/tty/ttyS0/type", "4\n");
  mkdirs(root, "class/tty/ttyS1");
  put_link(root, "class/tty/ttyS1/device", "devices/pnp0/00:02");
  put_file(root, "class/tty/ttyS1/type", "0\n");
  mkdirs(root, "class/tty/ttyS2");
  put_link(root, "class/tty/ttyS2/device", "devices/platform/serial8250");
  mkdirs(root, "class/tty/tty1");
  tn_port_info p[8];
  int n = tn_serial_ports_list(root, p, 8);
  assert_int_equal(n, 2);
  assert_string_equal(p[0].path, "/dev/ttyACM0");
  assert_int_equal(p[0].usb, 1);
  assert_int_equal(p[0].vid, 0x1ffb);
  assert_int_equal(p[0].pid, 0x008a);
  assert_int_equal(p[0].interface, 0);
  assert_string_equal(p[0].driver, "cdc_acm");
  assert_string_equal(p[0].product, "Mini Maestro 12");
  assert_string_equal(p[0].manufacturer, "Pololu Corporation");
  assert_string_equal(p[0].serial, "00123456");
  assert_string_equal(p[1].path, "/dev/ttyS0");
  assert_int_equal(p[1].usb, 0);
  /* cap smaller than the count: the count is still right */
  assert_int_equal(tn_serial_ports_list(root, p, 1), 2);
  char missing[1100];
  snprintf(missing, sizeof missing, "%s/nothing", root);
  assert_true(tn_serial_ports_list(missing, p, 8) < 0);
  tn_test_rmdir(root);
  free(root);
}

/* ---- the contract every stream link keeps, run on serial and tcp --------- */

typedef struct endpoint {
  tn_link *l;
  int peer;      /* the other end: pty master or accepted socket */
  int hangup_code;
  tn_hwtest_pty *pty;
  int listener;
} endpoint;

static void ep_open(endpoint *e, int tcp) {
  memset(e, 0, sizeof *e);
  e->listener = -1;
  if (!tcp) {
    e->pty = tn_hwtest_pty_open(115200);
    assert_non_null(e->pty);
    e->l = open_ok(e->pty->uri);
    e->peer = e->pty->master;
    e->hangup_code = TN_EGONE;
    return;
  }
  int port;
  e->listener = listen_loopback(&port);
  char uri[64];
  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d", port);
  e->l = open_ok(uri);
  e->peer = accept(e->listener, NULL, NULL);
  assert_true(e->peer >= 0);
  e->hangup_code = TN_ECLOSED;
}

static void ep_hangup(endpoint *e) {
  if (e->pty)
    tn_hwtest_pty_hangup(e->pty);
  else if (e->peer >= 0)
    close(e->peer);
  e->peer = -1;
}

static void ep_close(endpoint *e) {
  tn_link_close(e->l);
  if (e->pty)
    tn_hwtest_pty_close(e->pty);
  else if (e->peer >= 0)
    close(e->peer);
  if (e->listener >= 0)
    close(e->listener);
}

static size_t peer_read(int fd, uint8_t *buf, size_t n) {
  size_t got = 0;
  tn_ns until = tn_clock_now() + TN_NS_PER_S;
  while (got < n && tn_clock_now() < until) {
    struct pollfd pf = {.fd = fd, .events = POLLIN};
    if (poll(&pf, 1, 100) <= 0)
      continue;
    ssize_t r = read(fd, buf + got, n - got);
    if (r > 0)
      got += (size_t)r;
  }
  return got;
}

static void contract(int tcp) {
  endpoint e;
  ep_open(&e, tcp);
  /* every byte value passes unchanged, both ways */
  uint8_t all[256], got[256];
  for (int i = 0; i < 256; i++)
    all[i] = (uint8_t)i;
  assert_int_equal(tn_link_write(e.l, all, 256, tn_clock_now() + TN_NS_PER_S),
                   0);
  assert_int_equal(peer_read(e.peer, got, 256), 256);
  assert_memory_equal(got, all, 256);
  assert_int_equal(write(e.peer, all, 256), 256);
  assert_int_equal(tn_link_read(e.l, got, 256, tn_clock_now() + TN_NS_PER_S,
                                50 * TN_NS_PER_MS),
                   256);
  assert_memory_equal(got, all, 256);
  /* a silent peer: timeout by the deadline */
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_link_read(e.l, got, 1, t0 + 30 * TN_NS_PER_MS, 0),
                   TN_ETIMEOUT);
  assert_true(tn_clock_now() - t0 >= 29 * TN_NS_PER_MS);
  assert_true(tn_clock_now() - t0 < 30 * TN_NS_PER_MS + SLACK_NS);
  /* a gap ends a partial reply */
  assert_int_equal(write(e.peer, "\x01\x02", 2), 2);
  assert_int_equal(tn_link_read(e.l, got, 8, tn_clock_now() + 5 * TN_NS_PER_S,
                                15 * TN_NS_PER_MS),
                   2);
  /* flush drops what arrived unread */
  /* (one write lands as one piece on a pty and on loopback TCP, so after
   * the first byte is read the other two are waiting) */
  assert_int_equal(write(e.peer, "\x03\x04\x05", 3), 3);
  assert_int_equal(tn_link_read(e.l, got, 1, tn_clock_now() + TN_NS_PER_S, 0),
                   1);
  assert_int_equal(got[0], 0x03);
  assert_int_equal(tn_link_flush(e.l), 0);
  assert_int_equal(tn_link_read(e.l, got, 1,
                                tn_clock_now() + 20 * TN_NS_PER_MS, 0),
                   TN_ETIMEOUT);
  /* the peer goes away: reported at once, never waited out */
  ep_hangup(&e);
  t0 = tn_clock_now();
  assert_int_equal(tn_link_read(e.l, got, 1, t0 + 5 * TN_NS_PER_S, 0),
                   e.hangup_code);
  assert_true(tn_clock_now() - t0 < SLACK_NS);
  tn_link_stats st;
  tn_link_stats_get(e.l, &st);
  assert_int_equal(st.bytes_tx, 256);
  assert_int_equal(st.bytes_rx, 256 + 2 + 1);
  assert_int_equal(st.timeouts, 2);
  ep_close(&e);
}

static void test_contract_serial(void **state) {
  (void)state;
  contract(0);
}

static void test_contract_tcp(void **state) {
  (void)state;
  contract(1);
}

/* ---- URI validation: tn_link_uri_check agrees with tn_link_open --------- */

static void test_uri_check_accepts(void **state) {
  (void)state;
  static const char *const good[] = {
      "null:",
      "null:?baud=1000000",
      "null:?baud=9600&parity=even&stop=2&data=7",
      "serial:/dev/ttyACM0",
      "serial:/dev/ttyUSB0?baud=1000000",
      "serial:/dev/ttyUSB0?baud=115200&parity=even",
      "serial:/dev/ttyUSB0?stop=2",
      "serial:/dev/ttyUSB0?parity=o&data=7&stop=1",
      "serial:/dev/ttyUSB0?baud=4500000&latency_ms=16",
      "tcp:127.0.0.1:502",
      "tcp:[::1]:8080?baud=115200",
      "tcp:robot.local:5000?latency_ms=3",
#ifdef TN_HAVE_LIBUSB
      "usb:1ffb:0089",
      "usb:1ffb:89",
      "usb:1ffb:008a:00123456",
      "usb:1ffb:008a?latency_ms=1",
#endif
  };
  char why[200];
  for (size_t i = 0; i < sizeof good / sizeof *good; i++) {
    strcpy(why, "untouched");
    int rc = tn_link_uri_check(good[i], NULL, why, sizeof why);
    if (rc)
      fprintf(stderr, "%s: %s\n", good[i], why);
    assert_int_equal(rc, 0);
    assert_string_equal(why, "");
  }
  /* why may be NULL */
  assert_int_equal(tn_link_uri_check("null:", NULL, NULL, 0), 0);
  assert_int_equal(tn_link_uri_check("can:can0", NULL, NULL, 0), TN_ENOTSUP);
}

typedef struct bad_uri {
  const char *uri;
  int code;
  const char *why; /* a fragment of the reason */
} bad_uri;

static const bad_uri bad_uris[] = {
    {"", TN_EINVAL, "empty URI"},
    {"/dev/ttyACM0", TN_EINVAL, "no scheme"},
    {"Serial:/dev/x", TN_EINVAL, "lower-case"},
    {"serial:/dev/tty ACM0", TN_EINVAL, "space"},
    {"serial:/dev/x\t", TN_EINVAL, "control character"},
    {"serial:/dev/x?baud", TN_EINVAL, "'baud' needs a name and a value"},
    {"serial:", TN_EINVAL, "names no port"},
    {"serial:?baud=9600", TN_EINVAL, "names no port"},
    {"serial:/dev/x?baud=fast", TN_EINVAL, "bad baud 'fast'"},
    {"serial:/dev/x?baud=0", TN_EINVAL, "50..12000000"},
    {"serial:/dev/x?parity=mark", TN_EINVAL, "bad parity 'mark'"},
    {"serial:/dev/x?stop=3", TN_EINVAL, "bad stop bits '3'"},
    {"serial:/dev/x?data=9", TN_EINVAL, "bad data bits '9'"},
    {"serial:/dev/x?speed=9600", TN_EINVAL,
     "unknown parameter 'speed' (known: baud, data, parity, stop, "
     "latency_ms)"},
    {"serial:/dev/x?baud=9600&baud=115200", TN_EINVAL,
     "parameter 'baud' given twice"},
    {"serial:/dev/x?latency_ms=-1", TN_EINVAL, "bad latency_ms '-1'"},
    {"serial:/dev/x?latency_ms=10001", TN_EINVAL, "0..10000"},
    {"tcp:127.0.0.1", TN_EINVAL, "expected tcp:HOST:PORT"},
    {"tcp::502", TN_EINVAL, "expected tcp:HOST:PORT"},
    {"tcp:host:0", TN_EINVAL, "port 1..65535"},
    {"tcp:host:65536", TN_EINVAL, "port 1..65535"},
    {"tcp:host:80x", TN_EINVAL, "port 1..65535"},
    {"tcp:host:80?parity=even", TN_EINVAL, "unknown parameter 'parity'"},
    {"null:x", TN_EINVAL, "takes no target"},
    {"null:?bitrate=5", TN_EINVAL, "unknown parameter 'bitrate'"},
    {"can:can0", TN_ENOTSUP,
     "link scheme 'can' is not implemented yet (known: serial, tcp, "
#ifdef TN_HAVE_LIBUSB
     "usb, "
#endif
     "null)"},
    {"slcan:/dev/ttyACM1?bitrate=1000000", TN_ENOTSUP,
     "link scheme 'slcan' is not implemented yet"},
    {"hid:04d8:00dd", TN_ENOTSUP, "link scheme 'hid' is not implemented yet"},
    {"ftp:host", TN_ENOTSUP, "unknown link scheme 'ftp' (known: serial, tcp"},
#ifdef TN_HAVE_LIBUSB
    {"usb:1ffb", TN_EINVAL, "expected usb:VID:PID[:SERIAL]"},
    {"usb:zz:0089", TN_EINVAL, "expected usb:VID:PID[:SERIAL]"},
    {"usb:1ffb:12345", TN_EINVAL, "expected usb:VID:PID[:SERIAL]"},
    {"usb:1ffb:0089?timeout=1", TN_EINVAL, "unknown parameter 'timeout'"},
#else
    {"usb:1ffb:0089", TN_ENOTSUP, "built without libusb"},
#endif
};

static void test_uri_check_refuses(void **state) {
  (void)state;
  char why[200];
  for (size_t i = 0; i < sizeof bad_uris / sizeof *bad_uris; i++) {
    const bad_uri *b = &bad_uris[i];
    int rc = tn_link_uri_check(b->uri, NULL, why, sizeof why);
    if (rc != b->code || !strstr(why, b->why))
      fprintf(stderr, "'%s' -> %s: '%s' (want %s '%s')\n", b->uri,
              tn_err_name(rc), why, tn_err_name(b->code), b->why);
    assert_int_equal(rc, b->code);
    assert_non_null(strstr(why, b->why));
  }
  /* A short buffer still gets a terminated, truncated reason. */
  char small[8];
  memset(small, 'x', sizeof small);
  assert_int_equal(tn_link_uri_check("can:can0", NULL, small, sizeof small),
                   TN_ENOTSUP);
  assert_int_equal(small[7], '\0');
  assert_int_equal(tn_link_uri_check(NULL, NULL, why, sizeof why), TN_EINVAL);
}

/* Every URI the check refuses, open refuses with the same code and the same
 * reason; URIs the check accepts get past validation in open (they fail, if
 * at all, on the OS: no such port, connection refused). */
static void test_uri_check_agrees_with_open(void **state) {
  (void)state;
  char why[200];
  for (size_t i = 0; i < sizeof bad_uris / sizeof *bad_uris; i++) {
    const bad_uri *b = &bad_uris[i];
    assert_int_equal(tn_link_uri_check(b->uri, NULL, why, sizeof why), b->code);
    tn_link *l = (tn_link *)0x1;
    tn_link_err e;
    int rc = tn_link_open(b->uri, NULL, 200, &l, &e);
    if (rc != b->code || !strstr(e.msg, why))
      fprintf(stderr, "'%s': open %s '%s', check '%s'\n", b->uri,
              tn_err_name(rc), e.msg, why);
    assert_int_equal(rc, b->code);
    assert_null(l);
    assert_non_null(strstr(e.msg, why));
  }
  static const char *const os_only[] = {
      "serial:/dev/tendon-no-such-port?parity=even&stop=2",
      "serial:/dev/tendon-no-such-port?latency_ms=5&data=7"};
  for (size_t i = 0; i < 2; i++) {
    assert_int_equal(tn_link_uri_check(os_only[i], NULL, why, sizeof why), 0);
    tn_link *l = NULL;
    tn_link_err e;
    assert_int_equal(tn_link_open(os_only[i], NULL, 200, &l, &e), TN_ENOENT);
    assert_int_equal(e.os_errno, ENOENT);
  }
  /* The same holds on a pty that exists: check 0, open 0, and the line
   * settings the check accepted are the ones the kernel got. */
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  char uri[256];
  snprintf(uri, sizeof uri, "serial:%s?baud=57600&stop=2&parity=even",
           p->slave_path);
  assert_int_equal(tn_link_uri_check(uri, NULL, why, sizeof why), 0);
  tn_link *l = open_ok(uri);
  struct termios t;
  assert_int_equal(tcgetattr(p->slave, &t), 0);
  assert_int_equal(cfgetospeed(&t), B57600);
  assert_int_equal(t.c_cflag & CSTOPB, CSTOPB);
  assert_int_equal(tn_link_line(l)->parity, TN_PARITY_EVEN);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

/* ---- transport latency -------------------------------------------------- */

static void test_latency_uri(void **state) {
  (void)state;
  tn_link *l = open_ok("null:");
  assert_int_equal(tn_link_latency_ns(l), 0);
  tn_link_close(l);
  l = open_ok("null:?latency_ms=7&baud=9600");
  assert_int_equal(tn_link_latency_ns(l), 7 * TN_NS_PER_MS);
  /* the generic key never reaches the backend's line settings */
  assert_int_equal(tn_link_line(l)->baud, 9600);
  tn_link_close(l);

  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  l = open_ok(p->uri); /* a pty has no latency timer */
  assert_int_equal(tn_link_latency_ns(l), 0);
  tn_link_close(l);
  char uri[256];
  snprintf(uri, sizeof uri, "%s&latency_ms=16", p->uri);
  l = open_ok(uri);
  assert_int_equal(tn_link_latency_ns(l), 16 * TN_NS_PER_MS);
  assert_int_equal(tn_link_line(l)->baud, 115200);
  tn_link_close(l);
  snprintf(uri, sizeof uri, "%s&latency_ms=0", p->uri);
  l = open_ok(uri);
  assert_int_equal(tn_link_latency_ns(l), 0);
  tn_link_close(l);
  tn_hwtest_pty_close(p);

  int port;
  int ls = listen_loopback(&port);
  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d?latency_ms=12", port);
  l = open_ok(uri);
  assert_int_equal(tn_link_latency_ns(l), 12 * TN_NS_PER_MS);
  assert_int_equal(tn_link_byte_time_ns(l), 0); /* latency is not a baud */
  tn_link_close(l);
  close(ls);
}

static void test_latency_sysfs(void **state) {
  (void)state;
  char *root = tn_test_tmpdir();
  assert_non_null(root);
  /* ftdi_sio: the attribute sits on the usb-serial port device that the
   * tty's "device" link points at. */
  mkdirs(root, "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0/tty/ttyUSB0");
  put_file(root, "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0/latency_timer", "16\n");
  mkdirs(root, "class/tty");
  put_link(root, "class/tty/ttyUSB0",
           "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0/tty/ttyUSB0");
  put_link(root, "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0/tty/ttyUSB0/device",
           "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0");
  tn_ns ns = -1;
  assert_int_equal(tn_serial_latency_sysfs(root, "ttyUSB0", &ns), 0);
  assert_int_equal(ns, 16 * TN_NS_PER_MS);
  put_file(root, "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0/latency_timer", "1");
  assert_int_equal(tn_serial_latency_sysfs(root, "ttyUSB0", &ns), 0);
  assert_int_equal(ns, 1 * TN_NS_PER_MS);
  /* values the driver never writes */
  static const char *const junk[] = {"", "abc\n", "300\n", "-1\n", "16 ms\n"};
  for (size_t i = 0; i < sizeof junk / sizeof *junk; i++) {
    put_file(root, "devices/pci0/usb1/1-2/1-2:1.0/ttyUSB0/latency_timer",
             junk[i]);
    ns = 5;
    assert_int_equal(tn_serial_latency_sysfs(root, "ttyUSB0", &ns), TN_EINVAL);
    assert_int_equal(ns, 5);
  }
  /* a CDC-ACM port: a device without the attribute */
  mkdirs(root, "devices/pci0/usb1/1-3/1-3:1.0/tty/ttyACM0");
  put_link(root, "class/tty/ttyACM0",
           "devices/pci0/usb1/1-3/1-3:1.0/tty/ttyACM0");
  put_link(root, "devices/pci0/usb1/1-3/1-3:1.0/tty/ttyACM0/device",
           "devices/pci0/usb1/1-3/1-3:1.0");
  assert_int_equal(tn_serial_latency_sysfs(root, "ttyACM0", &ns), TN_ENOENT);
  assert_int_equal(tn_serial_latency_sysfs(root, "ttyUSB9", &ns), TN_ENOENT);
  /* names that would leave class/tty */
  assert_int_equal(tn_serial_latency_sysfs(root, "../x", &ns), TN_EINVAL);
  assert_int_equal(tn_serial_latency_sysfs(root, "..", &ns), TN_EINVAL);
  assert_int_equal(tn_serial_latency_sysfs(root, "", &ns), TN_EINVAL);
  tn_test_rmdir(root);
  free(root);
}

/* ---- hostile peers ------------------------------------------------------ */

typedef struct flooder {
  int fd;
  pthread_t thread;
  pthread_mutex_t mu;
  pthread_cond_t cv;
  int stop;
  uint64_t sent;
} flooder;

/* Sends as fast as the socket takes it until told to stop or the link end
 * goes away: the peer that once kept tcp_flush reading for 40 s. */
static void *flood_main(void *arg) {
  flooder *f = arg;
  uint8_t buf[16384];
  memset(buf, 0xA5, sizeof buf);
  for (;;) {
    pthread_mutex_lock(&f->mu);
    int stop = f->stop;
    pthread_mutex_unlock(&f->mu);
    if (stop)
      break;
    struct pollfd pf = {.fd = f->fd, .events = POLLOUT};
    if (poll(&pf, 1, 20) <= 0)
      continue;
    ssize_t r = send(f->fd, buf, sizeof buf, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (r < 0 && errno != EAGAIN && errno != EINTR)
      break;
    if (r > 0) {
      pthread_mutex_lock(&f->mu);
      f->sent += (uint64_t)r;
      pthread_cond_broadcast(&f->cv);
      pthread_mutex_unlock(&f->mu);
    }
  }
  return NULL;
}

/* Wait (at most 2 s) until the flooder has put `bytes` on the wire; the
 * count reached. */
static uint64_t flood_wait_sent(flooder *f, uint64_t bytes) {
  struct timespec until;
  clock_gettime(CLOCK_REALTIME, &until);
  until.tv_sec += 2;
  pthread_mutex_lock(&f->mu);
  while (f->sent < bytes &&
         pthread_cond_timedwait(&f->cv, &f->mu, &until) == 0) {
  }
  uint64_t n = f->sent;
  pthread_mutex_unlock(&f->mu);
  return n;
}

static tn_link *flood_open(flooder *f, int *ls) {
  int port;
  *ls = listen_loopback(&port);
  char uri[64];
  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d", port);
  tn_link *l = open_ok(uri);
  memset(f, 0, sizeof *f);
  pthread_mutex_init(&f->mu, NULL);
  pthread_cond_init(&f->cv, NULL);
  f->fd = accept(*ls, NULL, NULL);
  assert_true(f->fd >= 0);
  assert_int_equal(pthread_create(&f->thread, NULL, flood_main, f), 0);
  /* Wait (bounded) until the flood is on: the socket holds input. */
  uint8_t one;
  assert_int_equal(
      tn_link_read(l, &one, 1, tn_clock_now() + 2 * TN_NS_PER_S, 0), 1);
  assert_int_equal(one, 0xA5);
  return l;
}

static void flood_close(flooder *f, tn_link *l, int ls) {
  pthread_mutex_lock(&f->mu);
  f->stop = 1;
  pthread_mutex_unlock(&f->mu);
  pthread_join(f->thread, NULL);
  pthread_mutex_destroy(&f->mu);
  pthread_cond_destroy(&f->cv);
  close(f->fd);
  tn_link_close(l);
  close(ls);
}

static void test_tcp_flood_flush_bounded(void **state) {
  (void)state;
  flooder f;
  int ls;
  tn_link *l = flood_open(&f, &ls);
  /* Let the flood fill the socket buffers beyond the flush bound (loopback
   * buffers hold hundreds of KiB), so the flush meets more than it may
   * read. */
  assert_true(flood_wait_sent(&f, 4 * TN_LINK_FLUSH_MAX) >=
              4 * TN_LINK_FLUSH_MAX);
  tn_ns t0 = tn_clock_now();
  int rc = tn_link_flush(l);
  tn_ns dt = tn_clock_now() - t0;
  assert_int_equal(rc, TN_EIO);
  assert_non_null(strstr(tn_link_last_err(l)->msg, "peer floods input"));
  /* Copying 64 KiB takes microseconds; a loaded machine gets the slack. */
  assert_true(dt < SLACK_NS);
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_int_equal(st.errors, 1);
  /* Again and again while the flood goes on: each flush bounded. */
  for (int i = 0; i < 20; i++) {
    t0 = tn_clock_now();
    rc = tn_link_flush(l);
    assert_true(rc == 0 || rc == TN_EIO);
    assert_true(tn_clock_now() - t0 < SLACK_NS);
  }
  flood_close(&f, l, ls);
}

static void test_tcp_flood_read_deadline(void **state) {
  (void)state;
  flooder f;
  int ls;
  tn_link *l = flood_open(&f, &ls);
  /* A frame-sized read returns its bytes at once. */
  uint8_t small[16];
  assert_int_equal(
      tn_link_read(l, small, sizeof small, tn_clock_now() + TN_NS_PER_S, 0),
      16);
  assert_int_equal(small[15], 0xA5);
  /* A read larger than the flood delivers by its deadline returns at the
   * deadline with what came, not when the peer stops. */
  size_t big = (size_t)64 << 20;
  uint8_t *buf = malloc(big);
  assert_non_null(buf);
  tn_ns t0 = tn_clock_now();
  int rc = tn_link_read(l, buf, big, t0 + 50 * TN_NS_PER_MS, 0);
  tn_ns dt = tn_clock_now() - t0;
  assert_true(rc > 0);
  assert_true((size_t)rc < big);
  assert_true(dt < 50 * TN_NS_PER_MS + SLACK_NS);
  free(buf);
  flood_close(&f, l, ls);
}

static void test_tcp_write_peer_never_reads(void **state) {
  (void)state;
  int port;
  int ls = listen_loopback(&port);
  char uri[64];
  snprintf(uri, sizeof uri, "tcp:127.0.0.1:%d", port);
  tn_link *l = open_ok(uri);
  int peer = accept(ls, NULL, NULL);
  assert_true(peer >= 0);
  /* More than loopback socket buffers hold: the write must give up. */
  size_t n = (size_t)64 << 20;
  uint8_t *buf = calloc(1, n);
  assert_non_null(buf);
  tn_ns t0 = tn_clock_now();
  int rc = tn_link_write(l, buf, n, t0 + 100 * TN_NS_PER_MS);
  tn_ns dt = tn_clock_now() - t0;
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_true(dt >= 100 * TN_NS_PER_MS - TN_NS_PER_MS);
  assert_true(dt < 100 * TN_NS_PER_MS + SLACK_NS);
  assert_non_null(strstr(tn_link_last_err(l)->msg, "by the deadline"));
  free(buf);
  tn_link_close(l);
  close(peer);
  close(ls);
}

static void test_pty_write_master_never_reads(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  tn_link *l = open_ok(p->uri);
  /* A pty buffers a few KiB; 1 MiB cannot fit while nobody reads. */
  size_t n = (size_t)1 << 20;
  uint8_t *buf = malloc(n);
  assert_non_null(buf);
  for (size_t i = 0; i < n; i++)
    buf[i] = (uint8_t)(i * 7);
  tn_ns t0 = tn_clock_now();
  int rc = tn_link_write(l, buf, n, t0 + 80 * TN_NS_PER_MS);
  tn_ns dt = tn_clock_now() - t0;
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_true(dt >= 80 * TN_NS_PER_MS - TN_NS_PER_MS);
  assert_true(dt < 80 * TN_NS_PER_MS + SLACK_NS);
  tn_link_stats st;
  tn_link_stats_get(l, &st);
  assert_true(st.bytes_tx > 0 && st.bytes_tx < n);
  assert_int_equal(st.timeouts, 1);
  /* The wire holds exactly the bytes the link says went out, in order. */
  uint8_t *got = malloc(n);
  assert_non_null(got);
  size_t m = 0;
  for (;;) {
    struct pollfd pf = {.fd = p->master, .events = POLLIN};
    if (poll(&pf, 1, 100) <= 0)
      break;
    ssize_t r = read(p->master, got + m, n - m);
    if (r <= 0)
      break;
    m += (size_t)r;
  }
  assert_int_equal(m, st.bytes_tx);
  assert_memory_equal(got, buf, m);
  /* A stuck-full pty still closes at once (the close does not wait for
   * output that cannot leave). */
  assert_int_equal(tn_link_write(l, buf, n, tn_clock_now() + 20 * TN_NS_PER_MS),
                   TN_ETIMEOUT);
  t0 = tn_clock_now();
  tn_link_close(l);
  assert_true(tn_clock_now() - t0 < SLACK_NS);
  free(got);
  free(buf);
  tn_hwtest_pty_close(p);
}

/* A fake output queue: reports `queued` bytes until `empty_after` polls
 * have been made (never, when < 0), or an error. */
typedef struct fake_q {
  int queued, empty_after, polls, err;
} fake_q;

static int fake_outq(void *user, int *q) {
  fake_q *f = user;
  f->polls++;
  if (f->err)
    return f->err;
  *q = f->empty_after >= 0 && f->polls > f->empty_after ? 0 : f->queued;
  return 0;
}

static void test_drain_deadline(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  tn_link *l = open_ok(p->uri);
  /* A stuck adapter: output that never leaves. Drain gives up at its
   * deadline and says how much was left. */
  fake_q f = {.queued = 300, .empty_after = -1};
  tn_ns t0 = tn_clock_now();
  int rc = tn_serial_drain_wait(l, fake_outq, &f, t0 + 60 * TN_NS_PER_MS);
  tn_ns dt = tn_clock_now() - t0;
  assert_int_equal(rc, TN_ETIMEOUT);
  assert_true(dt >= 60 * TN_NS_PER_MS);
  assert_true(dt < 60 * TN_NS_PER_MS + SLACK_NS);
  assert_non_null(strstr(tn_link_last_err(l)->msg,
                         "300 bytes still queued at the deadline"));
  /* polled, not spun: at most one poll per 50 us, at least a few */
  assert_true(f.polls >= 3);
  assert_true(f.polls <= 60 * 20 + 2);
  /* A queue that empties: done as soon as it reports 0. */
  f = (fake_q){.queued = 10, .empty_after = 3};
  assert_int_equal(
      tn_serial_drain_wait(l, fake_outq, &f, tn_clock_now() + TN_NS_PER_S), 0);
  assert_int_equal(f.polls, 4);
  /* A deadline already past: one look, then the answer. */
  f = (fake_q){.queued = 1, .empty_after = -1};
  assert_int_equal(
      tn_serial_drain_wait(l, fake_outq, &f, tn_clock_now() - TN_NS_PER_MS),
      TN_ETIMEOUT);
  assert_int_equal(f.polls, 1);
  /* An unplugged adapter. */
  f = (fake_q){.err = -EIO};
  assert_int_equal(
      tn_serial_drain_wait(l, fake_outq, &f, tn_clock_now() + TN_NS_PER_S),
      TN_EGONE);
  /* The real drain on a pty whose master never reads: the pty keeps no
   * output queue (what did not fit was refused by write), so drain
   * answers at once, and never waits past its deadline either way. */
  uint8_t buf[65536];
  memset(buf, 0x42, sizeof buf);
  assert_int_equal(
      tn_link_write(l, buf, sizeof buf, tn_clock_now() + 20 * TN_NS_PER_MS),
      TN_ETIMEOUT);
  t0 = tn_clock_now();
  rc = tn_link_drain(l, t0 + 50 * TN_NS_PER_MS);
  assert_true(rc == 0 || rc == TN_ETIMEOUT);
  assert_true(tn_clock_now() - t0 < 50 * TN_NS_PER_MS + SLACK_NS);
  /* Unplugged: the queue cannot be asked, and that is said. */
  tn_hwtest_pty_hangup(p);
  t0 = tn_clock_now();
  rc = tn_link_drain(l, t0 + 5 * TN_NS_PER_S);
  assert_true(rc == 0 || rc == TN_EGONE || rc == TN_EIO);
  assert_true(tn_clock_now() - t0 < SLACK_NS);
  tn_link_close(l);
  tn_hwtest_pty_close(p);
}

/* What was written before close reaches the other end: close bounds its
 * wait for pending output, but must not discard what already left (on a
 * pty, a TCOFLUSH at close would empty the master's unread input: the last
 * command of every `hw move`). */
static void test_close_keeps_written_bytes(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  assert_non_null(p);
  /* The kernel moves pty bytes to the reader's side a moment after the
   * write, so a discard at close loses them only when it comes first:
   * many write-and-close rounds make that race show. */
  for (int round = 0; round < 200; round++) {
    tn_link *l = open_ok(p->uri);
    uint8_t cmd[] = {0x87, 0x00, 0x12, 0x00, 0x84, 0x00, 0x48, 0x33};
    cmd[1] = (uint8_t)round;
    assert_int_equal(
        tn_link_write(l, cmd, sizeof cmd, tn_clock_now() + TN_NS_PER_S), 0);
    tn_link_close(l);
    uint8_t got[sizeof cmd];
    size_t n = tn_hwtest_master_read(p, got, sizeof got, 1000);
    if (n != sizeof cmd)
      fprintf(stderr, "round %d: %zu of %zu bytes arrived\n", round, n,
              sizeof cmd);
    assert_int_equal(n, sizeof cmd);
    assert_memory_equal(got, cmd, sizeof cmd);
  }
  tn_hwtest_pty_close(p);
}

static void test_null_never_blocks(void **state) {
  (void)state;
  tn_link *l = open_ok("null:?baud=1000000");
  uint8_t b[4] = {1, 2, 3, 4};
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_link_write(l, b, 4, t0 + TN_NS_PER_S), 0);
  assert_int_equal(tn_link_read(l, b, 4, t0 + 5 * TN_NS_PER_S, 0), TN_ETIMEOUT);
  assert_int_equal(tn_link_flush(l), 0);
  assert_int_equal(tn_link_drain(l, t0 + 5 * TN_NS_PER_S), 0);
  assert_true(tn_clock_now() - t0 < SLACK_NS);
  tn_link_close(l);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_byte_time),
      cmocka_unit_test(test_uri_parse),
      cmocka_unit_test(test_uri_errors),
      cmocka_unit_test(test_open_errors_keep_errno),
      cmocka_unit_test(test_serial_line_settings),
      cmocka_unit_test(test_serial_exclusive),
      cmocka_unit_test(test_serial_write_read),
      cmocka_unit_test(test_serial_deadline),
      cmocka_unit_test(test_serial_interbyte),
      cmocka_unit_test(test_serial_unplug),
      cmocka_unit_test(test_fault_injection),
      cmocka_unit_test(test_wrapper_checks),
      cmocka_unit_test(test_tcp_link),
      cmocka_unit_test(test_usb_uri),
      cmocka_unit_test(test_port_list),
      cmocka_unit_test(test_contract_serial),
      cmocka_unit_test(test_contract_tcp),
      cmocka_unit_test(test_uri_check_accepts),
      cmocka_unit_test(test_uri_check_refuses),
      cmocka_unit_test(test_uri_check_agrees_with_open),
      cmocka_unit_test(test_latency_uri),
      cmocka_unit_test(test_latency_sysfs),
      cmocka_unit_test(test_tcp_flood_flush_bounded),
      cmocka_unit_test(test_tcp_flood_read_deadline),
      cmocka_unit_test(test_tcp_write_peer_never_reads),
      cmocka_unit_test(test_pty_write_master_never_reads),
      cmocka_unit_test(test_drain_deadline),
      cmocka_unit_test(test_close_keeps_written_bytes),
      cmocka_unit_test(test_null_never_blocks),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
