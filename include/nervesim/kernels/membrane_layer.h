/* nervesim kernel interface: the membrane layer's own strain and J2 return
 * (kernels/membrane_layer.c, docs/model.md "The membrane layer's strain").
 * Prototypes only; includes only common.h and other kernel headers. */
#pragma once

#include "nervesim/kernels/mech_material.h"

/* Components are in the layer frame 1 = n (outward normal), 2 = s (hoop tangent z x n),
 * 3 = z (fibre axis), in the module's order 11 22 33 23 13 12 (tensor, not engineering,
 * shears). Strains are logarithmic; total = elastic + piezo (11 only) + plastic. */
typedef struct {
  double e_in[3];   /* in-plane total strain 22 33 23: the interface's kinematics */
  double t_out[3];  /* traction on the layer 11 12 13 (Pa): continuous across it */
  double e_pz;      /* piezo through-thickness eigenstrain ln(1 + dt/t0) */
} LayerInput;

typedef struct {
  double eps[6];    /* total strain */
  double eel[6];    /* elastic strain */
  double sig[6];    /* stress (Pa) */
  double dpe;       /* increment of equivalent plastic strain */
  int iter;         /* Newton iterations (-1: no convergence) */
} LayerResult;

/* The layer's input at a patch of unit normal (nx, ny, 0): the in-plane part of the cut cell's
 * log strain L and the traction of its stress S (6 each, module order, global frame) in the
 * layer frame, and the piezo eigenstrain ln(1 + dt/t0) of the thickness change dt. */
void membrane_layer_input(double nx, double ny, const double L[6], const double S[6], double dt,
                          double t0, LayerInput *in);
/* One return of the layer (plane-traction J2, Newton on the three out-of-plane strains with the
 * consistent tangent). ep6 (plastic strain tensor) and pe (equivalent plastic strain) are the
 * committed history, updated in place. Returns r->iter. */
int membrane_layer_update(const MechMatK *m, const LayerInput *in, double ep6[6], double *pe,
                          LayerResult *r);
/* Largest principal value of a symmetric tensor (6, module order). */
double membrane_layer_max_principal(const double a[6]);
