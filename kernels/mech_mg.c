/* Grid-transfer kernels of the mechanics multigrid (src/mech_mg.c), one axis at a time.
 *
 * The prolongation P is trilinear interpolation in physical coordinates, i.e. the tensor product
 * of three 1-D linear interpolations; the restriction is its transpose (full weighting,
 * Trottenberg, Oosterlee & Schueller 2001, "Multigrid", sec. 2.3), so the coarse problem sees
 * the work-conjugate forces of the fine one. Both are applied as three separable 1-D passes over
 * node arrays viewed as [outer][axis][inner] (x fastest): 3 x (2 or 3) flops per node and pass
 * instead of 27 for the direct 3-D stencil, and each pass is a gather (every output is one fixed-
 * order sum), so no colouring or atomics are needed and results are bit-identical for any thread
 * count.
 *
 * 1-D operator of an axis with nf fine and nc coarse nodes: fine node i lies between coarse
 * nodes pl[i] and pl[i] + 1 with weight pw[i] on the right one (pw = 0 at a coarse node; an axis
 * that is not coarsened has pl[i] = i, pw = 0). Coarse node I gathers the fine nodes
 * rlo[I] <= i < rhi[I]. */
#include <stddef.h>

#include "nervesim/mech.h"

void mech_mg_prolong_axis(ptrdiff_t nouter, int nf, int nc, ptrdiff_t ninner,
                          const int *restrict pl, const double *restrict pw,
                          const double *restrict in, double *restrict out) {
  const ptrdiff_t total = nouter * nf;
#pragma omp parallel for default(none) schedule(static) if (total * ninner >= 32768) \
    shared(pl, pw, in, out) firstprivate(total, nf, nc, ninner)
  for (ptrdiff_t oi = 0; oi < total; oi++) {
    const ptrdiff_t o = oi / nf;
    const int i = (int)(oi - o * nf), I = pl[i];
    const double t = pw[i];
    const double *restrict a = in + (o * nc + I) * ninner;
    const double *restrict b = t != 0.0 ? a + ninner : a;  /* I + 1 exists whenever t != 0 */
    double *restrict y = out + oi * ninner;
    NS_PRAGMA_SIMD
    for (ptrdiff_t q = 0; q < ninner; q++) y[q] = (1.0 - t) * a[q] + t * b[q];
  }
}

void mech_mg_restrict_axis(ptrdiff_t nouter, int nf, int nc, ptrdiff_t ninner,
                           const int *restrict pl, const double *restrict pw,
                           const int *restrict rlo, const int *restrict rhi,
                           const double *restrict in, double *restrict out) {
  const ptrdiff_t total = nouter * nc;
#pragma omp parallel for default(none) schedule(static) if (total * ninner >= 32768) \
    shared(pl, pw, rlo, rhi, in, out) firstprivate(total, nf, nc, ninner)
  for (ptrdiff_t oI = 0; oI < total; oI++) {
    const ptrdiff_t o = oI / nc;
    const int I = (int)(oI - o * nc);
    double *restrict y = out + oI * ninner;
    for (ptrdiff_t q = 0; q < ninner; q++) y[q] = 0.0;
    for (int i = rlo[I]; i < rhi[I]; i++) {
      const double w = pl[i] == I ? 1.0 - pw[i] : (pl[i] + 1 == I ? pw[i] : 0.0);
      const double *restrict x = in + (o * nf + i) * ninner;
      NS_PRAGMA_SIMD
      for (ptrdiff_t q = 0; q < ninner; q++) y[q] += w * x[q];
    }
  }
}

/* Injection: coarse node (I, J, K) takes fine node (fx[I], fy[J], fz[K]) (every coarse node is a
 * fine node: coarse cells are unions of 1..3 fine cells along each axis). */
void mech_mg_inject(int cnx1, int cny1, int cnz1, int fnx1, int fny1, const int *restrict fx,
                    const int *restrict fy, const int *restrict fz, const double *restrict in,
                    double *restrict out) {
  const ptrdiff_t rows = (ptrdiff_t)cny1 * cnz1;
#pragma omp parallel for default(none) schedule(static) if (rows * cnx1 >= 32768) \
    shared(fx, fy, fz, in, out) firstprivate(rows, cnx1, cny1, fnx1, fny1)
  for (ptrdiff_t jk = 0; jk < rows; jk++) {
    const int K = (int)(jk / cny1), J = (int)(jk - (ptrdiff_t)K * cny1);
    const double *restrict x = in + ((ptrdiff_t)fz[K] * fny1 + fy[J]) * fnx1;
    double *restrict y = out + jk * cnx1;
    for (int I = 0; I < cnx1; I++) y[I] = x[fx[I]];
  }
}
