/* Error codes for all of libtendon: one X-macro table makes the codes, their
 * names and their messages, so the three can never drift apart (libuv's
 * uv/errno.h pattern). Functions return 0 on success, a documented count >= 0,
 * or a negative TN_E... code. The OS errno, where one caused the failure, is
 * kept beside our code by the object that saw it; this table does not try to
 * mirror errno. */
#ifndef TN_CORE_ERR_H
#define TN_CORE_ERR_H

#define TN_ERRNO_MAP(X)                                                        \
  X(INVAL, -1, "invalid argument")                                             \
  X(NOMEM, -2, "out of memory")                                                \
  X(IO, -3, "input/output error")                                              \
  X(PARSE, -4, "malformed input")                                              \
  X(RANGE, -5, "value out of range")                                           \
  X(LIMIT, -6, "input exceeds a configured limit")                             \
  X(NOENT, -7, "no such file or entry")                                        \
  X(EXIST, -8, "already exists")                                               \
  X(NOTSUP, -9, "not supported")                                               \
  X(TIMEOUT, -10, "timed out")                                                 \
  X(BUSY, -11, "device or resource busy")                                      \
  X(ACCESS, -12, "permission denied")                                          \
  X(GONE, -13, "device gone")                                                  \
  X(CRC, -14, "checksum or CRC mismatch")                                      \
  X(PROTO, -15, "protocol error")                                              \
  X(SHORT, -16, "short reply")                                                 \
  X(LONG, -17, "reply too long")                                               \
  X(BADID, -18, "reply from the wrong device")                                 \
  X(DEVICE, -19, "device reported an error")                                   \
  X(OVERFLOW, -20, "arithmetic overflow")                                      \
  X(STATE, -21, "operation not valid in this state")                           \
  X(INTR, -22, "interrupted")                                                  \
  X(AGAIN, -23, "try again")                                                   \
  X(CLOSED, -24, "connection closed")                                          \
  X(NOCONV, -25, "did not converge")                                           \
  X(SAFETY, -26, "stopped by the safety policy")                               \
  X(BUDGET, -27, "bus cannot carry the requested rate")

enum tn_err {
  TN_OK = 0,
#define TN_ERR_ENUM(name, code, msg) TN_E##name = (code),
  TN_ERRNO_MAP(TN_ERR_ENUM)
#undef TN_ERR_ENUM
};

/* Human-readable message for a code; never NULL ("unknown error" for codes
 * not in the table). The returned string is static. Thread-safe. */
const char *tn_strerror(int err);

/* The code's name without the TN_E prefix ("NOMEM", "OK"); never NULL. */
const char *tn_err_name(int err);

/* Map an errno value to the closest TN_E code (ENOENT -> TN_ENOENT, ...). */
int tn_err_from_errno(int errnum);

#endif
