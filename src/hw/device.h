/* Devices: one interface in front of every servo controller and bus-servo
 * protocol (Maestro, SSC-32, Dynamixel, Feetech, LX-16A, ...). A device is
 * opened from a tn_hw_device_config (config.h) and a channel table that
 * carries each channel's calibration, so device units (quarter-microseconds,
 * ticks) stay inside the driver: callers pass radians, the driver converts
 * with the calibration, rounds to the protocol's units and ALWAYS clamps to
 * the channel's [min, max] (tn_dev_channel_encode). Nothing leaves outside
 * the device-side limits.
 *
 * One `static const tn_dev_ops` table per driver (designated initialisers),
 * listed in drivers.def; driver state is allocated with the device
 * (priv_size). Callers go through the tn_dev_* wrappers, which check
 * arguments and optional slots and count errors by kind.
 *
 * Not here: timing and scheduling (the streamer), safety policy (the
 * limiter), emulation (sim/). The library never prints.
 *
 * Threads: a tn_dev is used by one thread at a time (normally the
 * streamer's). tn_dev_stats_get may be called from another thread; the
 * counters it copies may be torn between fields but each is a plain
 * uint64_t. */
#ifndef TN_HW_DEVICE_H
#define TN_HW_DEVICE_H

#include "core/clock.h"
#include "hw/config.h"
#include "hw/link.h"

#include <stddef.h>
#include <stdint.h>

typedef struct tn_dev tn_dev;
typedef struct tn_dev_ops tn_dev_ops;

/* One channel: a PWM output (Maestro, SSC-32) or a bus servo ID. */
typedef struct tn_dev_channel {
  int id;               /* channel number or bus ID, as the device counts */
  double zero;          /* device value at joint angle 0 */
  double units_per_rad; /* device units per radian; the sign is the
                           direction; never 0 */
  double min, max;      /* device-side limits, device units, min <= max */
} tn_dev_channel;

/* Capabilities, so the streamer can plan. */
enum {
  TN_DEV_CAP_READ_POS = 1u << 0,    /* read_positions reports real values */
  TN_DEV_CAP_READ_STATUS = 1u << 1, /* read_status has error bits */
  TN_DEV_CAP_SPEED = 1u << 2,       /* on-device speed limit */
  TN_DEV_CAP_ACCEL = 1u << 3,       /* on-device acceleration limit */
  TN_DEV_CAP_BATCH = 1u << 4,       /* many channels in one frame */
  TN_DEV_CAP_TORQUE = 1u << 5,      /* torque on/off (else: pulses on/off) */
  TN_DEV_CAP_WATCHDOG = 1u << 6,    /* device stops by itself when the host
                                       goes silent */
  TN_DEV_CAP_PING = 1u << 7,        /* ping/identify answers */
  TN_DEV_CAP_MOVE_TIME = 1u << 8,   /* write_targets honours move_ns */
  TN_DEV_CAP_BUS_IDS = 1u << 9,     /* channel ids are servos on a shared
                                       bus, each answering ping for itself
                                       (Dynamixel, Feetech, LX-16A); not set:
                                       ids are outputs of one controller */
  TN_DEV_CAP_UNCHECKED = 1u << 10,  /* replies carry no checksum (Maestro
                                       and SSC-32 over serial): one flipped
                                       bit reads as a valid answer, so a
                                       single error report may be noise */
  TN_DEV_CAP_READ_IS_OUTPUT = 1u << 11, /* read_positions reports what the
                                           device drives (a PWM board's
                                           pulse), not a sensor on the
                                           shaft */
};

/* Identity from ping. */
typedef struct tn_dev_info {
  int id;                /* the ID that answered */
  uint32_t model_number; /* protocol's model number, 0 if it has none */
  char model[48];        /* "Mini Maestro 12", "XM430-W350", "SSC-32U" */
  char firmware[64];     /* version text, "" when the device cannot say */
} tn_dev_info;

/* Device or channel status. */
typedef struct tn_dev_status {
  uint32_t error_bits; /* the protocol's own error bits (Maestro error
                          register, Dynamixel hardware error status) */
  int moving;          /* 1 moving, 0 settled, -1 unknown */
  int torque;          /* 1 holding (torque or pulses on), 0 limp (torque
                          off: a shutdown, a reset, a brown-out), -1 the
                          protocol cannot tell */
} tn_dev_status;

/* Kinds of error a device counts. */
#define TN_DEV_ERR_KINDS(X)                                                    \
  X(TIMEOUT, "timeout")                                                        \
  X(CRC, "crc")                                                                \
  X(SHORT, "short")                                                            \
  X(LONG, "long")                                                              \
  X(BADID, "bad_id")                                                           \
  X(DEVICE, "device_error")                                                    \
  X(PROTO, "protocol")                                                         \
  X(GONE, "gone")                                                              \
  X(IO, "io")                                                                  \
  X(CLAMPED, "clamped")

typedef enum tn_dev_err_kind {
#define TN_DEV_ERR_ENUM(name, text) TN_DEV_ERR_##name,
  TN_DEV_ERR_KINDS(TN_DEV_ERR_ENUM)
#undef TN_DEV_ERR_ENUM
      TN_DEV_ERR_COUNT
} tn_dev_err_kind;

/* "timeout", "crc", ..., "clamped"; "unknown" out of range. */
const char *tn_dev_err_kind_name(int kind);
/* The kind a TN_E code counts as (TN_ETIMEOUT -> TIMEOUT, TN_ECRC -> CRC,
 * TN_ESHORT, TN_ELONG, TN_EBADID, TN_EDEVICE, TN_EPROTO/TN_EPARSE -> PROTO,
 * TN_EGONE/TN_ECLOSED -> GONE, others -> IO), or -1 for codes that are not
 * device errors (TN_EINVAL, TN_ENOTSUP, >= 0). */
int tn_dev_err_kind_of(int err);

typedef struct tn_dev_stats {
  uint64_t frames_tx; /* command frames sent */
  uint64_t replies;   /* replies decoded successfully */
  uint64_t err[TN_DEV_ERR_COUNT]; /* by tn_dev_err_kind; CLAMPED counts
                                     targets that had to be clamped */
  uint32_t last_error_bits; /* device error bits last reported */
} tn_dev_stats;

/* Bytes on the wire for one batch write of n channels (see the wire slot). */
typedef struct tn_dev_wire {
  size_t tx_bytes; /* host to device */
  size_t rx_bytes; /* device to host (status replies, read-back) */
  int frames;      /* command frames sent */
  int replies;     /* replies waited for (each costs a turnaround) */
} tn_dev_wire;

enum {
  TN_DEV_WIRE_READBACK = 1u << 0, /* include reading the n positions back */
  TN_DEV_WIRE_STATUS = 1u << 1,   /* instead: one read_status health poll
                                     (of one channel on TN_DEV_CAP_BUS_IDS
                                     devices, of the device otherwise) */
};

/* ---- the driver table ----------------------------------------------------
 * Slots get the device; driver state is tn_dev_priv(d), priv_size bytes,
 * zeroed before open. Channel arguments are indexes into the channel table
 * given to tn_dev_open (0..n-1), not IDs; the wrappers check them. Unless
 * said otherwise slots may block on the link, each bounded by the device's
 * response timeout (tn_dev_timeout_ns), and return 0 or a negative TN_E code;
 * wrappers count errors by kind, drivers do not. */
struct tn_dev_ops {
  /* Driver name as in rig files and cfg->driver ("maestro"). */
  const char *name;
  /* One line for docs and `tendon hw ping --help`. */
  const char *description;
  /* TN_DEV_CAP_* bits. A driver may clear some at open for a particular
   * configuration (Maestro Mini-SSC: no read-back) via tn_dev_caps_set. */
  unsigned caps;
  /* Bytes of driver state allocated with the device. */
  size_t priv_size;
  /* Valid channel ids are 0..max_id. */
  int max_id;
  /* Most channels one batch frame can carry (1 when the protocol has no
   * batch write). */
  int max_batch;
  /* Largest frame the driver sends or accepts, bytes. */
  size_t max_frame;
  /* Line settings when the URI names none (Maestro 115200, Dynamixel X
   * 57600). */
  tn_line_settings line_default;
  /* Default response timeout, ms (a rig option "timeout_ms" overrides). */
  int timeout_ms;
  /* Option keys the driver accepts, NULL-terminated (rig validation). */
  const char *const *options;

  /* Required. Parse options (tn_dev_config(d)), check the channel table
   * against the protocol (ids, units), and prepare. The link is already open
   * (tn_dev_link(d)). May talk to the device (Dynamixel pings). Returns 0 or
   * TN_EINVAL (bad option or channel, message in tn_dev_errmsg), link errors.
   * On failure close is not called. */
  int (*open)(tn_dev *d);

  /* Optional. Release driver resources; the link is closed afterwards by the
   * wrapper. Must not block for long. */
  void (*close)(tn_dev *d);

  /* Optional (TN_ENOTSUP). Torque (or pulses) on/off for channel ch, or all
   * channels when ch < 0. */
  int (*set_torque)(tn_dev *d, int ch, int on);

  /* Required. Move n channels: ch[i] (NULL: channel i) to angle_rad[i].
   * Each angle goes through tn_dev_channel_encode (clamped, counted). A
   * driver that can batch sends as few frames as the protocol allows.
   * move_ns > 0 asks for the move to take that long where the device can
   * time moves (TN_DEV_CAP_MOVE_TIME); others ignore it. Never waits for
   * the motion, may wait for a status reply. The wrapper has rejected NaN
   * angles and bad indexes before the call. */
  int (*write_targets)(tn_dev *d, const int *ch, const double *angle_rad,
                       int n, tn_ns move_ns);

  /* Optional (TN_ENOTSUP). On-device limits for channel ch (< 0: all):
   * speed in rad/s, acceleration in rad/s^2; 0 = unlimited. Converted with
   * |units_per_rad| and rounded to the protocol's units; values above the
   * protocol's range are capped at its largest finite limit, small non-zero
   * values become the smallest non-zero limit (never "unlimited"). */
  int (*set_speed)(tn_dev *d, int ch, double speed_rad_s);
  int (*set_accel)(tn_dev *d, int ch, double accel_rad_s2);

  /* Optional (TN_ENOTSUP). Present positions of n channels into
   * angle_rad[i] (decoded with the calibration, not clamped; NaN for a
   * channel that has no position, e.g. a Maestro output that is off). On
   * failure the outputs are unspecified. */
  int (*read_positions)(tn_dev *d, const int *ch, double *angle_rad, int n);

  /* Optional (TN_ENOTSUP). Status of channel ch, or of the device when
   * ch < 0. error_bits also go to stats.last_error_bits, and a non-zero
   * value counts one TN_DEV_ERR_DEVICE (the wrapper does both). */
  int (*read_status)(tn_dev *d, int ch, tn_dev_status *out);

  /* Optional (TN_ENOTSUP). The name of error bit `bit` of error_bits, or
   * NULL when the bit has no meaning. Does not block. */
  const char *(*error_bit_name)(int bit);

  /* The error_bits that mean the device is not doing what it is told
   * (overload, overheating, voltage, a latched shutdown, a Maestro serial
   * error, which sends its servos home): a set one is a device fault for
   * the streamer. 0 means every bit. */
  uint32_t fault_mask;

  /* Optional (TN_ENOTSUP). Ask device/bus ID id (controllers without IDs
   * take id < 0 to mean "the device") who it is. id need not be a channel
   * of the table (scanning); the wrapper passes -1..253, the driver rejects
   * what its protocol cannot address (TN_EINVAL). TN_ETIMEOUT when nothing
   * answers: scanning uses that. */
  int (*ping)(tn_dev *d, int id, tn_dev_info *out);

  /* Optional (TN_ENOTSUP). Arm the device's own watchdog: it stops (per its
   * settings) when no command arrives for timeout_ns; 0 disarms. */
  int (*arm_watchdog)(tn_dev *d, tn_ns timeout_ns);

  /* Optional (TN_ENOTSUP). The device's own "go to safe positions" command
   * (Maestro Go Home, SSC-32 STOP). */
  int (*go_home)(tn_dev *d);

  /* Required. Never blocks, never talks to the device. Bytes for one
   * write_targets of n channels (1..), with TN_DEV_WIRE_READBACK also for
   * one read_positions of the same n, under the options the device was
   * opened with. Returns 0 or TN_EINVAL (n out of range). */
  int (*wire)(const tn_dev *d, int n, unsigned flags, tn_dev_wire *out);
};

/* ---- the caller's API ---------------------------------------------------- */

/* Open a device: find the driver by cfg->driver (TN_ENOENT, message "unknown
 * driver 'x'"), open the link from cfg->uri with the driver's default line
 * settings, copy the channel table (n_channels 1..256; each channel checked:
 * id in 0..max_id, units_per_rad finite and non-zero, min <= max, zero
 * finite -> else TN_EINVAL) and call the driver's open. cfg and its strings
 * are borrowed for the device's lifetime. errmsg (may be NULL) receives a
 * message on failure ("open /dev/ttyACM0: Permission denied", "channel 3: id
 * 40 out of range 0..23"). */
int tn_dev_open(const tn_hw_device_config *cfg, const tn_dev_channel *channels,
                int n_channels, tn_dev **out, char *errmsg, size_t errlen);
/* The same on a link already open (tests, in-process simulators). The
 * device takes ownership of link, also on failure (it is closed then). */
int tn_dev_open_on(const tn_hw_device_config *cfg, tn_link *link,
                   const tn_dev_channel *channels, int n_channels,
                   tn_dev **out, char *errmsg, size_t errlen);
/* The same with a driver table that is not in the registry (a driver
 * under development started from drv_template.c, a test's fake). ops must
 * outlive the device; it needs open, write_targets and wire (TN_EINVAL). */
int tn_dev_open_with(const tn_dev_ops *ops, const tn_hw_device_config *cfg,
                     tn_link *link, const tn_dev_channel *channels,
                     int n_channels, tn_dev **out, char *errmsg,
                     size_t errlen);
/* Close the driver and the link, free. Accepts NULL. */
void tn_dev_close(tn_dev *d);

int tn_dev_set_torque(tn_dev *d, int ch, int on);
/* Returns 0, or the first error; angles are checked (TN_EINVAL for NaN or
 * infinite, nothing sent). */
int tn_dev_write_targets(tn_dev *d, const int *ch, const double *angle_rad,
                         int n, tn_ns move_ns);
int tn_dev_set_speed(tn_dev *d, int ch, double speed_rad_s);
int tn_dev_set_accel(tn_dev *d, int ch, double accel_rad_s2);
int tn_dev_read_positions(tn_dev *d, const int *ch, double *angle_rad, int n);
int tn_dev_read_status(tn_dev *d, int ch, tn_dev_status *out);
int tn_dev_ping(tn_dev *d, int id, tn_dev_info *out);
int tn_dev_arm_watchdog(tn_dev *d, tn_ns timeout_ns);
int tn_dev_go_home(tn_dev *d);
int tn_dev_wire_get(const tn_dev *d, int n, unsigned flags, tn_dev_wire *out);
/* Wire time of tn_dev_wire_get's bytes at the link's byte time, ns (0 when
 * the link has no line rate). */
tn_ns tn_dev_wire_time_ns(const tn_dev *d, const tn_dev_wire *w);
/* ---- presence, faults and deadlines (the streamer's side) ----------------
 * Now on the device's link clock (tn_link_now). */
tn_ns tn_dev_now(const tn_dev *d);
/* Cap every blocking call of this device at `deadline` (on the link's
 * clock; 0 removes the cap): a transaction that would wait past it ends
 * there with TN_ETIMEOUT. The streamer sets the end of the tick before it
 * talks to a device, so a slow, silent or flooding peer cannot hold the
 * streaming thread past its tick, whatever the driver's own timeouts. */
void tn_dev_set_deadline(tn_dev *d, tn_ns deadline);
tn_ns tn_dev_deadline_get(const tn_dev *d);
/* The deadline for a reply of rx_bytes to a request of tx_bytes sent now:
 * now + the wire time of both at the link's byte time + the device's return
 * delay + the link's latency + the response margin (tn_dev_timeout_ns),
 * and never past the cap of tn_dev_set_deadline. Drivers compute every
 * reply deadline with it. */
tn_ns tn_dev_reply_deadline(const tn_dev *d, size_t tx_bytes,
                            size_t rx_bytes);
/* Presence check before the first command: ask each configured channel
 * (ping every bus ID on TN_DEV_CAP_BUS_IDS devices) or the controller
 * (ping(-1): Maestro Get Errors, SSC-32 VER) whether it is there. Returns 0
 * when all answered; TN_ENOTSUP when the protocol as configured cannot
 * answer (Maestro in Mini SSC mode: write-only); else the first failure
 * (TN_ETIMEOUT, TN_ECRC, ...) with msg naming what did not answer, the
 * port and the baud ("id 7 did not answer a ping on serial:/dev/ttyUSB0 at
 * 1000000 baud: no reply within 4 ms (wrong port or baud, no power, or no
 * return line?)"). msg may be NULL. */
int tn_dev_check(tn_dev *d, char *msg, size_t n);
/* Device-reported faults since the last call: the error bits (with the
 * driver's fault_mask applied) that any reply or status read carried,
 * OR-ed together, and in *channel the channel index they came from first
 * (-1: the device as a whole). Cleared by the call. */
uint32_t tn_dev_faults_take(tn_dev *d, int *channel);

/* Write the names of the set bits of bits, comma-separated, into buf
 * ("serial CRC error, serial timeout"); unnamed bits as "bit N". Returns
 * snprintf's length. */
int tn_dev_error_bits_describe(const tn_dev *d, uint32_t bits, char *buf,
                               size_t n);

unsigned tn_dev_caps(const tn_dev *d);
const tn_dev_ops *tn_dev_get_ops(const tn_dev *d);
void tn_dev_stats_get(const tn_dev *d, tn_dev_stats *out);
/* Message of the last failure ("" when none). */
const char *tn_dev_errmsg(const tn_dev *d);

/* ---- registry (registry.c, from drivers.def) ----------------------------- */
/* The driver named name, or NULL. */
const tn_dev_ops *tn_dev_driver_find(const char *name);
/* All compiled-in drivers, NULL-terminated, static. */
const tn_dev_ops *const *tn_dev_drivers(void);

/* ---- calibration (pure functions, also for tests and the sim) ------------ */
/* Device value for angle_rad: zero + angle_rad * units_per_rad, rounded to
 * the nearest integer, then clamped to [ceil(min), floor(max)]. *out gets
 * the result. Returns 0, 1 when it had to clamp, TN_EINVAL when angle_rad is
 * not finite (*out untouched). */
int tn_dev_channel_encode(const tn_dev_channel *c, double angle_rad,
                          long *out);
/* Angle of device value units: (units - zero) / units_per_rad. */
double tn_dev_channel_decode(const tn_dev_channel *c, double units);

/* ---- for drivers --------------------------------------------------------- */
void *tn_dev_priv(tn_dev *d);
const void *tn_dev_priv_const(const tn_dev *d);
tn_link *tn_dev_link(tn_dev *d);
const tn_link *tn_dev_link_const(const tn_dev *d);
const tn_hw_device_config *tn_dev_config(const tn_dev *d);
const tn_dev_channel *tn_dev_channel_get(const tn_dev *d, int index);
int tn_dev_n_channels(const tn_dev *d);
/* Response timeout for one transaction (the driver default, or the
 * "timeout_ms" option), ns. */
tn_ns tn_dev_timeout_ns(const tn_dev *d);
/* Inter-byte timeout for replies: max(2 ms, 20 byte times) unless the
 * "interbyte_ms" option says otherwise. */
tn_ns tn_dev_interbyte_ns(const tn_dev *d);
/* Narrow the capability bits for this configuration (a subset of ops->caps). */
void tn_dev_caps_set(tn_dev *d, unsigned caps);
/* Count a sent frame / a good reply / a CLAMPED target; record error bits. */
void tn_dev_count_frame(tn_dev *d);
void tn_dev_count_reply(tn_dev *d);
void tn_dev_count_clamped(tn_dev *d);
void tn_dev_set_error_bits(tn_dev *d, uint32_t bits);
/* A reply (or status read) of channel index ch (-1: the device) carried
 * error bits: record them as tn_dev_set_error_bits does, and keep the ones
 * in the fault mask for tn_dev_faults_take. */
void tn_dev_report_error_bits(tn_dev *d, int ch, uint32_t bits);
/* The bits of tn_dev_report_error_bits that are faults: ops->fault_mask,
 * or every bit when the driver sets none. */
uint32_t tn_dev_fault_mask(const tn_dev *d);
/* A status read of channel index ch found error bits and torque (1 holds,
 * 0 limp) on a servo the host switched on when torque_on: limp there adds
 * TN_DEV_FAULT_TORQUE_OFF; the bits are reported and added to out, and
 * out->torque stays 1 only while every channel read holds. */
void tn_dev_status_add(tn_dev *d, int ch, tn_dev_status *out, uint32_t bits,
                       int torque, int torque_on);
/* Record a message for tn_dev_errmsg; returns code. */
#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
int tn_dev_fail(tn_dev *d, int code, const char *fmt, ...);

/* Send a whole frame and (when reply_len > 0) read exactly reply_len bytes
 * before the response timeout: the transaction nearly every serial driver
 * needs. Flushes stale input first when reply_len > 0. Returns the bytes
 * read (== reply_len) or TN_ETIMEOUT (nothing came), TN_ESHORT (fewer came
 * before the gap), link errors. Counts the frame. */
int tn_dev_xfer(tn_dev *d, const uint8_t *tx, size_t tx_len, uint8_t *rx,
                size_t reply_len);
/* Like tn_dev_xfer's read half, for variable-length replies: read up to
 * cap bytes, ending at the inter-byte gap. Returns the count or an error. */
int tn_dev_read_reply(tn_dev *d, uint8_t *rx, size_t cap);

/* Parse an integer option: absent -> *out = def, 0; bad or outside lo..hi ->
 * TN_EINVAL with a message. */
int tn_dev_option_int(tn_dev *d, const char *key, long lo, long hi, long def,
                      long *out);

/* ---- for drivers: turnaround, capped deadlines, torque lost (issue 11) ----
 * Added with the drivers' side of reply deadlines and device faults.
 *
 * The device's own reply turnaround beyond the wire time (Dynamixel Return
 * Delay Time, the SSC-32's query latency), which tn_dev_reply_deadline adds
 * to every reply. Drivers set it at open from the protocol's documented
 * default or the rig's `return_delay_us`; 0 before that. */
void tn_dev_return_delay_set(tn_dev *d, tn_ns delay_ns);
tn_ns tn_dev_return_delay_ns(const tn_dev *d);
/* What every reply waits beyond its bytes: the return delay and the link's
 * latency (tn_link_latency_ns). */
tn_ns tn_dev_reply_wait_ns(const tn_dev *d);
/* deadline, or the cap of tn_dev_set_deadline when that comes first: for
 * the few waits that are not one reply (a servo rebooting, a USB control
 * transfer), so that no driver waits past the cap. */
tn_ns tn_dev_deadline_capped(const tn_dev *d, tn_ns deadline);
/* tn_dev_read_reply waits until tn_dev_reply_deadline(d, bytes of the last
 * frame tn_dev_xfer sent, cap): that frame is the request it answers. */

/* An error bit every driver may report (in tn_dev_status.error_bits and
 * tn_dev_report_error_bits) next to its protocol's own, and name with
 * error_bit_name: a channel the host switched on was found limp (torque
 * off, pulses off) by a status read, which is how a reset after a
 * brown-out, a latched shutdown or an alarm that unloads the motor shows.
 * It is in every driver's fault_mask. */
#define TN_DEV_FAULT_TORQUE_OFF (UINT32_C(1) << 24)
#define TN_DEV_FAULT_TORQUE_OFF_BIT 24

#endif
