/* Mechanics, dynamic mode: central difference with the physical (lumped) masses. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"

/* ---- dynamic mode ------------------------------------------------------------------- */
/* Energy accounting (Belytschko, Liu & Moran 2000, §6.2.3; as ALLWK/ALLIE/ALLKE/ALLVD/ALLAE):
 * every work term on the forces the update uses, so that with the kinetic energy
 * K_n = 1/2 v_{n-1/2} M v_{n+1/2} (kernels/mech_relax.c) the balance closes to rounding. The
 * central difference M (v_{n+1/2} - v_{n-1/2}) = dt_n f_n, dt_n = (dt_{n-1/2} + dt_{n+1/2})/2,
 * gives K_{n+1} - K_n = 1/2 v_{n+1/2} . (dt_n f_n + dt_{n+1} f_{n+1}): the work of force f_n is
 * f_n . v_n dt_n with v_n the mean of its two half-step velocities, i.e. the trapezoid half
 * 1/2 f_n . du_{n+1/2} weighted dt_n / dt_{n+1/2} and 1/2 f_{n+1} . du_{n+1/2} weighted
 * dt_{n+1} / dt_{n+1/2}; on a uniform step both weights are 1 (the trapezoid). The second
 * weight needs the next step: the step books that half at weight 1 and keeps it (w_new), the
 * next step adds (dt_{n+1}/dt_{n+1/2} - 1) of it; mech_energies adds it with the step the rule
 * will take (w_pred). Terms: stress work (internal), bulk viscosity, hourglass springs (their
 * work; on a uniform step exactly the change of 1/2 k q^2), loads and supports (external). */
/* The discrete energy balance is O(1/n) off for the first n steps after a load starts to
 * change: the trapezoid books no work for a jump of the force while the kinetic energy takes
 * it at once. So no check within 50 steps (of the rule's length) of the start, of the load's
 * on_s and of its off_s; a check from the start alone flagged every step load applied after
 * step 50 as energy growth (balance error = the whole energy), whatever the step. */
static int energy_grace(const MechState *st, double dt) {
  if (st->dyn.steps <= 50) return 1;
  const MechLoad *L = &st->p.load;
  const double t = st->load.time_s, w = 50 * dt;
  return (t >= L->on_s && t < L->on_s + w) || (t >= L->off_s && t < L->off_s + w);
}

/* The step the rule takes from the present state: the fixed one, or the safety share of the
 * element limit, grown by at most dt_growth per step from the last step the rule chose (dt_s:
 * a step cut to land on a call's end is not the rule's, and growing from it made the step
 * crawl back at 5 % a step after every landing). */
static double dyn_rule_dt(const MechState *st) {
  if (st->p.dt_fixed_s > 0) return st->p.dt_fixed_s;
  double dt = st->p.dt_safety * st->dyn.dt_limit;
  return st->dyn.dt_s > 0 ? fmin(dt, st->p.dt_growth * st->dyn.dt_s) : dt;
}

/* The kinetic energy of the present state (step n): 1/2 v_{n-1/2} M v_{n+1/2}, v_{n+1/2} from
 * the step the rule takes next (the sums of the next update, nothing written); it equals the
 * value the next step's update computes (the same kernel, the same operands). */
static void dyn_kinetic_now(MechState *st, MechRelaxArgs *ra) {
  MechRelaxArgs d = *ra;
  const double dt = dyn_rule_dt(st);
  st->dyn.w_pred = 0.5 * (dt / st->dyn.dt_prev_s - 1.0);
  d.dry = 1;
  d.beta = st->dyn.dt_prev_s > 0 ? 0.5 * (st->dyn.dt_prev_s + dt) : 0.5 * dt;
  d.h_mid = 0.5 * st->dyn.dt_prev_s;
  MechRelaxSums rs;
  mech_relax_update(&d, &rs);
  st->rec.en.kinetic = rs.ke_stag + rs.ke_jump;
  st->rec.en.jump = rs.ke_jump;
}

int mech_dynamic_run(MechState *st, double t_end, MechSolveInfo *info) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  const MechLoad *L = &st->p.load;
  const double top = L->end_displacement_m;
  MechHexArgs a;
  MechHexSums hs;
  long steps = 0;
  if (st->dyn.steps == 0) {  /* start from rest: forces and element limits at t0 */
    for (ptrdiff_t n = 0; n < nn; n++) st->fld.minv[n] = 1.0 / st->fld.mass[n];
    st->fld.eig_used |= mech_eig_nonzero(st);
    mech_hex_args(st, &a, MECH_K_DT);
    a.bv_lin = st->p.bv_lin;  /* limit with the bulk-viscosity factor from the first step */
    a.bv_quad = st->p.bv_quad;
    mech_hex8_forces(&a, &hs);
    st->dyn.dt_limit = st->dyn.dt_limit0 = hs.dt_min;
    st->dyn.dt_cell = hs.dt_cell;
    mech_external_forces(st, mech_load_factor(L, st->load.time_s), st->fld.fext);
    for (ptrdiff_t b = 0; b < st->fld.nbnd; b++)
      for (int c = 0; c < 3; c++) {
        ptrdiff_t i = c * ns + st->fld.bnd[b];
        st->fld.r[i] += st->fld.fext[i];
        st->fld.fext_n[i] = st->fld.fext[i];
        st->fld.r_n[i] = st->fld.r[i];
      }
  }
  MechRelaxArgs ra = {nn, ns, st->fld.minv, st->fld.bc, st->fld.r, NULL, st->fld.v, st->fld.u, st->fld.u_n,
                      1.0, 0.0, 0.0, 0.0, st->fld.rpart, 0};
  /* whole steps: a call ends on its time only when the step is cut to the run's end (or every
   * call, t_final_s = 0); else at the first step boundary at or past it */
  const int cut = !(st->p.t_final_s > 0) || t_end >= st->p.t_final_s * (1 - 1e-12);
  /* a history row is due at the step just taken: it is written after the next step's update
   * (whose sums are that state's kinetic energy, free) or at the end of the call */
  int row_due = 0;
  while (st->load.time_s < t_end * (1 - 1e-12)) {
    if (ns_stop_requested()) return NS_INTERRUPTED; /* the caller restores the committed state */
    ns_stop_count_eval(); /* one force evaluation per step (NERVESIM_STOP_AFTER_EVALS) */
    const double lim = st->dyn.dt_limit;
    /* The step floor (as Radioss' /DT/BRICK/STOP, LS-DYNA's DTMIN): an element limit 1000x
     * below the first one means a cell crushed to a sliver or a compression the viscosity
     * resists only by shrinking the step; left alone the run grinds on at ever smaller steps
     * (a 10 GPa step load with linear bulk viscosity 0.01: below 1e-17 ns, tens of minutes)
     * instead of stopping where the mesh failed. A fixed step is refused above the limit. */
    if (!(st->p.dt_fixed_s > 0) && st->p.dt_min_fraction > 0 &&
        lim < st->p.dt_min_fraction * st->dyn.dt_limit0)
      return mech_fault_dyn_minstep(st, st->load.time_s, lim, st->dyn.dt_cell);
    double dt = dyn_rule_dt(st);
    if (st->p.dt_fixed_s > 0 && dt > lim && !st->p.allow_unstable)
      return mech_fault_dynamic(st, MECH_FAULT_STEP, st->load.time_s, dt, lim, st->dyn.dt_cell,
                                "fixed step above the element stable limit, refused");
    const double t_stop = cut ? t_end : st->p.t_final_s; /* never past the run's end */
    /* Landing on t_stop: the last (up to) 50 steps before it are equal, no longer than the
     * rule's, and the next step grows from the rule's step (dt_rule), not from a cut one
     * (which regrew by dt_growth a step, so that the step crawled after every landing).
     * Equal steps rather than whole ones and a cut sliver: n whole steps and a short one,
     * repeated call after call, is parametrically unstable in the central difference below
     * the stable limit (undamped 1-DOF, step at 0.9 of the limit: the worst frequency grows
     * 1.8x per call of 5.6 steps; it broke tests/test_mech_dyn.c's averaging calls at bulk
     * viscosity 0.01), while equal steps change the step only between calls, and from whole
     * steps by <= 1/50. The steps depend on t_stop alone, so with t_final_s the calls do not
     * change them. */
    const double dt_rule = dt, rem = t_stop - st->load.time_s;
    if (dt >= rem * (1 - 1e-12)) dt = rem;
    else if (rem < 50 * dt) dt = rem / ceil(rem / dt * (1 - 1e-12));
    /* for reports: the step the rule asks for, not one cut to t_end or still growing */
    const double full = st->p.dt_fixed_s > 0 ? st->p.dt_fixed_s : st->p.dt_safety * lim;
    ra.beta = st->dyn.dt_prev_s > 0 ? 0.5 * (st->dyn.dt_prev_s + dt) : 0.5 * dt;
    ra.dt_u = dt;
    ra.h_mid = 0.5 * st->dyn.dt_prev_s;
    MechRelaxSums rs;
    int rc = mech_relax_update(&ra, &rs);
    st->dyn.u_saved = 1;
    /* energy balance at step n (every term at t_n; the kinetic energy the scheme conserves) */
    st->rec.en.kinetic = rs.ke_stag + rs.ke_jump;
    st->rec.en.jump = rs.ke_jump;
    if (st->dyn.dt_prev_s > 0) {  /* the last step's new-force halves, now that dt is known */
      const double c = 0.5 * (dt / st->dyn.dt_prev_s - 1.0);
      st->rec.en.internal += c * st->dyn.w_new[0];
      st->rec.en.viscous += c * st->dyn.w_new[1];
      st->rec.en.hourglass += c * st->dyn.w_new[2];
      st->rec.en.external += c * st->dyn.w_new[3];
    }
    for (int q = 0; q < 4; q++) st->dyn.w_new[q] = 0.0;
    st->dyn.w_pred = 0.0;
    if (row_due) mech_history_append_u(st, st->load.time_s, (double)st->dyn.steps, st->fld.u_n);
    row_due = 0;
    /* The instability detector: the conventional balance, with the integer-step kinetic
     * energy 1/2 v_n M v_n (>= 0). With every term booked as above it is off by exactly the
     * jump energy 1/8 sum m |v_{n+1/2} - v_{n-1/2}|^2 of the step-to-step velocity changes,
     * which grows without bound on an unstable step, while the conserved balance closes on
     * any step. */
    double lhs = st->rec.en.internal + st->rec.en.hourglass + st->rec.en.kinetic + st->rec.en.viscous;
    double err = fabs(st->rec.en.external - lhs);
    st->dyn.energy_scale = fmax(st->dyn.energy_scale, fmax(fabs(st->rec.en.external), lhs));
    if (rc != NS_OK || !isfinite(err))
      return mech_fault_dynamic(st, MECH_FAULT_DIVERGED, st->load.time_s, full, lim, st->dyn.dt_cell,
                                "NaN/Inf in the nodal update");
    if (st->dyn.energy_scale > 0 && err > st->p.energy_tol * st->dyn.energy_scale &&
        !energy_grace(st, full)) {
      char what[160];
      snprintf(what, sizeof what, "energy growth: balance error %.3g J = %.3g of the energy "
               "scale %.3g J (energy_tol %g)", err, err / st->dyn.energy_scale, st->dyn.energy_scale,
               st->p.energy_tol);
      return mech_fault_dynamic(st, MECH_FAULT_ENERGY, st->load.time_s, full, lim, st->dyn.dt_cell, what);
    }
    st->load.time_s += dt;
    if (st->load.time_s >= L->off_s && L->stretch && L->release == MECH_RELEASE_FORCE && !st->load.released)
      mech_release(st);
    double lam = mech_load_factor(L, st->load.time_s);
    for (ptrdiff_t b = 0; b < st->fld.nbnd; b++)
      if (st->fld.bc[st->fld.bnd[b]] & MECH_BC_DRIVEN) st->fld.u[2 * ns + st->fld.bnd[b]] = lam * top;
    mech_hex_args(st, &a, MECH_K_STATE | MECH_K_ENERGY | MECH_K_DT);
    a.dt = dt;
    a.bv_lin = st->p.bv_lin;
    a.bv_quad = st->p.bv_quad;
    if (mech_hex8_forces(&a, &hs) != NS_OK)
      return mech_fault_dynamic(st, MECH_FAULT_INVERTED, st->load.time_s, dt, lim, hs.dt_cell,
                                "inverted element");
    mech_external_forces(st, lam, st->fld.fext);
    for (ptrdiff_t b = 0; b < st->fld.nbnd; b++)
      for (int c = 0; c < 3; c++) st->fld.r[c * ns + st->fld.bnd[b]] += st->fld.fext[c * ns + st->fld.bnd[b]];
    /* commit (the sweep already saved u_n); the work halves on the old forces weighted
     * dt_n / dt_{n+1/2} = ra.beta / dt, those on the new ones at 1 for now (see the top) */
    const double wo = ra.beta / dt;
    double wext_new, wext = mech_boundary_work_halves(st, &wext_new);
    st->rec.en.internal += wo * (hs.w_stress - hs.w_stress_new) + hs.w_stress_new;
    st->rec.en.viscous += wo * (hs.w_visc - hs.w_visc_new) + hs.w_visc_new;
    st->rec.en.hourglass += wo * hs.w_hg_old + hs.w_hg_new;
    st->rec.en.external += wo * (wext - wext_new) + wext_new;
    st->dyn.w_new[0] = hs.w_stress_new, st->dyn.w_new[1] = hs.w_visc_new;
    st->dyn.w_new[2] = hs.w_hg_new, st->dyn.w_new[3] = wext_new;
    st->rec.en.plastic += hs.w_plastic;
    st->rec.en.elastic = hs.e_elastic;
    double *t;
    t = st->fld.sig, st->fld.sig = st->fld.sig_n, st->fld.sig_n = t;
    t = st->fld.ep, st->fld.ep = st->fld.ep_n, st->fld.ep_n = t;
    t = st->fld.q, st->fld.q = st->fld.q_n, st->fld.q_n = t;
    if (st->p.formulation == MECH_FORM_LOG) t = st->fld.be, st->fld.be = st->fld.be_n, st->fld.be_n = t;
    if (st->fld.eig_used) memcpy(st->fld.eig_n, st->fld.eig, 6 * st->cs * sizeof(double));
    for (ptrdiff_t b = 0; b < st->fld.nbnd; b++)
      for (int c = 0; c < 3; c++) {
        ptrdiff_t i = c * ns + st->fld.bnd[b];
        st->fld.fext_n[i] = st->fld.fext[i];
        st->fld.r_n[i] = st->fld.r[i];
      }
    st->load.lambda_n = lam;
    st->dyn.dt_limit = hs.dt_min;
    st->dyn.dt_cell = hs.dt_cell;
    st->dyn.dt_prev_s = dt;
    st->dyn.dt_s = dt_rule;
    st->dyn.steps++;
    steps++;
    row_due = st->p.history_stride > 0 && st->dyn.steps % st->p.history_stride == 0;
  }
  if (steps > 0) dyn_kinetic_now(st, &ra);  /* mech_energies at the end (one dry sweep) */
  if (row_due) mech_history_append(st, st->load.time_s, (double)st->dyn.steps);
  /* hand u_n back consistent with u for later quasi-static use */
  memcpy(st->fld.u_n, st->fld.u, 3 * ns * sizeof(double));
  if (info) {
    info->iterations = steps;
    info->status = NS_OK;
  }
  return NS_OK;
}
