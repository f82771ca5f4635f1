/* Cable module: coefficients from geometry, the explicit stability limit, RKL2 stage choice
 * and the step driver. Kernels: kernels/cable_diffusion.c. Units: include/nervesim/cable.h.
 *
 * Implicit steps (CABLE_IMPLICIT backward Euler, CABLE_CN Crank-Nicolson; CABLE_TRBDF2 is
 * two of them, see trbdf2_step): one linear solve per step with src frozen, delta form (C/(theta dt) + A) dV = r(V)/theta (derivation and
 * solvers in the kernel file: Thomas per fibre, block Thomas with nf x nf Cholesky pivots
 * for the ephaptic coupling). Capacitance: the factorisation is fused with the forward
 * sweep and redone every step from the current invc, so cable_scale_capacitance (voltage-
 * dependent C) only rewrites invc: there is no cached factor to invalidate; caching would
 * save one division chain per node, not worth that state.
 * The workspace (2 fields grounded; n nf^2 + n nf + nf^2 + 7 nf doubles ephaptic, e.g.
 * 4 x 1e5 nodes: 13 MB) is allocated here, in cable_create.
 *
 * Axial conductance (docs/model.md c): a slice of length h, radius a, resistivity R_i has the
 * resistance R_i h / (pi a^2); the face between nodes k-1 and k (cell centres) joins the two
 * half-slices in series, 1/g = R_i,k-1 h_k-1 / (2 pi a_k-1^2) + R_i,k h_k / (2 pi a_k^2):
 * the harmonic mean, which keeps the flux continuous where materials or spacings change.
 * A clamped end is a Dirichlet value at the end face through the end half-slice.
 *
 * Ephaptic N+1 model (the classical cable-bundle model: fibres in one shared extracellular
 * longitudinal conductor, r_e = rho_e / A_e per length). At a face, intracellular currents
 * I_f = -g_f dphi_f and the extracellular current I_e = -g_e dphi_e sum to zero (current
 * only crosses membranes, sealed ends), with phi_f = V_f + phi_e. Eliminating dphi_e:
 *   dphi_e = -alpha sum_j g_j dV_j,   alpha = 1 / (g_e + sum_j g_j),
 *   I_f = -g_f (dV_f - alpha sum_j g_j dV_j),
 * so each face couples the fibres through K = diag(g) - alpha g g^T, symmetric and positive
 * definite for g_e > 0 (Cauchy-Schwarz), -> diag(g) as r_e -> 0 (grounded ECM). Explicit,
 * O(nf) per face, and C^-1 L keeps real non-negative eigenvalues, so the same FE/RKL2 apply
 * with a Gershgorin limit that includes the cross-fibre terms. Chosen over a semi-implicit
 * solve because the coupled operator is as cheap as the plain one and keeps one code path. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <stdlib.h>

#include "cable_impl.h"

static const double PI = 3.14159265358979323846;

/* Where a scene key sets a field, its value here is the key's default (src/scene_keys.c:
 * cable.Ri_ohm_cm, membrane.cm_uF_cm2, cable.ends, cable.ephaptic, cable.rho_e_ohm_cm,
 * cable.rkl2_stages; tests/test_elec_defaults.c). The radius is the squid axon's: the driver
 * sets every node's from the geometry. */
void cable_config_default(CableConfig *cfg) {
  memset(cfg, 0, sizeof *cfg);
  cfg->radius_default_um = 238.0; /* squid, docs/model.md (f) 5 */
  cfg->ri_default_ohm_cm = 35.4;  /* HH 1952, docs/model.md (c) */
  cfg->cm_default_uF_cm2 = 1.0;
  cfg->v_rest_mV = -64.996;       /* clamped ends: HH rest, docs/model.md (f) 1 */
  cfg->end0 = cfg->end1 = CABLE_END_SEALED;
  cfg->rho_e_ohm_cm = 70.0;       /* cable.rho_e_ohm_cm's default (was 35.4, the axoplasm's) */
}

int cable_method_implicit(CableMethod m) {
  return m == CABLE_IMPLICIT || m == CABLE_CN || m == CABLE_TRBDF2;
}

#define PICK(arr, i, def) ((arr) ? (arr)[i] : (def))

static int bad(NsError *err, const char *what, int f, int k) {
  if (err) snprintf(err->msg, sizeof err->msg, "cable: %s (fibre %d, slice %d)", what, f, k);
  return NS_ERR_INPUT;
}

/* Half-slice axial resistance (Ohm) of node (f, k). */
static double r_half(const CableConfig *cfg, const double *hz, int f, int k) {
  const ptrdiff_t i = (ptrdiff_t)f * cfg->n + k;
  const double a = PICK(cfg->radius_um, i, cfg->radius_default_um) * 1e-4;
  return PICK(cfg->ri_ohm_cm, i, cfg->ri_default_ohm_cm) * 0.5 * hz[k] / (PI * a * a);
}

static int check_inputs(const CableConfig *cfg, NsError *err) {
  if (cfg->nf < 1 || cfg->n < 1 || !cfg->hz_m) return bad(err, "need nf >= 1, n >= 1, hz_m", 0, 0);
  for (int k = 0; k < cfg->n; k++)
    if (!(cfg->hz_m[k] > 0)) return bad(err, "slice length hz_m must be > 0", 0, k);
  for (int f = 0; f < cfg->nf; f++)
    for (int k = 0; k < cfg->n; k++) {
      const ptrdiff_t i = (ptrdiff_t)f * cfg->n + k;
      if (!(PICK(cfg->radius_um, i, cfg->radius_default_um) > 0)) return bad(err, "radius_um must be > 0", f, k);
      if (!(PICK(cfg->ri_ohm_cm, i, cfg->ri_default_ohm_cm) > 0)) return bad(err, "ri_ohm_cm must be > 0", f, k);
      if (!(PICK(cfg->cm_uF_cm2, i, cfg->cm_default_uF_cm2) > 0)) return bad(err, "cm_uF_cm2 must be > 0", f, k);
      if (cfg->area_cm2 && !(cfg->area_cm2[i] > 0)) return bad(err, "area_cm2 must be > 0", f, k);
      if (cfg->gm_mS_cm2 && !(cfg->gm_mS_cm2[i] >= 0)) return bad(err, "gm_mS_cm2 must be >= 0", f, k);
    }
  if (cfg->ephaptic && !(cfg->ecm_area_cm2 > 0 && cfg->rho_e_ohm_cm > 0))
    return bad(err, "ephaptic needs ecm_area_cm2 > 0 and rho_e_ohm_cm > 0", 0, 0);
  if (cfg->rkl2_stages < 0 || cfg->rkl2_stages == 1) return bad(err, "rkl2_stages must be 0 or >= 2", 0, 0);
  return NS_OK;
}

/* Explicit limit. FE on dV/dt = -C^-1 L V is stable iff dt <= 2/lambda_max(C^-1 L); Gershgorin
 * on the rows of C^-1 L bounds lambda_max <= max_i sum_j |L_ij| / C_i, so we use
 *   dt_expl = 2 / max_i (sum_j |L_ij| / C_i)
 * (= C/(2g) = h^2/(2D) on a uniform interior; end faces to v_bc count once, interior twice). */
static void stability_limit(Cable *c) {
  double lmax = 0.0;
  c->crit_fibre = c->crit_node = 0;
  for (int f = 0; f < c->nf; f++)
    for (int k = 0; k < c->n; k++) {
      double row = c->gd ? c->gd[f * c->ld + k] : 0.0;
      for (int q = k; q <= k + 1; q++) {
        const double g = c->gf[f * c->ldf + q];
        if (q == 0 || q == c->n) { row += g; continue; }
        double G = 0.0, al = c->alpha ? c->alpha[q] : 0.0;
        for (int j = 0; j < c->nf && al > 0; j++) G += c->gf[j * c->ldf + q];
        /* |K_ff| twice (own node, neighbour) + |K_fj| = alpha g_f g_j at both nodes */
        row += 2.0 * g * (1.0 + al * (G - 2.0 * g));
      }
      const double lam = row * c->invc[f * c->ld + k];
      if (lam > lmax) { lmax = lam; c->crit_fibre = f; c->crit_node = k; }
    }
  c->dt_expl = lmax > 0 ? 2.0 / lmax : INFINITY;
}

int cable_init(Cable *c, const CableConfig *cfg, NsError *err) {
  memset(c, 0, sizeof *c);
  int st = check_inputs(cfg, err);
  if (st) return st;
  const int nf = cfg->nf, n = cfg->n;
  c->nf = nf; c->n = n; c->ld = ns_pad(n); c->ldf = ns_pad(n + 1);
  const ptrdiff_t nfield = nf * c->ld, nface = nf * c->ldf;
  c->gf = ns_alloc_double(nface); c->cap = ns_alloc_double(nfield);
  c->invc = ns_alloc_double(nfield); c->area = ns_alloc_double(nfield);
  c->hz = ns_alloc_double(n); c->zc = ns_alloc_double(n);
  if (cfg->gm_mS_cm2) c->gd = ns_alloc_double(nfield);
  if (cfg->ephaptic) { c->alpha = ns_alloc_double(c->ldf); c->ge = ns_alloc_double(c->ldf); }
  for (int w = 0; w < 3; w++) c->work[w] = ns_alloc_double(nfield);
  if (!c->gf || !c->cap || !c->invc || !c->area || !c->hz || !c->zc || !c->work[2] ||
      !c->work[0] || !c->work[1] || (cfg->gm_mS_cm2 && !c->gd) || (cfg->ephaptic && !c->ge)) {
    cable_fini(c);
    if (err) snprintf(err->msg, sizeof err->msg, "cable: out of memory (%d x %d nodes)", nf, n);
    return NS_ERR_MEMORY;
  }
  double z = 0.0;
  for (int k = 0; k < n; k++) {
    c->hz[k] = cfg->hz_m[k] * 100.0;
    c->zc[k] = z + 0.5 * c->hz[k];
    z += c->hz[k];
  }
  c->length_cm = z;
  for (int f = 0; f < nf; f++) {
    double *g = c->gf + f * c->ldf;
    g[0] = cfg->end0 == CABLE_END_CLAMPED ? 1e3 / r_half(cfg, c->hz, f, 0) : 0.0;
    g[n] = cfg->end1 == CABLE_END_CLAMPED ? 1e3 / r_half(cfg, c->hz, f, n - 1) : 0.0;
    for (int k = 1; k < n; k++) /* S -> mS */
      g[k] = 1e3 / (r_half(cfg, c->hz, f, k - 1) + r_half(cfg, c->hz, f, k));
    for (int k = 0; k < n; k++) {
      const ptrdiff_t i = (ptrdiff_t)f * n + k, o = f * c->ld + k;
      const double a = PICK(cfg->radius_um, i, cfg->radius_default_um) * 1e-4;
      c->area[o] = PICK(cfg->area_cm2, i, 2.0 * PI * a * c->hz[k]);
      c->cap[o] = PICK(cfg->cm_uF_cm2, i, cfg->cm_default_uF_cm2) * c->area[o];
      c->invc[o] = 1.0 / c->cap[o];
      if (c->gd) c->gd[o] = cfg->gm_mS_cm2[i] * c->area[o];
    }
  }
  if (c->alpha) {
    const double re = cfg->rho_e_ohm_cm / cfg->ecm_area_cm2; /* Ohm per cm */
    for (int k = 1; k < n; k++) {
      c->ge[k] = 1e3 / (re * 0.5 * (c->hz[k - 1] + c->hz[k]));
      double G = c->ge[k];
      for (int f = 0; f < nf; f++) G += c->gf[f * c->ldf + k];
      c->alpha[k] = 1.0 / G;
    }
  }
  c->rkl2_stages = cfg->rkl2_stages;
  c->op = (CableOp){nf, n, c->ld, c->ldf, c->gf, c->invc, c->gd, c->alpha, cfg->v_rest_mV};
  c->halo = ns_alloc_double(cable_halo_len(&c->op));
  c->ws_theta = ns_alloc_double(cable_theta_ws_len(&c->op));
  if (!c->halo || !c->ws_theta) {
    cable_fini(c);
    return NS_ERR_MEMORY;
  }
  stability_limit(c);
  return NS_OK;
}

void cable_fini(Cable *c) {
  double *arr[] = {c->gf, c->cap, c->invc, c->gd, c->alpha, c->ge, c->area, c->hz, c->zc,
                   c->work[0], c->work[1], c->work[2], c->work[3], c->halo, c->ws_theta};
  for (size_t i = 0; i < sizeof arr / sizeof arr[0]; i++) ns_free(arr[i]);
  memset(c, 0, sizeof *c);
}

int cable_create(Cable **out, const CableConfig *cfg, NsError *err) {
  Cable *c = malloc(sizeof *c);
  *out = NULL;
  if (!c) {
    if (err) snprintf(err->msg, sizeof err->msg, "cable: out of memory");
    return NS_ERR_MEMORY;
  }
  int st = cable_init(c, cfg, err);
  if (st) free(c);
  else *out = c;
  return st;
}

void cable_destroy(Cable *c) {
  if (!c) return;
  cable_fini(c);
  free(c);
}

void cable_layout(const Cable *c, int *nf, int *n, ptrdiff_t *ld) {
  if (nf) *nf = c->nf;
  if (n) *n = c->n;
  if (ld) *ld = c->ld;
}

double cable_dt_expl(const Cable *c) { return c->dt_expl; }

/* 1/(C0 scale): the same operations, in the same order, as the driver's former in-place
 * rescaling 1/(cap0 (1 + alpha V^2)), so results stay bit-identical. */
void cable_scale_capacitance(Cable *c, const double *scale) {
  const ptrdiff_t nn = (ptrdiff_t)c->nf * c->ld;
  for (ptrdiff_t i = 0; i < nn; i++) c->invc[i] = 1.0 / (scale ? c->cap[i] * scale[i] : c->cap[i]);
}

double *cable_alloc_field(const Cable *c) { return ns_alloc_double(c->nf * c->ld); }

void cable_fill_rest(const Cable *c, double *v, double v_mV) {
  for (ptrdiff_t i = 0; i < c->nf * c->ld; i++) v[i] = v_mV;
}

int cable_check_dt(const Cable *c, double dt_ms, NsError *err) {
  if (dt_ms > 0 && dt_ms <= c->dt_expl) return NS_OK;
  if (err)
    snprintf(err->msg, sizeof err->msg,
             "cable: explicit step %.6g ms refused: stability limit %.6g ms (ratio %.4f; "
             "Gershgorin 2/max_i sum_j|L_ij|/C_i, attained at fibre %d slice %d); use a "
             "smaller step or RKL2",
             dt_ms, c->dt_expl, dt_ms / c->dt_expl, c->crit_fibre, c->crit_node);
  return NS_ERR_NUMERIC;
}

/* RKL2 (Meyer, Balsara & Aslam 2014, J. Comput. Phys. 257:594, eq. 16-18; coefficients
 * cross-checked against public implementations found with the search tool, e.g. the Athena++
 * "Super Time Stepping" wiki): stable for dt <= dt_expl (s^2 + s - 2) / 4. */
int cable_rkl2_stages(double dt_ms, double dt_expl_ms) {
  const double r = dt_ms / dt_expl_ms * (1.0 - 1e-12); /* a step at the bound keeps s */
  int s = (int)ceil(0.5 * (sqrt(9.0 + 16.0 * r) - 1.0));
  if (s < 2) s = 2;
  while ((double)(s * s + s - 2) / 4.0 < r) s++; /* guard the rounding of sqrt */
  return s;
}

static double rkl2_b(int j) { return j < 2 ? 1.0 / 3.0 : (j * j + j - 2.0) / (2.0 * j * (j + 1.0)); }

void cable_rkl2_coeffs(int s, int j, double *mu, double *nu, double *mut, double *gt) {
  const double w1 = 4.0 / (s * s + s - 2.0);
  if (j == 1) { *mu = *nu = *gt = 0.0; *mut = w1 / 3.0; return; } /* mut1 = b1 w1 */
  *mu = (2.0 * j - 1.0) / j * rkl2_b(j) / rkl2_b(j - 1);
  *nu = -(j - 1.0) / j * rkl2_b(j) / rkl2_b(j - 2);
  *mut = *mu * w1;
  *gt = -(1.0 - rkl2_b(j - 1)) * *mut; /* -a_{j-1} mut_j */
}

static int rkl2_step(Cable *c, double *v, const double *src, double dt, int s) {
  double *my0 = c->work[0], *prev1 = c->work[1], *spare = c->work[2], *prev2 = v;
  double mu, nu, mut, gt;
  cable_rkl2_coeffs(s, 1, &mu, &nu, &mut, &gt);
  ptrdiff_t nbad = cable_kernel_rkl2_first(&c->op, src, mut * dt, v, my0, prev1);
  for (int j = 2; j <= s; j++) {
    cable_rkl2_coeffs(s, j, &mu, &nu, &mut, &gt);
    /* Y_j overwrites Y_{j-2} element-wise (never Y_0 before the last stage) */
    double *out = j == s ? v : (prev2 == v ? spare : prev2);
    nbad += cable_kernel_rkl2_stage(&c->op, src, mu, nu, mut * dt, gt * dt, prev1, prev2, v,
                                    my0, out);
    prev2 = prev1;
    prev1 = out;
  }
  return nbad ? NS_ERR_NUMERIC : NS_OK;
}

static int theta_step(Cable *c, double *v, const double *src, const double *gmem,
                      double dt_ms, CableMethod m, CableStepInfo *info, NsError *err) {
  const double theta = m == CABLE_CN ? 0.5 : 1.0;
  int st = cable_kernel_theta_lin(&c->op, src, gmem, dt_ms, theta, v, c->ws_theta)
               ? NS_ERR_NUMERIC : NS_OK;
  if (info) *info = (CableStepInfo){m, 1, c->dt_expl, dt_ms};
  if (st && err) snprintf(err->msg, sizeof err->msg, "cable: non-finite potential after a "
                          "%.6g ms %s step", dt_ms, m == CABLE_CN ? "Crank-Nicolson" : "implicit");
  return st;
}

/* TR-BDF2: the trapezoidal stage to t + gamma dt, then the BDF2 stage as a backward-Euler
 * solve of gamma dt / 2 with the history in the source (cable_kernel_trbdf2_src). Scratch:
 * work[0] keeps V0, work[1] the stage-2 source (the RKL2 fields, idle here). */
static int trbdf2_step(Cable *c, double *v, const double *src, const double *gmem,
                       double dt_ms, double *vg, CableStepInfo *info, NsError *err) {
  const double gamma = 2.0 - sqrt(2.0);
  const ptrdiff_t nn = (ptrdiff_t)c->nf * c->ld;
  double *v0 = c->work[0], *s2 = c->work[1];
  memcpy(v0, v, (size_t)nn * sizeof *v);
  ptrdiff_t nbad = cable_kernel_theta_lin(&c->op, src, gmem, gamma * dt_ms, 0.5, v, c->ws_theta);
  cable_kernel_trbdf2_src(&c->op, src, gmem, gamma, dt_ms, v0, v, s2);
  if (vg) memcpy(vg, v, (size_t)nn * sizeof *v); /* the TR stage, for the error estimate */
  nbad += cable_kernel_theta_lin(&c->op, s2, gmem, 0.5 * gamma * dt_ms, 1.0, v, c->ws_theta);
  if (info) *info = (CableStepInfo){CABLE_TRBDF2, 2, c->dt_expl, dt_ms};
  if (nbad && err) snprintf(err->msg, sizeof err->msg, "cable: non-finite potential after a "
                            "%.6g ms TR-BDF2 step", dt_ms);
  return nbad ? NS_ERR_NUMERIC : NS_OK;
}

int cable_step_lin(Cable *c, double *v, const double *src, const double *gmem, double dt_ms,
                   CableMethod m, CableStepInfo *info, NsError *err) {
  if (!gmem) return cable_step(c, v, src, dt_ms, m, info, err);
  if (!(dt_ms > 0)) return bad(err, "time step must be > 0", 0, 0);
  if (m == CABLE_TRBDF2) return trbdf2_step(c, v, src, gmem, dt_ms, NULL, info, err);
  if (m != CABLE_IMPLICIT && m != CABLE_CN)
    return bad(err, "a linearised membrane current needs the implicit, CN or TR-BDF2 method", 0, 0);
  return theta_step(c, v, src, gmem, dt_ms, m, info, err);
}

int cable_step_trbdf2_keep(Cable *c, double *v, const double *src, const double *gmem,
                           double dt_ms, double *vg, NsError *err) {
  if (!(dt_ms > 0)) return bad(err, "time step must be > 0", 0, 0);
  return trbdf2_step(c, v, src, gmem, dt_ms, vg, NULL, err);
}

int cable_step(Cable *c, double *v, const double *src, double dt_ms, CableMethod m,
               CableStepInfo *info, NsError *err) {
  int st, s = 1;
  if (!(dt_ms > 0)) return bad(err, "time step must be > 0", 0, 0);
  if (m == CABLE_IMPLICIT || m == CABLE_CN) return theta_step(c, v, src, NULL, dt_ms, m, info, err);
  if (m == CABLE_TRBDF2) return trbdf2_step(c, v, src, NULL, dt_ms, NULL, info, err);
  if (m != CABLE_AUTO && m != CABLE_EXPLICIT && m != CABLE_RKL2)
    return bad(err, "unknown cable method", 0, 0);
  if (m == CABLE_EXPLICIT || (m == CABLE_AUTO && dt_ms <= c->dt_expl && !c->rkl2_stages)) {
    if ((st = cable_check_dt(c, dt_ms, err))) return st;
    st = cable_kernel_fe(&c->op, src, dt_ms, v, c->halo) ? NS_ERR_NUMERIC : NS_OK;
  } else {
    s = cable_rkl2_stages(dt_ms, c->dt_expl);
    if (c->rkl2_stages) {
      if (c->rkl2_stages < s) {
        if (err) snprintf(err->msg, sizeof err->msg, "cable: %d RKL2 stages cannot cover "
                          "%.6g ms (limit %.6g ms needs %d)", c->rkl2_stages, dt_ms, c->dt_expl, s);
        return NS_ERR_NUMERIC;
      }
      s = c->rkl2_stages;
    }
    st = rkl2_step(c, v, src, dt_ms, s);
  }
  if (info) *info = (CableStepInfo){s == 1 ? CABLE_EXPLICIT : CABLE_RKL2, s, c->dt_expl, dt_ms};
  if (st && err) snprintf(err->msg, sizeof err->msg, "cable: non-finite potential after a %.6g ms step", dt_ms);
  return st;
}

void cable_report(const Cable *c, double dt_ms, char *buf, size_t len) {
  const int expl = dt_ms <= c->dt_expl && !c->rkl2_stages;
  const int s = c->rkl2_stages ? c->rkl2_stages : cable_rkl2_stages(dt_ms, c->dt_expl);
  char how[128];
  if (expl) snprintf(how, sizeof how, "explicit, 1 sweep");
  else snprintf(how, sizeof how, "RKL2 %d stages (explicit would need %.0f sweeps)", s,
                ceil(dt_ms / c->dt_expl));
  snprintf(buf, len, "cable: %d fibre(s) x %d nodes, %s ECM; explicit limit %.4g ms "
           "(Gershgorin, fibre %d slice %d); step %.4g ms -> %s", c->nf, c->n,
           c->alpha ? "ephaptic (N+1)" : "grounded", c->dt_expl, c->crit_fibre, c->crit_node,
           dt_ms, how);
}

double cable_charge(const Cable *c, const double *v, int fibre) {
  double q = 0.0;
  for (int f = fibre < 0 ? 0 : fibre; f < (fibre < 0 ? c->nf : fibre + 1); f++)
    for (int k = 0; k < c->n; k++) q += c->cap[f * c->ld + k] * v[f * c->ld + k];
  return q;
}

void cable_phi_e(const Cable *c, const double *v, double *phi_e) {
  phi_e[0] = 0.0;
  for (int k = 1; k < c->n; k++) {
    double S = 0.0;
    for (int f = 0; c->alpha && f < c->nf; f++)
      S += c->gf[f * c->ldf + k] * (v[f * c->ld + k] - v[f * c->ld + k - 1]);
    phi_e[k] = phi_e[k - 1] - (c->alpha ? c->alpha[k] * S : 0.0);
  }
}
