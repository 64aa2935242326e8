/* Fuzz target for the Dynamixel reply decoders (Protocol 2.0 and 1.0): the
 * input is a byte stream as a servo bus would deliver it. Every frame the
 * finder proposes is decoded; a frame that decodes must re-encode to the same
 * bytes (so unstuffing and stuffing agree), and the finder must always make
 * progress. Not a test of the encoders' argument checks. */
#include "core/err.h"
#include "hw/dxl_proto.h"

#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static tn_dxl_packet pk;
static uint8_t again[TN_DXL2_MAX_LEN + 16];

static void check2(const uint8_t *f, size_t n) {
  int rc = tn_dxl2_packet_decode(f, n, &pk);
  if (rc == 0) {
    int k = tn_dxl2_encode(again, sizeof again, pk.id, pk.inst, pk.params,
                           pk.n_params);
    if (k != (int)n || memcmp(again, f, n) != 0)
      abort();
  }
  rc = tn_dxl2_status_decode(f, n, &pk);
  if (rc == 0) {
    if (pk.n_params > TN_DXL_MAX_PARAMS)
      abort();
    (void)tn_dxl2_status_check(&pk, f[4], -1);
  }
}

static void check1(const uint8_t *f, size_t n) {
  int rc = tn_dxl1_packet_decode(f, n, &pk);
  if (rc == 0) {
    int k = tn_dxl1_encode(again, sizeof again, pk.id, pk.inst, pk.params,
                           pk.n_params);
    /* IDs above 253 other than broadcast decode but are not encodable. */
    if (k > 0 && (k != (int)n || memcmp(again, f, n) != 0))
      abort();
  }
  (void)tn_dxl1_reply_decode(f, n, 1, -1, &pk);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  check2(data, size);
  check1(data, size);
  size_t pos = 0, off, fl;
  while (pos < size) {
    if (tn_dxl2_frame_find(data + pos, size - pos, &off, &fl) == 1) {
      if (fl < TN_DXL2_MIN_STATUS_LEN - 1 || off + fl > size - pos)
        abort();
      check2(data + pos + off, fl);
      pos += off + 1;
    } else {
      if (off > size - pos)
        abort();
      break;
    }
  }
  pos = 0;
  while (pos < size) {
    if (tn_dxl1_frame_find(data + pos, size - pos, &off, &fl) == 1) {
      if (off + fl > size - pos)
        abort();
      check1(data + pos + off, fl);
      pos += off + 1;
    } else {
      break;
    }
  }
  return 0;
}
