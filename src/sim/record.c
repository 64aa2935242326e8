/* The in-memory recording of channel positions and its CSV writer (see
 * record.h). Rows are appended to one growing array; a run of minutes at
 * 100 Hz over a few dozen channels is a few megabytes. */
#include "sim/record.h"

#include "core/alloc.h"
#include "core/err.h"

#include <math.h>
#include <string.h>

struct tn_sim_record {
  int n_cols;
  char **names;
  tn_sim_calib *calib;
  double *rows; /* n_rows * (1 + n_cols): time then values */
  size_t n_rows, cap_rows;
};

void tn_sim_record_free(tn_sim_record *r) {
  if (!r)
    return;
  for (int i = 0; r->names && i < r->n_cols; i++)
    tn_free(r->names[i]);
  tn_free(r->names);
  tn_free(r->calib);
  tn_free(r->rows);
  tn_free(r);
}

int tn_sim_record_new(tn_sim_record **out, int n_cols,
                      const char *const *names, const tn_sim_calib *calib) {
  *out = NULL;
  if (n_cols < 0 || n_cols > 65536 || (n_cols > 0 && !names))
    return TN_EINVAL;
  tn_sim_record *r = tn_calloc(1, sizeof *r);
  if (!r)
    return TN_ENOMEM;
  r->n_cols = n_cols;
  r->names = tn_calloc((size_t)n_cols + 1, sizeof *r->names);
  r->calib = tn_calloc((size_t)n_cols + 1, sizeof *r->calib);
  if (!r->names || !r->calib) {
    tn_sim_record_free(r);
    return TN_ENOMEM;
  }
  for (int i = 0; i < n_cols; i++) {
    r->names[i] = tn_strdup(names[i] ? names[i] : "");
    if (!r->names[i]) {
      tn_sim_record_free(r);
      return TN_ENOMEM;
    }
    if (calib)
      r->calib[i] = calib[i];
  }
  *out = r;
  return 0;
}

int tn_sim_record_add(tn_sim_record *r, double t_s, const double *raw) {
  if (r->n_rows >= TN_SIM_RECORD_MAX_ROWS)
    return TN_ELIMIT;
  size_t w = (size_t)r->n_cols + 1;
  if (r->n_rows == r->cap_rows) {
    size_t cap = r->cap_rows ? r->cap_rows * 2 : 1024;
    size_t elems;
    if (tn_mul_size(cap, w, &elems) != 0)
      return TN_ENOMEM;
    double *nr = tn_reallocarray(r->rows, elems, sizeof *nr);
    if (!nr)
      return TN_ENOMEM;
    r->rows = nr;
    r->cap_rows = cap;
  }
  double *row = r->rows + r->n_rows * w;
  row[0] = t_s;
  memcpy(row + 1, raw, (size_t)r->n_cols * sizeof *raw);
  r->n_rows++;
  return 0;
}

int tn_sim_record_set_calib(tn_sim_record *r, int col, tn_sim_calib c) {
  if (col < 0 || col >= r->n_cols)
    return TN_EINVAL;
  r->calib[col] = c;
  return 0;
}

int tn_sim_record_set_name(tn_sim_record *r, int col, const char *name) {
  if (col < 0 || col >= r->n_cols || !name)
    return TN_EINVAL;
  char *n = tn_strdup(name);
  if (!n)
    return TN_ENOMEM;
  tn_free(r->names[col]);
  r->names[col] = n;
  return 0;
}

int tn_sim_record_n_rows(const tn_sim_record *r) { return (int)r->n_rows; }

int tn_sim_record_write_csv(const tn_sim_record *r, FILE *f) {
  fputs("time", f);
  for (int i = 0; i < r->n_cols; i++)
    if (r->names[i][0])
      fprintf(f, ",%s", r->names[i]);
  fputc('\n', f);
  size_t w = (size_t)r->n_cols + 1;
  for (size_t k = 0; k < r->n_rows; k++) {
    const double *row = r->rows + k * w;
    fprintf(f, "%.6f", row[0]);
    for (int i = 0; i < r->n_cols; i++) {
      const tn_sim_calib *c = &r->calib[i];
      if (!r->names[i][0])
        continue;
      double v = row[1 + i];
      double q = 0.005;
      if (c->units_per_deg != 0) {
        v = (v - c->zero) / c->units_per_deg;
        q = 0.0005;
      }
      /* No "-0.000": what rounds to zero prints as zero. */
      if (fabs(v) < q)
        v = 0;
      fprintf(f, c->units_per_deg != 0 ? ",%.3f" : ",%.2f", v);
    }
    fputc('\n', f);
  }
  return ferror(f) ? TN_EIO : 0;
}
