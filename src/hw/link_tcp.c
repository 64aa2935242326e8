/* tcp: links: a TCP byte stream to a serial-to-network bridge (ser2net,
 * an ESP32 bridge) or to the simulator's TCP endpoint. Connects without
 * blocking past the open deadline and turns Nagle off, because servo
 * commands are small frames that must leave now, not when a segment fills.
 * An optional baud=N parameter only tells the wire-time budget what rate
 * the bridge's UART runs at; nothing is sent to the bridge about it. */
#define TN_LOG_TAG "link.tcp"
#include "hw/link.h"
#include "hw/link_fd.h"

#include "core/err.h"

#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

typedef struct tcp_priv {
  int fd;
} tcp_priv;

/* "host:port" or "[v6]:port" into host and port. */
static int split_host_port(const char *t, char *host, size_t cap,
                           char *port, size_t pcap) {
  const char *h = t, *colon;
  size_t hlen;
  if (*t == '[') {
    const char *close = strchr(t, ']');
    if (!close || close[1] != ':')
      return -1;
    h = t + 1;
    hlen = (size_t)(close - h);
    colon = close + 1;
  } else {
    colon = strrchr(t, ':');
    if (!colon)
      return -1;
    hlen = (size_t)(colon - t);
  }
  if (hlen == 0 || hlen >= cap)
    return -1;
  memcpy(host, h, hlen);
  host[hlen] = '\0';
  const char *ps = colon + 1;
  char *end;
  errno = 0;
  long v = strtol(ps, &end, 10);
  if (*ps < '0' || *ps > '9' || *end || errno || v < 1 || v > 65535)
    return -1;
  snprintf(port, pcap, "%ld", v);
  return 0;
}

#define HOST_PORT_WANTED "expected tcp:HOST:PORT with a port 1..65535"

static int tcp_check(const tn_link_uri *uri, const tn_line_settings *line,
                     char *why, size_t n) {
  static const char *const known[] = {"baud", NULL};
  int rc = tn_link_params_allowed(uri, known, why, n);
  if (rc < 0)
    return rc;
  char host[TN_LINK_URI_MAX], port[8];
  if (split_host_port(uri->target, host, sizeof host, port, sizeof port)) {
    snprintf(why, n, "%s", HOST_PORT_WANTED);
    return TN_EINVAL;
  }
  return 0;
}

static int tcp_open(tn_link *l, const tn_link_uri *uri,
                    const tn_line_settings *line, tn_ns deadline) {
  tcp_priv *p = tn_link_priv(l);
  p->fd = -1;
  char host[TN_LINK_URI_MAX], port[8];
  if (split_host_port(uri->target, host, sizeof host, port, sizeof port))
    return tn_link_fail(l, TN_EINVAL, 0, "tcp:%s: %s", uri->target,
                        HOST_PORT_WANTED); /* tcp_check refuses it first */
  struct addrinfo hints = {.ai_family = AF_UNSPEC,
                           .ai_socktype = SOCK_STREAM,
                           .ai_flags = AI_NUMERICSERV};
  struct addrinfo *res = NULL;
  int g = getaddrinfo(host, port, &hints, &res);
  if (g != 0)
    return tn_link_fail(l, TN_ENOENT, 0, "tcp:%s: %s", uri->target,
                        gai_strerror(g));
  int rc = TN_EIO, err = 0;
  for (struct addrinfo *a = res; a; a = a->ai_next) {
    int fd = socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC,
                    a->ai_protocol);
    if (fd < 0) {
      err = errno;
      continue;
    }
    int r = connect(fd, a->ai_addr, a->ai_addrlen);
    if (r < 0 && errno == EINPROGRESS) {
      int ev = tn_fd_wait(fd, POLLOUT, deadline);
      if (ev == 0) {
        close(fd);
        rc = TN_ETIMEOUT;
        err = ETIMEDOUT;
        break;
      }
      socklen_t sl = sizeof err;
      err = 0;
      if (ev < 0)
        err = -ev;
      else if (getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &sl) < 0)
        err = errno;
      r = err ? -1 : 0;
    } else if (r < 0) {
      err = errno;
    }
    if (r == 0) {
      int one = 1;
      if (setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one) < 0) {
        err = errno;
        close(fd);
        continue;
      }
      p->fd = fd;
      break;
    }
    close(fd);
    rc = tn_err_from_errno(err);
    if (err == ECONNREFUSED)
      rc = TN_ECLOSED;
  }
  freeaddrinfo(res);
  if (p->fd < 0)
    return tn_link_fail(l, rc < 0 ? rc : TN_EIO, err, "connect %s",
                        uri->target);
  return 0;
}

static void tcp_close(tn_link *l) {
  tcp_priv *p = tn_link_priv(l);
  if (p->fd >= 0)
    close(p->fd);
  p->fd = -1;
}

static int tcp_write(tn_link *l, const uint8_t *buf, size_t len, size_t *sent,
                     tn_ns deadline) {
  tcp_priv *p = tn_link_priv(l);
  return tn_fd_write(l, p->fd, TN_FD_SOCKET, buf, len, sent, deadline);
}

static int tcp_read(tn_link *l, uint8_t *buf, size_t len, tn_ns deadline,
                    tn_ns interbyte_ns) {
  tcp_priv *p = tn_link_priv(l);
  return tn_fd_read(l, p->fd, TN_FD_SOCKET, buf, len, deadline, interbyte_ns);
}

/* Input that arrived but was not read: a stream socket has no tcflush, so
 * read and drop what is queued now, without waiting for more. At most
 * TN_LINK_FLUSH_MAX bytes: a peer that sends as fast as we read (a
 * flooding bridge, a hostile peer) once kept this loop, and the streaming
 * thread, going for 40 s. Past the bound, what is still there is not a
 * stale reply but a flood, and the caller is told so. */
static int tcp_flush(tn_link *l) {
  tcp_priv *p = tn_link_priv(l);
  uint8_t junk[4096];
  size_t dropped = 0;
  int spins = 0;
  while (dropped < TN_LINK_FLUSH_MAX) {
    size_t want = TN_LINK_FLUSH_MAX - dropped;
    ssize_t r = recv(p->fd, junk, want < sizeof junk ? want : sizeof junk,
                     MSG_DONTWAIT);
    if (r > 0) {
      dropped += (size_t)r;
      continue;
    }
    if (r == 0)
      return tn_link_fail(l, TN_ECLOSED, 0, "flush %s: peer closed",
                          tn_link_uri_text(l));
    if (errno == EINTR && ++spins < 100)
      continue;
    if (errno == EAGAIN || errno == EWOULDBLOCK)
      return 0;
    return tn_link_fail(l, TN_EIO, errno, "flush %s", tn_link_uri_text(l));
  }
  uint8_t one;
  ssize_t more = recv(p->fd, &one, 1, MSG_DONTWAIT | MSG_PEEK);
  if (more <= 0)
    return 0; /* exactly the bound was queued (or the peer closed: the next
                 read says so) */
  return tn_link_fail(l, TN_EIO, 0,
                      "flush %s: peer floods input (more than %d bytes "
                      "queued, still arriving)",
                      tn_link_uri_text(l), TN_LINK_FLUSH_MAX);
}

const tn_link_ops tn_link_tcp = {
    .scheme = "tcp",
    .description = "TCP stream to a serial bridge (tcp:HOST:PORT[?baud=N])",
    .caps = TN_LINK_CAP_STREAM,
    .priv_size = sizeof(tcp_priv),
    .max_frame = 0,
    .check = tcp_check,
    .open = tcp_open,
    .close = tcp_close,
    .write = tcp_write,
    .read = tcp_read,
    .drain = NULL,
    .flush = tcp_flush,
    .set_line = NULL,
    .control = NULL,
};
