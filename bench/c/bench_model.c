/* Time sm_inverse_dynamics + sm_zmp (two calls), sm_id_zmp (the same outputs in one call) and
 * sm_forward_dynamics of any generated model per call in a plain C loop, the three loops in turn.
 * Compile with -I generated/<name>.
 * Usage: bench_model CALLS REPEATS p_0 .. p_{NP-1}; prints "separate_ns fd_ns combined_ns" per repeat. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "standup_model.h"

#define NS 1024

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e9 + ts.tv_nsec;
}

int main(int argc, char **argv) {
  static double q[NS][SM_NQ], qd[NS][SM_NQ], qdd[NS][SM_NQ];
  double p[SM_NP], tau[SM_NQ], u[SM_NQ], acc[SM_NQ], xz, f[2], sink = 0.0;
  long calls, i;
  int reps, r, j, k;
  if (argc != 3 + SM_NP) {
    fprintf(stderr, "usage: %s CALLS REPEATS p_0 .. p_%d\n", argv[0], SM_NP - 1);
    return 2;
  }
  calls = atol(argv[1]);
  reps = atoi(argv[2]);
  for (j = 0; j < SM_NP; ++j) p[j] = atof(argv[3 + j]);
  if (sm_check_params(p) != -1) { fprintf(stderr, "invalid parameter %d\n", sm_check_params(p)); return 2; }
  srand(7);
  for (k = 0; k < NS; ++k)
    for (j = 0; j < SM_NQ; ++j) {
      q[k][j] = (rand() / (double)RAND_MAX - 0.5) * 2.0;
      qd[k][j] = (rand() / (double)RAND_MAX - 0.5) * 4.0;
      qdd[k][j] = (rand() / (double)RAND_MAX - 0.5) * 20.0;
    }
  for (r = 0; r < reps; ++r) {
    double t0 = now_ns(), t1, t2, t3;
    for (i = 0; i < calls; ++i) {
      k = (int)(i & (NS - 1));
      sm_inverse_dynamics(q[k], qd[k], qdd[k], p, tau, u);
      sm_zmp(q[k], qd[k], qdd[k], p, &xz, f);
      sink += u[0] + xz;
    }
    t1 = now_ns();
    for (i = 0; i < calls; ++i) {
      k = (int)(i & (NS - 1));
      sm_forward_dynamics(q[k], qd[k], qdd[k], p, acc);
      sink += acc[0];
    }
    t2 = now_ns();
    for (i = 0; i < calls; ++i) {
      k = (int)(i & (NS - 1));
      sm_id_zmp(q[k], qd[k], qdd[k], p, tau, u, &xz, f);
      sink += u[0] + xz;
    }
    t3 = now_ns();
    printf("%.2f %.2f %.2f\n", (t1 - t0) / calls, (t2 - t1) / calls, (t3 - t2) / calls);
  }
  fprintf(stderr, "checksum %g\n", sink);
  return 0;
}
