/* Fuzz target: random bytes into the lx16a emulator's request parser (body in
 * fuzz_emu_common.h). The first byte picks whether the emulator auto-loads. */
#include "fuzz_emu_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  tn_hw_option opts[] = {{"ids", "1-3"}, {"auto_load", (data[0] & 1) ? "1" : "0"}};
  return tn_fuzz_emu_run("lx16a", opts, TN_FUZZ_EMU_N(opts), data, size);
}
