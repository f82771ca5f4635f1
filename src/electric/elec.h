/* Private to the driver: the electrical side of a scene (membrane patches + cables + stimulus
 * + probes) as one opaque object the time loop steps (src/electric/: elec.c, elec_scene.c,
 * elec_observe.c). The coupling (src/coupling.c) reads the patch voltages and hands the
 * solid's patch strains over with elec_set_patch_strains. */
#pragma once

#include <stdio.h>

#include "nervesim/cable.h"
#include "nervesim/checkpoint.h"
#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/membrane.h"
#include "nervesim/output.h"
#include "nervesim/timers.h"

typedef struct Elec Elec;

/* Checks that need the geometry (fibre numbers in range, step against the limits). */
int elec_check(const Scene *s, const Geometry *g, NsError *err);
int elec_create(Elec **e, const Scene *s, const Geometry *g, NsError *err);
void elec_destroy(Elec *e);
/* One membrane step from t_ms to exactly t1_ms (the caller owns the clock): gates,
 * currents, stimulus, cable. The step is the module's own dt when t1 - t is dt to round-off
 * (|t1 - t - dt| <= 1e-9 dt + 4 ulp(t1): a full step's arithmetic is bit-identical however
 * the caller formed t and t1), else t1 - t (a clipped last step, shorter than dt); with
 * adaptive steps always t1 - t (elec_adapt_step chooses it). */
int elec_step(Elec *e, double t_ms, double t1_ms, NsTimers *tm, NsError *err);
/* Probe sampling, spike and conduction-velocity detection at time t_ms (after a step). */
void elec_observe(Elec *e, double t_ms, int record);
int elec_write(const Elec *e, hid_t out, NsError *err); /* NsStatus; err names the dataset */
/* Field snapshot /fields/<index>: V_mV per cell (the owning fibre's slice potential in ICM and
 * cut cells, 0 in the grounded ECM). */
int elec_snapshot(const Elec *e, hid_t out, int index, double t_ms, NsError *err);
void elec_summary(const Elec *e, const Scene *s, NsSummary *sum);
/* The stable-step report: every limit, the step chosen, the expected cost. */
void elec_describe(FILE *f, const Scene *s, const Geometry *g);
/* Every slice potential at the probe times: v[(f nz + k) cap + s] mV, time[s] ms (s < nsamp). */
typedef struct {
  const double *v, *time;
  int nsamp, cap, nz;
} ElecProfile;
ElecProfile elec_profile(const Elec *e);
/* Median of v over the samples with t in [t0, t1) (robust to an action potential filling less
 * than half the window); NaN when the window holds no sample. */
double elec_window_median(const double *t, const double *v, int n, double t0, double t1);
/* After the patch strains changed: patches whose strain reached membrane.trauma_strain get
 * their fibre's traumatised fraction AC (permanently: damage does not heal on unloading). */
void elec_update_trauma(Elec *e);
/* The solid's per-patch strains (the membrane law's measure: total and plastic, n = patches)
 * for the following steps; copied in. Call elec_update_trauma after. */
void elec_set_patch_strains(Elec *e, const double *eps_total, const double *eps_plastic);
/* The patches' present potential (gathered from the cables), n = patches. */
const double *elec_patch_voltage(Elec *e);
double elec_dt_ms(const Elec *e);
/* Write or read the evolving state (checkpoint table under /state/elec). */
int elec_state_io(Elec *e, CkptIO *io);

/* ---- adaptive steps (numerics.dt_control = adaptive, elec_adapt.c) ---- */
int elec_adaptive(const Elec *e);
/* One accepted step from t towards the event time t_stop (landing on it exactly when it gets
 * there); *t1 is where it ended. Rejected tries are undone (gates, currents, V). */
int elec_adapt_step(Elec *e, double t, double t_stop, double *t1, NsTimers *tm, NsError *err);
/* The first stimulus pulse start or end after t_ms (INFINITY: none). */
double elec_next_event(const Elec *e, double t_ms);
/* Steps accepted, rejected, taken at dt_min above the tolerance; the next step's length (ms). */
void elec_adapt_counts(const Elec *e, long *accepted, long *rejected, long *forced, double *h);

/* ---- plausibility of the membrane step (elec_scene.c; docs/usage.md "Input and
 * plausibility checks") ---- */
/* The scene's active membrane (unstrained, AC = 0), space-clamped: rest, the fastest gate time
 * constant there, and the action potential after a 20 mV kick (rise = (V_peak - V_rest) / max
 * dV/dt). NAN where there is none (no stable rest; inexcitable: rise_ms). */
typedef struct {
  double v_rest_mV, tau_fast_ms, v_peak_mV, dvdt_max_mV_ms, rise_ms;
} ElecTimeScales;
ElecTimeScales elec_time_scales(const Scene *s);
#define ELEC_DT_WARN_RISE 0.05 /* warn when dt exceeds this fraction of the rise time */
#define ELEC_DT_WARN_TAU 0.1   /* ... or this fraction of the fastest gate time constant */
#define ELEC_V_BAND_MV 1000.0  /* |V| beyond this is a fault (stimulus or step too large); the
                                  squid axon reference passes 300 mV at its point-stimulated end */
/* dt above the rise time: NS_ERR_INPUT unless numerics.allow_coarse_dt; above the warning
 * fractions: one line on warn (NULL: none). Part of elec_check. */
int elec_check_dt(const Scene *s, FILE *warn, NsError *err);

/* ---- scene -> module parameters (elec_scene.c), exposed for tests/test_elec_defaults.c --- */
/* The scene's stored enum values mapped by name to the modules' enums; NS_ERR_INPUT (and
 * the key in err) for a value with no counterpart. */
typedef struct {
  CableMethod method;
  CableEnd ends;
  CableStimKind stim_kind;
  MembraneGates gates;
} ElecEnums;
int elec_enums(ElecEnums *en, const Scene *s, NsError *err);
/* membrane_params_default with the scene's [membrane] values, derived fields updated. */
void elec_membrane_params(MembraneParams *p, const Scene *s);
/* membrane_myelin_default with the scene's axolemma (C, thickness) and lamella count; the
 * axon diameter is per fibre, from the geometry. */
void elec_myelin_params(MembraneMyelin *my, const Scene *s);
/* cable_config_default with the scene's [cable] values (geometry fields left unset). */
int elec_cable_config(CableConfig *cfg, const Scene *s, NsError *err);
