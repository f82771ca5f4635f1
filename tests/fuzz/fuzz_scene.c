/* libFuzzer target for the scene parser, --set overrides, validation and the geometry they
 * describe. Input: INI text; a first line starting with "@set " is taken as one --set
 * assignment instead. Built and run by `make fuzz` (part of `make verify`). */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/geometry.h"
#include "nervesim/scene.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *text = malloc(size + 1);
  if (!text) return 0;
  memcpy(text, data, size);
  text[size] = 0;
  Scene s;
  NsError err;
  scene_defaults(&s);
  int rc;
  if (!strncmp(text, "@set ", 5)) {
    char *nl = strchr(text, '\n');
    if (nl) *nl = 0;
    rc = scene_set(&s, text + 5, &err);
  } else {
    rc = scene_load_string(&s, text, &err);
  }
  if (rc == 0 && scene_validate(&s, &err) == 0) {
    s.grid.max_memory_GiB = 0.01; /* keep each input cheap: refuse big grids early */
    Geometry g;
    if (geometry_create(&g, &s, &err) == 0) {
      double a = 0;
      for (ptrdiff_t i = 0; i < g.patches.n; i++) a += g.patches.area[i];
      if (g.patches.n && !(a > 0)) abort(); /* patches must have positive total area */
      geometry_destroy(&g);
    }
  }
  free(text);
  return 0;
}
