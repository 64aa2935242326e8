/* Helpers shared by the subcommands: messages, number parsing, the output
 * streams (temporary file and rename, every write checked) and JSON strings.
 * It does not know any command's options. */
#define _GNU_SOURCE /* fopencookie, mkostemp */
#include "cli/cli.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int tn_cli_usage_error(const char *cmd, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("tendon: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  if (cmd)
    fprintf(stderr, "try 'tendon %s --help'\n", cmd);
  return TN_EXIT_USAGE;
}

int tn_cli_fail(const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("tendon: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  return TN_EXIT_FAIL;
}

int tn_cli_parse_double(const char *s, double *out) {
  if (!s || !*s)
    return -1;
  char *end;
  errno = 0;
  double v = strtod(s, &end);
  if (end == s || *end != '\0' || errno == ERANGE || !isfinite(v))
    return -1;
  *out = v;
  return 0;
}

int tn_cli_parse_int(const char *s, long lo, long hi, long *out) {
  if (!s || !*s)
    return -1;
  char *end;
  errno = 0;
  long v = strtol(s, &end, 10);
  if (end == s || *end != '\0' || errno == ERANGE || v < lo || v > hi)
    return -1;
  *out = v;
  return 0;
}

int tn_cli_parse_range(const char *s, double lo_default, double hi_default,
                       double *a, double *b) {
  const char *colon = s ? strchr(s, ':') : NULL;
  if (!colon)
    return -1;
  char left[64];
  size_t n = (size_t)(colon - s);
  if (n >= sizeof left)
    return -1;
  memcpy(left, s, n);
  left[n] = '\0';
  *a = lo_default;
  *b = hi_default;
  if (n > 0 && tn_cli_parse_double(left, a) != 0)
    return -1;
  if (colon[1] && tn_cli_parse_double(colon + 1, b) != 0)
    return -1;
  return 0;
}

int tn_cli_opt(int argc, char **argv, int *i, const char *name,
               const char **val) {
  const char *a = argv[*i];
  size_t n = strlen(name);
  if (strncmp(a, name, n) != 0)
    return 0;
  if (a[n] == '=') {
    *val = a + n + 1;
    return 1;
  }
  if (a[n] != '\0')
    return 0;
  if (*i + 1 >= argc) {
    tn_cli_usage_error(argv[0], "option %s needs a value", name);
    return -1;
  }
  *val = argv[++*i];
  return 1;
}

int tn_cli_positional(const char *cmd, const char *a, const char *what,
                      const char **slot) {
  if (a[0] == '-' && a[1] != '\0')
    return tn_cli_usage_error(cmd, "unknown option '%s'", a);
  if (*slot)
    return tn_cli_usage_error(cmd, "only one %s, got '%s' and '%s'", what,
                              *slot, a);
  *slot = a;
  return 0;
}

/* ---- outputs ------------------------------------------------------------ */

/* A tn_cli_out on standard output has printed its write error, so main()'s
 * last check does not print it a second time. */
static int stdout_reported;

/* The stream's only sink: every buffer stdio hands over is written here, so
 * the errno of the first failed write is kept (stdio itself forgets it: after
 * a failed write glibc drops the buffer, and a later fflush succeeds). */
static ssize_t out_write(void *cookie, const char *buf, size_t n) {
  tn_cli_out *o = cookie;
  if (o->fd < 0) /* aborting: drop what is still buffered */
    return (ssize_t)n;
  size_t done = 0;
  while (done < n) {
    ssize_t k = write(o->fd, buf + done, n - done);
    if (k < 0 && errno == EINTR)
      continue;
    if (k <= 0) {
      if (!o->err)
        o->err = k < 0 ? errno : EIO;
      /* Short of n tells stdio the stream failed; never negative. */
      return (ssize_t)done;
    }
    done += (size_t)k;
  }
  return (ssize_t)n;
}

/* The descriptor is closed by commit/abort, after fsync and with its error
 * checked, not by fclose. */
static int out_close_cookie(void *cookie) {
  (void)cookie;
  return 0;
}

/* The process umask without changing it for a moment (which another thread
 * could observe): /proc/self/status says it since Linux 4.7; else the
 * classic set-and-restore. */
static mode_t current_umask(void) {
  FILE *f = fopen("/proc/self/status", "r");
  if (f) {
    char line[256];
    unsigned m;
    while (fgets(line, sizeof line, f))
      if (sscanf(line, "Umask: %o", &m) == 1) {
        fclose(f);
        return (mode_t)m;
      }
    fclose(f);
  }
  mode_t m = umask(022);
  umask(m);
  return m;
}

static void out_free(tn_cli_out *o) {
  free(o->tmp);
  free(o->dest);
  o->tmp = o->dest = NULL;
}

static int out_open_failed(tn_cli_out *o, const char *path, int e) {
  if (o->fd >= 0 && !o->is_stdout)
    close(o->fd);
  o->fd = -1;
  if (o->tmp)
    unlink(o->tmp);
  out_free(o);
  o->f = NULL;
  return tn_cli_fail("open %s: %s", path, strerror(e));
}

/* ".NAME.tendon-XXXXXX" next to dest; NAME is cut so the whole stays under
 * NAME_MAX. */
static char *tmp_name(const char *dest) {
  const char *slash = strrchr(dest, '/');
  const char *base = slash ? slash + 1 : dest;
  int dir_len = slash ? (int)(slash - dest) + 1 : 0;
  int base_len = (int)strlen(base);
  if (base_len > 200)
    base_len = 200;
  size_t n = (size_t)dir_len + (size_t)base_len + 32;
  char *t = malloc(n);
  if (t)
    snprintf(t, n, "%.*s.%.*s.tendon-XXXXXX", dir_len, dest, base_len, base);
  return t;
}

int tn_cli_out_open(tn_cli_out *o, const char *path) {
  memset(o, 0, sizeof *o);
  o->fd = -1;
  if (!path || !strcmp(path, "-")) {
    o->name = "stdout";
    o->is_stdout = 1;
    o->fd = STDOUT_FILENO;
    fflush(stdout); /* whatever went to stdout before comes first */
  } else {
    o->name = path;
    struct stat lst, st;
    int exists = 0, direct = 0;
    if (lstat(path, &lst) == 0) {
      if (S_ISLNK(lst.st_mode)) {
        o->dest = realpath(path, NULL);
        if (!o->dest) {
          if (errno != ENOENT)
            return out_open_failed(o, path, errno);
          direct = 1; /* a link to a file not made yet: create it */
        } else if (stat(o->dest, &st) != 0) {
          return out_open_failed(o, path, errno);
        } else {
          exists = 1;
        }
      } else {
        st = lst;
        exists = 1;
      }
    } else if (errno != ENOENT) {
      return out_open_failed(o, path, errno);
    }
    if (exists && S_ISDIR(st.st_mode))
      return out_open_failed(o, path, EISDIR);
    if (exists && !S_ISREG(st.st_mode))
      direct = 1;
    /* A file fopen could not write is not replaced behind its back either. */
    if (exists && S_ISREG(st.st_mode) &&
        access(o->dest ? o->dest : path, W_OK) != 0)
      return out_open_failed(o, path, errno);
    if (!direct) {
      if (!o->dest && !(o->dest = strdup(path)))
        return out_open_failed(o, path, ENOMEM);
      if (!(o->tmp = tmp_name(o->dest)))
        return out_open_failed(o, path, ENOMEM);
      o->fd = mkostemp(o->tmp, O_CLOEXEC);
      if (o->fd < 0) {
        int e = errno;
        free(o->tmp);
        o->tmp = NULL;
        /* A writable file in a folder we may not add to: write it in place,
         * as fopen would. */
        if (!(exists && (e == EACCES || e == EPERM || e == EROFS)))
          return out_open_failed(o, path, e);
        direct = 1;
      } else {
        mode_t mode =
            exists ? st.st_mode & 07777 : (mode_t)(0666 & ~current_umask());
        if (fchmod(o->fd, mode) != 0)
          return out_open_failed(o, path, errno);
        if (exists && (st.st_uid != geteuid() || st.st_gid != getegid()) &&
            fchown(o->fd, st.st_uid, st.st_gid) != 0) {
          /* Only root may give a file away; the new file is then ours, as
           * it would be after rm and a fresh write. */
        }
      }
    }
    if (direct) {
      out_free(o);
      o->fd =
          open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC | O_NOCTTY, 0666);
      if (o->fd < 0)
        return out_open_failed(o, path, errno);
    }
  }
  cookie_io_functions_t io = {.write = out_write, .close = out_close_cookie};
  o->f = fopencookie(o, "w", io);
  if (!o->f)
    return out_open_failed(o, o->name, ENOMEM);
  setvbuf(o->f, NULL, _IOFBF, 1 << 16);
  return 0;
}

static void out_report(tn_cli_out *o) {
  if (o->reported)
    return;
  o->reported = 1;
  if (o->is_stdout)
    stdout_reported = 1;
  fprintf(stderr, "tendon: %s: write error: %s\n", o->name,
          strerror(o->err ? o->err : EIO));
}

int tn_cli_out_fail(tn_cli_out *o) {
  out_report(o);
  return TN_EXIT_FAIL;
}

int tn_cli_out_check(tn_cli_out *o) {
  if (!o->err && (!o->f || !ferror(o->f)))
    return 0;
  if (!o->err)
    o->err = EIO;
  out_report(o);
  return -1;
}

int tn_cli_out_flush(tn_cli_out *o) {
  if (o->f)
    fflush(o->f);
  return tn_cli_out_check(o);
}

int tn_cli_out_commit(tn_cli_out *o) {
  if (!o->f)
    return o->err ? tn_cli_out_fail(o) : TN_EXIT_OK;
  int bad = fflush(o->f) != 0 || ferror(o->f) || o->err;
  if (!o->err && bad)
    o->err = EIO;
  struct stat st;
  /* Some file systems (NFS, or a full disk with delayed allocation) report
   * a write that cannot land only at fsync or close. */
  if (!bad && (o->tmp || (fstat(o->fd, &st) == 0 && S_ISREG(st.st_mode))) &&
      fsync(o->fd) != 0 && errno != EINVAL) {
    o->err = errno;
    bad = 1;
  }
  fclose(o->f);
  o->f = NULL;
  if (!o->is_stdout && close(o->fd) != 0 && !bad && errno != EINTR) {
    o->err = errno;
    bad = 1;
  }
  o->fd = -1;
  if (bad) {
    out_report(o);
    if (o->tmp)
      unlink(o->tmp);
    out_free(o);
    return TN_EXIT_FAIL;
  }
  if (o->tmp && rename(o->tmp, o->dest) != 0) {
    int e = errno;
    unlink(o->tmp);
    out_free(o);
    o->reported = 1;
    return tn_cli_fail("%s: cannot replace it: %s", o->name, strerror(e));
  }
  out_free(o);
  return TN_EXIT_OK;
}

void tn_cli_out_abort(tn_cli_out *o) {
  if (!o->f)
    return;
  int fd = o->fd;
  o->fd = -1; /* out_write drops the rest of the buffer */
  fclose(o->f);
  o->f = NULL;
  if (!o->is_stdout && fd >= 0)
    close(fd);
  if (o->tmp)
    unlink(o->tmp);
  out_free(o);
}

int tn_cli_finish(int rc) {
  errno = 0;
  int bad = fflush(stdout) != 0;
  int e = errno;
  bad |= ferror(stdout) != 0;
  if (!bad)
    return stdout_reported && rc == TN_EXIT_OK ? TN_EXIT_FAIL : rc;
  if (!stdout_reported)
    fprintf(stderr, "tendon: stdout: write error: %s\n", strerror(e ? e : EIO));
  stdout_reported = 1;
  return rc ? rc : TN_EXIT_FAIL;
}

void tn_cli_print_diag(const tn_diag *d) { tn_diag_print(d, stderr, "tendon: "); }

void tn_cli_json_str(FILE *f, const char *s) {
  fputc('"', f);
  for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
    switch (*p) {
    case '"':
      fputs("\\\"", f);
      break;
    case '\\':
      fputs("\\\\", f);
      break;
    case '\n':
      fputs("\\n", f);
      break;
    case '\r':
      fputs("\\r", f);
      break;
    case '\t':
      fputs("\\t", f);
      break;
    default:
      if (*p < 0x20)
        fprintf(f, "\\u%04x", *p);
      else
        fputc(*p, f);
    }
  }
  fputc('"', f);
}
