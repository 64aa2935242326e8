/* `tendon hw list | ping | move`: find serial ports and known USB devices,
 * ask devices who they are, and move one rig joint for calibration. ping
 * and move first check that the device answers (tn_dev_check), so a wrong
 * port, a wrong baud or an unpowered bus fails with a message that says
 * so instead of "moved"; --no-check is for write-only wiring. It talks to
 * hardware only through hw/device.h and hw/link_list.h, and never streams
 * (that is `tendon play`'s work). */
#include "cli/cli.h"

#include "core/err.h"
#include "hw/device.h"
#include "hw/link_list.h"
#include "rig/rig.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#define DEG2RAD (M_PI / 180.0)
#define RAD2DEG (180.0 / M_PI)

#define MAX_OPTS 16
#define MAX_PORTS 128

static void usage(FILE *f) {
  fprintf(f,
          "usage: tendon hw list [--json] [--all-usb]\n"
          "       tendon hw ping URI --driver NAME [--ids A-B] "
          "[--option KEY=VALUE]... [--no-check]\n"
          "       tendon hw move --rig FILE --joint NAME --deg X "
          "[--speed DEG_S] [--no-check]\n"
          "\n"
          "list   serial ports (with USB VID:PID, product and serial where\n"
          "       sysfs has them) and USB devices tendon has a driver for\n"
          "       (--all-usb: every USB device)\n"
          "ping   ask the device at URI who it is; with --ids, every ID in\n"
          "       the range (bus servos; Pololu-protocol device numbers);\n"
          "       prints model, firmware and position (device units)\n"
          "move   move one joint of a rig to X degrees, clamped to the\n"
          "       joint's limits, at --speed or the joint's velocity limit;\n"
          "       a servo whose start position cannot be read (hobby PWM\n"
          "       servos) moves at its own speed, and move says so\n"
          "\n"
          "Both first check that the device answers (each bus ID, or the\n"
          "controller) and fail (exit 1) naming the port and baud when it\n"
          "does not. --no-check skips that, for write-only wiring (a TTL\n"
          "line with no return wire).\n"
          "\n"
          "URIs: serial:/dev/ttyACM0?baud=115200, tcp:HOST:PORT, "
          "usb:1ffb:008a\n"
          "drivers:");
  for (const tn_dev_ops *const *d = tn_dev_drivers(); *d; d++)
    fprintf(f, " %s", (*d)->name);
  fputc('\n', f);
}

/* ---- list ------------------------------------------------------------------ */

static int cmd_list(int argc, char **argv) {
  int json = 0, all = 0;
  for (int i = 2; i < argc; i++) {
    if (!strcmp(argv[i], "--json"))
      json = 1;
    else if (!strcmp(argv[i], "--all-usb"))
      all = 1;
    else
      return tn_cli_usage_error("hw", "hw list: unknown argument '%s'",
                                argv[i]);
  }
  static tn_port_info ports[MAX_PORTS];
  int np = tn_serial_ports_list("/sys", ports, MAX_PORTS);
  if (np < 0) {
    fprintf(stderr, "tendon: cannot read /sys/class/tty: %s\n",
            tn_strerror(np));
    np = 0;
  }
  if (np > MAX_PORTS)
    np = MAX_PORTS;
  static tn_usb_info usb[MAX_PORTS];
  int nu = tn_usb_devices_list(usb, MAX_PORTS, !all);
  int usb_err = nu < 0 ? nu : 0;
  if (nu < 0)
    nu = 0;
  if (nu > MAX_PORTS)
    nu = MAX_PORTS;
  if (json) {
    printf("{\n  \"serial\": [");
    for (int i = 0; i < np; i++) {
      const tn_port_info *p = &ports[i];
      printf("%s\n    {\"path\": ", i ? "," : "");
      tn_cli_json_str(stdout, p->path);
      printf(", \"uri\": \"serial:%s\", \"driver\": ", p->path);
      tn_cli_json_str(stdout, p->driver);
      if (p->usb) {
        printf(", \"vid\": \"%04x\", \"pid\": \"%04x\", \"interface\": %d, "
               "\"manufacturer\": ",
               p->vid, p->pid, p->interface);
        tn_cli_json_str(stdout, p->manufacturer);
        printf(", \"product\": ");
        tn_cli_json_str(stdout, p->product);
        printf(", \"serial\": ");
        tn_cli_json_str(stdout, p->serial);
      }
      printf("}");
    }
    printf("%s],\n  \"usb\": [", np ? "\n  " : "");
    for (int i = 0; i < nu; i++) {
      const tn_usb_info *u = &usb[i];
      printf("%s\n    {\"uri\": \"usb:%04x:%04x\", \"bus\": %d, \"address\": "
             "%d, \"product\": ",
             i ? "," : "", u->vid, u->pid, u->bus, u->address);
      tn_cli_json_str(stdout, u->product);
      printf(", \"serial\": ");
      tn_cli_json_str(stdout, u->serial);
      printf(", \"known\": ");
      if (u->known)
        tn_cli_json_str(stdout, u->known);
      else
        printf("null");
      printf("}");
    }
    printf("%s]\n}\n", nu ? "\n  " : "");
    return TN_EXIT_OK;
  }
  printf("serial ports:\n");
  if (np == 0)
    printf("  (none)\n");
  for (int i = 0; i < np; i++) {
    const tn_port_info *p = &ports[i];
    printf("  serial:%-20s", p->path);
    if (p->usb) {
      printf(" usb %04x:%04x", p->vid, p->pid);
      if (p->interface >= 0)
        printf(" if%d", p->interface);
      if (p->manufacturer[0] || p->product[0])
        printf("  %s%s%s", p->manufacturer, p->manufacturer[0] ? " " : "",
               p->product);
      if (p->serial[0])
        printf("  serial %s", p->serial);
    } else if (p->driver[0]) {
      printf(" %s", p->driver);
    }
    printf("\n");
  }
  printf("usb devices%s:\n", all ? "" : " with a tendon driver");
  if (usb_err == TN_ENOTSUP)
    printf("  (this tendon was built without libusb)\n");
  else if (usb_err)
    printf("  (cannot list: %s)\n", tn_strerror(usb_err));
  else if (nu == 0)
    printf("  (none)\n");
  for (int i = 0; i < nu; i++) {
    const tn_usb_info *u = &usb[i];
    printf("  usb:%04x:%04x  bus %03d device %03d", u->vid, u->pid, u->bus,
           u->address);
    if (u->known)
      printf("  %s", u->known);
    else if (u->product[0])
      printf("  %s", u->product);
    if (u->serial[0])
      printf("  serial %s", u->serial);
    printf("\n");
  }
  return TN_EXIT_OK;
}

/* ---- ping ------------------------------------------------------------------ */

/* Bus servos (TN_DEV_CAP_BUS_IDS) answer ping for themselves, so each
 * pinged ID becomes a channel whose position can be read. */
static int is_bus(const tn_dev_ops *ops) {
  return (ops->caps & TN_DEV_CAP_BUS_IDS) != 0;
}

static int parse_ids(const char *s, int max_id, int *lo, int *hi) {
  char *end;
  long a = strtol(s, &end, 10);
  if (end == s || a < 0)
    return -1;
  long b = a;
  if (*end == '-') {
    const char *t = end + 1;
    b = strtol(t, &end, 10);
    if (end == t)
      return -1;
  }
  if (*end || b < a || b > max_id)
    return -1;
  *lo = (int)a;
  *hi = (int)b;
  return 0;
}

/* "serial:/dev/ttyUSB0 at 1000000 baud" for messages. */
static void port_text(tn_dev *d, char *buf, size_t n) {
  const tn_link *l = tn_dev_link_const(d);
  unsigned baud = (unsigned)tn_link_line(l)->baud;
  if (baud)
    snprintf(buf, n, "%s at %u baud", tn_link_uri_text(l), baud);
  else
    snprintf(buf, n, "%s", tn_link_uri_text(l));
}

/* The presence check before anything is sent: 0 to go on, or TN_EXIT_FAIL
 * after printing why. A protocol that cannot answer as configured (write
 * only) is a note, not a failure. */
static int presence(tn_dev *d) {
  char msg[512];
  int rc = tn_dev_check(d, msg, sizeof msg);
  if (rc == 0)
    return 0;
  if (rc == TN_ENOTSUP) {
    fprintf(stderr, "tendon: %s\n", msg);
    return 0;
  }
  return tn_cli_fail("%s", msg[0] ? msg : tn_strerror(rc));
}

static int cmd_ping(int argc, char **argv) {
  const char *uri = NULL, *driver = NULL, *ids = NULL, *v;
  tn_hw_option opts[MAX_OPTS];
  char *optbuf[MAX_OPTS];
  int nopt = 0, rc, check = 1;
  int status = TN_EXIT_OK;
  for (int i = 2; i < argc; i++) {
    if (!strcmp(argv[i], "--no-check")) {
      check = 0;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--driver", &v))) {
      if (rc < 0)
        goto usage_out;
      driver = v;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--ids", &v))) {
      if (rc < 0)
        goto usage_out;
      ids = v;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--option", &v))) {
      if (rc < 0)
        goto usage_out;
      const char *eq = strchr(v, '=');
      if (!eq || eq == v || nopt == MAX_OPTS) {
        status = tn_cli_usage_error("hw", "--option wants KEY=VALUE (at most "
                                    "%d), got '%s'", MAX_OPTS, v);
        goto out;
      }
      optbuf[nopt] = strdup(v);
      if (!optbuf[nopt]) {
        status = tn_cli_fail("out of memory");
        goto out;
      }
      optbuf[nopt][eq - v] = '\0';
      opts[nopt].key = optbuf[nopt];
      opts[nopt].value = optbuf[nopt] + (eq - v) + 1;
      nopt++;
    } else if (argv[i][0] == '-' && argv[i][1]) {
      status = tn_cli_usage_error("hw", "hw ping: unknown option '%s'",
                                  argv[i]);
      goto out;
    } else if (!uri) {
      uri = argv[i];
    } else {
      status = tn_cli_usage_error("hw", "hw ping: one URI only ('%s')",
                                  argv[i]);
      goto out;
    }
  }
  if (!uri || !driver) {
    status = tn_cli_usage_error("hw", "hw ping needs a URI and --driver NAME");
    goto out;
  }
  const tn_dev_ops *ops = tn_dev_driver_find(driver);
  if (!ops) {
    status = tn_cli_usage_error("hw", "unknown driver '%s'", driver);
    goto out;
  }
  /* Bus servos: each ID is a servo, so it gets a channel and its position
   * is shown. A controller (Maestro, SSC-32): IDs are device numbers on a
   * chain, and the position shown without --ids is its channel 0. */
  int bus = is_bus(ops);
  int id_max = bus ? ops->max_id : 253;
  int lo = -1, hi = -1;
  if (ids && parse_ids(ids, id_max, &lo, &hi)) {
    status = tn_cli_usage_error("hw", "--ids wants N or A-B within 0..%d, "
                                "got '%s'", id_max, ids);
    goto out;
  }
  /* Identity calibration, so positions print in the device's own units.
   * Reads are never clamped; the wide limits only satisfy the channel
   * check. */
  tn_dev_channel ch[256];
  int n_ch = ids && bus ? hi - lo + 1 : 1;
  for (int k = 0; k < n_ch; k++)
    ch[k] = (tn_dev_channel){.id = ids && bus ? lo + k : 0, .zero = 0,
                             .units_per_rad = 1, .min = -1e9, .max = 1e9};
  tn_hw_device_config cfg = {.name = "", .driver = driver, .uri = uri,
                             .options = opts, .n_options = nopt};
  tn_dev *d = NULL;
  char msg[256];
  if ((rc = tn_dev_open(&cfg, ch, n_ch, &d, msg, sizeof msg)) < 0) {
    status = tn_cli_fail("%s", msg[0] ? msg : tn_strerror(rc));
    goto out;
  }
  /* A controller without --ids: the presence check is its ping, with the
   * message naming port and baud. (With --ids the scan itself is the
   * check: a missing ID is what it looks for.) The check's Get Errors
   * clears a Maestro's error register: its bits are kept for the line
   * printed below. */
  uint32_t seen_bits = 0;
  if (check && !ids && !bus) {
    if ((status = presence(d)) != 0) {
      tn_dev_close(d);
      goto out;
    }
    tn_dev_stats st0;
    tn_dev_stats_get(d, &st0);
    seen_bits = st0.last_error_bits;
  }
  int found = 0, hard = 0;
  int n_ping = ids ? hi - lo + 1 : 1;
  for (int k = 0; k < n_ping && !hard; k++) {
    tn_dev_info info;
    int id = ids ? lo + k : -1;
    rc = tn_dev_ping(d, id, &info);
    if (rc == TN_ETIMEOUT && ids)
      continue; /* nothing at this ID */
    if (rc < 0) {
      if (ids)
        fprintf(stderr, "tendon: ping %s id %d: %s\n", uri, id,
                tn_dev_errmsg(d)[0] ? tn_dev_errmsg(d) : tn_strerror(rc));
      else
        fprintf(stderr, "tendon: ping %s: %s\n", uri,
                tn_dev_errmsg(d)[0] ? tn_dev_errmsg(d) : tn_strerror(rc));
      hard = rc != TN_ETIMEOUT && rc != TN_ESHORT && rc != TN_ELONG &&
             rc != TN_ECRC && rc != TN_EBADID && rc != TN_EPROTO;
      hard |= !ids;
      continue;
    }
    found++;
    if (ids)
      printf("id %d: ", id);
    printf("%s", info.model[0] ? info.model : ops->name);
    if (info.model_number)
      printf(" (model %u)", info.model_number);
    if (info.firmware[0])
      printf(", firmware %s", info.firmware);
    int chan = bus && ids ? k : 0;
    double pos;
    if ((bus || !ids) && tn_dev_read_positions(d, &chan, &pos, 1) == 0) {
      if (isnan(pos))
        printf(", channel %d off", ch[chan].id);
      else if (bus)
        printf(", position %.0f", pos);
      else
        printf(", channel %d at %.0f", ch[chan].id, pos);
    }
    tn_dev_stats st;
    tn_dev_stats_get(d, &st);
    uint32_t bits = st.last_error_bits | (k == 0 ? seen_bits : 0);
    if (bits) {
      char text[256];
      tn_dev_error_bits_describe(d, bits, text, sizeof text);
      printf(", errors: %s", text);
    }
    printf("\n");
  }
  char where[TN_LINK_URI_MAX + 32];
  port_text(d, where, sizeof where);
  tn_dev_close(d);
  if (ids)
    fprintf(stderr, "tendon: %d device(s) answered on IDs %d-%d\n", found, lo,
            hi);
  if (ids && !found)
    fprintf(stderr,
            "tendon: nothing answered on %s (wrong port or baud, no "
            "power, or no return line?)\n",
            where);
  status = found ? TN_EXIT_OK : TN_EXIT_FAIL;
  goto out;
usage_out:
  status = TN_EXIT_USAGE;
out:
  for (int k = 0; k < nopt; k++)
    free(optbuf[k]);
  return status;
}

/* ---- move ------------------------------------------------------------------ */

static int cmd_move(int argc, char **argv) {
  const char *rig_path = NULL, *joint = NULL, *deg_s = NULL, *speed_s = NULL;
  const char *v;
  int rc, check = 1;
  for (int i = 2; i < argc; i++) {
    if (!strcmp(argv[i], "--no-check")) {
      check = 0;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--rig", &v))) {
      if (rc < 0)
        return TN_EXIT_USAGE;
      rig_path = v;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--joint", &v))) {
      if (rc < 0)
        return TN_EXIT_USAGE;
      joint = v;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--deg", &v))) {
      if (rc < 0)
        return TN_EXIT_USAGE;
      deg_s = v;
    } else if ((rc = tn_cli_opt(argc, argv, &i, "--speed", &v))) {
      if (rc < 0)
        return TN_EXIT_USAGE;
      speed_s = v;
    } else {
      return tn_cli_usage_error("hw", "hw move: unknown argument '%s'",
                                argv[i]);
    }
  }
  double deg, speed_deg = 0;
  if (!rig_path || !joint || !deg_s)
    return tn_cli_usage_error("hw", "hw move needs --rig, --joint and --deg");
  if (tn_cli_parse_double(deg_s, &deg))
    return tn_cli_usage_error("hw", "--deg wants a number, got '%s'", deg_s);
  if (speed_s && (tn_cli_parse_double(speed_s, &speed_deg) || speed_deg <= 0))
    return tn_cli_usage_error("hw", "--speed wants degrees per second > 0, "
                              "got '%s'", speed_s);
  tn_diag dg;
  tn_diag_init(&dg);
  tn_rig *r = NULL;
  rc = tn_rig_load_file(rig_path, &dg, &r);
  tn_cli_print_diag(&dg);
  tn_diag_free(&dg);
  if (rc < 0)
    return tn_cli_fail("%s: cannot load the rig (%s)", rig_path,
                       tn_strerror(rc));
  int status = TN_EXIT_FAIL;
  tn_dev *d = NULL;
  int j = tn_rig_find_joint(r, joint);
  if (j < 0) {
    status = tn_cli_fail("%s: no joint '%s'", rig_path, joint);
    goto out;
  }
  const tn_rig_joint *jt = &r->joints[j];
  const tn_rig_channel *rc_ch = tn_rig_joint_channel(r, j);
  if (!rc_ch) {
    status = tn_cli_fail("%s: joint '%s' has no channel", rig_path, joint);
    goto out;
  }
  double rad = deg * DEG2RAD;
  if (rad < jt->min_rad || rad > jt->max_rad) {
    double c = rad < jt->min_rad ? jt->min_rad : jt->max_rad;
    fprintf(stderr, "tendon: %s: %g deg is outside the joint's limits "
            "[%g, %g]; moving to %g deg\n", joint, deg, jt->min_rad * RAD2DEG,
            jt->max_rad * RAD2DEG, c * RAD2DEG);
    rad = c;
  }
  double speed = jt->vel_rad_s;
  if (speed_s && speed_deg * DEG2RAD < speed)
    speed = speed_deg * DEG2RAD;
  tn_hw_device_config cfg;
  if (tn_rig_device_config(r, rc_ch->device, &cfg) < 0) {
    status = tn_cli_fail("%s: joint '%s' names no device", rig_path, joint);
    goto out;
  }
  tn_dev_channel ch = {.id = (int)rc_ch->channel, .zero = rc_ch->zero,
                       .units_per_rad = rc_ch->units_per_rad,
                       .min = rc_ch->min, .max = rc_ch->max};
  char msg[256];
  if ((rc = tn_dev_open(&cfg, &ch, 1, &d, msg, sizeof msg)) < 0) {
    status = tn_cli_fail("%s", msg[0] ? msg : tn_strerror(rc));
    goto out;
  }
  if (check && (status = presence(d)) != 0)
    goto out;
  status = TN_EXIT_FAIL;
  /* Where the joint is now. A hobby servo on a PWM board cannot say: the
   * Maestro reports the pulse it puts out (0 while the channel is off),
   * the SSC-32 nothing the driver trusts. Without it no one can ramp the
   * first move: the servo goes to the target at its own full speed, and
   * on a PWM board the controller's own speed limit starts only once it
   * has a pulse to ramp from. */
  double cur = (double)NAN;
  const char *why = NULL;
  if (!(tn_dev_caps(d) & TN_DEV_CAP_READ_POS))
    why = "the device cannot read positions";
  else if ((rc = tn_dev_read_positions(d, NULL, &cur, 1)) < 0)
    why = tn_dev_errmsg(d)[0] ? tn_dev_errmsg(d) : tn_strerror(rc);
  else if (!isfinite(cur))
    why = "the channel is off";
  char why_buf[256] = "";
  if (why)
    snprintf(why_buf, sizeof why_buf, "%s", why);
  int bus = (tn_dev_caps(d) & TN_DEV_CAP_BUS_IDS) != 0;
  rc = tn_dev_set_speed(d, 0, speed);
  tn_ns move_ns = 0;
  if (rc == TN_ENOTSUP && (tn_dev_caps(d) & TN_DEV_CAP_MOVE_TIME)) {
    /* The device times moves instead of limiting speed (LX-16A): the time
     * is distance / speed. Without a present position the distance is
     * taken from the farther joint limit, so the move is never faster
     * than asked; it may be slower. */
    double dist;
    if (!why) {
      dist = fabs(rad - cur);
    } else {
      double a = fabs(rad - jt->min_rad), b = fabs(rad - jt->max_rad);
      dist = a > b ? a : b;
      fprintf(stderr,
              "tendon: %s: cannot read the present position (%s); "
              "timing the move over the farther joint limit\n",
              joint, why_buf);
    }
    if (speed > 0)
      move_ns = (tn_ns)llround(dist / speed * (double)TN_NS_PER_S);
    rc = 0;
  } else if (why && bus && rc == 0) {
    /* A bus servo knows its own position: its speed limit holds even
     * when the host could not read it. */
    fprintf(stderr,
            "tendon: %s: the start position is unknown (%s); the "
            "servo limits its own speed to %g deg/s\n",
            joint, why_buf, speed * RAD2DEG);
  } else if (why) {
    fprintf(stderr,
            "tendon: %s: the start position is unknown (%s); the "
            "servo will move at its own speed to the first target\n",
            joint, why_buf);
  }
  if (rc == TN_ENOTSUP && !why)
    fprintf(stderr, "tendon: %s cannot limit speed on the device; the joint "
            "moves at the servo's own speed\n", cfg.driver);
  else if (rc < 0 && rc != TN_ENOTSUP) {
    status = tn_cli_fail("set speed: %s", tn_dev_errmsg(d));
    goto out;
  }
  long units;
  tn_dev_channel_encode(&ch, rad, &units);
  if ((rc = tn_dev_write_targets(d, NULL, &rad, 1, move_ns)) < 0) {
    status = tn_cli_fail("move %s: %s", joint,
                         tn_dev_errmsg(d)[0] ? tn_dev_errmsg(d)
                                             : tn_strerror(rc));
    goto out;
  }
  printf("%s -> %g deg (device %s channel %d = %ld) at %g deg/s", joint,
         rad * RAD2DEG, cfg.name, ch.id, units, speed * RAD2DEG);
  if (move_ns > 0)
    printf(" (move time %lld ms)",
           (long long)((move_ns + TN_NS_PER_MS / 2) / TN_NS_PER_MS));
  printf("\n");
  status = TN_EXIT_OK;
out:
  tn_dev_close(d);
  tn_rig_free(r);
  return status;
}

int tn_cmd_hw(int argc, char **argv) {
  if (argc < 2)
    return tn_cli_usage_error("hw", "hw needs a subcommand: list, ping, move");
  const char *sub = argv[1];
  for (int i = 1; i < argc; i++)
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage(stdout);
      return TN_EXIT_OK;
    }
  if (!strcmp(sub, "list"))
    return cmd_list(argc, argv);
  if (!strcmp(sub, "ping"))
    return cmd_ping(argc, argv);
  if (!strcmp(sub, "move"))
    return cmd_move(argc, argv);
  return tn_cli_usage_error("hw", "unknown hw subcommand '%s' (list, ping, "
                            "move)", sub);
}
