/* Private to the driver: the time loop over the enabled physics modules. */
#pragma once

#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/output.h"
#include "nervesim/timers.h"

typedef struct {
  int quiet;
  NsTimers *timers;
  FILE *report;           /* the end-of-run counts (steps, solves, evaluations), or NULL */
  /* checkpoints (docs/usage.md "Checkpoint and restart") */
  const char *ckpt_path;  /* where checkpoints go (written on a stop request too); NULL: never */
  double ckpt_every_ms;   /* > 0: also at every multiple of this simulated time */
  const char *out_path;   /* recorded in the checkpoint, for the resume command */
  hid_t resume;           /* an open checkpoint (ckpt_open_read) to continue from, or 0 */
  const char *resume_path;
} SimOptions;

/* How the loop ended, for the messages of the caller. */
typedef struct {
  int stop_signal;        /* NS_INTERRUPTED: the signal that stopped it */
  long step, steps;       /* steps done, of */
  double t_ms;            /* simulated time reached */
  const char *ckpt;       /* the last good checkpoint (written or resumed from), or NULL */
  double ckpt_t_ms;
} SimResult;

/* Every entry of a fibre list (probe_fibres, traumatised_fibres) a fibre number in 1..nf. */
int sim_check_fibre_list(const NsList *l, const char *name, int nf, NsError *err);
/* Checks that need the geometry, before any output is created. */
int sim_check(const Scene *s, const Geometry *g, NsError *err);
/* Runs the scene's time loop, writes /probes, /fields and /mechanics into out and adds the
 * physics columns of the summary. Returns an NsStatus (NS_INTERRUPTED after a stop request,
 * with the state checkpointed); err says when, where and why. With o->resume the state and
 * the snapshots so far come from the checkpoint and the loop goes on from its step. */
int sim_run(const Scene *s, const Geometry *g, hid_t out, NsSummary *sum, const SimOptions *o,
            SimResult *res, NsError *err);
/* One line per enabled module for `info` and the run log. */
void sim_describe(FILE *f, const Scene *s, const Geometry *g);
