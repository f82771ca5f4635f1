/* Cable kernel benchmark: node-steps/s and ns per node-step of the explicit (in-place FE)
 * update and one RKL2 stage, grounded and ephaptic, for 4 fibres x 1e5 nodes and for many
 * short fibres (4000 x 100), on 1 and 2 threads, plus 4 x 2e6 (working set 0.25-0.45 GB, far
 * beyond any cache: 4 x 1e5 is 13-22 MB and may sit partly in L3); median of 9 repeats after a warm-up. The
 * STREAM triad a = b + s c on arrays >> cache is measured in the same run, and each case
 * reports its achieved fraction of a triad (same thread count) measured just before it.
 *
 * Bytes per node-step assumed (8 B doubles, STREAM convention: no write-allocate counted;
 * the cable writes only lines it has just read, so it has none):
 *   FE:         read v, g_face, 1/C, src; write v                 = 40 B
 *   RKL2 stage: read Y_j-1, Y_j-2, Y0, M(Y0), g_face, 1/C, src; write Y_j (over Y_j-2) = 64 B
 * (The ephaptic variant adds alpha per face, shared by the fibres: counted as 40/64 B too.)
 * Verified: the first repeat is checked against a plain scalar reference of the same update. */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "nervesim/cable.h"

#define REPS 9

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  const double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* STREAM triad bandwidth (B/s, 24 B per element), median of REPS. */
static double triad(int threads) {
  const ptrdiff_t n = 20 * 1000 * 1000; /* 3 x 160 MB */
  double *a = ns_alloc_double(n), *b = ns_alloc_double(n), *c = ns_alloc_double(n), t[REPS];
  const double s = 3.0;
  omp_set_num_threads(threads);
#pragma omp parallel for default(none) shared(a, b, c, n) schedule(static)
  for (ptrdiff_t i = 0; i < n; i++) { a[i] = 0.0; b[i] = 1.0; c[i] = 2.0; } /* first touch */
  for (int r = -1; r < REPS; r++) {
    const double t0 = now();
#pragma omp parallel for default(none) shared(a, b, c, n, s) schedule(static)
    for (ptrdiff_t i = 0; i < n; i++) a[i] = b[i] + s * c[i];
    if (r >= 0) t[r] = now() - t0;
  }
  qsort(t, REPS, sizeof *t, cmp);
  const double bw = 24.0 * n / t[REPS / 2];
  if (a[n / 2] != 7.0) printf("# triad check failed\n");
  ns_free(a); ns_free(b); ns_free(c);
  return bw;
}

/* Plain reference of the FE update / RKL2 stage at node (f, k) (grounded or ephaptic). */
static double ref_rhs(const CableOp *op, const double *y, const double *src, int f, int k) {
  double in = 0.0;
  for (int side = 0; side < 2; side++) {
    const int q = k + side, kl = q - 1, kr = q; /* face q joins node q-1 and q */
    const double vl = kl >= 0 ? y[f * op->ld + kl] : op->v_bc;
    const double vr = kr < op->n ? y[f * op->ld + kr] : op->v_bc;
    double S = 0.0;
    if (op->alpha && op->alpha[q] > 0)
      for (int j = 0; j < op->nf; j++)
        S += op->gf[j * op->ldf + q] * (y[j * op->ld + q] - y[j * op->ld + q - 1]);
    const double J = op->gf[f * op->ldf + q] * ((vr - vl) - (op->alpha ? op->alpha[q] * S : 0.0));
    in += side ? J : -J;
  }
  return op->invc[f * op->ld + k] * (in + src[f * op->ld + k]);
}

typedef struct { const char *name; int nf, n, eph, stage; } Case;

static void bench_case(const Case *cs, int threads, double bw) {
  CableConfig cfg;
  cable_config_default(&cfg);
  double *hz = malloc(cs->n * sizeof *hz);
  for (int k = 0; k < cs->n; k++) hz[k] = 1e-4; /* 100 um slices */
  cfg.nf = cs->nf; cfg.n = cs->n; cfg.hz_m = hz; cfg.radius_default_um = 5.0;
  cfg.ephaptic = cs->eph; cfg.ecm_area_cm2 = 1e-6; cfg.rho_e_ohm_cm = 70.0;
  Cable c;
  NsError err;
  if (cable_create(&c, &cfg, &err)) { printf("# %s\n", err.msg); exit(1); }
  const ptrdiff_t nn = (ptrdiff_t)cs->nf * c.ld, items = (ptrdiff_t)cs->nf * cs->n;
  double *v = cable_alloc_field(&c), *src = cable_alloc_field(&c), *y1 = cable_alloc_field(&c),
         *y0 = cable_alloc_field(&c), *my0 = cable_alloc_field(&c), *chk = cable_alloc_field(&c);
  omp_set_num_threads(threads);
  for (ptrdiff_t i = 0; i < nn; i++) {
    v[i] = -65.0 + sin(0.001 * i); y1[i] = v[i] + 0.1 * cos(0.003 * i); y0[i] = -65.0;
    my0[i] = 0.01; src[i] = 1e-9 * (i % 7);
  }
  const double dt = 0.5 * c.dt_expl, mu = 1.7, nu = -0.7, mdt = 0.3 * dt, gdt = -0.1 * dt;
  int verified = 1;
  { /* verification against the reference, one application */
    memcpy(chk, v, nn * sizeof *v);
    if (cs->stage) cable_kernel_rkl2_stage(&c.op, src, mu, nu, mdt, gdt, y1, v, y0, my0, v);
    else cable_kernel_fe(&c.op, src, dt, v, c.halo);
    const double *yin = cs->stage ? y1 : chk;
    for (int f = 0; f < cs->nf && verified; f++)
      for (int k = 0; k < cs->n; k++) {
        const ptrdiff_t i = f * c.ld + k;
        const double m = ref_rhs(&c.op, yin, src, f, k);
        const double r = cs->stage ? y0[i] + (mu * (y1[i] - y0[i]) + nu * (chk[i] - y0[i]) +
                                              mdt * m + gdt * my0[i])
                                   : chk[i] + dt * m;
        if (!(fabs(r - v[i]) <= 1e-12 * fabs(r))) { verified = 0; break; }
      }
  }
  /* steps per repeat: about 0.1 s of work at an assumed ~1 ns per node-step */
  const int steps = (int)fmax(3.0, 1e8 / (double)items);
  double t[REPS];
  for (int r = -1; r < REPS; r++) {
    const double t0 = now();
    for (int s = 0; s < steps; s++) {
      if (cs->stage) cable_kernel_rkl2_stage(&c.op, src, mu, nu, mdt, gdt, y1, v, y0, my0, v);
      else cable_kernel_fe(&c.op, src, dt, v, c.halo);
    }
    if (r >= 0) t[r] = now() - t0;
  }
  qsort(t, REPS, sizeof *t, cmp);
  const double per = t[REPS / 2] / ((double)steps * items), bytes = cs->stage ? 64.0 : 40.0;
  printf("%s,%d,%.4e,%.4f,%.3f,%d\n", cs->name, threads, 1.0 / per, per * 1e9,
         bytes / per / bw, verified);
  fflush(stdout);
  ns_free(v); ns_free(src); ns_free(y1); ns_free(y0); ns_free(my0); ns_free(chk);
  cable_destroy(&c);
  free(hz);
}

int main(int argc, char **argv) {
  const char *only = argc > 1 ? argv[1] : NULL; /* optional substring filter on case names */
  const Case cases[] = {
      {"cable_fe_4x2e6", 4, 2000000, 0, 0},       {"cable_rkl2_stage_4x2e6", 4, 2000000, 0, 1},
      {"cable_fe_4x1e5", 4, 100000, 0, 0},        {"cable_rkl2_stage_4x1e5", 4, 100000, 0, 1},
      {"cable_fe_eph_4x1e5", 4, 100000, 1, 0},    {"cable_rkl2_stage_eph_4x1e5", 4, 100000, 1, 1},
      {"cable_fe_4000x100", 4000, 100, 0, 0},     {"cable_rkl2_stage_4000x100", 4000, 100, 0, 1},
  };
  double bw[3];
  for (int th = 1; th <= 2; th++) bw[th] = triad(th);
  printf("# STREAM triad (24 B/element, 3 x 160 MB): %.2f GB/s on 1 thread, %.2f GB/s on 2\n",
         bw[1] * 1e-9, bw[2] * 1e-9);
  printf("# bytes per node-step assumed: FE 40, RKL2 stage 64 (see the file header)\n");
  printf("kernel,threads,items_per_s,ns_per_item,roofline_fraction,verified\n");
  for (int th = 1; th <= 2; th++) printf("stream_triad,%d,%.4e,%.4f,1.000,1\n", th, bw[th] / 24.0, 24e9 / bw[th]);
  for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
    for (int th = 1; th <= 2; th++)
      if (!only || strstr(cases[i].name, only)) {
        /* the machine may be shared: compare with a triad measured just before */
        const double b = triad(th);
        printf("# triad before %s on %d thread(s): %.2f GB/s\n", cases[i].name, th, b * 1e-9);
        bench_case(&cases[i], th, b);
      }
  return 0;
}
