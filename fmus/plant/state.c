/* The plant's part of a serialized FMU state (the frame is written by fmu_state.c):
 *
 *   u32 n | u32 m | u32 p | u32 reserved | i32 sigma | i32 integrator |
 *   i32 max_buffer_samples | i32 reserved | f64 D | f64 max_state_norm | f64 A[p][n][n] |
 *   f64 B[p][n][m] | f64 x0[n] | f64 u_history[m] | f64 u[m] | f64 x[n] | f64 u_delayed[m] |
 *   u64 count | f64 applied_from[count] | f64 values[count][m]
 *
 * Every field is validated before anything in the instance changes.
 */
#include <math.h>
#include <string.h>

#include "plant.h"

#define PAYLOAD_FIXED (4 * 4 + 4 * 4 + 8 * (2 + PLANT_P * PLANT_N * PLANT_N \
    + PLANT_P * PLANT_N * PLANT_M + 2 * PLANT_N + 3 * PLANT_M) + 8)

size_t model_state_size(const Model *inst)
{
    return PAYLOAD_FIXED + inst->buf.count * 8 * (1 + PLANT_M);
}

static void put_u32(Writer *w, uint32_t v) { blob_put(w, &v, 4); }
static void put_i32(Writer *w, int32_t v) { blob_put(w, &v, 4); }
static void put_f64s(Writer *w, const double *v, size_t n) { blob_put(w, v, 8 * n); }

void model_serialize(const Model *inst, Writer *w)
{
    const DelayBuffer *b = &inst->buf;
    uint64_t count = (uint64_t)b->count;

    put_u32(w, PLANT_N);
    put_u32(w, PLANT_M);
    put_u32(w, PLANT_P);
    put_u32(w, 0);
    put_i32(w, inst->sigma);
    put_i32(w, inst->par.integrator);
    put_i32(w, inst->par.max_buffer_samples);
    put_i32(w, 0);
    put_f64s(w, &inst->par.D, 1);
    put_f64s(w, &inst->par.max_state_norm, 1);
    put_f64s(w, &inst->par.A[0][0][0], PLANT_P * PLANT_N * PLANT_N);
    put_f64s(w, &inst->par.B[0][0][0], PLANT_P * PLANT_N * PLANT_M);
    put_f64s(w, inst->par.x0, PLANT_N);
    put_f64s(w, inst->par.u_history, PLANT_M);
    put_f64s(w, inst->u, PLANT_M);
    put_f64s(w, inst->x, PLANT_N);
    put_f64s(w, inst->u_delayed, PLANT_M);
    blob_put(w, &count, 8);
    if (b->count > 0) {
        put_f64s(w, b->applied_from + b->head, b->count);
        put_f64s(w, b->values + b->head * PLANT_M, b->count * PLANT_M);
    }
}

/* Everything read from a blob, before it is committed to an instance. */
typedef struct {
    uint32_t dims[4];
    int32_t ints[4];
    PlantParams par;
    double u[PLANT_M], x[PLANT_N], u_delayed[PLANT_M];
    uint64_t count;
    const unsigned char *samples;
} Decoded;

static int read_f64s(Reader *r, double *v, size_t n) { return blob_get(r, v, 8 * n); }

static Status read_payload(const Model *inst, Reader *r, Decoded *d)
{
    int bad = 0;
    for (int i = 0; i < 4; ++i) bad |= blob_get(r, &d->dims[i], 4);
    if (bad) return rt_error(inst->rt, "serialized state is truncated");
    if (d->dims[0] != PLANT_N || d->dims[1] != PLANT_M || d->dims[2] != PLANT_P)
        return rt_error(inst->rt, "state has n = %u, m = %u, p = %u; this FMU has n = %d, "
                        "m = %d, p = %d", (unsigned)d->dims[0], (unsigned)d->dims[1],
                        (unsigned)d->dims[2], PLANT_N, PLANT_M, PLANT_P);
    for (int i = 0; i < 4; ++i) bad |= blob_get(r, &d->ints[i], 4);
    bad |= read_f64s(r, &d->par.D, 1);
    bad |= read_f64s(r, &d->par.max_state_norm, 1);
    bad |= read_f64s(r, &d->par.A[0][0][0], PLANT_P * PLANT_N * PLANT_N);
    bad |= read_f64s(r, &d->par.B[0][0][0], PLANT_P * PLANT_N * PLANT_M);
    bad |= read_f64s(r, d->par.x0, PLANT_N);
    bad |= read_f64s(r, d->par.u_history, PLANT_M);
    bad |= read_f64s(r, d->u, PLANT_M);
    bad |= read_f64s(r, d->x, PLANT_N);
    bad |= read_f64s(r, d->u_delayed, PLANT_M);
    bad |= blob_get(r, &d->count, 8);
    if (bad) return rt_error(inst->rt, "serialized state is truncated");
    d->par.integrator = d->ints[1];
    d->par.max_buffer_samples = d->ints[2];
    if (d->count > (uint64_t)PLANT_MAX_BUFFER_SAMPLES_MAX
        || (size_t)(r->end - r->p) != (size_t)d->count * 8 * (1 + PLANT_M))
        return rt_error(inst->rt, "serialized state has an inconsistent delay-buffer length");
    d->samples = r->p;
    return STATUS_OK;
}

static Status check_decoded(const Model *inst, const Decoded *d, const RestoreContext *ctx)
{
    double prev = -INFINITY;

    if (d->ints[0] < PLANT_SIGMA_MIN || d->ints[0] > PLANT_SIGMA_MAX)
        return rt_error(inst->rt, "serialized state has sigma = %d outside %d..%d",
                        (int)d->ints[0], PLANT_SIGMA_MIN, PLANT_SIGMA_MAX);
    for (int i = 0; i < PLANT_M; ++i)
        if (!isfinite(d->u[i]))
            return rt_error(inst->rt, "serialized state has a non-finite input");
    if (!ctx->initialized && d->count == 0) return STATUS_OK;
    if (!ctx->initialized && !ctx->failed)
        return rt_error(inst->rt, "uninitialized state with a delay buffer");
    if (!plant_validate_params(inst, &d->par, 0))
        return rt_error(inst->rt, "serialized state has invalid parameters");
    if (d->count < 1 || d->count > (uint64_t)d->par.max_buffer_samples)
        return rt_error(inst->rt, "serialized state has %lu buffer samples, expected 1..%d",
                        (unsigned long)d->count, (int)d->par.max_buffer_samples);
    for (int i = 0; i < PLANT_N && ctx->initialized; ++i)
        if (!isfinite(d->x[i])) return rt_error(inst->rt, "serialized state has a non-finite x");
    for (int i = 0; i < PLANT_M; ++i)
        if (!isfinite(d->u_delayed[i]))
            return rt_error(inst->rt, "serialized state has a non-finite u_delayed");
    for (uint64_t j = 0; j < d->count; ++j) {
        double a, v[PLANT_M];
        memcpy(&a, d->samples + 8 * j, 8);
        memcpy(v, d->samples + 8 * d->count + 8 * PLANT_M * j, 8 * PLANT_M);
        if (!isfinite(a) || !(a > prev))
            return rt_error(inst->rt, "serialized delay buffer time stamps are not increasing");
        for (int i = 0; i < PLANT_M; ++i)
            if (!isfinite(v[i]))
                return rt_error(inst->rt, "serialized delay buffer holds a non-finite input");
        if (j == 0 && !(a <= ctx->time + 1e-6 * (1.0 + fabs(ctx->time))))
            return rt_error(inst->rt, "serialized delay buffer does not cover the current time");
        prev = a;
    }
    return STATUS_OK;
}

static Status commit(Model *inst, const Decoded *d)
{
    double *t = NULL, *v = NULL;
    size_t count = (size_t)d->count, cap = count < 16 ? 16 : count;

    if (count > 0) {
        t = (double *)rt_alloc(inst->rt, cap, sizeof(double));
        v = (double *)rt_alloc(inst->rt, cap * PLANT_M, sizeof(double));
        if (t == NULL || v == NULL) {
            rt_free(inst->rt, t);
            rt_free(inst->rt, v);
            return rt_error(inst->rt, "out of memory restoring a state");
        }
        memcpy(t, d->samples, 8 * count);
        memcpy(v, d->samples + 8 * count, 8 * PLANT_M * count);
    }
    plant_free_buffer(inst);
    inst->buf.applied_from = t;
    inst->buf.values = v;
    inst->buf.count = count;
    inst->buf.capacity = count > 0 ? cap : 0;
    inst->sigma = d->ints[0];
    inst->par = d->par;
    memcpy(inst->u, d->u, sizeof inst->u);
    memcpy(inst->x, d->x, sizeof inst->x);
    memcpy(inst->u_delayed, d->u_delayed, sizeof inst->u_delayed);
    plant_clear_cache(inst);
    return STATUS_OK;
}

Status model_deserialize(Model *inst, Reader *r, const RestoreContext *ctx, int apply)
{
    Decoded d;

    memset(&d, 0, sizeof d);
    if (read_payload(inst, r, &d) != STATUS_OK) return STATUS_ERROR;
    if (check_decoded(inst, &d, ctx) != STATUS_OK) return STATUS_ERROR;
    return apply ? commit(inst, &d) : STATUS_OK;
}
