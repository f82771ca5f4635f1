/* nervesim checkpoints: the generic plumbing behind `run --checkpoint-every-ms` / `--resume`
 * (README "Checkpoint and restart").
 *
 * Each module describes its evolving state as a table of fields (name, pointer, count) and
 * hands it to ckpt_table(), which writes or reads it as datasets of one group; a field added
 * to a module later is one line in its table. Reading checks every count (a checkpoint of
 * another grid or version is refused, not misread) and a checksum over all fields (a corrupt
 * file is refused). The file also holds the resolved scene (/scene, as an output does), so a
 * resume can refuse a different scene or run the checkpoint's own.
 *
 * Interruption: SIGINT/SIGTERM only set a flag (async-signal-safe); the time loop polls
 * ckpt_stop_signal() between steps. NERVESIM_STOP_AFTER_STEPS=N (tests) acts as a SIGINT that
 * arrives once step N is done, so interruption can be tested deterministically. */
#pragma once

#include <stdint.h>

#include "nervesim/io.h"
#include "nervesim/scene.h"

#define CKPT_FORMAT "nervesim-checkpoint-1"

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

/* One pass over a checkpoint file, writing or reading. The first failure is kept in err (it
 * names the file and the field) and later calls do nothing. */
typedef struct CkptIO {
  hid_t file;
  int write;
  const char *path;
  uint64_t hash; /* FNV-1a over the names and bytes of every field, in table order */
  int failed;
  NsError *err;
} CkptIO;

int ckpt_table(CkptIO *io, const char *group, const CkptField *t, size_t n);
/* Writing: store the checksum. Reading: compare it. */
int ckpt_finish(CkptIO *io);


/* ---- the checkpoint file ---------------------------------------------------------------- */
/* OUT.h5 -> OUT.ckpt.h5 (other names get .ckpt.h5 appended). */
void ckpt_path_for(const char *out, char *buf, size_t len);
/* Open for reading and check it is a complete checkpoint of this format: a clear error naming
 * the file otherwise (missing, truncated, foreign, a plain output, another format). */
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
/* Catch SIGINT and SIGTERM (unless inherited as ignored, as for background jobs). restart:
 * SA_RESTART (a run: file writes are not cut short); 0 lets a sweep's wait() return. */
void ckpt_signals_install(int restart);
/* The signal that asked to stop, or SIGINT once NERVESIM_STOP_AFTER_STEPS steps are done;
 * 0 to go on. */
int ckpt_stop_signal(long steps_done);
const char *ckpt_signal_name(int sig);
