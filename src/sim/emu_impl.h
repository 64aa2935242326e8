/* Private to src/sim/: what an emulator backend implements and the helpers
 * emu.c gives it. One static const tn_emu_ops per protocol; its state lives in
 * the priv area allocated with the emulator (priv_size). Every op is called
 * with the emulator's lock held and must not block. Not an installed API. */
#ifndef TN_SIM_EMU_IMPL_H
#define TN_SIM_EMU_IMPL_H

#include "sim/emu.h"
#include "sim/servo.h"

typedef struct tn_emu_ops {
  const char *driver;
  size_t priv_size;
  long default_baud;
  /* Read the options, make the channels (tn_emu_add_channel) and set the
   * device to its power-on state. 0 or a negative TN_E code. Required. */
  int (*init)(tn_emu *e, const tn_hw_device_config *cfg);
  /* One byte from the host, fully received at t. Required. */
  void (*rx_byte)(tn_emu *e, uint8_t b, tn_ns t);
  /* A timed fault fires at t (overload, overheat, stall, brownout); the
   * generic part has already frozen a stalled servo. Required. */
  void (*event)(tn_emu *e, const tn_sim_fault *f, tn_ns t);
  /* Periodic housekeeping up to t (watchdogs). Optional. */
  void (*tick)(tn_emu *e, tn_ns t);
  /* Fault kinds the device cannot show (bit 1u << kind), refused by
   * tn_emu_add_fault with no_faults_why. */
  unsigned no_faults;
  const char *no_faults_why;
} tn_emu_ops;

extern const tn_emu_ops tn_emu_maestro_ops;
extern const tn_emu_ops tn_emu_dynamixel_ops;
extern const tn_emu_ops tn_emu_ssc32_ops;
extern const tn_emu_ops tn_emu_feetech_ops;
extern const tn_emu_ops tn_emu_lx16a_ops;

void *tn_emu_priv(tn_emu *e);
tn_ns tn_emu_t0(const tn_emu *e);
/* Time of one byte on the wire. */
tn_ns tn_emu_byte_ns(const tn_emu *e);

/* Queue a reply: it starts on the wire delay_ns after t (the end of the
 * request), or when the previous reply has finished, whichever is later;
 * reply-side faults may drop, corrupt or delay it. Returns the time the
 * reply's last byte leaves the device (as if sent, even when a fault dropped
 * it), so a bus of servos can chain their replies. */
tn_ns tn_emu_reply(tn_emu *e, tn_ns t, tn_ns delay_ns, const uint8_t *d,
                  size_t n);

/* Add a channel with servo parameters p (device units) at bus id / channel
 * number id. p->initial NAN means "no option placed this shaft": once init
 * has returned, emu.c draws its power-on pose from the seed inside the
 * channel's pose range (default p->min..p->max; tn_emu_pose_range_set; the
 * pose_range option overrides both). Returns its index or TN_ENOMEM. */
int tn_emu_add_channel(tn_emu *e, int id, const tn_sim_servo_params *p);
/* The device's own range for channel i's power-on pose (a Maestro's
 * min/max pulse, a bus servo's angle limits). */
void tn_emu_pose_range_set(tn_emu *e, int i, double lo, double hi);
/* Channel index of id, or -1. */
int tn_emu_find_id(const tn_emu *e, int id);
/* The servo of channel i, stepped to t. */
tn_sim_servo *tn_emu_servo(tn_emu *e, int i, tn_ns t);
/* Re-initialise every servo from its parameters at t (brown-out). */
void tn_emu_reset_servos(tn_emu *e, tn_ns t);
/* 1 while channel i is stalled by a fault. */
int tn_emu_stalled(const tn_emu *e, int i);

/* Option helpers: a long in [lo, hi] (default def when absent), a finite
 * double (the servo model refuses negative limits itself), an id list "1-6,9" into ids[cap]. 0 or TN_EINVAL (logged). */
int tn_emu_opt_long(const tn_hw_device_config *c, const char *key, long def,
                    long lo, long hi, long *out);
int tn_emu_opt_double(const tn_hw_device_config *c, const char *key,
                      double def, double *out);
int tn_emu_opt_ids(const tn_hw_device_config *c, const char *def, int lo,
                   int hi, int *ids, int cap, int *n);
/* The common servo-model options (max_vel, max_acc, tau_ms, deadband) on top
 * of the emulator's defaults in p. */
int tn_emu_opt_servo(const tn_hw_device_config *c, tn_sim_servo_params *p);
/* Return delay from the "return_delay_us" option, default def_ns. */
tn_ns tn_emu_opt_delay(const tn_hw_device_config *c, tn_ns def_ns);

/* Little-endian helpers shared by the backends. */
/* Device side of the "FF FF ID LEN INST params CHK" framing shared by
 * Dynamixel 1.0 and Feetech SCS/STS (checksum ~(ID + LEN + ... ) & 0xFF). */
typedef struct tn_emu_ff_parser {
  uint8_t buf[260];
  int n;
} tn_emu_ff_parser;
/* Feed one byte: 0 while incomplete, 1 for a frame with a good checksum
 * (buf[2] = ID, buf[3] = LEN, buf[4] = INST, params from buf[5], n bytes in
 * all), -1 for a complete frame with a bad checksum. The caller resets n to
 * 0 after a 1 or -1. */
int tn_emu_ff_feed(tn_emu_ff_parser *p, uint8_t b);
/* Build FF FF id len=n+2 code params CHK into out (n + 6 bytes). */
size_t tn_emu_ff_build(uint8_t *out, uint8_t id, uint8_t code,
                       const uint8_t *params, size_t n);

static inline unsigned tn_emu_le16(const uint8_t *p) {
  return (unsigned)p[0] | (unsigned)p[1] << 8;
}
static inline uint32_t tn_emu_le32(const uint8_t *p) {
  return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
         (uint32_t)p[3] << 24;
}

#endif
