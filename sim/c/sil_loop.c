/* The software-in-the-loop run's 1 kHz loop in C (hoap3/sil.py, loop="c"): the plant is the model's
 * generated forward dynamics (sm_forward_dynamics, semi-implicit Euler in `substeps` per period), each
 * joint's position servo a PD loop on the command that arrived (delay_cycles periods late), saturated at
 * the torque limits; the sensors: encoders (counts + noise) and the foot sensors synthesised from the
 * plant's ZMP and vertical force (both feet equal) through the inverted calibration (+ noise); one
 * controller step (sc_step) per period.  One call per run, the log and the noise the caller's. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "sensors.h"
#include "standup_controller.h"

typedef struct {
  int32_t n_periods;            /* control periods */
  int32_t substeps;             /* plant and servo steps per period (>= 1) */
  int32_t delay_cycles;         /* >= 1 */
  int32_t fsr_noise_on;
  double dt;                    /* control period [s] */
  double params[SM_NP];         /* the plant's parameters */
  double kp[SM_NQ], kd[SM_NQ], u_max[SM_NQ];    /* servo gains, torque limits, per joint */
  double support[2];            /* the sole [m]: the sensors see the centre of pressure within it +- 2 cm */
  sl_servos servos;
  sc_fsr_calibration cal[2];    /* right, left */
} sl_sil_setup;

typedef struct {
  double *q;                    /* (n, SM_NQ) plant absolute angles */
  double *u;                    /* (n, SM_NQ) servo torques (the period's last substep) */
  double *zmp;                  /* (n) plant ZMP [m] */
  double *zmp_measured;         /* (n) the controller's */
  int32_t *state, *fault;
  int32_t *commands, *encoders; /* (n, 23) the counts the controller commanded and the encoders read */
  double *fsr_raw;              /* (n, 8) the raw FSR values it read: right CH0..3, left CH0..3 */
} sl_sil_log;

size_t sl_sizeof_sil_setup(void) { return sizeof(sl_sil_setup); }
size_t sl_sizeof_sil_log(void) { return sizeof(sl_sil_log); }
size_t sl_sizeof_controller(void) { return sizeof(sc_controller); }
int sl_nq(void) { return SM_NQ; }
const char *sl_model_hash(void) { return SM_HASH; }

/* numpy's sum of 4 values: in order (measured: its pairwise summation starts at 8) */
static double sl_sum4(const double *p) { return ((p[0] + p[1]) + p[2]) + p[3]; }

static int sl_p_split(const sc_fsr_calibration *cal, double ay, double ax, double Q, double *p) {
  double c = ay * ax / Q, q[4];
  int i;
  q[0] = c;
  q[1] = ay - c;
  q[2] = ax - c;
  q[3] = Q - ay - ax + c;
  for (i = 0; i < 4; i++)
    if (sl_p_of_load(cal, q[i], p + i) != 0) return -1;
  return 0;
}

/* raw values whose calibration gives force [N] and ZMP (x, y) [m] exactly (hoap3/fsr.py raw_from_zmp:
 * the bilinear split with its total Q found by the secant method) */
static int sl_raw_from_zmp(const sc_fsr_calibration *cal, double force, double x, double y, double *raw) {
  double fk = force / cal->kgf, S, ay, ax, q0, q1, g0, p[4], p1[4];
  int it, done = 0;
  if (sl_p_of_load(cal, fk, &S) != 0) return -1;
  ay = (y + cal->MY) * fk / cal->LY;
  ax = (x + cal->MX) * fk / cal->LX;
  q0 = fk;
  q1 = fk != 0.0 ? fk * (1 + 1e-3) : 1e-3;
  if (sl_p_split(cal, ay, ax, q0, p) != 0) return -1;
  g0 = sl_sum4(p) - S;
  for (it = 0; it < 30; it++) {
    double g1, q2;
    if (fabs(g0) <= 1e-12 * (fabs(S) > 1.0 ? fabs(S) : 1.0)) { done = 1; break; }
    if (sl_p_split(cal, ay, ax, q1, p1) != 0) return -1;
    g1 = sl_sum4(p1) - S;
    memcpy(p, p1, sizeof p);
    if (g1 == g0) { done = 1; break; }
    q2 = q1 - g1 * (q1 - q0) / (g1 - g0);
    q0 = q1;
    q1 = q2;
    g0 = g1;
  }
  if (!done) return -1;
  return sl_raw_of_p(cal, p, raw);
}


/* Run from absolute angles q (in/out: the plant's state at the end) at rest; enc: the 23 counts (the
 * hold posture; updated), fifo: delay_cycles x 23 counts, the oldest first; enc_noise n x SM_NQ,
 * fsr_noise n x 8.  Returns n_periods, or -1 for a bad argument or set-up. */
int sl_sil_run(const sl_sil_setup *s, sc_controller *ctl, double *q, int32_t *enc, int32_t *fifo,
               const int32_t *enc_noise, const double *fsr_noise, const sl_sil_log *log) {
  double qd[SM_NQ], qdd[SM_NQ], u[SM_NQ], last_raw[8];
  int k, j, head = 0;
  if (!s || !ctl || !q || !enc || !fifo || !enc_noise || !log || (s->fsr_noise_on && !fsr_noise) ||
      s->n_periods < 0 || s->substeps < 1 || s->delay_cycles < 1 || !(s->dt > 0.0))
    return -1;
  for (j = 0; j < 2 * SM_NQ; j++)
    if (s->servos.columns[j] >= SC_N_JOINTS || (j < SM_NQ && s->servos.columns[j] < 0)) return -1;
  for (j = 0; j < SM_NQ; j++) qd[j] = qdd[j] = u[j] = 0.0;
  for (j = 0; j < 8; j++) last_raw[j] = SL_HOLD_RAW;
  for (k = 0; k < s->n_periods; k++) {
    double th_cmd[SM_NQ], xz = NAN, force[2] = {NAN, NAN}, raw[8], y_cop, h = s->dt / s->substeps;
    int32_t cmd[SC_N_JOINTS], *slot = fifo + (size_t)head * SC_N_JOINTS;
    sc_diagnostics diag;
    int sub, st;
    sl_command_angles(&s->servos, slot, th_cmd);
    for (sub = 0; sub < s->substeps; sub++) {
      double th[SM_NQ], thd[SM_NQ], tau[SM_NQ];
      sl_relative(q, th);
      sl_relative(qd, thd);
      for (j = 0; j < SM_NQ; j++) {
        double v = s->kp[j] * (th_cmd[j] - th[j]) - s->kd[j] * thd[j];
        u[j] = v < -s->u_max[j] ? -s->u_max[j] : v > s->u_max[j] ? s->u_max[j] : v;
      }
      for (j = 0; j < SM_NQ; j++) tau[j] = u[j] - (j + 1 < SM_NQ ? u[j + 1] : 0.0);   /* u = A^T tau */
      sm_forward_dynamics(q, qd, tau, s->params, qdd);     /* NaN out when it fails: the run shows it */
      for (j = 0; j < SM_NQ; j++) {
        qd[j] = qd[j] + qdd[j] * h;
        q[j] = q[j] + qd[j] * h;
      }
    }
    sm_zmp(q, qd, qdd, s->params, &xz, force);
    sl_encoders(&s->servos, q, enc_noise + (size_t)k * SM_NQ, enc);
    /* a foot's centre of pressure cannot leave the foot: the sensors see at most the sole's edge + 2 cm */
    y_cop = xz < s->support[0] - 0.02 ? s->support[0] - 0.02 : xz > s->support[1] + 0.02 ? s->support[1] + 0.02 : xz;
    if (sl_raw_from_zmp(&s->cal[0], force[1] / 2, 0.0, y_cop, raw) == 0 &&
        sl_raw_from_zmp(&s->cal[1], force[1] / 2, 0.0, y_cop, raw + 4) == 0) {
      if (s->fsr_noise_on) {
        int i;
        for (i = 0; i < 8; i++) raw[i] += fsr_noise[(size_t)k * 8 + i];
      }
      memcpy(last_raw, raw, sizeof raw);
    } else {
      memcpy(raw, last_raw, sizeof raw);     /* beyond the calibrated range: the sensors saturate */
    }
    memset(&diag, 0, sizeof diag);
    st = sc_step(ctl, enc, raw, raw + 4, cmd, &diag);
    memcpy(slot, cmd, sizeof cmd);
    head = (head + 1) % s->delay_cycles;
    if (log->q) memcpy(log->q + (size_t)k * SM_NQ, q, SM_NQ * sizeof(double));
    if (log->u) memcpy(log->u + (size_t)k * SM_NQ, u, SM_NQ * sizeof(double));
    if (log->zmp) log->zmp[k] = xz;
    if (log->zmp_measured) log->zmp_measured[k] = diag.zmp_measured;
    if (log->state) log->state[k] = st;
    if (log->fault) log->fault[k] = diag.fault;
    if (log->commands) memcpy(log->commands + (size_t)k * SC_N_JOINTS, cmd, sizeof cmd);
    if (log->encoders) memcpy(log->encoders + (size_t)k * SC_N_JOINTS, enc, SC_N_JOINTS * sizeof(int32_t));
    if (log->fsr_raw) memcpy(log->fsr_raw + (size_t)k * 8, raw, sizeof raw);
  }
  return s->n_periods;
}

/* The sensor and servo conversions of sensors.h, exported for the tests (tests/test_sim_c.py compares
 * them with their Python references: hoap3/fsr.py raw_from_loads, ServoMap.q_to_counts / counts_to_q). */
int sl_fsr_raw(const sc_fsr_calibration *cal, const double *loads, double *raw) {
  return sl_raw_from_loads(cal, loads, raw);
}
void sl_encoder_counts(const sl_servos *s, const double *q, const int32_t *noise, int32_t *enc) {
  sl_encoders(s, q, noise, enc);
}
void sl_command_relative(const sl_servos *s, const int32_t *cmd, double *theta) { sl_command_angles(s, cmd, theta); }
