/* Dynamic mechanics energy accounting (src/mech/dyn.c): the balance
 *   W_ext = E_kin + E_int + D_bv + E_hg   (E_int = elastic stored + plastic dissipated)
 * to 0.1 % of the largest external work at every history row, on a ringing bar, a plastic
 * impact and a follower-pressure step, with the step cut at uneven call times (variable step);
 * the sign of every term that has one; each term large enough here that dropping it or
 * flipping its sign breaks the balance (so the balance test can fail); the reactions at both
 * ends; and mechanics.history_stride honoured exactly with whole steps. Cheap sizes; the
 * scenes of docs/dynamics-verification.md are the full-size versions.
 * White-box (test_mech_util.h): reads the step count and the history of the state. */
#include "ns_test.h"

#include <stdio.h>

#include "test_mech_util.h"

#define TOL 1e-3 /* the balance target, of max |W_ext| */

/* Bar 2 x 2 x nz cells (0.2 um square, 4 um long), nu 0.49, free lateral faces, driven at
 * z = L by strain eps over ramp tr (stretch), or a lateral follower pressure step. */
static void make_bar(Fix *f, int nz, double eps, double tr, double pressure, int plastic) {
  MechParams p;
  mech_params_default(&p);
  p.mode = MECH_DYNAMIC;
  const double L = 4e-6;
  for (int r = 0; r < NS_NREGION; r++) {
    p.mat[r].nu = 0.49;
    if (!plastic) p.mat[r].npts = 0;
  }
  p.load.on_s = 0, p.load.ramp_s = tr, p.load.off_s = 1.0;
  if (pressure > 0) {
    p.load.pressure_Pa = pressure;
  } else {
    p.load.stretch = 1, p.load.end_displacement_m = eps * L;
  }
  p.hourglass_coef = 0.1; /* enough hourglass work to be seen by the balance */
  p.history_stride = 1;
  /* the stiff springs raise the highest frequency above the l / c_d estimate: at the default
   * dt_safety 0.9 this bar is unstable (the detector, src/mech/dyn.c, says so) */
  p.dt_safety = 0.7;
  assert_int_equal(grid_create_uniform(&f->g, 2, 0.2e-6, 2, 0.2e-6, nz, L), NS_OK);
  assert_int_equal(mech_create(&f->st, &f->g, &p, NULL, NULL), NS_OK);
}

/* Advance to t_end in calls of uneven length. whole = 1: as the driver runs it (whole steps,
 * the last one cut to t_end); 0: every call's last step is cut to its time, so that the step
 * varies by large factors from step to step. */
static void run_uneven(Fix *f, double t_end, int whole) {
  double t = 0;
  MechSolveInfo si;
  f->st->p.t_final_s = whole ? t_end : 0.0;
  for (int q = 0; t < t_end; q++) {
    t = fmin(t_end, t + (0.3 + 0.9 * (q % 5)) * 2e-11);
    int rc = mech_advance(f->st, t, &si);
    if (rc) printf("  %s\n", f->st->diag.err.msg);
    assert_int_equal(rc, NS_OK);
  }
}

typedef struct {
  double wmax, bal, conv, conv_end, kin_min, int_min, vis_min, hg_min, ext_min, pl_drop;
  double fin[MECH_H_NCOL];
} Summary;

/* Scan the history: the worst balance and the smallest value of each term (of max W_ext).
 * Signs are checked after the first 50 steps, the start-up transient of the cut-off modes (a
 * load started from rest rings the first cell layer at the highest mesh frequency, where the
 * discrete works of stress and hourglass swing about zero; src/mech/dyn.c's energy grace). */
static Summary scan(const MechHistory *h) {
  Summary s = {0};
  for (ptrdiff_t i = 0; i < h->n; i++) s.wmax = fmax(s.wmax, fabs(h->w_external_J[i]));
  assert_true(s.wmax > 0);
  s.kin_min = s.int_min = s.vis_min = s.hg_min = s.ext_min = INFINITY;
  for (ptrdiff_t i = 0; i < h->n; i++) {
    double lhs = h->e_kinetic_J[i] + h->e_internal_J[i] + h->e_viscous_J[i] + h->e_hourglass_J[i];
    assert_close(h->e_balance_J[i], h->w_external_J[i] - (lhs - h->e_jump_J[i]), 1e-12 * s.wmax);
    assert_true(h->e_kinetic_J[i] >= 0 && h->e_jump_J[i] >= 0 && h->e_elastic_J[i] >= 0);
    s.bal = fmax(s.bal, fabs(h->e_balance_J[i]) / s.wmax);
    s.conv = fmax(s.conv, fabs(h->w_external_J[i] - lhs) / s.wmax);
    if (i > 0) s.pl_drop = fmax(s.pl_drop, (h->e_plastic_J[i - 1] - h->e_plastic_J[i]) / s.wmax);
    if (h->iterations[i] <= 50) continue;
    s.kin_min = fmin(s.kin_min, h->e_kinetic_J[i] / s.wmax);
    s.int_min = fmin(s.int_min, h->e_internal_J[i] / s.wmax);
    s.vis_min = fmin(s.vis_min, h->e_viscous_J[i] / s.wmax);
    s.hg_min = fmin(s.hg_min, h->e_hourglass_J[i] / s.wmax);
    s.ext_min = fmin(s.ext_min, h->w_external_J[i] / s.wmax);
  }
  for (int q = 0; q < MECH_H_NCOL; q++) s.fin[q] = h->col[q][h->n - 1];
  s.conv_end = s.fin[MECH_H_EJUMP] / s.wmax;
  return s;
}

/* The checks every case shares: balance, signs, and that each named term matters. */
static void check(const char *name, const MechHistory *h, int need_plastic) {
  Summary s = scan(h);
  const double *e = s.fin;
  printf("  %s: %td rows; balance max %.2e of max W_ext (with the integer-step kinetic energy: "
         "max %.2e, final %.2e); final W_ext %.4e J = KE %.4e - jump %.3e + E_int %.4e (elastic "
         "%.4e, plastic %.4e) + bv %.4e + hg %.4e J\n", name, h->n, s.bal, s.conv, s.conv_end,
         e[MECH_H_WEXT], e[MECH_H_EKIN], e[MECH_H_EJUMP], e[MECH_H_EINT], e[MECH_H_EEL],
         e[MECH_H_EPL], e[MECH_H_EVISC], e[MECH_H_EHG]);
  printf("    after 50 steps, minima of max W_ext: KE %.2e, E_int %.2e, hg %.2e, W_ext %.2e, "
         "bv %.2e; largest plastic drop %.2e\n", s.kin_min, s.int_min, s.hg_min, s.ext_min,
         s.vis_min, s.pl_drop);
  assert_true(s.bal <= TOL);
  /* signs: stress work (stored + dissipated), hourglass energy, bulk-viscous dissipation and
   * the work of a monotone pull are not negative; plastic dissipation never decreases */
  const double eps = 1e-9;
  assert_true(s.int_min >= -eps && s.ext_min >= -eps && s.vis_min >= -eps);
  assert_true(s.hg_min >= -0.1 * TOL); /* the work of the springs: 1/2 k q^2 on a uniform step */
  assert_true(s.pl_drop <= eps);
  /* the split: elastic stored + plastic dissipated = stress work (measured apart) */
  assert_close(e[MECH_H_EEL] + e[MECH_H_EPL], e[MECH_H_EINT], 0.02 * e[MECH_H_EINT]);
  /* power: each term is more than 3x the tolerance, so a missing term or a flipped sign
   * breaks the balance */
  const double W = s.wmax;
  assert_true(e[MECH_H_EKIN] > 3 * TOL * W);
  assert_true(e[MECH_H_EINT] > 3 * TOL * W);
  assert_true(e[MECH_H_EVISC] > 3 * TOL * W);
  assert_true(e[MECH_H_EHG] > 3 * TOL * W);
  if (need_plastic) assert_true(e[MECH_H_EPL] > 0.05 * W);
}

/* Small-strain ringing: 0.1 % over a ramp of ~1/4 period, two periods rung. */
static void test_ringing(void **state) {
  (void)state;
  Fix f;
  const double T = 4 * 4e-6 / 1000.0; /* twice the first axial period 2 L / c_bar (ends held) */
  make_bar(&f, 40, 1e-3, T / 4, 0, 0);
  run_uneven(&f, 2 * T, 1);
  check("ringing", mech_history(f.st), 0);
  unmake(&f);
}

/* Plastic impact: 30 % over a quarter period, the loaded end yields. */
static void test_plastic_impact(void **state) {
  (void)state;
  Fix f;
  const double T = 4 * 4e-6 / 1000.0;
  make_bar(&f, 40, 0.3, T / 4, 0, 1);
  run_uneven(&f, T / 2, 1);
  check("plastic impact", mech_history(f.st), 1);
  unmake(&f);
}

/* A follower pressure step (external forces that jump, on moving faces). */
static void test_pressure_step(void **state) {
  (void)state;
  Fix f;
  make_bar(&f, 20, 0, 0, 2e7, 0);
  run_uneven(&f, 2e-9, 1);
  check("pressure step", mech_history(f.st), 0);
  unmake(&f);
}

/* Reactions: the held end sees nothing until the front arrives (L / c_bar), the loaded end at
 * once; after ringing about the static state their means agree. */
static void test_reactions(void **state) {
  (void)state;
  Fix f;
  const double T = 4 * 4e-6 / 1000.0;
  make_bar(&f, 40, 1e-3, T / 4, 0, 0);
  run_uneven(&f, 0.2 * T, 1);
  const MechHistory *h = mech_history(f.st);
  double held = fabs(h->reaction_held_N[h->n - 1]), loaded = fabs(h->reaction_loaded_N[h->n - 1]);
  printf("  at 0.2 T: reaction held %.3e N, loaded %.3e N\n", held, loaded);
  assert_true(loaded > 0 && held < 1e-3 * loaded);
  for (ptrdiff_t i = 0; i < h->n; i++) assert_true(h->reaction_force_N[i] == h->reaction_held_N[i]);
  /* mean over the next periods */
  MechSolveInfo si;
  double mh = 0, ml = 0;
  const int n = 400;
  for (int q = 1; q <= n; q++) {
    assert_int_equal(mech_advance(f.st, 0.2 * T + q * 4 * T / n, &si), NS_OK);
    mh += mech_reaction_z0(f.st) / n;
    ml += mech_reaction_zL(f.st) / n;
  }
  const double E = 1e9, A = 0.04e-12, Fs = E * 1e-3 * A;  /* static: E eps A (slender bar) */
  printf("  mean over 4 T: held %.4e N, loaded %.4e N, E eps A %.4e N\n", mh, ml, Fs);
  assert_close(mh, ml, 0.02 * Fs);
  assert_close(mh, Fs, 0.1 * Fs);
  unmake(&f);
}

/* A step that varies by large factors (every call's last step cut to its time): the balance
 * still closes (the weighted rule of src/mech/dyn.c), on the ringing bar and the impact. */
static void test_variable_step(void **state) {
  (void)state;
  const double T = 4 * 4e-6 / 1000.0;
  for (int plastic = 0; plastic < 2; plastic++) {
    Fix f;
    make_bar(&f, 40, plastic ? 0.3 : 1e-3, T / 4, 0, plastic);
    run_uneven(&f, T / 2, 0);
    Summary s = scan(mech_history(f.st));
    printf("  %s, cut steps: balance max %.2e of max W_ext\n", plastic ? "impact" : "ringing", s.bal);
    assert_true(s.bal <= TOL);
    unmake(&f);
  }
}

/* history_stride: with whole steps (t_final_s) and calls far denser than the step, the rows
 * are exactly the multiples of the stride and the calls add no steps. */
static void test_stride_exact(void **state) {
  (void)state;
  const double T = 4 * 4e-6 / 1000.0, tend = T / 2;
  long steps[2];
  for (int m = 0; m < 2; m++) {
    Fix f;
    make_bar(&f, 20, 1e-3, T / 4, 0, 0);
    f.st->p.history_stride = 7;
    f.st->p.t_final_s = tend;
    MechSolveInfo si;
    for (double t = 0; t < tend;) {  /* one call, or calls every 1/4 of the step (~5 ps) */
      t = m ? fmin(tend, t + 5e-12) : tend;
      int rc = mech_advance(f.st, t, &si);
      if (rc) printf("  %s\n", f.st->diag.err.msg);
      assert_int_equal(rc, NS_OK);
    }
    steps[m] = f.st->dyn.steps;
    const MechHistory *h = mech_history(f.st);
    printf("  %s: %ld steps (dt %.3g s), %td rows (stride 7), t %.6e of %.6e\n",
           m ? "calls every 5 ps" : "one call", steps[m], f.st->dyn.dt_s, h->n, f.st->load.time_s, tend);
    assert_int_equal(h->n, steps[m] / 7);
    for (ptrdiff_t i = 0; i < h->n; i++) assert_true(h->iterations[i] == (double)(7 * (i + 1)));
    assert_close(f.st->load.time_s, tend, 1e-9 * tend);
    unmake(&f);
  }
  assert_int_equal(steps[1], steps[0]); /* dense calls add no steps */
}

/* Landing cuts (t_final_s = 0: every call's last step is cut to end on the call's time): the
 * step after a landing resumes from the step the rule had chosen before the cut, not from the
 * cut step (which then regrew by dt_growth, 5 %, per step: after a cut to half a step, 14
 * steps to recover). Calls every 2.5 steps of the whole-step run: each call then takes at
 * most 3 steps (2 whole, 1 cut), where growing from the cut step needed 5 or more; the rule's
 * step never falls below the whole-step run's mean. The balance still closes. */
static void test_landing_resumes_step(void **state) {
  (void)state;
  const double T = 4 * 4e-6 / 1000.0, tend = T / 4;
  Fix f;
  make_bar(&f, 20, 1e-3, T / 4, 0, 0);
  f.st->p.t_final_s = tend;
  MechSolveInfo si;
  assert_int_equal(mech_advance(f.st, tend, &si), NS_OK);
  const long whole = f.st->dyn.steps;
  const double dt = tend / whole; /* the mean whole step */
  unmake(&f);
  make_bar(&f, 20, 1e-3, T / 4, 0, 0);
  f.st->p.t_final_s = 0;
  const double h = 2.5 * dt;
  long calls = 0, kmax = 0;
  double rule_min = INFINITY;
  for (double t = 0; t < tend * (1 - 1e-12); calls++) {
    t = fmin(tend, t + h);
    const long s0 = f.st->dyn.steps;
    int rc = mech_advance(f.st, t, &si);
    if (rc) printf("  %s\n", f.st->diag.err.msg);
    assert_int_equal(rc, NS_OK);
    kmax = f.st->dyn.steps - s0 > kmax ? f.st->dyn.steps - s0 : kmax;
    rule_min = fmin(rule_min, f.st->dyn.dt_s);
    assert_close(f.st->load.time_s, t, 1e-12 * tend);
  }
  const long landed = f.st->dyn.steps;
  Summary s = scan(mech_history(f.st));
  printf("  whole steps: %ld (mean %.4g s); landing on %ld calls every 2.5 steps: %ld steps, "
         "at most %ld per call, the rule's step >= %.4g s; balance max %.2e of max W_ext\n",
         whole, dt, calls, landed, kmax, rule_min, s.bal);
  assert_true(kmax <= 3);
  assert_true(landed <= 3 * calls);
  assert_true(rule_min >= 0.99 * dt);
  assert_true(s.bal <= TOL);
  unmake(&f);
}

/* Bulk-viscosity study, uniaxial strain (docs/studies/bulk-viscosity.md): a 1 x 1 x 200 bar
 * on lateral rollers (the dilatational wave, where tr d is the whole strain rate and the
 * viscosity acts fully), end displacement ramped over nr cells' transit time. At the time the
 * ramp's middle reaches mid-bar: the dissipated fraction D_bv / W_ext, the 10-90 % rise width
 * of u_z in cells against the closed form 0.8 nr, and the overshoot behind the front. */
typedef struct {
  double frac, width, over, bal, det, umax;
} BvRow;

static BvRow bv_run(double b1, double b2, double nr) {
  const int nz = 200;
  const double L = 20e-6, h = L / nz, eps = 1e-3;
  MechParams p;
  mech_params_default(&p);
  p.mode = MECH_DYNAMIC;
  for (int r = 0; r < NS_NREGION; r++) p.mat[r].nu = 0.49, p.mat[r].npts = 0;
  MechMatK k;
  mech_matk_from_material(&k, &p.mat[0]);
  const double c = sqrt((k.lam + 2 * k.mu) / k.rho), tr = nr * h / c, U = eps * L;
  p.load.stretch = 1, p.load.end_displacement_m = U;
  p.load.on_s = 0, p.load.ramp_s = tr, p.load.off_s = 1.0;
  p.bv_lin = b1, p.bv_quad = b2, p.history_stride = 1;
  p.energy_tol = 100; /* the detector's peak is measured below, not acted on */
  Fix f;
  assert_int_equal(grid_create_uniform(&f.g, 1, h, 1, h, nz, L), NS_OK);
  assert_int_equal(mech_create(&f.st, &f.g, &p, NULL, NULL), NS_OK);
  for (int kk = 0; kk <= nz; kk++)
    for (int j = 0; j <= 1; j++)
      for (int i = 0; i <= 1; i++) mech_constrain_node(f.st, grid_node_index(1, 1, i, j, kk), 3u);
  const double t = 0.5 * L / c + 0.5 * tr; /* ramp middle at mid-bar */
  f.st->p.t_final_s = t;
  MechSolveInfo si;
  int rc = mech_advance(f.st, t, &si);
  if (rc) printf("  %s\n", f.st->diag.err.msg);
  assert_int_equal(rc, NS_OK);
  BvRow row;
  MechEnergies e;
  mech_energies(f.st, &e);
  row.frac = e.viscous / e.external;
  row.bal = fabs(e.balance) / e.external;
  /* the instability detector's quantity (src/mech/dyn.c): jump energy / energy scale */
  const MechHistory *hh = mech_history(f.st);
  double scale = 0;
  row.det = 0, row.umax = 0;
  for (ptrdiff_t i = 0; i < hh->n; i++) {
    double lhs = hh->e_kinetic_J[i] + hh->e_internal_J[i] + hh->e_hourglass_J[i] + hh->e_viscous_J[i];
    scale = fmax(scale, fmax(fabs(hh->w_external_J[i]), lhs));
    if (hh->iterations[i] > 50) row.det = fmax(row.det, hh->e_jump_J[i] / scale);
    row.umax = fmax(row.umax, hh->e_internal_J[i] / e.external); /* bounded: stable */
  }
  double z10 = NAN, z90 = NAN, umax = 0;
  const ptrdiff_t ns = f.st->ns;
  for (int kk = 1; kk <= nz; kk++) {
    double u0 = f.st->fld.u[2 * ns + grid_node_index(1, 1, 0, 0, kk - 1)];
    double u1 = f.st->fld.u[2 * ns + grid_node_index(1, 1, 0, 0, kk)];
    if (isnan(z10) && u1 >= 0.1 * U) z10 = kk - 1 + (0.1 * U - u0) / (u1 - u0);
    if (isnan(z90) && u1 >= 0.9 * U) z90 = kk - 1 + (0.9 * U - u0) / (u1 - u0);
    if (!isnan(z10)) umax = fmax(umax, u1);
  }
  row.width = z90 - z10;
  row.over = umax / U - 1;
  unmake(&f);
  return row;
}

static void test_bv_study_uniaxial(void **state) {
  (void)state;
  const double lin[] = {0, 0.01, 0.03, 0.06, 0.12}, quad[] = {0, 0.6, 1.2};
  const double ramps[] = {10, 2};
  for (int r = 0; r < 2; r++) {
    printf("  uniaxial strain, ramp over %g cells (closed-form 10-90 %% width %.1f cells)\n",
           ramps[r], 0.8 * ramps[r]);
    printf("  | linear | quadratic | D_bv/W_ext | rise 10-90 %% (cells) | overshoot | detector "
           "peak | max E_int/W_ext | balance |\n");
    for (int q = 0; q < 3; q++)
      for (int l = 0; l < 5; l++) {
        BvRow w = bv_run(lin[l], quad[q], ramps[r]);
        printf("  | %g | %g | %.2f %% | %.2f | %.2f %% | %.3f | %.3f | %.1e |\n", lin[l], quad[q],
               100 * w.frac, w.width, 100 * w.over, w.det, w.umax, w.bal);
        assert_true(w.bal <= TOL);
      }
  }
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_ringing),        cmocka_unit_test(test_plastic_impact),
      cmocka_unit_test(test_pressure_step),  cmocka_unit_test(test_reactions),
      cmocka_unit_test(test_variable_step),  cmocka_unit_test(test_stride_exact),
      cmocka_unit_test(test_landing_resumes_step),
      cmocka_unit_test(test_bv_study_uniaxial),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
