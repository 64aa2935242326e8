/* The poll() loops shared by the file-descriptor links (serial tty, TCP):
 * write everything or fail by a deadline, read with a response deadline and
 * an inter-byte gap. Internal to hw/; backends call these from their slots.
 * They know nothing of line settings or sockets beyond the flags below. */
#ifndef TN_HW_LINK_FD_H
#define TN_HW_LINK_FD_H

#include "hw/link.h"

#include <stddef.h>
#include <stdint.h>

enum {
  TN_FD_SOCKET = 1u << 0, /* use send(MSG_NOSIGNAL); read() == 0 is EOF */
};

/* Write all of buf to fd before deadline. *sent gets the bytes written.
 * Returns 0, TN_ETIMEOUT, TN_EGONE (EIO/ENXIO/POLLHUP on a tty), TN_ECLOSED
 * (EPIPE/ECONNRESET on a socket) or TN_EIO, with the errno recorded on l. */
int tn_fd_write(tn_link *l, int fd, unsigned flags, const uint8_t *buf,
                size_t len, size_t *sent, tn_ns deadline);
/* Read as tn_link_ops.read documents. */
int tn_fd_read(tn_link *l, int fd, unsigned flags, uint8_t *buf, size_t len,
               tn_ns deadline, tn_ns interbyte_ns);
/* ppoll fd for events until the absolute deadline: >0 revents, 0 timed out,
 * <0 errno-style failure (-errno). Retries EINTR. */
int tn_fd_wait(int fd, short events, tn_ns deadline);

#endif
