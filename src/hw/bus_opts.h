/* Open-time helpers shared by the bus-servo drivers (dynamixel, feetech,
 * lx16a): choice options, the `ids` list, and the channel-table checks every
 * bus needs (one channel per ID, limits inside the servo's range, IDs on the
 * declared bus). They exist so the three drivers word their errors alike.
 * Not here: anything protocol-specific. Called from a driver's open slot. */
#ifndef TN_HW_BUS_OPTS_H
#define TN_HW_BUS_OPTS_H

#include "hw/device.h"

/* Option key must be one of names (NULL-terminated); *out gets its index,
 * or def when the option is absent. TN_EINVAL with a message
 * ("dynamixel: option read: 'fast' is not one of sync, bulk, single"). */
int tn_bus_opt_choice(tn_dev *d, const char *key, const char *const *names,
                      int def, int *out);

/* Check the channel table: IDs distinct and, when the device has an `ids`
 * option ("1-6,9": the IDs on this bus, as the simulator takes it), every
 * channel's ID in it. TN_EINVAL with a message naming the channel. Channel
 * limits wider than the servo's range are not an error (a scan opens with
 * "no limits"); tn_bus_encode clamps to both. */
int tn_bus_check_channels(tn_dev *d);

/* A target for channel c in device units: tn_dev_channel_encode (rounded,
 * clamped to the channel's min/max), then clamped to the servo's own range
 * lo..hi. Counts a clamp (tn_dev_count_clamped). Returns 0 or TN_EINVAL. */
int tn_bus_encode(tn_dev *d, const tn_dev_channel *c, double angle_rad, long lo,
                  long hi, long *out);

#endif
