/* The membrane layer's strain (docs/model.md "The membrane layer's strain"): a thin layer bonded
 * between ICM and ECM. Its in-plane strain is the interface's (tangential strain is continuous
 * across a bonded interface) and the traction on it is the interface's (equilibrium), so of
 * the six strain components three are known and, in place of the other three, the
 * through-thickness stresses. The layer's own law (J2 with the fibre's hardening table) then
 * gives the three out-of-plane strains: the jump of displacement across the layer is t0 times
 * them. The piezo eigenstrain sits in 11 only (through the thickness, docs/model.md d2).
 *
 * Return: radial return on the trial elastic strain eps - ep_n - e_pz n(x)n (Simo & Hughes
 * 1998, Box 3.2, exact segment walk of mech_hardening_return), the mixed conditions
 * sigma_1a = t_a solved by Newton on eps_11, eps_12, eps_13 with the consistent tangent
 * C = K 1(x)1 + 2 mu theta I_dev - 2 mu thetabar N(x)N (Box 3.2, isotropic hardening H). */
#include "nervesim/kernels/membrane_layer.h"

#include <math.h>

/* full 3x3 index -> module order */
static const int VO[3][3] = {{0, 5, 4}, {5, 1, 3}, {4, 3, 2}};

/* local hardening slope at ep (0 on the flat end) */
static double slope(const MechMatK *m, double ep) {
  for (int s = 0; s < m->nseg; s++)
    if (ep < m->ep[s] + m->dep[s]) return ep >= m->ep[s] ? m->H[s] : 0.0;
  return 0.0;
}

static int solve3(double A[3][3], const double b[3], double x[3]) {
  double d = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
             A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
             A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
  if (!(fabs(d) > 0)) return 1;
  for (int c = 0; c < 3; c++) {
    double M[3][3];
    for (int i = 0; i < 3; i++)
      for (int j = 0; j < 3; j++) M[i][j] = j == c ? b[i] : A[i][j];
    x[c] = (M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) -
            M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
            M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])) / d;
  }
  return 0;
}

/* stress, plastic increment and consistent tangent at total strain eps */
static void point(const MechMatK *m, const double eps[6], const double ep6[6], double pe,
                  double e_pz, double sig[6], double eel[6], double *dpe, double nrm[6],
                  double *theta, double *thetab) {
  for (int q = 0; q < 6; q++) eel[q] = eps[q] - ep6[q];
  eel[0] -= e_pz;
  const double tr = eel[0] + eel[1] + eel[2], K = m->lam + 2.0 * m->mu / 3.0;
  double s[6], n2 = 0.0;
  for (int q = 0; q < 6; q++) s[q] = 2.0 * m->mu * (eel[q] - (q < 3 ? tr / 3.0 : 0.0));
  for (int q = 0; q < 6; q++) n2 += (q < 3 ? 1.0 : 2.0) * s[q] * s[q];
  const double ns = sqrt(n2), q_tr = sqrt(1.5) * ns;
  const double d = mech_hardening_return(m, q_tr, pe);
  *dpe = d;
  double sc = 1.0;
  *theta = 1.0, *thetab = 0.0;
  for (int q = 0; q < 6; q++) nrm[q] = ns > 0 ? s[q] / ns : 0.0;
  if (d > 0) {
    sc = 1.0 - 3.0 * m->mu * d / q_tr;
    *theta = sc;
    *thetab = 1.0 / (1.0 + slope(m, pe + d) / (3.0 * m->mu)) - (1.0 - sc);
  }
  for (int q = 0; q < 6; q++) {
    sig[q] = sc * s[q] + (q < 3 ? K * tr : 0.0);
    /* the plastic part of the increment leaves the elastic strain: eel = sig / (2 mu) dev + tr/3 */
    eel[q] = sc * s[q] / (2.0 * m->mu) + (q < 3 ? tr / 3.0 : 0.0);
  }
}

/* C_ijkl of the consistent tangent */
static double tangent(const MechMatK *m, int i, int j, int k, int l, const double nrm[6],
                      double theta, double thetab) {
  const double K = m->lam + 2.0 * m->mu / 3.0;
  const double dij = i == j, dkl = k == l;
  const double idev = 0.5 * ((i == k) * (j == l) + (i == l) * (j == k)) - dij * dkl / 3.0;
  return K * dij * dkl + 2.0 * m->mu * theta * idev -
         2.0 * m->mu * thetab * nrm[VO[i][j]] * nrm[VO[k][l]];
}

void membrane_layer_input(double nx, double ny, const double L[6], const double S[6], double dt,
                          double t0, LayerInput *in) {
  /* s = z x n = (-ny, nx, 0), z = (0, 0, 1) */
  in->e_in[0] = ny * ny * L[0] + nx * nx * L[1] - 2.0 * nx * ny * L[5];
  in->e_in[1] = L[2];
  in->e_in[2] = -ny * L[4] + nx * L[3];
  in->t_out[0] = nx * nx * S[0] + ny * ny * S[1] + 2.0 * nx * ny * S[5];
  in->t_out[1] = nx * ny * (S[1] - S[0]) + (nx * nx - ny * ny) * S[5];
  in->t_out[2] = nx * S[4] + ny * S[3];
  in->e_pz = log1p(dt / t0);
}

int membrane_layer_update(const MechMatK *m, const LayerInput *in, double ep6[6], double *pe,
                          LayerResult *r) {
  /* unknowns 11, 12, 13 at module slots 0, 5, 4; known 22, 33, 23 at 1, 2, 3 */
  static const int U[3] = {0, 5, 4}, J[3] = {0, 1, 2};
  double eps[6];
  eps[1] = in->e_in[0], eps[2] = in->e_in[1], eps[3] = in->e_in[2];
  eps[0] = ep6[0] + in->e_pz, eps[5] = ep6[5], eps[4] = ep6[4];
  const double scale = m->lam + 2.0 * m->mu;
  double nrm[6], th, thb, sig[6], eel[6], dpe = 0.0;
  r->iter = -1;
  for (int it = 0; it < 60; it++) {
    point(m, eps, ep6, *pe, in->e_pz, sig, eel, &dpe, nrm, &th, &thb);
    double res[3], A[3][3], dx[3];
    double rmax = 0.0;
    for (int a = 0; a < 3; a++) {
      res[a] = sig[U[a]] - in->t_out[a];
      rmax = fmax(rmax, fabs(res[a]));
    }
    if (rmax <= 1e-13 * scale) {
      r->iter = it;
      break;
    }
    /* d sigma_1a / d eps_1b: both eps_1b and eps_b1 move when b != 1 */
    for (int a = 0; a < 3; a++)
      for (int b = 0; b < 3; b++)
        A[a][b] = tangent(m, 0, J[a], 0, J[b], nrm, th, thb) +
                  (b ? tangent(m, 0, J[a], J[b], 0, nrm, th, thb) : 0.0);
    if (solve3(A, res, dx)) break;
    for (int a = 0; a < 3; a++) eps[U[a]] -= dx[a];
  }
  for (int q = 0; q < 6; q++) r->eps[q] = eps[q], r->eel[q] = eel[q], r->sig[q] = sig[q];
  r->dpe = dpe;
  if (r->iter >= 0 && dpe > 0) { /* commit: the flow along the trial normal, 3/2 dpe N/|N| */
    for (int q = 0; q < 6; q++) ep6[q] += sqrt(1.5) * dpe * nrm[q];
    *pe += dpe;
  }
  return r->iter;
}

double membrane_layer_max_principal(const double a[6]) {
  double w[3], V[9];
  mech_sym3_eig(a, w, V);
  return fmax(w[0], fmax(w[1], w[2]));
}
