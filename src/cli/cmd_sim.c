/* `tendon sim`: serve emulated devices on pseudo-terminals until SIGINT or
 * SIGTERM, for dry runs and for tests. A bare bus from the command line
 * (--driver, --ids, --baud), or one emulator per device of a rig file
 * (--rig), with faults, a recording of every channel and byte traces.
 * It prints "NAME URI" per device, then "ready", and waits. It does not
 * stream anything itself: point `tendon play` (or any program) at the URIs. */
#include "cli/cli.h"
#include "cli/cli_sim.h"

#include "core/err.h"
#include "core/log.h"
#include "rig/rig.h"
#include "sim/sim.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define MAX_FAULTS 64
#define MAX_OPTS 32

/* mkdir -p: every missing component of path, so --trace can name a new
 * folder. Returns 0 or -1 with errno (ENOTDIR when a component is a file). */
static int mkdir_p(const char *path) {
  size_t n = strlen(path);
  char *buf = malloc(n + 1);
  if (!buf) {
    errno = ENOMEM;
    return -1;
  }
  memcpy(buf, path, n + 1);
  int rc = 0;
  for (size_t i = 1; i <= n && rc == 0; i++) {
    if (buf[i] != '/' && buf[i] != '\0')
      continue;
    char c = buf[i];
    buf[i] = '\0';
    struct stat st;
    if (mkdir(buf, 0777) != 0) {
      if (errno != EEXIST)
        rc = -1;
      else if (stat(buf, &st) != 0 || !S_ISDIR(st.st_mode)) {
        errno = ENOTDIR;
        rc = -1;
      }
    }
    buf[i] = c;
  }
  free(buf);
  return rc;
}

static void usage(FILE *f) {
  fprintf(f,
      "usage: tendon sim --driver DRIVER [--ids LIST] [--baud N] [--name NAME]\n"
      "                  [--opt KEY=VALUE]... [common options]\n"
      "       tendon sim --rig FILE [common options]\n"
      "common options: [--fault SPEC]... [--record OUT.csv] [--record-hz N]\n"
      "                [--trace DIR] [--seed N] [--json]\n"
      "\n"
      "Serve emulated devices on pseudo-terminals until SIGINT, SIGTERM,\n"
      "SIGHUP or SIGQUIT. Prints one line per device, NAME URI\n"
      "(serial:/dev/pts/N?baud=B), then 'ready'. On any of those signals\n"
      "writes the recording (--record; the file is created before serving,\n"
      "so a bad path fails at once) and exits 0, or 1 if it could not be\n"
      "written. A fault spec that does not parse, or names no device, is a\n"
      "usage error (exit 2).\n"
      "\n"
      "  --driver D      maestro, dynamixel, ssc32, feetech or lx16a\n"
      "  --ids LIST      bus servo IDs, e.g. 1-6 or 1,2,5 (default 1)\n"
      "  --baud N        line rate of the wire-time model\n"
      "  --name NAME     device name (default: bus)\n"
      "  --opt K=V       any emulator option (docs/simulator.md)\n"
      "  --rig FILE      one emulator per device of the rig; the recording\n"
      "                  has one column per rig joint, in degrees\n"
      "  --fault SPEC    [DEVICE:]drop:P | corrupt:P | latency:DUR |\n"
      "                  silent:T+U | overload:ID@T | overheat:ID@T |\n"
      "                  stall:ID@T | brownout@T  (repeatable)\n"
      "  --record FILE   CSV of every channel's simulated position\n"
      "  --record-hz N   samples per second (default 100)\n"
      "  --trace DIR     DIR/<device>.trace: timestamped bytes per link\n"
      "  --seed N        seed for the faults (default 0)\n"
      "  --json          print the device lines as JSON objects\n");
}

/* The signals that end serving: Ctrl-C, kill, the terminal closing (SIGHUP)
 * and Ctrl-\ all stop the simulator and write the recording. */
static void end_signals(sigset_t *set) {
  sigemptyset(set);
  sigaddset(set, SIGINT);
  sigaddset(set, SIGTERM);
  sigaddset(set, SIGHUP);
  sigaddset(set, SIGQUIT);
}

static int wait_for_signal(void) {
  sigset_t set;
  end_signals(&set);
  int sig = 0;
  while (sigwait(&set, &sig) != 0) {
  }
  return sig;
}

/* A --fault DEVICE:... must name a device of this run. Returns 0, or
 * TN_EXIT_USAGE after printing "--fault SPEC: no device 'X' (devices: a,
 * b)". */
static int check_fault_devices(const char *const *faults, int n_faults,
                               const tn_hw_device_config *cfgs, int n_dev) {
  for (int f = 0; f < n_faults; f++) {
    tn_sim_fault ft;
    if (tn_sim_fault_parse(faults[f], &ft) != 0 || !ft.device[0])
      continue;
    int found = 0;
    for (int i = 0; i < n_dev && !found; i++)
      found = cfgs[i].name && !strcmp(cfgs[i].name, ft.device);
    if (found)
      continue;
    char names[512];
    size_t len = 0;
    names[0] = '\0';
    for (int i = 0; i < n_dev && len + 2 < sizeof names; i++) {
      int w = snprintf(names + len, sizeof names - len, "%s%s", i ? ", " : "",
                       cfgs[i].name ? cfgs[i].name : "?");
      if (w < 0)
        break;
      len += (size_t)w;
    }
    if (len >= sizeof names)
      strcpy(names + sizeof names - 4, "...");
    return tn_cli_usage_error("sim", "--fault %s: no device '%s' (devices: %s)",
                              faults[f], ft.device, names);
  }
  return 0;
}

int tn_cmd_sim(int argc, char **argv) {
  const char *driver = NULL, *ids = NULL, *baud = NULL, *name = "bus";
  const char *rig_path = NULL, *record = NULL, *trace = NULL, *seed_s = NULL;
  const char *hz_s = NULL;
  const char *faults[MAX_FAULTS];
  int n_faults = 0;
  char *opt_kv[MAX_OPTS];
  int n_opt = 0;
  int json = 0;
  for (int i = 1; i < argc; i++) {
    const char *v = NULL;
    int m;
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage(stdout);
      return TN_EXIT_OK;
    }
    if (!strcmp(argv[i], "--json")) {
      json = 1;
      continue;
    }
#define OPT(flag, var)                                                         \
  if ((m = tn_cli_opt(argc, argv, &i, flag, &v)) != 0) {                       \
    if (m < 0)                                                                 \
      return TN_EXIT_USAGE;                                                    \
    var = v;                                                                   \
    continue;                                                                  \
  }
    OPT("--driver", driver)
    OPT("--ids", ids)
    OPT("--baud", baud)
    OPT("--name", name)
    OPT("--rig", rig_path)
    OPT("--record", record)
    OPT("--record-hz", hz_s)
    OPT("--trace", trace)
    OPT("--seed", seed_s)
#undef OPT
    if ((m = tn_cli_opt(argc, argv, &i, "--fault", &v)) != 0) {
      if (m < 0)
        return TN_EXIT_USAGE;
      if (n_faults == MAX_FAULTS)
        return tn_cli_usage_error("sim", "at most %d --fault", MAX_FAULTS);
      faults[n_faults++] = v;
      continue;
    }
    if ((m = tn_cli_opt(argc, argv, &i, "--opt", &v)) != 0) {
      if (m < 0)
        return TN_EXIT_USAGE;
      if (n_opt == MAX_OPTS || !strchr(v, '=') || v[0] == '=')
        return tn_cli_usage_error("sim", "--opt wants KEY=VALUE, got '%s'",
                                  v);
      opt_kv[n_opt++] = (char *)v;
      continue;
    }
    return tn_cli_usage_error("sim", "unknown argument '%s'", argv[i]);
  }
  if (!driver == !rig_path)
    return tn_cli_usage_error("sim", "give either --driver or --rig");
  if (rig_path && (ids || baud || n_opt))
    return tn_cli_usage_error("sim", "--ids, --baud and --opt are for "
                                     "--driver; a rig names its own devices");
  unsigned long long seed = 0;
  if (seed_s) {
    char *end;
    errno = 0;
    seed = strtoull(seed_s, &end, 0);
    if (end == seed_s || *end || errno || seed_s[0] == '-')
      return tn_cli_usage_error("sim", "--seed wants a non-negative integer");
  }
  double hz = 100;
  if (hz_s && (tn_cli_parse_double(hz_s, &hz) != 0 || hz <= 0 || hz > 10000))
    return tn_cli_usage_error("sim", "--record-hz wants a rate in (0, 10000]");
  for (int f = 0; f < n_faults; f++) {
    tn_sim_fault ft;
    if (tn_sim_fault_parse(faults[f], &ft) != 0)
      return tn_cli_usage_error("sim", "bad fault spec '%s' (see --help)",
                                faults[f]);
  }
  if (driver && !tn_emu_supported(driver))
    return tn_cli_usage_error("sim",
                              "no emulator for driver '%s' (maestro, "
                              "dynamixel, ssc32, feetech, lx16a)",
                              driver);

  tn_log_set_sink(tn_log_sink_stderr, NULL);
  tn_log_set_level(TN_LOG_WARN);

  /* The outputs before anything is served: a --record into a missing folder
   * fails now, not after an hour of recording. */
  tn_cli_out rec, out;
  memset(&rec, 0, sizeof rec);
  if (record && tn_cli_out_open(&rec, record) != 0)
    return TN_EXIT_FAIL;
  if (tn_cli_out_open(&out, "-") != 0) {
    tn_cli_out_abort(&rec);
    return TN_EXIT_FAIL;
  }

  tn_rig *rig = NULL;
  tn_cli_emu_config *devs = NULL;
  int n_dev = 0;
  int status = TN_EXIT_FAIL;
  tn_hw_option kv[MAX_OPTS + 2];
  tn_hw_device_config *cfgs = NULL;
  if (rig_path) {
    tn_diag d;
    tn_diag_init(&d);
    int rc = tn_rig_load_file(rig_path, &d, &rig);
    tn_cli_print_diag(&d);
    tn_diag_free(&d);
    if (rc != 0) {
      status = tn_cli_fail("%s: %s", rig_path, tn_strerror(rc));
      goto out;
    }
    n_dev = rig->n_devices;
    if (n_dev == 0) {
      status = tn_cli_fail("%s: the rig has no devices", rig_path);
      goto out;
    }
  } else {
    n_dev = 1;
  }
  devs = calloc((size_t)n_dev, sizeof *devs);
  cfgs = calloc((size_t)n_dev, sizeof *cfgs);
  if (!devs || !cfgs) {
    status = tn_cli_fail("out of memory");
    goto out;
  }
  if (rig) {
    for (int i = 0; i < n_dev; i++) {
      if (tn_cli_emu_config_from_rig(rig, i, 0, &devs[i]) != 0 ||
          !tn_emu_supported(devs[i].cfg.driver)) {
        status = tn_cli_fail("%s: device '%s': no emulator for driver '%s'",
                             rig_path, rig->devices[i].name,
                             rig->devices[i].driver);
        goto out;
      }
      cfgs[i] = devs[i].cfg;
    }
  } else {
    int n = 0;
    for (int k = 0; k < n_opt; k++) {
      char *eq = strchr(opt_kv[k], '=');
      *eq = '\0';
      kv[n].key = opt_kv[k];
      kv[n].value = eq + 1;
      n++;
    }
    if (ids) {
      kv[n].key = "ids";
      kv[n++].value = ids;
    }
    if (baud) {
      kv[n].key = "baud";
      kv[n++].value = baud;
    }
    cfgs[0] = (tn_hw_device_config){.name = name, .driver = driver,
                                    .uri = "sim", .options = kv,
                                    .n_options = n};
  }

  if ((status = check_fault_devices(faults, n_faults, cfgs, n_dev)) != 0)
    goto out;
  status = TN_EXIT_FAIL;
  if (trace && mkdir_p(trace) != 0) {
    status = tn_cli_fail("--trace %s: cannot create the folder: %s", trace,
                         strerror(errno));
    goto out;
  }
  tn_sim_options so = {.seed = seed, .faults = faults, .n_faults = n_faults,
                       .record_hz = record ? hz : 0, .trace_dir = trace};
  tn_sim *sim = NULL;
  int rc = tn_sim_new(&sim, cfgs, n_dev, &so, NULL);
  if (rc != 0) {
    if (rc == TN_EINVAL)
      status = tn_cli_fail("cannot start the simulator: a bad device option "
                           "(above) or a fault naming no device");
    else
      status = tn_cli_fail("cannot start the simulator: %s", tn_strerror(rc));
    goto out;
  }
  if (rig && record) {
    for (int c = 0; c < rig->n_channels; c++) {
      const tn_rig_channel *ch = &rig->channels[c];
      char col[160];
      snprintf(col, sizeof col, "%s.%ld", rig->devices[ch->device].name,
               ch->channel);
      tn_sim_calib cal = {ch->zero, ch->units_per_rad * M_PI / 180.0};
      if (tn_sim_set_column(sim, col, rig->joints[ch->joint].name, cal) != 0)
        fprintf(stderr, "tendon: warning: joint %s: no channel %s in the "
                        "simulator\n",
                rig->joints[ch->joint].name, col);
    }
  }

  /* SIGINT/SIGTERM are taken by sigwait below; block them before any
   * thread starts so none of them receives the signal instead. */
  sigset_t set;
  end_signals(&set);
  sigprocmask(SIG_BLOCK, &set, NULL);
  signal(SIGPIPE, SIG_IGN);
  int os_err = 0;
  rc = tn_sim_start(sim, &os_err);
  if (rc != 0) {
    status = tn_cli_fail("cannot open the endpoints: %s%s%s", tn_strerror(rc),
                         os_err ? ": " : "", os_err ? strerror(os_err) : "");
    tn_sim_free(sim);
    goto out;
  }
  FILE *f = out.f;
  for (int i = 0; i < n_dev; i++) {
    if (json) {
      fputs("{\"name\":", f);
      tn_cli_json_str(f, tn_sim_device_name(sim, i));
      fputs(",\"driver\":", f);
      tn_cli_json_str(f, cfgs[i].driver);
      fputs(",\"uri\":", f);
      tn_cli_json_str(f, tn_sim_uri(sim, i));
      fputs("}\n", f);
    } else {
      fprintf(f, "%s %s\n", tn_sim_device_name(sim, i), tn_sim_uri(sim, i));
    }
  }
  fputs(json ? "{\"ready\":true}\n" : "ready\n", f);
  /* Nobody learns the URIs when stdout is lost: do not serve blind. */
  if (tn_cli_out_flush(&out) != 0) {
    tn_sim_stop(sim);
    tn_sim_free(sim);
    goto out;
  }
  wait_for_signal();
  tn_sim_stop(sim);
  status = tn_cli_out_commit(&out);
  if (record) {
    int wr = tn_sim_write_csv(sim, rec.f);
    if (wr != 0 && wr != TN_EIO) {
      tn_cli_fail("%s: %s", record, tn_strerror(wr));
      tn_cli_out_abort(&rec);
      status = TN_EXIT_FAIL;
    } else if (wr == TN_EIO || tn_cli_out_check(&rec) != 0) {
      tn_cli_out_fail(&rec);
      tn_cli_out_abort(&rec);
      status = TN_EXIT_FAIL;
    } else if (tn_cli_out_commit(&rec) != TN_EXIT_OK) {
      status = TN_EXIT_FAIL;
    }
  }
  tn_sim_free(sim);
out:
  tn_cli_out_abort(&out);
  tn_cli_out_abort(&rec);
  free(devs);
  free(cfgs);
  tn_rig_free(rig);
  return status;
}
