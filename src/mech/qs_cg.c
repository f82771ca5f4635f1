/* Quasi-static increment by nonlinear preconditioned conjugate gradients (MECH_QS_CG).
 *
 * Minimises the increment's potential with Polak-Ribiere(+) directions preconditioned by the
 * Gershgorin nodal masses (the same diagonal that makes dynamic relaxation stable) plus, by
 * default (qs_cg_coarse), an additive axial-slab coarse level (below), restarted
 * when beta < 0 or every `restart` iterations (Shewchuk 1994, "An introduction to the conjugate
 * gradient method without the agonizing pain", sec. 14: nonlinear CG with a secant line search).
 * One force evaluation per iteration: the secant probe r(u + s d) gives K d ~ -(r(u+sd) - r(u))/s,
 * the step alpha = (r.d)/(d.K d), and the residual at the new point is extrapolated linearly,
 * r(u + alpha d) ~ r(u) + (alpha/s)(r(u+sd) - r(u)); the probe length s is the previous alpha, so
 * the extrapolation is short. The true residual is re-evaluated every `refresh` iterations and
 * before convergence is accepted, so the answer meets the same force test as the relaxation:
 * ||r_free|| <= tol_force * max(reaction/applied force, largest of the history, r at start).
 * Unlike dynamic relaxation (convergence limited by the slowest mode the damping has found) CG
 * removes the isolated low modes of a slender near-incompressible block (axial stretch, bending)
 * one by one; there is no kinetic-energy test to pass.
 * All reductions are sequential in node order: bit-identical for a fixed thread count. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "mech_impl.h"


/* What the CG does with its start evaluation r_s for the piezo bookkeeping (MechCgCtx.pz_mode):
 * nothing; copy it to pz_fs (the start is u_n); pz_fs = r_s + pz_a pz_f, the residual at u_n
 * by linearity, whose norm is the test's reference (qs.r0_hint); pz_fs set already. */
enum { PZ_NONE = 0, PZ_COPY = 1, PZ_LINEAR = 2, PZ_SET = 3 };

/* ---- two-level preconditioner: axial-slab coarse space -------------------------------
 * The slow modes of a slender near-incompressible block under a diagonal (mass) preconditioner
 * are smooth along the axis: lateral contraction varying with z, axial stretch, bending,
 * torsion. The coarse space spans them: per displacement component, the in-plane polynomials
 * {1, x, y, x^2, y^2, xy} (normalised reference coordinates) times piecewise-linear hat
 * functions on CG_NZC + 1 coarse z levels (fewer when the grid is shorter). The preconditioner
 * is the additive two-level one z = M^-1 r + Phi Kc^+ Phi^T r (Nicolaides 1987 deflation,
 * two-level additive Schwarz), Kc = Phi^T K Phi the Galerkin coarse stiffness at the start of the
 * increment, built by secant probes: hats three levels apart share no element, so one probe per
 * (component, polynomial, hat colour) = 54 force evaluations gives all of Kc. Kc is factorised
 * LDL^T without pivoting; a pivot <= 1e-8 of the largest diagonal (a non-positive direction)
 * drops its mode. Piezo re-solves elastic about one state share Kc (MechState.cg_coarse). */
#define CG_NZC 12
#define CG_NP 6
#define CG_MAXC (3 * CG_NP * (CG_NZC + 1))

typedef struct {
  int nzc, nc;         /* coarse z levels - 1, modes */
  double *xs, *ys;     /* normalised node coordinates in [0, 1] per axis */
  int *kz;             /* per fine z level: coarse interval */
  double *tz;          /* and the position in it */
  double *L;           /* nc x nc: unit lower factor (below the diagonal), D^-1 on it */
  int on;
} CgCoarse;

static int mode_index(const CgCoarse *cc, int c, int p, int h) {
  return (c * CG_NP + p) * (cc->nzc + 1) + h;
}

static void poly(double x, double y, double m[CG_NP]) {
  m[0] = 1.0, m[1] = x, m[2] = y, m[3] = x * x, m[4] = y * y, m[5] = x * y;
}

/* out[mode] = sum over free nodes of phi_mode r. The hat weights are constant over a node
 * layer, so each layer's in-plane moments are summed first and spread to its two hats once
 * (half the multiply-adds of weighting every node, and no scattered writes per node). */
static void coarse_restrict(const CgCoarse *cc, const MechState *st, const double *r,
                            double *out) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns;
  const int nh = cc->nzc + 1;
  memset(out, 0, (size_t)cc->nc * sizeof(double));
  ptrdiff_t n = 0;
  for (int k = 0; k <= g->nz; k++) {
    double sum[3][CG_NP] = {{0}};
    for (int j = 0; j <= g->ny; j++)
      for (int i = 0; i <= g->nx; i++, n++) {
        double m[CG_NP];
        poly(cc->xs[i], cc->ys[j], m);
        for (int c = 0; c < 3; c++) {
          if (st->fld.bc[n] & (1u << c)) continue;
          const double rv = r[c * ns + n];
          for (int q = 0; q < CG_NP; q++) sum[c][q] += m[q] * rv;
        }
      }
    const int h0 = cc->kz[k];
    const double t = cc->tz[k], w0 = 1.0 - t;
    for (int c = 0; c < 3; c++)
      for (int q = 0; q < CG_NP; q++) {
        double *o = out + (c * CG_NP + q) * nh + h0;
        o[0] += w0 * sum[c][q];
        o[1] += t * sum[c][q];
      }
  }
}

/* z += scale * Phi y (free components only); the layer's hat mix of y is formed once. */
static void coarse_prolong(const CgCoarse *cc, const MechState *st, const double *y,
                           double scale, double *z) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns;
  const int nh = cc->nzc + 1;
  ptrdiff_t n = 0;
  for (int k = 0; k <= g->nz; k++) {
    const int h0 = cc->kz[k];
    const double t = cc->tz[k], w0 = 1.0 - t;
    double a[3][CG_NP];
    for (int c = 0; c < 3; c++)
      for (int q = 0; q < CG_NP; q++) {
        const double *yc = y + (c * CG_NP + q) * nh + h0;
        a[c][q] = scale * (w0 * yc[0] + t * yc[1]);
      }
    for (int j = 0; j <= g->ny; j++)
      for (int i = 0; i <= g->nx; i++, n++) {
        double m[CG_NP];
        poly(cc->xs[i], cc->ys[j], m);
        for (int c = 0; c < 3; c++) {
          if (st->fld.bc[n] & (1u << c)) continue;
          double v = 0.0;
          for (int q = 0; q < CG_NP; q++) v += m[q] * a[c][q];
          z[c * ns + n] += v;
        }
      }
  }
}

static ptrdiff_t cg_coarse_size(const Grid *g) {
  const ptrdiff_t nc = 3 * CG_NP * ((g->nz < CG_NZC ? g->nz : CG_NZC) + 1);
  return nc * nc;
}

static int coarse_init(CgCoarse *cc, const MechState *st) {
  const Grid *g = st->g;
  cc->nzc = g->nz < CG_NZC ? g->nz : CG_NZC;
  cc->nc = 3 * CG_NP * (cc->nzc + 1);
  cc->xs = ns_alloc_double(g->nx + 1 + g->ny + 1 + g->nz + 1);
  cc->kz = malloc((size_t)(g->nz + 1) * sizeof(int));
  cc->L = ns_alloc_double((ptrdiff_t)cc->nc * cc->nc);
  if (!cc->xs || !cc->kz || !cc->L) return NS_ERR_MEMORY;
  cc->ys = cc->xs + g->nx + 1, cc->tz = cc->ys + g->ny + 1;
  const double lx = g->xn[g->nx] - g->xn[0], ly = g->yn[g->ny] - g->yn[0];
  for (int i = 0; i <= g->nx; i++) cc->xs[i] = (g->xn[i] - g->xn[0]) / lx;
  for (int j = 0; j <= g->ny; j++) cc->ys[j] = (g->yn[j] - g->yn[0]) / ly;
  /* coarse levels on fine node layers (hats two levels apart then share no element) */
  for (int h = 0; h < cc->nzc; h++) {
    const int k0 = (int)((long)h * g->nz / cc->nzc), k1 = (int)((long)(h + 1) * g->nz / cc->nzc);
    for (int k = k0; k <= k1; k++) {
      cc->kz[k] = h;
      cc->tz[k] = (g->zn[k] - g->zn[k0]) / (g->zn[k1] - g->zn[k0]);
    }
  }
  return NS_OK;
}

static void coarse_free(CgCoarse *cc) {  /* idempotent: a failed init is freed twice */
  ns_free(cc->xs), ns_free(cc->L), free(cc->kz);
  cc->xs = cc->L = NULL, cc->kz = NULL;
}

/* Secant Galerkin stiffness at the current u (r0 = r(u)); u is restored bitwise. */
static int coarse_build(CgCoarse *cc, MechState *st, double lam, const double *r0, double *usave,
                        long *evals) {
  const Grid *g = st->g;
  const ptrdiff_t ns = st->ns, n3 = 3 * ns;
  const int nc = cc->nc, nh = cc->nzc + 1;
  const double Lm = fmax(fmax(g->xn[g->nx] - g->xn[0], g->yn[g->ny] - g->yn[0]),
                         g->zn[g->nz] - g->zn[0]);
  const double hp = 1e-6 * Lm;  /* probe: strain ~ 1e-6, well inside the linear range */
  double r0c[CG_MAXC], col[CG_MAXC], e[CG_MAXC];
  double *K = cc->L;
  MechHexSums hs;
  memset(K, 0, (size_t)nc * nc * sizeof(double));
  coarse_restrict(cc, st, r0, r0c);
  memcpy(usave, st->fld.u, n3 * sizeof(double));
  for (int c = 0; c < 3; c++)
    for (int p = 0; p < CG_NP; p++)
      for (int colour = 0; colour < 3; colour++) {
        if (colour >= nh) continue;
        memset(e, 0, sizeof e);
        for (int h = colour; h < nh; h += 3) e[mode_index(cc, c, p, h)] = 1.0;
        if (ns_stop_requested()) return NS_INTERRUPTED;
        coarse_prolong(cc, st, e, hp, st->fld.u);
        int rc = mech_residual(st, lam, 0, 0.0, &hs);
        (*evals)++;
        memcpy(st->fld.u, usave, n3 * sizeof(double));
        if (rc != NS_OK) return rc;
        coarse_restrict(cc, st, st->fld.r, col);
        for (int i = 0; i < nc; i++) {
          const int hi = i % nh;  /* the probed hat next to hat hi (|hi - hj| <= 1) */
          int hj = -1;
          for (int d = -1; d <= 1; d++)
            if (hi + d >= 0 && hi + d < nh && (hi + d) % 3 == colour) hj = hi + d;
          if (hj < 0) continue;
          K[i * nc + mode_index(cc, c, p, hj)] = -(col[i] - r0c[i]) / hp;
        }
      }
  /* symmetrise, then LDL^T in place (lower part: L, diagonal: 1/D or 0 for a dropped mode) */
  double dmax = 0.0;
  for (int i = 0; i < nc; i++) {
    for (int j = 0; j < i; j++) K[i * nc + j] = 0.5 * (K[i * nc + j] + K[j * nc + i]);
    dmax = fmax(dmax, K[i * nc + i]);
  }
  if (!(dmax > 0) || !isfinite(dmax)) return NS_OK;
  /* plain LDL^T: store D in dd, L below the diagonal */
  double dd[CG_MAXC];
  for (int j = 0; j < nc; j++) {
    double d = K[j * nc + j];
    for (int k = 0; k < j; k++) d -= K[j * nc + k] * K[j * nc + k] * dd[k];
    const int keep = d > 1e-8 * dmax;
    dd[j] = keep ? d : 0.0;
    for (int i = j + 1; i < nc; i++) {
      double v = K[i * nc + j];
      for (int k = 0; k < j; k++) v -= K[i * nc + k] * K[j * nc + k] * dd[k];
      K[i * nc + j] = keep ? v / d : 0.0;
    }
  }
  for (int j = 0; j < nc; j++) K[j * nc + j] = dd[j] > 0 ? 1.0 / dd[j] : 0.0;
  cc->on = 1;
  return NS_OK;
}

/* z = M^-1 r + Phi Kc^+ Phi^T r on the free components (0 on constrained ones) */
static void precondition(const CgCoarse *cc, const MechState *st, const double *r, double *z) {
  const ptrdiff_t ns = st->ns, nn = st->nnode;
  for (int c = 0; c < 3; c++) {
    const unsigned bit = 1u << c;
    for (ptrdiff_t n = 0; n < nn; n++)
      z[c * ns + n] = (st->fld.bc[n] & bit) ? 0.0 : st->fld.minv[n] * r[c * ns + n];
  }
  if (!cc->on) return;
  const int nc = cc->nc;
  const double *L = cc->L;
  double y[CG_MAXC];
  coarse_restrict(cc, st, r, y);
  for (int i = 0; i < nc; i++)  /* L y' = y */
    for (int k = 0; k < i; k++) y[i] -= L[i * nc + k] * y[k];
  for (int i = 0; i < nc; i++) y[i] *= L[i * nc + i];  /* D^-1 (0: dropped) */
  for (int i = nc - 1; i >= 0; i--)  /* L^T x = y */
    for (int k = i + 1; k < nc; k++) y[i] -= L[k * nc + i] * y[k];
  coarse_prolong(cc, st, y, 1.0, z);
}

static int cg_solve(MechState *st, double lam, double t_s, MechSolveOut *out) {
  const ptrdiff_t ns = st->ns, nn = st->nnode, n3 = 3 * ns;
  double *u = st->fld.u, *d = st->fld.v, *rg = st->fld.rprev, *ro = st->cg.rold;
  const int refresh = 25, restart = 500;
  memset(out, 0, sizeof *out);
  /* an elastic re-solve on the stiffness of the last one keeps its masses with its coarse
   * level: the Gershgorin pass costs more than a force evaluation */
  if (!((st->qs.extra_flags & MECH_K_ELASTIC) && st->cg.coarse_ok)) mech_gershgorin_masses(st);
  MechHexSums hs;
  long it = 0, evals = 0;
  double alpha_prev = 1.0, res = INFINITY, rz_old = 0.0, r0;
  int fresh, since_restart = 0, want_coarse = st->p.qs_cg_coarse;
  CgCoarse cc;
  memset(&cc, 0, sizeof cc);
  double *z = ns_alloc_double(n3), *usave = want_coarse ? ns_alloc_double(n3) : NULL;
  if (want_coarse && coarse_init(&cc, st) != NS_OK) {
    coarse_free(&cc);
    want_coarse = 0;
  }
  int rc = NS_OK;
  if (!z || (want_coarse && !usave)) {
    rc = NS_ERR_MEMORY;
    goto fail;
  }
  /* piezo re-solves elastic about a fixed state all have the same stiffness: the coarse level
   * built by the first serves the rest (any other solve invalidates it) */
  const int reuse = (st->qs.extra_flags & MECH_K_ELASTIC);
  if (!reuse) st->cg.coarse_ok = 0;
  if (want_coarse && reuse && st->cg.coarse_ok) {
    memcpy(cc.L, st->cg.coarse, (size_t)cc.nc * cc.nc * sizeof(double));
    cc.on = 1;
    want_coarse = 0;
  }
  memset(d, 0, n3 * sizeof(double));
  rc = mech_residual(st, lam, 0, 0.0, &hs);
  evals++;
  if (rc != NS_OK) goto fail;
  memcpy(rg, st->fld.r, n3 * sizeof(double));
  fresh = 1;
  r0 = sqrt(mech_dot_free(st, rg, rg));  /* no load, no reaction (pure eigenstrain): relative drop */
  if (st->cg.pz_mode == PZ_COPY) {  /* piezo bookkeeping (qs_predict.c, mech_predict_eig) */
    memcpy(st->cg.pz_fs, rg, n3 * sizeof(double));
  } else if (st->cg.pz_mode == PZ_LINEAR) {  /* the residual at u_n, by linearity */
    for (ptrdiff_t i = 0; i < n3; i++) st->cg.pz_fs[i] = rg[i] + st->cg.pz_a * st->cg.pz_f[i];
    st->qs.r0_hint = sqrt(mech_dot_free(st, st->cg.pz_fs, st->cg.pz_fs));
    if (st->qs.r0_hint > 0.9 * mech_force_scale(st)) {
      /* the reference may then be this estimate: evaluate u_n after all (rare) */
      memcpy(z, u, n3 * sizeof(double));
      memcpy(u, st->fld.u_n, n3 * sizeof(double));
      rc = mech_residual(st, lam, 0, 0.0, &hs);
      evals++;
      memcpy(u, z, n3 * sizeof(double));
      if (rc != NS_OK) goto fail;
      memcpy(st->cg.pz_fs, st->fld.r, n3 * sizeof(double));
      st->qs.r0_hint = sqrt(mech_dot_free(st, st->fld.r, st->fld.r));
      st->cg.pz_mode = PZ_SET;
      memcpy(st->fld.r, rg, n3 * sizeof(double));  /* r of the start again (u is restored) */
    }
  }
  st->cg.pz_hint_prev = st->qs.r0_hint;
  r0 = fmax(r0, st->qs.r0_hint);     /* measured before a predictor moved u */
  for (;;) {
    if (ns_stop_requested()) { /* one volatile read per iteration (>= 1 force evaluation) */
      rc = NS_INTERRUPTED;
      goto fail;
    }
    const double rr = mech_dot_free(st, rg, rg);
    if (!isfinite(rr)) goto fail;
    const double fref = fmax(mech_force_scale(st), r0);
    const double rel = sqrt(rr) / fmax(fref, 1e-300);
    if (fresh) res = rel;
    if (rel <= st->p.qs_tol_force) {
      if (fresh) break;
      /* confirm on the true residual. It is usually the last evaluation, so it also stores the
       * state and the energy sums: the commit (mech.c, finish_increment) then needs no
       * evaluation of its own at the same u (one of the ~4 a piezo re-solve needs at least) */
      rc = mech_residual(st, lam, MECH_K_STATE | MECH_K_ENERGY, 0.0, &hs);
      evals++;
      if (rc != NS_OK) goto fail;
      memcpy(rg, st->fld.r, n3 * sizeof(double));
      fresh = 1;
      out->hs = hs;
      out->state_ok = !st->p.qs_cg_no_reuse;
      continue;
    }
    out->state_ok = 0;  /* u moves on */
    if (evals >= st->p.qs_max_iter) break;
    if (want_coarse && !cc.on && fresh) {  /* the start needs work: build the coarse level */
      want_coarse = 0;
      rc = coarse_build(&cc, st, lam, rg, usave, &evals);
      if (rc != NS_OK) goto fail;
      if (reuse && cc.on) {
        memcpy(st->cg.coarse, cc.L, (size_t)cc.nc * cc.nc * sizeof(double));
        st->cg.coarse_ok = 1;
      }
    }
    /* Polak-Ribiere(+): beta = z.(r - r_old) / (z_old.r_old), z = P r */
    precondition(&cc, st, rg, z);
    const double rz = mech_dot_free(st, z, rg), zro = mech_dot_free(st, z, ro);
    double beta = 0.0;
    if (rz_old > 0 && since_restart < restart) beta = fmax(0.0, (rz - zro) / rz_old);
    if (beta == 0.0) since_restart = 0;
    since_restart++;
    double rd = 0.0;
    for (int c = 0; c < 3; c++) {
      const unsigned bit = 1u << c;
      for (ptrdiff_t n = 0; n < nn; n++) {
        const ptrdiff_t i = c * ns + n;
        d[i] = (st->fld.bc[n] & bit) ? 0.0 : z[i] + beta * d[i];
        rd += (st->fld.bc[n] & bit) ? 0.0 : d[i] * rg[i];
      }
    }
    if (!(rd > 0)) { /* not a descent direction: steepest descent */
      memcpy(d, z, n3 * sizeof(double));
      rd = rz;
      since_restart = 1;
    }
    /* secant probe at u + s d: d.K d ~ -d.(r(u + s d) - r(u)) / s */
    double s = alpha_prev;
    for (int tries = 0;; tries++) {  /* a probe that inverts a cell: shorten it */
      for (ptrdiff_t i = 0; i < n3; i++) u[i] += s * d[i];
      rc = mech_residual(st, lam, 0, 0.0, &hs);
      evals++;
      if (rc == NS_OK || tries == 8) break;
      for (ptrdiff_t i = 0; i < n3; i++) u[i] -= s * d[i];
      s *= 0.1;
    }
    it++;
    if (rc != NS_OK) goto fail;
    const double dKd = -(mech_dot_free(st, st->fld.r, d) - rd) / s;
    double alpha = dKd > 0 ? rd / dKd : 2.0 * s;  /* negative curvature: step on, restart */
    if (!isfinite(alpha)) goto fail;
    if (alpha > 1e3 * s) alpha = 1e3 * s;
    for (ptrdiff_t i = 0; i < n3; i++) u[i] += (alpha - s) * d[i];
    const double q = alpha / s;
    memcpy(ro, rg, n3 * sizeof(double));
    for (ptrdiff_t i = 0; i < n3; i++) rg[i] += q * (st->fld.r[i] - rg[i]);
    rz_old = rz;
    alpha_prev = alpha;
    fresh = 0;
    if (dKd <= 0 || it % refresh == 0) {
      rc = mech_residual(st, lam, 0, 0.0, &hs);
      evals++;
      if (rc != NS_OK) goto fail;
      memcpy(rg, st->fld.r, n3 * sizeof(double));
      fresh = 1;
      if (dKd <= 0) rz_old = 0.0;
    }
  }
  ns_free(z), ns_free(usave), coarse_free(&cc);
  out->evals = evals;
  out->residual = res;
  if (!(res <= st->p.qs_tol_force)) {
    out->state_ok = 0;
    st->cg.pz_mode = PZ_NONE;
    ns_err(&st->diag.err, "nonlinear CG reached relative residual %.3g in %ld "
             "force evaluations", res, evals);
    (void)t_s, (void)lam;
    return NS_ERR_NUMERIC;
  }
  return NS_OK;
fail:
  out->state_ok = 0;
  st->cg.pz_mode = PZ_NONE;  /* the answer comes from elsewhere: the piezo chain ends */
  ns_free(z), ns_free(usave), coarse_free(&cc);
  out->evals = evals;
  out->residual = INFINITY;
  if (rc == NS_INTERRUPTED) return rc; /* a stop request: no fallback, no fault */
  ns_err(&st->diag.err, "nonlinear CG stopped after %ld force evaluations "
           "by %s", evals, rc == NS_ERR_MEMORY ? "lack of memory" : rc != NS_OK ? "an inverted "
           "element" : "a non-finite residual");
  return NS_ERR_NUMERIC;
}

/* ---- piezo re-solves (MechQsOps resolve_*, called by qs.c and qs_predict.c) ------------ */
/* Elastic re-solves (the default) can skip the evaluation at the committed state: at u = u_n
 * the elastic trial stress is sigma_n - C : de exactly (no rotation, no strain increment, no
 * return mapping), so the residual there is linear in the eigenstrain change, and the CG's
 * start residual r_s at u_n + a D (D = u_n - u_nm1) gives it as r_s + a K D (mech_cg.c). K D is
 * carried from one re-solve to the next without evaluations: K D_new = (r_s - r_final) + a K D
 * (pz_f), exact up to the tangent's drift and the leftovers r_final (~tol each). Only the norm
 * is used, as the reference of the relative test, and the estimate drifts (measured on
 * scenes/bundle_coupled_rest.ini: 2e-4 of the norm per re-solve, 0.75 % after 30), which in
 * an unloaded scene, where this norm is the reference, moved the axial displacement by 0.9 % (the
 * tolerance-level noise of the slowest mode; perf/PIEZO_RESOLVE.md). So the estimate is used
 * only where the reaction is the reference: the last re-solve's norm below half the force
 * scale (and the CG evaluates u_n after all if the estimate comes within 0.9 of it), and the
 * answers are those of the evaluated norm bit for bit. A chain of PZ_CHAIN re-solves or a
 * product of the scales |a| above PZ_AMP (the recursion multiplies the old force's error by a)
 * evaluates u_n as before and restarts it from the exact force. */
#define PZ_CHAIN 50
#define PZ_AMP 2.0

static void cg_resolve_begin(MechState *st, int elastic) {
  st->cg.pz_mode = elastic ? PZ_COPY : PZ_NONE;  /* the start is u_n unless a predictor moves it */
  if (!elastic) st->cg.pz_fok = 0;
}

/* The residual at u_n by linearity (PZ_LINEAR) while the chain holds and the reaction, not
 * this estimate, is the reference. */
static int cg_resolve_linear(MechState *st, double a) {
  MechCgCtx *c = &st->cg;
  if (!(c->pz_fok > 0 && c->pz_fok < PZ_CHAIN && c->pz_amp * fabs(a) <= PZ_AMP &&
        c->pz_hint_prev < 0.5 * mech_force_scale(st)))
    return 0;
  c->pz_mode = PZ_LINEAR;
  c->pz_a = a;
  c->pz_amp *= fabs(a);
  return 1;
}

static void cg_resolve_exact(MechState *st) {
  memcpy(st->cg.pz_fs, st->fld.r, 3 * st->ns * sizeof(double));
  st->cg.pz_mode = PZ_SET;
  st->cg.pz_fok = 0;  /* a fresh chain */
  st->cg.pz_amp = 1.0;
}

/* A committed elastic re-solve leaves pz_f = K (u_n - u_nm1) = its start force at the old u_n
 * minus its converged residual (still in st->fld.r); anything else ends the chain. */
static void cg_resolve_end(MechState *st, int rc, int trial) {
  MechCgCtx *c = &st->cg;
  if (c->pz_mode != PZ_NONE && rc == NS_OK && !trial) {
    for (ptrdiff_t i = 0; i < 3 * st->ns; i++) c->pz_f[i] = c->pz_fs[i] - st->fld.r[i];
    c->pz_fok = c->pz_mode == PZ_LINEAR ? c->pz_fok + 1 : 1;  /* else exact: a new chain */
    if (c->pz_mode != PZ_LINEAR) c->pz_amp = 1.0;
  } else {
    c->pz_fok = 0;
  }
  c->pz_mode = PZ_NONE;
}

/* The context exists whatever the solver: the checkpoint stores it (ckpt.c). */
static int cg_init(MechState *st) {
  MechCgCtx *c = &st->cg;
  const ptrdiff_t n3 = 3 * st->ns;
  c->coarse_n = cg_coarse_size(st->g);
  c->rold = ns_alloc_double(n3);
  c->pz_f = ns_alloc_double(n3);
  c->pz_fs = ns_alloc_double(n3);
  c->coarse = ns_alloc_double(c->coarse_n);
  return c->rold && c->pz_f && c->pz_fs && c->coarse ? NS_OK : NS_ERR_MEMORY;
}

static void cg_free(MechState *st) {
  MechCgCtx *c = &st->cg;
  ns_free(c->rold), ns_free(c->pz_f), ns_free(c->pz_fs), ns_free(c->coarse);
  memset(c, 0, sizeof *c);
}

const MechQsOps mech_qs_cg_ops = {.name = "cg", .init = cg_init, .solve = cg_solve,
                                  .free = cg_free, .resolve_begin = cg_resolve_begin,
                                  .resolve_linear = cg_resolve_linear,
                                  .resolve_exact = cg_resolve_exact, .resolve_end = cg_resolve_end};
