/* The scene schema: one row per key. README's scene reference is generated from this table
 * (`nervesim keys`), so the documentation cannot drift from the parser. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "nervesim/scene.h"

#define OFF(field) offsetof(Scene, field)
/* NsKey.quiet is given only where set (the rows without it mean 0) */
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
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
    {"load", "amplitude", NS_KEY_ENUM, OFF(load.amplitude), "ramp", 0, 0,
     "ramp|smooth_step|table|friedlander", "", "load history: linear ramp, Abaqus SMOOTH STEP "
     "quintic over the same ramps, amplitude_table, or a Friedlander blast arriving at on_ms "
     "[docs/rate-injury.md]", 1},
    {"load", "amplitude_table", NS_KEY_TABLE, OFF(load.amplitude_table), "", -1e6, 1e6, NULL,
     "ms:1", "amplitude = table: time after on_ms : fraction of the load, linear between points, "
     "held after the last (times increasing from >= 0)", 1},
    {"load", "rate_per_s", NS_KEY_DOUBLE, OFF(load.rate_per_s), "0", 0, 1e9, NULL, "1/s",
     "stretch: engineering strain rate; sets the ramp to stretch_percent/100/rate (instead of "
     "ramp_ms; 0 = use ramp_ms)", 1},
    {"load", "blast_duration_ms", NS_KEY_DOUBLE, OFF(load.blast_duration_ms), "2", 1e-9, 1e6,
     NULL, "ms", "amplitude = friedlander: positive-phase duration t_d after the peak (the peak "
     "overpressure is pressure_kPa)", 1},
    {"load", "blast_decay", NS_KEY_DOUBLE, OFF(load.blast_decay), "1", 0, 100, NULL, "",
     "amplitude = friedlander: decay coefficient b of (1 - t*/t_d) exp(-b t*/t_d)", 1},
    {"load", "blast_rise_us", NS_KEY_DOUBLE, OFF(load.blast_rise_us), "1", 0, 1e6, NULL, "us",
     "amplitude = friedlander: rise time from arrival (on_ms) to the peak", 1},
    {"load", "blast_rise", NS_KEY_ENUM, OFF(load.blast_rise), "linear", 0, 0,
     "linear|smooth_step", "", "amplitude = friedlander: shape of the rise", 1},

    {"membrane", "enabled", NS_KEY_BOOL, OFF(membrane.enabled), "true", 0, 1, NULL, "",
     "run the membrane and cable (electrophysiology) modules"},
    {"membrane", "temperature_C", NS_KEY_DOUBLE, OFF(membrane.temperature_C), "6.3", -10, 50,
     NULL, "degC", "temperature; all HH rates scale by 3^((T - 6.3)/10) [docs/model.md c]"},
    {"membrane", "gNa_mS_cm2", NS_KEY_DOUBLE, OFF(membrane.gNa_mS_cm2), "120", 0, 1e5, NULL,
     "mS/cm^2", "peak Na conductance, unmyelinated membrane and nodes [HH 1952]"},
    {"membrane", "gK_mS_cm2", NS_KEY_DOUBLE, OFF(membrane.gK_mS_cm2), "36", 0, 1e5, NULL,
     "mS/cm^2", "peak K conductance [HH 1952]"},
    {"membrane", "gL_mS_cm2", NS_KEY_DOUBLE, OFF(membrane.gL_mS_cm2), "0.3", 0, 1e5, NULL,
     "mS/cm^2", "leak conductance [HH 1952]"},
    {"membrane", "cm_uF_cm2", NS_KEY_DOUBLE, OFF(membrane.cm_uF_cm2), "1", 1e-3, 100, NULL,
     "uF/cm^2", "membrane capacitance C0 at V = 0 [HH 1952]"},
    {"membrane", "E_Na_mV", NS_KEY_DOUBLE, OFF(membrane.E_Na_mV), "50", -200, 200, NULL, "mV",
     "unstrained Na reversal potential [ModelDB 144481]"},
    {"membrane", "E_K_mV", NS_KEY_DOUBLE, OFF(membrane.E_K_mV), "-77", -200, 200, NULL, "mV",
     "unstrained K reversal potential [ModelDB 144481]"},
    {"membrane", "E_L_mV", NS_KEY_DOUBLE, OFF(membrane.E_L_mV), "-54.387", -200, 200, NULL,
     "mV", "leak reversal, held fixed under strain so the rest moves [HH 1952 via docs/model.md c]"},
    {"membrane", "AC", NS_KEY_DOUBLE, OFF(membrane.AC), "0", 0, 1, NULL, "",
     "fraction of Na channels with the coupled left shift (Boucher 2012); 0 = intact"},
    {"membrane", "LS_mV", NS_KEY_DOUBLE, OFF(membrane.LS_mV), "2", 0, 100, NULL, "mV",
     "left shift of the affected fraction: the largest whole mV for which AC = 1 from the start "
     "moves the rest by < 1 mV (the paper: AC does not move the baseline; 10 mV makes it fire "
     "by itself) [D: docs/model.md d4]"},
    {"membrane", "trauma_onset", NS_KEY_ENUM, OFF(membrane.trauma_onset), "start", 0, 0,
     "start|strain", "", "start: the fraction AC of every traumatised fibre's channels is "
     "traumatised from t = 0 (the paper's AC); strain: a patch's AC switches on once its strain "
     "(the law's measure) reaches trauma_strain, and stays on [docs/model.md g6]"},
    {"membrane", "trauma_strain", NS_KEY_DOUBLE, OFF(membrane.trauma_strain), "0.154", 0, 10,
     NULL, "", "trauma_onset = strain: the threshold, in the law's measure. 0.154 = Bain & "
     "Meaney's 0.18 Lagrangian axial threshold as an axial log strain (ln sqrt(1.36)); as the "
     "areal strain of an incompressible fibre it is 0.08 [docs/decisions.md]"},
    {"membrane", "layer_strain", NS_KEY_BOOL, OFF(membrane.layer_strain), "true", 0, 1, NULL,
     "", "the membrane's strain is the 3 nm layer's own (in-plane from the interface, through "
     "the thickness from the traction, the piezo thinning and the layer's J2 law with its own "
     "plastic history): it feeds strain_measure, PE and Etot; false = the cut cell's strain "
     "(the measure before issue 14) [docs/model.md d1, docs/decisions.md]"},
    {"membrane", "trauma_conductance", NS_KEY_BOOL, OFF(membrane.trauma_conductance), "true", 0,
     1, NULL, "", "traumatised channels' g_Na and g_K scale with E_Na/E_Na0 and E_K/E_K0 (the "
     "paper: their conductivities follow the reversal potentials) [docs/model.md d1]"},
    {"membrane", "traumatised_fibres", NS_KEY_LIST, OFF(membrane.traumatised_fibres), "", 1, 256,
     NULL, "", "fibre numbers that carry AC; empty = every fibre"},
    {"membrane", "strain_measure", NS_KEY_ENUM, OFF(membrane.strain_measure), "axial_total", 0, 0,
     "axial_total|areal|principal_log|areal_or_plastic", "",
     "strain that drives E_Na, E_K and the shifts: axial_total = the axial (fibre-direction) "
     "component of the total log strain at the membrane, elastic + piezo + plastic (the paper); "
     "areal = Nanson area change; principal_log = largest principal log strain; "
     "areal_or_plastic = max(areal, equivalent plastic strain), the former default"},
    {"membrane", "eps_max", NS_KEY_DOUBLE, OFF(membrane.eps_max), "0.65", 1e-6, 100, NULL, "",
     "strain law: strain at which E_Na, E_K reach 0 [R: docs/model.md g4]"},
    {"membrane", "strain_exponent", NS_KEY_DOUBLE, OFF(membrane.strain_exponent), "2", 0.1, 10,
     NULL, "", "strain law exponent n [NEURITE]"},
    {"membrane", "k_shift", NS_KEY_BOOL, OFF(membrane.k_shift), "false", 0, 1, NULL, "",
     "also shift the K gates by d E_K0 as NEURITE does [docs/model.md g5]"},
    {"membrane", "prescribed_strain", NS_KEY_DOUBLE, OFF(membrane.prescribed_strain), "0", -1,
     10, NULL, "", "membrane strain (the law's measure) on every patch when mechanics is off"},
    {"membrane", "prescribed_plastic_strain", NS_KEY_DOUBLE,
     OFF(membrane.prescribed_plastic_strain), "0", 0, 10, NULL, "",
     "plastic membrane strain on every patch when mechanics is off; it enters the law only with "
     "strain_measure = areal_or_plastic (the other measures are totals: set prescribed_strain)"},
    {"membrane", "vdc_alpha_per_V2", NS_KEY_DOUBLE, OFF(membrane.vdc_alpha_per_V2), "0.02", 0,
     1e4, NULL, "1/V^2", "C(V) = C0 (1 + alpha V^2) [Alvarez & Latorre 1978]"},
    {"membrane", "theta_ka_mV", NS_KEY_DOUBLE, OFF(membrane.theta_ka_mV), "3.37", 0.01, 100,
     NULL, "mV", "Platkiewicz-Brette threshold slope k_a [D: docs/model.md e]"},
    {"membrane", "theta_Va_mV", NS_KEY_DOUBLE, OFF(membrane.theta_Va_mV), "-36.4", -200, 200,
     NULL, "mV", "Platkiewicz-Brette half-activation V_a [D: docs/model.md e]"},
    {"membrane", "myelin_lamellae", NS_KEY_INT, OFF(membrane.myelin_lamellae), "45", 1, 1000,
     NULL, "", "myelin lamellae in series with internodes [NEURITE]"},

    {"cable", "Ri_ohm_cm", NS_KEY_DOUBLE, OFF(cable.Ri_ohm_cm), "35.4", 1e-3, 1e6, NULL,
     "ohm cm", "axoplasm resistivity [HH 1952 squid]"},
    {"cable", "ends", NS_KEY_ENUM, OFF(cable.ends), "sealed", 0, 0, "sealed|clamped", "",
     "cable end condition (clamped holds V at the rest potential)"},
    {"cable", "ephaptic", NS_KEY_BOOL, OFF(cable.ephaptic), "false", 0, 1, NULL, "",
     "fibres share an extracellular longitudinal conductor (N+1 cable model); else grounded"},
    {"cable", "rho_e_ohm_cm", NS_KEY_DOUBLE, OFF(cable.rho_e_ohm_cm), "70", 1e-3, 1e6, NULL,
     "ohm cm", "extracellular resistivity for the ephaptic option [R]"},
    {"cable", "method", NS_KEY_ENUM, OFF(cable.method), "trbdf2", 0, 0,
     "auto|explicit|rkl2|implicit|cn|trbdf2", "",
     "trbdf2: TR-BDF2, L-stable and (with the linearized current) second order, two solves "
     "per step; implicit: backward Euler (L-stable, 1st order); cn: Crank-Nicolson (the "
     "Hines/NEURON second-order scheme, but it rings at myelinated node edges: README "
     "decisions); auto: explicit when the membrane step is within the diffusion limit, else "
     "RKL2 super-steps"},
    {"cable", "rkl2_stages", NS_KEY_INT, OFF(cable.rkl2_stages), "0", 0, 100000, NULL, "",
     "RKL2 stages per membrane step (0 = the fewest that are stable)"},

    {"stimulus", "enabled", NS_KEY_BOOL, OFF(stimulus.enabled), "true", 0, 1, NULL, "",
     "apply the stimulus"},
    {"stimulus", "kind", NS_KEY_ENUM, OFF(stimulus.kind), "gaussian", 0, 0,
     "gaussian|point|gaussian_voltage", "",
     "gaussian: a Gaussian current density along z; point: a current into one cable node; "
     "gaussian_voltage: a Gaussian depolarisation along z of amplitude_mV (the paper's "
     "stimulus), delivered as the charge C_m dV over each pulse"},
    {"stimulus", "fibre", NS_KEY_INT, OFF(stimulus.fibre), "3", 1, 256, NULL, "",
     "stimulated fibre (the paper stimulates fibre #3)"},
    {"stimulus", "centre_fraction", NS_KEY_DOUBLE, OFF(stimulus.centre_fraction), "0.5", 0, 1,
     NULL, "length", "Gaussian centre along z"},
    {"stimulus", "width_fraction", NS_KEY_DOUBLE, OFF(stimulus.width_fraction), "0.15", 1e-4,
     10, NULL, "length", "Gaussian sigma along z"},
    {"stimulus", "amplitude_uA_cm2", NS_KEY_DOUBLE, OFF(stimulus.amplitude_uA_cm2), "40", 0,
     1e6, NULL, "uA/cm^2", "peak (inward, depolarising) current density of the Gaussian"},
    {"stimulus", "amplitude_mV", NS_KEY_DOUBLE, OFF(stimulus.amplitude_mV), "30", 0, 1000,
     NULL, "mV", "kind = gaussian_voltage: peak depolarisation of the Gaussian (a "
     "supra-threshold value; the paper does not give it)"},
    {"stimulus", "start_ms", NS_KEY_LIST, OFF(stimulus.start_ms), "20, 100", 0, 1e6, NULL, "ms",
     "pulse start times: one during loading, one after unloading [R: docs/model.md e]"},
    {"stimulus", "duration_ms", NS_KEY_DOUBLE, OFF(stimulus.duration_ms), "1", 1e-6, 1e6, NULL,
     "ms", "duration of each pulse"},
    {"stimulus", "point_z_fraction", NS_KEY_DOUBLE, OFF(stimulus.point_z_fraction), "0", 0, 1,
     NULL, "length", "kind = point: position of the injected node"},
    {"stimulus", "point_nA", NS_KEY_DOUBLE, OFF(stimulus.point_nA), "1", -1e9, 1e9, NULL, "nA",
     "kind = point: injected current (positive depolarises)"},

    {"mechanics", "enabled", NS_KEY_BOOL, OFF(mechanics.enabled), "true", 0, 1, NULL, "",
     "run the solid mechanics (it sleeps while nothing drives it)"},
    {"mechanics", "mode", NS_KEY_ENUM, OFF(mechanics.mode), "quasistatic", 0, 0,
     "quasistatic|dynamic", "", "quasistatic: dynamic relaxation to equilibrium at each load "
     "change; dynamic: central difference with physical density"},
    {"mechanics", "formulation", NS_KEY_ENUM, OFF(mechanics.formulation), "jaumann", 0, 0,
     "jaumann|log", "", "Jaumann-rate hypoelastoplastic (production) or Hencky exponential-map "
     "(verification)"},
    {"mechanics", "release", NS_KEY_ENUM, OFF(mechanics.release), "force", 0, 0,
     "force|displacement", "", "how a stretch is removed at off_ms: release the end (plastic "
     "strain stays) or drive it back to zero"},
    {"mechanics", "solver", NS_KEY_ENUM, OFF(mechanics.solver), "cg", 0, 0, "relax|fas|cg", "",
     "quasistatic solver: damped dynamic relaxation, FAS multigrid (grid-independent V-cycles, "
     "Galerkin coarse levels; slower than cg here: docs/studies/fas.md), or nonlinear conjugate "
     "gradients preconditioned by the Gershgorin masses"},
    {"mechanics", "elastic_increment", NS_KEY_DOUBLE, OFF(mechanics.elastic_increment), "1",
     1e-6, 1, NULL, "load", "largest load-factor step while no cell yields (path-independent)"},
    {"mechanics", "elastic_strain", NS_KEY_DOUBLE, OFF(mechanics.elastic_strain), "0.02", 1e-6,
     1, NULL, "", "largest displacement-gradient change of one elastic step"},
    {"mechanics", "cg_coarse", NS_KEY_BOOL, OFF(mechanics.cg_coarse), "true", 0, 1, NULL, "",
     "cg: add a coarse correction from smooth global displacement shapes to the preconditioner"},
    {"mechanics", "hourglass", NS_KEY_DOUBLE, OFF(mechanics.hourglass), "0.05", 0, 1, NULL, "",
     "Flanagan-Belytschko stiffness hourglass coefficient"},
    {"mechanics", "max_increment", NS_KEY_DOUBLE, OFF(mechanics.max_increment), "0.02", 1e-6, 1,
     NULL, "load", "largest load-factor change per quasistatic increment"},
    {"mechanics", "tol_force", NS_KEY_DOUBLE, OFF(mechanics.tol_force), "1e-4", 1e-14, 1, NULL,
     "", "converged when |residual| <= tol |reaction or applied force|"},
    {"mechanics", "tol_energy", NS_KEY_DOUBLE, OFF(mechanics.tol_energy), "1e-10", 1e-20, 1,
     NULL, "", "and kinetic <= tol x internal energy"},
    {"mechanics", "mass_safety", NS_KEY_DOUBLE, OFF(mechanics.mass_safety), "1.1", 1, 100, NULL,
     "", "fictitious masses = safety x Gershgorin bound (>= 1 keeps every node stable)"},
    {"mechanics", "eig_tol", NS_KEY_DOUBLE, OFF(mechanics.eig_tol), "1e-6", 0, 1, NULL, "",
     "re-solve when the eigenstrain changed by more than this since the last equilibrium"},
    {"mechanics", "max_iter", NS_KEY_INT, OFF(mechanics.max_iter), "200000", 10, 2000000000,
     NULL, "", "relaxation sweeps allowed per increment before reporting no convergence"},
    {"mechanics", "dt_safety", NS_KEY_DOUBLE, OFF(mechanics.dt_safety), "0.9", 0.01, 1, NULL, "",
     "dynamic: step = safety x element stable limit"},
    {"mechanics", "dt_growth", NS_KEY_DOUBLE, OFF(mechanics.dt_growth), "1.05", 1, 10, NULL, "",
     "dynamic: largest step ratio between steps"},
    {"mechanics", "dt_fixed_ns", NS_KEY_DOUBLE, OFF(mechanics.dt_fixed_ns), "0", 0, 1e12, NULL,
     "ns", "dynamic: fixed step (0 = automatic); one above the limit is refused"},
    {"mechanics", "mass_scale_dt_ns", NS_KEY_DOUBLE, OFF(mechanics.mass_scale_dt_ns), "0", 0,
     1e12, NULL, "ns", "dynamic: selective mass scaling to this element step (0 = off)"},
    {"mechanics", "dt_min_fraction", NS_KEY_DOUBLE, OFF(mechanics.dt_min_fraction), "1e-3", 0,
     0.5, NULL, "", "dynamic: stop with a fault when the automatic step falls below this "
     "fraction of the first step (a crushed element; 0 = never)"},
    {"mechanics", "bulk_viscosity_linear", NS_KEY_DOUBLE, OFF(mechanics.bulk_viscosity_linear),
     "0.01", 0, 10, NULL, "", "dynamic: linear bulk viscosity (docs/studies/bulk-viscosity.md; "
     "was 0.06)"},
    {"mechanics", "bulk_viscosity_quadratic", NS_KEY_DOUBLE,
     OFF(mechanics.bulk_viscosity_quadratic), "1.2", 0, 100, NULL, "",
     "dynamic: quadratic bulk viscosity"},
    {"mechanics", "history_stride", NS_KEY_INT, OFF(mechanics.history_stride), "100", 1,
     1000000000, NULL, "", "dynamic: record the history every n steps"},

    {"material", "E_GPa", NS_KEY_DOUBLE, OFF(material.E_GPa), "1", 1e-12, 1e6, NULL, "GPa",
     "Young's modulus of the fibre (ICM and membrane; the paper's J2 law) [U: seed]"},
    {"material", "nu", NS_KEY_DOUBLE, OFF(material.nu), "0.499", -0.99, 0.4999, NULL, "",
     "fibre Poisson's ratio: near-incompressibility as a measured knob (0.499: docs/model.md b; "
     "0.49 puts 2 % error on the membrane's areal strain under stretch, "
     "docs/studies/wp-coupling.md)"},
    {"material", "density_kg_m3", NS_KEY_DOUBLE, OFF(material.density_kg_m3), "1000", 1e-6, 1e6,
     NULL, "kg/m^3", "density of every region (dynamic mode) [R]"},
    {"material", "hardening", NS_KEY_ENUM, OFF(material.hardening), "abaqus", 0, 0,
     "abaqus|literal|elastic", "", "fibre and myelin yield curve: abaqus: table pairs are (true "
     "stress, plastic strain); literal: (stress, total strain); elastic: no yield "
     "[docs/model.md g2]"},
    {"material", "hardening_stress_GPa", NS_KEY_LIST, OFF(material.hardening_stress_GPa),
     "0.21, 0.65", 1e-12, 1e6, NULL, "GPa", "yield stress table, flat after the last point"},
    {"material", "hardening_strain", NS_KEY_LIST, OFF(material.hardening_strain), "0, 0.65", 0,
     100, NULL, "", "plastic (abaqus) or total (literal) strain of each table point"},
    {"material", "myelin_E_GPa", NS_KEY_DOUBLE, OFF(material.myelin_E_GPa), "1", 1e-12, 1e6,
     NULL, "GPa", "Young's modulus of the myelin (cut cells of internodes), with the fibre's "
     "yield curve; the paper gives one J2 law for membrane, ICM and myelin [U: seed]"},
    {"material", "myelin_nu", NS_KEY_DOUBLE, OFF(material.myelin_nu), "0.499", -0.99, 0.4999,
     NULL, "", "Poisson's ratio of the myelin (as nu)"},
    {"material", "ecm_law", NS_KEY_ENUM, OFF(material.ecm_law), "elastic", 0, 0, "elastic|j2", "",
     "ECM (endoneurium) law: elastic, or j2 with the fibre's yield curve (ecm_law = j2, "
     "ecm_E_GPa = 1, mixing = centre is the uniform model before issue 14: "
     "scenes/paper/variant_uniform.ini)"},
    {"material", "ecm_E_GPa", NS_KEY_DOUBLE, OFF(material.ecm_E_GPa), "0.0052", 1e-12, 1e6, NULL,
     "GPa", "ECM Young's modulus: 5.2 MPa, the tensile modulus of whole bovine optic nerve "
     "(J Biomech Eng 139:101010, 2017), an upper bound for its matrix "
     "[R: docs/region-materials.md]"},
    {"material", "ecm_nu", NS_KEY_DOUBLE, OFF(material.ecm_nu), "0.499", -0.99, 0.4999, NULL, "",
     "ECM Poisson's ratio (hydrated tissue, near-incompressible as nu)"},
    {"material", "mixing", NS_KEY_ENUM, OFF(material.mixing), "voigt", 0, 0,
     "centre|voigt|reuss|geometric|laminate", "", "material of a cell cut by a fibre surface, "
     "from its exact fibre volume fraction: laminate (Backus average about the surface normal: "
     "harmonic across, arithmetic along), voigt (arithmetic K and G), reuss (harmonic), "
     "geometric (log-mean), or centre (the material at the cell centre, a staircase) "
     "[docs/region-materials.md]"},

    {"coupling", "piezo", NS_KEY_BOOL, OFF(coupling.piezo), "true", 0, 1, NULL, "",
     "voltage -> mechanics: the membrane's piezo thickness change as an eigenstrain of its cut "
     "cells (nodes of Ranvier only in myelinated fibres); needs both modules"},
    {"coupling", "strain", NS_KEY_BOOL, OFF(coupling.strain), "true", 0, 1, NULL, "",
     "mechanics -> membrane: each patch's areal and plastic strain drive its channels"},
    {"coupling", "piezo_nm_per_100mV", NS_KEY_DOUBLE, OFF(coupling.piezo_nm_per_100mV), "1",
     -100, 100, NULL, "nm/100mV", "thinning per depolarisation [U: seed, Zhang et al. 2001]"},
    {"coupling", "piezo_tol_mV", NS_KEY_DOUBLE, OFF(coupling.piezo_tol_mV), "2", 1e-6, 1e3,
     NULL, "mV", "re-solve the mechanics when some patch's V moved this much since the last "
     "piezo equilibrium"},
    {"coupling", "piezo_plastic", NS_KEY_BOOL, OFF(coupling.piezo_plastic), "false", 0, 1, NULL,
     "", "false: a piezo re-solve at a held load is elastic about the committed plastic state "
     "(no return mapping; measured error in README decisions); true: full J2 return in it too"},

    {"numerics", "dt_us", NS_KEY_DOUBLE, OFF(numerics.dt_us), "5", 1e-6, 1e6, NULL, "us",
     "membrane (electrical) time step (5 us: <= 0.5 mV on fibre #3 in every work-precision scene with trbdf2, docs/studies/work-precision.md)"},
    {"numerics", "gate_scheme", NS_KEY_ENUM, OFF(numerics.gate_scheme), "rl", 0, 0, "rl|fe|rl2",
     "", "gates: Rush-Larsen, forward Euler, or the Strang-split second-order variant"},
    {"numerics", "fast_kernels", NS_KEY_BOOL, OFF(numerics.fast_kernels), "true", 0, 1, NULL, "",
     "use the fast-math (vectorised exp) membrane kernel; false = strict IEEE twin"},
    {"numerics", "patch_groups", NS_KEY_ENUM, OFF(numerics.patch_groups), "on", 0, 0,
     "off|on|lumped", "",
     "on: the membrane patches of one slice whose inputs are identical (gates, strains, AC, "
     "channel densities) are integrated once, as one group, and the cable still sums area x "
     "current patch by patch: bit-identical to off; lumped: the cable takes each group's "
     "current x its total area (round-off from off, a fraction of the gather's work; "
     "docs/studies/patch-groups.md)"},
    {"numerics", "settle_ms", NS_KEY_DOUBLE, OFF(numerics.settle_ms), "50", 0, 1e4, NULL, "ms",
     "before t = 0 the electrical state relaxes this long unstimulated and uncoupled, from each "
     "slice's own rest to the cable's (myelinated fibres: nodes and internodes differ)"},
    {"numerics", "current_coupling", NS_KEY_ENUM, OFF(numerics.current_coupling), "auto", 0,
     0, "explicit|linearized|auto", "",
     "ionic current in the cable step: explicit = frozen at the step start (first order); "
     "linearized = I + dI/dV (V_new - V) inside the implicit solve (needs cable.method = "
     "implicit, cn or trbdf2; with cn or trbdf2 second order, cn being the Hines/NEURON "
     "Crank-Nicolson scheme); auto = linearized with an implicit, cn or trbdf2 cable, else "
     "explicit"},
    {"numerics", "allow_coarse_dt", NS_KEY_BOOL, OFF(numerics.allow_coarse_dt), "false", 0, 1,
     NULL, "", "run although dt_us is above the estimated spike rise time (refused otherwise: "
     "README \"Plausibility checks\")", 1},
    {"numerics", "max_steps", NS_KEY_DOUBLE, OFF(numerics.max_steps), "1e8", 1, 1e15, NULL, "",
     "refuse scenes needing more membrane steps ((t_end_ms + settle_ms) / dt_us) than this", 1},
    {"numerics", "dt_control", NS_KEY_ENUM, OFF(numerics.dt_control), "fixed", 0, 0,
     "fixed|adaptive", "", "membrane step: fixed = dt_us throughout; adaptive = chosen per step "
     "from the embedded TR-BDF2 error estimate of V (Hosea & Shampine 1996; needs cable.method "
     "= trbdf2), starting at dt_us, landing on stimulus, load, probe and snapshot times "
     "(docs/studies/adaptive-step.md)"},
    {"numerics", "dt_atol_mV", NS_KEY_DOUBLE, OFF(numerics.dt_atol_mV), "0.01", 1e-9, 1e3, NULL,
     "mV", "adaptive: bound on the estimated local error of V per step, max over the nodes (the "
     "gates' own error is not estimated)"},
    {"numerics", "dt_min_us", NS_KEY_DOUBLE, OFF(numerics.dt_min_us), "0.1", 1e-6, 1e6, NULL,
     "us", "adaptive: smallest step (a step this short is taken even above the tolerance)"},
    {"numerics", "dt_max_us", NS_KEY_DOUBLE, OFF(numerics.dt_max_us), "1000", 1e-6, 1e7, NULL,
     "us", "adaptive: largest step"},

    {"output", "probe_interval_ms", NS_KEY_DOUBLE, OFF(output.probe_interval_ms), "0.05", 1e-6,
     1e6, NULL, "ms", "sampling interval of probe time series"},
    {"output", "snapshot_interval_ms", NS_KEY_DOUBLE, OFF(output.snapshot_interval_ms), "0", 0,
     1e6, NULL, "ms", "field snapshot interval (0 = only the final state)"},
    {"output", "xdmf", NS_KEY_BOOL, OFF(output.xdmf), "true", 0, 1, NULL, "",
     "write an XDMF sidecar so ParaView opens the grid and fields"},
    {"output", "probe_fibres", NS_KEY_LIST, OFF(output.probe_fibres), "", 1, 256, NULL, "",
     "fibres with a probe (named f<N>); empty = every fibre"},
    {"output", "probe_z_fraction", NS_KEY_DOUBLE, OFF(output.probe_z_fraction), "0.5", 0, 1,
     NULL, "length", "axial position of the probes"},
    {"output", "probe_off_grid", NS_KEY_BOOL, OFF(output.probe_off_grid), "false", 0, 1, NULL,
     "", "accept a probe interval that is not a whole number of membrane steps (each sample is "
     "then taken at the first step at or after a multiple of the interval, up to one step "
     "late); an interval below the step is refused either way", 1},

    {"electrical", "model", NS_KEY_ENUM, OFF(electrical.model), "cable", 0, 0, "cable|patch",
     "", "cable: one cable per fibre of the bundle; patch: one space-clamped (isopotential) "
     "membrane patch with the [membrane] values, current or voltage clamp ([clamp]; mechanics "
     "off, a single unmyelinated fibre; docs/hh-patch.md)", 1},

    {"clamp", "mode", NS_KEY_ENUM, OFF(clamp.mode), "current", 0, 0, "current|voltage", "",
     "model = patch: current clamp (the [stimulus] pulses as current density, kind = gaussian "
     "amplitude) or voltage clamp (V held at hold_mV, stepped to step_mV on [on_ms, off_ms))", 1},
    {"clamp", "hold_mV", NS_KEY_DOUBLE, OFF(clamp.hold_mV), "-65", -200, 200, NULL, "mV",
     "voltage clamp: holding potential (the gates start at its steady state)", 1},
    {"clamp", "step_mV", NS_KEY_DOUBLE, OFF(clamp.step_mV), "0", -200, 200, NULL, "mV",
     "voltage clamp: potential of the step", 1},
    {"clamp", "on_ms", NS_KEY_DOUBLE, OFF(clamp.on_ms), "1", 0, 1e6, NULL, "ms",
     "voltage clamp: step start (a whole number of membrane steps)", 1},
    {"clamp", "off_ms", NS_KEY_DOUBLE, OFF(clamp.off_ms), "6", 0, 1e6, NULL, "ms",
     "voltage clamp: step end, back to hold_mV (a whole number of membrane steps)", 1},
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
