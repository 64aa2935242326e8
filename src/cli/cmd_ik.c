/* `tendon ik`: solve one of a rig's IK groups for a list of targets, one
 * solve per row, warm-started from the previous row, with any of the
 * solvers; for trying solvers and tolerances on a real rig before a show. It
 * does not retarget (that is `tendon retarget`, which uses the same groups). */
#include "cli/cli.h"

#include "core/clock.h"
#include "core/err.h"
#include "motion/ik.h"
#include "rig/rig.h"
#include "rig/rig_ik.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static void usage(FILE *f) {
  fprintf(f,
          "usage: tendon ik --rig FILE --chain NAME --targets T.csv\n"
          "                 [--solver analytic|ccd|jt|pinv|dls|gd|fabrik]\n"
          "                 [--tol-mm X] [--max-iter N] [-o OUT.csv]\n"
          "\n"
          "Solves the rig's IK group NAME (its target bone, e.g. l_hand, or its\n"
          "tip joint) for every row of T.csv: x,y,z[,qw,qx,qy,qz] in metres in the\n"
          "chain's base frame (the frame of the first chain joint's parent). Rows\n"
          "with a quaternion ask for orientation too (analytic and fabrik solve\n"
          "their position only and report the orientation error left). Each\n"
          "solve starts from the\n"
          "previous answer (the first from the rest pose). Output CSV: the chain's\n"
          "joint angles in degrees, then err_pos_m,err_rot_rad,iterations,ok.\n"
          "A summary (success rate, mean and median microseconds per solve) goes to\n"
          "stderr. Default solver dls, tolerance 0.01 mm.\n");
}

typedef struct target {
  double v[7];
  int n; /* 3 or 7 */
} target;

/* Parse the targets file. Returns the count, or -1 with diagnostics. */
static int read_targets(const char *path, target **out, tn_diag *d) {
  FILE *f = !strcmp(path, "-") ? stdin : fopen(path, "r");
  if (!f) {
    tn_diag_error(d, path, 0, 0, "cannot open: %s", strerror(errno));
    return -1;
  }
  /* /dev/zero reads as endless blank lines: devices are refused, as the BVH
   * reader refuses them (a terminal on stdin is fine). */
  struct stat st;
  if (fstat(fileno(f), &st) == 0 &&
      (S_ISDIR(st.st_mode) || S_ISBLK(st.st_mode) ||
       (S_ISCHR(st.st_mode) && !(f == stdin && isatty(fileno(f)))))) {
    tn_diag_error(d, path, 0, 0,
                  "is a device or a folder, not a file: targets must come "
                  "from a regular file, a pipe or '-'");
    if (f != stdin)
      fclose(f);
    return -1;
  }
  target *t = NULL;
  int n = 0, cap = 0, line = 0, seen_content = 0;
  char buf[1024];
  while (fgets(buf, sizeof buf, f)) {
    line++;
    char *p = buf;
    while (*p == ' ' || *p == '\t')
      p++;
    if (*p == '\n' || *p == '\r' || *p == '\0' || *p == '#')
      continue;
    if (!seen_content++) {
      /* A first line whose first field is not a number is a header; "nan"
       * and "inf" parse as numbers and are rejected below. */
      char *end;
      strtod(p, &end);
      if (end == p && isalpha((unsigned char)*p))
        continue;
    }
    target tg = {{0}, 0};
    for (;;) {
      char *end;
      errno = 0;
      double v = strtod(p, &end);
      if (end == p || errno == ERANGE || !isfinite(v)) {
        tn_diag_error(d, path, line, (int)(p - buf) + 1, "expected a number");
        goto fail;
      }
      if (tg.n == 7) {
        tn_diag_error(d, path, line, (int)(p - buf) + 1,
                      "expected 3 or 7 values (x,y,z[,qw,qx,qy,qz])");
        goto fail;
      }
      tg.v[tg.n++] = v;
      p = end;
      while (*p == ' ' || *p == '\t')
        p++;
      if (*p == ',') {
        p++;
        continue;
      }
      if (*p == '\n' || *p == '\r' || *p == '\0')
        break;
      tn_diag_error(d, path, line, (int)(p - buf) + 1, "expected ',' or end of line");
      goto fail;
    }
    if (tg.n != 3 && tg.n != 7) {
      tn_diag_error(d, path, line, 1, "expected 3 or 7 values, found %d", tg.n);
      goto fail;
    }
    if (tg.n == 7) {
      double nq = sqrt(tg.v[3] * tg.v[3] + tg.v[4] * tg.v[4] + tg.v[5] * tg.v[5] +
                       tg.v[6] * tg.v[6]);
      if (!(nq > 1e-9)) {
        tn_diag_error(d, path, line, 1, "orientation quaternion is zero");
        goto fail;
      }
      for (int i = 3; i < 7; i++)
        tg.v[i] /= nq;
    }
    if (n == cap) {
      cap = cap ? cap * 2 : 64;
      if (cap > 10000000) {
        tn_diag_error(d, path, line, 1, "too many targets (limit 10000000)");
        goto fail;
      }
      target *nt = realloc(t, sizeof *t * (size_t)cap);
      if (!nt) {
        tn_diag_error(d, path, line, 1, "out of memory");
        goto fail;
      }
      t = nt;
    }
    t[n++] = tg;
  }
  if (f != stdin)
    fclose(f);
  if (n == 0) {
    tn_diag_error(d, path, line, 0, "no targets");
    free(t);
    return -1;
  }
  *out = t;
  return n;
fail:
  if (f != stdin)
    fclose(f);
  free(t);
  return -1;
}

static int cmp_double(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}

int tn_cmd_ik(int argc, char **argv) {
  const char *rig_path = NULL, *chain_name = NULL, *targets_path = NULL;
  const char *solver_s = "dls", *tol_s = NULL, *out_path = NULL, *iter_s = NULL;
  for (int i = 1; i < argc; i++) {
    const char *v;
    int r;
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage(stdout);
      return TN_EXIT_OK;
    }
    if ((r = tn_cli_opt(argc, argv, &i, "--rig", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      rig_path = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--chain", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      chain_name = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--targets", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      targets_path = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--solver", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      solver_s = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--tol-mm", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      tol_s = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "--max-iter", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      iter_s = v;
    } else if ((r = tn_cli_opt(argc, argv, &i, "-o", &v)) != 0) {
      if (r < 0)
        return TN_EXIT_USAGE;
      out_path = v;
    } else {
      return tn_cli_usage_error("ik", "unexpected argument '%s'", argv[i]);
    }
  }
  if (!rig_path || !chain_name || !targets_path)
    return tn_cli_usage_error("ik", "--rig, --chain and --targets are required");
  int solver = tn_ik_solver_parse(solver_s);
  if (solver < 0)
    return tn_cli_usage_error("ik", "unknown solver '%s' (analytic, ccd, jt, "
                                    "pinv, dls, gd, fabrik)", solver_s);
  double tol_mm = 0.01;
  if (tol_s && (tn_cli_parse_double(tol_s, &tol_mm) != 0 || !(tol_mm > 0)))
    return tn_cli_usage_error("ik", "--tol-mm needs a positive number");
  long max_iter = 0;
  if (iter_s && tn_cli_parse_int(iter_s, 1, 1000000, &max_iter) != 0)
    return tn_cli_usage_error("ik", "--max-iter needs a count from 1 to 1000000");

  /* The output first: a bad -o fails before any work. */
  tn_cli_out out;
  if (tn_cli_out_open(&out, out_path) != 0)
    return TN_EXIT_FAIL;
  tn_diag d;
  tn_diag_init(&d);
  tn_rig *rig = NULL;
  int rc = tn_rig_load_file(rig_path, &d, &rig);
  if (rc != 0) {
    tn_cli_print_diag(&d);
    tn_diag_free(&d);
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  int g = tn_rig_ik_find(rig, chain_name);
  if (g < 0) {
    fprintf(stderr, "tendon: %s has no IK group '%s'", rig_path, chain_name);
    for (int k = 0; k < rig->n_ik; k++)
      fprintf(stderr, "%s%s", k ? ", " : " (it has: ", tn_rig_ik_name(rig, k));
    fprintf(stderr, "%s\n", rig->n_ik ? ")" : "");
    tn_rig_free(rig);
    tn_diag_free(&d);
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  tn_ik_joint joints[TN_RIG_MAX_IK_CHAIN];
  tn_ik_chain chain;
  int nj = tn_rig_ik_chain(rig, g, joints, &chain);
  target *t = NULL;
  int nt = nj > 0 ? read_targets(targets_path, &t, &d) : -1;
  if (nj < 0 || nt < 0) {
    tn_cli_print_diag(&d);
    tn_diag_free(&d);
    tn_rig_free(rig);
    tn_cli_out_abort(&out);
    return TN_EXIT_FAIL;
  }
  tn_ik_work *w = NULL;
  if (tn_ik_work_new(&chain, &w) != 0) {
    tn_rig_free(rig);
    free(t);
    tn_diag_free(&d);
    tn_cli_out_abort(&out);
    return tn_cli_fail("IK group '%s' is not a valid chain", chain_name);
  }
  FILE *f = out.f;
  const tn_rig_ik *grp = &rig->ik[g];
  for (int i = 0; i < nj; i++)
    fprintf(f, "%s,", rig->joints[grp->chain[i]].name);
  fprintf(f, "err_pos_m,err_rot_rad,iterations,ok\n");
  double q[TN_RIG_MAX_IK_CHAIN];
  for (int i = 0; i < nj; i++)
    q[i] = rig->joints[grp->chain[i]].rest_rad;
  double *us = malloc(sizeof *us * (size_t)nt);
  int ok = 0, failed_run = 0, warned_rot = 0;
  for (int k = 0; k < nt && us; k++) {
    tn_ik_effector e = {nj - 1, grp->effector,
                        tn_v3(t[k].v[0], t[k].v[1], t[k].v[2]),
                        tn_q(t[k].v[3], t[k].v[4], t[k].v[5], t[k].v[6]),
                        t[k].n == 7, 1};
    tn_ik_opts o;
    tn_ik_opts_init(&o, (tn_ik_solver)solver);
    o.tol_pos_m = tol_mm * 1e-3;
    o.tol_rot_rad = 1e-4;
    if (max_iter)
      o.max_iter = (int)max_iter;
    if (e.use_rot && (solver == TN_IK_ANALYTIC || solver == TN_IK_FABRIK)) {
      /* These two solve positions only: solve the row's position, and report
       * the orientation error it leaves, rather than refuse the file. */
      if (!warned_rot++)
        fprintf(stderr, "tendon: ik: solver %s takes position targets only; rows "
                        "with a quaternion are solved for position (their "
                        "err_rot_rad is what remains, ok counts position)\n",
                solver_s);
      e.use_rot = 0;
    }
    tn_ik_result res;
    tn_ns t0 = tn_clock_now();
    rc = tn_ik_solve(&chain, w, &e, 1, &o, q, &res);
    us[k] = (double)(tn_clock_now() - t0) * 1e-3;
    if (rc == 0 && t[k].n == 7 && !e.use_rot) {
      tn_quat R[TN_RIG_MAX_IK_CHAIN];
      tn_ik_fk(&chain, q, R, NULL);
      res.err_rot_rad = tn_q_angle_between(R[nj - 1], e.target_rot);
    }
    if (rc != 0) {
      tn_cli_fail("solver %s cannot solve IK group '%s': %s", solver_s,
                  chain_name, tn_strerror(rc));
      failed_run = 1;
      break;
    }
    for (int i = 0; i < nj; i++)
      fprintf(f, "%.6f,", q[i] / TN_DEG);
    fprintf(f, "%.3e,%.3e,%d,%d\n", res.err_pos_m,
            t[k].n == 7 ? res.err_rot_rad : 0.0, res.iterations, res.ok);
    ok += res.ok;
    /* A full disk or a closed reader stops the solving too. */
    if (tn_cli_out_check(&out) != 0) {
      failed_run = 1;
      break;
    }
  }
  if (!us) {
    tn_cli_fail("out of memory");
    failed_run = 1;
  }
  int close_rc = TN_EXIT_FAIL;
  if (failed_run)
    tn_cli_out_abort(&out);
  else
    close_rc = tn_cli_out_commit(&out);
  if (!failed_run && us && close_rc == TN_EXIT_OK) {
    double sum = 0;
    for (int k = 0; k < nt; k++)
      sum += us[k];
    qsort(us, (size_t)nt, sizeof *us, cmp_double);
    fprintf(stderr,
            "tendon: ik %s (%d joints, %s): %d/%d solved (%.1f %%), mean %.1f us, "
            "median %.1f us per solve\n",
            chain_name, nj, solver_s, ok, nt, 100.0 * ok / nt, sum / nt,
            us[nt / 2]);
  }
  free(us);
  free(t);
  tn_ik_work_free(w);
  tn_rig_free(rig);
  tn_diag_free(&d);
  return failed_run || close_rc != TN_EXIT_OK ? TN_EXIT_FAIL : TN_EXIT_OK;
}
