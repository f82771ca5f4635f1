/* Private to the driver: the two-way coupling of the electrical module and the solid, through
 * their public calls only (electric/elec.h, sim_mech.h). Inactive (every call a no-op) unless
 * both modules run. */
#pragma once

#include "electric/elec.h"
#include "nervesim/checkpoint.h"
#include "nervesim/timers.h"
#include "sim_mech.h"

typedef struct Coupling Coupling;

/* e, m and g are borrowed and must outlive the coupling; e or m NULL: inactive. */
int coupling_create(Coupling **c, const Scene *s, const Geometry *g, Elec *e, Mechs *m);
void coupling_destroy(Coupling *c);
/* After an electrical step: when piezo coupling is on and some patch's V moved piezo_tol_mV
 * since the last piezo equilibrium, the new eigenstrain goes to the solid. 1: the solid must
 * re-solve in this step. */
int coupling_piezo(Coupling *c, NsTimers *tm);
/* After a solve: the solid's patch strains to the membrane (when it moved), then trauma. */
void coupling_strains(Coupling *c);
/* The coupling's evolving state for the loop's checkpoint table: writes at most
 * COUPLING_NFIELD fields to t (absent ones with a NULL pointer, which ckpt_table skips) and
 * returns how many. */
enum { COUPLING_NFIELD = 3 };
size_t coupling_state_fields(Coupling *c, CkptField *t);
/* Piezo re-solves so far. coupling_write: the /mechanics attribute piezo_updates (only with
 * piezo on); an NsStatus, err names the file. */
long coupling_piezo_solves(const Coupling *c);
int coupling_write(const Coupling *c, hid_t out, NsError *err);
