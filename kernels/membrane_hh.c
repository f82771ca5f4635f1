/* Strict-IEEE membrane kernels (the reference): the loop runs scalar exp/expm1 calls.
 * The math is in membrane_hh_body.h, shared with the fast-math twin membrane_hh_fast.c. */
#define MHH_SUFFIX
#include "membrane_hh_body.h"

/* HH rates at V (1/ms, 6.3 C), exported for tests and diagnostics. */
MembraneRates membrane_rates(double V_mV) { return mhh_rates(V_mV); }
