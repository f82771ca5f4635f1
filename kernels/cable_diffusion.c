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
#include <math.h>
#include <string.h>

#include "nervesim/kernels/cable_diffusion.h"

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
 * g_f (dV_f - alpha S), alpha = 1/(g_e + sum_f g_f): derivation in src/electric/cable.c. */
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

/* The arguments of one pass over every node. */
typedef struct {
  const CableOp *op;
  int mode;
  Coef c;
  const double *src, *in, *y0, *yj2, *my0in;
  double *halo, *my0out, *out;
} Pass;

/* Capture the block-edge neighbours of items [it0, it1) (in-place FE) before anyone writes. */
static void capture_halo(const Pass *P, int it0, int it1) {
  const CableOp *op = P->op;
  const int nb = nblocks(op), n = op->n;
  for (int it = it0; it < it1; it++) {
    const int f = it / nb, b = it % nb, k0 = b * CABLE_BLK;
    const int k1 = k0 + CABLE_BLK < n ? k0 + CABLE_BLK : n;
    const double *row = P->in + (ptrdiff_t)f * op->ld;
    P->halo[2 * it] = k0 > 0 ? row[k0 - 1] : op->v_bc;
    P->halo[2 * it + 1] = k1 < n ? row[k1] : op->v_bc;
  }
}

/* One work item (grounded: fibre x block; ephaptic: block across fibres); vl, J, S scratch. */
static ptrdiff_t item(const Pass *P, int it, double *restrict vl, double *restrict J,
                      double *restrict S) {
  const CableOp *op = P->op;
  const int nb = nblocks(op), eph = op->alpha != NULL, nf = op->nf, n = op->n;
  const int b = eph ? it : it % nb;
  const int k0 = b * CABLE_BLK, k1 = k0 + CABLE_BLK < n ? k0 + CABLE_BLK : n;
  const int flo = eph ? 0 : it / nb, fhi = eph ? nf : flo + 1;
  const double *halo = P->halo;
  ptrdiff_t bad = 0;
  if (eph) eph_face_sums(op, P->in, b, k0, k1, halo, vl, S);
  for (int f = flo; f < fhi; f++) {
    const double *hl = halo ? halo + 2 * ((ptrdiff_t)f * nb + b) : NULL;
    const ptrdiff_t r = (ptrdiff_t)f * op->ld + k0;
    load_row(op, P->in + (ptrdiff_t)f * op->ld, k0, k1, hl, vl);
    if (eph) eph_faces(op, f, k0, k1, vl, S, J);
    const Seg a = {P->c, k1 - k0, op->v_bc, vl, J, op->gf + (ptrdiff_t)f * op->ldf + k0,
                   op->invc + r, op->gd ? op->gd + r : NULL, P->src ? P->src + r : NULL,
                   P->y0 ? P->y0 + r : NULL, P->yj2 ? P->yj2 + r : NULL,
                   P->my0in ? P->my0in + r : NULL, P->my0out ? P->my0out + r : NULL,
                   P->out + r};
    bad += seg_dispatch(P->mode, eph, &a);
  }
  return bad;
}

/* One pass over every node: in (read, neighbours used), halo (FE in place) or NULL. Below
 * CABLE_PAR_MIN nodes no OpenMP region is entered at all (even an if(0) region costs a
 * team start-up in libgomp, ~2 us: it dominated the 4 x 80-node RKL2 stages). The serial
 * and the parallel path run the same items with the same arithmetic. */
static ptrdiff_t run(const Pass *P) {
  const CableOp *op = P->op;
  const int nb = nblocks(op), nf = op->nf;
  const int nitems = op->alpha ? nb : nf * nb;
  ptrdiff_t bad = 0;
  if ((ptrdiff_t)nf * op->n < CABLE_PAR_MIN) {
    double vl[CABLE_BLK + 2], J[CABLE_BLK + 1], S[CABLE_BLK + 1];
    if (P->halo) capture_halo(P, 0, nf * nb);
    for (int it = 0; it < nitems; it++) bad += item(P, it, vl, J, S);
    return bad;
  }
#pragma omp parallel default(none) shared(P, nb, nf, nitems) reduction(+ : bad)
  {
    double vl[CABLE_BLK + 2], J[CABLE_BLK + 1], S[CABLE_BLK + 1];
    if (P->halo) {
#pragma omp for schedule(static)
      for (int it = 0; it < nf * nb; it++) capture_halo(P, it, it + 1);
    } /* implicit barrier: every edge captured before any block is written */
#pragma omp for schedule(static)
    for (int it = 0; it < nitems; it++) bad += item(P, it, vl, J, S);
  }
  return bad;
}

ptrdiff_t cable_kernel_fe(const CableOp *op, const double *src, double dt, double *v,
                          double *halo) {
  const Pass P = {op, MODE_FE, {dt, 0.0, 0.0, 0.0}, src, v, NULL, NULL, NULL, halo, NULL, v};
  return run(&P);
}

ptrdiff_t cable_kernel_rkl2_first(const CableOp *op, const double *src, double mut1_dt,
                                  const double *y0, double *my0, double *y1) {
  const Pass P = {op, MODE_FIRST, {mut1_dt, 0.0, 0.0, 0.0}, src, y0, NULL, NULL, NULL, NULL,
                  my0, y1};
  return run(&P);
}

ptrdiff_t cable_kernel_rkl2_stage(const CableOp *op, const double *src, double mu, double nu,
                                  double mut_dt, double gt_dt, const double *yj1,
                                  const double *yj2, const double *y0, const double *my0,
                                  double *out) {
  const Pass P = {op, MODE_STAGE, {mut_dt, mu, nu, gt_dt}, src, yj1, y0, yj2, my0, NULL, NULL,
                  out};
  return run(&P);
}

/* One node: src = i_stim - sum j area; with g (the patches' dI/dV) also gs = sum g area.
 * ix (patch groups): patch p's j and g are entry of[p] of the group arrays; the products and
 * their order are those of the per-patch sum, so the result is the same to the bit. */
static inline __attribute__((always_inline)) void
gather_node(const int hg, const int ix, int n, ptrdiff_t ld, const ptrdiff_t *restrict slice_start,
            const int32_t *restrict of, const double *restrict area_cm2,
            const double *restrict j_uA_cm2, const double *restrict g_mS_cm2,
            const double *restrict i_stim, double *restrict src, double *restrict gs,
            ptrdiff_t i) {
  const ptrdiff_t o = (i / n) * ld + i % n;
  double s = i_stim ? i_stim[o] : 0.0, q = 0.0;
  for (ptrdiff_t p = slice_start[i]; p < slice_start[i + 1]; p++) {
    const ptrdiff_t r = ix ? of[p] : p;
    s -= j_uA_cm2[r] * area_cm2[p];
    if (hg) q += g_mS_cm2[r] * area_cm2[p];
  }
  src[o] = s;
  if (hg) gs[o] = q;
}

#define GATHER_ARGS hg, ix, n, ld, slice_start, of, area_cm2, j_uA_cm2, g_mS_cm2, i_stim, src, gs
static void gather(const int hg, const int ix, const CableOp *op, const ptrdiff_t *slice_start,
                   const int32_t *of, const double *area_cm2, const double *j_uA_cm2,
                   const double *g_mS_cm2, const double *i_stim, double *src, double *gs) {
  const int n = op->n;
  const ptrdiff_t nn = (ptrdiff_t)op->nf * n, ld = op->ld;
  /* One node per iteration, its patches summed in patch order: deterministic. Serial below
   * CABLE_PAR_MIN without entering an OpenMP region (see run()). */
  if (nn < CABLE_PAR_MIN) {
    for (ptrdiff_t i = 0; i < nn; i++) gather_node(GATHER_ARGS, i);
    return;
  }
#pragma omp parallel for default(none) schedule(static) \
    shared(hg, ix, n, nn, ld, slice_start, of, area_cm2, j_uA_cm2, g_mS_cm2, i_stim, src, gs)
  for (ptrdiff_t i = 0; i < nn; i++) gather_node(GATHER_ARGS, i);
}

/* The four variants, each with constant flags so that its loop has no branch on them. */
void cable_kernel_gather(const CableOp *op, const ptrdiff_t *slice_start,
                         const double *area_cm2, const double *j_uA_cm2,
                         const double *i_stim, double *src) {
  gather(0, 0, op, slice_start, NULL, area_cm2, j_uA_cm2, NULL, i_stim, src, NULL);
}

void cable_kernel_gather_lin(const CableOp *op, const ptrdiff_t *slice_start,
                             const double *area_cm2, const double *j_uA_cm2,
                             const double *g_mS_cm2, const double *i_stim, double *src,
                             double *g_node_mS) {
  gather(1, 0, op, slice_start, NULL, area_cm2, j_uA_cm2, g_mS_cm2, i_stim, src, g_node_mS);
}

void cable_kernel_gather_grouped(const CableOp *op, const ptrdiff_t *slice_start,
                                 const int32_t *of, const double *area_cm2,
                                 const double *j_uA_cm2, const double *i_stim, double *src) {
  gather(0, 1, op, slice_start, of, area_cm2, j_uA_cm2, NULL, i_stim, src, NULL);
}

void cable_kernel_gather_lin_grouped(const CableOp *op, const ptrdiff_t *slice_start,
                                     const int32_t *of, const double *area_cm2,
                                     const double *j_uA_cm2, const double *g_mS_cm2,
                                     const double *i_stim, double *src, double *g_node_mS) {
  gather(1, 1, op, slice_start, of, area_cm2, j_uA_cm2, g_mS_cm2, i_stim, src, g_node_mS);
}

/* ---- implicit theta-method (backward Euler theta = 1, Crank-Nicolson theta = 1/2) -------
 * Delta form: with M(V) = C^-1 r(V), r = axial inflow - gd (V - v_bc) + src the explicit
 * right-hand side (uA) and A the conductance matrix (L + diag gd, symmetric positive
 * definite), V1 = V0 + dt ((1 - theta) M(V0) + theta M(V1)) is
 *   (C / (theta dt) + A) dV = r(V0) / theta,   V1 = V0 + dV,
 * a symmetric positive definite system; a uniform state at v_bc gives r = 0 and dV = 0
 * exactly. Linearised membrane current (cable_kernel_theta_lin): src holds -I^n at the step
 * start and the current at the new potential is I^n + G (V - V0), G = sum over the node's
 * patches of dI/dV x area (mS, >= 0); theta-weighted, the G dV term moves to the left:
 *   (C / (theta dt) + A + diag G) dV = r(V0) / theta,
 * i.e. G joins the diagonal only (r(V0) already has -I^n; the -G V0 of the non-delta form
 * cancels against +G V0). Grounded ECM: one tridiagonal (Thomas) solve per fibre, no pivoting needed (A
 * strictly diagonally dominant: pivots > g_right, multipliers in (0, 1)). Ephaptic: the
 * face operator K = diag(g) - alpha g g^T couples the fibres, so the system is block
 * tridiagonal with nf x nf blocks, solved by block Thomas with a dense Cholesky factor of
 * each pivot block (the Schur complements P_k = A_kk - K_k P_{k-1}^-1 K_k are dense, so
 * the diag + rank-1 structure of K helps only in the products K x, used below).
 * The factorisation is fused with the forward sweep and redone on every call from the
 * current invc (the time loop rescales invc in place for voltage-dependent capacitance):
 * O(n) per fibre grounded, O(n nf^3) ephaptic. Fixed operation order, no allocation. */

enum { TH_GRP = 4 }; /* fibres interleaved in one Thomas sweep: independent division chains */

/* Pivot diagonal d = C/(theta dt) + g_l + g_r + gd and right-hand side r(V0)/theta of one
 * node (r as the explicit kernels: inflow, then - gd (V - v_bc), then + src). */
static inline __attribute__((always_inline)) void
th_node(const int hgd, const int hsrc, const int hgm, double vm, double vk, double vp,
        double gl, double gr, double ic, double gdk, double sk, double gmk, double tdt,
        double rth, double vbc, double *d, double *rhs) {
  double r = gr * (vp - vk) - gl * (vk - vm), dd = 1.0 / (tdt * ic) + gl + gr;
  if (hgd) { r -= gdk * (vk - vbc); dd += gdk; }
  if (hgm) dd += gmk; /* linearised membrane current: diagonal only (delta form) */
  if (hsrc) r += sk;
  *d = dd;
  *rhs = r * rth;
}

/* Vectorisable pre-pass of one fibre: d into e[], r/theta into y[] (ends peeled). */
static inline __attribute__((always_inline)) void
th_prep(const int hgd, const int hsrc, const int hgm, int n, const double *restrict v,
        const double *restrict g, const double *restrict ic, const double *restrict gd,
        const double *restrict s, const double *restrict gm, double tdt, double rth,
        double vbc, double *restrict e, double *restrict y) {
#define TH_NODE(k, vm, vp)                                                                   \
  th_node(hgd, hsrc, hgm, vm, v[k], vp, g[k], g[(k) + 1], ic[k], hgd ? gd[k] : 0.0,         \
          hsrc ? s[k] : 0.0, hgm ? gm[k] : 0.0, tdt, rth, vbc, &e[k], &y[k])
  TH_NODE(0, vbc, n > 1 ? v[1] : vbc);
  NS_PRAGMA_SIMD
  for (int k = 1; k < n - 1; k++) TH_NODE(k, v[k - 1], v[k + 1]);
  if (n > 1) TH_NODE(n - 1, v[n - 2], vbc);
#undef TH_NODE
}

/* Thomas on fibres f0 .. f0+G-1 (G <= TH_GRP): a vectorised pre-pass per fibre, then the
 * sequential elimination (one division per node on the chain) interleaved along k so that
 * the G division chains overlap, then back substitution. Per fibre the arithmetic is exactly
 * that of a lone sweep: results do not depend on the grouping or the thread count. */
static inline __attribute__((always_inline)) ptrdiff_t
thomas_group(const int G, const CableOp *op, const double *src, const double *gmem,
             double dt, double theta, int f0, double *v, double *ws) {
  const int n = op->n;
  const ptrdiff_t ld = op->ld, ldf = op->ldf, nfl = (ptrdiff_t)op->nf * ld;
  const double vbc = op->v_bc, tdt = theta * dt, rth = 1.0 / theta;
  const double *g[TH_GRP];
  double *vv[TH_GRP], *e[TH_GRP], *y[TH_GRP], ep[TH_GRP], yp[TH_GRP];
  for (int j = 0; j < G; j++) {
    const ptrdiff_t r = (ptrdiff_t)(f0 + j) * ld;
    const double *ic = op->invc + r, *gd = op->gd ? op->gd + r : NULL, *s = src ? src + r : NULL;
    const double *gm = gmem ? gmem + r : NULL;
    g[j] = op->gf + (ptrdiff_t)(f0 + j) * ldf;
    vv[j] = v + r; e[j] = ws + r; y[j] = ws + nfl + r;
    ep[j] = yp[j] = 0.0;
#define TH_PREP(A, B, C) th_prep(A, B, C, n, vv[j], g[j], ic, gd, s, gm, tdt, rth, vbc, e[j], y[j])
    switch ((gm != NULL) * 4 + (gd != NULL) * 2 + (s != NULL)) {
      case 0: TH_PREP(0, 0, 0); break;
      case 1: TH_PREP(0, 1, 0); break;
      case 2: TH_PREP(1, 0, 0); break;
      case 3: TH_PREP(1, 1, 0); break;
      case 4: TH_PREP(0, 0, 1); break;
      case 5: TH_PREP(0, 1, 1); break;
      case 6: TH_PREP(1, 0, 1); break;
      default: TH_PREP(1, 1, 1); break;
    }
#undef TH_PREP
  }
  for (int k = 0; k < n; k++)
    for (int j = 0; j < G; j++) {
      const double gl = g[j][k];
      const double ip = 1.0 / (e[j][k] - gl * ep[j]); /* k = 0: ep = 0 (no left unknown) */
      ep[j] = g[j][k + 1] * ip;
      yp[j] = (y[j][k] + gl * yp[j]) * ip;
      e[j][k] = ep[j]; y[j][k] = yp[j];
    }
  ptrdiff_t bad = 0;
  double dv[TH_GRP];
  for (int j = 0; j < G; j++) dv[j] = 0.0;
  for (int k = n - 1; k >= 0; k--) /* interleaved too: G multiply-add chains overlap */
    for (int j = 0; j < G; j++) {
      dv[j] = y[j][k] + e[j][k] * dv[j]; /* k = n-1: e * 0 = 0 */
      const double x = vv[j][k] + dv[j];
      vv[j][k] = x;
      bad += (x - x != 0.0);
    }
  return bad;
}

static ptrdiff_t thomas_fibres(const CableOp *op, const double *src, const double *gmem,
                               double dt, double theta, int f0, int f1, double *v, double *ws) {
  ptrdiff_t bad = 0;
  for (int f = f0; f < f1; f += TH_GRP) {
    switch (f1 - f < TH_GRP ? f1 - f : TH_GRP) {
      case 1: bad += thomas_group(1, op, src, gmem, dt, theta, f, v, ws); break;
      case 2: bad += thomas_group(2, op, src, gmem, dt, theta, f, v, ws); break;
      case 3: bad += thomas_group(3, op, src, gmem, dt, theta, f, v, ws); break;
      default: bad += thomas_group(4, op, src, gmem, dt, theta, f, v, ws); break;
    }
  }
  return bad;
}

/* In-place Cholesky P = L L^T of an m x m SPD matrix (row-major, lower triangle used);
 * id = 1 / diag(L). */
static inline __attribute__((always_inline)) void chol(const int m, double *restrict P,
                                                        double *restrict id) {
  for (int j = 0; j < m; j++) {
    double d = P[j * m + j];
    for (int l = 0; l < j; l++) d -= P[j * m + l] * P[j * m + l];
    d = sqrt(d);
    P[j * m + j] = d;
    id[j] = 1.0 / d;
    for (int i = j + 1; i < m; i++) {
      double x = P[i * m + j];
      for (int l = 0; l < j; l++) x -= P[i * m + l] * P[j * m + l];
      P[i * m + j] = x * id[j];
    }
  }
}

/* x := (L L^T)^-1 x for one vector with stride sx. */
static inline __attribute__((always_inline)) void chol_solve(const int m,
                                                              const double *restrict L,
                                                              const double *restrict id,
                                                              double *restrict x, int sx) {
  for (int i = 0; i < m; i++) {
    double t = x[i * sx];
    for (int l = 0; l < i; l++) t -= L[i * m + l] * x[l * sx];
    x[i * sx] = t * id[i];
  }
  for (int i = m - 1; i >= 0; i--) {
    double t = x[i * sx];
    for (int l = i + 1; l < m; l++) t -= L[l * m + i] * x[l * sx];
    x[i * sx] = t * id[i];
  }
}

/* Ephaptic block Thomas (serial: the recursion runs along z across all fibres), m = nf,
 * specialised at compile time for small m. ws layout: E (n blocks m x m, E_k =
 * P_k^-1 K_{k+1}), Y (n x m: y_k, then dV_k), P (m x m), then 7 m scratch. Forward, node k
 * (faces k left, k+1 right; alpha = 0 at the end faces, so K_0, K_n are diagonal):
 *   P_k = diag(C/(theta dt) + gd) + K_k + K_{k+1} - K_k E_{k-1}
 *   y_k = P_k^-1 (r_k/theta + K_k y_{k-1}),   E_k = P_k^-1 K_{k+1}
 * with K X = g o X - alpha g (g^T X) (diag + rank 1); back: dV_k = y_k + E_k dV_{k+1}. */
static inline __attribute__((always_inline)) ptrdiff_t
block_thomas_m(const int m, const CableOp *op, const double *src, const double *gmem,
               double dt, double theta, double *v, double *restrict ws) {
  const int n = op->n;
  const ptrdiff_t ld = op->ld, ldf = op->ldf, mm = (ptrdiff_t)m * m;
  const double vbc = op->v_bc, tdt = theta * dt, rth = 1.0 / theta;
  const double *restrict al = op->alpha, *restrict gf = op->gf, *restrict ic = op->invc;
  const double *restrict gd = op->gd;
  double *restrict E = ws, *restrict Y = E + n * mm, *restrict P = Y + (ptrdiff_t)n * m;
  double *restrict gl = P + mm, *restrict gr = gl + m, *restrict vk = gr + m;
  double *restrict vn = vk + m, *restrict Jl = vn + m, *restrict w = Jl + m, *restrict id = w + m;
  for (int f = 0; f < m; f++) {
    gl[f] = gf[(ptrdiff_t)f * ldf];
    vk[f] = v[(ptrdiff_t)f * ld];
    Jl[f] = gl[f] * (vk[f] - vbc); /* face 0: J = g (V_0 - v_bc) - 0 */
  }
  for (int k = 0; k < n; k++) {
    const double aq = al[k + 1], ak = al[k];
    double Sq = 0.0;
    for (int f = 0; f < m; f++) {
      gr[f] = gf[(ptrdiff_t)f * ldf + k + 1];
      vn[f] = k + 1 < n ? v[(ptrdiff_t)f * ld + k + 1] : vbc;
      Sq += gr[f] * (vn[f] - vk[f]);
    }
    double *restrict y = Y + (ptrdiff_t)k * m;
    for (int f = 0; f < m; f++) { /* r(V0) as the explicit kernels, then / theta */
      const ptrdiff_t o = (ptrdiff_t)f * ld + k;
      const double Jr = gr[f] * ((vn[f] - vk[f]) - aq * Sq);
      double r = Jr - Jl[f];
      if (gd) r -= gd[o] * (vk[f] - vbc);
      if (src) r += src[o];
      y[f] = r * rth;
      Jl[f] = Jr;
    }
    for (int i = 0; i < m; i++) {
      const ptrdiff_t o = (ptrdiff_t)i * ld + k;
      for (int j = 0; j <= i; j++) P[i * m + j] = -(ak * gl[i] * gl[j]) - aq * gr[i] * gr[j];
      /* + 0.0 leaves the sum's bits unchanged: the plain path is the same arithmetic */
      P[i * m + i] += 1.0 / (tdt * ic[o]) + gl[i] + gr[i] + (gd ? gd[o] : 0.0) +
                      (gmem ? gmem[o] : 0.0);
    }
    if (k > 0) { /* - K_k E_{k-1} (symmetric: lower triangle), + K_k y_{k-1} */
      const double *restrict Ep = E + (ptrdiff_t)(k - 1) * mm, *restrict yp = y - m;
      double sy = 0.0;
      for (int j = 0; j < m; j++) {
        double t = 0.0;
        for (int l = 0; l < m; l++) t += gl[l] * Ep[l * m + j];
        w[j] = t;
        sy += gl[j] * yp[j];
      }
      for (int i = 0; i < m; i++) {
        for (int j = 0; j <= i; j++) P[i * m + j] -= gl[i] * (Ep[i * m + j] - ak * w[j]);
        y[i] += gl[i] * (yp[i] - ak * sy);
      }
    }
    chol(m, P, id);
    chol_solve(m, P, id, y, 1);
    if (k + 1 < n) {
      double *restrict Ek = E + (ptrdiff_t)k * mm;
      for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) Ek[i * m + j] = (i == j ? gr[i] : 0.0) - aq * gr[i] * gr[j];
      for (int j = 0; j < m; j++) chol_solve(m, P, id, Ek + j, m);
    }
    for (int f = 0; f < m; f++) { gl[f] = gr[f]; vk[f] = vn[f]; }
  }
  ptrdiff_t bad = 0;
  for (int k = n - 1; k >= 0; k--) {
    double *restrict y = Y + (ptrdiff_t)k * m;
    if (k + 1 < n) {
      const double *restrict Ek = E + (ptrdiff_t)k * mm, *restrict yn = y + m;
      for (int i = 0; i < m; i++) {
        double t = y[i];
        for (int j = 0; j < m; j++) t += Ek[i * m + j] * yn[j];
        y[i] = t;
      }
    }
    for (int f = 0; f < m; f++) {
      const double x = v[(ptrdiff_t)f * ld + k] + y[f];
      v[(ptrdiff_t)f * ld + k] = x;
      bad += (x - x != 0.0);
    }
  }
  return bad;
}

static ptrdiff_t block_thomas(const CableOp *op, const double *src, const double *gmem,
                              double dt, double theta, double *v, double *ws) {
  switch (op->nf) { /* same arithmetic for every m, unrolled for the usual bundle sizes */
    case 1: return block_thomas_m(1, op, src, gmem, dt, theta, v, ws);
    case 2: return block_thomas_m(2, op, src, gmem, dt, theta, v, ws);
    case 3: return block_thomas_m(3, op, src, gmem, dt, theta, v, ws);
    case 4: return block_thomas_m(4, op, src, gmem, dt, theta, v, ws);
    case 7: return block_thomas_m(7, op, src, gmem, dt, theta, v, ws);
    default: return block_thomas_m(op->nf, op, src, gmem, dt, theta, v, ws);
  }
}

ptrdiff_t cable_theta_ws_len(const CableOp *op) {
  const ptrdiff_t m = op->nf, n = op->n;
  if (!op->alpha) return 2 * m * op->ld;
  return n * m * m + n * m + m * m + 7 * m;
}

ptrdiff_t cable_kernel_theta_lin(const CableOp *op, const double *src, const double *gmem,
                                 double dt, double theta, double *v, double *ws) {
  if (op->alpha) return block_thomas(op, src, gmem, dt, theta, v, ws);
  const int nf = op->nf;
  if ((ptrdiff_t)nf * op->n < CABLE_PAR_MIN || nf < 2)
    return thomas_fibres(op, src, gmem, dt, theta, 0, nf, v, ws);
  ptrdiff_t bad = 0;
  /* one contiguous block of fibres per item; per fibre the sweep is grouping-independent */
#pragma omp parallel for default(none) schedule(static) \
    shared(op, src, gmem, dt, theta, v, ws, nf) reduction(+ : bad)
  for (int f = 0; f < nf; f += 2)
    bad += thomas_fibres(op, src, gmem, dt, theta, f, f + 2 < nf ? f + 2 : nf, v, ws);
  return bad;
}

ptrdiff_t cable_kernel_theta(const CableOp *op, const double *src, double dt, double theta,
                             double *v, double *ws) {
  return cable_kernel_theta_lin(op, src, NULL, dt, theta, v, ws);
}

/* ---- TR-BDF2 second stage -----------------------------------------------------------------
 * With M(V) = r(V) - G (V - V0) affine (r: diffusion + src, G the linearised membrane
 * current about the step start V0), BDF2 through V0, Vg = V(t + gamma dt), V1 reads
 *   C (V1 - B) / (w dt) = M(V1),  w = (1 - gamma)/(2 - gamma),
 *   B = (Vg - (1 - gamma)^2 V0) / (gamma (2 - gamma)).
 * Written as a backward-Euler delta step from Vg (V1 = Vg + dV, theta = 1, step w dt):
 *   (C/(w dt) + A + G) dV = r(Vg) - G (Vg - V0) - C (Vg - B) / (w dt),
 * and Vg - B = (1 - gamma)^2/(gamma (2 - gamma)) (V0 - Vg), so the extra source is
 * ((1 - gamma)/(gamma dt) C - G)(Vg - V0). For gamma = 2 - sqrt 2, w dt = gamma dt / 2: the
 * pivots of both stages are equal. Pointwise, one pass. */
void cable_kernel_trbdf2_src(const CableOp *op, const double *src, const double *gmem,
                             double gamma, double dt, const double *v0, const double *vg,
                             double *out) {
  const ptrdiff_t ld = op->ld, nn = (ptrdiff_t)op->nf * ld;
  const double a = (1.0 - gamma) / (gamma * dt);
  for (ptrdiff_t r = 0; r < nn; r += ld) {
    const double *restrict ic = op->invc + r, *restrict x0 = v0 + r, *restrict xg = vg + r;
    const double *restrict s = src ? src + r : NULL, *restrict g = gmem ? gmem + r : NULL;
    double *restrict o = out + r;
    NS_PRAGMA_SIMD
    for (int k = 0; k < op->n; k++)
      o[k] = (s ? s[k] : 0.0) + (a / ic[k] - (g ? g[k] : 0.0)) * (xg[k] - x0[k]);
  }
}
