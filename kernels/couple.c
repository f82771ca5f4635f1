/* Coupling kernels: piezo eigenstrain of the cut cells and the re-solve trigger. Serial in
 * patch order: a cell may be cut by two fibres, so accumulation order must be fixed, and the
 * cost (one pass over the patches) is small next to a mechanics solve. */
#include "nervesim/kernels/couple.h"

#include <math.h>

double couple_piezo_eigenstrain(ptrdiff_t np, const int32_t *restrict cell,
                                const double *restrict nx, const double *restrict ny,
                                const double *restrict area_m2, const double *restrict weight,
                                const double *restrict V_mV, const double *restrict Vrest_mV,
                                double kappa_nm_per_mV, const double *restrict cell_volume_m3,
                                ptrdiff_t cs, double *restrict eig) {
  for (ptrdiff_t p = 0; p < np; p++)
    for (int q = 0; q < 6; q++) eig[q * cs + cell[p]] = 0.0;
  double dmax = 0.0;
  for (ptrdiff_t p = 0; p < np; p++) {
    double dt_nm = -kappa_nm_per_mV * (V_mV[p] - Vrest_mV[p]) * weight[p];
    double s = dt_nm * 1e-9 * area_m2[p] / cell_volume_m3[cell[p]];
    ptrdiff_t c = cell[p];
    eig[0 * cs + c] += s * nx[p] * nx[p];
    eig[1 * cs + c] += s * ny[p] * ny[p];
    eig[5 * cs + c] += s * nx[p] * ny[p];
    if (fabs(dt_nm) > dmax) dmax = fabs(dt_nm);
  }
  return dmax;
}

double couple_max_change(ptrdiff_t np, const double *restrict V_mV, const double *restrict Vref_mV) {
  double d = 0.0;
  for (ptrdiff_t p = 0; p < np; p++) {
    double e = fabs(V_mV[p] - Vref_mV[p]);
    if (e > d) d = e;
  }
  return d;
}

void couple_piezo_thinning(ptrdiff_t np, const double *restrict weight,
                           const double *restrict V_mV, const double *restrict Vrest_mV,
                           double kappa_nm_per_mV, double *restrict dt_m) {
  for (ptrdiff_t p = 0; p < np; p++)  /* the same product as couple_piezo_eigenstrain's dt */
    dt_m[p] = -kappa_nm_per_mV * (V_mV[p] - Vrest_mV[p]) * weight[p] * 1e-9;
}
