/* `nervesim sweep`: the cartesian product of the [axis NAME] sections over a base scene, each
 * level a set of overrides; runs them as child processes (-j at a time), skips outputs that
 * exist (outputs appear only when complete), resumes scenes that left a checkpoint (an
 * interrupted run), writes one combined summary.csv. SIGINT/SIGTERM stop launching, are passed
 * on to the running scenes (each saves a checkpoint) and the sweep waits for them. */
#include <errno.h>
#include <ini.h>
#include <libgen.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "cli.h"
#include "nervesim/checkpoint.h"
#include "nervesim/io.h"
#include "nervesim/timers.h"

#define MAX_AXES 8
#define MAX_LEVELS 32
#define MAX_RUNS 4096

typedef struct {
  char name[64];
  int nlev;
  char label[MAX_LEVELS][64];
  char sets[MAX_LEVELS][512]; /* whitespace-separated section.key=value */
} Axis;

typedef struct {
  char base[4096], out_dir[4096], common[1024], dir[4096], order[512];
  int naxes, failed;
  Axis axis[MAX_AXES];
  char err[1024];
} Sweep;

static int sweep_handler(void *user, const char *section, const char *name, const char *value) {
  Sweep *w = user;
  if (w->failed) return 1;
  if (!strcmp(section, "sweep")) {
    if (!strcmp(name, "base")) snprintf(w->base, sizeof w->base, "%s", value);
    else if (!strcmp(name, "out_dir")) snprintf(w->out_dir, sizeof w->out_dir, "%s", value);
    else if (!strcmp(name, "set")) snprintf(w->common, sizeof w->common, "%s", value);
    else if (!strcmp(name, "order")) snprintf(w->order, sizeof w->order, "%s", value);
    else {
      snprintf(w->err, sizeof w->err, "[sweep] unknown key '%s' (expected base, out_dir, set, order)", name);
      w->failed = 1;
      return 0;
    }
    return 1;
  }
  if (!strncmp(section, "axis ", 5)) {
    Axis *a = NULL;
    for (int i = 0; i < w->naxes; i++)
      if (!strcmp(w->axis[i].name, section + 5)) a = &w->axis[i];
    if (!a) {
      if (w->naxes == MAX_AXES) {
        snprintf(w->err, sizeof w->err, "more than %d axes", MAX_AXES);
        return w->failed = 1, 0;
      }
      a = &w->axis[w->naxes++];
      snprintf(a->name, sizeof a->name, "%s", section + 5);
    }
    if (a->nlev == MAX_LEVELS) {
      snprintf(w->err, sizeof w->err, "[%s] more than %d levels", section, MAX_LEVELS);
      return w->failed = 1, 0;
    }
    snprintf(a->label[a->nlev], sizeof a->label[0], "%s", name);
    snprintf(a->sets[a->nlev], sizeof a->sets[0], "%s", value);
    a->nlev++;
    return 1;
  }
  snprintf(w->err, sizeof w->err, "unknown section [%s] (expected [sweep] or [axis NAME])", section);
  w->failed = 1;
  return 0;
}

/* Split whitespace-separated assignments into argv-style --set pairs. */
static int add_sets(char *buf, const char **args, int n, int max) {
  for (char *tok = strtok(buf, " \t"); tok && n + 2 < max; tok = strtok(NULL, " \t")) {
    args[n++] = "--set";
    args[n++] = tok;
  }
  return n;
}

typedef struct {
  char name[512];
  int level[MAX_AXES];
  char bufs[MAX_AXES + 1][1024];
} Run;

/* resume: a checkpoint to continue from or NULL; every: --checkpoint-every-ms or NULL. */
static void run_args(const Sweep *w, Run *r, const char *self, const char *out, int threads,
                     const char *resume, const char *every, const char **args, int max) {
  static char tbuf[16];
  int n = 0;
  args[n++] = self;
  args[n++] = "run";
  args[n++] = w->base;
  snprintf(r->bufs[MAX_AXES], sizeof r->bufs[0], "%s", w->common);
  n = add_sets(r->bufs[MAX_AXES], args, n, max);
  for (int a = 0; a < w->naxes; a++) {
    snprintf(r->bufs[a], sizeof r->bufs[0], "%s", w->axis[a].sets[r->level[a]]);
    n = add_sets(r->bufs[a], args, n, max);
  }
  snprintf(tbuf, sizeof tbuf, "%d", threads);
  args[n++] = "--set";
  static char namebuf[600];
  snprintf(namebuf, sizeof namebuf, "scene.name=%s", r->name);
  args[n++] = namebuf;
  args[n++] = "-o";
  args[n++] = out;
  args[n++] = "--threads";
  args[n++] = tbuf;
  args[n++] = "--quiet";
  args[n++] = "--profile";  /* the log keeps the time per module and the solve counts */
  if (resume) args[n++] = "--resume", args[n++] = resume;
  if (every) args[n++] = "--checkpoint-every-ms", args[n++] = every;
  args[n] = NULL;
}

/* [sweep] order = AXIS ...: run the scenes with these axes varying slowest first (names and
 * outputs keep the file's axis order), e.g. the cheap loads of every bundle before the costly. */
static int order_rank[MAX_AXES], order_n;
static int cmp_order(const void *a, const void *b) {
  const Run *x = a, *y = b;
  for (int i = 0; i < order_n; i++) {
    const int ax = order_rank[i];
    if (x->level[ax] != y->level[ax]) return x->level[ax] - y->level[ax];
  }
  return 0;
}

static int sort_runs(const Sweep *w, Run *runs, int nrun) {
  char buf[512], *save = NULL;
  snprintf(buf, sizeof buf, "%s", w->order);
  order_n = 0;
  for (char *tok = strtok_r(buf, " \t,", &save); tok; tok = strtok_r(NULL, " \t,", &save)) {
    int found = -1;
    for (int a = 0; a < w->naxes; a++)
      if (!strcmp(w->axis[a].name, tok)) found = a;
    if (found < 0 || order_n == MAX_AXES) {
      fprintf(stderr, "nervesim sweep: [sweep] order: '%s' is not an axis\n", tok);
      return -1;
    }
    order_rank[order_n++] = found;
  }
  for (int a = 0; a < w->naxes; a++) { /* the axes not named keep the file order after them */
    int named = 0;
    for (int i = 0; i < order_n; i++) named |= order_rank[i] == a;
    if (!named && order_n < MAX_AXES) order_rank[order_n++] = a;
  }
  qsort(runs, (size_t)nrun, sizeof *runs, cmp_order);  /* keys are unique: deterministic */
  return 0;
}

static int validate_runs(const Sweep *w, Run *runs, int nrun) {
  for (int i = 0; i < nrun; i++) {
    const char *args[512];
    run_args(w, &runs[i], "nervesim", "x.h5", 1, NULL, NULL, args, 500);
    SceneArgs sa = {.scene_path = w->base};
    for (int k = 3; args[k]; k++)
      if (!strcmp(args[k], "--set")) sa.sets[sa.nsets++] = args[++k];
    Scene s;
    if (cli_load_scene(&sa, &s)) {
      fprintf(stderr, "nervesim sweep: scene '%s' is invalid (nothing was run)\n", runs[i].name);
      return -1;
    }
  }
  return 0;
}

static int write_combined(const Sweep *w, Run *runs, int nrun) {
  char path[4200], tmp[4300];
  snprintf(path, sizeof path, "%s/summary.csv", w->out_dir);
  snprintf(tmp, sizeof tmp, "%s.tmp", path);
  FILE *f = fopen(tmp, "w");
  if (!f) return -1;
  char header[8192] = "";
  int wrote_header = 0;
  for (int i = 0; i < nrun; i++) {
    char h5[4700], cols[8192];
    NsError err;
    snprintf(h5, sizeof h5, "%s/%s.h5", w->out_dir, runs[i].name);
    hid_t file = io_open_read(h5, &err);
    if (file < 0) continue;
    if (io_read_attr_str(file, "/summary", "columns", cols, sizeof cols, NULL) == NS_OK) {
      if (!wrote_header) {
        snprintf(header, sizeof header, "%s", cols);
        fprintf(f, "scene");
        for (int a = 0; a < w->naxes; a++) fprintf(f, ",%s", w->axis[a].name);
        fprintf(f, ",%s\n", cols);
        wrote_header = 1;
      }
      char *names[128];
      double *data[128] = {0};
      size_t rows = 0;
      int n = 0;
      for (char *tok = strtok(header[0] ? strcpy(cols, header) : cols, ","); tok && n < 128;
           tok = strtok(NULL, ","))
        names[n++] = tok;
      for (int c = 0; c < n; c++) {
        char p[256];
        size_t len = 0;
        snprintf(p, sizeof p, "/summary/%s", names[c]);
        if (io_read_f64(file, p, &data[c], &len, NULL) == NS_OK && len > rows) rows = len;
      }
      for (size_t r = 0; r < rows; r++) {
        fprintf(f, "%s", runs[i].name);
        for (int a = 0; a < w->naxes; a++) fprintf(f, ",%s", w->axis[a].label[runs[i].level[a]]);
        for (int c = 0; c < n; c++) {
          if (data[c]) fprintf(f, ",%.10g", data[c][r]);
          else fprintf(f, ",");
        }
        fprintf(f, "\n");
      }
      for (int c = 0; c < n; c++) free(data[c]);
    }
    H5Fclose(file);
  }
  if (fclose(f) || rename(tmp, path)) return -1;
  printf("wrote %s\n", path);
  return 0;
}

static void sweep_help(FILE *f) {
  fprintf(f, "usage: nervesim sweep SWEEP.ini [-j N] [--threads T] [--dry-run]\n"
             "                      [--checkpoint-every-ms T]\n\n"
             "SWEEP.ini: [sweep] base = SCENE.ini (relative to the sweep file), out_dir = DIR\n"
             "(default out/<sweep name>), set = common overrides; then [axis NAME] sections\n"
             "whose keys are level labels and values whitespace-separated section.key=value\n"
             "overrides. Every combination is one scene, named <label>_<label>_...; outputs\n"
             "that exist are complete (written atomically) and are skipped; a scene that left a\n"
             "checkpoint (OUT.ckpt.h5: interrupted) is resumed from it. --checkpoint-every-ms\n"
             "is passed to every scene. SIGINT/SIGTERM stop the sweep: running scenes save\n"
             "checkpoints, and running the sweep again resumes them.\n");
}

int cmd_sweep_parse(int argc, char **argv, SweepArgs *c) {
  memset(c, 0, sizeof *c);
  c->jobs = 1;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) return sweep_help(stdout), 0;
    else if (!strcmp(argv[i], "-j") && i + 1 < argc) {
      if (cli_parse_int("-j", argv[++i], 1, 64, &c->jobs)) return NS_EXIT_USAGE;
    } else if (!strcmp(argv[i], "--threads") && i + 1 < argc) { /* 0: cores / jobs */
      if (cli_parse_int("--threads", argv[++i], 0, 1024, &c->threads)) return NS_EXIT_USAGE;
    } else if (!strcmp(argv[i], "--dry-run")) c->dry = 1;
    else if (!strcmp(argv[i], "--checkpoint-every-ms") && i + 1 < argc) { /* checked here, */
      double ms;                                      /* not by every scene's run */
      if (cli_parse_ms("--checkpoint-every-ms", c->every = argv[++i], &ms)) return NS_EXIT_USAGE;
    } else if (argv[i][0] != '-' && !c->path) c->path = argv[i];
    else return sweep_help(stderr), NS_EXIT_USAGE;
  }
  if (!c->path) return sweep_help(stderr), NS_EXIT_USAGE;
  return CLI_GO;
}

int cmd_sweep(const SweepArgs *c, const char *self) {
  const char *path = c->path, *every = c->every;
  int jobs = c->jobs, threads = c->threads;
  const int dry = c->dry;
  if (!threads) {
    long nc = sysconf(_SC_NPROCESSORS_ONLN);
    threads = nc > jobs ? (int)(nc / jobs) : 1;
  }
  Sweep *w = calloc(1, sizeof *w);
  if (!w) return NS_EXIT_MEMORY;
  int rc = ini_parse(path, sweep_handler, w);
  if (w->failed || rc) {
    if (rc < 0) fprintf(stderr, "nervesim sweep: %s: cannot open: %s\n", path, strerror(errno));
    else fprintf(stderr, "nervesim sweep: %s:%s %s\n", path, w->failed ? "" : " syntax error at line",
                 w->failed ? w->err : "");
    free(w);
    return NS_EXIT_INPUT;
  }
  char pbuf[4096], stem[4096];
  snprintf(pbuf, sizeof pbuf, "%s", path);
  snprintf(w->dir, sizeof w->dir, "%s", dirname(pbuf));
  if (!w->base[0]) {
    fprintf(stderr, "nervesim sweep: %s: [sweep] base = SCENE.ini is missing\n", path);
    free(w);
    return NS_EXIT_INPUT;
  }
  if (w->base[0] != '/') {
    char b[4096];
    snprintf(b, sizeof b, "%.2000s/%.2000s", w->dir, w->base);
    snprintf(w->base, sizeof w->base, "%s", b);
  }
  if (!w->out_dir[0]) {
    snprintf(pbuf, sizeof pbuf, "%s", path);
    snprintf(stem, sizeof stem, "%s", basename(pbuf));
    char *dot = strrchr(stem, '.');
    if (dot) *dot = 0;
    snprintf(w->out_dir, sizeof w->out_dir, "out/%.2000s", stem);
  }
  int nrun = 1;
  for (int a = 0; a < w->naxes; a++) nrun *= w->axis[a].nlev;
  if (nrun > MAX_RUNS) {
    fprintf(stderr, "nervesim sweep: %d scenes is more than %d\n", nrun, MAX_RUNS);
    free(w);
    return NS_EXIT_INPUT;
  }
  Run *runs = calloc((size_t)nrun, sizeof *runs);
  for (int i = 0; runs && i < nrun; i++) {
    int rem = i;
    size_t used = 0;
    runs[i].name[0] = 0;
    for (int a = w->naxes - 1; a >= 0; a--) {
      runs[i].level[a] = rem % w->axis[a].nlev;
      rem /= w->axis[a].nlev;
    }
    for (int a = 0; a < w->naxes; a++)
      used += (size_t)snprintf(runs[i].name + used, sizeof runs[i].name - used, "%s%s", a ? "_" : "",
                               w->axis[a].label[runs[i].level[a]]);
    if (w->naxes == 0) snprintf(runs[i].name, sizeof runs[i].name, "base");
  }
  if (!runs || (w->order[0] && sort_runs(w, runs, nrun)) || validate_runs(w, runs, nrun)) {
    free(runs);
    free(w);
    return NS_EXIT_INPUT;
  }
  char cmd[4200];
  snprintf(cmd, sizeof cmd, "%s", w->out_dir);
  for (char *p = cmd + 1; *p; p++)
    if (*p == '/') *p = 0, mkdir(cmd, 0777), *p = '/';
  if (mkdir(cmd, 0777) && errno != EEXIST) {
    fprintf(stderr, "nervesim sweep: cannot create %s: %s\n", w->out_dir, strerror(errno));
    free(runs), free(w);
    return NS_EXIT_IO;
  }
  char exe[4096];
  ssize_t el = readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (el > 0) exe[el] = 0;
  else snprintf(exe, sizeof exe, "%s", self);
  printf("sweep %s: %d scenes, %d at a time, %d thread(s) each, into %s\n", path, nrun, jobs,
         threads, w->out_dir);
  ckpt_signals_install(0); /* no SA_RESTART: wait() returns so the stop is passed on */
  int running = 0, next = 0, done = 0, failed = 0, skipped = 0, stopped = 0, interrupted = 0;
  pid_t pids[64] = {0};
  int slot_run[64];
  double slot_t0[64], t0 = ns_wtime();
  while (next < nrun || running > 0) {
    while (running < jobs && next < nrun && !stopped) {
      Run *r = &runs[next];
      char out[4700], log[4700], ckpt[4800];
      snprintf(out, sizeof out, "%s/%s.h5", w->out_dir, r->name);
      snprintf(log, sizeof log, "%s/%s.log", w->out_dir, r->name);
      if (access(out, F_OK) == 0) { /* only a complete output has this name */
        printf("[%d/%d] %s: complete, skipped\n", ++done, nrun, r->name);
        skipped++, next++;
        continue;
      }
      ckpt_path_for(out, ckpt, sizeof ckpt);
      int resume = access(ckpt, F_OK) == 0;
      if (resume && !dry) printf("[%d/%d] %s: resuming from %s\n", done + 1, nrun, r->name, ckpt);
      const char *args[512];
      run_args(w, r, exe, out, threads, resume ? ckpt : NULL, every, args, 500);
      if (dry) {
        for (int k = 0; args[k]; k++) printf("%s%s", k ? " " : "", args[k]);
        printf("\n");
        next++, done++;
        continue;
      }
      int slot = 0;
      while (pids[slot]) slot++;
      fflush(stdout);
      pid_t pid = fork();
      if (pid == 0) {
        FILE *lf = freopen(log, "w", stdout);
        if (lf) dup2(fileno(stdout), STDERR_FILENO);
        execv(exe, (char *const *)args);
        _exit(127);
      }
      pids[slot] = pid, slot_run[slot] = next, slot_t0[slot] = ns_wtime();
      running++, next++;
    }
    if (running == 0) break;
    int status;
    pid_t pid = wait(&status);
    int sig = ckpt_stop_signal(0);
    if (sig && !stopped) { /* pass it on: each running scene saves a checkpoint and stops */
      stopped = sig;
      printf("sweep: %s: stopping; waiting for %d running scene(s) to save checkpoints\n",
             ckpt_signal_name(sig), running);
      for (int s = 0; s < 64; s++)
        if (pids[s]) kill(pids[s], sig);
    }
    if (pid < 0) continue; /* interrupted by the signal */
    for (int s = 0; s < 64; s++)
      if (pids[s] == pid) {
        int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        char out[4700], ckpt[4800];
        snprintf(out, sizeof out, "%s/%s.h5", w->out_dir, runs[slot_run[s]].name);
        ckpt_path_for(out, ckpt, sizeof ckpt);
        /* stopped with its state saved (killed outright it has no checkpoint: a failure) */
        int stop = ckpt_stop_exit(code) && access(ckpt, F_OK) == 0;
        printf("[%d/%d] %s: %s (%.1f s)%s\n", ++done, nrun, runs[slot_run[s]].name,
               code == 0 ? "ok" : stop ? "interrupted" : "FAILED", ns_wtime() - slot_t0[s],
               code == 0 ? "" : stop ? "; its checkpoint is resumed when the sweep runs again"
                                     : "; see its .log beside the output");
        failed += code && !stop;
        interrupted += stop;
        pids[s] = 0;
        running--;
      }
  }
  int left = nrun - done;
  printf("sweep: %d run, %d skipped, %d failed, %d interrupted, %d not started, %.1f s\n",
         done - skipped - failed - interrupted, skipped, failed, interrupted, left,
         ns_wtime() - t0);
  if (!dry && write_combined(w, runs, nrun)) {
    fprintf(stderr, "nervesim sweep: cannot write %s/summary.csv\n", w->out_dir);
    failed++;
  }
  free(runs);
  free(w);
  if (failed) return NS_EXIT_NUMERIC;
  return stopped ? 128 + stopped : interrupted || left ? 128 + SIGINT : 0;
}
