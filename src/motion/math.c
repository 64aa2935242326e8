/* 3-D math for motion data: the non-inline half of math.h (quaternion
 * angles, slerp, log/exp, swing-twist, matrices, Euler angles in all six
 * orders). Pure functions without state; nothing here allocates or fails
 * except order parsing. Proper Euler orders (ZXZ and friends) are deliberately
 * not supported: BVH only ever uses the six Tait-Bryan orders. */
#include "motion/math.h"

#include "core/err.h"

#include <ctype.h>
#include <stddef.h>

#define TWO_PI (2.0 * TN_PI)

/* Below this |sin(half angle)| (or rotation angle) the series expansions are
 * exact to double precision: the next term is below 1e-16 relative. */
#define SMALL_ANGLE 1e-6
/* |cos(middle)| below this counts as gimbal lock (contract in math.h). */
#define GIMBAL_EPS 1e-7

/* ---- quaternions ---------------------------------------------------------- */

double tn_q_angle(tn_quat q) {
  double s = sqrt(q.x * q.x + q.y * q.y + q.z * q.z);
  /* atan2 stays accurate at both ends, where acos(|w|) loses half the digits. */
  return 2.0 * atan2(s, fabs(q.w));
}

double tn_q_angle_between(tn_quat a, tn_quat b) {
  return tn_q_angle(tn_q_mul(tn_q_conj(a), b));
}

tn_quat tn_q_slerp(tn_quat a, tn_quat b, double t) {
  double d = tn_q_dot(a, b);
  if (d < 0) {
    b = tn_q_neg(b);
    d = -d;
  }
  if (d > 0.9995) {
    /* Nearly equal: sin(theta) would divide by almost zero; the chord and the
     * arc then differ by less than 1e-8 rad after normalising. */
    tn_quat r = tn_q(a.w + (b.w - a.w) * t, a.x + (b.x - a.x) * t,
                     a.y + (b.y - a.y) * t, a.z + (b.z - a.z) * t);
    return tn_q_normalize(r);
  }
  double theta = acos(d);
  double s = sin(theta);
  double ka = sin((1.0 - t) * theta) / s;
  double kb = sin(t * theta) / s;
  return tn_q(ka * a.w + kb * b.w, ka * a.x + kb * b.x, ka * a.y + kb * b.y,
              ka * a.z + kb * b.z);
}

tn_vec3 tn_q_log(tn_quat q) {
  if (q.w < 0)
    q = tn_q_neg(q); /* the shorter of the two rotations q and -q describe */
  double s = sqrt(q.x * q.x + q.y * q.y + q.z * q.z);
  double k;
  if (s < SMALL_ANGLE) {
    /* angle / s = 2 atan2(s, w) / s = (2 / w) (1 - s^2 / (3 w^2) + ...) */
    double w = q.w > 0 ? q.w : 1.0;
    k = (2.0 / w) * (1.0 - s * s / (3.0 * w * w));
  } else {
    k = 2.0 * atan2(s, q.w) / s;
  }
  return tn_v3(q.x * k, q.y * k, q.z * k);
}

tn_quat tn_q_exp(tn_vec3 r) {
  double theta = tn_v3_len(r);
  double k; /* sin(theta / 2) / theta */
  if (theta < SMALL_ANGLE)
    k = 0.5 - theta * theta / 48.0;
  else
    k = sin(0.5 * theta) / theta;
  return tn_q(cos(0.5 * theta), r.x * k, r.y * k, r.z * k);
}

tn_quat tn_q_from_to(tn_vec3 from, tn_vec3 to) {
  double d = tn_v3_dot(from, to);
  if (d < -1.0 + 1e-12) {
    /* Opposite: any perpendicular axis works; cross with the coordinate axis
     * least parallel to `from` so the cross product is well conditioned. */
    tn_vec3 other = fabs(from.x) < 0.6 ? tn_v3(1, 0, 0)
                    : fabs(from.y) < 0.6 ? tn_v3(0, 1, 0)
                                         : tn_v3(0, 0, 1);
    tn_vec3 axis = tn_v3_normalize(tn_v3_cross(from, other));
    return tn_q(0, axis.x, axis.y, axis.z);
  }
  /* The half-way quaternion (1 + d, from x to), normalised, is exact without
   * any trigonometry. */
  tn_vec3 c = tn_v3_cross(from, to);
  return tn_q_normalize(tn_q(1.0 + d, c.x, c.y, c.z));
}

double tn_q_swing_twist(tn_quat q, tn_vec3 axis, tn_quat *swing,
                        tn_quat *twist) {
  double p = q.x * axis.x + q.y * axis.y + q.z * axis.z;
  tn_quat tw = tn_q(q.w, axis.x * p, axis.y * p, axis.z * p);
  double n = sqrt(tw.w * tw.w + p * p);
  double angle;
  if (n < 1e-9) {
    /* q is a half turn about an axis perpendicular to `axis`: every twist is
     * equally valid, so take none. */
    tw = tn_q_identity();
    angle = 0.0;
  } else {
    tw = tn_q(tw.w / n, tw.x / n, tw.y / n, tw.z / n);
    if (tw.w < 0)
      tw = tn_q_neg(tw); /* same rotation; keeps the angle in [-pi, pi] */
    angle = tn_wrap_pi(
        2.0 * atan2(tw.x * axis.x + tw.y * axis.y + tw.z * axis.z, tw.w));
  }
  if (twist)
    *twist = tw;
  if (swing)
    *swing = tn_q_mul(q, tn_q_conj(tw));
  return angle;
}

/* ---- matrices ------------------------------------------------------------- */

tn_mat3 tn_m3_identity(void) {
  tn_mat3 m = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  return m;
}

tn_mat3 tn_m3_mul(const tn_mat3 *a, const tn_mat3 *b) {
  tn_mat3 r;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      r.m[i][j] = a->m[i][0] * b->m[0][j] + a->m[i][1] * b->m[1][j] +
                  a->m[i][2] * b->m[2][j];
  return r;
}

tn_vec3 tn_m3_apply(const tn_mat3 *m, tn_vec3 v) {
  return tn_v3(m->m[0][0] * v.x + m->m[0][1] * v.y + m->m[0][2] * v.z,
               m->m[1][0] * v.x + m->m[1][1] * v.y + m->m[1][2] * v.z,
               m->m[2][0] * v.x + m->m[2][1] * v.y + m->m[2][2] * v.z);
}

tn_mat3 tn_m3_transpose(const tn_mat3 *m) {
  tn_mat3 r;
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      r.m[i][j] = m->m[j][i];
  return r;
}

tn_mat3 tn_m3_from_quat(tn_quat q) {
  double xx = q.x * q.x, yy = q.y * q.y, zz = q.z * q.z;
  double xy = q.x * q.y, xz = q.x * q.z, yz = q.y * q.z;
  double wx = q.w * q.x, wy = q.w * q.y, wz = q.w * q.z;
  tn_mat3 m = {{{1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)},
                {2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)},
                {2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)}}};
  return m;
}

tn_quat tn_quat_from_m3(const tn_mat3 *mm) {
  /* Shepperd: take the square root of the largest of 4w^2, 4x^2, 4y^2, 4z^2
   * (each a sum of diagonal terms), then the others from off-diagonal sums,
   * so the divisor is never below 1/2. */
  const double(*m)[3] = mm->m;
  double tr = m[0][0] + m[1][1] + m[2][2];
  tn_quat q;
  if (tr >= m[0][0] && tr >= m[1][1] && tr >= m[2][2]) {
    double s = 2.0 * sqrt(1.0 + tr); /* 4w */
    q = tn_q(0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s,
             (m[1][0] - m[0][1]) / s);
  } else if (m[0][0] >= m[1][1] && m[0][0] >= m[2][2]) {
    double s = 2.0 * sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]); /* 4x */
    q = tn_q((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s,
             (m[0][2] + m[2][0]) / s);
  } else if (m[1][1] >= m[2][2]) {
    double s = 2.0 * sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]); /* 4y */
    q = tn_q((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s,
             (m[1][2] + m[2][1]) / s);
  } else {
    double s = 2.0 * sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]); /* 4z */
    q = tn_q((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s,
             (m[1][2] + m[2][1]) / s, 0.25 * s);
  }
  if (q.w < 0)
    q = tn_q_neg(q);
  return tn_q_normalize(q);
}

tn_mat4 tn_m4_identity(void) {
  tn_mat4 m = {{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}}};
  return m;
}

tn_mat4 tn_m4_from_rt(tn_quat q, tn_vec3 t) {
  tn_mat3 r = tn_m3_from_quat(q);
  tn_mat4 m = tn_m4_identity();
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      m.m[i][j] = r.m[i][j];
  m.m[0][3] = t.x;
  m.m[1][3] = t.y;
  m.m[2][3] = t.z;
  return m;
}

tn_mat4 tn_m4_mul(const tn_mat4 *a, const tn_mat4 *b) {
  tn_mat4 r;
  for (int i = 0; i < 4; i++)
    for (int j = 0; j < 4; j++)
      r.m[i][j] = a->m[i][0] * b->m[0][j] + a->m[i][1] * b->m[1][j] +
                  a->m[i][2] * b->m[2][j] + a->m[i][3] * b->m[3][j];
  return r;
}

tn_vec3 tn_m4_apply_point(const tn_mat4 *m, tn_vec3 p) {
  return tn_v3(
      m->m[0][0] * p.x + m->m[0][1] * p.y + m->m[0][2] * p.z + m->m[0][3],
      m->m[1][0] * p.x + m->m[1][1] * p.y + m->m[1][2] * p.z + m->m[1][3],
      m->m[2][0] * p.x + m->m[2][1] * p.y + m->m[2][2] * p.z + m->m[2][3]);
}

/* ---- Euler angles --------------------------------------------------------- */

static const int order_axes[TN_EULER_ORDER_COUNT][3] = {
    [TN_EULER_XYZ] = {0, 1, 2}, [TN_EULER_XZY] = {0, 2, 1},
    [TN_EULER_YXZ] = {1, 0, 2}, [TN_EULER_YZX] = {1, 2, 0},
    [TN_EULER_ZXY] = {2, 0, 1}, [TN_EULER_ZYX] = {2, 1, 0},
};
static const char *const order_names[TN_EULER_ORDER_COUNT] = {
    [TN_EULER_XYZ] = "XYZ", [TN_EULER_XZY] = "XZY", [TN_EULER_YXZ] = "YXZ",
    [TN_EULER_YZX] = "YZX", [TN_EULER_ZXY] = "ZXY", [TN_EULER_ZYX] = "ZYX",
};

static int order_valid(tn_euler_order order) {
  return (int)order >= 0 && (int)order < TN_EULER_ORDER_COUNT;
}

void tn_euler_axes(tn_euler_order order, int axes[3]) {
  if (!order_valid(order))
    order = TN_EULER_XYZ;
  for (int i = 0; i < 3; i++)
    axes[i] = order_axes[order][i];
}

const char *tn_euler_order_name(tn_euler_order order) {
  return order_valid(order) ? order_names[order] : "?";
}

int tn_euler_order_from_axes(const int axes[3]) {
  for (int o = 0; o < TN_EULER_ORDER_COUNT; o++)
    if (order_axes[o][0] == axes[0] && order_axes[o][1] == axes[1] &&
        order_axes[o][2] == axes[2])
      return o;
  return TN_EINVAL;
}

int tn_euler_order_parse(const char *s) {
  if (!s)
    return TN_EINVAL;
  int axes[3];
  for (int i = 0; i < 3; i++) {
    int c = toupper((unsigned char)s[i]);
    if (c < 'X' || c > 'Z')
      return TN_EINVAL;
    axes[i] = c - 'X';
  }
  if (s[3] != '\0')
    return TN_EINVAL;
  return tn_euler_order_from_axes(axes);
}

/* Rotation by angle about coordinate axis 0, 1 or 2. */
static tn_quat axis_quat(int axis, double angle) {
  double s = sin(0.5 * angle), c = cos(0.5 * angle);
  switch (axis) {
  case 0:
    return tn_q(c, s, 0, 0);
  case 1:
    return tn_q(c, 0, s, 0);
  default:
    return tn_q(c, 0, 0, s);
  }
}

static double quat_comp(tn_quat q, int axis) {
  return axis == 0 ? q.x : axis == 1 ? q.y : q.z;
}

tn_quat tn_quat_from_euler(const double a[3], tn_euler_order order) {
  if (!order_valid(order))
    order = TN_EULER_XYZ;
  const int *ax = order_axes[order];
  return tn_q_mul(tn_q_mul(axis_quat(ax[0], a[0]), axis_quat(ax[1], a[1])),
                  axis_quat(ax[2], a[2]));
}

/* The nearest value to ref of the form a + 2 pi k. */
static double near_2pi(double a, double ref) {
  return a + TWO_PI * round((ref - a) / TWO_PI);
}

/* In gimbal lock with the first and middle angles chosen, the third is
 * whatever rotation about axis k remains: Rk(c) = Rj(b)^-1 Ri(a)^-1 R.
 * Used away from the lock too: taking c from the residual rather than from
 * two matrix entries makes (a, b, c) reproduce q to rounding even when a
 * itself is noisy (its error is multiplied by cos b in the product). */
static double euler_third(tn_quat q, const int ax[3], double a0, double a1) {
  tn_quat rest = tn_q_mul(
      tn_q_mul(tn_q_conj(axis_quat(ax[1], a1)), tn_q_conj(axis_quat(ax[0], a0))),
      q);
  return 2.0 * atan2(quat_comp(rest, ax[2]), rest.w);
}

/* The decomposition of q for R = Ri(a) Rj(b) Rk(c). With s = +1 for the
 * cyclic orders (XYZ, YZX, ZXY) and -1 otherwise, R[i][k] = s sin b,
 * R[j][k] = -s sin a cos b, R[k][k] = cos a cos b, R[i][j] = -s cos b sin c,
 * R[i][i] = cos b cos c. When cos b is below GIMBAL_EPS, a is not determined
 * by q: it is set to lock_a and c takes up the rotation about the locked
 * axis. Returns 1 when locked. */
static int euler_solve(tn_quat q, const int ax[3], double lock_a, double a[3]) {
  int i = ax[0], j = ax[1], k = ax[2];
  double s = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  tn_mat3 r = tn_m3_from_quat(q);
  double cb = hypot(r.m[i][i], r.m[i][j]);
  /* atan2 rather than asin: asin is ill-conditioned near +-1, which is exactly
   * where we need the middle angle most precisely. */
  a[1] = atan2(s * r.m[i][k], cb);
  int locked = cb < GIMBAL_EPS;
  a[0] = locked ? lock_a : atan2(-s * r.m[j][k], r.m[k][k]);
  a[2] = euler_third(q, ax, a[0], a[1]);
  return locked;
}

void tn_euler_from_quat(tn_quat q, tn_euler_order order, double a[3]) {
  if (!order_valid(order))
    order = TN_EULER_XYZ;
  euler_solve(q, order_axes[order], 0.0, a);
  a[0] = tn_wrap_pi(a[0]);
  a[2] = tn_wrap_pi(a[2]);
}

static double dist2(const double a[3], const double b[3]) {
  double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
  return d0 * d0 + d1 * d1 + d2 * d2;
}

void tn_euler_from_quat_near(tn_quat q, tn_euler_order order,
                             const double ref[3], double a[3]) {
  if (!order_valid(order))
    order = TN_EULER_XYZ;
  const int *ax = order_axes[order];
  double r[3];
  if (euler_solve(q, ax, ref[0], r)) {
    a[0] = ref[0];
    a[1] = near_2pi(r[1], ref[1]);
    a[2] = near_2pi(r[2], ref[2]);
    return;
  }
  /* The only other family of triples for the same rotation is
   * (a + pi, pi - b, c + pi): Ri(pi) Rj(pi - b) Rk(pi) = Rj(b). */
  double b1[3], b2[3];
  for (int i = 0; i < 3; i++)
    b1[i] = near_2pi(r[i], ref[i]);
  b2[0] = near_2pi(r[0] + TN_PI, ref[0]);
  b2[1] = near_2pi(TN_PI - r[1], ref[1]);
  b2[2] = near_2pi(r[2] + TN_PI, ref[2]);
  const double *best = dist2(b2, ref) < dist2(b1, ref) ? b2 : b1;
  for (int i = 0; i < 3; i++)
    a[i] = best[i];
}

void tn_unwrap_angles(double *a, int n, int stride) {
  if (!a || n < 2)
    return;
  for (int i = 1; i < n; i++) {
    double prev = a[(size_t)(i - 1) * (size_t)stride];
    double *cur = &a[(size_t)i * (size_t)stride];
    *cur = near_2pi(*cur, prev);
  }
}

double tn_wrap_pi(double a) {
  if (!isfinite(a))
    return a;
  if (a > -TN_PI && a <= TN_PI)
    return a;
  return a - TWO_PI * ceil((a - TN_PI) / TWO_PI);
}
