/* Private helpers shared by src/mech.c, src/mech_dyn.c and src/mech_out.c. */
#pragma once

#include "nervesim/mech.h"

void mech_hex_args(const MechState *st, MechHexArgs *a, int flags);
void mech_internal_setup_bc(MechState *st);
void mech_internal_physical_mass(MechState *st);
/* Follower pressure (lam * pressure) and the dead release force into f at the surface nodes. */
void mech_internal_external_forces(const MechState *st, double lam, double *f);
/* Work of external and support forces from the committed to the current state (trapezoid). */
double mech_internal_boundary_work(const MechState *st);
double mech_internal_force_scale(MechState *st);
double mech_internal_initial_damping(const MechState *st);
int mech_internal_eig_nonzero(const MechState *st);
double mech_internal_eig_changed(const MechState *st);
/* What the CG does with its start evaluation r_s for the piezo bookkeeping (MechState.pz_mode):
 * nothing; copy it to pz_fs (the start is u_n); pz_fs = r_s + pz_a pz_f, the residual at u_n
 * by linearity, whose norm is the test's reference (cg_r0_hint); pz_fs set already. */
enum { PZ_NONE = 0, PZ_COPY = 1, PZ_LINEAR = 2, PZ_SET = 3 };
/* Switch the driven end to a dead force equal to its support force in r (N). */
void mech_internal_release(MechState *st);
void mech_internal_history_append(MechState *st, double t_s, double iterations);
void mech_internal_history_free(MechHistory *h);
int mech_internal_dynamic_run(MechState *st, double t_end, MechSolveInfo *info);
/* Residual r = f_ext - f_int at the current u and load factor lam (src/mech.c). */
int mech_internal_residual(MechState *st, double lam, int flags, double dt, MechHexSums *hs);
/* FAS solve of one increment from the prepared start u (src/mech_mg.c): its fine sweep count in
 * *iters and V-cycles in *cycles; NS_ERR_NUMERIC when it does not converge. */
int mech_mg_solve(MechState *st, double lam, double t_s, long *iters, long *cycles);
void mech_mg_free(MechState *st);
/* sum over the free (unconstrained) components of a . b, in a fixed order (src/mech_cg.c) */
double mech_internal_dot_free(const MechState *st, const double *a, const double *b);
/* Nonlinear PCG solve of one increment from the prepared start u (src/mech_cg.c), masses set:
 * force evaluations in *iters, final relative residual; NS_ERR_NUMERIC when it fails. */
int mech_cg_solve(MechState *st, double lam, double t_s, long *iters, double *res_out);
/* Entries of the CG coarse-level matrix for this grid (the size of MechState.cg_coarse). */
ptrdiff_t mech_internal_cg_coarse_size(const Grid *g);
/* Fault reports (src/mech_fault.c): fill errmsg (time, place, likely cause, remedy), fault and
 * fault_cell/node; return the status to pass up (NS_ERR_INPUT for a refused step, else
 * NS_ERR_NUMERIC). first: what an earlier solver of the same increment ran into, or NULL. */
int mech_fault_qs_inverted(MechState *st, double t_s, double lam0, double lam, ptrdiff_t cell,
                           double J, int restarts);
int mech_fault_qs_noconv(MechState *st, double t_s, double lam0, double lam, double res,
                         long sweeps, const char *first);
int mech_fault_qs_diverged(MechState *st, double t_s, double lam0, double lam, int restarts);
int mech_fault_dynamic(MechState *st, MechFault f, double t_s, double dt, double lim,
                       ptrdiff_t cell, const char *what);
