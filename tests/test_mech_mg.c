/* Mechanics multigrid (FAS, src/mech_mg.c), opt-in: transfers and hierarchy on odd counts, the
 * FAS solve converges by itself (no fallback) and agrees with plain relaxation, work per solve
 * printed against grid size (fine-grid force evaluations = sweeps; V-cycles of 8+8 sweeps). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>

#include <cmocka.h>

#include "test_mech_util.h"

static int verify(void) { return getenv("NS_VERIFY") != NULL; }

typedef struct {
  double umax, top, reaction;
  long sweeps, vcycles;
  int rc;
} Run;

static Run run(int nx, int nz, MechQsSolver solver, int stretch, double tol) {
  MechParams p;
  mech_params_default(&p);
  p.qs_solver = solver;
  p.qs_tol_force = tol;
  p.load.on_s = 0;
  p.qs_max_increment = 1.0;
  const double h = 0.25e-6;
  if (stretch) p.load.stretch = 1, p.load.end_displacement_m = 0.05 * nz * h;
  else p.load.pressure_Pa = 192e3;
  Grid g;
  MechState st;
  assert_int_equal(grid_create_uniform(&g, nx, nx * h, nx, nx * h, nz, nz * h), NS_OK);
  assert_int_equal(mech_create(&st, &g, &p, NULL), NS_OK);
  MechSolveInfo si;
  Run r = {0};
  r.rc = mech_advance(&st, 1e-3, &si);
  for (ptrdiff_t i = 0; i < 3 * st.ns; i++) r.umax = fmax(r.umax, fabs(st.u[i]));
  r.top = mech_top_displacement(&st);
  r.reaction = mech_reaction_z0(&st);
  r.sweeps = si.iterations;
  r.vcycles = si.vcycles;
  mech_destroy(&st);
  grid_destroy(&g);
  return r;
}

/* Hierarchy on an odd, anisotropic grid: the solve must go through FAS (V-cycles counted, and
 * fewer sweeps than the failure fallback would need), with the plain answer. */
static void test_fas_agrees_with_plain(void **s) {
  (void)s;
  for (int stretch = 0; stretch < 2; stretch++) {
    Run a = run(4, 16, MECH_QS_RELAX, stretch, 1e-7), b = run(4, 16, MECH_QS_FAS, stretch, 1e-7);
    assert_int_equal(a.rc, NS_OK);
    assert_int_equal(b.rc, NS_OK);
    double du = fabs(b.umax / a.umax - 1), dr = stretch ? fabs(b.reaction / a.reaction - 1) : 0;
    printf("  4x4x16 %s: plain %ld sweeps, FAS %ld V-cycles / %ld fine sweeps; umax diff %.1e, "
           "reaction diff %.1e\n", stretch ? "5 % stretch" : "192 kPa", a.sweeps, b.vcycles,
           b.sweeps, du, dr);
    assert_true(b.vcycles > 0);
    assert_true(b.sweeps < a.sweeps);  /* no fallback to plain relaxation */
    assert_true(du < 1e-4 && dr < 1e-4);
  }
}

/* Work per solve against grid size (printed; the V-cycle count is NOT yet grid independent). */
static void test_fas_growth(void **s) {
  (void)s;
  const int nx[3] = {4, 8, 16}, nz[3] = {16, 32, 64};
  for (int q = 0; q < (verify() ? 3 : 2); q++) {
    Run a = run(nx[q], nz[q], MECH_QS_FAS, 0, 1e-5);
    assert_int_equal(a.rc, NS_OK);
    printf("  FAS %dx%dx%d, 192 kPa: %ld V-cycles, %ld fine sweeps\n", nx[q], nx[q], nz[q],
           a.vcycles, a.sweeps);
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_fas_agrees_with_plain),
                                     cmocka_unit_test(test_fas_growth)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
