/* Reads states written by tests/test_codegen.py, calls every public function of one generated model
 * and prints the results, one line per state (the combined id_zmp's status and outputs last).  Built with -DMODEL=<name> -DMODEL_H="<name>.h"
 * -DNQ=.. -DNP=.. (and once with -fsanitize=address,undefined). */
#include <stdio.h>
#include <stdlib.h>
#include MODEL_H

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(x) CAT(MODEL, x)

static void put(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i) printf(" %.17g", v[i]);
}

int main(void) {
  double q[NQ], qd[NQ], qdd[NQ], tau_in[NQ], p[NP], x[2 * NQ];
  double tau[NQ], u[NQ], qdd_fd[NQ], xz, f[2], com[2], comv[2], H[NQ * NQ], bias[NQ], G[NQ];
  double A[4 * NQ * NQ], B[2 * NQ * NQ], tau2[NQ], u2[NQ], xz2, f2[2];
  int i, s[7];
  for (;;) {
    double *all[5];
    int sizes[5], k, j;
    all[0] = q; all[1] = qd; all[2] = qdd; all[3] = tau_in; all[4] = p;
    sizes[0] = sizes[1] = sizes[2] = sizes[3] = NQ; sizes[4] = NP;
    for (k = 0; k < 5; ++k)
      for (j = 0; j < sizes[k]; ++j)
        if (scanf("%lf", &all[k][j]) != 1) return 0;
    for (i = 0; i < NQ; ++i) { x[2 * i] = q[i]; x[2 * i + 1] = qd[i]; }
    s[0] = F(_inverse_dynamics)(q, qd, qdd, p, tau, u);
    s[1] = F(_forward_dynamics)(q, qd, tau_in, p, qdd_fd);
    s[2] = F(_zmp)(q, qd, qdd, p, &xz, f);
    s[3] = F(_com)(q, qd, p, com, comv);
    s[4] = F(_dynamics_terms)(q, qd, p, H, bias, G);
    s[5] = F(_linearize)(x, tau_in, p, A, B);
    s[6] = F(_id_zmp)(q, qd, qdd, p, tau2, u2, &xz2, f2);
    printf("%d %d %d %d %d %d %d %d", s[0], s[1], s[2], s[3], s[4], s[5], F(_check_params)(p), s[6]);
    put(tau, NQ); put(u, NQ); put(qdd_fd, NQ); put(&xz, 1); put(f, 2); put(com, 2); put(comv, 2);
    put(H, NQ * NQ); put(bias, NQ); put(G, NQ); put(A, 4 * NQ * NQ); put(B, 2 * NQ * NQ);
    put(tau2, NQ); put(u2, NQ); put(&xz2, 1); put(f2, 2);
    printf("\n");
  }
}
