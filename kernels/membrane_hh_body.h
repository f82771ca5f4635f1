/* Private: the one source of the membrane math, included by kernels/membrane_hh.c (strict
 * IEEE) and kernels/membrane_hh_fast.c (fast-math, libmvec exp) with MHH_SUFFIX set.
 * HH rates: docs/model.md (c) [C ModelDB 144481 CLSRanvier.f]; strain law (d1) [C ModelDB 168861];
 * CLS (c) [C ModelDB 144481]. Units: mV, ms, mS/cm^2, uA/cm^2. */
#ifndef MHH_SUFFIX
#error "define MHH_SUFFIX before including membrane_hh_body.h"
#endif

#include <float.h>
#include <math.h>

#include "nervesim/kernels/membrane_hh.h"

#define MHH_CAT2(a, b) a##b
#define MHH_CAT(a, b) MHH_CAT2(a, b)
#define MHH(name) MHH_CAT(name, MHH_SUFFIX)

#define MHH_INLINE static inline __attribute__((always_inline))
#define MHH_E_HALF 1.6487212707001281468 /* e^(1/2) */
#define MHH_E_5_2 12.182493960703473438  /* e^(5/2) */

/* Loop-invariant scalars, copied out of MembraneParams so the loop reads no struct. */
typedef struct {
  double phi, ENa0, EK0, EL, LS, inv_emax, nexp, kfac;
  double plfac, tgfac; /* 0 or 1: plastic strain in the law; trauma conductance change */
} MhhConst;

/* alpha = num/den for x/(1 - e^-x), given e = e^-x, without 0/0. Near x = 0 the Bernoulli
 * series 1 + x/2 + sum B_2k x^2k/(2k)! (radius 2 pi) with den = 1; else (x, 1 - e).
 * wide: |x| < 1/2, series through x^16 (first omitted term < 3e-20), for callers whose e
 * carries a few ulp (1 - e >= 0.39 amplifies them at most 1.6x); narrow: |x| < 0.2, through
 * x^10 (omitted < 3e-18), for e straight from exp (amplified <= 4.5x at the switch, ~2 ulp).
 * Both branches are computed (SIMD select); the unused one may be 0/0, never divided. */
MHH_INLINE void mhh_xdiv(double x, double e, const int wide, double *num, double *den) {
  double z = x * x;
  double p = wide ? -3617.0 / 10670622842880000.0 : 0.0;
  p = wide ? p * z + 1.0 / 74724249600.0 : 0.0;
  p = wide ? p * z - 691.0 / 1307674368000.0 : 0.0;
  p = p * z + 1.0 / 47900160.0;
  p = p * z - 1.0 / 1209600.0;
  p = p * z + 1.0 / 30240.0;
  p = p * z - 1.0 / 720.0;
  p = p * z + 1.0 / 12.0;
  int small = fabs(x) < (wide ? 0.5 : 0.2);
  *num = small ? 1.0 + 0.5 * x + z * p : x;
  *den = small ? 1.0 : 1.0 - e;
}

/* Exponentials of the m/h set at V, with y = V + 65: w = e^-y/20 (alpha_h), e^-y/18
 * (beta_m), and e^-(V+40)/10 = w^2 e^(5/2) for alpha_m and beta_h (no third exp). */
MHH_INLINE void mhh_exps_mh(double V, double *w, double *ebm, double *em) {
  double y = V + 65.0;
  *w = exp(y * (-1.0 / 20.0));
  *ebm = exp(y * (-1.0 / 18.0));
  *em = *w * *w * MHH_E_5_2;
}

/* The six HH rates (1/ms at 6.3 C) from the same pieces the gate updates use. */
MHH_INLINE MembraneRates mhh_rates(double V) {
  double w, ebm, em, num, den, nn, dn;
  mhh_exps_mh(V, &w, &ebm, &em);
  mhh_xdiv((V + 40.0) * 0.1, em, 1, &num, &den);
  mhh_xdiv((V + 55.0) * 0.1, exp((V + 55.0) * -0.1), 0, &nn, &dn);
  MembraneRates r = {num / den, 4.0 * ebm, 0.07 * w, 1.0 / (1.0 + em * MHH_E_HALF),
                     0.1 * nn / dn, 0.125 * exp((V + 65.0) * (-1.0 / 80.0))};
  return r;
}

/* Per gate: steady state xinf = a/(a+b) and rate sum s = a+b (1/ms at 6.3 C); a and b are
 * kept over common denominators so that both gates share one division. */
MHH_INLINE void mhh_gate_mh(double V, double *minf, double *ms, double *hinf, double *hs) {
  double w, ebm, em, num, den;
  mhh_exps_mh(V, &w, &ebm, &em);
  mhh_xdiv((V + 40.0) * 0.1, em, 1, &num, &den); /* alpha_m = num/den */
  double T = num + 4.0 * ebm * den;               /* (am + bm) den */
  /* beta_h = 1/B, B = 1 + e^-(V+35)/10 = 1 + e^-(V+40)/10 e^(1/2) */
  double B = 1.0 + em * MHH_E_HALF;
  double N = 0.07 * w * B; /* alpha_h B */
  double Dn = N + 1.0;     /* (ah + bh) B */
  /* one division (the products stay far from overflow for |V| < ~1000 mV) */
  double Td = T * den, DB = Dn * B, r = 1.0 / (Td * DB);
  double rm = DB * r, rh = Td * r; /* 1/(T den), 1/(Dn B) */
  *minf = num * den * rm;          /* num / T */
  *ms = T * T * rm;                /* T / den */
  *hinf = N * B * rh;              /* N / Dn */
  *hs = Dn * Dn * rh;              /* Dn / B */
}
MHH_INLINE void mhh_gate_n(double V, double *ninf, double *ns) {
  double num, den;
  mhh_xdiv((V + 55.0) * 0.1, exp((V + 55.0) * -0.1), 0, &num, &den); /* alpha_n = .1 num/den */
  double bn = 0.125 * exp((V + 65.0) * (-1.0 / 80.0));                /* beta_n */
  double a = 0.1 * num;
  double T = a + bn * den;
  double r = 1.0 / (T * den);
  *ninf = a * den * r;
  *ns = T * T * r;
}

/* Gate update at frozen V over dt (phi applied to the rate sum). RL: exact exponential. */
MHH_INLINE double mhh_update(int fe, double x, double xinf, double s, double phidt) {
  if (fe) return x + phidt * s * (xinf - x); /* = x + dt phi (a(1-x) - b x) */
  return xinf + (x - xinf) * exp(-phidt * s);
}

MHH_INLINE double mhh_min(double a, double b) { return a < b ? a : b; }
MHH_INLINE double mhh_max(double a, double b) { return a > b ? a : b; }

/* One patch. cls (CLS on), sq (exponent == 2), fe (Euler), hg (G wanted) are compile-time
 * constants at every call, so each instantiated loop is branch-free. */
MHH_INLINE int mhh_patch(const int cls, const int sq, const int fe, const int hg, MhhConst c,
                         double phidt,
                         double V, double *m, double *h, double *nk, double *mls, double *hls,
                         double gNa, double gK, double gL, double ac, double eps, double epl,
                         double *I, double *G) {
  /* strain law (d1): eps = max(eps, plfac eps_pl, 0); same as membrane_strain_law() */
  double e = membrane_law_strain(eps, c.plfac * epl);
  double rr = e * c.inv_emax;
  double d = sq ? rr * rr : pow(rr, c.nexp);
  d = rr >= 1.0 ? 1.0 : d;
  double ENa = c.ENa0 * (1.0 - d), EK = c.EK0 * (1.0 - d);
  double Vna = V + d * c.ENa0;       /* Na gates at V + LS_Na */
  double Vk = V + c.kfac * d * c.EK0; /* K gates at V + LS_K (flag) */

  double minf, msum, hinf, hsum, ninf, nsum;
  mhh_gate_mh(Vna, &minf, &msum, &hinf, &hsum);
  mhh_gate_n(Vk, &ninf, &nsum);
  double mn = mhh_update(fe, *m, minf, msum, phidt);
  double hn = mhh_update(fe, *h, hinf, hsum, phidt);
  double nn = mhh_update(fe, *nk, ninf, nsum, phidt);
  *m = mn, *h = hn, *nk = nn;
  double P = mn * mn * mn * hn;
  double lo = mhh_min(mhh_min(mn, hn), nn), hi = mhh_max(mhh_max(mn, hn), nn);
  double gna = gNa * P;
  if (cls) { /* coupled left shift (Boucher 2012): fraction ac at V + LS_Na + LS */
    mhh_gate_mh(Vna + c.LS, &minf, &msum, &hinf, &hsum);
    double ml = mhh_update(fe, *mls, minf, msum, phidt);
    double hl = mhh_update(fe, *hls, hinf, hsum, phidt);
    *mls = ml, *hls = hl;
    lo = mhh_min(lo, mhh_min(ml, hl)), hi = mhh_max(hi, mhh_max(ml, hl));
    /* P + ac (gf Pls - P): exactly P when ac = 0 or when the shifted gates equal the intact
     * ones and gf = 1; gf = 1 - d scales the traumatised channels' conductance (exactly 1
     * when tgfac = 0) */
    const double gf = 1.0 - c.tgfac * d;
    gna = gNa * (P + ac * (gf * (ml * ml * ml * hl) - P));
  }
  double n2 = nn * nn;
  double gk = gK * (n2 * n2);
  if (cls) gk *= 1.0 - ac * (c.tgfac * d); /* traumatised K channels: g_K (1 - d) */
  double cur = gna * (V - ENa) + gk * (V - EK) + gL * (V - c.EL);
  *I = cur;
  if (hg) *G = gna + gk + gL;
  /* a NaN gate or input makes cur NaN (0 * NaN is NaN), so min/max need not see NaNs */
  return !(lo >= 0.0) | !(hi <= 1.0) | !(fabs(cur) <= DBL_MAX) | (epl != epl);
}

static MhhConst MHH(mhh_const)(const MembraneParams *p) {
  MhhConst c = {p->phi_T,     p->E_Na0_mV,       p->E_K0_mV,  p->E_L_mV, p->LS_mV,
                1.0 / p->eps_max, p->strain_exp, p->k_shift ? 1.0 : 0.0,
                p->law_plastic ? 1.0 : 0.0, p->trauma_g ? 1.0 : 0.0};
  return c;
}

/* The loop, instantiated per constant (cls, sq, fe). Serial below 2048 patches (the
 * single-patch integrator calls it with n = 1). Static schedule: fixed partition. */
/* (one string literal: _Pragma does not concatenate) */
#ifndef MHH_BLOCK
#define MHH_OMP _Pragma("omp parallel for simd default(none) schedule(static) reduction(+ : bad) if (n >= 2048) firstprivate(c, phidt, n) shared(V_mV, m, h, nk, m_ls, h_ls, gNa, gK, gL, ac, eps, eps_pl, I_uA_cm2, G_mS_cm2)")
#define MHH_LOOP(CLS, SQ, FE, HG)                                                            \
  {                                                                                          \
    MHH_OMP                                                                                  \
    for (ptrdiff_t i = 0; i < n; ++i)                                                        \
      bad += mhh_patch(CLS, SQ, FE, HG, c, phidt, V_mV[i], &m[i], &h[i], &nk[i],             \
                       CLS ? &m_ls[i] : NULL, CLS ? &h_ls[i] : NULL, gNa[i], gK[i], gL[i],   \
                       CLS ? ac[i] : 0.0, eps[i], eps_pl[i], &I_uA_cm2[i],                  \
                       HG ? &G_mS_cm2[i] : NULL);                                            \
  }
#else
/* Blocked (the fast twin): every patch goes through one compiled block of MHH_BLOCK lanes, the
 * remainder too (padded with a quiet patch), so a patch's result does not depend on its place
 * in the array, on n or on the thread count. The plain `parallel for simd` loop gave the vector
 * body (libmvec exp) to most patches but scalar exp to each chunk's remainder, and ran scalar
 * altogether below the OpenMP threshold (5x slower there): equal inputs gave results differing
 * in the last bits, which patch groups (src/electric/elec_groups.c) cannot have. */
typedef int (*MhhBlockFn)(MhhConst, double, ptrdiff_t, const double *restrict, double *restrict,
                          double *restrict, double *restrict, double *restrict, double *restrict,
                          const double *restrict, const double *restrict,
                          const double *restrict, const double *restrict,
                          const double *restrict, const double *restrict, double *restrict,
                          double *restrict);
#define MHH_BLOCK_FN(CLS, SQ, FE, HG)                                                        \
  static __attribute__((noinline)) int mhh_block_##CLS##SQ##FE##HG(                          \
      MhhConst c, double phidt, ptrdiff_t nb, const double *restrict V_mV, double *restrict m, \
      double *restrict h, double *restrict nk, double *restrict m_ls, double *restrict h_ls, \
      const double *restrict gNa, const double *restrict gK, const double *restrict gL,     \
      const double *restrict ac, const double *restrict eps, const double *restrict eps_pl, \
      double *restrict I_uA_cm2, double *restrict G_mS_cm2) {                               \
    int bad = 0;                                                                             \
    for (ptrdiff_t b = 0; b < nb; ++b) {                                                     \
      const ptrdiff_t o = b * MHH_BLOCK;                                                     \
      _Pragma("omp simd reduction(+ : bad)")                                                 \
      for (int l = 0; l < MHH_BLOCK; ++l)                                                    \
        bad += mhh_patch(CLS, SQ, FE, HG, c, phidt, V_mV[o + l], &m[o + l], &h[o + l],       \
                         &nk[o + l], CLS ? &m_ls[o + l] : NULL, CLS ? &h_ls[o + l] : NULL,   \
                         gNa[o + l], gK[o + l], gL[o + l], CLS ? ac[o + l] : 0.0,            \
                         eps[o + l], eps_pl[o + l], &I_uA_cm2[o + l],                        \
                         HG ? &G_mS_cm2[o + l] : NULL);                                      \
    }                                                                                        \
    return bad;                                                                              \
  }
#define MHH_BLOCK_FN2(CLS, SQ, FE) MHH_BLOCK_FN(CLS, SQ, FE, 0) MHH_BLOCK_FN(CLS, SQ, FE, 1)
#define MHH_BLOCK_FN3(CLS, SQ) MHH_BLOCK_FN2(CLS, SQ, 0) MHH_BLOCK_FN2(CLS, SQ, 1)
MHH_BLOCK_FN3(0, 0)
MHH_BLOCK_FN3(0, 1)
MHH_BLOCK_FN3(1, 0)
MHH_BLOCK_FN3(1, 1)

/* The last r < MHH_BLOCK patches through the same block: copied in, padded with a resting,
 * passive patch (gates 1/2, no conductance: never a fault), copied out. */
static int mhh_tail(MhhBlockFn fn, int cls, int hg, MhhConst c, double phidt, ptrdiff_t r,
                    const double *V_mV, double *m, double *h, double *nk, double *m_ls,
                    double *h_ls, const double *gNa, const double *gK, const double *gL,
                    const double *ac, const double *eps, const double *eps_pl, double *I,
                    double *G) {
  enum { B = MHH_BLOCK };
  double v[B], xm[B], xh[B], xn[B], xml[B], xhl[B], gn[B], gk[B], gl[B], xa[B], xe[B], xp[B],
      xi[B], xg[B];
  for (int l = 0; l < B; ++l) {
    const int in = l < r;
    v[l] = in ? V_mV[l] : -65.0;
    xm[l] = in ? m[l] : 0.5, xh[l] = in ? h[l] : 0.5, xn[l] = in ? nk[l] : 0.5;
    xml[l] = in && cls ? m_ls[l] : 0.5, xhl[l] = in && cls ? h_ls[l] : 0.5;
    gn[l] = in ? gNa[l] : 0.0, gk[l] = in ? gK[l] : 0.0, gl[l] = in ? gL[l] : 0.0;
    xa[l] = in && cls ? ac[l] : 0.0, xe[l] = in ? eps[l] : 0.0, xp[l] = in ? eps_pl[l] : 0.0;
  }
  int bad = fn(c, phidt, 1, v, xm, xh, xn, xml, xhl, gn, gk, gl, xa, xe, xp, xi, xg);
  for (ptrdiff_t l = 0; l < r; ++l) {
    m[l] = xm[l], h[l] = xh[l], nk[l] = xn[l], I[l] = xi[l];
    if (cls) m_ls[l] = xml[l], h_ls[l] = xhl[l];
    if (hg) G[l] = xg[l];
  }
  return bad;
}

/* The blocks go MHH_CHUNK at a time to one call (one call per 8 patches cost 25 %). */
#define MHH_CHUNK 64
#define MHH_OFF(CLS, P, i) ((CLS) ? (P) + (i) : NULL)
#define MHH_LOOP(CLS, SQ, FE, HG)                                                            \
  {                                                                                          \
    const ptrdiff_t nb = n / MHH_BLOCK, nc = (nb + MHH_CHUNK - 1) / MHH_CHUNK;               \
    _Pragma("omp parallel for default(none) schedule(static) reduction(+ : bad) if (n >= 2048) firstprivate(c, phidt, nb, nc) shared(V_mV, m, h, nk, m_ls, h_ls, gNa, gK, gL, ac, eps, eps_pl, I_uA_cm2, G_mS_cm2)") \
    for (ptrdiff_t k = 0; k < nc; ++k) {                                                     \
      const ptrdiff_t i = k * MHH_CHUNK * MHH_BLOCK;                                         \
      const ptrdiff_t cb = nb - k * MHH_CHUNK < MHH_CHUNK ? nb - k * MHH_CHUNK : MHH_CHUNK;  \
      bad += mhh_block_##CLS##SQ##FE##HG(c, phidt, cb, V_mV + i, m + i, h + i, nk + i,        \
                                         MHH_OFF(CLS, m_ls, i), MHH_OFF(CLS, h_ls, i),       \
                                         gNa + i, gK + i, gL + i, MHH_OFF(CLS, ac, i),       \
                                         eps + i, eps_pl + i, I_uA_cm2 + i,                  \
                                         MHH_OFF(HG, G_mS_cm2, i));                          \
    }                                                                                        \
    const ptrdiff_t i0 = nb * MHH_BLOCK;                                                     \
    if (i0 < n)                                                                              \
      bad += mhh_tail(mhh_block_##CLS##SQ##FE##HG, CLS, HG, c, phidt, n - i0, V_mV + i0,     \
                      m + i0, h + i0, nk + i0, MHH_OFF(CLS, m_ls, i0), MHH_OFF(CLS, h_ls, i0), \
                      gNa + i0, gK + i0, gL + i0, MHH_OFF(CLS, ac, i0), eps + i0,             \
                      eps_pl + i0, I_uA_cm2 + i0, MHH_OFF(HG, G_mS_cm2, i0));                 \
  }
#endif

#define MHH_DISPATCH2(CLS, SQ, FE)                                                           \
  do {                                                                                       \
    if (G_mS_cm2) MHH_LOOP(CLS, SQ, FE, 1)                                                  \
    else MHH_LOOP(CLS, SQ, FE, 0)                                                           \
  } while (0)
#define MHH_DISPATCH(FE)                                                                     \
  do {                                                                                       \
    int cls_ = m_ls != NULL && h_ls != NULL && ac != NULL, sq_ = p->strain_exp == 2.0;     \
    if (cls_ && sq_) MHH_DISPATCH2(1, 1, FE);                                                \
    else if (cls_) MHH_DISPATCH2(1, 0, FE);                                                  \
    else if (sq_) MHH_DISPATCH2(0, 1, FE);                                                   \
    else MHH_DISPATCH2(0, 0, FE);                                                            \
  } while (0)

ptrdiff_t MHH(membrane_step_rl)(MEMBRANE_KERNEL_ARGS) {
  MhhConst c = MHH(mhh_const)(p);
  double phidt = p->phi_T * dt_ms;
  ptrdiff_t bad = 0;
  MHH_DISPATCH(0);
  return bad;
}

ptrdiff_t MHH(membrane_step_fe)(MEMBRANE_KERNEL_ARGS) {
  MhhConst c = MHH(mhh_const)(p);
  double phidt = p->phi_T * dt_ms;
  ptrdiff_t bad = 0;
  MHH_DISPATCH(1);
  return bad;
}
