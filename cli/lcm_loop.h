/* The robot-side controller loop of `gaitctl lcm`, without the transport: message handlers that
 * decode, check, tick and encode into buffers owned by the loop, then hand the bytes to a publish
 * callback (lcm_publish in gaitctl, a recorder in the tests). Everything is allocated by the caller
 * or at init; the handlers never allocate. Times are monotonic seconds (cli_now()). */
#ifndef GAITCTL_LCM_LOOP_H
#define GAITCTL_LCM_LOOP_H
#include <stdint.h>
#include "gait/gait.h"
#include "libgait_command_t.h"
#include "libgait_motor_command_t.h"
#include "libgait_state_t.h"
#include "libgait_status_t.h"

#define LCM_LOOP_NFAULT 10
#define LCM_LOOP_DEFAULT_URL "udpm://239.255.76.67:7667?ttl=0"

/* What the MJCF says about the state a robot may report, and the damping gains. */
typedef struct {
  int limited[GAIT_NJ];
  double lo[GAIT_NJ], hi[GAIT_NJ];  /* joint ranges, rad (or m) */
  char name[GAIT_NJ][40];
  double tau_max[GAIT_NU];          /* joint-side torque limit of each motor */
  double kd_damp[GAIT_NU];          /* motor-side damping gain, N m s / rad */
} lcm_limits;

/* Reads joint ranges and motor limits from the model (mj_loadXML, at init). */
int lcm_limits_load(const char *model_path, lcm_limits *lim, char *err, int errlen);

typedef int (*lcm_loop_publish_fn)(void *user, const char *channel, const void *buf, int len);

typedef struct {
  const char *motor_channel, *status_channel;
  double timeout_s;        /* no accepted state for this long: damping (latched) */
  double status_period_s;
  int max_rejects;         /* this many rejected states in a row: fault, damping (latched) */
  double quat_tol;         /* | |q| - 1 | allowed */
  double range_margin;     /* rad beyond the model's joint range */
  double max_utime_jump_s; /* a state further ahead of the last one is rejected (poisoned clock) */
  gait_command start;      /* what runs before any command message */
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
  int silent_damp_sent;    /* damping commands sent since the last state arrived */
  int64_t last_utime;
  double last_state_time, next_status_time, last_damp_pub;

  /* counters (status_t) */
  int64_t fault_count[LCM_LOOP_NFAULT];
  int32_t faults_seen, faults_now;
  int64_t states_received, states_accepted, states_skipped, commands_received, motor_sent;
  int defer;               /* on_state only checks and keeps the newest; lcm_loop_flush ticks it */
  int pending;             /* an accepted state waits for its tick */
  double t_in;             /* when it came in (handler time) */
  int32_t consecutive_rejects;
  char last_fault[160];
  double tick_us_last, tick_sum_us, tick_max_us, handle_max_us;
  long tick_n;
  int qp_iter;

  /* buffers, owned here so the handlers never allocate */
  gait_state st;
  gait_output out;
  libgait_state_t in;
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
/* A state_t arrived: checked, ticked, answered on the motor channel (or rejected and counted). */
void lcm_loop_on_state(lcm_loop *L, const void *buf, int len, double now);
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
/* Checks one decoded state against the limits; returns the fault kind or -1, detail in why. */
int lcm_loop_check_state(const lcm_limits *lim, const lcm_loop_opts *o, const libgait_state_t *s,
                         char *why, int whylen);

/* state_t <-> gait_state */
void lcm_state_to_gait(const libgait_state_t *in, gait_state *s);
void lcm_state_from_gait(const gait_state *s, libgait_state_t *out);
#endif
