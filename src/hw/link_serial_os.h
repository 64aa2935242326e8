/* Internal to hw/: the OS-facing pieces of the serial link that tests reach
 * directly. The two termios2 calls for baud rates that have no Bxxx
 * constant (4.5 Mbit/s, 250 kbit/s, ...) live in their own translation
 * unit, link_serial_bother.c, because <asm/termbits.h> (which defines
 * struct termios2 and BOTHER) redefines the names of <termios.h> and cannot
 * be included beside it. The drain loop and the sysfs reader are in
 * link_serial.c, exposed here so tests can give them a stuck queue and a
 * fake sysfs tree. Linux only. */
#ifndef TN_HW_LINK_SERIAL_OS_H
#define TN_HW_LINK_SERIAL_OS_H

#include "hw/link.h"

#include <stdint.h>

/* Set input and output speed of tty fd to baud bit/s through TCSETS2 with
 * BOTHER, leaving every other setting as it is. 0, or -1 with errno set. */
int tn_serial_set_baud_other(int fd, uint32_t baud);
/* Read the speeds back with TCGETS2 (what the kernel actually holds, for any
 * baud). 0, or -1 with errno set. */
int tn_serial_get_baud2(int fd, uint32_t *ispeed, uint32_t *ospeed);

/* How many bytes are still on their way out: 0, or -errno. */
typedef int (*tn_serial_outq_fn)(void *user, int *queued);
/* The serial drain: poll outq until it reports 0 or deadline passes
 * (CLOCK_MONOTONIC), sleeping about the queue's wire time between polls.
 * 0, TN_ETIMEOUT ("N bytes still queued at the deadline"), TN_EGONE (EIO)
 * or TN_EIO, recorded on l. */
int tn_serial_drain_wait(tn_link *l, tn_serial_outq_fn outq, void *user,
                         tn_ns deadline);

/* The USB-serial latency timer of tty tty_name ("ttyUSB0") from
 * <sysfs_root>/class/tty/<name>/device/latency_timer (ftdi_sio; ms), in ns.
 * sysfs_root is "/sys" (tests pass a fake tree). 0 with *latency_ns set;
 * TN_ENOENT when the port has no such attribute (not an FTDI adapter);
 * TN_EINVAL for a name with '/' or a value that is not 0..255. */
int tn_serial_latency_sysfs(const char *sysfs_root, const char *tty_name,
                            tn_ns *latency_ns);

#endif
