/* Private to the driver: the paper's probe slices and their summary columns (sim_probes.c). */
#pragma once

#include "nervesim/geometry.h"
#include "nervesim/io.h"
#include "nervesim/output.h"
#include "electric/elec.h"
#include "sim_mech.h"

/* After the run: choose each fibre's maxur / maxuz / maxV slices, add their summary columns and
 * write /profiles/f<N>/{V_mV, ur_nm, uz_nm, Etot, PE} (slice x sample) and /profiles/time_ms.
 * e or m may be NULL (that module is off). Returns an NsStatus (NS_ERR_IO, NS_ERR_MEMORY);
 * err names the dataset or column. */
int probes_paper(const Scene *s, const Geometry *g, const Elec *e, const Mechs *m, hid_t out,
                 NsSummary *sum, NsError *err);
