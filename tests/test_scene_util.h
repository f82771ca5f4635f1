/* Tests that run a whole scene (file + overrides) through sim_run and read its summary. */
#pragma once

#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "../src/sim.h"
#include "nervesim/common.h"
#include "nervesim/geometry.h"
#include "ns_test.h"

typedef struct {
  NsSummary sum;
  int rc;
  NsError err;
  long steps;     /* the run's membrane steps */
  double *data;   /* the dataset asked of run_scene_read (free it), else NULL */
  size_t ndata;
} RunResult;

/* Run scene file + overrides to completion into a temporary file that is then discarded;
 * dataset (or NULL): a float64 dataset of the output read back before the file goes. */
static inline RunResult run_scene_read(const char *file, const char **sets, int nsets,
                                       const char *dataset) {
  RunResult r;
  memset(&r, 0, sizeof r);
  Scene s;
  scene_defaults(&s);
  if (scene_load_file(&s, file, &r.err)) fail_msg("%s", r.err.msg);
  for (int i = 0; i < nsets; i++)
    if (scene_set(&s, sets[i], &r.err)) fail_msg("%s", r.err.msg);
  if (scene_validate(&s, &r.err)) fail_msg("%s", r.err.msg);
  Geometry g;
  if (geometry_create(&g, &s, &r.err)) fail_msg("%s", r.err.msg);
  r.rc = sim_check(&s, &g, &r.err);
  if (r.rc == 0) {
    char path[64];
    snprintf(path, sizeof path, "/tmp/ns_test_electric_%d.h5", (int)getpid());
    NsH5 h;
    if (io_create(&h, path, 1, &r.err)) fail_msg("%s", r.err.msg);
    NsTimers t = {0};
    SimOptions o = {.quiet = 1, .timers = &t};
    summary_init(&r.sum, g.bundle.nfibre);
    SimResult res;
    r.rc = sim_run(&s, &g, h.file, &r.sum, &o, &res, &r.err);
    r.steps = res.steps;
    if (r.rc == 0 && dataset && io_read_f64(h.file, dataset, &r.data, &r.ndata, &r.err))
      fail_msg("%s", r.err.msg);
    io_abort(&h);
  }
  geometry_destroy(&g);
  return r;
}

static inline RunResult run_scene(const char *file, const char **sets, int nsets) {
  return run_scene_read(file, sets, nsets, NULL);
}

static inline double col(RunResult *r, const char *name, int fibre) {
  double *c = summary_col(&r->sum, name);
  return c[fibre - 1];
}

