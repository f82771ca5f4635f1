/* `nervesim report`: the summary table or a probe's time series from an output file. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "nervesim/io.h"

static void report_help(FILE *f) {
  fprintf(f, "usage: nervesim report [-c|--csv] OUT.h5\n"
             "       nervesim report [-c|--csv] -t|--trace NAME OUT.h5\n\n"
             "Without --trace: the per-fibre summary. With --trace: the probe's time series\n"
             "(time_ms first, then every quantity recorded at that probe).\n");
}

static void print_value(double v, int csv) {
  if (csv) printf("%.10g", v);
  else printf(" %14.6g", v);
}

static int split_columns(char *cols, char **names, int max) {
  int n = 0;
  for (char *tok = strtok(cols, ","); tok && n < max; tok = strtok(NULL, ",")) names[n++] = tok;
  return n;
}

static int report_summary(hid_t f, const char *path, int csv) {
  char cols[8192], scene[NS_STR_MAX];
  if (io_read_attr_str(f, "/summary", "columns", cols, sizeof cols, NULL)) {
    fprintf(stderr, "nervesim report: %s has no /summary (incomplete run?)\n", path);
    return NS_EXIT_IO;
  }
  io_read_attr_str(f, "/scene", "scene.name", scene, sizeof scene, NULL);
  char *names[128];
  double *data[128];
  size_t rows = 0;
  int n = split_columns(cols, names, 128);
  for (int c = 0; c < n; c++) {
    char p[256];
    size_t len;
    snprintf(p, sizeof p, "/summary/%s", names[c]);
    if (io_read_f64(f, p, &data[c], &len, NULL)) {
      fprintf(stderr, "nervesim report: %s: cannot read %s\n", path, p);
      for (int d = 0; d < c; d++) free(data[d]);
      return NS_EXIT_IO;
    }
    rows = len;
  }
  if (csv) {
    printf("scene");
    for (int c = 0; c < n; c++) printf(",%s", names[c]);
    printf("\n");
    for (size_t r = 0; r < rows; r++) {
      printf("%s", scene);
      for (int c = 0; c < n; c++) printf(","), print_value(data[c][r], 1);
      printf("\n");
    }
  } else { /* transposed: one line per column, one field per fibre, fits any terminal */
    printf("%-22s", scene);
    for (size_t r = 0; r < rows; r++) printf(" %12s%zu", "row ", r + 1);
    printf("\n");
    for (int c = 0; c < n; c++) {
      printf("%-22s", names[c]);
      for (size_t r = 0; r < rows; r++) printf(" %13.6g", data[c][r]);
      printf("\n");
    }
  }
  for (int c = 0; c < n; c++) free(data[c]);
  return 0;
}

static int report_trace(hid_t f, const char *path, const char *name, int csv) {
  char group[512];
  snprintf(group, sizeof group, "/probes/%s", name);
  char **ds = NULL;
  int nd = 0;
  if (!strchr(name, '/') && io_list(f, group, &ds, &nd, NULL) == NS_OK && nd > 0) {
    double *data[128];
    const char *col[128];
    size_t len[128], rows = 0;
    int n = 0;
    for (int d = 0; d < nd && n < 128; d++) {
      char p[1024];
      snprintf(p, sizeof p, "%s/%s", group, ds[d]);
      if (io_read_f64(f, p, &data[n], &len[n], NULL)) continue;
      col[n] = ds[d];
      if (len[n] > rows) rows = len[n];
      n++;
    }
    /* the documented order (docs/usage.md "Output (HDF5)"): time, the electrical columns,
     * the mechanical ones; anything else after them in name order */
    static const char *const DOC[] = {"time_ms", "V_mV", "m", "h", "n", "theta_mV", "E_Na_mV",
                                      "E_K_mV", "ux_nm", "uz_nm", "Etot", "PE", "areal_strain"};
    int order[128], k = 0, used[128] = {0};
    for (size_t q = 0; q < sizeof DOC / sizeof *DOC; q++)
      for (int c = 0; c < n; c++)
        if (!used[c] && !strcmp(col[c], DOC[q])) order[k++] = c, used[c] = 1;
    for (int c = 0; c < n; c++)
      if (!used[c]) order[k++] = c;
    for (int c = 0; c < n; c++) {
      if (csv) printf("%s%s", c ? "," : "", col[order[c]]);
      else printf(" %14.14s", col[order[c]]);
    }
    printf("\n");
    for (size_t r = 0; r < rows; r++) {
      for (int c = 0; c < n; c++) {
        if (csv && c) printf(",");
        int o = order[c];
        print_value(r < len[o] ? data[o][r] : 0.0 / 0.0, csv);
      }
      printf("\n");
    }
    for (int c = 0; c < n; c++) free(data[c]);
    io_free_list(ds, nd);
    return 0;
  }
  io_free_list(ds, nd);
  char **probes = NULL;
  int np = 0;
  io_list(f, "/probes", &probes, &np, NULL);
  fprintf(stderr, "nervesim report: %s has no probe '%s'; probes:", path, name);
  for (int i = 0; i < np; i++) fprintf(stderr, " %s", probes[i]);
  fprintf(stderr, "%s\n", np ? "" : " (none)");
  io_free_list(probes, np);
  return NS_EXIT_INPUT;
}

int cmd_report_parse(int argc, char **argv, ReportArgs *c) {
  static const struct option lo[] = {{"csv", no_argument, NULL, 'c'},
                                     {"trace", required_argument, NULL, 't'},
                                     {"help", no_argument, NULL, 'h'}, {NULL, 0, NULL, 0}};
  memset(c, 0, sizeof *c);
  cli_opt_begin();
  int o;
  while ((o = cli_getopt(argc, argv, "ct:h", lo)) != -1) {
    if (o == 1 && cli_operand("report", &c->path, optarg, "the output file")) return NS_EXIT_USAGE;
    else if (o == 'c') c->csv = 1;
    else if (o == 't') c->trace = optarg;
    else if (o == 'h') return report_help(stdout), NS_EXIT_OK;
    else if (o == '?') return NS_EXIT_USAGE;
  }
  for (; optind < argc; optind++)
    if (cli_operand("report", &c->path, argv[optind], "the output file")) return NS_EXIT_USAGE;
  if (!c->path) return report_help(stderr), NS_EXIT_USAGE;
  return CLI_GO;
}

int cmd_report(const ReportArgs *c) {
  const char *path = c->path, *trace = c->trace;
  const int csv = c->csv;
  NsError err = {{0}};
  hid_t f = io_open_read(path, &err);
  if (f < 0) {
    fprintf(stderr, "nervesim report: %s\n", err.msg);
    return NS_EXIT_IO;
  }
  int rc = trace ? report_trace(f, path, trace, csv) : report_summary(f, path, csv);
  H5Fclose(f);
  return rc;
}
