/* pfc_path.c - swap, extend and drop the path table between two steps. See pfc_path.h. */
#include <math.h>
#include <string.h>

#include "pfc_path.h"

#define BIG 1e150 /* as the generated step: |v| <= BIG counts as finite */

static int finite_all(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!(fabs(v[i]) <= BIG)) return 0;
  return 1;
}

static int table_ok(const struct pfc_path_table *t) {
  return t != 0 && t->knots != 0 && t->arclen != 0 && t->coeffs != 0 && t->info != 0 && t->nseg_max >= 1;
}

int pfc_path_n_seg(const struct pfc_path_table *t) {
  double n;
  if (!table_ok(t) || !(t->info[PFC_PATH_INFO_N_SEG] >= 1.0)) return 0;
  n = t->info[PFC_PATH_INFO_N_SEG];
  return n >= (double)t->nseg_max ? t->nseg_max : (int)n; /* the integer part, within the table */
}

/* The padding and the info of a table whose first n segments (and knot n) are written. */
static void finish(struct pfc_path_table *t, int n, int n_old) {
  int i;
  double end = t->knots[n], s_end = t->arclen[n];
  for (i = n + 1; i <= t->nseg_max; ++i) {
    t->knots[i] = end + (double)(i - n); /* increasing padding, never selected */
    t->arclen[i] = s_end;
  }
  if (n_old > n) {
    memset(t->coeffs + PFC_PATH_NCOEF * n, 0, sizeof(double) * (size_t)(PFC_PATH_NCOEF * (n_old - n)));
    if (t->quat) memset(t->quat + PFC_PATH_NQUAT * n, 0, sizeof(double) * (size_t)(PFC_PATH_NQUAT * (n_old - n)));
  }
  t->info[PFC_PATH_INFO_N_SEG] = (double)n;
  t->info[PFC_PATH_INFO_THETA_0] = t->knots[0];
  t->info[PFC_PATH_INFO_THETA_END] = end;
  t->info[PFC_PATH_INFO_LENGTH] = s_end - t->arclen[0];
}

int pfc_path_segment_of(const struct pfc_path_table *t, double theta) {
  int lo = 0, hi = pfc_path_n_seg(t) - 1;
  if (hi < 0) return -1;
  if (!(theta >= t->knots[0])) return 0; /* also NaN */
  while (lo < hi) { /* the last knot <= theta among knots[0..n-1] */
    int mid = (lo + hi + 1) / 2;
    if (t->knots[mid] <= theta) lo = mid;
    else hi = mid - 1;
  }
  return lo;
}

int pfc_path_copy(struct pfc_path_table *dst, const struct pfc_path_table *src) {
  int i, n;
  if (!table_ok(dst) || !table_ok(src) || dst->nseg_max != src->nseg_max || (dst->quat == 0) != (src->quat == 0))
    return PFC_PATH_E_ARG;
  n = pfc_path_n_seg(src);
  if (n < 1 || src->info[PFC_PATH_INFO_N_SEG] > (double)src->nseg_max) return PFC_PATH_E_FULL;
  if (!finite_all(src->knots, n + 1) || !finite_all(src->arclen, n + 1) || !finite_all(src->coeffs, PFC_PATH_NCOEF * n) ||
      !finite_all(src->info, PFC_PATH_INFO_SIZE) || (src->quat && !finite_all(src->quat, PFC_PATH_NQUAT * n)))
    return PFC_PATH_E_TABLE;
  for (i = 0; i < n; ++i)
    if (!(src->knots[i + 1] > src->knots[i])) return PFC_PATH_E_TABLE;
  memcpy(dst->knots, src->knots, sizeof(double) * (size_t)(src->nseg_max + 1));
  memcpy(dst->arclen, src->arclen, sizeof(double) * (size_t)(src->nseg_max + 1));
  memcpy(dst->coeffs, src->coeffs, sizeof(double) * (size_t)(PFC_PATH_NCOEF * src->nseg_max));
  memcpy(dst->info, src->info, sizeof(double) * PFC_PATH_INFO_SIZE);
  if (src->quat) memcpy(dst->quat, src->quat, sizeof(double) * (size_t)(PFC_PATH_NQUAT * src->nseg_max));
  return 0;
}

int pfc_path_extend(struct pfc_path_table *t, double theta_star, int first, int n_new, const double *knots,
                    const double *arclen, const double *coeffs, const double *quat) {
  int i, n = pfc_path_n_seg(t);
  if (!table_ok(t) || n < 1 || knots == 0 || arclen == 0 || coeffs == 0 || n_new < 1 || first < 0 || first > n ||
      (t->quat == 0) != (quat == 0))
    return PFC_PATH_E_ARG;
  if (t->info[PFC_PATH_INFO_CLOSED] > 0.5) return PFC_PATH_E_CLOSED;
  if (first + n_new > t->nseg_max) return PFC_PATH_E_FULL;
  if (pfc_path_segment_of(t, theta_star) >= first) return PFC_PATH_E_IN_USE;
  if (knots[0] != t->knots[first] || arclen[0] != t->arclen[first] || !finite_all(knots, n_new + 1) ||
      !finite_all(arclen, n_new + 1) || !finite_all(coeffs, PFC_PATH_NCOEF * n_new) ||
      (quat && !finite_all(quat, PFC_PATH_NQUAT * n_new)))
    return PFC_PATH_E_TABLE;
  for (i = 0; i < n_new; ++i)
    if (!(knots[i + 1] > knots[i]) || !(arclen[i + 1] >= arclen[i])) return PFC_PATH_E_TABLE;
  /* checked: now write (nothing above has touched the table) */
  memcpy(t->knots + first, knots, sizeof(double) * (size_t)(n_new + 1));
  memcpy(t->arclen + first, arclen, sizeof(double) * (size_t)(n_new + 1));
  memcpy(t->coeffs + PFC_PATH_NCOEF * first, coeffs, sizeof(double) * (size_t)(PFC_PATH_NCOEF * n_new));
  if (quat) memcpy(t->quat + PFC_PATH_NQUAT * first, quat, sizeof(double) * (size_t)(PFC_PATH_NQUAT * n_new));
  finish(t, first + n_new, n);
  return 0;
}

int pfc_path_drop(struct pfc_path_table *t, double theta_star, int keep, int *dropped) {
  int n = pfc_path_n_seg(t), s, first, m;
  if (dropped) *dropped = 0;
  if (!table_ok(t) || n < 1 || keep < 0) return PFC_PATH_E_ARG;
  if (t->info[PFC_PATH_INFO_CLOSED] > 0.5) return PFC_PATH_E_CLOSED;
  s = pfc_path_segment_of(t, theta_star);
  first = s - keep > 0 ? s - keep : 0;
  if (first == 0) return 0;
  m = n - first;
  memmove(t->knots, t->knots + first, sizeof(double) * (size_t)(m + 1));
  memmove(t->arclen, t->arclen + first, sizeof(double) * (size_t)(m + 1));
  memmove(t->coeffs, t->coeffs + PFC_PATH_NCOEF * first, sizeof(double) * (size_t)(PFC_PATH_NCOEF * m));
  if (t->quat) memmove(t->quat, t->quat + PFC_PATH_NQUAT * first, sizeof(double) * (size_t)(PFC_PATH_NQUAT * m));
  finish(t, m, n);
  if (dropped) *dropped = first;
  return 0;
}

/* sigma_t of segment s at local coordinate u = theta - knots[s], Horner in the powers. */
static void eval_segment(const struct pfc_path_table *t, int s, double u, double out[3]) {
  int a, j;
  for (a = 0; a < 3; ++a) {
    const double *c = t->coeffs + PFC_PATH_NCOEF * s + 5 * a;
    double v = 0.0;
    for (j = 4; j >= 0; --j) v = v * u + c[j];
    out[a] = v;
  }
}

static double distance_at(const struct pfc_path_table *t, const double y[3], int n, int samples, int k) {
  /* sample k of (n samples per segment, plus theta_end for an open path) */
  int s = k / samples, i = k % samples;
  double p[3], h, d0, d1, d2;
  if (s >= n) { /* the open path's end */
    s = n - 1;
    h = t->knots[n] - t->knots[s];
  } else {
    h = (t->knots[s + 1] - t->knots[s]) * ((double)i / (double)samples);
  }
  eval_segment(t, s, h, p);
  d0 = y[0] - p[0];
  d1 = y[1] - p[1];
  d2 = y[2] - p[2];
  return sqrt(d0 * d0 + d1 * d1 + d2 * d2);
}

int pfc_path_ambiguous(const struct pfc_path_table *t, const double y[3], double margin, int samples) {
  int n = pfc_path_n_seg(t), closed, total, k, best = -1, s;
  double d_best = HUGE_VAL, h_max = 0.0, spacing, th_best = 0.0, period;
  if (!table_ok(t) || n < 1 || y == 0 || samples < 2) return -1;
  closed = t->info[PFC_PATH_INFO_CLOSED] > 0.5;
  total = n * samples + (closed ? 0 : 1);
  for (s = 0; s < n; ++s)
    if (t->knots[s + 1] - t->knots[s] > h_max) h_max = t->knots[s + 1] - t->knots[s];
  spacing = 4.0 * h_max / (double)samples;
  period = t->knots[n] - t->knots[0];
#define THETA_OF(k) ((k) / samples >= n ? t->knots[n] \
    : t->knots[(k) / samples] + (t->knots[(k) / samples + 1] - t->knots[(k) / samples]) * ((double)((k) % samples) / (double)samples))
  for (k = 0; k < total; ++k) { /* pass 1: the nearest local minimum */
    double d = distance_at(t, y, n, samples, k);
    double prev = k > 0 ? distance_at(t, y, n, samples, k - 1) : (closed ? distance_at(t, y, n, samples, total - 1) : HUGE_VAL);
    double next = k + 1 < total ? distance_at(t, y, n, samples, k + 1) : (closed ? distance_at(t, y, n, samples, 0) : HUGE_VAL);
    if (d <= prev && d < next && d < d_best) {
      d_best = d;
      best = k;
    }
  }
  if (best < 0) return 0;
  th_best = THETA_OF(best);
  for (k = 0; k < total; ++k) { /* pass 2: another one, far enough along the path and nearly as near */
    double d, prev, next, dth;
    if (k == best) continue;
    d = distance_at(t, y, n, samples, k);
    if (!(d - d_best < margin)) continue;
    prev = k > 0 ? distance_at(t, y, n, samples, k - 1) : (closed ? distance_at(t, y, n, samples, total - 1) : HUGE_VAL);
    next = k + 1 < total ? distance_at(t, y, n, samples, k + 1) : (closed ? distance_at(t, y, n, samples, 0) : HUGE_VAL);
    if (!(d <= prev && d < next)) continue;
    dth = fabs(THETA_OF(k) - th_best);
    if (closed && period - dth < dth) dth = period - dth;
    if (dth > spacing) return 1;
  }
#undef THETA_OF
  return 0;
}

int pfc_path_swap_verdict(double init_status, double trial_alpha, double trial_status, unsigned long fault_mask,
                          double alpha_max) {
  unsigned long status;
  if (init_status != 0.0) return PFC_PATH_E_INIT;
  if (!(trial_status >= 0.0 && trial_status < 4294967296.0)) return PFC_PATH_E_OUTSIDE;
  status = (unsigned long)trial_status;
  if ((status & fault_mask) != 0 || !(trial_alpha < alpha_max)) return PFC_PATH_E_OUTSIDE;
  return 0;
}

int pfc_path_swap_state(double *x, int x_size, const double *x0, const double e_par[3], int policy) {
  const double *e = x + PFC_PATH_X_E_PERP;
  double d, r0, r1, r2;
  int i, keep;
  if (x == 0 || x0 == 0 || e_par == 0 || x_size <= PFC_PATH_X_FIRST_INTEGRATOR ||
      (policy != PFC_PATH_KEEP && policy != PFC_PATH_RESET))
    return -1;
  d = e_par[0] * e[0] + e_par[1] * e[1] + e_par[2] * e[2];
  r0 = e[0] - d * e_par[0];
  r1 = e[1] - d * e_par[1];
  r2 = e[2] - d * e_par[2];
  keep = sqrt(r0 * r0 + r1 * r1 + r2 * r2) >= PFC_PATH_FRAME_KEEP_SIN;
  x[PFC_PATH_X_THETA_STAR] = x0[PFC_PATH_X_THETA_STAR];
  x[PFC_PATH_X_ETA1] = x0[PFC_PATH_X_ETA1];
  if (!keep)
    for (i = 0; i < 3; ++i) x[PFC_PATH_X_E_PERP + i] = x0[PFC_PATH_X_E_PERP + i]; /* (39) */
  if (policy == PFC_PATH_RESET)
    for (i = PFC_PATH_X_FIRST_INTEGRATOR; i < x_size; ++i) x[i] = 0.0;
  return keep;
}
