/* The two termios2 calls the serial link needs for baud rates that have no
 * Bxxx constant (4.5 Mbit/s, 250 kbit/s, ...). They live in their own
 * translation unit, link_serial_bother.c, because <asm/termbits.h> (which
 * defines struct termios2 and BOTHER) redefines the names of <termios.h>
 * and cannot be included beside it. Linux only. */
#ifndef TN_HW_LINK_SERIAL_OS_H
#define TN_HW_LINK_SERIAL_OS_H

#include <stdint.h>

/* Set input and output speed of tty fd to baud bit/s through TCSETS2 with
 * BOTHER, leaving every other setting as it is. 0, or -1 with errno set. */
int tn_serial_set_baud_other(int fd, uint32_t baud);
/* Read the speeds back with TCGETS2 (what the kernel actually holds, for any
 * baud). 0, or -1 with errno set. */
int tn_serial_get_baud2(int fd, uint32_t *ispeed, uint32_t *ospeed);

#endif
