/* Patch groups (numerics.patch_groups, docs/studies/patch-groups.md). A slice carries many
 * cut-cell patches (>= 20 on any grid), and on an unstrained uniform fibre they all see the same
 * V, gates, channel densities, AC and strain, so integrating each is the same work repeated.
 * Patches of one slice whose kernel inputs are equal to the bit form a group; the kernel runs
 * once per group. Bit-identical to the per-patch integration: the kernel is a pure function of
 * its inputs and its per-element result does not depend on the element's position in the array
 * (the vector body and the remainder of the fast kernel agree, tests/test_patch_groups.c), so
 * every member would have got its group's result; the cable gather still sums area x current
 * over every patch in patch order (cable_kernel_gather_grouped), only reading the group's
 * current. Groups are re-formed whenever some patch's inputs change (strains from the
 * mechanics, trauma switching AC on, a checkpoint read): patches that then differ split. */
#include <stdlib.h>
#include <string.h>

#include "elec_impl.h"

int elec_groups_init(Elec *e, int mode) {
  ElecGroups *g = &e->grp;
  const ptrdiff_t np = e->ms.n, nsl = (ptrdiff_t)e->g->bundle.nfibre * e->nz;
  g->want = mode != NS_GROUPS_OFF && np > 0;
  g->lumped = mode == NS_GROUPS_LUMPED;
  if (!g->want) return NS_OK;
  int rc = membrane_state_init(&g->s, np, e->ms.cls);
  if (rc) return rc;
  g->of = malloc((size_t)np * sizeof *g->of);
  g->rep = malloc((size_t)np * sizeof *g->rep);
  g->key = malloc((size_t)np * sizeof *g->key);
  g->v = ns_alloc_double(np);
  g->area = ns_alloc_double(np);
  g->start = malloc((size_t)(nsl + 1) * sizeof *g->start);
  return g->of && g->rep && g->key && g->v && g->area && g->start ? NS_OK : NS_ERR_MEMORY;
}

void elec_groups_fini(Elec *e) {
  ElecGroups *g = &e->grp;
  membrane_state_fini(&g->s);
  free(g->of), free(g->rep), free(g->key), free(g->start);
  ns_free(g->v), ns_free(g->area);
  memset(g, 0, sizeof *g);
}

/* The kernel inputs of patch i other than V (the slice's): gates, densities, AC, strains. */
enum { GI_N = 11 };
static void inputs(const MembraneState *s, ptrdiff_t i, double x[GI_N]) {
  double v[GI_N] = {s->m[i],   s->h[i],  s->nk[i], s->gNa[i], s->gK[i],    s->gL[i],
                    s->ac[i],  s->eps[i], s->eps_pl[i], s->cls ? s->m_ls[i] : 0.0,
                    s->cls ? s->h_ls[i] : 0.0};
  memcpy(x, v, sizeof v);
}

/* A hash of the bits (so -0 and +0, or two NaNs, never merge): equal inputs, equal key. One
 * multiply-xorshift per word (a bytewise FNV was 88 dependent multiplies a patch). */
static uint64_t key_of(const double x[GI_N]) {
  uint64_t h = 0x9e3779b97f4a7c15ull, w;
  for (int q = 0; q < GI_N; q++) {
    memcpy(&w, &x[q], sizeof w);
    h = (h ^ w) * 0xff51afd7ed558ccdull;
    h ^= h >> 32;
  }
  return h;
}

static void copy_patch(MembraneState *d, ptrdiff_t j, const MembraneState *s, ptrdiff_t i) {
  d->m[j] = s->m[i], d->h[j] = s->h[i], d->nk[j] = s->nk[i];
  if (s->cls) d->m_ls[j] = s->m_ls[i], d->h_ls[j] = s->h_ls[i];
  d->gNa[j] = s->gNa[i], d->gK[j] = s->gK[i], d->gL[j] = s->gL[i], d->cm[j] = s->cm[i];
  d->ac[j] = s->ac[i], d->eps[j] = s->eps[i], d->eps_pl[j] = s->eps_pl[i];
  d->I[j] = s->I[i], d->G[j] = s->G[i];
}

void elec_groups_form(Elec *e) {
  ElecGroups *g = &e->grp;
  if (!g->want) return;
  elec_groups_sync(e); /* the per-patch record first: the groups are built from it */
  const Patches *p = &e->g->patches;
  const MembraneState *ms = &e->ms;
  const ptrdiff_t nsl = (ptrdiff_t)e->g->bundle.nfibre * e->nz;
  ptrdiff_t ng = 0;
  for (ptrdiff_t sl = 0; sl < nsl; sl++) {
    const ptrdiff_t g0 = ng; /* groups never span slices: a slice is one V */
    g->start[sl] = g0;
    for (ptrdiff_t i = p->slice_start[sl]; i < p->slice_start[sl + 1]; i++) {
      double x[GI_N], y[GI_N];
      inputs(ms, i, x);
      const uint64_t k = key_of(x);
      ptrdiff_t q = g0;
      for (; q < ng; q++)
        if (g->key[q] == k && (inputs(ms, g->rep[q], y), !memcmp(x, y, sizeof x))) break;
      if (q == ng) {
        g->rep[ng] = i, g->key[ng] = k, g->v[ng] = e->v_patch[i], g->area[ng] = 0.0;
        copy_patch(&g->s, ng, ms, i);
        ng++;
      }
      g->of[i] = (int32_t)q;
      g->area[q] += e->area_cm2[i];
    }
  }
  g->start[nsl] = ng;
  g->s.n = ng;
  /* every patch its own group (a strained fibre): the per-patch path, without the indirection
   * (the per-patch arrays are current: synced above); lumped keeps its group areas */
  g->on = ng < ms->n || g->lumped;
}

void elec_groups_sync(Elec *e) {
  ElecGroups *g = &e->grp;
  if (!g->on || !(g->stale || g->v_stale)) return;
  MembraneState *ms = &e->ms;
  const MembraneState *s = &g->s;
  const int32_t *of = g->of;
  if (g->stale)
    for (ptrdiff_t i = 0; i < ms->n; i++) {
      const int32_t q = of[i];
      ms->m[i] = s->m[q], ms->h[i] = s->h[q], ms->nk[i] = s->nk[q];
      if (ms->cls) ms->m_ls[i] = s->m_ls[q], ms->h_ls[i] = s->h_ls[q];
      ms->I[i] = s->I[q], ms->G[i] = s->G[q];
    }
  if (g->v_stale)
    for (ptrdiff_t i = 0; i < ms->n; i++) e->v_patch[i] = g->v[of[i]];
  g->stale = g->v_stale = 0;
}

ptrdiff_t elec_groups_step(Elec *e, MembraneGates scheme, double dt_ms) {
  ElecGroups *g = &e->grp;
  const Patches *p = &e->g->patches;
  const ptrdiff_t ld = e->cable.ld, ng = g->s.n;
  for (ptrdiff_t q = 0; q < ng; q++) {
    const ptrdiff_t i = g->rep[q];
    g->v[q] = e->v[p->fibre[i] * ld + p->k[i]];
  }
  g->stale = g->v_stale = 1;
  return membrane_state_step(&g->s, &e->mp, scheme, e->fast, dt_ms, g->v);
}
