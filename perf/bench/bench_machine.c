/* The machine's own figures, measured in the same `make bench` run as the kernels, for their
 * roofline fractions:
 *  - STREAM triad a[i] = b[i] + s c[i] on 3 arrays of 640 MB, page-aligned, first touch by the same OpenMP static schedule as the timed loop (so each
 *    thread streams the pages it touched); 1 and 2 threads; best and median of REPS repeats
 *    after a warm-up. Bytes per element: 24 (STREAM convention: reads b, c, write a) and 32
 *    (what the bus carries: the store of a also reads its line first, write-allocate).
 *  - Peak double-precision flops: NCHAIN independent FMA chains x = x m + a on vector
 *    registers (AVX-512 if compiled for it, else AVX2+FMA, else scalar fma), enough chains to
 *    cover FMA latency x pipes (4 cycles x 2 pipes = 8 in flight on current x86), 2 flops per
 *    lane per FMA; best and median of REPS.
 * Output: a readable block, CSV rows (machine_triad, machine_triad_wa, machine_fma) and
 * perf/results/machine.txt (key = value) for the other benches (path: argv[1] or
 * NS_MACHINE_TXT). */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef __x86_64__
#include <immintrin.h>
#endif

enum { REPS = 15, NCHAIN = 16 };
/* 80 M doubles = 640 MB per array. 3 x 80 MB is not enough here: this VM's last-level cache
 * is not reported (no /sys cache entries) but the triad falls from 83 GB/s (3 x 8 MB) to 49
 * (3 x 80 MB) and 44 (3 x 160 MB) and only levels off at ~38 GB/s from 3 x 320 MB on (1 thread;
 * measured 2026-12-12). The 3 x 8 MB triad is also reported, as the cache-resident figure. */
#define TRIAD_N ((ptrdiff_t)80 * 1000 * 1000)
#define TRIAD_LLC_N ((ptrdiff_t)1000 * 1000)

static int cmpd(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

typedef struct {
  double best, median;
  int ok;
} Fig;

/* Triad bandwidth in B/s at 24 B per element. Fresh arrays per thread count so that the first
 * touch matches the schedule being timed. */
static Fig triad(int threads, ptrdiff_t n) {
  const size_t bytes = (size_t)n * sizeof(double);
  double *a = aligned_alloc(4096, bytes), *b = aligned_alloc(4096, bytes),
         *c = aligned_alloc(4096, bytes);
  Fig f = {0, 0, 0};
  if (!a || !b || !c) {
    free(a), free(b), free(c);
    return f;
  }
  const double s = 3.0;
  double t[REPS];
  omp_set_num_threads(threads);
#pragma omp parallel for default(none) shared(a, b, c, n) schedule(static)
  for (ptrdiff_t i = 0; i < n; i++) a[i] = 0.0, b[i] = 1.0, c[i] = 2.0;
  for (int r = -2; r < REPS; r++) { /* two warm-up passes */
    double t0 = omp_get_wtime();
#pragma omp parallel for default(none) shared(a, b, c, n, s) schedule(static)
    for (ptrdiff_t i = 0; i < n; i++) a[i] = b[i] + s * c[i];
    if (r >= 0) t[r] = omp_get_wtime() - t0;
  }
  qsort(t, REPS, sizeof t[0], cmpd);
  f.best = 24.0 * (double)n / t[0];
  f.median = 24.0 * (double)n / t[REPS / 2];
  f.ok = a[0] == 7.0 && a[n / 2] == 7.0 && a[n - 1] == 7.0;
  free(a), free(b), free(c);
  return f;
}

/* One thread's FMA chains: iters x NCHAIN FMAs per lane. Returns the mean over the chains of
 * lane 0 (every chain tends to the fixed point 1; the caller checks that). */
#if defined(__AVX512F__)
#define LANES 8
typedef __m512d vd;
#define VSET(x) _mm512_set1_pd(x)
#define VFMA(x, m, a) _mm512_fmadd_pd(x, m, a)
static double vfirst(vd x) { return _mm512_cvtsd_f64(x); }
#elif defined(__AVX2__) && defined(__FMA__)
#define LANES 4
typedef __m256d vd;
#define VSET(x) _mm256_set1_pd(x)
#define VFMA(x, m, a) _mm256_fmadd_pd(x, m, a)
static double vfirst(vd x) { return _mm256_cvtsd_f64(x); }
#else
#define LANES 1
typedef double vd;
#define VSET(x) (x)
#define VFMA(x, m, a) fma(x, m, a)
static double vfirst(vd x) { return x; }
#endif

static double fma_chains(long iters, double x0, double m, double add) {
  vd vm = VSET(m), va = VSET(add), x[NCHAIN];
  /* distinct starts, or the compiler merges identical chains into one (latency-bound) */
  for (int k = 0; k < NCHAIN; k++) x[k] = VSET(x0 + k * 0x1p-20);
  for (long it = 0; it < iters; it++) {
    /* fully unrolled by the compiler (constant trip count): NCHAIN registers, no memory */
    for (int k = 0; k < NCHAIN; k++) x[k] = VFMA(x[k], vm, va);
  }
  double s = 0.0;
  for (int k = 0; k < NCHAIN; k++) s += vfirst(x[k]);
  return s / NCHAIN;
}

/* Peak flop/s on `threads` threads; iters chosen so one repeat takes ~0.1 s. */
static Fig fma_peak(int threads) {
  const double m = 1.0 - 1.0 / 1024, add = 1.0 / 1024, x0 = 0.5; /* fixed point x* = 1 */
  omp_set_num_threads(threads);
  long iters = 1 << 20;
  for (;;) { /* calibrate on one thread */
    double t0 = omp_get_wtime();
    volatile double sink = fma_chains(iters, x0, m, add);
    (void)sink;
    if (omp_get_wtime() - t0 > 0.05 || iters > (1L << 34)) break;
    iters *= 2;
  }
  double t[REPS];
  int ok = 1;
  for (int r = -1; r < REPS; r++) {
    double t0 = omp_get_wtime(), bad = 0.0;
#pragma omp parallel default(none) firstprivate(iters, x0, m, add) reduction(+ : bad)
    {
      double x = fma_chains(iters, x0, m, add);
      /* x_n = 1 - (1 - x0) m^n: 1 to round-off for these iters (m^n < 1e-40) */
      double want = 1.0 - (1.0 - x0) * pow(m, (double)iters);
      bad += !(fabs(x - want) <= 1e-12);
    }
    if (r >= 0) t[r] = omp_get_wtime() - t0;
    if (bad != 0.0) ok = 0;
  }
  qsort(t, REPS, sizeof t[0], cmpd);
  double flops = 2.0 * LANES * NCHAIN * (double)iters * threads;
  Fig f = {flops / t[0], flops / t[REPS / 2], ok};
  return f;
}

static void cpu_model(char *buf, size_t n) {
  snprintf(buf, n, "unknown");
  FILE *f = fopen("/proc/cpuinfo", "r");
  if (!f) return;
  char line[512];
  while (fgets(line, sizeof line, f))
    if (!strncmp(line, "model name", 10)) {
      char *v = strchr(line, ':');
      if (!v) break;
      v += 1 + (v[1] == ' ');
      v[strcspn(v, "\n")] = 0;
      snprintf(buf, n, "%s", v);
      break;
    }
  fclose(f);
}

int main(int argc, char **argv) {
  const char *out = argc > 1 ? argv[1] : getenv("NS_MACHINE_TXT") ? getenv("NS_MACHINE_TXT")
                                                                     : "perf/results/machine.txt";
  Fig tr[3], tc[3], fl[3];
  for (int th = 1; th <= 2; th++) tr[th] = triad(th, TRIAD_N);
  for (int th = 1; th <= 2; th++) tc[th] = triad(th, TRIAD_LLC_N);
  for (int th = 1; th <= 2; th++) fl[th] = fma_peak(th);
  char cpu[256], date[64], load[64] = "?";
  cpu_model(cpu, sizeof cpu);
  FILE *la = fopen("/proc/loadavg", "r"); /* the machine is shared: record how busy it was */
  if (la) {
    if (fgets(load, sizeof load, la)) { /* keep the 1, 5 and 15 min averages */
      char *sp = load;
      for (int k = 0; k < 3 && sp; k++) sp = strchr(sp + (k > 0), ' ');
      if (sp) *sp = 0;
    }
    fclose(la);
  }
  time_t now = time(NULL);
  strftime(date, sizeof date, "%Y-%m-%dT%H:%M:%S%z", localtime(&now));

  printf("machine: %s, %d logical CPUs (omp_get_num_procs), %s, loadavg %s\n", cpu,
         omp_get_num_procs(), date, load);
  printf("STREAM triad, 3 x %.0f MB, %d repeats (24 B/element; write-allocate 32 B):\n",
         TRIAD_N * 8e-6, REPS);
  for (int th = 1; th <= 2; th++)
    printf("  %d thread(s): best %6.2f GB/s  median %6.2f GB/s   (32 B: best %6.2f, median %6.2f)"
           "  check %s\n", th, tr[th].best * 1e-9, tr[th].median * 1e-9, tr[th].best * 32 / 24e9,
           tr[th].median * 32 / 24e9, tr[th].ok ? "ok" : "FAILED");
  for (int th = 1; th <= 2; th++)
    printf("  cache-resident (3 x %.0f MB), %d thread(s): best %6.2f GB/s  median %6.2f GB/s\n",
           TRIAD_LLC_N * 8e-6, th, tc[th].best * 1e-9, tc[th].median * 1e-9);
  printf("FMA peak, %d chains x %d lanes (%s), %d repeats:\n", NCHAIN, LANES,
         LANES == 8 ? "AVX-512" : LANES == 4 ? "AVX2" : "scalar", REPS);
  for (int th = 1; th <= 2; th++)
    printf("  %d thread(s): best %7.2f GFLOP/s  median %7.2f GFLOP/s  check %s\n", th,
           fl[th].best * 1e-9, fl[th].median * 1e-9, fl[th].ok ? "ok" : "FAILED");

  printf("\n# note: machine_triad items_per_s = bytes/s at 24 B/element (STREAM), machine_triad_wa"
         " at 32 B/element (write-allocate), machine_triad_llc 24 B/element on 3 x 8 MB (cache-resident), machine_fma = flop/s; ns_per_item = 1e9/items_per_s;"
         " medians over %d repeats (best in perf/results/machine.txt)\n", REPS);
  printf("kernel,threads,items_per_s,ns_per_item,roofline_fraction,verified\n");
  for (int th = 1; th <= 2; th++)
    printf("machine_triad,%d,%.4e,%.4e,,%s\n", th, tr[th].median, 1e9 / tr[th].median,
           tr[th].ok ? "yes" : "no");
  for (int th = 1; th <= 2; th++)
    printf("machine_triad_wa,%d,%.4e,%.4e,,%s\n", th, tr[th].median * 32 / 24,
           1e9 * 24 / 32 / tr[th].median, tr[th].ok ? "yes" : "no");
  for (int th = 1; th <= 2; th++)
    printf("machine_triad_llc,%d,%.4e,%.4e,,%s\n", th, tc[th].median, 1e9 / tc[th].median,
           tc[th].ok ? "yes" : "no");
  for (int th = 1; th <= 2; th++)
    printf("machine_fma,%d,%.4e,%.4e,,%s\n", th, fl[th].median, 1e9 / fl[th].median,
           fl[th].ok ? "yes" : "no");

  FILE *f = fopen(out, "w");
  if (!f) {
    perror(out);
    return 1;
  }
  /* triad_GBs_* and peak_gflops_* are the best repeats (what the machine can do; the
   * roofline bound), the medians are kept for comparison on a loaded machine */
  fprintf(f, "# written by build/perf/bench/bench_machine (make bench); GB = 1e9 B\n");
  fprintf(f, "cpu = %s\ndate = %s\nloadavg = %s\nlogical_cpus = %d\n", cpu, date, load,
          omp_get_num_procs());
  fprintf(f, "omp_proc_bind = %s\nomp_places = %s\nomp_wait_policy = %s\n",
          getenv("OMP_PROC_BIND") ? getenv("OMP_PROC_BIND") : "",
          getenv("OMP_PLACES") ? getenv("OMP_PLACES") : "",
          getenv("OMP_WAIT_POLICY") ? getenv("OMP_WAIT_POLICY") : "");
  fprintf(f, "triad_array_MB = %.0f\ntriad_repeats = %d\n", TRIAD_N * 8e-6, REPS);
  for (int th = 1; th <= 2; th++)
    fprintf(f, "triad_GBs_%dt = %.3f\ntriad_median_GBs_%dt = %.3f\ntriad_wa_GBs_%dt = %.3f\n", th,
            tr[th].best * 1e-9, th, tr[th].median * 1e-9, th, tr[th].best * 32 / 24e9);
  for (int th = 1; th <= 2; th++)
    fprintf(f, "triad_llc_GBs_%dt = %.3f\n", th, tc[th].best * 1e-9);
  fprintf(f, "fma_chains = %d\nfma_lanes = %d\n", NCHAIN, LANES);
  for (int th = 1; th <= 2; th++)
    fprintf(f, "peak_gflops_%dt = %.3f\npeak_median_gflops_%dt = %.3f\n", th, fl[th].best * 1e-9,
            th, fl[th].median * 1e-9);
  int ok = tr[1].ok && tr[2].ok && tc[1].ok && tc[2].ok && fl[1].ok && fl[2].ok;
  fprintf(f, "verified = %s\n", ok ? "yes" : "no");
  fclose(f);
  printf("# wrote %s\n", out);
  return !ok;
}
