/* A Pololu Mini Maestro 12 as a USB device, for the qemu guest: a FunctionFS
 * function (one vendor-class interface, no endpoints) that answers the
 * Maestro's vendor control requests as ../shared/protocols/maestro.md
 * section 7 describes them, written from the device's side of the wire. The
 * kernel's dummy_hcd connects it to the guest's own USB host, so libusb in
 * the same guest talks to it through the real kernel USB stack.
 *
 * Model: 12 servos; SET_TARGET moves a channel toward its target at its
 * speed limit (0.25 us per 10 ms per unit, 0 = instantly), updated whenever a
 * request arrives; GET_SERVO_SETTINGS and GET_VARIABLES report it.
 * Not modelled: acceleration ramps, scripts, parameters, the serial side.
 *
 * usage: maestro_gadget FFS_DIR READY_FILE   (statically linked) */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <linux/usb/ch9.h>
#include <linux/usb/functionfs.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define SERVOS 12

static struct {
  double pos[SERVOS]; /* quarter-microseconds */
  uint16_t target[SERVOS], speed[SERVOS];
  uint8_t accel[SERVOS];
  uint16_t errors;
  double t_last;
} m;

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Move every channel toward its target for the time since the last call. */
static void advance(void) {
  double t = now_s(), dt = t - m.t_last;
  m.t_last = t;
  for (int i = 0; i < SERVOS; i++) {
    double goal = m.target[i];
    if (m.speed[i] == 0 || m.target[i] == 0) {
      m.pos[i] = goal;
      continue;
    }
    double step = m.speed[i] * dt / 0.010; /* units per 10 ms */
    double d = goal - m.pos[i];
    m.pos[i] += d > step ? step : d < -step ? -step : d;
  }
}

static void put16(uint8_t *p, unsigned v) {
  p[0] = (uint8_t)(v & 0xFF);
  p[1] = (uint8_t)(v >> 8);
}

/* The 7-byte servo record: position, target, speed (u16 LE), accel (u8). */
static void servo_record(uint8_t *p, int i) {
  put16(p, (unsigned)(m.pos[i] + 0.5));
  put16(p + 2, m.target[i]);
  put16(p + 4, m.speed[i]);
  p[6] = m.accel[i];
}

static const struct {
  struct usb_functionfs_descs_head_v2 header;
  __le32 fs_count, hs_count;
  struct usb_interface_descriptor fs_intf, hs_intf;
} __attribute__((packed)) descriptors = {
    .header = {.magic = FUNCTIONFS_DESCRIPTORS_MAGIC_V2,
               .length = sizeof descriptors,
               /* ALL_CTRL_RECIP: the Maestro's requests go to the device
                * recipient, which FunctionFS passes on only with this flag. */
               .flags = FUNCTIONFS_HAS_FS_DESC | FUNCTIONFS_HAS_HS_DESC |
                        FUNCTIONFS_ALL_CTRL_RECIP},
    .fs_count = 1,
    .hs_count = 1,
    .fs_intf = {.bLength = sizeof(struct usb_interface_descriptor),
                .bDescriptorType = USB_DT_INTERFACE,
                .bNumEndpoints = 0,
                .bInterfaceClass = USB_CLASS_VENDOR_SPEC},
    .hs_intf = {.bLength = sizeof(struct usb_interface_descriptor),
                .bDescriptorType = USB_DT_INTERFACE,
                .bNumEndpoints = 0,
                .bInterfaceClass = USB_CLASS_VENDOR_SPEC},
};

static const struct {
  struct usb_functionfs_strings_head header;
} __attribute__((packed)) strings = {
    .header = {.magic = FUNCTIONFS_STRINGS_MAGIC,
               .length = sizeof strings,
               .str_count = 0,
               .lang_count = 0},
};

static void stall(int ep0, const struct usb_ctrlrequest *r) {
  /* FunctionFS stalls ep0 when the data stage goes the wrong way. */
  char b;
  if (r->bRequestType & USB_DIR_IN) {
    if (read(ep0, &b, 0) < 0) {
    }
  } else {
    if (write(ep0, &b, 0) < 0) {
    }
  }
}

static void handle(int ep0, const struct usb_ctrlrequest *r) {
  unsigned req = r->bRequest, val = r->wValue, idx = r->wIndex, len = r->wLength;
  uint8_t buf[256];
  memset(buf, 0, sizeof buf);
  advance();
  if ((r->bRequestType & USB_TYPE_MASK) != USB_TYPE_VENDOR) {
    stall(ep0, r);
    return;
  }
  if (r->bRequestType & USB_DIR_IN) {
    size_t n = 0;
    switch (req) {
    case 0x83: /* GET_VARIABLES: the Mini's 8-byte header */
      put16(buf + 2, m.errors);
      n = 8;
      break;
    case 0x87: /* GET_SERVO_SETTINGS */
      for (int i = 0; i < SERVOS; i++)
        servo_record(buf + 7 * i, i);
      n = 7 * SERVOS;
      break;
    default:
      stall(ep0, r);
      return;
    }
    if (n > len)
      n = len;
    if (write(ep0, buf, n) < 0)
      perror("gadget: write ep0");
    return;
  }
  /* OUT requests carry no data here; reading acknowledges the status. */
  int ok = 1;
  switch (req) {
  case 0x85: /* SET_TARGET */
    if (idx < SERVOS)
      m.target[idx] = (uint16_t)val;
    else
      ok = 0;
    break;
  case 0x84: /* SET_SERVO_VARIABLE: speed, or accel with bit 7 of wIndex */
    if ((idx & 0x7F) >= SERVOS)
      ok = 0;
    else if (idx & 0x80)
      m.accel[idx & 0x7F] = (uint8_t)val;
    else
      m.speed[idx] = (uint16_t)val;
    break;
  case 0x86: /* CLEAR_ERRORS */
    m.errors = 0;
    break;
  case 0x82: /* SET_PARAMETER: accepted, not modelled (serial timeout) */
    break;
  default:
    ok = 0;
  }
  if (!ok) {
    stall(ep0, r);
    return;
  }
  if (read(ep0, buf, len) < 0)
    perror("gadget: read ep0");
}

int main(int argc, char **argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s FFS_DIR READY_FILE\n", argv[0]);
    return 2;
  }
  char path[256];
  snprintf(path, sizeof path, "%s/ep0", argv[1]);
  int ep0 = open(path, O_RDWR);
  if (ep0 < 0) {
    perror(path);
    return 1;
  }
  if (write(ep0, &descriptors, sizeof descriptors) < 0 ||
      write(ep0, &strings, sizeof strings) < 0) {
    perror("gadget: descriptors");
    return 1;
  }
  for (int i = 0; i < SERVOS; i++)
    m.target[i] = 6000, m.pos[i] = 6000;
  m.errors = 0x0010; /* a serial protocol error left over, for CLEAR_ERRORS */
  m.t_last = now_s();
  int rf = open(argv[2], O_WRONLY | O_CREAT, 0644);
  if (rf >= 0)
    close(rf);
  for (;;) {
    struct usb_functionfs_event ev[4];
    ssize_t n = read(ep0, ev, sizeof ev);
    if (n < 0) {
      if (errno == EINTR)
        continue;
      perror("gadget: read events");
      return 1;
    }
    for (size_t i = 0; i < (size_t)n / sizeof ev[0]; i++)
      if (ev[i].type == FUNCTIONFS_SETUP)
        handle(ep0, &ev[i].u.setup);
  }
}
