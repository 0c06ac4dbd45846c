/* The interface between the generic FMI glue (fmi2Functions.c, fmi3Functions.c and the
 * instance they share, instance.c) and a model.  The glue owns the FMI state machine, time, argument checks, logging set-up and
 * FMU-state objects; the model owns its variables and equations and implements every
 * function declared below.
 *
 * config.h, generated per FMU by the Python builder, defines MODEL_GUID,
 * MODEL_N_VARIABLES and MODEL_VARIABLE_TABLE (one VariableInfo initializer per variable),
 * plus whatever the model itself needs.
 */
#ifndef SWD_MODEL_H
#define SWD_MODEL_H

#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "config.h"
#include "runtime.h"

#if !defined(MODEL_GUID) || !defined(MODEL_N_VARIABLES) || !defined(MODEL_VARIABLE_TABLE)
#error "config.h must define MODEL_GUID, MODEL_N_VARIABLES and MODEL_VARIABLE_TABLE"
#endif

typedef enum { TYPE_FLOAT64, TYPE_INT32 } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT } Causality;
typedef enum { VARIABILITY_FIXED, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS } Variability;

/* One variable: a scalar or an array of up to three dimensions.  In FMI 2 its elements
 * are scalar variables with consecutive value references from vr2 (row-major); in FMI 3
 * it is one variable with value reference vr3. */
typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    Variability variability;
    unsigned vr2;
    unsigned vr3;
    unsigned ndims;
    unsigned dims[3];
    unsigned size;
} VariableInfo;

#define model_variables SWD_NAME(model_variables)
extern const VariableInfo model_variables[MODEL_N_VARIABLES];

/* A message a model function returns with a non-OK status (the glue logs it). */
typedef struct {
    char text[256];
} Message;

/* Write a printf-style text into msg (what a model function says with a non-OK status). */
#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
static inline void model_say(Message *msg, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg->text, sizeof msg->text, fmt, ap);
    va_end(ap);
}

/* Pointer-free serialization helpers for FMU states. */
typedef struct {
    unsigned char *p;
} Writer;

typedef struct {
    const unsigned char *p;
    const unsigned char *end;
} Reader;

static inline void blob_put(Writer *w, const void *src, size_t n)
{
    memcpy(w->p, src, n);
    w->p += n;
}

/* Returns 0, or -1 (nothing read) if fewer than n bytes are left. */
static inline int blob_get(Reader *r, void *dst, size_t n)
{
    if ((size_t)(r->end - r->p) < n) return -1;
    memcpy(dst, r->p, n);
    r->p += n;
    return 0;
}

/* What the glue knows about a state being restored, for the model's consistency checks. */
typedef struct {
    int initialized;        /* taken after ExitInitializationMode (stepping or terminated) */
    int failed;             /* taken in the error state */
    double time;            /* its current communication point */
} RestoreContext;

typedef struct Model Model;

#define model_new SWD_NAME(model_new)
#define model_free SWD_NAME(model_free)
#define model_reset SWD_NAME(model_reset)
#define model_initialize SWD_NAME(model_initialize)
#define model_do_step SWD_NAME(model_do_step)
#define model_get_float64 SWD_NAME(model_get_float64)
#define model_check_float64 SWD_NAME(model_check_float64)
#define model_set_float64 SWD_NAME(model_set_float64)
#define model_get_int32 SWD_NAME(model_get_int32)
#define model_check_int32 SWD_NAME(model_check_int32)
#define model_set_int32 SWD_NAME(model_set_int32)
#define model_state_size SWD_NAME(model_state_size)
#define model_serialize SWD_NAME(model_serialize)
#define model_deserialize SWD_NAME(model_deserialize)

/* A new model with its start values (logs through rt); NULL when out of memory. */
Model *model_new(Runtime *rt);
void model_free(Model *m);
/* Back to the start values, as after model_new (fmi2Reset / fmi3Reset). */
void model_reset(Model *m);
/* Leaving initialization mode at start_time: validate the parameters as a whole and
 * allocate what the run needs; logs every problem. */
Status model_initialize(Model *m, double start_time);
/* One communication step [t, t + h]; t, h are already checked by the glue. */
Status model_do_step(Model *m, double t, double h);

/* Variable access by index into model_variables and element (row-major, 0-based).  The
 * glue has checked the index, the element, the type, causality and variability (outputs
 * are never set; fixed parameters only before initialization).  `initialized` is 0
 * before ExitInitializationMode.  check_* validates a value without storing it; set_*
 * stores a value that check_* accepted (so a multi-value set is all or nothing). */
Status model_get_float64(const Model *m, int var, unsigned element, int initialized,
                         double *value, Message *msg);
Status model_check_float64(const Model *m, int var, unsigned element, double value,
                           Message *msg);
void model_set_float64(Model *m, int var, unsigned element, double value);
Status model_get_int32(const Model *m, int var, unsigned element, int initialized,
                       int32_t *value, Message *msg);
Status model_check_int32(const Model *m, int var, unsigned element, int32_t value,
                         Message *msg);
void model_set_int32(Model *m, int var, unsigned element, int32_t value);

/* FMU states: the model's part of the serialized blob (see fmu_state.c). */
size_t model_state_size(const Model *m);
void model_serialize(const Model *m, Writer *w);
/* Read the model's part from r (which ends where it must end) and validate every field;
 * with apply != 0 also restore it.  Nothing changes unless everything is valid. */
Status model_deserialize(Model *m, Reader *r, const RestoreContext *ctx, int apply);

#endif
