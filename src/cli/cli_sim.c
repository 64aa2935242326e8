/* The emulator configuration of a rig device (see cli_sim.h). It knows the
 * emulators' option names; the emulators themselves know nothing of rigs,
 * and this file decides nothing about where shafts start beyond handing
 * the rig's ranges and declared park values over. */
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

/* 1 when the rig file declared the channel's park value. The rig fills
 * park with the rest angle's encoding when the file is silent, and says
 * no more; a declared park equal to that encoding is taken as not declared
 * (the shaft then starts at a seeded pose, which is what the real board
 * would show for an unknown start anyway). */
static int park_declared(const tn_rig *r, const tn_rig_channel *c) {
  double at_rest = c->zero + c->units_per_rad * r->joints[c->joint].rest_rad;
  at_rest = at_rest < c->min ? c->min : at_rest > c->max ? c->max : at_rest;
  return fabs(c->park - at_rest) > 1e-9;
}

static const tn_rig_channel *channel_of(const tn_rig *r, int dev, long ch) {
  for (int k = 0; k < r->n_channels; k++)
    if (r->channels[k].device == dev && r->channels[k].channel == ch)
      return &r->channels[k];
  return NULL;
}

/* Where a switched-off figure's shaft can be: inside its joint's limits
 * (the mechanism's), encoded with the channel's calibration and kept inside
 * the channel's device range. The emulators draw power-on poses there. */
static void joint_range(const tn_rig *r, const tn_rig_channel *c, double *lo,
                        double *hi) {
  const tn_rig_joint *j = &r->joints[c->joint];
  double a = c->zero + c->units_per_rad * j->min_rad;
  double b = c->zero + c->units_per_rad * j->max_rad;
  *lo = fmax(ceil(fmin(a, b)), ceil(c->min));
  *hi = fmin(floor(fmax(a, b)), floor(c->max));
  if (*lo > *hi) {
    *lo = ceil(c->min);
    *hi = floor(c->max);
  }
}

/* "lo:hi" entries for channels 0..n-1 (PWM boards, by channel number;
 * empty for unused channels). */
static void pwm_pose_range(const tn_rig *r, int i, long n, char *out,
                           size_t cap) {
  size_t len = 0;
  out[0] = '\0';
  for (long ch = 0; ch < n && len + 40 < cap; ch++) {
    const tn_rig_channel *c = channel_of(r, i, ch);
    double lo, hi;
    if (c) {
      joint_range(r, c, &lo, &hi);
      len += (size_t)snprintf(out + len, cap - len, "%s%.0f:%.0f",
                              ch ? "," : "", lo, hi);
    } else if (ch) {
      out[len++] = ',', out[len] = '\0';
    }
  }
}

/* Declared park values for channels 0..n-1, 0 elsewhere ("" when none). */
static void pwm_park(const tn_rig *r, int i, long n, char *out, size_t cap) {
  size_t len = 0;
  int any = 0;
  out[0] = '\0';
  for (long ch = 0; ch < n && len + 8 < cap; ch++) {
    const tn_rig_channel *c = channel_of(r, i, ch);
    long v = c && park_declared(r, c) ? lround(c->park) : 0;
    any |= v > 0;
    len += (size_t)snprintf(out + len, cap - len, "%s%ld", ch ? "," : "", v);
  }
  if (!any)
    out[0] = '\0';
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
  size_t len = 0, plen = 0;
  double lo = HUGE_VAL, hi = -HUGE_VAL;
  long max_ch = -1;
  for (int c = 0; c < r->n_channels; c++) {
    const tn_rig_channel *ch = &r->channels[c];
    if (ch->device != i)
      continue;
    if (len + 16 < sizeof out->ids && plen + 40 < sizeof out->pose_range) {
      len += (size_t)snprintf(out->ids + len, sizeof out->ids - len, "%s%ld",
                              len ? "," : "", ch->channel);
      /* Bus servos: one entry per id, in the order of ids. */
      double plo, phi;
      joint_range(r, ch, &plo, &phi);
      plen += (size_t)snprintf(out->pose_range + plen,
                               sizeof out->pose_range - plen, "%s%.0f:%.0f",
                               plen ? "," : "", plo, phi);
    }
    lo = fmin(lo, ch->min);
    hi = fmax(hi, ch->max);
    if (ch->channel > max_ch)
      max_ch = ch->channel;
  }
  const char *drv = out->cfg.driver;
  if (len && (!strcmp(drv, "dynamixel") || !strcmp(drv, "feetech") ||
              !strcmp(drv, "lx16a"))) {
    add_opt(out, "ids", out->ids);
    add_opt(out, "pose_range", out->pose_range);
    return 0;
  }
  if (max_ch < 0)
    return 0;
  if (!strcmp(drv, "ssc32")) {
    pwm_pose_range(r, i, 32, out->pose_range, sizeof out->pose_range);
    add_opt(out, "pose_range", out->pose_range);
    if (start_at_rest) {
      pwm_park(r, i, 32, out->initial_us, sizeof out->initial_us);
      if (out->initial_us[0])
        add_opt(out, "initial_us", out->initial_us);
    }
    return 0;
  }
  if (strcmp(drv, "maestro") != 0)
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
  /* A hobby PWM servo cannot say where it is and the board starts with its
   * outputs off: the emulated shafts are wherever the seed puts them inside
   * their channel's range, so the first pulse moves them at the servo's own
   * full speed, as on the real figure. Only a declared park says where the
   * figure was left. */
  pwm_pose_range(r, i, need, out->pose_range, sizeof out->pose_range);
  add_opt(out, "pose_range", out->pose_range);
  if (start_at_rest) {
    pwm_park(r, i, need, out->initial_qus, sizeof out->initial_qus);
    if (out->initial_qus[0])
      add_opt(out, "initial_qus", out->initial_qus);
  }
  return 0;
}
