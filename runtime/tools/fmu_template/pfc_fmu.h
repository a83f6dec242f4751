/* pfc_fmu.h - the core of pfcgen's co-simulation FMUs (controller and plant), shared by the
 * FMI 2.0 and FMI 3.0 function layers (fmi2_functions.c, fmi3_functions.c).
 *
 * One instance is one struct pfc_fmu, allocated at instantiate together with the CasADi
 * argument, result and work arrays sized by the generated F_work functions; nothing is
 * allocated afterwards and there is no global state, so any number of instances may live in
 * one process. Every variable lives in a block of doubles of the instance; the table
 * pfc_fmu_vars[] of fmu_config.h (written by `pfcgen fmu` from the layout tables of the
 * generated meta data) maps each value reference onto a block, an offset and a count.
 * Only the generic names of pfcgen.h are used (pfc_step, PFC_X_SIZE, PFC_DIAG_*, ...), and the
 * generated functions' arguments are bound by their names at instantiate (pfc_fmu.c, SIGNALS[]),
 * so one core serves every robot: the DELTA's notch plant and an arm's plate plant differ in
 * their signatures (theta_c, the path tables), not in this file.
 */
#ifndef PFC_FMU_H
#define PFC_FMU_H
#include <stddef.h>

#include "pfcgen.h"
#include "fmu_config.h"

/* CasADi allows a size of 0; C99 does not allow an array of length 0. */
#define PFC_FMU_BUF(n) ((n) > 0 ? (n) : 1)
/* the most internal steps one doStep runs (100 s at Ts = 1 ms): a longer communication step is
 * refused, so that every call's work is bounded */
#define PFC_FMU_MAX_TICKS 100000

/* status of the core calls, in the order of fmi2Status / fmi3Status */
enum { PFC_FMU_OK = 0, PFC_FMU_WARNING = 1, PFC_FMU_DISCARD = 2, PFC_FMU_ERROR = 3, PFC_FMU_FATAL = 4 };

/* life cycle (FMI's states, co-simulation only) */
enum { PFC_ST_INSTANTIATED, PFC_ST_INIT, PFC_ST_STEP, PFC_ST_TERMINATED, PFC_ST_ERROR };

/* variable kinds of the table */
enum { PFC_T_REAL = 0, PFC_T_INT = 1 };
enum { PFC_C_PARAMETER, PFC_C_INPUT, PFC_C_OUTPUT, PFC_C_INDEPENDENT };
enum { PFC_V_FIXED, PFC_V_TUNABLE, PFC_V_DISCRETE, PFC_V_CONTINUOUS };

/* blocks of doubles an instance exposes: X(NAME, field of struct pfc_fmu) is block PFC_B_<NAME> */
#define PFC_FMU_BLOCKS(X)                                                                                         \
  X(TIME, time) X(P_CTRL, p_ctrl) X(P_ROBOT, p_robot) X(P_REF, p_ref) X(P_CONTACT, p_contact) X(Q, q) X(DQ, dq)  \
  X(F_MEAS, f_meas) X(REF_IN, ref_in) X(TAU, tau) X(DIAG, diag) X(STATUS, status) X(REF_SOURCE, ref_source)     \
  X(Q0, q0) X(DQ0, dq0) X(F_EXT, f_ext) X(F_NOISE, f_noise) X(F_CONTACT, f_contact) X(PATH_KNOTS, path_knots)    \
  X(PATH_ARCLEN, path_arclen) X(PATH_COEFFS, path_coeffs) X(PATH_INFO, path_info) X(PATH_QUAT, path_quat)
#define PFC_FMU_BLOCK_ENUM(NAME, field) PFC_B_##NAME,
enum { PFC_FMU_BLOCKS(PFC_FMU_BLOCK_ENUM) PFC_B_COUNT };

struct pfc_var {
  const char *name;
  unsigned char block, type, causality, variability;
  unsigned int offset, count;
};

/* plant status bits (the controller's status is pfc_step's word, PFC_STATUS_*) */
#define PFC_PLANT_NONFINITE_INPUT 1u  /* a non-finite tau, f_ext or f_noise was replaced by 0 */
#define PFC_PLANT_NONFINITE_STATE 2u  /* the plant step gave a non-finite state: the state is held */

/* one generated function's argument, result and work arrays */
struct pfc_fmu_fn {
  const double **arg;
  double **res;
  casadi_int *iw;
  double *w;
};

struct pfc_fmu;
typedef void (*pfc_fmu_emit)(struct pfc_fmu *F, int status, const char *category, const char *message);
typedef void *(*pfc_fmu_calloc)(size_t n, size_t size);
typedef void (*pfc_fmu_free)(void *p);
typedef void (*pfc_fmu_fnptr)(void); /* the importer's logger, cast back by the FMI layer */

struct pfc_fmu {
  int state;
  int logging;
  char name[128];
  char resources[4096];  /* resource folder, ending in '/' */
  char message[512];
  pfc_fmu_emit emit;
  void *env;            /* the importer's environment, for the FMI layer's emit */
  pfc_fmu_fnptr logger;  /* the importer's logger */
  pfc_fmu_calloc alloc;
  pfc_fmu_free release;

  double time, t_start;  /* current communication point, start time */
  long long ticks;        /* internal steps of PFC_FMU_TS since the start */

  /* variables: parameters, inputs, outputs */
  double p_ctrl[PFC_P_SIZE], p_robot[PFC_ROBOT_SIZE], p_ref[PFC_PREF_SIZE], p_contact[PFC_CONTACT_SIZE];
  double q[PFC_FMU_NQ], dq[PFC_FMU_NQ], f_meas[PFC_FMU_NF], ref_in[PFC_FMU_NREF_IN];
  double tau[PFC_FMU_NQ], diag[PFC_DIAG_SIZE], status, ref_source;
  double q0[PFC_FMU_NQ], dq0[PFC_FMU_NQ], f_ext[PFC_FMU_NFEXT], f_noise[PFC_FMU_NF], f_contact[PFC_FMU_NFEXT];
  double path_knots[PFC_NSEG_MAX + 1], path_arclen[PFC_NSEG_MAX + 1], path_coeffs[PFC_FMU_NCOEF * PFC_NSEG_MAX],
      path_info[PFC_PATH_INFO_SIZE];
  double path_quat[PFC_FMU_BUF(PFC_FMU_NQUAT * PFC_NSEG_MAX)]; /* orientation spline (m_r = 3), else unused */

  /* controller internals */
  double x[PFC_X_SIZE + PFC_FMU_X_EXTRA], x_next[PFC_X_SIZE + PFC_FMU_X_EXTRA], x0[PFC_X_SIZE], init_status,
      ref[PFC_REF_SIZE];
  double t_ref, eta1_ref[PFC_FMU_NREF_IN], t_end;
  /* plant internals */
  double tau_used[PFC_FMU_NQ], f_ext_used[PFC_FMU_NFEXT], f_noise_used[PFC_FMU_NF], theta_c, dt;
  double q_next[PFC_FMU_NQ], dq_next[PFC_FMU_NQ], theta_c_next, f_sensor_next[PFC_FMU_NF], f_contact_next[PFC_FMU_NFEXT];
  int plant_theta_c; /* plant_step has a contact parameter theta_c (started at theta*_0 of pfc_init) */

  struct pfc_fmu_fn step, init, reference, plant;
};

/* instantiate: NULL on failure (logged through emit). resources: the folder, ending in '/'. */
struct pfc_fmu *pfc_fmu_new(const char *name, const char *token, const char *resources, int logging,
                            pfc_fmu_calloc alloc, pfc_fmu_free release, pfc_fmu_emit emit, void *env,
                            pfc_fmu_fnptr logger);
void pfc_fmu_delete(struct pfc_fmu *F);
int pfc_fmu_reset(struct pfc_fmu *F);
int pfc_fmu_enter_init(struct pfc_fmu *F, double start_time);
int pfc_fmu_exit_init(struct pfc_fmu *F);
int pfc_fmu_do_step(struct pfc_fmu *F, double t, double h);
int pfc_fmu_terminate(struct pfc_fmu *F);

/* get/set: vr is the value reference; the values of all vrs are concatenated (n in total). */
int pfc_fmu_get(struct pfc_fmu *F, int type, const unsigned int *vr, size_t nvr, double *values, size_t n);
int pfc_fmu_set(struct pfc_fmu *F, int type, const unsigned int *vr, size_t nvr, const double *values, size_t n);
/* the same for the integer variables with int values (FMI 2.0 Integer; FMI 3.0 Int32, an int32_t,
 * which is int on every platform of FMI), through doubles on the stack: at most PFC_FMU_MAX_INTS
 * values in one call */
#define PFC_FMU_MAX_INTS 4096
int pfc_fmu_get_int(struct pfc_fmu *F, const unsigned int *vr, size_t nvr, int *values, size_t n);
int pfc_fmu_set_int(struct pfc_fmu *F, const unsigned int *vr, size_t nvr, const int *values, size_t n);
/* the number of values of a vr (0 if unknown) */
size_t pfc_fmu_count(const struct pfc_fmu *F, unsigned int vr);

void pfc_fmu_log(struct pfc_fmu *F, int status, const char *category, const char *fmt, ...)
#ifdef __GNUC__
    __attribute__((format(printf, 4, 5)))
#endif
    ;
int pfc_fmu_fail(struct pfc_fmu *F, const char *what);  /* log an illegal call, return ERROR */
/* a call's status as the FMI layers return it: a refused call (ERROR) changes nothing and leaves the
 * instance usable; only a fatal error (out of memory, a broken build) ends it (state error) */
int pfc_fmu_done(struct pfc_fmu *F, int status);
int pfc_fmu_set_logging(struct pfc_fmu *F, int on); /* the debug logging on or off: OK */

#endif /* PFC_FMU_H */
