/* ROBOTIS Dynamixel emulator, device side, from dynamixel.md: a bus of many
 * IDs speaking Protocol 2.0 (X-series control table, XM430-W210 defaults) or
 * Protocol 1.0 (AX-12A control table), chosen by the "protocol" option.
 * Ping, Read, Write, Reg Write/Action, Factory Reset, Reboot, Clear,
 * Sync/Bulk Read and Write; status packets after each servo's Return Delay
 * Time, chained on the bus in list order; Status Return Level; hardware
 * error status with the Alert bit in every status packet and the Shutdown
 * mask; the bus watchdog (address 98; e-Manual "Bus Watchdog"): when no
 * instruction packet reaches a servo within 98 x 20 ms while its torque is
 * on, it stops where it is at once (profile applied as 0), KEEPS its torque
 * on and holds, 98 reads 255 (-1), and the goal items (100, 102, 104, 116)
 * answer Data Range Error until 98 is written 0. Servos power up with
 * torque off, the shaft at `initial` or at a pose drawn from the seed.
 *
 * Not emulated: current, velocity and PWM operating modes move nothing (the
 * goal is stored), indirect addresses read as zero, control-table backup,
 * Fast Sync Read, and the multi-turn clear only acknowledges. */
#include "sim/emu_impl.h"

#include "core/err.h"

#include <math.h>
#include <string.h>

#define MAX_SERVOS 64
#define TABLE 256
#define MAX_PKT 1024

enum { R, EE, RW };

typedef struct item {
  uint8_t addr, size, acc;
  int32_t def;
} item;

/* X-series (XM430-W210) items this emulator knows; dynamixel.md §3. */
static const item x_items[] = {
    {0, 2, R, 1030},  {2, 4, R, 0},     {6, 1, R, 38},    {7, 1, EE, 1},
    {8, 1, EE, 1},    {9, 1, EE, 250},  {10, 1, EE, 0},   {11, 1, EE, 3},
    {12, 1, EE, 255}, {13, 1, EE, 2},   {20, 4, EE, 0},   {24, 4, EE, 10},
    {31, 1, EE, 80},  {32, 2, EE, 160}, {34, 2, EE, 95},  {36, 2, EE, 885},
    {38, 2, EE, 1193}, {44, 4, EE, 330}, {48, 4, EE, 4095}, {52, 4, EE, 0},
    {63, 1, EE, 52},  {64, 1, RW, 0},   {65, 1, RW, 0},   {68, 1, RW, 2},
    {69, 1, R, 0},    {70, 1, R, 0},    {76, 2, RW, 1920}, {78, 2, RW, 100},
    {80, 2, RW, 0},   {82, 2, RW, 0},   {84, 2, RW, 800}, {88, 2, RW, 0},
    {90, 2, RW, 0},   {98, 1, RW, 0},   {100, 2, RW, 885}, {102, 2, RW, 1193},
    {104, 4, RW, 0},  {108, 4, RW, 0},  {112, 4, RW, 0},  {116, 4, RW, 0},
    {120, 2, R, 0},   {122, 1, R, 0},   {123, 1, R, 0},   {124, 2, R, 0},
    {126, 2, R, 0},   {128, 4, R, 0},   {132, 4, R, 0},   {136, 4, R, 0},
    {140, 4, R, 0},   {144, 2, R, 119}, {146, 1, R, 36},
};

/* AX-12A items; dynamixel.md §6 and the AX control table it summarises. */
static const item ax_items[] = {
    {0, 2, R, 12},    {2, 1, R, 24},    {3, 1, EE, 1},    {4, 1, EE, 1},
    {5, 1, EE, 250},  {6, 2, EE, 0},    {8, 2, EE, 1023}, {11, 1, EE, 70},
    {12, 1, EE, 60},  {13, 1, EE, 140}, {14, 2, EE, 1023}, {16, 1, EE, 2},
    {17, 1, EE, 36},  {18, 1, EE, 36},  {24, 1, RW, 0},   {25, 1, RW, 0},
    {26, 1, RW, 1},   {27, 1, RW, 1},   {28, 1, RW, 32},  {29, 1, RW, 32},
    {30, 2, RW, 512}, {32, 2, RW, 0},   {34, 2, RW, 1023}, {36, 2, R, 0},
    {38, 2, R, 0},    {40, 2, R, 0},    {42, 1, R, 120},  {43, 1, R, 32},
    {44, 1, R, 0},    {46, 1, R, 0},    {47, 1, RW, 0},   {48, 2, RW, 32},
};

/* Addresses by protocol: X (2.0) first, AX (1.0) second. */
typedef struct layout {
  int id, baud, rdt, srl, torque, goal, present, hw_err, temp, moving;
  int temp_limit, max_lim, min_lim;
} layout;
static const layout X = {7, 8, 9, 68, 64, 116, 132, 70, 146, 122, 31, 48, 52};
static const layout AX = {3, 4, 5, 16, 24, 30, 36, -1, 43, 46, 11, 8, 6};

/* X units: velocity 0.229 rev/min, acceleration 214.577 rev/min^2, 4096
 * ticks per revolution. AX: 1024 ticks over 300 degrees, speed 0.111 rpm. */
#define X_VEL (0.229 * 4096.0 / 60.0)
#define X_ACC (214.577 * 4096.0 / 3600.0)
#define AX_VEL (0.111 * 360.0 / 60.0 * 1023.0 / 300.0)
/* AX-12A no-load speed 0.169 s per 60 degrees. */
#define AX_HW_VEL (60.0 / 0.169 * 1023.0 / 300.0)

/* Protocol 1.0 error bits. */
enum {
  E1_VOLTAGE = 1, E1_ANGLE = 2, E1_HEAT = 4, E1_RANGE = 8, E1_CHECKSUM = 16,
  E1_OVERLOAD = 32, E1_INSTRUCTION = 64
};
/* Protocol 2.0 hardware error bits (address 70). */
enum { HW_HEAT = 4, HW_OVERLOAD = 32 };

typedef struct servo {
  int ch; /* channel index in the emulator */
  uint8_t ct[TABLE];
  int reg_pending;
  unsigned reg_addr, reg_len;
  uint8_t reg_data[MAX_PKT];
  tn_ns wd_last;
  uint8_t err1; /* protocol 1.0 latched error bits (heat, overload) */
} servo;

typedef struct dxl {
  int proto;
  const item *items;
  int n_items;
  const layout *L;
  double initial;
  long model;
  servo sv[MAX_SERVOS];
  int n;
  /* receiver */
  uint8_t buf[MAX_PKT + 16];
  int len;
  tn_emu_ff_parser ff;
  tn_ns extra_delay;
} dxl;

/* --- checksums ------------------------------------------------------------ */

static uint16_t crc16(const uint8_t *d, size_t n) {
  uint16_t crc = 0;
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)(d[i] << 8);
    for (int k = 0; k < 8; k++)
      crc = (uint16_t)(crc & 0x8000 ? (crc << 1) ^ 0x8005 : crc << 1);
  }
  return crc;
}

/* --- control table ------------------------------------------------------- */

static uint32_t ct_get(const servo *s, int addr, int size) {
  uint32_t v = 0;
  for (int i = size - 1; i >= 0; i--)
    v = v << 8 | s->ct[addr + i];
  return v;
}

static void ct_set(servo *s, int addr, int size, uint32_t v) {
  for (int i = 0; i < size; i++)
    s->ct[addr + i] = (uint8_t)(v >> (8 * i));
}

static int id_of(const dxl *d, const servo *s) {
  return s->ct[d->L->id];
}

static void table_defaults(dxl *d, servo *s, int keep_eeprom) {
  for (int i = 0; i < d->n_items; i++) {
    const item *it = &d->items[i];
    if (keep_eeprom && it->addr < (d->proto == 2 ? 64 : 24))
      continue;
    ct_set(s, it->addr, it->size, (uint32_t)it->def);
  }
  ct_set(s, 0, 2, (uint32_t)d->model);
  s->reg_pending = 0;
  s->err1 = 0;
}

static servo *find_servo(dxl *d, int id) {
  for (int i = 0; i < d->n; i++)
    if (id_of(d, &d->sv[i]) == id)
      return &d->sv[i];
  return NULL;
}

/* --- the servo model behind the table ------------------------------------- */

static tn_ns return_delay(const dxl *d, const servo *s) {
  return (tn_ns)s->ct[d->L->rdt] * 2 * TN_NS_PER_US + d->extra_delay;
}

static double hw_vel(const dxl *d, const servo *s) {
  if (d->proto == 2)
    return (double)ct_get(s, 44, 4) * X_VEL;
  return AX_HW_VEL;
}

static void apply_profile(dxl *d, servo *s, tn_emu *e, tn_ns t) {
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  double hw = hw_vel(d, s);
  if (d->proto == 2) {
    if (s->ct[10] & 4)
      return; /* time-based: limits are set per move */
    double pv = (double)(int32_t)ct_get(s, 112, 4);
    double pa = (double)(int32_t)ct_get(s, 108, 4);
    double v = pv > 0 ? fmin(pv * X_VEL, hw) : hw;
    tn_sim_servo_set_limits(m, t, v, pa > 0 ? pa * X_ACC : 0);
  } else {
    double sp = (double)(ct_get(s, 32, 2) & 0x3FF);
    tn_sim_servo_set_limits(m, t, sp > 0 ? fmin(sp * AX_VEL, hw) : hw, 0);
  }
}

static int32_t homing(const dxl *d, const servo *s) {
  return d->proto == 2 ? (int32_t)ct_get(s, 20, 4) : 0;
}

static void move_to_goal(dxl *d, servo *s, tn_emu *e, tn_ns t) {
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  double goal;
  if (d->proto == 2) {
    if (s->ct[11] != 3 && s->ct[11] != 4 && s->ct[11] != 5)
      return;
    goal = (double)((int32_t)ct_get(s, 116, 4) - homing(d, s));
    if (s->ct[10] & 4) {
      /* Time-based profile: Profile Velocity is the move's time and
       * Profile Acceleration its ramp time, both in ms. */
      double T = (double)ct_get(s, 112, 4) * 1e-3;
      double Ta = (double)ct_get(s, 108, 4) * 1e-3;
      double dist = fabs(goal - m->pos);
      if (Ta > T / 2)
        Ta = T / 2;
      double v = 0, a = 0;
      if (T > 0 && dist > 0) {
        v = dist / (T - Ta);
        a = Ta > 0 ? v / Ta : 0;
      }
      double hw = hw_vel(d, s);
      tn_sim_servo_set_limits(m, t, v > 0 ? fmin(v, hw) : hw, a);
    }
  } else {
    goal = (double)(ct_get(s, 30, 2) & 0x3FF);
  }
  tn_sim_servo_set_target(m, t, goal);
}

/* Refresh the live items (present position and friends) before a read. */
static void refresh(dxl *d, servo *s, tn_emu *e, tn_ns t) {
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  int stalled = tn_emu_stalled(e, s->ch);
  long pos = lround(m->pos);
  int moving = tn_sim_servo_moving(m) && !stalled;
  if (d->proto == 2) {
    ct_set(s, 132, 4, (uint32_t)(int32_t)(pos + homing(d, s)));
    ct_set(s, 128, 4, (uint32_t)(int32_t)lround(m->vel / X_VEL));
    ct_set(s, 140, 4, (uint32_t)(int32_t)lround(m->ref + homing(d, s)));
    ct_set(s, 136, 4, (uint32_t)(int32_t)lround(m->ref_vel / X_VEL));
    ct_set(s, 120, 2, (uint32_t)((t - tn_emu_t0(e)) / TN_NS_PER_MS % 32768));
    ct_set(s, 122, 1, (uint32_t)moving);
    ct_set(s, 123, 1, (uint32_t)(moving ? 0x03 : 0x01));
    /* A blocked servo pushes with everything the current limit allows. */
    ct_set(s, 126, 2, stalled && s->ct[64] ? ct_get(s, 38, 2) : 0);
  } else {
    unsigned sp = (unsigned)lround(fabs(m->vel) / AX_VEL);
    if (sp > 1023)
      sp = 1023;
    ct_set(s, 36, 2, (uint32_t)(pos < 0 ? 0 : pos > 1023 ? 1023 : pos));
    ct_set(s, 38, 2, sp | (m->vel < 0 ? 0x400u : 0));
    ct_set(s, 40, 2, stalled && s->ct[24] ? 0x3FF : 0);
    ct_set(s, 46, 1, (uint32_t)moving);
    ct_set(s, 44, 1, (uint32_t)s->reg_pending);
  }
}

/* Raise hardware error bits; those in the Shutdown mask turn torque off. */
static void raise_error(dxl *d, servo *s, tn_emu *e, uint8_t bits2,
                        uint8_t bits1, tn_ns t) {
  if (d->proto == 2) {
    s->ct[70] |= bits2;
    if (s->ct[70] & s->ct[63]) {
      s->ct[64] = 0;
      tn_sim_servo_set_enabled(tn_emu_servo(e, s->ch, t), t, 0);
    }
  } else {
    s->err1 |= bits1;
    if (s->err1 & s->ct[18]) {
      s->ct[24] = 0;
      tn_sim_servo_set_enabled(tn_emu_servo(e, s->ch, t), t, 0);
    }
  }
}

/* --- status packets -------------------------------------------------------- */

/* Send a status packet for s with error byte err and params p[n], after its
 * return delay counted from t; returns when it has left the wire. */
static tn_ns status(dxl *d, servo *s, tn_emu *e, tn_ns t, uint8_t err,
                    const uint8_t *p, size_t n) {
  uint8_t out[MAX_PKT * 2];
  size_t k;
  uint8_t id = (uint8_t)id_of(d, s);
  if (d->proto == 2) {
    if (s->ct[70])
      err |= 0x80;
    /* Body: INST ERR params, stuffed after every FF FF FD. */
    uint8_t body[MAX_PKT + 2];
    body[0] = 0x55;
    body[1] = err;
    if (n > MAX_PKT)
      return t;
    if (n)
      memcpy(body + 2, p, n);
    out[0] = 0xFF, out[1] = 0xFF, out[2] = 0xFD, out[3] = 0x00, out[4] = id;
    k = 7;
    for (size_t i = 0; i < n + 2; i++) {
      out[k++] = body[i];
      if (k >= 10 && out[k - 3] == 0xFF && out[k - 2] == 0xFF &&
          out[k - 1] == 0xFD)
        out[k++] = 0xFD;
    }
    size_t len = k - 7 + 2;
    out[5] = (uint8_t)(len & 0xFF);
    out[6] = (uint8_t)(len >> 8);
    uint16_t c = crc16(out, k);
    out[k++] = (uint8_t)(c & 0xFF);
    out[k++] = (uint8_t)(c >> 8);
  } else {
    if (n > 250)
      return t;
    k = tn_emu_ff_build(out, id, err | s->err1, p, n);
  }
  return tn_emu_reply(e, t, return_delay(d, s), out, k);
}

/* Status Return Level: 0 Ping only, 1 Ping and Read, 2 everything. */
static int answers(const dxl *d, const servo *s, int is_read) {
  int srl = s->ct[d->L->srl];
  return srl >= 2 || (srl == 1 && is_read);
}

/* --- instruction handlers ------------------------------------------------ */

/* Result codes of 2.0, mapped to 1.0 bits by err_code(). */
enum { OK = 0, FAIL = 1, INSTR = 2, CRC = 3, RANGE = 4, LENGTH = 5,
       LIMIT = 6, ACCESS = 7 };

static uint8_t err_code(const dxl *d, int code) {
  if (d->proto == 2)
    return (uint8_t)code;
  switch (code) {
  case OK: return 0;
  case INSTR: return E1_INSTRUCTION;
  case CRC: return E1_CHECKSUM;
  case LIMIT: return E1_ANGLE;
  default: return E1_RANGE;
  }
}

/* Validate and apply a write of data[n] at addr; returns a result code. */
static int do_write(dxl *d, servo *s, tn_emu *e, unsigned addr,
                    const uint8_t *data, unsigned n, tn_ns t) {
  if (n == 0 || addr + n > TABLE)
    return LENGTH;
  int torque = s->ct[d->L->torque];
  /* Every item touched must be covered whole, writable, and EEPROM only
   * while torque is off (Protocol 2.0's "ROM lock"). */
  for (unsigned a = addr; a < addr + n;) {
    const item *it = NULL;
    for (int i = 0; i < d->n_items; i++)
      if (a >= d->items[i].addr && a < (unsigned)d->items[i].addr +
                                           d->items[i].size)
        it = &d->items[i];
    if (!it)
      return ACCESS;
    if (it->addr < addr || it->addr + it->size > addr + n)
      return LENGTH;
    if (it->acc == R)
      return ACCESS;
    if (it->acc == EE && torque && d->proto == 2)
      return ACCESS;
    a = it->addr + it->size;
  }
  /* Value checks on the items whose limits the device enforces. */
  servo tmp = *s;
  memcpy(tmp.ct + addr, data, n);
  if (d->proto == 2) {
    if (addr <= 116 && addr + n >= 120 && tmp.ct[11] == 3) {
      int32_t g = (int32_t)ct_get(&tmp, 116, 4);
      if (g < (int32_t)ct_get(&tmp, 52, 4) || g > (int32_t)ct_get(&tmp, 48, 4))
        return LIMIT;
    }
    if (addr <= 64 && addr + n > 64 && tmp.ct[64] > 1)
      return RANGE;
    if (addr <= 7 && addr + n > 7 && tmp.ct[7] > 252)
      return RANGE;
    if (addr <= 98 && addr + n > 98 && tmp.ct[98] != 0 &&
        (s->ct[98] == 255 || tmp.ct[98] > 127))
      return RANGE; /* 1..127 arm it; an expired one is cleared with 0 */
    /* After a bus watchdog expiry the goal values are read-only: the
     * e-Manual's example answers a Goal Velocity write with Data Range
     * Error until 98 is written 0 (in the same packet counts too). */
    if (s->ct[98] == 255 && tmp.ct[98] == 255 &&
        ((addr < 108 && addr + n > 100) || (addr < 120 && addr + n > 116)))
      return RANGE;
  } else {
    if (addr <= 30 && addr + n >= 32) {
      unsigned g = (unsigned)ct_get(&tmp, 30, 2);
      if (g > 1023)
        return RANGE;
      if (g < ct_get(&tmp, 6, 2) || g > ct_get(&tmp, 8, 2))
        return LIMIT;
    }
    if (addr <= 3 && addr + n > 3 && tmp.ct[3] > 253)
      return RANGE;
  }
  int old_mode = s->ct[11];
  memcpy(s->ct + addr, data, n);
#define TOUCH(a) (addr <= (unsigned)(a) && addr + n > (unsigned)(a))
  const layout *L = d->L;
  if (TOUCH(L->torque) && s->ct[L->torque] != torque) {
    tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
    tn_sim_servo_set_enabled(m, t, s->ct[L->torque]);
    if (s->ct[L->torque]) {
      /* Torque on holds where the shaft is: the goal becomes present. */
      long pos = lround(m->pos);
      if (d->proto == 2)
        ct_set(s, 116, 4, (uint32_t)(int32_t)(pos + homing(d, s)));
      else
        ct_set(s, 30, 2, (uint32_t)pos);
    }
  }
  if (d->proto == 2) {
    if (TOUCH(11) && s->ct[11] != old_mode) {
      /* e-Manual: changing the operating mode clears the profile. */
      ct_set(s, 108, 4, 0);
      ct_set(s, 112, 4, 0);
    }
    if (TOUCH(98))
      s->wd_last = t;
    if (TOUCH(44) || TOUCH(108) || TOUCH(112) || TOUCH(11) || TOUCH(10))
      apply_profile(d, s, e, t);
    if (TOUCH(116) && s->ct[64])
      move_to_goal(d, s, e, t);
  } else {
    if (TOUCH(32))
      apply_profile(d, s, e, t);
    if (TOUCH(30) && s->ct[24])
      move_to_goal(d, s, e, t);
  }
#undef TOUCH
  return OK;
}

static int do_read(dxl *d, servo *s, tn_emu *e, unsigned addr, unsigned n,
                   tn_ns t, uint8_t *out) {
  if (n == 0 || addr + n > TABLE)
    return RANGE;
  refresh(d, s, e, t);
  memcpy(out, s->ct + addr, n);
  return OK;
}

static void power_on(dxl *d, servo *s, tn_emu *e, tn_ns t, int keep_eeprom) {
  table_defaults(d, s, keep_eeprom);
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  tn_sim_servo_set_enabled(m, t, 0);
  apply_profile(d, s, e, t);
  s->wd_last = t;
}

static void feed_watchdog(dxl *d, servo *s, tn_ns t) {
  (void)d;
  s->wd_last = t;
}

/* One instruction for servo s (or for every servo when s is NULL and the
 * packet was broadcast). */
static void instruction(tn_emu *e, dxl *d, int id, uint8_t inst,
                        const uint8_t *p, unsigned n, tn_ns t) {
  int bcast = id == 0xFE;
  servo *s = bcast ? NULL : find_servo(d, id);
  if (!bcast && !s)
    return; /* another device's packet */
  if (bcast) {
    for (int i = 0; i < d->n; i++)
      feed_watchdog(d, &d->sv[i], t);
  } else {
    feed_watchdog(d, s, t);
  }
  int two = d->proto == 2;
  unsigned aw = two ? 2 : 1; /* address and length width */
  uint8_t data[MAX_PKT];
  int rc;
  switch (inst) {
  case 0x01: /* Ping */
    if (bcast) {
      /* Each servo in ID order, each after the previous status. */
      tn_ns tc = t;
      for (int want = 0; want < 253; want++) {
        servo *x = find_servo(d, want);
        if (!x)
          continue;
        uint8_t pr[3] = {x->ct[0], x->ct[1], x->ct[6]};
        tc = status(d, x, e, tc, 0, pr, two ? 3 : 0);
      }
    } else {
      uint8_t pr[3] = {s->ct[0], s->ct[1], s->ct[6]};
      status(d, s, e, t, 0, pr, two ? 3 : 0);
    }
    return;
  case 0x02: { /* Read */
    if (bcast || n != 2 * aw) {
      if (!bcast && answers(d, s, 1))
        status(d, s, e, t, err_code(d, LENGTH), NULL, 0);
      return;
    }
    unsigned addr = two ? tn_emu_le16(p) : p[0];
    unsigned len = two ? tn_emu_le16(p + 2) : p[1];
    rc = do_read(d, s, e, addr, len, t, data);
    if (answers(d, s, 1))
      status(d, s, e, t, err_code(d, rc), data, rc == OK ? len : 0);
    return;
  }
  case 0x03: /* Write */
  case 0x04: /* Reg Write */
    if (n < aw + 1) {
      rc = LENGTH;
    } else {
      unsigned addr = two ? tn_emu_le16(p) : p[0];
      if (bcast) {
        for (int i = 0; i < d->n; i++) {
          if (inst == 0x03) {
            do_write(d, &d->sv[i], e, addr, p + aw, n - aw, t);
          } else {
            d->sv[i].reg_pending = 1;
            d->sv[i].reg_addr = addr;
            d->sv[i].reg_len = n - aw;
            memcpy(d->sv[i].reg_data, p + aw, n - aw);
          }
        }
        return;
      }
      if (inst == 0x03) {
        rc = do_write(d, s, e, addr, p + aw, n - aw, t);
      } else {
        s->reg_pending = 1;
        s->reg_addr = addr;
        s->reg_len = n - aw;
        memcpy(s->reg_data, p + aw, n - aw);
        if (two)
          s->ct[69] = 1;
        rc = OK;
      }
    }
    if (!bcast && answers(d, s, 0))
      status(d, s, e, t, err_code(d, rc), NULL, 0);
    return;
  case 0x05: /* Action */
    for (int i = 0; i < d->n; i++) {
      servo *x = &d->sv[i];
      if (s && x != s)
        continue;
      rc = INSTR;
      if (x->reg_pending) {
        rc = do_write(d, x, e, x->reg_addr, x->reg_data, x->reg_len, t);
        x->reg_pending = 0;
        if (two)
          x->ct[69] = 0;
      }
      if (!bcast && answers(d, x, 0))
        status(d, x, e, t, err_code(d, rc), NULL, 0);
    }
    return;
  case 0x06: { /* Factory Reset */
    if (bcast)
      return; /* refused on a bus: it would give every servo ID 1 */
    int opt = two && n >= 1 ? p[0] : 0xFF;
    if (answers(d, s, 0))
      status(d, s, e, t, 0, NULL, 0);
    uint8_t keep_id = s->ct[d->L->id], keep_baud = s->ct[d->L->baud];
    power_on(d, s, e, t, 0);
    if (opt == 0x01 || opt == 0x02)
      s->ct[d->L->id] = keep_id;
    if (opt == 0x02)
      s->ct[d->L->baud] = keep_baud;
    return;
  }
  case 0x08: /* Reboot */
    if (bcast || !two)
      return;
    if (answers(d, s, 0))
      status(d, s, e, t, 0, NULL, 0);
    power_on(d, s, e, t, 1);
    return;
  case 0x10: /* Clear (multi-turn): acknowledged */
    if (bcast || !two)
      return;
    if (answers(d, s, 0))
      status(d, s, e, t, n == 5 && p[0] == 1 ? 0 : err_code(d, RANGE), NULL,
                 0);
    return;
  case 0x82: { /* Sync Read (2.0) */
    if (!bcast || !two || n < 4)
      return;
    unsigned addr = tn_emu_le16(p), len = tn_emu_le16(p + 2);
    tn_ns tc = t;
    for (unsigned i = 4; i < n; i++) {
      servo *x = find_servo(d, p[i]);
      if (!x)
        continue;
      feed_watchdog(d, x, t);
      rc = do_read(d, x, e, addr, len, t, data);
      tc = status(d, x, e, tc, err_code(d, rc), data, rc == OK ? len : 0);
    }
    return;
  }
  case 0x83: { /* Sync Write */
    if (!bcast || n < 2 * aw)
      return;
    unsigned addr = two ? tn_emu_le16(p) : p[0];
    unsigned len = two ? tn_emu_le16(p + 2) : p[1];
    if (len == 0)
      return;
    for (unsigned i = 2 * aw; i + 1 + len <= n; i += 1 + len) {
      servo *x = find_servo(d, p[i]);
      if (x) {
        feed_watchdog(d, x, t);
        do_write(d, x, e, addr, p + i + 1, len, t);
      }
    }
    return;
  }
  case 0x92: { /* Bulk Read */
    if (!bcast)
      return;
    tn_ns tc = t;
    if (two) {
      for (unsigned i = 0; i + 5 <= n; i += 5) {
        servo *x = find_servo(d, p[i]);
        if (!x)
          continue;
        unsigned addr = tn_emu_le16(p + i + 1), len = tn_emu_le16(p + i + 3);
        feed_watchdog(d, x, t);
        rc = do_read(d, x, e, addr, len, t, data);
        tc = status(d, x, e, tc, err_code(d, rc), data, rc == OK ? len : 0);
      }
    } else {
      for (unsigned i = 1; i + 3 <= n; i += 3) {
        servo *x = find_servo(d, p[i + 1]);
        if (!x)
          continue;
        unsigned len = p[i], addr = p[i + 2];
        rc = do_read(d, x, e, addr, len, t, data);
        tc = status(d, x, e, tc, err_code(d, rc), data, rc == OK ? len : 0);
      }
    }
    return;
  }
  case 0x93: { /* Bulk Write (2.0) */
    if (!bcast || !two)
      return;
    for (unsigned i = 0; i + 5 <= n;) {
      unsigned addr = tn_emu_le16(p + i + 1), len = tn_emu_le16(p + i + 3);
      if (i + 5 + len > n)
        break;
      servo *x = find_servo(d, p[i]);
      if (x) {
        feed_watchdog(d, x, t);
        do_write(d, x, e, addr, p + i + 5, len, t);
      }
      i += 5 + len;
    }
    return;
  }
  default:
    if (!bcast)
      status(d, s, e, t, err_code(d, INSTR), NULL, 0);
    return;
  }
}

/* --- receivers ------------------------------------------------------------ */

static const uint8_t HDR2[4] = {0xFF, 0xFF, 0xFD, 0x00};

static void rx2(tn_emu *e, dxl *d, uint8_t b, tn_ns t) {
  d->buf[d->len++] = b;
  /* Resynchronise on the 4-byte header: drop bytes until what is held is a
   * prefix of FF FF FD 00. */
  while (d->len > 0 && d->len <= 4 &&
         memcmp(d->buf, HDR2, (size_t)d->len) != 0) {
    memmove(d->buf, d->buf + 1, (size_t)--d->len);
  }
  if (d->len < 7)
    return;
  unsigned len = tn_emu_le16(d->buf + 5);
  if (len < 3 || len > MAX_PKT) {
    d->len = 0;
    return;
  }
  if ((unsigned)d->len < 7 + len)
    return;
  int id = d->buf[4];
  uint16_t got = (uint16_t)(d->buf[5 + len] | d->buf[6 + len] << 8);
  uint16_t want = crc16(d->buf, 5 + len);
  d->len = 0;
  if (got != want) {
    servo *s = id == 0xFE ? NULL : find_servo(d, id);
    if (s)
      status(d, s, e, t, CRC, NULL, 0);
    return;
  }
  /* Remove the stuffing: FD after every FF FF FD inside INST..params. */
  uint8_t body[MAX_PKT];
  unsigned n = 0;
  const uint8_t *src = d->buf + 7;
  unsigned blen = len - 2;
  for (unsigned i = 0; i < blen; i++) {
    body[n++] = src[i];
    if (i >= 3 && src[i] == 0xFD && src[i - 1] == 0xFD &&
        src[i - 2] == 0xFF && src[i - 3] == 0xFF)
      n--;
  }
  instruction(e, d, id, body[0], body + 1, n - 1, t);
}

static void rx1(tn_emu *e, dxl *d, uint8_t b, tn_ns t) {
  int rc = tn_emu_ff_feed(&d->ff, b);
  if (rc == 0)
    return;
  int id = d->ff.buf[2], len = d->ff.buf[3];
  d->ff.n = 0;
  if (rc < 0) {
    servo *s = id == 0xFE ? NULL : find_servo(d, id);
    if (s)
      status(d, s, e, t, E1_CHECKSUM, NULL, 0);
    return;
  }
  instruction(e, d, id, d->ff.buf[4], d->ff.buf + 5, (unsigned)(len - 2), t);
}

static void rx_byte(tn_emu *e, uint8_t b, tn_ns t) {
  dxl *d = tn_emu_priv(e);
  if (d->proto == 2)
    rx2(e, d, b, t);
  else
    rx1(e, d, b, t);
}

/* --- faults and housekeeping ---------------------------------------------- */

static void event(tn_emu *e, const tn_sim_fault *f, tn_ns t) {
  dxl *d = tn_emu_priv(e);
  for (int i = 0; i < d->n; i++) {
    servo *s = &d->sv[i];
    int id = tn_emu_channel_id(e, s->ch);
    if (f->kind != TN_SIM_FAULT_BROWNOUT && f->id != TN_SIM_FAULT_ALL_IDS &&
        f->id != id)
      continue;
    switch (f->kind) {
    case TN_SIM_FAULT_OVERLOAD:
    case TN_SIM_FAULT_STALL:
      raise_error(d, s, e, HW_OVERLOAD, E1_OVERLOAD, t);
      break;
    case TN_SIM_FAULT_OVERHEAT:
      s->ct[d->L->temp] = (uint8_t)(s->ct[d->L->temp_limit] + 1);
      raise_error(d, s, e, HW_HEAT, E1_HEAT, t);
      break;
    case TN_SIM_FAULT_BROWNOUT:
      /* RAM is lost, EEPROM survives; the shaft stays where it was. */
      power_on(d, s, e, t, 1);
      break;
    case TN_SIM_FAULT_DROP:
    case TN_SIM_FAULT_CORRUPT:
    case TN_SIM_FAULT_LATENCY:
    case TN_SIM_FAULT_SILENT:
      break;
    }
  }
}

/* The bus watchdog (2.0, address 98, 20 ms units): no instruction for this
 * servo within the time while torque is on, and it stops where it is at
 * once ("Profile Acceleration(108) and Profile Velocity(112) are applied as
 * 0"), torque staying on, and 98 reads 255. It is not a torque-off: a rig
 * that wants its servos limp on host loss cannot get that from here. */
static void tick(tn_emu *e, tn_ns t) {
  dxl *d = tn_emu_priv(e);
  if (d->proto != 2)
    return;
  for (int i = 0; i < d->n; i++) {
    servo *s = &d->sv[i];
    uint8_t wd = s->ct[98];
    if (wd == 0 || wd > 127 || !s->ct[64])
      continue;
    tn_ns limit = s->wd_last + (tn_ns)wd * 20 * TN_NS_PER_MS;
    if (t >= limit) {
      s->ct[98] = 255;
      tn_sim_servo_stop(tn_emu_servo(e, s->ch, limit), limit);
    }
  }
}

static int init(tn_emu *e, const tn_hw_device_config *c) {
  dxl *d = tn_emu_priv(e);
  long proto;
  int rc = tn_emu_opt_long(c, "protocol", 2, 1, 2, &proto);
  if (rc)
    return rc;
  d->proto = (int)proto;
  if (proto == 2) {
    d->items = x_items;
    d->n_items = (int)(sizeof x_items / sizeof x_items[0]);
    d->L = &X;
  } else {
    d->items = ax_items;
    d->n_items = (int)(sizeof ax_items / sizeof ax_items[0]);
    d->L = &AX;
  }
  int ids[MAX_SERVOS], n;
  if ((rc = tn_emu_opt_ids(c, "1", 0, 252, ids, MAX_SERVOS, &n)) != 0)
    return rc;
  long rdt = -1;
  if ((rc = tn_emu_opt_long(c, "model", proto == 2 ? 1030 : 12, 0, 65535,
                            &d->model)) != 0)
    return rc;
  if ((rc = tn_emu_opt_long(c, "return_delay", -1, -1, 254, &rdt)) != 0)
    return rc;
  /* initial: every servo's power-on position; absent: drawn from the seed
   * inside the position limits (or pose_range). */
  if ((rc = tn_emu_opt_double(c, "initial", (double)NAN, &d->initial)) != 0)
    return rc;
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 0, proto == 2 ? 4095 : 1023, d->initial);
  p.tau_s = 0.005;
  p.quantum = 1;
  if ((rc = tn_emu_opt_servo(c, &p)) != 0)
    return rc;
  /* return_delay_us is the servos' Return Delay Time setting (address 9,
   * 2 us units), the way a rig file states how its servos are set up. */
  double rd_us;
  if ((rc = tn_emu_opt_double(c, "return_delay_us", -1, &rd_us)) != 0)
    return rc;
  if (rd_us >= 0) {
    if (rd_us > 508)
      return TN_EINVAL;
    rdt = lround(rd_us / 2);
  }
  for (int i = 0; i < n; i++) {
    servo *s = &d->sv[i];
    int ch = tn_emu_add_channel(e, ids[i], &p);
    if (ch < 0)
      return ch;
    s->ch = ch;
    power_on(d, s, e, tn_emu_t0(e), 0);
    s->ct[d->L->id] = (uint8_t)ids[i];
    if (rdt >= 0)
      s->ct[d->L->rdt] = (uint8_t)rdt;
    if (proto == 2) {
      static const long rates[] = {9600, 57600, 115200, 1000000,
                                   2000000, 3000000, 4000000, 4500000};
      for (int k = 0; k < 8; k++)
        if (rates[k] == tn_emu_baud(e))
          s->ct[8] = (uint8_t)k;
    }
  }
  d->n = n;
  return 0;
}

const tn_emu_ops tn_emu_dynamixel_ops = {
    .driver = "dynamixel",
    .priv_size = sizeof(dxl),
    .default_baud = 57600,
    .init = init,
    .rx_byte = rx_byte,
    .event = event,
    .tick = tick,
};
