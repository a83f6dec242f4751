/* pfc_engine.c - a whole closed-loop run in one call, for the Python runtime's C engine
 * (runtime/c_engine.py: Simulation(..., engine="c")): the loop core pfc_loop.c period by period,
 * the log written into arrays the caller allocated (numpy), the loop's state in caller memory
 * (pfc_engine_loop_size bytes), so nothing is allocated and calls are reentrant.
 *
 * Per period k, as Simulation.run / ArmSimulation.run: reference and control step
 * (pfc_loop_control), the row of the log (q, dq, f_meas of sample k, tau, diag, eta1^d, the
 * plant's f_contact of the previous period), then, unless the step faulted and stop_on_fault,
 * the plant over one period with the noise row k (pfc_loop_plant).
 * Built per robot by `pfcgen build` into generated/<robot>/libpfcloop_<robot>.so.
 */
#include <string.h>

#include "pfc_loop.h"

/* The log of one run: row-major arrays of n rows; f_contact may be 0 (a plant without it). */
struct pfc_engine_log {
  double *q, *dq, *tau;        /* n x PFC_M */
  double *eta1_ref;            /* n */
  double *f_meas, *f_contact;  /* n x PFC_F_SIZE */
  double *diag;                /* n x PFC_DIAG_SIZE */
  double *x;                   /* PFC_X_SIZE: the controller state after the last step */
};

/* Sizes the caller checks against the robot's meta before a run. */
long pfc_engine_loop_size(void) { return (long)sizeof(struct pfc_loop); }
long pfc_engine_size(int which) {
  switch (which) {
    case 0: return PFC_M;
    case 1: return PFC_F_SIZE;
    case 2: return PFC_DIAG_SIZE;
    case 3: return PFC_X_SIZE;
    default: return -1;
  }
}

/* The name of the input or output the latest init error of L is about ("" if none). */
const char *pfc_engine_error_name(const struct pfc_loop *L) { return L->error_name ? L->error_name : ""; }
double pfc_engine_init_status(const struct pfc_loop *L) { return L->init_status ? L->init_status[0] : 0.0; }

/* Run n periods. Returns the number of log rows written (n, or k + 1 if period k faulted with a
 * bit of fault_mask and stop_on_fault), or minus a PFC_LOOP_E_* code; *failed_at is the period of
 * an error (-1 for pfc_loop_init). */
long pfc_engine_run(struct pfc_loop *L, const struct pfc_run *run, long n, long fault_mask, int stop_on_fault,
                    const struct pfc_engine_log *log, long *failed_at) {
  long k, rows = n;
  int rc, i;
  casadi_int n_contact = 0;
  const double *f_contact;
  *failed_at = -1;
  if ((rc = pfc_loop_init(L, run)) != 0) return -rc;
  f_contact = pfc_loop_signal(L, "f_contact", &n_contact);
  if (f_contact && n_contact != PFC_F_SIZE) return -PFC_LOOP_E_SIGNATURE;
  for (k = 0; k < n; ++k) {
    if ((rc = pfc_loop_control(L, k)) != 0) {
      *failed_at = k;
      return -rc;
    }
    memcpy(log->q + k * PFC_M, L->q, PFC_M * sizeof(double));
    memcpy(log->dq + k * PFC_M, L->dq, PFC_M * sizeof(double));
    memcpy(log->tau + k * PFC_M, L->tau, PFC_M * sizeof(double));
    memcpy(log->f_meas + k * PFC_F_SIZE, L->f_sensor, PFC_F_SIZE * sizeof(double));
    if (log->f_contact)
      for (i = 0; i < PFC_F_SIZE; ++i) log->f_contact[k * PFC_F_SIZE + i] = f_contact ? f_contact[i] : 0.0;
    memcpy(log->diag + k * PFC_DIAG_SIZE, L->diag, PFC_DIAG_SIZE * sizeof(double));
    log->eta1_ref[k] = L->eta1_ref[0];
    if (stop_on_fault && ((long)L->diag[PFC_DIAG_STATUS] & fault_mask)) {
      rows = k + 1;
      break;
    }
    if ((rc = pfc_loop_plant(L, k)) != 0) {
      *failed_at = k;
      return -rc;
    }
  }
  memcpy(log->x, L->x, PFC_X_SIZE * sizeof(double));
  return rows;
}
