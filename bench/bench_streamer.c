/* Streamer benchmark (issue 7), against the built-in emulators over ptys:
 *  1. per-tick CPU time of the streaming thread (CLOCK_THREAD_CPUTIME_ID:
 *     sampling, limiter, encoding and the write syscall) for 32 channels,
 *     on an SSC-32 (32 PWM outputs, one ASCII group move per tick) and on a
 *     Dynamixel bus of 32 servos (one Sync Write per tick); target <= 20 us;
 *  2. tick lateness p99 of the streamer against an empty loop thread
 *     sleeping to the same absolute deadlines at the same time (so both see
 *     the same machine), three runs; target: within 10 % (or within 10 us
 *     where both are a few microseconds: a percentage of nearly nothing);
 *  3. the achieved update rate on an emulated Dynamixel bus of 20 servos at
 *     1 Mbaud, Sync Write only, asked to run at the bus's computed capacity
 *     (tn_budget_check at 100 % load); target >= 95 %;
 *  4. (issue 11) tick lateness p50/p99/max of the real streamer at 100 Hz
 *     and 500 Hz, normal scheduling and SCHED_FIFO + mlockall, on an idle
 *     machine and under a CPU load this program makes itself (busy child
 *     processes plus one that churns memory), with the machine's load
 *     average, other programs' CPU use and hypervisor steal around every
 *     case, so a number from a shared machine says what it was measured
 *     against. Reported, not judged: there is no target, and the exit
 *     status does not depend on it (docs/bench-realtime.md has the method
 *     and the results).
 *
 * It is not a test: nothing here runs in ctest, and the numbers depend on
 * the machine and on whoever else uses it.
 *
 * usage: bench_streamer [SECONDS] [rt] [--lateness-only] [--case-s S]
 *                       [--spinners N] [--churn-mb M] [--quiet-wait S]
 *   SECONDS       per run of 1-3 (default 3)
 *   rt            1-3 with the streamer and the empty loop at SCHED_FIFO 50
 *                 with mlockall, when permitted (4 always runs both)
 *   --lateness-only  run 4 only
 *   --case-s S    seconds per case of 4 (default 20; 0 skips 4)
 *   --spinners N  busy processes of the load (default 2 x the cores)
 *   --churn-mb M  the memory churner's mapping, MiB (default 64; 0: none)
 *   --quiet-wait S  before each idle case of 4, wait up to S seconds for
 *                 the 1-minute load average to fall below 1.0 (default 0)
 */
#include "core/clock.h"
#include "core/err.h"
#include "core/traj.h"
#include "hw/budget.h"
#include "hw/device.h"
#include "hw/streamer.h"
#include "sim/sim.h"

#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/utsname.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define NMAX 32

static int g_rt;

typedef struct bus {
  tn_sim *sim;
  tn_dev *dev;
  tn_hw_option opts[4];
  tn_hw_device_config cfg, emu_cfg;
  tn_dev_channel ch[NMAX];
  char ids[256];
} bus;

static int bus_open(bus *b, const char *driver, int n, long baud) {
  memset(b, 0, sizeof *b);
  static char uri[64];
  snprintf(uri, sizeof uri, "serial:/dev/null?baud=%ld", baud);
  size_t len = 0;
  int pwm = !strcmp(driver, "ssc32");
  for (int i = 0; i < n; i++) {
    int id = pwm ? i : i + 1;
    len += (size_t)snprintf(b->ids + len, sizeof b->ids - len, "%s%d",
                            i ? "," : "", id);
    b->ch[i] = pwm ? (tn_dev_channel){id, 1500, 10 * 180 / M_PI, 500, 2500}
                   : (tn_dev_channel){id, 2048, 4096 / (2 * M_PI), 0, 4095};
  }
  int no = 0;
  if (!pwm)
    b->opts[no++] = (tn_hw_option){"ids", b->ids};
  b->emu_cfg = (tn_hw_device_config){.name = "bus",
                                     .driver = driver,
                                     .uri = uri,
                                     .options = b->opts,
                                     .n_options = no};
  tn_sim_options so = {.seed = 1};
  int rc = tn_sim_new(&b->sim, &b->emu_cfg, 1, &so, NULL);
  if (!rc)
    rc = tn_sim_start(b->sim, NULL);
  if (rc) {
    fprintf(stderr, "bench_streamer: sim %s: %s\n", driver, tn_strerror(rc));
    return rc;
  }
  b->cfg = (tn_hw_device_config){
      .name = "bus", .driver = driver, .uri = tn_sim_uri(b->sim, 0)};
  char msg[256];
  rc = tn_dev_open(&b->cfg, b->ch, n, &b->dev, msg, sizeof msg);
  if (rc)
    fprintf(stderr, "bench_streamer: open %s: %s\n", driver, msg);
  return rc;
}

static void bus_close(bus *b) {
  tn_dev_close(b->dev);
  tn_sim_stop(b->sim);
  tn_sim_free(b->sim);
}

/* n sinusoids well inside the limits (so the limiter has real work but no
 * clamping): one per channel, different frequencies. */
static tn_traj *make_traj(int n, double dur_s) {
  int nf = (int)(dur_s * 100) + 1;
  tn_traj *t;
  if (tn_traj_new(&t, n, nf, 0.01, NULL) != 0)
    return NULL;
  tn_traj_alloc_vel(t);
  for (int f = 0; f < nf; f++)
    for (int j = 0; j < n; j++) {
      double w = 1.0 + 0.1 * j, x = f * 0.01;
      t->pos[(size_t)f * (size_t)n + (size_t)j] = 0.4 * sin(w * x);
      t->vel[(size_t)f * (size_t)n + (size_t)j] = 0.4 * w * cos(w * x);
    }
  return t;
}

static int run_stream(bus *b, int n, double rate, double dur_s, double max_load,
                      tn_ns start_at, tn_stream_result *res,
                      tn_stream_device_stats *ds) {
  tn_traj *t = make_traj(n, dur_s);
  tn_stream_joint j[NMAX];
  for (int i = 0; i < n; i++)
    j[i] = (tn_stream_joint){.name = "j",
                             .lim = {-1, 1, 6, 60},
                             .traj_index = i,
                             .device = 0,
                             .channel = i};
  tn_stream_device dv = {.dev = b->dev};
  tn_stream_config c;
  tn_stream_config_init(&c);
  c.traj = t;
  c.joints = j;
  c.n_joints = n;
  c.devices = &dv;
  c.n_devices = 1;
  c.rate_hz = rate;
  c.max_load = max_load;
  c.start_at_ns = start_at;
  c.realtime = g_rt;
  c.safety.soft_start_s = 0;
  c.safety.watchdog_ms = 0;
  c.safety.stop = TN_STREAM_STOP_HOLD;
  tn_stream *s;
  char msg[512];
  int rc = tn_stream_new(&s, &c, msg, sizeof msg);
  if (rc) {
    fprintf(stderr, "bench_streamer: %s\n", msg);
    tn_traj_free(t);
    return rc;
  }
  rc = tn_stream_run(s, res);
  tn_stream_device_stats_get(s, 0, ds);
  tn_stream_free(s);
  tn_traj_free(t);
  return rc;
}

static int cmp_ns(const void *a, const void *b) {
  tn_ns x = *(const tn_ns *)a, y = *(const tn_ns *)b;
  return x < y ? -1 : x > y;
}

/* The reference: a thread that only sleeps to absolute deadlines, the
 * same ones as the streamer's, at the same time. */
typedef struct empty_loop {
  tn_ns start, period;
  long n;
  tn_ns *late;
} empty_loop;

static void *empty_main(void *arg) {
  empty_loop *e = arg;
  tn_ns d = e->start;
  for (long i = 0; i < e->n; i++, d += e->period) {
    struct timespec ts = {.tv_sec = (time_t)(d / TN_NS_PER_S),
                          .tv_nsec = (long)(d % TN_NS_PER_S)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) != 0)
      ;
    e->late[i] = tn_clock_now() - d;
  }
  return NULL;
}

/* The upper edge of the streamer's histogram bin holding x (streamer.c):
 * 1 us bins below 1024 us, 64 per octave above. */
static tn_ns bin_edge(tn_ns x) {
  long long us = x / TN_NS_PER_US;
  if (us < 1024)
    return (tn_ns)(us + 1) * TN_NS_PER_US;
  int k = 63 - __builtin_clzll((unsigned long long)us);
  long long w = 1LL << (k - 6);
  return (tn_ns)(((us >> (k - 6)) + 1) * w) * TN_NS_PER_US;
}

/* ---- 4. lateness under load ------------------------------------------- */

/* The load: busy processes (not threads, so that the streamer's mlockall
 * and page faults stay the benchmark's own) at normal priority, like the
 * compilers of a parallel build, and one process that maps, touches and
 * unmaps a buffer for ever: page faults, page zeroing and TLB flushes are
 * kernel work, which a non-preemptible kernel finishes before it runs even
 * a SCHED_FIFO thread. Children die with the benchmark (PR_SET_PDEATHSIG). */
#define LOAD_MAX 256

typedef struct load {
  pid_t pid[LOAD_MAX];
  int n;
} load;

static void child_init(pid_t parent) {
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (getppid() != parent)
    _exit(0);
}

static void spin_main(void) {
  volatile double x = 1;
  for (;;)
    x = x * 1.0000001 + 1e-9;
}

static void churn_main(size_t bytes) {
  long pg = sysconf(_SC_PAGESIZE);
  for (;;) {
    unsigned char *p = mmap(NULL, bytes, PROT_READ | PROT_WRITE,
                            MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED)
      _exit(1);
    for (size_t i = 0; i < bytes; i += (size_t)pg)
      p[i] = (unsigned char)i;
    munmap(p, bytes);
  }
}

static void load_stop(load *l) {
  for (int i = 0; i < l->n; i++)
    kill(l->pid[i], SIGKILL);
  for (int i = 0; i < l->n; i++)
    waitpid(l->pid[i], NULL, 0);
  l->n = 0;
}

static int load_start(load *l, int spinners, size_t churn_bytes) {
  l->n = 0;
  pid_t parent = getpid();
  int total = spinners + (churn_bytes > 0);
  for (int i = 0; i < total && l->n < LOAD_MAX; i++) {
    fflush(NULL);
    pid_t p = fork();
    if (p < 0) {
      perror("bench_streamer: fork");
      load_stop(l);
      return -1;
    }
    if (p == 0) {
      child_init(parent);
      if (i < spinners)
        spin_main();
      churn_main(churn_bytes);
    }
    l->pid[l->n++] = p;
  }
  return 0;
}

/* CPU seconds the load's children have used so far (/proc/PID/stat
 * utime + stime), so that "other programs" can be told apart from ours. */
static double load_cpu_s(const load *l) {
  double t = 0;
  long hz = sysconf(_SC_CLK_TCK);
  for (int i = 0; i < l->n; i++) {
    char path[64], buf[1024];
    snprintf(path, sizeof path, "/proc/%d/stat", (int)l->pid[i]);
    FILE *f = fopen(path, "r");
    if (!f)
      continue;
    size_t n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = '\0';
    const char *q = strrchr(buf, ')'); /* comm may hold spaces */
    unsigned long long ut = 0, st = 0;
    if (q && sscanf(q + 2,
                    "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u "
                    "%llu %llu",
                    &ut, &st) == 2)
      t += (double)(ut + st) / (double)hz;
  }
  return t;
}

/* The whole machine from /proc/stat, in seconds of CPU time. */
typedef struct machine {
  double wall_s, busy_s, steal_s, self_s, load_s, loadavg1;
} machine;

static void machine_read(machine *m, const load *l) {
  memset(m, 0, sizeof *m);
  m->wall_s = (double)tn_clock_now() * 1e-9;
  long hz = sysconf(_SC_CLK_TCK);
  FILE *f = fopen("/proc/stat", "r");
  if (f) {
    unsigned long long v[8] = {0};
    if (fscanf(f, "cpu %llu %llu %llu %llu %llu %llu %llu %llu", &v[0], &v[1],
               &v[2], &v[3], &v[4], &v[5], &v[6], &v[7]) == 8) {
      /* user nice system idle iowait irq softirq steal: busy is what is
       * neither idle nor waiting, steal is time the hypervisor ran someone
       * else on our virtual CPU (counted apart, not as busy). */
      m->busy_s = (double)(v[0] + v[1] + v[2] + v[5] + v[6]) / (double)hz;
      m->steal_s = (double)v[7] / (double)hz;
    }
    fclose(f);
  }
  f = fopen("/proc/loadavg", "r");
  if (f) {
    if (fscanf(f, "%lf", &m->loadavg1) != 1)
      m->loadavg1 = (double)NAN;
    fclose(f);
  }
  struct rusage ru;
  if (getrusage(RUSAGE_SELF, &ru) == 0)
    m->self_s = (double)ru.ru_utime.tv_sec +
                1e-6 * (double)ru.ru_utime.tv_usec +
                (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec;
  m->load_s = l ? load_cpu_s(l) : 0;
}

static double loadavg1_now(void) {
  machine m;
  machine_read(&m, NULL);
  return m.loadavg1;
}

/* Before an idle case: a shared machine's builds are the noise this
 * benchmark wants to keep out of the idle numbers, so wait for them. */
static void wait_quiet(double max_wait_s) {
  if (max_wait_s <= 0)
    return;
  tn_ns end = tn_clock_now() + (tn_ns)(max_wait_s * 1e9);
  double la = loadavg1_now();
  if (la < 1.0)
    return;
  printf("  waiting up to %.0f s for the load average (%.2f) to fall below "
         "1.0 ...",
         max_wait_s, la);
  fflush(stdout);
  while (la >= 1.0 && tn_clock_now() < end) {
    tn_clock_sleep_until(tn_clock_now() + 5 * TN_NS_PER_S, NULL);
    la = loadavg1_now();
  }
  printf(" %.2f after %.0f s\n", la,
         max_wait_s - (double)(end - tn_clock_now()) * 1e-9);
}

/* One case: the humanoid's bus (Dynamixel, 20 servos, 1 Mbaud, one Sync
 * Write per tick) as write-only wiring: no presence check, no read-backs,
 * no health polls, no watchdog, so the emulator never has to answer and
 * the link never waits for it: what is measured is the host waking the
 * streaming thread, not the emulator's thread answering under the same
 * load. */
typedef struct late_case {
  double rate_hz;
  int rt, loaded;
} late_case;

static int run_late_case(const late_case *lc, double dur_s, int spinners,
                         size_t churn_bytes) {
  enum { N = 20 };
  bus b;
  if (bus_open(&b, "dynamixel", N, 1000000))
    return -1;
  tn_traj *t = make_traj(N, dur_s);
  tn_stream_joint j[N];
  for (int i = 0; i < N; i++)
    j[i] = (tn_stream_joint){.name = "j",
                             .lim = {-1, 1, 6, 60},
                             .traj_index = i,
                             .device = 0,
                             .channel = i};
  tn_stream_device dv = {.dev = b.dev, .no_check = 1, .status_every = -1};
  tn_stream_config c;
  tn_stream_config_init(&c);
  c.traj = t;
  c.joints = j;
  c.n_joints = N;
  c.devices = &dv;
  c.n_devices = 1;
  c.rate_hz = lc->rate_hz;
  c.realtime = lc->rt;
  c.safety.soft_start_s = 0;
  c.safety.park_s = 0;
  c.safety.watchdog_ms = 0; /* measure, do not stop: max says what would */
  c.safety.stop = TN_STREAM_STOP_HOLD;
  tn_stream *s = NULL;
  char msg[512];
  int rc = t ? tn_stream_new(&s, &c, msg, sizeof msg) : TN_ENOMEM;
  if (!rc)
    rc = tn_stream_prepare(s);
  if (rc) {
    fprintf(stderr, "bench_streamer: %s\n", s ? tn_stream_errmsg(s) : msg);
    tn_stream_free(s);
    tn_traj_free(t);
    bus_close(&b);
    return -1;
  }
  load l = {.n = 0};
  machine m0, m1;
  double la_before = loadavg1_now();
  if (lc->loaded) {
    if (load_start(&l, spinners, churn_bytes)) {
      tn_stream_free(s);
      tn_traj_free(t);
      bus_close(&b);
      return -1;
    }
    /* Let the load reach its steady state (every child running, the
     * churner's mapping cycling) before the first tick. */
    tn_clock_sleep_until(tn_clock_now() + TN_NS_PER_S, NULL);
  }
  machine_read(&m0, &l);
  tn_stream_result r;
  memset(&r, 0, sizeof r);
  rc = tn_stream_start(s);
  if (!rc)
    tn_stream_wait(s, &r);
  machine_read(&m1, &l);
  load_stop(&l);
  double la_after = loadavg1_now();
  tn_stream_device_stats ds;
  tn_stream_device_stats_get(s, 0, &ds);
  if (rc)
    fprintf(stderr, "bench_streamer: start: %s\n", tn_stream_errmsg(s));
  tn_stream_free(s);
  tn_traj_free(t);
  bus_close(&b);
  /* mlockall(MCL_FUTURE) outlives the stream; the next normal case must
   * not inherit locked memory. */
  if (lc->rt)
    munlockall();
  if (rc)
    return -1;
  double wall = m1.wall_s - m0.wall_s,
         ncpu = (double)sysconf(_SC_NPROCESSORS_ONLN);
  double busy = m1.busy_s - m0.busy_s, self = m1.self_s - m0.self_s,
         ld = m1.load_s - m0.load_s, steal = m1.steal_s - m0.steal_s;
  double others = busy - self - ld;
  if (others < 0)
    others = 0; /* clock-tick rounding */
  char sched[16];
  snprintf(sched, sizeof sched, "%s%s", lc->rt ? "FIFO" : "normal",
           lc->rt && !r.rt_active ? "(refused)" : "");
  printf("  %-4s %3.0f Hz %-13s %6llu %7.3f %7.3f %8.3f %6llu | %6.2f %5.2f "
         "| %4.0f %% %6.2f %5.2f %5.1f %%%s\n",
         lc->loaded ? "load" : "idle", lc->rate_hz, sched,
         (unsigned long long)r.ticks, (double)r.late_p50_ns * 1e-6,
         (double)r.late_p99_ns * 1e-6, (double)r.late_max_ns * 1e-6,
         (unsigned long long)r.missed, la_before, la_after,
         100 * busy / (wall * ncpu), others / wall, ld / wall,
         100 * steal / (wall * ncpu),
         ds.write_errors ? " (write errors: the link blocked)" : "");
  if (r.rt_msg[0])
    printf("        (real-time: %s)\n", r.rt_msg);
  fflush(stdout);
  return 0;
}

/* What the OS will grant, so a reader of the results knows whether the
 * FIFO rows really ran at SCHED_FIFO and on what. */
static void print_machine(void) {
  char model[128] = "?";
  FILE *f = fopen("/proc/cpuinfo", "r");
  if (f) {
    char line[256];
    while (fgets(line, sizeof line, f))
      if (!strncmp(line, "model name", 10)) {
        const char *c = strchr(line, ':');
        if (c) {
          snprintf(model, sizeof model, "%s", c + 2);
          model[strcspn(model, "\n")] = '\0';
        }
        break;
      }
    fclose(f);
  }
  struct utsname u;
  if (uname(&u) != 0)
    snprintf(u.release, sizeof u.release, "?");
  struct rlimit rp, ml;
  getrlimit(RLIMIT_RTPRIO, &rp);
  getrlimit(RLIMIT_MEMLOCK, &ml);
  unsigned long long cap = 0;
  f = fopen("/proc/self/status", "r");
  if (f) {
    char line[256];
    while (fgets(line, sizeof line, f))
      if (sscanf(line, "CapEff: %llx", &cap) == 1)
        break;
    fclose(f);
  }
  long rt_runtime = -1;
  f = fopen("/proc/sys/kernel/sched_rt_runtime_us", "r");
  if (f) {
    if (fscanf(f, "%ld", &rt_runtime) != 1)
      rt_runtime = -1;
    fclose(f);
  }
  char lim[2][32];
  for (int k = 0; k < 2; k++) {
    rlim_t v = k ? ml.rlim_cur : rp.rlim_cur;
    if (v == RLIM_INFINITY)
      snprintf(lim[k], sizeof lim[k], "unlimited");
    else
      snprintf(lim[k], sizeof lim[k], "%llu", (unsigned long long)v);
  }
  printf("  machine: %ld cores, %s, Linux %s; uid %d, RLIMIT_RTPRIO %s, "
         "RLIMIT_MEMLOCK %s, CAP_SYS_NICE %s, CAP_IPC_LOCK %s, "
         "sched_rt_runtime_us %ld\n",
         sysconf(_SC_NPROCESSORS_ONLN), model, u.release, (int)getuid(), lim[0],
         lim[1], (cap >> 23) & 1 ? "yes" : "no", (cap >> 14) & 1 ? "yes" : "no",
         rt_runtime);
}

static void bench_lateness(double case_s, int spinners, size_t churn_bytes,
                           double quiet_wait_s) {
  printf("== 4. tick lateness, idle and under load, normal and SCHED_FIFO + "
         "mlockall: dynamixel, 20 servos, 1 Mbaud, Sync Write only, %.0f s "
         "per case\n",
         case_s);
  print_machine();
  printf("  load: %d busy processes%s", spinners,
         churn_bytes ? "" : ", no memory churner\n");
  if (churn_bytes)
    printf(" + 1 mapping, touching and unmapping %zu MiB in a loop, "
           "all at normal priority\n",
           churn_bytes >> 20);
  printf("  (loadavg1: the 1-minute load average before the case, and after "
         "it with the load stopped;\n   busy: all cores during the case; "
         "others, load: cores used by other programs and by the load;\n"
         "   steal: the hypervisor running someone else on our virtual "
         "CPUs)\n");
  printf("  case rate   sched          ticks  p50 ms  p99 ms   max ms missed "
         "| loadavg1 b/a  | busy   others  load steal\n");
  static const double rates[] = {100, 500};
  for (int loaded = 0; loaded < 2; loaded++)
    for (int k = 0; k < 2; k++)
      for (int rt = 0; rt < 2; rt++) {
        if (!loaded)
          wait_quiet(quiet_wait_s);
        late_case lc = {rates[k], rt, loaded};
        run_late_case(&lc, case_s, spinners, churn_bytes);
      }
}

int main(int argc, char **argv) {
  double dur = 3, case_s = 20, quiet_wait_s = 0;
  int lateness_only = 0;
  int spinners = 2 * (int)sysconf(_SC_NPROCESSORS_ONLN);
  long churn_mb = 64;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "rt"))
      g_rt = 1;
    else if (!strcmp(a, "--lateness-only"))
      lateness_only = 1;
    else if (!strcmp(a, "--case-s") && v)
      case_s = atof(argv[++i]);
    else if (!strcmp(a, "--spinners") && v)
      spinners = atoi(argv[++i]);
    else if (!strcmp(a, "--churn-mb") && v)
      churn_mb = atol(argv[++i]);
    else if (!strcmp(a, "--quiet-wait") && v)
      quiet_wait_s = atof(argv[++i]);
    else if (atof(a) > 0)
      dur = atof(a);
    else {
      fprintf(stderr, "usage: bench_streamer [SECONDS] [rt] "
                      "[--lateness-only] [--case-s S] [--spinners N] "
                      "[--churn-mb M] [--quiet-wait S]\n");
      return 2;
    }
  }
  if (spinners < 0 || spinners > LOAD_MAX - 1)
    spinners = 2;
  if (churn_mb < 0 || churn_mb > 4096)
    churn_mb = 64;
  size_t churn_bytes = (size_t)churn_mb << 20;
  if (lateness_only) {
    if (case_s > 0)
      bench_lateness(case_s, spinners, churn_bytes, quiet_wait_s);
    return 0;
  }
  printf("scheduling: %s\n", g_rt ? "SCHED_FIFO 50 + mlockall (when "
                                    "permitted)"
                                  : "normal");
  int fails = 0;

  printf("== 1. per-tick CPU time, 32 channels, 200 Hz, %.0f s\n", dur);
  const char *drivers[] = {"ssc32", "dynamixel"};
  const long bauds[] = {921600, 1000000};
  for (int k = 0; k < 2; k++) {
    bus b;
    if (bus_open(&b, drivers[k], 32, bauds[k]))
      return 1;
    tn_stream_result r;
    tn_stream_device_stats ds;
    run_stream(&b, 32, 200, dur, 1.0, 0, &r, &ds);
    printf("  %-9s %llu ticks: cpu mean %.1f us, max %.1f us (target mean "
           "<= 20 us: %s); %zu bytes per tick\n",
           drivers[k], (unsigned long long)r.ticks, r.cpu_mean_us, r.cpu_max_us,
           r.cpu_mean_us <= 20 ? "ok" : "MISSED", ds.budget.wire.tx_bytes);
    fails += r.cpu_mean_us > 20;
    bus_close(&b);
  }

  printf("== 2. tick lateness p99, streamer (dynamixel, 32 servos) vs an "
         "empty loop, 200 Hz\n");
  {
    bus b;
    if (bus_open(&b, "dynamixel", 32, 1000000))
      return 1;
    double ratio_sum = 0;
    int worst_ok = 1;
    for (int rep = 0; rep < 3; rep++) {
      empty_loop e = {tn_clock_now() + 200 * TN_NS_PER_MS, 5 * TN_NS_PER_MS,
                      (long)(200 * dur), NULL};
      e.late = malloc(sizeof *e.late * (size_t)e.n);
      pthread_t th;
      pthread_attr_t at;
      pthread_attr_init(&at);
      if (g_rt) {
        struct sched_param sp = {.sched_priority = 50};
        pthread_attr_setinheritsched(&at, PTHREAD_EXPLICIT_SCHED);
        pthread_attr_setschedpolicy(&at, SCHED_FIFO);
        pthread_attr_setschedparam(&at, &sp);
      }
      if (pthread_create(&th, &at, empty_main, &e) != 0)
        pthread_create(&th, NULL, empty_main, &e);
      pthread_attr_destroy(&at);
      tn_stream_result r;
      tn_stream_device_stats ds;
      run_stream(&b, 32, 200, dur, 1.0, e.start, &r, &ds);
      pthread_join(th, NULL);
      qsort(e.late, (size_t)e.n, sizeof *e.late, cmp_ns);
      tn_ns ep = bin_edge(e.late[(size_t)ceil(0.99 * (double)e.n) - 1]);
      free(e.late);
      double ratio = (double)r.late_p99_ns / (double)ep;
      int ok = ratio <= 1.10 || r.late_p99_ns - ep <= 10 * TN_NS_PER_US;
      worst_ok &= ok;
      ratio_sum += ratio;
      printf("  run %d: empty loop p99 %.3f ms, streamer p99 %.3f ms "
             "(p50 %.3f, max %.3f, %llu missed): %.2fx %s\n",
             rep + 1, (double)ep * 1e-6, (double)r.late_p99_ns * 1e-6,
             (double)r.late_p50_ns * 1e-6, (double)r.late_max_ns * 1e-6,
             (unsigned long long)r.missed, ratio, ok ? "ok" : "MISSED");
    }
    printf("  mean ratio %.2f (target <= 1.10)\n", ratio_sum / 3);
    fails += !worst_ok;
    bus_close(&b);
  }

  printf("== 3. achieved rate at the computed capacity: dynamixel, 20 "
         "servos, 1 Mbaud, Sync Write only\n");
  {
    bus b;
    if (bus_open(&b, "dynamixel", 20, 1000000))
      return 1;
    tn_budget_report br;
    tn_budget_check(b.dev, 20, 0, 100, 0, 1.0, &br);
    double cap = 1e9 / (double)br.tick_ns;
    printf("  %zu bytes per Sync Write, %.1f us on the wire: capacity %.1f "
           "Hz\n",
           br.wire.tx_bytes, (double)br.tick_ns * 1e-3, cap);
    tn_stream_result r;
    tn_stream_device_stats ds;
    int rc = run_stream(&b, 20, floor(cap * 10) / 10, dur, 1.0, 0, &r, &ds);
    double achieved = r.duration_s > 0 ? (double)ds.ticks / r.duration_s : 0;
    double bytes = ds.tx_bytes_per_s / (double)br.wire.tx_bytes;
    printf("  asked %.1f Hz: %llu writes in %.3f s = %.1f Hz (%.1f %% of "
           "capacity; link bytes say %.1f writes/s), %llu missed deadlines, "
           "p99 lateness %.3f ms, rc %d: %s\n",
           floor(cap * 10) / 10, (unsigned long long)ds.ticks, r.duration_s,
           achieved, 100 * achieved / cap, bytes, (unsigned long long)r.missed,
           (double)r.late_p99_ns * 1e-6, rc,
           achieved >= 0.95 * cap ? "ok" : "MISSED");
    fails += achieved < 0.95 * cap;
    bus_close(&b);
  }
  /* 1-3 ran under g_rt's mlockall: 4 starts its normal cases unlocked. */
  if (g_rt)
    munlockall();
  if (case_s > 0)
    bench_lateness(case_s, spinners, churn_bytes, quiet_wait_s);
  return fails ? 1 : 0;
}
