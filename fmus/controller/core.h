/* Internal layout of a controller, shared by the core's C files. */
#ifndef SWDELAY_CTRL_CORE_H
#define SWDELAY_CTRL_CORE_H

#include <stdarg.h>

#include "predictor.h"

/* The allocator: the caller's (FMI allocateMemory / freeMemory) or calloc / free. */
typedef struct {
    void *(*allocate)(size_t nobj, size_t size);
    void (*release)(void *ptr);
} Mem;

void *mem_alloc(const Mem *mem, size_t nobj, size_t size);   /* zeroed, NULL on failure */
void mem_free(const Mem *mem, void *ptr);

/* Largest table of all powers E^0..E^qmax kept (bytes), as controllers._tables.TABLE_BYTES;
 * above it E^q v is applied through the squares E^(2^b). */
#define CTRL_POWER_TABLE_BYTES (4u << 20)

/* E^q for 0 <= q <= qmax: a table of every power, or the squares E^(2^b). */
typedef struct {
    int64_t qmax;
    int n;
    int nsq;
    double *table;    /* (qmax + 1) n n, or NULL */
    double *squares;  /* nsq n n, or NULL */
} Powers;

/* Default of ctrl_params.direct_max: windows of at most this many coefficients (terms n m)
 * are summed directly, longer ones in running (Horner) form.  Python's
 * SlidingSum.direct_size is 16384 because a NumPy call costs a microsecond; in C a direct
 * sum costs about 0.15 ns per coefficient (the vectorised dot of tables.c, -O3) and a
 * running update some 50-100 ns of bookkeeping, so the break-even is at a few hundred
 * coefficients; below it the direct form also keeps the rounding of one dot product
 * (benchmarks/README.md, "The compiled engine"). */
#define CTRL_DIRECT_SIZE 128
/* The cost of one running sum's update in units of directly summed coefficients, besides
 * its 4 (n^2 + n m) products (the update's matrix-vector products cost about twice a
 * directly summed coefficient each: with 2 (n^2 + n m) U2 at n = 50, m = 5, p = 3,
 * D/h = 1000 took the running tails at 15.4 us per step where the folded sum takes
 * 13.0 us): what the choice between U2's folded input sum (O(N m^2), independent of p)
 * and its q running tails weighs.  U2's tails move on in one pass (sums_value_all), about
 * 15 ns per tail at n = 2 against 0.19 ns per directly summed coefficient; at n = 2,
 * m = 1, p = 3 the two forms cost the same near D/h = 500 (0.128 us running against
 * 0.132 us folded at 600, 0.097 against 0.093 at 300, the core alone), where this weight
 * puts the switch.  (Before the one-pass update a tail cost about 40-50 ns at n = 2,
 * refresh included: 1.31 us at p = 30 against 0.184 us at p = 3, D/h = 10000, the core
 * alone; the weight was 256.  Either way the paper's U2 takes the running tails, which
 * keeps its recorded prediction within 9e-13 of the Python loop's direct sums.) */
#define CTRL_RUNNING_TERMS 128
/* U1's and U2's input sum in u, sum_l c(l) u_{k-l}: the folded c(l) summed directly, q
 * running tails (1/q) sum_a K_a tail_a, or the folded c(l) as a blocked FFT convolution
 * (conv.c); params.c::choose_sum_form takes the cheapest. */
enum { CTRL_SUM_FOLDED = 0, CTRL_SUM_RUNNING = 1, CTRL_SUM_CONV = 2 };
/* Full recomputation of a running sum every this many steps (SlidingSum.refresh). */
#define CTRL_REFRESH 512

/* Running value of sum_{j=ja}^{jb} E^{jb-j} G u_j over a window that slides with k, as
 * controllers._tables.SlidingSum: the part over final inputs (index <= jf) in Horner
 * form H, moved on by H <- E H + G u_jf minus the terms leaving. */
typedef struct {
    const double *flat;     /* n x Q m: block b holds E^(Q-1-b) G */
    int64_t Q;
    const Powers *pw;       /* powers of E */
    int valid;
    int64_t k, ja, jf, age;
    double *H;              /* n */
} Sliding;

/* Validated, normalised parameters. */
typedef struct {
    int kind, n, m, p;
    double h;
    int64_t N;        /* D_c / h (0 for state feedback) */
    int64_t n_d;      /* tau_d / h, or -1 when tau_d is not given */
    int use_dwell;    /* dwell logic active: use_dwell_time and tau_d given */
    int e;            /* 1 exact, 0 compat */
    int history;
    int64_t shift;    /* N_true - N for history "published", else 0 */
    int mode;         /* single-mode: 0-based */
    int64_t n_signal;
    int64_t direct_max; /* see CTRL_DIRECT_SIZE */
    int sum_form;     /* U1's and U2's input sum in u: CTRL_SUM_* */
    int64_t conv_B[2]; /* its blocks when CTRL_SUM_CONV, nearer level first (0: none) */
    uint64_t digest;  /* FNV-1a over every parameter, checked by ctrl_deserialize */
} Config;

struct ctrl_controller {
    Config cfg;
    Mem mem;
    /* parameter copies */
    double *K;              /* (p, m, n): exact predictor and state feedback gains */
    double *instants;       /* exact: the signal table */
    int32_t *modes;
    /* linear engine (U1, U2, single mode) */
    int q;                  /* averaged triples: 1 (U1, single mode) or p (U2) */
    int64_t n_top;          /* largest n_tau: min(n_d, N) with dwell logic, else 0 */
    int with_seven;         /* the (7) part X(t + tau) is used */
    int full;               /* n_top == N: at tau = D_c, u = M(N) X(t + D_c) with the (7)
                               part from seven_sums, or projected through M(N) (full_G,
                               full_D) when that window is summed directly */
    double *M;              /* (n_top + 1, m, n): M(nt) = (1/q) sum K_i E_i^(N - nt) */
    /* "flat" tables: (rows, Q m), column block b holds the coefficient of age Q - 1 - b */
    double *c;              /* m x (N + 1) m: c(l) = (1/q) sum K_i F_i(l) */
    int pred_direct;        /* small problem: the prediction is two products on avg_cols */
    double *avg_cols;       /* n x (N + 1) m: (1/q) sum E_i^r G_i, when pred_direct */
    Powers *avg_pw;         /* q entries, qmax N */
    Sliding *tail;          /* q entries over cols[a] (the prediction's input part) */
    double *K_tri;          /* (q, m, n): each triple's gain */
    int u_running;          /* u's input sum as (1/q) sum K_a tail_a instead of c(l) */
    struct Conv *conv[2];   /* u's input sum by FFT (CTRL_SUM_CONV): its levels, or NULL */
    double *tails_v;        /* (q, n): tail values of step tails_k */
    int64_t tails_k;        /* -1: none */
    double **seven_cols;    /* p entries n x seven_Q m: C_s(r) = E_s^r G_s (U2: = cols[s]) */
    int64_t seven_Q;
    int seven_shared;
    Powers *seven_pw;       /* p entries, qmax n_top */
    Sliding *seven_sums;    /* p entries (the tau = D_c prediction) */
    double **full_G;        /* p entries (m, n): M(N) E_s^N */
    double **full_D;        /* p entries m x (N + 1) m: M(N) C_s(r) */
    /* per averaged triple (linear engine, q entries) or per mode (exact, p entries) */
    double **cols;          /* n x (N + 1) m: E_i^r G_i */
    int n_cols;
    /* exact predictor */
    Powers *pw;             /* p entries, qmax N */
    Sliding *first, *last;  /* p entries: first and last segment of the horizon */
    int64_t int_cap, int_count;
    int64_t *int_ab;        /* int_cap (a, b) pairs: interior segment sums over final inputs */
    double *int_v;          /* int_cap n */
    int64_t *new_ab;
    double *new_v;
    int64_t *sw;            /* switching steps relative to t0 (after reset), deduplicated */
    int32_t *sw_modes;
    int64_t n_sw;
    /* input history: formula index j at slot j mod L, written twice (i and i + L) */
    int64_t L;
    double *buf;            /* 2 L m */
    double *pending;        /* m: u_k, committed at the next step */
    int has_pending;
    int64_t pending_k;
    double *u_hist;         /* m */
    /* step state */
    double t0;
    int64_t k;              /* next step index */
    int64_t k0;             /* step of the last switch seen */
    int s0;                 /* mode at the last switch, 1-based; 0 before the first step */
    int sigma_prev;         /* 0 before the first step */
    int64_t n_tau;
    double *S;              /* n: running input part of (7) */
    int S_key_valid;
    int64_t S_key_kn;       /* k + n_tau of the dwell window S belongs to */
    int S_key_s;
    int S_final;
    int64_t S_k;
    int has_last;
    int64_t last_k, last_nt;
    int last_s;             /* 0-based mode of the (7) part */
    int Xt_valid;
    double *Xt;             /* n */
    double *x_last;         /* n */
    double *P;              /* n: the prediction, valid when pred_valid */
    int pred_valid;
    /* scratch */
    double *v1, *v2, *v3;   /* n n each */
    double *w1, *w2;        /* n each, for the running sums */
    double *um;             /* m */
};

/* params.c */
int ctrl_fail(char *msg, size_t msg_size, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* The shortest of %.15g, %.16g, %.17g that reads back as v (Python's repr for most values);
 * buf has 32 bytes.  NUM(v) gives each use its own buffer. */
const char *ctrl_num(char *buf, double v);
#define NUM(v) ctrl_num((char[32]){0}, (v))
int ctrl_check_params(const ctrl_params *par, Config *cfg, char *msg, size_t msg_size);
/* Entries of the input history ring: the window, the steps it runs ahead (history
 * "published"), and the blocks of the FFT convolution's far part. */
int64_t ctrl_history_length(const Config *cfg);

/* sums.c */
void sums_init(Sliding *S, const double *flat, int64_t Q, const Powers *pw, double *H);
void sums_value(ctrl_controller *c, Sliding *S, int64_t k, int64_t ja, int64_t jb, int64_t jf,
                double *out);
void sums_value_all(ctrl_controller *c, Sliding *S, int count, int64_t k, int64_t ja,
                    int64_t jb, int64_t jf, double *out);

/* Allocate count zeroed objects for ptr from the controller c's allocator; true on failure. */
#define NEW(ptr, count) (((ptr) = mem_alloc(&c->mem, (size_t)(count), sizeof *(ptr))) == NULL)

/* j mod L in 0 .. L - 1, also for j < 0 (formula indices before t0). */
static inline int64_t ctrl_imod(int64_t j, int64_t L)
{
    int64_t r = j % L;
    return r < 0 ? r + L : r;
}

/* The input history's entry of formula index j (step.c writes it: slot j mod L). */
static inline const double *ctrl_hist_at(const ctrl_controller *c, int64_t j)
{
    return c->buf + ctrl_imod(j, c->L) * c->cfg.m;
}

/* predictor.c, step.c */
int ctrl_prepare_signal(ctrl_controller *c, double t0, int64_t **sw, int32_t **sw_modes,
                        int64_t *n_sw, char *msg, size_t msg_size);
void ctrl_clear_dynamic(ctrl_controller *c);

#endif
