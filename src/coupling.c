/* The coupling between the electrical module and the solid (docs/design.md §2, docs/model.md d2), both
 * ways when both run: the piezo eigenstrain (membrane thinning with V) goes to the solid when
 * some patch's V moved piezo_tol_mV since the last piezo equilibrium; the solid's patch
 * strains go to the membrane after every solve. The coupling owns its exchange buffers and
 * talks to the modules only through their public calls. */
#include "coupling.h"

#include <stdlib.h>
#include <string.h>

#include "nervesim/common.h"
#include "nervesim/kernels/couple.h"

struct Coupling {
  Elec *e;
  Mechs *m;
  const Geometry *g;
  int piezo, strain;
  double kappa_nm_per_mV, tol_mV;
  double *vrest, *vref, *weight, *cell_volume; /* per patch, per cell */
  double *eig;                                 /* piezo eigenstrain, 6 x cs */
  ptrdiff_t cs;
  double *eps, *eps_pl;                        /* per patch: the solid's strains */
  double *dt;                                  /* per patch: piezo thickness change (m) */
  long piezo_solves;
};

int coupling_create(Coupling **out, const Scene *s, const Geometry *g, Elec *e, Mechs *m) {
  Coupling *c = calloc(1, sizeof *c);
  *out = c;
  if (!c) return NS_ERR_MEMORY;
  if (!e || !m) return NS_OK;
  c->e = e, c->m = m, c->g = g;
  c->piezo = s->coupling.piezo, c->strain = s->coupling.strain;
  c->kappa_nm_per_mV = s->coupling.piezo_nm_per_100mV / 100.0;
  c->tol_mV = s->coupling.piezo_tol_mV;
  ptrdiff_t np = g->patches.n, nc = g->grid.ncell;
  c->cs = ns_pad(nc);
  c->vrest = ns_alloc_double(np), c->vref = ns_alloc_double(np);
  c->weight = ns_alloc_double(np), c->cell_volume = ns_alloc_double(nc);
  c->eps = ns_alloc_double(np), c->eps_pl = ns_alloc_double(np);
  if (!c->vrest || !c->vref || !c->weight || !c->cell_volume || !c->eps || !c->eps_pl)
    return NS_ERR_MEMORY;
  /* zeroed: the kernel overwrites only the cut cells, every other cell keeps 0 */
  if (c->piezo && (!(c->eig = ns_alloc_double(6 * c->cs)) || !(c->dt = ns_alloc_double(np))))
    return NS_ERR_MEMORY;
  const double *v = elec_patch_voltage(e);
  for (ptrdiff_t p = 0; p < np; p++) {
    c->vrest[p] = c->vref[p] = v[p];
    /* piezo only where the membrane is active: nodes of Ranvier in myelinated fibres */
    c->weight[p] = g->bundle.myelinated ? g->patches.node_fraction[p] : 1.0;
  }
  for (ptrdiff_t cell = 0; cell < nc; cell++) {
    int i, j, k;
    grid_cell_ijk(&g->grid, cell, &i, &j, &k);
    c->cell_volume[cell] = g->grid.hx[i] * g->grid.hy[j] * g->grid.hz[k];
  }
  return NS_OK;
}

void coupling_destroy(Coupling *c) {
  if (!c) return;
  ns_free(c->vrest), ns_free(c->vref), ns_free(c->weight), ns_free(c->cell_volume);
  ns_free(c->eig), ns_free(c->eps), ns_free(c->eps_pl), ns_free(c->dt);
  free(c);
}

int coupling_piezo(Coupling *c, NsTimers *tm) {
  if (!c->piezo) return 0;
  int id = ns_timer_id(tm, "coupling"), solve = 0;
  ns_timer_start(tm, id);
  const Patches *p = &c->g->patches;
  const double *v = elec_patch_voltage(c->e);
  if (couple_max_change(p->n, v, c->vref) > c->tol_mV) {
    couple_piezo_eigenstrain(p->n, p->cell, p->nx, p->ny, p->area, c->weight, v, c->vrest,
                             c->kappa_nm_per_mV, c->cell_volume, c->cs, c->eig);
    mechs_set_eigenstrain(c->m, c->eig, c->cs);
    couple_piezo_thinning(p->n, c->weight, v, c->vrest, c->kappa_nm_per_mV, c->dt);
    mechs_set_layer_thinning(c->m, c->dt); /* the layer's piezo part, at the same V */
    memcpy(c->vref, v, (size_t)p->n * sizeof(double));
    c->piezo_solves++;
    solve = 1;
  }
  ns_timer_stop(tm, id);
  return solve;
}

void coupling_strains(Coupling *c) {
  if (!c->strain) return;
  if (mechs_patch_strains(c->m, c->eps, c->eps_pl)) elec_set_patch_strains(c->e, c->eps, c->eps_pl);
  elec_update_trauma(c->e);
}

/* The piezo reference voltages and the update counter; names as the loop's table always had
 * them (/state/loop), so checkpoints of earlier builds still resume. The eigenstrain buffer
 * needs no entry: the solid checkpoints its own copy, and the next piezo update rewrites
 * every cut cell of the buffer before handing it over. */
size_t coupling_state_fields(Coupling *c, CkptField *t) {
  size_t np = c->g ? (size_t)c->g->patches.n : 0;
  t[0] = CKPT_ARR("vrest", c->vrest, np);
  t[1] = CKPT_ARR("vref", c->vref, np);
  t[2] = CKPT_VAL("piezo_solves", &c->piezo_solves);
  return COUPLING_NFIELD;
}

long coupling_piezo_solves(const Coupling *c) { return c->piezo_solves; }

int coupling_write(const Coupling *c, hid_t out, NsError *err) {
  if (!c->piezo) return NS_OK;
  return io_attr_i64(out, "/mechanics", "piezo_updates", c->piezo_solves, err);
}
