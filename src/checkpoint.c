/* Checkpoint plumbing: field tables to and from HDF5 with a checksum, the checkpoint file's
 * checks, and the stop flag set by SIGINT/SIGTERM. */
#include "nervesim/checkpoint.h"

#include <inttypes.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "nervesim/common.h"

_Static_assert(sizeof(long) == 8 && sizeof(ptrdiff_t) == 8, "CKPT_I64 holds long and ptrdiff_t");

static const size_t SIZE[] = {8, 8, 4, 1};

static void hash_bytes(uint64_t *h, const void *p, size_t n) {
  const unsigned char *b = p;
  for (size_t i = 0; i < n; i++) *h = (*h ^ b[i]) * 1099511628211u;
}

__attribute__((format(printf, 2, 3))) static int fail(CkptIO *io, const char *fmt, ...) {
  if (!io->failed) {
    char m[NS_ERR_MAX / 2];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(m, sizeof m, fmt, ap);
    va_end(ap);
    ns_err(io->err, "%s: %s", io->path, m);
  }
  io->failed = 1;
  return NS_ERR_IO;
}

static int write_field(CkptIO *io, const char *dset, const CkptField *f, const void *buf) {
  switch (f->type) {
  case CKPT_F64: return io_write_f64(io->file, dset, buf, f->count, NULL, NULL);
  case CKPT_I64: return io_write_i64(io->file, dset, buf, f->count, NULL);
  case CKPT_I32: return io_write_i32(io->file, dset, buf, f->count, NULL);
  default: return io_write_u8(io->file, dset, buf, f->count, NULL);
  }
}

static int read_field(CkptIO *io, const char *dset, const CkptField *f, void *buf) {
  const hid_t mem = f->type == CKPT_F64   ? H5T_NATIVE_DOUBLE
                    : f->type == CKPT_I64 ? H5T_NATIVE_INT64
                    : f->type == CKPT_I32 ? H5T_NATIVE_INT32
                                          : H5T_NATIVE_UINT8;
  if (!io_exists(io->file, dset))
    return fail(io, "%s is missing (not a checkpoint of this nervesim version?)", dset);
  hid_t d = H5Dopen2(io->file, dset, H5P_DEFAULT);
  if (d < 0) return fail(io, "cannot open %s (corrupt file?)", dset);
  hid_t sp = H5Dget_space(d);
  hssize_t np = H5Sget_simple_extent_npoints(sp);
  int rc = NS_OK;
  if (np != (hssize_t)f->count)
    rc = fail(io, "%s: expected %zu values, the file has %lld (a checkpoint of another grid "
              "or version?)", dset, f->count, (long long)np);
  else if (np > 0 && H5Dread(d, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) < 0)
    rc = fail(io, "cannot read %s (corrupt file?)", dset);
  H5Sclose(sp);
  H5Dclose(d);
  return rc;
}

/* One field through a contiguous buffer: gathered from the struct before a write, scattered
 * into it after a read. */
static int field_io(CkptIO *io, const char *group, const CkptField *f) {
  char dset[512];
  snprintf(dset, sizeof dset, "%s/%s", group, f->name);
  size_t sz = SIZE[f->type], st = f->stride ? f->stride : sz;
  unsigned char *buf = f->stride ? malloc(f->count * sz + 1) : f->ptr;
  if (!buf) return fail(io, "out of memory for %s", dset);
  unsigned char *p = f->ptr;
  if (io->write && f->stride)
    for (size_t i = 0; i < f->count; i++) memcpy(buf + i * sz, p + i * st, sz);
  if (io->write && f->finite && f->type == CKPT_F64)
    for (size_t i = 0; i < f->count; i++) {
      double v;
      memcpy(&v, buf + i * sz, sz);
      if (!isfinite(v)) {
        if (f->stride) free(buf);
        fail(io, "%s is %g at index %zu: the state is faulty and was not saved", dset, v, i);
        return NS_ERR_NUMERIC;
      }
    }
  int rc = NS_OK;
  if (!io->write) rc = read_field(io, dset, f, buf);
  else if (write_field(io, dset, f, buf)) rc = fail(io, "writing %s failed (disk full?)", dset);
  if (!rc) {
    hash_bytes(&io->hash, f->name, strlen(f->name));
    hash_bytes(&io->hash, buf, f->count * sz);
  }
  if (!rc && !io->write && f->stride)
    for (size_t i = 0; i < f->count; i++) memcpy(p + i * st, buf + i * sz, sz);
  if (f->stride) free(buf);
  return rc;
}

int ckpt_table(CkptIO *io, const char *group, const CkptField *t, size_t n) {
  if (!io->hash) io->hash = 14695981039346656037u;
  for (size_t i = 0; i < n && !io->failed; i++) {
    if (!t[i].ptr) continue; /* absent in this scene (e.g. CLS gates without AC) */
    int rc = field_io(io, group, &t[i]);
    if (rc) return rc;
  }
  return io->failed ? NS_ERR_IO : NS_OK;
}

int ckpt_finish(CkptIO *io) {
  if (io->failed) return NS_ERR_IO;
  char hex[32], stored[64];
  snprintf(hex, sizeof hex, "%016" PRIx64, io->hash);
  if (io->write)
    return io_attr_str(io->file, "/checkpoint", "checksum", hex, NULL)
               ? fail(io, "writing the checksum failed (disk full?)") : NS_OK;
  if (io_read_attr_str(io->file, "/checkpoint", "checksum", stored, sizeof stored, NULL) ||
      strcmp(stored, hex))
    return fail(io, "checksum mismatch (stored %s, contents give %s): the file is corrupt",
                stored[0] ? stored : "none", hex);
  return NS_OK;
}

/* ---- the file -------------------------------------------------------------------------- */

void ckpt_path_for(const char *out, char *buf, size_t len) {
  size_t n = strlen(out);
  if (n > 3 && !strcmp(out + n - 3, ".h5")) snprintf(buf, len, "%.*s.ckpt.h5", (int)(n - 3), out);
  else snprintf(buf, len, "%s.ckpt.h5", out);
}

hid_t ckpt_open_read(const char *path, NsError *err) {
  hid_t f = io_open_read(path, err);
  if (f < 0) return f;
  char fmt[128];
  if (!io_exists(f, "/checkpoint")) {
    ns_err(err, "%s: a nervesim output, not a checkpoint (no /checkpoint group)", path);
  } else if (io_read_attr_str(f, "/checkpoint", "format", fmt, sizeof fmt, NULL) ||
             strcmp(fmt, CKPT_FORMAT)) {
    ns_err(err, "%s: checkpoint format '%s', this nervesim reads '%s'", path, fmt, CKPT_FORMAT);
  } else {
    return f;
  }
  H5Fclose(f);
  return H5I_INVALID_HID;
}

static double attr_f64(hid_t f, const char *obj, const char *name) {
  double v = NAN;
  if (H5Aexists_by_name(f, obj, name, H5P_DEFAULT) <= 0) return v;
  hid_t a = H5Aopen_by_name(f, obj, name, H5P_DEFAULT, H5P_DEFAULT);
  if (a < 0) return v;
  if (H5Aread(a, H5T_NATIVE_DOUBLE, &v) < 0) v = NAN;
  H5Aclose(a);
  return v;
}

int ckpt_read_info(hid_t f, char *out_path, size_t len, long *step, double *t_ms) {
  int rc = io_read_attr_str(f, "/checkpoint", "output", out_path, len, NULL);
  double s = attr_f64(f, "/checkpoint", "step");
  *step = isfinite(s) ? (long)s : -1;
  *t_ms = attr_f64(f, "/checkpoint", "time_ms");
  return rc;
}

static char *scene_text(hid_t f) {
  if (H5Aexists_by_name(f, "/scene", "ini", H5P_DEFAULT) <= 0) return NULL;
  hid_t a = H5Aopen_by_name(f, "/scene", "ini", H5P_DEFAULT, H5P_DEFAULT);
  hid_t type = H5Aget_type(a);
  size_t sz = H5Tget_size(type);
  char *t = calloc(sz + 1, 1);
  if (t && H5Aread(a, type, t) < 0) free(t), t = NULL;
  H5Tclose(type);
  H5Aclose(a);
  return t;
}

int ckpt_read_scene(hid_t f, const char *path, Scene *s, NsError *err) {
  char *t = scene_text(f);
  if (!t) return ns_err(err, "%s: no /scene ini text (not a nervesim checkpoint?)", path), NS_ERR_INPUT;
  NsError e = {{0}};
  scene_defaults(s);
  int rc = scene_load_string(s, t, &e);
  if (!rc) rc = scene_validate(s, &e);
  free(t);
  if (rc) ns_err(err, "%s: its scene does not load: %s", path, e.msg);
  return rc ? NS_ERR_INPUT : NS_OK;
}

/* Line by line, keeping the [section] for the message. */
int ckpt_check_scene(hid_t f, const char *path, const Scene *s, NsError *err) {
  char *theirs = scene_text(f), *ours = NULL;
  size_t len = 0;
  FILE *m = open_memstream(&ours, &len);
  if (!theirs || !m) {
    if (m) fclose(m);
    free(theirs), free(ours);
    return ns_err(err, "%s: no /scene ini text (not a nervesim checkpoint?)", path), NS_ERR_INPUT;
  }
  scene_print(m, s);
  fclose(m);
  int rc = NS_OK;
  char sec[128] = "";
  for (char *a = theirs, *b = ours; *a || *b;) {
    size_t la = strcspn(a, "\n"), lb = strcspn(b, "\n");
    if (la != lb || strncmp(a, b, la)) {
      ns_err(err, "%s: made for a different scene: in %s the checkpoint has '%.*s', this run "
             "'%.*s' (resume without SCENE.ini and --set to use the checkpoint's own scene)",
             path, sec[0] ? sec : "the scene", (int)(la < 300 ? la : 300), a,
             (int)(lb < 300 ? lb : 300), b);
      rc = NS_ERR_INPUT;
      break;
    }
    if (*a == '[') snprintf(sec, sizeof sec, "%.*s", (int)(la < 100 ? la : 100), a);
    a += la + (a[la] == '\n'), b += lb + (b[lb] == '\n');
  }
  free(theirs), free(ours);
  return rc;
}

int ckpt_same_file(const char *a, const char *b) {
  struct stat sa, sb;
  return !stat(a, &sa) && !stat(b, &sb) && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

/* ---- interruption ---------------------------------------------------------------------- */

static volatile sig_atomic_t stop_sig;
static long stop_after = -1;

static void on_signal(int sig) { stop_sig = sig; }

void ckpt_signals_install(int restart) {
  const char *e = getenv("NERVESIM_STOP_AFTER_STEPS");
  stop_after = -1; /* a second install (the CLI fuzz target's) sees the variable as it is now */
  if (e && *e) {
    char *end;
    long n = strtol(e, &end, 10);
    stop_after = *end || n < 0 ? -1 : n;
  }
  struct sigaction sa;
  memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = restart ? SA_RESTART : 0;
  const int sigs[] = {SIGINT, SIGTERM};
  for (int i = 0; i < 2; i++) {
    struct sigaction old;
    if (sigaction(sigs[i], NULL, &old) == 0 && old.sa_handler != SIG_IGN)
      sigaction(sigs[i], &sa, NULL);
  }
}

int ckpt_stop_signal(long steps_done) {
  if (stop_sig) return stop_sig;
  return stop_after >= 0 && steps_done >= stop_after ? SIGINT : 0;
}

const char *ckpt_signal_name(int sig) {
  return sig == SIGINT ? "SIGINT" : sig == SIGTERM ? "SIGTERM" : "a signal";
}
