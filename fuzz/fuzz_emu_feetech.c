/* Fuzz target: random bytes into the feetech emulator's request parser (body in
 * fuzz_emu_common.h). The first byte picks the servo family. */
#include "fuzz_emu_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  tn_hw_option opts[] = {{"family", (data[0] & 1) ? "scs" : "sts"}, {"ids", "1-4"}};
  return tn_fuzz_emu_run("feetech", opts, TN_FUZZ_EMU_N(opts), data, size);
}
