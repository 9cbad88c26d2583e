/* Unit tests of the controller in C (run by ctest and by tests/test_controller.py, also under
 * -fsanitize=address,undefined).  Prints "N passed, N failed". */
#include <math.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

#include "standup_controller.h"

#define PI 3.14159265358979323846

static int passed = 0, failed = 0;
#define CHECK(cond, what) do { if (cond) ++passed; else { ++failed; printf("FAIL %s (line %d)\n", what, __LINE__); } } while (0)

static sc_trajectory traj;
static unsigned char blob[SC_BLOB_HEADER_BYTES + 400 * 9 * 8];

static void wr_u32(unsigned char *p, unsigned v) { p[0] = v; p[1] = v >> 8; p[2] = v >> 16; p[3] = v >> 24; }
static void wr_f64(unsigned char *p, double d) {
  unsigned long long u; int i; memcpy(&u, &d, 8); for (i = 0; i < 8; ++i) p[i] = (unsigned char)(u >> (8 * i));
}
static unsigned fnv(const unsigned char *p, size_t n) {
  unsigned h = 2166136261u; size_t i; for (i = 0; i < n; ++i) { h ^= p[i]; h *= 16777619u; } return h;
}

static double knee_extra = 0.0;     /* added to q2 at the end: drives the knee past its limit */

static size_t make_blob(int n, double dt) {
  size_t k, j, len = SC_BLOB_HEADER_BYTES + (size_t)n * 72;
  memset(blob, 0, sizeof blob);
  memcpy(blob, SC_BLOB_MAGIC, 8);
  wr_u32(blob + 8, (unsigned)n);
  wr_f64(blob + 12, dt);
  memcpy(blob + 20, "0123456789abcdef", 16);
  for (k = 0; k < (size_t)n; ++k) {
    double s = (double)k / (n - 1), q[3];
    q[0] = 0.48; q[1] = -0.93 + 0.6 * s + knee_extra * s; q[2] = 0.20 - 0.2 * s;
    for (j = 0; j < 3; ++j) {
      wr_f64(blob + SC_BLOB_HEADER_BYTES + (k * 9 + j) * 8, q[j]);
      wr_f64(blob + SC_BLOB_HEADER_BYTES + (k * 9 + 3 + j) * 8, 0.0);
      wr_f64(blob + SC_BLOB_HEADER_BYTES + (k * 9 + 6 + j) * 8, 0.0);
    }
  }
  wr_u32(blob + 36, fnv(blob + SC_BLOB_HEADER_BYTES, (size_t)n * 72));
  return len;
}

static void config(sc_config *g) {
  static const double a[4] = {-0.000511442165922347, -0.00431680985291347, -0.00190860811406884, -0.00273130547437799};
  static const double b[4] = {14.2344584677124, 20.0368094245786, 16.1762141645121, 17.9329045580485};
  static const double c[4] = {-3303.68631948028, -4647.39660095324, -4048.92220894045, -4073.06323857914};
  static const double L[3] = {-3.57586719910526e-10, 7.7095407236468e-06, 0.898027268163567};
  double p[8] = {9.80665, 0.04, 0.505, 0.5, 3.9, 0.167, 0.26, 0.264};
  memset(g, 0, sizeof *g);
  g->period_s = 0.002;
  memcpy(g->params, p, sizeof p);
  g->theta_lo[0] = -60 * PI / 180; g->theta_hi[0] = 60 * PI / 180;
  g->theta_lo[1] = -129 * PI / 180; g->theta_hi[1] = 0.0;
  g->theta_lo[2] = -70 * PI / 180; g->theta_hi[2] = 81 * PI / 180;
  g->max_step_deg = 1.0; g->support_lo = -0.040; g->support_hi = 0.068;
  g->seat_off_s = 0.1; g->zmp_out_time_s = 0.05; g->tracking_limit_deg = 10.0; g->stale_time_s = 0.05;
  g->fsr_min = 0.0; g->fsr_max = 4095.0; g->encoder_limit = 209 * 200;
  memcpy(g->fsr_right.a, a, sizeof a); memcpy(g->fsr_right.b, b, sizeof b); memcpy(g->fsr_right.c, c, sizeof c);
  memcpy(g->fsr_right.L, L, sizeof L);
  g->fsr_right.LX = 0.047; g->fsr_right.LY = 0.083; g->fsr_right.MX = 0.0185; g->fsr_right.MY = 0.0275;
  g->fsr_right.kgf = 0.00981; g->fsr_right.threshold = 10.0;
  g->fsr_left = g->fsr_right;
}

int main(void) {
  sc_config g;
  sc_controller c;
  sc_diagnostics d;
  int32_t hold[SC_N_JOINTS] = {0}, enc[SC_N_JOINTS], cmd[SC_N_JOINTS];
  double fr[4] = {400, 350, 410, 360}, fl[4] = {380, 340, 390, 350};
  size_t len = make_blob(400, 0.002);
  int k, st, i;

  /* blob checks */
  CHECK(sc_load_trajectory(blob, len, "0123456789abcdef", &traj) == SC_OK, "load blob");
  CHECK(traj.n == 400 && fabs(traj.q[399][1] - (-0.33)) < 1e-12, "blob contents");
  CHECK(sc_load_trajectory(blob, len, "fedcba9876543210", &traj) == SC_ERR_HASH, "wrong model hash");
  CHECK(sc_load_trajectory(blob, len - 8, NULL, &traj) == SC_ERR_SIZE, "truncated blob");
  blob[SC_BLOB_HEADER_BYTES + 5] ^= 1;
  CHECK(sc_load_trajectory(blob, len, NULL, &traj) == SC_ERR_BLOB, "corrupted payload");
  blob[SC_BLOB_HEADER_BYTES + 5] ^= 1;
  blob[0] = 'X';
  CHECK(sc_load_trajectory(blob, len, NULL, &traj) == SC_ERR_BLOB, "bad magic");
  len = make_blob(400, 0.002);
  CHECK(sc_load_trajectory(blob, len, NULL, &traj) == SC_OK, "reload");

  config(&g);
  /* start from the trajectory's first posture so the slew limit does not bite */
  hold[SC_R_ANKLE] = (int32_t)lround(-0.48 * 180 / PI * 209); hold[SC_L_ANKLE] = -hold[SC_R_ANKLE];
  hold[SC_R_KNEE] = (int32_t)lround(-(-0.93 - 0.48) * 180 / PI * 209); hold[SC_L_KNEE] = -hold[SC_R_KNEE];
  hold[SC_R_HIP] = (int32_t)lround((0.20 + 0.93) * 180 / PI * 209); hold[SC_L_HIP] = -hold[SC_R_HIP];
  CHECK(sc_init(&c, &g, &traj, hold) == SC_OK, "init");
  /* a clean run: sensors alive, encoders follow, ZMP inside the sole (about +21 mm here) */
  for (k = 0; k < 400; ++k) {
    for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c.last_cmd[i];
    fr[k % 4] += (k % 2) ? 0.5 : -0.5;
    st = sc_step(&c, enc, fr, fl, cmd, &d);
  }
  CHECK(st == SC_DONE && c.fault == SC_FAULT_NONE, "clean run ends done without fault");
  CHECK(isfinite(d.zmp_measured) && d.zmp_measured > -0.04 && d.zmp_measured < 0.068, "measured ZMP inside");
  CHECK(isfinite(d.zmp_model) && fabs(d.u_model[1]) > 0.1, "model diagnostics");
  CHECK(cmd[SC_L_KNEE] == -cmd[SC_R_KNEE] && cmd[SC_L_HIP] == -cmd[SC_R_HIP], "left leg mirrored");

  /* slew limit and clamp: a start far from the first sample moves at most 1 deg per period */
  hold[SC_R_KNEE] = 0;
  sc_init(&c, &g, &traj, hold);
  for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = hold[i];
  sc_step(&c, enc, fr, fl, cmd, &d);
  CHECK(cmd[SC_R_KNEE] == 209, "slew limit: one degree per period");

  /* start blend: commands start at the measured posture (3 deg of knee off the plan) and meet the
   * plan after start_blend_s; without the blend the slew limit moves them at once */
  {
    sc_controller c2;
    sc_config g2 = g;
    int32_t cmd2[SC_N_JOINTS], off = 3 * 209, start_ok = 0, joined = 1, smooth = 1, prev = 0;
    hold[SC_R_KNEE] = (int32_t)lround(-(-0.93 - 0.48) * 180 / PI * 209) + off;
    g2.start_blend_s = 0.2;
    CHECK(sc_init(&c, &g, &traj, hold) == SC_OK && sc_init(&c2, &g2, &traj, hold) == SC_OK, "init blend");
    for (k = 0; k < 200; ++k) {
      fr[k % 4] += (k % 2) ? 0.5 : -0.5;
      for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c.last_cmd[i];
      sc_step(&c, enc, fr, fl, cmd, &d);
      for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c2.last_cmd[i];
      sc_step(&c2, enc, fr, fl, cmd2, &d);
      if (k == 0) start_ok = abs(cmd2[SC_R_KNEE] - hold[SC_R_KNEE]) <= 1 && cmd[SC_R_KNEE] != cmd2[SC_R_KNEE];
      if (k > 0 && abs(cmd2[SC_R_KNEE] - prev) > 40) smooth = 0;
      prev = cmd2[SC_R_KNEE];
      if (k * g.period_s >= 0.2 && memcmp(cmd, cmd2, sizeof cmd) != 0) joined = 0;
    }
    CHECK(start_ok, "blend starts at the measured posture");
    CHECK(smooth, "blend moves smoothly (< 0.2 deg per period)");
    CHECK(joined && c.state == SC_RUNNING && c2.state == SC_RUNNING, "blend meets the plan at start_blend_s");
    g2.start_blend_s = -1.0;
    CHECK(sc_init(&c2, &g2, &traj, hold) == SC_ERR_ARG, "negative blend time refused");
    hold[SC_R_KNEE] = (int32_t)lround(-(-0.93 - 0.48) * 180 / PI * 209);
  }

  /* seated (before seat-off): a ZMP behind the heel is the chair's doing, not a fault; one past the
   * toe for longer than zmp_out_time_s is a foot pivoting on its toe (raw values: front rows 1.2 x and
   * back rows -0.2 x the foot force, y = +72 mm; and -0.4 / 1.4 x, y = -61 mm, by the calibration) */
  {
    sc_controller c3;
    sc_config g3 = g;
    double toe[4] = {378.6, 360.3, 235.7, 215.1}, heel[4] = {185.2, 207.0, 415.4, 379.7};
    g3.seat_off_s = 100.0;
    CHECK(sc_init(&c3, &g3, &traj, hold) == SC_OK, "init seated");
    for (k = 0; k < 100; ++k) {
      heel[k % 4] += (k % 2) ? 0.5 : -0.5;
      for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c3.last_cmd[i];
      sc_step(&c3, enc, heel, heel, cmd, &d);
    }
    CHECK(c3.state == SC_RUNNING && c3.fault == SC_FAULT_NONE && d.zmp_measured < g.support_lo,
          "seated: a ZMP behind the heel is no fault");
    for (k = 0; k < 100; ++k) {
      toe[k % 4] += (k % 2) ? 0.5 : -0.5;
      for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c3.last_cmd[i];
      sc_step(&c3, enc, toe, toe, cmd, &d);
    }
    CHECK(c3.fault == SC_FAULT_ZMP && d.zmp_measured > g.support_hi, "seated: a ZMP past the toe is a fault");
  }

  /* each fault, and it holds the last safe posture */
  {
    static const int faults[6] = {SC_FAULT_SENSOR_NAN, SC_FAULT_SENSOR_RANGE, SC_FAULT_SENSOR_STALE,
                                  SC_FAULT_ENCODER_RANGE, SC_FAULT_TRACKING, SC_FAULT_ZMP};
    int f;
    for (f = 0; f < 6; ++f) {
      int32_t before[SC_N_JOINTS];
      double r[4], l[4];
      hold[SC_R_KNEE] = (int32_t)lround(-(-0.93 - 0.48) * 180 / PI * 209);
      sc_init(&c, &g, &traj, hold);
      for (k = 0; k < 120; ++k) {
        for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c.last_cmd[i];
        memcpy(r, fr, sizeof r); memcpy(l, fl, sizeof l);
        r[0] += (k % 2) ? 1.0 : -1.0;
        if (k == 60) memcpy(before, c.last_cmd, sizeof before);
        if (k >= 61) {
          if (faults[f] == SC_FAULT_SENSOR_NAN) r[2] = NAN;
          if (faults[f] == SC_FAULT_SENSOR_RANGE) l[1] = 5000.0;
          if (faults[f] == SC_FAULT_SENSOR_STALE) { memcpy(r, fr, sizeof r); memcpy(l, fl, sizeof l); }
          if (faults[f] == SC_FAULT_ENCODER_RANGE) enc[7] = 209 * 250;
          if (faults[f] == SC_FAULT_TRACKING) enc[SC_R_KNEE] += 209 * 15;
          if (faults[f] == SC_FAULT_ZMP) { r[0] = r[1] = 150; r[2] = r[3] = 600; l[0] = l[1] = 150; l[2] = l[3] = 600; r[0] += (k % 2); }
        }
        st = sc_step(&c, enc, r, l, cmd, &d);
      }
      CHECK(st == SC_FAULT && c.fault == faults[f], sc_fault_name(faults[f]));
      CHECK(memcmp(cmd, c.last_cmd, sizeof cmd) == 0 && cmd[SC_R_KNEE] != 0, "fault holds last safe posture");
      (void)before;
    }
  }
  /* clamp: a reference past the knee's range (theta2 = q2 - q1 > 0) is commanded at the limit (0) */
  knee_extra = 1.2;
  len = make_blob(400, 0.002);
  sc_load_trajectory(blob, len, NULL, &traj);
  g.max_step_deg = 90.0;
  sc_init(&c, &g, &traj, hold);
  for (k = 0; k < 400; ++k) {
    for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = c.last_cmd[i];
    fr[0] = 400 + (k % 2);
    st = sc_step(&c, enc, fr, fl, cmd, &d);
  }
  CHECK(c.fault == SC_FAULT_NONE && cmd[SC_R_KNEE] == 0 && d.theta_cmd[1] == g.theta_hi[1], "clamped to the knee range");
  printf("%d passed, %d failed\n", passed, failed);
  return failed != 0;
}
