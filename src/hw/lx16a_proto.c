/* LX-16A frame encoders and decoders (see lx16a_proto.h). Range checks on
 * MOVE_TIME_WRITE are enforced here because the servo silently misbehaves on
 * values past 1000 / 30000 rather than reporting anything. No I/O, no clock,
 * no allocation. */
#include "hw/lx16a_proto.h"

#include "core/err.h"

#include <string.h>

uint8_t tn_lx_checksum(const uint8_t *frame, size_t n_without_chk) {
  unsigned sum = 0;
  for (size_t i = 2; i < n_without_chk; i++)
    sum += frame[i];
  return (uint8_t)(~sum & 0xFF);
}

int tn_lx_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t cmd,
                 const uint8_t *params, size_t n_params) {
  if (!out || (n_params && !params) ||
      (id > TN_LX_MAX_ID && id != TN_LX_BROADCAST_ID))
    return TN_EINVAL;
  if (n_params > TN_LX_MAX_LEN - 3)
    return TN_ERANGE;
  size_t total = TN_LX_HEADER_LEN + 3 + n_params;
  if (cap < total)
    return TN_ELIMIT;
  out[0] = 0x55;
  out[1] = 0x55;
  out[2] = id;
  out[3] = (uint8_t)(n_params + 3);
  out[4] = cmd;
  if (n_params)
    memcpy(out + 5, params, n_params);
  out[total - 1] = tn_lx_checksum(out, total - 1);
  return (int)total;
}

static int move(uint8_t *out, size_t cap, uint8_t id, uint8_t cmd, uint16_t pos,
                uint16_t time_ms) {
  if (pos > TN_LX_POS_MAX || time_ms > TN_LX_TIME_MAX_MS)
    return TN_ERANGE;
  uint8_t p[4] = {(uint8_t)(pos & 0xFF), (uint8_t)(pos >> 8),
                  (uint8_t)(time_ms & 0xFF), (uint8_t)(time_ms >> 8)};
  return tn_lx_encode(out, cap, id, cmd, p, 4);
}

int tn_lx_move_time_write_encode(uint8_t *out, size_t cap, uint8_t id,
                                 uint16_t pos, uint16_t time_ms) {
  return move(out, cap, id, TN_LX_MOVE_TIME_WRITE, pos, time_ms);
}

int tn_lx_move_time_wait_write_encode(uint8_t *out, size_t cap, uint8_t id,
                                      uint16_t pos, uint16_t time_ms) {
  return move(out, cap, id, TN_LX_MOVE_TIME_WAIT_WRITE, pos, time_ms);
}

int tn_lx_move_start_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_lx_encode(out, cap, id, TN_LX_MOVE_START, NULL, 0);
}

int tn_lx_move_stop_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_lx_encode(out, cap, id, TN_LX_MOVE_STOP, NULL, 0);
}

int tn_lx_load_write_encode(uint8_t *out, size_t cap, uint8_t id, int on) {
  uint8_t v = on ? 1 : 0;
  return tn_lx_encode(out, cap, id, TN_LX_LOAD_OR_UNLOAD_WRITE, &v, 1);
}

int tn_lx_motor_mode_write_encode(uint8_t *out, size_t cap, uint8_t id,
                                  uint8_t mode, int16_t speed) {
  if (mode > 1 || speed < -1000 || speed > 1000)
    return TN_ERANGE;
  uint16_t u = (uint16_t)speed;
  uint8_t p[4] = {mode, 0, (uint8_t)(u & 0xFF), (uint8_t)(u >> 8)};
  return tn_lx_encode(out, cap, id, TN_LX_OR_MOTOR_MODE_WRITE, p, 4);
}

int tn_lx_read_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t cmd) {
  return tn_lx_encode(out, cap, id, cmd, NULL, 0);
}

int tn_lx_packet_decode(const uint8_t *buf, size_t len, tn_lx_packet *p) {
  if (!buf || !p)
    return TN_EINVAL;
  if (len < TN_LX_HEADER_LEN + TN_LX_MIN_LEN)
    return TN_ESHORT;
  if (buf[0] != 0x55 || buf[1] != 0x55)
    return TN_EPROTO;
  size_t flen = buf[3];
  if (flen < TN_LX_MIN_LEN || flen > TN_LX_MAX_LEN)
    return TN_EPROTO;
  size_t total = TN_LX_HEADER_LEN + flen;
  if (len < total)
    return TN_ESHORT;
  if (len > total)
    return TN_ELONG;
  if (tn_lx_checksum(buf, total - 1) != buf[total - 1])
    return TN_ECRC;
  p->id = buf[2];
  p->cmd = buf[4];
  p->n_params = (uint8_t)(flen - 3);
  memcpy(p->params, buf + 5, p->n_params);
  return 0;
}

int tn_lx_reply_decode(const uint8_t *buf, size_t len, uint8_t id, uint8_t cmd,
                       int n_params, tn_lx_packet *p) {
  int rc = tn_lx_packet_decode(buf, len, p);
  if (rc)
    return rc;
  if (id != TN_LX_BROADCAST_ID && p->id != id)
    return TN_EBADID;
  if (p->cmd != cmd)
    return TN_EPROTO;
  if (n_params >= 0 && p->n_params < n_params)
    return TN_ESHORT;
  if (n_params >= 0 && p->n_params > n_params)
    return TN_ELONG;
  return 0;
}

int tn_lx_frame_find(const uint8_t *buf, size_t len, size_t *off,
                     size_t *frame_len) {
  size_t i = 0;
  *off = 0;
  *frame_len = 0;
  if (!buf)
    return 0;
  while (i < len) {
    if (buf[i] != 0x55) {
      i++;
      continue;
    }
    if (i + 1 == len)
      break;
    if (buf[i + 1] != 0x55) {
      i += 2;
      continue;
    }
    /* 55 55 55 may be a stray 55 before a frame for ID 0x55, or the header
     * of a frame for ID 0x55: the LEN byte decides, below. */
    if (i + 3 >= len) {
      *off = i;
      return 0;
    }
    size_t flen = buf[i + 3];
    if (flen < TN_LX_MIN_LEN || flen > TN_LX_MAX_LEN) {
      i++;
      continue;
    }
    *off = i;
    if (len - i < TN_LX_HEADER_LEN + flen)
      return 0;
    *frame_len = TN_LX_HEADER_LEN + flen;
    return 1;
  }
  *off = i;
  return 0;
}
