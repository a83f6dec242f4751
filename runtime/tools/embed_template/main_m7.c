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
static double row[PFC_LOG_SIZE];

int main(void) {
  const struct pfc_log_group *g;
  long k, n = PFC_M7_STEPS < PFC_RUN_STEPS ? PFC_M7_STEPS : PFC_RUN_STEPS;
  int j, rc = pfc_loop_init(&L, &pfc_run);
  if (rc) {
    printf("pfc_loop_init failed (%d) at %s\n", rc, L.error_name ? L.error_name : "-");
    return 1;
  }
  printf("k");
  for (g = pfc_log_groups; g->name; ++g) {
    if (g->count == 1) printf(",%s", g->name);
    for (j = 0; g->count > 1 && j < g->count; ++j) printf(",%s%d", g->name, j);
  }
  printf(",step_ns,plant_ns,wake_late_ns\n");
  for (k = 0; k < n; ++k) {
#ifdef PFC_RUN_DRIVE
    pfc_drive_measure(&pfc_run_drive, &L, k);
#endif
    if (pfc_loop_control(&L, k)) return 1;
#ifdef PFC_RUN_DRIVE
    pfc_drive_restore(&pfc_run_drive, &L);
#endif
    pfc_loop_record(&L, row);
    printf("%ld", k);
    for (j = 0; j < PFC_LOG_SIZE; ++j) {
      if (j == PFC_LOG_STATUS)
        printf(",%ld", (long)row[j]);
      else
        printf(",%.17g", row[j]);
    }
    printf(",0,0,0\n");
#ifdef PFC_RUN_DRIVE
    if (pfc_drive_actuate(&pfc_run_drive, &L, k)) return 1;
#endif
    if (pfc_loop_plant(&L, k)) return 1;
  }
  return 0;
}
