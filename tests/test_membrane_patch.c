/* Single isolated patch: resting potential, AP peak, convergence order of the three schemes
 * against a tight GSL reference (rk8pd, 1e-10), docs/model.md (f) items 1-4 and 14, strained
 * rest stability, threshold, spike detection, capacitance and charge conservation. */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>
#include <gsl/gsl_errno.h>
#include <gsl/gsl_odeiv2.h>

#include "nervesim/membrane.h"

static MembranePatch hh_patch(const MembraneParams *p) {
  MembranePatch pt = {0};
  membrane_patch_defaults(MEMBRANE_UNMYELINATED, NULL, &pt.gNa, &pt.gK, &pt.gL, &pt.cm);
  membrane_patch_init_rest(&pt, p);
  return pt;
}

/* ---- GSL reference: the same model (intact HH, C(V) = C0 (1 + a V^2)), textbook rates ---- */
typedef struct { const MembraneParams *p; double Istim; } Ref;
static double xe(double x) { return fabs(x) < 1e-8 ? 1.0 + 0.5 * x : x / -expm1(-x); }
static int ref_rhs(double t, const double y[], double f[], void *vp) {
  (void)t;
  const Ref *r = vp;
  const MembraneParams *p = r->p;
  double V = y[0], m = y[1], h = y[2], n = y[3], ph = p->phi_T;
  double am = xe((V + 40) / 10), bm = 4 * exp(-(V + 65) / 18);
  double ah = 0.07 * exp(-(V + 65) / 20), bh = 1 / (1 + exp(-(V + 35) / 10));
  double an = 0.1 * xe((V + 55) / 10), bn = 0.125 * exp(-(V + 65) / 80);
  double I = 120 * m * m * m * h * (V - p->E_Na0_mV) + 36 * pow(n, 4) * (V - p->E_K0_mV) +
             0.3 * (V - p->E_L_mV);
  f[0] = (r->Istim - I) / (1.0 + p->alpha_per_mV2 * V * V);
  f[1] = ph * (am * (1 - m) - bm * m);
  f[2] = ph * (ah * (1 - h) - bh * h);
  f[3] = ph * (an * (1 - n) - bn * n);
  return GSL_SUCCESS;
}
/* V at t_j = j dtout, j = 0..nout, for a pulse I_amp on [0, t_on). */
static void ref_solve(const MembraneParams *p, MembranePatch pt, double I_amp, double t_on,
                      double dtout, int nout, double *Vout) {
  Ref r = {p, I_amp};
  gsl_odeiv2_system sys = {ref_rhs, NULL, 4, &r};
  gsl_odeiv2_driver *d = gsl_odeiv2_driver_alloc_y_new(&sys, gsl_odeiv2_step_rk8pd, 1e-4, 1e-10, 1e-10);
  double y[4] = {pt.V_mV, pt.m, pt.h, pt.n}, t = 0.0;
  Vout[0] = y[0];
  for (int j = 1; j <= nout; ++j) {
    double tj = j * dtout;
    if (t < t_on && tj >= t_on) { /* stop exactly at the pulse end, then switch it off */
      assert_int_equal(gsl_odeiv2_driver_apply(d, &t, t_on, y), GSL_SUCCESS);
      r.Istim = 0.0;
      gsl_odeiv2_driver_reset(d);
    }
    if (t < tj) assert_int_equal(gsl_odeiv2_driver_apply(d, &t, tj, y), GSL_SUCCESS);
    Vout[j] = y[0];
  }
  gsl_odeiv2_driver_free(d);
}

/* Run one scheme; V at every step into Vtr (nst+1 values). Pulse on steps with k dt < t_on. */
static double sim(const MembraneParams *p, MembranePatch pt, MembraneGates s, double dt,
                  double T, double I_amp, double t_on, double *Vtr) {
  long nst = lround(T / dt), kon = lround(t_on / dt);
  double pk = pt.V_mV;
  if (Vtr) Vtr[0] = pt.V_mV;
  for (long k = 0; k < nst; ++k) {
    assert_int_equal(membrane_patch_advance(&pt, p, s, dt, k < kon ? I_amp : 0.0), 0);
    if (Vtr) Vtr[k + 1] = pt.V_mV;
    pk = fmax(pk, pt.V_mV);
  }
  return pk;
}

/* (f) item 1: rest -64.996 mV, solved and by relaxation for 100 ms from V = -65. */
static void test_rest(void **st) {
  (void)st;
  MembraneParams p;
  membrane_params_default(&p);
  MembranePatch pt = hh_patch(&p);
  printf("rest (solved) = %.5f mV\n", pt.V_mV);
  assert_true(fabs(pt.V_mV - -64.996) < 0.01);
  MembranePatch q = pt;
  q.V_mV = -65.0;
  q.m = q.h = q.n = 0.0;
  double I, G, V = -65.0;
  membrane_step_rl(&p, 1, INFINITY, &V, &q.m, &q.h, &q.n, NULL, NULL, &q.gNa, &q.gK, &q.gL,
                   &q.ac, &q.eps, &q.eps_pl, &I, &G); /* gates at steady state of -65 mV */
  for (int k = 0; k < 10000; ++k) membrane_patch_advance(&q, &p, MEMBRANE_GATES_RL2, 0.01, 0.0);
  printf("rest (100 ms relaxation from -65 mV) = %.5f mV\n", q.V_mV);
  assert_true(fabs(q.V_mV - -64.996) < 0.01);
}

/* Convergence of V (L-infinity over a 10 ms AP, 20 uA/cm^2 for 1 ms, 6.3 C) against GSL. */
static void test_order(void **st) {
  (void)st;
  MembraneParams p;
  membrane_params_default(&p); /* includes C(V) with alpha = 0.02 / V^2, in the reference too */
  MembranePatch pt = hh_patch(&p);
  enum { NOUT = 2000 };
  static double Vref[NOUT + 1], Vtr[NOUT + 1];
  const double dts[4] = {0.04, 0.02, 0.01, 0.005}, T = 10.0;
  ref_solve(&p, pt, 20.0, 1.0, 0.005, NOUT, Vref);
  const char *name[3] = {"RL", "FE", "RL2"};
  const double expect[3] = {1.0, 1.0, 2.0};
  printf("scheme      dt_ms    Linf_V_mV   order\n");
  for (int s = 0; s < 3; ++s) {
    double err[4], sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (int i = 0; i < 4; ++i) {
      sim(&p, pt, (MembraneGates)s, dts[i], T, 20.0, 1.0, Vtr);
      int stride = (int)lround(dts[i] / 0.005);
      err[i] = 0.0;
      for (int k = 0; k * stride <= NOUT; ++k) err[i] = fmax(err[i], fabs(Vtr[k] - Vref[k * stride]));
      double x = log(dts[i]), y = log(err[i]);
      sx += x, sy += y, sxx += x * x, sxy += x * y;
      if (i == 0) printf("%-6s %10.4f %12.4e       -\n", name[s], dts[i], err[i]);
      else printf("%-6s %10.4f %12.4e %7.3f\n", name[s], dts[i], err[i], log2(err[i - 1] / err[i]));
    }
    double slope = (4 * sxy - sx * sy) / (4 * sxx - sx * sx);
    printf("%-6s fitted order %.3f (expected %.0f)\n", name[s], slope, expect[s]);
    assert_true(fabs(slope - expect[s]) <= 0.3);
    assert_true(fabs(log2(err[2] / err[3]) - expect[s]) <= 0.3); /* finest pair too */
  }
}

/* Peak of an AP by parabolic interpolation through the three samples around the maximum. */
static double peak_of(const double *V, long n) {
  long k = 1;
  for (long i = 1; i < n - 1; ++i) if (V[i] > V[k]) k = i;
  double a = V[k - 1], b = V[k], c = V[k + 1], den = a - 2 * b + c;
  return den < 0 ? b - 0.125 * (c - a) * (c - a) / den : b;
}

/* (f) items 2 and 4: AP peaks, 20 uA/cm^2 at 6.3 C and 50 uA/cm^2 at 18.5 C, 1 ms pulses.
 * RL2 at dt = 2.5 us against the GSL reference sampled every 0.5 us (both peaks by parabolic
 * interpolation): the order table gives an L-inf error ~2e-2 mV at 5 us falling as dt^2, so
 * ~5e-3 mV here; tolerance 1e-2 mV. Against the quoted values: item 2 to its 0.05 mV
 * rounding; item 4 (34.7) is 0.16 mV above the converged peak (34.536 mV, GSL agrees): it
 * carries the error of the explicit Euler (dt = 1 us) that made it, so 0.2 mV there.
 * The quoted [D] numbers are for plain HH, so alpha = 0 here. */
static void test_peaks(void **st) {
  (void)st;
  static double Vtr[8001], Vref[40001];
  const double temp[2] = {6.3, 18.5}, amp[2] = {20.0, 50.0}, ex[2] = {40.5, 34.7}, tq[2] = {0.05, 0.2};
  for (int c = 0; c < 2; ++c) {
    MembraneParams p;
    membrane_params_default(&p);
    p.vdc_alpha_per_V2 = 0.0, p.temperature_C = temp[c];
    membrane_params_update(&p);
    MembranePatch pt = hh_patch(&p);
    sim(&p, pt, MEMBRANE_GATES_RL2, 0.0025, 20.0, amp[c], 1.0, Vtr);
    ref_solve(&p, pt, amp[c], 1.0, 0.0005, 40000, Vref);
    double pk = peak_of(Vtr, 8001), pr = peak_of(Vref, 40001);
    printf("peak at %.1f C, %g uA/cm^2 for 1 ms: RL2 %.4f mV, GSL %.4f mV (quoted %.1f)\n", temp[c],
           amp[c], pk, pr, ex[c]);
    assert_true(fabs(pk - pr) <= 1e-2);
    assert_true(fabs(pk - ex[c]) <= tq[c]);
  }
}

/* Threshold of a pulse by bisection on "peak > 0 mV" (docs/model.md f items 3, 4). */
static double peak_gsl(const MembraneParams *p, MembranePatch pt, double amp, double dur) {
  static double V[12501];
  ref_solve(p, pt, amp, dur, 0.002, 12500, V);
  return peak_of(V, 12501);
}
static double threshold(const MembraneParams *p, double dur, double dt, int gsl) {
  MembranePatch pt = hh_patch(p);
  double lo = 0.0, hi = 50.0;
  while (hi - lo > 1e-5) {
    double mid = 0.5 * (lo + hi);
    double pk = gsl ? peak_gsl(p, pt, mid, dur) : sim(p, pt, MEMBRANE_GATES_RL2, dt, 25.0, mid, dur, NULL);
    if (pk > 0.0) hi = mid; else lo = mid;
  }
  return 0.5 * (lo + hi);
}
/* RL2 at dt = 5 us (2nd order: its threshold moves by 1e-4 from 5 us to 1 us). The quoted
 * values come from explicit Euler at 1 us, which is first order and here lies 0.006-0.02
 * uA/cm^2 from the converged thresholds (6.919, 13.275, 8.903); hence 0.03 against them. Under
 * NS_VERIFY the same bisection on the GSL reference must agree with RL2 to 2e-3. */
static void test_thresholds(void **st) {
  (void)st;
  const double temp[3] = {6.3, 6.3, 18.5}, dur[3] = {1.0, 0.5, 1.0}, ex[3] = {6.91, 13.25, 8.90};
  for (int c = 0; c < 3; ++c) {
    MembraneParams p;
    membrane_params_default(&p);
    p.vdc_alpha_per_V2 = 0.0, p.temperature_C = temp[c];
    membrane_params_update(&p);
    double th = threshold(&p, dur[c], 0.005, 0);
    printf("threshold %.1f C, %.1f ms pulse: RL2 %.4f uA/cm^2 (quoted %.2f)", temp[c], dur[c], th,
           ex[c]);
    if (getenv("NS_VERIFY")) {
      double tg = threshold(&p, dur[c], 0.0, 1);
      printf(", GSL %.4f", tg);
      assert_true(fabs(th - tg) <= 2e-3);
    }
    printf("\n");
    assert_true(fabs(th - ex[c]) <= 0.03);
  }
}

/* A patch held at eps_axial = 0.11195694 (areal 0.0545), eps_max = 0.1, E_L fixed: a stable
 * rest (+-1 mV perturbations decay), and after an AP it repolarises to the same rest. At this
 * strain the rest is depolarised (~-43 mV, h_inf ~ 0.017): depolarising pulses up to 200
 * uA/cm^2 fire nothing, so the AP is an anode-break AP after a -60 uA/cm^2, 10 ms pulse. */
static void test_strained_rest(void **st) {
  (void)st;
  MembraneParams p;
  membrane_params_default(&p);
  p.eps_max = 0.1;
  MembranePatch pt = {0};
  membrane_patch_defaults(MEMBRANE_UNMYELINATED, NULL, &pt.gNa, &pt.gK, &pt.gL, &pt.cm);
  pt.eps = membrane_areal_strain(0.11195694);
  membrane_patch_init_rest(&pt, &p);
  MembranePatch intact = hh_patch(&p);
  printf("strained rest %.4f mV (intact %.4f)\n", pt.V_mV, intact.V_mV);
  assert_true(pt.V_mV > intact.V_mV + 5.0); /* the baseline moves with strain */
  for (int s = -1; s <= 1; s += 2) {
    MembranePatch q = pt;
    q.V_mV += s;
    for (int k = 0; k < 5000; ++k) membrane_patch_advance(&q, &p, MEMBRANE_GATES_RL2, 0.01, 0.0);
    assert_true(fabs(q.V_mV - pt.V_mV) < 1e-3);
  }
  MembranePatch q = pt;
  double pk = -1e9;
  for (int k = 0; k < 10000; ++k) { /* 100 ms */
    membrane_patch_advance(&q, &p, MEMBRANE_GATES_RL2, 0.01, k < 1000 ? -60.0 : 0.0);
    if (k >= 1000) pk = fmax(pk, q.V_mV);
  }
  printf("strained patch: anode-break AP peak %.2f mV, V after 90 ms %.5f mV\n", pk, q.V_mV);
  assert_true(pk > 0.0);
  assert_true(fabs(q.V_mV - pt.V_mV) < 0.1);
}

/* (f) item 14, q(V) inverse to round-off, and charge conservation of the patch update. */
static void test_capacitance(void **st) {
  (void)st;
  assert_true(fabs(membrane_vdc_capacitance(1.0, 0.02e-6, -65.0) - 1.0000845) < 5e-8);
  const double al[3] = {0.0, 0.02e-6, 10e-6};
  for (int a = 0; a < 3; ++a)
    for (double V = -150.0; V <= 100.0; V += 1.3) {
      double q = membrane_vdc_charge(1.7, al[a], V);
      assert_true(fabs(membrane_vdc_voltage(1.7, al[a], q, V + 5.0) - V) <= 4 * DBL_EPSILON * 150);
    }
  MembraneParams p;
  membrane_params_default(&p);
  p.vdc_alpha_per_V2 = 10.0;
  membrane_params_update(&p);
  for (int s = 0; s < 3; ++s) { /* no conductances: q changes by exactly dt I_stim per step */
    MembranePatch pt = {.V_mV = -65.0, .m = 0.1, .h = 0.6, .n = 0.3, .cm = 1.0};
    double q0 = membrane_vdc_charge(1.0, p.alpha_per_mV2, pt.V_mV), Q = q0;
    for (int k = 0; k < 1000; ++k) {
      double I = 50.0 * sin(0.01 * k);
      membrane_patch_advance(&pt, &p, (MembraneGates)s, 0.01, I);
      Q += 0.01 * I;
    }
    assert_true(fabs(membrane_vdc_charge(1.0, p.alpha_per_mV2, pt.V_mV) - Q) < 1e-11);
  }
}

/* Platkiewicz–Brette threshold (e) and the spike detector. */
static void test_threshold_and_spikes(void **st) {
  (void)st;
  MembraneParams p;
  membrane_params_default(&p);
  MembranePatch pt = hh_patch(&p);
  double th = membrane_threshold(&p, 120, 36, 0.3, pt.h, pt.n, 50.0);
  printf("PB threshold at HH rest %.3f mV\n", th);
  assert_true(fabs(th - -63.0) <= 0.1);
  const double ena[4] = {40, 30, 20, 10}, ex[4] = {-62.6, -62.2, -61.6, -60.9};
  double prev = th;
  for (int i = 0; i < 4; ++i) {
    double t = membrane_threshold(&p, 120, 36, 0.3, pt.h, pt.n, ena[i]);
    assert_true(t > prev && fabs(t - ex[i]) <= 0.1);
    prev = t;
  }
  assert_true(isinf(membrane_threshold(&p, 0, 0, 0.0078, 0.6, 0.3, 50.0)));
  /* two suprathreshold pulses 30 ms apart, one subthreshold: two onsets */
  double times[4];
  MembraneSpikeDetector d;
  membrane_spike_init(&d, times, 4);
  MembranePatch q = pt;
  const double dt = 0.01;
  for (long k = 0; k < 8000; ++k) {
    double t = k * dt, I = (k < 100 || (k >= 3000 && k < 3100)) ? 20.0 : (k >= 6000 && k < 6100) ? 3.0 : 0.0;
    double V0 = q.V_mV;
    membrane_patch_advance(&q, &p, MEMBRANE_GATES_RL2, dt, I);
    double thq = membrane_threshold(&p, q.gNa, q.gK, q.gL, q.h, q.n, p.E_Na0_mV);
    membrane_spike_update(&d, t + dt, q.V_mV, (q.V_mV - V0) / dt, thq);
  }
  printf("spikes: %d at %.2f, %.2f ms\n", d.count, times[0], times[1]);
  assert_int_equal(d.count, 2);
  assert_true(times[0] > 0.0 && times[0] < 2.0 && times[1] > 30.0 && times[1] < 32.0);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_rest),          cmocka_unit_test(test_order),
      cmocka_unit_test(test_peaks),         cmocka_unit_test(test_thresholds),
      cmocka_unit_test(test_strained_rest), cmocka_unit_test(test_capacitance),
      cmocka_unit_test(test_threshold_and_spikes),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
