/* Unit tests of the controller in C (run by ctest and by tests/test_controller.py, also under
 * -fsanitize=address,undefined).  Prints "N passed, N failed".
 *
 * Expected values come from outside the controller: blob bytes written here by hand, the model's ZMP
 * and joint torques from eq. 1 and a moment balance written out below (point masses at the link tips),
 * joint ranges in counts from robot.toml's DH ranges times the encoder signs, by hand. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "standup_controller.h"

#define PI 3.14159265358979323846

static int passed = 0, failed = 0;
#define CHECK(cond, what) do { if (cond) ++passed; else { ++failed; printf("FAIL %s (line %d)\n", what, __LINE__); } } while (0)

static sc_trajectory traj, traj2;
static unsigned char blob[SC_BLOB_HEADER_BYTES + 400 * 9 * 8];

static void wr_u32(unsigned char *p, unsigned v) { p[0] = v; p[1] = v >> 8; p[2] = v >> 16; p[3] = v >> 24; }
static void wr_f64(unsigned char *p, double d) {
  unsigned long long u; int i; memcpy(&u, &d, 8); for (i = 0; i < 8; ++i) p[i] = (unsigned char)(u >> (8 * i));
}
static unsigned fnv(unsigned h, const unsigned char *p, size_t n) {
  size_t i; for (i = 0; i < n; ++i) { h ^= p[i]; h *= 16777619u; } return h & 0xFFFFFFFFu;
}
/* checksum over the header's first 60 bytes and the payload, at byte 60 */
static void reseal(unsigned char *b, size_t len) { wr_u32(b + 60, fnv(fnv(2166136261u, b, 60), b + 64, len - 64)); }

static double knee_extra = 0.0;     /* added to q2 at the end: drives the knee past its limit */

/* the test plan: sample k of n at s = k / (n - 1) */
static void sample(double s, double q[3], double qd[3], double qdd[3]) {
  q[0] = 0.48 - 0.08 * s; q[1] = -0.93 + 0.6 * s + knee_extra * s; q[2] = 0.20 - 0.2 * s;
  qd[0] = 0.2; qd[1] = -0.5 + s; qd[2] = 0.4 * s;            /* not the derivatives of q: only the */
  qdd[0] = 1.0 - 2.0 * s; qdd[1] = 0.7; qdd[2] = -0.9 * s;   /* model diagnostics read them */
}

static size_t make_blob(int n, double dt) {
  size_t k, j, len = SC_BLOB_HEADER_BYTES + (size_t)n * 72;
  memset(blob, 0, sizeof blob);
  memcpy(blob, "SUTRAJ02", 8);
  wr_u32(blob + 8, (unsigned)n);
  wr_u32(blob + 12, 72);
  wr_f64(blob + 16, dt);
  memcpy(blob + 24, "0123456789abcdef", 16);
  wr_u32(blob + 40, 64);
  for (k = 0; k < (size_t)n; ++k) {
    double q[3], qd[3], qdd[3];
    sample((double)k / (n - 1), q, qd, qdd);
    for (j = 0; j < 3; ++j) {
      wr_f64(blob + 64 + (k * 9 + j) * 8, q[j]);
      wr_f64(blob + 64 + (k * 9 + 3 + j) * 8, qd[j]);
      wr_f64(blob + 64 + (k * 9 + 6 + j) * 8, qdd[j]);
    }
  }
  reseal(blob, len);
  return len;
}

/* robot.toml [joints] DH ranges (deg, right leg) hip [-82, 71], knee [-1, 130], ankle [-61, 61] times
 * the encoder signs (hip -209, knee +209, ankle +209 counts per DH degree); the left leg mirrored */
static const int32_t JLO[6] = {-71 * 209, -1 * 209, -61 * 209, -82 * 209, -130 * 209, -61 * 209};
static const int32_t JHI[6] = {82 * 209, 130 * 209, 61 * 209, 71 * 209, 1 * 209, 61 * 209};
static const int SAG[6] = {SC_R_HIP, SC_R_KNEE, SC_R_ANKLE, SC_L_HIP, SC_L_KNEE, SC_L_ANKLE};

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
  memcpy(g->joint_lo, JLO, sizeof JLO); memcpy(g->joint_hi, JHI, sizeof JHI);
  memcpy(g->fsr_right.a, a, sizeof a); memcpy(g->fsr_right.b, b, sizeof b); memcpy(g->fsr_right.c, c, sizeof c);
  memcpy(g->fsr_right.L, L, sizeof L);
  g->fsr_right.LX = 0.047; g->fsr_right.LY = 0.083; g->fsr_right.MX = 0.0185; g->fsr_right.MY = 0.0275;
  g->fsr_right.kgf = 0.00981; g->fsr_right.threshold = 10.0;
  g->fsr_left = g->fsr_right;
}

/* eq. 1 by hand for point masses m_i at the link tips, heights from the sole (ankle h above it), and
 * each joint's torque from the moment balance of the links beyond it (u_k: link k-1 on link k) */
static double zmp_by_hand(const double *p, const double *q, const double *qd, const double *qdd, double u[3]) {
  double x[4] = {0}, z[4] = {0}, xa[4] = {0}, za[4] = {0}, num = 0.0, den = 0.0;
  int i, k;
  for (i = 1; i <= 3; ++i) {
    double l = p[4 + i], s = sin(q[i - 1]), co = cos(q[i - 1]);
    x[i] = x[i - 1] + l * s; z[i] = z[i - 1] + l * co;
    xa[i] = xa[i - 1] + l * (co * qdd[i - 1] - s * qd[i - 1] * qd[i - 1]);
    za[i] = za[i - 1] + l * (-s * qdd[i - 1] - co * qd[i - 1] * qd[i - 1]);
    num += p[1 + i] * (x[i] * (za[i] + p[0]) - (z[i] + p[1]) * xa[i]);
    den += p[1 + i] * (za[i] + p[0]);
  }
  for (k = 1; k <= 3; ++k) {
    u[k - 1] = 0.0;
    for (i = k; i <= 3; ++i)
      u[k - 1] -= p[1 + i] * ((x[i] - x[k - 1]) * (za[i] + p[0]) - (z[i] - z[k - 1]) * xa[i]);
  }
  return num / den;
}

/* a foot's ZMP (y, sagittal) and force from raw FSR values: the formula of fsr.toml / the data README */
static double foot_by_hand(const sc_fsr_calibration *k, const double *s, double *force) {
  double p[4], qn[4], r = 0.0;
  int i;
  for (i = 0; i < 4; ++i) {
    p[i] = k->a[i] * s[i] * s[i] + k->b[i] * s[i] + k->c[i];
    qn[i] = k->L[0] * pow(p[i], 3) + k->L[1] * p[i] * p[i] + k->L[2] * p[i];
    r += p[i];
  }
  *force = (k->L[0] * pow(r, 3) + k->L[1] * r * r + k->L[2] * r) * k->kgf;
  return (qn[0] + qn[1]) * k->LY * k->kgf / *force - k->MY;
}

/* foot sensor readings (raw counts, from the calibration by hand): both feet about +12 mm, past the toe
 * (+72 mm), behind the heel (-61 mm), and an unloaded foot (force below the threshold: undefined) */
static const double INSIDE_R[4] = {400, 350, 410, 360}, INSIDE_L[4] = {380, 340, 390, 350};
static const double TOE[4] = {378.6, 360.3, 235.7, 215.1}, HEEL[4] = {185.2, 207.0, 415.4, 379.7};
static const double UNLOADED[4] = {10, 11, 12, 13};

/* live sensors: the pattern p with a jitter of +-0.5 on one channel per step (never frozen) */
static void live(double *out, const double *p, int k) {
  memcpy(out, p, 4 * sizeof *out);
  out[k % 4] += (k % 2) ? 0.5 : -0.5;
}

static int32_t hold[SC_N_JOINTS];
static void seated_hold(void) {
  memset(hold, 0, sizeof hold);
  hold[SC_R_ANKLE] = (int32_t)lround(-0.48 * 180 / PI * 209); hold[SC_L_ANKLE] = -hold[SC_R_ANKLE];
  hold[SC_R_KNEE] = (int32_t)lround(-(-0.93 - 0.48) * 180 / PI * 209); hold[SC_L_KNEE] = -hold[SC_R_KNEE];
  hold[SC_R_HIP] = (int32_t)lround((0.20 + 0.93) * 180 / PI * 209); hold[SC_L_HIP] = -hold[SC_R_HIP];
}

/* one step with perfect encoders (= the last command) and the given sensor patterns */
static int step_with(sc_controller *c, const double *r, const double *l, int k, int32_t *cmd, sc_diagnostics *d) {
  int32_t enc[SC_N_JOINTS];
  double fr[4], fl[4];
  memcpy(enc, c->last_cmd, sizeof enc);
  live(fr, r, k); live(fl, l, k + 1);
  return sc_step(c, enc, fr, fl, cmd, d);
}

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
  wr_u32(blob + 8, 1); reseal(blob, 64 + 72);
  CHECK(sc_load_trajectory(blob, 64 + 72, NULL, 0.002, &traj2) == SC_ERR_COUNT, "one sample");
  wr_u32(blob + 8, SC_MAX_SAMPLES + 1); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_COUNT, "more samples than the controller holds");
  wr_u32(blob + 8, 0xFFFFFFFFu); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_COUNT, "count 2^32 - 1");
  len = make_blob(400, 0.002);
  wr_u32(blob + 12, 80); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_SIZE, "sample size field");
  wr_u32(blob + 12, 72); wr_u32(blob + 40, 128); reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_SIZE, "header size field");
  wr_u32(blob + 40, 64); blob[50] = 1; reseal(blob, len);
  CHECK(sc_load_trajectory(blob, len, NULL, 0.002, &traj2) == SC_ERR_RESERVED, "reserved byte set");
  /* a non-finite sample with a valid checksum: refused, and nothing loaded */
  {
    static const double bad[3] = {NAN, INFINITY, -INFINITY};
    static const size_t at[3] = {64 + 72 * 50 + 8, 64 + 72 * 399 + 24 + 16, 64 + 72 * 7 + 48};   /* q, qd, qdd */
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
  /* every single-byte change of a small blob is refused (FNV-1a: each step is a bijection of the state,
   * so one changed byte always changes the checksum) */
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
  CHECK(make_blob(400, 0.002) > 0 && sc_load_trajectory(blob, 64 + 400 * 72, NULL, 0.002, &traj) == SC_OK, "reload");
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
  for (i = 0; i < 6; ++i) {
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
  for (i = 0; i < 6; ++i) { b.joint_lo[i] = -1; b.joint_hi[i] = 1; }
  CHECK(sc_check_config(&b) == SC_OK, "encoder_limit 1, joint ranges at +-encoder_limit accepted");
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
  traj2 = traj; traj2.qd[5][1] = -INFINITY;
  CHECK(sc_init(&c, &g, &traj2, hold) == SC_ERR_SAMPLE, "init: infinite velocity sample");
  CHECK(sc_init(&c, NULL, &traj, hold) == SC_ERR_ARG && sc_init(&c, &g, NULL, hold) == SC_ERR_ARG &&
        sc_init(&c, &g, &traj, NULL) == SC_ERR_ARG && sc_init(NULL, &g, &traj, hold) == SC_ERR_ARG, "init: NULL");
  for (i = 0; i < 6; ++i) {
    int32_t h2[SC_N_JOINTS];
    memcpy(h2, hold, sizeof h2);
    h2[SAG[i]] = JHI[i] + 1;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold above its joint's range");
    h2[SAG[i]] = JLO[i] - 1;
    CHECK(sc_init(&c, &g, &traj, h2) == SC_ERR_HOLD, "hold below its joint's range");
  }
  {
    int32_t h2[SC_N_JOINTS];
    int edges_ok = 1;
    for (i = 0; i < 6; ++i) {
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
 * (L = 0, 0, 1), kgf 2: F = 2 sum c_i = 32, x = 2 (c0 + c2) LX / F - MX = 20 LX / 32 - MX,
 * y = 2 (c0 + c1) LY / F - MY = 24 LY / 32 - MY */
static void test_foot_zmp(void) {
  sc_fsr_calibration k;
  double raw[4] = {1, 2, 3, 4}, x, y, f;
  memset(&k, 0, sizeof k);
  k.c[0] = 8; k.c[1] = 4; k.c[2] = 2; k.c[3] = 2;
  k.L[2] = 1.0; k.kgf = 2.0; k.LX = 0.05; k.LY = 0.08; k.MX = 0.01; k.MY = 0.02; k.threshold = 32.0;
  CHECK(sc_foot_zmp(&k, raw, &x, &y, &f) == 1 && f == 32.0 && fabs(x - (20.0 * 0.05 / 32 - 0.01)) < 1e-15 &&
        fabs(y - (24.0 * 0.08 / 32 - 0.02)) < 1e-15, "foot ZMP by hand, force exactly at the threshold: defined");
  k.threshold = 32.5;
  CHECK(sc_foot_zmp(&k, raw, &x, &y, &f) == 0 && f == 32.0 && isnan(x) && isnan(y), "below the threshold: undefined");
}

/* a trajectory of SC_MAX_SAMPLES samples loads and plays to its end (the last interpolation interval
 * read in bounds: checked by the sanitizers) */
static unsigned char big[SC_BLOB_HEADER_BYTES + (size_t)SC_MAX_SAMPLES * 72];
static sc_trajectory big_traj;
static void test_full_capacity(const sc_config *g) {
  size_t len = SC_BLOB_HEADER_BYTES + (size_t)SC_MAX_SAMPLES * 72, k;
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  int st = 0, done_at = -1, i;
  memcpy(big, blob, 64);
  memcpy(big, "SUTRAJ02", 8); wr_u32(big + 8, SC_MAX_SAMPLES); wr_u32(big + 12, 72); wr_f64(big + 16, 0.002);
  wr_u32(big + 40, 64);
  memset(big + 44, 0, 16);
  for (k = 0; k < SC_MAX_SAMPLES; ++k) {
    double q[3], qd[3], qdd[3];
    int j;
    sample((double)k / (SC_MAX_SAMPLES - 1), q, qd, qdd);
    for (j = 0; j < 3; ++j) {
      wr_f64(big + 64 + (k * 9 + j) * 8, q[j]);
      wr_f64(big + 64 + (k * 9 + 3 + j) * 8, qd[j]);
      wr_f64(big + 64 + (k * 9 + 6 + j) * 8, qdd[j]);
    }
  }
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

/* sensors reading exactly 0 from the first step: the first reading is never "unchanged" (the previous
 * readings start as NaN), so 25 unchanged periods (steps 1..25) are tolerated and step 26 faults */
static void test_stale_from_start(const sc_config *g) {
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  double zero[4] = {0, 0, 0, 0};
  int k, st = 0;
  sc_init(&c, g, &traj, hold);
  for (k = 0; k <= 25; ++k) st = sc_step(&c, c.last_cmd, zero, zero, cmd, &d);
  CHECK(st == SC_RUNNING, "stale: the first reading counts as changed");
  st = sc_step(&c, c.last_cmd, zero, zero, cmd, &d);
  CHECK(st == SC_FAULT && c.fault == SC_FAULT_SENSOR_STALE, "stale: the 26th unchanged reading faults");
}

static void test_clean_run_and_model(const sc_config *g) {
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  int k, st = -1, model_ok = 1, u_ok = 1, done_at = -1, held_ok = 1, i;
  int32_t saved0 = hold[0], saved20 = hold[20];
  hold[0] = 123; hold[20] = -77;
  CHECK(sc_init(&c, g, &traj, hold) == SC_OK, "init");
  /* a clean run: sensors alive, encoders follow, ZMP inside the sole (about +12 mm here) */
  for (k = 0; k < 450; ++k) {
    double q[3], qd[3], qdd[3], u[3], x;
    memset(cmd, 0x55, sizeof cmd);
    st = step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
    for (i = 0; i < SC_N_JOINTS; ++i)
      if (i != SC_R_HIP && i != SC_R_KNEE && i != SC_R_ANKLE && i != SC_L_HIP && i != SC_L_KNEE && i != SC_L_ANKLE &&
          cmd[i] != hold[i]) held_ok = 0;
    if (st == SC_DONE && done_at < 0) done_at = k;
    /* the reference at step k is sample k (dt = period); the model ZMP and torques by hand */
    sample(k < 399 ? k / 399.0 : 1.0, q, qd, qdd);
    x = zmp_by_hand(g->params, q, qd, qdd, u);
    if (!(fabs(d.zmp_model - x) < 1e-9)) { model_ok = 0; if (k % 100 == 0) printf("k %d zmp %.12g vs %.12g\n", k, d.zmp_model, x); }
    if (!(fabs(d.u_model[0] - u[0]) < 1e-9 && fabs(d.u_model[1] - u[1]) < 1e-9 && fabs(d.u_model[2] - u[2]) < 1e-9))
      u_ok = 0;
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
  CHECK(cmd[SC_L_KNEE] == -cmd[SC_R_KNEE] && cmd[SC_L_HIP] == -cmd[SC_R_HIP] && cmd[SC_L_ANKLE] == -cmd[SC_R_ANKLE],
        "left leg mirrored");
  /* the final command is the last sample in counts (theta = -DH; knee +209 DH, hip -209 DH, ankle +209 DH) */
  CHECK(cmd[SC_R_KNEE] == lround(-(-0.33 - 0.40) * 180 / PI * 209) && cmd[SC_R_HIP] == lround((0.0 + 0.33) * 180 / PI * 209)
        && cmd[SC_R_ANKLE] == lround(-0.40 * 180 / PI * 209), "final command = last sample in counts");
  hold[0] = saved0; hold[20] = saved20;
  CHECK(held_ok && cmd[0] == 123 && cmd[20] == -77, "other joints held, every command written");
}

static void test_slew_and_blend(const sc_config *g) {
  sc_controller c, c2;
  sc_config g2 = *g;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS], cmd2[SC_N_JOINTS], off = 3 * 209, prev = 0, saved = hold[SC_R_KNEE];
  int k, start_ok = 0, joined = 1, smooth = 1;
  /* slew limit: a start far from the first sample moves at most 1 deg per period */
  hold[SC_R_KNEE] = 0; hold[SC_L_KNEE] = 0;
  sc_init(&c, g, &traj, hold);
  step_with(&c, INSIDE_R, INSIDE_L, 0, cmd, &d);
  CHECK(cmd[SC_R_KNEE] == 209 && cmd[SC_L_KNEE] == -209, "slew limit: one degree per period");
  /* start blend: commands start at the measured posture (3 deg of knee off the plan) and meet the
   * plan after start_blend_s; without the blend the slew limit moves them at once */
  hold[SC_R_KNEE] = saved + off; hold[SC_L_KNEE] = -hold[SC_R_KNEE];
  g2.start_blend_s = 0.2;
  CHECK(sc_init(&c, g, &traj, hold) == SC_OK && sc_init(&c2, &g2, &traj, hold) == SC_OK, "init blend");
  for (k = 0; k < 200; ++k) {
    step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
    step_with(&c2, INSIDE_R, INSIDE_L, k, cmd2, &d);
    if (k == 0) start_ok = abs(cmd2[SC_R_KNEE] - hold[SC_R_KNEE]) <= 1 && cmd[SC_R_KNEE] != cmd2[SC_R_KNEE];
    if (k > 0 && abs(cmd2[SC_R_KNEE] - prev) > 40) smooth = 0;
    prev = cmd2[SC_R_KNEE];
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
    h3[SC_R_ANKLE] -= 2 * 209; h3[SC_R_KNEE] = saved + off; h3[SC_R_HIP] += 4 * 209;
    h3[SC_L_ANKLE] = -h3[SC_R_ANKLE]; h3[SC_L_KNEE] = -h3[SC_R_KNEE]; h3[SC_L_HIP] = -h3[SC_R_HIP];
    CHECK(sc_init(&cb, &g2, &traj, h3) == SC_OK && sc_init(&c, g, &traj, h3) == SC_OK, "init blend, three joints");
    for (k = 0; k < 150; ++k) {
      step_with(&cb, INSIDE_R, INSIDE_L, k, c3, &d);
      step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
      if (k == 0) first_ok = abs(c3[SC_R_ANKLE] - h3[SC_R_ANKLE]) <= 1 && abs(c3[SC_R_KNEE] - h3[SC_R_KNEE]) <= 1 &&
                             abs(c3[SC_R_HIP] - h3[SC_R_HIP]) <= 1;
    }
    CHECK(first_ok, "blend starts at the measured posture on every joint");
    /* at 0.3 s (past the 0.2 s blend) both command the plan (the unblended one after its slew-limited catch-up) */
    CHECK(memcmp(c3, cmd, sizeof cmd) == 0, "blend meets the plan on every joint");
  }
  CHECK(smooth, "blend moves smoothly (< 0.2 deg per period)");
  CHECK(joined && c.state == SC_RUNNING && c2.state == SC_RUNNING, "blend meets the plan at start_blend_s");
  hold[SC_R_KNEE] = saved; hold[SC_L_KNEE] = -saved;
}

/* The ZMP watchdog's timing at 1 ms: zmp_out_time_s = 0.1 s tolerates 100 periods outside, faults on the
 * 101st; back inside resets the count.  Returns the number of periods outside before the fault (0: none). */
static int zmp_run(double seat_off, const double *pattern_out, int n_out, const double *between, int n_between,
                   int n_out2, int *fault_code) {
  static sc_trajectory t1;
  sc_config g;
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  int k = 0, i, outside = 0;
  config(&g);
  g.period_s = 0.001; g.zmp_out_time_s = 0.1; g.seat_off_s = seat_off;
  make_blob(400, 0.001);
  if (sc_load_trajectory(blob, 64 + 400 * 72, NULL, 0.001, &t1) != SC_OK || sc_init(&c, &g, &t1, hold) != SC_OK) return -1;
  for (i = 0; i < 20; ++i, ++k) step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
  for (i = 0; i < n_out && c.state == SC_RUNNING; ++i, ++k) { step_with(&c, pattern_out, pattern_out, k, cmd, &d); ++outside; }
  for (i = 0; i < n_between && c.state == SC_RUNNING; ++i, ++k) step_with(&c, between, between, k, cmd, &d);
  for (i = 0; i < n_out2 && c.state == SC_RUNNING; ++i, ++k) { step_with(&c, pattern_out, pattern_out, k, cmd, &d); ++outside; }
  *fault_code = c.fault;
  return c.state == SC_FAULT ? outside : 0;
}

/* a ZMP exactly on the window's edge counts as inside: a calibration that gives y = LY - MY exactly
 * whatever the raw values (p_i = c_i, all load on channel 0, a power of two) */
static int edge_run(double seat_off, int upper) {
  static sc_trajectory t1;
  sc_config g;
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS];
  double y;
  int k;
  config(&g);
  g.period_s = 0.001; g.zmp_out_time_s = 0.01; g.seat_off_s = seat_off;
  memset(&g.fsr_right, 0, sizeof g.fsr_right);
  g.fsr_right.c[0] = 64.0; g.fsr_right.L[2] = 1.0; g.fsr_right.kgf = 1.0; g.fsr_right.threshold = 10.0;
  g.fsr_right.LX = 0.05; g.fsr_right.LY = 0.08; g.fsr_right.MY = 0.02;
  g.fsr_left = g.fsr_right;
  y = 64.0 * 0.08 * 1.0 / 64.0 - 0.02;
  if (upper) { g.support_hi = y; g.support_lo = y - 0.1; } else { g.support_lo = y; g.support_hi = y + 0.1; }
  make_blob(400, 0.001);
  if (sc_load_trajectory(blob, 64 + 400 * 72, NULL, 0.001, &t1) != SC_OK || sc_init(&c, &g, &t1, hold) != SC_OK) return -1;
  for (k = 0; k < 100; ++k) step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
  return d.zmp_measured == y && c.state == SC_RUNNING;
}

static void test_zmp_watchdog(void) {
  int code, n;
  CHECK(edge_run(100.0, 1) == 1, "before seat-off: a ZMP exactly on the toe edge is inside");
  CHECK(edge_run(0.0, 1) == 1 && edge_run(0.0, 0) == 1, "after seat-off: a ZMP exactly on either edge is inside");
  /* after seat-off (seat_off 0): either edge */
  n = zmp_run(0.0, TOE, 100, NULL, 0, 0, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "after seat-off: 100 periods past the toe tolerated");
  n = zmp_run(0.0, TOE, 101, NULL, 0, 0, &code);
  CHECK(n == 101 && code == SC_FAULT_ZMP, "after seat-off: the 101st period past the toe faults");
  n = zmp_run(0.0, HEEL, 100, NULL, 0, 0, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "after seat-off: 100 periods behind the heel tolerated");
  n = zmp_run(0.0, HEEL, 200, NULL, 0, 0, &code);
  CHECK(n == 101 && code == SC_FAULT_ZMP, "after seat-off: the 101st period behind the heel faults");
  n = zmp_run(0.0, UNLOADED, 200, NULL, 0, 0, &code);
  CHECK(n == 101 && code == SC_FAULT_ZMP, "after seat-off: an undefined ZMP counts as outside");
  /* reset on return inside */
  n = zmp_run(0.0, TOE, 80, INSIDE_R, 1, 80, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "after seat-off: one period back inside resets the count");
  n = zmp_run(0.0, TOE, 80, INSIDE_R, 1, 101, &code);
  CHECK(n == 80 + 101 && code == SC_FAULT_ZMP, "after seat-off: after a reset the full time again");
  /* before seat-off: the toe edge only */
  n = zmp_run(100.0, HEEL, 300, NULL, 0, 0, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "before seat-off: behind the heel is no fault (the chair)");
  n = zmp_run(100.0, TOE, 100, NULL, 0, 0, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "before seat-off: 100 periods past the toe tolerated");
  n = zmp_run(100.0, TOE, 101, NULL, 0, 0, &code);
  CHECK(n == 101 && code == SC_FAULT_ZMP, "before seat-off: the 101st period past the toe faults");
  n = zmp_run(100.0, TOE, 80, HEEL, 1, 80, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "before seat-off: back behind the toe resets the count");
  n = zmp_run(100.0, TOE, 60, UNLOADED, 30, 40, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "before seat-off: an undefined ZMP does not count...");
  n = zmp_run(100.0, TOE, 60, UNLOADED, 30, 41, &code);
  CHECK(n == 101 && code == SC_FAULT_ZMP, "...and does not reset the count");
  n = zmp_run(100.0, UNLOADED, 300, NULL, 0, 0, &code);
  CHECK(n == 0 && code == SC_FAULT_NONE, "before seat-off: unloaded feet are no fault");
  /* the switch at seat-off: behind the heel (from step 20) is tolerated until seat_off_s (steps 20..70:
   * 51 periods), then counts */
  /* at t = seat_off_s exactly (50 x 1 ms = 0.05 in doubles) the heel edge already counts: 30 periods
   * behind the heel before it (steps 20..49), then 101 */
  n = zmp_run(0.05, HEEL, 200, NULL, 0, 0, &code);
  CHECK(n == 30 + 101 && code == SC_FAULT_ZMP, "behind the heel counts from t = seat_off_s on");
  n = zmp_run(0.0705, HEEL, 200, NULL, 0, 0, &code);
  CHECK(n == 51 + 101 && code == SC_FAULT_ZMP, "behind the heel counts from seat-off on");
}

/* sensors of one foot frozen: stale_time_s 0.05 s at 2 ms tolerates 25 unchanged periods, faults on the 26th */
static void test_stale_per_foot(const sc_config *g) {
  int foot, extra;
  for (foot = 0; foot < 3; ++foot)
    for (extra = 25; extra <= 26; ++extra) {
      sc_controller c;
      sc_diagnostics d;
      int32_t cmd[SC_N_JOINTS], enc[SC_N_JOINTS];
      double fr[4], fl[4], frozen_r[4], frozen_l[4];
      int k;
      sc_init(&c, g, &traj, hold);
      for (k = 0; k < 30; ++k) step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
      live(frozen_r, INSIDE_R, k - 1); live(frozen_l, INSIDE_L, k);     /* the last values sent */
      for (; k < 30 + extra; ++k) {
        memcpy(enc, c.last_cmd, sizeof enc);
        live(fr, INSIDE_R, k); live(fl, INSIDE_L, k + 1);
        if (foot != 1) memcpy(fr, frozen_r, sizeof fr);
        if (foot != 0) memcpy(fl, frozen_l, sizeof fl);
        sc_step(&c, enc, fr, fl, cmd, &d);
      }
      if (extra == 25) CHECK(c.state == SC_RUNNING, "stale: 25 unchanged periods tolerated");
      else CHECK(c.state == SC_FAULT && c.fault == SC_FAULT_SENSOR_STALE,
                 foot == 0 ? "stale: right foot alone frozen" : foot == 1 ? "stale: left foot alone frozen" : "stale: both");
    }
  /* one channel of a foot changing is enough */
  {
    sc_controller c;
    sc_diagnostics d;
    int32_t cmd[SC_N_JOINTS], enc[SC_N_JOINTS];
    double fr[4], fl[4];
    int k;
    sc_init(&c, g, &traj, hold);
    for (k = 0; k < 100; ++k) {
      memcpy(enc, c.last_cmd, sizeof enc);
      memcpy(fr, INSIDE_R, sizeof fr); memcpy(fl, INSIDE_L, sizeof fl);
      fr[3] += k % 2; fl[0] += k % 2;
      sc_step(&c, enc, fr, fl, cmd, &d);
    }
    CHECK(c.state == SC_RUNNING, "stale: one live channel per foot is no fault");
  }
}

/* encoder range (each sagittal joint its own, from robot.toml; the others +-encoder_limit) and tracking,
 * both legs; fault code recorded on the step */
static int one_step_fault(const sc_config *g, int col, int32_t value, int relative) {
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS], enc[SC_N_JOINTS];
  double fr[4], fl[4];
  sc_init(&c, g, &traj, hold);
  step_with(&c, INSIDE_R, INSIDE_L, 0, cmd, &d);
  memcpy(enc, c.last_cmd, sizeof enc);
  enc[col] = relative ? enc[col] + value : value;
  live(fr, INSIDE_R, 1); live(fl, INSIDE_L, 2);
  sc_step(&c, enc, fr, fl, cmd, &d);
  return c.state == SC_FAULT ? c.fault : SC_FAULT_NONE;
}

static void test_encoders(const sc_config *g) {
  sc_config wide = *g;
  int j, i, ok_edges = 1, bad_out = 1, ok_other = 1, ok_track = 1, bad_track = 1, ub = 1;
  wide.tracking_limit_deg = 90.0;
  for (j = 0; j < 6; ++j) {
    /* at the edge: no range fault (tracking may trip for far edges: checked separately) */
    if (one_step_fault(&wide, SAG[j], JHI[j], 0) == SC_FAULT_ENCODER_RANGE) ok_edges = 0;
    if (one_step_fault(&wide, SAG[j], JLO[j], 0) == SC_FAULT_ENCODER_RANGE) ok_edges = 0;
    if (one_step_fault(&wide, SAG[j], JHI[j] + 1, 0) != SC_FAULT_ENCODER_RANGE) bad_out = 0;
    if (one_step_fault(&wide, SAG[j], JLO[j] - 1, 0) != SC_FAULT_ENCODER_RANGE) bad_out = 0;
    /* tracking 10 deg = 2090 counts either way, both legs */
    if (one_step_fault(g, SAG[j], 2090, 1) != SC_FAULT_NONE || one_step_fault(g, SAG[j], -2090, 1) != SC_FAULT_NONE)
      ok_track = 0;
    if (one_step_fault(g, SAG[j], 2091, 1) != SC_FAULT_TRACKING || one_step_fault(g, SAG[j], -2091, 1) != SC_FAULT_TRACKING)
      bad_track = 0;
    if (one_step_fault(g, SAG[j], INT32_MIN, 0) != SC_FAULT_ENCODER_RANGE ||
        one_step_fault(g, SAG[j], INT32_MAX, 0) != SC_FAULT_ENCODER_RANGE) ub = 0;
  }
  CHECK(ok_edges, "encoder at its joint's range edge: no range fault");
  CHECK(bad_out, "encoder one count outside its joint's range (either leg): range fault");
  CHECK(ok_track, "tracking: 10 deg off tolerated, both legs");
  CHECK(bad_track, "tracking: 10 deg + 1 count off faults, both legs");
  CHECK(ub, "INT32_MIN / INT32_MAX counts: range fault (no overflow)");
  CHECK(one_step_fault(g, SC_L_KNEE, -30000, 0) == SC_FAULT_ENCODER_RANGE, "l_knee = -30000 is a range fault");
  CHECK(one_step_fault(&wide, SC_R_KNEE, -20000, 0) == SC_FAULT_ENCODER_RANGE, "r_knee = -20000: outside the knee's range");
  for (i = 0; i < SC_N_JOINTS; ++i) {
    int sag = 0;
    for (j = 0; j < 6; ++j) sag |= SAG[j] == i;
    if (sag) continue;
    if (one_step_fault(g, i, 209 * 200, 0) != SC_FAULT_NONE || one_step_fault(g, i, -209 * 200, 0) != SC_FAULT_NONE) ok_other = 0;
    if (one_step_fault(g, i, 209 * 200 + 1, 0) != SC_FAULT_ENCODER_RANGE ||
        one_step_fault(g, i, -209 * 200 - 1, 0) != SC_FAULT_ENCODER_RANGE || one_step_fault(g, i, INT32_MIN, 0) !=
        SC_FAULT_ENCODER_RANGE) ok_other = 0;
  }
  CHECK(ok_other, "other joints: +-encoder_limit, edges included");
}

/* each fault: it is raised when expected, and the commands then hold the posture at the fault */
static void test_faults_hold_posture(const sc_config *g) {
  static const int faults[7] = {SC_FAULT_SENSOR_NAN, SC_FAULT_SENSOR_RANGE, SC_FAULT_SENSOR_STALE,
                                SC_FAULT_ENCODER_RANGE, SC_FAULT_TRACKING, SC_FAULT_ZMP, SC_FAULT_SENSOR_NAN};
  /* step of the fault when the condition starts at step 61: at once; stale: step 61 still differs from
   * step 60, then 0.05 s / 2 ms = 25 unchanged periods are tolerated and the 26th faults; ZMP: outside
   * from step 61, the 26th period outside faults */
  static const int at[7] = {61, 61, 61 + 26, 61, 61, 61 + 25, 61};
  int f;
  for (f = 0; f < 7; ++f) {
    sc_controller c;
    sc_diagnostics d;
    int32_t before[SC_N_JOINTS], cmd[SC_N_JOINTS], enc[SC_N_JOINTS];
    double r[4], l[4];
    int k, st, fault_step = -1, held = 1;
    sc_init(&c, g, &traj, hold);
    memcpy(before, hold, sizeof before);
    for (k = 0; k < 150; ++k) {
      memcpy(enc, k == 0 ? hold : before, sizeof enc);
      live(r, INSIDE_R, k); live(l, INSIDE_L, k + 1);
      if (k >= 61) {
        if (f == 0) r[2] = NAN;
        if (f == 1) l[1] = 5000.0;
        if (f == 2) { memcpy(r, INSIDE_R, sizeof r); memcpy(l, INSIDE_L, sizeof l); r[0] += 0.5; l[1] -= 0.5; }
        if (f == 3) enc[7] = 209 * 250;
        if (f == 4) enc[SC_L_KNEE] += 209 * 15;
        if (f == 5) { live(r, HEEL, k); live(l, HEEL, k + 1); }
        if (f == 6) l[3] = -INFINITY;
      }
      memset(cmd, 0x55, sizeof cmd);
      st = sc_step(&c, enc, r, l, cmd, &d);
      if (st == SC_FAULT && fault_step < 0) fault_step = k;
      if (fault_step < 0) memcpy(before, cmd, sizeof before);     /* the last command while running */
      else if (memcmp(cmd, before, sizeof cmd) != 0) held = 0;
    }
    if (fault_step != at[f]) printf("fault %d at step %d\n", faults[f], fault_step);
    CHECK(st == SC_FAULT && c.fault == faults[f] && d.fault == faults[f] && fault_step == at[f], sc_fault_name(faults[f]));
    CHECK(held && before[SC_R_KNEE] != hold[SC_R_KNEE] && before[SC_L_KNEE] == -before[SC_R_KNEE],
          "after a fault the commands hold the posture at the fault");
  }
}

/* the seated start with a ZMP behind the heel; and a reference whose interpolation overflows (finite
 * samples, non-finite relative angle): SC_FAULT_REFERENCE, the posture held, no non-finite command */
static void test_reference_fault(const sc_config *g) {
  static sc_trajectory t3;
  sc_controller c;
  sc_diagnostics d;
  int32_t cmd[SC_N_JOINTS], last[SC_N_JOINTS];
  int k, st = -1;
  t3 = traj;
  t3.n = 10;
  for (k = 5; k < 10; ++k) { t3.q[k][0] = -1e308; t3.q[k][1] = 1e308; }
  CHECK(sc_init(&c, g, &t3, hold) == SC_OK, "init: finite extreme samples accepted");
  memcpy(last, hold, sizeof last);
  for (k = 0; k < 8; ++k) {
    st = step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
    if (k < 5) memcpy(last, cmd, sizeof last);
  }
  CHECK(st == SC_FAULT && c.fault == SC_FAULT_REFERENCE && memcmp(cmd, last, sizeof cmd) == 0 &&
        cmd[SC_R_KNEE] != hold[SC_R_KNEE], "non-finite reference: fault at step 5, the posture of step 4 held");
  t3 = traj;
  t3.n = 10;
  for (k = 5; k < 10; ++k) { t3.q[k][1] = 1e308; t3.q[k][2] = -1e308; }     /* only the hip's angle overflows */
  sc_init(&c, g, &t3, hold);
  for (k = 0; k < 8; ++k) st = step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
  CHECK(st == SC_FAULT && c.fault == SC_FAULT_REFERENCE, "non-finite hip reference: fault");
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
  CHECK(c.fault == SC_FAULT_NONE && cmd[SC_R_KNEE] == 0 && d.theta_cmd[1] == g.theta_hi[1], "clamped to the knee range");
  knee_extra = 0.0;
  /* each joint its own limits: a window the plan leaves (ankle above 0.45, knee below -0.8, hip below 0.9 rad) */
  len = make_blob(400, 0.002);
  sc_load_trajectory(blob, len, NULL, 0.002, &traj);
  g.theta_lo[0] = 0.45; g.theta_hi[0] = 0.6; g.theta_lo[1] = -1.5; g.theta_hi[1] = -0.8;
  g.theta_lo[2] = 0.9; g.theta_hi[2] = 1.5;
  sc_init(&c, &g, &traj, hold);
  for (k = 0; k < 400; ++k) step_with(&c, INSIDE_R, INSIDE_L, k, cmd, &d);
  CHECK(d.theta_cmd[0] == 0.45 && d.theta_cmd[1] == -0.8 && d.theta_cmd[2] == 0.9 &&
        cmd[SC_R_ANKLE] == lround(-0.45 * 180 / PI * 209) && cmd[SC_R_KNEE] == lround(0.8 * 180 / PI * 209) &&
        cmd[SC_R_HIP] == lround(0.9 * 180 / PI * 209), "each joint clamped to its own range");
}

int main(void) {
  sc_config g;
  seated_hold();
  test_blob();
  config(&g);
  test_config_validation();
  test_clean_run_and_model(&g);
  test_slew_and_blend(&g);
  test_zmp_watchdog();
  test_stale_per_foot(&g);
  test_encoders(&g);
  test_faults_hold_posture(&g);
  test_reference_fault(&g);
  test_foot_zmp();
  test_full_capacity(&g);
  test_stale_from_start(&g);
  test_clamp(g);
  printf("%d passed, %d failed\n", passed, failed);
  return failed != 0;
}
