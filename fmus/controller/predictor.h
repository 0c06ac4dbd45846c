/* The predictor controllers of swdelay in C: U1 (3)-(7), U2 (10)-(12), the exact
 * predictor (18), state feedback and the single-mode predictor.
 *
 * A controller is created from plain parameters (ctrl_params), builds its coefficient
 * tables once with the plant's matrix exponential (plant_expm, fmus/common/linalg.c), and
 * is then stepped once per grid point t_k = t0 + k h:
 *
 *     ctrl_step(c, k, x_k, sigma_k, u_k)      u_k = the control held on [t_k, t_{k+1})
 *     ctrl_tau(c)                             tau(t_k) of (5)-(6), seconds
 *     ctrl_prediction(c, P)                   the prediction of x(t_k + D_c), (n)
 *
 * The numerics are those of controllers/predictors.py and docs/architecture.md, in both
 * discretisations ("exact": e = 1, "compat": e = 0) and both history alignments.  See
 * readme.md in this directory.
 *
 * Every function that can fail returns a ctrl_status and writes a one-line message naming
 * the parameter or argument into the caller's buffer (msg, msg_size; msg may be NULL).
 * A failed call leaves the controller unchanged.  There is no global mutable state.
 */
#ifndef SWDELAY_CTRL_PREDICTOR_H
#define SWDELAY_CTRL_PREDICTOR_H

#include <stddef.h>
#include <stdint.h>

/* Size limits (validated by ctrl_create; the matrix exponential's scratch is sized for
 * CTRL_MAX_N + CTRL_MAX_M). */
#define CTRL_MAX_N 64
#define CTRL_MAX_M 16
#define CTRL_MAX_P 64
#define CTRL_MAX_STEPS 10000000LL        /* D_c / h and tau_d / h */
#define CTRL_MAX_SIGNAL 10000000LL       /* entries of the exact predictor's signal table */
#define CTRL_MAX_TABLE_BYTES (4ULL << 30) /* all coefficient tables together */
#define CTRL_EXPM_K (CTRL_MAX_N + CTRL_MAX_M)
#define CTRL_EXPM_WORK 9

typedef enum {
    CTRL_OK = 0,
    CTRL_ERR_VALUE = 1,      /* a parameter or argument has an invalid value */
    CTRL_ERR_DIMENSION = 2,  /* a size is out of range or inconsistent */
    CTRL_ERR_MEMORY = 3,     /* allocation failed */
    CTRL_ERR_SEQUENCE = 4,   /* call out of order (wrong k, step before reset, ...) */
    CTRL_ERR_BLOB = 5        /* a serialized state is damaged or does not fit */
} ctrl_status;

typedef enum {
    CTRL_STATE_FEEDBACK = 0,
    CTRL_U1 = 1,
    CTRL_U2 = 2,
    CTRL_EXACT = 3,
    CTRL_SINGLE_MODE = 4
} ctrl_kind;

enum { CTRL_DISC_EXACT = 0, CTRL_DISC_COMPAT = 1 };
enum { CTRL_HISTORY_OWN = 0, CTRL_HISTORY_PUBLISHED = 1 };

/* Plain parameters; arrays are row-major and only read during ctrl_create.
 * A (p, n, n) and B (p, n, m) always; K (p, m, n) for every kind but U1; A_bar (n, n),
 * B_bar (n, m), K_bar (m, n) for U1 only.  Unused pointers may be NULL. */
typedef struct {
    int kind;               /* ctrl_kind */
    int n, m, p;
    const double *A, *B, *K;
    const double *A_bar, *B_bar, *K_bar;
    double h;               /* sample time, > 0 */
    double delay;           /* D_c, a positive multiple of h (ignored by state feedback) */
    double tau_d;           /* minimum dwell time, a positive multiple of h (U1, U2) */
    int has_tau_d;          /* 0: tau_d not given (then use_dwell_time must be 0) */
    int use_dwell_time;     /* 0: tau = 0 for ever (the no-dwell designs) */
    int discretization;     /* CTRL_DISC_* */
    int history;            /* CTRL_HISTORY_*; published needs true_delay */
    double true_delay;      /* the plant's D, a positive multiple of h */
    int has_true_delay;
    int mode;               /* single-mode: the fixed mode j, 1-based */
    const double *signal_instants;   /* exact predictor: ascending switching instants */
    const int32_t *signal_modes;     /* and the 1-based mode from each instant on */
    int64_t signal_length;
    void *(*allocate)(size_t nobj, size_t size);  /* zeroed memory (FMI 2 allocateMemory) */
    void (*release)(void *ptr);                   /* and its free; both NULL: calloc/free */
    int64_t direct_max;     /* windows of at most this many coefficients (terms n m) are
                               summed directly, longer ones in running (Horner) form; 0 gives
                               the core's default CTRL_DIRECT_SIZE (128, measured: core.h;
                               Python's SlidingSum uses 16384 because a NumPy call costs a
                               microsecond), -1 forces the running form everywhere */
    /* Optional zero-order holds used instead of the core's own plant_expm, e.g. those of
     * the Python controller being mirrored, so that both step the same coefficients:
     * zoh_E (p, n, n) and zoh_G (p, n, m) of the modes, zoh_E_bar (n, n) and zoh_G_bar
     * (n, m) of U1's averages.  NULL: computed here.  Only read during ctrl_create (and not
     * part of the state blob's parameter digest). */
    const double *zoh_E, *zoh_G, *zoh_E_bar, *zoh_G_bar;
    int64_t conv_block;     /* U1's and U2's input sum as a blocked FFT convolution (conv.c):
                               0 where the core's cost model finds it cheapest, -1 never,
                               a power of 2 >= 2: always, with blocks of that many steps */
} ctrl_params;

typedef struct ctrl_controller ctrl_controller;

/* Create a controller (tables built, then reset to t0 = 0, x0 = 0, u_history = 0). */
int ctrl_create(const ctrl_params *par, ctrl_controller **out, char *msg, size_t msg_size);
void ctrl_free(ctrl_controller *c);

/* Forget every call; the next step must be k = 0 at t0.  x0 (n) is the prediction until
 * the first step (NULL: zeros); u_history (m) the input before t0 (NULL: zeros). */
int ctrl_reset(ctrl_controller *c, double t0, const double *x0, const double *u_history,
               char *msg, size_t msg_size);

/* One grid point: k must be the next index (0 after a reset), x finite, sigma in 1..p. */
int ctrl_step(ctrl_controller *c, int64_t k, const double *x, int sigma, double *u,
              char *msg, size_t msg_size);

/* count consecutive steps k0 .. k0 + count - 1 with the states xs (count x n) and modes
 * sigmas (count): us (count x m) receives u_k, Ps (count x n) and taus (count) the
 * prediction and tau after each step (either may be NULL: not computed).  Stops at the
 * first refused step (its message names k); the steps before it stay done. */
int ctrl_step_many(ctrl_controller *c, int64_t k0, int64_t count, const double *xs,
                   const int32_t *sigmas, double *us, double *Ps, double *taus, char *msg,
                   size_t msg_size);

double ctrl_tau(const ctrl_controller *c);
/* t0 of the last reset (or of the restored state). */
double ctrl_t0(const ctrl_controller *c);
/* The prediction of x(t_k + D_c) of the last step (x0 before the first one). */
void ctrl_prediction(ctrl_controller *c, double *P);

/* ctrl_tau, ctrl_t0 (NaN), ctrl_prediction, ctrl_dims, ctrl_nbytes and ctrl_state_size (0)
 * accept a NULL controller. */
/* Sizes: n, m, p, N = D_c / h, next step index; any pointer may be NULL. */
void ctrl_dims(const ctrl_controller *c, int *n, int *m, int *p, int64_t *N, int64_t *k_next);
/* Bytes held by the tables, the history and the scratch. */
size_t ctrl_nbytes(const ctrl_controller *c);
/* The form of U1's, U2's and the single-mode predictor's input sum in u, chosen at
 * ctrl_create: 0 the folded c(l) summed directly, 1 running tails, 2 the FFT convolution,
 * whose one or two levels have blocks of blocks[0] (and blocks[1]) steps (else 0); -1 for
 * the other kinds.  blocks (2 entries) may be NULL. */
int ctrl_input_sum(const ctrl_controller *c, int64_t *blocks);

/* The whole dynamic state (time, counters, dwell logic, input history, running sums) as a
 * pointer-free, versioned, checksummed blob.  It can be restored into any controller
 * created from the same parameters (checked by a parameter digest). */
size_t ctrl_state_size(const ctrl_controller *c);
int ctrl_serialize(const ctrl_controller *c, unsigned char *out, size_t size, char *msg,
                   size_t msg_size);
int ctrl_deserialize(ctrl_controller *c, const unsigned char *blob, size_t size, char *msg,
                     size_t msg_size);

/* The exact zero-order hold with the plant's expm: E = e^{A h}, G = int_0^h e^{A r} dr B
 * (A n x n, B n x m, row-major; sizes and values checked). */
int ctrl_zoh(const double *A, const double *B, int n, int m, double h, double *E, double *G,
             char *msg, size_t msg_size);

#endif
