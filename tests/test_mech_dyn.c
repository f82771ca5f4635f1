/* Dynamic mechanics: wave speeds (dilatational with lateral rollers, bar with free faces),
 * energy balance, a step 5 % above the stable limit (refused; detected when forced), and
 * the dynamic mode run to rest against the quasi-static solution. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>

#include <cmocka.h>

#include "test_mech_util.h"

/* Elastic bar along z driven at z = L by a ramped end displacement. rollers = 1: lateral
 * faces on rollers (uniaxial strain, dilatational speed). */
static void bar(Fix *f, int nxy, double w, int nz, double L, double nu, int rollers, double tr) {
  MechParams p;
  tm_params_uniform(&p);
  p.mode = MECH_DYNAMIC;
  for (int r = 0; r < 3; r++) p.mat[r].nu = nu, p.mat[r].npts = 0;
  p.load.stretch = 1, p.load.end_displacement_m = 1e-4 * L;
  p.load.on_s = 0, p.load.ramp_s = tr, p.load.off_s = 1.0;
  p.history_stride = 1;
  assert_int_equal(grid_create_uniform(&f->g, nxy, w, nxy, w, nz, L), NS_OK);
  assert_int_equal(mech_create(&f->st, &f->g, &p, NULL, NULL), NS_OK);
  if (rollers)
    for (int k = 0; k <= nz; k++)
      for (int j = 0; j <= nxy; j++)
        for (int i = 0; i <= nxy; i++) {
          unsigned m = (i == 0 || i == nxy ? 1u : 0u) | (j == 0 || j == nxy ? 2u : 0u);
          if (m) mech_constrain_node(f->st, grid_node_index(nxy, nxy, i, j, k), m);
        }
}

/* Time at which uz at height k first reaches half the end displacement (linear interp.). */
static double half_time(Fix *f, int k, double dt_max, double t_max) {
  MechState *st = f->st;
  ptrdiff_t n = grid_node_index(f->g.nx, f->g.ny, 0, 0, k);
  double target = 0.5 * st->p.load.end_displacement_m, t0 = st->load.time_s, u0 = st->fld.u[2 * st->ns + n];
  while (st->load.time_s < t_max) {
    MechSolveInfo si;
    assert_int_equal(mech_advance(st, st->load.time_s + dt_max, &si), NS_OK);
    double u1 = st->fld.u[2 * st->ns + n];
    if (u1 >= target) return t0 + (st->load.time_s - t0) * (target - u0) / (u1 - u0);
    t0 = st->load.time_s, u0 = u1;
  }
  return NAN;
}

static void wave(int rollers) {
  const int nz = 200;
  const double L = 20e-6, h = L / nz, nu = rollers ? 0.49 : 0.3;
  Fix f;
  double w = rollers ? h : L / 40;
  int nxy = rollers ? 1 : 2;
  MechMatK k;
  MechMaterial m;
  mech_material_default(&m);
  m.nu = nu;
  mech_matk_from_material(&k, &m);
  double E = m.E_Pa, cd = sqrt((k.lam + 2 * k.mu) / k.rho), c0 = sqrt(E / k.rho);
  double c = rollers ? cd : c0, tr = (rollers ? 10 : 40) * h / c;
  bar(&f, nxy, w, nz, L, nu, rollers, tr);
  double dt = 0.5 * h / cd, tmax = 2 * L / c;
  double t1 = half_time(&f, 3 * nz / 4, dt, tmax), t2 = half_time(&f, nz / 4, dt, tmax);
  double speed = 0.5 * L / (t2 - t1);
  MechEnergies e;
  mech_energies(f.st, &e);
  printf("  %s: measured %.1f m/s, expected %.1f m/s (error %.2f %%); steps %ld, dt %.3g s; "
         "energy balance %.2e of W_ext (KE %.2e, E_int %.2e, visc %.2e J)\n",
         rollers ? "dilatational (rollers, nu 0.49)" : "bar (free faces, nu 0.3)", speed, c,
         100 * (speed / c - 1), f.st->dyn.steps, f.st->dyn.dt_s, e.balance / e.external, e.kinetic, e.internal,
         e.viscous);
  assert_true(fabs(speed / c - 1) < 0.02);
  assert_true(fabs(e.balance) < 0.01 * e.external);
  unmake(&f);
}

static void test_wave_dilatational(void **s) {
  (void)s;
  wave(1);
}
static void test_wave_bar(void **s) {
  (void)s;
  wave(0);
}

static void test_step_above_limit(void **s) {
  (void)s;
  Fix f;
  const int nz = 40;
  const double L = 4e-6, h = L / nz;
  bar(&f, 1, h, nz, L, 0.49, 1, 5 * h / 4000.0);
  MechStepReport rep;
  mech_stable_step_report(f.st, 1e-7, 50.0, &rep);
  mech_report_print(stdout, &rep, MECH_DYNAMIC);
  double lim = rep.dt_element_s * rep.dt_bulkvisc_factor;
  f.st->p.dt_fixed_s = 1.05 * lim;
  MechSolveInfo si;
  int rc = mech_advance(f.st, 50 * lim, &si);
  printf("  refused: rc %d, %s\n", rc, f.st->diag.err.msg);
  assert_int_equal(rc, NS_ERR_INPUT);
  f.st->p.allow_unstable = 1;  /* forced: the run must blow up and be caught */
  rc = mech_advance(f.st, 2000 * lim, &si);
  printf("  forced: rc %d after %ld steps, %s\n", rc, f.st->dyn.steps, f.st->diag.err.msg);
  assert_int_equal(rc, NS_ERR_NUMERIC);
  assert_non_null(strstr(f.st->diag.err.msg, "t = "));
  assert_non_null(strstr(f.st->diag.err.msg, "x the element stable limit"));
  unmake(&f);
  /* and at 0.95 of the limit the same run is stable */
  bar(&f, 1, h, nz, L, 0.49, 1, 5 * h / 4000.0);
  f.st->p.dt_fixed_s = 0.95 * lim;
  rc = mech_advance(f.st, 2000 * lim, &si);
  printf("  0.95 x limit: rc %d after %ld steps\n", rc, f.st->dyn.steps);
  assert_int_equal(rc, NS_OK);
  unmake(&f);
}

/* Dynamic run to rest vs quasi-static: block with a soft cylindrical ICM, 10 % stretch ramped
 * slowly; the reaction and the width averaged over the last periods agree within 1 %. */
static void test_dynamic_vs_static(void **s) {
  (void)s;
  double res[2][2] = {{0, 0}, {0, 0}};
  for (int mode = 0; mode < 2; mode++) {
    MechParams p;
    tm_params_uniform(&p);
    p.mode = mode ? MECH_DYNAMIC : MECH_QUASISTATIC;
    p.mat[1].E_Pa = 0.4e9;
    const double L = 2e-6, T = 4 * L / 1000.0;  /* ~ period of the first axial mode */
    p.load.stretch = 1, p.load.end_displacement_m = 0.1 * L;
    p.load.on_s = 0, p.load.ramp_s = 40 * T, p.load.off_s = 1.0;
    p.qs_max_increment = 0.05;
    Fix f;
    assert_int_equal(grid_create_uniform(&f.g, 4, 1e-6, 4, 1e-6, 8, L), NS_OK);
    uint8_t *reg = calloc((size_t)f.g.ncell, 1);
    for (ptrdiff_t c = 0; c < f.g.ncell; c++) {
      int i, j, k;
      grid_cell_ijk(&f.g, c, &i, &j, &k);
      reg[c] = (i == 1 || i == 2) && (j == 1 || j == 2);
    }
    assert_int_equal(mech_create(&f.st, &f.g, &p, reg, NULL), NS_OK);
    free(reg);
    MechSolveInfo si;
    const ptrdiff_t nmid = grid_node_index(4, 4, 4, 2, 4);
    if (!mode) {
      int rc = mech_advance(f.st, 41 * T, &si);
      if (rc) printf("  %s\n", f.st->diag.err.msg);
      assert_int_equal(rc, NS_OK);
      res[0][0] = mech_reaction_z0(f.st);
      res[0][1] = f.st->fld.u[nmid];
    } else {
      int rc = mech_advance(f.st, 41 * T, &si);
      if (rc) printf("  %s\n", f.st->diag.err.msg);
      assert_int_equal(rc, NS_OK);
      double R = 0, U = 0;
      int n = 0;
      for (int q = 1; q <= 200; q++, n++) {  /* average over 4 periods */
        rc = mech_advance(f.st, 41 * T + q * 4 * T / 200, &si);
        if (rc) printf("  call %d: %s\n", q, f.st->diag.err.msg);
        assert_int_equal(rc, NS_OK);
        R += mech_reaction_z0(f.st);
        U += f.st->fld.u[nmid];
      }
      res[1][0] = R / n, res[1][1] = U / n;
      MechEnergies e;
      mech_energies(f.st, &e);
      printf("  dynamic: %ld steps, KE/E_int %.2e, balance %.2e\n", f.st->dyn.steps, e.kinetic / e.internal,
             e.balance / e.external);
    }
    unmake(&f);
  }
  double dR = res[1][0] / res[0][0] - 1, dU = res[1][1] / res[0][1] - 1;
  printf("  reaction QS %.5e N, dynamic %.5e N (%.3f %%); lateral u QS %.5e, dyn %.5e (%.3f %%)\n",
         res[0][0], res[1][0], 100 * dR, res[0][1], res[1][1], 100 * dU);
  assert_true(fabs(dR) < 0.01 && fabs(dU) < 0.01);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_wave_dilatational), cmocka_unit_test(test_wave_bar),
      cmocka_unit_test(test_step_above_limit), cmocka_unit_test(test_dynamic_vs_static)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
