/* Shared by all modules: aligned allocation, error messages, the stop flag. */
#include "nervesim/common.h"

#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void *ns_alloc_bytes(size_t bytes) {
  size_t rounded = (bytes + NS_ALIGN - 1) / NS_ALIGN * NS_ALIGN;
  if (rounded == 0) rounded = NS_ALIGN;
  void *p = aligned_alloc(NS_ALIGN, rounded);
  if (p) memset(p, 0, rounded);
  return p;
}

double *ns_alloc_double(ptrdiff_t n) {
  if (n < 0) return NULL;
  return ns_alloc_bytes((size_t)ns_pad(n) * sizeof(double));
}

void ns_free(void *p) { free(p); }

void ns_err(NsError *err, const char *fmt, ...) {
  if (!err) return;
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(err->msg, sizeof err->msg, fmt, ap);
  va_end(ap);
}

/* ---- stop requests ----------------------------------------------------------------------- */
static volatile sig_atomic_t stop_sig;
static long stop_evals = -1, evals_seen;

void ns_stop_request(int sig) { stop_sig = sig; }

int ns_stop_requested(void) { return stop_sig; }

void ns_stop_after_evals(long n) { stop_evals = n, evals_seen = 0; }

void ns_stop_count_eval(void) {
  if (stop_evals >= 0 && ++evals_seen >= stop_evals && !stop_sig) stop_sig = SIGTERM;
}
