/* The set-up the FMI 2 leak harnesses share (tests/fmu/leak_harness.c,
 * tests/controller_fmu/leak_harness.c): the counting allocator of leak.h as the FMU's
 * memory callbacks, a logger that only counts, EXPECT on statuses, the FMU-state round
 * trip of the allocation-failure runs and the final balance. */
#ifndef SWD_TEST_FMI2_LEAK_H
#define SWD_TEST_FMI2_LEAK_H

#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"
#include "leak.h"

static long n_messages, n_failures;

static void quiet_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)status; (void)category; (void)message;
    n_messages++;
}

/* The callbacks every harness instance gets: counted memory, the quiet logger. */
static const fmi2CallbackFunctions counting_callbacks = {quiet_logger, counting_calloc,
                                                         counting_free, NULL, NULL};

#define EXPECT(call, want) do { fmi2Status s_ = (call); if (s_ != (want)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d\n", __LINE__, #call, (int)s_, \
            (int)(want)); n_failures++; } } while (0)

/* After an allocation failed somewhere: take, serialize, deserialize and restore a state,
 * each only if the one before succeeded (nothing may crash or leak).  With free_state the
 * taken state is freed, else it is left for FreeInstance. */
static void try_state_round_trip(fmi2Component c, int free_state)
{
    fmi2FMUstate s = NULL, t = NULL;
    size_t size = 0;
    if (fmi2GetFMUstate(c, &s) == fmi2OK && fmi2SerializedFMUstateSize(c, s, &size) == fmi2OK) {
        fmi2Byte *blob = (fmi2Byte *)malloc(size);
        if (fmi2SerializeFMUstate(c, s, blob, size) == fmi2OK
            && fmi2DeSerializeFMUstate(c, blob, size, &t) == fmi2OK)
            fmi2SetFMUstate(c, t);
        free(blob);
    }
    if (free_state) fmi2FreeFMUstate(c, &s);
}

/* Prints "<label>cycles N allocs A frees F messages M failures X"; the exit code: 2 if a
 * block was not freed, 1 if a call returned an unexpected status, else 0. */
static int leak_report(const char *label, int cycles)
{
    printf("%scycles %d allocs %ld frees %ld messages %ld failures %ld\n", label, cycles,
           n_alloc, n_free, n_messages, n_failures);
    if (n_alloc != n_free) {
        fprintf(stderr, "leak: %ld blocks not freed\n", n_alloc - n_free);
        return 2;
    }
    return n_failures ? 1 : 0;
}

#endif
