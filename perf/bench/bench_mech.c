/* Mechanics throughput: one relaxation sweep = hex8 force kernel (no state write) + node update,
 * per cell ("element-step"), for the elastic and the plastic (every cell returns) paths, 1 and
 * 2 threads, median of 9 repeats. Also the force kernel alone. Roofline fraction: the bytes an
 * element-step must move (counted below) at the measured rate over a STREAM triad measured
 * with the same thread count. verified = optimised kernel matches the reference kernel to
 * 1e-12 and two runs are bit-identical.
 * Production solves: the default scene's mechanics grid (31 x 31 x 80 cells, 0.07 x 0.07 x 0.25 um,
 * one material) under 5 % stretch and 192 kPa, load on (2 ms) and off (67 ms) with the default
 * quasi-static solver, 2 threads, median of 3 (machine shared): items_per_s = solve sequences
 * per second, ns_per_item = ns per sequence, roofline_fraction = evaluations per sequence
 * (the column's other meaning does not apply), verified = converged and bit-identical repeats.
 * CSV: kernel,threads,items_per_s,ns_per_item,roofline_fraction,verified,bytes_per_item,
 * flops_per_item,bound (the bound that applies on this machine's balance; roofline_fraction
 * stays the bandwidth fraction against the triad measured just before). */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nervesim/grid.h"
#include "nervesim/mech.h"
/* White-box for the kernel rows only: they drive the force kernel and the node update on a
 * state's own arrays (src/mech/mech_impl.h); the production rows use the public API. */
#include "../src/mech/mech_impl.h"

#define REPS 9

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double triad(int threads) {
  const ptrdiff_t n = 1 << 23;
  double *a = ns_alloc_double(n), *b = ns_alloc_double(n), *c = ns_alloc_double(n), t[REPS];
  omp_set_num_threads(threads);
#pragma omp parallel for default(none) shared(a, b, c) schedule(static)
  for (ptrdiff_t i = 0; i < n; i++) a[i] = 0, b[i] = 1, c[i] = 2;
  for (int r = 0; r < REPS; r++) {
    double t0 = now();
#pragma omp parallel for default(none) shared(a, b, c) schedule(static)
    for (ptrdiff_t i = 0; i < n; i++) a[i] = b[i] + 3.0 * c[i];
    t[r] = now() - t0;
  }
  qsort(t, REPS, sizeof *t, cmp);
  ns_free(a), ns_free(b), ns_free(c);
  return 24.0 * n / t[REPS / 2];
}

/* Bytes per element-step (cells ~ nodes): kernel reads u, u_n (24+24), sig_n (48), ep_n (8),
 * r read+write (48); update reads minv (8), mask (1), r (24), rprev rw (48), v rw (48), u rw (48). */
static const double BYTES_SWEEP = 24 + 24 + 48 + 8 + 48 + 8 + 1 + 24 + 48 + 48 + 48;
static const double BYTES_KERNEL = 24 + 24 + 48 + 8 + 48;
/* Flops per element-step, hand count of kernels/mech_hex8.c (Jaumann, no viscosity, no energy
 * terms, as benchmarked; add/sub/mul 1, an FMA-able a*b+c 2, a division 1, sqrt 1; approximate,
 * +-10 %): loop 1, F, F_n, hourglass amplitudes: 2 x 24-add Hadamards + 6 scalings per component
 * = 183; Hughes-Winget trial stress (dF, F_mid, cofactor, G = dF F_mid^-1, d, the Cayley
 * rotation R, R S R^T, C : d) = 260 (+6 for the eigenstrain increment); loop 3 (cofactor, P =
 * sigma cof F, hourglass stiffness and forces, the transpose butterflies) = 220; scatter 48:
 * elastic kernel ~720. The radial return (kernels/mech_material.c: J2, sqrt, hardening, the
 * scaling) adds ~60 on the plastic path. The node update (kernels/mech_relax.c) ~25 per
 * component = 75. The sweep is bandwidth-bound (329 B / triad > flops / peak on this machine);
 * the kernel alone is flop-bound (152 B is less than its ~720 flops at ~3 flop/B balance). */
static const double FLOPS_KERNEL_ELASTIC = 720, FLOPS_RETURN = 60, FLOPS_UPDATE = 75;

/* One production solve sequence (load on at 2 ms, off at 67 ms). */
static int production_once(int load, double *t, long *evals, double *uz) {
  Grid g;
  if (grid_create_uniform(&g, 31, 31 * 0.07e-6, 31, 31 * 0.07e-6, 80, 20e-6) != NS_OK) return 0;
  MechParams p;
  mech_params_default(&p);
  if (load == 0) p.load.stretch = 1, p.load.end_displacement_m = 0.05 * 20e-6;
  else p.load.pressure_Pa = 192e3;
  MechState *st;
  if (mech_create(&st, &g, &p, NULL, NULL) != NS_OK) return 0;
  MechSolveInfo a, b;
  double t0 = now();
  int ok = mech_advance(st, 3e-3, &a) == NS_OK && mech_advance(st, 70e-3, &b) == NS_OK;
  *t = now() - t0;
  *evals = a.iterations + b.iterations;
  ptrdiff_t ns;
  MechCounts n;
  mech_counts(st, &n);
  *uz = mech_displacement(st, &ns)[2 * ns + n.nnode - 1];
  mech_destroy(st);
  grid_destroy(&g);
  return ok;
}

static void production_rows(void) {
  omp_set_num_threads(2);
  for (int load = 0; load < 2; load++) {
    double t[3], uz[3];
    long ev[3];
    int ok = 1;
    for (int r = 0; r < 3; r++) ok &= production_once(load, &t[r], &ev[r], &uz[r]);
    ok &= ev[0] == ev[1] && ev[1] == ev[2] && uz[0] == uz[1] && uz[1] == uz[2];
    qsort(t, 3, sizeof *t, cmp);
    printf("# production %s: %.2f %.2f %.2f s, %ld evaluations\n", load ? "192 kPa" : "5 % stretch",
           t[0], t[1], t[2], ev[0]);
    printf("%s,2,%.4g,%.4g,%ld,%d,,,\n", load ? "mech_solve_prod_192kPa" : "mech_solve_prod_stretch5",
           1.0 / t[1], 1e9 * t[1], ev[0], ok);
  }
}

int main(int argc, char **argv) {
  int nx = 64, ny = 64, nz = 32;
  if (argc > 1) nx = ny = atoi(argv[1]), nz = nx / 2;
  Grid g;
  grid_create_uniform(&g, nx, 10e-6, ny, 10e-6, nz, 20e-6);
  printf("# bench_mech: grid %dx%dx%d = %td cells\n", nx, ny, nz, g.ncell);
  printf("kernel,threads,items_per_s,ns_per_item,roofline_fraction,verified,bytes_per_item,"
         "flops_per_item,bound\n");
  for (int plastic = 0; plastic < 2; plastic++) {
    MechParams p;
    mech_params_default(&p);
    if (!plastic)
      for (int r = 0; r < 3; r++) p.mat[r].npts = 0;
    MechState *st;
    if (mech_create(&st, &g, &p, NULL, NULL)) return 1;
    /* committed state: plastic -> at yield under axial stress, so every trial returns */
    for (ptrdiff_t c = 0; c < st->ncell; c++) st->fld.sig_n[2 * st->cs + c] = plastic ? 0.25e9 : 0.1e9;
    for (ptrdiff_t n = 0; n < st->nnode; n++) {
      int i = (int)(n % (nx + 1)), k = (int)(n / ((ptrdiff_t)(nx + 1) * (ny + 1)));
      st->fld.u[2 * st->ns + n] = 1e-3 * k * 20e-6 / nz + 1e-9 * sin(0.1 * i);
      st->fld.minv[n] = 1e-3;
    }
    MechHexArgs a;
    memset(&a, 0, sizeof a);
    a.nx = nx, a.ny = ny, a.nz = nz, a.hx = g.hx, a.hy = g.hy, a.hz = g.hz, a.ns = st->ns, a.cs = st->cs;
    a.u = st->fld.u, a.u_n = st->fld.u_n, a.sig_n = st->fld.sig_n, a.ep_n = st->fld.ep_n, a.be_n = st->fld.be_n;
    a.mat = st->matk, a.hg_kappa = 0.05, a.layer_sums = st->fld.layer_sums, a.r = st->fld.r;
    MechRelaxArgs ra = {st->nnode, st->ns, st->fld.minv, st->fld.bc, st->fld.r, st->fld.rprev, st->fld.v, st->fld.u, NULL,
                        0.99, 1.0, 0.0, 0.0, st->fld.rpart};
    /* verification: against the reference kernel, and bit-identical repeat */
    double *rref = ns_alloc_double(3 * st->ns), *r2 = ns_alloc_double(3 * st->ns);
    MechHexSums hs;
    a.r = rref;
    mech_hex8_forces_ref(&a, &hs);
    a.r = st->fld.r;
    mech_hex8_forces(&a, &hs);
    ptrdiff_t npl = hs.nplastic;
    double fm = 0, df = 0;
    for (ptrdiff_t i = 0; i < 3 * st->ns; i++) fm = fmax(fm, fabs(rref[i])), df = fmax(df, fabs(rref[i] - st->fld.r[i]));
    memcpy(r2, st->fld.r, 3 * st->ns * sizeof(double));
    mech_hex8_forces(&a, &hs);
    int verified = df <= 1e-12 * fm && !memcmp(r2, st->fld.r, 3 * st->ns * sizeof(double));
    printf("# %s: %td of %td cells return; kernel vs reference %.1e; verified %d\n",
           plastic ? "plastic" : "elastic", npl, st->ncell, df / fm, verified);
    for (int th = 1; th <= 2; th++) {
      double bw = triad(th);
      omp_set_num_threads(th);
      double tk[REPS], ts[REPS];
      const int sweeps = 10;
      for (int r = 0; r < REPS; r++) {
        double t0 = now();
        for (int s = 0; s < sweeps; s++) mech_hex8_forces(&a, &hs);
        tk[r] = (now() - t0) / sweeps;
        t0 = now();
        for (int s = 0; s < sweeps; s++) {
          MechRelaxSums rs;
          mech_hex8_forces(&a, &hs);
          mech_relax_update(&ra, &rs);
        }
        ts[r] = (now() - t0) / sweeps;
      }
      qsort(tk, REPS, sizeof *tk, cmp);
      qsort(ts, REPS, sizeof *ts, cmp);
      double ik = st->ncell / tk[REPS / 2], is = st->ncell / ts[REPS / 2];
      const char *nm = plastic ? "mech_sweep_plastic" : "mech_sweep_elastic";
      const char *nk = plastic ? "mech_hex8_plastic" : "mech_hex8_elastic";
      const double fk = FLOPS_KERNEL_ELASTIC + (plastic ? FLOPS_RETURN : 0);
      printf("%s,%d,%.4g,%.4g,%.3f,%d,%.0f,%.0f,bandwidth\n", nm, th, is, 1e9 / is,
             is * BYTES_SWEEP / bw, verified, BYTES_SWEEP, fk + FLOPS_UPDATE);
      printf("%s,%d,%.4g,%.4g,%.3f,%d,%.0f,%.0f,flops\n", nk, th, ik, 1e9 / ik,
             ik * BYTES_KERNEL / bw, verified, BYTES_KERNEL, fk);
      printf("# triad %d thread(s): %.2f GB/s\n", th, bw / 1e9);
    }
    ns_free(rref), ns_free(r2);
    mech_destroy(st);
  }
  grid_destroy(&g);
  if (argc > 2 && atoi(argv[2]) == 0) return 0;  /* bench_mech N 0: kernels only */
  production_rows();
  return 0;
}
