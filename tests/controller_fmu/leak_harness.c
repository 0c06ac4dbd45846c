/* Leak and memory-error harness for the controller FMU (U2 law), linked with the sources
 * of the FMU (its sources/ folder, config.h included).
 *
 * Usage: leak_harness CYCLES
 *
 * Each cycle instantiates, initializes (the core builds its tables), steps with inputs
 * set, u read (a tentative sample), an input changed again (the undo) and u read again,
 * takes, serializes, deserializes, restores and frees FMU states, leaves one state for
 * FreeInstance, walks error paths (a step of 2 h, a bad parameter, a damaged blob, a
 * wrong GUID), terminates and frees.  Then every allocation of a short run fails in turn
 * (NULL or Error, never a crash or a leak).  Memory comes from counting callbacks; the
 * harness fails if any block is left or any call returns an unexpected status.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../support/fmi2_leak.h"
#include "config.h"

static double h_of(fmi2Component c)
{
    fmi2ValueReference vr = VR_H;
    double h = 0.0;
    EXPECT(fmi2GetReal(c, &vr, 1, &h), fmi2OK);
    return h;
}

static void initialize(fmi2Component c)
{
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2OK);
}

static void step(fmi2Component c, int k, double h, int undo)
{
    fmi2ValueReference vx[CTRL_FMU_N], vu[CTRL_FMU_M], vs = VR_SIGMA;
    double x[CTRL_FMU_N], u[CTRL_FMU_M];
    fmi2Integer sigma = 1 + (k / 7) % CTRL_FMU_P;
    for (int i = 0; i < CTRL_FMU_N; ++i) {
        vx[i] = VR_X + (unsigned)i;
        x[i] = 0.1 * (double)((k + i) % 5) - 0.2;
    }
    for (int j = 0; j < CTRL_FMU_M; ++j) vu[j] = VR_U + (unsigned)j;
    EXPECT(fmi2SetReal(c, vx, CTRL_FMU_N, x), fmi2OK);
    EXPECT(fmi2SetInteger(c, &vs, 1, &sigma), fmi2OK);
    EXPECT(fmi2GetReal(c, vu, CTRL_FMU_M, u), fmi2OK);
    if (undo) {
        x[0] += 1.0;
        EXPECT(fmi2SetReal(c, vx, CTRL_FMU_N, x), fmi2OK);
        EXPECT(fmi2GetReal(c, vu, CTRL_FMU_M, u), fmi2OK);
    }
    EXPECT(fmi2DoStep(c, k * h, h, fmi2True), fmi2OK);
}

static void states(fmi2Component c, int cycle, double h)
{
    fmi2FMUstate s = NULL, t = NULL;
    size_t size = 0;
    fmi2Byte *blob;
    EXPECT(fmi2GetFMUstate(c, &s), fmi2OK);
    step(c, 40, h, 1);
    EXPECT(fmi2GetFMUstate(c, &s), fmi2OK);        /* overwrite in place */
    EXPECT(fmi2SerializedFMUstateSize(c, s, &size), fmi2OK);
    blob = (fmi2Byte *)malloc(size);
    EXPECT(fmi2SerializeFMUstate(c, s, blob, size), fmi2OK);
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &t), fmi2OK);
    EXPECT(fmi2SetFMUstate(c, t), fmi2OK);
    free(blob);
    EXPECT(fmi2FreeFMUstate(c, &s), fmi2OK);
    if (cycle % 2) EXPECT(fmi2FreeFMUstate(c, &t), fmi2OK);     /* else left to FreeInstance */
}

static void error_paths(fmi2Component c, double h)
{
    fmi2ValueReference vr = VR_H;
    double bad = -1.0;
    fmi2FMUstate s = NULL, t = NULL;
    size_t size = 0;
    fmi2Byte *blob;
    EXPECT(fmi2GetFMUstate(c, &s), fmi2OK);
    EXPECT(fmi2SerializedFMUstateSize(c, s, &size), fmi2OK);
    blob = (fmi2Byte *)malloc(size);
    EXPECT(fmi2SerializeFMUstate(c, s, blob, size), fmi2OK);
    blob[size / 2] ^= 0x10;                           /* damaged: refused */
    EXPECT(fmi2DeSerializeFMUstate(c, blob, size, &t), fmi2Error);
    free(blob);
    EXPECT(fmi2Reset(c), fmi2OK);
    initialize(c);
    EXPECT(fmi2DoStep(c, 0.0, 2 * h, fmi2True), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
    EXPECT(fmi2SetReal(c, &vr, 1, &bad), fmi2OK);
    EXPECT(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
    EXPECT(fmi2EnterInitializationMode(c), fmi2OK);
    EXPECT(fmi2ExitInitializationMode(c), fmi2Error);
    EXPECT(fmi2Reset(c), fmi2OK);
}

static void allocation_failures(const fmi2CallbackFunctions *cb)
{
    for (long k = 0; k < 80; ++k) {
        fmi2Component c;
        n_calls = 0;
        fail_at = k;
        c = fmi2Instantiate("alloc", fmi2CoSimulation, MODEL_GUID, "", cb, fmi2False, fmi2False);
        if (c == NULL) continue;
        fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        fmi2EnterInitializationMode(c);
        if (fmi2ExitInitializationMode(c) == fmi2OK) {
            double h = 0.0;
            fmi2ValueReference vr = VR_H, vu = VR_U;
            double u;
            fmi2GetReal(c, &vr, 1, &h);
            for (int i = 0; i < 20; ++i) {
                if (fmi2GetReal(c, &vu, 1, &u) != fmi2OK) break;
                if (fmi2DoStep(c, i * h, h, fmi2True) != fmi2OK) break;
            }
        }
        try_state_round_trip(c, k % 2);
        fmi2FreeInstance(c);
    }
    fail_at = -1;
}

int main(int argc, char **argv)
{
    int cycles = argc > 1 ? atoi(argv[1]) : 1000;

    for (int cycle = 0; cycle < cycles; ++cycle) {
        fmi2Component c = fmi2Instantiate("leak", fmi2CoSimulation, MODEL_GUID, "",
                                          &counting_callbacks, fmi2False,
                                          cycle % 2 ? fmi2True : fmi2False);
        double h;
        if (fmi2Instantiate("bad", fmi2CoSimulation, "{wrong}", "", &counting_callbacks,
                            fmi2False, fmi2False) != NULL) n_failures++;
        if (c == NULL) { n_failures++; continue; }
        initialize(c);
        h = h_of(c);
        for (int k = 0; k < 40; ++k) step(c, k, h, k % 3 == 0);
        states(c, cycle, h);
        step(c, 41, h, 0);
        if (cycle % 10 == 0) error_paths(c, h);
        else EXPECT(fmi2Terminate(c), fmi2OK);
        fmi2FreeInstance(c);
    }
    fmi2FreeInstance(NULL);
    allocation_failures(&counting_callbacks);
    return leak_report("controller ", cycles);
}
