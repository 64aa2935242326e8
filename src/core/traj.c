/* The joint trajectory type. Kept deliberately small: no editing here, that
 * belongs to motion/; no timing, that belongs to the streamer. */
#include "core/traj.h"

#include "core/alloc.h"
#include "core/err.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int tn_traj_new(tn_traj **out, int n_joints, int n_frames, double period_s,
                const char *const *names) {
  *out = NULL;
  if (n_joints < 1 || n_joints > TN_TRAJ_MAX_JOINTS || n_frames < 0 ||
      n_frames > TN_TRAJ_MAX_FRAMES || !(period_s > 0) || !isfinite(period_s))
    return TN_EINVAL;
  size_t n;
  if (tn_mul_size((size_t)n_joints, (size_t)n_frames, &n) != 0)
    return TN_EOVERFLOW;
  tn_traj *t = tn_calloc(1, sizeof *t);
  if (!t)
    return TN_ENOMEM;
  t->n_joints = n_joints;
  t->n_frames = n_frames;
  t->period_s = period_s;
  t->names = tn_calloc((size_t)n_joints, sizeof *t->names);
  t->pos = tn_calloc(n ? n : 1, sizeof *t->pos);
  if (!t->names || !t->pos)
    goto nomem;
  for (int j = 0; j < n_joints; j++) {
    char buf[32];
    const char *nm = names ? names[j] : NULL;
    if (!nm) {
      snprintf(buf, sizeof buf, "j%d", j);
      nm = buf;
    }
    t->names[j] = tn_strdup(nm);
    if (!t->names[j])
      goto nomem;
  }
  *out = t;
  return 0;
nomem:
  tn_traj_free(t);
  return TN_ENOMEM;
}

void tn_traj_free(tn_traj *t) {
  if (!t)
    return;
  if (t->names)
    for (int j = 0; j < t->n_joints; j++)
      tn_free(t->names[j]);
  tn_free(t->names);
  tn_free(t->pos);
  tn_free(t->vel);
  tn_free(t);
}

int tn_traj_alloc_vel(tn_traj *t) {
  if (t->vel)
    return 0;
  size_t n = (size_t)t->n_joints * (size_t)t->n_frames;
  t->vel = tn_calloc(n ? n : 1, sizeof *t->vel);
  return t->vel ? 0 : TN_ENOMEM;
}

int tn_traj_find(const tn_traj *t, const char *name) {
  for (int j = 0; j < t->n_joints; j++)
    if (strcmp(t->names[j], name) == 0)
      return j;
  return TN_ENOENT;
}

double tn_traj_duration(const tn_traj *t) {
  return t->n_frames < 2 ? 0.0 : (t->n_frames - 1) * t->period_s;
}

void tn_traj_sample(const tn_traj *t, double t_s, double *out) {
  int nj = t->n_joints;
  if (t->n_frames == 0) {
    memset(out, 0, sizeof *out * (size_t)nj);
    return;
  }
  double x = t_s / t->period_s;
  if (!(x > 0)) /* also catches NaN */
    x = 0;
  int f = (int)floor(x);
  if (f >= t->n_frames - 1) {
    memcpy(out, t->pos + (size_t)(t->n_frames - 1) * (size_t)nj,
           sizeof *out * (size_t)nj);
    return;
  }
  double a = x - f;
  const double *p0 = t->pos + (size_t)f * (size_t)nj;
  const double *p1 = p0 + nj;
  for (int j = 0; j < nj; j++)
    out[j] = p0[j] + a * (p1[j] - p0[j]);
}

int tn_traj_write_csv(const tn_traj *t, FILE *f) {
  fputs("time", f);
  for (int j = 0; j < t->n_joints; j++)
    fprintf(f, ",%s", t->names[j]);
  fputc('\n', f);
  for (int i = 0; i < t->n_frames; i++) {
    fprintf(f, "%.6f", i * t->period_s);
    for (int j = 0; j < t->n_joints; j++)
      fprintf(f, ",%.4f", tn_traj_get(t, i, j) * (180.0 / M_PI));
    fputc('\n', f);
  }
  return ferror(f) ? TN_EIO : 0;
}
