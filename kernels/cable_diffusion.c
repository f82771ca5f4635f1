/* Cable diffusion kernels: forward Euler, RKL2 stages, the ephaptic (N+1) variant, and the
 * patch-current gather. Pure functions over the arrays of a CableOp (include/nervesim/cable.h):
 * no allocation, no I/O, no globals; each returns the number of non-finite values written.
 *
 * Work is cut into blocks of CABLE_BLK nodes. A grounded-ECM item is (fibre, block); an
 * ephaptic item is a block across all fibres (the fibres couple within a face). Every output
 * value is computed by exactly one thread with a fixed operation order, so results are
 * bit-identical for any thread count. A block first copies its nodes plus one neighbour on
 * each side into a local row vl[] (the end neighbour is v_bc, used only through the end-face
 * conductance), so the stencil loops have no branches. */
#include <string.h>

#include "nervesim/cable.h"

#define CABLE_BLK 2048 /* nodes per block: long runs per stream; buffers fit L1/L2 */
#define CABLE_PAR_MIN 8192 /* nodes: below this one thread is faster than waking the team */

enum { MODE_FE = 0, MODE_FIRST = 1, MODE_STAGE = 2 };

typedef struct {
  double dt;                /* FE: dt; FIRST: mut1*dt; STAGE: mut*dt */
  double mu, nu, gdt;       /* STAGE only */
} Coef;

static inline int nblocks(const CableOp *op) { return (op->n + CABLE_BLK - 1) / CABLE_BLK; }

ptrdiff_t cable_halo_len(const CableOp *op) { return 2 * (ptrdiff_t)op->nf * nblocks(op); }

/* vl[0..m+1] = y[k0-1 .. k1] of one row; outside the cable v_bc; at block edges from halo
 * (in-place explicit step: the neighbour block may already be overwritten) when given. */
static inline void load_row(const CableOp *op, const double *restrict yrow, int k0, int k1,
                            const double *restrict hl, double *restrict vl) {
  const int m = k1 - k0;
  vl[0] = k0 > 0 ? (hl ? hl[0] : yrow[k0 - 1]) : op->v_bc;
  memcpy(vl + 1, yrow + k0, (size_t)m * sizeof(double));
  vl[m + 1] = k1 < op->n ? (hl ? hl[1] : yrow[k1]) : op->v_bc;
}

/* Ephaptic face sums S[q] = sum_f g_f (V_f,right - V_f,left) over faces k0 .. k1 of a block.
 * With the shared extracellular line the axial current of fibre f through a face is
 * g_f (dV_f - alpha S), alpha = 1/(g_e + sum_f g_f): derivation in src/cable.c. */
static void eph_face_sums(const CableOp *op, const double *restrict y, int b, int k0, int k1,
                          const double *restrict halo, double *restrict vl,
                          double *restrict S) {
  const int m = k1 - k0, nb = nblocks(op);
  for (int q = 0; q <= m; q++) S[q] = 0.0;
  for (int f = 0; f < op->nf; f++) {
    const double *hl = halo ? halo + 2 * ((ptrdiff_t)f * nb + b) : NULL;
    load_row(op, y + (ptrdiff_t)f * op->ld, k0, k1, hl, vl);
    const double *restrict g = op->gf + (ptrdiff_t)f * op->ldf + k0;
    NS_PRAGMA_SIMD
    for (int q = 0; q <= m; q++) S[q] += g[q] * (vl[q + 1] - vl[q]);
  }
}

/* One row segment, fused in a single loop so that every stream advances together (long
 * sequential runs for the prefetchers): m = C^-1 (axial inflow - gd (V - v_bc) + src), then
 * the mode's combination. Specialised at compile time on (mode, ephaptic, gd?, src?). */
typedef struct {
  Coef c;
  int m;
  double vbc;
  const double *vl, *J, *g, *ic, *gd, *s, *y0, *yj2, *w0;
  double *wout, *out;
} Seg;

static inline __attribute__((always_inline)) ptrdiff_t seg(const int mode, const int eph,
                                                            const int hgd, const int hsrc,
                                                            const Seg *a) {
  const double *restrict vl = a->vl, *restrict J = a->J, *restrict g = a->g;
  const double *restrict ic = a->ic, *restrict gd = a->gd, *restrict s = a->s;
  const double *restrict w0 = a->w0;
  const double *y0 = a->y0, *yj2 = a->yj2; /* may alias out: read at t, then out[t] written */
  double *restrict wout = a->wout, *out = a->out;
  const Coef c = a->c;
  const double vbc = a->vbc;
  ptrdiff_t bad = 0;
  NS_PRAGMA(omp simd reduction(+ : bad))
  for (int t = 0; t < a->m; t++) {
    /* inflow = right face - left face, face current g (V_right - V_left) [- g alpha S] */
    double mo = eph ? J[t + 1] - J[t]
                    : g[t + 1] * (vl[t + 2] - vl[t + 1]) - g[t] * (vl[t + 1] - vl[t]);
    if (hgd) mo -= gd[t] * (vl[t + 1] - vbc);
    if (hsrc) mo += s[t];
    mo *= ic[t];
    double x;
    if (mode == MODE_STAGE) /* increments about Y0: a uniform state stays bit-exact */
      x = y0[t] + (c.mu * (vl[t + 1] - y0[t]) + c.nu * (yj2[t] - y0[t]) + c.dt * mo +
                   c.gdt * w0[t]);
    else
      x = vl[t + 1] + c.dt * mo;
    if (mode == MODE_FIRST) wout[t] = mo;
    out[t] = x;
    bad += (x - x != 0.0);
  }
  return bad;
}

#define SEG4(M, E)                                 \
  case M * 8 + E * 4 + 0: return seg(M, E, 0, 0, a); \
  case M * 8 + E * 4 + 1: return seg(M, E, 0, 1, a); \
  case M * 8 + E * 4 + 2: return seg(M, E, 1, 0, a); \
  case M * 8 + E * 4 + 3: return seg(M, E, 1, 1, a);

static ptrdiff_t seg_dispatch(int mode, int eph, const Seg *a) {
  switch (mode * 8 + eph * 4 + (a->gd != NULL) * 2 + (a->s != NULL)) {
    SEG4(MODE_FE, 0) SEG4(MODE_FE, 1) SEG4(MODE_FIRST, 0) SEG4(MODE_FIRST, 1)
    SEG4(MODE_STAGE, 0) SEG4(MODE_STAGE, 1)
    default: return 0;
  }
}

/* Ephaptic face currents J[q] = g_f (dV_f - alpha S) over the faces k0..k1 of a block. */
static void eph_faces(const CableOp *op, int f, int k0, int k1, const double *restrict vl,
                      const double *restrict S, double *restrict J) {
  const double *restrict g = op->gf + (ptrdiff_t)f * op->ldf + k0;
  const double *restrict al = op->alpha + k0;
  NS_PRAGMA_SIMD
  for (int q = 0; q <= k1 - k0; q++) J[q] = g[q] * ((vl[q + 1] - vl[q]) - al[q] * S[q]);
}

/* One pass over every node: in (read, neighbours used), halo (FE in place) or NULL. */
static ptrdiff_t run(const CableOp *op, int mode, Coef c, const double *src, const double *in,
                     double *halo, const double *y0, const double *yj2, const double *my0in,
                     double *my0out, double *out) {
  const int nb = nblocks(op), eph = op->alpha != NULL, nf = op->nf, n = op->n;
  const int nitems = eph ? nb : nf * nb;
  const ptrdiff_t ld = op->ld;
  const int par = (ptrdiff_t)nf * n >= CABLE_PAR_MIN;
  ptrdiff_t bad = 0;
#pragma omp parallel default(none) if (par) \
    shared(op, mode, c, src, in, halo, y0, yj2, my0in, my0out, out, nb, eph, nf, n, nitems, ld) \
    reduction(+ : bad)
  {
    double vl[CABLE_BLK + 2], J[CABLE_BLK + 1], S[CABLE_BLK + 1];
    if (halo) { /* capture block-edge neighbours before anyone writes */
#pragma omp for schedule(static)
      for (int it = 0; it < nf * nb; it++) {
        const int f = it / nb, b = it % nb, k0 = b * CABLE_BLK;
        const int k1 = k0 + CABLE_BLK < n ? k0 + CABLE_BLK : n;
        const double *row = in + (ptrdiff_t)f * ld;
        halo[2 * it] = k0 > 0 ? row[k0 - 1] : op->v_bc;
        halo[2 * it + 1] = k1 < n ? row[k1] : op->v_bc;
      }
    }
#pragma omp for schedule(static)
    for (int it = 0; it < nitems; it++) {
      const int b = eph ? it : it % nb;
      const int k0 = b * CABLE_BLK, k1 = k0 + CABLE_BLK < n ? k0 + CABLE_BLK : n;
      const int flo = eph ? 0 : it / nb, fhi = eph ? nf : flo + 1;
      if (eph) eph_face_sums(op, in, b, k0, k1, halo, vl, S);
      for (int f = flo; f < fhi; f++) {
        const double *hl = halo ? halo + 2 * ((ptrdiff_t)f * nb + b) : NULL;
        const ptrdiff_t r = (ptrdiff_t)f * ld + k0;
        load_row(op, in + (ptrdiff_t)f * ld, k0, k1, hl, vl);
        if (eph) eph_faces(op, f, k0, k1, vl, S, J);
        const Seg a = {c, k1 - k0, op->v_bc, vl, J, op->gf + (ptrdiff_t)f * op->ldf + k0,
                       op->invc + r, op->gd ? op->gd + r : NULL, src ? src + r : NULL,
                       y0 ? y0 + r : NULL, yj2 ? yj2 + r : NULL, my0in ? my0in + r : NULL,
                       my0out ? my0out + r : NULL, out + r};
        bad += seg_dispatch(mode, eph, &a);
      }
    }
  }
  return bad;
}

ptrdiff_t cable_kernel_fe(const CableOp *op, const double *src, double dt, double *v,
                          double *halo) {
  const Coef c = {dt, 0.0, 0.0, 0.0};
  return run(op, MODE_FE, c, src, v, halo, NULL, NULL, NULL, NULL, v);
}

ptrdiff_t cable_kernel_rkl2_first(const CableOp *op, const double *src, double mut1_dt,
                                  const double *y0, double *my0, double *y1) {
  const Coef c = {mut1_dt, 0.0, 0.0, 0.0};
  return run(op, MODE_FIRST, c, src, y0, NULL, NULL, NULL, NULL, my0, y1);
}

ptrdiff_t cable_kernel_rkl2_stage(const CableOp *op, const double *src, double mu, double nu,
                                  double mut_dt, double gt_dt, const double *yj1,
                                  const double *yj2, const double *y0, const double *my0,
                                  double *out) {
  const Coef c = {mut_dt, mu, nu, gt_dt};
  return run(op, MODE_STAGE, c, src, yj1, NULL, y0, yj2, my0, NULL, out);
}

void cable_kernel_gather(const CableOp *op, const ptrdiff_t *slice_start,
                         const double *area_cm2, const double *j_uA_cm2,
                         const double *i_stim, double *src) {
  const int n = op->n;
  const ptrdiff_t nn = (ptrdiff_t)op->nf * n, ld = op->ld;
  const int par = nn >= CABLE_PAR_MIN;
  /* One node per iteration, its patches summed in patch order: deterministic. */
#pragma omp parallel for default(none) if (par) schedule(static) \
    shared(n, nn, ld, slice_start, area_cm2, j_uA_cm2, i_stim, src)
  for (ptrdiff_t i = 0; i < nn; i++) {
    const ptrdiff_t o = (i / n) * ld + i % n;
    double s = i_stim ? i_stim[o] : 0.0;
    for (ptrdiff_t p = slice_start[i]; p < slice_start[i + 1]; p++) s -= j_uA_cm2[p] * area_cm2[p];
    src[o] = s;
  }
}
