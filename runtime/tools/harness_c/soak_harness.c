/* soak_harness.c - a long closed loop in C: pfc_reference -> pfc_step -> plant_step.
 *
 * Built by runtime/harness.py with -I generated/<robot> and that robot's <robot>_functions.c;
 * only the generic names of pfcgen.h, buffers found by name (an arm's plant has no theta_c, its
 * step a path_quat). Usage: soak_harness INPUTS STEPS
 * INPUTS holds, as raw doubles, every input buffer of pfc_step, pfc_reference, plant_step and
 * path_eval (in this order, each function's inputs in its order) as prepared by
 * `python -m pfcgen.runtime.harness soak` for a closed path, then t_settle.
 * Reports (one line of key=value): the frame's orthonormality error at the end and its
 * maximum, eta1 drift against the exact arc length (laps * length + s(theta*), s by 16-point
 * Gauss-Legendre on the knot table) at the end and its maximum, the same drift for the
 * rectangle rule (38) integrated alongside, the largest tracking errors after t_settle (and
 * the largest rotation error for m_r = 3), and the union of status bits. Exit code 1 on a
 * fault bit or a non-finite value.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pfcgen.h"

typedef int (*fun_t)(const double**, double**, casadi_int*, double*, int);
typedef int (*work_t)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
typedef const casadi_int* (*sp_t)(casadi_int);
typedef casadi_int (*n_t)(void);
typedef const char* (*name_t)(casadi_int);

typedef struct {
  fun_t f;
  name_t name_in, name_out;
  casadi_int n_in, n_out;
  double* in[16];
  double* out[8];
  const double** arg;
  double** res;
  casadi_int* iw;
  double* w;
} Fn;

static int fn_init(Fn* F, fun_t f, work_t work, n_t n_in, n_t n_out, sp_t sp_in, sp_t sp_out, name_t name_in,
                   name_t name_out, FILE* fp) {
  F->f = f;
  F->name_in = name_in;
  F->name_out = name_out;
  F->n_in = n_in();
  F->n_out = n_out();
  if (F->n_in > 16 || F->n_out > 8) return -1;
  for (casadi_int i = 0; i < F->n_in; ++i) {
    const casadi_int* sp = sp_in(i);
    size_t n = (size_t)(sp[0] * sp[1]);
    F->in[i] = malloc(sizeof(double) * n);
    if (fread(F->in[i], sizeof(double), n, fp) != n) return -1;
  }
  for (casadi_int i = 0; i < F->n_out; ++i) {
    const casadi_int* sp = sp_out(i);
    F->out[i] = calloc((size_t)(sp[0] * sp[1]), sizeof(double));
  }
  casadi_int a, r, iw, w;
  work(&a, &r, &iw, &w);
  F->arg = malloc(sizeof(double*) * (size_t)a);
  F->res = malloc(sizeof(double*) * (size_t)r);
  F->iw = malloc(sizeof(casadi_int) * (size_t)(iw > 0 ? iw : 1));
  F->w = malloc(sizeof(double) * (size_t)(w > 0 ? w : 1));
  for (casadi_int i = 0; i < F->n_in; ++i) F->arg[i] = F->in[i];
  for (casadi_int i = 0; i < F->n_out; ++i) F->res[i] = F->out[i];
  return 0;
}

static int call(Fn* F) { return F->f(F->arg, F->res, F->iw, F->w, 0); }

#define FN(name, F, fp) fn_init(F, name, name##_work, name##_n_in, name##_n_out, name##_sparsity_in, \
                               name##_sparsity_out, name##_name_in, name##_name_out, fp)

/* the buffer of input (or output) `name`, NULL if the function has none */
static double* in_of(const Fn* F, const char* name) {
  for (casadi_int i = 0; i < F->n_in; ++i)
    if (strcmp(F->name_in(i), name) == 0) return F->in[i];
  return NULL;
}

static double* out_of(const Fn* F, const char* name) {
  for (casadi_int i = 0; i < F->n_out; ++i)
    if (strcmp(F->name_out(i), name) == 0) return F->out[i];
  return NULL;
}

static double* need(double* buf, const char* name) {
  if (!buf) { fprintf(stderr, "soak_harness: no buffer %s\n", name); exit(2); }
  return buf;
}

static Fn step, ref, plant, peval;

static double speed(double theta) { /* ||sigma_t'(theta)|| */
  peval.in[0][0] = theta;
  call(&peval);
  const double* d = peval.out[1];
  return sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

/* s(theta): arc length from theta_0 (knot table plus 16-point Gauss-Legendre in the segment) */
static double arclen(double theta, const double* knots, const double* table, int nseg) {
  static const double x[8] = {0.0950125098376374, 0.2816035507792589, 0.4580167776572274, 0.6178762444026438,
                              0.7554044083550030, 0.8656312023878318, 0.9445750230732326, 0.9894009349916499};
  static const double wg[8] = {0.1894506104550685, 0.1826034150449236, 0.1691565193950025, 0.1495959888165767,
                               0.1246289712555339, 0.0951585116824928, 0.0622535239386479, 0.0271524594117541};
  int s = 0;
  while (s < nseg - 1 && knots[s + 1] <= theta) ++s;
  double a = knots[s], h = 0.5 * (theta - a), m = a + h, sum = 0;
  for (int i = 0; i < 8; ++i) sum += wg[i] * (speed(m + h * x[i]) + speed(m - h * x[i]));
  return table[s] + h * sum;
}

int main(int argc, char** argv) {
  if (argc < 3) { fprintf(stderr, "usage: %s INPUTS STEPS\n", argv[0]); return 2; }
  long steps = atol(argv[2]);
  FILE* fp = fopen(argv[1], "rb");
  if (!fp) { perror(argv[1]); return 2; }
  if (FN(pfc_step, &step, fp) || FN(pfc_reference, &ref, fp) || FN(plant_step, &plant, fp) || FN(path_eval, &peval, fp)) {
    fprintf(stderr, "short input file (or a function with more than 16 inputs or 8 outputs)\n");
    return 2;
  }
  double t_settle;
  if (fread(&t_settle, sizeof t_settle, 1, fp) != 1) return 2;
  fclose(fp);
#define IN(F, name) need(in_of(&F, name), name)
#define OUT(F, name) need(out_of(&F, name), name)
  double *q = IN(step, "q"), *dq = IN(step, "dq"), *f_meas = IN(step, "f_meas"), *x = IN(step, "x");
  double *r = IN(step, "ref");
  const double *knots = IN(step, "path_knots"), *table = IN(step, "path_arclen"), *info = IN(step, "path_info");
  double *tau = OUT(step, "tau"), *x_next = OUT(step, "x_next"), *diag = OUT(step, "diag");
  double Ts = IN(step, "p_ctrl")[PFC_P_TS];
  int nseg = (int)info[PFC_PATH_INFO_N_SEG];
  double th0 = info[PFC_PATH_INFO_THETA_0], period = info[PFC_PATH_INFO_THETA_END] - th0;
  double length = info[PFC_PATH_INFO_LENGTH];
  double *pq = IN(plant, "q"), *pdq = IN(plant, "dq"), *ptau = IN(plant, "tau"), *pfs = IN(plant, "f_sensor");
  double *pth = in_of(&plant, "theta_c"); /* the DELTA's notch contact state; an arm's plate has none */
  const double *q_next = OUT(plant, "q_next"), *dq_next = OUT(plant, "dq_next");
  const double *fs_next = OUT(plant, "f_sensor_next"), *th_next = out_of(&plant, "theta_c_next");
  double *ref_t = IN(ref, "t");
  const double *eta_ref = OUT(ref, "eta1_ref");

  double theta_prev = x[PFC_X_THETA_STAR], laps = 0, eta0 = x[PFC_X_ETA1];
  double s0 = arclen(theta_prev, knots, table, nseg), eta_rect = eta0;
  double max_drift = 0, max_drift_rect = 0, drift = 0, drift_rect = 0, max_orth = 0, orth = 0;
  double max_xi = 0, max_eeta = 0, max_tau = 0, max_rot = 0;
  unsigned status_any = 0, status_after_settle = 0;
  long first_fault = -1, last_status = -1; /* the last step with any status bit */
  for (long k = 0; k < steps; ++k) {
    ref_t[0] = k * Ts;
    call(&ref);
    memset(r, 0, sizeof(double) * PFC_REF_SIZE);
    r[PFC_REF_ETA1] = eta_ref[0];
    r[PFC_REF_DETA1] = eta_ref[1];
    r[PFC_REF_DDETA1] = eta_ref[2];
    memcpy(q, pq, PFC_M * sizeof(double));
    memcpy(dq, pdq, PFC_M * sizeof(double));
    memcpy(f_meas, pfs, PFC_F_SIZE * sizeof(double));
    call(&step);
    memcpy(x, x_next, PFC_X_SIZE * sizeof(double));
    unsigned st = (unsigned)diag[PFC_DIAG_STATUS];
    status_any |= st;
    if (st) last_status = k;
    int finite = 1;
    for (int j = 0; j < PFC_DIAG_SIZE; ++j) finite &= isfinite(diag[j]) != 0;
    if (((st & PFC_STATUS_FAULT_MASK) || !finite) && first_fault < 0) first_fault = k;
    /* unwrapped theta*, exact arc length and the rectangle rule (38) alongside */
    double th = diag[PFC_DIAG_THETA_STAR], dth = th - theta_prev;
    dth -= period * floor(dth / period + 0.5);
    if (th - theta_prev < -period / 2) laps += 1;
    if (th - theta_prev > period / 2) laps -= 1;
    eta_rect += dth * speed(th);
    theta_prev = th;
    if (k % 97 == 0 || k == steps - 1) { /* the quadrature costs 16 path evaluations */
      double exact = eta0 + laps * length + arclen(th, knots, table, nseg) - s0;
      drift = diag[PFC_DIAG_ETA1] - exact;
      drift_rect = eta_rect - exact;
      if (fabs(drift) > max_drift) max_drift = fabs(drift);
      if (fabs(drift_rect) > max_drift_rect) max_drift_rect = fabs(drift_rect);
    }
    const double *ep = diag + PFC_DIAG_E_PAR, *en = diag + PFC_DIAG_E_PERP, *e2 = diag + PFC_DIAG_E_PERP2;
    double nn = en[0] * en[0] + en[1] * en[1] + en[2] * en[2], pn = ep[0] * en[0] + ep[1] * en[1] + ep[2] * en[2];
    double n2 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2], p2 = ep[0] * e2[0] + ep[1] * e2[1] + ep[2] * e2[2];
    double q2 = en[0] * e2[0] + en[1] * e2[1] + en[2] * e2[2];
    orth = fmax(fmax(fabs(sqrt(nn) - 1), fabs(sqrt(n2) - 1)), fmax(fmax(fabs(pn), fabs(p2)), fabs(q2)));
    if (orth > max_orth) max_orth = orth;
    if (k * Ts >= t_settle) {
      status_after_settle |= st;
      max_xi = fmax(max_xi, fmax(fabs(diag[PFC_DIAG_XI1]), fabs(diag[PFC_DIAG_XI3])));
      max_eeta = fmax(max_eeta, fabs(diag[PFC_DIAG_ETA1] - r[PFC_REF_ETA1]));
#if PFC_M_R == 3
      max_rot = fmax(max_rot, diag[PFC_DIAG_ROT_ERROR]);
#endif
    }
    for (int j = 0; j < PFC_M; ++j) max_tau = fmax(max_tau, fabs(tau[j]));
    memcpy(ptau, tau, PFC_M * sizeof(double));
    call(&plant);
    memcpy(pq, q_next, PFC_M * sizeof(double));
    memcpy(pdq, dq_next, PFC_M * sizeof(double));
    if (pth && th_next) *pth = th_next[0];
    memcpy(pfs, fs_next, PFC_F_SIZE * sizeof(double));
  }
  printf("steps=%ld robot_time_s=%.1f laps=%.0f eta1=%.6f orth_err_end=%.3g orth_err_max=%.3g "
         "eta1_drift_end=%.3g eta1_drift_max=%.3g rect38_drift_end=%.3g rect38_drift_max=%.3g "
         "max_abs_xi_after_settle=%.3g max_abs_e_eta_after_settle=%.3g max_rot_error_after_settle=%.3g "
         "max_abs_tau=%.4g status_any=%u status_after_settle=%u last_status_step=%ld first_fault=%ld robot=%s\n",
         steps, steps * Ts, laps, diag[PFC_DIAG_ETA1], orth, max_orth, drift, max_drift, drift_rect, max_drift_rect,
         max_xi, max_eeta, max_rot, max_tau, status_any, status_after_settle, last_status, first_fault,
         PFC_ROBOT_NAME);
  return first_fault >= 0 ? 1 : 0;
}
