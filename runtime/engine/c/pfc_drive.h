/* pfc_drive.h - the robot's encoders and drives between the plant and the controller, for the C
 * engine (runtime/sim/drive.py is the same in Python, bit for bit):
 *   measurement: q quantised to the encoder's counts, q_m = floor(q / res + 1/2) res; the velocity
 *     exact (the plant's dq), the backward difference (q_m,k - q_m,k-1) / Ts, or that difference
 *     through a first-order low-pass, v_k = v_k-1 + alpha (diff_k - v_k-1); at k = 0 the estimate
 *     is the initial velocity dq0;
 *   actuation: the command of sample k - delay (the first command before), limited in rate to
 *     |tau_k - tau_k-1| <= dtau_max, plus a position-dependent torque ripple
 *     ripple sin(2 pi q_k / ripple_period) of the plant's q at sample k, plus the period's noise.
 * Everything it keeps is in the caller's `work` (PFC_DRIVE_WORK_SIZE doubles): no allocation. */
#ifndef PFC_DRIVE_H
#define PFC_DRIVE_H
#include "pfc_loop.h"

#define PFC_DRIVE_DELAY_MAX 3  /* periods */
/* doubles of the work array: q, dq, the last measured q, the velocity estimate, the last applied
 * torque and the ring of the last PFC_DRIVE_DELAY_MAX + 1 commands, PFC_M each */
#define PFC_DRIVE_WORK_SIZE ((5 + PFC_DRIVE_DELAY_MAX + 1) * PFC_M)

enum { PFC_DRIVE_V_EXACT, PFC_DRIVE_V_DIFFERENCE, PFC_DRIVE_V_FILTERED };

struct pfc_drive {
  const double *resolution;  /* PFC_M: one count (rad or m), 0 = q exact */
  int velocity;              /* PFC_DRIVE_V_* */
  double alpha;              /* the low-pass's gain per period, 1 - exp(-2 pi f_c Ts) */
  int delay;                 /* periods between the sample and its torque, 0 .. PFC_DRIVE_DELAY_MAX */
  const double *dtau_max;    /* PFC_M: the largest change of tau in one period, 0 = no rate limit */
  const double *tau_noise;   /* steps rows of PFC_M added to the applied torque, 0 = none */
  long steps;                /* rows of tau_noise */
  double *work;              /* PFC_DRIVE_WORK_SIZE doubles */
  double *q_meas, *dq_meas, *tau_applied;  /* the log: n x PFC_M each, or 0 */
  const double *ripple;         /* PFC_M: the ripple's amplitude (N m or N), 0 = none */
  const double *ripple_period;  /* PFC_M: its period in the joint's position (rad or m) */
};

long pfc_drive_work_size(void);
/* Period k: the plant's q, dq (in L) kept, the measured ones written in their place. */
void pfc_drive_measure(struct pfc_drive *D, struct pfc_loop *L, long k);
/* After the control step: the plant's q, dq back in L. */
void pfc_drive_restore(struct pfc_drive *D, struct pfc_loop *L);
/* The torque the plant gets in period k written into L->tau (the command of step k is read from it). */
int pfc_drive_actuate(struct pfc_drive *D, struct pfc_loop *L, long k);

#endif /* PFC_DRIVE_H */
