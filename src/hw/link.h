/* Links: the byte transports under every device driver (a serial tty, a TCP
 * socket, a USB device's control pipe; slcan, SocketCAN and hidraw later on
 * the same table). A link is chosen by the scheme of a URI and used through
 * the tn_link_* wrappers, which check arguments and optional slots, keep the
 * counters, and are where tests inject faults. One ops table per backend,
 * libusb's usbi_os_backend style; the backend's own state is allocated with
 * the tn_link object (priv_size).
 *
 * This layer moves bytes and nothing else: it does not frame, checksum or
 * retry device protocols (that is the drivers' work), and it never prints.
 *
 * Time: every blocking call takes an absolute deadline on the link's clock
 * (tn_link_now(l) + timeout), so a driver's budget for one transaction is
 * spent once however many calls it takes. Nothing here blocks without one:
 * write, read, drain and control wait at most until their deadline, flush
 * and close are bounded by a byte count or a short fixed time (a flooding
 * peer or a stuck adapter is reported, never waited out). The clock is
 * CLOCK_MONOTONIC for every OS backend; an in-process backend (an emulator on
 * simulated time) may be given a manual clock with tn_link_set_clock, and then
 * every deadline its callers compute is on that clock.
 *
 * Threads: a tn_link is used by one thread at a time; different links are
 * independent. */
#ifndef TN_HW_LINK_H
#define TN_HW_LINK_H

#include "core/clock.h"

#include <stddef.h>
#include <stdint.h>

typedef struct tn_link tn_link;
typedef struct tn_link_ops tn_link_ops;

/* ---- URIs ----------------------------------------------------------------
 * scheme:target[?key=value&key=value]
 *   serial:/dev/ttyACM0?baud=1000000&parity=none&stop=1&data=8
 *   tcp:127.0.0.1:5000[?baud=115200]   (baud only informs the wire-time
 *                                        budget of a serial bridge behind it)
 *   usb:1ffb:0089[:SERIAL]
 *   null:[?baud=115200]                 (writes vanish, reads time out at
 *                                        once: dry runs and wire budgets)
 * Every link also takes latency_ms=N (0..10000): the transport latency
 * tn_link_latency_ns reports, overriding what the backend found (a network
 * bridge's hop, an adapter whose timer the OS does not show).
 * The parser splits the text; each backend validates its own target and
 * parameters (TN_EINVAL with a message naming the bad part). A URI holds
 * printable ASCII only (no spaces or control characters). */
#define TN_LINK_URI_MAX 256
#define TN_LINK_MAX_PARAMS 8

typedef struct tn_link_param {
  char key[24];
  char value[72];
} tn_link_param;

typedef struct tn_link_uri {
  char scheme[16];
  char target[TN_LINK_URI_MAX];
  int n_params;
  tn_link_param params[TN_LINK_MAX_PARAMS];
} tn_link_uri;

/* Split uri into *out. TN_EINVAL when there is no "scheme:", a byte is not
 * printable ASCII (0x21..0x7e), a part is too long, a parameter has no '=',
 * or there are more than TN_LINK_MAX_PARAMS parameters. It does not check
 * that the scheme exists (tn_link_uri_check does). */
int tn_link_uri_parse(const char *uri, tn_link_uri *out);
/* The value of parameter key, or NULL. */
const char *tn_link_uri_param(const tn_link_uri *u, const char *key);

/* ---- line settings ------------------------------------------------------- */
typedef enum tn_parity {
  TN_PARITY_NONE,
  TN_PARITY_ODD,
  TN_PARITY_EVEN,
} tn_parity;

typedef struct tn_line_settings {
  uint32_t baud;     /* bit/s; any value, standard or not (1000000, 4500000) */
  uint8_t data_bits; /* 5..8 */
  uint8_t stop_bits; /* 1 or 2 */
  tn_parity parity;
} tn_line_settings;

/* 115200 8N1: what tn_link_open uses when the URI names nothing. */
#define TN_LINE_DEFAULT                                                        \
  ((tn_line_settings){.baud = 115200, .data_bits = 8, .stop_bits = 1,          \
                      .parity = TN_PARITY_NONE})

/* Bits on the wire per byte: start + data + parity + stop. */
int tn_line_bits_per_byte(const tn_line_settings *s);
/* Wire time of one byte in nanoseconds (rounded to nearest; 86806 for 8N1 at
 * 115200), or 0 when s->baud is 0 (a link without a line rate). */
tn_ns tn_line_byte_time_ns(const tn_line_settings *s);
/* Parse "baud", "data", "parity" (none|odd|even|n|o|e), "stop" from URI
 * parameters over the values already in *s. TN_EINVAL for a bad value (baud
 * must be 50..12000000). Unknown keys are left for the backend. */
int tn_line_from_uri(const tn_link_uri *u, tn_line_settings *s);

/* ---- errors -------------------------------------------------------------- */
/* What went wrong, in the form a program prints:
 * "open /dev/ttyACM0: Permission denied". os_errno is 0 when no OS call
 * failed (a URI error, a timeout). */
typedef struct tn_link_err {
  int code;     /* the TN_E code that was returned */
  int os_errno; /* the errno beside it, or 0 */
  char msg[192];
} tn_link_err;

/* ---- counters ------------------------------------------------------------ */
typedef struct tn_link_stats {
  uint64_t bytes_tx;
  uint64_t bytes_rx;
  uint64_t writes;       /* tn_link_write calls that succeeded */
  uint64_t reads;        /* tn_link_read calls that returned >= 0 */
  uint64_t timeouts;     /* reads that got nothing by their deadline, writes
                            that could not finish by theirs */
  uint64_t partial_reads; /* reads ended by the inter-byte gap or the deadline
                             with some but not all bytes */
  uint64_t errors;        /* any other failure */
} tn_link_stats;

/* ---- USB-style control transfers (optional slot) ------------------------- */
typedef struct tn_link_control {
  uint8_t request_type; /* bmRequestType; bit 7 set = device to host */
  uint8_t request;      /* bRequest */
  uint16_t value;       /* wValue */
  uint16_t index;       /* wIndex */
  uint16_t length;      /* wLength: bytes in data */
} tn_link_setup;

/* ---- capabilities -------------------------------------------------------- */
enum {
  TN_LINK_CAP_LINE = 1u << 0,    /* has line settings (a UART somewhere) */
  TN_LINK_CAP_DRAIN = 1u << 1,   /* drain waits for bytes to leave the wire */
  TN_LINK_CAP_STREAM = 1u << 2,  /* read/write move a byte stream */
  TN_LINK_CAP_FRAMED = 1u << 3,  /* one write = one frame, one read = one
                                    frame (CAN, HID reports) */
  TN_LINK_CAP_CONTROL = 1u << 4, /* control transfers (USB) */
};

/* ---- the backend table ---------------------------------------------------
 * Every slot receives the link; backend state is tn_link_priv(l), priv_size
 * bytes, zeroed before open. Slots return 0 (or a documented count) or a
 * negative TN_E code, and on failure record the errno with tn_link_fail so
 * the caller can print it. Buffers always belong to the caller and are only
 * used during the call. */
struct tn_link_ops {
  /* URI scheme this backend serves ("serial"). */
  const char *scheme;
  /* One line for `tendon hw list` and docs. */
  const char *description;
  /* TN_LINK_CAP_* bits. */
  unsigned caps;
  /* Bytes of backend state allocated with the link. */
  size_t priv_size;
  /* Largest single write the backend takes in one call; 0 = unlimited
   * (streams). Framed backends put their frame size here (CAN: 16). */
  size_t max_frame;

  /* Optional (NULL: any target, no parameters beyond the line settings).
   * Validate uri->target and every parameter exactly as open would, without
   * touching the OS: tn_link_open calls it before open, so open may assume
   * a checked URI, and tn_link_uri_check (`tendon rig check`) calls it
   * alone. uri holds only the backend's own parameters (latency_ms is taken
   * out), *line the settings already parsed from them. Never blocks.
   * Returns 0, or TN_EINVAL with a one-line reason in why (why_size > 0,
   * NUL-terminated; it names the bad part, not the whole URI). */
  int (*check)(const tn_link_uri *uri, const tn_line_settings *line, char *why,
               size_t why_size);

  /* Required. Open the endpoint that uri->target names, applying the line
   * settings in *line (already parsed from the URI by the caller, defaults
   * filled in) where the backend has a line. May block, bounded by deadline
   * (TCP connect). Returns 0, or TN_EINVAL (bad target/parameter),
   * TN_ENOENT, TN_EACCESS, TN_EBUSY (exclusive open refused), TN_EGONE,
   * TN_ETIMEOUT, TN_EIO. On failure the backend has released everything it
   * took; close is not called. */
  int (*open)(tn_link *l, const tn_link_uri *uri,
              const tn_line_settings *line, tn_ns deadline);

  /* Required. Release everything. Never blocks for long (no drain). */
  void (*close)(tn_link *l);

  /* Optional (TN_ENOTSUP when absent). Write all len bytes of buf, blocking
   * until they are handed to the OS or deadline passes. Returns 0, or
   * TN_ETIMEOUT (some bytes may have gone out: *sent, never NULL, says how
   * many), TN_EGONE (device unplugged, peer hung up), TN_ECLOSED, TN_EIO. */
  int (*write)(tn_link *l, const uint8_t *buf, size_t len, size_t *sent,
               tn_ns deadline);

  /* Optional (TN_ENOTSUP). Read up to len bytes into buf. Blocks until the
   * first byte arrives or deadline passes; after a byte, returns when len
   * bytes have arrived, or when no further byte comes within interbyte_ns
   * (interbyte_ns <= 0: wait for len bytes until the deadline), or at the
   * deadline. Returns the count (> 0; what arrived), or TN_ETIMEOUT when
   * nothing arrived by the deadline, TN_EGONE when the device went away
   * (pty master closed, USB unplugged: EIO or POLLHUP), TN_ECLOSED (TCP
   * peer closed), TN_EIO. */
  int (*read)(tn_link *l, uint8_t *buf, size_t len, tn_ns deadline,
              tn_ns interbyte_ns);

  /* Optional (0 when absent: nothing to wait for). Wait until written bytes
   * have left the transmitter, so a half-duplex bus can turn around, but
   * never past deadline: flow control or a stuck adapter can hold output
   * forever, so this polls the output queue rather than calling tcdrain.
   * Returns 0, TN_ETIMEOUT (bytes still queued at the deadline), TN_EGONE,
   * TN_EIO. */
  int (*drain)(tn_link *l, tn_ns deadline);

  /* Optional (0 when absent). Discard received bytes not yet read (and not
   * yet sent output), so a late reply to an abandoned request cannot be
   * mistaken for the next one. Never blocks, and bounded: a backend that
   * has to read input to drop it drops at most TN_LINK_FLUSH_MAX bytes and
   * returns TN_EIO ("peer floods input") when more is still coming, rather
   * than reading for as long as the peer sends. Returns 0, TN_ECLOSED,
   * TN_EGONE, TN_EIO. */
  int (*flush)(tn_link *l);

  /* Optional (TN_ENOTSUP, only for links with TN_LINK_CAP_LINE). Apply new
   * line settings. Returns 0, TN_EINVAL (the OS refused the value),
   * TN_EIO. */
  int (*set_line)(tn_link *l, const tn_line_settings *s);

  /* Optional (TN_ENOTSUP). One control transfer; data holds c->length bytes
   * to send (host to device) or receives them (device to host). May block
   * until deadline. Returns the bytes transferred (>= 0), or TN_ETIMEOUT,
   * TN_EGONE, TN_EACCESS, TN_EPROTO (stalled: the device refused the
   * request), TN_EIO. */
  int (*control)(tn_link *l, const tn_link_setup *c, uint8_t *data,
                 tn_ns deadline);
};

/* Most input a flush reads and drops before it calls the peer a flood: 64
 * KiB is far more than any stale reply (a few hundred bytes) and takes
 * microseconds to copy. */
#define TN_LINK_FLUSH_MAX 65536

/* ---- the caller's API ---------------------------------------------------- */

/* Open a link from a URI. Line settings: TN_LINE_DEFAULT, then *line_default
 * when not NULL (a driver's usual baud), then the URI's parameters. On
 * success *out owns the link (close with tn_link_close). On failure *out is
 * NULL, the TN_E code is returned and *err (may be NULL) says why, e.g.
 * code TN_EACCESS, os_errno EACCES, msg "open /dev/ttyACM0: Permission
 * denied". Unknown scheme: TN_ENOTSUP, "unknown link scheme 'foo' (known:
 * serial, tcp, usb)". timeout_ms bounds the open (TCP connect); <= 0 means
 * 2000. */
int tn_link_open(const char *uri, const tn_line_settings *line_default,
                 int timeout_ms, tn_link **out, tn_link_err *err);
/* Validate uri exactly as tn_link_open would (the same parser, scheme table,
 * line settings and backend check slot), without opening anything or
 * touching the OS. Returns 0; TN_EINVAL for a malformed URI, target or
 * parameter; TN_ENOTSUP for a scheme with no backend in this build: unknown
 * ("unknown link scheme 'ftp' (known: serial, tcp, usb, null)"), planned
 * but not written ("link scheme 'can' is not implemented yet (known: ...)",
 * also slcan and hid), or left out of the build (usb without libusb). why
 * (may be NULL) gets a one-line reason, NUL-terminated; it does not repeat
 * the URI. line_default as for tn_link_open (may be NULL). Thread-safe. */
int tn_link_uri_check(const char *uri, const tn_line_settings *line_default,
                      char *why, size_t why_size);
/* The same with a backend that is not in the scheme table (a test's fake
 * transport, an in-process simulator endpoint); the URI's scheme is not
 * checked against ops->scheme. ops must outlive the link. */
int tn_link_open_with(const tn_link_ops *ops, const char *uri,
                      const tn_line_settings *line_default, int timeout_ms,
                      tn_link **out, tn_link_err *err);
/* Close and free. Accepts NULL. */
void tn_link_close(tn_link *l);

/* The wrappers: argument checks (TN_EINVAL for NULL buffers with len > 0),
 * optional slots, counters, fault injection. Same returns as the slots. */
int tn_link_write(tn_link *l, const void *buf, size_t len, tn_ns deadline);
int tn_link_read(tn_link *l, void *buf, size_t len, tn_ns deadline,
                 tn_ns interbyte_ns);
/* Drain by deadline (on the link's clock, as every deadline here). */
int tn_link_drain(tn_link *l, tn_ns deadline);
int tn_link_flush(tn_link *l);
int tn_link_set_line(tn_link *l, const tn_line_settings *s);
int tn_link_control(tn_link *l, const tn_link_setup *c, void *data,
                    tn_ns deadline);

/* The line settings in force (baud 0 for links without a line). */
const tn_line_settings *tn_link_line(const tn_link *l);
/* tn_line_byte_time_ns of the current line settings; 0 without a line. */
tn_ns tn_link_byte_time_ns(const tn_link *l);
/* The ops table, the URI the link was opened with. */
const tn_link_ops *tn_link_get_ops(const tn_link *l);
const char *tn_link_uri_text(const tn_link *l);
/* Copy of the counters. */
void tn_link_stats_get(const tn_link *l, tn_link_stats *out);
/* The clock deadlines on this link are measured on (tn_clock_system() unless
 * set). Set it right after open, before any I/O, and only for backends that
 * do not wait on the OS (an fd backend polls CLOCK_MONOTONIC whatever the
 * clock says). c is borrowed and must outlive the link; NULL restores the
 * system clock. */
void tn_link_set_clock(tn_link *l, const tn_clock *c);
const tn_clock *tn_link_clock(const tn_link *l);
/* Now on the link's clock. */
tn_ns tn_link_now(const tn_link *l);
/* How late a reply can reach the reader beyond its wire time because of the
 * transport itself (a USB-serial adapter's latency timer, a network hop),
 * ns; 0 when the backend knows of none. Reply deadlines add it. Backends
 * set it at open with tn_link_latency_set (serial: the FTDI latency timer
 * from sysfs); a URI's latency_ms=N overrides it on every link. */
tn_ns tn_link_latency_ns(const tn_link *l);
/* The last failure on this link (code 0 when none yet). */
const tn_link_err *tn_link_last_err(const tn_link *l);

/* The known backends, NULL-terminated, static (for `tendon hw list`). */
const tn_link_ops *const *tn_link_backends(void);

/* ---- fault injection (tests, simulator) ----------------------------------
 * The hook sees each operation at the wrapper. For TN_LINK_OP_WRITE it runs
 * before the backend with the outgoing bytes in buf and *len (it may shorten
 * *len to send a truncated frame or alter bytes in its own copy: buf is a
 * scratch copy of up to TN_LINK_FAULT_MAX bytes). For TN_LINK_OP_READ it runs
 * after the backend with the received bytes (it may corrupt them or shorten
 * *len). Returning a negative TN_E code makes the operation fail with it. */
typedef enum tn_link_op {
  TN_LINK_OP_WRITE,
  TN_LINK_OP_READ,
} tn_link_op;
#define TN_LINK_FAULT_MAX 1024
typedef int (*tn_link_fault_fn)(void *user, tn_link_op op, uint8_t *buf,
                                size_t *len);
void tn_link_set_fault(tn_link *l, tn_link_fault_fn fn, void *user);

/* ---- for backends -------------------------------------------------------- */
void *tn_link_priv(tn_link *l);
/* Record a failure: code, errno (0 if none) and a printf-style message; the
 * message gets ": strerror(os_errno)" appended when os_errno is non-zero.
 * Returns code, so a backend can write `return tn_link_fail(l, ...)`. */
#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
int tn_link_fail(tn_link *l, int code, int os_errno, const char *fmt, ...);
/* Backends that change line settings themselves (set_line) report the new
 * ones here so tn_link_line stays true. */
void tn_link_line_set_current(tn_link *l, const tn_line_settings *s);
/* The transport latency tn_link_latency_ns reports. */
void tn_link_latency_set(tn_link *l, tn_ns latency_ns);
/* For check slots: 0 when every parameter of u is one of keys
 * (NULL-terminated; may be NULL for none), else TN_EINVAL with "unknown
 * parameter 'speed' (known: baud, ..., latency_ms)" in why. */
int tn_link_params_allowed(const tn_link_uri *u, const char *const *keys,
                           char *why, size_t why_size);

/* Milliseconds from now until deadline for poll(), rounded up, clamped to
 * [0, INT32_MAX]. */
int tn_deadline_poll_ms(tn_ns deadline);

#endif
