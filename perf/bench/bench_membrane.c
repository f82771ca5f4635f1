/* Membrane kernel throughput: patch-steps/s and ns per patch-step, strict vs fast-math kernels,
 * 1 and 2 threads, with and without the CLS population. Warm-up, then >= 7 timed repeats of
 * STEPS steps over n patches; median and min reported. Each case is verified against the
 * strict kernel (same start, same steps): "yes" when every gate agrees to 1e-12 and the
 * current to 1e-10 uA/cm^2 (strict at another thread count must agree bit for bit).
 * Usage: bench_membrane [n_patches] (default 262144; env NS_BENCH_N also works).
 * Output: a readable table, then CSV lines kernel,threads,items_per_s,ns_per_item,
 * roofline_fraction,verified (+ bytes_per_item, flops_per_item, bound for the collector).
 *
 * Roofline (issue 6 item 1): roofline_fraction = achieved patch-steps/s / min(B/bytes, F/flops)
 * with B the STREAM triad (24 B convention, best repeat) and F the FMA peak, both at the same
 * thread count, read from perf/results/machine.txt (bench_machine, same `make bench` run; env
 * NS_MACHINE_TXT overrides the path); without that file a quick triad and FMA run here.
 * Counted from kernels/membrane_hh_body.h (G not requested, strain_exp = 2, as benchmarked):
 *  bytes per patch-step, 8 B per array access, STREAM convention (no write-allocate; I is the
 *  only write-only array, +8 B if it were counted):
 *    HH:  read V m h n gNa gK gL eps eps_pl (9), write m h n I (4)          = 104 B
 *    CLS: + read m_ls h_ls ac (3), write m_ls h_ls (2)                      = 144 B
 *  flops per patch-step: add/sub/mul = 1, FMA-able a*b+c = 2 (as the peak counts them), a
 *  division = 1, an exp = EXP_FLOPS = 20 (libmvec's vector exp: range reduction, table, a
 *  degree-~5 polynomial and the scaling, ~10 FMAs; the strict kernel's scalar exp is charged
 *  the same so that both variants share one bound). Compares, selects, min/max and fabs are
 *  not counted. Per piece (see the functions of the same names):
 *    strain law 10; mhh_gate_mh 48 + 2 exp + 1 div (its wide mhh_xdiv series alone is 20:
 *    both SIMD branches are computed); mhh_gate_n 30 + 2 exp + 1 div (narrow series 16);
 *    mhh_update RL 4 + 1 exp, FE 4; P = m^3 h 3; n^4 and the current 12.
 *    HH  RL: 10 + 48 + 30 + 3x4 + 3 + 12                 = 115 + 7 exp + 2 div = 257
 *    HH  FE: the same without the 3 update exps          = 115 + 4 exp + 2 div = 197
 *    CLS adds: shifted V 1, mhh_gate_mh 48 + 2 exp + 1 div, 2 updates 8 (+2 exp RL),
 *         P_ls 3, the AC mix 3                           =  63 + 4 exp (FE 2) + 1 div
 *    CLS RL: 178 + 11 exp + 3 div = 401;  CLS FE: 178 + 6 exp + 3 div = 301
 *  Arithmetic intensity 2.5-2.8 flop/B against a machine balance of ~3 flop/B (117 GFLOP/s,
 *  39 GB/s on one thread): near the ridge, so both bounds matter. The 262144-patch working set
 *  (27-38 MB) may sit partly in the last-level cache; the DRAM triad bound is then loose. */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/membrane.h"

enum { STEPS = 20, REPEATS = 9, NG = 5 };

typedef struct {
  const char *name;
  ptrdiff_t (*k)(MEMBRANE_KERNEL_ARGS);
  int cls;
} Case;

/* Per patch-step counts, derived in the header comment. */
#define EXP_FLOPS 20.0
static double case_bytes(const Case *c) { return c->cls ? 144.0 : 104.0; }
static double case_flops(const Case *c) {
  int fe = c->k == membrane_step_fe || c->k == membrane_step_fe_fast;
  double base = c->cls ? 178.0 + 3.0 : 115.0 + 2.0; /* + divisions */
  double nexp = c->cls ? (fe ? 6.0 : 11.0) : (fe ? 4.0 : 7.0);
  return base + EXP_FLOPS * nexp;
}

/* Machine figures (index = threads): from perf/results/machine.txt, else measured quickly here. */
static double mach_bw[3], mach_flops[3];
static const char *mach_src = "perf/results/machine.txt";

static int read_machine(const char *path) {
  FILE *f = fopen(path, "r");
  if (!f) return 0;
  char line[512];
  int got = 0;
  while (fgets(line, sizeof line, f)) {
    char key[64];
    double v;
    if (sscanf(line, " %63[A-Za-z_0-9] = %lf", key, &v) != 2) continue;
    if (!strcmp(key, "triad_GBs_1t")) mach_bw[1] = v * 1e9, got |= 1;
    else if (!strcmp(key, "triad_GBs_2t")) mach_bw[2] = v * 1e9, got |= 2;
    else if (!strcmp(key, "peak_gflops_1t")) mach_flops[1] = v * 1e9, got |= 4;
    else if (!strcmp(key, "peak_gflops_2t")) mach_flops[2] = v * 1e9, got |= 8;
  }
  fclose(f);
  return got == 15;
}

/* Fallback: triad on 3 x 640 MB, best of 5 (24 B per element) and an 8-chain AVX FMA loop
 * written so that gcc vectorises it (best of 5); coarser than bench_machine. */
static void quick_machine(int thr) {
  const ptrdiff_t nt = 80 * 1000 * 1000;
  double *a = malloc((size_t)nt * 8), *b = malloc((size_t)nt * 8), *c = malloc((size_t)nt * 8);
  double best = 1e30;
  omp_set_num_threads(thr);
  if (a && b && c) {
#pragma omp parallel for default(none) shared(a, b, c, nt) schedule(static)
    for (ptrdiff_t i = 0; i < nt; i++) a[i] = 0.0, b[i] = 1.0, c[i] = 2.0;
    for (int r = 0; r < 6; r++) {
      double t0 = omp_get_wtime();
#pragma omp parallel for default(none) shared(a, b, c, nt) schedule(static)
      for (ptrdiff_t i = 0; i < nt; i++) a[i] = b[i] + 3.0 * c[i];
      double t = omp_get_wtime() - t0;
      if (r > 0 && t < best) best = t;
    }
  }
  mach_bw[thr] = 24.0 * (double)nt / best;
  free(a), free(b), free(c);
  enum { W = 64 }; /* 8 chains x 8 lanes */
  const long it = 20 * 1000 * 1000;
  best = 1e30;
  double sink = 0.0;
  for (int r = 0; r < 5; r++) {
    double t0 = omp_get_wtime();
#pragma omp parallel default(none) firstprivate(it) reduction(+ : sink)
    {
      double x[W];
      for (int k = 0; k < W; k++) x[k] = 0.5 + k * 0x1p-20;
      for (long j = 0; j < it; j++) {
#pragma omp simd
        for (int k = 0; k < W; k++) x[k] = __builtin_fma(x[k], 0.999, 0.001);
      }
      for (int k = 0; k < W; k++) sink += x[k];
    }
    double t = omp_get_wtime() - t0;
    if (t < best) best = t;
  }
  mach_flops[thr] = 2.0 * W * (double)it * thr / best + 0.0 * sink;
}

static ptrdiff_t n;
static double *V, *gNa, *gK, *gL, *ac, *eps, *epl, *I, *g[NG], *g0[NG], *gref[NG], *Iref;

static void reset(void) {
  for (int j = 0; j < NG; ++j) memcpy(g[j], g0[j], (size_t)n * sizeof(double));
}
static void steps(const Case *c, const MembraneParams *p, int ns) {
  for (int s = 0; s < ns; ++s)
    c->k(p, n, 0.01, V, g[0], g[1], g[2], c->cls ? g[3] : NULL, c->cls ? g[4] : NULL, gNa, gK,
         gL, ac, eps, epl, I, NULL); /* G not needed by the explicit cable */
}
static int cmpd(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  n = argc > 1 ? atol(argv[1]) : getenv("NS_BENCH_N") ? atol(getenv("NS_BENCH_N")) : 262144;
  if (n <= 0) return 1;
  double **all[] = {&V, &gNa, &gK, &gL, &ac, &eps, &epl, &I, &Iref};
  for (size_t k = 0; k < sizeof all / sizeof all[0]; ++k) *all[k] = ns_alloc_double(n);
  for (int j = 0; j < NG; ++j) g[j] = ns_alloc_double(n), g0[j] = ns_alloc_double(n), gref[j] = ns_alloc_double(n);
  MembraneParams p;
  membrane_params_default(&p);
  unsigned long long s = 12345;
  for (ptrdiff_t i = 0; i < n; ++i) { /* a spread of voltages, half the patches strained */
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    double u = (double)(s >> 11) * 0x1.0p-53;
    V[i] = -90.0 + 130.0 * u, gNa[i] = 120.0, gK[i] = 36.0, gL[i] = 0.3;
    ac[i] = (i % 2) * 0.5, eps[i] = (i % 3) * 0.05, epl[i] = 0.0;
    for (int j = 0; j < NG; ++j) g0[j][i] = 0.5 * u + 0.1 * j;
  }
  Case cases[] = {{"rl_strict_cls", membrane_step_rl, 1},  {"rl_fast_cls", membrane_step_rl_fast, 1},
                  {"rl_strict_hh", membrane_step_rl, 0},   {"rl_fast_hh", membrane_step_rl_fast, 0},
                  {"fe_fast_cls", membrane_step_fe_fast, 1}};
  const int nc = (int)(sizeof cases / sizeof cases[0]);
  if (getenv("NS_MACHINE_TXT")) mach_src = getenv("NS_MACHINE_TXT");
  if (read_machine(mach_src)) {
    printf("machine (from %s): triad %.1f / %.1f GB/s, peak %.1f / %.1f GFLOP/s on 1 / 2 "
           "threads\n", mach_src, mach_bw[1] * 1e-9, mach_bw[2] * 1e-9, mach_flops[1] * 1e-9,
           mach_flops[2] * 1e-9);
  } else {
    for (int thr = 1; thr <= 2; thr++) quick_machine(thr);
    printf("machine (%s missing; quick measurement here): triad %.1f / %.1f GB/s, peak %.1f / "
           "%.1f GFLOP/s on 1 / 2 threads\n", mach_src, mach_bw[1] * 1e-9, mach_bw[2] * 1e-9,
           mach_flops[1] * 1e-9, mach_flops[2] * 1e-9);
  }
  printf("per patch-step (see the file header; exp = %.0f flops):\n", EXP_FLOPS);
  for (int c = 0; c < nc; ++c) {
    double B = case_bytes(&cases[c]), F = case_flops(&cases[c]);
    printf("  %-14s %4.0f B %4.0f flop  AI %.2f flop/B  bound 1t %s %.0f M/s, 2t %s %.0f M/s\n",
           cases[c].name, B, F, F / B,
           mach_bw[1] / B < mach_flops[1] / F ? "bandwidth" : "flops",
           fmin(mach_bw[1] / B, mach_flops[1] / F) * 1e-6,
           mach_bw[2] / B < mach_flops[2] / F ? "bandwidth" : "flops",
           fmin(mach_bw[2] / B, mach_flops[2] / F) * 1e-6);
  }
  char csv[64][160];
  int ncsv = 0;
  printf("membrane kernels: n = %td patches, %d steps per repeat, %d repeats, dt 0.01 ms\n", n,
         STEPS, REPEATS);
  printf("%-14s %3s %14s %10s %10s %9s %8s\n", "kernel", "thr", "Mpatch-step/s", "ns_median",
         "ns_min", "roofline", "verified");
  for (int c = 0; c < nc; ++c) {
    /* reference: strict kernel with the same population, STEPS steps, 1 thread */
    Case ref = {"ref", cases[c].k == membrane_step_fe_fast ? membrane_step_fe : membrane_step_rl,
                cases[c].cls};
    omp_set_num_threads(1);
    reset();
    steps(&ref, &p, STEPS);
    for (int j = 0; j < NG; ++j) memcpy(gref[j], g[j], (size_t)n * sizeof(double));
    memcpy(Iref, I, (size_t)n * sizeof(double));
    for (int thr = 1; thr <= 2; ++thr) {
      omp_set_num_threads(thr);
      reset();
      steps(&cases[c], &p, STEPS); /* also the warm-up */
      int strict = cases[c].k == membrane_step_rl || cases[c].k == membrane_step_fe;
      int ok = 1;
      for (int j = 0; j < (cases[c].cls ? NG : 3); ++j)
        for (ptrdiff_t i = 0; i < n; ++i)
          if (strict ? g[j][i] != gref[j][i] : !(fabs(g[j][i] - gref[j][i]) <= 1e-12)) ok = 0;
      for (ptrdiff_t i = 0; i < n; ++i)
        if (strict ? I[i] != Iref[i] : !(fabs(I[i] - Iref[i]) <= 1e-10)) ok = 0;
      double t[REPEATS];
      for (int r = 0; r < REPEATS; ++r) {
        double t0 = omp_get_wtime();
        steps(&cases[c], &p, STEPS);
        t[r] = omp_get_wtime() - t0;
      }
      qsort(t, REPEATS, sizeof t[0], cmpd);
      double items = (double)n * STEPS, med = t[REPEATS / 2], mn = t[0];
      double bound = fmin(mach_bw[thr] / case_bytes(&cases[c]), mach_flops[thr] / case_flops(&cases[c]));
      double frac = items / med / bound;
      printf("%-14s %3d %14.1f %10.3f %10.3f %9.3f %8s\n", cases[c].name, thr,
             items / med * 1e-6, med / items * 1e9, mn / items * 1e9, frac, ok ? "yes" : "NO");
      snprintf(csv[ncsv++], sizeof csv[0], "%s,%d,%.4e,%.4f,%.3f,%s,%.0f,%.0f,%s", cases[c].name,
               thr, items / med, med / items * 1e9, frac, ok ? "yes" : "no",
               case_bytes(&cases[c]), case_flops(&cases[c]),
               mach_bw[thr] / case_bytes(&cases[c]) < mach_flops[thr] / case_flops(&cases[c])
                   ? "bandwidth" : "flops");
    }
  }
  printf("\n# note: items = patch-steps; roofline_fraction against min(triad/bytes, peak/flops)\n");
  printf("kernel,threads,items_per_s,ns_per_item,roofline_fraction,verified,bytes_per_item,"
         "flops_per_item,bound\n");
  for (int k = 0; k < ncsv; ++k) printf("%s\n", csv[k]);
  for (size_t k = 0; k < sizeof all / sizeof all[0]; ++k) ns_free(*all[k]);
  for (int j = 0; j < NG; ++j) ns_free(g[j]), ns_free(g0[j]), ns_free(gref[j]);
  return 0;
}
