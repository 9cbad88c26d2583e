/* standup_controller: plays a planned stand-up on HOAP-3 from the RT-Linux control loop.
 *
 * C99, no dynamic memory, no global mutable state: everything lives in a caller-owned sc_controller.
 * Written once for any generated model: it includes "standup_model.h" (generated/<name>/, the model
 * under generic names SM_NQ, SM_NP, SM_HASH, sm_zmp, ...) and is compiled with -I generated/<name> of
 * the model to use (CMake: -DSTANDUP_MODEL=<name>); every size below follows that model.
 *
 * Conventions (docs/conventions.md): pendulum absolute angles q [rad] (SM_NQ of them); relative joint
 * angles theta = (q1, q2 - q1, ..., qN - qN-1).  Which servos a model joint drives, and how, is data
 * (robot.toml [sagittal] and [servos.*], written into sc_config by hoap3/controller.py): servo slot s
 * (joint s % SM_NQ; slots 0..SM_NQ-1 the right leg, SM_NQ.. the left, -1 column for none) commands
 * column servo_col[s] with counts = servo_offset[s] + servo_counts_per_deg[s] x theta [deg].
 * The 23 joint columns are those of a HOAP-3 sequence line (hoap3/files.py: JOINTS).
 *
 * Every input is checked: sc_load_trajectory refuses a blob with any wrong field, sc_init any invalid
 * config field, trajectory or hold posture, each with its own code (sc_error_name); every watchdog
 * comparison is written so that a NaN trips it rather than disabling it.
 */
#ifndef STANDUP_CONTROLLER_H
#define STANDUP_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#include "standup_model.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef SC_MAX_SAMPLES
#define SC_MAX_SAMPLES 8192          /* trajectory samples held in an sc_trajectory */
#endif
#define SC_N_JOINTS 23               /* the servo columns of a HOAP-3 command (sequence line) */
#define SC_SERVOS_PER_JOINT 2         /* a model joint drives one servo per leg (the second may be none) */
#define SC_N_SAGITTAL (SC_SERVOS_PER_JOINT * SM_NQ)   /* servo slots of sc_config: right leg, then left */

/* Trajectory blob, format 4: a 64-byte header then n samples of 3 x SM_NQ little-endian doubles
 * (q[NQ], qd[NQ], qdd[NQ]).  Header fields at these byte offsets (all little-endian):
 *   0 magic "SUTRAJ04" | 8 n u32 | 12 bytes per sample u32 (24 x NQ) | 16 dt f64 [s] |
 *   24 model hash prefix, 16 ASCII characters | 40 header bytes u32 (64) | 44 NQ u32 (the model's
 *   joints) | 48..59 reserved, zero |
 *   60 CRC-32 (IEEE 802.3, zlib's crc32) of the whole blob except these 4 bytes: bytes [0, 60) then
 *      [64, end).  (Format 3 had FNV-1a there, byte-serial and slow to compute in Python.)
 * hoap3/controller.py reads these macros to write the same layout. */
#define SC_BLOB_MAGIC "SUTRAJ04"
#define SC_BLOB_HEADER_BYTES 64
#define SC_BLOB_BYTES_PER_JOINT 24     /* q, qd, qdd: one double each */
#define SC_BLOB_SAMPLE_BYTES ((size_t)SC_BLOB_BYTES_PER_JOINT * SM_NQ)
#define SC_BLOB_AT_COUNT 8
#define SC_BLOB_AT_SAMPLE_BYTES 12
#define SC_BLOB_AT_DT 16
#define SC_BLOB_AT_HASH 24
#define SC_BLOB_AT_HEADER_BYTES 40
#define SC_BLOB_AT_NQ 44
#define SC_BLOB_AT_RESERVED 48
#define SC_BLOB_AT_CHECKSUM 60
#define SC_DT_TOLERANCE_S 1e-9        /* |blob dt - control period| allowed */

enum sc_state { SC_IDLE = 0, SC_RUNNING = 1, SC_DONE = 2, SC_FAULT = 3 };
enum sc_fault {
  SC_FAULT_NONE = 0,
  SC_FAULT_SENSOR_NAN = 1,      /* a foot sensor value is NaN or infinite */
  SC_FAULT_SENSOR_RANGE = 2,    /* a foot sensor value outside [fsr_min, fsr_max] */
  SC_FAULT_SENSOR_STALE = 3,    /* one foot's four sensors unchanged for longer than stale_time_s */
  SC_FAULT_ENCODER_RANGE = 4,   /* an encoder count outside its joint's range (sagittal joints:
                                   joint_lo/hi; the others: +-encoder_limit) */
  SC_FAULT_TRACKING = 5,        /* a sagittal encoder (either leg) farther than tracking_limit_deg from its
                                   command */
  SC_FAULT_ZMP = 6,             /* measured ZMP outside the window for > zmp_out_time_s: after seat-off
                                   either side, before it past the front edge (a foot pivoting on its toe) */
  SC_FAULT_REFERENCE = 7        /* the reference or its command is not finite (cannot happen with a
                                   trajectory that passed sc_init; a last line of defence) */
};
/* Return codes of sc_load_trajectory and sc_init (negative); sc_error_name(code) says which field. */
enum sc_error {
  SC_OK = 0,
  SC_ERR_ARG = -1,              /* a NULL pointer, or period_s of sc_load_trajectory not in (0, 0.1] s */
  SC_ERR_MAGIC = -2,            /* not a trajectory blob of this format ("SUTRAJ04") */
  SC_ERR_HASH = -3,             /* the blob was made for another model (model hash prefix) */
  SC_ERR_SIZE = -4,             /* blob length != header + n x sample bytes, or a size field wrong */
  SC_ERR_CHECKSUM = -5,         /* checksum mismatch: the blob is corrupted */
  SC_ERR_COUNT = -6,            /* sample count < 2 or > SC_MAX_SAMPLES */
  SC_ERR_DT = -7,               /* sample interval differs from the control period */
  SC_ERR_SAMPLE = -8,           /* a trajectory sample is NaN or infinite */
  SC_ERR_RESERVED = -9,         /* reserved header bytes not zero */
  SC_ERR_HOLD = -10,            /* a hold count outside its joint's range */
  SC_ERR_NQ = -11,              /* the blob was made for a model with another number of joints than SM_NQ */
  /* sc_init: the first invalid field of sc_config */
  SC_ERR_CFG_PERIOD = -20,      /* period_s not in (0, 0.1] s */
  SC_ERR_CFG_PARAMS = -21,      /* params refused by the model's check_params (sm_check_params) */
  SC_ERR_CFG_THETA = -22,       /* theta_lo/hi not finite, lo >= hi, or outside [-pi, pi] */
  SC_ERR_CFG_MAX_STEP = -23,    /* max_step_deg not in (0, 180] */
  SC_ERR_CFG_SUPPORT = -24,     /* support_lo/hi not finite, lo >= hi, or beyond 1 m */
  SC_ERR_CFG_SEAT_OFF = -25,    /* seat_off_s not finite or negative */
  SC_ERR_CFG_ZMP_OUT_TIME = -26,/* zmp_out_time_s not in [0, 1] s */
  SC_ERR_CFG_TRACKING = -27,    /* tracking_limit_deg not in (0, 90] */
  SC_ERR_CFG_STALE = -28,       /* stale_time_s not in [0, 1] s */
  SC_ERR_CFG_FSR_RANGE = -29,   /* fsr_min/max not finite or fsr_min >= fsr_max */
  SC_ERR_CFG_ENCODER_LIMIT = -30, /* encoder_limit not in [1, SC_ENCODER_LIMIT_MAX] */
  SC_ERR_CFG_JOINT_RANGE = -31, /* joint_lo >= joint_hi or beyond +-encoder_limit */
  SC_ERR_CFG_FSR_RIGHT = -32,   /* right foot calibration: a value not finite, kgf or threshold <= 0 */
  SC_ERR_CFG_FSR_LEFT = -33,    /* left foot calibration: the same */
  SC_ERR_CFG_START_BLEND = -34, /* start_blend_s not in [0, 10] s */
  SC_ERR_CFG_SERVO = -35        /* servo map: a right-leg column not in 0..22, a left-leg column neither -1
                                   nor in 0..22, a column used twice, |counts per degree| not in
                                   [1, 1e4], or an offset beyond +-encoder_limit */
};
#define SC_ENCODER_LIMIT_MAX (209 * 360)

typedef struct {
  double a[4], b[4], c[4];      /* per-channel polynomial p = a s^2 + b s + c */
  double L[3];                  /* load linearisation L0 p^3 + L1 p^2 + L2 p */
  double LX, LY, MX, MY;        /* [m] */
  double kgf;                   /* force unit factor (> 0) */
  double threshold;             /* below it the foot's ZMP is undefined (> 0) */
} sc_fsr_calibration;

typedef struct {
  double period_s;              /* control period (1 ms on the robot) */
  double params[SM_NP];         /* the model's parameters (its p layout) */
  double theta_lo[SM_NQ], theta_hi[SM_NQ];   /* relative joint angle limits [rad], model joint order */
  double max_step_deg;          /* slew limit: largest command change per period, per joint [deg] */
  double support_lo, support_hi;     /* sole's sagittal interval about the ankle [m] */
  double seat_off_s;            /* the ZMP watchdog watches both edges from here */
  double zmp_out_time_s;        /* tolerated time with the measured ZMP outside the sole */
  double tracking_limit_deg;    /* encoder vs command */
  double stale_time_s;          /* one foot's sensors frozen longer than this is a fault */
  double fsr_min, fsr_max;      /* plausible raw FSR range */
  int32_t encoder_limit;        /* |counts| above this on a non-sagittal joint is out of range */
  int32_t servo_col[SC_N_SAGITTAL];      /* slot s: column among the 23 (-1: none, left-leg slots only) */
  int32_t servo_offset[SC_N_SAGITTAL];   /* counts at theta = 0 */
  double servo_counts_per_deg[SC_N_SAGITTAL];   /* signed: counts = offset + this x theta [deg] */
  int32_t joint_lo[SC_N_SAGITTAL], joint_hi[SC_N_SAGITTAL];   /* each slot's encoder range [counts]
                                   (robot.toml [joints] and [servos.*] via the tool) */
  sc_fsr_calibration fsr_right, fsr_left;
  double start_blend_s;         /* the commands start at the measured posture (hold) and blend into the
                                   plan over this time (smoothstep); 0: start at the plan's first sample */
} sc_config;

typedef struct {
  int n;                        /* samples */
  double dt;                    /* [s] between samples: the control period */
  double q[SC_MAX_SAMPLES][SM_NQ], qd[SC_MAX_SAMPLES][SM_NQ], qdd[SC_MAX_SAMPLES][SM_NQ];
} sc_trajectory;

typedef struct {
  double t;                     /* time since start [s] */
  int state, fault;
  double zmp_model;             /* model ZMP of the reference [m] (NaN when undefined) */
  double u_model[SM_NQ];        /* model joint torques of the reference [N m] */
  double zmp_measured;          /* force-weighted ZMP of both feet [m] (NaN when undefined) */
  double zmp_right, zmp_left, force_right, force_left;
  double theta_cmd[SM_NQ];      /* commanded relative angles after clamping [rad] */
} sc_diagnostics;

typedef struct {
  sc_config cfg;
  const sc_trajectory *traj;
  int k, state, fault;
  int32_t hold[SC_N_JOINTS];    /* posture of the joints the trajectory does not drive */
  int32_t last_cmd[SC_N_JOINTS];
  int32_t lo[SC_N_JOINTS], hi[SC_N_JOINTS];   /* each joint's encoder range [counts] */
  double last_fsr[8];
  int stale_steps[2];           /* periods with a foot's four sensors unchanged: right, left */
  int zmp_out_steps;            /* periods with the measured ZMP outside the watchdog's window */
  double start_offset[SM_NQ];   /* measured start posture (right-leg slot) minus the plan's first sample [rad] */
  int n_servo;                  /* the servo slots in use (from cfg at sc_init), and per slot: */
  int slot[SC_N_SAGITTAL];      /*   its index in cfg's slot arrays, and its column */
  int col[SC_N_SAGITTAL];
  double slew_counts[SC_N_SAGITTAL], track_counts[SC_N_SAGITTAL];   /*   slew and tracking limits [counts] */
  int mirror_col[SC_N_SAGITTAL];   /*   a left servo whose factor and offset are the right one's negated:
                                      the right servo's column (its command is then exactly the right's
                                      negated while its last one was), else -1 */
} sc_controller;

/* Parse and check a trajectory blob: every header field (magic, NQ = SM_NQ, count, sizes, dt equal to period_s
 * within SC_DT_TOLERANCE_S, reserved bytes, the model hash prefix unless model_hash16 is NULL), the
 * checksum over the whole blob, and every sample finite.  On an error *out holds no samples (n = 0). */
int sc_load_trajectory(const unsigned char *blob, size_t len, const char *model_hash16, double period_s,
                       sc_trajectory *out);
/* The first invalid field of cfg (SC_ERR_CFG_*, every test written so that NaN fails it), or SC_OK. */
int sc_check_config(const sc_config *cfg);
/* Check cfg (every field), traj (count, dt = cfg->period_s, samples finite) and hold (the 23 counts of
 * the robot's current posture, each within its joint's range), then start.  Non-sagittal joints are held
 * at hold; with cfg->start_blend_s > 0 the sagittal commands start from it and blend into the plan.
 * On an error the controller is left IDLE (sc_step then writes nothing). */
int sc_init(sc_controller *c, const sc_config *cfg, const sc_trajectory *traj, const int32_t *hold);
/* One control period: measured encoders (23 counts) and raw FSR values (right CH0..3, left CH0..3)
 * in; commands (23 counts) out.  Returns the state (SC_IDLE, cmd untouched, when not initialised). */
int sc_step(sc_controller *c, const int32_t *encoders, const double *fsr_right, const double *fsr_left,
            int32_t *cmd, sc_diagnostics *diag);
/* Foot ZMP from raw FSR values (exposed for tests and tools): returns 1 if defined. */
int sc_foot_zmp(const sc_fsr_calibration *cal, const double *raw, double *x, double *y, double *force);
const char *sc_fault_name(int fault);
const char *sc_error_name(int code);
/* sizes of the caller-owned structs, for bindings that allocate them (ctypes) */
size_t sc_sizeof_controller(void);
size_t sc_sizeof_trajectory(void);
size_t sc_sizeof_config(void);
size_t sc_sizeof_diagnostics(void);
/* the model this controller was compiled for: its joints (SM_NQ), parameters (SM_NP), servo slots
 * (SC_N_SAGITTAL), trajectory capacity (SC_MAX_SAMPLES), name and full hash */
int sc_nq(void);
int sc_np(void);
int sc_n_sagittal(void);
int sc_max_samples(void);
const char *sc_model_name(void);
const char *sc_model_hash(void);

#ifdef __cplusplus
}
#endif
#endif
