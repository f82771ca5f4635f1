/* Private to the driver: the time loop over the enabled physics modules. */
#pragma once

#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/output.h"
#include "nervesim/timers.h"

typedef struct {
  int quiet;
  NsTimers *timers;
} SimOptions;

/* Checks that need the geometry, before any output is created. */
int sim_check(const Scene *s, const Geometry *g, NsError *err);
/* Runs the scene's time loop, writes /probes, /fields and /mechanics into out and adds the
 * physics columns of the summary. Returns an NsStatus; err says when, where and why. */
int sim_run(const Scene *s, const Geometry *g, hid_t out, NsSummary *sum, const SimOptions *o,
            NsError *err);
/* One line per enabled module for `info` and the run log. */
void sim_describe(FILE *f, const Scene *s, const Geometry *g);
