/* Time fatip3_inverse_dynamics + fatip3_zmp per call in a plain C loop (no Python in the loop).
 * Usage: bench_id_zmp CALLS REPEATS; prints one ns-per-call figure per repeat. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fatip3.h"

#define NS 1024

static double now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e9 + ts.tv_nsec;
}

int main(int argc, char **argv) {
  static double q[NS][3], qd[NS][3], qdd[NS][3];
  double p[FATIP3_NP] = {9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264};
  double tau[3], u[3], xz, f[2], sink = 0.0;
  long calls = argc > 1 ? atol(argv[1]) : 1000000, i;
  int reps = argc > 2 ? atoi(argv[2]) : 7, r, j, k;
  srand(7);
  for (k = 0; k < NS; ++k)
    for (j = 0; j < 3; ++j) {
      q[k][j] = (rand() / (double)RAND_MAX - 0.5) * 2.0;
      qd[k][j] = (rand() / (double)RAND_MAX - 0.5) * 4.0;
      qdd[k][j] = (rand() / (double)RAND_MAX - 0.5) * 20.0;
    }
  for (r = 0; r < reps; ++r) {
    double t0 = now_ns();
    for (i = 0; i < calls; ++i) {
      k = (int)(i & (NS - 1));
      fatip3_inverse_dynamics(q[k], qd[k], qdd[k], p, tau, u);
      fatip3_zmp(q[k], qd[k], qdd[k], p, &xz, f);
      sink += u[0] + xz;
    }
    printf("%.2f\n", (now_ns() - t0) / calls);
  }
  fprintf(stderr, "checksum %g\n", sink);
  return 0;
}
