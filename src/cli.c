/* Shared CLI helpers: --set handling and scene loading with one error path. */
#include "cli.h"

#include <stdio.h>
#include <string.h>

#include "nervesim/common.h"

int cli_take_set(SceneArgs *a, int argc, char **argv, int *i) {
  const char *v = NULL;
  if (!strcmp(argv[*i], "--set")) {
    if (*i + 1 >= argc) {
      fprintf(stderr, "nervesim: --set needs section.key=value\n");
      return -1;
    }
    v = argv[++*i];
  } else if (!strncmp(argv[*i], "--set=", 6)) {
    v = argv[*i] + 6;
  } else {
    return 0;
  }
  if (a->nsets == NS_MAX_SETS) {
    fprintf(stderr, "nervesim: more than %d --set options\n", NS_MAX_SETS);
    return -1;
  }
  a->sets[a->nsets++] = v;
  return 1;
}

int cli_load_scene(const SceneArgs *a, Scene *s) {
  NsError err = {{0}};
  scene_defaults(s);
  if (scene_load_file(s, a->scene_path, &err)) goto bad;
  for (int i = 0; i < a->nsets; i++)
    if (scene_set(s, a->sets[i], &err)) goto bad;
  if (scene_validate(s, &err)) goto bad;
  return 0;
bad:
  fprintf(stderr, "nervesim: %s\n", err.msg);
  return NS_EXIT_INPUT;
}

int cli_exit_code(int status) {
  switch (status) {
  case NS_OK: return NS_EXIT_OK;
  case NS_ERR_INPUT: return NS_EXIT_INPUT;
  case NS_ERR_IO: return NS_EXIT_IO;
  case NS_ERR_NUMERIC: return NS_EXIT_NUMERIC;
  case NS_ERR_MEMORY: return NS_EXIT_MEMORY;
  case NS_INTERRUPTED: return 128 + 2; /* as SIGINT; cmd_run reports the actual signal */
  default: return NS_EXIT_IO;
  }
}
