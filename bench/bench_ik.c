/* IK benchmark (issue 4): 10,000 reachable pose targets (FK of random
 * in-limit configurations) on a 7-DOF arm with limits, position and
 * orientation to 1e-5, for every solver that takes orientation targets
 * (and position-only for those that do not); the analytic two-bone solver on
 * a 4-DOF arm; and one full humanoid frame (4 effectors with a reference-pose
 * bias). Runs on one core; times with CLOCK_MONOTONIC.
 *
 * usage: bench_ik [N] [analytic]   (analytic: only the two-bone solver) */
#include "core/clock.h"
#include "motion/ik.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rng = 12345;
static double uni(double lo, double hi) {
  rng ^= rng << 13;
  rng ^= rng >> 7;
  rng ^= rng << 17;
  return lo + (hi - lo) * (double)((rng * 0x2545F4914F6CDD1DULL) >> 11) * 0x1.0p-53;
}

static const tn_vec3 X = {1, 0, 0}, Y = {0, 1, 0}, Z = {0, 0, 1};

static int cmp_d(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

static void run_arm7(tn_ik_solver s, int use_rot, int n) {
  tn_ik_joint a[7] = {
      {-1, {0, 0, 0}, Z, -2.5, 2.5},   {0, {0, 0, 0}, Y, -1.8, 1.8},
      {1, {0, 0, 0}, X, -2.5, 2.5},    {2, {0.3, 0, 0}, Y, -2.6, -0.05},
      {3, {0.25, 0, 0}, X, -2.5, 2.5}, {4, {0, 0, 0}, Y, -1.4, 1.4},
      {5, {0, 0, 0}, Z, -1.4, 1.4}};
  tn_ik_chain c = {7, a};
  tn_ik_work *w;
  if (tn_ik_work_new(&c, &w) != 0)
    return;
  double *us = malloc(sizeof *us * (size_t)n);
  int ok = 0;
  double q[7] = {0, 0, 0, -1, 0, 0, 0};
  rng = 12345;
  for (int t = 0; t < n; t++) {
    double qt[7];
    for (int j = 0; j < 7; j++)
      qt[j] = uni(a[j].min, a[j].max);
    tn_quat R[7];
    tn_vec3 P[7];
    tn_ik_fk(&c, qt, R, P);
    tn_vec3 pt = {0.08, 0, 0};
    tn_ik_effector e = {6, pt, tn_v3_add(P[6], tn_q_rotate(R[6], pt)), R[6],
                        use_rot, 1};
    tn_ik_opts o;
    tn_ik_opts_init(&o, s);
    for (int j = 0; j < 7; j++) /* cold start: the middle of each range */
      q[j] = 0.5 * (a[j].min + a[j].max);
    tn_ik_result r;
    tn_ns t0 = tn_clock_now();
    tn_ik_solve(&c, w, &e, 1, &o, q, &r);
    us[t] = (double)(tn_clock_now() - t0) * 1e-3;
    ok += r.ok;
  }
  double sum = 0;
  for (int t = 0; t < n; t++)
    sum += us[t];
  qsort(us, (size_t)n, sizeof *us, cmp_d);
  printf("  %-8s %-9s %6.2f %%  mean %8.2f us  median %8.2f us  p99 %9.2f us\n",
         tn_ik_solver_name(s), use_rot ? "pose" : "position",
         100.0 * ok / n, sum / n, us[n / 2], us[(int)(n * 0.99)]);
  free(us);
  tn_ik_work_free(w);
}

static void run_analytic(int n) {
  tn_ik_joint a[5] = {{-1, {0, 0, 0}, Z, -TN_PI, TN_PI},
                      {0, {0, 0, 0}, Y, -1.5, 1.5},
                      {1, {0, 0, 0}, X, -TN_PI, TN_PI},
                      {2, {0.3, 0, 0}, Y, -2.8, 0},
                      {3, {0.25, 0, 0}, Z, 0, 0}};
  tn_ik_chain c = {5, a};
  tn_ik_work *w;
  if (tn_ik_work_new(&c, &w) != 0)
    return;
  tn_vec3 *targets = malloc(sizeof *targets * (size_t)n);
  for (int t = 0; t < n; t++) {
    double qt[5] = {uni(-3, 3), uni(-1.4, 1.4), uni(-3, 3), uni(-2.7, -0.1), 0};
    targets[t] = tn_ik_effector_pos(&c, qt, 4, tn_v3(0.05, 0, 0));
  }
  tn_ik_opts o;
  tn_ik_opts_init(&o, TN_IK_ANALYTIC);
  double q[5] = {0, 0, 0, -1, 0};
  int ok = 0;
  tn_ns t0 = tn_clock_now();
  for (int t = 0; t < n; t++) {
    tn_ik_effector e = {4, {0.05, 0, 0}, targets[t], {1, 0, 0, 0}, 0, 1};
    tn_ik_result r;
    tn_ik_solve(&c, w, &e, 1, &o, q, &r);
    ok += r.ok;
  }
  double us = (double)(tn_clock_now() - t0) * 1e-3 / n;
  printf("  analytic two-bone (4-DOF arm, position): %.2f %% in %.3f us per solve\n",
         100.0 * ok / n, us);
  free(targets);
  tn_ik_work_free(w);
}

/* A humanoid tree: hips (base), a 2-joint waist, two 3+1+2 legs and two
 * 3+1 arms; feet and hands as effectors; the reference pose is the
 * previous frame, as in retargeting. */
static void run_humanoid(int n) {
  tn_ik_joint j[24];
  int k = 0;
  j[k++] = (tn_ik_joint){-1, {0, 0.1, 0}, Y, -1, 1};  /* 0 waist yaw */
  j[k++] = (tn_ik_joint){0, {0, 0, 0}, X, -0.6, 0.6}; /* 1 waist pitch */
  for (int side = -1; side <= 1; side += 2) {          /* arms: 2..9 */
    int base = k;
    j[k++] = (tn_ik_joint){1, {0.18 * side, 0.35, 0}, Z, -2.5, 2.5};
    j[k++] = (tn_ik_joint){base, {0, 0, 0}, X, -1.8, 1.8};
    j[k++] = (tn_ik_joint){base + 1, {0, 0, 0}, Y, -1.5, 1.5};
    j[k++] = (tn_ik_joint){base + 2, {0.25 * side, 0, 0}, Y, -2.5, 0};
  }
  for (int side = -1; side <= 1; side += 2) { /* legs: 10..21 */
    int base = k;
    j[k++] = (tn_ik_joint){-1, {0.09 * side, -0.05, 0}, X, -1.6, 1.2};
    j[k++] = (tn_ik_joint){base, {0, 0, 0}, Z, -0.8, 0.8};
    j[k++] = (tn_ik_joint){base + 1, {0, 0, 0}, Y, -0.8, 0.8};
    j[k++] = (tn_ik_joint){base + 2, {0, -0.42, 0}, X, 0, 2.4};
    j[k++] = (tn_ik_joint){base + 3, {0, -0.42, 0}, X, -0.9, 0.9};
    j[k++] = (tn_ik_joint){base + 4, {0, 0, 0}, Z, -0.5, 0.5};
  }
  tn_ik_chain c = {k, j};
  tn_ik_work *w;
  if (tn_ik_work_new(&c, &w) != 0)
    return;
  int eff_joint[4] = {5, 9, 15, 21};
  tn_vec3 eff_pt[4] = {{-0.2, 0, 0}, {0.2, 0, 0}, {0, -0.06, 0.12}, {0, -0.06, 0.12}};
  double q[24] = {0}, ref[24] = {0}, qt[24];
  int ok = 0;
  double total_us = 0;
  for (int f = 0; f < n; f++) {
    /* A smooth random walk of poses: targets are FK of it (reachable). */
    double ph = f * 0.02;
    for (int i = 0; i < k; i++) {
      double mid = 0.5 * (j[i].min + j[i].max), amp = 0.3 * (j[i].max - j[i].min);
      qt[i] = mid + amp * sin(ph * (1 + 0.13 * i) + i);
    }
    tn_quat R[24];
    tn_vec3 P[24];
    tn_ik_fk(&c, qt, R, P);
    tn_ik_effector e[4];
    for (int i = 0; i < 4; i++) {
      int jj = eff_joint[i];
      e[i] = (tn_ik_effector){jj, eff_pt[i],
                              tn_v3_add(P[jj], tn_q_rotate(R[jj], eff_pt[i])),
                              R[jj], i >= 2, 1};
    }
    tn_ik_opts o;
    tn_ik_opts_init(&o, TN_IK_DLS);
    o.ref = ref;
    o.ref_gain = 0.1;
    tn_ik_result r;
    tn_ns t0 = tn_clock_now();
    tn_ik_solve(&c, w, e, 4, &o, q, &r);
    total_us += (double)(tn_clock_now() - t0) * 1e-3;
    ok += r.ok;
    memcpy(ref, q, sizeof q);
  }
  printf("  humanoid frame (22 joints, 4 effectors, feet with orientation, "
         "reference bias, warm start): %.2f %% at %.2f us per frame\n",
         100.0 * ok / n, total_us / n);
  tn_ik_work_free(w);
}

int main(int argc, char **argv) {
  int n = argc > 1 ? atoi(argv[1]) : 10000;
  if (n < 100)
    n = 100;
  printf("IK: %d random reachable targets, 7-DOF arm with limits, tol 1e-5 m / 1e-5 rad\n", n);
  if (argc > 2 && strcmp(argv[2], "analytic") == 0) {
    run_analytic(n * 10);
    return 0;
  }
  run_arm7(TN_IK_DLS, 1, n);
  run_arm7(TN_IK_PINV, 1, n);
  run_arm7(TN_IK_CCD, 1, n / 10);
  run_arm7(TN_IK_JT, 1, n / 10);
  run_arm7(TN_IK_GD, 1, n / 10);
  run_arm7(TN_IK_DLS, 0, n);
  run_arm7(TN_IK_CCD, 0, n);
  run_arm7(TN_IK_FABRIK, 0, n);
  run_arm7(TN_IK_JT, 0, n / 10);
  run_arm7(TN_IK_GD, 0, n / 10);
  run_analytic(n * 10);
  run_humanoid(2000);
  return 0;
}
