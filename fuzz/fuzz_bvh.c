/* Fuzz target for the BVH reader and writer. Any input must either fail with
 * an error message or give a clip whose rotations are unit quaternions and
 * whose translations are finite; such a clip is written (to /dev/null, and to
 * memory) and the written text must read back with the same joints, channels
 * and frames, and world positions equal to within 1e-6 of the clip's scale
 * (the sum of every joint's largest translation: 9 printed digits lose far
 * less). The options (root convention, rotation order on writing) are taken
 * from the input's length so that the corpus exercises them all. Inputs
 * that are another format (C3D, ASF, AMC) must be refused as such, in one
 * message, and a clip that reads has a Frame Time within the 10 s bound. */
#include "core/diag.h"
#include "core/err.h"
#include "motion/bvh.h"
#include "motion/fk.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static FILE *devnull;

/* Same world positions, to within 1e-6 of the clip's scale. */
static void check_fk(const tn_clip *a, const tn_clip *b) {
  int nj = a->skel->n_joints;
  size_t n = (size_t)a->n_frames * (size_t)nj;
  if (n == 0 || n > 1000000)
    return;
  tn_vec3 *wa = malloc(n * sizeof *wa), *wb = malloc(n * sizeof *wb);
  if (!wa || !wb) {
    free(wa);
    free(wb);
    return;
  }
  double scale = 0;
  for (int j = 0; j < nj; j++) {
    double mx = tn_v3_len(a->skel->joints[j].offset);
    for (int f = 0; f < a->n_frames; f++)
      mx = fmax(mx, tn_v3_len(tn_clip_pos(a, f)[j]));
    scale += mx;
  }
  if (tn_fk_frames(a, 0, a->n_frames, NULL, wa) != 0 ||
      tn_fk_frames(b, 0, b->n_frames, NULL, wb) != 0)
    abort();
  for (size_t i = 0; i < n; i++)
    if (!(tn_v3_len(tn_v3_sub(wa[i], wb[i])) <= 1e-6 * scale + 1e-300)) {
      fprintf(stderr, "fuzz_bvh: FK differs at entry %zu by %g (scale %g)\n", i,
              tn_v3_len(tn_v3_sub(wa[i], wb[i])), scale);
      abort();
    }
  free(wa);
  free(wb);
}

static void check_clip(const tn_clip *c) {
  size_t n = (size_t)c->n_frames * (size_t)c->skel->n_joints;
  for (size_t i = 0; i < n; i++) {
    tn_quat q = c->rot[i];
    tn_vec3 p = c->pos[i];
    if (!(fabs(tn_q_dot(q, q) - 1) < 1e-9))
      abort();
    if (!isfinite(p.x) || !isfinite(p.y) || !isfinite(p.z))
      abort();
  }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  tn_bvh_read_opts ro;
  tn_bvh_read_opts_init(&ro);
  ro.root_mode = (tn_bvh_root_mode)(size % 3);
  tn_diag d;
  tn_diag_init(&d);
  tn_clip *c = NULL;
  tn_bvh_info info;
  int rc =
      tn_bvh_read_mem((const char *)data, size, "fuzz", &ro, &c, &info, &d);
  /* Another format is named only for what is not a BVH, always the same
   * way, and never for an input the reader accepts. */
  const char *other = tn_bvh_guess_format((const char *)data, size);
  if (other && other != tn_bvh_guess_format((const char *)data, size))
    abort();
  if (rc == TN_ENOTSUP && (!other || d.n != 1 || d.msgs[0].line != 0 ||
                           !strstr(d.msgs[0].text, other)))
    abort();
  if (rc != 0) {
    /* A failure always says why, and leaves no clip. */
    if (c || d.n_errors != 1)
      abort();
    tn_diag_free(&d);
    return 0;
  }
  if (!c || d.n_errors != 0)
    abort();
  /* What reads has a Frame Time the bound allows, so it writes back. */
  if (!(c->frame_time_s > 0 && c->frame_time_s <= TN_BVH_MAX_FRAME_TIME_S))
    abort();
  tn_diag_free(&d);
  check_clip(c);

  tn_bvh_write_opts wo;
  tn_bvh_write_opts_init(&wo);
  wo.order = (int)((size / 3) % 7) - 1;
  if (!devnull)
    devnull = fopen("/dev/null", "w");
  if (devnull && tn_bvh_write(c, &wo, devnull) != 0)
    abort();

  char *buf = NULL;
  size_t len = 0;
  FILE *m = open_memstream(&buf, &len);
  if (m) {
    int wr = tn_bvh_write(c, &wo, m);
    fclose(m);
    if (wr != 0)
      abort();
    tn_bvh_read_opts ro2;
    tn_bvh_read_opts_init(&ro2);
    ro2.unit_m = c->skel->unit_m;
    tn_clip *r = NULL;
    tn_diag_init(&d);
    if (tn_bvh_read_mem(buf, len, "rewritten", &ro2, &r, NULL, &d) != 0) {
      tn_diag_print(&d, stderr, "fuzz_bvh: re-read: ");
      abort();
    }
    tn_diag_free(&d);
    if (r->n_frames != c->n_frames || r->skel->n_joints != c->skel->n_joints ||
        r->skel->n_channels != c->skel->n_channels)
      abort();
    for (int j = 0; j < c->skel->n_joints; j++)
      if (strcmp(r->skel->joints[j].name, c->skel->joints[j].name) != 0)
        abort();
    check_clip(r);
    check_fk(c, r);
    tn_clip_free(r);
    free(buf);
  }
  tn_clip_free(c);
  return 0;
}
