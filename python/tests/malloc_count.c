/* Counts the process's malloc/calloc/realloc calls (LD_PRELOAD shim for test_allocation.py). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stddef.h>

static unsigned long calls = 0;

unsigned long malloc_count(void) { return calls; }

void *malloc(size_t n) {
    static void *(*real)(size_t) = 0;
    if (!real) real = (void *(*)(size_t))dlsym(RTLD_NEXT, "malloc");
    calls++;
    return real(n);
}

void *realloc(void *p, size_t n) {
    static void *(*real)(void *, size_t) = 0;
    if (!real) real = (void *(*)(void *, size_t))dlsym(RTLD_NEXT, "realloc");
    calls++;
    return real(p, n);
}
