/* The controller FMU's part of a serialized FMU state (the frame is fmu_state.c's):
 *
 *   u32 kind | u32 n | u32 m | u32 p | u32 L | u32 Float64 count | u32 Int32 count |
 *   u32 flags (1: fresh) | i64 k | i32 Int32 store | f64 Float64 store |
 *   u64 core bytes | the core's own blob (ctrl_serialize: history, dwell logic, sums)
 *
 * The core's blob is the committed state: taken in the middle of a communication point
 * whose u_k was computed tentatively, it is the state before that sample (which the
 * restored instance computes again, with the same inputs, at the next get or step).
 * Every field is validated before anything in the instance changes.
 */
#include <math.h>
#include <string.h>

#include "ctrl_fmu.h"

#define HEADER_WORDS 8
#define FIXED_SIZE (4 * HEADER_WORDS + 8 + 4 * CTRL_FMU_N_INT + 8 * CTRL_FMU_N_FLOAT + 8)

static size_t core_size(const Model *m)
{
    if (m->ctrl == NULL) return 0;
    return m->computed ? m->undo_size : ctrl_state_size(m->ctrl);
}

size_t model_state_size(const Model *m)
{
    return FIXED_SIZE + core_size(m);
}

void model_serialize(const Model *m, Writer *w)
{
    uint32_t head[HEADER_WORDS] = {CTRL_FMU_KIND, CTRL_FMU_N, CTRL_FMU_M, CTRL_FMU_P,
                                   CTRL_FMU_L, CTRL_FMU_N_FLOAT, CTRL_FMU_N_INT, 0};
    uint64_t size = core_size(m);
    char msg[64];
    head[7] = m->fresh ? 1u : 0u;
    blob_put(w, head, sizeof head);
    blob_put(w, &m->k, 8);
    blob_put(w, m->i, sizeof m->i);
    blob_put(w, m->f, sizeof m->f);
    blob_put(w, &size, 8);
    if (size == 0) return;
    if (m->computed) {
        memcpy(w->p, m->undo, size);
    } else if (ctrl_serialize(m->ctrl, w->p, size, msg, sizeof msg) != CTRL_OK) {
        memset(w->p, 0, size);     /* never expected; the restore then refuses the blob */
    }
    w->p += size;
}

/* 1 if the parameters in the stores f, i equal the instance's. */
static int same_parameters(const Model *m, const double *f, const int32_t *i)
{
    for (int v = 0; v < MODEL_N_VARIABLES; ++v) {
        const VariableInfo *info = &model_variables[v];
        size_t at = ctrl_fmu_offsets[v];
        if (info->causality != CAUSALITY_PARAMETER) continue;
        if (info->type == TYPE_FLOAT64
            ? memcmp(f + at, m->f + at, info->size * sizeof(double)) != 0
            : memcmp(i + at, m->i + at, info->size * sizeof(int32_t)) != 0)
            return 0;
    }
    return 1;
}

/* Check the core's blob against a core made from (f, i); with apply, keep that core. */
static Status restore_core(Model *m, const double *f, const int32_t *i,
                           const unsigned char *blob, size_t size, int apply)
{
    char msg[512];
    ctrl_controller *c;
    if (m->ctrl != NULL && same_parameters(m, f, i)) {
        if (apply) {
            if (ctrl_deserialize(m->ctrl, blob, size, msg, sizeof msg) != CTRL_OK)
                return rt_error(m->rt, "FMU state refused: %s", msg);
            return STATUS_OK;
        }
        /* validate on a scratch core created from the same parameters */
    }
    c = ctrl_fmu_create(m->rt, f, i);
    if (c == NULL) return rt_error(m->rt, "FMU state refused: its parameters are invalid");
    if (ctrl_deserialize(c, blob, size, msg, sizeof msg) != CTRL_OK) {
        ctrl_free(c);
        return rt_error(m->rt, "FMU state refused: %s", msg);
    }
    if (!apply) {
        ctrl_free(c);
        return STATUS_OK;
    }
    ctrl_fmu_free_core(m);
    m->ctrl = c;
    return STATUS_OK;
}

Status model_deserialize(Model *m, Reader *r, const RestoreContext *ctx, int apply)
{
    uint32_t head[HEADER_WORDS];
    const uint32_t want[HEADER_WORDS - 1] = {CTRL_FMU_KIND, CTRL_FMU_N, CTRL_FMU_M,
                                             CTRL_FMU_P, CTRL_FMU_L, CTRL_FMU_N_FLOAT,
                                             CTRL_FMU_N_INT};
    int64_t k;
    uint64_t size;
    double *f = NULL;
    int32_t *i = NULL;
    const unsigned char *blob;
    Status st = STATUS_ERROR;

    if (blob_get(r, head, sizeof head) != 0 || blob_get(r, &k, 8) != 0)
        return rt_error(m->rt, "FMU state refused: truncated");
    if (memcmp(head, want, sizeof want) != 0 || head[7] > 1)
        return rt_error(m->rt, "FMU state refused: it belongs to another controller FMU "
                        "(law %u, n = %u, m = %u, p = %u, %u signal entries)", head[0], head[1],
                        head[2], head[3], head[4]);
    f = (double *)rt_alloc(m->rt, CTRL_FMU_N_FLOAT, sizeof(double));
    i = (int32_t *)rt_alloc(m->rt, CTRL_FMU_N_INT, sizeof(int32_t));
    if (f == NULL || i == NULL) {
        rt_error(m->rt, "out of memory restoring an FMU state");
        goto done;
    }
    if (blob_get(r, i, CTRL_FMU_N_INT * sizeof(int32_t)) != 0
        || blob_get(r, f, CTRL_FMU_N_FLOAT * sizeof(double)) != 0 || blob_get(r, &size, 8) != 0
        || (uint64_t)(r->end - r->p) != size) {
        rt_error(m->rt, "FMU state refused: truncated or of the wrong length");
        goto done;
    }
    blob = r->p;
    for (int e = 0; e < CTRL_FMU_N; ++e)
        if (!isfinite(f[ctrl_fmu_offsets[VAR_X] + e])) {
            rt_error(m->rt, "FMU state refused: x[%d] is not finite", e + 1);
            goto done;
        }
    if (i[ctrl_fmu_offsets[VAR_SIGMA]] < 1 || i[ctrl_fmu_offsets[VAR_SIGMA]] > CTRL_FMU_P) {
        rt_error(m->rt, "FMU state refused: sigma = %d is not a mode", i[ctrl_fmu_offsets[VAR_SIGMA]]);
        goto done;
    }
    if (k < 0 || (ctx->initialized && size == 0)) {
        rt_error(m->rt, "FMU state refused: its controller state does not match its phase");
        goto done;
    }
    if (size > 0 && restore_core(m, f, i, blob, (size_t)size, apply) != STATUS_OK) goto done;
    if (apply) {
        if (size == 0) ctrl_fmu_free_core(m);
        memcpy(m->f, f, sizeof m->f);
        memcpy(m->i, i, sizeof m->i);
        m->k = k;
        m->fresh = (int)head[7];
        m->computed = 0;
        m->broken = 0;
        if (m->ctrl != NULL && ctrl_fmu_reserve_undo(m, ctrl_state_size(m->ctrl)) != 0) {
            rt_error(m->rt, "out of memory allocating the undo state");
            goto done;
        }
    }
    r->p += size;
    st = STATUS_OK;
done:
    rt_free(m->rt, f);
    rt_free(m->rt, i);
    return st;
}
