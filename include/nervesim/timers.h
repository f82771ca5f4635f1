/* nervesim timers and progress. Module timers are always on (two clock reads per module call,
 * negligible next to a kernel sweep) and feed --profile; NS_TIC/NS_TOC region timers inside
 * modules compile away unless built with PROFILE=1 (-DNS_PROFILE=1). */
#pragma once

#include <stdio.h>

#define NS_TIMER_MAX 32

typedef struct {
  const char *name[NS_TIMER_MAX];
  double seconds[NS_TIMER_MAX];
  long calls[NS_TIMER_MAX];
  double start[NS_TIMER_MAX];
  int n;
} NsTimers;

double ns_wtime(void);
/* Index of the named timer, created on first use (names must be string literals). */
int ns_timer_id(NsTimers *t, const char *name);
static inline void ns_timer_start(NsTimers *t, int id) { t->start[id] = ns_wtime(); }
static inline void ns_timer_stop(NsTimers *t, int id) {
  t->seconds[id] += ns_wtime() - t->start[id];
  t->calls[id]++;
}
/* The per-module table printed by --profile (share of the total wall time). */
void ns_timers_print(FILE *f, const NsTimers *t, double wall_seconds);

#if defined(NS_PROFILE) && NS_PROFILE
#define NS_TIC(t, name) int ns_tic_##name = ns_timer_id((t), #name); ns_timer_start((t), ns_tic_##name)
#define NS_TOC(t, name) ns_timer_stop((t), ns_tic_##name)
#else
#define NS_TIC(t, name) ((void)(t))
#define NS_TOC(t, name) ((void)(t))
#endif

/* Progress line on stderr: in place on a terminal, a plain line every 5 % otherwise. */
typedef struct {
  double t0, last_print, total;
  int tty, quiet, last_pct;
  const char *label;
} NsProgress;

void ns_progress_begin(NsProgress *p, const char *label, double total, int quiet);
void ns_progress_update(NsProgress *p, double done);
void ns_progress_end(NsProgress *p);
