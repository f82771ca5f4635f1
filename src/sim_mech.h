/* Private to the driver: the mechanics side of a scene (the solid over the whole grid) with
 * its probes, per-fibre strain summary and outputs. */
#pragma once

#include <stdio.h>

#include "nervesim/checkpoint.h"
#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/mech.h"
#include "nervesim/output.h"
#include "nervesim/timers.h"

typedef struct Mechs Mechs;

int mechs_create(Mechs **m, const Scene *s, const Geometry *g, NsError *err);
void mechs_destroy(Mechs *m);
/* Bring the solid to t_ms (solves only when the load or the eigenstrain changed). */
int mechs_advance(Mechs *m, double t_ms, NsTimers *tm, NsError *err);
/* 1 when the interval (t0, t1] contains a load breakpoint or lies inside a ramp. */
int mechs_load_changes(const Mechs *m, double t0_ms, double t1_ms);
/* The first load breakpoint (on, end of ramp, off, table points) after t_ms; INFINITY: none. */
double mechs_next_breakpoint(const Mechs *m, double t_ms);
/* Probe sampling at t_ms (record = store a sample) and summary tracking. */
void mechs_observe(Mechs *m, double t_ms, int record);
int mechs_write(const Mechs *m, hid_t out, NsError *err); /* NsStatus; err names the dataset */
int mechs_snapshot(const Mechs *m, hid_t out, int index, NsError *err);
void mechs_summary(const Mechs *m, NsSummary *sum);
/* The eigenstrain the next solve sees (6 components xx yy zz yz xz xy, component q of cell c
 * at eig[q cs + c], cs >= grid ncell): copied in; a solve follows when it changed. */
void mechs_set_eigenstrain(Mechs *m, const double *eig, ptrdiff_t cs);
/* The membrane layer's piezo thickness change per patch (m), for its own strain (with
 * membrane.layer_strain): copied in; the next solve's layer return uses it. */
void mechs_set_layer_thinning(Mechs *m, const double *dt_m);
/* Write or read the evolving state (checkpoint tables under /state/mechs and /state/mech). */
int mechs_state_io(Mechs *m, CkptIO *io);
/* Per-patch membrane strains for the coupling: the law's measure (membrane.strain_measure:
 * axial log strain, areal, or largest principal log strain) and the equivalent plastic strain;
 * copies and returns 1 only when the solid moved since the last call. */
int mechs_patch_strains(Mechs *m, double *eps_total, double *eps_plastic);
/* Slice profiles at the probe times: q[MP_*][(f nz + k) cap + s]; time[s] ms (s < nsamp). */
enum { MP_UR, MP_UZ, MP_ETOT, MP_PE, MP_N };
typedef struct {
  const double *q[MP_N], *time;
  int nsamp, cap, nz;
} MechsProfile;
MechsProfile mechs_profile(const Mechs *m);
/* Quasistatic increments solved and force evaluations (sweeps) spent so far. */
void mechs_counts(const Mechs *m, long *increments, long *evaluations);
void mechs_describe(FILE *f, const Scene *s, const Geometry *g);
/* Scene -> module parameters. */
int mechs_params(MechParams *p, const Scene *s, const Geometry *g, NsError *err);
