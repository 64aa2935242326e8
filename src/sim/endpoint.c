/* pty and socketpair endpoints for the emulators (see endpoint.h). One
 * thread per endpoint; it wakes for received bytes, for the next reply byte
 * due on the wire, and every few milliseconds so that watchdogs and timed
 * faults fire even on a quiet bus. */
#define _GNU_SOURCE /* posix_openpt, ptsname_r, ppoll */
#include "sim/endpoint.h"

#include "core/alloc.h"
#include "core/err.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

/* Housekeeping period when nothing else wakes the thread. */
#define IDLE_NS (5 * TN_NS_PER_MS)

struct tn_sim_endpoint {
  tn_emu *emu;
  const tn_clock *clock;
  int fd;       /* pty master or our end of the socketpair */
  int slave_fd; /* kept open so the master never sees a hang-up */
  int wake[2];  /* close() writes here to stop the thread */
  pthread_t thread;
  int started;
  char path[128];
};

static void *serve(void *arg) {
  tn_sim_endpoint *ep = arg;
  uint8_t tx[4096];
  size_t tx_len = 0;
  uint8_t rx[4096];
  int peer_gone = 0;
  for (;;) {
    tn_ns now = ep->clock->now(ep->clock->user);
    tn_emu_step(ep->emu, now);
    if (tx_len < sizeof tx)
      tx_len += tn_emu_read(ep->emu, tx + tx_len, sizeof tx - tx_len, now);
    if (tx_len > 0 && !peer_gone) {
      ssize_t k = write(ep->fd, tx, tx_len);
      if (k > 0) {
        memmove(tx, tx + k, tx_len - (size_t)k);
        tx_len -= (size_t)k;
      } else if (k < 0 && errno != EAGAIN && errno != EINTR) {
        tx_len = 0; /* nobody to talk to: the bytes are lost, as on a wire */
      }
    } else if (peer_gone) {
      tx_len = 0;
    }
    tn_ns next = tn_emu_next_ready(ep->emu);
    tn_ns wait = IDLE_NS;
    if (next >= 0 && next - now < wait)
      wait = next > now ? next - now : 0;
    struct pollfd pf[2] = {{.fd = ep->wake[0], .events = POLLIN},
                           {.fd = ep->fd, .events = 0}};
    if (!peer_gone)
      pf[1].events = (short)(POLLIN | (tx_len ? POLLOUT : 0));
    struct timespec ts = {.tv_sec = (time_t)(wait / TN_NS_PER_S),
                          .tv_nsec = (long)(wait % TN_NS_PER_S)};
    int rc = ppoll(pf, peer_gone ? 1 : 2, &ts, NULL);
    if (rc < 0 && errno != EINTR)
      break;
    if (rc <= 0)
      continue;
    if (pf[0].revents)
      break;
    if (pf[1].revents & POLLIN) {
      ssize_t k = read(ep->fd, rx, sizeof rx);
      if (k > 0)
        tn_emu_write(ep->emu, rx, (size_t)k,
                     ep->clock->now(ep->clock->user));
      else if (k == 0 || (errno != EAGAIN && errno != EINTR))
        peer_gone = ep->slave_fd < 0; /* a pty keeps its slave open */
    } else if (pf[1].revents & (POLLHUP | POLLERR)) {
      peer_gone = 1;
    }
  }
  return NULL;
}

static int start(tn_sim_endpoint *ep) {
  if (pipe(ep->wake) != 0)
    return TN_EIO;
  /* The thread must not take the process's signals (the CLI waits for
   * SIGINT/SIGTERM in its main thread). */
  sigset_t all, old;
  sigfillset(&all);
  pthread_sigmask(SIG_BLOCK, &all, &old);
  int rc = pthread_create(&ep->thread, NULL, serve, ep);
  pthread_sigmask(SIG_SETMASK, &old, NULL);
  if (rc != 0) {
    close(ep->wake[0]);
    close(ep->wake[1]);
    return TN_ENOMEM;
  }
  ep->started = 1;
  return 0;
}

static tn_sim_endpoint *alloc_ep(tn_emu *e, const tn_clock *clock) {
  tn_sim_endpoint *ep = tn_calloc(1, sizeof *ep);
  if (!ep)
    return NULL;
  ep->emu = e;
  ep->clock = clock ? clock : tn_clock_system();
  ep->fd = ep->slave_fd = -1;
  ep->wake[0] = ep->wake[1] = -1;
  return ep;
}

int tn_sim_endpoint_open_pty(tn_sim_endpoint **out, tn_emu *e,
                             const tn_clock *clock, int *os_errno) {
  *out = NULL;
  tn_sim_endpoint *ep = alloc_ep(e, clock);
  if (!ep)
    return TN_ENOMEM;
  int err = 0;
  ep->fd = posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (ep->fd < 0 || grantpt(ep->fd) != 0 || unlockpt(ep->fd) != 0 ||
      ptsname_r(ep->fd, ep->path, sizeof ep->path) != 0) {
    err = errno;
    goto fail;
  }
  ep->slave_fd = open(ep->path, O_RDWR | O_NOCTTY | O_CLOEXEC);
  struct termios tio;
  if (ep->slave_fd < 0 || tcgetattr(ep->slave_fd, &tio) != 0) {
    err = errno;
    goto fail;
  }
  /* Raw, as a serial adapter is: no echo, no line editing, no CR/LF
   * translation. A client that sets its own termios changes the same
   * settings, which is fine. */
  cfmakeraw(&tio);
  if (tcsetattr(ep->slave_fd, TCSANOW, &tio) != 0) {
    err = errno;
    goto fail;
  }
  int fl = fcntl(ep->fd, F_GETFL);
  if (fl < 0 || fcntl(ep->fd, F_SETFL, fl | O_NONBLOCK) != 0) {
    err = errno;
    goto fail;
  }
  int rc = start(ep);
  if (rc != 0) {
    err = errno;
    goto fail;
  }
  *out = ep;
  return 0;
fail:
  if (os_errno)
    *os_errno = err;
  if (ep->slave_fd >= 0)
    close(ep->slave_fd);
  if (ep->fd >= 0)
    close(ep->fd);
  tn_free(ep);
  return TN_EIO;
}

int tn_sim_endpoint_open_pair(tn_sim_endpoint **out, tn_emu *e,
                              const tn_clock *clock, int *client_fd) {
  *out = NULL;
  tn_sim_endpoint *ep = alloc_ep(e, clock);
  if (!ep)
    return TN_ENOMEM;
  int sv[2];
  if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
    tn_free(ep);
    return TN_EIO;
  }
  ep->fd = sv[0];
  int fl = fcntl(ep->fd, F_GETFL);
  if (fl >= 0)
    fcntl(ep->fd, F_SETFL, fl | O_NONBLOCK);
  int rc = start(ep);
  if (rc != 0) {
    close(sv[0]);
    close(sv[1]);
    tn_free(ep);
    return rc;
  }
  *client_fd = sv[1];
  *out = ep;
  return 0;
}

const char *tn_sim_endpoint_path(const tn_sim_endpoint *ep) {
  return ep && ep->slave_fd >= 0 ? ep->path : NULL;
}

void tn_sim_endpoint_close(tn_sim_endpoint *ep) {
  if (!ep)
    return;
  if (ep->started) {
    char c = 1;
    while (write(ep->wake[1], &c, 1) < 0 && errno == EINTR) {
    }
    pthread_join(ep->thread, NULL);
    close(ep->wake[0]);
    close(ep->wake[1]);
  }
  if (ep->slave_fd >= 0)
    close(ep->slave_fd);
  if (ep->fd >= 0)
    close(ep->fd);
  tn_free(ep);
}
