/* The robot-side controller loop of `gaitctl lcm`, without the transport: message handlers that
 * decode, check, tick and encode into buffers owned by the loop, then hand the bytes to a publish
 * callback (lcm_publish in gaitctl, a recorder in the tests). Everything is allocated by the caller
 * or at init; the handlers never allocate. Times are monotonic seconds (gait_clock_s()). */
#ifndef GAITCTL_LCM_LOOP_H
#define GAITCTL_LCM_LOOP_H
#include <stdint.h>
#include "gait/gait.h"
#include "libgait_command_t.h"
#include "libgait_motor_command_t.h"
#include "libgait_state_t.h"
#include "libgait_status_t.h"

#define LCM_LOOP_NFAULT 16
#define LCM_LOOP_NLATE 16     /* lateness histogram: 1 ms bins, the last one open */
#define LCM_LOOP_DEFAULT_URL "udpm://239.255.76.67:7667?ttl=0"

/* What the MJCF says about the state a robot may report, and the damping gains. */
typedef struct {
  int limited[GAIT_NJ];
  double lo[GAIT_NJ], hi[GAIT_NJ];  /* joint ranges, rad (or m) */
  char name[GAIT_NJ][40];
  double tau_max[GAIT_NU];          /* joint-side torque limit of each motor */
  double kd_damp[GAIT_NU];          /* motor-side damping gain, N m s / rad */
} lcm_limits;

/* Joint ranges and motor limits from the controller's loaded model. */
int lcm_limits_from_model(const gait_model *gm, lcm_limits *lim);
/* Motor limits only (no joint ranges), from a loaded MuJoCo model: the simulated robot's. */
struct mjModel_;
int lcm_limits_from_mj(const struct mjModel_ *mj, lcm_limits *lim, char *err, int errlen);

typedef int (*lcm_loop_publish_fn)(void *user, const char *channel, const void *buf, int len);

typedef struct {
  const char *motor_channel, *status_channel;
  double hold_s;           /* a state later than this after the last accepted one: damping (latched).
                            * Shorter gaps are ticked normally: the robot holds its last command
                            * for its own timeout meanwhile */
  double status_period_s;
  double damp_period_s;    /* while damping, a damping command at least this often */
  double deadline_s;       /* an answer later than this after its state arrived is a deadline miss */
  int max_rejects;         /* this many rejected states in a row: fault, damping (latched) */
  int max_qp_fails;        /* this many ticks in a row on the QP's fallback: fault, damping (latched) */
  double quat_tol;         /* | |q| - 1 | allowed */
  double range_margin;     /* rad beyond the model's joint range */
  double max_utime_jump_s; /* a state further ahead of the last one is rejected (poisoned clock) */
  double max_base_vel;     /* m/s, |base linear velocity| */
  double max_rate;         /* rad/s, each base angular rate */
  double max_joint_vel;    /* rad/s (m/s), each joint rate */
  double max_xy, max_z;    /* m, |base x|, |base y|; |base z| */
  double jump_slack;       /* m or rad: consecutive states may differ by the rate bounds times the
                            * time between them, plus this */
  gait_command start;      /* what runs before any command message (checked like a command_t) */
} lcm_loop_opts;

void lcm_loop_opts_default(lcm_loop_opts *o);

typedef struct {
  const gait_model *gm;
  gait_data *gd;
  const lcm_limits *lim;
  lcm_loop_opts o;
  lcm_loop_publish_fn publish;
  void *user;
  gait_planner_kind planner;
  int latent_n;

  gait_command cmd;
  int have_state;          /* a state was accepted since start or since the last timeout */
  int need_reset;          /* gait_reset on the next accepted state */
  int damping;             /* safety damping latched */
  int damping_reason;      /* fault kind, -1 when not damping */
  int64_t last_utime;
  int64_t min_step_us;     /* smallest utime step seen: the robot's period */
  double last_state_time, next_status_time, next_damp_time;
  int damp_sent;           /* a damping command went out since next_damp_time was set */

  /* counters (status_t) */
  int64_t fault_count[LCM_LOOP_NFAULT];
  int32_t faults_seen, faults_now;
  int64_t states_received, states_accepted, states_skipped, states_missing, commands_received, motor_sent;
  int64_t damping_sent, qp_fallbacks, deadline_misses, late_hist[LCM_LOOP_NLATE];
  int64_t udp_drops;       /* set by the transport (-1: not known) */
  int defer;               /* on_state only checks and keeps the newest; lcm_loop_flush ticks it */
  int pending;             /* an accepted state waits for its tick */
  double t_in;             /* when it arrived (the transport's receive time) */
  int32_t consecutive_rejects, consecutive_fallbacks;
  char last_fault[192];
  double tick_us_last, tick_sum_us, tick_max_us, tick_worst_us, handle_max_us, late_max_us;
  long tick_n;
  int qp_iter, qp_iter_max;

  /* buffers, owned here so the handlers never allocate */
  gait_state st;
  gait_output out;
  libgait_state_t in, prev;
  libgait_command_t cin;
  libgait_motor_command_t mc;
  libgait_status_t status;
  char fault_names[200], reason_buf[40];
  uint8_t tx[4096];
} lcm_loop;

/* Names of the fault kinds, libgait.status_t FAULT_* order. */
const char *lcm_loop_fault_name(int kind);

int lcm_loop_init(lcm_loop *L, const gait_model *gm, gait_data *gd, const lcm_limits *lim,
                  const lcm_loop_opts *o, lcm_loop_publish_fn publish, void *user);
/* A state_t arrived at t_arrival (<= now; the transport's receive time, or now): checked, ticked,
 * answered on the motor channel (or rejected and counted). */
void lcm_loop_on_state(lcm_loop *L, const void *buf, int len, double now, double t_arrival);
/* With defer set: tick the newest accepted state, if any, and answer it. Call it once the
 * messages waiting have been drained, so a controller that fell behind answers the freshest
 * state instead of working through a backlog (the older ones count as skipped). */
void lcm_loop_flush(lcm_loop *L, double now);
/* A command_t arrived. */
void lcm_loop_on_command(lcm_loop *L, const void *buf, int len, double now);
/* Timeouts and the steady status; call after each wake-up. */
void lcm_loop_poll(lcm_loop *L, double now);
/* When the next poll is due (monotonic s). */
double lcm_loop_next_deadline(const lcm_loop *L);
/* Exit path (signal): publish a damping command and a final status. */
void lcm_loop_shutdown(lcm_loop *L, double now, int fault_kind);
/* Checks one decoded state against the limits; returns the fault kind or -1, detail in why.
 * prev: the last accepted state (the jump check), or NULL. */
int lcm_loop_check_state(const lcm_limits *lim, const lcm_loop_opts *o, const libgait_state_t *s,
                         const libgait_state_t *prev, char *why, int whylen);
/* The one check of an operator command, for command_t messages and the --start options alike:
 * 0 when valid, else -1 with the reason in why. */
int lcm_loop_check_command(int mode, double vx, double vy, double height, double wz, char *why, int whylen);

/* state_t <-> gait_state */
void lcm_state_to_gait(const libgait_state_t *in, gait_state *s);
void lcm_state_from_gait(const gait_state *s, libgait_state_t *out);
#endif
