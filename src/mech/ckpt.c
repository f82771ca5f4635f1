/* The mechanics state in a checkpoint: every field the solvers carry from one call of
 * mech_advance to the next. Left out because they are rebuilt identically from the scene:
 * the parameters and material tables (p, matk: the temporary edits of qs_mass_safety and
 * matk inside a solve are undone before it returns), the surface node list, region, the
 * per-call scratch (layer_sums, rpart) and the FAS hierarchy (rebuilt on first use; each
 * solve resets its iterates). sig/sig_n etc. are swapped by pointer at each commit, so they
 * are saved by role, not by buffer. */
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"
#include "nervesim/checkpoint.h"

static int history_reserve(MechHistory *h, ptrdiff_t n) {
  double **cols[] = {&h->time_s, &h->applied_displacement_m, &h->pressure_Pa, &h->reaction_force_N,
                     &h->iterations, &h->e_internal_J, &h->e_elastic_J, &h->e_plastic_J,
                     &h->e_kinetic_J, &h->e_hourglass_J, &h->e_viscous_J, &h->w_external_J,
                     &h->e_balance_J};
  if (n <= h->cap) return NS_OK;
  for (size_t q = 0; q < sizeof cols / sizeof *cols; q++) {
    double *t = realloc(*cols[q], (size_t)n * sizeof(double));
    if (!t) return NS_ERR_MEMORY;
    *cols[q] = t;
  }
  h->cap = n;
  return NS_OK;
}

int mech_state_io(MechState *st, CkptIO *io, const char *group) {
  const size_t n3 = 3 * (size_t)st->ns, c6 = 6 * (size_t)st->cs, c1 = (size_t)st->cs;
  const size_t nn = (size_t)st->ns;
  MechEnergies *e = &st->en;
  MechHistory *h = &st->hist;
  const CkptField t[] = {
      CKPT_FIN("u", st->u, n3), CKPT_ARR("v", st->v, n3), CKPT_ARR("r", st->r, n3),
      CKPT_ARR("rprev", st->rprev, n3), CKPT_FIN("u_n", st->u_n, n3),
      CKPT_ARR("u_nm1", st->u_nm1, n3), CKPT_ARR("r_n", st->r_n, n3),
      CKPT_ARR("fext", st->fext, n3), CKPT_ARR("fext_n", st->fext_n, n3),
      CKPT_ARR("frel", st->frel, n3), CKPT_ARR("cg_rold", st->cg_rold, n3),
      CKPT_ARR("minv", st->minv, nn), CKPT_ARR("mass", st->mass, nn), CKPT_ARR("diag", st->diag, nn),
      CKPT_ARR("bc", st->bc, nn),
      CKPT_ARR("sig", st->sig, c6), CKPT_FIN("sig_n", st->sig_n, c6), CKPT_ARR("eig", st->eig, c6),
      CKPT_ARR("eig_n", st->eig_n, c6), CKPT_ARR("be", st->be, c6), CKPT_ARR("be_n", st->be_n, c6),
      CKPT_ARR("ep", st->ep, c1), CKPT_FIN("ep_n", st->ep_n, c1), CKPT_ARR("q", st->q, c1),
      CKPT_ARR("q_n", st->q_n, c1), CKPT_ARR("rho_cell", st->rho_cell, c1),
      CKPT_VAL("eig_used", &st->eig_used), CKPT_VAL("u_saved", &st->u_saved),
      CKPT_VAL("last_residual", &st->last_residual), CKPT_VAL("fref_max", &st->fref_max),
      CKPT_VAL("energy_scale", &st->energy_scale), CKPT_VAL("time_s", &st->time_s),
      CKPT_VAL("lambda_n", &st->lambda_n), CKPT_VAL("lambda_prev", &st->lambda_prev),
      CKPT_VAL("release_lambda", &st->release_lambda), CKPT_VAL("released", &st->released),
      CKPT_VAL("have_prev_inc", &st->have_prev_inc), CKPT_VAL("prev_eig_only", &st->prev_eig_only),
      CKPT_ARR("deig_prev", st->deig_prev, c6),
      CKPT_VAL("strain_per_load", &st->strain_per_load), CKPT_VAL("damping_c", &st->damping_c),
      CKPT_VAL("e_internal", &e->internal), CKPT_VAL("e_elastic", &e->elastic),
      CKPT_VAL("e_plastic", &e->plastic), CKPT_VAL("e_kinetic", &e->kinetic),
      CKPT_VAL("e_hourglass", &e->hourglass), CKPT_VAL("e_viscous", &e->viscous),
      CKPT_VAL("e_external", &e->external), CKPT_VAL("e_balance", &e->balance),
      CKPT_VAL("dt_s", &st->dt_s), CKPT_VAL("dt_prev_s", &st->dt_prev_s),
      CKPT_VAL("dt_limit", &st->dt_limit), CKPT_VAL("dt_cell", &st->dt_cell),
      CKPT_VAL("steps", &st->steps), CKPT_VAL("history_n", &h->n),
      CKPT_ARR("cg_coarse", st->cg_coarse, (size_t)mech_internal_cg_coarse_size(st->g)),
      CKPT_VAL("cg_coarse_ok", &st->cg_coarse_ok),
      CKPT_ARR("pz_f", st->pz_f, n3), CKPT_VAL("pz_fok", &st->pz_fok),
      CKPT_VAL("pz_amp", &st->pz_amp), CKPT_VAL("pz_hint_prev", &st->pz_hint_prev),
  };
  int rc = ckpt_table(io, group, t, sizeof t / sizeof *t);
  if (rc) return rc;
  /* the history's length is known only now */
  if (!io->write && (h->n < 0 || history_reserve(h, h->n)))
    return ns_err(io->err, "%s: %s/history_n = %td is not a history length", io->path, group,
                  h->n), io->failed = 1, NS_ERR_INPUT;
  const size_t hn = (size_t)h->n;
  const CkptField ht[] = {
      CKPT_ARR("history/time_s", h->time_s, hn),
      CKPT_ARR("history/applied_displacement_m", h->applied_displacement_m, hn),
      CKPT_ARR("history/pressure_Pa", h->pressure_Pa, hn),
      CKPT_ARR("history/reaction_force_N", h->reaction_force_N, hn),
      CKPT_ARR("history/iterations", h->iterations, hn),
      CKPT_ARR("history/e_internal_J", h->e_internal_J, hn),
      CKPT_ARR("history/e_elastic_J", h->e_elastic_J, hn),
      CKPT_ARR("history/e_plastic_J", h->e_plastic_J, hn),
      CKPT_ARR("history/e_kinetic_J", h->e_kinetic_J, hn),
      CKPT_ARR("history/e_hourglass_J", h->e_hourglass_J, hn),
      CKPT_ARR("history/e_viscous_J", h->e_viscous_J, hn),
      CKPT_ARR("history/w_external_J", h->w_external_J, hn),
      CKPT_ARR("history/e_balance_J", h->e_balance_J, hn),
  };
  return ckpt_table(io, group, ht, sizeof ht / sizeof *ht);
}
