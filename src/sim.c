/* The time loop. Modules a scene does not need are not run: an electrical-only scene steps the
 * membrane and cables; the mechanics joins in its own issue. Time is n * dt (no drift from
 * accumulating dt). */
#include "sim.h"

#include <math.h>
#include <string.h>

#include "nervesim/common.h"
#include "sim_electric.h"

int sim_check(const Scene *s, const Geometry *g, NsError *err) {
  return s->membrane.enabled ? elec_check(s, g, err) : NS_OK;
}

int sim_run(const Scene *s, const Geometry *g, hid_t out, NsSummary *sum, const SimOptions *o,
            NsError *err) {
  if (!s->membrane.enabled) return NS_OK;
  Elec *e = NULL;
  int te = ns_timer_id(o->timers, "setup");
  ns_timer_start(o->timers, te);
  int rc = elec_create(&e, s, g, err);
  ns_timer_stop(o->timers, te);
  if (rc) {
    elec_destroy(e);
    return rc;
  }
  double dt = elec_dt_ms(e), t_end = s->scene.t_end_ms;
  long steps = (long)ceil(t_end / dt - 1e-9);
  double probe_dt = s->output.probe_interval_ms, snap_dt = s->output.snapshot_interval_ms;
  long next_probe = 1, next_snap = 1;
  int nsnap = 0, tobs = ns_timer_id(o->timers, "probes"), tout = ns_timer_id(o->timers, "output");
  NsProgress pr;
  ns_progress_begin(&pr, s->scene.name, (double)steps, o->quiet);
  elec_observe(e, 0.0, 1);
  if (snap_dt > 0) rc = elec_snapshot(e, out, nsnap++, 0.0);
  for (long n = 0; n < steps && !rc; n++) {
    double t = n * dt, t1 = (n + 1) * dt;
    if ((rc = elec_step(e, t, o->timers, err))) break;
    int record = t1 >= next_probe * probe_dt - 1e-9 * dt;
    if (record) next_probe = (long)floor(t1 / probe_dt + 1e-9) + 1;
    ns_timer_start(o->timers, tobs);
    elec_observe(e, t1, record);
    ns_timer_stop(o->timers, tobs);
    if (snap_dt > 0 && t1 >= next_snap * snap_dt - 1e-9 * dt) {
      next_snap = (long)floor(t1 / snap_dt + 1e-9) + 1;
      ns_timer_start(o->timers, tout);
      if (elec_snapshot(e, out, nsnap++, t1)) rc = NS_ERR_IO;
      ns_timer_stop(o->timers, tout);
    }
    if ((n & 255) == 0) ns_progress_update(&pr, (double)n);
  }
  if (!rc) {
    ns_progress_end(&pr);
    ns_timer_start(o->timers, tout);
    if ((snap_dt == 0 && elec_snapshot(e, out, nsnap++, steps * dt)) || elec_write(e, out)) {
      snprintf(err->msg, sizeof err->msg, "writing probes failed (disk full?)");
      rc = NS_ERR_IO;
    }
    ns_timer_stop(o->timers, tout);
    elec_summary(e, s, sum);
  } else if (rc == NS_ERR_IO) {
    snprintf(err->msg, sizeof err->msg, "writing a field snapshot failed (disk full?)");
  }
  elec_destroy(e);
  return rc;
}

void sim_describe(FILE *f, const Scene *s, const Geometry *g) {
  if (s->membrane.enabled) elec_describe(f, s, g);
  else fprintf(f, "electrical: off ([membrane] enabled = false)\n");
  fprintf(f, "mechanics: not in this build yet (issue 4)\n");
}
