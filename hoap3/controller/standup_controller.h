/* standup_controller: plays a planned stand-up on HOAP-3 from the RT-Linux control loop.
 *
 * C99, no dynamic memory, no global mutable state: everything lives in a caller-owned sc_controller.
 * Links the generated fatip3 model (generated/fatip3) for the model's ZMP and joint torques.
 *
 * Conventions (docs/conventions.md): pendulum absolute angles q [rad]; relative joint angles
 * theta = (q1, q2 - q1, q3 - q2) = -(DH ankle, DH knee, DH hip); encoder counts: 209 per degree,
 * right hip pitch = -209 x DH, right knee and ankle pitch = +209 x DH, left leg mirrored.
 * The 23 joint columns are those of a HOAP-3 sequence line (hoap3/files.py: JOINTS).
 */
#ifndef STANDUP_CONTROLLER_H
#define STANDUP_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef SC_MAX_SAMPLES
#define SC_MAX_SAMPLES 8192          /* trajectory samples held in an sc_trajectory */
#endif
#define SC_N_JOINTS 23
#define SC_COUNTS_PER_DEG 209.0
/* columns (0-based) of the sagittal leg joints among the 23 */
#define SC_R_HIP 2
#define SC_R_KNEE 3
#define SC_R_ANKLE 4
#define SC_L_HIP 12
#define SC_L_KNEE 13
#define SC_L_ANKLE 14

/* trajectory blob: header then n x 9 little-endian doubles (q[3], qd[3], qdd[3] per sample) */
#define SC_BLOB_MAGIC "SUTRAJ01"
#define SC_BLOB_HEADER_BYTES 64

enum sc_state { SC_IDLE = 0, SC_RUNNING = 1, SC_DONE = 2, SC_FAULT = 3 };
enum sc_fault {
  SC_FAULT_NONE = 0,
  SC_FAULT_SENSOR_NAN = 1,      /* a foot sensor value is NaN or infinite */
  SC_FAULT_SENSOR_RANGE = 2,    /* a foot sensor value outside [fsr_min, fsr_max] */
  SC_FAULT_SENSOR_STALE = 3,    /* both feet's sensors unchanged for stale_time_s */
  SC_FAULT_ENCODER_RANGE = 4,   /* an encoder count outside the joint's range */
  SC_FAULT_TRACKING = 5,        /* a sagittal encoder farther than tracking_limit_deg from its command */
  SC_FAULT_ZMP = 6              /* measured ZMP outside the window for > zmp_out_time_s: after seat-off
                                   either side, before it past the front edge (a foot pivoting on its toe) */
};
enum sc_error { SC_OK = 0, SC_ERR_ARG = -1, SC_ERR_BLOB = -2, SC_ERR_HASH = -3, SC_ERR_SIZE = -4 };

typedef struct {
  double a[4], b[4], c[4];      /* per-channel polynomial p = a s^2 + b s + c */
  double L[3];                  /* load linearisation L0 p^3 + L1 p^2 + L2 p */
  double LX, LY, MX, MY;        /* [m] */
  double kgf;                   /* force unit factor */
  double threshold;             /* below it the foot's ZMP is undefined */
} sc_fsr_calibration;

typedef struct {
  double period_s;              /* control period (1 ms on the robot) */
  double params[8];             /* fatip3 parameters: g, h, m1..m3, l1..l3 */
  double theta_lo[3], theta_hi[3];   /* relative joint angle limits [rad]: ankle, knee, hip */
  double max_step_deg;          /* slew limit: largest command change per period, per joint [deg] */
  double support_lo, support_hi;     /* sole's sagittal interval about the ankle [m] */
  double seat_off_s;            /* the ZMP watchdog starts here */
  double zmp_out_time_s;        /* tolerated time with the measured ZMP outside the sole */
  double tracking_limit_deg;    /* encoder vs command */
  double stale_time_s;          /* sensors frozen this long is a fault */
  double fsr_min, fsr_max;      /* plausible raw FSR range */
  int32_t encoder_limit;        /* |counts| above this on any joint is out of range */
  sc_fsr_calibration fsr_right, fsr_left;
  double start_blend_s;         /* the commands start at the measured posture (hold) and blend into the
                                   plan over this time (smoothstep); 0: start at the plan's first sample */
} sc_config;

typedef struct {
  int n;                        /* samples */
  double dt;                    /* [s] between samples */
  double q[SC_MAX_SAMPLES][3], qd[SC_MAX_SAMPLES][3], qdd[SC_MAX_SAMPLES][3];
} sc_trajectory;

typedef struct {
  double t;                     /* time since start [s] */
  int state, fault;
  double zmp_model;             /* model ZMP of the reference [m] (NaN when undefined) */
  double u_model[3];            /* model joint torques of the reference [N m] */
  double zmp_measured;          /* force-weighted ZMP of both feet [m] (NaN when undefined) */
  double zmp_right, zmp_left, force_right, force_left;
  double theta_cmd[3];          /* commanded relative angles after clamping [rad] */
} sc_diagnostics;

typedef struct {
  sc_config cfg;
  const sc_trajectory *traj;
  int k, state, fault;
  int32_t hold[SC_N_JOINTS];    /* posture of the joints the trajectory does not drive */
  int32_t last_cmd[SC_N_JOINTS];
  double last_fsr[8];
  double stale_timer, zmp_out_timer;
  double start_offset[3];       /* measured start posture minus the plan's first sample [rad] */
} sc_controller;

/* Parse and check a trajectory blob (magic, version, sizes, model hash prefix, FNV-1a checksum). */
int sc_load_trajectory(const unsigned char *blob, size_t len, const char *model_hash16, sc_trajectory *out);
/* hold: the 23 counts of the robot's current posture (non-sagittal joints are held there; with
 * cfg->start_blend_s > 0 the sagittal commands start from it and blend into the plan). */
int sc_init(sc_controller *c, const sc_config *cfg, const sc_trajectory *traj, const int32_t *hold);
/* One control period: measured encoders (23 counts) and raw FSR values (right CH0..3, left CH0..3)
 * in; commands (23 counts) out.  Returns the state. */
int sc_step(sc_controller *c, const int32_t *encoders, const double *fsr_right, const double *fsr_left,
            int32_t *cmd, sc_diagnostics *diag);
/* Foot ZMP from raw FSR values (exposed for tests and tools): returns 1 if defined. */
int sc_foot_zmp(const sc_fsr_calibration *cal, const double *raw, double *x, double *y, double *force);
const char *sc_fault_name(int fault);
/* sizes of the caller-owned structs, for bindings that allocate them (ctypes) */
size_t sc_sizeof_controller(void);
size_t sc_sizeof_trajectory(void);
size_t sc_sizeof_config(void);
size_t sc_sizeof_diagnostics(void);

#ifdef __cplusplus
}
#endif
#endif
