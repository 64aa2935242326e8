/* Feetech SCS/STS frame encoders and decoders (see feetech_proto.h). The
 * frame skeleton is Dynamixel Protocol 1.0's, but the register contents
 * differ (byte order per family, sign-magnitude), so this file stands alone
 * rather than borrowing dxl_proto.c: a Feetech quirk fixed here cannot break
 * a Dynamixel bus. No I/O, no clock, no allocation. */
#include "hw/feetech_proto.h"

#include "core/err.h"

#include <string.h>

void tn_ft_put_u16(tn_ft_family fam, uint8_t *p, uint16_t v) {
  uint8_t lo = (uint8_t)(v & 0xFF), hi = (uint8_t)(v >> 8);
  p[0] = fam == TN_FT_SCS ? hi : lo;
  p[1] = fam == TN_FT_SCS ? lo : hi;
}

uint16_t tn_ft_get_u16(tn_ft_family fam, const uint8_t *p) {
  return fam == TN_FT_SCS ? (uint16_t)((p[0] << 8) | p[1])
                          : (uint16_t)(p[0] | (p[1] << 8));
}

int tn_ft_sm_encode(int32_t v, int sign_bit, uint16_t *out) {
  if (sign_bit < 1 || sign_bit > 15)
    return TN_EINVAL;
  if (v == INT32_MIN)
    return TN_ERANGE;
  int32_t mag = v < 0 ? -v : v;
  if (mag >= (INT32_C(1) << sign_bit))
    return TN_ERANGE;
  *out = (uint16_t)(mag | (v < 0 ? (1 << sign_bit) : 0));
  return 0;
}

int32_t tn_ft_sm_decode(uint16_t raw, int sign_bit) {
  int32_t mag = raw & ((1 << sign_bit) - 1);
  return (raw >> sign_bit) & 1 ? -mag : mag;
}

uint8_t tn_ft_checksum(const uint8_t *packet, size_t n_without_chk) {
  unsigned sum = 0;
  for (size_t i = 2; i < n_without_chk; i++)
    sum += packet[i];
  return (uint8_t)(~sum & 0xFF);
}

int tn_ft_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                 const uint8_t *params, size_t n_params) {
  if (!out || (n_params && !params) ||
      (id > TN_FT_MAX_ID && id != TN_FT_BROADCAST_ID))
    return TN_EINVAL;
  if (n_params > TN_FT_MAX_PARAMS)
    return TN_ERANGE;
  size_t total = TN_FT_HEADER_LEN + 1 + n_params + 1;
  if (cap < total)
    return TN_ELIMIT;
  out[0] = 0xFF;
  out[1] = 0xFF;
  out[2] = id;
  out[3] = (uint8_t)(n_params + 2);
  out[4] = inst;
  if (n_params)
    memcpy(out + 5, params, n_params);
  out[total - 1] = tn_ft_checksum(out, total - 1);
  return (int)total;
}

int tn_ft_ping_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_ft_encode(out, cap, id, TN_FT_INST_PING, NULL, 0);
}

int tn_ft_read_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                      uint8_t len) {
  uint8_t p[2] = {addr, len};
  return tn_ft_encode(out, cap, id, TN_FT_INST_READ, p, 2);
}

int tn_ft_write_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                       const uint8_t *data, size_t n) {
  uint8_t p[TN_FT_MAX_PARAMS];
  if (n > sizeof p - 1)
    return TN_ERANGE;
  if (n && !data)
    return TN_EINVAL;
  p[0] = addr;
  if (n)
    memcpy(p + 1, data, n);
  return tn_ft_encode(out, cap, id, TN_FT_INST_WRITE, p, n + 1);
}

int tn_ft_action_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_ft_encode(out, cap, id, TN_FT_INST_ACTION, NULL, 0);
}

int tn_ft_reset_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_ft_encode(out, cap, id, TN_FT_INST_RESET, NULL, 0);
}

int tn_ft_torque_encode(uint8_t *out, size_t cap, uint8_t id, int on) {
  uint8_t v = on ? 1 : 0;
  return tn_ft_write_encode(out, cap, id, TN_FT_STS_TORQUE_ENABLE, &v, 1);
}

/* Position, time, speed as the servo stores them from address 42. */
static int pos_block(tn_ft_family fam, uint8_t *p, int32_t pos,
                     uint16_t time_ms, int32_t speed) {
  uint16_t rp, rs;
  if (tn_ft_sm_encode(pos, 15, &rp) || tn_ft_sm_encode(speed, 15, &rs))
    return TN_ERANGE;
  tn_ft_put_u16(fam, p, rp);
  tn_ft_put_u16(fam, p + 2, time_ms);
  tn_ft_put_u16(fam, p + 4, rs);
  return 0;
}

int tn_ft_write_pos_encode(uint8_t *out, size_t cap, tn_ft_family fam,
                           uint8_t id, int32_t pos, uint16_t time_ms,
                           int32_t speed) {
  uint8_t p[6];
  int rc = pos_block(fam, p, pos, time_ms, speed);
  if (rc)
    return rc;
  return tn_ft_write_encode(out, cap, id, TN_FT_STS_GOAL_POSITION, p, 6);
}

int tn_ft_write_pos_ex_encode(uint8_t *out, size_t cap, tn_ft_family fam,
                              uint8_t id, uint8_t acc, int32_t pos,
                              uint16_t time_ms, int32_t speed) {
  uint8_t p[7];
  p[0] = acc;
  int rc = pos_block(fam, p + 1, pos, time_ms, speed);
  if (rc)
    return rc;
  return tn_ft_write_encode(out, cap, id, TN_FT_STS_ACCELERATION, p, 7);
}

int tn_ft_sync_write_encode(uint8_t *out, size_t cap, uint8_t addr, uint8_t len,
                            const uint8_t *ids, const uint8_t *data,
                            size_t n_ids) {
  uint8_t p[TN_FT_MAX_PARAMS];
  if (!ids || n_ids == 0 || (len && !data))
    return TN_EINVAL;
  if ((size_t)(len + 1) * n_ids + 2 > sizeof p)
    return TN_ERANGE;
  size_t k = 0;
  p[k++] = addr;
  p[k++] = len;
  for (size_t i = 0; i < n_ids; i++) {
    if (ids[i] > TN_FT_MAX_ID)
      return TN_EINVAL;
    p[k++] = ids[i];
    if (len)
      memcpy(p + k, data + i * len, len);
    k += len;
  }
  return tn_ft_encode(out, cap, TN_FT_BROADCAST_ID, TN_FT_INST_SYNC_WRITE, p,
                      k);
}

int tn_ft_sync_write_pos_encode(uint8_t *out, size_t cap, tn_ft_family fam,
                                const tn_ft_pos *items, size_t n) {
  /* 36 servos of 6 bytes fill the 253-byte parameter limit. */
  uint8_t ids[36], data[36 * 6];
  if (!items || n == 0)
    return TN_EINVAL;
  if (n > 36)
    return TN_ERANGE;
  for (size_t i = 0; i < n; i++) {
    ids[i] = items[i].id;
    int rc = pos_block(fam, data + 6 * i, items[i].pos, items[i].time_ms,
                       items[i].speed);
    if (rc)
      return rc;
  }
  return tn_ft_sync_write_encode(out, cap, TN_FT_STS_GOAL_POSITION, 6, ids,
                                 data, n);
}

int tn_ft_sync_read_encode(uint8_t *out, size_t cap, uint8_t addr, uint8_t len,
                           const uint8_t *ids, size_t n_ids) {
  uint8_t p[TN_FT_MAX_PARAMS];
  if (!ids || n_ids == 0)
    return TN_EINVAL;
  if (n_ids + 2 > sizeof p)
    return TN_ERANGE;
  p[0] = addr;
  p[1] = len;
  for (size_t i = 0; i < n_ids; i++) {
    if (ids[i] > TN_FT_MAX_ID)
      return TN_EINVAL;
    p[2 + i] = ids[i];
  }
  return tn_ft_encode(out, cap, TN_FT_BROADCAST_ID, TN_FT_INST_SYNC_READ, p,
                      n_ids + 2);
}

int tn_ft_packet_decode(const uint8_t *buf, size_t len, tn_ft_packet *p) {
  if (!buf || !p)
    return TN_EINVAL;
  if (len < TN_FT_MIN_REPLY_LEN)
    return TN_ESHORT;
  if (buf[0] != 0xFF || buf[1] != 0xFF || buf[2] == 0xFF)
    return TN_EPROTO;
  size_t plen = buf[3];
  if (plen < 2)
    return TN_EPROTO;
  size_t total = TN_FT_HEADER_LEN + plen;
  if (len < total)
    return TN_ESHORT;
  if (len > total)
    return TN_ELONG;
  if (tn_ft_checksum(buf, total - 1) != buf[total - 1])
    return TN_ECRC;
  p->id = buf[2];
  p->inst = buf[4];
  p->status = 0;
  p->n_params = (uint8_t)(plen - 2);
  memcpy(p->params, buf + 5, p->n_params);
  return 0;
}

int tn_ft_reply_decode(const uint8_t *buf, size_t len, uint8_t id, int n_params,
                       tn_ft_packet *p) {
  int rc = tn_ft_packet_decode(buf, len, p);
  if (rc)
    return rc;
  p->status = p->inst;
  p->inst = 0;
  if (p->id != id)
    return TN_EBADID;
  if (n_params >= 0 && p->n_params < n_params)
    return TN_ESHORT;
  if (n_params >= 0 && p->n_params > n_params)
    return TN_ELONG;
  return p->status ? TN_EDEVICE : 0;
}

int32_t tn_ft_position_get(tn_ft_family fam, const uint8_t *p) {
  return tn_ft_sm_decode(tn_ft_get_u16(fam, p), 15);
}

int tn_ft_frame_find(const uint8_t *buf, size_t len, size_t *off,
                     size_t *frame_len) {
  size_t i = 0;
  *off = 0;
  *frame_len = 0;
  if (!buf)
    return 0;
  while (i < len) {
    if (buf[i] != 0xFF) {
      i++;
      continue;
    }
    if (i + 1 == len)
      break;
    if (buf[i + 1] != 0xFF) {
      i += 2;
      continue;
    }
    if (i + 2 == len)
      break;
    /* FF FF FF: the first FF cannot start a frame (ID 0xFF is invalid). */
    if (buf[i + 2] == 0xFF || (i + 3 < len && buf[i + 3] < 2)) {
      i++;
      continue;
    }
    *off = i;
    if (i + 3 == len)
      return 0;
    size_t total = TN_FT_HEADER_LEN + buf[i + 3];
    if (len - i < total)
      return 0;
    *frame_len = total;
    return 1;
  }
  *off = i;
  return 0;
}
