/* Private to the FAS solver (qs_fas_setup.c builds the hierarchy and the per-solve
 * operators, qs_fas.c runs the cycles): the levels of the hierarchy. */
#pragma once

#include <time.h>

#include "mech_impl.h"

#define MG_MAXLEV 16
#define MG_DENSE_MAX 1536  /* coarsest dofs solved by a dense LDL^T (else Chebyshev sweeps) */

typedef struct {
  int n;          /* cells along the axis on this level */
  double *x, *h;  /* node coordinates (n + 1), cell widths (n) */
  int *f;         /* fine node index of each node of this level (n + 1) */
  int *pl, *rlo, *rhi;
  double *pw;     /* 1-D prolongation from this level to the finer one (see kernels/mech_mg.c) */
  int nf;         /* nodes - 1 of the finer level along this axis */
} MGAxis;

typedef struct {
  MGAxis ax[3];
  int nx, ny, nz, n1[3];
  ptrdiff_t nnode, ns;
  uint8_t *mask;               /* level >= 1 (level 0 uses st->fld.bc) */
  double *K, *dinv;            /* Galerkin stencil, inverse 3x3 diagonal blocks */
  double *e, *b, *r, *v;       /* level >= 1: correction, right-hand side, residual, step */
  double *cx, *cr, *cp, *cq;   /* level >= 1: PCG on this level (solution, residual, direction, K p) */
  double *t1, *t2;             /* separable transfer temps (level >= 1) */
  double lmax;                 /* estimated largest eigenvalue of D^-1 K */
  double *dense;               /* coarsest: LDL^T of K (ndof x ndof), NULL if too large */
  ptrdiff_t ndof;
} MGLevel;

struct MechMG {
  int nlev;
  MGLevel L[MG_MAXLEV];
  double *v0, *tf, *px, *py;   /* level 0: Chebyshev step, prolongation temp, power vectors */
  double *s1, *s2;             /* Galerkin scratch between the axis passes */
  double cheb_ratio, coarse_ratio;
  MechMGStats stats;
};

static inline double mech_fas_now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* constraint bits of level l (level 0 uses the state's) */
static inline const uint8_t *mech_fas_mask(const MechState *st, const struct MechMG *mg, int l) {
  return l == 0 ? st->fld.bc : mg->L[l].mask;
}

/* qs_fas_setup.c: the hierarchy (NULL st->fas: none), the operators of a solve, freeing */
int mech_fas_build(MechState *st);
int mech_fas_setup(MechState *st, struct MechMG *mg);
void mech_fas_free(MechState *st);
