/* nervesim checkpoints: the generic plumbing behind `run --checkpoint-every-ms` / `--resume`
 * (docs/usage.md "Checkpoint and restart").
 *
 * Each module describes its evolving state as a table of fields (name, pointer, count) and
 * hands it to ckpt_table(), which writes or reads it as datasets of one group; a field added
 * to a module later is one line in its table. Reading checks every count (a checkpoint of
 * another grid or version is refused, not misread). The file also holds the resolved scene
 * (/scene, as an output does), so a resume can refuse a different scene or run the
 * checkpoint's own, and the snapshots so far (/fields).
 *
 * Checksum: /checkpoint/checksum is an FNV-1a hash over the whole file as HDF5 sees it: every
 * object's path, every attribute (name, type, shape, bytes) and every dataset (type, shape,
 * bytes), in name order, all but the checksum itself. So the scene text, the /checkpoint
 * attributes (format, output, step, time), the state and the snapshots are all covered;
 * ckpt_open_read verifies it before anything in the file is used.
 *
 * The same tables also copy a module's state to and from memory (CkptIO.mem): the driver takes
 * such a copy before a mechanics solve and puts it back when a stop request interrupts the
 * solve, so what is then checkpointed is the last committed state.
 *
 * Interruption: SIGINT/SIGTERM/SIGHUP only set the stop flag (ns_stop_request, common.c;
 * async-signal-safe); the time loop polls it between steps and the mechanics solvers every
 * iteration. NERVESIM_STOP_AFTER_STEPS=N (tests) acts as a SIGINT that arrives once step N is
 * done, NERVESIM_STOP_AFTER_EVALS=N as a SIGTERM during the N-th mechanics force evaluation,
 * so interruption can be tested deterministically. */
#pragma once

#include <stdint.h>

#include "nervesim/io.h"
#include "nervesim/scene.h"

/* -2: the checksum covers the whole file; /state/loop/pending (a step whose mechanics solve
 * was interrupted) */
#define CKPT_FORMAT "nervesim-checkpoint-2"

typedef enum { CKPT_F64, CKPT_I64, CKPT_I32, CKPT_U8 } CkptType;

/* count values at ptr, stride bytes apart (0: contiguous), e.g. one member of an array of
 * structs. finite: a non-finite value refuses the write (a faulty state is never saved). */
typedef struct {
  const char *name;
  CkptType type;
  void *ptr;
  size_t count, stride;
  int finite;
} CkptField;

/* The element type from the pointer's type, so a table cannot disagree with the struct. */
#define CKPT_TYPE_OF(p) \
  _Generic((p), double *: CKPT_F64, long *: CKPT_I64, int *: CKPT_I32, uint8_t *: CKPT_U8)
#define CKPT_ARR(name, p, n) ((CkptField){name, CKPT_TYPE_OF(p), (p), (size_t)(n), 0, 0})
#define CKPT_FIN(name, p, n) ((CkptField){name, CKPT_TYPE_OF(p), (p), (size_t)(n), 0, 1})
#define CKPT_VAL(name, p) CKPT_ARR(name, p, 1)
/* member m of n structs starting at array a */
#define CKPT_MEMBER(name, a, m, n) \
  ((CkptField){name, CKPT_TYPE_OF(&(a)[0].m), &(a)[0].m, (size_t)(n), sizeof *(a), 0})

/* A copy of module state in memory: the fields' bytes one after another, each after its
 * count. Writing appends from len = 0 (growing buf), reading goes through it from pos = 0. */
typedef struct {
  unsigned char *buf;
  size_t len, cap, pos;
} CkptMem;

/* One pass over a checkpoint file (or, with mem, a memory copy), writing or reading. The first
 * failure is kept in err (it names the file and the field) and later calls do nothing. */
typedef struct CkptIO {
  hid_t file;
  int write;
  const char *path;
  int failed;
  NsError *err;
  CkptMem *mem; /* non-NULL: to and from memory (no file, no finite check, no checksum) */
} CkptIO;

int ckpt_table(CkptIO *io, const char *group, const CkptField *t, size_t n);
/* Writing: hash the file as it stands and store the checksum (the last write). Reading:
 * compare it (ckpt_open_read did already). */
int ckpt_finish(CkptIO *io);
/* The whole-file hash the checksum holds (above); NS_OK or a message naming what could not be
 * read. */
int ckpt_file_hash(hid_t f, const char *path, uint64_t *hash, NsError *err);
void ckpt_mem_free(CkptMem *m);


/* ---- the checkpoint file ---------------------------------------------------------------- */
/* OUT.h5 -> OUT.ckpt.h5 (other names get .ckpt.h5 appended). */
void ckpt_path_for(const char *out, char *buf, size_t len);
/* Open for reading and check it is a complete checkpoint of this format whose checksum holds:
 * a clear error naming the file otherwise (missing, truncated, foreign, a plain output,
 * another format, corrupt). */
hid_t ckpt_open_read(const char *path, NsError *err);
/* Informational attributes of /checkpoint (output path, step, time). */
int ckpt_read_info(hid_t f, char *out_path, size_t len, long *step, double *t_ms);
/* The checkpoint's resolved scene (its /scene/ini text), loaded and validated. */
int ckpt_read_scene(hid_t f, const char *path, Scene *s, NsError *err);
/* NS_OK when s resolves to the same scene as the checkpoint's; else NS_ERR_INPUT and the
 * first key that differs. */
int ckpt_check_scene(hid_t f, const char *path, const Scene *s, NsError *err);
/* 1 when the two paths name the same existing file. */
int ckpt_same_file(const char *a, const char *b);

/* ---- interruption --------------------------------------------------------------------- */
/* Catch SIGINT, SIGTERM and SIGHUP (unless inherited as ignored, as for background jobs and
 * nohup). restart: SA_RESTART (a run: file writes are not cut short); 0 lets a sweep's wait()
 * return. Also reads NERVESIM_STOP_AFTER_STEPS and NERVESIM_STOP_AFTER_EVALS. */
void ckpt_signals_install(int restart);
/* The signal that asked to stop, or SIGINT once NERVESIM_STOP_AFTER_STEPS steps are done;
 * 0 to go on. */
int ckpt_stop_signal(long steps_done);
const char *ckpt_signal_name(int sig);
/* 1 for the exit code of a run stopped by one of those signals (128 + signal). */
int ckpt_stop_exit(int code);
