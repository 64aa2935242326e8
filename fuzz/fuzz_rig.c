/* Fuzz target for the rig file loader and the skeleton-map loader: any
 * bytes must come back as 0 or a TN_E code with the diagnostics, never a
 * crash, hang or unbounded allocation. On success the loaded rig must keep
 * the promises of rig.h (parents first, rest inside limits, unit axes,
 * channel ranges containing zero, park inside the channel range and the
 * joint's limits, limits the streamer can stream, fault thresholds inside
 * their documented ranges); a broken promise aborts. */
#include "core/diag.h"
#include "core/err.h"
#include "hw/safety.h"
#include "rig/rig.h"
#include "rig/skelmap.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_rig(const tn_rig *r) {
  if (r->n_joints < 1 || r->rate_hz <= 0)
    abort();
  int roots = 0;
  for (int i = 0; i < r->n_joints; i++) {
    const tn_rig_joint *j = &r->joints[i];
    if (j->parent >= i)
      abort();
    roots += j->parent < 0;
    if (j->type == TN_RIG_REVOLUTE) {
      double n = sqrt(j->axis.x * j->axis.x + j->axis.y * j->axis.y +
                      j->axis.z * j->axis.z);
      if (fabs(n - 1) > 1e-9 || !(j->min_rad < j->max_rad) ||
          j->rest_rad < j->min_rad - 1e-9 || j->rest_rad > j->max_rad + 1e-9 ||
          !(j->vel_rad_s > 0) || !(j->acc_rad_s2 > 0))
        abort();
      tn_safety_limits lim = {j->min_rad, j->max_rad, j->vel_rad_s,
                              j->acc_rad_s2};
      if (tn_safety_limits_streamable(&lim, r->rate_hz, NULL, NULL, 0) ||
          !(j->track_rad > 0) || j->track_rad > 2 * M_PI + 1e-12)
        abort();
    }
  }
  const tn_rig_safety *sf = &r->safety;
  if (!(sf->tracking_rad > 0) || !(sf->tracking_s > 0) || sf->tracking_s > 10 ||
      !(sf->park_s >= 0) || sf->park_s > 10 || !(sf->error_rate > 0) ||
      sf->error_rate > 1 || !(sf->error_window_s * r->rate_hz >= 1) ||
      sf->error_window_s > 60 || sf->max_errors < 1)
    abort();
  if (roots != 1)
    abort();
  for (int i = 0; i < r->n_channels; i++) {
    const tn_rig_channel *c = &r->channels[i];
    if (c->joint < 0 || c->joint >= r->n_joints || c->device < 0 ||
        c->device >= r->n_devices || !(c->min < c->max) || c->zero < c->min ||
        c->zero > c->max || c->units_per_rad == 0 || !(c->park >= c->min) ||
        !(c->park <= c->max) ||
        fabs(c->park_rad - (c->park - c->zero) / c->units_per_rad) > 1e-9)
      abort();
    for (int k = 0; k < i; k++)
      if (r->channels[k].device == c->device &&
          r->channels[k].channel == c->channel)
        abort();
  }
  for (int i = 0; i < r->n_maps; i++)
    if (r->maps[i].joint < 0 || r->maps[i].joint >= r->n_joints ||
        r->joints[r->maps[i].joint].type != TN_RIG_REVOLUTE)
      abort();
  for (int i = 0; i < r->n_devices; i++) {
    tn_hw_device_config cfg;
    if (tn_rig_device_config(r, i, &cfg) || !cfg.name || !cfg.driver ||
        !cfg.uri || tn_rig_uri_check(cfg.uri, NULL, 0))
      abort();
  }
  if (tn_retarget_rig_check(tn_rig_retarget(r), NULL))
    abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *r = NULL;
  int rc = tn_rig_load_mem((const char *)data, size, "fuzz.yaml", &d, &r);
  if (rc == 0) {
    check_rig(r);
    tn_rig_free(r);
  } else if (r != NULL || (rc == TN_EPARSE && d.n_errors == 0)) {
    abort(); /* a parse failure always says why */
  }
  tn_diag_free(&d);

  tn_skelmap *m = NULL;
  tn_diag_init(&d);
  rc = tn_skelmap_load_mem((const char *)data, size, "fuzz.yaml", &d, &m);
  if (rc == 0) {
    if (!m->name || m->n_cand[TN_BONE_HIPS] < 1)
      abort();
    const char *names[] = {"Hips", "Spine", "LeftArm", "mixamorig:Head"};
    int jb[TN_BONE_COUNT];
    int found = tn_skelmap_resolve(m, names, 4, jb);
    if (found < 0 || found > 4)
      abort();
    tn_skelmap_free(m);
  } else if (m != NULL) {
    abort();
  }
  tn_diag_free(&d);
  return 0;
}
