/* Fault injection for the emulators: what can go wrong on a servo bus, made
 * reproducible. A fault is parsed from a short spec string (the CLI's
 * --fault), attached to one emulator, and drives its behaviour from a seeded
 * random generator, so the same seed and the same requests give the same
 * bytes on the wire.
 *
 * Spec syntax:  [DEVICE:]KIND[:ARG][@TIME]
 *   drop:P            each reply is lost with probability P (0..1)
 *   corrupt:P         each reply has one bit of one byte flipped, prob. P
 *   latency:DUR       every reply is DUR later than the device would send it
 *   silent:T+U        the device stops answering at T for U (no +U: for good)
 *   overload:ID@T     servo ID raises its overload error bit at T
 *   overheat:ID@T     servo ID raises its overheating error bit at T
 *   stall:ID@T        servo ID is blocked at T: position stuck, load error
 *   brownout@T        the device resets at T: torque off, settings lost
 * DUR/T/U are numbers with an optional unit us, ms or s (default s). ID may
 * be '*' (every servo of the device) and is a channel number on PWM boards.
 * DEVICE names the device the fault applies to; without it, every device.
 *
 * What it deliberately does not do: model electrical noise byte by byte on
 * the request side (a corrupted request is just a request the device drops,
 * the same as a dropped reply from the host's point of view). */
#ifndef TN_SIM_FAULT_H
#define TN_SIM_FAULT_H

#include "core/clock.h"

#include <stddef.h>
#include <stdint.h>

typedef enum tn_sim_fault_kind {
  TN_SIM_FAULT_DROP,
  TN_SIM_FAULT_CORRUPT,
  TN_SIM_FAULT_LATENCY,
  TN_SIM_FAULT_SILENT,
  TN_SIM_FAULT_OVERLOAD,
  TN_SIM_FAULT_OVERHEAT,
  TN_SIM_FAULT_STALL,
  TN_SIM_FAULT_BROWNOUT,
} tn_sim_fault_kind;

#define TN_SIM_FAULT_ALL_IDS (-1)

typedef struct tn_sim_fault {
  char device[64];     /* "" = every device */
  tn_sim_fault_kind kind;
  double prob;         /* drop, corrupt */
  tn_ns delay_ns;      /* latency */
  tn_ns at_ns;         /* silent, overload, overheat, stall, brownout: start,
                          relative to the emulator's start */
  tn_ns dur_ns;        /* silent: length; -1 = for good */
  int id;              /* overload, overheat, stall; TN_SIM_FAULT_ALL_IDS */
} tn_sim_fault;

/* Parse one spec into *out. Returns 0, or TN_EPARSE (bad syntax, unknown
 * kind, probability outside 0..1, negative time). */
int tn_sim_fault_parse(const char *spec, tn_sim_fault *out);

/* "drop", "corrupt", ... (static). */
const char *tn_sim_fault_kind_name(tn_sim_fault_kind k);

/* The deterministic generator every fault decision draws from (splitmix64):
 * seeded per device from the run's seed and the device's name, so adding a
 * device does not change what another device does. */
typedef struct tn_sim_rng {
  uint64_t s;
} tn_sim_rng;
void tn_sim_rng_seed(tn_sim_rng *r, uint64_t seed, const char *name);
uint64_t tn_sim_rng_u64(tn_sim_rng *r);
/* Uniform in [0, 1). */
double tn_sim_rng_unit(tn_sim_rng *r);

/* Apply the reply-side faults of list[0..n) to a reply about to be sent at
 * t_rel (relative to the emulator's start): returns 1 when it is dropped
 * (silence or drop), else 0 after possibly corrupting buf in place and adding
 * to *delay_ns. Draws from r in a fixed order. */
int tn_sim_fault_filter_reply(const tn_sim_fault *list, int n, tn_sim_rng *r,
                              tn_ns t_rel, uint8_t *buf, size_t len,
                              tn_ns *delay_ns);

#endif
