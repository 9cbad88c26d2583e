/* Closed-loop rollout of the pendulum under a joint-space PD tracking controller, for the paper's
 * baseline (cubic spline + PD, eqs. 13-15) and for re-simulating OCP solutions.  Written once for any
 * generated model: "standup_model.h" (compile with -I <generated>/<name>) gives its size SM_NQ = N and
 * its functions; no dynamic memory; the caller owns every array (rows of N doubles, one per step).
 *
 * Per step k (period dt): theta = (q1, q2 - q1, ..., qN - qN-1),
 *   u = u_ff[k] + kp .* (theta_ref[k] - theta) + kd .* (theta_ref'[k] - theta')   (joint torques)
 *   with u_ff the inverse dynamics of the reference (q = A theta_ref, ...) when feedforward != 0
 *   tau_i = u_i - u_i+1 (tau_N = u_N); q'' = FD(q, q', tau); semi-implicit Euler: q' += q'' dt; q += q' dt.
 * Outputs at each step (before the update): q, q', q'', u, ZMP and F_z.
 * Returns 0, or 1 + k when the forward dynamics failed at step k, or -(1 + k) when q left +-pi.
 *
 * standup_rollout_spline_batch: the DE baseline's whole population in one call: for each of m via
 * points x = (theta_via (N), s_via) the clamped cubic spline through (0, theta_0), (s_via T, theta_via),
 * (T, theta_1) (zero velocity at both ends; the same curve as scipy's CubicSpline(bc_type="clamped")),
 * evaluated at the given times and tracked as above; outputs per member only what the fitness needs:
 * u and ZMP at each step (for the reward), the statistics below (for the constraints) and its status
 * (as standup_rollout's; 1 for a via time outside (0, T); a failed member's outputs are partial). */
#include <math.h>
#include <stddef.h>
#include "standup_model.h"

#define RO_NQ SM_NQ
/* per-member statistics of standup_rollout_spline_batch (offsets into a row of RO_NSTATS doubles):
 * min and max over the steps of theta and u, theta at the last step, min F_z, min and max ZMP over the
 * steps k >= k_after where it is defined (F_z > 0), and how many steps it was not (all; from k_after) */
#define RO_TH_MIN 0
#define RO_TH_MAX (RO_NQ)
#define RO_U_MIN (2 * RO_NQ)
#define RO_U_MAX (3 * RO_NQ)
#define RO_TH_END (4 * RO_NQ)
#define RO_FZ_MIN (5 * RO_NQ)
#define RO_Z_MIN (5 * RO_NQ + 1)
#define RO_Z_MAX (5 * RO_NQ + 2)
#define RO_LOST (5 * RO_NQ + 3)
#define RO_LOST_AFTER (5 * RO_NQ + 4)
#define RO_NSTATS (5 * RO_NQ + 5)

int standup_rollout_nq(void) { return RO_NQ; }

typedef struct {
  double q[RO_NQ], qd[RO_NQ], u_ff[RO_NQ];
} ro_state;

/* One step from the state s tracking the reference (a, b, c) = theta_ref, theta_ref', theta_ref'' (N
 * each); writes the step's outputs (any may be NULL) and advances s.  0, 1 (dynamics failed) or -1
 * (q left +-pi). */
static int ro_step(ro_state *s, double dt, const double *p, const double *kp, const double *kd, const double *a,
                   const double *b, const double *c, int feedforward, double *q_out, double *qd_out, double *qdd_out,
                   double *th_out, double *u_out, double *zmp_out, double *fz_out) {
  double qdd[RO_NQ], th[RO_NQ], thd[RO_NQ], u[RO_NQ], tau[RO_NQ], f[2], xz;
  int i;
  th[0] = s->q[0]; thd[0] = s->qd[0];
  for (i = 1; i < RO_NQ; ++i) { th[i] = s->q[i] - s->q[i - 1]; thd[i] = s->qd[i] - s->qd[i - 1]; }
  if (feedforward) {
    double qr[RO_NQ], qdr[RO_NQ], qddr[RO_NQ], taur[RO_NQ];
    qr[0] = a[0]; qdr[0] = b[0]; qddr[0] = c[0];
    for (i = 1; i < RO_NQ; ++i) { qr[i] = qr[i - 1] + a[i]; qdr[i] = qdr[i - 1] + b[i]; qddr[i] = qddr[i - 1] + c[i]; }
    if (sm_inverse_dynamics(qr, qdr, qddr, p, taur, s->u_ff) != SM_OK) return 1;
  }
  for (i = 0; i < RO_NQ; ++i) u[i] = s->u_ff[i] + kp[i] * (a[i] - th[i]) + kd[i] * (b[i] - thd[i]);
  for (i = 0; i < RO_NQ - 1; ++i) tau[i] = u[i] - u[i + 1];
  tau[RO_NQ - 1] = u[RO_NQ - 1];
  if (sm_forward_dynamics(s->q, s->qd, tau, p, qdd) != SM_OK) return 1;
  sm_zmp(s->q, s->qd, qdd, p, &xz, f); /* NaN and an error code when F_z <= 0: recorded as is */
  for (i = 0; i < RO_NQ; ++i) {
    if (q_out) q_out[i] = s->q[i];
    if (qd_out) qd_out[i] = s->qd[i];
    if (qdd_out) qdd_out[i] = qdd[i];
    if (th_out) th_out[i] = th[i];
    u_out[i] = u[i];
  }
  *zmp_out = xz;
  *fz_out = f[1];
  for (i = 0; i < RO_NQ; ++i) {
    s->qd[i] += qdd[i] * dt;
    s->q[i] += s->qd[i] * dt;
    if (!(fabs(s->q[i]) < 3.141592653589793)) return -1;
  }
  return 0;
}

static void ro_init(ro_state *s, const double *q0, const double *qd0) {
  int i;
  for (i = 0; i < RO_NQ; ++i) { s->q[i] = q0[i]; s->qd[i] = qd0[i]; s->u_ff[i] = 0.0; }
}

int standup_rollout(int n_steps, double dt, const double *p, const double *kp, const double *kd,
                    const double *q0, const double *qd0, const double *theta_ref, const double *thetad_ref,
                    const double *thetadd_ref, int feedforward, double *q_out, double *qd_out, double *qdd_out,
                    double *u_out, double *zmp_out, double *fz_out) {
  ro_state s;
  int k;
  ro_init(&s, q0, qd0);
  for (k = 0; k < n_steps; ++k) {
    const size_t o = (size_t)RO_NQ * (size_t)k;
    const int r = ro_step(&s, dt, p, kp, kd, theta_ref + o, thetad_ref + o, thetadd_ref + o, feedforward, q_out + o, qd_out + o,
                qdd_out + o, NULL, u_out + o, zmp_out + k, fz_out + k);
    if (r > 0) return 1 + k;
    if (r < 0) return -(1 + k);
  }
  return 0;
}

/* Value, first and second time derivative at t of the cubic Hermite segment on [t0, t0 + h] from
 * (y0, slope d0) to (y1, slope d1). */
static void ro_hermite(double t, double t0, double h, double y0, double d0, double y1, double d1, double *v,
                       double *vd, double *vdd) {
  const double s = (t - t0) / h, s2 = s * s, s3 = s2 * s;
  *v = (2.0 * s3 - 3.0 * s2 + 1.0) * y0 + (s3 - 2.0 * s2 + s) * h * d0 + (-2.0 * s3 + 3.0 * s2) * y1
       + (s3 - s2) * h * d1;
  *vd = ((6.0 * s2 - 6.0 * s) * (y0 - y1)) / h + (3.0 * s2 - 4.0 * s + 1.0) * d0 + (3.0 * s2 - 2.0 * s) * d1;
  *vdd = ((12.0 * s - 6.0) * (y0 - y1)) / (h * h) + ((6.0 * s - 4.0) * d0 + (6.0 * s - 2.0) * d1) / h;
}

int standup_rollout_stats_size(void) { return RO_NSTATS; }

int standup_rollout_spline_batch(int m, int n_steps, const double *t, double duration, const double *x,
                                 const double *theta0, const double *theta1, double dt, const double *p,
                                 const double *kp, const double *kd, const double *q0, const double *qd0,
                                 int feedforward, int k_after, double *u_out, double *zmp_out, double *stats,
                                 int *status) {
  int j, k, i, r;
  for (j = 0; j < m; ++j) {
    const double *xj = x + (size_t)(RO_NQ + 1) * (size_t)j;
    const double tv = xj[RO_NQ] * duration, h1 = tv, h2 = duration - tv;
    double slope[RO_NQ], a[RO_NQ], b[RO_NQ], c[RO_NQ], th[RO_NQ], fz, *st = stats + (size_t)RO_NSTATS * (size_t)j;
    ro_state s;
    status[j] = 0;
    for (i = 0; i < RO_NQ; ++i) {
      st[RO_TH_MIN + i] = st[RO_U_MIN + i] = HUGE_VAL;
      st[RO_TH_MAX + i] = st[RO_U_MAX + i] = -HUGE_VAL;
    }
    st[RO_FZ_MIN] = st[RO_Z_MIN] = HUGE_VAL;
    st[RO_Z_MAX] = -HUGE_VAL;
    st[RO_LOST_AFTER] = st[RO_LOST] = 0.0;
    if (!(h1 > 0.0 && h2 > 0.0)) { status[j] = 1; continue; } /* via time outside (0, T), NaN included */
    /* the middle knot's slope from C2 continuity there (end slopes 0):
     * 6 (y0 - yv) / h1^2 + 4 m / h1 = 6 (y1 - yv) / h2^2 - 4 m / h2 */
    for (i = 0; i < RO_NQ; ++i)
      slope[i] = (6.0 * (theta1[i] - xj[i]) / (h2 * h2) - 6.0 * (theta0[i] - xj[i]) / (h1 * h1))
                 / (4.0 / h1 + 4.0 / h2);
    ro_init(&s, q0, qd0);
    for (k = 0; k < n_steps; ++k) {
      const size_t o = (size_t)j * (size_t)n_steps + (size_t)k;
      double *u = u_out + (size_t)RO_NQ * o, z;
      for (i = 0; i < RO_NQ; ++i) {
        if (t[k] <= tv) ro_hermite(t[k], 0.0, h1, theta0[i], 0.0, xj[i], slope[i], a + i, b + i, c + i);
        else ro_hermite(t[k], tv, h2, xj[i], slope[i], theta1[i], 0.0, a + i, b + i, c + i);
      }
      r = ro_step(&s, dt, p, kp, kd, a, b, c, feedforward, NULL, NULL, NULL, th, u, zmp_out + o, &fz);
      if (r != 0) { status[j] = r > 0 ? 1 + k : -(1 + k); break; }
      for (i = 0; i < RO_NQ; ++i) {
        if (th[i] < st[RO_TH_MIN + i]) st[RO_TH_MIN + i] = th[i];
        if (th[i] > st[RO_TH_MAX + i]) st[RO_TH_MAX + i] = th[i];
        if (u[i] < st[RO_U_MIN + i]) st[RO_U_MIN + i] = u[i];
        if (u[i] > st[RO_U_MAX + i]) st[RO_U_MAX + i] = u[i];
        st[RO_TH_END + i] = th[i];
      }
      if (fz < st[RO_FZ_MIN]) st[RO_FZ_MIN] = fz;
      z = zmp_out[o];
      if (fz > 0.0 && z == z) {
        if (k >= k_after) {
          if (z < st[RO_Z_MIN]) st[RO_Z_MIN] = z;
          if (z > st[RO_Z_MAX]) st[RO_Z_MAX] = z;
        }
      } else {
        st[RO_LOST] += 1.0;
        if (k >= k_after) st[RO_LOST_AFTER] += 1.0;
      }
    }
  }
  return 0;
}
