/* nervesim command line: run, info, report, sweep, keys. */
#include <stdio.h>
#include <string.h>

#include <hdf5.h>

#include "cli.h"
#include "nervesim/common.h"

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

int main(int argc, char **argv) {
  /* a file whose close failed (disk full) stays open in HDF5; its exit handler would close it
   * again and crash: every file is closed explicitly, so no handler is needed */
  H5dont_atexit();
  if (argc < 2) {
    usage(stderr);
    return NS_EXIT_USAGE;
  }
  const char *cmd = argv[1];
  if (!strcmp(cmd, "--help") || !strcmp(cmd, "-h") || !strcmp(cmd, "help")) {
    usage(stdout);
    return 0;
  }
  if (!strcmp(cmd, "--version")) {
    printf("nervesim %s\n", NS_VERSION);
    return 0;
  }
  if (!strcmp(cmd, "run")) return cmd_run(argc - 1, argv + 1, argv[0]);
  if (!strcmp(cmd, "info")) return cmd_info(argc - 1, argv + 1);
  if (!strcmp(cmd, "report")) return cmd_report(argc - 1, argv + 1);
  if (!strcmp(cmd, "sweep")) return cmd_sweep(argc - 1, argv + 1, argv[0]);
  if (!strcmp(cmd, "keys")) {
    scene_print_reference(stdout);
    return 0;
  }
  fprintf(stderr, "nervesim: unknown command '%s' (try nervesim --help)\n", cmd);
  return NS_EXIT_USAGE;
}
