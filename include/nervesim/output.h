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
/* A lower bound on the output file's size in bytes: the geometry, summary and field snapshot
 * datasets the scene writes (probes, profiles and HDF5's own metadata come on top). Compared
 * with the free space before a run starts. */
double output_size_estimate(const Scene *s, const Geometry *g);
/* The XDMF sidecar's path for h5_path: ".h5" replaced by (or else followed by) ".xdmf". */
void output_xdmf_path(const char *h5_path, char *xpath, size_t n);
/* XDMF sidecar describing /grid and every /fields/<n>, written under its temporary name
 * (sidecar.tmp, beside the target if the sidecar path is a symbolic link); output_commit_xdmf
 * renames it into place once the HDF5 output is committed, output_abort_xdmf removes it, so
 * a failed run leaves any earlier sidecar as it was. */
int output_write_xdmf(const char *h5_path, hid_t f, const Geometry *g, NsError *err);
int output_commit_xdmf(const char *h5_path, NsError *err);
void output_abort_xdmf(const char *h5_path);
