/* Private to the electrical module: struct Elec and the helpers its three files share
 * (elec.c: create, destroy, step, checkpoint; elec_scene.c: the scene -> module parameter
 * conversion; elec_observe.c: probes, spikes, conduction velocity, outputs, reports). */
#pragma once

#include "cable_impl.h"
#include "elec.h"
#include "membrane_impl.h"

enum { Q_T, Q_V, Q_M, Q_H, Q_N, Q_THETA, Q_ENA, Q_EK, NQ }; /* probe quantities */
#define SPIKE_CAP 256

/* Patch groups (numerics.patch_groups, elec_groups.c): the patches of one slice whose kernel
 * inputs are equal to the bit share one integration. The per-patch arrays of Elec.ms stay the
 * record (inputs always; gates, I, G and v_patch after elec_groups_sync). */
typedef struct {
  int want, on;           /* the scene asks for groups; groups formed (the kernel runs on s) */
  int lumped;             /* the cable takes group current x group area (not bit-identical) */
  int stale, v_stale;     /* per-patch gates/I/G, v_patch lag the groups' (lazy scatter) */
  MembraneState s;        /* per group, first ng entries (capacity: one per patch) */
  int32_t *of;            /* per patch: its group */
  ptrdiff_t *rep;         /* per group: its first patch */
  uint64_t *key;          /* per group: hash of its inputs (scratch of the forming) */
  double *v;              /* per group: the V of the last kernel call */
  double *area;           /* per group: its patches' area (cm^2, summed in patch order) */
  ptrdiff_t *start;       /* per slice: its first group (nfibre nz + 1 offsets) */
} ElecGroups;

/* [electrical] model = patch: the space-clamped patch (patch.c); NULL in the cable mode. */
typedef struct ElecPatch ElecPatch;
/* numerics.dt_control = adaptive: the step-length control (elec_adapt.c); NULL when fixed. */
typedef struct ElecAdapt ElecAdapt;

struct Elec {
  const Geometry *g;
  MembraneParams mp;
  MembraneState ms;
  MembraneGates scheme;
  CableMethod method;
  int fast, nz, linearized;
  Cable cable;
  CableStim stim;
  int have_stim;
  double dt, alpha_mV2, t_end;
  double h_last;                  /* the last step's length: dt, or the clipped last step */
  double *v, *src, *istim, *cscale; /* nf*ld; cscale: C(V)/C0 */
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
  ElecPatch *patch;               /* non-NULL: patch mode (no cable, no patches of g) */
  ElecAdapt *adapt;               /* non-NULL: adaptive steps */
  char stim_text[96];             /* the stimulus strength as the scene gives it, for faults */
  ElecGroups grp;
};

/* Area-weighted slice values: channel densities, gates, reversal potentials. */
typedef struct {
  double gNa, gK, gL, cm, m, h, n, ENa, EK, ac, eps, eps_pl, area;
} SliceMean;
SliceMean elec_slice_mean(const Elec *e, int f, int k);

/* elec_scene.c: per-patch channel densities, areas and strains from the scene; the cable
 * from the geometry and the slices' membranes; the stimulus. */
int elec_patch_parameters(Elec *e, const Scene *s, NsError *err);
int elec_cable_from_geometry(Cable *c, const Scene *s, const Geometry *g, const double *cm_node,
                             const double *area_node, NsError *err);
int elec_setup_stimulus(Elec *e, const Scene *s, NsError *err);

/* elec_adapt.c: the controller's setup (NS_OK and nothing when the scene's step is fixed),
 * teardown, checkpoint table, and the buffer elec_step keeps the TR stage in (NULL: fixed). */
int elec_adapt_create(Elec *e, const Scene *s, NsError *err);
void elec_adapt_destroy(ElecAdapt *a);
int elec_adapt_state_io(Elec *e, CkptIO *io);
double *elec_adapt_vg(Elec *e);

/* elec_groups.c. init: allocate (want = scene key); form: (re)build the groups from the
 * per-patch state by exact equality (after any change of a patch's inputs); sync: scatter the
 * groups' gates, I, G and V to the per-patch arrays; step: the membrane kernel on the groups
 * (V gathered per group), the fault count as membrane_state_step's; fini: free. */
int elec_groups_init(Elec *e, int mode);
void elec_groups_form(Elec *e);
void elec_groups_sync(Elec *e);
ptrdiff_t elec_groups_step(Elec *e, MembraneGates scheme, double dt_ms);
void elec_groups_fini(Elec *e);
