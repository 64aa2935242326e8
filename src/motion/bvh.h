/* BVH (Biovision hierarchy) reading and writing.
 * The reader parses from a memory buffer in one pass without per-token
 * allocation; tn_bvh_read_file is a thin wrapper that reads the file into
 * memory. Every problem is reported into the caller's tn_diag as
 * path:line:col with what was expected. Hostile files are bounded: joint
 * count, depth, name length and frames x channels are checked before any
 * allocation they would cause; the input size is capped while reading (so
 * /dev/zero or a pipe that never ends cannot take all memory), devices are
 * refused unread, and Frame Time must lie in (0, 10] s. Other motion-capture
 * formats (C3D, ASF, AMC) are recognised by their content and refused as
 * such, not reported as a malformed BVH. */
#ifndef TN_MOTION_BVH_H
#define TN_MOTION_BVH_H

#include "core/diag.h"
#include "motion/clip.h"

#include <stddef.h>
#include <stdio.h>

typedef enum tn_bvh_root_mode {
  TN_BVH_ROOT_AUTO,    /* detect add vs replace from the data */
  TN_BVH_ROOT_ADD,     /* positions are added to OFFSET (Blender-style) */
  TN_BVH_ROOT_REPLACE, /* positions replace OFFSET (Rokoko/Mixamo-style) */
} tn_bvh_root_mode;

typedef struct tn_bvh_read_opts {
  tn_bvh_root_mode root_mode;
  /* Metres per file unit; 0 = guess from the skeleton's height (the unit
   * among m, cm, mm, inch and CMU's 1/0.45 inch that makes it most nearly
   * human-sized). */
  double unit_m;
  int max_joints;  /* 0 = TN_SKEL_MAX_JOINTS */
  long max_frames; /* 0 = TN_CLIP_MAX_FRAMES */
  /* tn_bvh_read_file reads at most this many bytes; 0 =
   * TN_BVH_DEFAULT_MAX_INPUT. Never more than TN_BVH_MAX_INPUT. */
  size_t max_input_bytes;
} tn_bvh_read_opts;

/* 1 GiB: an hour at 120 fps of a CMU-size skeleton (31 joints, 96 values
 * of about 10 bytes a frame) is 415 MB of text, so hour-long captures fit
 * with room to spare; --max-input-mb raises it. */
#define TN_BVH_DEFAULT_MAX_INPUT ((size_t)1 << 30)
/* Line numbers are ints: no input above 2 GiB - 1 byte. */
#define TN_BVH_MAX_INPUT ((size_t)0x7fffffff)
/* The longest Frame Time accepted (seconds): a capture samples at 0.1 Hz or
 * faster; a larger value is a broken header, and resampling it would make
 * millions of frames out of three. */
#define TN_BVH_MAX_FRAME_TIME_S 10.0

/* What the reader found, for `tendon info`. */
typedef struct tn_bvh_info {
  tn_bvh_root_mode root_mode; /* the mode used (ADD or REPLACE) */
  int root_mode_detected;     /* 1 when chosen by detection */
  double unit_m;              /* metres per file unit used */
  int unit_guessed;           /* 1 when unit_m was guessed */
  int frames_declared;        /* the Frames: value */
  int frame_lines;            /* data lines present */
} tn_bvh_info;

/* Default options (auto root mode, guessed unit). */
void tn_bvh_read_opts_init(tn_bvh_read_opts *o);

/* Parse a BVH document from buf[0..len) (need not be NUL-terminated).
 * path names the input in diagnostics. opts and info may be NULL.
 * Returns 0 and sets *out, or TN_EPARSE / TN_ELIMIT / TN_ENOMEM with *out
 * NULL and the reasons in diag, or TN_ENOTSUP when the content is another
 * format (one message, "not a BVH file (looks like C3D; supported: BVH)",
 * at line 0). Warnings (for example more data lines than Frames: says) are
 * added to diag on success too. */
int tn_bvh_read_mem(const char *buf, size_t len, const char *path,
                    const tn_bvh_read_opts *opts, tn_clip **out,
                    tn_bvh_info *info, tn_diag *diag);
/* Read a file ("-" is stdin). Regular files, FIFOs, sockets and stdin (a
 * pipe, a file or a terminal) are read up to opts->max_input_bytes: a
 * regular file larger than that is refused before reading, a stream once it
 * has sent one byte more (TN_ELIMIT). Character and block devices (/dev/zero,
 * /dev/urandom, a disk) and folders are refused unread (TN_EINVAL), also as
 * stdin unless it is a terminal. TN_ENOENT / TN_EIO when it cannot be read.
 * Each with a diag message; otherwise as tn_bvh_read_mem. */
int tn_bvh_read_file(const char *path, const tn_bvh_read_opts *opts,
                     tn_clip **out, tn_bvh_info *info, tn_diag *diag);

/* Which other motion-capture format buf[0..len) looks like, from its
 * content alone: "C3D" (byte 2 is the 0x50 key and the parameter section
 * the first byte points to has a processor type), "ASF" (:version, :units,
 * :root or :bonedata at the start of a line), "AMC" (:FULLY-SPECIFIED,
 * :DEGREES or :RADIANS, or a frame number line followed by "bone v v v"
 * lines), or NULL. Looks at the first 64 KiB only. Static strings. */
const char *tn_bvh_guess_format(const char *buf, size_t len);

typedef struct tn_bvh_write_opts {
  /* Rotation order for every joint; -1 keeps each joint's own order. */
  int order;
  /* Output length unit in metres per unit; 0 = the skeleton's unit_m. */
  double unit_m;
  int precision; /* significant digits for values; 0 = 9 */
} tn_bvh_write_opts;

void tn_bvh_write_opts_init(tn_bvh_write_opts *o);
/* Write c as BVH to f. Euler angles are unwrapped frame to frame (each frame's
 * angles are the equivalent triple closest to the previous frame's), so a
 * file read and written in its own orders reproduces its angles. 0 or TN_EIO
 * (the stream failed), TN_ENOMEM, or TN_EINVAL for a clip BVH cannot carry (a
 * joint name that is empty, has a control byte or would read back
 * differently: leading or trailing blanks, a blank followed by '{'; a frame
 * time above TN_BVH_MAX_FRAME_TIME_S, which the reader would refuse). */
int tn_bvh_write(const tn_clip *c, const tn_bvh_write_opts *opts, FILE *f);

#endif
