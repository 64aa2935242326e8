/* IK solvers: the planar two-link arm against its closed form, 6- and 7-DOF
 * chains against targets made by FK of random in-limit poses, limits,
 * unreachable targets, the straight-arm singularity, and the reference bias. */
#include "testutil.h"

#include "core/err.h"
#include "motion/ik.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static const tn_vec3 X = {1, 0, 0}, Y = {0, 1, 0}, Z = {0, 0, 1};

/* Planar arm in the XY plane: two hinges about Z, links l1 and l2; the
 * elbow limited to (0, pi) so the answer is unique. */
#define L1 0.30
#define L2 0.25
static tn_ik_joint planar[2];
static tn_ik_chain planar_chain = {2, planar};

static void make_planar(void) {
  planar[0] = (tn_ik_joint){-1, {0, 0, 0}, Z, -TN_PI, TN_PI};
  planar[1] = (tn_ik_joint){0, {L1, 0, 0}, Z, 0.02, TN_PI - 0.02};
}

/* Closed form, written independently of the library. */
static void planar_closed_form(double x, double y, double *t1, double *t2) {
  double c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2);
  *t2 = acos(c2);
  *t1 = atan2(y, x) - atan2(L2 * sin(*t2), L1 + L2 * cos(*t2));
  *t1 = atan2(sin(*t1), cos(*t1));
}

static void test_planar_all_solvers(void **state) {
  (void)state;
  make_planar();
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(&planar_chain, &w), 0);
  for (int s = 0; s < TN_IK_SOLVER_COUNT; s++) {
    tn_test_rng rng;
    tn_test_rng_seed(&rng, 42);
    int ok = 0, trials = 50;
    for (int t = 0; t < trials; t++) {
      double a1 = tn_test_rng_uniform(&rng, -3.0, 3.0);
      double a2 = tn_test_rng_uniform(&rng, 0.3, 2.8);
      double x = L1 * cos(a1) + L2 * cos(a1 + a2);
      double y = L1 * sin(a1) + L2 * sin(a1 + a2);
      tn_ik_effector e = {1, {L2, 0, 0}, {x, y, 0}, {1, 0, 0, 0}, 0, 1};
      tn_ik_opts o;
      tn_ik_opts_init(&o, (tn_ik_solver)s);
      if (s == TN_IK_JT || s == TN_IK_GD)
        o.max_iter = 5000;
      double q[2] = {0.1, 1.0};
      tn_ik_result r;
      assert_int_equal(tn_ik_solve(&planar_chain, w, &e, 1, &o, q, &r), 0);
      assert_true(q[1] >= planar[1].min && q[1] <= planar[1].max);
      if (!r.ok)
        continue;
      ok++;
      double c1, c2;
      planar_closed_form(x, y, &c1, &c2);
      /* Position tolerance 1e-5 m maps to ~1e-4 rad on these links. */
      assert_true(fabs(tn_wrap_pi(q[0] - c1)) < 2e-4);
      assert_true(fabs(q[1] - c2) < 2e-4);
      assert_true(r.err_pos_m <= 1e-5);
    }
    fprintf(stderr, "planar %-8s %d/%d\n", tn_ik_solver_name((tn_ik_solver)s),
            ok, trials);
    assert_true(ok >= (s == TN_IK_GD || s == TN_IK_JT ? 40 : 48));
  }
  tn_ik_work_free(w);
}

/* A 7-DOF arm: 3-axis shoulder, elbow, 3-axis wrist, with limits. */
static tn_ik_joint arm7[7];
static tn_ik_chain arm7_chain = {7, arm7};
static void make_arm7(void) {
  arm7[0] = (tn_ik_joint){-1, {0, 0, 0}, Z, -2.5, 2.5};
  arm7[1] = (tn_ik_joint){0, {0, 0, 0}, Y, -1.8, 1.8};
  arm7[2] = (tn_ik_joint){1, {0, 0, 0}, X, -2.5, 2.5};
  arm7[3] = (tn_ik_joint){2, {0.3, 0, 0}, Y, -2.6, -0.05};
  arm7[4] = (tn_ik_joint){3, {0.25, 0, 0}, X, -2.5, 2.5};
  arm7[5] = (tn_ik_joint){4, {0, 0, 0}, Y, -1.4, 1.4};
  arm7[6] = (tn_ik_joint){5, {0, 0, 0}, Z, -1.4, 1.4};
}

static void random_pose(tn_test_rng *rng, const tn_ik_chain *c, double *q) {
  for (int j = 0; j < c->n_joints; j++)
    q[j] = tn_test_rng_uniform(rng, c->joints[j].min, c->joints[j].max);
}

/* Run one solver over FK-made targets; returns the success count. Checks the
 * limits and finiteness on every answer. */
static int run_random(const tn_ik_chain *c, tn_ik_solver s, int use_rot,
                      int trials, int max_iter) {
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(c, &w), 0);
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 7);
  int n = c->n_joints, ok = 0;
  for (int t = 0; t < trials; t++) {
    double qt[TN_IK_MAX_JOINTS], q[TN_IK_MAX_JOINTS];
    random_pose(&rng, c, qt);
    tn_quat R[TN_IK_MAX_JOINTS];
    tn_vec3 P[TN_IK_MAX_JOINTS];
    tn_ik_fk(c, qt, R, P);
    tn_vec3 pt = {0.08, 0, 0};
    tn_ik_effector e = {n - 1, pt, tn_v3_add(P[n - 1], tn_q_rotate(R[n - 1], pt)),
                        R[n - 1], use_rot, 1};
    for (int j = 0; j < n; j++) /* start near the middle of each range */
      q[j] = 0.5 * (c->joints[j].min + c->joints[j].max);
    tn_ik_opts o;
    tn_ik_opts_init(&o, s);
    if (max_iter)
      o.max_iter = max_iter;
    tn_ik_result r;
    assert_int_equal(tn_ik_solve(c, w, &e, 1, &o, q, &r), 0);
    for (int j = 0; j < n; j++) {
      assert_true(isfinite(q[j]));
      assert_true(q[j] >= c->joints[j].min && q[j] <= c->joints[j].max);
    }
    /* The reported error is the real one. */
    tn_ik_fk(c, q, R, P);
    tn_vec3 x = tn_v3_add(P[n - 1], tn_q_rotate(R[n - 1], pt));
    assert_true(fabs(tn_v3_len(tn_v3_sub(x, e.target)) - r.err_pos_m) < 1e-12);
    ok += r.ok;
  }
  tn_ik_work_free(w);
  return ok;
}

static void test_arm7_pose_targets(void **state) {
  (void)state;
  make_arm7();
  int dls = run_random(&arm7_chain, TN_IK_DLS, 1, 200, 0);
  int pinv = run_random(&arm7_chain, TN_IK_PINV, 1, 200, 0);
  fprintf(stderr, "7-DOF pose: dls %d/200 pinv %d/200\n", dls, pinv);
  assert_true(dls >= 196);
  assert_true(pinv >= 180);
}

static void test_arm7_position_targets(void **state) {
  (void)state;
  make_arm7();
  int ccd = run_random(&arm7_chain, TN_IK_CCD, 0, 100, 200);
  int fab = run_random(&arm7_chain, TN_IK_FABRIK, 0, 100, 200);
  int jt = run_random(&arm7_chain, TN_IK_JT, 0, 100, 3000);
  int gd = run_random(&arm7_chain, TN_IK_GD, 0, 100, 3000);
  fprintf(stderr, "7-DOF position: ccd %d fabrik %d jt %d gd %d (of 100)\n",
          ccd, fab, jt, gd);
  assert_true(ccd >= 90);
  assert_true(fab >= 80);
  assert_true(jt >= 80);
  assert_true(gd >= 80);
}

/* A 6-DOF chain (no redundancy): 2-axis shoulder, elbow, 3-axis wrist. */
static void test_arm6_pose_targets(void **state) {
  (void)state;
  tn_ik_joint j6[6] = {
      {-1, {0, 0, 0}, Z, -2.8, 2.8},   {0, {0, 0, 0.1}, Y, -1.9, 1.9},
      {1, {0.3, 0, 0}, Y, -2.6, -0.1}, {2, {0.25, 0, 0}, X, -2.8, 2.8},
      {3, {0, 0, 0}, Y, -1.6, 1.6},    {4, {0, 0, 0}, X, -2.8, 2.8}};
  tn_ik_chain c = {6, j6};
  int dls = run_random(&c, TN_IK_DLS, 1, 100, 0);
  int pinv = run_random(&c, TN_IK_PINV, 1, 100, 0);
  /* The slower solvers on position targets (3 of the 6 DOF are then
   * redundant), FABRIK and the analytic solver cannot take orientation. */
  int ccd = run_random(&c, TN_IK_CCD, 0, 100, 300);
  int fab = run_random(&c, TN_IK_FABRIK, 0, 100, 300);
  int jt = run_random(&c, TN_IK_JT, 0, 100, 3000);
  int gd = run_random(&c, TN_IK_GD, 0, 100, 3000);
  fprintf(stderr, "6-DOF: pose dls %d pinv %d; position ccd %d fabrik %d jt %d gd %d (of 100)\n",
          dls, pinv, ccd, fab, jt, gd);
  assert_true(dls >= 95);
  assert_true(pinv >= 90);
  assert_true(ccd >= 90);
  assert_true(fab >= 80);
  assert_true(jt >= 80);
  assert_true(gd >= 80);
}

/* A tree: a waist joint carrying two 3-joint arms, one effector on each
 * hand, targets made by FK of a random pose. Every multi-effector solver
 * reaches both; with unequal weights and a target out of reach for one arm,
 * the heavier effector ends nearer its target. */
static void test_tree_two_effectors(void **state) {
  (void)state;
  tn_ik_joint j[7] = {
      {-1, {0, 0, 0}, Y, -1.0, 1.0},                                   /* waist */
      {0, {0.2, 0.3, 0}, Z, -2.0, 2.0},  {1, {0, 0, 0}, X, -2.0, 2.0}, /* left */
      {2, {0.25, 0, 0}, Y, -2.5, 0},
      {0, {-0.2, 0.3, 0}, Z, -2.0, 2.0}, {4, {0, 0, 0}, X, -2.0, 2.0}, /* right */
      {5, {-0.25, 0, 0}, Y, 0, 2.5}};
  tn_ik_chain c = {7, j};
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(&c, &w), 0);
  const tn_ik_solver solvers[] = {TN_IK_DLS, TN_IK_PINV, TN_IK_CCD, TN_IK_JT, TN_IK_GD};
  for (size_t s = 0; s < sizeof solvers / sizeof solvers[0]; s++) {
    tn_test_rng rng;
    tn_test_rng_seed(&rng, 11);
    int ok = 0;
    for (int t = 0; t < 30; t++) {
      double qt[7], q[7] = {0, 0, 0, -1, 0, 0, 1};
      random_pose(&rng, &c, qt);
      tn_ik_effector e[2] = {
          {3, {0.2, 0, 0}, tn_ik_effector_pos(&c, qt, 3, tn_v3(0.2, 0, 0)), {1, 0, 0, 0}, 0, 1},
          {6, {-0.2, 0, 0}, tn_ik_effector_pos(&c, qt, 6, tn_v3(-0.2, 0, 0)), {1, 0, 0, 0}, 0, 1}};
      tn_ik_opts o;
      tn_ik_opts_init(&o, solvers[s]);
      o.max_iter = solvers[s] == TN_IK_JT || solvers[s] == TN_IK_GD ? 3000 : 300;
      tn_ik_result r;
      assert_int_equal(tn_ik_solve(&c, w, e, 2, &o, q, &r), 0);
      for (int k = 0; k < 7; k++)
        assert_true(q[k] >= j[k].min && q[k] <= j[k].max);
      if (r.ok) {
        ok++;
        for (int k = 0; k < 2; k++) /* both effectors, measured independently */
          assert_true(tn_v3_len(tn_v3_sub(tn_ik_effector_pos(&c, q, e[k].joint, e[k].point),
                                          e[k].target)) <= 1e-5);
      }
    }
    fprintf(stderr, "tree, 2 effectors: %s %d/30\n", tn_ik_solver_name(solvers[s]), ok);
    /* The Jacobian solvers with damping converge every time; the first-order
     * ones (CCD, JT, GD) get stuck in a few poses within their budgets. */
    assert_true(ok >= (solvers[s] == TN_IK_DLS || solvers[s] == TN_IK_PINV ? 28 : 20));
  }
  /* Weights: the left target is out of reach, the right one is not; with the
   * right effector weighted 10x, DLS keeps the right hand on target and lets
   * the left one fall short. */
  double q[7] = {0, 0, 0, -1, 0, 0, 1};
  tn_ik_effector e[2] = {{3, {0.2, 0, 0}, {1.5, 0.3, 0}, {1, 0, 0, 0}, 0, 1},
                         {6, {-0.2, 0, 0}, {-0.5, 0.3, 0.2}, {1, 0, 0, 0}, 0, 10}};
  tn_ik_opts o;
  tn_ik_opts_init(&o, TN_IK_DLS);
  tn_ik_result r;
  assert_int_equal(tn_ik_solve(&c, w, e, 2, &o, q, &r), 0);
  double left = tn_v3_len(tn_v3_sub(tn_ik_effector_pos(&c, q, 3, e[0].point), e[0].target));
  double right = tn_v3_len(tn_v3_sub(tn_ik_effector_pos(&c, q, 6, e[1].point), e[1].target));
  fprintf(stderr, "weights: left (unreachable) %.4f m, right %.6f m\n", left, right);
  assert_false(r.ok);
  assert_true(right < 0.01 && left > 0.5);
  tn_ik_work_free(w);
}

static void test_unreachable_and_singular(void **state) {
  (void)state;
  make_arm7();
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(&arm7_chain, &w), 0);
  double reach = 0.3 + 0.25 + 0.08;
  for (int s = 0; s < TN_IK_SOLVER_COUNT; s++) {
    if (s == TN_IK_ANALYTIC)
      continue;
    /* Far beyond reach along a diagonal: the best is the arm stretched
     * toward it. The elbow limit stops at -0.05, so nearly straight. */
    tn_vec3 dir = tn_v3_normalize(tn_v3(1, 1, 0.5));
    tn_ik_effector e = {6, {0.08, 0, 0}, tn_v3_scale(dir, 2.0), {1, 0, 0, 0}, 0, 1};
    double q[7] = {0, 0, 0, -0.05, 0, 0, 0};
    tn_ik_opts o;
    tn_ik_opts_init(&o, (tn_ik_solver)s);
    tn_ik_result r;
    assert_int_equal(tn_ik_solve(&arm7_chain, w, &e, 1, &o, q, &r), 0);
    assert_false(r.ok);
    for (int j = 0; j < 7; j++)
      assert_true(isfinite(q[j]) && q[j] >= arm7[j].min && q[j] <= arm7[j].max);
    assert_true(isfinite(r.err_pos_m));
    fprintf(stderr, "unreachable %-8s err %.4f (best possible %.4f)\n",
            tn_ik_solver_name((tn_ik_solver)s), r.err_pos_m, 2.0 - reach);
    /* Within 1 cm of the closest reachable distance. */
    assert_true(r.err_pos_m < 2.0 - reach + 0.01);
    /* Straight arm, target slightly nearer along the arm: singular Jacobian
     * for the elbow direction; must converge without blowing up. */
    double q2[7] = {0, 0, 0, -0.05, 0, 0, 0};
    tn_vec3 tip = tn_ik_effector_pos(&arm7_chain, q2, 6, e.point);
    tn_ik_effector e2 = e;
    e2.target = tn_v3_scale(tip, 0.97);
    if (s == TN_IK_JT || s == TN_IK_GD)
      o.max_iter = 5000;
    assert_int_equal(tn_ik_solve(&arm7_chain, w, &e2, 1, &o, q2, &r), 0);
    for (int j = 0; j < 7; j++)
      assert_true(isfinite(q2[j]));
    assert_true(r.err_pos_m < 1e-3);
  }
  tn_ik_work_free(w);
}

/* Analytic two-bone on a 3-axis shoulder + elbow (+ a fixed wrist): exact
 * positions, elbow angle from the law of cosines, pole picks the bend plane. */
static void test_analytic_arm(void **state) {
  (void)state;
  tn_ik_joint j[5] = {
      {-1, {0, 0, 0}, Z, -TN_PI, TN_PI}, {0, {0, 0, 0}, Y, -1.5, 1.5},
      {1, {0, 0, 0}, X, -TN_PI, TN_PI},  {2, {0.3, 0, 0}, Y, -2.8, 0},
      {3, {0.25, 0, 0}, Z, 0, 0}};
  tn_ik_chain c = {5, j};
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(&c, &w), 0);
  tn_test_rng rng;
  tn_test_rng_seed(&rng, 99);
  int ok = 0;
  for (int t = 0; t < 200; t++) {
    double qt[5] = {tn_test_rng_uniform(&rng, -3, 3),
                    tn_test_rng_uniform(&rng, -1.4, 1.4),
                    tn_test_rng_uniform(&rng, -3, 3),
                    tn_test_rng_uniform(&rng, -2.7, -0.1), 0};
    tn_vec3 target = tn_ik_effector_pos(&c, qt, 4, tn_v3(0.05, 0, 0));
    tn_ik_effector e = {4, {0.05, 0, 0}, target, {1, 0, 0, 0}, 0, 1};
    tn_ik_opts o;
    tn_ik_opts_init(&o, TN_IK_ANALYTIC);
    double q[5] = {0, 0, 0, -1, 0};
    tn_ik_result r;
    assert_int_equal(tn_ik_solve(&c, w, &e, 1, &o, q, &r), 0);
    ok += r.ok;
    if (r.ok) {
      /* Law of cosines with the effector 0.30 beyond the elbow. */
      double d = tn_v3_len(target);
      double cosg = (0.09 + 0.09 - d * d) / (2 * 0.3 * 0.3);
      double elbow = -(TN_PI - acos(cosg));
      assert_true(fabs(q[3] - elbow) < 1e-6);
      assert_true(r.err_pos_m < 1e-9);
    }
  }
  fprintf(stderr, "analytic arm %d/200\n", ok);
  assert_true(ok >= 195);
  /* A pole toward +Z puts the elbow above the shoulder-target line. */
  tn_ik_effector e = {4, {0.05, 0, 0}, {0.4, 0, 0}, {1, 0, 0, 0}, 0, 1};
  tn_ik_opts o;
  tn_ik_opts_init(&o, TN_IK_ANALYTIC);
  o.pole = tn_v3(0, 0, 1);
  double q[5] = {0, 0, 0, -1, 0};
  tn_ik_result r;
  assert_int_equal(tn_ik_solve(&c, w, &e, 1, &o, q, &r), 0);
  assert_true(r.ok);
  tn_vec3 P[5];
  tn_ik_fk(&c, q, NULL, P);
  assert_true(P[3].z > 0.1);
  o.pole = tn_v3(0, 0, -1);
  assert_int_equal(tn_ik_solve(&c, w, &e, 1, &o, q, &r), 0);
  tn_ik_fk(&c, q, NULL, P);
  assert_true(r.ok && P[3].z < -0.1);
  /* The analytic solver refuses chains it does not fit. */
  make_arm7();
  tn_ik_work *w7;
  assert_int_equal(tn_ik_work_new(&arm7_chain, &w7), 0);
  tn_ik_effector e7 = {6, {0.08, 0, 0}, {0.3, 0.2, 0}, {1, 0, 0, 0}, 1, 1};
  double q7[7] = {0};
  assert_int_equal(tn_ik_solve(&arm7_chain, w7, &e7, 1, &o, q7, &r), TN_ENOTSUP);
  tn_ik_work_free(w7);
  tn_ik_work_free(w);
}

/* With a reference pose, a redundant arm reaching a position target ends
 * nearer the reference than without, and still reaches. */
static void test_reference_bias(void **state) {
  (void)state;
  make_arm7();
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(&arm7_chain, &w), 0);
  double ref[7] = {0.6, 0.3, -0.4, -1.0, 0.2, 0.1, 0.0};
  tn_vec3 target = tn_ik_effector_pos(&arm7_chain, ref, 6, tn_v3(0.08, 0, 0));
  target = tn_v3_add(target, tn_v3(0.03, -0.02, 0.02));
  tn_ik_effector e = {6, {0.08, 0, 0}, target, {1, 0, 0, 0}, 0, 1};
  /* Both start away from the reference (the swivel and wrist turned). */
  double start[7] = {0.9, 0.1, 0.3, -1.2, -0.3, 0.4, 0.3};
  double q_plain[7], q_bias[7];
  memcpy(q_plain, start, sizeof start);
  memcpy(q_bias, start, sizeof start);
  tn_ik_opts o;
  tn_ik_opts_init(&o, TN_IK_DLS);
  o.restarts = 0;
  tn_ik_result r1, r2;
  assert_int_equal(tn_ik_solve(&arm7_chain, w, &e, 1, &o, q_plain, &r1), 0);
  o.ref = ref;
  o.ref_gain = 0.3;
  o.max_iter = 200;
  assert_int_equal(tn_ik_solve(&arm7_chain, w, &e, 1, &o, q_bias, &r2), 0);
  assert_true(r1.ok && r2.ok);
  double d1 = 0, d2 = 0;
  for (int j = 0; j < 7; j++) {
    d1 += (q_plain[j] - ref[j]) * (q_plain[j] - ref[j]);
    d2 += (q_bias[j] - ref[j]) * (q_bias[j] - ref[j]);
  }
  fprintf(stderr, "bias: |q-ref|^2 plain %.5f biased %.5f\n", d1, d2);
  assert_true(d2 < 0.5 * d1);
  tn_ik_work_free(w);
}

static void test_bad_arguments(void **state) {
  (void)state;
  tn_ik_joint bad[2] = {{-1, {0, 0, 0}, {0, 0, 2}, -1, 1}, {0, {1, 0, 0}, Z, 1, -1}};
  tn_ik_chain c = {2, bad};
  tn_ik_work *w;
  assert_int_equal(tn_ik_work_new(&c, &w), TN_EINVAL);
  assert_null(w);
  assert_int_equal(tn_ik_solver_parse("dls"), TN_IK_DLS);
  assert_int_equal(tn_ik_solver_parse("nope"), TN_EINVAL);
  make_planar();
  assert_int_equal(tn_ik_work_new(&planar_chain, &w), 0);
  tn_ik_effector e = {5, {0, 0, 0}, {0, 0, 0}, {1, 0, 0, 0}, 0, 1};
  tn_ik_opts o;
  tn_ik_opts_init(&o, TN_IK_DLS);
  double q[2] = {NAN, 0};
  assert_int_equal(tn_ik_solve(&planar_chain, w, &e, 1, &o, q, NULL), TN_EINVAL);
  e.joint = 1;
  e.target = tn_v3(0.2, 0.2, 0);
  assert_int_equal(tn_ik_solve(&planar_chain, w, &e, 1, &o, q, NULL), 0);
  assert_true(isfinite(q[0]) && isfinite(q[1])); /* NaN start replaced */
  (void)X;
  tn_ik_work_free(w);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_planar_all_solvers),
      cmocka_unit_test(test_arm7_pose_targets),
      cmocka_unit_test(test_arm7_position_targets),
      cmocka_unit_test(test_arm6_pose_targets),
      cmocka_unit_test(test_tree_two_effectors),
      cmocka_unit_test(test_unreachable_and_singular),
      cmocka_unit_test(test_analytic_arm),
      cmocka_unit_test(test_reference_bias),
      cmocka_unit_test(test_bad_arguments),
  };
  return cmocka_run_group_tests_name("ik", tests, NULL, NULL);
}
