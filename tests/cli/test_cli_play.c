/* `tendon play` end to end. Most cases run the emulators in process on
 * simulated time (--sim --fast: deterministic on any machine, and quick);
 * what they assert comes from the tick log against the rig's limits (every
 * command inside the range, every step within vel * dt, every second
 * difference within acc * dt^2, the soft start beginning at the start pose,
 * the stop at the end) and from the emulators' own record of what the
 * servos did (--sim-record, the device side), not from the summary alone.
 * Signals, SIGPIPE and a host stall (SIGSTOP) are tested on real processes
 * in real time, the stall with the emulator in a separate `tendon sim`
 * process recording the servos. Issue 11's items are named where they are
 * tested. */
#define _GNU_SOURCE 1
#include "testutil.h"

#include "core/diag.h"
#include "rig/rig.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/socket.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <termios.h>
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
 * at the start pose, stop behaviour at the end (stopped == 2: a hurried
 * stop, which only comes to a standstill). */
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
    if (stopped == 2) {
      /* a hurried stop brakes where it is: only standstill */
      assert_true(fabs(last - cell(c, c->nrow - 2, col)) <= 2 * eps);
    } else if (r->safety.stop == TN_RIG_STOP_RAMP_TO_REST) {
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

/* Start argv with its stdout into a pipe (*out_fd, the read end) and its
 * stderr to /dev/null. */
static pid_t start_piped(char *const argv[], int *out_fd) {
  int fds[2];
  assert_int_equal(pipe(fds), 0);
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    dup2(fds[1], 1);
    int devnull = open("/dev/null", O_WRONLY);
    dup2(devnull, 2);
    close(fds[0]);
    close(fds[1]);
    execv(argv[0], argv);
    _exit(127);
  }
  close(fds[1]);
  *out_fd = fds[0];
  return pid;
}

/* Everything fd gives until its end, as a malloc'ed string; fd is closed. */
static char *read_all(int fd) {
  size_t cap = 1 << 16, n = 0;
  char *buf = malloc(cap);
  ssize_t k;
  while ((k = read(fd, buf + n, cap - n - 1)) > 0) {
    n += (size_t)k;
    if (n + 4096 > cap)
      buf = realloc(buf, cap *= 2);
  }
  buf[n] = '\0';
  close(fd);
  return buf;
}

/* The exit status of pid (128 + the signal when one killed it). */
static int wait_status(pid_t pid) {
  int st = 0;
  assert_true(waitpid(pid, &st, 0) == pid);
  return WIFSIGNALED(st) ? 128 + WTERMSIG(st) : WEXITSTATUS(st);
}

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


/* ---- helpers for this suite ------------------------------------------------ */

static void rig_path_of(char *buf, size_t n, const char *name) {
  snprintf(buf, n, "%s/config/rigs/%s.yaml", tn_test_source_dir(), name);
}

static char *str_replace_all(const char *s, const char *from, const char *to) {
  size_t nf = strlen(from), nt = strlen(to), cap = strlen(s) * 2 + 4096;
  char *out = malloc(cap), *w = out;
  while (*s) {
    if (!strncmp(s, from, nf)) {
      memcpy(w, to, nt);
      w += nt;
      s += nf;
    } else {
      *w++ = *s++;
    }
  }
  *w = '\0';
  return out;
}

/* A copy of a bundled rig in dir, with text replaced (the skeleton maps are
 * found through --skeletons, since the copy is not next to them). */
static void rig_variant(const char *dir, const char *name, const char *from,
                        const char *to, char *out, size_t n) {
  char src[4096];
  rig_path_of(src, sizeof src, name);
  char *text = tn_test_read_file(src, NULL);
  assert_non_null(text);
  char *v = from ? str_replace_all(text, from, to) : strdup(text);
  snprintf(out, n, "%s/%s-variant.yaml", dir, name);
  assert_int_equal(tn_test_write_file(out, v, strlen(v)), 0);
  free(v);
  free(text);
}

static const char *skeletons(void) {
  static char buf[4096];
  snprintf(buf, sizeof buf, "%s/config/skeletons", tn_test_source_dir());
  return buf;
}

/* The bust on two Maestro boards: the head on "front", the arms on
 * "arms". */
static void two_board_rig(const char *dir, char *out, size_t n) {
  char src[4096];
  rig_path_of(src, sizeof src, "bust");
  char *text = tn_test_read_file(src, NULL);
  assert_non_null(text);
  char *a = str_replace_all(
      text, "devices:\n  - name: maestro\n",
      "devices:\n  - name: arms\n    driver: maestro\n    uri: "
      "serial:/dev/ttyACM1\n    options: { model: mini12 }\n  - name: maestro\n");
  char *b = str_replace_all(a, "pitch: { device: maestro", "pitch: { device: arms");
  char *c = str_replace_all(b, "roll:  { device: maestro", "roll:  { device: arms");
  char *d = str_replace_all(c, "elbow:          { device: maestro",
                            "elbow:          { device: arms");
  snprintf(out, n, "%s/two-board.yaml", dir);
  assert_int_equal(tn_test_write_file(out, d, strlen(d)), 0);
  free(a);
  free(b);
  free(c);
  free(d);
  free(text);
}

/* The string value of "key": in JSON text (first occurrence), copied. */
static void json_str(const char *json, const char *key, char *buf, size_t n) {
  char pat[128];
  snprintf(pat, sizeof pat, "\"%s\": \"", key);
  const char *k = strstr(json, pat);
  assert_non_null(k);
  k += strlen(pat);
  const char *e = strchr(k, '"');
  assert_non_null(e);
  snprintf(buf, n, "%.*s", (int)(e - k), k);
}

/* The JSON object of device `name` (a pointer into json, to its '{'). */
static const char *json_device(const char *json, const char *name) {
  char pat[160];
  snprintf(pat, sizeof pat, "{\"name\": \"%s\", \"driver\"", name);
  const char *p = strstr(json, pat);
  assert_non_null(p);
  return p;
}

/* The emulators' record (play --sim-record): rows of time, joint, position
 * in degrees, holding. */
typedef struct rec {
  long n;
  double *t, *pos;
  int *hold;
  char (*joint)[48];
} rec;

static void rec_load(const char *path, rec *r) {
  char *text = tn_test_read_file(path, NULL);
  assert_non_null(text);
  memset(r, 0, sizeof *r);
  long cap = 0;
  for (const char *p = text; *p; p++)
    cap += *p == '\n';
  r->t = calloc((size_t)cap + 1, sizeof *r->t);
  r->pos = calloc((size_t)cap + 1, sizeof *r->pos);
  r->hold = calloc((size_t)cap + 1, sizeof *r->hold);
  r->joint = calloc((size_t)cap + 1, sizeof *r->joint);
  const char *p = strchr(text, '\n');
  assert_non_null(p);
  assert_int_equal(strncmp(text, "time_s,joint,pos_deg,holding", 28), 0);
  p++;
  while (*p) {
    char name[48];
    double t, x;
    int h, used = 0;
    assert_int_equal(sscanf(p, "%lf,%47[^,],%lf,%d%n", &t, name, &x, &h, &used),
                     4);
    r->t[r->n] = t;
    r->pos[r->n] = x;
    r->hold[r->n] = h;
    snprintf(r->joint[r->n], sizeof r->joint[0], "%s", name);
    r->n++;
    p = strchr(p, '\n');
    if (!p)
      break;
    p++;
  }
  free(text);
}

static void rec_free(rec *r) {
  free(r->t);
  free(r->pos);
  free(r->hold);
  free(r->joint);
}

/* The last recorded position of joint j, and whether it held then. */
static double rec_last(const rec *r, const char *j, int *hold) {
  double x = (double)NAN;
  for (long i = 0; i < r->n; i++)
    if (!strcmp(r->joint[i], j)) {
      x = r->pos[i];
      if (hold)
        *hold = r->hold[i];
    }
  return x;
}

/* The fastest joint j moved between consecutive samples in [t0, t1), deg/s,
 * ignoring moves smaller than q (a device unit) per sample. */
static double rec_speed(const rec *r, const char *j, double t0, double t1,
                        double q) {
  double best = 0, pt = 0, px = 0;
  int have = 0;
  for (long i = 0; i < r->n; i++) {
    if (strcmp(r->joint[i], j))
      continue;
    if (have && r->t[i] >= t0 && r->t[i] < t1 && r->t[i] > pt) {
      double dx = fabs(r->pos[i] - px);
      if (dx > q)
        best = fmax(best, (dx - q) / (r->t[i] - pt));
    }
    pt = r->t[i];
    px = r->pos[i];
    have = 1;
  }
  return best;
}

/* ---- every rig, on simulated time ---------------------------------------- */

/* The demo clip on every example rig, --sim --fast: exit 0, the log within
 * the rig's limits, the soft start beginning at the park pose for every
 * joint whose start the device cannot read (and held there for park_s),
 * the puppet following within the servo model's tolerance, and, from the
 * emulators' own record, every servo holding at the end. */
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
    char rig_path[8192], log_path[8192], rec_path[8192];
    snprintf(rig_path, sizeof rig_path, "%s/%s", dir, e->d_name);
    snprintf(log_path, sizeof log_path, "%s/%s.csv", tmp, e->d_name);
    snprintf(rec_path, sizeof rec_path, "%s/%s.rec", tmp, e->d_name);
    tn_rig *r = load_rig(rig_path);
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                            rig_path, "--sim", "--fast", "--json", "--log",
                            log_path, "--sim-record", rec_path, NULL);
    if (rc != 0)
      fprintf(stderr, "%s: exit %d\n%s\n%s\n", e->d_name, rc, out, err);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "\"result\": \"done\""));
    assert_non_null(strstr(out, "\"complete\": true"));
    assert_non_null(strstr(out, "\"stop_settled\": true"));
    assert_non_null(strstr(out, "\"faults\": 0"));
    assert_true(json_top(out, "stop_s") >= 0);
    char *text = tn_test_read_file(log_path, NULL);
    assert_non_null(text);
    csv c;
    csv_parse(text, &c);
    double dt = 1.0 / r->rate_hz;
    assert_true(fabs(cell(&c, 1, 0) - cell(&c, 0, 0) - dt) < 1e-6);
    check_log(r, &c, out, dt, 0);
    check_tracking(r, out, dt);
    double park_s = json_top(out, "park_s");
    rec rr;
    rec_load(rec_path, &rr);
    for (int k = 0; k < r->n_channels; k++) {
      const tn_rig_channel *ch = &r->channels[k];
      const tn_rig_joint *j = &r->joints[ch->joint];
      char start[32], name[160];
      /* the "start" key of this joint's object */
      char pat[192];
      snprintf(pat, sizeof pat, "{\"name\": \"%s\", \"retarget", j->name);
      const char *jo = strstr(out, pat);
      assert_non_null(jo);
      json_str(jo, "start", start, sizeof start);
      snprintf(name, sizeof name, "%s_cmd", j->name);
      int col = csv_col(&c, name);
      if (strcmp(start, "readback") != 0) {
        /* every command of the park phase is the park pose */
        assert_true(park_s > 0);
        for (long i = 0; i < c.nrow && cell(&c, i, 0) < park_s - 1e-9; i++)
          assert_true(fabs(cell(&c, i, col) - ch->park_rad * RAD2DEG) <= 1e-3);
      }
      int hold = -1;
      rec_last(&rr, j->name, &hold);
      if (r->safety.stop != TN_RIG_STOP_RELAX)
        assert_int_equal(hold, 1);
    }
    rec_free(&rr);
    csv_free(&c);
    free(text);
    free(out);
    free(err);
    tn_rig_free(r);
    played++;
  }
  closedir(d);
  assert_true(played >= 5);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 2: what a servo without feedback does at start ------------------------ */

/* The bust's Maestro powers up with its outputs off and each shaft wherever
 * it was left (the emulator's seeded pose). Nothing can ramp that first
 * move, so tendon says so: every joint starts "off", the first command is
 * the park pose, held for park_s, and the summary's first_move_deg_s tells
 * how fast the servo really went, which the emulators' own record confirms
 * (it is faster than the joint's limit: the servo's own speed). After the
 * park phase every move is within the limits again. */
static void test_play_start_speed(void **state) {
  (void)state;
  char rig_path[4096], rec_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "bust");
  char *tmp = tn_test_tmpdir();
  snprintf(rec_path, sizeof rec_path, "%s/start.rec", tmp);
  tn_rig *r = load_rig(rig_path);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--fast", "--json", "--to", "2",
                          "--sim-record", rec_path, NULL);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(err, "start from the park pose"));
  double park_s = json_top(out, "park_s");
  assert_true(park_s >= r->safety.park_s - 1e-9 && park_s > 0);
  rec rr;
  rec_load(rec_path, &rr);
  int faster = 0;
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_channel *ch = &r->channels[k];
    const tn_rig_joint *j = &r->joints[ch->joint];
    char pat[192], start[32];
    snprintf(pat, sizeof pat, "{\"name\": \"%s\", \"retarget", j->name);
    const char *jo = strstr(out, pat);
    assert_non_null(jo);
    json_str(jo, "start", start, sizeof start);
    assert_string_equal(start, "off");
    double q = RAD2DEG / fabs(ch->units_per_rad);
    double vel = j->vel_rad_s * RAD2DEG;
    /* The park phase, on the record's clock: from the first pulse (the
     * output switching on) for park_s. */
    double on = -1, x_on = 0, x_end = 0;
    for (long i = 0; i < rr.n; i++)
      if (!strcmp(rr.joint[i], j->name)) {
        if (on < 0 && rr.hold[i]) {
          on = rr.t[i];
          x_on = rr.pos[i];
        }
        if (on >= 0 && rr.t[i] <= on + park_s)
          x_end = rr.pos[i];
      }
    assert_true(on >= 0);
    double jump = rec_speed(&rr, j->name, on - 0.01, on + park_s, q);
    double fm = json_joint(out, j->name, "first_move_deg_s");
    /* The streamer samples at the rig's rate, the record at 200 Hz: the
     * summary never overstates, and on a real move (5 degrees or more: a
     * small one is over within one of the streamer's samples) it sees at
     * least half of it. */
    if (jump > 0) {
      assert_true(fm <= jump * 1.05 + 1);
      if (fabs(x_end - x_on) >= 5)
        assert_true(fm >= jump * 0.5);
    }
    faster += jump > vel;
    double after = rec_speed(&rr, j->name, on + park_s + 0.1, 1e9, q);
    if (after > vel * 1.25 + 1) {
      fprintf(stderr, "%s: %.1f deg/s after the park phase > %.1f\n", j->name,
              after, vel);
      fail();
    }
  }
  assert_true(faster >= 1);
  rec_free(&rr);
  free(out);
  free(err);
  tn_rig_free(r);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 6: every way to be told to end, on real processes ---------------------- */

/* The bust in real time (a pty emulator), with a response margin a loaded
 * CI machine needs (the rig option timeout_ms): SIGINT, SIGTERM, SIGHUP and
 * SIGQUIT each run the stop to rest and exit 128 + the signal; SIGINT then
 * SIGTERM exits 130, the second signal hurrying the stop. */
static void test_play_signals(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], log_path[4096];
  rig_variant(tmp, "bust", "      protocol: compact",
              "      timeout_ms: 15\n      protocol: compact", rig_path,
              sizeof rig_path);
  snprintf(log_path, sizeof log_path, "%s/sig.csv", tmp);
  tn_rig *r = load_rig(rig_path);
  assert_int_equal(r->safety.stop, TN_RIG_STOP_RAMP_TO_REST);
  double bound = 0;
  for (int j = 0; j < r->n_joints; j++) {
    const tn_rig_joint *jt = &r->joints[j];
    if (jt->type != TN_RIG_REVOLUTE)
      continue;
    double range = jt->max_rad - jt->min_rad, v = jt->vel_rad_s,
           a = jt->acc_rad_s2;
    bound = fmax(bound, v / a + (range <= v * v / a ? 2 * sqrt(range / a)
                                                    : range / v + v / a));
  }
  static const int sigs[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGINT};
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 77);
  for (int trial = 0; trial < 5; trial++) {
    char *argv[] = {(char *)tn_test_tendon_bin(), "play", TN_DEMO_CLIP,
                    "--rig", rig_path, "--skeletons", (char *)skeletons(),
                    "--sim", "--json", "--loop", "0", "--log", log_path,
                    "--watchdog", "1000", NULL};
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double now = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
    double at = now + tn_test_rng_uniform(&rng, 1.5, 5.0);
    char *out = NULL;
    double after;
    int sig = sigs[trial];
    int rc;
    if (trial == 4) {
      /* SIGINT, then SIGTERM 50 ms into the stop. */
      rc = run_with_signal(argv, SIGINT, at, at + bound + 10, &out, &after);
    } else {
      rc = run_with_signal(argv, sig, at, at + bound + 10, &out, &after);
    }
    if (rc != 128 + sig)
      fprintf(stderr, "trial %d: exit %d\n%s\n", trial, rc, out);
    assert_int_equal(rc, 128 + sig);
    assert_true(after >= 0 && after <= bound + 2.0);
    assert_non_null(strstr(out, "\"end\": \"stopped\""));
    assert_non_null(strstr(out, "\"stop_settled\": true"));
    double stop_s = json_top(out, "stop_s");
    assert_true(stop_s >= 0 && stop_s <= bound + 1.05);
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

/* Two signals: the first (SIGINT) decides the exit status, the second
 * (SIGTERM, during the ramp to rest) shortens the stop to braking where the
 * joints are: never no stop. */
static void test_play_second_signal(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], log_path[4096];
  rig_variant(tmp, "bust", "      protocol: compact",
              "      timeout_ms: 15\n      protocol: compact", rig_path,
              sizeof rig_path);
  snprintf(log_path, sizeof log_path, "%s/two.csv", tmp);
  tn_rig *r = load_rig(rig_path);
  char *argv[] = {(char *)tn_test_tendon_bin(), "play", TN_DEMO_CLIP, "--rig",
                  rig_path, "--skeletons", (char *)skeletons(), "--sim",
                  "--json", "--loop", "0", "--log", log_path, "--watchdog",
                  "1000", NULL};
  int out_fd;
  pid_t pid = start_piped(argv, &out_fd);
  /* 5 s in (the soft start has ended, the waving arm is up), SIGINT; the
   * ramp to rest takes the arm down over a second or so; 30 ms later,
   * SIGTERM. */
  struct timespec ts = {5, 0};
  nanosleep(&ts, NULL);
  kill(pid, SIGINT);
  struct timespec ts2 = {0, 30 * 1000 * 1000};
  nanosleep(&ts2, NULL);
  kill(pid, SIGTERM);
  char *buf = read_all(out_fd);
  assert_int_equal(wait_status(pid), 130);
  assert_non_null(strstr(buf, "\"stop_hurried\": true"));
  assert_non_null(strstr(buf, "\"stop_settled\": true"));
  char *text = tn_test_read_file(log_path, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  check_log(r, &c, buf, 1.0 / r->rate_hz, 2);
  /* Braked, not ramped: some joint ends away from its rest. */
  int away = 0;
  for (int col = 1; col < c.ncol; col++)
    if (strstr(c.names[col], "_cmd")) {
      char jn[160];
      snprintf(jn, sizeof jn, "%.*s", (int)(strlen(c.names[col]) - 4),
               c.names[col]);
      int ji = tn_rig_find_joint(r, jn);
      assert_true(ji >= 0);
      away |= fabs(cell(&c, c.nrow - 1, col) - r->joints[ji].rest_rad *
                                                   RAD2DEG) > 0.5;
    }
  assert_true(away);
  csv_free(&c);
  free(text);
  free(buf);
  tn_rig_free(r);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* `tendon play ... | head`: the reader goes away at once. SIGPIPE is
 * ignored and the output stops, not the show: it plays to the end and its
 * stop runs (the log says so), exit 0. */
static void test_play_sigpipe(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], log_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "bust");
  snprintf(log_path, sizeof log_path, "%s/pipe.csv", tmp);
  int fds[2];
  assert_int_equal(pipe(fds), 0);
  close(fds[0]); /* nobody reads */
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    dup2(fds[1], 1);
    int devnull = open("/dev/null", O_WRONLY);
    dup2(devnull, 2);
    signal(SIGPIPE, SIG_DFL);
    execl(tn_test_tendon_bin(), "tendon", "play", TN_DEMO_CLIP, "--rig",
          rig_path, "--sim", "--fast", "--log", log_path, (char *)NULL);
    _exit(127);
  }
  close(fds[1]);
  int st = 0;
  waitpid(pid, &st, 0);
  assert_true(WIFEXITED(st));
  assert_int_equal(WEXITSTATUS(st), 0);
  tn_rig *r = load_rig(rig_path);
  char *text = tn_test_read_file(log_path, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  /* 0.5 s park + 3 s soft start + 6 s clip at 50 Hz, then the stop. */
  assert_true(c.nrow >= (long)((0.5 + 3 + 6) * 50));
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_joint *j = &r->joints[r->channels[k].joint];
    char name[160];
    snprintf(name, sizeof name, "%s_cmd", j->name);
    assert_true(fabs(cell(&c, c.nrow - 1, csv_col(&c, name)) -
                     j->rest_rad * RAD2DEG) < 1e-3);
  }
  csv_free(&c);
  free(text);
  tn_rig_free(r);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 5: a host stall, on real processes -------------------------------------- */

/* tendon sim serves the bust in its own process (recording the servos);
 * tendon play drives it and is stopped (SIGSTOP) for 1.5 s mid-show, then
 * continued. The host watchdog sees the stall, and the stop runs to its
 * end: the recording shows every servo at rest, reached without any move
 * faster than its joint allows (no catching up, no jump). */
static void test_play_stall(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], rec_path[4096], sim_out[4096];
  rig_variant(tmp, "bust", "      protocol: compact",
              "      timeout_ms: 15\n      protocol: compact", rig_path,
              sizeof rig_path);
  snprintf(rec_path, sizeof rec_path, "%s/stall.rec.csv", tmp);
  snprintf(sim_out, sizeof sim_out, "%s/sim.out", tmp);
  char *sargv[] = {(char *)tn_test_tendon_bin(), "sim", "--rig", rig_path,
                   "--record", rec_path, NULL};
  pid_t sim = spawn(sargv, sim_out);
  /* Wait for "ready" (a deadline, not a sleep). */
  char *sout = NULL;
  struct timespec t0;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (;;) {
    free(sout);
    sout = tn_test_read_file(sim_out, NULL);
    if (sout && strstr(sout, "ready"))
      break;
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    assert_true(now.tv_sec - t0.tv_sec < 10);
    struct timespec ts = {0, 10 * 1000 * 1000};
    nanosleep(&ts, NULL);
  }
  const char *u = strstr(sout, "maestro ");
  assert_non_null(u);
  char dev[512];
  assert_int_equal(sscanf(u, "maestro %400s", dev + 8), 1);
  memcpy(dev, "maestro=", 8);
  char *pargv[] = {(char *)tn_test_tendon_bin(), "play", TN_DEMO_CLIP,
                   "--rig", rig_path, "--skeletons", (char *)skeletons(),
                   "--device", dev, "--json", NULL};
  int out_fd;
  pid_t play = start_piped(pargv, &out_fd);
  struct timespec ts = {5, 0};
  nanosleep(&ts, NULL);
  kill(play, SIGSTOP);
  struct timespec ts2 = {1, 500 * 1000 * 1000};
  nanosleep(&ts2, NULL);
  kill(play, SIGCONT);
  char *buf = read_all(out_fd);
  int status = wait_status(play);
  if (status != 1)
    fprintf(stderr, "play: %d\n%s\n", status, buf);
  assert_int_equal(status, 1);
  assert_non_null(strstr(buf, "\"end\": \"watchdog\""));
  assert_non_null(strstr(buf, "\"stop_settled\": true"));
  assert_true(json_top(buf, "stall_max_s") >= 1.4);
  kill(sim, SIGINT);
  wait_status(sim);
  /* tendon sim's recording: time,<joint>,... in degrees. */
  char *text = tn_test_read_file(rec_path, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  tn_rig *r = load_rig(rig_path);
  for (int kk = 0; kk < r->n_channels; kk++) {
    const tn_rig_channel *ch = &r->channels[kk];
    const tn_rig_joint *j = &r->joints[ch->joint];
    int col = csv_col(&c, j->name);
    assert_true(col > 0);
    assert_true(fabs(cell(&c, c.nrow - 1, col) - j->rest_rad * RAD2DEG) <
                RAD2DEG / fabs(ch->units_per_rad) + 0.01);
    /* From 1 s in (past the power-on jump to the park pose): every
     * recorded move within the joint's speed (a quarter more for the
     * servo's lag and the samples' timing, a device unit of rounding). */
    double q = RAD2DEG / fabs(ch->units_per_rad);
    for (long i = 1; i < c.nrow; i++) {
      double dt = cell(&c, i, 0) - cell(&c, i - 1, 0);
      if (cell(&c, i, 0) < 1.0 || dt <= 0)
        continue;
      double v = (fabs(cell(&c, i, col) - cell(&c, i - 1, col)) - q) / dt;
      if (v > j->vel_rad_s * RAD2DEG * 1.25) {
        fprintf(stderr, "%s: %.1f deg/s at %.3f s\n", j->name, v,
                cell(&c, i, 0));
        fail();
      }
    }
  }
  tn_rig_free(r);
  csv_free(&c);
  free(text);
  free(buf);
  free(sout);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 3: the faulted device gets its stop -------------------------------------- */

/* The humanoid's bus goes silent at 4 s for 3 s (replies lost; commands
 * still arrive). Its stop is hold: every one of the 20 servos must keep
 * torque to the end (the emulators' record), none dropped by a watchdog,
 * and the result is a fault. */
static void test_play_silent_bus_holds(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], rec_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "humanoid");
  snprintf(rec_path, sizeof rec_path, "%s/silent.rec", tmp);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--fast", "--json", "--fault",
                          "silent:4s+3s", "--sim-record", rec_path, NULL);
  if (rc != 1)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(out, "\"result\": \"fault\""));
  assert_non_null(strstr(err, "device 'bus' fault"));
  rec rr;
  rec_load(rec_path, &rr);
  tn_rig *r = load_rig(rig_path);
  int joints = 0;
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_joint *j = &r->joints[r->channels[k].joint];
    /* From torque on (the streamer's start) to the end, never limp; the
     * servos power up limp, so the record begins with a few limp
     * samples. */
    int on = 0, samples = 0;
    for (long i = 0; i < rr.n; i++) {
      if (strcmp(rr.joint[i], j->name))
        continue;
      on |= rr.hold[i];
      if (on) {
        assert_int_equal(rr.hold[i], 1);
        samples++;
      }
    }
    /* the show lasted 4 s before the fault, and its stop */
    assert_true(samples > 4 * 200);
    joints++;
  }
  assert_int_equal(joints, 20);
  rec_free(&rr);
  tn_rig_free(r);
  free(out);
  free(err);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* The bust split over two Maestro boards; the head's board stops
 * answering for good at 3 s (read-back on). The fault stops the rig, and
 * BOTH boards ramp to rest: the emulators' record shows every servo at
 * rest at the end, the faulted board's too; the summary says which device
 * confirmed its arrival and which could not. */
static void test_play_two_boards(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], rec_path[4096];
  two_board_rig(tmp, rig_path, sizeof rig_path);
  snprintf(rec_path, sizeof rec_path, "%s/two.rec", tmp);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--skeletons", skeletons(), "--sim", "--fast",
                          "--json", "--readback", "--fault",
                          "maestro:silent:3s", "--sim-record", rec_path, NULL);
  if (rc != 1)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(out, "\"result\": \"fault\""));
  char st[32];
  json_str(json_device(out, "maestro"), "stop", st, sizeof st);
  assert_string_equal(st, "not_reached");
  /* a Maestro's read-back is its own pulse: it confirms what it was told,
   * not where the shafts are */
  json_str(json_device(out, "arms"), "stop", st, sizeof st);
  assert_string_equal(st, "commanded");
  rec rr;
  rec_load(rec_path, &rr);
  tn_rig *r = load_rig(rig_path);
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_channel *ch = &r->channels[k];
    const tn_rig_joint *j = &r->joints[ch->joint];
    double q = RAD2DEG / fabs(ch->units_per_rad);
    double last = rec_last(&rr, j->name, NULL);
    if (fabs(last - j->rest_rad * RAD2DEG) > q + 0.01) {
      fprintf(stderr, "%s (%s) ended at %.2f deg, rest %.2f\n", j->name,
              r->devices[ch->device].name, last, j->rest_rad * RAD2DEG);
      fail();
    }
  }
  rec_free(&rr);
  tn_rig_free(r);
  free(out);
  free(err);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 4: what the devices report -------------------------------------------------- */

static void expect_fault(const char *rig, const char *fault, const char *extra,
                         const char *want1, const char *want2) {
  char rig_path[4096];
  rig_path_of(rig_path, sizeof rig_path, rig);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--fast", "--json", "--fault", fault,
                          extra ? extra : "--json", NULL);
  if (rc != 1 || (!strstr(err, want1) && !(want2 && strstr(err, want2))))
    fprintf(stderr, "%s %s: exit %d\n%s\n%s\n", rig, fault, rc, out, err);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(out, "\"result\": \"fault\""));
  assert_true(strstr(err, want1) || (want2 && strstr(err, want2)));
  free(out);
  free(err);
}

static void test_play_device_faults(void **state) {
  (void)state;
  /* A Dynamixel's overload (Hardware Error Status, Alert flag). */
  expect_fault("humanoid", "overload:3@3s", NULL, "overload", NULL);
  /* A Feetech's overheating (status byte). */
  expect_fault("so_arm", "overheat:2@3s", NULL, "temperature", "overheat");
  /* A Dynamixel bus that browns out: the servos reset with torque off,
   * which the health poll sees. (A Maestro's or SSC-32's reset is gone by
   * the next command and cannot be seen over serial: README, Safety.) */
  expect_fault("humanoid", "brownout@3s", NULL, "limp", "torque");
  /* A stalled Dynamixel with read-back: its load error, or the tracking
   * error, whichever the device shows first. */
  expect_fault("humanoid", "stall:5@3s", "--readback", "id 5", "from its command");
}

/* ---- item 8: retries that happen ------------------------------------------------------ */

/* 5 % of the replies lost: the bust (health polls of its Maestro) and the
 * humanoid (polls of its Dynamixel bus) play to the end, every lost reply
 * retried within its tick and counted. */
static void test_play_drop_5_percent(void **state) {
  (void)state;
  static const char *const rigs[][2] = {{"bust", "maestro"},
                                        {"humanoid", "bus"}};
  for (int i = 0; i < 2; i++) {
    char rig_path[4096];
    rig_path_of(rig_path, sizeof rig_path, rigs[i][0]);
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                            rig_path, "--sim", "--fast", "--json", "--fault",
                            "drop:0.05", NULL);
    if (rc != 0)
      fprintf(stderr, "%s: exit %d\n%s\n%s\n", rigs[i][0], rc, out, err);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "\"result\": \"done\""));
    const char *d = json_device(out, rigs[i][1]);
    /* lost replies show as timeouts, or as short replies where one of a
     * poll's two Maestro replies was lost */
    assert_true(json_top(d, "retries") >= 1);
    assert_true(json_top(d, "polls_failed") >= 1);
    assert_true(json_top(d, "polls") > 40);
    free(out);
    free(err);
  }
}

/* ---- item 9: a show that did not happen is not a success -------------------------------- */

/* Reads and counts what the host sends to a pty master, so a write-only
 * board never fills the pty's buffer. */
typedef struct drain {
  int fd;
  volatile int stop;
  size_t got;
  pthread_t th;
} drain;

static void *drain_main(void *arg) {
  drain *d = arg;
  uint8_t buf[4096];
  while (!d->stop) {
    struct pollfd pf = {.fd = d->fd, .events = POLLIN};
    if (poll(&pf, 1, 20) > 0) {
      ssize_t k = read(d->fd, buf, sizeof buf);
      if (k > 0)
        d->got += (size_t)k;
    }
  }
  return NULL;
}

/* Every example rig pointed at a pty where nothing answers (a wrong port, an
 * unpowered board): the start is refused, naming the device, the port and
 * the baud, exit 1, and nothing but the presence check went out. With
 * --no-check (write-only wiring) it plays. */
static void test_play_nothing_answers(void **state) {
  (void)state;
  static const char *const rigs[][3] = {{"bust", "maestro", "115200"},
                                        {"humanoid", "bus", "1000000"},
                                        {"two_arm", "ssc", "115200"},
                                        {"head", "buslinker", "115200"},
                                        {"so_arm", "arm", "1000000"}};
  for (int i = 0; i < 5; i++) {
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    assert_true(m >= 0);
    assert_int_equal(grantpt(m), 0);
    assert_int_equal(unlockpt(m), 0);
    char slave[128];
    assert_int_equal(ptsname_r(m, slave, sizeof slave), 0);
    struct termios tio;
    int sfd = open(slave, O_RDWR | O_NOCTTY);
    assert_true(sfd >= 0);
    tcgetattr(sfd, &tio);
    cfmakeraw(&tio);
    tcsetattr(sfd, TCSANOW, &tio);
    char rig_path[4096], dev[512];
    rig_path_of(rig_path, sizeof rig_path, rigs[i][0]);
    snprintf(dev, sizeof dev, "%s=serial:%s?baud=%s", rigs[i][1], slave,
             rigs[i][2]);
    char *out = NULL, *err = NULL;
    int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                            rig_path, "--device", dev, "--no-rt", NULL);
    if (rc != 1)
      fprintf(stderr, "%s: exit %d\n%s\n%s\n", rigs[i][0], rc, out, err);
    assert_int_equal(rc, 1);
    char want[160];
    snprintf(want, sizeof want, "device '%s'", rigs[i][1]);
    if (!strstr(err, want) || !strstr(err, slave))
      fprintf(stderr, "%s: %s\n", rigs[i][0], err);
    assert_non_null(strstr(err, want));
    assert_non_null(strstr(err, slave));
    assert_non_null(strstr(err, "baud"));
    assert_non_null(strstr(err, "nothing was moved"));
    assert_null(strstr(out, "result:"));
    free(out);
    free(err);
    /* Write-only wiring: it plays (the first half second) and the board
     * got target frames. */
    drain dr = {.fd = m};
    assert_int_equal(pthread_create(&dr.th, NULL, drain_main, &dr), 0);
    rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                        "--device", dev, "--no-check", "--no-rt", "--to",
                        "0.5", NULL);
    dr.stop = 1;
    pthread_join(dr.th, NULL);
    if (rc != 0)
      fprintf(stderr, "%s --no-check: exit %d\n%s\n%s\n", rigs[i][0], rc, out,
              err);
    assert_int_equal(rc, 0);
    assert_true(dr.got > 1000);
    free(out);
    free(err);
    close(sfd);
    close(m);
  }
}

/* ---- item 10: the summary tells the truth ---------------------------------------------- */

static void test_play_truthful_summary(void **state) {
  (void)state;
  char rig_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "humanoid");
  char *out = NULL, *err = NULL;
  /* --lower-rate: the bus load reported is the new rate's. */
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--fast", "--json", "--readback", "--rate",
                          "1000", "--lower-rate", "--to", "1", NULL);
  assert_int_equal(rc, 0);
  const char *d = json_device(out, "bus");
  assert_non_null(strstr(d, "\"rate_lowered\": true"));
  double rate = json_top(d, "rate_hz"), load = json_top(d, "bus_load");
  assert_true(rate < 1000 && rate > 100);
  assert_true(load > 0.5 && load <= 0.9 + 1e-9);
  free(out);
  free(err);
  /* The options that change the show are echoed. */
  rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                      "--sim", "--fast", "--json", "--speed", "2", "--loop",
                      "2", "--from", "1", "--to", "3", NULL);
  assert_int_equal(rc, 0);
  const char *o = strstr(out, "\"options\": {");
  assert_non_null(o);
  assert_true(fabs(json_top(o, "from_s") - 1) < 1e-9);
  assert_true(fabs(json_top(o, "to_s") - 3) < 1e-9);
  assert_true(fabs(json_top(o, "speed") - 2) < 1e-9);
  assert_true(fabs(json_top(o, "loops") - 2) < 1e-9);
  free(out);
  free(err);
  /* Retarget counters cover the played range: the counts of 0..2 s and of
   * 2 s..end add up to the whole clip's (the frame at 2 s is in both). */
  char *o1 = NULL, *o2 = NULL, *o3 = NULL;
  assert_int_equal(tn_test_tendon(&o1, NULL, "play", TN_DEMO_CLIP, "--rig",
                                  rig_path, "--sim", "--fast", "--json", NULL),
                   0);
  assert_int_equal(tn_test_tendon(&o2, NULL, "play", TN_DEMO_CLIP, "--rig",
                                  rig_path, "--sim", "--fast", "--json",
                                  "--to", "2", NULL),
                   0);
  assert_int_equal(tn_test_tendon(&o3, NULL, "play", TN_DEMO_CLIP, "--rig",
                                  rig_path, "--sim", "--fast", "--json",
                                  "--from", "2", NULL),
                   0);
  tn_rig *r = load_rig(rig_path);
  int some = 0;
  static const char *const keys[] = {"retarget_clamped",
                                     "retarget_vel_limited",
                                     "retarget_acc_limited"};
  for (int k = 0; k < r->n_channels; k++) {
    const char *jn = r->joints[r->channels[k].joint].name;
    for (int q = 0; q < 3; q++) {
      double all = json_joint(o1, jn, keys[q]), a = json_joint(o2, jn, keys[q]),
             b = json_joint(o3, jn, keys[q]);
      assert_true(a + b >= all && a + b <= all + 1);
      assert_true(a <= all && b <= all);
      some += all > 0;
    }
  }
  assert_true(some > 0); /* the demo clip makes the humanoid's limits act */
  tn_rig_free(r);
  free(o1);
  free(o2);
  free(o3);
}

/* ---- items 13 and 15: outputs first, usage errors --------------------------------------- */

static void test_play_usage(void **state) {
  (void)state;
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "play", "--help", NULL), 0);
  assert_non_null(strstr(out, "usage: tendon play"));
  assert_non_null(strstr(out, "130"));
  assert_non_null(strstr(out, "--no-check"));
  assert_non_null(strstr(out, "--fast"));
  free(out);
  free(err);
  assert_int_equal(tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, NULL), 2);
  assert_non_null(strstr(err, "missing --rig"));
  free(out);
  free(err);
  char rig_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "bust");
  static const char *const bad[][4] = {
      {"--sim", "--speed", "0", "--speed wants"},
      {"--device", "nosuch=sim", "", "no device 'nosuch'"},
      {"--fast", "", "", "--fast needs --sim"},
      {"--sim", "--fault", "drop:1.5", "not a fault spec"},
      {"--sim", "--fault", "arms:drop:0.1", "arms"},
      {"--sim", "--from", "100", "beyond the end"},
      {"--sim", "--rate", "0.5", "--rate wants"},
      {"--sim-record", "x.csv", "", "--sim-record needs --sim"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    const char *a[3] = {bad[i][0], bad[i][1], bad[i][2]};
    int rc;
    if (!a[1][0])
      rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          a[0], NULL);
    else if (!a[2][0])
      rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          a[0], a[1], NULL);
    else
      rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          a[0], a[1], a[2], NULL);
    if (rc != 2 || !strstr(err, bad[i][3]))
      fprintf(stderr, "case %zu: exit %d: %s\n", i, rc, err);
    assert_int_equal(rc, 2);
    assert_non_null(strstr(err, bad[i][3]));
    free(out);
    free(err);
  }
}

/* A log or record into a folder that does not exist fails before anything
 * plays: exit 1 at once, no summary, no show. */
static void test_play_outputs_first(void **state) {
  (void)state;
  char rig_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "bust");
  char *tmp = tn_test_tmpdir();
  char bad[4096];
  snprintf(bad, sizeof bad, "%s/missing/run.csv", tmp);
  static const char *const opt[] = {"--log", "--sim-record"};
  for (int i = 0; i < 2; i++) {
    char *out = NULL, *err = NULL;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                            rig_path, "--sim", opt[i], bad, NULL);
    clock_gettime(CLOCK_MONOTONIC, &b);
    assert_int_equal(rc, 1);
    assert_non_null(strstr(err, "missing/run.csv"));
    assert_null(strstr(out, "result:"));
    /* a real-time show would take 10 s */
    assert_true((double)(b.tv_sec - a.tv_sec) < 5);
    free(out);
    free(err);
  }
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 12: every write is checked -------------------------------------------- */

/* The summary on a full stdout, and the log on a full device: exit 1 with
 * the exact write error, and the device node (one the test made: the
 * /dev/full driver, c 1 7) is still there afterwards. */
static void test_play_write_errors(void **state) {
  (void)state;
  char rig_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "bust");
  char *tmp = tn_test_tmpdir();
  char errp[4096];
  snprintf(errp, sizeof errp, "%s/err.txt", tmp);
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    int full = open("/dev/full", O_WRONLY);
    int e = open(errp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(full, 1);
    dup2(e, 2);
    execl(tn_test_tendon_bin(), "tendon", "play", TN_DEMO_CLIP, "--rig",
          rig_path, "--sim", "--fast", "--json", "--to", "1", (char *)NULL);
    _exit(127);
  }
  int st = 0;
  waitpid(pid, &st, 0);
  assert_true(WIFEXITED(st));
  assert_int_equal(WEXITSTATUS(st), 1);
  char *err = tn_test_read_file(errp, NULL);
  assert_non_null(err);
  assert_non_null(
      strstr(err, "tendon: stdout: write error: No space left on device"));
  free(err);
  char node[4096];
  snprintf(node, sizeof node, "%s/full", tmp);
  if (mknod(node, S_IFCHR | 0666, makedev(1, 7)) != 0) {
    fprintf(stderr, "SKIP part of %s: mknod not permitted (%s)\n", __func__,
            strerror(errno));
  } else {
    char *out = NULL;
    err = NULL;
    int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig",
                            rig_path, "--sim", "--fast", "--to", "1", "--log",
                            node, NULL);
    assert_int_equal(rc, 1);
    char want[4200];
    snprintf(want, sizeof want, "tendon: %s: write error: No space left on "
             "device", node);
    assert_non_null(strstr(err, want));
    struct stat sb;
    assert_int_equal(lstat(node, &sb), 0);
    assert_true(S_ISCHR(sb.st_mode));
    assert_int_equal(major(sb.st_rdev), 1);
    assert_int_equal(minor(sb.st_rdev), 7);
    free(out);
    free(err);
  }
  tn_test_rmdir(tmp);
  free(tmp);
}

/* ---- item 7: a hostile peer cannot hold the show -------------------------------- */

/* A TCP "serial bridge" that floods bytes forever from the moment it is
 * connected (the defect: tcp_flush looped for 40 s). The presence check
 * reads garbage and is bounded: the start is refused within seconds, and
 * nothing but the check went to the bridge. */
typedef struct flooder {
  int lfd;
  volatile int stop;
  size_t received;
  pthread_t th;
} flooder;

static void *flood_main(void *arg) {
  flooder *f = arg;
  int c = accept(f->lfd, NULL, NULL);
  if (c < 0)
    return NULL;
  fcntl(c, F_SETFL, O_NONBLOCK);
  uint8_t junk[4096];
  memset(junk, 0x5A, sizeof junk);
  while (!f->stop) {
    uint8_t in[512];
    ssize_t k = recv(c, in, sizeof in, 0);
    if (k > 0)
      f->received += (size_t)k;
    if (send(c, junk, sizeof junk, MSG_NOSIGNAL) < 0 && errno != EAGAIN)
      break;
  }
  close(c);
  return NULL;
}

static void test_play_flooding_peer(void **state) {
  (void)state;
  flooder f = {.lfd = socket(AF_INET, SOCK_STREAM, 0)};
  assert_true(f.lfd >= 0);
  struct sockaddr_in sa = {.sin_family = AF_INET,
                           .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
  assert_int_equal(bind(f.lfd, (struct sockaddr *)&sa, sizeof sa), 0);
  socklen_t sl = sizeof sa;
  assert_int_equal(getsockname(f.lfd, (struct sockaddr *)&sa, &sl), 0);
  assert_int_equal(listen(f.lfd, 1), 0);
  assert_int_equal(pthread_create(&f.th, NULL, flood_main, &f), 0);
  char rig_path[4096], dev[128];
  rig_path_of(rig_path, sizeof rig_path, "humanoid");
  snprintf(dev, sizeof dev, "bus=tcp:127.0.0.1:%d?baud=1000000",
           ntohs(sa.sin_port));
  struct timespec a, b;
  clock_gettime(CLOCK_MONOTONIC, &a);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--device", dev, "--no-rt", NULL);
  clock_gettime(CLOCK_MONOTONIC, &b);
  f.stop = 1;
  pthread_join(f.th, NULL);
  close(f.lfd);
  if (rc != 1)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 1);
  assert_non_null(strstr(err, "device 'bus'"));
  assert_non_null(strstr(err, "nothing was moved"));
  double took = (double)(b.tv_sec - a.tv_sec) + (double)(b.tv_nsec - a.tv_nsec) * 1e-9;
  assert_true(took < 10); /* 20 ids x 3 pings, each bounded */
  /* Only the check went out (pings of 10 bytes, up to three per id, and
   * the driver's set-up): no stream of targets (114 bytes a tick). */
  if (f.received > 1000)
    fprintf(stderr, "flood: %zu bytes received\n%s\n", f.received, err);
  assert_true(f.received <= 1000);
  free(out);
  free(err);
}

/* ---- playback controls ------------------------------------------------------------------ */

/* One dry run of the head (40 Hz) on clip seconds 1..3 with extra options,
 * on simulated time; returns the play phase in seconds (duration less the
 * park, the soft start and the stop) and its ticks. */
static double play_phase(const char *rig_path, const char *opt1,
                         const char *opt2, double *ticks) {
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--sim", "--fast", "--json", "--from", "1", "--to",
                          "3", opt1, opt2, NULL);
  if (rc != 0)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(out, "\"end\": \"done\""));
  double dur = json_top(out, "duration_s"), soft = json_top(out, "soft_start_s"),
         park = json_top(out, "park_s"), stop = json_top(out, "stop_s");
  double rate = json_top(json_device(out, "buslinker"), "rate_hz");
  *ticks = json_top(out, "ticks") - (park + soft + stop) * rate;
  free(out);
  free(err);
  return dur - park - soft - stop;
}

/* --from/--to play 2 s of the clip; --speed 2 halves that; --loop 2
 * doubles it and its ticks. Each within two ticks. */
static void test_play_speed_loop_window(void **state) {
  (void)state;
  char rig_path[4096];
  rig_path_of(rig_path, sizeof rig_path, "head");
  const double tick = 1.0 / 40;
  double t1, t2, t3;
  double p1 = play_phase(rig_path, "--speed", "1", &t1);
  assert_true(fabs(p1 - 2.0) <= 2 * tick);
  double p2 = play_phase(rig_path, "--speed", "2", &t2);
  assert_true(fabs(p2 - 1.0) <= 2 * tick);
  double p3 = play_phase(rig_path, "--loop", "2", &t3);
  assert_true(fabs(p3 - 4.0) <= 2 * tick);
  assert_true(fabs(t3 - 2 * t1) <= 3);
  assert_true(fabs(t2 - t1 / 2) <= 3);
}

/* --hold-end, in real time: after the clip it keeps holding the last
 * command until SIGINT, then runs the stop: exit 130. */
static void test_play_hold_end(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096], log_path[4096];
  rig_variant(tmp, "head", NULL, NULL, rig_path, sizeof rig_path);
  snprintf(log_path, sizeof log_path, "%s/hold.csv", tmp);
  char *argv[] = {(char *)tn_test_tendon_bin(), "play", TN_DEMO_CLIP, "--rig",
                  rig_path, "--skeletons", (char *)skeletons(), "--sim",
                  "--json", "--from", "1", "--to", "2", "--hold-end", "--log",
                  log_path, "--watchdog", "1000", NULL};
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  double now = (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
  char *out = NULL;
  double after;
  int rc = run_with_signal(argv, SIGINT, now + 6.0, now + 30, &out, &after);
  assert_int_equal(rc, 130);
  assert_non_null(strstr(out, "\"end\": \"stopped\""));
  double soft = json_top(out, "soft_start_s"), dur = json_top(out, "duration_s"),
         stop = json_top(out, "stop_s"), park = json_top(out, "park_s");
  assert_true(dur - stop > park + soft + 1.0 + 1.0);
  char *text = tn_test_read_file(log_path, NULL);
  assert_non_null(text);
  csv c;
  csv_parse(text, &c);
  double h0 = park + soft + 1.0 + 0.5, h1 = dur - stop - 0.05;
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
  assert_true(n >= 30);
  csv_free(&c);
  free(text);
  free(out);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* Every shared clip on every example rig (the first 2 s of each), on
 * simulated time: exit 0, the log within the rig's limits, the puppet
 * following within the servo model's tolerance. */
static void test_play_shared_clips(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  int n_clips = 0;
  char **clips = tn_test_list_files("bvh", &n_clips);
  assert_non_null(clips);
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
  char *tmp = tn_test_tmpdir();
  char log[4096];
  snprintf(log, sizeof log, "%s/shared.csv", tmp);
  int played = 0;
  for (int ci = 0; ci < n_clips; ci++)
    for (int ri = 0; ri < n_rigs; ri++) {
      char *out = NULL, *err = NULL;
      int rc = tn_test_tendon(&out, &err, "play", clips[ci], "--rig",
                              rigs[ri], "--sim", "--fast", "--json", "--to",
                              "2", "--log", log, NULL);
      if (rc != 0)
        fprintf(stderr, "%s on %s: exit %d\n%s\n%s\n", clips[ci], rigs[ri],
                rc, out, err);
      assert_int_equal(rc, 0);
      tn_rig *r = load_rig(rigs[ri]);
      char *text = tn_test_read_file(log, NULL);
      assert_non_null(text);
      csv c;
      csv_parse(text, &c);
      check_log(r, &c, out, 1.0 / r->rate_hz, 0);
      check_tracking(r, out, 1.0 / r->rate_hz);
      csv_free(&c);
      free(text);
      free(out);
      free(err);
      tn_rig_free(r);
      played++;
    }
  fprintf(stderr, "played %d shared clips on %d rigs\n", n_clips, n_rigs);
  assert_int_equal(played, n_clips * n_rigs);
  tn_test_free_list(clips);
  tn_test_rmdir(tmp);
  free(tmp);
}

/* One real-time dry run, the README's main job: the demo clip on the bust
 * over a pty emulator. */
static void test_play_realtime_smoke(void **state) {
  (void)state;
  char *tmp = tn_test_tmpdir();
  char rig_path[4096];
  rig_variant(tmp, "bust", "      protocol: compact",
              "      timeout_ms: 15\n      protocol: compact", rig_path,
              sizeof rig_path);
  char *out = NULL, *err = NULL;
  int rc = tn_test_tendon(&out, &err, "play", TN_DEMO_CLIP, "--rig", rig_path,
                          "--skeletons", skeletons(), "--sim", "--json",
                          "--to", "2", "--watchdog", "1000", NULL);
  if (rc != 0)
    fprintf(stderr, "exit %d\n%s\n%s\n", rc, out, err);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(out, "\"result\": \"done\""));
  free(out);
  free(err);
  tn_test_rmdir(tmp);
  free(tmp);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_play_usage),
      cmocka_unit_test(test_play_outputs_first),
      cmocka_unit_test(test_play_every_rig),
      cmocka_unit_test(test_play_start_speed),
      cmocka_unit_test(test_play_silent_bus_holds),
      cmocka_unit_test(test_play_two_boards),
      cmocka_unit_test(test_play_device_faults),
      cmocka_unit_test(test_play_drop_5_percent),
      cmocka_unit_test(test_play_nothing_answers),
      cmocka_unit_test(test_play_truthful_summary),
      cmocka_unit_test(test_play_write_errors),
      cmocka_unit_test(test_play_flooding_peer),
      cmocka_unit_test(test_play_speed_loop_window),
      cmocka_unit_test(test_play_sigpipe),
      cmocka_unit_test(test_play_shared_clips),
      cmocka_unit_test(test_play_realtime_smoke),
      cmocka_unit_test(test_play_signals),
      cmocka_unit_test(test_play_second_signal),
      cmocka_unit_test(test_play_hold_end),
      cmocka_unit_test(test_play_stall),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
