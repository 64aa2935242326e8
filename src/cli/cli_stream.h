/* The rig as the streamer takes it, for `tendon play` and for tests that
 * must build their streams exactly as play does (the fault matrix): a rig
 * channel's calibration, the joint it drives, and the rig's safety
 * section. Pure conversions; nothing is opened or allocated. */
#ifndef TN_CLI_STREAM_H
#define TN_CLI_STREAM_H

#include "hw/device.h"
#include "hw/streamer.h"
#include "rig/rig.h"

/* Channel c's calibration as the driver takes it. */
tn_dev_channel tn_cli_stream_channel(const tn_rig_channel *c);

/* The joint channel c drives: the rig joint's name (pointing into the
 * rig), limits, rest, tracking limit and c's park pose, as trajectory
 * column traj_index (-1: none) on channel index channel of stream device
 * device. */
tn_stream_joint tn_cli_stream_joint(const tn_rig *rig, const tn_rig_channel *c,
                                    int traj_index, int device, int channel);

/* The rig's safety section; watchdog_ms >= 0 overrides the rig's. */
void tn_cli_stream_safety(const tn_rig *rig, long watchdog_ms,
                          tn_stream_safety *sf);

#endif
