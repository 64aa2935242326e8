/* Dynamixel Protocol 2.0 / 1.0 packet encoders and decoders (see
 * dxl_proto.h). Byte-level only: this file never touches a link, a clock or
 * the allocator. Stuffing is done while the body is written, so an encoder
 * needs no scratch buffer and cannot misplace an inserted byte. */
#include "hw/dxl_proto.h"

#include "core/err.h"

#include <string.h>

/* ---- CRC-16 ------------------------------------------------------------- */

/* Bitwise rather than ROBOTIS's 256-entry table: eight shifts per byte are
 * nothing next to the wire time of the byte, and a hand-pasted table is one
 * more place for a typo (the tests check table[1], table[2] and table[255]
 * entries as the CRCs of single bytes). */
uint16_t tn_dxl2_crc16(uint16_t crc, const uint8_t *data, size_t n) {
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)(data[i] << 8);
    for (int b = 0; b < 8; b++)
      crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x8005)
                           : (uint16_t)(crc << 1);
  }
  return crc;
}

/* ---- Protocol 2.0 encoding ---------------------------------------------- */

/* A packet being written: the body (instruction and parameters) goes through
 * put(), which inserts the stuffing FD after every FF FF FD it emits. */
typedef struct writer {
  uint8_t *out;
  size_t cap;
  size_t pos;
  int overflow;
} writer;

static void raw(writer *w, uint8_t b) {
  if (w->pos < w->cap)
    w->out[w->pos] = b;
  else
    w->overflow = 1;
  w->pos++;
}

static void put(writer *w, uint8_t b) {
  raw(w, b);
  /* The body starts at offset 7; only body bytes form the stuffing window. */
  if (w->pos >= TN_DXL2_HEADER_LEN + 3 && !w->overflow && b == 0xFD &&
      w->out[w->pos - 2] == 0xFF && w->out[w->pos - 3] == 0xFF)
    raw(w, 0xFD);
}

static void put16(writer *w, uint16_t v) {
  put(w, (uint8_t)(v & 0xFF));
  put(w, (uint8_t)(v >> 8));
}

static void put_n(writer *w, const uint8_t *p, size_t n) {
  for (size_t i = 0; i < n; i++)
    put(w, p[i]);
}

static int check_id2(uint8_t id) {
  return id <= TN_DXL2_MAX_ID || id == TN_DXL_BROADCAST_ID ? 0 : TN_EINVAL;
}

static void begin2(writer *w, uint8_t *out, size_t cap, uint8_t id,
                   uint8_t inst) {
  w->out = out;
  w->cap = cap;
  w->pos = 0;
  w->overflow = 0;
  raw(w, 0xFF);
  raw(w, 0xFF);
  raw(w, 0xFD);
  raw(w, 0x00);
  raw(w, id);
  raw(w, 0); /* LEN, filled in by finish2 */
  raw(w, 0);
  put(w, inst);
}

static int finish2(writer *w) {
  size_t len = w->pos - TN_DXL2_HEADER_LEN + 2;
  if (len > 0xFFFF)
    return TN_ERANGE;
  if (w->overflow || w->pos + 2 > w->cap)
    return TN_ELIMIT;
  w->out[5] = (uint8_t)(len & 0xFF);
  w->out[6] = (uint8_t)(len >> 8);
  uint16_t crc = tn_dxl2_crc16(0, w->out, w->pos);
  raw(w, (uint8_t)(crc & 0xFF));
  raw(w, (uint8_t)(crc >> 8));
  return (int)w->pos;
}

int tn_dxl2_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                   const uint8_t *params, size_t n_params) {
  if (!out || (n_params && !params) || check_id2(id))
    return TN_EINVAL;
  if (n_params > 0xFFFF)
    return TN_ERANGE;
  writer w;
  begin2(&w, out, cap, id, inst);
  put_n(&w, params, n_params);
  return finish2(&w);
}

int tn_dxl2_ping_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_dxl2_encode(out, cap, id, TN_DXL_INST_PING, NULL, 0);
}

int tn_dxl2_read_encode(uint8_t *out, size_t cap, uint8_t id, uint16_t addr,
                        uint16_t len) {
  uint8_t p[4];
  tn_dxl_put_u16(p, addr);
  tn_dxl_put_u16(p + 2, len);
  return tn_dxl2_encode(out, cap, id, TN_DXL_INST_READ, p, sizeof p);
}

static int write_like(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                      uint16_t addr, const uint8_t *data, size_t n) {
  if (!out || (n && !data) || check_id2(id))
    return TN_EINVAL;
  if (n > 0xFFFF)
    return TN_ERANGE;
  writer w;
  begin2(&w, out, cap, id, inst);
  put16(&w, addr);
  put_n(&w, data, n);
  return finish2(&w);
}

int tn_dxl2_write_encode(uint8_t *out, size_t cap, uint8_t id, uint16_t addr,
                         const uint8_t *data, size_t n) {
  return write_like(out, cap, id, TN_DXL_INST_WRITE, addr, data, n);
}

int tn_dxl2_reg_write_encode(uint8_t *out, size_t cap, uint8_t id,
                             uint16_t addr, const uint8_t *data, size_t n) {
  return write_like(out, cap, id, TN_DXL_INST_REG_WRITE, addr, data, n);
}

int tn_dxl2_action_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_dxl2_encode(out, cap, id, TN_DXL_INST_ACTION, NULL, 0);
}

int tn_dxl2_factory_reset_encode(uint8_t *out, size_t cap, uint8_t id,
                                 uint8_t option) {
  if (option != TN_DXL_RESET_ALL && option != TN_DXL_RESET_KEEP_ID &&
      option != TN_DXL_RESET_KEEP_ID_BAUD)
    return TN_EINVAL;
  return tn_dxl2_encode(out, cap, id, TN_DXL_INST_FACTORY_RESET, &option, 1);
}

int tn_dxl2_reboot_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_dxl2_encode(out, cap, id, TN_DXL_INST_REBOOT, NULL, 0);
}

int tn_dxl2_clear_multiturn_encode(uint8_t *out, size_t cap, uint8_t id) {
  /* Option 0x01 and the fixed key "DXL\"" guard against a stray Clear. */
  static const uint8_t p[5] = {0x01, 0x44, 0x58, 0x4C, 0x22};
  return tn_dxl2_encode(out, cap, id, TN_DXL_INST_CLEAR, p, sizeof p);
}

static int check_ids2(const uint8_t *ids, size_t n) {
  if (!ids || n == 0)
    return TN_EINVAL;
  for (size_t i = 0; i < n; i++)
    if (ids[i] > TN_DXL2_MAX_ID)
      return TN_EINVAL;
  return 0;
}

int tn_dxl2_sync_read_encode(uint8_t *out, size_t cap, uint16_t addr,
                             uint16_t len, const uint8_t *ids, size_t n_ids) {
  if (!out || check_ids2(ids, n_ids))
    return TN_EINVAL;
  if (n_ids > 0xFFFF)
    return TN_ERANGE;
  writer w;
  begin2(&w, out, cap, TN_DXL_BROADCAST_ID, TN_DXL_INST_SYNC_READ);
  put16(&w, addr);
  put16(&w, len);
  put_n(&w, ids, n_ids);
  return finish2(&w);
}

int tn_dxl2_sync_write_encode(uint8_t *out, size_t cap, uint16_t addr,
                              uint16_t len, const uint8_t *ids,
                              const uint8_t *data, size_t n_ids) {
  if (!out || check_ids2(ids, n_ids) || (len && !data))
    return TN_EINVAL;
  if (n_ids > 0xFFFF)
    return TN_ERANGE;
  writer w;
  begin2(&w, out, cap, TN_DXL_BROADCAST_ID, TN_DXL_INST_SYNC_WRITE);
  put16(&w, addr);
  put16(&w, len);
  for (size_t i = 0; i < n_ids && w.pos <= 0x10000; i++) {
    put(&w, ids[i]);
    put_n(&w, data + i * len, len);
  }
  return finish2(&w);
}

static int bulk2(uint8_t *out, size_t cap, uint8_t inst,
                 const tn_dxl_bulk_item *items, size_t n, int with_data) {
  if (!out || !items || n == 0)
    return TN_EINVAL;
  for (size_t i = 0; i < n; i++)
    if (items[i].id > TN_DXL2_MAX_ID ||
        (with_data && items[i].len && !items[i].data))
      return TN_EINVAL;
  writer w;
  begin2(&w, out, cap, TN_DXL_BROADCAST_ID, inst);
  for (size_t i = 0; i < n && w.pos <= 0x10000; i++) {
    put(&w, items[i].id);
    put16(&w, items[i].addr);
    put16(&w, items[i].len);
    if (with_data)
      put_n(&w, items[i].data, items[i].len);
  }
  return finish2(&w);
}

int tn_dxl2_bulk_read_encode(uint8_t *out, size_t cap,
                             const tn_dxl_bulk_item *items, size_t n) {
  return bulk2(out, cap, TN_DXL_INST_BULK_READ, items, n, 0);
}

int tn_dxl2_bulk_write_encode(uint8_t *out, size_t cap,
                              const tn_dxl_bulk_item *items, size_t n) {
  return bulk2(out, cap, TN_DXL_INST_BULK_WRITE, items, n, 1);
}

/* ---- Protocol 2.0 decoding ---------------------------------------------- */

static int is_header2(const uint8_t *b) {
  return b[0] == 0xFF && b[1] == 0xFF && b[2] == 0xFD && b[3] == 0x00;
}

int tn_dxl2_packet_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p) {
  if (!buf || !p)
    return TN_EINVAL;
  /* The smallest packet is header + INST + CRC: 10 bytes. */
  if (len < TN_DXL2_HEADER_LEN + 3)
    return TN_ESHORT;
  if (!is_header2(buf))
    return TN_EPROTO;
  size_t plen = tn_dxl_get_u16(buf + 5);
  if (plen < 3)
    return TN_EPROTO;
  size_t total = TN_DXL2_HEADER_LEN + plen;
  if (len < total)
    return TN_ESHORT;
  if (len > total)
    return TN_ELONG;
  uint16_t crc = tn_dxl2_crc16(0, buf, total - 2);
  if (crc != tn_dxl_get_u16(buf + total - 2))
    return TN_ECRC;
  if (buf[4] == 0xFD || buf[4] == 0xFF)
    return TN_EPROTO;
  p->id = buf[4];
  p->error = 0;
  /* Unstuff the body (INST + params): after the body's own FF FF FD the
   * sender always inserted an FD; anything else is not a valid packet. */
  const uint8_t *body = buf + TN_DXL2_HEADER_LEN;
  size_t nb = plen - 2, n = 0;
  uint8_t w0 = 0, w1 = 0, w2 = 0; /* last three unstuffed bytes */
  size_t seen = 0;                /* how many of w0..w2 are valid */
  for (size_t i = 0; i < nb; i++) {
    uint8_t b = body[i];
    if (seen >= 3 && w0 == 0xFF && w1 == 0xFF && w2 == 0xFD) {
      if (b != 0xFD)
        return TN_EPROTO;
      seen = 0; /* the stuffing FD is dropped and starts no new window */
      continue;
    }
    if (i == 0) {
      p->inst = b;
    } else {
      if (n >= TN_DXL_MAX_PARAMS)
        return TN_ELONG;
      p->params[n++] = b;
    }
    w0 = w1;
    w1 = w2;
    w2 = b;
    seen++;
  }
  if (seen >= 3 && w0 == 0xFF && w1 == 0xFF && w2 == 0xFD)
    return TN_EPROTO; /* body ends in an unstuffed FF FF FD */
  p->n_params = (uint16_t)n;
  return 0;
}

int tn_dxl2_status_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p) {
  int rc = tn_dxl2_packet_decode(buf, len, p);
  if (rc)
    return rc;
  if (p->inst != TN_DXL_INST_STATUS)
    return TN_EPROTO;
  if (p->n_params < 1)
    return TN_ESHORT; /* status without its ERR byte */
  p->error = p->params[0];
  p->n_params--;
  memmove(p->params, p->params + 1, p->n_params);
  return 0;
}

int tn_dxl2_status_check(const tn_dxl_packet *p, uint8_t id, int n_params) {
  if (!p)
    return TN_EINVAL;
  if (p->id != id)
    return TN_EBADID;
  if (n_params >= 0 && p->n_params < n_params)
    return TN_ESHORT;
  if (n_params >= 0 && p->n_params > n_params)
    return TN_ELONG;
  if (p->error & TN_DXL2_ERR_RESULT_MASK)
    return TN_EDEVICE;
  return 0;
}

int tn_dxl2_reply_decode(const uint8_t *buf, size_t len, uint8_t id,
                         int n_params, tn_dxl_packet *p) {
  int rc = tn_dxl2_status_decode(buf, len, p);
  return rc ? rc : tn_dxl2_status_check(p, id, n_params);
}

int tn_dxl2_frame_find(const uint8_t *buf, size_t len, size_t *off,
                       size_t *frame_len) {
  static const uint8_t hdr[4] = {0xFF, 0xFF, 0xFD, 0x00};
  size_t i = 0;
  *off = 0;
  *frame_len = 0;
  if (!buf)
    return 0;
  while (i < len) {
    /* A partial header at the end may still become a frame. */
    size_t k = 0;
    while (k < 4 && i + k < len && buf[i + k] == hdr[k])
      k++;
    if (k < 4) {
      if (i + k == len)
        break;
      i++;
      continue;
    }
    if (len - i < TN_DXL2_HEADER_LEN)
      break;
    size_t plen = tn_dxl_get_u16(buf + i + 5);
    uint8_t id = buf[i + 4];
    if (plen < 3 || plen > TN_DXL2_MAX_LEN || id == 0xFD || id == 0xFF) {
      i++;
      continue;
    }
    *off = i;
    if (len - i < TN_DXL2_HEADER_LEN + plen)
      return 0;
    *frame_len = TN_DXL2_HEADER_LEN + plen;
    return 1;
  }
  *off = i;
  return 0;
}

const char *tn_dxl2_result_name(uint8_t result) {
  switch (result & TN_DXL2_ERR_RESULT_MASK) {
  case TN_DXL2_RESULT_OK:
    return "ok";
  case TN_DXL2_RESULT_FAIL:
    return "result fail";
  case TN_DXL2_RESULT_INSTRUCTION:
    return "instruction error";
  case TN_DXL2_RESULT_CRC:
    return "CRC error";
  case TN_DXL2_RESULT_DATA_RANGE:
    return "data range error";
  case TN_DXL2_RESULT_DATA_LENGTH:
    return "data length error";
  case TN_DXL2_RESULT_DATA_LIMIT:
    return "data limit error";
  case TN_DXL2_RESULT_ACCESS:
    return "access error";
  default:
    return "unknown";
  }
}

/* ---- Protocol 1.0 ------------------------------------------------------- */

uint8_t tn_dxl1_checksum(const uint8_t *packet, size_t n_without_chk) {
  unsigned sum = 0;
  for (size_t i = 2; i < n_without_chk; i++)
    sum += packet[i];
  return (uint8_t)(~sum & 0xFF);
}

int tn_dxl1_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                   const uint8_t *params, size_t n_params) {
  if (!out || (n_params && !params) ||
      (id > TN_DXL1_MAX_ID && id != TN_DXL_BROADCAST_ID))
    return TN_EINVAL;
  if (n_params > 253)
    return TN_ERANGE;
  size_t total = TN_DXL1_HEADER_LEN + 1 + n_params + 1;
  if (cap < total)
    return TN_ELIMIT;
  out[0] = 0xFF;
  out[1] = 0xFF;
  out[2] = id;
  out[3] = (uint8_t)(n_params + 2);
  out[4] = inst;
  if (n_params)
    memcpy(out + 5, params, n_params);
  out[total - 1] = tn_dxl1_checksum(out, total - 1);
  return (int)total;
}

int tn_dxl1_ping_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_dxl1_encode(out, cap, id, TN_DXL_INST_PING, NULL, 0);
}

int tn_dxl1_read_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                        uint8_t len) {
  uint8_t p[2] = {addr, len};
  return tn_dxl1_encode(out, cap, id, TN_DXL_INST_READ, p, 2);
}

static int write_like1(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                       uint8_t addr, const uint8_t *data, size_t n) {
  uint8_t p[253];
  if (n > sizeof p - 1)
    return TN_ERANGE;
  if (n && !data)
    return TN_EINVAL;
  p[0] = addr;
  if (n)
    memcpy(p + 1, data, n);
  return tn_dxl1_encode(out, cap, id, inst, p, n + 1);
}

int tn_dxl1_write_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                         const uint8_t *data, size_t n) {
  return write_like1(out, cap, id, TN_DXL_INST_WRITE, addr, data, n);
}

int tn_dxl1_reg_write_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                             const uint8_t *data, size_t n) {
  return write_like1(out, cap, id, TN_DXL_INST_REG_WRITE, addr, data, n);
}

int tn_dxl1_action_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_dxl1_encode(out, cap, id, TN_DXL_INST_ACTION, NULL, 0);
}

int tn_dxl1_factory_reset_encode(uint8_t *out, size_t cap, uint8_t id) {
  return tn_dxl1_encode(out, cap, id, TN_DXL_INST_FACTORY_RESET, NULL, 0);
}

int tn_dxl1_sync_write_encode(uint8_t *out, size_t cap, uint8_t addr,
                              uint8_t len, const uint8_t *ids,
                              const uint8_t *data, size_t n_ids) {
  uint8_t p[253];
  if (!ids || n_ids == 0 || (len && !data))
    return TN_EINVAL;
  /* LEN = (L + 1) * N + 4 must fit one byte. */
  if ((size_t)(len + 1) * n_ids + 2 > sizeof p)
    return TN_ERANGE;
  size_t k = 0;
  p[k++] = addr;
  p[k++] = len;
  for (size_t i = 0; i < n_ids; i++) {
    if (ids[i] > TN_DXL1_MAX_ID)
      return TN_EINVAL;
    p[k++] = ids[i];
    if (len)
      memcpy(p + k, data + i * len, len);
    k += len;
  }
  return tn_dxl1_encode(out, cap, TN_DXL_BROADCAST_ID, TN_DXL_INST_SYNC_WRITE,
                        p, k);
}

int tn_dxl1_bulk_read_encode(uint8_t *out, size_t cap,
                             const tn_dxl_bulk_item *items, size_t n) {
  uint8_t p[253];
  if (!items || n == 0)
    return TN_EINVAL;
  if (3 * n + 1 > sizeof p)
    return TN_ERANGE;
  size_t k = 0;
  p[k++] = 0x00;
  for (size_t i = 0; i < n; i++) {
    if (items[i].id > TN_DXL1_MAX_ID)
      return TN_EINVAL;
    if (items[i].addr > 0xFF || items[i].len > 0xFF)
      return TN_ERANGE;
    p[k++] = (uint8_t)items[i].len;
    p[k++] = items[i].id;
    p[k++] = (uint8_t)items[i].addr;
  }
  return tn_dxl1_encode(out, cap, TN_DXL_BROADCAST_ID, TN_DXL_INST_BULK_READ, p,
                        k);
}

int tn_dxl1_packet_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p) {
  if (!buf || !p)
    return TN_EINVAL;
  if (len < TN_DXL1_MIN_STATUS_LEN)
    return TN_ESHORT;
  if (buf[0] != 0xFF || buf[1] != 0xFF || buf[2] == 0xFF)
    return TN_EPROTO;
  size_t plen = buf[3];
  if (plen < 2)
    return TN_EPROTO;
  size_t total = TN_DXL1_HEADER_LEN + plen;
  if (len < total)
    return TN_ESHORT;
  if (len > total)
    return TN_ELONG;
  if (tn_dxl1_checksum(buf, total - 1) != buf[total - 1])
    return TN_ECRC;
  p->id = buf[2];
  p->inst = buf[4];
  p->error = 0;
  p->n_params = (uint16_t)(plen - 2);
  memcpy(p->params, buf + 5, p->n_params);
  return 0;
}

int tn_dxl1_status_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p) {
  int rc = tn_dxl1_packet_decode(buf, len, p);
  if (rc)
    return rc;
  if (p->inst & 0x80)
    return TN_EPROTO;
  p->error = p->inst;
  p->inst = 0;
  return 0;
}

int tn_dxl1_status_check(const tn_dxl_packet *p, uint8_t id, int n_params) {
  if (!p)
    return TN_EINVAL;
  if (p->id != id)
    return TN_EBADID;
  if (n_params >= 0 && p->n_params < n_params)
    return TN_ESHORT;
  if (n_params >= 0 && p->n_params > n_params)
    return TN_ELONG;
  return p->error ? TN_EDEVICE : 0;
}

int tn_dxl1_reply_decode(const uint8_t *buf, size_t len, uint8_t id,
                         int n_params, tn_dxl_packet *p) {
  int rc = tn_dxl1_status_decode(buf, len, p);
  return rc ? rc : tn_dxl1_status_check(p, id, n_params);
}

int tn_dxl1_frame_find(const uint8_t *buf, size_t len, size_t *off,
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
    /* FF FF FF: the first FF is noise or idle line; the frame may start at
     * the next one. */
    if (buf[i + 2] == 0xFF || (i + 3 < len && buf[i + 3] < 2)) {
      i++;
      continue;
    }
    *off = i;
    if (i + 3 == len)
      return 0;
    size_t total = TN_DXL1_HEADER_LEN + buf[i + 3];
    if (len - i < total)
      return 0;
    *frame_len = total;
    return 1;
  }
  *off = i;
  return 0;
}
