/* Writers for the scene, geometry and summary groups of the output file, and its finishing
 * touches (root attributes, dimension scales). The layout: docs/output-format.md. */
#include "nervesim/output.h"

#include "nervesim/common.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>


int summary_init(NsSummary *s, int nrow) {
  memset(s, 0, sizeof *s);
  s->nrow = nrow;
  return 0;
}

double *summary_col(NsSummary *s, const char *name) {
  for (int i = 0; i < s->ncol; i++)
    if (!strcmp(s->name[i], name)) return s->col[i];
  if (s->ncol == NS_SUMMARY_MAXCOL) return NULL;
  double *c = calloc((size_t)(s->nrow > 0 ? s->nrow : 1), sizeof(double));
  if (!c) return NULL;
  snprintf(s->name[s->ncol], sizeof s->name[0], "%s", name);
  s->col[s->ncol++] = c;
  return c;
}

void summary_free(NsSummary *s) {
  for (int i = 0; i < s->ncol; i++) free(s->col[i]);
  memset(s, 0, sizeof *s);
}

/* The resolved scene as attributes of /scene: fixed-length strings in a checkpoint (its
 * format), variable-length UTF-8 in an output. */
static int write_scene(hid_t f, const Scene *s, int fixed, NsError *err) {
  int (*put)(hid_t, const char *, const char *, const char *, NsError *) =
      fixed ? io_attr_str_fixed : io_attr_str;
  size_t n;
  const NsKey *k = scene_keys(&n);
  char name[160], val[NS_ERR_MAX * 2];
  int rc = io_group(f, "/scene", err);
  for (size_t i = 0; i < n && !rc; i++) {
    snprintf(name, sizeof name, "%s.%s", k[i].section, k[i].key);
    scene_value_text(s, &k[i], val, sizeof val);
    rc = put(f, "/scene", name, val, err);
  }
  /* The whole resolved scene as INI text: `h5dump -a /scene/ini` gives a runnable scene. */
  char *text = NULL;
  size_t len = 0;
  FILE *m = open_memstream(&text, &len);
  if (!m) {
    ns_err(err, "out of memory for the scene text of the output");
    return NS_ERR_MEMORY;
  }
  scene_print(m, s);
  fclose(m);
  if (!rc) rc = put(f, "/scene", "ini", text, err);
  if (!rc) rc = put(f, "/scene", "nervesim_version", NS_VERSION, err);
  free(text);
  return rc;
}

int output_write_scene(hid_t f, const Scene *s, NsError *err) { return write_scene(f, s, 0, err); }

int output_write_scene_ckpt(hid_t f, const Scene *s, NsError *err) {
  return write_scene(f, s, 1, err);
}

int output_write_geometry(hid_t f, const Geometry *g, NsError *err) {
  const Grid *gr = &g->grid;
  const Patches *p = &g->patches;
  const Bundle *b = &g->bundle;
  int rc = 0;
  if (!rc) rc = io_write_f64(f, "/grid/xn", gr->xn, (size_t)gr->nx + 1, "m", err);
  if (!rc) rc = io_write_f64(f, "/grid/yn", gr->yn, (size_t)gr->ny + 1, "m", err);
  if (!rc) rc = io_write_f64(f, "/grid/zn", gr->zn, (size_t)gr->nz + 1, "m", err);
  if (!rc) rc = io_write_u8(f, "/grid/region", g->region, (size_t)gr->ncell, err);
  if (!rc) rc = io_write_i16(f, "/grid/owner", g->owner, (size_t)gr->ncell, err);
  if (!rc) rc = io_attr_str(f, "/grid", "layout", "cells x fastest: c = i + nx*(j + ny*k); region 0 ECM, "
                    "1 ICM, 2 myelin (cut cells at internodes)", err);
  if (!rc) rc = io_attr_i32(f, "/grid", "nx", gr->nx, err);
  if (!rc) rc = io_attr_i32(f, "/grid", "ny", gr->ny, err);
  if (!rc) rc = io_attr_i32(f, "/grid", "nz", gr->nz, err);
  /* integer codes say what they mean (CF flag_values / flag_meanings) */
  if (!rc) rc = io_attr_str(f, "/grid/region", "flag_meanings", "ECM ICM myelin", err);
  if (!rc) rc = io_attr_str(f, "/grid/region", "flag_values", "0 1 2", err);
  if (!rc) rc = io_attr_str(f, "/grid/owner", "description", "0-based index of the fibre whose "
                            "ICM or membrane holds the cell; -1 in the ECM", err);
  size_t n = (size_t)p->n;
  if (!rc) rc = io_write_i32(f, "/patches/cell", p->cell, n, err);
  if (!rc) rc = io_write_i16(f, "/patches/fibre", p->fibre, n, err);
  if (!rc) rc = io_write_i32(f, "/patches/k", p->k, n, err);
  if (!rc) rc = io_write_u8(f, "/patches/is_node", p->is_node, n, err);
  if (!rc) rc = io_write_f64(f, "/patches/node_fraction", p->node_fraction, n, "1", err);
  if (!rc) rc = io_write_f64(f, "/patches/area", p->area, n, "m^2", err);
  if (!rc) rc = io_write_f64(f, "/patches/nx", p->nx, n, "1", err);
  if (!rc) rc = io_write_f64(f, "/patches/ny", p->ny, n, "1", err);
  if (!rc) rc = io_attr_str(f, "/patches/fibre", "description", "0-based fibre index (the "
                            "summary's fibre number minus 1)", err);
  if (!rc) rc = io_attr_str(f, "/patches/is_node", "flag_meanings", "0 internode, 1 node or "
                            "unmyelinated membrane", err);
  size_t nf = (size_t)b->nfibre;
  if (!rc) rc = io_write_f64(f, "/fibres/cx", b->cx, nf, "m", err);
  if (!rc) rc = io_write_f64(f, "/fibres/cy", b->cy, nf, "m", err);
  if (!rc) rc = io_write_f64(f, "/fibres/diameter", b->diameter, nf, "m", err);
  if (!rc) rc = io_write_f64(f, "/fibres/r_mid", b->r_mid, nf, "m", err);
  return rc;
}

void output_geometry_summary(NsSummary *s, const Geometry *g) {
  const Bundle *b = &g->bundle;
  const Patches *p = &g->patches;
  double *fib = summary_col(s, "fibre"), *d = summary_col(s, "diameter_um");
  double *cx = summary_col(s, "centre_x_um"), *cy = summary_col(s, "centre_y_um");
  double *np = summary_col(s, "patches"), *area = summary_col(s, "membrane_area_um2");
  double *exact = summary_col(s, "exact_area_um2"), *my = summary_col(s, "myelinated_fraction");
  if (!my) return;
  int nz = g->grid.nz;
  for (int f = 0; f < b->nfibre && f < s->nrow; f++) {
    double a = 0, a_my = 0;
    for (ptrdiff_t i = p->slice_start[(ptrdiff_t)f * nz]; i < p->slice_start[(ptrdiff_t)(f + 1) * nz]; i++) {
      a += p->area[i];
      a_my += p->area[i] * (1 - p->node_fraction[i]);
    }
    fib[f] = f + 1;
    d[f] = b->diameter[f] * 1e6;
    cx[f] = b->cx[f] * 1e6;
    cy[f] = b->cy[f] * 1e6;
    np[f] = (double)(p->slice_start[(ptrdiff_t)(f + 1) * nz] - p->slice_start[(ptrdiff_t)f * nz]);
    area[f] = a * 1e12;
    exact[f] = geometry_exact_area(b, f) * 1e12;
    my[f] = a > 0 ? a_my / a : 0;
  }
}

/* What every summary column is: its unit, whether it is an integer (a count or a 0/1 flag,
 * written as int32 with missing_value -1 where the double column holds NaN), and a line that
 * says what it means. Columns not listed get a unit from their name's suffix. */
typedef struct {
  const char *name, *unit;
  int integer;
  const char *description;
} SummaryColumn;

static const SummaryColumn COLUMNS[] = {
    {"fibre", "1", 1, "fibre number (1-based; /patches/fibre and /grid/owner are 0-based)"},
    {"diameter_um", "um", 0, "fibre outer diameter"},
    {"centre_x_um", "um", 0, "fibre centre x, from the box corner"},
    {"centre_y_um", "um", 0, "fibre centre y, from the box corner"},
    {"patches", "1", 1, "number of membrane patches (grid cells cut by the fibre surface)"},
    {"membrane_area_um2", "um^2", 0, "membrane area of the patches"},
    {"exact_area_um2", "um^2", 0, "exact lateral area of the membrane mid-surface cylinder"},
    {"myelinated_fraction", "1", 0, "fraction of the patch area under myelin"},
    {"spikes", "1", 1, "spike onsets seen at the fibre's probe (missing: not probed)"},
    {"first_spike_ms", "ms", 0, "first spike onset at the probe (NaN: none)"},
    {"peak_V_mV", "mV", 0, "highest potential at the probe"},
    {"peak_t_ms", "ms", 0, "time of peak_V_mV"},
    {"baseline_pre_mV", "mV", 0, "median potential at the probe before the load"},
    {"baseline_load_mV", "mV", 0, "median potential at the probe during the load"},
    {"baseline_post_mV", "mV", 0, "median potential at the probe after the load"},
    {"cv_m_s", "m/s", 0, "conduction velocity between the 25 % and 75 % points (NaN: none)"},
    {"fired", "1", 1, "1 if the probe saw an action potential, else 0 (missing: not probed)"},
    {"z_maxur_um", "um", 0, "z of the slice of largest radial displacement (maxur)"},
    {"disp_peak_load_nm", "nm", 0, "radial displacement of largest magnitude at maxur during "
                                  "the load"},
    {"disp_after_nm", "nm", 0, "radial displacement of largest magnitude at maxur after the "
                              "load"},
    {"z_maxuz_um", "um", 0, "z of the slice of largest axial displacement (maxuz)"},
    {"peak_V_maxuz_mV", "mV", 0, "highest potential at maxuz"},
    {"peak_t_maxuz_ms", "ms", 0, "time of peak_V_maxuz_mV"},
    {"baseline_pre_maxuz_mV", "mV", 0, "median potential at maxuz before the load"},
    {"baseline_load_maxuz_mV", "mV", 0, "median potential at maxuz during the load"},
    {"baseline_post_maxuz_mV", "mV", 0, "median potential at maxuz after the load"},
    {"PE_maxuz", "1", 0, "largest equivalent plastic strain at maxuz over the run"},
    {"z_maxV_um", "um", 0, "z of the slice of highest potential (maxV)"},
    {"peak_V_maxV_mV", "mV", 0, "highest potential over the fibre and the run"},
    {"peak_t_maxV_ms", "ms", 0, "time of peak_V_maxV_mV"},
    {"Etot_maxV", "1", 0, "largest principal logarithmic strain at maxV at that time"},
    {"max_PE", "1", 0, "largest equivalent plastic strain over the fibre's patches and the run"},
    {"max_Etot", "1", 0, "largest principal logarithmic strain over the patches and the run"},
    {"failed", "1", 1, "1 if max_Etot exceeds the axotomy strain 0.65, else 0"},
    /* the paper's own readings (sim_probes.c, sim_mech.c), beside ours */
    {"paper_urad_load_nm", "nm", 0, "the paper's Table 1: radial displacement of largest "
                                   "magnitude of any membrane patch of the fibre during the load"},
    {"paper_urad_after_nm", "nm", 0, "the same after the load"},
    {"paper_peakV_load_mV", "mV", 0, "the paper's peak V: highest potential on the fibre (any "
                                    "slice) during the load"},
    {"paper_peakV_load_t_ms", "ms", 0, "time of paper_peakV_load_mV"},
    {"paper_peakV_after_mV", "mV", 0, "highest potential on the fibre after the load"},
    {"paper_peakV_after_t_ms", "ms", 0, "time of paper_peakV_after_mV"},
    {"paper_peakV_load_maxuz_mV", "mV", 0, "the paper's Figs 5-6: highest potential at maxuz "
                                          "during the load"},
    {"paper_peakV_stim_maxuz_mV", "mV", 0, "the same from the first stimulus in the load to the "
                                          "load's end (without the load onset's transient); NaN "
                                          "without such a stimulus"},
    {"paper_PE_at_peakV", "1", 0, "the paper's Fig 7: largest equivalent plastic strain of the "
                                  "fibre at the time of peak_V_maxV_mV"},
    {"paper_Etot_at_peakV", "1", 0, "largest principal log strain of the fibre at the time of "
                                    "peak_V_maxV_mV"},
};

/* The unit a column name ends in (the project names quantities with their unit), or NULL. */
static const char *unit_from_name(const char *name) {
  static const struct { const char *suffix, *unit; } S[] = {
      {"_m_s", "m/s"}, {"_um2", "um^2"}, {"_um", "um"}, {"_nm", "nm"}, {"_mV", "mV"},
      {"_ms", "ms"},   {"_Pa", "Pa"},    {"_J", "J"},   {"_N", "N"},   {"_s", "s"},
      {"_m", "m"}};
  size_t n = strlen(name);
  for (size_t i = 0; i < sizeof S / sizeof S[0]; i++) {
    size_t m = strlen(S[i].suffix);
    if (n > m && !strcmp(name + n - m, S[i].suffix)) return S[i].unit;
  }
  return NULL;
}

static const SummaryColumn *column_info(const char *name) {
  for (size_t i = 0; i < sizeof COLUMNS / sizeof COLUMNS[0]; i++)
    if (!strcmp(COLUMNS[i].name, name)) return &COLUMNS[i];
  return NULL;
}

static int write_column(hid_t f, const char *path, const double *v, int nrow,
                        const SummaryColumn *c, const char *unit, NsError *err) {
  if (!c || !c->integer) return io_write_f64(f, path, v, (size_t)nrow, unit, err);
  int32_t *iv = malloc((size_t)(nrow > 0 ? nrow : 1) * sizeof *iv);
  if (!iv) return ns_err(err, "out of memory for summary column %s", path), NS_ERR_MEMORY;
  int missing = 0;
  for (int r = 0; r < nrow; r++) {
    missing |= isnan(v[r]);
    iv[r] = isnan(v[r]) ? -1 : (int32_t)lrint(v[r]);
  }
  int rc = io_write_i32(f, path, iv, (size_t)nrow, err);
  free(iv);
  if (!rc) rc = io_attr_str(f, path, "units", unit, err);
  if (!rc && missing) rc = io_attr_i32(f, path, "missing_value", -1, err);
  return rc;
}

int output_write_summary(hid_t f, const NsSummary *s, NsError *err) {
  char path[128], cols[NS_SUMMARY_MAXCOL * 49] = "", units[NS_SUMMARY_MAXCOL * 16] = "";
  int rc = io_group(f, "/summary", err);
  for (int i = 0; i < s->ncol && !rc; i++) {
    snprintf(path, sizeof path, "/summary/%s", s->name[i]);
    const SummaryColumn *c = column_info(s->name[i]);
    const char *unit = c ? c->unit : unit_from_name(s->name[i]);
    if (!unit) unit = "";
    rc = write_column(f, path, s->col[i], s->nrow, c, unit, err);
    if (!rc && c) rc = io_attr_str(f, path, "description", c->description, err);
    strcat(cols, i ? "," : "");
    strcat(cols, s->name[i]);
    strcat(units, i ? "," : "");
    strncat(units, unit, 15);
  }
  if (!rc) rc = io_attr_str(f, "/summary", "columns", cols, err);
  if (!rc) rc = io_attr_str(f, "/summary", "column_units", units, err);
  if (!rc) rc = io_attr_str(f, "/summary", "description", "one row per fibre (the fibre column "
                            "is the axis); integer columns mark values that do not apply with "
                            "their missing_value", err);
  return rc;
}

/* ---- finishing the output: root attributes, dimension scales ------------------------------ */

/* UTC creation time, ISO 8601. SOURCE_DATE_EPOCH (seconds since 1970, the reproducible-builds
 * convention) replaces the clock, so two runs can give identical files; a malformed value is
 * ignored. */
static void creation_time(char *buf, size_t len) {
  time_t t = time(NULL);
  const char *e = getenv("SOURCE_DATE_EPOCH");
  if (e && *e) {
    char *end;
    long long v = strtoll(e, &end, 10);
    if (!*end && v >= 0) t = (time_t)v;
  }
  struct tm tm;
  if (!gmtime_r(&t, &tm) || !strftime(buf, len, "%Y-%m-%dT%H:%M:%SZ", &tm))
    snprintf(buf, len, "unknown");
}

/* Attach scale (made a scale called name) to axis dim of every dataset in group whose rank is
 * rank and whose extent along dim is the scale's length. */
static int attach_in(hid_t f, const char *group, const char *scale, const char *name,
                     int rank, unsigned dim, NsError *err) {
  size_t n[2];
  if (!io_exists(f, group) || !io_exists(f, scale) || io_dims(f, scale, n, 1) != 1) return NS_OK;
  const size_t len = n[0];
  int rc = io_make_scale(f, scale, name, err);
  char **ds = NULL;
  int nd = 0;
  io_list(f, group, &ds, &nd, NULL);
  for (int i = 0; i < nd && !rc; i++) {
    char p[512];
    size_t d[2];
    snprintf(p, sizeof p, "%s/%s", group, ds[i]);
    if (strcmp(p, scale) && io_dims(f, p, d, 2) == rank && d[dim] == len)
      rc = io_attach_scale(f, p, scale, dim, name, err);
  }
  io_free_list(ds, nd);
  return rc;
}

/* attach_in for every group below parent (e.g. /probes/f3 under /probes), with the scale
 * given, or when scale is NULL the group's own dataset scale_name. */
static int attach_below(hid_t f, const char *parent, const char *scale_name, const char *scale,
                        int rank, unsigned dim, NsError *err) {
  char **gs = NULL;
  int ng = 0, rc = NS_OK;
  io_list(f, parent, &gs, &ng, NULL);
  for (int i = 0; i < ng && !rc; i++) {
    char g[256], sc[512];
    snprintf(g, sizeof g, "%s/%s", parent, gs[i]);
    if (scale) snprintf(sc, sizeof sc, "%s", scale);
    else snprintf(sc, sizeof sc, "%s/%s", g, scale_name);
    if (io_dims(f, g, NULL, 0) < 0) rc = attach_in(f, g, sc, scale_name, rank, dim, err);
  }
  io_free_list(gs, ng);
  return rc;
}

int output_finish(hid_t f, const Scene *s, NsError *err) {
  char when[64];
  creation_time(when, sizeof when);
  int rc = io_attr_str(f, "/", "format", NS_OUTPUT_FORMAT, err);
  if (!rc) rc = io_attr_str(f, "/", "nervesim_version", NS_VERSION, err);
  if (!rc) rc = io_attr_str(f, "/", "git_commit", ns_build_commit(), err);
  if (!rc) rc = io_attr_str(f, "/", "scene", s->scene.name, err);
  if (!rc) rc = io_attr_str(f, "/", "created_utc", when, err);
  if (!rc) rc = io_attr_str(f, "/", "description",
                            "nervesim output: /scene the resolved scene (attribute ini), /grid "
                            "/patches /fibres the geometry (SI units), /probes/f<N> probe time "
                            "series, /profiles/f<N> quantity(z, t) per fibre, /spikes onsets, "
                            "/fields/<n> 3-D snapshots (cells x fastest; XDMF sidecar for "
                            "ParaView), /mechanics/history, /summary one row per fibre; every "
                            "quantity has an attribute units, time series and profiles have "
                            "dimension scales, NaN marks where a field does not exist", err);
  /* probe traces: their group's time_ms; profiles (slice, sample): z_um and time_ms; the
   * mechanics history: time_s; the summary's columns: fibre */
  if (!rc) rc = attach_below(f, "/probes", "time_ms", NULL, 1, 0, err);
  if (!rc) rc = attach_below(f, "/profiles", "z_um", "/profiles/z_um", 2, 0, err);
  if (!rc) rc = attach_below(f, "/profiles", "time_ms", "/profiles/time_ms", 2, 1, err);
  if (!rc) rc = attach_in(f, "/mechanics/history", "/mechanics/history/time_s", "time_s", 1, 0, err);
  if (!rc) rc = attach_in(f, "/summary", "/summary/fibre", "fibre", 1, 0, err);
  return rc;
}

double output_size_estimate(const Scene *s, const Geometry *g) {
  const Grid *gr = &g->grid;
  double nc = (double)gr->ncell, nn = (double)gr->nnode, np = (double)g->patches.n;
  double nf = g->bundle.nfibre;
  /* /grid axes, region (u8) and owner (i16); /patches cell, k (i32), fibre (i16), is_node (u8)
   * and four doubles; /fibres four doubles; /summary the eight geometry columns */
  double bytes = 8.0 * (gr->nx + gr->ny + gr->nz + 3) + 3 * nc + 43 * np + 32 * nf + 64 * nf;
  if (!s->membrane.enabled && !s->mechanics.enabled) return bytes; /* no run, no snapshot */
  double t_end = s->scene.t_end_ms, dt = s->output.snapshot_interval_ms;
  double nsnap = dt > 0 ? floor(t_end / dt - 1e-9) + 1 : 1; /* t = 0 and each multiple, or the end */
  double per = (s->membrane.enabled ? 8 * nc : 0) + (s->mechanics.enabled ? 8 * (2 * nc + 3 * nn) : 0);
  return bytes + nsnap * per;
}
