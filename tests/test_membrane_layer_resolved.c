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
 * Asserted (make check: one bulk; soft | stiff, both nu 0.499): every diagonal component of the
 * total strain, the elastic axial strain and the equivalent plastic strain within 2 % of the
 * resolved layer's (measured 0.03-0.5 %: the layer's own pull on its neighbours, which the
 * interface model leaves out of the solid); elastic: no plastic strain in either; past yield:
 * the 1 nm thinning leaves PE unchanged in both. make verify adds h = 75, 100 nm, 8 layer
 * cells, and a Poisson mismatch across the interface (reported). The cut cell's own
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

#include "nervesim/kernels/couple.h"
#include "nervesim/kernels/membrane_layer.h"
#include "test_mech_util.h" /* grid, mechanics and the graded sizes */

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
  return tm_graded_sizes(s, MAXX, seg, h0, q, HB);
}

/* resolved axis: 25 nm cells outside [0.65, 0.80] um, graded to 4 layer cells */
static int fine_axis(double *x, int nlayer, int *ilo, int *ihi) {
  const double ga = 0.65e-6, gb = 0.80e-6, h0 = T0 / nlayer, xb = X_M - 0.5 * T0, xt = X_M + 0.5 * T0;
  double s[MAXX];
  int n = 0;
  for (int i = 0; i <= (int)lround(ga / HB); i++) x[n++] = i * HB;
  int m = graded(s, xb - ga, h0, 1.3);
  for (int k = m - 1; k >= 0; k--, n++) x[n] = x[n - 1] + s[k];
  x[n - 1] = xb, *ilo = n - 1;
  for (int k = 1; k <= nlayer; k++) x[n++] = xb + k * h0;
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

typedef struct {
  double stretch;
  double h;        /* interface model's cell (m); 0 = resolved */
  int nlayer;      /* resolved: cells across the layer */
  double dv_mV;    /* V - V_rest (100: the 1 nm thinning) */
  int two;         /* 1: soft ECM (5.2 MPa) on the left, stiff (1 GPa) on the right, both
                      elastic with nu 0.499 (the production ECM and ICM moduli); 2: the same
                      with nu 0.3 on the stiff side (a Poisson mismatch across the interface) */
} Case;

static void run(const Case *k, LayerState *out) {
  double x[MAXX + 1], y[2] = {0, LAT}, z[2] = {0, LAT};
  int nx, ilo, ihi;
  const int resolved = k->h == 0;
  const double stretch = k->stretch;
  if (resolved) {
    nx = fine_axis(x, k->nlayer, &ilo, &ihi);
  } else {
    nx = (int)lround(L_X / k->h);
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
  p.mat[NS_REGION_MYELIN] = p.mat[NS_REGION_ECM];              /* two: the stiff side */
  if (k->two) p.mat[NS_REGION_ECM].E_Pa = 5.2e6, p.mat[NS_REGION_ECM].nu = 0.499;
  if (k->two == 1) p.mat[NS_REGION_MYELIN].nu = 0.499;
  p.mixing = MECH_MIX_VOIGT;
  p.load.stretch = 1, p.load.end_displacement_m = stretch * LAT;
  p.load.on_s = 1e-3, p.load.off_s = 1.0, p.load.ramp_s = 0;
  p.qs_tol_force = 1e-9;
  uint8_t reg[MAXX];
  for (int i = 0; i < nx; i++)
    reg[i] = resolved && i >= ilo && i < ihi ? NS_REGION_ICM
             : k->two && (resolved ? i >= ihi : i >= ilo) ? NS_REGION_MYELIN : NS_REGION_ECM;
  MechState *st = NULL;
  NsError err = {{0}};
  assert_int_equal(mech_create(&st, &g, &p, reg, &err), NS_OK);
  if (k->two && !resolved) { /* the cut cell mixes the two sides by volume (Voigt) */
    double phi[MAXX] = {0};
    for (int i = ilo + 1; i < nx; i++) phi[i] = 1;
    phi[ilo] = (x[ilo + 1] - (X_M + 0.5 * T0)) / (x[ilo + 1] - x[ilo]);
    assert_int_equal(mech_set_fibre_fraction(st, phi, NULL, NULL, &err), NS_OK);
  }
  for (int kz = 0; kz <= 1; kz++)
    for (int j = 0; j <= 1; j++)
      for (int i = 0; i <= nx; i++) {
        unsigned m = (i == 0 ? 1u : 0u) | (j == 0 ? 2u : 0u);
        if (m) mech_constrain_node(st, grid_node_index(nx, 1, i, j, kz), m);
      }
  const ptrdiff_t cs = mech_cell_stride(st);
  double *eig = calloc((size_t)(6 * cs), sizeof(double)), vol[MAXX];
  for (int i = 0; i < nx; i++) vol[i] = g.hx[i] * LAT * LAT;
  const double dv = k->dv_mV, kappa = 0.01; /* mV, nm/mV: dt = -1 nm at 100 mV */
  if (resolved) {
    const double e = -kappa * dv * 1e-9 / T0; /* G(e): thins the free layer by exactly dt */
    for (int i = ilo; i < ihi; i++) eig[i] = e / (1 + 0.5 * e);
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
      const double w = 1.0 / (ihi - ilo), E = lmat.E_Pa, nu = lmat.nu;
      for (int a = 0; a < 3; a++) out->eps[a] += w * Lc[a];
      out->eel_zz += w * (Sc[2] - nu * (Sc[0] + Sc[1])) / E;
      out->pe += w * ep_c[i];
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

/* the largest relative difference of the layer model from the resolved layer over the
 * compared quantities (printed one by one) */
static double compare(const Case *kf, const Case *kc, LayerState *fo, LayerState *co) {
  LayerState f, c;
  run(kf, &f);
  run(kc, &c);
  const char *nm[3] = {"nn", "ss", "zz"};
  double worst = 0;
  char tag[96];
  static const char *KIND[3] = {"uniform", "soft|stiff", "soft|stiff nu 0.499|0.3"};
  snprintf(tag, sizeof tag, "%s | stretch %.0f %% | %.0f mV | h %.0f nm", KIND[kc->two],
           100 * kc->stretch, kc->dv_mV, kc->h * 1e9);
  for (int a = 0; a < 3; a++) {
    const double d = rel(c.eps[a], f.eps[a]);
    printf("LAYER| %s | eps_%s resolved %.6f layer model %.6f | diff %.3f %% |\n", tag, nm[a],
           f.eps[a], c.eps[a], 100 * d);
    worst = fmax(worst, d);
  }
  const double de = rel(c.eel_zz, f.eel_zz);
  printf("LAYER| %s | elastic eps_zz resolved %.6f layer model %.6f | diff %.3f %% |\n", tag,
         f.eel_zz, c.eel_zz, 100 * de);
  worst = fmax(worst, de);
  if (f.pe > 0) {
    const double dp = rel(c.pe, f.pe);
    printf("LAYER| %s | PE resolved %.6f layer model %.6f (cut cell %.6f) | diff %.3f %% |\n",
           tag, f.pe, c.pe, c.pe_cell, 100 * dp);
    worst = fmax(worst, dp);
  }
  printf("LAYER| %s | largest difference %.3f %% |\n", tag, 100 * worst);
  if (fo) *fo = f;
  if (co) *co = c;
  return worst;
}

static void test_elastic(void **s) {
  (void)s;
  const Case f = {0.05, 0, 4, 100, 0}, c = {0.05, 50e-9, 0, 100, 0};
  LayerState a, b;
  assert_true(compare(&f, &c, &a, &b) <= 0.02);
  assert_true(a.pe == 0 && b.pe == 0);
  assert_true(a.eps[0] < log(2.0 / 3.0) + 0.01); /* the thinning is in eps_nn */
}

/* past yield; and the thinning does not change the layer's plastic strain (the thickness is
 * traction free, so the through-thickness eigenstrain is stress free: AC cannot reach PE
 * through it), in the resolved layer and in the model alike */
static void test_past_yield(void **s) {
  (void)s;
  const Case f = {0.30, 0, 4, 100, 0}, c = {0.30, 50e-9, 0, 100, 0};
  LayerState a, b, a0, b0;
  assert_true(compare(&f, &c, &a, &b) <= 0.02);
  assert_true(a.pe > 0.01 && b.pe_cell == 0); /* the layer yields, its elastic bulk does not */
  Case f0 = f, c0 = c;
  f0.dv_mV = c0.dv_mV = 0;
  assert_true(compare(&f0, &c0, &a0, &b0) <= 0.02);
  printf("LAYER| PE with / without the 1 nm thinning: resolved %.6f / %.6f, layer model %.6f / "
         "%.6f |\n", a.pe, a0.pe, b.pe, b0.pe);
  assert_true(rel(a.pe, a0.pe) <= 0.002 && rel(b.pe, b0.pe) <= 1e-6);
}

/* a soft ECM (5.2 MPa) on one side, a stiff bulk (1 GPa) on the other, both nu 0.499 (the
 * production moduli), the cut cell mixed (Voigt). With a Poisson mismatch across the interface
 * (case 2, make verify only) the cut cell's centre strain averages two different lateral
 * strains and its hoop component misses the interface's by ~10 % (docs/model.md d1) */
static void test_two_materials(void **s) {
  (void)s;
  const double st[2] = {0.05, 0.30};
  for (int i = 0; i < 2; i++) {
    const Case f = {st[i], 0, 4, 100, 1}, c = {st[i], 50e-9, 0, 100, 1};
    assert_true(compare(&f, &c, NULL, NULL) <= 0.02);
  }
}

/* NS_VERIFY: the interface model's cell size and the resolved layer's own convergence */
static void test_sweep(void **s) {
  (void)s;
  if (!getenv("NS_VERIFY")) {
    printf("  (NS_VERIFY not set: the h and layer-cell sweep runs under make verify)\n");
    return;
  }
  const double hs[3] = {50e-9, 75e-9, 100e-9};
  for (int two = 0; two < 3; two++)
    for (int i = 0; i < 2; i++) {
      const double st = i ? 0.30 : 0.05;
      const Case f4 = {st, 0, 4, 100, two}, f8 = {st, 0, 8, 100, two};
      for (int j = 0; j < 3; j++) {
        const Case c = {st, hs[j], 0, 100, two};
        printf("SWEEP| case %d | stretch %.0f %% | h %.0f nm: %.3f %% |\n", two, 100 * st,
               hs[j] * 1e9, 100 * compare(&f4, &c, NULL, NULL));
      }
      printf("SWEEP| case %d | stretch %.0f %% | resolved 8 vs 4 layer cells: %.3f %% |\n", two,
             100 * st, 100 * compare(&f8, &f4, NULL, NULL));
    }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_elastic),
      cmocka_unit_test(test_past_yield),
      cmocka_unit_test(test_two_materials),
      cmocka_unit_test(test_sweep),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
