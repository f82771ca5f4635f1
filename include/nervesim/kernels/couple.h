/* nervesim kernel interface: coupling kernels (kernels/couple.c) between the membrane patches and the solid (docs/design.md §2,
 * docs/model.md d2): the piezoelectric thickness change of each patch as an eigenstrain of its
 * cut cell, and the membrane strains the channels see. */
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "nervesim/common.h"

/* Piezo eigenstrain. Patch p (area A_p, unit normal n_p in the x-y plane, active weight w_p =
 * its node fraction in myelinated fibres, 1 otherwise) thins by dt_p = -kappa (V_p - Vrest_p)
 * (kappa in nm/mV; 1 nm per 100 mV on 3 nm, thinning on depolarisation, docs/model.md d2). It acts
 * through the thickness only: eig(cell) += (w_p dt_p A_p / V_cell) n_p (x) n_p, so that the
 * eigenstrain's volume integral over the cell equals the thickness change times the area.
 * eig is 6 x cs (xx yy zz yz xz xy); the cut cells' entries are overwritten (zeroed, then
 * accumulated in patch order: deterministic), other cells are left untouched.
 * Returns the largest |dt_p| (nm). */
double couple_piezo_eigenstrain(ptrdiff_t np, const int32_t *restrict cell,
                                const double *restrict nx, const double *restrict ny,
                                const double *restrict area_m2, const double *restrict weight,
                                const double *restrict V_mV, const double *restrict Vrest_mV,
                                double kappa_nm_per_mV, const double *restrict cell_volume_m3,
                                ptrdiff_t cs, double *restrict eig);

/* Largest |V_p - Vref_p| over the patches (mV): the piezo re-solve trigger. */
double couple_max_change(ptrdiff_t np, const double *restrict V_mV, const double *restrict Vref_mV);

/* The same thickness change per patch, w_p dt_p in metres: what the membrane layer's own strain
 * takes as its piezo part (docs/model.md d1, "the membrane layer's strain"). */
void couple_piezo_thinning(ptrdiff_t np, const double *restrict weight,
                           const double *restrict V_mV, const double *restrict Vrest_mV,
                           double kappa_nm_per_mV, double *restrict dt_m);
