/* Shared helpers for the cmocka suites: where the shared mocap lives, running
 * the tendon binary, temporary folders. Tests that need the shared mocap call
 * TN_REQUIRE_MOCAP(), which skips visibly (cmocka prints SKIPPED, and a line on
 * stderr says why) when the folder is absent, so a bare clone still passes. */
#ifndef TN_TESTUTIL_H
#define TN_TESTUTIL_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

/* The shared mocap folder ($TN_MOCAP_DIR, else the configured default), or
 * NULL when it does not exist. */
const char *tn_test_mocap_dir(void);
/* Path of a file under the mocap folder (static buffer per call site is not
 * used: returns a malloc'ed string the caller frees), NULL if absent. */
char *tn_test_mocap_path(const char *rel);
/* All *.bvh files under the mocap folder, sorted, NULL-terminated; *n gets the
 * count. Free with tn_test_free_list. NULL when the folder is absent. */
char **tn_test_list_files(const char *ext, int *n);
void tn_test_free_list(char **list);

#define TN_REQUIRE_MOCAP()                                                     \
  do {                                                                         \
    if (!tn_test_mocap_dir()) {                                                \
      fprintf(stderr, "SKIP %s: shared mocap folder not found (set "           \
                      "TN_MOCAP_DIR)\n", __func__);                            \
      skip();                                                                  \
    }                                                                          \
  } while (0)

/* The source and build folders of this checkout. */
const char *tn_test_source_dir(void);
const char *tn_test_binary_dir(void);

/* Run a program with argv (argv[0] is the path), feeding `in` (may be NULL)
 * on stdin, capturing stdout and stderr into malloc'ed NUL-terminated strings
 * (either pointer may be NULL to discard). Returns the exit status, or
 * 128+signal when killed, or -1 when it could not start. Kills it after
 * timeout_s seconds. */
int tn_test_run(char *const argv[], const char *in, char **out, char **err,
                double timeout_s);
/* Path of the tendon binary under test ($TN_TENDON overrides). */
const char *tn_test_tendon_bin(void);
/* Convenience for the tendon binary: tn_test_tendon(&out, &err, "info", x, NULL). */
int tn_test_tendon(char **out, char **err, ...);

/* A fresh temporary folder (malloc'ed path); removed by tn_test_rmdir. */
char *tn_test_tmpdir(void);
void tn_test_rmdir(const char *dir);
/* Write a whole file; 0 or -1. */
int tn_test_write_file(const char *path, const void *data, size_t len);
/* Read a whole file (malloc'ed, NUL-terminated), or NULL. */
char *tn_test_read_file(const char *path, size_t *len);

/* Deterministic xorshift random numbers for property tests. */
typedef struct tn_test_rng {
  uint64_t s;
} tn_test_rng;
void tn_test_rng_seed(tn_test_rng *r, uint64_t seed);
uint64_t tn_test_rng_u64(tn_test_rng *r);
/* Uniform in [lo, hi). */
double tn_test_rng_uniform(tn_test_rng *r, double lo, double hi);

#endif
