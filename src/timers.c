/* Wall-clock timers, the --profile table and the progress line. */
#include "nervesim/timers.h"

#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

double ns_wtime(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int ns_timer_id(NsTimers *t, const char *name) {
  for (int i = 0; i < t->n; i++)
    if (t->name[i] == name || !strcmp(t->name[i], name)) return i;
  if (t->n == NS_TIMER_MAX) return NS_TIMER_MAX - 1; /* last slot collects the overflow */
  t->name[t->n] = name;
  return t->n++;
}

void ns_timers_print(FILE *f, const NsTimers *t, double wall) {
  double sum = 0;
  fprintf(f, "%-22s %10s %10s %12s %7s\n", "module", "calls", "seconds", "ms/call", "share");
  for (int i = 0; i < t->n; i++) {
    sum += t->seconds[i];
    fprintf(f, "%-22s %10ld %10.3f %12.4f %6.1f%%\n", t->name[i], t->calls[i], t->seconds[i],
            t->calls[i] ? 1e3 * t->seconds[i] / (double)t->calls[i] : 0.0,
            wall > 0 ? 100 * t->seconds[i] / wall : 0.0);
  }
  fprintf(f, "%-22s %10s %10.3f %12s %6.1f%%\n", "(other)", "", wall - sum, "",
          wall > 0 ? 100 * (wall - sum) / wall : 0.0);
  fprintf(f, "%-22s %10s %10.3f\n", "total wall", "", wall);
  /* memory high-water mark of the whole process (Linux: ru_maxrss in KiB) */
  struct rusage ru;
  if (!getrusage(RUSAGE_SELF, &ru))
    fprintf(f, "%-22s %10s %10.1f MiB\n", "max RSS", "", (double)ru.ru_maxrss / 1024.0);
}

void ns_progress_begin(NsProgress *p, const char *label, double total, int quiet) {
  memset(p, 0, sizeof *p);
  p->t0 = ns_wtime();
  p->total = total > 0 ? total : 1;
  p->quiet = quiet;
  p->tty = isatty(STDERR_FILENO);
  p->label = label;
  p->last_pct = -1;
}

static void fmt_secs(char *buf, size_t n, double s) {
  if (s < 0 || s > 1e7) snprintf(buf, n, "--");
  else if (s < 60) snprintf(buf, n, "%.0fs", s);
  else if (s < 3600) snprintf(buf, n, "%dm%02ds", (int)(s / 60), (int)s % 60);
  else snprintf(buf, n, "%dh%02dm", (int)(s / 3600), ((int)s % 3600) / 60);
}

void ns_progress_update(NsProgress *p, double done) {
  if (p->quiet) return;
  double now = ns_wtime(), frac = done / p->total;
  int pct = (int)(100 * frac);
  if (p->tty) {
    if (now - p->last_print < 0.2) return;
  } else if (pct / 5 == p->last_pct / 5 || pct >= 100) {
    return;
  }
  p->last_print = now;
  p->last_pct = pct;
  double el = now - p->t0, eta = frac > 0 ? el * (1 - frac) / frac : -1;
  char e1[32], e2[32];
  fmt_secs(e1, sizeof e1, el);
  fmt_secs(e2, sizeof e2, eta);
  fprintf(stderr, p->tty ? "\r%s %3d%%  elapsed %s  ETA %s   " : "%s %3d%%  elapsed %s  ETA %s\n",
          p->label, pct, e1, e2);
  fflush(stderr);
}

void ns_progress_end(NsProgress *p) {
  if (p->quiet) return;
  char e1[32];
  fmt_secs(e1, sizeof e1, ns_wtime() - p->t0);
  fprintf(stderr, p->tty ? "\r%s 100%%  elapsed %s            \n" : "%s 100%%  elapsed %s\n",
          p->label, e1);
}
