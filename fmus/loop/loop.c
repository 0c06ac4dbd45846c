/* The closed loop of swdelay in C: one call steps a plant FMU and a compiled controller
 * for a whole run, following the timing contract of docs/architecture.md exactly.
 *
 * At every grid point t_k = t0 + k h, k = 0 .. n_steps:
 *   (1) read x(t_k) (and u_delayed) with one fmi2GetReal,
 *   (2) set sigma_k (fmi2SetInteger, or fmi2SetReal for a Real mode port) when it changed,
 *   (3) u_k = controller step (ctrl_step of fmus/controller/predictor.h),
 *   (4) set u_k (fmi2SetReal) and
 *   (5) fmi2DoStep(t_k, h)  -- not after the last grid point,
 * which is the order of orchestrator.cosim.CoSimulation._steps, so that both engines feed
 * the same FMU and the same controller core the same values in the same order.
 *
 * swd_loop_advance is the FMI traffic between two controller calls of the Python loop,
 * (4), (5) and the next (1), in one call from Python instead of three.
 *
 * Nothing is linked: the FMU's FMI functions (from the library fmpy loaded) and the
 * controller core's functions are passed as pointers, so the engine drives the very
 * binaries the Python loop drives.  The recording goes straight into the caller's arrays
 * (row-major, one row per grid point); prediction and tau are optional (NULL).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);
typedef int (*set_real_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*set_int_fn)(void *, const unsigned *, size_t, const int *);
typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*ctrl_step_fn)(void *, int64_t, const double *, int, double *, char *, size_t);
typedef double (*ctrl_tau_fn)(const void *);
typedef void (*ctrl_prediction_fn)(void *, double *);

/* Keep in sync with fmus/loop/abi.py (Loop). */
typedef struct {
    void *component;
    get_real_fn get_real;
    set_real_fn set_real;
    set_int_fn set_int;
    do_step_fn do_step;
    const unsigned *out_vr;     /* x then u_delayed */
    int64_t n_x, n_ud;
    const unsigned *u_vr;
    int64_t m;
    unsigned sigma_vr;
    int32_t has_sigma;          /* 0: the FMU has no mode input */
    int32_t sigma_is_real;      /* 1: the mode port is Real */
    void *ctrl;
    ctrl_step_fn ctrl_step;
    ctrl_tau_fn ctrl_tau;
    ctrl_prediction_fn ctrl_prediction;
} swd_loop;

enum {
    SWD_LOOP_OK = 0,
    SWD_LOOP_NONFINITE = 1,     /* x or u not finite at row k */
    SWD_LOOP_FMU = 2,           /* an FMI call returned status > fmi2Warning */
    SWD_LOOP_CONTROLLER = 3,    /* the controller core refused a step */
    SWD_LOOP_TIMEOUT = 4,       /* wall-clock limit reached */
    SWD_LOOP_SIZE = 5           /* more ports than the engine's fixed buffers hold */
};

#define SWD_LOOP_MAX_PORTS 256
#define SWD_LOOP_CLOCK_EVERY 1024

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int all_finite(const double *v, int64_t len)
{
    for (int64_t i = 0; i < len; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Run grid points 0 .. n_steps.  X (rows x n_x), U (rows x m), UD (rows x n_ud) are
 * required, P (rows x n_x) and TAU (rows) optional.  *rows receives the number of grid
 * points recorded (x read), *fail_k the grid index of a failure; a failed FMI call names
 * itself in msg.  limit_s <= 0: no wall-clock limit. */
int swd_loop_run(const swd_loop *L, double t0, double h, int64_t n_steps,
                 const int32_t *sigmas, double *X, double *U, double *UD, double *P,
                 double *TAU, double limit_s, int64_t *rows, int64_t *fail_k, char *msg,
                 size_t msg_size)
{
    double out[SWD_LOOP_MAX_PORTS];
    const int64_t n_out = L->n_x + L->n_ud, m = L->m;
    const double deadline = limit_s > 0 ? now_s() + limit_s : INFINITY;
    int32_t mode_set = 0;
    int have_mode = 0, st;

    *rows = 0;
    *fail_k = 0;
    if (n_out > SWD_LOOP_MAX_PORTS || m > SWD_LOOP_MAX_PORTS) {
        snprintf(msg, msg_size, "the compiled engine handles at most %d ports per group",
                 SWD_LOOP_MAX_PORTS);
        return SWD_LOOP_SIZE;
    }
    for (int64_t k = 0; k <= n_steps; ++k) {
        const double t = t0 + (double)k * h;
        double *x = X + k * L->n_x, *u = U + k * m;
        const int32_t sigma = sigmas[k];

        *fail_k = k;
        st = L->get_real(L->component, L->out_vr, (size_t)n_out, out);
        if (st > 1) {
            snprintf(msg, msg_size, "fmi2GetReal failed with status %d", st);
            return SWD_LOOP_FMU;
        }
        memcpy(x, out, (size_t)L->n_x * sizeof(double));
        if (L->n_ud) memcpy(UD + k * L->n_ud, out + L->n_x, (size_t)L->n_ud * sizeof(double));
        *rows = k + 1;
        if (L->has_sigma && (!have_mode || sigma != mode_set)) {
            if (L->sigma_is_real) {
                double s = (double)sigma;
                st = L->set_real(L->component, &L->sigma_vr, 1, &s);
            } else {
                int s = (int)sigma;
                st = L->set_int(L->component, &L->sigma_vr, 1, &s);
            }
            if (st > 1) {
                snprintf(msg, msg_size, "%s failed with status %d",
                         L->sigma_is_real ? "fmi2SetReal" : "fmi2SetInteger", st);
                return SWD_LOOP_FMU;
            }
            mode_set = sigma;
            have_mode = 1;
        }
        st = L->ctrl_step(L->ctrl, k, x, (int)sigma, u, msg, msg_size);
        if (st != 0) return SWD_LOOP_CONTROLLER;
        if (TAU) TAU[k] = L->ctrl_tau(L->ctrl);
        if (P) L->ctrl_prediction(L->ctrl, P + k * L->n_x);
        if (!all_finite(out, n_out) || !all_finite(u, m)) return SWD_LOOP_NONFINITE;
        if (k == n_steps) break;
        st = L->set_real(L->component, L->u_vr, (size_t)m, u);
        if (st > 1) {
            snprintf(msg, msg_size, "fmi2SetReal failed with status %d", st);
            return SWD_LOOP_FMU;
        }
        st = L->do_step(L->component, t, h, 1);
        if (st > 1) {
            snprintf(msg, msg_size, "fmi2DoStep failed with status %d", st);
            return SWD_LOOP_FMU;
        }
        /* the clock after the first step (a limit already past stops the run there, as
         * the Python loop does) and then every SWD_LOOP_CLOCK_EVERY steps */
        if ((k == 0 || (k + 1) % SWD_LOOP_CLOCK_EVERY == 0) && now_s() > deadline) {
            *fail_k = k + 1;
            return SWD_LOOP_TIMEOUT;
        }
    }
    return SWD_LOOP_OK;
}

/* The Python loop's recording and clock, for swd_loop_advance.  Keep in sync with
 * fmus/loop/abi.py (AdvanceState). */
typedef struct {
    const swd_loop *loop;       /* the FMI fields are read */
    double *block;              /* the recording, one row [x | u_delayed | u] per grid point */
    int64_t width;              /* doubles per row */
    int64_t u_col;              /* column of u_1 in a row */
    double t0, h;
    double deadline;            /* seconds of swd_loop_now(); INFINITY: no limit */
} swd_advance;

/* The Python loop's work between the controller calls at t_k and t_{k+1}, in the order of
 * orchestrator.cosim.CoSimulation._steps: the finiteness check of row k (x, u_delayed and
 * the u_k just recorded), set u_k from the row (fmi2SetReal of the u ports),
 * fmi2DoStep(t_k, h) with t_k = t0 + k h, the wall-clock check, then the read of x(t_{k+1})
 * and u_delayed into row k + 1 (fmi2GetReal), stopping at the first call whose status
 * exceeds fmi2Warning.  Returns 0, (5 << 8) for a non-finite row k (nothing called),
 * (4 << 8) when the deadline has passed (after the step, before the read), or
 * (which << 8) | status of the failing call: which = 1 fmi2SetReal, 2 fmi2DoStep,
 * 3 fmi2GetReal (FMI statuses are 0..5; orchestrator.fmi_glue decodes it). */
int swd_loop_advance(const swd_advance *A, int64_t k)
{
    const swd_loop *L = A->loop;
    double *row = A->block + k * A->width;
    int st;

    if (!all_finite(row, A->width)) return 5 << 8;
    st = L->set_real(L->component, L->u_vr, (size_t)L->m, row + A->u_col);
    if (st > 1) return (1 << 8) | st;
    st = L->do_step(L->component, A->t0 + (double)k * A->h, A->h, 1);
    if (st > 1) return (2 << 8) | st;
    if (A->deadline < INFINITY && now_s() > A->deadline) return 4 << 8;
    st = L->get_real(L->component, L->out_vr, (size_t)(L->n_x + L->n_ud), row + A->width);
    if (st > 1) return (3 << 8) | st;
    return 0;
}

/* The clock of swd_advance.deadline, in seconds (CLOCK_MONOTONIC). */
double swd_loop_now(void)
{
    return now_s();
}
