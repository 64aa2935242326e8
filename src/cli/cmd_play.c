/* `tendon play IN --rig FILE [--sim [--fast]] ...`: the main job. Retargets a
 * mocap clip onto a rig (with the rig's limits), opens every device (or,
 * with --sim, the built-in emulators over ptys; with --sim --fast, the same
 * emulators in process on simulated time), streams the trajectory through
 * the safety limiter and prints what happened: how each joint started,
 * timing, limits applied, tracking error, faults, how each device stopped.
 *
 * Signals: SIGINT, SIGTERM, SIGHUP (the terminal closed, ssh lost) and
 * SIGQUIT all run the rig's stop behaviour; a second one hurries the stop
 * to the shortest the limits allow, never skips it; the exit status is
 * 128 + the first signal. SIGPIPE is ignored: a reader that goes away
 * (`tendon play ... | head`) stops the output, never the show.
 *
 * It does not edit motion or talk to a device outside the streamer (apart
 * from opening it). */
#include "cli/cli.h"
#include "cli/cli_bvh.h"
#include "cli/cli_retarget.h"
#include "cli/cli_sim.h"
#include "cli/cli_stream.h"
#include "cli/cli_vsim.h"

#include "core/err.h"
#include "core/traj.h"
#include "hw/device.h"
#include "hw/streamer.h"
#include "motion/bvh.h"
#include "motion/retarget.h"
#include "rig/rig.h"
#include "rig/skelmap.h"
#include "sim/emu.h"
#include "sim/fault.h"
#include "sim/sim.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define RAD2DEG (180.0 / TN_PI)
#define MAX_OVERRIDES 64
#define MAX_FAULTS 32
#define MAX_OPTS 80
#define SIM_PTY_MARGIN_MS "10"

/* The first signal decides the exit status; each one counts towards the
 * streamer's stop level (1 stop, 2 hurry). */
static volatile sig_atomic_t g_first_sig, g_stops;

static void on_signal(int sig) {
  if (!g_first_sig)
    g_first_sig = sig;
  if (g_stops < 100)
    g_stops++;
}

static const int stop_signals[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT};
#define N_STOP_SIGNALS 4

typedef struct saved_signals {
  struct sigaction old[N_STOP_SIGNALS + 1];
  int installed;
} saved_signals;

static void signals_install(saved_signals *sv) {
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  g_first_sig = 0;
  g_stops = 0;
  for (int i = 0; i < N_STOP_SIGNALS; i++)
    sigaction(stop_signals[i], &sa, &sv->old[i]);
  struct sigaction ign;
  memset(&ign, 0, sizeof ign);
  ign.sa_handler = SIG_IGN;
  sigemptyset(&ign.sa_mask);
  sigaction(SIGPIPE, &ign, &sv->old[N_STOP_SIGNALS]);
  sv->installed = 1;
}

static void signals_restore(saved_signals *sv) {
  if (!sv->installed)
    return;
  for (int i = 0; i < N_STOP_SIGNALS; i++)
    sigaction(stop_signals[i], &sv->old[i], NULL);
  sigaction(SIGPIPE, &sv->old[N_STOP_SIGNALS], NULL);
  sv->installed = 0;
}

static const char *signal_name(int sig) {
  switch (sig) {
  case SIGINT: return "SIGINT";
  case SIGTERM: return "SIGTERM";
  case SIGHUP: return "SIGHUP";
  case SIGQUIT: return "SIGQUIT";
  default: return "a signal";
  }
}

static void usage(FILE *f) {
  fprintf(
      f,
      "usage: tendon play IN.bvh --rig RIG.yaml [--sim [--fast]] [--device NAME=URI]...\n"
      "                   [--log OUT.csv] [--json] [--speed K] [--loop N]\n"
      "                   [--from T] [--to T] [--hold-end] [options]\n"
      "Perform a mocap clip on a rig: retarget it (within the rig's limits),\n"
      "check that every device answers, read where the servos are, and stream\n"
      "the joint trajectory in real time through the safety limiter, with a\n"
      "soft start and the rig's stop behaviour at the end, on Ctrl-C (SIGINT),\n"
      "SIGTERM, SIGHUP, SIGQUIT or a device fault.\n"
      "\n"
      "  --rig FILE            the rig (config/rigs/*.yaml)\n"
      "  --sim                 dry run: every device of the rig is a built-in\n"
      "                        emulator on its own pty; the summary reports\n"
      "                        what the simulated puppet did\n"
      "  --fast                with --sim: run the emulators in process on\n"
      "                        simulated time, as fast as the CPU allows; the\n"
      "                        same run gives the same result on any machine\n"
      "  --seed N              with --sim: the seed of the emulators' start\n"
      "                        poses and faults (default 1)\n"
      "  --device NAME=URI     open device NAME at URI instead of the rig's\n"
      "                        (e.g. a pty served by `tendon sim`); repeatable\n"
      "  --log OUT.csv         every tick: time,<joint>_cmd,<joint>_pos,...\n"
      "                        (seconds, degrees; _pos empty when unknown)\n"
      "  --sim-record OUT.csv  with --sim: what the simulated servos did,\n"
      "                        from the emulators' side, 200 times a second:\n"
      "                        time_s,joint,pos_deg,holding (1 torque or\n"
      "                        pulses on, 0 limp)\n"
      "  --json                the summary as JSON on stdout\n"
      "  --speed K             play K times as fast (default 1)\n"
      "  --loop N              play N times (default 1; 0 = until stopped)\n"
      "  --from T, --to T      play only clip seconds T1..T2\n"
      "  --hold-end            hold the last frame until stopped\n"
      "  --rate HZ             stream rate (default: the rig's rate_hz; >= 1)\n"
      "  --lower-rate          when a bus cannot carry the rate, run that\n"
      "                        device slower instead of refusing\n"
      "  --readback            read positions back every tick where the\n"
      "                        device can (costs bus time; budgeted); a start\n"
      "                        position that cannot be read back then makes\n"
      "                        the result a failure\n"
      "  --no-check            do not check that each device answers before\n"
      "                        the first command (write-only wiring with no\n"
      "                        return line)\n"
      "  --no-rt               normal scheduling (default: SCHED_FIFO and\n"
      "                        locked memory where permitted)\n"
      "  --watchdog MS         override the rig's safety.watchdog_ms (a tick\n"
      "                        this late stops the rig; also armed in devices\n"
      "                        with a watchdog; 0 = off)\n"
      "  --fault SPEC          with --sim: inject a fault (see tendon sim)\n"
      "  --no-ik               skip the rig's IK groups (retarget.ik)\n"
      "  --source-map M        a skeleton map file or name (default: the\n"
      "                        rig's, else detected)\n"
      "  --skeletons DIR       skeleton maps folder (default:\n"
      "                        $TENDON_SKELETONS, ../skeletons next to the\n"
      "                        rig, ./config/skeletons)\n" TN_CLI_BVH_OPTS_HELP
      "  -h, --help            this text\n"
      "Exit status: 0 only when every device played the whole requested range\n"
      "with no fault; 1 otherwise (a device missing at start, a fault, the\n"
      "watchdog, a device disabled by on_fault, a start position that could\n"
      "not be read back with --readback, bad input); 2 usage; 128 + N when\n"
      "stopped by signal N (130 SIGINT, 143 SIGTERM, 129 SIGHUP, 131 SIGQUIT).\n"
      "The stop behaviour has run in every case where anything moved.\n");
}

/* One rig device as it is opened and (with --sim) emulated. */
typedef struct play_dev {
  int rig_index;
  tn_hw_device_config cfg;     /* for the driver */
  tn_hw_option opts[MAX_OPTS];
  tn_cli_emu_config emu;       /* for the emulator */
  tn_dev_channel *ch;
  int n_ch;
  tn_dev *dev;
  int sim_index;
} play_dev;

/* Driver config: the rig's options the driver knows (others are named and
 * dropped: an emulator-only key must not stop the real device). */
static void build_driver_cfg(const tn_rig *r, play_dev *p) {
  tn_rig_device_config(r, p->rig_index, &p->cfg);
  const tn_dev_ops *ops = tn_dev_driver_find(p->cfg.driver);
  int n = 0;
  for (int i = 0; i < p->cfg.n_options && n < MAX_OPTS; i++) {
    const char *k = p->cfg.options[i].key;
    int ok = !strcmp(k, "timeout_ms") || !strcmp(k, "interbyte_ms");
    for (int j = 0; ops && ops->options && ops->options[j]; j++)
      ok |= !strcmp(k, ops->options[j]);
    if (ok)
      p->opts[n++] = p->cfg.options[i];
    else if (ops)
      fprintf(stderr, "tendon: warning: %s: device '%s': driver %s has no "
                      "option '%s'; ignored\n",
              r->path, p->cfg.name, p->cfg.driver, k);
  }
  p->cfg.options = p->opts;
  p->cfg.n_options = n;
}

/* The simulated puppet's shaft positions, for tracking and the log. */
typedef struct observer {
  int n;
  tn_emu **emu;  /* per joint, NULL when unknown */
  int *emu_ch;
  const tn_dev_channel **cal;
} observer;

static void observe_sim(void *user, tn_ns now, double *pos) {
  observer *o = user;
  for (int j = 0; j < o->n; j++)
    if (o->emu[j])
      pos[j] = tn_dev_channel_decode(o->cal[j],
                                     tn_emu_channel_pos(o->emu[j],
                                                        o->emu_ch[j], now));
}

static void json_num(FILE *f, double v) {
  if (!isfinite(v))
    fputs("null", f);
  else
    fprintf(f, "%.4f", fabs(v) < 5e-5 ? 0.0 : v);
}

static void errors_text(const tn_dev_stats *st, char *buf, size_t n) {
  size_t len = 0;
  buf[0] = '\0';
  for (int k = 0; k < TN_DEV_ERR_COUNT && len < n; k++)
    if (st->err[k])
      len += (size_t)snprintf(buf + len, n - len, "%s%s %llu",
                              len ? ", " : "", tn_dev_err_kind_name(k),
                              (unsigned long long)st->err[k]);
  if (len == 0)
    snprintf(buf, n, "none");
}

typedef struct play_opts {
  const char *in, *rig_path, *log_path, *rec_path, *smap, *skel_dir;
  const char *overrides[MAX_OVERRIDES];
  int n_overrides;
  const char *faults[MAX_FAULTS];
  int n_faults;
  int sim, fast, json, hold_end, lower_rate, readback, no_rt, no_ik, no_check;
  double speed, from, to, rate;
  long loops, watchdog_ms, seed;
  tn_bvh_read_opts bopts;
} play_opts;

typedef struct summary_in {
  const play_opts *o;
  const tn_rig *rig;
  int sim;
  int exit_code;
  const char *result; /* "done", "incomplete", "stopped", "fault", ... */
  double from_s, to_s, rate_hz;
  const tn_stream *s;
  const tn_stream_result *res;
  const tn_stream_joint *joints;
  int nj;
  play_dev *pd;
  int npd;
  const tn_retarget_report *rep;
  const tn_retarget_rig *rt;
} summary_in;

static const tn_retarget_joint_report *rt_rep(const summary_in *S,
                                              const char *name) {
  for (int k = 0; k < S->rt->n_joints; k++)
    if (!strcmp(S->rt->joints[k].name, name))
      return &S->rep->joints[k];
  return NULL;
}

static void loops_text(const play_opts *o, char *buf, size_t n) {
  if (o->loops == 0)
    snprintf(buf, n, "looping until stopped");
  else
    snprintf(buf, n, "%ld loop%s", o->loops, o->loops == 1 ? "" : "s");
}

static const char *start_words(tn_stream_start_kind k) {
  switch (k) {
  case TN_STREAM_START_READBACK: return "read back";
  case TN_STREAM_START_NO_READBACK: return "park (no read-back)";
  case TN_STREAM_START_OFF: return "park (output off)";
  case TN_STREAM_START_FAILED: return "park (read-back failed)";
  }
  return "?";
}

static const char *reach_words(tn_stream_reach r) {
  switch (r) {
  case TN_STREAM_REACH_NONE: return "no stop";
  case TN_STREAM_REACH_CONFIRMED: return "confirmed by read-back";
  case TN_STREAM_REACH_COMMANDED: return "commanded (it cannot say where it is)";
  case TN_STREAM_REACH_NOT_REACHED: return "NOT REACHED";
  }
  return "?";
}

static void print_summary(FILE *f, const summary_in *S) {
  const tn_stream_result *r = S->res;
  const play_opts *o = S->o;
  char loops[48];
  loops_text(o, loops, sizeof loops);
  fprintf(f, "tendon play: %s on %s (%d joints, %d device%s%s)\n", o->in,
          S->rig->name, S->nj, S->npd, S->npd == 1 ? "" : "s",
          S->sim ? (o->fast ? ", simulated, simulated time" : ", simulated")
                 : "");
  fprintf(f, "  show: clip %.3f..%.3f s, speed %g, %s, %g Hz%s%s\n",
          S->from_s, S->to_s, o->speed, loops, S->rate_hz,
          o->hold_end ? ", hold end" : "", o->readback ? ", read-back" : "");
  fprintf(f, "  result: %s: %s (exit %d)\n", S->result, r->msg, S->exit_code);
  fprintf(f,
          "  start: %d joint%s read back, %d from the park pose%s; park %.3f "
          "s, soft start %.3f s\n",
          r->n_start_readback, r->n_start_readback == 1 ? "" : "s",
          r->n_start_unknown,
          r->n_start_failed ? " (read-back failed for some)" : "",
          r->park_s, r->soft_start_s);
  fprintf(f,
          "  duration %.3f s, %llu ticks, stop %s %.3f s (commands %s%s)\n",
          r->duration_s, (unsigned long long)r->ticks,
          tn_rig_stop_name(S->rig->safety.stop), r->stop_s,
          r->stop_settled ? "settled" : "not settled",
          r->stop_hurried ? ", hurried by a second signal" : "");
  fprintf(f,
          "  lateness p50 %.3f ms, p99 %.3f ms, max %.3f ms; missed deadlines "
          "%llu; longest stall %.3f s; cpu per tick mean %.1f us, max %.1f "
          "us\n",
          (double)r->late_p50_ns * 1e-6, (double)r->late_p99_ns * 1e-6,
          (double)r->late_max_ns * 1e-6, (unsigned long long)r->missed,
          r->stall_max_s, r->cpu_mean_us, r->cpu_max_us);
  fprintf(f, "  scheduling: %s%s%s\n",
          o->fast ? "simulated time"
          : r->rt_active ? "SCHED_FIFO"
                         : "normal",
          r->rt_msg[0] ? "; " : "", r->rt_msg);
  for (int k = 0; k < S->npd; k++) {
    tn_stream_device_stats ds;
    tn_stream_device_stats_get(S->s, k, &ds);
    char errs[256];
    errors_text(&ds.dev, errs, sizeof errs);
    fprintf(f,
            "  device %s (%s): %g Hz%s, %.0f B/s out, %.0f B/s in, bus %.0f "
            "%% of a tick, presence %s, watchdog %s; errors: %s; retries %llu "
            "(%llu without time), failed ticks %llu, health polls %llu, "
            "read-backs lost %llu, rejected %llu; servos out of the show "
            "%d; stop %s%s%s\n",
            S->pd[k].cfg.name, S->pd[k].cfg.driver, ds.rate_hz,
            ds.rate_lowered ? " (lowered by the budget)" : "",
            ds.tx_bytes_per_s, ds.rx_bytes_per_s, ds.budget.load * 100,
            ds.check == 1   ? "checked"
            : ds.check == 0 ? "not checked"
                            : "FAILED",
            ds.watchdog == 1 ? "armed" : "none", errs,
            (unsigned long long)ds.retries,
            (unsigned long long)ds.retries_skipped,
            (unsigned long long)ds.ticks_failed,
            (unsigned long long)ds.polls,
            (unsigned long long)ds.readbacks_failed,
            (unsigned long long)ds.readback_rejected, ds.quarantined,
            reach_words(ds.reach),
            ds.faulted ? "; FAULT: " : "", ds.faulted ? ds.fault_msg : "");
  }
  fprintf(f, "  %-18s %-24s %10s | %8s %8s %8s | %7s %7s %7s %7s | %9s %9s\n",
          "joint", "start", "first_move", "rt_clamp", "rt_vel", "rt_acc",
          "pos_lim", "vel_lim", "acc_lim", "braked", "track_max",
          "track_rms");
  for (int j = 0; j < S->nj; j++) {
    tn_stream_joint_stats js;
    tn_stream_joint_stats_get(S->s, j, &js);
    const tn_retarget_joint_report *jr = rt_rep(S, S->joints[j].name);
    char tmax[32] = "-", trms[32] = "-", fm[32] = "-";
    if (js.track_n) {
      snprintf(tmax, sizeof tmax, "%.2f deg", js.track_max_rad * RAD2DEG);
      snprintf(trms, sizeof trms, "%.2f deg", js.track_rms_rad * RAD2DEG);
    }
    if (isfinite(js.first_move_rad_s))
      snprintf(fm, sizeof fm, "%.0f deg/s", js.first_move_rad_s * RAD2DEG);
    fprintf(f,
            "  %-18s %-24s %10s | %8d %8d %8d | %7llu %7llu %7llu %7llu | "
            "%9s %9s\n",
            S->joints[j].name, start_words(js.start), fm,
            jr ? jr->frames_clamped : 0, jr ? jr->frames_vel_limited : 0,
            jr ? jr->frames_acc_limited : 0,
            (unsigned long long)js.pos_limited,
            (unsigned long long)js.vel_limited,
            (unsigned long long)js.acc_limited, (unsigned long long)js.braked,
            tmax, trms);
  }
  fprintf(f, "  faults: %d\n", r->faults);
}

static void print_json(FILE *f, const summary_in *S) {
  const tn_stream_result *r = S->res;
  const play_opts *o = S->o;
  fputs("{\"input\": ", f);
  tn_cli_json_str(f, o->in);
  fputs(", \"rig\": ", f);
  tn_cli_json_str(f, S->rig->name);
  fprintf(f, ", \"simulated\": %s, \"simulated_time\": %s, \"result\": ",
          S->sim ? "true" : "false", o->fast ? "true" : "false");
  tn_cli_json_str(f, S->result);
  fprintf(f, ", \"end\": \"%s\", \"complete\": %s, \"message\": ",
          tn_stream_end_name(r->end), r->complete ? "true" : "false");
  tn_cli_json_str(f, r->msg);
  fprintf(f, ", \"exit\": %d, \"options\": {\"from_s\": ", S->exit_code);
  json_num(f, S->from_s);
  fputs(", \"to_s\": ", f);
  json_num(f, S->to_s);
  fputs(", \"speed\": ", f);
  json_num(f, o->speed);
  fprintf(f, ", \"loops\": %ld, \"hold_end\": %s, \"readback\": %s, "
             "\"rate_hz\": ",
          o->loops, o->hold_end ? "true" : "false",
          o->readback ? "true" : "false");
  json_num(f, S->rate_hz);
  fputs("}, \"duration_s\": ", f);
  json_num(f, r->duration_s);
  fprintf(f, ", \"ticks\": %llu, \"missed\": %llu, \"stall_max_s\": ",
          (unsigned long long)r->ticks, (unsigned long long)r->missed);
  json_num(f, r->stall_max_s);
  fputs(", \"park_s\": ", f);
  json_num(f, r->park_s);
  fputs(", \"soft_start_s\": ", f);
  json_num(f, r->soft_start_s);
  fprintf(f, ", \"start_readback\": %d, \"start_unknown\": %d, "
             "\"start_failed\": %d, \"stop\": \"%s\", \"stop_s\": ",
          r->n_start_readback, r->n_start_unknown, r->n_start_failed,
          tn_rig_stop_name(S->rig->safety.stop));
  json_num(f, r->stop_s);
  fprintf(f, ", \"stop_settled\": %s, \"stop_hurried\": %s, "
             "\"late_ms\": {\"p50\": ",
          r->stop_settled ? "true" : "false",
          r->stop_hurried ? "true" : "false");
  json_num(f, (double)r->late_p50_ns * 1e-6);
  fputs(", \"p99\": ", f);
  json_num(f, (double)r->late_p99_ns * 1e-6);
  fputs(", \"max\": ", f);
  json_num(f, (double)r->late_max_ns * 1e-6);
  fputs("}, \"cpu_us\": {\"mean\": ", f);
  json_num(f, r->cpu_mean_us);
  fputs(", \"max\": ", f);
  json_num(f, r->cpu_max_us);
  fprintf(f, "}, \"realtime\": %s, \"faults\": %d, \"devices\": [",
          r->rt_active ? "true" : "false", r->faults);
  for (int k = 0; k < S->npd; k++) {
    tn_stream_device_stats ds;
    tn_stream_device_stats_get(S->s, k, &ds);
    fputs(k ? ",\n  {\"name\": " : "\n  {\"name\": ", f);
    tn_cli_json_str(f, S->pd[k].cfg.name);
    fputs(", \"driver\": ", f);
    tn_cli_json_str(f, S->pd[k].cfg.driver);
    fputs(", \"rate_hz\": ", f);
    json_num(f, ds.rate_hz);
    fprintf(f, ", \"rate_lowered\": %s, \"tx_bytes_per_s\": ",
            ds.rate_lowered ? "true" : "false");
    json_num(f, ds.tx_bytes_per_s);
    fputs(", \"rx_bytes_per_s\": ", f);
    json_num(f, ds.rx_bytes_per_s);
    fputs(", \"bus_load\": ", f);
    json_num(f, ds.budget.load);
    fprintf(f, ", \"presence\": \"%s\", \"watchdog\": %s, "
               "\"write_errors\": %llu, \"read_errors\": %llu, "
               "\"retries\": %llu, \"retries_skipped\": %llu, "
               "\"ticks_failed\": %llu, \"polls\": %llu, "
               "\"polls_failed\": %llu, \"polls_skipped\": %llu, "
               "\"readback_rejected\": %llu, \"readbacks_skipped\": %llu, "
               "\"readbacks_failed\": %llu, \"reports_unconfirmed\": %llu, "
               "\"quarantined\": %d, \"errors\": {",
            ds.check == 1 ? "checked" : ds.check == 0 ? "not_checked"
                                                      : "failed",
            ds.watchdog == 1 ? "true" : "false",
            (unsigned long long)ds.write_errors,
            (unsigned long long)ds.read_errors,
            (unsigned long long)ds.retries,
            (unsigned long long)ds.retries_skipped,
            (unsigned long long)ds.ticks_failed,
            (unsigned long long)ds.polls,
            (unsigned long long)ds.polls_failed,
            (unsigned long long)ds.polls_skipped,
            (unsigned long long)ds.readback_rejected,
            (unsigned long long)ds.readbacks_skipped,
            (unsigned long long)ds.readbacks_failed,
            (unsigned long long)ds.reports_unconfirmed, ds.quarantined);
    for (int e = 0; e < TN_DEV_ERR_COUNT; e++)
      fprintf(f, "%s\"%s\": %llu", e ? ", " : "", tn_dev_err_kind_name(e),
              (unsigned long long)ds.dev.err[e]);
    fprintf(f, "}, \"stop\": \"%s\", \"disabled\": %s, \"faulted\": %s, "
               "\"fault\": ",
            tn_stream_reach_name(ds.reach), ds.disabled ? "true" : "false",
            ds.faulted ? "true" : "false");
    if (ds.faulted) {
      tn_cli_json_str(f, ds.fault_msg);
      fprintf(f, ", \"fault_bits\": %u, \"fault_at_s\": ",
              (unsigned)ds.fault_bits);
      json_num(f, ds.fault_at_s);
    } else {
      fputs("null", f);
    }
    fputc('}', f);
  }
  fputs("\n], \"joints\": [", f);
  for (int j = 0; j < S->nj; j++) {
    tn_stream_joint_stats js;
    tn_stream_joint_stats_get(S->s, j, &js);
    const tn_retarget_joint_report *jr = rt_rep(S, S->joints[j].name);
    fputs(j ? ",\n  {\"name\": " : "\n  {\"name\": ", f);
    tn_cli_json_str(f, S->joints[j].name);
    fprintf(f,
            ", \"retarget_clamped\": %d, \"retarget_vel_limited\": %d, "
            "\"retarget_acc_limited\": %d, \"pos_limited\": %llu, "
            "\"vel_limited\": %llu, \"acc_limited\": %llu, \"braked\": %llu, "
            "\"start\": \"%s\", \"start_deg\": ",
            jr ? jr->frames_clamped : 0, jr ? jr->frames_vel_limited : 0,
            jr ? jr->frames_acc_limited : 0,
            (unsigned long long)js.pos_limited,
            (unsigned long long)js.vel_limited,
            (unsigned long long)js.acc_limited, (unsigned long long)js.braked,
            tn_stream_start_name(js.start));
    json_num(f, js.start_rad * RAD2DEG);
    fprintf(f, ", \"start_readback\": %s, \"first_move_deg_s\": ",
            js.start_readback ? "true" : "false");
    json_num(f, js.first_move_rad_s * RAD2DEG);
    fputs(", \"track_max_deg\": ", f);
    json_num(f, js.track_n ? js.track_max_rad * RAD2DEG : (double)NAN);
    fputs(", \"track_rms_deg\": ", f);
    json_num(f, js.track_n ? js.track_rms_rad * RAD2DEG : (double)NAN);
    fputs(", \"stop_error_deg\": ", f);
    json_num(f, js.stop_error_rad * RAD2DEG);
    fputc('}', f);
  }
  fputs("\n]}\n", f);
}

/* The tick log into o (opened before the show), committed here. */
static int write_log(tn_cli_out *o, const tn_stream *s,
                     const tn_stream_joint *joints, int nj) {
  FILE *f = o->f;
  fputs("time", f);
  for (int j = 0; j < nj; j++)
    fprintf(f, ",%s_cmd,%s_pos", joints[j].name, joints[j].name);
  fputc('\n', f);
  long dropped = 0, rows = tn_stream_log_rows(s, &dropped);
  for (long i = 0; i < rows; i++) {
    double t;
    const double *cmd, *pos;
    tn_stream_log_row(s, i, &t, &cmd, &pos);
    fprintf(f, "%.6f", t);
    for (int j = 0; j < nj; j++) {
      fprintf(f, ",%.4f,", cmd[j] * RAD2DEG);
      if (isfinite(pos[j]))
        fprintf(f, "%.4f", pos[j] * RAD2DEG);
    }
    fputc('\n', f);
    if ((i & 1023) == 0 && tn_cli_out_check(o) != 0) {
      tn_cli_out_abort(o);
      return TN_EXIT_FAIL;
    }
  }
  if (dropped)
    fprintf(stderr, "tendon: warning: %s: the log kept the first %ld ticks "
                    "(%ld more were not logged)\n",
            o->name, rows, dropped);
  return tn_cli_out_commit(o);
}

/* The emulators' own record of the show (their samplers), one row per
 * sample and joint, in the joint's degrees: what the servos physically did,
 * independent of what the streamer believes it sent. Committed here. */
#define REC_PERIOD_NS (5 * TN_NS_PER_MS)
static int write_sim_record(tn_cli_out *o, const observer *obs,
                            const tn_stream_joint *joints, int nj) {
  FILE *f = o->f;
  fputs("time_s,joint,pos_deg,holding\n", f);
  tn_ns t_first = -1;
  for (int j = 0; j < nj; j++) {
    tn_emu *e = obs->emu[j];
    if (!e)
      continue;
    tn_ns t;
    if (tn_emu_samples_n(e) > 0 && tn_emu_sample_get(e, 0, &t, NULL, NULL) == 0 &&
        (t_first < 0 || t < t_first))
      t_first = t;
  }
  int nmax = 0;
  for (int j = 0; j < nj; j++)
    if (obs->emu[j] && tn_emu_n_channels(obs->emu[j]) > nmax)
      nmax = tn_emu_n_channels(obs->emu[j]);
  double *pos = calloc((size_t)(nmax > 0 ? nmax : 1), sizeof *pos);
  uint8_t *hold = calloc((size_t)(nmax > 0 ? nmax : 1), 1);
  if (!pos || !hold) {
    free(pos);
    free(hold);
    tn_cli_out_abort(o);
    return tn_cli_fail("out of memory writing the recording");
  }
  long rows = 0;
  for (int j = 0; j < nj; j++) {
    tn_emu *e = obs->emu[j];
    if (!e)
      continue;
    int n = tn_emu_samples_n(e);
    for (int k = 0; k < n; k++) {
      tn_ns t;
      if (tn_emu_sample_get(e, k, &t, pos, hold) != 0)
        break;
      fprintf(f, "%.6f,%s,%.4f,%d\n", (double)(t - t_first) * 1e-9,
              joints[j].name,
              tn_dev_channel_decode(obs->cal[j], pos[obs->emu_ch[j]]) *
                  RAD2DEG,
              hold[obs->emu_ch[j]] ? 1 : 0);
      if ((++rows & 4095) == 0 && tn_cli_out_check(o) != 0) {
        free(pos);
        free(hold);
        tn_cli_out_abort(o);
        return TN_EXIT_FAIL;
      }
    }
  }
  free(pos);
  free(hold);
  return tn_cli_out_commit(o);
}

static int parse_args(int argc, char **argv, play_opts *o) {
  const char *speed_s = NULL, *loop_s = NULL, *from_s = NULL, *to_s = NULL,
             *rate_s = NULL, *wd_s = NULL, *seed_s = NULL;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = NULL;
    int r;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      return 1;
    } else if (!strcmp(a, "--sim")) {
      o->sim = 1;
    } else if (!strcmp(a, "--fast")) {
      o->fast = 1;
    } else if (!strcmp(a, "--json")) {
      o->json = 1;
    } else if (!strcmp(a, "--hold-end")) {
      o->hold_end = 1;
    } else if (!strcmp(a, "--lower-rate")) {
      o->lower_rate = 1;
    } else if (!strcmp(a, "--readback")) {
      o->readback = 1;
    } else if (!strcmp(a, "--rt")) {
      o->no_rt = 0; /* the default; kept for old scripts */
    } else if (!strcmp(a, "--no-rt")) {
      o->no_rt = 1;
    } else if (!strcmp(a, "--no-ik")) {
      o->no_ik = 1;
    } else if (!strcmp(a, "--no-check")) {
      o->no_check = 1;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--device", &v)) != 0) {
      if (r < 0)
        return -1;
      if (!strchr(v, '=') || v[0] == '=') {
        tn_cli_usage_error(argv[0], "--device wants NAME=URI, not '%s'", v);
        return -1;
      }
      if (o->n_overrides >= MAX_OVERRIDES) {
        tn_cli_usage_error(argv[0], "too many --device");
        return -1;
      }
      o->overrides[o->n_overrides++] = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--fault", &v)) != 0) {
      if (r < 0)
        return -1;
      if (o->n_faults >= MAX_FAULTS) {
        tn_cli_usage_error(argv[0], "too many --fault");
        return -1;
      }
      tn_sim_fault fs;
      if (tn_sim_fault_parse(v, &fs) != 0) {
        tn_cli_usage_error(argv[0], "--fault %s: not a fault spec (expected "
                           "[DEVICE:]KIND[:ARG][@TIME], e.g. drop:0.05, "
                           "silent:2s+1s, bus:overload:3@1s; see tendon "
                           "sim --help)", v);
        return -1;
      }
      o->faults[o->n_faults++] = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--rig", &o->rig_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--log", &o->log_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--sim-record", &o->rec_path)) !=
                   0 ||
               (r = tn_cli_opt(argc, argv, &i, "--speed", &speed_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--loop", &loop_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--from", &from_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--to", &to_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--rate", &rate_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--watchdog", &wd_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--seed", &seed_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--source-map", &o->smap)) !=
                   0 ||
               (r = tn_cli_opt(argc, argv, &i, "--skeletons", &o->skel_dir)) !=
                   0 ||
               (r = tn_cli_bvh_opt(argc, argv, &i, &o->bopts)) != 0) {
      if (r < 0)
        return -1;
    } else if (tn_cli_positional(argv[0], a, "IN file", &o->in) != 0) {
      return -1;
    }
  }
  if (!o->in) {
    tn_cli_usage_error(argv[0], "missing IN (a BVH file)");
    return -1;
  }
  if (!o->rig_path) {
    tn_cli_usage_error(argv[0], "missing --rig FILE");
    return -1;
  }
  if (o->n_faults && !o->sim) {
    tn_cli_usage_error(argv[0], "--fault needs --sim");
    return -1;
  }
  if (o->rec_path && !o->sim) {
    tn_cli_usage_error(argv[0], "--sim-record needs --sim");
    return -1;
  }
  if (o->fast && !o->sim) {
    tn_cli_usage_error(argv[0], "--fast needs --sim (real devices run in "
                                "real time)");
    return -1;
  }
  if (seed_s && !o->sim) {
    tn_cli_usage_error(argv[0], "--seed needs --sim");
    return -1;
  }
  if (seed_s && tn_cli_parse_int(seed_s, 0, 2147483647L, &o->seed) != 0) {
    tn_cli_usage_error(argv[0], "--seed wants an integer >= 0, not '%s'",
                       seed_s);
    return -1;
  }
  if (speed_s && (tn_cli_parse_double(speed_s, &o->speed) != 0 ||
                  !(o->speed > 0) || o->speed > 100)) {
    tn_cli_usage_error(argv[0], "--speed wants a factor in (0, 100], not '%s'",
                       speed_s);
    return -1;
  }
  if (loop_s && tn_cli_parse_int(loop_s, 0, 1000000, &o->loops) != 0) {
    tn_cli_usage_error(argv[0], "--loop wants a count >= 0, not '%s'", loop_s);
    return -1;
  }
  if (from_s && (tn_cli_parse_double(from_s, &o->from) != 0 || o->from < 0)) {
    tn_cli_usage_error(argv[0], "--from wants seconds >= 0, not '%s'", from_s);
    return -1;
  }
  if (to_s && (tn_cli_parse_double(to_s, &o->to) != 0 || o->to < 0)) {
    tn_cli_usage_error(argv[0], "--to wants seconds >= 0, not '%s'", to_s);
    return -1;
  }
  if (from_s && to_s && o->to < o->from) {
    tn_cli_usage_error(argv[0], "--to %g is before --from %g", o->to, o->from);
    return -1;
  }
  o->watchdog_ms = -1;
  if (wd_s && tn_cli_parse_int(wd_s, 0, 600000, &o->watchdog_ms) != 0) {
    tn_cli_usage_error(argv[0], "--watchdog wants milliseconds >= 0, not "
                                "'%s'", wd_s);
    return -1;
  }
  if (rate_s && (tn_cli_parse_double(rate_s, &o->rate) != 0 ||
                 !(o->rate >= 1) || o->rate > 100000)) {
    tn_cli_usage_error(argv[0], "--rate wants a rate in Hz from 1 to 100000, "
                                "not '%s'", rate_s);
    return -1;
  }
  return 0;
}

/* Exit status of an ended show: 128 + the first signal when a stop request
 * ended it; 0 only when complete. */
static int exit_of(const tn_stream_result *res, const char **result) {
  switch (res->end) {
  case TN_STREAM_END_DONE:
    *result = res->complete ? "done" : "incomplete";
    return res->complete ? TN_EXIT_OK : TN_EXIT_FAIL;
  case TN_STREAM_END_STOPPED:
    *result = "stopped";
    return g_first_sig ? 128 + g_first_sig : TN_EXIT_FAIL;
  case TN_STREAM_END_FAULT:
    *result = "fault";
    return TN_EXIT_FAIL;
  case TN_STREAM_END_WATCHDOG:
    *result = "watchdog";
    return TN_EXIT_FAIL;
  }
  *result = "?";
  return TN_EXIT_FAIL;
}

/* A signal before anything moved: nothing to stop. */
static int signalled_early(void) {
  if (!g_first_sig)
    return 0;
  fprintf(stderr, "tendon: stopped by %s before anything was sent to a "
                  "device\n",
          signal_name(g_first_sig));
  return 1;
}

/* Say, before the first command, every joint that cannot ramp from where
 * it is: its first command is its park pose, reached at the servo's own
 * speed. */
static void print_start_notes(const tn_stream *s, const tn_stream_joint *j,
                              int nj, const play_dev *pd, int npd,
                              double park_s) {
  for (int k = 0; k < npd; k++) {
    int unknown = 0, failed = 0, off = 0;
    for (int i = 0; i < nj; i++) {
      if (j[i].device != k)
        continue;
      tn_stream_joint_stats js;
      tn_stream_joint_stats_get(s, i, &js);
      unknown += js.start != TN_STREAM_START_READBACK;
      failed += js.start == TN_STREAM_START_FAILED;
      off += js.start == TN_STREAM_START_OFF;
    }
    if (!unknown)
      continue;
    const char *why = failed ? "its read-back failed or could not be believed"
                      : off  ? "its outputs are off (the board cannot know "
                               "where the servos are)"
                             : "it cannot read positions back";
    fprintf(stderr,
            "tendon: note: device '%s': %d joint%s start%s from the park "
            "pose, because %s: the first command is the park pose, held %.2f "
            "s, and that one move is at the servos' own speed\n",
            pd[k].cfg.name, unknown, unknown == 1 ? "" : "s",
            unknown == 1 ? "s" : "", why, park_s);
  }
}

static void print_rt_note(const tn_stream *s, int fast, int no_rt) {
  if (fast || no_rt)
    return;
  const char *why = "";
  int active = tn_stream_realtime(s, &why);
  if (active && !why[0]) {
    fprintf(stderr, "tendon: real-time scheduling: SCHED_FIFO, memory "
                    "locked\n");
    return;
  }
  fprintf(stderr,
          "tendon: note: real-time scheduling is %s (%s): a loaded host may "
          "tick late; grant it with `ulimit -r 50 -l unlimited` (limits.conf: "
          "'USER - rtprio 50' and 'USER - memlock unlimited', or '@GROUP "
          "...') or `sudo setcap cap_sys_nice,cap_ipc_lock+ep $(command -v "
          "tendon)`; docs/bench-realtime.md; --no-rt silences this\n",
          active ? "partly in effect" : "not in effect",
          why[0] ? why : "refused");
}

int tn_cmd_play(int argc, char **argv) {
  play_opts o;
  memset(&o, 0, sizeof o);
  o.speed = 1;
  o.loops = 1;
  o.to = -1;
  o.seed = 1;
  tn_bvh_read_opts_init(&o.bopts);
  int pr = parse_args(argc, argv, &o);
  if (pr > 0)
    return TN_EXIT_OK;
  if (pr < 0)
    return TN_EXIT_USAGE;

  int rc = TN_EXIT_FAIL, played = 0;
  saved_signals sigs = {.installed = 0};
  tn_cli_out out = {.f = NULL}, logf = {.f = NULL}, recf = {.f = NULL};
  tn_rig *rig = NULL;
  tn_clip *c = NULL;
  tn_skelmap_set *set = NULL;
  tn_skelmap *single = NULL;
  tn_traj *t = NULL;
  tn_retarget_report rep;
  memset(&rep, 0, sizeof rep);
  play_dev *pd = NULL;
  int npd = 0;
  tn_sim *sim = NULL;
  tn_cli_vsim *vs = NULL;
  tn_stream_joint *joints = NULL;
  tn_stream_device *sdev = NULL;
  tn_stream *s = NULL;
  observer obs = {0, NULL, NULL, NULL};

  /* From here on a signal is a stop request; before anything moves it
   * simply ends the command. */
  signals_install(&sigs);
  /* Outputs first: a log that cannot be written must not cost a show. */
  if (o.log_path && tn_cli_out_open(&logf, o.log_path) != 0)
    goto done;
  if (o.rec_path && tn_cli_out_open(&recf, o.rec_path) != 0)
    goto done;
  if (tn_cli_out_open(&out, "-") != 0)
    goto done;

  if (tn_cli_load_rig(o.rig_path, &rig) != 0)
    goto done;
  if (tn_cli_bvh_load(o.in, &o.bopts, &c, NULL) != 0)
    goto done;
  double clip_dur = tn_clip_duration(c);
  if (o.from > clip_dur + 1e-9) {
    rc = tn_cli_usage_error(argv[0], "--from %g s is beyond the end of %s "
                            "(%.3f s)", o.from, o.in, clip_dur);
    goto done;
  }
  if (signalled_early())
    goto done;
  char dirbuf[4096];
  const char *dir =
      tn_cli_find_skeletons(o.skel_dir, o.rig_path, dirbuf, sizeof dirbuf);
  tn_retarget_source_map srcmap;
  tn_retarget_source_map_init(&srcmap);
  int pr2 = tn_cli_pick_source_map(argv[0], o.smap, dir, rig, c, o.in, &set,
                                   &single, &srcmap);
  if (pr2) {
    rc = pr2;
    goto done;
  }
  const tn_retarget_rig *rt = tn_rig_retarget(rig);
  tn_retarget_opts ro;
  tn_retarget_opts_init(&ro);
  ro.limits = 1;
  if (o.rate > 0)
    ro.rate_hz = o.rate;
  /* The report counts what will be played. */
  ro.report_from_s = o.from;
  ro.report_to_s = o.to > 0 ? o.to : -1;
  {
    /* The retargeter samples the clip at the rate: say so before it
     * allocates the frames (as tendon retarget does). */
    double rate = ro.rate_hz > 0 ? ro.rate_hz : rt->rate_hz;
    tn_clip_limit lim;
    tn_clip_limit_init(&lim, tn_cli_max_frames(&o.bopts));
    if (tn_clip_limit_check(&lim, floor(clip_dur * rate + 1e-6) + 1) != 0) {
      char what[96];
      snprintf(what, sizeof what, "%s at %g Hz", o.in, rate);
      tn_cli_frames_fail(what, &lim);
      goto done;
    }
  }
  tn_cli_ik_result ik;
  int err = tn_cli_retarget(c, &srcmap, rig, &ro, !o.no_ik, &t, &rep, &ik);
  if (err) {
    fprintf(stderr, "tendon: %s onto %s: %s\n", o.in, o.rig_path,
            tn_strerror(err));
    goto done;
  }
  if (!o.no_ik && rig->n_ik > 0)
    tn_cli_print_ik_report(stderr, rig, &ik);
  if (signalled_early())
    goto done;

  /* Devices with channels, their calibration tables. */
  pd = calloc((size_t)(rig->n_devices > 0 ? rig->n_devices : 1), sizeof *pd);
  joints = calloc((size_t)(rig->n_channels > 0 ? rig->n_channels : 1),
                  sizeof *joints);
  if (!pd || !joints) {
    fprintf(stderr, "tendon: out of memory\n");
    goto done;
  }
  int nj = 0;
  for (int d = 0; d < rig->n_devices; d++) {
    play_dev *p = &pd[npd];
    p->rig_index = d;
    for (int k = 0; k < rig->n_channels; k++)
      p->n_ch += rig->channels[k].device == d;
    if (p->n_ch == 0)
      continue;
    p->ch = calloc((size_t)p->n_ch, sizeof *p->ch);
    if (!p->ch) {
      fprintf(stderr, "tendon: out of memory\n");
      goto done;
    }
    int i = 0;
    for (int k = 0; k < rig->n_channels; k++) {
      const tn_rig_channel *rc_ = &rig->channels[k];
      if (rc_->device != d)
        continue;
      p->ch[i] = tn_cli_stream_channel(rc_);
      int col = tn_traj_find(t, rig->joints[rc_->joint].name);
      joints[nj] = tn_cli_stream_joint(rig, rc_, col < 0 ? -1 : col, npd, i);
      nj++;
      i++;
    }
    build_driver_cfg(rig, p);
    if (tn_cli_emu_config_from_rig(rig, p->rig_index, 1, &p->emu) != 0) {
      fprintf(stderr, "tendon: %s: device '%s': cannot configure its emulator\n",
              o.rig_path, rig->devices[p->rig_index].name);
      goto done;
    }
    p->sim_index = -1;
    npd++;
  }
  if (npd == 0) {
    fprintf(stderr, "tendon: %s: no channels: nothing to play\n", o.rig_path);
    goto done;
  }
  /* --device NAME=URI */
  for (int k = 0; k < o.n_overrides; k++) {
    const char *eq = strchr(o.overrides[k], '=');
    size_t len = (size_t)(eq - o.overrides[k]);
    int found = 0;
    for (int i = 0; i < npd; i++)
      if (strlen(pd[i].cfg.name) == len &&
          !strncmp(pd[i].cfg.name, o.overrides[k], len)) {
        if (o.fast) {
          rc = tn_cli_usage_error(argv[0], "--device cannot be combined "
                                  "with --fast (simulated time has no real "
                                  "devices)");
          goto done;
        }
        pd[i].cfg.uri = eq + 1;
        pd[i].sim_index = -2; /* not emulated */
        found = 1;
      }
    if (!found) {
      rc = tn_cli_usage_error(argv[0], "--device %s: the rig has no device "
                                       "'%.*s' with channels",
                              o.overrides[k], (int)len, o.overrides[k]);
      goto done;
    }
  }
  if (o.sim) {
    tn_hw_device_config cfgs[TN_RIG_MAX_DEVICES];
    int map[TN_RIG_MAX_DEVICES], n = 0;
    for (int i = 0; i < npd; i++)
      if (pd[i].sim_index != -2) {
        map[n] = i;
        cfgs[n++] = pd[i].emu.cfg;
      }
    if (n > 0) {
      char why[256] = "";
      tn_sim_options so = {.seed = (uint64_t)o.seed,
                           .faults = o.faults,
                           .n_faults = o.n_faults,
                           .err_msg = why,
                           .err_msg_size = sizeof why};
      int ei = -1;
      err = o.fast ? tn_cli_vsim_new(&vs, cfgs, n, &so, TN_NS_PER_S, &ei)
                   : tn_sim_new(&sim, cfgs, n, &so, &ei);
      if (err) {
        /* A fault that names no device of the rig, or that its device
         * cannot show, is the command line's mistake. */
        int usage_err = err == TN_EPARSE || !strncmp(why, "fault", 5);
        if (usage_err) {
          rc = tn_cli_usage_error(argv[0], "--fault: %s",
                                  why[0] ? why : tn_strerror(err));
        } else {
          fprintf(stderr, "tendon: --sim: device %s: %s\n",
                  ei >= 0 && ei < n ? cfgs[ei].name : "?",
                  why[0] ? why : tn_strerror(err));
        }
        goto done;
      }
      /* The emulators' own record starts before anything can move. */
      for (int k = 0; o.rec_path && k < n; k++)
        tn_emu_samples_set(sim ? tn_sim_emu(sim, k) : tn_cli_vsim_emu(vs, k),
                           REC_PERIOD_NS);
      if (sim) {
        int os = 0;
        err = tn_sim_start(sim, &os);
        if (err) {
          fprintf(stderr, "tendon: --sim: %s%s%s\n", tn_strerror(err),
                  os ? ": " : "", os ? strerror(os) : "");
          goto done;
        }
      }
      for (int k = 0; k < n; k++) {
        pd[map[k]].sim_index = k;
        if (!sim)
          continue;
        play_dev *p = &pd[map[k]];
        p->cfg.uri = tn_sim_uri(sim, k);
        /* An emulator behind a pty answers from a thread of this process,
         * which a loaded host may schedule milliseconds late, where the
         * real device answers in its own hardware time: the reply margin
         * (the driver's timeout_ms) allows for it, unless the rig sets
         * one. The bus budget is not changed: it counts expected times. */
        if (!tn_hw_config_option(&p->cfg, "timeout_ms") &&
            p->cfg.n_options < MAX_OPTS) {
          p->opts[p->cfg.n_options++] =
              (tn_hw_option){"timeout_ms", SIM_PTY_MARGIN_MS};
        }
      }
    }
  }
  sdev = calloc((size_t)(npd > 0 ? npd : 1), sizeof *sdev);
  if (!sdev) {
    fprintf(stderr, "tendon: out of memory\n");
    goto done;
  }
  for (int i = 0; i < npd; i++) {
    char msg[256];
    if (vs && pd[i].sim_index >= 0) {
      tn_link *l = NULL;
      err = tn_cli_vsim_link_open(vs, pd[i].sim_index, &l);
      if (!err) {
        pd[i].cfg.uri = tn_link_uri_text(l);
        err = tn_dev_open_on(&pd[i].cfg, l, pd[i].ch, pd[i].n_ch, &pd[i].dev,
                             msg, sizeof msg);
      } else {
        snprintf(msg, sizeof msg, "%s", tn_strerror(err));
      }
    } else {
      err = tn_dev_open(&pd[i].cfg, pd[i].ch, pd[i].n_ch, &pd[i].dev, msg,
                        sizeof msg);
    }
    if (err) {
      fprintf(stderr, "tendon: device '%s' (%s, %s): %s\n", pd[i].cfg.name,
              pd[i].cfg.driver, pd[i].cfg.uri, msg[0] ? msg : tn_strerror(err));
      goto done;
    }
    sdev[i] = (tn_stream_device){.dev = pd[i].dev,
                                 .readback_every = o.readback ? 1 : 0,
                                 .no_check = o.no_check};
  }
  /* With --sim, the emulators' shafts are the actual positions. */
  if (sim || vs) {
    obs.n = nj;
    obs.emu = calloc((size_t)(nj > 0 ? nj : 1), sizeof *obs.emu);
    obs.emu_ch = calloc((size_t)(nj > 0 ? nj : 1), sizeof *obs.emu_ch);
    obs.cal = calloc((size_t)(nj > 0 ? nj : 1), sizeof *obs.cal);
    if (!obs.emu || !obs.emu_ch || !obs.cal) {
      fprintf(stderr, "tendon: out of memory\n");
      goto done;
    }
    for (int j = 0; j < nj; j++) {
      const play_dev *p = &pd[joints[j].device];
      if (p->sim_index < 0)
        continue;
      tn_emu *e = sim ? tn_sim_emu(sim, p->sim_index)
                      : tn_cli_vsim_emu(vs, p->sim_index);
      const tn_dev_channel *cal = &p->ch[joints[j].channel];
      for (int k = 0; k < tn_emu_n_channels(e); k++)
        if (tn_emu_channel_id(e, k) == cal->id) {
          obs.emu[j] = e;
          obs.emu_ch[j] = k;
          obs.cal[j] = cal;
        }
    }
  }

  tn_stream_config sc;
  tn_stream_config_init(&sc);
  sc.traj = t;
  sc.joints = joints;
  sc.n_joints = nj;
  sc.devices = sdev;
  sc.n_devices = npd;
  sc.rate_hz = o.rate > 0 ? o.rate : rig->rate_hz;
  tn_cli_stream_safety(rig, o.watchdog_ms, &sc.safety);
  double dur = tn_traj_duration(t);
  double from = o.from < dur ? o.from : dur;
  double to = o.to < 0 || o.to > dur ? dur : o.to;
  if (to < from)
    to = from;
  sc.play = (tn_stream_play){.speed = o.speed, .loops = (int)o.loops,
                             .from_s = from, .to_s = to,
                             .hold_end = o.hold_end};
  sc.budget = o.lower_rate ? TN_STREAM_BUDGET_LOWER : TN_STREAM_BUDGET_REFUSE;
  sc.realtime = !o.no_rt && !o.fast;
  sc.stop_flag = &g_stops;
  if (vs)
    sc.clock = tn_cli_vsim_clock(vs);
  if (sim || vs) {
    sc.observe = observe_sim;
    sc.observe_user = &obs;
  }
  if (o.log_path) {
    /* Park, soft start, play, stop: each bounded from the limits. */
    double ss = sc.safety.soft_start_s + sc.safety.park_s, stop = 0;
    for (int j = 0; j < nj; j++) {
      const tn_safety_limits *l = &joints[j].lim;
      double range = l->max_rad - l->min_rad;
      ss = fmax(ss, sc.safety.park_s +
                        fmax(1.5 * range / l->vel_rad_s,
                             sqrt(6 * range / l->acc_rad_s2)));
      stop = fmax(stop, l->vel_rad_s / l->acc_rad_s2 +
                            tn_safety_move_time(range, l->vel_rad_s,
                                                l->acc_rad_s2));
    }
    double play = o.loops == 0 || o.hold_end
                      ? 600
                      : (to - from) * (double)o.loops / o.speed;
    double secs = ss + fmin(play, 3600) + stop + 2 + 1;
    sc.log_capacity = (long)ceil(secs * sc.rate_hz) + 16;
  }
  char msg[512];
  err = tn_stream_new(&s, &sc, msg, sizeof msg);
  if (err == TN_EBUDGET) {
    fprintf(stderr, "tendon: %s\ntendon: lower --rate, or give --lower-rate "
                    "to run that device at the rate its bus can carry\n",
            msg);
    goto done;
  }
  if (err) {
    fprintf(stderr, "tendon: %s\n", msg[0] ? msg : tn_strerror(err));
    goto done;
  }
  for (int i = 0; i < npd; i++) {
    tn_stream_device_stats ds;
    tn_stream_device_stats_get(s, i, &ds);
    if (ds.rate_lowered)
      fprintf(stderr, "tendon: note: %s; running it at %g Hz\n",
              ds.budget.text, ds.rate_hz);
  }
  if (signalled_early())
    goto done;

  /* Presence, start positions, speed limits, torque, watchdogs: nothing
   * moves before every device has answered. */
  err = tn_stream_prepare(s);
  if (err) {
    fprintf(stderr, "tendon: %s\n", tn_stream_errmsg(s)[0]
                                         ? tn_stream_errmsg(s)
                                         : tn_strerror(err));
    if (!o.no_check)
      fprintf(stderr, "tendon: nothing was moved; give --no-check to play "
                      "on wiring that cannot answer (no return line)\n");
    goto done;
  }
  print_start_notes(s, joints, nj, pd, npd, sc.safety.park_s);
  tn_stream_result res;
  err = tn_stream_start(s);
  if (err) {
    fprintf(stderr, "tendon: cannot start streaming: %s\n",
            tn_stream_errmsg(s)[0] ? tn_stream_errmsg(s) : tn_strerror(err));
    goto done;
  }
  print_rt_note(s, o.fast, o.no_rt);
  tn_stream_wait(s, &res);
  played = 1;
  const char *result = "?";
  int code = exit_of(&res, &result);
  summary_in S = {&o, rig, sim != NULL || vs != NULL, code, result, from, to,
                  sc.rate_hz, s, &res, joints, nj, pd, npd, &rep, rt};
  if (res.end == TN_STREAM_END_STOPPED && g_first_sig) {
    char m[sizeof res.msg];
    snprintf(m, sizeof m, "%s", res.msg);
    snprintf(res.msg, sizeof res.msg, "%.200s (%s)", m,
             signal_name(g_first_sig));
  }
  if (o.json)
    print_json(out.f, &S);
  else
    print_summary(out.f, &S);
  fflush(out.f);
  if (out.err == EPIPE) {
    /* The reader went away: the output stops, not the show, whose status
     * stands. */
    tn_cli_out_abort(&out);
  } else if (tn_cli_out_commit(&out) != TN_EXIT_OK && code == TN_EXIT_OK) {
    code = TN_EXIT_FAIL;
  }
  if (res.end != TN_STREAM_END_DONE || !res.complete)
    if (res.end != TN_STREAM_END_STOPPED)
      fprintf(stderr, "tendon: %s\n", res.msg);
  if (o.log_path && write_log(&logf, s, joints, nj) != TN_EXIT_OK &&
      code == TN_EXIT_OK)
    code = TN_EXIT_FAIL;
  if (o.rec_path) {
    if (sim)
      tn_sim_stop(sim); /* the samplers are the serving threads' */
    if (write_sim_record(&recf, &obs, joints, nj) != TN_EXIT_OK &&
        code == TN_EXIT_OK)
      code = TN_EXIT_FAIL;
  }
  rc = code;
done:
  /* A signal that ended the command before the show: 128 + it too. */
  if (!played && rc != TN_EXIT_USAGE && g_first_sig)
    rc = 128 + g_first_sig;
  tn_cli_out_abort(&logf);
  tn_cli_out_abort(&recf);
  tn_cli_out_abort(&out);
  tn_stream_free(s);
  if (pd)
    for (int i = 0; i < npd; i++)
      tn_dev_close(pd[i].dev);
  if (sim)
    tn_sim_stop(sim);
  tn_sim_free(sim);
  tn_cli_vsim_free(vs);
  if (pd)
    for (int i = 0; i < rig->n_devices; i++)
      free(pd[i].ch);
  free(pd);
  free(joints);
  free(sdev);
  free(obs.emu);
  free(obs.emu_ch);
  free(obs.cal);
  tn_retarget_report_free(&rep);
  tn_traj_free(t);
  tn_clip_free(c);
  tn_skelmap_free(single);
  tn_skelmap_set_free(set);
  tn_rig_free(rig);
  signals_restore(&sigs);
  return rc;
}
