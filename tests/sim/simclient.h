/* Helpers for the sim suites (header-only, so each test_*.c stays one
 * executable): hex vectors, an emulator driven in process with an injected
 * time, and a minimal serial client written from the vendor documentation
 * (open the pty slave, termios raw mode, write the request bytes, read the
 * reply against a deadline) that knows nothing of tendon's drivers. */
#ifndef TN_TEST_SIMCLIENT_H
#define TN_TEST_SIMCLIENT_H

#include "testutil.h"

#include "core/clock.h"
#include "sim/emu.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#define SC_MS(x) ((tn_ns)(x) * TN_NS_PER_MS)
#define SC_US(x) ((tn_ns)(x) * TN_NS_PER_US)
#define SC_S(x) ((tn_ns)(x) * TN_NS_PER_S)

/* "FF FF 01 02" -> bytes; returns the count. */
static inline size_t sc_hex(const char *s, uint8_t *out) {
  size_t n = 0;
  while (*s) {
    while (*s == ' ')
      s++;
    if (!*s)
      break;
    unsigned v;
    if (sscanf(s, "%2x", &v) != 1)
      break;
    out[n++] = (uint8_t)v;
    s += 2;
  }
  return n;
}

/* "ids=1,2;baud=1000000" -> an emulator started at t = 0. */
static inline tn_emu *sc_emu(const char *driver, const char *opts) {
  static char buf[16][128];
  static tn_hw_option o[16];
  int n = 0;
  char tmp[512];
  snprintf(tmp, sizeof tmp, "%s", opts ? opts : "");
  for (char *tok = strtok(tmp, ";"); tok && n < 16; tok = strtok(NULL, ";")) {
    snprintf(buf[n], sizeof buf[n], "%s", tok);
    char *eq = strchr(buf[n], '=');
    if (!eq)
      continue;
    *eq = '\0';
    o[n].key = buf[n];
    o[n].value = eq + 1;
    n++;
  }
  tn_hw_device_config c = {.name = "dev", .driver = driver, .uri = "sim",
                           .options = o, .n_options = n};
  tn_emu *e = NULL;
  int rc = tn_emu_new(&e, &c, 0);
  if (rc != 0)
    fail_msg("tn_emu_new(%s, %s) = %d", driver, opts ? opts : "", rc);
  return e;
}

/* Send req (hex) at *t, collect everything that arrives within wait, and
 * advance *t past it. */
static inline size_t sc_xfer(tn_emu *e, tn_ns *t, const char *req,
                             uint8_t *out, size_t cap, tn_ns wait) {
  uint8_t b[512];
  size_t n = sc_hex(req, b);
  assert_int_equal(tn_emu_write(e, b, n, *t), 0);
  *t += wait;
  return tn_emu_read(e, out, cap, *t);
}

static inline void sc_hexstr(const uint8_t *d, size_t n, char *s, size_t cap) {
  size_t k = 0;
  s[0] = '\0';
  for (size_t i = 0; i < n && k + 4 < cap; i++)
    k += (size_t)snprintf(s + k, cap - k, i ? " %02X" : "%02X", d[i]);
}

/* head head ID LEN CODE params ~(ID + LEN + CODE + sum P) as hex, with
 * LEN = params + len_extra: the frame Feetech (0xFF, 2) and LX-16A (0x55, 3)
 * share, for replies the vendor docs do not list. Returns one of eight
 * rotating static strings, so a few can stand in one expression. */
static inline const char *sc_sum_frame(uint8_t head, unsigned len_extra,
                                       int id, int code,
                                       const char *params_hex) {
  static char out[8][512];
  static int k;
  char *o = out[k++ & 7];
  uint8_t p[128], b[140];
  size_t n = sc_hex(params_hex, p);
  b[0] = b[1] = head;
  b[2] = (uint8_t)id;
  b[3] = (uint8_t)(n + len_extra);
  b[4] = (uint8_t)code;
  unsigned sum = b[2] + b[3] + b[4];
  for (size_t i = 0; i < n; i++) {
    b[5 + i] = p[i];
    sum += p[i];
  }
  b[5 + n] = (uint8_t)~sum;
  sc_hexstr(b, n + 6, o, 512);
  return o;
}

/* The reply to req must be exactly want (hex; "" = nothing). */
#define SC_EXPECT(e, t, req, want)                                            \
  do {                                                                        \
    uint8_t got_[1024], want_[1024];                                          \
    size_t ng_ = sc_xfer((e), (t), (req), got_, sizeof got_, SC_MS(50));      \
    size_t nw_ = sc_hex((want), want_);                                       \
    char gs_[3100];                                                           \
    sc_hexstr(got_, ng_, gs_, sizeof gs_);                                    \
    if (ng_ != nw_ || memcmp(got_, want_, nw_) != 0)                          \
      fail_msg("request %s: got [%s], want [%s]", (req), gs_, (want));        \
  } while (0)

/* --- the documentation-written client over a real pty ------------------- */

static inline int sc_open(const char *path) {
  int fd = open(path, O_RDWR | O_NOCTTY);
  if (fd < 0)
    return -1;
  struct termios tio;
  if (tcgetattr(fd, &tio) != 0) {
    close(fd);
    return -1;
  }
  cfmakeraw(&tio);
  cfsetispeed(&tio, B115200);
  cfsetospeed(&tio, B115200);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (tcsetattr(fd, TCSANOW, &tio) != 0) {
    close(fd);
    return -1;
  }
  return fd;
}

static inline tn_ns sc_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (tn_ns)ts.tv_sec * TN_NS_PER_S + ts.tv_nsec;
}

/* Write req (hex), then read until `want` bytes came or timeout_ms passed
 * (a deadline, not a sleep). Returns the count read. */
static inline size_t sc_pty_xfer(int fd, const char *req, uint8_t *out,
                                 size_t want, int timeout_ms) {
  uint8_t b[512];
  size_t n = sc_hex(req, b);
  if (write(fd, b, n) != (ssize_t)n)
    return 0;
  size_t got = 0;
  tn_ns deadline = sc_now() + SC_MS(timeout_ms);
  while (got < want) {
    tn_ns left = deadline - sc_now();
    if (left <= 0)
      break;
    struct pollfd pf = {.fd = fd, .events = POLLIN};
    int r = poll(&pf, 1, (int)(left / TN_NS_PER_MS) + 1);
    if (r < 0 && errno == EINTR)
      continue;
    if (r <= 0)
      break;
    ssize_t k = read(fd, out + got, want - got);
    if (k > 0)
      got += (size_t)k;
  }
  return got;
}

/* Over the pty, the reply to req must be exactly want (hex). For "no
 * reply", waits quiet_ms and checks that nothing came. The 10 s deadline
 * only matters when the reply never comes: a loaded machine running the
 * suite under ASan once took over 2 s to schedule the emulator's thread. */
#define SC_PTY_EXPECT(fd, req, want, quiet_ms)                                \
  do {                                                                        \
    uint8_t got_[1024], want_[1024];                                          \
    size_t nw_ = sc_hex((want), want_);                                       \
    size_t ng_ = sc_pty_xfer((fd), (req), got_, nw_ ? nw_ : 1,                \
                             nw_ ? 10000 : (quiet_ms));                       \
    char gs_[3100];                                                           \
    sc_hexstr(got_, ng_, gs_, sizeof gs_);                                    \
    if (ng_ != nw_ || memcmp(got_, want_, nw_) != 0)                          \
      fail_msg("pty request %s: got [%s], want [%s]", (req), gs_, (want));    \
  } while (0)

#endif
