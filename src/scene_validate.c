/* Scene validation: the cross-key checks (contradictory loads, list lengths, step counts) that
 * no single key's range can express; geometry checks that need the derived bundle are in
 * bundle_create. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "nervesim/scene.h"

int scene_check_steps(const Scene *s, NsError *err) {
  if (!s->membrane.enabled) return NS_OK;
  const double steps = (s->scene.t_end_ms + s->numerics.settle_ms) / (s->numerics.dt_us * 1e-3);
  if (steps > s->numerics.max_steps) {
    ns_err(err, "scene: (t_end_ms + settle_ms) / dt_us = (%g + %g) ms / %g us = %.3g membrane "
            "steps, more than [numerics] max_steps = %.3g (a larger dt_us, or raise max_steps "
            "if this is meant)", s->scene.t_end_ms, s->numerics.settle_ms, s->numerics.dt_us,
            steps, s->numerics.max_steps);
    return NS_ERR_INPUT;
  }
  return NS_OK;
}

double scene_load_ramp_ms(const Scene *s) {
  if (s->load.rate_per_s > 0) return s->load.stretch_percent / 100 / s->load.rate_per_s * 1e3;
  return s->load.ramp_ms;
}

/* The amplitude keys (docs/rate-injury.md): each belongs to one amplitude; a rate replaces
 * ramp_ms, so both given is a contradiction, not a precedence. */
static int check_amplitude(const Scene *s, const char *w, NsError *err) {
  static const char *name[] = {"ramp", "smooth_step", "table", "friedlander"};
  const int a = s->load.amplitude;
  const NsList *tb = &s->load.amplitude_table;
  Scene d;
  scene_defaults(&d);
  if (s->load.rate_per_s > 0) {
    if (s->load.ramp_ms > 0) {
      ns_err(err, "%s[load] rate_per_s = %g and ramp_ms = %g are both given: the rate sets the "
              "ramp time (stretch_percent/100/rate_per_s); give one of them", w,
              s->load.rate_per_s, s->load.ramp_ms);
      return NS_ERR_INPUT;
    }
    if (s->load.type != NS_LOAD_STRETCH) {
      ns_err(err, "%s[load] rate_per_s is a strain rate: it needs type = stretch", w);
      return NS_ERR_INPUT;
    }
    if (a != NS_AMP_RAMP && a != NS_AMP_SMOOTH_STEP) {
      ns_err(err, "%s[load] rate_per_s sets a ramp: it needs amplitude = ramp or smooth_step "
              "(got %s)", w, name[a]);
      return NS_ERR_INPUT;
    }
  }
  if ((a == NS_AMP_TABLE || a == NS_AMP_FRIEDLANDER) && s->load.ramp_ms > 0) {
    ns_err(err, "%s[load] ramp_ms = %g has no meaning with amplitude = %s (the %s gives the "
            "whole history); remove it", w, s->load.ramp_ms, name[a],
            a == NS_AMP_TABLE ? "amplitude_table" : "waveform");
    return NS_ERR_INPUT;
  }
  if (a != NS_AMP_TABLE && tb->n) {
    ns_err(err, "%s[load] amplitude_table is set but amplitude = %s (set amplitude = table)",
            w, name[a]);
    return NS_ERR_INPUT;
  }
  if (a == NS_AMP_TABLE) {
    if (tb->n < 4) {
      ns_err(err, "%s[load] amplitude = table needs amplitude_table with at least two "
              "time:fraction points (got %d)", w, tb->n / 2);
      return NS_ERR_INPUT;
    }
    if (tb->v[0] < 0) {
      ns_err(err, "%s[load] amplitude_table: the first time %g ms is negative (times are after "
              "on_ms)", w, tb->v[0]);
      return NS_ERR_INPUT;
    }
    for (int i = 2; i < tb->n; i += 2)
      if (!(tb->v[i] > tb->v[i - 2])) {
        ns_err(err, "%s[load] amplitude_table: times must increase (point %d: %g ms after %g "
                "ms)", w, i / 2 + 1, tb->v[i], tb->v[i - 2]);
        return NS_ERR_INPUT;
      }
  }
  if (a != NS_AMP_FRIEDLANDER &&
      (s->load.blast_duration_ms != d.load.blast_duration_ms ||
       s->load.blast_decay != d.load.blast_decay || s->load.blast_rise_us != d.load.blast_rise_us ||
       s->load.blast_rise != d.load.blast_rise)) {
    ns_err(err, "%s[load] blast_duration_ms/blast_decay/blast_rise_us/blast_rise are set but "
            "amplitude = %s (set amplitude = friedlander)", w, name[a]);
    return NS_ERR_INPUT;
  }
  return NS_OK;
}

/* x a whole number of steps dt to round-off (relative 1e-9: the loop's own tolerance)? The
 * nearest multiples below and above go to lo, hi (lo = hi = x's multiple when it is one). */
static int on_step_grid(double x, double dt, double *lo, double *hi) {
  const double r = x / dt, n = floor(r + 0.5);
  if (fabs(r - n) <= 1e-9 * fmax(n, 1.0)) {
    *lo = *hi = n * dt;
    return 1;
  }
  *lo = floor(r) * dt, *hi = ceil(r) * dt;
  return 0;
}

int scene_check_probe_interval(const Scene *s, NsError *err) {
  if (!s->membrane.enabled) return NS_OK; /* mechanics only: the interval is the loop's step */
  /* adaptive steps land on every probe time (sim.c), whatever the interval */
  if (s->numerics.dt_control == NS_DT_ADAPTIVE) {
    if (s->numerics.dt_min_us > s->numerics.dt_max_us) {
      ns_err(err, "scene: [numerics] dt_min_us = %g is above dt_max_us = %g",
             s->numerics.dt_min_us, s->numerics.dt_max_us);
      return NS_ERR_INPUT;
    }
    return NS_OK;
  }
  const double dt = s->numerics.dt_us * 1e-3, p = s->output.probe_interval_ms;
  double lo, hi;
  const int grid = on_step_grid(p, dt, &lo, &hi);
  if (p < dt && !grid) {
    ns_err(err, "scene: [output] probe_interval_ms = %g is shorter than the membrane step "
           "([numerics] dt_us = %g, %.6g ms): there is at most one sample per step; use "
           "probe_interval_ms = %.6g (every step) or a multiple of it, or a smaller dt_us", p,
           s->numerics.dt_us, dt, dt);
    return NS_ERR_INPUT;
  }
  if (!grid && !s->output.probe_off_grid) {
    ns_err(err, "scene: [output] probe_interval_ms = %g is not a whole number of membrane steps "
           "([numerics] dt_us = %g: %.4g steps); use %.6g or %.6g (%.0f or %.0f steps), or set "
           "[output] probe_off_grid = true to take each sample at the first step at or after a "
           "multiple of the interval", p, s->numerics.dt_us, p / dt, lo, hi, lo / dt, hi / dt);
    return NS_ERR_INPUT;
  }
  return NS_OK;
}

static int scene_fibre_count(const Scene *s) {
  return s->bundle.layout == NS_LAYOUT_LIST ? s->bundle.centres_um.n / 2
                                            : s->bundle.rows * s->bundle.cols;
}

/* [electrical] model = patch (docs/hh-patch.md): what a space-clamped patch can and cannot be. */
static int check_patch(const Scene *s, NsError *err) {
  if (s->electrical.model != NS_MODEL_PATCH && s->clamp.mode == NS_CLAMP_VOLTAGE)
    return ns_err(err, "scene: [clamp] mode = voltage clamps a patch: it needs [electrical] "
                  "model = patch (a cable cannot be clamped)"), NS_ERR_INPUT;
  if (s->electrical.model != NS_MODEL_PATCH) return NS_OK;
  const char *w = "scene: [electrical] model = patch";
  if (!s->membrane.enabled)
    return ns_err(err, "%s simulates the membrane: it needs [membrane] enabled = true", w),
           NS_ERR_INPUT;
  if (s->mechanics.enabled)
    return ns_err(err, "%s is a space-clamped membrane without a solid: set [mechanics] enabled "
                  "= false (a strain can be prescribed: [membrane] prescribed_strain, "
                  "prescribed_plastic_strain)", w), NS_ERR_INPUT;
  if (s->bundle.fibre_type == NS_FIBRE_MYELINATED)
    return ns_err(err, "%s is one uniform membrane: it needs [bundle] fibre_type = "
                  "unmyelinated", w), NS_ERR_INPUT;
  const int nf = scene_fibre_count(s);
  if (nf != 1)
    return ns_err(err, "%s is one patch: the bundle must have one fibre (it has %d; e.g. "
                  "[bundle] layout = list with one centre), whose geometry the output records",
                  w, nf), NS_ERR_INPUT;
  const double dt = s->numerics.dt_us * 1e-3;
  if (s->clamp.mode == NS_CLAMP_CURRENT) {
    if (s->stimulus.enabled && s->stimulus.kind != NS_STIM_GAUSSIAN)
      return ns_err(err, "%s: the current clamp injects [stimulus] amplitude_uA_cm2 as a "
                    "current density: set [stimulus] kind = gaussian (a point current in nA has "
                    "no patch area to act on; gaussian_voltage is the cable's voltage kick)", w),
             NS_ERR_INPUT;
    return NS_OK;
  }
  if (s->stimulus.enabled)
    return ns_err(err, "%s with [clamp] mode = voltage imposes V: a stimulus cannot act, set "
                  "[stimulus] enabled = false", w), NS_ERR_INPUT;
  if (s->clamp.off_ms < s->clamp.on_ms)
    return ns_err(err, "scene: [clamp] off_ms = %g is before on_ms = %g", s->clamp.off_ms,
                  s->clamp.on_ms), NS_ERR_INPUT;
  const char *nm[2] = {"on_ms", "off_ms"};
  const double tv[2] = {s->clamp.on_ms, s->clamp.off_ms};
  for (int i = 0; i < 2; i++) {
    double lo, hi;
    if (!on_step_grid(tv[i], dt, &lo, &hi))
      return ns_err(err, "scene: [clamp] %s = %g is not a whole number of membrane steps "
                    "([numerics] dt_us = %g): the clamp switches between steps; use %.6g or "
                    "%.6g", nm[i], tv[i], s->numerics.dt_us, lo, hi), NS_ERR_INPUT;
  }
  return NS_OK;
}

int scene_validate(const Scene *s, NsError *err) {
  const char *w = "scene: ";
  if (scene_check_steps(s, err) || scene_check_probe_interval(s, err) || check_patch(s, err))
    return NS_ERR_INPUT;
  if (s->load.off_ms < s->load.on_ms) {
    ns_err(err, "%s[load] off_ms = %g is before on_ms = %g", w, s->load.off_ms, s->load.on_ms);
    return NS_ERR_INPUT;
  }
  if (check_amplitude(s, w, err)) return NS_ERR_INPUT;
  const double ramp = scene_load_ramp_ms(s);
  if (ramp > 0 && s->load.on_ms + ramp > s->load.off_ms) {
    if (s->load.rate_per_s > 0)
      ns_err(err, "%s[load] rate_per_s = %g gives a ramp of %g ms (stretch_percent/100/rate) "
              "that does not fit between on_ms = %g and off_ms = %g", w, s->load.rate_per_s,
              ramp, s->load.on_ms, s->load.off_ms);
    else
      ns_err(err, "%s[load] ramp_ms = %g does not fit between on_ms = %g and off_ms = %g", w,
              s->load.ramp_ms, s->load.on_ms, s->load.off_ms);
    return NS_ERR_INPUT;
  }
  if (s->load.type == NS_LOAD_PRESSURE && !(s->load.pressure_kPa > 0)) {
    ns_err(err, "%s[load] type = pressure needs pressure_kPa > 0", w);
    return NS_ERR_INPUT;
  }
  if (s->load.type == NS_LOAD_STRETCH && !(s->load.stretch_percent > 0)) {
    ns_err(err, "%s[load] type = stretch needs stretch_percent > 0", w);
    return NS_ERR_INPUT;
  }
  if (s->load.type != NS_LOAD_PRESSURE && s->load.pressure_kPa > 0) {
    ns_err(err, "%s[load] pressure_kPa = %g is set but type is not pressure", w,
            s->load.pressure_kPa);
    return NS_ERR_INPUT;
  }
  if (s->load.type != NS_LOAD_STRETCH && s->load.stretch_percent > 0) {
    ns_err(err, "%s[load] stretch_percent = %g is set but type is not stretch", w,
            s->load.stretch_percent);
    return NS_ERR_INPUT;
  }
  if (s->bundle.layout == NS_LAYOUT_LIST) {
    const NsList *c = &s->bundle.centres_um, *d = &s->bundle.diameters_um;
    if (c->n == 0 || c->n % 2) {
      ns_err(err, "%s[bundle] layout = list needs centres_um as x,y pairs (got %d numbers)", w,
              c->n);
      return NS_ERR_INPUT;
    }
    if (d->n != 1 && d->n != c->n / 2) {
      ns_err(err, "%s[bundle] diameters_um has %d entries for %d fibres (give one, or one "
              "per fibre)", w, d->n, c->n / 2);
      return NS_ERR_INPUT;
    }
  } else if (s->bundle.centres_um.n || s->bundle.diameters_um.n) {
    ns_err(err, "%s[bundle] centres_um/diameters_um need layout = list", w);
    return NS_ERR_INPUT;
  }
  const NsList *hs = &s->material.hardening_stress_GPa, *he = &s->material.hardening_strain;
  if (s->material.hardening != NS_HARDENING_ELASTIC && (hs->n < 1 || hs->n != he->n || hs->n > 16)) {
    ns_err(err, "%s[material] hardening_stress_GPa and hardening_strain need the same number "
            "of points (1 to 16; got %d and %d)", w, hs->n, he->n);
    return NS_ERR_INPUT;
  }
  for (int i = 1; i < hs->n && i < he->n; i++)
    if (!(he->v[i] > he->v[i - 1])) {
      ns_err(err, "%s[material] hardening_strain must increase (point %d)", w, i + 1);
      return NS_ERR_INPUT;
    }
  int implicit_cable = s->cable.method == NS_CABLE_IMPLICIT || s->cable.method == NS_CABLE_CN ||
                       s->cable.method == NS_CABLE_TRBDF2;
  if (s->numerics.current_coupling == NS_COUPLING_LINEARIZED && !implicit_cable) {
    ns_err(err, "%s[numerics] current_coupling = linearized needs [cable] method = implicit, "
            "cn or trbdf2 (an explicit or RKL2 cable step has no implicit system to linearise "
            "in)", w);
    return NS_ERR_INPUT;
  }
  const NsList *edges[3] = {&s->grid.x_edges_um, &s->grid.y_edges_um, &s->grid.z_edges_um};
  for (int a = 0; a < 3; a++) {
    const NsList *e = edges[a];
    if (e->n == 1) {
      ns_err(err, "%s[grid] %c_edges_um needs at least two node coordinates", w, 'x' + a);
      return NS_ERR_INPUT;
    }
    for (int i = 1; i < e->n; i++)
      if (!(e->v[i] > e->v[i - 1])) {
        ns_err(err, "%s[grid] %c_edges_um must increase (entry %d: %g after %g)", w, 'x' + a,
                i + 1, e->v[i], e->v[i - 1]);
        return NS_ERR_INPUT;
      }
  }
  return NS_OK;
}
