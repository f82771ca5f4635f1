/* Private to the driver: the subcommands and their shared helpers. */
#pragma once

#include "nervesim/scene.h"

/* Exit codes: 0 success, 1 usage, 2 bad input, 3 I/O, 4 numerical trouble, 5 memory. */
enum { NS_EXIT_OK = 0, NS_EXIT_USAGE = 1, NS_EXIT_INPUT = 2, NS_EXIT_IO = 3,
       NS_EXIT_NUMERIC = 4, NS_EXIT_MEMORY = 5 };

#define NS_MAX_SETS 256

typedef struct {
  const char *scene_path;
  const char *sets[NS_MAX_SETS];
  int nsets;
} SceneArgs;

/* Consume --set X / --set=X at argv[*i]; returns 1 if it was one, -1 on error. */
int cli_take_set(SceneArgs *a, int argc, char **argv, int *i);
/* Defaults, file, overrides, validation. Prints the error and returns an exit code. */
int cli_load_scene(const SceneArgs *a, Scene *s);
int cli_exit_code(int status);

int cmd_run(int argc, char **argv, const char *self);
int cmd_info(int argc, char **argv);
int cmd_report(int argc, char **argv);
int cmd_sweep(int argc, char **argv, const char *self);
