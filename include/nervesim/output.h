/* nervesim output layout (see README "Output"): /scene, /grid, /patches, /fibres, /probes,
 * /fields, /summary, plus an XDMF sidecar for ParaView. */
#pragma once

#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/scene.h"

#define NS_SUMMARY_MAXCOL 64

/* One row per fibre; columns are named doubles (integers and flags stored as doubles so that
 * the sweep can concatenate any scene's summary into one CSV). */
typedef struct {
  int nrow, ncol;
  char name[NS_SUMMARY_MAXCOL][48];
  double *col[NS_SUMMARY_MAXCOL];
} NsSummary;

int summary_init(NsSummary *s, int nrow);
/* Column by name, created (zero-filled) on first use; NULL when full. */
double *summary_col(NsSummary *s, const char *name);
void summary_free(NsSummary *s);

/* The writers return an NsStatus; err (NULL allowed) names the file and dataset on failure. */
int output_write_scene(hid_t f, const Scene *s, NsError *err);
int output_write_geometry(hid_t f, const Geometry *g, NsError *err);
/* Per-fibre geometry columns: fibre, diameter_um, centre_x_um, centre_y_um, patches,
 * membrane_area_um2, exact_area_um2, myelinated_fraction. */
void output_geometry_summary(NsSummary *s, const Geometry *g);
int output_write_summary(hid_t f, const NsSummary *s, NsError *err);
/* XDMF sidecar (path + ".xdmf" with .h5 replaced) describing /grid and every /fields/<n>. */
int output_write_xdmf(const char *h5_path, hid_t f, const Geometry *g, NsError *err);
/* Remove the sidecar of h5_path (a run that failed after writing it). */
void output_remove_xdmf(const char *h5_path);
