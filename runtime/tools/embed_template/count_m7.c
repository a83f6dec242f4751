/* count_m7.c - the instructions of one pfc_step on the Cortex-M7 build (bare metal, semihosting).
 * Run under QEMU with one instruction per nanosecond of virtual time:
 *   qemu-system-arm -M mps2-an500 -icount shift=0 -nographic -semihosting-config enable=on,target=native
 *     -kernel pfc_count_m7.elf
 * The closed loop of run_data runs to step PFC_COUNT_AT (the free-space run at t = 1.5 s, as
 * `pfcgen bench`); there SysTick is read around PFC_COUNT_REPEAT calls of pfc_step on that step's
 * inputs. A loop of known length calibrates SysTick ticks per instruction, and an empty timed
 * loop the overhead. Prints `pfc_step_instructions N` and `pfc_reference_instructions N`.
 */
#include <stdio.h>
#include <string.h>

#include "pfc_loop.h"
#include "run_data.h"

#ifndef PFC_COUNT_AT
#define PFC_COUNT_AT 1500
#endif
#ifndef PFC_COUNT_REPEAT
#define PFC_COUNT_REPEAT 32
#endif

#define SYST_CSR (*(volatile unsigned long *)0xE000E010UL)
#define SYST_RVR (*(volatile unsigned long *)0xE000E014UL)
#define SYST_CVR (*(volatile unsigned long *)0xE000E018UL)
#define CALIBRATION_LOOPS 100000UL /* two instructions each (subs, bne) */

static struct pfc_loop L;
static double x_saved[PFC_X_SIZE];

static unsigned long now(void) { return SYST_CVR; } /* counts down, 24 bits */
static unsigned long ticks(unsigned long t0, unsigned long t1) { return (t0 - t1) & 0xFFFFFFUL; }

static void spin(unsigned long n) {
  __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n) : : "cc");
}

static unsigned long timed_steps(int repeat) {
  unsigned long t0 = now();
  int r;
  for (r = 0; r < repeat; ++r) (void)PFC_LOOP_STEP_FN(L.step_arg, L.step_res, L.step_iw, L.step_w, 0);
  return ticks(t0, now());
}

static unsigned long timed_reference(int repeat) {
  unsigned long t0 = now();
  int r;
  for (r = 0; r < repeat; ++r) (void)pfc_reference(L.ref_arg, L.ref_res, L.ref_iw, L.ref_w, 0);
  return ticks(t0, now());
}

int main(void) {
  long k, at = PFC_COUNT_AT < PFC_RUN_STEPS ? PFC_COUNT_AT : PFC_RUN_STEPS - 1;
  unsigned long t0, cal, empty, steps, refs;
  double per_tick;
  if (pfc_loop_init(&L, &pfc_run)) return 1;
  for (k = 0; k < at; ++k)
    if (pfc_loop_control(&L, k) || pfc_loop_plant(&L, k)) return 1;
  memcpy(x_saved, L.x, sizeof x_saved);
  if (pfc_loop_control(&L, at)) return 1;
  memcpy(L.x, x_saved, sizeof x_saved); /* step `at` again, on its own inputs */
  SYST_RVR = 0xFFFFFFUL;
  SYST_CVR = 0;
  SYST_CSR = 5; /* enabled, processor clock, no interrupt */
  t0 = now();
  spin(CALIBRATION_LOOPS);
  cal = ticks(t0, now());
  per_tick = 2.0 * CALIBRATION_LOOPS / (double)cal;
  empty = timed_steps(0);
  steps = timed_steps(PFC_COUNT_REPEAT);
  refs = timed_reference(PFC_COUNT_REPEAT);
  printf("instructions_per_tick %.3f\n", per_tick);
  printf("pfc_step_instructions %.0f\n", (double)(steps - empty) * per_tick / PFC_COUNT_REPEAT);
  printf("pfc_reference_instructions %.0f\n", (double)(refs - empty) * per_tick / PFC_COUNT_REPEAT);
  printf("status %ld\n", (long)L.diag[PFC_DIAG_STATUS]);
  return 0;
}
