/* Time fmi2DoStep of the plant FMU from C, with a repeated step size.
 *
 * Linked statically with the plant's own sources (benchmarks/fmu_dostep.py writes
 * plant_config.h with the dimensions and start values and compiles everything with the
 * FMU's warning flags), so the numbers are those of the FMU's code without any importer.
 *
 * Usage: fmu_dostep H STEPS REPEATS SWITCH_EVERY
 * Prints two lines, "dostep_ns <median>" (fmi2DoStep alone per step) and "loop_ns <median>"
 * (fmi2SetInteger sigma + fmi2SetReal u + fmi2DoStep + fmi2GetReal x and u_delayed, the
 * FMI traffic of one co-simulation step), each the median over REPEATS of the mean over
 * STEPS steps.  sigma cycles through the modes every SWITCH_EVERY steps; D is the start
 * value written into plant_config.h.
 */
#define _POSIX_C_SOURCE 199309L

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "config.h"

#define MAX_REPEATS 101

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

typedef struct {
    fmi2Component c;
    double h;
    long k;             /* grid index of the next step: t_k = k h */
    long switch_every;
} Loop;

static int fail(const char *what, long k)
{
    fprintf(stderr, "%s failed at step %ld\n", what, k);
    return 1;
}

/* One step; `full` adds the FMI traffic of a co-simulation step around doStep. */
static int step(Loop *lp, int full)
{
    const fmi2ValueReference vr_sigma = VR_SIGMA;
    fmi2ValueReference vr_x[PLANT_N], vr_ud[PLANT_M], vr_u[PLANT_M];
    fmi2Real x[PLANT_N], ud[PLANT_M], u[PLANT_M];
    fmi2Integer sigma = (fmi2Integer)((lp->k / lp->switch_every) % PLANT_P) + 1;
    int i;

    if (full || lp->k % lp->switch_every == 0) {
        if (fmi2SetInteger(lp->c, &vr_sigma, 1, &sigma) != fmi2OK) return fail("SetInteger", lp->k);
    }
    if (full) {
        for (i = 0; i < PLANT_M; ++i) {
            vr_u[i] = VR_U + (fmi2ValueReference)i;
            u[i] = (double)(lp->k % 7) - 3.0;
        }
        if (fmi2SetReal(lp->c, vr_u, PLANT_M, u) != fmi2OK) return fail("SetReal", lp->k);
    }
    if (fmi2DoStep(lp->c, (double)lp->k * lp->h, lp->h, fmi2True) != fmi2OK)
        return fail("DoStep", lp->k);
    if (full) {
        for (i = 0; i < PLANT_N; ++i) vr_x[i] = VR_X + (fmi2ValueReference)i;
        for (i = 0; i < PLANT_M; ++i) vr_ud[i] = VR_U_DELAYED + (fmi2ValueReference)i;
        if (fmi2GetReal(lp->c, vr_x, PLANT_N, x) != fmi2OK) return fail("GetReal x", lp->k);
        if (fmi2GetReal(lp->c, vr_ud, PLANT_M, ud) != fmi2OK) return fail("GetReal ud", lp->k);
    }
    lp->k++;
    return 0;
}

static int timed(Loop *lp, int full, long steps, int repeats, double *result)
{
    double samples[MAX_REPEATS];
    int r;
    long s;

    for (s = 0; s < steps / 4 + 1; ++s)
        if (step(lp, full)) return 1;
    for (r = 0; r < repeats; ++r) {
        double t0 = now_ns();
        for (s = 0; s < steps; ++s)
            if (step(lp, full)) return 1;
        samples[r] = (now_ns() - t0) / (double)steps;
    }
    *result = median(samples, repeats);
    return 0;
}

int main(int argc, char **argv)
{
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    Loop lp;
    double dostep_ns, loop_ns;
    long steps;
    int repeats;

    if (argc != 5) {
        fprintf(stderr, "usage: %s H STEPS REPEATS SWITCH_EVERY\n", argv[0]);
        return 2;
    }
    lp.h = atof(argv[1]);
    steps = atol(argv[2]);
    repeats = atoi(argv[3]);
    lp.switch_every = atol(argv[4]);
    lp.k = 0;
    if (!(lp.h > 0) || steps < 1 || repeats < 1 || repeats > MAX_REPEATS || lp.switch_every < 1) {
        fprintf(stderr, "bad arguments: H > 0, STEPS >= 1, 1 <= REPEATS <= %d, "
                "SWITCH_EVERY >= 1\n", MAX_REPEATS);
        return 2;
    }
    lp.c = fmi2Instantiate("bench", fmi2CoSimulation, PLANT_GUID, "", &cb, fmi2False, fmi2False);
    if (lp.c == NULL) return fail("Instantiate", 0);
    if (fmi2SetupExperiment(lp.c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        fmi2EnterInitializationMode(lp.c) != fmi2OK || fmi2ExitInitializationMode(lp.c) != fmi2OK)
        return fail("initialization", 0);
    /* A nonzero input keeps x away from subnormal numbers (x -> 0 with u = 0 would time
     * denormal arithmetic, not the FMU). */
    for (int i = 0; i < PLANT_M; ++i) {
        const fmi2ValueReference vr = VR_U + (fmi2ValueReference)i;
        const fmi2Real one = 1.0;
        if (fmi2SetReal(lp.c, &vr, 1, &one) != fmi2OK) return fail("SetReal", 0);
    }
    if (timed(&lp, 0, steps, repeats, &dostep_ns) || timed(&lp, 1, steps, repeats, &loop_ns))
        return 1;
    printf("dostep_ns %.3f\nloop_ns %.3f\nsteps %ld\n", dostep_ns, loop_ns, lp.k);
    fmi2Terminate(lp.c);
    fmi2FreeInstance(lp.c);
    return 0;
}
