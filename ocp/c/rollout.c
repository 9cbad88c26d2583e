/* Closed-loop rollout of the pendulum under a joint-space PD tracking controller, for the paper's
 * baseline (cubic spline + PD, eqs. 13-15) and for re-simulating OCP solutions.  Uses the generated
 * fatip3 functions; no dynamic memory; the caller owns every array.
 *
 * Per step k (period dt): theta = (q1, q2 - q1, q3 - q2),
 *   u = u_ff[k] + kp .* (theta_ref[k] - theta) + kd .* (theta_ref'[k] - theta')   (joint torques)
 *   with u_ff the inverse dynamics of the reference (q = A theta_ref, ...) when feedforward != 0
 *   tau = (u1 - u2, u2 - u3, u3); q'' = FD(q, q', tau); semi-implicit Euler: q' += q'' dt; q += q' dt.
 * Outputs at each step (before the update): q, q', q'', u, ZMP and F_z.
 * Returns 0, or 1 + k when the forward dynamics failed at step k, or -(1 + k) when q left +-pi. */
#include <math.h>
#include <stddef.h>
#include "fatip3.h"

int standup_rollout(int n_steps, double dt, const double *p, const double *kp, const double *kd,
                    const double *q0, const double *qd0, const double *theta_ref, const double *thetad_ref,
                    const double *thetadd_ref, int feedforward, double *q_out, double *qd_out, double *qdd_out,
                    double *u_out, double *zmp_out, double *fz_out) {
  double q[3], qd[3], qdd[3], th[3], thd[3], u[3], tau[3], f[2], xz, u_ff[3] = {0.0, 0.0, 0.0};
  double qr[3], qdr[3], qddr[3], taur[3];
  int k, i;
  for (i = 0; i < 3; ++i) { q[i] = q0[i]; qd[i] = qd0[i]; }
  for (k = 0; k < n_steps; ++k) {
    th[0] = q[0]; th[1] = q[1] - q[0]; th[2] = q[2] - q[1];
    thd[0] = qd[0]; thd[1] = qd[1] - qd[0]; thd[2] = qd[2] - qd[1];
    if (feedforward) {
      const double *a = theta_ref + 3 * k, *b = thetad_ref + 3 * k, *c = thetadd_ref + 3 * k;
      qr[0] = a[0]; qr[1] = a[0] + a[1]; qr[2] = qr[1] + a[2];
      qdr[0] = b[0]; qdr[1] = b[0] + b[1]; qdr[2] = qdr[1] + b[2];
      qddr[0] = c[0]; qddr[1] = c[0] + c[1]; qddr[2] = qddr[1] + c[2];
      if (fatip3_inverse_dynamics(qr, qdr, qddr, p, taur, u_ff) != FATIP3_OK) return 1 + k;
    }
    for (i = 0; i < 3; ++i)
      u[i] = u_ff[i] + kp[i] * (theta_ref[3 * k + i] - th[i])
             + kd[i] * (thetad_ref[3 * k + i] - thd[i]);
    tau[0] = u[0] - u[1]; tau[1] = u[1] - u[2]; tau[2] = u[2];
    if (fatip3_forward_dynamics(q, qd, tau, p, qdd) != FATIP3_OK) return 1 + k;
    fatip3_zmp(q, qd, qdd, p, &xz, f); /* NaN and an error code when F_z <= 0: recorded as is */
    for (i = 0; i < 3; ++i) {
      q_out[3 * k + i] = q[i]; qd_out[3 * k + i] = qd[i]; qdd_out[3 * k + i] = qdd[i]; u_out[3 * k + i] = u[i];
    }
    zmp_out[k] = xz;
    fz_out[k] = f[1];
    for (i = 0; i < 3; ++i) {
      qd[i] += qdd[i] * dt;
      q[i] += qd[i] * dt;
      if (!(fabs(q[i]) < 3.141592653589793)) return -(1 + k);
    }
  }
  return 0;
}
