/* Pseudo-terminal pair and responder thread for the hw tests (hwtest.h).
 * Blocking waits are all poll() with timeouts, so a test that goes wrong
 * fails instead of hanging. */
#include "hwtest.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

static int make_raw(int fd) {
  struct termios t;
  if (tcgetattr(fd, &t) < 0)
    return -1;
  cfmakeraw(&t);
  return tcsetattr(fd, TCSANOW, &t);
}

tn_hwtest_pty *tn_hwtest_pty_open(unsigned baud) {
  tn_hwtest_pty *p = calloc(1, sizeof *p);
  if (!p)
    return NULL;
  p->stop_pipe[0] = p->stop_pipe[1] = -1;
  if (openpty(&p->master, &p->slave, p->slave_path, NULL, NULL) < 0) {
    free(p);
    return NULL;
  }
  make_raw(p->slave);
  make_raw(p->master);
  fcntl(p->master, F_SETFL, fcntl(p->master, F_GETFL) | O_NONBLOCK);
  snprintf(p->uri, sizeof p->uri, "serial:%s?baud=%u", p->slave_path, baud);
  pthread_mutex_init(&p->mu, NULL);
  pthread_cond_init(&p->cv, NULL);
  return p;
}

static void log_bytes(tn_hwtest_pty *p, const uint8_t *b, size_t n) {
  pthread_mutex_lock(&p->mu);
  for (size_t i = 0; i < n; i++, p->log_n++)
    if (p->log_n < sizeof p->log)
      p->log[p->log_n] = b[i];
  pthread_cond_broadcast(&p->cv);
  pthread_mutex_unlock(&p->mu);
}

static void write_all(int fd, const uint8_t *b, size_t n) {
  while (n) {
    ssize_t w = write(fd, b, n);
    if (w > 0) {
      b += w;
      n -= (size_t)w;
    } else if (w < 0 && (errno == EAGAIN || errno == EINTR)) {
      struct pollfd pf = {.fd = fd, .events = POLLOUT};
      poll(&pf, 1, 100);
    } else {
      return;
    }
  }
}

static int64_t mono_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

static int queue_at(tn_hwtest_pty *p, const uint8_t *b, size_t n, int64_t due) {
  while (n) {
    size_t k = n < sizeof p->later[0].b ? n : sizeof p->later[0].b;
    if (p->n_later == sizeof p->later / sizeof p->later[0])
      return -1;
    /* Kept in due order; equal times keep the order they were queued. */
    size_t i = p->n_later;
    while (i > 0 && p->later[i - 1].due > due) {
      p->later[i] = p->later[i - 1];
      i--;
    }
    p->later[i].due = due;
    p->later[i].n = k;
    memcpy(p->later[i].b, b, k);
    p->n_later++;
    b += k;
    n -= k;
  }
  return 0;
}

void tn_hwtest_reply_delay_set(tn_hwtest_pty *p, int64_t delay_ns) {
  pthread_mutex_lock(&p->mu);
  p->reply_delay_ns = delay_ns > 0 ? delay_ns : 0;
  pthread_mutex_unlock(&p->mu);
}

int tn_hwtest_send_later(tn_hwtest_pty *p, const void *buf, size_t n,
                         int64_t delay_ns) {
  return queue_at(p, buf, n, mono_ns() + (delay_ns > 0 ? delay_ns : 0));
}

/* Write the held replies that are due; the poll timeout (ms) until the
 * next one, or 1000. */
static int flush_due(tn_hwtest_pty *p) {
  int64_t now = mono_ns();
  size_t k = 0;
  while (k < p->n_later && p->later[k].due <= now) {
    write_all(p->master, p->later[k].b, p->later[k].n);
    k++;
  }
  if (k) {
    memmove(p->later, p->later + k, (p->n_later - k) * sizeof p->later[0]);
    p->n_later -= k;
  }
  if (!p->n_later)
    return 1000;
  int64_t ms = (p->later[0].due - now + 999999) / 1000000;
  return ms < 1 ? 1 : ms > 1000 ? 1000 : (int)ms;
}

static void *responder(void *arg) {
  tn_hwtest_pty *p = arg;
  for (;;) {
    struct pollfd pf[2] = {{.fd = p->master, .events = POLLIN},
                           {.fd = p->stop_pipe[0], .events = POLLIN}};
    int wait_ms = flush_due(p);
    if (poll(pf, 2, wait_ms) < 0 && errno != EINTR)
      break;
    if (pf[1].revents)
      break;
    flush_due(p);
    if (!(pf[0].revents & POLLIN)) {
      if (pf[0].revents & (POLLHUP | POLLERR)) {
        /* No slave open right now (between opens): don't spin. */
        struct timespec ts = {0, 1000000};
        nanosleep(&ts, NULL);
      }
      continue;
    }
    ssize_t r = read(p->master, p->pending + p->n_pending,
                     sizeof p->pending - p->n_pending);
    if (r <= 0)
      continue;
    size_t first_new = p->n_pending;
    p->n_pending += (size_t)r;
    /* Logged after the device has acted on them and before its replies
     * go out (below): a test that waits for n bytes also sees their
     * effect on the device's state, and a host that has a reply finds its
     * request in the log. The mutex in log_bytes orders the threads. */
    uint8_t fresh[sizeof p->pending];
    memcpy(fresh, p->pending + first_new, (size_t)r);
    pthread_mutex_lock(&p->mu);
    int64_t delay = p->reply_delay_ns;
    pthread_mutex_unlock(&p->mu);
    int64_t arrived = mono_ns();
    uint8_t out[8192];
    size_t out_n = 0;
    for (;;) {
      uint8_t tx[1024];
      size_t tx_len = 0;
      size_t used =
          p->fn(p->user, p->pending, p->n_pending, tx, sizeof tx, &tx_len);
      if (tx_len && delay > 0) {
        queue_at(p, tx, tx_len, arrived + delay);
      } else if (tx_len) {
        if (out_n + tx_len > sizeof out) {
          write_all(p->master, out, out_n);
          out_n = 0;
        }
        memcpy(out + out_n, tx, tx_len);
        out_n += tx_len;
      }
      if (used == 0 || used > p->n_pending)
        break;
      memmove(p->pending, p->pending + used, p->n_pending - used);
      p->n_pending -= used;
      if (p->n_pending == 0)
        break;
    }
    if (p->n_pending == sizeof p->pending)
      p->n_pending = 0;
    log_bytes(p, fresh, (size_t)r);
    if (out_n)
      write_all(p->master, out, out_n);
  }
  return NULL;
}

int tn_hwtest_responder_start(tn_hwtest_pty *p, tn_hwtest_fn fn, void *user) {
  if (p->running)
    return -1;
  if (pipe(p->stop_pipe) < 0)
    return -1;
  p->fn = fn;
  p->user = user;
  p->n_pending = 0;
  p->n_later = 0;
  if (pthread_create(&p->thread, NULL, responder, p) != 0)
    return -1;
  p->running = 1;
  return 0;
}

void tn_hwtest_responder_stop(tn_hwtest_pty *p) {
  if (!p || !p->running)
    return;
  ssize_t w = write(p->stop_pipe[1], "x", 1);
  (void)w;
  pthread_join(p->thread, NULL);
  close(p->stop_pipe[0]);
  close(p->stop_pipe[1]);
  p->stop_pipe[0] = p->stop_pipe[1] = -1;
  p->running = 0;
}

size_t tn_hwtest_received(tn_hwtest_pty *p, uint8_t *buf, size_t cap) {
  pthread_mutex_lock(&p->mu);
  size_t n = p->log_n;
  size_t k = n < cap ? n : cap;
  if (k > sizeof p->log)
    k = sizeof p->log;
  memcpy(buf, p->log, k);
  pthread_mutex_unlock(&p->mu);
  return n;
}

void tn_hwtest_received_clear(tn_hwtest_pty *p) {
  pthread_mutex_lock(&p->mu);
  p->log_n = 0;
  pthread_mutex_unlock(&p->mu);
}

size_t tn_hwtest_wait_received(tn_hwtest_pty *p, size_t n, int timeout_ms) {
  struct timespec until;
  clock_gettime(CLOCK_REALTIME, &until);
  until.tv_sec += timeout_ms / 1000;
  until.tv_nsec += (long)(timeout_ms % 1000) * 1000000L;
  if (until.tv_nsec >= 1000000000L) {
    until.tv_sec++;
    until.tv_nsec -= 1000000000L;
  }
  pthread_mutex_lock(&p->mu);
  while (p->log_n < n)
    if (pthread_cond_timedwait(&p->cv, &p->mu, &until) != 0)
      break;
  size_t got = p->log_n;
  pthread_mutex_unlock(&p->mu);
  return got;
}

size_t tn_hwtest_master_read(tn_hwtest_pty *p, uint8_t *buf, size_t n,
                             int timeout_ms) {
  size_t got = 0;
  struct timespec t0;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  while (got < n) {
    ssize_t r = read(p->master, buf + got, n - got);
    if (r > 0) {
      log_bytes(p, buf + got, (size_t)r);
      got += (size_t)r;
      continue;
    }
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    long el = (t.tv_sec - t0.tv_sec) * 1000 + (t.tv_nsec - t0.tv_nsec) / 1000000;
    if (el >= timeout_ms)
      break;
    struct pollfd pf = {.fd = p->master, .events = POLLIN};
    poll(&pf, 1, (int)(timeout_ms - el));
  }
  return got;
}

int tn_hwtest_master_write(tn_hwtest_pty *p, const void *buf, size_t n) {
  write_all(p->master, buf, n);
  return 0;
}

void tn_hwtest_pty_hangup(tn_hwtest_pty *p) {
  tn_hwtest_responder_stop(p);
  if (p->master >= 0)
    close(p->master);
  if (p->slave >= 0)
    close(p->slave);
  p->master = p->slave = -1;
}

void tn_hwtest_pty_close(tn_hwtest_pty *p) {
  if (!p)
    return;
  tn_hwtest_pty_hangup(p);
  pthread_cond_destroy(&p->cv);
  pthread_mutex_destroy(&p->mu);
  free(p);
}

int tn_hwtest_hex(const char *text, uint8_t *out, size_t cap) {
  size_t n = 0;
  int half = -1;
  for (const char *s = text; *s; s++) {
    char c = *s;
    if (c == ' ' || c == ',' || c == '\n')
      continue;
    int d = (c >= '0' && c <= '9')   ? c - '0'
            : (c >= 'a' && c <= 'f') ? c - 'a' + 10
            : (c >= 'A' && c <= 'F') ? c - 'A' + 10
                                     : -1;
    if (d < 0)
      return -1;
    if (half < 0) {
      half = d;
    } else {
      if (n == cap)
        return -1;
      out[n++] = (uint8_t)(half * 16 + d);
      half = -1;
    }
  }
  return half < 0 ? (int)n : -1;
}
