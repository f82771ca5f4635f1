/* Geometry: exact arcs, patch areas against 2 pi r L, tags, numbering, presets, bad geometry. */
#include "ns_test.h"
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <string.h>

#include "nervesim/geometry.h"

static void scene_from(Scene *s, const char *text) {
  NsError e = {{0}};
  scene_defaults(s);
  if (scene_load_string(s, text, &e) || scene_validate(s, &e)) fail_msg("%s", e.msg);
}

static void test_arc_in_rect_closed_forms(void **st) {
  (void)st;
  double sx, sy, r = 0.3;
  /* Whole circle inside: 2 pi r, zero net normal. */
  assert_close(geometry_arc_in_rect(0, 0, r, -1, 1, -1, 1, &sx, &sy), 2 * M_PI * r, 1e-15);
  assert_true(fabs(sx) < 1e-15 && fabs(sy) < 1e-15);
  /* Quadrant with the corner at the centre: pi r / 2, normal integral (r, r). */
  assert_close(geometry_arc_in_rect(0, 0, r, 0, 1, 0, 1, &sx, &sy), M_PI * r / 2, 1e-15);
  assert_close(sx, r, 1e-15);
  assert_close(sy, r, 1e-15);
  /* Strip |x| < r/2 through the centre: arcs where |cos| < 1/2, i.e. 2 * (pi/3) r. */
  assert_close(geometry_arc_in_rect(0, 0, r, -r / 2, r / 2, -1, 1, &sx, &sy),
                      2 * M_PI / 3 * r, 1e-14);
  /* Disjoint rectangle: nothing. */
  assert_true(geometry_arc_in_rect(0, 0, r, 0.5, 1, 0.5, 1, &sx, &sy) == 0);
  /* Tiling: the arcs over a grid of tiles sum to the circumference. */
  double sum = 0;
  for (int i = 0; i < 7; i++)
    for (int j = 0; j < 7; j++)
      sum += geometry_arc_in_rect(0.013, -0.021, r, -0.35 + 0.1 * i, -0.25 + 0.1 * i,
                                  -0.35 + 0.1 * j, -0.25 + 0.1 * j, NULL, NULL);
  assert_close(sum, 2 * M_PI * r, 1e-13);
}

static void test_patch_areas_and_refinement(void **st) {
  (void)st;
  /* Patch areas sum to the exact lateral area; the issue asks for 0.5 % at 10 cells per
   * diameter: our arcs are exact, so the bound is round-off at every resolution. The ICM
   * volume (staircase of cell centres) is first order in h; check it converges. */
  int cpd[3] = {10, 20, 40};
  double vol_err[3];
  for (int r = 0; r < 3; r++) {
    Scene s;
    char text[200];
    snprintf(text, sizeof text, "[grid]\ncells_per_diameter = %d\nhz_um = 1\n", cpd[r]);
    scene_from(&s, text);
    Geometry g;
    NsError e;
    if (geometry_create(&g, &s, &e)) fail_msg("%s", e.msg);
    const Patches *p = &g.patches;
    for (int f = 0; f < g.bundle.nfibre; f++) {
      double a = 0, nsx = 0, nsy = 0;
      for (ptrdiff_t i = p->slice_start[f * g.grid.nz]; i < p->slice_start[(f + 1) * g.grid.nz]; i++) {
        assert_int_equal(p->fibre[i], f);
        assert_true(p->area[i] > 0);
        assert_close(hypot(p->nx[i], p->ny[i]), 1.0, 1e-12);
        a += p->area[i];
        nsx += p->area[i] * p->nx[i];
        nsy += p->area[i] * p->ny[i];
      }
      double exact = geometry_exact_area(&g.bundle, f);
      assert_true(fabs(a - exact) / exact < 1e-12);
      /* A closed surface: the area-weighted normals cancel (relative to the chord ~ h). */
      assert_true(hypot(nsx, nsy) < 1e-12 * exact);
    }
    double icm = 0, exact_v = 0;
    for (ptrdiff_t c = 0; c < g.grid.ncell; c++) {
      int i, j, k;
      grid_cell_ijk(&g.grid, c, &i, &j, &k);
      if (g.region[c] == NS_REGION_ICM) icm += g.grid.hx[i] * g.grid.hy[j] * g.grid.hz[k];
    }
    for (int f = 0; f < g.bundle.nfibre; f++)
      exact_v += M_PI * g.bundle.r_mid[f] * g.bundle.r_mid[f] * g.bundle.length;
    vol_err[r] = fabs(icm - exact_v) / exact_v;
    geometry_destroy(&g);
  }
  printf("ICM staircase volume error at 10/20/40 cells per diameter: %.3e %.3e %.3e\n",
         vol_err[0], vol_err[1], vol_err[2]);
  assert_true(vol_err[0] < 0.05);
  assert_true(vol_err[2] < vol_err[0]);
}

static void test_patches_sorted_and_sliced(void **st) {
  (void)st;
  Scene s;
  scene_from(&s, "[bundle]\nfibre_type = myelinated\n");
  Geometry g;
  NsError e;
  if (geometry_create(&g, &s, &e)) fail_msg("%s", e.msg);
  const Patches *p = &g.patches;
  int nz = g.grid.nz;
  for (int f = 0; f < g.bundle.nfibre; f++)
    for (int k = 0; k < nz; k++)
      for (ptrdiff_t i = p->slice_start[f * nz + k]; i < p->slice_start[f * nz + k + 1]; i++) {
        assert_int_equal(p->fibre[i], f);
        assert_int_equal(p->k[i], k);
        int ci, cj, ck;
        grid_cell_ijk(&g.grid, p->cell[i], &ci, &cj, &ck);
        assert_int_equal(ck, k);
        if (i > p->slice_start[f * nz + k]) assert_true(p->cell[i] > p->cell[i - 1]);
      }
  assert_int_equal(p->slice_start[g.bundle.nfibre * nz], p->n);
  /* Default hz = 0.25 um puts node ends on slice boundaries: myelinated fraction exact. */
  double a = 0, a_my = 0;
  for (ptrdiff_t i = 0; i < p->n; i++) {
    a += p->area[i];
    a_my += p->area[i] * !p->is_node[i];
    if (!p->is_node[i]) assert_int_equal(g.region[p->cell[i]], NS_REGION_MYELIN);
  }
  assert_close(a_my / a, geometry_exact_myelinated_fraction(&g.bundle), 1e-12);
  assert_close(geometry_exact_myelinated_fraction(&g.bundle), 0.9, 1e-12);
  geometry_destroy(&g);
}

static void test_layout_numbering_and_big(void **st) {
  (void)st;
  Scene s;
  scene_from(&s, "");
  Bundle b, bb;
  NsError e;
  assert_int_equal(bundle_create(&b, &s, &e), 0);
  assert_int_equal(b.nfibre, 4);
  /* #3 (index 2) is diagonal to #1 and touches #2 and #4. */
  double pitch = 0.77e-6;
  assert_close(hypot(b.cx[2] - b.cx[0], b.cy[2] - b.cy[0]), sqrt(2) * pitch, 1e-15);
  assert_close(hypot(b.cx[2] - b.cx[1], b.cy[2] - b.cy[1]), pitch, 1e-15);
  assert_close(hypot(b.cx[2] - b.cx[3], b.cy[2] - b.cy[3]), pitch, 1e-15);
  assert_close(b.box_x, 2 * 0.35e-6 + 2 * 0.7e-6 + 0.07e-6, 1e-15);
  scene_from(&s, "[bundle]\nsize = big\n");
  assert_int_equal(bundle_create(&bb, &s, &e), 0);
  for (int f = 0; f < 4; f++) {
    assert_close(bb.cx[f], 2 * b.cx[f], 1e-15);
    assert_close(bb.diameter[f], 2 * b.diameter[f], 1e-15);
  }
  assert_close(bb.length, 2 * b.length, 1e-15);
  assert_close(bb.membrane_thickness, b.membrane_thickness, 0);
  bundle_destroy(&b);
  bundle_destroy(&bb);
}

static void expect_geometry_error(const char *text, const char *needle) {
  Scene s;
  scene_from(&s, text);
  Geometry g;
  NsError e = {{0}};
  int rc = geometry_create(&g, &s, &e);
  if (rc == 0) {
    geometry_destroy(&g);
    fail_msg("accepted: %s", text);
  }
  if (!strstr(e.msg, needle)) fail_msg("message '%s' lacks '%s'", e.msg, needle);
}

static void test_bad_geometry(void **st) {
  (void)st;
  expect_geometry_error("[bundle]\nlayout = list\ncentres_um = 1, 1, 1.5, 1\ndiameters_um = 0.7\n",
                        "overlap");
  expect_geometry_error("[bundle]\nlayout = list\ncentres_um = 0.2, 1\ndiameters_um = 0.7\n",
                        "outside");
  expect_geometry_error("[grid]\ncells_per_diameter = 5\n", "at least 6");
  expect_geometry_error("[bundle]\nmembrane_thickness_nm = 400\n", "thinner");
  expect_geometry_error("[bundle]\nfibre_type = myelinated\nnode_length_um = 12\n", "shorter");
  expect_geometry_error("[grid]\ncells_per_diameter = 4000\nhz_um = 0.001\n", "max_memory_GiB");
  expect_geometry_error("[grid]\nz_edges_um = 0, 5, 10\n", "bundle length");
}

static void test_graded_grid(void **st) {
  (void)st;
  /* A graded x axis with a 3 nm layer still gives exact patch areas. */
  Scene s;
  char text[1200] = "[bundle]\nlayout = list\ncentres_um = 0.7, 0.7\ndiameters_um = 0.7\n"
                    "[grid]\nhz_um = 1\nx_edges_um = 0";
  double x = 0;
  const double h[] = {0.07, 0.07, 0.07, 0.07, 0.07, 0.047, 0.003, 0.05, 0.07, 0.07, 0.07, 0.07,
                      0.07, 0.07, 0.07, 0.07, 0.07, 0.07, 0.07, 0.07, 0.063};
  for (size_t i = 0; i < sizeof h / sizeof h[0]; i++) {
    x += h[i];
    snprintf(text + strlen(text), sizeof text - strlen(text), ",\n  %.6g", x);
  }
  snprintf(text + strlen(text), sizeof text - strlen(text), "\n");
  scene_from(&s, text);
  Geometry g;
  NsError e;
  if (geometry_create(&g, &s, &e)) fail_msg("%s", e.msg);
  assert_false(g.grid.uniform);
  double a = 0;
  for (ptrdiff_t i = 0; i < g.patches.n; i++) a += g.patches.area[i];
  assert_close(a / geometry_exact_area(&g.bundle, 0), 1.0, 1e-12);
  geometry_destroy(&g);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_arc_in_rect_closed_forms),
      cmocka_unit_test(test_patch_areas_and_refinement),
      cmocka_unit_test(test_patches_sorted_and_sliced),
      cmocka_unit_test(test_layout_numbering_and_big),
      cmocka_unit_test(test_bad_geometry),
      cmocka_unit_test(test_graded_grid),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
