/* Retargeting throughput: source frames per second through tn_retarget_run
 * (rest-pose normalisation, DOF projection, resampling, the limiter; no IK),
 * best of N runs on one thread. Target from issue 3: >= 100,000 frames/s on
 * creativeinquiry/94_01.bvh onto config/rigs/humanoid.yaml. Also the same at
 * the source's own rate (so the limiter sees every frame) and the limiter
 * alone. The clip and rig are loaded once, outside the timing. Not a test:
 * it asserts nothing and is not run by ctest.
 *
 * usage: bench_retarget [-n RUNS] [FILE.bvh [RIG.yaml]] */
#include "core/clock.h"
#include "core/diag.h"
#include "core/err.h"
#include "motion/bvh.h"
#include "motion/retarget.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef TN_MOCAP_DIR_DEFAULT
#define TN_MOCAP_DIR_DEFAULT "../shared/data/mocap"
#endif

/* The checkout this file is in: rigs and skeleton maps live beside bench/. */
static void source_path(char *buf, size_t n, const char *rel) {
  const char *f = __FILE__;
  const char *slash = strrchr(f, '/');
  int len = slash ? (int)(slash - f) : 1;
  snprintf(buf, n, "%.*s/../%s", len, slash ? f : ".", rel);
}

static double run_once(const tn_clip *c, const tn_retarget_source_map *m,
                       const tn_retarget_rig *rig, const tn_retarget_opts *o,
                       int *out_frames) {
  tn_traj *t = NULL;
  tn_ns t0 = tn_clock_now();
  int err = tn_retarget_run(c, m, rig, o, &t, NULL);
  tn_ns t1 = tn_clock_now();
  if (err) {
    fprintf(stderr, "bench_retarget: %s\n", tn_strerror(err));
    exit(1);
  }
  *out_frames = t->n_frames;
  tn_traj_free(t);
  return tn_ns_to_s(t1 - t0);
}

int main(int argc, char **argv) {
  int runs = 20;
  const char *file = NULL, *rig_path = NULL;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "-n") && i + 1 < argc)
      runs = atoi(argv[++i]);
    else if (!file)
      file = argv[i];
    else
      rig_path = argv[i];
  }
  if (runs < 1)
    runs = 1;
  char fbuf[4096], rbuf[4096], sbuf[4096];
  if (!file) {
    const char *d = getenv("TN_MOCAP_DIR");
    snprintf(fbuf, sizeof fbuf, "%s/creativeinquiry/94_01.bvh",
             d && *d ? d : TN_MOCAP_DIR_DEFAULT);
    file = fbuf;
  }
  if (!rig_path) {
    source_path(rbuf, sizeof rbuf, "config/rigs/humanoid.yaml");
    rig_path = rbuf;
  }
  source_path(sbuf, sizeof sbuf, "config/skeletons");

  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = NULL;
  tn_rig *rig = NULL;
  tn_skelmap_set *set = NULL;
  if (tn_bvh_read_file(file, NULL, &c, NULL, &d) != 0 ||
      tn_rig_load_file(rig_path, &d, &rig) != 0 ||
      tn_skelmap_set_load_dir(sbuf, &d, &set) < 0) {
    tn_diag_print(&d, stderr, "bench_retarget: ");
    return 1;
  }
  tn_diag_free(&d);
  tn_retarget_source_map m;
  if (tn_skelmap_detect_source_map(set, c->skel, &m, NULL) < 0) {
    fprintf(stderr, "bench_retarget: no skeleton map fits %s\n", file);
    return 1;
  }
  const tn_retarget_rig *rt = tn_rig_retarget(rig);
  int n_rev = 0;
  for (int k = 0; k < rt->n_joints; k++)
    n_rev += rt->joints[k].type == TN_RT_REVOLUTE;
  printf("input   %s: %d frames at %.1f Hz, %d joints, map %s\n", file,
         c->n_frames, 1.0 / c->frame_time_s, c->skel->n_joints,
         m.name ? m.name : "?");
  printf("rig     %s: %d joints (%d revolute), %d maps, %g Hz\n", rig_path,
         rt->n_joints, n_rev, rt->n_maps, rt->rate_hz);

  struct {
    const char *what;
    double rate; /* 0 = the rig's */
    int limits;
  } cases[] = {
      {"rig rate, limits on ", 0, 1},
      {"source rate, limits on", 1.0 / c->frame_time_s, 1},
      {"rig rate, limits off", 0, 0},
  };
  for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
    tn_retarget_opts o;
    tn_retarget_opts_init(&o);
    o.rate_hz = cases[k].rate;
    o.limits = cases[k].limits;
    double best = 1e300;
    int out_frames = 0;
    for (int r = 0; r < runs; r++) {
      double s = run_once(c, &m, rt, &o, &out_frames);
      if (s < best)
        best = s;
    }
    printf("%-24s %8.3f ms  %10.0f source frames/s  (%d output frames)\n",
           cases[k].what, best * 1e3, c->n_frames / best, out_frames);
  }

  /* The limiter alone on a noisy signal at the source rate. */
  int n = c->n_frames;
  double *x = malloc((size_t)n * sizeof *x);
  double best = 1e300;
  tn_retarget_joint j = rt->joints[0];
  for (int k = 0; k < rt->n_joints; k++)
    if (rt->joints[k].type == TN_RT_REVOLUTE) {
      j = rt->joints[k];
      break;
    }
  for (int r = 0; r < runs; r++) {
    unsigned s = 1;
    for (int i = 0; i < n; i++) {
      s = s * 1103515245u + 12345u;
      x[i] = ((s >> 8) % 2000 - 1000) * 1e-3;
    }
    tn_ns t0 = tn_clock_now();
    tn_retarget_limit(x, n, 1, c->frame_time_s, &j, NULL);
    tn_ns t1 = tn_clock_now();
    double sec = tn_ns_to_s(t1 - t0);
    if (sec < best)
      best = sec;
  }
  printf("%-24s %8.3f ms  %10.0f samples/s (one joint)\n", "limiter alone",
         best * 1e3, n / best);
  free(x);
  tn_skelmap_set_free(set);
  tn_rig_free(rig);
  tn_clip_free(c);
  return 0;
}
