/* Pololu Maestro emulator, device side, from maestro.md (Compact, Pololu and
 * Mini-SSC protocols, optional CRC-7, the error register) and the Maestro
 * User's Guide section 4.e: any error sets its bit and sends every channel
 * to its home setting ("off" unless home_qus says "go to" or "ignore"), the
 * serial timeout (a stored setting, option serial_timeout_ms) is error bit
 * 5, and at power-on or after a brown-out every channel starts at home, so
 * by default with no pulses. Two layers per channel: the board's own
 * speed/acceleration ramp (what Get Position reports, in
 * quarter-microseconds, updated in the board's 10 ms units) and the hobby
 * servo on the pin, which sees the ramp's pulse width once per servo period
 * and follows it with its own speed and lag (the recorded physical
 * position); without pulses it is limp and stays wherever it was.
 *
 * Not emulated: scripts (Stop Script is accepted, status always "stopped"),
 * the native USB interface, digital/analog input channels. A hobby servo
 * tells the board nothing, so overload and overheating cannot be shown
 * (refused); a stall blocks the shaft and the board never knows. */
#include "sim/emu_impl.h"

#include "core/err.h"
#include "core/log.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define MAX_CH 24
#define TN_LOG_TAG "sim.maestro"

enum {
  ERR_CRC = 1 << 3,
  ERR_PROTOCOL = 1 << 4,
  ERR_TIMEOUT = 1 << 5,
};

/* Home settings per channel: off (no pulses), ignore (unchanged), or a
 * pulse width to go to. */
#define HOME_OFF 0
#define HOME_IGNORE (-1)

typedef struct maestro {
  int n_ch;
  int device_number;
  int crc;
  int mini_ssc_offset;
  int detect_baud;
  int baud_locked;
  long min_qus, max_qus;
  tn_ns period_ns;
  tn_ns next_frame; /* next servo-period boundary */
  tn_ns delay_ns;
  unsigned errors;
  int home[MAX_CH];         /* HOME_OFF, HOME_IGNORE or a target, qus */
  tn_ns serial_timeout_ns;  /* 0 = off */
  tn_ns last_cmd;           /* end of the last valid command */
  int timed_out;            /* the timeout fired since last_cmd */
  /* Per channel: target (0 = off), speed/accel in Maestro units, the ramp. */
  unsigned target[MAX_CH];
  unsigned speed[MAX_CH], accel[MAX_CH];
  tn_sim_servo ramp[MAX_CH];
  /* Packet being received. */
  uint8_t pkt[64];
  int len;  /* bytes collected, including the command and any 0xAA header */
  int need; /* total length wanted without CRC; 0 = until known */
  int pololu, mini_ssc;
} maestro;

/* CRC-7 as maestro.md §3: generator 0x91 LSB-first, init 0. */
static uint8_t crc7(const uint8_t *d, int n) {
  unsigned crc = 0;
  for (int i = 0; i < n; i++) {
    crc ^= d[i];
    for (int k = 0; k < 8; k++) {
      if (crc & 1)
        crc ^= 0x91;
      crc >>= 1;
    }
  }
  return (uint8_t)(crc & 0x7F);
}

/* Data bytes after the command byte, -1 unknown command, -2 depends on the
 * first data byte (Set Multiple Targets). */
static int data_len(uint8_t cmd7) {
  switch (cmd7) {
  case 0x04: case 0x07: case 0x09: return 3;
  case 0x1F: return -2;
  case 0x0A: return 4;
  case 0x10: return 1;
  case 0x13: case 0x21: case 0x22: case 0x24: case 0x2E: return 0;
  case 0x27: return 1;
  case 0x28: return 3;
  default: return -1;
  }
}

static void ramp_limits(maestro *m, int ch, tn_ns t) {
  /* Speed: 0.25 us per 10 ms -> qus/s = 100 * speed. Acceleration: speed
   * units per 80 ms -> qus/s^2 = 100 * accel / 0.08. */
  tn_sim_servo_set_limits(&m->ramp[ch], t, 100.0 * m->speed[ch],
                          1250.0 * m->accel[ch]);
}

static void set_target(tn_emu *e, maestro *m, int ch, unsigned v, tn_ns t) {
  if (ch < 0 || ch >= m->n_ch)
    return;
  if (v != 0) {
    if (v < (unsigned)m->min_qus)
      v = (unsigned)m->min_qus;
    if (v > (unsigned)m->max_qus)
      v = (unsigned)m->max_qus;
  }
  tn_sim_servo *r = &m->ramp[ch];
  tn_sim_servo_step(r, t);
  if (v == 0 || m->target[ch] == 0) {
    /* From or to "off" there is nothing to ramp from: the pulse jumps. */
    tn_sim_servo_params p = r->p;
    p.initial = v;
    tn_sim_servo_init(r, &p, t);
  } else {
    tn_sim_servo_set_target(r, t, v);
  }
  m->target[ch] = v;
  (void)e;
}

/* Every channel to its home setting, as after any error or Go Home. */
static void go_home(tn_emu *e, maestro *m, tn_ns t) {
  for (int ch = 0; ch < m->n_ch; ch++)
    if (m->home[ch] != HOME_IGNORE)
      set_target(e, m, ch, (unsigned)m->home[ch], t);
}

static void raise_error(tn_emu *e, maestro *m, unsigned bits, tn_ns t) {
  m->errors |= bits;
  go_home(e, m, t);
}

/* Power-on and brown-out: the error register is clear (a brown-out reset
 * only blinks the LEDs), speeds and accelerations set over serial are lost,
 * and each channel starts at its home setting: by default no pulses, the
 * servo limp wherever its shaft was. */
static void power_on(tn_emu *e, maestro *m, tn_ns t) {
  m->errors = 0;
  m->len = m->need = 0;
  m->baud_locked = !m->detect_baud;
  m->last_cmd = t;
  m->timed_out = 0;
  for (int ch = 0; ch < m->n_ch; ch++) {
    tn_sim_servo_params p;
    tn_sim_servo_params_init(&p, 0, 16383, 0);
    tn_sim_servo_init(&m->ramp[ch], &p, t);
    m->target[ch] = 0;
    m->speed[ch] = m->accel[ch] = 0;
    tn_sim_servo_set_enabled(tn_emu_servo(e, ch, t), t, 0);
    if (m->home[ch] > 0)
      set_target(e, m, ch, (unsigned)m->home[ch], t);
  }
}

/* A per-channel list option "v,v,..." of pulse widths in 0..16383 (or, with
 * allow_ignore, the word "ignore"); missing entries are 0. */
static int opt_list(const tn_hw_device_config *c, const char *key, int n,
                    int allow_ignore, int *out) {
  const char *s = tn_hw_config_option(c, key);
  for (int ch = 0; ch < n; ch++)
    out[ch] = 0;
  if (!s)
    return 0;
  for (int ch = 0; *s; ch++) {
    if (ch >= n)
      return TN_EINVAL;
    if (allow_ignore && strncmp(s, "ignore", 6) == 0) {
      out[ch] = HOME_IGNORE;
      s += 6;
    } else if (*s != ',') {
      char *end;
      long v = strtol(s, &end, 10);
      if (end == s || v < 0 || v > 16383)
        return TN_EINVAL;
      out[ch] = (int)v;
      s = end;
    }
    if (*s == ',')
      s++;
    else if (*s)
      return TN_EINVAL;
  }
  return 0;
}

static int init(tn_emu *e, const tn_hw_device_config *c) {
  maestro *m = tn_emu_priv(e);
  long n, dev, crc, off, det, per_ms, sto_ms;
  int rc = tn_emu_opt_long(c, "channels", 12, 1, MAX_CH, &n);
  /* The hw driver calls it "device"; rig files may say either. */
  if (!rc)
    rc = tn_emu_opt_long(c, tn_hw_config_option(c, "device") ? "device"
                                                             : "device_number",
                         12, 0, 127, &dev);
  if (!rc)
    rc = tn_emu_opt_long(c, "crc", 0, 0, 1, &crc);
  if (!rc)
    rc = tn_emu_opt_long(c, "mini_ssc_offset", 0, 0, 254, &off);
  if (!rc)
    rc = tn_emu_opt_long(c, "detect_baud", 0, 0, 1, &det);
  if (!rc)
    rc = tn_emu_opt_long(c, "period_ms", 20, 3, 100, &per_ms);
  /* Factory defaults: min 992 us, max 2000 us. */
  if (!rc)
    rc = tn_emu_opt_long(c, "min_qus", 3968, 0, 16383, &m->min_qus);
  if (!rc)
    rc = tn_emu_opt_long(c, "max_qus", 8000, 0, 16383, &m->max_qus);
  /* The serial timeout setting: 0 (factory) = off; 10 ms units up to
   * 655.35 s on the board. */
  if (!rc)
    rc = tn_emu_opt_long(c, "serial_timeout_ms", 0, 0, 655350, &sto_ms);
  if (rc)
    return rc;
  if (m->min_qus > m->max_qus)
    return TN_EINVAL;
  m->n_ch = (int)n;
  m->device_number = (int)dev;
  m->crc = (int)crc;
  m->mini_ssc_offset = (int)off;
  m->detect_baud = (int)det;
  m->period_ns = per_ms * TN_NS_PER_MS;
  m->next_frame = tn_emu_t0(e);
  m->delay_ns = tn_emu_opt_delay(c, 0);
  m->serial_timeout_ns = sto_ms * TN_NS_PER_MS;
  /* home_qus: each channel's "on startup or error" setting, by channel:
   * 0 (factory) off, "ignore", or a pulse to go to. */
  if (opt_list(c, "home_qus", m->n_ch, 1, m->home) != 0) {
    TN_LOGE("%s: option home_qus: expected 0 (off), ignore or a pulse in "
            "0..16383 per channel, at most %d",
            c->name ? c->name : c->driver, m->n_ch);
    return TN_EINVAL;
  }
  for (int ch = 0; ch < m->n_ch; ch++)
    if (m->home[ch] > 0)
      m->home[ch] = m->home[ch] < m->min_qus   ? (int)m->min_qus
                    : m->home[ch] > m->max_qus ? (int)m->max_qus
                                               : m->home[ch];
  /* A standard hobby servo on every pin: end stops 500..2500 us, about
   * 0.25 s per 1000 us, 10 ms lag. */
  tn_sim_servo_params p;
  tn_sim_servo_params_init(&p, 2000, 10000, 6000);
  p.max_vel = 16000;
  p.tau_s = 0.010;
  p.quantum = 1;
  if ((rc = tn_emu_opt_servo(c, &p)) != 0)
    return rc;
  /* initial_qus: where each shaft is at power-on, "6000,5900,..." by
   * channel (0 or missing: a pose drawn from the seed inside the board's
   * min..max, or pose_range). A real hobby servo starts wherever it was
   * left, and the board cannot tell where that is. */
  int init_q[MAX_CH];
  if (opt_list(c, "initial_qus", m->n_ch, 0, init_q) != 0) {
    TN_LOGE("%s: option initial_qus: expected a pulse in 0..16383 per "
            "channel, at most %d",
            c->name ? c->name : c->driver, m->n_ch);
    return TN_EINVAL;
  }
  for (int ch = 0; ch < m->n_ch; ch++) {
    tn_sim_servo_params pc = p;
    pc.initial = init_q[ch] > 0 ? (double)init_q[ch] : (double)NAN;
    int k = tn_emu_add_channel(e, ch, &pc);
    if (k < 0)
      return k;
    tn_emu_pose_range_set(e, k, (double)m->min_qus, (double)m->max_qus);
  }
  power_on(e, m, tn_emu_t0(e));
  return 0;
}

static void reply(tn_emu *e, maestro *m, tn_ns t, const uint8_t *d, size_t n) {
  tn_emu_reply(e, t, m->delay_ns, d, n);
}

/* Execute a complete packet: cmd7 and its data bytes. */
static void execute(tn_emu *e, maestro *m, uint8_t cmd7, const uint8_t *d,
                    tn_ns t) {
  switch (cmd7) {
  case 0x04:
    set_target(e, m, d[0], (unsigned)(d[1] | d[2] << 7), t);
    break;
  case 0x1F:
    for (int i = 0; i < d[0]; i++)
      set_target(e, m, d[1] + i,
                 (unsigned)(d[2 + 2 * i] | d[3 + 2 * i] << 7), t);
    break;
  case 0x07:
  case 0x09:
    if (d[0] < m->n_ch) {
      unsigned v = (unsigned)(d[1] | d[2] << 7);
      if (cmd7 == 0x07)
        m->speed[d[0]] = v;
      else
        m->accel[d[0]] = v > 255 ? 255 : v;
      ramp_limits(m, d[0], t);
    }
    break;
  case 0x10:
    if (d[0] < m->n_ch) {
      tn_sim_servo *r = &m->ramp[d[0]];
      tn_sim_servo_step(r, t);
      unsigned v = m->target[d[0]] ? (unsigned)lround(r->pos) : 0;
      uint8_t out[2] = {(uint8_t)(v & 0xFF), (uint8_t)(v >> 8)};
      reply(e, m, t, out, 2);
    }
    break;
  case 0x13: {
    uint8_t moving = 0;
    for (int ch = 0; ch < m->n_ch; ch++) {
      tn_sim_servo_step(&m->ramp[ch], t);
      if (m->target[ch] && tn_sim_servo_moving(&m->ramp[ch]))
        moving = 1;
    }
    reply(e, m, t, &moving, 1);
    break;
  }
  case 0x21: {
    uint8_t out[2] = {(uint8_t)(m->errors & 0xFF),
                      (uint8_t)(m->errors >> 8 & 0xFF)};
    m->errors = 0;
    reply(e, m, t, out, 2);
    break;
  }
  case 0x22:
    go_home(e, m, t);
    break;
  case 0x2E: {
    uint8_t stopped = 1;
    reply(e, m, t, &stopped, 1);
    break;
  }
  default: /* Set PWM, script commands: accepted, no effect. */
    break;
  }
}

static void protocol_error(tn_emu *e, maestro *m, tn_ns t) {
  m->len = m->need = 0;
  raise_error(e, m, ERR_PROTOCOL, t);
}

/* A valid command restarts the serial timeout. */
static void command_seen(maestro *m, tn_ns t) {
  m->last_cmd = t;
  m->timed_out = 0;
}

static void complete(tn_emu *e, maestro *m, tn_ns t) {
  if (m->mini_ssc) {
    int ch = m->pkt[1] - m->mini_ssc_offset;
    /* 127 is neutral (1500 us); the 0..254 span covers the 8-bit range of
     * 476.25 us each side: 1905 qus / 127 = 15 qus per step. */
    if (ch >= 0 && ch < m->n_ch)
      set_target(e, m, ch, (unsigned)(6000 + (m->pkt[2] - 127) * 15), t);
    m->len = m->need = 0;
    command_seen(m, t);
    return;
  }
  int hdr = m->pololu ? 3 : 1;
  if (m->crc) {
    if (crc7(m->pkt, m->need) != m->pkt[m->need]) {
      m->len = m->need = 0;
      raise_error(e, m, ERR_CRC, t);
      return;
    }
  }
  uint8_t cmd7 = m->pololu ? m->pkt[2] : (uint8_t)(m->pkt[0] & 0x7F);
  command_seen(m, t);
  if (!m->pololu || m->pkt[1] == m->device_number)
    execute(e, m, cmd7, m->pkt + hdr, t);
  m->len = m->need = 0;
}

/* Set need once the command is known; -1 for an unknown command. */
static int plan(maestro *m) {
  int hdr = m->pololu ? 3 : 1;
  uint8_t cmd7 = m->pololu ? m->pkt[2] : (uint8_t)(m->pkt[0] & 0x7F);
  int dl = data_len(cmd7);
  if (dl == -1)
    return -1;
  if (dl == -2) {
    if (m->len < hdr + 1)
      return 0; /* need the count first */
    dl = 2 + 2 * m->pkt[hdr];
  }
  m->need = hdr + dl;
  if (m->need > (int)sizeof m->pkt - 1)
    return -1;
  return 0;
}

static void rx_byte(tn_emu *e, uint8_t b, tn_ns t) {
  maestro *m = tn_emu_priv(e);
  if (!m->baud_locked) {
    /* "Detect baud": nothing counts until the first 0xAA. */
    if (b != 0xAA)
      return;
    m->baud_locked = 1;
  }
  if (m->mini_ssc && m->len > 0 && b != 0xFF) {
    m->pkt[m->len++] = b;
    if (m->len == 3)
      complete(e, m, t);
    return;
  }
  if (b & 0x80) {
    if (m->len > 0) /* a packet interrupted by a command */
      raise_error(e, m, ERR_PROTOCOL, t);
    m->len = m->need = 0;
    m->pololu = b == 0xAA;
    m->mini_ssc = b == 0xFF;
    m->pkt[m->len++] = b;
    if (!m->pololu && !m->mini_ssc && plan(m) < 0) {
      protocol_error(e, m, t);
      return;
    }
  } else {
    if (m->len == 0) { /* a data byte without a command */
      raise_error(e, m, ERR_PROTOCOL, t);
      return;
    }
    m->pkt[m->len++] = b;
    if (m->pololu && m->len == 3 && plan(m) < 0) {
      protocol_error(e, m, t);
      return;
    }
    if (m->need == 0 && m->len > (m->pololu ? 3 : 1) && plan(m) < 0) {
      protocol_error(e, m, t);
      return;
    }
  }
  if (m->need > 0 && m->len == m->need + (m->crc ? 1 : 0))
    complete(e, m, t);
}

static void event(tn_emu *e, const tn_sim_fault *f, tn_ns t) {
  maestro *m = tn_emu_priv(e);
  /* A PWM board has no overload or overheating sensors (those kinds are
   * refused), and a stalled servo is invisible to it: only a brown-out
   * shows. */
  if (f->kind == TN_SIM_FAULT_BROWNOUT) {
    tn_emu_reset_servos(e, t);
    power_on(e, m, t);
  }
}

/* At every servo-period boundary the pin's pulse width becomes the servo's
 * new target; pulses off make the servo limp. */
static void frames(tn_emu *e, maestro *m, tn_ns t) {
  while (m->next_frame <= t) {
    tn_ns tb = m->next_frame;
    for (int ch = 0; ch < m->n_ch; ch++) {
      tn_sim_servo *s = tn_emu_servo(e, ch, tb);
      if (m->target[ch] == 0) {
        tn_sim_servo_set_enabled(s, tb, 0);
        continue;
      }
      tn_sim_servo_step(&m->ramp[ch], tb);
      tn_sim_servo_set_enabled(s, tb, 1);
      tn_sim_servo_set_target(s, tb, m->ramp[ch].pos);
    }
    m->next_frame += m->period_ns;
  }
}

static void tick(tn_emu *e, tn_ns t) {
  maestro *m = tn_emu_priv(e);
  if (m->serial_timeout_ns > 0 && !m->timed_out &&
      m->last_cmd + m->serial_timeout_ns <= t) {
    tn_ns tx = m->last_cmd + m->serial_timeout_ns;
    frames(e, m, tx);
    m->timed_out = 1;
    raise_error(e, m, ERR_TIMEOUT, tx);
  }
  frames(e, m, t);
}

const tn_emu_ops tn_emu_maestro_ops = {
    .driver = "maestro",
    .priv_size = sizeof(maestro),
    .default_baud = 115200,
    .init = init,
    .rx_byte = rx_byte,
    .event = event,
    .tick = tick,
    .no_faults = 1u << TN_SIM_FAULT_OVERLOAD | 1u << TN_SIM_FAULT_OVERHEAT,
    .no_faults_why = "a PWM board has no sensor for its servos' load or "
                     "temperature (a hobby servo reports nothing back); "
                     "stall blocks a shaft, brownout resets the board",
};
