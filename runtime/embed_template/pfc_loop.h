/* pfc_loop.h - one closed-loop period of the pfcgen example: reference, controller, plant.
 *
 * Portable C99, no OS calls, no allocation: every buffer of the four generated functions
 * lives in struct pfc_loop (declare it static). Sizes come from the CasADi header
 * (F_SZ_ARG, F_SZ_RES, F_SZ_IW, F_SZ_W). The run's inputs come from run_data.h.
 */
#ifndef PFC_LOOP_H
#define PFC_LOOP_H
#include "pfcgen.h"

/* CasADi allows a size of 0; C99 does not allow an array of length 0. */
#define PFC_BUF(n) ((n) > 0 ? (n) : 1)

struct pfc_loop {
  /* controller (pfc_step) inputs and outputs, in the header's order */
  double q[3], dq[3], f_sensor[3], x[PFC_X_SIZE], ref[PFC_REF_SIZE];
  double tau[3], x_next[PFC_X_SIZE], diag[PFC_DIAG_SIZE];
  /* initialisation (pfc_init) */
  double x0[PFC_X_SIZE], init_status;
  /* reference (pfc_reference) */
  double t, eta1_ref[3], t_end;
  /* plant (plant_step) */
  double f_ext[3], theta_c, f_noise[3], dt;
  double q_next[3], dq_next[3], theta_c_next, f_sensor_next[3], f_contact[3];
  /* CasADi argument, result and work arrays, sized once from the generated header */
  const double *step_arg[PFC_BUF(pfc_step_SZ_ARG)];
  double *step_res[PFC_BUF(pfc_step_SZ_RES)];
  casadi_int step_iw[PFC_BUF(pfc_step_SZ_IW)];
  double step_w[PFC_BUF(pfc_step_SZ_W)];
  const double *init_arg[PFC_BUF(pfc_init_SZ_ARG)];
  double *init_res[PFC_BUF(pfc_init_SZ_RES)];
  casadi_int init_iw[PFC_BUF(pfc_init_SZ_IW)];
  double init_w[PFC_BUF(pfc_init_SZ_W)];
  const double *ref_arg[PFC_BUF(pfc_reference_SZ_ARG)];
  double *ref_res[PFC_BUF(pfc_reference_SZ_RES)];
  casadi_int ref_iw[PFC_BUF(pfc_reference_SZ_IW)];
  double ref_w[PFC_BUF(pfc_reference_SZ_W)];
  const double *plant_arg[PFC_BUF(plant_step_SZ_ARG)];
  double *plant_res[PFC_BUF(plant_step_SZ_RES)];
  casadi_int plant_iw[PFC_BUF(plant_step_SZ_IW)];
  double plant_w[PFC_BUF(plant_step_SZ_W)];
};

/* Error codes of pfc_loop_init / pfc_loop_step (0 is success). */
#define PFC_LOOP_E_SIGNATURE 1  /* a generated function's inputs/outputs differ from what this file expects */
#define PFC_LOOP_E_WORK 2       /* F_work reports larger buffers than F_SZ_* */
#define PFC_LOOP_E_INIT 3       /* pfc_init reported a nonzero status (see L->init_status) */
#define PFC_LOOP_E_CALL 4       /* a generated function returned nonzero */

/* Wire the buffers, check the generated signatures, load run_data (q0, dq0, parameters,
 * path table) and initialise the controller state with pfc_init (V-B 1). */
int pfc_loop_init(struct pfc_loop *L);

/* Period k: t = k Ts; eta1_ref = pfc_reference(t); tau = pfc_step(q, dq, f_sensor, x, ref);
 * x = x_next; then the plant over one period (zero-order hold on tau). Afterwards L->tau,
 * L->diag hold step k's output and L->q, L->dq, L->f_sensor the measurements of step k + 1. */
int pfc_loop_control(struct pfc_loop *L, long k);
int pfc_loop_plant(struct pfc_loop *L, long k);

#endif /* PFC_LOOP_H */
