/* `tendon convert`: BVH to BVH, optionally trimmed, resampled, rescaled and
 * with every joint's rotation channels rewritten in one Euler order. The
 * steps run in that order (trim times are the input's). It does not convert
 * to or from other formats and does not retarget. */
#include "cli/cli.h"
#include "cli/cli_bvh.h"

#include "core/err.h"
#include "motion/bvh.h"

#include <stdio.h>
#include <string.h>

static void usage(FILE *f) {
  fprintf(f,
          "usage: tendon convert IN [-o OUT] [--order ZXY] [--fps N] [--scale S]\n"
          "                      [--trim T0:T1] [--precision D]\n"
          "Read a BVH file and write it again as BVH (to stdout without -o).\n"
          "IN may be '-' for stdin, OUT '-' for stdout. Steps in this order:\n\n"
          "  --trim T0:T1          keep the frames whose times (seconds, from the\n"
          "                        first frame) lie in [T0, T1]; either may be\n"
          "                        left out\n"
          "  --fps N               resample to N frames per second (slerp)\n"
          "  --scale S             multiply every length (offsets, positions) by S\n"
          "  --order XYZ|XZY|YXZ|YZX|ZXY|ZYX\n"
          "                        write every joint's rotation channels in this\n"
          "                        order (default: each joint keeps its own)\n"
          "  --precision D         significant digits of the values (default 9)\n"
          "  -o OUT                output file\n" TN_CLI_BVH_OPTS_HELP
          "  -h, --help            this text\n");
}

/* Replace *c by the result of a clip operation; 0 or TN_EXIT_FAIL. */
static int step(tn_clip **c, int rc, tn_clip *next, const char *what) {
  if (rc < 0) {
    tn_cli_fail("%s: %s", what, tn_strerror(rc));
    return TN_EXIT_FAIL;
  }
  tn_clip_free(*c);
  *c = next;
  return 0;
}

int tn_cmd_convert(int argc, char **argv) {
  const char *in = NULL, *out = NULL, *order_s = NULL, *fps_s = NULL;
  const char *scale_s = NULL, *trim_s = NULL, *prec_s = NULL;
  tn_bvh_read_opts ropts;
  tn_bvh_read_opts_init(&ropts);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int r;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      return TN_EXIT_OK;
    } else if ((r = tn_cli_opt(argc, argv, &i, "-o", &out)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--output", &out)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--order", &order_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--fps", &fps_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--scale", &scale_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--trim", &trim_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--precision", &prec_s)) != 0 ||
               (r = tn_cli_bvh_opt(argc, argv, &i, &ropts)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
    } else if ((r = tn_cli_positional(argv[0], a, "IN file", &in)) != 0) {
      return r;
    }
  }
  if (!in)
    return tn_cli_usage_error(argv[0], "missing IN file");

  tn_bvh_write_opts wopts;
  tn_bvh_write_opts_init(&wopts);
  if (order_s) {
    int o = tn_euler_order_parse(order_s);
    if (o < 0)
      return tn_cli_usage_error(argv[0],
                                "--order must be one of XYZ XZY YXZ YZX ZXY ZYX, "
                                "not '%s'",
                                order_s);
    wopts.order = o;
  }
  double fps = 0, scale = 1, t0 = 0, t1 = 0;
  if (fps_s && (tn_cli_parse_double(fps_s, &fps) != 0 ||
                !(fps >= 1.0 / TN_BVH_MAX_FRAME_TIME_S) || fps > 1e6))
    return tn_cli_usage_error(argv[0],
                              "--fps must be a number in [%g, 1e6], not '%s'",
                              1.0 / TN_BVH_MAX_FRAME_TIME_S, fps_s);
  if (scale_s && (tn_cli_parse_double(scale_s, &scale) != 0 || !(scale > 0)))
    return tn_cli_usage_error(argv[0], "--scale must be a positive number, not '%s'",
                              scale_s);
  if (trim_s && (tn_cli_parse_range(trim_s, 0, 1e300, &t0, &t1) != 0 || t1 < t0))
    return tn_cli_usage_error(argv[0],
                              "--trim wants T0:T1 in seconds with T0 <= T1, not '%s'",
                              trim_s);
  if (prec_s) {
    long p;
    if (tn_cli_parse_int(prec_s, 1, 17, &p) != 0)
      return tn_cli_usage_error(argv[0], "--precision must be 1 to 17, not '%s'",
                                prec_s);
    wopts.precision = (int)p;
  }

  /* The output first: a bad -o fails before any frame is read. */
  tn_cli_out o;
  if (tn_cli_out_open(&o, out) != 0)
    return TN_EXIT_FAIL;
  tn_clip *c = NULL, *next = NULL;
  if (tn_cli_bvh_load(in, &ropts, &c, NULL) != 0) {
    tn_cli_out_abort(&o);
    return TN_EXIT_FAIL;
  }
  int rc = 0;
  if (trim_s) {
    next = NULL;
    int r = tn_clip_trim(c, t0, t1, &next);
    if (r == TN_ERANGE) {
      tn_cli_fail("--trim %s keeps no frames of the %.6g s clip", trim_s,
                  tn_clip_duration(c));
      rc = TN_EXIT_FAIL;
    } else {
      rc = step(&c, r, next, "--trim");
    }
  }
  if (rc == 0 && fps_s) {
    next = NULL;
    tn_clip_limit lim;
    tn_clip_limit_init(&lim, tn_cli_max_frames(&ropts));
    int r = tn_clip_resample_limited(c, 1.0 / fps, &lim, &next);
    if (r == TN_ELIMIT) {
      char what[96];
      snprintf(what, sizeof what, "--fps %s", fps_s);
      rc = tn_cli_frames_fail(what, &lim);
    } else {
      rc = step(&c, r, next, "--fps");
    }
  }
  if (rc != 0) {
    tn_clip_free(c);
    tn_cli_out_abort(&o);
    return TN_EXIT_FAIL;
  }
  wopts.unit_m = c->skel->unit_m / scale;

  return tn_cli_bvh_save(c, &wopts, &o);
}
