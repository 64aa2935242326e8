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

/* Open an output path ("-" or NULL is stdout). NULL on error (printed). */
FILE *tn_cli_open_out(const char *path);
/* Close what tn_cli_open_out opened; returns 0 or -1 (printed) on a write
 * error. */
int tn_cli_close_out(FILE *f, const char *path);

/* Print the diag's messages with the "tendon: " prefix. */
void tn_cli_print_diag(const tn_diag *d);

/* Write s as a JSON string literal (quotes and escapes) to f. */
void tn_cli_json_str(FILE *f, const char *s);

#endif
