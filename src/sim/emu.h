/* The emulator interface: one simulated device (a Maestro board, a Dynamixel
 * bus of many IDs, ...) seen from its wire. Bytes from the host go in with the
 * time they were handed to the wire; reply bytes come out with the time each
 * one has fully arrived at the host, after the device's return delay and the
 * transmission time at the configured baud (10 bits per byte, 8N1). The
 * emulator owns its state: control tables, error registers, one servo model
 * (servo.h) per channel or ID, its faults (fault.h).
 *
 * Every emulator is written from the protocol documentation on the DEVICE's
 * side of the wire; none of them calls or shares code with a hw/ driver.
 *
 * What it deliberately does not do: talk to any OS object (endpoint.c serves
 * an emulator over a pty or a socketpair) or read a clock (time is always an
 * argument).
 *
 * Thread-safety: every function here takes the emulator's own lock, so an
 * endpoint thread and a recorder thread may share one emulator. */
#ifndef TN_SIM_EMU_H
#define TN_SIM_EMU_H

#include "core/clock.h"
#include "hw/config.h"
#include "sim/fault.h"

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

typedef struct tn_emu tn_emu;

/* Make the emulator for cfg->driver ("maestro", "dynamixel", "ssc32",
 * "feetech", "lx16a") with its options (all optional):
 *   baud            line rate for the wire-time model (per-driver default)
 *   ids             bus servos: "1-6", "1,2,5" (default "1")
 *   channels        PWM boards: channel count (Maestro 6/12/18/24, SSC-32 32)
 *   return_delay_us extra turnaround before every reply
 *   max_vel, max_acc, tau_ms, deadband   servo model defaults, device units
 *   pose_range      where a shaft may be at power-on, per channel in channel
 *                   order: "lo:hi,lo:hi,..." in device units (an empty entry
 *                   keeps the device's own range)
 *   and driver-specific keys (docs/simulator.md).
 * Power-on state is the real device's: every output off or torque off (a
 * Maestro channel whose home_qus says "go to" excepted), and each shaft
 * where the driver's explicit option puts it (Maestro initial_qus, bus
 * servos initial) or else at a pose drawn from the seed (tn_emu_set_seed)
 * inside its pose range: the same seed and name give the same pose. A
 * shaft does not move until the first pulse or torque-on.
 * t0 is the emulator's start: fault times count from it. Returns 0 and sets
 * *out, TN_ENOTSUP for a driver with no emulator, TN_EINVAL for a bad option
 * (its key is named in the log), TN_ENOMEM. *out is NULL after an error.
 * The strings of cfg are copied. */
int tn_emu_new(tn_emu **out, const tn_hw_device_config *cfg, tn_ns t0);
/* Free; accepts NULL. */
void tn_emu_free(tn_emu *e);

/* 1 when driver has an emulator. */
int tn_emu_supported(const char *driver);

/* Seed the fault generator and the power-on poses (default seed 0). Called
 * before the first byte, it also re-draws the power-on pose of every shaft
 * that no option placed (later calls change only the fault decisions). */
void tn_emu_set_seed(tn_emu *e, uint64_t seed);
/* Attach a fault. A fault whose device is set and differs from the
 * emulator's name is ignored (returns 0). TN_ENOTSUP (logged, with the
 * reason tn_emu_fault_refusal gives) for a kind the device cannot show;
 * TN_ENOMEM. */
int tn_emu_add_fault(tn_emu *e, const tn_sim_fault *f);
/* NULL when the device can show fault kind k, else why not (static text):
 * a PWM board has no sensor for its hobby servos' overload or heat. */
const char *tn_emu_fault_refusal(const tn_emu *e, tn_sim_fault_kind k);

/* Write a trace of every request chunk and every reply that crossed the wire
 * to f (borrowed; NULL stops tracing). Line format:
 *   <seconds since t0, 6 decimals> <'>' host to device | '<' device to host>
 *   <bytes as upper-case hex separated by spaces>
 * Reply lines carry the time the reply's first byte starts on the wire. */
void tn_emu_set_trace(tn_emu *e, FILE *f);

/* Bytes the host handed to the wire at time t. Parsed as they arrive (each
 * byte lands byte_ns after the previous one, or after t). 0 or TN_EINVAL. */
int tn_emu_write(tn_emu *e, const uint8_t *data, size_t n, tn_ns t);
/* Copy up to cap reply bytes that have arrived at the host by `now`; returns
 * the count. */
size_t tn_emu_read(tn_emu *e, uint8_t *buf, size_t cap, tn_ns now);
/* When the next reply byte arrives at the host, or -1 when none is queued. */
tn_ns tn_emu_next_ready(tn_emu *e);
/* Advance the servo models and the timed faults to t. Optional: every call
 * above also advances to its own time. */
void tn_emu_step(tn_emu *e, tn_ns t);

const char *tn_emu_name(const tn_emu *e);
const char *tn_emu_driver(const tn_emu *e);
long tn_emu_baud(const tn_emu *e);

/* Channels (servo IDs or PWM outputs), in a fixed order. Names are
 * "<device>.<id>" (static for the emulator's lifetime). */
int tn_emu_n_channels(const tn_emu *e);
const char *tn_emu_channel_name(const tn_emu *e, int i);
int tn_emu_channel_id(const tn_emu *e, int i);
/* The simulated physical position of channel i at time t, device units. */
double tn_emu_channel_pos(tn_emu *e, int i, tn_ns t);
/* 1 when channel i holds its shaft at time t (torque on; on a PWM board:
 * the servo is getting pulses), 0 when it is limp, -1 for a bad index. */
int tn_emu_channel_holding(tn_emu *e, int i, tn_ns t);

/* Everything about one channel's shaft at time t, from the device side. */
typedef struct tn_emu_channel_state {
  double pos;     /* physical position, device units */
  double vel;     /* device units per second */
  double goal;    /* where the servo is heading (its own goal) */
  double initial; /* where the shaft was at power-on */
  int holding;    /* as tn_emu_channel_holding */
  int stalled;    /* 1 while a stall fault blocks it */
  int moving;     /* 1 until the profile and the lag have settled */
} tn_emu_channel_state;
/* 0, or TN_EINVAL for a bad index (*out untouched). */
int tn_emu_channel_state_get(tn_emu *e, int i, tn_ns t,
                             tn_emu_channel_state *out);

/* A time series of every channel's position and holding state, sampled
 * at t0 + k * period_ns as the emulator's time passes (whatever the calls
 * that move it), so a test can say where every shaft went and when torque
 * dropped without polling. period_ns 0 stops sampling (the samples stay).
 * Samples before the call are not made up. 0, TN_EINVAL (period < 1 us). */
int tn_emu_samples_set(tn_emu *e, tn_ns period_ns);
/* Samples taken so far. Sampling stops by itself after
 * TN_EMU_MAX_SAMPLES (or when memory runs out). */
#define TN_EMU_MAX_SAMPLES 4000000
int tn_emu_samples_n(tn_emu *e);
/* Sample k: its time, and n_channels positions and holding flags (either
 * array may be NULL). 0 or TN_EINVAL. */
int tn_emu_sample_get(tn_emu *e, int k, tn_ns *t, double *pos,
                      uint8_t *holding);

#endif
