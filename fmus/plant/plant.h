/* Switched linear plant with a delayed input, dX/dt = A_sigma X + B_sigma u(t - D).
 *
 * The dimensions, the GUID and the start values come from plant_config.h, which the
 * Python builder (fmus/build.py) writes next to these sources.  Everything an instance
 * owns lives in PlantInstance; there is no global mutable state.
 */
#ifndef SWDELAY_PLANT_H
#define SWDELAY_PLANT_H

#include <stddef.h>
#include <stdint.h>

#include "fmi2Functions.h"
#include "plant_config.h"

#if !defined(PLANT_N) || !defined(PLANT_M) || !defined(PLANT_P) || !defined(PLANT_GUID)
#error "plant_config.h must define PLANT_N, PLANT_M, PLANT_P and PLANT_GUID"
#endif
#if PLANT_N < 1 || PLANT_M < 1 || PLANT_P < 1
#error "PLANT_N, PLANT_M and PLANT_P must be >= 1"
#endif

#define PLANT_K (PLANT_N + PLANT_M)   /* size of the augmented matrix [[A, B], [0, 0]] */
#define PLANT_CACHE_SLOTS 4           /* cached (Phi, Gamma) per mode, keyed by piece length */
#define PLANT_EXPM_WORK 9             /* K x K scratch matrices used by plant_expm */

/* Value references (see readme.md): Real variables, in this order. */
#define VR_X          0u
#define VR_U_DELAYED  (VR_X + PLANT_N)
#define VR_U          (VR_U_DELAYED + PLANT_M)
#define VR_D          (VR_U + PLANT_M)
#define VR_MAX_NORM   (VR_D + 1u)
#define VR_X0         (VR_MAX_NORM + 1u)
#define VR_U_HISTORY  (VR_X0 + PLANT_N)
#define VR_A          (VR_U_HISTORY + PLANT_M)
#define VR_B          (VR_A + PLANT_P * PLANT_N * PLANT_N)
#define VR_REAL_END   (VR_B + PLANT_P * PLANT_N * PLANT_M)
/* Integer variables. */
#define VR_SIGMA       0u
#define VR_INTEGRATOR  1u
#define VR_MAX_BUFFER  2u
#define VR_INTEGER_END 3u

#define INTEGRATOR_EXACT 1
#define INTEGRATOR_EULER 2

/* Hard limit of max_buffer_samples, far below any size_t overflow of the buffer size. */
#define PLANT_MAX_BUFFER_LIMIT 100000000

/* Instance phases (FMI 2 Co-Simulation states), one bit each for the allowed-state masks. */
enum {
    PHASE_START_END = 1 << 0,
    PHASE_INSTANTIATED = 1 << 1,
    PHASE_INIT = 1 << 2,
    PHASE_STEP_COMPLETE = 1 << 3,
    PHASE_STEP_IN_PROGRESS = 1 << 4,
    PHASE_STEP_FAILED = 1 << 5,
    PHASE_STEP_CANCELED = 1 << 6,
    PHASE_TERMINATED = 1 << 7,
    PHASE_ERROR = 1 << 8,
    PHASE_FATAL = 1 << 9
};

/* Log categories declared in modelDescription.xml. */
enum {
    LOG_EVENTS = 1 << 0,
    LOG_STATUS_WARNING = 1 << 1,
    LOG_STATUS_DISCARD = 1 << 2,
    LOG_STATUS_ERROR = 1 << 3,
    LOG_STATUS_FATAL = 1 << 4,
    LOG_ALL = (1 << 5) - 1
};

typedef struct {
    double D;
    double max_state_norm;
    double A[PLANT_P][PLANT_N][PLANT_N];
    double B[PLANT_P][PLANT_N][PLANT_M];
    double x0[PLANT_N];
    double u_history[PLANT_M];
    int integrator;
    int max_buffer_samples;
} PlantParams;

/* The delay line: inputs u_j with the time a_j = t_j + D from which they act on the plant.
 * Entries [head, head + count) are live and a_j increases strictly. */
typedef struct {
    double *applied_from;   /* capacity entries */
    double *values;         /* capacity * PLANT_M entries */
    size_t head;
    size_t count;
    size_t capacity;
} DelayBuffer;

typedef struct {
    double length;          /* piece length the entry was computed for (exact key) */
    double Phi[PLANT_N][PLANT_N];
    double Gamma[PLANT_N][PLANT_M];
    uint64_t used;          /* LRU clock, 0 = empty slot */
} ExpCacheEntry;

typedef struct PlantState PlantState;

typedef struct {
    fmi2CallbackFunctions cb;   /* copied: the caller's struct is valid only during Instantiate */
    char *instance_name;
    char *resource_location;
    unsigned log_mask;
    unsigned log_mask_initial;

    int phase;
    PlantParams par;
    double start_time;
    double stop_time;
    int stop_time_defined;
    double time;                /* current communication point */
    double last_step;           /* size of the previous step, 0 before the first one */
    uint64_t steps;
    int sigma;
    double u[PLANT_M];          /* the input set by the importer for the coming step */
    double x[PLANT_N];
    double u_delayed[PLANT_M];  /* the input acting on the plant at `time` */
    DelayBuffer buf;

    ExpCacheEntry cache[PLANT_P][PLANT_CACHE_SLOTS];
    uint64_t cache_clock;
    double work[PLANT_EXPM_WORK][PLANT_K * PLANT_K];
    int pivots[PLANT_K];

    PlantState *states;         /* FMU states created by this instance (freed with it) */
} PlantInstance;

/* linalg.c */
int plant_expm(const double *M, int k, double *E, double work[][PLANT_K * PLANT_K], int *piv);

/* model.c */
void plant_log(PlantInstance *inst, fmi2Status status, unsigned category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
void *plant_alloc(PlantInstance *inst, size_t nobj, size_t size);
void plant_free(PlantInstance *inst, void *p);
void plant_default_params(PlantParams *par);
void plant_reset_model(PlantInstance *inst);
int plant_validate_params(PlantInstance *inst, const PlantParams *par, int log);
fmi2Status plant_initialize(PlantInstance *inst);
fmi2Status plant_do_step(PlantInstance *inst, double t, double h);
void plant_clear_cache(PlantInstance *inst);
void plant_free_buffer(PlantInstance *inst);

/* state.c: FMU states and serialization */
struct PlantState {
    uint64_t magic;
    PlantInstance *owner;
    unsigned char *blob;
    size_t size;
    size_t capacity;
    PlantState *next;
    PlantState *prev;
};
size_t plant_serialized_size(const PlantInstance *inst);
void plant_serialize(const PlantInstance *inst, unsigned char *out);
fmi2Status plant_deserialize(PlantInstance *inst, const unsigned char *blob, size_t size,
                             int apply, const char *caller);
fmi2Status plant_state_get(PlantInstance *inst, PlantState **state);
fmi2Status plant_state_set(PlantInstance *inst, PlantState *state);
fmi2Status plant_state_free(PlantInstance *inst, PlantState **state);
fmi2Status plant_state_from_bytes(PlantInstance *inst, const unsigned char *bytes, size_t size,
                                  PlantState **state);
int plant_state_check(PlantInstance *inst, const PlantState *state, const char *caller);
void plant_free_all_states(PlantInstance *inst);

#endif
