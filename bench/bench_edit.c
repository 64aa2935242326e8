/* Filter and multiresolution-band timings on real mocap, best of N runs on
 * one thread. Targets from issue 8, on creativeinquiry/94_01.bvh: zero-phase
 * Butterworth of every joint <= 20 ms, multiresolution bands <= 50 ms. Also
 * times the Gaussian and Savitzky-Golay filters and a DTW self-alignment
 * for reference. The time includes building the output clip (a copy) and
 * the rotation charts, i.e. what `tendon edit --filter` costs after
 * loading. Not a test: it asserts nothing and is not run by ctest.
 *
 * usage: bench_edit [-n RUNS] [FILE.bvh] */
#include "core/clock.h"
#include "core/diag.h"
#include "core/err.h"
#include "motion/blend.h"
#include "motion/bvh.h"
#include "motion/filter.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef TN_MOCAP_DIR_DEFAULT
#define TN_MOCAP_DIR_DEFAULT "../shared/data/mocap"
#endif

typedef int (*job_fn)(const tn_clip *c, tn_clip **out);

static int job_butter(const tn_clip *c, tn_clip **out) {
  tn_filter_spec s = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 6, .order = 4};
  return tn_filter_clip(c, &s, NULL, 1, out);
}

static int job_butter8(const tn_clip *c, tn_clip **out) {
  tn_filter_spec s = {.kind = TN_FILTER_BUTTER, .cutoff_hz = 6, .order = 8};
  return tn_filter_clip(c, &s, NULL, 1, out);
}

static int job_bands(const tn_clip *c, tn_clip **out) {
  double g[6] = {0.5, 1, 1.2, 1.5, 1.5, 1};
  return tn_filter_bands_clip(c, g, 6, NULL, 1, out);
}

static int job_gauss(const tn_clip *c, tn_clip **out) {
  tn_filter_spec s = {.kind = TN_FILTER_GAUSS, .sigma_s = 0.02};
  return tn_filter_clip(c, &s, NULL, 1, out);
}

static int job_savgol(const tn_clip *c, tn_clip **out) {
  tn_filter_spec s = {.kind = TN_FILTER_SAVGOL, .window = 15, .poly_order = 3};
  return tn_filter_clip(c, &s, NULL, 1, out);
}

static int job_dtw(const tn_clip *c, tn_clip **out) {
  tn_blend_opts o;
  tn_blend_opts_init(&o);
  o.align = 1;
  return tn_blend_clips(c, c, 0.5, NULL, &o, out);
}

static double thread_cpu_ms(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
}

/* Best wall-clock time, and best CPU time of this thread (which does not
 * count the time the thread waited for a core on a loaded machine). */
static double best_ms(const tn_clip *c, job_fn fn, int runs, double *cpu_ms) {
  double best = 1e300, best_cpu = 1e300;
  for (int r = 0; r < runs; r++) {
    tn_clip *o = NULL;
    double c0 = thread_cpu_ms();
    tn_ns t0 = tn_clock_now();
    int rc = fn(c, &o);
    tn_ns t1 = tn_clock_now();
    double c1 = thread_cpu_ms();
    if (rc < 0) {
      fprintf(stderr, "bench_edit: %s\n", tn_strerror(rc));
      return -1;
    }
    tn_clip_free(o);
    double ms = (double)(t1 - t0) / 1e6;
    if (ms < best)
      best = ms;
    if (c1 - c0 < best_cpu)
      best_cpu = c1 - c0;
  }
  *cpu_ms = best_cpu;
  return best;
}

int main(int argc, char **argv) {
  int runs = 20;
  const char *file = NULL;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "-n") && i + 1 < argc)
      runs = atoi(argv[++i]);
    else
      file = argv[i];
  }
  if (runs < 1)
    runs = 1;
  char path[4096];
  if (!file) {
    const char *dir = getenv("TN_MOCAP_DIR");
    snprintf(path, sizeof path, "%s/creativeinquiry/94_01.bvh",
             dir && *dir ? dir : TN_MOCAP_DIR_DEFAULT);
    file = path;
  }
  tn_clip *c = NULL;
  tn_diag d;
  tn_diag_init(&d);
  if (tn_bvh_read_file(file, NULL, &c, NULL, &d) < 0) {
    tn_diag_print(&d, stderr, "bench_edit: ");
    tn_diag_free(&d);
    return 1;
  }
  tn_diag_free(&d);
  int rot = 0;
  for (int j = 0; j < c->skel->n_joints; j++)
    rot += c->skel->joints[j].has_rot;
  printf("%s: %d frames, %d joints with rotations, %.0f fps, best of %d\n",
         file, c->n_frames, rot, 1 / c->frame_time_s, runs);
  struct {
    const char *name, *target;
    job_fn fn;
    int runs;
  } jobs[] = {
      {"butterworth 6 Hz order 4, zero phase", "<= 20 ms", job_butter, runs},
      {"butterworth 6 Hz order 8, zero phase", "", job_butter8, runs},
      {"multiresolution bands (6 gains)", "<= 50 ms", job_bands, runs},
      {"gaussian sigma 20 ms", "", job_gauss, runs},
      {"savitzky-golay 15 frames order 3", "", job_savgol, runs},
      {"blend with itself, DTW aligned", "", job_dtw, runs < 3 ? runs : 3},
  };
  int rc = 0;
  for (size_t i = 0; i < sizeof jobs / sizeof jobs[0]; i++) {
    double cpu = 0, ms = best_ms(c, jobs[i].fn, jobs[i].runs, &cpu);
    if (ms < 0)
      rc = 1;
    printf("  %-40s %9.2f ms wall %9.2f ms cpu  %s\n", jobs[i].name, ms, cpu,
           jobs[i].target);
  }
  tn_clip_free(c);
  return rc;
}
