/* Internal to src/rig: a thin layer over libfyaml's document API for the
 * rig and skeleton-map loaders. It turns libfyaml's own parse errors into
 * tn_diag messages, gives every node a 1-based line:col, and holds the typed
 * getters that report "expected a number, got 'fast'" in one place. It does
 * not know any schema. Not installed as public API. */
#ifndef TN_RIG_RIG_YAML_H
#define TN_RIG_RIG_YAML_H

#include "core/diag.h"

#include <libfyaml.h>
#include <stddef.h>

typedef struct tn_rig_yaml {
  const char *path;
  tn_diag *d;
  int errors;          /* errors reported through this context */
  int nomem;           /* an allocation failed somewhere */
  long budget;         /* node visits left; aliases could otherwise multiply */
  int budget_reported; /* "too many nodes" said once */
  struct fy_document *doc;
  const char *buf; /* the text being parsed, for positions */
  size_t len;
  /* Single-quoted scalars with '' escapes, unescaped here (see
   * tn_rig_yaml_text); owned, freed by tn_rig_yaml_done. */
  struct tn_rig_yaml_sq *sq;
  int n_sq, cap_sq;
} tn_rig_yaml;

/* Parse buf. 0 with y->doc set (maybe NULL root for an empty document), or
 * TN_EPARSE after reporting libfyaml's errors into y->d, or TN_ENOMEM. */
int tn_rig_yaml_parse(tn_rig_yaml *y, const char *path, tn_diag *d,
                      const char *buf, size_t len);
void tn_rig_yaml_done(tn_rig_yaml *y);
/* Read a whole file ("-" is stdin) into a malloc'ed NUL-terminated buffer,
 * refusing files larger than max_bytes. 0, TN_ENOENT, TN_EACCESS, TN_EIO,
 * TN_ELIMIT, TN_ENOMEM (reported into d as "path: reason"). */
int tn_rig_yaml_read_file(const char *path, size_t max_bytes, tn_diag *d,
                          char **buf, size_t *len);

/* Resolve an alias (NULL stays NULL); reports and returns NULL when it cannot
 * be resolved. */
struct fy_node *tn_rig_yaml_deref(tn_rig_yaml *y, struct fy_node *n);
/* 1-based position of a node: a scalar's own token (its opening quote when
 * quoted), a flow collection's opening bracket, a block sequence's first
 * '-', a block mapping's first key; 0,0 when there is none (an empty
 * collection). */
void tn_rig_yaml_loc(const tn_rig_yaml *y, struct fy_node *n, int *line,
                     int *col);
/* Report at n, or at fallback when n has no position. */
#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
void tn_rig_yaml_error(tn_rig_yaml *y, struct fy_node *n,
                       struct fy_node *fallback, const char *fmt, ...);
#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
void tn_rig_yaml_warning(tn_rig_yaml *y, struct fy_node *n,
                         struct fy_node *fallback, const char *fmt, ...);

/* One node visit; 0 while the budget lasts, -1 after (reported once). */
int tn_rig_yaml_spend(tn_rig_yaml *y);

/* "a mapping", "a sequence", "a string", "nothing". */
const char *tn_rig_yaml_kind(struct fy_node *n);
/* An absent value, empty plain scalar, or plain ~ / null / Null / NULL. */
int tn_rig_yaml_is_null(struct fy_node *n);
int tn_rig_yaml_is_map(struct fy_node *n);
int tn_rig_yaml_is_seq(struct fy_node *n);
/* The scalar's text (NUL-terminated, owned by the document or by y), or
 * NULL when n is not a scalar or its text contains a NUL byte. */
const char *tn_rig_yaml_text(tn_rig_yaml *y, struct fy_node *n);

/* Typed reads of a value for key `what`; each reports its own error and
 * returns -1, or 0 with *out set. */
int tn_rig_yaml_str(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                    const char *what, const char **out);
int tn_rig_yaml_num(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                    const char *what, double *out);
/* Integer in [lo, hi]; accepts decimal and 0x hex. */
int tn_rig_yaml_int(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                    const char *what, long lo, long hi, long *out);
/* Three numbers [x, y, z]. */
int tn_rig_yaml_vec3(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                     const char *what, double out[3]);
/* One of the NULL-terminated words; *out gets its index. Reports
 * "did you mean" for a near miss. */
int tn_rig_yaml_word(tn_rig_yaml *y, struct fy_node *n, struct fy_node *at,
                     const char *what, const char *const *words, int *out);

/* Report every key of map that is not in allowed (NULL-terminated), with a
 * "did you mean" for near misses, and every non-scalar key. `what` names the
 * mapping in messages ("joint 'neck'"). */
void tn_rig_yaml_keys(tn_rig_yaml *y, struct fy_node *map, const char *what,
                      const char *const *allowed);
/* The value under key (alias resolved), or NULL; *key_node gets the key node
 * (NULL when absent) so callers can tell "absent" from "null". */
struct fy_node *tn_rig_yaml_get(tn_rig_yaml *y, struct fy_node *map,
                                const char *key, struct fy_node **key_node);

/* Iterate a mapping's pairs / a sequence's items with the budget applied. */
struct fy_node_pair *tn_rig_yaml_next_pair(tn_rig_yaml *y, struct fy_node *map,
                                           void **iter);
struct fy_node *tn_rig_yaml_next_item(tn_rig_yaml *y, struct fy_node *seq,
                                      void **iter);

/* Copy a string, recording a failure in y->nomem. */
char *tn_rig_yaml_strdup(tn_rig_yaml *y, const char *s);

#endif
