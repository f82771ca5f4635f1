/* The membrane layer's return mapping (kernels/membrane_layer.c) against closed forms of J2
 * with linear hardening (small strain, radial return exact on proportional paths):
 * - uniaxial stress along the fibre: the in-plane lateral strain is the closed form's, the
 *   traction zero; the layer must give sigma_zz, sigma_ss = 0, eps_nn = eps_ss and ep;
 * - equibiaxial in-plane stretch under zero traction (plane stress);
 * - an incremental load-unload path: the residual plastic strain;
 * - the piezo eigenstrain alone: stress free, it enters eps_nn only, no yield;
 * - a through-thickness shear traction (elastic): eps_ns = tau / 2 mu;
 * - the paper's two-point table read as (stress, plastic strain), past its flat end;
 * - the layer-frame input (membrane_layer_input) of tensors rotated to a 30 degree normal.
 * Tolerances: the Newton solve is to 1e-13 of the modulus; the closed forms are exact for the
 * discrete update, so 1e-9 relative leaves round-off room only. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include <cmocka.h>

#include "nervesim/kernels/membrane_layer.h"
#include "nervesim/mech.h"

static MechMatK mat(double E, double nu, double sy, double H) {
  MechMaterial m;
  mech_material_default(&m);
  m.E_Pa = E, m.nu = nu;
  m.npts = 2, m.sy_Pa[0] = sy, m.ep[0] = 0, m.ep[1] = 10.0, m.sy_Pa[1] = sy + 10.0 * H;
  MechMatK k;
  assert_int_equal(mech_matk_from_material(&k, &m), NS_OK);
  return k;
}

#define CLOSE(a, b, tol) assert_true(fabs((a) - (b)) <= (tol))

/* uniaxial closed form: sigma and ep at axial strain e */
static void uniaxial(double E, double sy, double H, double e, double *s, double *ep) {
  *ep = E * e > sy ? (E * e - sy) / (E + H) : 0.0;
  *s = *ep > 0 ? sy + H * *ep : E * e;
}

static void test_uniaxial(void **st) {
  (void)st;
  const double E = 1e9, sy = 0.21e9, H = 0.44e9 / 0.65;
  const double nus[2] = {0.3, 0.499};
  for (int n = 0; n < 2; n++)
    for (int i = 1; i <= 8; i++) {
      const double nu = nus[n], e = 0.05 * i; /* 0.05 .. 0.4: elastic, then past 0.21 */
      MechMatK m = mat(E, nu, sy, H);
      double s, ep;
      uniaxial(E, sy, H, e, &s, &ep);
      const double lat = -nu * s / E - 0.5 * ep;
      LayerInput in = {{lat, e, 0}, {0, 0, 0}, 0};
      double ep6[6] = {0}, pe = 0;
      LayerResult r;
      assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
      CLOSE(r.sig[2], s, 1e-9 * s);
      CLOSE(r.sig[1], 0, 1e-9 * s);
      CLOSE(r.sig[0], 0, 1e-9 * s);
      CLOSE(r.eps[0], lat, 1e-9);
      CLOSE(pe, ep, 1e-9);
      CLOSE(ep6[2], ep, 1e-9);          /* plastic strain tensor: (-1/2, -1/2, 1) ep */
      CLOSE(ep6[0], -0.5 * ep, 1e-9);
      CLOSE(r.eel[2], s / E, 1e-9);
      if (e < sy / E) assert_true(pe == 0);
    }
}

static void test_equibiaxial(void **st) {
  (void)st;
  const double E = 1e9, nu = 0.45, sy = 0.21e9, H = 0.3e9;
  MechMatK m = mat(E, nu, sy, H);
  for (int i = 1; i <= 6; i++) {
    const double e = 0.06 * i;
    double ep = (e - sy * (1 - nu) / E) / (H * (1 - nu) / E + 0.5);
    if (ep < 0) ep = 0;
    const double s = ep > 0 ? sy + H * ep : E * e / (1 - nu);
    LayerInput in = {{e, e, 0}, {0, 0, 0}, 0};
    double ep6[6] = {0}, pe = 0;
    LayerResult r;
    assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
    CLOSE(r.sig[1], s, 1e-9 * s);
    CLOSE(r.sig[2], s, 1e-9 * s);
    CLOSE(pe, ep, 1e-9);
    CLOSE(r.eps[0], -2 * nu * s / E - ep, 1e-9); /* elastic Poisson part + plastic -ep */
  }
}

/* ten increments to e = 0.35, ten back to zero axial stress: residual plastic strain = ep(0.35) */
static void test_load_unload(void **st) {
  (void)st;
  const double E = 1e9, nu = 0.3, sy = 0.21e9, H = 0.44e9 / 0.65, emax = 0.35;
  MechMatK m = mat(E, nu, sy, H);
  double ep6[6] = {0}, pe = 0, s, ep;
  LayerResult r;
  for (int i = 1; i <= 10; i++) {
    uniaxial(E, sy, H, emax * i / 10, &s, &ep);
    LayerInput in = {{-nu * s / E - 0.5 * ep, emax * i / 10, 0}, {0, 0, 0}, 0};
    assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
  }
  uniaxial(E, sy, H, emax, &s, &ep);
  CLOSE(pe, ep, 1e-9);
  const double smax = s;
  for (int i = 9; i >= 0; i--) { /* elastic unloading: sigma = smax i/10 */
    const double si = smax * i / 10;
    LayerInput in = {{-nu * si / E - 0.5 * ep, si / E + ep, 0}, {0, 0, 0}, 0};
    assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
    CLOSE(r.sig[2], si, 1e-9 * smax);
  }
  CLOSE(pe, ep, 1e-9); /* no reverse yield */
  CLOSE(ep6[2], ep, 1e-9);
  CLOSE(r.eps[2], ep, 1e-9);
}

/* the piezo strain alone: 3 nm -> 2 nm, stress free (the thickness is traction free) */
static void test_piezo(void **st) {
  (void)st;
  MechMatK m = mat(1e9, 0.499, 0.21e9, 0.6e9);
  const double epz = log(2.0 / 3.0);
  LayerInput in = {{0, 0, 0}, {0, 0, 0}, epz};
  double ep6[6] = {0}, pe = 0;
  LayerResult r;
  assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
  CLOSE(r.eps[0], epz, 1e-12);
  for (int q = 0; q < 6; q++) CLOSE(r.sig[q], 0, 1e-3), CLOSE(r.eel[q], 0, 1e-12);
  assert_true(pe == 0);
  /* with an axial stretch on top the piezo part changes eps_nn only, never the stress */
  LayerInput a = {{-0.05, 0.1, 0}, {0, 0, 0}, 0}, b = a;
  b.e_pz = epz;
  LayerResult ra, rb;
  double e1[6] = {0}, p1 = 0, e2[6] = {0}, p2 = 0;
  assert_true(membrane_layer_update(&m, &a, e1, &p1, &ra) >= 0);
  assert_true(membrane_layer_update(&m, &b, e2, &p2, &rb) >= 0);
  CLOSE(rb.eps[0] - ra.eps[0], epz, 1e-12);
  for (int q = 0; q < 6; q++) CLOSE(rb.sig[q], ra.sig[q], 1e-6 * 1e9 * 1e-6);
  CLOSE(p2, p1, 1e-15);
}

static void test_shear_traction(void **st) {
  (void)st;
  const double E = 1e9, nu = 0.3, mu = E / (2 * (1 + nu));
  MechMatK m = mat(E, nu, 0.21e9, 0.6e9);
  LayerInput in = {{0, 0, 0}, {0, 2e7, -1e7}, 0};
  double ep6[6] = {0}, pe = 0;
  LayerResult r;
  assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
  CLOSE(r.eps[5], 2e7 / (2 * mu), 1e-12); /* 12 = ns */
  CLOSE(r.eps[4], -1e7 / (2 * mu), 1e-12); /* 13 = nz */
  CLOSE(r.eps[0], 0, 1e-12);
}

/* the paper's table as (stress, plastic strain): (0.21 GPa, 0), (0.65 GPa, 0.65), flat after */
static void test_paper_table(void **st) {
  (void)st;
  MechMaterial mm;
  mech_material_default(&mm);
  mm.nu = 0.3, mm.npts = 2, mm.sy_Pa[0] = 0.21e9, mm.sy_Pa[1] = 0.65e9, mm.ep[0] = 0,
  mm.ep[1] = 0.65;
  MechMatK m;
  assert_int_equal(mech_matk_from_material(&m, &mm), NS_OK);
  const double E = mm.E_Pa, nu = mm.nu, H = 0.44e9 / 0.65;
  for (int i = 0; i < 2; i++) {
    const double e = i ? 1.2 : 0.5; /* on the hardening segment, then on the flat end */
    double ep = (E * e - 0.21e9) / (E + H), s = 0.21e9 + H * ep;
    if (ep > 0.65) ep = e - 0.65e9 / E, s = 0.65e9;
    LayerInput in = {{-nu * s / E - 0.5 * ep, e, 0}, {0, 0, 0}, 0};
    double ep6[6] = {0}, pe = 0;
    LayerResult r;
    assert_true(membrane_layer_update(&m, &in, ep6, &pe, &r) >= 0);
    CLOSE(r.sig[2], s, 1e-9 * s);
    CLOSE(pe, ep, 1e-9);
  }
}

/* membrane_layer_input: layer-frame tensors rotated to the global frame and back, at a
 * normal 30 degrees off x */
static void test_input_frame(void **st) {
  (void)st;
  const double th = 0.5235987755982988, nx = cos(th), ny = sin(th);
  /* layer-frame tensors (n s z) */
  const double Ll[3][3] = {{0.1, 0.02, 0.03}, {0.02, -0.04, 0.05}, {0.03, 0.05, 0.2}};
  const double Sl[3][3] = {{1e6, 2e6, 3e6}, {2e6, 4e6, 5e6}, {3e6, 5e6, 6e6}};
  const double Q[3][3] = {{nx, -ny, 0}, {ny, nx, 0}, {0, 0, 1}}; /* columns n, s, z */
  double Lg[3][3] = {{0}}, Sg[3][3] = {{0}};
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++)
      for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
          Lg[i][j] += Q[i][a] * Ll[a][b] * Q[j][b], Sg[i][j] += Q[i][a] * Sl[a][b] * Q[j][b];
  const double L6[6] = {Lg[0][0], Lg[1][1], Lg[2][2], Lg[1][2], Lg[0][2], Lg[0][1]};
  const double S6[6] = {Sg[0][0], Sg[1][1], Sg[2][2], Sg[1][2], Sg[0][2], Sg[0][1]};
  LayerInput in;
  membrane_layer_input(nx, ny, L6, S6, -1e-9, 3e-9, &in);
  CLOSE(in.e_in[0], Ll[1][1], 1e-15);
  CLOSE(in.e_in[1], Ll[2][2], 1e-15);
  CLOSE(in.e_in[2], Ll[1][2], 1e-15);
  CLOSE(in.t_out[0], Sl[0][0], 1e-8);
  CLOSE(in.t_out[1], Sl[0][1], 1e-8);
  CLOSE(in.t_out[2], Sl[0][2], 1e-8);
  CLOSE(in.e_pz, log(2.0 / 3.0), 1e-15);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_uniaxial),   cmocka_unit_test(test_equibiaxial),
      cmocka_unit_test(test_load_unload), cmocka_unit_test(test_piezo),
      cmocka_unit_test(test_shear_traction), cmocka_unit_test(test_paper_table),
      cmocka_unit_test(test_input_frame),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
