/* SSC-32 ASCII encoders and decoders (ssc32_proto.h). Numbers are written
 * as plain decimal with no padding, as in the user guide's examples. */
#include "hw/ssc32_proto.h"

#include "core/err.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Append printf output at *k; TN_ELIMIT when it does not fit. */
#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
static int put(char *out, size_t cap, size_t *k, const char *fmt, ...) {
  if (*k >= cap)
    return TN_ELIMIT;
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(out + *k, cap - *k, fmt, ap);
  va_end(ap);
  /* snprintf needs room for its NUL; a line that fills cap exactly is
   * still fine, so compare against the space without it. */
  if (n < 0 || (size_t)n > cap - *k)
    return TN_ELIMIT;
  *k += (size_t)n;
  return 0;
}

static int finish(char *out, size_t cap, size_t k) {
  if (k >= cap)
    return TN_ELIMIT;
  out[k++] = '\r';
  if (k < cap)
    out[k] = '\0';
  return (int)k;
}

int tn_ssc32_group(const tn_ssc32_move *m, int n, int time_ms, int spaced,
                   char *out, size_t cap) {
  if (n < 1 || time_ms < 0 || time_ms > TN_SSC32_MAX_TIME_MS)
    return TN_EINVAL;
  size_t k = 0;
  const char *sp = spaced ? " " : "";
  for (int i = 0; i < n; i++) {
    if (m[i].ch < 0 || m[i].ch >= TN_SSC32_CHANNELS ||
        (m[i].pw_us != 0 &&
         (m[i].pw_us < TN_SSC32_PW_MIN || m[i].pw_us > TN_SSC32_PW_MAX)) ||
        m[i].speed < 0 || m[i].speed > TN_SSC32_MAX_SPEED)
      return TN_EINVAL;
    if (put(out, cap, &k, "%s#%d%sP%d", i ? sp : "", m[i].ch, sp, m[i].pw_us))
      return TN_ELIMIT;
    if (m[i].speed && put(out, cap, &k, "%sS%d", sp, m[i].speed))
      return TN_ELIMIT;
  }
  if (time_ms && put(out, cap, &k, "%sT%d", sp, time_ms))
    return TN_ELIMIT;
  return finish(out, cap, k);
}

int tn_ssc32_outputs(const int *ch, const int *high, int n, char *out,
                     size_t cap) {
  if (n < 1)
    return TN_EINVAL;
  size_t k = 0;
  for (int i = 0; i < n; i++) {
    if (ch[i] < 0 || ch[i] >= TN_SSC32_CHANNELS)
      return TN_EINVAL;
    if (put(out, cap, &k, "#%d%c", ch[i], high[i] ? 'H' : 'L'))
      return TN_ELIMIT;
  }
  return finish(out, cap, k);
}

int tn_ssc32_stop(int ch, char *out, size_t cap) {
  if (ch < 0 || ch >= TN_SSC32_CHANNELS)
    return TN_EINVAL;
  size_t k = 0;
  if (put(out, cap, &k, "STOP%d", ch))
    return TN_ELIMIT;
  return finish(out, cap, k);
}

int tn_ssc32_query_moving(char *out, size_t cap) {
  size_t k = 0;
  if (put(out, cap, &k, "Q"))
    return TN_ELIMIT;
  return finish(out, cap, k);
}

int tn_ssc32_query_pulse(const int *ch, int n, char *out, size_t cap) {
  if (n < 1)
    return TN_EINVAL;
  size_t k = 0;
  for (int i = 0; i < n; i++) {
    if (ch[i] < 0 || ch[i] >= TN_SSC32_CHANNELS)
      return TN_EINVAL;
    if (put(out, cap, &k, "%sQP%d", i ? " " : "", ch[i]))
      return TN_ELIMIT;
  }
  return finish(out, cap, k);
}

int tn_ssc32_version(char *out, size_t cap) {
  size_t k = 0;
  if (put(out, cap, &k, "VER"))
    return TN_ELIMIT;
  return finish(out, cap, k);
}

int tn_ssc32_decode_moving(const unsigned char *rx, size_t n, int *moving) {
  if (n < 1)
    return TN_ESHORT;
  if (n > 1)
    return TN_ELONG;
  if (rx[0] == '.')
    *moving = 0;
  else if (rx[0] == '+')
    *moving = 1;
  else
    return TN_EPROTO;
  return 0;
}

int tn_ssc32_decode_pulses(const unsigned char *rx, size_t n, int n_ch,
                           int *pw_us) {
  if (n_ch < 1)
    return TN_EINVAL;
  if (n < (size_t)n_ch)
    return TN_ESHORT;
  if (n > (size_t)n_ch)
    return TN_ELONG;
  for (int i = 0; i < n_ch; i++)
    if (rx[i] >= 1 && rx[i] < TN_SSC32_PW_MIN / 10)
      return TN_EPROTO;
  for (int i = 0; i < n_ch; i++)
    pw_us[i] = rx[i] * 10;
  return 0;
}

int tn_ssc32_decode_version(const unsigned char *rx, size_t n, char *out,
                            size_t cap) {
  while (n && (rx[n - 1] == '\r' || rx[n - 1] == '\n' || rx[n - 1] == ' '))
    n--;
  if (n == 0)
    return TN_ESHORT;
  if (n > TN_SSC32_VERSION_MAX)
    return TN_ELONG;
  if (cap <= n)
    return TN_ELIMIT;
  for (size_t i = 0; i < n; i++)
    if (rx[i] < 0x20 || rx[i] > 0x7E)
      return TN_EPROTO;
  memcpy(out, rx, n);
  out[n] = '\0';
  return 0;
}
