/* Hiwonder / LewanSoul LX-16A bus-servo frame codecs (also LX-224, HTD-45H):
 * 55 55 ID LEN CMD PARAMS CHK, LEN = params + 3, CHK = ~(ID+LEN+CMD+params).
 *
 * Pure functions over caller buffers: no I/O, timing, allocation or global
 * state; thread-safe. Deliberately not here: the servo answers only the
 * *_READ commands and has no error byte (poll LED_ERROR_READ), which is
 * drv_lx16a.c's business.
 *
 * Return conventions as in dxl_proto.h: encoders return the frame length,
 * TN_ELIMIT, TN_EINVAL (bad ID), TN_ERANGE (a value outside the command's
 * documented range); decoders return 0, TN_ESHORT, TN_ELONG, TN_EPROTO (bad
 * header, LEN, or a reply to another command), TN_ECRC, TN_EBADID. */
#ifndef TN_HW_LX16A_PROTO_H
#define TN_HW_LX16A_PROTO_H

#include <stddef.h>
#include <stdint.h>

#define TN_LX_BROADCAST_ID 0xFE
#define TN_LX_MAX_ID 253
#define TN_LX_HEADER_LEN 3 /* 55 55 ID; LEN counts itself */
/* No command carries more than 4 parameters: LEN 3..7. */
#define TN_LX_MIN_LEN 3
#define TN_LX_MAX_LEN 7
#define TN_LX_MAX_FRAME (TN_LX_HEADER_LEN + TN_LX_MAX_LEN)
#define TN_LX_POS_MAX 1000 /* 0..1000 = 0..240 deg */
#define TN_LX_TIME_MAX_MS 30000

/* Command numbers; the PDF's typos (position "0~100", ANGLE_OFFSET_READ as
 * "9, length 7") are corrected here to 0..1000 and 19 / length 3. */
enum tn_lx_cmd {
  TN_LX_MOVE_TIME_WRITE = 1,
  TN_LX_MOVE_TIME_READ = 2,
  TN_LX_MOVE_TIME_WAIT_WRITE = 7,
  TN_LX_MOVE_TIME_WAIT_READ = 8,
  TN_LX_MOVE_START = 11,
  TN_LX_MOVE_STOP = 12,
  TN_LX_ID_WRITE = 13,
  TN_LX_ID_READ = 14,
  TN_LX_ANGLE_OFFSET_ADJUST = 17,
  TN_LX_ANGLE_OFFSET_WRITE = 18,
  TN_LX_ANGLE_OFFSET_READ = 19,
  TN_LX_ANGLE_LIMIT_WRITE = 20,
  TN_LX_ANGLE_LIMIT_READ = 21,
  TN_LX_VIN_LIMIT_WRITE = 22,
  TN_LX_VIN_LIMIT_READ = 23,
  TN_LX_TEMP_MAX_LIMIT_WRITE = 24,
  TN_LX_TEMP_MAX_LIMIT_READ = 25,
  TN_LX_TEMP_READ = 26,
  TN_LX_VIN_READ = 27,
  TN_LX_POS_READ = 28,
  TN_LX_OR_MOTOR_MODE_WRITE = 29,
  TN_LX_OR_MOTOR_MODE_READ = 30,
  TN_LX_LOAD_OR_UNLOAD_WRITE = 31,
  TN_LX_LOAD_OR_UNLOAD_READ = 32,
  TN_LX_LED_CTRL_WRITE = 33,
  TN_LX_LED_CTRL_READ = 34,
  TN_LX_LED_ERROR_WRITE = 35,
  TN_LX_LED_ERROR_READ = 36,
};

/* LED_ERROR alarm bits. */
#define TN_LX_ALARM_OVER_TEMPERATURE 0x01
#define TN_LX_ALARM_OVER_VOLTAGE 0x02
#define TN_LX_ALARM_LOCKED_ROTOR 0x04

typedef struct tn_lx_packet {
  uint8_t id;
  uint8_t cmd;
  uint8_t n_params;
  uint8_t params[TN_LX_MAX_LEN - 3];
} tn_lx_packet;

uint8_t tn_lx_checksum(const uint8_t *frame, size_t n_without_chk);

/* Any frame (both directions share the layout); at most 4 params. */
int tn_lx_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t cmd,
                 const uint8_t *params, size_t n_params);
/* pos 0..1000, time 0..30000 ms; starts at once. */
int tn_lx_move_time_write_encode(uint8_t *out, size_t cap, uint8_t id,
                                 uint16_t pos, uint16_t time_ms);
/* As above, held until a MOVE_START. */
int tn_lx_move_time_wait_write_encode(uint8_t *out, size_t cap, uint8_t id,
                                      uint16_t pos, uint16_t time_ms);
int tn_lx_move_start_encode(uint8_t *out, size_t cap, uint8_t id);
int tn_lx_move_stop_encode(uint8_t *out, size_t cap, uint8_t id);
/* on: 1 = load (torque), 0 = unload. */
int tn_lx_load_write_encode(uint8_t *out, size_t cap, uint8_t id, int on);
/* mode 0 servo, 1 motor; speed -1000..1000. */
int tn_lx_motor_mode_write_encode(uint8_t *out, size_t cap, uint8_t id,
                                  uint8_t mode, int16_t speed);
/* A parameterless read request (POS_READ, VIN_READ, ID_READ, ...). */
int tn_lx_read_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t cmd);

/* Decode exactly one frame. */
int tn_lx_packet_decode(const uint8_t *buf, size_t len, tn_lx_packet *p);
/* Decode the reply to command cmd from servo id (TN_LX_BROADCAST_ID accepts
 * any ID, for ID_READ), with exactly n_params data bytes (n_params < 0: any).
 */
int tn_lx_reply_decode(const uint8_t *buf, size_t len, uint8_t id, uint8_t cmd,
                       int n_params, tn_lx_packet *p);
/* Little-endian two's complement helpers for reply data. */
static inline int16_t tn_lx_get_s16(const uint8_t *p) {
  uint16_t u = (uint16_t)(p[0] | (p[1] << 8));
  return u <= INT16_MAX ? (int16_t)u : (int16_t)(-(int)(UINT16_MAX - u) - 1);
}
static inline uint16_t tn_lx_get_u16(const uint8_t *p) {
  return (uint16_t)(p[0] | (p[1] << 8));
}

/* Streaming frame finder as tn_dxl2_frame_find: LEN outside 3..7 is not a
 * frame. */
int tn_lx_frame_find(const uint8_t *buf, size_t len, size_t *off,
                     size_t *frame_len);

#endif
