/* The IK solvers. Each one takes the same chain, effectors and options, keeps
 * every angle inside its limits after every step, and reports its residuals,
 * so they can be compared on equal terms (bench/bench_ik.c) and swapped per
 * IK group. Scratch space comes from tn_ik_work; nothing here allocates while
 * solving.
 *
 * References: S. R. Buss, "Introduction to Inverse Kinematics with Jacobian
 * Transpose, Pseudoinverse and Damped Least Squares methods" (2004) for JT's
 * step length and DLS; Aristidou & Lasenby, "FABRIK" (2011); Gleicher,
 * "Retargetting Motion to New Characters" (1998) for the reference-pose bias.
 *
 * Not here: joints other than revolute ones (a fixed joint is a revolute one
 * with min == max), collision avoidance, dynamics. */
#include "motion/ik.h"

#include "core/alloc.h"
#include "core/err.h"

#include <float.h>
#include <string.h>

#define MAX_ROWS (6 * TN_IK_MAX_EFFECTORS)

struct tn_ik_work {
  int n;
  tn_quat rot[TN_IK_MAX_JOINTS];   /* world frame of each joint */
  tn_vec3 pos[TN_IK_MAX_JOINTS];   /* world origin of each joint */
  tn_vec3 waxis[TN_IK_MAX_JOINTS]; /* world rotation axis of each joint */
  unsigned char anc[TN_IK_MAX_JOINTS][TN_IK_MAX_JOINTS]; /* anc[i][j]: j is i
                                                            or above it */
  double J[MAX_ROWS * TN_IK_MAX_JOINTS];
  double A[MAX_ROWS * MAX_ROWS];
  double e[MAX_ROWS], y[MAX_ROWS], t[MAX_ROWS];
  double dq[TN_IK_MAX_JOINTS], qn[TN_IK_MAX_JOINTS], best[TN_IK_MAX_JOINTS];
  double z[TN_IK_MAX_JOINTS];
  double pass_best[TN_IK_MAX_JOINTS]; /* FABRIK's best pass */
  unsigned char locked[TN_IK_MAX_JOINTS];
};

void tn_ik_opts_init(tn_ik_opts *o, tn_ik_solver solver) {
  memset(o, 0, sizeof *o);
  o->solver = solver;
  switch (solver) {
  case TN_IK_JT:
  case TN_IK_GD:
    o->max_iter = 500;
    break;
  case TN_IK_CCD:
  case TN_IK_FABRIK:
    o->max_iter = 200;
    break;
  case TN_IK_ANALYTIC:
  case TN_IK_PINV:
  case TN_IK_DLS:
    o->max_iter = 100;
    break;
  }
  o->tol_pos_m = 1e-5;
  o->tol_rot_rad = 1e-5;
  o->rot_scale_m = 0.1;
  o->restarts = 20;
  o->seed = 1;
}

static const char *const solver_names[TN_IK_SOLVER_COUNT] = {
    "analytic", "ccd", "jt", "pinv", "dls", "gd", "fabrik"};

int tn_ik_solver_parse(const char *name) {
  for (int i = 0; i < TN_IK_SOLVER_COUNT; i++)
    if (name && strcmp(name, solver_names[i]) == 0)
      return i;
  return TN_EINVAL;
}

const char *tn_ik_solver_name(tn_ik_solver s) {
  return (unsigned)s < TN_IK_SOLVER_COUNT ? solver_names[s] : "?";
}

int tn_ik_work_new(const tn_ik_chain *chain, tn_ik_work **out) {
  *out = NULL;
  if (!chain || !chain->joints || chain->n_joints < 1)
    return TN_EINVAL;
  if (chain->n_joints > TN_IK_MAX_JOINTS)
    return TN_ELIMIT;
  for (int i = 0; i < chain->n_joints; i++) {
    const tn_ik_joint *j = &chain->joints[i];
    if (j->parent < -1 || j->parent >= i)
      return TN_EINVAL;
    if (fabs(tn_v3_len(j->axis) - 1.0) > 1e-6 || !(j->min <= j->max))
      return TN_EINVAL;
  }
  tn_ik_work *w = tn_calloc(1, sizeof *w);
  if (!w)
    return TN_ENOMEM;
  w->n = chain->n_joints;
  for (int i = 0; i < w->n; i++)
    for (int k = i; k >= 0; k = chain->joints[k].parent)
      w->anc[i][k] = 1;
  *out = w;
  return 0;
}

void tn_ik_work_free(tn_ik_work *w) { tn_free(w); }

static double clampd(double v, double lo, double hi) {
  return v < lo ? lo : v > hi ? hi : v;
}

void tn_ik_fk(const tn_ik_chain *chain, const double *q, tn_quat *rot,
              tn_vec3 *pos) {
  tn_quat r_local[TN_IK_MAX_JOINTS];
  tn_vec3 p_local[TN_IK_MAX_JOINTS];
  tn_quat *R = rot ? rot : r_local;
  tn_vec3 *P = pos ? pos : p_local;
  for (int i = 0; i < chain->n_joints && i < TN_IK_MAX_JOINTS; i++) {
    const tn_ik_joint *j = &chain->joints[i];
    tn_quat rp = j->parent >= 0 ? R[j->parent] : tn_q_identity();
    tn_vec3 pp = j->parent >= 0 ? P[j->parent] : tn_v3(0, 0, 0);
    P[i] = tn_v3_add(pp, tn_q_rotate(rp, j->offset));
    R[i] = tn_q_mul(rp, tn_q_axis_angle(j->axis, q[i]));
  }
}

tn_vec3 tn_ik_effector_pos(const tn_ik_chain *chain, const double *q,
                           int joint, tn_vec3 point) {
  tn_quat R[TN_IK_MAX_JOINTS];
  tn_vec3 P[TN_IK_MAX_JOINTS];
  tn_ik_fk(chain, q, R, P);
  return tn_v3_add(P[joint], tn_q_rotate(R[joint], point));
}

/* FK into the work area, with world axes. */
static void work_fk(const tn_ik_chain *c, tn_ik_work *w, const double *q) {
  tn_ik_fk(c, q, w->rot, w->pos);
  for (int i = 0; i < w->n; i++) {
    const tn_ik_joint *j = &c->joints[i];
    tn_quat rp = j->parent >= 0 ? w->rot[j->parent] : tn_q_identity();
    w->waxis[i] = tn_q_rotate(rp, j->axis);
  }
}

static double eff_weight(const tn_ik_effector *e) {
  return e->weight > 0 ? e->weight : 1.0;
}

static tn_vec3 eff_world(const tn_ik_work *w, const tn_ik_effector *e) {
  return tn_v3_add(w->pos[e->joint], tn_q_rotate(w->rot[e->joint], e->point));
}

/* Rotation error as a world rotation vector: the rotation that takes the
 * current frame onto the target frame. */
static tn_vec3 rot_err(const tn_ik_work *w, const tn_ik_effector *e) {
  return tn_q_log(tn_q_mul(e->target_rot, tn_q_conj(w->rot[e->joint])));
}

/* Fill w->e (weighted, rotation scaled) from the current FK; returns the
 * number of rows and sets the cost (squared norm) and the largest raw
 * errors. */
static int fill_error(const tn_ik_work *w, const tn_ik_effector *eff,
                      int n_eff, double rot_scale, double *cost,
                      double *max_pos, double *max_rot) {
  int m = 0;
  double c = 0, mp = 0, mr = 0;
  double *e = ((tn_ik_work *)w)->e;
  for (int k = 0; k < n_eff; k++) {
    double wt = eff_weight(&eff[k]);
    tn_vec3 d = tn_v3_sub(eff[k].target, eff_world(w, &eff[k]));
    double dl = tn_v3_len(d);
    if (dl > mp)
      mp = dl;
    e[m++] = wt * d.x;
    e[m++] = wt * d.y;
    e[m++] = wt * d.z;
    if (eff[k].use_rot) {
      tn_vec3 r = rot_err(w, &eff[k]);
      double rl = tn_v3_len(r);
      if (rl > mr)
        mr = rl;
      double s = wt * rot_scale;
      e[m++] = s * r.x;
      e[m++] = s * r.y;
      e[m++] = s * r.z;
    }
  }
  for (int i = 0; i < m; i++)
    c += e[i] * e[i];
  *cost = c;
  *max_pos = mp;
  *max_rot = mr;
  return m;
}

/* Jacobian of the weighted error rows with respect to the angles (m x n,
 * row-major), with locked joints' columns zeroed. */
static void fill_jacobian(const tn_ik_chain *c, tn_ik_work *w,
                          const tn_ik_effector *eff, int n_eff,
                          double rot_scale) {
  int n = w->n, row = 0;
  for (int k = 0; k < n_eff; k++) {
    double wt = eff_weight(&eff[k]);
    tn_vec3 x = eff_world(w, &eff[k]);
    int rows = eff[k].use_rot ? 6 : 3;
    for (int j = 0; j < n; j++) {
      double *col = &w->J[row * n + j];
      if (!w->anc[eff[k].joint][j] || w->locked[j] ||
          c->joints[j].min == c->joints[j].max) {
        for (int r = 0; r < rows; r++)
          col[r * n] = 0;
        continue;
      }
      tn_vec3 a = w->waxis[j];
      tn_vec3 dp = tn_v3_cross(a, tn_v3_sub(x, w->pos[j]));
      col[0] = wt * dp.x;
      col[n] = wt * dp.y;
      col[2 * n] = wt * dp.z;
      if (rows == 6) {
        double s = wt * rot_scale;
        col[3 * n] = s * a.x;
        col[4 * n] = s * a.y;
        col[5 * n] = s * a.z;
      }
    }
    row += rows;
  }
}

/* Cholesky factorisation in place of the m x m SPD matrix A (lower
 * triangle). Returns 0, or -1 if it is not positive definite. */
static int cholesky(double *A, int m) {
  for (int j = 0; j < m; j++) {
    double d = A[j * m + j];
    for (int k = 0; k < j; k++)
      d -= A[j * m + k] * A[j * m + k];
    if (!(d > 0))
      return -1;
    d = sqrt(d);
    A[j * m + j] = d;
    for (int i = j + 1; i < m; i++) {
      double s = A[i * m + j];
      for (int k = 0; k < j; k++)
        s -= A[i * m + k] * A[j * m + k];
      A[i * m + j] = s / d;
    }
  }
  return 0;
}

static void chol_solve(const double *L, int m, const double *b, double *x) {
  for (int i = 0; i < m; i++) {
    double s = b[i];
    for (int k = 0; k < i; k++)
      s -= L[i * m + k] * x[k];
    x[i] = s / L[i * m + i];
  }
  for (int i = m - 1; i >= 0; i--) {
    double s = x[i];
    for (int k = i + 1; k < m; k++)
      s -= L[k * m + i] * x[k];
    x[i] = s / L[i * m + i];
  }
}

/* A = J J^T + damp2 I, factorised. */
static int factor_jjt(tn_ik_work *w, int m, double damp2) {
  int n = w->n;
  for (int i = 0; i < m; i++)
    for (int k = 0; k <= i; k++) {
      double s = 0;
      const double *ri = &w->J[i * n], *rk = &w->J[k * n];
      for (int j = 0; j < n; j++)
        s += ri[j] * rk[j];
      w->A[i * m + k] = s + (i == k ? damp2 : 0);
    }
  return cholesky(w->A, m);
}

/* dq = J^T (J J^T + damp2 I)^-1 e, plus the null-space projection of z when
 * z is non-NULL. Needs factor_jjt first. */
static void damped_step(tn_ik_work *w, int m, const double *z) {
  int n = w->n;
  chol_solve(w->A, m, w->e, w->y);
  for (int j = 0; j < n; j++) {
    double s = 0;
    for (int i = 0; i < m; i++)
      s += w->J[i * n + j] * w->y[i];
    w->dq[j] = s;
  }
  if (!z)
    return;
  for (int i = 0; i < m; i++) {
    double s = 0;
    for (int j = 0; j < n; j++)
      s += w->J[i * n + j] * z[j];
    w->t[i] = s;
  }
  chol_solve(w->A, m, w->t, w->y);
  for (int j = 0; j < n; j++) {
    if (w->locked[j])
      continue;
    double s = 0;
    for (int i = 0; i < m; i++)
      s += w->J[i * n + j] * w->y[i];
    w->dq[j] += z[j] - s;
  }
}

/* Scale dq so that no joint moves more than max_step radians. */
static void limit_step(double *dq, int n, double max_step) {
  double mx = 0;
  for (int j = 0; j < n; j++)
    if (fabs(dq[j]) > mx)
      mx = fabs(dq[j]);
  if (mx > max_step)
    for (int j = 0; j < n; j++)
      dq[j] *= max_step / mx;
}

/* Joints already at a limit that the step pushes further out get locked for
 * this iteration (box constraints by active set). Returns how many were newly
 * locked. */
static int lock_pushing(const tn_ik_chain *c, tn_ik_work *w, const double *q) {
  int added = 0;
  for (int j = 0; j < w->n; j++) {
    if (w->locked[j])
      continue;
    const tn_ik_joint *jt = &c->joints[j];
    if ((q[j] <= jt->min + 1e-12 && w->dq[j] < 0) ||
        (q[j] >= jt->max - 1e-12 && w->dq[j] > 0)) {
      w->locked[j] = 1;
      added++;
    }
  }
  return added;
}

typedef struct state {
  double cost, max_pos, max_rot;
  int m;
} state;

static state eval(const tn_ik_chain *c, tn_ik_work *w, const double *q,
                  const tn_ik_effector *eff, int n_eff, double rs) {
  state s;
  work_fk(c, w, q);
  s.m = fill_error(w, eff, n_eff, rs, &s.cost, &s.max_pos, &s.max_rot);
  return s;
}

static int met(const state *s, const tn_ik_opts *o) {
  return s->max_pos <= o->tol_pos_m && s->max_rot <= o->tol_rot_rad;
}

/* The Jacobian family: DLS (adaptive damping, Levenberg-Marquardt style: the
 * damping shrinks after a step that lowered the error and grows after one
 * that did not), PINV (a vanishing damping, so it behaves like the
 * pseudo-inverse, steps bounded), JT (Buss's optimal step length along
 * J^T e). */
static int solve_jacobian(const tn_ik_chain *c, tn_ik_work *w,
                          const tn_ik_effector *eff, int n_eff,
                          const tn_ik_opts *o, double *q, int *iters) {
  int n = w->n;
  double rs = o->rot_scale_m > 0 ? o->rot_scale_m : 0.1;
  double lambda = o->solver == TN_IK_PINV ? 1e-6 : 1e-2;
  double jt_scale = 1.0;
  state s = eval(c, w, q, eff, n_eff, rs);
  int it = 0;
  int biased = o->ref && o->ref_gain > 0 && o->solver != TN_IK_JT;
  /* With a reference pose, a few more iterations after the tolerance is met
   * let the null-space steps pull the pose toward the reference; across
   * warm-started frames the pull accumulates. */
  int bias_extra = biased ? 3 : 0;
  double checkpoint = s.cost;
  for (; it < o->max_iter; it++) {
    if (met(&s, o) && bias_extra-- <= 0)
      break;
    /* Stuck (typically in a local minimum against a limit): let the caller
     * restart elsewhere rather than crawl. */
    if (o->solver != TN_IK_JT && it > 0 && it % 10 == 0) {
      if (!met(&s, o) && s.cost > 0.25 * checkpoint)
        break;
      checkpoint = s.cost;
    }
    memset(w->locked, 0, sizeof w->locked);
    fill_jacobian(c, w, eff, n_eff, rs);
    int m = s.m;
    const double *z = NULL;
    if (biased) {
      for (int j = 0; j < n; j++)
        w->z[j] = o->ref_gain * (o->ref[j] - q[j]);
      z = w->z;
    }
    for (int pass = 0; pass <= n; pass++) {
      if (o->solver == TN_IK_JT) {
        /* dq = alpha J^T e with alpha = <e, JJ^T e> / |JJ^T e|^2. */
        for (int j = 0; j < n; j++) {
          double sum = 0;
          for (int i = 0; i < m; i++)
            sum += w->J[i * n + j] * w->e[i];
          w->dq[j] = sum;
        }
        double num = 0, den = 0;
        for (int i = 0; i < m; i++) {
          double v = 0;
          for (int j = 0; j < n; j++)
            v += w->J[i * n + j] * w->dq[j];
          num += w->e[i] * v;
          den += v * v;
        }
        double alpha = den > 0 ? jt_scale * num / den : 0;
        for (int j = 0; j < n; j++)
          w->dq[j] *= alpha;
      } else {
        if (factor_jjt(w, m, lambda * lambda + 1e-12) != 0)
          break;
        damped_step(w, m, z);
      }
      if (!lock_pushing(c, w, q))
        break;
      fill_jacobian(c, w, eff, n_eff, rs);
    }
    limit_step(w->dq, n, 0.5);
    for (int j = 0; j < n; j++)
      w->qn[j] = clampd(q[j] + w->dq[j], c->joints[j].min, c->joints[j].max);
    state sn = eval(c, w, w->qn, eff, n_eff, rs);
    if (sn.cost < s.cost || (z && met(&sn, o))) {
      memcpy(q, w->qn, sizeof *q * (size_t)n);
      s = sn;
      if (o->solver == TN_IK_DLS)
        lambda = fmax(lambda * 0.5, 1e-9);
      jt_scale = fmin(1.0, jt_scale * 2);
    } else {
      /* Restore the FK of q for the next Jacobian. */
      s = eval(c, w, q, eff, n_eff, rs);
      if (biased && met(&s, o))
        break; /* the bias can do no more without breaking the tolerance */
      if (o->solver == TN_IK_DLS || o->solver == TN_IK_PINV) {
        lambda *= 4;
        if (lambda > 1e3)
          break;
      } else {
        /* JT: Buss's step is optimal only for the linearised error; back off
         * when it overshoots (typical for unreachable targets). */
        jt_scale *= 0.5;
        if (jt_scale < 1e-6)
          break;
      }
    }
  }
  *iters = it;
  return met(&s, o);
}

/* Gradient descent on the squared error with central finite differences and
 * a backtracking step: the textbook method, kept as a reference. */
static int solve_gd(const tn_ik_chain *c, tn_ik_work *w,
                    const tn_ik_effector *eff, int n_eff, const tn_ik_opts *o,
                    double *q, int *iters) {
  int n = w->n;
  double rs = o->rot_scale_m > 0 ? o->rot_scale_m : 0.1;
  const double h = 1e-6;
  double step = 1.0;
  state s = eval(c, w, q, eff, n_eff, rs);
  int it = 0;
  for (; it < o->max_iter && !met(&s, o); it++) {
    double gmax = 0;
    for (int j = 0; j < n; j++) {
      double save = q[j];
      q[j] = save + h;
      double cp = eval(c, w, q, eff, n_eff, rs).cost;
      q[j] = save - h;
      double cm = eval(c, w, q, eff, n_eff, rs).cost;
      q[j] = save;
      w->dq[j] = -(cp - cm) / (2 * h);
      if (o->ref && o->ref_gain > 0)
        w->dq[j] += o->ref_gain * 1e-3 * (o->ref[j] - q[j]);
      if (fabs(w->dq[j]) > gmax)
        gmax = fabs(w->dq[j]);
    }
    if (!(gmax > 0))
      break;
    int accepted = 0;
    for (int tries = 0; tries < 30; tries++) {
      for (int j = 0; j < n; j++)
        w->qn[j] = clampd(q[j] + step * w->dq[j], c->joints[j].min,
                          c->joints[j].max);
      state sn = eval(c, w, w->qn, eff, n_eff, rs);
      if (sn.cost < s.cost) {
        memcpy(q, w->qn, sizeof *q * (size_t)n);
        s = sn;
        step *= 2;
        accepted = 1;
        break;
      }
      step *= 0.3;
    }
    if (!accepted)
      break;
  }
  s = eval(c, w, q, eff, n_eff, rs);
  *iters = it;
  return met(&s, o);
}

/* The angle about unit axis a that best turns the vectors from[] onto to[]
 * (weighted least squares): atan2(sum w a.(f x t), sum w f_perp . t_perp). */
typedef struct pairsum {
  double s, c;
} pairsum;

static void pair_add(pairsum *p, tn_vec3 a, tn_vec3 f, tn_vec3 t, double wt) {
  tn_vec3 fp = tn_v3_sub(f, tn_v3_scale(a, tn_v3_dot(a, f)));
  tn_vec3 tp = tn_v3_sub(t, tn_v3_scale(a, tn_v3_dot(a, t)));
  p->s += wt * tn_v3_dot(a, tn_v3_cross(fp, tp));
  p->c += wt * tn_v3_dot(fp, tp);
}

/* Turn joint j by dth (from atan2, so in (-pi, pi]) as far as its limits
 * allow. When the short way is blocked by a limit, going the long way round
 * (dth -/+ 2 pi) may end nearer the wanted direction; take whichever leaves
 * the smaller residual angle. */
static double hinge_step(double q, double dth, double lo, double hi) {
  double best = clampd(q + dth, lo, hi);
  double best_c = cos(best - q - dth);
  for (int k = -1; k <= 1; k += 2) {
    double v = clampd(q + dth + k * 2 * TN_PI, lo, hi);
    double cv = cos(v - q - dth);
    if (cv > best_c + 1e-12) {
      best = v;
      best_c = cv;
    }
  }
  return best;
}

/* Cyclic coordinate descent: each joint in turn, from the leaves to the base,
 * takes the angle that best turns its effectors toward their targets; for an
 * orientation target the effector frame's axes (scaled by rot_scale) are
 * turned toward the target's too. */
static int solve_ccd(const tn_ik_chain *c, tn_ik_work *w,
                     const tn_ik_effector *eff, int n_eff, const tn_ik_opts *o,
                     double *q, int *iters) {
  int n = w->n;
  double rs = o->rot_scale_m > 0 ? o->rot_scale_m : 0.1;
  state s = eval(c, w, q, eff, n_eff, rs);
  double best_cost = s.cost;
  int it = 0, stale = 0;
  for (; it < o->max_iter && !met(&s, o); it++) {
    for (int j = n - 1; j >= 0; j--) {
      if (c->joints[j].min == c->joints[j].max)
        continue;
      work_fk(c, w, q);
      tn_vec3 a = w->waxis[j];
      pairsum p = {0, 0};
      for (int k = 0; k < n_eff; k++) {
        if (!w->anc[eff[k].joint][j])
          continue;
        double wt = eff_weight(&eff[k]);
        tn_vec3 x = eff_world(w, &eff[k]);
        pair_add(&p, a, tn_v3_sub(x, w->pos[j]),
                 tn_v3_sub(eff[k].target, w->pos[j]), wt);
        if (eff[k].use_rot) {
          static const tn_vec3 ax[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
          for (int d = 0; d < 3; d++)
            pair_add(&p, a, tn_v3_scale(tn_q_rotate(w->rot[eff[k].joint], ax[d]), rs),
                     tn_v3_scale(tn_q_rotate(eff[k].target_rot, ax[d]), rs), wt);
        }
      }
      if (fabs(p.s) < 1e-15 && fabs(p.c) < 1e-15)
        continue;
      q[j] = hinge_step(q[j], atan2(p.s, p.c), c->joints[j].min,
                        c->joints[j].max);
    }
    s = eval(c, w, q, eff, n_eff, rs);
    if (s.cost < best_cost * (1 - 1e-9)) {
      best_cost = s.cost;
      stale = 0;
    } else if (++stale >= 5) {
      break;
    }
  }
  *iters = it;
  return met(&s, o);
}

/* FABRIK on the positions of the joints from the base to the effector
 * (co-located joints collapsed), followed after every forward-backward pass
 * by a projection onto the chain's hinges and limits: each joint, base first,
 * takes the angle about its own axis that points its outgoing bone at the
 * FABRIK position, clamped. The FABRIK points then restart from the real
 * pose, so the constraints hold after every pass. One position effector. */
static int solve_fabrik(const tn_ik_chain *c, tn_ik_work *w,
                        const tn_ik_effector *eff, const tn_ik_opts *o,
                        double *q, int *iters) {
  double rs = o->rot_scale_m > 0 ? o->rot_scale_m : 0.1;
  int path[TN_IK_MAX_JOINTS], np = 0;
  for (int j = eff->joint; j >= 0; j = c->joints[j].parent)
    path[np++] = j;
  for (int i = 0; i < np / 2; i++) { /* base first */
    int t = path[i];
    path[i] = path[np - 1 - i];
    path[np - 1 - i] = t;
  }
  state s = eval(c, w, q, eff, 1, rs);
  double best_cost = s.cost;
  memcpy(w->pass_best, q, sizeof *q * (size_t)w->n);
  int it = 0, stale = 0;
  tn_vec3 P[TN_IK_MAX_JOINTS + 1];
  int owner[TN_IK_MAX_JOINTS + 1]; /* first path index at each point */
  for (; it < o->max_iter && !met(&s, o); it++) {
    /* Points: distinct joint origins along the path, then the effector. */
    int m = 0;
    for (int i = 0; i < np; i++) {
      tn_vec3 p = w->pos[path[i]];
      if (m > 0 && tn_v3_len(tn_v3_sub(p, P[m - 1])) < 1e-12)
        continue;
      owner[m] = i;
      P[m++] = p;
    }
    owner[m] = np;
    P[m++] = eff_world(w, eff);
    double d[TN_IK_MAX_JOINTS + 1], total = 0;
    for (int i = 0; i + 1 < m; i++) {
      d[i] = tn_v3_len(tn_v3_sub(P[i + 1], P[i]));
      total += d[i];
    }
    tn_vec3 base = P[0], tgt = eff->target;
    if (tn_v3_len(tn_v3_sub(tgt, base)) >= total) {
      tn_vec3 dir = tn_v3_normalize(tn_v3_sub(tgt, base));
      for (int i = 1; i < m; i++)
        P[i] = tn_v3_add(P[i - 1], tn_v3_scale(dir, d[i - 1]));
    } else {
      P[m - 1] = tgt; /* backward */
      for (int i = m - 2; i >= 0; i--) {
        tn_vec3 dir = tn_v3_normalize(tn_v3_sub(P[i], P[i + 1]));
        P[i] = tn_v3_add(P[i + 1], tn_v3_scale(dir, d[i]));
      }
      P[0] = base; /* forward */
      for (int i = 1; i < m; i++) {
        tn_vec3 dir = tn_v3_normalize(tn_v3_sub(P[i], P[i - 1]));
        P[i] = tn_v3_add(P[i - 1], tn_v3_scale(dir, d[i - 1]));
      }
    }
    /* Project onto the hinges, base first: each joint takes the angle about
     * its own axis that best turns every point beyond it toward its FABRIK
     * position (all of them, not just the next: a joint whose axis runs along
     * its bone, like an upper-arm swivel, moves only the later points). The
     * effector aims at the target itself, which the forward pass only
     * approximates. */
    int pt = 0;
    for (int i = 0; i < np; i++) {
      int j = path[i];
      while (pt + 1 < m && owner[pt + 1] <= i)
        pt++;
      if (c->joints[j].min == c->joints[j].max)
        continue;
      work_fk(c, w, q);
      pairsum p = {0, 0};
      for (int tp = pt + 1; tp < m; tp++) {
        tn_vec3 cur = tp == m - 1 ? eff_world(w, eff) : w->pos[path[owner[tp]]];
        tn_vec3 aim = tp == m - 1 ? eff->target : P[tp];
        pair_add(&p, w->waxis[j], tn_v3_sub(cur, w->pos[j]),
                 tn_v3_sub(aim, w->pos[j]), 1.0);
      }
      if (fabs(p.s) < 1e-15 && fabs(p.c) < 1e-15)
        continue;
      q[j] = hinge_step(q[j], atan2(p.s, p.c), c->joints[j].min,
                        c->joints[j].max);
    }
    s = eval(c, w, q, eff, 1, rs);
    if (s.cost < best_cost * (1 - 1e-9)) {
      best_cost = s.cost;
      memcpy(w->pass_best, q, sizeof *q * (size_t)w->n);
      stale = 0;
    } else if (++stale >= 5) {
      break;
    }
  }
  /* Passes are not monotone once projected: end on the best one. */
  if (s.cost > best_cost) {
    memcpy(q, w->pass_best, sizeof *q * (size_t)w->n);
    s = eval(c, w, q, eff, 1, rs);
  }
  *iters = it;
  return met(&s, o);
}

/* ---- analytic two-bone ---------------------------------------------------- */

/* Index 0..2 and sign of a coordinate axis, or -1 when v is not one. */
static int coord_axis(tn_vec3 v, double *sign) {
  double c[3] = {v.x, v.y, v.z};
  for (int i = 0; i < 3; i++)
    if (fabs(fabs(c[i]) - 1) < 1e-9 && fabs(c[(i + 1) % 3]) < 1e-9 &&
        fabs(c[(i + 2) % 3]) < 1e-9) {
      *sign = c[i] > 0 ? 1 : -1;
      return i;
    }
  return -1;
}

/* Solutions of A cos t + B sin t = C, clamped to the nearest when none
 * exist (the closest reachable case). Writes 1 or 2 angles. */
static int sinusoid(double A, double B, double C, double out[2]) {
  double r = hypot(A, B);
  if (!(r > 1e-15)) {
    out[0] = 0;
    return 1;
  }
  double phi = atan2(B, A);
  double x = clampd(C / r, -1, 1);
  double d = acos(x);
  out[0] = tn_wrap_pi(phi + d);
  out[1] = tn_wrap_pi(phi - d);
  return d < 1e-15 ? 1 : 2;
}

/* Distance by which angle v lies outside [lo, hi]. */
static double outside(double v, double lo, double hi) {
  return v < lo ? lo - v : v > hi ? v - hi : 0;
}

/* Bring an angle to the 2 pi-equivalent nearest the joint's range (and then
 * nearest ref within it). */
static double fit_range(double a, double lo, double hi, double ref) {
  double best = a, bestcost = DBL_MAX;
  for (int k = -2; k <= 2; k++) {
    double v = a + k * 2 * TN_PI;
    double cost = outside(v, lo, hi) * 1e3 + fabs(v - ref);
    if (cost < bestcost) {
      bestcost = cost;
      best = v;
    }
  }
  return best;
}

static int solve_analytic(const tn_ik_chain *c, tn_ik_work *w,
                          const tn_ik_effector *eff, const tn_ik_opts *o,
                          double *q, int *iters) {
  /* Find the hinge: the path from the base is b_1..b_k (co-located, k <= 3),
   * then the hinge h, then joints up to the effector's, which stay put. */
  int path[TN_IK_MAX_JOINTS], np = 0;
  for (int j = eff->joint; j >= 0; j = c->joints[j].parent)
    path[np++] = j;
  for (int i = 0; i < np / 2; i++) {
    int t = path[i];
    path[i] = path[np - 1 - i];
    path[np - 1 - i] = t;
  }
  int k = 1;
  while (k < np && k < 3 && tn_v3_len(c->joints[path[k]].offset) < 1e-12)
    k++;
  if (k >= np || eff->use_rot)
    return TN_ENOTSUP;
  int h = path[k];
  int ax[3];
  double sg[3];
  for (int i = 0; i < k; i++)
    if ((ax[i] = coord_axis(c->joints[path[i]].axis, &sg[i])) < 0)
      return TN_ENOTSUP;
  if (k >= 2 && (ax[0] == ax[1] || (k == 3 && (ax[2] == ax[0] || ax[2] == ax[1]))))
    return TN_ENOTSUP;
  int b1 = path[0];
  const tn_ik_joint *H = &c->joints[h];

  /* v: the effector point in h's rotated frame, with everything beyond h as
   * it is now. Computed by FK with the base joints and h at zero. */
  double qs[TN_IK_MAX_JOINTS];
  memcpy(qs, q, sizeof *q * (size_t)w->n);
  for (int i = 0; i <= k; i++)
    qs[path[i]] = 0;
  tn_ik_fk(c, qs, w->rot, w->pos); /* no world axes needed here */
  tn_vec3 xe = eff_world(w, eff);
  tn_vec3 v = tn_q_rotate(tn_q_conj(w->rot[h]), tn_v3_sub(xe, w->pos[h]));
  tn_vec3 u = H->offset; /* hinge origin in b_k's frame */
  tn_quat Rp = c->joints[b1].parent >= 0 ? w->rot[c->joints[b1].parent]
                                         : tn_q_identity();
  tn_vec3 pb = w->pos[b1];
  tn_vec3 t = tn_q_rotate(tn_q_conj(Rp), tn_v3_sub(eff->target, pb));
  double D = tn_v3_len(t);

  /* Hinge angle from the distance: |u + R_a(th) v| = D. */
  tn_vec3 a = H->axis;
  tn_vec3 vpar = tn_v3_scale(a, tn_v3_dot(a, v));
  tn_vec3 vperp = tn_v3_sub(v, vpar);
  double A = 2 * tn_v3_dot(u, vperp);
  double B = 2 * tn_v3_dot(u, tn_v3_cross(a, vperp));
  double C = D * D - tn_v3_dot(u, u) - tn_v3_dot(v, v) - 2 * tn_v3_dot(u, vpar);
  double th[2];
  int nth = sinusoid(A, B, C, th);

  double best_q[TN_IK_MAX_JOINTS];
  double best_cost = DBL_MAX, best_viol = DBL_MAX;
  double cur[3] = {0, 0, 0};
  for (int i = 0; i < k; i++)
    cur[i] = q[path[i]] * sg[i];
  /* A hinge solution outside the hinge's range is worth trying only when
   * no solution is inside it. */
  int any_in = 0;
  for (int s = 0; s < nth; s++)
    any_in |= outside(fit_range(th[s], H->min, H->max, q[h]), H->min, H->max) == 0;
  for (int s = 0; s < nth; s++) {
    double thv = fit_range(th[s], H->min, H->max, q[h]);
    if (any_in && outside(thv, H->min, H->max) > 0)
      continue;
    double thc = clampd(thv, H->min, H->max);
    tn_vec3 wv = tn_v3_add(u, tn_q_rotate(tn_q_axis_angle(a, thc), v));
    /* Base rotations R = R_ax0(a0) R_ax1(a1) R_ax2(a2) with R wv = t. */
    double cand[28][3];
    int ncand = 0;
    static const tn_vec3 E[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    /* k == 3 only: the family of base rotations R(phi) = Rot(t, phi) * R0. */
    tn_vec3 tn = tn_v3_normalize(t);
    tn_quat R0 = tn_q_identity();
    int order = 0;
    double phi0 = 0;
    if (k == 3) {
      /* One-parameter family; the twist about t picks the bend plane: toward
       * the pole, else nearest the current elbow direction. Other twists are
       * tried only when that one breaks a limit. */
      tn_vec3 wn = tn_v3_normalize(wv);
      if (!(D > 1e-12))
        tn = wn;
      R0 = tn_q_from_to(wn, tn);
      int axes3[3] = {ax[0], ax[1], ax[2]};
      order = tn_euler_order_from_axes(axes3);
      tn_quat Rcur = tn_quat_from_euler(cur, (tn_euler_order)order);
      tn_vec3 want;
      if (tn_v3_len(o->pole) > 0)
        want = tn_q_rotate(tn_q_conj(Rp), o->pole);
      else
        want = tn_q_rotate(Rcur, u);
      tn_vec3 want_perp = tn_v3_sub(want, tn_v3_scale(tn, tn_v3_dot(tn, want)));
      tn_vec3 have = tn_q_rotate(R0, u);
      tn_vec3 have_perp = tn_v3_sub(have, tn_v3_scale(tn, tn_v3_dot(tn, have)));
      if (tn_v3_len(want_perp) > 1e-12 && tn_v3_len(have_perp) > 1e-12)
        phi0 = atan2(tn_v3_dot(tn, tn_v3_cross(have_perp, want_perp)),
                     tn_v3_dot(have_perp, want_perp));
      ncand = 25;
    } else if (k == 2) {
      /* c0 . (R_ax1(a1) wv) = c0 . t fixes a1; a0 then turns the rest. */
      tn_vec3 c0 = E[ax[0]], c1 = E[ax[1]];
      tn_vec3 wpar = tn_v3_scale(c1, tn_v3_dot(c1, wv));
      tn_vec3 wperp = tn_v3_sub(wv, wpar);
      double A2 = tn_v3_dot(c0, wperp);
      double B2 = tn_v3_dot(c0, tn_v3_cross(c1, wperp));
      double C2 = tn_v3_dot(c0, t) - tn_v3_dot(c0, wpar);
      double a1s[2];
      int n1 = sinusoid(A2, B2, C2, a1s);
      for (int i = 0; i < n1; i++) {
        tn_vec3 r1 = tn_q_rotate(tn_q_axis_angle(c1, a1s[i]), wv);
        pairsum p = {0, 0};
        pair_add(&p, c0, r1, t, 1);
        cand[ncand][0] = atan2(p.s, p.c);
        cand[ncand][1] = a1s[i];
        cand[ncand][2] = 0;
        ncand++;
      }
    } else {
      pairsum p = {0, 0};
      pair_add(&p, E[ax[0]], wv, t, 1);
      cand[0][0] = atan2(p.s, p.c);
      cand[0][1] = cand[0][2] = 0;
      ncand = 1;
    }
    for (int ci = 0; ci < ncand; ci++) {
      if (k == 3) {
        if (ci > 0 && best_viol <= outside(thv, H->min, H->max))
          break; /* the preferred bend plane was within the base limits */
        double phi = phi0 + ci * (2 * TN_PI / 24);
        tn_quat R = tn_q_mul(tn_q_axis_angle(tn, phi), R0);
        tn_euler_from_quat_near(R, (tn_euler_order)order, cur, cand[ci]);
      }
      double qq[TN_IK_MAX_JOINTS];
      memcpy(qq, q, sizeof *q * (size_t)w->n);
      double viol = outside(thv, H->min, H->max);
      qq[h] = thc;
      for (int i = 0; i < k; i++) {
        const tn_ik_joint *J = &c->joints[path[i]];
        double ang = fit_range(cand[ci][i] * sg[i], J->min, J->max, q[path[i]]);
        viol += outside(ang, J->min, J->max);
        qq[path[i]] = clampd(ang, J->min, J->max);
      }
      /* With three base axes and nothing clamped the construction is exact
       * (or, for an unreachable target, as close as every other unclamped
       * candidate), so FK is needed only to rank clamped ones. */
      double err = 0;
      if (k < 3 || viol > 0) {
        tn_vec3 x = tn_ik_effector_pos(c, qq, eff->joint, eff->point);
        err = tn_v3_len(tn_v3_sub(x, eff->target));
      }
      double change = 0;
      for (int i = 0; i <= k; i++)
        change += fabs(qq[path[i]] - q[path[i]]);
      double cost = err * 1e6 + viol * 1e3 + change * 1e-3;
      if (cost < best_cost) {
        best_cost = cost;
        best_viol = viol;
        memcpy(best_q, qq, sizeof *q * (size_t)w->n);
      }
    }
  }
  memcpy(q, best_q, sizeof *q * (size_t)w->n);
  *iters = 1;
  return 0; /* tn_ik_solve measures the result */
}

/* xorshift64*, for the restarts. */
static double rnd(unsigned long long *s) {
  unsigned long long x = *s;
  x ^= x << 13;
  x ^= x >> 7;
  x ^= x << 17;
  *s = x;
  return (double)((x * 0x2545F4914F6CDD1DULL) >> 11) * 0x1.0p-53;
}

int tn_ik_solve(const tn_ik_chain *chain, tn_ik_work *w,
                const tn_ik_effector *eff, int n_eff, const tn_ik_opts *opts,
                double *q, tn_ik_result *res) {
  if (!chain || !w || !eff || !opts || !q || w->n != chain->n_joints ||
      n_eff < 1 || n_eff > TN_IK_MAX_EFFECTORS)
    return TN_EINVAL;
  for (int k = 0; k < n_eff; k++)
    if (eff[k].joint < 0 || eff[k].joint >= w->n)
      return TN_EINVAL;
  int n = w->n;
  for (int j = 0; j < n; j++) {
    if (!isfinite(q[j]))
      q[j] = 0;
    q[j] = clampd(q[j], chain->joints[j].min, chain->joints[j].max);
  }
  tn_ik_opts o = *opts;
  if (o.max_iter <= 0) {
    tn_ik_opts d;
    tn_ik_opts_init(&d, o.solver);
    o.max_iter = d.max_iter;
  }
  double rs = o.rot_scale_m > 0 ? o.rot_scale_m : 0.1;
  int iters = 0, ok = 0, total = 0;
  if (o.solver == TN_IK_FABRIK && (n_eff != 1 || eff[0].use_rot))
    return TN_ENOTSUP;
  switch (o.solver) {
  case TN_IK_ANALYTIC: {
    int rc = n_eff == 1 ? solve_analytic(chain, w, eff, &o, q, &iters)
                        : TN_ENOTSUP;
    if (rc < 0)
      return rc;
    ok = rc;
    total = iters;
    break;
  }
  case TN_IK_FABRIK:
  case TN_IK_CCD:
  case TN_IK_JT:
  case TN_IK_PINV:
  case TN_IK_DLS:
  case TN_IK_GD: {
    unsigned long long seed = o.seed ? o.seed : 1;
    double best_cost = DBL_MAX;
    for (int attempt = 0; attempt <= o.restarts; attempt++) {
      if (attempt > 0)
        for (int j = 0; j < n; j++) {
          const tn_ik_joint *J = &chain->joints[j];
          q[j] = J->min + (J->max - J->min) * rnd(&seed);
        }
      if (o.solver == TN_IK_FABRIK)
        ok = solve_fabrik(chain, w, eff, &o, q, &iters);
      else if (o.solver == TN_IK_CCD)
        ok = solve_ccd(chain, w, eff, n_eff, &o, q, &iters);
      else if (o.solver == TN_IK_GD)
        ok = solve_gd(chain, w, eff, n_eff, &o, q, &iters);
      else
        ok = solve_jacobian(chain, w, eff, n_eff, &o, q, &iters);
      total += iters;
      state s = eval(chain, w, q, eff, n_eff, rs);
      if (s.cost < best_cost) {
        best_cost = s.cost;
        memcpy(w->best, q, sizeof *q * (size_t)n);
      }
      if (ok)
        break;
    }
    memcpy(q, w->best, sizeof *q * (size_t)n);
    break;
  }
  default:
    return TN_EINVAL;
  }
  state s = eval(chain, w, q, eff, n_eff, rs);
  if (res) {
    res->err_pos_m = s.max_pos;
    res->err_rot_rad = s.max_rot;
    res->iterations = total;
    res->ok = met(&s, &o);
  }
  return 0;
}
