/* Two plant FMUs of different sizes, compiled from their sources with
 * -DFMI2_FUNCTION_PREFIX=<modelIdentifier>_ and statically linked into this program.
 *
 * Usage: two_plants GUID_A VR_D_A VR_U_A VR_X_A GUID_B VR_D_B VR_U_B VR_X_B
 *
 * Each plant gets D = 0.25 (A) or 0.5 (B) and u = 1 on every input, then takes ten steps
 * of 0.1; the program prints "A x1 u_delayed1" and "B x1 x2 u_delayed1" at t = 1.
 */
#include <stdio.h>
#include <stdlib.h>

#include "fmi2FunctionTypes.h"

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2FreeInstanceTYPE *free_instance;
} Api;

#define DECLARE(P) \
    fmi2InstantiateTYPE P##fmi2Instantiate; \
    fmi2SetupExperimentTYPE P##fmi2SetupExperiment; \
    fmi2EnterInitializationModeTYPE P##fmi2EnterInitializationMode; \
    fmi2ExitInitializationModeTYPE P##fmi2ExitInitializationMode; \
    fmi2SetRealTYPE P##fmi2SetReal; \
    fmi2GetRealTYPE P##fmi2GetReal; \
    fmi2DoStepTYPE P##fmi2DoStep; \
    fmi2FreeInstanceTYPE P##fmi2FreeInstance;
#define API(P) {P##fmi2Instantiate, P##fmi2SetupExperiment, P##fmi2EnterInitializationMode, \
                P##fmi2ExitInitializationMode, P##fmi2SetReal, P##fmi2GetReal, P##fmi2DoStep, \
                P##fmi2FreeInstance}

DECLARE(swdelay_plant_n2_m1_p3_)
DECLARE(swdelay_plant_n3_m2_p2_)

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category, message);
}

/* Runs one plant with n states and m inputs; prints x[1..n] and u_delayed[1]. */
static int run(const Api *api, const char *label, char **arg, int n, int m, double D)
{
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2ValueReference vr_d = (fmi2ValueReference)atoi(arg[1]);
    fmi2ValueReference vr_u = (fmi2ValueReference)atoi(arg[2]);
    fmi2ValueReference vr_x = (fmi2ValueReference)atoi(arg[3]);
    fmi2ValueReference vrs[8];
    fmi2Real values[8];
    fmi2Component c = api->instantiate(label, fmi2CoSimulation, arg[0], "", &cb, fmi2False,
                                       fmi2False);
    if (c == NULL) return 1;
    if (api->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 2;
    if (api->enter(c) != fmi2OK) return 3;
    if (api->set_real(c, &vr_d, 1, &D) != fmi2OK) return 4;
    if (api->exit_init(c) != fmi2OK) return 5;
    for (int i = 0; i < m; ++i) {
        vrs[i] = vr_u + (fmi2ValueReference)i;
        values[i] = 1.0;
    }
    for (int k = 0; k < 10; ++k) {
        if (api->set_real(c, vrs, (size_t)m, values) != fmi2OK) return 6;
        if (api->do_step(c, 0.1 * k, 0.1, fmi2True) != fmi2OK) return 7;
    }
    for (int i = 0; i < n; ++i) vrs[i] = vr_x + (fmi2ValueReference)i;
    vrs[n] = vr_x + (fmi2ValueReference)n;          /* u_delayed[1] follows x[n] */
    if (api->get_real(c, vrs, (size_t)n + 1, values) != fmi2OK) return 8;
    printf("%s", label);
    for (int i = 0; i <= n; ++i) printf(" %.17g", values[i]);
    printf("\n");
    api->free_instance(c);
    return 0;
}

int main(int argc, char **argv)
{
    const Api a = API(swdelay_plant_n2_m1_p3_), b = API(swdelay_plant_n3_m2_p2_);
    int rc;
    if (argc != 9) {
        fprintf(stderr, "usage: two_plants GUID_A VR_D VR_U VR_X GUID_B VR_D VR_U VR_X\n");
        return 64;
    }
    rc = run(&a, "A", argv + 1, 2, 1, 0.25);
    if (rc == 0) rc = 10 + run(&b, "B", argv + 5, 3, 2, 0.5);
    return rc == 10 ? 0 : rc;
}
