/* `tendon edit`: read a BVH clip, apply editing operations in the order they
 * are given on the command line (time, values, filters, bands, layers,
 * blends, transitions, clean-up), write BVH. Every operation's syntax is
 * checked before the input is read, so a typo costs no work. It does not
 * retarget and does not write other formats (see `tendon convert`). */
#include "cli/cli.h"
#include "cli/cli_bvh.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/blend.h"
#include "motion/bvh.h"
#include "motion/edit.h"
#include "motion/filter.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void usage(FILE *f) {
  fprintf(
      f,
      "usage: tendon edit IN [-o OUT] [OPERATION]...\n"
      "Read a BVH file, apply the operations in the order given, write BVH\n"
      "(to stdout without -o). Times are seconds, angles degrees. Rotations\n"
      "are edited as rotations (never per Euler channel).\n\n"
      "time:\n"
      "  --trim T0:T1          keep [T0, T1] (either may be left out)\n"
      "  --speed K             play K times as fast: m(t) = m0(K t)\n"
      "  --shift S             delay by S (hold the first pose); S < 0 cuts\n"
      "  --warp 'SRC:DST,...'  time warp: the pose at SRC is shown at DST;\n"
      "                        monotone (PCHIP) between keys, speed 1 outside\n"
      "  --resample FPS        resample to FPS frames per second\n"
      "values:\n"
      "  --scale-angles K[:mean]  scale every non-root joint's rotation by K\n"
      "                        about the rest pose (or each joint's mean)\n"
      "  --offset JOINT:RX,RY,RZ  rotate JOINT by these Euler degrees, given\n"
      "                        in the order of its own rotation channels\n"
      "  --layer FILE[:W][:rest]  add W (default 1) times FILE's motion\n"
      "                        relative to its first frame (or its rest pose);\n"
      "                        joints matched by name\n"
      "  --root-path KH[:KV]   scale the root's horizontal travel by KH and\n"
      "                        its vertical by KV (default 1)\n"
      "filters (rotation-respecting, translations alongside):\n"
      "  --filter butter:CUTOFF_HZ[:ORDER]  zero-phase Butterworth (order 4)\n"
      "  --filter gauss:SIGMA_S             Gaussian\n"
      "  --filter savgol:WINDOW:ORDER       Savitzky-Golay (WINDOW frames, odd)\n"
      "  --bands G0,G1,...     multiresolution gains, finest band first\n"
      "                        (missing gains are 1)\n"
      "  --joints A,B,...|all  the joints later --filter, --bands and\n"
      "                        --scale-angles apply to (default all)\n"
      "combining:\n"
      "  --blend FILE:W[:align]  blend FILE in with weight W, optionally\n"
      "                        time-aligned by dynamic time warping\n"
      "  --append FILE[:BLEND_S] append FILE, blended over BLEND_S (0.2)\n"
      "  --loop BLEND_S        make the clip loop, blending over BLEND_S\n"
      "clean-up:\n"
      "  --fix-floor[=Y]       raise the root where a foot or end site goes\n"
      "                        below the floor at height Y metres (0)\n"
      "  --despike             repair single-frame spikes\n\n"
      "  -o OUT                output file ('-' for stdout)\n" TN_CLI_BVH_OPTS_HELP
      "  -h, --help            this text\n");
}

typedef enum op_kind {
  OP_TRIM,
  OP_SPEED,
  OP_SHIFT,
  OP_WARP,
  OP_RESAMPLE,
  OP_FILTER,
  OP_BANDS,
  OP_SCALE,
  OP_OFFSET,
  OP_LAYER,
  OP_ROOT_PATH,
  OP_BLEND,
  OP_APPEND,
  OP_LOOP,
  OP_FLOOR,
  OP_DESPIKE,
  OP_JOINTS,
} op_kind;

typedef struct op {
  op_kind kind;
  const char *name; /* the option, for messages */
  const char *arg;  /* its value (NULL for flags) */
  double a, b;      /* parsed numbers */
  int flag;
  char file[4096];  /* FILE, or JOINT for --offset */
  double e[3];      /* --offset degrees */
  tn_filter_spec spec;
  double *list;     /* --bands gains, --warp pairs (owned) */
  int n_list;
} op;

/* "X:Y" where X may itself contain ':' (a path): split at the last ':'
 * only when what follows parses as a number. Returns 1 and the number when
 * there is a numeric suffix. */
static int split_num_suffix(const char *s, char *head, size_t cap, double *num) {
  const char *c = strrchr(s, ':');
  if (c && tn_cli_parse_double(c + 1, num) == 0 && (size_t)(c - s) < cap) {
    memcpy(head, s, (size_t)(c - s));
    head[c - s] = '\0';
    return 1;
  }
  if (strlen(s) >= cap)
    return -1;
  strcpy(head, s);
  return 0;
}

/* Comma-separated numbers; returns the count or -1. */
static int parse_list(const char *s, double **out) {
  int n = 1;
  for (const char *p = s; *p; p++)
    n += *p == ',';
  double *v = tn_calloc((size_t)n, sizeof *v);
  if (!v)
    return -1;
  char buf[64];
  int k = 0;
  for (const char *p = s;; k++) {
    const char *e = strchr(p, ',');
    size_t len = e ? (size_t)(e - p) : strlen(p);
    if (len >= sizeof buf)
      goto bad;
    memcpy(buf, p, len);
    buf[len] = '\0';
    if (tn_cli_parse_double(buf, &v[k]) != 0)
      goto bad;
    if (!e)
      break;
    p = e + 1;
  }
  *out = v;
  return n;
bad:
  tn_free(v);
  return -1;
}

static int parse_filter(const char *s, tn_filter_spec *sp) {
  char kind[16];
  const char *c = strchr(s, ':');
  if (!c || (size_t)(c - s) >= sizeof kind)
    return -1;
  memcpy(kind, s, (size_t)(c - s));
  kind[c - s] = '\0';
  /* The parameters are ':'-separated; reuse the list parser on a copy. */
  double *v = NULL;
  int n;
  char params[128];
  if (strlen(c + 1) >= sizeof params)
    return -1;
  strcpy(params, c + 1);
  for (char *p = params; *p; p++)
    if (*p == ':')
      *p = ',';
  n = parse_list(params, &v);
  if (n < 0)
    return -1;
  memset(sp, 0, sizeof *sp);
  int ok = 0;
  if (!strcmp(kind, "butter") && (n == 1 || n == 2)) {
    sp->kind = TN_FILTER_BUTTER;
    sp->cutoff_hz = v[0];
    sp->order = n == 2 ? (int)v[1] : 4;
    ok = v[0] > 0 && (n == 1 || (v[1] == floor(v[1]) && v[1] >= 1 &&
                                 v[1] <= TN_FILTER_MAX_ORDER));
  } else if (!strcmp(kind, "gauss") && n == 1) {
    sp->kind = TN_FILTER_GAUSS;
    sp->sigma_s = v[0];
    ok = v[0] > 0;
  } else if (!strcmp(kind, "savgol") && n == 2) {
    sp->kind = TN_FILTER_SAVGOL;
    ok = v[0] == floor(v[0]) && v[1] == floor(v[1]) && v[0] >= 3 &&
         v[0] <= TN_FILTER_MAX_SAVGOL_WIN && fmod(v[0], 2) == 1 && v[1] >= 0 &&
         v[1] < v[0] && v[1] <= TN_FILTER_MAX_SAVGOL_ORDER;
    if (ok) {
      sp->window = (int)v[0];
      sp->poly_order = (int)v[1];
    }
  }
  tn_free(v);
  return ok ? 0 : -1;
}

/* Check one operation's syntax and fill in what can be parsed now; prints a
 * usage error and returns -1 when it is malformed. */
static int parse_op(const char *cmd, op *o) {
  const char *s = o->arg;
  switch (o->kind) {
  case OP_TRIM:
    if (tn_cli_parse_range(s, 0, 1e300, &o->a, &o->b) != 0 || o->b < o->a)
      goto bad;
    return 0;
  case OP_SPEED:
    if (tn_cli_parse_double(s, &o->a) != 0 || !(o->a > 0))
      goto bad;
    return 0;
  case OP_SHIFT:
    if (tn_cli_parse_double(s, &o->a) != 0)
      goto bad;
    return 0;
  case OP_RESAMPLE:
    /* Slower than one frame per TN_BVH_MAX_FRAME_TIME_S would write a
     * Frame Time the reader refuses. */
    if (tn_cli_parse_double(s, &o->a) != 0 ||
        !(o->a >= 1.0 / TN_BVH_MAX_FRAME_TIME_S) || o->a > 1e6)
      goto bad;
    return 0;
  case OP_WARP: {
    char buf[4096];
    if (strlen(s) >= sizeof buf)
      goto bad;
    strcpy(buf, s);
    for (char *p = buf; *p; p++)
      if (*p == ':')
        *p = ',';
    int n = parse_list(buf, &o->list);
    if (n < 2 || n % 2)
      goto bad;
    o->n_list = n;
    for (int i = 0; i < n; i++)
      if (o->list[i] < 0)
        goto bad;
    for (int i = 2; i < n; i += 2)
      if (!(o->list[i] > o->list[i - 2] && o->list[i + 1] > o->list[i - 1]))
        goto bad;
    return 0;
  }
  case OP_FILTER:
    if (parse_filter(s, &o->spec) != 0)
      goto bad;
    return 0;
  case OP_BANDS: {
    int n = parse_list(s, &o->list);
    if (n < 1)
      goto bad;
    o->n_list = n;
    return 0;
  }
  case OP_SCALE: {
    char head[64];
    const char *c = strchr(s, ':');
    o->flag = 0;
    if (c) {
      if (strcmp(c + 1, "mean") && strcmp(c + 1, "rest"))
        goto bad;
      o->flag = !strcmp(c + 1, "mean");
      if ((size_t)(c - s) >= sizeof head)
        goto bad;
      memcpy(head, s, (size_t)(c - s));
      head[c - s] = '\0';
      s = head;
    }
    if (tn_cli_parse_double(s, &o->a) != 0)
      goto bad;
    return 0;
  }
  case OP_OFFSET: {
    const char *c = strrchr(s, ':');
    if (!c || c == s || (size_t)(c - s) >= sizeof o->file)
      goto bad;
    memcpy(o->file, s, (size_t)(c - s));
    o->file[c - s] = '\0';
    double *v = NULL;
    int n = parse_list(c + 1, &v);
    if (n != 3) {
      tn_free(v);
      goto bad;
    }
    memcpy(o->e, v, sizeof o->e);
    tn_free(v);
    return 0;
  }
  case OP_LAYER:
  case OP_APPEND: {
    char tmp[4096];
    size_t len = strlen(s);
    if (len >= sizeof tmp)
      goto bad;
    strcpy(tmp, s);
    o->flag = 0;
    if (o->kind == OP_LAYER && len > 5 && !strcmp(tmp + len - 5, ":rest")) {
      o->flag = 1;
      tmp[len - 5] = '\0';
    }
    int r = split_num_suffix(tmp, o->file, sizeof o->file, &o->a);
    if (r < 0 || !o->file[0])
      goto bad;
    if (r == 0)
      o->a = o->kind == OP_LAYER ? 1 : 0.2;
    if (o->kind == OP_APPEND && o->a < 0)
      goto bad;
    return 0;
  }
  case OP_ROOT_PATH: {
    char buf[128];
    if (strlen(s) >= sizeof buf)
      goto bad;
    strcpy(buf, s);
    char *c = strchr(buf, ':');
    o->b = 1;
    if (c) {
      *c = '\0';
      if (tn_cli_parse_double(c + 1, &o->b) != 0)
        goto bad;
    }
    if (tn_cli_parse_double(buf, &o->a) != 0)
      goto bad;
    return 0;
  }
  case OP_BLEND: {
    char tmp[4096];
    if (strlen(s) >= sizeof tmp)
      goto bad;
    strcpy(tmp, s);
    size_t len = strlen(tmp);
    o->flag = 0;
    if (len > 6 && !strcmp(tmp + len - 6, ":align")) {
      o->flag = 1;
      tmp[len - 6] = '\0';
    }
    if (split_num_suffix(tmp, o->file, sizeof o->file, &o->a) != 1 ||
        !o->file[0])
      goto bad;
    return 0;
  }
  case OP_LOOP:
    if (tn_cli_parse_double(s, &o->a) != 0 || o->a < 0)
      goto bad;
    return 0;
  case OP_FLOOR:
    o->a = 0;
    if (s && tn_cli_parse_double(s, &o->a) != 0)
      goto bad;
    return 0;
  case OP_DESPIKE:
  case OP_JOINTS:
    return 0;
  }
bad:
  tn_cli_usage_error(cmd, "bad value for %s: '%s'", o->name, o->arg ? o->arg : "");
  return -1;
}

/* The joint selection from --joints: NULL (all) or a mask for c. */
static int make_mask(const tn_clip *c, const char *names, unsigned char **mask) {
  *mask = NULL;
  if (!names || !strcmp(names, "all"))
    return 0;
  unsigned char *m = tn_calloc((size_t)c->skel->n_joints, 1);
  if (!m)
    return tn_cli_fail("out of memory");
  char buf[TN_SKEL_MAX_NAME + 1];
  for (const char *p = names;;) {
    const char *e = strchr(p, ',');
    size_t len = e ? (size_t)(e - p) : strlen(p);
    if (len >= sizeof buf) {
      tn_free(m);
      return tn_cli_fail("--joints: name too long");
    }
    memcpy(buf, p, len);
    buf[len] = '\0';
    int j = tn_skeleton_find(c->skel, buf);
    if (j < 0) {
      tn_free(m);
      return tn_cli_fail("--joints: no joint '%s' in the clip", buf);
    }
    m[j] = 1;
    if (!e)
      break;
    p = e + 1;
  }
  *mask = m;
  return 0;
}

static int load_other(const char *path, const tn_bvh_read_opts *ro,
                      tn_clip **out) {
  return tn_cli_bvh_load(path, ro, out, NULL) != 0 ? -1 : 0;
}

/* Run one operation on *c, replacing it. 0 or TN_EXIT_FAIL (printed). The
 * time operations that can make frames check their count against
 * --max-frames before allocating; the others make at most as many frames
 * as their inputs hold (which the reader bounded) and are checked after. */
static int run_op(op *o, tn_clip **c, const char *joints,
                  const tn_bvh_read_opts *ro) {
  tn_clip *next = NULL, *other = NULL;
  unsigned char *mask = NULL;
  int r = 0, n_fixed = -1;
  tn_clip_limit lim;
  tn_clip_limit_init(&lim, tn_cli_max_frames(ro));
  switch (o->kind) {
  case OP_TRIM:
    r = tn_edit_trim(*c, o->a, o->b, &next);
    break;
  case OP_SPEED:
    r = tn_edit_speed_limited(*c, o->a, &lim, &next);
    break;
  case OP_SHIFT:
    r = tn_edit_shift_limited(*c, o->a, &lim, &next);
    break;
  case OP_RESAMPLE:
    r = tn_edit_resample_limited(*c, o->a, &lim, &next);
    break;
  case OP_WARP: {
    tn_warp_key k[64];
    int n = o->n_list / 2;
    if (n > 64)
      return tn_cli_fail("--warp: at most 64 keys");
    for (int i = 0; i < n; i++) {
      k[i].src_s = o->list[2 * i];
      k[i].out_s = o->list[2 * i + 1];
    }
    r = tn_edit_warp_limited(*c, k, n, &lim, &next);
    break;
  }
  case OP_FILTER:
  case OP_BANDS:
  case OP_SCALE:
    if (make_mask(*c, joints, &mask) != 0)
      return TN_EXIT_FAIL;
    if (o->kind == OP_FILTER) {
      r = tn_filter_clip(*c, &o->spec, mask, 1, &next);
      if (r == TN_ERANGE) {
        tn_free(mask);
        return tn_cli_fail("--filter %s: out of range for this clip (%.6g fps, "
                           "%d frames; cutoff must be below %.6g Hz, window at "
                           "most the clip)",
                           o->arg, 1 / (*c)->frame_time_s, (*c)->n_frames,
                           0.5 / (*c)->frame_time_s);
      }
    } else if (o->kind == OP_BANDS) {
      r = tn_filter_bands_clip(*c, o->list, o->n_list, mask, 1, &next);
      if (r == TN_ERANGE) {
        tn_free(mask);
        return tn_cli_fail("--bands: this clip has only %d bands, %d gains given",
                           tn_filter_band_count((*c)->n_frames), o->n_list);
      }
    } else {
      r = tn_edit_scale_angles(*c, o->a,
                               o->flag ? TN_EDIT_REF_MEAN : TN_EDIT_REF_REST,
                               mask, &next);
    }
    tn_free(mask);
    break;
  case OP_OFFSET: {
    int j = tn_skeleton_find((*c)->skel, o->file);
    if (j < 0 || !(*c)->skel->joints[j].has_rot)
      return tn_cli_fail("--offset: no joint with rotation channels named '%s'",
                         o->file);
    double e[3] = {o->e[0] * TN_DEG, o->e[1] * TN_DEG, o->e[2] * TN_DEG};
    r = tn_edit_offset(*c, j, e, &next);
    break;
  }
  case OP_ROOT_PATH:
    if (!(*c)->skel->joints[0].has_pos)
      return tn_cli_fail("--root-path: the root has no position channels");
    r = tn_edit_scale_root_path(*c, o->a, o->b, &next);
    break;
  case OP_LAYER:
  case OP_BLEND:
  case OP_APPEND:
    if (load_other(o->file, ro, &other) != 0)
      return TN_EXIT_FAIL;
    if (o->kind == OP_LAYER) {
      r = tn_edit_layer(*c, other, o->a,
                        o->flag ? TN_LAYER_REST : TN_LAYER_FIRST_FRAME, &next);
      if (r == TN_EINVAL) {
        tn_clip_free(other);
        return tn_cli_fail("--layer %s: no joint names in common", o->file);
      }
    } else if (o->kind == OP_BLEND) {
      tn_blend_opts bo;
      tn_blend_opts_init(&bo);
      bo.align = o->flag;
      r = tn_blend_clips(*c, other, o->a, NULL, &bo, &next);
    } else {
      r = tn_blend_append(*c, other, o->a, &next);
    }
    if (r == TN_EINVAL && o->kind != OP_LAYER) {
      tn_clip_free(other);
      return tn_cli_fail("%s %s: the clips must have the same skeleton (joint "
                         "names and hierarchy)",
                         o->name, o->file);
    }
    tn_clip_free(other);
    break;
  case OP_LOOP:
    r = tn_blend_loop(*c, o->a, &next);
    if (r == TN_ERANGE)
      return tn_cli_fail("--loop %s: the blend must be at most half the clip "
                         "(%.6g s)",
                         o->arg, 0.5 * (*c)->n_frames * (*c)->frame_time_s);
    break;
  case OP_FLOOR:
    if (!(*c)->skel->joints[0].has_pos)
      return tn_cli_fail("--fix-floor: the root has no position channels");
    r = tn_clean_floor(*c, o->a, &next, &n_fixed);
    break;
  case OP_DESPIKE:
    r = tn_clean_despike(*c, NULL, &next, &n_fixed);
    break;
  case OP_JOINTS:
    return 0;
  }
  if (r == TN_ERANGE && o->kind == OP_TRIM)
    return tn_cli_fail("--trim %s keeps no frames of the %.6g s clip", o->arg,
                       tn_clip_duration(*c));
  char what[160];
  snprintf(what, sizeof what, "%s%s%.140s", o->name, o->arg ? " " : "",
           o->arg ? o->arg : "");
  if (r == TN_ELIMIT && lim.msg[0])
    return tn_cli_frames_fail(what, &lim);
  if (r == 0 && tn_clip_limit_check(&lim, next->n_frames) != 0) {
    tn_clip_free(next);
    return tn_cli_frames_fail(what, &lim);
  }
  if (r < 0)
    return tn_cli_fail("%s%s%s: %s", o->name, o->arg ? " " : "",
                       o->arg ? o->arg : "", tn_strerror(r));
  if (n_fixed >= 0)
    fprintf(stderr, "tendon: %s: %d %s\n", o->name, n_fixed,
            o->kind == OP_FLOOR ? "frames raised" : "joint-frames repaired");
  tn_clip_free(*c);
  *c = next;
  return 0;
}

static const struct {
  const char *name;
  op_kind kind;
} OPTS[] = {
    {"--trim", OP_TRIM},         {"--speed", OP_SPEED},
    {"--shift", OP_SHIFT},       {"--warp", OP_WARP},
    {"--resample", OP_RESAMPLE}, {"--filter", OP_FILTER},
    {"--bands", OP_BANDS},       {"--scale-angles", OP_SCALE},
    {"--offset", OP_OFFSET},     {"--layer", OP_LAYER},
    {"--root-path", OP_ROOT_PATH}, {"--blend", OP_BLEND},
    {"--append", OP_APPEND},     {"--loop", OP_LOOP},
    {"--joints", OP_JOINTS},
};

static void free_ops(op *ops, int n) {
  for (int i = 0; i < n; i++)
    tn_free(ops[i].list);
  tn_free(ops);
}

int tn_cmd_edit(int argc, char **argv) {
  const char *in = NULL, *out = NULL;
  tn_bvh_read_opts ropts;
  tn_bvh_read_opts_init(&ropts);
  op *ops = tn_calloc((size_t)(argc > 0 ? argc : 1), sizeof *ops);
  if (!ops)
    return tn_cli_fail("out of memory");
  int n_ops = 0;
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *val = NULL;
    int r = 0;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      free_ops(ops, n_ops);
      return TN_EXIT_OK;
    }
    if ((r = tn_cli_opt(argc, argv, &i, "-o", &out)) != 0 ||
        (r = tn_cli_opt(argc, argv, &i, "--output", &out)) != 0 ||
        (r = tn_cli_bvh_opt(argc, argv, &i, &ropts)) != 0) {
      if (r < 0) {
        free_ops(ops, n_ops);
        return TN_EXIT_USAGE;
      }
      continue;
    }
    op *o = &ops[n_ops];
    memset(o, 0, sizeof *o);
    int matched = 0;
    if (!strcmp(a, "--despike")) {
      o->kind = OP_DESPIKE;
      o->name = "--despike";
      matched = 1;
    } else if (!strcmp(a, "--fix-floor") || !strncmp(a, "--fix-floor=", 12)) {
      o->kind = OP_FLOOR;
      o->name = "--fix-floor";
      o->arg = a[11] == '=' ? a + 12 : NULL;
      matched = 1;
    } else {
      for (size_t k = 0; k < sizeof OPTS / sizeof OPTS[0] && !matched; k++) {
        r = tn_cli_opt(argc, argv, &i, OPTS[k].name, &val);
        if (r < 0) {
          free_ops(ops, n_ops);
          return TN_EXIT_USAGE;
        }
        if (r > 0) {
          o->kind = OPTS[k].kind;
          o->name = OPTS[k].name;
          o->arg = val;
          matched = 1;
        }
      }
    }
    if (matched) {
      n_ops++;
      if (parse_op(argv[0], o) != 0) {
        free_ops(ops, n_ops);
        return TN_EXIT_USAGE;
      }
      continue;
    }
    if ((r = tn_cli_positional(argv[0], a, "IN file", &in)) != 0) {
      free_ops(ops, n_ops);
      return r;
    }
  }
  if (!in) {
    free_ops(ops, n_ops);
    return tn_cli_usage_error(argv[0], "missing IN file");
  }

  /* The output first: a bad -o fails before any frame is read. */
  tn_cli_out out_f;
  if (tn_cli_out_open(&out_f, out) != 0) {
    free_ops(ops, n_ops);
    return TN_EXIT_FAIL;
  }
  tn_clip *c = NULL;
  if (tn_cli_bvh_load(in, &ropts, &c, NULL) != 0) {
    tn_cli_out_abort(&out_f);
    free_ops(ops, n_ops);
    return TN_EXIT_FAIL;
  }
  const char *joints = NULL;
  for (int i = 0; i < n_ops; i++) {
    if (ops[i].kind == OP_JOINTS) {
      joints = ops[i].arg;
      continue;
    }
    if (run_op(&ops[i], &c, joints, &ropts) != 0) {
      tn_clip_free(c);
      tn_cli_out_abort(&out_f);
      free_ops(ops, n_ops);
      return TN_EXIT_FAIL;
    }
  }
  free_ops(ops, n_ops);

  tn_bvh_write_opts wopts;
  tn_bvh_write_opts_init(&wopts);
  return tn_cli_bvh_save(c, &wopts, &out_f);
}
