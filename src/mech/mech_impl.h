/* Private to src/mech/: the mechanics state (struct MechState, opaque in nervesim/mech.h) and
 * the functions the module's files share. Outside the module only white-box tests include it
 * (each says why at its top).
 *
 * Files, lowest layer first; a file calls only files above it in this list, never below, so
 * the file-level call graph is acyclic (tools/check_module_calls.py checks it from the objects):
 *   params.c     defaults and materials (the scene schema's values, src/scene_keys.c)
 *   loads.c      load factor, external (follower, release) forces, boundary work, the release,
 *                the force scale of the convergence tests
 *   eval.c       the kernels on the state: hex args, residual, commit, evaluate, the
 *                Gershgorin masses; kinematics (cell F); free-component vector helpers
 *   faults.c     fault reports: where (cell, node), why, what to change; into diag.err
 *   output.c     patch sampling, cell outputs, energies, history, stable-step report
 *   qs_relax.c   quasi-static solver: damped dynamic relaxation (also every fallback)
 *   qs_cg.c      quasi-static solver: nonlinear PCG, its coarse level, the piezo bookkeeping
 *   qs_fas_setup.c, qs_fas.c   quasi-static solver: FAS multigrid (hierarchy; cycles)
 *   qs_predict.c predictors of a quasi-static increment (affine, extrapolation, eigenstrain)
 *   qs.c         the quasi-static driver: increments, elastic steps, fallbacks (MechQsOps)
 *   dyn.c        dynamic mode: central difference
 *   advance.c    mech_advance: dynamic, or the quasi-static walk over the load breakpoints
 *   ckpt.c       checkpoint table of the evolving state
 *   state.c      create/destroy, constraints, physical masses, the public accessors */
#pragma once

#include <stdio.h>

#include "nervesim/kernels/mech_hex8.h"
#include "nervesim/kernels/mech_mg.h"
#include "nervesim/kernels/mech_relax.h"
#include "nervesim/mech.h"

/* ---- the state ------------------------------------------------------------------------ */
typedef struct {
  /* node fields (3 x ns) */
  double *u, *v, *r, *rprev, *u_n, *u_nm1, *r_n, *fext, *fext_n;
  double *frel;        /* dead end force after a MECH_RELEASE_FORCE release (N) */
  double *minv, *mass; /* inverse mass in use, physical lumped mass */
  double *diag;        /* per node: Gershgorin row sums (scratch) */
  uint8_t *bc;         /* per node: bits 0..2 constrained x,y,z; MECH_BC_DRIVEN: z by the load */
  /* cell fields */
  double *sig, *sig_n, *ep, *ep_n, *eig, *eig_n, *be, *be_n, *q, *q_n, *rho_cell;
  double *deig_prev;   /* eigenstrain change of the last committed increment (6 x cs) */
  uint8_t *region;     /* per cell: the material of its yield curve and density */
  double *lam_cell, *mu_cell; /* mixed elastic moduli of every cell, NULL = from region
                                 (mech_set_fibre_fraction; laminate: the Reuss moduli, for the
                                 hourglass and the radial return) */
  double *ys_cell;     /* yield-curve scale of every cell (cut cells < 1), NULL = 1 */
  int32_t *aniso_idx;  /* laminate cut cells: entry in aniso_C, -1 = isotropic; NULL = none */
  double *aniso_C;     /* MECH_ANISO_N per entry */
  int eig_used;        /* eigenstrain has been non-zero */
  /* surface node list (all loads and supports live there) */
  ptrdiff_t nbnd, cap_bnd, *bnd;
  /* kernel scratch */
  double *layer_sums, *rpart;
} MechFields;

typedef struct {
  double time_s, lambda_n; /* committed time and load factor */
  double release_lambda;   /* load factor at the release */
  int released;
} MechLoadState;

typedef struct {
  MechEnergies en;
  MechHistory hist;
  double fref_max; /* largest force scale of the history (the convergence tests' floor) */
  double w_ext_max; /* largest |external work| of the history rows (e_balance_rel's scale) */
} MechRecord;

/* A quasi-static solver (qs_relax.c, qs_cg.c, qs_fas.c): one increment from the prepared start
 * u at load factor lam. Each owns its context in MechState (relax, cg, fas). */
typedef struct {
  long evals;      /* force evaluations (relaxation sweeps; FAS: fine-grid evaluations) */
  long cycles;     /* FAS V-cycles */
  double residual; /* final relative residual */
  int state_ok;    /* 1: the last evaluation, at the answer, stored the state (sig, ep, ...) and
                      its energy sums in hs: the commit reuses them instead of evaluating */
  MechHexSums hs;
} MechSolveOut;

typedef struct MechQsOps {
  const char *name;
  int (*init)(MechState *st); /* allocate the context at mech_create (NULL: none) */
  int (*solve)(MechState *st, double lam, double t_s, MechSolveOut *out);
  void (*free)(MechState *st);
  /* Piezo re-solves at a fixed load (qs_predict.c; NULL: the solver keeps no bookkeeping):
   * begin: an increment starts (elastic: an elastic re-solve from u_n); linear: offered the
   * eigenstrain projection a, return 1 if the solver's own estimate replaces the evaluation of
   * the committed state; exact: that evaluation is in st->fld.r; end: the increment's result. */
  void (*resolve_begin)(MechState *st, int elastic);
  int (*resolve_linear)(MechState *st, double a);
  void (*resolve_exact)(MechState *st);
  void (*resolve_end)(MechState *st, int rc, int trial);
} MechQsOps;

typedef struct {
  const MechQsOps *ops;  /* p.qs_solver's entry of the table (qs.c) */
  double lambda_prev;    /* load factor before the last increment */
  int have_prev_inc;     /* the last increment may be extrapolated */
  int prev_eig_only;     /* 1: that increment was at a fixed load (a piezo re-solve) */
  double strain_per_load; /* elastic steps: largest gradient change per unit load factor of the
                             last elastic trial (0 = not known yet) */
  double last_residual;
  double r0_hint;        /* residual norm at the committed state before a predictor (0 = none) */
  int extra_flags;       /* MECH_K_* added to every evaluation of the present increment */
  char first[200];       /* what a failed solver of the present increment ran into */
} MechQsState;

typedef struct {
  double dt_s;            /* the rule's last step (before a cut to land on a call's end) */
  double dt_prev_s;       /* the last step taken (cut or not) */
  double dt_limit;        /* element limit of the last force evaluation (s) */
  double dt_limit0;       /* the element limit at the start (the step floor's reference) */
  ptrdiff_t dt_cell;
  long steps;
  int u_saved;            /* the sweep already moved u into u_n */
  double energy_scale;    /* largest energy of the balance check */
  /* the last step's work halves on the new forces (stress, viscous, hourglass, external),
   * weighted once the next step is known (dyn.c: the power rule for a variable step) */
  double w_new[4];
  double w_pred;          /* their weight with the step the rule takes next (mech_energies) */
} MechDynState;

typedef struct {
  MechFault fault;                 /* the last fault, and the cell (or node) it names, -1 none */
  ptrdiff_t fault_cell, fault_node;
  long evaluations; /* residual evaluations of the QS solvers so far, all included (the run
                       report counts the solver's own only); a diagnostic, not checkpointed */
  NsError err;      /* the last failure in words (faults.c: time, place, cause, remedy) */
} MechDiag;

typedef struct {
  double damping_c; /* last adaptive damping coefficient (-1: not set) */
} MechRelaxCtx;

typedef struct {
  double *rold;       /* previous residual (Polak-Ribiere) */
  double *coarse;     /* factorised coarse level kept between elastic piezo re-solves */
  ptrdiff_t coarse_n; /* its entries (qs_cg_coarse_size) */
  int coarse_ok;      /* 1: coarse holds the level of the present (elastic) stiffness */
  /* Elastic piezo re-solves (qs_cg.c): pz_f ~ K (u_n - u_nm1), the force of the last re-solve's
   * displacement change, from a chain of pz_fok re-solves (0: none) whose scales multiply to
   * pz_amp; pz_fs collects the present re-solve's force at u_n; pz_mode tells the CG what to
   * do with its start evaluation (PZ_* in qs_cg.c), pz_a the predictor's scale; pz_hint_prev
   * the last CG's reference norm from the committed state */
  double *pz_f, *pz_fs, pz_a, pz_amp, pz_hint_prev;
  int pz_fok, pz_mode;
} MechCgCtx;

struct MechState {
  const Grid *g;
  MechParams p;
  MechMatK matk[NS_NREGION];
  ptrdiff_t nnode, ncell, ns, cs;
  int uniform; /* all regions share one material */
  MechFields fld;
  MechLoadState load;
  MechRecord rec;
  MechQsState qs;
  MechDynState dyn;
  MechDiag diag;
  MechRelaxCtx relax;
  MechCgCtx cg;
  struct MechMG *fas; /* FAS hierarchy (qs_fas_setup.c), built on first use */
};

/* ---- params.c ------------------------------------------------------------------------- */
/* Lame constants of phi parts of a and 1 - phi of b by rule (MechMixing, not CENTRE). */
void mech_mix_moduli(int rule, double phi, const MechMatK *a, const MechMatK *b, double *lam,
                     double *mu);
/* The laminate (Backus) stiffness of phi parts of a, 1 - phi of b about the unit normal n, and
 * its inverse: MECH_ANISO_N doubles into C6. */
int mech_laminate_stiffness(double phi, const MechMatK *a, const MechMatK *b, const double n[3],
                            double *C6);

/* ---- loads.c -------------------------------------------------------------------------- */
/* Follower pressure (lam * pressure) and the dead release force into f at the surface nodes. */
void mech_external_forces(const MechState *st, double lam, double *f);
/* Work of external and support forces from the committed to the current state (trapezoid). */
double mech_boundary_work(const MechState *st);
/* The same, and (w_new) its half on the new forces, for the dynamic mode's weighted rule. */
double mech_boundary_work_halves(const MechState *st, double *w_new);
/* max(support reaction norm, applied force norm, largest of the history): the convergence
 * tests' reference force. */
double mech_force_scale(const MechState *st);
/* Switch the driven end to a dead force equal to its support force in r_n (N). */
void mech_release(MechState *st);

/* ---- eval.c --------------------------------------------------------------------------- */
void mech_hex_args(const MechState *st, MechHexArgs *a, int flags);
/* Residual r = f_ext - f_int at the current u and load factor lam. */
int mech_residual(MechState *st, double lam, int flags, double dt, MechHexSums *hs);
/* Book the energies of the step from the committed to the current state and commit it. */
void mech_commit(MechState *st, const MechHexSums *hs, double lam);
/* Fictitious masses minv = 1 / (qs_mass_safety (dt^2/4) sum_j |K_ij|), dt = 1 (Gershgorin). */
void mech_gershgorin_masses(MechState *st);
int mech_eig_nonzero(const MechState *st);
double mech_eig_changed(const MechState *st);
/* sum over the free (unconstrained) components of a . b, in a fixed order */
double mech_dot_free(const MechState *st, const double *a, const double *b);

/* ---- faults.c: fill diag (err: time, place, likely cause, remedy; fault, fault_cell/node) and
 * return the status to pass up (NS_ERR_INPUT for a refused step, else NS_ERR_NUMERIC). first:
 * what an earlier solver of the same increment ran into, or NULL. */
int mech_fault_qs_inverted(MechState *st, double t_s, double lam0, double lam, ptrdiff_t cell,
                           double J, int restarts);
int mech_fault_qs_noconv(MechState *st, double t_s, double lam0, double lam, double res,
                         double ke_rel, long sweeps, const char *first);
int mech_fault_qs_diverged(MechState *st, double t_s, double lam0, double lam, int restarts);
int mech_fault_dynamic(MechState *st, MechFault f, double t_s, double dt, double lim,
                       ptrdiff_t cell, const char *what);
/* The element limit lim (at cell) fell below dt_min_fraction of the first one: the cell's
 * state says which of inversion, crushing or a violent compression's viscosity it is. */
int mech_fault_dyn_minstep(MechState *st, double t_s, double lim, ptrdiff_t cell);

/* ---- output.c ------------------------------------------------------------------------- */
void mech_history_append(MechState *st, double t_s, double iterations);
int mech_history_reserve(MechHistory *h, ptrdiff_t n); /* room for n rows */
/* The same with the displacement of the row's state in u (dyn.c: u_n after the next update) */
void mech_history_append_u(MechState *st, double t_s, double iterations, const double *u);
void mech_history_free(MechHistory *h);

/* ---- solvers -------------------------------------------------------------------------- */
extern const MechQsOps mech_qs_relax_ops, mech_qs_cg_ops, mech_qs_fas_ops;

/* ---- qs_predict.c: the start u of an increment from lam0 = lambda_n to lam ------------- */
/* u = u_n plus the homogeneous response of the block to the load change lam - lam0 */
void mech_predict_affine(MechState *st, double dl);
/* u from the last increment's change scaled by sx (log-strain extrapolation) */
void mech_predict_extrapolate(MechState *st, double lam, double lam0, double sx);
/* a re-solve at a fixed load after one at the same load: the last change scaled by the
 * projection of the eigenstrain change (with the solver's piezo bookkeeping) */
void mech_predict_eig(MechState *st, double lam, int elastic);

/* ---- qs.c ----------------------------------------------------------------------------- */
/* The solver of MechQsSolver s, NULL if there is none. */
const MechQsOps *mech_qs_ops(int s);

/* ---- dyn.c ---------------------------------------------------------------------------- */
int mech_dynamic_run(MechState *st, double t_end, MechSolveInfo *info);
