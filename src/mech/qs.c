/* Mechanics module: state, constraints and loads, and the two solution modes on the shared
 * kernels: quasi-static dynamic relaxation (default) and dynamic central difference.
 * Outputs, energies bookkeeping helpers and the stable-step report are in mech_out.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"

void mech_params_default(MechParams *p) {
  memset(p, 0, sizeof *p);
  p->mode = MECH_QUASISTATIC;
  p->formulation = MECH_FORM_JAUMANN;
  for (int r = 0; r < NS_NREGION; r++) mech_material_default(&p->mat[r]);
  p->load.on_s = 2e-3;
  p->load.off_s = 67e-3;
  p->load.release = MECH_RELEASE_FORCE;
  p->hourglass_coef = 0.05;
  p->qs_max_increment = 0.02;
  p->qs_tol_force = 1e-5;  /* scenes: 1e-4 (src/scene_keys.c); the unit tests keep 1e-5 */
  p->qs_tol_energy = 1e-10;
  p->qs_max_iter = 200000;
  p->qs_mass_safety = 1.1;
  p->eig_tol = 1e-6;
  p->qs_solver = MECH_QS_CG;  /* FAS is opt-in: it does not beat relaxation yet (mech_mg.c) */
  p->qs_elastic_increment = 1.0;
  p->qs_elastic_strain = 0.02;
  p->qs_cg_coarse = 1;
  p->mg_pre = 8;
  p->mg_post = 8;
  p->mg_coarse_iter = 400;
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
  for (int r = 0; r < NS_NREGION; r++)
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
                      &st->fext, &st->fext_n, &st->frel, &st->cg_rold, &st->pz_f, &st->pz_fs};
  double **cell6[] = {&st->sig, &st->sig_n, &st->eig, &st->eig_n, &st->be, &st->be_n,
                      &st->deig_prev};
  double **cell1[] = {&st->ep, &st->ep_n, &st->q, &st->q_n, &st->rho_cell};
  int ok = 1;
  for (size_t i = 0; i < sizeof node3 / sizeof *node3; i++) ok &= !!(*node3[i] = ns_alloc_double(n3));
  for (size_t i = 0; i < sizeof cell6 / sizeof *cell6; i++) ok &= !!(*cell6[i] = ns_alloc_double(c6));
  for (size_t i = 0; i < sizeof cell1 / sizeof *cell1; i++) ok &= !!(*cell1[i] = ns_alloc_double(st->cs));
  ok &= !!(st->minv = ns_alloc_double(st->ns));
  ok &= !!(st->mass = ns_alloc_double(st->ns));
  ok &= !!(st->diag = ns_alloc_double(st->ns));
  ok &= !!(st->cg_coarse = ns_alloc_double(mech_internal_cg_coarse_size(g)));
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
    if (st->region[c] >= NS_NREGION) {
      snprintf(st->errmsg, sizeof st->errmsg, "mech: region id %d out of range at cell %td",
               st->region[c], c);
      mech_destroy(st);
      return NS_ERR_INPUT;
    }
  st->uniform = 1;  /* identical materials: kernels skip the per-cell lookup */
  for (int r = 1; r < NS_NREGION; r++)
    if (memcmp(&st->matk[r], &st->matk[0], sizeof(MechMatK))) st->uniform = 0;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {  /* elastic b_e starts at I */
    for (int q = 0; q < 3; q++) st->be_n[q * st->cs + c] = st->be[q * st->cs + c] = 1.0;
    st->rho_cell[c] = st->matk[st->region[c]].rho;
  }
  mech_internal_setup_bc(st);
  mech_internal_physical_mass(st);
  st->damping_c = -1.0;
  st->fault_cell = st->fault_node = -1;
  return NS_OK;
}

void mech_destroy(MechState *st) {
  void *ptrs[] = {st->u, st->v, st->r, st->rprev, st->u_n, st->u_nm1, st->r_n, st->fext,
                  st->fext_n, st->frel, st->cg_rold, st->pz_f, st->pz_fs, st->sig, st->sig_n, st->eig, st->eig_n, st->be, st->be_n,
                  st->deig_prev, st->ep, st->ep_n, st->q, st->q_n, st->rho_cell, st->minv, st->mass, st->diag,
                  st->bc, st->region, st->layer_sums, st->rpart, st->bnd, st->cg_coarse};
  for (size_t i = 0; i < sizeof ptrs / sizeof *ptrs; i++) ns_free(ptrs[i]);
  mech_internal_history_free(&st->hist);
  mech_mg_free(st);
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
  a->flags = flags | st->extra_flags;
  a->r = st->r;
  a->sig = st->sig, a->ep = st->ep, a->be = st->be, a->q = st->q;
  a->layer_sums = st->layer_sums;
}

/* Residual r = f_ext - f_int at the current u and load factor lam. */
int mech_internal_residual(MechState *st, double lam, int flags, double dt, MechHexSums *hs) {
  MechHexArgs a;
  mech_hex_args(st, &a, flags);
  if (st->p.mode == MECH_DYNAMIC) {
    a.dt = dt;
    a.bv_lin = st->p.bv_lin;
    a.bv_quad = st->p.bv_quad;
  }
  int rc = mech_hex8_forces(&a, hs);
  st->evaluations++;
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
  if (st->eig_used) {
    for (ptrdiff_t i = 0; i < 6 * st->cs; i++) st->deig_prev[i] = st->eig[i] - st->eig_n[i];
    memcpy(st->eig_n, st->eig, 6 * st->cs * sizeof(double));
  }
  st->prev_eig_only = lam == st->lambda_n;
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
  int rc = mech_internal_residual(st, st->lambda_n, MECH_K_STATE | MECH_K_ENERGY | MECH_K_DT, 0.0, &hs);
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

/* u += scale * e_c (X_c + base_c) on the free components: a homogeneous stretch e of the
 * configuration X + base about the origin (fixed in x, y; the z = 0 face is held). */
static void add_homogeneous(MechState *st, const double e[3], const double *base, double scale) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns, nx1 = g->nx + 1, ny1 = g->ny + 1;
  for (ptrdiff_t n = 0; n < st->nnode; n++) {
    const int i = (int)(n % nx1), j = (int)((n / nx1) % ny1), k = (int)(n / (nx1 * ny1));
    const double X[3] = {g->xn[i] - g->xn[0], g->yn[j] - g->yn[0], g->zn[k] - g->zn[0]};
    for (int c = 0; c < 3; c++)
      if (!(st->bc[n] & (1u << c))) st->u[c * ns + n] += scale * e[c] * (X[c] + base[c * ns + n]);
  }
}

/* Homogeneous (affine) response of a uniform block to a load-factor change dl, added to u:
 * axial stretch e = dl top / L (L the current length) with the lateral contraction
 * (1 + e)^-nu - 1, or lateral pressure p: e_xx = e_yy = -(1 - nu) p / E, e_zz = 2 nu p / E;
 * volume-averaged E and nu. Exact for one material, a predictor that leaves only the
 * heterogeneity to the solver. */
static void affine_predictor(MechState *st, double dl) {
  const Grid *g = st->g;
  double E = 0, nu = 0, V = 0;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {
    int i, j, k;
    grid_cell_ijk(g, c, &i, &j, &k);
    const double v = g->hx[i] * g->hy[j] * g->hz[k];
    const MechMatK *m = &st->matk[st->region[c]];
    E += v * m->mu * (3 * m->lam + 2 * m->mu) / (m->lam + m->mu);
    nu += v * 0.5 * m->lam / (m->lam + m->mu);
    V += v;
  }
  E /= V, nu /= V;
  const double L = g->zn[g->nz] - g->zn[0] + st->lambda_n * st->p.load.end_displacement_m;
  double ex = 0, ez = 0;
  if (st->p.load.stretch) {
    ez = dl * st->p.load.end_displacement_m / L;
    ex = pow(1.0 + ez, -nu) - 1.0;
  } else if (st->p.load.pressure_Pa != 0.0) {
    const double pr = dl * st->p.load.pressure_Pa;
    ex = -(1 - nu) * pr / E, ez = 2 * nu * pr / E;
  }
  const double e[3] = {ex, ex, ez};
  add_homogeneous(st, e, st->u_n, 1.0);
}

/* The last increment's stretch of the bounding box per axis, e_c = mean over the far face
 * (x = Lx, y = Ly, z = Lz) of (u_n - u_nm1)_c over the face's position at u_nm1. */
static void last_stretch(const MechState *st, double e[3]) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns, nx1 = g->nx + 1, ny1 = g->ny + 1;
  const double ext[3] = {g->xn[g->nx] - g->xn[0], g->yn[g->ny] - g->yn[0],
                         g->zn[g->nz] - g->zn[0]};
  double du[3] = {0, 0, 0}, ub[3] = {0, 0, 0}, cnt[3] = {0, 0, 0};
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    const ptrdiff_t n = st->bnd[b];
    const int far[3] = {(int)(n % nx1) == g->nx, (int)((n / nx1) % ny1) == g->ny,
                        (int)(n / (nx1 * ny1)) == g->nz};
    for (int c = 0; c < 3; c++)
      if (far[c]) {
        du[c] += st->u_n[c * ns + n] - st->u_nm1[c * ns + n];
        ub[c] += st->u_nm1[c * ns + n];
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
static void extrapolate_predictor(MechState *st, double lam, double lam0, double sx) {
  const ptrdiff_t n3 = 3 * st->ns;
  double ep[3], en[3], s = sx;
  last_stretch(st, ep);
  if (st->p.load.stretch && !st->released && fabs(ep[2]) > 1e-14) {
    const Grid *g = st->g;
    const double top = st->p.load.end_displacement_m;
    const double ez = (lam - lam0) * top / (g->zn[g->nz] - g->zn[0] + lam0 * top);
    s = log1p(ez) / log1p(ep[2]);
  }
  for (int c = 0; c < 3; c++) en[c] = expm1(s * log1p(ep[c]));
  for (ptrdiff_t i = 0; i < n3; i++) st->u[i] = st->u_n[i] + sx * (st->u_n[i] - st->u_nm1[i]);
  add_homogeneous(st, ep, st->u_nm1, -sx);
  add_homogeneous(st, en, st->u_n, 1.0);
}

/* A re-solve at a fixed load after a re-solve at the same load (piezo drive): the response is
 * linear in the eigenstrain change to first order, so scale the last increment's displacement
 * change by the projection of this eigenstrain change on the last one. During an action
 * potential successive changes are nearly parallel (the fibre depolarises as a whole), and the
 * solver starts close to the answer. The residual at the committed state is kept as the
 * reference of the relative test, so the answer meets the same tolerance as without it. */
/* Elastic re-solves (the default) can skip the evaluation at the committed state: at u = u_n
 * the elastic trial stress is sigma_n - C : de exactly (no rotation, no strain increment, no
 * return mapping), so the residual there is linear in the eigenstrain change, and the CG's
 * start residual r_s at u_n + a D (D = u_n - u_nm1) gives it as r_s + a K D (mech_cg.c). K D is
 * carried from one re-solve to the next without evaluations: K D_new = (r_s - r_final) + a K D
 * (pz_f), exact up to the tangent's drift and the leftovers r_final (~tol each). Only the norm
 * is used, as the reference of the relative test, and the estimate drifts (measured on
 * scenes/default.ini: 2e-4 of the norm per re-solve, 0.75 % after 30), which in an unloaded
 * scene, where this norm is the reference, moved the axial displacement by 0.9 % (the
 * tolerance-level noise of the slowest mode; perf/PIEZO_RESOLVE.md). So the estimate is used
 * only where the reaction is the reference: the last re-solve's norm below half the force
 * scale (and the CG evaluates u_n after all if the estimate comes within 0.9 of it), and the
 * answers are those of the evaluated norm bit for bit. A chain of PZ_CHAIN re-solves or a
 * product of the scales |a| above PZ_AMP (the recursion multiplies the old force's error by a)
 * evaluates u_n as before and restarts it from the exact force. */
#define PZ_CHAIN 50
#define PZ_AMP 2.0
static void eig_predictor(MechState *st, double lam, int elastic) {
  const ptrdiff_t n6 = 6 * st->cs, n3 = 3 * st->ns;
  double num = 0.0, den = 0.0;
  for (ptrdiff_t i = 0; i < n6; i++) {
    num += (st->eig[i] - st->eig_n[i]) * st->deig_prev[i];
    den += st->deig_prev[i] * st->deig_prev[i];
  }
  if (!(den > 0)) return;
  const double a = num / den;
  if (elastic && st->pz_fok > 0 && st->pz_fok < PZ_CHAIN && st->pz_amp * fabs(a) <= PZ_AMP &&
      st->pz_hint_prev < 0.5 * mech_internal_force_scale(st)) {
    st->pz_mode = PZ_LINEAR;
    st->pz_a = a;
    st->pz_amp *= fabs(a);
  } else {
    MechHexSums hs;
    if (mech_internal_residual(st, lam, 0, 0.0, &hs) != NS_OK) return;
    st->cg_r0_hint = sqrt(mech_internal_dot_free(st, st->r, st->r));
    if (elastic) {
      memcpy(st->pz_fs, st->r, n3 * sizeof(double));
      st->pz_mode = PZ_SET;
      st->pz_fok = 0;  /* a fresh chain */
      st->pz_amp = 1.0;
    }
  }
  for (ptrdiff_t i = 0; i < n3; i++) st->u[i] = st->u_n[i] + a * (st->u_n[i] - st->u_nm1[i]);
}

/* keep_u: start from st->u as prepared by the caller (predictor) instead of extrapolating;
 * trial: converge and evaluate the state (st->sig, st->ep) but do not commit. */

/* A converged increment: evaluate the state and commit it (a trial solve only evaluates). */
static int finish_increment(MechState *st, double lam, double lam0, int trial, double t_s) {
  MechHexSums hs;
  int rc = NS_OK;
  if (st->cg_state_ok) /* the CG's confirming evaluation at this u stored it (mech_cg.c) */
    hs = st->cg_hs;
  else
    rc = mech_internal_residual(st, lam, MECH_K_STATE | MECH_K_ENERGY, 0.0, &hs);
  st->cg_state_ok = 0;
  if (rc != NS_OK) {
    ptrdiff_t cell;
    double J = mech_min_jacobian(st, &cell);
    return mech_fault_qs_inverted(st, t_s, lam0, lam, cell, J, 0);
  }
  if (trial) return NS_OK;
  st->lambda_prev = lam0;
  st->have_prev_inc = 1;
  commit(st, &hs, lam);
  return NS_OK;
}

/* Back to the committed displacement, at rest, with the driven end at the increment's load. */
static void restart_increment(MechState *st, double lam, double top) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < nn; n++) {
      ptrdiff_t i = c * ns + n;
      st->u[i] = st->u_n[i];
      st->v[i] = 0.0;
      st->rprev[i] = 0.0;
    }
  for (ptrdiff_t b = 0; b < st->nbnd; b++)
    if (st->bc[st->bnd[b]] & MECH_BC_DRIVEN) st->u[2 * ns + st->bnd[b]] = lam * top;
}

static int solve_increment_inner(MechState *st, double lam, double t_s, long *iters,
                                 long *cycles, int keep_u, int trial) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  const double lam0 = st->lambda_n;
  const double top = st->p.load.stretch && !st->released ? st->p.load.end_displacement_m : 0.0;
  /* warm start: extrapolate the last increment's displacement change */
  double sx = 0.0;
  int affine = 0;
  if (st->have_prev_inc && lam != lam0 && (lam0 - st->lambda_prev) * (lam - lam0) > 0)
    sx = (lam - lam0) / (lam0 - st->lambda_prev);
  else if (trial && lam != lam0 && st->lambda_prev != lam0 && st->lambda_n != 0.0)
    sx = (lam - lam0) / (lam0 - st->lambda_prev);  /* elastic trial: reversal is linear too */
  if (sx == 0.0 && lam != lam0 && !st->released)
    affine = 1;  /* first load step (maybe after piezo re-solves): the block's homogeneous
                    solution as predictor */
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < nn; n++) {
      ptrdiff_t i = c * ns + n;
      if (!keep_u) st->u[i] = st->u_n[i];
      st->v[i] = 0.0;
      st->rprev[i] = 0.0;
    }
  if (sx != 0.0 && !keep_u) extrapolate_predictor(st, lam, lam0, sx);
  if (affine && !keep_u) affine_predictor(st, lam - lam0);
  st->cg_r0_hint = 0.0;
  st->extra_flags = lam == lam0 && st->p.eig_elastic ? MECH_K_ELASTIC : 0;
  const int piezo_el = !keep_u && lam == lam0 && st->eig_used && (st->extra_flags & MECH_K_ELASTIC);
  st->pz_mode = piezo_el ? PZ_COPY : PZ_NONE;  /* u = u_n unless the predictor moves it */
  if (!piezo_el) st->pz_fok = 0;
  if (!keep_u && lam == lam0 && st->prev_eig_only && st->eig_used)
    eig_predictor(st, lam, piezo_el);
  for (ptrdiff_t b = 0; b < st->nbnd; b++) {
    ptrdiff_t n = st->bnd[b];
    for (int c = 0; c < 3; c++)
      if (st->bc[n] & (1u << c)) st->u[c * ns + n] = st->u_n[c * ns + n];
    if (st->bc[n] & MECH_BC_DRIVEN) st->u[2 * ns + n] = lam * top;
  }
  *cycles = 0;
  char first[200] = ""; /* what a failed CG or FAS attempt ran into, for the final message */
  if (st->p.qs_solver == MECH_QS_CG) {
    long evals = 0;
    double res = INFINITY;
    /* an elastic re-solve on the stiffness of the last one keeps its masses with its coarse
     * level (mech_cg.c): the Gershgorin pass costs more than a force evaluation */
    if (!((st->extra_flags & MECH_K_ELASTIC) && st->cg_coarse_ok)) set_masses(st);
    int rc = mech_cg_solve(st, lam, t_s, &evals, &res);
    *iters = evals;
    if (rc == NS_OK) {
      st->last_residual = res;
      return finish_increment(st, lam, lam0, trial, t_s);
    }
    snprintf(first, sizeof first, "%.190s", st->errmsg);
    restart_increment(st, lam, top); /* CG failed: plain relaxation from the committed state */
  }
  if (st->p.qs_solver == MECH_QS_FAS) {
    long fine = 0;
    int rc = mech_mg_solve(st, lam, t_s, &fine, cycles);
    *iters = fine;
    if (rc == NS_OK) return finish_increment(st, lam, lam0, trial, t_s);
    snprintf(first, sizeof first, "%.190s", st->errmsg);
    restart_increment(st, lam, top); /* FAS failed: plain relaxation from the committed state */
  }
  long it_fas = *iters;  /* sweeps spent by a failed CG or FAS attempt */
  double safety0 = st->p.qs_mass_safety;
  int retries = 0;
  set_masses(st);
  if (st->damping_c < 0) st->damping_c = mech_internal_initial_damping(st);
  double c = st->damping_c, res = INFINITY, r0 = 0.0, kepeak = 0.0, jbad = 1.0;
  ptrdiff_t cbad = -1; /* the inverted cell of the last failed evaluation, if that was it */
  long it;
  MechHexSums hs;
  MechRelaxArgs ra = {nn, ns, st->minv, st->bc, st->r, st->rprev, st->v, st->u, NULL,
                      0, 0, 1.0, 0.0, st->rpart};
  for (it = 1; it <= st->p.qs_max_iter; it++) {
    int rc = mech_internal_residual(st, lam, 0, 0.0, &hs);
    if (rc != NS_OK) jbad = mech_min_jacobian(st, &cbad); /* before the update moves u */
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
        st->p.qs_mass_safety = safety0;
        st->last_residual = res;
        return cbad >= 0 && !(jbad > 0)
                   ? mech_fault_qs_inverted(st, t_s, lam0, lam, cbad, jbad, retries - 1)
                   : mech_fault_qs_diverged(st, t_s, lam0, lam, retries - 1);
      }
      cbad = -1;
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
  *iters = it_fas + (it > st->p.qs_max_iter ? st->p.qs_max_iter : it);
  st->last_residual = res;
  if (it > st->p.qs_max_iter)
    return mech_fault_qs_noconv(st, t_s, lam0, lam, res, st->p.qs_max_iter, first);
  return finish_increment(st, lam, lam0, trial, t_s);
}

/* The increment and the piezo force bookkeeping (eig_predictor): a committed elastic re-solve
 * leaves pz_f = K (u_n - u_nm1) = its start force at the old u_n minus its converged residual
 * (still in st->r); anything else ends the chain. */
static int solve_increment(MechState *st, double lam, double t_s, long *iters, long *cycles,
                           int keep_u, int trial) {
  int rc = solve_increment_inner(st, lam, t_s, iters, cycles, keep_u, trial);
  if (st->pz_mode != PZ_NONE && rc == NS_OK && !trial && st->p.qs_solver == MECH_QS_CG) {
    for (ptrdiff_t i = 0; i < 3 * st->ns; i++) st->pz_f[i] = st->pz_fs[i] - st->r[i];
    st->pz_fok = st->pz_mode == PZ_LINEAR ? st->pz_fok + 1 : 1;  /* else exact: a new chain */
    if (st->pz_mode != PZ_LINEAR) st->pz_amp = 1.0;
  } else {
    st->pz_fok = 0;
  }
  st->pz_mode = PZ_NONE;
  return rc;
}

/* Fraction t in [0, 1] of the step from the committed stress sig_n to the (elastic trial)
 * stress sig at which the first cell reaches its yield stress, the path taken as linear:
 * vm^2(s_n + t (s - s_n)) is a convex quadratic in t, its root found in closed form. */
static double first_yield_fraction(const MechState *st) {
  const ptrdiff_t cs = st->cs;
  double tmin = 1.0;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {
    const double sy = mech_hardening_sy(&st->matk[st->region[c]], st->ep_n[c]);
    if (!isfinite(sy)) continue;
    double s0[6], s1[6], sh[6];
    for (int q = 0; q < 6; q++) {
      s0[q] = st->sig_n[q * cs + c];
      s1[q] = st->sig[q * cs + c];
      sh[q] = 0.5 * (s0[q] + s1[q]);
    }
    const double q0 = mech_von_mises(s0), q1 = mech_von_mises(s1), qh = mech_von_mises(sh);
    const double f0 = q0 * q0, f1 = q1 * q1, fh = qh * qh, y2 = sy * sy;
    if (f1 <= y2) continue;
    const double a = fmax(2 * f1 + 2 * f0 - 4 * fh, 0.0), b = 4 * fh - 3 * f0 - f1, g = y2 - f0;
    /* at or past yield already (a piezo re-solve is elastic about a plastic state, so a cell
     * may sit slightly outside): it yields now if the path loads it, not if it unloads */
    if (f0 >= y2) {
      if (b < 0) continue;
      return 0.0;
    }
    const double den = b + sqrt(fmax(b * b + 4 * a * g, 0.0));
    const double t = den > 0 ? 2 * g / den : 1.0;
    if (t < tmin) tmin = t;
  }
  return fmax(tmin, 0.0);
}

/* Largest change of a displacement-gradient entry over the cells between u_n and u (edge
 * differences along the three axes of each node). */
static double max_strain_change(const MechState *st) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns, nx1 = g->nx + 1, ny1 = g->ny + 1;
  double m = 0.0;
  for (int k = 0; k <= g->nz; k++)
    for (int j = 0; j <= g->ny; j++)
      for (int i = 0; i <= g->nx; i++) {
        const ptrdiff_t n = grid_node_index(g->nx, g->ny, i, j, k);
        const ptrdiff_t nb[3] = {i < g->nx ? n + 1 : -1, j < g->ny ? n + nx1 : -1,
                                 k < g->nz ? n + nx1 * ny1 : -1};
        const double h[3] = {i < g->nx ? g->hx[i] : 1, j < g->ny ? g->hy[j] : 1,
                             k < g->nz ? g->hz[k] : 1};
        for (int a = 0; a < 3; a++) {
          if (nb[a] < 0) continue;
          for (int c = 0; c < 3; c++) {
            const double d0 = st->u[c * ns + n] - st->u_n[c * ns + n];
            const double d1 = st->u[c * ns + nb[a]] - st->u_n[c * ns + nb[a]];
            m = fmax(m, fabs(d1 - d0) / h[a]);
          }
        }
      }
  return m;
}

/* One step of (at most) qs_elastic_increment: solved with the yield stress lifted (elastic
 * trial); if no cell would yield it is the answer, else the step is cut to the first-yield
 * fraction and re-solved from the scaled trial displacement (an elastic solve from a nearly
 * exact predictor). Returns the load factor reached in *lk; *plastic = 1 when yield was hit. */
static int elastic_step(MechState *st, double lam_to, double t_to, double lam_all, double t_all,
                        MechSolveInfo *loc, int *plastic) {
  const double lam0 = st->lambda_n;
  /* cut the step before the trial so that the trial is the committed solve: the strain per
   * unit load of the last elastic trial, or the homogeneous (affine) estimate at the start */
  double rate = st->strain_per_load;
  if (!(rate > 0)) {
    if (st->p.load.stretch && !st->released) {
      rate = fabs(st->p.load.end_displacement_m) / (st->g->zn[st->g->nz] - st->g->zn[0]);
    } else if (st->p.load.pressure_Pa != 0.0) {
      double Emin = INFINITY, numax = 0;
      for (int r = 0; r < NS_NREGION; r++) {
        const MechMatK *m = &st->matk[r];
        Emin = fmin(Emin, m->mu * (3 * m->lam + 2 * m->mu) / (m->lam + m->mu));
        numax = fmax(numax, 0.5 * m->lam / (m->lam + m->mu));
      }
      rate = fabs(st->p.load.pressure_Pa) * fmax(1 - numax, 2 * numax) / Emin;
    }
  }
  const double cut = 0.95 * st->p.qs_elastic_strain;
  if (rate > 0 && fabs(lam_to - lam0) * rate > cut) {
    lam_to = lam0 + (lam_to > lam0 ? 1 : -1) * cut / rate;
    t_to = lam_all != lam0 ? st->time_s + (t_all - st->time_s) * (lam_to - lam0) / (lam_all - lam0)
                           : t_all;
  }
  MechMatK saved[NS_NREGION];
  memcpy(saved, st->matk, sizeof saved);
  for (int r = 0; r < NS_NREGION; r++) st->matk[r].sy0 = INFINITY, st->matk[r].nseg = 0;
  long its = 0, cyc = 0;
  int rc = solve_increment(st, lam_to, t_to, &its, &cyc, 0, 1);
  memcpy(st->matk, saved, sizeof saved);
  loc->iterations += its;
  loc->vcycles += cyc;
  if (its > loc->max_iter_increment) loc->max_iter_increment = its;
  if (rc != NS_OK) return rc;
  double ty = first_yield_fraction(st);
  *plastic = ty < 1.0;
  const double ds = max_strain_change(st);  /* bound the strain per step (hypoelastic rate */
  if (lam_to != lam0 && ds > 0) st->strain_per_load = ds / fabs(lam_to - lam0);
  if (ds * ty > st->p.qs_elastic_strain)    /* integration and the energy trapezoid) */
    ty = st->p.qs_elastic_strain / ds;
  double lk = lam_to;
  if (ty < 1.0) {
    lk = lam0 + ty * (lam_to - lam0);
    for (ptrdiff_t i = 0; i < 3 * st->ns; i++) st->u[i] = st->u_n[i] + ty * (st->u[i] - st->u_n[i]);
  }
  if (ty <= 0.0) return NS_OK;  /* already at yield: nothing to commit elastically */
  double tk = lam_all != lam0 ? st->time_s + (t_all - st->time_s) * (lk - lam0) / (lam_all - lam0) : t_all;
  its = 0, cyc = 0;
  rc = solve_increment(st, lk, tk, &its, &cyc, 1, 0);
  loc->iterations += its;
  loc->vcycles += cyc;
  if (its > loc->max_iter_increment) loc->max_iter_increment = its;
  loc->increments++;
  if (rc == NS_OK) mech_internal_history_append(st, tk, (double)its);
  return rc;
}

int mech_solve_static(MechState *st, double lam, double t_s, MechSolveInfo *info) {
  MechSolveInfo loc = {0};
  double lam0 = st->lambda_n, t0 = st->time_s;
  st->eig_used |= mech_internal_eig_nonzero(st);
  int rc = NS_OK;
  const double dmax = st->p.qs_max_increment;
  /* adaptive increments: in the elastic range the solution is path-independent up to the
   * (small) hypoelastic rate effect, so one step goes to the first-yield load factor */
  if (st->p.qs_elastic_increment > dmax && fabs(lam - lam0) > dmax * (1 + 1e-9)) {
    int plastic = 0;
    while (rc == NS_OK && !plastic && fabs(lam - st->lambda_n) > dmax * (1 + 1e-9)) {
      double dl = lam - st->lambda_n, step = fmin(fabs(dl), st->p.qs_elastic_increment);
      double lto = st->lambda_n + (dl > 0 ? step : -step);
      double tto = t0 + (t_s - t0) * (lto - lam0) / (lam - lam0);
      rc = elastic_step(st, lto, tto, lam, t_s, &loc, &plastic);
    }
  }
  double lam1 = st->lambda_n, t1 = t0 + (lam != lam0 ? (t_s - t0) * (lam1 - lam0) / (lam - lam0) : 0.0);
  if (rc == NS_OK && (lam1 != lam || lam == lam0)) {
    int ninc = (int)ceil(fabs(lam - lam1) / dmax - 1e-9);
    if (ninc < 1) ninc = 1;
    for (int k = 1; k <= ninc && rc == NS_OK; k++) {
      double lk = lam1 + (lam - lam1) * k / ninc, tk = t1 + (t_s - t1) * k / ninc;
      long its = 0, cyc = 0;
      rc = solve_increment(st, lk, tk, &its, &cyc, 0, 0);
      st->extra_flags = 0;
      loc.iterations += its;
      loc.vcycles += cyc;
      if (its > loc.max_iter_increment) loc.max_iter_increment = its;
      loc.increments++;
      if (rc == NS_OK) mech_internal_history_append(st, tk, (double)its);
    }
  }
  loc.status = rc;
  loc.residual = st->last_residual;
  if (info) *info = loc;
  return rc;
}

static void add_info(MechSolveInfo *a, const MechSolveInfo *b) {
  a->iterations += b->iterations;
  a->increments += b->increments;
  a->vcycles += b->vcycles;
  if (b->max_iter_increment > a->max_iter_increment) a->max_iter_increment = b->max_iter_increment;
  a->residual = b->residual;
  a->status = b->status;
}

int mech_advance(MechState *st, double t_s, MechSolveInfo *info) {
  MechSolveInfo tot = {0};
  int rc = NS_OK;
  st->fault = MECH_FAULT_NONE, st->fault_cell = st->fault_node = -1, st->errmsg[0] = 0;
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
      if (L->ramp_s == 0) st->time_s = tb;  /* a step: every increment belongs to tb */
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
