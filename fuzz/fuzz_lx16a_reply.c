/* Fuzz target for the LX-16A reply decoder: the input is a byte stream from
 * the bus. Each candidate the frame finder proposes is decoded; whatever
 * decodes must re-encode to the same bytes and respect LEN 3..7. */
#include "core/err.h"
#include "hw/lx16a_proto.h"

#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check(const uint8_t *f, size_t n) {
  tn_lx_packet pk;
  uint8_t again[TN_LX_MAX_FRAME + 4];
  if (tn_lx_packet_decode(f, n, &pk) == 0) {
    if (pk.n_params > TN_LX_MAX_LEN - 3)
      abort();
    int k = tn_lx_encode(again, sizeof again, pk.id, pk.cmd, pk.params,
                         pk.n_params);
    if (k > 0 && (k != (int)n || memcmp(again, f, n) != 0))
      abort();
  }
  (void)tn_lx_reply_decode(f, n, TN_LX_BROADCAST_ID, TN_LX_POS_READ, 2, &pk);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  check(data, size);
  size_t pos = 0, off, fl;
  while (pos < size &&
         tn_lx_frame_find(data + pos, size - pos, &off, &fl) == 1) {
    if (off + fl > size - pos || fl > TN_LX_MAX_FRAME)
      abort();
    check(data + pos + off, fl);
    pos += off + 1;
  }
  return 0;
}
