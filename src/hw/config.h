/* Device configuration: what a rig file (or the command line) says about one
 * device, in the form the hw drivers open from and the sim emulators serve.
 * This header is the only part of hw/ that sim/ may include (ARCHITECTURE.md),
 * so it holds plain data and no functions that touch a device. */
#ifndef TN_HW_CONFIG_H
#define TN_HW_CONFIG_H

/* One driver option, "key: value" in the rig file, as text; each driver parses
 * and validates its own options. */
typedef struct tn_hw_option {
  const char *key;
  const char *value;
} tn_hw_option;

/* One device. Strings are borrowed: they belong to whoever built the config
 * (the rig loader, the CLI) and must outlive every object opened from it. */
typedef struct tn_hw_device_config {
  const char *name;   /* the rig's name for the device ("arms") */
  const char *driver; /* "maestro", "dynamixel", "ssc32", "feetech", "lx16a",
                         "modbus", "cia402", "odrive", "cubemars", "pca9685" */
  const char *uri;    /* "serial:/dev/ttyACM0?baud=115200", "tcp:HOST:PORT",
                         "can:can0", "slcan:...", "usb:VID:PID", "hid:VID:PID",
                         "sim" */
  const tn_hw_option *options;
  int n_options;
} tn_hw_device_config;

/* The value of option key, or NULL when absent. */
static inline const char *tn_hw_config_option(const tn_hw_device_config *c,
                                              const char *key) {
  for (int i = 0; i < c->n_options; i++) {
    const char *a = c->options[i].key, *b = key;
    while (*a && *a == *b) {
      a++;
      b++;
    }
    if (*a == '\0' && *b == '\0')
      return c->options[i].value;
  }
  return 0;
}

/* The drivers tendon knows, for rig validation ("unknown driver, did you
 * mean ..."). NULL-terminated, static. */
static inline const char *const *tn_hw_driver_names(void) {
  static const char *const names[] = {
      "maestro", "dynamixel", "ssc32",    "feetech", "lx16a",
      "modbus",  "cia402",    "odrive",   "cubemars", "pca9685", 0};
  return names;
}

#endif
