/* Fuzz target for the bus drivers' frame reassembly (hw/bus_rx.h): the
 * first byte picks the protocol (Dynamixel 2.0 / 1.0, Feetech, LX-16A), the
 * second how the rest arrives in chunks, and the rest is the byte stream.
 * Every frame handed out must be one the protocol's finder accepts whole at
 * offset 0 and whose checksum holds; the buffer must never overrun. */
#include "core/err.h"
#include "hw/bus_rx.h"
#include "hw/dxl_proto.h"
#include "hw/feetech_proto.h"
#include "hw/lx16a_proto.h"

#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int valid2(const uint8_t *f, size_t n) {
  return tn_dxl2_crc16(0, f, n - 2) == tn_dxl_get_u16(f + n - 2) ? 0 : TN_ECRC;
}
static int valid1(const uint8_t *f, size_t n) {
  return tn_dxl1_checksum(f, n - 1) == f[n - 1] ? 0 : TN_ECRC;
}
static int valid_ft(const uint8_t *f, size_t n) {
  return tn_ft_checksum(f, n - 1) == f[n - 1] ? 0 : TN_ECRC;
}
static int valid_lx(const uint8_t *f, size_t n) {
  return tn_lx_checksum(f, n - 1) == f[n - 1] ? 0 : TN_ECRC;
}

static tn_bus_rx rx;
static uint8_t frame[TN_BUS_RX_CAP];

static void check(int r, size_t cap) {
  if (r == 0 || r == TN_ELONG || r == TN_ESHORT || r == TN_ECRC)
    return;
  if (r < 0 || (size_t)r > cap)
    abort();
  size_t off, fl;
  if (rx.find(frame, (size_t)r, &off, &fl) != 1 || off != 0 ||
      fl != (size_t)r || rx.valid(frame, fl) != 0)
    abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  if (size < 2)
    return 0;
  static const tn_bus_find_fn finds[4] = {tn_dxl2_frame_find,
                                          tn_dxl1_frame_find, tn_ft_frame_find,
                                          tn_lx_frame_find};
  static const tn_bus_valid_fn valids[4] = {valid2, valid1, valid_ft, valid_lx};
  tn_bus_rx_init(&rx, finds[data[0] & 3], valids[data[0] & 3]);
  /* A small cap now and then exercises TN_ELONG. */
  size_t cap = (data[0] & 4) ? 12 : sizeof frame;
  size_t chunk = (size_t)(data[1] % 97) + 1;
  size_t pos = 2;
  while (pos < size) {
    size_t k = size - pos < chunk ? size - pos : chunk;
    tn_bus_rx_feed(&rx, data + pos, k);
    pos += k;
    int r;
    while ((r = tn_bus_rx_next(&rx, frame, cap)) != 0) {
      check(r, cap);
      if (r < 0)
        break;
    }
    if (rx.n > TN_BUS_RX_CAP)
      abort();
    /* Now and then the line pauses, or goes quiet. */
    if ((pos / chunk) % 2 == 0)
      check(tn_bus_rx_pause(&rx, frame, cap), cap);
    if ((pos / chunk) % 3 == 0)
      check(tn_bus_rx_gap(&rx, frame, cap), cap);
  }
  check(tn_bus_rx_gap(&rx, frame, cap), cap);
  if (rx.n != 0)
    tn_bus_rx_reset(&rx);
  return 0;
}
