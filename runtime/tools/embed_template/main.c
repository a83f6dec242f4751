/* main.c - the pfcgen closed loop on Linux: a periodic 1 kHz loop (clock_nanosleep on
 * CLOCK_MONOTONIC with TIMER_ABSTIME) that calls the generated reference, controller step
 * and plant each period, times them, and writes the log as CSV after the loop.
 *
 *   ./pfc_loop [-o log.csv] [-n steps] [--fast] [--rt] [-q]
 *
 * --fast  no sleeping: run the periods back to back (tests, comparisons)
 * --rt    SCHED_FIFO priority 80 and mlockall (needs CAP_SYS_NICE / root; a warning otherwise)
 * Where the run has encoders and drives (run_data.h defines PFC_RUN_DRIVE), pfc_drive.c stands
 * between the plant and the step as in `pfcgen simulate`; on a robot its own encoders do.
 * Every buffer is static; nothing is allocated.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "pfc_loop.h"
#include "run_data.h"

#define NS_PER_S 1000000000LL



static struct pfc_loop L;
static double log_rows[PFC_RUN_STEPS][PFC_LOG_SIZE];
static long long step_ns[PFC_RUN_STEPS], plant_ns[PFC_RUN_STEPS], wake_ns[PFC_RUN_STEPS],
    late_ns[PFC_RUN_STEPS], scratch[PFC_RUN_STEPS];

static long long ns_of(const struct timespec *t) { return (long long)t->tv_sec * NS_PER_S + t->tv_nsec; }

static void add_ns(struct timespec *t, long long ns) {
  long long v = ns_of(t) + ns;
  t->tv_sec = (time_t)(v / NS_PER_S);
  t->tv_nsec = (long)(v % NS_PER_S);
}

static int cmp_ll(const void *a, const void *b) {
  long long x = *(const long long *)a, y = *(const long long *)b;
  return (x > y) - (x < y);
}

/* min, median, p99 (nearest rank) and max of v[0..n-1], in microseconds */
static void print_stats(const char *name, const long long *v, long n, const char *what) {
  long i, i99;
  if (n <= 0) return;
  for (i = 0; i < n; ++i) scratch[i] = v[i];
  qsort(scratch, (size_t)n, sizeof scratch[0], cmp_ll);
  i99 = (long)((99 * n + 99) / 100) - 1;
  printf("%-14s min %9.3f  median %9.3f  p99 %9.3f  max %9.3f  us  (%s)\n", name, scratch[0] / 1e3,
         (n % 2 ? scratch[n / 2] : (scratch[n / 2 - 1] + scratch[n / 2]) / 2) / 1e3, scratch[i99] / 1e3,
         scratch[n - 1] / 1e3, what);
}

static int write_csv(const char *path, long n) {
  FILE *f = fopen(path, "w");
  const struct pfc_log_group *g;
  long k;
  int j;
  if (!f) {
    perror(path);
    return 1;
  }
  fprintf(f, "k");
  for (g = pfc_log_groups; g->name; ++g) {
    if (g->count == 1) fprintf(f, ",%s", g->name);
    for (j = 0; g->count > 1 && j < g->count; ++j) fprintf(f, ",%s%d", g->name, j);
  }
  fprintf(f, ",step_ns,plant_ns,wake_late_ns\n");
  for (k = 0; k < n; ++k) {
    fprintf(f, "%ld", k);
    for (j = 0; j < PFC_LOG_SIZE; ++j) {
      if (j == PFC_LOG_STATUS)
        fprintf(f, ",%ld", (long)log_rows[k][j]);
      else
        fprintf(f, ",%.17g", log_rows[k][j]);
    }
    fprintf(f, ",%lld,%lld,%lld\n", step_ns[k], plant_ns[k], late_ns[k]);
  }
  if (fclose(f) != 0) {
    perror(path);
    return 1;
  }
  return 0;
}

static void usage(const char *prog) {
  fprintf(stderr, "usage: %s [-o log.csv] [-n steps (<= %d)] [--fast] [--rt] [-q]\n", prog, PFC_RUN_STEPS);
}

int main(int argc, char **argv) {
  const char *out = "log.csv";
  long n = PFC_RUN_STEPS, k, overruns = 0;
  int fast = 0, rt = 0, quiet = 0, i, rc;
  unsigned status_any = 0;
  const long long period = (long long)(PFC_RUN_TS * 1e9 + 0.5);
  struct timespec next, t0, t1, t2;

  for (i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "-o") && i + 1 < argc) {
      out = argv[++i];
    } else if (!strcmp(argv[i], "-n") && i + 1 < argc) {
      char *end;
      n = strtol(argv[++i], &end, 10);
      if (*end || n < 1 || n > PFC_RUN_STEPS) {
        usage(argv[0]);
        return 2;
      }
    } else if (!strcmp(argv[i], "--fast")) {
      fast = 1;
    } else if (!strcmp(argv[i], "--rt")) {
      rt = 1;
    } else if (!strcmp(argv[i], "-q")) {
      quiet = 1;
    } else {
      usage(argv[0]);
      return 2;
    }
  }
  if (rt) {
    struct sched_param sp;
    sp.sched_priority = 80;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0) perror("warning: sched_setscheduler(SCHED_FIFO)");
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) perror("warning: mlockall");
  }
  rc = pfc_loop_init(&L, &pfc_run);
  if (rc) {
    fprintf(stderr, "pfc_loop_init failed (%d) at %s, init status %g\n", rc, L.error_name ? L.error_name : "-",
            L.init_status ? L.init_status[0] : 0.0);
    return 1;
  }

  clock_gettime(CLOCK_MONOTONIC, &next);
  add_ns(&next, period);
  for (k = 0; k < n; ++k) {
    if (!fast) {
      while ((rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL)) == EINTR) {
      }
      if (rc) {
        fprintf(stderr, "clock_nanosleep: %s\n", strerror(rc));
        return 1;
      }
    }
#ifdef PFC_RUN_DRIVE
    pfc_drive_measure(&pfc_run_drive, &L, k);  /* the encoders' q and the velocity estimate into L */
#endif
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (pfc_loop_control(&L, k)) {
      fprintf(stderr, "control step %ld failed\n", k);
      return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
#ifdef PFC_RUN_DRIVE
    pfc_drive_restore(&pfc_run_drive, &L);  /* the plant's q, dq back: they are logged */
#endif
    pfc_loop_record(&L, log_rows[k]);
#ifdef PFC_RUN_DRIVE
    if (pfc_drive_actuate(&pfc_run_drive, &L, k)) {  /* the delayed, rate-limited torque the plant gets */
      fprintf(stderr, "drive %ld failed\n", k);
      return 1;
    }
#endif
    if (pfc_loop_plant(&L, k)) {
      fprintf(stderr, "plant step %ld failed\n", k);
      return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t2);
    wake_ns[k] = ns_of(&t0);
    late_ns[k] = fast ? 0 : ns_of(&t0) - ns_of(&next);
    step_ns[k] = ns_of(&t1) - ns_of(&t0);
    plant_ns[k] = ns_of(&t2) - ns_of(&t1);
    status_any |= (unsigned)L.diag[PFC_DIAG_STATUS];
    add_ns(&next, period);
    if (!fast && ns_of(&t2) > ns_of(&next)) ++overruns;  /* this period's work ran past the next wake-up */
  }

  if (!quiet) {
    printf("pfc_loop: %s, %s, %ld steps, Ts = %g s, %s\n", PFC_ROBOT_NAME, PFC_RUN_EXPERIMENT, n, PFC_RUN_TS,
           fast ? "--fast (no sleeping)" : "periodic (clock_nanosleep CLOCK_MONOTONIC TIMER_ABSTIME)");
    print_stats("control_step", step_ns, n, "pfc_reference + pfc_step");
    print_stats("plant_step", plant_ns, n, "simulated robot, not part of the controller");
    if (!fast && n > 1) {
      for (k = 1; k < n; ++k) scratch[k - 1] = wake_ns[k] - wake_ns[k - 1] - period;
      for (k = 0; k < n - 1; ++k) wake_ns[k] = scratch[k];
      print_stats("period_jitter", wake_ns, n - 1, "wake-up interval minus Ts");
      print_stats("wake_latency", late_ns, n, "wake-up time minus scheduled time");
      printf("overruns       %ld\n", overruns);
    }
    printf("status_any     0x%x\n", status_any);
    printf("final          eta1 %.17g  xi1 %.3e  xi3 %.3e\n", L.diag[PFC_DIAG_ETA1], L.diag[PFC_DIAG_XI1],
           L.diag[PFC_DIAG_XI3]);
  }
  return write_csv(out, n);
}
