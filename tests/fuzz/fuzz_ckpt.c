/* libFuzzer target for the checkpoint reader. The input is written as c.ckpt.h5 in a private
 * temporary directory and resumed in-process by the real command line,
 *   nervesim run --resume c.ckpt.h5 -o r.h5 --quiet --force
 * (cli_main), which is every call a resume makes: ckpt_open_read (HDF5 open, /checkpoint and
 * its format), ckpt_read_info, the checkpoint's own scene (ckpt_read_scene: the /scene ini text
 * through the scene parser and validation, ckpt_check_scene), the geometry, the modules' state
 * tables (ckpt_table on /state/loop, /state/elec..., the counts checked) and the checksum
 * (ckpt_finish), the step range, the /fields copy. NERVESIM_STOP_AFTER_STEPS=0 stops the
 * resumed run after its first step (which writes r.ckpt.h5, the stop's checkpoint), so an
 * input costs one step whatever t_end it names. -o is given so the output path the checkpoint
 * records is never written to. Seeds (tests/fuzz/ckpt_corpus): real checkpoints of
 * scenes/bundle_electrical.ini --set scene.t_end_ms=0.5 --checkpoint-every-ms 0.2 stopped at
 * steps 1, 41, 81 of 100. Since the checksum covers the whole file (format 2), a mutated
 * file is refused by ckpt_open_read; so inputs of even size are re-sealed first: when the file
 * opens as HDF5 with a /checkpoint group, its checksum attribute is recomputed with
 * ckpt_file_hash, and the mutated scene text, attributes and state reach the reader behind the
 * checksum (as from a faulty writer). Odd sizes go in as they are. Built and run by `make fuzz-ckpt` (part of `make verify`);
 * tests/test_fuzz_replay.c replays the corpus in `make check`. */
#include <fcntl.h>
#include <inttypes.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../../src/cli.h"
#include "nervesim/checkpoint.h"
#include "nervesim/io.h"

static char fzk_dir[64];
static int fzk_home = -1;

static void fzk_cleanup(void) {
  if (!fzk_dir[0]) return;
  char cmd[128];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", fzk_dir);
  if (system(cmd)) fzk_dir[0] = 0;
}

static void fzk_enter(void) {
  if (fzk_home < 0 && (fzk_home = open(".", O_RDONLY | O_DIRECTORY)) < 0) abort();
  if (fzk_dir[0]) {
    if (chdir(fzk_dir)) abort();
    return;
  }
  H5dont_atexit();
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL); /* the re-seal's open of a broken file: no stack */
  snprintf(fzk_dir, sizeof fzk_dir, "/tmp/ns_fuzz_ckpt_XXXXXX");
  if (!mkdtemp(fzk_dir) || chdir(fzk_dir)) abort();
  atexit(fzk_cleanup);
}

/* The hash is taken as ckpt_open_read takes it (io_open_read, /checkpoint and its format read
 * first, then ckpt_file_hash on the read-only file); only a file that hashes is opened to
 * write its checksum. The order matters: HDF5 1.10.8 dies (SEGV in H5A__close under
 * H5Aiterate2) hashing tests/fuzz/ckpt_crashes/hdf5_attr_iterate_segv after a bare H5Fopen,
 * while the reader's sequence refuses it ("cannot read /scene"). */
static void fzk_reseal(void) {
  NsError err;
  hid_t f = io_open_read("c.ckpt.h5", &err);
  if (f < 0) return;
  uint64_t h;
  char fmt[128], hex[32];
  int ok = io_exists(f, "/checkpoint") &&
           !io_read_attr_str(f, "/checkpoint", "format", fmt, sizeof fmt, NULL) &&
           !ckpt_file_hash(f, "c.ckpt.h5", &h, &err);
  H5Fclose(f);
  if (!ok || (f = H5Fopen("c.ckpt.h5", H5F_ACC_RDWR, H5P_DEFAULT)) < 0) return;
  snprintf(hex, sizeof hex, "%016" PRIx64, h);
  io_attr_str(f, "/checkpoint", "checksum", hex, NULL);
  H5Fclose(f);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  fzk_enter();
  FILE *f = fopen("c.ckpt.h5", "wb");
  if (!f) abort();
  if (size && fwrite(data, 1, size, f) != size) abort();
  if (fclose(f)) abort();
  if (size % 2 == 0) fzk_reseal();
  char *argv[] = {"nervesim", "run", "--resume", "c.ckpt.h5", "-o", "r.h5", "--quiet", "--force",
                  "--threads", "1", NULL};
  struct sigaction old[2]; /* cmd_run installs the stop handlers: the fuzzer's come back */
  sigaction(SIGINT, NULL, &old[0]), sigaction(SIGTERM, NULL, &old[1]);
  setenv("NERVESIM_STOP_AFTER_STEPS", "0", 1);
  cli_main(10, argv);
  unsetenv("NERVESIM_STOP_AFTER_STEPS");
  sigaction(SIGINT, &old[0], NULL), sigaction(SIGTERM, &old[1], NULL);
  fflush(stdout);
  /* an HDF5 file or object left open is a leak LeakSanitizer does not see (HDF5 holds it) */
  if (H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL) != 0) abort();
  if (fchdir(fzk_home)) abort();
  return 0;
}
