/* nervesim command line: run, info, report, sweep, keys (src/cli.c parses and dispatches). */
#include <hdf5.h>

#include "cli.h"

int main(int argc, char **argv) {
  /* a file whose close failed (disk full) stays open in HDF5; its exit handler would close it
   * again and crash: every file is closed explicitly, so no handler is needed */
  H5dont_atexit();
  return cli_main(argc, argv);
}
