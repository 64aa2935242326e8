/* Lynxmotion SSC-32 / SSC-32U ASCII protocol: encoders for command groups
 * (moves with per-servo speed and a group time, pulses off, outputs, STOP,
 * queries) and decoders for the query replies. Pure functions on caller
 * buffers; no I/O. Facts from ../shared/protocols/ssc32.md.
 *
 * The protocol has no checksum and its replies carry no channel or device
 * ID, so decoders can reject only wrong lengths and bytes no SSC-32 sends. */
#ifndef TN_HW_SSC32_PROTO_H
#define TN_HW_SSC32_PROTO_H

#include <stddef.h>

#define TN_SSC32_CHANNELS 32
#define TN_SSC32_PW_MIN 500  /* us; 0 means pulses off */
#define TN_SSC32_PW_MAX 2500 /* us */
#define TN_SSC32_MAX_TIME_MS 65535
#define TN_SSC32_MAX_SPEED 65535 /* us per second */
/* "#31 P2500 S65535 " is 17 characters; 32 of them, the time and CR. */
#define TN_SSC32_MAX_LINE (32 * 17 + 8)
#define TN_SSC32_VERSION_MAX 63

typedef struct tn_ssc32_move {
  int ch;     /* 0..31 */
  int pw_us;  /* 0 (pulses off) or 500..2500 */
  int speed;  /* us per second, 0 = no S field */
} tn_ssc32_move;

/* One command group "#5P1600#10P750T2500\r" (spaced: "#5 P1600 #10 P750
 * T2500\r", the guide's layout); time_ms 0 leaves out T. Returns the length
 * (no NUL is counted; out is NUL-terminated when there is room for one),
 * TN_EINVAL for a value out of range or n < 1, TN_ELIMIT when cap is too
 * small. */
int tn_ssc32_group(const tn_ssc32_move *m, int n, int time_ms, int spaced,
                   char *out, size_t cap);
/* "#3H#4L\r": high[i] != 0 drives ch[i] high. */
int tn_ssc32_outputs(const int *ch, const int *high, int n, char *out,
                     size_t cap);
/* "STOP0\r" */
int tn_ssc32_stop(int ch, char *out, size_t cap);
/* "Q\r" */
int tn_ssc32_query_moving(char *out, size_t cap);
/* "QP5\r", several: "QP5 QP6\r". */
int tn_ssc32_query_pulse(const int *ch, int n, char *out, size_t cap);
/* "VER\r" */
int tn_ssc32_version(char *out, size_t cap);

/* Q reply: exactly one byte, '.' (done, *moving = 0) or '+' (*moving = 1).
 * TN_ESHORT, TN_ELONG, TN_EPROTO otherwise. */
int tn_ssc32_decode_moving(const unsigned char *rx, size_t n, int *moving);
/* QP reply: exactly n_ch bytes, each pulse width / 10 us. A byte of 1..49
 * (a pulse under 500 us, which the board never generates) is TN_EPROTO. */
int tn_ssc32_decode_pulses(const unsigned char *rx, size_t n, int n_ch,
                           int *pw_us);
/* VER reply: printable ASCII, trailing CR/LF/spaces dropped, 1..63
 * characters, into out (cap >= 64). TN_ESHORT when empty, TN_ELONG when
 * longer, TN_EPROTO for a non-printable byte. */
int tn_ssc32_decode_version(const unsigned char *rx, size_t n, char *out,
                            size_t cap);

#endif
