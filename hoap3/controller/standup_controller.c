/* standup_controller.c: see standup_controller.h. */
#include "standup_controller.h"

#include <math.h>
#include <string.h>

#include "fatip3.h"

#define DEG (3.14159265358979323846 / 180.0)

static uint32_t fnv1a(const unsigned char *p, size_t n) {
  uint32_t h = 2166136261u;
  size_t i;
  for (i = 0; i < n; ++i) { h ^= p[i]; h *= 16777619u; }
  return h;
}

static uint32_t rd_u32(const unsigned char *p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static double rd_f64(const unsigned char *p) {
  uint64_t u = 0;
  double d;
  int i;
  for (i = 7; i >= 0; --i) u = (u << 8) | p[i];
  memcpy(&d, &u, sizeof d);
  return d;
}

/* header: magic[8] | n u32 | dt f64 | model hash prefix[16] | checksum u32 of payload | reserved */
int sc_load_trajectory(const unsigned char *blob, size_t len, const char *model_hash16, sc_trajectory *out) {
  uint32_t n, sum;
  size_t payload, k, j;
  if (!blob || !out || len < SC_BLOB_HEADER_BYTES) return SC_ERR_ARG;
  if (memcmp(blob, SC_BLOB_MAGIC, 8) != 0) return SC_ERR_BLOB;
  n = rd_u32(blob + 8);
  if (n < 2 || n > SC_MAX_SAMPLES) return SC_ERR_SIZE;
  payload = (size_t)n * 9u * 8u;
  if (len != SC_BLOB_HEADER_BYTES + payload) return SC_ERR_SIZE;
  if (model_hash16 && memcmp(blob + 20, model_hash16, 16) != 0) return SC_ERR_HASH;
  sum = rd_u32(blob + 36);
  if (sum != fnv1a(blob + SC_BLOB_HEADER_BYTES, payload)) return SC_ERR_BLOB;
  out->n = (int)n;
  out->dt = rd_f64(blob + 12);
  if (!(out->dt > 0.0)) return SC_ERR_BLOB;
  for (k = 0; k < n; ++k)
    for (j = 0; j < 3; ++j) {
      const unsigned char *p = blob + SC_BLOB_HEADER_BYTES + (k * 9 + j) * 8;
      out->q[k][j] = rd_f64(p);
      out->qd[k][j] = rd_f64(p + 24);
      out->qdd[k][j] = rd_f64(p + 48);
    }
  return SC_OK;
}

int sc_foot_zmp(const sc_fsr_calibration *cal, const double *raw, double *x, double *y, double *force) {
  double p[4], qn[4], r = 0.0, f;
  int i;
  for (i = 0; i < 4; ++i) {
    p[i] = cal->a[i] * raw[i] * raw[i] + cal->b[i] * raw[i] + cal->c[i];
    r += p[i];
    qn[i] = cal->L[0] * p[i] * p[i] * p[i] + cal->L[1] * p[i] * p[i] + cal->L[2] * p[i];
  }
  f = (cal->L[0] * r * r * r + cal->L[1] * r * r + cal->L[2] * r) * cal->kgf;
  *force = f;
  if (!(f >= cal->threshold)) { *x = NAN; *y = NAN; return 0; }
  *x = (qn[0] + qn[2]) * cal->LX * cal->kgf / f - cal->MX;
  *y = (qn[0] + qn[1]) * cal->LY * cal->kgf / f - cal->MY;
  return 1;
}

const char *sc_fault_name(int fault) {
  switch (fault) {
    case SC_FAULT_NONE: return "none";
    case SC_FAULT_SENSOR_NAN: return "foot sensor value NaN or infinite";
    case SC_FAULT_SENSOR_RANGE: return "foot sensor value out of range";
    case SC_FAULT_SENSOR_STALE: return "foot sensors stale";
    case SC_FAULT_ENCODER_RANGE: return "encoder count out of range";
    case SC_FAULT_TRACKING: return "encoder far from its command";
    case SC_FAULT_ZMP: return "measured ZMP outside the sole after seat-off";
    default: return "unknown";
  }
}

int sc_init(sc_controller *c, const sc_config *cfg, const sc_trajectory *traj, const int32_t *hold) {
  int i;
  if (!c || !cfg || !traj || !hold || traj->n < 2 || !(cfg->period_s > 0.0)) return SC_ERR_ARG;
  if (fatip3_check_params(cfg->params) != -1) return SC_ERR_ARG;
  memset(c, 0, sizeof *c);
  c->cfg = *cfg;
  c->traj = traj;
  c->state = SC_RUNNING;
  for (i = 0; i < SC_N_JOINTS; ++i) c->hold[i] = c->last_cmd[i] = hold[i];
  for (i = 0; i < 8; ++i) c->last_fsr[i] = NAN;
  if (!(cfg->start_blend_s >= 0.0)) return SC_ERR_ARG;
  /* theta = -DH; right counts: ankle +209 DH, knee +209 DH, hip -209 DH */
  c->start_offset[0] = -hold[SC_R_ANKLE] / SC_COUNTS_PER_DEG * DEG - traj->q[0][0];
  c->start_offset[1] = -hold[SC_R_KNEE] / SC_COUNTS_PER_DEG * DEG - (traj->q[0][1] - traj->q[0][0]);
  c->start_offset[2] = hold[SC_R_HIP] / SC_COUNTS_PER_DEG * DEG - (traj->q[0][2] - traj->q[0][1]);
  return SC_OK;
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

static void fault(sc_controller *c, int code) {
  if (c->state != SC_FAULT) { c->state = SC_FAULT; c->fault = code; }
}

int sc_step(sc_controller *c, const int32_t *enc, const double *fsr_r, const double *fsr_l, int32_t *cmd,
            sc_diagnostics *d) {
  const sc_config *g = &c->cfg;
  const sc_trajectory *tr = c->traj;
  double t = c->k * g->period_s, s, th[3], q[3], qd[3], qdd[3], tau[3], u[3], f[2], xz;
  double xr, yr, fr, xl, yl, fl, zmp = NAN, w;
  int i, j, kk, ok_r, ok_l, same = 1, vr = 0, vl = 0;
  int32_t want[3];
  static const int cols[3] = {SC_R_ANKLE, SC_R_KNEE, SC_R_HIP};

  /* sensors: NaN / range / stale, then the measured ZMP */
  for (i = 0; i < 4; ++i) {
    double v[2];
    v[0] = fsr_r[i]; v[1] = fsr_l[i];
    for (j = 0; j < 2; ++j) {
      if (!isfinite(v[j])) fault(c, SC_FAULT_SENSOR_NAN);
      else if (v[j] < g->fsr_min || v[j] > g->fsr_max) fault(c, SC_FAULT_SENSOR_RANGE);
      if (!(v[j] == c->last_fsr[i + 4 * j])) same = 0;
      c->last_fsr[i + 4 * j] = v[j];
    }
  }
  c->stale_timer = same ? c->stale_timer + g->period_s : 0.0;
  if (c->stale_timer > g->stale_time_s) fault(c, SC_FAULT_SENSOR_STALE);
  ok_r = sc_foot_zmp(&g->fsr_right, fsr_r, &xr, &yr, &fr);
  ok_l = sc_foot_zmp(&g->fsr_left, fsr_l, &xl, &yl, &fl);
  if (ok_r && isfinite(yr)) vr = 1;
  if (ok_l && isfinite(yl)) vl = 1;
  w = (vr ? fr : 0.0) + (vl ? fl : 0.0);
  if (w > 0.0) zmp = ((vr ? fr * yr : 0.0) + (vl ? fl * yl : 0.0)) / w;

  /* encoders */
  for (i = 0; i < SC_N_JOINTS; ++i)
    if (enc[i] > g->encoder_limit || enc[i] < -g->encoder_limit) fault(c, SC_FAULT_ENCODER_RANGE);
  for (i = 0; i < 3; ++i) {
    int col = cols[i];
    if (fabs((double)(enc[col] - c->last_cmd[col])) > g->tracking_limit_deg * SC_COUNTS_PER_DEG)
      fault(c, SC_FAULT_TRACKING);
  }

  /* ZMP watchdog.  After seat-off the measured ZMP must stay in the window.  Before it the chair
   * carries weight and the feet's ZMP may lie anywhere behind the toe (HOAP-3 seated: about -60 mm),
   * but a foot pivoting on its toe still shows as a ZMP past the window's front edge (a rocking foot
   * unloads now and then: an undefined ZMP then neither starts nor resets the timer). */
  if (c->state == SC_RUNNING) {
    if (t >= g->seat_off_s) {
      int inside = isfinite(zmp) && zmp >= g->support_lo && zmp <= g->support_hi;
      c->zmp_out_timer = inside ? 0.0 : c->zmp_out_timer + g->period_s;
    } else if (isfinite(zmp)) {
      c->zmp_out_timer = zmp > g->support_hi ? c->zmp_out_timer + g->period_s : 0.0;
    }
    if (c->zmp_out_timer > g->zmp_out_time_s) fault(c, SC_FAULT_ZMP);
  }

  /* reference sample (linear interpolation in time) and the model's view of it */
  s = t / tr->dt;
  kk = (int)s;
  if (kk >= tr->n - 1) { kk = tr->n - 2; s = kk + 1.0; }
  s -= kk;
  for (j = 0; j < 3; ++j) {
    q[j] = tr->q[kk][j] + s * (tr->q[kk + 1][j] - tr->q[kk][j]);
    qd[j] = tr->qd[kk][j] + s * (tr->qd[kk + 1][j] - tr->qd[kk][j]);
    qdd[j] = tr->qdd[kk][j] + s * (tr->qdd[kk + 1][j] - tr->qdd[kk][j]);
  }
  fatip3_inverse_dynamics(q, qd, qdd, g->params, tau, u);
  if (fatip3_zmp(q, qd, qdd, g->params, &xz, f) != FATIP3_OK) xz = NAN;

  /* commands: clamp to the joint ranges, then the slew limit */
  th[0] = q[0]; th[1] = q[1] - q[0]; th[2] = q[2] - q[1];
  if (g->start_blend_s > 0.0 && t < g->start_blend_s) {
    double x = t / g->start_blend_s, w = 1.0 - x * x * (3.0 - 2.0 * x);
    for (j = 0; j < 3; ++j) th[j] += w * c->start_offset[j];
  }
  for (j = 0; j < 3; ++j) th[j] = clampd(th[j], g->theta_lo[j], g->theta_hi[j]);
  /* theta = -DH; right counts: ankle +209 DH, knee +209 DH, hip -209 DH */
  want[0] = (int32_t)lround(-th[0] / DEG * SC_COUNTS_PER_DEG);   /* right ankle pitch */
  want[1] = (int32_t)lround(-th[1] / DEG * SC_COUNTS_PER_DEG);   /* right knee */
  want[2] = (int32_t)lround(th[2] / DEG * SC_COUNTS_PER_DEG);    /* right hip pitch */
  for (i = 0; i < SC_N_JOINTS; ++i) cmd[i] = c->last_cmd[i];
  if (c->state == SC_RUNNING) {
    double step = g->max_step_deg * SC_COUNTS_PER_DEG;
    for (i = 0; i < SC_N_JOINTS; ++i) cmd[i] = c->hold[i];
    for (j = 0; j < 3; ++j) {
      double dlt = clampd((double)want[j] - (double)c->last_cmd[cols[j]], -step, step);
      cmd[cols[j]] = c->last_cmd[cols[j]] + (int32_t)lround(dlt);
    }
    cmd[SC_L_ANKLE] = -cmd[SC_R_ANKLE];
    cmd[SC_L_KNEE] = -cmd[SC_R_KNEE];
    cmd[SC_L_HIP] = -cmd[SC_R_HIP];
    for (i = 0; i < SC_N_JOINTS; ++i) c->last_cmd[i] = cmd[i];
    if (t >= (tr->n - 1) * tr->dt) c->state = SC_DONE;
  }
  /* in SC_FAULT and SC_DONE the last command (the last safe posture) is held */
  if (d) {
    d->t = t;
    d->state = c->state;
    d->fault = c->fault;
    d->zmp_model = xz;
    for (j = 0; j < 3; ++j) { d->u_model[j] = u[j]; d->theta_cmd[j] = th[j]; }
    d->zmp_measured = zmp;
    d->zmp_right = yr; d->zmp_left = yl; d->force_right = fr; d->force_left = fl;
  }
  c->k += 1;
  return c->state;
}

size_t sc_sizeof_controller(void) { return sizeof(sc_controller); }
size_t sc_sizeof_trajectory(void) { return sizeof(sc_trajectory); }
size_t sc_sizeof_config(void) { return sizeof(sc_config); }
size_t sc_sizeof_diagnostics(void) { return sizeof(sc_diagnostics); }
