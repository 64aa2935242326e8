/* Pololu Maestro wire protocol: encoders for the serial commands (Compact,
 * Pololu and Mini SSC framing, optional CRC-7), the native-USB vendor
 * requests as setup packets, and decoders for every reply. Pure functions on
 * caller buffers: no I/O, no allocation, thread-safe. drv_maestro.c does
 * the talking. Facts from ../shared/protocols/maestro.md.
 *
 * Maestro replies carry no header, ID or CRC, so the decoders can only
 * reject replies that are short, long or hold values no Maestro sends. */
#ifndef TN_HW_MAESTRO_PROTO_H
#define TN_HW_MAESTRO_PROTO_H

#include "hw/link.h"

#include <stddef.h>
#include <stdint.h>

typedef enum tn_maestro_protocol {
  TN_MAESTRO_COMPACT,
  TN_MAESTRO_POLOLU,
  TN_MAESTRO_MINISSC,
} tn_maestro_protocol;

/* How commands are framed. For TN_MAESTRO_MINISSC only Set Target exists
 * (0xFF servo target8); every other command is sent in Compact form. */
typedef struct tn_maestro_framing {
  tn_maestro_protocol protocol;
  int device; /* Pololu protocol device number 0..127 (factory 12) */
  int crc;    /* append CRC-7 to Compact/Pololu packets */
} tn_maestro_framing;

/* Command bytes (Compact form; Pololu form is cmd & 0x7F). */
enum {
  TN_MAESTRO_SET_TARGET = 0x84,
  TN_MAESTRO_SET_SPEED = 0x87,
  TN_MAESTRO_SET_ACCEL = 0x89,
  TN_MAESTRO_GET_POSITION = 0x90,
  TN_MAESTRO_GET_MOVING = 0x93,
  TN_MAESTRO_SET_MULTIPLE = 0x9F,
  TN_MAESTRO_GET_ERRORS = 0xA1,
  TN_MAESTRO_GO_HOME = 0xA2,
};

#define TN_MAESTRO_MAX_CHANNELS 24
#define TN_MAESTRO_MAX_VALUE 16383 /* 14-bit field */
#define TN_MAESTRO_MAX_ACCEL 255
/* Largest frame we build: Pololu 9F with 24 channels and CRC. */
#define TN_MAESTRO_MAX_FRAME (4 + 2 + 2 * TN_MAESTRO_MAX_CHANNELS + 1)

/* CRC-7 as the Maestro computes it: polynomial 0x91 LSB first, init 0. */
uint8_t tn_maestro_crc7(const uint8_t *p, size_t n);

/* Frame cmd (Compact form) + data. Returns the frame length, or TN_EINVAL
 * (a data byte with bit 7 set, device out of range), TN_ELIMIT (cap too
 * small). */
int tn_maestro_frame(const tn_maestro_framing *f, uint8_t cmd,
                     const uint8_t *data, size_t n, uint8_t *out, size_t cap);

/* Each returns the frame length or TN_EINVAL / TN_ELIMIT. Values are device
 * units: target and speed 0..16383, accel 0..255, channel 0..23 (Mini SSC:
 * servo + offset 0..254, target8 0..254). */
int tn_maestro_set_target(const tn_maestro_framing *f, int ch, int target_qus,
                          uint8_t *out, size_t cap);
int tn_maestro_set_multiple(const tn_maestro_framing *f, int first_ch,
                            const uint16_t *target_qus, int count,
                            uint8_t *out, size_t cap);
int tn_maestro_set_speed(const tn_maestro_framing *f, int ch, int speed,
                         uint8_t *out, size_t cap);
int tn_maestro_set_accel(const tn_maestro_framing *f, int ch, int accel,
                         uint8_t *out, size_t cap);
int tn_maestro_get_position(const tn_maestro_framing *f, int ch, uint8_t *out,
                            size_t cap);
int tn_maestro_get_errors(const tn_maestro_framing *f, uint8_t *out,
                          size_t cap);
int tn_maestro_get_moving(const tn_maestro_framing *f, uint8_t *out,
                          size_t cap);
int tn_maestro_go_home(const tn_maestro_framing *f, uint8_t *out, size_t cap);
int tn_maestro_minissc(int servo, int target8, uint8_t *out, size_t cap);

/* Mini SSC target byte for a pulse of target_qus quarter-microseconds given
 * the channel's 8-bit neutral and range (microseconds; factory 1500 and
 * 476.25): 127 at neutral, 0 and 254 at neutral -/+ range, clamped. */
int tn_maestro_minissc_target8(int target_qus, double neutral_us,
                               double range_us);

/* Reply decoders: n is what arrived. TN_ESHORT / TN_ELONG for a wrong
 * length, TN_EPROTO for a value no Maestro sends (position above 16383,
 * error bits 9-15, moving state other than 0/1). *out untouched on error. */
int tn_maestro_decode_position(const uint8_t *rx, size_t n, uint16_t *out);
int tn_maestro_decode_errors(const uint8_t *rx, size_t n, uint16_t *out);
int tn_maestro_decode_moving(const uint8_t *rx, size_t n, int *out);

/* Error register bits 0..8. */
#define TN_MAESTRO_ERROR_BITS 0x01FFu
/* "serial signal error", ... "script program counter error"; NULL for bits
 * without a meaning. */
const char *tn_maestro_error_name(int bit);

/* ---- native USB ----------------------------------------------------------- */
#define TN_MAESTRO_USB_VID 0x1FFB
enum {
  TN_MAESTRO_PID_MICRO6 = 0x0089,
  TN_MAESTRO_PID_MINI12 = 0x008A,
  TN_MAESTRO_PID_MINI18 = 0x008B,
  TN_MAESTRO_PID_MINI24 = 0x008C,
};
enum {
  TN_MAESTRO_REQ_GET_PARAMETER = 0x81,
  TN_MAESTRO_REQ_SET_PARAMETER = 0x82,
  TN_MAESTRO_REQ_GET_VARIABLES = 0x83,
  TN_MAESTRO_REQ_SET_SERVO_VARIABLE = 0x84,
  TN_MAESTRO_REQ_SET_TARGET = 0x85,
  TN_MAESTRO_REQ_CLEAR_ERRORS = 0x86,
  TN_MAESTRO_REQ_GET_SERVO_SETTINGS = 0x87,
  TN_MAESTRO_REQ_REINITIALIZE = 0x90,
};
#define TN_MAESTRO_PARAM_SERIAL_TIMEOUT 6 /* 2 bytes, 10 ms units */
#define TN_MAESTRO_MICRO_HEADER 98
#define TN_MAESTRO_MINI_HEADER 8
#define TN_MAESTRO_SERVO_RECORD 7

/* Servo count of a Maestro product ID, 0 for an unknown one. */
int tn_maestro_usb_servo_count(uint16_t pid);
/* "Micro Maestro 6", ...; "Maestro" for an unknown product ID. */
const char *tn_maestro_usb_model(uint16_t pid);

/* Setup packets. Return 0, or TN_EINVAL for a value out of range. */
int tn_maestro_usb_set_target(int ch, int target_qus, tn_link_setup *out);
int tn_maestro_usb_set_speed(int ch, int speed, tn_link_setup *out);
int tn_maestro_usb_set_accel(int ch, int accel, tn_link_setup *out);
void tn_maestro_usb_clear_errors(tn_link_setup *out);
/* GET_VARIABLES of the Micro (140 bytes) or the Mini's 8-byte header. */
void tn_maestro_usb_get_variables(int micro, tn_link_setup *out);
/* Mini only: n_servos * 7 bytes. */
int tn_maestro_usb_get_servo_settings(int n_servos, tn_link_setup *out);
int tn_maestro_usb_set_parameter(int param, int nbytes, int value,
                                 tn_link_setup *out);
void tn_maestro_usb_reinitialize(tn_link_setup *out);
/* The 8 setup bytes as they go on the wire (bmRequestType, bRequest, wValue
 * LE, wIndex LE, wLength LE), for logs and vector tests. */
void tn_maestro_usb_setup_bytes(const tn_link_setup *s, uint8_t out[8]);

typedef struct tn_maestro_servo {
  uint16_t position_qus;
  uint16_t target_qus;
  uint16_t speed;
  uint8_t accel;
} tn_maestro_servo;

/* Decode servo record i from a GET_VARIABLES reply (micro: records after the
 * 98-byte header) or a GET_SERVO_SETTINGS reply (records from 0). Returns
 * 0, TN_ESHORT when n does not hold record i. */
int tn_maestro_usb_decode_servo(const uint8_t *rx, size_t n, int micro, int i,
                                tn_maestro_servo *out);
/* The errors field of a GET_VARIABLES reply (offset 2 for both models).
 * TN_ESHORT when n is below the model's header size. */
int tn_maestro_usb_decode_errors(const uint8_t *rx, size_t n, int micro,
                                 uint16_t *out);

#endif
