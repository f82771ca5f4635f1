/* Private to src/electric/elec_adapt*.c: the adaptive step's controller state (elec_adapt.c:
 * setup, estimate, save/restore, checkpoint; elec_adapt_step.c: the accept/reject loop,
 * which calls elec_step: kept apart so that the module call graph stays acyclic). */
#pragma once

#include "elec_impl.h"

#define FAC_MAX 2.0
#define FAC_MIN 0.2
#define SAFETY 0.9

enum { SV_M, SV_H, SV_N, SV_MLS, SV_HLS, SV_I, SV_G, SV_VP, SV_NP, /* per patch */
       SV_V = SV_NP, SV_INVC, SV_N_ALL };

struct ElecAdapt {
  double atol, h_min, h_max, h; /* h: the length the next step tries */
  int after_reject;             /* 1: the last try was rejected (no growth on the next) */
  long accepted, rejected, forced; /* forced: accepted at dt_min above the tolerance */
  double err_last;              /* the last accepted step's error / atol */
  double *v0, *vg, *z, *est;    /* nf*ld: step start, TR stage, scratch, filtered estimate */
  double *save[SV_N_ALL];       /* the state before the step, restored on a rejection */
};

/* save = 1: copy everything elec_step writes that outlives the step; 0: put it back. */
void elec_adapt_save_restore(Elec *e, int save);
/* The filtered error estimate of the step just taken over h, max over the nodes / atol. */
double elec_adapt_estimate(Elec *e, double h);
