/* Shared by the fuzz targets: a valid configuration (the C unit tests' HOAP-3 numbers), the seated
 * posture, live foot sensors, and the invariants every command must satisfy. */
#ifndef FUZZ_COMMON_H
#define FUZZ_COMMON_H
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "standup_controller.h"

#define FUZZ_ASSERT(c) do { if (!(c)) { fprintf(stderr, "fuzz invariant failed: %s (%s:%d)\n", #c, __FILE__, __LINE__); abort(); } } while (0)

static void fuzz_valid_config(sc_config *g) {
  static const double a[4] = {-0.000511442165922347, -0.00431680985291347, -0.00190860811406884, -0.00273130547437799};
  static const double b[4] = {14.2344584677124, 20.0368094245786, 16.1762141645121, 17.9329045580485};
  static const double c[4] = {-3303.68631948028, -4647.39660095324, -4048.92220894045, -4073.06323857914};
  static const double L[3] = {-3.57586719910526e-10, 7.7095407236468e-06, 0.898027268163567};
  static const double p[8] = {9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264};
  static const int32_t lo[6] = {-71 * 209, -1 * 209, -61 * 209, -82 * 209, -130 * 209, -61 * 209};
  static const int32_t hi[6] = {82 * 209, 130 * 209, 61 * 209, 71 * 209, 1 * 209, 61 * 209};
  const double d2r = 3.14159265358979323846 / 180.0;
  memset(g, 0, sizeof *g);
  g->period_s = 0.001;
  memcpy(g->params, p, sizeof p);
  g->theta_lo[0] = -60 * d2r; g->theta_hi[0] = 60 * d2r;
  g->theta_lo[1] = -129 * d2r; g->theta_hi[1] = 0.0;
  g->theta_lo[2] = -70 * d2r; g->theta_hi[2] = 81 * d2r;
  g->max_step_deg = 0.5; g->support_lo = -0.038; g->support_hi = 0.066;
  g->seat_off_s = 0.01; g->zmp_out_time_s = 0.01; g->tracking_limit_deg = 10.0; g->stale_time_s = 0.005;
  g->fsr_min = 0.0; g->fsr_max = 4095.0; g->encoder_limit = 209 * 200;
  memcpy(g->joint_lo, lo, sizeof lo); memcpy(g->joint_hi, hi, sizeof hi);
  memcpy(g->fsr_right.a, a, sizeof a); memcpy(g->fsr_right.b, b, sizeof b); memcpy(g->fsr_right.c, c, sizeof c);
  memcpy(g->fsr_right.L, L, sizeof L);
  g->fsr_right.LX = 0.047; g->fsr_right.LY = 0.083; g->fsr_right.MX = 0.0185; g->fsr_right.MY = 0.0275;
  g->fsr_right.kgf = 0.00981; g->fsr_right.threshold = 10.0;
  g->fsr_left = g->fsr_right;
  g->start_blend_s = 0.003;
}

static void fuzz_seated_hold(int32_t *hold) {
  memset(hold, 0, SC_N_JOINTS * sizeof *hold);
  hold[SC_R_HIP] = 13550; hold[SC_R_KNEE] = 16899; hold[SC_R_ANKLE] = -5756;
  hold[SC_L_HIP] = -13550; hold[SC_L_KNEE] = -16899; hold[SC_L_ANKLE] = 5756;
}

static void fuzz_live_fsr(double *fr, double *fl, int k) {
  int i;
  for (i = 0; i < 4; ++i) { fr[i] = 400.0 + 10 * i; fl[i] = 380.0 + 10 * i; }
  fr[k % 4] += (k % 2) ? 0.5 : -0.5;
  fl[(k + 1) % 4] += (k % 2) ? 0.5 : -0.5;
}

/* after any step of an initialised controller: the joints outside the plan at their hold posture, the
 * commands those it keeps; once it has computed a command (or from a mirrored hold) the left leg the
 * mirror of the right */
static void fuzz_check_commands(const sc_controller *c, const int32_t *cmd, const int32_t *hold, int mirrored) {
  int i;
  for (i = 0; i < SC_N_JOINTS; ++i) {
    if (i == SC_R_HIP || i == SC_R_KNEE || i == SC_R_ANKLE || i == SC_L_HIP || i == SC_L_KNEE || i == SC_L_ANKLE) continue;
    FUZZ_ASSERT(cmd[i] == hold[i]);
  }
  if (mirrored)
    FUZZ_ASSERT(cmd[SC_L_HIP] == -cmd[SC_R_HIP] && cmd[SC_L_KNEE] == -cmd[SC_R_KNEE] && cmd[SC_L_ANKLE] == -cmd[SC_R_ANKLE]);
  FUZZ_ASSERT(memcmp(cmd, c->last_cmd, SC_N_JOINTS * sizeof *cmd) == 0);
}
#endif
