/* The real FFT of pocketfft.c (vendored from NumPy 1.26.4; BSD 3-clause, LICENSE-pocketfft). */
#ifndef SWDELAY_POCKETFFT_H
#define SWDELAY_POCKETFFT_H

#include <stddef.h>

typedef struct rfft_plan_i *pocketfft_plan;

/* A plan for real transforms of this length; NULL when out of memory.  The plan's few
 * blocks come from malloc (pocketfft's own allocation). */
pocketfft_plan pocketfft_make(size_t length);
void pocketfft_destroy(pocketfft_plan plan);
/* In place, times fct.  Forward: n reals -> FFTPACK's half-complex order
 * r0, r1, i1, r2, i2, ..., r_{n/2} (n even); backward: its inverse, unnormalised (fct = 1 / n
 * normalises).  scratch: n doubles of the caller's, so that a length whose prime factors
 * are at most sqrt(n) (every power of 2) allocates nothing; NULL, or another length: the
 * scratch is allocated per call.  0, or -1 when that allocation failed. */
int pocketfft_forward(pocketfft_plan plan, double c[], double fct, double *scratch);
int pocketfft_backward(pocketfft_plan plan, double c[], double fct, double *scratch);

#endif
