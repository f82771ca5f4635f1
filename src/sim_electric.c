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
 * DESIGN §2); each keeps its own gates and strain. */
#include "sim_electric.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/cable.h"
#include "nervesim/common.h"
#include "sim.h"

enum { Q_T, Q_V, Q_M, Q_H, Q_N, Q_THETA, Q_ENA, Q_EK, NQ };
static const char *QNAME[NQ] = {"time_ms", "V_mV", "m", "h", "n", "theta_mV", "E_Na_mV", "E_K_mV"};
static const char *QUNIT[NQ] = {"ms", "mV", "1", "1", "1", "mV", "mV", "mV"};
#define SPIKE_CAP 256

struct Elec {
  const Geometry *g;
  MembraneParams mp;
  MembraneState ms;
  MembraneGates scheme;
  int fast, method, nz, linearized;
  Cable cable;
  CableStim stim;
  int have_stim;
  double dt, alpha_mV2, t_end;
  double *v, *src, *istim, *cap0; /* nf*ld */
  double *gnode;                  /* nf*ld: sum of patch dI/dV x area (linearized only) */
  double *v_patch, *area_cm2;     /* per patch */
  double *ac_target, trauma_strain; /* per patch: AC once traumatised; the strain that does it */
  int nprobe, *probe_fibre, *probe_node, nsamp, cap;
  double *samples, *v_prev;       /* [probe][NQ][cap] */
  double *vprof;                  /* every slice potential at the probe times [fibre][k][cap] */
  MembraneSpikeDetector *spk;
  double *spike_times;            /* [probe][SPIKE_CAP] */
  CableCvProbe *cv;
  long steps;
};

MembraneState *elec_membrane(Elec *e) { return &e->ms; }

ElecProfile elec_profile(const Elec *e) {
  ElecProfile p = {e->vprof, e->samples, e->nsamp, e->cap, e->nz};
  return p;
}

/* What evolves: the cable potentials, the gates and currents of every patch, the strains the
 * mechanics last sent, the C(V)-scaled 1/C, probe buffers, spike detectors and CV probes.
 * Everything else is rebuilt from the scene by elec_create (src, istim and the cable's work
 * buffers are refilled before each use). */
int elec_state_io(Elec *e, CkptIO *io) {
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
  return ckpt_table(io, "/state/elec", t, sizeof t / sizeof *t);
}
double elec_dt_ms(const Elec *e) { return e->dt; }

static int list_has(const NsList *l, int v) {
  for (int i = 0; i < l->n; i++)
    if ((int)l->v[i] == v) return 1;
  return 0;
}

int elec_check(const Scene *s, const Geometry *g, NsError *err) {
  int nf = g->bundle.nfibre;
  if (s->stimulus.enabled && s->stimulus.fibre > nf) {
    ns_err(err, "[stimulus] fibre = %d but the bundle has %d fibres", s->stimulus.fibre, nf);
    return NS_ERR_INPUT;
  }
  if (sim_check_fibre_list(&s->membrane.traumatised_fibres, "[membrane] traumatised_fibres",
                           nf, err) ||
      sim_check_fibre_list(&s->output.probe_fibres, "[output] probe_fibres", nf, err))
    return NS_ERR_INPUT;
  if (s->numerics.dt_us * 1e-3 > s->scene.t_end_ms) {
    ns_err(err, "[numerics] dt_us = %g is longer than the run ([scene] t_end_ms = %g)",
            s->numerics.dt_us, s->scene.t_end_ms);
    return NS_ERR_INPUT;
  }
  return NS_OK;
}

static void membrane_params_from_scene(MembraneParams *p, const Scene *s) {
  membrane_params_default(p);
  p->E_Na0_mV = s->membrane.E_Na_mV;
  p->E_K0_mV = s->membrane.E_K_mV;
  p->E_L_mV = s->membrane.E_L_mV;
  p->temperature_C = s->membrane.temperature_C;
  p->LS_mV = s->membrane.LS_mV;
  p->eps_max = s->membrane.eps_max;
  p->strain_exp = s->membrane.strain_exponent;
  p->k_shift = s->membrane.k_shift;
  p->vdc_alpha_per_V2 = s->membrane.vdc_alpha_per_V2;
  p->theta_ka_mV = s->membrane.theta_ka_mV;
  p->theta_Va_mV = s->membrane.theta_Va_mV;
  membrane_params_update(p);
}

/* Per-patch channel densities: active membrane on nodes (and everywhere when unmyelinated),
 * the passive axolemma + myelin series at internodes, mixed by the patch's node fraction
 * (exact, since the whole slice shares one V). */
static int patch_parameters(Elec *e, const Scene *s, NsError *err) {
  const Geometry *g = e->g;
  const Patches *p = &g->patches;
  for (int f = 0; f < g->bundle.nfibre; f++) {
    double giNa = 0, giK = 0, giL = 0, ci = 0;
    if (g->bundle.myelinated) {
      MembraneMyelin my;
      membrane_myelin_default(&my);
      my.axon_diameter_um = (g->bundle.diameter[f] - 2 * g->bundle.membrane_thickness) * 1e6;
      my.axolemma_thickness_nm = g->bundle.membrane_thickness * 1e9;
      my.axolemma_C_uF_cm2 = s->membrane.cm_uF_cm2;
      my.n_lamellae = s->membrane.myelin_lamellae;
      if (membrane_internode_series(&my, &giL, &ci)) {
        ns_err(err, "membrane: invalid myelin parameters for fibre #%d", f + 1);
        return NS_ERR_INPUT;
      }
    }
    int traum = s->membrane.AC > 0 &&
                (s->membrane.traumatised_fibres.n == 0 || list_has(&s->membrane.traumatised_fibres, f + 1));
    for (ptrdiff_t i = p->slice_start[(ptrdiff_t)f * e->nz]; i < p->slice_start[(ptrdiff_t)(f + 1) * e->nz]; i++) {
      double w = g->bundle.myelinated ? p->node_fraction[i] : 1.0;
      e->ms.gNa[i] = w * s->membrane.gNa_mS_cm2 + (1 - w) * giNa;
      e->ms.gK[i] = w * s->membrane.gK_mS_cm2 + (1 - w) * giK;
      e->ms.gL[i] = w * s->membrane.gL_mS_cm2 + (1 - w) * giL;
      e->ms.cm[i] = w * s->membrane.cm_uF_cm2 + (1 - w) * ci;
      e->ac_target[i] = traum ? s->membrane.AC : 0.0;
      e->ms.ac[i] = 0.0;
      e->ms.eps[i] = s->membrane.prescribed_strain;
      e->ms.eps_pl[i] = s->membrane.prescribed_plastic_strain;
      e->area_cm2[i] = p->area[i] * 1e4;
    }
  }
  return NS_OK;
}

void elec_update_trauma(Elec *e) {
  const MembraneState *ms = &e->ms;
  for (ptrdiff_t i = 0; i < e->g->patches.n; i++)
    if (ms->ac[i] < e->ac_target[i] && fmax(ms->eps[i], ms->eps_pl[i]) >= e->trauma_strain)
      ms->ac[i] = e->ac_target[i];
}

/* Area-weighted slice values: channel densities, gates, reversal potentials. */
typedef struct {
  double gNa, gK, gL, cm, m, h, n, ENa, EK, ac, eps, eps_pl, area;
} SliceMean;

static SliceMean slice_mean(const Elec *e, int f, int k) {
  const Patches *p = &e->g->patches;
  const MembraneState *ms = &e->ms;
  SliceMean r = {0};
  for (ptrdiff_t i = p->slice_start[(ptrdiff_t)f * e->nz + k]; i < p->slice_start[(ptrdiff_t)f * e->nz + k + 1]; i++) {
    double a = e->area_cm2[i];
    MembraneStrainEffect se = membrane_strain_law(&e->mp, ms->eps[i], ms->eps_pl[i]);
    r.gNa += a * ms->gNa[i], r.gK += a * ms->gK[i], r.gL += a * ms->gL[i], r.cm += a * ms->cm[i];
    r.m += a * ms->m[i], r.h += a * ms->h[i], r.n += a * ms->nk[i];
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

static int cable_from_geometry(Cable *c, const Scene *s, const Geometry *g, const double *cm_node,
                               const double *area_node, NsError *err) {
  int nf = g->bundle.nfibre, nz = g->grid.nz;
  CableConfig cfg;
  cable_config_default(&cfg);
  double *radius = malloc((size_t)nf * nz * sizeof(double));
  if (!radius) return NS_ERR_MEMORY;
  for (int f = 0; f < nf; f++)
    for (int k = 0; k < nz; k++) /* the axoplasm inside the membrane */
      radius[f * nz + k] = (g->bundle.diameter[f] / 2 - g->bundle.membrane_thickness) * 1e6;
  cfg.nf = nf, cfg.n = nz, cfg.hz_m = g->grid.hz, cfg.radius_um = radius;
  cfg.ri_default_ohm_cm = s->cable.Ri_ohm_cm;
  cfg.area_cm2 = area_node, cfg.cm_uF_cm2 = cm_node;
  cfg.end0 = cfg.end1 = s->cable.ends ? CABLE_END_CLAMPED : CABLE_END_SEALED;
  cfg.v_rest_mV = -64.996; /* clamped ends: HH rest (physics.md f 1) */
  cfg.ephaptic = s->cable.ephaptic;
  double ecm = g->bundle.box_x * g->bundle.box_y;
  for (int f = 0; f < nf; f++) ecm -= M_PI * g->bundle.diameter[f] * g->bundle.diameter[f] / 4;
  cfg.ecm_area_cm2 = ecm * 1e4;
  cfg.rho_e_ohm_cm = s->cable.rho_e_ohm_cm;
  cfg.rkl2_stages = s->cable.rkl2_stages;
  int rc = cable_create(c, &cfg, err);
  free(radius);
  return rc;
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
  for (long i = 0; i < n && !rc; i++) rc = elec_step(e, (double)(i - n) * e->dt, &tm, err);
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
      SliceMean sm = slice_mean(e, f, k);
      (*cm_node)[f * nz + k] = sm.cm;
      (*area_node)[f * nz + k] = sm.area;
    }
  return NS_OK;
}

static int setup_probes(Elec *e, const Scene *s) {
  int nf = e->g->bundle.nfibre;
  e->nprobe = s->output.probe_fibres.n ? s->output.probe_fibres.n : nf;
  e->probe_fibre = calloc((size_t)e->nprobe, sizeof(int));
  e->probe_node = calloc((size_t)e->nprobe, sizeof(int));
  e->cap = (int)(s->scene.t_end_ms / s->output.probe_interval_ms) + 3;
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
    e->v_prev[i] = e->v[e->probe_fibre[i] * e->cable.ld + k];
  }
  for (int f = 0; f < nf; f++) cable_cv_probe_init(&e->cv[f], &e->cable, f, 0.0, 0.25, 0.75);
  return NS_OK;
}

static int setup_stimulus(Elec *e, const Scene *s, NsError *err) {
  if (!s->stimulus.enabled || s->stimulus.start_ms.n == 0) return NS_OK;
  CableStimSpec sp;
  memset(&sp, 0, sizeof sp);
  double L_um = e->g->bundle.length * 1e6;
  sp.kind = s->stimulus.kind ? CABLE_STIM_POINT : CABLE_STIM_GAUSSIAN;
  sp.fibre = s->stimulus.fibre - 1;
  sp.centre_um = s->stimulus.centre_fraction * L_um;
  sp.width_um = s->stimulus.width_fraction * L_um;
  sp.amp_uA_cm2 = s->stimulus.amplitude_uA_cm2;
  sp.node = (int)(s->stimulus.point_z_fraction * e->nz);
  if (sp.node >= e->nz) sp.node = e->nz - 1;
  sp.amp_nA = s->stimulus.point_nA;
  sp.npulse = s->stimulus.start_ms.n < CABLE_MAX_PULSES ? s->stimulus.start_ms.n : CABLE_MAX_PULSES;
  for (int i = 0; i < sp.npulse; i++)
    sp.pulse[i] = (CablePulse){s->stimulus.start_ms.v[i], s->stimulus.duration_ms};
  int rc = cable_stim_create(&e->stim, &e->cable, &sp, err);
  e->have_stim = rc == NS_OK;
  return rc;
}

int elec_create(Elec **out, const Scene *s, const Geometry *g, NsError *err) {
  Elec *e = calloc(1, sizeof *e);
  *out = e;
  if (!e) return NS_ERR_MEMORY;
  e->g = g;
  e->nz = g->grid.nz;
  e->dt = s->numerics.dt_us * 1e-3;
  e->t_end = s->scene.t_end_ms;
  e->scheme = (MembraneGates)s->numerics.gate_scheme;
  e->fast = s->numerics.fast_kernels;
  e->method = s->cable.method;
  e->linearized = s->numerics.current_coupling == NS_COUPLING_LINEARIZED ||
                  (s->numerics.current_coupling == NS_COUPLING_AUTO &&
                   s->cable.method >= CABLE_IMPLICIT); /* implicit, cn, trbdf2 */
  membrane_params_from_scene(&e->mp, s);
  e->alpha_mV2 = e->mp.alpha_per_mV2;
  ptrdiff_t np = g->patches.n;
  int rc = membrane_state_create(&e->ms, np, s->membrane.AC > 0);
  if (rc) return ns_err(err, "membrane: out of memory for %td patches", np), rc;
  e->v_patch = ns_alloc_double(np);
  e->area_cm2 = ns_alloc_double(np);
  e->ac_target = ns_alloc_double(np);
  if (!e->v_patch || !e->area_cm2 || !e->ac_target) return NS_ERR_MEMORY;
  e->trauma_strain = s->membrane.trauma_strain;
  if ((rc = patch_parameters(e, s, err))) return rc;
  elec_update_trauma(e);
  double *cm_node = NULL, *area_node = NULL;
  rc = node_membrane(e, &cm_node, &area_node);
  if (!rc) rc = cable_from_geometry(&e->cable, s, g, cm_node, area_node, err);
  free(cm_node);
  free(area_node);
  if (rc) return rc;
  ptrdiff_t nn = (ptrdiff_t)e->cable.nf * e->cable.ld;
  e->v = ns_alloc_double(nn), e->src = ns_alloc_double(nn);
  e->istim = ns_alloc_double(nn), e->cap0 = ns_alloc_double(nn);
  if (!e->v || !e->src || !e->istim || !e->cap0) return NS_ERR_MEMORY;
  if (e->linearized && !(e->gnode = ns_alloc_double(nn))) return NS_ERR_MEMORY;
  memcpy(e->cap0, e->cable.cap, (size_t)nn * sizeof(double));
  /* Each node starts at the resting potential of its own slice's membrane. */
  for (int f = 0; f < e->cable.nf; f++)
    for (int k = 0; k < e->nz; k++) {
      SliceMean sm = slice_mean(e, f, k);
      double vr = membrane_rest_potential(&e->mp, sm.gNa, sm.gK, sm.gL, sm.ac, sm.eps, sm.eps_pl);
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
  if ((rc = setup_stimulus(e, s, err))) return rc;
  if (e->method == CABLE_EXPLICIT && (rc = cable_check_dt(&e->cable, e->dt, err))) return rc;
  if ((rc = settle(e, s->numerics.settle_ms, err))) return rc;
  return setup_probes(e, s);
}

void elec_destroy(Elec *e) {
  if (!e) return;
  membrane_state_destroy(&e->ms);
  cable_destroy(&e->cable);
  if (e->have_stim) cable_stim_destroy(&e->stim);
  ns_free(e->v), ns_free(e->src), ns_free(e->istim), ns_free(e->cap0), ns_free(e->gnode);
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
  return e->v_patch;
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

static int membrane_trouble(const Elec *e, double t0, double t1, NsError *err) {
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

int elec_step(Elec *e, double t, NsTimers *tm, NsError *err) {
  const Patches *p = &e->g->patches;
  ptrdiff_t ld = e->cable.ld;
  int tmem = ns_timer_id(tm, "membrane"), tcab = ns_timer_id(tm, "cable");
  ns_timer_start(tm, tmem);
  gather_patch_voltage(p->n, p->fibre, p->k, ld, e->v, e->v_patch);
  int rl2 = e->scheme == MEMBRANE_GATES_RL2;
  MembraneGates sch = rl2 ? MEMBRANE_GATES_RL : e->scheme;
  ptrdiff_t bad = membrane_state_step(&e->ms, &e->mp, sch, e->fast, rl2 ? 0.5 * e->dt : e->dt,
                                      e->v_patch);
  ns_timer_stop(tm, tmem);
  if (bad) return membrane_trouble(e, t, t + (rl2 ? 0.5 : 1.0) * e->dt, err);
  ns_timer_start(tm, tcab);
  int on = e->have_stim && cable_stim_fill(&e->cable, &e->stim, 1, t, e->dt, e->istim);
  if (e->linearized)
    cable_kernel_gather_lin(&e->cable.op, p->slice_start, e->area_cm2, e->ms.I, e->ms.G,
                            on ? e->istim : NULL, e->src, e->gnode);
  else
    cable_kernel_gather(&e->cable.op, p->slice_start, e->area_cm2, e->ms.I,
                        on ? e->istim : NULL, e->src);
  /* C(V) frozen at the step start (charge form to O(alpha dV^2)): a first-order term even in
   * the second-order scheme, but alpha V dV ~ 1e-5 of C per step here, far below its error */
  if (e->alpha_mV2 > 0) {
    ptrdiff_t nn = (ptrdiff_t)e->cable.nf * ld;
    for (ptrdiff_t i = 0; i < nn; i++)
      e->cable.invc[i] = 1.0 / (e->cap0[i] * (1.0 + e->alpha_mV2 * e->v[i] * e->v[i]));
  }
  CableStepInfo info;
  /* gnode is NULL unless linearized: then cable_step_lin is cable_step */
  int rc = cable_step_lin(&e->cable, e->v, e->src, e->gnode, e->dt, (CableMethod)e->method,
                          &info, err);
  ns_timer_stop(tm, tcab);
  if (rc) {
    char m[NS_ERR_MAX];
    snprintf(m, sizeof m, "%s", err->msg);
    ns_err(err, "at t = %.6g ms: %s", t, m);
    return rc;
  }
  if (rl2) { /* Strang: the second half of the gate step at the new V */
    ns_timer_start(tm, tmem);
    gather_patch_voltage(p->n, p->fibre, p->k, ld, e->v, e->v_patch);
    bad = membrane_state_step(&e->ms, &e->mp, MEMBRANE_GATES_RL, e->fast, 0.5 * e->dt, e->v_patch);
    ns_timer_stop(tm, tmem);
    if (bad) return membrane_trouble(e, t + 0.5 * e->dt, t + e->dt, err);
  }
  e->steps++;
  return NS_OK;
}

void elec_observe(Elec *e, double t, int record) {
  ptrdiff_t ld = e->cable.ld;
  for (int f = 0; f < e->cable.nf; f++) cable_cv_probe_update(&e->cv[f], &e->cable, t, e->v);
  for (int i = 0; i < e->nprobe; i++) {
    int f = e->probe_fibre[i], k = e->probe_node[i];
    double V = e->v[f * ld + k];
    SliceMean sm = slice_mean(e, f, k);
    double theta = membrane_threshold(&e->mp, sm.gNa, sm.gK, sm.gL, sm.h, sm.n, sm.ENa);
    membrane_spike_update(&e->spk[i], t, V, (V - e->v_prev[i]) / e->dt, theta);
    e->v_prev[i] = V;
    if (!record || e->nsamp >= e->cap) continue;
    double *q = e->samples + (ptrdiff_t)i * NQ * e->cap + e->nsamp;
    double val[NQ] = {t, V, sm.m, sm.h, sm.n, theta, sm.ENa, sm.EK};
    for (int j = 0; j < NQ; j++) q[(ptrdiff_t)j * e->cap] = val[j];
  }
  if (record && e->nsamp < e->cap) {
    for (int f = 0; f < e->cable.nf; f++)
      for (int k = 0; k < e->nz; k++)
        e->vprof[((ptrdiff_t)f * e->nz + k) * e->cap + e->nsamp] = e->v[f * ld + k];
    e->nsamp++;
  }
}

int elec_write(const Elec *e, hid_t out, NsError *err) {
  char path[256];
  int rc = 0;
  for (int i = 0; i < e->nprobe && !rc; i++) {
    int f = e->probe_fibre[i];
    for (int j = 0; j < NQ && !rc; j++) {
      snprintf(path, sizeof path, "/probes/f%d/%s", f + 1, QNAME[j]);
      rc = io_write_f64(out, path, e->samples + ((ptrdiff_t)i * NQ + j) * e->cap,
                        (size_t)e->nsamp, QUNIT[j], err);
    }
    snprintf(path, sizeof path, "/probes/f%d", f + 1);
    if (!rc) rc = io_attr_f64(out, path, "fibre", f + 1, err);
    if (!rc) rc = io_attr_f64(out, path, "z_um", 1e6 * e->cable.zc[e->probe_node[i]] / 100.0, err);
    int ns = e->spk[i].count < SPIKE_CAP ? e->spk[i].count : SPIKE_CAP;
    snprintf(path, sizeof path, "/spikes/f%d/onset_ms", f + 1);
    if (!rc) rc = io_write_f64(out, path, e->spike_times + (ptrdiff_t)i * SPIKE_CAP, (size_t)ns, "ms", err);
  }
  return rc;
}

int elec_snapshot(const Elec *e, hid_t out, int index, double t_ms, NsError *err) {
  const Geometry *g = e->g;
  double *vc = ns_alloc_double(g->grid.ncell);
  if (!vc) return ns_err(err, "out of memory for field snapshot %d", index), NS_ERR_MEMORY;
  for (ptrdiff_t c = 0; c < g->grid.ncell; c++) {
    int k = (int)(c / ((ptrdiff_t)g->grid.nx * g->grid.ny));
    vc[c] = g->owner[c] >= 0 ? e->v[g->owner[c] * e->cable.ld + k] : 0.0;
  }
  (void)t_ms;
  char path[128];
  snprintf(path, sizeof path, "/fields/%06d/V_mV", index);
  int rc = io_write_f64(out, path, vc, (size_t)g->grid.ncell, "mV", err);
  ns_free(vc);
  return rc;
}

static int cmp_d(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* Median of V over samples with t in [t0, t1): robust to an action potential that fills
 * less than half of the window. NaN when the window holds no sample. */
double elec_window_median(const double *t, const double *v, int n, double t0, double t1) {
  double *buf = malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
  int m = 0;
  for (int i = 0; buf && i < n; i++)
    if (t[i] >= t0 && t[i] < t1) buf[m++] = v[i];
  double r = NAN;
  if (m > 0) {
    qsort(buf, (size_t)m, sizeof(double), cmp_d);
    r = m % 2 ? buf[m / 2] : 0.5 * (buf[m / 2 - 1] + buf[m / 2]);
  }
  free(buf);
  return r;
}

void elec_summary(const Elec *e, const Scene *s, NsSummary *sum) {
  const char *cols[] = {"spikes", "first_spike_ms", "peak_V_mV", "peak_t_ms", "baseline_pre_mV",
                        "baseline_load_mV", "baseline_post_mV", "cv_m_s", "fired"};
  double *c[9];
  for (int j = 0; j < 9; j++) {
    c[j] = summary_col(sum, cols[j]);
    if (!c[j]) return;
    for (int r = 0; r < sum->nrow; r++) c[j][r] = NAN;
  }
  for (int i = 0; i < e->nprobe; i++) {
    int f = e->probe_fibre[i];
    const double *t = e->samples + (ptrdiff_t)i * NQ * e->cap;
    const double *v = t + (ptrdiff_t)Q_V * e->cap;
    int imax = 0;
    for (int j = 1; j < e->nsamp; j++)
      if (v[j] > v[imax]) imax = j;
    c[0][f] = e->spk[i].count;
    c[1][f] = e->spk[i].count ? e->spike_times[(ptrdiff_t)i * SPIKE_CAP] : NAN;
    c[2][f] = e->nsamp ? v[imax] : NAN;
    c[3][f] = e->nsamp ? t[imax] : NAN;
    c[4][f] = elec_window_median(t, v, e->nsamp, 0, s->load.on_ms);
    c[5][f] = elec_window_median(t, v, e->nsamp, s->load.on_ms, s->load.off_ms);
    c[6][f] = elec_window_median(t, v, e->nsamp, s->load.off_ms, INFINITY);
    /* an onset at the probe, or an overshoot past 0 mV (a myelinated probe on an internode,
     * where the threshold of the node channels does not apply) */
    c[8][f] = e->spk[i].count > 0 || (e->nsamp && v[imax] > 0);
  }
  /* Speed between the 25 % and 75 % points; NaN when the AP misses one of them or the two
   * arrivals are within two steps (a fibre short against its space constant fires as one). */
  for (int f = 0; f < e->cable.nf && f < sum->nrow; f++) {
    double cv;
    const CableCvProbe *p = &e->cv[f];
    int ok = cable_cv_probe_result(p, &cv) && fabs(p->t_cross[1] - p->t_cross[0]) >= 2 * e->dt;
    c[7][f] = ok ? fabs(cv) : NAN;
  }
}

void elec_describe(FILE *out, const Scene *s, const Geometry *g) {
  Elec *e = NULL;
  NsError err = {{0}};
  if (elec_check(s, g, &err) || elec_create(&e, s, g, &err)) {
    fprintf(out, "electrical: cannot set up: %s\n", err.msg);
    elec_destroy(e);
    return;
  }
  const Cable *c = &e->cable;
  double dt = e->dt, gmax = s->membrane.gNa_mS_cm2 + s->membrane.gK_mS_cm2 + s->membrane.gL_mS_cm2;
  double dt_mem = 2 * s->membrane.cm_uF_cm2 / gmax; /* explicit-in-I bound, all channels open */
  int method = s->cable.method, implicit = method >= CABLE_IMPLICIT;
  int stages = implicit || (method == CABLE_AUTO && dt <= c->dt_expl) || method == CABLE_EXPLICIT
                   ? 1 : cable_rkl2_stages(dt, c->dt_expl);
  if (stages > 1 && s->cable.rkl2_stages > stages) stages = s->cable.rkl2_stages;
  long steps = (long)ceil(s->scene.t_end_ms / dt - 1e-9);
  double nodes = (double)c->nf * c->n;
  static const char *mname[] = {"explicit step", "explicit step (refused above the limit)",
                                "RKL2 super-steps", "backward Euler (implicit)",
                                "Crank-Nicolson (implicit)",
                                "TR-BDF2 (implicit, L-stable, 2 solves per step)"};
  int shown = method == CABLE_AUTO ? (stages > 1 ? 2 : 0) : method;
  fprintf(out, "electrical: %td membrane patches, %d cables x %d nodes, gates %s%s\n",
          g->patches.n, c->nf, c->n, (const char *[]){"Rush-Larsen", "forward Euler", "Strang RL2"}[e->scheme],
          e->fast ? " (fast kernel)" : "");
  fprintf(out, "  membrane step dt = %.6g ms; C/g limit with every channel open 2C/(gNa+gK+gL) "
          "= %.4g ms%s\n", dt, dt_mem,
          dt > dt_mem && !e->linearized ? "  (WARNING: dt above it; V may oscillate)" : "");
  fprintf(out, "  cable explicit limit %.4g ms (at fibre #%d slice %d); %s%s\n", c->dt_expl,
          c->crit_fibre + 1, c->crit_node, mname[shown],
          method == CABLE_EXPLICIT && dt > c->dt_expl ? ": dt is above the limit, the run is refused" : "");
  if (e->linearized)
    fprintf(out, "  ionic current linearised in the %s solve (G = dI/dV on the diagonal)%s\n",
            method == CABLE_CN ? "Crank-Nicolson" : method == CABLE_TRBDF2 ? "TR-BDF2" : "backward-Euler",
            method != CABLE_IMPLICIT && e->scheme != MEMBRANE_GATES_FE
                ? ": second order (staggered gates)" : ": first order");
  if (stages > 1)
    fprintf(out, "  RKL2: %d stages per membrane step (bound dt_expl (s^2+s-2)/4 = %.4g ms)\n",
            stages, c->dt_expl * (stages * (double)stages + stages - 2) / 4);
  fprintf(out, "  cost: %ld steps, %.3g patch-steps, %.3g cable node-stage updates\n", steps,
          (double)steps * g->patches.n, (double)steps * stages * nodes);
  elec_destroy(e);
}
