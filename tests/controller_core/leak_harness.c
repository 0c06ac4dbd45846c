/* Leak and memory-error harness for the controller core, linked with its sources.
 *
 * Usage: leak_harness CYCLES
 *
 * Each cycle creates every kind of controller (U1, U2 with and without dwell, exact,
 * state feedback, single mode; both discretisations and histories alternate), steps it
 * past its horizon, reads the prediction, serializes, restores the blob into a second
 * controller, steps both, resets, walks error paths (bad parameters, a bad step, a
 * corrupted blob) and frees everything.  The harness prints "failures N" and exits 1 if
 * any call returned an unexpected status.  Run it under valgrind memcheck or build it
 * with -fsanitize=address,undefined (tests/controller_core/test_leaks.py does both).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../support/leak.h"
#include "predictor.h"

#define N_MODES 3
static long n_failures;
static char msg[512];

#define EXPECT(call, want) do { int s_ = (call); if (s_ != (want)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d (%s)\n", __LINE__, #call, s_, \
            (int)(want), msg); n_failures++; } } while (0)

static const double A[N_MODES][2][2] = {{{1.0, 1.0}, {1.0, 2.0}}, {{0.97, 1.15}, {1.06, 2.09}},
                                        {{1.08, 1.2}, {1.14, 2.13}}};
static const double B[N_MODES][2][1] = {{{0.0}, {1.0}}, {{0.0}, {1.05}}, {{0.0}, {1.1}}};
static const double K[N_MODES][1][2] = {{{-7.0, -8.0}}, {{-6.5, -7.6}}, {{-6.6, -7.3}}};
static const double A_bar[2][2] = {{1.028, 1.1077}, {1.0837, 2.0562}};
static const double B_bar[2][1] = {{0.0}, {1.05}};
static const double K_bar[1][2] = {{-11.7782, -7.7318}};
static const double instants[] = {0.0, 0.03, 0.07, 0.12, 0.2};
static const int32_t modes[] = {1, 3, 2, 3, 1};

static ctrl_params params(int kind, int cycle)
{
    ctrl_params p;
    memset(&p, 0, sizeof p);
    p.kind = kind;
    p.n = 2;
    p.m = 1;
    p.p = N_MODES;
    p.A = &A[0][0][0];
    p.B = &B[0][0][0];
    p.K = &K[0][0][0];
    p.A_bar = &A_bar[0][0];
    p.B_bar = &B_bar[0][0];
    p.K_bar = &K_bar[0][0];
    p.h = 0.001;
    p.delay = 0.05;
    p.tau_d = cycle % 3 == 0 ? 0.06 : 0.02;    /* tau_d > D_c: the projected regime */
    p.has_tau_d = 1;
    p.use_dwell_time = cycle % 2;
    p.discretization = (cycle / 2) % 2;
    p.history = (cycle / 4) % 2;
    p.true_delay = cycle % 8 < 4 ? 0.05 : 0.053;
    p.has_true_delay = 1;
    p.mode = 2;
    p.signal_instants = instants;
    p.signal_modes = modes;
    p.signal_length = 5;
    p.direct_max = cycle % 5 == 0 ? 0 : -1;     /* mostly the running (Horner) sums */
    p.conv_block = cycle % 3 == 1 ? 16 : 0;     /* U1's and U2's input sum by FFT (conv.c) */
    p.allocate = counting_calloc;
    p.release = counting_free;
    return p;
}

static int mode_at(int k)
{
    int s = 1;
    for (int i = 0; i < 5; ++i)
        if (k >= (int)lround(instants[i] / 0.001)) s = modes[i];
    return s;
}

static void run(ctrl_controller *c, int from, int steps)
{
    double x[2], u[1], P[2];
    for (int k = from; k < from + steps; ++k) {
        x[0] = sin(0.01 * k);
        x[1] = cos(0.02 * k);
        EXPECT(ctrl_step(c, k, x, mode_at(k), u, msg, sizeof msg), CTRL_OK);
        ctrl_prediction(c, P);
        (void)ctrl_tau(c);
    }
}

static void cycle_kind(int kind, int cycle)
{
    ctrl_params p = params(kind, cycle);
    ctrl_controller *a = NULL, *b = NULL;
    double x[2] = {1.0, -1.0}, u[1], bad_x[2] = {NAN, 0.0}, uh[1] = {0.3};

    EXPECT(ctrl_create(&p, &a, msg, sizeof msg), CTRL_OK);
    EXPECT(ctrl_create(&p, &b, msg, sizeof msg), CTRL_OK);
    if (a == NULL || b == NULL) {
        ctrl_free(a);
        ctrl_free(b);
        return;
    }
    EXPECT(ctrl_reset(a, 0.0, x, uh, msg, sizeof msg), CTRL_OK);
    run(a, 0, 120);
    EXPECT(ctrl_step(a, 120, bad_x, 1, u, msg, sizeof msg), CTRL_ERR_VALUE);
    EXPECT(ctrl_step(a, 7, x, 1, u, msg, sizeof msg), CTRL_ERR_SEQUENCE);
    size_t size = ctrl_state_size(a);
    unsigned char *blob = malloc(size);
    if (blob != NULL) {
        EXPECT(ctrl_serialize(a, blob, size, msg, sizeof msg), CTRL_OK);
        EXPECT(ctrl_deserialize(b, blob, size, msg, sizeof msg), CTRL_OK);
        blob[size / 2] ^= 1;
        EXPECT(ctrl_deserialize(b, blob, size, msg, sizeof msg), CTRL_ERR_BLOB);
        EXPECT(ctrl_deserialize(b, blob, size - 1, msg, sizeof msg), CTRL_ERR_BLOB);
        free(blob);
    }
    run(a, 120, 60);
    run(b, 120, 60);
    EXPECT(ctrl_reset(b, 0.0, NULL, NULL, msg, sizeof msg), CTRL_OK);
    run(b, 0, 10);
    ctrl_free(a);
    ctrl_free(b);
}

static void bad_params(int cycle)
{
    ctrl_controller *c = NULL;
    ctrl_params p = params(CTRL_U2, cycle);
    p.delay = 0.0505;
    EXPECT(ctrl_create(&p, &c, msg, sizeof msg), CTRL_ERR_VALUE);
    p = params(CTRL_EXACT, cycle);
    p.signal_length = 0;
    EXPECT(ctrl_create(&p, &c, msg, sizeof msg), CTRL_ERR_DIMENSION);
    p = params(CTRL_U1, cycle);
    p.A_bar = NULL;
    EXPECT(ctrl_create(&p, &c, msg, sizeof msg), CTRL_ERR_VALUE);
    if (c != NULL) {
        fprintf(stderr, "a refused ctrl_create returned a controller\n");
        n_failures++;
    }
}

/* Every allocation of ctrl_create fails in turn: CTRL_ERR_MEMORY, no controller, no leak. */
static void failing_allocations(int kind, int cycle)
{
    ctrl_params p = params(kind, cycle);
    for (long i = 0;; ++i) {
        ctrl_controller *c = NULL;
        n_calls = 0;
        fail_at = i;
        int st = ctrl_create(&p, &c, msg, sizeof msg);
        fail_at = -1;
        if (st == CTRL_OK) {
            ctrl_free(c);
            break;
        }
        if (st != CTRL_ERR_MEMORY || c != NULL) {
            fprintf(stderr, "allocation %ld of kind %d: status %d (%s)\n", i, kind, st, msg);
            n_failures++;
            break;
        }
    }
}

int main(int argc, char **argv)
{
    int cycles = argc > 1 ? atoi(argv[1]) : 10;
    for (int cycle = 0; cycle < cycles; ++cycle) {
        for (int kind = CTRL_STATE_FEEDBACK; kind <= CTRL_SINGLE_MODE; ++kind)
            cycle_kind(kind, cycle);
        bad_params(cycle);
    }
    for (int kind = CTRL_STATE_FEEDBACK; kind <= CTRL_SINGLE_MODE; ++kind)
        for (int cycle = 0; cycle < 8; ++cycle) failing_allocations(kind, cycle);
    if (n_alloc != n_free) {
        fprintf(stderr, "%ld blocks allocated, %ld freed\n", n_alloc, n_free);
        n_failures++;
    }
    printf("cycles %d allocs %ld frees %ld failures %ld\n", cycles, n_alloc, n_free,
           n_failures);
    return n_failures == 0 ? 0 : 1;
}
