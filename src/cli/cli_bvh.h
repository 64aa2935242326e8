/* Helpers shared by the BVH subcommands (info, fk, convert, edit): the
 * reader options every one of them accepts (--root-offset, --unit), loading
 * a file with its diagnostics printed, and writing one out without leaving
 * a partial file behind. CLI-only; the library does not use it. */
#ifndef TN_CLI_BVH_H
#define TN_CLI_BVH_H

#include "motion/bvh.h"

/* The --root-offset and --unit options, as one line each for --help. */
#define TN_CLI_BVH_OPTS_HELP                                                   \
  "  --root-offset add|replace  how root position channels combine with\n"     \
  "                        OFFSET (default: detected from the data)\n"         \
  "  --unit U              file length unit: m, cm, mm, in, cmu (1/0.45 in)\n" \
  "                        or metres per unit (default: guessed from the\n"    \
  "                        skeleton's height)\n"

/* Matches --root-offset or --unit at argv[*i] and stores it in o. Returns 1
 * on a match (advancing *i past the value), 0 when argv[*i] is neither, -1
 * after printing a usage error for a bad value. */
int tn_cli_bvh_opt(int argc, char **argv, int *i, tn_bvh_read_opts *o);

/* Read a BVH file, printing warnings and errors ("tendon: path:line:col:
 * error: ...") to stderr. Returns 0 with *out set, or TN_EXIT_FAIL. */
int tn_cli_bvh_load(const char *path, const tn_bvh_read_opts *o,
                    tn_clip **out, tn_bvh_info *info);

/* Write clip c (freed here, whatever happens) as BVH to out ("-" or NULL is
 * stdout), printing any error. A file left half-written is removed, since it
 * would load as a shorter clip. Returns TN_EXIT_OK or TN_EXIT_FAIL. */
int tn_cli_bvh_save(tn_clip *c, const tn_bvh_write_opts *w, const char *out);

/* The name of a length unit ("m", "cm", "mm", "in", "cmu") when unit_m is
 * one of them (to 1e-9 relative), else NULL. */
const char *tn_cli_unit_name(double unit_m);

#endif
