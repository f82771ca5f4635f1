/* nervesim kernel interface: cable diffusion kernels (kernels/cable_diffusion.c).
 * Units and storage as include/nervesim/cable.h: V mV, t ms, C uF, g mS, I uA; nf rows of ld doubles.
 * Argument structs and prototypes only; included by kernels/ and by the module that calls them.
 * Includes only common.h and other kernel headers (checked by tools/check_layering.sh). */
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "nervesim/common.h"

/* The discrete operator, as the kernels see it. */
typedef struct {
  int nf, n;
  ptrdiff_t ld, ldf;
  const double *gf;    /* nf*ldf face conductances (mS), harmonic mean of the half-slices */
  const double *invc;  /* nf*ld 1/C (1/uF) */
  const double *gd;    /* nf*ld diagonal conductance to v_bc (mS) or NULL */
  const double *alpha; /* ldf ephaptic factor 1/(g_e + sum_f g_f) per face (1/mS), 0 at the
                          ends; NULL = grounded ECM (fibres independent) */
  double v_bc;         /* mV */
} CableOp;

/* ---- kernels (kernels/cable_diffusion.c): pure, OpenMP inside, no allocation ---------- */
/* Each returns the number of non-finite values written (0 = fine). */
/* Forward Euler in place: v += dt C^-1 (L v + src). halo: scratch of cable_halo_len(op). */
ptrdiff_t cable_kernel_fe(const CableOp *op, const double *src, double dt, double *v,
                          double *halo);
ptrdiff_t cable_halo_len(const CableOp *op);
/* theta-method step in place (theta = 1 backward Euler, 1/2 Crank-Nicolson), delta form
 * (C/(theta dt) + A) dV = r(V)/theta, V += dV, r = the explicit right-hand side in uA and A
 * the SPD conductance matrix. Grounded: Thomas per fibre (threads over fibres above
 * CABLE_PAR_MIN nodes); ephaptic: serial block Thomas, nf x nf Cholesky pivots. Factorised
 * on every call from op->invc. ws: cable_theta_ws_len(op) doubles of scratch. */
ptrdiff_t cable_kernel_theta(const CableOp *op, const double *src, double dt, double theta,
                             double *v, double *ws);
ptrdiff_t cable_theta_ws_len(const CableOp *op);
/* The same with the membrane current linearised about the step start (semi-implicit
 * coupling): gmem (nf*ld mS, >= 0, NULL = none) is the node's dI_ion/dV x area, added to the
 * diagonal only: (C/(theta dt) + A + diag gmem) dV = r(V)/theta. With gmem = NULL it is
 * cable_kernel_theta, bit for bit. */
ptrdiff_t cable_kernel_theta_lin(const CableOp *op, const double *src, const double *gmem,
                                 double dt, double theta, double *v, double *ws);
/* TR-BDF2 second stage as a backward-Euler solve of length gamma dt / 2 from vg (the stage-1
 * potential at t + gamma dt): out = src + ((1 - gamma) C / (gamma dt) - gmem) (vg - v0), the
 * BDF2 history and the linearisation about v0 folded into the source (derivation in the
 * kernel file). src, gmem may be NULL (zero). */
void cable_kernel_trbdf2_src(const CableOp *op, const double *src, const double *gmem,
                             double gamma, double dt, const double *v0, const double *vg,
                             double *out);
/* my0 = M(y0), y1 = y0 + mut1_dt my0: RKL2 stage 1. */
ptrdiff_t cable_kernel_rkl2_first(const CableOp *op, const double *src, double mut1_dt,
                                  const double *y0, double *my0, double *y1);
/* out = mu yj1 + nu yj2 + (1-mu-nu) y0 + mut_dt M(yj1) + gt_dt my0 (RKL2 stage j >= 2).
 * out may alias y0 or yj2 (element-wise use), never yj1. */
ptrdiff_t cable_kernel_rkl2_stage(const CableOp *op, const double *src, double mu, double nu,
                                  double mut_dt, double gt_dt, const double *yj1,
                                  const double *yj2, const double *y0, const double *my0,
                                  double *out);
/* src[f*ld+k] = (i_stim ? i_stim[f*ld+k] : 0) - sum_{p in slice_start[f*n+k] ..} j[p] area[p]
 * (patch densities uA/cm^2 outward, areas cm^2; fixed summation order, patch order). */
void cable_kernel_gather(const CableOp *op, const ptrdiff_t *slice_start,
                         const double *area_cm2, const double *j_uA_cm2,
                         const double *i_stim, double *src);
/* The same, and g_node_mS[f*ld+k] = sum_p g_mS_cm2[p] area_cm2[p] (the patches' dI/dV at
 * frozen gates, for the linearised coupling) in the same pass; src bit-identical to the
 * plain gather. */
void cable_kernel_gather_lin(const CableOp *op, const ptrdiff_t *slice_start,
                             const double *area_cm2, const double *j_uA_cm2,
                             const double *g_mS_cm2, const double *i_stim, double *src,
                             double *g_node_mS);
/* Patch groups: the same sums with patch p's density read from entry of[p] of per-group
 * arrays (j, g of length the group count); bit-identical to the plain gathers when every
 * patch's density equals its group's. */
void cable_kernel_gather_grouped(const CableOp *op, const ptrdiff_t *slice_start,
                                 const int32_t *of, const double *area_cm2,
                                 const double *j_uA_cm2, const double *i_stim, double *src);
void cable_kernel_gather_lin_grouped(const CableOp *op, const ptrdiff_t *slice_start,
                                     const int32_t *of, const double *area_cm2,
                                     const double *j_uA_cm2, const double *g_mS_cm2,
                                     const double *i_stim, double *src, double *g_node_mS);
