/* The controller's dynamic state as a pointer-free, versioned, checksummed blob (the
 * layout follows fmus/plant/state.c):
 *
 *   magic "SWDCTRL\0" | u32 format version | u32 byte-order mark 0x01020304 |
 *   u32 kind | u32 n | u32 m | u32 p | u64 parameter digest | u64 N | u64 L |
 *   u64 total size | payload (see ctrl_serialize: counters, dwell logic, input ring
 *   buffer, running sums, then the exact predictor's interior-segment cache, the only
 *   variable-length part) | u64 FNV-1a checksum of every preceding byte
 *
 * The tables are not stored: they follow from the parameters, which the digest pins.
 * Deserialization validates every field before anything in the controller changes.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "conv.h"

#define BLOB_VERSION 1u
#define BYTE_ORDER_MARK 0x01020304u
#define HEADER_SIZE (8 + 4 * 6 + 8 * 4)

static const char blob_magic[8] = {'S', 'W', 'D', 'C', 'T', 'R', 'L', '\0'};

#define FAIL(status, ...) return ctrl_fail(msg, msg_size, (status), __VA_ARGS__)

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

/* Every running sum of the controller, in a fixed order; returns the count. */
static int sums_list(const ctrl_controller *c, Sliding **out)
{
    int count = 0;
    for (int a = 0; c->tail && a < c->q; ++a) out[count++] = &c->tail[a];
    for (int s = 0; c->seven_sums && c->with_seven && s < c->cfg.p; ++s)
        out[count++] = &c->seven_sums[s];
    for (int s = 0; c->first && s < c->cfg.p; ++s) out[count++] = &c->first[s];
    for (int s = 0; c->last && s < c->cfg.p; ++s) out[count++] = &c->last[s];
    return count;
}

#define MAX_SUMS (3 * CTRL_MAX_P)
#define SUM_BYTES(n) (4 + 8 * 4 + 8 * (size_t)(n))
#define INTERIOR_BYTES(n) (16 + 8 * (size_t)(n))

/* Bytes of the payload with int_count interior entries. */
static size_t payload_size(const ctrl_controller *c, int64_t int_count)
{
    size_t n = (size_t)c->cfg.n, m = (size_t)c->cfg.m;
    size_t doubles = 1 + m + 2 * (size_t)c->L * m + m + n + 3 * n
                     + (c->tails_v ? (size_t)c->q * n : 0);
    size_t i32s = 2 + 8;
    size_t i64s = 2 + 6 + 1;
    Sliding *sums[MAX_SUMS];
    int n_sums = sums_list(c, sums);
    return 8 * doubles + 4 * i32s + 8 * i64s + (size_t)n_sums * SUM_BYTES(n) + 8
           + (size_t)int_count * INTERIOR_BYTES(n);
}

size_t ctrl_state_size(const ctrl_controller *c)
{
    if (c == NULL) return 0;
    return HEADER_SIZE + payload_size(c, c->int_count) + 8;
}

typedef struct {
    unsigned char *p;
} Writer;

static void put(Writer *w, const void *src, size_t n)
{
    memcpy(w->p, src, n);
    w->p += n;
}
static void put_u32(Writer *w, uint32_t v) { put(w, &v, 4); }
static void put_i32(Writer *w, int32_t v) { put(w, &v, 4); }
static void put_i64(Writer *w, int64_t v) { put(w, &v, 8); }
static void put_u64(Writer *w, uint64_t v) { put(w, &v, 8); }
static void put_f64s(Writer *w, const double *v, size_t n) { put(w, v, 8 * n); }

int ctrl_serialize(const ctrl_controller *c, unsigned char *out, size_t size, char *msg,
                   size_t msg_size)
{
    size_t need, n, m;
    Writer w;
    if (c == NULL || out == NULL) FAIL(CTRL_ERR_VALUE, "ctrl_serialize: NULL argument");
    need = ctrl_state_size(c);
    if (size < need)
        FAIL(CTRL_ERR_VALUE, "ctrl_serialize: buffer of %lu bytes; the state needs %lu",
             (unsigned long)size, (unsigned long)need);
    n = (size_t)c->cfg.n;
    m = (size_t)c->cfg.m;
    w.p = out;
    put(&w, blob_magic, 8);
    put_u32(&w, BLOB_VERSION);
    put_u32(&w, BYTE_ORDER_MARK);
    put_u32(&w, (uint32_t)c->cfg.kind);
    put_u32(&w, (uint32_t)n);
    put_u32(&w, (uint32_t)m);
    put_u32(&w, (uint32_t)c->cfg.p);
    put_u64(&w, c->cfg.digest);
    put_u64(&w, (uint64_t)c->cfg.N);
    put_u64(&w, (uint64_t)c->L);
    put_u64(&w, (uint64_t)need);
    /* payload */
    put_f64s(&w, &c->t0, 1);
    put_i64(&w, c->k);
    put_i64(&w, c->k0);
    put_i32(&w, c->s0);
    put_i32(&w, c->sigma_prev);
    put_i64(&w, c->n_tau);
    put_f64s(&w, c->u_hist, m);
    put_f64s(&w, c->buf, 2 * (size_t)c->L * m);
    put_i32(&w, c->has_pending);
    put_i64(&w, c->pending_k);
    put_f64s(&w, c->pending, m);
    put_f64s(&w, c->S, n);
    put_i32(&w, c->S_key_valid);
    put_i64(&w, c->S_key_kn);
    put_i32(&w, c->S_key_s);
    put_i32(&w, c->S_final);
    put_i64(&w, c->S_k);
    put_i32(&w, c->has_last);
    put_i64(&w, c->last_k);
    put_i64(&w, c->last_nt);
    put_i32(&w, c->last_s);
    put_i32(&w, c->Xt_valid);
    put_f64s(&w, c->Xt, n);
    put_f64s(&w, c->x_last, n);
    put_f64s(&w, c->P, n);
    put_i32(&w, c->pred_valid);
    Sliding *sums[MAX_SUMS];
    int n_sums = sums_list(c, sums);
    for (int i = 0; i < n_sums; ++i) {
        put_i32(&w, sums[i]->valid);
        put_i64(&w, sums[i]->k);
        put_i64(&w, sums[i]->ja);
        put_i64(&w, sums[i]->jf);
        put_i64(&w, sums[i]->age);
        put_f64s(&w, sums[i]->H, n);
    }
    put_i64(&w, c->tails_k);
    if (c->tails_v) put_f64s(&w, c->tails_v, (size_t)c->q * n);
    put_i64(&w, c->int_count);
    for (int64_t t = 0; t < c->int_count; ++t) {
        put_i64(&w, c->int_ab[2 * t]);
        put_i64(&w, c->int_ab[2 * t + 1]);
        put_f64s(&w, c->int_v + t * (int64_t)n, n);
    }
    put_u64(&w, fnv1a(out, (size_t)(w.p - out)));
    return CTRL_OK;
}

typedef struct {
    const unsigned char *p;
} Reader;

static void get(Reader *r, void *dst, size_t n)
{
    memcpy(dst, r->p, n);
    r->p += n;
}
static int32_t get_i32(Reader *r) { int32_t v; get(r, &v, 4); return v; }
static int64_t get_i64(Reader *r) { int64_t v; get(r, &v, 8); return v; }
static uint32_t get_u32(Reader *r) { uint32_t v; get(r, &v, 4); return v; }
static uint64_t get_u64(Reader *r) { uint64_t v; get(r, &v, 8); return v; }

/* Pointers into the blob for the arrays, scalars decoded. */
typedef struct {
    double t0;
    int64_t k, k0, n_tau, pending_k, S_key_kn, S_k, last_k, last_nt;
    int32_t s0, sigma_prev, has_pending, S_key_valid, S_key_s, S_final, has_last, last_s,
        Xt_valid, pred_valid;
    const unsigned char *u_hist, *buf, *pending, *S, *Xt, *x_last, *P;
} Decoded;

static const unsigned char *skip(Reader *r, size_t count)
{
    const unsigned char *at = r->p;
    r->p += 8 * count;
    return at;
}

static int all_finite(const unsigned char *p, size_t count)
{
    for (size_t i = 0; i < count; ++i) {
        double v;
        memcpy(&v, p + 8 * i, 8);
        if (!isfinite(v)) return 0;
    }
    return 1;
}

static int flag(int32_t v) { return v == 0 || v == 1; }

int ctrl_deserialize(ctrl_controller *c, const unsigned char *blob, size_t size, char *msg,
                     size_t msg_size)
{
    const Config *cfg;
    Reader r;
    Decoded d;
    char magic[8];
    size_t n, m;
    int64_t *sw;
    int32_t *sw_modes;
    int64_t n_sw;
    int st;

    if (c == NULL || blob == NULL) FAIL(CTRL_ERR_VALUE, "ctrl_deserialize: NULL argument");
    cfg = &c->cfg;
    n = (size_t)cfg->n;
    m = (size_t)cfg->m;
    if (size < HEADER_SIZE + 8)
        FAIL(CTRL_ERR_BLOB, "state blob of %lu bytes is too short", (unsigned long)size);
    r.p = blob;
    get(&r, magic, 8);
    if (memcmp(magic, blob_magic, 8) != 0)
        FAIL(CTRL_ERR_BLOB, "not a swdelay controller state (bad magic)");
    uint32_t version = get_u32(&r), bom = get_u32(&r);
    if (version != BLOB_VERSION)
        FAIL(CTRL_ERR_BLOB, "state format version %u, expected %u", (unsigned)version,
             BLOB_VERSION);
    if (bom != BYTE_ORDER_MARK) FAIL(CTRL_ERR_BLOB, "state written with another byte order");
    uint32_t kind = get_u32(&r), bn = get_u32(&r), bm = get_u32(&r), bp = get_u32(&r);
    if (kind != (uint32_t)cfg->kind || bn != n || bm != m || bp != (uint32_t)cfg->p)
        FAIL(CTRL_ERR_BLOB, "state has kind %u, n = %u, m = %u, p = %u; this controller has "
             "kind %d, n = %d, m = %d, p = %d", (unsigned)kind, (unsigned)bn, (unsigned)bm,
             (unsigned)bp, cfg->kind, cfg->n, cfg->m, cfg->p);
    uint64_t dig = get_u64(&r), bN = get_u64(&r), bL = get_u64(&r), total = get_u64(&r);
    if (dig != cfg->digest || bN != (uint64_t)cfg->N || bL != (uint64_t)c->L)
        FAIL(CTRL_ERR_BLOB, "state belongs to a controller with other parameters (digest)");
    size_t fixed = HEADER_SIZE + payload_size(c, 0) + 8;
    if (total != (uint64_t)size || size < fixed || (size - fixed) % INTERIOR_BYTES(n) != 0
        || (int64_t)((size - fixed) / INTERIOR_BYTES(n)) > c->int_cap)
        FAIL(CTRL_ERR_BLOB, "state declares %lu bytes, %lu were given, %lu (+ k %lu) expected",
             (unsigned long)total, (unsigned long)size, (unsigned long)fixed,
             (unsigned long)INTERIOR_BYTES(n));
    uint64_t sum;
    memcpy(&sum, blob + size - 8, 8);
    if (fnv1a(blob, size - 8) != sum) FAIL(CTRL_ERR_BLOB, "state checksum mismatch");

    get(&r, &d.t0, 8);
    d.k = get_i64(&r);
    d.k0 = get_i64(&r);
    d.s0 = get_i32(&r);
    d.sigma_prev = get_i32(&r);
    d.n_tau = get_i64(&r);
    d.u_hist = skip(&r, m);
    d.buf = skip(&r, 2 * (size_t)c->L * m);
    d.has_pending = get_i32(&r);
    d.pending_k = get_i64(&r);
    d.pending = skip(&r, m);
    d.S = skip(&r, n);
    d.S_key_valid = get_i32(&r);
    d.S_key_kn = get_i64(&r);
    d.S_key_s = get_i32(&r);
    d.S_final = get_i32(&r);
    d.S_k = get_i64(&r);
    d.has_last = get_i32(&r);
    d.last_k = get_i64(&r);
    d.last_nt = get_i64(&r);
    d.last_s = get_i32(&r);
    d.Xt_valid = get_i32(&r);
    d.Xt = skip(&r, n);
    d.x_last = skip(&r, n);
    d.P = skip(&r, n);
    d.pred_valid = get_i32(&r);
    Sliding *sums[MAX_SUMS];
    int n_sums = sums_list(c, sums);
    const unsigned char *sum_data = r.p;
    int sums_beyond = 0;    /* judged after the step counters, which it compares with */
    for (int i = 0; i < n_sums; ++i) {
        int32_t valid = get_i32(&r);
        int64_t ks = get_i64(&r), ja = get_i64(&r), jf = get_i64(&r), age = get_i64(&r);
        const unsigned char *H = skip(&r, n);
        if (!flag(valid) || age < 0 || age > CTRL_REFRESH || ks < 0 || ja > jf
            || !all_finite(H, n))
            FAIL(CTRL_ERR_BLOB, "state has an inconsistent running sum");
        /* a valid sum covers fewer columns than its table holds (the next step's update
         * reads the column of age jf - ja + 1) and was last moved on before step k */
        sums_beyond |= valid && (jf - ja + 1 >= sums[i]->Q || ks >= d.k || jf > ks);
    }
    int64_t tails_k = get_i64(&r);
    const unsigned char *tails_v = c->tails_v ? skip(&r, (size_t)c->q * n) : NULL;
    int64_t int_count = get_i64(&r);
    const unsigned char *int_data = r.p;
    if (int_count < 0 || int_count > c->int_cap
        || size != fixed + (size_t)int_count * INTERIOR_BYTES(n))
        FAIL(CTRL_ERR_BLOB, "state has an inconsistent interior-segment cache");
    for (int64_t t = 0; t < int_count; ++t) {
        int64_t a = get_i64(&r), b = get_i64(&r);
        if (!(a < b) || !all_finite(skip(&r, n), n))
            FAIL(CTRL_ERR_BLOB, "state has an inconsistent interior-segment cache");
    }

    if (!isfinite(d.t0)) FAIL(CTRL_ERR_BLOB, "state has a non-finite t0");
    if (d.k < 0 || d.k0 < 0 || d.k0 > d.k || d.s0 < 0 || d.s0 > cfg->p || d.sigma_prev < 0
        || d.sigma_prev > cfg->p || d.n_tau < 0 || d.n_tau > cfg->N)
        FAIL(CTRL_ERR_BLOB, "state has inconsistent step counters or modes");
    if (sums_beyond) FAIL(CTRL_ERR_BLOB, "state has an inconsistent running sum");
    if (!flag(d.has_pending) || !flag(d.S_key_valid) || !flag(d.S_final) || !flag(d.has_last)
        || !flag(d.Xt_valid) || !flag(d.pred_valid) || d.pending_k < -1 || d.pending_k >= d.k + 0
        || d.S_key_s < 0 || d.S_key_s >= cfg->p || d.last_s < 0 || d.last_s >= cfg->p
        || d.last_nt < 0 || d.last_nt > cfg->N || d.last_k < 0 || d.last_k >= d.k + (d.k == 0))
        FAIL(CTRL_ERR_BLOB, "state has inconsistent flags or indices");
    if (!all_finite(d.u_hist, m) || !all_finite(d.buf, 2 * (size_t)c->L * m)
        || !all_finite(d.pending, m) || !all_finite(d.S, n) || !all_finite(d.Xt, n)
        || !all_finite(d.x_last, n) || !all_finite(d.P, n))
        FAIL(CTRL_ERR_BLOB, "state holds non-finite values");
    if (tails_k < -1 || tails_k >= d.k + (d.k == 0)
        || (tails_v && !all_finite(tails_v, (size_t)c->q * n)))
        FAIL(CTRL_ERR_BLOB, "state has inconsistent running tails");
    if ((st = ctrl_prepare_signal(c, d.t0, &sw, &sw_modes, &n_sw, msg, msg_size)) != CTRL_OK)
        return st;

    mem_free(&c->mem, c->sw);
    mem_free(&c->mem, c->sw_modes);
    c->sw = sw;
    c->sw_modes = sw_modes;
    c->n_sw = n_sw;
    c->t0 = d.t0;
    c->k = d.k;
    c->k0 = d.k0;
    c->s0 = d.s0;
    c->sigma_prev = d.sigma_prev;
    c->n_tau = d.n_tau;
    memcpy(c->u_hist, d.u_hist, 8 * m);
    memcpy(c->buf, d.buf, 8 * 2 * (size_t)c->L * m);
    c->has_pending = d.has_pending;
    c->pending_k = d.pending_k;
    memcpy(c->pending, d.pending, 8 * m);
    memcpy(c->S, d.S, 8 * n);
    c->S_key_valid = d.S_key_valid;
    c->S_key_kn = d.S_key_kn;
    c->S_key_s = d.S_key_s;
    c->S_final = d.S_final;
    c->S_k = d.S_k;
    c->has_last = d.has_last;
    c->last_k = d.last_k;
    c->last_nt = d.last_nt;
    c->last_s = d.last_s;
    c->Xt_valid = d.Xt_valid;
    memcpy(c->Xt, d.Xt, 8 * n);
    memcpy(c->x_last, d.x_last, 8 * n);
    memcpy(c->P, d.P, 8 * n);
    c->pred_valid = d.pred_valid;
    r.p = sum_data;
    for (int i = 0; i < n_sums; ++i) {
        sums[i]->valid = get_i32(&r);
        sums[i]->k = get_i64(&r);
        sums[i]->ja = get_i64(&r);
        sums[i]->jf = get_i64(&r);
        sums[i]->age = get_i64(&r);
        get(&r, sums[i]->H, 8 * n);
    }
    c->tails_k = tails_k;
    conv_invalidate(c->conv[0]);
    conv_invalidate(c->conv[1]);
    if (tails_v) memcpy(c->tails_v, tails_v, 8 * (size_t)c->q * n);
    r.p = int_data;
    c->int_count = int_count;
    for (int64_t t = 0; t < int_count; ++t) {
        c->int_ab[2 * t] = get_i64(&r);
        c->int_ab[2 * t + 1] = get_i64(&r);
        get(&r, c->int_v + t * (int64_t)n, 8 * n);
    }
    return CTRL_OK;
}
