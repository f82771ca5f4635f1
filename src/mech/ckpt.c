/* The mechanics state in a checkpoint: every field the solvers carry from one call of
 * mech_advance to the next. Left out because they are rebuilt identically from the scene:
 * the parameters and material tables (p, matk: the temporary edits of qs_mass_safety and
 * matk inside a solve are undone before it returns), the surface node list, region, the
 * per-call scratch (layer_sums, rpart) and the FAS hierarchy (rebuilt on first use; each
 * solve resets its iterates). sig/sig_n etc. are swapped by pointer at each commit, so they
 * are saved by role, not by buffer. The same table, to memory, is the undo copy the driver
 * takes before each mech_advance (src/sim_mech.c, a stop request in mid-solve). */
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"
#include "nervesim/checkpoint.h"

int mech_state_io(MechState *st, CkptIO *io, const char *group) {
  const size_t n3 = 3 * (size_t)st->ns, c6 = 6 * (size_t)st->cs, c1 = (size_t)st->cs;
  const size_t nn = (size_t)st->ns;
  MechEnergies *e = &st->rec.en;
  MechHistory *h = &st->rec.hist;
  const CkptField t[] = {
      CKPT_FIN("u", st->fld.u, n3), CKPT_ARR("v", st->fld.v, n3), CKPT_ARR("r", st->fld.r, n3),
      CKPT_ARR("rprev", st->fld.rprev, n3), CKPT_FIN("u_n", st->fld.u_n, n3),
      CKPT_ARR("u_nm1", st->fld.u_nm1, n3), CKPT_ARR("r_n", st->fld.r_n, n3),
      CKPT_ARR("fext", st->fld.fext, n3), CKPT_ARR("fext_n", st->fld.fext_n, n3),
      CKPT_ARR("frel", st->fld.frel, n3), CKPT_ARR("cg_rold", st->cg.rold, n3),
      CKPT_ARR("minv", st->fld.minv, nn), CKPT_ARR("mass", st->fld.mass, nn), CKPT_ARR("diag", st->fld.diag, nn),
      CKPT_ARR("bc", st->fld.bc, nn),
      CKPT_ARR("sig", st->fld.sig, c6), CKPT_FIN("sig_n", st->fld.sig_n, c6), CKPT_ARR("eig", st->fld.eig, c6),
      CKPT_ARR("eig_n", st->fld.eig_n, c6), CKPT_ARR("be", st->fld.be, c6), CKPT_ARR("be_n", st->fld.be_n, c6),
      CKPT_ARR("ep", st->fld.ep, c1), CKPT_FIN("ep_n", st->fld.ep_n, c1), CKPT_ARR("q", st->fld.q, c1),
      CKPT_ARR("q_n", st->fld.q_n, c1), CKPT_ARR("rho_cell", st->fld.rho_cell, c1),
      CKPT_VAL("eig_used", &st->fld.eig_used), CKPT_VAL("u_saved", &st->dyn.u_saved),
      CKPT_VAL("last_residual", &st->qs.last_residual), CKPT_VAL("fref_max", &st->rec.fref_max),
      CKPT_VAL("w_ext_max", &st->rec.w_ext_max),
      CKPT_VAL("energy_scale", &st->dyn.energy_scale),
      CKPT_ARR("dyn_w_new", st->dyn.w_new, 4),
      CKPT_VAL("dyn_w_pred", &st->dyn.w_pred), CKPT_VAL("time_s", &st->load.time_s),
      CKPT_VAL("lambda_n", &st->load.lambda_n), CKPT_VAL("lambda_prev", &st->qs.lambda_prev),
      CKPT_VAL("release_lambda", &st->load.release_lambda), CKPT_VAL("released", &st->load.released),
      CKPT_VAL("have_prev_inc", &st->qs.have_prev_inc), CKPT_VAL("prev_eig_only", &st->qs.prev_eig_only),
      CKPT_ARR("deig_prev", st->fld.deig_prev, c6),
      CKPT_VAL("strain_per_load", &st->qs.strain_per_load), CKPT_VAL("damping_c", &st->relax.damping_c),
      CKPT_VAL("e_internal", &e->internal), CKPT_VAL("e_elastic", &e->elastic),
      CKPT_VAL("e_plastic", &e->plastic), CKPT_VAL("e_kinetic", &e->kinetic),
      CKPT_VAL("e_hourglass", &e->hourglass), CKPT_VAL("e_viscous", &e->viscous),
      CKPT_VAL("e_external", &e->external), CKPT_VAL("e_jump", &e->jump), CKPT_VAL("e_balance", &e->balance),
      CKPT_VAL("dt_s", &st->dyn.dt_s), CKPT_VAL("dt_prev_s", &st->dyn.dt_prev_s),
      CKPT_VAL("dt_limit", &st->dyn.dt_limit), CKPT_VAL("dt_limit0", &st->dyn.dt_limit0),
      CKPT_VAL("dt_cell", &st->dyn.dt_cell),
      CKPT_VAL("steps", &st->dyn.steps), CKPT_VAL("history_n", &h->n),
      CKPT_ARR("cg_coarse", st->cg.coarse, (size_t)st->cg.coarse_n),
      CKPT_VAL("cg_coarse_ok", &st->cg.coarse_ok),
      CKPT_ARR("pz_f", st->cg.pz_f, n3), CKPT_VAL("pz_fok", &st->cg.pz_fok),
      CKPT_VAL("pz_amp", &st->cg.pz_amp), CKPT_VAL("pz_hint_prev", &st->cg.pz_hint_prev),
  };
  int rc = ckpt_table(io, group, t, sizeof t / sizeof *t);
  if (rc) return rc;
  /* a memory copy (the driver's undo of an interrupted mech_advance) leaves the history out:
   * it is only appended to, so putting history_n back drops what the interrupted call added */
  if (io->mem) return NS_OK;
  /* the history's length is known only now */
  if (!io->write && (h->n < 0 || mech_history_reserve(h, h->n)))
    return ns_err(io->err, "%s: %s/history_n = %td is not a history length", io->path, group,
                  h->n), io->failed = 1, NS_ERR_INPUT;
  const size_t hn = (size_t)h->n;
  /* an empty history has no columns to store (their buffers may not exist yet: a resumed
   * state allocates them on the first row), so a checkpoint of it does not depend on that */
  if (hn == 0) return NS_OK;
  CkptField ht[MECH_H_NCOL];
  char names[MECH_H_NCOL][64];
  for (int q = 0; q < MECH_H_NCOL; q++) {
    snprintf(names[q], sizeof names[q], "history/%s", mech_history_columns[q].name);
    ht[q] = CKPT_ARR(names[q], h->col[q], hn);
  }
  return ckpt_table(io, group, ht, sizeof ht / sizeof *ht);
}
