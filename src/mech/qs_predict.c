/* Predictors of a quasi-static increment: the start u from which a solver iterates. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"

/* u += scale * e_c (X_c + base_c) on the free components: a homogeneous stretch e of the
 * configuration X + base about the origin (fixed in x, y; the z = 0 face is held). */
static void add_homogeneous(MechState *st, const double e[3], const double *base, double scale) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns, nx1 = g->nx + 1, ny1 = g->ny + 1;
  for (ptrdiff_t n = 0; n < st->nnode; n++) {
    const int i = (int)(n % nx1), j = (int)((n / nx1) % ny1), k = (int)(n / (nx1 * ny1));
    const double X[3] = {g->xn[i] - g->xn[0], g->yn[j] - g->yn[0], g->zn[k] - g->zn[0]};
    for (int c = 0; c < 3; c++)
      if (!(st->fld.bc[n] & (1u << c))) st->fld.u[c * ns + n] += scale * e[c] * (X[c] + base[c * ns + n]);
  }
}

/* Homogeneous (affine) response of a uniform block to a load-factor change dl, added to u:
 * axial stretch e = dl top / L (L the current length) with the lateral contraction
 * (1 + e)^-nu - 1, or lateral pressure p: e_xx = e_yy = -(1 - nu) p / E, e_zz = 2 nu p / E;
 * volume-averaged E and nu. Exact for one material, a predictor that leaves only the
 * heterogeneity to the solver. */
void mech_predict_affine(MechState *st, double dl) {
  const Grid *g = st->g;
  double E = 0, nu = 0, V = 0;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {
    int i, j, k;
    grid_cell_ijk(g, c, &i, &j, &k);
    const double v = g->hx[i] * g->hy[j] * g->hz[k];
    const MechMatK *m = &st->matk[st->fld.region[c]];
    E += v * m->mu * (3 * m->lam + 2 * m->mu) / (m->lam + m->mu);
    nu += v * 0.5 * m->lam / (m->lam + m->mu);
    V += v;
  }
  E /= V, nu /= V;
  const double L = g->zn[g->nz] - g->zn[0] + st->load.lambda_n * st->p.load.end_displacement_m;
  double ex = 0, ez = 0;
  if (st->p.load.stretch) {
    ez = dl * st->p.load.end_displacement_m / L;
    ex = pow(1.0 + ez, -nu) - 1.0;
  } else if (st->p.load.pressure_Pa != 0.0) {
    const double pr = dl * st->p.load.pressure_Pa;
    ex = -(1 - nu) * pr / E, ez = 2 * nu * pr / E;
  }
  const double e[3] = {ex, ex, ez};
  add_homogeneous(st, e, st->fld.u_n, 1.0);
}

/* The last increment's stretch of the bounding box per axis, e_c = mean over the far face
 * (x = Lx, y = Ly, z = Lz) of (u_n - u_nm1)_c over the face's position at u_nm1. */
static void last_stretch(const MechState *st, double e[3]) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns, nx1 = g->nx + 1, ny1 = g->ny + 1;
  const double ext[3] = {g->xn[g->nx] - g->xn[0], g->yn[g->ny] - g->yn[0],
                         g->zn[g->nz] - g->zn[0]};
  double du[3] = {0, 0, 0}, ub[3] = {0, 0, 0}, cnt[3] = {0, 0, 0};
  for (ptrdiff_t b = 0; b < st->fld.nbnd; b++) {
    const ptrdiff_t n = st->fld.bnd[b];
    const int far[3] = {(int)(n % nx1) == g->nx, (int)((n / nx1) % ny1) == g->ny,
                        (int)(n / (nx1 * ny1)) == g->nz};
    for (int c = 0; c < 3; c++)
      if (far[c]) {
        du[c] += st->fld.u_n[c * ns + n] - st->fld.u_nm1[c * ns + n];
        ub[c] += st->fld.u_nm1[c * ns + n];
        cnt[c] += 1;
      }
  }
  for (int c = 0; c < 3; c++) e[c] = cnt[c] > 0 ? (du[c] / cnt[c]) / (ext[c] + ub[c] / cnt[c]) : 0.0;
}

/* Predictor from the last increment scaled by sx: its homogeneous part extrapolated in log
 * strain (the lateral/axial ratio kept: elastic nu or plastic incompressibility alike; the
 * driven end's stretch exact), its remainder (the heterogeneity) linearly. Extrapolating the
 * whole field linearly leaves a second-order volume error that a near-incompressible block
 * turns into residuals as large as the reaction (measured: relative residual 1.0 at the start
 * of each 1.9 % elastic step of a 25 % stretch). */
void mech_predict_extrapolate(MechState *st, double lam, double lam0, double sx) {
  const ptrdiff_t n3 = 3 * st->ns;
  double ep[3], en[3], s = sx;
  last_stretch(st, ep);
  if (st->p.load.stretch && !st->load.released && fabs(ep[2]) > 1e-14) {
    const Grid *g = st->g;
    const double top = st->p.load.end_displacement_m;
    const double ez = (lam - lam0) * top / (g->zn[g->nz] - g->zn[0] + lam0 * top);
    s = log1p(ez) / log1p(ep[2]);
  }
  for (int c = 0; c < 3; c++) en[c] = expm1(s * log1p(ep[c]));
  for (ptrdiff_t i = 0; i < n3; i++) st->fld.u[i] = st->fld.u_n[i] + sx * (st->fld.u_n[i] - st->fld.u_nm1[i]);
  add_homogeneous(st, ep, st->fld.u_nm1, -sx);
  add_homogeneous(st, en, st->fld.u_n, 1.0);
}

/* A re-solve at a fixed load after a re-solve at the same load (piezo drive): the response is
 * linear in the eigenstrain change to first order, so scale the last increment's displacement
 * change by the projection of this eigenstrain change on the last one. During an action
 * potential successive changes are nearly parallel (the fibre depolarises as a whole), and the
 * solver starts close to the answer. The residual at the committed state is kept as the
 * reference of the relative test, so the answer meets the same tolerance as without it. */
/* The solver may know the residual norm at the committed state without evaluating it (the
 * CG's piezo chain, qs_cg.c): resolve_linear; else it is evaluated here as the reference of
 * the relative test (qs.r0_hint) and handed to the solver's bookkeeping (resolve_exact). */
void mech_predict_eig(MechState *st, double lam, int elastic) {
  const ptrdiff_t n6 = 6 * st->cs, n3 = 3 * st->ns;
  const MechQsOps *ops = st->qs.ops;
  double num = 0.0, den = 0.0;
  for (ptrdiff_t i = 0; i < n6; i++) {
    num += (st->fld.eig[i] - st->fld.eig_n[i]) * st->fld.deig_prev[i];
    den += st->fld.deig_prev[i] * st->fld.deig_prev[i];
  }
  if (!(den > 0)) return;
  const double a = num / den;
  if (!(elastic && ops->resolve_linear && ops->resolve_linear(st, a))) {
    MechHexSums hs;
    if (mech_residual(st, lam, 0, 0.0, &hs) != NS_OK) return;
    st->qs.r0_hint = sqrt(mech_dot_free(st, st->fld.r, st->fld.r));
    if (elastic && ops->resolve_exact) ops->resolve_exact(st);
  }
  for (ptrdiff_t i = 0; i < n3; i++) st->fld.u[i] = st->fld.u_n[i] + a * (st->fld.u_n[i] - st->fld.u_nm1[i]);
}
