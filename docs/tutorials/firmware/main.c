/* Tutorial 3: a minimal firmware main that embeds the generated model and the controller.
 * It loads a trajectory blob written by the tool, initialises the controller and runs its 1 ms step
 * against stand-in sensor readings (your board's encoder and FSR drivers go there).
 *   usage: firmware TRAJECTORY.bin */
#include <stdio.h>
#include <stdlib.h>

#include "fatip3.h"
#include "standup_controller.h"

static sc_trajectory traj;          /* static storage: no heap anywhere */
static sc_controller ctl;
static unsigned char blob[SC_BLOB_HEADER_BYTES + SC_MAX_SAMPLES * 72];

int main(int argc, char **argv) {
  sc_config cfg = {0};
  sc_diagnostics d;
  int32_t hold[SC_N_JOINTS] = {0}, enc[SC_N_JOINTS], cmd[SC_N_JOINTS];
  double fr[4] = {400, 350, 410, 360}, fl[4] = {380, 340, 390, 350};
  double p[FATIP3_NP] = {9.80665, 0.04, 0.50542, 0.50006, 3.90057, 0.16774, 0.26040, 0.26427};
  size_t len, i;
  int k, st = SC_RUNNING, rc;
  /* the sagittal joints' encoder ranges [counts] (r hip, knee, ankle, l hip, knee, ankle): robot.toml
   * [joints] DH ranges x [encoder] signs, as hoap3.controller.joint_ranges_counts writes them */
  static const int32_t joint_lo[6] = {-14839, -209, -12749, -17138, -27170, -12749};
  static const int32_t joint_hi[6] = {17138, 27170, 12749, 14839, 209, 12749};
  FILE *f;
  if (argc < 2 || !(f = fopen(argv[1], "rb"))) { fprintf(stderr, "usage: firmware TRAJECTORY.bin\n"); return 2; }
  len = fread(blob, 1, sizeof blob, f);
  fclose(f);
  rc = sc_load_trajectory(blob, len, FATIP3_HASH, 0.001, &traj);     /* 1 ms: the blob's dt must match */
  if (rc != SC_OK) { fprintf(stderr, "bad trajectory: %s\n", sc_error_name(rc)); return 1; }
  cfg.period_s = 0.001;
  for (i = 0; i < FATIP3_NP; ++i) cfg.params[i] = p[i];
  cfg.theta_lo[0] = -1.047; cfg.theta_hi[0] = 1.047; cfg.theta_lo[1] = -2.251; cfg.theta_hi[1] = 0.0;
  cfg.theta_lo[2] = -1.222; cfg.theta_hi[2] = 1.414;
  /* the ZMP watchdog's window: the sole (-40 .. +68 mm) inset by 2 mm, as hoap3.controller.default_config */
  cfg.max_step_deg = 0.5; cfg.support_lo = -0.038; cfg.support_hi = 0.066; cfg.seat_off_s = 100.0;
  cfg.start_blend_s = 0.3;             /* start from the measured posture (hold), blend into the plan */
  cfg.zmp_out_time_s = 0.1; cfg.tracking_limit_deg = 10.0; cfg.stale_time_s = 0.05;
  cfg.fsr_max = 4095.0; cfg.encoder_limit = 209 * 200;
  for (i = 0; i < 6; ++i) { cfg.joint_lo[i] = joint_lo[i]; cfg.joint_hi[i] = joint_hi[i]; }
  cfg.fsr_right.L[2] = cfg.fsr_left.L[2] = 1.0; cfg.fsr_right.kgf = cfg.fsr_left.kgf = 1.0;
  cfg.fsr_right.threshold = cfg.fsr_left.threshold = 1e30;     /* no calibration here: ZMP undefined */
  hold[SC_R_KNEE] = (int32_t)(80.8 * 209); hold[SC_L_KNEE] = -hold[SC_R_KNEE];
  rc = sc_init(&ctl, &cfg, &traj, hold);
  if (rc != SC_OK) { fprintf(stderr, "init refused: %s\n", sc_error_name(rc)); return 1; }
  for (k = 0; st == SC_RUNNING; ++k) {
    for (i = 0; i < SC_N_JOINTS; ++i) enc[i] = ctl.last_cmd[i];   /* stand-in: perfect servos */
    fr[0] = 400.0 + (k % 2); fl[0] = 380.0 + (k % 2);               /* stand-in: live sensors, both feet */
    st = sc_step(&ctl, enc, fr, fl, cmd, &d);
  }
  printf("firmware: %d steps, state %d (%s), final knee command %d counts, model knee torque %.3f N m\n", k, st,
         st == SC_DONE ? "done" : sc_fault_name(d.fault), cmd[SC_R_KNEE], d.u_model[1]);
  return st == SC_DONE ? 0 : 1;
}
