/* Skeleton naming maps: loading config/skeletons/NAME.yaml and picking the
 * map that best fits a skeleton's joint names. Detection is by names only,
 * never by geometry: conventions differ in what they call a joint, and the
 * retargeter normalises rest poses separately. */
#include "rig/skelmap.h"

#include "core/alloc.h"
#include "core/err.h"
#include "rig/rig_yaml.h"

#include <dirent.h>
#include <stdlib.h>
#include <string.h>

#define MAX_FILE (1u << 20)
#define MAX_DETECT 32

static const char *const top_keys[] = {"name", "description", "detect", "bones",
                                       NULL};

void tn_skelmap_free(tn_skelmap *m) {
  if (!m)
    return;
  for (int b = 0; b < TN_BONE_COUNT; b++)
    for (int k = 0; k < m->n_cand[b]; k++)
      tn_free(m->cand[b][k]);
  for (int k = 0; k < m->n_detect; k++)
    tn_free(m->detect[k]);
  tn_free(m->detect);
  tn_free(m->name);
  tn_free(m->description);
  tn_free(m->path);
  tn_free(m);
}

/* A joint name as written in a BVH: no spaces, printable. */
static int valid_joint_name(const char *s) {
  size_t n = strlen(s);
  if (n == 0 || n > 255)
    return 0;
  for (size_t i = 0; i < n; i++)
    if ((unsigned char)s[i] <= ' ' || (unsigned char)s[i] == 127)
      return 0;
  return 1;
}

static void add_cand(tn_rig_yaml *y, tn_skelmap *m, int b, struct fy_node *v,
                     struct fy_node *at) {
  const char *s;
  if (tn_rig_yaml_str(y, v, at, "joint name", &s))
    return;
  if (!valid_joint_name(s)) {
    tn_rig_yaml_error(y, v, at,
                      "joint name must be 1..255 characters without "
                      "spaces");
    return;
  }
  if (m->n_cand[b] >= TN_SKELMAP_MAX_CANDIDATES) {
    tn_rig_yaml_error(y, v, at, "at most %d candidate names per bone",
                      TN_SKELMAP_MAX_CANDIDATES);
    return;
  }
  char *c = tn_rig_yaml_strdup(y, s);
  if (c)
    m->cand[b][m->n_cand[b]++] = c;
}

static void read_map(tn_rig_yaml *y, tn_skelmap *m, struct fy_node *root) {
  if (!tn_rig_yaml_is_map(root)) {
    tn_rig_yaml_error(y, root, NULL,
                      "a skeleton map is a mapping {name, description, detect, "
                      "bones}; this document is %s",
                      tn_rig_yaml_kind(root));
    return;
  }
  tn_rig_yaml_keys(y, root, "the skeleton map", top_keys);
  struct fy_node *kn;
  struct fy_node *v = tn_rig_yaml_get(y, root, "name", &kn);
  const char *s;
  if (!kn)
    tn_rig_yaml_error(y, root, NULL, "the skeleton map needs a 'name'");
  else if (!tn_rig_yaml_str(y, v, kn, "name", &s))
    m->name = tn_rig_yaml_strdup(y, s);
  v = tn_rig_yaml_get(y, root, "description", &kn);
  if (kn && !tn_rig_yaml_is_null(v) &&
      !tn_rig_yaml_str(y, v, kn, "description", &s)) {
    tn_free(m->description);
    m->description = tn_rig_yaml_strdup(y, s);
  }
  v = tn_rig_yaml_get(y, root, "detect", &kn);
  if (kn && !tn_rig_yaml_is_null(v)) {
    int n = tn_rig_yaml_is_seq(v) ? fy_node_sequence_item_count(v) : -1;
    if (n < 0 || n > MAX_DETECT) {
      tn_rig_yaml_error(y, v, kn,
                        "'detect' must be a list of at most %d joint "
                        "names",
                        MAX_DETECT);
    } else if (n > 0) {
      m->detect = tn_calloc((size_t)n, sizeof *m->detect);
      if (!m->detect) {
        y->nomem = 1;
        return;
      }
      void *it = NULL;
      struct fy_node *c;
      while (m->n_detect < n && (c = tn_rig_yaml_next_item(y, v, &it))) {
        struct fy_node *cv = tn_rig_yaml_deref(y, c);
        if (tn_rig_yaml_str(y, cv, c, "detect name", &s))
          continue;
        char *d = tn_rig_yaml_strdup(y, s);
        if (d)
          m->detect[m->n_detect++] = d;
      }
    }
  }
  v = tn_rig_yaml_get(y, root, "bones", &kn);
  if (!kn) {
    tn_rig_yaml_error(y, root, NULL,
                      "the skeleton map needs 'bones' "
                      "(canonical bone: joint name)");
    return;
  }
  if (!tn_rig_yaml_is_map(v)) {
    tn_rig_yaml_error(y, v, kn,
                      "'bones' must be a mapping of canonical bone: "
                      "joint name or [names], not %s",
                      tn_rig_yaml_kind(v));
    return;
  }
  const char *bone_names[TN_BONE_COUNT + 1];
  for (int i = 0; i < TN_BONE_COUNT; i++)
    bone_names[i] = tn_bone_name(i);
  bone_names[TN_BONE_COUNT] = NULL;
  void *it = NULL;
  struct fy_node_pair *p;
  while ((p = tn_rig_yaml_next_pair(y, v, &it)) != NULL) {
    struct fy_node *k = fy_node_pair_key(p);
    struct fy_node *val = tn_rig_yaml_deref(y, fy_node_pair_value(p));
    const char *bn;
    if (tn_rig_yaml_str(y, k, NULL, "bone", &bn))
      continue;
    int b = tn_bone_parse(bn);
    if (b < 0) {
      const char *near = tn_rig_did_you_mean(bn, bone_names);
      if (near)
        tn_rig_yaml_error(y, k, NULL,
                          "unknown canonical bone '%s'; did you mean '%s'?", bn,
                          near);
      else
        tn_rig_yaml_error(y, k, NULL, "unknown canonical bone '%s'", bn);
      continue;
    }
    if (tn_rig_yaml_is_seq(val)) {
      void *it2 = NULL;
      struct fy_node *c;
      if (fy_node_sequence_item_count(val) < 1)
        tn_rig_yaml_error(y, val, k, "bone '%s' lists no joint names", bn);
      while ((c = tn_rig_yaml_next_item(y, val, &it2)) != NULL)
        add_cand(y, m, b, tn_rig_yaml_deref(y, c), c);
    } else if (!tn_rig_yaml_is_null(val)) {
      add_cand(y, m, b, val, k);
    }
  }
  if (!y->errors && m->n_cand[TN_BONE_HIPS] == 0)
    tn_rig_yaml_error(y, v, kn, "the skeleton map must name the 'hips' joint");
}

int tn_skelmap_load_mem(const char *buf, size_t len, const char *path,
                        tn_diag *d, tn_skelmap **out) {
  *out = NULL;
  if (len > MAX_FILE) {
    tn_diag_error(d, path, 0, 0, "file larger than %u bytes", MAX_FILE);
    return TN_ELIMIT;
  }
  tn_skelmap *m = tn_calloc(1, sizeof *m);
  if (!m)
    return TN_ENOMEM;
  m->description = tn_strdup("");
  m->path = tn_strdup(path ? path : "");
  if (!m->description || !m->path) {
    tn_skelmap_free(m);
    return TN_ENOMEM;
  }
  tn_rig_yaml y;
  int rc = tn_rig_yaml_parse(&y, path, d, buf ? buf : "", buf ? len : 0);
  if (rc == 0) {
    struct fy_node *root = fy_document_root(y.doc);
    if (!root)
      tn_rig_yaml_error(&y, NULL, NULL, "empty skeleton map");
    else
      read_map(&y, m, tn_rig_yaml_deref(&y, root));
    rc = y.nomem ? TN_ENOMEM : y.errors ? TN_EPARSE : 0;
  }
  tn_rig_yaml_done(&y);
  if (rc) {
    tn_skelmap_free(m);
    return rc;
  }
  *out = m;
  return 0;
}

int tn_skelmap_load_file(const char *path, tn_diag *d, tn_skelmap **out) {
  *out = NULL;
  char *buf;
  size_t len;
  int rc = tn_rig_yaml_read_file(path, MAX_FILE, d, &buf, &len);
  if (rc)
    return rc;
  rc = tn_skelmap_load_mem(buf, len, path, d, out);
  tn_free(buf);
  return rc;
}

int tn_skelmap_name_match(const char *joint, const char *cand) {
  if (!joint || !cand)
    return 0;
  if (!strcmp(joint, cand))
    return 1;
  /* Exporters prefix a namespace ("mixamorig:Hips", "Armature|Hips"). */
  const char *c = strrchr(joint, ':');
  const char *bar = strrchr(joint, '|');
  if (bar && (!c || bar > c))
    c = bar;
  return c && !strcmp(c + 1, cand);
}

static int find_name(const char *const *names, int n, const char *cand) {
  for (int i = 0; i < n; i++)
    if (names[i] && tn_skelmap_name_match(names[i], cand))
      return i;
  return -1;
}

/* One resolution pass; also sums the candidate ranks. A joint plays one
 * bone at most: candidate lists may overlap (Blender's "spine" is the hips
 * of some armatures and the spine of others), and the bone earlier in
 * canonical order keeps it. */
static int resolve(const tn_skelmap *m, const char *const *names, int n,
                   int *joint_of_bone, int *rank_sum) {
  int found = 0, ranks = 0;
  for (int b = 0; b < TN_BONE_COUNT; b++) {
    joint_of_bone[b] = -1;
    for (int k = 0; k < m->n_cand[b]; k++) {
      int j = find_name(names, n, m->cand[b][k]);
      for (int q = 0; j >= 0 && q < b; q++)
        if (joint_of_bone[q] == j)
          j = -1;
      if (j >= 0) {
        joint_of_bone[b] = j;
        found++;
        ranks += k;
        break;
      }
    }
  }
  if (rank_sum)
    *rank_sum = ranks;
  return found;
}

int tn_skelmap_resolve(const tn_skelmap *m, const char *const *names, int n,
                       int *joint_of_bone) {
  return resolve(m, names, n, joint_of_bone, NULL);
}

tn_skelmap_score tn_skelmap_score_names(const tn_skelmap *m,
                                        const char *const *names, int n) {
  tn_skelmap_score s;
  int jb[TN_BONE_COUNT];
  s.found = resolve(m, names, n, jb, &s.rank_sum);
  s.detect_hits = 0;
  for (int k = 0; k < m->n_detect; k++)
    s.detect_hits += find_name(names, n, m->detect[k]) >= 0;
  s.fraction = (double)s.found / TN_BONE_COUNT;
  return s;
}

/* Joint names of a skeleton with End Sites as NULL, in joint order. */
static const char **skeleton_names(const tn_skeleton *s) {
  if (!s || s->n_joints <= 0)
    return NULL;
  const char **names = tn_calloc((size_t)s->n_joints, sizeof *names);
  if (!names)
    return NULL;
  for (int i = 0; i < s->n_joints; i++)
    names[i] = s->joints[i].end_site ? NULL : s->joints[i].name;
  return names;
}

int tn_skelmap_resolve_skeleton(const tn_skelmap *m, const tn_skeleton *s,
                                int *joint_of_bone) {
  for (int b = 0; b < TN_BONE_COUNT; b++)
    joint_of_bone[b] = -1;
  const char **names = skeleton_names(s);
  if (!names)
    return s && s->n_joints > 0 ? TN_ENOMEM : 0;
  int found = resolve(m, names, s->n_joints, joint_of_bone, NULL);
  tn_free(names);
  return found;
}

int tn_skelmap_set_new(tn_skelmap_set **out) {
  *out = tn_calloc(1, sizeof **out);
  return *out ? 0 : TN_ENOMEM;
}

int tn_skelmap_set_add(tn_skelmap_set *set, tn_skelmap *m) {
  tn_skelmap **n = tn_reallocarray(set->maps, (size_t)set->n + 1, sizeof *n);
  if (!n) {
    tn_skelmap_free(m);
    return TN_ENOMEM;
  }
  set->maps = n;
  set->maps[set->n++] = m;
  return 0;
}

void tn_skelmap_set_free(tn_skelmap_set *set) {
  if (!set)
    return;
  for (int i = 0; i < set->n; i++)
    tn_skelmap_free(set->maps[i]);
  tn_free(set->maps);
  tn_free(set);
}

static int cmp_str(const void *a, const void *b) {
  return strcmp(*(char *const *)a, *(char *const *)b);
}

int tn_skelmap_set_load_dir(const char *dir, tn_diag *d, tn_skelmap_set **out) {
  *out = NULL;
  DIR *dp = opendir(dir);
  if (!dp) {
    tn_diag_error(d, dir, 0, 0, "cannot open folder");
    return TN_ENOENT;
  }
  char **files = NULL;
  int nf = 0, rc = 0;
  struct dirent *e;
  while ((e = readdir(dp)) != NULL && nf < 1000) {
    size_t l = strlen(e->d_name);
    if (l < 6 || strcmp(e->d_name + l - 5, ".yaml") || e->d_name[0] == '.')
      continue;
    char **nfiles = tn_reallocarray(files, (size_t)nf + 1, sizeof *files);
    if (!nfiles) {
      rc = TN_ENOMEM;
      break;
    }
    files = nfiles;
    size_t pl = strlen(dir) + l + 2;
    files[nf] = tn_malloc(pl);
    if (!files[nf]) {
      rc = TN_ENOMEM;
      break;
    }
    snprintf(files[nf], pl, "%s/%s", dir, e->d_name);
    nf++;
  }
  closedir(dp);
  if (!rc)
    qsort(files, (size_t)nf, sizeof *files, cmp_str);
  tn_skelmap_set *set = NULL;
  if (!rc)
    rc = tn_skelmap_set_new(&set);
  for (int i = 0; i < nf && !rc; i++) {
    tn_skelmap *m;
    int r = tn_skelmap_load_file(files[i], d, &m);
    if (r == TN_ENOMEM)
      rc = r;
    else if (r == 0)
      rc = tn_skelmap_set_add(set, m);
  }
  for (int i = 0; i < nf; i++)
    tn_free(files[i]);
  tn_free(files);
  if (rc) {
    tn_skelmap_set_free(set);
    return rc;
  }
  *out = set;
  return set->n;
}

static int better(const tn_skelmap_score *a, const tn_skelmap_score *b) {
  if (a->found != b->found)
    return a->found > b->found;
  if (a->detect_hits != b->detect_hits)
    return a->detect_hits > b->detect_hits;
  return a->rank_sum < b->rank_sum;
}

int tn_skelmap_detect(const tn_skelmap_set *set, const char *const *names,
                      int n, tn_skelmap_score *score) {
  int best = TN_ENOENT;
  tn_skelmap_score bs = {0, 0, 0, 0.0};
  for (int i = 0; set && i < set->n; i++) {
    tn_skelmap_score s = tn_skelmap_score_names(set->maps[i], names, n);
    int jb[TN_BONE_COUNT];
    resolve(set->maps[i], names, n, jb, NULL);
    if (jb[TN_BONE_HIPS] < 0)
      continue;
    if (best < 0 || better(&s, &bs)) {
      best = i;
      bs = s;
    }
  }
  if (score)
    *score = bs;
  return best;
}

int tn_skelmap_detect_skeleton(const tn_skelmap_set *set, const tn_skeleton *s,
                               tn_skelmap_score *score) {
  const char **names = skeleton_names(s);
  if (!names) {
    if (score)
      memset(score, 0, sizeof *score);
    return s && s->n_joints > 0 ? TN_ENOMEM : TN_ENOENT;
  }
  int r = tn_skelmap_detect(set, names, s->n_joints, score);
  tn_free(names);
  return r;
}

int tn_skelmap_set_find(const tn_skelmap_set *set, const char *name) {
  for (int i = 0; set && name && i < set->n; i++) {
    const tn_skelmap *m = set->maps[i];
    if (m->name && !strcmp(m->name, name))
      return i;
    /* The file's base name, without folder and ".yaml". */
    const char *b = strrchr(m->path, '/');
    b = b ? b + 1 : m->path;
    size_t l = strlen(b);
    if (l > 5 && !strcmp(b + l - 5, ".yaml") && strlen(name) == l - 5 &&
        !strncmp(b, name, l - 5))
      return i;
  }
  return TN_ENOENT;
}

int tn_skelmap_source_map(const tn_skelmap *m, const tn_skeleton *s,
                          tn_retarget_source_map *out) {
  tn_retarget_source_map_init(out);
  out->name = m->name;
  int found = tn_skelmap_resolve_skeleton(m, s, out->joint);
  return found;
}

int tn_skelmap_detect_source_map(const tn_skelmap_set *set,
                                 const tn_skeleton *s,
                                 tn_retarget_source_map *out,
                                 tn_skelmap_score *score) {
  tn_retarget_source_map_init(out);
  int i = tn_skelmap_detect_skeleton(set, s, score);
  if (i < 0)
    return i;
  int r = tn_skelmap_source_map(set->maps[i], s, out);
  return r < 0 ? r : i;
}
