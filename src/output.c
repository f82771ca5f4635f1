/* Writers for the scene, geometry and summary groups of the output file. */
#include "nervesim/output.h"

#include "nervesim/common.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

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

int output_write_scene(hid_t f, const Scene *s, NsError *err) {
  size_t n;
  const NsKey *k = scene_keys(&n);
  char name[160], val[NS_ERR_MAX * 2];
  int rc = io_group(f, "/scene", err);
  for (size_t i = 0; i < n && !rc; i++) {
    snprintf(name, sizeof name, "%s.%s", k[i].section, k[i].key);
    scene_value_text(s, &k[i], val, sizeof val);
    rc = io_attr_str(f, "/scene", name, val, err);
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
  if (!rc) rc = io_attr_str(f, "/scene", "ini", text, err);
  if (!rc) rc = io_attr_str(f, "/scene", "nervesim_version", NS_VERSION, err);
  free(text);
  return rc;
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
  if (!rc) rc = io_attr_f64(f, "/grid", "nx", gr->nx, err);
  if (!rc) rc = io_attr_f64(f, "/grid", "ny", gr->ny, err);
  if (!rc) rc = io_attr_f64(f, "/grid", "nz", gr->nz, err);
  size_t n = (size_t)p->n;
  if (!rc) rc = io_write_i32(f, "/patches/cell", p->cell, n, err);
  if (!rc) rc = io_write_i16(f, "/patches/fibre", p->fibre, n, err);
  if (!rc) rc = io_write_i32(f, "/patches/k", p->k, n, err);
  if (!rc) rc = io_write_u8(f, "/patches/is_node", p->is_node, n, err);
  if (!rc) rc = io_write_f64(f, "/patches/node_fraction", p->node_fraction, n, "1", err);
  if (!rc) rc = io_write_f64(f, "/patches/area", p->area, n, "m^2", err);
  if (!rc) rc = io_write_f64(f, "/patches/nx", p->nx, n, "1", err);
  if (!rc) rc = io_write_f64(f, "/patches/ny", p->ny, n, "1", err);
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

int output_write_summary(hid_t f, const NsSummary *s, NsError *err) {
  char path[128], cols[NS_SUMMARY_MAXCOL * 49] = "";
  int rc = io_group(f, "/summary", err);
  for (int i = 0; i < s->ncol && !rc; i++) {
    snprintf(path, sizeof path, "/summary/%s", s->name[i]);
    rc = io_write_f64(f, path, s->col[i], (size_t)s->nrow, NULL, err);
    strcat(cols, i ? "," : "");
    strcat(cols, s->name[i]);
  }
  if (!rc) rc = io_attr_str(f, "/summary", "columns", cols, err);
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
