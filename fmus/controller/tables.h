/* Coefficient tables of the predictors (tables.c). */
#ifndef SWDELAY_CTRL_TABLES_H
#define SWDELAY_CTRL_TABLES_H

#include "core.h"

/* Z = X Y (r x s times s x c, row-major); Z must not overlap X or Y. */
void tbl_matmul(const double *restrict X, const double *restrict Y, double *restrict Z, int r,
                int s, int c);
/* E = e^{A h}, G = int_0^h e^{A r} dr B from one exponential of [[A, B], [0, 0]] h.
 * Returns 0, -1 if the exponential fails, -2 if out of memory. */
int tbl_zoh(const Mem *mem, const double *A, const double *B, int n, int m, double h, double *E,
            double *G);
/* R[q] = K E^q (count, m, n) and C[q] = E^q G (count, n, c), by doubling. */
int tbl_row_powers(const Mem *mem, const double *K, const double *E, int m, int n, int64_t count,
                   double *R);
int tbl_column_powers(const Mem *mem, const double *G, const double *E, int n, int c,
                      int64_t count, double *C);
/* The (r, Q c) matrix whose column block b is scale * X[Q - 1 - b] (X of shape (Q, r, c)). */
double *tbl_flat_reversed(const Mem *mem, const double *X, int64_t Q, int r, int c, double scale);
/* a . w over len > 3 terms, in eight partial sums. */
double tbl_dot_long(const double *a, const double *w, int64_t len);
/* a . w over len terms: eight partial sums, or for the running sums' one-column terms
 * (len <= 3) the same additions in order, inline. */
static inline double tbl_dot(const double *a, const double *w, int64_t len)
{
    if (len <= 3) {
        double s0 = len > 0 ? a[0] * w[0] : 0.0, s1 = len > 1 ? a[1] * w[1] : 0.0;
        double s2 = len > 2 ? a[2] * w[2] : 0.0;
        return ((s0 + s1) + (s2 + 0.0)) + 0.0;
    }
    return tbl_dot_long(a, w, len);
}
/* out[r] (+)= flat[r, offset : offset + len] . w for r < rows (row length W). */
void tbl_flat_dot(const double *flat, int rows, int64_t W, int64_t offset, const double *w,
                  int64_t len, double *out, int accumulate);
int tbl_powers_init(const Mem *mem, Powers *pw, const double *E, int n, int64_t qmax);
void tbl_powers_free(const Mem *mem, Powers *pw);
size_t tbl_powers_bytes(const Powers *pw);
/* out (n x c) = E^q V; tmp has n c entries. */
void tbl_powers_apply(const Powers *pw, int64_t q, const double *V, int c, double *out,
                      double *tmp);

#endif
