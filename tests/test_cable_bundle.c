/* Cable bundle tests: ephaptic N+1 coupling (independence when off, charge, sign of the
 * response, grounded limit, stability), the implicit (block-tridiagonal) ephaptic steps,
 * harmonic-mean faces, stimulus profiles and pulses, patch-current gather, thread-count
 * invariance, conduction-velocity helper, the linearised membrane coupling against the
 * implicit passive membrane. */
#include <math.h>
#include <omp.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

/* Tests the module's internals: the private header gives struct Cable (coefficients, ephaptic alpha, dt_expl) and cable_init/cable_fini. */
#include "../src/electric/cable_impl.h"

static const double PI = 3.14159265358979323846;
enum { NF = 4, N = 200 };
static double hz[8192], rad[NF * 8192], gm[NF * 8192];

/* n fibres of radii 4-7 um on 10 um slices; ECM area ~ half the fibres area. */
static void make_bundle(Cable *c, int nf, int n, int eph, double rho_e, int passive, int first) {
  CableConfig cfg;
  cable_config_default(&cfg);
  for (int k = 0; k < n; k++) hz[k] = 1e-5; /* 10 um slices: N = 200 is 2 mm */
  for (int f = 0; f < nf; f++)
    for (int k = 0; k < n; k++) {
      rad[f * n + k] = 4.0 + (f + first) % NF;
      gm[f * n + k] = 1e3 / 1477.0;
    }
  cfg.nf = nf; cfg.n = n; cfg.hz_m = hz; cfg.radius_um = rad; cfg.ri_default_ohm_cm = 70.0;
  cfg.gm_mS_cm2 = passive ? gm : NULL;
  cfg.ephaptic = eph; cfg.rho_e_ohm_cm = rho_e;
  cfg.ecm_area_cm2 = 0.5 * PI * (16 + 25 + 36 + 49) * 1e-8;
  NsError err;
  assert_int_equal(cable_init(c, &cfg, &err), NS_OK);
}

static void stim_spec(CableStimSpec *sp, int fibre) {
  memset(sp, 0, sizeof *sp);
  sp->kind = CABLE_STIM_GAUSSIAN; sp->fibre = fibre;
  sp->centre_um = 1000.0; sp->width_um = 50.0; sp->amp_uA_cm2 = 20.0;
  sp->npulse = 1; sp->pulse[0] = (CablePulse){0.1, 0.5};
}

/* run nsteps with the stimulus on fibre sf; returns the injected charge (nC) */
static double run(Cable *c, double *v, int sf, double dt, int nsteps, CableMethod m) {
  CableStim s;
  CableStimSpec sp;
  NsError err;
  stim_spec(&sp, sf);
  assert_int_equal(cable_stim_create(&s, c, &sp, &err), NS_OK);
  double *is = cable_alloc_field(c), q = 0.0;
  for (int i = 0; i < nsteps; i++) {
    const int on = cable_stim_fill(c, &s, 1, i * dt, dt, is);
    for (int k = 0; on && k < c->n; k++) q += is[sf * c->ld + k] * dt;
    assert_int_equal(cable_step(c, v, on ? is : NULL, dt, m, NULL, &err), NS_OK);
  }
  ns_free(is);
  cable_stim_destroy(&s);
  return q;
}

static void test_ephaptic_off_independent(void **st) {
  (void)st;
  static const CableMethod meth[] = {CABLE_EXPLICIT, CABLE_RKL2, CABLE_IMPLICIT, CABLE_CN};
  for (int m = 0; m < 4; m++) { /* implicit: 4 fibres interleaved in one sweep vs one alone */
    const CableMethod me = meth[m];
    Cable b, one;
    make_bundle(&b, NF, N, 0, 0, 1, 0);
    make_bundle(&one, 1, N, 0, 0, 1, 2); /* fibre #3 alone (same radius) */
    const double dt = m ? 0.01 : 0.9 * b.dt_expl;
    b.rkl2_stages = one.rkl2_stages = cable_rkl2_stages(dt, b.dt_expl); /* the bundle's s */
    const int ns = m ? 80 : 2000;
    double *vb = cable_alloc_field(&b), *v1 = cable_alloc_field(&one);
    cable_fill_rest(&b, vb, b.op.v_bc);
    cable_fill_rest(&one, v1, one.op.v_bc);
    run(&b, vb, 2, dt, ns, me);
    run(&one, v1, 0, dt, ns, me);
    assert_memory_equal(vb + 2 * b.ld, v1, N * sizeof(double)); /* bit-identical */
    for (int k = 0; k < N; k++) assert_true(vb[k] == b.op.v_bc); /* others untouched */
    ns_free(vb); ns_free(v1);
    cable_fini(&b); cable_fini(&one);
  }
}

static void test_ephaptic_charge_and_sign(void **st) {
  (void)st;
  Cable c;
  make_bundle(&c, NF, N, 1, 70.0, 0, 0); /* no leak: membrane charge only moves */
  double *v = cable_alloc_field(&c), q0[NF], phi[N];
  cable_fill_rest(&c, v, c.op.v_bc);
  for (int f = 0; f < NF; f++) q0[f] = cable_charge(&c, v, f);
  const double qin = run(&c, v, 2, 0.01, 60, CABLE_RKL2), scale = fabs(cable_charge(&c, v, -1));
  double dq = 0.0;
  for (int f = 0; f < NF; f++) dq += cable_charge(&c, v, f) - q0[f];
  printf("ephaptic: injected %.6e nC, membrane charge change %.6e (rel %.1e); fibre 1 change "
         "%.1e nC\n", qin, dq, fabs(dq - qin) / scale, cable_charge(&c, v, 0) - q0[0]);
  assert_true(fabs(dq - qin) < 1e-13 * scale * 60 * 10);
  /* within one fibre the 1D N+1 line only moves charge along z: each fibre keeps its own */
  assert_true(fabs(cable_charge(&c, v, 0) - q0[0]) < 1e-12 * scale);
  ns_free(v);
  cable_fini(&c);
  /* Sign: current enters fibre #3 at the stimulus and returns along the shared line towards
   * it, so phi_e is lowest there (a cathode): neighbours are depolarised opposite the
   * stimulus and hyperpolarised on the flanks, with zero net charge. */
  make_bundle(&c, NF, N, 1, 70.0, 1, 0);
  v = cable_alloc_field(&c);
  cable_fill_rest(&c, v, c.op.v_bc);
  run(&c, v, 2, 0.01, 40, CABLE_RKL2);
  cable_phi_e(&c, v, phi);
  int kmin = 0;
  for (int k = 0; k < N; k++) if (v[k] < v[kmin]) kmin = k;
  const double dc = v[N / 2] - c.op.v_bc, df = v[kmin] - c.op.v_bc;
  printf("ephaptic response of fibre 1: %+.3e mV opposite the stimulus, %+.3e mV at z = %.0f um;"
         " fibre 3 peak %+.3f mV; phi_e centre - end %+.3e mV\n", dc, df, c.zc[kmin] * 1e4,
         v[2 * c.ld + N / 2] - c.op.v_bc, phi[N / 2] - phi[0]);
  assert_true(dc > 1e-4 && df < -1e-5 && abs(kmin - N / 2) > 5);
  assert_true(phi[N / 2] < phi[0]);
  ns_free(v);
  cable_fini(&c);
}

static void test_ephaptic_grounded_limit(void **st) {
  (void)st;
  double d[2];
  Cable g;
  make_bundle(&g, NF, N, 0, 0, 1, 0);
  double *vg = cable_alloc_field(&g);
  cable_fill_rest(&g, vg, g.op.v_bc);
  run(&g, vg, 2, 0.01, 40, CABLE_RKL2);
  for (int i = 0; i < 2; i++) {
    Cable c;
    make_bundle(&c, NF, N, 1, i ? 1e-3 : 1e-2, 1, 0);
    double *v = cable_alloc_field(&c);
    cable_fill_rest(&c, v, c.op.v_bc);
    run(&c, v, 2, 0.01, 40, CABLE_RKL2);
    d[i] = 0.0;
    for (ptrdiff_t j = 0; j < NF * c.ld; j++) d[i] = fmax(d[i], fabs(v[j] - vg[j]));
    ns_free(v);
    cable_fini(&c);
  }
  printf("ephaptic -> grounded as r_e -> 0: max diff %.3e (rho_e 1e-2), %.3e (1e-3), ratio %.2f\n",
         d[0], d[1], d[0] / d[1]);
  assert_true(fabs(d[0] / d[1] - 10.0) < 0.5);
  ns_free(vg);
  cable_fini(&g);
}

static void test_ephaptic_stability(void **st) {
  (void)st;
  Cable c, g;
  make_bundle(&c, NF, N, 1, 70.0, 0, 0);
  make_bundle(&g, NF, N, 0, 0, 0, 0);
  printf("explicit limit: grounded %.4e ms, ephaptic %.4e ms (fibre %d, node %d)\n", g.dt_expl,
         c.dt_expl, c.crit_fibre, c.crit_node);
  assert_true(c.dt_expl < g.dt_expl);
  double *v = cable_alloc_field(&c);
  srand(3);
  for (int f = 0; f < NF; f++)
    for (int k = 0; k < N; k++) v[f * c.ld + k] = c.op.v_bc + ((k + f) % 2 ? 1 : -1) * rand() / (double)RAND_MAX;
  NsError err;
  assert_int_equal(cable_step(&c, v, NULL, 1.05 * c.dt_expl, CABLE_EXPLICIT, NULL, &err), NS_ERR_NUMERIC);
  for (int s = 0; s < 3000; s++)
    assert_int_equal(cable_step(&c, v, NULL, 0.95 * c.dt_expl, CABLE_EXPLICIT, NULL, &err), NS_OK);
  double mx = 0;
  for (int f = 0; f < NF; f++)
    for (int k = 0; k < N; k++) mx = fmax(mx, fabs(v[f * c.ld + k] - c.op.v_bc));
  assert_true(mx <= 1.0);
  /* explicit and RKL2 ephaptic runs agree */
  double *w = cable_alloc_field(&c), e = 0.0;
  cable_fill_rest(&c, v, c.op.v_bc);
  cable_fill_rest(&c, w, c.op.v_bc);
  const int nfe = (int)ceil(0.01 / (0.9 * c.dt_expl));
  run(&c, v, 2, 0.01 / nfe, 40 * nfe, CABLE_EXPLICIT);
  run(&c, w, 2, 0.01, 40, CABLE_RKL2);
  for (ptrdiff_t j = 0; j < NF * c.ld; j++) e = fmax(e, fabs(v[j] - w[j]));
  printf("ephaptic explicit vs RKL2 (dt 10 us) at 0.4 ms: max diff %.3e mV\n", e);
  assert_true(e < 1e-2);
  ns_free(v); ns_free(w);
  cable_fini(&c); cable_fini(&g);
}

/* Implicit ephaptic steps (block Thomas, nf x nf pivots): agree with the explicit ephaptic
 * run at small steps (BE to first order in dt), conserve charge per fibre and in total at
 * 1e3 x the explicit limit, tend to the grounded Thomas solve as r_e -> 0. */
static void test_ephaptic_implicit(void **st) {
  (void)st;
  Cable c;
  make_bundle(&c, NF, N, 1, 70.0, 1, 0);
  double *ve = cable_alloc_field(&c), *vi = cable_alloc_field(&c), d[3];
  cable_fill_rest(&c, ve, c.op.v_bc);
  const int nfe = (int)ceil(0.01 / (0.9 * c.dt_expl));
  run(&c, ve, 2, 0.01 / nfe, 40 * nfe, CABLE_EXPLICIT);
  for (int i = 0; i < 3; i++) { /* BE at 2 us and 1 us, CN at 10 us; all over 0.4 ms */
    const int sub = i == 0 ? 5 : i == 1 ? 10 : 1;
    cable_fill_rest(&c, vi, c.op.v_bc);
    run(&c, vi, 2, 0.01 / sub, 40 * sub, i < 2 ? CABLE_IMPLICIT : CABLE_CN);
    d[i] = 0.0;
    for (ptrdiff_t j = 0; j < NF * c.ld; j++) d[i] = fmax(d[i], fabs(vi[j] - ve[j]));
  }
  /* the neighbour's ephaptic response (fibre 1) is resolved too */
  double r1 = 0.0, d1 = 0.0;
  for (int k = 0; k < N; k++) {
    r1 = fmax(r1, fabs(ve[k] - c.op.v_bc)); d1 = fmax(d1, fabs(vi[k] - ve[k]));
  }
  printf("ephaptic implicit vs explicit (%d sub-steps of 10 us) at 0.4 ms: max diff BE 2 us "
         "%.3e, BE 1 us %.3e (ratio %.2f), CN 10 us %.3e mV; fibre 1 response %.3e, CN diff "
         "%.3e\n", nfe, d[0], d[1], d[0] / d[1], d[2], r1, d1);
  assert_true(fabs(d[0] / d[1] - 2.0) < 0.2 && d[1] < 1e-2 && d[2] < 1e-4);
  assert_true(d1 < 1e-2 * r1);
  cable_fini(&c);
  /* charge: no leak, a step 1e3 x the limit */
  make_bundle(&c, NF, N, 1, 70.0, 0, 0);
  srand(9);
  for (int f = 0; f < NF; f++)
    for (int k = 0; k < N; k++) vi[f * c.ld + k] = c.op.v_bc + 20.0 * rand() / RAND_MAX;
  double q0[NF], scale = 0.0;
  for (int f = 0; f < NF; f++) q0[f] = cable_charge(&c, vi, f);
  for (ptrdiff_t j = 0; j < NF * c.ld; j++) scale += c.cap[j] * fabs(vi[j]);
  const double dt = 1e3 * c.dt_expl;
  NsError err;
  for (int m = 0; m < 2; m++) {
    for (int s = 0; s < 200; s++)
      assert_int_equal(cable_step(&c, vi, NULL, dt, m ? CABLE_CN : CABLE_IMPLICIT, NULL, &err), NS_OK);
    double worst = 0.0;
    for (int f = 0; f < NF; f++) worst = fmax(worst, fabs(cable_charge(&c, vi, f) - q0[f]) / scale);
    printf("ephaptic %s, 200 steps of %.0f x limit: worst per-fibre relative charge drift %.2e\n",
           m ? "CN" : "BE", dt / c.dt_expl, worst);
    assert_true(worst < 2.2e-16 * 400);
  }
  /* the step 1e4 x the limit stays bounded, BE decays */
  double e0 = 0.0, e1 = 0.0;
  for (ptrdiff_t j = 0; j < NF * c.ld; j++) e0 += c.cap[j] * pow(vi[j] - c.op.v_bc, 2);
  for (int s = 0; s < 50; s++)
    assert_int_equal(cable_step(&c, vi, NULL, 1e4 * c.dt_expl, CABLE_IMPLICIT, NULL, &err), NS_OK);
  for (ptrdiff_t j = 0; j < NF * c.ld; j++) e1 += c.cap[j] * pow(vi[j] - c.op.v_bc, 2);
  assert_true(e1 <= e0);
  cable_fini(&c);
  /* r_e -> 0: the block solve tends to the grounded per-fibre solve, linearly in r_e */
  Cable g;
  make_bundle(&g, NF, N, 0, 0, 1, 0);
  cable_fill_rest(&g, ve, g.op.v_bc);
  run(&g, ve, 2, 0.01, 40, CABLE_IMPLICIT);
  for (int i = 0; i < 2; i++) {
    make_bundle(&c, NF, N, 1, i ? 1e-3 : 1e-2, 1, 0);
    cable_fill_rest(&c, vi, c.op.v_bc);
    run(&c, vi, 2, 0.01, 40, CABLE_IMPLICIT);
    d[i] = 0.0;
    for (ptrdiff_t j = 0; j < NF * c.ld; j++) d[i] = fmax(d[i], fabs(vi[j] - ve[j]));
    cable_fini(&c);
  }
  printf("ephaptic BE -> grounded BE as r_e -> 0: max diff %.3e, %.3e, ratio %.2f\n", d[0], d[1],
         d[0] / d[1]);
  assert_true(fabs(d[0] / d[1] - 10.0) < 0.5);
  cable_fini(&g);
  ns_free(ve); ns_free(vi);
}

/* Clamped z=0, sealed z=L, no membrane, two materials and graded slices: the steady voltage
 * at the last node is I x the series resistance, exactly, only with harmonic-mean faces. */
static void test_harmonic_faces(void **st) {
  (void)st;
  const int n = 30;
  double h[30], ri[30];
  CableConfig cfg;
  cable_config_default(&cfg);
  double R = 0.0; /* Ohm */
  const double a = 10e-4;
  for (int k = 0; k < n; k++) {
    h[k] = (20.0 + 3.0 * (k % 7)) * 1e-6;
    ri[k] = k < 12 ? 35.4 : 350.0;
    R += ri[k] * h[k] * 100.0 / (PI * a * a) * (k == n - 1 ? 0.5 : 1.0);
  }
  cfg.nf = 1; cfg.n = n; cfg.hz_m = h; cfg.ri_ohm_cm = ri; cfg.radius_default_um = 10.0;
  cfg.end0 = CABLE_END_CLAMPED;
  Cable c;
  NsError err;
  assert_int_equal(cable_init(&c, &cfg, &err), NS_OK);
  double *v = cable_alloc_field(&c), *src = cable_alloc_field(&c);
  cable_fill_rest(&c, v, c.op.v_bc);
  src[n - 1] = 1e-3; /* 1 nA */
  for (int s = 0; s < 1000; s++) /* 50 ms: 35 slowest time constants */
    assert_int_equal(cable_step(&c, v, src, 0.05, CABLE_RKL2, NULL, &err), NS_OK);
  const double ex = 1e-3 * R * 1e-3; /* uA x Ohm = uV -> mV */
  printf("series resistance %.4f MOhm: V_end %.9f mV vs %.9f (rel %.1e)\n", R * 1e-6,
         v[n - 1] - c.op.v_bc, ex, fabs((v[n - 1] - c.op.v_bc) / ex - 1));
  assert_true(fabs((v[n - 1] - c.op.v_bc) / ex - 1) < 1e-10);
  ns_free(v); ns_free(src);
  cable_fini(&c);
}

static void test_stimulus(void **st) {
  (void)st;
  Cable c;
  make_bundle(&c, NF, N, 0, 0, 0, 0);
  CableStimSpec sp;
  stim_spec(&sp, 2);
  sp.pulse[0] = (CablePulse){1.0, 0.5};
  sp.pulse[1] = (CablePulse){3.0, 0.25};
  sp.npulse = 2;
  CableStim s;
  NsError err;
  assert_int_equal(cable_stim_create(&s, &c, &sp, &err), NS_OK);
  double tot = 0.0;
  for (int k = 0; k < N; k++) tot += s.profile[k];
  const double a = 6e-4, ex = 20.0 * 2 * PI * a * 50e-4 * sqrt(2 * PI); /* A 2 pi a sigma sqrt(2pi) */
  printf("gaussian stimulus: total %.12e uA vs analytic %.12e (rel %.1e), nodes %d..%d\n", tot,
         ex, fabs(tot / ex - 1), s.k0, s.k1);
  assert_true(fabs(tot / ex - 1) < 1e-12);
  double *is = cable_alloc_field(&c), q = 0.0;
  is[0] = 12345.0; /* off: untouched */
  assert_int_equal(cable_stim_fill(&c, &s, 1, 0.5, 0.3, is), 0);
  assert_true(is[0] == 12345.0);
  for (int i = 0; i < 20; i++) /* steps of 0.3 ms misaligned with the pulse edges */
    if (cable_stim_fill(&c, &s, 1, 0.1 + 0.3 * i, 0.3, is))
      for (int k = 0; k < N; k++) q += is[2 * c.ld + k] * 0.3;
  printf("delivered charge %.12e nC vs %.12e\n", q, tot * 0.75);
  assert_true(fabs(q / (tot * 0.75) - 1) < 1e-12);
  cable_stim_destroy(&s);
  sp.kind = CABLE_STIM_POINT; sp.node = 7; sp.amp_nA = 2.5;
  assert_int_equal(cable_stim_create(&s, &c, &sp, &err), NS_OK);
  assert_true(s.profile[7] == 2.5e-3 && s.k0 == 7 && s.k1 == 8);
  cable_stim_destroy(&s);
  sp.kind = CABLE_STIM_GAUSSIAN; sp.width_um = 0.0;
  assert_int_equal(cable_stim_create(&s, &c, &sp, &err), NS_ERR_INPUT);
  sp.width_um = 10; sp.fibre = 9;
  assert_int_equal(cable_stim_create(&s, &c, &sp, &err), NS_ERR_INPUT);
  printf("bad input: %s\n", err.msg);
  ns_free(is);
  cable_fini(&c);
}

static void test_gather_and_threads(void **st) {
  (void)st;
  Cable c;
  make_bundle(&c, NF, 3000, 1, 70.0, 1, 0); /* 12000 nodes: the kernels go parallel */
  const int nn = NF * 3000;
  ptrdiff_t *ptr = malloc((nn + 1) * sizeof *ptr), np = 0;
  for (int i = 0; i < nn; i++) { ptr[i] = np; np += i % 5; }
  ptr[nn] = np;
  double *ar = malloc(np * sizeof *ar), *j = malloc(np * sizeof *j);
  srand(11);
  for (ptrdiff_t p = 0; p < np; p++) { ar[p] = 1e-6 * rand() / RAND_MAX; j[p] = rand() % 40 - 20.0; }
  double *src = cable_alloc_field(&c), *is = cable_alloc_field(&c);
  for (ptrdiff_t i = 0; i < NF * c.ld; i++) is[i] = 0.001 * (i % 13);
  cable_kernel_gather(&c.op, ptr, ar, j, is, src);
  for (int i = 0; i < nn; i++) {
    const ptrdiff_t o = (i / 3000) * c.ld + i % 3000;
    double s = is[o];
    for (ptrdiff_t p = ptr[i]; p < ptr[i + 1]; p++) s -= j[p] * ar[p];
    assert_true(s == src[o]);
  }
  { /* the linearised gather: the same src bits, and sum g area per node */
    double *src2 = cable_alloc_field(&c), *gs = cable_alloc_field(&c), *gp = malloc(np * sizeof *gp);
    for (ptrdiff_t p = 0; p < np; p++) gp[p] = 0.01 * (p % 17);
    cable_kernel_gather_lin(&c.op, ptr, ar, j, gp, is, src2, gs);
    assert_memory_equal(src, src2, NF * c.ld * sizeof(double));
    for (int i = 0; i < nn; i++) {
      const ptrdiff_t o = (i / 3000) * c.ld + i % 3000;
      double q = 0.0;
      for (ptrdiff_t p = ptr[i]; p < ptr[i + 1]; p++) q += gp[p] * ar[p];
      assert_true(q == gs[o]);
    }
    ns_free(src2); ns_free(gs); free(gp);
  }
  double *v[2];
  for (int t = 0; t < 2; t++) { /* same run on 1 and 2 threads: bit-identical */
    omp_set_num_threads(t + 1);
    v[t] = cable_alloc_field(&c);
    cable_fill_rest(&c, v[t], c.op.v_bc);
    NsError err;
    for (int s = 0; s < 5; s++) {
      assert_int_equal(cable_step(&c, v[t], src, 0.01, CABLE_RKL2, NULL, &err), NS_OK);
      assert_int_equal(cable_step(&c, v[t], src, 0.5 * c.dt_expl, CABLE_EXPLICIT, NULL, &err), NS_OK);
      assert_int_equal(cable_step(&c, v[t], src, 0.01, CABLE_IMPLICIT, NULL, &err), NS_OK);
      assert_int_equal(cable_step(&c, v[t], src, 0.01, CABLE_CN, NULL, &err), NS_OK);
    }
  }
  assert_memory_equal(v[0], v[1], NF * c.ld * sizeof(double));
  ns_free(v[0]); ns_free(v[1]);
  cable_fini(&c);
  /* grounded, 7 fibres x 1500 nodes: the Thomas sweeps run on threads over fibre pairs, 4
   * fibres interleaved serially; both match each fibre solved alone, bit for bit */
  make_bundle(&c, 7, 1500, 0, 0, 1, 0);
  Cable one;
  for (int t = 0; t < 2; t++) {
    omp_set_num_threads(t + 1);
    v[t] = cable_alloc_field(&c);
    cable_fill_rest(&c, v[t], c.op.v_bc);
    NsError err;
    for (int s = 0; s < 5; s++)
      assert_int_equal(cable_step(&c, v[t], src, 0.01, s % 2 ? CABLE_CN : CABLE_IMPLICIT, NULL, &err), NS_OK);
  }
  assert_memory_equal(v[0], v[1], 7 * c.ld * sizeof(double));
  for (int f = 0; f < 7; f++) { /* same radius as fibre f: first = f */
    make_bundle(&one, 1, 1500, 0, 0, 1, f);
    double *w = cable_alloc_field(&one), *s1 = cable_alloc_field(&one);
    memcpy(s1, src + f * c.ld, 1500 * sizeof(double));
    cable_fill_rest(&one, w, one.op.v_bc);
    NsError err;
    for (int s = 0; s < 5; s++)
      assert_int_equal(cable_step(&one, w, s1, 0.01, s % 2 ? CABLE_CN : CABLE_IMPLICIT, NULL, &err), NS_OK);
    assert_memory_equal(w, v[1] + f * c.ld, 1500 * sizeof(double));
    ns_free(w); ns_free(s1);
    cable_fini(&one);
  }
  ns_free(v[0]); ns_free(v[1]); ns_free(src); ns_free(is);
  free(ptr); free(ar); free(j);
  cable_fini(&c);
}


/* A membrane current I = g (V - E) handed to the cable as the linearised coupling (src =
 * -g area (V^n - E), gmem = g area) is the passive membrane the cable treats implicitly
 * itself (gd, v_bc = E): the same linear system for backward Euler and Crank-Nicolson, so
 * the same V to round-off; grounded (Thomas, serial and on 2 threads) and ephaptic (block
 * Thomas), with the stimulus on, at 1e3 x the explicit limit (grounded) or 10 us (ephaptic). Without gmem cable_step_lin is
 * cable_step bit for bit, and it refuses the explicit methods. */
static void test_linearized_equals_passive(void **st) {
  (void)st;
  const int cases[3][3] = {{NF, N, 0}, {NF, N, 1}, {7, 1500, 0}}; /* nf, n, ephaptic */
  for (int cs = 0; cs < 3; cs++) {
    const int nf = cases[cs][0], n = cases[cs][1], eph = cases[cs][2];
    Cable pa, ac;
    make_bundle(&pa, nf, n, eph, 70.0, 1, 0);
    make_bundle(&ac, nf, n, eph, 70.0, 0, 0);
    CableStim sp_;
    CableStimSpec sp;
    NsError err;
    stim_spec(&sp, 2);
    assert_int_equal(cable_stim_create(&sp_, &pa, &sp, &err), NS_OK);
    const ptrdiff_t nn = (ptrdiff_t)nf * pa.ld;
    double *vp = cable_alloc_field(&pa), *vl = cable_alloc_field(&pa), *is = cable_alloc_field(&pa);
    double *src = cable_alloc_field(&pa), *gmem = cable_alloc_field(&pa), *v0 = cable_alloc_field(&pa);
    for (ptrdiff_t i = 0; i < nn; i++) gmem[i] = pa.gd[i];
    const double dt = eph ? 0.01 : 1e3 * pa.dt_expl;
    for (int m = 0; m < 2; m++) {
      const CableMethod me = m ? CABLE_CN : CABLE_IMPLICIT;
      cable_fill_rest(&pa, vp, pa.op.v_bc - 5.0);
      cable_fill_rest(&pa, vl, pa.op.v_bc - 5.0);
      double worst = 0.0, range = 0.0;
      for (int t = 0; t < 60; t++) {
        if (cs == 2) omp_set_num_threads(1 + t % 2);
        const int on = cable_stim_fill(&pa, &sp_, 1, t * dt, dt, is);
        for (ptrdiff_t i = 0; i < nn; i++)
          src[i] = (on ? is[i] : 0.0) - gmem[i] * (vl[i] - ac.op.v_bc);
        assert_int_equal(cable_step(&pa, vp, on ? is : NULL, dt, me, NULL, &err), NS_OK);
        assert_int_equal(cable_step_lin(&ac, vl, src, gmem, dt, me, NULL, &err), NS_OK);
        for (ptrdiff_t i = 0; i < nn; i++) {
          worst = fmax(worst, fabs(vl[i] - vp[i]));
          range = fmax(range, fabs(vp[i] - pa.op.v_bc));
        }
      }
      printf("linearised g(V - E) vs passive gd, %s %d x %d, %s, dt %.3g ms: max |dV| %.2e mV "
             "(|V - E| up to %.3g mV)\n", eph ? "ephaptic" : "grounded", nf, n,
             m ? "CN" : "BE", dt, worst, range);
      assert_true(range > 4.0 && worst < 1e-12 * range * 60);
    }
    /* gmem = NULL: exactly cable_step; explicit methods refused */
    for (ptrdiff_t i = 0; i < nn; i++) v0[i] = vl[i];
    assert_int_equal(cable_step(&ac, vl, src, dt, CABLE_CN, NULL, &err), NS_OK);
    assert_int_equal(cable_step_lin(&ac, v0, src, NULL, dt, CABLE_CN, NULL, &err), NS_OK);
    assert_memory_equal(vl, v0, (size_t)nn * sizeof(double));
    assert_int_equal(cable_step_lin(&ac, v0, src, gmem, dt, CABLE_RKL2, NULL, &err), NS_ERR_INPUT);
    ns_free(vp); ns_free(vl); ns_free(is); ns_free(src); ns_free(gmem); ns_free(v0);
    cable_stim_destroy(&sp_);
    cable_fini(&pa);
    cable_fini(&ac);
  }
  omp_set_num_threads(1);
}

static void test_conduction_velocity(void **st) {
  (void)st;
  const int n = 600, nt = 601;
  Cable c;
  CableConfig cfg;
  cable_config_default(&cfg);
  for (int k = 0; k < n; k++) hz[k] = 6e-2 / n; /* 6 cm, 100 um */
  cfg.nf = 1; cfg.n = n; cfg.hz_m = hz;
  NsError err;
  assert_int_equal(cable_init(&c, &cfg, &err), NS_OK);
  const double cv = 1.8732; /* cm/ms: a synthetic front at the squid speed */
  CableCvProbe p;
  cable_cv_probe_init(&p, &c, 0, 0.0, 0.25, 0.75);
  double *v = cable_alloc_field(&c), tr[601], vr[601], tt[601];
  for (int i = 0; i < nt; i++) {
    const double t = 0.01 * i;
    for (int k = 0; k < n; k++) v[k] = -65.0 + 105.0 / (1.0 + exp(-(t - 0.5 - c.zc[k] / cv) / 0.2));
    cable_cv_probe_update(&p, &c, t, v);
    tt[i] = t; tr[i] = v[p.node[0]]; vr[i] = v[p.node[1]];
  }
  double got, t1, t2;
  assert_int_equal(cable_cv_probe_result(&p, &got), 1);
  assert_int_equal(cable_crossing_time(nt, tt, tr, 0.0, &t1), 1);
  assert_int_equal(cable_crossing_time(nt, tt, vr, 0.0, &t2), 1);
  printf("synthetic front 18.732 m/s: probe (z = %.3f, %.3f cm) %.5f m/s, from traces %.5f\n",
         p.z_cm[0], p.z_cm[1], got, cable_cv_m_s(p.z_cm[0], t1, p.z_cm[1], t2));
  assert_true(fabs(got / (10 * cv) - 1) < 1e-3);
  assert_true(fabs(cable_cv_m_s(p.z_cm[0], t1, p.z_cm[1], t2) - got) < 1e-12);
  for (int i = 0; i < nt; i++) vr[i] = -65.0 - i; /* falling only: no crossing */
  assert_int_equal(cable_crossing_time(nt, tt, vr, 0.0, &t1), 0);
  ns_free(v);
  cable_fini(&c);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_ephaptic_off_independent), cmocka_unit_test(test_ephaptic_charge_and_sign),
      cmocka_unit_test(test_ephaptic_grounded_limit),  cmocka_unit_test(test_ephaptic_stability),
      cmocka_unit_test(test_harmonic_faces),           cmocka_unit_test(test_stimulus),
      cmocka_unit_test(test_gather_and_threads),       cmocka_unit_test(test_conduction_velocity),
      cmocka_unit_test(test_ephaptic_implicit),        cmocka_unit_test(test_linearized_equals_passive),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
