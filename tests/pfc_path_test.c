/* pfc_path_test.c - tests/test_path_changes.py compiles this against runtime/engine/c/pfc_path.c
 * and a data header it writes (pfc_path_test_data.h: tables from runtime/path.py in exact hex
 * floats). Checks that pfc_path_extend / _drop / _copy give Path.extend / drop_before / another
 * path's table bit for bit, that refused calls leave the table as it was, that swap_state and
 * the ambiguity test agree with Controller.set_path, and that 10,000 cycles of extend + drop (an
 * endless stream in a fixed table) never allocate: malloc, calloc, realloc and free are wrapped
 * (-Wl,--wrap=...) and counted while the functions run. Prints "ok <checks> allocations <n>". */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pfc_path.h"
#include "pfc_path_test_data.h"

static long allocations = 0;
static int counting = 0;
void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t m);
void *__real_realloc(void *p, size_t n);
void __real_free(void *p);
void *__wrap_malloc(size_t n) { allocations += counting; return __real_malloc(n); }
void *__wrap_calloc(size_t n, size_t m) { allocations += counting; return __real_calloc(n, m); }
void *__wrap_realloc(void *p, size_t n) { allocations += counting; return __real_realloc(p, n); }
void __wrap_free(void *p) { allocations += counting && p != 0; __real_free(p); }

#define NQ (T_HAS_QUAT ? PFC_PATH_NQUAT * T_NSEG_MAX : 1)
static double knots[T_NSEG_MAX + 1], arclen[T_NSEG_MAX + 1], coeffs[PFC_PATH_NCOEF * T_NSEG_MAX], info[5], quat[NQ];
static double s_knots[T_NSEG_MAX + 1], s_arclen[T_NSEG_MAX + 1], s_coeffs[PFC_PATH_NCOEF * T_NSEG_MAX], s_info[5],
    s_quat[NQ];
static struct pfc_path_table live = {knots, arclen, coeffs, info, T_HAS_QUAT ? quat : 0, T_NSEG_MAX};
static struct pfc_path_table spare = {s_knots, s_arclen, s_coeffs, s_info, T_HAS_QUAT ? s_quat : 0, T_NSEG_MAX};
static int checks = 0, failures = 0;

#define CHECK(cond, what)                                   \
  do {                                                      \
    ++checks;                                               \
    if (!(cond)) {                                          \
      ++failures;                                           \
      fprintf(stderr, "FAILED line %d: %s\n", __LINE__, what); \
    }                                                       \
  } while (0)

static void load(const double *k, const double *a, const double *c, const double *i, const double *q) {
  memcpy(knots, k, sizeof knots);
  memcpy(arclen, a, sizeof arclen);
  memcpy(coeffs, c, sizeof coeffs);
  memcpy(info, i, sizeof info);
  if (T_HAS_QUAT) memcpy(quat, q, sizeof quat);
}

static int equals(const double *k, const double *a, const double *c, const double *i, const double *q) {
  return memcmp(knots, k, sizeof knots) == 0 && memcmp(arclen, a, sizeof arclen) == 0 &&
         memcmp(coeffs, c, sizeof coeffs) == 0 && memcmp(info, i, sizeof info) == 0 &&
         (!T_HAS_QUAT || memcmp(quat, q, sizeof quat) == 0);
}

int main(void) {
  int rc, dropped, i, k, n, keep;
  double x[T_X_SIZE];

  counting = 1;
  /* extend: the rows of Path.extend give Path.extend's table */
  load(A_knots, A_arclen, A_coeffs, A_info, A_quat);
  rc = pfc_path_extend(&live, T_theta_star, B_first, B_n_new, B_knots, B_arclen, B_coeffs, T_HAS_QUAT ? B_quat : 0);
  CHECK(rc == 0, "extend returns 0");
  CHECK(equals(Bt_knots, Bt_arclen, Bt_coeffs, Bt_info, Bt_quat), "extend == Path.extend(...).table()");
  /* drop: == Path.drop_before(theta, keep).table() */
  rc = pfc_path_drop(&live, T_theta_drop, T_keep, &dropped);
  CHECK(rc == 0 && dropped == T_dropped, "drop returns 0 and the count");
  CHECK(equals(C_knots, C_arclen, C_coeffs, C_info, C_quat), "drop == Path.drop_before(...).table()");
  /* refused: nothing changes */
  rc = pfc_path_extend(&live, C_knots[pfc_path_n_seg(&live) - 1], pfc_path_n_seg(&live) - 1, 1, B_knots, B_arclen,
                       B_coeffs, T_HAS_QUAT ? B_quat : 0);
  CHECK(rc == PFC_PATH_E_IN_USE, "extend replacing the segment of theta* is refused");
  rc = pfc_path_extend(&live, C_knots[0], 1, T_NSEG_MAX, B_knots, B_arclen, B_coeffs, T_HAS_QUAT ? B_quat : 0);
  CHECK(rc == PFC_PATH_E_FULL, "extend beyond NSEG_MAX is refused");
  rc = pfc_path_extend(&live, C_knots[0], pfc_path_n_seg(&live), B_n_new, B_knots, B_arclen, B_coeffs,
                       T_HAS_QUAT ? B_quat : 0);
  CHECK(rc == PFC_PATH_E_TABLE, "rows that do not join the table are refused");
  CHECK(equals(C_knots, C_arclen, C_coeffs, C_info, C_quat), "refused calls leave the table");
  /* swap, the table: copy a prepared one after checking it */
  memcpy(s_knots, D_knots, sizeof s_knots);
  memcpy(s_arclen, D_arclen, sizeof s_arclen);
  memcpy(s_coeffs, D_coeffs, sizeof s_coeffs);
  memcpy(s_info, D_info, sizeof s_info);
  if (T_HAS_QUAT) memcpy(s_quat, D_quat, sizeof s_quat);
  s_knots[1] = s_knots[0]; /* a broken table first */
  CHECK(pfc_path_copy(&live, &spare) == PFC_PATH_E_TABLE, "copy refuses a table whose knots do not increase");
  CHECK(equals(C_knots, C_arclen, C_coeffs, C_info, C_quat), "a refused copy leaves the table");
  s_knots[1] = D_knots[1];
  CHECK(pfc_path_copy(&live, &spare) == 0 && equals(D_knots, D_arclen, D_coeffs, D_info, D_quat), "copy");
  CHECK(pfc_path_extend(&live, D_knots[0], 1, 1, D_knots + 1, D_arclen + 1, D_coeffs, T_HAS_QUAT ? D_quat : 0) ==
            (D_info[PFC_PATH_INFO_CLOSED] > 0.5 ? PFC_PATH_E_CLOSED : PFC_PATH_E_IN_USE),
        "extend of the swapped-in path: closed paths are refused");
  /* swap, the state: == Controller.set_path */
  for (k = 0; k < T_N_SWAP; ++k) {
    memcpy(x, S_x_old[k], sizeof x);
    rc = pfc_path_swap_state(x, T_X_SIZE, S_x0[k], S_e_par[k], S_policy[k]);
    CHECK(rc == S_keep[k], "swap_state: frame continued or re-initialised as set_path");
    CHECK(memcmp(x, S_x_new[k], sizeof x) == 0, "swap_state == Controller.set_path's state");
  }
  CHECK(pfc_path_swap_verdict(0.0, 0.3, 0.0, 0x30fUL, 0.9) == 0, "verdict: accepted");
  CHECK(pfc_path_swap_verdict(0.0, 0.95, 0.0, 0x30fUL, 0.9) == PFC_PATH_E_OUTSIDE, "verdict: alpha >= alpha_max");
  CHECK(pfc_path_swap_verdict(0.0, 0.3, 8.0, 0x30fUL, 0.9) == PFC_PATH_E_OUTSIDE, "verdict: a fault bit");
  CHECK(pfc_path_swap_verdict(16.0, 0.3, 0.0, 0x30fUL, 0.9) == PFC_PATH_E_INIT, "verdict: pfc_init failed");
  /* ambiguity: == Controller.set_path's test (Path.projection_candidates) */
  load(A_knots, A_arclen, A_coeffs, A_info, A_quat);
  memcpy(s_knots, H_knots, sizeof s_knots);
  memcpy(s_arclen, H_arclen, sizeof s_arclen);
  memcpy(s_coeffs, H_coeffs, sizeof s_coeffs);
  memcpy(s_info, H_info, sizeof s_info);
  for (k = 0; k < T_N_AMB; ++k)
    CHECK(pfc_path_ambiguous(&spare, Y_amb[k], T_margin, 32) == Y_expected[k], "ambiguity as Python");

  /* an endless stream: 10,000 x (append one straight segment behind the end, drop the passed) */
  load(A_knots, A_arclen, A_coeffs, A_info, A_quat);
  keep = 2;
  for (i = 0; i < 10000; ++i) {
    double row_k[2], row_a[2], row_c[PFC_PATH_NCOEF], row_q[PFC_PATH_NQUAT], theta;
    int a, j;
    n = pfc_path_n_seg(&live);
    theta = 0.5 * (knots[n - 1] + knots[n]); /* theta* in the last segment: only appending is allowed */
    row_k[0] = knots[n];
    row_k[1] = knots[n] + 0.01;
    row_a[0] = arclen[n];
    row_a[1] = arclen[n] + 0.01;
    for (a = 0; a < 3; ++a) { /* a straight piece from the end, along x */
      double end = 0.0, u = knots[n] - knots[n - 1];
      for (j = 4; j >= 0; --j) end = end * u + coeffs[PFC_PATH_NCOEF * (n - 1) + 5 * a + j];
      row_c[5 * a] = end;
      row_c[5 * a + 1] = a == 0 ? 1.0 : 0.0;
      row_c[5 * a + 2] = row_c[5 * a + 3] = row_c[5 * a + 4] = 0.0;
    }
    for (j = 0; j < PFC_PATH_NQUAT; ++j) row_q[j] = j % 5 == 0 && j / 5 == 3 ? 1.0 : 0.0;
    rc = pfc_path_extend(&live, theta, n, 1, row_k, row_a, row_c, T_HAS_QUAT ? row_q : 0);
    if (rc != 0) break;
    rc = pfc_path_drop(&live, theta, keep, &dropped);
    if (rc != 0 || pfc_path_n_seg(&live) > A_info[0] + 1) break;
  }
  CHECK(i == 10000, "10,000 extensions and drops in a bounded table");
  CHECK(pfc_path_n_seg(&live) == keep + 2, "the window holds keep + 2 segments");
  CHECK(info[PFC_PATH_INFO_THETA_END] == knots[pfc_path_n_seg(&live)] && knots[0] < knots[1], "a valid table at the end");
  counting = 0;
  {  /* a bad n_seg in path_info: an index into the table, never past it (no out-of-range cast) */
    double kept = info[PFC_PATH_INFO_N_SEG], nan = 0.0;
    nan = nan / nan;
    info[PFC_PATH_INFO_N_SEG] = 1e300;
    CHECK(pfc_path_n_seg(&live) == T_NSEG_MAX, "n_seg 1e300: the table's nseg_max");
    info[PFC_PATH_INFO_N_SEG] = nan;
    CHECK(pfc_path_n_seg(&live) == 0, "n_seg NaN: none");
    info[PFC_PATH_INFO_N_SEG] = 2.5;
    CHECK(pfc_path_n_seg(&live) == 2, "n_seg 2.5: its integer part, as the generated lookup");
    info[PFC_PATH_INFO_N_SEG] = kept;
  }
  printf("ok %d allocations %ld theta_end %.6f eta1_end %.6f\n", checks - failures, allocations,
         info[PFC_PATH_INFO_THETA_END], arclen[pfc_path_n_seg(&live)]);
  return failures != 0 || allocations != 0;
}
