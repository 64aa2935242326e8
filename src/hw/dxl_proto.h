/* ROBOTIS Dynamixel packet codecs: Protocol 2.0 (X series; header FF FF FD 00,
 * byte stuffing, CRC-16) and Protocol 1.0 (AX/RX/MX; FF FF, inverted-sum
 * checksum), plus the control-table addresses the driver uses.
 *
 * Pure functions over caller buffers: no I/O, no timing, no allocation, no
 * global state, so every function is thread-safe and usable from the
 * streaming thread. Deliberately not here: retries, turnaround timing and
 * which packets a servo answers (drv_dynamixel.c knows that).
 *
 * Conventions for every function below:
 *  - encoders write a complete packet into out[0..cap) and return its length
 *    (> 0), TN_ELIMIT when cap is too small (out then holds garbage),
 *    TN_EINVAL for an ID the protocol cannot address, TN_ERANGE for a field
 *    that does not fit its wire width;
 *  - decoders read exactly buf[0..len) and never beyond it, and return 0 or
 *    TN_ESHORT (fewer bytes than the packet needs), TN_ELONG (bytes left over,
 *    or more parameters than expected / than fit), TN_EPROTO (bad header,
 *    instruction or stuffing), TN_ECRC (checksum or CRC mismatch), TN_EBADID
 *    (another servo answered), TN_EDEVICE (the servo reported an error; the
 *    decoded packet is still filled in so the caller can see which).
 *    On any other error the output packet is unspecified. */
#ifndef TN_HW_DXL_PROTO_H
#define TN_HW_DXL_PROTO_H

#include <stddef.h>
#include <stdint.h>

#define TN_DXL_BROADCAST_ID 0xFE
#define TN_DXL2_MAX_ID 252 /* 0xFD and 0xFF are not IDs in Protocol 2.0 */
#define TN_DXL1_MAX_ID 253

/* Instructions (both protocols use the same numbers where both have one). */
enum tn_dxl_inst {
  TN_DXL_INST_PING = 0x01,
  TN_DXL_INST_READ = 0x02,
  TN_DXL_INST_WRITE = 0x03,
  TN_DXL_INST_REG_WRITE = 0x04,
  TN_DXL_INST_ACTION = 0x05,
  TN_DXL_INST_FACTORY_RESET = 0x06,
  TN_DXL_INST_REBOOT = 0x08,
  TN_DXL_INST_CLEAR = 0x10,
  TN_DXL_INST_STATUS = 0x55,
  TN_DXL_INST_SYNC_READ = 0x82,
  TN_DXL_INST_SYNC_WRITE = 0x83,
  TN_DXL_INST_BULK_READ = 0x92,
  TN_DXL_INST_BULK_WRITE = 0x93,
};

/* Factory Reset options (Protocol 2.0). */
#define TN_DXL_RESET_ALL 0xFF
#define TN_DXL_RESET_KEEP_ID 0x01
#define TN_DXL_RESET_KEEP_ID_BAUD 0x02

/* Protocol 2.0 status ERR byte: bit 7 is the Alert flag (a hardware error is
 * latched; read Hardware Error Status), bits 6..0 the result of this
 * instruction. Alert alone is not a failure of the instruction. */
#define TN_DXL2_ERR_ALERT 0x80
#define TN_DXL2_ERR_RESULT_MASK 0x7F
enum tn_dxl2_result {
  TN_DXL2_RESULT_OK = 0x00,
  TN_DXL2_RESULT_FAIL = 0x01,
  TN_DXL2_RESULT_INSTRUCTION = 0x02,
  TN_DXL2_RESULT_CRC = 0x03,
  TN_DXL2_RESULT_DATA_RANGE = 0x04,
  TN_DXL2_RESULT_DATA_LENGTH = 0x05,
  TN_DXL2_RESULT_DATA_LIMIT = 0x06,
  TN_DXL2_RESULT_ACCESS = 0x07,
};

/* Protocol 1.0 status error bits (bit 7 is always 0). */
#define TN_DXL1_ERR_VOLTAGE 0x01
#define TN_DXL1_ERR_ANGLE_LIMIT 0x02
#define TN_DXL1_ERR_OVERHEATING 0x04
#define TN_DXL1_ERR_RANGE 0x08
#define TN_DXL1_ERR_CHECKSUM 0x10
#define TN_DXL1_ERR_OVERLOAD 0x20
#define TN_DXL1_ERR_INSTRUCTION 0x40

/* X-series Hardware Error Status (address 70) bits. */
#define TN_DXL_HWERR_INPUT_VOLTAGE 0x01
#define TN_DXL_HWERR_OVERHEATING 0x04
#define TN_DXL_HWERR_MOTOR_ENCODER 0x08
#define TN_DXL_HWERR_ELECTRICAL_SHOCK 0x10
#define TN_DXL_HWERR_OVERLOAD 0x20

/* X-series control table (XM430-W210; the other X models share addresses). */
enum tn_dxl_x_addr {
  TN_DXL_X_MODEL_NUMBER = 0,     /* 2 bytes, R */
  TN_DXL_X_FIRMWARE_VERSION = 6, /* 1, R */
  TN_DXL_X_ID = 7,
  TN_DXL_X_BAUD_RATE = 8,
  TN_DXL_X_RETURN_DELAY_TIME = 9, /* unit 2 us */
  TN_DXL_X_DRIVE_MODE = 10,
  TN_DXL_X_OPERATING_MODE = 11,
  TN_DXL_X_PROTOCOL_TYPE = 13,
  TN_DXL_X_HOMING_OFFSET = 20, /* 4 */
  TN_DXL_X_TEMPERATURE_LIMIT = 31,
  TN_DXL_X_MAX_VOLTAGE_LIMIT = 32,  /* 2 */
  TN_DXL_X_MIN_VOLTAGE_LIMIT = 34,  /* 2 */
  TN_DXL_X_PWM_LIMIT = 36,          /* 2 */
  TN_DXL_X_CURRENT_LIMIT = 38,      /* 2 */
  TN_DXL_X_VELOCITY_LIMIT = 44,     /* 4 */
  TN_DXL_X_MAX_POSITION_LIMIT = 48, /* 4 */
  TN_DXL_X_MIN_POSITION_LIMIT = 52, /* 4 */
  TN_DXL_X_SHUTDOWN = 63,
  TN_DXL_X_TORQUE_ENABLE = 64,
  TN_DXL_X_LED = 65,
  TN_DXL_X_STATUS_RETURN_LEVEL = 68,
  TN_DXL_X_REGISTERED_INSTRUCTION = 69,
  TN_DXL_X_HARDWARE_ERROR_STATUS = 70,
  TN_DXL_X_VELOCITY_I_GAIN = 76,
  TN_DXL_X_VELOCITY_P_GAIN = 78,
  TN_DXL_X_POSITION_D_GAIN = 80,
  TN_DXL_X_POSITION_I_GAIN = 82,
  TN_DXL_X_POSITION_P_GAIN = 84,
  TN_DXL_X_BUS_WATCHDOG = 98, /* unit 20 ms, 0 = off */
  TN_DXL_X_GOAL_PWM = 100,
  TN_DXL_X_GOAL_CURRENT = 102,
  TN_DXL_X_GOAL_VELOCITY = 104,        /* 4 */
  TN_DXL_X_PROFILE_ACCELERATION = 108, /* 4, 214.577 rev/min^2 */
  TN_DXL_X_PROFILE_VELOCITY = 112,     /* 4, 0.229 rev/min */
  TN_DXL_X_GOAL_POSITION = 116,        /* 4, pulses */
  TN_DXL_X_REALTIME_TICK = 120,
  TN_DXL_X_MOVING = 122,
  TN_DXL_X_MOVING_STATUS = 123,
  TN_DXL_X_PRESENT_PWM = 124,
  TN_DXL_X_PRESENT_CURRENT = 126,
  TN_DXL_X_PRESENT_VELOCITY = 128, /* 4, signed */
  TN_DXL_X_PRESENT_POSITION = 132, /* 4, signed */
  TN_DXL_X_VELOCITY_TRAJECTORY = 136,
  TN_DXL_X_POSITION_TRAJECTORY = 140,
  TN_DXL_X_PRESENT_INPUT_VOLTAGE = 144, /* 2, 0.1 V */
  TN_DXL_X_PRESENT_TEMPERATURE = 146,
};

/* AX-12A / RX style control table (Protocol 1.0). */
enum tn_dxl_ax_addr {
  TN_DXL_AX_MODEL_NUMBER = 0, /* 2 */
  TN_DXL_AX_FIRMWARE_VERSION = 2,
  TN_DXL_AX_ID = 3,
  TN_DXL_AX_BAUD_RATE = 4,
  TN_DXL_AX_RETURN_DELAY_TIME = 5, /* unit 2 us */
  TN_DXL_AX_TORQUE_ENABLE = 24,
  TN_DXL_AX_LED = 25,
  TN_DXL_AX_GOAL_POSITION = 30, /* 2, 0..1023 over 300 deg */
  TN_DXL_AX_MOVING_SPEED = 32,  /* 2 */
  TN_DXL_AX_TORQUE_LIMIT = 34,
  TN_DXL_AX_PRESENT_POSITION = 36, /* 2 */
  TN_DXL_AX_PRESENT_SPEED = 38,
  TN_DXL_AX_PRESENT_LOAD = 40,
  TN_DXL_AX_PRESENT_VOLTAGE = 42,
  TN_DXL_AX_PRESENT_TEMPERATURE = 43,
  TN_DXL_AX_MOVING = 46,
};

/* Packet sizes. Protocol 2.0: 7 header bytes (FF FF FD 00 ID LEN_L LEN_H),
 * LEN = instruction + parameters (stuffed) + 2 CRC bytes. Protocol 1.0: 4
 * header bytes (FF FF ID LEN), LEN = parameters + 2. */
#define TN_DXL2_HEADER_LEN 7
#define TN_DXL2_MIN_STATUS_LEN 11
#define TN_DXL1_HEADER_LEN 4
#define TN_DXL1_MIN_STATUS_LEN 6
/* The most parameters a decoded packet holds. Larger packets are legal on the
 * wire but never requested by tendon; decoders answer TN_ELONG. */
#define TN_DXL_MAX_PARAMS 1024
/* The largest LEN field the Protocol 2.0 frame finder accepts: the stuffed
 * form of TN_DXL_MAX_PARAMS parameters (one FD per three bytes at worst). */
#define TN_DXL2_MAX_LEN (3 + TN_DXL_MAX_PARAMS + TN_DXL_MAX_PARAMS / 3 + 1)

/* A decoded packet. For status packets `error` holds the ERR byte and params
 * the data after it; for instruction packets `error` is 0. params are
 * unstuffed (Protocol 2.0). */
typedef struct tn_dxl_packet {
  uint8_t id;
  uint8_t inst;  /* instruction, TN_DXL_INST_STATUS for P2 status packets;
                    0 for P1 status (P1 status has no instruction byte) */
  uint8_t error; /* status only */
  uint16_t n_params;
  uint8_t params[TN_DXL_MAX_PARAMS];
} tn_dxl_packet;

/* One servo's part of a bulk read or bulk write. data (bulk write only)
 * points to len bytes and is borrowed for the call. */
typedef struct tn_dxl_bulk_item {
  uint8_t id;
  uint16_t addr;
  uint16_t len;
  const uint8_t *data;
} tn_dxl_bulk_item;

/* Little-endian helpers for control-table values. */
static inline void tn_dxl_put_u16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)(v & 0xFF);
  p[1] = (uint8_t)(v >> 8);
}
static inline void tn_dxl_put_u32(uint8_t *p, uint32_t v) {
  for (int i = 0; i < 4; i++)
    p[i] = (uint8_t)((v >> (8 * i)) & 0xFF);
}
static inline uint16_t tn_dxl_get_u16(const uint8_t *p) {
  return (uint16_t)(p[0] | (p[1] << 8));
}
static inline uint32_t tn_dxl_get_u32(const uint8_t *p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
         ((uint32_t)p[3] << 24);
}
/* Two's complement 32-bit value (Present Position is signed). */
static inline int32_t tn_dxl_get_s32(const uint8_t *p) {
  uint32_t u = tn_dxl_get_u32(p);
  return u <= INT32_MAX ? (int32_t)u : -(int32_t)(UINT32_MAX - u) - 1;
}

/* ---- Protocol 2.0 ------------------------------------------------------ */

/* CRC-16/BUYPASS (poly 0x8005, MSB first, no final XOR) continuing from crc
 * (start with 0). Covers every packet byte before the CRC, after stuffing. */
uint16_t tn_dxl2_crc16(uint16_t crc, const uint8_t *data, size_t n);

/* Any instruction packet: params are given unstuffed, stuffing and CRC are
 * added here. id may be 0..252 or TN_DXL_BROADCAST_ID. */
int tn_dxl2_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                   const uint8_t *params, size_t n_params);
int tn_dxl2_ping_encode(uint8_t *out, size_t cap, uint8_t id);
int tn_dxl2_read_encode(uint8_t *out, size_t cap, uint8_t id, uint16_t addr,
                        uint16_t len);
int tn_dxl2_write_encode(uint8_t *out, size_t cap, uint8_t id, uint16_t addr,
                         const uint8_t *data, size_t n);
int tn_dxl2_reg_write_encode(uint8_t *out, size_t cap, uint8_t id,
                             uint16_t addr, const uint8_t *data, size_t n);
int tn_dxl2_action_encode(uint8_t *out, size_t cap, uint8_t id);
/* option: TN_DXL_RESET_ALL / _KEEP_ID / _KEEP_ID_BAUD. */
int tn_dxl2_factory_reset_encode(uint8_t *out, size_t cap, uint8_t id,
                                 uint8_t option);
int tn_dxl2_reboot_encode(uint8_t *out, size_t cap, uint8_t id);
/* Clear the multi-turn revolution count (only honoured while stopped). */
int tn_dxl2_clear_multiturn_encode(uint8_t *out, size_t cap, uint8_t id);
/* Sync Read of len bytes at addr from n_ids servos (broadcast packet). */
int tn_dxl2_sync_read_encode(uint8_t *out, size_t cap, uint16_t addr,
                             uint16_t len, const uint8_t *ids, size_t n_ids);
/* Sync Write: data holds n_ids * len bytes, servo i's at data + i * len. */
int tn_dxl2_sync_write_encode(uint8_t *out, size_t cap, uint16_t addr,
                              uint16_t len, const uint8_t *ids,
                              const uint8_t *data, size_t n_ids);
int tn_dxl2_bulk_read_encode(uint8_t *out, size_t cap,
                             const tn_dxl_bulk_item *items, size_t n);
int tn_dxl2_bulk_write_encode(uint8_t *out, size_t cap,
                              const tn_dxl_bulk_item *items, size_t n);

/* Decode exactly one packet of either direction (checks header, LEN against
 * len, CRC, and unstuffs). */
int tn_dxl2_packet_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p);
/* Decode one status packet: as packet_decode, plus INST must be 0x55 and an
 * ERR byte present; p->error gets it and p->params the data after it. Does
 * not judge the ERR byte (see tn_dxl2_status_check). */
int tn_dxl2_status_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p);
/* Judge a decoded status against what was asked: TN_EBADID when p->id is not
 * id, TN_ESHORT / TN_ELONG when n_params >= 0 and the data count differs,
 * TN_EDEVICE when the result code (ERR bits 6..0) is not OK. The Alert bit
 * alone is not an error here. */
int tn_dxl2_status_check(const tn_dxl_packet *p, uint8_t id, int n_params);
/* status_decode then status_check. */
int tn_dxl2_reply_decode(const uint8_t *buf, size_t len, uint8_t id,
                         int n_params, tn_dxl_packet *p);

/* Streaming frame finder. Looks for the first complete frame candidate in
 * buf[0..len): returns 1 with *off its start and *frame_len its size (header
 * and plausible LEN seen, all LEN bytes present; the CRC is NOT checked, so
 * decode it next, and on failure resume the search at *off + 1). Returns 0
 * when no complete candidate is there yet; *off is then the count of leading
 * bytes that can never begin a frame (drop them and read more). */
int tn_dxl2_frame_find(const uint8_t *buf, size_t len, size_t *off,
                       size_t *frame_len);

/* Static names: "data limit", "access", ... ("unknown" for others). */
const char *tn_dxl2_result_name(uint8_t result);

/* ---- Protocol 1.0 ------------------------------------------------------ */

/* Inverted low byte of the sum of buf[2..n) (ID, LEN, INST/ERR, params). */
uint8_t tn_dxl1_checksum(const uint8_t *packet, size_t n_without_chk);

/* Any instruction packet; id 0..253 or broadcast, at most 253 params. */
int tn_dxl1_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                   const uint8_t *params, size_t n_params);
int tn_dxl1_ping_encode(uint8_t *out, size_t cap, uint8_t id);
int tn_dxl1_read_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                        uint8_t len);
int tn_dxl1_write_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                         const uint8_t *data, size_t n);
int tn_dxl1_reg_write_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                             const uint8_t *data, size_t n);
int tn_dxl1_action_encode(uint8_t *out, size_t cap, uint8_t id);
int tn_dxl1_factory_reset_encode(uint8_t *out, size_t cap, uint8_t id);
/* Sync Write: data holds n_ids * len bytes. */
int tn_dxl1_sync_write_encode(uint8_t *out, size_t cap, uint8_t addr,
                              uint8_t len, const uint8_t *ids,
                              const uint8_t *data, size_t n_ids);
/* Bulk Read (MX only): items' addr and len must fit a byte. */
int tn_dxl1_bulk_read_encode(uint8_t *out, size_t cap,
                             const tn_dxl_bulk_item *items, size_t n);

/* Decode exactly one packet; p->inst is byte 4 (the instruction, or the ERR
 * byte of a status packet: the two directions look alike in 1.0). */
int tn_dxl1_packet_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p);
/* Decode one status packet: p->error is byte 4, p->inst 0. Rejects bit 7 set
 * in the ERR byte (TN_EPROTO: no servo sets it, so it is not a status). */
int tn_dxl1_status_decode(const uint8_t *buf, size_t len, tn_dxl_packet *p);
/* TN_EBADID, TN_ESHORT / TN_ELONG (n_params >= 0), TN_EDEVICE for any error
 * bit. */
int tn_dxl1_status_check(const tn_dxl_packet *p, uint8_t id, int n_params);
int tn_dxl1_reply_decode(const uint8_t *buf, size_t len, uint8_t id,
                         int n_params, tn_dxl_packet *p);
/* As tn_dxl2_frame_find, for FF FF ID LEN frames. */
int tn_dxl1_frame_find(const uint8_t *buf, size_t len, size_t *off,
                       size_t *frame_len);

#endif
