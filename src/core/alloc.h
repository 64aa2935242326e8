/* Allocation hooks. Every allocation in libtendon goes through tn_malloc and
 * friends so that a test can replace the allocator and fail the k-th call
 * (tn_alloc_fail_after). The hooks are process-global and must be set before
 * any other thread uses the library; they are not meant to change during a
 * run. */
#ifndef TN_CORE_ALLOC_H
#define TN_CORE_ALLOC_H

#include <stddef.h>

typedef struct tn_allocator {
  void *(*malloc_fn)(void *user, size_t size);
  void *(*realloc_fn)(void *user, void *ptr, size_t size);
  void (*free_fn)(void *user, void *ptr);
  void *user;
} tn_allocator;

/* Replace the allocator; NULL restores the libc one. */
void tn_alloc_set(const tn_allocator *a);

void *tn_malloc(size_t size);
/* Zeroed array allocation; NULL (not a wrap-around) when n * size overflows. */
void *tn_calloc(size_t n, size_t size);
void *tn_realloc(void *ptr, size_t size);
/* realloc for n elements of size bytes, overflow-checked. */
void *tn_reallocarray(void *ptr, size_t n, size_t size);
void tn_free(void *ptr);
/* Duplicate a string (or its first n bytes, for tn_strndup); NULL on failure. */
char *tn_strdup(const char *s);
char *tn_strndup(const char *s, size_t n);

/* Test hook: let `after` more allocations succeed, then fail every one until
 * reset with a negative value. Counts calls to tn_malloc/tn_calloc/tn_realloc. */
void tn_alloc_fail_after(long after);
/* Number of allocation calls since the process started (for the test loop). */
unsigned long tn_alloc_count(void);

/* a * b into *out; returns 0, or TN_EOVERFLOW if it does not fit in size_t. */
int tn_mul_size(size_t a, size_t b, size_t *out);

#endif
