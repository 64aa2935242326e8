/* The skeleton type: building it joint by joint, deriving the per-joint
 * channel bookkeeping, copying and simple queries. It knows nothing of file
 * formats (the readers fill it) and does no kinematics beyond the zero-pose
 * extent that unit guessing needs. */
#include "motion/skeleton.h"

#include "core/alloc.h"
#include "core/err.h"

#include <string.h>

/* The public struct has no capacity field, so the capacity is implied by the
 * count: the smallest power of
 * two >= n_joints, at least 4, and 0 for an empty skeleton. Every allocation
 * of joints[] keeps to it. */
static size_t joint_capacity(int n) {
  if (n <= 0)
    return 0;
  size_t cap = 4;
  while (cap < (size_t)n)
    cap *= 2;
  return cap;
}

int tn_skeleton_new(tn_skeleton **out) {
  if (!out)
    return TN_EINVAL;
  *out = tn_calloc(1, sizeof **out);
  if (!*out)
    return TN_ENOMEM;
  (*out)->unit_m = 1.0;
  return 0;
}

void tn_skeleton_free(tn_skeleton *s) {
  if (!s)
    return;
  for (int i = 0; i < s->n_joints; i++)
    tn_free(s->joints[i].name);
  tn_free(s->joints);
  tn_free(s);
}

int tn_skeleton_copy(const tn_skeleton *s, tn_skeleton **out) {
  if (!out)
    return TN_EINVAL;
  *out = NULL;
  if (!s)
    return TN_EINVAL;
  tn_skeleton *c = tn_calloc(1, sizeof *c);
  if (!c)
    return TN_ENOMEM;
  *c = *s;
  c->joints = NULL;
  c->n_joints = 0;
  if (s->n_joints > 0) {
    c->joints = tn_calloc(joint_capacity(s->n_joints), sizeof *c->joints);
    if (!c->joints) {
      tn_free(c);
      return TN_ENOMEM;
    }
    for (int i = 0; i < s->n_joints; i++) {
      c->joints[i] = s->joints[i];
      c->joints[i].name = tn_strdup(s->joints[i].name);
      if (!c->joints[i].name) {
        c->n_joints = i;
        tn_skeleton_free(c);
        return TN_ENOMEM;
      }
    }
  }
  c->n_joints = s->n_joints;
  *out = c;
  return 0;
}

int tn_skeleton_add(tn_skeleton *s, const char *name, int parent,
                    tn_vec3 offset) {
  if (!s || !name)
    return TN_EINVAL;
  /* Exactly one root, and it comes first: FK and every writer rely on
   * parents preceding children. */
  if (s->n_joints == 0 ? parent != -1 : (parent < 0 || parent >= s->n_joints))
    return TN_EINVAL;
  if (s->n_joints >= TN_SKEL_MAX_JOINTS)
    return TN_ELIMIT;
  size_t len = strlen(name);
  if (len > TN_SKEL_MAX_NAME)
    return TN_ELIMIT;
  if ((size_t)s->n_joints == joint_capacity(s->n_joints)) {
    size_t cap = s->n_joints ? (size_t)s->n_joints * 2 : 4;
    tn_joint *j = tn_reallocarray(s->joints, cap, sizeof *j);
    if (!j)
      return TN_ENOMEM;
    s->joints = j;
  }
  char *copy = tn_strndup(name, len);
  if (!copy)
    return TN_ENOMEM;
  tn_joint *j = &s->joints[s->n_joints];
  memset(j, 0, sizeof *j);
  j->name = copy;
  j->parent = parent;
  j->offset = offset;
  j->first_channel = s->n_channels;
  return s->n_joints++;
}

int tn_skeleton_finish(tn_skeleton *s) {
  if (!s)
    return TN_EINVAL;
  int total = 0;
  for (int i = 0; i < s->n_joints; i++) {
    tn_joint *j = &s->joints[i];
    if (j->n_channels < 0 || j->n_channels > 6)
      return TN_EINVAL;
    int rot_axes[3], n_rot = 0, pos_seen = 0, n_pos = 0, rot_seen = 0;
    for (int k = 0; k < j->n_channels; k++) {
      int c = j->channels[k];
      if (c >= TN_CH_XPOS && c <= TN_CH_ZPOS) {
        int bit = 1 << (c - TN_CH_XPOS);
        if (pos_seen & bit)
          return TN_EINVAL;
        pos_seen |= bit;
        n_pos++;
      } else if (c >= TN_CH_XROT && c <= TN_CH_ZROT) {
        int axis = c - TN_CH_XROT;
        if (rot_seen & (1 << axis))
          return TN_EINVAL;
        rot_seen |= 1 << axis;
        rot_axes[n_rot++] = axis;
      } else {
        return TN_EINVAL;
      }
    }
    if ((n_rot != 0 && n_rot != 3) || (n_pos != 0 && n_pos != 3))
      return TN_EINVAL;
    if (j->end_site && j->n_channels != 0)
      return TN_EINVAL;
    j->has_rot = n_rot == 3;
    j->has_pos = n_pos == 3;
    if (j->has_rot) {
      int order = tn_euler_order_from_axes(rot_axes);
      if (order < 0)
        return TN_EINVAL;
      j->rot_order = (tn_euler_order)order;
    } else {
      j->rot_order = TN_EULER_ZXY;
    }
    j->first_channel = total;
    total += j->n_channels;
  }
  s->n_channels = total;
  return 0;
}

int tn_skeleton_find(const tn_skeleton *s, const char *name) {
  if (!s || !name)
    return TN_EINVAL;
  for (int i = 0; i < s->n_joints; i++)
    if (strcmp(s->joints[i].name, name) == 0)
      return i;
  return TN_ENOENT;
}

int tn_skeleton_count_joints(const tn_skeleton *s) {
  int n = 0;
  if (!s)
    return 0;
  for (int i = 0; i < s->n_joints; i++)
    n += !s->joints[i].end_site;
  return n;
}

double tn_skeleton_height(const tn_skeleton *s) {
  if (!s || s->n_joints == 0)
    return 0;
  /* Zero pose: every rotation is the identity, so a joint's position is the
   * sum of the offsets down to it. Parents precede children, so one pass
   * with a scratch array suffices; the joint count is bounded, so the scratch
   * lives on the stack and this function cannot fail. */
  tn_vec3 p[TN_SKEL_MAX_JOINTS];
  int n = s->n_joints < TN_SKEL_MAX_JOINTS ? s->n_joints : TN_SKEL_MAX_JOINTS;
  tn_vec3 lo = tn_v3(0, 0, 0), hi = lo;
  for (int i = 0; i < n; i++) {
    const tn_joint *j = &s->joints[i];
    p[i] = j->parent >= 0 && j->parent < i ? tn_v3_add(p[j->parent], j->offset)
                                           : j->offset;
    if (i == 0) {
      lo = hi = p[0];
      continue;
    }
    lo = tn_v3(fmin(lo.x, p[i].x), fmin(lo.y, p[i].y), fmin(lo.z, p[i].z));
    hi = tn_v3(fmax(hi.x, p[i].x), fmax(hi.y, p[i].y), fmax(hi.z, p[i].z));
  }
  tn_vec3 e = tn_v3_sub(hi, lo);
  return fmax(e.x, fmax(e.y, e.z));
}
