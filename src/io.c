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

/* The name of the file an HDF5 id belongs to, for messages (the temporary name while one is
 * being written). */
static const char *fname(hid_t id, char *buf, size_t len) {
  ssize_t n = H5Fget_name(id, buf, len);
  if (n <= 0) snprintf(buf, len, "(HDF5 file)");
  return buf;
}

int io_create(NsH5 *h, const char *path, int force, NsError *err) {
  quiet_hdf5();
  memset(h, 0, sizeof *h);
  h->file = H5I_INVALID_HID;
  if (strlen(path) >= sizeof h->path) {
    ns_err(err, "%s: output path too long", path);
    return NS_ERR_INPUT;
  }
  if (!force && access(path, F_OK) == 0) {
    ns_err(err, "%s: exists; refusing to overwrite it (use --force)", path);
    return NS_ERR_INPUT;
  }
  snprintf(h->path, sizeof h->path, "%s", path);
  snprintf(h->tmp, sizeof h->tmp, "%s.tmp", path);
  h->file = H5Fcreate(h->tmp, H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (h->file < 0) {
    ns_err(err, "%s: cannot create the output file (%s): check that the directory exists and "
            "is writable", h->tmp, strerror(errno));
    return NS_ERR_IO;
  }
  return NS_OK;
}

/* Data on disk before the rename, and the rename itself after: a crash leaves the old file or
 * the new one, never a renamed file with missing blocks. */
static int sync_path(const char *path, int dir) { /* NS_ERR_IO with errno set on failure */
  char buf[4160];
  snprintf(buf, sizeof buf, "%s", path);
  int fd = open(dir ? dirname(buf) : buf, O_RDONLY);
  if (fd < 0) return NS_ERR_IO;
  int rc = fsync(fd);
  int e = errno;
  close(fd);
  errno = e;
  return rc ? NS_ERR_IO : NS_OK;
}

int io_commit(NsH5 *h, NsError *err) {
  if (H5Fflush(h->file, H5F_SCOPE_GLOBAL) < 0 || H5Fclose(h->file) < 0) {
    h->file = H5I_INVALID_HID;
    ns_err(err, "%s: writing failed (disk full?); the partial file was removed", h->tmp);
    unlink(h->tmp);
    return NS_ERR_IO;
  }
  h->file = H5I_INVALID_HID;
  if (sync_path(h->tmp, 0)) {
    ns_err(err, "%s: fsync failed (%s); the partial file was removed", h->tmp, strerror(errno));
    unlink(h->tmp);
    return NS_ERR_IO;
  }
  if (rename(h->tmp, h->path)) {
    ns_err(err, "%s: cannot rename to %s: %s", h->tmp, h->path, strerror(errno));
    unlink(h->tmp);
    return NS_ERR_IO;
  }
  sync_path(h->path, 1); /* best effort: some file systems refuse fsync on a directory */
  return NS_OK;
}

void io_abort(NsH5 *h) {
  if (h->file >= 0) H5Fclose(h->file);
  h->file = H5I_INVALID_HID;
  if (h->tmp[0]) unlink(h->tmp);
}

int io_group(hid_t file, const char *group, NsError *err) {
  if (!strcmp(group, "/") || io_exists(file, group)) return NS_OK;
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hid_t g = H5Gcreate2(file, group, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  H5Pclose(lcpl);
  if (g < 0) {
    char fn[4160];
    ns_err(err, "%s: cannot create group %s (disk full, or a dataset of that name?)",
           fname(file, fn, sizeof fn), group);
    return NS_ERR_IO;
  }
  H5Gclose(g);
  return NS_OK;
}

static int write_nd(hid_t file, const char *dset, hid_t mem_type, hid_t file_type,
                    const void *v, int rank, const hsize_t *dims, const char *unit,
                    NsError *err) {
  char fn[4160];
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hid_t space = H5Screate_simple(rank, dims, NULL);
  hid_t d = H5Dcreate2(file, dset, file_type, space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  int rc = NS_ERR_IO;
  if (d < 0) {
    ns_err(err, "%s: cannot create dataset %s (%s)", fname(file, fn, sizeof fn), dset,
           io_exists(file, dset) ? "it exists already" : "disk full?");
  } else {
    size_t total = 1;
    for (int i = 0; i < rank; i++) total *= dims[i];
    rc = (total == 0 || H5Dwrite(d, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v) >= 0) ? NS_OK
                                                                                     : NS_ERR_IO;
    if (rc)
      ns_err(err, "%s: writing dataset %s (%zu values) failed (disk full?)",
             fname(file, fn, sizeof fn), dset, total);
    H5Dclose(d);
  }
  H5Sclose(space);
  H5Pclose(lcpl);
  if (!rc && unit && *unit) rc = io_attr_str(file, dset, "unit", unit, err);
  return rc;
}

int io_write_f64(hid_t file, const char *dset, const double *v, size_t n, const char *unit, NsError *err) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, v, 1, dims, unit, err);
}
int io_write_f64_2d(hid_t file, const char *dset, const double *v, size_t rows, size_t cols,
                    const char *unit, NsError *err) {
  hsize_t dims[2] = {rows, cols};
  return write_nd(file, dset, H5T_NATIVE_DOUBLE, H5T_IEEE_F64LE, v, 2, dims, unit, err);
}
int io_write_i32(hid_t file, const char *dset, const int32_t *v, size_t n, NsError *err) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_INT32, H5T_STD_I32LE, v, 1, dims, NULL, err);
}
int io_write_i16(hid_t file, const char *dset, const int16_t *v, size_t n, NsError *err) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_INT16, H5T_STD_I16LE, v, 1, dims, NULL, err);
}
int io_write_u8(hid_t file, const char *dset, const uint8_t *v, size_t n, NsError *err) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_UINT8, H5T_STD_U8LE, v, 1, dims, NULL, err);
}
int io_write_i64(hid_t file, const char *dset, const int64_t *v, size_t n, NsError *err) {
  hsize_t dims[1] = {n};
  return write_nd(file, dset, H5T_NATIVE_INT64, H5T_STD_I64LE, v, 1, dims, NULL, err);
}

static hid_t open_obj(hid_t file, const char *obj) { return H5Oopen(file, obj, H5P_DEFAULT); }

/* Attribute name of obj = value: written, or err says which file, object and attribute. */
static int attr_write(hid_t file, const char *obj, const char *name, hid_t file_type,
                      hid_t mem_type, const void *value, NsError *err) {
  char fn[4160];
  hid_t o = open_obj(file, obj);
  if (o < 0) {
    ns_err(err, "%s: cannot open %s to write its attribute %s", fname(file, fn, sizeof fn), obj,
           name);
    return NS_ERR_IO;
  }
  hid_t space = H5Screate(H5S_SCALAR);
  if (H5Aexists(o, name) > 0) H5Adelete(o, name);
  hid_t a = H5Acreate2(o, name, file_type, space, H5P_DEFAULT, H5P_DEFAULT);
  int rc = (a >= 0 && H5Awrite(a, mem_type, value) >= 0) ? NS_OK : NS_ERR_IO;
  if (rc)
    ns_err(err, "%s: writing attribute %s of %s failed (disk full?)", fname(file, fn, sizeof fn),
           name, obj);
  if (a >= 0) H5Aclose(a);
  H5Sclose(space);
  H5Oclose(o);
  return rc;
}

int io_attr_str(hid_t file, const char *obj, const char *name, const char *value, NsError *err) {
  if (!io_exists(file, obj)) {
    int rc = io_group(file, obj, err);
    if (rc) return rc;
  }
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, strlen(value) + 1);
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  int rc = attr_write(file, obj, name, type, type, value, err);
  H5Tclose(type);
  return rc;
}

int io_attr_f64(hid_t file, const char *obj, const char *name, double value, NsError *err) {
  return attr_write(file, obj, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &value, err);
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

int io_read_f64(hid_t file, const char *dset, double **v, size_t *n, NsError *err) {
  char fn[4160];
  *v = NULL;
  *n = 0;
  if (!io_exists(file, dset)) {
    ns_err(err, "%s: no dataset %s", fname(file, fn, sizeof fn), dset);
    return NS_ERR_INPUT;
  }
  hid_t d = H5Dopen2(file, dset, H5P_DEFAULT);
  if (d < 0) {
    ns_err(err, "%s: cannot open %s as a dataset (a group, or a corrupt file?)",
           fname(file, fn, sizeof fn), dset);
    return NS_ERR_INPUT;
  }
  hid_t space = H5Dget_space(d);
  hssize_t npts = H5Sget_simple_extent_npoints(space);
  int rc = NS_ERR_IO;
  if (npts < 0) {
    ns_err(err, "%s: cannot read the size of dataset %s (corrupt file?)",
           fname(file, fn, sizeof fn), dset);
  } else if (!(*v = malloc((size_t)(npts > 0 ? npts : 1) * sizeof(double)))) {
    ns_err(err, "%s: out of memory reading dataset %s (%lld values)",
           fname(file, fn, sizeof fn), dset, (long long)npts);
    rc = NS_ERR_MEMORY;
  } else if (npts > 0 && H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, *v) < 0) {
    ns_err(err, "%s: cannot read dataset %s as numbers (truncated or corrupt file?)",
           fname(file, fn, sizeof fn), dset);
    free(*v);
    *v = NULL;
  } else {
    *n = (size_t)npts;
    rc = NS_OK;
  }
  H5Sclose(space);
  H5Dclose(d);
  return rc;
}

int io_read_attr_str(hid_t file, const char *obj, const char *name, char *buf, size_t len,
                     NsError *err) {
  char fn[4160];
  buf[0] = 0;
  if (!io_exists(file, obj) || H5Aexists_by_name(file, obj, name, H5P_DEFAULT) <= 0) {
    ns_err(err, "%s: no attribute %s of %s", fname(file, fn, sizeof fn), name, obj);
    return NS_ERR_INPUT;
  }
  hid_t a = H5Aopen_by_name(file, obj, name, H5P_DEFAULT, H5P_DEFAULT);
  if (a < 0) {
    ns_err(err, "%s: cannot open attribute %s of %s (corrupt file?)", fname(file, fn, sizeof fn),
           name, obj);
    return NS_ERR_IO;
  }
  hid_t type = H5Aget_type(a);
  size_t sz = H5Tget_size(type);
  char *tmp = malloc(sz + 1);
  int rc = NS_OK;
  if (!tmp) {
    ns_err(err, "%s: out of memory reading attribute %s of %s", fname(file, fn, sizeof fn), name,
           obj);
    rc = NS_ERR_MEMORY;
  } else if (H5Aread(a, type, tmp) < 0) {
    ns_err(err, "%s: cannot read attribute %s of %s as text (corrupt file?)",
           fname(file, fn, sizeof fn), name, obj);
    rc = NS_ERR_IO;
  } else {
    tmp[sz] = 0;
    snprintf(buf, len, "%s", tmp);
  }
  free(tmp);
  H5Tclose(type);
  H5Aclose(a);
  return rc;
}

typedef struct {
  char **names;
  int n, cap, nomem;
} NameList;

static herr_t collect_name(hid_t g, const char *name, const H5L_info_t *info, void *data) {
  (void)g, (void)info;
  NameList *l = data;
  if (l->n == l->cap) {
    l->cap = l->cap ? 2 * l->cap : 16;
    char **nn = realloc(l->names, (size_t)l->cap * sizeof *nn);
    if (!nn) return l->nomem = 1, H5_ITER_ERROR;
    l->names = nn;
  }
  l->names[l->n] = strdup(name);
  if (!l->names[l->n++]) return l->nomem = 1, H5_ITER_ERROR;
  return H5_ITER_CONT;
}

int io_list(hid_t file, const char *group, char ***names, int *count, NsError *err) {
  char fn[4160];
  NameList l = {0};
  *names = NULL, *count = 0;
  if (!io_exists(file, group)) {
    ns_err(err, "%s: no group %s", fname(file, fn, sizeof fn), group);
    return NS_ERR_INPUT;
  }
  hid_t g = H5Gopen2(file, group, H5P_DEFAULT);
  if (g < 0) {
    ns_err(err, "%s: cannot open %s as a group (a dataset, or a corrupt file?)",
           fname(file, fn, sizeof fn), group);
    return NS_ERR_INPUT;
  }
  hsize_t idx = 0;
  /* Name order: groups written without creation-order tracking iterate by name. */
  herr_t rc = H5Literate(g, H5_INDEX_NAME, H5_ITER_INC, &idx, collect_name, &l);
  H5Gclose(g);
  if (rc < 0) {
    ns_err(err, "%s: %s listing group %s", fname(file, fn, sizeof fn),
           l.nomem ? "out of memory" : "cannot read the members (corrupt file?)", group);
    io_free_list(l.names, l.n);
    return l.nomem ? NS_ERR_MEMORY : NS_ERR_IO;
  }
  *names = l.names, *count = l.n;
  return NS_OK;
}

void io_free_list(char **names, int count) {
  for (int i = 0; i < count; i++) free(names[i]);
  free(names);
}
