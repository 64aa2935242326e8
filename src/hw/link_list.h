/* Finding ports and devices for `tendon hw list`: serial ports from sysfs
 * (with the USB identity of the adapter behind them, where there is one) and
 * USB devices through libusb. Read-only: nothing is opened for I/O, so
 * listing cannot disturb a device another program is driving. */
#ifndef TN_HW_LINK_LIST_H
#define TN_HW_LINK_LIST_H

#include <stdint.h>

typedef struct tn_port_info {
  char path[64];        /* "/dev/ttyACM0" */
  char driver[32];      /* kernel driver: "cdc_acm", "ftdi_sio", "" */
  int usb;              /* 1 when a USB device is behind the port */
  uint16_t vid, pid;    /* valid when usb */
  int interface;        /* USB interface number, -1 when unknown */
  char manufacturer[64];
  char product[64];
  char serial[64];
} tn_port_info;

/* Serial ports with real hardware behind them (ttyUSB, ttyACM, board
 * UARTs; not the legacy ttyS entries without hardware nor virtual consoles), sorted by
 * path. sysfs_root is "/sys" (tests pass a fake tree). Fills up to cap
 * entries; returns the number found (may exceed cap), or a negative TN_E
 * code when sysfs_root/class/tty cannot be read. */
int tn_serial_ports_list(const char *sysfs_root, tn_port_info *out, int cap);

typedef struct tn_usb_info {
  uint16_t vid, pid;
  uint8_t bus, address;
  char product[64];      /* "" when the device cannot be opened to ask */
  char serial[64];
  const char *known;     /* "Mini Maestro 12 (driver maestro)" or NULL */
} tn_usb_info;

/* USB devices on the system (libusb). Fills up to cap; returns the number
 * found, TN_ENOTSUP when built without libusb, or another TN_E code. When
 * known_only, lists only devices tendon has a driver for. */
int tn_usb_devices_list(tn_usb_info *out, int cap, int known_only);

#endif
