/* What tendon does to its outputs and inputs when things go wrong, seen on
 * the file system: a failed write never deletes or changes what the user did
 * not create (a device node, a FIFO, a symlink, a pre-existing file), every
 * write to stdout is checked ("tendon: stdout: write error: ..." and exit 1),
 * outputs are opened before any work (a bad -o fails at once, with input
 * that never comes), `sim --record` is on disk after a real SIGINT, BVH input
 * is bounded (devices, size caps, Frame Time, output frames), other mocap
 * formats are named, and `sim --fault` names a device that does not exist.
 *
 * Write failures are made without touching anything shared: RLIMIT_FSIZE in
 * the child (EFBIG) for regular files, a character node made here with mknod
 * (c 1 7 is the /dev/full driver; skipped visibly where mknod is refused),
 * /dev/full only ever as stdout (opened, never a target that could be
 * unlinked), and a FIFO whose reader leaves. */
#include "testutil.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <dirent.h>
#include <time.h>
#include <unistd.h>

#ifndef TN_DEMO_CLIP
#error "TN_DEMO_CLIP must name the generated demo clip"
#endif

/* ---- running tendon with chosen stdin, stdout and limits ------------------
 */

typedef struct run_opts {
  const char *stdout_path; /* opened O_WRONLY as stdout; NULL: captured */
  int stdin_fd;            /* dup'ed as stdin; -1: /dev/null */
  long fsize_limit;        /* RLIMIT_FSIZE in bytes; 0: none */
  int umask_set;
  mode_t umask_val;
  double timeout_s; /* 0: 20 s */
} run_opts;

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

typedef struct buf {
  char *p;
  size_t n;
} buf;

static void buf_add(buf *b, const char *d, size_t n) {
  b->p = realloc(b->p, b->n + n + 1);
  assert_non_null(b->p);
  memcpy(b->p + b->n, d, n);
  b->n += n;
  b->p[b->n] = '\0';
}

/* Run tendon with argv[1..] (NULL-terminated, argv[0] ignored). Returns the
 * exit status (128 + signal when killed); *out and *err (may be NULL) get
 * what it printed, *secs how long it ran. A child still running at the
 * timeout is killed (status 128 + SIGKILL). */
static int run(const run_opts *o, char **out, char **err, double *secs,
               char *const args[]) {
  char *argv[64];
  int n = 0;
  argv[n++] = (char *)tn_test_tendon_bin();
  for (int i = 0; args[i] && n < 63; i++)
    argv[n++] = args[i];
  argv[n] = NULL;
  int pout[2], perr[2];
  assert_int_equal(pipe(pout), 0);
  assert_int_equal(pipe(perr), 0);
  double t0 = now_s();
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    /* A test runner may have ignored SIGPIPE; tendon's filters keep the
     * default. EFBIG rather than a core dump when RLIMIT_FSIZE is hit. */
    signal(SIGPIPE, SIG_DFL);
    signal(SIGXFSZ, SIG_IGN);
    int in = o->stdin_fd >= 0 ? o->stdin_fd : open("/dev/null", O_RDONLY);
    dup2(in, 0);
    if (o->stdout_path) {
      int fd = open(o->stdout_path, O_WRONLY);
      if (fd < 0)
        _exit(126);
      dup2(fd, 1);
    } else {
      dup2(pout[1], 1);
    }
    dup2(perr[1], 2);
    close(pout[0]);
    close(perr[0]);
    if (o->fsize_limit > 0) {
      struct rlimit rl = {(rlim_t)o->fsize_limit, (rlim_t)o->fsize_limit};
      setrlimit(RLIMIT_FSIZE, &rl);
    }
    if (o->umask_set)
      umask(o->umask_val);
    execv(argv[0], argv);
    _exit(127);
  }
  close(pout[1]);
  close(perr[1]);
  buf bo = {0}, be = {0};
  buf_add(&bo, "", 0);
  buf_add(&be, "", 0);
  double deadline = t0 + (o->timeout_s > 0 ? o->timeout_s : 20);
  int open_fds = 2, killed = 0;
  int fds[2] = {pout[0], perr[0]};
  while (open_fds > 0) {
    struct pollfd pf[2] = {{fds[0], POLLIN, 0}, {fds[1], POLLIN, 0}};
    int left_ms = (int)((deadline - now_s()) * 1000);
    if (left_ms <= 0) {
      kill(pid, SIGKILL);
      killed = 1;
      break;
    }
    if (poll(pf, 2, left_ms) < 0 && errno == EINTR)
      continue;
    for (int i = 0; i < 2; i++) {
      if (fds[i] < 0 || !(pf[i].revents & (POLLIN | POLLHUP)))
        continue;
      char tmp[65536];
      ssize_t k = read(fds[i], tmp, sizeof tmp);
      if (k > 0) {
        buf_add(i == 0 ? &bo : &be, tmp, (size_t)k);
      } else {
        close(fds[i]);
        fds[i] = -1;
        open_fds--;
      }
    }
  }
  for (int i = 0; i < 2; i++)
    if (fds[i] >= 0)
      close(fds[i]);
  int st = 0;
  waitpid(pid, &st, 0);
  if (secs)
    *secs = now_s() - t0;
  if (out)
    *out = bo.p;
  else
    free(bo.p);
  if (err)
    *err = be.p;
  else
    free(be.p);
  if (killed)
    return 128 + SIGKILL;
  return WIFSIGNALED(st) ? 128 + WTERMSIG(st) : WEXITSTATUS(st);
}

static const run_opts plain = {NULL, -1, 0, 0, 0, 0};

/* ---- file-system helpers ---------------------------------------------------
 */

static char *path_in(const char *dir, const char *name) {
  size_t n = strlen(dir) + strlen(name) + 2;
  char *p = malloc(n);
  assert_non_null(p);
  snprintf(p, n, "%s/%s", dir, name);
  return p;
}

/* The names in dir, sorted, as "a,b,c" (malloc'ed). */
static int cmp_str(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

static char *listing(const char *dir) {
  DIR *d = opendir(dir);
  assert_non_null(d);
  char *names[256];
  int n = 0;
  struct dirent *e;
  while ((e = readdir(d)) && n < 256)
    if (strcmp(e->d_name, ".") && strcmp(e->d_name, ".."))
      names[n++] = strdup(e->d_name);
  closedir(d);
  qsort(names, (size_t)n, sizeof *names, cmp_str);
  buf b = {0};
  buf_add(&b, "", 0);
  for (int i = 0; i < n; i++) {
    if (i)
      buf_add(&b, ",", 1);
    buf_add(&b, names[i], strlen(names[i]));
    free(names[i]);
  }
  return b.p;
}

static void assert_listing(const char *dir, const char *want) {
  char *got = listing(dir);
  if (strcmp(got, want))
    fail_msg("%s holds '%s', want '%s'", dir, got, want);
  free(got);
}

static void assert_file_is(const char *path, const char *want) {
  size_t n = 0;
  char *got = tn_test_read_file(path, &n);
  if (!got || n != strlen(want) || memcmp(got, want, n))
    fail_msg("%s: contents changed (%zu bytes)", path, n);
  free(got);
}

/* A character node c MAJ MIN at path; 0, or -1 when this system refuses
 * mknod (not root, or a container without CAP_MKNOD). */
static int make_node(const char *path, int maj, int min) {
  if (mknod(path, S_IFCHR | 0666, makedev((unsigned)maj, (unsigned)min)) == 0)
    return 0;
  fprintf(stderr, "SKIP part: mknod %s: %s\n", path, strerror(errno));
  return -1;
}

static void assert_node(const char *path, int maj, int min) {
  struct stat st;
  if (lstat(path, &st) != 0)
    fail_msg("%s is gone: %s", path, strerror(errno));
  assert_true(S_ISCHR(st.st_mode));
  assert_int_equal(major(st.st_rdev), maj);
  assert_int_equal(minor(st.st_rdev), min);
}

/* The BVH `tendon convert DEMO` writes, for comparing outputs. */
static char *demo_as_converted(void) {
  char *out = NULL;
  char *args[] = {"convert", TN_DEMO_CLIP, NULL};
  assert_int_equal(run(&plain, &out, NULL, NULL, args), 0);
  assert_true(strncmp(out, "HIERARCHY", 9) == 0);
  return out;
}

/* ---- -o targets ------------------------------------------------------------
 */

/* New files get 0666 & ~umask as with fopen; an overwritten file keeps its
 * mode; a symlink stays a symlink and its target gets the contents; nothing
 * else is left in the folder. */
static void test_targets_written(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *want = demo_as_converted();
  char *n1 = path_in(dir, "a.bvh"), *n2 = path_in(dir, "b.bvh");
  char *pre = path_in(dir, "pre.bvh"), *link = path_in(dir, "link.bvh");
  run_opts o = plain;
  o.umask_set = 1;
  o.umask_val = 022;
  char *a1[] = {"convert", TN_DEMO_CLIP, "-o", n1, NULL};
  assert_int_equal(run(&o, NULL, NULL, NULL, a1), 0);
  o.umask_val = 077;
  char *a2[] = {"convert", TN_DEMO_CLIP, "-o", n2, NULL};
  assert_int_equal(run(&o, NULL, NULL, NULL, a2), 0);
  struct stat st;
  assert_int_equal(stat(n1, &st), 0);
  assert_int_equal(st.st_mode & 07777, 0644);
  assert_int_equal(stat(n2, &st), 0);
  assert_int_equal(st.st_mode & 07777, 0600);
  assert_file_is(n1, want);
  assert_int_equal(tn_test_write_file(pre, "old\n", 4), 0);
  assert_int_equal(chmod(pre, 0640), 0);
  assert_int_equal(symlink("pre.bvh", link), 0);
  char *a3[] = {"edit", TN_DEMO_CLIP, "-o", link, NULL};
  assert_int_equal(run(&plain, NULL, NULL, NULL, a3), 0);
  assert_int_equal(lstat(link, &st), 0);
  assert_true(S_ISLNK(st.st_mode));
  char target[64];
  ssize_t tl = readlink(link, target, sizeof target - 1);
  assert_int_equal(tl, 7);
  target[tl] = '\0';
  assert_string_equal(target, "pre.bvh");
  assert_int_equal(stat(pre, &st), 0);
  assert_int_equal(st.st_mode & 07777, 0640);
  assert_file_is(pre, want);
  assert_listing(dir, "a.bvh,b.bvh,link.bvh,pre.bvh");
  free(n1);
  free(n2);
  free(pre);
  free(link);
  free(want);
  tn_test_rmdir(dir);
  free(dir);
}

/* A write that fails (the file size limit, EFBIG) leaves a pre-existing
 * file, a symlink and its target exactly as they were, creates nothing at a
 * new path and leaves no temporary file, for convert and edit alike. */
static void test_failed_write_keeps_files(void **state) {
  (void)state;
  const char *cmds[][3] = {{"convert", NULL, NULL}, {"edit", "--speed", "0.5"}};
  for (int c = 0; c < 2; c++) {
    char *dir = tn_test_tmpdir();
    char *pre = path_in(dir, "pre.bvh"), *link = path_in(dir, "link.bvh");
    char *tgt = path_in(dir, "target.bvh"), *fresh = path_in(dir, "new.bvh");
    assert_int_equal(tn_test_write_file(pre, "precious\n", 9), 0);
    assert_int_equal(chmod(pre, 0640), 0);
    assert_int_equal(tn_test_write_file(tgt, "linked\n", 7), 0);
    assert_int_equal(symlink("target.bvh", link), 0);
    const char *outs[] = {pre, link, fresh};
    for (int k = 0; k < 3; k++) {
      run_opts o = plain;
      o.fsize_limit = 4096; /* the output is 66 kB */
      char *args[8] = {
          (char *)cmds[c][0], TN_DEMO_CLIP,       "-o", (char *)outs[k],
          (char *)cmds[c][1], (char *)cmds[c][2], NULL};
      char *err = NULL;
      assert_int_equal(run(&o, NULL, &err, NULL, args), 1);
      char want[4200];
      snprintf(want, sizeof want, "tendon: %s: write error: File too large\n",
               outs[k]);
      if (strcmp(err, want))
        fail_msg("%s -o %s: stderr '%s'", cmds[c][0], outs[k], err);
      free(err);
    }
    assert_file_is(pre, "precious\n");
    struct stat st;
    assert_int_equal(stat(pre, &st), 0);
    assert_int_equal(st.st_mode & 07777, 0640);
    assert_int_equal(lstat(link, &st), 0);
    assert_true(S_ISLNK(st.st_mode));
    assert_file_is(tgt, "linked\n");
    assert_listing(dir, "link.bvh,pre.bvh,target.bvh");
    free(pre);
    free(link);
    free(tgt);
    free(fresh);
    tn_test_rmdir(dir);
    free(dir);
  }
}

/* A device node as -o: the /dev/full driver fails the write with the exact
 * message and the node is still there; the /dev/null driver succeeds and is
 * still a device. Made here, in a temporary folder. */
static void test_device_node_target(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *full = path_in(dir, "full"), *null = path_in(dir, "null");
  if (make_node(full, 1, 7) != 0) {
    tn_test_rmdir(dir);
    free(dir);
    free(full);
    free(null);
    skip();
  }
  assert_int_equal(make_node(null, 1, 3), 0);
  const char *cmds[][3] = {
      {"convert", NULL, NULL}, {"edit", "--despike", NULL}, {"fk", NULL, NULL}};
  for (int c = 0; c < 3; c++) {
    char *args[8] = {(char *)cmds[c][0], TN_DEMO_CLIP, "-o", full,
                     (char *)cmds[c][1], NULL};
    char *err = NULL;
    assert_int_equal(run(&plain, NULL, &err, NULL, args), 1);
    char want[4200];
    snprintf(want, sizeof want,
             "tendon: %s: write error: No space left on device\n", full);
    if (!strstr(err, want))
      fail_msg("%s: stderr '%s'", cmds[c][0], err);
    free(err);
    assert_node(full, 1, 7);
    args[3] = null;
    assert_int_equal(run(&plain, NULL, NULL, NULL, args), 0);
    assert_node(null, 1, 3);
  }
  assert_listing(dir, "full,null");
  free(full);
  free(null);
  tn_test_rmdir(dir);
  free(dir);
}

/* A FIFO as -o: read to the end it gets the whole BVH; when its reader
 * leaves early, edit ends by SIGPIPE (the default, as for any filter) and
 * the FIFO is still a FIFO. */
static void test_fifo_target(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *fifo = path_in(dir, "fifo"), *got = path_in(dir, "got");
  assert_int_equal(mkfifo(fifo, 0600), 0);
  for (int early = 0; early < 2; early++) {
    pid_t rd = fork();
    assert_true(rd >= 0);
    if (rd == 0) {
      int fd = open(fifo, O_RDONLY);
      int w = early ? -1 : open(got, O_WRONLY | O_CREAT | O_TRUNC, 0600);
      char b[4096];
      ssize_t k;
      size_t total = 0;
      while ((k = read(fd, b, early ? 100 : sizeof b)) > 0) {
        total += (size_t)k;
        if (w >= 0 && write(w, b, (size_t)k) != k)
          _exit(2);
        if (early)
          break;
      }
      _exit(total > 0 ? 0 : 1);
    }
    /* 1000 fps makes an output of megabytes, far beyond the pipe. */
    char *args[] = {"edit", TN_DEMO_CLIP, "--resample", "1000",
                    "-o",   fifo,         NULL};
    int rc = run(&plain, NULL, NULL, NULL, args);
    int st;
    assert_int_equal(waitpid(rd, &st, 0), rd);
    assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
    assert_int_equal(rc, early ? 128 + SIGPIPE : 0);
    struct stat fs;
    assert_int_equal(lstat(fifo, &fs), 0);
    assert_true(S_ISFIFO(fs.st_mode));
  }
  size_t n = 0;
  char *text = tn_test_read_file(got, &n);
  assert_non_null(text);
  assert_true(strncmp(text, "HIERARCHY", 9) == 0 && n > (1u << 20));
  assert_non_null(strstr(text, "Frame Time: 0.001\n"));
  assert_true(text[n - 1] == '\n');
  free(text);
  assert_listing(dir, "fifo,got");
  free(fifo);
  free(got);
  tn_test_rmdir(dir);
  free(dir);
}

/* ---- stdout ----------------------------------------------------------------
 */

/* Every command's results to a full stdout: exit 1 and the one exact line,
 * once. /dev/full is only opened as stdout here, never given as a path. */
static void test_stdout_full(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char rig[4096], humanoid[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  snprintf(humanoid, sizeof humanoid, "%s/config/rigs/humanoid.yaml",
           tn_test_source_dir());
  char *targets = path_in(dir, "t.csv"), *csv = path_in(dir, "r.csv");
  const char *t = "0.0,-0.35,0.02\n0.01,-0.33,0.0\n";
  assert_int_equal(tn_test_write_file(targets, t, strlen(t)), 0);
  char *cases[][10] = {
      {"info", TN_DEMO_CLIP, NULL},
      {"info", TN_DEMO_CLIP, "--json", NULL},
      {"fk", TN_DEMO_CLIP, NULL},
      {"fk", TN_DEMO_CLIP, "--format", "json", NULL},
      {"convert", TN_DEMO_CLIP, NULL},
      {"edit", TN_DEMO_CLIP, "--speed", "2", NULL},
      {"retarget", TN_DEMO_CLIP, "--rig", rig, NULL},
      {"retarget", TN_DEMO_CLIP, "--rig", rig, "-o", csv, "--json", NULL},
      {"rig", "show", rig, "--json", NULL},
      {"rig", "show", rig, NULL},
      {"rig", "check", rig, NULL},
      {"rig", "detect", TN_DEMO_CLIP, "--json", NULL},
      {"ik", "--rig", humanoid, "--chain", "l_foot", "--targets", targets,
       NULL},
      {"sim", "--driver", "maestro", NULL},
      {"convert", "--help", NULL},
      {"--version", NULL},
  };
  run_opts o = plain;
  o.stdout_path = "/dev/full";
  const char *line = "tendon: stdout: write error: No space left on device\n";
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    char *err = NULL;
    int rc = run(&o, NULL, &err, NULL, cases[i]);
    const char *at = strstr(err, line);
    if (rc != 1 || !at || strstr(at + 1, line))
      fail_msg("%s %s: rc %d, stderr '%s'", cases[i][0], cases[i][1], rc, err);
    free(err);
  }
  free(targets);
  free(csv);
  tn_test_rmdir(dir);
  free(dir);
}

/* ---- outputs opened before the work ----------------------------------------
 */

/* -o into a folder that does not exist fails at once, with stdin a pipe
 * that never delivers a byte: a command that read its input first would
 * hang there. Nothing is left in the parent folder. */
static void test_output_opened_first(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *bad = path_in(dir, "missing/x.bvh"), *plainf = path_in(dir, "plain");
  char *through = path_in(dir, "plain/x.csv");
  assert_int_equal(tn_test_write_file(plainf, "x", 1), 0);
  char rig[4096], humanoid[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  snprintf(humanoid, sizeof humanoid, "%s/config/rigs/humanoid.yaml",
           tn_test_source_dir());
  int p[2];
  assert_int_equal(pipe(p), 0);
  char *cases[][10] = {
      {"convert", "-", "-o", bad, NULL},
      {"edit", "-", "--speed", "2", "-o", bad, NULL},
      {"fk", "-", "-o", bad, NULL},
      {"retarget", "-", "--rig", rig, "-o", bad, "--format", "bvh", NULL},
      {"ik", "--rig", humanoid, "--chain", "l_foot", "--targets", "-", "-o",
       bad, NULL},
      {"rig", "show", rig, "-o", bad, NULL},
      {"convert", "-", "-o", through, NULL},
      {"sim", "--driver", "maestro", "--record", bad, NULL},
  };
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
    run_opts o = plain;
    o.stdin_fd = p[0];
    o.timeout_s = 5;
    char *out = NULL, *err = NULL;
    double secs = 0;
    int rc = run(&o, &out, &err, &secs, cases[i]);
    const char *target = i == 6 ? through : bad;
    char want[4200];
    snprintf(want, sizeof want, "tendon: open %s: %s\n", target,
             i == 6 ? "Not a directory" : "No such file or directory");
    if (rc != 1 || strcmp(err, want) || out[0])
      fail_msg("%s: rc %d after %.2f s, stdout '%.40s', stderr '%s'",
               cases[i][0], rc, secs, out, err);
    assert_true(secs < 5);
    free(out);
    free(err);
  }
  close(p[0]);
  close(p[1]);
  assert_listing(dir, "plain");
  assert_file_is(plainf, "x");
  free(bad);
  free(plainf);
  free(through);
  tn_test_rmdir(dir);
  free(dir);
}

/* ---- sim --record at a real signal ------------------------------------------
 */

typedef struct sim_child {
  pid_t pid;
  int out, err;
  char text[8192];
  size_t len;
} sim_child;

/* Start `tendon sim ARGS` and read stdout until "ready" (10 s deadline). */
static int start_sim(sim_child *c, char *const args[]) {
  int p[2], e[2];
  assert_int_equal(pipe(p), 0);
  assert_int_equal(pipe(e), 0);
  char *argv[32];
  int n = 0;
  argv[n++] = (char *)tn_test_tendon_bin();
  argv[n++] = "sim";
  for (int i = 0; args[i] && n < 31; i++)
    argv[n++] = args[i];
  argv[n] = NULL;
  c->pid = fork();
  assert_true(c->pid >= 0);
  if (c->pid == 0) {
    dup2(p[1], 1);
    dup2(e[1], 2);
    close(p[0]);
    close(p[1]);
    close(e[0]);
    close(e[1]);
    execv(argv[0], argv);
    _exit(127);
  }
  close(p[1]);
  close(e[1]);
  c->out = p[0];
  c->err = e[0];
  c->len = 0;
  c->text[0] = '\0';
  double deadline = now_s() + 10;
  while (!strstr(c->text, "ready\n")) {
    int left = (int)((deadline - now_s()) * 1000);
    if (left <= 0)
      return -1;
    struct pollfd pf = {c->out, POLLIN, 0};
    if (poll(&pf, 1, left) <= 0)
      continue;
    ssize_t k = read(c->out, c->text + c->len, sizeof c->text - 1 - c->len);
    if (k <= 0)
      return -1;
    c->len += (size_t)k;
    c->text[c->len] = '\0';
  }
  return 0;
}

/* Send sig, wait (10 s deadline); the exit status, stderr into *err. */
static int signal_sim(sim_child *c, int sig, char **err) {
  kill(c->pid, sig);
  buf be = {0};
  buf_add(&be, "", 0);
  double deadline = now_s() + 10;
  for (;;) {
    int left = (int)((deadline - now_s()) * 1000);
    if (left <= 0)
      break;
    struct pollfd pf = {c->err, POLLIN, 0};
    if (poll(&pf, 1, left) <= 0)
      continue;
    char tmp[4096];
    ssize_t k = read(c->err, tmp, sizeof tmp);
    if (k <= 0)
      break;
    buf_add(&be, tmp, (size_t)k);
  }
  /* stderr ends as the process exits, a moment before it can be reaped. */
  int st = 0, reaped = 0;
  while (!(reaped = waitpid(c->pid, &st, WNOHANG) == c->pid) &&
         now_s() < deadline)
    poll(NULL, 0, 10);
  if (!reaped) {
    kill(c->pid, SIGKILL);
    waitpid(c->pid, &st, 0);
    st = -1;
  }
  close(c->out);
  close(c->err);
  *err = be.p;
  return st == -1 ? -1 : WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

/* The recording's temporary file exists while serving (the output was
 * opened first); SIGINT, and likewise SIGHUP, put the CSV in place and exit
 * 0; nothing else is left in the folder. */
static void test_sim_record_at_signal(void **state) {
  (void)state;
  int sigs[] = {SIGINT, SIGHUP};
  for (int s = 0; s < 2; s++) {
    char *dir = tn_test_tmpdir();
    char *rec = path_in(dir, "rec.csv");
    char *args[] = {"--driver", "dynamixel",   "--ids", "1,2", "--record",
                    rec,        "--record-hz", "200",   NULL};
    sim_child c;
    assert_int_equal(start_sim(&c, args), 0);
    char *during = listing(dir);
    assert_true(strncmp(during, ".rec.csv.tendon-", 16) == 0);
    assert_null(strchr(during, ','));
    free(during);
    char *err = NULL;
    assert_int_equal(signal_sim(&c, sigs[s], &err), 0);
    assert_string_equal(err, "");
    free(err);
    assert_listing(dir, "rec.csv");
    char *text = tn_test_read_file(rec, NULL);
    assert_non_null(text);
    assert_true(strncmp(text, "time,bus.1,bus.2\n", 17) == 0);
    int rows = 0;
    for (const char *p = text + 17; *p; p++)
      rows += *p == '\n';
    /* The recorder writes a row when it starts and one at the stop (which
     * may be the same when the signal comes first). */
    assert_true(rows >= 1);
    assert_true(text[strlen(text) - 1] == '\n');
    free(text);
    free(rec);
    tn_test_rmdir(dir);
    free(dir);
  }
}

/* --record to a full device node: the write error at SIGINT, exit 1, and
 * the node is still there. */
static void test_sim_record_full(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  char *full = path_in(dir, "full");
  if (make_node(full, 1, 7) != 0) {
    free(full);
    tn_test_rmdir(dir);
    free(dir);
    skip();
  }
  char *args[] = {"--driver", "maestro", "--record", full, NULL};
  sim_child c;
  assert_int_equal(start_sim(&c, args), 0);
  char *err = NULL;
  assert_int_equal(signal_sim(&c, SIGINT, &err), 1);
  char want[4200];
  snprintf(want, sizeof want,
           "tendon: %s: write error: No space left on device\n", full);
  assert_string_equal(err, want);
  free(err);
  assert_node(full, 1, 7);
  assert_listing(dir, "full");
  free(full);
  tn_test_rmdir(dir);
  free(dir);
}

/* ---- sim --fault ------------------------------------------------------------
 */

static void test_sim_fault_usage(void **state) {
  (void)state;
  char rig[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  char *err = NULL;
  char *a1[] = {"sim", "--rig", rig, "--fault", "arms:drop:0.1", NULL};
  assert_int_equal(run(&plain, NULL, &err, NULL, a1), 2);
  const char *want = "tendon: --fault arms:drop:0.1: no device 'arms' "
                     "(devices: maestro)\n";
  assert_true(strncmp(err, want, strlen(want)) == 0);
  free(err);
  char *a2[] = {"sim", "--rig", rig, "--fault", "maestro:drop:7", NULL};
  assert_int_equal(run(&plain, NULL, &err, NULL, a2), 2);
  assert_non_null(strstr(err, "bad fault spec 'maestro:drop:7'"));
  free(err);
  char *a3[] = {"sim", "--driver", "lx16a",          "--name",
                "arm", "--fault",  "leg:silent:1+1", NULL};
  assert_int_equal(run(&plain, NULL, &err, NULL, a3), 2);
  assert_non_null(strstr(err, "no device 'leg' (devices: arm)"));
  free(err);
}

/* ---- BVH input bounds
 * -------------------------------------------------------- */

static const char tiny_head[] =
    "HIERARCHY\nROOT a\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation "
    "Yrotation\n  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\nMOTION\n"
    "Frames: 3\n";

static char *tiny_file(const char *dir, const char *name, const char *ft) {
  char *p = path_in(dir, name);
  char text[1024];
  snprintf(text, sizeof text, "%sFrame Time: %s\n0 0 0\n10 0 0\n20 0 0\n",
           tiny_head, ft);
  assert_int_equal(tn_test_write_file(p, text, strlen(text)), 0);
  return p;
}

static void expect_fail(char *const args[], int want_rc, const char *want_err,
                        double max_s) {
  char *err = NULL;
  double secs = 0;
  int rc = run(&plain, NULL, &err, &secs, args);
  if (rc != want_rc || !strstr(err, want_err) || secs > max_s)
    fail_msg("%s %s: rc %d after %.2f s, stderr '%s', want %d and '%s'",
             args[0], args[1], rc, secs, err, want_rc, want_err);
  free(err);
}

static void test_bvh_input_bounds(void **state) {
  (void)state;
  char *dir = tn_test_tmpdir();
  /* Devices are refused at once, by every command that reads BVH. */
  char *a1[] = {"info", "/dev/zero", NULL};
  expect_fail(a1, 1,
              "tendon: /dev/zero: error: is a character device, not a file", 2);
  char *a2[] = {"fk", "/dev/urandom", NULL};
  expect_fail(a2, 1, "tendon: /dev/urandom: error: is a character device", 2);
  char rig[4096];
  snprintf(rig, sizeof rig, "%s/config/rigs/bust.yaml", tn_test_source_dir());
  char *a3[] = {"retarget", "/dev/zero", "--rig", rig, NULL};
  expect_fail(a3, 1, "is a character device", 2);
  /* Frame Time 100000 is refused where it is written (line 13, col 13). */
  char *huge = tiny_file(dir, "huge.bvh", "100000");
  char want[4200];
  snprintf(want, sizeof want,
           "tendon: %s:13:13: error: Frame Time 100000 s is longer than the "
           "10 s limit",
           huge);
  char *a4[] = {"convert", huge, "--fps", "120", NULL};
  expect_fail(a4, 1, want, 2);
  /* 3 frames 10 s apart: resampled to 1 MHz would be 20000001 frames,
   * refused before any is made, fast. */
  char *ten = tiny_file(dir, "ten.bvh", "10");
  char *a5[] = {"convert", ten, "--fps", "1e6", NULL};
  expect_fail(a5, 1,
              "tendon: --fps 1e6: 20000001 output frames, more than the limit "
              "of 1000000 (raise the limit with --max-frames N)\n",
              2);
  char *a6[] = {"edit", ten, "--speed", "1e-9", NULL};
  expect_fail(a6, 1,
              "tendon: --speed 1e-9: 2000000001 output frames, more than the "
              "limit of 1000000",
              2);
  char *a7[] = {"edit", ten, "--shift", "1e9", NULL};
  expect_fail(a7, 1, "tendon: --shift 1e9: 100000003 output frames", 2);
  char *a8[] = {"edit", ten, "--max-frames", "20", "--resample", "1", NULL};
  expect_fail(a8, 1,
              "tendon: --resample 1: 21 output frames, more than the limit of "
              "20",
              2);
  char *a9[] = {"edit", ten, "--max-frames", "21", "--resample", "1", NULL};
  char *out = NULL;
  assert_int_equal(run(&plain, &out, NULL, NULL, a9), 0);
  assert_non_null(strstr(out, "Frames: 21\nFrame Time: 1\n"));
  free(out);
  /* The retargeter's output counts too: the demo's 6 s (361 frames at
   * 60 fps) at 1 kHz is 6001 frames. */
  char *a10[] = {"retarget", TN_DEMO_CLIP, "--rig", rig, "--max-frames",
                 "361",      "--rate",     "1000",  NULL};
  expect_fail(a10, 1,
              "at 1000 Hz: 6001 output frames, more than the limit of 361", 2);
  /* An input frame count above --max-frames is refused as read. */
  char *a11[] = {"info", ten, "--max-frames", "2", NULL};
  expect_fail(a11, 1, "Frames: 3 exceeds the limit of 2 frames", 2);
  /* Options out of range are usage errors. */
  char *u1[] = {"info", ten, "--max-input-mb", "0", NULL};
  expect_fail(u1, 2, "--max-input-mb must be 1 to 2047", 2);
  char *u2[] = {"convert", ten, "--max-frames", "20000000", NULL};
  expect_fail(u2, 2, "--max-frames must be 1 to 10000000", 2);
  char *u3[] = {"convert", ten, "--fps", "0.05", NULL};
  expect_fail(u3, 2, "--fps must be a number in [0.1, 1e6]", 2);
  free(huge);
  free(ten);
  tn_test_rmdir(dir);
  free(dir);
}

/* A pipe on stdin that never ends is read up to --max-input-mb and then
 * refused, with the way to raise the limit. */
static void test_bvh_stdin_cap(void **state) {
  (void)state;
  int p[2];
  assert_int_equal(pipe(p), 0);
  pid_t w = fork();
  assert_true(w >= 0);
  if (w == 0) {
    close(p[0]);
    signal(SIGPIPE, SIG_IGN);
    char chunk[8192];
    memset(chunk, ' ', sizeof chunk);
    if (write(p[1], "HIERARCHY\n", 10) < 0)
      _exit(1);
    for (;;)
      if (write(p[1], chunk, sizeof chunk) < 0)
        _exit(errno == EPIPE ? 0 : 1);
  }
  close(p[1]);
  run_opts o = plain;
  o.stdin_fd = p[0];
  o.timeout_s = 10;
  char *err = NULL;
  double secs = 0;
  char *args[] = {"info", "-", "--max-input-mb", "1", NULL};
  assert_int_equal(run(&o, NULL, &err, &secs, args), 1);
  close(p[0]);
  assert_string_equal(err,
                      "tendon: -: error: the input is larger than the input "
                      "limit of 1 MiB\n"
                      "tendon: note: --max-input-mb N and --max-frames N raise "
                      "the limits (now 1 MiB, 1000000 frames)\n");
  assert_true(secs < 5);
  free(err);
  int st;
  assert_int_equal(waitpid(w, &st, 0), w);
  assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0); /* it saw EPIPE */
}

/* The shared C3D, ASF and AMC files: one line naming the format, exit 1. */
static void test_other_formats(void **state) {
  (void)state;
  TN_REQUIRE_MOCAP();
  static const char *const kinds[][2] = {
      {".c3d", "C3D"}, {".asf", "ASF"}, {".amc", "AMC"}};
  for (int k = 0; k < 3; k++) {
    int n = 0;
    char **list = tn_test_list_files(kinds[k][0], &n);
    assert_true(n >= 1);
    for (int i = 0; i < n; i++) {
      const char *cmd = i % 3 == 0 ? "info" : i % 3 == 1 ? "fk" : "convert";
      char *args[] = {(char *)cmd, list[i], NULL};
      char *err = NULL;
      assert_int_equal(run(&plain, NULL, &err, NULL, args), 1);
      char want[4200];
      snprintf(want, sizeof want,
               "tendon: %s: not a BVH file (looks like %s; supported: BVH)\n",
               list[i], kinds[k][1]);
      if (strcmp(err, want))
        fail_msg("%s %s: '%s'", cmd, list[i], err);
      free(err);
    }
    tn_test_free_list(list);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_targets_written),
      cmocka_unit_test(test_failed_write_keeps_files),
      cmocka_unit_test(test_device_node_target),
      cmocka_unit_test(test_fifo_target),
      cmocka_unit_test(test_stdout_full),
      cmocka_unit_test(test_output_opened_first),
      cmocka_unit_test(test_sim_record_at_signal),
      cmocka_unit_test(test_sim_record_full),
      cmocka_unit_test(test_sim_fault_usage),
      cmocka_unit_test(test_bvh_input_bounds),
      cmocka_unit_test(test_bvh_stdin_cap),
      cmocka_unit_test(test_other_formats),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
