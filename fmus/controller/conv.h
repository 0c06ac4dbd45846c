/* The far part of U1's and U2's input sum as a blocked FFT convolution (conv.c). */
#ifndef SWDELAY_CTRL_CONV_H
#define SWDELAY_CTRL_CONV_H

#include "core.h"

typedef struct Conv Conv;

/* The cost model of conv_plan, in core.h's unit (one directly summed coefficient of the
 * folded sum, 2.2 instructions), fitted to callgrind's instructions per step of U2 at
 * n = 2, m = 1, D/h = 1000 and 10000, one level of B = 64..512 and two of (64, 1024), a
 * step's common part (about 680 instructions) aside: the near part's first B m^2 terms,
 * CONV_NEAR_TERMS each; per level, each kernel segment CONV_SPECTRAL_TERMS m^2 (B + 1
 * complex products per block of B steps, about 18 instructions per segment and step
 * including the recomputations at a switch), its 2 m FFTs of 2B per block
 * CONV_FFT_TERMS m log2(2B) (pocketfft's real FFT: about 7 instructions per point and
 * radix-2 stage) and CONV_LEVEL_TERMS of bookkeeping. */
#define CONV_MIN_BLOCK 16
#define CONV_NEAR_TERMS 1.5
#define CONV_SPECTRAL_TERMS 8.0
#define CONV_FFT_TERMS 13.0
#define CONV_LEVEL_TERMS 75.0

/* One or two levels of blocks: level l has blocks of B[l] steps and covers the ages
 * first[l] B[l] .. end[l] B[l] - 1 (the last level up to N), the nearer level first. */
typedef struct {
    int levels;
    int64_t B[2], first[2], end[2];
} ConvPlan;

/* The levels of blocks B1 (and B2 > B1 when B2 > 0; powers of 2 up to N) for a kernel of
 * ages 0..N with the `not_final` most recent inputs not final (history "published" with
 * the true delay shorter: -shift): each level's first age is above them.  1 when every
 * level has ages to cover, else 0. */
int conv_geometry(int64_t N, int64_t not_final, int64_t B1, int64_t B2, ConvPlan *plan);
/* The cheapest plan by the cost model above, one level of CONV_MIN_BLOCK..N or two; with
 * `forced` > 0 the one level of that block.  `switch_steps` > 0: the mask may rise (a
 * switch in the dwell logic) every that many steps, each rise redoing two block products
 * per level.  Its cost, or -1 when no plan fits. */
double conv_plan(int64_t N, int m, int64_t not_final, int64_t switch_steps, int64_t forced,
                 ConvPlan *plan);
/* The levels of a configuration whose input sum is CTRL_SUM_CONV (its conv_B). */
int conv_levels(const Config *cfg, ConvPlan *plan);
/* The bytes conv_new takes for the levels of a plan. */
double conv_bytes(const ConvPlan *plan, int m);
/* One level, blocks of B, kernel segments first .. end - 1 of `flat` (core.h's c:
 * m x (N + 1) m); NULL when out of memory. */
Conv *conv_new(const Mem *mem, const double *flat, int64_t N, int m, int64_t B,
               int64_t first, int64_t end);
void conv_free(Conv *cv);
/* Forget every spectrum (after a reset or a restored state). */
void conv_invalidate(Conv *cv);
/* The level's first age, first B. */
int64_t conv_first_age(const Conv *cv);
size_t conv_nbytes(const Conv *cv);
/* out (m) += sum over inputs j >= J of c(k - j) u_j for the level's ages k - j;
 * J must not decrease between calls (it may between a conv_invalidate and the next call). */
void conv_add(Conv *cv, const ctrl_controller *c, int64_t k, int64_t J, double *out);

#endif
