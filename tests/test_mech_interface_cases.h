/* The machinery of tests/test_mech_interface.c (see the description at its top): the slab
 * cases, the fine graded and the coarse interface grids, the solve, the comparisons and the
 * closed form of the 1D cases. Static functions, included by that one test program only. */
#pragma once

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <time.h>

#include <cmocka.h>

#include "nervesim/kernels/couple.h"
#include "test_mech_util.h"

static int verify(void) { return getenv("NS_VERIFY") != NULL; }

#define PM_L 1.5e-6     /* slab length along x (m) */
#define PM_XM 0.73e-6   /* membrane mid-plane: off-centre in every coarse cut cell */
#define PM_T 3e-9       /* membrane thickness */
#define PM_HB 25e-9     /* fine bulk cells: every coarse node (50, 75, 100 nm) is a fine node */
#define PM_GA 0.65e-6   /* graded zone [GA, GB] around the layer; comparison planes lie outside */
#define PM_GB 0.80e-6
#define PM_XL 0.60e-6   /* a coarse node of every h in the ECM bulk (closed-form check) */
#define PM_KAPPA 0.01   /* nm/mV (docs/model.md d2) */
#define PM_A 0.75e-6    /* PM_STRIP: active membrane for y < A */
#define PM_MAXX 256
#define PM_MAXY 32

typedef enum { PM_STRAIN, PM_STRESS, PM_FREE, PM_SMOOTH, PM_STRIP } PmBc;
static const double PM_NUS[3] = {0.3, 0.49, 0.499};
static const char *PM_NAME[] = {"uniaxial strain", "uniaxial stress", "stress free", "smooth 2D",
                                "sharp strip"};

typedef struct {
  PmBc bc;
  double nu;
  double h;          /* coarse cell (m); 0 = fine reference */
  int nlayer;        /* fine: cells across the layer */
  double q;          /* fine: growth ratio away from the layer */
  double dv_mV;      /* V - V_rest at full thinning */
  double tol;        /* qs_tol_force (0 = default) */
  double hg;         /* hourglass coefficient (0 = default) */
  int literal;       /* fine: the literal eig = dt / t instead of G(dt / t) */
  int solver;        /* MechQsSolver */
  int max_iter;      /* 0 = default */
  double smear_h;    /* fine grid, but the eigenstrain spread as the interface model spreads it
                        over the cut cell of this size (a diagnostic: the smearing alone) */
  int ny;            /* 2D lateral cells over 1.5 um (0 = 30) */
} PmCase;

typedef struct {
  Fix f;
  PmCase c;
  long evals;
  double seconds, residual, aspect;
  double r0;         /* initial free residual norm (N) */
  int nfree;         /* free displacement components */
  int rc;
  int ilo, ihi;      /* fine: layer bottom/top node; coarse: the cut cell (ilo) and ilo + 1 */
} PmRun;

static double pm_dt(const PmCase *c) { return -PM_KAPPA * c->dv_mV * 1e-9; } /* m */

/* Midpoint (Hughes-Winget, one increment from rest) strain measure and its inverse. */
static double pm_G(double dF) { return dF / (1.0 + 0.5 * dF); }
static double pm_dF(double G) { return G / (1.0 - 0.5 * G); }

/* Geometric sizes from h0 (next to the layer) growing by q up to PM_HB, scaled to fill seg
 * exactly. Returns the count; s[0] is the one next to the layer. */
static int pm_graded(double *s, double seg, double h0, double q) {
  return tm_graded_sizes(s, PM_MAXX, seg, h0, q, PM_HB);
}

static int pm_find_x(const double *x, int nx, double v) {
  for (int i = 0; i <= nx; i++)
    if (fabs(x[i] - v) < 1e-6 * PM_HB) return i;
  fail_msg("no fine node at x = %g", v);
  return -1;
}

/* Fine x axis: uniform PM_HB outside [GA, GB], graded towards the layer, nlayer cells across
 * it. Returns the cell count; *ilo, *ihi the layer's bottom and top nodes. */
static int pm_fine_axis(double *x, int nlayer, double q, int *ilo, int *ihi) {
  double s[PM_MAXX];
  int n = 0;
  const int na = (int)lround(PM_GA / PM_HB), nb = (int)lround((PM_L - PM_GB) / PM_HB);
  for (int i = 0; i <= na; i++) x[n++] = i * PM_HB;
  const double h0 = PM_T / nlayer, xb = PM_XM - 0.5 * PM_T, xt = PM_XM + 0.5 * PM_T;
  int m = pm_graded(s, xb - PM_GA, h0, q);
  for (int k = m - 1; k >= 0; k--, n++) x[n] = x[n - 1] + s[k];
  x[n - 1] = xb;
  *ilo = n - 1;
  for (int k = 1; k <= nlayer; k++) x[n++] = xb + k * h0;
  x[n - 1] = xt;
  *ihi = n - 1;
  m = pm_graded(s, PM_GB - xt, h0, q);
  for (int k = 0; k < m; k++, n++) x[n] = x[n - 1] + s[k];
  x[n - 1] = PM_GB;
  for (int i = 1; i <= nb; i++) x[n++] = PM_GB + i * PM_HB;
  x[n - 1] = PM_L;
  return n - 1;
}

/* Smearing diagnostic: the coarse cut cell's faces as fine nodes (a graded node closer than a
 * quarter of its spacing is moved onto the face); *ilo, *ihi become those faces. */
static int pm_insert_cut(double *x, int nx, double h, int *ilo, int *ihi) {
  const int n = (int)lround(PM_L / h), ic = (int)floor(PM_XM / (PM_L / n));
  const double f[2] = {ic * (PM_L / n), (ic + 1) * (PM_L / n)};
  for (int s = 0; s < 2; s++) {
    int best = 0;
    for (int i = 1; i <= nx; i++)
      if (fabs(x[i] - f[s]) < fabs(x[best] - f[s])) best = i;
    const double sp = fmin(x[best] - x[best - 1], best < nx ? x[best + 1] - x[best] : INFINITY);
    if (fabs(x[best] - f[s]) < 0.25 * sp) {
      x[best] = f[s];
    } else {
      const int at = x[best] < f[s] ? best + 1 : best;
      memmove(x + at + 1, x + at, (size_t)(nx + 1 - at) * sizeof(double));
      x[at] = f[s];
      nx++;
    }
  }
  *ilo = pm_find_x(x, nx, f[0]);
  *ihi = pm_find_x(x, nx, f[1]);
  return nx;
}

static int pm_2d(const PmCase *c) { return c->bc == PM_SMOOTH || c->bc == PM_STRIP; }

static int pm_lateral(const PmCase *c, double *y, double *z) {
  z[0] = y[0] = 0;
  if (!pm_2d(c)) {  /* 1D: one lateral cell of 0.5 um (layer aspect ratio ~1e3) */
    y[1] = z[1] = 0.5e-6;
    return 1;
  }
  const int ny = c->ny > 0 ? c->ny : 30; /* 50 nm, the strip edge y = A on a node line */
  for (int j = 0; j <= ny; j++) y[j] = j * (1.5e-6 / ny);
  z[1] = 50e-9;
  return ny;
}

/* Fraction of the full thinning in column j. */
static double pm_profile(const PmCase *c, const Grid *g, int j) {
  const double y = 0.5 * (g->yn[j] + g->yn[j + 1]), Ly = g->yn[g->ny];
  if (c->bc == PM_STRIP) return y < PM_A ? 1.0 : 0.0;
  if (c->bc == PM_SMOOTH) return 0.5 * (1 + cos(M_PI * y / Ly));
  return 1.0;
}

static double pm_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void pm_solve(PmRun *r, const PmCase *c) {
  memset(r, 0, sizeof *r);
  r->c = *c;
  double x[PM_MAXX + 1], y[PM_MAXY + 1], z[2];
  const int ny = pm_lateral(c, y, z), nz = 1;
  int nx;
  if (c->h > 0) {
    nx = (int)lround(PM_L / c->h);
    for (int i = 0; i <= nx; i++) x[i] = i * (PM_L / nx);
    r->ilo = (int)floor(PM_XM / (PM_L / nx));
    r->ihi = r->ilo + 1;
  } else {
    nx = pm_fine_axis(x, c->nlayer, c->q, &r->ilo, &r->ihi);
    if (c->smear_h > 0) nx = pm_insert_cut(x, nx, c->smear_h, &r->ilo, &r->ihi);
  }
  assert_true(nx < PM_MAXX);
  assert_int_equal(grid_create(&r->f.g, nx, x, ny, y, nz, z), NS_OK);
  MechParams p;
  tm_params_uniform(&p);
  for (int m = 0; m < NS_NREGION; m++) p.mat[m].nu = c->nu, p.mat[m].npts = 0; /* elastic */
  if (c->tol > 0) p.qs_tol_force = c->tol;
  if (c->hg > 0) p.hourglass_coef = c->hg;
  if (c->max_iter > 0) p.qs_max_iter = c->max_iter;
  p.qs_solver = (MechQsSolver)c->solver;
  assert_int_equal(mech_create(&r->f.st, &r->f.g, &p, NULL, NULL), NS_OK);
  MechState *st = r->f.st;
  const Grid *g = &r->f.g;
  for (int k = 0; k <= nz; k++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        unsigned m = 0;
        if (i == 0) m |= 1u | (pm_2d(c) ? 2u : 0u);  /* the fixed face (clamped in 2D) */
        if (i == nx && (c->bc == PM_STRAIN || c->bc == PM_STRESS)) m |= 1u;
        if (j == 0 || (j == ny && c->bc != PM_STRESS)) m |= 2u;
        if (k == nz && c->bc != PM_STRESS) m |= 4u;
        if (m) mech_constrain_node(st, grid_node_index(nx, ny, i, j, k), m);
      }
  for (int i = 0; i < nx; i++) r->aspect = fmax(r->aspect, fmax(g->hy[0], g->hz[0]) / g->hx[i]);
  const double dt = pm_dt(c);
  if (c->h > 0) {  /* one patch per cut cell, through the production kernel */
    int32_t cell[PM_MAXY];
    double pnx[PM_MAXY], pny[PM_MAXY], area[PM_MAXY], w[PM_MAXY], V[PM_MAXY], Vr[PM_MAXY];
    double *vol = ns_alloc_double(st->cs);
    for (ptrdiff_t q = 0; q < g->ncell; q++) {
      int i, j, k;
      grid_cell_ijk(g, q, &i, &j, &k);
      vol[q] = g->hx[i] * g->hy[j] * g->hz[k];
    }
    for (int j = 0; j < ny; j++) {
      cell[j] = (int32_t)grid_cell_index(nx, ny, r->ilo, j, 0);
      pnx[j] = 1, pny[j] = 0, area[j] = g->hy[j] * g->hz[0], w[j] = 1;
      Vr[j] = -65, V[j] = -65 + c->dv_mV * pm_profile(c, g, j);
    }
    double dmax = couple_piezo_eigenstrain(ny, cell, pnx, pny, area, w, V, Vr, PM_KAPPA, vol,
                                           st->cs, st->fld.eig);
    assert_true(dmax <= fabs(dt) * 1e9 * (1 + 1e-12) && dmax > 0.99 * fabs(dt) * 1e9);
    ns_free(vol);
  } else if (c->smear_h > 0) { /* dt / h over the cut cell's extent, as the coupling does */
    for (int j = 0; j < ny; j++)
      for (int i = r->ilo; i < r->ihi; i++)
        st->fld.eig[grid_cell_index(nx, ny, i, j, 0)] = dt / c->smear_h * pm_profile(c, g, j);
  } else {
    for (int j = 0; j < ny; j++) {
      const double e = dt / PM_T * pm_profile(c, g, j), ej = c->literal ? e : pm_G(e);
      for (int i = r->ilo; i < r->ihi; i++) st->fld.eig[grid_cell_index(nx, ny, i, j, 0)] = ej;
    }
  }
  /* initial residual (u = 0): the scale the solver's relative tolerance refers to here */
  assert_int_equal(mech_evaluate(st, 0), NS_OK);
  double rr = 0;
  for (int cc = 0; cc < 3; cc++)
    for (ptrdiff_t n = 0; n < st->nnode; n++)
      if (!(st->fld.bc[n] & (1u << cc))) {
        const double v = st->fld.r[cc * st->ns + n];
        rr += v * v;
        r->nfree++;
      }
  r->r0 = sqrt(rr);
  MechSolveInfo si;
  const double t0 = pm_now();
  r->rc = mech_advance(st, 1e-3, &si);
  r->seconds = pm_now() - t0;
  r->evals = si.iterations;
  r->residual = si.residual;
  if (r->rc) printf("    (%s)\n", st->diag.err.msg);
}

static double pm_u(const PmRun *r, int c, int i, int j, int k) {
  const Grid *g = &r->f.g;
  return r->f.st->fld.u[c * r->f.st->ns + grid_node_index(g->nx, g->ny, i, j, k)];
}

/* The fine node at x (the comparison planes are coarse nodes, all fine nodes). */
static int pm_find(const Grid *g, double x) { return pm_find_x(g->xn, g->nx, x); }

/* Thickness change of column j: fine, the mean jump of u_x across the layer over the 4 x-edges
 * of the column; coarse, the jump across the cut cell minus what the bulk part of the cell
 * (h - t) strains elastically, that normal elastic strain from the cell's stress (Hooke
 * inverse): the membrane's strain is the bulk strain at the patch plus its piezo strain. */
static double pm_thickness(const PmRun *r, int j, double *jump) {
  const Grid *g = &r->f.g;
  double J = 0;
  for (int b = 0; b < 2; b++)
    for (int d = 0; d < 2; d++)
      J += 0.25 * (pm_u(r, 0, r->ihi, j + b, d) - pm_u(r, 0, r->ilo, j + b, d));
  if (jump) *jump = J;
  if (r->c.h == 0) return J;
  const MechState *st = r->f.st;
  const ptrdiff_t c = grid_cell_index(g->nx, g->ny, r->ilo, j, 0);
  const double E = st->p.mat[0].E_Pa, nu = r->c.nu;
  const double el =
      (tm_cell_sig(st, c, 0) - nu * (tm_cell_sig(st, c, 1) + tm_cell_sig(st, c, 2))) / E;
  return J - (g->hx[r->ilo] - PM_T) * el;
}

/* Areal strain of the membrane in column j as the coupling samples it: the cut cell (coarse),
 * the layer cell at mid-thickness (fine). */
static double pm_areal(const PmRun *r, int j) {
  const Grid *g = &r->f.g;
  const int i = r->c.h > 0 ? r->ilo : (r->ilo + r->ihi) / 2;
  const ptrdiff_t c = grid_cell_index(g->nx, g->ny, i, j, 0);
  const double N[3] = {1, 0, 0};
  double a;
  assert_int_equal(mech_sample_patches(r->f.st, 1, &c, N, NULL, &a, NULL, NULL), NS_OK);
  return a;
}

typedef struct {
  double du;           /* max |u_coarse - u_fine| over all comparison nodes / |dt| */
  double du1, du2, dfar; /* on the planes 1 and 2 coarse cells from the cut cell, the far face */
  double dth;          /* max over compared columns |dt_rec - dt_fine| / |dt| */
  double djump;        /* the same with the raw cut-cell jump for dt_rec */
  double dareal;       /* max |areal_c - areal_f| (absolute) */
  double areal_f;      /* max |areal_f| */
} PmDiff;

/* Columns compared for the membrane strain: in the strip those at least 2 coarse cells from
 * its edge. */
static int pm_cmp_col(const PmRun *r, int j) {
  return r->c.bc != PM_STRIP || r->f.g.yn[j + 1] <= PM_A - 2 * r->c.h;
}

static double pm_plane_diff(const PmRun *fi, const PmRun *co, int i) {
  const Grid *gc = &co->f.g;
  const int i_f = pm_find(&fi->f.g, gc->xn[i]);
  const double dt = fabs(pm_dt(&co->c));
  double d = 0;
  for (int k = 0; k <= gc->nz; k++)
    for (int j = 0; j <= gc->ny; j++)
      for (int c = 0; c < 3; c++)
        d = fmax(d, fabs(pm_u(co, c, i, j, k) - pm_u(fi, c, i_f, j, k)) / dt);
  return d;
}

static void pm_compare(const PmRun *fi, const PmRun *co, PmDiff *d) {
  memset(d, 0, sizeof *d);
  const Grid *gc = &co->f.g;
  const int ic = co->ilo;  /* cut cell: nodes ic, ic + 1 */
  const double dt = fabs(pm_dt(&co->c));
  d->du1 = fmax(pm_plane_diff(fi, co, ic - 1), pm_plane_diff(fi, co, ic + 2));
  d->du2 = fmax(pm_plane_diff(fi, co, ic - 2), pm_plane_diff(fi, co, ic + 3));
  d->dfar = pm_plane_diff(fi, co, gc->nx);
  d->du = fmax(d->du1, fmax(d->du2, d->dfar));
  for (int j = 0; j < gc->ny; j++) {
    const double af = pm_areal(fi, j), ac = pm_areal(co, j);
    d->areal_f = fmax(d->areal_f, fabs(af));
    if (!pm_cmp_col(co, j)) continue;
    d->dareal = fmax(d->dareal, fabs(ac - af));
    double jc, tf = pm_thickness(fi, j, NULL), tc = pm_thickness(co, j, &jc);
    d->dth = fmax(d->dth, fabs(tc - tf) / dt);
    d->djump = fmax(d->djump, fabs(jc - tf) / dt);
  }
}

/* Displacements only: fine-smeared vs fine (dsm) and coarse vs fine-smeared (dcs) on the
 * coarse comparison planes. */
static double pm_plane_diff2(const PmRun *a, const PmRun *b, double x) {
  const int ia = pm_find(&a->f.g, x), ib = pm_find(&b->f.g, x);
  double d = 0;
  for (int k = 0; k <= a->f.g.nz; k++)
    for (int j = 0; j <= a->f.g.ny; j++)
      for (int c = 0; c < 3; c++)
        d = fmax(d, fabs(pm_u(a, c, ia, j, k) - pm_u(b, c, ib, j, k)) / fabs(pm_dt(&a->c)));
  return d;
}

static void pm_compare_smeared(const PmRun *fi, const PmRun *sm, const PmRun *co, PmDiff *dsm,
                               PmDiff *dcs) {
  memset(dsm, 0, sizeof *dsm);
  memset(dcs, 0, sizeof *dcs);
  const Grid *gc = &co->f.g;
  const int ic = co->ilo, planes[4] = {ic - 2, ic - 1, ic + 2, ic + 3};
  for (int p = 0; p < 4; p++) {
    dsm->du = fmax(dsm->du, pm_plane_diff2(sm, fi, gc->xn[planes[p]]));
    dcs->du = fmax(dcs->du, pm_plane_diff2(co, sm, gc->xn[planes[p]]));
  }
  dsm->dfar = pm_plane_diff2(sm, fi, PM_L);
  dcs->dfar = pm_plane_diff2(co, sm, PM_L);
  dsm->du = fmax(dsm->du, dsm->dfar);
  dcs->du = fmax(dcs->du, dcs->dfar);
}

/* ---- closed form, 1D cases --------------------------------------------------------------
 * Uniform Cauchy sigma_xx (P_xx = sigma_xx F_yy F_zz with a uniform lateral stretch); each
 * cell's midpoint strain is G = sigma / E' + eig_cell (E' = M in uniaxial strain, E in uniaxial
 * stress), its stretch dF(G); held faces: sum h dF = 0; free: sigma = 0. Bisection on sigma. */
typedef struct {
  double sigma, dt_layer, u_left, areal; /* stress, thickness change, u_x(PM_XL), areal strain */
  double Ee;
} PmExact;

static void pm_exact(const PmRun *r, PmExact *x) {
  const Grid *g = &r->f.g;
  const MechState *st = r->f.st;
  const double E = st->p.mat[0].E_Pa, nu = r->c.nu;
  const double M = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu));
  const double Ee = r->c.bc == PM_STRESS ? E : M;
  double lo = -0.1 * Ee, hi = 0.1 * Ee, s = 0;
  for (int it = 0; it < 200 && r->c.bc != PM_FREE; it++) {
    s = 0.5 * (lo + hi);
    double sum = 0;
    for (int i = 0; i < g->nx; i++)
      sum += g->hx[i] * pm_dF(s / Ee + st->fld.eig[grid_cell_index(g->nx, g->ny, i, 0, 0)]);
    if (sum > 0) hi = s;
    else lo = s;
  }
  x->sigma = s;
  x->Ee = Ee;
  x->dt_layer = 0;
  for (int i = r->ilo; i < r->ihi; i++)
    x->dt_layer += g->hx[i] * pm_dF(s / Ee + st->fld.eig[grid_cell_index(g->nx, g->ny, i, 0, 0)]);
  if (r->c.h > 0) x->dt_layer -= (g->hx[r->ilo] - PM_T) * s / Ee; /* as pm_thickness */
  x->u_left = PM_XL * pm_dF(s / Ee);
  const double lat = r->c.bc == PM_STRESS ? pm_dF(-nu * s / E) : 0.0;
  x->areal = (1 + lat) * (1 + lat) - 1;
}

typedef struct {
  double err_u;   /* |dt_num - dt_exact|, |u_num(XL) - u_exact(XL)| over |dt| */
  double err_s;   /* |sigma_num / sigma_exact - 1| (0 when stress free) */
  double err_a;   /* |areal_num - areal_exact| */
  double bound_u, bound_s; /* what the solver's residual allows (see pm_closed) */
  double lin_s, lin_t;     /* fine vs linear elasticity: sigma and thickness change */
} PmClosed;

/* Numerical vs closed form. The closed form is exact for the discrete model, so the difference
 * is the solver's residual r: summed over an x-plane's nodes the residual is the jump of
 * A sigma_xx between the two cells, so |sigma_i - sigma| <= sum |r| / A <= sqrt(nfree) |r| / A
 * with |r| <= tol max(r0, reaction) (the relative test; here r0 dominates), and a displacement
 * error is at most L max|sigma_i - sigma| / E'. */
static void pm_closed(const PmRun *r, PmClosed *o, PmExact *xo) {
  PmExact x;
  pm_exact(r, &x);
  if (xo) *xo = x;
  const Grid *g = &r->f.g;
  const MechState *st = r->f.st;
  const double dt = fabs(pm_dt(&r->c)), A = g->yn[g->ny] * g->zn[g->nz];
  const double tol = st->p.qs_tol_force, R = fabs(x.sigma) * A;
  const double ds = sqrt((double)r->nfree) * tol * fmax(r->r0, R) / A;
  o->bound_u = 2 * PM_L * ds / x.Ee / dt;  /* 2: margin for the reaction's own error */
  o->bound_s = x.sigma != 0 ? 2 * ds / fabs(x.sigma) : 0;
  const int il = pm_find(g, PM_XL);
  o->err_u = fmax(fabs(pm_thickness(r, 0, NULL) - x.dt_layer),
                  fabs(pm_u(r, 0, il, 0, 0) - x.u_left)) / dt;
  o->err_s = x.sigma != 0 ? fabs(tm_cell_sig(st, 0, 0) / x.sigma - 1) : 0;
  o->err_a = fabs(pm_areal(r, 0) - x.areal);
  const double sig_lin = -x.Ee * pm_dt(&r->c) / PM_L * (r->c.bc != PM_FREE);
  const double t_lin = pm_dt(&r->c) * (1 - (r->c.bc == PM_FREE ? 0 : PM_T / PM_L));
  o->lin_s = sig_lin != 0 ? fabs(tm_cell_sig(st, 0, 0) / sig_lin - 1) : 0;
  o->lin_t = fabs(pm_thickness(r, 0, NULL) / t_lin - 1);
}

static void pm_print_run(const PmRun *r) {
  printf("    %-6s %-15s nu %.3f h %3.0f nm: %3d x-cells, aspect %5.0f, %6ld evals, %6.2f s, "
         "residual %.1e%s\n", r->c.h > 0 ? "coarse" : "fine", PM_NAME[r->c.bc], r->c.nu,
         r->c.h * 1e9, r->f.g.nx, r->aspect, r->evals, r->seconds, r->residual,
         r->rc ? "  NOT CONVERGED" : "");
}

static void pm_print_diff(const PmRun *co, const PmDiff *d) {
  printf("    h %3.0f nm: |du|/|dt| %.3f %% (1 cell %.3f, 2 cells %.3f, far face %.3f), thickness "
         "%.3f %% (raw jump %.2f %%), areal %.2e of %.2e\n", co->c.h * 1e9, 100 * d->du,
         100 * d->du1, 100 * d->du2, 100 * d->dfar, 100 * d->dth, 100 * d->djump, d->dareal,
         d->areal_f);
}

/* The interface model's expected shortfall in the 1D cases: the cut cell's jump is
 * h dF(dt/h), i.e. short of dt by the fraction (|dt|/2h) / (1 + |dt|/2h) (see the top). */
static double pm_bias(const PmRun *co) {
  const double a = fabs(pm_dt(&co->c)) / (2 * co->c.h);
  return a / (1 + a);
}

/* The 1D assertions for one fine/coarse pair. */
static void pm_assert_1d(const PmRun *fi, const PmRun *co, const PmDiff *d) {
  PmClosed cf, cc;
  PmExact xf, xc;
  pm_closed(fi, &cf, &xf);
  pm_closed(co, &cc, &xc);
  printf("    closed form: fine err u %.1e (bound %.1e) sigma %.1e (bound %.1e) areal %.1e; "
         "coarse err u %.1e (bound %.1e) sigma %.1e; fine vs linear: sigma %.3f %%, dt %.3f %%\n",
         cf.err_u, cf.bound_u, cf.err_s, cf.bound_s, cf.err_a, cc.err_u, cc.bound_u, cc.err_s,
         100 * cf.lin_s, 100 * cf.lin_t);
  assert_true(cf.err_u <= cf.bound_u && cc.err_u <= cc.bound_u);
  assert_true(cf.err_s <= cf.bound_s && cc.err_s <= cc.bound_s);
  if (fi->c.bc == PM_STRESS) /* lateral strain -nu sigma/E: relative accuracy as sigma's */
    assert_true(cf.err_a <= fabs(pm_areal(fi, 0)) * cf.bound_s + 1e-15);
  /* Linear elasticity differs from the closed form at first order in the strains: the layer's
   * compliance changes by O(1) at eig = -0.4 over the fraction t/L of the length, and the bulk
   * strain |dt|/L enters the measure; bound 2 (t + |dt|) / L. */
  const double lin = 2 * (PM_T + fabs(pm_dt(&fi->c))) / PM_L;
  assert_true(cf.lin_s <= lin && cf.lin_t <= lin);
  /* fine vs coarse: the brief's 2 %; the thickness difference is the closed forms' (the
   * shortfall pm_bias plus the layer's finite-strain compliance, O(t/L) of it), to the solver
   * bounds; stress free, the far face is short by exactly pm_bias */
  const double dt = fabs(pm_dt(&fi->c)), pred = fabs(xc.dt_layer - xf.dt_layer) / dt;
  printf("    predicted thickness difference %.4f %% (shortfall %.4f %%), measured %.4f %%\n",
         100 * pred, 100 * pm_bias(co), 100 * d->dth);
  assert_true(d->du <= 0.02 && d->dth <= 0.02);
  assert_true(fabs(d->dth - pred) <= cf.bound_u + cc.bound_u);
  /* the elastic parts: each side's recovered thickness carries the elastic strain sigma/E'
   * over at most t + |dt| */
  assert_true(fabs(pred - pm_bias(co)) <= 2 * (PM_T + dt) * fabs(xf.sigma) / xf.Ee / dt + 1e-12);
  if (fi->c.bc == PM_FREE) assert_true(fabs(d->dfar - pm_bias(co)) <= cf.bound_u + cc.bound_u);
}

static PmCase pm_fine_case(PmBc bc, double nu) {
  PmCase c = {bc, nu, 0, 4, 1.3, 100.0, 1e-9, 0, 0, MECH_QS_CG, 0, 0, 0};
  return c;
}

/* The fine reference and the coarse interface model of one case, solved and compared. */
static void pm_fine_vs_coarse(PmBc bc, double nu, double h, PmRun *fi, PmRun *co, PmDiff *d) {
  PmCase cf = pm_fine_case(bc, nu), cc = cf;
  cc.h = h;
  pm_solve(fi, &cf);
  pm_solve(co, &cc);
  pm_print_run(fi);
  pm_print_run(co);
  assert_int_equal(fi->rc, NS_OK);
  assert_int_equal(co->rc, NS_OK);
  pm_compare(fi, co, d);
  pm_print_diff(co, d);
}
