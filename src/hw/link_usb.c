/* usb: links through libusb-1.0: a device found by VID:PID (and serial
 * number, when several are plugged in), talked to with control transfers,
 * which is how the Pololu Maestro's native interface works. It wraps
 * libusb rather than exposing it: errors become TN_E codes (unplugged ->
 * TN_EGONE, no permission -> TN_EACCESS with a udev hint). It does not claim
 * interfaces or do bulk/interrupt transfers, and does not detach kernel
 * drivers: the CDC-ACM ports of the same device stay usable. Compiled only
 * with TN_HAVE_LIBUSB. */
#ifdef TN_HAVE_LIBUSB
#define TN_LOG_TAG "link.usb"
#include "hw/link.h"

#include "core/err.h"

#include <errno.h>
#include <libusb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct usb_priv {
  libusb_context *ctx;
  libusb_device_handle *h;
  uint16_t vid, pid;
} usb_priv;

static int map_usb(int e) {
  switch (e) {
  case LIBUSB_SUCCESS:
    return 0;
  case LIBUSB_ERROR_NO_DEVICE:
    return TN_EGONE;
  case LIBUSB_ERROR_ACCESS:
    return TN_EACCESS;
  case LIBUSB_ERROR_NOT_FOUND:
    return TN_ENOENT;
  case LIBUSB_ERROR_BUSY:
    return TN_EBUSY;
  case LIBUSB_ERROR_TIMEOUT:
    return TN_ETIMEOUT;
  case LIBUSB_ERROR_PIPE:
    return TN_EPROTO;
  case LIBUSB_ERROR_OVERFLOW:
    return TN_ELONG;
  case LIBUSB_ERROR_INTERRUPTED:
    return TN_EINTR;
  case LIBUSB_ERROR_NO_MEM:
    return TN_ENOMEM;
  case LIBUSB_ERROR_NOT_SUPPORTED:
    return TN_ENOTSUP;
  case LIBUSB_ERROR_INVALID_PARAM:
    return TN_EINVAL;
  default:
    return TN_EIO;
  }
}

static int parse_hex16(const char *s, size_t n, uint16_t *out) {
  if (n == 0 || n > 4)
    return -1;
  unsigned v = 0;
  for (size_t i = 0; i < n; i++) {
    char c = s[i];
    int d = (c >= '0' && c <= '9')   ? c - '0'
            : (c >= 'a' && c <= 'f') ? c - 'a' + 10
            : (c >= 'A' && c <= 'F') ? c - 'A' + 10
                                     : -1;
    if (d < 0)
      return -1;
    v = v * 16 + (unsigned)d;
  }
  *out = (uint16_t)v;
  return 0;
}

static int usb_open(tn_link *l, const tn_link_uri *uri,
                    const tn_line_settings *line, tn_ns deadline) {
  usb_priv *p = tn_link_priv(l);
  if (uri->n_params)
    return tn_link_fail(l, TN_EINVAL, 0, "usb:%s: unknown parameter '%s'",
                        uri->target, uri->params[0].key);
  const char *t = uri->target;
  const char *c1 = strchr(t, ':');
  const char *c2 = c1 ? strchr(c1 + 1, ':') : NULL;
  size_t plen = c1 ? (c2 ? (size_t)(c2 - c1 - 1) : strlen(c1 + 1)) : 0;
  if (!c1 || parse_hex16(t, (size_t)(c1 - t), &p->vid) ||
      parse_hex16(c1 + 1, plen, &p->pid))
    return tn_link_fail(l, TN_EINVAL, 0,
                        "usb:%s: expected VID:PID[:SERIAL] in hex "
                        "(usb:1ffb:008a)",
                        t);
  const char *want_serial = c2 ? c2 + 1 : NULL;
  int e = libusb_init(&p->ctx);
  if (e < 0)
    return tn_link_fail(l, map_usb(e), 0, "libusb_init: %s",
                        libusb_strerror(e));
  libusb_device **list = NULL;
  ssize_t n = libusb_get_device_list(p->ctx, &list);
  if (n < 0) {
    libusb_exit(p->ctx);
    return tn_link_fail(l, map_usb((int)n), 0, "usb: list devices: %s",
                        libusb_strerror((int)n));
  }
  int rc = TN_ENOENT, found = 0;
  for (ssize_t i = 0; i < n && !p->h; i++) {
    struct libusb_device_descriptor dd;
    if (libusb_get_device_descriptor(list[i], &dd) < 0 ||
        dd.idVendor != p->vid || dd.idProduct != p->pid)
      continue;
    found++;
    libusb_device_handle *h = NULL;
    e = libusb_open(list[i], &h);
    if (e < 0) {
      rc = map_usb(e);
      continue;
    }
    if (want_serial) {
      unsigned char sn[128] = "";
      if (!dd.iSerialNumber ||
          libusb_get_string_descriptor_ascii(h, dd.iSerialNumber, sn,
                                             sizeof sn) < 0 ||
          strcmp((const char *)sn, want_serial) != 0) {
        libusb_close(h);
        rc = TN_ENOENT;
        continue;
      }
    }
    p->h = h;
  }
  libusb_free_device_list(list, 1);
  if (p->h)
    return 0;
  libusb_exit(p->ctx);
  p->ctx = NULL;
  if (rc == TN_EACCESS)
    return tn_link_fail(l, rc, EACCES,
                        "open usb:%s: no permission to open the device (add a "
                        "udev rule, e.g. SUBSYSTEM==\"usb\", "
                        "ATTR{idVendor}==\"%04x\", MODE=\"0660\", "
                        "GROUP=\"plugdev\", and replug it)",
                        t, p->vid);
  if (found && want_serial)
    return tn_link_fail(l, TN_ENOENT, 0,
                        "open usb:%s: %d device(s) %04x:%04x, none with "
                        "serial number %s",
                        t, found, p->vid, p->pid, want_serial);
  if (found)
    return tn_link_fail(l, rc, 0, "open usb:%s: %s", t, tn_strerror(rc));
  return tn_link_fail(l, TN_ENOENT, 0, "open usb:%s: no such device plugged in",
                      t);
}

static void usb_close(tn_link *l) {
  usb_priv *p = tn_link_priv(l);
  if (p->h)
    libusb_close(p->h);
  if (p->ctx)
    libusb_exit(p->ctx);
  p->h = NULL;
  p->ctx = NULL;
}

static int usb_control(tn_link *l, const tn_link_setup *c, uint8_t *data,
                       tn_ns deadline) {
  usb_priv *p = tn_link_priv(l);
  int ms = tn_deadline_poll_ms(deadline);
  if (ms == 0)
    return tn_link_fail(l, TN_ETIMEOUT, 0, "usb control: deadline passed");
  int r = libusb_control_transfer(p->h, c->request_type, c->request, c->value,
                                  c->index, data, c->length, (unsigned)ms);
  if (r < 0) {
    int code = map_usb(r);
    return tn_link_fail(l, code, 0, "usb %04x:%04x request 0x%02x: %s%s",
                        p->vid, p->pid, c->request, libusb_strerror(r),
                        code == TN_EGONE ? " (unplugged?)" : "");
  }
  return r;
}

const tn_link_ops tn_link_usb = {
    .scheme = "usb",
    .description = "USB device by VID:PID[:SERIAL], control transfers "
                   "(usb:1ffb:008a)",
    .caps = TN_LINK_CAP_CONTROL,
    .priv_size = sizeof(usb_priv),
    .max_frame = 4096,
    .open = usb_open,
    .close = usb_close,
    .write = NULL,
    .read = NULL,
    .drain = NULL,
    .flush = NULL,
    .set_line = NULL,
    .control = usb_control,
};
#else
/* Without libusb this translation unit is empty; ISO C wants at least one
 * declaration in it. */
typedef int tn_link_usb_unavailable;
#endif
