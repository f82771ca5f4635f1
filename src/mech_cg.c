/* Quasi-static increment by nonlinear preconditioned conjugate gradients (MECH_QS_CG).
 *
 * Minimises the increment's potential with Polak-Ribiere(+) directions preconditioned by the
 * Gershgorin nodal masses (the same diagonal that makes dynamic relaxation stable), restarted
 * when beta < 0 or every `restart` iterations (Shewchuk 1994, "An introduction to the conjugate
 * gradient method without the agonizing pain", sec. 14: nonlinear CG with a secant line search).
 * One force evaluation per iteration: the secant probe r(u + s d) gives K d ~ -(r(u+sd) - r(u))/s,
 * the step alpha = (r.d)/(d.K d), and the residual at the new point is extrapolated linearly,
 * r(u + alpha d) ~ r(u) + (alpha/s)(r(u+sd) - r(u)); the probe length s is the previous alpha, so
 * the extrapolation is short. The true residual is re-evaluated every `refresh` iterations and
 * before convergence is accepted, so the answer meets the same force test as the relaxation:
 * ||r_free|| <= tol_force * max(reaction/applied force, largest of the history, r at start).
 * Unlike dynamic relaxation (convergence limited by the slowest mode the damping has found) CG
 * removes the isolated low modes of a slender near-incompressible block (axial stretch, bending)
 * one by one; there is no kinetic-energy test to pass.
 * All reductions are sequential in node order: bit-identical for a fixed thread count. */
#include <math.h>
#include <string.h>

#include "mech_internal.h"

/* free-component dot products */
static double dot_free(const MechState *st, const double *a, const double *b) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  double s = 0.0;
  for (int c = 0; c < 3; c++) {
    const unsigned bit = 1u << c;
    for (ptrdiff_t n = 0; n < nn; n++)
      if (!(st->bc[n] & bit)) s += a[c * ns + n] * b[c * ns + n];
  }
  return s;
}

/* From the prepared start st->u. Scratch: st->v (direction d), st->rprev (residual at u),
 * st->cg_rold (residual of the previous iterate); st->r receives the probe residuals. */
int mech_cg_solve(MechState *st, double lam, double t_s, long *iters, double *res_out) {
  const ptrdiff_t ns = st->ns, nn = st->nnode, n3 = 3 * ns;
  double *u = st->u, *d = st->v, *rg = st->rprev, *ro = st->cg_rold;
  const int refresh = 25, restart = 500;
  MechHexSums hs;
  long it = 0, evals = 0;
  double alpha_prev = 1.0, res = INFINITY, rz_old = 0.0, r0;
  int fresh, since_restart = 0;
  memset(d, 0, n3 * sizeof(double));
  int rc = mech_internal_residual(st, lam, 0, 0.0, &hs);
  evals++;
  if (rc != NS_OK) goto fail;
  memcpy(rg, st->r, n3 * sizeof(double));
  fresh = 1;
  r0 = sqrt(dot_free(st, rg, rg));  /* no load, no reaction (pure eigenstrain): relative drop */
  for (;;) {
    const double rr = dot_free(st, rg, rg);
    if (!isfinite(rr)) goto fail;
    const double fref = fmax(mech_internal_force_scale(st), r0);
    const double rel = sqrt(rr) / fmax(fref, 1e-300);
    if (fresh) res = rel;
    if (rel <= st->p.qs_tol_force) {
      if (fresh) break;
      rc = mech_internal_residual(st, lam, 0, 0.0, &hs);  /* confirm on the true residual */
      evals++;
      if (rc != NS_OK) goto fail;
      memcpy(rg, st->r, n3 * sizeof(double));
      fresh = 1;
      continue;
    }
    if (evals >= st->p.qs_max_iter) break;
    /* Polak-Ribiere(+): beta = z.(r - r_old) / (z_old.r_old), z = M^-1 r */
    double rz = 0.0, zro = 0.0;
    for (int c = 0; c < 3; c++) {
      const unsigned bit = 1u << c;
      for (ptrdiff_t n = 0; n < nn; n++) {
        if (st->bc[n] & bit) continue;
        const ptrdiff_t i = c * ns + n;
        const double z = st->minv[n] * rg[i];
        rz += z * rg[i];
        zro += z * ro[i];
      }
    }
    double beta = 0.0;
    if (rz_old > 0 && since_restart < restart) beta = fmax(0.0, (rz - zro) / rz_old);
    if (beta == 0.0) since_restart = 0;
    since_restart++;
    double rd = 0.0;
    for (int c = 0; c < 3; c++) {
      const unsigned bit = 1u << c;
      for (ptrdiff_t n = 0; n < nn; n++) {
        const ptrdiff_t i = c * ns + n;
        d[i] = (st->bc[n] & bit) ? 0.0 : st->minv[n] * rg[i] + beta * d[i];
        rd += (st->bc[n] & bit) ? 0.0 : d[i] * rg[i];
      }
    }
    if (!(rd > 0)) { /* not a descent direction: steepest descent */
      for (int c = 0; c < 3; c++) {
        const unsigned bit = 1u << c;
        for (ptrdiff_t n = 0; n < nn; n++)
          d[c * ns + n] = (st->bc[n] & bit) ? 0.0 : st->minv[n] * rg[c * ns + n];
      }
      rd = rz;
      since_restart = 1;
    }
    /* secant probe at u + s d: d.K d ~ -d.(r(u + s d) - r(u)) / s */
    const double s = alpha_prev;
    for (ptrdiff_t i = 0; i < n3; i++) u[i] += s * d[i];
    rc = mech_internal_residual(st, lam, 0, 0.0, &hs);
    evals++;
    it++;
    if (rc != NS_OK) goto fail;
    const double dKd = -(dot_free(st, st->r, d) - rd) / s;
    double alpha = dKd > 0 ? rd / dKd : 2.0 * s;  /* negative curvature: step on, restart */
    if (!isfinite(alpha)) goto fail;
    if (alpha > 1e3 * s) alpha = 1e3 * s;
    for (ptrdiff_t i = 0; i < n3; i++) u[i] += (alpha - s) * d[i];
    const double q = alpha / s;
    memcpy(ro, rg, n3 * sizeof(double));
    for (ptrdiff_t i = 0; i < n3; i++) rg[i] += q * (st->r[i] - rg[i]);
    rz_old = rz;
    alpha_prev = alpha;
    fresh = 0;
    if (dKd <= 0 || it % refresh == 0) {
      rc = mech_internal_residual(st, lam, 0, 0.0, &hs);
      evals++;
      if (rc != NS_OK) goto fail;
      memcpy(rg, st->r, n3 * sizeof(double));
      fresh = 1;
      if (dKd <= 0) rz_old = 0.0;
    }
  }
  *iters = evals;
  *res_out = res;
  if (!(res <= st->p.qs_tol_force)) {
    snprintf(st->errmsg, sizeof st->errmsg,
             "mech: CG no convergence in %ld evaluations at t=%g s, load %g (residual %g)", evals,
             t_s, lam, res);
    return NS_ERR_NUMERIC;
  }
  return NS_OK;
fail:
  *iters = evals;
  *res_out = INFINITY;
  snprintf(st->errmsg, sizeof st->errmsg, "mech: CG failed at t=%g s, load %g", t_s, lam);
  return NS_ERR_NUMERIC;
}
