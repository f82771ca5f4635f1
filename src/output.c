/* Writers for the scene, geometry and summary groups of the output file. */
#include "nervesim/output.h"

#include "nervesim/common.h"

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

int output_write_scene(hid_t f, const Scene *s) {
  size_t n;
  const NsKey *k = scene_keys(&n);
  char name[160], val[NS_ERR_MAX * 2];
  int rc = io_group(f, "/scene");
  for (size_t i = 0; i < n && !rc; i++) {
    snprintf(name, sizeof name, "%s.%s", k[i].section, k[i].key);
    scene_value_text(s, &k[i], val, sizeof val);
    rc = io_attr_str(f, "/scene", name, val);
  }
  /* The whole resolved scene as INI text: `h5dump -a /scene/ini` gives a runnable scene. */
  char *text = NULL;
  size_t len = 0;
  FILE *m = open_memstream(&text, &len);
  if (!m) return -1;
  scene_print(m, s);
  fclose(m);
  if (!rc) rc = io_attr_str(f, "/scene", "ini", text);
  if (!rc) rc = io_attr_str(f, "/scene", "nervesim_version", NS_VERSION);
  free(text);
  return rc;
}

int output_write_geometry(hid_t f, const Geometry *g) {
  const Grid *gr = &g->grid;
  const Patches *p = &g->patches;
  const Bundle *b = &g->bundle;
  int rc = 0;
  rc |= io_write_f64(f, "/grid/xn", gr->xn, (size_t)gr->nx + 1, "m");
  rc |= io_write_f64(f, "/grid/yn", gr->yn, (size_t)gr->ny + 1, "m");
  rc |= io_write_f64(f, "/grid/zn", gr->zn, (size_t)gr->nz + 1, "m");
  rc |= io_write_u8(f, "/grid/region", g->region, (size_t)gr->ncell);
  rc |= io_write_i16(f, "/grid/owner", g->owner, (size_t)gr->ncell);
  if (rc) return -1;
  rc |= io_attr_str(f, "/grid", "layout", "cells x fastest: c = i + nx*(j + ny*k); region 0 ECM, "
                    "1 ICM, 2 myelin (cut cells at internodes)");
  rc |= io_attr_f64(f, "/grid", "nx", gr->nx);
  rc |= io_attr_f64(f, "/grid", "ny", gr->ny);
  rc |= io_attr_f64(f, "/grid", "nz", gr->nz);
  size_t n = (size_t)p->n;
  rc |= io_write_i32(f, "/patches/cell", p->cell, n);
  rc |= io_write_i16(f, "/patches/fibre", p->fibre, n);
  rc |= io_write_i32(f, "/patches/k", p->k, n);
  rc |= io_write_u8(f, "/patches/is_node", p->is_node, n);
  rc |= io_write_f64(f, "/patches/node_fraction", p->node_fraction, n, "1");
  rc |= io_write_f64(f, "/patches/area", p->area, n, "m^2");
  rc |= io_write_f64(f, "/patches/nx", p->nx, n, "1");
  rc |= io_write_f64(f, "/patches/ny", p->ny, n, "1");
  size_t nf = (size_t)b->nfibre;
  rc |= io_write_f64(f, "/fibres/cx", b->cx, nf, "m");
  rc |= io_write_f64(f, "/fibres/cy", b->cy, nf, "m");
  rc |= io_write_f64(f, "/fibres/diameter", b->diameter, nf, "m");
  rc |= io_write_f64(f, "/fibres/r_mid", b->r_mid, nf, "m");
  return rc ? -1 : 0;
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

int output_write_summary(hid_t f, const NsSummary *s) {
  char path[128], cols[NS_SUMMARY_MAXCOL * 49] = "";
  int rc = io_group(f, "/summary");
  for (int i = 0; i < s->ncol && !rc; i++) {
    snprintf(path, sizeof path, "/summary/%s", s->name[i]);
    rc = io_write_f64(f, path, s->col[i], (size_t)s->nrow, NULL);
    strcat(cols, i ? "," : "");
    strcat(cols, s->name[i]);
  }
  if (!rc) rc = io_attr_str(f, "/summary", "columns", cols);
  return rc;
}
