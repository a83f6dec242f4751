/* pfc_drive.c - encoders, velocity estimate, delay, rate limit and torque noise (pfc_drive.h). */
#include <math.h>
#include <string.h>

#include "pfc_drive.h"

#define RING (PFC_DRIVE_DELAY_MAX + 1)
#define TWO_PI 6.283185307179586 /* the double nearest 2 pi, as Python's 2.0 * math.pi */
/* the work array: the plant's q, dq; the last measured q; the velocity estimate; the last applied
 * torque; the ring of the last RING commands */
enum { W_Q, W_DQ = W_Q + PFC_M, W_Q_PREV = W_DQ + PFC_M, W_V = W_Q_PREV + PFC_M, W_TAU = W_V + PFC_M,
       W_RING = W_TAU + PFC_M, W_SIZE = W_RING + RING * PFC_M };
typedef char pfc_drive_work_size_is_w_size[W_SIZE == PFC_DRIVE_WORK_SIZE ? 1 : -1];

long pfc_drive_work_size(void) { return W_SIZE; }

void pfc_drive_measure(struct pfc_drive *D, struct pfc_loop *L, long k) {
  double *w = D->work, Ts = L->run->Ts;
  int i;
  for (i = 0; i < PFC_M; ++i) {
    double q = L->q[i], dq = L->dq[i], qm = q, diff;
    w[W_Q + i] = q;
    w[W_DQ + i] = dq;
    if (D->resolution && D->resolution[i] > 0.0) qm = floor(q / D->resolution[i] + 0.5) * D->resolution[i];
    if (k == 0) {
      w[W_V + i] = L->run->dq0[i];
    } else if (D->velocity != PFC_DRIVE_V_EXACT) {
      diff = (qm - w[W_Q_PREV + i]) / Ts;
      w[W_V + i] = D->velocity == PFC_DRIVE_V_FILTERED ? w[W_V + i] + D->alpha * (diff - w[W_V + i]) : diff;
    }
    w[W_Q_PREV + i] = qm;
    L->q[i] = qm;
    if (D->velocity != PFC_DRIVE_V_EXACT) L->dq[i] = w[W_V + i];
  }
  if (D->q_meas) memcpy(D->q_meas + k * PFC_M, L->q, PFC_M * sizeof(double));
  if (D->dq_meas) memcpy(D->dq_meas + k * PFC_M, L->dq, PFC_M * sizeof(double));
}

void pfc_drive_restore(struct pfc_drive *D, struct pfc_loop *L) {
  memcpy(L->q, D->work + W_Q, PFC_M * sizeof(double));
  memcpy(L->dq, D->work + W_DQ, PFC_M * sizeof(double));
}

int pfc_drive_actuate(struct pfc_drive *D, struct pfc_loop *L, long k) {
  double *w = D->work, *out;
  int i, j;
  if (D->tau_noise && (k < 0 || k >= D->steps)) return PFC_LOOP_E_RANGE;
  for (j = 0; j < (k == 0 ? RING : 1); ++j)  /* before the first command: the first command */
    memcpy(w + W_RING + ((k + j) % RING) * PFC_M, L->tau, PFC_M * sizeof(double));
  out = w + W_RING + ((k - D->delay + RING) % RING) * PFC_M;
  for (i = 0; i < PFC_M; ++i) {
    double tau = out[i];
    if (D->dtau_max && D->dtau_max[i] > 0.0 && k > 0) {
      double lo = w[W_TAU + i] - D->dtau_max[i], hi = w[W_TAU + i] + D->dtau_max[i];
      tau = tau < lo ? lo : tau;
      tau = tau > hi ? hi : tau;
    }
    w[W_TAU + i] = tau;
    if (D->ripple && D->ripple[i] != 0.0) tau = tau + D->ripple[i] * sin(TWO_PI * w[W_Q + i] / D->ripple_period[i]);
    L->tau[i] = D->tau_noise ? tau + D->tau_noise[k * PFC_M + i] : tau;
  }
  if (D->tau_applied) memcpy(D->tau_applied + k * PFC_M, L->tau, PFC_M * sizeof(double));
  return 0;
}
