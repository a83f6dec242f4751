/* main_m7.c - the pfcgen closed loop on a Cortex-M7 (bare metal, double-precision FPU),
 * printing the log through semihosting (newlib rdimon). Runs under
 *   qemu-system-arm -M mps2-an500 -nographic -semihosting-config enable=on,target=native -kernel pfc_m7.elf
 * The rows have the columns of main.c's CSV (timing columns 0: QEMU does not model time).
 */
#include <stdio.h>

#include "pfc_loop.h"
#include "run_data.h"

#ifndef PFC_M7_STEPS
#define PFC_M7_STEPS 100
#endif

static struct pfc_loop L;

static void row(long k) {
  int i;
  printf("%ld,%.17g", k, L.t);
  for (i = 0; i < 3; ++i) printf(",%.17g", L.q[i]);
  for (i = 0; i < 3; ++i) printf(",%.17g", L.dq[i]);
  for (i = 0; i < 3; ++i) printf(",%.17g", L.tau[i]);
  printf(",%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", L.diag[PFC_DIAG_THETA_STAR], L.diag[PFC_DIAG_ETA1],
         L.diag[PFC_DIAG_XI1], L.diag[PFC_DIAG_XI3], L.eta1_ref[0], L.diag[PFC_DIAG_ALPHA]);
  for (i = 0; i < 3; ++i) printf(",%.17g", L.f_sensor[i]);
  printf(",%ld,0,0,0\n", (long)L.diag[PFC_DIAG_STATUS]);
}

int main(void) {
  long k, n = PFC_M7_STEPS < PFC_RUN_STEPS ? PFC_M7_STEPS : PFC_RUN_STEPS;
  int rc = pfc_loop_init(&L);
  if (rc) {
    printf("pfc_loop_init failed (%d)\n", rc);
    return 1;
  }
  printf("k,t,q0,q1,q2,dq0,dq1,dq2,tau0,tau1,tau2,theta,eta1,xi1,xi3,eta1_ref,alpha,f_meas0,f_meas1,f_meas2,"
         "status,step_ns,plant_ns,wake_late_ns\n");
  for (k = 0; k < n; ++k) {
    if (pfc_loop_control(&L, k)) return 1;
    row(k);
    if (pfc_loop_plant(&L, k)) return 1;
  }
  return 0;
}
