/* Reader options, loading and saving shared by the BVH subcommands. It only
 * maps command-line words onto tn_bvh_read_opts and prints what the reader
 * and writer reported; parsing, formatting and the input bounds are
 * motion/bvh.c's. */
#include "cli/cli_bvh.h"

#include "cli/cli.h"
#include "core/err.h"

#include <math.h>
#include <string.h>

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
  long n;
  r = tn_cli_opt(argc, argv, i, "--max-input-mb", &v);
  if (r < 0)
    return -1;
  if (r > 0) {
    if (tn_cli_parse_int(v, 1, (long)(TN_BVH_MAX_INPUT >> 20), &n) != 0) {
      tn_cli_usage_error(argv[0], "--max-input-mb must be 1 to %ld, not '%s'",
                         (long)(TN_BVH_MAX_INPUT >> 20), v);
      return -1;
    }
    o->max_input_bytes = (size_t)n << 20;
    return 1;
  }
  r = tn_cli_opt(argc, argv, i, "--max-frames", &v);
  if (r < 0)
    return -1;
  if (r > 0) {
    if (tn_cli_parse_int(v, 1, TN_CLIP_MAX_FRAMES, &n) != 0) {
      tn_cli_usage_error(argv[0], "--max-frames must be 1 to %d, not '%s'",
                         TN_CLIP_MAX_FRAMES, v);
      return -1;
    }
    o->max_frames = n;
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

long tn_cli_max_frames(const tn_bvh_read_opts *o) {
  return o && o->max_frames > 0 ? o->max_frames : TN_CLI_DEFAULT_MAX_FRAMES;
}

int tn_cli_frames_fail(const char *what, const tn_clip_limit *lim) {
  return tn_cli_fail("%s: %s (raise the limit with --max-frames N)", what,
                     lim->msg[0] ? lim->msg : "too many output frames");
}

int tn_cli_bvh_load(const char *path, const tn_bvh_read_opts *o,
                    tn_clip **out, tn_bvh_info *info) {
  tn_bvh_read_opts ro;
  if (o)
    ro = *o;
  else
    tn_bvh_read_opts_init(&ro);
  ro.max_frames = tn_cli_max_frames(&ro);
  tn_diag d;
  tn_diag_init(&d);
  int rc = tn_bvh_read_file(path, &ro, out, info, &d);
  if (rc == TN_ENOTSUP && d.n == 1) {
    /* Another format: the one sentence, not an error at a line. */
    fprintf(stderr, "tendon: %s: %s\n", path, d.msgs[0].text);
  } else {
    tn_cli_print_diag(&d);
    if (rc < 0 && d.n == 0)
      tn_cli_fail("%s: %s", path, tn_strerror(rc));
  }
  /* Only the two limits an option raises get the hint (not the joint count
   * or nesting depth, which are the format's). */
  int raisable = 0;
  for (int k = 0; rc == TN_ELIMIT && k < d.n; k++)
    raisable |= strstr(d.msgs[k].text, "input limit of") != NULL ||
                strstr(d.msgs[k].text, "exceeds the limit of") != NULL;
  if (raisable) {
    size_t in =
        ro.max_input_bytes ? ro.max_input_bytes : TN_BVH_DEFAULT_MAX_INPUT;
    fprintf(stderr,
            "tendon: note: --max-input-mb N and --max-frames N raise the "
            "limits (now %zu MiB, %ld frames)\n",
            in >> 20, ro.max_frames);
  }
  tn_diag_free(&d);
  return rc < 0 ? TN_EXIT_FAIL : 0;
}

int tn_cli_bvh_save(tn_clip *c, const tn_bvh_write_opts *w, tn_cli_out *o) {
  int wr = tn_bvh_write(c, w, o->f);
  tn_clip_free(c);
  if (wr == TN_EIO || tn_cli_out_check(o) != 0) {
    tn_cli_out_fail(o);
    tn_cli_out_abort(o);
    return TN_EXIT_FAIL;
  }
  if (wr < 0) {
    tn_cli_fail("%s: %s", o->name, tn_strerror(wr));
    tn_cli_out_abort(o);
    return TN_EXIT_FAIL;
  }
  return tn_cli_out_commit(o);
}
