/* The paper's probes (Cinelli et al.: Table 1, Figures 3 and 5-7) chosen after the run from the
 * slice profiles of every fibre, by these rules:
 * - maxur: the slice whose area-mean radial (normal) displacement has the largest magnitude at
 *   the last probe time of the loading window [on_ms, off_ms) (Fig. 3, Table 1);
 * - maxuz: the same for the axial displacement (Figs 5 and 6: "the node of maximum displacement
 *   along the bundle axis");
 * - maxV: the slice with the highest potential over the run (Fig. 7);
 * - paper_*: the paper's own readings, beside ours: the fibre's highest V during the loading
 *   window [on_ms, off_ms) and after it (any slice; and at the maxuz slice during loading,
 *   Figs 5-6), and its largest PE and E_tot over all
 *   slices at the sample of its peak V (mechs_summary adds the patch radial displacement of
 *   largest magnitude in the same two windows).
 * Displacement slices within 0.1 % of the largest are tied and go to the one nearest the middle
 * of the bundle; other ties to the lowest index. Without a loading window the last sample is
 * used. */
#include "sim_probes.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nervesim/common.h"

/* Last sample in [on, off); the last sample overall when none is. */
static int loaded_sample(const double *t, int n, double on, double off) {
  int s = n - 1;
  for (int i = 0; i < n; i++)
    if (t[i] >= on && t[i] < off) s = i;
  return s;
}

/* Slices within 0.1 % of the largest magnitude are tied (a uniform stretch leaves them equal
 * to the solver's tolerance, and noise would pick one): the tie goes to the slice nearest the
 * middle of the bundle, the lower one of two. */
static int argmax_abs_at(const double *q, int nz, int cap, int s) {
  double m = 0.0;
  for (int k = 0; k < nz; k++) m = fmax(m, fabs(q[(ptrdiff_t)k * cap + s]));
  int best = -1;
  for (int k = 0; k < nz; k++)
    if (fabs(q[(ptrdiff_t)k * cap + s]) >= (1.0 - 1e-3) * m &&
        (best < 0 || abs(2 * k - (nz - 1)) < abs(2 * best - (nz - 1))))
      best = k;
  return best < 0 ? 0 : best;
}

/* Sample of the largest value of row[0..n). */
static int argmax(const double *row, int n) {
  int best = 0;
  for (int i = 1; i < n; i++)
    if (row[i] > row[best]) best = i;
  return best;
}

/* The value of largest magnitude (signed) over samples with t in [t0, t1); NaN if none. */
static double extreme(const double *t, const double *row, int n, double t0, double t1) {
  double r = NAN;
  for (int i = 0; i < n; i++)
    if (t[i] >= t0 && t[i] < t1 && !(fabs(row[i]) <= fabs(r))) r = row[i];
  return r;
}

/* Highest value over all nz slices and the samples with t in [t0, t1), and its time; NaN when
 * no sample lies in the window. */
static void window_peak(const double *t, const double *v, int nz, int cap, int n, double t0,
                        double t1, double *vmax, double *tmax) {
  *vmax = *tmax = NAN;
  for (int k = 0; k < nz; k++)
    for (int i = 0; i < n; i++)
      if (t[i] >= t0 && t[i] < t1 && !(v[(ptrdiff_t)k * cap + i] <= *vmax))
        *vmax = v[(ptrdiff_t)k * cap + i], *tmax = t[i];
}

static double slice_z_um(const Geometry *g, int k) {
  return 0.5e6 * (g->grid.zn[k] + g->grid.zn[k + 1]);
}

static int write_profiles(hid_t out, const Geometry *g, const ElecProfile *ep,
                          const MechsProfile *mp, int f, const int k3[3], NsError *err) {
  static const char *mname[MP_N] = {"ur_nm", "uz_nm", "Etot", "PE"};
  static const char *munit[MP_N] = {"nm", "nm", "1", "1"};
  const int nz = g->grid.nz;
  const int ns = ep ? ep->nsamp : mp->nsamp, cap = ep ? ep->cap : mp->cap;
  double *buf = malloc((size_t)nz * (size_t)(ns > 0 ? ns : 1) * sizeof(double));
  if (!buf) return ns_err(err, "out of memory for the profiles of fibre %d", f + 1), NS_ERR_MEMORY;
  char path[96], grp[48];
  snprintf(grp, sizeof grp, "/profiles/f%d", f + 1);
  int rc = 0;
  for (int q = -1; q < MP_N && !rc; q++) {
    const double *src = q < 0 ? (ep ? ep->v : NULL) : (mp ? mp->q[q] : NULL);
    if (!src) continue;
    for (int k = 0; k < nz; k++)
      for (int s = 0; s < ns; s++)
        buf[(ptrdiff_t)k * ns + s] = src[((ptrdiff_t)f * nz + k) * cap + s];
    snprintf(path, sizeof path, "%s/%s", grp, q < 0 ? "V_mV" : mname[q]);
    rc = io_write_f64_2d(out, path, buf, (size_t)nz, (size_t)ns, q < 0 ? "mV" : munit[q], err);
  }
  free(buf);
  static const char *kname[3] = {"k_maxur", "k_maxuz", "k_maxV"};
  for (int i = 0; i < 3 && !rc; i++)
    if (k3[i] >= 0) rc = io_attr_i32(out, grp, kname[i], k3[i], err);
  return rc;
}

int probes_paper(const Scene *s, const Geometry *g, const Elec *e, const Mechs *m, hid_t out,
                 NsSummary *sum, NsError *err) {
  ElecProfile ep;
  MechsProfile mp;
  memset(&ep, 0, sizeof ep), memset(&mp, 0, sizeof mp);
  if (e) ep = elec_profile(e);
  if (m) mp = mechs_profile(m);
  const double *t = e ? ep.time : m ? mp.time : NULL;
  const int n = e ? ep.nsamp : m ? mp.nsamp : 0, nz = g->grid.nz;
  if (!t || n == 0) return NS_OK;
  const double on = s->load.on_ms, off = s->load.off_ms;
  const int sl = loaded_sample(t, n, on, off);
  static const char *names[] = {"z_maxur_um", "disp_peak_load_nm", "disp_after_nm",
                                "z_maxuz_um", "peak_V_maxuz_mV", "peak_t_maxuz_ms",
                                "baseline_pre_maxuz_mV", "baseline_load_maxuz_mV",
                                "baseline_post_maxuz_mV", "PE_maxuz", "z_maxV_um",
                                "peak_V_maxV_mV", "peak_t_maxV_ms", "Etot_maxV",
                                "paper_peakV_load_mV", "paper_peakV_load_t_ms",
                                "paper_peakV_after_mV", "paper_peakV_after_t_ms",
                                "paper_PE_at_peakV", "paper_Etot_at_peakV",
                                "paper_peakV_load_maxuz_mV", "paper_peakV_stim_maxuz_mV"};
  enum { C_ZUR, C_DL, C_DA, C_ZUZ, C_VUZ, C_TUZ, C_B0, C_B1, C_B2, C_PEUZ, C_ZV, C_VV, C_TV,
         C_EV, C_PVL, C_PTL, C_PVA, C_PTA, C_PPE, C_PET, C_PVLZ, C_PVSZ, C_N };
  /* the first stimulus inside the load window: the stimulated response under the held load,
   * without the membrane's own transient at the load's onset (docs/calibration.md, fit 2) */
  double stim0 = NAN;
  if (s->stimulus.enabled)
    for (int i = 0; i < s->stimulus.start_ms.n; i++) {
      double ts = s->stimulus.start_ms.v[i];
      if (ts >= on && ts < off && !(ts >= stim0)) stim0 = ts;
    }
  double *c[C_N];
  for (int j = 0; j < C_N; j++) {
    if (!(c[j] = summary_col(sum, names[j])))
      return ns_err(err, "no room or memory for summary column %s", names[j]), NS_ERR_MEMORY;
    for (int r = 0; r < sum->nrow; r++) c[j][r] = NAN;
  }
  int rc = 0;
  for (int f = 0; f < g->bundle.nfibre && f < sum->nrow && !rc; f++) {
    int k3[3] = {-1, -1, -1};
    const ptrdiff_t base = (ptrdiff_t)f * nz * (e ? ep.cap : mp.cap);
    const int cap = e ? ep.cap : mp.cap;
    if (m) {
      const double *ur = mp.q[MP_UR] + base, *uz = mp.q[MP_UZ] + base;
      int kr = k3[0] = argmax_abs_at(ur, nz, cap, sl);
      int kz = k3[1] = argmax_abs_at(uz, nz, cap, sl);
      c[C_ZUR][f] = slice_z_um(g, kr), c[C_ZUZ][f] = slice_z_um(g, kz);
      c[C_DL][f] = extreme(t, ur + (ptrdiff_t)kr * cap, n, on, off);
      c[C_DA][f] = extreme(t, ur + (ptrdiff_t)kr * cap, n, off, INFINITY);
      const double *pe = mp.q[MP_PE] + base + (ptrdiff_t)kz * cap;
      c[C_PEUZ][f] = pe[argmax(pe, n)];
      if (e) {
        const double *v = ep.v + base + (ptrdiff_t)kz * cap;
        int im = argmax(v, n);
        c[C_VUZ][f] = v[im], c[C_TUZ][f] = t[im];
        c[C_B0][f] = elec_window_median(t, v, n, 0, on);
        if (s->load.type != NS_LOAD_NONE) /* no load, no loaded window: NaN */
          c[C_B1][f] = elec_window_median(t, v, n, on, off);
        c[C_B2][f] = elec_window_median(t, v, n, off, INFINITY);
        double tz;
        if (s->load.type != NS_LOAD_NONE) { /* the paper's Figs 5-6: peak V at maxuz, loaded */
          window_peak(t, v, 1, cap, n, on, off, &c[C_PVLZ][f], &tz);
          if (isfinite(stim0)) window_peak(t, v, 1, cap, n, stim0, off, &c[C_PVSZ][f], &tz);
        }
      }
    }
    if (e) {
      int kv = 0, sv = 0;
      for (int k = 0; k < nz; k++) {
        const double *v = ep.v + base + (ptrdiff_t)k * cap;
        int im = argmax(v, n);
        if (v[im] > ep.v[base + (ptrdiff_t)kv * cap + sv]) kv = k, sv = im;
      }
      k3[2] = kv;
      c[C_ZV][f] = slice_z_um(g, kv);
      c[C_VV][f] = ep.v[base + (ptrdiff_t)kv * cap + sv], c[C_TV][f] = t[sv];
      if (m) c[C_EV][f] = mp.q[MP_ETOT][base + (ptrdiff_t)kv * cap + sv];
      /* the paper's reading: the fibre's highest V in the loading window and after it, and
       * the fibre's largest PE and E_tot (over all its slices) at the sample of its peak V */
      if (s->load.type != NS_LOAD_NONE) /* no load: no loading window */
        window_peak(t, ep.v + base, nz, cap, n, on, off, &c[C_PVL][f], &c[C_PTL][f]);
      window_peak(t, ep.v + base, nz, cap, n, off, INFINITY, &c[C_PVA][f], &c[C_PTA][f]);
      if (m) {
        c[C_PPE][f] = c[C_PET][f] = -INFINITY;
        for (int k = 0; k < nz; k++) {
          const ptrdiff_t o = base + (ptrdiff_t)k * cap + sv;
          c[C_PPE][f] = fmax(c[C_PPE][f], mp.q[MP_PE][o]);
          c[C_PET][f] = fmax(c[C_PET][f], mp.q[MP_ETOT][o]);
        }
      }
    }
    rc = write_profiles(out, g, e ? &ep : NULL, m ? &mp : NULL, f, k3, err);
  }
  if (!rc) rc = io_write_f64(out, "/profiles/time_ms", t, (size_t)n, "ms", err);
  /* the profiles' other axis: slice centres (output_finish attaches both as scales) */
  double *z = malloc((size_t)nz * sizeof *z);
  if (!rc && !z) ns_err(err, "out of memory for the profile axis"), rc = NS_ERR_MEMORY;
  for (int k = 0; !rc && k < nz; k++) z[k] = slice_z_um(g, k);
  if (!rc) rc = io_write_f64(out, "/profiles/z_um", z, (size_t)nz, "um", err);
  free(z);
  return rc;
}
