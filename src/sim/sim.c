/* The simulator front: emulators, their pty endpoints, trace files and the
 * recording thread (see sim.h). The recorder samples every channel at a
 * fixed rate from the same clock the endpoints use; each sample steps the
 * emulator to that instant, so the recording is the model's state, not the
 * last value a client happened to read. */
#include "sim/sim.h"

#include "core/alloc.h"
#include "core/err.h"
#include "sim/endpoint.h"
#include "sim/fault.h"

#include <errno.h>
#include <pthread.h>
#include <stdarg.h>
#include <string.h>
#include <time.h>

typedef struct device {
  tn_emu *emu;
  tn_sim_endpoint *ep;
  FILE *trace;
  char *uri;
} device;

struct tn_sim {
  device *dev;
  int n;
  tn_sim_options opt;
  const tn_clock *clock;
  tn_ns t0;
  tn_sim_record *rec;
  int n_cols;
  int labelled;
  int started, stopping;
  pthread_t rec_thread;
  int rec_running;
  pthread_mutex_t mu;
  pthread_cond_t cv;
};

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static int fail(const tn_sim_options *o, int code, const char *fmt, ...) {
  if (o && o->err_msg && o->err_msg_size) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(o->err_msg, o->err_msg_size, fmt, ap);
    va_end(ap);
  }
  return code;
}

/* Attach fault spec f_i to the devices it names (or to every device that
 * can show it). */
static int attach_fault(tn_sim *s, const tn_sim_options *o, int fi) {
  const char *spec = o->faults[fi];
  tn_sim_fault ft;
  if (!spec || tn_sim_fault_parse(spec, &ft) != 0)
    return fail(o, TN_EPARSE,
                "fault '%s': expected [DEVICE:]KIND[:ARG][@TIME] with KIND "
                "drop, corrupt, latency, silent, overload, overheat, stall "
                "or brownout (docs/simulator.md)",
                spec ? spec : "");
  const char *kind = tn_sim_fault_kind_name(ft.kind);
  int hit = 0, shown = 0;
  const char *why = NULL;
  for (int i = 0; i < s->n; i++) {
    tn_emu *e = s->dev[i].emu;
    if (ft.device[0] && strcmp(ft.device, tn_emu_name(e)) != 0)
      continue;
    hit = 1;
    const char *w = tn_emu_fault_refusal(e, ft.kind);
    if (w) {
      why = w;
      if (ft.device[0])
        return fail(o, TN_ENOTSUP, "fault '%s': device '%s' (%s) cannot show "
                    "%s: %s", spec, tn_emu_name(e), tn_emu_driver(e), kind,
                    w);
      continue;
    }
    int rc = tn_emu_add_fault(e, &ft);
    if (rc != 0)
      return fail(o, rc, "fault '%s': %s", spec, tn_strerror(rc));
    shown = 1;
  }
  if (!hit) {
    char names[512];
    size_t k = 0;
    names[0] = '\0';
    for (int i = 0; i < s->n && k + 2 < sizeof names; i++)
      k += (size_t)snprintf(names + k, sizeof names - k, "%s%s",
                            i ? ", " : "", tn_emu_name(s->dev[i].emu));
    return fail(o, TN_EINVAL, "fault '%s': no device named '%s' (devices: %s)",
                spec, ft.device, names);
  }
  if (!shown)
    return fail(o, TN_ENOTSUP, "fault '%s': no device can show %s: %s", spec,
                kind, why ? why : "");
  return 0;
}

int tn_sim_new(tn_sim **out, const tn_hw_device_config *devs, int n,
               const tn_sim_options *opt, int *err_index) {
  *out = NULL;
  if (n < 1 || !devs)
    return TN_EINVAL;
  tn_sim *s = tn_calloc(1, sizeof *s);
  if (!s)
    return TN_ENOMEM;
  if (opt)
    s->opt = *opt;
  s->clock = s->opt.clock ? s->opt.clock : tn_clock_system();
  s->t0 = s->clock->now(s->clock->user);
  pthread_mutex_init(&s->mu, NULL);
  pthread_condattr_t ca;
  pthread_condattr_init(&ca);
  pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
  pthread_cond_init(&s->cv, &ca);
  pthread_condattr_destroy(&ca);
  s->dev = tn_calloc((size_t)n, sizeof *s->dev);
  int rc = s->dev ? 0 : TN_ENOMEM;
  for (int i = 0; rc == 0 && i < n; i++) {
    const char *nm = devs[i].name ? devs[i].name : devs[i].driver;
    for (int k = 0; k < i; k++)
      if (devs[i].name && devs[k].name && strcmp(devs[i].name, devs[k].name) == 0)
        rc = fail(opt, TN_EINVAL, "device '%s': the name is used twice", nm);
    if (rc == 0 && !tn_emu_supported(devs[i].driver))
      rc = fail(opt, TN_ENOTSUP, "device '%s': no emulator for driver '%s'",
                nm ? nm : "", devs[i].driver ? devs[i].driver : "");
    if (rc == 0) {
      rc = tn_emu_new(&s->dev[i].emu, &devs[i], s->t0);
      if (rc != 0)
        fail(opt, rc, "device '%s' (%s): %s", nm, devs[i].driver,
             rc == TN_EINVAL ? "bad emulator option (logged)"
                             : tn_strerror(rc));
    }
    if (rc != 0) {
      if (err_index)
        *err_index = i;
      break;
    }
    s->n++;
    tn_emu_set_seed(s->dev[i].emu, s->opt.seed);
    s->n_cols += tn_emu_n_channels(s->dev[i].emu);
  }
  for (int f = 0; rc == 0 && f < s->opt.n_faults; f++) {
    rc = attach_fault(s, &s->opt, f);
    if (rc != 0 && err_index)
      *err_index = f;
  }
  if (rc == 0 && s->opt.record_hz > 0) {
    if (s->opt.record_hz > 10000) {
      rc = fail(opt, TN_EINVAL, "record rate %g Hz: at most 10000",
                s->opt.record_hz);
    } else {
      const char **names = tn_calloc((size_t)s->n_cols + 1, sizeof *names);
      if (!names) {
        rc = TN_ENOMEM;
      } else {
        int c = 0;
        for (int i = 0; i < s->n; i++)
          for (int k = 0; k < tn_emu_n_channels(s->dev[i].emu); k++)
            names[c++] = tn_emu_channel_name(s->dev[i].emu, k);
        rc = tn_sim_record_new(&s->rec, s->n_cols, names, NULL);
        tn_free(names);
      }
    }
  }
  if (rc != 0) {
    tn_sim_free(s);
    return rc;
  }
  *out = s;
  return 0;
}

static int find_col(const tn_sim *s, const char *name) {
  int col = 0;
  for (int i = 0; i < s->n; i++)
    for (int j = 0; j < tn_emu_n_channels(s->dev[i].emu); j++, col++)
      if (strcmp(tn_emu_channel_name(s->dev[i].emu, j), name) == 0)
        return col;
  return -1;
}

int tn_sim_set_calib(tn_sim *s, const char *name, tn_sim_calib c) {
  if (!s->rec)
    return TN_ENOENT;
  if (s->started)
    return TN_ESTATE;
  int col = find_col(s, name);
  return col < 0 ? TN_ENOENT : tn_sim_record_set_calib(s->rec, col, c);
}

int tn_sim_set_column(tn_sim *s, const char *name, const char *label,
                      tn_sim_calib c) {
  int rc = tn_sim_set_calib(s, name, c);
  if (rc != 0)
    return rc;
  if (!s->labelled) {
    /* First label: every column not labelled from now on is left out. */
    for (int col = 0; col < s->n_cols; col++)
      if ((rc = tn_sim_record_set_name(s->rec, col, "")) != 0)
        return rc;
    s->labelled = 1;
  }
  return tn_sim_record_set_name(s->rec, find_col(s, name), label);
}

static void *record_main(void *arg) {
  tn_sim *s = arg;
  double *row = tn_calloc((size_t)s->n_cols + 1, sizeof *row);
  if (!row)
    return NULL;
  tn_ns period = (tn_ns)(1e9 / s->opt.record_hz);
  tn_ns next = s->clock->now(s->clock->user);
  pthread_mutex_lock(&s->mu);
  for (;;) {
    int last = s->stopping;
    pthread_mutex_unlock(&s->mu);
    /* A row is the state at the time it is labelled with. The emulators'
     * state cannot be read at a time already past (a command since has
     * moved it on), so a late wake-up (a loaded host) samples now and says
     * so, rather than put a later state at an earlier time; the last row is
     * the state at the moment of the stop. */
    tn_ns now = s->clock->now(s->clock->user);
    tn_ns at = last || now > next ? now : next;
    int c = 0;
    for (int i = 0; i < s->n; i++)
      for (int k = 0; k < tn_emu_n_channels(s->dev[i].emu); k++)
        row[c++] = tn_emu_channel_pos(s->dev[i].emu, k, at);
    tn_sim_record_add(s->rec, tn_ns_to_s(at - s->t0), row);
    pthread_mutex_lock(&s->mu);
    if (last)
      break;
    pthread_mutex_unlock(&s->mu);
    next += period;
    if (next <= at)
      next = at + period; /* missed samples are skipped, not bunched */
    struct timespec ts = {.tv_sec = (time_t)(next / TN_NS_PER_S),
                          .tv_nsec = (long)(next % TN_NS_PER_S)};
    pthread_mutex_lock(&s->mu);
    while (!s->stopping &&
           pthread_cond_timedwait(&s->cv, &s->mu, &ts) != ETIMEDOUT) {
    }
  }
  pthread_mutex_unlock(&s->mu);
  tn_free(row);
  return NULL;
}

int tn_sim_start(tn_sim *s, int *os_errno) {
  if (s->started)
    return TN_ESTATE;
  char path[4096];
  for (int i = 0; i < s->n; i++) {
    device *d = &s->dev[i];
    if (s->opt.trace_dir) {
      snprintf(path, sizeof path, "%s/%s.trace", s->opt.trace_dir,
               tn_emu_name(d->emu));
      d->trace = fopen(path, "w");
      if (!d->trace) {
        if (os_errno)
          *os_errno = errno;
        tn_sim_stop(s);
        return TN_EIO;
      }
      tn_emu_set_trace(d->emu, d->trace);
    }
    int rc = tn_sim_endpoint_open_pty(&d->ep, d->emu, s->clock, os_errno);
    if (rc != 0) {
      tn_sim_stop(s);
      return rc;
    }
    const char *p = tn_sim_endpoint_path(d->ep);
    size_t len = strlen(p) + 64;
    d->uri = tn_malloc(len);
    if (!d->uri) {
      tn_sim_stop(s);
      return TN_ENOMEM;
    }
    snprintf(d->uri, len, "serial:%s?baud=%ld", p, tn_emu_baud(d->emu));
  }
  s->started = 1;
  s->stopping = 0;
  if (s->rec) {
    if (pthread_create(&s->rec_thread, NULL, record_main, s) != 0) {
      tn_sim_stop(s);
      return TN_ENOMEM;
    }
    s->rec_running = 1;
  }
  return 0;
}

void tn_sim_stop(tn_sim *s) {
  if (!s)
    return;
  if (s->rec_running) {
    pthread_mutex_lock(&s->mu);
    s->stopping = 1;
    pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu);
    pthread_join(s->rec_thread, NULL);
    s->rec_running = 0;
  }
  for (int i = 0; i < s->n; i++) {
    device *d = &s->dev[i];
    tn_sim_endpoint_close(d->ep);
    d->ep = NULL;
    if (d->trace) {
      tn_emu_set_trace(d->emu, NULL);
      fclose(d->trace);
      d->trace = NULL;
    }
    tn_free(d->uri);
    d->uri = NULL;
  }
  s->started = 0;
}

void tn_sim_free(tn_sim *s) {
  if (!s)
    return;
  tn_sim_stop(s);
  for (int i = 0; i < s->n; i++)
    tn_emu_free(s->dev[i].emu);
  tn_free(s->dev);
  tn_sim_record_free(s->rec);
  pthread_cond_destroy(&s->cv);
  pthread_mutex_destroy(&s->mu);
  tn_free(s);
}

int tn_sim_n_devices(const tn_sim *s) { return s->n; }

const char *tn_sim_device_name(const tn_sim *s, int i) {
  return i >= 0 && i < s->n ? tn_emu_name(s->dev[i].emu) : NULL;
}

const char *tn_sim_uri(const tn_sim *s, int i) {
  return i >= 0 && i < s->n ? s->dev[i].uri : NULL;
}

tn_emu *tn_sim_emu(tn_sim *s, int i) {
  return i >= 0 && i < s->n ? s->dev[i].emu : NULL;
}

int tn_sim_write_csv(tn_sim *s, FILE *f) {
  if (!s->rec)
    return TN_ESTATE;
  return tn_sim_record_write_csv(s->rec, f);
}
