/* The real FFT of pocketfft.c (vendored from NumPy 1.26.4; BSD 3-clause, LICENSE-pocketfft). */
#ifndef SWDELAY_POCKETFFT_H
#define SWDELAY_POCKETFFT_H

#include <stddef.h>

typedef struct rfft_plan_i *pocketfft_plan;

/* A plan for real transforms of this length; NULL when out of memory. */
pocketfft_plan pocketfft_make(size_t length);
void pocketfft_destroy(pocketfft_plan plan);
/* In place, times fct.  Forward: n reals -> FFTPACK's half-complex order
 * r0, r1, i1, r2, i2, ..., r_{n/2} (n even); backward: its inverse, unnormalised (fct = 1 / n
 * normalises).  0, or -1 when a scratch allocation failed. */
int pocketfft_forward(pocketfft_plan plan, double c[], double fct);
int pocketfft_backward(pocketfft_plan plan, double c[], double fct);

#endif
