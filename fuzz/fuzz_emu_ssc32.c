/* Fuzz target: random bytes into the ssc32 emulator's request parser (body in
 * fuzz_emu_common.h). The first byte picks nothing (the options are fixed; data[0] is skipped). */
#include "fuzz_emu_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  tn_hw_option opts[] = {{"baud", "115200"}, {"channels", "32"}};
  return tn_fuzz_emu_run("ssc32", opts, TN_FUZZ_EMU_N(opts), data, size);
}
