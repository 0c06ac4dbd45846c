/* Leak and memory-error harness for the plant FMU, linked with its sources directly.
 *
 * Usage: leak_harness CYCLES
 *
 * Each cycle instantiates, initializes, steps (with mode switches and a growing delay
 * buffer), takes, serializes, deserializes, restores and frees FMU states, leaves one
 * state for FreeInstance to release, walks error paths (bad step, bad parameters,
 * corrupted blob, wrong GUID), terminates and frees.  Then every allocation of a short
 * run fails in turn (NULL or Error, never a crash or a leak).  Memory comes from counting
 * callbacks; the harness fails if any block is left or any call returns an unexpected
 * status.  Run it under valgrind or build it with -fsanitize=address,undefined
 * (tests/fmu/leak_check.py does both).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../support/fmi2_leak.h"
#include "config.h"

static void set_real(fmi2Component c, fmi2ValueReference vr, double v)
{
    EXPECT(fmi2SetReal(c, &vr, 1, &v), fmi2OK);
}

static void initialize(fmi2Component c, double D)
{
    fmi2ValueReference vr = VR_A;
    double a = -0.5;
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    set_real(c, VR_D, D);
    EXPECT(fmi2SetReal(c, &vr, 1, &a), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
}

static void run(fmi2Component c, int steps, double h, int offset)
{
    for (int k = offset; k < offset + steps; ++k) {
        fmi2ValueReference vs = VR_SIGMA;
        fmi2Integer sigma = 1 + (k / 7) % PLANT_P;
        set_real(c, VR_U, (double)(k % 5) - 2.0);
        EXPECT(fmi2SetInteger(c, &vs, 1, &sigma), fmi2OK);
        EXPECT(fmi2DoStep(c, k * h, h, fmi2True), fmi2OK);
    }
}

static void states(fmi2Component c, int cycle)
{
    fmi2FMUstate s = NULL, t = NULL, forgotten = NULL;
    size_t size = 0;
    fmi2Byte *blob;

    EXPECT(fmi2GetFMUstate(c, &s), fmi2OK);
    EXPECT(fmi2GetFMUstate(c, &s), fmi2OK);                 /* reuse */
    EXPECT(fmi2SerializedFMUstateSize(c, s, &size), fmi2OK);
    blob = (fmi2Byte *)malloc(size);
    EXPECT(fmi2SerializeFMUstate(c, s, blob, size), fmi2OK);
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &t), fmi2OK);
    EXPECT(fmi2SetFMUstate(c, t), fmi2OK);
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &t), fmi2OK);   /* reuse */
    if (cycle % 3 == 0) EXPECT(fmi2GetFMUstate(c, &forgotten), fmi2OK);  /* FreeInstance frees */
    blob[size / 2] ^= 0x11;
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &t), fmi2Error);
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size / 3, &t), fmi2Error);
    EXPECT(fmi2SetFMUstate(c, s), fmi2OK);                  /* recovers from the error */
    EXPECT(fmi2FreeFMUstate(c, &s), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &t), fmi2OK);
    EXPECT(fmi2FreeFMUstate(c, &t), fmi2OK);                /* NULL: no-op */
    free(blob);
}

static void error_paths(fmi2Component c)
{
    fmi2ValueReference vr = VR_D;
    double bad = -1.0;
    const fmi2String cats[] = {"logEvents", "noSuchCategory"};

    EXPECT(fmi2DoStep(c, 123.0, 0.1, fmi2True), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2SetReal(c, &vr, 1, &bad), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    EXPECT(fmi2SetDebugLogging(c, fmi2True, 2, cats), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    initialize(c, 0.05);
    {   /* buffer cap exceeded mid-run */
        fmi2ValueReference vb = VR_MAX_BUFFER_SAMPLES;
        fmi2Integer cap = 8;
        fmi2Status s = fmi2OK;
        EXPECT(fmi2Reset(c), fmi2OK);
        EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
        EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
        EXPECT(fmi2SetInteger(c, &vb, 1, &cap), fmi2OK);
        EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
        for (int k = 0; k < 40 && s == fmi2OK; ++k) s = fmi2DoStep(c, k * 0.01, 0.01, fmi2True);
        EXPECT(s, fmi2Error);
    }
    EXPECT(fmi2Reset(c), fmi2OK);
}

/* Every allocation in turn fails once: the calls may return NULL or Error, but nothing
 * may crash or leak. */
static void allocation_failures(const fmi2CallbackFunctions *cb)
{
    for (long k = 0; k < 60; ++k) {
        fmi2Component c;
        fmi2ValueReference vr = VR_D;
        double D = 0.05;
        n_calls = 0;
        fail_at = k;
        c = fmi2Instantiate("alloc", fmi2CoSimulation, PLANT_GUID, "", cb, fmi2False, fmi2False);
        if (c == NULL) continue;
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
        fmi2SetReal(c, &vr, 1, &D);
        fmi2ExitInitializationMode(c);
        for (int i = 0; i < 100; ++i)
            if (fmi2DoStep(c, i * 1e-3, 1e-3, fmi2True) != fmi2OK) break;
        try_state_round_trip(c, k % 2);
        fmi2FreeInstance(c);
    }
    fail_at = -1;
}

int main(int argc, char **argv)
{
    int cycles = argc > 1 ? atoi(argv[1]) : 1000;

    for (int cycle = 0; cycle < cycles; ++cycle) {
        fmi2Component c = fmi2Instantiate("leak", fmi2CoSimulation, PLANT_GUID, "",
                                          &counting_callbacks, fmi2False,
                                          cycle % 2 ? fmi2True : fmi2False);
        if (fmi2Instantiate("bad", fmi2CoSimulation, "{wrong}", "", &counting_callbacks,
                            fmi2False, fmi2False) != NULL) n_failures++;
        if (c == NULL) { n_failures++; continue; }
        initialize(c, 0.05 + 0.013 * (cycle % 7));            /* D / h not an integer */
        run(c, 60, 1e-3 * (1 + cycle % 3), 0);
        states(c, cycle);
        run(c, 10, 1e-3 * (1 + cycle % 3), 60);
        if (cycle % 10 == 0) error_paths(c);
        else EXPECT(fmi2Terminate(c), fmi2OK);
        fmi2FreeInstance(c);
    }
    fmi2FreeInstance(NULL);
    allocation_failures(&counting_callbacks);
    return leak_report("", cycles);
}
