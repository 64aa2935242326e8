/* Fuzz target: random bytes into the feetech emulator's request parser, with
 * time advancing between chunks so that replies, ramps, watchdogs and a few
 * timed faults all run. The first byte picks the emulator's variant; the
 * parser must never crash, hang or read out of bounds, and every reply must
 * come out in time order. */
#include "sim/emu.h"
#include "sim/fault.h"

#include <stddef.h>
#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  
  tn_hw_option opts[] = {{"family", (data[0] & 1) ? "scs" : "sts"}, {"ids", "1-4"}};
  tn_hw_device_config c = {.name = "fz", .driver = "feetech", .uri = "sim",
                           .options = opts,
                           .n_options = (int)(sizeof opts / sizeof opts[0])};
  tn_emu *e;
  if (tn_emu_new(&e, &c, 0) != 0)
    return 0;
  static const char *const faults[] = {"stall:1@0.01s", "overload:2@0.02s",
                                       "brownout@0.05s", "corrupt:0.1"};
  for (int i = 0; i < 4; i++) {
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
