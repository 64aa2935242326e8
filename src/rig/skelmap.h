/* Skeleton naming maps (config/skeletons/NAME.yaml): for each canonical bone
 * (tn_bone, motion/retarget.h) the joint names one mocap convention uses for
 * it, and detection of the convention from a skeleton's joint names. This file
 * does not know rest poses or rotations; the retargeter does.
 * A loaded map or set is immutable and may be shared between threads. */
#ifndef TN_RIG_SKELMAP_H
#define TN_RIG_SKELMAP_H

#include "core/diag.h"
#include "motion/retarget.h"
#include "motion/skeleton.h"
#include "rig/rig.h"

#define TN_SKELMAP_MAX_CANDIDATES 8

typedef struct tn_skelmap {
  char *name;        /* owned: the map's `name` ("cmu_mb") */
  char *description; /* owned, "" when absent */
  char *path;        /* owned, where it was loaded from */
  /* Candidate joint names per bone, first match wins; n_cand[b] may be 0. */
  char *cand[TN_BONE_COUNT][TN_SKELMAP_MAX_CANDIDATES]; /* owned */
  int n_cand[TN_BONE_COUNT];
  /* Names typical of this convention only; break ties between maps that
   * find the same number of bones. */
  char **detect; /* owned */
  int n_detect;
} tn_skelmap;

/* Load one map. 0; or TN_EPARSE (errors in d), TN_ENOMEM, TN_ENOENT/TN_EIO
 * for an unreadable file. *out NULL on failure. d may be NULL. */
int tn_skelmap_load_mem(const char *buf, size_t len, const char *path,
                        tn_diag *d, tn_skelmap **out);
int tn_skelmap_load_file(const char *path, tn_diag *d, tn_skelmap **out);
void tn_skelmap_free(tn_skelmap *m);

/* Does a source joint name match a candidate? Exact match, or match of the
 * part after the last ':' (so "mixamorig:Hips" matches "Hips"). */
int tn_skelmap_name_match(const char *joint_name, const char *candidate);

/* For every canonical bone, the index in names[0..n-1] of its joint, or -1;
 * joint_of_bone has TN_BONE_COUNT entries. Each joint plays at most one bone
 * (the first in canonical order whose candidates name it). Returns the
 * number of bones found.
 * NULL entries in names are skipped (End Sites, say). */
int tn_skelmap_resolve(const tn_skelmap *m, const char *const *names, int n,
                       int *joint_of_bone);

/* The same against a skeleton's joints (End Sites skipped). */
int tn_skelmap_resolve_skeleton(const tn_skelmap *m, const tn_skeleton *s,
                                int *joint_of_bone);

/* How well a map fits a skeleton. Maps compare by found (more is better),
 * then detect_hits, then rank_sum (lower: more first-choice candidates). */
typedef struct tn_skelmap_score {
  int found;       /* canonical bones found, 0..TN_BONE_COUNT */
  int detect_hits; /* entries of detect[] present */
  int rank_sum;    /* sum over found bones of the candidate's position */
  double fraction; /* found / TN_BONE_COUNT */
} tn_skelmap_score;

tn_skelmap_score tn_skelmap_score_names(const tn_skelmap *m,
                                        const char *const *names, int n);

/* A set of maps, typically every *.yaml in config/skeletons. */
typedef struct tn_skelmap_set {
  tn_skelmap **maps; /* owned */
  int n;
} tn_skelmap_set;

/* Load every *.yaml in dir (sorted by file name). Files that fail are
 * reported into d and left out; returns the number loaded (>= 0), or
 * TN_ENOENT when dir cannot be opened, TN_ENOMEM. *out is always a valid
 * set (maybe empty) when the return is >= 0. */
int tn_skelmap_set_load_dir(const char *dir, tn_diag *d, tn_skelmap_set **out);
/* Add a loaded map to the set, which takes ownership. 0 or TN_ENOMEM (then m
 * is freed). */
int tn_skelmap_set_add(tn_skelmap_set *set, tn_skelmap *m);
/* A new empty set. 0 or TN_ENOMEM. */
int tn_skelmap_set_new(tn_skelmap_set **out);
void tn_skelmap_set_free(tn_skelmap_set *set);

/* The best map for these joint names: its index, with its score in *score
 * (may be NULL); TN_ENOENT when the set is empty or no map finds even the
 * hips. */
int tn_skelmap_detect(const tn_skelmap_set *set, const char *const *names,
                      int n, tn_skelmap_score *score);
int tn_skelmap_detect_skeleton(const tn_skelmap_set *set, const tn_skeleton *s,
                               tn_skelmap_score *score);
/* Fill a tn_retarget_source_map for skeleton s with map m (out->name
 * borrows m->name). Returns the number of bones found. */
int tn_skelmap_source_map(const tn_skelmap *m, const tn_skeleton *s,
                          tn_retarget_source_map *out);
/* Detect the best map of set for s and fill out with it: returns the map's
 * index (score in *score, may be NULL), or TN_ENOENT (out all -1). */
int tn_skelmap_detect_source_map(const tn_skelmap_set *set,
                                 const tn_skeleton *s,
                                 tn_retarget_source_map *out,
                                 tn_skelmap_score *score);

/* The map called name (its `name`, or its file's base name), or TN_ENOENT. */
int tn_skelmap_set_find(const tn_skelmap_set *set, const char *name);

#endif
