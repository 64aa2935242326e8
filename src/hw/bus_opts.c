/* Bus-servo driver option and channel checks (see bus_opts.h). */
#include "hw/bus_opts.h"

#include "core/err.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int tn_bus_opt_choice(tn_dev *d, const char *key, const char *const *names,
                      int def, int *out) {
  const char *v = tn_hw_config_option(tn_dev_config(d), key);
  *out = def;
  if (!v)
    return 0;
  char list[128] = "";
  size_t w = 0;
  for (int i = 0; names[i]; i++) {
    if (strcmp(v, names[i]) == 0) {
      *out = i;
      return 0;
    }
    int k =
        snprintf(list + w, sizeof list - w, "%s%s", i ? ", " : "", names[i]);
    if (k > 0 && (size_t)k < sizeof list - w)
      w += (size_t)k;
  }
  return tn_dev_fail(d, TN_EINVAL, "%s: option %s: '%s' is not one of %s",
                     tn_dev_get_ops(d)->name, key, v, list);
}

/* Parse "1-6,9" into set[0..256); 0 or -1. */
static int parse_ids(const char *s, int max_id, unsigned char *set) {
  memset(set, 0, 256);
  if (!*s)
    return -1;
  for (;;) {
    char *end;
    long a = strtol(s, &end, 10), b;
    if (end == s || a < 0 || a > max_id)
      return -1;
    b = a;
    if (*end == '-') {
      s = end + 1;
      b = strtol(s, &end, 10);
      if (end == s || b < a || b > max_id)
        return -1;
    }
    for (long k = a; k <= b; k++)
      set[k] = 1;
    if (*end == '\0')
      return 0;
    if (*end != ',')
      return -1;
    s = end + 1;
  }
}

int tn_bus_check_channels(tn_dev *d) {
  const char *drv = tn_dev_get_ops(d)->name;
  int max_id = tn_dev_get_ops(d)->max_id;
  const char *ids = tn_hw_config_option(tn_dev_config(d), "ids");
  unsigned char set[256];
  if (ids && parse_ids(ids, max_id, set) < 0)
    return tn_dev_fail(d, TN_EINVAL,
                       "%s: option ids: '%s' is not a list "
                       "like 1-6,9 of ids in 0..%d",
                       drv, ids, max_id);
  int n = tn_dev_n_channels(d);
  for (int i = 0; i < n; i++) {
    const tn_dev_channel *c = tn_dev_channel_get(d, i);
    for (int j = 0; j < i; j++)
      if (tn_dev_channel_get(d, j)->id == c->id)
        return tn_dev_fail(d, TN_EINVAL,
                           "%s: channels %d and %d both drive "
                           "id %d",
                           drv, j, i, c->id);
    if (ids && !set[c->id])
      return tn_dev_fail(d, TN_EINVAL,
                         "%s: channel %d: id %d is not on the "
                         "bus (ids: %s)",
                         drv, i, c->id, ids);
  }
  return 0;
}

int tn_bus_encode(tn_dev *d, const tn_dev_channel *c, double angle_rad, long lo,
                  long hi, long *out) {
  int rc = tn_dev_channel_encode(c, angle_rad, out);
  if (rc < 0)
    return rc;
  if (*out < lo) {
    *out = lo;
    rc = 1;
  } else if (*out > hi) {
    *out = hi;
    rc = 1;
  }
  if (rc == 1)
    tn_dev_count_clamped(d);
  return 0;
}
