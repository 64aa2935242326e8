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
 *     (tn_budget_check at 100 % load); target >= 95 %.
 *
 * usage: bench_streamer [SECONDS] [rt]   (per run, default 3; rt: the
 * streamer and the empty loop both at SCHED_FIFO 50 with mlockall, when
 * permitted) */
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
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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
  b->emu_cfg = (tn_hw_device_config){.name = "bus", .driver = driver,
                                     .uri = uri, .options = b->opts,
                                     .n_options = no};
  tn_sim_options so = {.seed = 1};
  int rc = tn_sim_new(&b->sim, &b->emu_cfg, 1, &so, NULL);
  if (!rc)
    rc = tn_sim_start(b->sim, NULL);
  if (rc) {
    fprintf(stderr, "bench_streamer: sim %s: %s\n", driver, tn_strerror(rc));
    return rc;
  }
  b->cfg = (tn_hw_device_config){.name = "bus", .driver = driver,
                                 .uri = tn_sim_uri(b->sim, 0)};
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

static int run_stream(bus *b, int n, double rate, double dur_s,
                      double max_load, tn_ns start_at, tn_stream_result *res,
                      tn_stream_device_stats *ds) {
  tn_traj *t = make_traj(n, dur_s);
  tn_stream_joint j[NMAX];
  for (int i = 0; i < n; i++)
    j[i] = (tn_stream_joint){.name = "j", .lim = {-1, 1, 6, 60},
                             .traj_index = i, .device = 0, .channel = i};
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

int main(int argc, char **argv) {
  double dur = argc > 1 ? atof(argv[1]) : 3;
  if (!(dur > 0))
    dur = 3;
  g_rt = argc > 2 && !strcmp(argv[2], "rt");
  printf("scheduling: %s\n", g_rt ? "SCHED_FIFO 50 + mlockall (when "
                                     "permitted)" : "normal");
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
           drivers[k], (unsigned long long)r.ticks, r.cpu_mean_us,
           r.cpu_max_us, r.cpu_mean_us <= 20 ? "ok" : "MISSED",
           ds.budget.wire.tx_bytes);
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
           achieved, 100 * achieved / cap, bytes,
           (unsigned long long)r.missed, (double)r.late_p99_ns * 1e-6, rc,
           achieved >= 0.95 * cap ? "ok" : "MISSED");
    fails += achieved < 0.95 * cap;
    bus_close(&b);
  }
  return fails ? 1 : 0;
}
