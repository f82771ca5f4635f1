/* One source per default: the scene schema (src/scene_keys.c) is the only place a user-facing
 * default is written. The default Scene converted by the driver (mechs_params, src/sim_mech.c)
 * must equal mech_params_default field by field for every field a schema key sets, so unit
 * tests and benchmarks that start from mech_params_default run the physics users run. */
#include "ns_test.h"

#include <stdio.h>
#include <string.h>

#include "../src/sim_mech.h"
#include "nervesim/geometry.h"
#include "nervesim/scene.h"

static int bad;

static void same(const char *field, double scene, double def) {
  if (scene == def) return;
  printf("  %s: scene default %.17g, mech_params_default %.17g\n", field, scene, def);
  bad++;
}

static void test_mech_defaults(void **state) {
  (void)state;
  Scene s;
  scene_defaults(&s);
  NsError err = {{0}};
  assert_int_equal(scene_validate(&s, &err), NS_OK);
  Geometry g;
  assert_int_equal(geometry_create(&g, &s, &err), NS_OK);
  MechParams a, d;
  assert_int_equal(mechs_params(&a, &s, &g, &err), NS_OK);
  mech_params_default(&d);
  bad = 0;
#define SAME(f) same(#f, (double)a.f, (double)d.f)
  SAME(mode);
  SAME(formulation);
  SAME(mixing);
  SAME(load.release);
  SAME(load.on_s);
  SAME(load.off_s);
  SAME(load.ramp_s);
  SAME(load.amplitude);
  SAME(load.ntable);
  SAME(load.blast_td_s);
  SAME(load.blast_b);
  SAME(load.blast_rise_s);
  SAME(load.blast_rise_smooth);
  SAME(load.pressure_Pa);
  SAME(load.end_displacement_m);
  SAME(load.stretch);
  SAME(qs_solver);
  SAME(qs_elastic_increment);
  SAME(qs_elastic_strain);
  SAME(qs_cg_coarse);
  SAME(hourglass_coef);
  SAME(qs_max_increment);
  SAME(qs_tol_force);
  SAME(qs_tol_energy);
  SAME(qs_max_iter);
  SAME(qs_mass_safety);
  SAME(eig_tol);
  SAME(eig_elastic);
  SAME(dt_safety);
  SAME(dt_growth);
  SAME(dt_min_fraction);
  SAME(dt_fixed_s);
  SAME(mass_scale_dt_s);
  SAME(bv_lin);
  SAME(bv_quad);
  SAME(history_stride);
  for (int r = 0; r < NS_NREGION; r++) {
    char f[64];
    const MechMaterial *x = &a.mat[r], *y = &d.mat[r];
    snprintf(f, sizeof f, "mat[%d].E_Pa", r), same(f, x->E_Pa, y->E_Pa);
    snprintf(f, sizeof f, "mat[%d].nu", r), same(f, x->nu, y->nu);
    snprintf(f, sizeof f, "mat[%d].density_kg_m3", r), same(f, x->density_kg_m3, y->density_kg_m3);
    snprintf(f, sizeof f, "mat[%d].npts", r), same(f, x->npts, y->npts);
    for (int i = 0; i < x->npts && i < MECH_MAXPTS; i++) {
      snprintf(f, sizeof f, "mat[%d].sy_Pa[%d]", r, i), same(f, x->sy_Pa[i], y->sy_Pa[i]);
      snprintf(f, sizeof f, "mat[%d].ep[%d]", r, i), same(f, x->ep[i], y->ep[i]);
    }
  }
#undef SAME
  geometry_destroy(&g);
  assert_int_equal(bad, 0);
}

int main(void) {
  const struct CMUnitTest tests[] = {cmocka_unit_test(test_mech_defaults)};
  return cmocka_run_group_tests(tests, NULL, NULL);
}
