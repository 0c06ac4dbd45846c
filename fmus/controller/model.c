/* The controller FMU: fmus/common/model.h on top of the controller core (predictor.h).
 *
 * Every variable (inputs, outputs, parameters) lives in one Float64 or one Int32 store at
 * the offset config.h gives it; which parameters exist depends on the law (config.h is
 * generated from fmus/controller/fmu_variables.py).  At ExitInitializationMode the core is
 * created from the parameters (its tables built with the plant's expm) and reset to the
 * start time with u_history.
 *
 * Timing (see readme.md, "Sampling and communication timing"): the controller is sampled
 * at every communication point t_k = t0 + k h and must be stepped with h.  u_k is
 * computed once per point, from the inputs set at that point:
 *   - a get of an output after an input was set at t_k computes u_k tentatively (the
 *     core's state before the sample is kept, so that a later set of an input at the same
 *     point undoes the sample and the next get computes it again with the new value);
 *   - fmi2DoStep commits the sample (computing it first from the held inputs if no output
 *     was read), and moves to t_{k+1};
 *   - before an input is set at t_{k+1}, the outputs show u_k, the control held on the
 *     step just completed (what a Jacobi master transfers: one step of latency); at t0,
 *     before an input is set after initialization, they show u_history (the input
 *     before t0), and a step from t0 samples the inputs set during initialization.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ctrl_fmu.h"

const VariableInfo model_variables[MODEL_N_VARIABLES] = MODEL_VARIABLE_TABLE;
const unsigned ctrl_fmu_offsets[MODEL_N_VARIABLES] = CTRL_FMU_OFFSETS;
static const double start_f[CTRL_FMU_N_FLOAT] = CTRL_FMU_START_FLOAT;
static const int32_t start_i[CTRL_FMU_N_INT] = CTRL_FMU_START_INT;

/* The index of the variable called name, or -1 if this law has none. */
int ctrl_fmu_find(const char *name)
{
    for (int v = 0; v < MODEL_N_VARIABLES; ++v)
        if (strcmp(model_variables[v].name, name) == 0) return v;
    return -1;
}

/* The parameter called name in the Float64 store f, or NULL if this law has none. */
static const double *fparam(const double *f, const char *name)
{
    int v = ctrl_fmu_find(name);
    return v < 0 ? NULL : f + ctrl_fmu_offsets[v];
}

static int32_t iparam(const int32_t *i, const char *name, int32_t fallback)
{
    int v = ctrl_fmu_find(name);
    return v < 0 ? fallback : i[ctrl_fmu_offsets[v]];
}

static double fscalar(const double *f, const char *name)
{
    const double *p = fparam(f, name);
    return p == NULL ? 0.0 : *p;
}

/* Create a core from the parameters in the stores f, i; logs every problem. */
ctrl_controller *ctrl_fmu_create(const Runtime *rt, const double *f, const int32_t *i)
{
    ctrl_params par;
    ctrl_controller *c = NULL;
    char msg[512];
    int32_t disc = iparam(i, "discretization", 1), hist = iparam(i, "history", 1);
    int32_t dwell = iparam(i, "use_dwell_time", 0);
    int ok = 1;

    memset(&par, 0, sizeof par);
    par.kind = CTRL_FMU_KIND;
    par.n = CTRL_FMU_N;
    par.m = CTRL_FMU_M;
    par.p = CTRL_FMU_P;
    par.A = fparam(f, "A");
    par.B = fparam(f, "B");
    par.K = fparam(f, "K");
    par.A_bar = fparam(f, "A_bar");
    par.B_bar = fparam(f, "B_bar");
    par.K_bar = fparam(f, "K_bar");
    par.h = fscalar(f, "h");
    par.delay = fscalar(f, "delay");
    par.tau_d = fscalar(f, "tau_d");
    par.has_tau_d = par.tau_d != 0.0;
    par.true_delay = fscalar(f, "true_delay");
    par.has_true_delay = par.true_delay != 0.0;
    par.mode = iparam(i, "mode", 0);
    par.signal_instants = fparam(f, "signal_instants");
    {
        int v = ctrl_fmu_find("signal_modes");
        par.signal_modes = v < 0 ? NULL : i + ctrl_fmu_offsets[v];
    }
    par.signal_length = CTRL_FMU_L;
    par.allocate = rt->allocate;
    par.release = rt->release;
    if (disc < 1 || disc > 2) {
        rt_error(rt, "discretization = %d must be 1 (exact) or 2 (compat)", (int)disc);
        ok = 0;
    }
    if (hist < 1 || hist > 2) {
        rt_error(rt, "history = %d must be 1 (own) or 2 (published)", (int)hist);
        ok = 0;
    }
    if (dwell != 0 && dwell != 1) {
        rt_error(rt, "use_dwell_time = %d must be 0 or 1", (int)dwell);
        ok = 0;
    }
    if (!ok) return NULL;
    par.discretization = disc == 1 ? CTRL_DISC_EXACT : CTRL_DISC_COMPAT;
    par.history = hist == 1 ? CTRL_HISTORY_OWN : CTRL_HISTORY_PUBLISHED;
    par.use_dwell_time = dwell;
    if (ctrl_create(&par, &c, msg, sizeof msg) != CTRL_OK) {
        rt_error(rt, "invalid parameters: %s", msg);
        return NULL;
    }
    return c;
}

void ctrl_fmu_free_core(Model *m)
{
    ctrl_free(m->ctrl);
    m->ctrl = NULL;
    rt_free(m->rt, m->undo);
    m->undo = NULL;
    m->undo_size = 0;
}

void model_reset(Model *m)
{
    ctrl_fmu_free_core(m);
    memcpy(m->f, start_f, sizeof m->f);
    memcpy(m->i, start_i, sizeof m->i);
    m->fresh = m->computed = 0;
    m->broken = 0;
    ctrl_fmu_show_history(m);
}

/* Before the first sample the outputs show u_history, tau = 0 and P = 0. */
void ctrl_fmu_show_history(Model *m)
{
    const double *uh = fparam(m->f, "u_history");
    for (int j = 0; j < CTRL_FMU_M; ++j) m->f[ctrl_fmu_offsets[VAR_U] + j] = uh ? uh[j] : 0.0;
    m->f[ctrl_fmu_offsets[VAR_TAU]] = 0.0;
    for (int r = 0; r < CTRL_FMU_N; ++r) m->f[ctrl_fmu_offsets[VAR_P] + r] = 0.0;
}

Model *model_new(Runtime *rt)
{
    Model *m = (Model *)rt_alloc(rt, 1, sizeof *m);
    if (m == NULL) return NULL;
    memset(m, 0, sizeof *m);
    m->rt = rt;
    model_reset(m);
    rt_log(rt, STATUS_OK, LOG_EVENTS, "instantiated (law %d, n = %d, m = %d, p = %d)",
           CTRL_FMU_KIND, CTRL_FMU_N, CTRL_FMU_M, CTRL_FMU_P);
    return m;
}

void model_free(Model *m)
{
    if (m == NULL) return;
    ctrl_fmu_free_core(m);
    rt_free(m->rt, m);
}

/* A buffer of at least size bytes for the undo state; -1 when out of memory. */
int ctrl_fmu_reserve_undo(Model *m, size_t size)
{
    if (size <= m->undo_cap && m->undo != NULL) return 0;
    rt_free(m->rt, m->undo);
    m->undo = (unsigned char *)rt_alloc(m->rt, size, 1);
    m->undo_cap = m->undo == NULL ? 0 : size;
    return m->undo == NULL ? -1 : 0;
}

Status model_initialize(Model *m, double start_time)
{
    char msg[512];
    ctrl_controller *c = ctrl_fmu_create(m->rt, m->f, m->i);
    if (c == NULL) return STATUS_ERROR;
    ctrl_fmu_free_core(m);
    m->ctrl = c;
    if (ctrl_reset(c, start_time, NULL, fparam(m->f, "u_history"), msg, sizeof msg)
        != CTRL_OK) {
        ctrl_fmu_free_core(m);
        return rt_error(m->rt, "invalid parameters: %s", msg);
    }
    if (ctrl_fmu_reserve_undo(m, ctrl_state_size(c)) != 0) {
        ctrl_fmu_free_core(m);
        return rt_error(m->rt, "out of memory allocating the undo state");
    }
    m->k = 0;
    m->fresh = 0;           /* until an input is set at t0, the outputs show u_history */
    m->computed = 0;
    m->broken = 0;
    ctrl_fmu_show_history(m);
    rt_log(m->rt, STATUS_OK, LOG_EVENTS, "initialized at t = %.17g: h = %.17g, %lu bytes of "
           "tables and history", start_time, fscalar(m->f, "h"),
           (unsigned long)ctrl_nbytes(c));
    return STATUS_OK;
}

/* Sample t_k with the current inputs; with tentative != 0 the state before it is kept. */
static Status sample(Model *m, int tentative, char *msg, size_t msg_size)
{
    double *u = m->f + ctrl_fmu_offsets[VAR_U];
    const double *x = m->f + ctrl_fmu_offsets[VAR_X];
    int32_t sigma = m->i[ctrl_fmu_offsets[VAR_SIGMA]];

    if (tentative) {
        size_t size = ctrl_state_size(m->ctrl);
        if (ctrl_fmu_reserve_undo(m, size) != 0) {
            snprintf(msg, msg_size, "out of memory saving the state before sample %lld",
                     (long long)m->k);
            return STATUS_ERROR;
        }
        if (ctrl_serialize(m->ctrl, m->undo, size, msg, msg_size) != CTRL_OK) return STATUS_ERROR;
        m->undo_size = size;
    }
    if (ctrl_step(m->ctrl, m->k, x, sigma, u, msg, msg_size) != CTRL_OK) return STATUS_ERROR;
    m->f[ctrl_fmu_offsets[VAR_TAU]] = ctrl_tau(m->ctrl);
    ctrl_prediction(m->ctrl, m->f + ctrl_fmu_offsets[VAR_P]);
    m->computed = tentative;
    return STATUS_OK;
}

/* An input changed after u_k was computed: back to the state before the sample. */
static void undo_sample(Model *m)
{
    char msg[256];
    if (!m->computed) return;
    if (ctrl_deserialize(m->ctrl, m->undo, m->undo_size, msg, sizeof msg) != CTRL_OK)
        m->broken = 1;      /* cannot happen for our own blob; reported by the next call */
    m->computed = 0;
}

Status model_do_step(Model *m, double t, double h)
{
    char msg[512];
    const double hc = fscalar(m->f, "h");
    if (m->broken) return rt_error(m->rt, "the controller's state could not be restored");
    if (fabs(h - hc) > 1e-9 * hc) {
        double q = h / hc;
        if (fabs(q - floor(q + 0.5)) <= 1e-9 * q)
            return rt_error(m->rt, "communicationStepSize = %.17g is %.0f samples of h = %.17g;"
                            " the controller is sampled at every communication point: step it"
                            " with h, or set h to the master's step", h, q, hc);
        return rt_error(m->rt, "communicationStepSize = %.17g is not the controller's sample "
                        "time h = %.17g (nor a multiple of it)", h, hc);
    }
    if (!m->computed && sample(m, 0, msg, sizeof msg) != STATUS_OK)
        return rt_error(m->rt, "at t = %.17g: %s", t, msg);
    m->computed = 0;
    m->fresh = 0;
    m->k++;
    return STATUS_OK;
}

/* ---------------------------------------------------------------- variables */

Status model_get_float64(const Model *cm, int var, unsigned e, int initialized, double *value,
                         Message *msg)
{
    Model *m = (Model *)cm;       /* a get may compute the pending sample (see the top) */
    if (model_variables[var].type != TYPE_FLOAT64) {
        model_say(msg, "%s is not a Float64 variable", model_variables[var].name);
        return STATUS_ERROR;
    }
    if (initialized && model_variables[var].causality == CAUSALITY_OUTPUT && m->ctrl != NULL
        && m->fresh && !m->computed) {
        char text[sizeof msg->text - 32];
        if (m->broken) {
            model_say(msg, "the controller's state could not be restored");
            return STATUS_ERROR;
        }
        if (sample(m, 1, text, sizeof text) != STATUS_OK) {
            model_say(msg, "sample %lld: %s", (long long)m->k, text);
            return STATUS_ERROR;
        }
    }
    *value = m->f[ctrl_fmu_offsets[var] + e];
    return STATUS_OK;
}

Status model_check_float64(const Model *m, int var, unsigned e, double value, Message *msg)
{
    (void)m;
    if (var == VAR_X && !isfinite(value)) {
        model_say(msg, "x[%u] = %g rejected: inputs must be finite", e + 1, value);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

static void input_set(Model *m, int changed)
{
    if (m->ctrl == NULL) return;
    if (changed) undo_sample(m);
    m->fresh = 1;
}

void model_set_float64(Model *m, int var, unsigned e, double value)
{
    double *slot = &m->f[ctrl_fmu_offsets[var] + e];
    int changed = *slot != value;
    *slot = value;
    if (var == VAR_X) input_set(m, changed);
    else if (m->ctrl == NULL && var == ctrl_fmu_find("u_history")) ctrl_fmu_show_history(m);
}

Status model_get_int32(const Model *m, int var, unsigned e, int initialized, int32_t *value,
                       Message *msg)
{
    (void)initialized;
    if (model_variables[var].type != TYPE_INT32) {
        model_say(msg, "%s is not an Int32 variable", model_variables[var].name);
        return STATUS_ERROR;
    }
    *value = m->i[ctrl_fmu_offsets[var] + e];
    return STATUS_OK;
}

Status model_check_int32(const Model *m, int var, unsigned e, int32_t value, Message *msg)
{
    (void)m;
    (void)e;
    if (var == VAR_SIGMA && (value < 1 || value > CTRL_FMU_P)) {
        model_say(msg, "sigma = %d rejected: the mode must be in 1..%d", (int)value, CTRL_FMU_P);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

void model_set_int32(Model *m, int var, unsigned e, int32_t value)
{
    int32_t *slot = &m->i[ctrl_fmu_offsets[var] + e];
    int changed = *slot != value;
    *slot = value;
    if (var == VAR_SIGMA) input_set(m, changed);
}
