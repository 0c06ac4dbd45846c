/* U1's and U2's input sum sum_l c(l) u_{k-l} (step.c::input_sum_conv) as a blocked FFT
 * convolution: O(m^2 (B + N / B) + m log B) per step for one level of blocks of B steps,
 * less for two, instead of the folded sum's (N + 1) m^2 terms or U2's p running tails,
 * whatever p is.
 *
 * One level: inputs are cut into blocks of B (block b: formula indices bB .. bB + B - 1)
 * and the kernel c(l), l = 0..N, into segments of B (segment s: ages sB .. sB + B - 1, zero
 * past N).  One block times one segment, both zero-padded to 2B, is a linear convolution of
 * 2B - 1 terms: the product of their spectra.  The output block o (steps oB .. oB + B - 1)
 * gets the first half of P(o) = IFFT(sum_{s=first}^{end-1} X_{o-s} C_s) and the second half
 * of P(o - 1), which together are every term with an age in [first B, end B).  Its inputs
 * are final at k = oB because first B exceeds the inputs not yet final (conv_geometry).
 * With two levels, the nearer one (small blocks) covers the ages from its first B up to
 * where the farther one (large blocks, few segments) starts.  Ages below the nearest
 * level's first B are the caller's direct sum.
 *
 * The window's lower end ja (n_tau > 0 inside a dwell window) is a mask J: inputs j < J are
 * taken as 0 in the spectra.  J never decreases (conv_add): a raise recomputes the spectra
 * it cuts and the two block products of the current output block (conv_plan counts that
 * per switch); a j < J outside the window has an age beyond N, whose coefficient is 0.
 *
 * Every spectrum and P is a function of the history, J and the block alone, computed when
 * first needed and in the same order whatever happened before: a controller restored from a
 * state (which only invalidates this cache) continues with the same bits. */
#include <string.h>

#include "conv.h"
#include "pocketfft.h"

#define NONE INT64_MIN

/* A spectrum of 2B reals is kept split, in SPEC = 2 FREQ doubles: the real parts of
 * frequencies 0..B, then their imaginary parts (0 at 0 and B), each padded with zeros to
 * FREQ, a multiple of LANES, so that block_product's products run in registers over LANES
 * frequencies at a time; pocketfft's half-complex order is converted on the way. */
#define LANES 8
#define FREQ(B) ((((size_t)(B) + 1) + LANES - 1) / LANES * LANES)
#define SPEC(B) (2 * FREQ(B))

struct Conv {
    int m;
    int64_t B, first, end, R;     /* kernel segments first .. end - 1; R ring slots */
    double *C;               /* (end - first) x m x m spectra: segment s, entry (r, col) */
    double *X;               /* R x m spectra: input block b in slot b mod R */
    int64_t *tag;            /* R: the block held in each slot, NONE */
    int64_t J;               /* the mask */
    int64_t zo;              /* output block of Z, NONE */
    double *Z;               /* B x m: the far part at steps zo B .. zo B + B - 1 */
    double *next;            /* B x m: the second half of P(zo), for block zo + 1 */
    double *Y;               /* m spectra, then m x 2B reals: P of one block */
    double *T;               /* 2B scratch for one FFT */
    double *W;               /* 2B: the FFT's own scratch, so that a step allocates nothing */
    const double **Xs;       /* end - first: the input spectra of one block_product */
    pocketfft_plan plan;
    Mem mem;
};

/* The FFTs cannot fail: every length here is a power of 2, whose plan is pocketfft's packed
 * one, and with the scratch W given it allocates nothing (pocketfft.h). */

/* The split spectrum of T (2B reals, zero-padded by the caller), T overwritten. */
static void to_spectrum(Conv *cv, double *T, double *spec)
{
    int64_t B = cv->B;
    double *re = spec, *im = spec + FREQ(B);
    (void)pocketfft_forward(cv->plan, T, 1.0, cv->W);
    re[0] = T[0];
    im[0] = 0.0;
    for (int64_t t = 1; t < B; ++t) {
        re[t] = T[2 * t - 1];
        im[t] = T[2 * t];
    }
    re[B] = T[2 * B - 1];
    im[B] = 0.0;
}

/* T (2B reals) <- the inverse of the split spectrum spec. */
static void from_spectrum(Conv *cv, const double *spec, double *T)
{
    int64_t B = cv->B;
    const double *re = spec, *im = spec + FREQ(B);
    T[0] = re[0];
    for (int64_t t = 1; t < B; ++t) {
        T[2 * t - 1] = re[t];
        T[2 * t] = im[t];
    }
    T[2 * B - 1] = re[B];
    (void)pocketfft_backward(cv->plan, T, 1.0 / (double)(2 * B), cv->W);
}

static int64_t floor_div(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && (a < 0) != (b < 0)) ? q - 1 : q;
}

int conv_geometry(int64_t N, int64_t not_final, int64_t B1, int64_t B2, ConvPlan *plan)
{
    int64_t Bs[2] = {B1, B2};
    plan->levels = B2 > 0 ? 2 : 1;
    for (int l = 0; l < 2; ++l) {
        plan->B[l] = l < plan->levels ? Bs[l] : 0;
        plan->first[l] = plan->end[l] = 0;
    }
    for (int l = plan->levels - 1; l >= 0; --l) {
        int64_t B = plan->B[l];
        if (B < 2 || B > N || (B & (B - 1)) != 0) return 0;
        plan->first[l] = 1 + (not_final + B - 1) / B;
        plan->end[l] = l == plan->levels - 1 ? N / B + 1
                                              : plan->first[l + 1] * plan->B[l + 1] / B;
        if (plan->end[l] <= plan->first[l]) return 0;
    }
    return plan->levels == 1 || B1 < B2;
}

static double log2_of(int64_t v)
{
    double lg = 0.0;
    for (; v > 1; v /= 2) lg += 1.0;
    return lg;
}

double conv_plan(int64_t N, int m, int64_t not_final, int64_t switch_steps, int64_t forced,
                 ConvPlan *best)
{
    double best_cost = -1.0;
    ConvPlan plan;
    memset(best, 0, sizeof *best);
    for (int64_t B1 = forced > 0 ? forced : CONV_MIN_BLOCK; B1 <= N; B1 *= 2) {
        for (int64_t B2 = 0; B2 <= N; B2 = B2 == 0 ? 2 * B1 : 2 * B2) {
            if ((forced > 0 && B2 > 0) || !conv_geometry(N, not_final, B1, B2, &plan))
                continue;
            double cost = (double)m * m * CONV_NEAR_TERMS * (double)(plan.first[0] * B1);
            for (int l = 0; l < plan.levels; ++l) {
                double B = (double)plan.B[l], lg = log2_of(2 * plan.B[l]);
                double spectral = (double)m * m * CONV_SPECTRAL_TERMS
                                  * (double)(plan.end[l] - plan.first[l]);
                cost += spectral + CONV_FFT_TERMS * m * lg + CONV_LEVEL_TERMS;
                /* a mask raise (a switch inside the dwell logic) redoes two products of the
                 * level: 2 B (spectral + one backward FFT) */
                if (switch_steps > 0)
                    cost += B * (2.0 * spectral + CONV_FFT_TERMS * m * lg) / (double)switch_steps;
            }
            if (best_cost < 0 || cost < best_cost) {
                best_cost = cost;
                *best = plan;
            }
        }
        if (forced > 0) break;
    }
    return best_cost;
}

/* The bytes of one level as conv_new allocates them. */
static double level_bytes(int m, int64_t B, int64_t first, int64_t end)
{
    double sp = (double)SPEC(B), B2 = 2.0 * (double)B, R = (double)(end - first + 1);
    /* C, X, then Z and next, Y, T and W; tag and Xs */
    return sizeof(double) * ((double)(end - first) * m * m * sp + R * m * sp + B2 * m
                             + m * (sp + B2) + 2 * B2)
           + sizeof(int64_t) * R + sizeof(double *) * (double)(end - first);
}

int conv_levels(const Config *cfg, ConvPlan *plan)
{
    return conv_geometry(cfg->N, cfg->shift < 0 ? -cfg->shift : 0, cfg->conv_B[0],
                         cfg->conv_B[1], plan);
}

double conv_bytes(const ConvPlan *plan, int m)
{
    double total = 0.0;
    for (int l = 0; l < plan->levels; ++l)
        total += level_bytes(m, plan->B[l], plan->first[l], plan->end[l]);
    return total;
}

void conv_free(Conv *cv)
{
    if (cv == NULL) return;
    Mem mem = cv->mem;
    pocketfft_destroy(cv->plan);
    mem_free(&mem, cv->C);
    mem_free(&mem, cv->X);
    mem_free(&mem, cv->tag);
    mem_free(&mem, cv->Z);
    mem_free(&mem, cv->next);
    mem_free(&mem, cv->Y);
    mem_free(&mem, cv->T);
    mem_free(&mem, cv->W);
    mem_free(&mem, (void *)cv->Xs);
    mem_free(&mem, cv);
}

void conv_invalidate(Conv *cv)
{
    if (cv == NULL) return;
    for (int64_t i = 0; i < cv->R; ++i) cv->tag[i] = NONE;
    cv->J = NONE;
    cv->zo = NONE;
}

int64_t conv_first_age(const Conv *cv)
{
    return cv->first * cv->B;
}

size_t conv_nbytes(const Conv *cv)
{
    return cv == NULL ? 0 : (size_t)level_bytes(cv->m, cv->B, cv->first, cv->end);
}

Conv *conv_new(const Mem *mem, const double *flat, int64_t N, int m, int64_t B,
               int64_t first, int64_t end)
{
    Conv *cv = mem_alloc(mem, 1, sizeof *cv);
    if (cv == NULL) return NULL;
    cv->mem = *mem;
    cv->m = m;
    cv->B = B;
    cv->first = first;
    cv->end = end;
    cv->R = end - first + 1;
    size_t B2 = 2 * (size_t)B, sp = SPEC(B), width = (size_t)(N + 1) * m;
    cv->C = mem_alloc(mem, (size_t)(end - first) * m * m * sp, sizeof(double));
    cv->X = mem_alloc(mem, (size_t)cv->R * m * sp, sizeof(double));
    cv->tag = mem_alloc(mem, (size_t)cv->R, sizeof(int64_t));
    cv->Z = mem_alloc(mem, (size_t)B * m, sizeof(double));
    cv->next = mem_alloc(mem, (size_t)B * m, sizeof(double));
    cv->Y = mem_alloc(mem, (size_t)m * (sp + B2), sizeof(double));
    cv->T = mem_alloc(mem, B2, sizeof(double));
    cv->W = mem_alloc(mem, B2, sizeof(double));
    cv->Xs = mem_alloc(mem, (size_t)(end - first), sizeof *cv->Xs);
    cv->plan = pocketfft_make(B2);
    if (!cv->C || !cv->X || !cv->tag || !cv->Z || !cv->next || !cv->Y || !cv->T || !cv->W
        || !cv->Xs || !cv->plan) {
        conv_free(cv);
        return NULL;
    }
    for (int64_t s = first; s < end; ++s)
        for (int r = 0; r < m; ++r)
            for (int col = 0; col < m; ++col) {
                memset(cv->T, 0, sizeof(double) * B2);
                for (int64_t t = 0; t < B && s * B + t <= N; ++t)
                    cv->T[t] = flat[r * width + (size_t)(N - (s * B + t)) * m + col];
                to_spectrum(cv, cv->T, cv->C + (((size_t)(s - first) * m + r) * m + col) * sp);
            }
    conv_invalidate(cv);
    return cv;
}

/* The spectra of input block b (masked by J) in its slot. */
static const double *block_spectra(Conv *cv, const ctrl_controller *c, int64_t b)
{
    int m = cv->m;
    int64_t slot = b - floor_div(b, cv->R) * cv->R, B = cv->B;
    size_t B2 = 2 * (size_t)B, sp = SPEC(B);
    double *X = cv->X + (size_t)slot * m * sp;
    if (cv->tag[slot] == b) return X;
    if (b * B + B <= cv->J) {
        memset(X, 0, sizeof(double) * m * sp);
    } else {
        for (int col = 0; col < m; ++col) {
            memset(cv->T, 0, sizeof(double) * B2);
            for (int64_t t = b * B < cv->J ? cv->J - b * B : 0; t < B; ++t)
                cv->T[t] = ctrl_hist_at(c, b * B + t)[col];
            to_spectrum(cv, cv->T, X + col * sp);
        }
    }
    cv->tag[slot] = b;
    return X;
}

#if defined(__GNUC__)
/* Two lanes in one SSE2 register (GCC's and Clang's vector extension): the same products
 * and sums per lane as the plain loop below, which other compilers take. */
typedef double lane2 __attribute__((vector_size(16)));
static inline lane2 load2(const double *p)
{
    lane2 v;
    memcpy(&v, p, sizeof v);
    return v;
}
#endif

/* y (LANES real parts, then LANES imaginary) += a x over LANES frequencies, where a and x
 * point at the real parts and their imaginary parts follow F later. */
static inline void multiply_add(double *y, const double *a, const double *x, size_t F)
{
#if defined(__GNUC__)
    for (int t = 0; t < LANES; t += 2) {
        lane2 ar = load2(a + t), ai = load2(a + F + t), xr = load2(x + t), xi = load2(x + F + t);
        lane2 yr = load2(y + t), yi = load2(y + LANES + t);
        yr += ar * xr - ai * xi;
        yi += ar * xi + ai * xr;
        memcpy(y + t, &yr, sizeof yr);
        memcpy(y + LANES + t, &yi, sizeof yi);
    }
#else
    for (int t = 0; t < LANES; ++t) {
        y[t] += a[t] * x[t] - a[F + t] * x[F + t];
        y[LANES + t] += a[t] * x[F + t] + a[F + t] * x[t];
    }
#endif
}

/* Y <- P(o) = IFFT(sum_s X_{o-s} C_s): m rows of 2B reals at Y + m SPEC.  For each row and
 * LANES frequencies the sum over s and col runs in registers. */
static void block_product(Conv *cv, const ctrl_controller *c, int64_t o)
{
    int m = cv->m;
    int64_t B = cv->B, nseg = cv->end - cv->first;
    size_t B2 = 2 * (size_t)B, sp = SPEC(B), F = FREQ(B);
    double *Ys = cv->Y, *Yt = cv->Y + m * sp;
    const double **Xs = cv->Xs;
    for (int64_t s = cv->first; s < cv->end; ++s) Xs[s - cv->first] = block_spectra(cv, c, o - s);
    for (int r = 0; r < m; ++r)
        for (size_t t0 = 0; t0 < F; t0 += LANES) {
            double y[2 * LANES] = {0};
            for (int64_t g = 0; g < nseg; ++g)
                for (int col = 0; col < m; ++col)
                    multiply_add(y, cv->C + (((size_t)g * m + r) * m + col) * sp + t0,
                                 Xs[g] + col * sp + t0, F);
            memcpy(Ys + r * sp + t0, y, sizeof(double) * LANES);
            memcpy(Ys + r * sp + F + t0, y + LANES, sizeof(double) * LANES);
        }
    for (int r = 0; r < m; ++r) from_spectrum(cv, Ys + r * sp, Yt + r * B2);
}

void conv_add(Conv *cv, const ctrl_controller *c, int64_t k, int64_t J, double *out)
{
    int m = cv->m;
    int64_t B = cv->B, o = floor_div(k, B);
    size_t B2 = 2 * (size_t)B;
    const double *Y = cv->Y + m * SPEC(B);
    if (J > cv->J) {
        for (int64_t i = 0; i < cv->R; ++i)
            if (cv->tag[i] != NONE && cv->tag[i] * B < J) cv->tag[i] = NONE;
        cv->J = J;
        cv->zo = NONE;
    }
    if (cv->zo != o) {
        if (cv->zo != o - 1) {
            block_product(cv, c, o - 1);
            for (int64_t t = 0; t < B; ++t)
                for (int r = 0; r < m; ++r) cv->next[t * m + r] = Y[r * B2 + B + t];
        }
        block_product(cv, c, o);
        for (int64_t t = 0; t < B; ++t)
            for (int r = 0; r < m; ++r) {
                cv->Z[t * m + r] = cv->next[t * m + r] + Y[r * B2 + t];
                cv->next[t * m + r] = Y[r * B2 + B + t];
            }
        cv->zo = o;
    }
    for (int r = 0; r < m; ++r) out[r] += cv->Z[(k - o * B) * m + r];
}
