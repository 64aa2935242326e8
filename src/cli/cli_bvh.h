/* Helpers shared by the commands that read BVH (info, fk, convert, edit,
 * retarget, rig detect, play): the reader options every one of them accepts
 * (--root-offset, --unit, --max-input-mb, --max-frames), loading a file with
 * its diagnostics printed, and writing one out through a tn_cli_out (so a
 * failed write leaves nothing half-written behind). CLI-only; the library
 * does not use it. */
#ifndef TN_CLI_BVH_H
#define TN_CLI_BVH_H

#include "cli/cli.h"
#include "motion/bvh.h"

/* The default of --max-frames: no clip a command reads or makes has more
 * frames (2.3 hours at 120 fps), so that a broken Frame Time or a tiny
 * --speed cannot ask for gigabytes. */
#define TN_CLI_DEFAULT_MAX_FRAMES 1000000L

/* The reader options, a few lines each for --help. */
#define TN_CLI_BVH_OPTS_HELP                                                   \
  "  --root-offset add|replace  how root position channels combine with\n"     \
  "                        OFFSET (default: detected from the data)\n"         \
  "  --unit U              file length unit: m, cm, mm, in, cmu (1/0.45 in)\n" \
  "                        or metres per unit (default: guessed from the\n"    \
  "                        skeleton's height)\n"                               \
  "  --max-input-mb N      read at most N MiB of BVH (default 1024, at most\n" \
  "                        2047); devices such as /dev/zero are refused\n"     \
  "  --max-frames N        no clip read or made has more than N frames\n"      \
  "                        (default 1000000, at most 10000000)\n"

/* Matches --root-offset, --unit, --max-input-mb or --max-frames at argv[*i]
 * and stores it in o (--max-frames in o->max_frames). Returns 1 on a match
 * (advancing *i past the value), 0 when argv[*i] is none of them, -1 after
 * printing a usage error for a bad value. */
int tn_cli_bvh_opt(int argc, char **argv, int *i, tn_bvh_read_opts *o);

/* The frame bound of a command: o->max_frames when --max-frames gave one,
 * else TN_CLI_DEFAULT_MAX_FRAMES. */
long tn_cli_max_frames(const tn_bvh_read_opts *o);

/* Print why an operation's output is too long ("tendon: WHAT: MSG (raise
 * the limit with --max-frames N)") from a tn_clip_limit that returned
 * TN_ELIMIT. Returns TN_EXIT_FAIL. */
int tn_cli_frames_fail(const char *what, const tn_clip_limit *lim);

/* Read a BVH file, printing warnings and errors ("tendon: path:line:col:
 * error: ...") to stderr; another format is "tendon: PATH: not a BVH file
 * (looks like C3D; supported: BVH)". o may be NULL; its max_frames of 0
 * means TN_CLI_DEFAULT_MAX_FRAMES here. Returns 0 with *out set, or
 * TN_EXIT_FAIL. */
int tn_cli_bvh_load(const char *path, const tn_bvh_read_opts *o,
                    tn_clip **out, tn_bvh_info *info);

/* Write clip c (freed here, whatever happens) as BVH to the open output o and
 * commit it, printing any error; on failure o is aborted (a temporary file
 * is removed, the target is never touched). Returns TN_EXIT_OK or
 * TN_EXIT_FAIL. */
int tn_cli_bvh_save(tn_clip *c, const tn_bvh_write_opts *w, tn_cli_out *o);

/* The name of a length unit ("m", "cm", "mm", "in", "cmu") when unit_m is
 * one of them (to 1e-9 relative), else NULL. */
const char *tn_cli_unit_name(double unit_m);

#endif
