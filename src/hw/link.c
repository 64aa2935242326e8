/* The link front end: URI splitting, line-setting arithmetic, backend lookup
 * by scheme, and the tn_link_* wrappers that check arguments, keep counters
 * and run the fault hook. It holds no transport code; that is in
 * link_<scheme>.c. */
#define TN_LOG_TAG "link"
#include "hw/link.h"

#include "core/alloc.h"
#include "core/err.h"

#include <errno.h>
#include <limits.h>
#include <stdarg.h>
#include <stdalign.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define TN_LINK(scheme) extern const tn_link_ops tn_link_##scheme;
#include "hw/links.def"
#undef TN_LINK

static const tn_link_ops *const backends[] = {
#define TN_LINK(scheme) &tn_link_##scheme,
#include "hw/links.def"
#undef TN_LINK
    NULL};

struct tn_link {
  const tn_link_ops *ops;
  tn_line_settings line;
  tn_link_stats stats;
  tn_link_err last;
  tn_link_fault_fn fault;
  void *fault_user;
  const tn_clock *clock;
  tn_ns latency_ns;
  char uri[TN_LINK_URI_MAX + 64];
  alignas(max_align_t) unsigned char priv[];
};

const tn_link_ops *const *tn_link_backends(void) { return backends; }

/* ---- URIs ---------------------------------------------------------------- */

static int copy_part(char *dst, size_t cap, const char *src, size_t n) {
  if (n >= cap)
    return TN_EINVAL;
  memcpy(dst, src, n);
  dst[n] = '\0';
  return 0;
}

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static int why_set(char *why, size_t n, const char *fmt, ...) {
  if (why && n) {
    va_list ap;
    va_start(ap, fmt);
    if (vsnprintf(why, n, fmt, ap) < 0)
      why[0] = '\0';
    va_end(ap);
  }
  return TN_EINVAL;
}

/* The parser behind tn_link_uri_parse, saying why it refused. */
static int uri_split(const char *uri, tn_link_uri *out, char *why, size_t n) {
  memset(out, 0, sizeof *out);
  if (!uri || !*uri)
    return why_set(why, n, "empty URI");
  /* Spaces and control bytes are never part of a port, host or value, and
   * would make the messages that quote a URI unreadable. */
  for (const char *c = uri; *c; c++)
    if ((unsigned char)*c <= ' ' || (unsigned char)*c >= 127)
      return why_set(why, n,
                     "contains a space, control character or non-ASCII byte "
                     "(at byte %zu)",
                     (size_t)(c - uri) + 1);
  const char *colon = strchr(uri, ':');
  if (!colon || colon == uri)
    return why_set(why, n,
                   "no scheme (expected scheme:target[?key=value&...], e.g. "
                   "serial:/dev/ttyACM0)");
  for (const char *p = uri; p < colon; p++)
    if (!((*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9')))
      return why_set(why, n,
                     "scheme '%.*s' must be lower-case letters and digits",
                     (int)(colon - uri > 20 ? 20 : colon - uri), uri);
  if (copy_part(out->scheme, sizeof out->scheme, uri, (size_t)(colon - uri)))
    return why_set(why, n, "scheme longer than %zu characters",
                   sizeof out->scheme - 1);
  const char *target = colon + 1;
  const char *q = strchr(target, '?');
  size_t tlen = q ? (size_t)(q - target) : strlen(target);
  if (copy_part(out->target, sizeof out->target, target, tlen))
    return why_set(why, n, "target longer than %zu characters",
                   sizeof out->target - 1);
  if (!q)
    return 0;
  const char *p = q + 1;
  while (*p) {
    const char *amp = strchr(p, '&');
    size_t len = amp ? (size_t)(amp - p) : strlen(p);
    const char *eq = memchr(p, '=', len);
    if (!eq || eq == p)
      return why_set(why, n,
                     "parameter '%.*s' needs a name and a value "
                     "(key=value)",
                     (int)(len > 40 ? 40 : len), p);
    if (out->n_params == TN_LINK_MAX_PARAMS)
      return why_set(why, n, "more than %d parameters", TN_LINK_MAX_PARAMS);
    tn_link_param *kv = &out->params[out->n_params++];
    if (copy_part(kv->key, sizeof kv->key, p, (size_t)(eq - p)) ||
        copy_part(kv->value, sizeof kv->value, eq + 1,
                  len - (size_t)(eq - p) - 1))
      return why_set(why, n, "parameter '%.*s' is too long",
                     (int)(len > 40 ? 40 : len), p);
    if (!amp)
      break;
    p = amp + 1;
  }
  return 0;
}

int tn_link_uri_parse(const char *uri, tn_link_uri *out) {
  if (!uri || !out)
    return TN_EINVAL;
  return uri_split(uri, out, NULL, 0);
}

const char *tn_link_uri_param(const tn_link_uri *u, const char *key) {
  for (int i = 0; i < u->n_params; i++)
    if (strcmp(u->params[i].key, key) == 0)
      return u->params[i].value;
  return NULL;
}

/* ---- line settings -------------------------------------------------------- */

int tn_line_bits_per_byte(const tn_line_settings *s) {
  return 1 + s->data_bits + (s->parity != TN_PARITY_NONE) + s->stop_bits;
}

tn_ns tn_line_byte_time_ns(const tn_line_settings *s) {
  if (!s || s->baud == 0)
    return 0;
  int64_t bits = tn_line_bits_per_byte(s);
  return (bits * TN_NS_PER_S + s->baud / 2) / s->baud;
}

static int parse_ulong(const char *s, unsigned long lo, unsigned long hi,
                       unsigned long *out) {
  if (!s || *s < '0' || *s > '9')
    return -1;
  errno = 0;
  char *end;
  unsigned long v = strtoul(s, &end, 10);
  if (errno || *end || v < lo || v > hi)
    return -1;
  *out = v;
  return 0;
}

/* tn_line_from_uri, naming the bad value. */
static int line_parse(const tn_link_uri *u, tn_line_settings *s, char *why,
                      size_t n) {
  const char *v;
  unsigned long k;
  if ((v = tn_link_uri_param(u, "baud"))) {
    if (parse_ulong(v, 50, 12000000, &k))
      return why_set(why, n, "bad baud '%.20s' (a whole number 50..12000000)",
                     v);
    s->baud = (uint32_t)k;
  }
  if ((v = tn_link_uri_param(u, "data"))) {
    if (parse_ulong(v, 5, 8, &k))
      return why_set(why, n, "bad data bits '%.20s' (5..8)", v);
    s->data_bits = (uint8_t)k;
  }
  if ((v = tn_link_uri_param(u, "stop"))) {
    if (parse_ulong(v, 1, 2, &k))
      return why_set(why, n, "bad stop bits '%.20s' (1 or 2)", v);
    s->stop_bits = (uint8_t)k;
  }
  if ((v = tn_link_uri_param(u, "parity"))) {
    if (!strcmp(v, "none") || !strcmp(v, "n"))
      s->parity = TN_PARITY_NONE;
    else if (!strcmp(v, "odd") || !strcmp(v, "o"))
      s->parity = TN_PARITY_ODD;
    else if (!strcmp(v, "even") || !strcmp(v, "e"))
      s->parity = TN_PARITY_EVEN;
    else
      return why_set(why, n, "bad parity '%.20s' (none, odd or even)", v);
  }
  return 0;
}

int tn_line_from_uri(const tn_link_uri *u, tn_line_settings *s) {
  return line_parse(u, s, NULL, 0);
}

int tn_link_params_allowed(const tn_link_uri *u, const char *const *keys,
                           char *why, size_t n) {
  for (int i = 0; i < u->n_params; i++) {
    int ok = 0;
    for (int k = 0; keys && keys[k] && !ok; k++)
      ok = strcmp(u->params[i].key, keys[k]) == 0;
    if (ok)
      continue;
    char list[128] = "";
    size_t w = 0;
    for (int k = 0; keys && keys[k] && w < sizeof list; k++) {
      int m = snprintf(list + w, sizeof list - w, "%s, ", keys[k]);
      if (m < 0)
        break;
      w += (size_t)m;
    }
    return why_set(why, n, "unknown parameter '%s' (known: %slatency_ms)",
                   u->params[i].key, list);
  }
  return 0;
}

/* ---- errors --------------------------------------------------------------- */

#if defined(__GNUC__)
__attribute__((format(printf, 4, 0)))
#endif
static void err_vset(tn_link_err *e, int code, int os_errno, const char *fmt,
                     va_list ap) {
  e->code = code;
  e->os_errno = os_errno;
  int n = vsnprintf(e->msg, sizeof e->msg, fmt, ap);
  if (n < 0)
    e->msg[0] = '\0';
  else if (os_errno && (size_t)n < sizeof e->msg)
    snprintf(e->msg + n, sizeof e->msg - (size_t)n, ": %s",
             strerror(os_errno));
}

#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
static int err_set(tn_link_err *e, int code, int os_errno, const char *fmt,
                   ...) {
  if (!e)
    return code;
  va_list ap;
  va_start(ap, fmt);
  err_vset(e, code, os_errno, fmt, ap);
  va_end(ap);
  return code;
}

int tn_link_fail(tn_link *l, int code, int os_errno, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  err_vset(&l->last, code, os_errno, fmt, ap);
  va_end(ap);
  return code;
}

const tn_link_err *tn_link_last_err(const tn_link *l) { return &l->last; }

/* ---- scheme table and checks --------------------------------------------- */

/* Schemes the rig file and the docs name whose backends are not written yet:
 * refused with a message that says so, not as a typo. */
static const char *const planned[] = {"can", "slcan", "hid", NULL};

/* "serial, tcp, usb, null" */
static void known_list(char *buf, size_t cap) {
  size_t k = 0;
  buf[0] = '\0';
  for (int i = 0; backends[i] && k < cap; i++) {
    int n =
        snprintf(buf + k, cap - k, "%s%s", i ? ", " : "", backends[i]->scheme);
    if (n < 0)
      break;
    k += (size_t)n;
  }
}

static int find_backend(const char *scheme, const tn_link_ops **out, char *why,
                        size_t n) {
  *out = NULL;
  for (int i = 0; backends[i]; i++)
    if (strcmp(backends[i]->scheme, scheme) == 0) {
      *out = backends[i];
      return 0;
    }
  char known[96];
  known_list(known, sizeof known);
  for (int i = 0; planned[i]; i++)
    if (strcmp(planned[i], scheme) == 0) {
      why_set(why, n, "link scheme '%s' is not implemented yet (known: %s)",
              scheme, known);
      return TN_ENOTSUP;
    }
#ifndef TN_HAVE_LIBUSB
  if (strcmp(scheme, "usb") == 0) {
    why_set(why, n,
            "link scheme 'usb' is not available: this tendon was built "
            "without libusb (known: %s)",
            known);
    return TN_ENOTSUP;
  }
#endif
  why_set(why, n, "unknown link scheme '%.15s' (known: %s)", scheme, known);
  return TN_ENOTSUP;
}

/* Parameters every link takes, whatever its backend; the link front end
 * handles them and hides them from the backend. */
#define LATENCY_MS_MAX 10000

typedef struct prepared {
  tn_link_uri u;         /* the backend's own parameters only */
  tn_line_settings line; /* defaults, then the URI */
  int have_latency;
  tn_ns latency_ns;
} prepared;

/* Everything tn_link_open does before it touches the OS: the same code for
 * open and for tn_link_uri_check, which is what makes them agree. */
static int prepare(const tn_link_ops *ops, const tn_link_uri *parsed,
                   const tn_line_settings *line_default, prepared *p, char *why,
                   size_t n) {
  memset(p, 0, sizeof *p);
  p->u = *parsed;
  for (int i = 0; i < p->u.n_params; i++)
    for (int k = 0; k < i; k++)
      if (!strcmp(p->u.params[i].key, p->u.params[k].key))
        return why_set(why, n, "parameter '%s' given twice",
                       p->u.params[i].key);
  int w = 0;
  for (int i = 0; i < p->u.n_params; i++) {
    const tn_link_param *kv = &p->u.params[i];
    if (strcmp(kv->key, "latency_ms") != 0) {
      p->u.params[w++] = *kv;
      continue;
    }
    unsigned long ms;
    if (parse_ulong(kv->value, 0, LATENCY_MS_MAX, &ms))
      return why_set(why, n, "bad latency_ms '%.20s' (a whole number 0..%d)",
                     kv->value, LATENCY_MS_MAX);
    p->have_latency = 1;
    p->latency_ns = (tn_ns)ms * TN_NS_PER_MS;
  }
  for (int i = w; i < p->u.n_params; i++)
    memset(&p->u.params[i], 0, sizeof p->u.params[i]);
  p->u.n_params = w;
  p->line = line_default ? *line_default : TN_LINE_DEFAULT;
  if (!(ops->caps & TN_LINK_CAP_LINE) && !tn_link_uri_param(&p->u, "baud"))
    p->line.baud = 0;
  int rc = line_parse(&p->u, &p->line, why, n);
  if (rc < 0)
    return rc;
  if (ops->check) {
    char tmp[160];
    tmp[0] = '\0';
    rc = ops->check(&p->u, &p->line, tmp, sizeof tmp);
    if (rc < 0) {
      why_set(why, n, "%s", tmp[0] ? tmp : tn_strerror(rc));
      return rc;
    }
  }
  return 0;
}

int tn_link_uri_check(const char *uri, const tn_line_settings *line_default,
                      char *why, size_t why_size) {
  char dummy[8];
  if (!why || why_size == 0) {
    why = dummy;
    why_size = sizeof dummy;
  }
  why[0] = '\0';
  tn_link_uri u;
  int rc = uri_split(uri, &u, why, why_size);
  if (rc < 0)
    return rc;
  const tn_link_ops *ops;
  if ((rc = find_backend(u.scheme, &ops, why, why_size)) < 0)
    return rc;
  prepared p;
  return prepare(ops, &u, line_default, &p, why, why_size);
}

/* ---- open / close --------------------------------------------------------- */

static int open_ops(const tn_link_ops *ops, const tn_link_uri *u,
                    const char *uri, const tn_line_settings *line_default,
                    int timeout_ms, tn_link **out, tn_link_err *err) {
  prepared p;
  char why[160];
  int rc = prepare(ops, u, line_default, &p, why, sizeof why);
  if (rc < 0)
    return err_set(err, rc, 0, "%.80s: %s", uri, why);
  if (ops->priv_size > SIZE_MAX - sizeof(tn_link))
    return err_set(err, TN_EOVERFLOW, 0, "backend state too large");
  tn_link *l = tn_calloc(1, sizeof *l + ops->priv_size);
  if (!l)
    return err_set(err, TN_ENOMEM, 0, "out of memory opening '%s'", uri);
  l->ops = ops;
  l->line = p.line;
  l->clock = tn_clock_system();
  snprintf(l->uri, sizeof l->uri, "%s", uri);
  tn_ns deadline =
      tn_clock_now() + (timeout_ms > 0 ? timeout_ms : 2000) * TN_NS_PER_MS;
  rc = ops->open(l, &p.u, &p.line, deadline);
  if (rc < 0) {
    if (err) {
      *err = l->last;
      if (err->code != rc) /* a backend that forgot to say why */
        err_set(err, rc, 0, "open %s: %s", u->target, tn_strerror(rc));
    }
    tn_free(l);
    return rc;
  }
  /* The URI's word wins over what the backend found: the user knows the
   * network or the adapter setting the OS does not show. */
  if (p.have_latency)
    tn_link_latency_set(l, p.latency_ns);
  *out = l;
  return 0;
}

static int parse_for_open(const char *uri, tn_link **out, tn_link_uri *u,
                          tn_link_err *err) {
  if (err)
    memset(err, 0, sizeof *err);
  if (!out)
    return err_set(err, TN_EINVAL, 0, "no output pointer");
  *out = NULL;
  if (!uri)
    return err_set(err, TN_EINVAL, 0, "no link URI");
  char why[160];
  if (uri_split(uri, u, why, sizeof why))
    return err_set(err, TN_EINVAL, 0, "bad link URI '%.80s': %s", uri, why);
  return 0;
}

int tn_link_open_with(const tn_link_ops *ops, const char *uri,
                      const tn_line_settings *line_default, int timeout_ms,
                      tn_link **out, tn_link_err *err) {
  tn_link_uri u;
  int rc = parse_for_open(uri, out, &u, err);
  if (rc < 0)
    return rc;
  if (!ops || !ops->open || !ops->close)
    return err_set(err, TN_EINVAL, 0, "link backend without open/close");
  return open_ops(ops, &u, uri, line_default, timeout_ms, out, err);
}

int tn_link_open(const char *uri, const tn_line_settings *line_default,
                 int timeout_ms, tn_link **out, tn_link_err *err) {
  tn_link_uri u;
  int rc = parse_for_open(uri, out, &u, err);
  if (rc < 0)
    return rc;
  const tn_link_ops *ops;
  char why[160];
  if ((rc = find_backend(u.scheme, &ops, why, sizeof why)) < 0)
    return err_set(err, rc, 0, "%.80s: %s", uri, why);
  return open_ops(ops, &u, uri, line_default, timeout_ms, out, err);
}

void tn_link_close(tn_link *l) {
  if (!l)
    return;
  l->ops->close(l);
  tn_free(l);
}

/* ---- wrappers ------------------------------------------------------------- */

static int count_err(tn_link *l, int rc) {
  if (rc == TN_ETIMEOUT)
    l->stats.timeouts++;
  else if (rc < 0)
    l->stats.errors++;
  return rc;
}

int tn_link_write(tn_link *l, const void *buf, size_t len, tn_ns deadline) {
  if (!l || (!buf && len))
    return TN_EINVAL;
  if (!l->ops->write)
    return TN_ENOTSUP;
  if (l->ops->max_frame && len > l->ops->max_frame)
    return TN_ELIMIT;
  const uint8_t *p = buf;
  uint8_t scratch[TN_LINK_FAULT_MAX];
  if (l->fault) {
    if (len > sizeof scratch)
      return TN_ELIMIT;
    if (len)
      memcpy(scratch, p, len);
    int rc = l->fault(l->fault_user, TN_LINK_OP_WRITE, scratch, &len);
    if (rc < 0)
      return count_err(l, rc);
    p = scratch;
  }
  if (len == 0)
    return 0;
  size_t sent = 0;
  int rc = l->ops->write(l, p, len, &sent, deadline);
  l->stats.bytes_tx += rc < 0 ? sent : len;
  if (rc < 0)
    return count_err(l, rc);
  l->stats.writes++;
  return 0;
}

int tn_link_read(tn_link *l, void *buf, size_t len, tn_ns deadline,
                 tn_ns interbyte_ns) {
  if (!l || !buf || len == 0 || len > INT_MAX)
    return TN_EINVAL;
  if (!l->ops->read)
    return TN_ENOTSUP;
  int rc = l->ops->read(l, buf, len, deadline, interbyte_ns);
  if (rc < 0)
    return count_err(l, rc);
  l->stats.bytes_rx += (uint64_t)rc;
  if (l->fault) {
    size_t n = (size_t)rc;
    int f = l->fault(l->fault_user, TN_LINK_OP_READ, buf, &n);
    if (f < 0)
      return count_err(l, f);
    rc = (int)(n < (size_t)rc ? n : (size_t)rc);
    if (rc == 0)
      return count_err(l, TN_ETIMEOUT);
  }
  l->stats.reads++;
  if ((size_t)rc < len)
    l->stats.partial_reads++;
  return rc;
}

int tn_link_drain(tn_link *l, tn_ns deadline) {
  if (!l)
    return TN_EINVAL;
  return l->ops->drain ? count_err(l, l->ops->drain(l, deadline)) : 0;
}

int tn_link_flush(tn_link *l) {
  if (!l)
    return TN_EINVAL;
  return l->ops->flush ? count_err(l, l->ops->flush(l)) : 0;
}

int tn_link_set_line(tn_link *l, const tn_line_settings *s) {
  if (!l || !s || s->baud < 50 || s->baud > 12000000 || s->data_bits < 5 ||
      s->data_bits > 8 || s->stop_bits < 1 || s->stop_bits > 2)
    return TN_EINVAL;
  if (!l->ops->set_line || !(l->ops->caps & TN_LINK_CAP_LINE))
    return TN_ENOTSUP;
  int rc = l->ops->set_line(l, s);
  if (rc == 0)
    l->line = *s;
  return count_err(l, rc);
}

int tn_link_control(tn_link *l, const tn_link_setup *c, void *data,
                    tn_ns deadline) {
  if (!l || !c || (!data && c->length))
    return TN_EINVAL;
  if (!l->ops->control)
    return TN_ENOTSUP;
  int rc = l->ops->control(l, c, data, deadline);
  if (rc < 0)
    return count_err(l, rc);
  if (c->request_type & 0x80)
    l->stats.bytes_rx += (uint64_t)rc;
  else
    l->stats.bytes_tx += (uint64_t)rc;
  return rc;
}

/* ---- accessors ------------------------------------------------------------ */

const tn_line_settings *tn_link_line(const tn_link *l) { return &l->line; }
tn_ns tn_link_byte_time_ns(const tn_link *l) {
  return tn_line_byte_time_ns(&l->line);
}
const tn_link_ops *tn_link_get_ops(const tn_link *l) { return l->ops; }
const char *tn_link_uri_text(const tn_link *l) { return l->uri; }
void tn_link_stats_get(const tn_link *l, tn_link_stats *out) {
  *out = l->stats;
}
void tn_link_set_fault(tn_link *l, tn_link_fault_fn fn, void *user) {
  l->fault = fn;
  l->fault_user = user;
}
void tn_link_set_clock(tn_link *l, const tn_clock *c) {
  l->clock = c ? c : tn_clock_system();
}
const tn_clock *tn_link_clock(const tn_link *l) { return l->clock; }
tn_ns tn_link_latency_ns(const tn_link *l) { return l->latency_ns; }
void tn_link_latency_set(tn_link *l, tn_ns latency_ns) {
  l->latency_ns = latency_ns > 0 ? latency_ns : 0;
}
tn_ns tn_link_now(const tn_link *l) {
  return l->clock->now(l->clock->user);
}
void *tn_link_priv(tn_link *l) { return l->priv; }
void tn_link_line_set_current(tn_link *l, const tn_line_settings *s) {
  l->line = *s;
}

int tn_deadline_poll_ms(tn_ns deadline) {
  tn_ns left = deadline - tn_clock_now();
  if (left <= 0)
    return 0;
  tn_ns ms = (left + TN_NS_PER_MS - 1) / TN_NS_PER_MS;
  return ms > INT_MAX ? INT_MAX : (int)ms;
}
