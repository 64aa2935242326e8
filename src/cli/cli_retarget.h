/* What `tendon retarget` and `tendon play` share: finding the skeleton-map
 * folder, choosing the source map for a clip, loading a rig with its
 * diagnostics printed, and running the retargeting pipeline (rotation
 * mapping, the rig's IK groups unless turned off, limits). */
#ifndef TN_CLI_RETARGET_H
#define TN_CLI_RETARGET_H

#include "core/traj.h"
#include "motion/clip.h"
#include "motion/retarget.h"
#include "motion/retarget_ik.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <stddef.h>
#include <stdio.h>

/* The skeleton-map folder: opt, $TENDON_SKELETONS, the rig's ../skeletons
 * (rig_path may be NULL), ./config/skeletons, the installed maps, the
 * source tree's. Writes into buf; NULL if none exists. */
const char *tn_cli_find_skeletons(const char *opt, const char *rig_path,
                                  char *buf, size_t n);

/* Load a rig, printing its diagnostics. 0, or -1 after printing. */
int tn_cli_load_rig(const char *path, tn_rig **r);

/* Fill srcmap for the clip: opt (a file, or a map name in dir), the rig's
 * source_map, or detection. Keeps whatever owns the map's name alive in
 * *set / *single (free both). 0, or TN_EXIT_FAIL / TN_EXIT_USAGE after
 * printing. */
int tn_cli_pick_source_map(const char *cmd, const char *opt, const char *dir,
                           const tn_rig *rig, const tn_clip *c, const char *in,
                           tn_skelmap_set **set, tn_skelmap **single,
                           tn_retarget_source_map *srcmap);

/* What the IK groups did: the pipeline's report, and for each of its
 * groups the index of the rig's IK group it came from (groups whose bones
 * the source lacks are left out). */
typedef struct tn_cli_ik_result {
  tn_retarget_ik_report report;
  int rig_group[TN_RT_IK_MAX_GROUPS];
} tn_cli_ik_result;

/* Retarget c onto rig: tn_retarget_run_ik with the rig's IK groups (none
 * when use_ik is 0). rep must be zeroed by the caller and freed with
 * tn_retarget_report_free; ik may be NULL. Returns 0 or a TN_E code
 * (nothing printed). */
int tn_cli_retarget(const tn_clip *c, const tn_retarget_source_map *srcmap,
                    const tn_rig *rig, const tn_retarget_opts *ro, int use_ik,
                    tn_traj **out, tn_retarget_report *rep,
                    tn_cli_ik_result *ik);

/* One line per IK group ("tendon: ik l_foot: scale 0.444, 1201/1201 frames
 * within tolerance, max error 0.010 mm, ..., 6 contacts held over 530
 * frames"). */
void tn_cli_print_ik_report(FILE *f, const tn_rig *rig,
                            const tn_cli_ik_result *ik);
/* The same as a JSON array (no trailing newline). */
void tn_cli_print_ik_json(FILE *f, const tn_rig *rig,
                          const tn_cli_ik_result *ik);

#endif
