/* Pololu Maestro encoders and decoders (maestro_proto.h). Byte layouts from
 * the Maestro user's guide sections 5.c-5.e and the Pololu USB SDK, as
 * summarised in shared/protocols/maestro.md. Nothing here does I/O. */
#include "hw/maestro_proto.h"

#include "core/err.h"

#include <math.h>
#include <string.h>

uint8_t tn_maestro_crc7(const uint8_t *p, size_t n) {
  uint8_t crc = 0;
  for (size_t i = 0; i < n; i++) {
    crc ^= p[i];
    for (int b = 0; b < 8; b++)
      crc = (uint8_t)((crc & 1) ? (crc ^ 0x91) >> 1 : crc >> 1);
  }
  return crc & 0x7F;
}

int tn_maestro_frame(const tn_maestro_framing *f, uint8_t cmd,
                     const uint8_t *data, size_t n, uint8_t *out, size_t cap) {
  if (!(cmd & 0x80))
    return TN_EINVAL;
  for (size_t i = 0; i < n; i++)
    if (data[i] & 0x80)
      return TN_EINVAL;
  int pololu = f->protocol == TN_MAESTRO_POLOLU;
  if (pololu && (f->device < 0 || f->device > 127))
    return TN_EINVAL;
  size_t len = (pololu ? 3 : 1) + n + (f->crc ? 1 : 0);
  if (len > cap)
    return TN_ELIMIT;
  size_t k = 0;
  if (pololu) {
    out[k++] = 0xAA;
    out[k++] = (uint8_t)f->device;
    out[k++] = cmd & 0x7F;
  } else {
    out[k++] = cmd;
  }
  if (n)
    memcpy(out + k, data, n);
  k += n;
  if (f->crc) {
    out[k] = tn_maestro_crc7(out, k);
    k++;
  }
  return (int)k;
}

static int ch_value(const tn_maestro_framing *f, uint8_t cmd, int ch, int v,
                    int vmax, uint8_t *out, size_t cap) {
  if (ch < 0 || ch >= TN_MAESTRO_MAX_CHANNELS || v < 0 || v > vmax)
    return TN_EINVAL;
  uint8_t d[3] = {(uint8_t)ch, (uint8_t)(v & 0x7F), (uint8_t)((v >> 7) & 0x7F)};
  return tn_maestro_frame(f, cmd, d, 3, out, cap);
}

int tn_maestro_set_target(const tn_maestro_framing *f, int ch, int target_qus,
                          uint8_t *out, size_t cap) {
  return ch_value(f, TN_MAESTRO_SET_TARGET, ch, target_qus,
                  TN_MAESTRO_MAX_VALUE, out, cap);
}

int tn_maestro_set_speed(const tn_maestro_framing *f, int ch, int speed,
                         uint8_t *out, size_t cap) {
  return ch_value(f, TN_MAESTRO_SET_SPEED, ch, speed, TN_MAESTRO_MAX_VALUE,
                  out, cap);
}

int tn_maestro_set_accel(const tn_maestro_framing *f, int ch, int accel,
                         uint8_t *out, size_t cap) {
  return ch_value(f, TN_MAESTRO_SET_ACCEL, ch, accel, TN_MAESTRO_MAX_ACCEL,
                  out, cap);
}

int tn_maestro_set_multiple(const tn_maestro_framing *f, int first_ch,
                            const uint16_t *target_qus, int count,
                            uint8_t *out, size_t cap) {
  if (count < 1 || first_ch < 0 ||
      first_ch + count > TN_MAESTRO_MAX_CHANNELS)
    return TN_EINVAL;
  uint8_t d[2 + 2 * TN_MAESTRO_MAX_CHANNELS];
  d[0] = (uint8_t)count;
  d[1] = (uint8_t)first_ch;
  for (int i = 0; i < count; i++) {
    if (target_qus[i] > TN_MAESTRO_MAX_VALUE)
      return TN_EINVAL;
    d[2 + 2 * i] = (uint8_t)(target_qus[i] & 0x7F);
    d[3 + 2 * i] = (uint8_t)((target_qus[i] >> 7) & 0x7F);
  }
  return tn_maestro_frame(f, TN_MAESTRO_SET_MULTIPLE, d, 2 + 2 * (size_t)count,
                          out, cap);
}

int tn_maestro_get_position(const tn_maestro_framing *f, int ch, uint8_t *out,
                            size_t cap) {
  if (ch < 0 || ch >= TN_MAESTRO_MAX_CHANNELS)
    return TN_EINVAL;
  uint8_t d = (uint8_t)ch;
  return tn_maestro_frame(f, TN_MAESTRO_GET_POSITION, &d, 1, out, cap);
}

int tn_maestro_get_errors(const tn_maestro_framing *f, uint8_t *out,
                          size_t cap) {
  return tn_maestro_frame(f, TN_MAESTRO_GET_ERRORS, NULL, 0, out, cap);
}

int tn_maestro_get_moving(const tn_maestro_framing *f, uint8_t *out,
                          size_t cap) {
  return tn_maestro_frame(f, TN_MAESTRO_GET_MOVING, NULL, 0, out, cap);
}

int tn_maestro_go_home(const tn_maestro_framing *f, uint8_t *out, size_t cap) {
  return tn_maestro_frame(f, TN_MAESTRO_GO_HOME, NULL, 0, out, cap);
}

int tn_maestro_minissc(int servo, int target8, uint8_t *out, size_t cap) {
  if (servo < 0 || servo > 254 || target8 < 0 || target8 > 254)
    return TN_EINVAL;
  if (cap < 3)
    return TN_ELIMIT;
  out[0] = 0xFF;
  out[1] = (uint8_t)servo;
  out[2] = (uint8_t)target8;
  return 3;
}

int tn_maestro_minissc_target8(int target_qus, double neutral_us,
                               double range_us) {
  double v = 127.0 + (target_qus / 4.0 - neutral_us) * 127.0 / range_us;
  v = nearbyint(v);
  if (!(v >= 0))
    return 0;
  return v > 254 ? 254 : (int)v;
}

/* ---- decoders ----------------------------------------------------------- */

static int exact(size_t n, size_t want) {
  return n < want ? TN_ESHORT : n > want ? TN_ELONG : 0;
}

int tn_maestro_decode_position(const uint8_t *rx, size_t n, uint16_t *out) {
  int rc = exact(n, 2);
  if (rc)
    return rc;
  uint16_t v = (uint16_t)(rx[0] | rx[1] << 8);
  if (v > TN_MAESTRO_MAX_VALUE)
    return TN_EPROTO;
  *out = v;
  return 0;
}

int tn_maestro_decode_errors(const uint8_t *rx, size_t n, uint16_t *out) {
  int rc = exact(n, 2);
  if (rc)
    return rc;
  uint16_t v = (uint16_t)(rx[0] | rx[1] << 8);
  if (v & ~TN_MAESTRO_ERROR_BITS)
    return TN_EPROTO;
  *out = v;
  return 0;
}

int tn_maestro_decode_moving(const uint8_t *rx, size_t n, int *out) {
  int rc = exact(n, 1);
  if (rc)
    return rc;
  if (rx[0] > 1)
    return TN_EPROTO;
  *out = rx[0];
  return 0;
}

const char *tn_maestro_error_name(int bit) {
  static const char *const names[] = {
      "serial signal error",     "serial overrun error",
      "serial RX buffer full",   "serial CRC error",
      "serial protocol error",   "serial timeout error",
      "script stack error",      "script call stack error",
      "script program counter error",
  };
  if (bit < 0 || bit >= (int)(sizeof names / sizeof names[0]))
    return NULL;
  return names[bit];
}

/* ---- USB ---------------------------------------------------------------- */

int tn_maestro_usb_servo_count(uint16_t pid) {
  switch (pid) {
  case TN_MAESTRO_PID_MICRO6:
    return 6;
  case TN_MAESTRO_PID_MINI12:
    return 12;
  case TN_MAESTRO_PID_MINI18:
    return 18;
  case TN_MAESTRO_PID_MINI24:
    return 24;
  default:
    return 0;
  }
}

const char *tn_maestro_usb_model(uint16_t pid) {
  switch (pid) {
  case TN_MAESTRO_PID_MICRO6:
    return "Micro Maestro 6";
  case TN_MAESTRO_PID_MINI12:
    return "Mini Maestro 12";
  case TN_MAESTRO_PID_MINI18:
    return "Mini Maestro 18";
  case TN_MAESTRO_PID_MINI24:
    return "Mini Maestro 24";
  default:
    return "Maestro";
  }
}

static void setup(tn_link_setup *s, uint8_t type, uint8_t req, uint16_t value,
                  uint16_t index, uint16_t length) {
  s->request_type = type;
  s->request = req;
  s->value = value;
  s->index = index;
  s->length = length;
}

int tn_maestro_usb_set_target(int ch, int target_qus, tn_link_setup *out) {
  if (ch < 0 || ch >= TN_MAESTRO_MAX_CHANNELS || target_qus < 0 ||
      target_qus > 65535)
    return TN_EINVAL;
  setup(out, 0x40, TN_MAESTRO_REQ_SET_TARGET, (uint16_t)target_qus,
        (uint16_t)ch, 0);
  return 0;
}

int tn_maestro_usb_set_speed(int ch, int speed, tn_link_setup *out) {
  if (ch < 0 || ch >= TN_MAESTRO_MAX_CHANNELS || speed < 0 || speed > 65535)
    return TN_EINVAL;
  setup(out, 0x40, TN_MAESTRO_REQ_SET_SERVO_VARIABLE, (uint16_t)speed,
        (uint16_t)ch, 0);
  return 0;
}

int tn_maestro_usb_set_accel(int ch, int accel, tn_link_setup *out) {
  if (ch < 0 || ch >= TN_MAESTRO_MAX_CHANNELS || accel < 0 ||
      accel > TN_MAESTRO_MAX_ACCEL)
    return TN_EINVAL;
  setup(out, 0x40, TN_MAESTRO_REQ_SET_SERVO_VARIABLE, (uint16_t)accel,
        (uint16_t)(ch | 0x80), 0);
  return 0;
}

void tn_maestro_usb_clear_errors(tn_link_setup *out) {
  setup(out, 0x40, TN_MAESTRO_REQ_CLEAR_ERRORS, 0, 0, 0);
}

void tn_maestro_usb_get_variables(int micro, tn_link_setup *out) {
  setup(out, 0xC0, TN_MAESTRO_REQ_GET_VARIABLES, 0, 0,
        micro ? TN_MAESTRO_MICRO_HEADER + 6 * TN_MAESTRO_SERVO_RECORD
              : TN_MAESTRO_MINI_HEADER);
}

int tn_maestro_usb_get_servo_settings(int n_servos, tn_link_setup *out) {
  if (n_servos < 1 || n_servos > TN_MAESTRO_MAX_CHANNELS)
    return TN_EINVAL;
  setup(out, 0xC0, TN_MAESTRO_REQ_GET_SERVO_SETTINGS, 0, 0,
        (uint16_t)(n_servos * TN_MAESTRO_SERVO_RECORD));
  return 0;
}

int tn_maestro_usb_set_parameter(int param, int nbytes, int value,
                                 tn_link_setup *out) {
  if (param < 0 || param > 255 || nbytes < 1 || nbytes > 2 || value < 0 ||
      value > (nbytes == 1 ? 255 : 65535))
    return TN_EINVAL;
  setup(out, 0x40, TN_MAESTRO_REQ_SET_PARAMETER, (uint16_t)value,
        (uint16_t)((nbytes << 8) + param), 0);
  return 0;
}

void tn_maestro_usb_reinitialize(tn_link_setup *out) {
  setup(out, 0x40, TN_MAESTRO_REQ_REINITIALIZE, 0, 0, 0);
}

void tn_maestro_usb_setup_bytes(const tn_link_setup *s, uint8_t out[8]) {
  out[0] = s->request_type;
  out[1] = s->request;
  out[2] = (uint8_t)(s->value & 0xFF);
  out[3] = (uint8_t)(s->value >> 8);
  out[4] = (uint8_t)(s->index & 0xFF);
  out[5] = (uint8_t)(s->index >> 8);
  out[6] = (uint8_t)(s->length & 0xFF);
  out[7] = (uint8_t)(s->length >> 8);
}

int tn_maestro_usb_decode_servo(const uint8_t *rx, size_t n, int micro, int i,
                                tn_maestro_servo *out) {
  if (i < 0 || i >= TN_MAESTRO_MAX_CHANNELS)
    return TN_EINVAL;
  size_t off = (micro ? TN_MAESTRO_MICRO_HEADER : 0) +
               (size_t)i * TN_MAESTRO_SERVO_RECORD;
  if (n < off + TN_MAESTRO_SERVO_RECORD)
    return TN_ESHORT;
  const uint8_t *p = rx + off;
  out->position_qus = (uint16_t)(p[0] | p[1] << 8);
  out->target_qus = (uint16_t)(p[2] | p[3] << 8);
  out->speed = (uint16_t)(p[4] | p[5] << 8);
  out->accel = p[6];
  return 0;
}

int tn_maestro_usb_decode_errors(const uint8_t *rx, size_t n, int micro,
                                 uint16_t *out) {
  if (n < (size_t)(micro ? TN_MAESTRO_MICRO_HEADER : TN_MAESTRO_MINI_HEADER))
    return TN_ESHORT;
  *out = (uint16_t)(rx[2] | rx[3] << 8);
  return 0;
}
