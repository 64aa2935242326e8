/* Fuzz target: random bytes into the maestro emulator's request parser (body in
 * fuzz_emu_common.h). The first byte picks CRC on or off (bit 0) and, with
 * bit 1, a 30 ms serial timeout and home settings of every kind (off, a
 * pulse, ignore), so errors and timeouts send channels home while packets
 * arrive. */
#include "fuzz_emu_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  int crc = data[0] & 1, home = data[0] & 2;
  tn_hw_option opts[] = {{"crc", crc ? "1" : "0"},
                         {"channels", "24"},
                         {"pose_range", "4000:4100,,7000:8000"},
                         {"serial_timeout_ms", home ? "30" : "0"},
                         {"home_qus", home ? "0,6000,ignore,,9000" : "0"}};
  return tn_fuzz_emu_run("maestro", opts, TN_FUZZ_EMU_N(opts), data, size);
}
