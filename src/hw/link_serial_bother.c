/* termios2 / BOTHER for non-standard baud rates (see link_serial_os.h for why
 * this is a translation unit of its own). Only the speed is touched here; raw
 * mode and framing are set through <termios.h> in link_serial.c. */
#include "hw/link_serial_os.h"

#include <asm/termbits.h>
#include <sys/ioctl.h>

int tn_serial_set_baud_other(int fd, uint32_t baud) {
  struct termios2 t;
  if (ioctl(fd, TCGETS2, &t) < 0)
    return -1;
  t.c_cflag &= ~(tcflag_t)CBAUD;
  t.c_cflag |= BOTHER;
  /* Input speed follows output: clearing the CIBAUD field tells the kernel
   * "same as output" instead of leaving a stale input rate. */
  t.c_cflag &= ~(tcflag_t)(CBAUD << IBSHIFT);
  t.c_cflag |= (tcflag_t)(BOTHER << IBSHIFT);
  t.c_ispeed = baud;
  t.c_ospeed = baud;
  return ioctl(fd, TCSETS2, &t) < 0 ? -1 : 0;
}

int tn_serial_get_baud2(int fd, uint32_t *ispeed, uint32_t *ospeed) {
  struct termios2 t;
  if (ioctl(fd, TCGETS2, &t) < 0)
    return -1;
  *ispeed = t.c_ispeed;
  *ospeed = t.c_ospeed;
  return 0;
}
