/* pfc_loop.c - the closed loop of Simulation.run (runtime/simulate.py) in C. See pfc_loop.h. */
#include <string.h>

#include "pfc_loop.h"
#include "run_data.h"

typedef const char *(*pfc_name_fn)(casadi_int);

/* The order of inputs and outputs this file relies on; checked against the generated names. */
static const char *const STEP_IN[] = {"q", "dq", "f_meas", "x", "ref", "p_ctrl", "p_robot",
                                      "path_knots", "path_arclen", "path_coeffs", "path_info"};
static const char *const STEP_OUT[] = {"tau", "x_next", "diag"};
static const char *const INIT_IN[] = {"q", "p_ctrl", "path_knots", "path_arclen", "path_coeffs", "path_info"};
static const char *const INIT_OUT[] = {"x0", "status"};
static const char *const REF_IN[] = {"t", "p_ref"};
static const char *const REF_OUT[] = {"eta1_ref", "t_end"};
static const char *const PLANT_IN[] = {"q", "dq", "tau", "f_ext", "p_robot", "p_contact", "path_knots",
                                       "path_coeffs", "path_info", "theta_c", "f_sensor", "f_noise", "dt"};
static const char *const PLANT_OUT[] = {"q_next", "dq_next", "theta_c_next", "f_sensor_next", "f_contact"};

#define COUNT(a) ((casadi_int)(sizeof(a) / sizeof((a)[0])))

static int same_names(pfc_name_fn name, casadi_int n, const char *const *expected, casadi_int n_expected) {
  casadi_int i;
  if (n != n_expected) return 0;
  for (i = 0; i < n; ++i) {
    const char *s = name(i);
    if (s == 0 || strcmp(s, expected[i]) != 0) return 0;
  }
  return 1;
}

static int fits(int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *), casadi_int arg,
                casadi_int res, casadi_int iw, casadi_int w) {
  casadi_int a, r, i, ww;
  if (work(&a, &r, &i, &ww) != 0) return 0;
  return a <= arg && r <= res && i <= iw && ww <= w;
}

#define SIGNATURE_OK(F, IN, OUT) \
  (same_names(F##_name_in, F##_n_in(), IN, COUNT(IN)) && same_names(F##_name_out, F##_n_out(), OUT, COUNT(OUT)))
#define WORK_OK(F, P) \
  fits(F##_work, COUNT(L->P##_arg), COUNT(L->P##_res), COUNT(L->P##_iw), COUNT(L->P##_w))

int pfc_loop_init(struct pfc_loop *L) {
  int i;
  if (!SIGNATURE_OK(pfc_step, STEP_IN, STEP_OUT) || !SIGNATURE_OK(pfc_init, INIT_IN, INIT_OUT) ||
      !SIGNATURE_OK(pfc_reference, REF_IN, REF_OUT) || !SIGNATURE_OK(plant_step, PLANT_IN, PLANT_OUT))
    return PFC_LOOP_E_SIGNATURE;
  if (!WORK_OK(pfc_step, step) || !WORK_OK(pfc_init, init) || !WORK_OK(pfc_reference, ref) ||
      !WORK_OK(plant_step, plant))
    return PFC_LOOP_E_WORK;

  memset(L, 0, sizeof *L);
  L->step_arg[0] = L->q;
  L->step_arg[1] = L->dq;
  L->step_arg[2] = L->f_sensor;
  L->step_arg[3] = L->x;
  L->step_arg[4] = L->ref;
  L->step_arg[5] = pfc_run_p_ctrl;
  L->step_arg[6] = pfc_run_p_robot;
  L->step_arg[7] = pfc_run_path_knots;
  L->step_arg[8] = pfc_run_path_arclen;
  L->step_arg[9] = pfc_run_path_coeffs;
  L->step_arg[10] = pfc_run_path_info;
  L->step_res[0] = L->tau;
  L->step_res[1] = L->x_next;
  L->step_res[2] = L->diag;

  L->init_arg[0] = L->q;
  L->init_arg[1] = pfc_run_p_ctrl;
  L->init_arg[2] = pfc_run_path_knots;
  L->init_arg[3] = pfc_run_path_arclen;
  L->init_arg[4] = pfc_run_path_coeffs;
  L->init_arg[5] = pfc_run_path_info;
  L->init_res[0] = L->x0;
  L->init_res[1] = &L->init_status;

  L->ref_arg[0] = &L->t;
  L->ref_arg[1] = pfc_run_p_ref;
  L->ref_res[0] = L->eta1_ref;
  L->ref_res[1] = &L->t_end;

  L->plant_arg[0] = L->q;
  L->plant_arg[1] = L->dq;
  L->plant_arg[2] = L->tau;
  L->plant_arg[3] = L->f_ext;
  L->plant_arg[4] = pfc_run_p_plant;
  L->plant_arg[5] = pfc_run_p_contact;
  L->plant_arg[6] = pfc_run_path_knots;
  L->plant_arg[7] = pfc_run_path_coeffs;
  L->plant_arg[8] = pfc_run_path_info;
  L->plant_arg[9] = &L->theta_c;
  L->plant_arg[10] = L->f_sensor;
  L->plant_arg[11] = L->f_noise;
  L->plant_arg[12] = &L->dt;
  L->plant_res[0] = L->q_next;
  L->plant_res[1] = L->dq_next;
  L->plant_res[2] = &L->theta_c_next;
  L->plant_res[3] = L->f_sensor_next;
  L->plant_res[4] = L->f_contact;

  for (i = 0; i < 3; ++i) {
    L->q[i] = pfc_run_q0[i];
    L->dq[i] = pfc_run_dq0[i];
  }
  L->dt = PFC_RUN_TS;
  /* global initialisation (V-B 1) at q0, as Controller.reset */
  if (pfc_init(L->init_arg, L->init_res, L->init_iw, L->init_w, 0) != 0) return PFC_LOOP_E_CALL;
  if (L->init_status != 0.0) return PFC_LOOP_E_INIT;
  memcpy(L->x, L->x0, sizeof L->x);
  L->theta_c = L->x0[PFC_X_THETA_STAR];  /* the plant's contact parameter starts at theta*_0 */
  return 0;
}

int pfc_loop_control(struct pfc_loop *L, long k) {
  L->t = (double)k * PFC_RUN_TS;
  if (pfc_reference(L->ref_arg, L->ref_res, L->ref_iw, L->ref_w, 0) != 0) return PFC_LOOP_E_CALL;
  L->ref[PFC_REF_ETA1] = L->eta1_ref[0];
  L->ref[PFC_REF_DETA1] = L->eta1_ref[1];
  L->ref[PFC_REF_DDETA1] = L->eta1_ref[2];
  if (pfc_step(L->step_arg, L->step_res, L->step_iw, L->step_w, 0) != 0) return PFC_LOOP_E_CALL;
  memcpy(L->x, L->x_next, sizeof L->x);
  return 0;
}

int pfc_loop_plant(struct pfc_loop *L, long k) {
  int i;
#if PFC_RUN_HAS_NOISE
  for (i = 0; i < 3; ++i) L->f_noise[i] = pfc_run_f_noise[k][i];
#else
  (void)k;
#endif
  if (plant_step(L->plant_arg, L->plant_res, L->plant_iw, L->plant_w, 0) != 0) return PFC_LOOP_E_CALL;
  for (i = 0; i < 3; ++i) {
    L->q[i] = L->q_next[i];
    L->dq[i] = L->dq_next[i];
    L->f_sensor[i] = L->f_sensor_next[i];
  }
  L->theta_c = L->theta_c_next;
  return 0;
}
