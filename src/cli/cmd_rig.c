/* `tendon rig check FILE`, `tendon rig show FILE [--json]` and `tendon rig
 * detect BVH`: validate a rig file, reporting every error with
 * path:line:col; print what was loaded (degrees, as the file writes them);
 * say which skeleton naming map fits a mocap file. It opens no device and
 * retargets nothing (that is `tendon retarget`). */
#include "cli/cli.h"
#include "cli/cli_bvh.h"
#include "cli/cli_retarget.h"

#include "core/err.h"
#include "motion/bvh.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <stdlib.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define RAD2DEG (180.0 / M_PI)

static const char *const order_names[] = {"XYZ", "XZY", "YXZ",
                                          "YZX", "ZXY", "ZYX"};

static void usage(FILE *f) {
  fprintf(
      f, "usage: tendon rig check FILE\n"
         "       tendon rig show FILE [--json] [-o OUT]\n"
         "       tendon rig detect MOCAP.bvh [--skeletons DIR] [--source-map "
         "FILE]\n"
         "                         [--json]\n"
         "\n"
         "check  validate a rig file; prints a one-line summary, or every\n"
         "       error as path:line:col: error: ... (exit 1)\n"
         "show   print the rig as loaded (angles in degrees); --json for\n"
         "       scripts\n"
         "detect which skeleton naming map (config/skeletons/*.yaml) fits a\n"
         "       BVH's joint names, and what each canonical bone maps to.\n"
         "       Maps come from --skeletons DIR, else $TENDON_SKELETONS, else\n"
         "       ./config/skeletons; --source-map FILE uses that map only;\n"
         "       it also takes the BVH reader options:\n" TN_CLI_BVH_OPTS_HELP);
}

static void component_str(const tn_rig_map *m, char *buf, size_t n) {
  if (m->component == TN_RIG_TWIST)
    snprintf(buf, n, "twist");
  else
    snprintf(buf, n, "euler:%s:%d", order_names[m->order], m->euler_index);
}

static int load(const char *path, tn_rig **r) {
  tn_diag d;
  tn_diag_init(&d);
  int rc = tn_rig_load_file(path, &d, r);
  tn_cli_print_diag(&d);
  if (d.n_dropped)
    fprintf(stderr, "tendon: %d more messages not shown\n", d.n_dropped);
  int nerr = d.n_errors;
  tn_diag_free(&d);
  if (rc) {
    if (nerr > 1)
      fprintf(stderr, "tendon: %s: %d errors\n", path, nerr);
    else if (nerr == 0)
      fprintf(stderr, "tendon: %s: %s\n", path, tn_strerror(rc));
    return -1;
  }
  return 0;
}

static void num(FILE *f, double v) {
  if (fabs(v) < 5e-13)
    v = 0;
  fprintf(f, "%.10g", v);
}

static void json_vec(FILE *f, tn_vec3 v) {
  fputc('[', f);
  num(f, v.x);
  fputs(", ", f);
  num(f, v.y);
  fputs(", ", f);
  num(f, v.z);
  fputc(']', f);
}

static void show_json(FILE *f, const tn_rig *r) {
  fputs("{\n  \"name\": ", f);
  tn_cli_json_str(f, r->name);
  fputs(",\n  \"description\": ", f);
  tn_cli_json_str(f, r->description);
  fputs(",\n  \"rate_hz\": ", f);
  num(f, r->rate_hz);
  fputs(",\n  \"joints\": [", f);
  for (int i = 0; i < r->n_joints; i++) {
    const tn_rig_joint *j = &r->joints[i];
    fputs(i ? ",\n    {\"name\": " : "\n    {\"name\": ", f);
    tn_cli_json_str(f, j->name);
    fputs(", \"parent\": ", f);
    if (j->parent < 0)
      fputs("null", f);
    else
      tn_cli_json_str(f, r->joints[j->parent].name);
    fprintf(f, ", \"type\": \"%s\", \"offset_m\": ",
            j->type == TN_RIG_FIXED ? "fixed" : "revolute");
    json_vec(f, j->offset);
    if (j->type == TN_RIG_FIXED) {
      fputs(", \"axis\": null, \"limits\": null, \"rest_deg\": 0}", f);
      continue;
    }
    fputs(", \"axis\": ", f);
    json_vec(f, j->axis);
    fputs(", \"limits\": {\"min_deg\": ", f);
    num(f, j->min_rad * RAD2DEG);
    fputs(", \"max_deg\": ", f);
    num(f, j->max_rad * RAD2DEG);
    fputs(", \"vel_deg_s\": ", f);
    num(f, j->vel_rad_s * RAD2DEG);
    fputs(", \"acc_deg_s2\": ", f);
    num(f, j->acc_rad_s2 * RAD2DEG);
    fputs(", \"track_deg\": ", f);
    num(f, j->track_rad * RAD2DEG);
    fputs("}, \"rest_deg\": ", f);
    num(f, j->rest_rad * RAD2DEG);
    fputc('}', f);
  }
  fputs("\n  ],\n  \"retarget\": {\"source_map\": ", f);
  if (r->source_map)
    tn_cli_json_str(f, r->source_map);
  else
    fputs("null", f);
  fputs(", \"joints\": [", f);
  for (int i = 0; i < r->n_maps; i++) {
    const tn_rig_map *m = &r->maps[i];
    char comp[32];
    component_str(m, comp, sizeof comp);
    fputs(i ? ",\n    {\"joint\": " : "\n    {\"joint\": ", f);
    tn_cli_json_str(f, r->joints[m->joint].name);
    fputs(", \"bones\": [", f);
    for (int k = 0; k < m->n_sources; k++) {
      if (k)
        fputs(", ", f);
      tn_cli_json_str(f, tn_bone_name(m->sources[k]));
    }
    fputs("], \"relative_to\": ", f);
    if (m->relative_to < 0)
      fputs("null", f);
    else
      tn_cli_json_str(f, tn_bone_name(m->relative_to));
    fprintf(f, ", \"component\": \"%s\", \"gain\": ", comp);
    num(f, m->gain);
    fputs(", \"offset_deg\": ", f);
    num(f, m->offset_rad * RAD2DEG);
    fputc('}', f);
  }
  fputs(r->n_maps ? "\n  ], \"ik\": [" : "], \"ik\": [", f);
  for (int i = 0; i < r->n_ik; i++) {
    const tn_rig_ik *g = &r->ik[i];
    fputs(i ? ",\n    {\"chain\": [" : "\n    {\"chain\": [", f);
    for (int k = 0; k < g->n_chain; k++) {
      if (k)
        fputs(", ", f);
      tn_cli_json_str(f, r->joints[g->chain[k]].name);
    }
    fputs("], \"effector_m\": ", f);
    json_vec(f, g->effector);
    fputs(", \"target\": ", f);
    tn_cli_json_str(f, tn_bone_name(g->target_bone));
    fputs(", \"base\": ", f);
    tn_cli_json_str(f, tn_bone_name(g->base_bone));
    fputs(", \"scale\": ", f);
    if (g->scale_auto)
      fputs("\"auto\"", f);
    else
      num(f, g->scale);
    fputs(", \"weight\": ", f);
    num(f, g->weight);
    fputc('}', f);
  }
  fputs(r->n_ik ? "\n  ]},\n  \"devices\": [" : "]},\n  \"devices\": [", f);
  for (int i = 0; i < r->n_devices; i++) {
    const tn_rig_device *dv = &r->devices[i];
    fputs(i ? ",\n    {\"name\": " : "\n    {\"name\": ", f);
    tn_cli_json_str(f, dv->name);
    fputs(", \"driver\": ", f);
    tn_cli_json_str(f, dv->driver);
    fputs(", \"uri\": ", f);
    tn_cli_json_str(f, dv->uri);
    fputs(", \"options\": {", f);
    for (int k = 0; k < dv->n_options; k++) {
      if (k)
        fputs(", ", f);
      tn_cli_json_str(f, dv->options[k].key);
      fputs(": ", f);
      tn_cli_json_str(f, dv->options[k].value);
    }
    fputs("}}", f);
  }
  fputs(r->n_devices ? "\n  ],\n  \"channels\": [" : "],\n  \"channels\": [",
        f);
  for (int i = 0; i < r->n_channels; i++) {
    const tn_rig_channel *c = &r->channels[i];
    fputs(i ? ",\n    {\"joint\": " : "\n    {\"joint\": ", f);
    tn_cli_json_str(f, r->joints[c->joint].name);
    fputs(", \"device\": ", f);
    tn_cli_json_str(f, r->devices[c->device].name);
    fprintf(f, ", \"channel\": %ld, \"zero\": ", c->channel);
    num(f, c->zero);
    fputs(", \"units_per_deg\": ", f);
    num(f, c->units_per_rad / RAD2DEG);
    fputs(", \"min\": ", f);
    num(f, c->min);
    fputs(", \"max\": ", f);
    num(f, c->max);
    fputs(", \"park\": ", f);
    num(f, c->park);
    fputs(", \"park_deg\": ", f);
    num(f, c->park_rad * RAD2DEG);
    fputc('}', f);
  }
  fputs(r->n_channels ? "\n  ],\n" : "],\n", f);
  fputs("  \"safety\": {\"soft_start_s\": ", f);
  num(f, r->safety.soft_start_s);
  fprintf(f,
          ", \"stop\": \"%s\", \"watchdog_ms\": %d, \"on_fault\": \"%s\", "
          "\"max_errors\": %d, \"error_rate\": ",
          tn_rig_stop_name(r->safety.stop), r->safety.watchdog_ms,
          tn_rig_fault_name(r->safety.on_fault), r->safety.max_errors);
  num(f, r->safety.error_rate);
  fputs(", \"error_window_s\": ", f);
  num(f, r->safety.error_window_s);
  fputs(", \"tracking_deg\": ", f);
  num(f, r->safety.tracking_rad * RAD2DEG);
  fputs(", \"tracking_s\": ", f);
  num(f, r->safety.tracking_s);
  fputs(", \"park_s\": ", f);
  num(f, r->safety.park_s);
  fputs("}\n}\n", f);
}

static void show_text(FILE *f, const tn_rig *r) {
  fprintf(f, "rig %s: %s\n", r->name, r->description);
  fprintf(f,
          "rate %g Hz; safety: soft start %g s (park %g s), stop %s, watchdog "
          "%d ms, on fault %s after %d failed ticks in a row or %g %% over "
          "%g s, tracking %g deg for %g s\n",
          r->rate_hz, r->safety.soft_start_s, r->safety.park_s,
          tn_rig_stop_name(r->safety.stop), r->safety.watchdog_ms,
          tn_rig_fault_name(r->safety.on_fault), r->safety.max_errors,
          r->safety.error_rate * 100, r->safety.error_window_s,
          r->safety.tracking_rad * RAD2DEG, r->safety.tracking_s);
  fprintf(f, "\njoints (%d):\n", r->n_joints);
  for (int i = 0; i < r->n_joints; i++) {
    const tn_rig_joint *j = &r->joints[i];
    fprintf(f, "  %-16s parent %-14s offset [%g %g %g] m", j->name,
            j->parent < 0 ? "-" : r->joints[j->parent].name, j->offset.x,
            j->offset.y, j->offset.z);
    if (j->type == TN_RIG_FIXED)
      fprintf(f, " fixed\n");
    else
      fprintf(f,
              " axis [%g %g %g] %g..%g deg rest %g, %g deg/s %g deg/s^2, "
              "track %g deg\n",
              j->axis.x, j->axis.y, j->axis.z, j->min_rad * RAD2DEG,
              j->max_rad * RAD2DEG, j->rest_rad * RAD2DEG,
              j->vel_rad_s * RAD2DEG, j->acc_rad_s2 * RAD2DEG,
              j->track_rad * RAD2DEG);
  }
  fprintf(f, "\nretarget (%d joints, %d IK groups, source map %s):\n",
          r->n_maps, r->n_ik, r->source_map ? r->source_map : "detected");
  for (int i = 0; i < r->n_maps; i++) {
    const tn_rig_map *m = &r->maps[i];
    char comp[32];
    component_str(m, comp, sizeof comp);
    fprintf(f, "  %-16s <- ", r->joints[m->joint].name);
    for (int k = 0; k < m->n_sources; k++)
      fprintf(f, "%s%s", k ? "+" : "", tn_bone_name(m->sources[k]));
    if (m->relative_to >= 0)
      fprintf(f, " rel %s", tn_bone_name(m->relative_to));
    fprintf(f, " %s gain %g offset %g deg\n", comp, m->gain,
            m->offset_rad * RAD2DEG);
  }
  fprintf(f, "\ndevices (%d):\n", r->n_devices);
  for (int i = 0; i < r->n_devices; i++) {
    const tn_rig_device *dv = &r->devices[i];
    fprintf(f, "  %-12s %-10s %s", dv->name, dv->driver, dv->uri);
    for (int k = 0; k < dv->n_options; k++)
      fprintf(f, " %s=%s", dv->options[k].key, dv->options[k].value);
    fputc('\n', f);
  }
  fprintf(f, "\nchannels (%d):\n", r->n_channels);
  for (int i = 0; i < r->n_channels; i++) {
    const tn_rig_channel *c = &r->channels[i];
    fprintf(f,
            "  %-16s %s ch %ld zero %g, %g units/deg, range %g..%g, park %g "
            "(%g deg)\n",
            r->joints[c->joint].name, r->devices[c->device].name, c->channel,
            c->zero, c->units_per_rad / RAD2DEG, c->min, c->max, c->park,
            c->park_rad * RAD2DEG);
  }
}

/* The same search as retarget and play (cli_retarget.h), without a rig. */
static const char *skeleton_dir(const char *opt) {
  static char buf[4096];
  const char *d = tn_cli_find_skeletons(opt, NULL, buf, sizeof buf);
  return d ? d : "config/skeletons";
}

static int cmd_detect(int argc, char **argv) {
  const char *file = NULL, *dir = NULL, *mapfile = NULL;
  int json = 0;
  tn_bvh_read_opts bopts;
  tn_bvh_read_opts_init(&bopts);
  for (int i = 2; i < argc; i++) {
    const char *v;
    int m;
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage(stdout);
      return TN_EXIT_OK;
    } else if (!strcmp(argv[i], "--json")) {
      json = 1;
    } else if ((m = tn_cli_bvh_opt(argc, argv, &i, &bopts)) != 0) {
      if (m < 0)
        return TN_EXIT_USAGE;
    } else if ((m = tn_cli_opt(argc, argv, &i, "--skeletons", &v)) != 0) {
      if (m < 0)
        return TN_EXIT_USAGE;
      dir = v;
    } else if ((m = tn_cli_opt(argc, argv, &i, "--source-map", &v)) != 0) {
      if (m < 0)
        return TN_EXIT_USAGE;
      mapfile = v;
    } else if (argv[i][0] == '-' && argv[i][1]) {
      return tn_cli_usage_error("rig", "unknown option '%s'", argv[i]);
    } else if (file) {
      return tn_cli_usage_error("rig", "one mocap file at a time");
    } else {
      file = argv[i];
    }
  }
  if (!file)
    return tn_cli_usage_error("rig", "rig detect needs a BVH file");
  tn_cli_out out;
  if (tn_cli_out_open(&out, "-") != 0)
    return TN_EXIT_FAIL;
  FILE *f = out.f;
  tn_clip *clip = NULL;
  if (tn_cli_bvh_load(file, &bopts, &clip, NULL) != 0) {
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  tn_diag d;
  tn_diag_init(&d);
  int rc = 0;
  tn_skelmap_set *set = NULL;
  if (mapfile) {
    tn_skelmap *m;
    rc = tn_skelmap_load_file(mapfile, &d, &m);
    if (!rc && !(rc = tn_skelmap_set_new(&set)))
      rc = tn_skelmap_set_add(set, m);
    else if (!rc)
      tn_skelmap_free(m);
  } else {
    const char *sd = skeleton_dir(dir);
    rc = tn_skelmap_set_load_dir(sd, &d, &set);
    if (rc == 0) {
      tn_diag_error(&d, sd, 0, 0, "no skeleton maps (*.yaml) here");
      rc = TN_ENOENT;
    }
    rc = rc > 0 ? 0 : rc;
  }
  tn_cli_print_diag(&d);
  tn_diag_free(&d);
  if (rc) {
    tn_skelmap_set_free(set);
    tn_clip_free(clip);
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  tn_skelmap_score sc;
  int best = tn_skelmap_detect_skeleton(set, clip->skel, &sc);
  int result = TN_EXIT_OK;
  if (best < 0) {
    result = tn_cli_fail("%s: no skeleton map fits its joint names (not even "
                         "the hips)",
                         file);
  } else {
    const tn_skelmap *m = set->maps[best];
    int jb[TN_BONE_COUNT];
    tn_skelmap_resolve_skeleton(m, clip->skel, jb);
    if (json) {
      fprintf(f, "{\"file\": ");
      tn_cli_json_str(f, file);
      fprintf(f, ", \"map\": ");
      tn_cli_json_str(f, m->name);
      fprintf(f, ", \"found\": %d, \"bones\": {", sc.found);
      for (int b = 0; b < TN_BONE_COUNT; b++) {
        fprintf(f, "%s\"%s\": ", b ? ", " : "", tn_bone_name(b));
        if (jb[b] < 0)
          fprintf(f, "null");
        else
          tn_cli_json_str(f, clip->skel->joints[jb[b]].name);
      }
      fprintf(f, "}, \"scores\": [");
      int first = 1;
      for (int i = 0; i < set->n; i++) {
        int jj[TN_BONE_COUNT];
        int found = tn_skelmap_resolve_skeleton(set->maps[i], clip->skel, jj);
        fprintf(f, "%s{\"map\": ", first ? "" : ", ");
        tn_cli_json_str(f, set->maps[i]->name);
        fprintf(f, ", \"found\": %d}", found);
        first = 0;
      }
      fprintf(f, "]}\n");
    } else {
      fprintf(f, "%s: skeleton map '%s' (%s): %d of %d canonical bones\n", file,
              m->name, m->description, sc.found, TN_BONE_COUNT);
      for (int b = 0; b < TN_BONE_COUNT; b++)
        fprintf(f, "  %-12s %s\n", tn_bone_name(b),
                jb[b] < 0 ? "-" : clip->skel->joints[jb[b]].name);
      for (int i = 0; i < set->n; i++) {
        if (i == best)
          continue;
        int jj[TN_BONE_COUNT];
        int found = tn_skelmap_resolve_skeleton(set->maps[i], clip->skel, jj);
        fprintf(f, "  (also tried '%s': %d bones)\n", set->maps[i]->name,
                found);
      }
    }
  }
  tn_skelmap_set_free(set);
  tn_clip_free(clip);
  if (result != TN_EXIT_OK) {
    tn_cli_out_abort(&out);
    return result;
  }
  return tn_cli_out_commit(&out);
}

int tn_cmd_rig(int argc, char **argv) {
  if (argc < 2) {
    usage(stderr);
    return TN_EXIT_USAGE;
  }
  if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
    usage(stdout);
    return TN_EXIT_OK;
  }
  const char *sub = argv[1];
  if (!strcmp(sub, "detect"))
    return cmd_detect(argc, argv);
  int is_check = !strcmp(sub, "check"), is_show = !strcmp(sub, "show");
  if (!is_check && !is_show)
    return tn_cli_usage_error(
        "rig", "unknown rig command '%s' (check, show, detect)", sub);
  const char *file = NULL, *outp = NULL;
  int json = 0;
  for (int i = 2; i < argc; i++) {
    const char *v;
    int m;
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage(stdout);
      return TN_EXIT_OK;
    } else if (is_show && !strcmp(argv[i], "--json")) {
      json = 1;
    } else if (is_show && (m = tn_cli_opt(argc, argv, &i, "-o", &v)) != 0) {
      if (m < 0)
        return TN_EXIT_USAGE;
      outp = v;
    } else if (argv[i][0] == '-' && argv[i][1]) {
      return tn_cli_usage_error("rig", "unknown option '%s'", argv[i]);
    } else if (file) {
      return tn_cli_usage_error("rig", "one rig file at a time");
    } else {
      file = argv[i];
    }
  }
  if (!file)
    return tn_cli_usage_error("rig", "rig %s needs a FILE", sub);
  /* The output first (stdout for check): a bad -o fails before the rig
   * is read. */
  tn_cli_out out;
  if (tn_cli_out_open(&out, is_check ? "-" : outp) != 0)
    return TN_EXIT_FAIL;
  tn_rig *r = NULL;
  if (load(file, &r)) {
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  if (is_check) {
    int revolute = 0;
    for (int i = 0; i < r->n_joints; i++)
      revolute += r->joints[i].type == TN_RIG_REVOLUTE;
    fprintf(out.f,
            "%s: OK: rig '%s', %d joints (%d revolute), %d retargeted, %d IK "
            "groups, %d devices, %d channels, %g Hz\n",
            file, r->name, r->n_joints, revolute, r->n_maps, r->n_ik,
            r->n_devices, r->n_channels, r->rate_hz);
  } else if (json) {
    show_json(out.f, r);
  } else {
    show_text(out.f, r);
  }
  tn_rig_free(r);
  return tn_cli_out_commit(&out);
}
