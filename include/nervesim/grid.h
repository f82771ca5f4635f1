/* nervesim grid: one structured rectilinear hex grid over the bundle's bounding box.
 * Cells hold stress/state and tags, nodes hold displacement. Lengths are in metres. */
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "nervesim/kernels/grid_index.h"

typedef struct {
  int nx, ny, nz;          /* cells per axis */
  ptrdiff_t ncell, nnode;  /* nx*ny*nz and (nx+1)*(ny+1)*(nz+1) */
  double *xn, *yn, *zn;    /* node coordinates, lengths nx+1, ny+1, nz+1 (m) */
  double *hx, *hy, *hz;    /* cell widths, lengths nx, ny, nz (m) */
  int uniform;             /* 1 when every axis has constant spacing */
} Grid;

/* Build a grid from node coordinates per axis (copied). Returns 0 on success. */
int grid_create(Grid *g, int nx, const double *xn, int ny, const double *yn, int nz,
                const double *zn);
/* Uniform grid of n cells per axis over [0, L]. */
int grid_create_uniform(Grid *g, int nx, double Lx, int ny, double Ly, int nz, double Lz);
void grid_destroy(Grid *g);
/* Inverse of grid_cell_index. */
void grid_cell_ijk(const Grid *g, ptrdiff_t c, int *i, int *j, int *k);
