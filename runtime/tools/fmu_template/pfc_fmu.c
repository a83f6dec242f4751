/* pfc_fmu.c - the core of pfcgen's co-simulation FMUs (see pfc_fmu.h).
 *
 * Controller (PFC_FMU_PLANT == 0): per internal step of PFC_FMU_TS the loop core of
 * Simulation.run / pfc_loop.c: reference (pfc_reference at t = k Ts, or the inputs
 * eta1_ref, eta1_ref_dot, eta1_ref_ddot), control step (pfc_step, or pfc_step_frenet with
 * control.frame = "frenet": PFC_FMU_STEP) on the inputs q, dq, f_meas
 * held over the communication step, x = x_next.
 * Plant (PFC_FMU_PLANT == 1): per internal step plant_step over dt = PFC_FMU_TS (its RK4
 * sub-steps, zero-order hold on tau), the sensor value of the step's end as f_meas.
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pfc_fmu.h"
#include "fmu_vars.h"

#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

/* The instance's buffer of each argument of the generated functions, by the argument's name:
 * bound at instantiate from the functions' own name_in/name_out/sparsity (the names of the
 * meta data's signatures), so the core needs no per-robot list of positions. A row with a role
 * applies to that function only and is looked up before the rows of every function (role 0):
 * the plant's tau, f_ext and f_noise are the held copies of the inputs, pfc_step's tau the
 * output. A robot's plant without theta_c (an arm's plate plant) simply never binds it. */
struct pfc_sig {
  const char *role, *name;
  size_t offset, count;
};
#define SIG(role, name, field) \
  { role, name, offsetof(struct pfc_fmu, field), sizeof(((struct pfc_fmu *)0)->field) / sizeof(double) }
static const struct pfc_sig SIGNALS[] = {
    SIG("plant", "tau", tau_used), SIG("plant", "f_ext", f_ext_used), SIG("plant", "f_noise", f_noise_used),
    SIG("plant", "f_contact", f_contact_next), SIG("plant", "f_sensor", f_meas),
    SIG(0, "q", q), SIG(0, "dq", dq), SIG(0, "f_meas", f_meas), SIG(0, "x", x), SIG(0, "ref", ref),
    SIG(0, "p_ctrl", p_ctrl), SIG(0, "p_robot", p_robot), SIG(0, "p_ref", p_ref), SIG(0, "p_contact", p_contact),
    SIG(0, "path_knots", path_knots), SIG(0, "path_arclen", path_arclen), SIG(0, "path_coeffs", path_coeffs),
    SIG(0, "path_info", path_info), SIG(0, "path_quat", path_quat), SIG(0, "t", t_ref), SIG(0, "dt", dt),
    SIG(0, "theta_c", theta_c),
    SIG("step", "tau", tau), SIG(0, "x_next", x_next), SIG(0, "diag", diag), SIG(0, "x0", x0),
    SIG(0, "status", init_status), SIG(0, "eta1_ref", eta1_ref), SIG(0, "t_end", t_end), SIG(0, "q_next", q_next),
    SIG(0, "dq_next", dq_next), SIG(0, "theta_c_next", theta_c_next), SIG(0, "f_sensor_next", f_sensor_next)};
#undef SIG

typedef const char *(*name_fn)(casadi_int);
typedef const casadi_int *(*sparsity_fn)(casadi_int);
typedef int (*work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef casadi_int (*count_fn)(void);

/* the number of entries of a dense argument, -1 if it is not dense (CasADi: nrow, ncol, colind, row) */
static long dense_size(const casadi_int *sp) {
  casadi_int n;
  if (sp == 0) return -1;
  n = sp[0] * sp[1];
  if (sp[2] == 1) return (long)n;  /* compact dense form {nrow, ncol, 1} */
  return sp[2 + sp[1]] == n ? (long)n : -1;
}

static const struct pfc_sig *find_sig(const char *role, const char *name) {
  size_t i;
  for (i = 0; i < COUNT(SIGNALS); ++i)
    if (SIGNALS[i].role && strcmp(SIGNALS[i].role, role) == 0 && strcmp(SIGNALS[i].name, name) == 0)
      return &SIGNALS[i];
  for (i = 0; i < COUNT(SIGNALS); ++i)
    if (!SIGNALS[i].role && strcmp(SIGNALS[i].name, name) == 0) return &SIGNALS[i];
  return 0;
}

/* bind one side (inputs or outputs) of a generated function; 0 and a logged reason if a name is
 * unknown or its size differs from the instance's buffer */
static int bind_side(struct pfc_fmu *F, const char *role, const char *fname, casadi_int n, name_fn name,
                     sparsity_fn sparsity, const double **in, double **out) {
  casadi_int i;
  for (i = 0; i < n; ++i) {
    const char *s = name(i);
    long size = dense_size(sparsity(i));
    const struct pfc_sig *g = s ? find_sig(role, s) : 0;
    if (g == 0 || size < 0 || (size_t)size != g->count) {
      pfc_fmu_log(F, PFC_FMU_FATAL, "logStatusFatal", "%s %s %s of the generated C: %s (this FMU's buffer: %zu): "
                  "re-export the FMU", fname, in ? "input" : "output", s ? s : "(unnamed)",
                  g == 0 ? "unknown to pfc_fmu.c" : size < 0 ? "not dense" : "another size", g ? g->count : (size_t)0);
      return 0;
    }
    if (in)
      in[i] = (const double *)((const char *)F + g->offset);
    else
      out[i] = (double *)((char *)F + g->offset);
  }
  return 1;
}

#define BIND(F, FN, role, fn)                                                                \
  (bind_side(F, role, #FN, FN##_n_in(), FN##_name_in, FN##_sparsity_in, (fn)->arg, 0) && \
   bind_side(F, role, #FN, FN##_n_out(), FN##_name_out, FN##_sparsity_out, 0, (fn)->res))
#define BIND_(F, FN, role, fn) BIND(F, FN, role, fn) /* FN may be a macro (PFC_FMU_STEP) */

#if PFC_FMU_NREF_IN != 3
#error "pfc_reference must give eta1^d and its first two time derivatives"
#endif

static void vlog(struct pfc_fmu *F, int status, const char *category, const char *fmt, va_list ap) {
  if (F == 0 || F->emit == 0) return;
  if (status == PFC_FMU_OK && !F->logging) return;
  vsnprintf(F->message, sizeof F->message, fmt, ap);
  F->emit(F, status, category, F->message);
}

void pfc_fmu_log(struct pfc_fmu *F, int status, const char *category, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vlog(F, status, category, fmt, ap);
  va_end(ap);
}

/* a refused call: the reason logged (logStatusError), ERROR */
static int refuse(struct pfc_fmu *F, const char *fmt, ...)
#ifdef __GNUC__
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static int refuse(struct pfc_fmu *F, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  vlog(F, PFC_FMU_ERROR, "logStatusError", fmt, ap);
  va_end(ap);
  return PFC_FMU_ERROR;
}

int pfc_fmu_fail(struct pfc_fmu *F, const char *what) {
  static const char *const STATES[] = {"instantiated", "initialization mode", "step mode", "terminated", "error"};
  pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "%s is not allowed in %s", what, STATES[F->state]);
  return PFC_FMU_ERROR;
}

int pfc_fmu_done(struct pfc_fmu *F, int status) {
  if (status >= PFC_FMU_FATAL) F->state = PFC_ST_ERROR;
  return status;
}

int pfc_fmu_set_logging(struct pfc_fmu *F, int on) {
  F->logging = on;
  return PFC_FMU_OK;
}

/* -- buffers ------------------------------------------------------------------------------ */

static int wire(struct pfc_fmu *F, struct pfc_fmu_fn *fn, work_fn work, const char *name) {
  casadi_int a, r, i, w;
  if (work(&a, &r, &i, &w) != 0) {
    pfc_fmu_log(F, PFC_FMU_FATAL, "logStatusFatal", "%s_work failed", name);
    return 0;
  }
  fn->arg = (const double **)F->alloc((size_t)PFC_FMU_BUF(a), sizeof(double *));
  fn->res = (double **)F->alloc((size_t)PFC_FMU_BUF(r), sizeof(double *));
  fn->iw = (casadi_int *)F->alloc((size_t)PFC_FMU_BUF(i), sizeof(casadi_int));
  fn->w = (double *)F->alloc((size_t)PFC_FMU_BUF(w), sizeof(double));
  if (!fn->arg || !fn->res || !fn->iw || !fn->w) {
    pfc_fmu_log(F, PFC_FMU_FATAL, "logStatusFatal", "out of memory for the buffers of %s", name);
    return 0;
  }
  return 1;
}

static void unwire(struct pfc_fmu *F, struct pfc_fmu_fn *fn) {
  if (fn->arg) F->release((void *)fn->arg);
  if (fn->res) F->release(fn->res);
  if (fn->iw) F->release(fn->iw);
  if (fn->w) F->release(fn->w);
  memset(fn, 0, sizeof *fn);
}

/* -- path resource -------------------------------------------------------------------------- */

static int read_table(FILE *f, const char *name, double *dst, int size) {
  char key[64];
  int n, i;
  if (fscanf(f, "%63s %d", key, &n) != 2 || strcmp(key, name) != 0 || n != size) return 0;
  for (i = 0; i < n; ++i) {
    char num[64];
    char *end;
    if (fscanf(f, "%63s", num) != 1) return 0;
    dst[i] = strtod(num, &end);  /* C99 strtod reads the exact hex floats */
    if (*end != '\0' || !isfinite(dst[i])) return 0;
  }
  return 1;
}

static int load_path(struct pfc_fmu *F) {
  char file[sizeof F->resources + 16];
  char line[256];
  FILE *f;
  int ok;
  snprintf(file, sizeof file, "%s%s", F->resources, PFC_FMU_PATH_FILE);
  f = fopen(file, "r");
  if (f == 0) {
    pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "cannot open the path table %s", file);
    return 0;
  }
  if (fgets(line, sizeof line, f) == 0 || strncmp(line, "# pfcgen path table", 19) != 0) {
    fclose(f);
    pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "%s is not a pfcgen path table", file);
    return 0;
  }
  ok = read_table(f, "path_knots", F->path_knots, PFC_NSEG_MAX + 1) &&
       read_table(f, "path_arclen", F->path_arclen, PFC_NSEG_MAX + 1) &&
       read_table(f, "path_coeffs", F->path_coeffs, PFC_FMU_NCOEF * PFC_NSEG_MAX) &&
       read_table(f, "path_info", F->path_info, PFC_PATH_INFO_SIZE) &&
       (PFC_FMU_NQUAT == 0 || read_table(f, "path_quat", F->path_quat, PFC_FMU_NQUAT * PFC_NSEG_MAX));
  fclose(f);
  if (!ok) pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "%s: malformed path table (sizes of this build: "
                       "%d knots, %d coefficients)", file, PFC_NSEG_MAX + 1, PFC_FMU_NCOEF * PFC_NSEG_MAX);
  return ok;
}

/* -- variables ------------------------------------------------------------------------------ */

/* the doubles of block b of the instance (NULL for no block) */
static double *block(struct pfc_fmu *F, int b) {
#define OFFSET(NAME, field) offsetof(struct pfc_fmu, field),
  static const size_t OFFSETS[PFC_B_COUNT] = {PFC_FMU_BLOCKS(OFFSET)};
#undef OFFSET
  return b >= 0 && b < PFC_B_COUNT ? (double *)(void *)((char *)F + OFFSETS[b]) : 0;
}

static void start_values(struct pfc_fmu *F) {
  memcpy(F->p_ctrl, pfc_fmu_start_p_ctrl, sizeof F->p_ctrl);
  memcpy(F->p_robot, pfc_fmu_start_p_robot, sizeof F->p_robot);
  memcpy(F->p_ref, pfc_fmu_start_p_ref, sizeof F->p_ref);
  memcpy(F->p_contact, pfc_fmu_start_p_contact, sizeof F->p_contact);
  memcpy(F->q, pfc_fmu_start_q, sizeof F->q);
  memcpy(F->dq, pfc_fmu_start_dq, sizeof F->dq);
  memcpy(F->q0, pfc_fmu_start_q, sizeof F->q0);
  memcpy(F->dq0, pfc_fmu_start_dq, sizeof F->dq0);
  memset(F->f_meas, 0, sizeof F->f_meas);
  memset(F->ref_in, 0, sizeof F->ref_in);
  memset(F->tau, 0, sizeof F->tau);
  memset(F->diag, 0, sizeof F->diag);
  memset(F->f_ext, 0, sizeof F->f_ext);
  memset(F->f_noise, 0, sizeof F->f_noise);
  memset(F->f_contact, 0, sizeof F->f_contact);
  memset(F->x, 0, sizeof F->x);
  memset(F->ref, 0, sizeof F->ref);
  F->status = 0.0;
  F->ref_source = PFC_FMU_START_REF_SOURCE;
  F->time = F->t_start = 0.0;
  F->ticks = 0;
  F->dt = PFC_FMU_TS;
}

size_t pfc_fmu_count(const struct pfc_fmu *F, unsigned int vr) {
  (void)F;
  return vr < PFC_FMU_NVARS ? pfc_fmu_vars[vr].count : 0;
}

static int all_finite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

#if !PFC_FMU_PLANT
static int all_positive(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!(v[i] > 0)) return 0;
  return 1;
}

/* s^3 + a2 s^2 + a1 s + a0 is Hurwitz iff all a > 0 and a2 a1 > a0 (Routh) */
#define HURWITZ3(a) ((a)[0] > 0 && (a)[1] > 0 && (a)[2] > 0 && (a)[2] * (a)[1] > (a)[0])
#endif

/* The parameter checks of Controller/check_gains (runtime/controller.py) and Simulation. */
static const char *check_parameters(struct pfc_fmu *F) {
  const double *p = F->p_ctrl;
  int i;
  (void)p, (void)i;
  if (!all_finite(F->p_robot, PFC_ROBOT_SIZE)) return "a robot parameter is not finite";
#if PFC_FMU_PLANT
  if (!all_finite(F->p_contact, PFC_CONTACT_SIZE)) return "a contact parameter is not finite";
  if (!all_finite(F->q0, PFC_FMU_NQ) || !all_finite(F->dq0, PFC_FMU_NQ)) return "q0 or dq0 is not finite";
  /* the checks of the entries this robot's layouts have (pfcgen.h's macros of the layout tables) */
#if defined(PFC_CONTACT_R_GROOVE) && defined(PFC_CONTACT_R_BALL)
  if (!(F->p_contact[PFC_CONTACT_R_GROOVE] > F->p_contact[PFC_CONTACT_R_BALL]))
    return "contact.r_groove must be larger than contact.r_ball";
#endif
#if defined(PFC_ROBOT_M_SLIDE) && defined(PFC_ROBOT_M_PLATE)
  if (!(F->p_robot[PFC_ROBOT_M_SLIDE] > 0 && F->p_robot[PFC_ROBOT_M_PLATE] > 0)) return "the masses must be positive";
#endif
#ifdef PFC_ROBOT_MASS_SCALE
  if (!(F->p_robot[PFC_ROBOT_MASS_SCALE] > 0)) return "robot.mass_scale must be positive";
#endif
#ifdef PFC_CONTACT_R_DISC
  if (!(F->p_contact[PFC_CONTACT_R_DISC] > 0)) return "contact.r_disc must be positive";
#endif
#ifdef PFC_CONTACT_PLATE_NORMAL
  {
    const double *n = F->p_contact + PFC_CONTACT_PLATE_NORMAL;
    if (!(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] > 0)) return "contact.plate_normal must be a non-zero direction";
  }
#endif
#ifdef PFC_CONTACT_CUTOFF
  if (!(F->p_contact[PFC_CONTACT_CUTOFF] > 0)) return "contact.cutoff must be positive";
#endif
#else
  if (!all_finite(p, PFC_P_SIZE)) return "a controller parameter is not finite";
  if (!all_finite(F->p_ref, PFC_PREF_SIZE)) return "a reference parameter is not finite";
#ifdef PFC_P_F_D /* a step with force mode */
  if (p[PFC_P_MODE] != 0.0 && p[PFC_P_MODE] != 1.0 && p[PFC_P_MODE] != 2.0)
    return "mode must be 0 (position), 1 (compliance) or 2 (force)";
  if (p[PFC_P_MODE] == 2.0) { /* as the Controller's check (runtime/force.py) */
    if (!(p[PFC_P_APPROACH_SPEED] > 0)) return "approach_speed must be positive (force mode)";
    if (!(p[PFC_P_MAX_DEVIATION] > 0)) return "max_deviation must be positive (force mode)";
    if (!(p[PFC_P_T_LOST] > 0)) return "t_lost must be positive (force mode)";
    if (!(p[PFC_P_FORCE_KI] >= 0 && p[PFC_P_F_CONTACT] >= 0)) return "force_ki and f_contact must not be negative (force mode)";
    if (!(p[PFC_P_F_CONTACT] < p[PFC_P_F_D] && p[PFC_P_F_D] < p[PFC_P_F_MAX]))
      return "force mode needs f_contact < f_d < f_max";
  }
#else
  if (p[PFC_P_MODE] != 0.0 && p[PFC_P_MODE] != 1.0) return "mode must be 0 (position) or 1 (compliance)";
#endif
  if (F->ref_source != 0.0 && F->ref_source != 1.0) return "reference_source must be 0 (internal) or 1 (inputs)";
#if PFC_FMU_P_A_ETA_N == 3 && PFC_FMU_P_A_XI_N == 3
  if (!HURWITZ3(p + PFC_P_A_ETA))
    return "gains a_eta make (49) unstable: need all a_eta > 0 and a_eta[3] a_eta[2] > a_eta[1]";
  if (!HURWITZ3(p + PFC_P_A_XI)) return "gains a_xi make (49) unstable: need all a_xi > 0 and a_xi[3] a_xi[2] > a_xi[1]";
#endif
  if (!all_positive(p + PFC_P_M_D, PFC_FMU_P_M_D_N)) return "the impedance masses m_d must be positive (35)";
  if (!all_positive(p + PFC_P_D_D, PFC_FMU_P_D_D_N)) return "the impedance dampings d_d must be positive (35)";
  if (!all_positive(p + PFC_P_K_D, PFC_FMU_P_K_D_N)) return "the impedance stiffnesses k_d must be positive (35)";
  if (!all_positive(p + PFC_P_TAU_MAX, PFC_FMU_P_TAU_MAX_N)) return "tau_max must be positive";
#if defined(PFC_P_A_R) && PFC_FMU_P_A_R_N == 3
  if (!HURWITZ3(p + PFC_P_A_R))
    return "gains a_r make the rotational (49) unstable: need all a_r > 0 and a_r[3] a_r[2] > a_r[1]";
#endif
#ifdef PFC_P_M_R_D
  if (!all_positive(p + PFC_P_M_R_D, PFC_FMU_P_M_R_D_N))
    return "the rotational impedance inertias m_r_d must be positive (35d)";
  if (!all_positive(p + PFC_P_D_R_D, PFC_FMU_P_D_R_D_N))
    return "the rotational impedance dampings d_r_d must be positive (35d)";
  if (!all_positive(p + PFC_P_K_R_D, PFC_FMU_P_K_R_D_N))
    return "the rotational impedance stiffnesses k_r_d must be positive (35d)";
#endif
#ifdef PFC_P_ROT_ERROR_MAX
  if (!(p[PFC_P_ROT_ERROR_MAX] > 0)) return "rot_error_max must be positive";
#endif
  if (!(p[PFC_P_ALPHA_MAX] > 0 && p[PFC_P_ALPHA_MAX] < 1)) return "alpha_max must be in (0, 1) (12)";
  if (!(p[PFC_P_D_SAFE] >= 0)) return "d_safe must be non-negative";
  if (!(p[PFC_P_NEWTON_TOL] > 0)) return "newton_tol must be positive";
  if (!(p[PFC_P_THETA_STEP_MAX] > 0)) return "theta_step_max must be positive";
  if (!(p[PFC_P_HADAMARD_MIN] >= 0 && p[PFC_P_HADAMARD_MIN] < 1)) return "hadamard_min must be in [0, 1)";
  {
    double n2 = 0.0;
    for (i = 0; i < PFC_FMU_P_E_REF_N; ++i) n2 += p[PFC_P_E_REF + i] * p[PFC_P_E_REF + i];
    if (!(n2 > 0)) return "e_ref must be a non-zero direction (39)";
  }
#endif
  return 0;
}

/* the variable of value reference vr in a get or set (`call`) of `type` whose values start at k
 * of the call's n: NULL (refused, logged) if vr is unknown, of another type, or too big for n */
static const struct pfc_var *variable(struct pfc_fmu *F, const char *call, int type, unsigned int vr, size_t k,
                                      size_t n) {
  const struct pfc_var *v = vr < PFC_FMU_NVARS ? &pfc_fmu_vars[vr] : 0;
  if (v == 0) refuse(F, "%s: unknown value reference %u", call, vr);
  else if (v->type != type) refuse(F, "%s: %s has another type", call, v->name);
  else if (k + v->count > n) refuse(F, "%s: %zu values are too few for %s", call, n, v->name);
  else return v;
  return 0;
}

int pfc_fmu_get(struct pfc_fmu *F, int type, const unsigned int *vr, size_t nvr, double *values, size_t n) {
  size_t i, k = 0;
#if PFC_FMU_PLANT
  if (F->state == PFC_ST_INSTANTIATED || F->state == PFC_ST_INIT) { /* before the first step: q = q0, dq = dq0 */
    memcpy(F->q, F->q0, sizeof F->q);
    memcpy(F->dq, F->dq0, sizeof F->dq);
  }
#endif
  for (i = 0; i < nvr; ++i) {
    const struct pfc_var *v = variable(F, "get", type, vr[i], k, n);
    if (v == 0) return PFC_FMU_ERROR;
    memcpy(values + k, block(F, v->block) + v->offset, v->count * sizeof(double));
    k += v->count;
  }
  if (k != n) return refuse(F, "get: %zu values requested, the variables have %zu", n, k);
  return PFC_FMU_OK;
}

/* All or nothing: every value of the call is checked first; in step mode the tunable parameters
 * of one call are checked together (a master may set a_eta[1..3] of FMI 2.0 one by one in a single
 * call), and if the new set is invalid all of them keep their old values. */
int pfc_fmu_set(struct pfc_fmu *F, int type, const unsigned int *vr, size_t nvr, const double *values, size_t n) {
  size_t i, j, k = 0;
  int parameters = 0, pass;
  const char *why;
  double old_ctrl[PFC_P_SIZE], old_robot[PFC_ROBOT_SIZE], old_ref[PFC_PREF_SIZE], old_contact[PFC_CONTACT_SIZE];
  if (F->state == PFC_ST_TERMINATED || F->state == PFC_ST_ERROR) return pfc_fmu_fail(F, "setting a variable");
  for (i = 0; i < nvr; ++i) {
    const struct pfc_var *v = variable(F, "set", type, vr[i], k, n);
    if (v == 0) return PFC_FMU_ERROR;
    if (v->causality == PFC_C_OUTPUT || v->causality == PFC_C_INDEPENDENT)
      return refuse(F, "set: %s is not an input or a parameter", v->name);
    if (v->causality == PFC_C_PARAMETER) {
      if (v->variability == PFC_V_FIXED && F->state == PFC_ST_STEP)
        return refuse(F, "set: %s is a fixed parameter and cannot change after initialisation", v->name);
      if (!all_finite(values + k, (int)v->count)) return refuse(F, "set: parameter %s must be finite", v->name);
      parameters = 1;
    }
    k += v->count;
  }
  if (k != n) return refuse(F, "set: %zu values given, the variables have %zu", n, k);
  parameters = parameters && F->state == PFC_ST_STEP; /* tunable parameters online */
  if (parameters) {
    memcpy(old_ctrl, F->p_ctrl, sizeof old_ctrl);
    memcpy(old_robot, F->p_robot, sizeof old_robot);
    memcpy(old_ref, F->p_ref, sizeof old_ref);
    memcpy(old_contact, F->p_contact, sizeof old_contact);
  }
  for (pass = 0; pass < 2; ++pass) { /* the parameters first, checked, then the inputs */
    for (i = 0, k = 0; i < nvr; ++i) {
      const struct pfc_var *v = &pfc_fmu_vars[vr[i]];
      double *dst = block(F, v->block) + v->offset;
      if ((v->causality == PFC_C_PARAMETER) == (pass == 0))
        for (j = 0; j < v->count; ++j) dst[j] = values[k + j];
      k += v->count;
    }
    if (pass == 0 && parameters && (why = check_parameters(F)) != 0) {
      memcpy(F->p_ctrl, old_ctrl, sizeof old_ctrl);
      memcpy(F->p_robot, old_robot, sizeof old_robot);
      memcpy(F->p_ref, old_ref, sizeof old_ref);
      memcpy(F->p_contact, old_contact, sizeof old_contact);
      pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "set refused: %s; the old values are kept", why);
      return PFC_FMU_ERROR;
    }
  }
  return PFC_FMU_OK;
}

int pfc_fmu_get_int(struct pfc_fmu *F, const unsigned int *vr, size_t nvr, int *values, size_t n) {
  double v[PFC_FMU_MAX_INTS];
  size_t i;
  int st;
  if (n > PFC_FMU_MAX_INTS) return pfc_fmu_fail(F, "getting this many integers in one call");
  st = pfc_fmu_get(F, PFC_T_INT, vr, nvr, v, n);
  if (st == PFC_FMU_OK)
    for (i = 0; i < n; ++i) values[i] = (int)v[i];
  return st;
}

int pfc_fmu_set_int(struct pfc_fmu *F, const unsigned int *vr, size_t nvr, const int *values, size_t n) {
  double v[PFC_FMU_MAX_INTS];
  size_t i;
  if (n > PFC_FMU_MAX_INTS) return pfc_fmu_fail(F, "setting this many integers in one call");
  for (i = 0; i < n; ++i) v[i] = (double)values[i];
  return pfc_fmu_set(F, PFC_T_INT, vr, nvr, v, n);
}

/* -- life cycle ----------------------------------------------------------------------------- */

struct pfc_fmu *pfc_fmu_new(const char *name, const char *token, const char *resources, int logging,
                            pfc_fmu_calloc alloc, pfc_fmu_free release, pfc_fmu_emit emit, void *env,
                            pfc_fmu_fnptr logger) {
  struct pfc_fmu *F = (struct pfc_fmu *)alloc(1, sizeof *F); /* zeroed; freed again on any failure */
  if (F == 0) return 0;
  F->alloc = alloc, F->release = release;
  F->emit = emit, F->env = env, F->logger = logger, F->logging = logging;
  snprintf(F->name, sizeof F->name, "%s", name ? name : "");
  if (token == 0 || strcmp(token, PFC_FMU_GUID) != 0) {
    pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "wrong GUID / instantiation token %s, this FMU is %s",
                token ? token : "(null)", PFC_FMU_GUID);
    pfc_fmu_delete(F);
    return 0;
  }
  if (resources == 0 || strlen(resources) + 1 >= sizeof F->resources) {
    pfc_fmu_log(F, PFC_FMU_ERROR, "logStatusError", "no usable resource location");
    pfc_fmu_delete(F);
    return 0;
  }
  snprintf(F->resources, sizeof F->resources, "%s", resources);
  if (!wire(F, &F->step, PFC_FMU_STEP_WORK, "pfc_step") || !wire(F, &F->init, pfc_init_work, "pfc_init") ||
      !wire(F, &F->reference, pfc_reference_work, "pfc_reference") ||
      !wire(F, &F->plant, plant_step_work, "plant_step") || !BIND_(F, PFC_FMU_STEP, "step", &F->step) ||
      !BIND(F, pfc_init, "init", &F->init) || !BIND(F, pfc_reference, "reference", &F->reference) ||
      !BIND(F, plant_step, "plant", &F->plant)) {
    pfc_fmu_delete(F);
    return 0;
  }
  {
    casadi_int i;
    for (i = 0; i < plant_step_n_in(); ++i)
      if (strcmp(plant_step_name_in(i), "theta_c") == 0) F->plant_theta_c = 1;
  }
  if (pfc_fmu_reset(F) != PFC_FMU_OK) {
    pfc_fmu_delete(F);
    return 0;
  }
  return F;
}

void pfc_fmu_delete(struct pfc_fmu *F) {
  if (F == 0) return;
  unwire(F, &F->step);
  unwire(F, &F->init);
  unwire(F, &F->reference);
  unwire(F, &F->plant);
  F->release(F);
}

int pfc_fmu_reset(struct pfc_fmu *F) {
  start_values(F);
  if (!load_path(F)) {
    F->state = PFC_ST_ERROR;
    return PFC_FMU_ERROR;
  }
  F->state = PFC_ST_INSTANTIATED;
  return PFC_FMU_OK;
}

int pfc_fmu_enter_init(struct pfc_fmu *F, double start_time) {
  if (F->state != PFC_ST_INSTANTIATED) return pfc_fmu_fail(F, "entering initialization mode");
  if (!isfinite(start_time)) return refuse(F, "start time %g is not finite", start_time);
  F->time = F->t_start = start_time;
  F->state = PFC_ST_INIT;
  return PFC_FMU_OK;
}

int pfc_fmu_exit_init(struct pfc_fmu *F) {
  const char *why;
  if (F->state != PFC_ST_INIT) return pfc_fmu_fail(F, "exiting initialization mode");
  if ((why = check_parameters(F)) != 0) return refuse(F, "initialisation refused: %s", why);
#if PFC_FMU_PLANT
  memcpy(F->q, F->q0, sizeof F->q);
  memcpy(F->dq, F->dq0, sizeof F->dq);
  memset(F->f_meas, 0, sizeof F->f_meas);
  memset(F->f_contact, 0, sizeof F->f_contact);
#else
  if (!all_finite(F->q, PFC_FMU_NQ)) return refuse(F, "initialisation needs a finite q");
#endif
  /* global initialisation (V-B 1) at the first q, as Controller.reset; a plant with a contact
   * parameter theta_c (the DELTA's notch) starts it at theta*_0, as Simulation.run; a plant
   * without one (an arm's plate) needs no controller function at all */
  if ((!PFC_FMU_PLANT || F->plant_theta_c) &&
      (pfc_init(F->init.arg, F->init.res, F->init.iw, F->init.w, 0) != 0 || F->init_status != 0.0))
    return refuse(F, "pfc_init failed at q = (%g, %g, %g): status %g", F->q[0],
                  PFC_FMU_NQ > 1 ? F->q[1 % PFC_FMU_NQ] : 0.0, PFC_FMU_NQ > 2 ? F->q[2 % PFC_FMU_NQ] : 0.0,
                  F->init_status);
  if (!PFC_FMU_PLANT || F->plant_theta_c) {
    memset(F->x, 0, sizeof F->x);  /* pfc_step_dc's torque sent starts at 0; pfc_step_vo: not started */
    memcpy(F->x, F->x0, sizeof F->x0);
    F->theta_c = F->x0[PFC_X_THETA_STAR];
  }
  memset(F->tau, 0, sizeof F->tau);
  memset(F->diag, 0, sizeof F->diag);
  memset(F->ref, 0, sizeof F->ref);
  F->status = 0.0;
  F->ticks = 0;
  F->dt = PFC_FMU_TS;
  F->state = PFC_ST_STEP;
  return PFC_FMU_OK;
}

#if PFC_FMU_PLANT
/* the held copy of an input: each non-finite entry replaced by 0 (PFC_PLANT_NONFINITE_INPUT) */
static unsigned int held(double *used, const double *input, int n) {
  unsigned int st = 0;
  int i;
  for (i = 0; i < n; ++i) {
    used[i] = isfinite(input[i]) ? input[i] : 0.0;
    if (!isfinite(input[i])) st |= PFC_PLANT_NONFINITE_INPUT;
  }
  return st;
}

static void tick(struct pfc_fmu *F) {
  unsigned int st = held(F->tau_used, F->tau, PFC_FMU_NQ) | held(F->f_ext_used, F->f_ext, PFC_FMU_NFEXT) |
                    held(F->f_noise_used, F->f_noise, PFC_FMU_NF);
  if (plant_step(F->plant.arg, F->plant.res, F->plant.iw, F->plant.w, 0) != 0 ||
      !all_finite(F->q_next, PFC_FMU_NQ) || !all_finite(F->dq_next, PFC_FMU_NQ) || !isfinite(F->theta_c_next) ||
      !all_finite(F->f_sensor_next, PFC_FMU_NF) || !all_finite(F->f_contact_next, PFC_FMU_NFEXT)) {
    st |= PFC_PLANT_NONFINITE_STATE;  /* hold the last finite state */
  } else {
    memcpy(F->q, F->q_next, sizeof F->q);
    memcpy(F->dq, F->dq_next, sizeof F->dq);
    memcpy(F->f_meas, F->f_sensor_next, sizeof F->f_meas);
    memcpy(F->f_contact, F->f_contact_next, sizeof F->f_contact);
    F->theta_c = F->theta_c_next;
  }
  F->status = (double)st;
  F->ticks += 1;
}
#else
static void tick(struct pfc_fmu *F) {
  int i;
  if (F->ref_source == 0.0) {  /* the reference generator of `pfcgen simulate`, t = k Ts since the start */
    F->t_ref = (double)F->ticks * PFC_FMU_TS;
    if (pfc_reference(F->reference.arg, F->reference.res, F->reference.iw, F->reference.w, 0) != 0)
      for (i = 0; i < PFC_FMU_NREF_IN; ++i) F->eta1_ref[i] = NAN;  /* flagged by pfc_step, safe output */
  } else {
    for (i = 0; i < PFC_FMU_NREF_IN; ++i) F->eta1_ref[i] = F->ref_in[i];
  }
  F->ref[PFC_REF_ETA1] = F->eta1_ref[0];
  F->ref[PFC_REF_DETA1] = F->eta1_ref[1];
  F->ref[PFC_REF_DDETA1] = F->eta1_ref[2];
  if (PFC_FMU_STEP(F->step.arg, F->step.res, F->step.iw, F->step.w, 0) != 0) {
    for (i = 0; i < PFC_FMU_NQ; ++i) F->tau[i] = 0.0;
    F->diag[PFC_DIAG_STATUS] = (double)PFC_STATUS_NUMERICAL;
  }
  for (i = 0; i < PFC_FMU_NQ; ++i) /* pfc_step never gives a NaN; should it ever, no force and a fault */
    if (!isfinite(F->tau[i])) {
      F->tau[i] = 0.0;
      F->diag[PFC_DIAG_STATUS] = (double)((unsigned int)F->diag[PFC_DIAG_STATUS] | PFC_STATUS_NUMERICAL);
    }
  memcpy(F->x, F->x_next, sizeof F->x);
  F->status = F->diag[PFC_DIAG_STATUS];
  F->ticks += 1;
}
#endif

int pfc_fmu_do_step(struct pfc_fmu *F, double t, double h) {
  double steps, now;
  long long n, i;
  if (F->state != PFC_ST_STEP) return pfc_fmu_fail(F, "doStep");
  steps = h / PFC_FMU_TS;
  n = (long long)(steps + 0.5);
  if (!(h > 0) || !isfinite(h) || n < 1 || fabs(h - (double)n * PFC_FMU_TS) > 1e-6 * PFC_FMU_TS)
    return refuse(F, "doStep refused: the communication step %.17g s is not a whole multiple of the fixed "
                  "internal step %g s", h, PFC_FMU_TS);
  if (n > PFC_FMU_MAX_TICKS) /* bounded work per call: a master's typo (h = 1e6 s) does not hang it */
    return refuse(F, "doStep refused: the communication step %.17g s is more than %d internal steps", h,
                  PFC_FMU_MAX_TICKS);
  /* the FMU keeps its own time t_start + k Ts (no drift); a master's t may carry the rounding of
   * t += h over a long run, but not a skipped or repeated step */
  now = F->t_start + (double)F->ticks * PFC_FMU_TS;
  if (!(fabs(t - now) <= 1e-2 * PFC_FMU_TS))
    return refuse(F, "doStep refused: it starts at t = %.17g s, but the FMU is at t = %.17g s", t, now);
  for (i = 0; i < n; ++i) tick(F);
  F->time = F->t_start + (double)F->ticks * PFC_FMU_TS;
  return PFC_FMU_OK;
}

int pfc_fmu_terminate(struct pfc_fmu *F) {
  if (F->state != PFC_ST_STEP && F->state != PFC_ST_INIT && F->state != PFC_ST_ERROR)
    return pfc_fmu_fail(F, "terminate");
  F->state = PFC_ST_TERMINATED;
  return PFC_FMU_OK;
}
