/* Unit tests of the controller in C (run by ctest and by tests/test_controller.py, also under
 * -fsanitize=address,undefined): the blob loader, the configuration and start checks, the clean run
 * and the model's view, slew, blend and clamp.  The watchdogs are in test_watchdogs.c.  Prints
 * "N passed, N failed".
 *
 * Expected values come from outside the controller: blob bytes written here by hand, the model's ZMP
 * and joint torques from eq. 1 and a moment balance written out (test_common.h), joint ranges in counts
 * from robot.toml's DH ranges times the encoder signs, by hand. */
#include "test_common.h"

int passed = 0, failed = 0;
sc_trajectory traj, traj2;
unsigned char blob[SC_BLOB_HEADER_BYTES + 400 * SB];
double knee_extra = 0.0;
int32_t hold[SC_N_JOINTS];

static void test_blob(void) {
  size_t len = make_blob(400, 0.002), i;
  int rc, b, bit, all_refused = 1;
  unsigned char save;
  CHECK(sc_load_trajectory(blob, len, "0123456789abcdef", 0.002, &traj) == SC_OK, "load blob");
  CHECK(traj.n == 400 && traj.dt == 0.002 && fabs(traj.q[399][1] - (-0.33)) < 1e-12 && traj.qdd[399][2] == -0.9,
        "blob contents");
  CHECK(sc_load_trajectory(blob, len, "fedcba9876543210", 0.002, &traj2) == SC_ERR_HASH && traj2.n == 0,
        "wrong model hash");
  CHECK(sc_load_trajectory(blob, len, "0123456789abcdeX", 0.002, &traj2) == SC_ERR_HASH, "hash differing in its 16th character");
  CHECK(sc_load_trajectory(blob, len - 8, NULL, 0.002, &traj2) == SC_ERR_SIZE, "truncated by one double");
  CHECK(sc_load_trajectory(blob, len - 1, NULL, 0.002, &traj2) == SC_ERR_SIZE, "truncated by one byte");
  CHECK(sc_load_trajectory(blob, 10, NULL, 0.002, &traj2) == SC_ERR_SIZE, "truncated inside the header");
  CHECK(sc_load_trajectory(blob, 0, NULL, 0.002, &traj2) == SC_ERR_SIZE, "empty blob");
  CHECK(sc_load_trajectory(NULL, len, NULL, 0.002, &traj2) == SC_ERR_ARG, "NULL blob");
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, NULL) == SC_ERR_ARG, "NULL output");
  CHECK(sc_load_trajectory(blob, len, NULL, 0.0, &traj2) == SC_ERR_ARG && sc_load_trajectory(blob, len, NULL, NAN,
        &traj2) == SC_ERR_ARG, "period 0 or NaN refused");
  blob[64 + 5] ^= 1;
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_CHECKSUM, "corrupted payload");
  blob[64 + 5] ^= 1;
  blob[16 + 7] ^= 0x40;          /* the dt field's top byte, checksum not updated: the header is covered */
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_CHECKSUM, "corrupted header (dt)");
  blob[16 + 7] ^= 0x40;
  blob[0] = 'X'; reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_MAGIC, "bad magic");
  memcpy(blob, "SUTRAJ01", 8); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_MAGIC, "format 1 refused");
  memcpy(blob, "SUTRAJ03", 8); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_MAGIC, "format 3 (FNV-1a checksum) refused");
  CHECK(crc32_bits(0u, (const unsigned char *)"123456789", 9) == 0xCBF43926u,
        "the tests' CRC-32 gives the published check value of \"123456789\"");
  len = make_blob(400, 0.002);
  /* dt must be the control period within 1e-9 s (the checksum is valid: a writer's mistake) */
  {
    static const double bad_dt[6] = {1e-300, 0.1, INFINITY, NAN, 0.002 + 2e-9, -0.002};
    for (b = 0; b < 6; ++b) {
      wr_f64(blob + 16, bad_dt[b]); reseal(blob, len);
      rc = sc_load_trajectory(blob, len, NULL, 0.002, &traj2);
      if (rc != SC_ERR_DT) printf("dt %g: code %d\n", bad_dt[b], rc);
      CHECK(rc == SC_ERR_DT && traj2.n == 0, "dt other than the period refused");
    }
    wr_f64(blob + 16, 0.002 + 0.5e-9); reseal(blob, len);
    CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_OK, "dt within 1e-9 of the period accepted");
  }
  len = make_blob(400, 0.002);
  wr_u32(blob + 8, 405); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_SIZE, "count larger than the payload");
  wr_u32(blob + 8, 1); reseal(blob, 64 + SB);
  CHECK(sc_load_trajectory(blob, 64 + SB, NULL, 0.002, &traj2) == SC_ERR_COUNT, "one sample");
  wr_u32(blob + 8, SC_MAX_SAMPLES + 1); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_COUNT, "more samples than the controller holds");
  wr_u32(blob + 8, 0xFFFFFFFFu); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_COUNT, "count 2^32 - 1");
  len = make_blob(400, 0.002);
  wr_u32(blob + 12, SB + 8); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_SIZE, "sample size field");
  wr_u32(blob + 12, SB); wr_u32(blob + 40, 128); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_SIZE, "header size field");
  wr_u32(blob + 40, 64); blob[50] = 1; reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_RESERVED, "reserved byte set");
  blob[50] = 0; blob[48] = 1; reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_RESERVED, "first reserved byte set");
  /* a blob for a model with another number of joints: refused by its NQ field (checksum valid) */
  blob[48] = 0; wr_u32(blob + 44, NQ + 1); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_NQ && traj2.n == 0, "NQ + 1 joints refused");
  wr_u32(blob + 44, NQ - 1); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_NQ, "NQ - 1 joints refused");
  CHECK(strncmp(sc_error_name(SC_ERR_NQ), "nq:", 3) == 0, "NQ error named");
#if NQ != 3
  /* a well-formed 3-joint blob (72-byte samples, fatip3's layout) for this model: refused by its NQ */
  wr_u32(blob + 8, 2); wr_u32(blob + 44, 3); wr_u32(blob + 12, 72); reseal(blob, 64 + 2 * 72);
  CHECK(sc_load_trajectory(blob, 64 + 2 * 72, NULL, 0.002, &traj2) == SC_ERR_NQ, "a 3-joint blob refused");
#endif
  /* a non-finite sample with a valid checksum: refused, and nothing loaded */
  {
    static const double bad[3] = {NAN, INFINITY, -INFINITY};
    static const size_t at[3] = {64 + SB * 50 + 8, 64 + SB * 399 + 8 * NQ + 16, 64 + SB * 7 + 16 * NQ};   /* q, qd, qdd */
    for (b = 0; b < 3; ++b) {
      len = make_blob(400, 0.002);
      wr_f64(blob + at[b], bad[b]); reseal(blob, len);
      CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_SAMPLE && traj2.n == 0, "non-finite sample");
    }
  }
  len = make_blob(2, 0.002);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_OK && traj2.n == 2, "two samples load");
  wr_f64(blob + 16, 1e-9); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 2e-9, &traj2) == SC_OK, "dt exactly 1e-9 s off the period loads");
  CHECK(sc_load_trajectory(blob, len, NULL, 0.1, &traj2) == SC_ERR_DT, "period 0.1 s is a valid argument");
  wr_u32(blob + 8, 0); reseal(blob, 64);
  CHECK(sc_load_trajectory(blob, 64, NULL, 0.002, &traj2) == SC_ERR_COUNT, "a bare header: its count is checked");
  /* every single-bit change of a small blob is refused (CRC-32 detects every error burst of up to 32 bits) */
  len = make_blob(3, 0.002);
  for (i = 0; i < len; ++i)
    for (bit = 0; bit < 8; ++bit) {
      save = blob[i];
      blob[i] ^= (unsigned char)(1u << bit);
      if (sc_load_trajectory(blob, len, "0123456789abcdef", 0.002, &traj2) == SC_OK) all_refused = 0;
      blob[i] = save;
    }
  CHECK(all_refused && sc_load_trajectory(blob, len, "0123456789abcdef", 0.002, &traj2) == SC_OK,
        "every flipped bit refused");
  CHECK(make_blob(400, 0.002) > 0 && sc_load_trajectory(blob, 64 + 400 * SB, NULL, 0.002, &traj) == SC_OK, "reload");
}

/* each config field invalid in turn: NaN, and a value outside its range, each refused with its own code */
static void test_config_validation(void) {
  sc_config g, b;
  sc_controller c;
  int32_t cmd[SC_N_JOINTS];
  double fr[4], fl[4];
  int i;
  struct { double *field; double bad; int code; } cases[96];
  int n = 0;
  config(&g);
  b = g;
#define CASE(f, v, code_) do { cases[n].field = &b.f; cases[n].bad = (v); cases[n].code = (code_); ++n; } while (0)
  CASE(period_s, NAN, SC_ERR_CFG_PERIOD); CASE(period_s, 0.0, SC_ERR_CFG_PERIOD); CASE(period_s, 0.2, SC_ERR_CFG_PERIOD);
  CASE(params[2], NAN, SC_ERR_CFG_PARAMS); CASE(params[6], -0.1, SC_ERR_CFG_PARAMS); CASE(params[0], INFINITY, SC_ERR_CFG_PARAMS);
  CASE(theta_lo[1], NAN, SC_ERR_CFG_THETA); CASE(theta_hi[2], NAN, SC_ERR_CFG_THETA);
  CASE(theta_lo[0], 1.1, SC_ERR_CFG_THETA); CASE(theta_hi[0], 4.0, SC_ERR_CFG_THETA); CASE(theta_lo[2], -4.0, SC_ERR_CFG_THETA);
  CASE(max_step_deg, NAN, SC_ERR_CFG_MAX_STEP); CASE(max_step_deg, 0.0, SC_ERR_CFG_MAX_STEP);
  CASE(max_step_deg, 181.0, SC_ERR_CFG_MAX_STEP); CASE(max_step_deg, INFINITY, SC_ERR_CFG_MAX_STEP);
  CASE(support_lo, NAN, SC_ERR_CFG_SUPPORT); CASE(support_hi, NAN, SC_ERR_CFG_SUPPORT);
  CASE(support_lo, 0.07, SC_ERR_CFG_SUPPORT); CASE(support_hi, 1.5, SC_ERR_CFG_SUPPORT); CASE(support_lo, -1.5, SC_ERR_CFG_SUPPORT);
  CASE(seat_off_s, NAN, SC_ERR_CFG_SEAT_OFF); CASE(seat_off_s, -0.1, SC_ERR_CFG_SEAT_OFF);
  CASE(seat_off_s, INFINITY, SC_ERR_CFG_SEAT_OFF);
  CASE(zmp_out_time_s, NAN, SC_ERR_CFG_ZMP_OUT_TIME); CASE(zmp_out_time_s, -0.001, SC_ERR_CFG_ZMP_OUT_TIME);
  CASE(zmp_out_time_s, 1.5, SC_ERR_CFG_ZMP_OUT_TIME);
  CASE(tracking_limit_deg, NAN, SC_ERR_CFG_TRACKING); CASE(tracking_limit_deg, 0.0, SC_ERR_CFG_TRACKING);
  CASE(tracking_limit_deg, 91.0, SC_ERR_CFG_TRACKING);
  CASE(stale_time_s, NAN, SC_ERR_CFG_STALE); CASE(stale_time_s, -0.01, SC_ERR_CFG_STALE); CASE(stale_time_s, 2.0, SC_ERR_CFG_STALE);
  CASE(fsr_min, NAN, SC_ERR_CFG_FSR_RANGE); CASE(fsr_max, NAN, SC_ERR_CFG_FSR_RANGE);
  CASE(fsr_min, 5000.0, SC_ERR_CFG_FSR_RANGE); CASE(fsr_max, INFINITY, SC_ERR_CFG_FSR_RANGE);
  CASE(fsr_right.a[1], NAN, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.b[3], INFINITY, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.c[0], NAN, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.L[2], NAN, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.LX, NAN, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.LY, NAN, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.MX, NAN, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.MY, INFINITY, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.kgf, 0.0, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.kgf, INFINITY, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.threshold, NAN, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.threshold, 0.0, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.threshold, INFINITY, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_right.a[3], NAN, SC_ERR_CFG_FSR_RIGHT); CASE(fsr_right.c[3], NAN, SC_ERR_CFG_FSR_RIGHT);
  CASE(fsr_left.threshold, NAN, SC_ERR_CFG_FSR_LEFT); CASE(fsr_left.a[0], NAN, SC_ERR_CFG_FSR_LEFT);
  CASE(fsr_left.L[0], INFINITY, SC_ERR_CFG_FSR_LEFT); CASE(fsr_left.kgf, -1.0, SC_ERR_CFG_FSR_LEFT);
  CASE(start_blend_s, NAN, SC_ERR_CFG_START_BLEND); CASE(start_blend_s, -1.0, SC_ERR_CFG_START_BLEND);
  CASE(start_blend_s, 11.0, SC_ERR_CFG_START_BLEND);
#undef CASE
  for (i = 0; i < n; ++i) {
    int rc, st;
    b = g;
    *cases[i].field = cases[i].bad;
    memset(cmd, 0x55, sizeof cmd);
    rc = sc_init(&c, &b, &traj, hold);
    live(fr, INSIDE_R, 0); live(fl, INSIDE_L, 1);
    st = sc_step(&c, hold, fr, fl, cmd, NULL);
    if (rc != cases[i].code) printf("case %d: code %d (%s), want %d\n", i, rc, sc_error_name(rc), cases[i].code);
    CHECK(rc == cases[i].code && st == SC_IDLE && cmd[0] == 0x55555555, "invalid config field refused, controller idle");
    CHECK(strncmp(sc_error_name(rc), "config ", 7) == 0, "config error named");
  }
  /* integer fields */
  b = g; b.encoder_limit = 0;
  CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_ENCODER_LIMIT, "encoder_limit 0");
  b = g; b.encoder_limit = -5;
  CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_ENCODER_LIMIT, "encoder_limit negative");
  b = g; b.encoder_limit = INT32_MIN;
  CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_ENCODER_LIMIT, "encoder_limit INT32_MIN");
  b = g; b.encoder_limit = SC_ENCODER_LIMIT_MAX + 1;
  CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_ENCODER_LIMIT, "encoder_limit too large");
  for (i = 0; i < NS; ++i) {
    if (SAG[i] < 0) continue;
    b = g; b.joint_lo[i] = b.joint_hi[i];
    CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_JOINT_RANGE, "joint range lo = hi");
    b = g; b.joint_hi[i] = g.encoder_limit + 1;
    CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_JOINT_RANGE, "joint range beyond encoder_limit");
    b = g; b.joint_lo[i] = -g.encoder_limit - 1;
    CHECK(sc_init(&c, &b, &traj, hold) == SC_ERR_CFG_JOINT_RANGE, "joint range below -encoder_limit");
  }
  /* the edges of the ranges are accepted */
  b = g; b.zmp_out_time_s = 0.0; b.stale_time_s = 1.0; b.max_step_deg = 180.0; b.tracking_limit_deg = 90.0;
  b.start_blend_s = 10.0; b.seat_off_s = 0.0; b.period_s = 0.002;
  CHECK(sc_init(&c, &b, &traj, hold) == SC_OK, "range edges accepted");
  b = g; b.zmp_out_time_s = 1.0; b.stale_time_s = 0.0; b.start_blend_s = 0.0; b.encoder_limit = SC_ENCODER_LIMIT_MAX;
  CHECK(sc_init(&c, &b, &traj, hold) == SC_OK, "range edges accepted (2)");
  b = g; b.period_s = 0.1;
  CHECK(sc_check_config(&b) == SC_OK && sc_check_config(NULL) == SC_ERR_ARG, "period 0.1 s accepted");
  b = g; b.encoder_limit = 1;
  for (i = 0; i < NS; ++i) { b.joint_lo[i] = -1; b.joint_hi[i] = 1; }
  CHECK(sc_check_config(&b) == SC_OK, "encoder_limit 1, joint ranges at +-encoder_limit accepted");
  /* the servo map: each right-leg slot a column 0..22, a left-leg slot one or -1 (none), no column
   * twice, |counts per degree| in [1, 1e4], offsets within +-encoder_limit */
  b = g; b.servo_col[0] = -1;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: a right-leg slot without a column");
  b = g; b.servo_col[1] = 23;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: column 23");
  b = g; b.servo_col[NQ] = -2;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: left column -2");
  b = g; b.servo_col[NQ + 1] = b.servo_col[0];
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: a column used twice");
  b = g; b.servo_counts_per_deg[2] = NAN;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: counts per degree NaN");
  b = g; b.servo_counts_per_deg[NQ] = 0.5;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: counts per degree 0.5");
  b = g; b.servo_counts_per_deg[0] = -1e4 - 1;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: counts per degree beyond 1e4");
  b = g; b.servo_offset[1] = g.encoder_limit + 1;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SERVO, "servo: offset beyond encoder_limit");
  b = g; b.servo_counts_per_deg[0] = -1e4; b.servo_counts_per_deg[1] = 1.0; b.servo_offset[1] = -g.encoder_limit;
  CHECK(sc_check_config(&b) == SC_OK, "servo: edges accepted");
  b = g; b.servo_offset[NQ + 1] = g.encoder_limit;
  CHECK(sc_check_config(&b) == SC_OK, "servo: offset at +encoder_limit accepted");
  b = g; b.servo_col[0] = 0; b.servo_col[NQ] = 22;
  CHECK(sc_check_config(&b) == SC_OK, "servo: columns 0 and 22 accepted");
  b = g; b.servo_col[NQ] = -1; b.servo_counts_per_deg[NQ] = NAN; b.joint_lo[NQ] = 5; b.joint_hi[NQ] = 5;
  b.servo_offset[NQ] = INT32_MAX;
  CHECK(sc_check_config(&b) == SC_OK, "servo: a left slot of -1 is not read");
  {
    /* and a controller with it runs: the unused slot's NaN factor and huge offset never reach a command
     * (UBSan: no overflow), its column (the left ankle's) is held like any joint outside the plan */
    int k2, held = 1, st2 = SC_RUNNING;
    b.encoder_limit = 209 * 200;
    CHECK(sc_init(&c, &b, &traj, hold) == SC_OK, "init with a left slot of -1");
    for (k2 = 0; k2 < 20; ++k2) {
      st2 = step_with(&c, INSIDE_R, INSIDE_L, k2, cmd, NULL);
      held &= cmd[T_L_ANKLE] == hold[T_L_ANKLE];
    }
    CHECK(st2 == SC_RUNNING && held, "a joint without its left servo: that column held");
  }
  CHECK(strncmp(sc_error_name(SC_ERR_CFG_SERVO), "config servo map:", 17) == 0, "servo error named");
  b = g; b.theta_lo[1] = b.theta_hi[1];
  CHECK(sc_check_config(&b) == SC_ERR_CFG_THETA, "theta lo = hi refused");
  b = g; b.theta_lo[0] = -PI; b.theta_hi[0] = PI;
  CHECK(sc_check_config(&b) == SC_OK, "theta at +-pi accepted");
  b = g; b.support_lo = b.support_hi;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_SUPPORT, "support lo = hi refused");
  b = g; b.support_lo = -1.0; b.support_hi = 1.0;
  CHECK(sc_check_config(&b) == SC_OK, "support at +-1 m accepted");
  b = g; b.support_lo = 0.01; b.support_hi = 0.05;
  CHECK(sc_check_config(&b) == SC_OK, "a window ahead of the ankle accepted");
  b = g; b.support_lo = -0.05; b.support_hi = -0.01;
  CHECK(sc_check_config(&b) == SC_OK, "a window behind the ankle accepted");
  b = g; b.fsr_min = b.fsr_max;
  CHECK(sc_check_config(&b) == SC_ERR_CFG_FSR_RANGE, "fsr_min = fsr_max refused");
  /* the trajectory and the hold posture */
  traj2 = traj; traj2.n = 1;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_COUNT, "init: one sample");
  traj2.n = SC_MAX_SAMPLES + 1;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_COUNT, "init: too many samples");
  traj2 = traj; traj2.n = 2;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_OK, "init: two samples accepted");
  traj2 = traj; traj2.dt = 0.001;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_DT, "init: dt other than the period");
  /* |dt - period| = 1e-9 exactly (2e-9 - 1e-9 is exact): inside the tolerance */
  b = g; b.period_s = 2e-9; traj2.dt = 1e-9;
  CHECK(sc_init(&c, &b, &traj2, hold) == SC_OK, "init: dt 1e-9 s off the period accepted");
  traj2.dt = 0.0;
  CHECK(sc_init(&c, &b, &traj2, hold) == SC_ERR_DT, "init: dt 2e-9 s off the period refused");
  traj2.dt = NAN;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_DT, "init: dt NaN");
  traj2 = traj; traj2.qdd[399][2] = NAN;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_SAMPLE, "init: NaN sample");
  traj2 = traj; traj2.q[0][0] = INFINITY;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_SAMPLE, "init: infinite sample");
  traj2 = traj; traj2.q[7][2] = NAN;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_SAMPLE, "init: NaN hip sample");
  traj2 = traj; traj2.qd[5][2] = -INFINITY;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_SAMPLE, "init: infinite velocity sample");
  /* what lies beyond the n samples is never read */
  traj2 = traj; traj2.q[traj.n][0] = traj2.qd[traj.n][0] = traj2.qdd[traj.n][0] = NAN;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_OK, "init: a NaN past the last sample is not read");
  CHECK(sc_init(&c, NULL, &traj, hold) == SC_ERR_ARG && sc_init(&c, &g, NULL, hold) == SC_ERR_ARG &&
        sc_init(&c, &g, &traj, NULL) == SC_ERR_ARG && sc_init(NULL, &g, &traj, hold) == SC_ERR_ARG, "init: NULL");
  for (i = 0; i < NS; ++i) {
    int32_t h2[SC_N_JOINTS];
    if (SAG[i] < 0) continue;
    memcpy(h2, hold, sizeof h2);
    h2[SAG[i]] = JHI[i] + 1;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold above its joint's range");
    h2[SAG[i]] = JLO[i] - 1;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold below its joint's range");
  }
  {
    int32_t h2[SC_N_JOINTS];
    int edges_ok = 1;
    for (i = 0; i < NS; ++i) {
      if (SAG[i] < 0) continue;
      memcpy(h2, hold, sizeof h2);
      h2[SAG[i]] = JHI[i];
      if (sc_init(&c, &g, &traj, h2) != SC_OK) edges_ok = 0;
      h2[SAG[i]] = JLO[i];
      if (sc_init(&c, &g, &traj, h2) != SC_OK) edges_ok = 0;
    }
    CHECK(edges_ok, "hold at its joint's range edges accepted");
    memcpy(h2, hold, sizeof h2);
    h2[7] = 209 * 200 + 1;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold of another joint beyond encoder_limit");
    h2[7] = 0; h2[0] = -209 * 200 - 1;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold of joint 0 beyond encoder_limit");
    h2[0] = 0;
    h2[7] = INT32_MIN;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold INT32_MIN");
  }
  CHECK(sc_step(NULL, hold, fr, fl, cmd, NULL) == SC_ERR_ARG && sc_step(&c, NULL, fr, fl, cmd, NULL) == SC_ERR_ARG,
        "step: NULL");
  CHECK(strcmp(sc_error_name(12345), "unknown error") == 0 && strcmp(sc_fault_name(99), "unknown") == 0, "unknown codes");
}

/* sc_foot_zmp on a calibration simple enough to compute by hand: p_i = c_i (a = b = 0), loads linear
 * (L = 0, 0, 1), kgf 2: F = 2 sum c_i = 30, x = 2 (c0 + c2) LX / F - MX = 20 LX / 30 - MX,
 * y = 2 (c0 + c1) LY / F - MY = 24 LY / 30 - MY (every channel a different load) */
static void test_foot_zmp(void) {
  sc_fsr_calibration k;
  double raw[4] = {1, 2, 3, 4}, x, y, f;
  memset(&k, 0, sizeof k);
  k.c[0] = 8; k.c[1] = 4; k.c[2] = 2; k.c[3] = 1;
  k.L[2] = 1.0; k.kgf = 2.0; k.LX = 0.05; k.LY = 0.08; k.MX = 0.01; k.MY = 0.02; k.threshold = 30.0;
  CHECK(sc_foot_zmp(&k, raw, &x, &y, &f) == 1 && f == 30.0 && fabs(x - (20.0 * 0.05 / 30 - 0.01)) < 1e-15 &&
        fabs(y - (24.0 * 0.08 / 30 - 0.02)) < 1e-15, "foot ZMP by hand, force exactly at the threshold: defined");
  k.threshold = 30.5;
  CHECK(sc_foot_zmp(&k, raw, &x, &y, &f) == 0 && f == 30.0 && isnan(x) && isnan(y), "below the threshold: undefined");
}

/* a trajectory of SC_MAX_SAMPLES samples loads and plays to its end (the last interpolation interval
 * read in bounds: checked by the sanitizers) */
static unsigned char big[SC_BLOB_HEADER_BYTES + (size_t)SC_MAX_SAMPLES * SB];
static sc_trajectory big_traj;
static void test_full_capacity(const sc_config *g) {
  size_t len = SC_BLOB_HEADER_BYTES + (size_t)SC_MAX_SAMPLES * SB;
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  int st = 0, done_at = -1, i;
  write_header(big, SC_MAX_SAMPLES, 0.002);
  write_samples(big, SC_MAX_SAMPLES);
  reseal(big, len);
  CHECK(sc_load_trajectory(big, len, NULL, 0.002, &big_traj) == SC_OK && big_traj.n == SC_MAX_SAMPLES,
        "SC_MAX_SAMPLES samples load");
  CHECK(sc_init(&c, g, &big_traj, hold) == SC_OK, "init with SC_MAX_SAMPLES samples");
  for (i = 0; i < SC_MAX_SAMPLES + 5; ++i) {
    st = step_with(&c, INSIDE_R, INSIDE_L, i, cmd, &d);
    if (st == SC_DONE && done_at < 0) done_at = i;
  }
  CHECK(st == SC_DONE && done_at == SC_MAX_SAMPLES - 1 && fabs(d.theta_cmd[1] - (-0.33 - 0.40)) < 1e-9,
        "full-capacity plan ends at its last sample");
  /* the step counters saturate instead of overflowing (UBSan would report it) */
  c.k = 2147483647 - 1; c.stale_steps[0] = 2147483647; c.zmp_out_steps = 2147483647;
  step_with(&c, INSIDE_R, INSIDE_L, 0, cmd, &d);
  step_with(&c, INSIDE_R, INSIDE_L, 1, cmd, &d);
  CHECK(c.k == 2147483647, "step counter saturates");
}

static void test_clean_run_and_model(const sc_config *g) {
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  int k, st = -1, model_ok = 1, u_ok = 1, done_at = -1, held_ok = 1, i;
  int32_t saved0 = hold[0], saved19 = hold[19];
  hold[0] = 123; hold[19] = -77;
  traj.q[traj.n][0] = traj.q[traj.n][1] = traj.qd[traj.n][0] = traj.qdd[traj.n][0] = NAN;   /* never read */
  CHECK(sc_init(&c, g, &traj, hold) == SC_OK, "init");
  /* a clean run: sensors alive, encoders follow, ZMP inside the sole (about +12 mm here) */
  for (k = 0; k < 450; ++k) {
    double q[NQ], qd[NQ], qdd[NQ], u[NQ], x;
    int j, u_close = 1;
    memset(cmd, 0x55, sizeof cmd);
    st = step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
    for (i = 0; i < SC_N_JOINTS; ++i) {
      int driven = 0;
      for (j = 0; j < NS; ++j) driven |= SAG[j] == i;
      if (!driven && cmd[i] != hold[i]) held_ok = 0;
    }
    if (st == SC_DONE && done_at < 0) done_at = k;
    /* the reference at step k is sample k (dt = period); the model ZMP and torques by hand */
    sample(k < 399 ? k / 399.0 : 1.0, q, qd, qdd);
    x = zmp_by_hand(g->params, q, qd, qdd, u);
    if (!(fabs(d.zmp_model - x) < 1e-9)) { model_ok = 0; if (k % 100 == 0) printf("k %d zmp %.12g vs %.12g\n", k, d.zmp_model, x); }
    for (j = 0; j < NQ; ++j) u_close &= fabs(d.u_model[j] - u[j]) < 1e-9;
    if (!u_close) u_ok = 0;
  }
  CHECK(st == SC_DONE && c.fault == SC_FAULT_NONE && done_at == 399, "clean run ends done at the last sample, no fault");
  {
    double fr[4], fl[4], Fr, Fl, yr, yl;
    live(fr, INSIDE_R, 449); live(fl, INSIDE_L, 450);
    yr = foot_by_hand(&g->fsr_right, fr, &Fr); yl = foot_by_hand(&g->fsr_left, fl, &Fl);
    CHECK(fabs(d.zmp_measured - (Fr * yr + Fl * yl) / (Fr + Fl)) < 1e-12 && d.zmp_measured > 0.010 &&
          d.zmp_measured < 0.015, "measured ZMP = force-weighted feet by hand (about +12 mm)");
  }
  CHECK(model_ok, "model ZMP = eq. 1 by hand (1e-9 m) at every step");
  CHECK(u_ok, "model joint torques = moment balance by hand (1e-9 N m) at every step");
  CHECK(cmd[T_L_KNEE] == -cmd[T_R_KNEE] && cmd[T_L_HIP] == -cmd[T_R_HIP] && cmd[T_L_ANKLE] == -cmd[T_R_ANKLE],
        "left leg mirrored");
  /* the final command is the last sample in counts (theta = -DH; knee +209 DH, hip -209 DH, ankle +209 DH) */
  CHECK(cmd[T_R_KNEE] == lround(-(-0.33 - 0.40) * 180 / PI * 209) && cmd[T_R_HIP] == lround((0.0 + 0.33) * 180 / PI * 209)
        && cmd[T_R_ANKLE] == lround(-0.40 * 180 / PI * 209), "final command = last sample in counts");
  hold[0] = saved0; hold[19] = saved19;
  CHECK(held_ok && cmd[0] == 123 && cmd[19] == -77, "other joints held, every command written");
}

static void test_slew_and_blend(const sc_config *g) {
  sc_controller c, c2;
  sc_config g2 = *g;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS], cmd2[SC_N_JOINTS], off = 3 * 209, prev = 0, saved = hold[T_R_KNEE];
  int k, start_ok = 0, joined = 1, smooth = 1;
  /* slew limit: a start far from the first sample moves at most 1 deg per period */
  hold[T_R_KNEE] = 0; hold[T_L_KNEE] = 0;
  sc_init(&c, g, &traj, hold);
  step_with(&c, INSIDE_R, INSIDE_L, 0, cmd, &d);
  CHECK(cmd[T_R_KNEE] == 209 && cmd[T_L_KNEE] == -209, "slew limit: one degree per period");
  /* start blend: commands start at the measured posture (3 deg of knee off the plan) and meet the
   * plan after start_blend_s; without the blend the slew limit moves them at once */
  hold[T_R_KNEE] = saved + off; hold[T_L_KNEE] = -hold[T_R_KNEE];
  g2.start_blend_s = 0.2;
  CHECK(sc_init(&c, g, &traj, hold) == SC_OK && sc_init(&c2, &g2, &traj, hold) == SC_OK, "init blend");
  for (k = 0; k < 200; ++k) {
    step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
    step_with(&c2, INSIDE_R, INSIDE_L, k, cmd2, &d);
    if (k == 0) start_ok = abs(cmd2[T_R_KNEE] - hold[T_R_KNEE]) <= 1 && cmd[T_R_KNEE] != cmd2[T_R_KNEE];
    if (k > 0 && abs(cmd2[T_R_KNEE] - prev) > 40) smooth = 0;
    prev = cmd2[T_R_KNEE];
    if (k * g->period_s >= 0.2 && memcmp(cmd, cmd2, sizeof cmd) != 0) joined = 0;
  }
  CHECK(start_ok, "blend starts at the measured posture");
  /* all three joints off the plan (ankle -2, knee +3, hip +4 deg): the first command is the measured
   * posture on each, and after the blend each is the plan's */
  {
    int32_t h3[SC_N_JOINTS], c3[SC_N_JOINTS];
    sc_controller cb;
    int first_ok = 0;
    memcpy(h3, hold, sizeof h3);
    h3[T_R_ANKLE] -= 2 * 209; h3[T_R_KNEE] = saved + off; h3[T_R_HIP] += 4 * 209;
    h3[T_L_ANKLE] = -h3[T_R_ANKLE]; h3[T_L_KNEE] = -h3[T_R_KNEE]; h3[T_L_HIP] = -h3[T_R_HIP];
    CHECK(sc_init(&cb, &g2, &traj, h3) == SC_OK && sc_init(&c, g, &traj, h3) == SC_OK, "init blend, three joints");
    for (k = 0; k < 150; ++k) {
      step_with(&cb, INSIDE_R, INSIDE_L, k, c3, &d);
      step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
      if (k == 0) first_ok = abs(c3[T_R_ANKLE] - h3[T_R_ANKLE]) <= 1 && abs(c3[T_R_KNEE] - h3[T_R_KNEE]) <= 1 &&
                             abs(c3[T_R_HIP] - h3[T_R_HIP]) <= 1;
    }
    CHECK(first_ok, "blend starts at the measured posture on every joint");
    /* at 0.3 s (past the 0.2 s blend) both command the plan (the unblended one after its slew-limited catch-up) */
    CHECK(memcmp(c3, cmd, sizeof cmd) == 0, "blend meets the plan on every joint");
  }
  CHECK(smooth, "blend moves smoothly (< 0.2 deg per period)");
  CHECK(joined && c.state == SC_RUNNING && c2.state == SC_RUNNING, "blend meets the plan at start_blend_s");
  hold[T_R_KNEE] = saved; hold[T_L_KNEE] = -saved;
}

/* the servo map as data, by hand: a right knee reading 100 counts at theta = 0, a left knee NOT mirrored
 * (the right's factor, its own offset 50), a left hip starting 3 deg off the mirror of the right, a left
 * ankle with the mirrored factor but an offset of its own (30) */
static void test_servo_map_by_hand(sc_config g) {
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS] = {0}, h[SC_N_JOINTS];
  double th_knee0 = (-0.93 - 0.48) * 180 / PI, th_knee1 = (-0.33 - 0.40) * 180 / PI;
  int k, first_ok = 0, st = SC_RUNNING;
  memcpy(h, hold, sizeof h);
  g.servo_offset[1] = 100;                                  /* right knee */
  g.servo_counts_per_deg[NQ + 1] = -209; g.servo_offset[NQ + 1] = 50;   /* left knee, not mirrored */
  g.joint_lo[NQ + 1] = 50 - 209; g.joint_hi[NQ + 1] = 50 + 130 * 209;
  g.joint_lo[1] = 100 - 209; g.joint_hi[1] = 100 + 130 * 209;
  g.servo_offset[NQ] = 30; g.joint_lo[NQ] += 30; g.joint_hi[NQ] += 30;   /* left ankle: mirrored factor, own offset */
  g.start_blend_s = 0.2;
  h[T_L_ANKLE] = -h[T_R_ANKLE];                                   /* the counts mirrored, the angles 30 counts apart */
  h[T_R_KNEE] = 100 + (int32_t)lround(-209 * th_knee0) + 2 * 209;   /* seated 2 deg of knee off the plan */
  h[T_L_KNEE] = 50 + (int32_t)lround(-209 * th_knee0);
  h[T_L_HIP] = -h[T_R_HIP] + 3 * 209;                             /* not the mirror of the right hip */
  CHECK(sc_init(&c, &g, &traj, h) == SC_OK, "init with offsets and an unmirrored left knee");
  for (k = 0; k < 400 && st == SC_RUNNING; ++k) {
    st = step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
    if (k == 0)   /* the blend starts at the measured posture on the offset servo; the left hip slews alone */
      first_ok = abs(cmd[T_R_KNEE] - h[T_R_KNEE]) <= 1 && abs(cmd[T_L_HIP] - h[T_L_HIP]) <= 209 &&
                 cmd[T_L_HIP] != -cmd[T_R_HIP];
  }
  CHECK(first_ok, "offset servo: the blend starts at its measured count; an unmirrored hold is not mirrored");
  CHECK(st == SC_DONE && cmd[T_R_KNEE] == 100 + lround(-209 * th_knee1) && cmd[T_L_KNEE] == 50 + lround(-209 * th_knee1),
        "final knee commands = offset + counts per degree x theta, each leg its own");
  CHECK(cmd[T_L_HIP] == -cmd[T_R_HIP], "the left hip joins the mirror of the right once the slew allows");
  CHECK(cmd[T_L_ANKLE] == 30 + lround(209 * 0.40 * 180 / PI) && cmd[T_R_ANKLE] == lround(-209 * 0.40 * 180 / PI),
        "a mirrored factor with its own offset: not the right's command negated");
}

static void test_clamp(sc_config g) {
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  int k;
  size_t len;
  /* clamp: a reference past the knee's range (theta2 = q2 - q1 > 0) is commanded at the limit (0) */
  knee_extra = 1.2;
  len = make_blob(400, 0.002);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj) == SC_OK, "load the clamp plan");
  g.max_step_deg = 90.0;
  sc_init(&c, &g, &traj, hold);
  for (k = 0; k < 400; ++k) step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
  CHECK(c.fault == SC_FAULT_NONE && cmd[T_R_KNEE] == 0 && d.theta_cmd[1] == g.theta_hi[1], "clamped to the knee range");
  knee_extra = 0.0;
  /* each joint its own limits: a window the plan leaves (ankle above 0.45, knee below -0.8, hip below 0.9 rad) */
  len = make_blob(400, 0.002);
  sc_load_trajectory(blob, len, NULL, 0.002, &traj);
  g.theta_lo[0] = 0.45; g.theta_hi[0] = 0.6; g.theta_lo[1] = -1.5; g.theta_hi[1] = -0.8;
  g.theta_lo[2] = 0.9; g.theta_hi[2] = 1.5;
  sc_init(&c, &g, &traj, hold);
  for (k = 0; k < 400; ++k) step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
  CHECK(d.theta_cmd[0] == 0.45 && d.theta_cmd[1] == -0.8 && d.theta_cmd[2] == 0.9 &&
        cmd[T_R_ANKLE] == lround(-0.45 * 180 / PI * 209) && cmd[T_R_KNEE] == lround(0.8 * 180 / PI * 209) &&
        cmd[T_R_HIP] == lround(0.9 * 180 / PI * 209), "each joint clamped to its own range");
}

int main(void) {
  sc_config g;
  seated_hold();
  test_blob();
  config(&g);
  test_config_validation();
  test_clean_run_and_model(&g);
  test_slew_and_blend(&g);
  run_watchdog_tests(&g);
  test_foot_zmp();
  test_full_capacity(&g);
  test_servo_map_by_hand(g);
  test_clamp(g);
  printf("%d passed, %d failed\n", passed, failed);
  return failed != 0;
}
