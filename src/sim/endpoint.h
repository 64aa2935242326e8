/* Serve an emulator over a real OS endpoint, from a thread of its own:
 *  - a pseudo-terminal (posix_openpt): clients open the slave path, e.g.
 *    serial:/dev/pts/7, exactly as they would a USB-serial adapter;
 *  - an in-process pair for unit tests: a socketpair(AF_UNIX, SOCK_STREAM),
 *    whose other end the test reads and writes directly.
 * The thread timestamps received bytes with the clock, feeds them to the
 * emulator, and writes each reply byte when the wire-time model says it has
 * arrived, so a client sees the bus's real capacity and latency.
 *
 * What it deliberately does not do: TCP listeners, or follow the baud a
 * client sets on the pty (the emulator's configured baud is the truth).
 *
 * Thread-safety: open and close from one thread; the emulator is shared
 * with the serving thread through its own lock. */
#ifndef TN_SIM_ENDPOINT_H
#define TN_SIM_ENDPOINT_H

#include "core/clock.h"
#include "sim/emu.h"

typedef struct tn_sim_endpoint tn_sim_endpoint;

/* Open a pty served for e (borrowed; must outlive the endpoint). clock may
 * be NULL (the system clock); it must be a real-time clock, since the thread
 * waits on it. The slave is put in raw mode and kept open by the server, so
 * clients may come and go. Returns 0, TN_EIO (the OS refused; errno kept in
 * *os_errno when not NULL) or TN_ENOMEM. */
int tn_sim_endpoint_open_pty(tn_sim_endpoint **out, tn_emu *e,
                             const tn_clock *clock, int *os_errno);

/* Open a socketpair served for e; *client_fd gets the test's end (the
 * caller closes it, before or after tn_sim_endpoint_close). */
int tn_sim_endpoint_open_pair(tn_sim_endpoint **out, tn_emu *e,
                              const tn_clock *clock, int *client_fd);

/* The slave path ("/dev/pts/7") for a pty endpoint, NULL for a pair. */
const char *tn_sim_endpoint_path(const tn_sim_endpoint *ep);

/* Stop the thread and close; accepts NULL. */
void tn_sim_endpoint_close(tn_sim_endpoint *ep);

#endif
