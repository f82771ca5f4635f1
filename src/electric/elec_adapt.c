/* Adaptive membrane step (numerics.dt_control = adaptive): the step length chosen from an
 * embedded local error estimate of the TR-BDF2 cable step, accepted or rejected, the state
 * restored exactly on a rejection. Kept apart from elec.c so that the step itself (gates,
 * currents, cable) stays one code path for both modes: elec_step does the step, this file
 * only picks its length and judges it.
 *
 * The estimate (Hosea & Shampine 1996, "Analysis and implementation of TR-BDF2", Appl. Numer.
 * Math. 20:21-37). TR-BDF2 with gamma = 2 - sqrt 2 is the 3-stage ESDIRK with stage slopes
 * z0 = h f(V0), z_tr = h f(Vg), z_bdf = h f(V1) and
 *   Vg = V0 + d (z0 + z_tr),   V1 = V0 + w (z0 + z_tr) + d z_bdf,   d = gamma/2, w = sqrt2/4;
 * their third-order companion is V1^ = V0 + (1-w)/3 z0 + (w + 1/3) z_tr + d/3 z_bdf (the
 * same weights as ode23tb and its ports, e.g. scipy-style TRBDF2 implementations, found with
 * the search tool), so the local error of V1 is
 *   est = V1 - V1^ = (4w - 1)/3 z0 - 1/3 z_tr + 2d/3 z_bdf.
 * z_tr and z_bdf follow from the stage relations, so only z0 needs the operator:
 *   est = 4w/3 z0 - (1 + 2w)/(3d) (Vg - V0) + 2/3 (V1 - V0)
 * (step start, TR stage, BDF2 result; zero for V linear in t, and equal to the true local
 * error C h^3 V''' for f = f(t), C = 0.0404: tests/test_elec_adapt.c). As Hosea & Shampine
 * do, the estimate is filtered by (I - d h J)^-1 (J the step's Jacobian, here
 * -C^-1 (A + G)): without it a stiff diffusion mode, which TR-BDF2 damps correctly, would show
 * an error of order h lambda and force steps down to the explicit limit. The filter is one
 * more backward-Euler solve of length d h = gamma h / 2, the same pivots as the two stages.
 *
 * What it covers: V of every node, for the cable step at the step's frozen gates and
 * linearised current. Not estimated: the gates' own Rush-Larsen error and the splitting lag
 * (gates advanced at V0); the global error against a converged reference is measured in
 * docs/studies/adaptive-step.md. Control: error per step in the max norm against
 * numerics.dt_atol_mV, h_new = h min(FAC_MAX, max(FAC_MIN, SAFETY err^-1/3)) (local error
 * O(h^3)), no growth right after a rejection, clamped to [dt_min_us, dt_max_us]. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "elec_adapt_impl.h"

int elec_adapt_create(Elec *e, const Scene *s, NsError *err) {
  if (s->numerics.dt_control != NS_DT_ADAPTIVE) return NS_OK;
  if (e->patch || e->method != CABLE_TRBDF2) {
    ns_err(err, "[numerics] dt_control = adaptive needs the cable model with cable.method = "
           "trbdf2 (its error estimate is TR-BDF2's)");
    return NS_ERR_INPUT;
  }
  ElecAdapt *a = calloc(1, sizeof *a);
  if (!(e->adapt = a)) return NS_ERR_MEMORY;
  a->atol = s->numerics.dt_atol_mV;
  a->h_min = s->numerics.dt_min_us * 1e-3, a->h_max = s->numerics.dt_max_us * 1e-3;
  a->h = fmin(fmax(e->dt, a->h_min), a->h_max);
  const ptrdiff_t nn = (ptrdiff_t)e->cable.nf * e->cable.ld, np = e->ms.n;
  double **f[] = {&a->v0, &a->vg, &a->z, &a->est};
  for (int i = 0; i < 4; i++)
    if (!(*f[i] = ns_alloc_double(nn))) return NS_ERR_MEMORY;
  for (int q = 0; q < SV_N_ALL; q++)
    if (!(a->save[q] = ns_alloc_double(q < SV_NP ? (np > 0 ? np : 1) : nn))) return NS_ERR_MEMORY;
  return NS_OK;
}

void elec_adapt_destroy(ElecAdapt *a) {
  if (!a) return;
  ns_free(a->v0), ns_free(a->vg), ns_free(a->z), ns_free(a->est);
  for (int q = 0; q < SV_N_ALL; q++) ns_free(a->save[q]);
  free(a);
}

int elec_adaptive(const Elec *e) { return e->adapt != NULL; }

double *elec_adapt_vg(Elec *e) { return e->adapt ? e->adapt->vg : NULL; }

/* Everything elec_step writes that outlives the step (the rest is refilled before use). */
static void state_arrays(Elec *e, double *arr[SV_N_ALL], size_t len[SV_N_ALL]) {
  /* with patch groups the groups' state is what steps (no re-forming inside one step) */
  const int grp = e->grp.on;
  MembraneState *ms = grp ? &e->grp.s : &e->ms;
  double *p[SV_N_ALL] = {ms->m, ms->h, ms->nk, ms->cls ? ms->m_ls : NULL,
                         ms->cls ? ms->h_ls : NULL, ms->I, ms->G, grp ? e->grp.v : e->v_patch,
                         e->v, e->cable.invc};
  const size_t np = (size_t)ms->n, nn = (size_t)e->cable.nf * e->cable.ld;
  for (int q = 0; q < SV_N_ALL; q++) arr[q] = p[q], len[q] = q < SV_NP ? np : nn;
}

void elec_adapt_save_restore(Elec *e, int save) {
  double *arr[SV_N_ALL];
  size_t len[SV_N_ALL];
  state_arrays(e, arr, len);
  for (int q = 0; q < SV_N_ALL; q++) {
    if (!arr[q] || !len[q]) continue;
    if (save) memcpy(e->adapt->save[q], arr[q], len[q] * sizeof(double));
    else memcpy(arr[q], e->adapt->save[q], len[q] * sizeof(double));
  }
  if (!save && e->grp.on) e->grp.stale = e->grp.v_stale = 1; /* the groups' state is newer */
}

/* The filtered estimate of the step just taken (V0 in a->v0, the TR stage in a->vg, V1 in
 * e->v, e->src and e->gnode as the step used them), max over the nodes of |est| / atol. */
double elec_adapt_estimate(Elec *e, double h) {
  ElecAdapt *a = e->adapt;
  Cable *c = &e->cable;
  const double w = sqrt(2.0) / 4.0, d = (2.0 - sqrt(2.0)) / 2.0;
  const double k0 = 4.0 * w / 3.0, kg = (1.0 + 2.0 * w) / (3.0 * d), k1 = 2.0 / 3.0;
  const ptrdiff_t ld = c->ld, nn = (ptrdiff_t)c->nf * ld;
  /* z0 = h C^-1 r(V0): one forward-Euler application from V0 (the linearised term is 0 there) */
  memcpy(a->z, a->v0, (size_t)nn * sizeof(double));
  if (cable_kernel_fe(&c->op, e->src, h, a->z, c->halo)) return INFINITY;
  /* raw estimate, times C/(d h): the right-hand side of the filter solve */
  for (ptrdiff_t i = 0; i < nn; i++) {
    const double v0 = a->v0[i];
    const double raw = k0 * (a->z[i] - v0) - kg * (a->vg[i] - v0) + k1 * (e->v[i] - v0);
    a->z[i] = raw / (d * h * c->invc[i]);
    a->est[i] = 0.0;
  }
  /* (C/(d h) + A + G) est = C/(d h) raw: a backward-Euler delta step from 0 with the source
   * z and no boundary potential (the operator with v_bc = 0 is the matrix alone) */
  CableOp op = c->op;
  op.v_bc = 0.0;
  if (cable_kernel_theta_lin(&op, a->z, e->linearized ? e->gnode : NULL, d * h, 1.0, a->est,
                             c->ws_theta))
    return INFINITY;
  double m = 0.0;
  for (int f = 0; f < c->nf; f++)
    for (int k = 0; k < c->n; k++) m = fmax(m, fabs(a->est[f * ld + k]));
  return m / a->atol;
}

/* The first stimulus pulse edge after t (INFINITY: none). */
double elec_next_event(const Elec *e, double t) {
  double next = INFINITY;
  if (!e->have_stim) return next;
  const CableStimSpec *sp = &e->stim.spec;
  const double eps = 1e-12 * fmax(1.0, fabs(t));
  for (int p = 0; p < sp->npulse; p++) {
    const double edge[2] = {sp->pulse[p].start_ms, sp->pulse[p].start_ms + sp->pulse[p].duration_ms};
    for (int j = 0; j < 2; j++)
      if (edge[j] > t + eps) next = fmin(next, edge[j]);
  }
  return next;
}

void elec_adapt_counts(const Elec *e, long *accepted, long *rejected, long *forced, double *h) {
  const ElecAdapt *a = e->adapt;
  *accepted = a ? a->accepted : 0, *rejected = a ? a->rejected : 0;
  *forced = a ? a->forced : 0, *h = a ? a->h : e->dt;
}

/* The controller's state: the next step length, the last one and the counters (a resume
 * goes on bit for bit). Only adaptive scenes have the table. */
int elec_adapt_state_io(Elec *e, CkptIO *io) {
  ElecAdapt *a = e->adapt;
  if (!a) return NS_OK;
  const CkptField t[] = {
      CKPT_VAL("h", &a->h), CKPT_VAL("after_reject", &a->after_reject),
      CKPT_VAL("accepted", &a->accepted), CKPT_VAL("rejected", &a->rejected),
      CKPT_VAL("forced", &a->forced), CKPT_VAL("err_last", &a->err_last),
      CKPT_VAL("h_last", &e->h_last), /* the staggered gates' next step depends on it */
  };
  return ckpt_table(io, "/state/elec_adapt", t, sizeof t / sizeof *t);
}
