/* FMU states and their serialized form, the same for FMI 2 and FMI 3.
 *
 * An FMU state holds the serialized blob of the instance, so Get/SetFMUstate are deep
 * copies by construction and SetFMUstate never modifies the stored state.  The blob is
 * pointer-free and self-describing:
 *
 *   magic "SWDELAY\0" | u32 format version | u32 byte-order mark 0x01020304 |
 *   char guid[48] | u64 total size | i32 phase | i32 stopTimeDefined | f64 startTime |
 *   f64 stopTime | f64 time | f64 last step | u64 steps | the model's part
 *   (model_serialize) | u64 FNV-1a checksum of every preceding byte
 *
 * Deserialization validates every field (the model's part first, then the GUID) before
 * anything in the instance changes.
 */
#include <math.h>
#include <string.h>

#include "instance.h"

#define BLOB_VERSION 2u
#define BYTE_ORDER_MARK 0x01020304u
#define GUID_FIELD 48
#define HEADER_SIZE (8 + 4 + 4 + GUID_FIELD + 8)
#define FRAME_FIXED (4 + 4 + 5 * 8)
#define STATE_MAGIC 0x53574450535441ull  /* "SWDPSTA" */

static const char blob_magic[8] = {'S', 'W', 'D', 'E', 'L', 'A', 'Y', '\0'};

struct FmuState {
    uint64_t magic;
    Instance *owner;
    unsigned char *blob;
    size_t size;
    size_t capacity;
    FmuState *next;
    FmuState *prev;
};

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

static size_t serialized_size(const Instance *inst)
{
    return HEADER_SIZE + FRAME_FIXED + model_state_size(inst->model) + 8;
}

static void guid_field(char out[GUID_FIELD])
{
    memset(out, 0, GUID_FIELD);
    strncpy(out, MODEL_GUID, GUID_FIELD - 1);
}

static void serialize(const Instance *inst, unsigned char *out, size_t size)
{
    Writer w = {out};
    char guid[GUID_FIELD];
    uint32_t version = BLOB_VERSION, bom = BYTE_ORDER_MARK;
    uint64_t total = (uint64_t)size, sum;
    int32_t ints[2] = {inst->phase, inst->stop_time_defined};
    double times[4] = {inst->start_time, inst->stop_time, inst->time, inst->last_step};

    guid_field(guid);
    blob_put(&w, blob_magic, 8);
    blob_put(&w, &version, 4);
    blob_put(&w, &bom, 4);
    blob_put(&w, guid, GUID_FIELD);
    blob_put(&w, &total, 8);
    blob_put(&w, ints, sizeof ints);
    blob_put(&w, times, sizeof times);
    blob_put(&w, &inst->steps, 8);
    model_serialize(inst->model, &w);
    sum = fnv1a(out, (size_t)(w.p - out));
    blob_put(&w, &sum, 8);
}

/* The frame's fields, read before anything is committed. */
typedef struct {
    int32_t phase;
    int32_t stop_time_defined;
    double times[4];
    uint64_t steps;
} Frame;

/* Validate a blob; with apply != 0 also restore it into the instance. */
static Status deserialize(Instance *inst, const unsigned char *blob, size_t size, int apply)
{
    Reader r = {blob, blob + size};
    char magic[8], guid[GUID_FIELD], want[GUID_FIELD];
    uint32_t version = 0, bom = 0;
    uint64_t total = 0, sum = 0;
    Frame f;
    RestoreContext ctx;

    if (blob == NULL) return rt_error(&inst->rt, "serialized state is NULL");
    if (size < HEADER_SIZE + FRAME_FIXED + 8)
        return rt_error(&inst->rt, "serialized state of %lu bytes is too short",
                        (unsigned long)size);
    memcpy(&sum, blob + size - 8, 8);
    blob_get(&r, magic, 8);
    if (memcmp(magic, blob_magic, 8) != 0)
        return rt_error(&inst->rt, "not a swdelay FMU state (bad magic)");
    blob_get(&r, &version, 4);
    blob_get(&r, &bom, 4);
    if (version != BLOB_VERSION)
        return rt_error(&inst->rt, "state format version %u, expected %u", (unsigned)version,
                        BLOB_VERSION);
    if (bom != BYTE_ORDER_MARK)
        return rt_error(&inst->rt, "state written with another byte order");
    blob_get(&r, guid, GUID_FIELD);
    blob_get(&r, &total, 8);
    if (total != (uint64_t)size)
        return rt_error(&inst->rt, "state declares %lu bytes but %lu were given",
                        (unsigned long)total, (unsigned long)size);
    if (fnv1a(blob, size - 8) != sum) return rt_error(&inst->rt, "state checksum mismatch");
    r.end = blob + size - 8;
    blob_get(&r, &f.phase, 4);
    blob_get(&r, &f.stop_time_defined, 4);
    blob_get(&r, f.times, sizeof f.times);
    blob_get(&r, &f.steps, 8);
    if ((f.phase & PHASE_LIVE) == 0 || (f.phase & (f.phase - 1)) != 0
        || (f.phase & PHASE_STEP_IN_PROGRESS))
        return rt_error(&inst->rt, "serialized state has an invalid phase %d", (int)f.phase);
    if (!isfinite(f.times[0]) || !isfinite(f.times[2]) || !isfinite(f.times[3]))
        return rt_error(&inst->rt, "serialized state has a non-finite time");
    ctx.initialized = (f.phase & PHASE_RUNNING) != 0;
    ctx.failed = f.phase == PHASE_ERROR;
    ctx.time = f.times[2];
    if (model_deserialize(inst->model, &r, &ctx, 0) != STATUS_OK) return STATUS_ERROR;
    guid_field(want);
    if (memcmp(guid, want, GUID_FIELD) != 0)
        return rt_error(&inst->rt, "state belongs to another FMU (GUID)");
    if (!apply) return STATUS_OK;
    r.p = blob + HEADER_SIZE + FRAME_FIXED;
    if (model_deserialize(inst->model, &r, &ctx, 1) != STATUS_OK) return STATUS_ERROR;
    inst->phase = f.phase;
    inst->stop_time_defined = f.stop_time_defined != 0;
    inst->start_time = f.times[0];
    inst->stop_time = f.times[1];
    inst->time = f.times[2];
    inst->last_step = f.times[3];
    inst->steps = f.steps;
    return STATUS_OK;
}

int fmu_state_check(Instance *inst, const FmuState *state)
{
    const char *problem = NULL;
    if (state == NULL) problem = "FMU state is NULL";
    else if (state->magic != STATE_MAGIC) problem = "not an FMU state of this FMU";
    else if (state->owner != inst)
        problem = "the FMU state was created by another instance; serialize it and "
                  "deserialize it there to move a state";
    if (problem != NULL) rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "%s", problem);
    return problem == NULL;
}

const unsigned char *fmu_state_bytes(const FmuState *state, size_t *size)
{
    *size = state->size;
    return state->blob;
}

static FmuState *state_new(Instance *inst)
{
    FmuState *s = (FmuState *)rt_alloc(&inst->rt, 1, sizeof *s);
    if (s == NULL) return NULL;
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    s->owner = inst;
    s->next = inst->states;
    if (inst->states) inst->states->prev = s;
    inst->states = s;
    return s;
}

static int state_reserve(Instance *inst, FmuState *s, size_t size)
{
    unsigned char *blob;
    if (size <= s->capacity) return 0;
    blob = (unsigned char *)rt_alloc(&inst->rt, size, 1);
    if (blob == NULL) return -1;
    rt_free(&inst->rt, s->blob);
    s->blob = blob;
    s->capacity = size;
    return 0;
}

static void state_release(Instance *inst, FmuState *s)
{
    if (s->prev) s->prev->next = s->next;
    else inst->states = s->next;
    if (s->next) s->next->prev = s->prev;
    s->magic = 0;
    rt_free(&inst->rt, s->blob);
    rt_free(&inst->rt, s);
}

/* A state to fill: *state itself when it is one of ours, else a new one. */
static FmuState *state_for(Instance *inst, FmuState **state, size_t size)
{
    FmuState *s = *state;
    int fresh = s == NULL;

    if (!fresh && !fmu_state_check(inst, s)) return NULL;
    if (fresh && (s = state_new(inst)) == NULL) goto oom;
    if (state_reserve(inst, s, size) != 0) {
        if (fresh) state_release(inst, s);
        goto oom;
    }
    return s;
oom:
    rt_log(&inst->rt, STATUS_ERROR, LOG_STATUS_ERROR, "out of memory");
    return NULL;
}

Status fmu_state_get(Instance *inst, FmuState **state)
{
    size_t size = serialized_size(inst);
    FmuState *s = state_for(inst, state, size);

    if (s == NULL) return STATUS_ERROR;
    serialize(inst, s->blob, size);
    s->size = size;
    *state = s;
    return STATUS_OK;
}

Status fmu_state_set(Instance *inst, FmuState *state)
{
    if (!fmu_state_check(inst, state)) return STATUS_ERROR;
    return deserialize(inst, state->blob, state->size, 1);
}

Status fmu_state_free(Instance *inst, FmuState **state)
{
    if (*state == NULL) return STATUS_OK;
    if (!fmu_state_check(inst, *state)) return STATUS_ERROR;
    state_release(inst, *state);
    *state = NULL;
    return STATUS_OK;
}

Status fmu_state_from_bytes(Instance *inst, const unsigned char *bytes, size_t size,
                            FmuState **state)
{
    FmuState *s;

    if (deserialize(inst, bytes, size, 0) != STATUS_OK) return STATUS_ERROR;
    if ((s = state_for(inst, state, size)) == NULL) return STATUS_ERROR;
    memcpy(s->blob, bytes, size);
    s->size = size;
    *state = s;
    return STATUS_OK;
}

void fmu_state_free_all(Instance *inst)
{
    while (inst->states != NULL) state_release(inst, inst->states);
}
