/* The instance the generic FMI glue hands to importers: runtime, FMI state, time, the
 * model, and the FMU states it created; and what the FMI 2 and FMI 3 glue do alike with it
 * (instance.c: creation, the state machine, logging set-up, experiment times, the step
 * checks, settable variables, FMU-state serialization, refusals).  Like the Reference
 * FMUs' cosimulation.c, the version files (fmi2Functions.c, fmi3Functions.c) keep only
 * what their standard spells differently: signatures, value references, messages. */
#ifndef SWD_INSTANCE_H
#define SWD_INSTANCE_H

#include <stdint.h>

#include "model.h"

/* Instance phases, one bit each for the allowed-state masks.  STEP is FMI 2's
 * StepComplete and FMI 3's StepMode. */
enum {
    PHASE_INSTANTIATED = 1 << 1,
    PHASE_INIT = 1 << 2,
    PHASE_STEP = 1 << 3,
    PHASE_STEP_IN_PROGRESS = 1 << 4,
    PHASE_STEP_FAILED = 1 << 5,
    PHASE_STEP_CANCELED = 1 << 6,
    PHASE_TERMINATED = 1 << 7,
    PHASE_ERROR = 1 << 8
};

#define PHASE_RUNNING (PHASE_STEP | PHASE_STEP_FAILED | PHASE_STEP_CANCELED | PHASE_TERMINATED)
#define PHASE_LIVE (PHASE_INSTANTIATED | PHASE_INIT | PHASE_RUNNING | PHASE_ERROR)

/* Allowed-state masks that FMI 2 and FMI 3 share. */
#define MASK_Get (PHASE_INIT | PHASE_RUNNING | PHASE_ERROR)
#define MASK_Set (PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP)
#define MASK_Terminate (PHASE_STEP | PHASE_STEP_FAILED | PHASE_STEP_CANCELED)
#define MASK_DoStep PHASE_STEP

typedef struct FmuState FmuState;

typedef struct {
    Runtime rt;                 /* first member: the logger finds the instance from it */
    int fmi_version;            /* 2 or 3: the standard whose names the messages use */
    char *resource_location;
    unsigned log_mask_initial;
    int phase;
    double start_time;
    double stop_time;
    int stop_time_defined;
    double time;                /* current communication point */
    double last_step;           /* size of the previous step, 0 before the first one */
    uint64_t steps;
    Model *model;
    FmuState *states;           /* FMU states created by this instance (freed with it) */
    void *fmi;                  /* the FMI version's own data (e.g. a copy of the callbacks) */
} Instance;

/* An FMI call that fails: the instance enters the error state; returns the error status
 * (3, the value of both fmi2Error and fmi3Error). */
static inline int instance_fail(Instance *inst)
{
    inst->phase = PHASE_ERROR;
    return STATUS_ERROR;
}

/* Log the reason, then fail (inside a glue function that has `inst`). */
#define FAIL(...) do { rt_error(&inst->rt, __VA_ARGS__); return instance_fail(inst); } \
                  while (0)

/* The start of every FMI function on `c` (an fmi2Component or fmi3Instance) allowed in
 * the phases `mask`: declares `inst`; an illegal call returns `error` untouched. */
#define INSTANCE_BEGIN(mask, name, error) \
    Instance *inst = instance_begin(c, (mask), (name)); \
    if (inst == NULL) return (error)

/* What instance_new takes from fmi2Instantiate or fmi3InstantiateCoSimulation. */
typedef struct {
    int fmi_version;
    const char *caller;                 /* the instantiating function, for messages */
    const char *name;                   /* instance name (checked by the caller) */
    const char *resource_location;      /* may be NULL */
    int logging_on;
    void *(*allocate)(size_t nobj, size_t size);   /* zero-filled, like calloc */
    void (*release)(void *p);
    RuntimeLogger logger;               /* delivers through inst->fmi */
    const void *fmi;                    /* the version's data, copied into inst->fmi */
    size_t fmi_size;
} InstanceSetup;

#define instance_new SWD_NAME(instance_new)
#define instance_free SWD_NAME(instance_free)
#define instance_begin SWD_NAME(instance_begin)
#define instance_status SWD_NAME(instance_status)
#define instance_set_debug_logging SWD_NAME(instance_set_debug_logging)
#define instance_setup_experiment SWD_NAME(instance_setup_experiment)
#define instance_exit_initialization SWD_NAME(instance_exit_initialization)
#define instance_reset SWD_NAME(instance_reset)
#define instance_initialized SWD_NAME(instance_initialized)
#define instance_check_settable SWD_NAME(instance_check_settable)
#define instance_settable SWD_NAME(instance_settable)
#define instance_no_variables SWD_NAME(instance_no_variables)
#define instance_state_size SWD_NAME(instance_state_size)
#define instance_serialize_state SWD_NAME(instance_serialize_state)
#define instance_do_step SWD_NAME(instance_do_step)
#define instance_refuse SWD_NAME(instance_refuse)

/* A new instance in phase Instantiated with its model at its start values; NULL when out
 * of memory (nothing is left allocated; the caller reports it). */
Instance *instance_new(const InstanceSetup *setup);
void instance_free(Instance *inst);
/* NULL-checks the instance and its phase against `mask` (logging "Illegal call sequence");
 * returns the instance, or NULL for the caller to return Error. */
Instance *instance_begin(void *c, int mask, const char *function);
/* A model status as the FMI status number; an error moves to the error state. */
int instance_status(Instance *inst, Status s);
/* fmi*SetDebugLogging: the categories of runtime.h (or all of them when n = 0). */
int instance_set_debug_logging(Instance *inst, int logging_on, size_t n,
                               const char *const categories[]);
/* fmi2SetupExperiment / the times of fmi3EnterInitializationMode. */
int instance_setup_experiment(Instance *inst, double start_time, int stop_time_defined,
                              double stop_time);
int instance_exit_initialization(Instance *inst);
/* fmi*Reset: the model at its start values, times cleared, logging as instantiated. */
void instance_reset(Instance *inst);
/* 1 after ExitInitializationMode (fixed parameters are then frozen). */
int instance_initialized(const Instance *inst);
/* Whether variable v may be set now (not an output; a fixed parameter only before
 * ExitInitializationMode); logs why not, naming it `name` and value reference vr.
 * Returns 0 or -1. */
int instance_check_settable(Instance *inst, int v, unsigned vr, const char *name);
/* instance_check_settable without the log: 1 if v may be set now, else 0 (a Set's cheap
 * test, so that the name of an element is formatted only for the error). */
int instance_settable(const Instance *inst, int v);
/* Get/Set of a type the FMU has no variables of: only empty calls succeed. */
int instance_no_variables(void *c, int mask, const char *function, const unsigned vr[],
                          size_t nvr);
/* fmi*SerializedFMUstateSize and fmi*SerializeFMUstate after their NULL checks;
 * `size_function` names the former in the message of a wrong size. */
int instance_state_size(Instance *inst, const FmuState *state, size_t *size);
int instance_serialize_state(Instance *inst, const FmuState *state, unsigned char *out,
                             size_t size, const char *size_function);
/* The checks of a communication step [t, t + h] and the model's step; time advances. */
int instance_do_step(Instance *inst, double t, double h);
/* A function this FMU does not provide: logs `why` and returns Error (3). */
int instance_refuse(void *c, const char *function, const char *why);

#define fmu_state_get SWD_NAME(fmu_state_get)
#define fmu_state_set SWD_NAME(fmu_state_set)
#define fmu_state_free SWD_NAME(fmu_state_free)
#define fmu_state_from_bytes SWD_NAME(fmu_state_from_bytes)
#define fmu_state_check SWD_NAME(fmu_state_check)
#define fmu_state_bytes SWD_NAME(fmu_state_bytes)
#define fmu_state_free_all SWD_NAME(fmu_state_free_all)

/* fmu_state.c: FMU states as serialized blobs (deep copies by construction). */
Status fmu_state_get(Instance *inst, FmuState **state);
Status fmu_state_set(Instance *inst, FmuState *state);
Status fmu_state_free(Instance *inst, FmuState **state);
Status fmu_state_from_bytes(Instance *inst, const unsigned char *bytes, size_t size,
                            FmuState **state);
int fmu_state_check(Instance *inst, const FmuState *state);
/* The serialized bytes of a checked state and their number. */
const unsigned char *fmu_state_bytes(const FmuState *state, size_t *size);
void fmu_state_free_all(Instance *inst);

#endif
