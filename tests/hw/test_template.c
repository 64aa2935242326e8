/* The device front end through the template driver (drv_template.c): it
 * must work as it stands, since new drivers start from it. Also the null:
 * link (budgets without hardware), the registry, and tn_dev_open_with's
 * checks. */
#include "hwtest.c"

#include "testutil.h"

#include "core/err.h"
#include "hw/device.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

extern const tn_dev_ops tn_drv_template;

typedef struct fake {
  long value[100];
} fake;

static size_t device_side(void *user, const uint8_t *rx, size_t n,
                          uint8_t *tx, size_t cap, size_t *tx_len) {
  fake *f = user;
  const uint8_t *nl = memchr(rx, '\n', n);
  if (!nl)
    return 0;
  size_t len = (size_t)(nl - rx) + 1;
  char line[64];
  snprintf(line, sizeof line, "%.*s", (int)(len - 1), (const char *)rx);
  int id;
  long v;
  if (sscanf(line, "T%d=%ld", &id, &v) == 2)
    f->value[id % 100] = v;
  else if (sscanf(line, "P%d", &id) == 1)
    *tx_len = (size_t)snprintf((char *)tx, cap, "%ld\n", f->value[id % 100]);
  else if (!strcmp(line, "V"))
    *tx_len = (size_t)snprintf((char *)tx, cap, "Tiny-4 v1.2\n");
  return len;
}

static const tn_dev_channel chans[2] = {
    {.id = 3, .zero = 2048, .units_per_rad = 651.9, .min = 1000, .max = 3000},
    {.id = 7, .zero = 2048, .units_per_rad = -651.9, .min = 0, .max = 4095},
};

static tn_dev *open_template(tn_hwtest_pty *p, tn_hw_device_config *cfg) {
  *cfg = (tn_hw_device_config){.name = "tiny", .driver = "template",
                               .uri = p->uri};
  tn_link *l = NULL;
  tn_link_err e;
  assert_int_equal(tn_link_open(p->uri, NULL, 500, &l, &e), 0);
  tn_dev *d = NULL;
  char msg[200];
  int rc = tn_dev_open_with(&tn_drv_template, cfg, l, chans, 2, &d, msg,
                            sizeof msg);
  if (rc)
    fprintf(stderr, "%s\n", msg);
  assert_int_equal(rc, 0);
  return d;
}

static void test_template_round_trip(void **state) {
  (void)state;
  tn_hwtest_pty *p = tn_hwtest_pty_open(115200);
  fake f = {{0}};
  assert_int_equal(tn_hwtest_responder_start(p, device_side, &f), 0);
  tn_hw_device_config cfg;
  tn_dev *d = open_template(p, &cfg);
  /* 0.5 rad: 2048 + 325.95 -> 2374; reversed: 2048 - 325.95 -> 1722 */
  const double a[2] = {0.5, 0.5};
  assert_int_equal(tn_dev_write_targets(d, NULL, a, 2, 0), 0);
  double pos[2];
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 2), 0);
  assert_int_equal(f.value[3], 2374);
  assert_int_equal(f.value[7], 1722);
  assert_true(fabs(pos[0] - (2374 - 2048) / 651.9) < 1e-12);
  assert_true(fabs(pos[1] - (1722 - 2048) / -651.9) < 1e-12);
  /* clamped to channel 3's 1000..3000 */
  const double far[1] = {-100};
  assert_int_equal(tn_dev_write_targets(d, NULL, far, 1, 0), 0);
  assert_int_equal(tn_dev_read_positions(d, NULL, pos, 1), 0);
  assert_int_equal(f.value[3], 1000);
  tn_dev_info info;
  assert_int_equal(tn_dev_ping(d, -1, &info), 0);
  assert_string_equal(info.model, "Tiny-4");
  assert_string_equal(info.firmware, "v1.2");
  /* slots the template leaves out */
  assert_int_equal(tn_dev_set_speed(d, 0, 1.0), TN_ENOTSUP);
  assert_int_equal(tn_dev_go_home(d), TN_ENOTSUP);
  tn_dev_status st;
  assert_int_equal(tn_dev_read_status(d, -1, &st), TN_ENOTSUP);
  /* "T3=4095\n" + "T7=4095\n" */
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(d, 2, 0, &w), 0);
  assert_int_equal(w.tx_bytes, 16);
  tn_dev_stats s;
  tn_dev_stats_get(d, &s);
  assert_int_equal(s.err[TN_DEV_ERR_CLAMPED], 1);
  assert_int_equal(s.replies, 4);
  tn_dev_close(d);
  tn_hwtest_pty_close(p);
}

static void test_template_not_registered(void **state) {
  (void)state;
  assert_null(tn_dev_driver_find("template"));
  assert_non_null(tn_dev_driver_find("maestro"));
  assert_non_null(tn_dev_driver_find("ssc32"));
  int n = 0;
  for (const tn_dev_ops *const *o = tn_dev_drivers(); *o; o++, n++)
    assert_non_null((*o)->wire);
  assert_true(n >= 2);
}

static void test_template_option_errors(void **state) {
  (void)state;
  tn_hw_option o = {"max_value", "1000"};
  tn_hw_device_config cfg = {.name = "tiny", .driver = "template",
                             .uri = "null:", .options = &o, .n_options = 1};
  tn_link *l = NULL;
  assert_int_equal(tn_link_open("null:", NULL, 100, &l, NULL), 0);
  tn_dev *d = NULL;
  char msg[200];
  assert_int_equal(tn_dev_open_with(&tn_drv_template, &cfg, l, chans, 2, &d,
                                    msg, sizeof msg),
                   TN_EINVAL);
  assert_non_null(strstr(msg, "tiny: channel 0: limits 1000..3000 outside "
                              "the protocol's 0..1000"));
  /* a table without its required slots is refused */
  tn_dev_ops broken = tn_drv_template;
  broken.wire = NULL;
  assert_int_equal(tn_link_open("null:", NULL, 100, &l, NULL), 0);
  assert_int_equal(tn_dev_open_with(&broken, &cfg, l, chans, 2, &d, msg,
                                    sizeof msg),
                   TN_EINVAL);
  assert_null(d);
}

static void test_null_link_budget(void **state) {
  (void)state;
  /* A Maestro on null: computes its budget and accepts writes, no device. */
  tn_hw_option o = {"model", "mini12"};
  tn_hw_device_config cfg = {.name = "arms", .driver = "maestro",
                             .uri = "null:?baud=115200", .options = &o,
                             .n_options = 1};
  tn_dev_channel ch[12];
  for (int i = 0; i < 12; i++)
    ch[i] = (tn_dev_channel){.id = i, .zero = 6000, .units_per_rad = 1000,
                             .min = 4000, .max = 8000};
  tn_dev *d = NULL;
  char msg[200];
  assert_int_equal(tn_dev_open(&cfg, ch, 12, &d, msg, sizeof msg), 0);
  tn_dev_wire w;
  assert_int_equal(tn_dev_wire_get(d, 12, 0, &w), 0);
  assert_int_equal(w.tx_bytes, 27); /* maestro.md: 12 servos compact 9F */
  tn_ns t = tn_dev_wire_time_ns(d, &w);
  assert_true(t > 2340000 && t < 2345000); /* 2.34 ms */
  double a[12] = {0};
  assert_int_equal(tn_dev_write_targets(d, NULL, a, 12, 0), 0);
  tn_ns t0 = tn_clock_now();
  assert_int_equal(tn_dev_read_positions(d, NULL, a, 1), TN_ETIMEOUT);
  assert_true(tn_clock_now() - t0 < 40 * TN_NS_PER_MS); /* at once */
  tn_dev_close(d);
  tn_link *l = NULL;
  tn_link_err e;
  assert_int_equal(tn_link_open("null:/dev/x", NULL, 100, &l, &e), TN_EINVAL);
  assert_int_equal(tn_link_open("null:", NULL, 100, &l, &e), 0);
  assert_int_equal(tn_link_byte_time_ns(l), 0);
  tn_link_close(l);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_template_round_trip),
      cmocka_unit_test(test_template_not_registered),
      cmocka_unit_test(test_template_option_errors),
      cmocka_unit_test(test_null_link_budget),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
