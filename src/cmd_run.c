/* `nervesim run`: one scene to one output file, with checkpoints and resume. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <getopt.h>
#include <string.h>
#include <unistd.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "cli.h"
#include "nervesim/checkpoint.h"
#include "nervesim/common.h"
#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/output.h"
#include "nervesim/timers.h"
#include "sim.h"

static void run_help(FILE *f) {
  fprintf(f, "usage: nervesim run [options] SCENE.ini\n"
             "       nervesim run [options] --resume CKPT.h5 [SCENE.ini]\n\n"
             "  -s, --set s.k=v  override any scene key (repeatable)\n"
             "  -o, --output OUT.h5  output file (default: <scene.name>.h5); written as\n"
             "                OUT.h5.tmp and renamed when complete; an existing file is kept\n"
             "                unless --force\n"
             "  -f, --force   replace an existing output (only a regular file, or the one a\n"
             "                symbolic link points to; directories, devices, FIFOs are refused)\n"
             "  -t, --threads N  OpenMP threads (default: OMP_NUM_THREADS or all cores)\n"
             "  -q, --quiet   nothing on stdout but errors, no progress\n"
             "  -v, --verbose also print the resolved scene (~130 lines; it is stored in the\n"
             "                output's /scene either way)\n"
             "  --profile     per-module time table at the end\n"
             "  --checkpoint-every-ms T  save the whole state to OUT.ckpt.h5 at every multiple of\n"
             "                T ms of simulated time; SIGINT/SIGTERM/SIGHUP save it too and stop\n"
             "                (within a fraction of a second, also in mid-solve). The\n"
             "                checkpoint is removed when the run completes\n"
             "  --resume CKPT.h5  continue from a checkpoint (same output, bit for bit); SCENE.ini\n"
             "                and --set must give its scene, without SCENE.ini its own scene runs;\n"
             "                -o defaults to the output it was made for\n"
             "  -h, --help    this text\n\n"
             "Progress goes to stderr: one line updated in place on a terminal, otherwise a line\n"
             "at least every 10 s (NERVESIM_HEARTBEAT_S changes the interval); the ETA counts\n"
             "the mechanics work (force evaluations) done and still expected.\n");
}

static void set_threads(int n) {
#ifdef _OPENMP
  if (n > 0) omp_set_num_threads(n);
#else
  (void)n;
#endif
}

static int max_threads(void) {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

enum { RUN_PROFILE = 256, RUN_CKPT, RUN_RESUME };

int cmd_run_parse(int argc, char **argv, RunArgs *c) {
  static const struct option lo[] = {
      {"set", required_argument, NULL, 's'},      {"output", required_argument, NULL, 'o'},
      {"force", no_argument, NULL, 'f'},          {"threads", required_argument, NULL, 't'},
      {"quiet", no_argument, NULL, 'q'},          {"verbose", no_argument, NULL, 'v'},
      {"profile", no_argument, NULL, RUN_PROFILE}, {"help", no_argument, NULL, 'h'},
      {"checkpoint-every-ms", required_argument, NULL, RUN_CKPT},
      {"resume", required_argument, NULL, RUN_RESUME}, {NULL, 0, NULL, 0}};
  memset(c, 0, sizeof *c);
  cli_opt_begin();
  int o;
  while ((o = cli_getopt(argc, argv, "s:o:ft:qvh", lo)) != -1) {
    switch (o) {
    case 1:
      if (cli_operand("run", &c->a.scene_path, optarg, "the scene")) return NS_EXIT_USAGE;
      break;
    case 's':
      if (cli_add_set(&c->a, optarg)) return NS_EXIT_USAGE;
      break;
    case 'o': c->out = optarg; break;
    case 'f': c->force = 1; break;
    case 't':
      if (cli_parse_int("--threads", optarg, 1, 1024, &c->threads)) return NS_EXIT_USAGE;
      break;
    case 'q': c->quiet = 1; break;
    case 'v': c->verbose = 1; break;
    case 'h': return run_help(stdout), NS_EXIT_OK;
    case RUN_PROFILE: c->profile = 1; break;
    case RUN_CKPT:
      if (cli_parse_ms("--checkpoint-every-ms", optarg, &c->every_ms)) return NS_EXIT_USAGE;
      break;
    case RUN_RESUME: c->resume = optarg; break;
    default: return NS_EXIT_USAGE; /* '?': printed */
    }
  }
  for (; optind < argc; optind++)
    if (cli_operand("run", &c->a.scene_path, argv[optind], "the scene")) return NS_EXIT_USAGE;
  if (!c->a.scene_path && !c->resume) return run_help(stderr), NS_EXIT_USAGE;
  return CLI_GO;
}

/* The scene of a resume: SCENE.ini + --set, or the checkpoint's own + --set; either way it
 * must be the checkpoint's scene. Prints the error and returns an exit code. */
static int resume_scene(const RunArgs *c, hid_t ck, Scene *s) {
  NsError err = {{0}};
  if (c->a.scene_path) {
    int rc = cli_load_scene(&c->a, s);
    if (rc) return rc;
  } else {
    if (ckpt_read_scene(ck, c->resume, s, &err)) goto bad;
    for (int i = 0; i < c->a.nsets; i++)
      if (scene_set(s, c->a.sets[i], &err)) goto bad;
    if (scene_validate(s, &err)) goto bad;
  }
  if (!ckpt_check_scene(ck, c->resume, s, &err)) return 0;
bad:
  fprintf(stderr, "nervesim: %s\n", err.msg);
  return NS_EXIT_INPUT;
}

/* A checkpoint beside the output belongs to an unfinished run: never replaced silently. */
static int check_old_checkpoint(const RunArgs *c, const char *ckpt) {
  if (c->force || access(ckpt, F_OK) || (c->resume && ckpt_same_file(ckpt, c->resume))) return 0;
  fprintf(stderr, "nervesim: %s: a checkpoint of an unfinished run exists; continue it with "
          "--resume %s, or use --force to start over (it will be replaced)\n", ckpt, ckpt);
  return NS_EXIT_IO;
}

/* Shell-quoted when it holds anything but safe characters, so the printed command runs. */
static void put_arg(FILE *f, const char *a) {
  if (*a && strspn(a, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_./+=:,@%-") == strlen(a)) {
    fprintf(f, " %s", a);
    return;
  }
  fputs(" '", f);
  for (; *a; a++)
    if (*a == '\'') fputs("'\\''", f);
    else fputc(*a, f);
  fputc('\'', f);
}

static int report_stop(const RunArgs *c, const char *self, const char *out, const SimResult *res,
                       const char *ckpt) {
  char of[32] = ""; /* adaptive steps: the count is not known before the end */
  if (res->steps > 0) snprintf(of, sizeof of, " of %ld", res->steps);
  fprintf(stderr, "%snervesim: stopped by %s at t = %.6g ms (step %ld%s); the state is "
          "saved in %s and no output was written\nnervesim: resume with:", c->quiet ? "" : "\n",
          ckpt_signal_name(res->stop_signal), res->t_ms, res->step, of, ckpt);
  put_arg(stderr, self);
  fputs(" run --resume", stderr);
  put_arg(stderr, ckpt);
  fputs(" -o", stderr);
  put_arg(stderr, out);
  if (c->every_ms > 0) fprintf(stderr, " --checkpoint-every-ms %.17g", c->every_ms);
  if (c->threads) fprintf(stderr, " --threads %d", c->threads);
  fputc('\n', stderr);
  return 128 + res->stop_signal;
}

/* io_check_output_path, printing the refusal (an exit code) or that a link was resolved. */
static int check_path(const char *path, int force, const char *what, char *res, size_t len) {
  NsError err = {{0}};
  int link;
  int rc = io_check_output_path(path, force, what, res, len, &link, &err);
  if (rc) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    return cli_exit_code(rc);
  }
  if (link)
    fprintf(stderr, "nervesim: %s is a symbolic link: the %s is written to its target %s\n", path,
            what, res);
  return 0;
}

void cmd_run_setup_free(RunSetup *r) {
  if (r->ck >= 0) H5Fclose(r->ck);
  r->ck = H5I_INVALID_HID;
}

int cmd_run_setup(RunArgs *c, RunSetup *r) {
  NsError err = {{0}};
  int rc;
  r->ck = H5I_INVALID_HID;
  r->ck_out[0] = 0;
  if (c->resume) {
    if ((r->ck = ckpt_open_read(c->resume, &err)) < 0) {
      fprintf(stderr, "nervesim: %s\n", err.msg);
      return NS_EXIT_INPUT;
    }
    long step;
    double t_ck;
    ckpt_read_info(r->ck, r->ck_out, sizeof r->ck_out, &step, &t_ck);
    if ((rc = resume_scene(c, r->ck, &r->s))) return rc;
    if (!c->out && r->ck_out[0]) c->out = r->ck_out;
    if (!c->quiet) printf("# resuming from %s (t = %.6g ms, step %ld)\n", c->resume, t_ck, step);
  } else if ((rc = cli_load_scene(&c->a, &r->s))) {
    return rc;
  }
  if (!c->out) {
    snprintf(r->default_out, sizeof r->default_out, "%s.h5", r->s.scene.name);
    c->out = r->default_out;
  }
  if ((rc = check_path(c->out, c->force, "output", r->out, sizeof r->out))) return rc;
  c->out = r->out;
  if (r->s.output.xdmf) {
    char x[4200], xr[4200];
    output_xdmf_path(c->out, x, sizeof x);
    if ((rc = check_path(x, 1, "XDMF sidecar", xr, sizeof xr))) return rc;
  }
  char ck[4200];
  ckpt_path_for(c->out, ck, sizeof ck);
  if ((rc = check_path(ck, 1, "checkpoint", r->ckpt, sizeof r->ckpt))) return rc;
  return check_old_checkpoint(c, r->ckpt);
}

/* Room for the output on its file system: refused when the free space is below the size
 * estimate (a lower bound: the run could not finish; --force does not change that, the file
 * it replaces stays until the new one is complete), a warning when below twice that.
 * 0 or an exit code (printed). */
static int check_space(const char *out, const Scene *s, const Geometry *g) {
  double need = output_size_estimate(s, g), avail = io_free_bytes(out);
  if (avail < 0) return 0; /* unknown */
  if (avail < need) {
    fprintf(stderr, "nervesim: %s: not enough free space: the output needs at least %.0f "
            "bytes (%.1f MiB), its file system has %.0f bytes (%.1f MiB) free; free some space "
            "or write elsewhere\n", out, need, need / 1048576.0, avail, avail / 1048576.0);
    return NS_EXIT_IO;
  }
  if (avail < 2 * need)
    fprintf(stderr, "nervesim: warning: %s: little free space: the output needs at least %.0f "
            "bytes (%.1f MiB, more with probes and checkpoints), its file system has %.0f "
            "bytes (%.1f MiB) free\n", out, need, need / 1048576.0, avail, avail / 1048576.0);
  return 0;
}

/* After an I/O error: what became of the output. */
static void not_written(const char *out) {
  fprintf(stderr, "nervesim: %s was not written (no temporary file is left)%s\n", out,
          access(out, F_OK) ? "" : "; the earlier file there is unchanged");
}

int cmd_run(const RunArgs *cp, const char *self) {
  ckpt_signals_install(1); /* early: a stop during setup is honoured after the first step */
  double t0 = ns_wtime();
  RunArgs c = *cp;
  RunSetup su;
  int rc = cmd_run_setup(&c, &su);
  if (rc) goto done;
  set_threads(c.threads);
  const Scene *sp = &su.s;
  const char *ckpt = su.ckpt;
  hid_t ck = su.ck;
  NsError err = {{0}};
  if (!c.quiet) {
    printf("# nervesim %s (commit %s), %d thread(s), scene %s, output %s\n", NS_VERSION,
           ns_build_commit(), max_threads(), sp->scene.name, c.out);
    if (c.verbose) {
      printf("# resolved scene:\n");
      scene_print(stdout, sp);
      printf("\n");
    }
    fflush(stdout);
  }
  NsTimers timers = {0};
  Geometry g;
  int tg = ns_timer_id(&timers, "geometry");
  ns_timer_start(&timers, tg);
  if ((rc = geometry_create(&g, sp, &err))) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    rc = cli_exit_code(rc);
    goto done;
  }
  ns_timer_stop(&timers, tg);
  if ((rc = sim_check(sp, &g, &err))) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    geometry_destroy(&g);
    rc = cli_exit_code(rc);
    goto done;
  }
  if ((rc = check_space(c.out, sp, &g))) {
    geometry_destroy(&g);
    goto done;
  }
  if (!c.quiet) sim_describe(stdout, sp, &g);
  NsH5 h;
  if ((rc = io_create(&h, c.out, c.force, &err))) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    if (rc == NS_ERR_IO) not_written(c.out);
    geometry_destroy(&g);
    rc = cli_exit_code(rc);
    goto done;
  }
  NsSummary sum;
  summary_init(&sum, g.bundle.nfibre);
  output_geometry_summary(&sum, &g);
  SimOptions so = {.quiet = c.quiet, .timers = &timers, .report = c.quiet && !c.profile ? NULL : stdout,
                   .ckpt_path = ckpt,
                   .ckpt_every_ms = c.every_ms, .out_path = c.out, .resume = ck,
                   .resume_path = c.resume};
  SimResult res;
  rc = sim_run(sp, &g, h.file, &sum, &so, &res, &err);
  int to = ns_timer_id(&timers, "output");
  ns_timer_start(&timers, to);
  if (!rc) rc = output_write_scene(h.file, sp, &err); /* err names the file and dataset */
  if (!rc) rc = output_write_geometry(h.file, &g, &err);
  if (!rc) rc = output_write_summary(h.file, &sum, &err);
  if (!rc) rc = output_finish(h.file, sp, &err); /* root attributes, dimension scales */
  int xdmf = !rc && sp->output.xdmf;
  if (xdmf && output_write_xdmf(c.out, h.file, &g, &err)) rc = NS_ERR_IO;
  if (!rc && io_commit(&h, &err)) rc = NS_ERR_IO;
  int committed = !rc;
  if (rc) { /* nothing replaced: the temporary files go, an earlier output stays as it was */
    io_abort(&h);
    if (xdmf) output_abort_xdmf(c.out);
  } else if (xdmf && output_commit_xdmf(c.out, &err)) {
    rc = NS_ERR_IO;
  }
  ns_timer_stop(&timers, to);
  summary_free(&sum);
  geometry_destroy(&g);
  if (rc == NS_INTERRUPTED) {
    rc = report_stop(&c, self, c.out, &res, ckpt);
  } else if (rc) {
    fprintf(stderr, "nervesim: %s\n", err.msg);
    if (rc == NS_ERR_IO && !committed) not_written(c.out);
    if (res.ckpt) /* a fault: the last good state stays where it is */
      fprintf(stderr, "nervesim: the last good checkpoint (t = %.6g ms) is kept in %s\n",
              res.ckpt_t_ms, res.ckpt);
    rc = cli_exit_code(rc);
  } else {
    unlink(ckpt); /* the run it belonged to is complete (and a crash's leftover temporary) */
    char tmp[4300];
    snprintf(tmp, sizeof tmp, "%s.tmp", ckpt);
    unlink(tmp);
    if (!c.quiet) printf("wrote %s\n", c.out);
    if (c.profile) ns_timers_print(stdout, &timers, ns_wtime() - t0);
  }
done:
  cmd_run_setup_free(&su);
  return rc;
}
