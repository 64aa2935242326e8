/* Feetech SCS / STS / SMS bus-servo packet codecs (the FT-SCS protocol):
 * FF FF ID LEN INST PARAMS CHK frames, the STS and SCS memory-table
 * addresses, and the per-family byte order of 16-bit registers (STS/SMS
 * little-endian, SCS/SCSCL big-endian) with sign-magnitude signed values.
 *
 * Pure functions over caller buffers: no I/O, no timing, no allocation, no
 * global state; thread-safe. Deliberately not here: which frames a servo
 * answers (Response Level) and turnaround timing; drv_feetech.c knows that.
 *
 * Return conventions as in dxl_proto.h: encoders return the frame length,
 * TN_ELIMIT (cap too small), TN_EINVAL (bad ID or argument), TN_ERANGE (a
 * field does not fit); decoders return 0, TN_ESHORT, TN_ELONG, TN_EPROTO,
 * TN_ECRC, TN_EBADID or TN_EDEVICE (status bits set; the reply is still
 * decoded), and never read outside buf[0..len). */
#ifndef TN_HW_FEETECH_PROTO_H
#define TN_HW_FEETECH_PROTO_H

#include <stddef.h>
#include <stdint.h>

#define TN_FT_BROADCAST_ID 0xFE
#define TN_FT_MAX_ID 253
#define TN_FT_HEADER_LEN 4 /* FF FF ID LEN */
#define TN_FT_MIN_REPLY_LEN 6
#define TN_FT_MAX_PARAMS 253 /* LEN is one byte and counts INST and CHK */

/* Which byte order the servo's 16-bit registers use. */
typedef enum tn_ft_family {
  TN_FT_STS, /* STS / SMS / HLS, magnetic encoder: little-endian */
  TN_FT_SCS, /* SCS / SCSCL, potentiometer: big-endian */
} tn_ft_family;

enum tn_ft_inst {
  TN_FT_INST_PING = 0x01,
  TN_FT_INST_READ = 0x02,
  TN_FT_INST_WRITE = 0x03,
  TN_FT_INST_REG_WRITE = 0x04,
  TN_FT_INST_ACTION = 0x05,
  TN_FT_INST_FACTORY_RESET = 0x06,
  TN_FT_INST_REBOOT = 0x08,
  TN_FT_INST_BACKUP = 0x09,
  TN_FT_INST_RESET = 0x0A,
  TN_FT_INST_CALIBRATE = 0x0B,
  TN_FT_INST_SYNC_READ = 0x82,
  TN_FT_INST_SYNC_WRITE = 0x83,
};

/* Reply STATUS byte and the Status register (65) share these bits. */
#define TN_FT_ERR_VOLTAGE 0x01
#define TN_FT_ERR_ENCODER 0x02 /* magnetic encoder / angle sensor */
#define TN_FT_ERR_TEMPERATURE 0x04
#define TN_FT_ERR_CURRENT 0x08
#define TN_FT_ERR_OVERLOAD 0x20

/* STS memory table (STS3215 and the other magnetic-encoder parts). */
enum tn_ft_sts_addr {
  TN_FT_STS_FIRMWARE_MAJOR = 0,
  TN_FT_STS_FIRMWARE_MINOR = 1,
  TN_FT_STS_END = 2, /* 0 on little-endian parts */
  TN_FT_STS_MODEL_MAJOR = 3,
  TN_FT_STS_MODEL_MINOR = 4,
  TN_FT_STS_ID = 5,
  TN_FT_STS_BAUD_RATE = 6,
  TN_FT_STS_RETURN_DELAY = 7,
  TN_FT_STS_RESPONSE_LEVEL = 8,
  TN_FT_STS_MIN_ANGLE_LIMIT = 9,  /* 2 */
  TN_FT_STS_MAX_ANGLE_LIMIT = 11, /* 2 */
  TN_FT_STS_MAX_TEMPERATURE = 13,
  TN_FT_STS_MAX_TORQUE = 16, /* 2 */
  TN_FT_STS_OPERATING_MODE = 33,
  TN_FT_STS_TORQUE_ENABLE = 40,
  TN_FT_STS_ACCELERATION = 41,  /* 100 steps/s^2 */
  TN_FT_STS_GOAL_POSITION = 42, /* 2, steps */
  TN_FT_STS_GOAL_TIME = 44,     /* 2, ms */
  TN_FT_STS_GOAL_SPEED = 46,    /* 2, steps/s */
  TN_FT_STS_TORQUE_LIMIT = 48,  /* 2 */
  TN_FT_STS_LOCK = 55,
  TN_FT_STS_PRESENT_POSITION = 56, /* 2, sign bit 15 */
  TN_FT_STS_PRESENT_SPEED = 58,    /* 2, sign bit 15 */
  TN_FT_STS_PRESENT_LOAD = 60,     /* 2, sign bit 10 */
  TN_FT_STS_PRESENT_VOLTAGE = 62,  /* 0.1 V */
  TN_FT_STS_PRESENT_TEMPERATURE = 63,
  TN_FT_STS_STATUS = 65,
  TN_FT_STS_MOVING = 66,
  TN_FT_STS_PRESENT_CURRENT = 69, /* 2, 6.5 mA */
};

/* SCS / SCSCL differences (same addresses otherwise for what tendon uses). */
#define TN_FT_SCS_LOCK 48

/* A decoded frame: for replies `status` is byte 4 and `inst` 0; for
 * instruction frames `inst` is byte 4 and `status` 0 (both directions look
 * alike on the wire, so the caller says which it expects). */
typedef struct tn_ft_packet {
  uint8_t id;
  uint8_t inst;
  uint8_t status;
  uint8_t n_params;
  uint8_t params[TN_FT_MAX_PARAMS];
} tn_ft_packet;

/* One servo's part of a position sync write: goal position (steps, may be
 * negative in multi-turn modes), goal time (ms, normally 0) and goal speed
 * (steps/s, 0 = maximum). */
typedef struct tn_ft_pos {
  uint8_t id;
  int32_t pos;
  uint16_t time_ms;
  int32_t speed;
} tn_ft_pos;

/* 16-bit register value in the family's byte order. */
void tn_ft_put_u16(tn_ft_family fam, uint8_t *p, uint16_t v);
uint16_t tn_ft_get_u16(tn_ft_family fam, const uint8_t *p);
/* Sign-magnitude: bit sign_bit (15 for position and speed, 10 for load)
 * flags a negative value. encode returns TN_ERANGE when |v| does not fit
 * below the sign bit; on success *out holds the register value. */
int tn_ft_sm_encode(int32_t v, int sign_bit, uint16_t *out);
int32_t tn_ft_sm_decode(uint16_t raw, int sign_bit);

/* Inverted low byte of the sum of packet[2..n). */
uint8_t tn_ft_checksum(const uint8_t *packet, size_t n_without_chk);

int tn_ft_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t inst,
                 const uint8_t *params, size_t n_params);
int tn_ft_ping_encode(uint8_t *out, size_t cap, uint8_t id);
int tn_ft_read_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                      uint8_t len);
int tn_ft_write_encode(uint8_t *out, size_t cap, uint8_t id, uint8_t addr,
                       const uint8_t *data, size_t n);
int tn_ft_action_encode(uint8_t *out, size_t cap, uint8_t id);
int tn_ft_reset_encode(uint8_t *out, size_t cap, uint8_t id);
/* Torque Enable (40): 0 off, 1 on. */
int tn_ft_torque_encode(uint8_t *out, size_t cap, uint8_t id, int on);
/* Write at Goal Position: position, time, speed (6 bytes). */
int tn_ft_write_pos_encode(uint8_t *out, size_t cap, tn_ft_family fam,
                           uint8_t id, int32_t pos, uint16_t time_ms,
                           int32_t speed);
/* The SDK's WritePosEx: 7 bytes at 41 (acceleration first). */
int tn_ft_write_pos_ex_encode(uint8_t *out, size_t cap, tn_ft_family fam,
                              uint8_t id, uint8_t acc, int32_t pos,
                              uint16_t time_ms, int32_t speed);
/* Sync Write: data holds n_ids * len bytes. */
int tn_ft_sync_write_encode(uint8_t *out, size_t cap, uint8_t addr, uint8_t len,
                            const uint8_t *ids, const uint8_t *data,
                            size_t n_ids);
/* Sync Write of position, time, speed (addr 42, L = 6) for n servos. */
int tn_ft_sync_write_pos_encode(uint8_t *out, size_t cap, tn_ft_family fam,
                                const tn_ft_pos *items, size_t n);
int tn_ft_sync_read_encode(uint8_t *out, size_t cap, uint8_t addr, uint8_t len,
                           const uint8_t *ids, size_t n_ids);

/* Decode exactly one frame as an instruction (p->inst) or a reply
 * (p->status). */
int tn_ft_packet_decode(const uint8_t *buf, size_t len, tn_ft_packet *p);
int tn_ft_reply_decode(const uint8_t *buf, size_t len, uint8_t id, int n_params,
                       tn_ft_packet *p);
/* Position from a 2-byte Present Position reply (sign-magnitude, bit 15). */
int32_t tn_ft_position_get(tn_ft_family fam, const uint8_t *p);

/* Streaming frame finder, as tn_dxl2_frame_find: 1 with the candidate at
 * *off (checksum unchecked), or 0 with *off leading bytes to drop. */
int tn_ft_frame_find(const uint8_t *buf, size_t len, size_t *off,
                     size_t *frame_len);

#endif
