/* standup_controller.c: see standup_controller.h. */
#include "standup_controller.h"

#include <limits.h>
#include <math.h>
#include <string.h>


#define PI 3.14159265358979323846
#define DEG (PI / 180.0)

/* CRC-32 of IEEE 802.3 (zlib's crc32: reflected polynomial 0xEDB88320, initial and final complement),
 * continuing ``crc`` (0 to start; crc32(a + b) = crc32_update(crc32_update(0, a), b)); a byte a step */
static uint32_t crc32_update(uint32_t crc, const unsigned char *p, size_t n) {
  static const uint32_t t[256] = {
      0x00000000u, 0x77073096u, 0xee0e612cu, 0x990951bau, 0x076dc419u, 0x706af48fu, 0xe963a535u, 0x9e6495a3u,
      0x0edb8832u, 0x79dcb8a4u, 0xe0d5e91eu, 0x97d2d988u, 0x09b64c2bu, 0x7eb17cbdu, 0xe7b82d07u, 0x90bf1d91u,
      0x1db71064u, 0x6ab020f2u, 0xf3b97148u, 0x84be41deu, 0x1adad47du, 0x6ddde4ebu, 0xf4d4b551u, 0x83d385c7u,
      0x136c9856u, 0x646ba8c0u, 0xfd62f97au, 0x8a65c9ecu, 0x14015c4fu, 0x63066cd9u, 0xfa0f3d63u, 0x8d080df5u,
      0x3b6e20c8u, 0x4c69105eu, 0xd56041e4u, 0xa2677172u, 0x3c03e4d1u, 0x4b04d447u, 0xd20d85fdu, 0xa50ab56bu,
      0x35b5a8fau, 0x42b2986cu, 0xdbbbc9d6u, 0xacbcf940u, 0x32d86ce3u, 0x45df5c75u, 0xdcd60dcfu, 0xabd13d59u,
      0x26d930acu, 0x51de003au, 0xc8d75180u, 0xbfd06116u, 0x21b4f4b5u, 0x56b3c423u, 0xcfba9599u, 0xb8bda50fu,
      0x2802b89eu, 0x5f058808u, 0xc60cd9b2u, 0xb10be924u, 0x2f6f7c87u, 0x58684c11u, 0xc1611dabu, 0xb6662d3du,
      0x76dc4190u, 0x01db7106u, 0x98d220bcu, 0xefd5102au, 0x71b18589u, 0x06b6b51fu, 0x9fbfe4a5u, 0xe8b8d433u,
      0x7807c9a2u, 0x0f00f934u, 0x9609a88eu, 0xe10e9818u, 0x7f6a0dbbu, 0x086d3d2du, 0x91646c97u, 0xe6635c01u,
      0x6b6b51f4u, 0x1c6c6162u, 0x856530d8u, 0xf262004eu, 0x6c0695edu, 0x1b01a57bu, 0x8208f4c1u, 0xf50fc457u,
      0x65b0d9c6u, 0x12b7e950u, 0x8bbeb8eau, 0xfcb9887cu, 0x62dd1ddfu, 0x15da2d49u, 0x8cd37cf3u, 0xfbd44c65u,
      0x4db26158u, 0x3ab551ceu, 0xa3bc0074u, 0xd4bb30e2u, 0x4adfa541u, 0x3dd895d7u, 0xa4d1c46du, 0xd3d6f4fbu,
      0x4369e96au, 0x346ed9fcu, 0xad678846u, 0xda60b8d0u, 0x44042d73u, 0x33031de5u, 0xaa0a4c5fu, 0xdd0d7cc9u,
      0x5005713cu, 0x270241aau, 0xbe0b1010u, 0xc90c2086u, 0x5768b525u, 0x206f85b3u, 0xb966d409u, 0xce61e49fu,
      0x5edef90eu, 0x29d9c998u, 0xb0d09822u, 0xc7d7a8b4u, 0x59b33d17u, 0x2eb40d81u, 0xb7bd5c3bu, 0xc0ba6cadu,
      0xedb88320u, 0x9abfb3b6u, 0x03b6e20cu, 0x74b1d29au, 0xead54739u, 0x9dd277afu, 0x04db2615u, 0x73dc1683u,
      0xe3630b12u, 0x94643b84u, 0x0d6d6a3eu, 0x7a6a5aa8u, 0xe40ecf0bu, 0x9309ff9du, 0x0a00ae27u, 0x7d079eb1u,
      0xf00f9344u, 0x8708a3d2u, 0x1e01f268u, 0x6906c2feu, 0xf762575du, 0x806567cbu, 0x196c3671u, 0x6e6b06e7u,
      0xfed41b76u, 0x89d32be0u, 0x10da7a5au, 0x67dd4accu, 0xf9b9df6fu, 0x8ebeeff9u, 0x17b7be43u, 0x60b08ed5u,
      0xd6d6a3e8u, 0xa1d1937eu, 0x38d8c2c4u, 0x4fdff252u, 0xd1bb67f1u, 0xa6bc5767u, 0x3fb506ddu, 0x48b2364bu,
      0xd80d2bdau, 0xaf0a1b4cu, 0x36034af6u, 0x41047a60u, 0xdf60efc3u, 0xa867df55u, 0x316e8eefu, 0x4669be79u,
      0xcb61b38cu, 0xbc66831au, 0x256fd2a0u, 0x5268e236u, 0xcc0c7795u, 0xbb0b4703u, 0x220216b9u, 0x5505262fu,
      0xc5ba3bbeu, 0xb2bd0b28u, 0x2bb45a92u, 0x5cb36a04u, 0xc2d7ffa7u, 0xb5d0cf31u, 0x2cd99e8bu, 0x5bdeae1du,
      0x9b64c2b0u, 0xec63f226u, 0x756aa39cu, 0x026d930au, 0x9c0906a9u, 0xeb0e363fu, 0x72076785u, 0x05005713u,
      0x95bf4a82u, 0xe2b87a14u, 0x7bb12baeu, 0x0cb61b38u, 0x92d28e9bu, 0xe5d5be0du, 0x7cdcefb7u, 0x0bdbdf21u,
      0x86d3d2d4u, 0xf1d4e242u, 0x68ddb3f8u, 0x1fda836eu, 0x81be16cdu, 0xf6b9265bu, 0x6fb077e1u, 0x18b74777u,
      0x88085ae6u, 0xff0f6a70u, 0x66063bcau, 0x11010b5cu, 0x8f659effu, 0xf862ae69u, 0x616bffd3u, 0x166ccf45u,
      0xa00ae278u, 0xd70dd2eeu, 0x4e048354u, 0x3903b3c2u, 0xa7672661u, 0xd06016f7u, 0x4969474du, 0x3e6e77dbu,
      0xaed16a4au, 0xd9d65adcu, 0x40df0b66u, 0x37d83bf0u, 0xa9bcae53u, 0xdebb9ec5u, 0x47b2cf7fu, 0x30b5ffe9u,
      0xbdbdf21cu, 0xcabac28au, 0x53b39330u, 0x24b4a3a6u, 0xbad03605u, 0xcdd70693u, 0x54de5729u, 0x23d967bfu,
      0xb3667a2eu, 0xc4614ab8u, 0x5d681b02u, 0x2a6f2b94u, 0xb40bbe37u, 0xc30c8ea1u, 0x5a05df1bu, 0x2d02ef8du};
  size_t i;
  crc = ~crc;
  for (i = 0; i < n; ++i) crc = (crc >> 8) ^ t[(crc ^ p[i]) & 0xFFu];
  return ~crc;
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

/* v in [lo, hi]; false for NaN */
static int within(double v, double lo, double hi) { return v >= lo && v <= hi; }

static int period_ok(double p) { return p > 0.0 && p <= 0.1; }

int sc_load_trajectory(const unsigned char *blob, size_t len, const char *model_hash16, double period_s,
                       sc_trajectory *out) {
  uint32_t n;
  size_t k, j;
  double dt;
  if (out) out->n = 0;
  if (!blob || !out || !period_ok(period_s)) return SC_ERR_ARG;
  if (len < SC_BLOB_HEADER_BYTES) return SC_ERR_SIZE;
  if (memcmp(blob, SC_BLOB_MAGIC, 8) != 0) return SC_ERR_MAGIC;
  if (rd_u32(blob + SC_BLOB_AT_NQ) != (uint32_t)SM_NQ) return SC_ERR_NQ;
  n = rd_u32(blob + SC_BLOB_AT_COUNT);
  if (n < 2 || n > SC_MAX_SAMPLES) return SC_ERR_COUNT;
  if (rd_u32(blob + SC_BLOB_AT_SAMPLE_BYTES) != SC_BLOB_SAMPLE_BYTES ||
      rd_u32(blob + SC_BLOB_AT_HEADER_BYTES) != SC_BLOB_HEADER_BYTES ||
      len != SC_BLOB_HEADER_BYTES + (size_t)n * SC_BLOB_SAMPLE_BYTES)
    return SC_ERR_SIZE;
  if (rd_u32(blob + SC_BLOB_AT_CHECKSUM) !=
      crc32_update(crc32_update(0u, blob, SC_BLOB_AT_CHECKSUM), blob + SC_BLOB_HEADER_BYTES, len - SC_BLOB_HEADER_BYTES))
    return SC_ERR_CHECKSUM;
  for (k = SC_BLOB_AT_RESERVED; k < SC_BLOB_AT_CHECKSUM; ++k)
    if (blob[k] != 0) return SC_ERR_RESERVED;
  if (model_hash16 && memcmp(blob + SC_BLOB_AT_HASH, model_hash16, 16) != 0) return SC_ERR_HASH;
  dt = rd_f64(blob + SC_BLOB_AT_DT);
  if (!(fabs(dt - period_s) <= SC_DT_TOLERANCE_S)) return SC_ERR_DT;
  for (k = 0; k < n; ++k)
    for (j = 0; j < SM_NQ; ++j) {
      const unsigned char *p = blob + SC_BLOB_HEADER_BYTES + k * SC_BLOB_SAMPLE_BYTES + j * 8;
      out->q[k][j] = rd_f64(p);
      out->qd[k][j] = rd_f64(p + (size_t)8 * SM_NQ);
      out->qdd[k][j] = rd_f64(p + (size_t)16 * SM_NQ);
      if (!(isfinite(out->q[k][j]) && isfinite(out->qd[k][j]) && isfinite(out->qdd[k][j]))) return SC_ERR_SAMPLE;
    }
  out->dt = dt;
  out->n = (int)n;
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
    case SC_FAULT_ZMP: return "measured ZMP outside the sole";
    case SC_FAULT_REFERENCE: return "reference not finite";
    default: return "unknown";
  }
}

const char *sc_error_name(int code) {
  switch (code) {
    case SC_OK: return "ok";
    case SC_ERR_ARG: return "bad argument (NULL pointer, or period_s not in (0, 0.1] s)";
    case SC_ERR_MAGIC: return "magic: not a trajectory blob of format " SC_BLOB_MAGIC;
    case SC_ERR_HASH: return "hash: trajectory made for another model";
    case SC_ERR_SIZE: return "size: blob length or a size field differs from the format's";
    case SC_ERR_CHECKSUM: return "checksum: mismatch, the blob is corrupted";
    case SC_ERR_COUNT: return "count: sample count below 2 or above the controller's capacity";
    case SC_ERR_DT: return "dt: sample interval differs from the control period";
    case SC_ERR_SAMPLE: return "sample: a trajectory sample is NaN or infinite";
    case SC_ERR_RESERVED: return "reserved: reserved header bytes not zero";
    case SC_ERR_HOLD: return "hold: a hold count outside its joint's range";
    case SC_ERR_NQ: return "nq: trajectory made for a model with another number of joints";
    case SC_ERR_CFG_PERIOD: return "config period_s: not in (0, 0.1] s";
    case SC_ERR_CFG_PARAMS: return "config params: refused by the model's check_params (" SM_NAME ")";
    case SC_ERR_CFG_THETA: return "config theta_lo/theta_hi: not finite, lo >= hi or outside [-pi, pi]";
    case SC_ERR_CFG_MAX_STEP: return "config max_step_deg: not in (0, 180]";
    case SC_ERR_CFG_SUPPORT: return "config support_lo/support_hi: not finite, lo >= hi or beyond 1 m";
    case SC_ERR_CFG_SEAT_OFF: return "config seat_off_s: not finite or negative";
    case SC_ERR_CFG_ZMP_OUT_TIME: return "config zmp_out_time_s: not in [0, 1] s";
    case SC_ERR_CFG_TRACKING: return "config tracking_limit_deg: not in (0, 90]";
    case SC_ERR_CFG_STALE: return "config stale_time_s: not in [0, 1] s";
    case SC_ERR_CFG_FSR_RANGE: return "config fsr_min/fsr_max: not finite or fsr_min >= fsr_max";
    case SC_ERR_CFG_ENCODER_LIMIT: return "config encoder_limit: not in [1, 209 x 360] counts";
    case SC_ERR_CFG_JOINT_RANGE: return "config joint_lo/joint_hi: lo >= hi or beyond +-encoder_limit";
    case SC_ERR_CFG_FSR_RIGHT: return "config fsr_right: a value not finite, or kgf or threshold <= 0";
    case SC_ERR_CFG_FSR_LEFT: return "config fsr_left: a value not finite, or kgf or threshold <= 0";
    case SC_ERR_CFG_START_BLEND: return "config start_blend_s: not in [0, 10] s";
    case SC_ERR_CFG_SERVO: return "config servo map: a column not in 0..22 (left leg: or -1), used twice, "
                                  "|counts per degree| not in [1, 1e4] or an offset beyond +-encoder_limit";
    default: return "unknown error";
  }
}

static int all_finite(const double *v, int n) {
  int i;
  for (i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

static int calibration_ok(const sc_fsr_calibration *k) {
  return all_finite(k->a, 4) && all_finite(k->b, 4) && all_finite(k->c, 4) && all_finite(k->L, 3) &&
         isfinite(k->LX) && isfinite(k->LY) && isfinite(k->MX) && isfinite(k->MY) &&
         k->kgf > 0.0 && isfinite(k->kgf) && k->threshold > 0.0 && isfinite(k->threshold);
}

/* slot s drives a servo (right-leg slots always; a left-leg slot may be -1: none) */
static int slot_used(const sc_config *g, int s) {
  return s >= 0 && s < SC_N_SAGITTAL && (s < SM_NQ || g->servo_col[s] != -1);
}

static int servo_map_ok(const sc_config *g) {
  int s, r;
  for (s = 0; s < SC_N_SAGITTAL; ++s) {
    double k = fabs(g->servo_counts_per_deg[s]);
    if (!slot_used(g, s)) continue;
    if (!(g->servo_col[s] >= 0 && g->servo_col[s] < SC_N_JOINTS)) return 0;
    if (!(k >= 1.0 && k <= 1e4)) return 0;
    if (!(g->servo_offset[s] >= -g->encoder_limit && g->servo_offset[s] <= g->encoder_limit)) return 0;
    for (r = 0; r < s; ++r)
      if (slot_used(g, r) && g->servo_col[r] == g->servo_col[s]) return 0;
  }
  return 1;
}

int sc_check_config(const sc_config *g) {
  int j;
  if (!g) return SC_ERR_ARG;
  if (!period_ok(g->period_s)) return SC_ERR_CFG_PERIOD;
  if (sm_check_params(g->params) != -1) return SC_ERR_CFG_PARAMS;
  for (j = 0; j < SM_NQ; ++j)
    if (!(within(g->theta_lo[j], -PI, PI) && within(g->theta_hi[j], -PI, PI) && g->theta_lo[j] < g->theta_hi[j]))
      return SC_ERR_CFG_THETA;
  if (!(g->max_step_deg > 0.0 && g->max_step_deg <= 180.0)) return SC_ERR_CFG_MAX_STEP;
  if (!(within(g->support_lo, -1.0, 1.0) && within(g->support_hi, -1.0, 1.0) && g->support_lo < g->support_hi))
    return SC_ERR_CFG_SUPPORT;
  if (!(g->seat_off_s >= 0.0 && isfinite(g->seat_off_s))) return SC_ERR_CFG_SEAT_OFF;
  if (!within(g->zmp_out_time_s, 0.0, 1.0)) return SC_ERR_CFG_ZMP_OUT_TIME;
  if (!(g->tracking_limit_deg > 0.0 && g->tracking_limit_deg <= 90.0)) return SC_ERR_CFG_TRACKING;
  if (!within(g->stale_time_s, 0.0, 1.0)) return SC_ERR_CFG_STALE;
  if (!(isfinite(g->fsr_min) && isfinite(g->fsr_max) && g->fsr_min < g->fsr_max)) return SC_ERR_CFG_FSR_RANGE;
  if (!(g->encoder_limit >= 1 && g->encoder_limit <= SC_ENCODER_LIMIT_MAX)) return SC_ERR_CFG_ENCODER_LIMIT;
  if (!servo_map_ok(g)) return SC_ERR_CFG_SERVO;
  for (j = 0; j < SC_N_SAGITTAL; ++j)
    if (slot_used(g, j) &&
        !(g->joint_lo[j] >= -g->encoder_limit && g->joint_hi[j] <= g->encoder_limit && g->joint_lo[j] < g->joint_hi[j]))
      return SC_ERR_CFG_JOINT_RANGE;
  if (!calibration_ok(&g->fsr_right)) return SC_ERR_CFG_FSR_RIGHT;
  if (!calibration_ok(&g->fsr_left)) return SC_ERR_CFG_FSR_LEFT;
  if (!within(g->start_blend_s, 0.0, 10.0)) return SC_ERR_CFG_START_BLEND;
  return SC_OK;
}

int sc_init(sc_controller *c, const sc_config *cfg, const sc_trajectory *traj, const int32_t *hold) {
  int i, j, rc;
  if (!c) return SC_ERR_ARG;
  memset(c, 0, sizeof *c);                  /* IDLE until every check has passed */
  if (!cfg || !traj || !hold) return SC_ERR_ARG;
  if ((rc = sc_check_config(cfg)) != SC_OK) return rc;
  if (traj->n < 2 || traj->n > SC_MAX_SAMPLES) return SC_ERR_COUNT;
  if (!(fabs(traj->dt - cfg->period_s) <= SC_DT_TOLERANCE_S)) return SC_ERR_DT;
  for (i = 0; i < traj->n; ++i)
    if (!(all_finite(traj->q[i], SM_NQ) && all_finite(traj->qd[i], SM_NQ) && all_finite(traj->qdd[i], SM_NQ)))
      return SC_ERR_SAMPLE;
  for (i = 0; i < SC_N_JOINTS; ++i) { c->lo[i] = -cfg->encoder_limit; c->hi[i] = cfg->encoder_limit; }
  for (j = 0; j < SC_N_SAGITTAL; ++j)
    if (slot_used(cfg, j)) {
      c->lo[cfg->servo_col[j]] = cfg->joint_lo[j]; c->hi[cfg->servo_col[j]] = cfg->joint_hi[j];
      c->slot[c->n_servo] = j;
      c->col[c->n_servo] = cfg->servo_col[j];
      c->slew_counts[c->n_servo] = cfg->max_step_deg * fabs(cfg->servo_counts_per_deg[j]);
      c->track_counts[c->n_servo] = cfg->tracking_limit_deg * fabs(cfg->servo_counts_per_deg[j]);
      c->mirror_col[c->n_servo] = j >= SM_NQ && cfg->servo_counts_per_deg[j] == -cfg->servo_counts_per_deg[j - SM_NQ] &&
                                  cfg->servo_offset[j] == -cfg->servo_offset[j - SM_NQ] ? cfg->servo_col[j - SM_NQ] : -1;
      ++c->n_servo;
    }
  for (i = 0; i < SC_N_JOINTS; ++i)
    if (!(hold[i] >= c->lo[i] && hold[i] <= c->hi[i])) return SC_ERR_HOLD;
  c->cfg = *cfg;
  c->traj = traj;
  for (i = 0; i < SC_N_JOINTS; ++i) c->hold[i] = c->last_cmd[i] = hold[i];
  for (i = 0; i < 8; ++i) c->last_fsr[i] = NAN;
  /* the measured posture from each joint's right-leg slot: theta = (counts - offset) / counts_per_deg */
  for (j = 0; j < SM_NQ; ++j) {
    double th0 = j ? traj->q[0][j] - traj->q[0][j - 1] : traj->q[0][0];
    c->start_offset[j] = ((double)hold[cfg->servo_col[j]] - (double)cfg->servo_offset[j]) / cfg->servo_counts_per_deg[j]
                         * DEG - th0;
  }
  c->state = SC_RUNNING;
  return SC_OK;
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

static void fault(sc_controller *c, int code) {
  if (c->state != SC_FAULT) { c->state = SC_FAULT; c->fault = code; }
}

static int count_up(int n) { return n < INT_MAX ? n + 1 : n; }

int sc_step(sc_controller *c, const int32_t *enc, const double *fsr_r, const double *fsr_l, int32_t *cmd,
            sc_diagnostics *d) {
  const sc_config *g;
  const sc_trajectory *tr;
  double t, s, th[SM_NQ], th_deg[SM_NQ], q[SM_NQ], qd[SM_NQ], qdd[SM_NQ], tau[SM_NQ], u[SM_NQ], f[2], xz;
  double xr, yr, fr, xl, yl, fl, zmp = NAN, w;
  int i, j, kk, ok_r, ok_l, vr, vl, ref_ok, model_status;

  if (!c || !enc || !fsr_r || !fsr_l || !cmd) return SC_ERR_ARG;
  if (c->state == SC_IDLE || !c->traj) return SC_IDLE;
  g = &c->cfg;
  tr = c->traj;
  t = c->k * g->period_s;

  /* sensors: NaN / range, stale per foot, then the measured ZMP */
  for (j = 0; j < 2; ++j) {
    const double *v = j ? fsr_l : fsr_r;
    int same = 1;
    for (i = 0; i < 4; ++i) {
      if (!isfinite(v[i])) fault(c, SC_FAULT_SENSOR_NAN);
      else if (!within(v[i], g->fsr_min, g->fsr_max)) fault(c, SC_FAULT_SENSOR_RANGE);
      if (!(v[i] == c->last_fsr[4 * j + i])) same = 0;
      c->last_fsr[4 * j + i] = v[i];
    }
    c->stale_steps[j] = same ? count_up(c->stale_steps[j]) : 0;
    if (!(c->stale_steps[j] * g->period_s <= g->stale_time_s)) fault(c, SC_FAULT_SENSOR_STALE);
  }
  ok_r = sc_foot_zmp(&g->fsr_right, fsr_r, &xr, &yr, &fr);
  ok_l = sc_foot_zmp(&g->fsr_left, fsr_l, &xl, &yl, &fl);
  vr = ok_r && isfinite(yr) && isfinite(fr);
  vl = ok_l && isfinite(yl) && isfinite(fl);
  w = (vr ? fr : 0.0) + (vl ? fl : 0.0);
  if (w > 0.0) zmp = ((vr ? fr * yr : 0.0) + (vl ? fl * yl : 0.0)) / w;

  /* encoders: every joint in its range; the sagittal joints of both legs near their commands (in
   * double: no int32 overflow for any count) */
  for (i = 0; i < SC_N_JOINTS; ++i)
    if (!(enc[i] >= c->lo[i] && enc[i] <= c->hi[i])) fault(c, SC_FAULT_ENCODER_RANGE);
  for (i = 0; i < c->n_servo; ++i) {
    int col = c->col[i];
    if (!(fabs((double)enc[col] - (double)c->last_cmd[col]) <= c->track_counts[i])) fault(c, SC_FAULT_TRACKING);
  }

  /* ZMP watchdog.  After seat-off the measured ZMP must stay in the window (an undefined one counts as
   * outside).  Before it the chair carries weight and the feet's ZMP may lie anywhere behind the toe
   * (HOAP-3 seated: about -60 mm), but a foot pivoting on its toe still shows as a ZMP past the
   * window's front edge (a rocking foot unloads now and then: an undefined ZMP then neither starts nor
   * resets the count).  Fault once it has been outside for more than zmp_out_time_s. */
  if (c->state == SC_RUNNING) {
    if (!(t < g->seat_off_s)) {
      int inside = within(zmp, g->support_lo, g->support_hi);
      c->zmp_out_steps = inside ? 0 : count_up(c->zmp_out_steps);
    } else if (isfinite(zmp)) {
      c->zmp_out_steps = zmp <= g->support_hi ? 0 : count_up(c->zmp_out_steps);
    }
    if (!(c->zmp_out_steps * g->period_s <= g->zmp_out_time_s)) fault(c, SC_FAULT_ZMP);
  }

  /* reference sample (linear interpolation in time) and the model's view of it */
  s = t / tr->dt;
  if (!(s < tr->n - 1)) { kk = tr->n - 2; s = 1.0; }
  else { kk = (int)s; s -= kk; }
  for (j = 0; j < SM_NQ; ++j) {
    q[j] = tr->q[kk][j] + s * (tr->q[kk + 1][j] - tr->q[kk][j]);
    qd[j] = tr->qd[kk][j] + s * (tr->qd[kk + 1][j] - tr->qd[kk][j]);
    qdd[j] = tr->qdd[kk][j] + s * (tr->qdd[kk + 1][j] - tr->qdd[kk][j]);
  }
  /* inverse dynamics and ZMP in one call (generated/<model>: the same numbers as the two calls) */
  model_status = sm_id_zmp(q, qd, qdd, g->params, tau, u, &xz, f);
  if (model_status != SM_OK && model_status != SM_ERR_NO_CONTACT)
    for (j = 0; j < SM_NQ; ++j) u[j] = NAN;
  if (model_status != SM_OK) xz = NAN;

  /* commands: clamp to the joint ranges, then the slew limit; never a non-finite value */
  th[0] = q[0];
  for (j = 1; j < SM_NQ; ++j) th[j] = q[j] - q[j - 1];
  if (g->start_blend_s > 0.0 && t < g->start_blend_s) {
    double x = t / g->start_blend_s, b = 1.0 - x * x * (3.0 - 2.0 * x);
    for (j = 0; j < SM_NQ; ++j) th[j] += b * c->start_offset[j];
  }
  ref_ok = all_finite(th, SM_NQ);
  if (!ref_ok) fault(c, SC_FAULT_REFERENCE);
  for (j = 0; j < SM_NQ; ++j) {
    th[j] = clampd(th[j], g->theta_lo[j], g->theta_hi[j]);
    th_deg[j] = th[j] / DEG;
  }
  for (i = 0; i < SC_N_JOINTS; ++i) cmd[i] = c->last_cmd[i];   /* the joints outside the plan: at hold */
  if (c->state == SC_RUNNING) {
    /* each servo in use (right legs first): counts = offset + counts_per_deg x theta [deg] (|theta| <= pi:
     * no overflow), then the slew limit; a slot without a servo is never read.  A mirrored left servo
     * whose last command was the right's negated gets the right's new command negated: the same number
     * the formula gives (lround and the clamp are odd functions), without computing it again. */
    for (i = 0; i < c->n_servo; ++i) {
      int col, mc = c->mirror_col[i];
      int32_t want;
      double dlt;
      j = c->slot[i];
      col = c->col[i];
      if (mc >= 0 && c->last_cmd[col] == -c->last_cmd[mc]) { cmd[col] = -cmd[mc]; continue; }
      want = ref_ok ? g->servo_offset[j] + (int32_t)lround(th_deg[j % SM_NQ] * g->servo_counts_per_deg[j]) : 0;
      dlt = clampd((double)want - (double)c->last_cmd[col], -c->slew_counts[i], c->slew_counts[i]);
      cmd[col] = c->last_cmd[col] + (int32_t)lround(dlt);
    }
    for (i = 0; i < SC_N_JOINTS; ++i) c->last_cmd[i] = cmd[i];
    if (!(t < (tr->n - 1) * tr->dt)) c->state = SC_DONE;
  }
  /* in SC_FAULT and SC_DONE the last command (the last safe posture) is held */
  if (d) {
    d->t = t;
    d->state = c->state;
    d->fault = c->fault;
    d->zmp_model = xz;
    for (j = 0; j < SM_NQ; ++j) { d->u_model[j] = u[j]; d->theta_cmd[j] = th[j]; }
    d->zmp_measured = zmp;
    d->zmp_right = yr; d->zmp_left = yl; d->force_right = fr; d->force_left = fl;
  }
  c->k = count_up(c->k);
  return c->state;
}

size_t sc_sizeof_controller(void) { return sizeof(sc_controller); }
size_t sc_sizeof_trajectory(void) { return sizeof(sc_trajectory); }
size_t sc_sizeof_config(void) { return sizeof(sc_config); }
size_t sc_sizeof_diagnostics(void) { return sizeof(sc_diagnostics); }
int sc_nq(void) { return SM_NQ; }
int sc_np(void) { return SM_NP; }
int sc_n_sagittal(void) { return SC_N_SAGITTAL; }
int sc_max_samples(void) { return SC_MAX_SAMPLES; }
const char *sc_model_name(void) { return SM_NAME; }
const char *sc_model_hash(void) { return SM_HASH; }
