/* Blending two clips, DTW time alignment, transitions and loops with floor-
 * plane root alignment, and clean-up (floor contact, spikes). It does not
 * retime or filter clips beyond what alignment needs (edit.c, filter.c) and
 * does not build motion graphs. */
#include "motion/blend.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/fk.h"

#include <ctype.h>
#include <math.h>
#include <string.h>

static int same_skeleton(const tn_skeleton *a, const tn_skeleton *b) {
  if (a->n_joints != b->n_joints)
    return 0;
  for (int j = 0; j < a->n_joints; j++)
    if (strcmp(a->joints[j].name, b->joints[j].name) ||
        a->joints[j].parent != b->joints[j].parent)
      return 0;
  return 1;
}

static int valid(const tn_clip *c) {
  return c && c->skel && c->n_frames >= 1;
}

/* ---- DTW ----------------------------------------------------------------------- */

void tn_dtw_opts_init(tn_dtw_opts *o) {
  memset(o, 0, sizeof *o);
  o->metric = TN_DTW_POSITIONS;
}

/* Per-frame features: root-relative world positions (n_joints per frame), or
 * NULL for the rotation metric (which reads the clip directly). */
static int features(const tn_clip *c, tn_vec3 **out) {
  size_t cnt;
  *out = NULL;
  if (tn_mul_size((size_t)c->n_frames, (size_t)c->skel->n_joints, &cnt))
    return TN_EOVERFLOW;
  tn_vec3 *p = tn_calloc(cnt, sizeof *p);
  if (!p)
    return TN_ENOMEM;
  int err = tn_fk_frames(c, 0, c->n_frames, NULL, p);
  if (err) {
    tn_free(p);
    return err;
  }
  int nj = c->skel->n_joints;
  for (int f = 0; f < c->n_frames; f++) {
    tn_vec3 *row = p + (size_t)f * nj, r = row[0];
    for (int j = 0; j < nj; j++)
      row[j] = tn_v3_sub(row[j], r);
  }
  *out = p;
  return 0;
}

typedef struct dtw_ctx {
  const tn_clip *a, *b;
  const tn_vec3 *fa, *fb;
  int nj;
} dtw_ctx;

static double local_cost(const dtw_ctx *x, int i, int j) {
  double s = 0;
  int nj = x->nj;
  if (x->fa) {
    const tn_vec3 *p = x->fa + (size_t)i * nj, *q = x->fb + (size_t)j * nj;
    for (int k = 0; k < nj; k++) {
      tn_vec3 d = tn_v3_sub(p[k], q[k]);
      s += tn_v3_dot(d, d);
    }
  } else {
    const tn_quat *p = tn_clip_rot(x->a, i), *q = tn_clip_rot(x->b, j);
    const tn_joint *jt = x->a->skel->joints;
    for (int k = 0; k < nj; k++) {
      if (!jt[k].has_rot)
        continue;
      double d = tn_q_dot(p[k], q[k]);
      s += 1 - d * d;
    }
  }
  return s;
}

int tn_dtw_align(const tn_clip *a, const tn_clip *b, const tn_dtw_opts *o,
                 double *b_frame, double *cost) {
  if (!valid(a) || !valid(b) || !b_frame || !same_skeleton(a->skel, b->skel))
    return TN_EINVAL;
  tn_dtw_opts def;
  if (!o) {
    tn_dtw_opts_init(&def);
    o = &def;
  }
  if (o->band < 0 ||
      (o->metric != TN_DTW_POSITIONS && o->metric != TN_DTW_ROTATIONS))
    return TN_EINVAL;
  int n = a->n_frames, m = b->n_frames;
  double slope = n > 1 ? (double)(m - 1) / (double)(n - 1) : 0;
  /* The band must be wider than b's advance per a frame, or consecutive
   * rows would not overlap and no path would exist. */
  long r = o->band ? o->band : (long)ceil(0.1 * (n > m ? n : m));
  long rmin = (long)ceil(slope) + 2;
  if (r < rmin)
    r = rmin;
  if (n == 1)
    r = m; /* one frame of a pairs with all of b */
  if (r > m)
    r = m;
  size_t width = (size_t)(2 * r + 1), cells;
  if (tn_mul_size((size_t)n, width, &cells))
    return TN_EOVERFLOW;
  size_t max_cells = o->max_cells ? o->max_cells : (size_t)1 << 26;
  if (cells > max_cells)
    return TN_ELIMIT;
  double *acc = tn_calloc(cells, sizeof *acc);
  unsigned char *dir = tn_calloc(cells, 1);
  long *lo = tn_calloc((size_t)n, sizeof *lo);
  tn_vec3 *fa = NULL, *fb = NULL;
  int err = 0;
  if (!acc || !dir || !lo) {
    err = TN_ENOMEM;
    goto done;
  }
  if (o->metric == TN_DTW_POSITIONS &&
      ((err = features(a, &fa)) || (err = features(b, &fb))))
    goto done;
  dtw_ctx x = {a, b, fa, fb, a->skel->n_joints};
  for (int i = 0; i < n; i++) {
    long c = lround((double)i * slope);
    lo[i] = c - r < 0 ? 0 : c - r;
  }
  /* acc[i][j - lo[i]] = cost(i, j) + min(diagonal, from above, from the
   * left); dir records which (0, 1, 2) for the backtrack. */
  const double inf = HUGE_VAL;
  for (int i = 0; i < n; i++) {
    long l = lo[i], h = l + (long)width - 1;
    if (h > m - 1)
      h = m - 1;
    double *row = acc + (size_t)i * width;
    unsigned char *drow = dir + (size_t)i * width;
    for (long k = 0; k < (long)width; k++)
      row[k] = inf;
    for (long j = l; j <= h; j++) {
      double best = inf;
      unsigned char d = 0;
      if (i == 0 && j == 0) {
        best = 0;
      } else {
        if (i > 0) {
          const double *pr = acc + (size_t)(i - 1) * width;
          long pl = lo[i - 1];
          if (j - 1 >= pl && j - 1 < pl + (long)width && pr[j - 1 - pl] < best) {
            best = pr[j - 1 - pl];
            d = 0;
          }
          if (j >= pl && j < pl + (long)width && pr[j - pl] < best) {
            best = pr[j - pl];
            d = 1;
          }
        }
        if (j > l && row[j - 1 - l] < best) {
          best = row[j - 1 - l];
          d = 2;
        }
      }
      if (best < inf) {
        row[j - l] = best + local_cost(&x, i, (int)j);
        drow[j - l] = d;
      }
    }
  }
  long jl = m - 1 - lo[n - 1];
  if (jl < 0 || jl >= (long)width || !(acc[(size_t)(n - 1) * width + jl] < inf)) {
    err = TN_ERANGE;
    goto done;
  }
  if (cost)
    *cost = acc[(size_t)(n - 1) * width + jl];
  /* Walk back, summing the b frames each a frame is paired with. */
  for (int i = 0; i < n; i++)
    b_frame[i] = 0;
  int i = n - 1, cnt = 0;
  long j = m - 1;
  double sum = 0;
  for (;;) {
    sum += (double)j;
    cnt++;
    if (i == 0 && j == 0)
      break;
    unsigned char d = dir[(size_t)i * width + (size_t)(j - lo[i])];
    if (d == 2) {
      j--;
      continue;
    }
    b_frame[i] = sum / cnt;
    sum = 0;
    cnt = 0;
    i--;
    if (d == 0)
      j--;
  }
  b_frame[0] = sum / cnt;
done:
  tn_free(acc);
  tn_free(dir);
  tn_free(lo);
  tn_free(fa);
  tn_free(fb);
  return err;
}

/* ---- blending -------------------------------------------------------------------- */

void tn_blend_opts_init(tn_blend_opts *o) {
  memset(o, 0, sizeof *o);
  tn_dtw_opts_init(&o->dtw);
}

static void mix_pose(const tn_skeleton *s, const tn_quat *ra, const tn_vec3 *pa,
                     const tn_quat *rb, const tn_vec3 *pb, double w,
                     tn_quat *ro, tn_vec3 *po) {
  for (int j = 0; j < s->n_joints; j++) {
    const tn_joint *jt = &s->joints[j];
    if (w == 0) {
      ro[j] = ra[j];
      po[j] = pa[j];
      continue;
    }
    ro[j] = !jt->has_rot ? ra[j] : w == 1 ? rb[j] : tn_q_slerp(ra[j], rb[j], w);
    po[j] = !jt->has_pos ? pa[j] : w == 1 ? pb[j] : tn_v3_lerp(pa[j], pb[j], w);
  }
}

int tn_blend_clips(const tn_clip *a, const tn_clip *b, double weight,
                   const double *weights, const tn_blend_opts *o,
                   tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!valid(a) || !valid(b) || !same_skeleton(a->skel, b->skel) ||
      (!weights && !isfinite(weight)))
    return TN_EINVAL;
  int n = a->n_frames, nj = a->skel->n_joints, err;
  double *bf = NULL;
  tn_quat *rb = tn_calloc((size_t)nj, sizeof *rb);
  tn_vec3 *pb = tn_calloc((size_t)nj, sizeof *pb);
  if (!rb || !pb) {
    err = TN_ENOMEM;
    goto done;
  }
  if (o && o->align) {
    bf = tn_calloc((size_t)n, sizeof *bf);
    if (!bf) {
      err = TN_ENOMEM;
      goto done;
    }
    if ((err = tn_dtw_align(a, b, &o->dtw, bf, NULL)))
      goto done;
  }
  if ((err = tn_clip_copy(a, out)))
    goto done;
  for (int f = 0; f < n; f++) {
    double w = weights ? weights[f] : weight;
    if (!isfinite(w)) {
      err = TN_EINVAL;
      break;
    }
    if (w == 0)
      continue;
    double u = bf ? bf[f] : (double)f * a->frame_time_s / b->frame_time_s;
    const tn_quat *qb = rb;
    const tn_vec3 *vb = pb;
    double fu = nearbyint(u);
    /* On a frame of b (to rounding), take it as stored: sampling at
     * 2.9999999999999996 would slerp by a last-bit fraction. */
    if (fabs(u - fu) < 1e-9 && fu < (double)b->n_frames) {
      qb = tn_clip_rot(b, (int)fu);
      vb = tn_clip_pos(b, (int)fu);
    } else {
      tn_clip_sample(b, u * b->frame_time_s, rb, pb);
    }
    mix_pose(a->skel, tn_clip_rot(a, f), tn_clip_pos(a, f), qb, vb, w,
             tn_clip_rot(*out, f), tn_clip_pos(*out, f));
  }
  if (err) {
    tn_clip_free(*out);
    *out = NULL;
  }
done:
  tn_free(rb);
  tn_free(pb);
  tn_free(bf);
  return err;
}

/* ---- transitions -------------------------------------------------------------------- */

double tn_blend_heading(tn_quat q) {
  tn_vec3 f = tn_q_rotate(q, tn_v3(0, 0, 1));
  if (f.x * f.x + f.z * f.z > 1e-12)
    return atan2(f.x, f.z);
  tn_vec3 x = tn_q_rotate(q, tn_v3(1, 0, 0));
  return tn_wrap_pi(atan2(x.x, x.z) - 0.5 * TN_PI);
}

/* Rotate frames [f0, f1) of c (in place) about +Y by yaw and move them in
 * the floor plane so that frame `anchor`'s root lands on `target` (x, z). */
static void align_root(tn_clip *c, int f0, int f1, int anchor, double yaw,
                       tn_vec3 target) {
  tn_quat r = tn_q_axis_angle(tn_v3(0, 1, 0), yaw);
  tn_vec3 p0 = tn_clip_pos(c, anchor)[0];
  for (int f = f0; f < f1; f++) {
    tn_quat *q = &tn_clip_rot(c, f)[0];
    tn_vec3 *p = &tn_clip_pos(c, f)[0];
    if (c->skel->joints[0].has_rot)
      *q = tn_q_normalize(tn_q_mul(r, *q));
    tn_vec3 d = tn_q_rotate(r, tn_v3_sub(*p, p0));
    *p = tn_v3(target.x + d.x, p->y, target.z + d.z);
  }
}

static double smoothstep(double t) { return t * t * (3 - 2 * t); }

static int blend_frames(const tn_clip *c, double blend_s) {
  double k = nearbyint(blend_s / c->frame_time_s);
  if (!(k >= 1))
    k = 1;
  return k > (double)TN_CLIP_MAX_FRAMES ? TN_CLIP_MAX_FRAMES : (int)k;
}

int tn_blend_append(const tn_clip *a, const tn_clip *b, double blend_s,
                    tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!valid(a) || !valid(b) || !same_skeleton(a->skel, b->skel) ||
      !isfinite(blend_s) || blend_s < 0)
    return TN_EINVAL;
  tn_clip *bb = NULL;
  int err = fabs(b->frame_time_s - a->frame_time_s) > 1e-9 * a->frame_time_s
                ? tn_clip_resample(b, a->frame_time_s, &bb)
                : tn_clip_copy(b, &bb);
  if (err)
    return err;
  int k = blend_frames(a, blend_s), na = a->n_frames, nb = bb->n_frames;
  if (k > na || k > nb) {
    tn_clip_free(bb);
    return TN_ERANGE;
  }
  int fa = na - k;
  tn_quat qa = tn_clip_rot(a, fa)[0], qb = tn_clip_rot(bb, 0)[0];
  align_root(bb, 0, nb, 0, tn_blend_heading(qa) - tn_blend_heading(qb),
             tn_clip_pos(a, fa)[0]);
  tn_skeleton *s;
  if ((err = tn_skeleton_copy(a->skel, &s)) ||
      (err = tn_clip_new(out, s, na + nb - k, a->frame_time_s))) {
    tn_clip_free(bb);
    return err;
  }
  size_t nj = (size_t)a->skel->n_joints;
  memcpy((*out)->rot, a->rot, (size_t)fa * nj * sizeof *a->rot);
  memcpy((*out)->pos, a->pos, (size_t)fa * nj * sizeof *a->pos);
  for (int i = 0; i < k; i++) {
    double w = smoothstep((double)(i + 1) / (double)(k + 1));
    mix_pose(a->skel, tn_clip_rot(a, fa + i), tn_clip_pos(a, fa + i),
             tn_clip_rot(bb, i), tn_clip_pos(bb, i), w,
             tn_clip_rot(*out, fa + i), tn_clip_pos(*out, fa + i));
  }
  memcpy(tn_clip_rot(*out, na), tn_clip_rot(bb, k),
         (size_t)(nb - k) * nj * sizeof *a->rot);
  memcpy(tn_clip_pos(*out, na), tn_clip_pos(bb, k),
         (size_t)(nb - k) * nj * sizeof *a->pos);
  tn_clip_free(bb);
  return 0;
}

int tn_blend_loop(const tn_clip *c, double blend_s, tn_clip **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!valid(c) || !isfinite(blend_s) || blend_s < 0)
    return TN_EINVAL;
  int n = c->n_frames, k = blend_frames(c, blend_s);
  if (k > n / 2)
    return TN_ERANGE;
  tn_clip *t;
  int err = tn_clip_copy(c, &t);
  if (err)
    return err;
  /* The tail, placed so that its first frame stands where frame 0 does. */
  int ft = n - k;
  align_root(t, ft, n, ft,
             tn_blend_heading(c->rot[0]) -
                 tn_blend_heading(tn_clip_rot(c, ft)[0]),
             c->pos[0]);
  err = tn_clip_slice(c, 0, n - k, out);
  if (err) {
    tn_clip_free(t);
    return err;
  }
  for (int i = 0; i < k; i++) {
    double w = smoothstep((double)(i + 1) / (double)(k + 1));
    mix_pose(c->skel, tn_clip_rot(t, ft + i), tn_clip_pos(t, ft + i),
             tn_clip_rot(c, i), tn_clip_pos(c, i), w, tn_clip_rot(*out, i),
             tn_clip_pos(*out, i));
  }
  tn_clip_free(t);
  return 0;
}

/* ---- clean-up ------------------------------------------------------------------------ */

static int name_has(const char *name, const char *word) {
  size_t n = strlen(name), w = strlen(word);
  for (size_t i = 0; i + w <= n; i++) {
    size_t k = 0;
    while (k < w && tolower((unsigned char)name[i + k]) == word[k])
      k++;
    if (k == w)
      return 1;
  }
  return 0;
}

int tn_clean_floor(const tn_clip *c, double floor_y, tn_clip **out,
                   int *n_fixed) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (n_fixed)
    *n_fixed = 0;
  if (!valid(c) || !isfinite(floor_y) || !c->skel->joints[0].has_pos)
    return TN_EINVAL;
  const tn_skeleton *s = c->skel;
  int nj = s->n_joints, n_contact = 0, err;
  unsigned char *contact = tn_calloc((size_t)nj, 1);
  tn_vec3 *wp = tn_calloc((size_t)nj, sizeof *wp);
  if (!contact || !wp) {
    err = TN_ENOMEM;
    goto done;
  }
  for (int j = 0; j < nj; j++) {
    const char *nm = s->joints[j].name;
    contact[j] = s->joints[j].end_site || name_has(nm, "foot") ||
                 name_has(nm, "toe") || name_has(nm, "ankle");
    n_contact += contact[j];
  }
  if (!n_contact)
    memset(contact, 1, (size_t)nj);
  if ((err = tn_clip_copy(c, out)))
    goto done;
  int fixed = 0;
  for (int f = 0; f < c->n_frames; f++) {
    tn_fk_pose(s, tn_clip_rot(c, f), tn_clip_pos(c, f), NULL, wp);
    double low = HUGE_VAL;
    for (int j = 0; j < nj; j++)
      if (contact[j] && wp[j].y < low)
        low = wp[j].y;
    if (low < floor_y) {
      tn_clip_pos(*out, f)[0].y += floor_y - low;
      fixed++;
    }
  }
  if (n_fixed)
    *n_fixed = fixed;
done:
  tn_free(contact);
  tn_free(wp);
  return err;
}

void tn_despike_opts_init(tn_despike_opts *o) {
  o->angle_rad = 15 * TN_DEG;
  o->dist_m = 0.05;
  o->ratio = 2;
}

int tn_clean_despike(const tn_clip *c, const tn_despike_opts *o,
                     tn_clip **out, int *n_fixed) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (n_fixed)
    *n_fixed = 0;
  tn_despike_opts def;
  if (!o) {
    tn_despike_opts_init(&def);
    o = &def;
  }
  if (!valid(c) || !(o->angle_rad >= 0) || !(o->dist_m >= 0) ||
      !(o->ratio >= 0))
    return TN_EINVAL;
  int err = tn_clip_copy(c, out);
  if (err)
    return err;
  const tn_skeleton *s = c->skel;
  int fixed = 0;
  for (int f = 1; f + 1 < c->n_frames; f++) {
    const tn_quat *r0 = tn_clip_rot(c, f - 1), *r1 = tn_clip_rot(c, f),
                  *r2 = tn_clip_rot(c, f + 1);
    const tn_vec3 *p0 = tn_clip_pos(c, f - 1), *p1 = tn_clip_pos(c, f),
                  *p2 = tn_clip_pos(c, f + 1);
    for (int j = 0; j < s->n_joints; j++) {
      if (s->joints[j].has_rot) {
        tn_quat mid = tn_q_slerp(r0[j], r2[j], 0.5);
        double dev = tn_q_angle_between(r1[j], mid);
        if (dev > o->angle_rad && dev > o->ratio * tn_q_angle_between(r0[j], r2[j])) {
          tn_clip_rot(*out, f)[j] = mid;
          fixed++;
        }
      }
      if (s->joints[j].has_pos) {
        tn_vec3 mid = tn_v3_lerp(p0[j], p2[j], 0.5);
        double dev = tn_v3_len(tn_v3_sub(p1[j], mid));
        if (dev > o->dist_m && dev > o->ratio * tn_v3_len(tn_v3_sub(p2[j], p0[j]))) {
          tn_clip_pos(*out, f)[j] = mid;
          fixed++;
        }
      }
    }
  }
  if (n_fixed)
    *n_fixed = fixed;
  return 0;
}
