/* A mocap skeleton: a tree of joints stored parents-before-children, each
 * with a name, an offset from its parent (metres, in the parent's frame) and
 * the channel list the file gave it (any order; 0, 3 or 6 channels; position
 * channels allowed on any joint). End Sites are kept as leaf joints with
 * end_site set and no channels, so FK yields their positions too.
 * A skeleton is owned by the clip that holds it (or its creator); it is
 * immutable once built and may then be shared between threads. */
#ifndef TN_MOTION_SKELETON_H
#define TN_MOTION_SKELETON_H

#include "motion/math.h"

#include <stdint.h>

typedef enum tn_channel {
  TN_CH_XPOS,
  TN_CH_YPOS,
  TN_CH_ZPOS,
  TN_CH_XROT,
  TN_CH_YROT,
  TN_CH_ZROT,
} tn_channel;

/* How a joint's position channels combine with its OFFSET. BVH exporters
 * disagree: Blender-style files write positions added to OFFSET,
 * Rokoko/Mixamo-style files write absolute positions that replace it. */
typedef enum tn_pos_mode {
  TN_POS_ADD,
  TN_POS_REPLACE,
} tn_pos_mode;

#define TN_SKEL_MAX_JOINTS 1024 /* joints + end sites */
#define TN_SKEL_MAX_DEPTH 256
#define TN_SKEL_MAX_NAME 255

typedef struct tn_joint {
  char *name;      /* owned; End Sites are named "<parent>_end" */
  int parent;      /* index of the parent, -1 for the root */
  int end_site;    /* 1 for an End Site (no channels) */
  tn_vec3 offset;  /* metres, in the parent's frame */
  int n_channels;  /* 0, 3 or 6 (any count 0..6 is representable) */
  uint8_t channels[6]; /* tn_channel values in file order */
  int first_channel;   /* index of this joint's first value in a frame line */
  int has_rot;         /* has three rotation channels */
  int has_pos;         /* has three position channels */
  tn_euler_order rot_order; /* order of the rotation channels (if has_rot) */
  tn_pos_mode pos_mode;     /* how position channels combine with offset */
} tn_joint;

typedef struct tn_skeleton {
  int n_joints;      /* entries in joints[], End Sites included */
  int n_channels;    /* values per frame line */
  tn_joint *joints;  /* owned, n_joints entries */
  double unit_m;     /* metres per file length unit (set by the reader) */
} tn_skeleton;

/* An empty skeleton. 0, TN_ENOMEM. */
int tn_skeleton_new(tn_skeleton **out);
/* Free; accepts NULL. */
void tn_skeleton_free(tn_skeleton *s);
/* Deep copy. 0 or TN_ENOMEM (*out NULL). */
int tn_skeleton_copy(const tn_skeleton *s, tn_skeleton **out);
/* Append a joint (parent must be < the new index, or -1 for the first).
 * Copies name. Returns the new index (>= 0) or TN_EINVAL / TN_ELIMIT /
 * TN_ENOMEM. Channels are set by the caller on the returned joint, followed by
 * tn_skeleton_finish. */
int tn_skeleton_add(tn_skeleton *s, const char *name, int parent,
                    tn_vec3 offset);
/* Recompute first_channel, n_channels, has_rot/has_pos and rot_order from each
 * joint's channel list. TN_EINVAL if a joint's rotation channels are not
 * three distinct axes, or its position channels not three distinct axes. */
int tn_skeleton_finish(tn_skeleton *s);
/* Index of the joint called name (exact match), or TN_ENOENT. */
int tn_skeleton_find(const tn_skeleton *s, const char *name);
/* Number of non-End-Site joints. */
int tn_skeleton_count_joints(const tn_skeleton *s);
/* Height of the skeleton in its zero pose, metres: the extent of all joint
 * positions along the axis where the extent is largest. */
double tn_skeleton_height(const tn_skeleton *s);

#endif
