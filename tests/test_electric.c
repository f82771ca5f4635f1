/* Electrical-only scenes end to end (geometry + membrane + cable + stimulus + probes):
 * the default bundle, the squid axon's conduction velocity, sqrt(d) scaling, strain-shifted
 * rest, a step above the explicit limit refused, and the convergence order of the linearised
 * membrane-cable coupling. */
#include "ns_test.h"

#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../src/sim.h"
/* The fault test pokes a gate of the membrane state: the module's private header. */
#include "../src/electric/elec_impl.h"
#include "nervesim/common.h"
#include "nervesim/geometry.h"

#include "test_scene_util.h"

static void test_default_bundle_fibre3_fires_alone(void **st) {
  (void)st;
  const char *sets[] = {"scene.t_end_ms=30", "stimulus.start_ms=20"};
  RunResult r = run_scene("scenes/bundle_electrical.ini", sets, 2);
  if (r.rc) fail_msg("%s", r.err.msg);
  assert_close(col(&r, "spikes", 3), 1, 0);
  assert_true(col(&r, "peak_V_mV", 3) > 20);
  assert_true(col(&r, "peak_t_ms", 3) > 20 && col(&r, "peak_t_ms", 3) < 23);
  for (int f = 1; f <= 4; f++) {
    /* HH rest -64.996 mV (docs/model.md f 1); grounded ECM: fibres 1, 2, 4 stay there. */
    assert_close(col(&r, "baseline_pre_mV", f), -64.996, 0.01);
    if (f != 3) {
      assert_close(col(&r, "spikes", f), 0, 0);
      assert_close(col(&r, "peak_V_mV", f), -64.996, 0.01);
    }
  }
  summary_free(&r.sum);
}

/* HH squid axon at 18.5 C: 18.733 m/s at dx = 50 um, 18.730 at 100 um (docs/model.md f 5b). The
 * check run uses a 4 cm cable at dx = 100 um and dt = 2 us; the time-step error of the
 * first-order splitting is below 0.3 % there (measured: 18.775 at 50 um, 2 us). */
static void test_squid_velocity(void **st) {
  (void)st;
  const char *sets[] = {"bundle.length_um=40000", "grid.hz_um=100", "scene.t_end_ms=3.5"};
  RunResult r = run_scene("scenes/squid_axon.ini", sets, 3);
  if (r.rc) fail_msg("%s", r.err.msg);
  double cv = col(&r, "cv_m_s", 1);
  printf("squid axon (4 cm, dx 100 um, dt 2 us): cv = %.4f m/s (ref 18.73)\n", cv);
  assert_rel(cv, 18.73, 0.01);
  assert_close(col(&r, "peak_V_mV", 1), 25.6, 1.0); /* AP peak +25.6 mV (f 5b) */
  summary_free(&r.sum);
  if (getenv("NS_VERIFY")) { /* the scene itself: 10 cm at dx = 50 um, 20 uA */
    RunResult v = run_scene("scenes/squid_axon.ini", NULL, 0);
    if (v.rc) fail_msg("%s", v.err.msg);
    printf("squid axon (10 cm, dx 50 um): cv = %.4f m/s (high precision 18.7319)\n",
           col(&v, "cv_m_s", 1));
    /* measured 18.7299: the 50 um grid and the 2 us step, 0.011 % below */
    assert_rel(col(&v, "cv_m_s", 1), 18.7319, 1e-3);
    summary_free(&v.sum);
  }
}

/* v ~ sqrt(d) (HH 1952 eq. 31): 1 um and 4 um, the grid scaled with the space constant. */
static void test_sqrt_d_scaling(void **st) {
  (void)st;
  RunResult a = run_scene("scenes/thin_axon.ini", NULL, 0);
  const char *sets[] = {"bundle.centres_um=4,4", "bundle.diameters_um=4", "bundle.length_um=6000",
                        "grid.hz_um=20", "stimulus.point_nA=8"};
  RunResult b = run_scene("scenes/thin_axon.ini", sets, 5);
  if (a.rc || b.rc) fail_msg("%s %s", a.err.msg, b.err.msg);
  double v1 = col(&a, "cv_m_s", 1), v4 = col(&b, "cv_m_s", 1);
  printf("cv(1 um) = %.4f, cv(4 um) = %.4f m/s, ratio %.5f (sqrt(4) = 2)\n", v1, v4, v4 / v1);
  assert_rel(v4 / v1, 2.0, 0.01);
  /* and against the squid by the same law: 18.73 sqrt(1/476) = 0.8585 m/s */
  assert_rel(v1, 18.73 * sqrt(1.0 / 476.0), 0.02);
  summary_free(&a.sum);
  summary_free(&b.sum);
}

/* A prescribed strain lowers E_Na and E_K with E_L fixed: the rest moves to the zero of the
 * strained I-V curve, computed here independently by bisection on the HH steady-state current. */
static double hh_steady_current(double V, double ENa, double EK, double LS) {
  double W = V + LS; /* Na gates see V + LS_Na (docs/model.md d1) */
  double am = fabs(W + 40) < 1e-9 ? 1.0 : 0.1 * (W + 40) / (1 - exp(-(W + 40) / 10));
  double bm = 4 * exp(-(W + 65) / 18), ah = 0.07 * exp(-(W + 65) / 20);
  double bh = 1 / (1 + exp(-(W + 35) / 10));
  double an = fabs(V + 55) < 1e-9 ? 0.1 : 0.01 * (V + 55) / (1 - exp(-(V + 55) / 10));
  double bn = 0.125 * exp(-(V + 65) / 80);
  double m = am / (am + bm), h = ah / (ah + bh), n = an / (an + bn);
  return 120 * m * m * m * h * (V - ENa) + 36 * n * n * n * n * (V - EK) + 0.3 * (V + 54.387);
}

static void test_prescribed_strain_moves_rest(void **st) {
  (void)st;
  const char *sets[] = {"scene.t_end_ms=10", "stimulus.enabled=false",
                        "membrane.prescribed_strain=0.3"};
  RunResult r = run_scene("scenes/bundle_electrical.ini", sets, 3);
  if (r.rc) fail_msg("%s", r.err.msg);
  double d = (0.3 / 0.65) * (0.3 / 0.65), ENa = 50 * (1 - d), EK = -77 * (1 - d);
  /* Lowest zero with positive slope: scan up from -100 mV, then bisect. */
  double lo = -100, hi = -100;
  while (hi < 0 && hh_steady_current(hi + 0.5, ENa, EK, d * 50) < 0) hi += 0.5;
  lo = hi, hi += 0.5;
  for (int i = 0; i < 200; i++) {
    double mid = 0.5 * (lo + hi);
    if (hh_steady_current(mid, ENa, EK, d * 50) < 0) lo = mid;
    else hi = mid;
  }
  /* no load: baseline_load_mV is NaN; the run's largest V is the rest if it stays put */
  double rest = col(&r, "baseline_pre_mV", 3), later = col(&r, "peak_V_mV", 3);
  assert_true(isnan(col(&r, "baseline_load_mV", 3)));
  printf("strain 0.3: rest %.6f mV, independent steady-state zero %.6f mV\n", rest, lo);
  assert_close(rest, lo, 1e-3);
  assert_close(later, rest, 1e-3); /* a stable rest: the run stays put */
  summary_free(&r.sum);
}

/* trauma_onset = strain: the traumatised fraction AC acts only on patches whose strain reached
 * membrane.trauma_strain: below it an AC = 1 fibre is the intact fibre to round-off, above it
 * its shifted Na fraction changes the action potential; trauma_onset = start (the default, the
 * paper's AC) traumatises from t = 0 at any strain. The largest slice potential over the run
 * (the paper's maxV probe) is never below the mid-fibre probe's. */
static void test_trauma_fraction_by_strain(void **st) {
  (void)st;
  double peak[6];
  const char *cases[6][3] = {
      {"membrane.AC=0", "membrane.prescribed_strain=0.05", "membrane.trauma_onset=strain"},
      {"membrane.AC=1", "membrane.prescribed_strain=0.05", "membrane.trauma_onset=strain"},
      {"membrane.AC=0", "membrane.prescribed_strain=0.1", "membrane.trauma_onset=strain"},
      {"membrane.AC=1", "membrane.prescribed_strain=0.1", "membrane.trauma_onset=strain"},
      {"membrane.AC=0", "membrane.prescribed_strain=0.05", "membrane.trauma_onset=start"},
      {"membrane.AC=1", "membrane.prescribed_strain=0.05", "membrane.trauma_onset=start"}};
  for (int c = 0; c < 6; c++) {
    const char *sets[] = {"scene.t_end_ms=25", "stimulus.start_ms=20", "membrane.trauma_strain=0.08",
                          "membrane.LS_mV=10", cases[c][0], cases[c][1], cases[c][2]};
    RunResult r = run_scene("scenes/bundle_electrical.ini", sets, 7);
    if (r.rc) fail_msg("%s", r.err.msg);
    peak[c] = col(&r, "peak_V_mV", 3);
    assert_true(col(&r, "peak_V_maxV_mV", 3) >= peak[c]);
    summary_free(&r.sum);
  }
  printf("peak V (AC 0 / 1): onset strain: strain 0.05 %.4f / %.4f, 0.1 %.4f / %.4f; onset start "
         "0.05 %.4f / %.4f\n", peak[0], peak[1], peak[2], peak[3], peak[4], peak[5]);
  assert_close(peak[1], peak[0], 1e-12);
  assert_true(fabs(peak[3] - peak[2]) > 0.1);
  assert_true(fabs(peak[5] - peak[4]) > 0.1);
  assert_close(peak[4], peak[0], 1e-12); /* AC = 0: the onset cannot matter */
}

/* A myelinated fibre's mid probe sits on an internode, where the node threshold does not
 * apply: `fired` also counts an overshoot past 0 mV, so fibre #3 fires and the others not. */
static void test_myelinated_fired_flag(void **st) {
  (void)st;
  const char *sets[] = {"scene.t_end_ms=25", "stimulus.start_ms=20", "bundle.fibre_type=myelinated"};
  RunResult r = run_scene("scenes/bundle_electrical.ini", sets, 3);
  if (r.rc) fail_msg("%s", r.err.msg);
  assert_true(col(&r, "peak_V_mV", 3) > 0);
  assert_close(col(&r, "fired", 3), 1, 0);
  for (int f = 1; f <= 4; f++)
    if (f != 3) assert_close(col(&r, "fired", f), 0, 0);
  summary_free(&r.sum);
}

static void test_explicit_step_above_limit_refused(void **st) {
  (void)st;
  const char *sets[] = {"scene.t_end_ms=1", "cable.method=explicit"};
  RunResult r = run_scene("scenes/bundle_electrical.ini", sets, 2);
  assert_int_equal(r.rc, NS_ERR_NUMERIC);
  assert_non_null(strstr(r.err.msg, "limit"));
  summary_free(&r.sum);
  const char *bad[] = {"stimulus.fibre=7"};
  RunResult b = run_scene("scenes/bundle_electrical.ini", bad, 1);
  assert_int_equal(b.rc, NS_ERR_INPUT);
  assert_non_null(strstr(b.err.msg, "fibre"));
}


/* The electrical side of scenes/bundle_electrical.ini with overrides, created (s, g kept:
 * the Elec refers to them). */
static Elec *elec_of(const char **sets, size_t n, Scene *s, Geometry *g, NsError *err) {
  scene_defaults(s);
  if (scene_load_file(s, "scenes/bundle_electrical.ini", err)) fail_msg("%s", err->msg);
  for (size_t i = 0; i < n; i++)
    if (scene_set(s, sets[i], err)) fail_msg("%s", err->msg);
  if (scene_validate(s, err)) fail_msg("%s", err->msg);
  if (geometry_create(g, s, err)) fail_msg("%s", err->msg);
  Elec *e = NULL;
  if (elec_check(s, g, err) || elec_create(&e, s, g, err)) fail_msg("%s", err->msg);
  return e;
}

/* A gate outside [0, 1] is a fault wherever it is, the left-shifted (CLS) gates included:
 * the kernel counts it, and the report must name the gate, the patch and its fibre (before,
 * a CLS gate was counted but not found, and the step went on without its cable update). */
static void test_gate_out_of_range_reported(void **st) {
  (void)st;
  const char *sets[] = {"membrane.AC=1", "membrane.trauma_strain=0", "scene.t_end_ms=1"};
  NsError err = {{0}};
  Scene s;
  Geometry g;
  Elec *e = elec_of(sets, sizeof sets / sizeof *sets, &s, &g, &err);
  NsTimers tm = {0};
  MembraneState *ms = &e->ms;
  assert_true(ms->cls);
  const double v0 = elec_patch_voltage(e)[7];
  elec_groups_sync(e); /* the per-patch record current, poked, then regrouped (patch groups) */
  ms->h_ls[7] = 1.5; /* Rush-Larsen relaxes it towards h_inf by ~0.1 % per step: still > 1 */
  elec_groups_form(e);
  int rc = elec_step(e, 0.0, 0.005, &tm, &err);
  printf("  %s\n", err.msg);
  assert_int_equal(rc, NS_ERR_NUMERIC);
  assert_non_null(strstr(err.msg, "gate h_ls"));
  assert_non_null(strstr(err.msg, "patch 7 (fibre #1"));
  assert_non_null(strstr(err.msg, "t = 0 to 0.005 ms")); /* one default 5 us step */
  assert_true(elec_patch_voltage(e)[7] == v0); /* and the cable did not move on */
  elec_destroy(e);
  geometry_destroy(&g);
}


/* Linearised (semi-implicit) coupling, through elec_step on a one-fibre bundle (80 slices of
 * HH patches, the 40 uA/cm^2 stimulus at 0.2 ms for 1 ms, an action potential peaking inside
 * the 3 ms run): V of every patch every 40 us at dt = 10, 5, 2.5 us against cn + linearized
 * at 0.625 us. Backward Euler linearised must converge at order 1 and Crank-Nicolson
 * linearised (rl gates read as staggered half a step, Hines) at order 2. Tolerances from the
 * orders: the plain fine reference carries (h_ref/h)^p of each error, which biases p2 by at
 * most log2((1 - 1/16)/(1 - 1/256)) = -0.09 for CN at 2.5 us; so |p - 1| <= 0.15 and
 * |p - 2| <= 0.25 leave room for that and the pre-asymptotic rest. */
enum { LIN_SAMPLE_STRIDE_NS = 40000 };
static double *lin_run_x(const char *method, const char *coupling, double dt_us,
                         const char *extra, int *nsamp, ptrdiff_t *np) {
  char sdt[64], smeth[64], scpl[64];
  snprintf(sdt, sizeof sdt, "numerics.dt_us=%g", dt_us);
  snprintf(smeth, sizeof smeth, "cable.method=%s", method);
  snprintf(scpl, sizeof scpl, "numerics.current_coupling=%s", coupling);
  const char *sets[] = {"bundle.rows=1", "bundle.cols=1", "stimulus.fibre=1", "stimulus.start_ms=0.2",
                        "scene.t_end_ms=3", sdt, smeth, scpl, extra};
  NsError err = {{0}};
  Scene s;
  Geometry g;
  Elec *e = elec_of(sets, sizeof sets / sizeof *sets - !extra, &s, &g, &err);
  const long nst = lround(3.0e3 / dt_us), stride = lround(LIN_SAMPLE_STRIDE_NS * 1e-3 / dt_us);
  *np = g.patches.n;
  *nsamp = (int)(nst / stride);
  double *tr = malloc((size_t)*nsamp * (size_t)*np * sizeof *tr);
  assert_non_null(tr);
  NsTimers tm = {0};
  for (long k = 0; k < nst; k++) {
    if (elec_step(e, k * dt_us * 1e-3, (k + 1) * dt_us * 1e-3, &tm, &err)) fail_msg("%s", err.msg);
    if ((k + 1) % stride == 0)
      memcpy(tr + ((k + 1) / stride - 1) * *np, elec_patch_voltage(e), (size_t)*np * sizeof *tr);
  }
  elec_destroy(e);
  geometry_destroy(&g);
  return tr;
}

static double *lin_run(const char *method, const char *coupling, double dt_us, int *nsamp,
                       ptrdiff_t *np) {
  return lin_run_x(method, coupling, dt_us, NULL, nsamp, np);
}

static double lin_err(const double *a, const double *b, size_t n) {
  double m = 0.0;
  for (size_t i = 0; i < n; i++) m = fmax(m, fabs(a[i] - b[i]));
  return m;
}

static void test_linearized_coupling_order(void **st) {
  (void)st;
  int ns;
  ptrdiff_t np;
  double *ref = lin_run("cn", "linearized", 0.625, &ns, &np);
  double vmax = -1e9;
  for (size_t i = 0; i < (size_t)ns * np; i++) vmax = fmax(vmax, ref[i]);
  assert_true(vmax > 20.0); /* the action potential is inside the window */
  static const char *meth[3] = {"implicit", "cn", "trbdf2"};
  const double dts[3] = {10.0, 5.0, 2.5};
  double e[3][3], ex = 0;
  for (int m = 0; m < 3; m++) {
    for (int i = 0; i < 3; i++) {
      int n2;
      ptrdiff_t np2;
      double *v = lin_run(meth[m], "linearized", dts[i], &n2, &np2);
      assert_int_equal(n2, ns);
      e[m][i] = lin_err(v, ref, (size_t)ns * np);
      free(v);
    }
    const double p1 = log2(e[m][0] / e[m][1]), p2 = log2(e[m][1] / e[m][2]), want = m ? 2.0 : 1.0;
    printf("linearized %-8s: L-inf %.4e %.4e %.4e mV at dt = 10/5/2.5 us, order %.3f %.3f "
           "(expected %.0f)\n", meth[m], e[m][0], e[m][1], e[m][2], p1, p2, want);
    const double tol = m ? 0.25 : 0.15;
    assert_true(fabs(p1 - want) <= tol && fabs(p2 - want) <= tol);
  }
  {
    int n2;
    ptrdiff_t np2;
    double *v = lin_run("implicit", "explicit", 10.0, &n2, &np2);
    ex = lin_err(v, ref, (size_t)ns * np);
    free(v);
  }
  printf("explicit current, implicit cable, dt = 10 us: L-inf %.4e mV\n", ex);
  assert_true(e[1][0] < 0.1 * ex); /* the point of it: CN linearised is far more accurate */
  assert_true(e[2][0] < 0.1 * ex); /* and TR-BDF2 */
  free(ref);
}

/* Myelinated fibre (nodes between passive myelinated internodes: sharp steps in C and g_m
 * along the cable, stiff modes lambda dt >> 1 at 10 us): over every slice, Crank-Nicolson
 * rings at the node edges (measured 7.6 mV L-inf on the default bundle at 10 us) while the
 * L-stable TR-BDF2 keeps its second-order accuracy (0.033 mV there). Reference: TR-BDF2 at
 * 1.25 us (its own error ~1/64 of the 10 us one). */
static void test_trbdf2_myelinated_no_ringing(void **st) {
  (void)st;
  const char *my = "bundle.fibre_type=myelinated";
  int ns, n2;
  ptrdiff_t np, np2;
  double *ref = lin_run_x("trbdf2", "linearized", 1.25, my, &ns, &np);
  double vmax = -1e9, e[3];
  for (size_t i = 0; i < (size_t)ns * np; i++) vmax = fmax(vmax, ref[i]);
  assert_true(vmax > 20.0);
  static const char *meth[3] = {"trbdf2", "cn", "implicit"};
  for (int m = 0; m < 3; m++) {
    double *v = lin_run_x(meth[m], "linearized", 10.0, my, &n2, &np2);
    assert_int_equal(n2, ns);
    e[m] = lin_err(v, ref, (size_t)ns * np);
    free(v);
  }
  printf("myelinated, dt = 10 us, L-inf over all patches: trbdf2 %.4f, cn %.4f, implicit %.4f mV\n",
         e[0], e[1], e[2]);
  assert_true(e[0] < 0.5);      /* the accuracy target of the default step */
  assert_true(e[0] < 0.2 * e[1] && e[0] < 0.2 * e[2]);
  free(ref);
}

/* One clock owner: the loop passes (t, t1) and the electrical step covers exactly that
 * interval. Two fresh bundles, one at dt = 5 us and one at 2.5 us, asked for the same
 * 2.5 us step (the first as a clipped step) from the same state, with the stimulus on, must
 * agree bit for bit: the shorter step is a step of t1 - t, not of the module's dt. */
static void test_step_covers_exactly_t_to_t1(void **st) {
  (void)st;
  const char *s5[] = {"bundle.rows=1", "bundle.cols=1", "stimulus.fibre=1", "stimulus.start_ms=0",
                      "scene.t_end_ms=1", "numerics.dt_us=5"};
  const char *s25[] = {"bundle.rows=1", "bundle.cols=1", "stimulus.fibre=1", "stimulus.start_ms=0",
                       "scene.t_end_ms=1", "numerics.dt_us=2.5"};
  NsError err = {{0}};
  Scene sa, sb, sc;
  Geometry ga, gb, gc;
  Elec *a = elec_of(s5, 6, &sa, &ga, &err), *b = elec_of(s25, 6, &sb, &gb, &err);
  NsTimers tm = {0};
  const ptrdiff_t np = ga.patches.n;
  assert_int_equal(np, gb.patches.n);
  assert_memory_equal(elec_patch_voltage(a), elec_patch_voltage(b), (size_t)np * sizeof(double));
  double *v0 = malloc((size_t)np * sizeof *v0);
  memcpy(v0, elec_patch_voltage(a), (size_t)np * sizeof *v0);
  if (elec_step(a, 0.0, 0.0025, &tm, &err) || elec_step(b, 0.0, 0.0025, &tm, &err))
    fail_msg("%s", err.msg);
  const double *va = elec_patch_voltage(a), *vb = elec_patch_voltage(b);
  double moved = 0;
  for (ptrdiff_t i = 0; i < np; i++) moved = fmax(moved, fabs(va[i] - v0[i]));
  assert_true(moved > 1e-6); /* the stimulus acted: a real step, not a no-op */
  assert_memory_equal(va, vb, (size_t)np * sizeof(double));
  free(v0);
  /* and a step that is dt up to round-off is the module's own dt step */
  if (elec_step(a, 0.0025, 0.0025 + 0.005 * (1 + 1e-12), &tm, &err)) fail_msg("%s", err.msg);
  Elec *c = elec_of(s5, 6, &sc, &gc, &err);
  if (elec_step(c, 0.0, 0.0025, &tm, &err) || elec_step(c, 0.0025, 0.0075, &tm, &err))
    fail_msg("%s", err.msg);
  assert_memory_equal(elec_patch_voltage(a), elec_patch_voltage(c), (size_t)np * sizeof(double));
  assert_int_equal(elec_step(c, 0.0075, 0.0075, &tm, &err), NS_ERR_INPUT); /* not forward */
  elec_destroy(a), elec_destroy(b), elec_destroy(c);
  geometry_destroy(&ga), geometry_destroy(&gb), geometry_destroy(&gc);
}

/* A scene whose t_end_ms is not a multiple of the step (1 ms at 3 us: 333 steps and a clipped
 * 1 us one) ends exactly at t_end: the last probe sample is at t = t_end, and its V is the
 * state of the module advanced through the same (t, t1) sequence to t_end. */
static void test_run_ends_exactly_at_t_end(void **st) {
  (void)st;
  const char *sets[] = {"bundle.rows=1", "bundle.cols=1", "stimulus.fibre=1",
                        "stimulus.start_ms=0.2", "scene.t_end_ms=1", "numerics.dt_us=3",
                        "output.probe_interval_ms=0.25", "output.probe_off_grid=true"};
  const int nsets = (int)(sizeof sets / sizeof *sets);
  NsError err = {{0}};
  Scene s;
  scene_defaults(&s);
  if (scene_load_file(&s, "scenes/bundle_electrical.ini", &err)) fail_msg("%s", err.msg);
  for (int i = 0; i < nsets; i++)
    if (scene_set(&s, sets[i], &err)) fail_msg("%s", err.msg);
  if (scene_validate(&s, &err)) fail_msg("%s", err.msg);
  Geometry g;
  if (geometry_create(&g, &s, &err) || sim_check(&s, &g, &err)) fail_msg("%s", err.msg);
  char path[64];
  snprintf(path, sizeof path, "/tmp/ns_test_clock_%d.h5", (int)getpid());
  NsH5 h;
  if (io_create(&h, path, 1, &err)) fail_msg("%s", err.msg);
  NsTimers t = {0};
  SimOptions o = {.quiet = 1, .timers = &t};
  NsSummary sum;
  summary_init(&sum, g.bundle.nfibre);
  SimResult res;
  if (sim_run(&s, &g, h.file, &sum, &o, &res, &err)) fail_msg("%s", err.msg);
  assert_int_equal(res.steps, 334);
  assert_true(res.t_ms == 1.0);
  double *tt = NULL, *vv = NULL;
  size_t nt = 0, nv = 0;
  if (io_read_f64(h.file, "/probes/f1/time_ms", &tt, &nt, &err) ||
      io_read_f64(h.file, "/probes/f1/V_mV", &vv, &nv, &err))
    fail_msg("reading the probes failed: %s", err.msg);
  io_abort(&h);
  summary_free(&sum);
  assert_int_equal(nt, 5); /* 0, 0.25, 0.5, 0.75, 1 */
  assert_int_equal(nv, 5);
  printf("  last probe sample t = %.17g ms, V = %.12g mV\n", tt[nt - 1], vv[nv - 1]);
  assert_true(tt[nt - 1] == 1.0);
  /* the module driven through the loop's (t, t1): t = n dt, t1 = min((n + 1) dt, t_end) */
  Elec *e = NULL;
  if (elec_create(&e, &s, &g, &err)) fail_msg("%s", err.msg);
  const double dt = elec_dt_ms(e);
  NsTimers tm = {0};
  for (long n = 0; n < 334; n++) {
    double t0 = n * dt, t1 = (n + 1) * dt;
    if (t1 > 1.0) t1 = 1.0;
    if (elec_step(e, t0, t1, &tm, &err)) fail_msg("%s", err.msg);
  }
  assert_true(fabs(e->h_last - 0.001) < 1e-12); /* the last step was the clipped 1 us */
  elec_observe(e, 1.0, 1);
  const ElecProfile pr = elec_profile(e);
  const int k = (int)(s.output.probe_z_fraction * pr.nz);
  assert_true(pr.nsamp == 1 && pr.time[0] == 1.0);
  assert_true(pr.v[(size_t)k * pr.cap] == vv[nv - 1]);
  /* one more full 3 us step lands elsewhere: the clipped step really was 1 us */
  if (elec_step(e, 1.0, 1.0 + dt, &tm, &err)) fail_msg("%s", err.msg);
  elec_observe(e, 1.0 + dt, 1);
  assert_true(elec_profile(e).v[(size_t)k * pr.cap + 1] != vv[nv - 1]);
  free(tt), free(vv);
  elec_destroy(e);
  geometry_destroy(&g);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_default_bundle_fibre3_fires_alone),
      cmocka_unit_test(test_squid_velocity),
      cmocka_unit_test(test_sqrt_d_scaling),
      cmocka_unit_test(test_prescribed_strain_moves_rest),
      cmocka_unit_test(test_trauma_fraction_by_strain),
      cmocka_unit_test(test_myelinated_fired_flag),
      cmocka_unit_test(test_explicit_step_above_limit_refused),
      cmocka_unit_test(test_gate_out_of_range_reported),
      cmocka_unit_test(test_linearized_coupling_order),
      cmocka_unit_test(test_trbdf2_myelinated_no_ringing),
      cmocka_unit_test(test_step_covers_exactly_t_to_t1),
      cmocka_unit_test(test_run_ends_exactly_at_t_end),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
