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
#include <math.h>
#include <string.h>

#include "mech_impl.h"

/* A damping coefficient before any velocity exists: pi / (n c_d/c_bar), n the cells along the
 * longer of z and x (the Rayleigh quotient of the velocity takes over from the first sweep). */
static double initial_damping(const MechState *st) {
  const MechMatK *m = &st->matk[0];
  double E = m->mu * (3 * m->lam + 2 * m->mu) / (m->lam + m->mu);
  double ratio = sqrt((m->lam + 2 * m->mu) / E);  /* c_d / c_bar */
  int n = st->g->nz > st->g->nx ? st->g->nz : st->g->nx;
  return fmin(1.0, 3.14159265358979 / (n * ratio));
}

/* One increment from the prepared start u, v = rprev = 0 (qs.c): sweeps in out->evals. */
static int relax_solve(MechState *st, double lam, double t_s, MechSolveOut *out) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  const double lam0 = st->load.lambda_n;
  const double top = st->p.load.stretch && !st->load.released ? st->p.load.end_displacement_m : 0.0;
  memset(out, 0, sizeof *out);
  out->residual = INFINITY;
  double safety0 = st->p.qs_mass_safety;
  int retries = 0;
  mech_gershgorin_masses(st);
  if (st->relax.damping_c < 0) st->relax.damping_c = initial_damping(st);
  double c = st->relax.damping_c, res = INFINITY, r0 = 0.0, kepeak = 0.0, jbad = 1.0, ke_rel = 0.0;
  ptrdiff_t cbad = -1; /* the inverted cell of the last failed evaluation, if that was it */
  long it;
  MechHexSums hs;
  MechRelaxArgs ra = {nn, ns, st->fld.minv, st->fld.bc, st->fld.r, st->fld.rprev, st->fld.v, st->fld.u, NULL,
                      0, 0, 1.0, 0.0, st->fld.rpart, 0};
  for (it = 1; it <= st->p.qs_max_iter; it++) {
    if (ns_stop_requested()) { /* the caller restores the committed state */
      st->p.qs_mass_safety = safety0;
      out->evals = it - 1;
      return NS_INTERRUPTED;
    }
    int rc = mech_residual(st, lam, 0, 0.0, &hs);
    if (rc != NS_OK) jbad = mech_min_jacobian(st, &cbad); /* before the update moves u */
    double fref = mech_force_scale(st);
    double eref = st->rec.en.internal + st->rec.en.hourglass + fabs(mech_boundary_work(st));
    ra.alpha = (2.0 - c) / (2.0 + c);
    ra.beta = 2.0 / (2.0 + c);
    MechRelaxSums rs;
    rc |= mech_relax_update(&ra, &rs);
    if (it == 1) r0 = sqrt(rs.rr);  /* no load, no reaction (pure eigenstrain): relative drop */
    kepeak = fmax(kepeak, rs.ke);   /* and the KE test relative to the transient's own peak */
    eref = fmax(eref, kepeak);
    ke_rel = rs.ke / fmax(eref, 1e-300);
    res = sqrt(rs.rr) / fmax(fref, r0);
    if (rc != NS_OK || !isfinite(res)) {
      if (++retries > 3) {
        st->p.qs_mass_safety = safety0;
        out->residual = res;
        return cbad >= 0 && !(jbad > 0)
                   ? mech_fault_qs_inverted(st, t_s, lam0, lam, cbad, jbad, retries - 1)
                   : mech_fault_qs_diverged(st, t_s, lam0, lam, retries - 1);
      }
      cbad = -1;
      st->p.qs_mass_safety *= 2.0;  /* Underwood: restart with stiffer-bounded masses */
      memcpy(st->fld.u, st->fld.u_n, 3 * ns * sizeof(double));
      for (ptrdiff_t b = 0; b < st->fld.nbnd; b++)
        if (st->fld.bc[st->fld.bnd[b]] & MECH_BC_DRIVEN) st->fld.u[2 * ns + st->fld.bnd[b]] = lam * top;
      memset(st->fld.v, 0, 3 * ns * sizeof(double));
      memset(st->fld.rprev, 0, 3 * ns * sizeof(double));
      mech_gershgorin_masses(st);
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
  st->relax.damping_c = c;
  out->evals = it > st->p.qs_max_iter ? st->p.qs_max_iter : it;
  out->residual = res;
  if (it > st->p.qs_max_iter)
    return mech_fault_qs_noconv(st, t_s, lam0, lam, res, ke_rel,
                                st->p.qs_max_iter, st->qs.first);
  return NS_OK;
}

const MechQsOps mech_qs_relax_ops = {.name = "relax", .solve = relax_solve};
