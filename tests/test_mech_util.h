/* Shared helpers for the mechanics tests (header-only, static).
 * White-box: includes the private src/mech/mech_impl.h because tm_set_affine writes the
 * displacement field directly and tm_cell_sig reads the committed stress (kernel-level checks
 * of the element against closed forms); the tests use the public API where it serves. */
#pragma once

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/grid.h"
#include "nervesim/mech.h"
#include "../src/mech/mech_impl.h"

/* The module defaults with the fibre's J2 law in every region: the homogeneous block these
 * tests were written for (the default ECM is a soft elastic material since issue 14,
 * docs/region-materials.md; tests/test_mech_lame.c covers two materials). */
static inline void tm_params_uniform(MechParams *p) {
  mech_params_default(p);
  for (int r = 0; r < NS_NREGION; r++) p->mat[r] = p->mat[NS_REGION_ICM];
}

/* Cell sizes from h0 growing by q, capped at hmax (at most max of them), scaled to fill seg
 * exactly: the grading away from a resolved layer. Returns the count; s[0] is next to it. */
static inline int tm_graded_sizes(double *s, int max, double seg, double h0, double q,
                                  double hmax) {
  int m = 0;
  double sum = 0, h = h0;
  while (sum < seg && m < max) {
    s[m++] = fmin(h, hmax);
    sum += s[m - 1];
    h *= q;
  }
  for (int k = 0; k < m; k++) s[k] *= seg / sum;
  return m;
}

/* Graded axis: n cells over [0, L] with geometric growth ratio q (q = 1 uniform). */
/* The usual fixture: a grid and the solid on it. */
typedef struct {
  Grid g;
  MechState *st;
} Fix;

static inline void unmake(Fix *f) {
  mech_destroy(f->st);
  f->st = NULL;
  grid_destroy(&f->g);
}

static inline void tm_axis(double *x, int n, double L, double q) {
  double s = 0, h = 1;
  for (int i = 0; i < n; i++, h *= q) s += h;
  x[0] = 0;
  h = L / s;
  for (int i = 0; i < n; i++, h *= q) x[i + 1] = x[i] + h;
  x[n] = L;
}

static inline void tm_node_xyz(const Grid *g, ptrdiff_t n, double X[3]) {
  ptrdiff_t nx1 = g->nx + 1, ny1 = g->ny + 1;
  int i = (int)(n % nx1), j = (int)((n / nx1) % ny1), k = (int)(n / (nx1 * ny1));
  X[0] = g->xn[i];
  X[1] = g->yn[j];
  X[2] = g->zn[k];
}

/* u = (A - I) X at every node. */
static inline void tm_set_affine(MechState *st, const double A[9]) {
  for (ptrdiff_t n = 0; n < st->nnode; n++) {
    double X[3];
    tm_node_xyz(st->g, n, X);
    for (int r = 0; r < 3; r++)
      st->fld.u[r * st->ns + n] = (A[3 * r] - (r == 0)) * X[0] + (A[3 * r + 1] - (r == 1)) * X[1] +
                              (A[3 * r + 2] - (r == 2)) * X[2];
  }
}

static inline void tm_rot_x(double th, double R[9]) {
  double c = cos(th), s = sin(th);
  double M[9] = {1, 0, 0, 0, c, -s, 0, s, c};
  memcpy(R, M, sizeof M);
}

static inline void tm_mul(const double *A, const double *B, double *C) {
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) {
      double s = 0;
      for (int k = 0; k < 3; k++) s += A[3 * i + k] * B[3 * k + j];
      C[3 * i + j] = s;
    }
}

static inline double tm_cell_sig(const MechState *st, ptrdiff_t c, int comp) {
  return st->fld.sig_n[comp * st->cs + c];
}
