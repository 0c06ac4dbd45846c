/* The instance the generic FMI glue hands to importers: runtime, FMI state, time, the
 * model, and the FMU states it created.  Shared by the FMI 2 and FMI 3 glue. */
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

typedef struct FmuState FmuState;

typedef struct {
    Runtime rt;                 /* first member: the logger finds the instance from it */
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
