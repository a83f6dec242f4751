/* pfc_loop.h - one closed-loop period of the pfcgen example: reference, controller, plant.
 *
 * Portable C99, no OS calls, no allocation, nothing robot-specific: the loop knows the four
 * generated functions by their roles (pfc_init, pfc_reference, pfc_step, plant_step, through
 * pfcgen.h) and binds every input and output by its CasADi name at init:
 *   - run data (struct pfc_run, given to pfc_loop_init: compiled in run_data.c by `pfcgen embed`, or
 *     filled at run time by the Python runtime's C engine, runtime/sim/c_engine.py): constant inputs
 *     such as p_ctrl, p_robot, the path tables; an entry may be scoped to one function (the
 *     plant's p_robot is the simulated robot); q0, dq0, Ts, the sensor noise of each period;
 *   - the loop's signals (q, dq, f_sensor, tau, x, ref, diag, ...), sized from the PFC_* macros;
 *     the controller's measured force f_meas is the sensor's reading f_sensor;
 *   - any other output, and any input that has an output "<name>_next" (a state the function
 *     carries, e.g. the plant's contact parameter), gets a zeroed slice of a static pool.
 * An input bound to none of these is an error (PFC_LOOP_E_UNBOUND, name in L->error_name).
 * After every call the outputs "<name>_next" are copied into "<name>" (x_next -> x for the
 * controller; q_next -> q, dq_next -> dq, f_sensor_next -> f_sensor, ... for the plant).
 * Every buffer lives in struct pfc_loop (declare it static); the CasADi work arrays are sized
 * from the generated F_SZ_ARG, F_SZ_RES, F_SZ_IW, F_SZ_W, the signal pool from pfc_loop_sizes.h
 * (written per robot from its meta by `pfcgen embed` and `pfcgen build`).
 */
#ifndef PFC_LOOP_H
#define PFC_LOOP_H
#include "pfcgen.h"
#include "pfc_loop_sizes.h"

/* A constant input of the generated functions, by name; role 0: of every function. */
struct pfc_run_input {
  const char *role;
  const char *name;
  const double *data;
  long size;
};
/* A plant state that starts at an entry of the controller's initial state x0. */
struct pfc_run_state {
  const char *name;
  int x_index;
};
/* The inputs of one run: read by pfc_loop_init and, for the noise, by every pfc_loop_plant. */
struct pfc_run {
  const struct pfc_run_input *inputs;          /* ends with a null name */
  const struct pfc_run_state *state_from_x0;   /* ends with a null name */
  const double *q0, *dq0;                      /* PFC_M values each */
  double Ts;                                   /* s */
  const double *f_noise;                       /* steps rows of PFC_F_SIZE (period k: row k), or 0 */
  long steps;                                  /* rows of f_noise */
};

/* The plant the loop steps: plant_step (RK4, 10 sub-steps), or -DPFC_LOOP_PLANT_FN=plant_step_fast for
 * a robot that has the fast plant ([plant] integrator = "fast"; the C engine's libpfcloop_<robot>_fast.so). */
#ifndef PFC_LOOP_PLANT_FN
#define PFC_LOOP_PLANT_FN plant_step
#endif
#define PFC_LOOP_CAT_(a, b) a##b
#define PFC_LOOP_CAT(a, b) PFC_LOOP_CAT_(a, b)
#define PFC_LOOP_PLANT_SZ(what) PFC_LOOP_CAT(PFC_LOOP_PLANT_FN, what) /* e.g. delta_plant_step_SZ_ARG */

/* The controller step the loop calls: pfc_step, or -DPFC_LOOP_STEP_FN=pfc_step_dc -DPFC_LOOP_X_EXTRA=PFC_M for
 * the step with one period of delay compensated (its state: x, then the torque sent; the C engine's
 * libpfcloop_<robot>_dc.so), or pfc_step_vo / pfc_step_vo_dc with their state's extra entries
 * (3 m + 1, 4 m + 1: the velocity observer's). Its role name stays "pfc_step" for the run data's
 * scoping. */
#ifndef PFC_LOOP_STEP_FN
#define PFC_LOOP_STEP_FN pfc_step
#endif
#ifndef PFC_LOOP_X_EXTRA
#define PFC_LOOP_X_EXTRA 0
#endif
#define PFC_LOOP_X_SIZE (PFC_X_SIZE + PFC_LOOP_X_EXTRA) /* the step's state x, x_next */
#define PFC_LOOP_STEP_SZ(what) PFC_LOOP_CAT(PFC_LOOP_STEP_FN, what) /* e.g. pfc_step_SZ_ARG */

/* CasADi allows a size of 0; C99 does not allow an array of length 0. */
#define PFC_BUF(n) ((n) > 0 ? (n) : 1)

/* The loop's functions, in the order they are bound (pfc_init first: it sees q before the step). */
enum { PFC_LOOP_INIT, PFC_LOOP_REFERENCE, PFC_LOOP_STEP, PFC_LOOP_PLANT, PFC_LOOP_N_FUN };

/* A named buffer of the loop (a signal) and a bound generated function. */
struct pfc_signal {
  const char *name;
  double *data;
  casadi_int size;
};

struct pfc_fun {
  const char *role;
  int (*eval)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
  const double **arg;
  double **res;
  double **carry;          /* carry[i]: where output i ("<name>_next") is copied after a call, or 0 */
  casadi_int *carry_size;
  casadi_int *iw;
  double *w;
};

struct pfc_loop {
  /* the signals the loop reads or writes itself (pointers into pool, bound by name) */
  double *q, *dq, *f_sensor, *tau, *x, *ref, *diag;  /* measurements, controller in/out */
  double *x0, *init_status;                          /* pfc_init */
  double *t, *eta1_ref;                              /* pfc_reference */
  double *f_ext, *f_noise, *dt;                      /* plant inputs set by the loop */
  const struct pfc_run *run;
  double eta1_offset;  /* added to the reference's eta1 (a restart after a path swap, pfc_loop_path.h) */
  casadi_int eta1_ref_size;
  struct pfc_fun fun[PFC_LOOP_N_FUN];
  struct pfc_signal signal[PFC_LOOP_SIGNALS];
  int n_signal;
  casadi_int pool_used;
  const char *error_name;  /* the input or output an init error is about */
  double pool[PFC_LOOP_SIGNAL_DOUBLES + PFC_LOOP_X_EXTRA + PFC_LOOP_X_EXTRA]; /* x and x_next grow */
  /* CasADi argument, result and work arrays of each function, sized from the generated header */
  const double *init_arg[PFC_BUF(pfc_init_SZ_ARG)];
  double *init_res[PFC_BUF(pfc_init_SZ_RES)], *init_carry[PFC_BUF(pfc_init_SZ_RES)];
  casadi_int init_carry_size[PFC_BUF(pfc_init_SZ_RES)], init_iw[PFC_BUF(pfc_init_SZ_IW)];
  double init_w[PFC_BUF(pfc_init_SZ_W)];
  const double *ref_arg[PFC_BUF(pfc_reference_SZ_ARG)];
  double *ref_res[PFC_BUF(pfc_reference_SZ_RES)], *ref_carry[PFC_BUF(pfc_reference_SZ_RES)];
  casadi_int ref_carry_size[PFC_BUF(pfc_reference_SZ_RES)], ref_iw[PFC_BUF(pfc_reference_SZ_IW)];
  double ref_w[PFC_BUF(pfc_reference_SZ_W)];
  const double *step_arg[PFC_BUF(PFC_LOOP_STEP_SZ(_SZ_ARG))];
  double *step_res[PFC_BUF(PFC_LOOP_STEP_SZ(_SZ_RES))], *step_carry[PFC_BUF(PFC_LOOP_STEP_SZ(_SZ_RES))];
  casadi_int step_carry_size[PFC_BUF(PFC_LOOP_STEP_SZ(_SZ_RES))], step_iw[PFC_BUF(PFC_LOOP_STEP_SZ(_SZ_IW))];
  double step_w[PFC_BUF(PFC_LOOP_STEP_SZ(_SZ_W))];
  const double *plant_arg[PFC_BUF(PFC_LOOP_PLANT_SZ(_SZ_ARG))];
  double *plant_res[PFC_BUF(PFC_LOOP_PLANT_SZ(_SZ_RES))], *plant_carry[PFC_BUF(PFC_LOOP_PLANT_SZ(_SZ_RES))];
  casadi_int plant_carry_size[PFC_BUF(PFC_LOOP_PLANT_SZ(_SZ_RES))], plant_iw[PFC_BUF(PFC_LOOP_PLANT_SZ(_SZ_IW))];
  double plant_w[PFC_BUF(PFC_LOOP_PLANT_SZ(_SZ_W))];
};

/* Error codes of pfc_loop_init / pfc_loop_step (0 is success). */
#define PFC_LOOP_E_SIGNATURE 1  /* an argument is not dense or its size differs from its buffer's */
#define PFC_LOOP_E_WORK 2       /* F_work reports larger buffers than F_SZ_* */
#define PFC_LOOP_E_INIT 3       /* pfc_init reported a nonzero status (see L->init_status) */
#define PFC_LOOP_E_CALL 4       /* a generated function returned nonzero */
#define PFC_LOOP_E_UNBOUND 5    /* an input has no run data, no loop signal and is no carried state */
#define PFC_LOOP_E_POOL 6       /* the signals need more than PFC_LOOP_SIGNAL_DOUBLES / PFC_LOOP_SIGNALS */
#define PFC_LOOP_E_RANGE 7      /* a period k outside the run's noise rows */

/* Bind every argument by name, check sizes, load the run's q0, dq0, Ts and initialise the
 * controller state with pfc_init (V-B 1); plant states listed in run->state_from_x0 start at
 * their entry of x0. `run` is read again by pfc_loop_plant (the noise): keep it alive. */
int pfc_loop_init(struct pfc_loop *L, const struct pfc_run *run);

/* Period k: t = k Ts; eta1_ref = pfc_reference(t); tau = pfc_step(q, dq, f_sensor, x, ref, ...);
 * x = x_next; then the plant over one period (zero-order hold on tau). Afterwards L->tau,
 * L->diag hold step k's output and L->q, L->dq, L->f_sensor the measurements of step k + 1. */
int pfc_loop_control(struct pfc_loop *L, long k);
int pfc_loop_plant(struct pfc_loop *L, long k);

/* One call of a bound function (PFC_LOOP_INIT, ...) on the loop's buffers, then its "_next" copies. */
int pfc_loop_call(struct pfc_loop *L, int which);

/* The buffer of a bound signal by name (its size in *size if size is not 0), or 0. */
double *pfc_loop_signal(struct pfc_loop *L, const char *name, casadi_int *size);

/* The log: one row per period, columns in groups of 1, PFC_M or PFC_F_SIZE values (a group of
 * n > 1 values named "q" is written as q0 .. q{n-1}); the table ends with a null name. */
struct pfc_log_group {
  const char *name;
  int count;
};
extern const struct pfc_log_group pfc_log_groups[];
/* column offsets of a log row; robots with an orientation output log its error angle too */
enum {
  PFC_LOG_T,
  PFC_LOG_Q,
  PFC_LOG_DQ = PFC_LOG_Q + PFC_M,
  PFC_LOG_TAU = PFC_LOG_DQ + PFC_M,
  PFC_LOG_THETA = PFC_LOG_TAU + PFC_M,
  PFC_LOG_ETA1,
  PFC_LOG_XI1,
  PFC_LOG_XI3,
  PFC_LOG_ETA1_REF,
  PFC_LOG_ALPHA,
#ifdef PFC_DIAG_ROT_ERROR
  PFC_LOG_ROT_ERROR,
#endif
  PFC_LOG_F_MEAS,
  PFC_LOG_STATUS = PFC_LOG_F_MEAS + PFC_F_SIZE,
  PFC_LOG_SIZE
};
/* row[0 .. PFC_LOG_SIZE - 1] = the log row of the period whose control step just ran */
void pfc_loop_record(const struct pfc_loop *L, double *row);

#endif /* PFC_LOOP_H */
