/* The counting allocator of the C leak harnesses (tests/fmu, tests/controller_fmu,
 * tests/controller_core): every block is counted (n_alloc, n_free, which must balance at
 * the end), and with fail_at >= 0 the fail_at-th call since n_calls was last set to 0
 * returns NULL, so that a harness can fail each allocation in turn. */
#ifndef SWD_TEST_LEAK_H
#define SWD_TEST_LEAK_H

#include <stdlib.h>

static long n_alloc, n_free, n_calls, fail_at = -1;

/* calloc, counted; NULL at the fail_at-th call (an allocation failure). */
static void *counting_calloc(size_t nobj, size_t size)
{
    void *p;
    if (n_calls++ == fail_at) return NULL;
    p = calloc(nobj, size);
    if (p != NULL) n_alloc++;
    return p;
}

static void counting_free(void *p)
{
    if (p != NULL) n_free++;
    free(p);
}

#endif
