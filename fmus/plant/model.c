/* The plant: parameters and their validation, the delay line, the two integrators and the
 * variable table behind the get/set functions of model.h. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant.h"

const VariableInfo model_variables[MODEL_N_VARIABLES] = MODEL_VARIABLE_TABLE;

static const double start_A[PLANT_P * PLANT_N * PLANT_N] = PLANT_START_A;
static const double start_B[PLANT_P * PLANT_N * PLANT_M] = PLANT_START_B;
static const double start_x0[PLANT_N] = PLANT_START_X0;
static const double start_u_history[PLANT_M] = PLANT_START_U_HISTORY;

static void default_params(PlantParams *par)
{
    memset(par, 0, sizeof *par);
    par->D = PLANT_START_D;
    par->max_state_norm = PLANT_START_MAX_STATE_NORM;
    memcpy(par->A, start_A, sizeof par->A);
    memcpy(par->B, start_B, sizeof par->B);
    memcpy(par->x0, start_x0, sizeof par->x0);
    memcpy(par->u_history, start_u_history, sizeof par->u_history);
    par->integrator = PLANT_START_INTEGRATOR;
    par->max_buffer_samples = PLANT_START_MAX_BUFFER_SAMPLES;
}

void plant_clear_cache(Model *inst)
{
    memset(inst->cache, 0, sizeof inst->cache);
    inst->cache_clock = 0;
}

void plant_free_buffer(Model *inst)
{
    rt_free(inst->rt, inst->buf.applied_from);
    rt_free(inst->rt, inst->buf.values);
    memset(&inst->buf, 0, sizeof inst->buf);
}

void model_reset(Model *inst)
{
    plant_free_buffer(inst);
    default_params(&inst->par);
    plant_clear_cache(inst);
    inst->sigma = 1;
    memset(inst->u, 0, sizeof inst->u);
    memcpy(inst->x, inst->par.x0, sizeof inst->x);
    memcpy(inst->u_delayed, inst->par.u_history, sizeof inst->u_delayed);
}

Model *model_new(Runtime *rt)
{
    Model *inst = (Model *)rt_alloc(rt, 1, sizeof *inst);
    if (inst == NULL) return NULL;
    memset(inst, 0, sizeof *inst);
    inst->rt = rt;
    model_reset(inst);
    rt_log(rt, STATUS_OK, LOG_EVENTS, "instantiated (n = %d, m = %d, p = %d)", PLANT_N, PLANT_M,
           PLANT_P);
    return inst;
}

void model_free(Model *inst)
{
    if (inst == NULL) return;
    plant_free_buffer(inst);
    rt_free(inst->rt, inst);
}

static double norm2(const double *v, int len)
{
    double s = 0.0;
    for (int i = 0; i < len; ++i) s += v[i] * v[i];
    return sqrt(s);
}

#define REJECT(...) do { if (log) rt_log(inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, __VA_ARGS__); \
                         ok = 0; } while (0)

static int check_finite(const Model *inst, const double *v, int len, const char *name,
                        int dims, int log)
{
    int ok = 1;
    for (int e = 0; e < len && ok; ++e) {
        if (isfinite(v[e])) continue;
        if (dims == 1) {
            REJECT("%s[%d] = %g must be a finite number", name, e + 1, v[e]);
        } else {
            int per = dims == 3 ? PLANT_N * PLANT_N : PLANT_N * PLANT_M;
            int cols = dims == 3 ? PLANT_N : PLANT_M;
            int mode = e / per, rem = e % per;
            REJECT("%s[%d,%d,%d] = %g must be a finite number", name, mode + 1, rem / cols + 1,
                   rem % cols + 1, v[e]);
        }
    }
    return ok;
}

/* Validate the parameter set as a whole; returns 1 if valid.  Every problem is logged. */
int plant_validate_params(const Model *inst, const PlantParams *par, int log)
{
    int ok = 1;
    if (!(par->D > 0.0) || !isfinite(par->D)) REJECT("D = %g must be a finite number > 0", par->D);
    if (!(par->max_state_norm > 0.0) || !isfinite(par->max_state_norm))
        REJECT("max_state_norm = %g must be a finite number > 0", par->max_state_norm);
    if (par->integrator != PLANT_INTEGRATOR_EXACT && par->integrator != PLANT_INTEGRATOR_EULER)
        REJECT("integrator = %d must be 1 (exact) or 2 (explicit Euler)", par->integrator);
    if (par->max_buffer_samples < PLANT_MAX_BUFFER_SAMPLES_MIN
        || par->max_buffer_samples > PLANT_MAX_BUFFER_SAMPLES_MAX)
        REJECT("max_buffer_samples = %d must be in [%d, %d]", par->max_buffer_samples,
               PLANT_MAX_BUFFER_SAMPLES_MIN, PLANT_MAX_BUFFER_SAMPLES_MAX);
    ok &= check_finite(inst, &par->A[0][0][0], PLANT_P * PLANT_N * PLANT_N, "A", 3, log);
    ok &= check_finite(inst, &par->B[0][0][0], PLANT_P * PLANT_N * PLANT_M, "B", 4, log);
    ok &= check_finite(inst, par->x0, PLANT_N, "x0", 1, log);
    ok &= check_finite(inst, par->u_history, PLANT_M, "u_history", 1, log);
    if (ok && norm2(par->x0, PLANT_N) > par->max_state_norm)
        REJECT("|x0| = %g exceeds max_state_norm = %g", norm2(par->x0, PLANT_N),
               par->max_state_norm);
    return ok;
}

#undef REJECT

static void buffer_compact(DelayBuffer *b)
{
    memmove(b->applied_from, b->applied_from + b->head, b->count * sizeof(double));
    memmove(b->values, b->values + b->head * PLANT_M, b->count * PLANT_M * sizeof(double));
    b->head = 0;
}

/* Room for `need` live samples from head. Compaction happens only when the dead prefix is
 * at least as long as the live part, and growth goes to twice the need, so every sample is
 * moved O(1) times on average whatever D/h is (compacting whenever the end was reached
 * moved the whole buffer at every step when D/h was just below a power of two). */
static int buffer_reserve(Model *inst, size_t need)
{
    DelayBuffer *b = &inst->buf;
    size_t cap = b->capacity ? b->capacity : 16;
    size_t limit = (size_t)inst->par.max_buffer_samples;
    double *t, *v;

    if (b->head + need <= b->capacity) return 0;
    if (need <= b->capacity && b->head >= b->count) {
        buffer_compact(b);
        return 0;
    }
    if (need > limit) return -1;
    while (cap < 2 * need && cap < limit) cap = cap > limit / 2 ? limit : 2 * cap;
    if (cap <= b->capacity) {          /* at the cap: compact in place */
        buffer_compact(b);
        return 0;
    }
    t = (double *)rt_alloc(inst->rt, cap, sizeof(double));
    v = (double *)rt_alloc(inst->rt, cap * PLANT_M, sizeof(double));
    if (t == NULL || v == NULL) {
        rt_free(inst->rt, t);
        rt_free(inst->rt, v);
        return -2;
    }
    if (b->count > 0) {
        memcpy(t, b->applied_from + b->head, b->count * sizeof(double));
        memcpy(v, b->values + b->head * PLANT_M, b->count * PLANT_M * sizeof(double));
    }
    rt_free(inst->rt, b->applied_from);
    rt_free(inst->rt, b->values);
    b->applied_from = t;
    b->values = v;
    b->head = 0;
    b->capacity = cap;
    return 0;
}

static void buffer_push(DelayBuffer *b, double applied_from, const double *u)
{
    size_t i = b->head + b->count;
    b->applied_from[i] = applied_from;
    memcpy(b->values + i * PLANT_M, u, PLANT_M * sizeof(double));
    b->count++;
}

Status model_initialize(Model *inst, double start_time)
{
    if (!plant_validate_params(inst, &inst->par, 1)) return STATUS_ERROR;
    plant_free_buffer(inst);
    plant_clear_cache(inst);
    if (buffer_reserve(inst, 16 < (size_t)inst->par.max_buffer_samples
                                 ? 16 : (size_t)inst->par.max_buffer_samples) != 0) {
        return rt_error(inst->rt, "out of memory allocating the delay buffer");
    }
    buffer_push(&inst->buf, start_time, inst->par.u_history);
    memcpy(inst->x, inst->par.x0, sizeof inst->x);
    memcpy(inst->u_delayed, inst->par.u_history, sizeof inst->u_delayed);
    rt_log(inst->rt, STATUS_OK, LOG_EVENTS, "initialized at t = %.17g: n = %d, m = %d, p = %d, "
              "D = %.17g, integrator = %d", start_time, PLANT_N, PLANT_M, PLANT_P,
              inst->par.D, inst->par.integrator);
    return STATUS_OK;
}

/* Phi = e^{A L}, Gamma = int_0^L e^{A r} dr B from one exponential of [[A, B], [0, 0]] L,
 * cached per mode for the last PLANT_CACHE_SLOTS piece lengths. */
static const ExpCacheEntry *transition(Model *inst, int mode, double L)
{
    ExpCacheEntry *slots = inst->cache[mode], *victim = &slots[0];
    double M[PLANT_K * PLANT_K], E[PLANT_K * PLANT_K];
    const int k = PLANT_K;

    for (int s = 0; s < PLANT_CACHE_SLOTS; ++s) {
        if (slots[s].used != 0 && slots[s].length == L) {
            slots[s].used = ++inst->cache_clock;
            return &slots[s];
        }
        if (slots[s].used < victim->used) victim = &slots[s];
    }
    memset(M, 0, sizeof M);
    for (int r = 0; r < PLANT_N; ++r) {
        for (int c = 0; c < PLANT_N; ++c) M[r * k + c] = inst->par.A[mode][r][c] * L;
        for (int c = 0; c < PLANT_M; ++c) M[r * k + PLANT_N + c] = inst->par.B[mode][r][c] * L;
    }
    if (plant_expm(M, k, E, inst->work, inst->pivots) != 0) return NULL;
    for (int r = 0; r < PLANT_N; ++r) {
        for (int c = 0; c < PLANT_N; ++c) victim->Phi[r][c] = E[r * k + c];
        for (int c = 0; c < PLANT_M; ++c) victim->Gamma[r][c] = E[r * k + PLANT_N + c];
    }
    victim->length = L;
    victim->used = ++inst->cache_clock;
    return victim;
}

/* Advance x over one piece of length L with the input v held and the mode fixed. */
static int integrate_piece(Model *inst, int mode, double L, const double *v)
{
    double xn[PLANT_N];
    if (inst->par.integrator == PLANT_INTEGRATOR_EULER) {
        for (int r = 0; r < PLANT_N; ++r) {
            double dx = 0.0;
            for (int c = 0; c < PLANT_N; ++c) dx += inst->par.A[mode][r][c] * inst->x[c];
            for (int c = 0; c < PLANT_M; ++c) dx += inst->par.B[mode][r][c] * v[c];
            xn[r] = inst->x[r] + L * dx;
        }
    } else {
        const ExpCacheEntry *T = transition(inst, mode, L);
        if (T == NULL) return -1;
        for (int r = 0; r < PLANT_N; ++r) {
            double s = 0.0;
            for (int c = 0; c < PLANT_N; ++c) s += T->Phi[r][c] * inst->x[c];
            for (int c = 0; c < PLANT_M; ++c) s += T->Gamma[r][c] * v[c];
            xn[r] = s;
        }
    }
    memcpy(inst->x, xn, sizeof xn);
    return 0;
}

/* Tolerance for "the same instant": ulp-level jitter of time stamps, plus a tiny fraction of
 * the step, so that D = N h applies u_k exactly at t_{k+N} whatever the rounding. */
static double time_tolerance(double t_end, double D, double h)
{
    return 1e-9 * h + 16.0 * DBL_EPSILON * (fabs(t_end) + D);
}

static Status push_input(Model *inst, double t, double h)
{
    DelayBuffer *b = &inst->buf;
    double a = t + inst->par.D;
    int rc;

    /* A step shorter than the resolution of t + D gives the previous input an empty
     * interval [a_j, a_{j+1}); the new input replaces it. */
    if (b->count > 0 && !(a > b->applied_from[b->head + b->count - 1])) {
        memcpy(b->values + (b->head + b->count - 1) * PLANT_M, inst->u, sizeof inst->u);
        return STATUS_OK;
    }
    rc = buffer_reserve(inst, b->count + 1);
    if (rc == -1) {
        rt_log(inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "the delay buffer needs more "
                  "than max_buffer_samples = %d samples (D / h = %.6g); raise max_buffer_samples "
                  "or use larger steps", inst->par.max_buffer_samples, inst->par.D / h);
        return STATUS_ERROR;
    }
    if (rc != 0) {
        rt_log(inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "out of memory growing the "
                  "delay buffer to %lu samples", (unsigned long)(b->count + 1));
        return STATUS_ERROR;
    }
    buffer_push(b, a, inst->u);
    return STATUS_OK;
}

/* One communication step [t, t + h] (t already checked against the expected time).  The
 * applied input is piecewise constant with breakpoints a_j = t_j + D inside the step. */
Status model_do_step(Model *inst, double t, double h)
{
    DelayBuffer *b = &inst->buf;
    const int mode = inst->sigma - 1;
    const double e = t + h, tol = time_tolerance(e, inst->par.D, h);
    const double *v;
    double prev = 0.0, nx;

    if (push_input(inst, t, h) != STATUS_OK) return STATUS_ERROR;
    v = b->values + b->head * PLANT_M;
    for (size_t j = b->head + 1; j < b->head + b->count; ++j) {
        double a = b->applied_from[j];
        if (a >= e - tol) break;
        if (a - t - prev > tol) {
            if (integrate_piece(inst, mode, (a - t) - prev, v) != 0) goto expm_failed;
            prev = a - t;
        }
        v = b->values + j * PLANT_M;
    }
    if (integrate_piece(inst, mode, h - prev, v) != 0) goto expm_failed;
    while (b->count > 1 && b->applied_from[b->head + 1] <= e + tol) {
        b->head++;
        b->count--;
    }
    memcpy(inst->u_delayed, b->values + b->head * PLANT_M, sizeof inst->u_delayed);
    nx = norm2(inst->x, PLANT_N);
    if (!isfinite(nx) || nx > inst->par.max_state_norm) {
        rt_log(inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "state diverged at t = %.17g: "
                  "|x| = %g exceeds max_state_norm = %g", e, nx, inst->par.max_state_norm);
        return STATUS_ERROR;
    }
    return STATUS_OK;

expm_failed:
    rt_log(inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "state diverged at t = %.17g: the "
              "matrix exponential of mode %d over the step is not finite", e, inst->sigma);
    return STATUS_ERROR;
}

/* ---------------------------------------------------------------- variables */

/* The storage of a settable Float64 element, NULL for outputs. */
static double *float64_slot(Model *inst, int var, unsigned e)
{
    switch (var) {
    case VAR_U: return &inst->u[e];
    case VAR_D: return &inst->par.D;
    case VAR_MAX_STATE_NORM: return &inst->par.max_state_norm;
    case VAR_X0: return &inst->par.x0[e];
    case VAR_U_HISTORY: return &inst->par.u_history[e];
    case VAR_A: return &inst->par.A[0][0][0] + e;
    case VAR_B: return &inst->par.B[0][0][0] + e;
    default: return NULL;
    }
}

static int32_t *int32_slot(Model *inst, int var)
{
    switch (var) {
    case VAR_SIGMA: return &inst->sigma;
    case VAR_INTEGRATOR: return &inst->par.integrator;
    case VAR_MAX_BUFFER_SAMPLES: return &inst->par.max_buffer_samples;
    default: return NULL;
    }
}

/* Before initialization the outputs show their initial values x0 and u_history. */
Status model_get_float64(const Model *inst, int var, unsigned e, int initialized,
                         double *value, Message *msg)
{
    const double *slot;
    if (var == VAR_X) {
        *value = initialized ? inst->x[e] : inst->par.x0[e];
        return STATUS_OK;
    }
    if (var == VAR_U_DELAYED) {
        *value = initialized ? inst->u_delayed[e] : inst->par.u_history[e];
        return STATUS_OK;
    }
    slot = float64_slot((Model *)inst, var, e);
    if (slot == NULL) {
        model_say(msg, "%s is not a Float64 variable", model_variables[var].name);
        return STATUS_ERROR;
    }
    *value = *slot;
    return STATUS_OK;
}

/* Inputs must be finite; parameters are validated together at initialization. */
Status model_check_float64(const Model *inst, int var, unsigned e, double value, Message *msg)
{
    (void)inst;
    if (var == VAR_U && !isfinite(value)) {
        model_say(msg, "u[%u] = %g rejected: inputs must be finite", e + 1, value);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

void model_set_float64(Model *inst, int var, unsigned e, double value)
{
    double *slot = float64_slot(inst, var, e);
    if (slot != NULL) *slot = value;
}

Status model_get_int32(const Model *inst, int var, unsigned e, int initialized, int32_t *value,
                       Message *msg)
{
    const int32_t *slot = int32_slot((Model *)inst, var);
    (void)e;
    (void)initialized;
    if (slot == NULL) {
        model_say(msg, "%s is not an Int32 variable", model_variables[var].name);
        return STATUS_ERROR;
    }
    *value = *slot;
    return STATUS_OK;
}

Status model_check_int32(const Model *inst, int var, unsigned e, int32_t value, Message *msg)
{
    (void)inst;
    (void)e;
    if (var == VAR_SIGMA && (value < PLANT_SIGMA_MIN || value > PLANT_SIGMA_MAX)) {
        model_say(msg, "sigma = %d rejected: the mode must be in %d..%d", (int)value, PLANT_SIGMA_MIN,
            PLANT_SIGMA_MAX);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

void model_set_int32(Model *inst, int var, unsigned e, int32_t value)
{
    int32_t *slot = int32_slot(inst, var);
    (void)e;
    if (slot != NULL) *slot = value;
}
