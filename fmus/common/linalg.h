/* Dense linear algebra shared by the models: the matrix exponential. */
#ifndef SWD_LINALG_H
#define SWD_LINALG_H

#include "runtime.h"

#define PLANT_EXPM_WORK 9             /* k x k scratch matrices used by plant_expm */

#define plant_expm SWD_NAME(plant_expm)

/* E = expm(M) for the k x k row-major matrix M by scaling and squaring (Higham 2005).
 * work: PLANT_EXPM_WORK * k * k doubles, piv: k ints.  Returns 0, or -1 if M is not
 * finite or the Pade denominator is singular. */
int plant_expm(const double *M, int k, double *E, double *work, int *piv);

#endif
