/* libfyaml document access for the rig loaders: parse errors into tn_diag,
 * node positions, typed getters with uniform messages, unknown-key checks
 * with "did you mean". It does not know the rig schema (rig.c does).
 * libfyaml 0.7 gives positions only for tokens, so a collection is located
 * by the first scalar inside it; for a block mapping that is exactly where
 * it starts. */
#include "rig/rig_yaml.h"

#include "core/alloc.h"
#include "core/err.h"
#include "rig/rig.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

struct tn_rig_yaml_sq {
  struct fy_node *node;
  char *text;
};

/* A rig file has a few thousand nodes; aliases can make the walk revisit a
 * subtree many times, so the walk is capped rather than the file. */
#define NODE_BUDGET 2000000L

static void quiet_output(struct fy_diag *diag, void *user, const char *buf,
                         size_t len) {
  (void)diag;
  (void)user;
  (void)buf;
  (void)len;
}

/* libfyaml messages sometimes end with a newline or carry the position
 * again; keep one clean line. */
static void clean_msg(const char *msg, char *out, size_t size) {
  size_t n = 0;
  for (const char *p = msg ? msg : ""; *p && n + 1 < size; p++)
    out[n++] = (*p == '\n' || *p == '\r' || *p == '\t') ? ' ' : *p;
  while (n > 0 && out[n - 1] == ' ')
    n--;
  out[n] = '\0';
}

/* Length of the valid UTF-8 sequence at p (1..4), or 0. Overlong forms,
 * surrogates and code points above U+10FFFF are invalid. */
static size_t utf8_len(const unsigned char *p, size_t n) {
  unsigned c = p[0];
  if (c < 0x80)
    return 1;
  size_t k;
  unsigned min, cp;
  if ((c & 0xE0) == 0xC0) {
    k = 2;
    min = 0x80;
    cp = c & 0x1F;
  } else if ((c & 0xF0) == 0xE0) {
    k = 3;
    min = 0x800;
    cp = c & 0x0F;
  } else if ((c & 0xF8) == 0xF0) {
    k = 4;
    min = 0x10000;
    cp = c & 0x07;
  } else {
    return 0;
  }
  if (n < k)
    return 0;
  for (size_t i = 1; i < k; i++) {
    if ((p[i] & 0xC0) != 0x80)
      return 0;
    cp = (cp << 6) | (p[i] & 0x3F);
  }
  if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
    return 0;
  return k;
}

/* YAML is Unicode text; refuse anything else (and tabs) before libfyaml
 * sees it. This
 * is also a guard: libfyaml 0.7.12 loops forever on some invalid UTF-8
 * inside a directive ("%A\xb6"), found by fuzz/fuzz_rig.c. */
static int check_text(tn_rig_yaml *y, const char *buf, size_t len) {
  const unsigned char *p = (const unsigned char *)buf;
  size_t i = 0;
  while (i < len) {
    unsigned c = p[i];
    size_t k = utf8_len(p + i, len - i);
    const char *what = NULL;
    if (!k)
      what = "is not UTF-8 text";
    else if (c == '\t')
      /* YAML forbids tabs in indentation and libfyaml 0.7.12 crashes on
       * some tabs after complex keys ("? a:<TAB>-", fuzz_rig); a rig file
       * is simple enough to ask for spaces everywhere. */
      what = "is a tab; rig files use spaces (write \\t in double quotes "
             "for a tab in text)";
    else if ((c < 0x20 && c != '\n' && c != '\r') || c == 0x7F)
      what = "is a control character";
    if (what) {
      int line, col;
      tn_diag_locate(buf, len, i, &line, &col);
      tn_diag_error(y->d, y->path, line, col, "byte 0x%02x %s", c, what);
      y->errors++;
      return TN_EPARSE;
    }
    i += k;
  }
  return 0;
}

int tn_rig_yaml_parse(tn_rig_yaml *y, const char *path, tn_diag *d,
                      const char *buf, size_t len) {
  memset(y, 0, sizeof *y);
  y->path = path ? path : "";
  y->d = d;
  y->budget = NODE_BUDGET;
  y->buf = buf;
  y->len = len;
  if (check_text(y, buf, len))
    return TN_EPARSE;
  struct fy_diag_cfg dcfg;
  fy_diag_cfg_default(&dcfg);
  dcfg.fp = NULL;
  dcfg.output_fn = quiet_output;
  dcfg.user = NULL;
  dcfg.level = FYET_ERROR;
  dcfg.colorize = false;
  struct fy_diag *fyd = fy_diag_create(&dcfg);
  if (!fyd) {
    y->nomem = 1;
    return TN_ENOMEM;
  }
  fy_diag_set_collect_errors(fyd, true);
  struct fy_parse_cfg cfg;
  memset(&cfg, 0, sizeof cfg);
  /* No mmap, no file access (search_path NULL): the text is all we read. */
  cfg.flags = FYPCF_QUIET | FYPCF_DISABLE_MMAP_OPT | FYPCF_DEFAULT_VERSION_AUTO;
  cfg.diag = fyd;
  /* The document keeps pointers into the text, which stays alive until
   * tn_rig_yaml_done. */
  y->doc = fy_document_build_from_string(&cfg, buf, len);
  int reported = 0;
  void *it = NULL;
  struct fy_diag_error *e;
  while ((e = fy_diag_errors_iterate(fyd, &it)) != NULL) {
    if (e->type < FYET_ERROR)
      continue;
    char msg[300];
    clean_msg(e->msg, msg, sizeof msg);
    /* Collected errors carry 1-based positions already (unlike fy_mark). */
    tn_diag_error(d, y->path, e->line > 0 ? e->line : 1,
                  e->column > 0 ? e->column : 1, "%s", msg);
    y->errors++;
    reported++;
  }
  int failed = !y->doc || fy_diag_got_error(fyd);
  /* fy_diag_destroy, not _unref: only destroy frees the collected error
   * list (libfyaml 0.7 fy-diag.c); a document still holding a reference
   * keeps the struct itself alive. */
  fy_diag_destroy(fyd);
  if (failed) {
    if (!reported) {
      tn_diag_error(d, y->path, 1, 1, "empty file or not a YAML document");
      y->errors++;
    }
    if (y->doc) {
      fy_document_destroy(y->doc);
      y->doc = NULL;
    }
    return TN_EPARSE;
  }
  return 0;
}

void tn_rig_yaml_done(tn_rig_yaml *y) {
  if (y->doc)
    fy_document_destroy(y->doc);
  y->doc = NULL;
  for (int i = 0; i < y->n_sq; i++)
    tn_free(y->sq[i].text);
  tn_free(y->sq);
  y->sq = NULL;
  y->n_sq = y->cap_sq = 0;
}

int tn_rig_yaml_read_file(const char *path, size_t max_bytes, tn_diag *d,
                          char **buf, size_t *len) {
  *buf = NULL;
  *len = 0;
  int is_stdin = !strcmp(path, "-");
  FILE *f = is_stdin ? stdin : fopen(path, "rb");
  if (!f) {
    int e = errno;
    tn_diag_error(d, path, 0, 0, "%s", strerror(e));
    return tn_err_from_errno(e);
  }
  size_t cap = 4096, n = 0;
  char *b = tn_malloc(cap + 1);
  if (!b) {
    if (!is_stdin)
      fclose(f);
    return TN_ENOMEM;
  }
  for (;;) {
    size_t k = fread(b + n, 1, cap - n, f);
    n += k;
    if (n < cap) {
      if (ferror(f)) {
        int e = errno;
        tn_diag_error(d, path, 0, 0, "read error: %s", strerror(e));
        tn_free(b);
        if (!is_stdin)
          fclose(f);
        return TN_EIO;
      }
      break;
    }
    if (cap >= max_bytes) {
      tn_diag_error(d, path, 0, 0, "file larger than %zu bytes", max_bytes);
      tn_free(b);
      if (!is_stdin)
        fclose(f);
      return TN_ELIMIT;
    }
    size_t ncap = cap * 2 > max_bytes ? max_bytes : cap * 2;
    char *nb = tn_realloc(b, ncap + 1);
    if (!nb) {
      tn_free(b);
      if (!is_stdin)
        fclose(f);
      return TN_ENOMEM;
    }
    b = nb;
    cap = ncap;
  }
  if (!is_stdin)
    fclose(f);
  b[n] = '\0';
  *buf = b;
  *len = n;
  return 0;
}

struct fy_node *tn_rig_yaml_deref(tn_rig_yaml *y, struct fy_node *n) {
  if (!n || !fy_node_is_alias(n))
    return n;
  struct fy_node *r = fy_node_resolve_alias(n);
  if (!r)
    tn_rig_yaml_error(y, n, NULL, "alias cannot be resolved");
  return r;
}

typedef struct pos {
  size_t off;
  int line, col; /* 1-based */
} pos;

/* From the first thing inside a collection, step back over blanks to the
 * character that opens it ('[', '{' or a block sequence's '-'). Gives up
 * (keeping p) on anything else, such as a comment. */
static void step_back(const tn_rig_yaml *y, pos *p, char opener) {
  if (!y->buf || p->off > y->len)
    return;
  size_t o = p->off;
  int lines = 0;
  while (o > 0) {
    char c = y->buf[o - 1];
    if (c == ' ' || c == '\t' || c == '\r') {
      o--;
    } else if (c == '\n') {
      o--;
      lines++;
    } else {
      break;
    }
  }
  if (o == 0 || y->buf[o - 1] != opener)
    return;
  o--;
  size_t ls = o;
  while (ls > 0 && y->buf[ls - 1] != '\n')
    ls--;
  p->off = o;
  p->line -= lines;
  p->col = (int)(o - ls) + 1;
}

/* Depth-bounded search for the first scalar with a token. */
static int find_loc(const tn_rig_yaml *y, struct fy_node *n, int depth,
                    pos *p) {
  if (!n || depth > 8)
    return 0;
  if (fy_node_is_scalar(n)) {
    struct fy_token *t = fy_node_get_scalar_token(n);
    const struct fy_mark *m = t ? fy_token_start_mark(t) : NULL;
    if (!m)
      return 0;
    p->off = m->input_pos;
    p->line = m->line + 1;
    p->col = m->column + 1;
    /* A quoted scalar's token starts after its quote; point at the quote. */
    enum fy_node_style st = fy_node_get_style(n);
    if ((st == FYNS_SINGLE_QUOTED || st == FYNS_DOUBLE_QUOTED) && p->col > 1 &&
        p->off > 0) {
      p->col--;
      p->off--;
    }
    return 1;
  }
  void *it = NULL;
  int tries = 0, found = 0;
  int flow = fy_node_get_style(n) == FYNS_FLOW;
  if (fy_node_is_mapping(n)) {
    struct fy_node_pair *pr;
    while (!found && (pr = fy_node_mapping_iterate(n, &it)) != NULL &&
           tries++ < 4)
      found = find_loc(y, fy_node_pair_key(pr), depth + 1, p) ||
              find_loc(y, fy_node_pair_value(pr), depth + 1, p);
    if (found && flow)
      step_back(y, p, '{');
  } else if (fy_node_is_sequence(n)) {
    struct fy_node *c;
    while (!found && (c = fy_node_sequence_iterate(n, &it)) != NULL &&
           tries++ < 4)
      found = find_loc(y, c, depth + 1, p);
    if (found)
      step_back(y, p, flow ? '[' : '-');
  }
  return found;
}

void tn_rig_yaml_loc(const tn_rig_yaml *y, struct fy_node *n, int *line,
                     int *col) {
  pos p = {0, 0, 0};
  if (!find_loc(y, n, 0, &p)) {
    *line = 0;
    *col = 0;
    return;
  }
  *line = p.line;
  *col = p.col;
}

#if defined(__GNUC__)
__attribute__((format(printf, 5, 0)))
#endif
static void
vreport(tn_rig_yaml *y, tn_diag_level lv, struct fy_node *n,
        struct fy_node *fallback, const char *fmt, va_list ap) {
  int line = 0, col = 0;
  tn_rig_yaml_loc(y, n, &line, &col);
  if (!line)
    tn_rig_yaml_loc(y, fallback, &line, &col);
  if (!line) {
    line = 1;
    col = 1;
  }
  char buf[480];
  vsnprintf(buf, sizeof buf, fmt, ap);
  tn_diag_add(y->d, lv, y->path, line, col, "%s", buf);
  if (lv == TN_DIAG_ERROR)
    y->errors++;
}

void tn_rig_yaml_error(tn_rig_yaml *y, struct fy_node *n,
                       struct fy_node *fallback, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vreport(y, TN_DIAG_ERROR, n, fallback, fmt, ap);
  va_end(ap);
}

void tn_rig_yaml_warning(tn_rig_yaml *y, struct fy_node *n,
                         struct fy_node *fallback, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vreport(y, TN_DIAG_WARNING, n, fallback, fmt, ap);
  va_end(ap);
}

int tn_rig_yaml_spend(tn_rig_yaml *y) {
  if (y->budget > 0) {
    y->budget--;
    return 0;
  }
  if (!y->budget_reported) {
    y->budget_reported = 1;
    tn_diag_error(y->d, y->path, 1, 1,
                  "file too complex (more than %ld node visits; check for "
                  "aliases that repeat large sections)",
                  NODE_BUDGET);
    y->errors++;
  }
  return -1;
}

const char *tn_rig_yaml_kind(struct fy_node *n) {
  if (!n)
    return "nothing";
  if (fy_node_is_mapping(n))
    return "a mapping";
  if (fy_node_is_sequence(n))
    return "a sequence";
  return "a string";
}

int tn_rig_yaml_is_null(struct fy_node *n) {
  if (!n)
    return 1;
  if (!fy_node_is_scalar(n) || fy_node_is_alias(n))
    return 0;
  if (fy_node_get_style(n) != FYNS_PLAIN)
    return 0;
  size_t len = 0;
  const char *s = fy_node_get_scalar(n, &len);
  if (!s || len == 0)
    return 1;
  return (len == 1 && s[0] == '~') ||
         (len == 4 && (!memcmp(s, "null", 4) || !memcmp(s, "Null", 4) ||
                       !memcmp(s, "NULL", 4)));
}

int tn_rig_yaml_is_map(struct fy_node *n) {
  return n && fy_node_is_mapping(n);
}
int tn_rig_yaml_is_seq(struct fy_node *n) {
  return n && fy_node_is_sequence(n);
}

/* Unescape a single-quoted scalar from the source text: '' is a quote, a
 * line break with the blanks around it folds to a space, and each empty line
 * to a newline (YAML 1.2, 7.3.2). NULL on a NUL byte or no memory. */
static char *unquote_single(const char *p, const char *end) {
  char *out = tn_malloc((size_t)(end - p) + 1);
  if (!out)
    return NULL;
  size_t n = 0;
  while (p < end) {
    char c = *p;
    if (c == '\'' && p + 1 < end && p[1] == '\'') {
      out[n++] = '\'';
      p += 2;
    } else if (c == '\n' || c == '\r') {
      while (n > 0 && (out[n - 1] == ' ' || out[n - 1] == '\t'))
        n--;
      int breaks = 0;
      while (p < end && (*p == '\n' || *p == '\r' || *p == ' ' || *p == '\t')) {
        if (*p == '\n')
          breaks++;
        else if (*p == '\r' && (p + 1 >= end || p[1] != '\n'))
          breaks++;
        p++;
      }
      if (breaks <= 1)
        out[n++] = ' ';
      else
        for (int k = 1; k < breaks; k++)
          out[n++] = '\n';
    } else if (c == '\0') {
      tn_free(out);
      return NULL;
    } else {
      out[n++] = c;
      p++;
    }
  }
  out[n] = '\0';
  return out;
}

/* libfyaml 0.7.12 leaks its text buffer when it unescapes some runs of ''
 * in a single-quoted scalar (fuzz_rig found it; 'a''b' is enough), so
 * those scalars are unescaped here from the source text, once per node. */
static const char *single_quoted(tn_rig_yaml *y, struct fy_node *n,
                                 int *handled) {
  *handled = 0;
  struct fy_token *t = fy_node_get_scalar_token(n);
  const struct fy_mark *s = t ? fy_token_start_mark(t) : NULL;
  const struct fy_mark *e = t ? fy_token_end_mark(t) : NULL;
  if (!s || !e || !y->buf || e->input_pos < s->input_pos ||
      e->input_pos > y->len)
    return NULL;
  const char *p = y->buf + s->input_pos, *end = y->buf + e->input_pos;
  const char *q = p;
  while (q + 1 < end && !(q[0] == '\'' && q[1] == '\''))
    q++;
  if (q + 1 >= end)
    return NULL; /* nothing to unescape: libfyaml's text is safe */
  *handled = 1;
  for (int i = 0; i < y->n_sq; i++)
    if (y->sq[i].node == n)
      return y->sq[i].text;
  /* Each node is cached once, so this is bounded by the file's size. */
  if (y->n_sq == y->cap_sq) {
    int ncap = y->cap_sq ? y->cap_sq * 2 : 8;
    struct tn_rig_yaml_sq *nq =
        tn_reallocarray(y->sq, (size_t)ncap, sizeof *nq);
    if (!nq) {
      y->nomem = 1;
      return NULL;
    }
    y->sq = nq;
    y->cap_sq = ncap;
  }
  char *text = unquote_single(p, end);
  if (!text)
    return NULL;
  y->sq[y->n_sq].node = n;
  y->sq[y->n_sq].text = text;
  y->n_sq++;
  return text;
}

const char *tn_rig_yaml_text(tn_rig_yaml *y, struct fy_node *n) {
  if (!n || !fy_node_is_scalar(n) || fy_node_is_alias(n))
    return NULL;
  if (fy_node_get_style(n) == FYNS_SINGLE_QUOTED) {
    int handled;
    const char *t = single_quoted(y, n, &handled);
    if (handled)
      return t;
  }
  size_t len = 0;
  const char *raw = fy_node_get_scalar(n, &len);
  if (!raw || memchr(raw, '\0', len))
    return NULL;
  return fy_node_get_scalar0(n);
}

/* Short printable excerpt of a scalar for messages. */
static const char *excerpt(tn_rig_yaml *y, struct fy_node *n, char *buf,
                           size_t size) {
  const char *s = tn_rig_yaml_text(y, n);
  if (!s)
    return tn_rig_yaml_kind(n);
  size_t k = 0;
  for (; s[k] && k + 4 < size && k < 40; k++)
    buf[k] = (s[k] >= 32 && s[k] < 127) ? s[k] : '?';
  if (s[k]) {
    buf[k++] = '.';
    buf[k++] = '.';
    buf[k++] = '.';
  }
  buf[k] = '\0';
  return buf;
}

int tn_rig_yaml_str(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                    const char *what, const char **out) {
  const char *s = tn_rig_yaml_text(y, n);
  if (!s || tn_rig_yaml_is_null(n)) {
    tn_rig_yaml_error(
        y, n, at, "'%s' must be a string, not %s", what,
        n && fy_node_is_scalar(n) && !tn_rig_yaml_is_null(n)
            ? "text with a NUL byte"
            : tn_rig_yaml_kind(tn_rig_yaml_is_null(n) ? NULL : n));
    return -1;
  }
  *out = s;
  return 0;
}

int tn_rig_yaml_num(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                    const char *what, double *out) {
  char ex[64];
  const char *s = tn_rig_yaml_text(y, n);
  if (!s || tn_rig_yaml_is_null(n)) {
    tn_rig_yaml_error(y, n, at, "'%s' must be a number, not %s", what,
                      tn_rig_yaml_kind(tn_rig_yaml_is_null(n) ? NULL : n));
    return -1;
  }
  /* YAML spells infinities and NaN .inf / .nan; strtod spells them inf /
   * nan. Both are refused with the same message. */
  const char *p = s;
  if (*p == '+' || *p == '-')
    p++;
  if (*p == '.')
    p++;
  if (!strncasecmp(p, "inf", 3) || !strncasecmp(p, "nan", 3)) {
    tn_rig_yaml_error(y, n, at, "'%s' must be a finite number, not '%s'", what,
                      excerpt(y, n, ex, sizeof ex));
    return -1;
  }
  /* Hex floats are not YAML numbers; refuse them rather than guess. */
  if ((p[0] == '0' && (p[1] == 'x' || p[1] == 'X')) || !*s) {
    tn_rig_yaml_error(y, n, at, "'%s' must be a number, not '%s'", what,
                      excerpt(y, n, ex, sizeof ex));
    return -1;
  }
  errno = 0;
  char *end = NULL;
  double v = strtod(s, &end);
  if (end == s || *end != '\0') {
    tn_rig_yaml_error(y, n, at, "'%s' must be a number, not '%s'", what,
                      excerpt(y, n, ex, sizeof ex));
    return -1;
  }
  if ((errno == ERANGE && fabs(v) > 1.0) || !isfinite(v)) {
    tn_rig_yaml_error(y, n, at, "'%s' must be a finite number, not '%s'", what,
                      excerpt(y, n, ex, sizeof ex));
    return -1;
  }
  *out = v;
  return 0;
}

int tn_rig_yaml_int(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                    const char *what, long lo, long hi, long *out) {
  char ex[64];
  const char *s = tn_rig_yaml_text(y, n);
  if (!s || tn_rig_yaml_is_null(n)) {
    tn_rig_yaml_error(y, n, at, "'%s' must be an integer, not %s", what,
                      tn_rig_yaml_kind(tn_rig_yaml_is_null(n) ? NULL : n));
    return -1;
  }
  errno = 0;
  char *end = NULL;
  long v = strtol(s, &end, 0);
  /* strtol base 0 reads "010" as octal; YAML 1.2 writes octal 0o10, so a
   * leading zero is decimal here. */
  const char *q = s + (*s == '-' || *s == '+');
  if (q[0] == '0' && q[1] >= '0' && q[1] <= '9')
    v = strtol(s, &end, 10);
  if (end == s || *end != '\0' || errno == ERANGE) {
    tn_rig_yaml_error(y, n, at, "'%s' must be an integer, not '%s'", what,
                      excerpt(y, n, ex, sizeof ex));
    return -1;
  }
  if (v < lo || v > hi) {
    tn_rig_yaml_error(y, n, at, "'%s' must be in %ld..%ld, not %ld", what, lo,
                      hi, v);
    return -1;
  }
  *out = v;
  return 0;
}

int tn_rig_yaml_vec3(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                     const char *what, double out[3]) {
  if (!tn_rig_yaml_is_seq(n) || fy_node_sequence_item_count(n) != 3) {
    tn_rig_yaml_error(y, n, at,
                      "'%s' must be a list of three numbers [x, y, z]", what);
    return -1;
  }
  void *it = NULL;
  struct fy_node *c;
  int i = 0, bad = 0;
  while (i < 3 && (c = tn_rig_yaml_next_item(y, n, &it)) != NULL) {
    double v = 0;
    if (tn_rig_yaml_num(y, tn_rig_yaml_deref(y, c), c, what, &v))
      bad = 1;
    out[i++] = v;
  }
  return bad || i != 3 ? -1 : 0;
}

int tn_rig_yaml_word(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                     const char *what, const char *const *words, int *out) {
  const char *s;
  if (tn_rig_yaml_str(y, n, at, what, &s))
    return -1;
  for (int i = 0; words[i]; i++)
    if (!strcmp(s, words[i])) {
      *out = i;
      return 0;
    }
  char list[256];
  size_t k = 0;
  list[0] = '\0';
  for (int i = 0; words[i] && k < sizeof list - 40; i++)
    k += (size_t)snprintf(list + k, sizeof list - k, "%s%s", i ? ", " : "",
                          words[i]);
  char ex[64];
  const char *near = tn_rig_did_you_mean(s, words);
  if (near)
    tn_rig_yaml_error(y, n, at, "unknown %s '%s'; did you mean '%s'?", what,
                      excerpt(y, n, ex, sizeof ex), near);
  else
    tn_rig_yaml_error(y, n, at, "unknown %s '%s' (expected one of: %s)", what,
                      excerpt(y, n, ex, sizeof ex), list);
  return -1;
}

void tn_rig_yaml_keys(tn_rig_yaml *y, struct fy_node *map, const char *what,
                      const char *const *allowed) {
  void *it = NULL;
  struct fy_node_pair *p;
  while ((p = tn_rig_yaml_next_pair(y, map, &it)) != NULL) {
    struct fy_node *k = fy_node_pair_key(p);
    const char *s = tn_rig_yaml_text(y, k);
    if (!s || tn_rig_yaml_is_null(k)) {
      tn_rig_yaml_error(y, k, fy_node_pair_value(p),
                        "keys in %s must be plain words, not %s", what,
                        tn_rig_yaml_kind(k));
      continue;
    }
    int ok = 0;
    for (int i = 0; allowed[i] && !ok; i++)
      ok = !strcmp(s, allowed[i]);
    if (ok)
      continue;
    char ex[64];
    const char *near = tn_rig_did_you_mean(s, allowed);
    if (near) {
      tn_rig_yaml_error(y, k, NULL,
                        "unknown key '%s' in %s; did you mean '%s'?",
                        excerpt(y, k, ex, sizeof ex), what, near);
    } else {
      char list[320];
      size_t n = 0;
      list[0] = '\0';
      for (int i = 0; allowed[i] && n < sizeof list - 40; i++)
        n += (size_t)snprintf(list + n, sizeof list - n, "%s%s", i ? ", " : "",
                              allowed[i]);
      tn_rig_yaml_error(y, k, NULL, "unknown key '%s' in %s (expected: %s)",
                        excerpt(y, k, ex, sizeof ex), what, list);
    }
  }
}

struct fy_node *tn_rig_yaml_get(tn_rig_yaml *y, struct fy_node *map,
                                const char *key, struct fy_node **key_node) {
  if (key_node)
    *key_node = NULL;
  if (!tn_rig_yaml_is_map(map))
    return NULL;
  void *it = NULL;
  struct fy_node_pair *p;
  while ((p = tn_rig_yaml_next_pair(y, map, &it)) != NULL) {
    const char *s = tn_rig_yaml_text(y, fy_node_pair_key(p));
    if (s && !strcmp(s, key)) {
      if (key_node)
        *key_node = fy_node_pair_key(p);
      return tn_rig_yaml_deref(y, fy_node_pair_value(p));
    }
  }
  return NULL;
}

struct fy_node_pair *tn_rig_yaml_next_pair(tn_rig_yaml *y, struct fy_node *map,
                                           void **iter) {
  if (!tn_rig_yaml_is_map(map) || tn_rig_yaml_spend(y))
    return NULL;
  return fy_node_mapping_iterate(map, iter);
}

struct fy_node *tn_rig_yaml_next_item(tn_rig_yaml *y, struct fy_node *seq,
                                      void **iter) {
  if (!tn_rig_yaml_is_seq(seq) || tn_rig_yaml_spend(y))
    return NULL;
  return fy_node_sequence_iterate(seq, iter);
}

char *tn_rig_yaml_strdup(tn_rig_yaml *y, const char *s) {
  char *r = tn_strdup(s ? s : "");
  if (!r)
    y->nomem = 1;
  return r;
}

/* --- near-miss suggestions (public in rig.h) ------------------------------ */

/* Optimal-string-alignment distance, ignoring ASCII case: a swapped pair
 * ("nekc") or a wrong case ("LX16A") is one typo, not two. */
static char low(char c) {
  return c >= 'A' && c <= 'Z' ? (char)(c + 32) : c;
}

int tn_rig_edit_distance(const char *a, const char *b, int cap) {
  size_t la = strlen(a), lb = strlen(b);
  if (la > 64 || lb > 64)
    return strcmp(a, b) ? cap + 1 : 0;
  if ((la > lb ? la - lb : lb - la) > (size_t)cap)
    return cap + 1;
  int prev2[65], prev[65], cur[65];
  for (size_t j = 0; j <= lb; j++)
    prev[j] = (int)j;
  for (size_t i = 1; i <= la; i++) {
    cur[0] = (int)i;
    int best = cur[0];
    for (size_t j = 1; j <= lb; j++) {
      int cost = low(a[i - 1]) == low(b[j - 1]) ? 0 : 1;
      int v = prev[j - 1] + cost;
      if (prev[j] + 1 < v)
        v = prev[j] + 1;
      if (cur[j - 1] + 1 < v)
        v = cur[j - 1] + 1;
      if (i > 1 && j > 1 && low(a[i - 1]) == low(b[j - 2]) &&
          low(a[i - 2]) == low(b[j - 1]) && prev2[j - 2] + 1 < v)
        v = prev2[j - 2] + 1;
      cur[j] = v;
      if (v < best)
        best = v;
    }
    memcpy(prev2, prev, sizeof prev);
    memcpy(prev, cur, sizeof cur);
    /* OSA can lower a later row by a transposition, so stop only when two
     * rows in a row exceed the cap. */
    if (best > cap && i > 1) {
      int b2 = prev2[0];
      for (size_t j = 1; j <= lb; j++)
        if (prev2[j] < b2)
          b2 = prev2[j];
      if (b2 > cap)
        return cap + 1;
    }
  }
  return prev[lb] > cap ? cap + 1 : prev[lb];
}

const char *tn_rig_did_you_mean(const char *s, const char *const *cands) {
  const char *best = NULL;
  int bd = 3;
  size_t ls = strlen(s);
  for (int i = 0; cands[i]; i++) {
    int dist = tn_rig_edit_distance(s, cands[i], 2);
    if (dist < bd &&
        (size_t)dist * 2 < (ls > strlen(cands[i]) ? ls : strlen(cands[i]))) {
      bd = dist;
      best = cands[i];
    }
  }
  return best;
}
