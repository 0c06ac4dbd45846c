/* Leak and memory-error harness for the FMI 3.0 glue of the plant, linked with its sources.
 *
 * Usage: leak_harness3 CYCLES
 *
 * The FMI 3 counterpart of leak_harness.c: each cycle instantiates, initializes (arrays
 * set whole), steps with mode switches and a growing delay buffer, takes, serializes,
 * deserializes, restores and frees FMU states, leaves one state for FreeInstance, walks
 * error paths (bad step, bad parameters, wrong nValues, corrupted blob, wrong token),
 * terminates and frees.  FMI 3 has no memory callbacks, so the blocks are counted by
 * valgrind or ASan (tests/fmu/leak_check.py runs both); the harness fails on any
 * unexpected status.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "config.h"

static long n_messages, n_failures;

static void quiet_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                         fmi3String message)
{
    (void)env; (void)status; (void)category; (void)message;
    n_messages++;
}

#define EXPECT(call, want) do { fmi3Status s_ = (call); if (s_ != (want)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d\n", __LINE__, #call, (int)s_, \
            (int)(want)); n_failures++; } } while (0)

static fmi3Instance instantiate(const char *token, int logging)
{
    return fmi3InstantiateCoSimulation("leak", token, "", fmi3False, logging ? fmi3True
                                       : fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                                       quiet_logger, NULL);
}

static void set_f64(fmi3Instance c, fmi3ValueReference vr, const double *v, size_t n)
{
    EXPECT(fmi3SetFloat64(c, &vr, 1, v, n), fmi3OK);
}

static void initialize(fmi3Instance c, double D)
{
    double A[PLANT_P * PLANT_N * PLANT_N];
    for (int e = 0; e < PLANT_P * PLANT_N * PLANT_N; ++e) A[e] = e % (PLANT_N + 1) ? 0.0 : -0.5;
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    set_f64(c, VR3_D, &D, 1);
    set_f64(c, VR3_A, A, PLANT_P * PLANT_N * PLANT_N);
    EXPECT(fmi3ExitInitializationMode(c), fmi3OK);
}

static void run(fmi3Instance c, int steps, double h, int offset)
{
    fmi3Boolean event, terminate, early;
    fmi3Float64 last, x[PLANT_N + PLANT_M];
    fmi3ValueReference outs[2] = {VR3_X, VR3_U_DELAYED};
    for (int k = offset; k < offset + steps; ++k) {
        fmi3ValueReference vs = VR3_SIGMA;
        fmi3Int32 sigma = 1 + (k / 7) % PLANT_P;
        double u[PLANT_M];
        for (int i = 0; i < PLANT_M; ++i) u[i] = (double)(k % 5) - 2.0;
        set_f64(c, VR3_U, u, PLANT_M);
        EXPECT(fmi3SetInt32(c, &vs, 1, &sigma, 1), fmi3OK);
        EXPECT(fmi3DoStep(c, k * h, h, fmi3True, &event, &terminate, &early, &last), fmi3OK);
        EXPECT(fmi3GetFloat64(c, outs, 2, x, PLANT_N + PLANT_M), fmi3OK);
    }
}

static void states(fmi3Instance c, int cycle)
{
    fmi3FMUState s = NULL, t = NULL, forgotten = NULL;
    size_t size = 0;
    fmi3Byte *blob;

    EXPECT(fmi3GetFMUState(c, &s), fmi3OK);
    EXPECT(fmi3GetFMUState(c, &s), fmi3OK);                 /* reuse */
    EXPECT(fmi3SerializedFMUStateSize(c, s, &size), fmi3OK);
    blob = (fmi3Byte *)malloc(size);
    EXPECT(fmi3SerializeFMUState(c, s, blob, size), fmi3OK);
    EXPECT(fmi3DeserializeFMUState(c, blob, size, &t), fmi3OK);
    EXPECT(fmi3SetFMUState(c, t), fmi3OK);
    EXPECT(fmi3DeserializeFMUState(c, blob, size, &t), fmi3OK);   /* reuse */
    if (cycle % 3 == 0) EXPECT(fmi3GetFMUState(c, &forgotten), fmi3OK);  /* FreeInstance frees */
    blob[size / 2] ^= 0x11;
    EXPECT(fmi3DeserializeFMUState(c, blob, size, &t), fmi3Error);
    EXPECT(fmi3DeserializeFMUState(c, blob, size / 3, &t), fmi3Error);
    EXPECT(fmi3SetFMUState(c, s), fmi3OK);                  /* recovers from the error */
    EXPECT(fmi3FreeFMUState(c, &s), fmi3OK);
    EXPECT(fmi3FreeFMUState(c, &t), fmi3OK);
    EXPECT(fmi3FreeFMUState(c, &t), fmi3OK);                /* NULL: no-op */
    free(blob);
}

static void error_paths(fmi3Instance c)
{
    fmi3ValueReference vr = VR3_D, vb = VR3_MAX_BUFFER_SAMPLES;
    double bad = -1.0, two[2] = {0.1, 0.2};
    fmi3Int32 cap = 8;
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    const fmi3String cats[] = {"logEvents", "noSuchCategory"};
    fmi3Status s = fmi3OK;

    EXPECT(fmi3DoStep(c, 123.0, 0.1, fmi3True, &event, &terminate, &early, &last), fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    EXPECT(fmi3SetFloat64(c, &vr, 1, two, 2), fmi3Error);          /* D takes one value */
    EXPECT(fmi3Reset(c), fmi3OK);
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    EXPECT(fmi3SetFloat64(c, &vr, 1, &bad, 1), fmi3OK);
    EXPECT(fmi3ExitInitializationMode(c), fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
    EXPECT(fmi3SetDebugLogging(c, fmi3True, 2, cats), fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
    EXPECT(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
    EXPECT(fmi3SetInt32(c, &vb, 1, &cap, 1), fmi3OK);
    EXPECT(fmi3ExitInitializationMode(c), fmi3OK);
    for (int k = 0; k < 40 && s == fmi3OK; ++k)             /* buffer cap exceeded mid-run */
        s = fmi3DoStep(c, k * 0.01, 0.01, fmi3True, &event, &terminate, &early, &last);
    EXPECT(s, fmi3Error);
    EXPECT(fmi3Reset(c), fmi3OK);
}

int main(int argc, char **argv)
{
    int cycles = argc > 1 ? atoi(argv[1]) : 1000;

    for (int cycle = 0; cycle < cycles; ++cycle) {
        fmi3Instance c = instantiate(MODEL_GUID, cycle % 2);
        if (instantiate("{wrong}", 0) != NULL) n_failures++;
        if (c == NULL) { n_failures++; continue; }
        initialize(c, 0.05 + 0.013 * (cycle % 7));            /* D / h not an integer */
        run(c, 60, 1e-3 * (1 + cycle % 3), 0);
        states(c, cycle);
        run(c, 10, 1e-3 * (1 + cycle % 3), 60);
        if (cycle % 10 == 0) error_paths(c);
        else EXPECT(fmi3Terminate(c), fmi3OK);
        fmi3FreeInstance(c);
    }
    fmi3FreeInstance(NULL);
    printf("fmi3 cycles %d messages %ld failures %ld\n", cycles, n_messages, n_failures);
    return n_failures ? 1 : 0;
}
