/* The virtual-time bridge (see cli_vsim.h): a tn_link backend whose far end
 * is a tn_emu in this process and whose clock is a tn_clock_manual that
 * only moves when a reader waits. The emulators and their faults come from
 * tn_sim_new (never started: no ptys, no threads), so fault specs and their
 * errors are the simulator's own. */
#include "cli/cli_vsim.h"

#include "core/alloc.h"
#include "core/err.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

struct tn_cli_vsim {
  tn_clock_manual clk;
  tn_sim *sim;
  FILE **trace; /* per device, NULL when not tracing */
  int n;
  tn_ns last_deadline;
  int last_read;
};

typedef struct vlink {
  tn_cli_vsim *vs;
  tn_emu *emu;
} vlink;

/* The link's far end is set by tn_cli_vsim_link_open right after open
 * (tn_link_open_with has no way to pass it in). */
static int vl_open(tn_link *l, const tn_link_uri *uri,
                   const tn_line_settings *line, tn_ns deadline) {
  (void)l, (void)uri, (void)line, (void)deadline;
  return 0;
}

static void vl_close(tn_link *l) { (void)l; }

static int vl_write(tn_link *l, const uint8_t *buf, size_t len, size_t *sent,
                    tn_ns deadline) {
  (void)deadline;
  vlink *p = tn_link_priv(l);
  int rc = tn_emu_write(p->emu, buf, len, p->vs->clk.t);
  *sent = rc == 0 ? len : 0;
  return rc == 0 ? 0 : tn_link_fail(l, TN_EIO, 0, "write %s: emulator "
                                    "refused the bytes", tn_link_uri_text(l));
}

static int vl_read(tn_link *l, uint8_t *buf, size_t len, tn_ns deadline,
                   tn_ns interbyte_ns) {
  vlink *p = tn_link_priv(l);
  tn_cli_vsim *vs = p->vs;
  size_t got = 0;
  tn_ns last = 0;
  vs->last_deadline = deadline;
  for (;;) {
    tn_ns now = vs->clk.t;
    tn_ns tb = tn_emu_next_ready(p->emu);
    /* Bytes already here are taken whatever the deadline says, as a
     * non-blocking read() would; later ones only while the wait lasts. */
    if (tb < 0 || tb > now) {
      tn_ns until = deadline;
      if (got && interbyte_ns > 0 && last + interbyte_ns < until)
        until = last + interbyte_ns;
      if (tb < 0 || tb > until) {
        if (until > now)
          vs->clk.t = until; /* waited for nothing until then */
        if (got) {
          vs->last_read = (int)got;
          return (int)got;
        }
        vs->last_read = TN_ETIMEOUT;
        return tn_link_fail(l, TN_ETIMEOUT, 0, "read %s: no reply",
                            tn_link_uri_text(l));
      }
      vs->clk.t = now = tb;
    }
    size_t k = tn_emu_read(p->emu, buf + got, len - got, now);
    got += k;
    last = now;
    if (k == 0) { /* next_ready said a byte was here; never spin on it */
      vs->last_read = got ? (int)got : TN_EIO;
      return got ? (int)got
                 : tn_link_fail(l, TN_EIO, 0, "read %s: emulator queue "
                                "inconsistent", tn_link_uri_text(l));
    }
    if (got == len) {
      vs->last_read = (int)got;
      return (int)got;
    }
  }
}

static int vl_flush(tn_link *l) {
  vlink *p = tn_link_priv(l);
  uint8_t junk[256];
  while (tn_emu_read(p->emu, junk, sizeof junk, p->vs->clk.t) > 0) {
  }
  return 0;
}

static int vl_set_line(tn_link *l, const tn_line_settings *s) {
  /* As with a pty, the emulator's configured baud is the wire's truth. */
  (void)l, (void)s;
  return 0;
}

static const tn_link_ops vsim_ops = {
    .scheme = "vsim",
    .description = "an in-process emulator on virtual time (tests, dry runs)",
    .caps = TN_LINK_CAP_LINE | TN_LINK_CAP_STREAM,
    .priv_size = sizeof(vlink),
    .max_frame = 0,
    .open = vl_open,
    .close = vl_close,
    .write = vl_write,
    .read = vl_read,
    .flush = vl_flush,
    .set_line = vl_set_line,
};

int tn_cli_vsim_new(tn_cli_vsim **out, const tn_hw_device_config *cfgs, int n,
                    const tn_sim_options *opt, tn_ns start_ns,
                    int *err_index) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  tn_cli_vsim *vs = tn_calloc(1, sizeof *vs);
  if (!vs)
    return TN_ENOMEM;
  tn_clock_manual_init(&vs->clk, start_ns);
  tn_sim_options so = opt ? *opt : (tn_sim_options){0};
  so.clock = &vs->clk.clock; /* the emulators' t0 is start_ns */
  so.record_hz = 0;          /* no recording thread: the samplers instead */
  so.trace_dir = NULL;       /* opened here, the sim is never started */
  int rc = tn_sim_new(&vs->sim, cfgs, n, &so, err_index);
  if (rc == 0) {
    vs->n = tn_sim_n_devices(vs->sim);
    vs->trace = tn_calloc((size_t)vs->n, sizeof *vs->trace);
    if (!vs->trace)
      rc = TN_ENOMEM;
  }
  for (int i = 0; rc == 0 && i < vs->n; i++) {
    tn_emu *e = tn_sim_emu(vs->sim, i);
    if (opt && opt->record_hz > 0) {
      double period = 1e9 / opt->record_hz;
      rc = period >= 1e3 && period < 1e18
               ? tn_emu_samples_set(e, (tn_ns)period)
               : TN_EINVAL;
    }
    if (rc == 0 && opt && opt->trace_dir) {
      char path[4096];
      snprintf(path, sizeof path, "%s/%s.trace", opt->trace_dir,
               tn_emu_name(e));
      vs->trace[i] = fopen(path, "w");
      if (!vs->trace[i]) {
        int os = errno;
        rc = TN_EIO;
        if (opt->err_msg && opt->err_msg_size)
          snprintf(opt->err_msg, opt->err_msg_size, "%s: %s", path,
                   strerror(os));
      } else {
        tn_emu_set_trace(e, vs->trace[i]);
      }
    }
    if (rc != 0 && err_index)
      *err_index = i;
  }
  if (rc != 0) {
    tn_cli_vsim_free(vs);
    return rc;
  }
  *out = vs;
  return 0;
}

void tn_cli_vsim_free(tn_cli_vsim *vs) {
  if (!vs)
    return;
  for (int i = 0; vs->trace && i < vs->n; i++)
    if (vs->trace[i]) {
      tn_emu_set_trace(tn_sim_emu(vs->sim, i), NULL);
      fclose(vs->trace[i]);
    }
  tn_free(vs->trace);
  tn_sim_free(vs->sim);
  tn_free(vs);
}

const tn_clock *tn_cli_vsim_clock(tn_cli_vsim *vs) { return &vs->clk.clock; }
tn_ns tn_cli_vsim_now(const tn_cli_vsim *vs) { return vs->clk.t; }

void tn_cli_vsim_advance(tn_cli_vsim *vs, tn_ns dt) {
  if (dt > 0)
    tn_clock_manual_advance(&vs->clk, dt);
}

int tn_cli_vsim_n_devices(const tn_cli_vsim *vs) { return vs->n; }

tn_emu *tn_cli_vsim_emu(tn_cli_vsim *vs, int i) {
  return i >= 0 && i < vs->n ? tn_sim_emu(vs->sim, i) : NULL;
}

/* A URI target may hold printable ASCII only, and '?' starts parameters. */
static int plain_name(const char *s) {
  if (!*s)
    return 0;
  for (; *s; s++)
    if (!((*s >= 'a' && *s <= 'z') || (*s >= 'A' && *s <= 'Z') ||
          (*s >= '0' && *s <= '9') || *s == '_' || *s == '-' || *s == '.'))
      return 0;
  return 1;
}

int tn_cli_vsim_link_open(tn_cli_vsim *vs, int i, tn_link **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  tn_emu *e = tn_cli_vsim_emu(vs, i);
  if (!e)
    return TN_EINVAL;
  char uri[TN_LINK_URI_MAX];
  const char *name = tn_emu_name(e);
  long baud = tn_emu_baud(e);
  char target[80];
  if (plain_name(name) && strlen(name) < sizeof target)
    snprintf(target, sizeof target, "%s", name);
  else
    snprintf(target, sizeof target, "%d", i);
  /* The link's line rate is the emulator's, so drivers' wire-time budgets
   * and byte times match what the emulator will charge. */
  if (baud >= 50 && baud <= 12000000)
    snprintf(uri, sizeof uri, "vsim:%s?baud=%ld", target, baud);
  else
    snprintf(uri, sizeof uri, "vsim:%s", target);
  tn_link *l;
  int rc = tn_link_open_with(&vsim_ops, uri, NULL, 0, &l, NULL);
  if (rc != 0)
    return rc;
  vlink *p = tn_link_priv(l);
  p->vs = vs;
  p->emu = e;
  tn_link_set_clock(l, &vs->clk.clock);
  *out = l;
  return 0;
}

tn_ns tn_cli_vsim_last_deadline(const tn_cli_vsim *vs) {
  return vs->last_deadline;
}
int tn_cli_vsim_last_read(const tn_cli_vsim *vs) { return vs->last_read; }
