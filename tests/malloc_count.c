/* malloc_count.c - tests/test_c_engine.py preloads this (LD_PRELOAD) to count the allocations of
 * the C engine's call: malloc, calloc, realloc and free are counted while pfc_count_on(1) is set
 * (the test sets it around pfc_engine_run and clears it while the Python callback of an extension
 * runs) and passed on to glibc. */
#include <stddef.h>

extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void __libc_free(void *);

static long count;
static int on;

void pfc_count_on(int v) { on = v; }
long pfc_count(void) { return count; }
void *malloc(size_t n) {
  count += on;
  return __libc_malloc(n);
}
void *calloc(size_t n, size_t m) {
  count += on;
  return __libc_calloc(n, m);
}
void *realloc(void *p, size_t n) {
  count += on;
  return __libc_realloc(p, n);
}
void free(void *p) {
  count += on && p;
  __libc_free(p);
}
