/* FMU states and their serialized form.
 *
 * An FMU state holds the serialized blob of the instance, so Get/SetFMUstate are deep
 * copies by construction and SetFMUstate never modifies the stored state.  The blob is
 * pointer-free and self-describing:
 *
 *   magic "SWDPLNT\0" | u32 format version | u32 byte-order mark 0x01020304 |
 *   u32 n | u32 m | u32 p | u32 reserved | char guid[48] | u64 total size |
 *   payload (see write_payload) | u64 FNV-1a checksum of every preceding byte
 *
 * Deserialization validates every field before anything in the instance changes.
 */
#include <math.h>
#include <string.h>

#include "plant.h"

#define BLOB_VERSION 1u
#define BYTE_ORDER_MARK 0x01020304u
#define GUID_FIELD 48
#define HEADER_SIZE (8 + 4 * 6 + GUID_FIELD + 8)
#define STATE_MAGIC 0x53574450535441ull  /* "SWDPSTA" */

static const char blob_magic[8] = {'S', 'W', 'D', 'P', 'L', 'N', 'T', '\0'};

enum { N_INTS = 6, N_SCALARS = 6 };
#define PAYLOAD_FIXED (N_INTS * 4 + N_SCALARS * 8 \
    + 8 * (PLANT_P * PLANT_N * PLANT_N + PLANT_P * PLANT_N * PLANT_M + 2 * PLANT_N \
           + 2 * PLANT_M + PLANT_M) + 8 + 8)

typedef struct {
    unsigned char *p;
} Writer;

typedef struct {
    const unsigned char *p;
    const unsigned char *end;
} Reader;

static void put(Writer *w, const void *src, size_t n)
{
    memcpy(w->p, src, n);
    w->p += n;
}
static void put_u32(Writer *w, uint32_t v) { put(w, &v, 4); }
static void put_i32(Writer *w, int32_t v) { put(w, &v, 4); }
static void put_u64(Writer *w, uint64_t v) { put(w, &v, 8); }
static void put_f64s(Writer *w, const double *v, size_t n) { put(w, v, 8 * n); }

static int get(Reader *r, void *dst, size_t n)
{
    if ((size_t)(r->end - r->p) < n) return -1;
    memcpy(dst, r->p, n);
    r->p += n;
    return 0;
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

size_t plant_serialized_size(const PlantInstance *inst)
{
    return HEADER_SIZE + PAYLOAD_FIXED + inst->buf.count * 8 * (1 + PLANT_M) + 8;
}

void plant_serialize(const PlantInstance *inst, unsigned char *out)
{
    Writer w = {out};
    char guid[GUID_FIELD];
    const DelayBuffer *b = &inst->buf;
    size_t size = plant_serialized_size(inst);

    memset(guid, 0, sizeof guid);
    strncpy(guid, PLANT_GUID, sizeof guid - 1);
    put(&w, blob_magic, 8);
    put_u32(&w, BLOB_VERSION);
    put_u32(&w, BYTE_ORDER_MARK);
    put_u32(&w, PLANT_N);
    put_u32(&w, PLANT_M);
    put_u32(&w, PLANT_P);
    put_u32(&w, 0);
    put(&w, guid, GUID_FIELD);
    put_u64(&w, (uint64_t)size);
    put_i32(&w, inst->phase);
    put_i32(&w, inst->sigma);
    put_i32(&w, inst->par.integrator);
    put_i32(&w, inst->par.max_buffer_samples);
    put_i32(&w, inst->stop_time_defined);
    put_i32(&w, 0);
    put_f64s(&w, &inst->start_time, 1);
    put_f64s(&w, &inst->stop_time, 1);
    put_f64s(&w, &inst->time, 1);
    put_f64s(&w, &inst->last_step, 1);
    put_f64s(&w, &inst->par.D, 1);
    put_f64s(&w, &inst->par.max_state_norm, 1);
    put_f64s(&w, &inst->par.A[0][0][0], PLANT_P * PLANT_N * PLANT_N);
    put_f64s(&w, &inst->par.B[0][0][0], PLANT_P * PLANT_N * PLANT_M);
    put_f64s(&w, inst->par.x0, PLANT_N);
    put_f64s(&w, inst->par.u_history, PLANT_M);
    put_f64s(&w, inst->u, PLANT_M);
    put_f64s(&w, inst->x, PLANT_N);
    put_f64s(&w, inst->u_delayed, PLANT_M);
    put_u64(&w, inst->steps);
    put_u64(&w, (uint64_t)b->count);
    if (b->count > 0) {
        put_f64s(&w, b->applied_from + b->head, b->count);
        put_f64s(&w, b->values + b->head * PLANT_M, b->count * PLANT_M);
    }
    put_u64(&w, fnv1a(out, (size_t)(w.p - out)));
}

/* Everything read from a blob, before it is committed to an instance. */
typedef struct {
    int32_t ints[N_INTS];
    double scalars[N_SCALARS];
    PlantParams par;
    double u[PLANT_M], x[PLANT_N], u_delayed[PLANT_M];
    uint64_t steps, count;
    const unsigned char *samples;
} Decoded;

#define FAIL(...) do { plant_log(inst, fmi2Error, LOG_STATUS_ERROR, __VA_ARGS__); \
                       return fmi2Error; } while (0)

static fmi2Status read_header(PlantInstance *inst, Reader *r, size_t size, const char *caller)
{
    char magic[8], guid[GUID_FIELD], want[GUID_FIELD];
    uint32_t version = 0, bom = 0, n = 0, m = 0, p = 0, reserved = 0;
    uint64_t total = 0, sum = 0;

    if (size < HEADER_SIZE + 8) FAIL("%s: serialized state of %lu bytes is too short", caller,
                                     (unsigned long)size);
    memcpy(&sum, r->p + size - 8, 8);
    get(r, magic, 8);
    if (memcmp(magic, blob_magic, 8) != 0) FAIL("%s: not a swdelay plant state (bad magic)",
                                                caller);
    get(r, &version, 4);
    get(r, &bom, 4);
    if (version != BLOB_VERSION) FAIL("%s: state format version %u, expected %u", caller,
                                      (unsigned)version, BLOB_VERSION);
    if (bom != BYTE_ORDER_MARK) FAIL("%s: state written with another byte order", caller);
    get(r, &n, 4);
    get(r, &m, 4);
    get(r, &p, 4);
    get(r, &reserved, 4);
    if (n != PLANT_N || m != PLANT_M || p != PLANT_P)
        FAIL("%s: state has n = %u, m = %u, p = %u; this FMU has n = %d, m = %d, p = %d",
             caller, (unsigned)n, (unsigned)m, (unsigned)p, PLANT_N, PLANT_M, PLANT_P);
    get(r, guid, GUID_FIELD);
    memset(want, 0, sizeof want);
    strncpy(want, PLANT_GUID, sizeof want - 1);
    if (memcmp(guid, want, GUID_FIELD) != 0) FAIL("%s: state belongs to another FMU (GUID)",
                                                  caller);
    get(r, &total, 8);
    if (total != (uint64_t)size) FAIL("%s: state declares %lu bytes but %lu were given", caller,
                                      (unsigned long)total, (unsigned long)size);
    if (fnv1a(r->p - HEADER_SIZE, size - 8) != sum) FAIL("%s: state checksum mismatch", caller);
    r->end = r->p - HEADER_SIZE + size - 8;
    (void)reserved;
    return fmi2OK;
}

static int read_f64s(Reader *r, double *v, size_t n) { return get(r, v, 8 * n); }

static fmi2Status read_payload(PlantInstance *inst, Reader *r, Decoded *d, const char *caller)
{
    int bad = 0;
    for (int i = 0; i < N_INTS; ++i) bad |= get(r, &d->ints[i], 4);
    bad |= read_f64s(r, d->scalars, N_SCALARS);
    bad |= read_f64s(r, &d->par.A[0][0][0], PLANT_P * PLANT_N * PLANT_N);
    bad |= read_f64s(r, &d->par.B[0][0][0], PLANT_P * PLANT_N * PLANT_M);
    bad |= read_f64s(r, d->par.x0, PLANT_N);
    bad |= read_f64s(r, d->par.u_history, PLANT_M);
    bad |= read_f64s(r, d->u, PLANT_M);
    bad |= read_f64s(r, d->x, PLANT_N);
    bad |= read_f64s(r, d->u_delayed, PLANT_M);
    bad |= get(r, &d->steps, 8);
    bad |= get(r, &d->count, 8);
    if (bad) FAIL("%s: serialized state is truncated", caller);
    d->par.integrator = d->ints[2];
    d->par.max_buffer_samples = d->ints[3];
    d->par.D = d->scalars[4];
    d->par.max_state_norm = d->scalars[5];
    if (d->count > (uint64_t)PLANT_MAX_BUFFER_LIMIT
        || (size_t)(r->end - r->p) != (size_t)d->count * 8 * (1 + PLANT_M))
        FAIL("%s: serialized state has an inconsistent delay-buffer length", caller);
    d->samples = r->p;
    return fmi2OK;
}

static fmi2Status check_decoded(PlantInstance *inst, const Decoded *d, const char *caller)
{
    const int allowed = PHASE_INSTANTIATED | PHASE_INIT | PHASE_STEP_COMPLETE
                        | PHASE_STEP_FAILED | PHASE_STEP_CANCELED | PHASE_TERMINATED
                        | PHASE_ERROR;
    const int running = PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_STEP_CANCELED
                        | PHASE_TERMINATED;
    int phase = d->ints[0];
    double prev = -INFINITY;

    if ((phase & allowed) == 0 || (phase & (phase - 1)) != 0)
        FAIL("%s: serialized state has an invalid phase %d", caller, phase);
    if (d->ints[1] < 1 || d->ints[1] > PLANT_P)
        FAIL("%s: serialized state has sigma = %d outside 1..%d", caller, d->ints[1], PLANT_P);
    for (int i = 0; i < PLANT_M; ++i)
        if (!isfinite(d->u[i])) FAIL("%s: serialized state has a non-finite input", caller);
    if (!(phase & running) && d->count == 0) return fmi2OK;
    if (!(phase & (running | PHASE_ERROR)))
        FAIL("%s: uninitialized state with a delay buffer", caller);
    if (!plant_validate_params(inst, &d->par, 0))
        FAIL("%s: serialized state has invalid parameters", caller);
    if (d->count < 1 || d->count > (uint64_t)d->par.max_buffer_samples)
        FAIL("%s: serialized state has %lu buffer samples, expected 1..%d", caller,
             (unsigned long)d->count, d->par.max_buffer_samples);
    for (int k = 0; k < N_SCALARS; ++k)
        if (k != 1 && !isfinite(d->scalars[k]))
            FAIL("%s: serialized state has a non-finite time", caller);
    for (int i = 0; i < PLANT_N && (phase & running); ++i)
        if (!isfinite(d->x[i])) FAIL("%s: serialized state has a non-finite x", caller);
    for (int i = 0; i < PLANT_M; ++i)
        if (!isfinite(d->u_delayed[i])) FAIL("%s: serialized state has a non-finite u_delayed",
                                             caller);
    for (uint64_t j = 0; j < d->count; ++j) {
        double a, v[PLANT_M];
        memcpy(&a, d->samples + 8 * j, 8);
        memcpy(v, d->samples + 8 * d->count + 8 * PLANT_M * j, 8 * PLANT_M);
        if (!isfinite(a) || !(a > prev))
            FAIL("%s: serialized delay buffer time stamps are not increasing", caller);
        for (int i = 0; i < PLANT_M; ++i)
            if (!isfinite(v[i])) FAIL("%s: serialized delay buffer holds a non-finite input",
                                      caller);
        if (j == 0 && !(a <= d->scalars[2] + 1e-6 * (1.0 + fabs(d->scalars[2]))))
            FAIL("%s: serialized delay buffer does not cover the current time", caller);
        prev = a;
    }
    return fmi2OK;
}

#undef FAIL

static fmi2Status commit(PlantInstance *inst, const Decoded *d)
{
    double *t = NULL, *v = NULL;
    size_t count = (size_t)d->count, cap = count < 16 ? 16 : count;

    if (count > 0) {
        t = (double *)plant_alloc(inst, cap, sizeof(double));
        v = (double *)plant_alloc(inst, cap * PLANT_M, sizeof(double));
        if (t == NULL || v == NULL) {
            plant_free(inst, t);
            plant_free(inst, v);
            plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "out of memory restoring a state");
            return fmi2Error;
        }
        memcpy(t, d->samples, 8 * count);
        memcpy(v, d->samples + 8 * count, 8 * PLANT_M * count);
    }
    plant_free_buffer(inst);
    inst->buf.applied_from = t;
    inst->buf.values = v;
    inst->buf.count = count;
    inst->buf.capacity = count > 0 ? cap : 0;
    inst->phase = d->ints[0];
    inst->sigma = d->ints[1];
    inst->stop_time_defined = d->ints[4] != 0;
    inst->start_time = d->scalars[0];
    inst->stop_time = d->scalars[1];
    inst->time = d->scalars[2];
    inst->last_step = d->scalars[3];
    inst->par = d->par;
    memcpy(inst->u, d->u, sizeof inst->u);
    memcpy(inst->x, d->x, sizeof inst->x);
    memcpy(inst->u_delayed, d->u_delayed, sizeof inst->u_delayed);
    inst->steps = d->steps;
    plant_clear_cache(inst);
    return fmi2OK;
}

/* Validate a blob; with apply != 0 also restore it into the instance. */
fmi2Status plant_deserialize(PlantInstance *inst, const unsigned char *blob, size_t size,
                             int apply, const char *caller)
{
    Reader r = {blob, blob + size};
    Decoded d;

    memset(&d, 0, sizeof d);
    if (blob == NULL) {
        plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "%s: serialized state is NULL", caller);
        return fmi2Error;
    }
    if (read_header(inst, &r, size, caller) != fmi2OK) return fmi2Error;
    if (read_payload(inst, &r, &d, caller) != fmi2OK) return fmi2Error;
    if (check_decoded(inst, &d, caller) != fmi2OK) return fmi2Error;
    return apply ? commit(inst, &d) : fmi2OK;
}

int plant_state_check(PlantInstance *inst, const PlantState *state, const char *caller)
{
    if (state == NULL) {
        plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "%s: FMU state is NULL", caller);
        return 0;
    }
    if (state->magic != STATE_MAGIC) {
        plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "%s: not an FMU state of this FMU", caller);
        return 0;
    }
    if (state->owner != inst) {
        plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "%s: the FMU state was created by another "
                  "instance; use fmi2SerializeFMUstate/fmi2DeSerializeFMUstate to move states",
                  caller);
        return 0;
    }
    return 1;
}

static PlantState *state_new(PlantInstance *inst)
{
    PlantState *s = (PlantState *)plant_alloc(inst, 1, sizeof *s);
    if (s == NULL) return NULL;
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    s->owner = inst;
    s->next = inst->states;
    if (inst->states) inst->states->prev = s;
    inst->states = s;
    return s;
}

static int state_reserve(PlantInstance *inst, PlantState *s, size_t size)
{
    unsigned char *blob;
    if (size <= s->capacity) return 0;
    blob = (unsigned char *)plant_alloc(inst, size, 1);
    if (blob == NULL) return -1;
    plant_free(inst, s->blob);
    s->blob = blob;
    s->capacity = size;
    return 0;
}

static void state_release(PlantInstance *inst, PlantState *s)
{
    if (s->prev) s->prev->next = s->next;
    else inst->states = s->next;
    if (s->next) s->next->prev = s->prev;
    s->magic = 0;
    plant_free(inst, s->blob);
    plant_free(inst, s);
}

fmi2Status plant_state_get(PlantInstance *inst, PlantState **state)
{
    PlantState *s = *state;
    size_t size = plant_serialized_size(inst);
    int fresh = s == NULL;

    if (!fresh && !plant_state_check(inst, s, "fmi2GetFMUstate")) return fmi2Error;
    if (fresh && (s = state_new(inst)) == NULL) goto oom;
    if (state_reserve(inst, s, size) != 0) {
        if (fresh) state_release(inst, s);
        goto oom;
    }
    plant_serialize(inst, s->blob);
    s->size = size;
    *state = s;
    return fmi2OK;
oom:
    plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "fmi2GetFMUstate: out of memory");
    return fmi2Error;
}

fmi2Status plant_state_set(PlantInstance *inst, PlantState *state)
{
    if (!plant_state_check(inst, state, "fmi2SetFMUstate")) return fmi2Error;
    return plant_deserialize(inst, state->blob, state->size, 1, "fmi2SetFMUstate");
}

fmi2Status plant_state_free(PlantInstance *inst, PlantState **state)
{
    if (*state == NULL) return fmi2OK;
    if (!plant_state_check(inst, *state, "fmi2FreeFMUstate")) return fmi2Error;
    state_release(inst, *state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status plant_state_from_bytes(PlantInstance *inst, const unsigned char *bytes, size_t size,
                                  PlantState **state)
{
    PlantState *s = *state;
    int fresh = s == NULL;

    if (plant_deserialize(inst, bytes, size, 0, "fmi2DeSerializeFMUstate") != fmi2OK)
        return fmi2Error;
    if (!fresh && !plant_state_check(inst, s, "fmi2DeSerializeFMUstate")) return fmi2Error;
    if (fresh && (s = state_new(inst)) == NULL) goto oom;
    if (state_reserve(inst, s, size) != 0) {
        if (fresh) state_release(inst, s);
        goto oom;
    }
    memcpy(s->blob, bytes, size);
    s->size = size;
    *state = s;
    return fmi2OK;
oom:
    plant_log(inst, fmi2Error, LOG_STATUS_ERROR, "fmi2DeSerializeFMUstate: out of memory");
    return fmi2Error;
}

void plant_free_all_states(PlantInstance *inst)
{
    while (inst->states != NULL) state_release(inst, inst->states);
}
