/* HDF5 primitives: atomic create/commit, typed 1-D writers, attributes, readers. */
#include "nervesim/io.h"

#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void quiet_hdf5(void) { H5Eset_auto2(H5E_DEFAULT, NULL, NULL); }

int io_create(NsH5 *h, const char *path, int force, NsError *err) {
  quiet_hdf5();
  memset(h, 0, sizeof *h);
  h->file = H5I_INVALID_HID;
  if (strlen(path) >= sizeof h->path) {
    ns_err(err, "%s: output path too long", path);
    return -1;
  }
  if (!force && access(path, F_OK) == 0) {
    ns_err(err, "%s: exists; refusing to overwrite it (use --force)", path);
    return -1;
  }
  snprintf(h->path, sizeof h->path, "%s", path);
  snprintf(h->tmp, sizeof h->tmp, "%s.tmp", path);
  h->file = H5Fcreate(h->tmp, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (h->file < 0) {
    ns_err(err, "%s: cannot create the output file (%s): check that the directory exists and "
            "is writable", h->tmp, strerror(errno));
    return -1;
  }
  return 0;
}

/* Data on disk before the rename, and the rename itself after: a crash leaves the old file or
 * the new one, never a renamed file with missing blocks. */
static int sync_path(const char *path, int dir) {
  char buf[4160];
  snprintf(buf, sizeof buf, "%s", path);
  int fd = open(dir ? dirname(buf) : buf, O_RDONLY);
  if (fd < 0) return -1;
  int rc = fsync(fd);
  close(fd);
  return rc;
}

int io_commit(NsH5 *h, NsError *err) {
  if (H5Fflush(h->file, H5F_SCOPE_GLOBAL) < 0 || H5Fclose(h->file) < 0) {
    h->file = H5I_INVALID_HID;
    ns_err(err, "%s: writing failed (disk full?); the partial file was removed", h->tmp);
    unlink(h->tmp);
    return -1;
  }
  h->file = H5I_INVALID_HID;
  if (sync_path(h->tmp, 0)) {
    ns_err(err, "%s: fsync failed (%s); the partial file was removed", h->tmp, strerror(errno));
    unlink(h->tmp);
    return -1;
  }
  if (rename(h->tmp, h->path)) {
    ns_err(err, "%s: cannot rename to %s: %s", h->tmp, h->path, strerror(errno));
    unlink(h->tmp);
    return -1;
  }
  sync_path(h->path, 1); /* best effort: some file systems refuse fsync on a directory */
  return 0;
}

void io_abort(NsH5 *h) {
  if (h->file >= 0) H5Fclose(h->file);
  h->file = H5I_INVALID_HID;
  if (h->tmp[0]) unlink(h->tmp);
}

int io_group(hid_t file, const char *group) {
  if (!strcmp(group, "/") || io_exists(file, group)) return 0;
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hid_t g = H5Gcreate2(file, group, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  H5Pclose(lcpl);
  if (g < 0) return -1;
  H5Gclose(g);
  return 0;
}

static int write_nd(hid_t file, const char *dset, hid_t mem_type, hid_t file_type,
                    const void *v, int rank, const hsize_t *dims, const char *unit) {
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hid_t space = H5Screate_simple(rank, dims, NULL);
  hid_t d = H5Dcreate2(file, dset, file_type, space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  int rc = -1;
  if (d >= 0) {
    size_t total = 1;
    for (int i = 0; i < rank; i++) total *= dims[i];
    rc = (total == 0 || H5Dwrite(d, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) >= 0) ? 0 : -1;
    H5Dclose(d);
  }
  H5Sclose(space);
  H5Pclose(lcpl);
  if (rc == 0 && unit && *unit) rc = io_attr_str(file, dset, "unit", unit);
  return rc;
}

int io_write_f64(hid_t file, const char *dset, const double *v, size_t n, const char *unit) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, v, 1, dims, unit);
}
int io_write_f64_2d(hid_t file, const char *dset, const double *v, size_t rows, size_t cols,
                    const char *unit) {
  hsize_t dims[2] = {rows, cols};
  return write_nd(file, dset, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, v, 2, dims, unit);
}
int io_write_i32(hid_t file, const char *dset, const int32_t *v, size_t n) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_INT32, H5T_STD_I32LE, v, 1, dims, NULL);
}
int io_write_i16(hid_t file, const char *dset, const int16_t *v, size_t n) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_INT16, H5T_STD_I16LE, v, 1, dims, NULL);
}
int io_write_u8(hid_t file, const char *dset, const uint8_t *v, size_t n) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_UINT8, H5T_STD_U8LE, v, 1, dims, NULL);
}
int io_write_i64(hid_t file, const char *dset, const int64_t *v, size_t n) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_INT64, H5T_STD_I64LE, v, 1, dims, NULL);
}

static hid_t open_obj(hid_t file, const char *obj) { return H5Oopen(file, obj, H5P_DEFAULT); }

int io_attr_str(hid_t file, const char *obj, const char *name, const char *value) {
  if (io_group(file, obj) < 0 && !io_exists(file, obj)) return -1;
  hid_t o = open_obj(file, obj);
  if (o < 0) return -1;
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, strlen(value) + 1);
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  hid_t space = H5Screate(H5S_SCALAR);
  if (H5Aexists(o, name) > 0) H5Adelete(o, name);
  hid_t a = H5Acreate2(o, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  int rc = (a >= 0 && H5Awrite(a, type, value) >= 0) ? 0 : -1;
  if (a >= 0) H5Aclose(a);
  H5Sclose(space);
  H5Tclose(type);
  H5Oclose(o);
  return rc;
}

int io_attr_f64(hid_t file, const char *obj, const char *name, double value) {
  hid_t o = open_obj(file, obj);
  if (o < 0) return -1;
  hid_t space = H5Screate(H5S_SCALAR);
  if (H5Aexists(o, name) > 0) H5Adelete(o, name);
  hid_t a = H5Acreate2(o, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT);
  int rc = (a >= 0 && H5Awrite(a, H5T_NATIVE_DOUBLE, &value) >= 0) ? 0 : -1;
  if (a >= 0) H5Aclose(a);
  H5Sclose(space);
  H5Oclose(o);
  return rc;
}

/* ---- reading -------------------------------------------------------------------------- */

hid_t io_open_read(const char *path, NsError *err) {
  quiet_hdf5();
  if (access(path, R_OK)) {
    ns_err(err, "%s: cannot read: %s", path, strerror(errno));
    return H5I_INVALID_HID;
  }
  htri_t is = H5Fis_hdf5(path);
  if (is <= 0) {
    ns_err(err, "%s: not an HDF5 file, or truncated/corrupt", path);
    return H5I_INVALID_HID;
  }
  hid_t f = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) {
    ns_err(err, "%s: cannot open as HDF5 (truncated or corrupt?)", path);
    return H5I_INVALID_HID;
  }
  if (!io_exists(f, "/scene")) {
    ns_err(err, "%s: an HDF5 file but not a nervesim output (no /scene)", path);
    H5Fclose(f);
    return H5I_INVALID_HID;
  }
  return f;
}

/* True when every component of the absolute path exists. */
int io_exists(hid_t file, const char *obj) {
  char buf[1024];
  snprintf(buf, sizeof buf, "%s", obj);
  for (char *p = buf + 1; ; p++) {
    if (*p == '/' || *p == 0) {
      char c = *p;
      *p = 0;
      if (H5Lexists(file, buf, H5P_DEFAULT) <= 0) return 0;
      if (!c) break;
      *p = c;
    }
  }
  return 1;
}

int io_read_f64(hid_t file, const char *dset, double **v, size_t *n) {
  *v = NULL;
  *n = 0;
  if (!io_exists(file, dset)) return -1;
  hid_t d = H5Dopen2(file, dset, H5P_DEFAULT);
  if (d < 0) return -1;
  hid_t space = H5Dget_space(d);
  hssize_t npts = H5Sget_simple_extent_npoints(space);
  int rc = -1;
  if (npts >= 0) {
    *v = malloc((size_t)(npts > 0 ? npts : 1) * sizeof(double));
    if (*v && (npts == 0 || H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, *v) >= 0)) {
      *n = (size_t)npts;
      rc = 0;
    } else {
      free(*v);
      *v = NULL;
    }
  }
  H5Sclose(space);
  H5Dclose(d);
  return rc;
}

int io_read_attr_str(hid_t file, const char *obj, const char *name, char *buf, size_t len) {
  buf[0] = 0;
  if (!io_exists(file, obj) || H5Aexists_by_name(file, obj, name, H5P_DEFAULT) <= 0) return -1;
  hid_t a = H5Aopen_by_name(file, obj, name, H5P_DEFAULT, H5P_DEFAULT);
  if (a < 0) return -1;
  hid_t type = H5Aget_type(a);
  size_t sz = H5Tget_size(type);
  char *tmp = malloc(sz + 1);
  int rc = -1;
  if (tmp && H5Aread(a, type, tmp) >= 0) {
    tmp[sz] = 0;
    snprintf(buf, len, "%s", tmp);
    rc = 0;
  }
  free(tmp);
  H5Tclose(type);
  H5Aclose(a);
  return rc;
}

typedef struct {
  char **names;
  int n, cap;
} NameList;

static herr_t collect_name(hid_t g, const char *name, const H5L_info_t *info, void *data) {
  (void)g, (void)info;
  NameList *l = data;
  if (l->n == l->cap) {
    l->cap = l->cap ? 2 * l->cap : 16;
    char **nn = realloc(l->names, (size_t)l->cap * sizeof *nn);
    if (!nn) return -1;
    l->names = nn;
  }
  l->names[l->n] = strdup(name);
  return l->names[l->n++] ? 0 : -1;
}

int io_list(hid_t file, const char *group, char ***names, int *count) {
  NameList l = {0};
  *names = NULL, *count = 0;
  if (!io_exists(file, group)) return -1;
  hid_t g = H5Gopen2(file, group, H5P_DEFAULT);
  if (g < 0) return -1;
  hsize_t idx = 0;
  /* Name order: groups written without creation-order tracking iterate by name. */
  herr_t rc = H5Literate(g, H5_INDEX_NAME, H5_ITER_INC, &idx, collect_name, &l);
  H5Gclose(g);
  if (rc < 0) {
    io_free_list(l.names, l.n);
    return -1;
  }
  *names = l.names, *count = l.n;
  return 0;
}

void io_free_list(char **names, int count) {
  for (int i = 0; i < count; i++) free(names[i]);
  free(names);
}
