/* The MuJoCo stand-up's 1 kHz closed loop in C (sim/closed_loop.py, loop="c"): per control period the
 * encoders (joint angles -> counts + noise), the foot sensors (the sole plate's wrench split onto the
 * FSR rows, raw values by the inverted calibration + noise), one controller step (sc_step), the command
 * delay, the position servos' targets, the contact forces and the log, then the physics (mj_step,
 * `substeps` times), until the run ends or the robot falls.  One call per run; everything the loop
 * needs is allocated by the caller (Python), the noise drawn by it (numpy, seeded) before the call.
 *
 * Compiled per model (one shared library each, with the generated model and the controller:
 * sim/c/__init__.py), against MuJoCo's headers only: mj_step and mj_contactForce come as function
 * pointers from the library the Python bindings loaded (the same MuJoCo that built mjModel/mjData). */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "sensors.h"
#include "standup_controller.h"

typedef void (*sl_mj_step_fn)(const mjModel *m, mjData *d);
typedef void (*sl_mj_contact_force_fn)(const mjModel *m, const mjData *d, int id, mjtNum *result);

/* What the loop needs besides MuJoCo's model/data and the controller (mirrored by ctypes in
 * sim/c/__init__.py, its size checked through sl_sizeof_mj_setup). */
typedef struct {
  int32_t n_periods;            /* control periods to run at most */
  int32_t substeps;             /* mj_step calls per period (>= 1) */
  int32_t delay_cycles;         /* the command reaches the servos this many periods later (>= 1) */
  int32_t adr_force, adr_torque;     /* sensordata addresses of the plate's force and torque sensors */
  int32_t geom_floor, geom_seat, geom_hip;
  int32_t link_qpos;            /* qpos (and qvel) index of the first link hinge (after foot x, z, pitch) */
  int32_t fsr_noise_on;         /* add fsr_noise (else the raw values are the calibration's exactly) */
  double fallen_tip, fallen_lift;    /* [rad], [m]: the foot tips or lifts this far: fallen, stop */
  double fsr_x[2];              /* [m] front and back FSR rows about the ankle axis */
  sl_servos servos;
  sc_fsr_calibration cal[2];    /* right, left foot */
} sl_mj_setup;

/* Caller-allocated log, n_periods rows each (NULL: not recorded). */
typedef struct {
  double *theta;                /* (n, SM_NQ) joint angles [rad] */
  double *u;                    /* (n, SM_NQ) actuator forces [N m] */
  double *cop;                  /* (n) floor's centre of pressure about the foot [m] (NaN: no load) */
  double *zmp;                  /* (n) the controller's measured ZMP [m] */
  double *fz;                   /* (n) the plate's normal force [N] (NaN: the sensors saturated) */
  double *loads;                /* (n, 2) front, back row loads [N] */
  double *seat;                 /* (n) the seat's normal force on the hip [N] */
  double *seat_xz;              /* (n, 2) its world x, z force on the hip [N] */
  double *foot;                 /* (n, 3) foot x, z [m], pitch [rad] */
  int32_t *state, *fault;       /* (n) the controller's */
} sl_mj_log;

enum { SL_ERR_ARG = -1, SL_ERR_SIZES = -2, SL_ERR_SETUP = -3 };

size_t sl_sizeof_mj_setup(void) { return sizeof(sl_mj_setup); }
size_t sl_sizeof_mj_log(void) { return sizeof(sl_mj_log); }
size_t sl_sizeof_controller(void) { return sizeof(sc_controller); }
int sl_nq(void) { return SM_NQ; }
const char *sl_model_hash(void) { return SM_HASH; }
int sl_mj_version(void) { return mjVERSION_HEADER; }

static double sl_sign(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : x == 0.0 ? 0.0 : x; }

static int sl_check(const sl_mj_setup *s, const mjModel *m) {
  int i;
  if (m->nu != SM_NQ || s->link_qpos < 0 || s->link_qpos + SM_NQ > m->nq || s->link_qpos + SM_NQ > m->nv ||
      m->nq < 3 || m->nv < 3)
    return SL_ERR_SIZES;
  if (s->adr_force < 0 || s->adr_force + 3 > m->nsensordata || s->adr_torque < 0 ||
      s->adr_torque + 3 > m->nsensordata)
    return SL_ERR_SIZES;
  if (s->geom_floor < 0 || s->geom_floor >= m->ngeom || s->geom_seat < 0 || s->geom_seat >= m->ngeom ||
      s->geom_hip < 0 || s->geom_hip >= m->ngeom)
    return SL_ERR_SIZES;
  if (s->n_periods < 0 || s->substeps < 1 || s->delay_cycles < 1) return SL_ERR_SETUP;
  if (!(s->fsr_x[0] > s->fsr_x[1])) return SL_ERR_SETUP;
  for (i = 0; i < 2 * SM_NQ; i++) {
    if (s->servos.columns[i] >= SC_N_JOINTS || (i < SM_NQ && s->servos.columns[i] < 0)) return SL_ERR_SETUP;
    if (s->servos.columns[i] >= 0 && !(fabs(s->servos.counts_per_deg[i]) > 0.0)) return SL_ERR_SETUP;
  }
  return 0;
}

/* The sole plate's wrench -> raw FSR values of both feet (sim/closed_loop.py read_foot_sensors);
 * 0, or -1 when a load is beyond the sensors' range (raw left untouched). */
static int sl_foot_sensors(const sl_mj_setup *s, const mjData *d, const double *noise, double *raw,
                           double *fz_out, double *front_out, double *back_out) {
  double fz = -d->sensordata[s->adr_force + 2], my = -d->sensordata[s->adr_torque + 1];
  double front = 0.0, back = 0.0, loads[4], r[8];
  int foot, i;
  if (!(fz <= 0.0)) {
    double xc = -my / fz;
    front = fz * (xc - s->fsr_x[1]) / (s->fsr_x[0] - s->fsr_x[1]);
    back = fz - front;
  }
  loads[0] = front / 4;
  loads[1] = front / 4;
  loads[2] = back / 4;
  loads[3] = back / 4;
  for (foot = 0; foot < 2; foot++) {
    if (sl_raw_from_loads(&s->cal[foot], loads, r + 4 * foot) != 0) return -1;
    if (noise)
      for (i = 0; i < 4; i++) r[4 * foot + i] += noise[4 * foot + i];
  }
  memcpy(raw, r, sizeof r);
  *fz_out = fz;
  *front_out = front;
  *back_out = back;
  return 0;
}

/* The seat's normal force and (x, z) force on the hip, and the floor's centre of pressure (world x). */
static void sl_contacts(const sl_mj_setup *s, const mjModel *m, const mjData *d, sl_mj_contact_force_fn force,
                        double *seat, double *sxz, double *cop) {
  double fz = 0.0, mx = 0.0;
  int i;
  *seat = 0.0;
  sxz[0] = sxz[1] = 0.0;
  for (i = 0; i < d->ncon; i++) {
    const mjContact *c = d->contact + i;
    int g0 = c->geom[0], g1 = c->geom[1];
    int floor = g0 == s->geom_floor || g1 == s->geom_floor;
    int seat_hip = (g0 == s->geom_seat || g1 == s->geom_seat) && (g0 == s->geom_hip || g1 == s->geom_hip);
    if (floor || seat_hip) {
      mjtNum f6[6];
      double fw[3];
      int j;
      force(m, d, i, f6);
      for (j = 0; j < 3; j++) fw[j] = f6[0] * c->frame[j] + f6[1] * c->frame[3 + j] + f6[2] * c->frame[6 + j];
      if (floor) {
        fz += fabs(fw[2]);
        mx += fabs(fw[2]) * c->pos[0];
      } else {
        double sg = sl_sign(fw[2]);      /* the force on the hip points up */
        *seat += f6[0];
        sxz[0] += sg * fw[0];
        sxz[1] += sg * fw[2];
      }
    }
  }
  *cop = fz > 1e-6 ? mx / fz : NAN;
}

/* Run the loop from the current state of d (seated, settled; the controller initialised with the
 * encoders enc, which the loop keeps updating: the columns the model does not drive stay as given).
 * fifo: delay_cycles x SM_NQ commanded angles, the oldest first (all the seated posture at the start);
 * enc_noise: n_periods x SM_NQ counts; fsr_noise: n_periods x 8 raw units (right CH0..3, left CH0..3;
 * used when fsr_noise_on).  Returns the periods run (n_periods, or fewer: the robot fell), or a negative
 * SL_ERR_* (nothing run). */
int sl_mj_run(const sl_mj_setup *s, const mjModel *m, mjData *d, sl_mj_step_fn step,
              sl_mj_contact_force_fn contact_force, sc_controller *ctl, int32_t *enc, double *fifo,
              const int32_t *enc_noise, const double *fsr_noise, const sl_mj_log *log) {
  double last_raw[8];
  int k, i, head = 0, rc;
  if (!s || !m || !d || !step || !contact_force || !ctl || !enc || !fifo || !enc_noise || !log ||
      (s->fsr_noise_on && !fsr_noise))
    return SL_ERR_ARG;
  if ((rc = sl_check(s, m)) != 0) return rc;
  for (i = 0; i < 8; i++) last_raw[i] = SL_HOLD_RAW;
  for (k = 0; k < s->n_periods; k++) {
    double q[SM_NQ], raw[8], fz = NAN, front = NAN, back = NAN, seat, sxz[2], cop;
    int32_t cmd[SC_N_JOINTS];
    sc_diagnostics diag;
    int st, j, sub;
    const double *link = d->qpos + s->link_qpos;
    double *slot = fifo + (size_t)head * SM_NQ;
    /* encoders from the joint angles (absolute: their cumulative sum) */
    q[0] = link[0];
    for (j = 1; j < SM_NQ; j++) q[j] = q[j - 1] + link[j];
    sl_encoders(&s->servos, q, enc_noise + (size_t)k * SM_NQ, enc);
    if (sl_foot_sensors(s, d, s->fsr_noise_on ? fsr_noise + (size_t)k * 8 : NULL, raw, &fz, &front, &back) == 0) {
      memcpy(last_raw, raw, sizeof raw);
    } else {
      memcpy(raw, last_raw, sizeof raw);    /* beyond the calibrated range: the sensors saturate */
    }
    memset(&diag, 0, sizeof diag);
    st = sc_step(ctl, enc, raw, raw + 4, cmd, &diag);
    /* the command reaches the servos delay_cycles periods later */
    for (j = 0; j < SM_NQ; j++) d->ctrl[j] = slot[j];
    sl_command_angles(&s->servos, cmd, slot);
    head = (head + 1) % s->delay_cycles;
    sl_contacts(s, m, d, contact_force, &seat, sxz, &cop);
    if (log->theta) memcpy(log->theta + (size_t)k * SM_NQ, link, SM_NQ * sizeof(double));
    if (log->u) memcpy(log->u + (size_t)k * SM_NQ, d->actuator_force, SM_NQ * sizeof(double));
    if (log->cop) log->cop[k] = cop - d->qpos[0];
    if (log->zmp) log->zmp[k] = diag.zmp_measured;
    if (log->fz) log->fz[k] = fz;
    if (log->loads) {
      log->loads[2 * k] = front;
      log->loads[2 * k + 1] = back;
    }
    if (log->seat) log->seat[k] = seat;
    if (log->seat_xz) {
      log->seat_xz[2 * k] = sxz[0];
      log->seat_xz[2 * k + 1] = sxz[1];
    }
    if (log->foot) memcpy(log->foot + (size_t)k * 3, d->qpos, 3 * sizeof(double));
    if (log->state) log->state[k] = st;
    if (log->fault) log->fault[k] = diag.fault;
    for (sub = 0; sub < s->substeps; sub++) step(m, d);
    if (fabs(d->qpos[2]) > s->fallen_tip || d->qpos[1] > s->fallen_lift) return k + 1;    /* fallen */
  }
  return s->n_periods;
}
