/* The simulated sensors and servo conversions of the closed loops (sim/c/mj_loop.c, sim/c/sil_loop.c):
 * the same arithmetic as their Python references, written once for both loops.
 *
 *   counts = offset + rint(theta_deg x counts_per_deg)     hoap3/robot.py ServoMap.q_to_counts
 *   q = cumsum(radians((counts - offset) / counts_per_deg)) ServoMap.counts_to_q (right-leg servos)
 *   raw = the FSR calibration inverted                      hoap3/fsr.py raw_from_loads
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

/* Raw values CH0..CH3 for per-channel loads [N] (hoap3/fsr.py raw_from_loads): 0, or -1 where no raw
 * value gives a load (beyond the load linearisation's range: the sensors saturate). */
static int sl_raw_from_loads(const sc_fsr_calibration *cal, const double *loads, double *raw) {
  double qn[4], p[4];
  int i, it;
  const double L0 = cal->L[0], L1 = cal->L[1], L2 = cal->L[2];
  for (i = 0; i < 4; i++) {
    qn[i] = loads[i] / cal->kgf;
    p[i] = qn[i] / L2;
  }
  for (it = 0; it < 30; it++) {
    for (i = 0; i < 4; i++) {
      double pi = p[i];
      double f = L0 * (pi * pi * pi) + L1 * (pi * pi) + L2 * pi - qn[i];
      p[i] = pi - f / (3.0 * L0 * (pi * pi) + 2.0 * L1 * pi + L2);
    }
  }
  for (i = 0; i < 4; i++) {
    double pi = p[i];
    double resid = fabs(L0 * (pi * pi * pi) + L1 * (pi * pi) + L2 * pi - qn[i]);
    double scale = fabs(qn[i]) > 1.0 ? fabs(qn[i]) : 1.0;
    if (!(resid <= 1e-9 * scale) || pi * qn[i] < 0.0) return -1;
  }
  for (i = 0; i < 4; i++) {
    double A = cal->a[i], B = cal->b[i], C = cal->c[i] - p[i];
    double disc, r0, r1, d0, d1;
    if (fabs(A) < 1e-15) {
      raw[i] = -C / B;
      continue;
    }
    disc = B * B - 4.0 * A * C;
    if (!(disc >= 0.0)) return -1;
    r0 = (-B + sqrt(disc)) / (2.0 * A);
    r1 = (-B - sqrt(disc)) / (2.0 * A);
    d0 = fabs(r0 - SL_HOLD_RAW);
    d1 = fabs(r1 - SL_HOLD_RAW);
    /* numpy's argmin: the first of equal ones, a NaN before any number */
    raw[i] = isnan(d0) ? r0 : isnan(d1) ? r1 : d1 < d0 ? r1 : r0;
  }
  return 0;
}

#endif
