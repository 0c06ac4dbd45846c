/* Switched linear plant with a delayed input, dX/dt = A_sigma X + B_sigma u(t - D).
 *
 * The dimensions, the GUID, the start values and the variable table come from config.h,
 * which the Python builder (fmus/build.py) generates next to these sources.  Everything
 * an instance owns lives in struct Model; there is no global mutable state.
 */
#ifndef SWDELAY_PLANT_H
#define SWDELAY_PLANT_H

#include <stddef.h>
#include <stdint.h>

#include "linalg.h"
#include "model.h"

#if !defined(PLANT_N) || !defined(PLANT_M) || !defined(PLANT_P)
#error "config.h must define PLANT_N, PLANT_M and PLANT_P"
#endif
#if PLANT_N < 1 || PLANT_M < 1 || PLANT_P < 1
#error "PLANT_N, PLANT_M and PLANT_P must be >= 1"
#endif

#define PLANT_K (PLANT_N + PLANT_M)   /* size of the augmented matrix [[A, B], [0, 0]] */
#define PLANT_CACHE_SLOTS 4           /* cached (Phi, Gamma) per mode, keyed by piece length */

typedef struct {
    double D;
    double max_state_norm;
    double A[PLANT_P][PLANT_N][PLANT_N];
    double B[PLANT_P][PLANT_N][PLANT_M];
    double x0[PLANT_N];
    double u_history[PLANT_M];
    int32_t integrator;
    int32_t max_buffer_samples;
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

struct Model {
    Runtime *rt;
    PlantParams par;
    int32_t sigma;
    double u[PLANT_M];          /* the input set by the importer for the coming step */
    double x[PLANT_N];
    double u_delayed[PLANT_M];  /* the input acting on the plant now */
    DelayBuffer buf;

    ExpCacheEntry cache[PLANT_P][PLANT_CACHE_SLOTS];
    uint64_t cache_clock;
    double work[PLANT_EXPM_WORK * PLANT_K * PLANT_K];
    int pivots[PLANT_K];
};

#define plant_validate_params SWD_NAME(plant_validate_params)
#define plant_clear_cache SWD_NAME(plant_clear_cache)
#define plant_free_buffer SWD_NAME(plant_free_buffer)

/* model.c, shared with state.c */
int plant_validate_params(const Model *m, const PlantParams *par, int log);
void plant_clear_cache(Model *m);
void plant_free_buffer(Model *m);

#endif
