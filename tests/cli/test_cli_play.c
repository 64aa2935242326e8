/* `tendon play` end to end: the demo clip on every example rig in
 * config/rigs against the built-in emulators (--sim), the tick log checked
 * against the rig's limits (every command inside the range, every step
 * within vel * dt, every second difference within acc * dt^2, the soft
 * start beginning at the reported start pose, the stop behaviour at the
 * end), the simulated puppet following within a tolerance derived from the
 * emulator's servo model, SIGINT (and SIGTERM) to the child at seeded
 * random times: prompt exit with 130 (143), the stop behaviour done,
 * nothing beyond limits; a silent device and a noisy bus; every shared clip
 * on every rig. */
#define _DEFAULT_SOURCE 1
#include "testutil.h"

#include "core/diag.h"
#include "rig/rig.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define RAD2DEG (180.0 / M_PI)

typedef struct csv {
  int ncol;
  char **names;
  long nrow;
  double *v; /* nrow * ncol, NAN for empty cells */
} csv;

static void csv_free(csv *c) {
  for (int i = 0; i < c->ncol; i++)
    free(c->names[i]);
  free(c->names);
  free(c->v);
}

static void csv_parse(const char *text, csv *c) {
  memset(c, 0, sizeof *c);
  const char *p = text;
  const char *eol = strchr(p, '\n');
  assert_non_null(eol);
  for (const char *q = p; q < eol; q++)
    c->ncol += *q == ',';
  c->ncol++;
  c->names = calloc((size_t)c->ncol, sizeof *c->names);
  for (int i = 0; i < c->ncol; i++) {
    const char *e = p;
    while (e < eol && *e != ',')
      e++;
    c->names[i] = strndup(p, (size_t)(e - p));
    p = e + 1;
  }
  p = eol + 1;
  long cap = 1024;
  c->v = malloc((size_t)cap * (size_t)c->ncol * sizeof(double));
  while (*p) {
    if (c->nrow == cap) {
      cap *= 2;
      c->v = realloc(c->v, (size_t)cap * (size_t)c->ncol * sizeof(double));
    }
    for (int i = 0; i < c->ncol; i++) {
      char *end;
      double x = strtod(p, &end);
      c->v[(size_t)c->nrow * (size_t)c->ncol + (size_t)i] =
          end == p ? (double)NAN : x;
      p = end;
      if (*p == ',')
        p++;
    }
    assert_true(*p == '\n');
    p++;
    c->nrow++;
  }
}

static int csv_col(const csv *c, const char *name) {
  for (int i = 0; i < c->ncol; i++)
    if (!strcmp(c->names[i], name))
      return i;
  return -1;
}

static double cell(const csv *c, long r, int col) {
  return c->v[(size_t)r * (size_t)c->ncol + (size_t)col];
}

/* The number after "key": in the JSON object of joint `joint`. */
static double json_joint(const char *json, const char *joint,
                         const char *key) {
  char pat[128];
  snprintf(pat, sizeof pat, "{\"name\": \"%s\", \"retarget", joint);
  const char *p = strstr(json, pat);
  assert_non_null(p);
  const char *end = strchr(p, '}');
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  const char *k = strstr(p, pat);
  assert_true(k && k < end);
  k += strlen(pat);
  if (!strncmp(k, "null", 4))
    return (double)NAN;
  return strtod(k, NULL);
}

static double json_top(const char *json, const char *key) {
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\": ", key);
  const char *k = strstr(json, pat);
  assert_non_null(k);
  return strtod(k + strlen(pat), NULL);
}

/* What the emulators' servo models do to a command (sim/emu_*.c): the PWM
 * boards apply a new pulse width at the next 20 ms frame; every servo
 * follows with a first-order lag. */
static void servo_model(const char *driver, double *period_s, double *tau_s,
                        double *max_vel_units) {
  *period_s = 0;
  *max_vel_units = 0;
  if (!strcmp(driver, "maestro")) {
    *period_s = 0.020, *tau_s = 0.010, *max_vel_units = 16000;
  } else if (!strcmp(driver, "ssc32")) {
    *period_s = 0.020, *tau_s = 0.010, *max_vel_units = 4000;
  } else if (!strcmp(driver, "dynamixel")) {
    *tau_s = 0.005;
  } else if (!strcmp(driver, "feetech")) {
    *tau_s = 0.008;
  } else {
    *tau_s = 0.010; /* lx16a */
  }
}

static tn_rig *load_rig(const char *path) {
  tn_rig *r = NULL;
  tn_diag d;
  tn_diag_init(&d);
  int rc = tn_rig_load_file(path, &d, &r);
  tn_diag_free(&d);
  assert_int_equal(rc, 0);
  return r;
}

/* The log's commands against the rig: range, velocity, acceleration, start
 * at the start pose, stop behaviour at the end. */
static void check_log(const tn_rig *r, const csv *c, const char *json,
                      double dt, int stopped) {
  assert_true(c->nrow > 10);
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_joint *j = &r->joints[r->channels[k].joint];
    char name[160];
    snprintf(name, sizeof name, "%s_cmd", j->name);
    int col = csv_col(c, name);
    assert_true(col > 0);
    /* The log has 4 decimals of a degree: allow the rounding. */
    const double eps = 1e-4;
    double lo = j->min_rad * RAD2DEG, hi = j->max_rad * RAD2DEG;
    double vmax = j->vel_rad_s * RAD2DEG * dt, amax = j->acc_rad_s2 * RAD2DEG *
                                                      dt * dt;
    for (long i = 0; i < c->nrow; i++) {
      double x = cell(c, i, col);
      if (!(x >= lo - eps && x <= hi + eps)) {
        fprintf(stderr, "%s row %ld: %g outside %g..%g\n", name, i, x, lo, hi);
        fail();
      }
      if (i >= 1 && fabs(x - cell(c, i - 1, col)) > vmax + 2 * eps) {
        fprintf(stderr, "%s row %ld: step %g > %g\n", name, i,
                fabs(x - cell(c, i - 1, col)), vmax);
        fail();
      }
      if (i >= 2) {
        double a = fabs(x - 2 * cell(c, i - 1, col) + cell(c, i - 2, col));
        if (a > amax + 4 * eps) {
          fprintf(stderr, "%s row %ld: 2nd difference %g > %g\n", name, i, a,
                  amax);
          fail();
        }
      }
    }
    /* The soft start begins one tick of acceleration from the start pose:
     * it never jumps. */
    double start = json_joint(json, j->name, "start_deg");
    assert_true(fabs(cell(c, 0, col) - start) <= amax + 2 * eps);
    double last = cell(c, c->nrow - 1, col);
    if (r->safety.stop == TN_RIG_STOP_RAMP_TO_REST) {
      assert_true(fabs(last - j->rest_rad * RAD2DEG) <= 2 * eps);
    } else if (r->safety.stop == TN_RIG_STOP_HOLD) {
      assert_true(fabs(last - cell(c, c->nrow - 2, col)) <= 2 * eps);
    }
    (void)stopped;
  }
}

/* The simulated puppet follows the commands within what its servo model
 * allows: a command waits up to one tick (it is read back right after it is
 * sent, before the servo has it) plus one PWM frame, then the lag behind a
 * ramp is vel * tau (3 tau covers the transient), plus the host's lateness
 * twice (the streamer's ticks are late, and the emulator's thread that moves
 * the simulated servo is descheduled by the same load: a loaded CI runner
 * under ASan showed both), plus two device quanta of rounding. */
static void check_tracking(const tn_rig *r, const char *json, double dt) {
  double late = json_top(json, "max") * 1e-3; /* late_ms.max: first "max" */
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_channel *ch = &r->channels[k];
    const tn_rig_joint *j = &r->joints[ch->joint];
    double period, tau, max_vel_units;
    servo_model(r->devices[ch->device].driver, &period, &tau, &max_vel_units);
    double upd = fabs(ch->units_per_rad) / RAD2DEG;
    double vel_deg = j->vel_rad_s * RAD2DEG;
    /* The model's assumption: the servo itself is faster than the joint. */
    if (max_vel_units > 0)
      assert_true(max_vel_units / upd >= vel_deg);
    double tol = vel_deg * (dt + period + 3 * tau + 2 * late) + 2 / upd + 0.01;
    double got = json_joint(json, j->name, "track_max_deg");
    if (isnan(got))
      continue; /* a joint the clip never moves may have no sample */
    if (got > tol) {
      fprintf(stderr, "%s: %s tracking %.3f deg > %.3f deg\n", r->name,
              j->name, got, tol);
      fail();
    }
  }
}


static void test_play_every_rig(void **state) {
  (void)state;
  char dir[4096];
  snprintf(dir, sizeof dir, "%s/config/rigs", tn_test_source_dir());
  DIR *d = opendir(dir);
  assert_non_null(d);
  char *tmp = tn_test_tmpdir();
  struct dirent *e;
  int played = 0;
  while ((e = readdir(d)) != NULL) {
    size_t l = strlen(e->d_name);
    if (l < 6 || strcmp(e->d_name + l - 5, ".yaml"))
      continue;
    char rig_path[8192], log_path[8192];
    snprintf(rig_path, sizeof rig_path, "%s/%s", dir, e->d_name);
    snprintf(log_path, sizeof log_path, "%s/%s.csv", tmp, e->d_name);
    tn_rig *r = load_rig(rig_path);
    char *out = NULL, *err = NULL;
    /* --watchdog 1000: the rigs' 100..300 ms host watchdogs are right for
     * a puppet and wrong for a CI machine running sanitizers beside other
     * suites; a stall is not what this test is about (test_streamer's
     * host-watchdog case is). */
    int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                            rig_path, "--sim", "--json", "--log", log_path,
                            "--watchdog", "1000", NULL);
    if (rc != 0)
      fprintf(stderr, "%s: exit %d\n%s\n%s\n", e->d_name, rc, out, err);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "\"end\": \"done\""));
    assert_non_null(strstr(out, "\"stop_settled\": true"));
    assert_non_null(strstr(out, "\"faults\": 0"));
    char *text = tn_test_read_file(log_path, NULL);
    assert_non_null(text);
    csv c;
    csv_parse(text, &c);
    double dt = 1.0 / r->rate_hz;
    /* Row times are the nominal tick times: one tick apart. */
    assert_true(fabs(cell(&c, 1, 0) - cell(&c, 0, 0) - dt) < 1e-6);
    check_log(r, &c, out, dt, 0);
    check_tracking(r, out, dt);
    csv_free(&c);
    free(text);
    free(out);
    free(err);
    tn_rig_free(r);
    played++;
  }
  closedir(d);
  assert_true(played >= 4);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* Run tendon with argv, send sig at `at` (absolute CLOCK_MONOTONIC s),
 * collect stdout until it exits or the deadline passes. Returns the exit
 * status (128 + signal when killed by one; -1 on timeout). *exit_after
 * gets the seconds from the signal to the end of its output. */
static int run_with_signal(char *const argv[], int sig, double at,
                           double deadline, char **out, double *exit_after) {
  int fds[2];
  assert_int_equal(pipe(fds), 0);
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    dup2(fds[1], 1);
    int devnull = open("/dev/null", O_WRONLY);
    if (devnull >= 0)
      dup2(devnull, 2);
    close(fds[0]);
    close(fds[1]);
    execv(argv[0], argv);
    _exit(127);
  }
  close(fds[1]);
  size_t cap = 1 << 16, n = 0;
  char *buf = malloc(cap);
  int sent = 0;
  double sent_at = 0, ended = 0;
  for (;;) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double now = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
    if (!sent && now >= at) {
      kill(pid, sig);
      sent = 1;
      sent_at = now;
    }
    if (now >= deadline) {
      kill(pid, SIGKILL);
      break;
    }
    double until = sent ? deadline : at;
    int ms = (int)ceil((until - now) * 1e3);
    struct pollfd pf = {.fd = fds[0], .events = POLLIN};
    int pr = poll(&pf, 1, ms > 0 ? ms : 0);
    if (pr > 0) {
      if (n + 4096 > cap)
        buf = realloc(buf, cap *= 2);
      ssize_t r = read(fds[0], buf + n, cap - n - 1);
      if (r <= 0) {
        clock_gettime(CLOCK_MONOTONIC, &ts);
        ended = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
        break;
      }
      n += (size_t)r;
    }
  }
  buf[n] = '\0';
  close(fds[0]);
  int st = 0;
  waitpid(pid, &st, 0);
  *out = buf;
  *exit_after = ended > 0 && sent ? ended - sent_at : -1;
  if (ended == 0)
    return -1;
  if (WIFSIGNALED(st))
    return 128 + WTERMSIG(st);
  return WEXITSTATUS(st);
}

static void test_play_sigint(void **state) {
  (void)state;
  char rig_path[4096], log_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/bust.yaml",
           tn_test_source_dir());
  char *tmp = tn_test_tmpdir();
  snprintf(log_path, sizeof log_path, "%s/sigint.csv", tmp);
  tn_rig *r = load_rig(rig_path);
  assert_int_equal(r->safety.stop, TN_RIG_STOP_RAMP_TO_REST);
  /* The longest the ramp to rest may take from any state. */
  double bound = 0;
  for (int j = 0; j < r->n_joints; j++) {
    const tn_rig_joint *jt = &r->joints[j];
    if (jt->type != TN_RIG_REVOLUTE)
      continue;
    double range = jt->max_rad - jt->min_rad, v = jt->vel_rad_s,
           a = jt->acc_rad_s2;
    double t = v / a + (range <= v * v / a ? 2 * sqrt(range / a)
                                           : range / v + v / a);
    bound = fmax(bound, t);
  }
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 77);
  for (int trial = 0; trial < 3; trial++) {
    char *argv[] = {(char *)tn_test_tendon_bin(), "play", TN_DEMO_CLIP,
                    "--rig", rig_path, "--sim", "--json", "--loop", "0",
                    "--log", log_path, "--watchdog", "1000", NULL};
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double now = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
    /* After the start-up (loading, retargeting: well under a second), at
     * any phase: soft start (3 s), play, a loop seam. */
    double at = now + tn_test_rng_uniform(&rng, 1.2, 9.0);
    char *out = NULL;
    double after;
    /* The last trial is SIGTERM (a service manager stopping it). */
    int sig = trial == 2 ? SIGTERM : SIGINT, want = trial == 2 ? 143 : 130;
    int rc = run_with_signal(argv, sig, at, at + bound + 10, &out, &after);
    if (rc != want)
      fprintf(stderr, "trial %d: exit %d\n%s\n", trial, rc, out);
    assert_int_equal(rc, want);
    assert_true(after >= 0 && after <= bound + 2.0);
    assert_non_null(strstr(out, "\"end\": \"stopped\""));
    assert_non_null(strstr(out, "\"stop_settled\": true"));
    assert_true(json_top(out, "stop_s") <= bound + 0.05);
    char *text = tn_test_read_file(log_path, NULL);
    assert_non_null(text);
    csv c;
    csv_parse(text, &c);
    check_log(r, &c, out, 1.0 / r->rate_hz, 1);
    csv_free(&c);
    free(text);
    free(out);
  }
  tn_rig_free(r);
  tn_test_rmdir(tmp);
  free(tmp);
}

static void test_play_usage(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "play", "--help", NULL), 0);
  assert_non_null(strstr(out, "usage: tendon play"));
  assert_non_null(strstr(out, "130"));
  assert_non_null(strstr(out, "--no-ik"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, NULL), 2);
  assert_non_null(strstr(err, "missing --rig"));
  free(out);
  free(err);
  char rig_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/bust.yaml",
           tn_test_source_dir());
  assert_int_equal(tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                                  rig_path, "--sim", "--speed", "0", NULL),
                   2);
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                                  rig_path, "--device", "nosuch=sim", NULL),
                   2);
  assert_non_null(strstr(err, "no device 'nosuch'"));
  free(out);
  free(err);
}

/* A device that goes silent mid-play (the emulator's own fault): a fault,
 * the stop behaviour, exit 1. With read-back on, the timeouts are seen. */
static void test_play_device_silent(void **state) {
  (void)state;
  char rig_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/humanoid.yaml",
           tn_test_source_dir());
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--json", "--readback", "--fault",
                          "silent:2.5", NULL);
  if (rc != 1)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(out, "\"end\": \"fault\""));
  assert_non_null(strstr(out, "\"faulted\": true"));
  assert_non_null(strstr(err, "device 'bus' fault"));
  free(out);
  free(err);
}

/* A noisy bus (one bit flipped in 0.1 % of the replies; 20 status packets a
 * tick, so about one tick in 50): the CRC errors are counted and, isolated
 * as they are (the rig's max_errors is 3 in a row), playback continues to
 * the end. */
static void test_play_crc_noise(void **state) {
  (void)state;
  char rig_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/humanoid.yaml",
           tn_test_source_dir());
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--json", "--readback", "--to", "4",
                          "--fault", "corrupt:0.001", "--watchdog", "1000",
                          NULL);
  if (rc != 0)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(out, "\"end\": \"done\""));
  /* A flipped bit shows up as a CRC error, or, where it hit an ID or a
   * length byte, as a reply from the wrong device or a protocol error:
   * counted by kind either way. */
  long bad = 0;
  static const char *const kinds[] = {"\"crc\": ", "\"bad_id\": ",
                                      "\"protocol\": "};
  for (int i = 0; i < 3; i++) {
    const char *k = strstr(out, kinds[i]);
    assert_non_null(k);
    bad += strtol(k + strlen(kinds[i]), NULL, 10);
  }
  assert_true(bad > 0);
  const char *k;
  k = strstr(out, "\"read_errors\": ");
  assert_non_null(k);
  assert_true(strtol(k + 15, NULL, 10) > 0);
  free(out);
  free(err);
}

/* Every shared clip on every example rig (the first 2 s of each, to keep
 * the suite's time bounded): exit 0, the log within the rig's limits, the
 * puppet following within the servo model's tolerance. Runs up to 6 plays
 * at once; each mostly sleeps. */
typedef struct job {
  char rig[4096], clip[4096], log[4096], out[4096];
  pid_t pid;
} job;

static pid_t spawn(char *const argv[], const char *out_path) {
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    int fd = open(out_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0)
      dup2(fd, 1);
    int devnull = open("/dev/null", O_WRONLY);
    if (devnull >= 0)
      dup2(devnull, 2);
    execv(argv[0], argv);
    _exit(127);
  }
  return pid;
}

static void check_job(const job *jb, int status) {
  tn_rig *r = load_rig(jb->rig);
  char *out = tn_test_read_file(jb->out, NULL);
  assert_non_null(out);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    fprintf(stderr, "%s on %s: status %d\n%s\n", jb->clip, jb->rig, status,
            out);
    fail();
  }
  assert_non_null(strstr(out, "\"end\": \"done\""));
  char *text = tn_test_read_file(jb->log, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  check_log(r, &c, out, 1.0 / r->rate_hz, 0);
  check_tracking(r, out, 1.0 / r->rate_hz);
  csv_free(&c);
  free(text);
  free(out);
  tn_rig_free(r);
}

static void test_play_shared_clips(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  int n_clips = 0;
  char **clips = tn_test_list_files("bvh", &n_clips);
  assert_non_null(clips);
  /* Every rig in config/rigs. */
  char dir[2048];
  snprintf(dir, sizeof dir, "%s/config/rigs", tn_test_source_dir());
  char rigs[16][4096];
  int n_rigs = 0;
  DIR *d = opendir(dir);
  assert_non_null(d);
  struct dirent *e;
  while ((e = readdir(d)) && n_rigs < 16) {
    size_t l = strlen(e->d_name);
    if (l > 5 && !strcmp(e->d_name + l - 5, ".yaml"))
      snprintf(rigs[n_rigs++], sizeof rigs[0], "%s/%s", dir, e->d_name);
  }
  closedir(d);
  assert_true(n_rigs >= 5);
  int n_jobs = n_clips * n_rigs;
  job *jobs = calloc((size_t)n_jobs, sizeof *jobs);
  char *tmp = tn_test_tmpdir();
  for (int i = 0; i < n_jobs; i++) {
    job *jb = &jobs[i];
    snprintf(jb->rig, sizeof jb->rig, "%s", rigs[i % n_rigs]);
    snprintf(jb->clip, sizeof jb->clip, "%s", clips[i / n_rigs]);
    snprintf(jb->log, sizeof jb->log, "%s/%d.csv", tmp, i);
    snprintf(jb->out, sizeof jb->out, "%s/%d.json", tmp, i);
  }
  int next = 0, running = 0, done = 0;
  while (done < n_jobs) {
    /* Four plays at a time: a play mostly sleeps to its deadlines (about
     * 0.02 s of CPU for 4 s of playing), so this is bound by wall time, not
     * by CI's two cores; the tracking tolerance allows for the jitter. */
    while (running < 4 && next < n_jobs) {
      job *jb = &jobs[next++];
      char *argv[] = {(char *)tn_test_tendon_bin(), "play", jb->clip, "--rig",
                      jb->rig, "--sim", "--json", "--to", "2", "--log",
                      jb->log, "--watchdog", "1000", NULL};
      jb->pid = spawn(argv, jb->out);
      running++;
    }
    int st = 0;
    pid_t pid = waitpid(-1, &st, 0);
    assert_true(pid > 0);
    for (int i = 0; i < next; i++)
      if (jobs[i].pid == pid) {
        check_job(&jobs[i], st);
        jobs[i].pid = 0;
      }
    running--;
    done++;
  }
  fprintf(stderr, "played %d shared clips on %d rigs\n", n_clips, n_rigs);
  free(jobs);
  tn_test_free_list(clips);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* A dry run of the bust: the simulated PWM shafts start at the rest pose
 * the soft start assumes (the Maestro emulator's initial_qus), so in the
 * first 0.5 s no shaft moves faster than its joint's velocity limit. Before
 * the fix they started at the board's centre (1500 us) and the first pulse
 * snapped l_shoulder_pitch 18 deg in one 20 ms frame (900 deg/s against
 * 250). Tolerance: lateness moves the sample instants by a few ms, and one
 * device unit of rounding per sample. */
static void test_play_start_speed(void **state) {
  (void)state;
  char rig_path[4096], log_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/bust.yaml",
           tn_test_source_dir());
  char *tmp = tn_test_tmpdir();
  snprintf(log_path, sizeof log_path, "%s/start.csv", tmp);
  tn_rig *r = load_rig(rig_path);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--json", "--to", "1", "--log", log_path,
                          "--watchdog", "1000", NULL);
  assert_int_equal(rc, 0);
  char *text = tn_test_read_file(log_path, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  int checked = 0;
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_channel *ch = &r->channels[k];
    const tn_rig_joint *j = &r->joints[ch->joint];
    char name[160];
    snprintf(name, sizeof name, "%s_pos", j->name);
    int col = csv_col(&c, name);
    assert_true(col > 0);
    double vel = j->vel_rad_s * RAD2DEG;
    double q = RAD2DEG / fabs(ch->units_per_rad);
    /* The shaft starts where the rest angle puts it. */
    assert_true(fabs(cell(&c, 0, col) - j->rest_rad * RAD2DEG) <= q + 1e-3);
    for (long i = 0; i + 1 < c.nrow && cell(&c, i + 1, 0) <= 0.5; i++) {
      double dt = cell(&c, i + 1, 0) - cell(&c, i, 0);
      double v = fabs(cell(&c, i + 1, col) - cell(&c, i, col)) / dt;
      if (v > vel * 1.25 + 2 * q / dt) {
        fprintf(stderr, "%s: %.1f deg/s at %.3f s > limit %.1f\n", j->name, v,
                cell(&c, i, 0), vel);
        fail();
      }
      checked++;
    }
  }
  assert_true(checked >= 11 * 20);
  csv_free(&c);
  free(text);
  free(out);
  free(err);
  tn_rig_free(r);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* One dry run of the head (40 Hz, 1.5 s soft start) on clip seconds 1..3
 * with extra options; returns the play phase in seconds (duration less the
 * soft start and the stop, from the JSON summary) and its ticks. */
static double play_phase(const char *rig_path, const char *opt1,
                         const char *opt2, double *ticks) {
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--json", "--watchdog", "1000", "--from",
                          "1", "--to", "3", opt1, opt2, NULL);
  if (rc != 0)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(out, "\"end\": \"done\""));
  double dur = json_top(out, "duration_s"), soft = json_top(out, "soft_start_s"),
         stop = json_top(out, "stop_s");
  double rate = json_top(out, "rate_hz");
  *ticks = json_top(out, "ticks") - (soft + stop) * rate;
  free(out);
  free(err);
  return dur - soft - stop;
}

/* --from/--to play 2 s of the clip; --speed 2 halves that; --loop 2
 * doubles it and its ticks. Each within two ticks (the play phase ends at
 * the first tick at or after the end). */
static void test_play_speed_loop_window(void **state) {
  (void)state;
  char rig_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/head.yaml",
           tn_test_source_dir());
  const double tick = 1.0 / 40;
  double t1, t2, t3;
  double p1 = play_phase(rig_path, "--speed", "1", &t1);
  assert_true(fabs(p1 - 2.0) <= 2 * tick);
  double p2 = play_phase(rig_path, "--speed", "2", &t2);
  assert_true(fabs(p2 - 1.0) <= 2 * tick);
  assert_true(fabs(p2 - p1 / 2) <= 2 * tick);
  double p3 = play_phase(rig_path, "--loop", "2", &t3);
  assert_true(fabs(p3 - 4.0) <= 2 * tick);
  assert_true(fabs(t3 - 2 * t1) <= 3);
  assert_true(fabs(t2 - t1 / 2) <= 3);
}

/* --hold-end: after the clip it keeps running (holding the last command)
 * until SIGINT, then runs the stop behaviour: exit 130, and every tick
 * between the end of the clip (plus the limiter's settling) and the stop
 * carries the same command. */
static void test_play_hold_end(void **state) {
  (void)state;
  char rig_path[4096], log_path[4096];
  snprintf(rig_path, sizeof rig_path, "%s/config/rigs/head.yaml",
           tn_test_source_dir());
  char *tmp = tn_test_tmpdir();
  snprintf(log_path, sizeof log_path, "%s/hold.csv", tmp);
  char *argv[] = {(char *)tn_test_tendon_bin(), "play", TN_DEMO_CLIP, "--rig",
                  rig_path, "--sim", "--json", "--from", "1", "--to", "2",
                  "--hold-end", "--log", log_path, "--watchdog", "1000", NULL};
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  double now = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
  /* start-up < 1 s, soft start 1.5 s, play 1 s: then 2.5 s of hold */
  char *out = NULL;
  double after;
  int rc = run_with_signal(argv, SIGINT, now + 6.0, now + 30, &out, &after);
  assert_int_equal(rc, 130);
  assert_non_null(strstr(out, "\"end\": \"stopped\""));
  double soft = json_top(out, "soft_start_s"), dur = json_top(out, "duration_s"),
         stop = json_top(out, "stop_s");
  /* it ran well past the clip's end */
  assert_true(dur - stop > soft + 1.0 + 1.5);
  char *text = tn_test_read_file(log_path, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  double h0 = soft + 1.0 + 0.5, h1 = dur - stop - 0.05;
  long first = -1, n = 0;
  for (long i = 0; i < c.nrow; i++) {
    double t = cell(&c, i, 0);
    if (t < h0 || t > h1)
      continue;
    if (first < 0)
      first = i;
    for (int col = 1; col < c.ncol; col++)
      if (strstr(c.names[col], "_cmd"))
        assert_true(fabs(cell(&c, i, col) - cell(&c, first, col)) < 1e-4);
    n++;
  }
  assert_true(n >= 40); /* > 1 s of holding at 40 Hz */
  csv_free(&c);
  free(text);
  free(out);
  tn_test_rmdir(tmp);
  free(tmp);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_play_usage),
      cmocka_unit_test(test_play_every_rig),
      cmocka_unit_test(test_play_sigint),
      cmocka_unit_test(test_play_device_silent),
      cmocka_unit_test(test_play_crc_noise),
      cmocka_unit_test(test_play_shared_clips),
      cmocka_unit_test(test_play_start_speed),
      cmocka_unit_test(test_play_speed_loop_window),
      cmocka_unit_test(test_play_hold_end),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
