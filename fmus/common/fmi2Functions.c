/* Generic FMI 2.0 Co-Simulation glue: the standard's functions, its scalar value
 * references and its messages, on the instance of instance.c (state machine, logging
 * set-up, times, step checks, FMU states).  It knows no model: variables go through the
 * table model_variables and the functions of model.h.  The functions it refuses
 * (derivatives, Model Exchange) are in fmi2Unsupported.c.
 *
 * Every function first checks its allowed-state mask (FMI 2.0.4 section 4.2.4); an illegal
 * call logs "Illegal call sequence" and returns fmi2Error without touching the instance.
 * Any other fmi2Error moves the instance to the error state, from which only Get*,
 * Get/SetFMUstate, serialization, Reset and FreeInstance are accepted.
 */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "instance.h"

#define MASK_SetupExperiment PHASE_INSTANTIATED
#define MASK_EnterInitializationMode PHASE_INSTANTIATED
#define MASK_ExitInitializationMode PHASE_INIT
#define MASK_CancelStep PHASE_STEP_IN_PROGRESS
#define MASK_Status (PHASE_STEP | PHASE_STEP_IN_PROGRESS | PHASE_STEP_FAILED \
                     | PHASE_STEP_CANCELED | PHASE_TERMINATED)

#define BEGIN(mask, name) INSTANCE_BEGIN(mask, name, fmi2Error)

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
} Callbacks;

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN(PHASE_LIVE, "fmi2SetDebugLogging");
    return instance_set_debug_logging(inst, loggingOn, nCategories, categories);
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

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Callbacks cb;
    InstanceSetup setup;
    Instance *inst;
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
    cb.logger = functions->logger;
    cb.environment = functions->componentEnvironment;
    setup = (InstanceSetup){2, "fmi2Instantiate", instanceName, fmuResourceLocation, loggingOn,
                            functions->allocateMemory, functions->freeMemory, deliver, &cb,
                            sizeof cb};
    inst = instance_new(&setup);
    if (inst == NULL)
        return instantiate_fail(functions, instanceName, "fmi2Instantiate: out of memory");
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c != NULL) instance_free((Instance *)c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(MASK_SetupExperiment, "fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    return instance_setup_experiment(inst, startTime, stopTimeDefined, stopTime);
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
    return instance_exit_initialization(inst);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(MASK_Terminate, "fmi2Terminate");
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(PHASE_LIVE, "fmi2Reset");
    instance_reset(inst);
    return fmi2OK;
}

/* ---------------------------------------------------------------- variables */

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

/* The variable a Set may write through vr (instance_check_settable), or -1 (logged). */
static int settable(Instance *inst, VariableType type, const char *type_name,
                    fmi2ValueReference vr, unsigned *element)
{
    char name[96];
    int v = lookup(type, vr, element);
    if (v < 0) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "unknown value reference %u (no %s "
               "variable has it)", vr, type_name);
        return -1;
    }
    if (instance_settable(inst, v)) return v;
    /* the element's name is formatted only here: snprintf per Set cost more than the step */
    instance_check_settable(inst, v, vr, element_name(&model_variables[v], *element, name,
                                                      sizeof name));
    return -1;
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
        if (model_get_float64(inst->model, v, e, instance_initialized(inst), &value[i], &msg) != STATUS_OK)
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
        if (model_get_int32(inst->model, v, e, instance_initialized(inst), &got, &msg) != STATUS_OK)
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
    return instance_no_variables(c, mask, f, vr, nvr);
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
    BEGIN(PHASE_LIVE, "fmi2GetFMUstate");
    if (FMUstate == NULL) FAIL("FMUstate is NULL");
    return instance_status(inst, fmu_state_get(inst, (FmuState **)FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN(PHASE_LIVE, "fmi2SetFMUstate");
    return instance_status(inst, fmu_state_set(inst, (FmuState *)FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(PHASE_LIVE, "fmi2FreeFMUstate");
    if (FMUstate == NULL) return fmi2OK;
    return instance_status(inst, fmu_state_free(inst, (FmuState **)FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN(PHASE_LIVE, "fmi2SerializedFMUstateSize");
    return instance_state_size(inst, (FmuState *)FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serialized[],
                                 size_t size)
{
    BEGIN(PHASE_LIVE, "fmi2SerializeFMUstate");
    return instance_serialize_state(inst, (FmuState *)FMUstate, (unsigned char *)serialized,
                                    size, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    BEGIN(PHASE_LIVE, "fmi2DeSerializeFMUstate");
    if (FMUstate == NULL) FAIL("FMUstate is NULL");
    return instance_status(inst, fmu_state_from_bytes(inst, (const unsigned char *)serializedState, size,
                                            (FmuState **)FMUstate));
}

/* ---------------------------------------------------------------- simulating */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN(MASK_DoStep, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return instance_do_step(inst, currentCommunicationPoint, communicationStepSize);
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
