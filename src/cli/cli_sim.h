/* The emulator configuration of one rig device, shared by `tendon sim
 * --rig` and `tendon play --sim`: the device's own options, plus the bus
 * IDs and the Maestro board size and pulse range that the rig's channels
 * use, and each channel's range as the emulator's pose_range, so a shaft
 * that no option places powers up at a seeded pose the rig could command
 * (unless the device's options already say). */
#ifndef TN_CLI_SIM_H
#define TN_CLI_SIM_H

#include "hw/config.h"
#include "rig/rig.h"

#define TN_CLI_EMU_MAX_OPTS 88

typedef struct tn_cli_emu_config {
  tn_hw_device_config cfg; /* points into this struct and into the rig */
  tn_hw_option opts[TN_CLI_EMU_MAX_OPTS];
  char ids[4096], channels[24], min_qus[24], max_qus[24], initial_qus[24 * 7];
  char pose_range[4096], initial_us[32 * 6];
} tn_cli_emu_config;

/* Fill *out for rig device i. A PWM board (Maestro, SSC-32) starts as a
 * real one does: no pulses, each shaft at a pose drawn from the
 * simulator's seed inside its channel's range. With start_at_rest (the
 * name is historical: `tendon play --sim` passes 1), a channel whose rig
 * entry declares `park` starts there instead (initial_qus / initial_us),
 * as a figure switched off in its park pose would. Bus servos always start
 * at a seeded pose in range (they report where they are). Options the
 * device already sets win. out must not move while cfg is in use. 0 or a
 * TN_E code. */
int tn_cli_emu_config_from_rig(const tn_rig *r, int i, int start_at_rest,
                               tn_cli_emu_config *out);

#endif
