/* Fault spec parsing and the reply-side fault filter (see fault.h). Timed
 * faults that change a device's state (overload, stall, brown-out) are fired
 * by emu.c, which knows the device; this file only decides about bytes. */
#include "sim/fault.h"

#include "core/err.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static const char *const kind_names[] = {
    [TN_SIM_FAULT_DROP] = "drop",         [TN_SIM_FAULT_CORRUPT] = "corrupt",
    [TN_SIM_FAULT_LATENCY] = "latency",   [TN_SIM_FAULT_SILENT] = "silent",
    [TN_SIM_FAULT_OVERLOAD] = "overload", [TN_SIM_FAULT_OVERHEAT] = "overheat",
    [TN_SIM_FAULT_STALL] = "stall",       [TN_SIM_FAULT_BROWNOUT] = "brownout",
};
#define N_KINDS ((int)(sizeof kind_names / sizeof kind_names[0]))

const char *tn_sim_fault_kind_name(tn_sim_fault_kind k) {
  return (int)k >= 0 && (int)k < N_KINDS ? kind_names[k] : "unknown";
}

/* A duration "5ms", "2s", "250us", "1.5" (seconds) over [s, e). */
static int parse_dur(const char *s, const char *e, tn_ns *out) {
  char buf[64];
  size_t n = (size_t)(e - s);
  if (n == 0 || n >= sizeof buf)
    return -1;
  memcpy(buf, s, n);
  buf[n] = '\0';
  char *end;
  errno = 0;
  double v = strtod(buf, &end);
  if (end == buf || errno == ERANGE || !isfinite(v) || v < 0)
    return -1;
  double scale = 1e9;
  if (strcmp(end, "ms") == 0)
    scale = 1e6;
  else if (strcmp(end, "us") == 0)
    scale = 1e3;
  else if (strcmp(end, "s") != 0 && *end != '\0')
    return -1;
  if (v * scale > 9e18)
    return -1;
  *out = (tn_ns)llround(v * scale);
  return 0;
}

static int parse_prob(const char *s, double *out) {
  char *end;
  errno = 0;
  double v = strtod(s, &end);
  if (end == s || *end != '\0' || errno == ERANGE || !(v >= 0 && v <= 1))
    return -1;
  *out = v;
  return 0;
}

static int kind_of(const char *s, size_t n) {
  for (int k = 0; k < N_KINDS; k++)
    if (strlen(kind_names[k]) == n && memcmp(kind_names[k], s, n) == 0)
      return k;
  return -1;
}

int tn_sim_fault_parse(const char *spec, tn_sim_fault *out) {
  if (!spec || !out)
    return TN_EPARSE;
  tn_sim_fault f = {.dur_ns = -1, .id = TN_SIM_FAULT_ALL_IDS};
  const char *p = spec;
  /* A leading word that is not a fault kind names the device. */
  size_t w = strcspn(p, ":@");
  if (w > 0 && p[w] == ':' && kind_of(p, w) < 0) {
    if (w >= sizeof f.device)
      return TN_EPARSE;
    memcpy(f.device, p, w);
    f.device[w] = '\0';
    p += w + 1;
    w = strcspn(p, ":@");
  }
  int k = kind_of(p, w);
  if (k < 0)
    return TN_EPARSE;
  f.kind = (tn_sim_fault_kind)k;
  const char *arg = p[w] == ':' ? p + w + 1 : NULL;
  const char *at = strchr(p, '@');
  switch (f.kind) {
  case TN_SIM_FAULT_DROP:
  case TN_SIM_FAULT_CORRUPT:
    if (!arg || at || parse_prob(arg, &f.prob) != 0)
      return TN_EPARSE;
    break;
  case TN_SIM_FAULT_LATENCY:
    if (!arg || at || parse_dur(arg, arg + strlen(arg), &f.delay_ns) != 0)
      return TN_EPARSE;
    break;
  case TN_SIM_FAULT_SILENT: {
    if (!arg || at)
      return TN_EPARSE;
    const char *plus = strchr(arg, '+');
    const char *end = plus ? plus : arg + strlen(arg);
    if (parse_dur(arg, end, &f.at_ns) != 0)
      return TN_EPARSE;
    if (plus && parse_dur(plus + 1, plus + 1 + strlen(plus + 1), &f.dur_ns))
      return TN_EPARSE;
    break;
  }
  case TN_SIM_FAULT_OVERLOAD:
  case TN_SIM_FAULT_OVERHEAT:
  case TN_SIM_FAULT_STALL: {
    if (!arg || !at || at < arg)
      return TN_EPARSE;
    if (at - arg == 1 && arg[0] == '*') {
      f.id = TN_SIM_FAULT_ALL_IDS;
    } else {
      char *end;
      errno = 0;
      long id = strtol(arg, &end, 10);
      if (end == arg || end != at || errno == ERANGE || id < 0 || id > 253)
        return TN_EPARSE;
      f.id = (int)id;
    }
    if (parse_dur(at + 1, at + 1 + strlen(at + 1), &f.at_ns) != 0)
      return TN_EPARSE;
    break;
  }
  case TN_SIM_FAULT_BROWNOUT:
    if (arg || !at || parse_dur(at + 1, at + 1 + strlen(at + 1), &f.at_ns))
      return TN_EPARSE;
    break;
  }
  *out = f;
  return 0;
}

void tn_sim_rng_seed(tn_sim_rng *r, uint64_t seed, const char *name) {
  uint64_t h = UINT64_C(1469598103934665603); /* FNV-1a of the name */
  for (const char *c = name ? name : ""; *c; c++)
    h = (h ^ (uint8_t)*c) * UINT64_C(1099511628211);
  r->s = seed ^ h;
}

uint64_t tn_sim_rng_u64(tn_sim_rng *r) {
  uint64_t z = (r->s += UINT64_C(0x9E3779B97F4A7C15));
  z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
  z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
  return z ^ (z >> 31);
}

double tn_sim_rng_unit(tn_sim_rng *r) {
  return (double)(tn_sim_rng_u64(r) >> 11) * 0x1.0p-53;
}

int tn_sim_fault_filter_reply(const tn_sim_fault *list, int n, tn_sim_rng *r,
                              tn_ns t_rel, uint8_t *buf, size_t len,
                              tn_ns *delay_ns) {
  int dropped = 0;
  for (int i = 0; i < n; i++) {
    const tn_sim_fault *f = &list[i];
    switch (f->kind) {
    case TN_SIM_FAULT_SILENT:
      if (t_rel >= f->at_ns && (f->dur_ns < 0 || t_rel < f->at_ns + f->dur_ns))
        dropped = 1;
      break;
    case TN_SIM_FAULT_DROP:
      /* Draw even when already dropped, so that one fault's decisions do
       * not depend on another's. */
      if (tn_sim_rng_unit(r) < f->prob)
        dropped = 1;
      break;
    case TN_SIM_FAULT_CORRUPT: {
      double u = tn_sim_rng_unit(r);
      uint64_t w = tn_sim_rng_u64(r);
      if (u < f->prob && len > 0)
        buf[(w >> 3) % len] ^= (uint8_t)(1u << (w & 7));
      break;
    }
    case TN_SIM_FAULT_LATENCY:
      *delay_ns += f->delay_ns;
      break;
    case TN_SIM_FAULT_OVERLOAD:
    case TN_SIM_FAULT_OVERHEAT:
    case TN_SIM_FAULT_STALL:
    case TN_SIM_FAULT_BROWNOUT:
      break;
    }
  }
  return dropped;
}
