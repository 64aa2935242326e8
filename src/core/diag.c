/* The tn_diag list. Formatting happens once, at add time, into an owned
 * string, so a message stays valid after the buffer it describes is gone. */
#include "core/diag.h"

#include "core/alloc.h"

#include <stdarg.h>
#include <string.h>

void tn_diag_init(tn_diag *d) {
  memset(d, 0, sizeof *d);
  d->max_msgs = 200;
}

void tn_diag_free(tn_diag *d) {
  if (!d)
    return;
  for (int i = 0; i < d->n; i++) {
    tn_free(d->msgs[i].path);
    tn_free(d->msgs[i].text);
  }
  tn_free(d->msgs);
  int max = d->max_msgs;
  tn_diag_init(d);
  d->max_msgs = max;
}

#if defined(__GNUC__)
__attribute__((format(printf, 6, 0)))
#endif
static void diag_vadd(tn_diag *d, tn_diag_level level, const char *path,
                      int line, int col, const char *fmt, va_list ap) {
  if (!d)
    return;
  if (level == TN_DIAG_ERROR)
    d->n_errors++;
  else if (level == TN_DIAG_WARNING)
    d->n_warnings++;
  if (d->n >= d->max_msgs) {
    d->n_dropped++;
    return;
  }
  if (d->n == d->cap) {
    int ncap = d->cap ? d->cap * 2 : 8;
    tn_diag_msg *m = tn_reallocarray(d->msgs, (size_t)ncap, sizeof *m);
    if (!m) {
      d->n_dropped++;
      return;
    }
    d->msgs = m;
    d->cap = ncap;
  }
  char buf[512];
  vsnprintf(buf, sizeof buf, fmt, ap);
  tn_diag_msg *m = &d->msgs[d->n];
  m->level = level;
  m->line = line;
  m->col = col;
  m->path = tn_strdup(path ? path : "");
  m->text = tn_strdup(buf);
  if (!m->path || !m->text) {
    tn_free(m->path);
    tn_free(m->text);
    d->n_dropped++;
    return;
  }
  d->n++;
}

void tn_diag_add(tn_diag *d, tn_diag_level level, const char *path, int line,
                 int col, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  diag_vadd(d, level, path, line, col, fmt, ap);
  va_end(ap);
}

void tn_diag_error(tn_diag *d, const char *path, int line, int col,
                   const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  diag_vadd(d, TN_DIAG_ERROR, path, line, col, fmt, ap);
  va_end(ap);
}

const char *tn_diag_level_name(tn_diag_level level) {
  switch (level) {
  case TN_DIAG_ERROR:
    return "error";
  case TN_DIAG_WARNING:
    return "warning";
  case TN_DIAG_NOTE:
    return "note";
  }
  return "error";
}

int tn_diag_format(const tn_diag_msg *m, char *buf, size_t size) {
  const char *lv = tn_diag_level_name(m->level);
  const char *path = m->path && m->path[0] ? m->path : "<input>";
  if (m->line > 0 && m->col > 0)
    return snprintf(buf, size, "%s:%d:%d: %s: %s", path, m->line, m->col, lv,
                    m->text);
  if (m->line > 0)
    return snprintf(buf, size, "%s:%d: %s: %s", path, m->line, lv, m->text);
  return snprintf(buf, size, "%s: %s: %s", path, lv, m->text);
}

void tn_diag_print(const tn_diag *d, FILE *f, const char *prefix) {
  if (!d)
    return;
  char buf[1024];
  for (int i = 0; i < d->n; i++) {
    tn_diag_format(&d->msgs[i], buf, sizeof buf);
    fprintf(f, "%s%s\n", prefix ? prefix : "", buf);
  }
  if (d->n_dropped > 0)
    fprintf(f, "%s%d more message(s) not shown\n", prefix ? prefix : "",
            d->n_dropped);
}

void tn_diag_locate(const char *buf, size_t len, size_t off, int *line,
                    int *col) {
  int ln = 1;
  size_t line_start = 0;
  if (off > len)
    off = len;
  for (size_t i = 0; i < off; i++) {
    if (buf[i] == '\n') {
      ln++;
      line_start = i + 1;
    }
  }
  *line = ln;
  *col = (int)(off - line_start) + 1;
}
