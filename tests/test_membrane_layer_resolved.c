/* The membrane layer model against a resolved 3 nm layer (docs/model.md d1, "the membrane
 * layer's strain"; issue 14 item 2).
 *
 * A flat patch: a slab along x (1.5 um; one 0.5 um cell in y and z, so laterally uniform),
 * bulk | 3 nm membrane at x = 0.73 um | bulk. The bulk is elastic (E = 1 GPa, nu 0.3), the
 * membrane is the fibre's J2 law (E = 1 GPa, nu 0.45, the paper's table (0.21 GPa, 0),
 * (0.65 GPa, 0.65)), so that the layer is constrained in-plane by a different material and,
 * past yield, by one that stays elastic. Rollers on x = 0, y = 0, z = 0; x = L and y = L free;
 * z = L driven (axial stretch). Stage 1: the membrane thins by 1 nm (+100 mV at 1 nm per
 * 100 mV); stage 2: the stretch, 5 % (elastic) or 30 % (past yield), applied at once.
 * - Resolved: a graded x grid, 4 cells of 0.75 nm across the layer (25 nm bulk cells,
 *   geometric growth 1.3), the layer cells carry the membrane's law and the thinning (as the
 *   midpoint eigenstrain G(-1/3) = -0.4, which thins a free layer by exactly 1 nm: see
 *   tests/test_mech_interface.c). The layer's strain is the mean over its cells of the log
 *   strain 1/2 ln(F F^T), its plastic strain the cells' equivalent plastic strain.
 * - Layer model: a uniform 50 nm grid of bulk only, the thinning through the production kernel
 *   (couple_piezo_eigenstrain, one patch in the cut cell), then the production layer input
 *   (membrane_layer_input of the cut cell's log strain and stress) and return after each
 *   stage, as src/sim_mech.c does after each solve.
 * Asserted: every diagonal component of the total strain, the elastic axial strain and the
 * equivalent plastic strain within 2 % of the resolved layer's (the brief's bound; the model
 * error is the layer's share t/L of the slab's stiffness, ~0.2 %, and the one-point midpoint
 * integration of the stretch); elastic: no plastic strain in either. The cut cell's own
 * plastic strain (the measure before, membrane.layer_strain = false) is printed beside it:
 * the bulk stays elastic, so it misses the layer's yield entirely. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "nervesim/grid.h"
#include "nervesim/kernels/couple.h"
#include "nervesim/kernels/membrane_layer.h"
#include "nervesim/mech.h"

#define L_X 1.5e-6
#define X_M 0.73e-6
#define T0 3e-9
#define HB 25e-9
#define LAT 0.5e-6
#define MAXX 256

typedef struct {
  double eps[3];   /* nn ss zz total */
  double eel_zz;   /* elastic axial */
  double pe;       /* equivalent plastic */
  double pe_cell;  /* the cut cell's own (layer model runs) */
} LayerState;

static int graded(double *s, double seg, double h0, double q) {
  int m = 0;
  double sum = 0, h = h0;
  while (sum < seg && m < MAXX) {
    s[m++] = fmin(h, HB);
    sum += s[m - 1];
    h *= q;
  }
  for (int k = 0; k < m; k++) s[k] *= seg / sum;
  return m;
}

/* resolved axis: 25 nm cells outside [0.65, 0.80] um, graded to 4 layer cells */
static int fine_axis(double *x, int *ilo, int *ihi) {
  const double ga = 0.65e-6, gb = 0.80e-6, h0 = T0 / 4, xb = X_M - 0.5 * T0, xt = X_M + 0.5 * T0;
  double s[MAXX];
  int n = 0;
  for (int i = 0; i <= (int)lround(ga / HB); i++) x[n++] = i * HB;
  int m = graded(s, xb - ga, h0, 1.3);
  for (int k = m - 1; k >= 0; k--, n++) x[n] = x[n - 1] + s[k];
  x[n - 1] = xb, *ilo = n - 1;
  for (int k = 1; k <= 4; k++) x[n++] = xb + k * h0;
  x[n - 1] = xt, *ihi = n - 1;
  m = graded(s, gb - xt, h0, 1.3);
  for (int k = 0; k < m; k++, n++) x[n] = x[n - 1] + s[k];
  x[n - 1] = gb;
  for (int i = 1; i <= (int)lround((L_X - gb) / HB); i++) x[n++] = gb + i * HB;
  x[n - 1] = L_X;
  return n - 1;
}

static MechMaterial membrane_law(void) {
  MechMaterial m;
  mech_material_default(&m);
  m.nu = 0.45, m.npts = 2, m.sy_Pa[0] = 0.21e9, m.ep[0] = 0, m.sy_Pa[1] = 0.65e9, m.ep[1] = 0.65;
  return m;
}

/* resolved = 1: the graded grid; 0: the 50 nm interface model with the layer return */
static void run(int resolved, double stretch, LayerState *out) {
  double x[MAXX + 1], y[2] = {0, LAT}, z[2] = {0, LAT};
  int nx, ilo, ihi;
  if (resolved) {
    nx = fine_axis(x, &ilo, &ihi);
  } else {
    nx = 30;
    for (int i = 0; i <= nx; i++) x[i] = i * (L_X / nx);
    ilo = (int)floor(X_M / (L_X / nx)), ihi = ilo + 1;
  }
  Grid g;
  assert_int_equal(grid_create(&g, nx, x, 1, y, 1, z), NS_OK);
  MechParams p;
  mech_params_default(&p);
  p.mat[NS_REGION_ECM] = membrane_law();
  p.mat[NS_REGION_ECM].nu = 0.3, p.mat[NS_REGION_ECM].npts = 0; /* the bulk: elastic */
  p.mat[NS_REGION_ICM] = membrane_law();                       /* the layer's law */
  p.load.stretch = 1, p.load.end_displacement_m = stretch * LAT;
  p.load.on_s = 1e-3, p.load.off_s = 1.0, p.load.ramp_s = 0;
  p.qs_tol_force = 1e-9;
  uint8_t reg[MAXX];
  for (int i = 0; i < nx; i++) reg[i] = resolved && i >= ilo && i < ihi ? NS_REGION_ICM : NS_REGION_ECM;
  MechState *st = NULL;
  NsError err = {{0}};
  assert_int_equal(mech_create(&st, &g, &p, reg, &err), NS_OK);
  for (int k = 0; k <= 1; k++)
    for (int j = 0; j <= 1; j++)
      for (int i = 0; i <= nx; i++) {
        unsigned m = (i == 0 ? 1u : 0u) | (j == 0 ? 2u : 0u);
        if (m) mech_constrain_node(st, grid_node_index(nx, 1, i, j, k), m);
      }
  const ptrdiff_t cs = mech_cell_stride(st);
  double *eig = calloc((size_t)(6 * cs), sizeof(double)), vol[MAXX];
  for (int i = 0; i < nx; i++) vol[i] = g.hx[i] * LAT * LAT;
  const double dv = 100.0, kappa = 0.01; /* mV, nm/mV: dt = -1 nm */
  if (resolved) {
    for (int i = ilo; i < ihi; i++) eig[i] = -0.4; /* G(-1/3): thins the free layer by 1 nm */
  } else {
    const int32_t cell = ilo;
    const double pnx = 1, pny = 0, area = LAT * LAT, w = 1, V = -65 + dv, Vr = -65;
    couple_piezo_eigenstrain(1, &cell, &pnx, &pny, &area, &w, &V, &Vr, kappa, vol, cs, eig);
  }
  assert_int_equal(mech_set_eigenstrain(st, eig, cs), NS_OK);
  free(eig);
  MechMatK lm;
  MechMaterial lmat = membrane_law();
  assert_int_equal(mech_matk_from_material(&lm, &lmat), NS_OK);
  double ep6[6] = {0}, pe = 0, dt = -kappa * dv * 1e-9;
  LayerResult r;
  memset(&r, 0, sizeof r);
  const double ts[2] = {0.5e-3, 2e-3}; /* thinning alone, then the stretch */
  for (int s = 0; s < 2; s++) {
    MechSolveInfo info;
    int rc = mech_advance(st, ts[s], &info);
    if (rc) printf("    (%s)\n", mech_error(st)->msg);
    assert_int_equal(rc, NS_OK);
    if (!resolved) {
      double Lc[6], Sc[6];
      mech_cell_log_strain(st, ilo, Lc);
      mech_cell_stress(st, ilo, Sc);
      LayerInput in;
      membrane_layer_input(1, 0, Lc, Sc, dt, T0, &in);
      assert_true(membrane_layer_update(&lm, &in, ep6, &pe, &r) >= 0);
    }
  }
  memset(out, 0, sizeof *out);
  if (resolved) {
    double ep_c[MAXX], vm[MAXX];
    mech_cell_outputs(st, ep_c, vm);
    for (int i = ilo; i < ihi; i++) { /* a 1D layer: its cells' mean */
      double Lc[6], Sc[6];
      mech_cell_log_strain(st, i, Lc);
      mech_cell_stress(st, i, Sc);
      for (int a = 0; a < 3; a++) out->eps[a] += 0.25 * Lc[a];
      const double E = lmat.E_Pa, nu = lmat.nu;
      out->eel_zz += 0.25 * (Sc[2] - nu * (Sc[0] + Sc[1])) / E;
      out->pe += 0.25 * ep_c[i];
    }
  } else {
    for (int a = 0; a < 3; a++) out->eps[a] = r.eps[a];
    out->eel_zz = r.eel[2], out->pe = pe;
    double ep_c[MAXX], vm[MAXX];
    mech_cell_outputs(st, ep_c, vm);
    out->pe_cell = ep_c[ilo];
  }
  mech_destroy(st);
  grid_destroy(&g);
}

static double rel(double a, double b) { return fabs(a - b) / fabs(b); }

static void compare(double stretch, int plastic) {
  LayerState f, c;
  run(1, stretch, &f);
  run(0, stretch, &c);
  const char *nm[3] = {"nn", "ss", "zz"};
  double worst = 0;
  for (int a = 0; a < 3; a++) {
    const double d = rel(c.eps[a], f.eps[a]);
    printf("LAYER| stretch %.0f %% | eps_%s resolved %.6f layer model %.6f | diff %.3f %% |\n",
           100 * stretch, nm[a], f.eps[a], c.eps[a], 100 * d);
    worst = fmax(worst, d);
  }
  const double de = rel(c.eel_zz, f.eel_zz);
  printf("LAYER| stretch %.0f %% | elastic eps_zz resolved %.6f layer model %.6f | diff %.3f %% |\n",
         100 * stretch, f.eel_zz, c.eel_zz, 100 * de);
  worst = fmax(worst, de);
  if (plastic) {
    const double dp = rel(c.pe, f.pe);
    printf("LAYER| stretch %.0f %% | PE resolved %.6f layer model %.6f (cut cell %.6f) | diff "
           "%.3f %% |\n", 100 * stretch, f.pe, c.pe, c.pe_cell, 100 * dp);
    worst = fmax(worst, dp);
    assert_true(f.pe > 0.01); /* the case does test past yield */
  } else {
    assert_true(f.pe == 0 && c.pe == 0);
  }
  printf("LAYER| stretch %.0f %% | largest difference %.3f %% (bound 2 %%) |\n", 100 * stretch,
         100 * worst);
  assert_true(worst <= 0.02);
  /* the thinning is in the through-thickness strain: ln(2/3) plus the Poisson part */
  assert_true(f.eps[0] < log(2.0 / 3.0) + 0.01);
}

static void test_elastic(void **s) {
  (void)s;
  compare(0.05, 0);
}

static void test_past_yield(void **s) {
  (void)s;
  compare(0.30, 1);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_elastic),
      cmocka_unit_test(test_past_yield),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
