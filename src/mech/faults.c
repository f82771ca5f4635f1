/* Mechanics faults (docs/usage.md "Faults"): what went wrong, where, and what to change. The
 * solvers call these where a fault arises; each fills diag (err, fault, fault_cell/node) and
 * returns the status to pass up. They run only after a failure, so each may take a pass over
 * the mesh to find the place (the force kernel only says that some cell inverted). */
#include <math.h>
#include <stdio.h>

#include "mech_impl.h"

static double det3(const double F[9]) {
  return F[0] * (F[4] * F[8] - F[5] * F[7]) - F[1] * (F[3] * F[8] - F[5] * F[6]) +
         F[2] * (F[3] * F[7] - F[4] * F[6]);
}

double mech_min_jacobian(const MechState *st, ptrdiff_t *cell) {
  double jmin = INFINITY;
  *cell = 0;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {
    double F[9];
    mech_cell_F(st, c, F);
    const double J = det3(F);
    if (!(J >= jmin)) { /* NaN too: the first one is the place */
      jmin = J, *cell = c;
      if (isnan(J)) break;
    }
  }
  return jmin;
}

double mech_max_residual(const MechState *st, ptrdiff_t *node, int *comp) {
  double rmax = -1.0;
  *node = 0, *comp = 0;
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < st->nnode; n++) {
      if (st->fld.bc[n] & (1u << c)) continue;
      const double r = fabs(st->fld.r[c * st->ns + n]);
      if (!(r <= rmax)) rmax = r, *node = n, *comp = c;
    }
  return rmax;
}

/* The node of the largest speed (where a dynamic blow-up grows). */
static double max_speed(const MechState *st, ptrdiff_t *node) {
  double vmax = -1.0;
  *node = 0;
  for (ptrdiff_t n = 0; n < st->nnode; n++) {
    double v2 = 0.0;
    for (int c = 0; c < 3; c++) v2 += st->fld.v[c * st->ns + n] * st->fld.v[c * st->ns + n];
    if (!(v2 <= vmax)) vmax = v2, *node = n;
  }
  return sqrt(vmax);
}

static void cell_place(const MechState *st, ptrdiff_t c, char *b, size_t n) {
  const Grid *g = st->g;
  int i, j, k;
  grid_cell_ijk(g, c, &i, &j, &k);
  snprintf(b, n, "cell %td (i,j,k) = (%d,%d,%d), centre (%.3g, %.3g, %.3g) um", c, i, j, k,
           0.5e6 * (g->xn[i] + g->xn[i + 1]), 0.5e6 * (g->yn[j] + g->yn[j + 1]),
           0.5e6 * (g->zn[k] + g->zn[k + 1]));
}

static void node_place(const MechState *st, ptrdiff_t nd, char *b, size_t n) {
  const Grid *g = st->g;
  const ptrdiff_t nx1 = g->nx + 1, ny1 = g->ny + 1;
  const int i = (int)(nd % nx1), j = (int)((nd / nx1) % ny1), k = (int)(nd / (nx1 * ny1));
  snprintf(b, n, "node %td (i,j,k) = (%d,%d,%d) at (%.3g, %.3g, %.3g) um", nd, i, j, k,
           1e6 * g->xn[i], 1e6 * g->yn[j], 1e6 * g->zn[k]);
}

static int set_fault(MechState *st, MechFault f, ptrdiff_t cell, ptrdiff_t node) {
  st->diag.fault = f, st->diag.fault_cell = cell, st->diag.fault_node = node;
  return f == MECH_FAULT_STEP ? NS_ERR_INPUT : NS_ERR_NUMERIC;
}

/* ---- quasistatic ---------------------------------------------------------------------- */
int mech_fault_qs_inverted(MechState *st, double t_s, double lam0, double lam, ptrdiff_t cell,
                           double J, int restarts) {
  char where[160];
  cell_place(st, cell, where, sizeof where);
  const MechParams *p = &st->p;
  ns_err(&st->diag.err,
           "inverted element (J = %.3g <= 0) at t = %.6g ms in the increment of load factor "
           "%.4g -> %.4g, %s%s; likely cause: the increment deforms that cell past inversion, "
           "or the load is more than the mesh can follow; remedy: smaller increments "
           "([mechanics] max_increment = %g, elastic_strain = %g), a finer grid or a smaller "
           "load", J, 1e3 * t_s, lam0, lam, where,
           restarts ? " (after restarts with doubled masses)" : "", p->qs_max_increment,
           p->qs_elastic_strain);
  return set_fault(st, MECH_FAULT_INVERTED, cell, -1);
}

int mech_fault_qs_noconv(MechState *st, double t_s, double lam0, double lam, double res,
                         double ke_rel, long sweeps, const char *first) {
  ptrdiff_t node;
  int comp;
  mech_max_residual(st, &node, &comp);
  char where[160], why[200];
  node_place(st, node, where, sizeof where);
  const MechParams *p = &st->p;
  /* the relaxation stops on both tests: say which one failed */
  if (res > p->qs_tol_force)
    snprintf(why, sizeof why, "relative residual %.3g > tol_force %g", res, p->qs_tol_force);
  else
    snprintf(why, sizeof why, "relative residual %.3g is within tol_force %g but the kinetic "
             "energy is still %.3g of its peak (> tol_energy %g: the solid still moves)", res,
             p->qs_tol_force, ke_rel, p->qs_tol_energy);
  ns_err(&st->diag.err,
           "no convergence at t = %.6g ms in the increment of load factor %.4g -> %.4g: "
           "%s after %ld relaxation sweeps ([mechanics] "
           "max_iter = %d)%s%s; largest residual (%c) at %s; remedy: a larger max_iter, or "
           "smaller increments (max_increment = %g, elastic_strain = %g); a residual that stays "
           "high means the load is more than the bundle can carry", 1e3 * t_s, lam0, lam, why,
           sweeps, p->qs_max_iter, first && *first ? ", before them " : "",
           first ? first : "", "xyz"[comp], where, p->qs_max_increment, p->qs_elastic_strain);
  return set_fault(st, MECH_FAULT_NOCONV, -1, node);
}

int mech_fault_qs_diverged(MechState *st, double t_s, double lam0, double lam, int restarts) {
  const MechParams *p = &st->p;
  ns_err(&st->diag.err,
           "relaxation diverged (NaN/Inf residual) at t = %.6g ms in the increment of load "
           "factor %.4g -> %.4g after %d restarts with doubled masses; likely cause: masses too "
           "light for the stiffness ([mechanics] mass_safety = %g) or an increment too large; "
           "remedy: a larger mass_safety or smaller increments (max_increment = %g)",
           1e3 * t_s, lam0, lam, restarts, p->qs_mass_safety, p->qs_max_increment);
  return set_fault(st, MECH_FAULT_DIVERGED, -1, -1);
}

/* ---- dynamic -------------------------------------------------------------------------- */
/* The element stable limit of the undeformed mesh (as at the first step): the state at a fault
 * is distorted by the blow-up itself, and its limit says little about the step to choose. */
static double undeformed_limit(MechState *st, double lim_now) {
  const ptrdiff_t n3 = 3 * st->ns;
  double *zero = ns_alloc_double(n3), *r = ns_alloc_double(n3);
  double lim = lim_now;
  if (zero && r) {
    MechHexArgs a;
    MechHexSums hs;
    mech_hex_args(st, &a, MECH_K_DT);
    a.u = a.u_n = zero, a.r = r, a.flags = MECH_K_DT;
    a.bv_lin = st->p.bv_lin, a.bv_quad = st->p.bv_quad; /* dt = 0: the linear factor only */
    if (mech_hex8_forces(&a, &hs) == NS_OK) lim = hs.dt_min;
  }
  ns_free(zero), ns_free(r);
  return lim;
}

static void dynamic_remedy(const MechState *st, MechFault f, double dt, double lim, char *b,
                           size_t n) {
  if (f == MECH_FAULT_STEP)
    snprintf(b, n, "remedy: [mechanics] dt_fixed_ns <= %.4g, or 0 (automatic: dt_safety x "
             "limit), or mass_scale_dt_ns >= %.4g", 1e9 * lim, 1e9 * dt);
  else if (dt > lim)
    snprintf(b, n, "likely cause: the step is %.3g x the element stable limit (run because "
             "allow_unstable is set); remedy: [mechanics] dt_fixed_ns <= %.4g or 0 (automatic), "
             "or mass_scale_dt_ns >= %.4g", dt / lim, 1e9 * lim, 1e9 * dt);
  else if (f == MECH_FAULT_INVERTED)
    snprintf(b, n, "likely cause: a load too large or applied too fast for the mesh to follow "
             "(the step shrinks with the element); remedy: a smaller load, a longer "
             "load.ramp_ms, a finer grid or a smaller [mechanics] dt_safety (now %g)",
             st->p.dt_safety);
  else
    snprintf(b, n, "likely cause: the step is within the element estimate l/c_d, which is "
             "not a bound for every mesh and state (the default dt_safety 0.9 keeps a margin); "
             "remedy: a smaller [mechanics] dt_safety (now %g) or more bulk viscosity",
             st->p.dt_safety);
}

int mech_fault_dynamic(MechState *st, MechFault f, double t_s, double dt, double lim,
                       ptrdiff_t cell, const char *what) {
  char where[200], extra[200] = "", c[160], remedy[320];
  ptrdiff_t node = -1;
  if (f == MECH_FAULT_INVERTED) {
    const double J = mech_min_jacobian(st, &cell);
    cell_place(st, cell, c, sizeof c);
    snprintf(where, sizeof where, "J = %.3g at %s", J, c);
  } else {
    cell_place(st, cell < 0 ? 0 : cell, c, sizeof c);
    snprintf(where, sizeof where, "the smallest limit at %s", c);
  }
  if (f == MECH_FAULT_ENERGY || f == MECH_FAULT_DIVERGED) {
    const double v = max_speed(st, &node);
    char nd[160];
    node_place(st, node, nd, sizeof nd);
    snprintf(extra, sizeof extra, "; fastest %s, |v| = %.3g m/s", nd, v);
  }
  /* a refused step is checked against the limit of the present state; a blow-up against the
   * undeformed mesh's, which is what a chosen step has to respect */
  const double lim0 = f == MECH_FAULT_STEP ? lim : undeformed_limit(st, lim);
  char now[64] = "";
  if (lim0 != lim) snprintf(now, sizeof now, " (%.4g ns in the state at the fault)", 1e9 * lim);
  dynamic_remedy(st, f, dt, lim0, remedy, sizeof remedy);
  ns_err(&st->diag.err, "dynamic: %s at t = %.6g ms, step %.4g ns vs element "
           "stable limit %.4g ns%s; %s%s; %s", what, 1e3 * t_s, 1e9 * dt, 1e9 * lim0, now, where,
           extra, remedy);
  return set_fault(st, f, cell, node);
}

/* The length scale l = J V0 / (largest current face area) of cell c, as the force kernel
 * takes it (kernels/mech_hex8.c), and its undeformed value min(hx, hy, hz); the cell's
 * dilatational speed c_d (the laminate's stiffest axis) with the density in use. */
static void cell_scales(const MechState *st, ptrdiff_t c, double *J, double *ell, double *ell0,
                        double *cd) {
  const Grid *g = st->g;
  int i, j, k;
  grid_cell_ijk(g, c, &i, &j, &k);
  const double hx = g->hx[i], hy = g->hy[j], hz = g->hz[k];
  double F[9];
  mech_cell_F(st, c, F);
  const double C[9] = {F[4] * F[8] - F[5] * F[7], F[5] * F[6] - F[3] * F[8],
                       F[3] * F[7] - F[4] * F[6], F[2] * F[7] - F[1] * F[8],
                       F[0] * F[8] - F[2] * F[6], F[1] * F[6] - F[0] * F[7],
                       F[1] * F[5] - F[2] * F[4], F[2] * F[3] - F[0] * F[5],
                       F[0] * F[4] - F[1] * F[3]};
  *J = det3(F);
  const double ax = sqrt(C[0] * C[0] + C[3] * C[3] + C[6] * C[6]) * hy * hz;
  const double ay = sqrt(C[1] * C[1] + C[4] * C[4] + C[7] * C[7]) * hx * hz;
  const double az = sqrt(C[2] * C[2] + C[5] * C[5] + C[8] * C[8]) * hx * hy;
  *ell = *J * hx * hy * hz / fmax(ax, fmax(ay, az));
  *ell0 = fmin(hx, fmin(hy, hz));
  const MechMatK *m = &st->matk[st->fld.region[c]];
  double Mp = (st->fld.lam_cell ? st->fld.lam_cell[c] : m->lam) +
              2 * (st->fld.mu_cell ? st->fld.mu_cell[c] : m->mu);
  if (st->fld.aniso_idx && st->fld.aniso_idx[c] >= 0) {
    const double *C6 = st->fld.aniso_C + (ptrdiff_t)st->fld.aniso_idx[c] * MECH_ANISO_N;
    Mp = fmax(Mp, fmax(C6[0], fmax(C6[7], C6[14])));
  }
  *cd = sqrt(Mp / st->fld.rho_cell[c]);
}

int mech_fault_dyn_minstep(MechState *st, double t_s, double lim, ptrdiff_t cell) {
  const MechParams *p = &st->p;
  if (cell < 0 || cell >= st->ncell) cell = 0;
  double J, ell, ell0, cd;
  cell_scales(st, cell, &J, &ell, &ell0, &cd);
  /* the limit is l / c_d x (sqrt(1 + xi^2) - xi), xi = b1 + b2^2 l |tr d| / c_d: what is
   * left of it once the length is accounted for is the bulk viscosity's share */
  const double visc = lim * cd / ell, visc0 = sqrt(1 + p->bv_lin * p->bv_lin) - p->bv_lin;
  char c[160], cause[400];
  cell_place(st, cell, c, sizeof c);
  if (!(J > 0))
    snprintf(cause, sizeof cause, "likely cause: element inversion (J <= 0) under a load too "
             "large or too fast for the mesh; remedy: a smaller load, a longer load.ramp_ms or "
             "a finer grid");
  else if (ell < 0.1 * ell0)
    snprintf(cause, sizeof cause, "likely cause: element crushing (the cell is squeezed to %.3g "
             "of its size%s); remedy: more linear bulk viscosity ([mechanics] "
             "bulk_viscosity_linear, now %g; 0.06 resists crushing), a smaller load, a longer "
             "load.ramp_ms or a finer grid", ell / ell0,
             p->bv_lin < 0.06 ? ", which little linear bulk viscosity lets happen" : "", p->bv_lin);
  else
    snprintf(cause, sizeof cause, "likely cause: a compression so fast that the quadratic bulk "
             "viscosity (now %g) holds the step at about 1/(2 b2^2 |tr d|) (viscosity factor "
             "%.3g, at rest %.3g); remedy: a longer load.ramp_ms or a smaller load (a smaller "
             "bulk_viscosity_quadratic lets the cells ring instead)", p->bv_quad, visc, visc0);
  ns_err(&st->diag.err, "dynamic: stable step collapsed at t = %.6g ms: element stable limit "
         "%.4g ns, below [mechanics] dt_min_fraction = %g of its value at the start, %.4g ns, at %s "
         "(J = %.3g, length scale %.3g of undeformed, viscosity factor %.3g); %s; "
         "dt_min_fraction = 0 runs on regardless", 1e3 * t_s, 1e9 * lim, p->dt_min_fraction,
         1e9 * st->dyn.dt_limit0, c, J, ell / ell0, visc, cause);
  return set_fault(st, MECH_FAULT_MINSTEP, cell, -1);
}
