/* Generic FMI 3.0 Co-Simulation glue: the standard's functions, its array value
 * references and its messages, on the same instance (instance.c), model interface
 * (model.h) and FMU-state blob (fmu_state.c) as the FMI 2 glue.  It knows no model.
 *
 * Arrays are FMI 3 arrays: a value reference names a whole variable, which takes
 * model_variables[v].size consecutive values (row-major); value reference 0 is `time`.
 * An illegal call logs "Illegal call sequence" and returns fmi3Error without touching the
 * instance; any other fmi3Error moves the instance to the error state.  Co-Simulation
 * only, without event mode, configuration mode, clocks or derivatives: those functions
 * are in fmi3Unsupported.c.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "instance.h"

#define VR_TIME 0u

#define MASK_Init PHASE_INSTANTIATED
#define MASK_ExitInit PHASE_INIT

#define BEGIN(mask, name) INSTANCE_BEGIN(mask, name, fmi3Error)

typedef struct {
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment environment;
} Callbacks;

/* ---------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    BEGIN(PHASE_LIVE, "fmi3SetDebugLogging");
    return instance_set_debug_logging(inst, loggingOn, nCategories, categories);
}

static void deliver(const Runtime *rt, Status status, const char *category, const char *message)
{
    const Callbacks *cb = (const Callbacks *)((const Instance *)rt->owner)->fmi;
    if (cb->logger != NULL) cb->logger(cb->environment, (fmi3Status)status, category, message);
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
    Callbacks cb = {logMessage, instanceEnvironment};
    InstanceSetup setup = {3, "fmi3InstantiateCoSimulation", instanceName, resourcePath,
                           loggingOn, calloc, free, deliver, &cb, sizeof cb};
    Instance *inst;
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
    inst = instance_new(&setup);
    if (inst == NULL)
        refuse(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: out of memory");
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
    if (c != NULL) instance_free((Instance *)c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(MASK_Init, "fmi3EnterInitializationMode");
    (void)toleranceDefined;
    (void)tolerance;
    if (instance_setup_experiment(inst, startTime, stopTimeDefined, stopTime) != STATUS_OK)
        return fmi3Error;
    inst->phase = PHASE_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    BEGIN(MASK_ExitInit, "fmi3ExitInitializationMode");
    return instance_exit_initialization(inst);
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
    instance_reset(inst);
    return fmi3OK;
}

/* ---------------------------------------------------------------- variables */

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
        if (setting && instance_check_settable(inst, v, vr[i], info->name) != 0) return -1;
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
            if (model_get_float64(inst->model, v, e, instance_initialized(inst), &values[k++], &msg)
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
            if (model_get_int32(inst->model, v, e, instance_initialized(inst), &values[k++], &msg)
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
    return instance_no_variables(c, mask, f, vr, nvr);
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
    return instance_status(inst, fmu_state_get(inst, (FmuState **)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3SetFMUState");
    return instance_status(inst, fmu_state_set(inst, (FmuState *)FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3FreeFMUState");
    if (FMUState == NULL) return fmi3OK;
    return instance_status(inst, fmu_state_free(inst, (FmuState **)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    BEGIN(PHASE_LIVE, "fmi3SerializedFMUStateSize");
    return instance_state_size(inst, (FmuState *)FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    BEGIN(PHASE_LIVE, "fmi3SerializeFMUState");
    return instance_serialize_state(inst, (FmuState *)FMUState, serializedState, size,
                                    "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    BEGIN(PHASE_LIVE, "fmi3DeserializeFMUState");
    if (FMUState == NULL) FAIL("FMUState is NULL");
    return instance_status(inst, fmu_state_from_bytes(inst, serializedState, size,
                                            (FmuState **)FMUState));
}

/* ---------------------------------------------------------------- simulating */

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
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
    if (instance_do_step(inst, currentCommunicationPoint, communicationStepSize) != STATUS_OK)
        return fmi3Error;
    *lastSuccessfulTime = inst->time;
    return fmi3OK;
}
