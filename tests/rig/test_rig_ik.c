/* The humanoid example rig's leg IK groups on the shared walking and
 * dancing clips: while the performer's feet are planted the puppet's feet
 * stay put (in the virtual world where its root moves like the performer's
 * scaled hips), the output stays within the limits, and without IK the same
 * feet drift several times more. Skips visibly without the shared mocap. */
#include "testutil.h"

#include "core/err.h"
#include "motion/bvh.h"
#include "motion/retarget_ik.h"
#include "rig/rig.h"
#include "rig/rig_ik.h"
#include "rig/skelmap.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct fixture {
  tn_rig *rig;
  tn_skelmap_set *maps;
} fixture;

static int setup(void **state) {
  fixture *f = calloc(1, sizeof *f);
  char path[4096];
  snprintf(path, sizeof path, "%s/config/rigs/humanoid.yaml", tn_test_source_dir());
  tn_diag d;
  tn_diag_init(&d);
  assert_int_equal(tn_rig_load_file(path, &d, &f->rig), 0);
  snprintf(path, sizeof path, "%s/config/skeletons", tn_test_source_dir());
  assert_true(tn_skelmap_set_load_dir(path, &d, &f->maps) > 0);
  tn_diag_free(&d);
  *state = f;
  return 0;
}

static int teardown(void **state) {
  fixture *f = *state;
  tn_rig_free(f->rig);
  tn_skelmap_set_free(f->maps);
  free(f);
  return 0;
}

/* The puppet's ankle (the tip of IK group g's effector) in its virtual
 * world at frame k. */
static tn_vec3 foot_world(const tn_retarget_rig *rig, const tn_traj *t, int k,
                          const tn_retarget_ik_group *g, const tn_clip *src,
                          const tn_retarget_source_map *map, double root_scale) {
  tn_quat R[64];
  tn_vec3 P[64];
  for (int j = 0; j < rig->n_joints; j++) {
    const tn_retarget_joint *J = &rig->joints[j];
    tn_quat rp = J->parent >= 0 ? R[J->parent] : tn_q_identity();
    tn_vec3 pp = J->parent >= 0 ? P[J->parent] : tn_v3(0, 0, 0);
    P[j] = tn_v3_add(pp, tn_q_rotate(rp, J->offset));
    double q = J->type == TN_RT_REVOLUTE ? tn_traj_get(t, k, tn_traj_find(t, J->name)) : 0;
    R[j] = J->type == TN_RT_REVOLUTE ? tn_q_mul(rp, tn_q_axis_angle(J->axis, q)) : rp;
  }
  int tip = g->chain[g->n_chain - 1];
  tn_vec3 local = tn_v3_add(P[tip], tn_q_rotate(R[tip], g->effector));
  tn_quat hr;
  tn_vec3 hp;
  assert_int_equal(tn_retarget_ik_root(src, map, root_scale, k * t->period_s, &hr, &hp), 0);
  return tn_v3_add(tn_q_rotate(hr, local), hp);
}

typedef struct slide {
  double worst_mm, mean_mm, median_mm;
  int contacts, frames;
} slide;

static int cmp_d(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

/* Per contact (after its 50 ms landing ease), the puppet's foot's largest
 * distance from where it was when the hold began. */
static slide measure(const tn_retarget_rig *rig, const tn_traj *t,
                     const tn_retarget_ik_group *g, const unsigned char *mask,
                     const tn_clip *src, const tn_retarget_source_map *map,
                     double root_scale) {
  slide s = {0, 0, 0, 0, 0};
  int ease = (int)(0.05 / t->period_s + 0.5) + 1;
  double sum = 0;
  double *all = calloc((size_t)t->n_frames + 1, sizeof *all);
  for (int f = 0; f < t->n_frames;) {
    if (!mask[f]) {
      f++;
      continue;
    }
    int e = f;
    while (e < t->n_frames && mask[e])
      e++;
    if (e - f > ease + 2) {
      s.contacts++;
      tn_vec3 a0 = foot_world(rig, t, f + ease, g, src, map, root_scale);
      for (int k = f + ease + 1; k < e; k++) {
        double d = 1e3 * tn_v3_len(tn_v3_sub(foot_world(rig, t, k, g, src, map, root_scale), a0));
        sum += d;
        all[s.frames++] = d;
        if (d > s.worst_mm)
          s.worst_mm = d;
      }
    }
    f = e;
  }
  s.mean_mm = s.frames ? sum / s.frames : 0;
  qsort(all, (size_t)s.frames, sizeof *all, cmp_d);
  s.median_mm = s.frames ? all[s.frames / 2] : 0;
  free(all);
  return s;
}

/* Retarget one clip three ways and measure the puppet's feet during the
 * performer's contacts (the masks come from the IK run):
 *   ik_free: IK, no limiter: the hold itself;
 *   ik_lim:  IK then the limiter (what tendon plays);
 *   no_ik:   the rotation mapping alone, limited.
 * Adds to the totals of held frames and summed slides. */
typedef struct totals {
  double free_sum, lim_sum, noik_sum;
  int frames, feet;
} totals;

static void run_clip(fixture *fx, const char *rel, totals *tot) {
  char *path = tn_test_mocap_path(rel);
  if (!path) {
    fprintf(stderr, "SKIP %s: not in the shared mocap folder\n", rel);
    return;
  }
  tn_clip *c = NULL;
  tn_diag d;
  tn_diag_init(&d);
  assert_int_equal(tn_bvh_read_file(path, NULL, &c, NULL, &d), 0);
  tn_diag_free(&d);
  tn_retarget_source_map map;
  assert_true(tn_skelmap_detect_source_map(fx->maps, c->skel, &map, NULL) >= 0);
  tn_retarget_ik_group groups[TN_RT_IK_MAX_GROUPS];
  int n = tn_rig_ik_groups(fx->rig, groups, TN_RT_IK_MAX_GROUPS);
  assert_int_equal(n, 2);
  assert_true(groups[0].contacts && groups[1].contacts);
  const tn_retarget_rig *rig = tn_rig_retarget(fx->rig);
  int nf_guess = (int)(tn_clip_duration(c) * fx->rig->rate_hz) + 2;
  unsigned char *mask[2];
  tn_retarget_ik_opts io;
  tn_retarget_ik_opts_init(&io);
  for (int g = 0; g < 2; g++) {
    mask[g] = calloc((size_t)nf_guess, 1);
    io.contact_mask[g] = mask[g];
  }
  tn_traj *t[3] = {NULL, NULL, NULL};
  tn_retarget_ik_report irep[2];
  for (int k = 0; k < 3; k++) {
    tn_retarget_opts ro;
    tn_retarget_opts_init(&ro);
    ro.limits = k != 0;
    tn_retarget_report rep;
    memset(&rep, 0, sizeof rep);
    assert_int_equal(tn_retarget_run_ik(c, &map, rig, &ro, groups, k == 2 ? 0 : 2,
                                        k == 2 ? NULL : &io, &t[k], &rep,
                                        k == 2 ? NULL : &irep[k]),
                     0);
    tn_retarget_report_free(&rep);
    assert_true(t[k]->n_frames <= nf_guess);
  }
  /* What tendon plays stays within the limits: position, and velocity
   * between frames. */
  for (int j = 0; j < rig->n_joints; j++) {
    const tn_retarget_joint *J = &rig->joints[j];
    if (J->type != TN_RT_REVOLUTE)
      continue;
    int col = tn_traj_find(t[1], J->name);
    for (int k = 0; k < t[1]->n_frames; k++) {
      double q = tn_traj_get(t[1], k, col);
      assert_true(q >= J->min - 1e-12 && q <= J->max + 1e-12);
      if (k > 0)
        assert_true(fabs(q - tn_traj_get(t[1], k - 1, col)) / t[1]->period_s <=
                    J->vel_max * (1 + 1e-6));
    }
  }
  double rs = irep[1].root_scale;
  for (int g = 0; g < 2; g++) {
    slide a = measure(rig, t[0], &groups[g], mask[g], c, &map, rs);
    slide b = measure(rig, t[1], &groups[g], mask[g], c, &map, rs);
    slide e = measure(rig, t[2], &groups[g], mask[g], c, &map, rs);
    fprintf(stderr,
            "%s %s foot: %d contacts, %d held frames; foot drift median/mean/worst mm: "
            "IK %.2f/%.2f/%.1f, IK+limits %.2f/%.2f/%.1f, no IK %.2f/%.2f/%.1f\n",
            rel, g ? "right" : "left", a.contacts, a.frames, a.median_mm, a.mean_mm,
            a.worst_mm, b.median_mm, b.mean_mm, b.worst_mm, e.median_mm, e.mean_mm,
            e.worst_mm);
    if (a.frames == 0)
      continue;
    /* The hold itself is exact where the leg can reach (joint limits stop
     * it in some frames of the zombie's wide steps): half of the held frames
     * within half a millimetre. */
    assert_true(a.median_mm <= 0.5);
    tot->free_sum += a.mean_mm * a.frames;
    tot->lim_sum += b.mean_mm * b.frames;
    tot->noik_sum += e.mean_mm * e.frames;
    tot->frames += a.frames;
    tot->feet++;
  }
  for (int k = 0; k < 3; k++)
    tn_traj_free(t[k]);
  free(mask[0]);
  free(mask[1]);
  tn_clip_free(c);
  free(path);
}

static void check_totals(const totals *t, const char *what) {
  if (t->frames == 0)
    return;
  double free_mm = t->free_sum / t->frames, lim = t->lim_sum / t->frames,
         noik = t->noik_sum / t->frames;
  fprintf(stderr, "%s: %d feet, %d held frames: mean drift IK %.2f mm, IK+limits %.2f mm, "
                  "no IK %.2f mm\n",
          what, t->feet, t->frames, free_mm, lim, noik);
  /* With the limiter the servos cannot always keep up, but the feet drift
   * several times less than with the rotation mapping alone, and by a few
   * millimetres on a 40 cm robot. */
  assert_true(free_mm < 2.0);
  assert_true(lim < 10.0);
  assert_true(lim * 3 < noik);
}

static void test_walks_keep_feet_planted(void **state) {
  TN_REQUIRE_MOCAP();
  fixture *f = *state;
  totals t = {0, 0, 0, 0, 0};
  run_clip(f, "bvh11/131_01.bvh", &t);
  run_clip(f, "animated-drawings/fair1/zombie.bvh", &t);
  run_clip(f, "animated-drawings/cmu1/jumping_jacks.bvh", &t);
  check_totals(&t, "walks");
}

static void test_dances_keep_feet_planted(void **state) {
  TN_REQUIRE_MOCAP();
  fixture *f = *state;
  totals t = {0, 0, 0, 0, 0};
  run_clip(f, "creativeinquiry/05_20-mb.bvh", &t);
  run_clip(f, "animated-drawings/rokoko/jesse_dance.bvh", &t);
  run_clip(f, "creativeinquiry/94_01.bvh", &t);
  check_totals(&t, "dances");
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test_setup_teardown(test_walks_keep_feet_planted, setup, teardown),
      cmocka_unit_test_setup_teardown(test_dances_keep_feet_planted, setup, teardown),
  };
  return cmocka_run_group_tests_name("rig_ik", tests, NULL, NULL);
}
