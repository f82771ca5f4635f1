/* nervesim HDF5 I/O: files are written under a temporary name and renamed when complete, so
 * a crash never leaves a file that looks finished; readers report truncated or foreign files
 * clearly. Dataset paths are absolute ("/probes/p1/V_mV"); parent groups are created. */
#pragma once

#include <hdf5.h>
#include <stddef.h>
#include <stdint.h>

#include "nervesim/common.h"

typedef struct {
  hid_t file;
  char path[4096];
  char tmp[4160];
} NsH5;

/* Every function that can fail returns an NsStatus (common.h) and fills err (NULL allowed)
 * with a message naming the file (the temporary name while writing), the dataset, group or
 * attribute, and what went wrong: NS_ERR_IO when HDF5 or the file system fails (disk full,
 * unwritable directory, corrupt file), NS_ERR_INPUT when an object to read is missing or an
 * output may not be replaced, NS_ERR_MEMORY when an allocation fails. */

/* Create path's temporary twin. Refuses to replace an existing path unless force. */
int io_create(NsH5 *h, const char *path, int force, NsError *err);
/* Close, fsync and rename the temporary file over path. */
int io_commit(NsH5 *h, NsError *err);
/* Close and delete the temporary file (on any error). */
void io_abort(NsH5 *h);

int io_write_f64(hid_t file, const char *dset, const double *v, size_t n, const char *unit,
                 NsError *err);
int io_write_f64_2d(hid_t file, const char *dset, const double *v, size_t rows, size_t cols,
                    const char *unit, NsError *err);
int io_write_i32(hid_t file, const char *dset, const int32_t *v, size_t n, NsError *err);
int io_write_i16(hid_t file, const char *dset, const int16_t *v, size_t n, NsError *err);
int io_write_u8(hid_t file, const char *dset, const uint8_t *v, size_t n, NsError *err);
int io_write_i64(hid_t file, const char *dset, const int64_t *v, size_t n, NsError *err);
/* Attributes (replaced if present). io_attr_str creates obj as a group if it is missing;
 * io_attr_f64 needs obj to exist. */
int io_attr_str(hid_t file, const char *obj, const char *name, const char *value, NsError *err);
int io_attr_f64(hid_t file, const char *obj, const char *name, double value, NsError *err);
/* Create a group (and parents) if missing. */
int io_group(hid_t file, const char *group, NsError *err);

/* Reading. io_open_read fails (H5I_INVALID_HID, err filled) with a clear message for missing,
 * foreign or truncated files. */
hid_t io_open_read(const char *path, NsError *err);
/* True (1) when obj exists, else 0: a question, not a status. */
int io_exists(hid_t file, const char *obj);
/* Reads a 1-D (or flattened) double dataset; *v is malloc'd. A missing dataset is
 * NS_ERR_INPUT; callers for which it is optional pass err = NULL. */
int io_read_f64(hid_t file, const char *dset, double **v, size_t *n, NsError *err);
/* String attribute into buf (empty, NS_ERR_INPUT, if missing). */
int io_read_attr_str(hid_t file, const char *obj, const char *name, char *buf, size_t len,
                     NsError *err);
/* Names of the members of a group, in name order; *names[i] and *names are malloc'd
 * (none, NS_ERR_INPUT, if the group is missing). */
int io_list(hid_t file, const char *group, char ***names, int *count, NsError *err);
void io_free_list(char **names, int count);
