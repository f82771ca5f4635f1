/* The time loop. Modules a scene does not need are not run: electrical-only scenes step the
 * membrane and cables; mechanics-only scenes visit the probe times and solve only when the load
 * changes (quasistatic) or integrate (dynamic); with both, the solid is brought up to date after
 * every membrane step whose interval holds a load change. Time is n * dt (no accumulated
 * drift). With both modules the two are coupled both ways (see Coupling). */
#include "sim.h"

#include <math.h>
#include <string.h>

#include "nervesim/common.h"
#include "nervesim/couple.h"
#include "sim_electric.h"
#include "sim_mech.h"
#include "sim_probes.h"

int sim_check(const Scene *s, const Geometry *g, NsError *err) {
  if (s->membrane.enabled) {
    int rc = elec_check(s, g, err);
    if (rc) return rc;
  }
  if (s->mechanics.enabled) {
    MechParams p;
    return mechs_params(&p, s, g, err);
  }
  return NS_OK;
}

/* Both ways coupled when both modules run: the piezo eigenstrain goes to the solid when some
 * patch's V moved piezo_tol_mV since the last piezo equilibrium; the solid's patch strains go
 * to the membrane after every solve. */
typedef struct {
  int piezo, strain;
  double kappa_nm_per_mV, tol_mV;
  double *vrest, *vref, *weight, *cell_volume; /* per patch, per cell */
  long piezo_solves;
} Coupling;

typedef struct {
  Elec *e;
  Mechs *m;
  hid_t out;
  int nsnap;
  Coupling c;
  const Geometry *g;
} Run;

static int coupling_create(Run *r, const Scene *s, const Geometry *g) {
  Coupling *c = &r->c;
  memset(c, 0, sizeof *c);
  if (!r->e || !r->m) return NS_OK;
  c->piezo = s->coupling.piezo, c->strain = s->coupling.strain;
  c->kappa_nm_per_mV = s->coupling.piezo_nm_per_100mV / 100.0;
  c->tol_mV = s->coupling.piezo_tol_mV;
  ptrdiff_t np = g->patches.n, nc = g->grid.ncell;
  c->vrest = ns_alloc_double(np), c->vref = ns_alloc_double(np);
  c->weight = ns_alloc_double(np), c->cell_volume = ns_alloc_double(nc);
  if (!c->vrest || !c->vref || !c->weight || !c->cell_volume) return NS_ERR_MEMORY;
  const double *v = elec_patch_voltage(r->e);
  for (ptrdiff_t p = 0; p < np; p++) {
    c->vrest[p] = c->vref[p] = v[p];
    /* piezo only where the membrane is active: nodes of Ranvier in myelinated fibres */
    c->weight[p] = g->bundle.myelinated ? g->patches.node_fraction[p] : 1.0;
  }
  for (ptrdiff_t cell = 0; cell < nc; cell++) {
    int i, j, k;
    grid_cell_ijk(&g->grid, cell, &i, &j, &k);
    c->cell_volume[cell] = g->grid.hx[i] * g->grid.hy[j] * g->grid.hz[k];
  }
  return NS_OK;
}

static void coupling_destroy(Coupling *c) {
  ns_free(c->vrest), ns_free(c->vref), ns_free(c->weight), ns_free(c->cell_volume);
}

static int snapshot(Run *r, double t_ms) {
  int rc = 0;
  char path[64], tt[64];
  if (r->e) rc |= elec_snapshot(r->e, r->out, r->nsnap, t_ms);
  if (r->m) rc |= mechs_snapshot(r->m, r->out, r->nsnap);
  snprintf(path, sizeof path, "/fields/%06d", r->nsnap);
  snprintf(tt, sizeof tt, "%.9g", t_ms);
  if (!rc) rc = io_attr_str(r->out, path, "time_ms_text", tt);
  r->nsnap++;
  return rc ? NS_ERR_IO : NS_OK;
}

/* Advance modules from step n to n+1 of length dt; the mechanics solves when its load moved. */
static int advance(Run *r, double t, double t1, NsTimers *tm, NsError *err) {
  int rc = NS_OK;
  if (r->e) rc = elec_step(r->e, t, tm, err);
  int solve = r->m && mechs_load_changes(r->m, t, t1);
  Coupling *c = &r->c;
  if (!rc && c->piezo) {
    int id = ns_timer_id(tm, "coupling");
    ns_timer_start(tm, id);
    const double *v = elec_patch_voltage(r->e);
    ptrdiff_t np = r->g->patches.n;
    if (couple_max_change(np, v, c->vref) > c->tol_mV) {
      MechState *st = mechs_state(r->m);
      couple_piezo_eigenstrain(np, r->g->patches.cell, r->g->patches.nx, r->g->patches.ny,
                               r->g->patches.area, c->weight, v, c->vrest, c->kappa_nm_per_mV,
                               c->cell_volume, st->cs, st->eig);
      memcpy(c->vref, v, (size_t)np * sizeof(double));
      c->piezo_solves++;
      solve = 1;
    }
    ns_timer_stop(tm, id);
  }
  if (!rc && solve) rc = mechs_advance(r->m, t1, tm, err);
  if (!rc && solve && c->strain) {
    MembraneState *ms = elec_membrane(r->e);
    mechs_patch_strains(r->m, ms->eps, ms->eps_pl);
    elec_update_trauma(r->e);
  }
  return rc;
}

int sim_run(const Scene *s, const Geometry *g, hid_t out, NsSummary *sum, const SimOptions *o,
            NsError *err) {
  if (!s->membrane.enabled && !s->mechanics.enabled) return NS_OK;
  Run r = {.out = out, .g = g};
  int te = ns_timer_id(o->timers, "setup");
  ns_timer_start(o->timers, te);
  int rc = s->membrane.enabled ? elec_create(&r.e, s, g, err) : NS_OK;
  if (!rc && s->mechanics.enabled) rc = mechs_create(&r.m, s, g, err);
  if (!rc) rc = coupling_create(&r, s, g);
  ns_timer_stop(o->timers, te);
  double t_end = s->scene.t_end_ms, probe_dt = s->output.probe_interval_ms;
  double snap_dt = s->output.snapshot_interval_ms;
  /* The electrical step drives the loop; without it the probe interval does. */
  double dt = r.e ? elec_dt_ms(r.e) : probe_dt;
  long steps = (long)ceil(t_end / dt - 1e-9), next_probe = 1, next_snap = 1;
  int tobs = ns_timer_id(o->timers, "probes"), tout = ns_timer_id(o->timers, "output");
  NsProgress pr;
  ns_progress_begin(&pr, s->scene.name, (double)steps, o->quiet);
  if (!rc) {
    if (r.e) elec_observe(r.e, 0.0, 1);
    if (r.m) mechs_observe(r.m, 0.0, 1);
    if (snap_dt > 0) rc = snapshot(&r, 0.0);
  }
  for (long n = 0; n < steps && !rc; n++) {
    double t = n * dt, t1 = (n + 1) * dt;
    if (t1 > t_end) t1 = t_end;
    if ((rc = advance(&r, t, t1, o->timers, err))) break;
    int record = t1 >= next_probe * probe_dt - 1e-9 * dt;
    if (record) next_probe = (long)floor(t1 / probe_dt + 1e-9) + 1;
    ns_timer_start(o->timers, tobs);
    if (r.e) elec_observe(r.e, t1, record);
    if (r.m && (record || n + 1 == steps)) mechs_observe(r.m, t1, record);
    ns_timer_stop(o->timers, tobs);
    if (snap_dt > 0 && t1 >= next_snap * snap_dt - 1e-9 * dt) {
      next_snap = (long)floor(t1 / snap_dt + 1e-9) + 1;
      ns_timer_start(o->timers, tout);
      rc = snapshot(&r, t1);
      ns_timer_stop(o->timers, tout);
      if (rc) snprintf(err->msg, sizeof err->msg, "writing a field snapshot failed (disk full?)");
    }
    if ((n & 255) == 0) ns_progress_update(&pr, (double)n);
  }
  if (!rc) {
    ns_progress_end(&pr);
    ns_timer_start(o->timers, tout);
    if ((snap_dt == 0 && snapshot(&r, t_end)) || (r.e && elec_write(r.e, out)) ||
        (r.m && mechs_write(r.m, out))) {
      snprintf(err->msg, sizeof err->msg, "writing the results failed (disk full?)");
      rc = NS_ERR_IO;
    }
    ns_timer_stop(o->timers, tout);
    if (r.e) elec_summary(r.e, s, sum);
    if (r.m) mechs_summary(r.m, sum);
    if (probes_paper(s, g, r.e, r.m, out, sum)) rc = NS_ERR_IO;
    if (r.c.piezo && io_attr_f64(out, "/mechanics", "piezo_updates", (double)r.c.piezo_solves)) rc = NS_ERR_IO;
  }
  coupling_destroy(&r.c);
  elec_destroy(r.e);
  mechs_destroy(r.m);
  return rc;
}

void sim_describe(FILE *f, const Scene *s, const Geometry *g) {
  if (s->membrane.enabled) elec_describe(f, s, g);
  else fprintf(f, "electrical: off ([membrane] enabled = false)\n");
  if (s->mechanics.enabled) mechs_describe(f, s, g);
  else fprintf(f, "mechanics: off ([mechanics] enabled = false)\n");
}
