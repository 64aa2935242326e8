/* The retargeting steps `tendon retarget` and `tendon play` share (see
 * cli_retarget.h). Everything here prints its own messages; the library
 * calls underneath do not. */
#include "cli/cli_retarget.h"

#include "cli/cli.h"
#include "core/err.h"
#include "rig/rig_ik.h"

#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static int is_dir(const char *p) {
  struct stat st;
  return stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

static int is_file(const char *p) {
  struct stat st;
  return p && stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

const char *tn_cli_find_skeletons(const char *opt, const char *rig_path,
                                  char *buf, size_t n) {
  if (opt)
    return opt;
  const char *env = getenv("TENDON_SKELETONS");
  if (env && *env)
    return env;
  if (rig_path) {
    const char *slash = strrchr(rig_path, '/');
    int len = slash ? (int)(slash - rig_path) : 1;
    snprintf(buf, n, "%.*s/../skeletons", len, slash ? rig_path : ".");
    if (is_dir(buf))
      return buf;
  }
  snprintf(buf, n, "config/skeletons");
  if (is_dir(buf))
    return buf;
  /* The installed maps (cmake --install puts config/ there), and the
   * source tree's, so a build run from any folder finds them. */
  snprintf(buf, n, "%s", TN_INSTALLED_SKELETONS);
  if (is_dir(buf))
    return buf;
  snprintf(buf, n, "%s", TN_SOURCE_SKELETONS);
  return is_dir(buf) ? buf : NULL;
}

int tn_cli_load_rig(const char *path, tn_rig **r) {
  tn_diag d;
  tn_diag_init(&d);
  int rc = tn_rig_load_file(path, &d, r);
  tn_cli_print_diag(&d);
  int nerr = d.n_errors;
  tn_diag_free(&d);
  if (rc) {
    if (nerr == 0)
      fprintf(stderr, "tendon: %s: %s\n", path, tn_strerror(rc));
    return -1;
  }
  return 0;
}

int tn_cli_pick_source_map(const char *cmd, const char *opt, const char *dir,
                           const tn_rig *rig, const tn_clip *c, const char *in,
                           tn_skelmap_set **set, tn_skelmap **single,
                           tn_retarget_source_map *srcmap) {
  if (opt && is_file(opt)) {
    tn_diag d;
    tn_diag_init(&d);
    int rc = tn_skelmap_load_file(opt, &d, single);
    tn_cli_print_diag(&d);
    tn_diag_free(&d);
    if (rc)
      return TN_EXIT_FAIL;
    int found = tn_skelmap_source_map(*single, c->skel, srcmap);
    if (found <= 0) {
      fprintf(stderr, "tendon: %s: the map %s finds none of its joints\n", in,
              opt);
      return TN_EXIT_FAIL;
    }
    return 0;
  }
  if (!dir) {
    fprintf(stderr, "tendon: no skeleton-map folder found; give one with "
                    "--skeletons DIR or set TENDON_SKELETONS\n");
    return TN_EXIT_FAIL;
  }
  tn_diag d;
  tn_diag_init(&d);
  int n = tn_skelmap_set_load_dir(dir, &d, set);
  tn_cli_print_diag(&d);
  tn_diag_free(&d);
  if (n < 0) {
    fprintf(stderr, "tendon: %s: %s\n", dir, tn_strerror(n));
    return TN_EXIT_FAIL;
  }
  const char *name = opt ? opt : rig->source_map;
  if (name) {
    int i = tn_skelmap_set_find(*set, name);
    if (i < 0) {
      if (opt)
        return tn_cli_usage_error(cmd,
                                  "--source-map: '%s' is neither a file nor "
                                  "a map in %s",
                                  opt, dir);
      fprintf(stderr, "tendon: %s: source_map '%s' is not a map in %s\n",
              rig->path, name, dir);
      return TN_EXIT_FAIL;
    }
    if (tn_skelmap_source_map((*set)->maps[i], c->skel, srcmap) <= 0) {
      fprintf(stderr, "tendon: %s: the map %s finds none of its joints\n", in,
              name);
      return TN_EXIT_FAIL;
    }
    return 0;
  }
  if (tn_skelmap_detect_source_map(*set, c->skel, srcmap, NULL) < 0) {
    fprintf(stderr,
            "tendon: %s: no skeleton map in %s matches its joint names; "
            "name one with --source-map\n",
            in, dir);
    return TN_EXIT_FAIL;
  }
  return 0;
}

int tn_cli_retarget(const tn_clip *c, const tn_retarget_source_map *srcmap,
                    const tn_rig *rig, const tn_retarget_opts *ro, int use_ik,
                    tn_traj **out, tn_retarget_report *rep,
                    tn_cli_ik_result *ik) {
  tn_retarget_ik_group groups[TN_RT_IK_MAX_GROUPS];
  int n = 0;
  if (ik)
    memset(ik, 0, sizeof *ik);
  if (use_ik) {
    /* Groups whose bones the source lacks are left out, not an error: a clip
     * without feet still plays its arms. */
    tn_retarget_ik_group all[TN_RT_IK_MAX_GROUPS];
    int k = tn_rig_ik_groups(rig, all, TN_RT_IK_MAX_GROUPS);
    if (k < 0)
      return k;
    for (int g = 0; g < k; g++)
      if (srcmap->joint[all[g].target_bone] >= 0 &&
          srcmap->joint[all[g].base_bone] >= 0)
      {
        if (ik)
          ik->rig_group[n] = g;
        groups[n++] = all[g];
      }
  }
  tn_retarget_ik_opts io;
  tn_retarget_ik_opts_init(&io);
  return tn_retarget_run_ik(c, srcmap, tn_rig_retarget(rig), ro, groups, n, &io,
                            out, rep, ik ? &ik->report : NULL);
}

static const char *group_name(const tn_rig *rig, const tn_cli_ik_result *ik,
                              int g) {
  int k = ik->rig_group[g];
  return k >= 0 && k < rig->n_ik ? tn_rig_ik_name(rig, k) : "?";
}

void tn_cli_print_ik_report(FILE *f, const tn_rig *rig,
                            const tn_cli_ik_result *ik) {
  const tn_retarget_ik_report *irep = &ik->report;
  for (int g = 0; g < irep->n_groups; g++) {
    const tn_retarget_ik_group_report *r = &irep->groups[g];
    fprintf(f,
            "tendon: ik %s: scale %.3f, %d/%d frames within tolerance, max "
            "error %.3f mm, mean %.3f mm",
            group_name(rig, ik, g), r->scale, r->frames_ok, r->frames,
            r->max_err_m * 1e3, r->mean_err_m * 1e3);
    if (r->contacts)
      fprintf(f, ", %d contacts held over %d frames", r->contacts,
              r->contact_frames);
    fputc('\n', f);
  }
}

void tn_cli_print_ik_json(FILE *f, const tn_rig *rig,
                          const tn_cli_ik_result *ik) {
  const tn_retarget_ik_report *irep = &ik->report;
  fputc('[', f);
  for (int g = 0; g < irep->n_groups; g++) {
    const tn_retarget_ik_group_report *r = &irep->groups[g];
    fprintf(f, "%s{\"group\": ", g ? ", " : "");
    tn_cli_json_str(f, group_name(rig, ik, g));
    fprintf(f,
            ", \"scale\": %.6f, \"frames\": %d, \"frames_ok\": %d, "
            "\"max_err_m\": %.3e, \"mean_err_m\": %.3e, \"contacts\": %d, "
            "\"contact_frames\": %d}",
            r->scale, r->frames, r->frames_ok, r->max_err_m, r->mean_err_m,
            r->contacts, r->contact_frames);
  }
  fputc(']', f);
}
