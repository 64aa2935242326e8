/* 3-D math for motion data: vectors, unit quaternions, 3x3 and 4x4 matrices,
 * Euler angles in all six orders. Conventions (ARCHITECTURE.md): right-handed,
 * Y up; quaternions are unit Hamilton quaternions stored (w, x, y, z) and act
 * as active rotations of column vectors; matrices are row-major, M * v.
 * An Euler order names the axes in the sequence they are written in a BVH
 * CHANNELS line: TN_EULER_ZXY with angles a[0..2] means
 * R = Rz(a[0]) * Rx(a[1]) * Ry(a[2]). Angles are radians.
 * Everything here is pure and thread-safe. Small hot functions are inline. */
#ifndef TN_MOTION_MATH_H
#define TN_MOTION_MATH_H

#include <math.h>

typedef struct tn_vec3 {
  double x, y, z;
} tn_vec3;

typedef struct tn_quat {
  double w, x, y, z;
} tn_quat;

typedef struct tn_mat3 {
  double m[3][3]; /* row-major: m[row][col] */
} tn_mat3;

typedef struct tn_mat4 {
  double m[4][4];
} tn_mat4;

typedef enum tn_euler_order {
  TN_EULER_XYZ,
  TN_EULER_XZY,
  TN_EULER_YXZ,
  TN_EULER_YZX,
  TN_EULER_ZXY,
  TN_EULER_ZYX,
} tn_euler_order;
#define TN_EULER_ORDER_COUNT 6

#define TN_PI 3.14159265358979323846
#define TN_DEG (TN_PI / 180.0)

/* ---- vec3 ---------------------------------------------------------------- */
static inline tn_vec3 tn_v3(double x, double y, double z) {
  tn_vec3 v = {x, y, z};
  return v;
}
static inline tn_vec3 tn_v3_add(tn_vec3 a, tn_vec3 b) {
  return tn_v3(a.x + b.x, a.y + b.y, a.z + b.z);
}
static inline tn_vec3 tn_v3_sub(tn_vec3 a, tn_vec3 b) {
  return tn_v3(a.x - b.x, a.y - b.y, a.z - b.z);
}
static inline tn_vec3 tn_v3_scale(tn_vec3 a, double s) {
  return tn_v3(a.x * s, a.y * s, a.z * s);
}
static inline double tn_v3_dot(tn_vec3 a, tn_vec3 b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
static inline tn_vec3 tn_v3_cross(tn_vec3 a, tn_vec3 b) {
  return tn_v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z,
               a.x * b.y - a.y * b.x);
}
static inline double tn_v3_len(tn_vec3 a) { return sqrt(tn_v3_dot(a, a)); }
/* a / |a|; the zero vector stays zero. */
static inline tn_vec3 tn_v3_normalize(tn_vec3 a) {
  double l = tn_v3_len(a);
  return l > 0 ? tn_v3_scale(a, 1.0 / l) : a;
}
static inline tn_vec3 tn_v3_lerp(tn_vec3 a, tn_vec3 b, double t) {
  return tn_v3(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t,
               a.z + (b.z - a.z) * t);
}

/* ---- quaternions ---------------------------------------------------------- */
static inline tn_quat tn_q(double w, double x, double y, double z) {
  tn_quat q = {w, x, y, z};
  return q;
}
static inline tn_quat tn_q_identity(void) { return tn_q(1, 0, 0, 0); }
/* Hamilton product a * b (apply b first, then a). */
static inline tn_quat tn_q_mul(tn_quat a, tn_quat b) {
  return tn_q(a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
              a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
              a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
              a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w);
}
static inline tn_quat tn_q_conj(tn_quat q) { return tn_q(q.w, -q.x, -q.y, -q.z); }
static inline double tn_q_dot(tn_quat a, tn_quat b) {
  return a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z;
}
static inline tn_quat tn_q_neg(tn_quat q) { return tn_q(-q.w, -q.x, -q.y, -q.z); }
/* q / |q|; a zero quaternion becomes the identity. */
static inline tn_quat tn_q_normalize(tn_quat q) {
  double n = sqrt(tn_q_dot(q, q));
  if (!(n > 0))
    return tn_q_identity();
  double s = 1.0 / n;
  return tn_q(q.w * s, q.x * s, q.y * s, q.z * s);
}
/* Rotate v by unit q (q v q*), in the cheap form v + 2w(u x v) + 2u x (u x v). */
static inline tn_vec3 tn_q_rotate(tn_quat q, tn_vec3 v) {
  tn_vec3 u = tn_v3(q.x, q.y, q.z);
  tn_vec3 t = tn_v3_scale(tn_v3_cross(u, v), 2.0);
  return tn_v3_add(tn_v3_add(v, tn_v3_scale(t, q.w)), tn_v3_cross(u, t));
}
/* Rotation by `angle` radians about unit `axis`. */
static inline tn_quat tn_q_axis_angle(tn_vec3 axis, double angle) {
  double s = sin(0.5 * angle);
  return tn_q(cos(0.5 * angle), axis.x * s, axis.y * s, axis.z * s);
}

/* The rotation angle of unit q in [0, pi] (shortest, sign-independent). */
double tn_q_angle(tn_quat q);
/* Angle in [0, pi] between the rotations a and b. */
double tn_q_angle_between(tn_quat a, tn_quat b);
/* Shortest-path spherical interpolation: t=0 gives a, t=1 gives b (or -b),
 * always along the shorter arc; falls back to normalised lerp when a and b
 * are nearly equal. */
tn_quat tn_q_slerp(tn_quat a, tn_quat b, double t);
/* Unit quaternion <-> rotation vector (axis * angle). log returns the
 * rotation vector of the shorter rotation (angle in [0, pi]); exp is its
 * inverse. Small angles use series expansions (no division by zero). */
tn_vec3 tn_q_log(tn_quat q);
tn_quat tn_q_exp(tn_vec3 rotvec);
/* The smallest rotation that takes unit vector `from` onto unit vector `to`
 * (for opposite vectors, a half turn about some axis perpendicular to from). */
tn_quat tn_q_from_to(tn_vec3 from, tn_vec3 to);
/* Swing-twist decomposition about unit axis: q = swing * twist, where twist is
 * a rotation about `axis` and swing is a rotation about an axis perpendicular
 * to it. Either output may be NULL. Returns the twist angle in (-pi, pi]
 * (signed about `axis`). When q is (nearly) a half turn about an axis
 * perpendicular to `axis`, the twist is taken as the identity. */
double tn_q_swing_twist(tn_quat q, tn_vec3 axis, tn_quat *swing, tn_quat *twist);

/* ---- matrices ------------------------------------------------------------- */
tn_mat3 tn_m3_identity(void);
tn_mat3 tn_m3_mul(const tn_mat3 *a, const tn_mat3 *b);
tn_vec3 tn_m3_apply(const tn_mat3 *m, tn_vec3 v);
tn_mat3 tn_m3_transpose(const tn_mat3 *m);
/* Rotation matrix of unit q, and the unit quaternion of a rotation matrix
 * (Shepperd's method: numerically stable for every rotation; w >= 0). */
tn_mat3 tn_m3_from_quat(tn_quat q);
tn_quat tn_quat_from_m3(const tn_mat3 *m);
tn_mat4 tn_m4_identity(void);
/* Rigid transform: rotation q then translation t. */
tn_mat4 tn_m4_from_rt(tn_quat q, tn_vec3 t);
tn_mat4 tn_m4_mul(const tn_mat4 *a, const tn_mat4 *b);
tn_vec3 tn_m4_apply_point(const tn_mat4 *m, tn_vec3 p);

/* ---- Euler angles --------------------------------------------------------- */
/* The order's axes: axes[i] is 0 (X), 1 (Y) or 2 (Z) for the i-th angle. */
void tn_euler_axes(tn_euler_order order, int axes[3]);
/* "XYZ", "ZXY", ... */
const char *tn_euler_order_name(tn_euler_order order);
/* Parse "XYZ"/"zxy" (case-insensitive); returns the order or TN_EINVAL. */
int tn_euler_order_parse(const char *s);
/* Order from three axis indices (0,1,2 permutation); TN_EINVAL if not one. */
int tn_euler_order_from_axes(const int axes[3]);

/* R = R_axes[0](a[0]) * R_axes[1](a[1]) * R_axes[2](a[2]). */
tn_quat tn_quat_from_euler(const double a[3], tn_euler_order order);
/* Inverse of tn_quat_from_euler with the middle angle in [-pi/2, pi/2] and the
 * others in (-pi, pi]. Near gimbal lock (|middle| within ~1e-7 rad of pi/2)
 * the first angle is set to 0 and the third absorbs the whole rotation about
 * the locked axis, so the result still reproduces q exactly. */
void tn_euler_from_quat(tn_quat q, tn_euler_order order, double a[3]);
/* Like tn_euler_from_quat, but of all the Euler triples that give q (both
 * branches, any multiple of 2 pi per angle), return the one closest to `ref`
 * (sum of squared differences). For unwrapping a sequence frame by frame: pass
 * the previous frame's angles as ref. Near gimbal lock, the split between the
 * first and third angles keeps the first angle at ref's value. */
void tn_euler_from_quat_near(tn_quat q, tn_euler_order order,
                             const double ref[3], double a[3]);
/* Unwrap an angle sequence in place: add multiples of 2 pi to each value so
 * consecutive values differ by at most pi. stride is in doubles. */
void tn_unwrap_angles(double *a, int n, int stride);
/* Wrap an angle to (-pi, pi]. */
double tn_wrap_pi(double a);

#endif
