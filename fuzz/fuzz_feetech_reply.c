/* Fuzz target for the Feetech SCS/STS reply decoder: the input is a byte
 * stream from the bus. Each candidate the frame finder proposes is decoded;
 * whatever decodes must re-encode to the same bytes, and position decoding
 * must stay inside the sign-magnitude range for both byte orders. */
#include "core/err.h"
#include "hw/feetech_proto.h"

#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check(const uint8_t *f, size_t n) {
  tn_ft_packet pk;
  uint8_t again[300];
  if (tn_ft_packet_decode(f, n, &pk) == 0) {
    int k = tn_ft_encode(again, sizeof again, pk.id, pk.inst, pk.params,
                         pk.n_params);
    if (k > 0 && (k != (int)n || memcmp(again, f, n) != 0))
      abort();
  }
  int rc = tn_ft_reply_decode(f, n, f[n > 2 ? 2 : 0], -1, &pk);
  if ((rc == 0 || rc == TN_EDEVICE) && pk.n_params >= 2) {
    int32_t a = tn_ft_position_get(TN_FT_STS, pk.params);
    int32_t b = tn_ft_position_get(TN_FT_SCS, pk.params);
    if (a < -32767 || a > 32767 || b < -32767 || b > 32767)
      abort();
  }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size == 0)
    return 0;
  check(data, size);
  size_t pos = 0, off, fl;
  while (pos < size &&
         tn_ft_frame_find(data + pos, size - pos, &off, &fl) == 1) {
    if (off + fl > size - pos || fl < TN_FT_MIN_REPLY_LEN - 1)
      abort();
    check(data + pos + off, fl);
    pos += off + 1;
  }
  return 0;
}
