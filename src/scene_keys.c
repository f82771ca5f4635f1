/* The scene schema: one row per key. README's scene reference is generated from this table
 * (`nervesim keys`), so the documentation cannot drift from the parser. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "nervesim/scene.h"

#define OFF(field) offsetof(Scene, field)
#define BIG 1e300

static const NsKey KEYS[] = {
    {"scene", "name", NS_KEY_STRING, OFF(scene.name), "default", 0, 0, NULL, "",
     "scene name, stored in the output and used by sweeps"},
    {"scene", "t_end_ms", NS_KEY_DOUBLE, OFF(scene.t_end_ms), "140", 1e-6, 1e6, NULL, "ms",
     "simulated time"},

    {"bundle", "size", NS_KEY_ENUM, OFF(bundle.size), "small", 0, 0, "small|big", "",
     "preset: big multiplies every length (diameters, gaps, margins, length, node length and "
     "spacing, explicit centres) by 2; the membrane thickness is kept"},
    {"bundle", "fibre_type", NS_KEY_ENUM, OFF(bundle.fibre_type), "unmyelinated", 0, 0,
     "unmyelinated|myelinated", "",
     "myelinated fibres have active nodes of Ranvier and myelinated passive internodes"},
    {"bundle", "layout", NS_KEY_ENUM, OFF(bundle.layout), "grid", 0, 0, "grid|list", "",
     "grid: rows x cols identical fibres; list: centres_um and diameters_um"},
    {"bundle", "rows", NS_KEY_INT, OFF(bundle.rows), "2", 1, 16, NULL, "",
     "fibre rows (along y) for layout = grid"},
    {"bundle", "cols", NS_KEY_INT, OFF(bundle.cols), "2", 1, 16, NULL, "",
     "fibre columns (along x) for layout = grid"},
    {"bundle", "diameter_um", NS_KEY_DOUBLE, OFF(bundle.diameter_um), "0.7", 1e-3, 1e4, NULL,
     "um", "fibre (ICM + membrane) outer diameter, small bundle [R: human optic nerve]"},
    {"bundle", "gap_fraction", NS_KEY_DOUBLE, OFF(bundle.gap_fraction), "0.1", 0, 100, NULL,
     "diameters", "ECM gap between neighbouring fibre surfaces"},
    {"bundle", "margin_fraction", NS_KEY_DOUBLE, OFF(bundle.margin_fraction), "0.5", 0, 100,
     NULL, "diameters", "ECM margin between the outermost fibre surfaces and the box"},
    {"bundle", "length_um", NS_KEY_DOUBLE, OFF(bundle.length_um), "20", 1e-3, 1e6, NULL, "um",
     "bundle length along z"},
    {"bundle", "membrane_thickness_nm", NS_KEY_DOUBLE, OFF(bundle.membrane_thickness_nm), "3",
     0.1, 1e4, NULL, "nm", "membrane thickness (not scaled by size = big)"},
    {"bundle", "node_length_um", NS_KEY_DOUBLE, OFF(bundle.node_length_um), "1", 1e-3, 1e6,
     NULL, "um", "node of Ranvier length (myelinated)"},
    {"bundle", "node_spacing_um", NS_KEY_DOUBLE, OFF(bundle.node_spacing_um), "10", 1e-3, 1e6,
     NULL, "um", "node centre-to-centre spacing; the first node is centred at half a spacing"},
    {"bundle", "centres_um", NS_KEY_LIST, OFF(bundle.centres_um), "", -1e6, 1e6, NULL, "um",
     "layout = list: x1,y1, x2,y2, ... fibre centres relative to the box corner"},
    {"bundle", "diameters_um", NS_KEY_LIST, OFF(bundle.diameters_um), "", 1e-3, 1e4, NULL, "um",
     "layout = list: one outer diameter per fibre (a single value applies to all)"},

    {"grid", "cells_per_diameter", NS_KEY_INT, OFF(grid.cells_per_diameter), "10", 1, 4096,
     NULL, "", "in-plane cells across the smallest fibre diameter (at least 6)"},
    {"grid", "hz_um", NS_KEY_DOUBLE, OFF(grid.hz_um), "0.25", 1e-6, 1e6, NULL, "um",
     "axial cell size (rounded so that a whole number of cells fills the length)"},
    {"grid", "x_edges_um", NS_KEY_LIST, OFF(grid.x_edges_um), "", -1e6, 1e6, NULL, "um",
     "explicit increasing node coordinates along x (graded grids); empty = uniform"},
    {"grid", "y_edges_um", NS_KEY_LIST, OFF(grid.y_edges_um), "", -1e6, 1e6, NULL, "um",
     "explicit node coordinates along y; empty = uniform"},
    {"grid", "z_edges_um", NS_KEY_LIST, OFF(grid.z_edges_um), "", -1e6, 1e6, NULL, "um",
     "explicit node coordinates along z; empty = uniform"},
    {"grid", "max_memory_GiB", NS_KEY_DOUBLE, OFF(grid.max_memory_GiB), "8", 1e-3, 1e4, NULL,
     "GiB", "refuse scenes whose memory estimate exceeds this, before allocating"},

    {"load", "type", NS_KEY_ENUM, OFF(load.type), "none", 0, 0, "none|pressure|stretch", "",
     "mechanical load: lateral pressure on the outer surface, or axial end displacement"},
    {"load", "pressure_kPa", NS_KEY_DOUBLE, OFF(load.pressure_kPa), "0", 0, 1e7, NULL, "kPa",
     "lateral pressure (type = pressure); the paper uses 25 (mild) and 192 (severe)"},
    {"load", "stretch_percent", NS_KEY_DOUBLE, OFF(load.stretch_percent), "0", 0, 500, NULL,
     "%", "axial engineering strain from end displacement (type = stretch)"},
    {"load", "on_ms", NS_KEY_DOUBLE, OFF(load.on_ms), "2", 0, 1e6, NULL, "ms",
     "load applied (as a step, or the start of the ramp)"},
    {"load", "off_ms", NS_KEY_DOUBLE, OFF(load.off_ms), "67", 0, 1e6, NULL, "ms",
     "load removed"},
    {"load", "ramp_ms", NS_KEY_DOUBLE, OFF(load.ramp_ms), "0", 0, 1e6, NULL, "ms",
     "ramp time for loading and unloading (0 = step)"},

    {"output", "probe_interval_ms", NS_KEY_DOUBLE, OFF(output.probe_interval_ms), "0.05", 1e-6,
     1e6, NULL, "ms", "sampling interval of probe time series"},
    {"output", "snapshot_interval_ms", NS_KEY_DOUBLE, OFF(output.snapshot_interval_ms), "0", 0,
     1e6, NULL, "ms", "field snapshot interval (0 = only the final state)"},
    {"output", "xdmf", NS_KEY_BOOL, OFF(output.xdmf), "true", 0, 1, NULL, "",
     "write an XDMF sidecar so ParaView opens the grid and fields"},
};

const NsKey *scene_keys(size_t *count) {
  *count = sizeof KEYS / sizeof KEYS[0];
  return KEYS;
}

const NsKey *scene_key_find(const char *section, const char *key) {
  size_t n;
  const NsKey *k = scene_keys(&n);
  for (size_t i = 0; i < n; i++)
    if (!strcmp(k[i].section, section) && !strcmp(k[i].key, key)) return &k[i];
  return NULL;
}
