/* Reader options, loading and saving shared by the BVH subcommands. It only
 * maps command-line words onto tn_bvh_read_opts and prints what the reader
 * and writer reported; parsing and formatting are motion/bvh.c's. */
#include "cli/cli_bvh.h"

#include "cli/cli.h"
#include "core/err.h"

#include <math.h>
#include <string.h>
#include <unistd.h>

typedef struct unit_def {
  const char *name;
  double m;
} unit_def;

/* CMU's ASF files declare `length 0.45`: one unit is 1/0.45 inch. */
static const unit_def units[] = {
    {"m", 1.0},       {"cm", 0.01},
    {"mm", 0.001},    {"in", 0.0254},
    {"cmu", 0.0254 / 0.45},
};

const char *tn_cli_unit_name(double unit_m) {
  for (size_t i = 0; i < sizeof units / sizeof units[0]; i++)
    if (fabs(unit_m - units[i].m) <= 1e-9 * units[i].m)
      return units[i].name;
  return NULL;
}

int tn_cli_bvh_opt(int argc, char **argv, int *i, tn_bvh_read_opts *o) {
  const char *v;
  int r = tn_cli_opt(argc, argv, i, "--root-offset", &v);
  if (r < 0)
    return -1;
  if (r > 0) {
    if (!strcmp(v, "add"))
      o->root_mode = TN_BVH_ROOT_ADD;
    else if (!strcmp(v, "replace"))
      o->root_mode = TN_BVH_ROOT_REPLACE;
    else {
      tn_cli_usage_error(argv[0], "--root-offset must be add or replace, not '%s'",
                         v);
      return -1;
    }
    return 1;
  }
  r = tn_cli_opt(argc, argv, i, "--unit", &v);
  if (r < 0)
    return -1;
  if (r == 0)
    return 0;
  for (size_t k = 0; k < sizeof units / sizeof units[0]; k++)
    if (!strcmp(v, units[k].name)) {
      o->unit_m = units[k].m;
      return 1;
    }
  double f;
  if (tn_cli_parse_double(v, &f) != 0 || !(f > 0)) {
    tn_cli_usage_error(argv[0],
                       "--unit must be m, cm, mm, in, cmu or a positive number "
                       "of metres per unit, not '%s'",
                       v);
    return -1;
  }
  o->unit_m = f;
  return 1;
}

int tn_cli_bvh_load(const char *path, const tn_bvh_read_opts *o,
                    tn_clip **out, tn_bvh_info *info) {
  tn_diag d;
  tn_diag_init(&d);
  int rc = tn_bvh_read_file(path, o, out, info, &d);
  tn_cli_print_diag(&d);
  if (rc < 0 && d.n == 0)
    tn_cli_fail("%s: %s", path, tn_strerror(rc));
  tn_diag_free(&d);
  return rc < 0 ? TN_EXIT_FAIL : 0;
}

int tn_cli_bvh_save(tn_clip *c, const tn_bvh_write_opts *w, const char *out) {
  FILE *f = tn_cli_open_out(out);
  if (!f) {
    tn_clip_free(c);
    return TN_EXIT_FAIL;
  }
  int wr = tn_bvh_write(c, w, f);
  tn_clip_free(c);
  int closed = tn_cli_close_out(f, out);
  if (wr < 0 || closed != 0) {
    if (wr < 0 && closed == 0)
      tn_cli_fail("write %s: %s", out && strcmp(out, "-") ? out : "stdout",
                  tn_strerror(wr));
    if (out && strcmp(out, "-") != 0)
      unlink(out);
    return TN_EXIT_FAIL;
  }
  return TN_EXIT_OK;
}
