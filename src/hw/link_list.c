/* Port and device listing (link_list.h). sysfs facts used: each
 * /sys/class/tty/NAME links to its device; for a USB adapter the device is
 * a USB interface whose ancestor directory holds idVendor, idProduct,
 * manufacturer, product, serial; the legacy 8250 entries without hardware are the ones
 * bound to the platform driver "serial8250" or, on newer kernels, the ones
 * whose "type" attribute is 0 (no UART). */
#define TN_LOG_TAG "link.list"
#include "hw/link_list.h"

#include "core/err.h"
#include "hw/maestro_proto.h"

#include <dirent.h>
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#ifdef TN_HAVE_LIBUSB
#include <libusb.h>
#endif

static int read_line(const char *dir, const char *name, char *out, size_t n) {
  char p[PATH_MAX];
  out[0] = '\0';
  if (snprintf(p, sizeof p, "%s/%s", dir, name) >= (int)sizeof p)
    return -1;
  FILE *f = fopen(p, "r");
  if (!f)
    return -1;
  if (!fgets(out, (int)n, f))
    out[0] = '\0';
  fclose(f);
  out[strcspn(out, "\r\n")] = '\0';
  return 0;
}

static int cmp_port(const void *a, const void *b) {
  return strcmp(((const tn_port_info *)a)->path,
                ((const tn_port_info *)b)->path);
}

int tn_serial_ports_list(const char *sysfs_root, tn_port_info *out, int cap) {
  char cls[PATH_MAX];
  snprintf(cls, sizeof cls, "%s/class/tty", sysfs_root ? sysfs_root : "/sys");
  DIR *dir = opendir(cls);
  if (!dir)
    return tn_err_from_errno(errno);
  int n = 0;
  struct dirent *e;
  while ((e = readdir(dir))) {
    if (e->d_name[0] == '.')
      continue;
    char dev[PATH_MAX], real[PATH_MAX], link[PATH_MAX];
    if (snprintf(dev, sizeof dev, "%s/%s/device", cls, e->d_name) >=
        (int)sizeof dev)
      continue;
    if (!realpath(dev, real))
      continue; /* virtual: no device behind it */
    tn_port_info pi;
    memset(&pi, 0, sizeof pi);
    pi.interface = -1;
    if (snprintf(pi.path, sizeof pi.path, "/dev/%s", e->d_name) >=
            (int)sizeof pi.path ||
        snprintf(link, sizeof link, "%s/driver", real) >= (int)sizeof link)
      continue;
    char drv[PATH_MAX];
    if (realpath(link, drv)) {
      const char *base = strrchr(drv, '/');
      if (snprintf(pi.driver, sizeof pi.driver, "%s", base ? base + 1 : drv) >=
          (int)sizeof pi.driver)
        pi.driver[0] = '\0';
    }
    if (!strcmp(pi.driver, "serial8250"))
      continue;
    /* Serial-core ports report their UART type; 0 (PORT_UNKNOWN) is a
     * ttyS slot with no UART behind it. */
    char cdir[PATH_MAX], type[16];
    if (snprintf(cdir, sizeof cdir, "%s/%s", cls, e->d_name) <
            (int)sizeof cdir &&
        read_line(cdir, "type", type, sizeof type) == 0 && !strcmp(type, "0"))
      continue;
    char ifnum[16];
    if (read_line(real, "bInterfaceNumber", ifnum, sizeof ifnum) == 0)
      pi.interface = (int)strtol(ifnum, NULL, 16);
    /* Walk up to the USB device directory (the one with idVendor). */
    char up[PATH_MAX];
    snprintf(up, sizeof up, "%s", real);
    for (int depth = 0; depth < 6; depth++) {
      char v[16], p[16];
      if (read_line(up, "idVendor", v, sizeof v) == 0 &&
          read_line(up, "idProduct", p, sizeof p) == 0) {
        pi.usb = 1;
        pi.vid = (uint16_t)strtol(v, NULL, 16);
        pi.pid = (uint16_t)strtol(p, NULL, 16);
        read_line(up, "manufacturer", pi.manufacturer, sizeof pi.manufacturer);
        read_line(up, "product", pi.product, sizeof pi.product);
        read_line(up, "serial", pi.serial, sizeof pi.serial);
        break;
      }
      char *slash = strrchr(up, '/');
      if (!slash || slash == up)
        break;
      *slash = '\0';
    }
    if (n < cap)
      out[n] = pi;
    n++;
  }
  closedir(dir);
  qsort(out, (size_t)(n < cap ? n : cap), sizeof *out, cmp_port);
  return n;
}

static const char *known_usb(uint16_t vid, uint16_t pid) {
  if (vid == TN_MAESTRO_USB_VID)
    switch (pid) {
    case TN_MAESTRO_PID_MICRO6:
      return "Micro Maestro 6 (driver maestro)";
    case TN_MAESTRO_PID_MINI12:
      return "Mini Maestro 12 (driver maestro)";
    case TN_MAESTRO_PID_MINI18:
      return "Mini Maestro 18 (driver maestro)";
    case TN_MAESTRO_PID_MINI24:
      return "Mini Maestro 24 (driver maestro)";
    default:
      return NULL;
    }
  return NULL;
}

#ifdef TN_HAVE_LIBUSB
int tn_usb_devices_list(tn_usb_info *out, int cap, int known_only) {
  libusb_context *ctx = NULL;
  if (libusb_init(&ctx) < 0)
    return TN_EIO;
  libusb_device **list = NULL;
  ssize_t m = libusb_get_device_list(ctx, &list);
  if (m < 0) {
    libusb_exit(ctx);
    return TN_EIO;
  }
  int n = 0;
  for (ssize_t i = 0; i < m; i++) {
    struct libusb_device_descriptor dd;
    if (libusb_get_device_descriptor(list[i], &dd) < 0)
      continue;
    const char *k = known_usb(dd.idVendor, dd.idProduct);
    if (known_only && !k)
      continue;
    if (n < cap) {
      tn_usb_info *u = &out[n];
      memset(u, 0, sizeof *u);
      u->vid = dd.idVendor;
      u->pid = dd.idProduct;
      u->bus = libusb_get_bus_number(list[i]);
      u->address = libusb_get_device_address(list[i]);
      u->known = k;
      libusb_device_handle *h;
      if (libusb_open(list[i], &h) == 0) {
        if (dd.iProduct)
          libusb_get_string_descriptor_ascii(h, dd.iProduct,
                                             (unsigned char *)u->product,
                                             sizeof u->product);
        if (dd.iSerialNumber)
          libusb_get_string_descriptor_ascii(h, dd.iSerialNumber,
                                             (unsigned char *)u->serial,
                                             sizeof u->serial);
        libusb_close(h);
      }
    }
    n++;
  }
  libusb_free_device_list(list, 1);
  libusb_exit(ctx);
  return n;
}
#else
int tn_usb_devices_list(tn_usb_info *out, int cap, int known_only) {
  (void)out;
  (void)cap;
  (void)known_only;
  (void)known_usb;
  return TN_ENOTSUP;
}
#endif
