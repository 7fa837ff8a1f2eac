/* Allocation counter for the no-allocation-after-init tests.
 * Normal builds interpose malloc and friends process-wide (the executable's definitions win
 * over libc's for every shared library too) and forward to glibc's __libc_* entry points.
 * Sanitizer builds cannot interpose (ASan owns malloc), so they use its allocation hooks. */
#define _GNU_SOURCE
#include <stddef.h>
#include <stdatomic.h>
#include "testlib.h"

static atomic_long n_alloc;
static atomic_int counting;

static void note(void) {
  if (atomic_load_explicit(&counting, memory_order_relaxed)) atomic_fetch_add(&n_alloc, 1);
}

void alloc_count_begin(void) {
  atomic_store(&n_alloc, 0);
  atomic_store(&counting, 1);
}
long alloc_count_end(void) {
  atomic_store(&counting, 0);
  return atomic_load(&n_alloc);
}

#ifdef GAIT_SAN
/* declared here: GCC 12 ships the runtime (libasan) but not this header */
int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void *, size_t),
                                              void (*free_hook)(const volatile void *));
static void on_malloc(const volatile void *p, size_t n) { (void)p; (void)n; note(); }
static void on_free(const volatile void *p) { (void)p; }
__attribute__((constructor)) static void install_hooks(void) {
  __sanitizer_install_malloc_and_free_hooks(on_malloc, on_free);
}
#else
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
extern void __libc_free(void *);

void *malloc(size_t n) { note(); return __libc_malloc(n); }
void *calloc(size_t a, size_t b) { note(); return __libc_calloc(a, b); }
void *realloc(void *p, size_t n) { note(); return __libc_realloc(p, n); }
void free(void *p) { __libc_free(p); }
void *aligned_alloc(size_t al, size_t n) { note(); return __libc_memalign(al, n); }
void *memalign(size_t al, size_t n) { note(); return __libc_memalign(al, n); }
int posix_memalign(void **out, size_t al, size_t n) {
  note();
  void *p = __libc_memalign(al, n);
  if (!p) return 12; /* ENOMEM */
  *out = p;
  return 0;
}
#endif
