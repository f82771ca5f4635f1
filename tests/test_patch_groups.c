/* Patch groups (numerics.patch_groups, src/electric/elec_groups.c): the fast membrane kernel's
 * result for a patch does not depend on its place in the array, on n or on the thread count
 * (what makes grouping exact); an unstrained uniform fibre integrates one group per cable node;
 * grouped and ungrouped runs agree to the bit, also after per-patch strains and trauma split
 * the groups. White-box: includes the electrical module's private header. */
#include "ns_test.h"

#include <stdlib.h>
#include <string.h>

#include "../src/electric/elec_impl.h"
#include "nervesim/common.h"
#include "nervesim/geometry.h"
#include "nervesim/kernels/membrane_hh.h"
#include "nervesim/scene.h"
#ifdef _OPENMP
#include <omp.h>
#endif

/* ---- the kernel: each element equals its value computed alone (n = 1) ------------------- */
enum { KN = 3001 };
typedef struct {
  double v[KN], m[KN], h[KN], n[KN], ml[KN], hl[KN], gna[KN], gk[KN], gl[KN], ac[KN], eps[KN],
      epl[KN], I[KN], G[KN];
} KArr;

static void k_fill(KArr *a) {
  srand(7);
  for (int i = 0; i < KN; i++) {
    double r = rand() / (double)RAND_MAX;
    a->v[i] = -100.0 + 160.0 * r; /* through the spike and both removable singularities */
    if (i % 5 == 0) a->v[i] = i % 2 ? -40.0 : -55.0;
    a->m[i] = rand() / (double)RAND_MAX, a->h[i] = rand() / (double)RAND_MAX;
    a->n[i] = rand() / (double)RAND_MAX, a->ml[i] = a->m[i], a->hl[i] = a->h[i];
    a->gna[i] = 120, a->gk[i] = 36, a->gl[i] = 0.3, a->ac[i] = 0.5;
    a->eps[i] = 0.3 * rand() / (double)RAND_MAX, a->epl[i] = 0.0;
  }
}

static void k_step(KArr *a, ptrdiff_t o, ptrdiff_t n, int cls) {
  MembraneParams p;
  membrane_params_default(&p);
  ptrdiff_t bad = membrane_step_rl_fast(&p, n, 0.025, a->v + o, a->m + o, a->h + o, a->n + o,
                                        cls ? a->ml + o : NULL, cls ? a->hl + o : NULL,
                                        a->gna + o, a->gk + o, a->gl + o, a->ac + o, a->eps + o,
                                        a->epl + o, a->I + o, a->G + o);
  assert_int_equal(bad, 0);
}

static void test_fast_kernel_position_independent(void **st) {
  (void)st;
  KArr *one = malloc(sizeof *one), *many = malloc(sizeof *many);
  assert_non_null(one), assert_non_null(many);
  const ptrdiff_t ns[] = {1, 3, 7, 8, 9, 17, 100, 2047, 2048, 2049, KN};
  for (int cls = 0; cls < 2; cls++) {
    k_fill(one);
    for (ptrdiff_t i = 0; i < KN; i++) k_step(one, i, 1, cls);
    for (int threads = 1; threads <= 2; threads++) {
#ifdef _OPENMP
      omp_set_num_threads(threads);
#endif
      for (size_t c = 0; c < sizeof ns / sizeof *ns; c++) {
        k_fill(many);
        const ptrdiff_t n = ns[c], tot = KN / n * n;
        for (ptrdiff_t o = 0; o + n <= KN; o += n) k_step(many, o, n, cls);
        for (ptrdiff_t i = 0; i < tot; i++)
          if (memcmp(&many->I[i], &one->I[i], 8) || memcmp(&many->G[i], &one->G[i], 8) ||
              memcmp(&many->m[i], &one->m[i], 8) || memcmp(&many->h[i], &one->h[i], 8) ||
              memcmp(&many->n[i], &one->n[i], 8) || (cls && memcmp(&many->hl[i], &one->hl[i], 8)))
            fail_msg("cls %d, %d threads, n = %td: patch %td differs from its n = 1 result "
                     "(I %.17g vs %.17g)", cls, threads, n, i, many->I[i], one->I[i]);
      }
    }
  }
#ifdef _OPENMP
  omp_set_num_threads(1);
#endif
  free(one), free(many);
}

/* ---- the module ----------------------------------------------------------------------- */
typedef struct {
  Scene s;
  Geometry g;
  Elec *e;
} Run;

static void run_open(Run *r, const char **sets, size_t n, const char *groups) {
  NsError err = {{0}};
  scene_defaults(&r->s);
  if (scene_load_file(&r->s, "scenes/bundle_electrical.ini", &err)) fail_msg("%s", err.msg);
  for (size_t i = 0; i < n; i++)
    if (scene_set(&r->s, sets[i], &err)) fail_msg("%s", err.msg);
  char key[64];
  snprintf(key, sizeof key, "numerics.patch_groups=%s", groups);
  if (scene_set(&r->s, key, &err) ||
      scene_validate(&r->s, &err) || geometry_create(&r->g, &r->s, &err) ||
      elec_check(&r->s, &r->g, &err) || elec_create(&r->e, &r->s, &r->g, &err))
    fail_msg("%s", err.msg);
}

static void run_close(Run *r) {
  elec_destroy(r->e);
  geometry_destroy(&r->g);
}

/* Every cable potential and (after the scatter) every patch's gates, current and V agree. */
static void same_state(Run *a, Run *b, long step) {
  const Elec *x = a->e, *y = b->e;
  const size_t nn = (size_t)x->cable.nf * (size_t)x->cable.ld;
  for (size_t i = 0; i < nn; i++)
    if (memcmp(&x->v[i], &y->v[i], sizeof(double)))
      fail_msg("step %ld: node %zu V %.17g (groups) vs %.17g", step, i, x->v[i], y->v[i]);
  elec_groups_sync(a->e);
  const MembraneState *p = &a->e->ms, *q = &b->e->ms;
  const size_t n = (size_t)p->n * sizeof(double);
  assert_int_equal(p->n, q->n);
  assert_true(!memcmp(p->m, q->m, n) && !memcmp(p->h, q->h, n) && !memcmp(p->nk, q->nk, n));
  assert_true(!memcmp(p->I, q->I, n) && !memcmp(p->G, q->G, n));
  assert_true(!memcmp(a->e->v_patch, b->e->v_patch, n));
  if (p->cls) assert_true(!memcmp(p->m_ls, q->m_ls, n) && !memcmp(p->h_ls, q->h_ls, n));
}

/* Lock-step runs with and without groups over the stimulus at 0.2 ms (fibre #3 fires);
 * strain_at > 0: at that step both get the same per-patch strain pattern (every third patch of
 * fibre #3 at 0.05 beyond trauma_strain, the rest 0), which must split its groups. */
static void lockstep(const char **sets, size_t n, long nstep, long strain_at) {
  Run a, b;
  run_open(&a, sets, n, "on"), run_open(&b, sets, n, "off");
  assert_true(a.e->grp.on && !b.e->grp.on);
  const ptrdiff_t np = a.g.patches.n, nodes = (ptrdiff_t)a.g.bundle.nfibre * a.g.grid.nz;
  const ptrdiff_t ng0 = a.e->grp.s.n;
  double *eps = calloc((size_t)np, sizeof *eps), *epl = calloc((size_t)np, sizeof *epl);
  assert_non_null(eps), assert_non_null(epl);
  for (ptrdiff_t i = 0; i < np; i++) eps[i] = a.g.patches.fibre[i] == 2 && i % 3 == 0 ? 0.05 : 0;
  NsTimers tm = {0};
  NsError err = {{0}};
  const double dt = elec_dt_ms(a.e);
  for (long k = 0; k < nstep; k++) {
    if (k == strain_at) {
      elec_set_patch_strains(a.e, eps, epl), elec_update_trauma(a.e);
      elec_set_patch_strains(b.e, eps, epl), elec_update_trauma(b.e);
      printf("  after the strain: %td groups for %td patches, %td nodes\n", a.e->grp.s.n, np,
             nodes);
      assert_true(a.e->grp.s.n > nodes); /* the strained patches split off */
    }
    if (strain_at >= 0 && k == nstep / 2) { /* every patch its own strain: the per-patch path */
      for (ptrdiff_t i = 0; i < np; i++) eps[i] = 1e-3 * (double)i / (double)np;
      elec_set_patch_strains(a.e, eps, epl), elec_update_trauma(a.e);
      elec_set_patch_strains(b.e, eps, epl), elec_update_trauma(b.e);
      assert_int_equal(a.e->grp.s.n, np);
      assert_false(a.e->grp.on);
    }
    if (elec_step(a.e, k * dt, (k + 1) * dt, &tm, &err) ||
        elec_step(b.e, k * dt, (k + 1) * dt, &tm, &err))
      fail_msg("%s", err.msg);
    elec_observe(a.e, (k + 1) * dt, 0), elec_observe(b.e, (k + 1) * dt, 0);
    if (k % 100 == 99 || k == nstep - 1) same_state(&a, &b, k);
  }
  /* the action potential happened (else the test compares two resting states) */
  assert_true(a.e->spk[2].count >= 1);
  assert_true(ng0 == nodes); /* before any strain: one group per node */
  free(eps), free(epl);
  run_close(&a), run_close(&b);
}

static void test_unstrained_fibre_one_group_per_node(void **st) {
  (void)st;
  Run a;
  run_open(&a, NULL, 0, "on");
  const ptrdiff_t np = a.g.patches.n, nodes = (ptrdiff_t)a.g.bundle.nfibre * a.g.grid.nz;
  printf("  %td patches, %td cable nodes, %td groups\n", np, nodes, a.e->grp.s.n);
  assert_true(np >= 20 * nodes); /* the cut-cell patches: the work grouping saves */
  assert_int_equal(a.e->grp.s.n, nodes);
  const Patches *p = &a.g.patches;
  for (ptrdiff_t i = 0; i < np; i++) { /* each patch in a group of its own slice */
    const ptrdiff_t r = a.e->grp.rep[a.e->grp.of[i]];
    assert_true(p->fibre[r] == p->fibre[i] && p->k[r] == p->k[i]);
  }
  run_close(&a);
}

static void test_grouped_equals_ungrouped(void **st) {
  (void)st;
  const char *sets[] = {"stimulus.start_ms=0.2", "scene.t_end_ms=4"};
  lockstep(sets, 2, 800, -1); /* 4 ms at 5 us: trbdf2, linearized gather */
}

static void test_grouped_equals_ungrouped_split(void **st) {
  (void)st;
  /* explicit current (the plain gather), Strang rl2 gates (two kernel calls per step), CLS:
   * the strain pattern traumatises every third patch of fibre #3 at step 20 */
  const char *sets[] = {"stimulus.start_ms=0.2", "scene.t_end_ms=4",
                        "numerics.current_coupling=explicit", "cable.method=implicit",
                        "numerics.gate_scheme=rl2", "membrane.AC=0.5",
                        "membrane.trauma_onset=strain", "membrane.trauma_strain=0.04"};
  lockstep(sets, sizeof sets / sizeof *sets, 800, 20);
}

/* Adaptive steps (numerics.dt_control = adaptive): the accept/reject loop saves and restores
 * the state that steps; with groups that is the groups'. Same step sequence, same bits. */
static void test_grouped_equals_ungrouped_adaptive(void **st) {
  (void)st;
  const char *sets[] = {"stimulus.start_ms=0.2", "scene.t_end_ms=4", "numerics.dt_control=adaptive"};
  Run a, b;
  run_open(&a, sets, 3, "on"), run_open(&b, sets, 3, "off");
  assert_true(elec_adaptive(a.e) && a.e->grp.on);
  NsTimers tm = {0};
  NsError err = {{0}};
  double t = 0;
  long n = 0;
  while (t < 4.0) {
    const double stop = fmin(4.0, elec_next_event(a.e, t));
    double ta, tb;
    if (elec_adapt_step(a.e, t, stop, &ta, &tm, &err) || elec_adapt_step(b.e, t, stop, &tb, &tm, &err))
      fail_msg("%s", err.msg);
    assert_true(ta == tb);
    elec_observe(a.e, ta, 0), elec_observe(b.e, tb, 0);
    t = ta, n++;
    if (n % 20 == 0) same_state(&a, &b, n);
  }
  same_state(&a, &b, n);
  long acc, rej, forced;
  double h;
  elec_adapt_counts(a.e, &acc, &rej, &forced, &h);
  printf("  adaptive: %ld steps (%ld rejected), spikes %d\n", acc, rej, a.e->spk[2].count);
  assert_true(a.e->spk[2].count >= 1);
  run_close(&a), run_close(&b);
}

/* lumped: the cable takes group current x group area, a different rounding of the same sum
 * (36 terms a node, each rounded to 1.1e-16 relative): V within 1e-9 mV of off over the spike,
 * where a wrong group area (one patch missing: 1/36 of the current) moves it by millivolts. */
static void test_lumped_within_roundoff(void **st) {
  (void)st;
  const char *sets[] = {"stimulus.start_ms=0.2", "scene.t_end_ms=4"};
  Run a, b;
  run_open(&a, sets, 2, "lumped"), run_open(&b, sets, 2, "off");
  NsTimers tm = {0};
  NsError err = {{0}};
  const double dt = elec_dt_ms(a.e);
  double worst = 0, vmax = -100;
  for (long k = 0; k < 800; k++) {
    if (elec_step(a.e, k * dt, (k + 1) * dt, &tm, &err) ||
        elec_step(b.e, k * dt, (k + 1) * dt, &tm, &err))
      fail_msg("%s", err.msg);
    for (ptrdiff_t i = 0; i < (ptrdiff_t)a.e->cable.nf * a.e->cable.ld; i++)
      worst = fmax(worst, fabs(a.e->v[i] - b.e->v[i])), vmax = fmax(vmax, b.e->v[i]);
  }
  printf("  lumped vs off: max |dV| = %.3g mV (peak %.1f mV)\n", worst, vmax);
  assert_true(vmax > 0);
  assert_true(worst <= 1e-9);
  run_close(&a), run_close(&b);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_fast_kernel_position_independent),
      cmocka_unit_test(test_unstrained_fibre_one_group_per_node),
      cmocka_unit_test(test_grouped_equals_ungrouped),
      cmocka_unit_test(test_grouped_equals_ungrouped_split),
      cmocka_unit_test(test_grouped_equals_ungrouped_adaptive),
      cmocka_unit_test(test_lumped_within_roundoff),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
