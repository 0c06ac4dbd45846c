/* Construction of a controller: validation (params.c), the coefficient tables of every law
 * through the plant's expm (tables.c), reset, and release.  See step.c for the step. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "conv.h"
#include "tables.h"

#define FAIL(status, ...) return ctrl_fail(msg, msg_size, (status), __VA_ARGS__)

int ctrl_zoh(const double *A, const double *B, int n, int m, double h, double *E, double *G,
             char *msg, size_t msg_size)
{
    if (n < 1 || n > CTRL_MAX_N || m < 1 || m > CTRL_MAX_M)
        FAIL(CTRL_ERR_DIMENSION, "ctrl_zoh: n = %d, m = %d outside 1..%d, 1..%d", n, m,
             CTRL_MAX_N, CTRL_MAX_M);
    if (A == NULL || B == NULL || E == NULL || G == NULL)
        FAIL(CTRL_ERR_VALUE, "ctrl_zoh: NULL argument");
    if (!isfinite(h) || !(h > 0))
        FAIL(CTRL_ERR_VALUE, "h = %s must be a finite number > 0", NUM(h));
    for (int i = 0; i < n * n; ++i)
        if (!isfinite(A[i]))
            FAIL(CTRL_ERR_VALUE, "A[%d,%d] = %g must be finite", i / n + 1, i % n + 1, A[i]);
    for (int i = 0; i < n * m; ++i)
        if (!isfinite(B[i]))
            FAIL(CTRL_ERR_VALUE, "B[%d,%d] = %g must be finite", i / m + 1, i % m + 1, B[i]);
    int st = tbl_zoh(NULL, A, B, n, m, h, E, G);
    if (st == -2) FAIL(CTRL_ERR_MEMORY, "out of memory");
    if (st != 0) FAIL(CTRL_ERR_VALUE, "the matrix exponential of [[A, B], [0, 0]] h failed");
    return CTRL_OK;
}

static void free_tables(ctrl_controller *c)
{
    int p = c->cfg.p;
    for (int i = 0; i < p; ++i) {
        if (c->seven_cols && !c->seven_shared) mem_free(&c->mem, c->seven_cols[i]);
        if (c->full_G) mem_free(&c->mem, c->full_G[i]);
        if (c->full_D) mem_free(&c->mem, c->full_D[i]);
        if (c->seven_pw) tbl_powers_free(&c->mem, &c->seven_pw[i]);
        if (c->pw) tbl_powers_free(&c->mem, &c->pw[i]);
        if (c->seven_sums) mem_free(&c->mem, c->seven_sums[i].H);
        if (c->first) mem_free(&c->mem, c->first[i].H);
        if (c->last) mem_free(&c->mem, c->last[i].H);
    }
    for (int a = 0; a < c->n_cols && c->cols; ++a) mem_free(&c->mem, c->cols[a]);
    for (int a = 0; a < c->q; ++a) {
        if (c->avg_pw) tbl_powers_free(&c->mem, &c->avg_pw[a]);
        if (c->tail) mem_free(&c->mem, c->tail[a].H);
    }
    mem_free(&c->mem, c->seven_cols);
    mem_free(&c->mem, c->seven_sums);
    mem_free(&c->mem, c->full_G);
    mem_free(&c->mem, c->full_D);
    mem_free(&c->mem, c->cols);
    mem_free(&c->mem, c->seven_pw);
    mem_free(&c->mem, c->pw);
    mem_free(&c->mem, c->first);
    mem_free(&c->mem, c->last);
    mem_free(&c->mem, c->avg_pw);
    mem_free(&c->mem, c->tail);
    mem_free(&c->mem, c->K_tri);
    mem_free(&c->mem, c->tails_v);
    mem_free(&c->mem, c->M);
    mem_free(&c->mem, c->c);
    for (int l = 0; l < 2; ++l) {
        conv_free(c->conv[l]);
        c->conv[l] = NULL;
    }
    mem_free(&c->mem, c->avg_cols);
    mem_free(&c->mem, c->int_ab);
    mem_free(&c->mem, c->int_v);
    mem_free(&c->mem, c->new_ab);
    mem_free(&c->mem, c->new_v);
}

void ctrl_free(ctrl_controller *c)
{
    if (c == NULL) return;
    free_tables(c);
    mem_free(&c->mem, c->K);
    mem_free(&c->mem, c->instants);
    mem_free(&c->mem, c->modes);
    mem_free(&c->mem, c->sw);
    mem_free(&c->mem, c->sw_modes);
    mem_free(&c->mem, c->buf);
    mem_free(&c->mem, c->pending);
    mem_free(&c->mem, c->u_hist);
    mem_free(&c->mem, c->S);
    mem_free(&c->mem, c->Xt);
    mem_free(&c->mem, c->x_last);
    mem_free(&c->mem, c->P);
    mem_free(&c->mem, c->v1);
    mem_free(&c->mem, c->v2);
    mem_free(&c->mem, c->v3);
    mem_free(&c->mem, c->w1);
    mem_free(&c->mem, c->w2);
    mem_free(&c->mem, c->um);
    {
        Mem mem = c->mem;
        mem_free(&mem, c);
    }
}

static int zoh_or_fail(const Mem *mem, const double *A, const double *B, const Config *cfg,
                       double *E,
                       double *Gam, const char *what, int index, char *msg, size_t msg_size,
                       const double *E_given, const double *G_given)
{
    int st;
    if (E_given != NULL && G_given != NULL) {   /* the caller's zero-order hold */
        memcpy(E, E_given, sizeof(double) * (size_t)cfg->n * cfg->n);
        memcpy(Gam, G_given, sizeof(double) * (size_t)cfg->n * cfg->m);
        return CTRL_OK;
    }
    st = tbl_zoh(mem, A, B, cfg->n, cfg->m, cfg->h, E, Gam);
    if (st == -2) FAIL(CTRL_ERR_MEMORY, "out of memory computing the exponential of %s", what);
    if (st != 0)
        FAIL(CTRL_ERR_VALUE, "the matrix exponential of %s%.0d h failed (overflow or "
             "singular Pade denominator); reduce h", what, index);
    return CTRL_OK;
}

/* The caller's zero-order hold of mode i (0-based), or NULL. */
#define ZOH_E(par, i) ((par)->zoh_E ? (par)->zoh_E + (size_t)(i) * cfg->n * cfg->n : NULL)
#define ZOH_G(par, i) ((par)->zoh_G ? (par)->zoh_G + (size_t)(i) * cfg->n * cfg->m : NULL)

/* A running sum over a table, with its own Horner vector. */
static int sliding_new(ctrl_controller *c, Sliding *S, const double *flat, int64_t Q,
                       const Powers *pw, int n)
{
    double *H = mem_alloc(&c->mem, (size_t)n, sizeof(double));
    if (H == NULL) return -1;
    sums_init(S, flat, Q, pw, H);
    return 0;
}

/* U1, U2 and the single-mode predictor: M(n_tau), c(l) of (4)/(12) averaged over q triples
 * (K_i, A_i, B_i), each triple's input columns (the prediction), and the (7) tables of
 * every plant mode. */
static int build_linear(ctrl_controller *c, const ctrl_params *par, char *msg, size_t msg_size)
{
    const Config *cfg = &c->cfg;
    int n = cfg->n, m = cfg->m, p = cfg->p, e = cfg->e, kind = cfg->kind;
    int64_t N = cfg->N, top;
    size_t nn = (size_t)n * n, nm = (size_t)n * m, mn = (size_t)m * n;
    double *E = NULL, *Gam = NULL, *R = NULL, *C = NULL, *stackc = NULL;
    int st = CTRL_ERR_MEMORY;

    c->q = kind == CTRL_U2 ? p : 1;
    c->n_top = top = cfg->use_dwell ? (cfg->n_d < N ? cfg->n_d : N) : 0;
    c->with_seven = !(kind == CTRL_SINGLE_MODE || (kind == CTRL_U2 && !e && !cfg->use_dwell));
    c->seven_shared = kind == CTRL_U2;
    c->seven_Q = c->seven_shared ? N + 1 : top + 1;
    if (NEW(E, nn) || NEW(Gam, nm) || NEW(R, (size_t)(N + 1) * mn) || NEW(C, (size_t)(N + 1) * nm)
        || NEW(stackc, (size_t)(N + 1) * m * m) || NEW(c->M, (size_t)(top + 1) * mn)
        || NEW(c->avg_pw, c->q) || NEW(c->tail, c->q) || NEW(c->cols, c->q)
        || NEW(c->K_tri, (size_t)c->q * mn) || NEW(c->tails_v, (size_t)c->q * n)
        || NEW(c->seven_cols, p) || NEW(c->seven_pw, p) || NEW(c->seven_sums, p)
        || NEW(c->full_G, p) || NEW(c->full_D, p))
        goto done;
    for (int a = 0; a < c->q; ++a) {
        int i = kind == CTRL_U2 ? a : cfg->mode;
        const double *Ka = kind == CTRL_U1 ? par->K_bar : par->K + (size_t)i * mn;
        const double *Aa = kind == CTRL_U1 ? par->A_bar : par->A + (size_t)i * nn;
        const double *Ba = kind == CTRL_U1 ? par->B_bar : par->B + (size_t)i * nm;
        double q = (double)c->q;
        const char *what = kind == CTRL_U1 ? "A_bar" : "mode ";
        if ((st = zoh_or_fail(&c->mem, Aa, Ba, cfg, E, Gam, what, kind == CTRL_U1 ? 0 : i + 1,
                              msg, msg_size, kind == CTRL_U1 ? par->zoh_E_bar : ZOH_E(par, i),
                              kind == CTRL_U1 ? par->zoh_G_bar : ZOH_G(par, i))) != CTRL_OK)
            goto done;
        st = CTRL_ERR_MEMORY;
        if (!e)
            for (size_t t = 0; t < nm; ++t) Gam[t] = cfg->h * Ba[t];
        memcpy(c->K_tri + (size_t)a * mn, Ka, sizeof(double) * mn);
        if (tbl_row_powers(&c->mem, Ka, E, m, n, N + 1, R) != 0) goto done;
        for (int64_t t = 0; t <= top; ++t)
            for (size_t z = 0; z < mn; ++z)
                c->M[(size_t)t * mn + z] += R[(size_t)(N - t) * mn + z] / q;
        /* c(l): exact K_i E_i^(l-1) Gamma_i (l >= 1); compat K_i E_i^l h B_i (l >= 0) */
        for (int64_t l = e; l <= N; ++l) {
            double blk[CTRL_MAX_M * CTRL_MAX_M];
            tbl_matmul(R + (size_t)(l - e) * mn, Gam, blk, m, n, m);
            for (int z = 0; z < m * m; ++z) stackc[(size_t)l * m * m + z] += blk[z] / q;
        }
        if (tbl_column_powers(&c->mem, Gam, E, n, m, N + 1, C) != 0) goto done;
        if ((c->cols[a] = tbl_flat_reversed(&c->mem, C, N + 1, n, m, 1.0)) == NULL) goto done;
        c->n_cols = a + 1;
        if (tbl_powers_init(&c->mem, &c->avg_pw[a], E, n, N) != 0) goto done;
        if (sliding_new(c, &c->tail[a], c->cols[a], N + 1, &c->avg_pw[a], n) != 0) goto done;
        if (c->seven_shared) c->seven_cols[a] = c->cols[a];
    }
    if ((c->c = tbl_flat_reversed(&c->mem, stackc, N + 1, m, m, 1.0)) == NULL) goto done;
    c->pred_direct = (N + 1) * n * m <= cfg->direct_max;
    /* u's input sum: the form params.c::choose_sum_form found cheapest */
    c->u_running = cfg->sum_form == CTRL_SUM_RUNNING;
    if (cfg->sum_form == CTRL_SUM_CONV) {
        ConvPlan plan;
        conv_levels(cfg, &plan);
        for (int l = 0; l < plan.levels; ++l)
            if ((c->conv[l] = conv_new(&c->mem, c->c, N, m, plan.B[l], plan.first[l],
                                       plan.end[l])) == NULL)
                goto done;
    }
    for (int a = 0; a < c->q; ++a) c->pred_direct = c->pred_direct && c->avg_pw[a].table;
    if (c->pred_direct) {
        /* small problems: the recorded prediction is two products on averaged tables */
        int64_t W = (N + 1) * m;
        if (NEW(c->avg_cols, (size_t)n * W)) goto done;
        for (int a = 0; a < c->q; ++a)
            for (size_t z = 0; z < (size_t)n * W; ++z) c->avg_cols[z] += c->cols[a][z];
        for (size_t z = 0; z < (size_t)n * W; ++z) c->avg_cols[z] /= c->q;
    }
    for (int s = 0; s < p && c->with_seven; ++s) {
        const double *As = par->A + (size_t)s * nn, *Bs = par->B + (size_t)s * nm;
        st = zoh_or_fail(&c->mem, As, Bs, cfg, E, Gam, "mode ", s + 1, msg, msg_size,
                         ZOH_E(par, s), ZOH_G(par, s));
        if (st != CTRL_OK)
            goto done;
        st = CTRL_ERR_MEMORY;
        if (!e)
            for (size_t t = 0; t < nm; ++t) Gam[t] = cfg->h * Bs[t];
        if (c->seven_cols[s] == NULL) {
            if (tbl_column_powers(&c->mem, Gam, E, n, m, top + 1, C) != 0) goto done;
            c->seven_cols[s] = tbl_flat_reversed(&c->mem, C, top + 1, n, m, 1.0);
            if (c->seven_cols[s] == NULL) goto done;
        }
        if (tbl_powers_init(&c->mem, &c->seven_pw[s], E, n, top) != 0) goto done;
        if (sliding_new(c, &c->seven_sums[s], c->seven_cols[s], c->seven_Q, &c->seven_pw[s],
                        n) != 0)
            goto done;
        c->full = top == N;
        if (top == N && (N + 1) * n * m <= cfg->direct_max) {
            /* tau = D_c: k + n_tau moves with k; a short (7) window is projected through
             * M(N) once (else u = M(N) X(t + D_c) with the running seven_sums) */
            const double *MN = c->M + (size_t)N * mn;
            int64_t W = (N + 1) * m;
            double *I = C, *EN = C + nn, *tmp = C + 2 * nn;
            if ((size_t)(N + 1) * nm < 3 * nn) {
                mem_free(&c->mem, C);
                if (NEW(C, 3 * nn)) goto done;
                I = C, EN = C + nn, tmp = C + 2 * nn;
            }
            memset(I, 0, sizeof(double) * nn);
            for (int d = 0; d < n; ++d) I[d * n + d] = 1.0;
            tbl_powers_apply(&c->seven_pw[s], N, I, n, EN, tmp);
            if (NEW(c->full_G[s], mn) || NEW(c->full_D[s], (size_t)m * W)) goto done;
            tbl_matmul(MN, EN, c->full_G[s], m, n, n);
            for (int r = 0; r < m; ++r)
                for (int64_t b = 0; b < N + 1; ++b)
                    for (int col = 0; col < m; ++col) {
                        double acc = 0.0;
                        for (int l = 0; l < n; ++l)
                            acc += MN[r * n + l] * c->seven_cols[s][l * W + b * m + col];
                        c->full_D[s][r * W + b * m + col] = acc;
                    }
        }
    }
    st = CTRL_OK;
done:
    if (st == CTRL_ERR_MEMORY)
        ctrl_fail(msg, msg_size, st, "out of memory building the tables (N = %lld)",
                  (long long)N);
    mem_free(&c->mem, E);
    mem_free(&c->mem, Gam);
    mem_free(&c->mem, R);
    mem_free(&c->mem, C);
    mem_free(&c->mem, stackc);
    return st;
}

/* Exact predictor: every mode's input columns E_i^r G_i, r <= N, powers E_i^q and the
 * running sums of the first and last segment of the horizon. */
static int build_exact(ctrl_controller *c, const ctrl_params *par, char *msg, size_t msg_size)
{
    const Config *cfg = &c->cfg;
    int n = cfg->n, m = cfg->m, p = cfg->p;
    int64_t N = cfg->N;
    size_t nn = (size_t)n * n, nm = (size_t)n * m;
    double *E = NULL, *Gam = NULL, *C = NULL;
    int st = CTRL_ERR_MEMORY;
    int64_t cap = (cfg->n_signal < N ? cfg->n_signal : N) + 1;

    if (NEW(E, nn) || NEW(Gam, nm) || NEW(C, (size_t)(N + 1) * nm) || NEW(c->cols, p)
        || NEW(c->pw, p) || NEW(c->first, p) || NEW(c->last, p) || NEW(c->int_ab, 2 * cap)
        || NEW(c->new_ab, 2 * cap) || NEW(c->int_v, (size_t)cap * n)
        || NEW(c->new_v, (size_t)cap * n))
        goto done;
    c->int_cap = cap;
    for (int i = 0; i < p; ++i) {
        const double *Ai = par->A + (size_t)i * nn, *Bi = par->B + (size_t)i * nm;
        st = zoh_or_fail(&c->mem, Ai, Bi, cfg, E, Gam, "mode ", i + 1, msg, msg_size,
                         ZOH_E(par, i), ZOH_G(par, i));
        if (st != CTRL_OK)
            goto done;
        st = CTRL_ERR_MEMORY;
        if (!cfg->e)
            for (size_t t = 0; t < nm; ++t) Gam[t] = cfg->h * Bi[t];
        if (tbl_column_powers(&c->mem, Gam, E, n, m, N + 1, C) != 0) goto done;
        if ((c->cols[i] = tbl_flat_reversed(&c->mem, C, N + 1, n, m, 1.0)) == NULL) goto done;
        c->n_cols = i + 1;
        if (tbl_powers_init(&c->mem, &c->pw[i], E, n, N) != 0) goto done;
        if (sliding_new(c, &c->first[i], c->cols[i], N + 1, &c->pw[i], n) != 0
            || sliding_new(c, &c->last[i], c->cols[i], N + 1, &c->pw[i], n) != 0)
            goto done;
    }
    st = CTRL_OK;
done:
    if (st == CTRL_ERR_MEMORY)
        ctrl_fail(msg, msg_size, st, "out of memory building the tables (N = %lld)",
                  (long long)N);
    mem_free(&c->mem, E);
    mem_free(&c->mem, Gam);
    mem_free(&c->mem, C);
    return st;
}

int ctrl_create(const ctrl_params *par, ctrl_controller **out, char *msg, size_t msg_size)
{
    Config cfg;
    ctrl_controller *c;
    int st;

    if (out == NULL) FAIL(CTRL_ERR_VALUE, "out: missing (NULL pointer)");
    *out = NULL;
    if ((st = ctrl_check_params(par, &cfg, msg, msg_size)) != CTRL_OK) return st;
    Mem mem = {par->allocate, par->release};
    if ((mem.allocate == NULL) != (mem.release == NULL))
        FAIL(CTRL_ERR_VALUE, "allocate and release: give both or neither");
    if ((c = mem_alloc(&mem, 1, sizeof *c)) == NULL) FAIL(CTRL_ERR_MEMORY, "out of memory");
    c->mem = mem;
    c->cfg = cfg;
    c->L = ctrl_history_length(&cfg);
    int n = cfg.n, m = cfg.m, p = cfg.p;
    if (NEW(c->buf, 2 * c->L * m) || NEW(c->pending, m) || NEW(c->u_hist, m) || NEW(c->S, n)
        || NEW(c->Xt, n) || NEW(c->x_last, n) || NEW(c->P, n) || NEW(c->v1, n * n)
        || NEW(c->v2, n * n) || NEW(c->v3, n * n) || NEW(c->w1, n) || NEW(c->w2, n)
        || NEW(c->um, m)) {
        ctrl_free(c);
        FAIL(CTRL_ERR_MEMORY, "out of memory");
    }
    if (cfg.kind == CTRL_EXACT || cfg.kind == CTRL_STATE_FEEDBACK) {
        if (NEW(c->K, (size_t)p * m * n)) {
            ctrl_free(c);
            FAIL(CTRL_ERR_MEMORY, "out of memory");
        }
        memcpy(c->K, par->K, sizeof(double) * (size_t)p * m * n);
    }
    if (cfg.kind == CTRL_EXACT) {
        if (NEW(c->instants, cfg.n_signal) || NEW(c->modes, cfg.n_signal)) {
            ctrl_free(c);
            FAIL(CTRL_ERR_MEMORY, "out of memory");
        }
        memcpy(c->instants, par->signal_instants, sizeof(double) * (size_t)cfg.n_signal);
        memcpy(c->modes, par->signal_modes, sizeof(int32_t) * (size_t)cfg.n_signal);
        st = build_exact(c, par, msg, msg_size);
    } else if (cfg.kind != CTRL_STATE_FEEDBACK) {
        st = build_linear(c, par, msg, msg_size);
    }
    if (st == CTRL_OK) st = ctrl_reset(c, 0.0, NULL, NULL, msg, msg_size);
    if (st != CTRL_OK) {
        ctrl_free(c);
        return st;
    }
    *out = c;
    return CTRL_OK;
}

/* ---------------------------------------------------------------- reset */
int ctrl_prepare_signal(ctrl_controller *c, double t0, int64_t **sw, int32_t **sw_modes,
                        int64_t *n_sw, char *msg, size_t msg_size)
{
    double h = c->cfg.h;
    int64_t count = 0, len = c->cfg.n_signal;
    *sw = NULL;
    *sw_modes = NULL;
    *n_sw = 0;
    if (c->cfg.kind != CTRL_EXACT) return CTRL_OK;
    for (int64_t i = 0; i < len; ++i) {
        double steps = rint((c->instants[i] - t0) / h);
        if (!(fabs(c->instants[i] - (t0 + steps * h)) <= 1e-6 * h) || fabs(steps) > 9e15)
            FAIL(CTRL_ERR_VALUE, "signal: switching instant %s is not on the grid t0 + k h "
                 "(t0 = %s, h = %s)", NUM(c->instants[i]), NUM(t0), NUM(h));
        if (i == 0 && steps > 0)
            FAIL(CTRL_ERR_VALUE, "signal: first instant %s is after t0 = %s; the mode "
                 "at t0 is undefined", NUM(c->instants[0]), NUM(t0));
    }
    if (NEW(*sw, len) || NEW(*sw_modes, len)) {
        mem_free(&c->mem, *sw);
        *sw = NULL;
        FAIL(CTRL_ERR_MEMORY, "out of memory");
    }
    for (int64_t i = 0; i < len; ++i) {
        if (i > 0 && c->modes[i] == c->modes[i - 1]) continue;
        (*sw)[count] = (int64_t)rint((c->instants[i] - t0) / h);
        (*sw_modes)[count] = c->modes[i];
        ++count;
    }
    *n_sw = count;
    return CTRL_OK;
}

void ctrl_clear_dynamic(ctrl_controller *c)
{
    int n = c->cfg.n;
    c->has_pending = 0;
    c->pending_k = -1;
    memset(c->S, 0, sizeof(double) * (size_t)n);
    c->S_key_valid = 0;
    c->S_key_kn = 0;
    c->S_key_s = 0;
    c->S_final = 0;
    c->S_k = -1;
    c->has_last = 0;
    c->last_k = c->last_nt = 0;
    c->last_s = 0;
    c->Xt_valid = 0;
    memset(c->Xt, 0, sizeof(double) * (size_t)n);
    memset(c->x_last, 0, sizeof(double) * (size_t)n);
    for (int a = 0; a < c->q && c->tail; ++a) c->tail[a].valid = 0;
    for (int s = 0; s < c->cfg.p; ++s) {
        if (c->seven_sums) c->seven_sums[s].valid = 0;
        if (c->first) c->first[s].valid = 0;
        if (c->last) c->last[s].valid = 0;
    }
    c->int_count = 0;
    c->tails_k = -1;
    conv_invalidate(c->conv[0]);
    conv_invalidate(c->conv[1]);
}

int ctrl_reset(ctrl_controller *c, double t0, const double *x0, const double *u_history,
               char *msg, size_t msg_size)
{
    int n, m, st;
    int64_t *sw, n_sw;
    int32_t *sw_modes;

    if (c == NULL) FAIL(CTRL_ERR_VALUE, "controller: missing (NULL pointer)");
    n = c->cfg.n;
    m = c->cfg.m;
    if (!isfinite(t0)) FAIL(CTRL_ERR_VALUE, "t0 = %g is not finite", t0);
    for (int i = 0; x0 && i < n; ++i)
        if (!isfinite(x0[i]))
            FAIL(CTRL_ERR_VALUE, "x0[%d] = %g must be a finite number", i + 1, x0[i]);
    for (int i = 0; u_history && i < m; ++i)
        if (!isfinite(u_history[i]))
            FAIL(CTRL_ERR_VALUE, "u_history[%d] = %g must be a finite number", i + 1,
                 u_history[i]);
    if ((st = ctrl_prepare_signal(c, t0, &sw, &sw_modes, &n_sw, msg, msg_size)) != CTRL_OK)
        return st;
    mem_free(&c->mem, c->sw);
    mem_free(&c->mem, c->sw_modes);
    c->sw = sw;
    c->sw_modes = sw_modes;
    c->n_sw = n_sw;
    c->t0 = t0;
    c->k = c->k0 = 0;
    c->s0 = c->sigma_prev = 0;
    c->n_tau = 0;
    for (int i = 0; i < m; ++i) c->u_hist[i] = u_history ? u_history[i] : 0.0;
    for (int i = 0; i < n; ++i) c->P[i] = x0 ? x0[i] : 0.0;
    c->pred_valid = 1;
    for (int64_t j = 0; j < 2 * c->L; ++j)
        memcpy(c->buf + j * m, c->u_hist, sizeof(double) * (size_t)m);
    ctrl_clear_dynamic(c);
    return CTRL_OK;
}


int ctrl_input_sum(const ctrl_controller *c, int64_t *blocks)
{
    int linear = c != NULL && c->cfg.kind != CTRL_EXACT && c->cfg.kind != CTRL_STATE_FEEDBACK;
    for (int l = 0; l < 2 && blocks; ++l)
        blocks[l] = linear && c->cfg.sum_form == CTRL_SUM_CONV ? c->cfg.conv_B[l] : 0;
    return linear ? c->cfg.sum_form : -1;
}

size_t ctrl_nbytes(const ctrl_controller *c)
{
    if (c == NULL) return 0;
    const Config *cfg = &c->cfg;
    size_t n = (size_t)cfg->n, m = (size_t)cfg->m, N1 = (size_t)cfg->N + 1;
    size_t total = sizeof(double) * (2 * (size_t)c->L * m + 6 * n + 3 * n * n);
    total += sizeof(double) * (size_t)c->n_cols * N1 * n * m;
    for (int i = 0; i < cfg->p; ++i) {
        if (c->seven_cols && c->seven_cols[i] && !c->seven_shared)
            total += sizeof(double) * (size_t)c->seven_Q * n * m;
        if (c->full_G && c->full_G[i]) total += sizeof(double) * (m * n + N1 * m * m);
        if (c->seven_pw) total += tbl_powers_bytes(&c->seven_pw[i]);
        if (c->pw) total += tbl_powers_bytes(&c->pw[i]);
    }
    for (int a = 0; a < c->q && c->avg_pw; ++a) total += tbl_powers_bytes(&c->avg_pw[a]);
    if (c->M) total += sizeof(double) * ((size_t)(c->n_top + 1) * m * n + N1 * m * m);
    if (c->avg_cols) total += sizeof(double) * N1 * n * m;
    total += conv_nbytes(c->conv[0]) + conv_nbytes(c->conv[1]);
    if (c->K) total += sizeof(double) * (size_t)cfg->p * m * n;
    if (c->int_ab) total += 2 * (size_t)c->int_cap * (2 * sizeof(int64_t) + sizeof(double) * n);
    return total;
}

