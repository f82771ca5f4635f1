/* The electrical side of a scene: membrane patches (HH with strain-dependent channels) on
 * every cut cell, one cable per fibre along z, the stimulus, probes, spikes and conduction
 * velocity. Operator splitting per membrane step dt: gates and ionic currents at frozen V
 * (membrane kernel), then the cable advances V over dt with the currents frozen (explicit,
 * RKL2 or implicit), or, with numerics.current_coupling = linearized, with the current
 * linearised about the step start, I^n + G (V - V^n), G = dI/dV at the new gates (patch
 * conductance x area per node on the implicit diagonal). I is linear in V at frozen gates,
 * so that is exact for the step's gates: the only splitting left is that the gates see V^n.
 * With rl gates read as staggered (gates advanced at V^n are the gates of t^n + dt/2, Hines
 * 1984) and the cn cable, the current is then the midpoint current: second order, NEURON's
 * secondorder scheme; with implicit (backward Euler) it stays first order (measured: about
 * the explicit current's error, perf/WORKPRECISION.md). Patches of one slice share the
 * slice's V (the cross-section is isopotential: its radial time constant is nanoseconds,
 * docs/design.md §2); each keeps its own gates and strain. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "elec_impl.h"
#include "patch.h"
#include "nervesim/common.h"

/* What evolves: the cable potentials, the gates and currents of every patch, the strains the
 * mechanics last sent, the C(V)-scaled 1/C, probe buffers, spike detectors and CV probes.
 * Everything else is rebuilt from the scene by elec_create (src, istim and the cable's work
 * buffers are refilled before each use). */
int elec_state_io(Elec *e, CkptIO *io) {
  if (e->patch) return patch_state_io(e, io);
  /* the per-patch arrays are the record: scattered before a write, regrouped after a read */
  if (io->write) elec_groups_sync(e);
  else e->grp.stale = e->grp.v_stale = 0; /* what the read brings is newer than the groups */
  MembraneState *ms = &e->ms;
  const size_t np = (size_t)ms->n, nn = (size_t)e->cable.nf * e->cable.ld, npr = (size_t)e->nprobe;
  const size_t nf = (size_t)e->cable.nf;
  const CkptField t[] = {
      CKPT_FIN("v", e->v, nn), CKPT_ARR("invc", e->cable.invc, nn),
      CKPT_ARR("v_patch", e->v_patch, np),
      CKPT_FIN("m", ms->m, np), CKPT_FIN("h", ms->h, np), CKPT_FIN("n", ms->nk, np),
      CKPT_FIN("m_ls", ms->m_ls, np), CKPT_FIN("h_ls", ms->h_ls, np),
      CKPT_ARR("eps", ms->eps, np), CKPT_ARR("eps_pl", ms->eps_pl, np),
      CKPT_ARR("ac", ms->ac, np),
      CKPT_ARR("vprof", e->vprof, nf * (size_t)e->nz * (size_t)e->cap),
      CKPT_ARR("I", ms->I, np), CKPT_ARR("G", ms->G, np),
      CKPT_VAL("steps", &e->steps), CKPT_VAL("nsamp", &e->nsamp),
      CKPT_ARR("samples", e->samples, npr * NQ * e->cap), CKPT_ARR("v_prev", e->v_prev, npr),
      CKPT_ARR("spike_times", e->spike_times, npr * SPIKE_CAP),
      CKPT_MEMBER("spike_armed", e->spk, armed, npr), CKPT_MEMBER("spike_count", e->spk, count, npr),
      CKPT_MEMBER("cv_started", e->cv, started, nf), CKPT_MEMBER("cv_have0", e->cv, have[0], nf),
      CKPT_MEMBER("cv_have1", e->cv, have[1], nf), CKPT_MEMBER("cv_t_prev", e->cv, t_prev, nf),
      CKPT_MEMBER("cv_v_prev0", e->cv, v_prev[0], nf), CKPT_MEMBER("cv_v_prev1", e->cv, v_prev[1], nf),
      CKPT_MEMBER("cv_t_cross0", e->cv, t_cross[0], nf),
      CKPT_MEMBER("cv_t_cross1", e->cv, t_cross[1], nf),
  };
  int rc = ckpt_table(io, "/state/elec", t, sizeof t / sizeof *t);
  if (rc) return rc;
  if (!io->write) elec_groups_form(e);
  return elec_adapt_state_io(e, io);
}
double elec_dt_ms(const Elec *e) { return e->dt; }

void elec_update_trauma(Elec *e) {
  if (e->patch) return; /* its AC is fixed by the prescribed strain */
  const MembraneState *ms = &e->ms;
  int changed = 0;
  for (ptrdiff_t i = 0; i < e->g->patches.n; i++)
    if (ms->ac[i] < e->ac_target[i] &&
        membrane_law_strain(ms->eps[i], e->mp.law_plastic ? ms->eps_pl[i] : 0.0) >= e->trauma_strain)
      ms->ac[i] = e->ac_target[i], changed = 1;
  if (changed) elec_groups_form(e); /* an input changed: traumatised patches split off */
}

SliceMean elec_slice_mean(const Elec *e, int f, int k) {
  const Patches *p = &e->g->patches;
  const MembraneState *ms = &e->ms;
  const int grp = e->grp.on; /* the gates are the groups' (per-patch ones may lag) */
  const MembraneState *gs = grp ? &e->grp.s : ms;
  SliceMean r = {0};
  for (ptrdiff_t i = p->slice_start[(ptrdiff_t)f * e->nz + k]; i < p->slice_start[(ptrdiff_t)f * e->nz + k + 1]; i++) {
    double a = e->area_cm2[i];
    const ptrdiff_t j = grp ? e->grp.of[i] : i;
    MembraneStrainEffect se = membrane_strain_law(&e->mp, ms->eps[i], ms->eps_pl[i]);
    r.gNa += a * ms->gNa[i], r.gK += a * ms->gK[i], r.gL += a * ms->gL[i], r.cm += a * ms->cm[i];
    r.m += a * gs->m[j], r.h += a * gs->h[j], r.n += a * gs->nk[j];
    r.ENa += a * se.E_Na_mV, r.EK += a * se.E_K_mV, r.ac += a * ms->ac[i];
    r.eps += a * ms->eps[i], r.eps_pl += a * ms->eps_pl[i], r.area += a;
  }
  if (r.area > 0) {
    double inv = 1.0 / r.area;
    r.gNa *= inv, r.gK *= inv, r.gL *= inv, r.cm *= inv, r.m *= inv, r.h *= inv, r.n *= inv;
    r.ENa *= inv, r.EK *= inv, r.ac *= inv, r.eps *= inv, r.eps_pl *= inv;
  }
  return r;
}

/* Each slice starts at its own membrane's rest, which is not the coupled cable's when slices
 * differ: a myelinated fibre's internode slices (passive, -54.4 mV) against its nodes (-65 mV)
 * gave a 10 mV transient over the first milliseconds and 0.04 mV of drift still at 20 ms, under
 * the load's onset and the first stimulus. So the scene's own stepping runs settle_ms before
 * t = 0, unstimulated and before any coupling exists (uniform fibres are at rest already: it
 * is skipped for them). */
static int settle(Elec *e, double settle_ms, NsError *err) {
  /* all slices at one rest: that uniform state is the cable's rest already (no axial current),
   * and the stepping would only cost time (a squid axon's 50 ms: 5x its run) */
  const ptrdiff_t ld = e->cable.ld;
  double vmin = INFINITY, vmax = -INFINITY;
  for (int f = 0; f < e->cable.nf; f++)
    for (int k = 0; k < e->nz; k++)
      vmin = fmin(vmin, e->v[f * ld + k]), vmax = fmax(vmax, e->v[f * ld + k]);
  if (vmax - vmin <= 1e-9) return NS_OK;
  const long n = (long)ceil(settle_ms / e->dt - 1e-9);
  const int stim = e->have_stim;
  NsTimers tm = {0};
  e->have_stim = 0;
  int rc = NS_OK;
  for (long i = 0; i < n && !rc; i++)
    rc = elec_step(e, (double)(i - n) * e->dt, (double)(i + 1 - n) * e->dt, &tm, err);
  e->have_stim = stim;
  e->steps = 0;
  if (rc) {
    char m[NS_ERR_MAX];
    snprintf(m, sizeof m, "%s", err->msg);
    ns_err(err, "settling to rest before t = 0 (numerics.settle_ms): %s", m);
  }
  return rc;
}

/* Node capacitance per area and membrane area from the slice's patches. */
static int node_membrane(const Elec *e, double **cm_node, double **area_node) {
  int nf = e->g->bundle.nfibre, nz = e->nz;
  *cm_node = malloc((size_t)nf * nz * sizeof(double));
  *area_node = malloc((size_t)nf * nz * sizeof(double));
  if (!*cm_node || !*area_node) return NS_ERR_MEMORY;
  for (int f = 0; f < nf; f++)
    for (int k = 0; k < nz; k++) {
      SliceMean sm = elec_slice_mean(e, f, k);
      (*cm_node)[f * nz + k] = sm.cm;
      (*area_node)[f * nz + k] = sm.area;
    }
  return NS_OK;
}

/* Probe buffers, spike detectors and CV probes, part of elec_create. */
static int elec_setup_probes(Elec *e, const Scene *s) {
  int nf = e->g->bundle.nfibre;
  e->nprobe = s->output.probe_fibres.n ? s->output.probe_fibres.n : nf;
  e->probe_fibre = calloc((size_t)e->nprobe, sizeof(int));
  e->probe_node = calloc((size_t)e->nprobe, sizeof(int));
  e->cap = (int)(s->scene.t_end_ms / s->output.probe_interval_ms) + 3;
  if (e->patch && patch_alloc_samples(e->patch, e->cap)) return NS_ERR_MEMORY;
  e->samples = calloc((size_t)e->nprobe * NQ * e->cap, sizeof(double));
  e->v_prev = calloc((size_t)e->nprobe, sizeof(double));
  e->spk = calloc((size_t)e->nprobe, sizeof *e->spk);
  e->spike_times = calloc((size_t)e->nprobe * SPIKE_CAP, sizeof(double));
  e->cv = calloc((size_t)nf, sizeof *e->cv);
  e->vprof = ns_alloc_double((ptrdiff_t)nf * e->nz * e->cap);
  if (!e->vprof || !e->probe_fibre || !e->probe_node || !e->samples || !e->v_prev || !e->spk ||
      !e->spike_times || !e->cv)
    return NS_ERR_MEMORY;
  int k = (int)(s->output.probe_z_fraction * e->nz);
  if (k >= e->nz) k = e->nz - 1;
  for (int i = 0; i < e->nprobe; i++) {
    e->probe_fibre[i] = s->output.probe_fibres.n ? (int)s->output.probe_fibres.v[i] - 1 : i;
    e->probe_node[i] = k;
    membrane_spike_init(&e->spk[i], e->spike_times + (ptrdiff_t)i * SPIKE_CAP, SPIKE_CAP);
    e->v_prev[i] = e->patch ? patch_voltage(e) : e->v[e->probe_fibre[i] * e->cable.ld + k];
  }
  if (e->patch) return NS_OK; /* no cable: no conduction velocity */
  for (int f = 0; f < nf; f++) cable_cv_probe_init(&e->cv[f], &e->cable, f, 0.0, 0.25, 0.75);
  return NS_OK;
}

int elec_create(Elec **out, const Scene *s, const Geometry *g, NsError *err) {
  Elec *e = calloc(1, sizeof *e);
  *out = e;
  if (!e) return NS_ERR_MEMORY;
  e->g = g;
  e->nz = g->grid.nz;
  e->dt = e->h_last = s->numerics.dt_us * 1e-3;
  e->t_end = s->scene.t_end_ms;
  ElecEnums en;
  if (elec_enums(&en, s, err)) return NS_ERR_INPUT;
  e->scheme = en.gates;
  e->fast = s->numerics.fast_kernels;
  e->method = en.method;
  e->linearized = s->numerics.current_coupling == NS_COUPLING_LINEARIZED ||
                  (s->numerics.current_coupling == NS_COUPLING_AUTO &&
                   cable_method_implicit(e->method));
  elec_membrane_params(&e->mp, s);
  e->alpha_mV2 = e->mp.alpha_per_mV2;
  if (s->electrical.model == NS_MODEL_PATCH) { /* one patch: no cable, the geometry unused */
    int rc = patch_create(e, s, err);
    return rc ? rc : elec_setup_probes(e, s);
  }
  ptrdiff_t np = g->patches.n;
  int rc = membrane_state_init(&e->ms, np, s->membrane.AC > 0);
  if (rc) return ns_err(err, "membrane: out of memory for %td patches", np), rc;
  e->v_patch = ns_alloc_double(np);
  e->area_cm2 = ns_alloc_double(np);
  e->ac_target = ns_alloc_double(np);
  if (!e->v_patch || !e->area_cm2 || !e->ac_target) return NS_ERR_MEMORY;
  /* onset = start: every traumatised patch carries AC from t = 0 (any strain passes) */
  e->trauma_strain = s->membrane.trauma_onset == NS_TRAUMA_START ? -INFINITY
                                                                 : s->membrane.trauma_strain;
  if ((rc = elec_patch_parameters(e, s, err))) return rc;
  elec_update_trauma(e);
  double *cm_node = NULL, *area_node = NULL;
  rc = node_membrane(e, &cm_node, &area_node);
  if (!rc) rc = elec_cable_from_geometry(&e->cable, s, g, cm_node, area_node, err);
  free(cm_node);
  free(area_node);
  if (rc) return rc;
  ptrdiff_t nn = (ptrdiff_t)e->cable.nf * e->cable.ld;
  e->v = ns_alloc_double(nn), e->src = ns_alloc_double(nn);
  e->istim = ns_alloc_double(nn), e->cscale = ns_alloc_double(nn);
  if (!e->v || !e->src || !e->istim || !e->cscale) return NS_ERR_MEMORY;
  if (e->linearized && !(e->gnode = ns_alloc_double(nn))) return NS_ERR_MEMORY;
  /* Each node starts at the resting potential of its own slice's membrane (a pure function of
   * the slice's means: a root found for means equal to the bit is reused, from a few recent
   * ones; a uniform fibre's slices take two or three values that differ in the last bits (the
   * slices' lengths do), and the search cost 0.5 s of a 5 mm axon's setup) */
  enum { NRC = 8 };
  double rc_in[NRC][6], rc_v[NRC];
  int nrc = 0;
  for (int f = 0; f < e->cable.nf; f++)
    for (int k = 0; k < e->nz; k++) {
      SliceMean sm = elec_slice_mean(e, f, k);
      const double in[6] = {sm.gNa, sm.gK, sm.gL, sm.ac, sm.eps, sm.eps_pl};
      int c = 0;
      while (c < nrc && c < NRC && memcmp(in, rc_in[c], sizeof in)) c++;
      double vr;
      if (c < nrc && c < NRC) vr = rc_v[c];
      else {
        vr = membrane_rest_potential(&e->mp, sm.gNa, sm.gK, sm.gL, sm.ac, sm.eps, sm.eps_pl);
        memcpy(rc_in[nrc % NRC], in, sizeof in), rc_v[nrc % NRC] = vr, nrc++;
      }
      if (!isfinite(vr)) {
        ns_err(err, "membrane: fibre #%d slice %d has no stable resting potential in "
                "[-150, 60] mV (check E_*_mV, conductances and the prescribed strain)", f + 1, k);
        return NS_ERR_INPUT;
      }
      e->v[f * e->cable.ld + k] = vr;
    }
  for (ptrdiff_t i = 0; i < np; i++)
    e->v_patch[i] = e->v[g->patches.fibre[i] * e->cable.ld + g->patches.k[i]];
  membrane_state_set_steady(&e->ms, &e->mp, e->v_patch);
  if ((rc = elec_groups_init(e, s->numerics.patch_groups)))
    return ns_err(err, "membrane: out of memory for the patch groups"), rc;
  elec_groups_form(e);
  if ((rc = elec_setup_stimulus(e, s, err))) return rc;
  if (s->stimulus.kind == NS_STIM_POINT)
    snprintf(e->stim_text, sizeof e->stim_text, "stimulus.point_nA = %g", s->stimulus.point_nA);
  else if (s->stimulus.kind == NS_STIM_GAUSSIAN_VOLTAGE)
    snprintf(e->stim_text, sizeof e->stim_text, "stimulus.amplitude_mV = %g",
             s->stimulus.amplitude_mV);
  else
    snprintf(e->stim_text, sizeof e->stim_text, "stimulus.amplitude_uA_cm2 = %g",
             s->stimulus.amplitude_uA_cm2);
  if (e->method == CABLE_EXPLICIT && (rc = cable_check_dt(&e->cable, e->dt, err))) return rc;
  if ((rc = settle(e, s->numerics.settle_ms, err))) return rc;
  if ((rc = elec_adapt_create(e, s, err))) return rc;
  return elec_setup_probes(e, s);
}

void elec_destroy(Elec *e) {
  if (!e) return;
  membrane_state_fini(&e->ms);
  elec_groups_fini(e);
  patch_destroy(e->patch);
  elec_adapt_destroy(e->adapt);
  cable_fini(&e->cable);
  if (e->have_stim) cable_stim_destroy(&e->stim);
  ns_free(e->v), ns_free(e->src), ns_free(e->istim), ns_free(e->cscale), ns_free(e->gnode);
  ns_free(e->v_patch), ns_free(e->area_cm2), ns_free(e->ac_target);
  free(e->probe_fibre), free(e->probe_node), free(e->samples), free(e->v_prev);
  free(e->spk), free(e->spike_times), free(e->cv);
  ns_free(e->vprof);
  free(e);
}

static void gather_patch_voltage(ptrdiff_t n, const int16_t *restrict fibre,
                                 const int32_t *restrict k, ptrdiff_t ld,
                                 const double *restrict v, double *restrict vp) {
#pragma omp parallel for simd default(none) shared(n, fibre, k, ld, v, vp) schedule(static) \
    if (n > 16384) /* below that a parallel region costs more than the loop */
  for (ptrdiff_t i = 0; i < n; i++) vp[i] = v[fibre[i] * ld + k[i]];
}

const double *elec_patch_voltage(Elec *e) {
  const Patches *p = &e->g->patches;
  gather_patch_voltage(p->n, p->fibre, p->k, e->cable.ld, e->v, e->v_patch);
  e->grp.v_stale = 0; /* newer than the groups' V */
  return e->v_patch;
}

void elec_set_patch_strains(Elec *e, const double *eps_total, const double *eps_plastic) {
  const size_t n = (size_t)e->ms.n * sizeof(double);
  if (e->grp.want && n && !memcmp(e->ms.eps, eps_total, n) && !memcmp(e->ms.eps_pl, eps_plastic, n))
    return; /* the same strains: the groups stand */
  membrane_state_set_strains(&e->ms, eps_total, eps_plastic);
  elec_groups_form(e); /* patches whose strains now differ split */
}

/* The membrane kernel over all patches, or once per patch group. */
static ptrdiff_t membrane_step(Elec *e, MembraneGates scheme, double dt_ms) {
  if (e->grp.on) return elec_groups_step(e, scheme, dt_ms);
  const Patches *p = &e->g->patches;
  gather_patch_voltage(p->n, p->fibre, p->k, e->cable.ld, e->v, e->v_patch);
  return membrane_state_step(&e->ms, &e->mp, scheme, e->fast, dt_ms, e->v_patch);
}

/* ---- membrane faults (README "Faults") ------------------------------------------------ *
 * The kernel counts the patches that fail its checks (a gate outside [0, 1], NaN included; a
 * non-finite current; a NaN plastic strain) in the reduction of its own loop: one compare per
 * gate per patch and step, no extra pass. Only when that count is non-zero is the place looked
 * for, here, with the same checks in the same order. */
enum { PG_M, PG_H, PG_N, PG_MLS, PG_HLS, PG_NGATE };
static const char *PG_NAME[PG_NGATE] = {"m", "h", "n", "m_ls (left-shifted m)",
                                        "h_ls (left-shifted h)"};

/* The first failed check of patch i: a gate index, PG_NGATE for the current, PG_NGATE + 1
 * for the plastic strain; -1 if it passes. */
static int patch_fault(const MembraneState *ms, ptrdiff_t i) {
  const double g[PG_NGATE] = {ms->m[i], ms->h[i], ms->nk[i], ms->cls ? ms->m_ls[i] : 0.0,
                              ms->cls ? ms->h_ls[i] : 0.0};
  for (int q = 0; q < PG_NGATE; q++)
    if (!(g[q] >= 0 && g[q] <= 1)) return q;
  if (!isfinite(ms->I[i])) return PG_NGATE;
  if (isnan(ms->eps_pl[i])) return PG_NGATE + 1;
  return -1;
}

/* Forward Euler keeps a gate in [0, 1] only while phi dt (alpha + beta) <= 1 (the update is
 * then a convex combination of x and x_inf): that bound in us, at the gate's own potential
 * (V shifted by the strain law, and by LS for the left-shifted gates). */
static double fe_gate_limit_us(const Elec *e, ptrdiff_t i, int q, double V) {
  const MembraneStrainEffect se = membrane_strain_law(&e->mp, e->ms.eps[i], e->ms.eps_pl[i]);
  double Vg = q == PG_N ? V + se.LS_K_mV : V + se.LS_Na_mV + (q >= PG_MLS ? e->mp.LS_mV : 0.0);
  MembraneRates r = membrane_rates(Vg);
  double s = q == PG_M || q == PG_MLS ? r.am + r.bm : q == PG_N ? r.an + r.bn : r.ah + r.bh;
  return 1e3 / (e->mp.phi_T * s);
}

static void membrane_cause(const Elec *e, ptrdiff_t i, int q, char *b, size_t n) {
  const MembraneState *ms = &e->ms;
  const double V = e->v_patch[i], dt_us = e->dt * 1e3;
  if (!isfinite(V))
    snprintf(b, n, "likely cause: the cable potential is not finite (the cable step diverged); "
             "remedy: cable.method = implicit, or a smaller numerics.dt_us (now %g)", dt_us);
  else if (!isfinite(ms->eps[i]) || !isfinite(ms->eps_pl[i]))
    snprintf(b, n, "likely cause: a non-finite strain from the mechanics (eps = %g, eps_pl = "
             "%g); see the mechanics' own report", ms->eps[i], ms->eps_pl[i]);
  else if (q < PG_NGATE && e->scheme == MEMBRANE_GATES_FE) {
    double lim = fe_gate_limit_us(e, i, q, V);
    snprintf(b, n, "likely cause: forward-Euler gates (numerics.gate_scheme = fe) keep %s in "
             "[0, 1] only for dt <= 1/(phi (alpha + beta)) = %.3g us at this V, and "
             "numerics.dt_us = %g; remedy: numerics.gate_scheme = rl (Rush-Larsen, "
             "unconditionally stable) or numerics.dt_us <= %.3g", PG_NAME[q], lim, dt_us, lim);
  } else
    snprintf(b, n, "likely cause: a membrane step too long for the potential it sees "
             "(numerics.dt_us = %g, frozen-current limit 2C/g in `nervesim info`); remedy: a "
             "smaller numerics.dt_us or numerics.current_coupling = linearized", dt_us);
}

static int membrane_trouble(Elec *e, double t0, double t1, NsError *err) {
  elec_groups_sync(e); /* every member has its group's values: the first bad patch is named */
  const MembraneState *ms = &e->ms;
  const Patches *p = &e->g->patches;
  for (ptrdiff_t i = 0; i < ms->n; i++) {
    int q = patch_fault(ms, i);
    if (q < 0) continue;
    const int f = p->fibre[i], k = p->k[i];
    int ci, cj, ck;
    grid_cell_ijk(&e->g->grid, p->cell[i], &ci, &cj, &ck);
    char what[128], cause[512];
    const double gv[PG_NGATE] = {ms->m[i], ms->h[i], ms->nk[i], ms->cls ? ms->m_ls[i] : 0,
                                 ms->cls ? ms->h_ls[i] : 0};
    if (q < PG_NGATE) snprintf(what, sizeof what, "gate %s = %g outside [0, 1]", PG_NAME[q], gv[q]);
    else if (q == PG_NGATE) snprintf(what, sizeof what, "ionic current I = %g uA/cm^2 (NaN/Inf)", ms->I[i]);
    else snprintf(what, sizeof what, "plastic strain eps_pl = %g (NaN)", ms->eps_pl[i]);
    membrane_cause(e, i, q, cause, sizeof cause);
    ns_err(err, "membrane: %s in the step from t = %.6g to %.6g ms, at patch %td (fibre #%d, "
           "slice %d, z = %.4g um, cell %d (i,j,k) = (%d,%d,%d)); V = %g mV, m = %g, h = %g, "
           "n = %g, I = %g uA/cm^2; %s", what, t0, t1, i, f + 1, k,
           1e6 * (e->g->grid.zn[k] + e->g->grid.zn[k + 1]) / 2, p->cell[i], ci, cj, ck,
           e->v_patch[i], ms->m[i], ms->h[i], ms->nk[i], ms->I[i], cause);
    return NS_ERR_NUMERIC;
  }
  /* the kernel counted a fault that the checks above do not see: still a fault */
  ns_err(err, "membrane: the kernel flagged a patch in the step from t = %.6g to %.6g ms but "
         "no gate, current or strain is out of range now (internal inconsistency)", t0, t1);
  return NS_ERR_NUMERIC;
}

/* ---- the physiological band (README "Plausibility checks") ----------------------------- *
 * A finite V beyond +-ELEC_V_BAND_MV is no membrane's: reported as a fault with its place, like
 * the non-finite values above. One max over the nodes per step (nf x nz, far below the
 * membrane's cost); the place is looked for only when it fails. stim: the stimulus was on. */
static int voltage_band(const Elec *e, double t0, double t1, int stim, NsError *err) {
  const ptrdiff_t ld = e->cable.ld;
  double worst = 0;
  for (int f = 0; f < e->cable.nf; f++)
    for (int k = 0; k < e->nz; k++) worst = fmax(worst, fabs(e->v[f * ld + k]));
  if (!(worst > ELEC_V_BAND_MV) || !isfinite(worst)) return NS_OK; /* NaN: the cable's report */
  for (int f = 0; f < e->cable.nf; f++)
    for (int k = 0; k < e->nz; k++) {
      const double v = e->v[f * ld + k];
      if (!(fabs(v) > ELEC_V_BAND_MV)) continue;
      char cause[384];
      if (stim)
        snprintf(cause, sizeof cause, "likely cause: the stimulus is too strong (%s, on in this "
                 "step; a spike needs tens of uA/cm^2), or the step too large (numerics.dt_us = "
                 "%g)", e->stim_text, e->dt * 1e3);
      else
        snprintf(cause, sizeof cause, "likely cause: the step is too large for the membrane "
                 "(numerics.dt_us = %g; see the rise-time check in `nervesim info`), or an "
                 "earlier too strong stimulus (%s)", e->dt * 1e3, e->stim_text);
      ns_err(err, "cable: V = %.4g mV outside the physiological band [-%g, %g] mV in the step "
             "from t = %.6g to %.6g ms, at fibre #%d, slice %d (z = %.4g um); %s", v,
             ELEC_V_BAND_MV, ELEC_V_BAND_MV, t0, t1, f + 1, k,
             1e6 * (e->g->grid.zn[k] + e->g->grid.zn[k + 1]) / 2, cause);
      return NS_ERR_NUMERIC;
    }
  return NS_OK;
}

/* The loop owns time; the step covers exactly [t, t1]. Its own dt when t1 - t is dt to
 * round-off (the arithmetic of a full step stays bit-identical however t was formed: 1e-9 dt,
 * widened by a few ulps of t1 for long runs where n dt itself carries that error), else the
 * shorter t1 - t (the loop's clipped last step). */
static double step_length(const Elec *e, double t, double t1) {
  const double h = t1 - t, tol = 1e-9 * e->dt + 4 * DBL_EPSILON * fabs(t1);
  return e->adapt || fabs(h - e->dt) > tol ? h : e->dt; /* adaptive: every step its own */
}

int elec_step(Elec *e, double t, double t1, NsTimers *tm, NsError *err) {
  const double dt = step_length(e, t, t1);
  if (!(dt > 0)) {
    ns_err(err, "electrical step from t = %.9g to %.9g ms: not a forward step", t, t1);
    return NS_ERR_INPUT;
  }
  if (e->patch) {
    int rc = patch_step(e, t, dt, err);
    if (!rc) e->steps++, e->h_last = dt;
    return rc;
  }
  const Patches *p = &e->g->patches;
  ptrdiff_t ld = e->cable.ld;
  int tmem = ns_timer_id(tm, "membrane"), tcab = ns_timer_id(tm, "cable");
  ns_timer_start(tm, tmem);
  int rl2 = e->scheme == MEMBRANE_GATES_RL2;
  MembraneGates sch = rl2 ? MEMBRANE_GATES_RL : e->scheme;
  /* staggered gates (rl, fe) sit half a step ahead of V: with steps of varying length the
   * gates go from t - h_last/2 to t + dt/2, else they drift off the midpoint by half the
   * change of step (first order); a fixed step keeps its own dt, bit for bit */
  const double dtg = rl2 ? 0.5 * dt : e->adapt ? 0.5 * (e->h_last + dt) : dt;
  ptrdiff_t bad = membrane_step(e, sch, dtg);
  ns_timer_stop(tm, tmem);
  if (bad) return membrane_trouble(e, t, t + (rl2 ? 0.5 : 1.0) * dt, err);
  ns_timer_start(tm, tcab);
  int on = e->have_stim && cable_stim_fill(&e->cable, &e->stim, 1, t, dt, e->istim);
  const double *is = on ? e->istim : NULL;
  if (e->grp.on && e->grp.lumped && e->linearized) /* the groups as patches of their areas */
    cable_kernel_gather_lin(&e->cable.op, e->grp.start, e->grp.area, e->grp.s.I, e->grp.s.G, is,
                            e->src, e->gnode);
  else if (e->grp.on && e->grp.lumped)
    cable_kernel_gather(&e->cable.op, e->grp.start, e->grp.area, e->grp.s.I, is, e->src);
  else if (e->grp.on && e->linearized)
    cable_kernel_gather_lin_grouped(&e->cable.op, p->slice_start, e->grp.of, e->area_cm2,
                                    e->grp.s.I, e->grp.s.G, is, e->src, e->gnode);
  else if (e->grp.on)
    cable_kernel_gather_grouped(&e->cable.op, p->slice_start, e->grp.of, e->area_cm2,
                                e->grp.s.I, is, e->src);
  else if (e->linearized)
    cable_kernel_gather_lin(&e->cable.op, p->slice_start, e->area_cm2, e->ms.I, e->ms.G, is,
                            e->src, e->gnode);
  else
    cable_kernel_gather(&e->cable.op, p->slice_start, e->area_cm2, e->ms.I, is, e->src);
  /* C(V) frozen at the step start (charge form to O(alpha dV^2)): a first-order term even in
   * the second-order scheme, but alpha V dV ~ 1e-5 of C per step here, far below its error */
  if (e->alpha_mV2 > 0) {
    ptrdiff_t nn = (ptrdiff_t)e->cable.nf * ld;
    for (ptrdiff_t i = 0; i < nn; i++) e->cscale[i] = 1.0 + e->alpha_mV2 * e->v[i] * e->v[i];
    cable_scale_capacitance(&e->cable, e->cscale);
  }
  CableStepInfo info;
  /* gnode is NULL unless linearized: then cable_step_lin is cable_step */
  double *vg = elec_adapt_vg(e); /* adaptive: keep the TR stage for the error estimate */
  int rc = vg ? cable_step_trbdf2_keep(&e->cable, e->v, e->src, e->gnode, dt, vg, err)
              : cable_step_lin(&e->cable, e->v, e->src, e->gnode, dt, e->method, &info, err);
  ns_timer_stop(tm, tcab);
  if (rc) {
    char m[NS_ERR_MAX];
    snprintf(m, sizeof m, "%s", err->msg);
    ns_err(err, "at t = %.6g ms: %s", t, m);
    return rc;
  }
  if ((rc = voltage_band(e, t, t + dt, on, err))) return rc;
  if (rl2) { /* Strang: the second half of the gate step at the new V */
    ns_timer_start(tm, tmem);
    bad = membrane_step(e, MEMBRANE_GATES_RL, 0.5 * dt);
    ns_timer_stop(tm, tmem);
    if (bad) return membrane_trouble(e, t + 0.5 * dt, t + dt, err);
  }
  e->steps++;
  e->h_last = dt;
  return NS_OK;
}
