/* `nervesim run` and `nervesim info`. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "cli.h"
#include "nervesim/common.h"
#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/output.h"
#include "nervesim/timers.h"
#include "sim.h"

static void run_help(FILE *f) {
  fprintf(f, "usage: nervesim run SCENE.ini [--set section.key=value]... [-o OUT.h5]\n"
             "                    [--threads N] [--quiet] [--profile] [--force]\n\n"
             "  --set s.k=v   override any scene key (repeatable)\n"
             "  -o OUT.h5     output file (default: <scene.name>.h5); written as OUT.h5.tmp and\n"
             "                renamed when complete; an existing file is kept unless --force\n"
             "  --threads N   OpenMP threads (default: OMP_NUM_THREADS or all cores)\n"
             "  --quiet       no scene echo, no progress line\n"
             "  --profile     per-module time table at the end\n");
}

static int parse_threads(const char *v, int *out) {
  char *end;
  long n = strtol(v, &end, 10);
  if (*end || n < 1 || n > 1024) {
    fprintf(stderr, "nervesim: --threads '%s': expected an integer in [1, 1024]\n", v);
    return -1;
  }
  *out = (int)n;
  return 0;
}

static void set_threads(int n) {
#ifdef _OPENMP
  if (n > 0) omp_set_num_threads(n);
#else
  (void)n;
#endif
}

static int max_threads(void) {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

int cmd_run(int argc, char **argv) {
  SceneArgs a = {0};
  const char *out = NULL;
  int quiet = 0, profile = 0, force = 0, threads = 0;
  for (int i = 1; i < argc; i++) {
    int r = cli_take_set(&a, argc, argv, &i);
    if (r < 0) return NS_EXIT_USAGE;
    if (r) continue;
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) return run_help(stdout), 0;
    else if (!strcmp(argv[i], "-o") && i + 1 < argc) out = argv[++i];
    else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
      if (parse_threads(argv[++i], &threads)) return NS_EXIT_USAGE;
    } else if (!strcmp(argv[i], "--quiet")) quiet = 1;
    else if (!strcmp(argv[i], "--profile")) profile = 1;
    else if (!strcmp(argv[i], "--force")) force = 1;
    else if (argv[i][0] != '-' && !a.scene_path) a.scene_path = argv[i];
    else {
      fprintf(stderr, "nervesim run: unexpected argument '%s'\n", argv[i]);
      run_help(stderr);
      return NS_EXIT_USAGE;
    }
  }
  if (!a.scene_path) {
    run_help(stderr);
    return NS_EXIT_USAGE;
  }
  double t0 = ns_wtime();
  Scene s;
  int rc = cli_load_scene(&a, &s);
  if (rc) return rc;
  set_threads(threads);
  char default_out[NS_STR_MAX + 8];
  if (!out) {
    snprintf(default_out, sizeof default_out, "%s.h5", s.scene.name);
    out = default_out;
  }
  if (!quiet) {
    printf("# nervesim %s, %d thread(s), output %s\n# resolved scene:\n", NS_VERSION,
           max_threads(), out);
    scene_print(stdout, &s);
    printf("\n");
    fflush(stdout);
  }
  NsError err = {{0}};
  NsTimers timers = {0};
  Geometry g;
  int tg = ns_timer_id(&timers, "geometry");
  ns_timer_start(&timers, tg);
  if ((rc = geometry_create(&g, &s, &err))) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    return cli_exit_code(rc);
  }
  ns_timer_stop(&timers, tg);
  if ((rc = sim_check(&s, &g, &err))) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    geometry_destroy(&g);
    return cli_exit_code(rc);
  }
  if (!quiet) sim_describe(stdout, &s, &g);
  NsH5 h;
  if (io_create(&h, out, force, &err)) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    geometry_destroy(&g);
    return NS_EXIT_IO;
  }
  NsSummary sum;
  summary_init(&sum, g.bundle.nfibre);
  output_geometry_summary(&sum, &g);
  SimOptions so = {.quiet = quiet, .timers = &timers};
  rc = sim_run(&s, &g, h.file, &sum, &so, &err);
  int to = ns_timer_id(&timers, "output");
  ns_timer_start(&timers, to);
  if (!rc && (output_write_scene(h.file, &s) || output_write_geometry(h.file, &g) ||
              output_write_summary(h.file, &sum))) {
    snprintf(err.msg, sizeof err.msg, "%.900s: writing the output failed (disk full?)", h.tmp);
    rc = NS_ERR_IO;
  }
  if (!rc && s.output.xdmf && output_write_xdmf(out, h.file, &g, &err)) rc = NS_ERR_IO;
  if (!rc && io_commit(&h, &err)) rc = NS_ERR_IO;
  if (rc) io_abort(&h);
  ns_timer_stop(&timers, to);
  summary_free(&sum);
  geometry_destroy(&g);
  if (rc) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    return cli_exit_code(rc);
  }
  if (!quiet) printf("wrote %s\n", out);
  if (profile) ns_timers_print(stdout, &timers, ns_wtime() - t0);
  return 0;
}

/* ---- info ----------------------------------------------------------------------------- */

static void info_help(FILE *f) {
  fprintf(f, "usage: nervesim info SCENE.ini [--set section.key=value]... [--json]\n\n"
             "Prints the resolved scene, the grid, the memory estimate, membrane patches and\n"
             "area per fibre. --json prints one JSON object instead.\n");
}

static void axis_range(const double *h, int n, double *lo, double *hi) {
  *lo = *hi = h[0];
  for (int i = 1; i < n; i++) {
    if (h[i] < *lo) *lo = h[i];
    if (h[i] > *hi) *hi = h[i];
  }
}

static void json_string(FILE *f, const char *s) {
  fputc('"', f);
  for (; *s; s++) {
    if (*s == '"' || *s == '\\') fprintf(f, "\\%c", *s);
    else if ((unsigned char)*s < 0x20) fprintf(f, "\\u%04x", *s);
    else fputc(*s, f);
  }
  fputc('"', f);
}

static void info_json(const Scene *s, const Geometry *g, double bytes) {
  const Grid *gr = &g->grid;
  NsSummary sum;
  summary_init(&sum, g->bundle.nfibre);
  output_geometry_summary(&sum, g);
  double lo, hi[3], l2;
  axis_range(gr->hx, gr->nx, &lo, &hi[0]);
  axis_range(gr->hy, gr->ny, &l2, &hi[1]);
  axis_range(gr->hz, gr->nz, &l2, &hi[2]);
  printf("{\"scene\": {");
  size_t n;
  const NsKey *k = scene_keys(&n);
  char val[NS_ERR_MAX * 2];
  for (size_t i = 0; i < n; i++) {
    scene_value_text(s, &k[i], val, sizeof val);
    printf("%s\"%s.%s\": ", i ? ", " : "", k[i].section, k[i].key);
    json_string(stdout, val);
  }
  printf("},\n \"grid\": {\"nx\": %d, \"ny\": %d, \"nz\": %d, \"hx_nm\": %.6g, \"hy_nm\": %.6g, "
         "\"hz_nm\": %.6g, \"uniform\": %s},\n",
         gr->nx, gr->ny, gr->nz, hi[0] * 1e9, hi[1] * 1e9, hi[2] * 1e9,
         gr->uniform ? "true" : "false");
  printf(" \"cells\": %td, \"nodes\": %td, \"patches\": %td, \"memory_estimate_bytes\": %.0f,\n",
         gr->ncell, gr->nnode, g->patches.n, bytes);
  printf(" \"fibres\": [");
  for (int f = 0; f < g->bundle.nfibre; f++) {
    printf("%s\n  {\"id\": %d, \"diameter_um\": %.9g, \"centre_um\": [%.9g, %.9g], "
           "\"membrane_area_um2\": %.9g, \"exact_area_um2\": %.9g, \"patches\": %.0f, "
           "\"myelinated_fraction\": %.6g}",
           f ? "," : "", f + 1, summary_col(&sum, "diameter_um")[f],
           summary_col(&sum, "centre_x_um")[f], summary_col(&sum, "centre_y_um")[f],
           summary_col(&sum, "membrane_area_um2")[f], summary_col(&sum, "exact_area_um2")[f],
           summary_col(&sum, "patches")[f], summary_col(&sum, "myelinated_fraction")[f]);
  }
  printf("\n ]}\n");
  summary_free(&sum);
}

static void info_text(const Scene *s, const Geometry *g, double bytes) {
  const Grid *gr = &g->grid;
  printf("# resolved scene\n");
  scene_print(stdout, s);
  double lo[3], hi[3];
  axis_range(gr->hx, gr->nx, &lo[0], &hi[0]);
  axis_range(gr->hy, gr->ny, &lo[1], &hi[1]);
  axis_range(gr->hz, gr->nz, &lo[2], &hi[2]);
  printf("\n# grid\n%d x %d x %d cells (%td cells, %td nodes), %s\n", gr->nx, gr->ny, gr->nz,
         gr->ncell, gr->nnode, gr->uniform ? "uniform" : "graded");
  const char *ax = "xyz";
  for (int a = 0; a < 3; a++)
    printf("h%c = %.4g nm%s", ax[a], hi[a] * 1e9, a < 2 ? ", " : "\n");
  for (int a = 0; a < 3 && !gr->uniform; a++)
    printf("h%c range %.4g .. %.4g nm\n", ax[a], lo[a] * 1e9, hi[a] * 1e9);
  printf("box %.4g x %.4g x %.4g um\nmemory estimate %.1f MiB\n", g->bundle.box_x * 1e6,
         g->bundle.box_y * 1e6, g->bundle.length * 1e6, bytes / 1048576.0);
  printf("\n# membrane patches: %td\n", g->patches.n);
  NsSummary sum;
  summary_init(&sum, g->bundle.nfibre);
  output_geometry_summary(&sum, g);
  printf("%5s %10s %18s %9s %14s %14s %8s %10s\n", "fibre", "diam_um", "centre_um", "patches",
         "area_um2", "exact_um2", "err_%", "myelin_fr");
  for (int f = 0; f < g->bundle.nfibre; f++) {
    double a = summary_col(&sum, "membrane_area_um2")[f], e = summary_col(&sum, "exact_area_um2")[f];
    printf("%5d %10.4g %8.4g,%9.4g %9.0f %14.6g %14.6g %8.4f %10.4f\n", f + 1,
           summary_col(&sum, "diameter_um")[f], summary_col(&sum, "centre_x_um")[f],
           summary_col(&sum, "centre_y_um")[f], summary_col(&sum, "patches")[f], a, e,
           100 * (a - e) / e, summary_col(&sum, "myelinated_fraction")[f]);
  }
  summary_free(&sum);
  printf("\n");
  sim_describe(stdout, s, g);
}

int cmd_info(int argc, char **argv) {
  SceneArgs a = {0};
  int json = 0;
  for (int i = 1; i < argc; i++) {
    int r = cli_take_set(&a, argc, argv, &i);
    if (r < 0) return NS_EXIT_USAGE;
    if (r) continue;
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) return info_help(stdout), 0;
    else if (!strcmp(argv[i], "--json")) json = 1;
    else if (argv[i][0] != '-' && !a.scene_path) a.scene_path = argv[i];
    else {
      fprintf(stderr, "nervesim info: unexpected argument '%s'\n", argv[i]);
      info_help(stderr);
      return NS_EXIT_USAGE;
    }
  }
  if (!a.scene_path) return info_help(stderr), NS_EXIT_USAGE;
  Scene s;
  int rc = cli_load_scene(&a, &s);
  if (rc) return rc;
  NsError err = {{0}};
  Geometry g;
  if ((rc = geometry_create(&g, &s, &err))) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    return cli_exit_code(rc);
  }
  double bytes = geometry_memory_estimate(&s, g.grid.nx, g.grid.ny, g.grid.nz, g.bundle.nfibre);
  if (json) info_json(&s, &g, bytes);
  else info_text(&s, &g, bytes);
  geometry_destroy(&g);
  return 0;
}
