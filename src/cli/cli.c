/* Helpers shared by the subcommands. */
#include "cli/cli.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

int tn_cli_usage_error(const char *cmd, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("tendon: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  if (cmd)
    fprintf(stderr, "try 'tendon %s --help'\n", cmd);
  return TN_EXIT_USAGE;
}

int tn_cli_fail(const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("tendon: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  return TN_EXIT_FAIL;
}

int tn_cli_parse_double(const char *s, double *out) {
  if (!s || !*s)
    return -1;
  char *end;
  errno = 0;
  double v = strtod(s, &end);
  if (end == s || *end != '\0' || errno == ERANGE || !isfinite(v))
    return -1;
  *out = v;
  return 0;
}

int tn_cli_parse_int(const char *s, long lo, long hi, long *out) {
  if (!s || !*s)
    return -1;
  char *end;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (end == s || *end != '\0' || errno == ERANGE || v < lo || v > hi)
    return -1;
  *out = v;
  return 0;
}

int tn_cli_parse_range(const char *s, double lo_default, double hi_default,
                       double *a, double *b) {
  const char *colon = s ? strchr(s, ':') : NULL;
  if (!colon)
    return -1;
  char left[64];
  size_t n = (size_t)(colon - s);
  if (n >= sizeof left)
    return -1;
  memcpy(left, s, n);
  left[n] = '\0';
  *a = lo_default;
  *b = hi_default;
  if (n > 0 && tn_cli_parse_double(left, a) != 0)
    return -1;
  if (colon[1] && tn_cli_parse_double(colon + 1, b) != 0)
    return -1;
  return 0;
}

int tn_cli_opt(int argc, char **argv, int *i, const char *name,
               const char **val) {
  const char *a = argv[*i];
  size_t n = strlen(name);
  if (strncmp(a, name, n) != 0)
    return 0;
  if (a[n] == '=') {
    *val = a + n + 1;
    return 1;
  }
  if (a[n] != '\0')
    return 0;
  if (*i + 1 >= argc) {
    tn_cli_usage_error(argv[0], "option %s needs a value", name);
    return -1;
  }
  *val = argv[++*i];
  return 1;
}

int tn_cli_positional(const char *cmd, const char *a, const char *what,
                      const char **slot) {
  if (a[0] == '-' && a[1] != '\0')
    return tn_cli_usage_error(cmd, "unknown option '%s'", a);
  if (*slot)
    return tn_cli_usage_error(cmd, "only one %s, got '%s' and '%s'", what,
                              *slot, a);
  *slot = a;
  return 0;
}

FILE *tn_cli_open_out(const char *path) {
  if (!path || !strcmp(path, "-"))
    return stdout;
  FILE *f = fopen(path, "w");
  if (!f)
    tn_cli_fail("open %s: %s", path, strerror(errno));
  return f;
}

int tn_cli_close_out(FILE *f, const char *path) {
  int bad = ferror(f);
  if (f == stdout)
    bad |= fflush(f) != 0;
  else
    bad |= fclose(f) != 0;
  if (bad) {
    tn_cli_fail("write %s: %s", path && strcmp(path, "-") ? path : "stdout",
                strerror(errno));
    return -1;
  }
  return 0;
}

void tn_cli_print_diag(const tn_diag *d) { tn_diag_print(d, stderr, "tendon: "); }

void tn_cli_json_str(FILE *f, const char *s) {
  fputc('"', f);
  for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
    switch (*p) {
    case '"':
      fputs("\\\"", f);
      break;
    case '\\':
      fputs("\\\\", f);
      break;
    case '\n':
      fputs("\\n", f);
      break;
    case '\r':
      fputs("\\r", f);
      break;
    case '\t':
      fputs("\\t", f);
      break;
    default:
      if (*p < 0x20)
        fprintf(f, "\\u%04x", *p);
      else
        fputc(*p, f);
    }
  }
  fputc('"', f);
}
