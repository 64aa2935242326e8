/* BVH parse throughput (MB/s of file text) and forward-kinematics throughput
 * (joint transforms per second, End Sites included) on real mocap, best of N
 * runs on one thread. Targets from issue 2: parse >= 300 MB/s, FK >= 30 M
 * joint-transforms/s. The files are read in place from the shared mocap folder
 * ($TN_MOCAP_DIR, else the configured default) or given on the command line.
 * Not a test: it asserts nothing and is not run by ctest.
 *
 * usage: bench_bvh [-n RUNS] [FILE.bvh ...] */
#include "core/alloc.h"
#include "core/clock.h"
#include "core/diag.h"
#include "motion/bvh.h"
#include "motion/fk.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TN_MOCAP_DIR_DEFAULT
#define TN_MOCAP_DIR_DEFAULT "../shared/data/mocap"
#endif

static const char *const default_files[] = {"creativeinquiry/94_01.bvh",
                                            "assimp/01_01.bvh"};

static char *slurp(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f)
    return NULL;
  char *buf = NULL;
  size_t n = 0, cap = 0;
  for (;;) {
    if (cap - n < 65536) {
      cap = cap ? 2 * cap : 1 << 20;
      char *nb = realloc(buf, cap);
      if (!nb) {
        free(buf);
        fclose(f);
        return NULL;
      }
      buf = nb;
    }
    size_t r = fread(buf + n, 1, cap - n, f);
    n += r;
    if (r == 0)
      break;
  }
  fclose(f);
  *len = n;
  return buf;
}

/* Keeps the compiler from discarding the FK results. */
static volatile double sink;

static int bench_file(const char *path, int runs) {
  size_t len = 0;
  char *buf = slurp(path, &len);
  if (!buf) {
    fprintf(stderr, "bench_bvh: cannot read %s\n", path);
    return -1;
  }
  double best_parse = 1e300;
  tn_clip *c = NULL;
  for (int r = 0; r < runs; r++) {
    tn_clip *tmp = NULL;
    tn_diag d;
    tn_diag_init(&d);
    tn_ns t0 = tn_clock_now();
    int rc = tn_bvh_read_mem(buf, len, path, NULL, &tmp, NULL, &d);
    tn_ns t1 = tn_clock_now();
    if (rc < 0) {
      tn_diag_print(&d, stderr, "bench_bvh: ");
      tn_diag_free(&d);
      free(buf);
      return -1;
    }
    tn_diag_free(&d);
    double s = (double)(t1 - t0) / 1e9;
    if (s < best_parse)
      best_parse = s;
    if (c)
      tn_clip_free(tmp);
    else
      c = tmp;
  }
  free(buf);

  size_t nj = (size_t)c->skel->n_joints;
  size_t n = (size_t)c->n_frames * nj;
  tn_vec3 *wp = tn_calloc(n, sizeof *wp);
  tn_quat *wr = tn_calloc(n, sizeof *wr);
  if (!wp || !wr) {
    fprintf(stderr, "bench_bvh: out of memory\n");
    tn_free(wp);
    tn_free(wr);
    tn_clip_free(c);
    return -1;
  }
  double best_fk = 1e300, best_fk_pos = 1e300;
  for (int r = 0; r < runs; r++) {
    tn_ns t0 = tn_clock_now();
    tn_fk_frames(c, 0, c->n_frames, wr, wp);
    tn_ns t1 = tn_clock_now();
    tn_fk_frames(c, 0, c->n_frames, NULL, wp);
    tn_ns t2 = tn_clock_now();
    sink += wp[n - 1].x + wr[n - 1].w;
    double s1 = (double)(t1 - t0) / 1e9, s2 = (double)(t2 - t1) / 1e9;
    if (s1 < best_fk)
      best_fk = s1;
    if (s2 < best_fk_pos)
      best_fk_pos = s2;
  }
  const char *name = strrchr(path, '/');
  name = name ? name + 1 : path;
  printf("%-16s %8.2f %7d %6zu %10.1f %10.1f %12.1f\n", name, (double)len / 1e6,
         c->n_frames, nj, (double)len / 1e6 / best_parse,
         (double)n / best_fk / 1e6, (double)n / best_fk_pos / 1e6);
  tn_free(wp);
  tn_free(wr);
  tn_clip_free(c);
  return 0;
}

int main(int argc, char **argv) {
  int runs = 20;
  int first = 1;
  if (argc > 2 && !strcmp(argv[1], "-n")) {
    runs = atoi(argv[2]);
    if (runs < 1)
      runs = 1;
    first = 3;
  }
  const char *dir = getenv("TN_MOCAP_DIR");
  if (!dir || !*dir)
    dir = TN_MOCAP_DIR_DEFAULT;
  printf("best of %d runs, one thread; FK counts every joint and End Site\n",
         runs);
  printf("%-16s %8s %7s %6s %10s %10s %12s\n", "file", "MB", "frames", "joints",
         "parse MB/s", "FK M/s", "FK pos M/s");
  int bad = 0;
  if (first < argc) {
    for (int i = first; i < argc; i++)
      bad |= bench_file(argv[i], runs) != 0;
  } else {
    for (size_t i = 0; i < sizeof default_files / sizeof default_files[0]; i++) {
      char path[4096];
      snprintf(path, sizeof path, "%s/%s", dir, default_files[i]);
      bad |= bench_file(path, runs) != 0;
    }
  }
  printf("targets: parse >= 300 MB/s, FK >= 30 M joint-transforms/s\n");
  return bad ? 1 : 0;
}
