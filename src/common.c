/* Aligned allocation helpers shared by all modules. */
#include "nervesim/common.h"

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
