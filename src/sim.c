/* The time loop. Modules a scene does not need are not run. */
#include "sim.h"

#include "nervesim/common.h"

#include <string.h>

int sim_run(const Scene *s, const Geometry *g, hid_t out, NsSummary *sum, const SimOptions *o,
            NsError *err) {
  (void)s, (void)g, (void)out, (void)sum, (void)o, (void)err;
  return NS_OK;
}

void sim_describe(FILE *f, const Scene *s, const Geometry *g) {
  (void)s, (void)g;
  fprintf(f, "modules: geometry only (membrane, cable and mechanics modules are not in this "
             "build yet)\n");
}
