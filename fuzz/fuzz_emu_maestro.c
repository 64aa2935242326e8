/* Fuzz target: random bytes into the maestro emulator's request parser (body in
 * fuzz_emu_common.h). The first byte picks CRC on or off. */
#include "fuzz_emu_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  int crc = data[0] & 1;
  tn_hw_option opts[] = {{"crc", crc ? "1" : "0"}, {"channels", "24"}};
  return tn_fuzz_emu_run("maestro", opts, TN_FUZZ_EMU_N(opts), data, size);
}
