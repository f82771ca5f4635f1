/* Membrane kernel throughput: patch-steps/s and ns per patch-step, strict vs fast-math kernels,
 * 1 and 2 threads, with and without the CLS population. Warm-up, then >= 7 timed repeats of
 * STEPS steps over n patches; median and min reported. Each case is verified against the
 * strict kernel (same start, same steps): "yes" when every gate agrees to 1e-12 and the
 * current to 1e-10 uA/cm^2 (strict at another thread count must agree bit for bit).
 * Usage: bench_membrane [n_patches] (default 262144; env NS_BENCH_N also works).
 * Output: a readable table, then CSV lines kernel,threads,items_per_s,ns_per_item,verified. */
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
  char csv[64][128];
  int ncsv = 0;
  printf("membrane kernels: n = %td patches, %d steps per repeat, %d repeats, dt 0.01 ms\n", n,
         STEPS, REPEATS);
  printf("%-14s %3s %14s %10s %10s %8s\n", "kernel", "thr", "Mpatch-step/s", "ns_median", "ns_min", "verified");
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
      printf("%-14s %3d %14.1f %10.3f %10.3f %8s\n", cases[c].name, thr, items / med * 1e-6,
             med / items * 1e9, mn / items * 1e9, ok ? "yes" : "NO");
      snprintf(csv[ncsv++], sizeof csv[0], "%s,%d,%.4e,%.4f,%s", cases[c].name, thr, items / med,
               med / items * 1e9, ok ? "yes" : "no");
    }
  }
  printf("\nkernel,threads,items_per_s,ns_per_item,verified\n");
  for (int k = 0; k < ncsv; ++k) printf("%s\n", csv[k]);
  for (size_t k = 0; k < sizeof all / sizeof all[0]; ++k) ns_free(*all[k]);
  for (int j = 0; j < NG; ++j) ns_free(g[j]), ns_free(g0[j]), ns_free(gref[j]);
  return 0;
}
