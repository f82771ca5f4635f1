/* The electrical module's observations: probe samples (V, gates, threshold, reversal
 * potentials), spike onsets, conduction velocity, slice profiles, their outputs (/probes,
 * /spikes, /fields V_mV), the summary columns and the start-up report. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "elec_impl.h"

static const char *QNAME[NQ] = {"time_ms", "V_mV", "m", "h", "n", "theta_mV", "E_Na_mV", "E_K_mV"};
static const char *QUNIT[NQ] = {"ms", "mV", "1", "1", "1", "mV", "mV", "mV"};

ElecProfile elec_profile(const Elec *e) {
  ElecProfile p = {e->vprof, e->samples, e->nsamp, e->cap, e->nz};
  return p;
}

int elec_setup_probes(Elec *e, const Scene *s) {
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

void elec_observe(Elec *e, double t, int record) {
  ptrdiff_t ld = e->cable.ld;
  for (int f = 0; f < e->cable.nf; f++) cable_cv_probe_update(&e->cv[f], &e->cable, t, e->v);
  for (int i = 0; i < e->nprobe; i++) {
    int f = e->probe_fibre[i], k = e->probe_node[i];
    double V = e->v[f * ld + k];
    SliceMean sm = elec_slice_mean(e, f, k);
    double theta = membrane_threshold(&e->mp, sm.gNa, sm.gK, sm.gL, sm.h, sm.n, sm.ENa);
    membrane_spike_update(&e->spk[i], t, V, (V - e->v_prev[i]) / e->h_last, theta);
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

/* Report names by enum value (switches: no table tied to the enum's order). */
static const char *method_name(CableMethod m, int stages) {
  switch (m) {
    case CABLE_AUTO: return stages > 1 ? "RKL2 super-steps" : "explicit step";
    case CABLE_EXPLICIT: return "explicit step (refused above the limit)";
    case CABLE_RKL2: return "RKL2 super-steps";
    case CABLE_IMPLICIT: return "backward Euler (implicit)";
    case CABLE_CN: return "Crank-Nicolson (implicit)";
    case CABLE_TRBDF2: return "TR-BDF2 (implicit, L-stable, 2 solves per step)";
  }
  return "?";
}

static const char *gate_name(MembraneGates g) {
  switch (g) {
    case MEMBRANE_GATES_RL: return "Rush-Larsen";
    case MEMBRANE_GATES_FE: return "forward Euler";
    case MEMBRANE_GATES_RL2: return "Strang RL2";
  }
  return "?";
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
  const CableMethod method = e->method;
  int stages = cable_method_implicit(method) || (method == CABLE_AUTO && dt <= c->dt_expl) ||
                       method == CABLE_EXPLICIT
                   ? 1 : cable_rkl2_stages(dt, c->dt_expl);
  if (stages > 1 && s->cable.rkl2_stages > stages) stages = s->cable.rkl2_stages;
  long steps = (long)ceil(s->scene.t_end_ms / dt - 1e-9);
  double nodes = (double)c->nf * c->n;
  fprintf(out, "electrical: %td membrane patches, %d cables x %d nodes, gates %s%s\n",
          g->patches.n, c->nf, c->n, gate_name(e->scheme),
          e->fast ? " (fast kernel)" : "");
  fprintf(out, "  membrane step dt = %.6g ms; C/g limit with every channel open 2C/(gNa+gK+gL) "
          "= %.4g ms%s\n", dt, dt_mem,
          dt > dt_mem && !e->linearized ? "  (WARNING: dt above it; V may oscillate)" : "");
  fprintf(out, "  cable explicit limit %.4g ms (at fibre #%d slice %d); %s%s\n", c->dt_expl,
          c->crit_fibre + 1, c->crit_node, method_name(method, stages),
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
