/* Interface-membrane verification (docs/design.md §2; tracker issue 5 item 6, issue 6 item 4).
 *
 * A planar slab along x, ECM | 3 nm membrane | ICM, one material (the membrane is "a thin layer
 * of the same material", docs/design.md §2), purely elastic, 1 GPa. The membrane thins by 1 nm (+100 mV
 * at 1 nm per 100 mV, docs/model.md d2), through the thickness only.
 * - Fine reference: a graded x grid that resolves the layer (4 cells across it, 8 in the
 *   verify-only convergence check, geometric growth to 25 nm bulk cells); the eigenstrain sits
 *   in the layer cells only.
 * - Interface model: a uniform grid of h = 50, 75, 100 nm; the membrane is a surface inside one
 *   cut cell and couple_piezo_eigenstrain (the production kernel) spreads its thinning over
 *   that cell: eig_xx = thickness change x area / cell volume.
 * Both share the lateral (y, z) grid, so only the through-thickness representation differs.
 * Compared: every displacement component on the planes 1 and 2 coarse cells from the cut cell
 * and on the far face (relative to |dt| = 1 nm), and the membrane's thickness change recovered
 * from the jump of normal displacement across the cut cell (fine: across the layer); reported
 * too: the areal strain the channels see (mech_sample_patches of the cut cell / a layer cell).
 *
 * Eigenstrain measure. The production update (Hughes-Winget midpoint, one increment per
 * eigenstrain change) reads an eigenstrain eig as the midpoint strain G = dF / (1 + dF/2): free,
 * a cell stretches by dF = eig / (1 - eig/2). With the literal eig = dt/t = -1/3 the resolved layer
 * thins by 0.857 nm, not 1 nm, so the fine layer gets eig = G(dt/t) = -0.4, which thins it by
 * exactly 1 nm. The cut cell's eig = dt/h is small, and the same reading makes the interface
 * model's jump short by the fraction (|dt|/2h) / (1 + |dt|/2h): 0.99 % at 50 nm, 0.50 % at 100 nm
 * (a second-order term, the same for increments that accumulate as a logarithmic strain). That
 * is the fine-coarse difference the 1D cases must show, asserted to solver accuracy.
 *
 * Configurations (boundary conditions through mech_constrain_node; z = 0 is always held in z
 * and the origin node is encastre):
 * - PM_STRAIN: both x faces held in x, lateral faces on rollers: uniaxial strain,
 *   sigma_xx = -M dt / L (M = E (1-nu) / ((1+nu)(1-2nu))).
 * - PM_STRESS: both x faces held in x, lateral faces free (y = 0, z = 0 symmetry planes):
 *   uniaxial stress, sigma_xx = -E dt / L, lateral strain -nu sigma / E.
 * - PM_FREE: only x = 0 held, lateral rollers: stress free, the far face moves by dt.
 * - PM_SMOOTH: 2D (plane strain, one z cell, 30 cells of 50 nm over 1.5 um in y): the thinning
 *   varies along the membrane as (1 + cos(pi y / Ly)) / 2 (as V does along a fibre), y faces on
 *   rollers, x = 0 clamped, x = L traction-free: shear and lateral strain, the far face tilts.
 * - PM_STRIP (verify only, reported, not asserted): as PM_SMOOTH with a sharp edge, the
 *   membrane active for y < 0.75 um only (a node of Ranvier next to myelin). The edge is a line
 *   singularity neither grid resolves (one 50 nm lateral cell), and the one-point layer cells
 *   hourglass there: the fine reference itself moves with the hourglass coefficient.
 * The 1D cases have a closed form for the model the code solves (the midpoint measure, one
 * increment, uniform Cauchy sigma_xx): a scalar equation in sigma, solved by bisection; its
 * linear-elastic limit is the textbook answer above.
 *
 * make check: nu = 0.49, h = 50 nm, PM_STRAIN, PM_STRESS, PM_FREE, PM_SMOOTH (~3 s). NS_VERIFY
 * (make verify): the table of docs/interface-verification.md, nu = 0.3, 0.49, 0.499 x h = 50,
 * 75, 100 nm, the finer fine grid, the literal eigenstrain, a 1 mV (linear) run, the solvers at
 * their default tolerance on the graded grids. */
#include "test_mech_interface_cases.h"

/* make check: the reduced set at nu = 0.49, h = 50 nm. */
static void test_interface_1d(void **s) {
  (void)s;
  const PmBc bcs[3] = {PM_STRAIN, PM_STRESS, PM_FREE};
  for (int b = 0; b < 3; b++) {
    PmRun fi, co;
    PmDiff d;
    pm_fine_vs_coarse(bcs[b], 0.49, 50e-9, &fi, &co, &d);
    pm_assert_1d(&fi, &co, &d);
    unmake(&fi.f), unmake(&co.f);
  }
}

static void test_interface_smooth(void **s) {
  (void)s;
  PmRun fi, co;
  PmDiff d;
  pm_fine_vs_coarse(PM_SMOOTH, 0.49, 50e-9, &fi, &co, &d);
  assert_true(d.du <= 0.02 && d.dth <= 0.02);
  unmake(&fi.f), unmake(&co.f);
}

/* NS_VERIFY: the full table (docs/interface-verification.md) and the solver report. */
static void test_interface_sweep(void **s) {
  (void)s;
  if (!verify()) {
    printf("  (NS_VERIFY not set: the nu x h sweep runs under make verify)\n");
    return;
  }
  const double *nus = PM_NUS, hs[3] = {50e-9, 75e-9, 100e-9};
  const PmBc bcs[5] = {PM_STRAIN, PM_STRESS, PM_FREE, PM_SMOOTH, PM_STRIP};
  printf("TABLE| case | nu | h (nm) | du 1 cell %% | du 2 cells %% | du far face %% | du max %% | "
         "thickness %% | raw jump %% | areal abs diff (of max) | fine vs closed form | "
         "fine vs linear %% |\n");
  for (int b = 0; b < 5; b++)
    for (int n = 0; n < 3; n++) {
      PmCase cf = pm_fine_case(bcs[b], nus[n]);
      PmRun fi;
      pm_solve(&fi, &cf);
      pm_print_run(&fi);
      assert_int_equal(fi.rc, NS_OK);
      PmClosed cl = {0};
      if (bcs[b] < PM_SMOOTH) pm_closed(&fi, &cl, NULL);
      for (int k = 0; k < 3; k++) {
        PmCase cc = cf;
        cc.h = hs[k];
        PmRun co;
        PmDiff d;
        pm_solve(&co, &cc);
        pm_print_run(&co);
        assert_int_equal(co.rc, NS_OK);
        pm_compare(&fi, &co, &d);
        pm_print_diff(&co, &d);
        char ex[64] = "-", lin[64] = "-";
        if (bcs[b] < PM_SMOOTH) {
          pm_assert_1d(&fi, &co, &d);
          snprintf(ex, sizeof ex, "%.1e", fmax(cl.err_u, cl.err_s));
          snprintf(lin, sizeof lin, "%.3f", 100 * fmax(cl.lin_s, cl.lin_t));
        } else if (bcs[b] == PM_SMOOTH) {
          assert_true(d.du <= 0.02 && d.dth <= 0.02);
        }
        printf("TABLE| %s | %.3f | %.0f | %.2f | %.2f | %.2f | %.2f | %.2f | %.2f | %.1e (%.1e) "
               "| %s | %s |\n",
               PM_NAME[bcs[b]], nus[n], hs[k] * 1e9, 100 * d.du1, 100 * d.du2, 100 * d.dfar,
               100 * d.du, 100 * d.dth, 100 * d.djump, d.dareal, d.areal_f, ex, lin);
        unmake(&co.f);
      }
      unmake(&fi.f);
    }
}

/* NS_VERIFY: the reference's own error and the side results quoted in the docs. */
static void test_interface_reference(void **s) {
  (void)s;
  if (!verify()) {
    printf("  (NS_VERIFY not set: the reference checks run under make verify)\n");
    return;
  }
  /* (a) fine-grid convergence: 8 layer cells and growth 1.15 against 4 and 1.3 */
  for (int b = PM_STRESS; b <= PM_STRIP; b++) {
    if (b == PM_FREE) continue;
    for (int n = 0; n < 2; n++) {
      const double nu = n ? 0.499 : 0.49;
      PmCase c4 = pm_fine_case((PmBc)b, nu), c8 = c4;
      c8.nlayer = 8, c8.q = 1.15;
      PmRun f4, f8;
      pm_solve(&f4, &c4);
      pm_solve(&f8, &c8);
      pm_print_run(&f8);
      assert_int_equal(f8.rc, NS_OK);
      double du = 0, dth = 0;  /* on the coarse-node planes and per column */
      const double xs[6] = {0.5e-6, 0.6e-6, 0.65e-6, 0.8e-6, 0.9e-6, PM_L};
      for (int p = 0; p < 6; p++) {
        const int i4 = pm_find(&f4.f.g, xs[p]), i8 = pm_find(&f8.f.g, xs[p]);
        for (int k = 0; k <= 1; k++)
          for (int j = 0; j <= f4.f.g.ny; j++)
            for (int c = 0; c < 3; c++)
              du = fmax(du, fabs(pm_u(&f4, c, i4, j, k) - pm_u(&f8, c, i8, j, k)) / 1e-9);
      }
      for (int j = 0; j < f4.f.g.ny; j++)
        dth = fmax(dth, fabs(pm_thickness(&f4, j, NULL) - pm_thickness(&f8, j, NULL)) / 1e-9);
      printf("REF| fine 4 cells/q 1.3 vs 8 cells/q 1.15 | %s | nu %.3f | du %.3f %% | "
             "thickness %.3f %% |\n",
             PM_NAME[b], nu, 100 * du, 100 * dth);
      if (b != PM_STRIP) assert_true(du <= 0.002 && dth <= 0.002);
      unmake(&f4.f), unmake(&f8.f);
    }
  }
  /* (b) the literal eig = -1/3 in the layer: the layer thins by 2/7 t = 0.857 nm */
  {
    PmCase c = pm_fine_case(PM_FREE, 0.49);
    c.literal = 1;
    PmRun f;
    pm_solve(&f, &c);
    const double t = pm_thickness(&f, 0, NULL);
    printf("REF| literal eig = -1/3, stress free | thinning %.4f nm (expected %.4f) |\n", t * 1e9,
           pm_dF(-1.0 / 3) * PM_T * 1e9);
    assert_true(fabs(t - pm_dF(-1.0 / 3) * PM_T) < 1e-4 * PM_T);
    unmake(&f.f);
  }
  /* (c) where the 2D difference comes from, at nu = 0.499: at 1 mV (linear regime) the
   * second-order shortfall vanishes; "smeared" is the fine grid with the eigenstrain spread over
   * the cut cell's extent as the interface model spreads it, so fine-smeared vs fine is the
   * smearing alone and coarse vs fine-smeared the coarse grid's own (bulk) error */
  for (int b = PM_FREE; b <= PM_STRIP; b++)
    for (int mv = 0; mv < 2; mv++)
      for (int k = 0; k < 2; k++) {
        PmCase cf = pm_fine_case((PmBc)b, 0.499), cc, cs;
        cf.dv_mV = mv ? 100.0 : 1.0;
        cc = cs = cf;
        cc.h = cs.smear_h = k ? 100e-9 : 50e-9;
        PmRun fi, co, sm;
        PmDiff d, dsm, dcs;
        pm_solve(&fi, &cf);
        pm_solve(&co, &cc);
        pm_solve(&sm, &cs);
        assert_int_equal(sm.rc, NS_OK);
        pm_compare(&fi, &co, &d);
        pm_compare_smeared(&fi, &sm, &co, &dsm, &dcs);
        printf("REF| %3.0f mV | %s | nu 0.499 | h %.0f | coarse vs fine du %.3f %% (1 cell %.3f, "
               "2 cells %.3f, far %.3f), thickness %.3f %% | smeared vs fine du %.3f %% "
               "(far %.3f) | coarse vs smeared du %.3f %% (far %.3f) |\n", cf.dv_mV, PM_NAME[b],
               cc.h * 1e9, 100 * d.du, 100 * d.du1, 100 * d.du2, 100 * d.dfar, 100 * d.dth,
               100 * dsm.du, 100 * dsm.dfar, 100 * dcs.du, 100 * dcs.dfar);
        unmake(&fi.f), unmake(&co.f), unmake(&sm.f);
      }
  /* (d) the solvers on the graded grids (and the production coarse grid) at the default
   * tolerance (1e-5), against the tight solution: evaluations, time, convergence, error */
  for (int b = PM_STRAIN; b <= PM_SMOOTH + 1; b++) {
    if (b == PM_FREE) continue;
    for (int n = 0; n < 3; n++)
      for (int sv = 0; sv < 3; sv++) {
        PmCase ct = pm_fine_case(b > PM_SMOOTH ? PM_SMOOTH : (PmBc)b, PM_NUS[n]), cd;
        if (b > PM_SMOOTH) { /* 2D at aspect ~1e3: 250 nm lateral cells, 8 across the layer */
          if (sv == 2 || n == 0) continue;
          ct.ny = 6, ct.nlayer = 8;
        }
        if (sv == 2) ct.h = 50e-9;  /* coarse, CG */
        cd = ct;
        cd.tol = 0;
        cd.solver = sv == 1 ? MECH_QS_RELAX : MECH_QS_CG;
        PmRun ft, fd;
        pm_solve(&ft, &ct);
        pm_solve(&fd, &cd);
        double du = 0;
        for (int i = 0; i <= fd.f.g.nx; i++)
          for (int j = 0; j <= fd.f.g.ny; j++)
            for (int c = 0; c < 3; c++)
              du = fmax(du, fabs(pm_u(&fd, c, i, j, 0) - pm_u(&ft, c, i, j, 0)) / 1e-9);
        printf("SOLVER| %s | %s | %s%s | nu %.3f | aspect %.0f | tol 1e-9: %ld evals %.2f s | "
               "tol 1e-5: %ld evals %.2f s %s | max |u - u_tight| %.2e of |dt| |\n",
               sv == 2 ? "coarse 50 nm" : "fine", sv == 1 ? "relax" : "cg", PM_NAME[ct.bc],
               ct.ny ? " (250 nm lateral, 8 layer cells)" : "",
               ct.nu, fd.aspect, ft.evals, ft.seconds,
               fd.evals, fd.seconds, fd.rc ? "NOT CONVERGED" : "converged", du);
        assert_int_equal(fd.rc, NS_OK);
        unmake(&ft.f), unmake(&fd.f);
      }
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_interface_1d),
      cmocka_unit_test(test_interface_smooth),
      cmocka_unit_test(test_interface_sweep),
      cmocka_unit_test(test_interface_reference),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
