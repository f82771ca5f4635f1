/* One place for every user-facing default: the scene schema (src/scene_keys.c). The default
 * Scene, converted by the electrical driver into the modules' parameters, must give exactly
 * the module default functions (cable_config_default, membrane_params_default,
 * membrane_myelin_default, membrane_patch_defaults) field by field, so a library user who
 * starts from the module defaults simulates the same membrane as a scene file that sets
 * nothing. Fields no key sets (the squid radius, NEURITE's axon diameter and axolemma
 * resistance, the clamped-end rest) are compared too where the driver leaves them alone. And
 * the scene's stored enum values map to the modules' enums by name, whatever the order. */
#include "ns_test.h"

#include <string.h>

#include "../src/electric/elec.h"
#include "nervesim/common.h"
#include "nervesim/scene.h"

/* exact equality, with the field's name and both values on failure */
#define SAME(a, b, field)                                                                   \
  do {                                                                                      \
    double ns_x_ = (double)(a).field, ns_y_ = (double)(b).field;                            \
    if (!(ns_x_ == ns_y_))                                                                  \
      fail_msg("%s: from the scene %.17g, module default %.17g", #field, ns_x_, ns_y_);     \
  } while (0)

static void test_membrane_params(void **st) {
  (void)st;
  Scene s;
  scene_defaults(&s);
  MembraneParams a, b;
  elec_membrane_params(&a, &s);
  membrane_params_default(&b);
  SAME(a, b, E_Na0_mV); SAME(a, b, E_K0_mV); SAME(a, b, E_L_mV); SAME(a, b, temperature_C);
  SAME(a, b, LS_mV); SAME(a, b, eps_max); SAME(a, b, strain_exp); SAME(a, b, k_shift);
  SAME(a, b, vdc_alpha_per_V2); SAME(a, b, theta_ka_mV); SAME(a, b, theta_Va_mV);
  SAME(a, b, phi_T); SAME(a, b, alpha_per_mV2);
  assert_memory_equal(&a, &b, sizeof a); /* and nothing a new field forgot */
}

static void test_patch_defaults(void **st) {
  (void)st;
  Scene s;
  scene_defaults(&s);
  double gNa, gK, gL, cm;
  membrane_patch_defaults(MEMBRANE_UNMYELINATED, NULL, &gNa, &gK, &gL, &cm);
  assert_true(gNa == s.membrane.gNa_mS_cm2 && gK == s.membrane.gK_mS_cm2);
  assert_true(gL == s.membrane.gL_mS_cm2 && cm == s.membrane.cm_uF_cm2);
  membrane_patch_defaults(MEMBRANE_NODE, NULL, &gNa, &gK, &gL, &cm);
  assert_true(gNa == s.membrane.gNa_mS_cm2 && gK == s.membrane.gK_mS_cm2);
  assert_true(gL == s.membrane.gL_mS_cm2 && cm == s.membrane.cm_uF_cm2);
}

static void test_myelin(void **st) {
  (void)st;
  Scene s;
  scene_defaults(&s);
  MembraneMyelin a, b;
  elec_myelin_params(&a, &s);
  membrane_myelin_default(&b);
  SAME(a, b, axon_diameter_um); SAME(a, b, axolemma_thickness_nm); SAME(a, b, axolemma_R_ohm_m2);
  SAME(a, b, axolemma_C_uF_cm2); SAME(a, b, n_lamellae); SAME(a, b, lamella_thickness_nm);
  SAME(a, b, myelin_resistivity_ohm_m); SAME(a, b, myelin_permittivity_F_m);
}

static void test_cable_config(void **st) {
  (void)st;
  Scene s;
  scene_defaults(&s);
  CableConfig a, b;
  NsError err = {{0}};
  assert_int_equal(elec_cable_config(&a, &s, &err), NS_OK);
  cable_config_default(&b);
  SAME(a, b, nf); SAME(a, b, n); SAME(a, b, radius_default_um); SAME(a, b, ri_default_ohm_cm);
  SAME(a, b, cm_default_uF_cm2); SAME(a, b, v_rest_mV); SAME(a, b, end0); SAME(a, b, end1);
  SAME(a, b, ephaptic); SAME(a, b, ecm_area_cm2); SAME(a, b, rho_e_ohm_cm);
  SAME(a, b, rkl2_stages);
  assert_true(!a.hz_m && !a.radius_um && !a.ri_ohm_cm && !a.area_cm2 && !a.cm_uF_cm2 && !a.gm_mS_cm2);
  assert_memory_equal(&a, &b, sizeof a);
}

/* Every stored value to its module value of the same name; a value outside the scene's
 * enum is refused with the key named. */
static void test_enum_tables(void **st) {
  (void)st;
  Scene s;
  NsError err = {{0}};
  ElecEnums en;
  const struct { int ns; CableMethod m; } meth[] = {
      {NS_CABLE_AUTO, CABLE_AUTO}, {NS_CABLE_EXPLICIT, CABLE_EXPLICIT}, {NS_CABLE_RKL2, CABLE_RKL2},
      {NS_CABLE_IMPLICIT, CABLE_IMPLICIT}, {NS_CABLE_CN, CABLE_CN}, {NS_CABLE_TRBDF2, CABLE_TRBDF2}};
  for (size_t i = 0; i < sizeof meth / sizeof *meth; i++) {
    scene_defaults(&s);
    s.cable.method = meth[i].ns;
    assert_int_equal(elec_enums(&en, &s, &err), NS_OK);
    assert_int_equal(en.method, meth[i].m);
  }
  const struct { int ns; MembraneGates g; } gates[] = {
      {NS_GATES_RL, MEMBRANE_GATES_RL}, {NS_GATES_FE, MEMBRANE_GATES_FE}, {NS_GATES_RL2, MEMBRANE_GATES_RL2}};
  for (size_t i = 0; i < sizeof gates / sizeof *gates; i++) {
    scene_defaults(&s);
    s.numerics.gate_scheme = gates[i].ns;
    assert_int_equal(elec_enums(&en, &s, &err), NS_OK);
    assert_int_equal(en.gates, gates[i].g);
  }
  scene_defaults(&s);
  s.cable.ends = NS_ENDS_CLAMPED, s.stimulus.kind = NS_STIM_POINT;
  assert_int_equal(elec_enums(&en, &s, &err), NS_OK);
  assert_int_equal(en.ends, CABLE_END_CLAMPED);
  assert_int_equal(en.stim_kind, CABLE_STIM_POINT);
  s.cable.ends = NS_ENDS_SEALED, s.stimulus.kind = NS_STIM_GAUSSIAN;
  assert_int_equal(elec_enums(&en, &s, &err), NS_OK);
  assert_int_equal(en.ends, CABLE_END_SEALED);
  assert_int_equal(en.stim_kind, CABLE_STIM_GAUSSIAN);
  s.numerics.gate_scheme = 7;
  assert_int_equal(elec_enums(&en, &s, &err), NS_ERR_INPUT);
  assert_non_null(strstr(err.msg, "numerics.gate_scheme"));
  scene_defaults(&s);
  s.cable.method = -1;
  assert_int_equal(elec_enums(&en, &s, &err), NS_ERR_INPUT);
  assert_non_null(strstr(err.msg, "cable.method"));
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_membrane_params), cmocka_unit_test(test_patch_defaults),
      cmocka_unit_test(test_myelin),          cmocka_unit_test(test_cable_config),
      cmocka_unit_test(test_enum_tables),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
