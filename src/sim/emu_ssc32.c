/* Lynxmotion SSC-32 / SSC-32U emulator, device side, from ssc32.md: ASCII
 * command groups ended by CR, servo moves with per-servo speed (S) and group
 * time (T) as a synchronised group move, pulses off (P0), offsets (PO),
 * STOP, Q, QP, VER and the input queries. Like the Maestro it has two layers
 * per channel: the board's pulse generator (what QP reports) and the hobby
 * servo on the pin, which sees the pulse once per 20 ms frame.
 *
 * At power-on and after a brown-out no pin pulses (ssc32.md: a servo gets
 * no pulse until its first command), offsets are lost, and every servo is
 * limp wherever its shaft was: initial_us places the shafts, else each is
 * at a pose drawn from the seed.
 *
 * Not emulated: discrete/byte outputs drive no model (accepted, the channel
 * stops pulsing), inputs read as released (A..F '1') and 0 V (VA..VH 0),
 * registers (R), baud changes, and mixing command types in one line is
 * accepted rather than refused. The board has no watchdog, and a hobby
 * servo tells it nothing, so overload and overheating cannot be shown
 * (refused). */
#include "sim/emu_impl.h"

#include "core/err.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define N_CH 32
#define LINE_MAX 512

typedef struct ssc32 {
  tn_sim_servo gen[N_CH]; /* the board's pulse generator, in us */
  int pw[N_CH];           /* current commanded pulse (0 = off) */
  int offset[N_CH];
  tn_ns group_end;        /* Q says '+' until then */
  tn_ns next_frame, period_ns, delay_ns;
  char line[LINE_MAX];
  int len;
  int overflow;
  char version[65];
} ssc32;

static void power_on(tn_emu *e, ssc32 *b, tn_ns t) {
  for (int ch = 0; ch < N_CH; ch++) {
    tn_sim_servo_params p;
    tn_sim_servo_params_init(&p, 0, 3000, 0);
    tn_sim_servo_init(&b->gen[ch], &p, t);
    b->pw[ch] = 0;
    b->offset[ch] = 0;
    tn_sim_servo_set_enabled(tn_emu_servo(e, ch, t), t, 0);
  }
  b->group_end = t;
  b->len = 0;
  b->overflow = 0;
}

static int init(tn_emu *e, const tn_hw_device_config *c) {
  ssc32 *b = tn_emu_priv(e);
  int rc;
  const char *ver = tn_hw_config_option(c, "version");
  if (!ver)
    ver = "SSC32-V2.50USB";
  if (strlen(ver) >= sizeof b->version)
    return TN_EINVAL;
  strcpy(b->version, ver);
  b->period_ns = 20 * TN_NS_PER_MS;
  b->next_frame = tn_emu_t0(e);
  /* Query replies come 50 us - 5 ms after the CR, typically within 100 us. */
  b->delay_ns = tn_emu_opt_delay(c, 100 * TN_NS_PER_US);
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 500, 2500, 1500);
  p.max_vel = 4000;
  p.tau_s = 0.010;
  p.quantum = 1;
  if ((rc = tn_emu_opt_servo(c, &p)) != 0)
    return rc;
  /* initial_us: each shaft's power-on position by channel, "1500,1400,..."
   * (0 or missing: drawn from the seed). */
  const char *init_s = tn_hw_config_option(c, "initial_us");
  /* All 32 pins exist on the board, each with a servo model. */
  for (int ch = 0; ch < N_CH; ch++) {
    tn_sim_servo_params pc = p;
    pc.initial = (double)NAN;
    if (init_s && *init_s) {
      long v = 0;
      const char *next = init_s;
      if (*init_s != ',') {
        char *end;
        v = strtol(init_s, &end, 10);
        if (end == init_s || v < 0 || v > 3000 || (*end && *end != ','))
          return TN_EINVAL;
        next = end;
      }
      if (v > 0)
        pc.initial = (double)v;
      init_s = *next ? next + 1 : next;
    }
    int k = tn_emu_add_channel(e, ch, &pc);
    if (k < 0)
      return k;
  }
  if (init_s && *init_s)
    return TN_EINVAL; /* more entries than pins */
  power_on(e, b, tn_emu_t0(e));
  return 0;
}

static int gen_pulse(ssc32 *b, int ch, tn_ns t) {
  if (b->pw[ch] == 0)
    return 0;
  tn_sim_servo_step(&b->gen[ch], t);
  return (int)lround(b->gen[ch].pos);
}

/* Parse a decimal number (optional '-') at *s; returns 0 or -1. */
static int number(const char **s, long *out) {
  char *end;
  long v = strtol(*s, &end, 10);
  if (end == *s)
    return -1;
  *s = end;
  *out = v;
  return 0;
}

typedef struct move {
  int ch;
  long pw;
  long speed; /* us/s, 0 = none given */
} move;

static void execute_moves(ssc32 *b, const move *mv, int n, long time_ms,
                          tn_ns t) {
  /* A group with S or T is synchronised: it lasts the longest of T and
   * each servo's |delta| / S, and every servo spreads its move over it. */
  double dur = time_ms > 0 ? (double)time_ms * 1e-3 : 0;
  int timed = time_ms > 0;
  for (int i = 0; i < n; i++) {
    int cur = gen_pulse(b, mv[i].ch, t);
    if (mv[i].speed > 0 && cur > 0) {
      timed = 1;
      double need = fabs((double)(mv[i].pw - cur)) / (double)mv[i].speed;
      if (need > dur)
        dur = need;
    }
  }
  for (int i = 0; i < n; i++) {
    int ch = mv[i].ch;
    long pw = mv[i].pw;
    tn_sim_servo *g = &b->gen[ch];
    int cur = gen_pulse(b, ch, t);
    if (pw == 0) {
      b->pw[ch] = 0;
      continue;
    }
    if (pw < 500)
      pw = 500;
    if (pw > 2500)
      pw = 2500;
    if (cur == 0) {
      /* The first pulse after power-up or P0 has nothing to ramp from. */
      tn_sim_servo_params p = g->p;
      p.initial = (double)pw;
      tn_sim_servo_init(g, &p, t);
    } else {
      double v = 0;
      if (timed && dur > 0)
        v = fabs((double)(pw - cur)) / dur;
      tn_sim_servo_set_limits(g, t, v > 0 ? v : 0, 0);
      if (timed && v == 0) /* no distance to go */
        tn_sim_servo_set_limits(g, t, 0, 0);
      tn_sim_servo_set_target(g, t, (double)pw);
    }
    b->pw[ch] = (int)pw;
  }
  tn_ns end = t + (tn_ns)llround(dur * 1e9);
  if (timed && end > b->group_end)
    b->group_end = end;
}

static void execute(tn_emu *e, ssc32 *b, const char *s, tn_ns t) {
  move mv[N_CH];
  int n = 0;
  long time_ms = 0;
  uint8_t out[N_CH + 80];
  size_t no = 0;
  while (*s) {
    long v;
    if (*s == '#') {
      s++;
      long ch;
      if (number(&s, &ch) != 0)
        return;
      if (*s == ':') { /* byte output: accepted, no servo model */
        s++;
        if (number(&s, &v) != 0)
          return;
        continue;
      }
      if (ch < 0 || ch >= N_CH)
        return;
      if (*s == 'H' || *s == 'L') {
        s++;
        b->pw[ch] = 0;
        continue;
      }
      if (s[0] == 'P' && s[1] == 'O') {
        s += 2;
        if (number(&s, &v) != 0)
          return;
        b->offset[ch] = (int)(v < -100 ? -100 : v > 100 ? 100 : v);
        continue;
      }
      if (*s != 'P')
        return;
      s++;
      if (number(&s, &v) != 0 || n == N_CH)
        return;
      mv[n] = (move){.ch = (int)ch, .pw = v, .speed = 0};
      if (*s == 'S') {
        s++;
        if (number(&s, &mv[n].speed) != 0)
          return;
      }
      n++;
    } else if (*s == 'T') {
      s++;
      if (number(&s, &time_ms) != 0)
        return;
      if (time_ms > 65535)
        time_ms = 65535;
    } else if (strncmp(s, "STOP", 4) == 0) {
      s += 4;
      long ch;
      if (number(&s, &ch) != 0 || ch < 0 || ch >= N_CH)
        return;
      int cur = gen_pulse(b, (int)ch, t);
      if (cur > 0) {
        tn_sim_servo_params p = b->gen[ch].p;
        p.initial = cur;
        tn_sim_servo_init(&b->gen[ch], &p, t);
      }
    } else if (strncmp(s, "QP", 2) == 0) {
      s += 2;
      long ch;
      if (number(&s, &ch) != 0 || ch < 0 || ch >= N_CH)
        return;
      long pw = gen_pulse(b, (int)ch, t);
      if (no < sizeof out)
        out[no++] = (uint8_t)((pw + 5) / 10 > 255 ? 255 : (pw + 5) / 10);
    } else if (strncmp(s, "VER", 3) == 0) {
      s += 3;
      size_t l = strlen(b->version);
      if (no + l + 1 <= sizeof out) {
        memcpy(out + no, b->version, l);
        no += l;
        out[no++] = '\r';
      }
    } else if (s[0] == 'V' && s[1] >= 'A' && s[1] <= 'H') {
      s += 2;
      if (no < sizeof out)
        out[no++] = 0;
    } else if (*s == 'Q') {
      s++;
      int moving = t < b->group_end;
      for (int ch = 0; ch < N_CH; ch++)
        if (b->pw[ch] && tn_sim_servo_moving(&b->gen[ch]))
          moving = 1;
      if (no < sizeof out)
        out[no++] = moving ? '+' : '.';
    } else if (*s >= 'A' && *s <= 'F') {
      s++;
      if (*s == 'L')
        s++;
      if (no < sizeof out)
        out[no++] = '1';
    } else {
      return; /* unknown: the rest of the line is ignored */
    }
  }
  if (n > 0)
    execute_moves(b, mv, n, time_ms, t);
  if (no > 0)
    tn_emu_reply(e, t, b->delay_ns, out, no);
}

static void rx_byte(tn_emu *e, uint8_t c, tn_ns t) {
  ssc32 *b = tn_emu_priv(e);
  if (c == '\r') {
    b->line[b->len] = '\0';
    if (!b->overflow)
      execute(e, b, b->line, t);
    b->len = 0;
    b->overflow = 0;
    return;
  }
  if (c == 0x1B) { /* ESC cancels the line */
    b->len = 0;
    b->overflow = 0;
    return;
  }
  if (c == ' ' || c == '\t' || c == '\n')
    return;
  if (b->len >= LINE_MAX - 1) {
    b->overflow = 1;
    return;
  }
  b->line[b->len++] = (char)toupper(c);
}

static void event(tn_emu *e, const tn_sim_fault *f, tn_ns t) {
  ssc32 *b = tn_emu_priv(e);
  if (f->kind == TN_SIM_FAULT_BROWNOUT) {
    tn_emu_reset_servos(e, t);
    power_on(e, b, t);
  }
}

static void tick(tn_emu *e, tn_ns t) {
  ssc32 *b = tn_emu_priv(e);
  while (b->next_frame <= t) {
    tn_ns tb = b->next_frame;
    for (int ch = 0; ch < N_CH; ch++) {
      tn_sim_servo *s = tn_emu_servo(e, ch, tb);
      int pw = gen_pulse(b, ch, tb);
      if (pw == 0) {
        tn_sim_servo_set_enabled(s, tb, 0);
        continue;
      }
      tn_sim_servo_set_enabled(s, tb, 1);
      tn_sim_servo_set_target(s, tb, pw + b->offset[ch]);
    }
    b->next_frame += b->period_ns;
  }
}

const tn_emu_ops tn_emu_ssc32_ops = {
    .driver = "ssc32",
    .priv_size = sizeof(ssc32),
    .default_baud = 9600,
    .init = init,
    .rx_byte = rx_byte,
    .event = event,
    .tick = tick,
    .no_faults = 1u << TN_SIM_FAULT_OVERLOAD | 1u << TN_SIM_FAULT_OVERHEAT,
    .no_faults_why = "a PWM board has no sensor for its servos' load or "
                     "temperature (a hobby servo reports nothing back); "
                     "stall blocks a shaft, brownout resets the board",
};
