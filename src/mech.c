/* Mechanics module: state, constraints and loads, and the two solution modes on the shared
 * kernels: quasi-static dynamic relaxation (default) and dynamic central difference.
 * Outputs, energies bookkeeping helpers and the stable-step report are in mech_out.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_internal.h"

void mech_params_default(MechParams *p) {
  memset(p, 0, sizeof *p);
  p->mode = MECH_QUASISTATIC;
  p->formulation = MECH_FORM_JAUMANN;
  for (int r = 0; r < MECH_NREGION; r++) mech_material_default(&p->mat[r]);
  p->load.on_s = 2e-3;
  p->load.off_s = 67e-3;
  p->load.release = MECH_RELEASE_FORCE;
  p->hourglass_coef = 0.05;
  p->qs_max_increment = 0.02;
  p->qs_tol_force = 1e-5;
  p->qs_tol_energy = 1e-10;
  p->qs_max_iter = 200000;
  p->qs_mass_safety = 1.1;
  p->eig_tol = 1e-6;
  p->dt_safety = 0.9;
  p->dt_growth = 1.05;
  p->bv_lin = 0.06;
  p->bv_quad = 1.2;
  p->energy_tol = 0.05;
  p->history_stride = 100;
}

double mech_load_factor(const MechLoad *l, double t) {
  if (t < l->on_s) return 0.0;
  if (t < l->off_s) return l->ramp_s > 0 ? fmin(1.0, (t - l->on_s) / l->ramp_s) : 1.0;
  double up = l->ramp_s > 0 ? fmin(1.0, (l->off_s - l->on_s) / l->ramp_s) : 1.0;
  return l->ramp_s > 0 ? up * fmax(0.0, 1.0 - (t - l->off_s) / l->ramp_s) : 0.0;
}

int mech_create(MechState *st, const Grid *g, const MechParams *p, const uint8_t *region) {
  memset(st, 0, sizeof *st);
  st->g = g;
  st->p = *p;
  for (int r = 0; r < MECH_NREGION; r++)
    if (mech_matk_from_material(&st->matk[r], &p->mat[r]) != NS_OK) {
      snprintf(st->errmsg, sizeof st->errmsg, "mech: bad material for region %d", r);
      return NS_ERR_INPUT;
    }
  if (!(p->hourglass_coef >= 0) || !(p->qs_max_increment > 0) || !(p->qs_mass_safety >= 1.0) ||
      !(p->dt_safety > 0 && p->dt_safety <= 1.0) || g->nx < 1 || g->ny < 1 || g->nz < 1) {
    snprintf(st->errmsg, sizeof st->errmsg, "mech: bad numerical parameter");
    return NS_ERR_INPUT;
  }
  st->nnode = g->nnode;
  st->ncell = g->ncell;
  st->ns = ns_pad(st->nnode);
  st->cs = ns_pad(st->ncell);
  const ptrdiff_t n3 = 3 * st->ns, c6 = 6 * st->cs;
  double **node3[] = {&st->u, &st->v, &st->r, &st->rprev, &st->u_n, &st->u_nm1, &st->r_n,
                      &st->fext, &st->fext_n, &st->frel};
  double **cell6[] = {&st->sig, &st->sig_n, &st->eig, &st->eig_n, &st->be, &st->be_n};
  double **cell1[] = {&st->ep, &st->ep_n, &st->q, &st->q_n, &st->rho_cell};
  int ok = 1;
  for (size_t i = 0; i < sizeof node3 / sizeof *node3; i++) ok &= !!(*node3[i] = ns_alloc_double(n3));
  for (size_t i = 0; i < sizeof cell6 / sizeof *cell6; i++) ok &= !!(*cell6[i] = ns_alloc_double(c6));
  for (size_t i = 0; i < sizeof cell1 / sizeof *cell1; i++) ok &= !!(*cell1[i] = ns_alloc_double(st->cs));
  ok &= !!(st->minv = ns_alloc_double(st->ns));
  ok &= !!(st->mass = ns_alloc_double(st->ns));
  ok &= !!(st->diag = ns_alloc_double(st->ns));
  ok &= !!(st->bc = ns_alloc_bytes((size_t)st->ns));
  ok &= !!(st->region = ns_alloc_bytes((size_t)st->cs));
  ok &= !!(st->layer_sums = ns_alloc_double((ptrdiff_t)g->nz * MECH_KSUM));
  ok &= !!(st->rpart = ns_alloc_double(mech_relax_nblocks(st->nnode) * MECH_RSUM));
  if (!ok) {
    mech_destroy(st);
    return NS_ERR_MEMORY;
  }
  if (region) memcpy(st->region, region, (size_t)st->ncell);
  for (ptrdiff_t c = 0; c < st->ncell; c++)
    if (st->region[c] >= MECH_NREGION) {
      snprintf(st->errmsg, sizeof st->errmsg, "mech: region id %d out of range at cell %td",
               st->region[c], c);
      mech_destroy(st);
      return NS_ERR_INPUT;
    }
  st->uniform = 1;  /* identical materials: kernels skip the per-cell lookup */
  for (int r = 1; r < MECH_NREGION; r++)
    if (memcmp(&st->matk[r], &st->matk[0], sizeof(MechMatK))) st->uniform = 0;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {  /* elastic b_e starts at I */
    for (int q = 0; q < 3; q++) st->be_n[q * st->cs + c] = st->be[q * st->cs + c] = 1.0;
    st->rho_cell[c] = st->matk[st->region[c]].rho;
  }
  mech_internal_setup_bc(st);
  mech_internal_physical_mass(st);
  st->damping_c = -1.0;
  return NS_OK;
}

void mech_destroy(MechState *st) {
  void *ptrs[] = {st->u, st->v, st->r, st->rprev, st->u_n, st->u_nm1, st->r_n, st->fext,
                  st->fext_n, st->frel, st->sig, st->sig_n, st->eig, st->eig_n, st->be, st->be_n,
                  st->ep, st->ep_n, st->q, st->q_n, st->rho_cell, st->minv, st->mass, st->diag,
                  st->bc, st->region, st->layer_sums, st->rpart, st->bnd};
  for (size_t i = 0; i < sizeof ptrs / sizeof *ptrs; i++) ns_free(ptrs[i]);
  mech_internal_history_free(&st->hist);
  memset(st, 0, sizeof *st);
}

void mech_hex_args(const MechState *st, MechHexArgs *a, int flags) {
  const Grid *g = st->g;
  memset(a, 0, sizeof *a);
  a->nx = g->nx, a->ny = g->ny, a->nz = g->nz;
  a->hx = g->hx, a->hy = g->hy, a->hz = g->hz;
  a->ns = st->ns, a->cs = st->cs;
  a->u = st->u, a->u_n = st->u_n, a->sig_n = st->sig_n, a->ep_n = st->ep_n;
  a->eig = st->eig_used ? st->eig : NULL;
  a->eig_n = st->eig_used ? st->eig_n : NULL;
  a->be_n = st->be_n;
  a->q_n = st->q_n;
  a->rho_cell = st->rho_cell;
  a->region = st->uniform ? NULL : st->region;
  a->mat = st->matk;
  a->hg_kappa = st->p.hourglass_coef;
  a->formulation = st->p.formulation;
  a->flags = flags;
  a->r = st->r;
  a->sig = st->sig, a->ep = st->ep, a->be = st->be, a->q = st->q;
  a->layer_sums = st->layer_sums;
}

/* Residual r = f_ext - f_int at the current u and load factor lam. */
static int residual(MechState *st, double lam, int flags, double dt, MechHexSums *hs) {
  MechHexArgs a;
  mech_hex_args(st, &a, flags);
  if (st->p.mode == MECH_DYNAMIC) {
    a.dt = dt;
    a.bv_lin = st->p.bv_lin;
    a.bv_quad = st->p.bv_quad;
  }
  int rc = mech_hex8_forces(&a, hs);
  mech_internal_external_forces(st, lam, st->fext);
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    for (int c = 0; c < 3; c++) st->r[c * st->ns + n] += st->fext[c * st->ns + n];
  }
  return rc;
}

static void swap(double **a, double **b) {
  double *t = *a;
  *a = *b;
  *b = t;
}

/* Book the energies of the step from the committed to the current state and commit it. */
static void commit(MechState *st, const MechHexSums *hs, double lam) {
  st->en.internal += hs->w_stress;
  st->en.plastic += hs->w_plastic;
  st->en.viscous += hs->w_visc;
  st->en.hourglass = hs->e_hg;
  st->en.elastic = hs->e_elastic;
  st->en.external += mech_internal_boundary_work(st);
  const ptrdiff_t n3 = 3 * st->ns;
  if (st->p.mode == MECH_QUASISTATIC) memcpy(st->u_nm1, st->u_n, n3 * sizeof(double));
  if (st->p.mode == MECH_QUASISTATIC || !st->u_saved) memcpy(st->u_n, st->u, n3 * sizeof(double));
  swap(&st->sig, &st->sig_n);
  swap(&st->ep, &st->ep_n);
  swap(&st->q, &st->q_n);
  if (st->p.formulation == MECH_FORM_LOG) swap(&st->be, &st->be_n);
  if (st->eig_used) memcpy(st->eig_n, st->eig, 6 * st->cs * sizeof(double));
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    for (int c = 0; c < 3; c++) {
      st->fext_n[c * st->ns + n] = st->fext[c * st->ns + n];
      st->r_n[c * st->ns + n] = st->r[c * st->ns + n];
    }
  }
  st->lambda_n = lam;
}

int mech_evaluate(MechState *st, int do_commit) {
  MechHexSums hs;
  st->eig_used |= mech_internal_eig_nonzero(st);
  int rc = residual(st, st->lambda_n, MECH_K_STATE | MECH_K_ENERGY | MECH_K_DT, 0.0, &hs);
  if (do_commit) commit(st, &hs, st->lambda_n);
  return rc;
}

/* ---- quasi-static: dynamic relaxation ------------------------------------------------ *
 * Underwood (1983, "Dynamic relaxation", in Belytschko & Hughes eds., Computational Methods for
 * Transient Analysis, ch. 5) with Papadrakakis' (1981) damped central difference:
 * - fictitious masses m_i = safety * (dt^2/4) sum_j |K_ij| (Gershgorin, dt = 1) from the current
 *   element stiffness, recomputed at every increment: every node is stable at the pseudo step
 *   whatever its element size (a 3 nm cell just gets a heavy node), no global step limit;
 * - adaptive viscous damping c = 2 sqrt(v^T K v / v^T M v), the Rayleigh quotient of the current
 *   velocity, i.e. critical damping of the slowest mode still ringing. We prefer it to kinetic
 *   damping (velocity reset at kinetic-energy peaks): it needs no backtracking of u (which would
 *   fight the prescribed-displacement increments), costs one reduction per sweep, and adapts by
 *   itself when plasticity or the load changes the spectrum; measured here it needs ~8 % more
 *   sweeps than the best fixed damping found by hand;
 * - converged when ||r_free|| <= tol_f * max(reaction/applied force norm, largest of the history)
 *   and KE <= tol_e * max(internal energy, peak KE of the increment);
 * - each increment restarts from the committed state (u_n, sigma_n, ep_n) so relaxation iterates
 *   never commit plastic flow; the warm start extrapolates the previous increment. */
static void set_masses(MechState *st) {
  MechHexArgs a;
  mech_hex_args(st, &a, 0);
  mech_hex8_gershgorin(&a, st->diag);
  const double s = st->p.qs_mass_safety * 0.25;  /* m_i = safety dt^2/4 sum_j |K_ij|, dt = 1 */
  for (ptrdiff_t n = 0; n < st->nnode; n++) st->minv[n] = 1.0 / (s * st->diag[n] + 1e-300);
}

static int solve_increment(MechState *st, double lam, double t_s, long *iters) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  const double lam0 = st->lambda_n;
  const double top = st->p.load.stretch && !st->released ? st->p.load.end_displacement_m : 0.0;
  /* warm start: extrapolate the last increment's displacement change */
  double sx = 0.0;
  if (st->have_prev_inc && lam != lam0 && (lam0 - st->lambda_prev) * (lam - lam0) > 0)
    sx = (lam - lam0) / (lam0 - st->lambda_prev);
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < nn; n++) {
      ptrdiff_t i = c * ns + n;
      st->u[i] = st->u_n[i] + sx * (st->u_n[i] - st->u_nm1[i]);
      st->v[i] = 0.0;
      st->rprev[i] = 0.0;
    }
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    for (int c = 0; c < 3; c++)
      if (st->bc[n] & (1u << c)) st->u[c * ns + n] = st->u_n[c * ns + n];
    if (st->bc[n] & MECH_BC_DRIVEN) st->u[2 * ns + n] = lam * top;
  }
  double safety0 = st->p.qs_mass_safety;
  int retries = 0;
  set_masses(st);
  if (st->damping_c < 0) st->damping_c = mech_internal_initial_damping(st);
  double c = st->damping_c, res = INFINITY, r0 = 0.0, kepeak = 0.0;
  long it;
  MechHexSums hs;
  MechRelaxArgs ra = {nn, ns, st->minv, st->bc, st->r, st->rprev, st->v, st->u, NULL,
                      0, 0, 1.0, 0.0, st->rpart};
  for (it = 1; it <= st->p.qs_max_iter; it++) {
    int rc = residual(st, lam, 0, 0.0, &hs);
    double fref = mech_internal_force_scale(st);
    double eref = st->en.internal + st->en.hourglass + fabs(mech_internal_boundary_work(st));
    ra.alpha = (2.0 - c) / (2.0 + c);
    ra.beta = 2.0 / (2.0 + c);
    MechRelaxSums rs;
    rc |= mech_relax_update(&ra, &rs);
    if (it == 1) r0 = sqrt(rs.rr);  /* no load, no reaction (pure eigenstrain): relative drop */
    kepeak = fmax(kepeak, rs.ke);   /* and the KE test relative to the transient's own peak */
    eref = fmax(eref, kepeak);
    res = sqrt(rs.rr) / fmax(fref, r0);
    if (rc != NS_OK || !isfinite(res)) {
      if (++retries > 3) {
        snprintf(st->errmsg, sizeof st->errmsg,
                 "mech: relaxation diverged at t=%g s, load %g (residual %g) after %d mass "
                 "increases", t_s, lam, res, retries - 1);
        st->p.qs_mass_safety = safety0;
        return NS_ERR_NUMERIC;
      }
      st->p.qs_mass_safety *= 2.0;  /* Underwood: restart with stiffer-bounded masses */
      memcpy(st->u, st->u_n, 3 * ns * sizeof(double));
      for (ptrdiff_t b = 0; b < st->nbnd; b++)
        if (st->bc[st->bnd[b]] & MECH_BC_DRIVEN) st->u[2 * ns + st->bnd[b]] = lam * top;
      memset(st->v, 0, 3 * ns * sizeof(double));
      memset(st->rprev, 0, 3 * ns * sizeof(double));
      set_masses(st);
      it = 0;
      continue;
    }
    if (rs.mvv > 0) {  /* Rayleigh quotient of the velocity: critical damping of that mode */
      double w2 = -rs.vdr / rs.mvv;
      if (w2 > 0) c = fmin(2.0 * sqrt(w2), 1.9);
    }
    if (res <= st->p.qs_tol_force && rs.ke <= st->p.qs_tol_energy * fmax(eref, 1e-300)) break;
  }
  st->p.qs_mass_safety = safety0;
  st->damping_c = c;
  *iters = it > st->p.qs_max_iter ? st->p.qs_max_iter : it;
  st->last_residual = res;
  if (it > st->p.qs_max_iter) {
    snprintf(st->errmsg, sizeof st->errmsg,
             "mech: no convergence in %d sweeps at t=%g s, load %g (residual %g)",
             st->p.qs_max_iter, t_s, lam, res);
    return NS_ERR_NUMERIC;
  }
  int rc = residual(st, lam, MECH_K_STATE | MECH_K_ENERGY, 0.0, &hs);
  if (rc != NS_OK) {
    snprintf(st->errmsg, sizeof st->errmsg, "mech: inverted element at t=%g s", t_s);
    return rc;
  }
  st->lambda_prev = lam0;
  st->have_prev_inc = 1;
  commit(st, &hs, lam);
  return NS_OK;
}

int mech_solve_static(MechState *st, double lam, double t_s, MechSolveInfo *info) {
  MechSolveInfo loc = {0};
  double lam0 = st->lambda_n, t0 = st->time_s;
  st->eig_used |= mech_internal_eig_nonzero(st);
  int ninc = (int)ceil(fabs(lam - lam0) / st->p.qs_max_increment - 1e-9);
  if (ninc < 1) ninc = 1;
  int rc = NS_OK;
  for (int k = 1; k <= ninc && rc == NS_OK; k++) {
    double lk = lam0 + (lam - lam0) * k / ninc, tk = t0 + (t_s - t0) * k / ninc;
    long its = 0;
    rc = solve_increment(st, lk, tk, &its);
    loc.iterations += its;
    if (its > loc.max_iter_increment) loc.max_iter_increment = its;
    loc.increments++;
    if (rc == NS_OK) mech_internal_history_append(st, tk, (double)its);
  }
  loc.status = rc;
  loc.residual = st->last_residual;
  if (info) *info = loc;
  return rc;
}

static void add_info(MechSolveInfo *a, const MechSolveInfo *b) {
  a->iterations += b->iterations;
  a->increments += b->increments;
  if (b->max_iter_increment > a->max_iter_increment) a->max_iter_increment = b->max_iter_increment;
  a->residual = b->residual;
  a->status = b->status;
}

int mech_advance(MechState *st, double t_s, MechSolveInfo *info) {
  MechSolveInfo tot = {0};
  int rc = NS_OK;
  if (st->p.mode == MECH_DYNAMIC) {
    rc = mech_internal_dynamic_run(st, t_s, &tot);
    if (info) *info = tot;
    return rc;
  }
  const MechLoad *L = &st->p.load;
  double bps[5] = {L->on_s, L->on_s + L->ramp_s, L->off_s, L->off_s + L->ramp_s, t_s};
  for (int i = 1; i < 5; i++)  /* history breakpoints in time order */
    for (int j = i; j > 0 && bps[j] < bps[j - 1]; j--) {
      double t = bps[j];
      bps[j] = bps[j - 1];
      bps[j - 1] = t;
    }
  int moved = 0;
  for (int b = 0; b < 5 && rc == NS_OK; b++) {
    double tb = bps[b];
    if (tb <= st->time_s || tb > t_s) continue;
    if (tb >= L->off_s && L->stretch && L->release == MECH_RELEASE_FORCE && !st->released)
      mech_internal_release(st);
    double lam = mech_load_factor(L, tb);
    if (!(L->pressure_Pa != 0 || L->stretch || st->released)) st->lambda_n = lam;  /* no load */
    if (lam != st->lambda_n) {
      MechSolveInfo si;
      rc = mech_solve_static(st, lam, tb, &si);
      add_info(&tot, &si);
      moved = 1;
    }
    st->time_s = tb;
  }
  if (rc == NS_OK && mech_internal_eig_changed(st) > st->p.eig_tol) {
    MechSolveInfo si;  /* piezo drive changed: re-solve at the same load */
    rc = mech_solve_static(st, st->lambda_n, t_s, &si);
    add_info(&tot, &si);
    moved = 1;
  }
  if (rc == NS_OK) st->time_s = t_s;
  tot.asleep = !moved;
  tot.status = rc;
  if (info) *info = tot;
  return rc;
}
