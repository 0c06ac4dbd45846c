/* Coefficient tables: the zero-order hold through the plant's expm, powers by doubling (as
 * controllers/_tables.py: each entry is a product of at most log2(q) factors), the
 * "flat reversed" layout that turns a window of the input history into one contiguous dot
 * product, and E^q v from a table or from repeated squares. */
#include <stdlib.h>
#include <string.h>

#include "linalg.h"
#include "tables.h"

/* The plant's matrix exponential (fmus/common/linalg.c) takes 9 k^2 consecutive doubles of
 * scratch. */
#define EXPM_WORK_DOUBLES(k) ((size_t)CTRL_EXPM_WORK * (size_t)(k) * (size_t)(k))

/* Z (r x c) = X (r x s) Y (s x c), row-major. */
void *mem_alloc(const Mem *mem, size_t nobj, size_t size)
{
    if (nobj == 0) nobj = 1;
    return mem != NULL && mem->allocate != NULL ? mem->allocate(nobj, size) : calloc(nobj, size);
}

void mem_free(const Mem *mem, void *ptr)
{
    if (ptr == NULL) return;
    if (mem != NULL && mem->release != NULL) mem->release(ptr);
    else free(ptr);
}

void tbl_matmul(const double *restrict X, const double *restrict Y, double *restrict Z, int r,
                int s, int c)
{
    if (c == 1) {       /* a matrix-vector product, the step's case: same sums, fewer loops */
        for (int i = 0; i < r; ++i) {
            double acc = 0.0;
            for (int l = 0; l < s; ++l) acc += X[i * s + l] * Y[l];
            Z[i] = acc;
        }
        return;
    }
    for (int i = 0; i < r; ++i)
        for (int j = 0; j < c; ++j) {
            double acc = 0.0;
            for (int l = 0; l < s; ++l) acc += X[i * s + l] * Y[l * c + j];
            Z[i * c + j] = acc;
        }
}

int tbl_zoh(const Mem *mem, const double *A, const double *B, int n, int m, double h, double *E,
            double *G)
{
    int k = n + m;
    double *work = mem_alloc(mem, EXPM_WORK_DOUBLES(k), sizeof(double));
    double *aug = mem_alloc(mem, (size_t)k * k, sizeof(double));
    double *ex = mem_alloc(mem, (size_t)k * k, sizeof(double));
    int piv[CTRL_EXPM_K];
    int st = -2;

    if (work != NULL && aug != NULL && ex != NULL) {
        for (int i = 0; i < n; ++i) {
            for (int j = 0; j < n; ++j) aug[i * k + j] = A[i * n + j] * h;
            for (int j = 0; j < m; ++j) aug[i * k + n + j] = B[i * m + j] * h;
        }
        st = plant_expm(aug, k, ex, work, piv);
        for (int i = 0; i < n && st == 0; ++i) {
            memcpy(E + (size_t)i * n, ex + (size_t)i * k, sizeof(double) * (size_t)n);
            memcpy(G + (size_t)i * m, ex + (size_t)i * k + n, sizeof(double) * (size_t)m);
        }
    }
    mem_free(mem, work);
    mem_free(mem, aug);
    mem_free(mem, ex);
    return st;
}

int tbl_row_powers(const Mem *mem, const double *K, const double *E, int m, int n, int64_t count,
                   double *R)
{
    size_t blk = (size_t)m * n;
    double *P = mem_alloc(mem, (size_t)n * n, sizeof(double));
    double *T = mem_alloc(mem, (size_t)n * n, sizeof(double));
    int64_t size = 1;
    if (P == NULL || T == NULL) {
        mem_free(mem, P);
        mem_free(mem, T);
        return -1;
    }
    memcpy(R, K, sizeof(double) * blk);
    memcpy(P, E, sizeof(double) * (size_t)n * n);
    while (size < count) {
        int64_t take = size < count - size ? size : count - size;
        for (int64_t i = 0; i < take; ++i)
            tbl_matmul(R + (size_t)i * blk, P, R + (size_t)(size + i) * blk, m, n, n);
        size += take;
        if (size < count) {
            tbl_matmul(P, P, T, n, n, n);
            memcpy(P, T, sizeof(double) * (size_t)n * n);
        }
    }
    mem_free(mem, P);
    mem_free(mem, T);
    return 0;
}

int tbl_column_powers(const Mem *mem, const double *G, const double *E, int n, int c,
                      int64_t count, double *C)
{
    size_t blk = (size_t)n * c;
    double *P = mem_alloc(mem, (size_t)n * n, sizeof(double));
    double *T = mem_alloc(mem, (size_t)n * n, sizeof(double));
    int64_t size = 1;
    if (P == NULL || T == NULL) {
        mem_free(mem, P);
        mem_free(mem, T);
        return -1;
    }
    memcpy(C, G, sizeof(double) * blk);
    memcpy(P, E, sizeof(double) * (size_t)n * n);
    while (size < count) {
        int64_t take = size < count - size ? size : count - size;
        for (int64_t i = 0; i < take; ++i)
            tbl_matmul(P, C + (size_t)i * blk, C + (size_t)(size + i) * blk, n, n, c);
        size += take;
        if (size < count) {
            tbl_matmul(P, P, T, n, n, n);
            memcpy(P, T, sizeof(double) * (size_t)n * n);
        }
    }
    mem_free(mem, P);
    mem_free(mem, T);
    return 0;
}

double *tbl_flat_reversed(const Mem *mem, const double *X, int64_t Q, int r, int c, double scale)
{
    int64_t W = Q * c;
    double *flat = mem_alloc(mem, (size_t)(r * W > 0 ? r * W : 1), sizeof(double));
    if (flat == NULL) return NULL;
    for (int64_t q = 0; q < Q; ++q)
        for (int i = 0; i < r; ++i)
            for (int j = 0; j < c; ++j)
                flat[i * W + (Q - 1 - q) * c + j] = X[((size_t)q * r + i) * c + j] * scale;
    return flat;
}

/* Eight partial sums: without them the loop waits on one add's latency per term. */
double tbl_dot_long(const double *a, const double *w, int64_t len)
{
    double s[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    int64_t t = 0;
    for (; t + 8 <= len; t += 8)
        for (int i = 0; i < 8; ++i) s[i] += a[t + i] * w[t + i];
    for (; t < len; ++t) s[t & 7] += a[t] * w[t];
    return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
}

void tbl_flat_dot(const double *flat, int rows, int64_t W, int64_t offset, const double *w,
                  int64_t len, double *out, int accumulate)
{
    for (int r = 0; r < rows; ++r) {
        double acc = tbl_dot(flat + r * W + offset, w, len);
        out[r] = accumulate ? out[r] + acc : acc;
    }
}

int tbl_powers_init(const Mem *mem, Powers *pw, const double *E, int n, int64_t qmax)
{
    size_t nn = (size_t)n * n;
    memset(pw, 0, sizeof *pw);
    pw->qmax = qmax;
    pw->n = n;
    if (8.0 * (double)(qmax + 1) * (double)nn <= (double)CTRL_POWER_TABLE_BYTES) {
        double *I = mem_alloc(mem, nn, sizeof(double));
        pw->table = mem_alloc(mem, nn * (size_t)(qmax + 1), sizeof(double));
        if (I == NULL || pw->table == NULL) {
            mem_free(mem, I);
            return -1;
        }
        for (int i = 0; i < n; ++i) I[i * n + i] = 1.0;
        int st = tbl_column_powers(mem, I, E, n, n, qmax + 1, pw->table);
        mem_free(mem, I);
        return st;
    }
    int nsq = 1;
    while ((1LL << nsq) <= qmax) ++nsq;
    pw->squares = mem_alloc(mem, nn * (size_t)nsq, sizeof(double));
    if (pw->squares == NULL) return -1;
    pw->nsq = nsq;
    memcpy(pw->squares, E, sizeof(double) * nn);
    for (int b = 1; b < nsq; ++b)
        tbl_matmul(pw->squares + (size_t)(b - 1) * nn, pw->squares + (size_t)(b - 1) * nn,
                   pw->squares + (size_t)b * nn, n, n, n);
    return 0;
}

void tbl_powers_free(const Mem *mem, Powers *pw)
{
    mem_free(mem, pw->table);
    mem_free(mem, pw->squares);
    pw->table = pw->squares = NULL;
}

size_t tbl_powers_bytes(const Powers *pw)
{
    size_t nn = (size_t)pw->n * pw->n;
    return sizeof(double) * nn * (pw->table ? (size_t)(pw->qmax + 1) : (size_t)pw->nsq);
}

void tbl_powers_apply(const Powers *pw, int64_t q, const double *V, int c, double *out,
                      double *tmp)
{
    int n = pw->n;
    size_t nn = (size_t)n * n, nc = (size_t)n * c;
    if (pw->table != NULL) {
        tbl_matmul(pw->table + (size_t)q * nn, V, out, n, n, c);
        return;
    }
    memcpy(out, V, sizeof(double) * nc);
    for (int bit = 0; q; ++bit, q >>= 1) {
        if (!(q & 1)) continue;
        tbl_matmul(pw->squares + (size_t)bit * nn, out, tmp, n, n, c);
        memcpy(out, tmp, sizeof(double) * nc);
    }
}
