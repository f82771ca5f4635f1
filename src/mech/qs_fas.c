/* Quasi-static mechanics: nonlinear multigrid (FAS, Brandt 1977, Math. Comp. 31:333; Trottenberg,
 * Oosterlee & Schueller 2001, "Multigrid", ch. 5.3) on the structured grid, with an explicit
 * relaxation sweep on the true (nonlinear) fine residual as the smoother.
 *
 * Hierarchy. A coarse cell is the union of 2 fine cells along an axis (the last one 3 when the
 * count is odd), so every coarse node is a fine node. Axes are coarsened where the cells are
 * short (semi-coarsening of the strongly coupled directions first: axis d is coarsened when
 * h_d < h_max / 1.5, otherwise all axes whose cells stay within 1.5x of the shortest; an axis
 * keeps >= 2 cells), which keeps the production cells (70 x 70 x 250 nm) near-isotropic on the
 * coarse levels. P is trilinear, R = P^T; constrained components are zeroed in r_h before R and
 * in P e after, and every coarse node inherits the constraint bits of its fine node (BC faces,
 * driven z = L face, encastre origin: all of them lie on coarse nodes).
 *
 * Coarse operators: the one-point tangent (material + geometric + FB hourglass stiffness, the
 * terms of the Gershgorin bound) at the start state of the solve is assembled on the fine grid
 * as a 27-point stencil of 3x3 blocks (mech_hex8_stencil), with the rows and columns of the
 * constrained components zeroed, and K_{l+1} = P^T K_l P is formed exactly, one axis at a time
 * (kernels/mech_mg.c). With this linear coarse operator the FAS coarse problem
 * K_H w = K_H u_H + R r_h is solved for the correction w - u_H directly (the same iterate as FAS,
 * without restricting u); the nonlinearity (large rotation, plastic flow, follower pressure,
 * eigenstrain) is in the fine residual only, and the plastic state lives on the fine grid only.
 * The coarsest level (<= 1536 dofs) is solved by a dense LDL^T; level 1 by conjugate gradients
 * preconditioned with the V-cycle of the levels below it, to a relative residual 0.1 (a
 * Krylov-accelerated "K-cycle", Notay & Vassilevski 2008, Numer. Linear Algebra Appl. 15:473).
 *
 * Smoother: Chebyshev steps for D^-1 K on [lmax/30, lmax] (Adams, Brezina, Hu & Tuminaro 2003,
 * J. Comput. Phys. 188:593), D the 3x3 nodal diagonal blocks of K, lmax from 15 power iterations
 * per level (x 1.1). On the fine grid each step is one force evaluation.
 *
 * STATUS (measured, pressure 192 kPa from rest, tol 1e-5, 1 thread; perf/FAS.md, test_mech_mg):
 * cycles per solve are grid independent; the solve is ~10x faster than plain relaxation at
 * 16x16x64 but still 2-4x slower than the default nonlinear CG (mech_cg.c), so CG stays the
 * default:
 *   nu = 0.49   grid      V-cycles (8+8)   fine evals   time      CG evals / time
 *               4x4x16        15              256        0.04 s      96 / 0.01 s
 *               8x8x32        16              273        0.20 s     125 / 0.07 s
 *               16x16x64      15              256        1.0 s      159 / 0.24 s
 *   nu = 0.3: 17, 18, 18 V-cycles (290, 307, 307 evaluations; CG 77, 79, 90). Before (rediscretised-on-parent coarse operators, scalar
 *   Gershgorin masses, fixed lmax 0.55, V-cycle): 36, 76, 157 V-cycles at nu = 0.49 and
 *   divergence (fallback to relaxation) at nu = 0.3, where lmax(D^-1 K) exceeds 0.55.
 * Why it degraded: the two-grid method (exact coarse solve) was already grid independent
 * (15-16 cycles); a plain V-cycle solves the level-1 problem only to ~0.5, and what it leaves
 * is the lowest (bending, axial) modes of the slender block, which are exactly what the fine
 * grid needs from the coarse one; a W-cycle (gamma 2, 3) still grew (19, 32, 40). What is left
 * to beat CG: the setup (fine stencil assembly, Galerkin passes, power iterations: about half
 * of the time at 16x16x64) and the fine smoothing (evaluations per cycle). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qs_fas.h"

void mech_mg_stats(const MechState *st, MechMGStats *s, int reset) {
  if (!st->fas) {
    memset(s, 0, sizeof *s);
    return;
  }
  *s = st->fas->stats;
  if (reset) {
    MechMGStats *z = &st->fas->stats;
    z->vcycles = z->fine_evals = 0;
    z->weighted_evals = z->t_smooth = z->t_transfer = z->t_setup = 0;
  }
}

/* out (coarse C) = P^T in (fine F), one component; three separable passes. */
static void restrict1(const MGLevel *F, const MGLevel *C, const double *in, double *out) {
  const int fx1 = F->nx + 1, fy1 = F->ny + 1, fz1 = F->nz + 1;
  const int cx1 = C->nx + 1, cy1 = C->ny + 1, cz1 = C->nz + 1;
  const MGAxis *X = &C->ax[0], *Y = &C->ax[1], *Z = &C->ax[2];
  mech_mg_restrict_axis((ptrdiff_t)fy1 * fz1, fx1, cx1, 1, X->pl, X->pw, X->rlo, X->rhi, in, C->t1);
  mech_mg_restrict_axis(fz1, fy1, cy1, cx1, Y->pl, Y->pw, Y->rlo, Y->rhi, C->t1, C->t2);
  mech_mg_restrict_axis(1, fz1, cz1, (ptrdiff_t)cx1 * cy1, Z->pl, Z->pw, Z->rlo, Z->rhi, C->t2, out);
}

static void prolong1(const MGLevel *F, const MGLevel *C, const double *in, double *out) {
  const int fx1 = F->nx + 1, fy1 = F->ny + 1, fz1 = F->nz + 1;
  const int cx1 = C->nx + 1, cy1 = C->ny + 1, cz1 = C->nz + 1;
  const MGAxis *X = &C->ax[0], *Y = &C->ax[1], *Z = &C->ax[2];
  mech_mg_prolong_axis(1, fz1, cz1, (ptrdiff_t)cx1 * cy1, Z->pl, Z->pw, in, C->t2);
  mech_mg_prolong_axis(fz1, fy1, cy1, cx1, Y->pl, Y->pw, C->t2, C->t1);
  mech_mg_prolong_axis((ptrdiff_t)fy1 * fz1, fx1, cx1, 1, X->pl, X->pw, C->t1, out);
}

/* e = K^+ b on the coarsest level (component-major vectors at stride ns). */
static void dense_solve(MGLevel *L, const uint8_t *mask) {
  const ptrdiff_t N = L->ndof, nn = L->nnode, ns = L->ns;
  const double *A = L->dense;
  double *y = L->r;  /* scratch: N <= 3 ns */
  for (int a = 0; a < 3; a++)
    for (ptrdiff_t n = 0; n < nn; n++) y[a * nn + n] = ((mask[n] >> a) & 1u) ? 0.0 : L->b[a * ns + n];
  for (ptrdiff_t i = 0; i < N; i++)
    for (ptrdiff_t k = 0; k < i; k++) y[i] -= A[i * N + k] * y[k];
  for (ptrdiff_t i = 0; i < N; i++) y[i] = A[i * N + i] > 0 ? y[i] / A[i * N + i] : 0.0;
  for (ptrdiff_t i = N - 1; i >= 0; i--)
    for (ptrdiff_t k = i + 1; k < N; k++) y[i] -= A[k * N + i] * y[k];
  for (int a = 0; a < 3; a++)
    for (ptrdiff_t n = 0; n < nn; n++) L->e[a * ns + n] = ((mask[n] >> a) & 1u) ? 0.0 : y[a * nn + n];
}

/* r_l at the current iterate: the module residual on level 0 (one fine force evaluation), the
 * linear residual b - K e on the coarse levels (constrained components zeroed on both). */
static int level_residual(MechState *st, struct MechMG *mg, int l, double lam) {
  if (l == 0) {
    mg->stats.fine_evals++;
    mg->stats.weighted_evals += 1.0;
    const double t0 = mech_fas_now();
    MechHexSums hs;
    int rc = mech_residual(st, lam, 0, 0.0, &hs);
    mg->stats.t_smooth += mech_fas_now() - t0;
    return rc;
  }
  MGLevel *L = &mg->L[l];
  const double t0 = mech_fas_now();
  mech_mg_stencil_apply(L->n1, L->ns, L->K, L->e, L->r);
  for (int c = 0; c < 3; c++) {
    double *restrict r = L->r + c * L->ns;
    const double *restrict b = L->b + c * L->ns;
    for (ptrdiff_t n = 0; n < L->nnode; n++) r[n] = ((L->mask[n] >> c) & 1u) ? 0.0 : b[n] - r[n];
  }
  mg->stats.weighted_evals += (double)L->nnode / (double)st->nnode;
  mg->stats.t_smooth += mech_fas_now() - t0;
  return NS_OK;
}

/* n Chebyshev steps for D^-1 K on [lmax/ratio, lmax] (Saad, "Iterative methods", alg. 12.1;
 * Adams et al. 2003 for Chebyshev smoothing of elasticity) with the 3x3 block diagonal D; r
 * valid on entry if r_valid. On level 0 it is the relaxation sweep on the true residual. */
static int smooth(MechState *st, struct MechMG *mg, int l, double lam, int nsteps, int r_valid,
                  double ratio) {
  MGLevel *L = &mg->L[l];
  const double hi = L->lmax, lo = hi / ratio, theta = 0.5 * (hi + lo), delta = 0.5 * (hi - lo);
  const double sigma = theta / delta;
  double rho = 1.0 / sigma;
  int rc = NS_OK;
  for (int k = 0; k < nsteps; k++) {
    if (l == 0 && ns_stop_requested()) break; /* fas_solve returns NS_INTERRUPTED */
    if (k > 0 || !r_valid) rc |= level_residual(st, mg, l, lam);
    double alpha, beta;
    if (k == 0) {
      alpha = 0.0, beta = 1.0 / theta;
    } else {
      const double rn = 1.0 / (2.0 * sigma - rho);
      alpha = rn * rho, beta = 2.0 * rn / delta;
      rho = rn;
    }
    const double t0 = mech_fas_now();
    if (l == 0) mech_mg_cheb_update(st->nnode, st->ns, L->dinv, st->fld.bc, st->fld.r, mg->v0, st->fld.u, alpha, beta);
    else mech_mg_cheb_update(L->nnode, L->ns, L->dinv, L->mask, L->r, L->v, L->e, alpha, beta);
    mg->stats.t_smooth += mech_fas_now() - t0;
  }
  return rc;
}

/* One cycle of the linear problem K_l e = b_l from e = 0 (levels >= 1). */
static void coarse_cycle(MechState *st, struct MechMG *mg, int l) {
  MGLevel *L = &mg->L[l];
  const MechParams *p = &st->p;
  if (l == mg->nlev - 1) {
    if (L->dense) {
      dense_solve(L, L->mask);
    } else {
      memset(L->e, 0, sizeof(double) * 3 * L->ns);
      memcpy(L->r, L->b, sizeof(double) * 3 * L->ns);
      smooth(st, mg, l, 0.0, p->mg_coarse_iter, 1, mg->coarse_ratio);
    }
    return;
  }
  MGLevel *C = &mg->L[l + 1];
  memset(L->e, 0, sizeof(double) * 3 * L->ns);
  memcpy(L->r, L->b, sizeof(double) * 3 * L->ns);  /* residual of e = 0 (b is masked) */
  smooth(st, mg, l, 0.0, p->mg_pre, 1, mg->cheb_ratio);
  level_residual(st, mg, l, 0.0);
  double t0 = mech_fas_now();
  for (int c = 0; c < 3; c++) restrict1(L, C, L->r + c * L->ns, C->b + c * C->ns);
  mg->stats.t_transfer += mech_fas_now() - t0;
  coarse_cycle(st, mg, l + 1);
  t0 = mech_fas_now();
  for (int c = 0; c < 3; c++) {
    prolong1(L, C, C->e + c * C->ns, L->r);
    double *restrict e = L->e + c * L->ns;
    for (ptrdiff_t n = 0; n < L->nnode; n++)
      if (!((L->mask[n] >> c) & 1u)) e[n] += L->r[n];
  }
  mg->stats.t_transfer += mech_fas_now() - t0;
  smooth(st, mg, l, 0.0, p->mg_post, 0, mg->cheb_ratio);
}

static double dot_level(const MGLevel *L, const double *a, const double *b) {
  double s = 0.0;
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < L->nnode; n++)
      if (!((L->mask[n] >> c) & 1u)) s += a[c * L->ns + n] * b[c * L->ns + n];
  return s;
}

/* K_l e = b_l by conjugate gradients preconditioned with the cycle of levels >= l (symmetric:
 * equal Chebyshev polynomials before and after, exact coarsest solve), to a relative residual
 * tol or maxit iterations; e in L->e on return. A Krylov-accelerated coarse solve (Notay &
 * Vassilevski 2008, Numer. Linear Algebra Appl. 15:473, "K-cycle") because one plain cycle of
 * the coarse problem leaves its lowest (bending) modes, which are the ones the fine grid needs
 * from it: measured, the two-grid method with an exact coarse solve needs 15-16 cycles on
 * 4x4x16 and 8x8x32, a V-cycle 19 and 36. */
static void coarse_pcg(MechState *st, struct MechMG *mg, int l, double tol, int maxit) {
  MGLevel *L = &mg->L[l];
  const size_t n3 = sizeof(double) * 3 * L->ns;
  memcpy(L->cr, L->b, n3);
  memset(L->cx, 0, n3);
  const double bb = dot_level(L, L->cr, L->cr);
  double rz = 0.0;
  for (int it = 0; it < maxit && bb > 0; it++) {
    memcpy(L->b, L->cr, n3);
    coarse_cycle(st, mg, l);  /* z = L->e */
    const double rzn = dot_level(L, L->cr, L->e);
    const double beta = it > 0 && rz > 0 ? rzn / rz : 0.0;
    rz = rzn;
    for (size_t i = 0; i < 3 * (size_t)L->ns; i++) L->cp[i] = L->e[i] + beta * L->cp[i];
    mech_mg_stencil_apply(L->n1, L->ns, L->K, L->cp, L->cq);
    mg->stats.weighted_evals += (double)L->nnode / (double)st->nnode;
    const double pq = dot_level(L, L->cp, L->cq);
    if (!(pq > 0)) break;
    const double alpha = rz / pq;
    for (size_t i = 0; i < 3 * (size_t)L->ns; i++) {
      L->cx[i] += alpha * L->cp[i];
      L->cr[i] -= alpha * L->cq[i];
    }
    if (dot_level(L, L->cr, L->cr) <= tol * tol * bb) break;
  }
  memcpy(L->e, L->cx, n3);
  memcpy(L->b, L->cr, n3);  /* b is scratch from here on */
}

/* One FAS cycle on the fine grid; with the linear Galerkin coarse operator the coarse problem
 * b_H - K_H w = 0, b_H = K_H u_H + R r_h, is solved for the correction w - u_H directly. */
static int fine_cycle(MechState *st, struct MechMG *mg, double lam) {
  const MechParams *p = &st->p;
  MGLevel *F = &mg->L[0], *C = &mg->L[1];
  int rc = smooth(st, mg, 0, lam, p->mg_pre, 1, mg->cheb_ratio);
  rc |= level_residual(st, mg, 0, lam);
  double t0 = mech_fas_now();
  double *e = mg->tf;
  for (int c = 0; c < 3; c++) {  /* R of r with the support reactions zeroed */
    const double *restrict r = st->fld.r + c * st->ns;
    for (ptrdiff_t n = 0; n < st->nnode; n++) e[n] = ((st->fld.bc[n] >> c) & 1u) ? 0.0 : r[n];
    restrict1(F, C, e, C->b + c * C->ns);
  }
  mg->stats.t_transfer += mech_fas_now() - t0;
  /* level 1 to a relative residual 0.1 (0.01 and 0.001 gave the same cycle counts) */
  if (mg->nlev > 2) coarse_pcg(st, mg, 1, 0.1, 50);
  else coarse_cycle(st, mg, 1);  /* level 1 is the coarsest: exact */
  t0 = mech_fas_now();
  for (int c = 0; c < 3; c++) {
    prolong1(F, C, C->e + c * C->ns, e);
    double *restrict u = st->fld.u + c * st->ns;
    for (ptrdiff_t n = 0; n < st->nnode; n++)
      if (!((st->fld.bc[n] >> c) & 1u)) u[n] += e[n];
  }
  mg->stats.t_transfer += mech_fas_now() - t0;
  rc |= smooth(st, mg, 0, lam, p->mg_post, 0, mg->cheb_ratio);
  return rc;
}

static int fas_solve(MechState *st, double lam, double t_s, MechSolveOut *out) {
  const double t0 = mech_fas_now();
  memset(out, 0, sizeof *out);
  if (!st->fas) {
    int rc = mech_fas_build(st);
    if (rc != NS_OK) {
      mech_fas_free(st);
      ns_err(&st->diag.err, "mech: out of memory building the multigrid");
      return rc;
    }
  }
  struct MechMG *mg = st->fas;
  mg->stats.t_setup += mech_fas_now() - t0;
  const long ev0 = mg->stats.fine_evals;
  const ptrdiff_t ns = st->ns;
  double r0 = 0, res = INFINITY, best = INFINITY;
  const int maxcyc = st->p.qs_max_iter / (st->p.mg_pre + st->p.mg_post + 1) + 1;
  int rc = NS_OK;
  for (int cyc = 0;; cyc++) {
    if (ns_stop_requested()) { /* the caller restores the committed state */
      rc = NS_INTERRUPTED;
      break;
    }
    if (rc == NS_OK) rc = level_residual(st, mg, 0, lam);  /* a failed cycle stays failed */
    const double fref = mech_force_scale(st);
    const double rr = mech_dot_free(st, st->fld.r, st->fld.r);
    if (cyc == 0) r0 = sqrt(rr);
    res = sqrt(rr) / fmax(fref, r0);
    best = fmin(best, res);
    if (rc != NS_OK || !isfinite(res) || res > 1e3 * best || cyc > maxcyc) {
      ns_err(&st->diag.err,
               "FAS multigrid %s (relative residual %.3g after %d V-cycles)",
               cyc > maxcyc ? "did not converge" : "diverged", res, cyc);
      (void)t_s;
      rc = NS_ERR_NUMERIC;
      break;
    }
    if (res <= st->p.qs_tol_force) break;
    if (cyc == 0 && (rc = mech_fas_setup(st, mg)) != NS_OK) continue;  /* only when there is work */
    if (mg->nlev < 2) rc = smooth(st, mg, 0, lam, st->p.mg_pre + st->p.mg_post, 1, mg->cheb_ratio);
    else rc = fine_cycle(st, mg, lam);
    mg->stats.vcycles++;
    out->cycles++;
  }
  (void)ns;
  out->residual = res;
  out->evals = mg->stats.fine_evals - ev0;
  return rc;
}

const MechQsOps mech_qs_fas_ops = {.name = "fas", .solve = fas_solve, .free = mech_fas_free};
