/* Adaptive membrane steps (numerics.dt_control = adaptive, src/electric/elec_adapt.c) on a
 * small thin axon (2 mm, 1 um, one spike at 1 ms, quiet from about 8 ms to 20 ms), against a
 * fixed-step reference of the same grid at dt = 2 us (second order: its own time error is
 * about 1/25 of the 10 us run's 1 mV, 0.04 mV):
 *  (a) at dt_atol_mV = 0.01 the L-infinity error in V (every slice, every probe time) is below
 *      100 atol: the estimate bounds the local error per step, and the spike's passage sums
 *      some hundred of them (measured 0.38 mV);
 *  (b) ten times tighter: the error falls by 10^(2/3) (error per step ~ h^3 = atol, global
 *      ~ h^2 ~ atol^(2/3)) within a factor 2, the step count grows by about 10^(1/3);
 *  (c) the quiet stretch 10-20 ms takes one step per probe interval (40), against 400 fixed
 *      steps of 25 us; and the adaptive run beats the fixed 10 us run on both error and steps
 *      (3x fewer). */
#include "ns_test.h"

#include <stdlib.h>

#include "test_scene_util.h"

typedef struct {
  long steps;
  double *v; /* /profiles/f1/V_mV, slices x samples */
  size_t n;
} Run;

static Run run(const char *extra[], int nextra) {
  const char *sets[16] = {"scene.t_end_ms=20", "bundle.length_um=2000", "grid.hz_um=20",
                          "stimulus.start_ms=1", "output.probe_interval_ms=0.25",
                          "output.probe_z_fraction=0.5", "numerics.allow_coarse_dt=true"};
  int n = 7;
  for (int i = 0; i < nextra && n < 16; i++) sets[n++] = extra[i];
  RunResult r = run_scene_read("scenes/thin_axon.ini", sets, n, "/profiles/f1/V_mV");
  if (r.rc) fail_msg("%s", r.err.msg);
  summary_free(&r.sum);
  return (Run){.steps = r.steps, .v = r.data, .n = r.ndata};
}

static double linf(const Run *a, const Run *ref) {
  assert_int_equal(a->n, ref->n);
  double m = 0;
  for (size_t i = 0; i < a->n; i++) m = fmax(m, fabs(a->v[i] - ref->v[i]));
  return m;
}

static void test_adaptive_against_fixed_reference(void **st) {
  (void)st;
  const char *ref_set[] = {"numerics.dt_us=2"};
  const char *a1[] = {"numerics.dt_control=adaptive", "numerics.dt_atol_mV=0.1"};
  const char *a2[] = {"numerics.dt_control=adaptive", "numerics.dt_atol_mV=0.01"};
  const char *a2h[] = {"numerics.dt_control=adaptive", "numerics.dt_atol_mV=0.01",
                       "scene.t_end_ms=10"};
  const char *f10[] = {"numerics.dt_us=10"};
  Run ref = run(ref_set, 1), r1 = run(a1, 2), r2 = run(a2, 2), r2h = run(a2h, 3);
  Run rf = run(f10, 1);
  const double e1 = linf(&r1, &ref), e2 = linf(&r2, &ref), ef = linf(&rf, &ref);
  printf("adaptive atol 0.1 mV: %ld steps, Linf %.4g mV; atol 0.01 mV: %ld steps, %.4g mV "
         "(ratio %.2f, expected 10^(2/3) = 4.64); fixed 10 us: %ld steps, %.4g mV; quiet "
         "10-20 ms: %ld steps\n", r1.steps, e1, r2.steps, e2, e1 / e2, rf.steps, ef,
         r2.steps - r2h.steps);
  /* (a) */
  assert_true(e2 <= 100 * 0.01);
  /* (b) */
  const double p = pow(10.0, 2.0 / 3.0), q = pow(10.0, 1.0 / 3.0);
  assert_true(e1 / e2 >= p / 2 && e1 / e2 <= 2 * p);
  const double sr = (double)r2.steps / (double)r1.steps;
  assert_true(sr >= q / 1.6 && sr <= 1.6 * q);
  /* (c) */
  assert_true(r2.steps - r2h.steps <= 44);
  assert_true(ef > e2 && rf.steps > 3 * r2.steps);
  free(ref.v), free(r1.v), free(r2.v), free(r2h.v), free(rf.v);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_adaptive_against_fixed_reference),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
