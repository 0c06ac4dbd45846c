/* Running window sums sum_{j=ja}^{jb} E^{jb-j} G u_j, the C twin of
 * controllers._tables.SlidingSum (same decisions, so the same rounding path).
 *
 * The part over final inputs (formula index <= jf, values that will not change any more)
 * is kept in Horner form H = sum_{j<=jf} E^{jf-j} G u_j and moved on by
 * H <- E H + G u_jf - (terms leaving at the old end) when jf advances, or by the removals
 * alone when it stays: O(n^2 + n m) per step.  The few non-final terms are added fresh.
 * Because the recursion multiplies its own rounding errors by E, the sum is recomputed in
 * full every CTRL_REFRESH steps and whenever a call is not the direct successor of the
 * previous one.  Short windows (at most direct_max coefficients) are summed directly. */
#include <string.h>

#include "tables.h"

void sums_init(Sliding *S, const double *flat, int64_t Q, const Powers *pw, double *H)
{
    S->flat = flat;
    S->Q = Q;
    S->pw = pw;
    S->H = H;
    S->valid = 0;
    S->k = S->ja = S->jf = S->age = 0;
}

/* out (+)= sum_{j=lo}^{hi} E^{top-j} G u_j, i.e. the columns of ages top-hi .. top-lo. */
static void cols_dot(const ctrl_controller *c, const Sliding *S, int64_t top, int64_t lo,
                     int64_t hi, double *out, int accumulate)
{
    int m = c->cfg.m;
    tbl_flat_dot(S->flat, c->cfg.n, S->Q * m, (S->Q - 1 - (top - lo)) * m, ctrl_hist_at(c, lo),
                 (hi - lo + 1) * m, out, accumulate);
}

/* Move S's final part on to ja..jf from S->ja..S->jf (jf <= S->jf + 1, ja >= S->ja):
 * H <- E H + G u_jf when jf advances, then minus the columns of S->ja .. ja - 1 that leave,
 * with the sums of tbl_matmul and tbl_flat_dot in their order.  u_new and u_old are the
 * history at jf and at S->ja (the caller's, so that sums sharing a window look them up
 * once). */
static inline void move_on(ctrl_controller *c, Sliding *S, int64_t ja, int64_t jf,
                           const double *u_new, const double *u_old)
{
    int n = c->cfg.n, m = c->cfg.m;
    int64_t W = S->Q * m, gone = (ja - S->ja) * m;
    const double *leaving = S->flat + (S->Q - 1 - (jf - S->ja)) * m;
    double *H = S->H;
    if (S->jf < jf) {
        const Powers *pw = S->pw;
        const double *E = pw->table != NULL ? pw->table + (size_t)n * n : pw->squares;
        const double *col = S->flat + (S->Q - 1) * m;
        double *w = c->w1;
        for (int i = 0; i < n; ++i) {
            double acc = 0.0;
            for (int l = 0; l < n; ++l) acc += E[i * n + l] * H[l];
            w[i] = acc + tbl_dot(col + i * W, u_new, m);
        }
        for (int i = 0; i < n; ++i)
            H[i] = gone ? w[i] - tbl_dot(leaving + i * W, u_old, gone) : w[i];
    } else if (gone) {
        for (int i = 0; i < n; ++i) H[i] = H[i] - tbl_dot(leaving + i * W, u_old, gone);
    }
}

/* H for the final part ja..jf; returns 0 when that part is empty. */
static int final_part(ctrl_controller *c, Sliding *S, int64_t k, int64_t ja, int64_t jf)
{
    if (ja > jf) {
        S->valid = 0;
        return 0;
    }
    if (S->valid && S->k == k - 1 && jf - 1 <= S->jf && S->jf <= jf && S->ja <= ja
        && S->age < CTRL_REFRESH) {
        move_on(c, S, ja, jf, S->jf < jf ? ctrl_hist_at(c, jf) : NULL,
                ja > S->ja ? ctrl_hist_at(c, S->ja) : NULL);
        S->age += 1;
    } else {
        cols_dot(c, S, jf, ja, jf, S->H, 0);
        S->age = 0;
    }
    S->valid = 1;
    S->k = k;
    S->ja = ja;
    S->jf = jf;
    return 1;
}

/* out = the sum over ja..jb from S's final part ..jf (not empty): H moved to jb, plus the
 * non-final inputs jf + 1 .. jb. */
static inline void from_final(ctrl_controller *c, const Sliding *S, int64_t jb, int64_t jf,
                       double *out)
{
    if (jb == jf) {
        for (int i = 0; i < c->cfg.n; ++i) out[i] = S->H[i];   /* no libc call for n doubles */
        return;
    }
    tbl_powers_apply(S->pw, jb - jf, S->H, 1, out, c->w2);
    cols_dot(c, S, jb, jf + 1, jb, out, 1);
}

void sums_value(ctrl_controller *c, Sliding *S, int64_t k, int64_t ja, int64_t jb, int64_t jf,
                double *out)
{
    int n = c->cfg.n;
    if (jb < ja) {
        S->valid = 0;
        memset(out, 0, sizeof(double) * (size_t)n);
        return;
    }
    if ((jb - ja + 1) * n * c->cfg.m <= c->cfg.direct_max) {
        S->valid = 0;
        cols_dot(c, S, jb, ja, jb, out, 0);
        return;
    }
    if (jf > jb) jf = jb;
    if (final_part(c, S, k, ja, jf)) from_final(c, S, jb, jf, out);
    else if (jb > jf) cols_dot(c, S, jb, ja, jb, out, 0);   /* ja > jf: nothing final */
    else memset(out, 0, sizeof(double) * (size_t)n);
}

/* The step of count sums that slide in lockstep over the same window (U2's q tails: the
 * same ja, jb, jf at every step), in one pass: out[a n ..] = the value of S[a].  Where every
 * sum's final part continues by one input, final_part's update and sums_value's ending are
 * done for all of them without the per-sum checks and calls (move_on, from_final: the same
 * rounding).  Anything else goes to sums_value one sum at a time. */
void sums_value_all(ctrl_controller *c, Sliding *S, int count, int64_t k, int64_t ja,
                    int64_t jb, int64_t jf, double *out)
{
    int n = c->cfg.n;
    const Sliding *S0 = &S[0];
    if (jf > jb) jf = jb;
    int lockstep = ja <= jf && (jb - ja + 1) * n * c->cfg.m > c->cfg.direct_max && S0->valid
                   && S0->k == k - 1 && S0->jf + 1 == jf && S0->ja <= ja
                   && S0->age < CTRL_REFRESH;
    for (int a = 1; a < count && lockstep; ++a)
        lockstep = S[a].valid == S0->valid && S[a].k == S0->k && S[a].ja == S0->ja
                   && S[a].jf == S0->jf && S[a].age == S0->age && S[a].Q == S0->Q;
    if (!lockstep) {
        for (int a = 0; a < count; ++a) sums_value(c, &S[a], k, ja, jb, jf, out + (size_t)a * n);
        return;
    }
    const double *u_new = ctrl_hist_at(c, jf), *u_old = ctrl_hist_at(c, S0->ja);
    for (int a = 0; a < count; ++a) {
        Sliding *Sa = &S[a];
        move_on(c, Sa, ja, jf, u_new, u_old);
        from_final(c, Sa, jb, jf, out + (size_t)a * n);
        Sa->age += 1;
        Sa->k = k;
        Sa->ja = ja;
        Sa->jf = jf;
    }
}
