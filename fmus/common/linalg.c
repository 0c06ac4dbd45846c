/* Matrix exponential by scaling and squaring with Pade approximants of degree 3, 5, 7, 9
 * or 13, chosen from the 1-norm as in N. J. Higham, "The scaling and squaring method for
 * the matrix exponential revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005 (Algorithm
 * 2.3, the algorithm behind scipy.linalg.expm before its 2009 refinements).
 */
#include <math.h>
#include <string.h>

#include "linalg.h"

#define IDX(i, j) ((i) * k + (j))
/* The i-th k x k scratch matrix of work. */
#define WORK(i) (work + (size_t)(i) * (size_t)k * (size_t)k)

static double norm1(const double *A, int k)
{
    double best = 0.0;
    for (int j = 0; j < k; ++j) {
        double s = 0.0;
        for (int i = 0; i < k; ++i) s += fabs(A[IDX(i, j)]);
        if (s > best || s != s) best = s;
    }
    return best;
}

static void matmul(const double *X, const double *Y, double *Z, int k)
{
    for (int i = 0; i < k; ++i) {
        for (int j = 0; j < k; ++j) {
            double s = 0.0;
            for (int l = 0; l < k; ++l) s += X[IDX(i, l)] * Y[IDX(l, j)];
            Z[IDX(i, j)] = s;
        }
    }
}

/* Solve P X = Q for X (overwriting Q) by Gaussian elimination with partial pivoting.
 * Returns 0 on success, -1 if P is singular to working precision. */
static int solve(double *P, double *Q, int k, int *piv)
{
    for (int c = 0; c < k; ++c) {
        int r = c;
        for (int i = c + 1; i < k; ++i)
            if (fabs(P[IDX(i, c)]) > fabs(P[IDX(r, c)])) r = i;
        if (!(fabs(P[IDX(r, c)]) > 0.0)) return -1;
        piv[c] = r;
        if (r != c) {
            for (int j = 0; j < k; ++j) {
                double t = P[IDX(c, j)]; P[IDX(c, j)] = P[IDX(r, j)]; P[IDX(r, j)] = t;
                t = Q[IDX(c, j)]; Q[IDX(c, j)] = Q[IDX(r, j)]; Q[IDX(r, j)] = t;
            }
        }
        for (int i = c + 1; i < k; ++i) {
            double f = P[IDX(i, c)] / P[IDX(c, c)];
            if (f == 0.0) continue;
            for (int j = c; j < k; ++j) P[IDX(i, j)] -= f * P[IDX(c, j)];
            for (int j = 0; j < k; ++j) Q[IDX(i, j)] -= f * Q[IDX(c, j)];
        }
    }
    for (int c = k - 1; c >= 0; --c) {
        for (int j = 0; j < k; ++j) {
            double s = Q[IDX(c, j)];
            for (int l = c + 1; l < k; ++l) s -= P[IDX(c, l)] * Q[IDX(l, j)];
            Q[IDX(c, j)] = s / P[IDX(c, c)];
        }
    }
    return 0;
}

static const double b3[] = {120.0, 60.0, 12.0, 1.0};
static const double b5[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double b7[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                            56.0, 1.0};
static const double b9[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                            30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0};
static const double b13[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                             1187353796428800.0, 129060195264000.0, 10559470521600.0,
                             670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                             960960.0, 16380.0, 182.0, 1.0};

/* U and V of a Pade approximant of degree d <= 9 from the even powers in w[0..3]. */
static void pade_low(const double *A, int k, int d, const double *b, double *work,
                     double *U, double *V)
{
    double *T = WORK(8);
    int kk = k * k;
    memset(T, 0, sizeof(double) * (size_t)kk);
    memset(V, 0, sizeof(double) * (size_t)kk);
    for (int i = 0; i < k; ++i) {
        T[IDX(i, i)] = b[1];
        V[IDX(i, i)] = b[0];
    }
    for (int p = 1; 2 * p <= d; ++p) {
        const double *P = WORK(p - 1);  /* A^(2p) */
        for (int e = 0; e < kk; ++e) {
            T[e] += b[2 * p + 1] * P[e];
            V[e] += b[2 * p] * P[e];
        }
    }
    matmul(A, T, U, k);
}

static void pade13(const double *A, int k, double *work, double *U, double *V)
{
    const double *A2 = WORK(0), *A4 = WORK(1), *A6 = WORK(2);
    double *T = WORK(8);
    int kk = k * k;
    for (int e = 0; e < kk; ++e) T[e] = b13[13] * A6[e] + b13[11] * A4[e] + b13[9] * A2[e];
    matmul(A6, T, V, k);
    for (int e = 0; e < kk; ++e) V[e] += b13[7] * A6[e] + b13[5] * A4[e] + b13[3] * A2[e];
    for (int i = 0; i < k; ++i) V[IDX(i, i)] += b13[1];
    matmul(A, V, U, k);
    for (int e = 0; e < kk; ++e) T[e] = b13[12] * A6[e] + b13[10] * A4[e] + b13[8] * A2[e];
    matmul(A6, T, V, k);
    for (int e = 0; e < kk; ++e) V[e] += b13[6] * A6[e] + b13[4] * A4[e] + b13[2] * A2[e];
    for (int i = 0; i < k; ++i) V[IDX(i, i)] += b13[0];
}

/* E = expm(M) for the k x k row-major matrix M.  work holds PLANT_EXPM_WORK k x k
 * matrices: the first four A^2, A^4, A^6, A^8, the others scratch.  Returns 0, or -1 if M
 * is not finite or the Pade denominator is singular. */
int plant_expm(const double *M, int k, double *E, double *work, int *piv)
{
    static const double theta[] = {1.495585217958292e-2, 2.539398330063230e-1,
                                   9.504178996162932e-1, 2.097847961257068e0};
    static const int degree[] = {3, 5, 7, 9};
    static const double *const coef[] = {b3, b5, b7, b9};
    const double theta13 = 5.371920351148152e0;
    int kk = k * k, s = 0;
    double *A = WORK(4), *U = WORK(5), *V = WORK(6), *P = WORK(7);
    double nrm = norm1(M, k);

    if (!isfinite(nrm)) return -1;
    memcpy(A, M, sizeof(double) * (size_t)kk);
    matmul(A, A, WORK(0), k);
    matmul(WORK(0), WORK(0), WORK(1), k);
    matmul(WORK(1), WORK(0), WORK(2), k);
    int done = 0;
    for (int q = 0; q < 4 && !done; ++q) {
        if (nrm <= theta[q]) {
            if (degree[q] == 9) matmul(WORK(2), WORK(0), WORK(3), k);
            pade_low(A, k, degree[q], coef[q], work, U, V);
            done = 1;
        }
    }
    if (!done) {
        int e2;
        frexp(nrm / theta13, &e2);
        s = e2 > 0 ? e2 : 0;
        if (s > 0) {
            double f = ldexp(1.0, -s);
            for (int e = 0; e < kk; ++e) A[e] *= f;
            matmul(A, A, WORK(0), k);
            matmul(WORK(0), WORK(0), WORK(1), k);
            matmul(WORK(1), WORK(0), WORK(2), k);
        }
        pade13(A, k, work, U, V);
    }
    for (int e = 0; e < kk; ++e) {
        P[e] = V[e] - U[e];
        E[e] = V[e] + U[e];
    }
    if (solve(P, E, k, piv) != 0) return -1;
    for (int q = 0; q < s; ++q) {
        matmul(E, E, P, k);
        memcpy(E, P, sizeof(double) * (size_t)kk);
    }
    return 0;
}
