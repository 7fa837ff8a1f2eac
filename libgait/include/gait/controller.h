/* The walking controller: one code path for `gaitctl sim`, the LCM robot loop and training.
 *
 * MuJoCo's pattern: a gait_model built once and read-only after (robot model, gains, limits,
 * networks), and a gait_data that owns every runtime buffer. gait_tick() runs one 1 kHz tick
 * (the 50 Hz planner steps inside it) and never allocates. */
#ifndef GAIT_CONTROLLER_H
#define GAIT_CONTROLLER_H
#include "gait/api.h"
#include <stdint.h>
#include "gait/layout.h"
#include "gait/mjcf.h"
#include "gait/planner.h"
#include "gait/status.h"
#ifdef __cplusplus
extern "C" {
#endif

struct mjModel_;
typedef struct gait_model gait_model;
typedef struct gait_data gait_data;

typedef enum {
  GAIT_PLANNER_ALIP = 0,   /* model-based ALIP foot placement */
  GAIT_PLANNER_LATENT = 1  /* encoder + PPO policy from weights/ */
} gait_planner_kind;

/* Task gains and weights of the task-space controller (accelerations in m/s^2 and rad/s^2; weights are
 * relative to each other). gait_config_default sets the values given beside each field. */
typedef struct {
  double kp_z, kd_z, w_z;           /* base height: 100, 20, 10 */
  double kp_xy, kd_xy, w_xy;        /* CoM over the feet while standing: 30, 10, 2 */
  double kv_xy, w_vxy;              /* base velocity while walking: 4, 2 */
  double kp_rot, kd_rot, w_rot;     /* torso upright, heading held: 150, 25, 10 */
  double kp_sw, kd_sw, w_sw;        /* swing-foot position: 400, 40, 10 */
  double kp_swr, kd_swr, w_swr;     /* swing sole kept flat: 200, 30, 3 */
  double kp_arm, kd_arm, w_arm;     /* arms at the nominal pose: 100, 20, 1 */
  double kp_post, kd_post, w_post;  /* posture regulariser, all joints: 50, 10, 0.02 */
  double w_force;                   /* regulariser on the contact forces: 1e-3 */
  double mu;                        /* friction coefficient of the QP's pyramid: 0.6 */
  double fz_max;                    /* normal force limit per sole point, N: 600 */
  double t_lift;                    /* unloading time of the lifting foot, s: 0.02 */
  double retarget_until;            /* step phase after which the landing target is frozen: 0.8 */
  double max_sw_acc;                /* swing-foot acceleration demand limit, m/s^2: 60 */
  double td_dz, td_vz;              /* touchdown without contact sensing, late in the step: the sole within
                                       td_dz m of the landing height, rising slower than td_vz m/s: 0.005, 0.05 */
  double land_load0;                /* landing foot's initial share of the normal-force limit: 1 */
  double kd_damp;                   /* joint damping of the fallback and of DAMP / STOP, N m s/rad: 5 */
  double fallback_decay;            /* the fallback's fade of the last QP torque, per nominal tick: 0.98 */
  double max_dt;                    /* elapsed time per tick is clamped to this, s: 0.05 */
  double max_utime_jump;            /* a state further ahead of the last one is rejected, s: 1 */
  double ground_deadband;           /* the base height is held above the ground under the stance feet, taken
                                       as z = 0 until a stance foot (at reset or touchdown) is more than
                                       this far from it, then that foot's height, m: 0.02 */
} gait_gains;

typedef struct {
  const char *model_path;    /* MJCF; NULL: gait_default_model_path() */
  gait_planner_kind planner;
  int latent_n;              /* 2, 4 or 8 (latent planner) */
  const char *policy;        /* latent planner: the policy by registry name (gait_net_find_name: any policy
                                compiled in, with its own latent size and input layout); NULL: policy_nN,
                                the paper's layout */
  int allow_untrained;       /* walk on weights marked untrained */
  double tick_dt;            /* controller period, s (0.001) */
  double planner_dt;         /* planner period, s (0.02) */
  double step_duration;      /* s */
  double step_width;         /* lateral foot spacing, m */
  double swing_apex;         /* swing-foot lift, m */
  double height;             /* default base height above the ground, m (1.0) */
  double min_step_y;         /* m (0.12): whatever the planner asks, the swing foot lands at least this
                                far to its own side of the stance foot (heading frame), so the legs
                                never cross: the model has no self-collision, a real Digit would trip.
                                |min_step_y| <= 1; negative lets the feet cross by that much */
  double retarget_accel;     /* m/s^2 (20): a retarget during the swing moves the landing point by at
                                most what adds this peak acceleration to the minimum-jerk trajectory
                                over the swing's remaining time r (5.77 d / r^2 for a move d). A target
                                that jumps late in the swing (a policy's exploration noise) otherwise
                                asks the leg for tens of m/s^2, and the QP for several times its usual
                                iterations. 0: no limit; at most 1000 */
  double speed_trim_rate;    /* latent planner, 1/s (0.5): an integral on the walked speed's error raises
                                the command's forward speed (heading-frame v_x) that the policy and the
                                base task see, so a policy that walks a command a little fast or slow,
                                or under a steady push or on a slope, still walks it: the integral ALIP
                                keeps in its velocity offsets, outside the policy. Each planner step adds
                                rate x dt x (mean command - vbar) over the last step, the error clipped
                                to speed_trim_err_max; it learns only once the command has held for
                                speed_trim_settle (a ramp's lag is no steady error) and at heights
                                inside the policy's envelope, and is bounded by speed_trim_max and by
                                the envelope's v_x (no wind-up against either). The policy
                                answers a trim about 2-3 times over, hence half ALIP's rate. Forward
                                only: the policies answer a lateral command weakly, and a lateral trim
                                wound up into falls. Zero while standing. 0: off, the paper's policy
                                alone. [0, 10] */
  double speed_trim_max;     /* m/s (0.4, ALIP's integral_max), [0, 1] */
  double speed_trim_err_max; /* m/s (0.1, ALIP's integral_err_max): a push winds the trim up at most this
                                fast times the rate, (0, 1] */
  double speed_trim_settle;  /* s (2): the trim learns only once the command (v_x, v_y, height) has held
                                within GAIT_SPEED_TRIM_STEADY for this long. The policy is still closing the gap for
                                about 2 s after a ramp ends; a trim wound up in that time raises the
                                command it is about to reach, and the N = 2 overshot a 1.0 m/s hold to
                                1.24. [0, 30] */
  int qp_max_iter;           /* OSQP iterations a tick may spend (200), the lean solve and a full re-solve
                                together: what bounds a tick's worst case (`gaitctl bench lcm` measures
                                it); a tick that runs out is a QP failure (GAIT_E_QP, the fallback).
                                10..10000 */
  gait_gains gains;          /* the task-space controller's gains (above) */
} gait_config;

GAIT_API void gait_config_default(gait_config *cfg);

typedef struct {
  int64_t utime;             /* microseconds, monotonic */
  double qpos[GAIT_NQ];
  double qvel[GAIT_NV];
  int contact_valid;         /* contact[] below is measured */
  int contact[2];            /* foot touching the ground, GAIT_LEFT / GAIT_RIGHT */
} gait_state;

typedef enum { GAIT_MODE_STAND = 0, GAIT_MODE_WALK = 1, GAIT_MODE_DAMP = 2, GAIT_MODE_STOP = 3 } gait_mode;

/* |gait_command.wz| allowed, rad/s: a turn of 0.4 rad per step at the 0.4 s default step, as far as
 * the hip yaw joints go comfortably. */
#define GAIT_YAW_RATE_MAX 1.0

/* The band (m/s on the command's v_x and v_y in its own frame, m on its height) within which a command counts
 * as held for gait_config.speed_trim_settle. */
#define GAIT_SPEED_TRIM_STEADY 0.02

typedef struct {
  gait_mode mode;
  double vx, vy;             /* desired base velocity, m/s, in the command frame: the world axes turned by
                              * the integral of wz since gait_reset (the world frame while wz stays 0) */
  double height;             /* base height above the ground under the stance feet, m (<= 0: the
                              * config's default; gait_gains.ground_deadband) */
  double wz;                 /* commanded yaw rate, rad/s, |wz| <= GAIT_YAW_RATE_MAX (else GAIT_E_INVAL;
                              * not finite: GAIT_E_NONFINITE). While walking it turns the command frame
                              * and the held heading (torso and swing-foot yaw) at this rate; standing
                              * ignores it */
} gait_command;

typedef struct {
  double tau[GAIT_NU];       /* motor torques at the joint, N m, Digit's motor order */
  /* optional motor-side PD: tau_total = tau + kp (q_target - q) + kd (qd_target - qd); zeros when unused */
  double q_target[GAIT_NU], qd_target[GAIT_NU], kp[GAIT_NU], kd[GAIT_NU];
  int planner_ran;           /* the 50 Hz planner stepped on this tick */
  double action[4];          /* current planner action (p_sw^x, p_sw^y, v_x, v_y) */
  int stance;                /* GAIT_LEFT or GAIT_RIGHT */
  double phase;              /* 0..1 within the current step */
  double vbar[2];            /* measured average base velocity, m/s */
  int qp_iter;               /* QP iterations this tick (0: no QP) */
  int fallback;              /* 1: this tick used the safe fallback command */
  long fallbacks;            /* fallback ticks since reset */
  long target_clamps;        /* landing targets that cfg.min_step_y moved, since reset (one per step
                              * start or retarget that moved it) */
  long retarget_limits;      /* retargets that cfg.retarget_accel shortened, since reset */
  long cmd_clamps;           /* planner steps whose command lay outside the latent policy's envelope and
                              * was clamped to it (gait_latent_clamp), since reset */
  double feet_dy;            /* lateral distance of the left sole centre from the right one in the
                              * heading frame, m, this tick's state: negative when the legs cross */
  double heading;            /* the heading the torso is held to, rad in (-pi, pi]: the base yaw when the
                              * walk started plus the integral of the commanded wz since */
  double qp_us;              /* wall time of this tick's QP solve, us (CLOCK_MONOTONIC; 0: no QP) */
  double speed_trim;         /* the speed trim in force (cfg.speed_trim_rate), m/s: what the command's
                              * heading-frame v_x was raised by for the policy and the base task; 0 while
                              * standing and with the ALIP planner */
  double dt;                 /* elapsed time this tick advanced the gait by, s: from the states' utime,
                              * clamped to 50 ms; cfg.tick_dt on the first tick after gait_reset */
} gait_output;

/* Parses cfg->model_path (NULL: gait_default_model_path()) once and checks the configuration, the model
 * and the networks; cfg NULL: gait_config_default. err (may be NULL) receives a one-line reason on
 * failure: GAIT_E_INVAL (configuration), GAIT_E_MODEL, GAIT_E_UNTRAINED, GAIT_E_NOMEM. */
GAIT_API int gait_model_load(const gait_config *cfg, gait_model **out, char *err, int errlen);
/* The same from a model already parsed (gait_mjcf_load, or another gait_model's), copied: a process that
 * needs the file several times parses it once. cfg->model_path is then only recorded. */
GAIT_API int gait_model_load_mj(const gait_config *cfg, const struct mjModel_ *mj, gait_model **out, char *err,
                                int errlen);
GAIT_API void gait_model_free(gait_model *m);
GAIT_API const gait_config *gait_model_config(const gait_model *m);
/* The controller's own MuJoCo model (read-only), e.g. to make a simulated plant from it unparsed. */
GAIT_API const struct mjModel_ *gait_model_mjmodel(const gait_model *m);
/* A number no other gait_model of this process has had (from 1). */
GAIT_API unsigned long gait_model_serial(const gait_model *m);
/* 1 when mj is the controller's model or an identical copy (every size, option and array), else 0.
 * Compares the whole model: call it once, at set-up. */
GAIT_API int gait_model_matches(const gait_model *m, const struct mjModel_ *mj);

/* What the model says a robot's motors and joints may do. */
typedef struct {
  double tau_max[GAIT_NU];      /* motor torque limit at the joint, N m: |gear| max|ctrlrange| (every motor
                                   must be ctrllimited) */
  int joint_limited[GAIT_NJ];   /* the joint has a range */
  double joint_lo[GAIT_NJ], joint_hi[GAIT_NJ];  /* rad */
  char joint_name[GAIT_NJ][40]; /* MJCF joint names */
} gait_limits;
GAIT_API int gait_model_limits(const gait_model *m, gait_limits *lim);

GAIT_API int gait_data_make(const gait_model *m, gait_data **out);
GAIT_API void gait_data_free(gait_data *d);

/* Start from a state (must be called before the first tick). */
GAIT_API int gait_reset(const gait_model *m, gait_data *d, const gait_state *s);
/* One controller tick. Returns
 *   GAIT_OK           out holds the QP's torques;
 *   GAIT_E_QP         the QP failed on this tick: out holds the fallback's torques (the last QP torques
 *                     fading, plus joint damping gains.kd_damp), which are safe to apply; out->fallback
 *                     is 1 and out->fallbacks counts such ticks; the next tick tries the QP again;
 *   GAIT_E_REJECTED   the state's utime is older than the last tick's, or more than
 *                     gains.max_utime_jump after it: nothing changed, out is not written;
 *   GAIT_E_NONFINITE  a state or command value is NaN or infinite; GAIT_E_INVAL a NULL argument, an
 *                     unknown mode or |cmd->wz| > GAIT_YAW_RATE_MAX; GAIT_E_STATE no gait_reset yet; a planner's or hook's own status.
 * The gait clock (step phase, swing trajectory, planner schedule, filters) runs on s->utime; a repeated
 * utime advances nothing. Never allocates; safe in a real-time thread. */
GAIT_API int gait_tick(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
              gait_output *out);
/* gait_tick with the robot-model terms read from `staged`, MuJoCo data of a model identical to the
 * controller's (gait_model_matches) whose position and velocity stages (mj_step1) have run at s, instead
 * of the controller's own pass over the same stages: a simulator saves that pass. The output is
 * bit-identical to gait_tick's (tests/c/test_env.c). */
/* 1 when a gait_tick status leaves torques in out that may be applied: GAIT_OK, or GAIT_E_QP (the
 * fallback's); 0 for every other status. */
static inline int gait_tick_has_torque(int status) {
  return status == GAIT_OK || status == GAIT_E_QP;
}
struct mjData_;
GAIT_API int gait_tick_staged(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
                              gait_output *out, struct mjData_ *staged);

/* The model's standing pose (keyframe "stand" of the MJCF). */
GAIT_API int gait_stand_pose(const gait_model *m, double qpos[GAIT_NQ]);

/* External planner hook (the training environment, gait/env.h): when fn is set, every planner step
 * of gait_tick calls fn(user, in, a) instead of the configured planner (in: the planner input,
 * a: receives the action); a non-zero return ends the tick with that status. NULL restores the
 * configured planner. */
typedef int (*gait_planner_fn)(void *user, const gait_planner_input *in, double a[4]);
GAIT_API int gait_set_planner_hook(gait_data *d, gait_planner_fn fn, void *user);

#ifdef __cplusplus
}
#endif
#endif
