/* BVH reader and writer. The reader is one forward pass over a memory buffer:
 * a hand-written tokenizer and decimal parser (no per-token allocation, no
 * strtod, so no locale dependence), the hierarchy built joint by joint, then
 * the MOTION lines converted straight into the clip's quaternions and
 * translations. It reads one ROOT hierarchy per file and lines ending in LF
 * or CRLF (not bare CR); it does not repair broken files beyond the one quirk
 * real exporters produce (more data lines than Frames: says). The writer
 * emits plain tab-indented BVH. */
#include "motion/bvh.h"

#include "core/alloc.h"
#include "core/err.h"

#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* ---- character classes and the parser state ------------------------------ */

static inline int is_blank(unsigned char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}
static inline int is_space(unsigned char c) {
  return is_blank(c) || c == '\n';
}
static inline int is_digit(unsigned char c) {
  return (unsigned)(c - '0') < 10;
}

typedef struct parser {
  const char *p, *end;
  const char *line_start; /* first byte of the line p is on */
  int line;               /* 1-based line of p */
  const char *path;
  tn_diag *diag;
} parser;

typedef struct tok {
  const char *s;
  size_t n; /* 0 at end of input */
  int line, col;
} tok;

static int col_of(const parser *ps, const char *at) {
  size_t c = (size_t)(at - ps->line_start) + 1;
  return c > INT_MAX ? INT_MAX : (int)c;
}

#if defined(__GNUC__)
__attribute__((format(printf, 5, 6)))
#endif
static int
fail_at(parser *ps, int line, int col, int code, const char *fmt, ...) {
  if (ps->diag) {
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    tn_diag_error(ps->diag, ps->path, line, col, "%s", buf);
  }
  return code;
}

/* Skip blanks and newlines, keeping the line count. */
static inline void skip_space(parser *ps) {
  const char *p = ps->p, *end = ps->end;
  while (p < end && is_space((unsigned char)*p)) {
    if (*p == '\n') {
      ps->line++;
      ps->line_start = p + 1;
    }
    p++;
  }
  ps->p = p;
}

static inline void skip_blank(parser *ps) {
  const char *p = ps->p, *end = ps->end;
  while (p < end && is_blank((unsigned char)*p))
    p++;
  ps->p = p;
}

/* The next whitespace-delimited word (n = 0 at end of input). */
static tok next_word(parser *ps) {
  skip_space(ps);
  tok t = {ps->p, 0, ps->line, col_of(ps, ps->p)};
  const char *p = ps->p;
  while (p < ps->end && !is_space((unsigned char)*p))
    p++;
  t.n = (size_t)(p - t.s);
  ps->p = p;
  return t;
}

static int tok_is(const tok *t, const char *kw) {
  size_t n = strlen(kw);
  if (t->n != n)
    return 0;
  for (size_t i = 0; i < n; i++) {
    unsigned char a = (unsigned char)t->s[i], b = (unsigned char)kw[i];
    if (a >= 'A' && a <= 'Z')
      a = (unsigned char)(a + 32);
    if (b >= 'A' && b <= 'Z')
      b = (unsigned char)(b + 32);
    if (a != b)
      return 0;
  }
  return 1;
}

/* A token as it may be quoted in a message: at most 24 bytes, anything
 * unprintable as \xNN, so binary junk cannot garble a terminal. */
static const char *tok_show(const tok *t, char out[112]) {
  if (t->n == 0)
    return "end of file";
  size_t o = 0;
  out[o++] = '\'';
  for (size_t i = 0; i < t->n && i < 24; i++) {
    unsigned char c = (unsigned char)t->s[i];
    if (c >= 0x20 && c < 0x7f) {
      out[o++] = (char)c;
    } else {
      static const char hex[] = "0123456789abcdef";
      out[o++] = '\\';
      out[o++] = 'x';
      out[o++] = hex[c >> 4];
      out[o++] = hex[c & 15];
    }
  }
  if (t->n > 24) {
    memcpy(out + o, "...", 3);
    o += 3;
  }
  out[o++] = '\'';
  out[o] = 0;
  return out;
}

static int fail_tok(parser *ps, const tok *t, int code, const char *expected) {
  char shown[112];
  if (t->n == 0)
    return fail_at(ps, t->line, t->col, code,
                   "unexpected end of file: expected %s", expected);
  return fail_at(ps, t->line, t->col, code, "expected %s, found %s", expected,
                 tok_show(t, shown));
}

/* ---- numbers ----------------------------------------------------------------
 * A decimal parser that accepts [+-]digits[.digits][e[+-]digits] (either side
 * of the point may be empty, not both), so ".0083333" and "-5.48723e-09"
 * read. Up to 19 significant digits are kept exactly in a uint64; with at most
 * 2^53 mantissa and |exponent| <= 22 the result is one correctly rounded
 * multiply or divide by an exact power of ten (Clinger's fast path), which
 * covers every number in real BVH files. Longer mantissas and larger
 * exponents go through long double (64-bit mantissa on x86), giving an error
 * of about one ulp. NaN, infinities and values that overflow a double are
 * rejected; the number must end at whitespace or the end of input. */

static const double exact_pow10[23] = {
    1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
    1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

static double slow_scale(uint64_t m, int e) {
  if (e < -360) /* m < 1e19, so the value is below the smallest subnormal */
    return 0.0;
  if (e > 330)
    return HUGE_VAL;
  long double v = (long double)m;
  long double p = 1.0L, b = 10.0L;
  unsigned ue = (unsigned)(e < 0 ? -e : e);
  while (ue) { /* square-and-multiply: at most 9 roundings of ~1e-19 each */
    if (ue & 1)
      p *= b;
    b *= b;
    ue >>= 1;
  }
  return (double)(e < 0 ? v / p : v * p);
}

/* Parse a number at *pp; on success advance *pp and return 1. The general
 * version: any number of digits, leading zeros not counted. */
static int parse_number_slow(const char **pp, const char *end, double *out) {
  const char *p = *pp;
  int neg = 0;
  if (p < end && (*p == '-' || *p == '+')) {
    neg = *p == '-';
    p++;
  }
  uint64_t m = 0;
  int nd = 0, dexp = 0, any = 0;
  while (p < end && is_digit((unsigned char)*p)) {
    unsigned d = (unsigned)(*p - '0');
    if (nd < 19) {
      if (m || d) {
        m = m * 10 + d;
        nd++;
      }
    } else {
      dexp++;
    }
    any = 1;
    p++;
  }
  if (p < end && *p == '.') {
    p++;
    while (p < end && is_digit((unsigned char)*p)) {
      unsigned d = (unsigned)(*p - '0');
      if (nd < 19) {
        if (m || d) {
          m = m * 10 + d;
          nd++;
        }
        dexp--;
      }
      any = 1;
      p++;
    }
  }
  if (!any)
    return 0;
  if (p < end && (*p == 'e' || *p == 'E')) {
    p++;
    int eneg = 0;
    if (p < end && (*p == '-' || *p == '+')) {
      eneg = *p == '-';
      p++;
    }
    if (p >= end || !is_digit((unsigned char)*p))
      return 0;
    int e = 0;
    while (p < end && is_digit((unsigned char)*p)) {
      if (e < 100000)
        e = e * 10 + (*p - '0');
      p++;
    }
    dexp += eneg ? -e : e;
  }
  if (p < end && !is_space((unsigned char)*p))
    return 0;
  double v;
  if (m == 0)
    v = 0.0;
  else if (m <= (UINT64_C(1) << 53) && dexp >= -22 && dexp <= 22)
    v = dexp < 0 ? (double)m / exact_pow10[-dexp]
                 : (double)m * exact_pow10[dexp];
  else
    v = slow_scale(m, dexp);
  if (!isfinite(v))
    return 0;
  *out = neg ? -v : v;
  *pp = p;
  return 1;
}

/* Values beyond this are rejected as out of range. No real file comes close
 * (lengths in mm stay below 1e5, angles below 1e4 degrees), and the bound
 * keeps every sum and product the reader and writer form (means of
 * positions, dot products with offsets, unit scaling) far from overflow, so
 * a clip that reads is finite and writes back readable. */
#define MAX_VALUE 1e100

/* The common case, without per-digit bookkeeping: at most 19 digits in all
 * (leading zeros included), so the mantissa cannot wrap. Anything longer
 * starts again in parse_number_slow. */
static inline int parse_number(const char **pp, const char *end, double *out) {
  const char *p = *pp;
  int neg = 0;
  if (p < end && (*p == '-' || *p == '+')) {
    neg = *p == '-';
    p++;
  }
  uint64_t m = 0;
  const char *d0 = p;
  while (p < end && is_digit((unsigned char)*p))
    m = m * 10 + (unsigned)(*p++ - '0');
  long nd = p - d0, nfrac = 0;
  if (p < end && *p == '.') {
    const char *f0 = ++p;
    while (p < end && is_digit((unsigned char)*p))
      m = m * 10 + (unsigned)(*p++ - '0');
    nfrac = p - f0;
    nd += nfrac;
  }
  if (nd > 19 || (p < end && (*p == 'e' || *p == 'E')))
    return parse_number_slow(pp, end, out);
  if (nd == 0 || (p < end && !is_space((unsigned char)*p)))
    return 0;
  /* nfrac <= 19 < 22 and m < 10^19: exact below 2^53, else one rounding of
   * m and one of the division, as in the slow path's large-mantissa case. */
  double v = m <= (UINT64_C(1) << 53) ? (double)m / exact_pow10[nfrac]
                                      : slow_scale(m, (int)-nfrac);
  *out = neg ? -v : v;
  *pp = p;
  return 1;
}

/* Next word as a number; the token is reported on failure. */
static int read_number(parser *ps, double *out, const char *what) {
  skip_space(ps);
  const char *s = ps->p;
  int ok = parse_number(&ps->p, ps->end, out);
  if (ok && fabs(*out) <= MAX_VALUE)
    return 0;
  ps->p = s;
  tok t = {s, 0, ps->line, col_of(ps, s)};
  const char *q = s;
  while (q < ps->end && !is_space((unsigned char)*q))
    q++;
  t.n = (size_t)(q - s);
  char exp[96];
  snprintf(exp, sizeof exp, "a number after '%s'%s", what,
           ok ? " within +-1e100" : "");
  return fail_tok(ps, &t, TN_EPARSE, exp);
}

/* ---- the hierarchy ------------------------------------------------------- */

typedef struct frame_state {
  int joint;
  int has_offset;
  int has_channels;
  int end_sites; /* End Site name suffixes used under this joint */
  int has_children;
} frame_state;

/* The joint name is the rest of the line (exporters write names with spaces),
 * ending before a " {" that some writers put on the same line. */
static int read_name(parser *ps, const char *kw,
                     char name[TN_SKEL_MAX_NAME + 1], tok *nt) {
  skip_blank(ps);
  const char *s = ps->p, *e = s;
  while (e < ps->end && *e != '\n')
    e++;
  const char *stop = e;
  for (const char *q = s; q < e; q++) {
    if (*q == '{' && (q == s || is_blank((unsigned char)q[-1]))) {
      stop = q;
      break;
    }
  }
  while (stop > s && is_blank((unsigned char)stop[-1]))
    stop--;
  nt->s = s;
  nt->n = (size_t)(stop - s);
  nt->line = ps->line;
  nt->col = col_of(ps, s);
  if (nt->n == 0)
    return fail_at(ps, nt->line, nt->col, TN_EPARSE,
                   "expected a joint name after '%s'", kw);
  if (nt->n > TN_SKEL_MAX_NAME)
    return fail_at(ps, nt->line, nt->col, TN_ELIMIT,
                   "joint name is longer than %d bytes", TN_SKEL_MAX_NAME);
  for (size_t i = 0; i < nt->n; i++) {
    unsigned char c = (unsigned char)s[i];
    if ((c < 0x20 && c != '\t') || c == 0x7f)
      return fail_at(ps, nt->line, nt->col + (int)i, TN_EPARSE,
                     "invalid byte 0x%02x in joint name", c);
  }
  memcpy(name, s, nt->n);
  name[nt->n] = 0;
  ps->p = stop;
  return 0;
}

static int expect_brace(parser *ps) {
  tok t = next_word(ps);
  if (t.n >= 1 && t.s[0] == '{') {
    /* "{OFFSET" glued together: give back what follows the brace. */
    ps->p = t.s + 1;
    return 0;
  }
  return fail_tok(ps, &t, TN_EPARSE, "'{'");
}

static int channel_from(const tok *t) {
  static const char *const names[6] = {"Xposition", "Yposition", "Zposition",
                                       "Xrotation", "Yrotation", "Zrotation"};
  for (int i = 0; i < 6; i++)
    if (tok_is(t, names[i]))
      return i;
  return -1;
}

static int read_channels(parser *ps, tn_skeleton *s, int ji, const tok *kw) {
  tn_joint *j = &s->joints[ji];
  tok ct = next_word(ps);
  int count = -1;
  if (ct.n >= 1 && ct.n <= 3) {
    count = 0;
    for (size_t i = 0; i < ct.n; i++) {
      if (!is_digit((unsigned char)ct.s[i])) {
        count = -1;
        break;
      }
      count = count * 10 + (ct.s[i] - '0');
    }
  }
  if (count < 0)
    return fail_tok(ps, &ct, TN_EPARSE, "a channel count after 'CHANNELS'");
  if (count != 0 && count != 3 && count != 6)
    return fail_at(ps, ct.line, ct.col, TN_EPARSE,
                   "CHANNELS count must be 3 or 6 (or 0), found %d", count);
  int n_rot = 0, n_pos = 0, seen = 0;
  for (int k = 0; k < count; k++) {
    tok t = next_word(ps);
    /* Channel names never span lines: a short list followed by the next
     * keyword must not swallow it. */
    if (t.n == 0 || t.line != kw->line) {
      if (t.n)
        ps->p = t.s;
      return fail_at(
          ps, t.n ? kw->line : t.line, t.n ? kw->col : t.col, TN_EPARSE,
          "CHANNELS %d lists only %d channel name(s) on its line", count, k);
    }
    int c = channel_from(&t);
    if (c < 0)
      return fail_tok(ps, &t, TN_EPARSE,
                      "a channel name (Xposition, Yposition, Zposition, "
                      "Xrotation, Yrotation or Zrotation)");
    if (seen & (1 << c)) {
      char shown[112];
      return fail_at(ps, t.line, t.col, TN_EPARSE,
                     "duplicate channel %s in joint '%s'", tok_show(&t, shown),
                     j->name);
    }
    seen |= 1 << c;
    if (c <= TN_CH_ZPOS)
      n_pos++;
    else
      n_rot++;
    j->channels[k] = (uint8_t)c;
  }
  if ((n_rot != 0 && n_rot != 3) || (n_pos != 0 && n_pos != 3))
    return fail_at(ps, kw->line, kw->col, TN_EPARSE,
                   "joint '%s' has %d rotation and %d position channels; "
                   "expected 0 or 3 of each",
                   j->name, n_rot, n_pos);
  j->n_channels = count;
  if (s->n_channels > INT_MAX - count)
    return fail_at(ps, kw->line, kw->col, TN_ELIMIT, "too many channels");
  s->n_channels += count;
  return 0;
}

/* Name for an End Site: "<parent>_end", then "<parent>_end2", ... when a
 * joint has several. *next counts the suffixes this parent has used, so a
 * file that names joints "X_end2", "X_end3", ... to collide costs each
 * candidate once per parent, not once per End Site (no quadratic search). */
static void end_site_name(const tn_skeleton *s, int parent, int *next,
                          char name[TN_SKEL_MAX_NAME + 1]) {
  const char *pn = s->joints[parent].name;
  size_t pl = strlen(pn);
  if (pl > TN_SKEL_MAX_NAME - 12)
    pl = TN_SKEL_MAX_NAME - 12;
  for (;;) {
    int k = ++*next;
    if (k == 1)
      snprintf(name, TN_SKEL_MAX_NAME + 1, "%.*s_end", (int)pl, pn);
    else
      snprintf(name, TN_SKEL_MAX_NAME + 1, "%.*s_end%d", (int)pl, pn, k);
    /* At most n_joints candidates can be taken, so this ends. */
    if (tn_skeleton_find(s, name) < 0)
      return;
  }
}

static int add_joint(parser *ps, tn_skeleton *s, const char *name, int parent,
                     int max_joints, const tok *at) {
  if (s->n_joints >= max_joints)
    return fail_at(ps, at->line, at->col, TN_ELIMIT,
                   "more than %d joints and end sites", max_joints);
  int r = tn_skeleton_add(s, name, parent, tn_v3(0, 0, 0));
  if (r == TN_ENOMEM)
    return fail_at(ps, at->line, at->col, TN_ENOMEM, "out of memory");
  if (r < 0)
    return fail_at(ps, at->line, at->col, r, "cannot add joint '%s': %s", name,
                   tn_strerror(r));
  return r;
}

static int parse_hierarchy(parser *ps, tn_skeleton *s, int max_joints) {
  frame_state stack[TN_SKEL_MAX_DEPTH + 1];
  int depth = 0;
  char name[TN_SKEL_MAX_NAME + 1];
  tok t = next_word(ps);
  if (!tok_is(&t, "HIERARCHY"))
    return fail_tok(ps, &t, TN_EPARSE, "'HIERARCHY'");
  t = next_word(ps);
  if (!tok_is(&t, "ROOT"))
    return fail_tok(ps, &t, TN_EPARSE, "'ROOT'");
  tok nt;
  int err = read_name(ps, "ROOT", name, &nt);
  if (err)
    return err;
  int ji = add_joint(ps, s, name, -1, max_joints, &nt);
  if (ji < 0)
    return ji;
  if ((err = expect_brace(ps)))
    return err;
  stack[depth++] = (frame_state){ji, 0, 0, 0, 0};
  while (depth > 0) {
    frame_state *top = &stack[depth - 1];
    tn_joint *j = &s->joints[top->joint];
    t = next_word(ps);
    if (t.n == 0)
      return fail_at(ps, t.line, t.col, TN_EPARSE,
                     "unexpected end of file in HIERARCHY: expected '}' to "
                     "close '%s'",
                     j->name);
    if (tok_is(&t, "OFFSET")) {
      if (top->has_offset)
        return fail_at(ps, t.line, t.col, TN_EPARSE,
                       "second OFFSET in joint '%s'", j->name);
      double v[3];
      for (int k = 0; k < 3; k++)
        if ((err = read_number(ps, &v[k], "OFFSET")))
          return err;
      j->offset = tn_v3(v[0], v[1], v[2]);
      top->has_offset = 1;
      continue;
    }
    if (!top->has_offset)
      return fail_tok(ps, &t, TN_EPARSE, "'OFFSET'");
    if (tok_is(&t, "CHANNELS")) {
      if (j->end_site)
        return fail_at(ps, t.line, t.col, TN_EPARSE,
                       "an End Site has no CHANNELS: expected '}'");
      if (top->has_channels)
        return fail_at(ps, t.line, t.col, TN_EPARSE,
                       "second CHANNELS in joint '%s'", j->name);
      /* Frame lines list a joint's values before its children's; channels
       * declared after a child would not match that order. */
      if (top->has_children)
        return fail_at(ps, t.line, t.col, TN_EPARSE,
                       "CHANNELS of joint '%s' must come before its children",
                       j->name);
      if ((err = read_channels(ps, s, top->joint, &t)))
        return err;
      top->has_channels = 1;
      continue;
    }
    if (t.n == 1 && t.s[0] == '}') {
      depth--;
      continue;
    }
    int is_joint = tok_is(&t, "JOINT");
    int is_end = !is_joint && tok_is(&t, "End");
    if ((!is_joint && !is_end) || j->end_site) {
      if (j->end_site)
        return fail_tok(ps, &t, TN_EPARSE, "'}' to close the End Site");
      return fail_tok(ps, &t, TN_EPARSE,
                      top->has_channels
                          ? "'JOINT', 'End Site' or '}'"
                          : "'CHANNELS', 'JOINT', 'End Site' or '}'");
    }
    if (depth >= TN_SKEL_MAX_DEPTH)
      return fail_at(ps, t.line, t.col, TN_ELIMIT,
                     "hierarchy nested deeper than %d levels",
                     TN_SKEL_MAX_DEPTH);
    int parent = top->joint;
    top->has_children = 1;
    if (is_joint) {
      if ((err = read_name(ps, "JOINT", name, &nt)))
        return err;
      for (int i = 0; i < s->n_joints; i++)
        if (!s->joints[i].end_site && strcmp(s->joints[i].name, name) == 0)
          return fail_at(ps, nt.line, nt.col, TN_EPARSE,
                         "duplicate joint name '%s'", name);
      ji = add_joint(ps, s, name, parent, max_joints, &nt);
    } else {
      tok st = next_word(ps);
      if (!tok_is(&st, "Site"))
        return fail_tok(ps, &st, TN_EPARSE, "'Site' after 'End'");
      end_site_name(s, parent, &top->end_sites, name);
      ji = add_joint(ps, s, name, parent, max_joints, &t);
    }
    if (ji < 0)
      return ji;
    s->joints[ji].end_site = is_end;
    if ((err = expect_brace(ps)))
      return err;
    stack[depth++] = (frame_state){ji, 0, 0, 0, 0};
  }
  return 0;
}

/* ---- units and the root-offset convention -------------------------------- */

/* The unit that makes the zero-pose extent closest (in ratio) to 1.45 m.
 * The extent runs joint to joint (no skull above the head joint, no soles
 * below the ankles or toes), and for the shared adult captures it measures
 * 1.28-1.53 m in their true units (CMU cgspeed ~23-26 units of 1/0.45 inch,
 * DAZ 153 cm, Rokoko 130 cm, ReActIdle 1.30 m), so 1.45 m is the middle of
 * real skeletons rather than a standing height. Neighbouring candidates are
 * at least 2.2x apart (inch vs CMU's 1/0.45 inch), so the decision
 * boundaries sit about 1.5x either side of the target. An extent of 0 (a
 * root alone) cannot be judged; centimetres, the most common BVH unit, is
 * assumed. */
static double guess_unit(double extent) {
  static const double units[] = {1.0, 0.01, 0.001, 0.0254, 0.0254 / 0.45};
  if (!(extent > 0) || !isfinite(extent))
    return 0.01;
  double best = 0.01, best_d = HUGE_VAL;
  for (size_t i = 0; i < sizeof units / sizeof units[0]; i++) {
    double d = fabs(log(extent * units[i] / 1.45));
    if (d < best_d) {
      best_d = d;
      best = units[i];
    }
  }
  return best;
}

/* Add or replace, decided per joint from its data (mean of the position
 * channels m, OFFSET o, both in file units):
 *  - o == 0: the two conventions give the same result; call it add.
 *  - otherwise project m onto o. Replace-style files (Rokoko, Mixamo, and
 *    ReActIdle's non-root joints) write absolute positions, so m.o is about
 *    |o|^2 (jesse_dance: Y channel ~88-94 against OFFSET y 94). Add-style
 *    files write displacements from the rest pose, so m.o is about 0
 *    (ReActIdle's root: channels ~0.01 against OFFSET y 0.727). The midpoint
 *    0.5 |o|^2 separates them. Projecting (rather than comparing |m| with
 *    |m - o|) keeps travel perpendicular to the offset, such as walking away
 *    along the floor, from deciding the question.
 * The writer knows this rule and picks channel values that a re-read
 * classifies the same way (see write_frames). */
static tn_pos_mode detect_mode(tn_vec3 mean, tn_vec3 off) {
  double oo = tn_v3_dot(off, off);
  if (oo == 0)
    return TN_POS_ADD;
  return tn_v3_dot(mean, off) > 0.5 * oo ? TN_POS_REPLACE : TN_POS_ADD;
}

/* ---- MOTION -------------------------------------------------------------- */

/* Match a keyword that may be glued to its value ("Frames:123"). */
static int match_kw(parser *ps, const char *kw) {
  skip_space(ps);
  size_t n = strlen(kw);
  if ((size_t)(ps->end - ps->p) < n)
    return 0;
  for (size_t i = 0; i < n; i++) {
    unsigned char a = (unsigned char)ps->p[i], b = (unsigned char)kw[i];
    if (a >= 'A' && a <= 'Z')
      a = (unsigned char)(a + 32);
    if (b >= 'A' && b <= 'Z')
      b = (unsigned char)(b + 32);
    if (a != b)
      return 0;
  }
  ps->p += n;
  return 1;
}

typedef struct joint_map {
  int rot[3]; /* channel index of each rotation angle, in order */
  int axes[3];
  int pos[3]; /* channel index of X, Y, Z position */
} joint_map;

static inline tn_quat axis_q(int axis, double s, double c) {
  tn_quat q = {c, 0, 0, 0};
  if (axis == 0)
    q.x = s;
  else if (axis == 1)
    q.y = s;
  else
    q.z = s;
  return q;
}

/* sin and cos of half an angle given in degrees. The angle is first reduced
 * by whole turns in degrees, where h - 360 k is exact for |h| < 2^52 (both
 * are multiples of ulp(h) and the difference is no larger than h), so an
 * angle of 548 or 1e6 degrees loses nothing before it becomes radians; a
 * plain sin(h * pi / 180) would carry the rounding of the large product.
 * Beyond 1e9 degrees (no real file) fmod, which is also exact, does the
 * reduction. (A hand-written polynomial with branch-free quadrant selection
 * measured slower than glibc's FMA sincos, which the compiler uses for the
 * sin/cos pair.) */
static inline void sincos_half_deg(double a_deg, double *s, double *c) {
  double h = 0.5 * a_deg;
  if (fabs(h) < 1e9)
    h -= 360.0 * (double)(long)(h * (1.0 / 360.0));
  else
    h = fmod(h, 360.0);
  double x = h * TN_DEG;
  *s = sin(x);
  *c = cos(x);
}

static inline tn_quat euler_deg_quat(const double *v, const joint_map *m) {
  double s0, c0, s1, c1, s2, c2;
  sincos_half_deg(v[m->rot[0]], &s0, &c0);
  sincos_half_deg(v[m->rot[1]], &s1, &c1);
  sincos_half_deg(v[m->rot[2]], &s2, &c2);
  tn_quat q0 = axis_q(m->axes[0], s0, c0);
  tn_quat q1 = axis_q(m->axes[1], s1, c1);
  tn_quat q2 = axis_q(m->axes[2], s2, c2);
  return tn_q_mul(tn_q_mul(q0, q1), q2);
}

/* Count the values left on the current line (for the "found N" message). */
static int count_rest(const char *p, const char *end) {
  int n = 0;
  while (p < end && *p != '\n') {
    while (p < end && is_blank((unsigned char)*p))
      p++;
    if (p >= end || *p == '\n')
      break;
    n++;
    while (p < end && !is_space((unsigned char)*p))
      p++;
  }
  return n;
}

static int parse_frames(parser *ps, tn_clip *c, const joint_map *maps,
                        double *vals, double unit, tn_vec3 *sums) {
  const tn_skeleton *s = c->skel;
  const int nch = s->n_channels, nj = s->n_joints;
  const char *p = ps->p, *end = ps->end;
  for (int f = 0; f < c->n_frames; f++) {
    for (;;) { /* blank lines between frames are tolerated */
      while (p < end && is_blank((unsigned char)*p))
        p++;
      if (p < end && *p == '\n') {
        p++;
        ps->line++;
        ps->line_start = p;
        continue;
      }
      break;
    }
    if (p >= end) {
      ps->p = p;
      return fail_at(ps, ps->line, col_of(ps, p), TN_EPARSE,
                     "unexpected end of file in MOTION data: expected %d "
                     "frames, found %d",
                     c->n_frames, f);
    }
    for (int k = 0; k < nch; k++) {
      while (p < end && is_blank((unsigned char)*p))
        p++;
      if (p >= end || *p == '\n') {
        ps->p = p;
        return fail_at(ps, ps->line, col_of(ps, p), TN_EPARSE,
                       "%sexpected %d values on line %d, found %d",
                       p >= end ? "unexpected end of file in MOTION data: "
                                : "",
                       nch, ps->line, k);
      }
      const char *vs = p;
      int ok = parse_number(&p, end, &vals[k]);
      int big = ok && !(fabs(vals[k]) <= MAX_VALUE);
      if (!ok || big) {
        p = vs;
        ps->p = p;
        tok t = {p, 0, ps->line, col_of(ps, p)};
        const char *q = p;
        while (q < end && !is_space((unsigned char)*q))
          q++;
        t.n = (size_t)(q - p);
        char shown[112];
        return fail_at(ps, t.line, t.col, TN_EPARSE,
                       "expected a number (value %d of %d on line %d), "
                       "found %s%s",
                       k + 1, nch, ps->line, tok_show(&t, shown),
                       big ? " (beyond +-1e100)" : "");
      }
    }
    while (p < end && is_blank((unsigned char)*p))
      p++;
    if (p < end && *p != '\n') {
      ps->p = p;
      return fail_at(ps, ps->line, col_of(ps, p), TN_EPARSE,
                     "expected %d values on line %d, found %d", nch, ps->line,
                     nch + count_rest(p, end));
    }
    tn_quat *rot = tn_clip_rot(c, f);
    tn_vec3 *pos = tn_clip_pos(c, f);
    for (int j = 0; j < nj; j++) {
      const tn_joint *jt = &s->joints[j];
      const joint_map *m = &maps[j];
      rot[j] = jt->has_rot ? euler_deg_quat(vals, m) : tn_q_identity();
      if (jt->has_pos) {
        tn_vec3 v = tn_v3(vals[m->pos[0]] * unit, vals[m->pos[1]] * unit,
                          vals[m->pos[2]] * unit);
        pos[j] = v;
        sums[j] = tn_v3_add(sums[j], v);
      } else {
        pos[j] = jt->offset;
      }
    }
  }
  ps->p = p;
  return 0;
}

/* ---- the reader ---------------------------------------------------------- */

/* ---- other formats ------------------------------------------------------- */

/* The first word (after blanks) is HIERARCHY, in any case. */
static int starts_with_hierarchy(const char *p, const char *end) {
  while (p < end && is_space((unsigned char)*p))
    p++;
  static const char kw[] = "HIERARCHY";
  for (size_t i = 0; i < sizeof kw - 1; i++, p++)
    if (p >= end || (*p & ~0x20) != kw[i])
      return 0;
  return 1;
}

/* The line at p (to end) starts with keyword kw, in any case, followed by a
 * blank or the end of the line. */
static int line_kw(const char *p, const char *end, const char *kw) {
  size_t n = strlen(kw);
  if ((size_t)(end - p) < n)
    return 0;
  for (size_t i = 0; i < n; i++) {
    unsigned char a = (unsigned char)p[i], b = (unsigned char)kw[i];
    if (a >= 'A' && a <= 'Z')
      a = (unsigned char)(a + 32);
    if (a != b)
      return 0;
  }
  return p + n == end || is_space((unsigned char)p[n]);
}

/* A line that is one unsigned integer (an AMC frame number). */
static int line_is_count(const char *p, const char *e) {
  const char *q = p;
  while (q < e && is_digit((unsigned char)*q))
    q++;
  if (q == p)
    return 0;
  while (q < e && is_space((unsigned char)*q))
    q++;
  return q == e;
}

/* "name v v ..." with at least one number (an AMC bone line). */
static int line_is_bone(const char *p, const char *e) {
  if (p >= e || !((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z')))
    return 0;
  while (p < e && !is_blank((unsigned char)*p))
    p++;
  int nums = 0;
  for (;;) {
    while (p < e && is_space((unsigned char)*p))
      p++;
    if (p >= e)
      return nums > 0;
    double v;
    const char *q = p;
    if (parse_number(&q, e, &v) != 1 || q == p)
      return 0;
    p = q;
    nums++;
  }
}

const char *tn_bvh_guess_format(const char *buf, size_t len) {
  const unsigned char *b = (const unsigned char *)buf;
  if (!buf)
    return NULL;
  /* C3D: word 1 is the parameter section's 512-byte block number (2 in
   * every file seen) and the key 0x50; that section's header has the key
   * again and its byte 4 names the processor (84 Intel, 85 DEC, 86 MIPS). */
  if (len >= 512 && b[1] == 0x50 && b[0] >= 2) {
    size_t ps = ((size_t)b[0] - 1) * 512;
    if (ps + 4 <= len && b[ps + 3] >= 84 && b[ps + 3] <= 86)
      return "C3D";
  }
  const char *p = buf, *end = buf + (len < 65536 ? len : 65536);
  int asf = 0, amc = 0, lines = 0, prev_count = 0;
  while (p < end && lines < 400) {
    const char *e = memchr(p, '\n', (size_t)(end - p));
    if (!e)
      e = end;
    const char *q = p;
    while (q < e && is_blank((unsigned char)*q))
      q++;
    const char *le = e;
    while (le > q && is_space((unsigned char)le[-1]))
      le--;
    if (q < le && *q != '#') {
      lines++;
      if (line_kw(q, le, ":version") || line_kw(q, le, ":units") ||
          line_kw(q, le, ":root") || line_kw(q, le, ":bonedata") ||
          line_kw(q, le, ":hierarchy"))
        asf = 1;
      else if (line_kw(q, le, ":fully-specified") ||
               line_kw(q, le, ":degrees") || line_kw(q, le, ":radians"))
        amc = 1;
      else if (prev_count && line_is_bone(q, le))
        amc = 1;
      prev_count = line_is_count(q, le);
    }
    p = e + 1;
  }
  return asf ? "ASF" : amc ? "AMC" : NULL;
}

void tn_bvh_read_opts_init(tn_bvh_read_opts *o) {
  memset(o, 0, sizeof *o);
  o->root_mode = TN_BVH_ROOT_AUTO;
}

/* A clip's arrays are filled completely by parse_frames, so they are
 * allocated here without the initialising pass tn_clip_new makes (that pass
 * alone costs a sixth of the parse time on 94_01.bvh). */
static int clip_alloc(tn_clip **out, tn_skeleton *s, int n_frames, double ft) {
  tn_clip *c = tn_calloc(1, sizeof *c);
  if (!c) {
    tn_skeleton_free(s);
    return TN_ENOMEM;
  }
  c->skel = s;
  c->n_frames = n_frames;
  c->frame_time_s = ft;
  size_t n = (size_t)n_frames * (size_t)s->n_joints; /* checked by caller */
  c->rot = tn_malloc(n * sizeof *c->rot);
  c->pos = tn_malloc(n * sizeof *c->pos);
  if (!c->rot || !c->pos) {
    tn_clip_free(c);
    return TN_ENOMEM;
  }
  *out = c;
  return 0;
}

int tn_bvh_read_mem(const char *buf, size_t len, const char *path,
                    const tn_bvh_read_opts *opts, tn_clip **out,
                    tn_bvh_info *info, tn_diag *diag) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!buf && len)
    return TN_EINVAL;
  tn_bvh_read_opts defaults;
  if (!opts) {
    tn_bvh_read_opts_init(&defaults);
    opts = &defaults;
  }
  if (!path)
    path = "";
  int max_joints = opts->max_joints > 0 && opts->max_joints < TN_SKEL_MAX_JOINTS
                       ? opts->max_joints
                       : TN_SKEL_MAX_JOINTS;
  long max_frames =
      opts->max_frames > 0 && opts->max_frames < TN_CLIP_MAX_FRAMES
          ? opts->max_frames
          : TN_CLIP_MAX_FRAMES;
  parser ps = {buf, buf + len, buf, 1, path, diag};
  /* Line numbers are ints; a BVH file near 2 GB is not one anybody has. */
  if (len > (size_t)INT_MAX)
    return fail_at(&ps, 0, 0, TN_ELIMIT, "input is larger than 2 GB");
  if (len >= 3 && memcmp(buf, "\xef\xbb\xbf", 3) == 0) /* UTF-8 BOM */
    ps.p += 3;

  /* Another format is said to be one, not reported as a byte dump of
   * where 'HIERARCHY' was expected. */
  if (!starts_with_hierarchy(ps.p, ps.end)) {
    const char *other = tn_bvh_guess_format(buf, len);
    if (other)
      return fail_at(&ps, 0, 0, TN_ENOTSUP,
                     "not a BVH file (looks like %s; supported: BVH)", other);
  }

  tn_skeleton *s = NULL;
  tn_clip *c = NULL;
  joint_map *maps = NULL;
  double *vals = NULL;
  tn_vec3 *sums = NULL;
  int err = tn_skeleton_new(&s);
  if (err) {
    fail_at(&ps, 0, 0, err, "out of memory");
    return err;
  }
  if ((err = parse_hierarchy(&ps, s, max_joints)))
    goto fail;
  if (s->n_channels == 0) {
    err = fail_at(&ps, ps.line, col_of(&ps, ps.p), TN_EPARSE,
                  "the hierarchy declares no CHANNELS");
    goto fail;
  }
  /* tn_skeleton_finish re-derives what read_channels already checked. */
  if ((err = tn_skeleton_finish(s)) != 0) {
    err = fail_at(&ps, 1, 1, TN_EPARSE, "inconsistent channel lists");
    goto fail;
  }

  tok t = next_word(&ps);
  if (!tok_is(&t, "MOTION")) {
    if (tok_is(&t, "ROOT"))
      err = fail_tok(&ps, &t, TN_EPARSE,
                     "'MOTION' (files with several ROOT hierarchies are not "
                     "supported)");
    else
      err = fail_tok(&ps, &t, TN_EPARSE, "'MOTION'");
    goto fail;
  }
  if (!match_kw(&ps, "Frames:")) {
    t = next_word(&ps);
    err = fail_tok(&ps, &t, TN_EPARSE, "'Frames:'");
    goto fail;
  }
  skip_space(&ps);
  int frames_line = ps.line, frames_col = col_of(&ps, ps.p);
  double fr;
  if ((err = read_number(&ps, &fr, "Frames:")))
    goto fail;
  if (!(fr >= 0) || fr != floor(fr)) {
    err = fail_at(&ps, frames_line, frames_col, TN_EPARSE,
                  "Frames: must be a whole number >= 0, found %g", fr);
    goto fail;
  }
  if (fr > (double)max_frames) {
    err = fail_at(&ps, frames_line, frames_col, TN_ELIMIT,
                  fr < 1e15 ? "Frames: %.0f exceeds the limit of %ld frames"
                            : "Frames: %g exceeds the limit of %ld frames",
                  fr, max_frames);
    goto fail;
  }
  int n_frames = (int)fr;
  skip_space(&ps);
  if (!match_kw(&ps, "Frame")) {
    t = next_word(&ps);
    err = fail_tok(&ps, &t, TN_EPARSE, "'Frame Time:'");
    goto fail;
  }
  skip_blank(&ps);
  if (!match_kw(&ps, "Time:")) {
    t = next_word(&ps);
    err = fail_tok(&ps, &t, TN_EPARSE, "'Time:' after 'Frame'");
    goto fail;
  }
  skip_space(&ps);
  int ft_line = ps.line, ft_col = col_of(&ps, ps.p);
  double ft;
  if ((err = read_number(&ps, &ft, "Frame Time:")))
    goto fail;
  if (!(ft > 0)) {
    err = fail_at(&ps, ft_line, ft_col, TN_EPARSE,
                  "Frame Time must be a positive number of seconds, found %g",
                  ft);
    goto fail;
  }
  if (ft > TN_BVH_MAX_FRAME_TIME_S) {
    err = fail_at(&ps, ft_line, ft_col, TN_EPARSE,
                  "Frame Time %g s is longer than the %g s limit (no capture "
                  "samples that slowly; the header is broken)",
                  ft, TN_BVH_MAX_FRAME_TIME_S);
    goto fail;
  }

  /* Bound everything Frames: would allocate by what the input can hold,
   * before allocating: every value takes at least a digit and a separator,
   * so a file claiming 10^7 frames in a few bytes fails here. Small claims
   * go on to fail at the line where the data end, which says more. */
  size_t remaining = (size_t)(ps.end - ps.p);
  size_t n_values, n_entries, clip_bytes;
  if (tn_mul_size((size_t)n_frames, (size_t)s->n_channels, &n_values) ||
      tn_mul_size((size_t)n_frames, (size_t)s->n_joints, &n_entries) ||
      tn_mul_size(n_entries, sizeof(tn_quat) + sizeof(tn_vec3), &clip_bytes)) {
    err = fail_at(&ps, frames_line, frames_col, TN_ELIMIT,
                  "Frames: %d x %d channels is too large", n_frames,
                  s->n_channels);
    goto fail;
  }
  if (n_values > 0 && n_values - 1 > remaining / 2 &&
      clip_bytes > ((size_t)1 << 20)) {
    err = fail_at(&ps, frames_line, frames_col, TN_EPARSE,
                  "Frames: says %d frames of %d values, but the %zu bytes "
                  "left in the file cannot hold them",
                  n_frames, s->n_channels, remaining);
    goto fail;
  }
  /* A hierarchy of many channel-less joints could still turn few values
   * into much memory; real files need under 4 bytes of clip per input byte. */
  if (clip_bytes / 64 > len + ((size_t)1 << 20)) {
    err = fail_at(&ps, frames_line, frames_col, TN_ELIMIT,
                  "the motion would need %zu MB for a %zu-byte file",
                  clip_bytes >> 20, len);
    goto fail;
  }

  double extent = tn_skeleton_height(s);
  int unit_guessed = !(opts->unit_m > 0) || !isfinite(opts->unit_m);
  double unit = unit_guessed ? guess_unit(extent) : opts->unit_m;
  s->unit_m = unit;
  /* Keep the file-unit offsets for mode detection, then convert. */
  int nj = s->n_joints;
  maps = tn_calloc((size_t)nj, sizeof *maps);
  vals = tn_calloc((size_t)s->n_channels, sizeof *vals);
  sums = tn_calloc((size_t)nj, sizeof *sums);
  if (!maps || !vals || !sums) {
    err = fail_at(&ps, 0, 0, TN_ENOMEM, "out of memory");
    goto fail;
  }
  for (int j = 0; j < nj; j++) {
    tn_joint *jt = &s->joints[j];
    jt->offset = tn_v3_scale(jt->offset, unit);
    int nr = 0;
    for (int k = 0; k < jt->n_channels; k++) {
      int ch = jt->channels[k];
      if (ch >= TN_CH_XROT) {
        maps[j].rot[nr] = jt->first_channel + k;
        maps[j].axes[nr++] = ch - TN_CH_XROT;
      } else {
        maps[j].pos[ch] = jt->first_channel + k;
      }
    }
  }

  err = clip_alloc(&c, s, n_frames, ft);
  s = NULL; /* owned by c now, even on failure */
  if (err) {
    fail_at(&ps, 0, 0, err, "out of memory");
    goto fail;
  }
  /* The data start on the line after Frame Time. */
  skip_blank(&ps);
  if (ps.p < ps.end && *ps.p != '\n' && n_frames > 0) {
    t = next_word(&ps);
    err = fail_tok(&ps, &t, TN_EPARSE, "the end of the 'Frame Time:' line");
    goto fail;
  }
  if ((err = parse_frames(&ps, c, maps, vals, unit, sums)))
    goto fail;

  /* Lines after the last frame: exporters with an off-by-one (Boxing_Toes)
   * write one more data line than Frames: says. Keep Frames: frames, warn. */
  int extra = 0, extra_line = 0;
  for (;;) {
    skip_space(&ps);
    if (ps.p >= ps.end)
      break;
    if (!extra)
      extra_line = ps.line;
    extra++;
    while (ps.p < ps.end && *ps.p != '\n')
      ps.p++;
  }
  if (extra && diag)
    tn_diag_add(diag, TN_DIAG_WARNING, path, extra_line, 1,
                "Frames: says %d but %d more data line(s) follow; they are "
                "ignored",
                n_frames, extra);

  /* Position conventions, now that the means are known. */
  tn_skeleton *cs = c->skel;
  tn_pos_mode root_mode = TN_POS_ADD;
  int root_detected = 0;
  for (int j = 0; j < nj; j++) {
    tn_joint *jt = &cs->joints[j];
    if (!jt->has_pos)
      continue;
    tn_pos_mode mode;
    if (j == 0 && opts->root_mode == TN_BVH_ROOT_ADD) {
      mode = TN_POS_ADD;
    } else if (j == 0 && opts->root_mode == TN_BVH_ROOT_REPLACE) {
      mode = TN_POS_REPLACE;
    } else {
      tn_vec3 mean =
          n_frames > 0 ? tn_v3_scale(sums[j], 1.0 / n_frames) : tn_v3(0, 0, 0);
      mode = detect_mode(mean, jt->offset);
      if (j == 0)
        root_detected = 1;
    }
    jt->pos_mode = mode;
    if (j == 0)
      root_mode = mode;
    if (mode == TN_POS_ADD) {
      for (int f = 0; f < n_frames; f++) {
        tn_vec3 *p = &tn_clip_pos(c, f)[j];
        *p = tn_v3_add(*p, jt->offset);
      }
    }
  }
  if (cs->joints[0].has_pos == 0 && opts->root_mode == TN_BVH_ROOT_REPLACE)
    root_mode = TN_POS_REPLACE;
  if (info) {
    info->root_mode =
        root_mode == TN_POS_REPLACE ? TN_BVH_ROOT_REPLACE : TN_BVH_ROOT_ADD;
    info->root_mode_detected = root_detected;
    info->unit_m = unit;
    info->unit_guessed = unit_guessed;
    info->frames_declared = n_frames;
    info->frame_lines = n_frames + extra;
  }
  tn_free(maps);
  tn_free(vals);
  tn_free(sums);
  *out = c;
  return 0;

fail:
  tn_free(maps);
  tn_free(vals);
  tn_free(sums);
  tn_clip_free(c);
  tn_skeleton_free(s);
  return err;
}

/* "1024 MiB", or bytes when the limit is not a whole number of MiB. */
static void limit_str(size_t cap, char *buf, size_t n) {
  if (cap % ((size_t)1 << 20) == 0)
    snprintf(buf, n, "%zu MiB", cap >> 20);
  else
    snprintf(buf, n, "%zu bytes", cap);
}

/* What kind of non-file an input is, for the refusal; NULL for what is read:
 * regular files, FIFOs, sockets, and a terminal as stdin. */
static const char *unreadable_kind(const struct stat *st, int is_stdin,
                                   int fd) {
  if (S_ISDIR(st->st_mode))
    return "a folder";
  if (S_ISBLK(st->st_mode))
    return "a block device";
  if (S_ISCHR(st->st_mode) && !(is_stdin && fd >= 0 && isatty(fd)))
    return "a character device";
  return NULL;
}

int tn_bvh_read_file(const char *path, const tn_bvh_read_opts *opts,
                     tn_clip **out, tn_bvh_info *info, tn_diag *diag) {
  if (!out || !path)
    return TN_EINVAL;
  *out = NULL;
  size_t cap = opts && opts->max_input_bytes ? opts->max_input_bytes
                                             : TN_BVH_DEFAULT_MAX_INPUT;
  if (cap > TN_BVH_MAX_INPUT)
    cap = TN_BVH_MAX_INPUT;
  char lim[48];
  limit_str(cap, lim, sizeof lim);
  int is_stdin = strcmp(path, "-") == 0;
  struct stat st;
  const char *kind;
  /* Devices are refused before they are opened: /dev/zero never ends, and
   * opening a tape or a serial port has effects of its own. */
  if (!is_stdin && stat(path, &st) == 0 &&
      (kind = unreadable_kind(&st, 0, -1)) != NULL) {
    tn_diag_error(diag, path, 0, 0,
                  "is %s, not a file: BVH input must be a regular file, a "
                  "pipe or '-' (stdin)",
                  kind);
    return TN_EINVAL;
  }
  int fd =
      is_stdin ? STDIN_FILENO : open(path, O_RDONLY | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) {
    int e = errno;
    tn_diag_error(diag, path, 0, 0, "cannot open: %s", strerror(e));
    return e == ENOENT ? TN_ENOENT : TN_EIO;
  }
  int err = 0;
  char *buf = NULL;
  size_t n = 0;
  if (fstat(fd, &st) != 0) {
    tn_diag_error(diag, path, 0, 0, "cannot open: %s", strerror(errno));
    err = TN_EIO;
    goto done;
  }
  if ((kind = unreadable_kind(&st, is_stdin, fd)) != NULL) {
    if (is_stdin)
      tn_diag_error(diag, path, 0, 0,
                    "stdin is %s: BVH input must come from a regular file, a "
                    "pipe or a terminal",
                    kind);
    else
      tn_diag_error(diag, path, 0, 0,
                    "is %s, not a file: BVH input must be a regular file, a "
                    "pipe or '-' (stdin)",
                    kind);
    err = TN_EINVAL;
    goto done;
  }
  if (S_ISREG(st.st_mode) && st.st_size > 0 && (uintmax_t)st.st_size > cap) {
    tn_diag_error(diag, path, 0, 0,
                  "the file is %jd bytes, more than the input limit of %s",
                  (intmax_t)st.st_size, lim);
    err = TN_ELIMIT;
    goto done;
  }
  /* A regular file is read in one piece of its size (it may still grow
   * while being read, hence the loop); a stream grows the buffer. Either
   * way, never more than cap + 1 bytes: the one byte more says "too big". */
  size_t size = S_ISREG(st.st_mode) ? (size_t)st.st_size + 1 : (size_t)1 << 16;
  if (size > cap + 1)
    size = cap + 1;
  buf = tn_malloc(size);
  if (!buf) {
    err = TN_ENOMEM;
    tn_diag_error(diag, path, 0, 0, "out of memory reading the file");
    goto done;
  }
  for (;;) {
    if (n == size) {
      if (n > cap) {
        tn_diag_error(diag, path, 0, 0,
                      "the input is larger than the input limit of %s", lim);
        err = TN_ELIMIT;
        goto done;
      }
      size_t grow = size > (cap + 1) / 2 ? cap + 1 : size * 2;
      char *nb = tn_realloc(buf, grow);
      if (!nb) {
        err = TN_ENOMEM;
        tn_diag_error(diag, path, 0, 0, "out of memory reading the file");
        goto done;
      }
      buf = nb;
      size = grow;
    }
    ssize_t k = read(fd, buf + n, size - n);
    if (k < 0 && errno == EINTR)
      continue;
    if (k < 0) {
      tn_diag_error(diag, path, 0, 0, "read error: %s", strerror(errno));
      err = TN_EIO;
      goto done;
    }
    if (k == 0)
      break;
    n += (size_t)k;
  }
  if (n > cap) {
    tn_diag_error(diag, path, 0, 0,
                  "the input is larger than the input limit of %s", lim);
    err = TN_ELIMIT;
  }
done:
  if (!is_stdin)
    close(fd);
  if (!err)
    err = tn_bvh_read_mem(buf, n, path, opts, out, info, diag);
  tn_free(buf);
  return err;
}

/* ---- the writer ---------------------------------------------------------- */

void tn_bvh_write_opts_init(tn_bvh_write_opts *o) {
  memset(o, 0, sizeof *o);
  o->order = -1;
}

typedef struct wjoint {
  int rot;     /* writes rotation channels */
  int pos;     /* writes position channels */
  int replace; /* position channels are absolute (else added to OFFSET) */
  tn_euler_order order;
  int first_child, next_sibling;
} wjoint;

static const char *const channel_names[6] = {"Xposition", "Yposition",
                                             "Zposition", "Xrotation",
                                             "Yrotation", "Zrotation"};

static void put_indent(FILE *f, int depth) {
  for (int i = 0; i < depth; i++)
    fputc('\t', f);
}

static void write_joint(FILE *f, const tn_skeleton *s, const wjoint *w, int j,
                        int depth, double scale, int prec, int *order,
                        int *n_order) {
  const tn_joint *jt = &s->joints[j];
  order[(*n_order)++] = j;
  put_indent(f, depth);
  if (depth == 0)
    fprintf(f, "ROOT %s\n", jt->name);
  else if (jt->end_site && w[j].first_child < 0)
    fputs("End Site\n", f);
  else
    fprintf(f, "JOINT %s\n", jt->name);
  put_indent(f, depth);
  fputs("{\n", f);
  put_indent(f, depth + 1);
  fprintf(f, "OFFSET %.*g %.*g %.*g\n", prec, jt->offset.x * scale + 0.0, prec,
          jt->offset.y * scale + 0.0, prec, jt->offset.z * scale + 0.0);
  if (!(jt->end_site && w[j].first_child < 0)) {
    int n = (w[j].pos ? 3 : 0) + (w[j].rot ? 3 : 0);
    put_indent(f, depth + 1);
    fprintf(f, "CHANNELS %d", n);
    if (w[j].pos)
      fputs(" Xposition Yposition Zposition", f);
    if (w[j].rot) {
      int ax[3];
      tn_euler_axes(w[j].order, ax);
      for (int k = 0; k < 3; k++)
        fprintf(f, " %s", channel_names[TN_CH_XROT + ax[k]]);
    }
    fputc('\n', f);
  }
  for (int ch = w[j].first_child; ch >= 0; ch = w[ch].next_sibling)
    write_joint(f, s, w, ch, depth + 1, scale, prec, order, n_order);
  put_indent(f, depth);
  fputs("}\n", f);
}

/* A name the reader gives back unchanged: it takes the rest of the line,
 * trims blanks and stops at a blank followed by '{'. */
static int name_writable(const char *n) {
  size_t len = strlen(n);
  if (len == 0 || len > TN_SKEL_MAX_NAME || is_blank((unsigned char)n[0]) ||
      is_blank((unsigned char)n[len - 1]) || n[0] == '{')
    return 0;
  for (size_t i = 0; i < len; i++) {
    unsigned char ch = (unsigned char)n[i];
    if ((ch < 0x20 && ch != '\t') || ch == 0x7f)
      return 0;
    if (ch == '{' && is_blank((unsigned char)n[i - 1]))
      return 0;
  }
  return 1;
}

int tn_bvh_write(const tn_clip *c, const tn_bvh_write_opts *opts, FILE *f) {
  if (!c || !c->skel || !f || c->skel->n_joints <= 0)
    return TN_EINVAL;
  /* What the reader would refuse is not written. */
  if (!(c->frame_time_s > 0) || c->frame_time_s > TN_BVH_MAX_FRAME_TIME_S)
    return TN_EINVAL;
  for (int j = 0; j < c->skel->n_joints; j++)
    if (!c->skel->joints[j].name || (!c->skel->joints[j].end_site &&
                                     !name_writable(c->skel->joints[j].name)))
      return TN_EINVAL;
  tn_bvh_write_opts defaults;
  if (!opts) {
    tn_bvh_write_opts_init(&defaults);
    opts = &defaults;
  }
  const tn_skeleton *s = c->skel;
  const int nj = s->n_joints, nf = c->n_frames;
  double unit =
      opts->unit_m > 0 ? opts->unit_m : (s->unit_m > 0 ? s->unit_m : 1.0);
  double scale = 1.0 / unit;
  int prec =
      opts->precision > 0 ? (opts->precision > 17 ? 17 : opts->precision) : 9;
  wjoint *w = tn_calloc((size_t)nj, sizeof *w);
  int *order = tn_calloc((size_t)nj, sizeof *order);
  double *prev = tn_calloc((size_t)nj * 3, sizeof *prev);
  if (!w || !order || !prev) {
    tn_free(w);
    tn_free(order);
    tn_free(prev);
    return TN_ENOMEM;
  }
  for (int j = 0; j < nj; j++) {
    w[j].first_child = w[j].next_sibling = -1;
  }
  /* Children in index order: link them in reverse. */
  for (int j = nj - 1; j > 0; j--) {
    int p = s->joints[j].parent;
    if (p < 0 || p >= j)
      continue;
    w[j].next_sibling = w[p].first_child;
    w[p].first_child = j;
  }
  for (int j = 0; j < nj; j++) {
    const tn_joint *jt = &s->joints[j];
    int leaf_end = jt->end_site && w[j].first_child < 0;
    /* A joint gets the channels it had, plus any an edit made necessary
     * (a rotation or translation that differs from the rest pose). */
    int rot = jt->has_rot, pos = jt->has_pos;
    double dot = 0;
    for (int fr = 0; fr < nf && !leaf_end; fr++) {
      tn_quat q = tn_clip_rot(c, fr)[j];
      tn_vec3 p = tn_clip_pos(c, fr)[j];
      if (!rot && (q.x != 0 || q.y != 0 || q.z != 0))
        rot = 1;
      if (!pos &&
          (p.x != jt->offset.x || p.y != jt->offset.y || p.z != jt->offset.z))
        pos = 1;
      dot += tn_v3_dot(p, jt->offset);
    }
    w[j].rot = !leaf_end && rot;
    w[j].pos = !leaf_end && pos;
    w[j].order = opts->order >= 0 && opts->order < TN_EULER_ORDER_COUNT
                     ? (tn_euler_order)opts->order
                     : (jt->has_rot ? jt->rot_order : TN_EULER_ZXY);
    /* Choose channel values that the reader's detect_mode classifies as
     * this joint's own mode when it can, and otherwise as the other mode,
     * which then reproduces the same translations. With P = mean(pos).o /
     * |o|^2: absolute values re-read as replace iff P > 0.5, displacements
     * re-read as add iff P <= 1.5. */
    double oo = tn_v3_dot(jt->offset, jt->offset);
    int replace = jt->pos_mode == TN_POS_REPLACE;
    if (oo > 0 && nf > 0) {
      double P = dot / nf / oo;
      replace = replace ? P > 0.5 : P > 1.5;
    }
    w[j].replace = replace;
  }

  fputs("HIERARCHY\n", f);
  int n_order = 0;
  write_joint(f, s, w, 0, 0, scale, prec, order, &n_order);
  /* The shortest decimal that reads back as the same frame time. */
  char ftbuf[40];
  for (int pr = 6; pr <= 17; pr++) {
    snprintf(ftbuf, sizeof ftbuf, "%.*g", pr, c->frame_time_s);
    if (strtod(ftbuf, NULL) == c->frame_time_s)
      break;
  }
  fprintf(f, "MOTION\nFrames: %d\nFrame Time: %s\n", nf, ftbuf);
  for (int fr = 0; fr < nf; fr++) {
    const tn_quat *rot = tn_clip_rot(c, fr);
    const tn_vec3 *pos = tn_clip_pos(c, fr);
    int first = 1;
    for (int k = 0; k < n_order; k++) {
      int j = order[k];
      const tn_joint *jt = &s->joints[j];
      if (w[j].pos) {
        tn_vec3 p = w[j].replace ? pos[j] : tn_v3_sub(pos[j], jt->offset);
        /* + 0.0 turns -0 into 0: "-0" reads fine but diffs badly. */
        fprintf(f, "%s%.*g %.*g %.*g", first ? "" : " ", prec,
                p.x * scale + 0.0, prec, p.y * scale + 0.0, prec,
                p.z * scale + 0.0);
        first = 0;
      }
      if (w[j].rot) {
        double a[3];
        double *pr = &prev[3 * j];
        if (fr == 0)
          tn_euler_from_quat(rot[j], w[j].order, a);
        else
          tn_euler_from_quat_near(rot[j], w[j].order, pr, a);
        memcpy(pr, a, sizeof a);
        fprintf(f, "%s%.*g %.*g %.*g", first ? "" : " ", prec,
                a[0] / TN_DEG + 0.0, prec, a[1] / TN_DEG + 0.0, prec,
                a[2] / TN_DEG + 0.0);
        first = 0;
      }
    }
    fputc('\n', f);
  }
  tn_free(w);
  tn_free(order);
  tn_free(prev);
  if (fflush(f) != 0 || ferror(f))
    return TN_EIO;
  return 0;
}
