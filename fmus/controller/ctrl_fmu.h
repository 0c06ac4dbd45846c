/* The controller FMU's model (model.c, model_state.c): the variable stores, the core and
 * the bookkeeping of the sample at the current communication point. */
#ifndef SWDELAY_CTRL_FMU_H
#define SWDELAY_CTRL_FMU_H

#include <stddef.h>
#include <stdint.h>

#include "model.h"
#include "predictor.h"

#if !defined(CTRL_FMU_KIND) || !defined(CTRL_FMU_N) || !defined(CTRL_FMU_M) \
    || !defined(CTRL_FMU_P) || !defined(CTRL_FMU_L)
#error "config.h must define CTRL_FMU_KIND, CTRL_FMU_N, CTRL_FMU_M, CTRL_FMU_P and CTRL_FMU_L"
#endif

struct Model {
    Runtime *rt;
    double f[CTRL_FMU_N_FLOAT];     /* every Float64 variable, at ctrl_fmu_offsets[var] */
    int32_t i[CTRL_FMU_N_INT];      /* every Int32 variable */
    ctrl_controller *ctrl;          /* created at initialization */
    int64_t k;                      /* index of the current communication point */
    int fresh;                      /* an input was set at the current point */
    int computed;                   /* u_k computed tentatively (undo holds the state before) */
    int broken;                     /* an undo failed (never expected) */
    unsigned char *undo;
    size_t undo_size;
    size_t undo_cap;
};

#define ctrl_fmu_offsets SWD_NAME(ctrl_fmu_offsets)
#define ctrl_fmu_find SWD_NAME(ctrl_fmu_find)
#define ctrl_fmu_create SWD_NAME(ctrl_fmu_create)
#define ctrl_fmu_show_history SWD_NAME(ctrl_fmu_show_history)
#define ctrl_fmu_reserve_undo SWD_NAME(ctrl_fmu_reserve_undo)
#define ctrl_fmu_free_core SWD_NAME(ctrl_fmu_free_core)

extern const unsigned ctrl_fmu_offsets[MODEL_N_VARIABLES];
int ctrl_fmu_find(const char *name);
/* A core from the parameters in the stores (every problem logged); NULL if refused. */
ctrl_controller *ctrl_fmu_create(const Runtime *rt, const double *f, const int32_t *i);
void ctrl_fmu_show_history(Model *m);
int ctrl_fmu_reserve_undo(Model *m, size_t size);
/* Free the core and the undo buffer (back to "not initialized"). */
void ctrl_fmu_free_core(Model *m);

#endif
