/* The robot description: loads a rig file (config/rigs/NAME.yaml) into a
 * tn_rig whose angles are radians and lengths metres; degrees exist only in
 * the YAML. Every problem is reported into a caller-provided tn_diag as
 * path:line:col, all of them in one pass. This module does not retarget, open
 * devices or stream: it only describes. The retargeter's view of the rig is
 * built at load (tn_rig_retarget); skeleton naming maps are rig/skelmap.h,
 * IK groups for the solvers rig/rig_ik.h. Only the driver option NAMES are
 * checked here (against hw's driver table); drivers check values at open.
 * A loaded tn_rig is immutable and may be shared between threads. */
#ifndef TN_RIG_RIG_H
#define TN_RIG_RIG_H

#include "core/diag.h"
#include "hw/config.h"
#include "motion/math.h"
#include "motion/retarget.h"

#include <stddef.h>

/* Source bones are the canonical tn_bone values of motion/retarget.h
 * (tn_bone_name / tn_bone_parse); config/skeletons/NAME.yaml map each mocap
 * naming convention onto them (rig/skelmap.h). */

typedef enum tn_rig_joint_type {
  TN_RIG_REVOLUTE,
  TN_RIG_FIXED,
} tn_rig_joint_type;

typedef struct tn_rig_joint {
  char *name; /* owned */
  int parent; /* index into joints[] (always < own index), -1 for the root */
  tn_vec3 offset; /* metres, in the parent's frame */
  tn_rig_joint_type type;
  tn_vec3 axis; /* unit vector for revolute joints, zero for fixed ones */
  double min_rad, max_rad; /* position limits; 0 for fixed joints */
  double vel_rad_s;        /* velocity limit (> 0) */
  double acc_rad_s2;       /* acceleration limit (> 0) */
  double rest_rad;         /* rest angle, inside [min_rad, max_rad] */
  double track_rad; /* tracking error |command - read-back| beyond which the
                       joint is faulted (limits.track; default
                       safety.tracking_rad); 0 for fixed joints */
  int line, col;    /* where the joint is declared */
} tn_rig_joint;

typedef enum tn_rig_component {
  TN_RIG_TWIST, /* the twist of the source rotation about the joint's axis */
  TN_RIG_EULER, /* one angle of an Euler decomposition of the source rotation */
} tn_rig_component;

#define TN_RIG_MAX_SOURCES TN_RT_MAX_MAP_BONES

/* How one rig joint follows the performer (the semantics are
 * tn_retarget_map's in motion/retarget.h): sources[0] is taken relative to
 * relative_to (TN_BONE_NONE: its canonical parent), each further source
 * relative to its own canonical parent, each raised to its weight, composed
 * in order; then the component is projected onto the joint. */
typedef struct tn_rig_map {
  int joint;                          /* index into tn_rig.joints */
  int n_sources;                      /* 1..TN_RIG_MAX_SOURCES */
  int sources[TN_RIG_MAX_SOURCES];    /* tn_bone values */
  double weights[TN_RIG_MAX_SOURCES]; /* default 1 */
  int relative_to;                    /* tn_bone, or TN_BONE_NONE (default) */
  tn_rig_component component;
  tn_euler_order order; /* TN_RIG_EULER only */
  int euler_index;      /* 0..2, TN_RIG_EULER only */
  double gain;          /* multiplies the angle (default 1) */
  double offset_rad;    /* added after the gain (default 0) */
  int line, col;        /* 1-based position in the file */
} tn_rig_map;

/* An IK group: the rig joints chain[0..n_chain-1] (each the parent of the
 * next) move so that `effector` (a point in the last joint's frame, metres)
 * reaches the performer's target bone position, measured from base_bone and
 * scaled by the limb-length ratio (scale_auto) or by `scale`. */
typedef struct tn_rig_ik {
  int n_chain;
  int *chain;       /* owned, rig joint indices, root to tip */
  tn_vec3 effector; /* metres */
  int target_bone;  /* tn_bone */
  int base_bone;    /* tn_bone */
  int scale_auto;   /* 1: scale by the limb-length ratio */
  double scale;     /* used when !scale_auto */
  double weight;    /* 0..1 */
  int line, col;    /* 1-based position in the file */
} tn_rig_ik;

typedef struct tn_rig_device {
  char *name;            /* owned */
  char *driver;          /* owned, one of tn_hw_driver_names() */
  char *uri;             /* owned, validated by scheme */
  tn_hw_option *options; /* owned array; key/value strings owned too */
  int n_options;
  int line, col; /* 1-based position in the file */
} tn_rig_device;

/* A joint's servo: device value = zero + units_per_rad * angle_rad, which
 * must stay inside [min, max] (device units: quarter-microseconds, ticks...).
 * park is where the servo is left when the figure is switched off, and so
 * where a servo that cannot report its position is assumed to be at the
 * next start: the file's `park`, or the joint's rest angle encoded (clamped
 * into [min, max]). It lies inside [min, max] and park_rad inside the
 * joint's limits.
 */
typedef struct tn_rig_channel {
  int joint;            /* index into joints[] */
  int device;           /* index into devices[] */
  long channel;         /* channel number or bus ID */
  double zero;          /* device value at the joint's zero angle */
  double units_per_rad; /* sign gives the direction; never 0 */
  double min, max;      /* device-side range, min < max, contains zero */
  double park;          /* device units, inside [min, max] */
  double park_rad;      /* park decoded: (park - zero) / units_per_rad */
  int line, col;        /* 1-based position in the file */
} tn_rig_channel;

typedef enum tn_rig_stop {
  TN_RIG_STOP_HOLD,         /* keep the last commanded position */
  TN_RIG_STOP_RAMP_TO_REST, /* move to every joint's rest angle within limits */
  TN_RIG_STOP_RELAX,        /* torque off / pulses off */
} tn_rig_stop;

typedef enum tn_rig_fault {
  TN_RIG_FAULT_STOP,    /* a device fault stops the whole rig (stop policy) */
  TN_RIG_FAULT_DISABLE, /* drop the faulty device, keep the others running */
  TN_RIG_FAULT_IGNORE,  /* count the fault and keep going */
} tn_rig_fault;

typedef struct tn_rig_safety {
  double soft_start_s;   /* ramp from the current pose at start (default 2) */
  tn_rig_stop stop;      /* default TN_RIG_STOP_RAMP_TO_REST */
  int watchdog_ms;       /* no tick for this long means stop (default 250) */
  tn_rig_fault on_fault; /* default TN_RIG_FAULT_STOP */
  int max_errors; /* consecutive failed ticks that make a fault (default 3) */
  /* The fault-safe streamer's thresholds (docs/rig-file.md): */
  double tracking_rad;   /* tracking error that faults a joint, default for
                            every joint's track_rad (tracking_deg, default
                            20 deg; (0, 360] deg) */
  double tracking_s;     /* how long the error must last (default 0.25;
                            (0, 10] s) */
  double park_s;         /* how long the park pose is held before the soft
                            start of joints whose start is unknown (default
                            0.5; 0..10 s) */
  double error_rate;     /* share of failed ticks in the window that makes a
                            fault (default 0.05; (0, 1]) */
  double error_window_s; /* that window (default 1; (0, 60] s and at least
                            one tick) */
} tn_rig_safety;

typedef struct tn_rig {
  char *name;        /* owned */
  char *description; /* owned, "" when absent */
  char *path;        /* owned, the path the rig was loaded from */
  double rate_hz;    /* streaming rate, default 50 */
  int n_joints;
  tn_rig_joint *joints; /* parents before children */
  int n_maps;
  tn_rig_map *maps; /* in file order */
  int n_ik;
  tn_rig_ik *ik;
  char *source_map; /* owned: retarget.source_map, NULL = detect */
  int n_devices;
  tn_rig_device *devices;
  int n_channels;
  tn_rig_channel *channels;
  tn_rig_safety safety;
  /* The same joints and maps as the retargeter takes them (built at load,
   * owned by the rig, names borrowed from joints[]); see tn_rig_retarget. */
  tn_retarget_joint *rt_joints;
  tn_retarget_map *rt_maps;
  tn_retarget_rig rt;
} tn_rig;

/* Bounds that keep a hostile file from costing unbounded memory or time. */
#define TN_RIG_MAX_FILE_BYTES (4u << 20)
#define TN_RIG_MAX_JOINTS 256
#define TN_RIG_MAX_DEVICES 64
#define TN_RIG_MAX_OPTIONS 64
#define TN_RIG_MAX_IK_CHAIN 16

/* Load a rig from YAML text. `path` names the input in messages ("" or NULL
 * when it has none). On success returns 0 and *out owns a new rig (free with
 * tn_rig_free); warnings may still have been added to d. On failure *out is
 * NULL and the return is TN_EPARSE (every error was added to d), TN_ENOMEM or
 * TN_ELIMIT (file larger than TN_RIG_MAX_FILE_BYTES). d may be NULL.
 * Thread-safe (no shared state). */
int tn_rig_load_mem(const char *buf, size_t len, const char *path, tn_diag *d,
                    tn_rig **out);
/* Read and load a file ("-" is stdin): as tn_rig_load_mem, plus TN_ENOENT /
 * TN_EACCESS / TN_EIO when it cannot be read (also reported into d as "path:
 * ..."). */
int tn_rig_load_file(const char *path, tn_diag *d, tn_rig **out);
/* Free; accepts NULL. */
void tn_rig_free(tn_rig *r);

/* Index of the joint / device called name, or TN_ENOENT. */
int tn_rig_find_joint(const tn_rig *r, const char *name);
int tn_rig_find_device(const tn_rig *r, const char *name);
/* The channel driving joint j, or NULL. */
const tn_rig_channel *tn_rig_joint_channel(const tn_rig *r, int j);

/* Device i as the hw drivers open it. Every string in *out is borrowed from
 * the rig and lives as long as it. 0, or TN_EINVAL for i out of range. */
int tn_rig_device_config(const tn_rig *r, int i, tn_hw_device_config *out);

/* The rig as motion/retarget.h takes it: borrowed from r, valid while r
 * lives (fixed joints included, parents first, same indices as joints[]). */
const tn_retarget_rig *tn_rig_retarget(const tn_rig *r);

/* Name of a stop / fault policy value ("ramp_to_rest", "disable"); static. */
const char *tn_rig_stop_name(tn_rig_stop s);
const char *tn_rig_fault_name(tn_rig_fault f);

/* Check a device URI: 0, or TN_EINVAL with a one-line reason in why (always
 * NUL-terminated; why may be NULL). Accepts `sim` and exactly the URIs the
 * link layer opens (tn_link_uri_check in hw/link.h: serial:, tcp:, usb:
 * where built with libusb, null:, their parameters and latency_ms); the
 * planned schemes can:, slcan:, hid: are refused as "not implemented
 * yet". */
int tn_rig_uri_check(const char *uri, char *why, size_t why_size);

/* Levenshtein distance (bytes), capped: returns cap+1 when larger. */
int tn_rig_edit_distance(const char *a, const char *b, int cap);
/* The entry of cands (NULL-terminated) nearest to s when it is a plausible
 * typo (distance <= 2, and less than half of s's length), else NULL. */
const char *tn_rig_did_you_mean(const char *s, const char *const *cands);

#endif
