/* nervesim: shared definitions for every module (alignment, SIMD pragma, status codes).
 *
 * Error convention: a function that can fail returns an NsStatus (declared int): NS_OK (0)
 * on success, else the kind of failure (bad input, I/O, numerics, memory, internal,
 * interrupted), so callers test `if (rc)` or `rc != NS_OK`, never `< 0` or `== -1`. It takes
 * an `NsError *err` last and fills it (ns_err) on every failure with one line that names the
 * file, key, value, dataset or place and what was expected; err may be NULL when the caller
 * does not want the message; after NS_OK its content means nothing. Functions returning a handle
 * (hid_t, pointer) signal failure with an invalid handle and fill err the same way;
 * predicates (io_exists) return 0/1 and are not statuses. Kernels never print or exit(). */
#pragma once

#include <stddef.h>
#include <stdint.h>

#define NS_VERSION "0.1.0"
/* The commit of the build (git describe --always --dirty, or "unknown"): defined in src/cli.c,
 * the one object compiled with it, so that every other object is the same from commit to
 * commit. */
const char *ns_build_commit(void);

/* Every SoA array is 64-byte aligned and padded to a multiple of NS_PAD doubles so that
 * SIMD loops never need a scalar tail and rows never share a cache line. */
#define NS_ALIGN 64
#define NS_PAD 8

/* One macro for SIMD hints (libCEED's CeedPragmaSIMD idea): -fopenmp-simd is always on. */
#define NS_PRAGMA(x) _Pragma(#x)
#define NS_PRAGMA_SIMD NS_PRAGMA(omp simd)

/* Status codes returned by kernels and modules (see the convention above). */
typedef enum {
  NS_OK = 0,
  NS_ERR_INPUT = 1,    /* bad scene, key, value or file */
  NS_ERR_IO = 2,       /* cannot read or write a file */
  NS_ERR_NUMERIC = 3,  /* NaN, instability, no convergence */
  NS_ERR_MEMORY = 4,   /* allocation failed or refused */
  NS_ERR_INTERNAL = 5,
  NS_INTERRUPTED = 6   /* stopped on request (SIGINT/SIGTERM/SIGHUP): from a module, its caller
                          restores the last committed state; from sim_run, it is checkpointed */
} NsStatus;

/* Region of a grid cell (Geometry.region, the mechanics' material index). */
typedef enum { NS_REGION_ECM = 0, NS_REGION_ICM = 1, NS_REGION_MYELIN = 2, NS_NREGION = 3 } NsRegion;

/* An error message that names the file, key, value or place and what was expected. */
#define NS_ERR_MAX 1024
typedef struct {
  char msg[NS_ERR_MAX];
} NsError;
/* Fill err printf-style (truncated to NS_ERR_MAX); err may be NULL. */
void ns_err(NsError *err, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

/* Round n up to a multiple of NS_PAD (leading dimension of padded SoA arrays). */
static inline ptrdiff_t ns_pad(ptrdiff_t n) { return (n + NS_PAD - 1) / NS_PAD * NS_PAD; }

/* Aligned, zero-filled allocation of n doubles (padded); NULL on failure. Free with ns_free. */
double *ns_alloc_double(ptrdiff_t n);
void *ns_alloc_bytes(size_t bytes);
void ns_free(void *p);

/* Stop requests (docs/usage.md "Checkpoint and restart"). The signal handler (checkpoint.c) records
 * the signal here and every long loop polls it (the mechanics solvers each iteration, the time
 * loop each step), so a module needs no checkpoint code to give up cleanly: it returns
 * NS_INTERRUPTED and its caller restores the last committed state. ns_stop_request is
 * async-signal-safe; ns_stop_requested is one volatile read. */
void ns_stop_request(int sig);
int ns_stop_requested(void); /* the signal that asked to stop, or 0 */
/* Deterministic stops for tests (NERVESIM_STOP_AFTER_EVALS, checkpoint.c): once n >= 0
 * mechanics force evaluations have been counted by ns_stop_count_eval, a SIGTERM is recorded.
 * n < 0: off (the default). */
void ns_stop_after_evals(long n);
void ns_stop_count_eval(void);
