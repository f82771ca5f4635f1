/* Shared CLI helpers: --set handling and scene loading with one error path. */
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/common.h"

int cli_take_set(SceneArgs *a, int argc, char **argv, int *i) {
  const char *v = NULL;
  if (!strcmp(argv[*i], "--set")) {
    if (*i + 1 >= argc) {
      fprintf(stderr, "nervesim: --set needs section.key=value\n");
      return -1;
    }
    v = argv[++*i];
  } else if (!strncmp(argv[*i], "--set=", 6)) {
    v = argv[*i] + 6;
  } else {
    return 0;
  }
  if (a->nsets == NS_MAX_SETS) {
    fprintf(stderr, "nervesim: more than %d --set options\n", NS_MAX_SETS);
    return -1;
  }
  a->sets[a->nsets++] = v;
  return 1;
}

int cli_parse_int(const char *opt, const char *v, int lo, int hi, int *out) {
  char *end;
  errno = 0;
  long n = strtol(v, &end, 10);
  if (!*v || *end || errno || n < lo || n > hi) {
    fprintf(stderr, "nervesim: %s '%s': expected an integer in [%d, %d]\n", opt, v, lo, hi);
    return -1;
  }
  *out = (int)n;
  return 0;
}

int cli_parse_ms(const char *opt, const char *v, double *out) {
  char *end;
  double x = strtod(v, &end);
  if (!*v || *end || !(x > 0) || !isfinite(x)) {
    fprintf(stderr, "nervesim: %s '%s': expected a time > 0 (ms)\n", opt, v);
    return -1;
  }
  *out = x;
  return 0;
}

int cli_load_scene(const SceneArgs *a, Scene *s) {
  NsError err = {{0}};
  scene_defaults(s);
  if (scene_load_file(s, a->scene_path, &err)) goto bad;
  for (int i = 0; i < a->nsets; i++)
    if (scene_set(s, a->sets[i], &err)) goto bad;
  if (scene_validate(s, &err)) goto bad;
  return 0;
bad:
  fprintf(stderr, "nervesim: %s\n", err.msg);
  return NS_EXIT_INPUT;
}

int cli_exit_code(int status) {
  switch (status) {
  case NS_OK: return NS_EXIT_OK;
  case NS_ERR_INPUT: return NS_EXIT_INPUT;
  case NS_ERR_IO: return NS_EXIT_IO;
  case NS_ERR_NUMERIC: return NS_EXIT_NUMERIC;
  case NS_ERR_MEMORY: return NS_EXIT_MEMORY;
  case NS_INTERRUPTED: return 128 + 2; /* as SIGINT; cmd_run reports the actual signal */
  default: return NS_EXIT_IO;
  }
}

/* ---- parse, then dispatch ------------------------------------------------------------ */
static void usage(FILE *f) {
  fprintf(f,
          "nervesim %s: coupled electro-mechanical simulation of nerve bundles under injury\n\n"
          "usage: nervesim COMMAND [options]\n\n"
          "commands:\n"
          "  run SCENE.ini     simulate a scene and write an HDF5 output file\n"
          "  info SCENE.ini    print the resolved scene, grid, memory and patch report\n"
          "  report OUT.h5     print the summary table or a probe's time series\n"
          "  sweep SWEEP.ini   run a grid of scenes (overrides over a base scene)\n"
          "  keys              print the scene key reference (Markdown)\n\n"
          "nervesim COMMAND --help shows each command's options; --version prints the version.\n",
          NS_VERSION);
}

int cli_parse(int argc, char **argv, CliArgs *c) {
  memset(c, 0, sizeof *c);
  if (argc < 2) {
    usage(stderr);
    return NS_EXIT_USAGE;
  }
  const char *cmd = argv[1];
  if (!strcmp(cmd, "--help") || !strcmp(cmd, "-h") || !strcmp(cmd, "help")) {
    usage(stdout);
    return NS_EXIT_OK;
  }
  if (!strcmp(cmd, "--version")) {
    printf("nervesim %s\n", NS_VERSION);
    return NS_EXIT_OK;
  }
  if (!strcmp(cmd, "run")) return c->cmd = CLI_RUN, cmd_run_parse(argc - 1, argv + 1, &c->u.run);
  if (!strcmp(cmd, "info")) return c->cmd = CLI_INFO, cmd_info_parse(argc - 1, argv + 1, &c->u.info);
  if (!strcmp(cmd, "report"))
    return c->cmd = CLI_REPORT, cmd_report_parse(argc - 1, argv + 1, &c->u.report);
  if (!strcmp(cmd, "sweep"))
    return c->cmd = CLI_SWEEP, cmd_sweep_parse(argc - 1, argv + 1, &c->u.sweep);
  if (!strcmp(cmd, "keys")) return c->cmd = CLI_KEYS, CLI_GO;
  fprintf(stderr, "nervesim: unknown command '%s' (try nervesim --help)\n", cmd);
  return NS_EXIT_USAGE;
}

int cli_dispatch(const CliArgs *c, const char *self) {
  switch (c->cmd) {
  case CLI_RUN: return cmd_run(&c->u.run, self);
  case CLI_INFO: return cmd_info(&c->u.info);
  case CLI_REPORT: return cmd_report(&c->u.report);
  case CLI_SWEEP: return cmd_sweep(&c->u.sweep, self);
  case CLI_KEYS: scene_print_reference(stdout); return NS_EXIT_OK;
  }
  return NS_EXIT_USAGE;
}

int cli_main(int argc, char **argv) {
  CliArgs c;
  int rc = cli_parse(argc, argv, &c);
  return rc == CLI_GO ? cli_dispatch(&c, argv[0]) : rc;
}
