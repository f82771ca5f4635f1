/* Every enum key's choices against the named constants of include/nervesim/scene.h: the
 * schema's "a|b|c" strings fix the stored values by their order, so reordering a choice list
 * (or an enum) must fail here instead of silently changing what a scene means. Every choice
 * of every enum key in the schema must be listed (a new choice without a constant fails). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <string.h>

#include "nervesim/scene.h"

typedef struct {
  const char *section, *key, *choice;
  int value;
} Choice;

static const Choice CHOICES[] = {
    {"bundle", "size", "small", NS_SIZE_SMALL},
    {"numerics", "patch_groups", "off", NS_GROUPS_OFF},
    {"numerics", "patch_groups", "on", NS_GROUPS_ON},
    {"numerics", "patch_groups", "lumped", NS_GROUPS_LUMPED},
    {"bundle", "size", "big", NS_SIZE_BIG},
    {"bundle", "fibre_type", "unmyelinated", NS_FIBRE_UNMYELINATED},
    {"bundle", "fibre_type", "myelinated", NS_FIBRE_MYELINATED},
    {"bundle", "layout", "grid", NS_LAYOUT_GRID},
    {"bundle", "layout", "list", NS_LAYOUT_LIST},
    {"load", "type", "none", NS_LOAD_NONE},
    {"load", "type", "pressure", NS_LOAD_PRESSURE},
    {"load", "type", "stretch", NS_LOAD_STRETCH},
    {"load", "amplitude", "ramp", NS_AMP_RAMP},
    {"load", "amplitude", "smooth_step", NS_AMP_SMOOTH_STEP},
    {"load", "amplitude", "table", NS_AMP_TABLE},
    {"load", "amplitude", "friedlander", NS_AMP_FRIEDLANDER},
    {"load", "blast_rise", "linear", NS_RISE_LINEAR},
    {"load", "blast_rise", "smooth_step", NS_RISE_SMOOTH_STEP},
    {"cable", "ends", "sealed", NS_ENDS_SEALED},
    {"cable", "ends", "clamped", NS_ENDS_CLAMPED},
    {"cable", "method", "auto", NS_CABLE_AUTO},
    {"cable", "method", "explicit", NS_CABLE_EXPLICIT},
    {"cable", "method", "rkl2", NS_CABLE_RKL2},
    {"cable", "method", "implicit", NS_CABLE_IMPLICIT},
    {"cable", "method", "cn", NS_CABLE_CN},
    {"cable", "method", "trbdf2", NS_CABLE_TRBDF2},
    {"stimulus", "kind", "gaussian", NS_STIM_GAUSSIAN},
    {"stimulus", "kind", "point", NS_STIM_POINT},
    {"stimulus", "kind", "gaussian_voltage", NS_STIM_GAUSSIAN_VOLTAGE},
    {"membrane", "strain_measure", "axial_total", NS_STRAIN_AXIAL_TOTAL},
    {"membrane", "strain_measure", "areal", NS_STRAIN_AREAL},
    {"membrane", "strain_measure", "principal_log", NS_STRAIN_PRINCIPAL_LOG},
    {"membrane", "strain_measure", "areal_or_plastic", NS_STRAIN_AREAL_OR_PLASTIC},
    {"membrane", "trauma_onset", "start", NS_TRAUMA_START},
    {"membrane", "trauma_onset", "strain", NS_TRAUMA_STRAIN},
    {"mechanics", "mode", "quasistatic", NS_MECH_QUASISTATIC},
    {"mechanics", "mode", "dynamic", NS_MECH_DYNAMIC},
    {"mechanics", "formulation", "jaumann", NS_FORM_JAUMANN},
    {"mechanics", "formulation", "log", NS_FORM_LOG},
    {"mechanics", "release", "force", NS_RELEASE_FORCE},
    {"mechanics", "release", "displacement", NS_RELEASE_DISPLACEMENT},
    {"mechanics", "solver", "relax", NS_SOLVER_RELAX},
    {"mechanics", "solver", "fas", NS_SOLVER_FAS},
    {"mechanics", "solver", "cg", NS_SOLVER_CG},
    {"material", "hardening", "abaqus", NS_HARDENING_ABAQUS},
    {"material", "hardening", "literal", NS_HARDENING_LITERAL},
    {"material", "hardening", "elastic", NS_HARDENING_ELASTIC},
    {"material", "ecm_law", "elastic", NS_LAW_ELASTIC},
    {"material", "ecm_law", "j2", NS_LAW_J2},
    {"material", "mixing", "centre", NS_MIX_CENTRE},
    {"material", "mixing", "voigt", NS_MIX_VOIGT},
    {"material", "mixing", "reuss", NS_MIX_REUSS},
    {"material", "mixing", "geometric", NS_MIX_GEOMETRIC},
    {"material", "mixing", "laminate", NS_MIX_LAMINATE},
    {"numerics", "gate_scheme", "rl", NS_GATES_RL},
    {"numerics", "gate_scheme", "fe", NS_GATES_FE},
    {"numerics", "gate_scheme", "rl2", NS_GATES_RL2},
    {"numerics", "current_coupling", "explicit", NS_COUPLING_EXPLICIT},
    {"numerics", "current_coupling", "linearized", NS_COUPLING_LINEARIZED},
    {"numerics", "current_coupling", "auto", NS_COUPLING_AUTO},
    {"numerics", "dt_control", "fixed", NS_DT_FIXED},
    {"numerics", "dt_control", "adaptive", NS_DT_ADAPTIVE},
    {"electrical", "model", "cable", NS_MODEL_CABLE},
    {"electrical", "model", "patch", NS_MODEL_PATCH},
    {"clamp", "mode", "current", NS_CLAMP_CURRENT},
    {"clamp", "mode", "voltage", NS_CLAMP_VOLTAGE},
};
#define NCHOICE (sizeof CHOICES / sizeof *CHOICES)

/* Setting each choice by name stores its constant. */
static void test_choice_names_store_their_constants(void **st) {
  (void)st;
  for (size_t i = 0; i < NCHOICE; i++) {
    const Choice *c = &CHOICES[i];
    const NsKey *k = scene_key_find(c->section, c->key);
    if (!k) fail_msg("[%s] %s: not in the schema", c->section, c->key);
    if (k->type != NS_KEY_ENUM) fail_msg("[%s] %s: not an enum key", c->section, c->key);
    Scene s;
    scene_defaults(&s);
    char a[256];
    snprintf(a, sizeof a, "%s.%s=%s", c->section, c->key, c->choice);
    NsError e = {{0}};
    if (scene_set(&s, a, &e)) fail_msg("%s refused: %s", a, e.msg);
    int stored;
    memcpy(&stored, (const char *)&s + k->offset, sizeof stored);
    if (stored != c->value)
      fail_msg("%s stores %d, its constant in scene.h is %d", a, stored, c->value);
  }
}

/* Every choice of every enum key in the schema is in the table above. */
static void test_every_schema_choice_is_named(void **st) {
  (void)st;
  size_t n, nseen = 0;
  const NsKey *k = scene_keys(&n);
  for (size_t i = 0; i < n; i++) {
    if (k[i].type != NS_KEY_ENUM) continue;
    char buf[512];
    snprintf(buf, sizeof buf, "%s", k[i].choices);
    for (char *save = NULL, *tok = strtok_r(buf, "|", &save); tok; tok = strtok_r(NULL, "|", &save)) {
      int found = 0;
      for (size_t j = 0; j < NCHOICE && !found; j++)
        found = !strcmp(CHOICES[j].section, k[i].section) && !strcmp(CHOICES[j].key, k[i].key) &&
                !strcmp(CHOICES[j].choice, tok);
      if (!found)
        fail_msg("[%s] %s = %s has no named constant in tests/test_scene_enums.c (add one to "
                 "include/nervesim/scene.h)", k[i].section, k[i].key, tok);
      nseen++;
    }
  }
  assert_int_equal(nseen, NCHOICE);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_choice_names_store_their_constants),
      cmocka_unit_test(test_every_schema_choice_is_named),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
