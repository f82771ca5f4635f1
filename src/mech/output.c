/* Mechanics outputs: per-cell and per-patch strain sampling, energies, history, reactions,
 * and the stable-step report. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"


int mech_sample_patches(const MechState *st, ptrdiff_t np, const ptrdiff_t *cell,
                        const double *normal, double *eps_log, double *areal, double *axial,
                        double *ep) {
  for (ptrdiff_t p = 0; p < np; p++) {
    ptrdiff_t c = cell[p];
    if (c < 0 || c >= st->ncell) return NS_ERR_INPUT;
    double F[9];
    mech_cell_F(st, c, F);
    if (eps_log || axial) {  /* Hencky strain 1/2 ln b of b = F F^T */
      double b[6] = {F[0] * F[0] + F[1] * F[1] + F[2] * F[2], F[3] * F[3] + F[4] * F[4] + F[5] * F[5],
                     F[6] * F[6] + F[7] * F[7] + F[8] * F[8], F[3] * F[6] + F[4] * F[7] + F[5] * F[8],
                     F[0] * F[6] + F[1] * F[7] + F[2] * F[8], F[0] * F[3] + F[1] * F[4] + F[2] * F[5]};
      double w[3], V[9];
      mech_sym3_eig(b, w, V);
      for (int a = 0; a < 3; a++) w[a] = 0.5 * log(w[a]);
      /* zz component of the spatial log strain (Abaqus' LE33): sum_a ln(lambda_a) V_za^2 */
      if (axial) axial[p] = w[0] * V[6] * V[6] + w[1] * V[7] * V[7] + w[2] * V[8] * V[8];
      if (eps_log) {
        for (int a = 0; a < 2; a++)  /* sort descending */
          for (int q = 0; q < 2 - a; q++)
            if (w[q] < w[q + 1]) {
              double t = w[q];
              w[q] = w[q + 1];
              w[q + 1] = t;
            }
        for (int a = 0; a < 3; a++) eps_log[3 * p + a] = w[a];
      }
    }
    if (areal) {  /* Nanson: da/dA = J |F^-T N| = |cof(F) N| */
      const double *N = normal + 3 * p;
      double C[9] = {F[4] * F[8] - F[5] * F[7], F[5] * F[6] - F[3] * F[8], F[3] * F[7] - F[4] * F[6],
                     F[2] * F[7] - F[1] * F[8], F[0] * F[8] - F[2] * F[6], F[1] * F[6] - F[0] * F[7],
                     F[1] * F[5] - F[2] * F[4], F[2] * F[3] - F[0] * F[5], F[0] * F[4] - F[1] * F[3]};
      double nn = sqrt(N[0] * N[0] + N[1] * N[1] + N[2] * N[2]), a2 = 0;
      for (int r = 0; r < 3; r++) {
        double t = (C[3 * r] * N[0] + C[3 * r + 1] * N[1] + C[3 * r + 2] * N[2]) / nn;
        a2 += t * t;
      }
      areal[p] = sqrt(a2) - 1.0;
    }
    if (ep) ep[p] = st->fld.ep_n[c];
  }
  return NS_OK;
}

void mech_cell_log_strain(const MechState *st, ptrdiff_t c, double L[6]) {
  double F[9], w[3], V[9];
  mech_cell_F(st, c, F);
  double b[6] = {F[0] * F[0] + F[1] * F[1] + F[2] * F[2], F[3] * F[3] + F[4] * F[4] + F[5] * F[5],
                 F[6] * F[6] + F[7] * F[7] + F[8] * F[8], F[3] * F[6] + F[4] * F[7] + F[5] * F[8],
                 F[0] * F[6] + F[1] * F[7] + F[2] * F[8], F[0] * F[3] + F[1] * F[4] + F[2] * F[5]};
  mech_sym3_eig(b, w, V);
  for (int a = 0; a < 3; a++) w[a] = 0.5 * log(w[a]);
  static const int I[6] = {0, 1, 2, 1, 0, 0}, J[6] = {0, 1, 2, 2, 2, 1};
  for (int q = 0; q < 6; q++)
    L[q] = w[0] * V[3 * I[q]] * V[3 * J[q]] + w[1] * V[3 * I[q] + 1] * V[3 * J[q] + 1] +
           w[2] * V[3 * I[q] + 2] * V[3 * J[q] + 2];
}

void mech_cell_stress(const MechState *st, ptrdiff_t c, double s[6]) {
  for (int q = 0; q < 6; q++) s[q] = st->fld.sig_n[q * st->cs + c];
}

void mech_cell_outputs(const MechState *st, double *ep, double *vm) {
  for (ptrdiff_t c = 0; c < st->ncell; c++) {
    if (ep) ep[c] = st->fld.ep_n[c];
    if (vm) {
      double s[6];
      for (int q = 0; q < 6; q++) s[q] = st->fld.sig_n[q * st->cs + c];
      vm[c] = mech_von_mises(s);
    }
  }
}

void mech_energies(const MechState *st, MechEnergies *e) {
  *e = st->rec.en;
  /* dynamic: the last step's halves on the new forces, weighted with the next step (dyn.c) */
  const double *wn = st->dyn.w_new, c = st->dyn.w_pred;
  e->internal += c * wn[0], e->viscous += c * wn[1], e->hourglass += c * wn[2];
  e->external += c * wn[3];
  e->balance = e->external - (e->internal + e->hourglass + e->kinetic - e->jump + e->viscous);
}

double mech_reaction_z0(const MechState *st) {
  double R = 0.0;
  for (ptrdiff_t b = 0; b < st->fld.nbnd; b++) {
    ptrdiff_t n = st->fld.bnd[b];
    if (n < (ptrdiff_t)(st->g->nx + 1) * (st->g->ny + 1) && (st->fld.bc[n] & 4u))
      R += st->fld.r_n[2 * st->ns + n] - st->fld.fext_n[2 * st->ns + n];
  }
  return R;
}

double mech_reaction_zL(const MechState *st) {
  const ptrdiff_t top = (ptrdiff_t)(st->g->nx + 1) * (st->g->ny + 1) * st->g->nz;
  double R = 0.0;
  for (ptrdiff_t b = 0; b < st->fld.nbnd; b++) {
    ptrdiff_t n = st->fld.bnd[b], i = 2 * st->ns + n;
    if (n < top) continue;
    if (st->fld.bc[n] & 4u) R += st->fld.fext_n[i] - st->fld.r_n[i];  /* the driver's + load's */
    else if (st->load.released) R += st->fld.fext_n[i];  /* the dead end force */
  }
  return R;
}

static double top_mean(const MechState *st, const double *u) {
  const Grid *g = st->g;
  double s = 0.0;
  for (int j = 0; j <= g->ny; j++)
    for (int i = 0; i <= g->nx; i++) s += u[2 * st->ns + grid_node_index(g->nx, g->ny, i, j, g->nz)];
  return s / ((g->nx + 1) * (g->ny + 1));
}

double mech_top_displacement(const MechState *st) { return top_mean(st, st->fld.u); }

/* The written names and units (/mechanics/history/<name>, and the checkpoint's history). */
const MechHistoryColumn mech_history_columns[MECH_H_NCOL] = {
    [MECH_H_TIME] = {"time_s", "s"},
    [MECH_H_UTOP] = {"applied_displacement_m", "m"},
    [MECH_H_PRESSURE] = {"pressure_Pa", "Pa"},
    [MECH_H_REACTION] = {"reaction_force_N", "N"},  /* = reaction_held_N, the older name */
    [MECH_H_REACTION_HELD] = {"reaction_held_N", "N"},
    [MECH_H_REACTION_LOADED] = {"reaction_loaded_N", "N"},
    [MECH_H_ITER] = {"iterations", "1"},
    [MECH_H_EINT] = {"e_internal_J", "J"},
    [MECH_H_EEL] = {"e_elastic_J", "J"},
    [MECH_H_EPL] = {"e_plastic_J", "J"},
    [MECH_H_EKIN] = {"e_kinetic_J", "J"},
    [MECH_H_EHG] = {"e_hourglass_J", "J"},
    [MECH_H_EVISC] = {"e_viscous_J", "J"},
    [MECH_H_WEXT] = {"w_external_J", "J"},
    [MECH_H_EBAL] = {"e_balance_J", "J"},
    [MECH_H_EBAL_REL] = {"e_balance_rel", "1"},
    [MECH_H_EJUMP] = {"e_jump_J", "J"},
};

int mech_history_reserve(MechHistory *h, ptrdiff_t n) {
  if (n <= h->cap) return NS_OK;
  for (int q = 0; q < MECH_H_NCOL; q++) {
    double *t = realloc(h->col[q], (size_t)n * sizeof(double));
    if (!t) return NS_ERR_MEMORY;
    h->col[q] = t;
  }
  h->cap = n;
  return NS_OK;
}

void mech_history_append(MechState *st, double t_s, double iterations) {
  mech_history_append_u(st, t_s, iterations, st->fld.u);
}

void mech_history_append_u(MechState *st, double t_s, double iterations, const double *u) {
  MechHistory *h = &st->rec.hist;
  if (h->n == h->cap && mech_history_reserve(h, h->cap ? 2 * h->cap : 256)) return;
  MechEnergies e;
  mech_energies(st, &e);
  st->rec.w_ext_max = fmax(st->rec.w_ext_max, fabs(e.external));
  const double R0 = mech_reaction_z0(st);
  double v[MECH_H_NCOL] = {
      [MECH_H_TIME] = t_s, [MECH_H_UTOP] = top_mean(st, u),
      [MECH_H_PRESSURE] = st->load.lambda_n * st->p.load.pressure_Pa, [MECH_H_REACTION] = R0,
      [MECH_H_REACTION_HELD] = R0, [MECH_H_REACTION_LOADED] = mech_reaction_zL(st),
      [MECH_H_ITER] = iterations, [MECH_H_EINT] = e.internal, [MECH_H_EEL] = e.elastic,
      [MECH_H_EPL] = e.plastic, [MECH_H_EKIN] = e.kinetic, [MECH_H_EHG] = e.hourglass,
      [MECH_H_EVISC] = e.viscous, [MECH_H_WEXT] = e.external, [MECH_H_EBAL] = e.balance,
      [MECH_H_EBAL_REL] = st->rec.w_ext_max > 0 ? fabs(e.balance) / st->rec.w_ext_max : 0.0,
      [MECH_H_EJUMP] = e.jump};
  for (int q = 0; q < MECH_H_NCOL; q++) h->col[q][h->n] = v[q];
  h->n++;
  double f = mech_force_scale(st);  /* remember the largest force of the history */
  if (f > st->rec.fref_max) st->rec.fref_max = f;
}

void mech_history_free(MechHistory *h) {
  for (int q = 0; q < MECH_H_NCOL; q++) free(h->col[q]);
  memset(h, 0, sizeof *h);
}

int mech_stable_step_report(MechState *st, double t_end_s, double ns_per_cell_step,
                            MechStepReport *rep) {
  memset(rep, 0, sizeof *rep);
  MechHexArgs a;
  MechHexSums hs;
  mech_hex_args(st, &a, MECH_K_DT);
  a.r = st->fld.rprev;  /* scratch: the forces are not wanted */
  a.rho_cell = NULL;
  mech_hex8_forces(&a, &hs);
  rep->dt_element_s = hs.dt_min;
  rep->dt_cell = hs.dt_cell;
  const double b1 = st->p.bv_lin;
  rep->dt_bulkvisc_factor = sqrt(1 + b1 * b1) - b1;
  double lim = hs.dt_min * rep->dt_bulkvisc_factor;
  if (st->p.mass_scale_dt_s > 0) {
    a.rho_cell = st->fld.rho_cell;
    mech_hex8_forces(&a, &hs);
    rep->dt_massscaled_s = hs.dt_min * rep->dt_bulkvisc_factor;
    lim = rep->dt_massscaled_s;
    double m0 = 0, m1 = 0;
    const Grid *g = st->g;
    for (ptrdiff_t c = 0; c < st->ncell; c++) {
      int i, j, k;
      grid_cell_ijk(g, c, &i, &j, &k);
      double V0 = g->hx[i] * g->hy[j] * g->hz[k];
      m0 += st->matk[st->fld.region[c]].rho * V0;
      m1 += st->fld.rho_cell[c] * V0;
    }
    rep->added_mass_fraction = m1 / m0 - 1.0;
  }
  rep->dt_chosen_s = st->p.dt_fixed_s > 0 ? st->p.dt_fixed_s : st->p.dt_safety * lim;
  rep->dt_refused = st->p.dt_fixed_s > lim && !st->p.allow_unstable;
  /* quasi-static: the fictitious masses make the pseudo step 1 stable by construction */
  rep->qs_pseudo_dt = 1.0;
  mech_hex_args(st, &a, 0);
  mech_hex8_gershgorin(&a, st->fld.diag);
  double ratio = 0;
  const double s = st->p.qs_mass_safety * 0.25;
  for (ptrdiff_t n = 0; n < st->nnode; n++) {
    double m = st->p.mode == MECH_QUASISTATIC && st->fld.minv[n] > 0 && st->qs.have_prev_inc
                   ? 1.0 / st->fld.minv[n] : s * st->fld.diag[n];
    ratio = fmax(ratio, 0.25 * st->fld.diag[n] / m);
  }
  rep->qs_gershgorin_ratio = ratio;
  const MechMatK *m = &st->matk[0];
  double E = m->mu * (3 * m->lam + 2 * m->mu) / (m->lam + m->mu);
  rep->cd_over_cbar = sqrt((m->lam + 2 * m->mu) / E);
  rep->cells_along_load = st->g->nz;
  rep->qs_est_iterations = rep->cd_over_cbar * st->g->nz * log(1.0 / st->p.qs_tol_force);
  double left = t_end_s - st->load.time_s;
  rep->est_steps = left > 0 ? left / rep->dt_chosen_s : 0;
  rep->ns_per_cell_step = ns_per_cell_step;
  double units = st->p.mode == MECH_DYNAMIC ? rep->est_steps : rep->qs_est_iterations;
  rep->est_cost_s = units * (double)st->ncell * ns_per_cell_step * 1e-9;
  return NS_OK;
}

void mech_report_print(FILE *f, const MechStepReport *r, MechMode mode) {
  fprintf(f, "mechanics stable-step report (%s mode)\n", mode == MECH_DYNAMIC ? "dynamic" : "quasistatic");
  fprintf(f, "  element limit l/c_d           %.4g s (cell %td)\n", r->dt_element_s, r->dt_cell);
  fprintf(f, "  bulk-viscosity factor         %.4f\n", r->dt_bulkvisc_factor);
  if (r->dt_massscaled_s > 0)
    fprintf(f, "  mass-scaled limit             %.4g s (added mass %.3g %%)\n", r->dt_massscaled_s,
            100 * r->added_mass_fraction);
  fprintf(f, "  dynamic step chosen           %.4g s%s\n", r->dt_chosen_s,
          r->dt_refused ? "  ** ABOVE THE LIMIT: refused **" : "");
  fprintf(f, "  relaxation pseudo step        %.3g (Gershgorin ratio %.3f <= 1)\n", r->qs_pseudo_dt,
          r->qs_gershgorin_ratio);
  fprintf(f, "  c_d/c_bar, cells along z      %.3f, %.0f\n", r->cd_over_cbar, r->cells_along_load);
  fprintf(f, "  est. sweeps per solve         %.0f  (docs/design.md §2: (c_d/c_bar)(L/h)ln(1/tol))\n",
          r->qs_est_iterations);
  if (mode == MECH_DYNAMIC) fprintf(f, "  est. steps to end             %.4g\n", r->est_steps);
  fprintf(f, "  est. cost                     %.3g s at %.0f ns per cell-step\n", r->est_cost_s,
          r->ns_per_cell_step);
}
