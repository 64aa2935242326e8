/* serial: links: a tty in raw mode (USB CDC-ACM, FTDI/CH340 adapters, a
 * board UART, a pseudo-terminal). Takes the port exclusively, sets the line
 * from the URI (any baud: Bxxx where a constant exists, termios2 BOTHER
 * otherwise, see link_serial_os.h) and does its I/O with the shared poll
 * loops in link_fd.c. It does not toggle DTR/RTS or drive RS-485 direction
 * pins: the half-duplex adapters bus servos use switch direction in
 * hardware, and drivers call drain before they wait for a reply.
 *
 * Nothing here calls tcdrain: it waits with no timeout, and output held by
 * flow control or a stuck USB adapter would hold the caller forever. Drain
 * polls the output queue against its deadline instead, and close gives
 * pending output a short, bounded time and then discards it, because
 * close() on a tty with output pending waits the port's closing_wait (30 s
 * by default). The latency an FTDI adapter adds to every reply (its
 * latency timer, 16 ms unless changed) is read from sysfs at open. */
#define TN_LOG_TAG "link.serial"
#include "hw/link.h"
#include "hw/link_fd.h"
#include "hw/link_serial_os.h"

#include "core/err.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

typedef struct serial_priv {
  int fd;
  int no_lsr; /* TIOCSERGETLSR refused once: the driver does not have it */
  char path[TN_LINK_URI_MAX];
} serial_priv;

static const struct {
  uint32_t baud;
  speed_t code;
} std_bauds[] = {
    {50, B50},           {75, B75},           {110, B110},
    {134, B134},         {150, B150},         {200, B200},
    {300, B300},         {600, B600},         {1200, B1200},
    {1800, B1800},       {2400, B2400},       {4800, B4800},
    {9600, B9600},       {19200, B19200},     {38400, B38400},
    {57600, B57600},     {115200, B115200},   {230400, B230400},
    {460800, B460800},   {500000, B500000},   {576000, B576000},
    {921600, B921600},   {1000000, B1000000}, {1152000, B1152000},
    {1500000, B1500000}, {2000000, B2000000}, {2500000, B2500000},
    {3000000, B3000000}, {3500000, B3500000}, {4000000, B4000000},
};

static int apply_line(tn_link *l, int fd, const tn_line_settings *s) {
  serial_priv *p = tn_link_priv(l);
  struct termios t;
  if (tcgetattr(fd, &t) < 0)
    return tn_link_fail(l, TN_EIO, errno, "tcgetattr %s", p->path);
  cfmakeraw(&t);
  t.c_cflag |= CLOCAL | CREAD;
  t.c_cflag &= ~(tcflag_t)(CSIZE | PARENB | PARODD | CSTOPB | CRTSCTS);
  static const tcflag_t sizes[] = {CS5, CS6, CS7, CS8};
  t.c_cflag |= sizes[s->data_bits - 5];
  if (s->parity != TN_PARITY_NONE) {
    t.c_cflag |= PARENB;
    if (s->parity == TN_PARITY_ODD)
      t.c_cflag |= PARODD;
    t.c_iflag |= INPCK;
  }
  if (s->stop_bits == 2)
    t.c_cflag |= CSTOPB;
  t.c_iflag &= ~(tcflag_t)(IXON | IXOFF | IXANY);
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  speed_t code = 0;
  int standard = 0;
  for (size_t i = 0; i < sizeof std_bauds / sizeof std_bauds[0]; i++)
    if (std_bauds[i].baud == s->baud) {
      code = std_bauds[i].code;
      standard = 1;
    }
  /* A non-standard rate goes in through termios2 after the rest is set;
   * B38400 is only a stand-in value that tcsetattr accepts on every tty. */
  if (cfsetispeed(&t, standard ? code : B38400) < 0 ||
      cfsetospeed(&t, standard ? code : B38400) < 0)
    return tn_link_fail(l, TN_EINVAL, errno, "set baud %u on %s", s->baud,
                        p->path);
  if (tcsetattr(fd, TCSANOW, &t) < 0)
    return tn_link_fail(l, TN_EIO, errno, "tcsetattr %s", p->path);
  if (!standard) {
    uint32_t is = 0, os = 0;
    if (tn_serial_set_baud_other(fd, s->baud) < 0)
      return tn_link_fail(l, TN_EINVAL, errno, "set baud %u on %s", s->baud,
                          p->path);
    if (tn_serial_get_baud2(fd, &is, &os) < 0)
      return tn_link_fail(l, TN_EIO, errno, "read back baud of %s", p->path);
    /* Drivers that cannot divide their clock to the rate pick the nearest
     * one they can; more than 3% off and the device will not understand. */
    uint32_t lo = s->baud - s->baud / 33, hi = s->baud + s->baud / 33;
    if (os < lo || os > hi)
      return tn_link_fail(l, TN_EINVAL, 0,
                          "%s: baud %u not supported (the port set %u)",
                          p->path, s->baud, os);
  }
  tn_link_line_set_current(l, s);
  return 0;
}

static int serial_open(tn_link *l, const tn_link_uri *uri,
                       const tn_line_settings *line, tn_ns deadline) {
  serial_priv *p = tn_link_priv(l);
  p->fd = -1;
  /* serial_check has run: the target names a port and every parameter is
   * a line setting. */
  snprintf(p->path, sizeof p->path, "%s", uri->target);
  int fd = open(p->path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    int e = errno;
    return tn_link_fail(l, tn_err_from_errno(e), e, "open %s", p->path);
  }
  int rc;
  if (!isatty(fd)) {
    rc = tn_link_fail(l, TN_EINVAL, ENOTTY, "open %s", p->path);
    goto fail;
  }
  /* TIOCEXCL refuses further opens by other users, but not by root; the
   * advisory lock also stops a second tendon (or pyserial's exclusive mode)
   * running as root. */
  if (flock(fd, LOCK_EX | LOCK_NB) < 0) {
    int e = errno;
    rc = tn_link_fail(l, e == EWOULDBLOCK ? TN_EBUSY : TN_EIO, e,
                      "open %s: in use by another program; lock", p->path);
    goto fail;
  }
  if (ioctl(fd, TIOCEXCL) < 0) {
    rc = tn_link_fail(l, TN_EIO, errno, "TIOCEXCL %s", p->path);
    goto fail;
  }
  if ((rc = apply_line(l, fd, line)) < 0)
    goto fail;
  /* Whatever a previous program left in the buffers is not for us. */
  if (tcflush(fd, TCIOFLUSH) < 0) {
    rc = tn_link_fail(l, TN_EIO, errno, "tcflush %s", p->path);
    goto fail;
  }
  p->fd = fd;
  /* Linux names the adapter's latency timer on the tty's device; a port
   * without one (CDC-ACM, CH340, a board UART, a pty) adds none worth
   * knowing. Best effort: a link works the same without it. */
  char real[PATH_MAX];
  if (realpath(p->path, real)) {
    const char *name = strrchr(real, '/');
    tn_ns lat = 0;
    if (tn_serial_latency_sysfs("/sys", name ? name + 1 : real, &lat) == 0)
      tn_link_latency_set(l, lat);
  }
  return 0;
fail:
  ioctl(fd, TIOCNXCL);
  close(fd);
  return rc;
}

/* Bytes the OS still holds for the wire: the tty's output queue, and, where
 * the driver can tell (serial-core UARTs, ftdi_sio), one more while the
 * transmitter itself is not empty. 0, or -errno. */
static int fd_outq(void *user, int *queued) {
  serial_priv *p = user;
  int n = 0;
  if (ioctl(p->fd, TIOCOUTQ, &n) < 0)
    return -errno;
  if (n == 0 && !p->no_lsr) {
    unsigned lsr = 0;
    if (ioctl(p->fd, TIOCSERGETLSR, &lsr) < 0) {
      if (errno != ENOTTY && errno != EINVAL)
        return -errno;
      p->no_lsr = 1; /* CDC-ACM, ptys, most USB adapters */
    } else if (!(lsr & TIOCSER_TEMT)) {
      n = 1;
    }
  }
  *queued = n < 0 ? 0 : n;
  return 0;
}

int tn_serial_drain_wait(tn_link *l, tn_serial_outq_fn outq, void *user,
                         tn_ns deadline) {
  tn_ns byte_ns = tn_link_byte_time_ns(l);
  for (;;) {
    int q = 0;
    int rc = outq(user, &q);
    if (rc < 0)
      return tn_link_fail(l, rc == -EIO ? TN_EGONE : TN_EIO, -rc, "drain %s",
                          tn_link_uri_text(l));
    if (q == 0)
      return 0;
    tn_ns now = tn_clock_now();
    if (now >= deadline)
      return tn_link_fail(l, TN_ETIMEOUT, 0,
                          "drain %s: %d bytes still queued at the deadline "
                          "(output held by flow control, or the adapter is "
                          "stuck)",
                          tn_link_uri_text(l), q);
    /* Sleep about as long as the queue takes to leave, within 50 us..2 ms
     * (the queue is polled, not waited on) and never past the deadline. */
    tn_ns nap = byte_ns > 0 ? (tn_ns)q * byte_ns : 2 * TN_NS_PER_MS;
    if (nap < 50 * 1000)
      nap = 50 * 1000;
    if (nap > 2 * TN_NS_PER_MS)
      nap = 2 * TN_NS_PER_MS;
    if (nap > deadline - now)
      nap = deadline - now;
    struct timespec ts = {.tv_sec = (time_t)(nap / TN_NS_PER_S),
                          .tv_nsec = (long)(nap % TN_NS_PER_S)};
    nanosleep(&ts, NULL); /* EINTR: the loop checks the deadline again */
  }
}

static int serial_drain(tn_link *l, tn_ns deadline) {
  serial_priv *p = tn_link_priv(l);
  return tn_serial_drain_wait(l, fd_outq, p, deadline);
}

/* How long close lets pending output leave before it discards it: twice its
 * wire time plus 20 ms, at most half a second. */
#define CLOSE_DRAIN_MAX_NS (500 * TN_NS_PER_MS)

static void serial_close(tn_link *l) {
  serial_priv *p = tn_link_priv(l);
  if (p->fd < 0)
    return;
  /* The last command (a stop, torque off) should still reach the wire, but
   * close() itself must not wait on a port that cannot send. Discard only
   * what is still stuck after the allowance: TCOFLUSH is not harmless when
   * nothing is queued, because on a pty it empties the other side's unread
   * input, which is where every byte already written is. */
  int q = 0;
  if (ioctl(p->fd, TIOCOUTQ, &q) == 0 && q > 0) {
    tn_ns budget = 20 * TN_NS_PER_MS + 2 * (tn_ns)q * tn_link_byte_time_ns(l);
    if (budget > CLOSE_DRAIN_MAX_NS)
      budget = CLOSE_DRAIN_MAX_NS;
    if (tn_serial_drain_wait(l, fd_outq, p, tn_clock_now() + budget) ==
        TN_ETIMEOUT)
      tcflush(p->fd, TCOFLUSH);
  }
  /* Clear the exclusive flag: it lives on the tty, not on our descriptor,
   * and would outlast us while anyone else holds the port open. */
  ioctl(p->fd, TIOCNXCL);
  close(p->fd);
  p->fd = -1;
}

int tn_serial_latency_sysfs(const char *sysfs_root, const char *tty_name,
                            tn_ns *latency_ns) {
  if (!sysfs_root || !tty_name || !latency_ns || !tty_name[0] ||
      strchr(tty_name, '/') || !strcmp(tty_name, ".") ||
      !strcmp(tty_name, ".."))
    return TN_EINVAL;
  /* ftdi_sio puts latency_timer (ms, 1..255; "1" while ASYNC_LOW_LATENCY
   * is set) on the usb-serial port device, which is the tty's "device"
   * (the same file as /sys/bus/usb-serial/devices/ttyUSB0/latency_timer). */
  char path[PATH_MAX];
  if (snprintf(path, sizeof path, "%s/class/tty/%s/device/latency_timer",
               sysfs_root, tty_name) >= (int)sizeof path)
    return TN_EINVAL;
  FILE *f = fopen(path, "r");
  if (!f)
    return TN_ENOENT;
  char buf[32];
  size_t n = fread(buf, 1, sizeof buf - 1, f);
  fclose(f);
  buf[n] = '\0';
  buf[strcspn(buf, "\r\n")] = '\0';
  char *end;
  errno = 0;
  long ms = strtol(buf, &end, 10);
  if (buf[0] < '0' || buf[0] > '9' || *end || errno || ms < 0 || ms > 255)
    return TN_EINVAL;
  *latency_ns = (tn_ns)ms * TN_NS_PER_MS;
  return 0;
}

static int serial_write(tn_link *l, const uint8_t *buf, size_t len,
                        size_t *sent, tn_ns deadline) {
  serial_priv *p = tn_link_priv(l);
  return tn_fd_write(l, p->fd, 0, buf, len, sent, deadline);
}

static int serial_read(tn_link *l, uint8_t *buf, size_t len, tn_ns deadline,
                       tn_ns interbyte_ns) {
  serial_priv *p = tn_link_priv(l);
  return tn_fd_read(l, p->fd, 0, buf, len, deadline, interbyte_ns);
}

static int serial_flush(tn_link *l) {
  serial_priv *p = tn_link_priv(l);
  if (tcflush(p->fd, TCIFLUSH) < 0) {
    int e = errno;
    return tn_link_fail(l, e == EIO ? TN_EGONE : TN_EIO, e, "tcflush %s",
                        p->path);
  }
  return 0;
}

static int serial_check(const tn_link_uri *uri, const tn_line_settings *line,
                        char *why, size_t n) {
  static const char *const known[] = {"baud", "data", "parity", "stop", NULL};
  int rc = tn_link_params_allowed(uri, known, why, n);
  if (rc < 0)
    return rc;
  if (uri->target[0] == '\0') {
    snprintf(why, n, "names no port (as in serial:/dev/ttyACM0)");
    return TN_EINVAL;
  }
  return 0;
}

static int serial_set_line(tn_link *l, const tn_line_settings *s) {
  serial_priv *p = tn_link_priv(l);
  return apply_line(l, p->fd, s);
}

const tn_link_ops tn_link_serial = {
    .scheme = "serial",
    .description = "serial port / tty (serial:/dev/ttyACM0?baud=115200)",
    .caps = TN_LINK_CAP_LINE | TN_LINK_CAP_DRAIN | TN_LINK_CAP_STREAM,
    .priv_size = sizeof(serial_priv),
    .max_frame = 0,
    .check = serial_check,
    .open = serial_open,
    .close = serial_close,
    .write = serial_write,
    .read = serial_read,
    .drain = serial_drain,
    .flush = serial_flush,
    .set_line = serial_set_line,
    .control = NULL,
};
