/* `tendon fk`: world positions of joints (End Sites included) frame by frame,
 * as CSV or JSON, in the file's own length units. One frame of workspace at a
 * time, so memory does not grow with the clip. It reports positions only;
 * world rotations are a library call (tn_fk_frames) away. */
#include "cli/cli.h"
#include "cli/cli_bvh.h"

#include "core/alloc.h"
#include "motion/bvh.h"
#include "motion/fk.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static void usage(FILE *f) {
  fprintf(f,
          "usage: tendon fk FILE [--frames A:B] [--joints a,b,...] "
          "[--format csv|json] [-o OUT]\n"
          "World positions of every joint and End Site (named <parent>_end), in\n"
          "the file's own length units. FILE may be '-' for stdin.\n\n"
          "  --frames A:B          frames A to B-1, numbered from 0 (B is\n"
          "                        exclusive, as in tn_fk_frames); either side\n"
          "                        may be left out: 10: is frame 10 to the end\n"
          "  --joints a,b          only these joints, in this order (exact names)\n"
          "  --format csv|json     csv (default): header frame,joint,x,y,z and one\n"
          "                        row per frame and joint; json: {\"joints\": [...],\n"
          "                        \"frames\": [{\"frame\": F, \"time\": T,\n"
          "                        \"positions\": [[x,y,z], ...]}]}\n"
          "  -o OUT                write to OUT instead of stdout\n" TN_CLI_BVH_OPTS_HELP
          "  -h, --help            this text\n");
}

/* A BVH name is any run of non-blank bytes, so it may hold a comma or a
 * quote; such a name is quoted as RFC 4180 says. */
static void csv_field(FILE *f, const char *name) {
  if (!strpbrk(name, ",\"")) {
    fputs(name, f);
    return;
  }
  fputc('"', f);
  for (const char *p = name; *p; p++) {
    if (*p == '"')
      fputc('"', f);
    fputc(*p, f);
  }
  fputc('"', f);
}

/* Split "a,b,c" into joint indices. Returns the count, or -1 after printing a
 * usage error naming the joint that does not exist. */
static int parse_joints(const char *cmd, const char *list, const tn_skeleton *s,
                        int *idx, int max) {
  int n = 0;
  const char *p = list;
  while (1) {
    const char *comma = strchr(p, ',');
    size_t len = comma ? (size_t)(comma - p) : strlen(p);
    char name[TN_SKEL_MAX_NAME + 1];
    if (len == 0 || len > TN_SKEL_MAX_NAME) {
      tn_cli_usage_error(cmd, "--joints: empty or overlong joint name in '%s'",
                         list);
      return -1;
    }
    memcpy(name, p, len);
    name[len] = '\0';
    int j = tn_skeleton_find(s, name);
    if (j < 0) {
      tn_cli_usage_error(cmd, "--joints: no joint named '%s' in the file", name);
      return -1;
    }
    if (n >= max) {
      tn_cli_usage_error(cmd, "--joints: more than %d names", max);
      return -1;
    }
    idx[n++] = j;
    if (!comma)
      break;
    p = comma + 1;
  }
  return n;
}

/* Parse --frames against the clip. 0, or -1 after a usage error. */
static int parse_frames(const char *cmd, const char *v, int n_frames, int *f0,
                        int *f1) {
  double a, b;
  if (tn_cli_parse_range(v, 0, n_frames, &a, &b) != 0 || a != floor(a) ||
      b != floor(b)) {
    tn_cli_usage_error(cmd, "--frames wants A:B with whole frame numbers, not '%s'",
                       v);
    return -1;
  }
  if (a < 0 || b > n_frames || a >= b) {
    tn_cli_usage_error(cmd,
                       "--frames %s is empty or outside the clip's frames 0:%d "
                       "(B is exclusive)",
                       v, n_frames);
    return -1;
  }
  *f0 = (int)a;
  *f1 = (int)b;
  return 0;
}

int tn_cmd_fk(int argc, char **argv) {
  const char *path = NULL, *out_path = NULL, *frames = NULL, *joints = NULL;
  const char *format = "csv";
  tn_bvh_read_opts opts;
  tn_bvh_read_opts_init(&opts);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int r;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      return TN_EXIT_OK;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--frames", &frames)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--joints", &joints)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--format", &format)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "-o", &out_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--output", &out_path)) != 0 ||
               (r = tn_cli_bvh_opt(argc, argv, &i, &opts)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
    } else if ((r = tn_cli_positional(argv[0], a, "FILE", &path)) != 0) {
      return r;
    }
  }
  if (!path)
    return tn_cli_usage_error(argv[0], "missing FILE");
  int json = 0;
  if (!strcmp(format, "json"))
    json = 1;
  else if (strcmp(format, "csv") != 0)
    return tn_cli_usage_error(argv[0], "--format must be csv or json, not '%s'",
                              format);

  /* The output first: a bad -o fails before any frame is read. */
  tn_cli_out out;
  if (tn_cli_out_open(&out, out_path) != 0)
    return TN_EXIT_FAIL;
  tn_clip *c = NULL;
  if (tn_cli_bvh_load(path, &opts, &c, NULL) != 0) {
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  const tn_skeleton *s = c->skel;
  int rc = TN_EXIT_FAIL;
  int *sel = NULL;
  tn_vec3 *wp = NULL;
  FILE *f = out.f;
  int f0 = 0, f1 = c->n_frames, n_sel = s->n_joints;
  if (frames && parse_frames(argv[0], frames, c->n_frames, &f0, &f1) != 0) {
    rc = TN_EXIT_USAGE;
    goto done;
  }
  /* A name may be asked for more than once; allow up to 4 times the joints. */
  int max_sel = 4 * s->n_joints;
  sel = tn_calloc((size_t)max_sel + 1, sizeof *sel);
  wp = tn_calloc((size_t)s->n_joints + 1, sizeof *wp);
  if (!sel || !wp) {
    tn_cli_fail("out of memory");
    goto done;
  }
  if (joints) {
    n_sel = parse_joints(argv[0], joints, s, sel, max_sel);
    if (n_sel < 0) {
      rc = TN_EXIT_USAGE;
      goto done;
    }
  } else {
    for (int j = 0; j < n_sel; j++)
      sel[j] = j;
  }
  double k = 1.0 / s->unit_m; /* metres to file units */
  if (json) {
    fprintf(f, "{\"unit_m\": %.9g, \"frame_time\": %.9g, \"joints\": [",
            s->unit_m, c->frame_time_s);
    for (int i = 0; i < n_sel; i++) {
      fputs(i ? ", " : "", f);
      tn_cli_json_str(f, s->joints[sel[i]].name);
    }
    fputs("],\n \"frames\": [", f);
  } else {
    fputs("frame,joint,x,y,z\n", f);
  }
  for (int fr = f0; fr < f1; fr++) {
    tn_fk_pose(s, tn_clip_rot(c, fr), tn_clip_pos(c, fr), NULL, wp);
    if (json)
      fprintf(f, "%s\n  {\"frame\": %d, \"time\": %.9g, \"positions\": [",
              fr > f0 ? "," : "", fr, fr * c->frame_time_s);
    for (int i = 0; i < n_sel; i++) {
      tn_vec3 p = tn_v3_scale(wp[sel[i]], k);
      if (json) {
        fprintf(f, "%s[%.6f, %.6f, %.6f]", i ? ", " : "", p.x, p.y, p.z);
      } else {
        fprintf(f, "%d,", fr);
        csv_field(f, s->joints[sel[i]].name);
        fprintf(f, ",%.6f,%.6f,%.6f\n", p.x, p.y, p.z);
      }
    }
    if (json)
      fputs("]}", f);
    /* A full disk or a closed reader stops the work, not just the output. */
    if (tn_cli_out_check(&out) != 0)
      goto done;
  }
  if (json)
    fputs("\n ]}\n", f);
  rc = tn_cli_out_commit(&out);
done:
  tn_cli_out_abort(&out);
  tn_free(sel);
  tn_free(wp);
  tn_clip_free(c);
  return rc;
}
