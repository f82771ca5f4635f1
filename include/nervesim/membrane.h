/* nervesim membrane: Hodgkin–Huxley patches with strain-dependent channels, coupled
 * left-shift (CLS) of Na channels, voltage-dependent capacitance and the Platkiewicz–Brette
 * threshold. docs/model.md (c), (d1), (d3), (e).
 *
 * Units (HH units throughout the membrane): V mV, t ms, g mS/cm^2, C uF/cm^2,
 * I uA/cm^2 (outward positive), charge q in nC/cm^2 (= uF/cm^2 x mV).
 *
 * Strain measure (docs/model.md d1, g4): the kernels take, per patch, two strains already in the
 * law's measure eps_s (dimensionless, >= 0 means stretched membrane):
 *   eps_total   the membrane strain now (the caller's choice of measure: the areal strain
 *               sqrt(1+eps_axial)-1 of an incompressible cylinder, membrane_areal_strain(), as
 *               NEURITE does, or the maximum principal log strain recommended in g4);
 *   eps_plastic the plastic part of that strain (permanent; never decreases in the mechanics).
 * The law uses eps = max(eps_total, eps_plastic, 0): the plastic strain keeps the shift
 * after unloading, and compression (negative values) is not damage.
 * damage d = (eps/eps_max)^n for eps <= eps_max, 1 beyond;  E_i = E_i0 (1 - d);
 * LS_Na = d E_Na0 (all Na gates, both populations);  LS_K = d E_K0 only with k_shift on.
 * CLS: a fraction AC of Na channels has its gates at V + LS_Na + LS_mV (Boucher 2012).
 * E_L is held fixed (never re-solved; d1), so the resting potential moves with strain. */
#pragma once

#include <stddef.h>

#include "nervesim/common.h"
#include "nervesim/kernels/membrane_hh.h"

typedef enum { MEMBRANE_GATES_RL = 0, MEMBRANE_GATES_FE = 1, MEMBRANE_GATES_RL2 = 2 } MembraneGates;
typedef enum { MEMBRANE_UNMYELINATED = 0, MEMBRANE_NODE = 1, MEMBRANE_INTERNODE = 2 } MembraneKind;


/* The per-patch state (gates, channel densities, strains, currents): layout private to the
 * module (src/electric/membrane_impl.h). */
typedef struct MembraneState MembraneState;

/* Myelinated internode: passive axolemma in series with the myelin (docs/model.md c, NEURITE). */
typedef struct {
  double axon_diameter_um;
  double axolemma_thickness_nm;
  double axolemma_R_ohm_m2;        /* specific membrane resistance */
  double axolemma_C_uF_cm2;
  int n_lamellae;
  double lamella_thickness_nm;
  double myelin_resistivity_ohm_m;
  double myelin_permittivity_F_m;
} MembraneMyelin;

/* Spike onset detector per fibre/probe (docs/model.md e, ModelDB 153660 criterion): an onset is
 * counted when armed and V > theta and dV/dt > dVdt_min; it then disarms and re-arms when
 * V falls back below theta. Onset times beyond capacity are counted but not stored. */
typedef struct {
  int armed;
  int count;
  double dVdt_min_mV_ms;            /* 10 mV/ms by default */
  double *times_ms;                 /* caller-owned, may be NULL */
  int capacity;
} MembraneSpikeDetector;

/* ---- parameters (src/electric/membrane.c) ---- */
void membrane_params_default(MembraneParams *p);
void membrane_params_update(MembraneParams *p);
/* Sourced per-area defaults for each patch kind (internode: series helper on the myelin). */
void membrane_patch_defaults(MembraneKind kind, const MembraneMyelin *my, double *gNa_mS_cm2,
                             double *gK_mS_cm2, double *gL_mS_cm2, double *cm_uF_cm2);
void membrane_myelin_default(MembraneMyelin *my);
/* Series axolemma + myelin, referred to the axolemma area: leak gL and capacitance cm. */
NsStatus membrane_internode_series(const MembraneMyelin *my, double *gL_mS_cm2, double *cm_uF_cm2);

/* ---- state ---- */
/* *s = n patches with the unmyelinated defaults (CLS gates too when with_cls), or NULL and
 * the status. */
NsStatus membrane_state_create(MembraneState **s, ptrdiff_t n, int with_cls);
void membrane_state_destroy(MembraneState *s); /* NULL is fine */
/* Copy n per-patch strains in (the law's measure, see the top of this file). */
void membrane_state_set_strains(MembraneState *s, const double *eps_total,
                                const double *eps_plastic);
/* The ionic current density of each patch after the last step, uA/cm^2 (n values). */
const double *membrane_state_current(const MembraneState *s);
/* Gates of patch i to their steady state at V_mV[i]. */
void membrane_state_set_steady(MembraneState *s, const MembraneParams *p, const double *V_mV);
/* Resting potential of one patch (lowest zero of the steady-state I-V curve with
 * dI/dV > 0, to round-off); NAN if none in [-150, 60] mV. */
double membrane_rest_potential(const MembraneParams *p, double gNa, double gK, double gL,
                               double ac, double eps, double eps_pl);
/* One step of all patches: gates by `scheme` at V_mV, then s->I and s->G. Returns problems.
 * RL2 uses the RL kernel: for second order the driver keeps the gates half a step ahead of V
 * (Strang; two RL half steps at the same V are one RL step), starting with one dt/2 call,
 * and advances V with the frozen-gate G (e.g. exponential or Crank–Nicolson in V), as
 * membrane_patch_advance does for one patch. */
ptrdiff_t membrane_state_step(MembraneState *s, const MembraneParams *p, MembraneGates scheme,
                              int fast, double dt_ms, const double *V_mV);

/* ---- single isolated patch (src/electric/membrane.c): V, gates; charge-conserving C(V) ---- */
typedef struct {
  double V_mV, m, h, n, m_ls, h_ls;
  double gNa, gK, gL, cm, ac, eps, eps_pl;
} MembranePatch;
void membrane_patch_init_rest(MembranePatch *pt, const MembraneParams *p);
/* Advance by dt with constant stimulus I_stim (injected, depolarising positive, uA/cm^2):
 *  RL:  gates RL at V^n, q += dt (I_stim - I_ion(V^n, new gates))              (1st order)
 *  FE:  gates and charge by forward Euler at (V^n, old gates)                   (1st order)
 *  RL2: Strang: gates RL dt/2 at V^n; charge by exponential Rosenbrock–Euler with the
 *       frozen-gate Jacobian; gates RL dt/2 at V^{n+1}.                        (2nd order)
 * Returns the number of problems (NaN, gates outside [0, 1]). */
int membrane_patch_advance(MembranePatch *pt, const MembraneParams *p, MembraneGates scheme,
                           double dt_ms, double I_stim_uA_cm2);

/* ---- threshold and spikes (src/electric/membrane.c) ---- */
/* theta = V_a - k_a ln[gNa h (E_Na - V_a) / (k_a (gL + gK n^4))] (docs/model.md e); +INFINITY
 * when the log argument is <= 0 (no Na drive, e.g. internodes: inexcitable). */
double membrane_threshold(const MembraneParams *p, double gNa, double gK, double gL, double h,
                          double n, double E_Na_mV);
void membrane_spike_init(MembraneSpikeDetector *d, double *times_ms, int capacity);
/* Feed one sample; returns 1 when an onset is detected at this sample. */
int membrane_spike_update(MembraneSpikeDetector *d, double t_ms, double V_mV, double dVdt_mV_ms,
                          double theta_mV);

/* Inverse of membrane_vdc_charge by Newton from V_guess (exact to round-off). */
double membrane_vdc_voltage(double C0_uF_cm2, double alpha_per_mV2, double q_nC_cm2,
                            double V_guess_mV);
