/* The resolved scene as text: one key's value, the whole scene as INI, and the key reference
 * (docs/keys.md, from the schema). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/scene.h"

static const void *cfield(const Scene *s, const NsKey *k) { return (const char *)s + k->offset; }

void scene_value_text(const Scene *s, const NsKey *k, char *buf, size_t len) {
  const void *f = cfield(s, k);
  switch (k->type) {
  case NS_KEY_DOUBLE: snprintf(buf, len, "%.17g", *(const double *)f); break;
  case NS_KEY_INT: snprintf(buf, len, "%d", *(const int *)f); break;
  case NS_KEY_BOOL: snprintf(buf, len, "%s", *(const int *)f ? "true" : "false"); break;
  case NS_KEY_STRING: snprintf(buf, len, "%s", (const char *)f); break;
  case NS_KEY_ENUM: {
    int idx = *(const int *)f, i = 0;
    const char *p = k->choices;
    while (i < idx && (p = strchr(p, '|'))) p++, i++;
    size_t l = p ? strcspn(p, "|") : 0;
    snprintf(buf, len, "%.*s", (int)l, p ? p : "");
    break;
  }
  case NS_KEY_LIST: {
    const NsList *l = f;
    size_t used = 0;
    buf[0] = 0;
    for (int i = 0; i < l->n && used < len; i++)
      used += (size_t)snprintf(buf + used, len - used, i ? ", %.17g" : "%.17g", l->v[i]);
    break;
  }
  case NS_KEY_TABLE: {
    const NsList *l = f;
    size_t used = 0;
    buf[0] = 0;
    for (int i = 0; i + 1 < l->n && used < len; i += 2)
      used += (size_t)snprintf(buf + used, len - used, i ? ", %.17g:%.17g" : "%.17g:%.17g",
                               l->v[i], l->v[i + 1]);
    break;
  }
  }
}

/* Shortest text that reads back to the same double, for the printed scene. */
static void short_value(const Scene *s, const NsKey *k, char *buf, size_t len) {
  if (k->type == NS_KEY_DOUBLE) {
    double v = *(const double *)cfield(s, k);
    for (int p = 6; p <= 17; p++) {
      snprintf(buf, len, "%.*g", p, v);
      if (strtod(buf, NULL) == v) return;
    }
  }
  scene_value_text(s, k, buf, len);
}

void scene_print(FILE *f, const Scene *s) {
  size_t n;
  const NsKey *k = scene_keys(&n);
  const char *sec = "";
  char buf[NS_ERR_MAX * 2];
  Scene d;
  scene_defaults(&d);
  for (size_t i = 0; i < n; i++) {
    short_value(s, &k[i], buf, sizeof buf);
    if (k[i].quiet) {
      char dv[NS_ERR_MAX * 2];
      short_value(&d, &k[i], dv, sizeof dv);
      if (!strcmp(dv, buf)) continue;
    }
    if (strcmp(sec, k[i].section)) fprintf(f, "%s[%s]\n", i ? "\n" : "", sec = k[i].section);
    fprintf(f, "%s = %s\n", k[i].key, buf);
  }
}

void scene_print_reference(FILE *f) {
  size_t n;
  const NsKey *k = scene_keys(&n);
  const char *sec = "";
  for (size_t i = 0; i < n; i++) {
    if (strcmp(sec, k[i].section)) {
      fprintf(f, "\n**[%s]**\n\n| key | type | unit | default | range / choices | meaning |\n"
                 "|---|---|---|---|---|---|\n", sec = k[i].section);
    }
    static const char *tn[] = {"number", "integer", "bool", "text", "choice", "list", "table"};
    char range[128] = "";
    if (k[i].type == NS_KEY_ENUM) snprintf(range, sizeof range, "%s", k[i].choices);
    else if (k[i].type == NS_KEY_DOUBLE || k[i].type == NS_KEY_INT || k[i].type == NS_KEY_LIST ||
             k[i].type == NS_KEY_TABLE)
      scene_range_text(&k[i], range, sizeof range);
    for (char *p = range; *p; p++)
      if (*p == '|') *p = '/';
    fprintf(f, "| `%s` | %s | %s | %s | %s | %s |\n", k[i].key, tn[k[i].type], k[i].unit,
            *k[i].dflt ? k[i].dflt : "(empty)", range, k[i].doc);
  }
}
