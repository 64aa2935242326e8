/* Shared helpers for the tendon subcommands: usage errors, number parsing,
 * output files, diagnostics printing. Exit codes: 0 done, 1 failed, 2 usage. */
#ifndef TN_CLI_H
#define TN_CLI_H

#include "core/diag.h"

#include <stdio.h>

#define TN_EXIT_OK 0
#define TN_EXIT_FAIL 1
#define TN_EXIT_USAGE 2

#define TN_CMD(name, summary) int tn_cmd_##name(int argc, char **argv);
#include "cli/commands.def"
#undef TN_CMD

/* Print "tendon: <msg>" to stderr, then "try 'tendon CMD --help'"; returns
 * TN_EXIT_USAGE. */
#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
int tn_cli_usage_error(const char *cmd, const char *fmt, ...);
/* Print "tendon: <msg>" to stderr; returns TN_EXIT_FAIL. */
#if defined(__GNUC__)
__attribute__((format(printf, 1, 2)))
#endif
int tn_cli_fail(const char *fmt, ...);

/* Strict number parsing: the whole string must be a finite number. 0 or -1. */
int tn_cli_parse_double(const char *s, double *out);
int tn_cli_parse_int(const char *s, long lo, long hi, long *out);
/* "A:B" with either side optional (A defaults to lo_default, B to
 * hi_default). 0 or -1. */
int tn_cli_parse_range(const char *s, double lo_default, double hi_default,
                       double *a, double *b);

/* Matches "--name VALUE" and "--name=VALUE" at argv[*i]; on a match sets
 * *val, advances *i past the value and returns 1. A missing value returns -1
 * (after printing a usage error). Otherwise 0. */
int tn_cli_opt(int argc, char **argv, int *i, const char *name,
               const char **val);

/* For an argv word a that no option matched: "unknown option" when it looks
 * like one ("-" alone is a path), a usage error naming `what` ("FILE", "IN
 * file") when *slot already holds the one positional argument, else stores
 * a in *slot. Returns 0, or TN_EXIT_USAGE after printing the error. */
int tn_cli_positional(const char *cmd, const char *a, const char *what,
                      const char **slot);

/* ---- outputs ---------------------------------------------------------------
 * Every result a command writes goes through one tn_cli_out, so that
 *  - it is opened before any work starts (a bad -o fails at once),
 *  - every write is checked, with the OS error of the first failed write kept
 *    and printed exactly as "tendon: PATH: write error: <strerror>" (PATH is
 *    the path as given, or "stdout"),
 *  - nothing the user did not create is ever deleted.
 * What is written where:
 *  - "-" or NULL: standard output, directly (fd 1; stdout is flushed first).
 *  - a regular file, or a path that does not exist yet: a temporary file
 *    ".NAME.tendon-XXXXXX" in the same folder, renamed over PATH on commit.
 *    A new file gets 0666 & ~umask, like fopen; an existing one keeps its
 *    mode (and its owner, where permitted). On abort or a failed commit only
 *    the temporary file is removed; PATH is untouched.
 *  - a symlink to a regular file: the same, in the folder of the file the
 *    link names, renamed onto that file, so the link stays a link and now
 *    shows the new contents. A symlink whose target does not exist yet is
 *    written through directly (the target is created).
 *  - anything else (character devices such as /dev/null or /dev/full, FIFOs,
 *    a file in a folder we may not create files in): written directly and
 *    never unlinked. A FIFO's open blocks until a reader opens it, as with
 *    any program.
 * Usage (a tn_cli_out belongs to one thread; open it before starting any
 * thread, since it reads the umask):
 *     tn_cli_out o;
 *     if (tn_cli_out_open(&o, path) != 0) return TN_EXIT_FAIL; // printed
 *     ... work, fprintf(o.f, ...), and in long loops:
 *     if (tn_cli_out_check(&o) != 0) { tn_cli_out_abort(&o); return 1; }
 *     return tn_cli_out_commit(&o);      // TN_EXIT_OK or TN_EXIT_FAIL
 * and on any failure path after the open: tn_cli_out_abort(&o). */
typedef struct tn_cli_out {
  FILE *f;          /* write here; NULL once committed or aborted */
  const char *name; /* for messages: the path as given, or "stdout" */
  int fd;           /* what f writes to */
  int err;          /* errno of the first failed write, close or sync; 0 */
  int reported;     /* the write error was printed */
  int is_stdout;
  char *tmp;  /* the temporary file (owned), NULL when writing directly */
  char *dest; /* what tmp is renamed to (owned) */
} tn_cli_out;

/* Open path for writing (see above). Returns 0, or TN_EXIT_FAIL after
 * printing "tendon: open PATH: <strerror>"; o is then closed. */
int tn_cli_out_open(tn_cli_out *o, const char *path);
/* 0 while every write so far succeeded; after the first failure, prints the
 * write error once and returns -1. Cheap: call it per frame in long loops,
 * so a full disk stops the work. */
int tn_cli_out_check(tn_cli_out *o);
/* Push what is buffered to the target now (for a line a reader waits for:
 * "ready", a log line), then as tn_cli_out_check. */
int tn_cli_out_flush(tn_cli_out *o);
/* Flush, sync (files), close and rename into place. Returns TN_EXIT_OK, or
 * TN_EXIT_FAIL after printing the error (once) and removing the temporary
 * file. o is closed either way. */
int tn_cli_out_commit(tn_cli_out *o);
/* Close without keeping anything: the temporary file is removed, a direct
 * target is closed as it is. Prints nothing. No-op on a closed o. */
void tn_cli_out_abort(tn_cli_out *o);
/* Print "tendon: NAME: write error: <strerror(err)>" unless o already did;
 * returns TN_EXIT_FAIL. For a library writer that returned TN_EIO. */
int tn_cli_out_fail(tn_cli_out *o);

/* The last check of standard output, for main() after the command: flush
 * stdout and, when it failed (and no tn_cli_out already said so), print
 * "tendon: stdout: write error: ..." and return TN_EXIT_FAIL; else rc. */
int tn_cli_finish(int rc);

/* Print the diag's messages with the "tendon: " prefix. */
void tn_cli_print_diag(const tn_diag *d);

/* Write s as a JSON string literal (quotes and escapes) to f. */
void tn_cli_json_str(FILE *f, const char *s);

#endif
