/* The controllers' step: dwell logic (5)-(6), the linear engine of U1 (4), U2 (10)-(12) and
 * the single-mode predictor, the exact predictor (18) and state feedback.  The formulas
 * and their indices are those of docs/architecture.md and controllers/predictors.py;
 * e = 1 ("exact") or 0 ("compat"), D_c = N h, n_tau = tau / h, s the mode of the last
 * switch seen. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "conv.h"
#include "tables.h"

#define FAIL(status, ...) return ctrl_fail(msg, msg_size, (status), __VA_ARGS__)

/* ---------------------------------------------------------------- input history */
/* Formula index j holds u_{j - shift} (history "published") or u_j ("own"); a value not yet
 * computed is 0; j < 0 reads u_history.  u_k is committed at the start of step k + 1 so
 * that the prediction read after a step sees the window the step saw. */
static void hist_write(ctrl_controller *c, int64_t j, const double *v)
{
    int m = c->cfg.m;
    int64_t i = ctrl_imod(j, c->L);
    for (int r = 0; r < m; ++r) {
        double x = v ? v[r] : 0.0;
        c->buf[i * m + r] = x;
        c->buf[(i + c->L) * m + r] = x;
    }
}

static void hist_begin(ctrl_controller *c, int64_t k)
{
    if (c->has_pending) {
        hist_write(c, c->pending_k + c->cfg.shift, c->pending);
        c->has_pending = 0;
    }
    if (c->cfg.shift <= 0) hist_write(c, k, NULL);
}

static void hist_end(ctrl_controller *c, int64_t k, const double *u)
{
    if (k + c->cfg.shift >= 0) {
        memcpy(c->pending, u, sizeof(double) * (size_t)c->cfg.m);
        c->has_pending = 1;
        c->pending_k = k;
    }
}

/* out (+)= sum_{j=ja}^{jb} X(age) u_j from a flat table with Q blocks, where the first
 * window entry meets block b0 (ages fall by one per block). */
static void window_dot(const ctrl_controller *c, const double *flat, int rows, int64_t Q,
                       int64_t b0, int64_t ja, int64_t jb, double *out, int accumulate)
{
    int m = c->cfg.m;
    tbl_flat_dot(flat, rows, Q * m, b0 * m, ctrl_hist_at(c, ja), (jb - ja + 1) * m, out,
                 accumulate);
}

/* ---------------------------------------------------------------- the linear engine */
/* S_k of (7): sum_{j=k-N}^{k-N+n_tau-e} C_s(k - N + n_tau - e - j) u_j, kept up to date in
 * O(n m) per step inside a dwell window (k + n_tau constant) by removing the term that
 * leaves, recomputed in full when the window changes. */
static const double *dwell_sum(ctrl_controller *c, int64_t k, int64_t nt, int s)
{
    int64_t N = c->cfg.N, e = c->cfg.e, Q = c->seven_Q;
    int64_t ja = k - N, jb = k - N + nt - e;
    int n = c->cfg.n, m = c->cfg.m;
    const double *flat = c->seven_cols[s];
    if (jb < ja) {
        c->S_key_valid = 0;
        return NULL;
    }
    if (c->S_key_valid && c->S_key_kn == k + nt && c->S_key_s == s && c->S_final
        && c->S_k == k - 1) {
        int64_t blk = Q - 1 - (nt + 1 - e), W = Q * m;
        const double *u = ctrl_hist_at(c, k - 1 - N);
        for (int r = 0; r < n; ++r) {
            double acc = 0.0;
            for (int col = 0; col < m; ++col) acc += flat[r * W + blk * m + col] * u[col];
            c->S[r] = c->S[r] - acc;
        }
    } else {
        window_dot(c, flat, n, Q, Q - 1 - nt + e, ja, jb, c->S, 0);
        c->S_key_valid = 1;
        c->S_key_kn = k + nt;
        c->S_key_s = s;
        c->S_final = jb <= k - 1 + (c->cfg.shift < 0 ? c->cfg.shift : 0);
    }
    c->S_k = k;
    return c->S;
}

/* tails_v[a] = sum_{j=k-N+n_tau}^{k-e} E_a^{k-e-j} G_a u_j for every triple, once per step. */
static void tails(ctrl_controller *c, int64_t k, int64_t nt)
{
    int64_t N = c->cfg.N, e = c->cfg.e;
    int64_t jf = k - 1 + (c->cfg.shift < 0 ? c->cfg.shift : 0);
    if (c->tails_k == k) return;
    sums_value_all(c, c->tail, c->q, k, k - N + nt, k - e, jf, c->tails_v);
    c->tails_k = k;
}

/* The mask of the FFT convolution at step k: the window's lower end k - N + n_tau while it
 * stays put (inside a dwell window), else its last such value; every input below it is
 * outside the window (older than N, or before the dwell window's start).  It never
 * decreases. */
static int64_t conv_mask(const ctrl_controller *c, int64_t k, int64_t nt)
{
    int64_t ja = k - c->cfg.N + nt, dwell_start = c->k0 + c->cfg.n_d - c->cfg.N;
    if (!c->cfg.use_dwell) return INT64_MIN;
    return ja < dwell_start ? ja : dwell_start;
}

/* u += sum_{j=k-N+n_tau}^{k-e} c(k - j) u_j with the FFT's levels: the ages below the
 * nearer level's first summed directly, the others by conv_add (a level whose ages are all
 * beyond the window's N - n_tau adds nothing). */
static void input_sum_conv(ctrl_controller *c, int64_t k, int64_t nt, double *u)
{
    int64_t N = c->cfg.N, e = c->cfg.e, near = conv_first_age(c->conv[0]);
    int64_t lo = k - N + nt > k - near + 1 ? k - N + nt : k - near + 1;
    if (k - e >= lo) window_dot(c, c->c, c->cfg.m, N + 1, N - (k - lo), lo, k - e, u, 1);
    for (int l = 0; l < 2 && c->conv[l] != NULL; ++l)
        if (N - nt >= conv_first_age(c->conv[l]))
            conv_add(c->conv[l], c, k, conv_mask(c, k, nt), u);
}

static void step_linear(ctrl_controller *c, int64_t k, const double *x, double *u)
{
    int n = c->cfg.n, m = c->cfg.m, e = c->cfg.e;
    int64_t N = c->cfg.N, nt = c->n_tau;
    int s = c->s0 - 1;
    const double *Xt;

    if (nt == N && c->full && c->with_seven && c->full_G[s] != NULL) {
        tbl_matmul(c->full_G[s], x, u, m, n, 1);
        window_dot(c, c->full_D[s], m, N + 1, e, k - N, k - e, u, 1);
        c->Xt_valid = 0;
        c->S_key_valid = 0;
    } else if (nt == N && c->full && c->with_seven) {
        /* X(t + D_c) = E_s^N x + the running (7) sum over [k - N, k - e] */
        int64_t jf = k - 1 + (c->cfg.shift < 0 ? c->cfg.shift : 0);
        tbl_powers_apply(&c->seven_pw[s], N, x, 1, c->Xt, c->v3);
        sums_value(c, &c->seven_sums[s], k, k - N, k - e, jf, c->v2);
        for (int i = 0; i < n; ++i) c->Xt[i] += c->v2[i];
        c->Xt_valid = 1;
        c->S_key_valid = 0;
        tbl_matmul(c->M + (size_t)N * m * n, c->Xt, u, m, n, 1);
    } else {
        if (c->with_seven) {
            const double *S;
            tbl_powers_apply(&c->seven_pw[s], nt, x, 1, c->Xt, c->v3);
            if ((S = dwell_sum(c, k, nt, s)) != NULL)
                for (int i = 0; i < n; ++i) c->Xt[i] += S[i];
            c->Xt_valid = 1;
            Xt = c->Xt;
        } else {
            memcpy(c->Xt, x, sizeof(double) * (size_t)n);
            c->Xt_valid = 1;
            Xt = c->Xt;
        }
        tbl_matmul(c->M + (size_t)nt * m * n, Xt, u, m, n, 1);
    }
    if (c->u_running) {
        /* sum_l c(l) u_{k-l} = (1/q) sum_a K_a sum_j E_a^{k-e-j} G_a u_j (same window) */
        tails(c, k, nt);
        for (int r = 0; r < m; ++r) {
            double acc = 0.0;
            for (int a = 0; a < c->q; ++a)
                for (int i = 0; i < n; ++i)
                    acc += c->K_tri[((size_t)a * m + r) * n + i] * c->tails_v[a * n + i];
            u[r] += acc / c->q;
        }
    } else if (c->conv[0] != NULL) {
        input_sum_conv(c, k, nt, u);
    } else if (k - e >= k - N + nt) {
        window_dot(c, c->c, m, N + 1, nt, k - N + nt, k - e, u, 1);
    }
    c->has_last = 1;
    c->last_k = k;
    c->last_nt = nt;
    c->last_s = s;
    memcpy(c->x_last, x, sizeof(double) * (size_t)n);
}

/* (1/q) sum_i [E_i^{N - n_tau} X(t + tau) + sum_{j=k-N+n_tau}^{k-e} E_i^{k-e-j} G_i u_j]. */
static void predict_linear(ctrl_controller *c)
{
    int n = c->cfg.n, e = c->cfg.e;
    int64_t N = c->cfg.N, k = c->last_k, nt = c->last_nt;
    int64_t jf = k - 1 + (c->cfg.shift < 0 ? c->cfg.shift : 0);
    double *Xt = c->Xt;
    if (!c->Xt_valid) {
        int s = c->last_s;
        tbl_powers_apply(&c->seven_pw[s], N, c->x_last, 1, Xt, c->v3);
        sums_value(c, &c->seven_sums[s], k, k - N, k - e, jf, c->v2);
        for (int i = 0; i < n; ++i) Xt[i] += c->v2[i];
        c->Xt_valid = 1;
    }
    memset(c->P, 0, sizeof(double) * (size_t)n);
    for (int a = 0; a < c->q; ++a) {
        tbl_powers_apply(&c->avg_pw[a], N - nt, Xt, 1, c->v1, c->v3);
        for (int i = 0; i < n; ++i) c->P[i] += c->v1[i];
    }
    if (c->pred_direct) {
        for (int i = 0; i < n; ++i) c->P[i] /= c->q;
        if (nt <= N - e)
            window_dot(c, c->avg_cols, n, N + 1, nt + e, k - N + nt, k - e, c->P, 1);
        return;
    }
    tails(c, k, nt);
    for (int a = 0; a < c->q; ++a)
        for (int i = 0; i < n; ++i) c->P[i] += c->tails_v[(size_t)a * n + i];
    for (int i = 0; i < n; ++i) c->P[i] /= c->q;
}

/* ---------------------------------------------------------------- exact predictor (18) */
static int64_t upper_bound(const int64_t *a, int64_t lo, int64_t len, int64_t value)
{
    int64_t hi = len;
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (a[mid] <= value) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static int mode_at(const ctrl_controller *c, int64_t q)
{
    return c->sw_modes[upper_bound(c->sw, 0, c->n_sw, q) - 1];
}

/* P <- E_m^{b-a} P + sum_{j=a-N}^{b-N-e} E_m^{b-N-e-j} G_m u_j over the constant-mode
 * segments [a, b) of [k, k + N], then u_k = K_{sigma(t_{k+N+1-e})} P.  The first and last
 * segment sums run (Sliding); an interior segment is summed once its inputs are final. */
static void step_exact(ctrl_controller *c, int64_t k, const double *x, double *u)
{
    int n = c->cfg.n, m = c->cfg.m, e = c->cfg.e;
    int64_t N = c->cfg.N, count = 0;
    int64_t i0 = upper_bound(c->sw, 0, c->n_sw, k) - 1;
    int64_t i1 = upper_bound(c->sw, i0, c->n_sw, k + N - e);
    int64_t last = i1 - i0 - 1;
    int64_t jf = k - 1 + (c->cfg.shift < 0 ? c->cfg.shift : 0);
    memcpy(c->P, x, sizeof(double) * (size_t)n);
    for (int64_t seg = 0; seg <= last; ++seg) {
        int64_t a = seg == 0 ? k : c->sw[i0 + seg];
        int64_t b = seg == last ? k + N : c->sw[i0 + seg + 1];
        int i = c->sw_modes[i0 + seg] - 1;
        int64_t ja = a - N, jb = b - N - e;
        tbl_powers_apply(&c->pw[i], b - a, c->P, 1, c->v1, c->v3);
        memcpy(c->P, c->v1, sizeof(double) * (size_t)n);
        if (seg == 0 || seg == last) {
            sums_value(c, seg == 0 ? &c->first[i] : &c->last[i], k, ja, jb, jf, c->v1);
        } else {
            int64_t hit = -1;
            for (int64_t t = 0; t < c->int_count && hit < 0; ++t)
                if (c->int_ab[2 * t] == a && c->int_ab[2 * t + 1] == b) hit = t;
            if (hit >= 0)
                memcpy(c->v1, c->int_v + hit * n, sizeof(double) * (size_t)n);
            else
                window_dot(c, c->cols[i], n, N + 1, N - (jb - ja), ja, jb, c->v1, 0);
            if (jb <= jf && count < c->int_cap) {
                c->new_ab[2 * count] = a;
                c->new_ab[2 * count + 1] = b;
                memcpy(c->new_v + count * n, c->v1, sizeof(double) * (size_t)n);
                ++count;
            }
        }
        for (int r = 0; r < n; ++r) c->P[r] += c->v1[r];
    }
    {   /* the cache keeps exactly the interior segments of this step */
        int64_t *ab = c->int_ab;
        double *v = c->int_v;
        c->int_ab = c->new_ab;
        c->int_v = c->new_v;
        c->new_ab = ab;
        c->new_v = v;
        c->int_count = count;
    }
    c->pred_valid = 1;
    tbl_matmul(c->K + (size_t)(mode_at(c, k + N + 1 - e) - 1) * m * n, c->P, u, m, n, 1);
}

/* ---------------------------------------------------------------- public step */
int ctrl_step(ctrl_controller *c, int64_t k, const double *x, int sigma, double *u, char *msg,
              size_t msg_size)
{
    if (c == NULL || x == NULL || u == NULL)
        FAIL(CTRL_ERR_VALUE, "ctrl_step: controller, x and u must not be NULL");
    const Config *cfg = &c->cfg;
    if (k != c->k)
        FAIL(CTRL_ERR_SEQUENCE, "k = %lld but the next call must be at k = %lld (t = %s); "
             "calls must follow the grid in order without repeats or gaps (reset to start "
             "over)", (long long)k, (long long)c->k, NUM(c->t0 + (double)c->k * cfg->h));
    for (int i = 0; i < cfg->n; ++i)
        if (!isfinite(x[i]))
            FAIL(CTRL_ERR_VALUE, "x at t = %s: entry [%d] is %g; expected a finite number",
                 NUM(c->t0 + (double)k * cfg->h), i + 1, x[i]);
    if (sigma < 1 || sigma > cfg->p)
        FAIL(CTRL_ERR_VALUE, "sigma = %d at t = %s is out of range; modes are 1..%d", sigma,
             NUM(c->t0 + (double)k * cfg->h), cfg->p);
    if (cfg->kind == CTRL_EXACT && mode_at(c, k) != sigma)
        FAIL(CTRL_ERR_VALUE, "sigma = %d at t = %s but the signal given to the exact "
             "predictor has mode %d there", sigma, NUM(c->t0 + (double)k * cfg->h), mode_at(c, k));
    if (sigma != c->sigma_prev) {
        /* without dwell knowledge the (7) part keeps the mode of t0 */
        if (cfg->use_dwell || c->s0 == 0) {
            c->k0 = k;
            c->s0 = sigma;
        }
        c->sigma_prev = sigma;
    }
    if (cfg->use_dwell) {
        int64_t nt = c->k0 + cfg->n_d - k;
        c->n_tau = nt < 0 ? 0 : (nt > cfg->N ? cfg->N : nt);
    } else {
        c->n_tau = 0;
    }
    switch (cfg->kind) {
    case CTRL_STATE_FEEDBACK:
        tbl_matmul(c->K + (size_t)(sigma - 1) * cfg->m * cfg->n, x, u, cfg->m, cfg->n, 1);
        memcpy(c->P, x, sizeof(double) * (size_t)cfg->n);
        c->pred_valid = 1;
        break;
    case CTRL_EXACT:
        hist_begin(c, k);
        step_exact(c, k, x, u);
        hist_end(c, k, u);
        break;
    default:
        hist_begin(c, k);
        step_linear(c, k, x, u);
        c->pred_valid = 0;
        hist_end(c, k, u);
        break;
    }
    c->k = k + 1;
    return CTRL_OK;
}

int ctrl_step_many(ctrl_controller *c, int64_t k0, int64_t count, const double *xs,
                   const int32_t *sigmas, double *us, double *Ps, double *taus, char *msg,
                   size_t msg_size)
{
    if (c == NULL || (count > 0 && (xs == NULL || sigmas == NULL || us == NULL)))
        FAIL(CTRL_ERR_VALUE, "ctrl_step_many: controller, xs, sigmas and us must not be NULL");
    int n = c->cfg.n, m = c->cfg.m;
    for (int64_t i = 0; i < count; ++i) {
        int st = ctrl_step(c, k0 + i, xs + i * n, sigmas[i], us + i * m, msg, msg_size);
        if (st != CTRL_OK) return st;
        if (Ps != NULL) ctrl_prediction(c, Ps + i * n);
        if (taus != NULL) taus[i] = ctrl_tau(c);
    }
    return CTRL_OK;
}

double ctrl_tau(const ctrl_controller *c)
{
    return c == NULL ? NAN : (double)c->n_tau * c->cfg.h;
}

double ctrl_t0(const ctrl_controller *c)
{
    return c == NULL ? NAN : c->t0;
}

void ctrl_prediction(ctrl_controller *c, double *P)
{
    if (c == NULL || P == NULL) return;
    if (!c->pred_valid) {
        predict_linear(c);
        c->pred_valid = 1;
    }
    memcpy(P, c->P, sizeof(double) * (size_t)c->cfg.n);
}

void ctrl_dims(const ctrl_controller *c, int *n, int *m, int *p, int64_t *N, int64_t *k_next)
{
    if (c == NULL) return;
    if (n) *n = c->cfg.n;
    if (m) *m = c->cfg.m;
    if (p) *p = c->cfg.p;
    if (N) *N = c->cfg.N;
    if (k_next) *k_next = c->k;
}

