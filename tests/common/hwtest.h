/* Test helpers for the hw module: a real pseudo-terminal pair whose slave
 * the code under test opens as "serial:<slave_path>", and a responder thread
 * on the master side playing a device (a few lines of protocol per test,
 * not an emulator: those live in sim/). Include hwtest.c from the test file
 * until the build compiles it into tn_testutil. Not thread-safe beyond the
 * one responder thread per pty. */
#ifndef TN_HWTEST_H
#define TN_HWTEST_H

#include <pthread.h>
#include <stddef.h>
#include <stdint.h>

/* Called with every byte received so far that no earlier call consumed.
 * Returns how many of them it consumed (0: wait for more); may put a reply
 * of up to cap bytes into tx and its length into *tx_len (preset to 0). */
typedef size_t (*tn_hwtest_fn)(void *user, const uint8_t *rx, size_t n,
                               uint8_t *tx, size_t cap, size_t *tx_len);

typedef struct tn_hwtest_pty {
  int master;           /* the device side */
  int slave;            /* kept open so the pty lives between opens */
  char slave_path[128]; /* "/dev/pts/N" */
  char uri[192];        /* "serial:/dev/pts/N?baud=B" */
  /* responder */
  pthread_t thread;
  int running;
  int stop_pipe[2];
  tn_hwtest_fn fn;
  void *user;
  uint8_t pending[4096];
  size_t n_pending;
  /* every byte the device side received, for assertions */
  pthread_mutex_t mu;
  pthread_cond_t cv;
  uint8_t log[16384];
  size_t log_n;
  /* replies held back (tn_hwtest_reply_delay_set, tn_hwtest_send_later):
   * written by the responder thread when due, CLOCK_MONOTONIC ns */
  int64_t reply_delay_ns;
  struct tn_hwtest_later {
    int64_t due;
    size_t n;
    uint8_t b[64];
  } later[128];
  size_t n_later;
} tn_hwtest_pty;

/* Open a pty pair in raw mode; uri gets "serial:<slave>?baud=<baud>".
 * NULL on failure (errno set). */
tn_hwtest_pty *tn_hwtest_pty_open(unsigned baud);
/* Start/stop the responder thread (stop is idempotent). 0 or -1. */
int tn_hwtest_responder_start(tn_hwtest_pty *p, tn_hwtest_fn fn, void *user);
void tn_hwtest_responder_stop(tn_hwtest_pty *p);
/* Hold every reply the responder makes for delay_ns after the request that
 * caused it arrived (0: answer at once): a device that answers late. The
 * device side's own timing, not a test waiting. */
void tn_hwtest_reply_delay_set(tn_hwtest_pty *p, int64_t delay_ns);
/* From inside a responder function: write bytes (up to 64) delay_ns from
 * now, after those already queued for an earlier time. A fake bus of
 * servos each answering late schedules each reply here. 0 or -1 (queue
 * full, too long). */
int tn_hwtest_send_later(tn_hwtest_pty *p, const void *buf, size_t n,
                         int64_t delay_ns);

/* Copy of the bytes the device side has received and acted on (the
 * responder has run on them; up to cap); returns the total count (may
 * exceed cap). */
size_t tn_hwtest_received(tn_hwtest_pty *p, uint8_t *buf, size_t cap);
void tn_hwtest_received_clear(tn_hwtest_pty *p);
/* Wait until the device side has received at least n bytes, or timeout_ms
 * passed; returns the count received. */
size_t tn_hwtest_wait_received(tn_hwtest_pty *p, size_t n, int timeout_ms);
/* Without a responder: read exactly n bytes on the device side within
 * timeout_ms; returns the count read (< n on timeout). */
size_t tn_hwtest_master_read(tn_hwtest_pty *p, uint8_t *buf, size_t n,
                             int timeout_ms);
/* Write bytes from the device side; 0 or -1. */
int tn_hwtest_master_write(tn_hwtest_pty *p, const void *buf, size_t n);
/* Unplug: stop the responder and close the master and the kept slave, so
 * the host side sees EIO/POLLHUP. */
void tn_hwtest_pty_hangup(tn_hwtest_pty *p);
/* Stop, close everything, free. Accepts NULL. */
void tn_hwtest_pty_close(tn_hwtest_pty *p);

/* Parse "84 02 70 2E" (hex pairs, spaces optional) into out; returns the byte
 * count, or -1 on a bad digit or when cap is too small. */
int tn_hwtest_hex(const char *text, uint8_t *out, size_t cap);

#endif
