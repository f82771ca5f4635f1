/* FAS multigrid (qs_fas.c): the hierarchy (coarsening, axes, levels) and, per solve, the
 * operators: the fine tangent stencil, its Galerkin products, block diagonals, eigenvalue
 * estimates and the dense coarsest factor. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "qs_fas.h"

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

void mech_fas_free(MechState *st) {
  struct MechMG *mg = st->fas;
  if (!mg) return;
  for (int l = 0; l < mg->nlev; l++) level_free(&mg->L[l]);
  ns_free(mg->v0), ns_free(mg->tf), ns_free(mg->px), ns_free(mg->py);
  ns_free(mg->s1), ns_free(mg->s2);
  free(mg);
  st->fas = NULL;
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

int mech_fas_build(MechState *st) {
  const Grid *g = st->g;
  struct MechMG *mg = calloc(1, sizeof *mg);
  if (!mg) return NS_ERR_MEMORY;
  st->fas = mg;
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

/* Largest eigenvalue of D^-1 K on level l by power iteration (Adams et al. 2003 estimate it the
 * same way for their Chebyshev smoother; a fixed bound was 2x off at nu = 0.3 and made the
 * smoother diverge): 15 steps from a fixed pseudo-random start, x 1.1 because the estimate
 * approaches from below and Chebyshev amplifies any mode above its interval. */
static double power_lmax(const MechState *st, struct MechMG *mg, int l) {
  MGLevel *L = &mg->L[l];
  const ptrdiff_t ns = L->ns, nn = L->nnode;
  const uint8_t *mask = mech_fas_mask(st, mg, l);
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

/* Per solve: the tangent at the start state assembled on the fine grid, its Galerkin products
 * down the hierarchy, the block diagonals, eigenvalue estimates and the coarsest factor. The
 * constraint bits are taken again (mech_constrain_node may have added some). */
int mech_fas_setup(MechState *st, struct MechMG *mg) {
  const double t0 = mech_fas_now();
  MechHexArgs a;
  mech_hex_args(st, &a, 0);
  MGLevel *L0 = &mg->L[0];
  int rc = mech_hex8_stencil(&a, L0->K);
  if (rc != NS_OK) return rc;
  mech_mg_stencil_mask(L0->n1, st->fld.bc, L0->K);
  mech_mg_block_dinv(L0->nnode, L0->K, st->fld.bc, L0->dinv);
  L0->lmax = power_lmax(st, mg, 0);
  for (int l = 1; l < mg->nlev; l++) {
    MGLevel *F = &mg->L[l - 1], *C = &mg->L[l];
    const uint8_t *fm = mech_fas_mask(st, mg, l - 1);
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
  mg->stats.t_setup += mech_fas_now() - t0;
  return NS_OK;
}
