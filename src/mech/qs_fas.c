/* Quasi-static mechanics: nonlinear multigrid (FAS, Brandt 1977, Math. Comp. 31:333; Trottenberg,
 * Oosterlee & Schueller 2001, "Multigrid", ch. 5.3) on the structured grid, with an explicit
 * relaxation sweep on the true (nonlinear) fine residual as the smoother.
 *
 * Hierarchy. A coarse cell is the union of 2 fine cells along an axis (the last one 3 when the
 * count is odd), so every coarse node is a fine node. Axes are coarsened where the cells are
 * short (semi-coarsening of the strongly coupled directions first: axis d is coarsened when
 * h_d < h_max / 1.5, otherwise all axes whose cells stay within 1.5x of the shortest; an axis
 * keeps >= 2 cells), which keeps the production cells (70 x 70 x 250 nm) near-isotropic on the
 * coarse levels. P is trilinear, R = P^T; constrained components are zeroed in r_h before R and
 * in P e after, and every coarse node inherits the constraint bits of its fine node (BC faces,
 * driven z = L face, encastre origin: all of them lie on coarse nodes).
 *
 * Coarse operators: the one-point tangent (material + geometric + FB hourglass stiffness, the
 * terms of the Gershgorin bound) at the start state of the solve is assembled on the fine grid
 * as a 27-point stencil of 3x3 blocks (mech_hex8_stencil), with the rows and columns of the
 * constrained components zeroed, and K_{l+1} = P^T K_l P is formed exactly, one axis at a time
 * (kernels/mech_mg.c). With this linear coarse operator the FAS coarse problem
 * K_H w = K_H u_H + R r_h is solved for the correction w - u_H directly (the same iterate as FAS,
 * without restricting u); the nonlinearity (large rotation, plastic flow, follower pressure,
 * eigenstrain) is in the fine residual only, and the plastic state lives on the fine grid only.
 * The coarsest level (<= 1536 dofs) is solved by a dense LDL^T; level 1 by conjugate gradients
 * preconditioned with the V-cycle of the levels below it, to a relative residual 0.1 (a
 * Krylov-accelerated "K-cycle", Notay & Vassilevski 2008, Numer. Linear Algebra Appl. 15:473).
 *
 * Smoother: Chebyshev steps for D^-1 K on [lmax/30, lmax] (Adams, Brezina, Hu & Tuminaro 2003,
 * J. Comput. Phys. 188:593), D the 3x3 nodal diagonal blocks of K, lmax from 15 power iterations
 * per level (x 1.1). On the fine grid each step is one force evaluation.
 *
 * STATUS (measured, pressure 192 kPa from rest, tol 1e-5, 1 thread; perf/FAS.md, test_mech_mg):
 * cycles per solve are grid independent; the solve is ~10x faster than plain relaxation at
 * 16x16x64 but still 2-4x slower than the default nonlinear CG (mech_cg.c), so CG stays the
 * default:
 *   nu = 0.49   grid      V-cycles (8+8)   fine evals   time      CG evals / time
 *               4x4x16        15              256        0.04 s      96 / 0.01 s
 *               8x8x32        16              273        0.20 s     125 / 0.07 s
 *               16x16x64      15              256        1.0 s      159 / 0.24 s
 *   nu = 0.3: 17, 18, 18 V-cycles (290, 307, 307 evaluations; CG 77, 79, 90). Before (rediscretised-on-parent coarse operators, scalar
 *   Gershgorin masses, fixed lmax 0.55, V-cycle): 36, 76, 157 V-cycles at nu = 0.49 and
 *   divergence (fallback to relaxation) at nu = 0.3, where lmax(D^-1 K) exceeds 0.55.
 * Why it degraded: the two-grid method (exact coarse solve) was already grid independent
 * (15-16 cycles); a plain V-cycle solves the level-1 problem only to ~0.5, and what it leaves
 * is the lowest (bending, axial) modes of the slender block, which are exactly what the fine
 * grid needs from the coarse one; a W-cycle (gamma 2, 3) still grew (19, 32, 40). What is left
 * to beat CG: the setup (fine stencil assembly, Galerkin passes, power iterations: about half
 * of the time at 16x16x64) and the fine smoothing (evaluations per cycle). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "mech_impl.h"

#define MG_MAXLEV 16
#define MG_DENSE_MAX 1536  /* coarsest dofs solved by a dense LDL^T (else Chebyshev sweeps) */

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
  int nx, ny, nz, n1[3];
  ptrdiff_t nnode, ns;
  uint8_t *mask;               /* level >= 1 (level 0 uses st->bc) */
  double *K, *dinv;            /* Galerkin stencil, inverse 3x3 diagonal blocks */
  double *e, *b, *r, *v;       /* level >= 1: correction, right-hand side, residual, step */
  double *cx, *cr, *cp, *cq;   /* level >= 1: PCG on this level (solution, residual, direction, K p) */
  double *t1, *t2;             /* separable transfer temps (level >= 1) */
  double lmax;                 /* estimated largest eigenvalue of D^-1 K */
  double *dense;               /* coarsest: LDL^T of K (ndof x ndof), NULL if too large */
  ptrdiff_t ndof;
} MGLevel;

struct MechMG {
  int nlev;
  MGLevel L[MG_MAXLEV];
  double *v0, *tf, *px, *py;   /* level 0: Chebyshev step, prolongation temp, power vectors */
  double *s1, *s2;             /* Galerkin scratch between the axis passes */
  double cheb_ratio, coarse_ratio;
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

static void level_free(MGLevel *L) {
  for (int d = 0; d < 3; d++) axis_free(&L->ax[d]);
  double *p[] = {L->K, L->dinv, L->e, L->b, L->r, L->v, L->t1, L->t2, L->dense,
                 L->cx, L->cr, L->cp, L->cq};
  for (size_t i = 0; i < sizeof p / sizeof *p; i++) ns_free(p[i]);
  ns_free(L->mask);
  memset(L, 0, sizeof *L);
}

void mech_mg_free(MechState *st) {
  struct MechMG *mg = st->mg;
  if (!mg) return;
  for (int l = 0; l < mg->nlev; l++) level_free(&mg->L[l]);
  ns_free(mg->v0), ns_free(mg->tf), ns_free(mg->px), ns_free(mg->py);
  ns_free(mg->s1), ns_free(mg->s2);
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

static void level_dims(MGLevel *L) {
  L->nx = L->ax[0].n, L->ny = L->ax[1].n, L->nz = L->ax[2].n;
  L->n1[0] = L->nx + 1, L->n1[1] = L->ny + 1, L->n1[2] = L->nz + 1;
  L->nnode = (ptrdiff_t)L->n1[0] * L->n1[1] * L->n1[2];
  L->ns = ns_pad(L->nnode);
}

static int level_alloc(MGLevel *L) {
  const ptrdiff_t n3 = 3 * L->ns;
  double **v3[] = {&L->e, &L->b, &L->r, &L->v, &L->cx, &L->cr, &L->cp, &L->cq};
  int ok = 1;
  for (size_t i = 0; i < sizeof v3 / sizeof *v3; i++) ok &= !!(*v3[i] = ns_alloc_double(n3));
  ok &= !!(L->K = ns_alloc_double(L->nnode * MECH_STENCIL));
  ok &= !!(L->dinv = ns_alloc_double(9 * L->nnode));
  ok &= !!(L->mask = ns_alloc_bytes((size_t)L->ns));
  const ptrdiff_t fy1 = L->ax[1].nf + 1, fz1 = L->ax[2].nf + 1;
  ok &= !!(L->t1 = ns_alloc_double((ptrdiff_t)(L->nx + 1) * fy1 * fz1));
  ok &= !!(L->t2 = ns_alloc_double((ptrdiff_t)(L->nx + 1) * (L->ny + 1) * fz1));
  return ok ? NS_OK : NS_ERR_MEMORY;
}

static int build(MechState *st) {
  const Grid *g = st->g;
  struct MechMG *mg = calloc(1, sizeof *mg);
  if (!mg) return NS_ERR_MEMORY;
  st->mg = mg;
  mg->cheb_ratio = 30.0;
  mg->coarse_ratio = 3000.0;
  MGLevel *L0 = &mg->L[0];
  const int n0[3] = {g->nx, g->ny, g->nz};
  const double *x0[3] = {g->xn, g->yn, g->zn};
  for (int d = 0; d < 3; d++) {  /* level 0 axis: coordinates only */
    MGAxis *a = &L0->ax[d];
    a->n = n0[d];
    a->x = malloc(sizeof(double) * (n0[d] + 1));
    if (!a->x) return NS_ERR_MEMORY;
    memcpy(a->x, x0[d], sizeof(double) * (n0[d] + 1));
  }
  level_dims(L0);
  L0->ns = st->ns;
  L0->K = ns_alloc_double(L0->nnode * MECH_STENCIL);
  L0->dinv = ns_alloc_double(9 * L0->nnode);
  if (!L0->K || !L0->dinv) return NS_ERR_MEMORY;
  mg->nlev = 1;
  const int maxlev = st->p.mg_max_levels > 0 && st->p.mg_max_levels < MG_MAXLEV
                         ? st->p.mg_max_levels : MG_MAXLEV;
  ptrdiff_t s1n = 0, s2n = 0;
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
    level_dims(C);
    if (level_alloc(C) != NS_OK) return NS_ERR_MEMORY;
    mg->nlev++;
    /* Galerkin scratch: after the x pass (coarse x, fine y, z), after the y pass */
    s1n = fmax(s1n, (ptrdiff_t)C->n1[0] * F->n1[1] * F->n1[2]);
    s2n = fmax(s2n, (ptrdiff_t)C->n1[0] * C->n1[1] * F->n1[2]);
  }
  MGLevel *Lc = &mg->L[mg->nlev - 1];
  Lc->ndof = 3 * Lc->nnode;
  if (mg->nlev > 1 && Lc->ndof <= MG_DENSE_MAX && !(Lc->dense = ns_alloc_double(Lc->ndof * Lc->ndof)))
    return NS_ERR_MEMORY;
  mg->v0 = ns_alloc_double(3 * st->ns);
  mg->tf = ns_alloc_double(3 * st->ns);
  mg->px = ns_alloc_double(3 * st->ns);
  mg->py = ns_alloc_double(3 * st->ns);
  mg->s1 = ns_alloc_double(MECH_STENCIL * (s1n > 0 ? s1n : 1));
  mg->s2 = ns_alloc_double(MECH_STENCIL * (s2n > 0 ? s2n : 1));
  if (!mg->v0 || !mg->tf || !mg->px || !mg->py || !mg->s1 || !mg->s2) return NS_ERR_MEMORY;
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

static const uint8_t *level_mask(const MechState *st, const struct MechMG *mg, int l) {
  return l == 0 ? st->bc : mg->L[l].mask;
}

/* Largest eigenvalue of D^-1 K on level l by power iteration (Adams et al. 2003 estimate it the
 * same way for their Chebyshev smoother; a fixed bound was 2x off at nu = 0.3 and made the
 * smoother diverge): 15 steps from a fixed pseudo-random start, x 1.1 because the estimate
 * approaches from below and Chebyshev amplifies any mode above its interval. */
static double power_lmax(const MechState *st, struct MechMG *mg, int l) {
  MGLevel *L = &mg->L[l];
  const ptrdiff_t ns = L->ns, nn = L->nnode;
  const uint8_t *mask = level_mask(st, mg, l);
  double *x = mg->px, *y = mg->py, lam = 0.0;
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < nn; n++) {
      const unsigned h = (unsigned)(n * 2654435761u + (unsigned)c * 40503u);
      x[c * ns + n] = ((mask[n] >> c) & 1u) ? 0.0 : (double)(h % 2001u) / 1000.0 - 1.0;
    }
  for (int it = 0; it < 15; it++) {
    mech_mg_stencil_apply(L->n1, ns, L->K, x, y);
    double xx = 0.0, zz = 0.0;
    for (ptrdiff_t n = 0; n < nn; n++) {
      const double *d = L->dinv + 9 * n;
      const double r0 = y[n], r1 = y[ns + n], r2 = y[2 * ns + n];
      const double z[3] = {d[0] * r0 + d[1] * r1 + d[2] * r2, d[3] * r0 + d[4] * r1 + d[5] * r2,
                           d[6] * r0 + d[7] * r1 + d[8] * r2};
      for (int c = 0; c < 3; c++) {
        xx += x[c * ns + n] * x[c * ns + n];
        zz += z[c] * z[c];
        y[c * ns + n] = z[c];
      }
    }
    if (!(xx > 0) || !(zz > 0)) break;
    lam = sqrt(zz / xx);
    const double s = 1.0 / sqrt(zz);
    for (int c = 0; c < 3; c++)
      for (ptrdiff_t n = 0; n < nn; n++) x[c * ns + n] = y[c * ns + n] * s;
  }
  return lam > 0 ? 1.1 * lam : 1.0;
}

/* Dense LDL^T of the coarsest stencil (constrained components: unit rows), pivots below 1e-12
 * of the largest diagonal (a free mechanism of the coarse space) dropped, as in mech_cg.c. */
static void dense_factor(MGLevel *L, const uint8_t *mask) {
  const ptrdiff_t N = L->ndof, nn = L->nnode;
  double *A = L->dense;
  memset(A, 0, sizeof(double) * N * N);
  for (ptrdiff_t n = 0; n < nn; n++) {
    const int i = (int)(n % L->n1[0]), j = (int)((n / L->n1[0]) % L->n1[1]);
    const int k = (int)(n / ((ptrdiff_t)L->n1[0] * L->n1[1]));
    for (int o = 0; o < 27; o++) {
      const int dx = o % 3 - 1, dy = (o / 3) % 3 - 1, dz = o / 9 - 1;
      if (i + dx < 0 || i + dx >= L->n1[0] || j + dy < 0 || j + dy >= L->n1[1] || k + dz < 0 ||
          k + dz >= L->n1[2])
        continue;
      const ptrdiff_t m = n + dx + (ptrdiff_t)L->n1[0] * (dy + (ptrdiff_t)L->n1[1] * dz);
      for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) A[(a * nn + n) * N + b * nn + m] = L->K[n * MECH_STENCIL + 9 * o + 3 * a + b];
    }
    for (int a = 0; a < 3; a++)
      if ((mask[n] >> a) & 1u) A[(a * nn + n) * N + a * nn + n] = 1.0;
  }
  double dmax = 0.0;
  for (ptrdiff_t i = 0; i < N; i++) dmax = fmax(dmax, A[i * N + i]);
  for (ptrdiff_t j = 0; j < N; j++) {  /* column j: D_j on the diagonal, L below */
    double d = A[j * N + j];
    for (ptrdiff_t k = 0; k < j; k++) d -= A[j * N + k] * A[j * N + k] * A[k * N + k];
    const int keep = d > 1e-12 * dmax;
    A[j * N + j] = keep ? d : 0.0;
    for (ptrdiff_t i = j + 1; i < N; i++) {
      double v = A[i * N + j];
      for (ptrdiff_t k = 0; k < j; k++) v -= A[i * N + k] * A[j * N + k] * A[k * N + k];
      A[i * N + j] = keep ? v / d : 0.0;
    }
  }
}

/* e = K^+ b on the coarsest level (component-major vectors at stride ns). */
static void dense_solve(MGLevel *L, const uint8_t *mask) {
  const ptrdiff_t N = L->ndof, nn = L->nnode, ns = L->ns;
  const double *A = L->dense;
  double *y = L->r;  /* scratch: N <= 3 ns */
  for (int a = 0; a < 3; a++)
    for (ptrdiff_t n = 0; n < nn; n++) y[a * nn + n] = ((mask[n] >> a) & 1u) ? 0.0 : L->b[a * ns + n];
  for (ptrdiff_t i = 0; i < N; i++)
    for (ptrdiff_t k = 0; k < i; k++) y[i] -= A[i * N + k] * y[k];
  for (ptrdiff_t i = 0; i < N; i++) y[i] = A[i * N + i] > 0 ? y[i] / A[i * N + i] : 0.0;
  for (ptrdiff_t i = N - 1; i >= 0; i--)
    for (ptrdiff_t k = i + 1; k < N; k++) y[i] -= A[k * N + i] * y[k];
  for (int a = 0; a < 3; a++)
    for (ptrdiff_t n = 0; n < nn; n++) L->e[a * ns + n] = ((mask[n] >> a) & 1u) ? 0.0 : y[a * nn + n];
}

/* Per solve: the tangent at the start state assembled on the fine grid, its Galerkin products
 * down the hierarchy, the block diagonals, eigenvalue estimates and the coarsest factor. The
 * constraint bits are taken again (mech_constrain_node may have added some). */
static int setup(MechState *st, struct MechMG *mg) {
  const double t0 = now();
  MechHexArgs a;
  mech_hex_args(st, &a, 0);
  MGLevel *L0 = &mg->L[0];
  int rc = mech_hex8_stencil(&a, L0->K);
  if (rc != NS_OK) return rc;
  mech_mg_stencil_mask(L0->n1, st->bc, L0->K);
  mech_mg_block_dinv(L0->nnode, L0->K, st->bc, L0->dinv);
  L0->lmax = power_lmax(st, mg, 0);
  for (int l = 1; l < mg->nlev; l++) {
    MGLevel *F = &mg->L[l - 1], *C = &mg->L[l];
    const uint8_t *fm = level_mask(st, mg, l - 1);
    for (int k = 0; k <= C->nz; k++)
      for (int j = 0; j <= C->ny; j++)
        for (int i = 0; i <= C->nx; i++)
          C->mask[grid_node_index(C->nx, C->ny, i, j, k)] =
              fm[grid_node_index(F->nx, F->ny, C->ax[0].f[i], C->ax[1].f[j], C->ax[2].f[k])] & 7u;
    /* P^T K P one axis at a time: F->K -> (x) s1 -> (y) s2 -> (z) C->K, skipping copied axes */
    int n1[3] = {F->n1[0], F->n1[1], F->n1[2]};
    const double *in = F->K;
    double *buf[2] = {mg->s1, mg->s2};
    int nb = 0;
    for (int d = 0; d < 3; d++) {
      const MGAxis *X = &C->ax[d];
      if (X->n == X->nf) continue;
      int last = 1;
      for (int e = d + 1; e < 3; e++) last &= C->ax[e].n == C->ax[e].nf;
      double *out = last ? C->K : buf[nb++ & 1];
      mech_mg_galerkin_axis(d, n1, X->n + 1, X->pl, X->pw, X->rlo, X->rhi, in, out);
      n1[d] = X->n + 1;
      in = out;
    }
    mech_mg_stencil_mask(C->n1, C->mask, C->K);
    mech_mg_block_dinv(C->nnode, C->K, C->mask, C->dinv);
    C->lmax = power_lmax(st, mg, l);
    if (C->dense) dense_factor(C, C->mask);
  }
  mg->stats.t_setup += now() - t0;
  return NS_OK;
}

/* r_l at the current iterate: the module residual on level 0 (one fine force evaluation), the
 * linear residual b - K e on the coarse levels (constrained components zeroed on both). */
static int level_residual(MechState *st, struct MechMG *mg, int l, double lam) {
  if (l == 0) {
    mg->stats.fine_evals++;
    mg->stats.weighted_evals += 1.0;
    const double t0 = now();
    MechHexSums hs;
    int rc = mech_internal_residual(st, lam, 0, 0.0, &hs);
    mg->stats.t_smooth += now() - t0;
    return rc;
  }
  MGLevel *L = &mg->L[l];
  const double t0 = now();
  mech_mg_stencil_apply(L->n1, L->ns, L->K, L->e, L->r);
  for (int c = 0; c < 3; c++) {
    double *restrict r = L->r + c * L->ns;
    const double *restrict b = L->b + c * L->ns;
    for (ptrdiff_t n = 0; n < L->nnode; n++) r[n] = ((L->mask[n] >> c) & 1u) ? 0.0 : b[n] - r[n];
  }
  mg->stats.weighted_evals += (double)L->nnode / (double)st->nnode;
  mg->stats.t_smooth += now() - t0;
  return NS_OK;
}

/* n Chebyshev steps for D^-1 K on [lmax/ratio, lmax] (Saad, "Iterative methods", alg. 12.1;
 * Adams et al. 2003 for Chebyshev smoothing of elasticity) with the 3x3 block diagonal D; r
 * valid on entry if r_valid. On level 0 it is the relaxation sweep on the true residual. */
static int smooth(MechState *st, struct MechMG *mg, int l, double lam, int nsteps, int r_valid,
                  double ratio) {
  MGLevel *L = &mg->L[l];
  const double hi = L->lmax, lo = hi / ratio, theta = 0.5 * (hi + lo), delta = 0.5 * (hi - lo);
  const double sigma = theta / delta;
  double rho = 1.0 / sigma;
  int rc = NS_OK;
  for (int k = 0; k < nsteps; k++) {
    if (k > 0 || !r_valid) rc |= level_residual(st, mg, l, lam);
    double alpha, beta;
    if (k == 0) {
      alpha = 0.0, beta = 1.0 / theta;
    } else {
      const double rn = 1.0 / (2.0 * sigma - rho);
      alpha = rn * rho, beta = 2.0 * rn / delta;
      rho = rn;
    }
    const double t0 = now();
    if (l == 0) mech_mg_cheb_update(st->nnode, st->ns, L->dinv, st->bc, st->r, mg->v0, st->u, alpha, beta);
    else mech_mg_cheb_update(L->nnode, L->ns, L->dinv, L->mask, L->r, L->v, L->e, alpha, beta);
    mg->stats.t_smooth += now() - t0;
  }
  return rc;
}

/* One cycle of the linear problem K_l e = b_l from e = 0 (levels >= 1). */
static void coarse_cycle(MechState *st, struct MechMG *mg, int l) {
  MGLevel *L = &mg->L[l];
  const MechParams *p = &st->p;
  if (l == mg->nlev - 1) {
    if (L->dense) {
      dense_solve(L, L->mask);
    } else {
      memset(L->e, 0, sizeof(double) * 3 * L->ns);
      memcpy(L->r, L->b, sizeof(double) * 3 * L->ns);
      smooth(st, mg, l, 0.0, p->mg_coarse_iter, 1, mg->coarse_ratio);
    }
    return;
  }
  MGLevel *C = &mg->L[l + 1];
  memset(L->e, 0, sizeof(double) * 3 * L->ns);
  memcpy(L->r, L->b, sizeof(double) * 3 * L->ns);  /* residual of e = 0 (b is masked) */
  smooth(st, mg, l, 0.0, p->mg_pre, 1, mg->cheb_ratio);
  level_residual(st, mg, l, 0.0);
  double t0 = now();
  for (int c = 0; c < 3; c++) restrict1(L, C, L->r + c * L->ns, C->b + c * C->ns);
  mg->stats.t_transfer += now() - t0;
  coarse_cycle(st, mg, l + 1);
  t0 = now();
  for (int c = 0; c < 3; c++) {
    prolong1(L, C, C->e + c * C->ns, L->r);
    double *restrict e = L->e + c * L->ns;
    for (ptrdiff_t n = 0; n < L->nnode; n++)
      if (!((L->mask[n] >> c) & 1u)) e[n] += L->r[n];
  }
  mg->stats.t_transfer += now() - t0;
  smooth(st, mg, l, 0.0, p->mg_post, 0, mg->cheb_ratio);
}

static double dot_level(const MGLevel *L, const double *a, const double *b) {
  double s = 0.0;
  for (int c = 0; c < 3; c++)
    for (ptrdiff_t n = 0; n < L->nnode; n++)
      if (!((L->mask[n] >> c) & 1u)) s += a[c * L->ns + n] * b[c * L->ns + n];
  return s;
}

/* K_l e = b_l by conjugate gradients preconditioned with the cycle of levels >= l (symmetric:
 * equal Chebyshev polynomials before and after, exact coarsest solve), to a relative residual
 * tol or maxit iterations; e in L->e on return. A Krylov-accelerated coarse solve (Notay &
 * Vassilevski 2008, Numer. Linear Algebra Appl. 15:473, "K-cycle") because one plain cycle of
 * the coarse problem leaves its lowest (bending) modes, which are the ones the fine grid needs
 * from it: measured, the two-grid method with an exact coarse solve needs 15-16 cycles on
 * 4x4x16 and 8x8x32, a V-cycle 19 and 36. */
static void coarse_pcg(MechState *st, struct MechMG *mg, int l, double tol, int maxit) {
  MGLevel *L = &mg->L[l];
  const size_t n3 = sizeof(double) * 3 * L->ns;
  memcpy(L->cr, L->b, n3);
  memset(L->cx, 0, n3);
  const double bb = dot_level(L, L->cr, L->cr);
  double rz = 0.0;
  for (int it = 0; it < maxit && bb > 0; it++) {
    memcpy(L->b, L->cr, n3);
    coarse_cycle(st, mg, l);  /* z = L->e */
    const double rzn = dot_level(L, L->cr, L->e);
    const double beta = it > 0 && rz > 0 ? rzn / rz : 0.0;
    rz = rzn;
    for (size_t i = 0; i < 3 * (size_t)L->ns; i++) L->cp[i] = L->e[i] + beta * L->cp[i];
    mech_mg_stencil_apply(L->n1, L->ns, L->K, L->cp, L->cq);
    mg->stats.weighted_evals += (double)L->nnode / (double)st->nnode;
    const double pq = dot_level(L, L->cp, L->cq);
    if (!(pq > 0)) break;
    const double alpha = rz / pq;
    for (size_t i = 0; i < 3 * (size_t)L->ns; i++) {
      L->cx[i] += alpha * L->cp[i];
      L->cr[i] -= alpha * L->cq[i];
    }
    if (dot_level(L, L->cr, L->cr) <= tol * tol * bb) break;
  }
  memcpy(L->e, L->cx, n3);
  memcpy(L->b, L->cr, n3);  /* b is scratch from here on */
}

/* One FAS cycle on the fine grid; with the linear Galerkin coarse operator the coarse problem
 * b_H - K_H w = 0, b_H = K_H u_H + R r_h, is solved for the correction w - u_H directly. */
static int fine_cycle(MechState *st, struct MechMG *mg, double lam) {
  const MechParams *p = &st->p;
  MGLevel *F = &mg->L[0], *C = &mg->L[1];
  int rc = smooth(st, mg, 0, lam, p->mg_pre, 1, mg->cheb_ratio);
  rc |= level_residual(st, mg, 0, lam);
  double t0 = now();
  double *e = mg->tf;
  for (int c = 0; c < 3; c++) {  /* R of r with the support reactions zeroed */
    const double *restrict r = st->r + c * st->ns;
    for (ptrdiff_t n = 0; n < st->nnode; n++) e[n] = ((st->bc[n] >> c) & 1u) ? 0.0 : r[n];
    restrict1(F, C, e, C->b + c * C->ns);
  }
  mg->stats.t_transfer += now() - t0;
  /* level 1 to a relative residual 0.1 (0.01 and 0.001 gave the same cycle counts) */
  if (mg->nlev > 2) coarse_pcg(st, mg, 1, 0.1, 50);
  else coarse_cycle(st, mg, 1);  /* level 1 is the coarsest: exact */
  t0 = now();
  for (int c = 0; c < 3; c++) {
    prolong1(F, C, C->e + c * C->ns, e);
    double *restrict u = st->u + c * st->ns;
    for (ptrdiff_t n = 0; n < st->nnode; n++)
      if (!((st->bc[n] >> c) & 1u)) u[n] += e[n];
  }
  mg->stats.t_transfer += now() - t0;
  rc |= smooth(st, mg, 0, lam, p->mg_post, 0, mg->cheb_ratio);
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
  mg->stats.t_setup += now() - t0;
  const long ev0 = mg->stats.fine_evals;
  const ptrdiff_t ns = st->ns;
  double r0 = 0, res = INFINITY, best = INFINITY;
  const int maxcyc = st->p.qs_max_iter / (st->p.mg_pre + st->p.mg_post + 1) + 1;
  int rc = NS_OK;
  for (int cyc = 0;; cyc++) {
    if (rc == NS_OK) rc = level_residual(st, mg, 0, lam);  /* a failed cycle stays failed */
    const double fref = mech_internal_force_scale(st);
    const double rr = mech_internal_dot_free(st, st->r, st->r);
    if (cyc == 0) r0 = sqrt(rr);
    res = sqrt(rr) / fmax(fref, r0);
    best = fmin(best, res);
    if (rc != NS_OK || !isfinite(res) || res > 1e3 * best || cyc > maxcyc) {
      snprintf(st->errmsg, sizeof st->errmsg,
               "FAS multigrid %s (relative residual %.3g after %d V-cycles)",
               cyc > maxcyc ? "did not converge" : "diverged", res, cyc);
      (void)t_s;
      rc = NS_ERR_NUMERIC;
      break;
    }
    if (res <= st->p.qs_tol_force) break;
    if (cyc == 0 && (rc = setup(st, mg)) != NS_OK) continue;  /* only when there is work */
    if (mg->nlev < 2) rc = smooth(st, mg, 0, lam, st->p.mg_pre + st->p.mg_post, 1, mg->cheb_ratio);
    else rc = fine_cycle(st, mg, lam);
    mg->stats.vcycles++;
    ++*cycles;
  }
  (void)ns;
  st->last_residual = res;
  *iters = mg->stats.fine_evals - ev0;
  return rc;
}
