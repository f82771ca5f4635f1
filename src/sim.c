/* The time loop. Modules a scene does not need are not run: electrical-only scenes step the
 * membrane and cables; mechanics-only scenes visit the probe times and solve only when the load
 * changes (quasistatic) or integrate (dynamic); with both, the solid is brought up to date after
 * every membrane step whose interval holds a load change. Time is n * dt (no accumulated
 * drift). With both modules the two are coupled both ways (coupling.c). The loop holds only
 * the modules' opaque handles. */
#include "sim.h"

#include <math.h>
#include <string.h>

#include "nervesim/common.h"
#include "coupling.h"
#include "electric/elec.h"
#include "sim_eta.h"
#include "sim_mech.h"
#include "sim_probes.h"

int sim_check_fibre_list(const NsList *l, const char *name, int nf, NsError *err) {
  for (int i = 0; i < l->n; i++) {
    double v = l->v[i];
    if (v != floor(v) || v < 1 || v > nf) {
      ns_err(err, "%s: entry %g is not a fibre number in 1..%d", name, v, nf);
      return NS_ERR_INPUT;
    }
  }
  return NS_OK;
}

int sim_check(const Scene *s, const Geometry *g, NsError *err) {
  /* both modules' probes read it (a mechanics-only scene indexed past the fibres with it) */
  int rc = sim_check_fibre_list(&s->output.probe_fibres, "[output] probe_fibres",
                                g->bundle.nfibre, err);
  if (rc) return rc;
  if (s->membrane.enabled && (rc = elec_check(s, g, err))) return rc;
  if (s->mechanics.enabled) {
    MechParams p;
    return mechs_params(&p, s, g, err);
  }
  return NS_OK;
}

typedef struct {
  Elec *e;
  Mechs *m;
  Coupling *c;
  hid_t out;
  const Geometry *g;
  /* loop counters: steps done, next probe / snapshot / checkpoint multiple, snapshots written */
  long n, next_probe, next_snap, next_ckpt;
  int nsnap;
  /* adaptive electrical steps: the clock is t (steps are not n dt) and a pending step's end
   * is t1_pending (fixed steps: both unused) */
  int adapt;
  double t, t1_pending;
  /* 1: step n+1 is under way: its membrane step and piezo update are done, its mechanics solve
   * was interrupted by a stop request (and the solid put back as it was before it); a resume
   * goes on from that solve */
  int pending;
} Run;

static int snapshot(Run *r, double t_ms, NsError *err) {
  int rc = NS_OK;
  char path[64];
  if (r->e) rc = elec_snapshot(r->e, r->out, r->nsnap, t_ms, err);
  if (r->m && !rc) rc = mechs_snapshot(r->m, r->out, r->nsnap, err);
  snprintf(path, sizeof path, "/fields/%06d", r->nsnap);
  if (!rc) rc = io_attr_f64(r->out, path, "time_ms", t_ms, err);
  r->nsnap++;
  return rc;
}

/* Advance modules from step n to n+1, from t to t1 (the loop is the one clock: every module
 * advances to t1, the last step clipped to t_end); the mechanics solves when its load moved
 * or the piezo eigenstrain changed, and the membrane then sees the solid's new strains. A stop
 * request in mid-solve returns NS_INTERRUPTED with the solid as before the solve and
 * r->pending set; with r->pending set (a resume of that state) the step starts at the solve. */
static int advance(Run *r, double t, double t1, NsTimers *tm, NsError *err) {
  int rc = NS_OK, solve = 1;
  if (!r->pending) {
    if (r->e && !r->adapt) rc = elec_step(r->e, t, t1, tm, err); /* adaptive: done already */
    solve = r->m && mechs_load_changes(r->m, t, t1);
    if (!rc && coupling_piezo(r->c, tm)) solve = 1;
  }
  r->pending = 0;
  if (!rc && solve) rc = mechs_advance(r->m, t1, tm, err);
  if (rc == NS_INTERRUPTED) r->pending = 1;
  if (!rc && solve) coupling_strains(r->c);
  return rc;
}

/* Everything a resume needs besides the modules' own tables: the loop counters, the step
 * under way, and the coupling's piezo reference voltages and update counter. */
static int run_state_io(Run *r, CkptIO *io) {
  CkptField t[7 + COUPLING_NFIELD] = {
      CKPT_VAL("n", &r->n), CKPT_VAL("next_probe", &r->next_probe),
      CKPT_VAL("next_snap", &r->next_snap), CKPT_VAL("nsnap", &r->nsnap),
      CKPT_VAL("pending", &r->pending), CKPT_VAL("t", &r->t),
      CKPT_VAL("t1_pending", &r->t1_pending),
  };
  size_t nt = r->adapt ? 7 : 5; /* the clock is state only when the steps are adaptive */
  nt += coupling_state_fields(r->c, t + nt);
  int rc = ckpt_table(io, "/state/loop", t, nt);
  if (!rc && r->e) rc = elec_state_io(r->e, io);
  if (!rc && r->m) rc = mechs_state_io(r->m, io);
  return rc;
}

/* The checkpoint file: written whole under a temporary name and renamed (io_commit), so the
 * previous checkpoint stays intact until the new one is complete. */
static int run_save(Run *r, const Scene *s, const SimOptions *o, double t_ms, NsError *err) {
  NsH5 h;
  if (io_create(&h, o->ckpt_path, 1, err)) return NS_ERR_IO;
  CkptIO io = {.file = h.file, .write = 1, .path = h.tmp, .err = err};
  int rc = output_write_scene_ckpt(h.file, s, err) || io_group(h.file, "/checkpoint", err) ||
           io_attr_str_fixed(h.file, "/checkpoint", "format", CKPT_FORMAT, err) ||
           io_attr_str_fixed(h.file, "/checkpoint", "output", o->out_path, err) ||
           io_attr_f64(h.file, "/checkpoint", "step", (double)r->n, err) ||
           io_attr_f64(h.file, "/checkpoint", "time_ms", t_ms, err);
  rc = rc ? NS_ERR_IO : run_state_io(r, &io); /* err names the file and the dataset */
  /* the snapshots written so far live in the output's temporary file: keep a copy */
  if (!rc && io_exists(r->out, "/fields") &&
      H5Ocopy(r->out, "/fields", h.file, "/fields", H5P_DEFAULT, H5P_DEFAULT) < 0) {
    ns_err(err, "%s: copying the field snapshots failed (disk full?)", h.tmp);
    rc = NS_ERR_IO;
  }
  if (!rc) rc = ckpt_finish(&io);
  if (!rc && io_commit(&h, err)) rc = NS_ERR_IO;
  if (rc) io_abort(&h);
  return rc;
}

static int run_restore(Run *r, const SimOptions *o, NsError *err) {
  CkptIO io = {.file = o->resume, .write = 0, .path = o->resume_path, .err = err};
  if (run_state_io(r, &io) || ckpt_finish(&io)) return NS_ERR_INPUT; /* a bad checkpoint */
  if (io_exists(o->resume, "/fields") &&
      H5Ocopy(o->resume, "/fields", r->out, "/fields", H5P_DEFAULT, H5P_DEFAULT) < 0) {
    ns_err(err, "%s: copying its field snapshots into the output failed", o->resume_path);
    return NS_ERR_IO;
  }
  return NS_OK;
}

/* After each step: a checkpoint when one is due or a stop was asked for. A periodic checkpoint
 * that cannot be written is a warning (the run itself is fine); a faulty state (non-finite
 * field) is an error and leaves the last good checkpoint in place. */
static int checkpoint_point(Run *r, const Scene *s, const SimOptions *o, double t1, double dt,
                            SimResult *res, NsError *err) {
  int sig = ckpt_stop_signal(r->n);
  double every = o->ckpt_every_ms;
  int due = every > 0 && t1 >= r->next_ckpt * every - 1e-9 * dt;
  if (due) r->next_ckpt = (long)floor(t1 / every + 1e-9) + 1;
  if (!due && !sig) return NS_OK;
  res->t_ms = t1, res->step = r->n;
  int rc = o->ckpt_path ? run_save(r, s, o, t1, err) : NS_OK;
  if (!rc && o->ckpt_path) res->ckpt = o->ckpt_path, res->ckpt_t_ms = t1;
  if (sig) {
    res->stop_signal = sig;
    if (rc) {
      char m[NS_ERR_MAX];
      snprintf(m, sizeof m, "%s", err->msg);
      ns_err(err, "stopped by %s at t = %.6g ms, but the checkpoint was not saved: %s",
             ckpt_signal_name(sig), t1, m);
    }
    return rc ? rc : NS_INTERRUPTED;
  }
  if (rc == NS_ERR_IO) {
    fprintf(stderr, "nervesim: warning: no checkpoint at t = %.6g ms: %s\n", t1, err->msg);
    return NS_OK;
  }
  return rc;
}

/* A module's seconds so far (0 before its first call; looking does not create the timer, so
 * the --profile table keeps the order of first use). */
static double timer_seconds(const NsTimers *t, const char *name) {
  for (int i = 0; i < t->n; i++)
    if (!strcmp(t->name[i], name)) return t->seconds[i];
  return 0;
}

/* Adaptive steps: the next time a step must end on (probe, snapshot, stimulus edge, load
 * breakpoint, the end of the run). */
static double next_stop(const Run *r, const Scene *s, double t) {
  double stop = fmin(s->scene.t_end_ms, r->next_probe * s->output.probe_interval_ms);
  if (s->output.snapshot_interval_ms > 0)
    stop = fmin(stop, r->next_snap * s->output.snapshot_interval_ms);
  stop = fmin(stop, elec_next_event(r->e, t));
  return r->m ? fmin(stop, mechs_next_breakpoint(r->m, t)) : stop;
}

int sim_run(const Scene *s, const Geometry *g, hid_t out, NsSummary *sum, const SimOptions *o,
            SimResult *res, NsError *err) {
  memset(res, 0, sizeof *res);
  if (!s->membrane.enabled && !s->mechanics.enabled) return NS_OK;
  Run r = {.out = out, .g = g, .next_probe = 1, .next_snap = 1, .next_ckpt = 1};
  int te = ns_timer_id(o->timers, "setup");
  ns_timer_start(o->timers, te);
  int rc = s->membrane.enabled ? elec_create(&r.e, s, g, err) : NS_OK;
  if (!rc && s->mechanics.enabled) rc = mechs_create(&r.m, s, g, err);
  if (!rc) rc = coupling_create(&r.c, s, g, r.e, r.m);
  r.adapt = r.e && elec_adaptive(r.e);
  if (!rc && o->resume > 0) rc = run_restore(&r, o, err);
  ns_timer_stop(o->timers, te);
  double t_end = s->scene.t_end_ms, probe_dt = s->output.probe_interval_ms;
  double snap_dt = s->output.snapshot_interval_ms;
  /* The electrical step drives the loop; without it the probe interval does. */
  double dt = r.e ? elec_dt_ms(r.e) : probe_dt;
  long steps = (long)ceil(t_end / dt - 1e-9);
  res->steps = r.adapt ? 0 : steps; /* adaptive: known at the end */
  if (!rc && o->resume > 0 && (r.n < (r.pending ? 0 : 1) ||
                               (r.adapt ? !(r.t < t_end) : r.n >= steps))) {
    ns_err(err, "%s: step %ld (t = %.9g ms) is not inside this scene's run", o->resume_path, r.n,
           r.adapt ? r.t : r.n * dt);
    rc = NS_ERR_INPUT;
  }
  if (!rc && o->resume > 0) {
    const double tr = r.adapt ? r.t : r.n * dt;
    res->ckpt = o->resume_path, res->ckpt_t_ms = tr;
    if (o->ckpt_every_ms > 0) r.next_ckpt = (long)floor(tr / o->ckpt_every_ms + 1e-9) + 1;
  }
  int tobs = ns_timer_id(o->timers, "probes"), tout = ns_timer_id(o->timers, "output");
  NsProgress pr;
  SimEta eta;
  sim_eta_init(&eta, s, g);
  double mech0 = timer_seconds(o->timers, "mechanics"), t_loop = ns_wtime();
  long n_loop = r.n; /* a resume measures from where it starts */
  ns_progress_begin(&pr, s->scene.name, o->quiet);
  if (!rc && o->resume <= 0) {
    if (r.e) elec_observe(r.e, 0.0, 1);
    if (r.m) mechs_observe(r.m, 0.0, 1);
    if (snap_dt > 0) rc = snapshot(&r, 0.0, err);
  }
  for (long n = r.n; (r.adapt ? r.t < t_end : n < steps) && !rc; n++) {
    double t = r.adapt ? r.t : n * dt, t1 = (n + 1) * dt;
    if (t1 > t_end) t1 = t_end;
    if (r.adapt && r.pending) t1 = r.t1_pending; /* its electrical step is done */
    else if (r.adapt && (rc = elec_adapt_step(r.e, t, next_stop(&r, s, t), &t1, o->timers, err)))
      break;
    r.t1_pending = t1;
    if ((rc = advance(&r, t, t1, o->timers, err))) {
      /* stopped in mid-solve: checkpoint the state at t (step n done, step n + 1 pending) */
      if (rc == NS_INTERRUPTED && !(rc = checkpoint_point(&r, s, o, t, dt, res, err)))
        rc = NS_ERR_INTERNAL; /* cannot be: the stop flag is set */
      break;
    }
    int record = t1 >= r.next_probe * probe_dt - 1e-9 * dt;
    if (record) r.next_probe = (long)floor(t1 / probe_dt + 1e-9) + 1;
    ns_timer_start(o->timers, tobs);
    if (r.e) elec_observe(r.e, t1, record);
    const int last = r.adapt ? !(t1 < t_end) : n + 1 == steps;
    if (r.m && (record || last)) mechs_observe(r.m, t1, record);
    ns_timer_stop(o->timers, tobs);
    if (snap_dt > 0 && t1 >= r.next_snap * snap_dt - 1e-9 * dt) {
      r.next_snap = (long)floor(t1 / snap_dt + 1e-9) + 1;
      ns_timer_start(o->timers, tout);
      rc = snapshot(&r, t1, err); /* err names the file and the dataset */
      ns_timer_stop(o->timers, tout);
    }
    r.n = n + 1;
    r.t = t1;
    if (pr.running) {
      long inc = 0, evals = 0;
      if (r.m) mechs_counts(r.m, &inc, &evals);
      ns_progress_update(&pr, sim_eta_update(&eta, r.n - n_loop, t1, inc, evals,
                                             timer_seconds(o->timers, "mechanics") - mech0,
                                             ns_wtime() - t_loop));
    }
    if (!rc && !last) rc = checkpoint_point(&r, s, o, t1, dt, res, err);
  }
  if (!rc && r.adapt) steps = res->steps = r.n;
  if (!rc) {
    res->step = steps, res->t_ms = t_end;
    ns_progress_end(&pr, 1);
    ns_timer_start(o->timers, tout);
    if (snap_dt == 0) rc = snapshot(&r, t_end, err); /* err names the file and the dataset */
    if (!rc && r.e) rc = elec_write(r.e, out, err);
    if (!rc && r.m) rc = mechs_write(r.m, out, err);
    ns_timer_stop(o->timers, tout);
    if (r.e) elec_summary(r.e, s, sum);
    if (r.m) mechs_summary(r.m, sum);
    if (!rc) rc = probes_paper(s, g, r.e, r.m, out, sum, err);
    if (!rc) rc = coupling_write(r.c, out, err);
    if (o->report) {
      if (r.adapt) {
        long acc, rej, forced;
        double h;
        elec_adapt_counts(r.e, &acc, &rej, &forced, &h);
        fprintf(o->report, "run: %ld adaptive steps (%ld rejected, %ld at dt_min above the "
                "tolerance), mean %.6g ms", steps, rej, forced, t_end / (double)steps);
      } else
        fprintf(o->report, "run: %ld steps of %.6g ms", steps, dt);
      if (r.m) {
        long inc, evals;
        mechs_counts(r.m, &inc, &evals);
        fprintf(o->report, "; mechanics: %ld increments (%ld piezo re-solves), %ld force "
                "evaluations", inc, coupling_piezo_solves(r.c), evals);
      }
      fprintf(o->report, "\n");
    }
  }
  ns_progress_end(&pr, 0); /* stopped or failed (a no-op after the 100 % line) */
  coupling_destroy(r.c);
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
