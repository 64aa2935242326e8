/* `tendon sim` as a user runs it: started as a child process, its pty path
 * read from stdout, spoken to with raw vector bytes from the shared protocol
 * docs by a client that knows nothing of tendon, stopped with SIGTERM; then
 * the exit status, the recording and the trace are checked. */
#include "testutil.h"

#include "core/clock.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

static tn_ns now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (tn_ns)ts.tv_sec * TN_NS_PER_S + ts.tv_nsec;
}

typedef struct child {
  pid_t pid;
  int out; /* its stdout */
  char text[8192];
  size_t len;
} child;

/* Start `tendon sim ARGS...` and read its stdout until "ready" (or a
 * deadline). Returns 0 when ready was seen. */
static int start_sim(child *c, char *const args[]) {
  int p[2];
  if (pipe(p) != 0)
    return -1;
  char *argv[32];
  int n = 0;
  argv[n++] = (char *)tn_test_tendon_bin();
  argv[n++] = "sim";
  for (int i = 0; args[i] && n < 31; i++)
    argv[n++] = args[i];
  argv[n] = NULL;
  c->pid = fork();
  if (c->pid == 0) {
    dup2(p[1], 1);
    close(p[0]);
    close(p[1]);
    execv(argv[0], argv);
    _exit(127);
  }
  close(p[1]);
  c->out = p[0];
  c->len = 0;
  c->text[0] = '\0';
  tn_ns deadline = now_ns() + 10 * TN_NS_PER_S;
  while (!strstr(c->text, "ready\n") && !strstr(c->text, "\"ready\":true}")) {
    tn_ns left = deadline - now_ns();
    if (left <= 0)
      return -1;
    struct pollfd pf = {.fd = c->out, .events = POLLIN};
    if (poll(&pf, 1, (int)(left / TN_NS_PER_MS) + 1) <= 0)
      continue;
    ssize_t k = read(c->out, c->text + c->len, sizeof c->text - 1 - c->len);
    if (k <= 0)
      return -1;
    c->len += (size_t)k;
    c->text[c->len] = '\0';
  }
  return 0;
}

/* SIGTERM and wait (with a deadline); returns the exit status or -1. */
static int stop_sim(child *c) {
  kill(c->pid, SIGTERM);
  tn_ns deadline = now_ns() + 10 * TN_NS_PER_S;
  int st;
  for (;;) {
    pid_t r = waitpid(c->pid, &st, WNOHANG);
    if (r == c->pid)
      break;
    if (now_ns() > deadline) {
      kill(c->pid, SIGKILL);
      waitpid(c->pid, &st, 0);
      close(c->out);
      return -1;
    }
    struct pollfd none;
    poll(&none, 0, 10);
  }
  close(c->out);
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* The pty path of device `name` in "NAME serial:PATH?baud=N" lines. */
static int pty_of(const child *c, const char *name, char *path, size_t cap) {
  char key[80];
  snprintf(key, sizeof key, "%s serial:", name);
  const char *p = strstr(c->text, key);
  if (!p)
    return -1;
  p += strlen(key);
  size_t n = strcspn(p, "?\n");
  if (n >= cap)
    return -1;
  memcpy(path, p, n);
  path[n] = '\0';
  return 0;
}

static size_t hex(const char *s, uint8_t *out) {
  size_t n = 0;
  unsigned v;
  int used;
  while (sscanf(s, " %2x%n", &v, &used) == 1) {
    out[n++] = (uint8_t)v;
    s += used;
  }
  return n;
}

/* The vendor-doc client: raw termios, write request, read the reply. */
static int open_raw(const char *path) {
  int fd = open(path, O_RDWR | O_NOCTTY);
  if (fd < 0)
    return -1;
  struct termios t;
  tcgetattr(fd, &t);
  cfmakeraw(&t);
  cfsetspeed(&t, B1000000);
  tcsetattr(fd, TCSANOW, &t);
  return fd;
}

static void exchange(int fd, const char *req, const char *want) {
  uint8_t q[256], w[256], got[256];
  size_t nq = hex(req, q), nw = hex(want, w), ng = 0;
  assert_int_equal(write(fd, q, nq), (ssize_t)nq);
  tn_ns deadline = now_ns() + (nw ? 2000 : 100) * TN_NS_PER_MS;
  while (ng < (nw ? nw : 1)) {
    tn_ns left = deadline - now_ns();
    if (left <= 0)
      break;
    struct pollfd pf = {.fd = fd, .events = POLLIN};
    if (poll(&pf, 1, (int)(left / TN_NS_PER_MS) + 1) <= 0)
      continue;
    ssize_t k = read(fd, got + ng, sizeof got - ng);
    if (k > 0)
      ng += (size_t)k;
  }
  if (ng != nw || memcmp(got, w, nw) != 0)
    fail_msg("request %s: got %zu bytes, want %s", req, ng, want);
}

static void test_bare_bus(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char csv[4096], trace[4096];
  snprintf(csv, sizeof csv, "%s/out.csv", dir);
  snprintf(trace, sizeof trace, "%s/bus.trace", dir);
  char *args[] = {"--driver", "dynamixel", "--ids", "1-6", "--baud",
                  "1000000", "--record", csv, "--trace", dir, "--seed", "3",
                  NULL};
  child c;
  assert_int_equal(start_sim(&c, args), 0);
  char path[256];
  assert_int_equal(pty_of(&c, "bus", path, sizeof path), 0);
  int fd = open_raw(path);
  assert_true(fd >= 0);
  /* dynamixel.md D1/D2, D20/D8, D22 (goal 2048 -> we send D7, 512). */
  exchange(fd, "FF FF FD 00 01 03 00 01 19 4E",
           "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D");
  exchange(fd, "FF FF FD 00 01 06 00 03 40 00 01 DB 66",
           "FF FF FD 00 01 04 00 55 00 A1 0C");
  exchange(fd, "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",
           "FF FF FD 00 01 04 00 55 00 A1 0C");
  /* Wait until present position (D5) reads 512 = 00 02 00 00. */
  const char *want512 = "FF FF FD 00 01 08 00 55 00 00 02 00 00 ";
  tn_ns deadline = now_ns() + 5 * TN_NS_PER_S;
  int arrived = 0;
  while (!arrived && now_ns() < deadline) {
    uint8_t q[32], r[32];
    size_t nq = hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", q);
    assert_int_equal(write(fd, q, nq), (ssize_t)nq);
    size_t nr = 0;
    tn_ns d2 = now_ns() + 500 * TN_NS_PER_MS;
    while (nr < 15 && now_ns() < d2) {
      struct pollfd pf = {.fd = fd, .events = POLLIN};
      if (poll(&pf, 1, 50) > 0) {
        ssize_t k = read(fd, r + nr, sizeof r - nr);
        if (k > 0)
          nr += (size_t)k;
      }
    }
    uint8_t w[32];
    size_t nw = hex(want512, w);
    arrived = nr == 15 && memcmp(r, w, nw) == 0;
  }
  assert_true(arrived);
  close(fd);
  assert_int_equal(stop_sim(&c), 0);
  /* The recording: one column per servo; servo 1 ends at 512. */
  char *text = tn_test_read_file(csv, NULL);
  assert_non_null(text);
  assert_true(strncmp(text, "time,bus.1,bus.2,bus.3,bus.4,bus.5,bus.6\n", 41) ==
              0);
  char *last = text + strlen(text) - 2;
  while (last > text && *last != '\n')
    last--;
  double t, p1, p2, t0, q1, q2;
  assert_int_equal(sscanf(last + 1, "%lf,%lf,%lf", &t, &p1, &p2), 3);
  if (!(p1 > 511.5 && p1 < 512.5))
    fail_msg("last row: %.80s", last + 1);
  /* Servo 2 was never told anything: its shaft stays where the emulator
   * started it (a seeded pose, as a real bus is found), first row to last. */
  assert_int_equal(sscanf(text + 41, "%lf,%lf,%lf", &t0, &q1, &q2), 3);
  assert_true(t0 < t);
  assert_true(q2 == p2 && p2 >= 0 && p2 <= 4095);
  free(text);
  text = tn_test_read_file(trace, NULL);
  assert_non_null(text);
  assert_non_null(strstr(text, " > FF FF FD 00 01 03 00 01 19 4E\n"));
  assert_non_null(strstr(text, " < FF FF FD 00 01 07 00 55 00 06 04 26 65 5D\n"));
  free(text);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_rig_and_json(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char csv[4096], rig[4096];
  snprintf(csv, sizeof csv, "%s/bust.csv", dir);
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  char *args[] = {"--rig", rig, "--record", csv, "--json", NULL};
  child c;
  assert_int_equal(start_sim(&c, args), 0);
  const char *p = strstr(c.text, "{\"name\":\"maestro\",\"driver\":\"maestro\","
                                 "\"uri\":\"serial:");
  assert_non_null(p);
  p = strstr(p, "serial:") + 7;
  char path[256];
  size_t n = strcspn(p, "?\"");
  memcpy(path, p, n);
  path[n] = '\0';
  int fd = open_raw(path);
  assert_true(fd >= 0);
  /* maestro.md M1 then Get Position: 6000 = 70 17. Channel 2 is the rig's
   * neck_pan, zero 6000: 0 degrees. Channel 0 (waist) to 6300 = +10 deg. */
  exchange(fd, "84 02 70 2E", "");
  exchange(fd, "90 02", "70 17");
  exchange(fd, "84 00 1C 31", ""); /* 6300 = 0x189C: lo 1C, hi 31 */
  exchange(fd, "90 00", "9C 18");
  tn_ns end = now_ns() + 400 * TN_NS_PER_MS; /* let the servo get there */
  while (now_ns() < end) {
    struct pollfd none;
    poll(&none, 0, 20);
  }
  close(fd);
  assert_int_equal(stop_sim(&c), 0);
  char *text = tn_test_read_file(csv, NULL);
  assert_non_null(text);
  assert_true(strncmp(text, "time,waist,torso_lean,neck_pan,", 31) == 0);
  char *last = text + strlen(text) - 2;
  while (last > text && *last != '\n')
    last--;
  double t, waist, lean, pan;
  assert_int_equal(sscanf(last + 1, "%lf,%lf,%lf,%lf", &t, &waist, &lean, &pan),
                   4);
  assert_true(fabs(waist - 10) < 0.05);
  assert_true(fabs(pan) < 0.05);
  free(text);
  tn_test_rmdir(dir);
  free(dir);
}

static void test_every_rig(void **state) {
  (void)state;
  /* `tendon sim` serves every rig in config/rigs: one NAME URI line per
   * device, then ready, and a clean exit. */
  char pattern[4096];
  snprintf(pattern, sizeof pattern, "%s/config/rigs", tn_test_source_dir());
  const char *rigs[] = {"bust", "head", "humanoid", "two_arm"};
  for (size_t i = 0; i < sizeof rigs / sizeof rigs[0]; i++) {
    char path[4200];
    snprintf(path, sizeof path, "%s/%s.yaml", pattern, rigs[i]);
    if (access(path, R_OK) != 0)
      continue;
    char *args[] = {"--rig", path, NULL};
    child c;
    if (start_sim(&c, args) != 0)
      fail_msg("%s: no 'ready' (output: %s)", rigs[i], c.text);
    int lines = 0;
    for (const char *p = c.text; (p = strstr(p, " serial:/dev/pts/")); p++)
      lines++;
    assert_true(lines >= 1);
    assert_int_equal(stop_sim(&c), 0);
  }
}

static void test_usage_errors(void **state) {
  (void)state;
  char *err = NULL;
  assert_int_equal(tn_test_tendon(NULL, &err, "sim", NULL), 2);
  assert_non_null(strstr(err, "tendon: "));
  free(err);
  assert_int_equal(tn_test_tendon(NULL, NULL, "sim", "--driver", "odrive",
                                  NULL),
                   2);
  assert_int_equal(tn_test_tendon(NULL, NULL, "sim", "--driver", "maestro",
                                  "--fault", "drop:7", NULL),
                   2);
  assert_int_equal(tn_test_tendon(NULL, NULL, "sim", "--driver", "maestro",
                                  "--bogus", NULL),
                   2);
  assert_int_equal(tn_test_tendon(NULL, NULL, "sim", "--driver", "dynamixel",
                                  "--ids", "9-2", NULL),
                   1);
  /* A fault on a device that does not exist names it, and the devices
   * there are; a usage error like a spec that does not parse. */
  err = NULL;
  assert_int_equal(tn_test_tendon(NULL, &err, "sim", "--driver", "dynamixel",
                                  "--fault", "arms:drop:0.5", NULL),
                   2);
  assert_non_null(strstr(err, "tendon: --fault arms:drop:0.5: no device "
                              "'arms' (devices: bus)\n"));
  free(err);
  char *out = NULL;
  assert_int_equal(tn_test_tendon(&out, NULL, "sim", "--help", NULL), 0);
  assert_non_null(strstr(out, "--fault SPEC"));
  free(out);
}

/* --trace names a folder that does not exist yet (two levels): it is
 * created, and holds one trace per device of the bust rig once stopped.
 * A path through a regular file is refused with exit 1. */
static void test_trace_mkdir(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char trace[4096], rig[4096], file[4096];
  snprintf(trace, sizeof trace, "%s/new/tr", dir);
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  char *args[] = {"--rig", rig, "--trace", trace, NULL};
  child c;
  assert_int_equal(start_sim(&c, args), 0);
  assert_int_equal(stop_sim(&c), 0);
  /* every "NAME serial:..." line has its NAME.trace */
  int n = 0;
  for (const char *p = c.text; (p = strstr(p, " serial:")) != NULL; p++) {
    const char *b = p;
    while (b > c.text && b[-1] != '\n')
      b--;
    char path[4400];
    snprintf(path, sizeof path, "%s/%.*s.trace", trace, (int)(p - b), b);
    char *text = tn_test_read_file(path, NULL);
    if (!text)
      fail_msg("no trace %s", path);
    free(text);
    n++;
  }
  assert_true(n >= 1);
  snprintf(file, sizeof file, "%s/plain", dir);
  assert_int_equal(tn_test_write_file(file, "x", 1), 0);
  snprintf(trace, sizeof trace, "%s/plain/tr", dir);
  char *out = NULL, *err = NULL;
  assert_int_equal(tn_test_tendon(&out, &err, "sim", "--rig", rig, "--trace",
                                  trace, NULL),
                   1);
  assert_non_null(strstr(err, "cannot create the folder"));
  free(out);
  free(err);
  tn_test_rmdir(dir);
  free(dir);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_bare_bus),
      cmocka_unit_test(test_rig_and_json),
      cmocka_unit_test(test_every_rig),
      cmocka_unit_test(test_usage_errors),
      cmocka_unit_test(test_trace_mkdir),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
