/* Scene parsing: good files, overrides, every class of bad input, round trip. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "nervesim/scene.h"

static int load(Scene *s, const char *text, NsError *e) {
  scene_defaults(s);
  memset(e, 0, sizeof *e);
  return scene_load_string(s, text, e);
}

static void assert_contains(const char *msg, const char *needle) {
  if (!strstr(msg, needle)) fail_msg("message '%s' lacks '%s'", msg, needle);
}

static void test_defaults_match_table(void **st) {
  (void)st;
  Scene s;
  scene_defaults(&s);
  assert_string_equal(s.scene.name, "default");
  assert_true(s.bundle.diameter_um == 0.7);
  assert_int_equal(s.bundle.rows, 2);
  assert_int_equal(s.load.type, NS_LOAD_NONE);
  assert_true(s.load.on_ms == 2 && s.load.off_ms == 67);
  assert_int_equal(scene_validate(&s, &(NsError){{0}}), 0);
  size_t n;
  const NsKey *k = scene_keys(&n);
  assert_true(n > 20 && n < 512);
  for (size_t i = 0; i < n; i++) {
    assert_non_null(k[i].doc);
    assert_true(strlen(k[i].doc) > 5);
    assert_ptr_equal(scene_key_find(k[i].section, k[i].key), &k[i]);
  }
}

static void test_good_file_and_override(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_equal(load(&s, "; comment\n# comment\n[bundle]\ndiameter_um = 1.4 ; inline\n"
                            "fibre_type = myelinated\n[load]\ntype = stretch\nstretch_percent = 30\n",
                       &e), 0);
  assert_true(s.bundle.diameter_um == 1.4);
  assert_int_equal(s.bundle.fibre_type, NS_FIBRE_MYELINATED);
  assert_int_equal(scene_set(&s, "load.stretch_percent=60", &e), 0);
  assert_true(s.load.stretch_percent == 60);
  assert_int_equal(scene_set(&s, "output.xdmf = false", &e), 0);
  assert_int_equal(s.output.xdmf, 0);
  assert_int_equal(scene_validate(&s, &e), 0);
}

static void test_unknown_key_suggests(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_not_equal(load(&s, "[bundle]\ndiamter_um = 1\n", &e), 0);
  assert_contains(e.msg, "<string>:2");
  assert_contains(e.msg, "diamter_um");
  assert_contains(e.msg, "did you mean bundle.diameter_um");
  assert_int_not_equal(load(&s, "[bundel]\ndiameter_um = 1\n", &e), 0);
  assert_contains(e.msg, "unknown section [bundel]");
  assert_contains(e.msg, "[bundle]");
  /* A key in the wrong section points to the right one. */
  assert_int_not_equal(load(&s, "[bundle]\npressure_kPa = 25\n", &e), 0);
  assert_contains(e.msg, "load.pressure_kPa");
  assert_int_not_equal(scene_set(&s, "load.presure_kPa=25", &e), 0);
  assert_contains(e.msg, "load.pressure_kPa");
}

static void test_bad_values(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_not_equal(load(&s, "[bundle]\ndiameter_um = 0.7um\n", &e), 0);
  assert_contains(e.msg, "diameter_um");
  assert_contains(e.msg, "0.7um");
  assert_contains(e.msg, "unit is in the key name");
  assert_int_not_equal(load(&s, "[bundle]\ndiameter_um = -1\n", &e), 0);
  assert_contains(e.msg, "out of range");
  assert_contains(e.msg, "[0.001, 10000]");
  assert_int_not_equal(load(&s, "[bundle]\nrows = 2.5\n", &e), 0);
  assert_contains(e.msg, "integer");
  assert_int_not_equal(load(&s, "[bundle]\nsize = huge\n", &e), 0);
  assert_contains(e.msg, "small|big");
  assert_int_not_equal(load(&s, "[output]\nxdmf = maybe\n", &e), 0);
  assert_contains(e.msg, "true or false");
  assert_int_not_equal(load(&s, "[scene]\nt_end_ms = nan\n", &e), 0);
  assert_int_not_equal(load(&s, "[scene]\nt_end_ms = 1e999\n", &e), 0);
  assert_int_not_equal(load(&s, "[scene]\nname = a/b\n", &e), 0);
  assert_contains(e.msg, "name");
  assert_int_not_equal(load(&s, "[grid]\nx_edges_um = 0, 1; 2\n", &e), 0);
}

static void test_syntax_duplicates_long_lines(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_not_equal(load(&s, "[bundle\ndiameter_um = 1\n", &e), 0);
  assert_contains(e.msg, "syntax error");
  assert_int_not_equal(load(&s, "[bundle]\nthis line has no equals sign\n", &e), 0);
  assert_contains(e.msg, ":2:");
  assert_int_not_equal(load(&s, "[bundle]\nrows = 2\nrows = 3\n", &e), 0);
  assert_contains(e.msg, "twice");
  char buf[600] = "[grid]\nx_edges_um = 0";
  for (int i = 1; i < 100; i++) snprintf(buf + strlen(buf), sizeof buf - strlen(buf), ",%d", i);
  assert_int_not_equal(load(&s, buf, &e), 0);
  assert_contains(e.msg, "longer than");
  /* Lists continue on indented lines. */
  assert_int_equal(load(&s, "[grid]\nx_edges_um = 0, 1,\n  2, 3\n", &e), 0);
  assert_int_equal(s.grid.x_edges_um.n, 4);
  assert_true(s.grid.x_edges_um.v[3] == 3);
  /* Nothing changes on error. */
  Scene before;
  scene_defaults(&before);
  Scene after = before;
  assert_int_not_equal(scene_load_string(&after, "[bundle]\nrows = 3\ncols = x\n", &e), 0);
  assert_memory_equal(&before, &after, sizeof before);
}

static void test_contradictions(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_equal(load(&s, "[load]\non_ms = 50\noff_ms = 10\n", &e), 0);
  assert_int_not_equal(scene_validate(&s, &e), 0);
  assert_contains(e.msg, "off_ms");
  assert_int_equal(load(&s, "[load]\npressure_kPa = 25\n", &e), 0);
  assert_int_not_equal(scene_validate(&s, &e), 0);
  assert_contains(e.msg, "type is not pressure");
  assert_int_equal(load(&s, "[load]\ntype = stretch\n", &e), 0);
  assert_int_not_equal(scene_validate(&s, &e), 0);
  assert_contains(e.msg, "stretch_percent");
  assert_int_equal(load(&s, "[bundle]\nlayout = list\ncentres_um = 1, 2, 3\n", &e), 0);
  assert_int_not_equal(scene_validate(&s, &e), 0);
  assert_contains(e.msg, "pairs");
  assert_int_equal(load(&s, "[grid]\nz_edges_um = 0, 2, 1\n", &e), 0);
  assert_int_not_equal(scene_validate(&s, &e), 0);
  assert_contains(e.msg, "increase");
}

/* Failures return the specific NsStatus (not -1) and a message naming the file/key/value. */
static void test_error_status(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_equal(load(&s, "[bundle]\nrows = x\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "<string>:2");
  assert_contains(e.msg, "[bundle] rows = 'x'");
  assert_int_equal(load(&s, "[bundle\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "<string>:1");
  assert_int_equal(load(&s, "[grid]\nx_edges_um = 0, 1; 2\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "x_edges_um");
  memset(&e, 0, sizeof e);
  assert_int_equal(scene_set(&s, "cable.method=fast", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "[cable] method = 'fast'");
  memset(&e, 0, sizeof e);
  assert_int_equal(scene_set(&s, "no-dot", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "no-dot");
  assert_int_equal(load(&s, "[load]\npressure_kPa = 25\n", &e), NS_OK);
  assert_int_equal(scene_validate(&s, &e), NS_ERR_INPUT);
  assert_contains(e.msg, "pressure_kPa");
  /* files: a missing one and a directory are I/O errors naming the path; NUL bytes are input */
  scene_defaults(&s);
  memset(&e, 0, sizeof e);
  assert_int_equal(scene_load_file(&s, "/nonexistent-dir/x.ini", &e), NS_ERR_IO);
  assert_contains(e.msg, "/nonexistent-dir/x.ini");
  memset(&e, 0, sizeof e);
  assert_int_equal(scene_load_file(&s, "/", &e), NS_ERR_IO);
  assert_contains(e.msg, "/: cannot read scene file");
  char path[] = "/tmp/ns_scene_nul_XXXXXX";
  int fd = mkstemp(path);
  assert_true(fd >= 0);
  FILE *f = fdopen(fd, "wb");
  fwrite("[bundle]\0rows = 2\n", 1, 19, f);
  fclose(f);
  memset(&e, 0, sizeof e);
  assert_int_equal(scene_load_file(&s, path, &e), NS_ERR_INPUT);
  assert_contains(e.msg, path);
  assert_contains(e.msg, "NUL");
  unlink(path);
  /* NULL err is allowed */
  assert_int_equal(scene_set(&s, "bundle.rows=x", NULL), NS_ERR_INPUT);
  assert_int_equal(scene_load_file(&s, "/nonexistent-dir/x.ini", NULL), NS_ERR_IO);
}

/* The printed scene reads back to the same values, bit for bit. */
static void test_round_trip(void **st) {
  (void)st;
  Scene a, b;
  NsError e;
  assert_int_equal(load(&a, "[bundle]\ndiameter_um = 0.123456789012345\nlayout = list\n"
                            "centres_um = 1, 1, 3.3, 1\ndiameters_um = 0.7\n[load]\n"
                            "type = pressure\npressure_kPa = 192\n", &e), 0);
  char *text = NULL;
  size_t len = 0;
  FILE *m = open_memstream(&text, &len);
  scene_print(m, &a);
  fclose(m);
  assert_int_equal(load(&b, text, &e), 0);
  free(text);
  size_t n;
  const NsKey *k = scene_keys(&n);
  char va[2048], vb[2048];
  for (size_t i = 0; i < n; i++) {
    scene_value_text(&a, &k[i], va, sizeof va);
    scene_value_text(&b, &k[i], vb, sizeof vb);
    assert_string_equal(va, vb);
  }
}

/* Write text (len bytes) to a temporary file; the path in path[32]. */
static void temp_file(char *path, const char *text, size_t len) {
  snprintf(path, 32, "/tmp/ns_scene_XXXXXX");
  int fd = mkstemp(path);
  assert_true(fd >= 0);
  assert_true(write(fd, text, len) == (ssize_t)len);
  close(fd);
}

/* LF, CRLF and CR-only line ends give the same scene; an empty or comment-only file is
 * refused, naming it (a CR-only file used to be one comment line: the default scene ran). */
static void test_line_ends_and_empty_files(void **st) {
  (void)st;
  const char *lf = "; c\n[scene]\nname = ends\nt_end_ms = 7\n[stimulus]\nstart_ms = 1,\n  2, 3\n";
  char text[3][256], path[32];
  Scene s[3];
  NsError e;
  for (int v = 0; v < 3; v++) {
    char *w = text[v];
    for (const char *p = lf; *p; p++)
      if (*p != '\n') *w++ = *p;
      else if (v == 0) *w++ = '\n';
      else if (v == 1) *w++ = '\r', *w++ = '\n';
      else *w++ = '\r';
    *w = 0;
    temp_file(path, text[v], strlen(text[v]));
    scene_defaults(&s[v]);
    memset(&e, 0, sizeof e);
    if (scene_load_file(&s[v], path, &e)) fail_msg("line ends %d: %s", v, e.msg);
    unlink(path);
    assert_string_equal(s[v].scene.name, "ends");
    assert_true(s[v].scene.t_end_ms == 7);
    assert_int_equal(s[v].stimulus.start_ms.n, 3);
    assert_int_equal(memcmp(&s[v], &s[0], sizeof s[0]), 0);
  }
  /* the string reader (checkpoints) normalises too */
  assert_int_equal(load(&s[1], text[2], &e), NS_OK);
  assert_string_equal(s[1].scene.name, "ends");
  const char *empties[] = {"", "; only a comment\n", "\n\n  \n", "[scene]\n; no keys\n",
                           "# hash\r; semicolon\r"};
  for (size_t i = 0; i < sizeof empties / sizeof *empties; i++) {
    temp_file(path, empties[i], strlen(empties[i]));
    scene_defaults(&s[0]);
    memset(&e, 0, sizeof e);
    assert_int_equal(scene_load_file(&s[0], path, &e), NS_ERR_INPUT);
    assert_contains(e.msg, path);
    assert_contains(e.msg, "has no keys");
    unlink(path);
  }
  /* a device is refused at once, unread (it used to be read up to 64 MiB of NUL bytes) */
  memset(&e, 0, sizeof e);
  assert_int_equal(scene_load_file(&s[0], "/dev/zero", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "/dev/zero: not a regular file");
}

/* Names are file stems; numbers are decimal; a list has no empty item anywhere, and says which. */
static void test_strict_values(void **st) {
  (void)st;
  Scene s;
  NsError e;
  assert_int_equal(load(&s, "[scene]\nname =\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "file stem");
  assert_int_equal(load(&s, "[scene]\nname = .h5\n", &e), NS_ERR_INPUT);
  assert_int_equal(load(&s, "[scene]\nname = -x\n", &e), NS_ERR_INPUT);
  assert_int_equal(scene_set(&s, "scene.name=", &e), NS_ERR_INPUT);
  assert_int_equal(load(&s, "[scene]\nname = a.b-c_d+1\n", &e), NS_OK);
  const char *bad_numbers[] = {"0x2", "0X1p3", "inf", "nan", "infinity", "1e", ".", "+", "1e+",
                               "1 2", "1e999"};
  for (size_t i = 0; i < sizeof bad_numbers / sizeof *bad_numbers; i++) {
    char t[128];
    snprintf(t, sizeof t, "[scene]\nt_end_ms = %s\n", bad_numbers[i]);
    if (load(&s, t, &e) != NS_ERR_INPUT) fail_msg("t_end_ms = %s accepted", bad_numbers[i]);
    snprintf(t, sizeof t, "[stimulus]\nstart_ms = 1, %s\n", bad_numbers[i]);
    if (load(&s, t, &e) != NS_ERR_INPUT) fail_msg("start_ms = 1, %s accepted", bad_numbers[i]);
    assert_contains(e.msg, "item 2");
  }
  const char *good_numbers[] = {"1", "+1.5", "-0.5e-1", "2.", ".5", "1E2", " 3 "};
  for (size_t i = 0; i < sizeof good_numbers / sizeof *good_numbers; i++) {
    char t[128];
    snprintf(t, sizeof t, "[membrane]\nE_L_mV = %s\n", good_numbers[i]);
    if (load(&s, t, &e)) fail_msg("E_L_mV = %s: %s", good_numbers[i], e.msg);
  }
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = 1, 2,\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "<string>:2: [stimulus] start_ms: item 3 is empty");
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = 1, 2,\n[scene]\nname = x\n", &e),
                   NS_ERR_INPUT);
  assert_contains(e.msg, "<string>:2: [stimulus] start_ms: item 3 is empty");
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = 1,, 2\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "item 2");
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = ,1\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "item 1");
  assert_int_equal(scene_set(&s, "stimulus.start_ms=1,2,", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "item 3");
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = 1\n  2\n", &e), NS_ERR_INPUT);
  assert_contains(e.msg, "does not end with a comma");
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = 1,\n  2,\n  3\n", &e), NS_OK);
  assert_int_equal(s.stimulus.start_ms.n, 3);
  assert_int_equal(load(&s, "[stimulus]\nstart_ms =\n", &e), NS_OK); /* the empty list */
  assert_int_equal(s.stimulus.start_ms.n, 0);
  /* the same key twice, unindented, is a duplicate, not a continuation */
  assert_int_equal(load(&s, "[stimulus]\nstart_ms = 1,\nstart_ms = 2\n", &e), NS_ERR_INPUT);
}

int main(void) {
  const struct CMUnitTest tests[] = {
      cmocka_unit_test(test_defaults_match_table),
      cmocka_unit_test(test_good_file_and_override),
      cmocka_unit_test(test_unknown_key_suggests),
      cmocka_unit_test(test_bad_values),
      cmocka_unit_test(test_syntax_duplicates_long_lines),
      cmocka_unit_test(test_contradictions),
      cmocka_unit_test(test_error_status),
      cmocka_unit_test(test_round_trip),
      cmocka_unit_test(test_line_ends_and_empty_files),
      cmocka_unit_test(test_strict_values),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
