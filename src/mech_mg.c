/* Quasi-static mechanics: nonlinear multigrid (FAS, Brandt 1977, Math. Comp. 31:333; Trottenberg,
 * Oosterlee & Schueller 2001, "Multigrid", ch. 5.3) on the structured grid, with the explicit
 * relaxation sweep (kernels/mech_relax.c) as the smoother on every level.
 *
 * Hierarchy. A coarse cell is the union of 2 fine cells along an axis (the last one 3 when the
 * count is odd), so every coarse node is a fine node. Axes are coarsened where the cells are
 * short (semi-coarsening of the strongly coupled directions first: axis d is coarsened when
 * h_d < h_max / 1.5, otherwise all axes whose cells stay within 1.5x of the shortest; an axis
 * keeps >= 2 cells), which keeps the production cells (70 x 70 x 250 nm) near-isotropic on the
 * coarse levels where a point smoother would otherwise stall on the weak direction.
 * Coarse materials: volume averages of the fine Lame parameters, per coarse cell.
 *
 * Coarse operator (the approximation): on level l >= 1 the problem is linear-elastic about the
 * current state of the parent level: F_l(w) = P^T f_int^el(w_p + P (w - base)), the same hex8
 * kernel run on the parent grid with committed state u_n = w_p (the parent iterate), sigma_n = 0,
 * ep_n = 0 and the parent's elastic moduli (Galerkin-type; see level_op for why rediscretising on
 * the coarse cells failed). Geometric stiffness of the current stress and the plastic tangent are
 * left out. Plastic state, stresses, eigenstrain, follower pressure and release forces exist on
 * the fine grid only (they enter the coarse levels through the restricted residual).
 *
 * STATUS (measured, pressure 192 kPa from rest, tol 1e-5, 1 thread): it converges, but it does
 * not yet beat plain relaxation, so MECH_QS_RELAX stays the default:
 *   grid      plain sweeps   FAS V-cycles (8+8 sweeps, 400 coarsest)   fine evals   time plain/FAS
 *   4x4x16        5632              35                                   596        0.31 / 0.82 s
 *   8x8x32       12352              76                                  1293        2.3  / 2.0 s
 * The V-cycle count doubles with the grid: the point (Jacobi-Chebyshev) smoother does not damp
 * the oscillatory near-incompressible shear modes (nu = 0.49, lam/mu = 49), two-grid rate 0.5
 * at best with an exact coarse solve. What is left: a block / overlapping-Schwarz smoother per
 * node or per cell (Schoeberl 1999 for nearly incompressible elasticity), or FAS/MG as a
 * preconditioner inside nonlinear CG, and Galerkin operators assembled as 27-point stencils
 * (the current coarse operator costs a parent-grid kernel call).
 *
 * FAS step (Brandt): with u_H = inject(u_h), b_H = F_H(u_H) + R r_h(u_h); relax the coarse
 * problem b_H - F_H(w) = 0 from w = u_H; u_h += P (w - u_H). R = P^T (full weighting), P
 * trilinear; constrained components are zeroed in r_h before R and in P e after, and every
 * coarse node inherits the constraint bits of its fine node (BC faces, driven z = L face,
 * encastre origin: all of them lie on coarse nodes).
 *
 * Smoother: the damped sweep v <- alpha v + beta M^-1 r, u <- u + v with M = D the Gershgorin
 * row sums of the level's element stiffness (lambda(D^-1 K) in (0, 1], measured <= 0.52) and (alpha, beta)
 * the Chebyshev three-term coefficients for [hi/ratio, hi] (Saad, "Iterative methods", alg. 12.1;
 * Adams et al. 2003, J. Comput. Phys. 188:593 for Chebyshev smoothing of elasticity). It is the
 * same kernel as dynamic relaxation, with the damping scheduled instead of adapted. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mech_internal.h"

#define MG_MAXLEV 16

typedef struct {
  int n;          /* cells along the axis on this level */
  double *x, *h;  /* node coordinates (n + 1), cell widths (n) */
  int *f;         /* fine node index of each node of this level (n + 1) */
  int *pl, *rlo, *rhi;
  double *pw;     /* 1-D prolongation from this level to the finer one (see kernels/mech_mg.c) */
  int nf;         /* nodes - 1 of the finer level along this axis */
} MGAxis;

typedef struct {
  MGAxis ax[3];
  int nx, ny, nz;
  ptrdiff_t nnode, ncell, ns, cs;
  uint8_t *mask;
  double *lam, *mu;                       /* per cell */
  double *w, *base, *b, *r, *v, *minv, *diag, *zero6, *t1, *t2;
  double *layer_sums, *rpart;
  /* operator of this level evaluated on the parent (l - 1) grid: P w, P base, -F there */
  double *sw, *sbase, *sr, *szero, *sls;
} MGLevel;

struct MechMG {
  int nlev;
  MGLevel L[MG_MAXLEV];
  MechMatK elastic;
  double *v0, *minv0, *tf;                /* level 0: velocity, inverse D, fine temp */
  double hi, cheb_ratio, coarse_ratio, coarse_kappa;
  MechMGStats stats;
};

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static void axis_free(MGAxis *a) {
  free(a->x), free(a->h), free(a->f), free(a->pl), free(a->rlo), free(a->rhi), free(a->pw);
  memset(a, 0, sizeof *a);
}

static void level_free(MGLevel *L, int fine) {
  for (int d = 0; d < 3; d++) axis_free(&L->ax[d]);
  ns_free(L->lam), ns_free(L->mu);
  if (!fine) {
    double *p[] = {L->w, L->base, L->b, L->r, L->v, L->minv, L->diag, L->zero6,
                   L->t1, L->t2, L->layer_sums, L->rpart, L->sw, L->sbase, L->sr, L->szero,
                   L->sls};
    for (size_t i = 0; i < sizeof p / sizeof *p; i++) ns_free(p[i]);
    ns_free(L->mask);
  }
  memset(L, 0, sizeof *L);
}

void mech_mg_free(MechState *st) {
  struct MechMG *mg = st->mg;
  if (!mg) return;
  for (int l = 0; l < mg->nlev; l++) level_free(&mg->L[l], l == 0);
  ns_free(mg->v0), ns_free(mg->minv0), ns_free(mg->tf);
  free(mg);
  st->mg = NULL;
}

/* Axis of the coarse level C from the fine axis F: coarsened (2 cells per coarse cell, the last
 * 3 if odd) or copied. */
static int axis_make(const MGAxis *F, MGAxis *C, int coarsen) {
  const int n = F->n, m = coarsen ? n / 2 : n;
  C->n = m;
  C->nf = n;
  C->x = malloc(sizeof(double) * (m + 1));
  C->h = malloc(sizeof(double) * (m > 0 ? m : 1));
  C->f = malloc(sizeof(int) * (m + 1));
  C->rlo = malloc(sizeof(int) * (m + 1));
  C->rhi = malloc(sizeof(int) * (m + 1));
  C->pl = malloc(sizeof(int) * (n + 1));
  C->pw = malloc(sizeof(double) * (n + 1));
  if (!C->x || !C->h || !C->f || !C->rlo || !C->rhi || !C->pl || !C->pw) return NS_ERR_MEMORY;
  for (int I = 0; I <= m; I++) C->f[I] = coarsen ? (I < m ? 2 * I : n) : I;
  for (int I = 0; I <= m; I++) C->x[I] = F->x[C->f[I]];
  for (int I = 0; I < m; I++) C->h[I] = C->x[I + 1] - C->x[I];
  for (int i = 0, I = 0; i <= n; i++) {
    while (I < m && C->f[I + 1] <= i) I++;
    C->pl[i] = I;
    C->pw[i] = i == C->f[I] ? 0.0 : (F->x[i] - C->x[I]) / (C->x[I + 1] - C->x[I]);
  }
  for (int I = 0; I <= m; I++) {
    C->rlo[I] = I > 0 ? C->f[I - 1] + 1 : 0;
    C->rhi[I] = I < m ? C->f[I + 1] : n + 1;
  }
  return NS_OK;
}

static int level_alloc(MGLevel *L, const MGLevel *P, ptrdiff_t pns, ptrdiff_t pcs) {
  L->nx = L->ax[0].n, L->ny = L->ax[1].n, L->nz = L->ax[2].n;
  L->nnode = (ptrdiff_t)(L->nx + 1) * (L->ny + 1) * (L->nz + 1);
  L->ncell = (ptrdiff_t)L->nx * L->ny * L->nz;
  L->ns = ns_pad(L->nnode);
  L->cs = ns_pad(L->ncell);
  const ptrdiff_t n3 = 3 * L->ns;
  double **v3[] = {&L->w, &L->base, &L->b, &L->r, &L->v};
  int ok = 1;
  for (size_t i = 0; i < sizeof v3 / sizeof *v3; i++) ok &= !!(*v3[i] = ns_alloc_double(n3));
  ok &= !!(L->minv = ns_alloc_double(L->ns));
  ok &= !!(L->diag = ns_alloc_double(L->ns));
  ok &= !!(L->lam = ns_alloc_double(L->cs));
  ok &= !!(L->mu = ns_alloc_double(L->cs));
  ok &= !!(L->zero6 = ns_alloc_double(6 * L->cs));
  ok &= !!(L->layer_sums = ns_alloc_double((ptrdiff_t)L->nz * MECH_KSUM));
  ok &= !!(L->rpart = ns_alloc_double(mech_relax_nblocks(L->nnode) * MECH_RSUM));
  ok &= !!(L->mask = ns_alloc_bytes((size_t)L->ns));
  /* separable transfer temps: (coarse x, fine y, fine z) and (coarse x, coarse y, fine z) */
  const ptrdiff_t fy1 = L->ax[1].nf + 1, fz1 = L->ax[2].nf + 1;
  ok &= !!(L->t1 = ns_alloc_double((ptrdiff_t)(L->nx + 1) * fy1 * fz1));
  ok &= !!(L->t2 = ns_alloc_double((ptrdiff_t)(L->nx + 1) * (L->ny + 1) * fz1));
  ok &= !!(L->sw = ns_alloc_double(3 * pns));
  ok &= !!(L->sbase = ns_alloc_double(3 * pns));
  ok &= !!(L->sr = ns_alloc_double(3 * pns));
  ok &= !!(L->szero = ns_alloc_double(6 * pcs));
  ok &= !!(L->sls = ns_alloc_double((ptrdiff_t)P->nz * MECH_KSUM));
  return ok ? NS_OK : NS_ERR_MEMORY;
}

static int build(MechState *st) {
  const Grid *g = st->g;
  struct MechMG *mg = calloc(1, sizeof *mg);
  if (!mg) return NS_ERR_MEMORY;
  st->mg = mg;
  /* Chebyshev intervals [hi/ratio, hi] of D^-1 K: hi = 0.55 because power iteration measured
   * lambda_max(D^-1 K) = 0.46-0.52 on every level of 4x4x16 and 8x8x16 (Gershgorin is 2x loose);
   * ratio 30 on the smoothing levels (8 gave a two-grid rate of 0.88 with an exact coarse solve:
   * the oscillatory shear modes of the nu = 0.49 operator sit near lambda_max mu/(lam + 2 mu),
   * below an [hi/8, hi] smoother), 3000 on the coarsest. */
  mg->hi = 0.55;
  mg->cheb_ratio = 30.0;
  mg->coarse_ratio = 3000.0;
  mg->coarse_kappa = st->p.hourglass_coef;
  MechMaterial em = st->p.mat[0];
  em.npts = 0;
  mech_matk_from_material(&mg->elastic, &em);
  MGLevel *L0 = &mg->L[0];
  L0->nx = g->nx, L0->ny = g->ny, L0->nz = g->nz;
  const int n0[3] = {g->nx, g->ny, g->nz};
  const double *x0[3] = {g->xn, g->yn, g->zn};
  for (int d = 0; d < 3; d++) {  /* level 0 axis: coordinates only */
    MGAxis *a = &L0->ax[d];
    a->n = n0[d];
    a->x = malloc(sizeof(double) * (n0[d] + 1));
    if (!a->x) return NS_ERR_MEMORY;
    memcpy(a->x, x0[d], sizeof(double) * (n0[d] + 1));
    a->h = malloc(sizeof(double) * n0[d]);
    if (!a->h) return NS_ERR_MEMORY;
    for (int i = 0; i < n0[d]; i++) a->h[i] = a->x[i + 1] - a->x[i];
  }
  L0->lam = ns_alloc_double(st->cs);
  L0->mu = ns_alloc_double(st->cs);
  if (!L0->lam || !L0->mu) return NS_ERR_MEMORY;
  for (ptrdiff_t c = 0; c < st->ncell; c++) {
    L0->lam[c] = st->matk[st->region[c]].lam;
    L0->mu[c] = st->matk[st->region[c]].mu;
  }
  mg->nlev = 1;
  const int maxlev = st->p.mg_max_levels > 0 && st->p.mg_max_levels < MG_MAXLEV
                         ? st->p.mg_max_levels : MG_MAXLEV;
  while (mg->nlev < maxlev) {
    MGLevel *F = &mg->L[mg->nlev - 1], *C = &mg->L[mg->nlev];
    double h[3], hmax = 0, hmin = INFINITY;
    int cand[3], co[3] = {0, 0, 0}, any = 0;
    for (int d = 0; d < 3; d++) {
      h[d] = (F->ax[d].x[F->ax[d].n] - F->ax[d].x[0]) / F->ax[d].n;
      cand[d] = F->ax[d].n >= 4;
      hmax = fmax(hmax, h[d]);
      hmin = fmin(hmin, h[d]);
    }
    for (int d = 0; d < 3; d++) any |= co[d] = cand[d] && h[d] < hmax / 1.5;
    if (!any)
      for (int d = 0; d < 3; d++) any |= co[d] = cand[d] && 2.0 * h[d] <= 3.0 * hmin;
    if (!any) break;
    for (int d = 0; d < 3; d++)
      if (axis_make(&F->ax[d], &C->ax[d], co[d]) != NS_OK) return NS_ERR_MEMORY;
    if (level_alloc(C, F, mg->nlev == 1 ? st->ns : F->ns, mg->nlev == 1 ? st->cs : F->cs) != NS_OK)
      return NS_ERR_MEMORY;
    mg->nlev++;
    /* constraints: the bits of the fine node under each coarse node */
    const uint8_t *fm = mg->nlev == 2 ? st->bc : F->mask;
    for (int k = 0; k <= C->nz; k++)
      for (int j = 0; j <= C->ny; j++)
        for (int i = 0; i <= C->nx; i++)
          C->mask[grid_node_index(C->nx, C->ny, i, j, k)] =
              fm[grid_node_index(F->nx, F->ny, C->ax[0].f[i], C->ax[1].f[j], C->ax[2].f[k])] & 7u;
    /* moduli: volume average over the fine cells of each coarse cell */
    for (int k = 0; k < C->nz; k++)
      for (int j = 0; j < C->ny; j++)
        for (int i = 0; i < C->nx; i++) {
          double vl = 0, vm = 0, vv = 0;
          for (int kk = C->ax[2].f[k]; kk < C->ax[2].f[k + 1]; kk++)
            for (int jj = C->ax[1].f[j]; jj < C->ax[1].f[j + 1]; jj++)
              for (int ii = C->ax[0].f[i]; ii < C->ax[0].f[i + 1]; ii++) {
                const ptrdiff_t fc = grid_cell_index(F->nx, F->ny, ii, jj, kk);
                const double V = (F->ax[0].x[ii + 1] - F->ax[0].x[ii]) *
                                 (F->ax[1].x[jj + 1] - F->ax[1].x[jj]) *
                                 (F->ax[2].x[kk + 1] - F->ax[2].x[kk]);
                const double lf = F->lam[fc], mf = F->mu[fc];
                vl += V * lf, vm += V * mf, vv += V;
              }
          const ptrdiff_t cc = grid_cell_index(C->nx, C->ny, i, j, k);
          C->lam[cc] = vl / vv;
          C->mu[cc] = vm / vv;
        }
  }
  mg->v0 = ns_alloc_double(3 * st->ns);
  mg->minv0 = ns_alloc_double(st->ns);
  mg->tf = ns_alloc_double(3 * st->ns);
  if (!mg->v0 || !mg->minv0 || !mg->tf) return NS_ERR_MEMORY;
  mg->stats.nlevels = mg->nlev;
  for (int l = 0; l < mg->nlev && l < 16; l++) {
    mg->stats.dims[l][0] = mg->L[l].ax[0].n;
    mg->stats.dims[l][1] = mg->L[l].ax[1].n;
    mg->stats.dims[l][2] = mg->L[l].ax[2].n;
  }
  return NS_OK;
}

void mech_mg_stats(const MechState *st, MechMGStats *s, int reset) {
  if (!st->mg) {
    memset(s, 0, sizeof *s);
    return;
  }
  *s = st->mg->stats;
  if (reset) {
    MechMGStats *z = &st->mg->stats;
    z->vcycles = z->fine_evals = 0;
    z->weighted_evals = z->t_smooth = z->t_transfer = z->t_setup = 0;
  }
}

/* Kernel arguments of level l's operator on its parent grid (l - 1): u = P w, u_n = P base,
 * sigma_n = 0, the parent's elastic moduli. */
static void parent_args(const MechState *st, const struct MechMG *mg, const MGLevel *L,
                        const MGLevel *P, int parent_is_fine, MechHexArgs *a) {
  memset(a, 0, sizeof *a);
  a->nx = P->nx, a->ny = P->ny, a->nz = P->nz;
  a->hx = P->ax[0].h, a->hy = P->ax[1].h, a->hz = P->ax[2].h;
  a->ns = parent_is_fine ? st->ns : P->ns, a->cs = parent_is_fine ? st->cs : P->cs;
  a->u = L->sw, a->u_n = L->sbase, a->sig_n = L->szero, a->ep_n = L->szero;
  a->mat = &mg->elastic;
  a->lam_cell = P->lam, a->mu_cell = P->mu;
  a->hg_kappa = mg->coarse_kappa;
  a->formulation = MECH_FORM_JAUMANN;
  a->r = L->sr;
  a->layer_sums = L->sls;
}

/* out (coarse C) = P^T in (fine F), one component; three separable passes. */
static void restrict1(const MGLevel *F, const MGLevel *C, const double *in, double *out) {
  const int fx1 = F->nx + 1, fy1 = F->ny + 1, fz1 = F->nz + 1;
  const int cx1 = C->nx + 1, cy1 = C->ny + 1, cz1 = C->nz + 1;
  const MGAxis *X = &C->ax[0], *Y = &C->ax[1], *Z = &C->ax[2];
  mech_mg_restrict_axis((ptrdiff_t)fy1 * fz1, fx1, cx1, 1, X->pl, X->pw, X->rlo, X->rhi, in, C->t1);
  mech_mg_restrict_axis(fz1, fy1, cy1, cx1, Y->pl, Y->pw, Y->rlo, Y->rhi, C->t1, C->t2);
  mech_mg_restrict_axis(1, fz1, cz1, (ptrdiff_t)cx1 * cy1, Z->pl, Z->pw, Z->rlo, Z->rhi, C->t2, out);
}

static void prolong1(const MGLevel *F, const MGLevel *C, const double *in, double *out) {
  const int fx1 = F->nx + 1, fy1 = F->ny + 1, fz1 = F->nz + 1;
  const int cx1 = C->nx + 1, cy1 = C->ny + 1, cz1 = C->nz + 1;
  const MGAxis *X = &C->ax[0], *Y = &C->ax[1], *Z = &C->ax[2];
  mech_mg_prolong_axis(1, fz1, cz1, (ptrdiff_t)cx1 * cy1, Z->pl, Z->pw, in, C->t2);
  mech_mg_prolong_axis(fz1, fy1, cy1, cx1, Y->pl, Y->pw, C->t2, C->t1);
  mech_mg_prolong_axis((ptrdiff_t)fy1 * fz1, fx1, cx1, 1, X->pl, X->pw, C->t1, out);
}

/* L->r = -F_l(w) = -P~^T F_{l-1}^el(w_p + P~ (w - base)): the Galerkin-type coarse operator,
 * evaluated with the one-point kernel on the parent grid, elastic about the parent iterate w_p at
 * the time of restriction (P~ = P with the parent's constrained components zeroed).
 * Why not the kernel on the coarse cells themselves: a one-point coarse element only sees its
 * hourglass modes through the FB stiffness, while P of such a mode is a bending field the fine
 * cells resist fully; measured on 8x8x16 the rediscretised operator was 5x too soft on them
 * (e.H.e 2.2e-19 vs P^T K P 1.2e-18), the V-cycle over-corrected and diverged. */
static int level_op(MechState *st, struct MechMG *mg, int l) {
  MGLevel *L = &mg->L[l], *P = &mg->L[l - 1];
  const int pf = l == 1;
  const ptrdiff_t pns = pf ? st->ns : P->ns, pnn = pf ? st->nnode : P->nnode;
  const uint8_t *pm = pf ? st->bc : P->mask;
  double t0 = now();
  for (ptrdiff_t i = 0; i < 3 * L->ns; i++) L->r[i] = L->w[i] - L->base[i];
  for (int c = 0; c < 3; c++) {
    prolong1(P, L, L->r + c * L->ns, L->sw + c * pns);
    const double *restrict sb = L->sbase + c * pns;
    double *restrict sw = L->sw + c * pns;
    const unsigned bit = 1u << c;
    for (ptrdiff_t n = 0; n < pnn; n++) sw[n] = (pm[n] & bit) ? sb[n] : sb[n] + sw[n];
  }
  mg->stats.t_transfer += now() - t0;
  t0 = now();
  MechHexArgs a;
  MechHexSums hs;
  parent_args(st, mg, L, P, pf, &a);
  int rc = mech_hex8_forces(&a, &hs);
  mg->stats.weighted_evals += (double)(pf ? st->ncell : P->ncell) / (double)st->ncell;
  mg->stats.t_smooth += now() - t0;
  t0 = now();
  for (int c = 0; c < 3; c++) {
    double *restrict sr = L->sr + c * pns;
    const unsigned bit = 1u << c;
    for (ptrdiff_t n = 0; n < pnn; n++)
      if (pm[n] & bit) sr[n] = 0.0;
    restrict1(P, L, sr, L->r + c * L->ns);
  }
  mg->stats.t_transfer += now() - t0;
  return rc;
}

/* r_l at the current iterate: the module residual on level 0, b - F_l(w) above. */
static int level_residual(MechState *st, struct MechMG *mg, int l, double lam) {
  MechHexSums hs;
  if (l == 0) {
    mg->stats.fine_evals++;
    mg->stats.weighted_evals += 1.0;
    const double t0 = now();
    int rc = mech_internal_residual(st, lam, 0, 0.0, &hs);
    mg->stats.t_smooth += now() - t0;
    return rc;
  }
  MGLevel *L = &mg->L[l];
  int rc = level_op(st, mg, l);
  const double *restrict b = L->b;
  double *restrict r = L->r;
  for (ptrdiff_t i = 0; i < 3 * L->ns; i++) r[i] += b[i];
  return rc;
}

/* Inverse diagonal bound of level l: level 0 the Gershgorin row sums of the element stiffness
 * (as the plain relaxation masses); level l >= 1 D_l = R Gershgorin(K_{l-1}^el), a rigorous
 * bound because |P^T K P| 1 <= P^T |K| P 1 = P^T |K| 1 (P >= 0, P 1 = 1). */
static void level_masses(MechState *st, struct MechMG *mg, int l) {
  double *diag, *minv;
  ptrdiff_t nn;
  if (l == 0) {
    MechHexArgs a;
    mech_hex_args(st, &a, 0);
    mech_hex8_gershgorin(&a, st->diag);
    diag = st->diag, minv = mg->minv0, nn = st->nnode;
  } else {
    MGLevel *L = &mg->L[l], *P = &mg->L[l - 1];
    if (l == 1) {
      restrict1(P, L, st->diag, L->diag);
    } else {
      MechHexArgs a;
      parent_args(st, mg, L, P, 0, &a);
      mech_hex8_gershgorin(&a, L->sr);
      restrict1(P, L, L->sr, L->diag);
    }
    diag = L->diag, minv = L->minv, nn = L->nnode;
  }
  for (ptrdiff_t n = 0; n < nn; n++) minv[n] = 1.0 / (diag[n] + 1e-300);
}

/* n Chebyshev-scheduled relaxation sweeps on level l (r valid on entry if r_valid). */
static int smooth(MechState *st, struct MechMG *mg, int l, double lam, int nsteps, int r_valid,
                  double ratio) {
  MGLevel *L = &mg->L[l];
  MechRelaxArgs ra;
  if (l == 0)
    ra = (MechRelaxArgs){st->nnode, st->ns, mg->minv0, st->bc, st->r, NULL, mg->v0, st->u, NULL,
                         0, 0, 1.0, 0.0, st->rpart};
  else
    ra = (MechRelaxArgs){L->nnode, L->ns, L->minv, L->mask, L->r, NULL, L->v, L->w, NULL,
                         0, 0, 1.0, 0.0, L->rpart};
  const double hi = mg->hi, lo = hi / ratio, theta = 0.5 * (hi + lo), delta = 0.5 * (hi - lo);
  const double sigma = theta / delta;
  double rho = 1.0 / sigma;
  int rc = NS_OK;
  for (int k = 0; k < nsteps; k++) {
    if (k > 0 || !r_valid) rc |= level_residual(st, mg, l, lam);
    if (k == 0) {
      ra.alpha = 0.0;
      ra.beta = 1.0 / theta;
    } else {
      const double rn = 1.0 / (2.0 * sigma - rho);
      ra.alpha = rn * rho;
      ra.beta = 2.0 * rn / delta;
      rho = rn;
    }
    MechRelaxSums rs;
    const double t0 = now();
    rc |= mech_relax_update(&ra, &rs);
    mg->stats.t_smooth += now() - t0;
  }
  return rc;
}

/* Zero the constrained components of r on level l. */
static void mask_residual(MechState *st, struct MechMG *mg, int l) {
  if (l == 0) {
    for (ptrdiff_t b = 0; b < st->nbnd; b++) {
      const ptrdiff_t n = st->bnd[b];
      for (int c = 0; c < 3; c++)
        if (st->bc[n] & (1u << c)) st->r[c * st->ns + n] = 0.0;
    }
    return;
  }
  MGLevel *L = &mg->L[l];
  for (ptrdiff_t n = 0; n < L->nnode; n++)
    for (int c = 0; c < 3; c++)
      if (L->mask[n] & (1u << c)) L->r[c * L->ns + n] = 0.0;
}

static int vcycle(MechState *st, struct MechMG *mg, int l, double lam, int r_valid) {
  const MechParams *p = &st->p;
  if (l == mg->nlev - 1)
    return smooth(st, mg, l, lam, p->mg_coarse_iter, r_valid, l == 0 ? mg->cheb_ratio : mg->coarse_ratio);
  MGLevel *F = &mg->L[l], *C = &mg->L[l + 1];
  const ptrdiff_t fns = l == 0 ? st->ns : F->ns, cns = C->ns;
  double *fr = l == 0 ? st->r : F->r, *fw = l == 0 ? st->u : F->w;
  const uint8_t *fmask = l == 0 ? st->bc : F->mask;
  const ptrdiff_t fnn = l == 0 ? st->nnode : F->nnode;
  int rc = smooth(st, mg, l, lam, p->mg_pre, r_valid, mg->cheb_ratio);
  rc |= level_residual(st, mg, l, lam);
  double t0 = now();
  mask_residual(st, mg, l);
  for (int c = 0; c < 3; c++) {
    restrict1(F, C, fr + c * fns, C->b + c * cns);
    mech_mg_inject(C->nx + 1, C->ny + 1, C->nz + 1, F->nx + 1, F->ny + 1, C->ax[0].f, C->ax[1].f,
                   C->ax[2].f, fw + c * fns, C->base + c * cns);
  }
  memcpy(C->w, C->base, sizeof(double) * 3 * cns);
  memset(C->v, 0, sizeof(double) * 3 * cns);
  memcpy(C->sbase, fw, sizeof(double) * 3 * fns);  /* linearisation point: the parent iterate */
  mg->stats.t_transfer += now() - t0;
  /* b_H = F_H(u_H) + R r_h; level_op gives -F_H(u_H), and r_H(u_H) = R r_h */
  rc |= level_op(st, mg, l + 1);
  for (ptrdiff_t i = 0; i < 3 * cns; i++) {
    const double rr = C->b[i];
    C->b[i] = rr - C->r[i];
    C->r[i] = rr;
  }
  rc |= vcycle(st, mg, l + 1, lam, 1);
  t0 = now();
  for (ptrdiff_t i = 0; i < 3 * cns; i++) C->r[i] = C->w[i] - C->base[i];  /* coarse correction */
  double *e = mg->tf;
  for (int c = 0; c < 3; c++) {
    prolong1(F, C, C->r + c * cns, e);
    double *restrict u = fw + c * fns;
    const unsigned bit = 1u << c;
    for (ptrdiff_t n = 0; n < fnn; n++)
      if (!(fmask[n] & bit)) u[n] += e[n];
  }
  mg->stats.t_transfer += now() - t0;
  rc |= smooth(st, mg, l, lam, p->mg_post, 0, mg->cheb_ratio);
  return rc;
}

int mech_mg_solve(MechState *st, double lam, double t_s, long *iters, long *cycles) {
  const double t0 = now();
  *iters = *cycles = 0;
  if (!st->mg) {
    int rc = build(st);
    if (rc != NS_OK) {
      mech_mg_free(st);
      snprintf(st->errmsg, sizeof st->errmsg, "mech: out of memory building the multigrid");
      return rc;
    }
  }
  struct MechMG *mg = st->mg;
  const long ev0 = mg->stats.fine_evals;
  level_masses(st, mg, 0);
  memset(mg->v0, 0, sizeof(double) * 3 * st->ns);
  mg->stats.t_setup += now() - t0;
  const ptrdiff_t ns = st->ns;
  double r0 = 0, res = INFINITY, best = INFINITY;
  const int maxcyc = st->p.qs_max_iter / (st->p.mg_pre + st->p.mg_post + 1) + 1;
  int rc = NS_OK;
  for (int cyc = 0;; cyc++) {
    if (rc == NS_OK) rc = level_residual(st, mg, 0, lam);  /* a failed V-cycle stays failed */
    const double fref = mech_internal_force_scale(st);
    double rr = 0;
    for (int c = 0; c < 3; c++) {
      const double *restrict r = st->r + c * ns;
      const unsigned bit = 1u << c;
      for (ptrdiff_t n = 0; n < st->nnode; n++)
        if (!(st->bc[n] & bit)) rr += r[n] * r[n];
    }
    if (cyc == 0) r0 = sqrt(rr);
    res = sqrt(rr) / fmax(fref, r0);
    best = fmin(best, res);
    if (rc != NS_OK || !isfinite(res) || res > 1e3 * best || cyc > maxcyc) {
      snprintf(st->errmsg, sizeof st->errmsg,
               "FAS multigrid %s (relative residual %.3g after %d V-cycles)",
               cyc > maxcyc ? "did not converge" : "diverged", res, cyc);
      (void)t_s, (void)lam;
      rc = NS_ERR_NUMERIC;
      break;
    }
    if (res <= st->p.qs_tol_force) break;
    if (cyc == 0) {  /* coarse diagonal bounds at the state of the first cycle */
      const double tm = now();
      for (int l = 1; l < mg->nlev; l++) {
        MGLevel *F = &mg->L[l - 1], *C = &mg->L[l];
        const double *fw = l == 1 ? st->u : F->w;
        const ptrdiff_t fns = l == 1 ? st->ns : F->ns;
        for (int c = 0; c < 3; c++)
          mech_mg_inject(C->nx + 1, C->ny + 1, C->nz + 1, F->nx + 1, F->ny + 1, C->ax[0].f,
                         C->ax[1].f, C->ax[2].f, fw + c * fns, C->w + c * C->ns);
        memcpy(C->sw, fw, sizeof(double) * 3 * fns);
        level_masses(st, mg, l);
      }
      mg->stats.t_setup += now() - tm;
    }
    rc = vcycle(st, mg, 0, lam, 1);
    mg->stats.vcycles++;
    ++*cycles;
  }
  st->last_residual = res;
  *iters = mg->stats.fine_evals - ev0;
  return rc;
}

