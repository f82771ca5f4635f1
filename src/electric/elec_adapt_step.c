/* The adaptive step's accept/reject loop (numerics.dt_control = adaptive): the estimate and
 * the state it saves are elec_adapt.c's, the step itself elec_step's. */
#include <math.h>
#include <string.h>

#include "elec_adapt_impl.h"

/* One accepted step from t towards t_stop (an event time: the step lands on it exactly when
 * it reaches it, and two equal steps cover a stretch shorter than two steps); *t1 its end. A
 * step whose estimate exceeds the tolerance, or that fails numerically (a gate out of range,
 * V out of band), is undone and retried shorter; at dt_min it is taken (counted as forced),
 * and a numerical failure there is reported. */
int elec_adapt_step(Elec *e, double t, double t_stop, double *t1, NsTimers *tm, NsError *err) {
  ElecAdapt *a = e->adapt;
  const ptrdiff_t nn = (ptrdiff_t)e->cable.nf * e->cable.ld;
  for (;;) {
    const double rest = t_stop - t;
    double h = a->h, tt;
    int clipped = 1;
    if (h >= rest * (1.0 - 1e-12)) h = rest, tt = t_stop;
    else if (2.0 * h > rest) h = 0.5 * rest, tt = t + h; /* no sliver: two equal steps */
    else tt = t + h, clipped = 0;
    h = tt - t;
    elec_adapt_save_restore(e, 1);
    const long steps = e->steps;
    const double h_last = e->h_last;
    memcpy(a->v0, e->v, (size_t)nn * sizeof(double));
    int rc = elec_step(e, t, tt, tm, err);
    if (rc && rc != NS_ERR_NUMERIC) return rc;
    const double en = rc ? INFINITY : elec_adapt_estimate(e, h);
    if (en <= 1.0 || h <= a->h_min * (1.0 + 1e-12)) {
      if (rc) return rc; /* a failure at the smallest step: the step's own report */
      if (en > 1.0) a->forced++;
      const double fac = en > 0 ? fmin(FAC_MAX, fmax(FAC_MIN, SAFETY * pow(en, -1.0 / 3.0)))
                                : FAC_MAX;
      double hn = h * (a->after_reject ? fmin(fac, 1.0) : fac);
      /* a step cut short for an event: its estimate may say shrink, or grow beyond the length
       * that was cut, never shrink for the cut alone (a sliver before an event) */
      if (clipped && fac >= 1.0) hn = fmax(a->h, hn);
      a->h = fmin(fmax(hn, a->h_min), a->h_max);
      a->after_reject = 0;
      a->err_last = en;
      a->accepted++;
      *t1 = tt;
      return NS_OK;
    }
    elec_adapt_save_restore(e, 0);
    e->steps = steps, e->h_last = h_last;
    a->rejected++;
    a->after_reject = 1;
    const double fac = rc ? 0.25 : fmax(FAC_MIN, SAFETY * pow(en, -1.0 / 3.0));
    a->h = fmax(h * fac, a->h_min);
  }
}
