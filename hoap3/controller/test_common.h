/* Shared by the controller's C unit tests (test_controller.c, test_watchdogs.c): the test plan and
 * blob writer, the configuration, hand-computed references and sensor patterns.
 *
 * Expected values come from outside the controller: blob bytes written here by hand, the model's ZMP
 * and joint torques from eq. 1 and a moment balance written out below (point masses at the link tips),
 * joint ranges in counts from robot.toml's DH ranges times the encoder signs, by hand.
 *
 * Written for any model (SM_NQ joints, compiled with -I generated/<name>): joints 0..2 are HOAP-3's
 * ankle, knee and hip as in robot.toml; a model's further joints (a 4-link chain's lumbar) are mapped
 * here to spare columns (20, 21: the waist and an auxiliary servo) with one servo each, +-30 deg. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "standup_controller.h"

#ifndef TEST_COMMON_H
#define TEST_COMMON_H

#define PI 3.14159265358979323846

extern int passed, failed;
#define CHECK(cond, what) do { if (cond) ++passed; else { ++failed; printf("FAIL %s (line %d)\n", what, __LINE__); } } while (0)

#if SM_NQ < 3 || SM_NQ > 5
#error "the controller's C unit tests are written for models of 3 to 5 joints"
#endif
#define NQ SM_NQ
#define NS SC_N_SAGITTAL
#define SB SC_BLOB_SAMPLE_BYTES
/* HOAP-3's sagittal columns (hoap3/files.py JOINTS, the data README), by hand */
#define T_R_HIP 2
#define T_R_KNEE 3
#define T_R_ANKLE 4
#define T_L_HIP 12
#define T_L_KNEE 13
#define T_L_ANKLE 14

extern sc_trajectory traj, traj2;
extern unsigned char blob[SC_BLOB_HEADER_BYTES + 400 * SB];

static inline void wr_u32(unsigned char *p, unsigned v) { p[0] = v; p[1] = v >> 8; p[2] = v >> 16; p[3] = v >> 24; }
static inline void wr_f64(unsigned char *p, double d) {
  unsigned long long u; int i; memcpy(&u, &d, 8); for (i = 0; i < 8; ++i) p[i] = (unsigned char)(u >> (8 * i));
}
/* CRC-32 (IEEE, reflected 0xEDB88320) bit by bit: an implementation independent of the controller's table */
static inline unsigned crc32_bits(unsigned crc, const unsigned char *p, size_t n) {
  size_t i; int k;
  crc = ~crc & 0xFFFFFFFFu;
  for (i = 0; i < n; ++i) {
    crc ^= p[i];
    for (k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc & 0xFFFFFFFFu;
}
/* checksum over the header's first 60 bytes and the payload, at byte 60 */
static inline void reseal(unsigned char *b, size_t len) { wr_u32(b + 60, crc32_bits(crc32_bits(0u, b, 60), b + 64, len - 64)); }

extern double knee_extra;           /* added to q2 at the end: drives the knee past its limit */

/* the test plan: sample k of n at s = k / (n - 1); a further joint j >= 3 bends 0.05 (1 - s) rad */
static inline void sample(double s, double q[NQ], double qd[NQ], double qdd[NQ]) {
  int j;
  q[0] = 0.48 - 0.08 * s; q[1] = -0.93 + 0.6 * s + knee_extra * s; q[2] = 0.20 - 0.2 * s;
  qd[0] = 0.2; qd[1] = -0.5 + s; qd[2] = 0.4 * s;            /* not the derivatives of q: only the */
  qdd[0] = 1.0 - 2.0 * s; qdd[1] = 0.7; qdd[2] = -0.9 * s;   /* model diagnostics read them */
  for (j = 3; j < NQ; ++j) { q[j] = q[j - 1] + 0.05 * (1.0 - s); qd[j] = 0.1; qdd[j] = 0.2 * s; }
}

/* the blob of format 3 written by hand: header, then per sample q[NQ], qd[NQ], qdd[NQ] */
static inline void write_samples(unsigned char *b, int n) {
  size_t k, j;
  for (k = 0; k < (size_t)n; ++k) {
    double q[NQ], qd[NQ], qdd[NQ];
    sample((double)k / (n - 1), q, qd, qdd);
    for (j = 0; j < NQ; ++j) {
      wr_f64(b + 64 + (k * 3 * NQ + j) * 8, q[j]);
      wr_f64(b + 64 + (k * 3 * NQ + NQ + j) * 8, qd[j]);
      wr_f64(b + 64 + (k * 3 * NQ + 2 * NQ + j) * 8, qdd[j]);
    }
  }
}
static inline void write_header(unsigned char *b, int n, double dt) {
  memset(b, 0, 64);
  memcpy(b, SC_BLOB_MAGIC, 8);
  wr_u32(b + 8, (unsigned)n);
  wr_u32(b + 12, 24 * NQ);
  wr_f64(b + 16, dt);
  memcpy(b + 24, "0123456789abcdef", 16);
  wr_u32(b + 40, 64);
  wr_u32(b + 44, NQ);
}
static inline size_t make_blob(int n, double dt) {
  size_t len = SC_BLOB_HEADER_BYTES + (size_t)n * SB;
  memset(blob, 0, sizeof blob);
  write_header(blob, n, dt);
  write_samples(blob, n);
  reseal(blob, len);
  return len;
}

/* the servo slots (model joint order; right leg, then left): columns, signed counts per degree of
 * theta (theta = -DH: ankle and knee +209 counts per DH degree -> -209, hip -209 -> +209; the left leg
 * mirrored), and robot.toml [joints] DH ranges (deg, right leg) ankle [-61, 61], knee [-1, 130], hip
 * [-82, 71] in counts, by hand; further joints: one servo (20, 21), -209 per degree, +-30 deg */
static const int SAG[10] = {T_R_ANKLE, T_R_KNEE, T_R_HIP,
#if NQ > 3
                            20,
#endif
#if NQ > 4
                            21,
#endif
                            T_L_ANKLE, T_L_KNEE, T_L_HIP, -1, -1};
static const double KDEG[10] = {-209, -209, 209,
#if NQ > 3
                                -209,
#endif
#if NQ > 4
                                -209,
#endif
                                209, 209, -209, 0, 0};
static const int32_t JLO[10] = {-61 * 209, -1 * 209, -71 * 209,
#if NQ > 3
                                -30 * 209,
#endif
#if NQ > 4
                                -30 * 209,
#endif
                                -61 * 209, -130 * 209, -82 * 209, 0, 0};
static const int32_t JHI[10] = {61 * 209, 130 * 209, 82 * 209,
#if NQ > 3
                                30 * 209,
#endif
#if NQ > 4
                                30 * 209,
#endif
                                61 * 209, 1 * 209, 71 * 209, 0, 0};
/* the model's parameters: g, h, m_1..m_N, l_1..l_N (the fatip3 numbers for the first three links);
 * a model with COM offsets and inertias gets c_i = l_i (the COM at the link tip), d_i = 0 and I_i = 0:
 * the point-mass chain of the hand computations below (the documented layout: derive/model.py) */
static inline void test_params(double *p) {
  /* more than 3 links: the 3.9 kg trunk as a 1.9 kg pelvis and a 2 kg torso */
  static const double m3[3] = {0.505, 0.5, 3.9}, m[5] = {0.505, 0.5, 1.9, 2.0, 0.4};
  static const double l[5] = {0.167, 0.26, 0.264, 0.12, 0.1};
  int i;
  memset(p, 0, SM_NP * sizeof *p);
  p[0] = 9.80665; p[1] = 0.04;
  for (i = 0; i < NQ; ++i) {
    p[2 + i] = NQ == 3 ? m3[i] : m[i];
    p[2 + NQ + i] = l[i];
    if (SM_NP >= 2 + 3 * NQ) p[2 + 2 * NQ + i] = l[i];
  }
}

static inline void config(sc_config *g) {
  static const double a[4] = {-0.000511442165922347, -0.00431680985291347, -0.00190860811406884, -0.00273130547437799};
  static const double b[4] = {14.2344584677124, 20.0368094245786, 16.1762141645121, 17.9329045580485};
  static const double c[4] = {-3303.68631948028, -4647.39660095324, -4048.92220894045, -4073.06323857914};
  static const double L[3] = {-3.57586719910526e-10, 7.7095407236468e-06, 0.898027268163567};
  int s;
  memset(g, 0, sizeof *g);
  g->period_s = 0.002;
  test_params(g->params);
  g->theta_lo[0] = -60 * PI / 180; g->theta_hi[0] = 60 * PI / 180;
  g->theta_lo[1] = -129 * PI / 180; g->theta_hi[1] = 0.0;
  g->theta_lo[2] = -70 * PI / 180; g->theta_hi[2] = 81 * PI / 180;
  for (s = 3; s < NQ; ++s) { g->theta_lo[s] = -29 * PI / 180; g->theta_hi[s] = 29 * PI / 180; }
  g->max_step_deg = 1.0; g->support_lo = -0.040; g->support_hi = 0.068;
  g->seat_off_s = 0.1; g->zmp_out_time_s = 0.05; g->tracking_limit_deg = 10.0; g->stale_time_s = 0.05;
  g->fsr_min = 0.0; g->fsr_max = 4095.0; g->encoder_limit = 209 * 200;
  for (s = 0; s < NS; ++s) {
    g->servo_col[s] = SAG[s]; g->servo_counts_per_deg[s] = KDEG[s]; g->servo_offset[s] = 0;
    g->joint_lo[s] = JLO[s]; g->joint_hi[s] = JHI[s];
  }
  memcpy(g->fsr_right.a, a, sizeof a); memcpy(g->fsr_right.b, b, sizeof b); memcpy(g->fsr_right.c, c, sizeof c);
  memcpy(g->fsr_right.L, L, sizeof L);
  g->fsr_right.LX = 0.047; g->fsr_right.LY = 0.083; g->fsr_right.MX = 0.0185; g->fsr_right.MY = 0.0275;
  g->fsr_right.kgf = 0.00981; g->fsr_right.threshold = 10.0;
  g->fsr_left = g->fsr_right;
}

/* eq. 1 by hand for point masses m_i at the link tips, heights from the sole (ankle h above it), and
 * each joint's torque from the moment balance of the links beyond it (u_k: link k-1 on link k) */
static inline double zmp_by_hand(const double *p, const double *q, const double *qd, const double *qdd, double u[NQ]) {
  double x[NQ + 1] = {0}, z[NQ + 1] = {0}, xa[NQ + 1] = {0}, za[NQ + 1] = {0}, num = 0.0, den = 0.0;
  int i, k;
  for (i = 1; i <= NQ; ++i) {
    double l = p[1 + NQ + i], s = sin(q[i - 1]), co = cos(q[i - 1]);
    x[i] = x[i - 1] + l * s; z[i] = z[i - 1] + l * co;
    xa[i] = xa[i - 1] + l * (co * qdd[i - 1] - s * qd[i - 1] * qd[i - 1]);
    za[i] = za[i - 1] + l * (-s * qdd[i - 1] - co * qd[i - 1] * qd[i - 1]);
    num += p[1 + i] * (x[i] * (za[i] + p[0]) - (z[i] + p[1]) * xa[i]);
    den += p[1 + i] * (za[i] + p[0]);
  }
  for (k = 1; k <= NQ; ++k) {
    u[k - 1] = 0.0;
    for (i = k; i <= NQ; ++i)
      u[k - 1] -= p[1 + i] * ((x[i] - x[k - 1]) * (za[i] + p[0]) - (z[i] - z[k - 1]) * xa[i]);
  }
  return num / den;
}

/* a foot's ZMP (y, sagittal) and force from raw FSR values: the formula of fsr.toml / the data README */
static inline double foot_by_hand(const sc_fsr_calibration *k, const double *s, double *force) {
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
static inline void live(double *out, const double *p, int k) {
  memcpy(out, p, 4 * sizeof *out);
  out[k % 4] += (k % 2) ? 0.5 : -0.5;
}

extern int32_t hold[SC_N_JOINTS];
static inline void seated_hold(void) {
  int j;
  memset(hold, 0, sizeof hold);
  hold[T_R_ANKLE] = (int32_t)lround(-0.48 * 180 / PI * 209); hold[T_L_ANKLE] = -hold[T_R_ANKLE];
  hold[T_R_KNEE] = (int32_t)lround(-(-0.93 - 0.48) * 180 / PI * 209); hold[T_L_KNEE] = -hold[T_R_KNEE];
  hold[T_R_HIP] = (int32_t)lround((0.20 + 0.93) * 180 / PI * 209); hold[T_L_HIP] = -hold[T_R_HIP];
  for (j = 3; j < NQ; ++j) hold[SAG[j]] = (int32_t)lround(-0.05 * 180 / PI * 209);   /* the first sample */
}

/* one step with perfect encoders (= the last command) and the given sensor patterns */
static inline int step_with(sc_controller *c, const double *r, const double *l, int k, int32_t *cmd, sc_diagnostics *d) {
  int32_t enc[SC_N_JOINTS];
  double fr[4], fl[4];
  memcpy(enc, c->last_cmd, sizeof enc);
  live(fr, r, k); live(fl, l, k + 1);
  return sc_step(c, enc, fr, fl, cmd, d);
}

void run_watchdog_tests(const sc_config *g);
#endif
