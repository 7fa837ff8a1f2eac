/* The walking controller: gait timing, the 50 Hz planner step, task targets, and the task-space
 * QP (tsc.cpp) on the robot model terms (robot.cpp) at 1 kHz. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <mujoco/mujoco.h>
#include "gait/clock.h"
#include "gait/controller.h"
#include "gait/features.h"
#include "gait/latent.h"
#include "gait/minjerk.h"
#include "gait/planner.h"
#include "robot.h"
#include "tsc.h"

#define VBAR_HIST 128

struct gait_model {
  gait_config cfg;
  char model_path[1024];
  unsigned long serial;             /* unique in the process (gait_model_serial) */
  mjModel *mj;
  double stand_qpos[GAIT_NQ];
  int motor_qpos[GAIT_NU], motor_qvel[GAIT_NU];
  double tau_max[GAIT_NU];
  gait_alip_params alip;
  gait_latent latent;               /* encoder + policy (planner kind latent) */
  int planner_every;                /* ticks per planner step at the nominal tick_dt */
  int64_t tick_us, planner_us;      /* tick_dt and planner_dt, microseconds */
  int64_t max_dt_us, max_jump_us;
};

struct gait_data {
  int reset_done;
  long fallbacks;
  long target_clamps;               /* landing targets moved by cfg.min_step_y since reset */
  long retarget_limits;             /* retargets shortened by cfg.retarget_accel since reset */
  long cmd_clamps;                  /* planner steps with a clamped command (gait_latent_clamp) since reset */
  int cmd_clamped;                  /* this tick's command was clamped */
  long ticks;
  gait_robot *robot;
  gait_tsc *tsc;
  gait_robot_terms terms;
  gait_tsc_tasks tasks;
  gait_tsc_result res;
  /* gait state */
  int walking;
  int stance;
  double step_t;
  gait_swing swing;
  double action[4], a_prev[4];
  int64_t planner_us;               /* time since the last planner step, us */
  int clock_started;                /* last_utime holds the previous tick's state time */
  int64_t last_utime;
  double yaw_des;                   /* the heading the torso is held to, rad (wrapped) */
  double turn;                      /* the command frame's yaw from the world axes: the integral of the
                                       commanded wz while walking since gait_reset, rad (wrapped) */
  double ground_z;                  /* the ground's height under the robot, from its stance feet */
  double stand_xy[2];
  double hist[VBAR_HIST][2];
  double hist_cmd[VBAR_HIST][2];    /* the command before the trim at each sample, world frame */
  int64_t hist_ut[VBAR_HIST];       /* state utime of each sample */
  int hist_n, hist_i;
  double vbar[2];
  double cmd_w[2], cmd_f[3];        /* this tick's command before the trim: world v; vx, vy, height */
  double trim;                      /* the speed trim, heading-frame v_x (cfg.speed_trim_rate) */
  int trim_held;                    /* the envelope held the trimmed command's v_x */
  int trim_on;                      /* the trim applies: latent planner, no hook, rate > 0 */
  double trim_ref[3];               /* the command (vx, vy, height) the settle time counts from */
  int64_t trim_ref_ut;              /* state utime when the command last left trim_ref; -1: none yet */
  double tau_last[GAIT_NU];
  gait_planner_input pin;
  gait_planner_fn plan_fn;          /* external planner (gait_set_planner_hook), NULL: none */
  const gait_state *s_now;          /* the state of the tick in progress (features) */
  void *plan_user;
};

static void default_gains(gait_gains *g) {
  g->kp_z = 100; g->kd_z = 20; g->w_z = 10;
  g->kp_xy = 30; g->kd_xy = 10; g->w_xy = 2;
  g->kv_xy = 4; g->w_vxy = 2;
  g->kp_rot = 150; g->kd_rot = 25; g->w_rot = 10;
  g->kp_sw = 400; g->kd_sw = 40; g->w_sw = 10;
  g->kp_swr = 200; g->kd_swr = 30; g->w_swr = 3;
  g->kp_arm = 100; g->kd_arm = 20; g->w_arm = 1;
  g->kp_post = 50; g->kd_post = 10; g->w_post = 0.02;
  g->w_force = 1e-3;
  g->mu = 0.6;
  g->fz_max = 600;
  g->t_lift = 0.02;
  g->retarget_until = 0.8;
  g->max_sw_acc = 60;
  g->td_dz = 0.005; g->td_vz = 0.05;
  g->land_load0 = 1.0;  /* < 1 ramps the landing foot's load too; measured: no fewer QP iterations */
  g->kd_damp = 5;
  g->fallback_decay = 0.98;
  g->max_dt = 0.05;          /* beyond this the robot went uncontrolled anyway; don't jump the gait ahead */
  g->max_utime_jump = 1.0;   /* as the LCM layer's default max_utime_jump_s */
  g->ground_deadband = 0.02;
}

void gait_config_default(gait_config *c) {
  if (!c) return;
  memset(c, 0, sizeof *c);
  c->model_path = NULL;
  c->planner = GAIT_PLANNER_LATENT;
  c->latent_n = 2;
  c->tick_dt = 0.001;
  c->planner_dt = 0.02;
  c->step_duration = 0.4;
  c->step_width = 0.27;
  c->swing_apex = 0.10;
  c->height = 1.0;
  c->min_step_y = 0.12;  /* as ALIP's own min_step_y; sole width 0.08 m */
  c->retarget_accel = 20;
  c->speed_trim_rate = 0.5;
  c->speed_trim_max = 0.4;
  c->speed_trim_err_max = 0.1;
  c->speed_trim_settle = 2.0;
  c->qp_max_iter = 200;  /* the generated solver's max_iter: a full re-solve now shares it */
  default_gains(&c->gains);
}

static void set_err(char *err, int n, const char *msg, const char *arg) {
  if (err && n > 0) snprintf(err, (size_t)n, "%s%s%s", msg, arg ? ": " : "", arg ? arg : "");
}

/* The 50 Hz planner: an external hook (the training environment) if set, else the configured kind. */
static int run_planner(const gait_model *m, gait_data *d, const gait_planner_input *in, double a[4]) {
  if (d->plan_fn) return d->plan_fn(d->plan_user, in, a);
  if (m->cfg.planner == GAIT_PLANNER_LATENT) return gait_latent_plan(&m->latent, in, a);
  return gait_alip_plan(&m->alip, in, a);
}

int gait_set_planner_hook(gait_data *d, gait_planner_fn fn, void *user) {
  if (!d) return GAIT_E_INVAL;
  d->plan_fn = fn;
  d->plan_user = fn ? user : NULL;
  return GAIT_OK;
}

/* Every configuration value is checked here, once: the tick relies on them. */
static int check_config(const gait_config *c, char *err, int errlen) {
  const char *bad = NULL;
  if (!(c->tick_dt > 0) || !(c->tick_dt <= 0.1)) bad = "tick_dt (0, 0.1] s";
  else if (!(c->planner_dt >= c->tick_dt) || !(c->planner_dt <= 1)) bad = "planner_dt [tick_dt, 1] s";
  else if (!(c->step_duration >= 0.1) || !(c->step_duration <= 2.0)) bad = "step_duration [0.1, 2] s";
  else if (!(c->height > 0.5) || !(c->height < 1.3)) bad = "height (0.5, 1.3) m";
  else if (!(c->swing_apex >= 0) || !(c->swing_apex <= 0.5)) bad = "swing_apex [0, 0.5] m";
  else if (!(c->step_width >= 0) || !(c->step_width <= 1)) bad = "step_width [0, 1] m";
  else if (!(fabs(c->min_step_y) <= 1)) bad = "min_step_y [-1, 1] m";
  else if (!(c->retarget_accel >= 0) || !(c->retarget_accel <= 1000)) bad = "retarget_accel [0, 1000] m/s^2";
  else if (!(c->speed_trim_rate >= 0) || !(c->speed_trim_rate <= 10)) bad = "speed_trim_rate [0, 10] 1/s";
  else if (!(c->speed_trim_max >= 0) || !(c->speed_trim_max <= 1)) bad = "speed_trim_max [0, 1] m/s";
  else if (!(c->speed_trim_err_max > 0) || !(c->speed_trim_err_max <= 1)) bad = "speed_trim_err_max (0, 1] m/s";
  else if (!(c->speed_trim_settle >= 0) || !(c->speed_trim_settle <= 30)) bad = "speed_trim_settle [0, 30] s";
  else if (c->planner != GAIT_PLANNER_ALIP && c->planner != GAIT_PLANNER_LATENT) bad = "planner";
  else if (c->qp_max_iter < 10 || c->qp_max_iter > 10000) bad = "qp_max_iter [10, 10000]";
  if (!bad) {
    /* gains: every one finite and >= 0; the few with tighter ranges after */
    const double *g = (const double *)&c->gains;
    for (size_t k = 0; k < sizeof c->gains / sizeof(double); k++)
      if (!(g[k] >= 0) || !(g[k] < 1e9)) bad = "gains: every gain finite and >= 0";
    const gait_gains *q = &c->gains;
    if (!bad && (!(q->mu > 0) || !(q->fz_max > 0))) bad = "gains.mu and gains.fz_max > 0";
    if (!bad && !(q->retarget_until <= 1)) bad = "gains.retarget_until [0, 1]";
    if (!bad && !(q->land_load0 <= 1)) bad = "gains.land_load0 [0, 1]";
    if (!bad && (!(q->fallback_decay <= 1))) bad = "gains.fallback_decay [0, 1]";
    if (!bad && (!(q->max_dt >= c->tick_dt) || !(q->max_utime_jump >= q->max_dt))) bad = "gains.max_dt >= tick_dt, gains.max_utime_jump >= max_dt";
  }
  if (bad) { set_err(err, errlen, "bad controller configuration", bad); return GAIT_E_INVAL; }
  return GAIT_OK;
}

/* The model's constants that the tick reads: motor joints and limits, the stand pose, the planners. */
static int setup_model(gait_model *m, char *err, int errlen) {
  const mjModel *mj = m->mj;
  const gait_config *c = &m->cfg;
  int key = mj_name2id(mj, mjOBJ_KEY, "stand");
  if (key < 0) { set_err(err, errlen, "model has no keyframe", "stand"); return GAIT_E_MODEL; }
  memcpy(m->stand_qpos, mj->key_qpos + key * mj->nq, sizeof m->stand_qpos);
  /* the robot-model checks (sites, tree, motors and their limits, equalities) run once here */
  gait_robot *probe = NULL;
  int rc = gait_robot_make(mj, &probe, err, errlen);
  if (!rc)
    for (int i = 0; i < GAIT_NU; i++) {
      int jnt = mj->actuator_trnid[2 * i];
      m->motor_qpos[i] = mj->jnt_qposadr[jnt];
      m->motor_qvel[i] = mj->jnt_dofadr[jnt];
      m->tau_max[i] = gait_robot_tau_max(probe, i);
    }
  gait_robot_free(probe);
  if (rc) return rc;
  if (c->planner == GAIT_PLANNER_LATENT &&
      (rc = c->policy ? gait_latent_init_policy(&m->latent, c->policy, c->allow_untrained, err, errlen)
                      : gait_latent_init(&m->latent, c->latent_n, c->allow_untrained, err, errlen)))
    return rc;
  gait_alip_params_default(&m->alip);
  m->alip.step_width = c->step_width;
  if ((rc = gait_alip_params_check(&m->alip))) { set_err(err, errlen, "bad ALIP planner parameters", NULL); return rc; }
  m->planner_every = (int)lround(c->planner_dt / c->tick_dt);
  if (m->planner_every < 1) m->planner_every = 1;
  m->tick_us = llround(c->tick_dt * 1e6);
  if (m->tick_us < 1) m->tick_us = 1;
  m->planner_us = llround(c->planner_dt * 1e6);
  if (m->planner_us < m->tick_us) m->planner_us = m->tick_us;
  m->max_dt_us = llround(c->gains.max_dt * 1e6);
  m->max_jump_us = llround(c->gains.max_utime_jump * 1e6);
  return GAIT_OK;
}

static unsigned long model_serial;

/* src: a model already parsed (copied, not parsed again), or NULL to parse cfg->model_path */
static int load(const gait_config *cfg, const mjModel *src, gait_model **out, char *err, int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  gait_model *m = calloc(1, sizeof *m);
  if (!m) return GAIT_E_NOMEM;
  if (cfg) m->cfg = *cfg; else gait_config_default(&m->cfg);
  int rc = check_config(&m->cfg, err, errlen);
  if (rc) { free(m); return rc; }
  const char *path = m->cfg.model_path ? m->cfg.model_path : gait_default_model_path();
  snprintf(m->model_path, sizeof m->model_path, "%s", src ? (m->cfg.model_path ? m->cfg.model_path : "") : path);
  m->cfg.model_path = m->model_path;
  if (src) {
    if (src->nq != GAIT_NQ || src->nv != GAIT_NV || src->nu != GAIT_NU) {
      set_err(err, errlen, "model has the wrong shape", "nq, nv, nu of gait/layout.h");
      free(m);
      return GAIT_E_MODEL;
    }
    m->mj = mj_copyModel(NULL, src);
    if (!m->mj) { free(m); return GAIT_E_NOMEM; }
  } else if ((rc = gait_mjcf_load(path, &m->mj, err, errlen))) {
    free(m);
    return rc;
  }
  if ((rc = setup_model(m, err, errlen))) { gait_model_free(m); return rc; }
  m->serial = __atomic_add_fetch(&model_serial, 1, __ATOMIC_RELAXED);
  *out = m;
  return GAIT_OK;
}

int gait_model_load(const gait_config *cfg, gait_model **out, char *err, int errlen) {
  return load(cfg, NULL, out, err, errlen);
}

int gait_model_load_mj(const gait_config *cfg, const struct mjModel_ *mj, gait_model **out, char *err, int errlen) {
  if (!mj) return GAIT_E_INVAL;
  return load(cfg, mj, out, err, errlen);
}

const struct mjModel_ *gait_model_mjmodel(const gait_model *m) { return m ? m->mj : NULL; }
unsigned long gait_model_serial(const gait_model *m) { return m ? m->serial : 0; }

int gait_model_limits(const gait_model *m, gait_limits *lim) {
  if (!m || !lim) return GAIT_E_INVAL;
  memset(lim, 0, sizeof *lim);
  const mjModel *mj = m->mj;
  for (int i = 0; i < GAIT_NU; i++) lim->tau_max[i] = m->tau_max[i];
  for (int j = 1; j < mj->njnt; j++) {
    if (mj->jnt_type[j] != mjJNT_HINGE && mj->jnt_type[j] != mjJNT_SLIDE) continue;
    int k = mj->jnt_qposadr[j] - 7;
    if (k < 0 || k >= GAIT_NJ) continue;
    const char *nm = mj_id2name(mj, mjOBJ_JOINT, j);
    snprintf(lim->joint_name[k], sizeof lim->joint_name[k], "%s", nm ? nm : "?");
    lim->joint_limited[k] = mj->jnt_limited[j] && mj->jnt_range[2 * j] < mj->jnt_range[2 * j + 1];
    lim->joint_lo[k] = mj->jnt_range[2 * j];
    lim->joint_hi[k] = mj->jnt_range[2 * j + 1];
  }
  return GAIT_OK;
}

int gait_model_matches(const gait_model *m, const struct mjModel_ *mj) {
  if (!m || !mj) return 0;
  gait_robot *probe = NULL;
  if (gait_robot_make(m->mj, &probe, NULL, 0)) return 0;
  const int same = gait_robot_same_model(probe, mj);
  gait_robot_free(probe);
  return same;
}

void gait_model_free(gait_model *m) {
  if (!m) return;
  if (m->mj) mj_deleteModel(m->mj);
  free(m);
}

const gait_config *gait_model_config(const gait_model *m) { return m ? &m->cfg : NULL; }

int gait_data_make(const gait_model *m, gait_data **out) {
  if (!m || !out) return GAIT_E_INVAL;
  *out = NULL;
  gait_data *d = calloc(1, sizeof *d);
  if (!d) return GAIT_E_NOMEM;
  int rc = gait_robot_make(m->mj, &d->robot, NULL, 0);
  if (!rc) rc = gait_tsc_make(d->robot, &d->tsc, NULL, 0);
  if (!rc) rc = gait_tsc_set_budget(d->tsc, m->cfg.qp_max_iter);
  if (rc) { gait_data_free(d); return rc; }
  *out = d;
  return GAIT_OK;
}

void gait_data_free(gait_data *d) {
  if (!d) return;
  gait_tsc_free(d->tsc);
  gait_robot_free(d->robot);
  free(d);
}

gait_tsc *gait_data_tsc(struct gait_data *d) { return d ? d->tsc : NULL; }

int gait_stand_pose(const gait_model *m, double qpos[GAIT_NQ]) {
  if (!m || !qpos) return GAIT_E_INVAL;
  memcpy(qpos, m->stand_qpos, sizeof m->stand_qpos);
  return GAIT_OK;
}

static int state_finite(const gait_state *s) {
  for (int i = 0; i < GAIT_NQ; i++) if (!isfinite(s->qpos[i])) return 0;
  for (int i = 0; i < GAIT_NV; i++) if (!isfinite(s->qvel[i])) return 0;
  return 1;
}

static double yaw_of_quat(const double q[4]) {
  return atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] * q[2] + q[3] * q[3]));
}

/* The ground the base height is held above: it stays where it is until a stance foot stands more than
 * gains.ground_deadband from it, then moves to that foot. So the target is exactly cfg.height (or the
 * command's) on a flat floor at z = 0, and follows slopes and steps a step at a time. */
static void update_ground(const gait_model *m, gait_data *d, double foot_z) {
  if (fabs(foot_z - d->ground_z) > m->cfg.gains.ground_deadband) d->ground_z = foot_z;
}

int gait_reset(const gait_model *m, gait_data *d, const gait_state *s) {
  if (!m || !d || !s) return GAIT_E_INVAL;
  if (!state_finite(s)) return GAIT_E_NONFINITE;
  double qn = 0;
  for (int k = 3; k < 7; k++) qn += s->qpos[k] * s->qpos[k];
  if (fabs(qn - 1) > 0.1) return GAIT_E_REJECTED;
  int rc = gait_robot_update(d->robot, s->qpos, s->qvel, &d->terms);
  if (rc) return rc;
  gait_tsc_cold_start(d->tsc);
  d->reset_done = 1;
  d->fallbacks = 0;
  d->target_clamps = 0;
  d->cmd_clamps = 0;
  d->retarget_limits = 0;
  d->ticks = 0;
  d->walking = 0;
  d->stance = GAIT_LEFT;
  d->step_t = 0;
  memset(d->action, 0, sizeof d->action);
  memset(d->a_prev, 0, sizeof d->a_prev);
  d->planner_us = 0;
  d->clock_started = 0;
  d->last_utime = 0;
  d->yaw_des = yaw_of_quat(s->qpos + 3);
  d->turn = 0;
  d->ground_z = 0;
  update_ground(m, d, 0.5 * (d->terms.foot_pos[0][2] + d->terms.foot_pos[1][2]));
  for (int k = 0; k < 2; k++) d->stand_xy[k] = 0.5 * (d->terms.foot_pos[0][k] + d->terms.foot_pos[1][k]);
  d->hist_n = 0;
  d->hist_i = 0;
  d->vbar[0] = d->vbar[1] = 0;
  d->trim = 0;
  d->trim_held = 0;
  d->trim_ref_ut = -1;
  memset(d->tau_last, 0, sizeof d->tau_last);
  memset(&d->pin, 0, sizeof d->pin);
  return GAIT_OK;
}

/* Rotation vector e (world) with R_des = exp(e) R for the rotation R of a frame (row-major). */
static void rot_error_world(double yaw_des, const double R[9], double e[3]) {
  double qd[4] = {cos(0.5 * yaw_des), 0, 0, sin(0.5 * yaw_des)}, qc[4], loc[3];
  mju_mat2Quat(qc, R);
  mju_subQuat(loc, qd, qc);          /* qc * exp(loc) = qd: loc in the frame's axes */
  mju_rotVecMat(e, loc, R);
}

static void heading_to_world(double yaw, const double a[2], double w[2]) {
  double c = cos(yaw), s = sin(yaw);
  w[0] = c * a[0] - s * a[1];
  w[1] = s * a[0] + c * a[1];
}

static double wrap_pi(double a) {
  if (a > mjPI || a <= -mjPI) a -= 2 * mjPI * floor((a + mjPI) / (2 * mjPI));
  return a <= -mjPI ? a + 2 * mjPI : a;
}

/* The commanded velocity in the world frame: (vx, vy) of the command frame, turned by d->turn. Taken
 * as given while the frame has not turned, so a command without wz is the world-frame one exactly. */
static void cmd_velocity(const gait_data *d, const gait_command *cmd, double v[2]) {
  if (d->turn == 0) {
    v[0] = cmd->vx;
    v[1] = cmd->vy;
  } else {
    const double a[2] = {cmd->vx, cmd->vy};
    heading_to_world(d->turn, a, v);
  }
}

static void fill_planner_input(const gait_model *m, gait_data *d, const gait_command *cmd, double height) {
  const gait_robot_terms *t = &d->terms;
  gait_planner_input *in = &d->pin;
  int sw = 1 - d->stance;
  in->t = d->step_t;
  in->T = m->cfg.step_duration;
  in->stance = d->stance;
  in->mass = t->mass;
  in->height = height;
  in->step_width = m->cfg.step_width;
  cmd_velocity(d, cmd, in->cmd_v);
  in->cmd_wz = cmd->mode == GAIT_MODE_WALK ? cmd->wz : 0.0;
  in->vbar[0] = d->vbar[0];
  in->vbar[1] = d->vbar[1];
  in->yaw = t->yaw;
  memcpy(in->base_pos, t->base_pos, sizeof in->base_pos);
  memcpy(in->base_vel, t->base_vel, sizeof in->base_vel);
  memcpy(in->com, t->com, sizeof in->com);
  memcpy(in->com_vel, t->com_vel, sizeof in->com_vel);
  memcpy(in->stance_foot, t->foot_pos[d->stance], sizeof in->stance_foot);
  memcpy(in->swing_foot, t->foot_pos[sw], sizeof in->swing_foot);
  gait_robot_L_about(t, in->stance_foot, in->L_stance);
  memcpy(in->L_com, t->L_com, sizeof in->L_com);
  memcpy(in->a_prev, d->action, sizeof in->a_prev);  /* the action in force until this step */
  /* x: the encoder features (gait/features.h) of this tick's state in the stance foot's frame */
  double fyaw = 0;
  if (!d->s_now || gait_yaw_from_xmat(t->foot_R[d->stance], &fyaw) ||
      gait_features(d->s_now->qpos, d->s_now->qvel, t->foot_pos[d->stance], fyaw, in->x))
    memset(in->x, 0, sizeof in->x);
}

/* Landing target (world) of the swing foot from the current action. At a retarget (rest: the swing's
 * remaining time, > 0; 0 at the step's start) the move from the current target is first shortened to
 * what adds at most cfg.retarget_accel of peak acceleration to the minimum-jerk trajectory: the
 * difference of two quintics that share their start and end at rest differs by d peaks at
 * (10 / sqrt 3) d / rest^2. Then the target is moved sideways where it lies less than cfg.min_step_y
 * to the swing foot's own side of the stance foot (heading frame): keeping the legs apart comes first. */
static void swing_target(const gait_model *m, gait_data *d, double rest, double target[3]) {
  double w[2];
  heading_to_world(d->terms.yaw, d->action, w);
  target[0] = d->terms.base_pos[0] + w[0];
  target[1] = d->terms.base_pos[1] + w[1];
  target[2] = d->terms.foot_pos[d->stance][2];
  if (rest > 0 && m->cfg.retarget_accel > 0) {
    const double *cur = d->swing.target;
    const double dx = target[0] - cur[0], dy = target[1] - cur[1], dn = hypot(dx, dy);
    const double dmax = m->cfg.retarget_accel * rest * rest / (10.0 / sqrt(3.0));
    if (dn > dmax) {
      target[0] = cur[0] + dx * (dmax / dn);
      target[1] = cur[1] + dy * (dmax / dn);
      d->retarget_limits++;
    }
  }
  const double *st = d->terms.foot_pos[d->stance];
  const double c = cos(d->terms.yaw), s = sin(d->terms.yaw);
  const double side = d->stance == GAIT_LEFT ? -1.0 : 1.0;  /* the swing foot's side: left is +y */
  const double lat = -s * (target[0] - st[0]) + c * (target[1] - st[1]);
  const double need = m->cfg.min_step_y - side * lat;
  if (need > 1e-9) {  /* (ALIP's own min_step_y puts targets at exactly the limit: not a clamp) */
    target[0] -= s * side * need;
    target[1] += c * side * need;
    d->target_clamps++;
  }
}

/* The speed trim's integral step (cfg.speed_trim_rate). vbar is the mean velocity since sample j, so it is
 * compared with the mean command over the same samples (for a turning command too: both are means of a
 * rotating vector), along the heading. The trim learns only a steady error: until the command's velocity
 * (in its own frame) and height have stayed within GAIT_SPEED_TRIM_STEADY (m/s, m) of one value over all of
 * vbar's samples and for cfg.speed_trim_settle, it holds, since the lag of a ramp is the policy's dynamics
 * and winding it up would overshoot the ramp's end. It also holds at a commanded height outside the
 * policy's envelope. The step is the time since the previous sample, at most two planner periods. */
static void update_trim(const gait_model *m, gait_data *d, int j, int back) {
  const int i = d->hist_i, p = (i - 1 + VBAR_HIST) % VBAR_HIST;
  int moved = d->trim_ref_ut < 0;
  for (int k = 0; k < 3; k++) moved |= fabs(d->cmd_f[k] - d->trim_ref[k]) > GAIT_SPEED_TRIM_STEADY;
  if (moved) {
    memcpy(d->trim_ref, d->cmd_f, sizeof d->trim_ref);
    d->trim_ref_ut = d->hist_ut[i];
  }
  if (d->trim_ref_ut > d->hist_ut[j] ||
      1e-6 * (double)(d->hist_ut[i] - d->trim_ref_ut) < m->cfg.speed_trim_settle - 1e-9)
    return;
  double mc[2] = {0, 0};
  for (int n = 1; n <= back; n++) {  /* the samples after j, up to i */
    const int q = (j + n) % VBAR_HIST;
    mc[0] += d->hist_cmd[q][0];
    mc[1] += d->hist_cmd[q][1];
  }
  /* at a height the policy was not trained at its answer to the command is unknown (it can run the other
   * way): the trim holds */
  const gait_cmd_envelope *env = m->latent.policy ? &m->latent.policy->envelope : NULL;
  const double z = d->cmd_f[2];
  if (env && env->known && (z < env->lo[GAIT_CMD_HEIGHT] - 1e-9 || z > env->hi[GAIT_CMD_HEIGHT] + 1e-9)) return;
  double h = 1e-6 * (double)(d->hist_ut[i] - d->hist_ut[p]);
  if (!(h > 0)) return;
  if (h > 2 * m->cfg.planner_dt) h = 2 * m->cfg.planner_dt;
  const double c = cos(d->terms.yaw), sn = sin(d->terms.yaw);
  const double e = c * (mc[0] / back - d->vbar[0]) + sn * (mc[1] / back - d->vbar[1]);  /* along the heading */
  const double emax = m->cfg.speed_trim_err_max, tmax = m->cfg.speed_trim_max;
  const double t = d->trim + m->cfg.speed_trim_rate * h * fmin(emax, fmax(-emax, e));
  if (d->trim_held && fabs(t) > fabs(d->trim)) return;  /* held by the envelope: only unwinding */
  d->trim = fmin(tmax, fmax(-tmax, t));
}

static int planner_step(const gait_model *m, gait_data *d, const gait_command *cmd, double height) {
  /* average velocity over the last step from base positions at the planner rate */
  int n_step = (int)lround(m->cfg.step_duration / m->cfg.planner_dt);
  if (n_step > VBAR_HIST - 1) n_step = VBAR_HIST - 1;
  d->hist[d->hist_i][0] = d->terms.base_pos[0];
  d->hist[d->hist_i][1] = d->terms.base_pos[1];
  memcpy(d->hist_cmd[d->hist_i], d->cmd_w, sizeof d->cmd_w);
  d->hist_ut[d->hist_i] = d->s_now ? d->s_now->utime : 0;
  if (d->hist_n < VBAR_HIST) d->hist_n++;
  int back = d->hist_n - 1 < n_step ? d->hist_n - 1 : n_step;
  if (back > 0) {
    int j = (d->hist_i - back + VBAR_HIST) % VBAR_HIST;
    /* over the states' own time span: samples are not evenly spaced (touchdowns, skipped states) */
    double span = 1e-6 * (double)(d->hist_ut[d->hist_i] - d->hist_ut[j]);
    if (span > 0) {
      for (int k = 0; k < 2; k++) d->vbar[k] = (d->hist[d->hist_i][k] - d->hist[j][k]) / span;
      if (d->trim_on) update_trim(m, d, j, back);
    }
  }
  d->hist_i = (d->hist_i + 1) % VBAR_HIST;
  fill_planner_input(m, d, cmd, height);
  double a[4];
  int rc = run_planner(m, d, &d->pin, a);
  if (rc) return rc;
  if (d->cmd_clamped) d->cmd_clamps++;
  for (int k = 0; k < 4; k++) if (!isfinite(a[k])) return GAIT_E_NONFINITE;
  memcpy(d->a_prev, d->action, sizeof d->a_prev);
  memcpy(d->action, a, sizeof d->action);
  return GAIT_OK;
}

static void start_step(const gait_model *m, gait_data *d, int stance) {
  d->stance = stance;
  update_ground(m, d, d->terms.foot_pos[stance][2]);
  d->step_t = 0;
  double target[3];
  swing_target(m, d, 0, target);
  gait_swing_start(&d->swing, m->cfg.step_duration, m->cfg.swing_apex, d->terms.foot_pos[1 - stance], target);
}

static void fallback_torque(const gait_model *m, gait_data *d, const gait_state *s, double dt,
                            double tau[GAIT_NU]) {
  /* the decay is per nominal tick: the same fade per second whatever the tick spacing */
  const double decay = pow(m->cfg.gains.fallback_decay, dt / m->cfg.tick_dt);
  for (int i = 0; i < GAIT_NU; i++) {
    d->tau_last[i] *= decay;
    double t = d->tau_last[i] - m->cfg.gains.kd_damp * s->qvel[m->motor_qvel[i]];
    tau[i] = fmin(m->tau_max[i], fmax(-m->tau_max[i], t));
  }
}

/* Task targets for this tick into d->tasks. */
static void build_tasks(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
                        double height, int contact[2], double fz_scale[2]) {
  const gait_gains *g = &m->cfg.gains;
  const gait_robot_terms *t = &d->terms;
  gait_tsc_tasks *k = &d->tasks;
  memset(k, 0, sizeof *k);
  k->mu = g->mu;
  k->w_force = g->w_force;
  for (int f = 0; f < 2; f++) {
    k->contact[f] = contact[f];
    k->fz_max[f] = g->fz_max * fz_scale[f];
  }
  /* base height and horizontal motion */
  k->base_acc[2] = g->kp_z * (d->ground_z + height - t->base_pos[2]) - g->kd_z * t->base_vel[2];
  k->w_base[2] = g->w_z;
  if (d->walking) {
    double off[2], v[2];
    heading_to_world(t->yaw, d->action + 2, off);
    cmd_velocity(d, cmd, v);
    k->base_acc[0] = g->kv_xy * (v[0] + off[0] - t->base_vel[0]);
    k->base_acc[1] = g->kv_xy * (v[1] + off[1] - t->base_vel[1]);
  } else {
    /* the CoM over the middle of the feet, through the base's acceleration */
    for (int a = 0; a < 2; a++)
      k->base_acc[a] = g->kp_xy * (d->stand_xy[a] - t->com[a]) - g->kd_xy * t->com_vel[a];
  }
  k->w_base[0] = k->w_base[1] = d->walking ? g->w_vxy : g->w_xy;
  /* torso upright with the held heading (base frame); while turning, the heading's rate is the
   * velocity the damping term tracks, so the torso follows it without a lag */
  const double wz = d->walking && cmd->mode == GAIT_MODE_WALK ? cmd->wz : 0.0;
  double ew[3], eb[3], wb[3] = {0, 0, 0};
  rot_error_world(d->yaw_des, t->base_R, ew);
  mju_rotVecMatT(eb, ew, t->base_R);
  if (wz != 0) {
    const double wzw[3] = {0, 0, wz};
    mju_rotVecMatT(wb, wzw, t->base_R);
  }
  for (int a = 0; a < 3; a++) {
    k->rot_acc[a] = g->kp_rot * eb[a] - g->kd_rot * (t->base_omega[a] - wb[a]);
    k->w_rot[a] = g->w_rot;
  }
  /* swing foot on its minimum-jerk trajectory, sole flat */
  for (int f = 0; f < 2; f++) {
    if (contact[f]) continue;
    double p[3], v[3], a[3];
    gait_swing_eval(&d->swing, d->step_t, p, v, a);
    double n2 = 0;
    for (int c = 0; c < 3; c++) {
      k->foot_acc[f][c] = a[c] + g->kp_sw * (p[c] - t->foot_pos[f][c]) + g->kd_sw * (v[c] - t->foot_vel[f][c]);
      k->w_foot[f][c] = g->w_sw;
      n2 += k->foot_acc[f][c] * k->foot_acc[f][c];
    }
    if (n2 > g->max_sw_acc * g->max_sw_acc)
      for (int c = 0; c < 3; c++) k->foot_acc[f][c] *= g->max_sw_acc / sqrt(n2);
    /* sole flat, its yaw at the held heading; while turning it swings from half a step's turn
     * behind the heading to half a step's turn ahead of it (minimum jerk), so over its stance the
     * torso turns from one side of the foot's yaw to the other */
    double fyaw = d->yaw_des, fwz = 0;
    if (wz != 0) {
      const double T = m->cfg.step_duration, ph = fmin(1.0, fmax(0.0, d->step_t / d->swing.T));
      const double sh = ph * ph * ph * (10 - 15 * ph + 6 * ph * ph), dsh = 30 * ph * ph * (1 - ph) * (1 - ph);
      fyaw += wz * T * (sh - 0.5);
      fwz = wz * (1 + dsh * T / d->swing.T);
    }
    rot_error_world(fyaw, t->foot_R[f], ew);
    for (int c = 0; c < 3; c++) {
      k->foot_acc[f][3 + c] = g->kp_swr * ew[c] - g->kd_swr * (t->foot_vel[f][3 + c] - (c == 2 ? fwz : 0.0));
      k->w_foot[f][3 + c] = g->w_swr;
    }
  }
  /* arms at the nominal pose; every joint lightly pulled to it */
  for (int j = 0; j < GAIT_NJ; j++) {
    int qi = GAIT_QPOS_J(j), vi = GAIT_QVEL_J(j);
    int arm = (j >= GAIT_J_L_SHOULDER_ROLL && j <= GAIT_J_L_ELBOW) || j >= GAIT_J_R_SHOULDER_ROLL;
    double kp = arm ? g->kp_arm : g->kp_post, kd = arm ? g->kd_arm : g->kd_post;
    k->qdd_des[vi] = kp * (m->stand_qpos[qi] - s->qpos[qi]) - kd * s->qvel[vi];
    k->w_q[vi] = arm ? g->w_arm : g->w_post;
  }
}

/* staged: MuJoCo data of the controller's model at state s with its position and velocity stages done
 * (gait_tick_staged), or NULL */
static int tick_impl(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
                     gait_output *out, mjData *staged) {
  if (!m || !d || !s || !cmd || !out) return GAIT_E_INVAL;
  if (!d->reset_done) return GAIT_E_STATE;
  if (!state_finite(s) || !isfinite(cmd->vx) || !isfinite(cmd->vy) || !isfinite(cmd->height) ||
      !isfinite(cmd->wz))
    return GAIT_E_NONFINITE;
  if (cmd->mode < GAIT_MODE_STAND || cmd->mode > GAIT_MODE_STOP || fabs(cmd->wz) > GAIT_YAW_RATE_MAX)
    return GAIT_E_INVAL;
  /* elapsed time from the state's own clock: a controller that falls behind (states skipped) keeps
   * the gait in step with the robot. The first tick after a reset has no previous state: nominal. */
  int64_t du = m->tick_us;
  if (d->clock_started) {
    if (s->utime < d->last_utime) return GAIT_E_REJECTED;
    uint64_t ahead = (uint64_t)s->utime - (uint64_t)d->last_utime;  /* no signed overflow */
    if (ahead > (uint64_t)m->max_jump_us) return GAIT_E_REJECTED;
    du = ahead > (uint64_t)m->max_dt_us ? m->max_dt_us : (int64_t)ahead;
  }
  d->clock_started = 1;
  d->last_utime = s->utime;
  memset(out, 0, sizeof *out);
  const double dt = (double)du / 1e6;
  out->dt = dt;
  const double T = m->cfg.step_duration;
  double height = cmd->height > 0 ? cmd->height : m->cfg.height;
  int rc = staged ? gait_robot_update_staged(d->robot, staged, &d->terms)
                  : gait_robot_update(d->robot, s->qpos, s->qvel, &d->terms);
  if (rc) return rc;
  d->s_now = s;
  d->ticks++;
  /* the latent planner's policy reads, and the controller tracks, only commands inside its envelope */
  gait_command clamped;
  double cv[GAIT_CMD_AXES] = {cmd->vx, cmd->vy, height};
  d->cmd_clamped = m->cfg.planner == GAIT_PLANNER_LATENT && !d->plan_fn &&
                   gait_latent_clamp(&m->latent, d->terms.yaw - d->turn, cv);  /* cv is in the command frame */
  if (d->cmd_clamped) {
    clamped = *cmd;
    clamped.vx = cv[GAIT_CMD_VX];
    clamped.vy = cv[GAIT_CMD_VY];
    cmd = &clamped;
  }
  cmd_velocity(d, cmd, d->cmd_w);
  d->cmd_f[0] = cmd->vx;
  d->cmd_f[1] = cmd->vy;
  d->cmd_f[2] = height;
  /* the speed trim: the command's heading-frame v_x raised by the trim, inside the envelope again */
  d->trim_on = m->cfg.planner == GAIT_PLANNER_LATENT && !d->plan_fn && m->cfg.speed_trim_rate > 0 &&
               cmd->mode == GAIT_MODE_WALK;
  if (!d->trim_on || !d->walking) {
    d->trim = 0;
    d->trim_ref_ut = -1;  /* the settle time counts from the walk's first command */
  }
  d->trim_held = 0;
  if (d->trim_on && d->trim != 0) {
    const double r = d->terms.yaw - d->turn, c = cos(r), sn = sin(r);
    if (cmd != &clamped) { clamped = *cmd; cmd = &clamped; }
    clamped.vx += c * d->trim;
    clamped.vy += sn * d->trim;
    double tv[GAIT_CMD_AXES] = {clamped.vx, clamped.vy, height};
    d->trim_held = (gait_latent_clamp(&m->latent, r, tv) & (1 << GAIT_CMD_VX)) != 0;
    clamped.vx = tv[GAIT_CMD_VX];
    clamped.vy = tv[GAIT_CMD_VY];
  }
  out->speed_trim = d->trim;

  if (cmd->mode == GAIT_MODE_DAMP || cmd->mode == GAIT_MODE_STOP) {
    for (int i = 0; i < GAIT_NU; i++) {
      out->tau[i] = fmin(m->tau_max[i], fmax(-m->tau_max[i], -m->cfg.gains.kd_damp * s->qvel[m->motor_qvel[i]]));
      d->tau_last[i] = 0;
    }
    d->walking = 0;
    out->stance = d->stance;
    out->fallbacks = d->fallbacks;
    out->target_clamps = d->target_clamps;
    out->cmd_clamps = d->cmd_clamps;
    out->retarget_limits = d->retarget_limits;
    out->heading = d->yaw_des;
    return GAIT_OK;
  }

  /* gait timing: start walking, switch stance at the planned time or on touchdown, stop at a touchdown */
  int want_walk = cmd->mode == GAIT_MODE_WALK;
  if (want_walk && !d->walking) {
    d->walking = 1;
    d->planner_us = 0;
    d->yaw_des = d->terms.yaw;
    /* first swing: the foot on the side of the commanded lateral motion, else the right */
    int stance = cmd->vy > 0.05 ? GAIT_RIGHT : GAIT_LEFT;
    d->stance = stance;
    d->step_t = 0;
    if ((rc = planner_step(m, d, cmd, height))) return rc;
    out->planner_ran = 1;
    start_step(m, d, stance);
  } else if (d->walking) {
    d->step_t += dt;
    if (want_walk && cmd->wz != 0) {  /* the command frame and the held heading turn together */
      d->turn = wrap_pi(d->turn + cmd->wz * dt);
      d->yaw_des = wrap_pi(d->yaw_des + cmd->wz * dt);
    }
    int sw = 1 - d->stance;
    double target_z = d->swing.target[2];
    int touchdown = d->step_t >= T;
    if (d->step_t > 0.6 * T) {
      if (s->contact_valid) touchdown |= s->contact[sw] != 0;
      else touchdown |= (d->terms.foot_pos[sw][2] - target_z < m->cfg.gains.td_dz && d->terms.foot_vel[sw][2] < m->cfg.gains.td_vz);
    }
    if (touchdown) {
      if (!want_walk) {
        d->walking = 0;
        for (int k = 0; k < 2; k++) d->stand_xy[k] = 0.5 * (d->terms.foot_pos[0][k] + d->terms.foot_pos[1][k]);
      } else {
        d->step_t = 0;
        d->stance = sw;
        if ((rc = planner_step(m, d, cmd, height))) return rc;
        out->planner_ran = 1;
        d->planner_us = 0;
        start_step(m, d, sw);
      }
    } else if ((d->planner_us += du) >= m->planner_us) {
      d->planner_us %= m->planner_us;  /* one step per tick, no catching up on missed ones */
      if ((rc = planner_step(m, d, cmd, height))) return rc;
      out->planner_ran = 1;
      /* late retargets would ask the swing leg for accelerations it cannot give */
      if (d->step_t < m->cfg.gains.retarget_until * T) {
        double target[3];
        swing_target(m, d, d->swing.T - d->step_t, target);
        gait_swing_retarget(&d->swing, d->step_t, target);
      }
    }
  }

  int contact[2] = {1, 1};
  double fz_scale[2] = {1, 1};
  if (d->walking) {
    int sw = 1 - d->stance;
    /* a short double support: the lifting foot unloads while the landing foot loads, so the QP's
     * data (and its warm start) change smoothly through the stance switch */
    if (d->step_t < m->cfg.gains.t_lift) {
      fz_scale[sw] = 1.0 - d->step_t / m->cfg.gains.t_lift;
      fz_scale[d->stance] = m->cfg.gains.land_load0 + (1 - m->cfg.gains.land_load0) * d->step_t / m->cfg.gains.t_lift;
    } else {
      contact[sw] = 0;
    }
  }
  build_tasks(m, d, s, cmd, height, contact, fz_scale);
  const int64_t q0 = gait_clock_ns();
  rc = gait_tsc_solve(d->tsc, &d->terms, &d->tasks, &d->res);
  out->qp_us = 1e-3 * (double)(gait_clock_ns() - q0);
  out->qp_iter = d->res.iter;
  const int qp_failed = rc != GAIT_OK;
  if (!qp_failed) {
    memcpy(out->tau, d->res.tau, sizeof out->tau);
    memcpy(d->tau_last, d->res.tau, sizeof d->tau_last);
  } else {
    fallback_torque(m, d, s, dt, out->tau);
    out->fallback = 1;
    d->fallbacks++;
  }
  memcpy(out->action, d->action, sizeof out->action);
  out->stance = d->stance;
  out->phase = d->walking ? fmin(1.0, d->step_t / T) : 0.0;
  out->vbar[0] = d->vbar[0];
  out->vbar[1] = d->vbar[1];
  out->fallbacks = d->fallbacks;
  out->target_clamps = d->target_clamps;
  out->cmd_clamps = d->cmd_clamps;
  out->retarget_limits = d->retarget_limits;
  out->heading = d->yaw_des;
  {
    const double *fl = d->terms.foot_pos[GAIT_LEFT], *fr = d->terms.foot_pos[GAIT_RIGHT];
    out->feet_dy = -sin(d->terms.yaw) * (fl[0] - fr[0]) + cos(d->terms.yaw) * (fl[1] - fr[1]);
  }
  return qp_failed ? GAIT_E_QP : GAIT_OK;
}

int gait_tick(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
              gait_output *out) {
  return tick_impl(m, d, s, cmd, out, NULL);
}

int gait_tick_staged(const gait_model *m, gait_data *d, const gait_state *s, const gait_command *cmd,
                     gait_output *out, struct mjData_ *staged) {
  if (!staged) return GAIT_E_INVAL;
  return tick_impl(m, d, s, cmd, out, staged);
}
