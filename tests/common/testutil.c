/* Implementation of the shared test helpers. Uses fork/exec with pipes and a
 * poll loop so a child that hangs is killed at its deadline. */
#define _GNU_SOURCE
#include "testutil.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

const char *tn_test_mocap_dir(void) {
  static char buf[4096];
  const char *d = getenv("TN_MOCAP_DIR");
  if (!d || !*d)
    d = TN_MOCAP_DIR_DEFAULT;
  struct stat st;
  if (stat(d, &st) != 0 || !S_ISDIR(st.st_mode))
    return NULL;
  snprintf(buf, sizeof buf, "%s", d);
  return buf;
}

char *tn_test_mocap_path(const char *rel) {
  const char *d = tn_test_mocap_dir();
  if (!d)
    return NULL;
  char *p = NULL;
  if (asprintf(&p, "%s/%s", d, rel) < 0)
    return NULL;
  if (access(p, R_OK) != 0) {
    free(p);
    return NULL;
  }
  return p;
}

typedef struct strlist {
  char **v;
  int n, cap;
} strlist;

static void list_add(strlist *l, const char *s) {
  if (l->n + 2 > l->cap) {
    l->cap = l->cap ? l->cap * 2 : 16;
    l->v = realloc(l->v, sizeof *l->v * (size_t)l->cap);
  }
  l->v[l->n++] = strdup(s);
  l->v[l->n] = NULL;
}

static void walk(const char *dir, const char *ext, strlist *l) {
  DIR *d = opendir(dir);
  if (!d)
    return;
  struct dirent *e;
  while ((e = readdir(d))) {
    if (e->d_name[0] == '.')
      continue;
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
    struct stat st;
    if (stat(path, &st) != 0)
      continue;
    if (S_ISDIR(st.st_mode)) {
      walk(path, ext, l);
    } else {
      size_t n = strlen(e->d_name), m = strlen(ext);
      if (n > m && strcasecmp(e->d_name + n - m, ext) == 0)
        list_add(l, path);
    }
  }
  closedir(d);
}

static int cmp_str(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

char **tn_test_list_files(const char *ext, int *n) {
  const char *d = tn_test_mocap_dir();
  *n = 0;
  if (!d)
    return NULL;
  strlist l = {0};
  walk(d, ext, &l);
  if (!l.v) {
    l.v = calloc(1, sizeof *l.v);
    return l.v;
  }
  qsort(l.v, (size_t)l.n, sizeof *l.v, cmp_str);
  *n = l.n;
  return l.v;
}

void tn_test_free_list(char **list) {
  if (!list)
    return;
  for (char **p = list; *p; p++)
    free(*p);
  free(list);
}

const char *tn_test_source_dir(void) {
  const char *s = getenv("TN_SOURCE_DIR");
  return s && *s ? s : TN_SOURCE_DIR;
}

const char *tn_test_binary_dir(void) {
  const char *s = getenv("TN_BINARY_DIR");
  return s && *s ? s : TN_BINARY_DIR;
}

typedef struct buf {
  char *p;
  size_t n, cap;
} buf;

static void buf_add(buf *b, const char *d, size_t n) {
  if (b->n + n + 1 > b->cap) {
    b->cap = (b->n + n + 1) * 2;
    b->p = realloc(b->p, b->cap);
  }
  memcpy(b->p + b->n, d, n);
  b->n += n;
  b->p[b->n] = '\0';
}

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int tn_test_run(char *const argv[], const char *in, char **out, char **err,
                double timeout_s) {
  int pin[2], pout[2], perr[2];
  if (pipe(pin) || pipe(pout) || pipe(perr))
    return -1;
  pid_t pid = fork();
  if (pid < 0)
    return -1;
  if (pid == 0) {
    dup2(pin[0], 0);
    dup2(pout[1], 1);
    dup2(perr[1], 2);
    close(pin[1]);
    close(pout[0]);
    close(perr[0]);
    execv(argv[0], argv);
    _exit(127);
  }
  close(pin[0]);
  close(pout[1]);
  close(perr[1]);
  signal(SIGPIPE, SIG_IGN);
  size_t in_len = in ? strlen(in) : 0, in_off = 0;
  if (in_len == 0) {
    close(pin[1]);
    pin[1] = -1;
  } else {
    fcntl(pin[1], F_SETFL, O_NONBLOCK);
  }
  buf bo = {0}, be = {0};
  buf_add(&bo, "", 0);
  buf_add(&be, "", 0);
  double deadline = now_s() + timeout_s;
  int open_fds = 2;
  int killed = 0;
  while (open_fds > 0) {
    struct pollfd fds[3] = {{pout[0], POLLIN, 0}, {perr[0], POLLIN, 0},
                            {pin[1], POLLOUT, 0}};
    int left_ms = (int)((deadline - now_s()) * 1000);
    if (left_ms <= 0) {
      kill(pid, SIGKILL);
      killed = 1;
      break;
    }
    int r = poll(fds, pin[1] >= 0 ? 3 : 2, left_ms);
    if (r < 0 && errno == EINTR)
      continue;
    for (int i = 0; i < 2; i++) {
      if (fds[i].fd >= 0 && (fds[i].revents & (POLLIN | POLLHUP))) {
        char tmp[65536];
        ssize_t k = read(fds[i].fd, tmp, sizeof tmp);
        if (k > 0) {
          buf_add(i == 0 ? &bo : &be, tmp, (size_t)k);
        } else {
          close(fds[i].fd);
          if (i == 0)
            pout[0] = -1;
          else
            perr[0] = -1;
          open_fds--;
        }
      }
    }
    if (pin[1] >= 0 && (fds[2].revents & (POLLOUT | POLLERR | POLLHUP))) {
      ssize_t k = write(pin[1], in + in_off, in_len - in_off);
      if (k > 0)
        in_off += (size_t)k;
      if (k < 0 || in_off >= in_len) {
        close(pin[1]);
        pin[1] = -1;
      }
    }
  }
  if (pin[1] >= 0)
    close(pin[1]);
  if (pout[0] >= 0)
    close(pout[0]);
  if (perr[0] >= 0)
    close(perr[0]);
  int st = 0;
  waitpid(pid, &st, 0);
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
  if (WIFSIGNALED(st))
    return 128 + WTERMSIG(st);
  return WEXITSTATUS(st);
}

const char *tn_test_tendon_bin(void) {
  const char *s = getenv("TN_TENDON");
  return s && *s ? s : TN_TENDON_BIN;
}

int tn_test_tendon(char **out, char **err, ...) {
  char *argv[64];
  int n = 0;
  argv[n++] = (char *)tn_test_tendon_bin();
  va_list ap;
  va_start(ap, err);
  const char *a;
  while ((a = va_arg(ap, const char *)) && n < 63)
    argv[n++] = (char *)a;
  va_end(ap);
  argv[n] = NULL;
  return tn_test_run(argv, NULL, out, err, 120);
}

char *tn_test_tmpdir(void) {
  char tmpl[] = "/tmp/tendon-test-XXXXXX";
  char *d = mkdtemp(tmpl);
  return d ? strdup(d) : NULL;
}

void tn_test_rmdir(const char *dir) {
  DIR *d = opendir(dir);
  if (!d)
    return;
  struct dirent *e;
  while ((e = readdir(d))) {
    if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
      continue;
    char p[4096];
    snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
    struct stat st;
    if (lstat(p, &st) == 0 && S_ISDIR(st.st_mode))
      tn_test_rmdir(p);
    else
      unlink(p);
  }
  closedir(d);
  rmdir(dir);
}

int tn_test_write_file(const char *path, const void *data, size_t len) {
  FILE *f = fopen(path, "wb");
  if (!f)
    return -1;
  size_t w = fwrite(data, 1, len, f);
  return fclose(f) == 0 && w == len ? 0 : -1;
}

char *tn_test_read_file(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f)
    return NULL;
  buf b = {0};
  buf_add(&b, "", 0);
  char tmp[65536];
  size_t k;
  while ((k = fread(tmp, 1, sizeof tmp, f)) > 0)
    buf_add(&b, tmp, k);
  fclose(f);
  if (len)
    *len = b.n;
  return b.p;
}

void tn_test_rng_seed(tn_test_rng *r, uint64_t seed) {
  r->s = seed ? seed : 0x9E3779B97F4A7C15ull;
}

uint64_t tn_test_rng_u64(tn_test_rng *r) {
  uint64_t x = r->s;
  x ^= x << 13;
  x ^= x >> 7;
  x ^= x << 17;
  r->s = x;
  return x * 0x2545F4914F6CDD1Dull;
}

double tn_test_rng_uniform(tn_test_rng *r, double lo, double hi) {
  return lo + (hi - lo) * (double)(tn_test_rng_u64(r) >> 11) * 0x1.0p-53;
}
