/* The emulator configuration of one rig device, shared by `tendon sim
 * --rig` and `tendon play --sim`: the device's own options, plus the bus
 * IDs and the Maestro board size and pulse range that the rig's channels
 * use (unless the device's options already say). */
#ifndef TN_CLI_SIM_H
#define TN_CLI_SIM_H

#include "hw/config.h"
#include "rig/rig.h"

#define TN_CLI_EMU_MAX_OPTS 88

typedef struct tn_cli_emu_config {
  tn_hw_device_config cfg; /* points into this struct and into the rig */
  tn_hw_option opts[TN_CLI_EMU_MAX_OPTS];
  char ids[4096], channels[24], min_qus[24], max_qus[24], initial_qus[24 * 7];
} tn_cli_emu_config;

/* Fill *out for rig device i. With start_at_rest, a Maestro's shafts start
 * at each joint's rest angle through its channel calibration (where a
 * streamer without read-back assumes them) instead of the board's centre.
 * out must not move while cfg is in use. 0 or a TN_E code. */
int tn_cli_emu_config_from_rig(const tn_rig *r, int i, int start_at_rest,
                               tn_cli_emu_config *out);

#endif
