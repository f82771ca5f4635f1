/* The mechanics side of a scene. The solid is the whole box (ECM, ICM, myelin regions); the
 * membrane is an interface, so its strain is sampled from the cut cell of each patch. Probes
 * f<N> record, at the fibre's probe slice, the patch facing +x: radial (ux) and axial (uz)
 * displacement of the cell centre, its largest principal log strain and plastic strain. */
#include "sim_mech.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/common.h"
#include "nervesim/kernels/membrane_layer.h"
#include "sim.h"

enum { MQ_T, MQ_UX, MQ_UZ, MQ_ETOT, MQ_PE, MQ_AREAL, NMQ };
static const char *MQNAME[NMQ] = {"time_ms", "ux_nm", "uz_nm", "Etot", "PE", "areal_strain"};
static const char *MQUNIT[NMQ] = {"ms", "nm", "nm", "1", "1", "1"};

struct Mechs {
  const Geometry *g;
  MechState *st;
  int dynamic;                   /* mechanics.mode = dynamic: solves at every step */
  double on_ms, off_ms, ramp_ms;
  MechLoad load;                 /* the history, for the load-change test */
  ptrdiff_t np, *pcell;          /* patch cells (ptrdiff_t for the sampler) */
  double *pnormal, *eps_log, *areal, *axial, *ep; /* per patch, refreshed after each solve */
  int measure;                   /* NsStrainMeasure: what mechs_patch_strains hands over */
  int loaded;                    /* load.type != none: the loading window exists */
  int fresh;                     /* patch samples match the current state */
  int changed;                   /* solved since the last observation */
  int strain_pending;            /* solved since the membrane last took the strains */
  int nprobe, *probe_fibre, nsamp, cap;
  ptrdiff_t *probe_patch;
  double *samples;               /* [probe][NMQ][cap] */
  double *prof, *wsl;            /* slice profiles [MP_N][fibre][k][cap]; slice area weights */
  double *max_pe, *max_etot;     /* per fibre */
  double *ur_ext;                /* per fibre: the paper's largest-magnitude radial displacement
                                    of a membrane patch (m, signed), [2 f] loading, [2 f + 1] after */
  long solves, sweeps;
  /* The membrane layer (membrane.layer_strain, docs/model.md d1): per patch, all named layer_*
     (a patch's inputs for any grouping of patches). SoA: component q of patch i at [q np + i],
     in the layer frame n, s = z x n, z. */
  int layer;
  double layer_t0;               /* its thickness (m) */
  MechMatK layer_mat;            /* the fibre's J2 law */
  double *layer_dt;              /* piezo thickness change (m), from the coupling */
  double *layer_ep6, *layer_pe;  /* history: plastic strain tensor (6 np), equivalent */
  double *layer_eps;             /* total strain after the last solve (6 np) */
  long layer_nofit;              /* returns whose Newton solve did not converge */
  CkptMem undo;                  /* the solid before the present mechs_advance (mech_state_io) */
};

static void refresh_patches(Mechs *m);

void mechs_set_eigenstrain(Mechs *m, const double *eig, ptrdiff_t cs) {
  mech_set_eigenstrain(m->st, eig, cs);
}

void mechs_set_layer_thinning(Mechs *m, const double *dt_m) {
  if (m->layer) memcpy(m->layer_dt, dt_m, (size_t)m->np * sizeof(double));
}

/* The solid (mech_state_io) plus the driver's patch samples, flags, probe buffers and
 * per-fibre summary extremes; probe and patch maps are rebuilt from the geometry. */
int mechs_state_io(Mechs *m, CkptIO *io) {
  const size_t np = (size_t)m->np, nf = (size_t)m->g->bundle.nfibre;
  const CkptField t[] = {
      CKPT_ARR("eps_log", m->eps_log, 3 * np), CKPT_ARR("areal", m->areal, np),
      CKPT_ARR("ep", m->ep, np), CKPT_ARR("axial", m->axial, np),
      CKPT_ARR("ur_ext", m->ur_ext, 2 * nf),
      CKPT_VAL("fresh", &m->fresh), CKPT_VAL("changed", &m->changed),
      CKPT_VAL("strain_pending", &m->strain_pending), CKPT_VAL("nsamp", &m->nsamp),
      CKPT_ARR("samples", m->samples, (size_t)m->nprobe * NMQ * m->cap),
      CKPT_ARR("max_pe", m->max_pe, nf), CKPT_ARR("max_etot", m->max_etot, nf),
      CKPT_ARR("prof", m->prof, (size_t)MP_N * nf * (size_t)m->g->grid.nz * (size_t)m->cap),
      CKPT_VAL("solves", &m->solves), CKPT_VAL("sweeps", &m->sweeps),
      CKPT_ARR("layer_dt", m->layer_dt, m->layer ? np : 0),
      CKPT_ARR("layer_ep6", m->layer_ep6, m->layer ? 6 * np : 0),
      CKPT_ARR("layer_pe", m->layer_pe, m->layer ? np : 0),
      CKPT_ARR("layer_eps", m->layer_eps, m->layer ? 6 * np : 0),
      CKPT_VAL("layer_nofit", m->layer ? &m->layer_nofit : NULL), /* NULL: absent when off */
  };
  int rc = ckpt_table(io, "/state/mechs", t, sizeof t / sizeof *t);
  return rc ? rc : mech_state_io(m->st, io, "/state/mech");
}

/* Scene enums (nervesim/scene.h, the stored value of each key) -> module enums: one row each,
 * so that neither side's numbering leaks into the other. */
typedef struct {
  int scene, mech;
} EnumRow;
#define NS_ARRAY_N(a) ((int)(sizeof(a) / sizeof *(a)))
static const EnumRow MODES[] = {{NS_MECH_QUASISTATIC, MECH_QUASISTATIC},
                                {NS_MECH_DYNAMIC, MECH_DYNAMIC}};
static const EnumRow FORMS[] = {{NS_FORM_JAUMANN, MECH_FORM_JAUMANN}, {NS_FORM_LOG, MECH_FORM_LOG}};
static const EnumRow RELEASES[] = {{NS_RELEASE_FORCE, MECH_RELEASE_FORCE},
                                   {NS_RELEASE_DISPLACEMENT, MECH_RELEASE_DISPLACEMENT}};
static const EnumRow SOLVERS[] = {
    {NS_SOLVER_RELAX, MECH_QS_RELAX}, {NS_SOLVER_FAS, MECH_QS_FAS}, {NS_SOLVER_CG, MECH_QS_CG}};

static int enum_row(const EnumRow *t, int n, int v, int *out, const char *key, NsError *err) {
  for (int i = 0; i < n; i++)
    if (t[i].scene == v) return *out = t[i].mech, 1;
  ns_err(err, "[mechanics] %s: no module value for the scene's %d", key, v);
  return 0;
}

static void material_from_scene(MechMaterial *mat, const Scene *s, int region, NsError *err,
                                int *rc) {
  mech_material_default(mat);
  /* the fibre's J2 law (ICM, membrane), the myelin's moduli, the ECM's own law
     (docs/region-materials.md) */
  const int ecm = region == NS_REGION_ECM, my = region == NS_REGION_MYELIN;
  mat->E_Pa = (ecm ? s->material.ecm_E_GPa : my ? s->material.myelin_E_GPa : s->material.E_GPa) * 1e9;
  mat->nu = ecm ? s->material.ecm_nu : my ? s->material.myelin_nu : s->material.nu;
  mat->density_kg_m3 = s->material.density_kg_m3;
  if (ecm && s->material.ecm_law == NS_LAW_ELASTIC) {
    mat->npts = 0;
    return;
  }
  const NsList *sy = &s->material.hardening_stress_GPa, *es = &s->material.hardening_strain;
  if (s->material.hardening == NS_HARDENING_ELASTIC) {
    mat->npts = 0;
  } else if (s->material.hardening == NS_HARDENING_ABAQUS) { /* (stress, plastic strain) */
    mat->npts = sy->n;
    for (int i = 0; i < sy->n; i++) mat->sy_Pa[i] = sy->v[i] * 1e9, mat->ep[i] = es->v[i];
    if (mat->ep[0] != 0) {
      ns_err(err, "[material] hardening = abaqus: the first hardening_strain must be 0 (the "
              "initial yield point), got %g", mat->ep[0]);
      *rc = NS_ERR_INPUT;
    }
  } else { /* NS_HARDENING_LITERAL: (stress, total strain) */
    double eps[MECH_MAXPTS], sig[MECH_MAXPTS];
    for (int i = 0; i < sy->n; i++) eps[i] = es->v[i], sig[i] = sy->v[i] * 1e9;
    if (mech_material_set_total_strain_table(mat, sy->n, eps, sig)) {
      ns_err(err, "[material] hardening = literal: the table does not give a yield curve");
      *rc = NS_ERR_INPUT;
    }
  }
}

int mechs_params(MechParams *p, const Scene *s, const Geometry *g, NsError *err) {
  mech_params_default(p);
  int rc = NS_OK;
  /* the module enums are distinct types: each goes through an int */
  int mode, form, release, solver;
  if (!enum_row(MODES, NS_ARRAY_N(MODES), (int)s->mechanics.mode, &mode, "mode", err) ||
      !enum_row(FORMS, NS_ARRAY_N(FORMS), (int)s->mechanics.formulation, &form, "formulation",
                err) ||
      !enum_row(RELEASES, NS_ARRAY_N(RELEASES), (int)s->mechanics.release, &release, "release",
                err) ||
      !enum_row(SOLVERS, NS_ARRAY_N(SOLVERS), (int)s->mechanics.solver, &solver, "solver", err))
    return NS_ERR_INPUT;
  p->mode = (MechMode)mode;
  p->formulation = (MechFormulation)form;
  p->load.release = (MechRelease)release;
  p->qs_solver = (MechQsSolver)solver;
  for (int r = 0; r < NS_NREGION && !rc; r++) material_from_scene(&p->mat[r], s, r, err, &rc);
  static const EnumRow MIXES[] = {{NS_MIX_CENTRE, MECH_MIX_CENTRE}, {NS_MIX_VOIGT, MECH_MIX_VOIGT},
                                  {NS_MIX_REUSS, MECH_MIX_REUSS},
                                  {NS_MIX_GEOMETRIC, MECH_MIX_GEOMETRIC},
                                  {NS_MIX_LAMINATE, MECH_MIX_LAMINATE}};
  int mix;
  if (!enum_row(MIXES, NS_ARRAY_N(MIXES), (int)s->material.mixing, &mix, "mixing", err))
    return NS_ERR_INPUT;
  p->mixing = (MechMixing)mix;
  p->load.on_s = s->load.on_ms * 1e-3;
  p->load.off_s = s->load.off_ms * 1e-3;
  p->load.ramp_s = scene_load_ramp_ms(s) * 1e-3;  /* ramp_ms, or from rate_per_s */
  p->load.amplitude = (MechAmplitude)s->load.amplitude; /* NsLoadAmplitude: same order */
  p->load.ntable = s->load.amplitude_table.n / 2;
  for (int i = 0; i < p->load.ntable && i < MECH_AMP_TABLE_MAX; i++) {
    p->load.table_t_s[i] = s->load.amplitude_table.v[2 * i] * 1e-3;
    p->load.table_a[i] = s->load.amplitude_table.v[2 * i + 1];
  }
  p->load.blast_td_s = s->load.blast_duration_ms * 1e-3;
  p->load.blast_b = s->load.blast_decay;
  p->load.blast_rise_s = s->load.blast_rise_us * 1e-6;
  p->load.blast_rise_smooth = s->load.blast_rise == NS_RISE_SMOOTH_STEP;
  p->load.pressure_Pa = s->load.type == NS_LOAD_PRESSURE ? s->load.pressure_kPa * 1e3 : 0.0;
  p->load.stretch = s->load.type == NS_LOAD_STRETCH;
  p->load.end_displacement_m = p->load.stretch ? s->load.stretch_percent / 100 * g->bundle.length : 0;
  p->qs_elastic_increment = s->mechanics.elastic_increment;
  p->qs_elastic_strain = s->mechanics.elastic_strain;
  p->qs_cg_coarse = s->mechanics.cg_coarse;
  p->hourglass_coef = s->mechanics.hourglass;
  p->qs_max_increment = s->mechanics.max_increment;
  p->qs_tol_force = s->mechanics.tol_force;
  p->qs_tol_energy = s->mechanics.tol_energy;
  p->qs_max_iter = s->mechanics.max_iter;
  p->qs_mass_safety = s->mechanics.mass_safety;
  p->eig_tol = s->mechanics.eig_tol;
  p->eig_elastic = !s->coupling.piezo_plastic;
  p->dt_safety = s->mechanics.dt_safety;
  p->dt_growth = s->mechanics.dt_growth;
  p->dt_fixed_s = s->mechanics.dt_fixed_ns * 1e-9;
  p->mass_scale_dt_s = s->mechanics.mass_scale_dt_ns * 1e-9;
  p->dt_min_fraction = s->mechanics.dt_min_fraction;
  p->bv_lin = s->mechanics.bulk_viscosity_linear;
  p->bv_quad = s->mechanics.bulk_viscosity_quadratic;
  p->history_stride = s->mechanics.history_stride;
  p->t_final_s = s->scene.t_end_ms * 1e-3; /* dynamic: whole steps, cut only at the end */
  return rc;
}

/* The probe patch of fibre f: in the probe slice, the patch whose normal is closest to +x. */
static ptrdiff_t probe_patch(const Geometry *g, int f, int k) {
  const Patches *p = &g->patches;
  ptrdiff_t best = -1;
  for (ptrdiff_t i = p->slice_start[(ptrdiff_t)f * g->grid.nz + k]; i < p->slice_start[(ptrdiff_t)f * g->grid.nz + k + 1]; i++)
    if (best < 0 || p->nx[i] > p->nx[best]) best = i;
  return best;
}

int mechs_create(Mechs **out, const Scene *s, const Geometry *g, NsError *err) {
  Mechs *m = calloc(1, sizeof *m);
  *out = m;
  if (!m) return NS_ERR_MEMORY;
  m->g = g;
  m->on_ms = s->load.on_ms, m->off_ms = s->load.off_ms, m->ramp_ms = scene_load_ramp_ms(s);
  m->loaded = s->load.type != NS_LOAD_NONE;
  m->measure = s->membrane.strain_measure;
  MechParams p;
  int rc = sim_check_fibre_list(&s->output.probe_fibres, "[output] probe_fibres",
                                g->bundle.nfibre, err); /* info calls this without sim_check */
  if (!rc) rc = mechs_params(&p, s, g, err);
  if (rc) return rc;
  m->dynamic = p.mode == MECH_DYNAMIC;
  m->layer = s->membrane.layer_strain;
  m->layer_t0 = g->bundle.membrane_thickness;
  if (mech_matk_from_material(&m->layer_mat, &p.mat[NS_REGION_ICM])) {
    ns_err(err, "[material] the membrane layer's law is not a valid material");
    return NS_ERR_INPUT;
  }
  m->load = p.load;
  NsError e = {{0}};
  if ((rc = mech_create(&m->st, &g->grid, &p, g->region, &e)) ||
      (rc = mech_set_fibre_fraction(m->st, g->fibre_fraction, g->fibre_nx, g->fibre_ny, &e))) {
    ns_err(err, "mechanics: %s", e.msg[0] ? e.msg : "cannot create the solid");
    return rc;
  }
  ptrdiff_t np = m->np = g->patches.n;
  m->pcell = malloc((size_t)(np > 0 ? np : 1) * sizeof *m->pcell);
  m->pnormal = ns_alloc_double(3 * np), m->eps_log = ns_alloc_double(3 * np);
  m->areal = ns_alloc_double(np), m->ep = ns_alloc_double(np), m->axial = ns_alloc_double(np);
  if (m->layer) {
    m->layer_dt = ns_alloc_double(np), m->layer_pe = ns_alloc_double(np);
    m->layer_ep6 = ns_alloc_double(6 * np), m->layer_eps = ns_alloc_double(6 * np);
    if (!m->layer_dt || !m->layer_pe || !m->layer_ep6 || !m->layer_eps) return NS_ERR_MEMORY;
  }
  int nf = g->bundle.nfibre;
  m->nprobe = s->output.probe_fibres.n ? s->output.probe_fibres.n : nf;
  m->cap = (int)(s->scene.t_end_ms / s->output.probe_interval_ms) + 3;
  m->probe_fibre = calloc((size_t)m->nprobe, sizeof(int));
  m->probe_patch = calloc((size_t)m->nprobe, sizeof(ptrdiff_t));
  m->samples = calloc((size_t)m->nprobe * NMQ * m->cap, sizeof(double));
  m->max_pe = calloc((size_t)nf, sizeof(double)), m->max_etot = calloc((size_t)nf, sizeof(double));
  m->ur_ext = calloc(2 * (size_t)nf, sizeof(double));
  ptrdiff_t nsl = (ptrdiff_t)nf * g->grid.nz;
  m->prof = ns_alloc_double(MP_N * nsl * m->cap), m->wsl = ns_alloc_double(nsl);
  if (!m->pcell || !m->pnormal || !m->eps_log || !m->areal || !m->ep || !m->axial || !m->ur_ext ||
      !m->probe_fibre ||
      !m->probe_patch || !m->samples || !m->max_pe || !m->max_etot || !m->prof || !m->wsl)
    return NS_ERR_MEMORY;
  for (ptrdiff_t i = 0; i < np; i++)
    m->wsl[(ptrdiff_t)g->patches.fibre[i] * g->grid.nz + g->patches.k[i]] += g->patches.area[i];
  for (ptrdiff_t i = 0; i < np; i++) {
    m->pcell[i] = g->patches.cell[i];
    m->pnormal[3 * i] = g->patches.nx[i], m->pnormal[3 * i + 1] = g->patches.ny[i];
    m->pnormal[3 * i + 2] = 0;
  }
  int k = (int)(s->output.probe_z_fraction * g->grid.nz);
  if (k >= g->grid.nz) k = g->grid.nz - 1;
  for (int i = 0; i < m->nprobe; i++) {
    m->probe_fibre[i] = s->output.probe_fibres.n ? (int)s->output.probe_fibres.v[i] - 1 : i;
    m->probe_patch[i] = probe_patch(g, m->probe_fibre[i], k);
  }
  return NS_OK;
}

void mechs_destroy(Mechs *m) {
  if (!m) return;
  mech_destroy(m->st);
  free(m->pcell);
  ns_free(m->pnormal), ns_free(m->eps_log), ns_free(m->areal), ns_free(m->ep), ns_free(m->axial);
  free(m->ur_ext);
  free(m->probe_fibre), free(m->probe_patch), free(m->samples);
  free(m->max_pe), free(m->max_etot);
  ns_free(m->prof), ns_free(m->wsl);
  ns_free(m->layer_dt), ns_free(m->layer_pe), ns_free(m->layer_ep6), ns_free(m->layer_eps);
  ckpt_mem_free(&m->undo);
  free(m);
}

double mechs_next_breakpoint(const Mechs *m, double t) {
  double next = INFINITY, bp[4 + MECH_AMP_TABLE_MAX + 4];
  int nb = 0;
  const double b4[4] = {m->on_ms, m->on_ms + m->ramp_ms, m->off_ms, m->off_ms + m->ramp_ms};
  for (int i = 0; i < 4; i++) bp[nb++] = b4[i];
  if (m->load.amplitude == MECH_AMP_TABLE || m->load.amplitude == MECH_AMP_FRIEDLANDER) {
    double b[MECH_AMP_TABLE_MAX + 4];
    int n = mech_load_breakpoints(&m->load, b, MECH_AMP_TABLE_MAX + 4);
    for (int i = 0; i < n; i++) bp[nb++] = b[i] * 1e3;
  }
  const double eps = 1e-12 * fmax(1.0, fabs(t));
  for (int i = 0; i < nb; i++)
    if (isfinite(bp[i]) && bp[i] > t + eps) next = fmin(next, bp[i]);
  return next;
}

int mechs_load_changes(const Mechs *m, double t0, double t1) {
  double bp[4] = {m->on_ms, m->on_ms + m->ramp_ms, m->off_ms, m->off_ms + m->ramp_ms};
  for (int i = 0; i < 4; i++)
    if (bp[i] > t0 && bp[i] <= t1) return 1;
  if (m->ramp_ms > 0 && ((t1 > m->on_ms && t0 < m->on_ms + m->ramp_ms) ||
                         (t1 > m->off_ms && t0 < m->off_ms + m->ramp_ms)))
    return 1;
  if (m->load.amplitude == MECH_AMP_TABLE || m->load.amplitude == MECH_AMP_FRIEDLANDER) {
    double b[MECH_AMP_TABLE_MAX + 4];
    int nb = mech_load_breakpoints(&m->load, b, MECH_AMP_TABLE_MAX + 4);
    for (int i = 0; i < nb; i++)
      if (b[i] * 1e3 > t0 && b[i] * 1e3 <= t1) return 1;
    if (mech_load_factor(&m->load, t0 * 1e-3) != mech_load_factor(&m->load, t1 * 1e-3)) return 1;
  }
  return m->dynamic;
}

/* The solid's fault message, plus what only the geometry knows: the region of the faulty cell
 * and the fibre it belongs to. */
static void mechs_fault(const Mechs *m, double t_ms, NsError *err) {
  char where[96] = "";
  ptrdiff_t c = -1;
  mech_fault_info(m->st, &c, NULL);
  if (c >= 0 && c < m->g->grid.ncell) {
    const int r = m->g->region[c], f = m->g->owner[c];
    if (r == NS_REGION_ECM)
      snprintf(where, sizeof where, "; that cell is ECM%s", f >= 0 ? " cut by a membrane" : "");
    else
      snprintf(where, sizeof where, "; that cell is %s of fibre #%d",
               r == NS_REGION_ICM ? "ICM" : "myelin", f + 1);
    if (r == NS_REGION_ECM && f >= 0)
      snprintf(where + strlen(where), sizeof where - strlen(where), " of fibre #%d", f + 1);
  }
  const NsError *e = mech_error(m->st);
  if (e->msg[0]) ns_err(err, "mechanics: %s%s", e->msg, where);
  else ns_err(err, "mechanics: the solve at t = %.6g ms failed", t_ms);
}

/* A stop request in mid-solve (mech_advance returns NS_INTERRUPTED with the solid part-way):
 * the copy of the solid taken before the call is put back, so the state is that of the last
 * completed step (what a checkpoint then saves) and this step is redone on resume. The
 * driver's own fields below change only after a completed call. */
int mechs_advance(Mechs *m, double t_ms, NsTimers *tm, NsError *err) {
  int id = ns_timer_id(tm, "mechanics");
  ns_timer_start(tm, id);
  MechSolveInfo info;
  m->undo.len = 0;
  CkptIO undo = {.write = 1, .path = "mechanics (undo copy)", .err = err, .mem = &m->undo};
  int rc = mech_state_io(m->st, &undo, "/undo");
  if (rc) return ns_timer_stop(tm, id), NS_ERR_MEMORY;
  rc = mech_advance(m->st, t_ms * 1e-3, &info);
  if (rc == NS_INTERRUPTED) {
    undo.write = 0, m->undo.pos = 0;
    rc = mech_state_io(m->st, &undo, "/undo") ? NS_ERR_INTERNAL : NS_INTERRUPTED;
    ns_timer_stop(tm, id);
    if (rc != NS_INTERRUPTED) {
      char why[NS_ERR_MAX];
      snprintf(why, sizeof why, "%s", err->msg);
      ns_err(err, "mechanics: the state before t = %.6g ms could not be put back: %s", t_ms, why);
    }
    return rc;
  }
  ns_timer_stop(tm, id);
  if (!info.asleep) {
    m->fresh = 0, m->changed = 1, m->strain_pending = 1;
    m->solves += info.increments;
    m->sweeps += info.iterations;
  }
  if (rc) mechs_fault(m, t_ms, err);
  else if (!info.asleep && m->layer) refresh_patches(m); /* the layer's one return per solve */
  return rc;
}

/* The layer's return at every patch after a solve (kernels/membrane_layer.c): in-plane strain
 * of the cut cell's log strain, the traction of its stress, both in the layer frame; then the
 * membrane's strains (axial, principal, plastic) are the layer's. Its history is committed
 * here, once per completed solve (a solve of several load increments is one step of the
 * layer: exact for proportional paths, the radial return's property). */
static void layer_update(Mechs *m) {
  const ptrdiff_t np = m->np;
  for (ptrdiff_t i = 0; i < np; i++) {
    double L[6], S[6];
    mech_cell_log_strain(m->st, m->pcell[i], L);
    mech_cell_stress(m->st, m->pcell[i], S);
    const double nx = m->pnormal[3 * i], ny = m->pnormal[3 * i + 1];
    LayerInput in;
    membrane_layer_input(nx, ny, L, S, m->layer_dt[i], m->layer_t0, &in);
    double ep6[6], pe = m->layer_pe[i];
    for (int q = 0; q < 6; q++) ep6[q] = m->layer_ep6[q * np + i];
    LayerResult r;
    if (membrane_layer_update(&m->layer_mat, &in, ep6, &pe, &r) < 0) m->layer_nofit++;
    for (int q = 0; q < 6; q++) m->layer_ep6[q * np + i] = ep6[q], m->layer_eps[q * np + i] = r.eps[q];
    m->layer_pe[i] = pe;
    double w[3], V[9];
    mech_sym3_eig(r.eps, w, V);
    for (int a = 0; a < 2; a++) /* descending, as eps_log */
      for (int q = 0; q < 2 - a; q++)
        if (w[q] < w[q + 1]) {
          const double t = w[q];
          w[q] = w[q + 1], w[q + 1] = t;
        }
    for (int a = 0; a < 3; a++) m->eps_log[3 * i + a] = w[a];
    m->axial[i] = r.eps[2], m->ep[i] = pe;
  }
}

static void refresh_patches(Mechs *m) {
  if (m->fresh || m->np == 0) return;
  mech_sample_patches(m->st, m->np, m->pcell, m->pnormal, m->eps_log, m->areal, m->axial, m->ep);
  if (m->layer) layer_update(m);
  m->fresh = 1;
}

/* Displacement of a cell centre: the mean of its 8 nodes. */
static void cell_displacement(const Mechs *m, ptrdiff_t c, double u[3]) {
  const Grid *g = &m->g->grid;
  ptrdiff_t ns;
  const double *du = mech_displacement(m->st, &ns);
  int i, j, k;
  grid_cell_ijk(g, c, &i, &j, &k);
  u[0] = u[1] = u[2] = 0;
  for (int d = 0; d < 8; d++) {
    ptrdiff_t n = grid_node_index(g->nx, g->ny, i + (d & 1), j + ((d >> 1) & 1), k + (d >> 2));
    for (int a = 0; a < 3; a++) u[a] += 0.125 * du[a * ns + n];
  }
}

/* Per slice of every fibre: area-mean normal (radial) and axial displacement of the patch
 * cells, largest total and plastic strain over the slice's patches. Per fibre: the patch
 * radial displacement of largest magnitude in the loading window and after it (the paper's
 * Table 1 reads "the maximum radial displacement" of a node on the fibre). */
static void record_profiles(Mechs *m, double t) {
  const int win = t >= m->on_ms && t < m->off_ms ? 0 : t >= m->off_ms ? 1 : -1;
  const Patches *p = &m->g->patches;
  const int nz = m->g->grid.nz;
  const ptrdiff_t nsl = (ptrdiff_t)m->g->bundle.nfibre * nz, cap = m->cap, s = m->nsamp;
  double *q[MP_N];
  for (int a = 0; a < MP_N; a++) q[a] = m->prof + a * nsl * cap;
  for (ptrdiff_t sl = 0; sl < nsl; sl++)
    for (int a = 0; a < MP_N; a++) q[a][sl * cap + s] = a < MP_ETOT ? 0.0 : -INFINITY;
  for (ptrdiff_t i = 0; i < m->np; i++) {
    const ptrdiff_t sl = (ptrdiff_t)p->fibre[i] * nz + p->k[i], o = sl * cap + s;
    double u[3];
    cell_displacement(m, p->cell[i], u);
    const double w = p->area[i] / m->wsl[sl];
    const double ur = u[0] * p->nx[i] + u[1] * p->ny[i];
    q[MP_UR][o] += w * ur * 1e9;
    double *x = win >= 0 ? &m->ur_ext[2 * p->fibre[i] + win] : NULL;
    if (x && fabs(ur) > fabs(*x)) *x = ur;
    q[MP_UZ][o] += w * u[2] * 1e9;
    q[MP_ETOT][o] = fmax(q[MP_ETOT][o], m->eps_log[3 * i]);
    q[MP_PE][o] = fmax(q[MP_PE][o], m->ep[i]);
  }
}

void mechs_observe(Mechs *m, double t, int record) {
  refresh_patches(m);
  if (m->changed) /* the state changed: update the per-fibre extremes */
    for (ptrdiff_t i = 0; i < m->np; i++) {
      int f = m->g->patches.fibre[i];
      if (m->ep[i] > m->max_pe[f]) m->max_pe[f] = m->ep[i];
      if (m->eps_log[3 * i] > m->max_etot[f]) m->max_etot[f] = m->eps_log[3 * i];
    }
  m->changed = 0;
  if (!record || m->nsamp >= m->cap) return;
  for (int i = 0; i < m->nprobe; i++) {
    ptrdiff_t q = m->probe_patch[i];
    double u[3] = {0, 0, 0}, v[NMQ];
    if (q >= 0) cell_displacement(m, m->pcell[q], u);
    v[MQ_T] = t, v[MQ_UX] = u[0] * 1e9, v[MQ_UZ] = u[2] * 1e9;
    v[MQ_ETOT] = q >= 0 ? m->eps_log[3 * q] : NAN, v[MQ_PE] = q >= 0 ? m->ep[q] : NAN;
    v[MQ_AREAL] = q >= 0 ? m->areal[q] : NAN;
    double *row = m->samples + (ptrdiff_t)i * NMQ * m->cap + m->nsamp;
    for (int j = 0; j < NMQ; j++) row[(ptrdiff_t)j * m->cap] = v[j];
  }
  record_profiles(m, t);
  m->nsamp++;
}

void mechs_counts(const Mechs *m, long *increments, long *evaluations) {
  *increments = m->solves, *evaluations = m->sweeps;
}

MechsProfile mechs_profile(const Mechs *m) {
  MechsProfile p = {{NULL}, m->samples, m->nsamp, m->cap, m->g->grid.nz};
  const ptrdiff_t nsl = (ptrdiff_t)m->g->bundle.nfibre * m->g->grid.nz;
  for (int a = 0; a < MP_N; a++) p.q[a] = m->prof + a * nsl * m->cap;
  return p;
}

int mechs_patch_strains(Mechs *m, double *eps_total, double *eps_plastic) {
  if (!m->strain_pending) return 0;
  m->strain_pending = 0;
  refresh_patches(m);
  const double *e = m->measure == NS_STRAIN_AXIAL_TOTAL ? m->axial
                   : m->measure == NS_STRAIN_PRINCIPAL_LOG ? NULL : m->areal;
  for (ptrdiff_t i = 0; i < m->np; i++)
    eps_total[i] = e ? e[i] : m->eps_log[3 * i], eps_plastic[i] = m->ep[i];
  return 1;
}

int mechs_write(const Mechs *m, hid_t out, NsError *err) {
  char path[256];
  int rc = 0;
  /* probe datasets share /probes/f<N> with the electrical ones; time is written there once */
  for (int i = 0; i < m->nprobe && !rc; i++)
    for (int j = 0; j < NMQ && !rc; j++) {
      snprintf(path, sizeof path, "/probes/f%d/%s", m->probe_fibre[i] + 1, MQNAME[j]);
      if (j == MQ_T && io_exists(out, path)) continue;
      rc = io_write_f64(out, path, m->samples + ((ptrdiff_t)i * NMQ + j) * m->cap,
                        (size_t)m->nsamp, MQUNIT[j], err);
    }
  const MechHistory *h = mech_history(m->st);
  for (int c = 0; c < MECH_H_NCOL && !rc; c++) {
    snprintf(path, sizeof path, "/mechanics/history/%s", mech_history_columns[c].name);
    rc = c == MECH_H_ITER /* a count */
             ? io_write_count(out, path, h->col[c], (size_t)h->n, mech_history_columns[c].unit, err)
             : io_write_f64(out, path, h->col[c], (size_t)h->n, mech_history_columns[c].unit, err);
  }
  if (!rc) rc = io_attr_i64(out, "/mechanics", "relaxation_sweeps", m->sweeps, err);
  if (!rc) rc = io_attr_i64(out, "/mechanics", "increments", m->solves, err);
  /* the membrane layer's returns whose Newton solve did not converge (kept as computed) */
  if (!rc && m->layer)
    rc = io_attr_i64(out, "/mechanics", "layer_unconverged_returns", m->layer_nofit, err);
  return rc;
}

int mechs_snapshot(const Mechs *m, hid_t out, int index, NsError *err) {
  MechCounts n;
  mech_counts(m->st, &n);
  ptrdiff_t nc = n.ncell, nn = n.nnode, ns;
  const double *du = mech_displacement(m->st, &ns);
  double *ep = ns_alloc_double(nc), *vm = ns_alloc_double(nc), *u = ns_alloc_double(3 * nn);
  int rc = NS_ERR_MEMORY;
  if (!(ep && vm && u)) {
    ns_err(err, "out of memory for field snapshot %d", index);
  } else {
    mech_cell_outputs(m->st, ep, vm);
    for (ptrdiff_t i = 0; i < nn; i++) /* interleaved xyz for XDMF vectors */
      for (int a = 0; a < 3; a++) u[3 * i + a] = du[a * ns + i];
    char p[128];
    snprintf(p, sizeof p, "/fields/%06d/plastic_strain", index);
    rc = io_write_f64(out, p, ep, (size_t)nc, "1", err);
    snprintf(p, sizeof p, "/fields/%06d/von_mises_Pa", index);
    if (!rc) rc = io_write_f64(out, p, vm, (size_t)nc, "Pa", err);
    snprintf(p, sizeof p, "/fields/%06d/displacement_m", index);
    if (!rc) rc = io_write_f64(out, p, u, (size_t)(3 * nn), "m", err);
  }
  ns_free(ep), ns_free(vm), ns_free(u);
  return rc;
}

void mechs_summary(const Mechs *m, NsSummary *sum) {
  double *pe = summary_col(sum, "max_PE"), *et = summary_col(sum, "max_Etot");
  double *fl = summary_col(sum, "failed");
  double *ul = summary_col(sum, "paper_urad_load_nm"), *ua = summary_col(sum, "paper_urad_after_nm");
  if (!fl || !ul || !ua) return;
  for (int f = 0; f < m->g->bundle.nfibre && f < sum->nrow; f++) {
    pe[f] = m->max_pe[f], et[f] = m->max_etot[f];
    fl[f] = m->max_etot[f] > 0.65; /* axotomy level (Smith 1999, docs/model.md f 15) */
    ul[f] = m->loaded ? m->ur_ext[2 * f] * 1e9 : NAN, ua[f] = m->ur_ext[2 * f + 1] * 1e9;
  }
}

void mechs_describe(FILE *f, const Scene *s, const Geometry *g) {
  Mechs *m = NULL;
  NsError err = {{0}};
  if (mechs_create(&m, s, g, &err)) {
    fprintf(f, "mechanics: cannot set up: %s\n", err.msg);
    mechs_destroy(m);
    return;
  }
  MechStepReport rep;
  /* cost at the measured ~17 ns per element-sweep on 2 threads (perf/bench/bench_mech.c) */
  if (mech_stable_step_report(m->st, s->scene.t_end_ms * 1e-3, 17.0, &rep) == NS_OK) {
    MechCounts n;
    mech_counts(m->st, &n);
    fprintf(f, "mechanics: %s, %td cells, %td nodes\n", m->dynamic ? "dynamic" : "quasistatic",
            n.ncell, n.nnode);
    mech_report_print(f, &rep, mech_params(m->st)->mode);
  } else {
    fprintf(f, "mechanics: stable-step report failed: %s\n", mech_error(m->st)->msg);
  }
  mechs_destroy(m);
}
