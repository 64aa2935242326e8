/* Fuzz target for the SSC-32 reply decoders: the first byte picks the
 * decoder (Q, QP for 1..32 channels, VER), the rest is the reply. Accepted
 * replies must satisfy what the header promises (exact length, pulses 0 or
 * 500..2550 us, a printable NUL-terminated version). */
#include "core/err.h"
#include "hw/ssc32_proto.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  const unsigned char *rx = data + 1;
  size_t n = size - 1;
  int rc;
  switch (data[0] % 3) {
  case 0: {
    int mv = -1;
    rc = tn_ssc32_decode_moving(rx, n, &mv);
    if (rc == 0 && (n != 1 || (mv != 0 && mv != 1)))
      abort();
    break;
  }
  case 1: {
    int n_ch = 1 + (data[0] / 3) % 32;
    int pw[32];
    rc = tn_ssc32_decode_pulses(rx, n, n_ch, pw);
    if (rc == 0 && n != (size_t)n_ch)
      abort();
    for (int i = 0; rc == 0 && i < n_ch; i++)
      if (pw[i] != 0 && (pw[i] < 500 || pw[i] > 2550))
        abort();
    break;
  }
  default: {
    char v[TN_SSC32_VERSION_MAX + 1];
    rc = tn_ssc32_decode_version(rx, n, v, sizeof v);
    if (rc == 0) {
      size_t len = strlen(v);
      if (len == 0 || len > TN_SSC32_VERSION_MAX)
        abort();
      for (size_t i = 0; i < len; i++)
        if (v[i] < 0x20 || v[i] > 0x7E)
          abort();
    }
    break;
  }
  }
  return 0;
}
