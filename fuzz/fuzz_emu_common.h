/* Shared body of the fuzz_emu_<driver> targets: random bytes into one
 * emulator's request parser, with time advancing between chunks so that
 * replies, ramps, watchdogs and a few timed faults all run. The parser must
 * never crash, hang or read out of bounds, and every reply must come out in
 * time order. Each target only picks the driver and its options (from the
 * first input byte); this header is not a fuzz target itself, so CMake's
 * fuzz/fuzz_*.c glob does not build it on its own. */
#ifndef TN_FUZZ_EMU_COMMON_H
#define TN_FUZZ_EMU_COMMON_H

#include "sim/emu.h"
#include "sim/fault.h"

#include <stddef.h>
#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* data[0] has already been read by the caller to choose the options; the
 * stream proper starts at data[1]. */
static inline int tn_fuzz_emu_run(const char *driver, const tn_hw_option *opts,
                                  int n_options, const uint8_t *data,
                                  size_t size) {
  tn_hw_device_config c = {.name = "fz", .driver = driver, .uri = "sim",
                           .options = opts, .n_options = n_options};
  tn_emu *e;
  if (tn_emu_new(&e, &c, 0) != 0)
    return 0;
  /* A PWM board refuses overload (TN_ENOTSUP); the rest apply to all. */
  static const char *const faults[] = {"stall:1@0.01s", "overload:2@0.02s",
                                       "brownout@0.05s", "corrupt:0.1",
                                       "silent:0.03s+0.01s"};
  tn_emu_samples_set(e, 5000000);
  for (int i = 0; i < 5; i++) {
    tn_sim_fault f;
    if (tn_sim_fault_parse(faults[i], &f) == 0)
      tn_emu_add_fault(e, &f);
  }
  tn_ns t = 0;
  uint8_t out[512];
  size_t i = 1;
  while (i < size) {
    /* Chunks of up to 32 bytes, a byte's worth of time gap after each. */
    size_t n = 1 + data[i] % 32;
    tn_ns gap = (tn_ns)data[i] * 100000;
    i++;
    if (n > size - i)
      n = size - i;
    tn_emu_write(e, data + i, n, t);
    i += n;
    t += gap;
    tn_emu_read(e, out, sizeof out, t);
  }
  tn_emu_step(e, t + 1000000000);
  while (tn_emu_read(e, out, sizeof out, t + 2000000000) > 0) {
  }
  tn_emu_free(e);
  return 0;
}

#define TN_FUZZ_EMU_N(opts) ((int)(sizeof(opts) / sizeof((opts)[0])))

#endif
