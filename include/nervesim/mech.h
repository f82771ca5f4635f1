/* nervesim mechanics: explicit finite-strain hex8 solid on the structured grid.
 *
 * Units: SI throughout (m, Pa, s, kg, N, J).
 *
 * Formulation (see kernels/mech_hex8.c and kernels/mech_material.c for the citations):
 * - Element: 8-node hex, one-point (uniform-strain) integration in the reference configuration
 *   (total Lagrangian: F = I + sum_I u_I (x) g0_I, g0 the mean shape-function gradient of the
 *   undeformed rectilinear cell), nodal forces f_I = V0 P g0_I with P = sigma cof(F), plus
 *   Flanagan-Belytschko (1981) stiffness hourglass control (coefficient `hourglass_coef`).
 * - Production stress update (MECH_FORM_JAUMANN): hypoelastic-plastic Cauchy stress, Jaumann rate
 *   integrated with the incrementally objective midpoint algorithm of Hughes & Winget (1980).
 *   Verification update (MECH_FORM_LOG): hyperelastic-plastic Hencky model with the exponential
 *   map return (Simo 1992; Simo & Hughes 1998 ch. 9), Kirchhoff stress, elastic b_e stored.
 * - J2 radial return against a tabulated piecewise-linear hardening curve sigma_y(ep), walked
 *   segment by segment in closed form (no Newton loop), flat after the last point.
 *
 * Hardening tables (docs/model.md (b), (g)2):
 * - default, "Abaqus" reading: pairs (true stress, equivalent plastic strain):
 *   {(0.21 GPa, 0), (0.65 GPa, 0.65)} -> H = 0.677 GPa, elasto-plastic tangent E H/(E+H) = 0.404 GPa.
 * - "literal" reading: the seed's pairs are (total strain, stress) (0.21, 0.21 GPa),
 *   (0.65, 0.65 GPa); converted with ep = eps - sigma/E both lie at ep = 0, i.e. the curve is
 *   elastic to 0.65 GPa and perfectly plastic after (mech_material_set_total_strain_table).
 *
 * Loads and constraints: the origin node is encastre, the z = 0 face held axially (uz = 0).
 * Lateral pressure acts on the outer x and y faces as a FOLLOWER load: on the current area and
 * along the current normal of each face quad (vector area = d1 x d2 / 2 of its diagonals, lumped
 * 1/4 per node), because a fluid-like confining pressure turns with the surface. Axial stretch is
 * a prescribed uz on the z = L face. Load history: factor 0 before on_s, ramp (ramp_s, 0 = step) to
 * 1, held, and from off_s ramped back to 0. At off_s a stretch is "removed" by default by
 * releasing the end (MECH_RELEASE_FORCE: the z = L constraint becomes a dead nodal force equal to
 * the support force at release, scaled down to 0), so plastic strain stays; MECH_RELEASE_DISPLACEMENT
 * drives the end back to uz = 0 instead. The ramp's shape, a table or a blast waveform replace
 * the linear ramp by MechLoad.amplitude (src/mech/loads.c, docs/rate-injury.md).
 */
#pragma once

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "nervesim/common.h"
#include "nervesim/grid.h"
#include "nervesim/kernels/mech_material.h"

#define MECH_BC_DRIVEN 8u /* bc bit: uz prescribed by the end-displacement load */

typedef enum { MECH_QUASISTATIC = 0, MECH_DYNAMIC = 1 } MechMode;
typedef enum { MECH_RELEASE_FORCE = 0, MECH_RELEASE_DISPLACEMENT = 1 } MechRelease;
/* Quasi-static solver: plain damped relaxation, or FAS multigrid with the relaxation sweep as
 * the smoother (src/mech/qs_fas.c; experimental: converges, falls back to relaxation if it does not,
 * but its V-cycle count still grows with the grid at nu = 0.49), or nonlinear preconditioned
 * conjugate gradients (src/mech/qs_cg.c, default). */
typedef enum { MECH_QS_RELAX = 0, MECH_QS_FAS = 1, MECH_QS_CG = 2 } MechQsSolver;
/* Elastic moduli of a cell cut by a fibre surface, from its fibre volume fraction phi
 * (mech_set_fibre_fraction; docs/region-materials.md): centre = the cell's region material
 * (a staircase); voigt = arithmetic mean of the bulk and shear moduli; reuss = harmonic mean;
 * geometric = log-mean (K_f^phi K_e^(1-phi), the same for G); laminate = the exact stiffness
 * of a layered cell about the surface normal (Backus 1962: transversely isotropic). */
typedef enum {
  MECH_MIX_CENTRE = 0, MECH_MIX_VOIGT = 1, MECH_MIX_REUSS = 2, MECH_MIX_GEOMETRIC = 3,
  MECH_MIX_LAMINATE = 4
} MechMixing;
/* What a failed solve or step ran into (docs/usage.md "Faults"); mech_error says it in words. */
typedef enum {
  MECH_FAULT_NONE = 0,
  MECH_FAULT_INVERTED,  /* an element with J = det F <= 0 */
  MECH_FAULT_NOCONV,    /* quasistatic: residual above tol_force after max_iter */
  MECH_FAULT_DIVERGED,  /* NaN/Inf in the residual or the nodal update */
  MECH_FAULT_ENERGY,    /* dynamic: the energy balance grew past energy_tol */
  MECH_FAULT_STEP,      /* dynamic: a fixed step above the element limit, refused */
  MECH_FAULT_MINSTEP    /* dynamic: the element limit fell below dt_min_fraction of the first */
} MechFault;

/* ---- material ------------------------------------------------------------------------- */
typedef struct {
  double E_Pa, nu;
  double density_kg_m3;       /* physical density (dynamic mode), default 1000 [R] */
  int npts;                   /* hardening points; 0 = purely elastic */
  double sy_Pa[MECH_MAXPTS];  /* true (Cauchy; Kirchhoff in MECH_FORM_LOG) yield stress */
  double ep[MECH_MAXPTS];     /* equivalent plastic strain, strictly increasing, ep[0] = 0 */
} MechMaterial;

/* 1 GPa, 0.499, 1000 kg/m^3, the default Abaqus-style table (the scene schema's defaults). */
void mech_material_default(MechMaterial *m);
/* Literal reading: n (total strain, stress) pairs converted to a plastic-strain table
 * (ep = eps - sigma/E; points that do not increase ep are merged, the largest stress kept).
 * Returns NS_ERR_INPUT on bad tables. */
int mech_material_set_total_strain_table(MechMaterial *m, int n, const double *eps_total,
                                         const double *sigma_Pa);

/* Kernel form (Lame constants, hardening segments) of a material. */
int mech_matk_from_material(MechMatK *k, const MechMaterial *m);

/* ---- module (src/mech/) ----------------------------------------------------------------- */
/* The load's amplitude (its history as a fraction of the magnitude); src/mech/loads.c. */
typedef enum {
  MECH_AMP_RAMP = 0,        /* linear ramp over ramp_s up at on_s, down at off_s */
  MECH_AMP_SMOOTH = 1,      /* the same with Abaqus' SMOOTH STEP quintic on each ramp */
  MECH_AMP_TABLE = 2,       /* piecewise linear (time after on_s, fraction) points */
  MECH_AMP_FRIEDLANDER = 3  /* blast wave arriving at on_s, peak after rise_s, decay over td_s */
} MechAmplitude;
#define MECH_AMP_TABLE_MAX 32

typedef struct {
  double on_s, off_s, ramp_s;  /* history: defaults 2 ms, 67 ms, 0 (step) */
  MechAmplitude amplitude;     /* default MECH_AMP_RAMP */
  int ntable;                  /* MECH_AMP_TABLE: points, times increasing from >= 0 */
  double table_t_s[MECH_AMP_TABLE_MAX], table_a[MECH_AMP_TABLE_MAX];
  double blast_td_s, blast_b;  /* Friedlander positive-phase duration and decay coefficient */
  double blast_rise_s;         /* rise from 0 to the peak (0 = a shock jump) */
  int blast_rise_smooth;       /* 1: the rise is a smooth step, 0: linear */
  double pressure_Pa;          /* lateral follower pressure (compression positive) */
  double end_displacement_m;   /* prescribed uz of the z = L face at full load */
  int stretch;                 /* 1: the z = L face is displacement-driven */
  MechRelease release;
} MechLoad;

typedef struct {
  MechMode mode;
  MechFormulation formulation;
  MechMaterial mat[NS_NREGION]; /* ECM: elastic 5.2 MPa; ICM and myelin: the fibre's J2 law
                                   (docs/region-materials.md, the schema's defaults) */
  MechMixing mixing;            /* cut cells, default MECH_MIX_VOIGT */
  MechLoad load;
  double hourglass_coef;          /* FB kappa, default 0.05 */
  /* quasistatic (dynamic relaxation) */
  double qs_max_increment;        /* largest load-factor change per increment, default 0.02 */
  double qs_tol_force;            /* ||r_free|| <= tol ||reaction or applied||, default 1e-4 */
  double qs_tol_energy;           /* KE <= tol * internal energy, default 1e-10 */
  int qs_max_iter;                /* per increment, default 200000 */
  double qs_mass_safety;          /* masses = safety * Gershgorin bound, default 1.1 */
  double eig_tol;                 /* re-solve when max|eig - eig_n| exceeds it, default 1e-6 */
  int eig_elastic;                /* 1: a re-solve at a held load (eigenstrain only) is elastic
                                     about the committed plastic state, default 1 */
  MechQsSolver qs_solver;         /* default MECH_QS_CG; MECH_QS_RELAX the damped relaxation,
                                     MECH_QS_FAS experimental (src/mech/qs_fas.c) */
  double qs_elastic_increment;    /* largest load-factor step while no cell yields (default 1:
                                     one step to first yield, then qs_max_increment steps);
                                     <= qs_max_increment restores fixed increments */
  double qs_elastic_strain;       /* largest displacement-gradient change of one elastic step,
                                     default 0.02 */
  int qs_cg_coarse;               /* CG: 1 = two-level preconditioner, masses plus a global
                                     polynomial coarse space (default), 0 = masses only */
  int qs_cg_no_reuse;             /* 1: the commit of a CG increment evaluates the state again
                                     instead of taking the CG's confirming evaluation (the
                                     reference path of tests/test_mech_outputs.c), default 0 */
  int mg_pre, mg_post;            /* smoothing sweeps per level before/after the coarse
                                     correction, defaults 8, 8 */
  int mg_coarse_iter;             /* sweeps on the coarsest level, default 400 */
  int mg_max_levels;              /* 0 = as many as the grid allows */
  /* dynamic */
  double dt_safety;               /* default 0.9 */
  double dt_growth;               /* max step ratio per step, default 1.05 */
  double dt_fixed_s;              /* 0: automatic; else this step (refused above the limit) */
  int allow_unstable;             /* 1: run a fixed step above the limit (tests the detector) */
  double mass_scale_dt_s;         /* selective mass scaling to this element step, 0 = off */
  double dt_min_fraction;         /* automatic step: a fault when the element limit falls below
                                     this fraction of the first step's limit (crushing), 0 =
                                     never, default 1e-3 */
  double bv_lin, bv_quad;         /* bulk viscosity, defaults 0.01 and 1.2 */
  double energy_tol;              /* balance error that flags an instability, default 0.05 */
  int history_stride;             /* dynamic: record every n steps, default 100 */
  double t_final_s;               /* dynamic: the run's end. A call of mech_advance to an
                                     earlier time takes whole steps and may end up to one step
                                     past it (the outputs sample that state); the last step is
                                     cut to land on t_final_s. 0: every call cuts its last step
                                     to land on its time (default) */
} MechParams;
/* The scene schema's defaults (src/scene_keys.c) for every field a key sets (tests/test_defaults.c). */
void mech_params_default(MechParams *p);

/* The history: one row per quasi-static increment, or every history_stride-th dynamic step
 * (all quantities of a row at the same step). Columns in mech_history_columns' order; the
 * energy terms and the reactions are described there (src/mech/output.c) and in
 * docs/dynamics-verification.md. */
enum {
  MECH_H_TIME, MECH_H_UTOP, MECH_H_PRESSURE, MECH_H_REACTION, MECH_H_REACTION_HELD,
  MECH_H_REACTION_LOADED, MECH_H_ITER, MECH_H_EINT, MECH_H_EEL, MECH_H_EPL, MECH_H_EKIN,
  MECH_H_EHG, MECH_H_EVISC, MECH_H_WEXT, MECH_H_EBAL, MECH_H_EBAL_REL, MECH_H_EJUMP, MECH_H_NCOL
};
typedef struct {
  ptrdiff_t n, cap;
  union {
    double *col[MECH_H_NCOL];
    struct {
      double *time_s, *applied_displacement_m, *pressure_Pa, *reaction_force_N;
      double *reaction_held_N, *reaction_loaded_N, *iterations;
      double *e_internal_J, *e_elastic_J, *e_plastic_J, *e_kinetic_J, *e_hourglass_J,
          *e_viscous_J, *w_external_J, *e_balance_J, *e_balance_rel, *e_jump_J;
    };
  };
} MechHistory;
typedef struct {
  const char *name, *unit;
} MechHistoryColumn;
extern const MechHistoryColumn mech_history_columns[MECH_H_NCOL];

/* Energies (J) from the start. internal: stress work, trapezoid on the nodal forces (elastic
 * stored plus plastic dissipated); elastic: stored elastic energy of the present stress;
 * plastic: plastic dissipation (trapezoid on the yield stress); hourglass: stored energy of the
 * (conservative, stiffness) hourglass springs; viscous: bulk-viscosity dissipation (trapezoid);
 * kinetic: 1/2 v_n M v_n, v_n the mean of the half-step velocities (dynamic mode; >= 0);
 * jump: dynamic mode, 1/8 sum m |v_{n+1/2} - v_{n-1/2}|^2, the part of that kinetic energy
 * the central difference does not conserve: kinetic - jump = 1/2 v_{n-1/2} M v_{n+1/2} is the
 * form it does (kernels/mech_relax.c), so balance closes to rounding, and the conventional
 * balance with the integer-step kinetic energy is off by exactly -jump; external: work of
 * loads and supports (trapezoid). The dynamic mode has no damping term (the update is
 * undamped). */
typedef struct {
  double internal, elastic, plastic, kinetic, hourglass, viscous, external, jump;
  double balance; /* external - (internal + hourglass + kinetic - jump + viscous) */
} MechEnergies;

typedef struct {
  int status;              /* NsStatus of the last call */
  long iterations;         /* relaxation sweeps (QS) or steps (dynamic) in the last call */
  int increments;          /* QS load increments solved in the last call */
  long max_iter_increment; /* largest sweep count of one increment */
  long vcycles;            /* FAS: V-cycles in the last call (iterations = fine-grid sweeps, i.e.
                              fine force evaluations, smoothing + residuals) */
  double residual;         /* last relative residual */
  int asleep;              /* 1: nothing drove the mechanics */
} MechSolveInfo;

/* The state is private to src/mech/ (src/mech/mech_impl.h). */
typedef struct MechState MechState;

/* Allocate and initialise *st (NULL on failure; err says why, except when out of memory).
 * region: per-cell ids (copied), NULL = all ICM (a homogeneous fibre block). g must outlive
 * the state. */
int mech_create(MechState **st, const Grid *g, const MechParams *p, const uint8_t *region,
                NsError *err);
/* Cut cells (before the first solve): phi[c] in [0, 1] is cell c's volume fraction of fibre
 * material (that of its region when MYELIN, else ICM), the rest ECM; (nx, ny)[c] the unit
 * in-plane normal of its fibre surface (MECH_MIX_LAMINATE only; may be NULL otherwise). Its
 * elastic moduli mix by p.mixing; its single J2 point takes the yield curve of the larger
 * fraction (documented approximation, docs/region-materials.md). No-op for MECH_MIX_CENTRE
 * or identical materials. */
int mech_set_fibre_fraction(MechState *st, const double *phi, const double *nx,
                            const double *ny, NsError *err);
void mech_destroy(MechState *st); /* NULL is fine */
/* Constrain extra components of a node (bitmask 1|2|4) at zero displacement. */
void mech_constrain_node(MechState *st, ptrdiff_t node, unsigned mask);
/* The load factor at t_s (fraction of pressure_Pa / end_displacement_m): the one function
 * both the dynamic and the quasi-static solvers (and the drivers) take the history from. */
double mech_load_factor(const MechLoad *l, double t_s);
/* The history's kinks and jumps (where the quasi-static walk must land), ascending, at most
 * max of them; returns the count. */
int mech_load_breakpoints(const MechLoad *l, double *t_s, int max);
/* Abaqus' SMOOTH STEP from 0 at xi <= 0 to 1 at xi >= 1: 10 xi^3 - 15 xi^4 + 6 xi^5. */
double mech_smooth_step(double xi);
/* The Friedlander waveform (1 - x) exp(-b x), x = time after the peak / positive duration. */
double mech_friedlander(double x, double b);
/* Bring the mechanics to time t_s: quasistatic -> equilibrium at the load of t_s (through the
 * history's breakpoints, in increments), or asleep when neither load nor eigenstrain changed;
 * dynamic -> integrate to t_s. Every solver iteration and dynamic step polls
 * ns_stop_requested() (nervesim/common.h): on a stop request it returns NS_INTERRUPTED at once,
 * the state part-way (increments committed, iterates moved); the caller puts back its copy of
 * the state from before the call (mech_state_io to memory, src/sim_mech.c). */
int mech_advance(MechState *st, double t_s, MechSolveInfo *info);
/* Quasistatic equilibrium at load factor lam (increments of at most qs_max_increment). */
int mech_solve_static(MechState *st, double lam, double t_s, MechSolveInfo *info);
/* Evaluate forces and stress for the current u without iterating (commit = 1 stores the
 * state as converged). Used by tests and to refresh outputs. */
int mech_evaluate(MechState *st, int commit);
/* Support force sums (N): axial force through the z = 0 face (tension positive) and mean uz
 * of the z = L face (m). mech_reaction_z0 is the held face's: minus the elements' z force on
 * its axially held nodes, i.e. the pull of the body on the support (in dynamics it stays 0
 * until the wave from the loaded end arrives). mech_reaction_zL is the loaded face's: the
 * force the load applies along +z on the z = L nodes (the elements' z force on the driven
 * nodes, or the dead end force after a release); in equilibrium both are equal. */
double mech_reaction_z0(const MechState *st);
double mech_reaction_zL(const MechState *st);
double mech_top_displacement(const MechState *st);

/* FAS work counters since creation (or the last reset): V-cycles, fine-grid force evaluations,
 * force evaluations on all levels weighted by cell count / fine cell count, and wall time (s)
 * in smoothing (force kernel + sweep, all levels), in transfers (restriction, prolongation,
 * injection) and in the rest (coarse masses, setup). */
typedef struct {
  long vcycles, fine_evals;
  double weighted_evals;
  double t_smooth, t_transfer, t_setup;
  int nlevels;
  int dims[16][3];
} MechMGStats;
void mech_mg_stats(const MechState *st, MechMGStats *s, int reset);

/* Per-patch outputs for the membrane. cell[p]: containing cell; normal: 3*npatch outward
 * reference normals. Outputs (any may be NULL): eps_log: 3*npatch principal logarithmic strains
 * (descending) of b = F F^T; areal: J |F^-T N| - 1 (Nanson: current/reference patch area - 1);
 * axial: the zz (fibre-axis) component of the log strain 1/2 ln b, total (elastic, eigen- and
 * plastic parts; Abaqus' LE33); ep: equivalent plastic strain. */
int mech_sample_patches(const MechState *st, ptrdiff_t npatch, const ptrdiff_t *cell,
                        const double *normal, double *eps_log, double *areal, double *axial,
                        double *ep);
/* Per-cell snapshot outputs: equivalent plastic strain and von Mises stress (Pa). */
void mech_cell_outputs(const MechState *st, double *ep, double *von_mises);
/* Deformation gradient of one cell (row-major 3x3) for the current displacement. */
void mech_cell_F(const MechState *st, ptrdiff_t c, double F[9]);
/* One cell's spatial log strain 1/2 ln(F F^T) (6, xx yy zz yz xz xy; its zz is bit for bit
 * the axial output of mech_sample_patches) and its committed stress (Pa, 6). */
void mech_cell_log_strain(const MechState *st, ptrdiff_t c, double L[6]);
void mech_cell_stress(const MechState *st, ptrdiff_t c, double s[6]);
/* Fault reports (src/mech/faults.c; one pass over the mesh, run only after a failure): the cell
 * of smallest J = det F at u (the force kernel's one-point F; a NaN J counts as smallest), and
 * the node of the largest free residual component. */
double mech_min_jacobian(const MechState *st, ptrdiff_t *cell);
double mech_max_residual(const MechState *st, ptrdiff_t *node, int *comp);
void mech_energies(const MechState *st, MechEnergies *e);

/* Stable-step report: every limit, the step chosen, estimated iterations and cost. */
typedef struct {
  double dt_element_s;        /* min over cells of l/c_d (l = V / largest face area) */
  ptrdiff_t dt_cell;
  double dt_bulkvisc_factor;  /* sqrt(1+xi^2)-xi at rest (xi = bv_lin) */
  double dt_chosen_s;         /* dynamic: safety * limit (or the fixed step) */
  double dt_massscaled_s;     /* limit with mass scaling, 0 if off */
  double added_mass_fraction;
  int dt_refused;             /* fixed step above the limit */
  double qs_pseudo_dt;        /* 1 by construction of the fictitious masses */
  double qs_gershgorin_ratio; /* max_i (dt^2/4) sum_j|K_ij| / m_i, must be <= 1 */
  double cd_over_cbar;
  double cells_along_load;    /* L/h: cells along z */
  double qs_est_iterations;   /* (c_d/c_bar) (L/h) ln(1/tol) per solve (docs/design.md §2) */
  double est_steps;           /* dynamic: steps to t_end */
  double est_cost_s;          /* at ns_per_cell_step */
  double ns_per_cell_step;
} MechStepReport;
int mech_stable_step_report(MechState *st, double t_end_s, double ns_per_cell_step,
                            MechStepReport *rep);
void mech_report_print(FILE *f, const MechStepReport *rep, MechMode mode);

/* ---- exchange and accessors (src/mech/state.c) ---------------------------------------- */
/* The eigenstrain the next solve sees (6 components xx yy zz yz xz xy, component q of cell c
 * at eig[q cs + c], cs >= ncell): copied in. NS_ERR_INPUT if cs < ncell. */
int mech_set_eigenstrain(MechState *st, const double *eig, ptrdiff_t cs);
/* Read-only view of the displacement (m): component a of node n at u[a * stride + n]. */
const double *mech_displacement(const MechState *st, ptrdiff_t *stride);
/* Leading dimension of the per-cell fields (cell arrays given to mech_set_eigenstrain may use
 * their own). */
ptrdiff_t mech_cell_stride(const MechState *st);
typedef struct {
  ptrdiff_t nnode, ncell;
  long steps;       /* dynamic steps so far */
  long evaluations; /* quasistatic force evaluations so far, every solver and predictor */
  double time_s;    /* time of the committed state */
  double dt_s;      /* dynamic step the rule chose last (a step cut to land on a call's end is not) */
} MechCounts;
void mech_counts(const MechState *st, MechCounts *c);
const MechParams *mech_params(const MechState *st);
const MechHistory *mech_history(const MechState *st);
/* The last failure in words (empty when none): time, place, likely cause and remedy. */
const NsError *mech_error(const MechState *st);
/* The last fault's kind and the cell or node it names (-1 when none). */
MechFault mech_fault_info(const MechState *st, ptrdiff_t *cell, ptrdiff_t *node);

/* Write or read the evolving state as one checkpoint table group (src/mech/ckpt.c). */
struct CkptIO;
int mech_state_io(MechState *st, struct CkptIO *io, const char *group);
