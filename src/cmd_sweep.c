/* `nervesim sweep`: the cartesian product of the [axis NAME] sections over a base scene, each
 * level a set of overrides; runs them as child processes (-j at a time), skips outputs that
 * exist (outputs appear only when complete), resumes scenes that left a checkpoint (an
 * interrupted run), writes one combined summary.csv. SIGINT/SIGTERM/SIGHUP stop launching, are
 * passed on to the running scenes' process groups (each saves a checkpoint) and the sweep waits
 * for them. Each scene runs in its own process group and gets SIGTERM when the sweep dies
 * (PR_SET_PDEATHSIG: a SIGKILLed sweep leaves no scene running on). A scene holds OUT/NAME.lock
 * (flock, with its PID) while it runs: a second sweep over the same directory reports it as
 * running elsewhere instead of colliding with it. Exit codes: sweep_help. */
#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "cli.h"
#include "nervesim/checkpoint.h"
#include "nervesim/io.h"
#include "nervesim/timers.h"
#include "sweep_plan.h"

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
             "overrides (an indented line continues set or a level). Every combination is one\n"
             "scene, named <label>_<label>_...; outputs that exist are complete (written\n"
             "atomically) and are skipped; a scene that left a checkpoint (OUT.ckpt.h5:\n"
             "interrupted) is resumed from it. --checkpoint-every-ms is passed to every scene.\n"
             "Each attempt logs to DIR/NAME.log, then NAME.1.log, NAME.2.log, ... (kept).\n"
             "A running scene holds DIR/NAME.lock: a second sweep over DIR reports it as running\n"
             "elsewhere. SIGINT/SIGTERM/SIGHUP stop the sweep: running scenes save checkpoints,\n"
             "and running the sweep again resumes them; if the sweep is killed outright its\n"
             "scenes get SIGTERM (and checkpoint) too.\n\n"
             "exit codes (the first that applies): 2 bad sweep file or an invalid scene (nothing\n"
             "run); 3 the sweep's own I/O failed (out_dir, a lock or log, summary.csv); 6 one or\n"
             "more scenes could not run (their run exited 1, 2, 3, 5, or crashed); 4 one or more\n"
             "scenes failed numerically (their run exited 4); 7 one or more scenes are running\n"
             "in another process (rerun when it ends); 128+N stopped by signal N or scenes\n"
             "interrupted (rerun resumes); 0 every scene is complete.\n");
}

enum { SWEEP_EXIT_SCENE_ERROR = 6, SWEEP_EXIT_BUSY = 7 };

static volatile sig_atomic_t got_hup;
static void on_hup(int sig) { got_hup = sig; }

/* OUT/NAME.lock: flock'ed by the scene's process for its lifetime (the descriptor is inherited
 * over exec), holding its PID for messages. 0: locked, fd open (the caller passes it to the
 * child and closes its copy); 1: held by a live process, *holder its PID; -1: error (printed). */
static int take_lock(const char *lock, int *fd, long *holder, int *stale, long *stale_pid) {
  *stale = 0;
  *fd = open(lock, O_RDWR | O_CREAT, 0644);
  if (*fd < 0) {
    fprintf(stderr, "nervesim sweep: cannot create the scene lock %s: %s\n", lock,
            strerror(errno));
    return -1;
  }
  char buf[32] = "";
  ssize_t n = pread(*fd, buf, sizeof buf - 1, 0);
  buf[n > 0 ? n : 0] = 0;
  long pid = strtol(buf, NULL, 10);
  if (flock(*fd, LOCK_EX | LOCK_NB)) {
    int e = errno;
    close(*fd);
    *fd = -1;
    if (e == EWOULDBLOCK) {
      *holder = pid;
      return 1;
    }
    fprintf(stderr, "nervesim sweep: cannot lock %s: %s\n", lock, strerror(e));
    return -1;
  }
  if (pid > 0) *stale = 1, *stale_pid = pid; /* a lock file whose process died unlocked */
  char me[32];
  int len = snprintf(me, sizeof me, "%ld\n", (long)getpid());
  if (ftruncate(*fd, 0) || pwrite(*fd, me, (size_t)len, 0) != len) {
    fprintf(stderr, "nervesim sweep: cannot write %s: %s\n", lock, strerror(errno));
    close(*fd);
    *fd = -1;
    return -1;
  }
  return 0;
}

/* The first free attempt log: NAME.log, NAME.1.log, ... (earlier attempts are kept). */
static int open_attempt_log(const char *out_dir, const char *name, char *log, size_t len) {
  for (int a = 0; a < 10000; a++) {
    if (a) snprintf(log, len, "%s/%s.%d.log", out_dir, name, a);
    else snprintf(log, len, "%s/%s.log", out_dir, name);
    int fd = open(log, O_WRONLY | O_CREAT | O_EXCL, 0644);
    if (fd >= 0 || errno != EEXIST) {
      if (fd < 0)
        fprintf(stderr, "nervesim sweep: cannot create the log %s: %s\n", log, strerror(errno));
      return fd;
    }
  }
  fprintf(stderr, "nervesim sweep: %s/%s: 10000 attempt logs exist\n", out_dir, name);
  return -1;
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


int cmd_sweep_check(const char *path) {
  Sweep *w;
  Run *runs;
  int nrun;
  int rc = sweep_plan(path, &w, &runs, &nrun);
  free(runs), free(w);
  return rc;
}

int cmd_sweep(const SweepArgs *c, const char *self) {
  const char *path = c->path, *every = c->every;
  int jobs = c->jobs, threads = c->threads;
  const int dry = c->dry;
  if (!threads) {
    long nc = sysconf(_SC_NPROCESSORS_ONLN);
    threads = nc > jobs ? (int)(nc / jobs) : 1;
  }
  Sweep *w;
  Run *runs;
  int nrun;
  int rc = sweep_plan(path, &w, &runs, &nrun);
  if (rc) return rc;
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
  struct sigaction hup, old_hup;
  memset(&hup, 0, sizeof hup);
  hup.sa_handler = on_hup;
  sigemptyset(&hup.sa_mask);
  if (sigaction(SIGHUP, NULL, &old_hup) == 0 && old_hup.sa_handler != SIG_IGN)
    sigaction(SIGHUP, &hup, NULL);
  const pid_t parent = getpid();
  int running = 0, next = 0, done = 0, skipped = 0, stopped = 0, interrupted = 0;
  int numeric = 0, scene_error = 0, busy = 0, io_error = 0;
  pid_t pids[64] = {0};
  int slot_run[64];
  char slot_log[64][4700];
  double slot_t0[64], t0 = ns_wtime();
  while (next < nrun || running > 0) {
    while (running < jobs && next < nrun && !stopped) {
      Run *r = &runs[next];
      char out[4700], log[4700], ckpt[4800], lock[4700];
      snprintf(out, sizeof out, "%s/%s.h5", w->out_dir, r->name);
      snprintf(lock, sizeof lock, "%s/%s.lock", w->out_dir, r->name);
      if (access(out, F_OK) == 0) { /* only a complete output has this name */
        printf("[%d/%d] %s: complete, skipped\n", ++done, nrun, r->name);
        skipped++, next++;
        continue;
      }
      int lfd = -1, stale = 0;
      long holder = 0, stale_pid = 0;
      if (!dry) {
        int lk = take_lock(lock, &lfd, &holder, &stale, &stale_pid);
        if (lk) {
          if (lk > 0) {
            printf("[%d/%d] %s: running elsewhere (PID %ld holds %s), not started\n", ++done,
                   nrun, r->name, holder, lock);
            busy++;
          } else {
            printf("[%d/%d] %s: could not start (no lock)\n", ++done, nrun, r->name);
            io_error++;
          }
          next++;
          continue;
        }
        if (stale)
          printf("[%d/%d] %s: stale lock %s (PID %ld is no longer running it) taken over\n",
                 done + 1, nrun, r->name, lock, stale_pid);
      }
      ckpt_path_for(out, ckpt, sizeof ckpt);
      int resume = access(ckpt, F_OK) == 0; /* checked under the lock */
      if (resume && !dry) printf("[%d/%d] %s: resuming from %s\n", done + 1, nrun, r->name, ckpt);
      const char *args[512];
      sweep_run_args(w, r, exe, out, threads, resume ? ckpt : NULL, every, args, 500);
      if (dry) {
        for (int k = 0; args[k]; k++) printf("%s%s", k ? " " : "", args[k]);
        printf("\n");
        next++, done++;
        continue;
      }
      int logfd = open_attempt_log(w->out_dir, r->name, log, sizeof log);
      if (logfd < 0) {
        printf("[%d/%d] %s: could not start (no log)\n", ++done, nrun, r->name);
        unlink(lock), close(lfd);
        io_error++, next++;
        continue;
      }
      int slot = 0;
      while (pids[slot]) slot++;
      fflush(stdout);
      fflush(stderr);
      pid_t pid = fork();
      if (pid == 0) {
        setpgid(0, 0); /* its own group: the sweep stops it and whatever it starts as one */
        prctl(PR_SET_PDEATHSIG, SIGTERM); /* the sweep dies (even by SIGKILL): checkpoint, stop */
        if (getppid() != parent) _exit(128 + SIGTERM); /* it died before prctl took effect */
        char me[32];
        int len = snprintf(me, sizeof me, "%ld\n", (long)getpid());
        if (ftruncate(lfd, 0) || pwrite(lfd, me, (size_t)len, 0) != len) _exit(127);
        dup2(logfd, STDOUT_FILENO);
        dup2(logfd, STDERR_FILENO);
        close(logfd);
        execv(exe, (char *const *)args); /* lfd stays open: the flock lives as long as it */
        fprintf(stderr, "nervesim sweep: cannot execute %s: %s\n", exe, strerror(errno));
        _exit(127);
      }
      close(logfd);
      close(lfd);
      if (pid < 0) {
        fprintf(stderr, "nervesim sweep: cannot start %s: %s\n", r->name, strerror(errno));
        unlink(lock);
        printf("[%d/%d] %s: could not start (fork failed)\n", ++done, nrun, r->name);
        scene_error++, next++;
        continue;
      }
      setpgid(pid, pid); /* also here: no window in which a group kill misses it */
      pids[slot] = pid, slot_run[slot] = next, slot_t0[slot] = ns_wtime();
      snprintf(slot_log[slot], sizeof slot_log[slot], "%s", log);
      running++, next++;
    }
    if (running == 0) break;
    int status;
    pid_t pid = wait(&status);
    int sig = ckpt_stop_signal(0);
    if (!sig && got_hup) sig = SIGHUP;
    if (sig && !stopped) { /* pass it on: each running scene saves a checkpoint and stops */
      stopped = sig;
      printf("sweep: %s: stopping; waiting for %d running scene(s) to save checkpoints\n",
             sig == SIGHUP ? "SIGHUP" : ckpt_signal_name(sig), running);
      for (int s = 0; s < 64; s++) /* a scene checkpoints on SIGINT or SIGTERM */
        if (pids[s]) kill(-pids[s], sig == SIGHUP ? SIGTERM : sig);
    }
    if (pid < 0) continue; /* interrupted by the signal */
    for (int s = 0; s < 64; s++)
      if (pids[s] == pid) {
        int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        char out[4700], ckpt[4800], lock[4700];
        const char *name = runs[slot_run[s]].name;
        snprintf(out, sizeof out, "%s/%s.h5", w->out_dir, name);
        snprintf(lock, sizeof lock, "%s/%s.lock", w->out_dir, name);
        ckpt_path_for(out, ckpt, sizeof ckpt);
        /* stopped with its state saved (killed outright it has no checkpoint: a failure) */
        int stop = ckpt_stop_exit(code) && access(ckpt, F_OK) == 0;
        const char *what = code == 0 ? "ok" : stop ? "interrupted"
                           : code == NS_EXIT_NUMERIC ? "FAILED (numerical trouble)"
                           : "FAILED (could not run)";
        printf("[%d/%d] %s: %s (%.1f s)%s%s%s\n", ++done, nrun, name, what,
               ns_wtime() - slot_t0[s],
               code == 0 ? "" : stop ? "; its checkpoint is resumed when the sweep runs again"
                                     : "; see ",
               code == 0 || stop ? "" : slot_log[s], code && !stop && code > 128 ? " (killed)" : "");
        unlink(lock); /* the scene's process, and with it the flock, is gone */
        if (code && !stop) {
          if (code == NS_EXIT_NUMERIC) numeric++;
          else scene_error++;
        }
        interrupted += stop;
        pids[s] = 0;
        running--;
      }
  }
  int left = nrun - done, failed = numeric + scene_error;
  printf("sweep: %d run, %d skipped, %d failed (%d numerically, %d could not run), "
         "%d running elsewhere, %d interrupted, %d not started, %.1f s\n",
         done - skipped - failed - interrupted - busy - io_error, skipped, failed + io_error,
         numeric, scene_error + io_error, busy, interrupted, left, ns_wtime() - t0);
  if (!dry && write_combined(w, runs, nrun)) {
    fprintf(stderr, "nervesim sweep: cannot write %s/summary.csv: %s\n", w->out_dir,
            strerror(errno));
    io_error++;
  }
  free(runs);
  free(w);
  if (io_error) return NS_EXIT_IO;
  if (scene_error) return SWEEP_EXIT_SCENE_ERROR;
  if (numeric) return NS_EXIT_NUMERIC;
  if (busy) return SWEEP_EXIT_BUSY;
  return stopped ? 128 + stopped : interrupted || left ? 128 + SIGINT : 0;
}
