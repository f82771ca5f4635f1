/* nervesim scenes: the INI schema (every key with type, unit, default, range, meaning),
 * parsing with inih, command-line overrides, presets and validation. */
#pragma once

#include <stddef.h>
#include <stdio.h>

#include "nervesim/common.h"

#define NS_LIST_MAX 64
#define NS_STR_MAX 256

typedef struct {
  int n;
  double v[NS_LIST_MAX];
} NsList;

typedef enum { NS_SIZE_SMALL = 0, NS_SIZE_BIG = 1 } NsBundleSize;
typedef enum { NS_FIBRE_UNMYELINATED = 0, NS_FIBRE_MYELINATED = 1 } NsFibreType;
typedef enum { NS_LAYOUT_GRID = 0, NS_LAYOUT_LIST = 1 } NsLayout;
typedef enum { NS_LOAD_NONE = 0, NS_LOAD_PRESSURE = 1, NS_LOAD_STRETCH = 2 } NsLoadType;
typedef enum {
  NS_AMP_RAMP = 0, NS_AMP_SMOOTH_STEP = 1, NS_AMP_TABLE = 2, NS_AMP_FRIEDLANDER = 3
} NsLoadAmplitude;
typedef enum { NS_RISE_LINEAR = 0, NS_RISE_SMOOTH_STEP = 1 } NsBlastRise;
/* AUTO: linearized where the cable step is implicit (implicit, cn), else explicit. */
typedef enum { NS_COUPLING_EXPLICIT = 0, NS_COUPLING_LINEARIZED = 1, NS_COUPLING_AUTO = 2 } NsCurrentCoupling;
typedef enum { NS_GROUPS_OFF = 0, NS_GROUPS_ON = 1, NS_GROUPS_LUMPED = 2 } NsPatchGroups;

/* The stored value of every other enum key: the index of its choice in the schema's "a|b|c"
 * string (scene_keys.c). The drivers map these to the modules' own enums through tables;
 * tests/test_scene.c checks every choice name against its constant here. */
typedef enum { NS_ENDS_SEALED = 0, NS_ENDS_CLAMPED = 1 } NsCableEnds;
typedef enum {
  NS_CABLE_AUTO = 0, NS_CABLE_EXPLICIT = 1, NS_CABLE_RKL2 = 2, NS_CABLE_IMPLICIT = 3,
  NS_CABLE_CN = 4, NS_CABLE_TRBDF2 = 5
} NsCableMethod;
typedef enum { NS_STIM_GAUSSIAN = 0, NS_STIM_POINT = 1, NS_STIM_GAUSSIAN_VOLTAGE = 2 } NsStimKind;
/* The membrane strain that drives the channels (docs/model.md d1). */
typedef enum {
  NS_STRAIN_AXIAL_TOTAL = 0, NS_STRAIN_AREAL = 1, NS_STRAIN_PRINCIPAL_LOG = 2,
  NS_STRAIN_AREAL_OR_PLASTIC = 3
} NsStrainMeasure;
typedef enum { NS_TRAUMA_START = 0, NS_TRAUMA_STRAIN = 1 } NsTraumaOnset;
typedef enum { NS_MECH_QUASISTATIC = 0, NS_MECH_DYNAMIC = 1 } NsMechMode;
typedef enum { NS_FORM_JAUMANN = 0, NS_FORM_LOG = 1 } NsFormulation;
typedef enum { NS_RELEASE_FORCE = 0, NS_RELEASE_DISPLACEMENT = 1 } NsRelease;
typedef enum { NS_SOLVER_RELAX = 0, NS_SOLVER_FAS = 1, NS_SOLVER_CG = 2 } NsMechSolver;
typedef enum { NS_HARDENING_ABAQUS = 0, NS_HARDENING_LITERAL = 1, NS_HARDENING_ELASTIC = 2 } NsHardening;
typedef enum { NS_LAW_ELASTIC = 0, NS_LAW_J2 = 1 } NsLaw;
/* Material of a cut cell (docs/region-materials.md) */
typedef enum {
  NS_MIX_CENTRE = 0, NS_MIX_VOIGT = 1, NS_MIX_REUSS = 2, NS_MIX_GEOMETRIC = 3, NS_MIX_LAMINATE = 4
} NsMixing;
typedef enum { NS_GATES_RL = 0, NS_GATES_FE = 1, NS_GATES_RL2 = 2 } NsGateScheme;
/* numerics.dt_control: the membrane step fixed at dt_us, or chosen by the TR-BDF2 error
 * estimate (src/electric/elec_adapt.c) */
typedef enum { NS_DT_FIXED = 0, NS_DT_ADAPTIVE = 1 } NsDtControl;
/* cable: one cable per fibre (the bundle); patch: one space-clamped (isopotential) membrane
 * patch, docs/hh-patch.md */
typedef enum { NS_MODEL_CABLE = 0, NS_MODEL_PATCH = 1 } NsElecModel;
typedef enum { NS_CLAMP_CURRENT = 0, NS_CLAMP_VOLTAGE = 1 } NsClampMode;

/* Values as the user wrote them (units in the key names). The derived SI geometry lives in
 * Bundle (geometry.h); presets such as size = big are applied there, not here. */
typedef struct {
  struct {
    char name[NS_STR_MAX];
    double t_end_ms;
  } scene;
  struct {
    int size;        /* NsBundleSize: big scales every length by 2, not the membrane */
    int fibre_type;  /* NsFibreType */
    int layout;      /* NsLayout */
    int rows, cols;
    double diameter_um, gap_fraction, margin_fraction, length_um;
    double membrane_thickness_nm, node_length_um, node_spacing_um;
    NsList centres_um, diameters_um; /* layout = list: x,y pairs and one diameter each */
  } bundle;
  struct {
    int cells_per_diameter;
    double hz_um;
    NsList x_edges_um, y_edges_um, z_edges_um; /* explicit (graded) node coordinates */
    double max_memory_GiB;
  } grid;
  struct {
    int type; /* NsLoadType */
    double pressure_kPa, stretch_percent, on_ms, off_ms, ramp_ms;
    int amplitude;          /* NsLoadAmplitude */
    NsList amplitude_table; /* time_ms (after on_ms), fraction pairs, flattened */
    double rate_per_s;      /* stretch: engineering strain rate setting the ramp (0 = ramp_ms) */
    double blast_duration_ms, blast_decay, blast_rise_us;
    int blast_rise;         /* NsBlastRise */
  } load;
  struct {
    int enabled;
    double temperature_C;
    double gNa_mS_cm2, gK_mS_cm2, gL_mS_cm2, cm_uF_cm2;
    double E_Na_mV, E_K_mV, E_L_mV;
    double AC, LS_mV, trauma_strain;
    int trauma_onset;          /* NsTraumaOnset */
    int trauma_conductance;    /* traumatised g_Na, g_K follow E_Na/E_Na0, E_K/E_K0 */
    NsList traumatised_fibres; /* fibre numbers (1-based); empty = every fibre */
    int strain_measure;        /* NsStrainMeasure */
    double eps_max, strain_exponent;
    int k_shift;
    int layer_strain;          /* the membrane layer's own strain (docs/model.md d1) */
    double prescribed_strain, prescribed_plastic_strain;
    double vdc_alpha_per_V2;
    double theta_ka_mV, theta_Va_mV;
    int myelin_lamellae;
  } membrane;
  struct {
    double Ri_ohm_cm;
    int ends;     /* NsCableEnds */
    int ephaptic;
    double rho_e_ohm_cm;
    int method;   /* NsCableMethod */
    int rkl2_stages;
  } cable;
  struct {
    int enabled;
    int kind;     /* NsStimKind */
    int fibre;    /* 1-based */
    double centre_fraction, width_fraction, amplitude_uA_cm2, amplitude_mV;
    NsList start_ms;
    double duration_ms;
    double point_z_fraction, point_nA;
  } stimulus;
  struct {
    int enabled;
    int mode;        /* NsMechMode */
    int formulation; /* NsFormulation */
    int release;     /* NsRelease */
    int solver;      /* NsMechSolver */
    double elastic_increment, elastic_strain;
    int cg_coarse;
    double hourglass, max_increment, tol_force, tol_energy, mass_safety, eig_tol;
    int max_iter;
    double dt_safety, dt_growth, dt_fixed_ns, mass_scale_dt_ns, dt_min_fraction, bulk_viscosity_linear,
        bulk_viscosity_quadratic;
    int history_stride;
  } mechanics;
  struct {
    double E_GPa, nu, density_kg_m3;
    int hardening;   /* NsHardening */
    NsList hardening_stress_GPa, hardening_strain;
    /* E_GPa, nu and the hardening table are the fibre's J2 law (ICM and membrane); the myelin
       and the ECM have their own (docs/region-materials.md) */
    double myelin_E_GPa, myelin_nu, ecm_E_GPa, ecm_nu;
    int ecm_law;     /* NsLaw */
    int mixing;      /* NsMixing */
  } material;
  struct {
    int piezo, strain, piezo_plastic;
    double piezo_nm_per_100mV, piezo_tol_mV;
  } coupling;
  struct {
    double dt_us;
    int gate_scheme; /* NsGateScheme */
    int fast_kernels;
    int patch_groups;     /* off|on|lumped (NS_GROUPS_*): patches with equal inputs once */
    int current_coupling; /* explicit|linearized|auto (NS_COUPLING_*) */
    double settle_ms;     /* unstimulated, uncoupled relaxation to rest before t = 0 */
    int allow_coarse_dt;  /* run although dt_us is above the spike's rise time */
    double max_steps;     /* refuse scenes needing more membrane steps than this */
    int dt_control;       /* NsDtControl; adaptive: dt_us is the first step */
    double dt_atol_mV, dt_min_us, dt_max_us; /* adaptive: local error bound, step limits */
  } numerics;
  struct {
    double probe_interval_ms, snapshot_interval_ms;
    int xdmf;
    NsList probe_fibres;
    double probe_z_fraction;
    int probe_off_grid;   /* accept an interval that is not a multiple of the membrane step */
  } output;
  struct {
    int model;            /* NsElecModel */
  } electrical;
  struct {
    int mode;             /* NsClampMode (model = patch) */
    double hold_mV, step_mV, on_ms, off_ms;
  } clamp;
} Scene;

/* NS_KEY_TABLE: comma-separated "x:y" pairs, stored flattened in an NsList (x0, y0, x1, ...) */
typedef enum {
  NS_KEY_DOUBLE, NS_KEY_INT, NS_KEY_BOOL, NS_KEY_STRING, NS_KEY_ENUM, NS_KEY_LIST, NS_KEY_TABLE
} NsKeyType;

typedef struct {
  const char *section, *key;
  NsKeyType type;
  size_t offset;        /* into Scene */
  const char *dflt;     /* default as text, parsed like user input */
  double min, max;      /* accepted range (numbers, list entries, list length for lists: no) */
  const char *choices;  /* enum: "a|b|c", index = stored value */
  const char *unit;     /* for the reference table */
  const char *doc;
  int quiet;            /* printed in the resolved scene (outputs, checkpoints) only when not at
                           its default: overrides added later leave older outputs' text as it was */
} NsKey;

/* The schema, in documentation order. */
const NsKey *scene_keys(size_t *count);
const NsKey *scene_key_find(const char *section, const char *key);

void scene_defaults(Scene *s);
/* Parse an INI file over the current values (unchanged on error). Returns an NsStatus:
 * NS_ERR_INPUT for a bad line, section, key or value (err says file:line, [section] key, the
 * value and what is accepted), NS_ERR_IO when the file cannot be opened or read,
 * NS_ERR_MEMORY. */
int scene_load_file(Scene *s, const char *path, NsError *err);
/* The same for INI text; messages name the place "<string>:line". */
int scene_load_string(Scene *s, const char *text, NsError *err);
/* Apply "section.key=value". NS_ERR_INPUT (err names the key and value) on error. */
int scene_set(Scene *s, const char *assignment, NsError *err);
/* Cross-key checks (contradictory load, lists of the wrong length, ...). Geometry checks that
 * need the derived bundle are in bundle_create. NS_ERR_INPUT (err names the keys) on error. */
int scene_validate(const Scene *s, NsError *err);
/* The membrane step count (t_end_ms + settle_ms) / dt_us against numerics.max_steps (default
 * 1e8), when the membrane runs. Part of scene_validate. NS_ERR_INPUT naming both on error. */
int scene_check_steps(const Scene *s, NsError *err);
/* The load's ramp time in ms: stretch_percent / rate_per_s when a rate is given, else
 * ramp_ms (scene_validate refuses both). */
double scene_load_ramp_ms(const Scene *s);
/* output.probe_interval_ms against the membrane step when the membrane runs: refused below
 * the step, and (unless output.probe_off_grid) when not a whole number of steps to round-off;
 * the message names the key, the step and the nearest valid intervals. Part of
 * scene_validate. */
int scene_check_probe_interval(const Scene *s, NsError *err);

/* ---- the INI reader shared by scene and sweep files ---- */
/* Read an INI file whole: a regular file or a pipe (a device such as /dev/zero, a socket:
 * NS_ERR_INPUT unread), under 64 MiB, no NUL byte, at least one key line (an empty or
 * comment-only file is NS_ERR_INPUT, naming it), no line longer than inih's buffer; CRLF and
 * CR line ends become LF. what names the kind in messages ("scene file", "sweep file").
 * *text is malloc'd (free it) on NS_OK, NULL otherwise. NS_ERR_IO: cannot open or read. */
int ns_ini_read(const char *path, const char *what, char **text, NsError *err);
typedef int (*NsIniHandler)(void *user, const char *section, const char *name, const char *value);
/* Where inih is in the text: the handler may read line (1-based, the line of the current
 * key) and indented (it starts with blank space: an inih continuation line). */
typedef struct {
  const char *p;
  int line, indented;
} NsIniReader;
/* inih over r->p (set it to the text first), counting lines; inih's return value. */
int ns_ini_parse_text(NsIniReader *r, NsIniHandler h, void *user);

/* A key's current value as text (the resolved scene). buf must hold NS_ERR_MAX chars. */
void scene_value_text(const Scene *s, const NsKey *k, char *buf, size_t len);
/* The resolved scene as INI text. */
void scene_print(FILE *f, const Scene *s);
/* A key's accepted range as text, "[min, max]" or "[min, inf)". */
void scene_range_text(const NsKey *k, char *buf, size_t len);
/* The key reference as a Markdown table (docs/keys.md) */
void scene_print_reference(FILE *f);
