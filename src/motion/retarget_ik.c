/* IK groups and foot contacts on top of the rotation mapping (see
 * retarget_ik.h for the frames). Per output frame: FK of the performer, the
 * body frame, each group's target (followed, held or blended), one IK solve
 * warm-started from the previous frame with the mapped pose as reference. */
#include "motion/retarget_ik.h"

#include "core/alloc.h"
#include "core/err.h"
#include "motion/fk.h"

#include <string.h>

void tn_retarget_ik_opts_init(tn_retarget_ik_opts *o) {
  memset(o, 0, sizeof *o);
  o->solver = TN_IK_DLS;
  o->tol_m = 1e-4;
  o->height_m = 0.04;
  o->speed_m_s = 0.25;
  o->hysteresis = 1.5;
  o->min_frames = 3;
  o->blend_s = 0.2;
}

/* The performer's posed skeleton at one time. */
typedef struct pose {
  tn_quat *lrot, *wrot;
  tn_vec3 *lpos, *wpos;
} pose;

static int pose_alloc(pose *p, int n) {
  p->lrot = tn_calloc((size_t)n, sizeof *p->lrot);
  p->wrot = tn_calloc((size_t)n, sizeof *p->wrot);
  p->lpos = tn_calloc((size_t)n, sizeof *p->lpos);
  p->wpos = tn_calloc((size_t)n, sizeof *p->wpos);
  return p->lrot && p->wrot && p->lpos && p->wpos ? 0 : TN_ENOMEM;
}

static void pose_free(pose *p) {
  tn_free(p->lrot);
  tn_free(p->wrot);
  tn_free(p->lpos);
  tn_free(p->wpos);
}

static void pose_at(const tn_clip *c, double t, pose *p) {
  tn_clip_sample(c, t, p->lrot, p->lpos);
  tn_fk_pose(c->skel, p->lrot, p->lpos, p->wrot, p->wpos);
}

static int first_present(const tn_retarget_source_map *m, const int *bones,
                         int n) {
  for (int i = 0; i < n; i++)
    if (m->joint[bones[i]] >= 0)
      return m->joint[bones[i]];
  return -1;
}

/* Body frame from joint positions: X from the right hip (or shoulder) to the
 * left one, Y along the spine, Z = X x Y (forward); origin at the hips. */
static int body_frame(const tn_retarget_source_map *m, const tn_vec3 *wp,
                      tn_quat *R, tn_vec3 *origin) {
  int hips = m->joint[TN_BONE_HIPS];
  static const int ups[] = {TN_BONE_CHEST, TN_BONE_SPINE, TN_BONE_NECK,
                            TN_BONE_HEAD};
  int up = first_present(m, ups, 4);
  int l = m->joint[TN_BONE_L_THIGH], r = m->joint[TN_BONE_R_THIGH];
  if (l < 0 || r < 0) {
    l = m->joint[TN_BONE_L_UPPER_ARM];
    r = m->joint[TN_BONE_R_UPPER_ARM];
  }
  if (hips < 0 || up < 0 || l < 0 || r < 0)
    return TN_EINVAL;
  tn_vec3 y = tn_v3_normalize(tn_v3_sub(wp[up], wp[hips]));
  tn_vec3 lr = tn_v3_sub(wp[l], wp[r]);
  tn_vec3 x = tn_v3_normalize(tn_v3_sub(lr, tn_v3_scale(y, tn_v3_dot(lr, y))));
  if (!(tn_v3_len(x) > 0.5) || !(tn_v3_len(y) > 0.5))
    return TN_EINVAL;
  tn_vec3 z = tn_v3_cross(x, y);
  tn_mat3 M = {{{x.x, y.x, z.x}, {x.y, y.y, z.y}, {x.z, y.z, z.z}}};
  *R = tn_quat_from_m3(&M);
  *origin = wp[hips];
  return 0;
}

int tn_retarget_ik_root(const tn_clip *src, const tn_retarget_source_map *map,
                        double root_scale, double t_s, tn_quat *rot,
                        tn_vec3 *pos) {
  pose p;
  int rc = pose_alloc(&p, src->skel->n_joints);
  if (rc == 0) {
    pose_at(src, t_s, &p);
    tn_vec3 o;
    rc = body_frame(map, p.wpos, rot, &o);
    *pos = tn_v3_scale(o, root_scale);
  }
  pose_free(&p);
  return rc;
}

/* FK of the rig in its root frame for one frame of angles (q by rig joint,
 * 0 for fixed joints). */
static void rig_fk(const tn_retarget_rig *rig, const double *q, tn_quat *R,
                   tn_vec3 *P) {
  for (int j = 0; j < rig->n_joints; j++) {
    const tn_retarget_joint *J = &rig->joints[j];
    tn_quat rp = J->parent >= 0 ? R[J->parent] : tn_q_identity();
    tn_vec3 pp = J->parent >= 0 ? P[J->parent] : tn_v3(0, 0, 0);
    P[j] = tn_v3_add(pp, tn_q_rotate(rp, J->offset));
    R[j] = J->type == TN_RT_REVOLUTE ? tn_q_mul(rp, tn_q_axis_angle(J->axis, q[j]))
                                     : rp;
  }
}

/* Length of the performer's limb from base_bone to target_bone: the sum of
 * the bones on the canonical path (those the source has). */
static double limb_length(const tn_retarget_source_map *m, const tn_vec3 *wp,
                          int base, int target) {
  double len = 0;
  int b = target;
  while (b != TN_BONE_NONE && b != base) {
    int pb = tn_bone_parent(b);
    while (pb != TN_BONE_NONE && m->joint[pb] < 0)
      pb = tn_bone_parent(pb);
    if (pb == TN_BONE_NONE)
      return -1; /* base is not an ancestor of target */
    if (m->joint[b] >= 0)
      len += tn_v3_len(tn_v3_sub(wp[m->joint[b]], wp[m->joint[pb]]));
    b = pb;
  }
  return b == base ? len : -1;
}

/* Contact intervals of one bone: contact[f] = 1 inside a contact. */
static void detect_contacts(const tn_vec3 *trk, int n, double dt, tn_vec3 up,
                            const tn_retarget_ik_opts *o, unsigned char *contact) {
  double floor_h = 1e300;
  for (int f = 0; f < n; f++) {
    double h = tn_v3_dot(trk[f], up);
    if (h < floor_h)
      floor_h = h;
  }
  int in = 0;
  for (int f = 0; f < n; f++) {
    double h = tn_v3_dot(trk[f], up) - floor_h;
    int a = f > 0 ? f - 1 : f, b = f + 1 < n ? f + 1 : f;
    double v = b > a ? tn_v3_len(tn_v3_sub(trk[b], trk[a])) / ((b - a) * dt) : 0;
    if (!in)
      in = h <= o->height_m && v <= o->speed_m_s;
    else
      in = !(h > o->height_m * o->hysteresis || v > o->speed_m_s * o->hysteresis);
    contact[f] = (unsigned char)in;
  }
  /* Drop contacts shorter than min_frames. */
  for (int f = 0; f < n;) {
    if (!contact[f]) {
      f++;
      continue;
    }
    int e = f;
    while (e < n && contact[e])
      e++;
    if (e - f < o->min_frames)
      memset(contact + f, 0, (size_t)(e - f));
    f = e;
  }
}

int tn_retarget_ik_apply(const tn_clip *src, const tn_retarget_source_map *map,
                         const tn_retarget_rig *rig,
                         const tn_retarget_ik_group *groups, int n_groups,
                         const tn_retarget_ik_opts *opts, tn_traj *traj,
                         tn_retarget_ik_report *report) {
  if (!src || !map || !rig || !traj || n_groups < 0 ||
      n_groups > TN_RT_IK_MAX_GROUPS || (n_groups && !groups))
    return TN_EINVAL;
  tn_retarget_ik_opts defo;
  if (!opts) {
    tn_retarget_ik_opts_init(&defo);
    opts = &defo;
  }
  if (report)
    memset(report, 0, sizeof *report);
  if (n_groups == 0)
    return 0;
  int nj = rig->n_joints, nf = traj->n_frames;
  double dt = traj->period_s;
  /* Rig joint -> trajectory column. */
  int *col = tn_calloc((size_t)nj, sizeof *col);
  double *q = tn_calloc((size_t)nj, sizeof *q);
  tn_quat *RR = tn_calloc((size_t)nj, sizeof *RR);
  tn_vec3 *RP = tn_calloc((size_t)nj, sizeof *RP);
  tn_vec3 *trk = tn_calloc((size_t)(nf ? nf : 1), sizeof *trk);
  tn_quat *bodyR = tn_calloc((size_t)(nf ? nf : 1), sizeof *bodyR);
  tn_vec3 *bodyO = tn_calloc((size_t)(nf ? nf : 1), sizeof *bodyO);
  unsigned char *contact = tn_calloc((size_t)(nf ? nf : 1), 1);
  tn_vec3 *tracks = NULL; /* nf * n_groups target bone positions */
  tn_vec3 *bases = NULL;  /* nf * n_groups base bone positions */
  pose p = {0};
  int rc = TN_ENOMEM;
  if (!col || !q || !RR || !RP || !trk || !bodyR || !bodyO || !contact ||
      pose_alloc(&p, src->skel->n_joints) != 0)
    goto out;
  tracks = tn_calloc((size_t)(nf ? nf : 1) * (size_t)n_groups, sizeof *tracks);
  bases = tn_calloc((size_t)(nf ? nf : 1) * (size_t)n_groups, sizeof *bases);
  if (!tracks || !bases)
    goto out;
  rc = TN_EINVAL;
  for (int j = 0; j < nj; j++) {
    col[j] = -1;
    if (rig->joints[j].type == TN_RT_REVOLUTE) {
      col[j] = tn_traj_find(traj, rig->joints[j].name);
      if (col[j] < 0)
        goto out;
    }
  }
  for (int g = 0; g < n_groups; g++) {
    const tn_retarget_ik_group *G = &groups[g];
    if (G->n_chain < 1 || G->n_chain > TN_RT_IK_MAX_CHAIN ||
        G->target_bone < 0 || G->target_bone >= TN_BONE_COUNT ||
        G->base_bone < 0 || G->base_bone >= TN_BONE_COUNT ||
        map->joint[G->target_bone] < 0 || map->joint[G->base_bone] < 0)
      goto out;
    for (int i = 0; i < G->n_chain; i++) {
      int j = G->chain[i];
      if (j < 0 || j >= nj || (i > 0 && rig->joints[j].parent != G->chain[i - 1]))
        goto out;
    }
  }

  /* The performer, frame by frame: body frames and target-bone tracks. */
  tn_vec3 up_sum = tn_v3(0, 0, 0);
  double lengths[TN_RT_IK_MAX_GROUPS];
  for (int f = 0; f < nf; f++) {
    pose_at(src, f * dt, &p);
    if (body_frame(map, p.wpos, &bodyR[f], &bodyO[f]) != 0)
      goto out;
    up_sum = tn_v3_add(up_sum, tn_q_rotate(bodyR[f], tn_v3(0, 1, 0)));
    for (int g = 0; g < n_groups; g++) {
      tracks[(size_t)f * (size_t)n_groups + (size_t)g] = p.wpos[map->joint[groups[g].target_bone]];
      bases[(size_t)f * (size_t)n_groups + (size_t)g] = p.wpos[map->joint[groups[g].base_bone]];
      if (f == 0)
        lengths[g] = limb_length(map, p.wpos, groups[g].base_bone, groups[g].target_bone);
    }
    if (f == 0)
      for (int g = 0; g < n_groups; g++)
        if (groups[g].scale_auto && !(lengths[g] > 1e-6))
          goto out; /* base bone not above the target bone */
  }
  tn_vec3 up = tn_v3_normalize(up_sum);

  /* Scales, and the root's scale from the contact groups. */
  double scale[TN_RT_IK_MAX_GROUPS], root_scale = 0;
  int n_contact_groups = 0;
  for (int g = 0; g < n_groups; g++) {
    const tn_retarget_ik_group *G = &groups[g];
    if (G->scale_auto) {
      double rl = tn_v3_len(G->effector);
      for (int i = 1; i < G->n_chain; i++)
        rl += tn_v3_len(rig->joints[G->chain[i]].offset);
      scale[g] = rl / lengths[g];
    } else {
      scale[g] = G->scale > 0 ? G->scale : 1.0;
    }
    if (G->contacts) {
      root_scale += scale[g];
      n_contact_groups++;
    }
  }
  root_scale = n_contact_groups ? root_scale / n_contact_groups : 1.0;
  if (report) {
    report->n_groups = n_groups;
    report->root_scale = root_scale;
  }

  int blend_frames = (int)(opts->blend_s / dt + 0.5);
  int blend_in = blend_frames / 4;
  for (int g = 0; g < n_groups; g++) {
    const tn_retarget_ik_group *G = &groups[g];
    tn_retarget_ik_group_report *gr = report ? &report->groups[g] : NULL;
    tn_ik_joint ij[TN_RT_IK_MAX_CHAIN];
    for (int i = 0; i < G->n_chain; i++) {
      const tn_retarget_joint *J = &rig->joints[G->chain[i]];
      ij[i].parent = i - 1;
      ij[i].offset = J->offset;
      if (J->type == TN_RT_REVOLUTE) {
        ij[i].axis = J->axis;
        ij[i].min = J->min;
        ij[i].max = J->max;
      } else {
        ij[i].axis = tn_v3(0, 0, 1);
        ij[i].min = ij[i].max = 0;
      }
    }
    tn_ik_chain chain = {G->n_chain, ij};
    tn_ik_work *w = NULL;
    if ((rc = tn_ik_work_new(&chain, &w)) != 0)
      goto out;
    for (int f = 0; f < nf; f++)
      trk[f] = tracks[(size_t)f * (size_t)n_groups + (size_t)g];
    if (G->contacts)
      detect_contacts(trk, nf, dt, up, opts, contact);
    else
      memset(contact, 0, (size_t)(nf > 0 ? nf : 1));
    if (opts->contact_mask[g] && nf > 0)
      memcpy(opts->contact_mask[g], contact, (size_t)nf);
    double qik[TN_RT_IK_MAX_CHAIN], ref[TN_RT_IK_MAX_CHAIN];
    tn_vec3 anchor = {0, 0, 0};
    int since_contact = -1; /* frames since the last contact ended */
    int into_contact = 0;   /* frames since the current contact began */
    double err_sum = 0;
    for (int f = 0; f < nf; f++) {
      for (int j = 0; j < nj; j++)
        q[j] = col[j] >= 0 ? tn_traj_get(traj, f, col[j]) : 0;
      rig_fk(rig, q, RR, RP);
      int c0 = G->chain[0], pj = rig->joints[c0].parent;
      tn_quat Rb = pj >= 0 ? RR[pj] : tn_q_identity();
      tn_vec3 pb = pj >= 0 ? RP[pj] : tn_v3(0, 0, 0);
      /* Followed target, in the rig's root frame. */
      tn_vec3 rel = tn_v3_sub(trk[f], bases[(size_t)f * (size_t)n_groups + (size_t)g]);
      tn_vec3 tgt = tn_v3_add(RP[c0], tn_v3_scale(tn_q_rotate(tn_q_conj(bodyR[f]), rel), scale[g]));
      /* Contacts: hold the world position the target had when it landed. */
      tn_vec3 root_pos = tn_v3_scale(bodyO[f], root_scale);
      if (contact[f]) {
        tn_vec3 follow_world = tn_v3_add(tn_q_rotate(bodyR[f], tgt), root_pos);
        if (f == 0 || !contact[f - 1]) {
          anchor = follow_world;
          into_contact = 0;
          if (gr)
            gr->contacts++;
        } else if (++into_contact < blend_in) {
          /* Landing: the anchor keeps following with a gain that falls to
           * zero, so the foot slows to a stop instead of freezing mid-step
           * (detection fires while it still moves a little). */
          double k = (double)into_contact / blend_in;
          double gain = 1 - k * k * (3 - 2 * k);
          anchor = tn_v3_lerp(anchor, follow_world, gain);
        }
        since_contact = 0;
        if (gr)
          gr->contact_frames++;
      } else if (since_contact >= 0) {
        since_contact++;
        if (since_contact > blend_frames)
          since_contact = -1;
      }
      if (since_contact >= 0) {
        tn_vec3 held = tn_q_rotate(tn_q_conj(bodyR[f]), tn_v3_sub(anchor, root_pos));
        double wgt = blend_frames > 0 ? 1.0 - (double)since_contact / (blend_frames + 1) : 1.0;
        if (since_contact == 0)
          wgt = 1.0;
        /* Smoothstep so velocity is continuous at both ends of the blend. */
        wgt = wgt * wgt * (3 - 2 * wgt);
        tgt = tn_v3_lerp(tgt, held, wgt);
      }
      for (int i = 0; i < G->n_chain; i++) {
        int j = G->chain[i];
        ref[i] = q[j];
        if (f == 0)
          qik[i] = q[j];
      }
      tn_ik_effector e = {G->n_chain - 1, G->effector,
                          tn_q_rotate(tn_q_conj(Rb), tn_v3_sub(tgt, pb)),
                          tn_q_identity(), 0, 1};
      tn_ik_opts io;
      tn_ik_opts_init(&io, opts->solver);
      io.tol_pos_m = opts->tol_m;
      io.ref = ref;
      io.ref_gain = 0.1;
      io.restarts = 0; /* continuity matters more than a global optimum */
      io.max_iter = 50;
      tn_ik_result res;
      if ((rc = tn_ik_solve(&chain, w, &e, 1, &io, qik, &res)) != 0) {
        tn_ik_work_free(w);
        goto out;
      }
      double wt = G->weight > 0 ? (G->weight < 1 ? G->weight : 1) : 1;
      for (int i = 0; i < G->n_chain; i++) {
        int j = G->chain[i];
        if (col[j] >= 0)
          tn_traj_set(traj, f, col[j], ref[i] + wt * (qik[i] - ref[i]));
      }
      if (gr) {
        gr->frames++;
        gr->frames_ok += res.ok;
        if (res.err_pos_m > gr->max_err_m)
          gr->max_err_m = res.err_pos_m;
      }
      err_sum += res.err_pos_m;
    }
    if (gr) {
      gr->scale = scale[g];
      gr->mean_err_m = nf ? err_sum / nf : 0;
    }
    tn_ik_work_free(w);
  }
  rc = 0;
out:
  pose_free(&p);
  tn_free(col);
  tn_free(q);
  tn_free(RR);
  tn_free(RP);
  tn_free(trk);
  tn_free(bodyR);
  tn_free(bodyO);
  tn_free(contact);
  tn_free(tracks);
  tn_free(bases);
  return rc;
}

int tn_retarget_run_ik(const tn_clip *src, const tn_retarget_source_map *map,
                       const tn_retarget_rig *rig, const tn_retarget_opts *opts,
                       const tn_retarget_ik_group *groups, int n_groups,
                       const tn_retarget_ik_opts *ik_opts, tn_traj **out,
                       tn_retarget_report *report,
                       tn_retarget_ik_report *ik_report) {
  *out = NULL;
  tn_retarget_opts o;
  if (opts)
    o = *opts;
  else
    tn_retarget_opts_init(&o);
  if (ik_report)
    memset(ik_report, 0, sizeof *ik_report);
  if (n_groups == 0)
    return tn_retarget_run(src, map, rig, &o, out, report);
  int limits = o.limits;
  o.limits = 0;
  tn_traj *t = NULL;
  int rc = tn_retarget_run(src, map, rig, &o, &t, report);
  if (rc != 0)
    return rc;
  rc = tn_retarget_ik_apply(src, map, rig, groups, n_groups, ik_opts, t, ik_report);
  if (rc != 0)
    goto fail;
  if (limits) {
    for (int j = 0; j < rig->n_joints; j++) {
      if (rig->joints[j].type != TN_RT_REVOLUTE)
        continue;
      int c = tn_traj_find(t, rig->joints[j].name);
      if (c < 0)
        continue;
      int i0, i1;
      tn_retarget_report_range(&o, t->n_frames, t->period_s, &i0, &i1);
      rc = tn_retarget_limit_range(
          t->pos + c, t->n_frames, t->n_joints, t->period_s, &rig->joints[j],
          report && report->joints ? &report->joints[j] : NULL, i0, i1);
      if (rc != 0)
        goto fail;
    }
  }
  if (t->vel) {
    /* Velocities of the final angles, central differences. */
    int nf = t->n_frames, n = t->n_joints;
    for (int f = 0; f < nf; f++) {
      int a = f > 0 ? f - 1 : f, b = f + 1 < nf ? f + 1 : f;
      for (int j = 0; j < n; j++)
        t->vel[(size_t)f * (size_t)n + (size_t)j] =
            b > a ? (tn_traj_get(t, b, j) - tn_traj_get(t, a, j)) / ((b - a) * t->period_s) : 0;
    }
  }
  *out = t;
  return 0;
fail:
  tn_traj_free(t);
  return rc;
}
