/* poll()-driven I/O against CLOCK_MONOTONIC deadlines for the fd-based
 * links. ppoll takes a timespec, so an inter-byte gap of a few hundred
 * microseconds (a byte at 1 Mbit/s is 10 us) is not rounded up to a whole
 * millisecond. Never blocks past its deadline and never spins past it:
 * EINTR and EAGAIN are retried, but every pass that moved no byte checks
 * the deadline itself, so a descriptor that polls ready and then refuses
 * (a racing tty, a signal storm) cannot keep a loop going, and a peer that
 * floods input cannot keep a read going past its deadline. */
#define _GNU_SOURCE
#include "hw/link_fd.h"

#include "core/err.h"

#include <errno.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

int tn_fd_wait(int fd, short events, tn_ns deadline) {
  for (;;) {
    tn_ns left = deadline - tn_clock_now();
    if (left < 0)
      left = 0;
    struct timespec ts = {.tv_sec = (time_t)(left / TN_NS_PER_S),
                          .tv_nsec = (long)(left % TN_NS_PER_S)};
    struct pollfd p = {.fd = fd, .events = events};
    int r = ppoll(&p, 1, &ts, NULL);
    if (r < 0) {
      if (errno == EINTR)
        continue;
      return -errno;
    }
    return r == 0 ? 0 : (p.revents ? p.revents : events);
  }
}

static int gone_code(unsigned flags) {
  return (flags & TN_FD_SOCKET) ? TN_ECLOSED : TN_EGONE;
}

static int os_fail(tn_link *l, unsigned flags, int e, const char *what) {
  int code;
  switch (e) {
  case EIO:
  case ENXIO:
  case ENODEV:
    code = (flags & TN_FD_SOCKET) ? TN_EIO : TN_EGONE;
    break;
  case EPIPE:
  case ECONNRESET:
  case ENOTCONN:
    code = gone_code(flags);
    break;
  default:
    code = tn_err_from_errno(e);
    if (code >= 0)
      code = TN_EIO;
  }
  return tn_link_fail(l, code, e, "%s %s", what, tn_link_uri_text(l));
}

int tn_fd_write(tn_link *l, int fd, unsigned flags, const uint8_t *buf,
                size_t len, size_t *sent, tn_ns deadline) {
  size_t done = 0;
  int hangups = 0, late = 0;
  *sent = 0;
  while (done < len) {
    ssize_t r = (flags & TN_FD_SOCKET)
                    ? send(fd, buf + done, len - done, MSG_NOSIGNAL)
                    : write(fd, buf + done, len - done);
    if (r > 0) {
      done += (size_t)r;
      *sent = done;
      hangups = late = 0;
      continue;
    }
    if (r < 0 && errno != EINTR && errno != EAGAIN && errno != EWOULDBLOCK)
      return os_fail(l, flags, errno, "write");
    /* No progress (EINTR, EAGAIN, or a write of 0). Past the deadline one
     * zero-time look is allowed (room may just have appeared); a second
     * pass without progress is the end, whatever poll says. */
    int ev = tn_clock_now() >= deadline && late++
                 ? 0
                 : tn_fd_wait(fd, POLLOUT, deadline);
    if (ev < 0)
      return os_fail(l, flags, -ev, "poll");
    if (ev == 0)
      return tn_link_fail(l, TN_ETIMEOUT, 0,
                          "write %s: %zu of %zu bytes by the deadline",
                          tn_link_uri_text(l), done, len);
    /* A hang-up with POLLOUT still set gets one more write (which reports
     * the errno); a second pass without progress is the answer, so a
     * descriptor that keeps polling "hung up, writable" and refusing
     * cannot spin until the deadline. */
    if ((ev & (POLLHUP | POLLERR | POLLNVAL)) &&
        (!(ev & POLLOUT) || ++hangups > 1))
      return tn_link_fail(l, gone_code(flags), 0, "write %s: hung up",
                          tn_link_uri_text(l));
  }
  return 0;
}

int tn_fd_read(tn_link *l, int fd, unsigned flags, uint8_t *buf, size_t len,
               tn_ns deadline, tn_ns interbyte_ns) {
  size_t got = 0;
  tn_ns last = 0;
  int hangups = 0, late = 0;
  for (;;) {
    size_t want = len - got;
    ssize_t r = read(fd, buf + got, want);
    if (r > 0) {
      got += (size_t)r;
      last = tn_clock_now();
      hangups = late = 0;
      /* Past the deadline, take what is already buffered (a read that
       * fills its request may have more behind it) but stop at the first
       * short read: a peer that floods faster than we read cannot keep a
       * read going. */
      if (got == len || (last >= deadline && (size_t)r < want))
        return (int)got;
      continue;
    }
    if (r == 0 && (flags & TN_FD_SOCKET)) {
      if (got)
        return (int)got;
      return tn_link_fail(l, TN_ECLOSED, 0, "read %s: peer closed",
                          tn_link_uri_text(l));
    }
    if (r < 0 && errno != EINTR && errno != EAGAIN && errno != EWOULDBLOCK) {
      if (got)
        return (int)got; /* the next read reports the failure */
      return os_fail(l, flags, errno, "read");
    }
    tn_ns until = deadline;
    if (got && interbyte_ns > 0 && last + interbyte_ns < until)
      until = last + interbyte_ns;
    /* As in write: one zero-time look past the deadline (or the gap), then
     * the end; a byte that arrives restores the look. */
    int ev =
        tn_clock_now() >= until && late++ ? 0 : tn_fd_wait(fd, POLLIN, until);
    if (ev < 0)
      return os_fail(l, flags, -ev, "poll");
    if (ev == 0) {
      if (got)
        return (int)got;
      return tn_link_fail(l, TN_ETIMEOUT, 0, "read %s: no reply",
                          tn_link_uri_text(l));
    }
    if (ev & (POLLHUP | POLLERR | POLLNVAL)) {
      /* Read once more first: the peer may have written its last bytes and
       * then hung up, and those bytes are still ours. */
      if (++hangups > 1) {
        if (got)
          return (int)got;
        return tn_link_fail(l, gone_code(flags), 0, "read %s: hung up",
                            tn_link_uri_text(l));
      }
    }
  }
}
