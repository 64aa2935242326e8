/* The log sink. Configuration is set once at start-up, so the globals are
 * read without locking. */
#include "core/log.h"

#include <stdarg.h>
#include <stdio.h>

static tn_log_sink sink_fn;
static void *sink_user;
static tn_log_level max_lvl = TN_LOG_INFO;

void tn_log_set_sink(tn_log_sink sink, void *user) {
  sink_fn = sink;
  sink_user = user;
}

void tn_log_set_level(tn_log_level max_level) { max_lvl = max_level; }

int tn_log_enabled(tn_log_level level) { return sink_fn && level <= max_lvl; }

void tn_log(tn_log_level level, const char *tag, const char *fmt, ...) {
  if (!tn_log_enabled(level))
    return;
  char buf[512];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof buf, fmt, ap);
  va_end(ap);
  sink_fn(sink_user, level, tag ? tag : "", buf);
}

void tn_log_sink_stderr(void *user, tn_log_level level, const char *tag,
                        const char *msg) {
  (void)user;
  static const char *const names[] = {"error", "warning", "info", "debug"};
  fprintf(stderr, "tendon: %s: %s: %s\n", tag, names[level], msg);
}
