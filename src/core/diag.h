/* Diagnostics for anything read from a file or a device: each message carries
 * the path, a 1-based line and column, and a level, and prints as
 *   path:line:col: error: expected 'CHANNELS' or '}'
 * A loader appends every problem it finds to a caller-provided tn_diag, so a
 * config file reports all its errors in one pass. Passing NULL where a
 * tn_diag is expected discards the messages (the return code still says what
 * went wrong). A tn_diag is owned by one thread. */
#ifndef TN_CORE_DIAG_H
#define TN_CORE_DIAG_H

#include <stddef.h>
#include <stdio.h>

typedef enum tn_diag_level {
  TN_DIAG_ERROR,
  TN_DIAG_WARNING,
  TN_DIAG_NOTE,
} tn_diag_level;

typedef struct tn_diag_msg {
  tn_diag_level level;
  char *path; /* owned; "" when the input has no name */
  int line;   /* 1-based; 0 when not tied to a line */
  int col;    /* 1-based; 0 when not tied to a column */
  char *text; /* owned */
} tn_diag_msg;

typedef struct tn_diag {
  tn_diag_msg *msgs;
  int n, cap;
  int max_msgs;   /* messages kept; later ones are only counted (default 200) */
  int n_errors;   /* errors seen, kept or not */
  int n_warnings; /* warnings seen, kept or not */
  int n_dropped;  /* messages not kept (over max_msgs or out of memory) */
} tn_diag;

/* Initialise an empty diagnostic list (no allocation). */
void tn_diag_init(tn_diag *d);
/* Free every message; d stays usable (empty) afterwards. Accepts NULL. */
void tn_diag_free(tn_diag *d);
/* Append a message. d may be NULL. Never fails: if memory runs out the message
 * is counted in n_dropped. */
#if defined(__GNUC__)
__attribute__((format(printf, 6, 7)))
#endif
void tn_diag_add(tn_diag *d, tn_diag_level level, const char *path, int line,
                 int col, const char *fmt, ...);
/* Shorthand for TN_DIAG_ERROR. */
#if defined(__GNUC__)
__attribute__((format(printf, 5, 6)))
#endif
void tn_diag_error(tn_diag *d, const char *path, int line, int col,
                   const char *fmt, ...);

/* "error", "warning" or "note". */
const char *tn_diag_level_name(tn_diag_level level);

/* Format one message as "path:line:col: level: text" (line/col left out when
 * 0) into buf, always NUL-terminated; returns the length it wanted, like
 * snprintf. */
int tn_diag_format(const tn_diag_msg *m, char *buf, size_t size);

/* Print every message, one per line, each prefixed with `prefix` (for
 * example "tendon: "), to f. For programs; the library itself never prints. */
void tn_diag_print(const tn_diag *d, FILE *f, const char *prefix);

/* Compute the 1-based line and column of byte offset `off` in buf (columns
 * count bytes; a CRLF pair ends one line). */
void tn_diag_locate(const char *buf, size_t len, size_t off, int *line,
                    int *col);

#endif
