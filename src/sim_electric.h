/* Private to the driver: the electrical side of a scene (membrane patches + cables + stimulus
 * + probes) as one object the time loop steps. The coupling issue sets strains through
 * elec_membrane(). */
#pragma once

#include <stdio.h>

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
/* One membrane step from t_ms: gates, currents, stimulus, cable. */
int elec_step(Elec *e, double t_ms, NsTimers *tm, NsError *err);
/* Probe sampling, spike and conduction-velocity detection at time t_ms (after a step). */
void elec_observe(Elec *e, double t_ms, int record);
int elec_write(const Elec *e, hid_t out, NsError *err); /* NsStatus; err names the dataset */
/* Field snapshot /fields/<index>: V_mV per cell (the owning fibre's slice potential in ICM and
 * cut cells, 0 in the grounded ECM). */
int elec_snapshot(const Elec *e, hid_t out, int index, double t_ms, NsError *err);
void elec_summary(const Elec *e, const Scene *s, NsSummary *sum);
/* The stable-step report: every limit, the step chosen, the expected cost. */
void elec_describe(FILE *f, const Scene *s, const Geometry *g);
MembraneState *elec_membrane(Elec *e);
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
/* The patches' present potential (gathered from the cables), n = patches. */
const double *elec_patch_voltage(Elec *e);
double elec_dt_ms(const Elec *e);
/* Write or read the evolving state (checkpoint table under /state/elec). */
int elec_state_io(Elec *e, CkptIO *io);
