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
 * Hardening tables (physics.md (b), (g)2):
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
 * drives the end back to uz = 0 instead.
 */
#pragma once

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "nervesim/common.h"
#include "nervesim/grid.h"

#define MECH_NREGION 3 /* region ids per cell: ECM = 0, ICM = 1, myelin = 2 */
#define MECH_MAXPTS 16 /* hardening table points */
#define MECH_BC_DRIVEN 8u /* bc bit: uz prescribed by the end-displacement load */

enum { MECH_REGION_ECM = 0, MECH_REGION_ICM = 1, MECH_REGION_MYELIN = 2 };
typedef enum { MECH_QUASISTATIC = 0, MECH_DYNAMIC = 1 } MechMode;
typedef enum { MECH_FORM_JAUMANN = 0, MECH_FORM_LOG = 1 } MechFormulation;
typedef enum { MECH_RELEASE_FORCE = 0, MECH_RELEASE_DISPLACEMENT = 1 } MechRelease;
/* Quasi-static solver: plain damped relaxation, or FAS multigrid with the relaxation sweep as
 * the smoother (src/mech_mg.c; experimental: converges, falls back to relaxation if it does not,
 * but its V-cycle count still grows with the grid at nu = 0.49), or nonlinear preconditioned
 * conjugate gradients (src/mech_cg.c, default). */
typedef enum { MECH_QS_RELAX = 0, MECH_QS_FAS = 1, MECH_QS_CG = 2 } MechQsSolver;
/* What a failed solve or step ran into (README "Faults"); errmsg says it in words. */
typedef enum {
  MECH_FAULT_NONE = 0,
  MECH_FAULT_INVERTED,  /* an element with J = det F <= 0 */
  MECH_FAULT_NOCONV,    /* quasistatic: residual above tol_force after max_iter */
  MECH_FAULT_DIVERGED,  /* NaN/Inf in the residual or the nodal update */
  MECH_FAULT_ENERGY,    /* dynamic: the energy balance grew past energy_tol */
  MECH_FAULT_STEP       /* dynamic: a fixed step above the element limit, refused */
} MechFault;

/* ---- material ------------------------------------------------------------------------- */
typedef struct {
  double E_Pa, nu;
  double density_kg_m3;       /* physical density (dynamic mode), default 1000 [R] */
  int npts;                   /* hardening points; 0 = purely elastic */
  double sy_Pa[MECH_MAXPTS];  /* true (Cauchy; Kirchhoff in MECH_FORM_LOG) yield stress */
  double ep[MECH_MAXPTS];     /* equivalent plastic strain, strictly increasing, ep[0] = 0 */
} MechMaterial;

/* 1 GPa, 0.49, 1000 kg/m^3, the default Abaqus-style table. */
void mech_material_default(MechMaterial *m);
/* Literal reading: n (total strain, stress) pairs converted to a plastic-strain table
 * (ep = eps - sigma/E; points that do not increase ep are merged, the largest stress kept).
 * Returns NS_ERR_INPUT on bad tables. */
int mech_material_set_total_strain_table(MechMaterial *m, int n, const double *eps_total,
                                         const double *sigma_Pa);

/* Kernel form of a material: Lame constants and the hardening segments. */
typedef struct {
  double lam, mu, rho;
  int nseg;                   /* number of finite segments (npts - 1); flat after */
  double sy0;                 /* initial yield stress (Pa); +inf when elastic */
  double ep[MECH_MAXPTS];     /* segment start points */
  double dep[MECH_MAXPTS];    /* segment lengths */
  double H[MECH_MAXPTS];      /* segment slopes (Pa) */
} MechMatK;
int mech_matk_from_material(MechMatK *k, const MechMaterial *m);

/* ---- material point kernels (kernels/mech_material.c) --------------------------------- */
double mech_hardening_sy(const MechMatK *m, double ep);
/* Exact plastic multiplier for J2 with piecewise-linear hardening: the dep >= 0 with
 * q_tr - 3 mu dep = sigma_y(ep_n + dep) (0 when q_tr <= sigma_y(ep_n)). */
double mech_hardening_return(const MechMatK *m, double q_tr, double ep_n);
/* Radial return of n trial stresses (6 SoA arrays xx yy zz yz xz xy, updated in place).
 * reg may be NULL (all region 0). Writes dep[i] and sy[i] (yield stress after). Returns the
 * number of points that yielded. */
ptrdiff_t mech_material_return_batch(int n, const MechMatK *mat, const uint8_t *reg,
                                     const double *ep_n, double *const s[6], double *dep,
                                     double *sy);
/* Exponential-map return for one point (MECH_FORM_LOG): f = F_{n+1} F_n^{-1} (row-major 3x3),
 * be_n the committed elastic left Cauchy-Green tensor (6), deig the eigenstrain increment (6,
 * or NULL). Outputs be (6), Kirchhoff stress tau (6), dep. */
void mech_material_log_point(const MechMatK *m, const double f[9], const double be_n[6],
                             double ep_n, const double *deig, double be[6], double tau[6],
                             double *dep);
/* Symmetric 3x3 eigen-decomposition by cyclic Jacobi: a (6, xx yy zz yz xz xy) ->
 * eigenvalues w[3] and column eigenvectors V (row-major 3x3). */
void mech_sym3_eig(const double a[6], double w[3], double V[9]);
double mech_von_mises(const double s[6]);

/* ---- element kernels (kernels/mech_hex8.c) --------------------------------------------- */
/* MECH_K_ELASTIC: accept the elastic trial stress (no return mapping; Jaumann path only). */
enum { MECH_K_STATE = 1, MECH_K_ENERGY = 2, MECH_K_DT = 4, MECH_K_ELASTIC = 8 };
#define MECH_KSUM 8 /* doubles per z-layer in MechHexArgs.layer_sums */

typedef struct {
  int nx, ny, nz;
  const double *hx, *hy, *hz;   /* reference cell widths per axis (m) */
  ptrdiff_t ns, cs;             /* component strides of node (3) and cell (6) vectors */
  const double *u, *u_n;        /* displacement now / at the committed state (3 x ns) */
  const double *sig_n, *ep_n;   /* committed Cauchy stress (6 x cs) and eq. plastic strain */
  const double *eig, *eig_n;    /* eigenstrain now / committed (6 x cs); NULL = none */
  const double *be_n;           /* MECH_FORM_LOG: committed elastic b_e (6 x cs) */
  const double *q_n;            /* dynamic: committed bulk-viscous pressure (Pa) or NULL */
  const double *rho_cell;       /* dynamic: per-cell (mass-scaled) density or NULL */
  const uint8_t *region;        /* per cell, NULL = all 0 */
  const MechMatK *mat;          /* MECH_NREGION entries */
  const double *lam_cell, *mu_cell; /* per-cell Lame moduli overriding mat (multigrid coarse
                                       levels: volume averages), NULL = from mat */
  double hg_kappa;              /* FB stiffness hourglass coefficient */
  int formulation;              /* MechFormulation */
  int flags;                    /* MECH_K_* */
  double dt, bv_lin, bv_quad;   /* dynamic step (s), bulk viscosity (0 = off) */
  double *r;                    /* out: minus internal+hourglass force (3 x ns) */
  double *sig, *ep, *be, *q;    /* out with MECH_K_STATE (be only in LOG mode, q may be NULL) */
  double *layer_sums;           /* scratch: nz * MECH_KSUM */
} MechHexArgs;

typedef struct {
  double w_stress;   /* V0/2 (P_n + P):(F - F_n) summed (J) */
  double w_plastic;  /* plastic dissipation of the increment (J) */
  double w_visc;     /* bulk-viscous work of the increment (J) */
  double e_hg;       /* hourglass energy of the current state (J) */
  double e_elastic;  /* 1/2 sigma : C^-1 : sigma V of the new state (J) */
  double dt_min;     /* smallest element stable step (s), MECH_K_DT */
  ptrdiff_t dt_cell; /* its cell */
  ptrdiff_t nplastic;
} MechHexSums;

/* Optimised kernel (row chunks, SIMD, z-layer two-colour assembly: bit-identical for any
 * thread count). Returns NS_OK, or NS_ERR_NUMERIC if a cell inverted (J <= 0). */
int mech_hex8_forces(const MechHexArgs *a, MechHexSums *out);
/* Reference: scalar, one element at a time, explicit shape-function gradients. */
int mech_hex8_forces_ref(const MechHexArgs *a, MechHexSums *out);
/* Gershgorin bound per node: diag[n] = sum over cells of max_a sum_{J,b} |K_e(Ia,Jb)| for the
 * current one-point element stiffness (material with elastic moduli, geometric with sig_n,
 * hourglass). Uses u, sig_n, region, mat, hg_kappa. */
int mech_hex8_gershgorin(const MechHexArgs *a, double *diag);
/* Assembled one-point tangent (the same element stiffness, signed) as a 27-point stencil of 3x3
 * blocks per node: K[n*MECH_STENCIL + o*9 + 3a + b] couples (n, a) with (n + offset o, b),
 * o = (dx+1) + 3(dy+1) + 9(dz+1). NS_ERR_NUMERIC if a cell is inverted. */
#define MECH_STENCIL 243
int mech_hex8_stencil(const MechHexArgs *a, double *K);

/* ---- node update sweep (kernels/mech_relax.c) ------------------------------------------ */
#define MECH_RSUM 5
#define MECH_RBLOCK 4096
typedef struct {
  ptrdiff_t n, ns;          /* nodes (any grid level), component stride */
  const double *minv;       /* inverse nodal mass */
  const uint8_t *mask;      /* bit c set: component c constrained (not updated, v = 0) */
  double *r;                /* residual (force) at u (3 x ns) */
  double *rprev;            /* previous residual, NULL = no damping estimate; overwritten by r */
  double *v, *u;            /* velocity at n-1/2 -> n+1/2, displacement n -> n+1 */
  double *u_save;           /* if set: receives u_n before the update */
  double alpha, beta;       /* v = alpha v + beta minv r */
  double dt_u;              /* u += dt_u v */
  double h_mid;             /* v_n = v + h_mid minv r for the integer-step kinetic energy */
  double *partials;         /* scratch: mech_relax_nblocks(n) * MECH_RSUM */
} MechRelaxArgs;
typedef struct {
  double rr;   /* sum r^2 over free components */
  double vdr;  /* sum v_old . (r - rprev) (free) */
  double mvv;  /* sum m v_old^2 (free) */
  double ke;   /* 1/2 sum m v_new^2 (free) */
  double ke_mid; /* 1/2 sum m (v_old + h_mid minv r)^2 (free) */
} MechRelaxSums;
ptrdiff_t mech_relax_nblocks(ptrdiff_t n);
int mech_relax_update(const MechRelaxArgs *a, MechRelaxSums *s);

/* ---- multigrid transfers (kernels/mech_mg.c), one axis of a [outer][axis][inner] array ---- */
void mech_mg_prolong_axis(ptrdiff_t nouter, int nf, int nc, ptrdiff_t ninner, const int *pl,
                          const double *pw, const double *in, double *out);
void mech_mg_restrict_axis(ptrdiff_t nouter, int nf, int nc, ptrdiff_t ninner, const int *pl,
                           const double *pw, const int *rlo, const int *rhi, const double *in,
                           double *out);
void mech_mg_inject(int cnx1, int cny1, int cnz1, int fnx1, int fny1, const int *fx,
                    const int *fy, const int *fz, const double *in, double *out);
/* Stencils (MECH_STENCIL per node, node counts n1[3], x fastest): Galerkin coarsening of one
 * axis d, Kout = P_d^T Kin P_d, with the 1-D prolongation tables of that axis (nc coarse nodes);
 * y = K x (components at stride ns); zeroing the rows and columns of constrained components;
 * the inverse 3x3 diagonal blocks (identity-decoupled constrained components, zeroed). */
void mech_mg_galerkin_axis(int d, const int n1[3], int nc, const int *pl, const double *pw,
                           const int *rlo, const int *rhi, const double *Kin, double *Kout);
void mech_mg_stencil_apply(const int n1[3], ptrdiff_t ns, const double *K, const double *x,
                           double *y);
void mech_mg_stencil_mask(const int n1[3], const uint8_t *mask, double *K);
void mech_mg_block_dinv(ptrdiff_t n, const double *K, const uint8_t *mask, double *dinv);
/* Chebyshev / damped block-Jacobi step: v = alpha v + beta Dinv r, u += v (free components). */
void mech_mg_cheb_update(ptrdiff_t n, ptrdiff_t ns, const double *dinv, const uint8_t *mask,
                         const double *r, double *v, double *u, double alpha, double beta);

/* ---- module (src/mech.c, src/mech_out.c) ----------------------------------------------- */
typedef struct {
  double on_s, off_s, ramp_s;  /* history: defaults 2 ms, 67 ms, 0 (step) */
  double pressure_Pa;          /* lateral follower pressure (compression positive) */
  double end_displacement_m;   /* prescribed uz of the z = L face at full load */
  int stretch;                 /* 1: the z = L face is displacement-driven */
  MechRelease release;
} MechLoad;

typedef struct {
  MechMode mode;
  MechFormulation formulation;
  MechMaterial mat[MECH_NREGION]; /* same by default */
  MechLoad load;
  double hourglass_coef;          /* FB kappa, default 0.05 */
  /* quasistatic (dynamic relaxation) */
  double qs_max_increment;        /* largest load-factor change per increment, default 0.02 */
  double qs_tol_force;            /* ||r_free|| <= tol ||reaction or applied||, default 1e-5 */
  double qs_tol_energy;           /* KE <= tol * internal energy, default 1e-10 */
  int qs_max_iter;                /* per increment, default 200000 */
  double qs_mass_safety;          /* masses = safety * Gershgorin bound, default 1.1 */
  double eig_tol;                 /* re-solve when max|eig - eig_n| exceeds it, default 1e-6 */
  int eig_elastic;                /* 1: a re-solve at a held load (eigenstrain only) is elastic
                                     about the committed plastic state, default 0 */
  MechQsSolver qs_solver;         /* default MECH_QS_CG; MECH_QS_RELAX the damped relaxation,
                                     MECH_QS_FAS experimental (src/mech_mg.c) */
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
  double bv_lin, bv_quad;         /* bulk viscosity, defaults 0.06 and 1.2 */
  double energy_tol;              /* balance error that flags an instability, default 0.05 */
  int history_stride;             /* dynamic: record every n steps, default 100 */
} MechParams;
void mech_params_default(MechParams *p);

typedef struct {
  ptrdiff_t n, cap;
  double *time_s, *applied_displacement_m, *pressure_Pa, *reaction_force_N;
  double *iterations;
  double *e_internal_J, *e_elastic_J, *e_plastic_J, *e_kinetic_J, *e_hourglass_J, *e_viscous_J,
      *w_external_J, *e_balance_J;
} MechHistory;

typedef struct {
  double internal, elastic, plastic, kinetic, hourglass, viscous, external;
  double balance; /* external - (internal + hourglass + kinetic + viscous) */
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

typedef struct {
  const Grid *g;
  MechParams p;
  MechMatK matk[MECH_NREGION];
  ptrdiff_t nnode, ncell, ns, cs;
  /* node fields (3 x ns) */
  double *u, *v, *r, *rprev, *u_n, *u_nm1, *r_n, *fext, *fext_n, *cg_rold;
  double *frel;        /* dead end force after a MECH_RELEASE_FORCE release (N) */
  double *minv, *mass; /* inverse mass in use, physical lumped mass */
  uint8_t *bc;         /* per node: bits 0..2 constrained x,y,z; MECH_BC_DRIVEN: z by the load */
  /* cell fields */
  double *sig, *sig_n, *ep, *ep_n, *eig, *eig_n, *be, *be_n, *q, *q_n, *rho_cell;
  double *deig_prev;   /* eigenstrain change of the last committed increment (6 x cs) */
  int prev_eig_only;   /* 1: that increment was at a fixed load (a piezo re-solve) */
  uint8_t *region;
  /* surface node list (all loads and supports live there) */
  ptrdiff_t nbnd, cap_bnd, *bnd;
  int uniform;         /* all regions share one material */
  int eig_used;        /* eigenstrain has been non-zero */
  int u_saved;         /* dynamic sweep already moved u into u_n */
  double last_residual, fref_max, energy_scale;
  /* load state */
  double time_s, lambda_n, lambda_prev, release_lambda;
  int released, have_prev_inc;
  double strain_per_load; /* elastic steps: largest gradient change per unit load factor of the
                             last elastic trial (0 = not known yet) */
  double damping_c;    /* last adaptive damping coefficient */
  /* energies */
  MechEnergies en;
  double dt_s, dt_prev_s; /* dynamic step in use */
  double dt_limit;        /* element limit of the last force evaluation (s) */
  ptrdiff_t dt_cell;
  long steps;
  MechHistory hist;
  struct MechMG *mg;   /* FAS hierarchy (src/mech_mg.c), built on first use */
  double cg_r0_hint;    /* residual norm at the committed state before a predictor (0 = none) */
  int extra_flags;      /* MECH_K_* added to every evaluation of the present increment */
  double *cg_coarse;    /* factorised CG coarse level kept between elastic piezo re-solves */
  int cg_coarse_ok;     /* 1: cg_coarse holds the level of the present (elastic) stiffness */
  int cg_state_ok;      /* 1: the CG's last evaluation, at the answer, stored the state (sig,
                           ep, ...) and its energy sums in cg_hs: the commit reuses them */
  MechHexSums cg_hs;
  /* Elastic piezo re-solves (src/mech.c, eig_predictor): pz_f ~ K (u_n - u_nm1), the force of
   * the last re-solve's displacement change, from a chain of pz_fok re-solves (0: none) whose
   * scales multiply to pz_amp; pz_fs collects the present re-solve's force at u_n; pz_mode
   * tells the CG what to do with its start evaluation (PZ_* in mech_internal.h), pz_a the
   * predictor's scale; pz_hint_prev the last CG's reference norm from the committed state */
  double *pz_f, *pz_fs, pz_a, pz_amp, pz_hint_prev;
  int pz_fok, pz_mode;
  long evaluations;     /* residual evaluations of the QS solvers so far, all included (the
                           run report counts the solver's own only); a diagnostic, not saved
                           in checkpoints */
  /* scratch */
  double *layer_sums, *rpart, *diag;
  /* the last fault: kind, the cell (or node) it names, -1 when none */
  MechFault fault;
  ptrdiff_t fault_cell, fault_node;
  char errmsg[1024];
} MechState;

/* Allocate and initialise. region: per-cell ids (copied), NULL = all ECM. */
int mech_create(MechState *st, const Grid *g, const MechParams *p, const uint8_t *region);
void mech_destroy(MechState *st);
/* Constrain extra components of a node (bitmask 1|2|4) at zero displacement. */
void mech_constrain_node(MechState *st, ptrdiff_t node, unsigned mask);
double mech_load_factor(const MechLoad *l, double t_s);
/* Bring the mechanics to time t_s: quasistatic -> equilibrium at the load of t_s (through the
 * history's breakpoints, in increments), or asleep when neither load nor eigenstrain changed;
 * dynamic -> integrate to t_s. */
int mech_advance(MechState *st, double t_s, MechSolveInfo *info);
/* Quasistatic equilibrium at load factor lam (increments of at most qs_max_increment). */
int mech_solve_static(MechState *st, double lam, double t_s, MechSolveInfo *info);
/* Evaluate forces and stress for the current u without iterating (commit = 1 stores the
 * state as converged). Used by tests and to refresh outputs. */
int mech_evaluate(MechState *st, int commit);
/* Support force sums (N): axial force through the z = 0 face (tension positive) and mean uz
 * of the z = L face (m). */
double mech_reaction_z0(const MechState *st);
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
 * axial: |F e_z| - 1 (engineering stretch along the fibre axis); ep: equivalent plastic strain. */
int mech_sample_patches(const MechState *st, ptrdiff_t npatch, const ptrdiff_t *cell,
                        const double *normal, double *eps_log, double *areal, double *axial,
                        double *ep);
/* Per-cell snapshot outputs: equivalent plastic strain and von Mises stress (Pa). */
void mech_cell_outputs(const MechState *st, double *ep, double *von_mises);
/* Deformation gradient of one cell (row-major 3x3) for the current displacement. */
void mech_cell_F(const MechState *st, ptrdiff_t c, double F[9]);
/* Fault reports (src/mech_fault.c; one pass over the mesh, run only after a failure): the cell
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
  double qs_est_iterations;   /* (c_d/c_bar) (L/h) ln(1/tol) per solve (DESIGN 2) */
  double est_steps;           /* dynamic: steps to t_end */
  double est_cost_s;          /* at ns_per_cell_step */
  double ns_per_cell_step;
} MechStepReport;
int mech_stable_step_report(MechState *st, double t_end_s, double ns_per_cell_step,
                            MechStepReport *rep);
void mech_report_print(FILE *f, const MechStepReport *rep, MechMode mode);
