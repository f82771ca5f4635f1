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
 *   implicit (BE/CN) step: forward read v, g_face, 1/C, src, write e, y; back read e, y, v,
 *               write v                                           = 80 B (grounded; the
 *               ephaptic block solve is compute-bound, ~3 nf^3 flops per node row)
 * The CSV rows carry these bytes (bytes_per_item; flops_per_item is not counted) and the bound
 * (bandwidth; flops for the ephaptic implicit rows) for tools/perf_collect.py.
 * Whole-step rows (cable_step, the time loop's call) on the default scene's cable: 4 fibres
 * x 80 slices of 0.25 um, radius 0.35 um, dt = 10 us: RKL2 needs ~252 stages (306 ephaptic),
 * reported per node-stage; the implicit steps per node-step. Before the serial path skipped
 * the OpenMP region (kernels/cable_diffusion.c run()), this machine measured 8.3 ns (grounded)
 * and 10.9 ns (ephaptic) per node-stage for cable_rkl2_step_4x80: ~2 us of libgomp team
 * start-up per stage, even for an if(0) region.
 * Verified: the first repeat is checked against a plain scalar reference of the same update
 * (RKL2 step: the stage recurrence on the reference right-hand side; implicit: the residual
 * of the theta-method equation at the new state). */
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* Benchmarks the module's internals (its CableOp, halo, dt_expl): the private header. */
#include "../src/electric/cable_impl.h"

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

/* stage: 0 FE kernel, 1 RKL2 stage kernel, 2 whole RKL2 step, 3 BE step, 4 CN step */
typedef struct { const char *name; int nf, n, eph, stage, scene; } Case;
enum { K_FE = 0, K_STAGE = 1, K_RKL2 = 2, K_BE = 3, K_CN = 4 };

/* RKL2 step by the textbook recurrence on ref_rhs (no in-place tricks), for verification. */
static void ref_rkl2(const Cable *c, double *v, const double *src, double dt, int s) {
  const ptrdiff_t nn = (ptrdiff_t)c->nf * c->ld;
  double *y0 = cable_alloc_field(c), *m0 = cable_alloc_field(c), *a = cable_alloc_field(c),
         *b = cable_alloc_field(c), *t = cable_alloc_field(c), mu, nu, mut, gt;
  memcpy(y0, v, nn * sizeof *v);
  for (int f = 0; f < c->nf; f++)
    for (int k = 0; k < c->n; k++) m0[f * c->ld + k] = ref_rhs(&c->op, y0, src, f, k);
  cable_rkl2_coeffs(s, 1, &mu, &nu, &mut, &gt);
  for (ptrdiff_t i = 0; i < nn; i++) { b[i] = y0[i]; a[i] = y0[i] + mut * dt * m0[i]; }
  for (int j = 2; j <= s; j++) { /* a = Y_{j-1}, b = Y_{j-2} */
    cable_rkl2_coeffs(s, j, &mu, &nu, &mut, &gt);
    for (int f = 0; f < c->nf; f++)
      for (int k = 0; k < c->n; k++) {
        const ptrdiff_t i = f * c->ld + k;
        t[i] = mu * a[i] + nu * b[i] + (1 - mu - nu) * y0[i] + mut * dt * ref_rhs(&c->op, a, src, f, k) +
               gt * dt * m0[i];
      }
    double *x = b; b = a; a = t; t = x;
  }
  memcpy(v, a, nn * sizeof *v);
  ns_free(y0); ns_free(m0); ns_free(a); ns_free(b); ns_free(t);
}

static void bench_case(const Case *cs, int threads, double bw) {
  CableConfig cfg;
  cable_config_default(&cfg);
  double *hz = malloc(cs->n * sizeof *hz);
  for (int k = 0; k < cs->n; k++) hz[k] = cs->scene ? 0.25e-6 : 1e-4; /* 0.25 / 100 um slices */
  cfg.nf = cs->nf; cfg.n = cs->n; cfg.hz_m = hz; cfg.radius_default_um = cs->scene ? 0.35 : 5.0;
  cfg.ephaptic = cs->eph; cfg.ecm_area_cm2 = cs->scene ? 2e-9 : 1e-6; cfg.rho_e_ohm_cm = 70.0;
  Cable c;
  NsError err;
  if (cable_init(&c, &cfg, &err)) { printf("# %s\n", err.msg); exit(1); }
  const ptrdiff_t nn = (ptrdiff_t)cs->nf * c.ld, items = (ptrdiff_t)cs->nf * cs->n;
  double *v = cable_alloc_field(&c), *src = cable_alloc_field(&c), *y1 = cable_alloc_field(&c),
         *y0 = cable_alloc_field(&c), *my0 = cable_alloc_field(&c), *chk = cable_alloc_field(&c);
  omp_set_num_threads(threads);
  for (ptrdiff_t i = 0; i < nn; i++) {
    v[i] = -65.0 + sin(0.001 * i); y1[i] = v[i] + 0.1 * cos(0.003 * i); y0[i] = -65.0;
    my0[i] = 0.01; src[i] = 1e-9 * (i % 7);
  }
  const double dt = 0.5 * c.dt_expl, mu = 1.7, nu = -0.7, mdt = 0.3 * dt, gdt = -0.1 * dt;
  const double dts = 0.01; /* whole-step rows: the membrane step */
  const CableMethod meth = cs->stage == K_RKL2 ? CABLE_RKL2 : cs->stage == K_BE ? CABLE_IMPLICIT : CABLE_CN;
  CableStepInfo info = {0, 1, 0, 0};
  int verified = 1;
  if (cs->stage >= K_RKL2) { /* whole steps: verify one, then time */
    memcpy(chk, v, nn * sizeof *v);
    if (cable_step(&c, v, src, dts, meth, &info, &err)) { printf("# %s\n", err.msg); exit(1); }
    double sc = 0.0, worst = 0.0;
    for (ptrdiff_t i = 0; i < nn; i++) sc = fmax(sc, fabs(chk[i]));
    if (cs->stage == K_RKL2) {
      ref_rkl2(&c, chk, src, dts, info.stages);
      for (ptrdiff_t i = 0; i < nn; i++) worst = fmax(worst, fabs(chk[i] - v[i]));
    } else { /* v1 - v0 = dt (theta M(v1) + (1 - theta) M(v0)), relative to dt |M| ~ |V| */
      const double th = cs->stage == K_BE ? 1.0 : 0.5;
      for (int f = 0; f < cs->nf; f++)
        for (int k = 0; k < cs->n; k++) {
          const ptrdiff_t i = f * c.ld + k;
          const double r = v[i] - chk[i] - dts * (th * ref_rhs(&c.op, v, src, f, k) +
                                                  (1 - th) * ref_rhs(&c.op, chk, src, f, k));
          /* the residual scales with the stiffness: each term is ~ dt/dt_expl |V| */
          worst = fmax(worst, fabs(r) / (1.0 + dts / c.dt_expl));
        }
    }
    verified = worst <= 1e-11 * sc;
    if (!verified) printf("# %s: verification error %.3e (scale %.3e)\n", cs->name, worst, sc);
  } else { /* verification against the reference, one application */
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
  /* steps per repeat: about 0.1 s of work at an assumed ~1 ns per node-step (stage) */
  const int per_call = cs->stage == K_RKL2 ? info.stages : 1;
  const double guess = cs->eph && cs->stage >= K_BE ? 30.0 : cs->stage >= K_BE ? 5.0 : 1.0;
  const int steps = (int)fmax(3.0, 1e8 / (double)items / per_call / guess);
  double t[REPS];
  for (int r = -1; r < REPS; r++) {
    const double t0 = now();
    for (int s = 0; s < steps; s++) {
      if (cs->stage >= K_RKL2) cable_step(&c, v, src, dts, meth, NULL, &err);
      else if (cs->stage) cable_kernel_rkl2_stage(&c.op, src, mu, nu, mdt, gdt, y1, v, y0, my0, v);
      else cable_kernel_fe(&c.op, src, dt, v, c.halo);
    }
    if (r >= 0) t[r] = now() - t0;
  }
  qsort(t, REPS, sizeof *t, cmp);
  const double per = t[REPS / 2] / ((double)steps * items * per_call);
  const double bytes = cs->stage == K_FE ? 40.0 : cs->stage <= K_RKL2 ? 64.0 : 80.0;
  printf("%s,%d,%.4e,%.4f,%.3f,%d,%.0f,,%s\n", cs->name, threads, 1.0 / per, per * 1e9,
         bytes / per / bw, verified, bytes, cs->eph && cs->stage >= K_BE ? "flops" : "bandwidth");
  fflush(stdout);
  ns_free(v); ns_free(src); ns_free(y1); ns_free(y0); ns_free(my0); ns_free(chk);
  cable_fini(&c);
  free(hz);
}

int main(int argc, char **argv) {
  const char *only = argc > 1 ? argv[1] : NULL; /* optional substring filter on case names */
  const Case cases[] = {
      {"cable_fe_4x2e6", 4, 2000000, 0, 0, 0},       {"cable_rkl2_stage_4x2e6", 4, 2000000, 0, 1, 0},
      {"cable_fe_4x1e5", 4, 100000, 0, 0, 0},        {"cable_rkl2_stage_4x1e5", 4, 100000, 0, 1, 0},
      {"cable_fe_eph_4x1e5", 4, 100000, 1, 0, 0},    {"cable_rkl2_stage_eph_4x1e5", 4, 100000, 1, 1, 0},
      {"cable_fe_4000x100", 4000, 100, 0, 0, 0},     {"cable_rkl2_stage_4000x100", 4000, 100, 0, 1, 0},
      /* whole steps: RKL2 per node-stage, implicit per node-step (dt = 10 us) */
      {"cable_rkl2_step_4x80", 4, 80, 0, K_RKL2, 1},     {"cable_rkl2_step_eph_4x80", 4, 80, 1, K_RKL2, 1},
      {"cable_implicit_4x80", 4, 80, 0, K_BE, 1},        {"cable_cn_4x80", 4, 80, 0, K_CN, 1},
      {"cable_implicit_eph_4x80", 4, 80, 1, K_BE, 1},    {"cable_implicit_4x1e5", 4, 100000, 0, K_BE, 0},
      {"cable_cn_4x1e5", 4, 100000, 0, K_CN, 0},         {"cable_implicit_eph_4x1e5", 4, 100000, 1, K_BE, 0},
  };
  double bw[3];
  for (int th = 1; th <= 2; th++) bw[th] = triad(th);
  printf("# STREAM triad (24 B/element, 3 x 160 MB): %.2f GB/s on 1 thread, %.2f GB/s on 2\n",
         bw[1] * 1e-9, bw[2] * 1e-9);
  printf("# bytes per node-step assumed: FE 40, RKL2 stage 64 (see the file header)\n");
  printf("kernel,threads,items_per_s,ns_per_item,roofline_fraction,verified,bytes_per_item,"
         "flops_per_item,bound\n");
  for (int th = 1; th <= 2; th++)
    printf("stream_triad,%d,%.4e,%.4f,1.000,1,24,,bandwidth\n", th, bw[th] / 24.0, 24e9 / bw[th]);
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
