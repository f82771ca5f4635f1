/* Structured rectilinear grid: creation from per-axis node coordinates. */
#include "nervesim/grid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/common.h"

static double *axis_copy(const double *src, int n) {
  double *a = ns_alloc_double(n);
  if (a) memcpy(a, src, (size_t)n * sizeof(double));
  return a;
}

static double *axis_widths(const double *nodes, int ncell) {
  double *h = ns_alloc_double(ncell);
  if (!h) return NULL;
  for (int i = 0; i < ncell; i++) h[i] = nodes[i + 1] - nodes[i];
  return h;
}

static int axis_is_uniform(const double *h, int n) {
  for (int i = 1; i < n; i++)
    if (fabs(h[i] - h[0]) > 1e-9 * h[0]) return 0;
  return 1;
}

int grid_create(Grid *g, int nx, const double *xn, int ny, const double *yn, int nz,
                const double *zn) {
  memset(g, 0, sizeof *g);
  if (nx < 1 || ny < 1 || nz < 1) return NS_ERR_INPUT;
  for (int i = 0; i < nx; i++)
    if (!(xn[i + 1] > xn[i])) return NS_ERR_INPUT;
  for (int i = 0; i < ny; i++)
    if (!(yn[i + 1] > yn[i])) return NS_ERR_INPUT;
  for (int i = 0; i < nz; i++)
    if (!(zn[i + 1] > zn[i])) return NS_ERR_INPUT;
  g->nx = nx;
  g->ny = ny;
  g->nz = nz;
  g->ncell = (ptrdiff_t)nx * ny * nz;
  g->nnode = (ptrdiff_t)(nx + 1) * (ny + 1) * (nz + 1);
  g->xn = axis_copy(xn, nx + 1);
  g->yn = axis_copy(yn, ny + 1);
  g->zn = axis_copy(zn, nz + 1);
  if (!g->xn || !g->yn || !g->zn) {
    grid_destroy(g);
    return NS_ERR_MEMORY;
  }
  g->hx = axis_widths(g->xn, nx);
  g->hy = axis_widths(g->yn, ny);
  g->hz = axis_widths(g->zn, nz);
  if (!g->hx || !g->hy || !g->hz) {
    grid_destroy(g);
    return NS_ERR_MEMORY;
  }
  g->uniform = axis_is_uniform(g->hx, nx) && axis_is_uniform(g->hy, ny) &&
               axis_is_uniform(g->hz, nz);
  return NS_OK;
}

static double *uniform_nodes(int n, double L) {
  double *a = malloc((size_t)(n + 1) * sizeof(double));
  if (a)
    for (int i = 0; i <= n; i++) a[i] = L * (double)i / n;
  return a;
}

int grid_create_uniform(Grid *g, int nx, double Lx, int ny, double Ly, int nz, double Lz) {
  memset(g, 0, sizeof *g);
  if (nx < 1 || ny < 1 || nz < 1 || !(Lx > 0) || !(Ly > 0) || !(Lz > 0)) return NS_ERR_INPUT;
  double *x = uniform_nodes(nx, Lx), *y = uniform_nodes(ny, Ly), *z = uniform_nodes(nz, Lz);
  int rc = (x && y && z) ? grid_create(g, nx, x, ny, y, nz, z) : NS_ERR_MEMORY;
  free(x);
  free(y);
  free(z);
  return rc;
}

void grid_destroy(Grid *g) {
  ns_free(g->xn);
  ns_free(g->yn);
  ns_free(g->zn);
  ns_free(g->hx);
  ns_free(g->hy);
  ns_free(g->hz);
  memset(g, 0, sizeof *g);
}

void grid_cell_ijk(const Grid *g, ptrdiff_t c, int *i, int *j, int *k) {
  *i = (int)(c % g->nx);
  *j = (int)((c / g->nx) % g->ny);
  *k = (int)(c / ((ptrdiff_t)g->nx * g->ny));
}
