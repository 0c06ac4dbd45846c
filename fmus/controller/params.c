/* Parameter validation: sizes first, then pointers, then values; every message names the
 * parameter (1-based indices, as in the FMU's variable names). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "conv.h"

int ctrl_fail(char *msg, size_t msg_size, int status, const char *fmt, ...)
{
    if (msg != NULL && msg_size > 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(msg, msg_size, fmt, ap);
        va_end(ap);
    }
    return status;
}

#define FAIL(status, ...) return ctrl_fail(msg, msg_size, (status), __VA_ARGS__)

const char *ctrl_num(char *buf, double v)
{
    for (int digits = 15; digits <= 17; ++digits) {
        snprintf(buf, 32, "%.*g", digits, v);
        if (strtod(buf, NULL) == v || v != v) break;
    }
    return buf;
}

static const char *const kind_names[] = {"state-feedback", "U1", "U2", "exact", "single-mode"};

/* The integer N with value == N h to 1e-9 relative (swdelay.validation.multiple_of), or -1. */
static int64_t steps_of(double value, double h)
{
    double r = value / h;
    if (!isfinite(r) || r > (double)CTRL_MAX_STEPS + 0.5) return -1;
    int64_t N = (int64_t)llround(r);
    double ref = fabs(value) > h ? fabs(value) : h;
    if (N < 1 || fabs((double)N * h - value) > 1e-9 * ref) return -1;
    return N;
}

static int check_steps(double value, double h, const char *name, int64_t *out, char *msg,
                       size_t msg_size)
{
    if (!isfinite(value) || !(value > 0))
        FAIL(CTRL_ERR_VALUE, "%s = %s must be a finite number > 0", name, NUM(value));
    if (value / h > (double)CTRL_MAX_STEPS + 0.5)
        FAIL(CTRL_ERR_DIMENSION, "%s = %s is %.6g steps of h = %s; at most %lld are "
             "supported", name, NUM(value), value / h, NUM(h), (long long)CTRL_MAX_STEPS);
    *out = steps_of(value, h);
    if (*out < 0)
        FAIL(CTRL_ERR_VALUE, "%s = %s is not a multiple of the step h = %s", name, NUM(value),
             NUM(h));
    return CTRL_OK;
}

/* NULL pointer and non-finite entries of an array of p blocks of r x c, named name[i,r,c]. */
static int check_array(const double *a, int blocks, int rows, int cols, const char *name,
                       char *msg, size_t msg_size)
{
    if (a == NULL) FAIL(CTRL_ERR_VALUE, "%s: missing (NULL pointer)", name);
    for (int b = 0; b < blocks; ++b)
        for (int r = 0; r < rows; ++r)
            for (int col = 0; col < cols; ++col) {
                double v = a[((size_t)b * rows + r) * cols + col];
                if (isfinite(v)) continue;
                if (blocks > 1 || strcmp(name, "A") == 0 || strcmp(name, "B") == 0
                    || strcmp(name, "K") == 0)
                    FAIL(CTRL_ERR_VALUE, "%s[%d,%d,%d] = %g must be a finite number", name,
                         b + 1, r + 1, col + 1, v);
                FAIL(CTRL_ERR_VALUE, "%s[%d,%d] = %g must be a finite number", name, r + 1,
                     col + 1, v);
            }
    return CTRL_OK;
}

static uint64_t fnv(uint64_t h, const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    for (size_t i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

static uint64_t digest(const ctrl_params *par, const Config *cfg)
{
    int n = cfg->n, m = cfg->m, p = cfg->p;
    int32_t ints[] = {cfg->kind, n, m, p, cfg->use_dwell, cfg->e, cfg->history, cfg->mode};
    int64_t longs[] = {cfg->N, cfg->n_d, cfg->shift, cfg->n_signal, cfg->direct_max,
                       cfg->sum_form, cfg->conv_B[0], cfg->conv_B[1]};
    uint64_t h = fnv(1469598103934665603ull, "swdelay-ctrl/1", 13);
    h = fnv(h, ints, sizeof ints);
    h = fnv(h, longs, sizeof longs);
    h = fnv(h, &cfg->h, sizeof cfg->h);
    h = fnv(h, par->A, sizeof(double) * (size_t)(p * n * n));
    h = fnv(h, par->B, sizeof(double) * (size_t)(p * n * m));
    if (cfg->kind == CTRL_U1) {
        h = fnv(h, par->A_bar, sizeof(double) * (size_t)(n * n));
        h = fnv(h, par->B_bar, sizeof(double) * (size_t)(n * m));
        h = fnv(h, par->K_bar, sizeof(double) * (size_t)(m * n));
    } else {
        h = fnv(h, par->K, sizeof(double) * (size_t)(p * m * n));
    }
    if (cfg->kind == CTRL_EXACT) {
        h = fnv(h, par->signal_instants, sizeof(double) * (size_t)cfg->n_signal);
        h = fnv(h, par->signal_modes, sizeof(int32_t) * (size_t)cfg->n_signal);
    }
    return h;
}

static double powers_bytes(int n, double qmax)
{
    double table = 8.0 * (qmax + 1) * n * n;
    return table <= CTRL_POWER_TABLE_BYTES ? table : 8.0 * n * n * (log2(qmax + 1) + 1);
}

int64_t ctrl_history_length(const Config *cfg)
{
    return cfg->N + (cfg->shift > 0 ? cfg->shift : 0) + 2
           + (cfg->sum_form == CTRL_SUM_CONV ? 2 * (cfg->conv_B[1] > 0 ? cfg->conv_B[1]
                                                                        : cfg->conv_B[0])
                                              : 0);
}

/* U1's and U2's input sum in u (core.h's CTRL_SUM_*): the folded c(l) costs (N + 1) m^2
 * terms per step, independent of p; q running tails about q (CTRL_RUNNING_TERMS
 * + 4 (n^2 + n m)) plus their refresh, (N + 1) n m every CTRL_REFRESH steps; the FFT
 * convolution of c(l) conv_plan's cost, independent of p too.  The cheapest is taken, so
 * that U2's step never costs more than a p-independent form.  A problem small enough to be
 * summed directly (at most direct_max terms) stays folded. */
static int choose_sum_form(Config *cfg, int64_t conv_block, char *msg, size_t msg_size)
{
    double n = cfg->n, m = cfg->m, N1 = (double)cfg->N + 1;
    double q = cfg->kind == CTRL_U2 ? cfg->p : 1;
    double folded = N1 * m * m, conv = -1.0;
    double not_final = cfg->shift < 0 ? (double)-cfg->shift : 0.0;
    /* each tail adds its not_final newest inputs afresh at every step (sums.c::from_final) */
    double running = q * (CTRL_RUNNING_TERMS + 4.0 * (n * n + n * m) + N1 * n * m / CTRL_REFRESH
                          + not_final * n * m);
    int small = N1 * n * m <= (double)cfg->direct_max;
    ConvPlan plan;
    cfg->sum_form = CTRL_SUM_FOLDED;
    cfg->conv_B[0] = cfg->conv_B[1] = 0;
    if (conv_block != -1)
        conv = conv_plan(cfg->N, cfg->m, (int64_t)not_final, cfg->use_dwell ? (cfg->n_d > 1 ? cfg->n_d : 1) : 0, conv_block, &plan);
    if (conv_block > 0 && conv < 0)
        FAIL(CTRL_ERR_VALUE, "conv_block = %lld leaves no ages for the FFT's blocks (delay / h "
             "= %lld%s); it needs a power of 2 well below the delay", (long long)conv_block,
             (long long)cfg->N,
             cfg->shift < 0 ? ", history \"published\" with the true delay shorter" : "");
    if (conv_block > 0 || (!small && conv >= 0 && conv < folded && conv < running)) {
        cfg->sum_form = CTRL_SUM_CONV;
        cfg->conv_B[0] = plan.B[0];
        cfg->conv_B[1] = plan.B[1];
    } else if (!small && running < folded) {
        cfg->sum_form = CTRL_SUM_RUNNING;
    }
    return CTRL_OK;
}

/* Bytes the tables of this configuration will take (checked against the cap first). */
static double table_bytes(const Config *cfg)
{
    double n = cfg->n, m = cfg->m, p = cfg->p, N = (double)cfg->N;
    double L = (double)ctrl_history_length(cfg);
    double total = 16.0 * L * m;
    if (cfg->sum_form == CTRL_SUM_CONV) {   /* the spectra of c(l) and of the input blocks */
        ConvPlan plan;
        conv_levels(cfg, &plan);
        total += conv_bytes(&plan, cfg->m);
    }
    if (cfg->kind == CTRL_EXACT)
        return total + p * (8.0 * (N + 1) * n * m + powers_bytes(cfg->n, N));
    if (cfg->kind == CTRL_STATE_FEEDBACK) return 8.0 * p * m * n;
    double top = cfg->use_dwell ? (cfg->n_d < cfg->N ? (double)cfg->n_d : N) : 0;
    double q = cfg->kind == CTRL_U2 ? p : 1;
    total += 8.0 * ((top + 1) * m * n + (N + 1) * (m * m + n * m)) + q * powers_bytes(cfg->n, N);
    total += p * (8.0 * (top + 1) * n * m + powers_bytes(cfg->n, top));
    if (top == N) total += p * 8.0 * ((N + 1) * m * m + m * n);
    return total;
}

int ctrl_check_params(const ctrl_params *par, Config *cfg, char *msg, size_t msg_size)
{
    int st;
    memset(cfg, 0, sizeof *cfg);
    if (par == NULL) FAIL(CTRL_ERR_VALUE, "params: missing (NULL pointer)");
    if (par->kind < CTRL_STATE_FEEDBACK || par->kind > CTRL_SINGLE_MODE)
        FAIL(CTRL_ERR_VALUE, "kind = %d is not one of 0 (state-feedback), 1 (U1), 2 (U2), "
             "3 (exact), 4 (single-mode)", par->kind);
    cfg->kind = par->kind;
    if (par->n < 1 || par->n > CTRL_MAX_N)
        FAIL(CTRL_ERR_DIMENSION, "n = %d states is outside 1..%d", par->n, CTRL_MAX_N);
    if (par->m < 1 || par->m > CTRL_MAX_M)
        FAIL(CTRL_ERR_DIMENSION, "m = %d inputs is outside 1..%d", par->m, CTRL_MAX_M);
    if (par->p < 1 || par->p > CTRL_MAX_P)
        FAIL(CTRL_ERR_DIMENSION, "p = %d modes is outside 1..%d", par->p, CTRL_MAX_P);
    int n = par->n, m = par->m, p = par->p, kind = par->kind;
    cfg->n = n;
    cfg->m = m;
    cfg->p = p;
    if (kind == CTRL_EXACT) {
        if (par->signal_length < 1 || par->signal_length > CTRL_MAX_SIGNAL)
            FAIL(CTRL_ERR_DIMENSION, "signal: %lld entries; expected 1..%lld",
                 (long long)par->signal_length, (long long)CTRL_MAX_SIGNAL);
        if (par->signal_instants == NULL || par->signal_modes == NULL)
            FAIL(CTRL_ERR_VALUE, "signal: missing instants or modes (NULL pointer)");
        cfg->n_signal = par->signal_length;
    }
    if ((st = check_array(par->A, p, n, n, "A", msg, msg_size)) != CTRL_OK) return st;
    if ((st = check_array(par->B, p, n, m, "B", msg, msg_size)) != CTRL_OK) return st;
    if (kind == CTRL_U1) {
        if ((st = check_array(par->A_bar, 1, n, n, "A_bar", msg, msg_size)) != CTRL_OK) return st;
        if ((st = check_array(par->B_bar, 1, n, m, "B_bar", msg, msg_size)) != CTRL_OK) return st;
        if ((st = check_array(par->K_bar, 1, m, n, "K_bar", msg, msg_size)) != CTRL_OK) return st;
    } else if ((st = check_array(par->K, p, m, n, "K", msg, msg_size)) != CTRL_OK) {
        return st;
    }
    if (!isfinite(par->h) || !(par->h > 0))
        FAIL(CTRL_ERR_VALUE, "h = %s must be a finite number > 0", NUM(par->h));
    cfg->h = par->h;
    if (par->direct_max < -1)
        FAIL(CTRL_ERR_VALUE, "direct_max = %lld must be -1 (running sums), 0 (default) or > 0",
             (long long)par->direct_max);
    cfg->direct_max = par->direct_max == 0 ? CTRL_DIRECT_SIZE
                      : (par->direct_max < 0 ? 0 : par->direct_max);
    if (par->conv_block < -1
        || (par->conv_block > 0 && (par->conv_block & (par->conv_block - 1)) != 0)
        || par->conv_block == 1)
        FAIL(CTRL_ERR_VALUE, "conv_block = %lld must be -1 (never), 0 (the cost model) or a "
             "power of 2 >= 2", (long long)par->conv_block);
    cfg->n_d = -1;
    cfg->mode = 0;
    if (kind == CTRL_STATE_FEEDBACK) {
        cfg->digest = digest(par, cfg);
        return CTRL_OK;
    }
    if ((st = check_steps(par->delay, par->h, "delay", &cfg->N, msg, msg_size)) != CTRL_OK)
        return st;
    if (par->discretization != CTRL_DISC_EXACT && par->discretization != CTRL_DISC_COMPAT)
        FAIL(CTRL_ERR_VALUE, "discretization = %d is not 0 (exact) or 1 (compat)",
             par->discretization);
    cfg->e = par->discretization == CTRL_DISC_EXACT;
    if (kind == CTRL_U1 || kind == CTRL_U2) {
        if (par->use_dwell_time && !par->has_tau_d)
            FAIL(CTRL_ERR_VALUE, "tau_d: required by %s with use_dwell_time", kind_names[kind]);
        if (par->has_tau_d
            && (st = check_steps(par->tau_d, par->h, "tau_d", &cfg->n_d, msg, msg_size))
                   != CTRL_OK)
            return st;
        cfg->use_dwell = par->use_dwell_time != 0 && cfg->n_d >= 0;
    }
    if (kind == CTRL_SINGLE_MODE) {
        if (par->mode < 1 || par->mode > p)
            FAIL(CTRL_ERR_VALUE, "mode = %d is not a mode number in 1..%d", par->mode, p);
        cfg->mode = par->mode - 1;
    } else {
        if (par->history != CTRL_HISTORY_OWN && par->history != CTRL_HISTORY_PUBLISHED)
            FAIL(CTRL_ERR_VALUE, "history = %d is not 0 (own) or 1 (published)", par->history);
        cfg->history = par->history;
        if (par->history == CTRL_HISTORY_PUBLISHED) {
            int64_t N_true = 0;
            if (!par->has_true_delay)
                FAIL(CTRL_ERR_VALUE, "true_delay: required by history = published (the "
                     "plant's delay D)");
            if ((st = check_steps(par->true_delay, par->h, "true_delay", &N_true, msg,
                                  msg_size)) != CTRL_OK)
                return st;
            cfg->shift = N_true - cfg->N;
        }
    }
    if (kind == CTRL_EXACT) {
        for (int64_t i = 0; i < par->signal_length; ++i) {
            double t = par->signal_instants[i];
            int32_t md = par->signal_modes[i];
            if (!isfinite(t))
                FAIL(CTRL_ERR_VALUE, "signal.instants[%lld] = %g must be finite",
                     (long long)i + 1, t);
            if (i > 0 && !(t > par->signal_instants[i - 1]))
                FAIL(CTRL_ERR_VALUE, "signal.instants[%lld] = %s is not after the previous "
                     "instant %s", (long long)i + 1, NUM(t), NUM(par->signal_instants[i - 1]));
            if (md < 1 || md > p)
                FAIL(CTRL_ERR_VALUE, "signal.modes[%lld] = %d is outside 1..%d",
                     (long long)i + 1, (int)md, p);
        }
    }
    if (kind != CTRL_EXACT
        && (st = choose_sum_form(cfg, par->conv_block, msg, msg_size)) != CTRL_OK)
        return st;
    double bytes = table_bytes(cfg);
    if (bytes > (double)CTRL_MAX_TABLE_BYTES)
        FAIL(CTRL_ERR_DIMENSION, "delay = %s (N = %lld steps) needs %.3g bytes of tables; "
             "the limit is %.3g", NUM(par->delay), (long long)cfg->N, bytes,
             (double)CTRL_MAX_TABLE_BYTES);
    cfg->digest = digest(par, cfg);
    return CTRL_OK;
}
