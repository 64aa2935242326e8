/* usb: links through libusb-1.0: a device found by VID:PID (and serial
 * number, when several are plugged in), talked to with control transfers,
 * which is how the Pololu Maestro's native interface works. It wraps
 * libusb rather than exposing it: errors become TN_E codes (unplugged ->
 * TN_EGONE, no permission -> TN_EACCESS with a udev hint). It does not claim
 * interfaces or do bulk/interrupt transfers, and does not detach kernel
 * drivers: the CDC-ACM ports of the same device stay usable. Every transfer,
 * the serial-number lookup at open included, is bounded by the caller's
 * deadline (libusb's timeout 0 means "forever", so a spent deadline is a
 * timeout here, never a 0). Compiled only with TN_HAVE_LIBUSB. */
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

/* "VID:PID[:SERIAL]": 0 with the IDs and a pointer to the serial (NULL when
 * none), or -1. */
static int split_target(const char *t, uint16_t *vid, uint16_t *pid,
                        const char **serial) {
  const char *c1 = strchr(t, ':');
  const char *c2 = c1 ? strchr(c1 + 1, ':') : NULL;
  size_t plen = c1 ? (c2 ? (size_t)(c2 - c1 - 1) : strlen(c1 + 1)) : 0;
  if (!c1 || parse_hex16(t, (size_t)(c1 - t), vid) ||
      parse_hex16(c1 + 1, plen, pid) || (c2 && c2[1] == '\0'))
    return -1;
  *serial = c2 ? c2 + 1 : NULL;
  return 0;
}

static int usb_check(const tn_link_uri *uri, const tn_line_settings *line,
                     char *why, size_t n) {
  int rc = tn_link_params_allowed(uri, NULL, why, n);
  if (rc < 0)
    return rc;
  uint16_t vid, pid;
  const char *serial;
  if (split_target(uri->target, &vid, &pid, &serial)) {
    snprintf(why, n, "expected usb:VID:PID[:SERIAL] in hex (usb:1ffb:008a)");
    return TN_EINVAL;
  }
  return 0;
}

/* A string descriptor as ASCII, bounded by deadline: libusb's own
 * libusb_get_string_descriptor_ascii waits up to 1 s per transfer whatever
 * the caller's budget. 0, or -1 (no answer, no such string). */
static int string_ascii(libusb_device_handle *h, uint8_t idx, char *out,
                        size_t cap, tn_ns deadline) {
  uint8_t buf[255];
  out[0] = '\0';
  int ms = tn_deadline_poll_ms(deadline);
  if (ms == 0 || cap == 0)
    return -1;
  /* String 0 lists the languages; ask in the first one. */
  int r = libusb_control_transfer(
      h, LIBUSB_ENDPOINT_IN, LIBUSB_REQUEST_GET_DESCRIPTOR,
      LIBUSB_DT_STRING << 8, 0, buf, sizeof buf, (unsigned)ms);
  if (r < 4 || buf[1] != LIBUSB_DT_STRING)
    return -1;
  uint16_t lang = (uint16_t)(buf[2] | buf[3] << 8);
  if ((ms = tn_deadline_poll_ms(deadline)) == 0)
    return -1;
  r = libusb_control_transfer(h, LIBUSB_ENDPOINT_IN,
                              LIBUSB_REQUEST_GET_DESCRIPTOR,
                              (uint16_t)(LIBUSB_DT_STRING << 8 | idx), lang,
                              buf, sizeof buf, (unsigned)ms);
  if (r < 2 || buf[1] != LIBUSB_DT_STRING || buf[0] > r)
    return -1;
  size_t k = 0;
  for (int i = 2; i + 1 < buf[0] && k + 1 < cap; i += 2)
    out[k++] =
        buf[i + 1] == 0 && buf[i] >= 0x20 && buf[i] < 0x7f ? (char)buf[i] : '?';
  out[k] = '\0';
  return 0;
}

static int usb_open(tn_link *l, const tn_link_uri *uri,
                    const tn_line_settings *line, tn_ns deadline) {
  usb_priv *p = tn_link_priv(l);
  const char *t = uri->target;
  const char *want_serial = NULL;
  if (split_target(t, &p->vid, &p->pid, &want_serial))
    return tn_link_fail(l, TN_EINVAL, 0,
                        "usb:%s: expected VID:PID[:SERIAL] in hex "
                        "(usb:1ffb:008a)",
                        t); /* usb_check refuses it first */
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
      char sn[128] = "";
      if (!dd.iSerialNumber ||
          string_ascii(h, dd.iSerialNumber, sn, sizeof sn, deadline) < 0 ||
          strcmp(sn, want_serial) != 0) {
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
    .check = usb_check,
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
