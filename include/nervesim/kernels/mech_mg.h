/* nervesim kernel interface: multigrid transfer and stencil kernels (kernels/mech_mg.c).
 * Argument structs and prototypes only; included by kernels/ and by the module that calls them.
 * Includes only common.h and other kernel headers (checked by tools/check_layering.sh). */
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "nervesim/common.h"
#include "nervesim/kernels/mech_hex8.h"

/* ---- multigrid transfers (kernels/mech_mg.c), one axis of a [outer][axis][inner] array ---- */
void mech_mg_prolong_axis(ptrdiff_t nouter, int nf, int nc, ptrdiff_t ninner, const int *pl,
                          const double *pw, const double *in, double *out);
void mech_mg_restrict_axis(ptrdiff_t nouter, int nf, int nc, ptrdiff_t ninner, const int *pl,
                           const double *pw, const int *rlo, const int *rhi, const double *in,
                           double *out);
void mech_mg_inject(int cnx1, int cny1, int cnz1, int fnx1, int fny1, const int *fx,
                    const int *fy, const int *fz, const double *in, double *out);
/* Stencils (MECH_STENCIL per node, node counts n1[3], x fastest): Galerkin coarsening of one
 * axis d, Kout = P_d^T Kin P_d, with the 1-D prolongation tables of that axis (nc coarse nodes);
 * y = K x (components at stride ns); zeroing the rows and columns of constrained components;
 * the inverse 3x3 diagonal blocks (identity-decoupled constrained components, zeroed). */
void mech_mg_galerkin_axis(int d, const int n1[3], int nc, const int *pl, const double *pw,
                           const int *rlo, const int *rhi, const double *Kin, double *Kout);
void mech_mg_stencil_apply(const int n1[3], ptrdiff_t ns, const double *K, const double *x,
                           double *y);
void mech_mg_stencil_mask(const int n1[3], const uint8_t *mask, double *K);
void mech_mg_block_dinv(ptrdiff_t n, const double *K, const uint8_t *mask, double *dinv);
/* Chebyshev / damped block-Jacobi step: v = alpha v + beta Dinv r, u += v (free components). */
void mech_mg_cheb_update(ptrdiff_t n, ptrdiff_t ns, const double *dinv, const uint8_t *mask,
                         const double *r, double *v, double *u, double alpha, double beta);

