/* The replaceable allocator and the fail-the-k-th-allocation test hook. The
 * counters are plain globals: tests that use the hook are single-threaded. */
#include "core/alloc.h"

#include "core/err.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static void *libc_malloc(void *user, size_t size) {
  (void)user;
  return malloc(size);
}
static void *libc_realloc(void *user, void *ptr, size_t size) {
  (void)user;
  return realloc(ptr, size);
}
static void libc_free(void *user, void *ptr) {
  (void)user;
  free(ptr);
}

static tn_allocator current = {libc_malloc, libc_realloc, libc_free, NULL};
static long fail_after = -1;
static unsigned long n_calls;

void tn_alloc_set(const tn_allocator *a) {
  if (a)
    current = *a;
  else
    current = (tn_allocator){libc_malloc, libc_realloc, libc_free, NULL};
}

void tn_alloc_fail_after(long after) { fail_after = after; }

unsigned long tn_alloc_count(void) { return n_calls; }

/* True when the test hook says this allocation must fail. */
static int injected_failure(void) {
  n_calls++;
  if (fail_after < 0)
    return 0;
  if (fail_after == 0)
    return 1;
  fail_after--;
  return 0;
}

void *tn_malloc(size_t size) {
  if (injected_failure())
    return NULL;
  return current.malloc_fn(current.user, size ? size : 1);
}

void *tn_calloc(size_t n, size_t size) {
  size_t total;
  if (tn_mul_size(n, size, &total) != 0)
    return NULL;
  void *p = tn_malloc(total);
  if (p)
    memset(p, 0, total);
  return p;
}

void *tn_realloc(void *ptr, size_t size) {
  if (injected_failure())
    return NULL;
  return current.realloc_fn(current.user, ptr, size ? size : 1);
}

void *tn_reallocarray(void *ptr, size_t n, size_t size) {
  size_t total;
  if (tn_mul_size(n, size, &total) != 0)
    return NULL;
  return tn_realloc(ptr, total);
}

void tn_free(void *ptr) {
  if (ptr)
    current.free_fn(current.user, ptr);
}

char *tn_strndup(const char *s, size_t n) {
  size_t len = strnlen(s, n);
  char *d = tn_malloc(len + 1);
  if (!d)
    return NULL;
  memcpy(d, s, len);
  d[len] = '\0';
  return d;
}

char *tn_strdup(const char *s) {
  size_t len = strlen(s);
  char *d = tn_malloc(len + 1);
  if (d)
    memcpy(d, s, len + 1);
  return d;
}

int tn_mul_size(size_t a, size_t b, size_t *out) {
  if (a != 0 && b > SIZE_MAX / a)
    return TN_EOVERFLOW;
  *out = a * b;
  return 0;
}
