/* Private to the electrical module (src/electric/): the layout of struct MembraneState and
 * the in-place init/fini that the module's own objects use to embed one (struct Elec holds
 * its patches' state by value and reads and writes the arrays directly). Users of libnervesim
 * go through membrane_state_create/destroy and the calls of nervesim/membrane.h; tests of
 * the membrane's internals include this header (they say so at their top). */
#pragma once

#include "nervesim/membrane.h"

/* Per-patch struct-of-arrays, each array ld = ns_pad(n) long, NS_ALIGN aligned. */
struct MembraneState {
  ptrdiff_t n, ld;
  int cls;                               /* 1: m_ls/h_ls allocated and evolved */
  double *m, *h, *nk;                    /* HH gates (nk: K activation n) */
  double *m_ls, *h_ls;                   /* CLS gates (NULL when cls == 0) */
  double *gNa, *gK, *gL, *cm;            /* mS/cm^2, uF/cm^2 (cm used by the cable) */
  double *ac;                            /* affected Na fraction AC in [0, 1] */
  double *eps, *eps_pl;                  /* law strains, see nervesim/membrane.h */
  double *I;                             /* ionic current density, uA/cm^2 */
  double *G;                             /* dI/dV at frozen gates, mS/cm^2 */
};

/* membrane_state_create / destroy on caller-owned storage (zeroed first; freed again on
 * failure; fini of a zeroed state is a no-op). */
NsStatus membrane_state_init(MembraneState *s, ptrdiff_t n, int with_cls);
void membrane_state_fini(MembraneState *s);
