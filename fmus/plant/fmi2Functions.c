/* FMI 2.0 Co-Simulation interface of the plant: state machine, argument checks, variables.
 *
 * Every function first checks its allowed-state mask (FMI 2.0.4 section 4.2.4); an illegal
 * call logs "Illegal call sequence" and returns fmi2Error without touching the instance.
 * Any other fmi2Error moves the instance to the error state, from which only Get*,
 * Get/SetFMUstate, serialization, Reset and FreeInstance are accepted.
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "plant.h"

#define ANY_LIVE (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED \
                  | PHASE_STEP_CANCELED | PHASE_TERMINATED | PHASE_ERROR)
#define MASK_SetDebugLogging ANY_LIVE
#define MASK_FreeInstance ANY_LIVE
#define MASK_SetupExperiment PHASE_INSTANTIATED
#define MASK_EnterInitializationMode PHASE_INSTANTIATED
#define MASK_ExitInitializationMode PHASE_INIT
#define MASK_Terminate (PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_STEP_CANCELED)
#define MASK_Reset ANY_LIVE
#define MASK_Get (PHASE_INIT | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_STEP_CANCELED \
                  | PHASE_TERMINATED | PHASE_ERROR)
#define MASK_Set (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP_COMPLETE)
#define MASK_FMUstate ANY_LIVE
#define MASK_DoStep PHASE_STEP_COMPLETE
#define MASK_CancelStep PHASE_STEP_IN_PROGRESS
#define MASK_Status (PHASE_STEP_COMPLETE | PHASE_STEP_IN_PROGRESS | PHASE_STEP_FAILED \
                     | PHASE_STEP_CANCELED | PHASE_TERMINATED)
#define MASK_Derivatives (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP_COMPLETE)

static const char *phase_name(int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "Instantiated";
    case PHASE_INIT: return "InitializationMode";
    case PHASE_STEP_COMPLETE: return "StepComplete";
    case PHASE_STEP_FAILED: return "StepFailed";
    case PHASE_STEP_CANCELED: return "StepCanceled";
    case PHASE_TERMINATED: return "Terminated";
    case PHASE_ERROR: return "Error";
    default: return "unknown";
    }
}

/* NULL-checks the component and its mask; returns the instance or NULL (caller: Error). */
static PlantInstance *begin(fmi2Component c, int mask, const char *f)
{
    PlantInstance *inst = (PlantInstance *)c;
    if (inst == NULL) return NULL;
    if (!(inst->phase & mask)) {
        plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "%s: Illegal call sequence (the instance "
                  "is in state %s)", f, phase_name(inst->phase));
        return NULL;
    }
    return inst;
}

static fmi2Status fail(PlantInstance *inst)
{
    inst->phase = PHASE_ERROR;
    return fmi2Error;
}

#define BEGIN(mask, name) PlantInstance *inst = begin(c, (mask), (name)); \
                          if (inst == NULL) return fmi2Error
#define FAIL(...) do { plant_log(inst, fmi2Error, LOG_STATUS_ERROR, __VA_ARGS__); \
                       return fail(inst); } while (0)

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static unsigned category_bit(const char *name)
{
    static const char *const names[] = {"logEvents", "logStatusWarning", "logStatusDiscard",
                                        "logStatusError", "logStatusFatal", "logAll"};
    static const unsigned bits[] = {LOG_EVENTS, LOG_STATUS_WARNING, LOG_STATUS_DISCARD,
                                    LOG_STATUS_ERROR, LOG_STATUS_FATAL, LOG_ALL};
    for (int i = 0; i < 6; ++i)
        if (name != NULL && strcmp(name, names[i]) == 0) return bits[i];
    return 0;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    unsigned mask = 0;
    BEGIN(MASK_SetDebugLogging, "fmi2SetDebugLogging");
    if (nCategories == 0) {
        inst->log_mask = loggingOn ? LOG_ALL : 0u;
        return fmi2OK;
    }
    if (categories == NULL) FAIL("fmi2SetDebugLogging: categories is NULL but nCategories = %lu",
                                 (unsigned long)nCategories);
    for (size_t i = 0; i < nCategories; ++i) {
        unsigned bit = category_bit(categories[i]);
        if (bit == 0) FAIL("fmi2SetDebugLogging: unknown log category '%s'",
                           categories[i] ? categories[i] : "(NULL)");
        mask |= bit;
    }
    inst->log_mask = loggingOn ? (inst->log_mask | mask) : (inst->log_mask & ~mask);
    return fmi2OK;
}

static char *copy_string(PlantInstance *inst, const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)plant_alloc(inst, n, 1);
    if (d != NULL) memcpy(d, s, n);
    return d;
}

static fmi2Component instantiate_fail(const fmi2CallbackFunctions *f, fmi2String name,
                                      const char *msg)
{
    if (f != NULL && f->logger != NULL)
        f->logger(f->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError", msg);
    return NULL;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    PlantInstance *inst;
    (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL;
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: allocateMemory and "
                                "freeMemory callbacks are required");
    if (instanceName == NULL || instanceName[0] == '\0')
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: missing instance name");
    if (fmuType != fmi2CoSimulation)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: this FMU supports "
                                "Co-Simulation only");
    if (fmuGUID == NULL || strcmp(fmuGUID, PLANT_GUID) != 0)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: wrong GUID; expected "
                                PLANT_GUID);
    inst = (PlantInstance *)functions->allocateMemory(1, sizeof *inst);
    if (inst == NULL)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: out of memory");
    memset(inst, 0, sizeof *inst);
    inst->cb = *functions;
    inst->instance_name = copy_string(inst, instanceName);
    inst->resource_location = copy_string(inst, fmuResourceLocation ? fmuResourceLocation : "");
    if (inst->instance_name == NULL || inst->resource_location == NULL) {
        plant_free(inst, inst->instance_name);
        plant_free(inst, inst->resource_location);
        functions->freeMemory(inst);
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: out of memory");
    }
    inst->log_mask_initial = loggingOn ? LOG_ALL : 0u;
    inst->log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    plant_reset_model(inst);
    plant_log(inst, fmi2OK, LOG_EVENTS, "instantiated (n = %d, m = %d, p = %d)", PLANT_N,
              PLANT_M, PLANT_P);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    PlantInstance *inst = (PlantInstance *)c;
    fmi2CallbackFreeMemory release;
    if (inst == NULL) return;
    release = inst->cb.freeMemory;
    plant_free_all_states(inst);
    plant_free_buffer(inst);
    plant_free(inst, inst->instance_name);
    plant_free(inst, inst->resource_location);
    release(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(MASK_SetupExperiment, "fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) FAIL("fmi2SetupExperiment: startTime = %g must be finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        FAIL("fmi2SetupExperiment: stopTime = %g must be >= startTime = %g", stopTime, startTime);
    inst->start_time = startTime;
    inst->time = startTime;
    inst->stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(MASK_EnterInitializationMode, "fmi2EnterInitializationMode");
    inst->phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN(MASK_ExitInitializationMode, "fmi2ExitInitializationMode");
    if (plant_initialize(inst) != fmi2OK) {
        plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "fmi2ExitInitializationMode: invalid "
                  "parameters (see the messages above)");
        return fail(inst);
    }
    inst->phase = PHASE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(MASK_Terminate, "fmi2Terminate");
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(MASK_Reset, "fmi2Reset");
    plant_reset_model(inst);
    inst->log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    return fmi2OK;
}

/* ---------------------------------------------------------------- variables */

static int initialized(const PlantInstance *inst)
{
    return (inst->phase & (PHASE_INSTANTIATED | PHASE_INIT)) == 0;
}

/* The address of a Real parameter or input, NULL for outputs and unknown references. */
static double *real_slot(PlantInstance *inst, fmi2ValueReference vr)
{
    if (vr >= VR_U && vr < VR_U + PLANT_M) return &inst->u[vr - VR_U];
    if (vr == VR_D) return &inst->par.D;
    if (vr == VR_MAX_NORM) return &inst->par.max_state_norm;
    if (vr >= VR_X0 && vr < VR_X0 + PLANT_N) return &inst->par.x0[vr - VR_X0];
    if (vr >= VR_U_HISTORY && vr < VR_U_HISTORY + PLANT_M)
        return &inst->par.u_history[vr - VR_U_HISTORY];
    if (vr >= VR_A && vr < VR_B) return &inst->par.A[0][0][0] + (vr - VR_A);
    if (vr >= VR_B && vr < VR_REAL_END) return &inst->par.B[0][0][0] + (vr - VR_B);
    return NULL;
}

static double get_real(PlantInstance *inst, fmi2ValueReference vr)
{
    if (vr < VR_U_DELAYED)
        return initialized(inst) ? inst->x[vr - VR_X] : inst->par.x0[vr - VR_X];
    if (vr < VR_U)
        return initialized(inst) ? inst->u_delayed[vr - VR_U_DELAYED]
                                 : inst->par.u_history[vr - VR_U_DELAYED];
    return *real_slot(inst, vr);
}

#define CHECK_ARRAYS(name) do { \
    if (nvr > 0 && (vr == NULL || value == NULL)) \
        FAIL("%s: vr or value is NULL with nvr = %lu", name, (unsigned long)nvr); } while (0)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    BEGIN(MASK_Get, "fmi2GetReal");
    CHECK_ARRAYS("fmi2GetReal");
    for (size_t i = 0; i < nvr; ++i)
        if (vr[i] >= VR_REAL_END) FAIL("fmi2GetReal: unknown value reference %u", vr[i]);
    for (size_t i = 0; i < nvr; ++i) value[i] = get_real(inst, vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    BEGIN(MASK_Set, "fmi2SetReal");
    CHECK_ARRAYS("fmi2SetReal");
    for (size_t i = 0; i < nvr; ++i) {
        fmi2ValueReference r = vr[i];
        if (r >= VR_REAL_END) FAIL("fmi2SetReal: unknown value reference %u", r);
        if (r < VR_U) FAIL("fmi2SetReal: value reference %u is an output (%s[%u]) and cannot "
                           "be set", r, r < VR_U_DELAYED ? "x" : "u_delayed",
                           r < VR_U_DELAYED ? r - VR_X + 1 : r - VR_U_DELAYED + 1);
        if (r < VR_D) {
            if (!isfinite(value[i]))
                FAIL("fmi2SetReal: u[%u] = %g rejected: inputs must be finite", r - VR_U + 1,
                     value[i]);
        } else if (initialized(inst)) {
            FAIL("fmi2SetReal: value reference %u is a fixed parameter; it can only be set "
                 "before fmi2ExitInitializationMode", r);
        }
    }
    for (size_t i = 0; i < nvr; ++i) *real_slot(inst, vr[i]) = value[i];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    BEGIN(MASK_Get, "fmi2GetInteger");
    CHECK_ARRAYS("fmi2GetInteger");
    for (size_t i = 0; i < nvr; ++i)
        if (vr[i] >= VR_INTEGER_END) FAIL("fmi2GetInteger: unknown value reference %u", vr[i]);
    for (size_t i = 0; i < nvr; ++i)
        value[i] = vr[i] == VR_SIGMA ? inst->sigma
                 : vr[i] == VR_INTEGRATOR ? inst->par.integrator : inst->par.max_buffer_samples;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    BEGIN(MASK_Set, "fmi2SetInteger");
    CHECK_ARRAYS("fmi2SetInteger");
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] >= VR_INTEGER_END) FAIL("fmi2SetInteger: unknown value reference %u", vr[i]);
        if (vr[i] == VR_SIGMA && (value[i] < 1 || value[i] > PLANT_P))
            FAIL("fmi2SetInteger: sigma = %d rejected: the mode must be in 1..%d", value[i],
                 PLANT_P);
        if (vr[i] != VR_SIGMA && initialized(inst))
            FAIL("fmi2SetInteger: %s is a fixed parameter; it can only be set before "
                 "fmi2ExitInitializationMode",
                 vr[i] == VR_INTEGRATOR ? "integrator" : "max_buffer_samples");
    }
    for (size_t i = 0; i < nvr; ++i) {
        if (vr[i] == VR_SIGMA) inst->sigma = value[i];
        else if (vr[i] == VR_INTEGRATOR) inst->par.integrator = value[i];
        else inst->par.max_buffer_samples = value[i];
    }
    return fmi2OK;
}

static fmi2Status no_variables(fmi2Component c, int mask, const char *f,
                               const fmi2ValueReference vr[], size_t nvr)
{
    BEGIN(mask, f);
    if (nvr > 0 && vr == NULL) FAIL("%s: vr is NULL with nvr = %lu", f, (unsigned long)nvr);
    if (nvr > 0) FAIL("%s: unknown value reference %u (this FMU has no such variables)", f, vr[0]);
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    (void)value;
    return no_variables(c, MASK_Get, "fmi2GetBoolean", vr, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)value;
    return no_variables(c, MASK_Set, "fmi2SetBoolean", vr, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)value;
    return no_variables(c, MASK_Get, "fmi2GetString", vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)value;
    return no_variables(c, MASK_Set, "fmi2SetString", vr, nvr);
}

/* ---------------------------------------------------------------- FMU states */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2GetFMUstate");
    if (FMUstate == NULL) FAIL("fmi2GetFMUstate: FMUstate is NULL");
    if (plant_state_get(inst, (PlantState **)FMUstate) != fmi2OK) return fail(inst);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2SetFMUstate");
    if (plant_state_set(inst, (PlantState *)FMUstate) != fmi2OK) return fail(inst);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2FreeFMUstate");
    if (FMUstate == NULL) return fmi2OK;
    if (plant_state_free(inst, (PlantState **)FMUstate) != fmi2OK) return fail(inst);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN(MASK_FMUstate, "fmi2SerializedFMUstateSize");
    if (size == NULL) FAIL("fmi2SerializedFMUstateSize: size is NULL");
    if (!plant_state_check(inst, (PlantState *)FMUstate, "fmi2SerializedFMUstateSize"))
        return fail(inst);
    *size = ((PlantState *)FMUstate)->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serialized[],
                                 size_t size)
{
    PlantState *s = (PlantState *)FMUstate;
    BEGIN(MASK_FMUstate, "fmi2SerializeFMUstate");
    if (!plant_state_check(inst, s, "fmi2SerializeFMUstate")) return fail(inst);
    if (serialized == NULL) FAIL("fmi2SerializeFMUstate: the byte array is NULL");
    if (size != s->size) FAIL("fmi2SerializeFMUstate: size = %lu, but the state needs %lu bytes "
                              "(fmi2SerializedFMUstateSize)", (unsigned long)size,
                              (unsigned long)s->size);
    memcpy(serialized, s->blob, s->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2DeSerializeFMUstate");
    if (FMUstate == NULL) FAIL("fmi2DeSerializeFMUstate: FMUstate is NULL");
    if (plant_state_from_bytes(inst, (const unsigned char *)serializedState, size,
                               (PlantState **)FMUstate) != fmi2OK)
        return fail(inst);
    return fmi2OK;
}

/* ---------------------------------------------------------------- unsupported features */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN(MASK_Get, "fmi2GetDirectionalDerivative");
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    FAIL("fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative = false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN(MASK_Derivatives, "fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL("fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(MASK_Get, "fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL("fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
}

/* Model Exchange functions: present, as the standard asks, but this is a CS-only FMU. */
static fmi2Status me_only(fmi2Component c, const char *f)
{
    PlantInstance *inst = (PlantInstance *)c;
    if (inst == NULL) return fmi2Error;
    plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "%s: Illegal call sequence (Model Exchange is "
              "not supported; this FMU is Co-Simulation only)", f);
    return fmi2Error;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { return me_only(c, "fmi2EnterEventMode"); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    (void)info;
    return me_only(c, "fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return me_only(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return me_only(c, "fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    return me_only(c, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return me_only(c, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives; (void)nx;
    return me_only(c, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators; (void)ni;
    return me_only(c, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return me_only(c, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal; (void)nx;
    return me_only(c, "fmi2GetNominalsOfContinuousStates");
}

/* ---------------------------------------------------------------- simulating */

static double comm_tolerance(const PlantInstance *inst, double h)
{
    return 1e-9 * fmax(h, inst->last_step) + 16.0 * DBL_EPSILON * fabs(inst->time);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    const double t = currentCommunicationPoint, h = communicationStepSize;
    BEGIN(MASK_DoStep, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!(h > 0.0) || !isfinite(h))
        FAIL("fmi2DoStep: communicationStepSize = %g must be a finite number > 0", h);
    if (!isfinite(t) || fabs(t - inst->time) > comm_tolerance(inst, h))
        FAIL("fmi2DoStep: currentCommunicationPoint = %.17g, expected %.17g (the end of the "
             "previous step)", t, inst->time);
    if (!(t + h > t) || !(t + h > inst->time))
        FAIL("fmi2DoStep: communicationStepSize = %g is too small to advance the time %.17g", h,
             t);
    if (!isfinite(t + h)) FAIL("fmi2DoStep: t + h = %g is not finite", t + h);
    if (inst->stop_time_defined && t + h > inst->stop_time + comm_tolerance(inst, h))
        FAIL("fmi2DoStep: the step to %.17g passes stopTime = %.17g", t + h, inst->stop_time);
    if (plant_do_step(inst, t, h) != fmi2OK) return fail(inst);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(MASK_CancelStep, "fmi2CancelStep");
    FAIL("fmi2CancelStep: no step is in progress (fmi2DoStep never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN(MASK_Status, "fmi2GetStatus");
    if (value == NULL) FAIL("fmi2GetStatus: value is NULL");
    if (s != fmi2DoStepStatus) FAIL("fmi2GetStatus: status kind %d not supported", (int)s);
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(MASK_Status, "fmi2GetRealStatus");
    if (value == NULL) FAIL("fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime) FAIL("fmi2GetRealStatus: status kind %d not supported",
                                          (int)s);
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(MASK_Status, "fmi2GetIntegerStatus");
    (void)value;
    FAIL("fmi2GetIntegerStatus: status kind %d not supported", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(MASK_Status, "fmi2GetBooleanStatus");
    if (value == NULL) FAIL("fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated) FAIL("fmi2GetBooleanStatus: status kind %d not supported", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(MASK_Status, "fmi2GetStringStatus");
    (void)value;
    FAIL("fmi2GetStringStatus: status kind %d not supported", (int)s);
}
