/* null: links, libusb's null backend idea turned into something useful: a
 * link that accepts every write and never answers. A device opened on
 * "null:?baud=1000000" computes its wire budget (tn_dev_wire_get) and runs
 * its encoders with no hardware, and a dry run of the streamer exercises
 * everything but the wire. Reads fail with TN_ETIMEOUT at once instead of
 * waiting out their deadline, because nothing will ever arrive. */
#define TN_LOG_TAG "link.null"
#include "hw/link.h"

#include "core/err.h"

#include <stdio.h>
#include <string.h>

static int null_check(const tn_link_uri *uri, const tn_line_settings *line,
                      char *why, size_t n) {
  static const char *const known[] = {"baud", "data", "parity", "stop", NULL};
  int rc = tn_link_params_allowed(uri, known, why, n);
  if (rc < 0)
    return rc;
  if (uri->target[0]) {
    snprintf(why, n, "null: takes no target ('null:' or 'null:?baud=N')");
    return TN_EINVAL;
  }
  return 0;
}

/* Nothing to open: null_check has seen the URI. */
static int null_open(tn_link *l, const tn_link_uri *uri,
                     const tn_line_settings *line, tn_ns deadline) {
  return 0;
}

static void null_close(tn_link *l) { (void)l; }

static int null_write(tn_link *l, const uint8_t *buf, size_t len, size_t *sent,
                      tn_ns deadline) {
  *sent = len;
  return 0;
}

static int null_read(tn_link *l, uint8_t *buf, size_t len, tn_ns deadline,
                     tn_ns interbyte_ns) {
  return tn_link_fail(l, TN_ETIMEOUT, 0, "null: link never answers");
}

const tn_link_ops tn_link_null = {
    .scheme = "null",
    .description = "no device: writes vanish, reads time out (null:?baud=N)",
    .caps = TN_LINK_CAP_STREAM,
    .priv_size = 0,
    .max_frame = 0,
    .check = null_check,
    .open = null_open,
    .close = null_close,
    .write = null_write,
    .read = null_read,
    .drain = NULL,
    .flush = NULL,
    .set_line = NULL,
    .control = NULL,
};
