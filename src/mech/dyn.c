/* Mechanics: constraints, surface loads, masses, and the dynamic (central difference) mode. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"

static int bnd_push(MechState *st, ptrdiff_t n) {
  if (st->nbnd == st->cap_bnd) {
    ptrdiff_t cap = st->cap_bnd ? 2 * st->cap_bnd : 1024;
    ptrdiff_t *b = realloc(st->bnd, (size_t)cap * sizeof *b);
    if (!b) return NS_ERR_MEMORY;
    st->bnd = b;
    st->cap_bnd = cap;
  }
  st->bnd[st->nbnd++] = n;
  return NS_OK;
}

void mech_internal_setup_bc(MechState *st) {
  const Grid *g = st->g;
  const int nx = g->nx, ny = g->ny, nz = g->nz;
  for (int k = 0; k <= nz; k++)
    for (int j = 0; j <= ny; j++)
      for (int i = 0; i <= nx; i++) {
        if (!(i == 0 || i == nx || j == 0 || j == ny || k == 0 || k == nz)) continue;
        ptrdiff_t n = grid_node_index(nx, ny, i, j, k);
        bnd_push(st, n);
        if (k == 0) st->bc[n] |= 4u;  /* z = 0 face held axially */
        if (k == nz && st->p.load.stretch) st->bc[n] |= 4u | MECH_BC_DRIVEN;
      }
  st->bc[0] |= 7u;  /* encastre origin */
  /* and the rigid rotation about z: the rollers and the origin leave it free, a near-null mode
   * that a pre-stressed plastic body turns non-convex (finite-rotation strain), where CG
   * wanders; one in-plane component at the x end of the origin's edge fixes it, statically
   * determinate (no reaction in an equilibrated state) */
  st->bc[grid_node_index(nx, ny, nx, 0, 0)] |= 2u;
}

void mech_constrain_node(MechState *st, ptrdiff_t node, unsigned mask) {
  if (node < 0 || node >= st->nnode) return;
  int found = 0;
  for (ptrdiff_t b = 0; b < st->nbnd && !found; b++) found = st->bnd[b] == node;
  if (!found) bnd_push(st, node);
  st->bc[node] |= (uint8_t)(mask & 7u);
}

/* Lumped mass rho V0 / 8 per node; selective mass scaling raises rho where the element step
 * l/c_d is below the target (Olovsson et al. 2005 call it conventional mass scaling). */
void mech_internal_physical_mass(MechState *st) {
  const Grid *g = st->g;
  const double target = st->p.mass_scale_dt_s;
  memset(st->mass, 0, sizeof(double) * st->ns);
  for (int k = 0; k < g->nz; k++)
    for (int j = 0; j < g->ny; j++)
      for (int i = 0; i < g->nx; i++) {
        ptrdiff_t c = grid_cell_index(g->nx, g->ny, i, j, k);
        const MechMatK *m = &st->matk[st->region[c]];
        double V0 = g->hx[i] * g->hy[j] * g->hz[k];
        double ell = fmin(g->hx[i], fmin(g->hy[j], g->hz[k]));
        double rho = m->rho, dte = ell / sqrt((m->lam + 2 * m->mu) / rho);
        if (target > 0 && dte < target) rho *= (target / dte) * (target / dte);
        st->rho_cell[c] = rho;
        for (int l = 0; l < 8; l++)
          st->mass[grid_node_index(g->nx, g->ny, i + (l & 1), j + ((l >> 1) & 1), k + (l >> 2))] +=
              rho * V0 / 8.0;
      }
}

void mech_internal_external_forces(const MechState *st, double lam, double *f) {
  const Grid *g = st->g;
  const int nx = g->nx, ny = g->ny, nz = g->nz;
  const ptrdiff_t ns = st->ns;
  for (ptrdiff_t b = 0; b < st->nbnd; b++)
    for (int c = 0; c < 3; c++) f[c * ns + st->bnd[b]] = 0.0;
  const double p = lam * st->p.load.pressure_Pa;
  if (p != 0.0) {
    for (int face = 0; face < 4; face++) {  /* x = 0, x = Lx, y = 0, y = Ly */
      int axis = face / 2, hi = face % 2, na = axis == 0 ? ny : nx;
      double nout[3] = {0, 0, 0};
      nout[axis] = hi ? 1.0 : -1.0;
      for (int k = 0; k < nz; k++)
        for (int a = 0; a < na; a++) {
          ptrdiff_t nd[4];
          for (int q = 0; q < 4; q++) {
            int da = (q == 1 || q == 2), dk = (q >= 2);
            int i = axis == 0 ? (hi ? nx : 0) : a + da, j = axis == 0 ? a + da : (hi ? ny : 0);
            nd[q] = grid_node_index(nx, ny, i, j, k + dk);
          }
          double x[4][3];
          for (int q = 0; q < 4; q++) {
            int i, j, kk;
            grid_cell_ijk(&(Grid){.nx = nx + 1, .ny = ny + 1}, nd[q], &i, &j, &kk);
            const double X[3] = {g->xn[i], g->yn[j], g->zn[kk]};
            for (int c = 0; c < 3; c++) x[q][c] = X[c] + st->u[c * ns + nd[q]];
          }
          double d1[3], d2[3], A[3];
          for (int c = 0; c < 3; c++) d1[c] = x[2][c] - x[0][c], d2[c] = x[3][c] - x[1][c];
          A[0] = 0.5 * (d1[1] * d2[2] - d1[2] * d2[1]);
          A[1] = 0.5 * (d1[2] * d2[0] - d1[0] * d2[2]);
          A[2] = 0.5 * (d1[0] * d2[1] - d1[1] * d2[0]);
          double sg = (A[0] * nout[0] + A[1] * nout[1] + A[2] * nout[2]) < 0 ? -1.0 : 1.0;
          for (int q = 0; q < 4; q++)
            for (int c = 0; c < 3; c++) f[c * ns + nd[q]] -= 0.25 * p * sg * A[c];
        }
    }
  }
  if (st->released && st->release_lambda != 0.0) {
    const double s = lam / st->release_lambda;
    for (ptrdiff_t b = 0; b < st->nbnd; b++) {
      ptrdiff_t n = st->bnd[b];
      f[2 * ns + n] += s * st->frel[2 * ns + n];
    }
  }
}

double mech_internal_boundary_work(const MechState *st) {
  const ptrdiff_t ns = st->ns;
  double w = 0.0;
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    for (int c = 0; c < 3; c++) {
      ptrdiff_t i = c * ns + n;
      double du = st->u[i] - st->u_n[i];
      double f = 0.5 * (st->fext_n[i] + st->fext[i]);
      if (st->bc[n] & (1u << c)) f -= 0.5 * (st->r_n[i] + st->r[i]);  /* support S = -r */
      w += f * du;
    }
  }
  return w;
}

double mech_internal_force_scale(MechState *st) {
  const ptrdiff_t ns = st->ns;
  double ss = 0.0, fe = 0.0;
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    for (int c = 0; c < 3; c++) {
      ptrdiff_t i = c * ns + n;
      if (st->bc[n] & (1u << c)) ss += st->r[i] * st->r[i];
      fe += st->fext[i] * st->fext[i];
    }
  }
  double f = fmax(sqrt(ss), sqrt(fe));
  return fmax(fmax(f, st->fref_max), 1e-300);
}

double mech_internal_initial_damping(const MechState *st) {
  const MechMatK *m = &st->matk[0];
  double E = m->mu * (3 * m->lam + 2 * m->mu) / (m->lam + m->mu);
  double ratio = sqrt((m->lam + 2 * m->mu) / E);  /* c_d / c_bar */
  int n = st->g->nz > st->g->nx ? st->g->nz : st->g->nx;
  return fmin(1.0, 3.14159265358979 / (n * ratio));
}

int mech_internal_eig_nonzero(const MechState *st) {
  for (ptrdiff_t i = 0; i < 6 * st->cs; i++)
    if (st->eig[i] != 0.0) return 1;
  return 0;
}

double mech_internal_eig_changed(const MechState *st) {
  if (!st->eig_used && !mech_internal_eig_nonzero(st)) return 0.0;
  double d = 0.0;
  for (ptrdiff_t i = 0; i < 6 * st->cs; i++) d = fmax(d, fabs(st->eig[i] - st->eig_n[i]));
  return d;
}

void mech_internal_release(MechState *st) {
  const ptrdiff_t ns = st->ns;
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    if (!(st->bc[n] & MECH_BC_DRIVEN)) continue;
    /* the support force S = -r becomes a dead load of the same value; it is an external force
     * of the committed state from now on (for the work trapezoid) */
    st->frel[2 * ns + n] = -st->r_n[2 * ns + n];
    st->fext_n[2 * ns + n] += st->frel[2 * ns + n];
    st->bc[n] &= (uint8_t)~(4u | MECH_BC_DRIVEN);
  }
  st->released = 1;
  st->release_lambda = st->lambda_n;
  st->have_prev_inc = 0;  /* the load path turns: no extrapolation across it */
}

/* ---- dynamic mode ------------------------------------------------------------------- */
/* The discrete energy balance is O(1/n) off for the first n steps after a load starts to
 * change: the trapezoid books no work for a jump of the force while the kinetic energy takes
 * it at once. So no check within 50 steps (of the rule's length) of the start, of the load's
 * on_s and of its off_s; a check from the start alone flagged every step load applied after
 * step 50 as energy growth (balance error = the whole energy), whatever the step. */
static int energy_grace(const MechState *st, double dt) {
  if (st->steps <= 50) return 1;
  const MechLoad *L = &st->p.load;
  const double t = st->time_s, w = 50 * dt;
  return (t >= L->on_s && t < L->on_s + w) || (t >= L->off_s && t < L->off_s + w);
}

int mech_internal_dynamic_run(MechState *st, double t_end, MechSolveInfo *info) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  const MechLoad *L = &st->p.load;
  const double top = L->end_displacement_m;
  MechHexArgs a;
  MechHexSums hs;
  long steps = 0;
  if (st->steps == 0) {  /* start from rest: forces and element limits at t0 */
    for (ptrdiff_t n = 0; n < nn; n++) st->minv[n] = 1.0 / st->mass[n];
    st->eig_used |= mech_internal_eig_nonzero(st);
    mech_hex_args(st, &a, MECH_K_DT);
    a.bv_lin = st->p.bv_lin;  /* limit with the bulk-viscosity factor from the first step */
    a.bv_quad = st->p.bv_quad;
    mech_hex8_forces(&a, &hs);
    st->dt_limit = hs.dt_min;
    st->dt_cell = hs.dt_cell;
    mech_internal_external_forces(st, mech_load_factor(L, st->time_s), st->fext);
    for (ptrdiff_t b = 0; b < st->nbnd; b++)
      for (int c = 0; c < 3; c++) {
        ptrdiff_t i = c * ns + st->bnd[b];
        st->r[i] += st->fext[i];
        st->fext_n[i] = st->fext[i];
        st->r_n[i] = st->r[i];
      }
  }
  MechRelaxArgs ra = {nn, ns, st->minv, st->bc, st->r, NULL, st->v, st->u, st->u_n,
                      1.0, 0.0, 0.0, 0.0, st->rpart};
  while (st->time_s < t_end * (1 - 1e-12)) {
    double lim = st->dt_limit, dt;
    if (st->p.dt_fixed_s > 0) {
      dt = st->p.dt_fixed_s;
      if (dt > lim && !st->p.allow_unstable)
        return mech_fault_dynamic(st, MECH_FAULT_STEP, st->time_s, dt, lim, st->dt_cell,
                                  "fixed step above the element stable limit, refused");
    } else {
      dt = st->p.dt_safety * lim;
      if (st->dt_prev_s > 0) dt = fmin(dt, st->p.dt_growth * st->dt_prev_s);
    }
    if (st->time_s + dt > t_end) dt = t_end - st->time_s;
    /* for reports: the step the rule asks for, not one cut to t_end or still growing */
    const double full = st->p.dt_fixed_s > 0 ? st->p.dt_fixed_s : st->p.dt_safety * lim;
    ra.beta = st->dt_prev_s > 0 ? 0.5 * (st->dt_prev_s + dt) : 0.5 * dt;
    ra.dt_u = dt;
    ra.h_mid = 0.5 * st->dt_prev_s;
    MechRelaxSums rs;
    int rc = mech_relax_update(&ra, &rs);
    st->u_saved = 1;
    /* energy balance at step n (integer-step kinetic energy) */
    st->en.kinetic = rs.ke_mid;
    double lhs = st->en.internal + st->en.hourglass + st->en.kinetic + st->en.viscous;
    double err = fabs(st->en.external - lhs);
    st->energy_scale = fmax(st->energy_scale, fmax(fabs(st->en.external), lhs));
    if (rc != NS_OK || !isfinite(err))
      return mech_fault_dynamic(st, MECH_FAULT_DIVERGED, st->time_s, full, lim, st->dt_cell,
                                "NaN/Inf in the nodal update");
    if (st->energy_scale > 0 && err > st->p.energy_tol * st->energy_scale &&
        !energy_grace(st, full)) {
      char what[160];
      snprintf(what, sizeof what, "energy growth: balance error %.3g J = %.3g of the energy "
               "scale %.3g J (energy_tol %g)", err, err / st->energy_scale, st->energy_scale,
               st->p.energy_tol);
      return mech_fault_dynamic(st, MECH_FAULT_ENERGY, st->time_s, full, lim, st->dt_cell, what);
    }
    st->time_s += dt;
    if (st->time_s >= L->off_s && L->stretch && L->release == MECH_RELEASE_FORCE && !st->released)
      mech_internal_release(st);
    double lam = mech_load_factor(L, st->time_s);
    for (ptrdiff_t b = 0; b < st->nbnd; b++)
      if (st->bc[st->bnd[b]] & MECH_BC_DRIVEN) st->u[2 * ns + st->bnd[b]] = lam * top;
    mech_hex_args(st, &a, MECH_K_STATE | MECH_K_ENERGY | MECH_K_DT);
    a.dt = dt;
    a.bv_lin = st->p.bv_lin;
    a.bv_quad = st->p.bv_quad;
    if (mech_hex8_forces(&a, &hs) != NS_OK)
      return mech_fault_dynamic(st, MECH_FAULT_INVERTED, st->time_s, dt, lim, hs.dt_cell,
                                "inverted element");
    mech_internal_external_forces(st, lam, st->fext);
    for (ptrdiff_t b = 0; b < st->nbnd; b++)
      for (int c = 0; c < 3; c++) st->r[c * ns + st->bnd[b]] += st->fext[c * ns + st->bnd[b]];
    /* commit (the sweep already saved u_n) */
    st->en.internal += hs.w_stress;
    st->en.plastic += hs.w_plastic;
    st->en.viscous += hs.w_visc;
    st->en.hourglass = hs.e_hg;
    st->en.elastic = hs.e_elastic;
    st->en.external += mech_internal_boundary_work(st);
    double *t;
    t = st->sig, st->sig = st->sig_n, st->sig_n = t;
    t = st->ep, st->ep = st->ep_n, st->ep_n = t;
    t = st->q, st->q = st->q_n, st->q_n = t;
    if (st->p.formulation == MECH_FORM_LOG) t = st->be, st->be = st->be_n, st->be_n = t;
    if (st->eig_used) memcpy(st->eig_n, st->eig, 6 * st->cs * sizeof(double));
    for (ptrdiff_t b = 0; b < st->nbnd; b++)
      for (int c = 0; c < 3; c++) {
        ptrdiff_t i = c * ns + st->bnd[b];
        st->fext_n[i] = st->fext[i];
        st->r_n[i] = st->r[i];
      }
    st->lambda_n = lam;
    st->dt_limit = hs.dt_min;
    st->dt_cell = hs.dt_cell;
    st->dt_prev_s = dt;
    st->dt_s = dt;
    st->steps++;
    steps++;
    if (st->p.history_stride > 0 && st->steps % st->p.history_stride == 0)
      mech_internal_history_append(st, st->time_s, (double)st->steps);
  }
  /* hand u_n back consistent with u for later quasi-static use */
  memcpy(st->u_n, st->u, 3 * ns * sizeof(double));
  if (info) {
    info->iterations = steps;
    info->status = NS_OK;
  }
  return NS_OK;
}
