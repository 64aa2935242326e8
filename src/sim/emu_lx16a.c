/* Hiwonder/LewanSoul LX-16A bus servo emulator, device side, from lx16a.md:
 * 55 55 ID LEN CMD params CHK frames, moves by time (MOVE_TIME_WRITE, the
 * pre-loaded MOVE_TIME_WAIT_WRITE started by MOVE_START), MOVE_STOP, the ID,
 * offset, angle/voltage/temperature limit, load, LED and alarm commands and
 * every *_READ reply. A move interpolates linearly over its time.
 *
 * Whether a move loads (torques) an unloaded servo is not documented; the
 * "auto_load" option decides (default 1: it does). Not emulated: motor
 * (continuous rotation) mode stores its speed but does not turn the model;
 * the voltage limit never trips. */
#include "sim/emu_impl.h"

#include "core/err.h"

#include <math.h>
#include <string.h>

#define MAX_SERVOS 64

typedef struct servo {
  int ch;
  int id;
  int pos_cmd, time_ms;       /* last MOVE_TIME_WRITE */
  int wait_pos, wait_time;    /* pre-loaded move; wait_time < 0 when none */
  int offset;                 /* s8, applied to the shaft */
  int offset_saved;
  int lim_lo, lim_hi;
  int vin_lo, vin_hi;
  int temp_max;
  int temp;
  int motor_mode, motor_speed;
  int load;
  int led_off;
  int alarm_mask;
  int alarm; /* active alarm bits (over-temperature, stall) */
} servo;

typedef struct lx16a {
  servo sv[MAX_SERVOS];
  int n;
  int auto_load;
  int vin_mv;
  double hw_vel;
  tn_ns delay_ns;
  uint8_t buf[16];
  int len;
} lx16a;

static servo *find_servo(lx16a *x, int id) {
  for (int i = 0; i < x->n; i++)
    if (x->sv[i].id == id)
      return &x->sv[i];
  return NULL;
}

static void power_on(lx16a *x, servo *s, tn_emu *e, tn_ns t, int keep) {
  if (!keep) {
    s->offset_saved = 0;
    s->lim_lo = 0;
    s->lim_hi = 1000;
    s->vin_lo = 6500;
    s->vin_hi = 12000;
    s->temp_max = 85;
    s->alarm_mask = 7;
  }
  s->offset = s->offset_saved;
  s->wait_time = -1;
  s->motor_mode = s->motor_speed = 0;
  s->load = 0;
  s->led_off = 0;
  s->alarm = 0;
  s->temp = 30;
  tn_sim_servo_set_enabled(tn_emu_servo(e, s->ch, t), t, 0);
  s->pos_cmd = -1; /* no move yet: MOVE_TIME_READ reports the shaft */
  s->time_ms = 0;
  (void)x;
}

static void start_move(lx16a *x, servo *s, tn_emu *e, int pos, int time_ms,
                       tn_ns t) {
  if (pos < s->lim_lo)
    pos = s->lim_lo;
  if (pos > s->lim_hi)
    pos = s->lim_hi;
  s->pos_cmd = pos;
  s->time_ms = time_ms;
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  /* A move loads an unloaded motor (the auto_load option), but not while
   * an alarm in the mask holds it unloaded: the protection would be
   * undone by the next command otherwise. An explicit LOAD write still
   * loads it (the host taking the decision). */
  if (!s->load && x->auto_load && !(s->alarm & s->alarm_mask)) {
    s->load = 1;
    tn_sim_servo_set_enabled(m, t, 1);
  }
  double target = pos + s->offset;
  double dist = fabs(target - m->pos);
  double v = time_ms > 0 ? fmin(dist / (time_ms * 1e-3), x->hw_vel)
                         : x->hw_vel;
  tn_sim_servo_set_limits(m, t, v > 0 ? v : x->hw_vel, 0);
  tn_sim_servo_set_target(m, t, target);
}

static void put16(uint8_t *p, int v) {
  p[0] = (uint8_t)(v & 0xFF);
  p[1] = (uint8_t)((v >> 8) & 0xFF);
}

static void send(lx16a *x, tn_emu *e, tn_ns t, int id, uint8_t cmd,
                 const uint8_t *p, int n) {
  uint8_t out[16];
  out[0] = out[1] = 0x55;
  out[2] = (uint8_t)id;
  out[3] = (uint8_t)(n + 3);
  out[4] = cmd;
  unsigned sum = (unsigned)id + out[3] + cmd;
  for (int i = 0; i < n; i++) {
    out[5 + i] = p[i];
    sum += p[i];
  }
  out[5 + n] = (uint8_t)~sum;
  tn_emu_reply(e, t, x->delay_ns, out, (size_t)n + 6);
}

static void command(tn_emu *e, lx16a *x, servo *s, uint8_t cmd,
                    const uint8_t *p, int n, tn_ns t) {
  uint8_t r[4] = {0};
  int rn = -1; /* reply param count; -1 = no reply */
  tn_sim_servo *m = tn_emu_servo(e, s->ch, t);
  switch (cmd) {
  case 1:
    if (n == 4)
      start_move(x, s, e, (int)tn_emu_le16(p), (int)tn_emu_le16(p + 2), t);
    break;
  case 2:
    put16(r, s->pos_cmd >= 0 ? s->pos_cmd : (int)lround(m->pos) - s->offset);
    put16(r + 2, s->time_ms);
    rn = 4;
    break;
  case 7:
    if (n == 4) {
      s->wait_pos = (int)tn_emu_le16(p);
      s->wait_time = (int)tn_emu_le16(p + 2);
    }
    break;
  case 8:
    put16(r, s->wait_time >= 0 ? s->wait_pos : 0);
    put16(r + 2, s->wait_time >= 0 ? s->wait_time : 0);
    rn = 4;
    break;
  case 11:
    if (s->wait_time >= 0) {
      start_move(x, s, e, s->wait_pos, s->wait_time, t);
      s->wait_time = -1;
    }
    break;
  case 12: {
    double here = m->pos;
    tn_sim_servo_set_target(m, t, here);
    /* Stop means stop now, not brake along the old ramp. */
    tn_sim_servo_set_enabled(m, t, 0);
    tn_sim_servo_set_enabled(m, t, s->load);
    break;
  }
  case 13:
    if (n == 1 && p[0] <= 253)
      s->id = p[0];
    break;
  case 14:
    r[0] = (uint8_t)s->id;
    rn = 1;
    break;
  case 17:
    if (n == 1) {
      int v = (int8_t)p[0];
      if (v >= -125 && v <= 125)
        s->offset = v;
    }
    break;
  case 18:
    s->offset_saved = s->offset;
    break;
  case 19:
    r[0] = (uint8_t)(int8_t)s->offset;
    rn = 1;
    break;
  case 20:
    if (n == 4) {
      int lo = (int)tn_emu_le16(p), hi = (int)tn_emu_le16(p + 2);
      if (lo < hi && hi <= 1000) {
        s->lim_lo = lo;
        s->lim_hi = hi;
      }
    }
    break;
  case 21:
    put16(r, s->lim_lo);
    put16(r + 2, s->lim_hi);
    rn = 4;
    break;
  case 22:
    if (n == 4) {
      int lo = (int)tn_emu_le16(p), hi = (int)tn_emu_le16(p + 2);
      if (lo < hi && lo >= 4500 && hi <= 12000) {
        s->vin_lo = lo;
        s->vin_hi = hi;
      }
    }
    break;
  case 23:
    put16(r, s->vin_lo);
    put16(r + 2, s->vin_hi);
    rn = 4;
    break;
  case 24:
    if (n == 1 && p[0] >= 50 && p[0] <= 100)
      s->temp_max = p[0];
    break;
  case 25:
    r[0] = (uint8_t)s->temp_max;
    rn = 1;
    break;
  case 26:
    r[0] = (uint8_t)s->temp;
    rn = 1;
    break;
  case 27:
    put16(r, x->vin_mv);
    rn = 2;
    break;
  case 28: {
    long pos = lround(m->pos) - s->offset;
    put16(r, (int)(int16_t)pos);
    rn = 2;
    break;
  }
  case 29:
    if (n == 4) {
      s->motor_mode = p[0] ? 1 : 0;
      s->motor_speed = (int16_t)tn_emu_le16(p + 2);
    }
    break;
  case 30:
    r[0] = (uint8_t)s->motor_mode;
    r[1] = 0;
    put16(r + 2, s->motor_speed);
    rn = 4;
    break;
  case 31:
    if (n == 1) {
      s->load = p[0] ? 1 : 0;
      tn_sim_servo_set_enabled(m, t, s->load);
    }
    break;
  case 32:
    r[0] = (uint8_t)s->load;
    rn = 1;
    break;
  case 33:
    if (n == 1)
      s->led_off = p[0] ? 1 : 0;
    break;
  case 34:
    r[0] = (uint8_t)s->led_off;
    rn = 1;
    break;
  case 35:
    if (n == 1 && p[0] <= 7)
      s->alarm_mask = p[0];
    break;
  case 36:
    r[0] = (uint8_t)s->alarm_mask;
    rn = 1;
    break;
  default:
    break;
  }
  if (rn >= 0)
    send(x, e, t, s->id, cmd, r, rn);
}

/* The expected LEN of each command (lx16a.md §3), 0 for unknown. */
static int cmd_len(uint8_t cmd) {
  switch (cmd) {
  case 1: case 7: case 20: case 22: case 29: return 7;
  case 13: case 17: case 24: case 31: case 33: case 35: return 4;
  case 2: case 8: case 11: case 12: case 14: case 18: case 19: case 21:
  case 23: case 25: case 26: case 27: case 28: case 30: case 32: case 34:
  case 36: return 3;
  default: return 0;
  }
}

static void rx_byte(tn_emu *e, uint8_t b, tn_ns t) {
  lx16a *x = tn_emu_priv(e);
  if (x->len < 2) {
    if (b == 0x55)
      x->buf[x->len++] = b;
    else
      x->len = 0;
    return;
  }
  if (x->len == 2 && b == 0x55)
    return; /* 55 55 55: still the header */
  x->buf[x->len++] = b;
  if (x->len == 4 && (x->buf[3] < 3 || x->buf[3] > 7)) {
    x->len = 0;
    return;
  }
  if (x->len < 4 || x->len < x->buf[3] + 3)
    return;
  int len = x->buf[3];
  x->len = 0;
  unsigned sum = 0;
  for (int i = 2; i < len + 2; i++)
    sum += x->buf[i];
  if ((uint8_t)~sum != x->buf[len + 2])
    return; /* bad checksum: dropped, as lx16a.md §6 says */
  int id = x->buf[2];
  uint8_t cmd = x->buf[4];
  if (cmd_len(cmd) != len)
    return;
  const uint8_t *p = x->buf + 5;
  int n = len - 3;
  if (id == 0xFE) {
    for (int i = 0; i < x->n; i++) {
      /* Broadcast reads are answered only by ID_READ. */
      if (cmd_len(cmd) == 3 && cmd != 14 && cmd != 11 && cmd != 12 &&
          cmd != 18)
        continue;
      command(e, x, &x->sv[i], cmd, p, n, t);
    }
    return;
  }
  servo *s = find_servo(x, id);
  if (s)
    command(e, x, s, cmd, p, n, t);
}

static void event(tn_emu *e, const tn_sim_fault *f, tn_ns t) {
  lx16a *x = tn_emu_priv(e);
  for (int i = 0; i < x->n; i++) {
    servo *s = &x->sv[i];
    int id = tn_emu_channel_id(e, s->ch);
    if (f->kind != TN_SIM_FAULT_BROWNOUT && f->id != TN_SIM_FAULT_ALL_IDS &&
        f->id != id)
      continue;
    int bit = 0;
    switch (f->kind) {
    case TN_SIM_FAULT_OVERHEAT:
      s->temp = s->temp_max + 1;
      bit = 1;
      break;
    case TN_SIM_FAULT_OVERLOAD:
    case TN_SIM_FAULT_STALL:
      bit = 4; /* locked rotor */
      break;
    case TN_SIM_FAULT_BROWNOUT:
      power_on(x, s, e, t, 1);
      break;
    case TN_SIM_FAULT_DROP:
    case TN_SIM_FAULT_CORRUPT:
    case TN_SIM_FAULT_LATENCY:
    case TN_SIM_FAULT_SILENT:
      break;
    }
    s->alarm |= bit;
    if (bit & s->alarm_mask) {
      /* An alarm in the mask unloads the motor (and flashes the LED). */
      s->load = 0;
      tn_sim_servo_set_enabled(tn_emu_servo(e, s->ch, t), t, 0);
    }
  }
}

static int init(tn_emu *e, const tn_hw_device_config *c) {
  lx16a *x = tn_emu_priv(e);
  long al, vin;
  int rc = tn_emu_opt_long(c, "auto_load", 1, 0, 1, &al);
  if (!rc)
    rc = tn_emu_opt_long(c, "vin_mv", 7400, 4500, 12000, &vin);
  if (rc)
    return rc;
  x->auto_load = (int)al;
  x->vin_mv = (int)vin;
  /* 0.16 s per 60 degrees at 0.24 degrees per unit. */
  x->hw_vel = 60.0 / 0.16 / 0.24;
  x->delay_ns = tn_emu_opt_delay(c, 100 * TN_NS_PER_US);
  /* initial: every servo's power-on position; absent: drawn from the seed
   * inside the angle limits 0..1000 (or pose_range), unloaded either way. */
  double initial;
  if ((rc = tn_emu_opt_double(c, "initial", (double)NAN, &initial)) != 0)
    return rc;
  int ids[MAX_SERVOS], n;
  if ((rc = tn_emu_opt_ids(c, "1", 0, 253, ids, MAX_SERVOS, &n)) != 0)
    return rc;
  tn_sim_servo_params p;
  /* The shaft can turn a little past the 0..1000 command span. */
  tn_sim_servo_params_init(&p, -125, 1125, initial);
  p.tau_s = 0.010;
  p.quantum = 1;
  if ((rc = tn_emu_opt_servo(c, &p)) != 0)
    return rc;
  for (int i = 0; i < n; i++) {
    servo *s = &x->sv[i];
    int ch = tn_emu_add_channel(e, ids[i], &p);
    if (ch < 0)
      return ch;
    s->ch = ch;
    s->id = ids[i];
    tn_emu_pose_range_set(e, ch, 0, 1000);
    power_on(x, s, e, tn_emu_t0(e), 0);
  }
  x->n = n;
  return 0;
}

const tn_emu_ops tn_emu_lx16a_ops = {
    .driver = "lx16a",
    .priv_size = sizeof(lx16a),
    .default_baud = 115200,
    .init = init,
    .rx_byte = rx_byte,
    .event = event,
    .tick = NULL,
};
