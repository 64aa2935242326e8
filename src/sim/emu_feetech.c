/* Feetech SCS/STS emulator, device side, from feetech_scs.md: a bus of IDs
 * speaking the FF FF ID LEN INST ... CHK protocol, with the STS3215 memory
 * table (little-endian, family "sts", default) or the SCS/SCSCL one
 * (big-endian, family "scs"). Ping, Read, Write, Reg Write/Action, Restore,
 * Reboot, Reset, Sync Read and Sync Write; Response Level; the Status
 * register (voltage, temperature, current, overload bits); acceleration in
 * 100 steps/s^2, goal speed in steps/s, goal time in ms; sign-magnitude
 * (bit 15) positions and speeds.
 *
 * Not emulated: wheel, PWM and step operating modes move nothing, the
 * EEPROM lock only gates what survives a brown-out, the position-calibrate
 * instruction (0x0B) and torque-enable 128 re-centre the reported position
 * but nothing else. A frame with a bad checksum is dropped without a reply
 * (the doc's expected behaviour). Servos power up with torque off and the
 * shaft at `initial` or at a pose drawn from the seed. */
#include "sim/emu_impl.h"

#include "core/err.h"

#include <math.h>
#include <string.h>

#define MAX_SERVOS 64
#define TABLE 128

enum { R, EE, RW };

typedef struct item {
  uint8_t addr, size, acc;
  int32_t def;
} item;

static const item sts_items[] = {
    {0, 1, R, 3},     {1, 1, R, 10},    {2, 1, R, 0},     {3, 1, R, 9},
    {4, 1, R, 3},     {5, 1, EE, 1},    {6, 1, EE, 0},    {7, 1, EE, 0},
    {8, 1, EE, 1},    {9, 2, EE, 0},    {11, 2, EE, 4095}, {13, 1, EE, 70},
    {14, 1, EE, 140}, {15, 1, EE, 40},  {16, 2, EE, 1000}, {18, 1, EE, 12},
    {19, 1, EE, 44},  {20, 1, EE, 47},  {21, 1, EE, 32},  {22, 1, EE, 32},
    {23, 1, EE, 0},   {24, 1, EE, 16},  {26, 1, EE, 1},   {27, 1, EE, 1},
    {28, 2, EE, 511}, {30, 1, EE, 1},   {31, 2, EE, 0},   {33, 1, EE, 0},
    {34, 1, EE, 20},  {35, 1, EE, 200}, {36, 1, EE, 80},  {37, 1, EE, 10},
    {38, 1, EE, 200}, {39, 1, EE, 10},  {40, 1, RW, 0},   {41, 1, RW, 0},
    {42, 2, RW, 0},   {44, 2, RW, 0},   {46, 2, RW, 0},   {48, 2, RW, 1000},
    {55, 1, RW, 1},   {56, 2, R, 0},    {58, 2, R, 0},    {60, 2, R, 0},
    {62, 1, R, 120},  {63, 1, R, 35},   {64, 1, R, 0},    {65, 1, R, 0},
    {66, 1, R, 0},    {67, 2, R, 0},    {69, 2, R, 0},
};

/* Status register bits (address 65). */
enum { ST_TEMP = 4, ST_CURRENT = 8, ST_OVERLOAD = 32 };

typedef struct servo {
  int ch;
  uint8_t ct[TABLE];
  int reg_pending;
  unsigned reg_addr, reg_len;
  uint8_t reg_data[256];
  double zero_shift; /* re-centring by torque-enable 128 */
} servo;

typedef struct feetech {
  int big_endian; /* SCS family */
  int auto_torque;
  double max_pos;
  double hw_vel;
  servo sv[MAX_SERVOS];
  int n;
  tn_emu_ff_parser ff;
  tn_ns extra_delay;
  double initial;
} feetech;

static const item *item_at(unsigned a) {
  for (size_t i = 0; i < sizeof sts_items / sizeof sts_items[0]; i++)
    if (a >= sts_items[i].addr && a < (unsigned)sts_items[i].addr +
                                         sts_items[i].size)
      return &sts_items[i];
  return NULL;
}

static unsigned get16(const feetech *f, const servo *s, int a) {
  return f->big_endian ? (unsigned)s->ct[a] << 8 | s->ct[a + 1]
                       : (unsigned)s->ct[a] | (unsigned)s->ct[a + 1] << 8;
}

static void set16(const feetech *f, servo *s, int a, unsigned v) {
  if (f->big_endian) {
    s->ct[a] = (uint8_t)(v >> 8);
    s->ct[a + 1] = (uint8_t)v;
  } else {
    s->ct[a] = (uint8_t)v;
    s->ct[a + 1] = (uint8_t)(v >> 8);
  }
}

/* Sign-magnitude with the sign in bit `bit` (15 for position and speed). */
static unsigned sm_encode(long v, int bit) {
  unsigned mag = (unsigned)(v < 0 ? -v : v) & ((1u << bit) - 1);
  return v < 0 ? mag | 1u << bit : mag;
}
static long sm_decode(unsigned v, int bit) {
  long mag = (long)(v & ((1u << bit) - 1));
  return v & (1u << bit) ? -mag : mag;
}

static void defaults(feetech *f, servo *s, int keep_eeprom) {
  for (size_t i = 0; i < sizeof sts_items / sizeof sts_items[0]; i++) {
    const item *it = &sts_items[i];
    if (keep_eeprom && it->addr < 40)
      continue;
    if (it->size == 2)
      set16(f, s, it->addr, (unsigned)it->def);
    else
      s->ct[it->addr] = (uint8_t)it->def;
  }
  s->ct[2] = (uint8_t)f->big_endian;
  if (!keep_eeprom && f->big_endian)
    set16(f, s, 11, 1023);
  s->reg_pending = 0;
}

static servo *find_servo(feetech *f, int id) {
  for (int i = 0; i < f->n; i++)
    if (f->sv[i].ct[5] == id)
      return &f->sv[i];
  return NULL;
}

static void refresh(feetech *f, servo *s, tn_emu *e, tn_ns t) {
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  int stalled = tn_emu_stalled(e, s->ch);
  set16(f, s, 56, sm_encode(lround(m->pos - s->zero_shift), 15));
  set16(f, s, 58, sm_encode(lround(m->vel), 15));
  set16(f, s, 60, stalled && s->ct[40] ? 1000 : 0);
  s->ct[66] = (uint8_t)(tn_sim_servo_moving(m) && !stalled);
  set16(f, s, 67, sm_encode(lround(m->goal - s->zero_shift), 15));
  set16(f, s, 69, stalled && s->ct[40] ? get16(f, s, 28) : 0);
  s->ct[64] = (uint8_t)s->reg_pending;
}

static void move(feetech *f, servo *s, tn_emu *e, tn_ns t) {
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  if (s->ct[33] != 0)
    return; /* only the position-servo mode moves the model */
  double goal = (double)sm_decode(get16(f, s, 42), 15) + s->zero_shift;
  double lo = get16(f, s, 9), hi = get16(f, s, 11);
  if (hi > lo) {
    goal = goal < lo ? lo : goal > hi ? hi : goal;
  }
  double speed = (double)(get16(f, s, 46) & 0x7FFF);
  double time_s = (double)get16(f, s, 44) * 1e-3;
  double v = speed > 0 ? fmin(speed, f->hw_vel) : f->hw_vel;
  if (time_s > 0 && speed == 0)
    v = fmin(fabs(goal - m->pos) / time_s, f->hw_vel);
  double a = s->ct[41] ? s->ct[41] * 100.0 : 0;
  tn_sim_servo_set_limits(m, t, v, a);
  /* A goal switches torque on (the auto_torque option), but not while a
   * condition in the Unload mask (19) is active in the status (65): the
   * protection would be undone by the next goal otherwise. Writing Torque
   * Enable (40) still does (the host taking the decision). */
  if (!s->ct[40] && f->auto_torque && !(s->ct[19] & s->ct[65])) {
    s->ct[40] = 1;
    tn_sim_servo_set_enabled(m, t, 1);
  }
  tn_sim_servo_set_target(m, t, goal);
}

/* Apply a write. The doc lists no refusal codes, so a write that touches a
 * read-only or unknown address is ignored as a whole. */
static void do_write(feetech *f, servo *s, tn_emu *e, unsigned addr,
                     const uint8_t *d, unsigned n, tn_ns t) {
  if (n == 0 || addr + n > TABLE)
    return;
  for (unsigned a = addr; a < addr + n; a++) {
    const item *it = item_at(a);
    if (!it || it->acc == R)
      return;
  }
  int torque = s->ct[40];
  memcpy(s->ct + addr, d, n);
#define TOUCH(a) (addr <= (unsigned)(a) && addr + n > (unsigned)(a))
  if (TOUCH(40)) {
    tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
    if (s->ct[40] == 128) {
      /* "Set the current position as 2048". */
      s->zero_shift = m->pos - 2048;
      s->ct[40] = (uint8_t)torque;
    } else {
      tn_sim_servo_set_enabled(m, t, s->ct[40] != 0);
    }
  }
  if (TOUCH(42) || TOUCH(43))
    move(f, s, e, t);
#undef TOUCH
}

static tn_ns reply(feetech *f, servo *s, tn_emu *e, tn_ns t,
                   const uint8_t *p, size_t n) {
  uint8_t out[300];
  size_t k = tn_emu_ff_build(out, s->ct[5], s->ct[65], p, n);
  tn_ns delay = (tn_ns)s->ct[7] * 2 * TN_NS_PER_US + f->extra_delay;
  return tn_emu_reply(e, t, delay, out, k);
}

static int read_into(feetech *f, servo *s, tn_emu *e, unsigned addr,
                     unsigned len, tn_ns t, uint8_t *out) {
  if (len == 0 || addr + len > TABLE)
    return -1;
  refresh(f, s, e, t);
  memcpy(out, s->ct + addr, len);
  return 0;
}

static void power_on(feetech *f, servo *s, tn_emu *e, tn_ns t, int keep) {
  defaults(f, s, keep);
  tn_sim_servo_set_enabled(tn_emu_servo(e, s->ch, t), t, 0);
}

static void frame(tn_emu *e, feetech *f, int id, uint8_t inst,
                  const uint8_t *p, unsigned n, tn_ns t) {
  int bcast = id == 0xFE;
  servo *s = bcast ? NULL : find_servo(f, id);
  if (!bcast && !s)
    return;
  uint8_t data[256];
  switch (inst) {
  case 0x01: /* Ping */
    if (bcast) {
      tn_ns tc = t;
      for (int i = 0; i < f->n; i++)
        tc = reply(f, &f->sv[i], e, tc, NULL, 0);
    } else {
      reply(f, s, e, t, NULL, 0);
    }
    return;
  case 0x02: /* Read */
    if (!bcast && n == 2 && read_into(f, s, e, p[0], p[1], t, data) == 0)
      reply(f, s, e, t, data, p[1]);
    return;
  case 0x03:
  case 0x04:
    if (n < 2)
      return;
    for (int i = 0; i < f->n; i++) {
      servo *x = &f->sv[i];
      if (!bcast && x != s)
        continue;
      if (inst == 0x03) {
        do_write(f, x, e, p[0], p + 1, n - 1, t);
      } else {
        x->reg_pending = 1;
        x->reg_addr = p[0];
        x->reg_len = n - 1;
        memcpy(x->reg_data, p + 1, n - 1);
      }
    }
    if (!bcast && s->ct[8] == 1)
      reply(f, s, e, t, NULL, 0);
    return;
  case 0x05: /* Action */
    for (int i = 0; i < f->n; i++) {
      servo *x = &f->sv[i];
      if ((!bcast && x != s) || !x->reg_pending)
        continue;
      do_write(f, x, e, x->reg_addr, x->reg_data, x->reg_len, t);
      x->reg_pending = 0;
    }
    if (!bcast && s->ct[8] == 1)
      reply(f, s, e, t, NULL, 0);
    return;
  case 0x06: /* Restore factory parameters except the ID */
  case 0x0A: /* Reset */
  case 0x0B: /* Position calibrate */
    if (bcast)
      return;
    if (inst == 0x06) {
      uint8_t id_keep = s->ct[5];
      power_on(f, s, e, t, 0);
      s->ct[5] = id_keep;
    } else if (inst == 0x0B) {
      tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
      double want = n >= 2 ? (double)(f->big_endian ? p[0] << 8 | p[1]
                                                    : p[0] | p[1] << 8)
                           : 2048;
      s->zero_shift = m->pos - want;
    }
    if (s->ct[8] == 1)
      reply(f, s, e, t, NULL, 0);
    return;
  case 0x08: /* Reboot: no reply */
    if (!bcast)
      power_on(f, s, e, t, 1);
    return;
  case 0x82: { /* Sync Read */
    if (!bcast || n < 2)
      return;
    tn_ns tc = t;
    for (unsigned i = 2; i < n; i++) {
      servo *x = find_servo(f, p[i]);
      if (x && read_into(f, x, e, p[0], p[1], t, data) == 0)
        tc = reply(f, x, e, tc, data, p[1]);
    }
    return;
  }
  case 0x83: { /* Sync Write */
    if (!bcast || n < 2 || p[1] == 0)
      return;
    unsigned L = p[1];
    for (unsigned i = 2; i + 1 + L <= n; i += 1 + L) {
      servo *x = find_servo(f, p[i]);
      if (x)
        do_write(f, x, e, p[0], p + i + 1, L, t);
    }
    return;
  }
  default:
    return;
  }
}

static void rx_byte(tn_emu *e, uint8_t b, tn_ns t) {
  feetech *f = tn_emu_priv(e);
  int rc = tn_emu_ff_feed(&f->ff, b);
  if (rc == 0)
    return;
  f->ff.n = 0;
  if (rc < 0)
    return;
  frame(e, f, f->ff.buf[2], f->ff.buf[4], f->ff.buf + 5,
        (unsigned)(f->ff.buf[3] - 2), t);
}

static void event(tn_emu *e, const tn_sim_fault *ft, tn_ns t) {
  feetech *f = tn_emu_priv(e);
  for (int i = 0; i < f->n; i++) {
    servo *s = &f->sv[i];
    int id = tn_emu_channel_id(e, s->ch);
    if (ft->kind != TN_SIM_FAULT_BROWNOUT &&
        ft->id != TN_SIM_FAULT_ALL_IDS && ft->id != id)
      continue;
    uint8_t bits = 0;
    switch (ft->kind) {
    case TN_SIM_FAULT_OVERLOAD:
    case TN_SIM_FAULT_STALL:
      bits = ST_OVERLOAD;
      break;
    case TN_SIM_FAULT_OVERHEAT:
      bits = ST_TEMP;
      s->ct[63] = (uint8_t)(s->ct[13] + 1);
      break;
    case TN_SIM_FAULT_BROWNOUT:
      power_on(f, s, e, t, 1);
      break;
    case TN_SIM_FAULT_DROP:
    case TN_SIM_FAULT_CORRUPT:
    case TN_SIM_FAULT_LATENCY:
    case TN_SIM_FAULT_SILENT:
      break;
    }
    if (bits) {
      s->ct[65] |= bits;
      /* The Unload mask (19) says which conditions drop the torque. */
      if (s->ct[19] & bits) {
        s->ct[40] = 0;
        tn_sim_servo_set_enabled(tn_emu_servo(e, s->ch, t), t, 0);
      }
    }
  }
}

static int init(tn_emu *e, const tn_hw_device_config *c) {
  feetech *f = tn_emu_priv(e);
  const char *fam = tn_hw_config_option(c, "family");
  if (!fam || strcmp(fam, "sts") == 0)
    f->big_endian = 0;
  else if (strcmp(fam, "scs") == 0)
    f->big_endian = 1;
  else
    return TN_EINVAL;
  long at;
  int rc = tn_emu_opt_long(c, "auto_torque", 1, 0, 1, &at);
  if (rc)
    return rc;
  f->auto_torque = (int)at;
  f->max_pos = f->big_endian ? 1023 : 4095;
  /* STS3215 at 12 V: about 3400 steps/s (feetech_scs.md); SCS0009 about
   * 0.1 s per 60 degrees over 1024 steps per 200 degrees. */
  f->hw_vel = f->big_endian ? 3000 : 3400;
  /* initial: every servo's power-on position; absent: drawn from the seed
   * (or pose_range). Torque is off at power-on either way. */
  if ((rc = tn_emu_opt_double(c, "initial", (double)NAN, &f->initial)) != 0)
    return rc;
  int ids[MAX_SERVOS], n;
  if ((rc = tn_emu_opt_ids(c, "1", 0, 253, ids, MAX_SERVOS, &n)) != 0)
    return rc;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, f->max_pos, f->initial);
  p.tau_s = 0.008;
  p.quantum = 1;
  if ((rc = tn_emu_opt_servo(c, &p)) != 0)
    return rc;
  f->extra_delay = tn_emu_opt_delay(c, 0);
  for (int i = 0; i < n; i++) {
    servo *s = &f->sv[i];
    int ch = tn_emu_add_channel(e, ids[i], &p);
    if (ch < 0)
      return ch;
    s->ch = ch;
    power_on(f, s, e, tn_emu_t0(e), 0);
    s->ct[5] = (uint8_t)ids[i];
  }
  f->n = n;
  return 0;
}

const tn_emu_ops tn_emu_feetech_ops = {
    .driver = "feetech",
    .priv_size = sizeof(feetech),
    .default_baud = 1000000,
    .init = init,
    .rx_byte = rx_byte,
    .event = event,
    .tick = NULL,
};
