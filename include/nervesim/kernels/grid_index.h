/* nervesim kernel interface: the structured grid's index helpers (x fastest, then y, then z),
 * pure inline functions shared by the kernels and include/nervesim/grid.h. */
#pragma once

#include <stddef.h>

/* The one index helper: x fastest, then y, then z. */
static inline ptrdiff_t grid_cell_index(int nx, int ny, int i, int j, int k) {
  return (ptrdiff_t)i + (ptrdiff_t)nx * ((ptrdiff_t)j + (ptrdiff_t)ny * k);
}
static inline ptrdiff_t grid_node_index(int nx, int ny, int i, int j, int k) {
  return grid_cell_index(nx + 1, ny + 1, i, j, k);
}
