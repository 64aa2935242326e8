/* The generic half of every emulator: the wire-time model (bytes in and out
 * are timestamped at the configured baud), the reply queue, faults, tracing,
 * channels, their power-on poses and the sampler, and option parsing. The
 * protocol backends (emu_*.c) only parse requests and build replies. This
 * file does no I/O of its own beyond the trace FILE the caller hands in. */
#include "sim/emu_impl.h"

#include "core/alloc.h"
#include "core/err.h"
#include "core/log.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define TN_LOG_TAG "sim.emu"

typedef struct channel {
  int id;
  char name[80];
  tn_sim_servo servo;
  tn_sim_servo_params params;
  int stalled;
  int placed;              /* an option set the power-on pose */
  double pose_lo, pose_hi; /* where a drawn power-on pose may fall */
} channel;

/* Mixed into the seed for power-on poses, so that they and the fault
 * decisions are independent streams ("pose" in ASCII). */
#define POSE_SALT UINT64_C(0x706f7365)

struct tn_emu {
  const tn_emu_ops *ops;
  pthread_mutex_t lock;
  char *name, *driver;
  long baud;
  tn_ns byte_ns;
  tn_ns t0;
  tn_ns rx_wire; /* when the last received byte finished arriving */
  tn_ns tx_busy; /* when the last queued reply byte finishes */
  tn_ns now;     /* latest time seen */
  /* Reply bytes not yet read, each with its arrival time at the host. */
  uint8_t *out;
  tn_ns *out_t;
  size_t out_head, out_len, out_cap;
  channel *ch;
  int n_ch, cap_ch;
  tn_sim_fault *faults;
  unsigned char *fired;
  int n_faults;
  tn_sim_rng rng;
  uint64_t seed;
  int touched; /* a byte or a later time has been seen: poses are final */
  /* The sampler (tn_emu_samples_set). */
  tn_ns smp_period, smp_next;
  int smp_n, smp_cap;
  tn_ns *smp_t;
  double *smp_pos;
  uint8_t *smp_hold;
  FILE *trace;
  void *priv;
  max_align_t priv_area[]; /* the backend's state (ops->priv_size) */
};

static const tn_emu_ops *const backends[] = {
    &tn_emu_maestro_ops, &tn_emu_dynamixel_ops, &tn_emu_ssc32_ops,
    &tn_emu_feetech_ops, &tn_emu_lx16a_ops,
};

static const tn_emu_ops *find_ops(const char *driver) {
  for (size_t i = 0; driver && i < sizeof backends / sizeof backends[0]; i++)
    if (strcmp(backends[i]->driver, driver) == 0)
      return backends[i];
  return NULL;
}

int tn_emu_supported(const char *driver) { return find_ops(driver) != NULL; }

static long baud_from_uri(const char *uri) {
  const char *q = uri ? strstr(uri, "baud=") : NULL;
  if (!q)
    return 0;
  char *end;
  errno = 0;
  long v = strtol(q + 5, &end, 10);
  return end != q + 5 && errno == 0 && v > 0 ? v : 0;
}

/* Every shaft no option placed goes to a pose drawn from the seed. One
 * draw per channel whether or not it is used, so placing one channel does
 * not move the others. */
static void draw_poses(tn_emu *e) {
  tn_sim_rng r;
  tn_sim_rng_seed(&r, e->seed ^ POSE_SALT, e->name);
  for (int i = 0; i < e->n_ch; i++) {
    channel *c = &e->ch[i];
    double u = tn_sim_rng_unit(&r);
    if (c->placed)
      continue;
    double pos = round(c->pose_lo + u * (c->pose_hi - c->pose_lo));
    tn_sim_servo_place(&c->servo, pos);
    c->params.initial = c->servo.pos;
  }
}

/* pose_range: "lo:hi,lo:hi,..." per channel in channel order. */
static int opt_pose_range(tn_emu *e, const tn_hw_device_config *cfg) {
  const char *v = tn_hw_config_option(cfg, "pose_range");
  if (!v)
    return 0;
  const char *s = v;
  for (int i = 0; *s; i++) {
    if (i >= e->n_ch)
      goto bad;
    if (*s != ',') {
      char *end;
      errno = 0;
      double lo = strtod(s, &end);
      if (end == s || *end != ':' || errno == ERANGE || !isfinite(lo))
        goto bad;
      s = end + 1;
      double hi = strtod(s, &end);
      if (end == s || (*end && *end != ',') || errno == ERANGE ||
          !isfinite(hi) || lo > hi)
        goto bad;
      s = end;
      /* Clamped into the end stops: a rig range past them (a multi-turn
       * setting) still gives a pose the shaft can have. */
      channel *c = &e->ch[i];
      c->pose_lo = fmin(fmax(lo, c->params.min), c->params.max);
      c->pose_hi = fmin(fmax(hi, c->params.min), c->params.max);
    }
    if (*s == ',')
      s++;
  }
  return 0;
bad:
  TN_LOGE("%s: option pose_range: expected lo:hi per channel (at most %d, "
          "inside the device's range), got '%s'",
          e->name, e->n_ch, v);
  return TN_EINVAL;
}

int tn_emu_new(tn_emu **out, const tn_hw_device_config *cfg, tn_ns t0) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!cfg || !cfg->driver)
    return TN_EINVAL;
  const tn_emu_ops *ops = find_ops(cfg->driver);
  if (!ops)
    return TN_ENOTSUP;
  size_t units = (ops->priv_size + sizeof(max_align_t) - 1) /
                 sizeof(max_align_t);
  tn_emu *e = tn_calloc(1, sizeof *e + units * sizeof(max_align_t));
  if (!e)
    return TN_ENOMEM;
  e->ops = ops;
  e->priv = e->priv_area;
  e->name = tn_strdup(cfg->name ? cfg->name : cfg->driver);
  e->driver = tn_strdup(cfg->driver);
  if (!e->name || !e->driver || pthread_mutex_init(&e->lock, NULL) != 0) {
    tn_free(e->name);
    tn_free(e->driver);
    tn_free(e);
    return TN_ENOMEM;
  }
  e->t0 = e->rx_wire = e->tx_busy = e->now = t0;
  tn_sim_rng_seed(&e->rng, 0, e->name);
  long baud = baud_from_uri(cfg->uri);
  int rc = tn_emu_opt_long(cfg, "baud", baud ? baud : ops->default_baud, 300,
                           100000000, &e->baud);
  if (rc == 0) {
    /* 8N1: start bit, 8 data bits, stop bit. */
    e->byte_ns = (tn_ns)(10 * TN_NS_PER_S / e->baud);
    rc = ops->init(e, cfg);
  }
  if (rc == 0)
    rc = opt_pose_range(e, cfg);
  if (rc == 0)
    draw_poses(e);
  if (rc != 0) {
    tn_emu_free(e);
    return rc;
  }
  *out = e;
  return 0;
}

void tn_emu_free(tn_emu *e) {
  if (!e)
    return;
  pthread_mutex_destroy(&e->lock);
  tn_free(e->out);
  tn_free(e->out_t);
  tn_free(e->ch);
  tn_free(e->faults);
  tn_free(e->fired);
  tn_free(e->smp_t);
  tn_free(e->smp_pos);
  tn_free(e->smp_hold);
  tn_free(e->name);
  tn_free(e->driver);
  tn_free(e);
}

void tn_emu_set_seed(tn_emu *e, uint64_t seed) {
  pthread_mutex_lock(&e->lock);
  tn_sim_rng_seed(&e->rng, seed, e->name);
  e->seed = seed;
  if (!e->touched)
    draw_poses(e);
  pthread_mutex_unlock(&e->lock);
}

const char *tn_emu_fault_refusal(const tn_emu *e, tn_sim_fault_kind k) {
  if ((unsigned)k < 32 && (e->ops->no_faults & (1u << k)))
    return e->ops->no_faults_why ? e->ops->no_faults_why
                                 : "the device cannot show it";
  return NULL;
}

int tn_emu_add_fault(tn_emu *e, const tn_sim_fault *f) {
  if (f->device[0] && strcmp(f->device, e->name) != 0)
    return 0;
  const char *why = tn_emu_fault_refusal(e, f->kind);
  if (why) {
    TN_LOGE("%s (%s): no %s fault: %s", e->name, e->driver,
            tn_sim_fault_kind_name(f->kind), why);
    return TN_ENOTSUP;
  }
  pthread_mutex_lock(&e->lock);
  int rc = 0;
  tn_sim_fault *nf =
      tn_reallocarray(e->faults, (size_t)e->n_faults + 1, sizeof *nf);
  if (nf)
    e->faults = nf;
  unsigned char *nfi = nf ? tn_realloc(e->fired, (size_t)e->n_faults + 1)
                          : NULL;
  if (nfi)
    e->fired = nfi;
  if (!nf || !nfi) {
    rc = TN_ENOMEM;
  } else {
    e->faults[e->n_faults] = *f;
    e->fired[e->n_faults] = 0;
    e->n_faults++;
  }
  pthread_mutex_unlock(&e->lock);
  return rc;
}

void tn_emu_set_trace(tn_emu *e, FILE *f) {
  pthread_mutex_lock(&e->lock);
  e->trace = f;
  pthread_mutex_unlock(&e->lock);
}

static void trace(tn_emu *e, tn_ns t, char dir, const uint8_t *d, size_t n) {
  if (!e->trace || n == 0)
    return;
  tn_ns rel = t - e->t0;
  fprintf(e->trace, "%lld.%06lld %c", (long long)(rel / TN_NS_PER_S),
          (long long)(rel % TN_NS_PER_S / 1000), dir);
  for (size_t i = 0; i < n; i++)
    fprintf(e->trace, " %02X", d[i]);
  fputc('\n', e->trace);
}

static int is_timed(tn_sim_fault_kind k) {
  switch (k) {
  case TN_SIM_FAULT_OVERLOAD:
  case TN_SIM_FAULT_OVERHEAT:
  case TN_SIM_FAULT_STALL:
  case TN_SIM_FAULT_BROWNOUT:
    return 1;
  case TN_SIM_FAULT_DROP:
  case TN_SIM_FAULT_CORRUPT:
  case TN_SIM_FAULT_LATENCY:
  case TN_SIM_FAULT_SILENT:
    return 0;
  }
  return 0;
}

static void take_sample(tn_emu *e, tn_ns ts) {
  if (e->smp_n == e->smp_cap) {
    int cap = e->smp_cap ? e->smp_cap * 2 : 1024;
    if (cap > TN_EMU_MAX_SAMPLES)
      cap = TN_EMU_MAX_SAMPLES;
    size_t cells = (size_t)cap * (size_t)(e->n_ch ? e->n_ch : 1);
    tn_ns *nt = e->smp_n < cap ? tn_reallocarray(e->smp_t, (size_t)cap,
                                                 sizeof *nt)
                               : NULL;
    if (nt)
      e->smp_t = nt;
    double *np = nt ? tn_reallocarray(e->smp_pos, cells, sizeof *np) : NULL;
    if (np)
      e->smp_pos = np;
    uint8_t *nh = np ? tn_realloc(e->smp_hold, cells) : NULL;
    if (nh)
      e->smp_hold = nh;
    if (!nh) {
      e->smp_period = 0; /* full, or out of memory: stop sampling */
      return;
    }
    e->smp_cap = cap;
  }
  size_t base = (size_t)e->smp_n * (size_t)e->n_ch;
  for (int i = 0; i < e->n_ch; i++) {
    tn_sim_servo_step(&e->ch[i].servo, ts);
    e->smp_pos[base + (size_t)i] = e->ch[i].servo.pos;
    e->smp_hold[base + (size_t)i] = (uint8_t)e->ch[i].servo.enabled;
  }
  e->smp_t[e->smp_n++] = ts;
  e->smp_next += e->smp_period;
}

/* Bring the device to time t: timed faults and samples due by then, each at
 * its own time and in time order, with the backend's housekeeping (PWM
 * frames, watchdogs) run up to each of them first. */
static void advance(tn_emu *e, tn_ns t) {
  if (t > e->t0)
    e->touched = 1;
  for (;;) {
    int best = -1;
    for (int i = 0; i < e->n_faults; i++)
      if (!e->fired[i] && is_timed(e->faults[i].kind) &&
          e->t0 + e->faults[i].at_ns <= t &&
          (best < 0 || e->faults[i].at_ns < e->faults[best].at_ns))
        best = i;
    tn_ns tf = best >= 0 ? e->t0 + e->faults[best].at_ns : INT64_MAX;
    tn_ns ts = e->smp_period > 0 && e->smp_next <= t ? e->smp_next
                                                      : INT64_MAX;
    if (best < 0 && ts == INT64_MAX)
      break;
    if (ts < tf) {
      if (e->ops->tick)
        e->ops->tick(e, ts);
      take_sample(e, ts);
      continue;
    }
    const tn_sim_fault *f = &e->faults[best];
    e->fired[best] = 1;
    if (e->ops->tick)
      e->ops->tick(e, tf);
    if (f->kind == TN_SIM_FAULT_STALL) {
      for (int i = 0; i < e->n_ch; i++)
        if (f->id == TN_SIM_FAULT_ALL_IDS || f->id == e->ch[i].id) {
          e->ch[i].stalled = 1;
          tn_sim_servo_set_stalled(&e->ch[i].servo, tf, 1);
        }
    }
    e->ops->event(e, f, tf);
  }
  if (e->ops->tick)
    e->ops->tick(e, t);
  if (t > e->now)
    e->now = t;
}

int tn_emu_write(tn_emu *e, const uint8_t *data, size_t n, tn_ns t) {
  if (!e || (!data && n))
    return TN_EINVAL;
  pthread_mutex_lock(&e->lock);
  if (n)
    e->touched = 1;
  tn_ns start = t > e->rx_wire ? t : e->rx_wire;
  trace(e, start, '>', data, n);
  for (size_t i = 0; i < n; i++) {
    tn_ns tb = (t > e->rx_wire ? t : e->rx_wire) + e->byte_ns;
    e->rx_wire = tb;
    advance(e, tb);
    e->ops->rx_byte(e, data[i], tb);
  }
  pthread_mutex_unlock(&e->lock);
  return 0;
}

size_t tn_emu_read(tn_emu *e, uint8_t *buf, size_t cap, tn_ns now) {
  pthread_mutex_lock(&e->lock);
  advance(e, now);
  size_t k = 0;
  while (k < cap && e->out_head < e->out_len &&
         e->out_t[e->out_head] <= now)
    buf[k++] = e->out[e->out_head++];
  if (e->out_head == e->out_len)
    e->out_head = e->out_len = 0;
  pthread_mutex_unlock(&e->lock);
  return k;
}

tn_ns tn_emu_next_ready(tn_emu *e) {
  pthread_mutex_lock(&e->lock);
  tn_ns t = e->out_head < e->out_len ? e->out_t[e->out_head] : -1;
  pthread_mutex_unlock(&e->lock);
  return t;
}

void tn_emu_step(tn_emu *e, tn_ns t) {
  pthread_mutex_lock(&e->lock);
  advance(e, t);
  for (int i = 0; i < e->n_ch; i++)
    tn_sim_servo_step(&e->ch[i].servo, t);
  pthread_mutex_unlock(&e->lock);
}

const char *tn_emu_name(const tn_emu *e) { return e->name; }
const char *tn_emu_driver(const tn_emu *e) { return e->driver; }
long tn_emu_baud(const tn_emu *e) { return e->baud; }
int tn_emu_n_channels(const tn_emu *e) { return e->n_ch; }

const char *tn_emu_channel_name(const tn_emu *e, int i) {
  return i >= 0 && i < e->n_ch ? e->ch[i].name : NULL;
}

int tn_emu_channel_id(const tn_emu *e, int i) {
  return i >= 0 && i < e->n_ch ? e->ch[i].id : -1;
}

double tn_emu_channel_pos(tn_emu *e, int i, tn_ns t) {
  pthread_mutex_lock(&e->lock);
  double v = 0;
  if (i >= 0 && i < e->n_ch) {
    advance(e, t);
    tn_sim_servo_step(&e->ch[i].servo, t);
    v = e->ch[i].servo.pos;
  }
  pthread_mutex_unlock(&e->lock);
  return v;
}

int tn_emu_channel_holding(tn_emu *e, int i, tn_ns t) {
  tn_emu_channel_state st;
  return tn_emu_channel_state_get(e, i, t, &st) == 0 ? st.holding : -1;
}

int tn_emu_channel_state_get(tn_emu *e, int i, tn_ns t,
                             tn_emu_channel_state *out) {
  if (!e || i < 0 || i >= e->n_ch || !out)
    return TN_EINVAL;
  pthread_mutex_lock(&e->lock);
  advance(e, t);
  channel *c = &e->ch[i];
  tn_sim_servo_step(&c->servo, t);
  *out = (tn_emu_channel_state){
      .pos = c->servo.pos,
      .vel = c->servo.vel,
      .goal = c->servo.apply_at >= 0 ? c->servo.commanded : c->servo.goal,
      .initial = c->params.initial,
      .holding = c->servo.enabled,
      .stalled = c->stalled,
      .moving = tn_sim_servo_moving(&c->servo) && !c->stalled};
  pthread_mutex_unlock(&e->lock);
  return 0;
}

int tn_emu_samples_set(tn_emu *e, tn_ns period_ns) {
  if (!e || (period_ns != 0 && period_ns < TN_NS_PER_US))
    return TN_EINVAL;
  pthread_mutex_lock(&e->lock);
  e->smp_period = period_ns;
  if (period_ns > 0) {
    /* On the emulator's own grid from t0, from now on. */
    tn_ns k = (e->now - e->t0 + period_ns - 1) / period_ns;
    e->smp_next = e->t0 + k * period_ns;
    if (e->smp_n >= TN_EMU_MAX_SAMPLES)
      e->smp_period = 0;
  }
  pthread_mutex_unlock(&e->lock);
  return 0;
}

int tn_emu_samples_n(tn_emu *e) {
  pthread_mutex_lock(&e->lock);
  int n = e->smp_n;
  pthread_mutex_unlock(&e->lock);
  return n;
}

int tn_emu_sample_get(tn_emu *e, int k, tn_ns *t, double *pos,
                      uint8_t *holding) {
  pthread_mutex_lock(&e->lock);
  int rc = TN_EINVAL;
  if (k >= 0 && k < e->smp_n) {
    size_t base = (size_t)k * (size_t)e->n_ch;
    if (t)
      *t = e->smp_t[k];
    for (int i = 0; i < e->n_ch; i++) {
      if (pos)
        pos[i] = e->smp_pos[base + (size_t)i];
      if (holding)
        holding[i] = e->smp_hold[base + (size_t)i];
    }
    rc = 0;
  }
  pthread_mutex_unlock(&e->lock);
  return rc;
}

/* --- for the backends ---------------------------------------------------- */

void *tn_emu_priv(tn_emu *e) { return e->priv; }
tn_ns tn_emu_t0(const tn_emu *e) { return e->t0; }
tn_ns tn_emu_byte_ns(const tn_emu *e) { return e->byte_ns; }

tn_ns tn_emu_reply(tn_emu *e, tn_ns t, tn_ns delay_ns, const uint8_t *d,
                   size_t n) {
  uint8_t tmp[1024];
  if (n == 0 || n > sizeof tmp)
    return t; /* no protocol here replies with more than a few hundred bytes */
  memcpy(tmp, d, n);
  tn_ns delay = delay_ns;
  tn_ns start0 = t + delay;
  if (start0 < e->tx_busy)
    start0 = e->tx_busy;
  /* A reply asked for while earlier replies are still on the wire (the
   * next servo of a Sync Read, answering after the one before it) follows
   * them: a latency fault delays the burst once, as a slow transport
   * would, not once more for every servo in it. */
  int chained = t <= e->tx_busy;
  if (tn_sim_fault_filter_reply(e->faults, e->n_faults, &e->rng,
                                start0 - e->t0, tmp, n, &delay))
    return start0 + (tn_ns)n * e->byte_ns;
  if (chained)
    delay = delay_ns;
  tn_ns start = t + delay;
  if (start < e->tx_busy)
    start = e->tx_busy;
  tn_ns end = start + (tn_ns)n * e->byte_ns;
  if (e->out_len + n > e->out_cap) {
    size_t cap = e->out_cap ? e->out_cap : 256;
    while (cap < e->out_len + n)
      cap *= 2;
    uint8_t *nb = tn_realloc(e->out, cap);
    if (!nb)
      return end;
    e->out = nb;
    tn_ns *nt = tn_reallocarray(e->out_t, cap, sizeof *nt);
    if (!nt)
      return end;
    e->out_t = nt;
    e->out_cap = cap;
  }
  trace(e, start, '<', tmp, n);
  for (size_t i = 0; i < n; i++) {
    e->out[e->out_len] = tmp[i];
    e->out_t[e->out_len] = start + (tn_ns)(i + 1) * e->byte_ns;
    e->out_len++;
  }
  e->tx_busy = end;
  return end;
}

int tn_emu_ff_feed(tn_emu_ff_parser *p, uint8_t b) {
  if (p->n < 2) {
    if (b == 0xFF)
      p->buf[p->n++] = b;
    else
      p->n = 0;
    return 0;
  }
  if (p->n == 2 && b == 0xFF)
    return 0; /* FF FF FF: still in the header */
  p->buf[p->n++] = b;
  if (p->n < 4)
    return 0;
  int len = p->buf[3];
  if (len < 2) {
    p->n = 0;
    return 0;
  }
  if (p->n < 4 + len)
    return 0;
  unsigned sum = 0;
  for (int i = 2; i < 3 + len; i++)
    sum += p->buf[i];
  return (uint8_t)~sum == p->buf[3 + len] ? 1 : -1;
}

size_t tn_emu_ff_build(uint8_t *out, uint8_t id, uint8_t code,
                       const uint8_t *params, size_t n) {
  out[0] = out[1] = 0xFF;
  out[2] = id;
  out[3] = (uint8_t)(n + 2);
  out[4] = code;
  unsigned sum = (unsigned)id + out[3] + code;
  for (size_t i = 0; i < n; i++) {
    out[5 + i] = params[i];
    sum += params[i];
  }
  out[5 + n] = (uint8_t)~sum;
  return n + 6;
}

int tn_emu_add_channel(tn_emu *e, int id, const tn_sim_servo_params *p) {
  if (e->n_ch == e->cap_ch) {
    int cap = e->cap_ch ? e->cap_ch * 2 : 8;
    channel *nc = tn_reallocarray(e->ch, (size_t)cap, sizeof *nc);
    if (!nc)
      return TN_ENOMEM;
    e->ch = nc;
    e->cap_ch = cap;
  }
  channel *c = &e->ch[e->n_ch];
  memset(c, 0, sizeof *c);
  c->id = id;
  c->params = *p;
  c->placed = !isnan(p->initial);
  if (!c->placed) /* drawn once init is done (draw_poses) */
    c->params.initial = 0.5 * (p->min + p->max);
  c->pose_lo = p->min;
  c->pose_hi = p->max;
  snprintf(c->name, sizeof c->name, "%s.%d", e->name, id);
  int rc = tn_sim_servo_init(&c->servo, &c->params, e->now);
  if (rc != 0)
    return rc;
  return e->n_ch++;
}

void tn_emu_pose_range_set(tn_emu *e, int i, double lo, double hi) {
  if (i < 0 || i >= e->n_ch)
    return;
  channel *c = &e->ch[i];
  if (lo <= hi) {
    c->pose_lo = fmin(fmax(lo, c->params.min), c->params.max);
    c->pose_hi = fmin(fmax(hi, c->params.min), c->params.max);
  }
}

int tn_emu_find_id(const tn_emu *e, int id) {
  for (int i = 0; i < e->n_ch; i++)
    if (e->ch[i].id == id)
      return i;
  return -1;
}

tn_sim_servo *tn_emu_servo(tn_emu *e, int i, tn_ns t) {
  tn_sim_servo_step(&e->ch[i].servo, t);
  return &e->ch[i].servo;
}

void tn_emu_reset_servos(tn_emu *e, tn_ns t) {
  for (int i = 0; i < e->n_ch; i++) {
    tn_sim_servo *s = &e->ch[i].servo;
    tn_sim_servo_step(s, t);
    double pos = s->pos;
    /* Power loss resets the electronics, not the shaft: it stays where it
     * was, now limp, with the power-on limits. */
    tn_sim_servo_params p = e->ch[i].params;
    p.initial = pos;
    tn_sim_servo_init(s, &p, t);
    s->stalled = e->ch[i].stalled;
  }
}

int tn_emu_stalled(const tn_emu *e, int i) {
  return i >= 0 && i < e->n_ch && e->ch[i].stalled;
}

int tn_emu_opt_long(const tn_hw_device_config *c, const char *key, long def,
                    long lo, long hi, long *out) {
  const char *v = tn_hw_config_option(c, key);
  if (!v) {
    *out = def;
    return 0;
  }
  char *end;
  errno = 0;
  long x = strtol(v, &end, 0);
  if (end == v || *end != '\0' || errno == ERANGE || x < lo || x > hi) {
    TN_LOGE("%s: option %s: expected an integer in %ld..%ld, got '%s'",
            c->name ? c->name : c->driver, key, lo, hi, v);
    return TN_EINVAL;
  }
  *out = x;
  return 0;
}

int tn_emu_opt_double(const tn_hw_device_config *c, const char *key,
                      double def, double *out) {
  const char *v = tn_hw_config_option(c, key);
  if (!v) {
    *out = def;
    return 0;
  }
  char *end;
  errno = 0;
  double x = strtod(v, &end);
  if (end == v || *end != '\0' || errno == ERANGE || !(fabs(x) < 1e12)) {
    TN_LOGE("%s: option %s: expected a number, got '%s'",
            c->name ? c->name : c->driver, key, v);
    return TN_EINVAL;
  }
  *out = x;
  return 0;
}

int tn_emu_opt_ids(const tn_hw_device_config *c, const char *def, int lo,
                   int hi, int *ids, int cap, int *n) {
  const char *v = tn_hw_config_option(c, "ids");
  const char *s = v ? v : def;
  *n = 0;
  while (*s) {
    char *end;
    errno = 0;
    long a = strtol(s, &end, 10), b;
    if (end == s || errno)
      goto bad;
    b = a;
    s = end;
    if (*s == '-') {
      s++;
      b = strtol(s, &end, 10);
      if (end == s || errno)
        goto bad;
      s = end;
    }
    if (a < lo || b > hi || a > b)
      goto bad;
    for (long k = a; k <= b; k++) {
      for (int j = 0; j < *n; j++)
        if (ids[j] == k)
          goto bad;
      if (*n == cap)
        goto bad;
      ids[(*n)++] = (int)k;
    }
    if (*s == ',')
      s++;
    else if (*s)
      goto bad;
  }
  if (*n == 0)
    goto bad;
  return 0;
bad:
  TN_LOGE("%s: option ids: expected a list like 1-6,9 of distinct ids in "
          "%d..%d, got '%s'",
          c->name ? c->name : c->driver, lo, hi, v ? v : def);
  return TN_EINVAL;
}

int tn_emu_opt_servo(const tn_hw_device_config *c, tn_sim_servo_params *p) {
  double tau_ms;
  int rc = tn_emu_opt_double(c, "max_vel", p->max_vel, &p->max_vel);
  if (rc == 0)
    rc = tn_emu_opt_double(c, "max_acc", p->max_acc, &p->max_acc);
  if (rc == 0)
    rc = tn_emu_opt_double(c, "tau_ms", p->tau_s * 1e3, &tau_ms);
  if (rc == 0) {
    p->tau_s = tau_ms * 1e-3;
    rc = tn_emu_opt_double(c, "deadband", p->deadband, &p->deadband);
  }
  return rc;
}

tn_ns tn_emu_opt_delay(const tn_hw_device_config *c, tn_ns def_ns) {
  double us;
  if (tn_emu_opt_double(c, "return_delay_us", (double)def_ns / 1e3, &us) != 0 ||
      us < 0)
    return def_ns;
  return (tn_ns)(us * 1e3);
}
