/* Mechanics parameters: the defaults (MechParams, MechMaterial) and the materials as the scene
 * gives them (Young's modulus, Poisson ratio, hardening table) with their kernel form (Lame
 * constants, hardening segments: include/nervesim/kernels/mech_material.h), and the mixing of
 * two materials' elastic moduli in a cut cell. */
#include <math.h>
#include <string.h>

#include "nervesim/mech.h"

void mech_material_default(MechMaterial *m) {
  memset(m, 0, sizeof *m);
  m->E_Pa = 1e9;
  m->nu = 0.499; /* material.nu (src/scene_keys.c: every default mirrors the schema) */
  m->density_kg_m3 = 1000.0;
  m->npts = 2;
  m->sy_Pa[0] = 0.21e9;
  m->ep[0] = 0.0;
  m->sy_Pa[1] = 0.65e9;
  m->ep[1] = 0.65;
}

int mech_material_set_total_strain_table(MechMaterial *m, int n, const double *eps_total,
                                         const double *sigma_Pa) {
  if (n < 1 || n > MECH_MAXPTS || !(m->E_Pa > 0)) return NS_ERR_INPUT;
  int k = 0;
  for (int i = 0; i < n; i++) {
    double ep = eps_total[i] - sigma_Pa[i] / m->E_Pa;
    if (ep < 1e-12) ep = 0.0;  /* on the elastic line */
    if (i > 0 && sigma_Pa[i] < sigma_Pa[i - 1]) return NS_ERR_INPUT;
    if (k > 0 && ep <= m->ep[k - 1] + 1e-12) {  /* no plastic strain gained: raise the yield */
      m->sy_Pa[k - 1] = sigma_Pa[i];
      continue;
    }
    m->sy_Pa[k] = sigma_Pa[i];
    m->ep[k] = ep;
    k++;
  }
  if (m->ep[0] != 0.0) {  /* curve starts with plastic strain: prepend its first stress at 0 */
    if (k >= MECH_MAXPTS) return NS_ERR_INPUT;
    memmove(m->sy_Pa + 1, m->sy_Pa, (size_t)k * sizeof(double));
    memmove(m->ep + 1, m->ep, (size_t)k * sizeof(double));
    m->ep[0] = 0.0;
    k++;
  }
  m->npts = k;
  return NS_OK;
}

int mech_matk_from_material(MechMatK *k, const MechMaterial *m) {
  memset(k, 0, sizeof *k);
  if (!(m->E_Pa > 0) || !(m->nu > -1.0 && m->nu < 0.5) || m->npts < 0 || m->npts > MECH_MAXPTS)
    return NS_ERR_INPUT;
  k->lam = m->E_Pa * m->nu / ((1.0 + m->nu) * (1.0 - 2.0 * m->nu));
  k->mu = m->E_Pa / (2.0 * (1.0 + m->nu));
  k->rho = m->density_kg_m3;
  if (m->npts == 0) {
    k->sy0 = INFINITY;
    return NS_OK;
  }
  if (m->ep[0] != 0.0 || !(m->sy_Pa[0] > 0)) return NS_ERR_INPUT;
  k->sy0 = m->sy_Pa[0];
  k->nseg = m->npts - 1;
  for (int s = 0; s < k->nseg; s++) {
    k->ep[s] = m->ep[s];
    k->dep[s] = m->ep[s + 1] - m->ep[s];
    if (!(k->dep[s] > 0)) return NS_ERR_INPUT;
    k->H[s] = (m->sy_Pa[s + 1] - m->sy_Pa[s]) / k->dep[s];
    if (!(3.0 * k->mu + k->H[s] > 0)) return NS_ERR_INPUT;  /* return must stay monotone */
  }
  return NS_OK;
}

void mech_params_default(MechParams *p) {
  memset(p, 0, sizeof *p);
  p->mode = MECH_QUASISTATIC;
  p->formulation = MECH_FORM_JAUMANN;
  for (int r = 0; r < NS_NREGION; r++) mech_material_default(&p->mat[r]);
  /* the ECM (material.ecm_*): elastic, 5.2 MPa (whole optic nerve, docs/region-materials.md) */
  p->mat[NS_REGION_ECM].E_Pa = 5.2e6;
  p->mat[NS_REGION_ECM].npts = 0;
  p->mixing = MECH_MIX_VOIGT; /* material.mixing: measured, docs/region-materials.md */
  p->load.on_s = 2e-3;
  p->load.off_s = 67e-3;
  p->load.release = MECH_RELEASE_FORCE;
  p->load.blast_td_s = 2e-3;  /* load.blast_duration_ms, blast_decay, blast_rise_us */
  p->load.blast_b = 1.0;
  p->load.blast_rise_s = 1e-6;
  p->hourglass_coef = 0.05;
  p->qs_max_increment = 0.02;
  p->qs_tol_force = 1e-4;  /* mechanics.tol_force (tests/test_defaults.c checks each) */
  p->qs_tol_energy = 1e-10;
  p->qs_max_iter = 200000;
  p->qs_mass_safety = 1.1;
  p->eig_tol = 1e-6;
  p->eig_elastic = 1;  /* coupling.piezo_plastic = false */
  p->qs_solver = MECH_QS_CG;  /* FAS is opt-in: it does not beat relaxation yet (qs_fas.c) */
  p->qs_elastic_increment = 1.0;
  p->qs_elastic_strain = 0.02;
  p->qs_cg_coarse = 1;
  p->mg_pre = 8;
  p->mg_post = 8;
  p->mg_coarse_iter = 400;
  p->dt_safety = 0.9;
  p->dt_growth = 1.05;
  p->dt_min_fraction = 1e-3; /* src/mech/dyn.c: the step floor */
  p->bv_lin = 0.01; /* docs/studies/bulk-viscosity.md (was 0.06, as Abaqus) */
  p->bv_quad = 1.2;
  p->energy_tol = 0.05;
  p->history_stride = 100;
}

/* Bulk and shear moduli of the two phases mixed by volume fraction phi of a (rule: MechMixing),
 * back to Lame constants. Voigt / Reuss are the iso-strain / iso-stress bounds (Hill 1952,
 * Proc Phys Soc A 65:349); the log-mean lies between them. */
void mech_mix_moduli(int rule, double phi, const MechMatK *a, const MechMatK *b, double *lam,
                     double *mu) {
  const double Ka = a->lam + 2.0 / 3.0 * a->mu, Kb = b->lam + 2.0 / 3.0 * b->mu;
  double K, G;
  if (rule == MECH_MIX_REUSS) {
    K = 1.0 / (phi / Ka + (1 - phi) / Kb);
    G = 1.0 / (phi / a->mu + (1 - phi) / b->mu);
  } else if (rule == MECH_MIX_GEOMETRIC) {
    K = exp(phi * log(Ka) + (1 - phi) * log(Kb));
    G = exp(phi * log(a->mu) + (1 - phi) * log(b->mu));
  } else {
    K = phi * Ka + (1 - phi) * Kb;
    G = phi * a->mu + (1 - phi) * b->mu;
  }
  *lam = K - 2.0 / 3.0 * G;
  *mu = G;
}

/* Laminate of phi parts of a and 1 - phi of b with unit normal n: the exact effective stiffness
 * of a layered medium under uniform strain along the layers and uniform traction across them
 * (Backus 1962, J Geophys Res 67:4427; <.> the volume average, M = lam + 2 mu), transversely
 * isotropic about n:
 *   C33 = 1/<1/M>, C13 = <lam/M> C33, C11 = <4 mu (lam + mu)/M> + <lam/M>^2 C33,
 *   C66 = <mu>, C12 = C11 - 2 C66, C44 = 1/<1/mu>,
 * written coordinate-free (Walpole 1981) as c1 nnnn + c2 (I n n + n n I) + c3 I I + c4 (2 I_s)
 * + c5 (the four n-delta terms), then in Voigt form (xx yy zz yz xz xy, engineering shears)
 * with its inverse after it (MECH_ANISO_N doubles). Returns NS_ERR_NUMERIC if singular. */
int mech_laminate_stiffness(double phi, const MechMatK *a, const MechMatK *b, const double n[3],
                            double *C6) {
  const double w[2] = {phi, 1 - phi};
  const MechMatK *m[2] = {a, b};
  double iM = 0, lM = 0, q = 0, mu = 0, imu = 0;
  for (int p = 0; p < 2; p++) {
    const double M = m[p]->lam + 2 * m[p]->mu;
    iM += w[p] / M, lM += w[p] * m[p]->lam / M;
    q += w[p] * 4 * m[p]->mu * (m[p]->lam + m[p]->mu) / M;
    mu += w[p] * m[p]->mu, imu += w[p] / m[p]->mu;
  }
  const double C33 = 1 / iM, C13 = lM * C33, C11 = q + lM * lM * C33, C66 = mu, C44 = 1 / imu;
  const double C12 = C11 - 2 * C66;
  const double c3 = C12, c4 = C66, c2 = C13 - C12, c5 = C44 - C66;
  const double c1 = C33 - 2 * c2 - c3 - 2 * c4 - 4 * c5;
  static const int I[6][2] = {{0, 0}, {1, 1}, {2, 2}, {1, 2}, {0, 2}, {0, 1}};
  for (int v = 0; v < 6; v++)
    for (int u = 0; u < 6; u++) {
      const int i = I[v][0], j = I[v][1], k = I[u][0], l = I[u][1];
      const double dij = i == j, dkl = k == l, dik = i == k, djl = j == l, dil = i == l, djk = j == k;
      C6[6 * v + u] = c1 * n[i] * n[j] * n[k] * n[l] + c2 * (dij * n[k] * n[l] + n[i] * n[j] * dkl) +
                      c3 * dij * dkl + c4 * (dik * djl + dil * djk) +
                      c5 * (dik * n[j] * n[l] + dil * n[j] * n[k] + djk * n[i] * n[l] + djl * n[i] * n[k]);
    }
  double A[6][12]; /* Gauss-Jordan inverse with partial pivoting */
  for (int r = 0; r < 6; r++)
    for (int c = 0; c < 12; c++) A[r][c] = c < 6 ? C6[6 * r + c] : (c - 6 == r);
  for (int c = 0; c < 6; c++) {
    int piv = c;
    for (int r = c + 1; r < 6; r++)
      if (fabs(A[r][c]) > fabs(A[piv][c])) piv = r;
    if (!(fabs(A[piv][c]) > 0)) return NS_ERR_NUMERIC;
    for (int k = 0; k < 12; k++) {
      double t = A[c][k];
      A[c][k] = A[piv][k], A[piv][k] = t;
    }
    for (int r = 0; r < 6; r++) {
      if (r == c) continue;
      const double f = A[r][c] / A[c][c];
      for (int k = 0; k < 12; k++) A[r][k] -= f * A[c][k];
    }
  }
  for (int r = 0; r < 6; r++)
    for (int c = 0; c < 6; c++) C6[36 + 6 * r + c] = A[r][6 + c] / A[r][r];
  return NS_OK;
}
