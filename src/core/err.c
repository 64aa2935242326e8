/* The error table's functions. Deliberately no per-thread "last error": the
 * code is the return value, details go into a tn_diag or the object. */
#include "core/err.h"

#include <errno.h>

const char *tn_strerror(int err) {
  switch (err) {
  case TN_OK:
    return "success";
#define TN_ERR_MSG(name, code, msg)                                            \
  case TN_E##name:                                                             \
    return msg;
    TN_ERRNO_MAP(TN_ERR_MSG)
#undef TN_ERR_MSG
  default:
    return "unknown error";
  }
}

const char *tn_err_name(int err) {
  switch (err) {
  case TN_OK:
    return "OK";
#define TN_ERR_NAME(name, code, msg)                                           \
  case TN_E##name:                                                             \
    return #name;
    TN_ERRNO_MAP(TN_ERR_NAME)
#undef TN_ERR_NAME
  default:
    return "UNKNOWN";
  }
}

int tn_err_from_errno(int errnum) {
  switch (errnum) {
  case 0:
    return TN_OK;
  case ENOMEM:
    return TN_ENOMEM;
  case ENOENT:
  case ENOTDIR:
    return TN_ENOENT;
  case EEXIST:
    return TN_EEXIST;
  case EACCES:
  case EPERM:
    return TN_EACCESS;
  case EBUSY:
    return TN_EBUSY;
  case ETIMEDOUT:
    return TN_ETIMEOUT;
  case EINTR:
    return TN_EINTR;
  case EAGAIN:
    return TN_EAGAIN;
  case ENODEV:
  case ENXIO:
  case EIO:
    return errnum == EIO ? TN_EIO : TN_EGONE;
  case EPIPE:
  case ECONNRESET:
    return TN_ECLOSED;
  case EINVAL:
    return TN_EINVAL;
  case ERANGE:
    return TN_ERANGE;
  case ENOTSUP:
    return TN_ENOTSUP;
  default:
    return TN_EIO;
  }
}
