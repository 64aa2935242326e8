/* Runs inside the qemu guest against maestro_gadget: the real libusb link
 * and the Maestro driver's native USB mode through the guest kernel's USB
 * stack (dummy_hcd). Prints one "PASS name" or "FAIL name: why" line per
 * check; the host script counts them.
 *
 * usage: usb_client UDC_FILE   (the gadget's configfs UDC file, written
 *                               empty to unplug the device at the end) */
#include "core/clock.h"
#include "core/err.h"
#include "hw/device.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

static int passed, failed;

static void check(int ok, const char *name, const char *why) {
  if (ok) {
    printf("PASS %s\n", name);
    passed++;
  } else {
    printf("FAIL %s: %s\n", name, why);
    failed++;
  }
  fflush(stdout);
}

#define UNITS_PER_RAD (40.0 / (M_PI / 180.0)) /* 40 quarter-us per degree */

static const tn_dev_channel channels[3] = {
    {0, 6000, UNITS_PER_RAD, 4000, 8000},
    {1, 6000, UNITS_PER_RAD, 4000, 8000},
    {5, 6000, -UNITS_PER_RAD, 4000, 8000},
};

static tn_dev *open_uri(const char *uri, int *rc, char *msg, size_t n) {
  tn_hw_device_config cfg = {"m", "maestro", uri, NULL, 0};
  tn_dev *d = NULL;
  *rc = tn_dev_open(&cfg, channels, 3, &d, msg, n);
  return d;
}

static void sleep_ms(int ms) {
  tn_clock_sleep_until(tn_clock_now() + (tn_ns)ms * TN_NS_PER_MS, NULL);
}

int main(int argc, char **argv) {
  char msg[256] = "", why[512];
  int rc;
  tn_dev *d = open_uri("usb:1ffb:008a", &rc, msg, sizeof msg);
  snprintf(why, sizeof why, "%s (%s)", tn_strerror(rc), msg);
  check(rc == 0 && d, "usb.open", why);
  if (!d) {
    printf("%d passed, %d failed\n", passed, failed + 6);
    return 1;
  }
  tn_dev_info info;
  memset(&info, 0, sizeof info);
  rc = tn_dev_ping(d, 0, &info);
  snprintf(why, sizeof why, "rc %s model '%s'", tn_err_name(rc), info.model);
  check(rc == 0 && strstr(info.model, "Mini Maestro 12"), "usb.identify", why);

  /* Targets in radians become quarter-microseconds on the wire; the gadget
   * moves at once (speed 0) and reports them back. */
  double want[3] = {10 * M_PI / 180, -20 * M_PI / 180, 30 * M_PI / 180};
  rc = tn_dev_write_targets(d, NULL, want, 3, 0);
  double got[3] = {0, 0, 0};
  int rc2 = tn_dev_read_positions(d, NULL, got, 3);
  int ok = rc == 0 && rc2 == 0;
  for (int i = 0; i < 3; i++)
    ok = ok && fabs(got[i] - want[i]) < 0.5 / UNITS_PER_RAD + 1e-12;
  snprintf(why, sizeof why, "rc %s/%s got %.5f %.5f %.5f", tn_err_name(rc),
           tn_err_name(rc2), got[0], got[1], got[2]);
  check(ok, "usb.targets_roundtrip", why);

  /* A target past the channel's device limit is clamped before the wire:
   * 90 degrees would be 9600, the channel stops at 8000. */
  double far[3] = {90 * M_PI / 180, 0, 0};
  tn_dev_write_targets(d, NULL, far, 3, 0);
  tn_dev_read_positions(d, NULL, got, 3);
  snprintf(why, sizeof why, "ch0 at %.1f units", 6000 + got[0] * UNITS_PER_RAD);
  check(fabs(6000 + got[0] * UNITS_PER_RAD - 8000) < 0.6, "usb.clamped", why);

  /* Speed limit: 20 units per 10 ms; a 2000-unit move takes 1 s, so after
   * about 200 ms the servo is well short of the target, and later it is
   * there. */
  rc = tn_dev_set_speed(d, 1, 20.0 * 100 / UNITS_PER_RAD); /* rad/s */
  double start[3] = {0, 0, 0};
  tn_dev_write_targets(d, NULL, start, 3, 0);
  double mv[3] = {0, 50 * M_PI / 180, 0}; /* ch1 to 8000 */
  tn_dev_write_targets(d, NULL, mv, 3, 0);
  sleep_ms(200);
  tn_dev_read_positions(d, NULL, got, 3);
  double mid = 6000 + got[1] * UNITS_PER_RAD;
  sleep_ms(1300);
  tn_dev_read_positions(d, NULL, got, 3);
  double end = 6000 + got[1] * UNITS_PER_RAD;
  snprintf(why, sizeof why, "rc %s, at 200 ms %.0f, at 1.5 s %.0f", tn_err_name(rc),
           mid, end);
  check(rc == 0 && mid > 6100 && mid < 7800 && fabs(end - 8000) < 1, "usb.speed_limit",
        why);

  /* Serial numbers: the right one opens, a wrong one is "not found". */
  tn_dev *d2 = open_uri("usb:1ffb:008a:00123456", &rc, msg, sizeof msg);
  snprintf(why, sizeof why, "%s (%s)", tn_err_name(rc), msg);
  check(rc == 0 && d2, "usb.serial_match", why);
  tn_dev_close(d2);
  d2 = open_uri("usb:1ffb:008a:99999999", &rc, msg, sizeof msg);
  snprintf(why, sizeof why, "%s (%s)", tn_err_name(rc), msg);
  check(rc == TN_ENOENT && !d2, "usb.serial_mismatch", why);
  tn_dev_close(d2);
  d2 = open_uri("usb:1ffb:008c", &rc, msg, sizeof msg);
  snprintf(why, sizeof why, "%s (%s)", tn_err_name(rc), msg);
  check(rc == TN_ENOENT && !d2, "usb.absent", why);
  tn_dev_close(d2);

  /* Unplug: unbinding the gadget from the UDC removes the device from the
   * bus; the next transfer reports it gone, promptly. */
  if (argc > 1) {
    FILE *f = fopen(argv[1], "w");
    if (f) {
      fputs("\n", f);
      fclose(f);
    }
    sleep_ms(300);
    tn_ns t0 = tn_clock_now();
    rc = tn_dev_write_targets(d, NULL, start, 3, 0);
    double ms = (double)(tn_clock_now() - t0) / 1e6;
    snprintf(why, sizeof why, "%s after %.0f ms", tn_err_name(rc), ms);
    check(rc == TN_EGONE && ms < 1000, "usb.unplugged", why);
  }
  tn_dev_close(d);
  printf("%d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}
