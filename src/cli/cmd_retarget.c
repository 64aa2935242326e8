/* `tendon retarget IN --rig FILE -o OUT.csv|OUT.bvh`: a mocap clip onto a
 * rig, as a joint trajectory (CSV, degrees) or as the puppet's own skeleton
 * (BVH, for a viewer), with a report of what the limits did. It finds the
 * source's naming convention among the config/skeletons maps unless told,
 * runs the rig's IK groups unless --no-ik, and talks to no device. */
#include "cli/cli.h"
#include "cli/cli_bvh.h"
#include "cli/cli_retarget.h"

#include "core/err.h"
#include "core/traj.h"
#include "motion/bvh.h"
#include "motion/retarget.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define RAD2DEG (180.0 / TN_PI)

static void usage(FILE *f) {
  fprintf(
      f,
      "usage: tendon retarget IN.bvh --rig RIG.yaml -o OUT.csv|OUT.bvh\n"
      "                       [--rest-frame N | --rest-clip REF.bvh]\n"
      "                       [--source-map FILE|NAME] [--skeletons DIR]\n"
      "                       [--rate HZ] [--no-limits] [--no-ik] [--report]\n"
      "                       [--json]\n"
      "Retarget a mocap clip onto a rig: every rig joint follows its mapped\n"
      "bones (rest poses normalised, so T-pose, A-pose, Z-up and Y-up sources\n"
      "all work), inside the rig's position, velocity and acceleration limits.\n"
      "\n"
      "  --rig FILE            the rig (config/rigs/*.yaml)\n"
      "  -o OUT                .csv: header time,<joint>,... (seconds,\n"
      "                        degrees) at the rig's rate; .bvh: the puppet's\n"
      "                        own skeleton and motion (Y up, centimetres);\n"
      "                        '-' or no -o: CSV on stdout\n"
      "  --format csv|bvh      override the choice by OUT's extension\n"
      "  --rest-frame N        take frame N (from 0) as the performer's rest\n"
      "                        pose instead of the skeleton's zero pose\n"
      "  --rest-clip REF       take frame N (default 0) of REF, a BVH with the\n"
      "                        same skeleton, as the rest pose\n"
      "  --source-map M        a skeleton map file, or the name of one in the\n"
      "                        skeletons folder (default: the rig's\n"
      "                        retarget.source_map, else detected from the\n"
      "                        joint names)\n"
      "  --skeletons DIR       the folder of skeleton maps (default:\n"
      "                        $TENDON_SKELETONS, else ../skeletons next to the\n"
      "                        rig, else ./config/skeletons)\n"
      "  --rate HZ             output rate (default: the rig's rate_hz)\n"
      "  --no-limits           skip the position/velocity/acceleration limits\n"
      "  --no-ik               skip the rig's IK groups (retarget.ik): no limb\n"
      "                        reaching, no held foot contacts\n"
      "  --report              print per joint what the limits did (stderr)\n"
      "  --json                the report as JSON: on stdout when OUT is a\n"
      "                        file, else on stderr\n" TN_CLI_BVH_OPTS_HELP
      "  -h, --help            this text\n");
}

static void json_num(FILE *f, double v) {
  if (!isfinite(v))
    fputs("null", f);
  else
    fprintf(f, "%.4f", fabs(v) < 5e-5 ? 0.0 : v);
}

static void print_report_text(FILE *f, const tn_retarget_rig *rig,
                              const tn_retarget_report *rep, const char *in,
                              double rate, int n_frames) {
  fprintf(f, "tendon: %s: source map %s (%d of %d bones), up %s", in,
          rep->source_map ? rep->source_map : "(given)", rep->n_bones_mapped,
          TN_BONE_COUNT, rep->up_axis);
  if (rep->rest_frame >= 0 && rep->rest_auto_frame)
    fprintf(f, ", rest frame %d (the zero pose is no standing pose)",
            rep->rest_frame);
  else if (rep->rest_frame >= 0 && rep->rest_from_clip)
    fprintf(f, ", rest frame %d of the rest clip", rep->rest_frame);
  else if (rep->rest_frame >= 0)
    fprintf(f, ", rest frame %d", rep->rest_frame);
  else
    fprintf(f, ", rest pose %s (arms %d deg below horizontal)",
            rep->rest_up.y > 0.9 ? "upright" : "turned upright",
            rep->rest_arms_deg);
  fprintf(f, "; %d frames at %g Hz\n", n_frames, rate);
  if (rep->tpose_frame0 && rep->rest_frame < 0)
    fprintf(f, "tendon: frame 0 is a T-pose; --rest-frame 0 takes it as the "
               "rest pose\n");
  fprintf(f, "%-20s %9s %9s %8s %8s %8s %9s\n", "joint", "min_deg", "max_deg",
          "clamped", "vel_lim", "acc_lim", "max_corr");
  for (int k = 0; k < rig->n_joints; k++) {
    const tn_retarget_joint *j = &rig->joints[k];
    if (j->type != TN_RT_REVOLUTE)
      continue;
    const tn_retarget_joint_report *jr = &rep->joints[k];
    fprintf(f, "%-20s %9.2f %9.2f %8d %8d %8d %9.2f%s\n", j->name,
            jr->min * RAD2DEG, jr->max * RAD2DEG, jr->frames_clamped,
            jr->frames_vel_limited, jr->frames_acc_limited,
            jr->max_correction * RAD2DEG,
            jr->driven ? "" : "  (no source bone: held at rest)");
  }
}

static void print_report_json(FILE *f, const tn_retarget_rig *rig,
                              const tn_rig *r, const tn_cli_ik_result *ik,
                              const tn_retarget_report *rep, const char *in,
                              double rate, int n_frames) {
  fputs("{\"input\": ", f);
  tn_cli_json_str(f, in);
  fputs(", \"source_map\": ", f);
  if (rep->source_map)
    tn_cli_json_str(f, rep->source_map);
  else
    fputs("null", f);
  fprintf(f, ", \"bones_mapped\": %d, \"up_axis\": \"%s\", \"up\": [",
          rep->n_bones_mapped, rep->up_axis);
  json_num(f, rep->up.x);
  fputs(", ", f);
  json_num(f, rep->up.y);
  fputs(", ", f);
  json_num(f, rep->up.z);
  fprintf(f, "], \"rest_frame\": %d, \"rest_auto_frame\": %s, "
             "\"rest_arms_deg\": %d, \"tpose_frame0\": %s, \"rate_hz\": ",
          rep->rest_frame, rep->rest_auto_frame ? "true" : "false",
          rep->rest_arms_deg, rep->tpose_frame0 ? "true" : "false");
  json_num(f, rate);
  fprintf(f, ", \"frames\": %d, \"joints\": [", n_frames);
  int first = 1;
  for (int k = 0; k < rig->n_joints; k++) {
    const tn_retarget_joint *j = &rig->joints[k];
    if (j->type != TN_RT_REVOLUTE)
      continue;
    const tn_retarget_joint_report *jr = &rep->joints[k];
    fputs(first ? "\n  {\"name\": " : ",\n  {\"name\": ", f);
    first = 0;
    tn_cli_json_str(f, j->name);
    fprintf(f, ", \"driven\": %s, \"raw_min_deg\": ",
            jr->driven ? "true" : "false");
    json_num(f, jr->raw_min * RAD2DEG);
    fputs(", \"raw_max_deg\": ", f);
    json_num(f, jr->raw_max * RAD2DEG);
    fputs(", \"min_deg\": ", f);
    json_num(f, jr->min * RAD2DEG);
    fputs(", \"max_deg\": ", f);
    json_num(f, jr->max * RAD2DEG);
    fprintf(f,
            ", \"frames_clamped\": %d, \"frames_vel_limited\": %d, "
            "\"frames_acc_limited\": %d, \"max_correction_deg\": ",
            jr->frames_clamped, jr->frames_vel_limited, jr->frames_acc_limited);
    json_num(f, jr->max_correction * RAD2DEG);
    fputc('}', f);
  }
  fputs("\n], \"ik\": ", f);
  tn_cli_print_ik_json(f, r, ik);
  fputs("}\n", f);
}

int tn_cmd_retarget(int argc, char **argv) {
  const char *in = NULL, *rig_path = NULL, *out_path = NULL, *format = NULL;
  const char *rest_frame_s = NULL, *rest_clip_path = NULL, *smap_opt = NULL;
  const char *skel_dir_opt = NULL, *rate_s = NULL;
  int want_report = 0, want_json = 0, no_limits = 0, no_ik = 0;
  tn_bvh_read_opts bopts;
  tn_bvh_read_opts_init(&bopts);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    int r;
    if (!strcmp(a, "-h") || !strcmp(a, "--help")) {
      usage(stdout);
      return TN_EXIT_OK;
    } else if (!strcmp(a, "--report")) {
      want_report = 1;
    } else if (!strcmp(a, "--json")) {
      want_json = 1;
    } else if (!strcmp(a, "--no-limits")) {
      no_limits = 1;
    } else if (!strcmp(a, "--no-ik")) {
      no_ik = 1;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--rig", &rig_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "-o", &out_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--output", &out_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--format", &format)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--rest-frame",
                               &rest_frame_s)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--rest-clip",
                               &rest_clip_path)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--source-map", &smap_opt)) !=
                   0 ||
               (r = tn_cli_opt(argc, argv, &i, "--skeletons",
                               &skel_dir_opt)) != 0 ||
               (r = tn_cli_opt(argc, argv, &i, "--rate", &rate_s)) != 0 ||
               (r = tn_cli_bvh_opt(argc, argv, &i, &bopts)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
    } else if ((r = tn_cli_positional(argv[0], a, "IN file", &in)) != 0) {
      return r;
    }
  }
  if (!in)
    return tn_cli_usage_error(argv[0], "missing IN (a BVH file)");
  if (!rig_path)
    return tn_cli_usage_error(argv[0], "missing --rig FILE");
  int bvh_out = 0;
  if (format) {
    if (!strcmp(format, "bvh"))
      bvh_out = 1;
    else if (strcmp(format, "csv") != 0)
      return tn_cli_usage_error(argv[0],
                                "--format must be csv or bvh, not '%s'",
                                format);
  } else if (out_path) {
    size_t l = strlen(out_path);
    if (l >= 4 && !strcmp(out_path + l - 4, ".bvh"))
      bvh_out = 1;
    else if (strcmp(out_path, "-") != 0 &&
             !(l >= 4 && !strcmp(out_path + l - 4, ".csv")))
      return tn_cli_usage_error(argv[0],
                                "-o %s: the name must end in .csv or .bvh "
                                "(or give --format)",
                                out_path);
  }
  tn_retarget_opts ro;
  tn_retarget_opts_init(&ro);
  long rest_frame = -1;
  if (rest_frame_s &&
      tn_cli_parse_int(rest_frame_s, 0, TN_CLIP_MAX_FRAMES, &rest_frame) != 0)
    return tn_cli_usage_error(argv[0],
                              "--rest-frame wants a frame number, not '%s'",
                              rest_frame_s);
  if (rate_s && (tn_cli_parse_double(rate_s, &ro.rate_hz) != 0 ||
                 !(ro.rate_hz > 0) || ro.rate_hz > 100000))
    return tn_cli_usage_error(argv[0], "--rate wants a rate in Hz, not '%s'",
                              rate_s);
  if (rate_s && bvh_out && ro.rate_hz < 1.0 / TN_BVH_MAX_FRAME_TIME_S)
    return tn_cli_usage_error(argv[0],
                              "--rate %s is too slow for BVH (Frame Time at "
                              "most %g s)",
                              rate_s, TN_BVH_MAX_FRAME_TIME_S);
  ro.limits = !no_limits;

  /* The outputs first: a bad -o fails before any frame is read. The JSON
   * report goes to stdout when the result goes to a file. */
  int to_stdout = !out_path || !strcmp(out_path, "-");
  tn_cli_out out, rep_out;
  memset(&rep_out, 0, sizeof rep_out);
  if (tn_cli_out_open(&out, out_path) != 0)
    return TN_EXIT_FAIL;
  if (want_json && !to_stdout && tn_cli_out_open(&rep_out, "-") != 0) {
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  int rc = TN_EXIT_FAIL;
  tn_rig *rig = NULL;
  tn_clip *c = NULL, *ref = NULL, *puppet = NULL;
  tn_skelmap_set *set = NULL;
  tn_skelmap *single = NULL;
  tn_traj *t = NULL;
  tn_retarget_report rep;
  memset(&rep, 0, sizeof rep);
  if (tn_cli_load_rig(rig_path, &rig) != 0)
    goto done;
  if (tn_cli_bvh_load(in, &bopts, &c, NULL) != 0)
    goto done;
  if (rest_clip_path) {
    if (tn_cli_bvh_load(rest_clip_path, &bopts, &ref, NULL) != 0)
      goto done;
    if (ref->skel->n_joints != c->skel->n_joints) {
      fprintf(stderr,
              "tendon: %s: --rest-clip has %d joints, %s has %d: not the same "
              "skeleton\n",
              rest_clip_path, ref->skel->n_joints, in, c->skel->n_joints);
      goto done;
    }
    ro.rest = TN_RT_REST_CLIP;
    ro.rest_clip = ref;
    ro.rest_frame = rest_frame >= 0 ? (int)rest_frame : 0;
    if (ro.rest_frame >= ref->n_frames) {
      fprintf(stderr, "tendon: %s: --rest-frame %d, but it has %d frames\n",
              rest_clip_path, ro.rest_frame, ref->n_frames);
      goto done;
    }
  } else if (rest_frame >= 0) {
    ro.rest = TN_RT_REST_FRAME;
    ro.rest_frame = (int)rest_frame;
    if (ro.rest_frame >= c->n_frames) {
      fprintf(stderr, "tendon: %s: --rest-frame %d, but it has %d frames\n",
              in, ro.rest_frame, c->n_frames);
      goto done;
    }
  }
  char dirbuf[4096];
  const char *dir =
      tn_cli_find_skeletons(skel_dir_opt, rig_path, dirbuf, sizeof dirbuf);
  tn_retarget_source_map srcmap;
  tn_retarget_source_map_init(&srcmap);
  int pr = tn_cli_pick_source_map(argv[0], smap_opt, dir, rig, c, in, &set,
                                  &single, &srcmap);
  if (pr) {
    rc = pr;
    goto done;
  }
  const tn_retarget_rig *rt = tn_rig_retarget(rig);
  double rate = ro.rate_hz > 0 ? ro.rate_hz : rt->rate_hz;
  /* The retargeter samples the clip's duration at the rate (retarget.c:
   * floor(d * rate + 1e-6) + 1 frames); say so before it allocates them. */
  tn_clip_limit lim;
  tn_clip_limit_init(&lim, tn_cli_max_frames(&bopts));
  if (tn_clip_limit_check(&lim, floor(tn_clip_duration(c) * rate + 1e-6) + 1) !=
      0) {
    char what[96];
    snprintf(what, sizeof what, "%s at %g Hz", in, rate);
    tn_cli_frames_fail(what, &lim);
    goto done;
  }
  tn_cli_ik_result ik;
  int err = tn_cli_retarget(c, &srcmap, rig, &ro, !no_ik, &t, &rep, &ik);
  if (err) {
    fprintf(stderr, "tendon: %s onto %s: %s\n", in, rig_path,
            tn_strerror(err));
    goto done;
  }
  for (int k = 0; k < rt->n_joints; k++)
    if (rt->joints[k].type == TN_RT_REVOLUTE && !rep.joints[k].driven &&
        !want_report)
      for (int m = 0; m < rt->n_maps; m++)
        if (rt->maps[m].joint == k)
          fprintf(stderr,
                  "tendon: warning: %s: %s has none of the bones of rig joint "
                  "'%s'; it holds its rest angle\n",
                  in, srcmap.name ? srcmap.name : "the source map",
                  rt->joints[k].name);
  if (bvh_out) {
    err = tn_retarget_puppet(rt, t, &puppet);
    if (!err) {
      tn_bvh_write_opts wo;
      tn_bvh_write_opts_init(&wo);
      err = tn_bvh_write(puppet, &wo, out.f);
    }
  } else {
    err = tn_traj_write_csv(t, out.f);
  }
  if (err == TN_EIO || tn_cli_out_check(&out) != 0) {
    tn_cli_out_fail(&out);
    goto done;
  }
  if (err) {
    fprintf(stderr, "tendon: %s: %s\n", out.name, tn_strerror(err));
    goto done;
  }
  if (tn_cli_out_commit(&out) != TN_EXIT_OK)
    goto done;
  if (want_json)
    print_report_json(to_stdout ? stderr : rep_out.f, rt, rig, &ik, &rep, in,
                      rate, t->n_frames);
  else if (want_report)
    print_report_text(stderr, rt, &rep, in, rate, t->n_frames);
  if (want_report && !want_json)
    tn_cli_print_ik_report(stderr, rig, &ik);
  rc = rep_out.f ? tn_cli_out_commit(&rep_out) : TN_EXIT_OK;
done:
  tn_cli_out_abort(&out);
  if (rep_out.f)
    tn_cli_out_abort(&rep_out);
  tn_retarget_report_free(&rep);
  tn_traj_free(t);
  tn_clip_free(puppet);
  tn_clip_free(ref);
  tn_clip_free(c);
  tn_skelmap_free(single);
  tn_skelmap_set_free(set);
  tn_rig_free(rig);
  return rc;
}
