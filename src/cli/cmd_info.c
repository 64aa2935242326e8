/* `tendon info`: what a mocap file holds (skeleton, channels, timing, units,
 * root position convention), as text for people or JSON for scripts. It
 * reads the whole file (so a malformed one fails here, with path:line:col)
 * but computes nothing beyond the zero-pose height. */
#include "cli/cli.h"
#include "cli/cli_bvh.h"

#include "motion/bvh.h"

#include <stdio.h>
#include <string.h>

static void usage(FILE *f) {
  fprintf(f,
          "usage: tendon info FILE [--json] [--root-offset add|replace] "
          "[--unit U]\n"
          "Describe a BVH file: joints (ROOT + JOINT), End Sites, channels,\n"
          "frames, frame time, duration, root, joint names and rotation "
          "orders,\n"
          "skeleton height, length unit and root position convention.\n"
          "FILE may be '-' for stdin.\n\n"
          "  --json                one JSON object on stdout\n" TN_CLI_BVH_OPTS_HELP
          "  -h, --help            this text\n");
}

static const char *root_mode_name(tn_bvh_root_mode m) {
  switch (m) {
  case TN_BVH_ROOT_ADD:
    return "add";
  case TN_BVH_ROOT_REPLACE:
    return "replace";
  case TN_BVH_ROOT_AUTO:
    break;
  }
  return "auto";
}

static void channel_list(const tn_joint *j, char *buf, size_t size) {
  static const char *const names[] = {"Xposition", "Yposition", "Zposition",
                                      "Xrotation", "Yrotation", "Zrotation"};
  size_t n = 0;
  buf[0] = '\0';
  for (int c = 0; c < j->n_channels && n < size; c++) {
    const char *nm = j->channels[c] < 6 ? names[j->channels[c]] : "?";
    int w = snprintf(buf + n, size - n, "%s%s", c ? " " : "", nm);
    if (w < 0)
      break;
    n += (size_t)w;
  }
}

/* Where the root position convention came from: the data, the user, or
 * neither (a file without root position channels, or data that cannot tell
 * the two apart, gets the reader's default). */
static const char *root_mode_source(const tn_bvh_info *in, int forced) {
  return forced ? "forced" : in->root_mode_detected ? "detected" : "default";
}

static void print_text(FILE *f, const char *path, const tn_clip *c,
                       const tn_bvh_info *in, int n_end, int forced) {
  const tn_skeleton *s = c->skel;
  double h_m = tn_skeleton_height(s);
  const char *unit = tn_cli_unit_name(in->unit_m);
  fprintf(f, "file:          %s\n", path);
  fprintf(f, "root:          %s\n", s->n_joints > 0 ? s->joints[0].name : "");
  fprintf(f, "joints:        %d (ROOT + JOINT)\n", s->n_joints - n_end);
  fprintf(f, "end sites:     %d\n", n_end);
  fprintf(f, "channels:      %d per frame\n", s->n_channels);
  fprintf(f, "frames:        %d", c->n_frames);
  if (in->frames_declared != c->n_frames || in->frame_lines != c->n_frames)
    fprintf(f, " (Frames: says %d, %d data lines)", in->frames_declared,
            in->frame_lines);
  fprintf(f, "\n");
  fprintf(f, "frame time:    %.9g s (%.6g fps)\n", c->frame_time_s,
          1.0 / c->frame_time_s);
  fprintf(f, "duration:      %.6g s\n", tn_clip_duration(c));
  fprintf(f, "height:        %.6g file units = %.4g m\n", h_m / in->unit_m,
          h_m);
  fprintf(f, "unit:          %.9g m per file unit (%s%s)\n", in->unit_m,
          unit ? unit : "custom", in->unit_guessed ? ", guessed" : ", given");
  fprintf(f, "root position: %s OFFSET (%s)\n", root_mode_name(in->root_mode),
          root_mode_source(in, forced));
  fprintf(f, "\n%-4s %-28s %-28s %-5s %s\n", "#", "joint", "parent", "order",
          "channels");
  for (int i = 0; i < s->n_joints; i++) {
    const tn_joint *j = &s->joints[i];
    char ch[128];
    channel_list(j, ch, sizeof ch);
    fprintf(f, "%-4d %-28s %-28s %-5s %s\n", i, j->name,
            j->parent >= 0 ? s->joints[j->parent].name : "-",
            j->end_site  ? "end"
            : j->has_rot ? tn_euler_order_name(j->rot_order)
                         : "-",
            ch);
  }
}

static void print_json(FILE *f, const char *path, const tn_clip *c,
                       const tn_bvh_info *in, int n_end, int forced) {
  const tn_skeleton *s = c->skel;
  double h_m = tn_skeleton_height(s);
  const char *unit = tn_cli_unit_name(in->unit_m);
  fprintf(f, "{\"file\": ");
  tn_cli_json_str(f, path);
  fprintf(f, ",\n \"joints\": %d,\n \"end_sites\": %d,\n \"channels\": %d,\n",
          s->n_joints - n_end, n_end, s->n_channels);
  fprintf(
      f, " \"frames\": %d,\n \"frames_declared\": %d,\n \"frame_lines\": %d,\n",
      c->n_frames, in->frames_declared, in->frame_lines);
  fprintf(f, " \"frame_time\": %.9g,\n \"fps\": %.9g,\n \"duration\": %.9g,\n",
          c->frame_time_s, 1.0 / c->frame_time_s, tn_clip_duration(c));
  fprintf(f, " \"root\": ");
  tn_cli_json_str(f, s->n_joints > 0 ? s->joints[0].name : "");
  fprintf(f, ",\n \"height\": %.9g,\n \"height_m\": %.9g,\n", h_m / in->unit_m,
          h_m);
  fprintf(f, " \"unit_m\": %.9g,\n \"unit\": ", in->unit_m);
  if (unit)
    tn_cli_json_str(f, unit);
  else
    fprintf(f, "null");
  fprintf(f, ",\n \"unit_guessed\": %s,\n",
          in->unit_guessed ? "true" : "false");
  fprintf(f,
          " \"root_position\": \"%s\",\n \"root_position_detected\": %s,\n"
          " \"root_position_source\": \"%s\",\n",
          root_mode_name(in->root_mode),
          in->root_mode_detected ? "true" : "false",
          root_mode_source(in, forced));
  /* joint_names and rotation_orders are parallel: ROOT and JOINT entries in
   * file order; End Sites are listed separately. */
  const char *keys[] = {"joint_names", "rotation_orders", "parents"};
  for (int k = 0; k < 3; k++) {
    fprintf(f, " \"%s\": [", keys[k]);
    int first = 1;
    for (int i = 0; i < s->n_joints; i++) {
      const tn_joint *j = &s->joints[i];
      if (j->end_site)
        continue;
      fprintf(f, first ? "" : ", ");
      first = 0;
      if (k == 0) {
        tn_cli_json_str(f, j->name);
      } else if (k == 1) {
        if (j->has_rot)
          fprintf(f, "\"%s\"", tn_euler_order_name(j->rot_order));
        else
          fprintf(f, "null");
      } else if (j->parent >= 0) {
        tn_cli_json_str(f, s->joints[j->parent].name);
      } else {
        fprintf(f, "null");
      }
    }
    fprintf(f, "],\n");
  }
  fprintf(f, " \"channel_counts\": [");
  int first = 1;
  for (int i = 0; i < s->n_joints; i++)
    if (!s->joints[i].end_site) {
      fprintf(f, "%s%d", first ? "" : ", ", s->joints[i].n_channels);
      first = 0;
    }
  fprintf(f, "],\n \"end_site_names\": [");
  first = 1;
  for (int i = 0; i < s->n_joints; i++)
    if (s->joints[i].end_site) {
      fprintf(f, first ? "" : ", ");
      first = 0;
      tn_cli_json_str(f, s->joints[i].name);
    }
  fprintf(f, "]}\n");
}

int tn_cmd_info(int argc, char **argv) {
  const char *path = NULL;
  int json = 0;
  tn_bvh_read_opts opts;
  tn_bvh_read_opts_init(&opts);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int r;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      return TN_EXIT_OK;
    } else if (!strcmp(a, "--json")) {
      json = 1;
    } else if ((r = tn_cli_bvh_opt(argc, argv, &i, &opts)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
    } else if ((r = tn_cli_positional(argv[0], a, "FILE", &path)) != 0) {
      return r;
    }
  }
  if (!path)
    return tn_cli_usage_error(argv[0], "missing FILE");
  tn_cli_out out;
  if (tn_cli_out_open(&out, "-") != 0)
    return TN_EXIT_FAIL;
  tn_clip *c = NULL;
  tn_bvh_info info;
  memset(&info, 0, sizeof info);
  if (tn_cli_bvh_load(path, &opts, &c, &info) != 0) {
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  int n_end = 0;
  for (int i = 0; i < c->skel->n_joints; i++)
    n_end += c->skel->joints[i].end_site != 0;
  int forced = opts.root_mode != TN_BVH_ROOT_AUTO;
  if (json)
    print_json(out.f, path, c, &info, n_end, forced);
  else
    print_text(out.f, path, c, &info, n_end, forced);
  tn_clip_free(c);
  return tn_cli_out_commit(&out);
}
