/* libFuzzer target for the sweep file: the input is written as sw.ini and goes through
 * cmd_sweep_check (src/cmd_sweep.c), the part of `nervesim sweep` before anything runs: the
 * scene files' reader, the strict [sweep] / [axis NAME] parser, the scene list, its order and
 * every scene's validation (each scene loaded from its base with the overrides; none run,
 * nothing written). It runs in a private temporary directory holding s.ini (a tiny electrical
 * scene) and base.ini (a copy, the name scenes/paper/study.ini uses), so relative bases the
 * seeds name exist. Built and run by `make fuzz-sweep` (part of `make verify`);
 * tests/test_fuzz_replay.c replays tests/fuzz/sweep_corpus in `make check`. */
#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../../src/cli.h"

static const char *FZS_SCENE =
    "[scene]\nname = s\nt_end_ms = 0.05\n[bundle]\nlayout = list\ncentres_um = 0.7, 0.7\n"
    "diameters_um = 0.7\nlength_um = 4\n[grid]\ncells_per_diameter = 6\nhz_um = 1\n"
    "[stimulus]\nstart_ms = 0.01\nfibre = 1\n[output]\nprobe_interval_ms = 0.01\nxdmf = false\n"
    "[mechanics]\nenabled = false\n";

static char fzs_dir[64];
static int fzs_home = -1;

static void fzs_write(const char *name, const void *p, size_t n) {
  FILE *f = fopen(name, "wb");
  if (!f) abort();
  if (n && fwrite(p, 1, n, f) != n) abort();
  if (fclose(f)) abort();
}

static void fzs_cleanup(void) {
  if (!fzs_dir[0]) return;
  char cmd[128];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", fzs_dir);
  if (system(cmd)) fzs_dir[0] = 0;
}

static void fzs_enter(void) {
  if (fzs_home < 0 && (fzs_home = open(".", O_RDONLY | O_DIRECTORY)) < 0) abort();
  if (fzs_dir[0]) {
    if (chdir(fzs_dir)) abort();
    return;
  }
  snprintf(fzs_dir, sizeof fzs_dir, "/tmp/ns_fuzz_sweep_XXXXXX");
  if (!mkdtemp(fzs_dir) || chdir(fzs_dir)) abort();
  atexit(fzs_cleanup);
  fzs_write("s.ini", FZS_SCENE, strlen(FZS_SCENE));
  fzs_write("base.ini", FZS_SCENE, strlen(FZS_SCENE));
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  fzs_enter();
  fzs_write("sw.ini", data, size);
  cmd_sweep_check("sw.ini");
  fflush(stdout);
  if (fchdir(fzs_home)) abort();
  return 0;
}
