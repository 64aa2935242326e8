/* Fuzz target: random bytes into the dynamixel emulator's request parser (body in
 * fuzz_emu_common.h). The first byte picks the protocol version. */
#include "fuzz_emu_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  tn_hw_option opts[] = {{"protocol", (data[0] & 1) ? "1" : "2"}, {"ids", "0-3,200"}};
  return tn_fuzz_emu_run("dynamixel", opts, TN_FUZZ_EMU_N(opts), data, size);
}
