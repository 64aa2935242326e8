/* The emulator configuration of a rig device (see cli_sim.h). It knows the
 * emulators' option names; the emulators themselves know nothing of rigs. */
#include "cli/cli_sim.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static void add_opt(tn_cli_emu_config *e, const char *key, const char *value) {
  if (tn_hw_config_option(&e->cfg, key) ||
      e->cfg.n_options >= TN_CLI_EMU_MAX_OPTS)
    return;
  e->opts[e->cfg.n_options].key = key;
  e->opts[e->cfg.n_options].value = value;
  e->cfg.n_options++;
}

int tn_cli_emu_config_from_rig(const tn_rig *r, int i, int start_at_rest,
                               tn_cli_emu_config *out) {
  memset(out, 0, sizeof *out);
  int rc = tn_rig_device_config(r, i, &out->cfg);
  if (rc != 0)
    return rc;
  /* Room is kept for the options added below. */
  int n = out->cfg.n_options < TN_CLI_EMU_MAX_OPTS - 8 ? out->cfg.n_options
                                                       : TN_CLI_EMU_MAX_OPTS - 8;
  if (n > 0)
    memcpy(out->opts, out->cfg.options, (size_t)n * sizeof *out->opts);
  out->cfg.options = out->opts;
  out->cfg.n_options = n;
  size_t len = 0;
  double lo = HUGE_VAL, hi = -HUGE_VAL;
  long max_ch = -1;
  for (int c = 0; c < r->n_channels; c++) {
    const tn_rig_channel *ch = &r->channels[c];
    if (ch->device != i)
      continue;
    if (len + 16 < sizeof out->ids)
      len += (size_t)snprintf(out->ids + len, sizeof out->ids - len, "%s%ld",
                              len ? "," : "", ch->channel);
    lo = fmin(lo, ch->min);
    hi = fmax(hi, ch->max);
    if (ch->channel > max_ch)
      max_ch = ch->channel;
  }
  const char *drv = out->cfg.driver;
  if (len && (!strcmp(drv, "dynamixel") || !strcmp(drv, "feetech") ||
              !strcmp(drv, "lx16a")))
    add_opt(out, "ids", out->ids);
  if (strcmp(drv, "maestro") != 0 || max_ch < 0)
    return 0;
  /* A board with enough channels, whose own min/max settings let through
   * the ranges the rig uses (a factory Maestro would clamp below 992 us). */
  long boards[] = {6, 12, 18, 24}, need = 24;
  for (int k = 0; k < 4; k++)
    if (max_ch < boards[k]) {
      need = boards[k];
      break;
    }
  snprintf(out->channels, sizeof out->channels, "%ld", need);
  add_opt(out, "channels", out->channels);
  snprintf(out->min_qus, sizeof out->min_qus, "%ld",
           (long)floor(fmax(0, fmin(lo, 3968))));
  snprintf(out->max_qus, sizeof out->max_qus, "%ld",
           (long)ceil(fmin(16383, fmax(hi, 8000))));
  add_opt(out, "min_qus", out->min_qus);
  add_opt(out, "max_qus", out->max_qus);
  if (!start_at_rest)
    return 0;
  /* A hobby PWM servo cannot say where it is, so the soft start ramps from
   * the rest pose: start the emulated shafts there (through each channel's
   * calibration), not at the board's centre, or the first pulse would snap
   * them across faster than any joint limit. */
  long init[24] = {0};
  for (int k = 0; k < r->n_channels; k++) {
    const tn_rig_channel *c = &r->channels[k];
    if (c->device != i || c->channel >= 24)
      continue;
    double v = c->zero + c->units_per_rad * r->joints[c->joint].rest_rad;
    v = v < c->min ? c->min : v > c->max ? c->max : v;
    init[c->channel] = lround(v);
  }
  size_t il = 0;
  for (long ch = 0; ch < need && il + 8 < sizeof out->initial_qus; ch++)
    il += (size_t)snprintf(out->initial_qus + il, sizeof out->initial_qus - il,
                           "%s%ld", ch ? "," : "", init[ch]);
  add_opt(out, "initial_qus", out->initial_qus);
  return 0;
}
