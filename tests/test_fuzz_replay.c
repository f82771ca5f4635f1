/* The fuzz corpora replayed through their fuzz targets in the normal suite (and under ASan +
 * UBSan with make SANITIZE=1 check): tests/fuzz/cli_corpus through tests/fuzz/fuzz_cli.c,
 * tests/fuzz/corpus through tests/fuzz/fuzz_scene.c, tests/fuzz/sweep_corpus through
 * tests/fuzz/fuzz_sweep.c and tests/fuzz/ckpt_corpus (real checkpoints) through
 * tests/fuzz/fuzz_ckpt.c. Every input the fuzzers found a bug with
 * is kept there, so a fixed bug that comes back fails here (a crash, a sanitizer report, a
 * leak under ASan) without clang or libFuzzer. */
#include "ns_test.h"

#include <dirent.h>
#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define LLVMFuzzerTestOneInput fuzz_cli_one
#include "fuzz/fuzz_cli.c"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_scene_one
#include "fuzz/fuzz_scene.c"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_sweep_one
#include "fuzz/fuzz_sweep.c"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_ckpt_one
#include "fuzz/fuzz_ckpt.c"
#undef LLVMFuzzerTestOneInput

typedef struct {
  char *data;
  size_t size;
  char name[256];
} Input;

/* Every regular file of dir (at most 1 MiB of each, the fuzzers' -max_len). */
static int read_corpus(const char *dir, Input **out) {
  DIR *d = opendir(dir);
  assert_non_null(d);
  int n = 0, cap = 0;
  *out = NULL;
  for (struct dirent *e; (e = readdir(d));) {
    if (e->d_name[0] == '.') continue;
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
    FILE *f = fopen(path, "rb");
    if (!f) continue;
    if (n == cap) *out = realloc(*out, (size_t)(cap = cap ? 2 * cap : 64) * sizeof **out);
    Input *in = &(*out)[n++];
    in->data = malloc(1 << 20);
    in->size = fread(in->data, 1, 1 << 20, f);
    snprintf(in->name, sizeof in->name, "%s", e->d_name);
    fclose(f);
  }
  closedir(d);
  return n;
}

static void replay(const char *dir, int (*one)(const uint8_t *, size_t)) {
  Input *in;
  int n = read_corpus(dir, &in);
  assert_true(n > 0);
  fflush(stdout);
  int saved = dup(STDOUT_FILENO), null = open("/dev/null", O_WRONLY);
  for (int i = 0; i < n; i++) {
    dup2(null, STDOUT_FILENO); /* help texts, key tables, info reports */
    one((const uint8_t *)in[i].data, in[i].size);
    fflush(stdout);
    dup2(saved, STDOUT_FILENO);
    free(in[i].data);
  }
  close(null), close(saved);
  printf("  %s: %d inputs replayed\n", dir, n);
  free(in);
}

static void test_cli_corpus(void **st) {
  (void)st;
  replay("tests/fuzz/cli_corpus", fuzz_cli_one);
}

static void test_scene_corpus(void **st) {
  (void)st;
  replay("tests/fuzz/corpus", fuzz_scene_one);
}

static void test_sweep_corpus(void **st) {
  (void)st;
  replay("tests/fuzz/sweep_corpus", fuzz_sweep_one);
}

static void test_ckpt_corpus(void **st) {
  (void)st;
  replay("tests/fuzz/ckpt_corpus", fuzz_ckpt_one);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_scene_corpus),
      cmocka_unit_test(test_cli_corpus),
      cmocka_unit_test(test_sweep_corpus),
      cmocka_unit_test(test_ckpt_corpus),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
