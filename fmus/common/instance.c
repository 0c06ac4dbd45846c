/* What the FMI 2 and FMI 3 glue do alike with an instance (see instance.h): creation and
 * release, the state machine, logging set-up, experiment times, the checks of a
 * communication step, settable variables, FMU-state serialization and refusals.  Every
 * message names the standard's own functions (FMI 2 or FMI 3, by inst->fmi_version).
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "instance.h"

static const char *phase_name(const Instance *inst)
{
    switch (inst->phase) {
    case PHASE_INSTANTIATED: return "Instantiated";
    case PHASE_INIT: return "InitializationMode";
    case PHASE_STEP: return inst->fmi_version == 2 ? "StepComplete" : "StepMode";
    case PHASE_STEP_FAILED: return "StepFailed";
    case PHASE_STEP_CANCELED: return "StepCanceled";
    case PHASE_TERMINATED: return "Terminated";
    case PHASE_ERROR: return "Error";
    default: return "unknown";
    }
}

/* ---------------------------------------------------------------- life cycle */

void instance_free(Instance *inst)
{
    void (*release)(void *) = inst->rt.release;
    fmu_state_free_all(inst);
    model_free(inst->model);
    rt_free(&inst->rt, inst->rt.instance_name);
    rt_free(&inst->rt, inst->resource_location);
    rt_free(&inst->rt, inst->fmi);
    release(inst);
}

Instance *instance_new(const InstanceSetup *setup)
{
    Instance *inst = (Instance *)setup->allocate(1, sizeof *inst);
    if (inst == NULL) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->fmi_version = setup->fmi_version;
    inst->rt.allocate = setup->allocate;
    inst->rt.release = setup->release;
    inst->rt.owner = inst;
    inst->rt.escape_hash = setup->fmi_version == 2;
    inst->rt.caller = setup->caller;
    inst->rt.instance_name = rt_strdup(&inst->rt, setup->name);
    inst->resource_location = rt_strdup(&inst->rt, setup->resource_location
                                        ? setup->resource_location : "");
    inst->fmi = rt_alloc(&inst->rt, 1, setup->fmi_size);
    if (inst->rt.instance_name == NULL || inst->resource_location == NULL
        || inst->fmi == NULL) {
        instance_free(inst);
        return NULL;
    }
    memcpy(inst->fmi, setup->fmi, setup->fmi_size);
    inst->rt.logger = setup->logger;
    inst->log_mask_initial = setup->logging_on ? LOG_ALL : 0u;
    inst->rt.log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
    inst->model = model_new(&inst->rt);
    if (inst->model == NULL) {
        instance_free(inst);
        return NULL;
    }
    return inst;
}

Instance *instance_begin(void *c, int mask, const char *function)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return NULL;
    inst->rt.caller = function;
    if (!(inst->phase & mask)) {
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "Illegal call sequence (the instance "
               "is in state %s)", phase_name(inst));
        return NULL;
    }
    return inst;
}

int instance_status(Instance *inst, Status s)
{
    if (s == STATUS_ERROR || s == STATUS_FATAL) return instance_fail(inst);
    return (int)s;
}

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

int instance_set_debug_logging(Instance *inst, int logging_on, size_t n,
                               const char *const categories[])
{
    unsigned mask = 0;
    if (n == 0) {
        inst->rt.log_mask = logging_on ? LOG_ALL : 0u;
        return STATUS_OK;
    }
    if (categories == NULL) FAIL("categories is NULL but nCategories = %lu", (unsigned long)n);
    for (size_t i = 0; i < n; ++i) {
        unsigned bit = category_bit(categories[i]);
        if (bit == 0) FAIL("unknown log category '%s'", categories[i] ? categories[i] : "(NULL)");
        mask |= bit;
    }
    inst->rt.log_mask = logging_on ? (inst->rt.log_mask | mask) : (inst->rt.log_mask & ~mask);
    return STATUS_OK;
}

int instance_setup_experiment(Instance *inst, double start_time, int stop_time_defined,
                              double stop_time)
{
    if (!isfinite(start_time)) FAIL("startTime = %g must be finite", start_time);
    if (stop_time_defined && !(stop_time >= start_time))
        FAIL("stopTime = %g must be >= startTime = %g", stop_time, start_time);
    inst->start_time = start_time;
    inst->time = start_time;
    inst->stop_time_defined = stop_time_defined ? 1 : 0;
    inst->stop_time = stop_time_defined ? stop_time : 0.0;
    return STATUS_OK;
}

int instance_exit_initialization(Instance *inst)
{
    if (model_initialize(inst->model, inst->start_time) != STATUS_OK)
        FAIL("invalid parameters (see the messages above)");
    inst->time = inst->start_time;
    inst->last_step = 0.0;
    inst->steps = 0;
    inst->phase = PHASE_STEP;
    return STATUS_OK;
}

void instance_reset(Instance *inst)
{
    model_reset(inst->model);
    inst->start_time = 0.0;
    inst->stop_time = 0.0;
    inst->stop_time_defined = 0;
    inst->time = 0.0;
    inst->last_step = 0.0;
    inst->steps = 0;
    inst->rt.log_mask = inst->log_mask_initial;
    inst->phase = PHASE_INSTANTIATED;
}

/* ---------------------------------------------------------------- variables */

int instance_initialized(const Instance *inst)
{
    return (inst->phase & (PHASE_INSTANTIATED | PHASE_INIT)) == 0;
}

int instance_settable(const Instance *inst, int v)
{
    const VariableInfo *info = &model_variables[v];
    return info->causality != CAUSALITY_OUTPUT
           && !(info->variability == VARIABILITY_FIXED && instance_initialized(inst));
}

int instance_check_settable(Instance *inst, int v, unsigned vr, const char *name)
{
    if (instance_settable(inst, v)) return 0;
    if (model_variables[v].causality == CAUSALITY_OUTPUT)
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "value reference %u is an output (%s) "
               "and cannot be set", vr, name);
    else
        rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "%s is a fixed parameter (value "
               "reference %u); it can only be set before fmi%dExitInitializationMode", name, vr,
               inst->fmi_version);
    return -1;
}

int instance_no_variables(void *c, int mask, const char *function, const unsigned vr[],
                          size_t nvr)
{
    INSTANCE_BEGIN(mask, function, STATUS_ERROR);
    if (nvr > 0 && vr == NULL) {
        if (inst->fmi_version == 2) FAIL("vr is NULL with nvr = %lu", (unsigned long)nvr);
        FAIL("valueReferences is NULL with nValueReferences = %lu", (unsigned long)nvr);
    }
    if (nvr > 0) FAIL("unknown value reference %u (this FMU has no such variables)", vr[0]);
    return STATUS_OK;
}

/* ---------------------------------------------------------------- FMU states */

int instance_state_size(Instance *inst, const FmuState *state, size_t *size)
{
    if (size == NULL) FAIL("size is NULL");
    if (!fmu_state_check(inst, state)) return instance_fail(inst);
    fmu_state_bytes(state, size);
    return STATUS_OK;
}

int instance_serialize_state(Instance *inst, const FmuState *state, unsigned char *out,
                             size_t size, const char *size_function)
{
    const unsigned char *bytes;
    size_t need;
    if (!fmu_state_check(inst, state)) return instance_fail(inst);
    if (out == NULL) FAIL("the byte array is NULL");
    bytes = fmu_state_bytes(state, &need);
    if (size != need) FAIL("size = %lu, but the state needs %lu bytes (%s)",
                           (unsigned long)size, (unsigned long)need, size_function);
    memcpy(out, bytes, need);
    return STATUS_OK;
}

/* ---------------------------------------------------------------- simulating */

/* How far a communication point may be from the expected one (rounding of t + h). */
static double comm_tolerance(const Instance *inst, double h)
{
    return 1e-9 * fmax(h, inst->last_step) + 16.0 * DBL_EPSILON * fabs(inst->time);
}

int instance_do_step(Instance *inst, double t, double h)
{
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
    return STATUS_OK;
}

int instance_refuse(void *c, const char *function, const char *why)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return STATUS_ERROR;
    inst->rt.caller = function;
    rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "%s", why);
    return STATUS_ERROR;
}
