/* Private to the electrical module (src/electric/): the layout of struct Cable and the
 * in-place init/fini that the module's own objects use to embed a cable (struct Elec holds
 * one by value: one allocation for the module object, no pointer chase in the step). Users of
 * libnervesim go through cable_create/cable_destroy and the calls of nervesim/cable.h; tests
 * of the cable's internals include this header (they say so at their top). */
#pragma once

#include "nervesim/cable.h"

struct Cable {
  CableOp op;
  int nf, n;
  ptrdiff_t ld, ldf;
  double *gf, *cap, *invc, *gd, *alpha, *ge; /* owned coefficient arrays (gd, alpha, ge may be NULL) */
  double *area;        /* nf*ld membrane area (cm^2) */
  double *hz, *zc;     /* n slice lengths and centres (cm), z = 0 at the first node face */
  double length_cm;
  double dt_expl;      /* explicit (forward Euler) limit, ms: 2 / max_i sum_j |L_ij| / C_i */
  int crit_fibre, crit_node;  /* where the limit is attained */
  int rkl2_stages;     /* fixed stage count or 0 */
  double *work[4];     /* RKL2 buffers (nf*ld each) */
  double *halo;        /* in-place explicit step: block-edge values */
  double *ws_theta;    /* implicit steps: cable_theta_ws_len(&op) doubles (grounded 2 fields;
                          ephaptic n nf^2 + n nf + nf^2 + 4 nf: the block-Thomas factors) */
};

/* cable_create / cable_destroy on caller-owned storage: c is zeroed first, and on failure
 * everything allocated is freed again (cable_fini of a zeroed Cable is a no-op). */
int cable_init(Cable *c, const CableConfig *cfg, NsError *err);
void cable_fini(Cable *c);

/* A TR-BDF2 step (cable_step_lin with CABLE_TRBDF2) that also copies the trapezoidal stage
 * V(t + gamma dt) into vg (nf*ld): the adaptive step's error estimate needs it. */
int cable_step_trbdf2_keep(Cable *c, double *v, const double *src, const double *gmem,
                           double dt_ms, double *vg, NsError *err);
