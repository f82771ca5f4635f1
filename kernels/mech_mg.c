/* Grid-transfer kernels of the mechanics multigrid (src/mech/qs_fas.c, qs_fas_setup.c), one axis at a time.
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

#include "nervesim/kernels/mech_mg.h"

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

/* ---- assembled coarse operators (27-point stencils of 3x3 blocks, node-major) -------------
 * Galerkin coarsening K_H = P^T K_h P (Trottenberg et al. 2001, sec. 7.7; Wienands & Joppich
 * 2005 for the stencil form), with the tensor-product P applied one axis at a time: for linear
 * interpolation a 27-point operator stays 27-point under each 1-D coarsening, and each pass is
 * a gather (one output entry = one fixed-order sum). */
static inline double p_weight(const int *pl, const double *pw, int i, int I) {
  return pl[i] == I ? 1.0 - pw[i] : (pl[i] + 1 == I ? pw[i] : 0.0);
}

void mech_mg_galerkin_axis(int d, const int n1[3], int nc, const int *restrict pl,
                           const double *restrict pw, const int *restrict rlo,
                           const int *restrict rhi, const double *restrict Kin,
                           double *restrict Kout) {
  int m1[3] = {n1[0], n1[1], n1[2]};
  m1[d] = nc;
  const ptrdiff_t nout = (ptrdiff_t)m1[0] * m1[1] * m1[2];
  const ptrdiff_t sin[3] = {1, n1[0], (ptrdiff_t)n1[0] * n1[1]};
  const int od[3] = {1, 3, 9};
#pragma omp parallel for default(none) schedule(static) if (nout >= 4096) \
    shared(pl, pw, rlo, rhi, Kin, Kout, m1, n1, sin, od) firstprivate(d, nc, nout)
  for (ptrdiff_t q = 0; q < nout; q++) {
    int c[3];
    c[0] = (int)(q % m1[0]);
    c[1] = (int)((q / m1[0]) % m1[1]);
    c[2] = (int)(q / ((ptrdiff_t)m1[0] * m1[1]));
    const int I = c[d];
    double *restrict out = Kout + q * MECH_STENCIL;
    for (int k = 0; k < MECH_STENCIL; k++) out[k] = 0.0;
    ptrdiff_t base = 0;  /* input node with axis d at 0 */
    for (int e = 0; e < 3; e++)
      if (e != d) base += c[e] * sin[e];
    for (int o = 0; o < 27; o++) {
      const int D = (o / od[d]) % 3 - 1, J = I + D;
      if (J < 0 || J >= nc) continue;
      const int o0 = o - (D + 1) * od[d];  /* o with the axis-d offset removed */
      double *restrict blk = out + 9 * o;
      for (int i = rlo[I]; i < rhi[I]; i++) {
        const double wi = p_weight(pl, pw, i, I);
        if (wi == 0.0) continue;
        const double *restrict row = Kin + (base + i * sin[d]) * MECH_STENCIL;
        for (int dl = -1; dl <= 1; dl++) {
          const int j = i + dl;
          if (j < 0 || j >= n1[d]) continue;
          const double w = wi * p_weight(pl, pw, j, J);
          if (w == 0.0) continue;
          const double *restrict src = row + 9 * (o0 + (dl + 1) * od[d]);
          for (int k = 0; k < 9; k++) blk[k] += w * src[k];
        }
      }
    }
  }
}

void mech_mg_stencil_apply(const int n1[3], ptrdiff_t ns, const double *restrict K,
                           const double *restrict x, double *restrict y) {
  const int nx1 = n1[0], ny1 = n1[1], nz1 = n1[2];
  const ptrdiff_t nn = (ptrdiff_t)nx1 * ny1 * nz1;
#pragma omp parallel for default(none) schedule(static) if (nn >= 8192) \
    shared(K, x, y) firstprivate(nx1, ny1, nz1, nn, ns)
  for (ptrdiff_t n = 0; n < nn; n++) {
    const int i = (int)(n % nx1), j = (int)((n / nx1) % ny1), k = (int)(n / ((ptrdiff_t)nx1 * ny1));
    const double *restrict row = K + n * MECH_STENCIL;
    double s0 = 0, s1 = 0, s2 = 0;
    for (int dz = -1; dz <= 1; dz++) {
      if (k + dz < 0 || k + dz >= nz1) continue;
      for (int dy = -1; dy <= 1; dy++) {
        if (j + dy < 0 || j + dy >= ny1) continue;
        for (int dx = -1; dx <= 1; dx++) {
          if (i + dx < 0 || i + dx >= nx1) continue;
          const ptrdiff_t m = n + dx + (ptrdiff_t)nx1 * (dy + (ptrdiff_t)ny1 * dz);
          const double *b = row + 9 * ((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1));
          const double x0 = x[m], x1 = x[ns + m], x2 = x[2 * ns + m];
          s0 += b[0] * x0 + b[1] * x1 + b[2] * x2;
          s1 += b[3] * x0 + b[4] * x1 + b[5] * x2;
          s2 += b[6] * x0 + b[7] * x1 + b[8] * x2;
        }
      }
    }
    y[n] = s0, y[ns + n] = s1, y[2 * ns + n] = s2;
  }
}

void mech_mg_stencil_mask(const int n1[3], const uint8_t *restrict mask, double *restrict K) {
  const int nx1 = n1[0], ny1 = n1[1], nz1 = n1[2];
  const ptrdiff_t nn = (ptrdiff_t)nx1 * ny1 * nz1;
  for (ptrdiff_t n = 0; n < nn; n++) {
    const int i = (int)(n % nx1), j = (int)((n / nx1) % ny1), k = (int)(n / ((ptrdiff_t)nx1 * ny1));
    double *restrict row = K + n * MECH_STENCIL;
    for (int o = 0; o < 27; o++) {
      const int dx = o % 3 - 1, dy = (o / 3) % 3 - 1, dz = o / 9 - 1;
      double *restrict b = row + 9 * o;
      if (i + dx < 0 || i + dx >= nx1 || j + dy < 0 || j + dy >= ny1 || k + dz < 0 || k + dz >= nz1) {
        for (int q = 0; q < 9; q++) b[q] = 0.0;
        continue;
      }
      const unsigned mr = mask[n], mc = mask[n + dx + (ptrdiff_t)nx1 * (dy + (ptrdiff_t)ny1 * dz)];
      for (int a = 0; a < 3; a++)
        for (int c = 0; c < 3; c++)
          if (((mr >> a) & 1u) || ((mc >> c) & 1u)) b[3 * a + c] = 0.0;
    }
  }
}

void mech_mg_block_dinv(ptrdiff_t n, const double *restrict K, const uint8_t *restrict mask,
                        double *restrict dinv) {
  for (ptrdiff_t q = 0; q < n; q++) {
    const double *b = K + q * MECH_STENCIL + 9 * 13;
    double A[9];
    for (int k = 0; k < 9; k++) A[k] = b[k];
    for (int a = 0; a < 3; a++)  /* constrained component: decouple with a unit pivot */
      if ((mask[q] >> a) & 1u) {
        for (int c = 0; c < 3; c++) A[3 * a + c] = A[3 * c + a] = 0.0;
        A[4 * a] = 1.0;
      }
    double C[9];
    C[0] = A[4] * A[8] - A[5] * A[7], C[1] = A[2] * A[7] - A[1] * A[8], C[2] = A[1] * A[5] - A[2] * A[4];
    C[3] = A[5] * A[6] - A[3] * A[8], C[4] = A[0] * A[8] - A[2] * A[6], C[5] = A[2] * A[3] - A[0] * A[5];
    C[6] = A[3] * A[7] - A[4] * A[6], C[7] = A[1] * A[6] - A[0] * A[7], C[8] = A[0] * A[4] - A[1] * A[3];
    const double det = A[0] * C[0] + A[1] * C[3] + A[2] * C[6];
    double *d = dinv + 9 * q;
    if (det > 1e-300 && A[0] > 0 && A[4] > 0 && A[8] > 0) {
      for (int k = 0; k < 9; k++) d[k] = C[k] / det;
    } else {  /* not positive definite (a node of no cell's stiffness): point Jacobi */
      for (int k = 0; k < 9; k++) d[k] = 0.0;
      for (int a = 0; a < 3; a++) d[4 * a] = A[4 * a] > 0 ? 1.0 / A[4 * a] : 0.0;
    }
    for (int a = 0; a < 3; a++)
      if ((mask[q] >> a) & 1u)
        for (int c = 0; c < 3; c++) d[3 * a + c] = d[3 * c + a] = 0.0;
  }
}

void mech_mg_cheb_update(ptrdiff_t n, ptrdiff_t ns, const double *restrict dinv,
                         const uint8_t *restrict mask, const double *restrict r,
                         double *restrict v, double *restrict u, double alpha, double beta) {
#pragma omp parallel for default(none) schedule(static) if (n >= 8192) \
    shared(dinv, mask, r, v, u) firstprivate(n, ns, alpha, beta)
  for (ptrdiff_t q = 0; q < n; q++) {
    const double *d = dinv + 9 * q;
    const double r0 = r[q], r1 = r[ns + q], r2 = r[2 * ns + q];
    const double z[3] = {d[0] * r0 + d[1] * r1 + d[2] * r2, d[3] * r0 + d[4] * r1 + d[5] * r2,
                         d[6] * r0 + d[7] * r1 + d[8] * r2};
    for (int c = 0; c < 3; c++) {
      const ptrdiff_t i = c * ns + q;
      const double vn = ((mask[q] >> c) & 1u) ? 0.0 : alpha * v[i] + beta * z[c];
      v[i] = vn;
      u[i] += vn;
    }
  }
}
