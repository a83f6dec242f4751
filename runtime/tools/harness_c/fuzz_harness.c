/* fuzz_harness.c - random inputs into the generated control step pfc_step of one robot.
 *
 * Built by runtime/harness.py with -I generated/<robot> together with that robot's
 * <robot>_functions.c, normally with -fsanitize=address,undefined; it uses only the generic
 * names of pfcgen.h (pfc_step, PFC_*) and finds its inputs by name, so the same file serves
 * every robot. Usage: fuzz_harness INPUTS CALLS SEED
 * INPUTS holds, as raw doubles, every input buffer of pfc_step (in its order) for each of
 * NTABLE valid operating points, preceded by NTABLE. Each call takes one operating point and
 * replaces entries of q, dq, f_meas, x, ref, p_ctrl and p_robot by random values (NaN, +-Inf,
 * huge, tiny, denormal, zero, wide uniform, small perturbations); one call in four continues
 * from the previous x_next instead (a carried state). The path tables (path_knots, path_arclen,
 * path_coeffs, path_info, and p_ctrl's force profile table f_profile) are disturbed in one call in
 * eight, like the measurements, and an
 * orientation table path_quat (m_r = 3) in another one in eight. Every output must be finite,
 * the status word an integer in [0, 2^16), |tau_i| <= tau_max_i where tau_max_i is a finite
 * positive value (one limit for every drive, or one per drive), and a non-finite or huge entry
 * of path_info (read by every step) must raise NONFINITE_INPUT.
 * -DPFC_FUZZ_STEP=pfc_step_vo (or another step of pfc_step's signature) fuzzes that one instead.
 * Prints one line of key=value results; exit code 0 when every call passed.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pfcgen.h"

/* the step under test: pfc_step, or -DPFC_FUZZ_STEP=pfc_step_vo (pfc_step_dc, pfc_step_vo_dc): the
 * same calls by its generic names */
#ifndef PFC_FUZZ_STEP
#define PFC_FUZZ_STEP pfc_step
#endif
#define FUZZ_CAT_(a, b) a##b
#define FUZZ_CAT(a, b) FUZZ_CAT_(a, b)
#define STEP_FN(what) FUZZ_CAT(PFC_FUZZ_STEP, what) /* e.g. pfc_step_vo_n_in */

#ifdef PFC_P_F_PROFILE
#define P_FUZZED(size) PFC_P_F_PROFILE /* p_ctrl before the force profile's table */
#else
#define P_FUZZED(size) (size)
#endif

/* tau_max holds one limit or one per drive; alpha_max follows it in the p_ctrl layout */
#define N_TAU_MAX (PFC_P_ALPHA_MAX - PFC_P_TAU_MAX)
typedef char tau_max_is_one_or_per_drive[(N_TAU_MAX == 1 || N_TAU_MAX == PFC_M) ? 1 : -1];

static const char* const FUZZED[] = {"q", "dq", "f_meas", "x", "ref", "p_ctrl", "p_robot"};
#define N_FUZZED (sizeof FUZZED / sizeof FUZZED[0])
static const char* const TABLES[] = {"path_knots", "path_arclen", "path_coeffs", "path_info"};
#define N_TABLES (sizeof TABLES / sizeof TABLES[0])
#define BIG 1e150 /* codegen/step.py: |v| <= BIG counts as finite */

static uint64_t rng_state = 88172645463325252ULL;
static uint64_t rnd(void) { /* xorshift64* */
  rng_state ^= rng_state >> 12; rng_state ^= rng_state << 25; rng_state ^= rng_state >> 27;
  return rng_state * 2685821657736338717ULL;
}
static double uni(void) { return (double)(rnd() >> 11) * (1.0 / 9007199254740992.0); }

static double special(double nominal) {
  static const double table[] = {0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-17, 1e300, -1e300, 1e150, -1e150,
                                 1e20, -1e20, 1e6, -1e6, 1.0, -1.0};
  switch (rnd() % 8) {
    case 0: return NAN;
    case 1: return (rnd() & 1) ? INFINITY : -INFINITY;
    case 2: return table[rnd() % (sizeof table / sizeof table[0])];
    case 3: return (uni() - 0.5) * 2e3;                     /* wide uniform */
    case 4: return nominal * (1 + 1e-3 * (uni() - 0.5));    /* small relative perturbation */
    case 5: return nominal + (uni() - 0.5) * 0.2;           /* moderate absolute perturbation */
    case 6: return -nominal;
    default: return nominal * pow(10.0, (uni() - 0.5) * 40); /* scaled by 1e-20 .. 1e20 */
  }
}

static casadi_int input_index(const char* name) { /* -1 if pfc_step has no such input */
  for (casadi_int i = 0; i < STEP_FN(_n_in)(); ++i)
    if (strcmp(STEP_FN(_name_in)(i), name) == 0) return i;
  return -1;
}

static casadi_int output_index(const char* name) {
  for (casadi_int i = 0; i < STEP_FN(_n_out)(); ++i)
    if (strcmp(STEP_FN(_name_out)(i), name) == 0) return i;
  fprintf(stderr, "pfc_step has no output %s\n", name);
  exit(2);
}

int main(int argc, char** argv) {
  if (argc < 4) { fprintf(stderr, "usage: %s INPUTS CALLS SEED\n", argv[0]); return 2; }
  long calls = atol(argv[2]);
  rng_state ^= (uint64_t)atoll(argv[3]) * 0x9E3779B97F4A7C15ULL;
  FILE* fp = fopen(argv[1], "rb");
  if (!fp) { perror(argv[1]); return 2; }
  double nt_d;
  if (fread(&nt_d, sizeof nt_d, 1, fp) != 1) return 2;
  int ntab = (int)nt_d;
  casadi_int n_in = STEP_FN(_n_in)(), n_out = STEP_FN(_n_out)();
  casadi_int sz[32], szo[8];
  int fuzzed[32] = {0};
  if (n_in > 32 || n_out > 8) { fprintf(stderr, "pfc_step has more than 32 inputs or 8 outputs\n"); return 2; }
  for (size_t k = 0; k < N_FUZZED; ++k) {
    casadi_int i = input_index(FUZZED[k]);
    if (i < 0) { fprintf(stderr, "pfc_step has no input %s\n", FUZZED[k]); return 2; }
    fuzzed[i] = 1;
  }
  int table[32] = {0};
  for (size_t k = 0; k < N_TABLES; ++k) {
    casadi_int i = input_index(TABLES[k]);
    if (i < 0) { fprintf(stderr, "pfc_step has no input %s\n", TABLES[k]); return 2; }
    table[i] = 1;
  }
  casadi_int i_x = input_index("x"), i_p = input_index("p_ctrl"), i_quat = input_index("path_quat");
  casadi_int i_info = input_index("path_info");
  casadi_int o_tau = output_index("tau"), o_x = output_index("x_next"), o_diag = output_index("diag");
  for (casadi_int i = 0; i < n_in; ++i) { const casadi_int* sp = STEP_FN(_sparsity_in)(i); sz[i] = sp[0] * sp[1]; }
  for (casadi_int i = 0; i < n_out; ++i) { const casadi_int* sp = STEP_FN(_sparsity_out)(i); szo[i] = sp[0] * sp[1]; }
  double** base = malloc(sizeof(double*) * (size_t)(ntab * n_in));
  for (int t = 0; t < ntab; ++t)
    for (casadi_int i = 0; i < n_in; ++i) {
      base[t * n_in + i] = malloc(sizeof(double) * (size_t)sz[i]);
      if (fread(base[t * n_in + i], sizeof(double), (size_t)sz[i], fp) != (size_t)sz[i]) { fprintf(stderr, "short input\n"); return 2; }
    }
  fclose(fp);
  double* in[32]; double* out[8];
  for (casadi_int i = 0; i < n_in; ++i) in[i] = malloc(sizeof(double) * (size_t)sz[i]);
  for (casadi_int i = 0; i < n_out; ++i) out[i] = malloc(sizeof(double) * (size_t)szo[i]);
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  STEP_FN(_work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const double** arg = malloc(sizeof(double*) * (size_t)sz_arg);
  double** res = malloc(sizeof(double*) * (size_t)sz_res);
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)(sz_iw > 0 ? sz_iw : 1));
  double* w = malloc(sizeof(double) * (size_t)(sz_w > 0 ? sz_w : 1));
  long bad = 0, faults = 0, carried = 0, quat_fuzzed = 0, tables_fuzzed = 0, info_bad = 0, hist[16] = {0};
  double tau_abs_max = 0;
  int have_prev = 0;
  for (long k = 0; k < calls; ++k) {
    int t = (int)(rnd() % (uint64_t)ntab);
    int carry = have_prev && (rnd() % 4 == 0);
    for (casadi_int i = 0; i < n_in; ++i) {
      if (i == i_x && carry) { memcpy(in[i_x], out[o_x], sizeof(double) * (size_t)sz[i_x]); ++carried; continue; }
      memcpy(in[i], base[t * n_in + i], sizeof(double) * (size_t)sz[i]);
    }
    int quat = i_quat >= 0 && rnd() % 8 == 0;
    int tables = rnd() % 8 == 0;
    quat_fuzzed += quat;
    tables_fuzzed += tables;
    /* how many entries to disturb: mostly few, sometimes all of them */
    int mode = (int)(rnd() % 4);
    for (casadi_int i = 0; i < n_in; ++i) {
      if (!fuzzed[i] && !(quat && i == i_quat) && !(tables && table[i])) continue;
      /* p_ctrl's force profile table (its end, read one segment at a time) goes with the path tables */
      casadi_int n = (i == i_p && !tables) ? P_FUZZED(sz[i]) : sz[i];
      for (casadi_int j = 0; j < n; ++j) {
        int hit = mode == 0 ? (rnd() % 64 == 0) : mode == 1 ? (rnd() % 8 == 0) : mode == 2 ? (rnd() % 2 == 0) : 1;
        if (hit) in[i][j] = special(in[i][j]);
      }
    }
    for (casadi_int i = 0; i < n_in; ++i) arg[i] = in[i];
    for (casadi_int i = 0; i < n_out; ++i) res[i] = out[i];
    if (PFC_FUZZ_STEP(arg, res, iw, w, 0) != 0) { ++bad; continue; }
    int ok = 1;
    for (casadi_int i = 0; i < n_out; ++i)
      for (casadi_int j = 0; j < szo[i]; ++j) ok &= isfinite(out[i][j]) != 0;
    double st = out[o_diag][PFC_DIAG_STATUS];
    ok &= st >= 0 && st < 65536 && st == floor(st);
    int info_finite = 1;
    for (casadi_int j = 0; j < sz[i_info]; ++j) info_finite &= fabs(in[i_info][j]) <= BIG;
    if (!info_finite) {
      ++info_bad;
      ok &= ((unsigned)st & PFC_STATUS_NONFINITE_INPUT) != 0; /* path_info is read by every step */
    }
    const double* tau = out[o_tau];
#ifdef PFC_P_TORQUE_INTERFACE
    /* an interface that adds g(q) (and friction) itself gets tau_sat - g: the bound tau_max holds
     * for the full torque, which the harness cannot rebuild; for those calls finiteness only */
    int full_torque = !(in[i_p][PFC_P_TORQUE_INTERFACE] > 0.5);
#else
    int full_torque = 1;
#endif
    for (int j = 0; j < PFC_M; ++j) {
      double tmax = in[i_p][PFC_P_TAU_MAX + (N_TAU_MAX == 1 ? 0 : j)];
      if (full_torque && isfinite(tmax) && fabs(tmax) < 1e150 && tmax > 0) ok &= fabs(tau[j]) <= tmax;
      if (isfinite(tau[j]) && fabs(tau[j]) > tau_abs_max) tau_abs_max = fabs(tau[j]);
    }
    if (!ok) {
      if (bad < 5) fprintf(stderr, "call %ld: non-finite or out-of-range output\n", k);
      ++bad;
    }
    if (ok) {
      unsigned s = (unsigned)st;
      for (int b = 0; b < 16; ++b) hist[b] += (s >> b) & 1u;
      faults += (s & PFC_STATUS_FAULT_MASK) != 0;
    }
    have_prev = ok;
  }
  printf("robot=%s calls=%ld bad=%ld faults=%ld carried=%ld quat_fuzzed=%ld tables_fuzzed=%ld info_nonfinite=%ld "
         "tau_abs_max=%.6g", PFC_ROBOT_NAME, calls, bad, faults, carried, quat_fuzzed, tables_fuzzed, info_bad,
         tau_abs_max);
  for (int b = 0; b < 16; ++b) if (hist[b]) printf(" bit%d=%ld", b, hist[b]);
  printf("\n");
  for (casadi_int i = 0; i < n_in; ++i) free(in[i]);
  for (casadi_int i = 0; i < n_out; ++i) free(out[i]);
  for (int i = 0; i < ntab * n_in; ++i) free(base[i]);
  free(base); free(arg); free(res); free(iw); free(w);
  return bad ? 1 : 0;
}
