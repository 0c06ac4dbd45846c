/* Generic FMI 3.0 Co-Simulation glue: state machine, argument checks, value references,
 * logging set-up and FMU states, on the same model interface (model.h) and the same
 * FMU-state blob (fmu_state.c) as the FMI 2 glue.  It knows no model.
 *
 * Arrays are FMI 3 arrays: a value reference names a whole variable, which takes
 * model_variables[v].size consecutive values (row-major); value reference 0 is `time`.
 * An illegal call logs "Illegal call sequence" and returns fmi3Error without touching the
 * instance; any other fmi3Error moves the instance to the error state.  Co-Simulation
 * only, without event mode, configuration mode, clocks or derivatives: those functions
 * log why and return fmi3Error.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "instance.h"

#define VR_TIME 0u

#define MASK_Init PHASE_INSTANTIATED
#define MASK_ExitInit PHASE_INIT
#define MASK_Terminate (PHASE_STEP | PHASE_STEP_FAILED | PHASE_STEP_CANCELED)
#define MASK_Get (PHASE_INIT | PHASE_RUNNING | PHASE_ERROR)
#define MASK_Set (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP)
#define MASK_DoStep PHASE_STEP

typedef struct {
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment environment;
} Callbacks;

static const char *phase_name(int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "Instantiated";
    case PHASE_INIT: return "InitializationMode";
    case PHASE_STEP: return "StepMode";
    case PHASE_TERMINATED: return "Terminated";
    case PHASE_ERROR: return "Error";
    default: return "unknown";
    }
}

static Instance *begin(fmi3Instance c, int mask, const char *f)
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

static fmi3Status check(Instance *inst, Status s)
{
    if (s == STATUS_ERROR || s == STATUS_FATAL) return instance_fail(inst);
    return (fmi3Status)s;
}

#define BEGIN(mask, name) Instance *inst = begin(c, (mask), (name)); \
                          if (inst == NULL) return fmi3Error

/* ---------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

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

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    unsigned mask = 0;
    BEGIN(PHASE_LIVE, "fmi3SetDebugLogging");
    if (nCategories == 0) {
        inst->rt.log_mask = loggingOn ? LOG_ALL : 0u;
        return fmi3OK;
    }
    if (categories == NULL) FAIL("categories is NULL but nCategories = %lu",
                                 (unsigned long)nCategories);
    for (size_t i = 0; i < nCategories; ++i) {
        unsigned bit = category_bit(categories[i]);
        if (bit == 0) FAIL("unknown log category '%s'", categories[i] ? categories[i] : "(NULL)");
        mask |= bit;
    }
    inst->rt.log_mask = loggingOn ? (inst->rt.log_mask | mask) : (inst->rt.log_mask & ~mask);
    return fmi3OK;
}

static void deliver(const Runtime *rt, Status status, const char *category, const char *message)
{
    const Callbacks *cb = (const Callbacks *)((const Instance *)rt->owner)->fmi;
    if (cb->logger != NULL) cb->logger(cb->environment, (fmi3Status)status, category, message);
}

static void release_instance(Instance *inst)
{
    fmu_state_free_all(inst);
    model_free(inst->model);
    rt_free(&inst->rt, inst->rt.instance_name);
    rt_free(&inst->rt, inst->resource_location);
    rt_free(&inst->rt, inst->fmi);
    free(inst);
}

static void refuse(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *msg)
{
    if (log != NULL) log(env, fmi3Error, "logStatusError", msg);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName,
                                         fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance *inst;
    Callbacks *cb;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instanceName == NULL || instanceName[0] == '\0') {
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: missing "
               "instance name");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0) {
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: wrong "
               "instantiationToken; expected " MODEL_GUID);
        return NULL;
    }
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: this FMU has "
               "no event mode and no intermediate variables (hasEventMode = false)");
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) {
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    inst->rt.allocate = calloc;
    inst->rt.release = free;
    inst->rt.owner = inst;
    inst->rt.caller = "fmi3InstantiateCoSimulation";
    inst->rt.instance_name = rt_strdup(&inst->rt, instanceName);
    inst->resource_location = rt_strdup(&inst->rt, resourcePath ? resourcePath : "");
    inst->fmi = cb = (Callbacks *)rt_alloc(&inst->rt, 1, sizeof *cb);
    if (inst->rt.instance_name == NULL || inst->resource_location == NULL || cb == NULL) {
        release_instance(inst);
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    cb->logger = logMessage;
    cb->environment = instanceEnvironment;
    inst->rt.logger = deliver;
    inst->log_mask_initial = loggingOn ? LOG_ALL : 0u;
    inst->rt.log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    inst->model = model_new(&inst->rt);
    if (inst->model == NULL) {
        release_instance(inst);
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    refuse(logMessage, instanceEnvironment, "fmi3InstantiateModelExchange: this FMU supports "
           "Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
                                               fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse(logMessage, instanceEnvironment, "fmi3InstantiateScheduledExecution: this FMU "
           "supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c)
{
    if (c != NULL) release_instance((Instance *)c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(MASK_Init, "fmi3EnterInitializationMode");
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) FAIL("startTime = %g must be finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        FAIL("stopTime = %g must be >= startTime = %g", stopTime, startTime);
    inst->start_time = startTime;
    inst->time = startTime;
    inst->stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->phase = PHASE_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    BEGIN(MASK_ExitInit, "fmi3ExitInitializationMode");
    if (model_initialize(inst->model, inst->start_time) != STATUS_OK)
        FAIL("invalid parameters (see the messages above)");
    inst->time = inst->start_time;
    inst->last_step = 0.0;
    inst->steps = 0;
    inst->phase = PHASE_STEP;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    BEGIN(MASK_Terminate, "fmi3Terminate");
    inst->phase = PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    BEGIN(PHASE_LIVE, "fmi3Reset");
    model_reset(inst->model);
    inst->start_time = inst->stop_time = inst->time = inst->last_step = 0.0;
    inst->stop_time_defined = 0;
    inst->steps = 0;
    inst->rt.log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    return fmi3OK;
}

/* ---------------------------------------------------------------- variables */

static int initialized(const Instance *inst)
{
    return (inst->phase & (PHASE_INSTANTIATED | PHASE_INIT)) == 0;
}

static int lookup(VariableType type, fmi3ValueReference vr)
{
    for (int v = 0; v < MODEL_N_VARIABLES; ++v)
        if (model_variables[v].type == type && model_variables[v].vr3 == vr) return v;
    return -1;
}

/* Resolves every value reference and checks that they take exactly nValues values
 * (time, value reference 0, is one Float64 when `with_time`).  Returns 0 or logs. */
static int resolve(Instance *inst, VariableType type, const char *type_name,
                   const fmi3ValueReference vr[], size_t nvr, size_t nValues, int with_time,
                   int setting)
{
    size_t need = 0;
    if (nvr > 0 && vr == NULL) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "valueReferences is NULL with "
               "nValueReferences = %lu", (unsigned long)nvr);
        return -1;
    }
    for (size_t i = 0; i < nvr; ++i) {
        int v;
        const VariableInfo *info;
        if (with_time && vr[i] == VR_TIME) {
            if (setting) {
                rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "time (value reference 0) "
                       "is the independent variable and cannot be set");
                return -1;
            }
            need += 1;
            continue;
        }
        v = lookup(type, vr[i]);
        if (v < 0) {
            rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "unknown value reference %u (no "
                   "%s variable has it)", vr[i], type_name);
            return -1;
        }
        info = &model_variables[v];
        if (setting && info->causality == CAUSALITY_OUTPUT) {
            rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "value reference %u is an output "
                   "(%s) and cannot be set", vr[i], info->name);
            return -1;
        }
        if (setting && info->variability == VARIABILITY_FIXED && initialized(inst)) {
            rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "%s is a fixed parameter (value "
                   "reference %u); it can only be set before fmi3ExitInitializationMode",
                   info->name, vr[i]);
            return -1;
        }
        need += info->size;
    }
    if (need != nValues) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "nValues = %lu, but the value "
               "references take %lu values", (unsigned long)nValues, (unsigned long)need);
        return -1;
    }
    return 0;
}

#define CHECK_VALUES() do { \
    if (nValues > 0 && values == NULL) FAIL("values is NULL with nValues = %lu", \
                                            (unsigned long)nValues); } while (0)

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    Message msg;
    size_t k = 0;
    BEGIN(MASK_Get, "fmi3GetFloat64");
    CHECK_VALUES();
    if (resolve(inst, TYPE_FLOAT64, "Float64", vr, nvr, nValues, 1, 0) != 0)
        return instance_fail(inst);
    for (size_t i = 0; i < nvr; ++i) {
        int v;
        if (vr[i] == VR_TIME) {
            values[k++] = inst->time;
            continue;
        }
        v = lookup(TYPE_FLOAT64, vr[i]);
        for (unsigned e = 0; e < model_variables[v].size; ++e)
            if (model_get_float64(inst->model, v, e, initialized(inst), &values[k++], &msg)
                != STATUS_OK)
                FAIL("%s", msg.text);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    Message msg;
    size_t k = 0;
    BEGIN(MASK_Set, "fmi3SetFloat64");
    CHECK_VALUES();
    if (resolve(inst, TYPE_FLOAT64, "Float64", vr, nvr, nValues, 1, 1) != 0)
        return instance_fail(inst);
    for (size_t i = 0; i < nvr; ++i) {
        int v = lookup(TYPE_FLOAT64, vr[i]);
        for (unsigned e = 0; e < model_variables[v].size; ++e, ++k)
            if (model_check_float64(inst->model, v, e, values[k], &msg) != STATUS_OK)
                FAIL("%s", msg.text);
    }
    k = 0;
    for (size_t i = 0; i < nvr; ++i) {
        int v = lookup(TYPE_FLOAT64, vr[i]);
        for (unsigned e = 0; e < model_variables[v].size; ++e, ++k)
            model_set_float64(inst->model, v, e, values[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    Message msg;
    size_t k = 0;
    BEGIN(MASK_Get, "fmi3GetInt32");
    CHECK_VALUES();
    if (resolve(inst, TYPE_INT32, "Int32", vr, nvr, nValues, 0, 0) != 0) return instance_fail(inst);
    for (size_t i = 0; i < nvr; ++i) {
        int v = lookup(TYPE_INT32, vr[i]);
        for (unsigned e = 0; e < model_variables[v].size; ++e)
            if (model_get_int32(inst->model, v, e, initialized(inst), &values[k++], &msg)
                != STATUS_OK)
                FAIL("%s", msg.text);
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    Message msg;
    size_t k = 0;
    BEGIN(MASK_Set, "fmi3SetInt32");
    CHECK_VALUES();
    if (resolve(inst, TYPE_INT32, "Int32", vr, nvr, nValues, 0, 1) != 0) return instance_fail(inst);
    for (size_t i = 0; i < nvr; ++i) {
        int v = lookup(TYPE_INT32, vr[i]);
        for (unsigned e = 0; e < model_variables[v].size; ++e, ++k)
            if (model_check_int32(inst->model, v, e, values[k], &msg) != STATUS_OK)
                FAIL("%s", msg.text);
    }
    k = 0;
    for (size_t i = 0; i < nvr; ++i) {
        int v = lookup(TYPE_INT32, vr[i]);
        for (unsigned e = 0; e < model_variables[v].size; ++e, ++k)
            model_set_int32(inst->model, v, e, values[k]);
    }
    return fmi3OK;
}

/* Types this FMU has no variables of: only empty calls succeed. */
static fmi3Status no_variables(fmi3Instance c, int mask, const char *f,
                               const fmi3ValueReference vr[], size_t nvr)
{
    BEGIN(mask, f);
    if (nvr > 0 && vr == NULL) FAIL("valueReferences is NULL with nValueReferences = %lu",
                                    (unsigned long)nvr);
    if (nvr > 0) FAIL("unknown value reference %u (this FMU has no such variables)", vr[0]);
    return fmi3OK;
}

#define NO_VARIABLES(Type, type) \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
                             type values[], size_t nValues) \
    { \
        (void)values; (void)nValues; \
        return no_variables(c, MASK_Get, "fmi3Get" #Type, vr, nvr); \
    } \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
                             const type values[], size_t nValues) \
    { \
        (void)values; (void)nValues; \
        return no_variables(c, MASK_Set, "fmi3Set" #Type, vr, nvr); \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(Boolean, fmi3Boolean)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(c, MASK_Get, "fmi3GetBinary", vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(c, MASK_Set, "fmi3SetBinary", vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)values;
    return no_variables(c, MASK_Get, "fmi3GetClock", vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)values;
    return no_variables(c, MASK_Set, "fmi3SetClock", vr, nvr);
}

/* ---------------------------------------------------------------- FMU states */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3GetFMUState");
    if (FMUState == NULL) FAIL("FMUState is NULL");
    return check(inst, fmu_state_get(inst, (FmuState **)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3SetFMUState");
    return check(inst, fmu_state_set(inst, (FmuState *)FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3FreeFMUState");
    if (FMUState == NULL) return fmi3OK;
    return check(inst, fmu_state_free(inst, (FmuState **)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    BEGIN(PHASE_LIVE, "fmi3SerializedFMUStateSize");
    if (size == NULL) FAIL("size is NULL");
    if (!fmu_state_check(inst, (FmuState *)FMUState)) return instance_fail(inst);
    fmu_state_bytes((FmuState *)FMUState, size);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    const unsigned char *bytes;
    size_t need;
    BEGIN(PHASE_LIVE, "fmi3SerializeFMUState");
    if (!fmu_state_check(inst, (FmuState *)FMUState)) return instance_fail(inst);
    if (serializedState == NULL) FAIL("the byte array is NULL");
    bytes = fmu_state_bytes((FmuState *)FMUState, &need);
    if (size != need) FAIL("size = %lu, but the state needs %lu bytes "
                           "(fmi3SerializedFMUStateSize)", (unsigned long)size,
                           (unsigned long)need);
    memcpy(serializedState, bytes, need);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3DeserializeFMUState");
    if (FMUState == NULL) FAIL("FMUState is NULL");
    return check(inst, fmu_state_from_bytes(inst, serializedState, size,
                                            (FmuState **)FMUState));
}

/* ---------------------------------------------------------------- simulating */

static double comm_tolerance(const Instance *inst, double h)
{
    return 1e-9 * fmax(h, inst->last_step) + 16.0 * DBL_EPSILON * fabs(inst->time);
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    const double t = currentCommunicationPoint, h = communicationStepSize;
    BEGIN(MASK_DoStep, "fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL)
        FAIL("eventHandlingNeeded, terminateSimulation, earlyReturn and lastSuccessfulTime "
             "must not be NULL");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->time;
    if (!(h > 0.0) || !isfinite(h))
        FAIL("communicationStepSize = %g must be a finite number > 0", h);
    if (!isfinite(t) || fabs(t - inst->time) > comm_tolerance(inst, h))
        FAIL("currentCommunicationPoint = %.17g, expected %.17g (the end of the previous "
             "step)", t, inst->time);
    if (!(t + h > t) || !(t + h > inst->time))
        FAIL("communicationStepSize = %g is too small to advance the time %.17g", h, t);
    if (!isfinite(t + h)) FAIL("t + h = %g is not finite", t + h);
    if (inst->stop_time_defined && t + h > inst->stop_time + comm_tolerance(inst, h))
        FAIL("the step to %.17g passes stopTime = %.17g", t + h, inst->stop_time);
    if (model_do_step(inst->model, t, h) != STATUS_OK) return instance_fail(inst);
    inst->time = t + h;
    inst->last_step = h;
    inst->steps++;
    *lastSuccessfulTime = inst->time;
    return fmi3OK;
}

/* ---------------------------------------------------------------- not supported */

static fmi3Status unsupported(fmi3Instance c, const char *f, const char *why)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi3Error;
    inst->rt.caller = f;
    rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "not supported (%s)", why);
    return fmi3Error;
}

#define CS_ONLY "this FMU is Co-Simulation only, without event mode"

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterEventMode", CS_ONLY);
}

fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterStepMode", CS_ONLY);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies",
                       "providesPerElementDependencies = false");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies",
                       "providesPerElementDependencies = false");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(c, "fmi3GetDirectionalDerivative",
                       "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    return unsupported(c, "fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

#define NO_CLOCKS "this FMU has no clocks"

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    return unsupported(c, "fmi3EvaluateDiscreteStates", CS_ONLY);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(c, "fmi3UpdateDiscreteStates", CS_ONLY);
}

#define ME_ONLY "Model Exchange is not supported"

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterContinuousTimeMode", ME_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi3CompletedIntegratorStep", ME_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    (void)time;
    return unsupported(c, "fmi3SetTime", ME_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(c, "fmi3SetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(c, "fmi3GetContinuousStateDerivatives", ME_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(c, "fmi3GetEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(c, "fmi3GetContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(c, "fmi3GetNominalsOfContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(c, "fmi3GetNumberOfEventIndicators", ME_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(c, "fmi3GetNumberOfContinuousStates", ME_ONLY);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(c, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition", "Scheduled Execution is not supported");
}
