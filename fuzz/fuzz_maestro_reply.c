/* Fuzz target for the Maestro reply decoders. The first byte picks the
 * decoder (position, errors, moving state, USB variables of a Micro or a
 * Mini, USB servo settings), the rest is the reply. Besides not crashing,
 * each decoder must keep its contract: accept only the exact length, and
 * never hand out a value its header says it rejects. */
#include "core/err.h"
#include "hw/maestro_proto.h"

#include <stdint.h>
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 1)
    return 0;
  const uint8_t *rx = data + 1;
  size_t n = size - 1;
  uint16_t v = 0xFFFF;
  int m = -1, rc;
  tn_maestro_servo s;
  switch (data[0] % 6) {
  case 0:
    rc = tn_maestro_decode_position(rx, n, &v);
    if (rc == 0 && (n != 2 || v > TN_MAESTRO_MAX_VALUE))
      abort();
    if (rc != 0 && v != 0xFFFF)
      abort();
    break;
  case 1:
    rc = tn_maestro_decode_errors(rx, n, &v);
    if (rc == 0 && (n != 2 || (v & ~TN_MAESTRO_ERROR_BITS)))
      abort();
    for (int b = 0; rc == 0 && b < 16; b++)
      if ((v >> b & 1) && !tn_maestro_error_name(b))
        abort();
    break;
  case 2:
    rc = tn_maestro_decode_moving(rx, n, &m);
    if (rc == 0 && (n != 1 || (m != 0 && m != 1)))
      abort();
    break;
  case 3:
  case 4: {
    int micro = data[0] % 6 == 3;
    rc = tn_maestro_usb_decode_errors(rx, n, micro, &v);
    if (rc == 0 && n < (micro ? 98u : 8u))
      abort();
    for (int i = 0; i < TN_MAESTRO_MAX_CHANNELS; i++)
      if (tn_maestro_usb_decode_servo(rx, n, micro, i, &s) == 0 &&
          n < (size_t)(micro ? 98 : 0) + 7 * (size_t)(i + 1))
        abort();
    break;
  }
  default:
    for (int i = 0; i < TN_MAESTRO_MAX_CHANNELS; i++)
      if (tn_maestro_usb_decode_servo(rx, n, 0, i, &s) == 0 &&
          n < 7 * (size_t)(i + 1))
        abort();
    break;
  }
  return 0;
}
