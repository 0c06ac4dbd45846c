/* Generic FMI 2.0 Co-Simulation glue: state machine, argument checks, value references,
 * logging set-up and FMU states.  It knows no model: variables go through the table
 * model_variables and the functions of model.h.
 *
 * Every function first checks its allowed-state mask (FMI 2.0.4 section 4.2.4); an illegal
 * call logs "Illegal call sequence" and returns fmi2Error without touching the instance.
 * Any other fmi2Error moves the instance to the error state, from which only Get*,
 * Get/SetFMUstate, serialization, Reset and FreeInstance are accepted.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "instance.h"

#define MASK_SetDebugLogging PHASE_LIVE
#define MASK_FreeInstance PHASE_LIVE
#define MASK_SetupExperiment PHASE_INSTANTIATED
#define MASK_EnterInitializationMode PHASE_INSTANTIATED
#define MASK_ExitInitializationMode PHASE_INIT
#define MASK_Terminate (PHASE_STEP | PHASE_STEP_FAILED | PHASE_STEP_CANCELED)
#define MASK_Reset PHASE_LIVE
#define MASK_Get (PHASE_INIT | PHASE_RUNNING | PHASE_ERROR)
#define MASK_Set (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP)
#define MASK_FMUstate PHASE_LIVE
#define MASK_DoStep PHASE_STEP
#define MASK_CancelStep PHASE_STEP_IN_PROGRESS
#define MASK_Status (PHASE_STEP | PHASE_STEP_IN_PROGRESS | PHASE_STEP_FAILED \
                     | PHASE_STEP_CANCELED | PHASE_TERMINATED)
#define MASK_Derivatives (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP)

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
} Callbacks;

static const char *phase_name(int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "Instantiated";
    case PHASE_INIT: return "InitializationMode";
    case PHASE_STEP: return "StepComplete";
    case PHASE_STEP_FAILED: return "StepFailed";
    case PHASE_STEP_CANCELED: return "StepCanceled";
    case PHASE_TERMINATED: return "Terminated";
    case PHASE_ERROR: return "Error";
    default: return "unknown";
    }
}

/* NULL-checks the component and its mask; returns the instance or NULL (caller: Error). */
static Instance *begin(fmi2Component c, int mask, const char *f)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return NULL;
    inst->rt.caller = f;
    if (!(inst->phase & mask)) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "Illegal call sequence (the instance "
               "is in state %s)", phase_name(inst->phase));
        return NULL;
    }
    return inst;
}

/* The status of a model function as an fmi2Status; an Error moves to the error state. */
static fmi2Status check(Instance *inst, Status s)
{
    if (s == STATUS_ERROR || s == STATUS_FATAL) return instance_fail(inst);
    return (fmi2Status)s;
}

#define BEGIN(mask, name) Instance *inst = begin(c, (mask), (name)); \
                          if (inst == NULL) return fmi2Error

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
        inst->rt.log_mask = loggingOn ? LOG_ALL : 0u;
        return fmi2OK;
    }
    if (categories == NULL) FAIL("categories is NULL but nCategories = %lu",
                                 (unsigned long)nCategories);
    for (size_t i = 0; i < nCategories; ++i) {
        unsigned bit = category_bit(categories[i]);
        if (bit == 0) FAIL("unknown log category '%s'",
                           categories[i] ? categories[i] : "(NULL)");
        mask |= bit;
    }
    inst->rt.log_mask = loggingOn ? (inst->rt.log_mask | mask) : (inst->rt.log_mask & ~mask);
    return fmi2OK;
}

/* Delivers a finished message through the importer's logger (see runtime.h). */
static void deliver(const Runtime *rt, Status status, const char *category, const char *message)
{
    const Callbacks *cb = (const Callbacks *)((const Instance *)rt->owner)->fmi;
    cb->logger(cb->environment, rt->instance_name, (fmi2Status)status, category, message);
}

static fmi2Component instantiate_fail(const fmi2CallbackFunctions *f, fmi2String name,
                                      const char *msg)
{
    if (f != NULL && f->logger != NULL)
        f->logger(f->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError", msg);
    return NULL;
}

static void release_instance(Instance *inst)
{
    void (*release)(void *) = inst->rt.release;
    fmu_state_free_all(inst);
    model_free(inst->model);
    rt_free(&inst->rt, inst->rt.instance_name);
    rt_free(&inst->rt, inst->resource_location);
    rt_free(&inst->rt, inst->fmi);
    release(inst);
}

static void reset_time(Instance *inst)
{
    inst->start_time = 0.0;
    inst->stop_time = 0.0;
    inst->stop_time_defined = 0;
    inst->time = 0.0;
    inst->last_step = 0.0;
    inst->steps = 0;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance *inst;
    Callbacks *cb;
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
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: wrong GUID; expected "
                                MODEL_GUID);
    inst = (Instance *)functions->allocateMemory(1, sizeof *inst);
    if (inst == NULL)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: out of memory");
    memset(inst, 0, sizeof *inst);
    inst->rt.allocate = functions->allocateMemory;
    inst->rt.release = functions->freeMemory;
    inst->rt.owner = inst;
    inst->rt.escape_hash = 1;
    inst->rt.caller = "fmi2Instantiate";
    inst->rt.instance_name = rt_strdup(&inst->rt, instanceName);
    inst->resource_location = rt_strdup(&inst->rt, fmuResourceLocation ? fmuResourceLocation : "");
    inst->fmi = cb = (Callbacks *)rt_alloc(&inst->rt, 1, sizeof *cb);
    if (inst->rt.instance_name == NULL || inst->resource_location == NULL || cb == NULL) {
        release_instance(inst);
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: out of memory");
    }
    cb->logger = functions->logger;
    cb->environment = functions->componentEnvironment;
    inst->rt.logger = deliver;
    inst->log_mask_initial = loggingOn ? LOG_ALL : 0u;
    inst->rt.log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    inst->model = model_new(&inst->rt);
    if (inst->model == NULL) {
        release_instance(inst);
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: out of memory");
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c != NULL) release_instance((Instance *)c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(MASK_SetupExperiment, "fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) FAIL("startTime = %g must be finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        FAIL("stopTime = %g must be >= startTime = %g", stopTime, startTime);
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
    if (model_initialize(inst->model, inst->start_time) != STATUS_OK)
        FAIL("invalid parameters (see the messages above)");
    inst->time = inst->start_time;
    inst->last_step = 0.0;
    inst->steps = 0;
    inst->phase = PHASE_STEP;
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
    model_reset(inst->model);
    reset_time(inst);
    inst->rt.log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    return fmi2OK;
}

/* ---------------------------------------------------------------- variables */

static int initialized(const Instance *inst)
{
    return (inst->phase & (PHASE_INSTANTIATED | PHASE_INIT)) == 0;
}

/* The variable of `type` whose elements hold value reference vr, or -1.  The search
 * starts at `hint` (the previous result), as consecutive references are usually
 * elements of one variable. */
static int lookup_from(VariableType type, fmi2ValueReference vr, unsigned *element, int hint)
{
    if (hint >= 0) {
        const VariableInfo *info = &model_variables[hint];
        if (info->type == type && vr >= info->vr2 && vr - info->vr2 < info->size) {
            *element = vr - info->vr2;
            return hint;
        }
    }
    for (int v = 0; v < MODEL_N_VARIABLES; ++v) {
        const VariableInfo *info = &model_variables[v];
        if (info->type == type && vr >= info->vr2 && vr - info->vr2 < info->size) {
            *element = vr - info->vr2;
            return v;
        }
    }
    return -1;
}

static int lookup(VariableType type, fmi2ValueReference vr, unsigned *element)
{
    return lookup_from(type, vr, element, -1);
}

/* "A[2,1,3]": the FMI 2 name of an element (1-based indices, row-major). */
static const char *element_name(const VariableInfo *info, unsigned e, char *buf, size_t size)
{
    unsigned idx[3] = {0, 0, 0};
    if (info->ndims == 0) return info->name;
    for (unsigned d = info->ndims; d-- > 0;) {
        idx[d] = e % info->dims[d] + 1;
        e /= info->dims[d];
    }
    if (info->ndims == 1) snprintf(buf, size, "%s[%u]", info->name, idx[0]);
    else if (info->ndims == 2) snprintf(buf, size, "%s[%u,%u]", info->name, idx[0], idx[1]);
    else snprintf(buf, size, "%s[%u,%u,%u]", info->name, idx[0], idx[1], idx[2]);
    return buf;
}

/* Generic checks of a Set: the variable exists, is not an output, and a fixed parameter
 * is set only before ExitInitializationMode.  Returns the variable or -1 (logged). */
static int settable(Instance *inst, VariableType type, const char *type_name,
                    fmi2ValueReference vr, unsigned *element)
{
    char name[96];
    int v = lookup(type, vr, element);
    const VariableInfo *info;
    if (v < 0) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "unknown value reference %u (no %s "
               "variable has it)", vr, type_name);
        return -1;
    }
    info = &model_variables[v];
    if (info->causality == CAUSALITY_OUTPUT) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "value reference %u is an output (%s) "
               "and cannot be set", vr, element_name(info, *element, name, sizeof name));
        return -1;
    }
    if (info->variability == VARIABILITY_FIXED && initialized(inst)) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "%s is a fixed parameter (value "
               "reference %u); it can only be set before fmi2ExitInitializationMode",
               element_name(info, *element, name, sizeof name), vr);
        return -1;
    }
    return v;
}

#define CHECK_ARRAYS() do { \
    if (nvr > 0 && (vr == NULL || value == NULL)) \
        FAIL("vr or value is NULL with nvr = %lu", (unsigned long)nvr); } while (0)

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Message msg;
    int v = -1;
    BEGIN(MASK_Get, "fmi2GetReal");
    CHECK_ARRAYS();
    for (size_t i = 0; i < nvr; ++i) {
        unsigned e = 0;
        v = lookup_from(TYPE_FLOAT64, vr[i], &e, v);
        if (v < 0) FAIL("unknown value reference %u (no Real variable has it)", vr[i]);
        if (model_get_float64(inst->model, v, e, initialized(inst), &value[i], &msg) != STATUS_OK)
            FAIL("%s", msg.text);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Message msg;
    int v;
    BEGIN(MASK_Set, "fmi2SetReal");
    CHECK_ARRAYS();
    for (size_t i = 0; i < nvr; ++i) {
        unsigned e = 0;
        int var = settable(inst, TYPE_FLOAT64, "Real", vr[i], &e);
        if (var < 0) return instance_fail(inst);
        if (model_check_float64(inst->model, var, e, value[i], &msg) != STATUS_OK)
            FAIL("%s", msg.text);
    }
    v = -1;
    for (size_t i = 0; i < nvr; ++i) {
        unsigned e = 0;
        v = lookup_from(TYPE_FLOAT64, vr[i], &e, v);
        model_set_float64(inst->model, v, e, value[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Message msg;
    BEGIN(MASK_Get, "fmi2GetInteger");
    CHECK_ARRAYS();
    for (size_t i = 0; i < nvr; ++i) {
        unsigned e = 0;
        int32_t got;
        int v = lookup(TYPE_INT32, vr[i], &e);
        if (v < 0) FAIL("unknown value reference %u (no Integer variable has it)", vr[i]);
        if (model_get_int32(inst->model, v, e, initialized(inst), &got, &msg) != STATUS_OK)
            FAIL("%s", msg.text);
        value[i] = (fmi2Integer)got;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Message msg;
    BEGIN(MASK_Set, "fmi2SetInteger");
    CHECK_ARRAYS();
    for (size_t i = 0; i < nvr; ++i) {
        unsigned e = 0;
        int v = settable(inst, TYPE_INT32, "Integer", vr[i], &e);
        if (v < 0) return instance_fail(inst);
        if (model_check_int32(inst->model, v, e, (int32_t)value[i], &msg) != STATUS_OK)
            FAIL("%s", msg.text);
    }
    for (size_t i = 0; i < nvr; ++i) {
        unsigned e = 0;
        int v = lookup(TYPE_INT32, vr[i], &e);
        model_set_int32(inst->model, v, e, (int32_t)value[i]);
    }
    return fmi2OK;
}

static fmi2Status no_variables(fmi2Component c, int mask, const char *f,
                               const fmi2ValueReference vr[], size_t nvr)
{
    BEGIN(mask, f);
    if (nvr > 0 && vr == NULL) FAIL("vr is NULL with nvr = %lu", (unsigned long)nvr);
    if (nvr > 0) FAIL("unknown value reference %u (this FMU has no such variables)", vr[0]);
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
    if (FMUstate == NULL) FAIL("FMUstate is NULL");
    return check(inst, fmu_state_get(inst, (FmuState **)FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2SetFMUstate");
    return check(inst, fmu_state_set(inst, (FmuState *)FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2FreeFMUstate");
    if (FMUstate == NULL) return fmi2OK;
    return check(inst, fmu_state_free(inst, (FmuState **)FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN(MASK_FMUstate, "fmi2SerializedFMUstateSize");
    if (size == NULL) FAIL("size is NULL");
    if (!fmu_state_check(inst, (FmuState *)FMUstate)) return instance_fail(inst);
    fmu_state_bytes((FmuState *)FMUstate, size);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serialized[],
                                 size_t size)
{
    const unsigned char *bytes;
    size_t need;
    BEGIN(MASK_FMUstate, "fmi2SerializeFMUstate");
    if (!fmu_state_check(inst, (FmuState *)FMUstate)) return instance_fail(inst);
    if (serialized == NULL) FAIL("the byte array is NULL");
    bytes = fmu_state_bytes((FmuState *)FMUstate, &need);
    if (size != need) FAIL("size = %lu, but the state needs %lu bytes "
                           "(fmi2SerializedFMUstateSize)", (unsigned long)size,
                           (unsigned long)need);
    memcpy(serialized, bytes, need);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    BEGIN(MASK_FMUstate, "fmi2DeSerializeFMUstate");
    if (FMUstate == NULL) FAIL("FMUstate is NULL");
    return check(inst, fmu_state_from_bytes(inst, (const unsigned char *)serializedState, size,
                                            (FmuState **)FMUstate));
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
    FAIL("not supported (providesDirectionalDerivative = false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN(MASK_Derivatives, "fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL("not supported (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(MASK_Get, "fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    FAIL("not supported (maxOutputDerivativeOrder = 0)");
}

/* Model Exchange functions: present, as the standard asks, but this is a CS-only FMU. */
static fmi2Status me_only(fmi2Component c, const char *f)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    inst->rt.caller = f;
    rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "Illegal call sequence (Model Exchange is "
              "not supported; this FMU is Co-Simulation only)");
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

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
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

static double comm_tolerance(const Instance *inst, double h)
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
        FAIL("communicationStepSize = %g must be a finite number > 0", h);
    if (!isfinite(t) || fabs(t - inst->time) > comm_tolerance(inst, h))
        FAIL("currentCommunicationPoint = %.17g, expected %.17g (the end of the "
             "previous step)", t, inst->time);
    if (!(t + h > t) || !(t + h > inst->time))
        FAIL("communicationStepSize = %g is too small to advance the time %.17g", h,
             t);
    if (!isfinite(t + h)) FAIL("t + h = %g is not finite", t + h);
    if (inst->stop_time_defined && t + h > inst->stop_time + comm_tolerance(inst, h))
        FAIL("the step to %.17g passes stopTime = %.17g", t + h, inst->stop_time);
    if (model_do_step(inst->model, t, h) != STATUS_OK) return instance_fail(inst);
    inst->time = t + h;
    inst->last_step = h;
    inst->steps++;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(MASK_CancelStep, "fmi2CancelStep");
    FAIL("no step is in progress (fmi2DoStep never returns fmi2Pending)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN(MASK_Status, "fmi2GetStatus");
    if (value == NULL) FAIL("value is NULL");
    if (s != fmi2DoStepStatus) FAIL("status kind %d not supported", (int)s);
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(MASK_Status, "fmi2GetRealStatus");
    if (value == NULL) FAIL("value is NULL");
    if (s != fmi2LastSuccessfulTime) FAIL("status kind %d not supported",
                                          (int)s);
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(MASK_Status, "fmi2GetIntegerStatus");
    (void)value;
    FAIL("status kind %d not supported", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(MASK_Status, "fmi2GetBooleanStatus");
    if (value == NULL) FAIL("value is NULL");
    if (s != fmi2Terminated) FAIL("status kind %d not supported", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(MASK_Status, "fmi2GetStringStatus");
    (void)value;
    FAIL("status kind %d not supported", (int)s);
}
