/* The simulated sensors and servo conversions of the closed loops (sim/c/mj_loop.c, sim/c/sil_loop.c):
 * the same arithmetic as their Python references, written once for both loops.
 *
 *   counts = offset + rint(theta_deg x counts_per_deg)     hoap3/robot.py ServoMap.q_to_counts
 *   q = cumsum(radians((counts - offset) / counts_per_deg)) ServoMap.counts_to_q (right-leg servos)
 *   raw = the FSR calibration inverted                      hoap3/fsr.py raw_from_loads, raw_from_zmp
 *
 * Header-only (static functions): each loop is one translation unit compiled against one model. */
#ifndef STANDUP_SIM_SENSORS_H
#define STANDUP_SIM_SENSORS_H

#include <math.h>
#include <stdint.h>

#include "standup_controller.h"

#define SL_PI 3.14159265358979323846
#define SL_HOLD_RAW 400.0            /* raw FSR value before any valid reading (the Python loops' default) */

/* The encoder and command model of the loops (hoap3/robot.py ServoMap), per slot (leg, joint), row
 * major (2, SM_NQ): column among the 23 (-1: none), counts at theta = 0, signed counts per degree;
 * left_sign: +-1 the left servo's noise sign (mirrored joints count the other way). */
typedef struct {
  int32_t columns[2 * SM_NQ];
  int32_t offset[2 * SM_NQ];
  double counts_per_deg[2 * SM_NQ];
  int32_t left_sign[SM_NQ];
} sl_servos;

/* relative angles theta from absolute q (theta_0 = q_0, theta_j = q_j - q_{j-1}) */
static void sl_relative(const double *q, double *th) {
  int j;
  th[0] = q[0];
  for (j = 1; j < SM_NQ; j++) th[j] = q[j] - q[j - 1];
}

static int32_t sl_saturate_i32(double v) {
  if (!(v > -2147483648.0)) return INT32_MIN;    /* NaN too: an encoder beyond range faults the controller */
  if (!(v < 2147483647.0)) return INT32_MAX;
  return (int32_t)v;
}

/* The encoders of absolute angles q: enc[column] = counts + sign x noise for every slot with a servo
 * (the other columns of enc are left as they are). */
static void sl_encoders(const sl_servos *s, const double *q, const int32_t *noise, int32_t *enc) {
  double th[SM_NQ];
  int leg, j;
  sl_relative(q, th);
  for (leg = 0; leg < 2; leg++) {
    for (j = 0; j < SM_NQ; j++) {
      int k = leg * SM_NQ + j;
      if (s->columns[k] >= 0) {
        double deg = th[j] * (180.0 / SL_PI);
        double cnt = (double)s->offset[k] + rint(deg * s->counts_per_deg[k]);
        int32_t sign = leg == 0 ? 1 : s->left_sign[j];
        enc[s->columns[k]] = sl_saturate_i32(cnt + (double)(sign * noise[j]));
      }
    }
  }
}

/* The relative angles commanded by 23 counts (the right leg's servos). */
static void sl_command_angles(const sl_servos *s, const int32_t *cmd, double *th) {
  double q[SM_NQ], acc = 0.0;
  int j;
  for (j = 0; j < SM_NQ; j++) {
    double theta = ((double)cmd[s->columns[j]] - (double)s->offset[j]) / s->counts_per_deg[j];
    acc = j == 0 ? theta * (SL_PI / 180.0) : acc + theta * (SL_PI / 180.0);
    q[j] = acc;
  }
  sl_relative(q, th);
}

/* p with L0 p^3 + L1 p^2 + L2 p = q (hoap3/fsr.py _p_of_load): Newton from the linear term's root,
 * stopping when converged; 0, or -1 beyond the load linearisation's peak (no such p on q's side). */
static int sl_p_of_load(const sc_fsr_calibration *cal, double q, double *p_out) {
  const double L0 = cal->L[0], L1 = cal->L[1], L2 = cal->L[2];
  double p = q / L2, tol = 1e-9 * (fabs(q) > 1.0 ? fabs(q) : 1.0);
  int it;
  for (it = 0; it < 30; it++) {
    double f = ((L0 * p + L1) * p + L2) * p - q;
    if (!(fabs(f) > 1e-3 * tol)) break;
    p -= f / ((3 * L0 * p + 2 * L1) * p + L2);
  }
  if (!(fabs(((L0 * p + L1) * p + L2) * p - q) <= tol) || p * q < 0) return -1;
  *p_out = p;
  return 0;
}

/* raw values s with a s^2 + b s + c = p per channel, the root nearer 400 (hoap3/fsr.py _raw_of_p) */
static int sl_raw_of_p(const sc_fsr_calibration *cal, const double *p, double *raw) {
  int i;
  for (i = 0; i < 4; i++) {
    double A = cal->a[i], B = cal->b[i], C = cal->c[i] - p[i], disc, r1, r2;
    if (fabs(A) < 1e-15) {
      raw[i] = -C / B;
      continue;
    }
    disc = B * B - 4 * A * C;
    if (!(disc >= 0)) return -1;
    r1 = (-B + sqrt(disc)) / (2 * A);
    r2 = (-B - sqrt(disc)) / (2 * A);
    raw[i] = fabs(r1 - SL_HOLD_RAW) <= fabs(r2 - SL_HOLD_RAW) ? r1 : r2;
  }
  return 0;
}

static int sl_raw_from_loads(const sc_fsr_calibration *cal, const double *loads, double *raw) {
  double p[4];
  int i;
  for (i = 0; i < 4; i++)
    if (sl_p_of_load(cal, loads[i] / cal->kgf, p + i) != 0) return -1;
  return sl_raw_of_p(cal, p, raw);
}

#endif
