/* The driver registry: maps cfg->driver names to ops tables. The list comes
 * from drivers.def so that adding a driver is one line there, written by the
 * driver's owner when it compiles; this file never changes for a new
 * driver. It does not load drivers at run time. */
#include "hw/device.h"

#include <stddef.h>
#include <string.h>

#define TN_DRIVER(name) extern const tn_dev_ops tn_drv_##name;
#include "hw/drivers.def"
#undef TN_DRIVER

static const tn_dev_ops *const drivers[] = {
#define TN_DRIVER(name) &tn_drv_##name,
#include "hw/drivers.def"
#undef TN_DRIVER
    NULL};

const tn_dev_ops *const *tn_dev_drivers(void) { return drivers; }

const tn_dev_ops *tn_dev_driver_find(const char *name) {
  if (!name)
    return NULL;
  for (int i = 0; drivers[i]; i++)
    if (strcmp(drivers[i]->name, name) == 0)
      return drivers[i];
  return NULL;
}
