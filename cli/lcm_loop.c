/* The controller side of the LCM loop: checks, ticks, answers; safety damping; status.
 * No allocation here after lcm_loop_init: messages decode into and encode from buffers in
 * lcm_loop, and the generated codecs allocate nothing for these fixed-size types. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include "lcm_loop.h"

enum {
  F_DECODE = 0, F_NONFINITE, F_QUATERNION, F_JOINT_RANGE, F_UTIME, F_REJECT_STORM,
  F_STATE_TIMEOUT, F_COMMAND, F_TICK, F_SIGNAL, F_BASE_VELOCITY, F_ANGULAR_RATE,
  F_JOINT_VELOCITY, F_POSITION, F_STATE_JUMP, F_QP_FAILING
};
static const char *const fault_names[LCM_LOOP_NFAULT] = {
  "decode", "nonfinite", "quaternion", "joint_range", "utime", "reject_storm",
  "state_timeout", "command", "tick", "signal", "base_velocity", "angular_rate",
  "joint_velocity", "position", "state_jump", "qp_failing"};

const char *lcm_loop_fault_name(int kind) {
  return kind >= 0 && kind < LCM_LOOP_NFAULT ? fault_names[kind] : "none";
}

void lcm_loop_opts_default(lcm_loop_opts *o) {
  memset(o, 0, sizeof *o);
  o->motor_channel = "GAIT_MOTOR";
  o->status_channel = "GAIT_STATUS";
  o->hold_s = 0.05;            /* Agility's Low-level API disables the robot after 50 ms without a packet */
  o->status_period_s = 0.05;
  o->damp_period_s = 0.01;
  o->deadline_s = 0.001;       /* one control period */
  o->max_rejects = 10;
  o->max_qp_fails = 20;
  o->quat_tol = 0.01;
  o->range_margin = 0.1;
  o->max_utime_jump_s = 1.0;
  /* about three times what a fall in the simulator reaches (3 m/s, 6 rad/s, 28 rad/s at a toe) */
  o->max_base_vel = 10;
  o->max_rate = 20;
  o->max_joint_vel = 60;
  o->max_xy = 1e4;
  o->max_z = 5;
  o->jump_slack = 0.05;
  o->start.mode = GAIT_MODE_STAND;
}

void lcm_state_to_gait(const libgait_state_t *in, gait_state *s) {
  s->utime = in->utime;
  memcpy(s->qpos, in->qpos, sizeof s->qpos);
  memcpy(s->qvel, in->qvel, sizeof s->qvel);
  s->contact_valid = in->contact_valid ? 1 : 0;
  s->contact[0] = in->contact[0] ? 1 : 0;
  s->contact[1] = in->contact[1] ? 1 : 0;
}

void lcm_state_from_gait(const gait_state *s, libgait_state_t *out) {
  out->utime = s->utime;
  memcpy(out->qpos, s->qpos, sizeof out->qpos);
  memcpy(out->qvel, s->qvel, sizeof out->qvel);
  out->contact_valid = s->contact_valid ? 1 : 0;
  out->contact[0] = s->contact[0] ? 1 : 0;
  out->contact[1] = s->contact[1] ? 1 : 0;
}

int lcm_loop_check_command(int mode, double vx, double vy, double height, double wz, char *why, int whylen) {
  const char *bad = NULL;
  if (mode < LIBGAIT_COMMAND_T_MODE_STAND || mode > LIBGAIT_COMMAND_T_MODE_STOP) bad = "mode not STAND, WALK, DAMP or STOP";
  else if (!isfinite(vx) || fabs(vx) > 3) bad = "v_x outside [-3, 3] m/s";
  else if (!isfinite(vy) || fabs(vy) > 1) bad = "v_y outside [-1, 1] m/s";
  else if (!isfinite(height) || (height > 0 && (height < 0.3 || height > 1.5)))
    bad = "height outside [0.3, 1.5] m (<= 0: the default)";
  else if (!isfinite(wz) || fabs(wz) > GAIT_YAW_RATE_MAX) bad = "yaw_rate outside [-1, 1] rad/s";
  if (!bad) return 0;
  snprintf(why, (size_t)whylen, "mode %d v (%g, %g) height %g yaw_rate %g: %s", mode, vx, vy, height, wz, bad);
  return -1;
}

/* Rotation angle between two unit quaternions (w x y z). */
static double quat_angle(const double *a, const double *b) {
  double d = fabs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]);
  return 2 * acos(fmin(1.0, d));
}

int lcm_loop_check_state(const lcm_limits *lim, const lcm_loop_opts *o, const libgait_state_t *s,
                         const libgait_state_t *prev, char *why, int whylen) {
  const size_t wl = (size_t)whylen;
  for (int i = 0; i < GAIT_NQ; i++)
    if (!isfinite(s->qpos[i])) { snprintf(why, wl, "qpos[%d] = %g", i, s->qpos[i]); return F_NONFINITE; }
  for (int i = 0; i < GAIT_NV; i++)
    if (!isfinite(s->qvel[i])) { snprintf(why, wl, "qvel[%d] = %g", i, s->qvel[i]); return F_NONFINITE; }
  if (s->utime < 0) { snprintf(why, wl, "utime %lld is negative", (long long)s->utime); return F_UTIME; }
  double n = sqrt(s->qpos[3] * s->qpos[3] + s->qpos[4] * s->qpos[4] + s->qpos[5] * s->qpos[5] + s->qpos[6] * s->qpos[6]);
  if (fabs(n - 1) > o->quat_tol) { snprintf(why, wl, "base quaternion norm %.6g", n); return F_QUATERNION; }
  if (fabs(s->qpos[0]) > o->max_xy || fabs(s->qpos[1]) > o->max_xy || fabs(s->qpos[2]) > o->max_z) {
    snprintf(why, wl, "base at (%.4g, %.4g, %.4g) m, beyond %.3g m (x, y) or %.3g m (z)", s->qpos[0], s->qpos[1],
             s->qpos[2], o->max_xy, o->max_z);
    return F_POSITION;
  }
  for (int j = 0; j < GAIT_NJ; j++) {
    if (!lim->limited[j]) continue;
    double q = s->qpos[7 + j];
    if (q < lim->lo[j] - o->range_margin || q > lim->hi[j] + o->range_margin) {
      snprintf(why, wl, "%s = %.4g outside [%.4g, %.4g] + %.3g", lim->name[j], q, lim->lo[j], lim->hi[j], o->range_margin);
      return F_JOINT_RANGE;
    }
  }
  double v = sqrt(s->qvel[0] * s->qvel[0] + s->qvel[1] * s->qvel[1] + s->qvel[2] * s->qvel[2]);
  if (v > o->max_base_vel) { snprintf(why, wl, "base speed %.4g m/s > %.3g", v, o->max_base_vel); return F_BASE_VELOCITY; }
  for (int i = 3; i < 6; i++)
    if (fabs(s->qvel[i]) > o->max_rate) {
      snprintf(why, wl, "base angular rate [%d] = %.4g rad/s beyond %.3g", i - 3, s->qvel[i], o->max_rate);
      return F_ANGULAR_RATE;
    }
  for (int j = 0; j < GAIT_NJ; j++)
    if (fabs(s->qvel[6 + j]) > o->max_joint_vel) {
      snprintf(why, wl, "%s rate %.4g beyond %.3g", lim->name[j], s->qvel[6 + j], o->max_joint_vel);
      return F_JOINT_VELOCITY;
    }
  if (prev && s->utime > prev->utime) {
    /* both utimes are >= 0 here: the difference cannot overflow */
    double dt = 1e-6 * (double)((uint64_t)s->utime - (uint64_t)prev->utime);
    double dp = sqrt(pow(s->qpos[0] - prev->qpos[0], 2) + pow(s->qpos[1] - prev->qpos[1], 2) + pow(s->qpos[2] - prev->qpos[2], 2));
    double bp = o->max_base_vel * dt + o->jump_slack;
    if (dp > bp) { snprintf(why, wl, "base moved %.4g m in %.4g s (bound %.3g)", dp, dt, bp); return F_STATE_JUMP; }
    double da = quat_angle(s->qpos + 3, prev->qpos + 3), ba = sqrt(3.0) * o->max_rate * dt + o->jump_slack;
    if (da > ba) { snprintf(why, wl, "base turned %.4g rad in %.4g s (bound %.3g)", da, dt, ba); return F_STATE_JUMP; }
    double bj = o->max_joint_vel * dt + o->jump_slack;
    for (int j = 0; j < GAIT_NJ; j++) {
      double dq = fabs(s->qpos[7 + j] - prev->qpos[7 + j]);
      if (dq > bj) { snprintf(why, wl, "%s moved %.4g in %.4g s (bound %.3g)", lim->name[j], dq, dt, bj); return F_STATE_JUMP; }
    }
  }
  return -1;
}

static void fault(lcm_loop *L, int kind, const char *detail) {
  L->fault_count[kind]++;
  L->faults_seen |= 1 << kind;
  L->faults_now |= 1 << kind;
  snprintf(L->last_fault, sizeof L->last_fault, "%s: %s", fault_names[kind], detail);
}

static int publish_msg(lcm_loop *L, const char *ch, int len) {
  if (len < 0) return -1;
  return L->publish ? L->publish(L->user, ch, L->tx, len) : 0;
}

/* Motor-side damping: zero torque and position gain, damping gain on every motor. The motors
 * act on their own joint readings, so this holds even when states stop coming. */
static void publish_damping(lcm_loop *L, int64_t state_utime, int mode, double now) {
  libgait_motor_command_t *mc = &L->mc;
  memset(mc, 0, sizeof *mc);
  mc->utime = (int64_t)(now * 1e6);
  mc->state_utime = state_utime;
  mc->mode = (int8_t)mode;
  for (int i = 0; i < GAIT_NU; i++) mc->kd[i] = L->lim->kd_damp[i];
  if (publish_msg(L, L->o.motor_channel, libgait_motor_command_t_encode(L->tx, 0, sizeof L->tx, mc)) == 0) {
    L->motor_sent++;
    L->damping_sent++;
  }
  L->damp_sent = 1;
}

/* Latches safety damping with a damping command now; the repeats follow every damp_period_s. */
static void latch_damping(lcm_loop *L, int kind, int64_t state_utime, double now) {
  int first = !L->damping;
  if (first) {
    L->damping = 1;
    L->damping_reason = kind;
  }
  publish_damping(L, state_utime, LIBGAIT_COMMAND_T_MODE_DAMP, now);
  if (first) {
    L->next_damp_time = now + L->o.damp_period_s;
    L->damp_sent = 0;
  }
}

static int opts_valid(const lcm_loop_opts *o) {
  char why[160];
  return o->hold_s > 0 && o->status_period_s > 0 && o->damp_period_s > 0 && o->deadline_s > 0 && o->max_rejects >= 1 &&
         o->max_qp_fails >= 1 && o->quat_tol > 0 && o->range_margin >= 0 && o->max_utime_jump_s > 0 &&
         o->max_base_vel > 0 && o->max_rate > 0 && o->max_joint_vel > 0 && o->max_xy > 0 && o->max_z > 0 &&
         o->jump_slack >= 0 &&
         lcm_loop_check_command((int)o->start.mode, o->start.vx, o->start.vy, o->start.height, o->start.wz, why,
                                sizeof why) == 0;
}

int lcm_loop_init(lcm_loop *L, const gait_model *gm, gait_data *gd, const lcm_limits *lim,
                  const lcm_loop_opts *o, lcm_loop_publish_fn publish, void *user) {
  if (!L || !gm || !gd || !lim || !o || !opts_valid(o)) return GAIT_E_INVAL;
  memset(L, 0, sizeof *L);
  L->gm = gm;
  L->gd = gd;
  L->lim = lim;
  L->o = *o;
  L->publish = publish;
  L->user = user;
  const gait_config *cfg = gait_model_config(gm);
  L->planner = cfg->planner;
  L->latent_n = cfg->latent_n;
  L->cmd = o->start;
  L->need_reset = 1;
  L->damping_reason = -1;
  L->min_step_us = INT64_MAX;
  L->udp_drops = -1;
  L->next_status_time = gait_clock_s();
  /* status strings point into the loop's own buffers */
  L->status.fault_names = L->fault_names;
  L->status.last_fault = L->last_fault;
  L->status.damping_reason = L->reason_buf;
  return GAIT_OK;
}

static void reject(lcm_loop *L, int kind, const char *why, double now) {
  fault(L, kind, why);
  L->consecutive_rejects++;
  if (L->consecutive_rejects == L->o.max_rejects) {
    char d[64];
    snprintf(d, sizeof d, "%d rejected states in a row", L->consecutive_rejects);
    fault(L, F_REJECT_STORM, d);
    latch_damping(L, F_REJECT_STORM, -1, now);
  }
}

/* Robot periods with no accepted state between the last accepted one and this one. */
static void count_missing(lcm_loop *L, int64_t step_us) {
  if (step_us >= 100 && step_us < L->min_step_us) L->min_step_us = step_us;
  if (L->min_step_us == INT64_MAX || step_us < L->min_step_us + L->min_step_us / 2) return;
  L->states_missing += (step_us + L->min_step_us / 2) / L->min_step_us - 1;
}

void lcm_loop_on_state(lcm_loop *L, const void *buf, int len, double now, double t_arrival) {
  if (!(t_arrival <= now)) t_arrival = now;
  L->states_received++;
  char why[160];
  int n = libgait_state_t_decode(buf, 0, len, &L->in);
  if (n < 0 || n != len) {
    snprintf(why, sizeof why, "%d bytes, %s", len, n < 0 ? "not a libgait.state_t" : "trailing bytes");
    reject(L, F_DECODE, why, now);
    return;
  }
  int kind = -1;
  if (L->have_state && L->in.utime <= L->last_utime) {
    snprintf(why, sizeof why, "utime %lld not after %lld", (long long)L->in.utime, (long long)L->last_utime);
    kind = F_UTIME;
  }
  if (kind < 0) kind = lcm_loop_check_state(L->lim, &L->o, &L->in, L->have_state ? &L->prev : NULL, why, sizeof why);
  int64_t step_us = 0;
  if (kind < 0 && L->have_state) {
    /* in.utime > last_utime >= 0: no overflow */
    step_us = (int64_t)((uint64_t)L->in.utime - (uint64_t)L->last_utime);
    if ((double)step_us > 1e6 * L->o.max_utime_jump_s) {
      snprintf(why, sizeof why, "utime %lld jumps %.3f s ahead", (long long)L->in.utime, 1e-6 * (double)step_us);
      kind = F_UTIME;
    }
  }
  if (kind >= 0) { reject(L, kind, why, now); return; }

  /* accepted */
  if (L->have_state) count_missing(L, step_us);
  L->states_accepted++;
  L->consecutive_rejects = 0;
  L->have_state = 1;
  L->last_utime = L->in.utime;
  L->prev = L->in;
  L->last_state_time = now;
  if (L->pending) L->states_skipped++;
  lcm_state_to_gait(&L->in, &L->st);
  L->pending = 1;
  L->t_in = t_arrival;
  if (!L->defer) lcm_loop_flush(L, now);
}

/* now: the caller's clock when the flush began (arrival is on it), t_flush: gait_clock_s() then. */
static void record_answer(lcm_loop *L, double now, double t_flush) {
  double late = (now - L->t_in) + (gait_clock_s() - t_flush);
  if (late > L->o.deadline_s) L->deadline_misses++;
  int bin = (int)(late * 1e3);
  L->late_hist[bin < 0 ? 0 : bin >= LCM_LOOP_NLATE ? LCM_LOOP_NLATE - 1 : bin]++;
  if (1e6 * late > L->late_max_us) L->late_max_us = 1e6 * late;
}

/* A QP that keeps failing: the fallback holds a few ticks, then damping. */
static int qp_failing(lcm_loop *L) {
  if (!L->out.fallback) { L->consecutive_fallbacks = 0; return 0; }
  L->qp_fallbacks++;
  if (++L->consecutive_fallbacks < L->o.max_qp_fails) return 0;
  char d[64];
  snprintf(d, sizeof d, "%d ticks in a row on the QP fallback", L->consecutive_fallbacks);
  fault(L, F_QP_FAILING, d);
  L->consecutive_fallbacks = 0;
  L->need_reset = 1;
  return 1;
}

void lcm_loop_flush(lcm_loop *L, double now) {
  if (!L->pending) return;
  const double t_flush = gait_clock_s();
  L->pending = 0;
  if (L->damping || L->cmd.mode == GAIT_MODE_DAMP || L->cmd.mode == GAIT_MODE_STOP) {
    publish_damping(L, L->st.utime, L->damping ? LIBGAIT_COMMAND_T_MODE_DAMP : (int)L->cmd.mode, now);
    if (!L->damping) L->need_reset = 1;  /* the controller restarts from the state it is given next */
    record_answer(L, now, t_flush);
    return;
  }
  int rc = GAIT_OK;
  if (L->need_reset) {
    rc = gait_reset(L->gm, L->gd, &L->st);
    if (rc == GAIT_OK) L->need_reset = 0;
  }
  double t0 = gait_clock_s();
  if (rc == GAIT_OK) rc = gait_tick(L->gm, L->gd, &L->st, &L->cmd, &L->out);
  double tick_us = 1e6 * (gait_clock_s() - t0);
  if (!gait_tick_has_torque(rc)) {
    fault(L, F_TICK, gait_strerror(rc));
    L->need_reset = 1;
    latch_damping(L, F_TICK, L->st.utime, now);
    return;
  }
  L->tick_us_last = tick_us;
  L->tick_sum_us += tick_us;
  L->tick_n++;
  if (tick_us > L->tick_max_us) L->tick_max_us = tick_us;
  if (tick_us > L->tick_worst_us) L->tick_worst_us = tick_us;
  L->qp_iter = L->out.qp_iter;
  if (L->out.qp_iter > L->qp_iter_max) L->qp_iter_max = L->out.qp_iter;
  if (qp_failing(L)) {
    latch_damping(L, F_QP_FAILING, L->st.utime, now);
    record_answer(L, now, t_flush);
    return;
  }

  libgait_motor_command_t *mc = &L->mc;
  mc->utime = (int64_t)(now * 1e6);
  mc->state_utime = L->st.utime;
  mc->mode = (int8_t)L->cmd.mode;
  memcpy(mc->tau, L->out.tau, sizeof mc->tau);
  memcpy(mc->q_target, L->out.q_target, sizeof mc->q_target);
  memcpy(mc->qd_target, L->out.qd_target, sizeof mc->qd_target);
  memcpy(mc->kp, L->out.kp, sizeof mc->kp);
  memcpy(mc->kd, L->out.kd, sizeof mc->kd);
  if (publish_msg(L, L->o.motor_channel, libgait_motor_command_t_encode(L->tx, 0, sizeof L->tx, mc)) == 0)
    L->motor_sent++;
  double h = 1e6 * ((now - L->t_in) + (gait_clock_s() - t_flush));
  if (h > L->handle_max_us) L->handle_max_us = h;
  record_answer(L, now, t_flush);
}

void lcm_loop_on_command(lcm_loop *L, const void *buf, int len, double now) {
  (void)now;
  L->commands_received++;
  char why[160];
  int n = libgait_command_t_decode(buf, 0, len, &L->cin);
  const libgait_command_t *c = &L->cin;
  if (n < 0 || n != len) {
    snprintf(why, sizeof why, "%d bytes, %s", len, n < 0 ? "not a libgait.command_t" : "trailing bytes");
    fault(L, F_COMMAND, why);
    return;
  }
  if (lcm_loop_check_command(c->mode, c->v_x, c->v_y, c->height, c->yaw_rate, why, sizeof why)) {
    fault(L, F_COMMAND, why);
    return;
  }
  int was_damped = L->cmd.mode == GAIT_MODE_DAMP || L->cmd.mode == GAIT_MODE_STOP;
  L->cmd.mode = (gait_mode)c->mode;
  L->cmd.vx = c->v_x;
  L->cmd.vy = c->v_y;
  L->cmd.height = c->height;
  L->cmd.wz = c->yaw_rate;
  int go = c->mode == LIBGAIT_COMMAND_T_MODE_STAND || c->mode == LIBGAIT_COMMAND_T_MODE_WALK;
  if (was_damped && go) L->need_reset = 1;
  /* the only way out of safety damping; the controller restarts from the next state */
  if (L->damping && go) {
    L->damping = 0;
    L->damping_reason = -1;
    L->need_reset = 1;
    L->consecutive_rejects = 0;
  }
}

static void publish_status(lcm_loop *L, double now) {
  libgait_status_t *s = &L->status;
  s->utime = (int64_t)(now * 1e6);
  s->mode = L->damping ? LIBGAIT_COMMAND_T_MODE_DAMP : (int8_t)L->cmd.mode;
  s->damping = L->damping;
  snprintf(L->reason_buf, sizeof L->reason_buf, "%s", L->damping ? lcm_loop_fault_name(L->damping_reason) : "");
  s->planner = L->planner == GAIT_PLANNER_ALIP ? LIBGAIT_STATUS_T_PLANNER_ALIP : LIBGAIT_STATUS_T_PLANNER_LATENT;
  s->latent_n = L->latent_n;
  s->faults_seen = L->faults_seen;
  s->faults_now = L->faults_now;
  int off = 0;
  L->fault_names[0] = 0;
  for (int k = 0; k < LCM_LOOP_NFAULT; k++)
    if (L->faults_seen & (1 << k))
      off += snprintf(L->fault_names + off, sizeof L->fault_names - (size_t)off, "%s%s", off ? "," : "", fault_names[k]);
  memcpy(s->fault_count, L->fault_count, sizeof s->fault_count);
  s->states_received = L->states_received;
  s->states_accepted = L->states_accepted;
  s->states_skipped = L->states_skipped;
  s->states_missing = L->states_missing;
  s->udp_drops = L->udp_drops;
  s->commands_received = L->commands_received;
  s->motor_commands_sent = L->motor_sent;
  s->damping_sent = L->damping_sent;
  s->consecutive_rejects = L->consecutive_rejects;
  s->last_state_utime = L->have_state ? L->last_utime : -1;
  s->deadline_misses = L->deadline_misses;
  memcpy(s->late_hist, L->late_hist, sizeof s->late_hist);
  s->late_us_max = L->late_max_us;
  s->tick_us_last = L->tick_us_last;
  s->tick_us_mean = L->tick_n ? L->tick_sum_us / (double)L->tick_n : 0;
  s->tick_us_max = L->tick_max_us;
  s->tick_us_worst = L->tick_worst_us;
  s->handle_us_max = L->handle_max_us;
  s->qp_iter = L->qp_iter;
  s->qp_iter_max = L->qp_iter_max;
  s->qp_us = L->tick_n ? L->out.qp_us : -1; /* the last tick's QP solve time; -1: no tick */
  s->qp_fallbacks = L->qp_fallbacks;
  s->cmd_clamps = L->out.cmd_clamps;
  s->speed_trim = L->out.speed_trim;
  publish_msg(L, L->o.status_channel, libgait_status_t_encode(L->tx, 0, sizeof L->tx, s));
  L->faults_now = 0;
  L->tick_sum_us = 0;
  L->tick_n = 0;
  L->tick_max_us = 0;
  L->handle_max_us = 0;
  L->late_max_us = 0;
}

void lcm_loop_poll(lcm_loop *L, double now) {
  if (L->have_state && now - L->last_state_time > L->o.hold_s) {
    char d[64];
    snprintf(d, sizeof d, "no valid state for %.1f ms", 1e3 * (now - L->last_state_time));
    fault(L, F_STATE_TIMEOUT, d);
    latch_damping(L, F_STATE_TIMEOUT, -1, now);
    L->have_state = 0;   /* the next state re-syncs the clock (the robot may have restarted) */
    L->need_reset = 1;
  }
  /* while damping, at least one damping command per period, on a fixed schedule */
  if (L->damping && now >= L->next_damp_time) {
    if (!L->damp_sent) publish_damping(L, -1, LIBGAIT_COMMAND_T_MODE_DAMP, now);
    L->damp_sent = 0;
    L->next_damp_time += L->o.damp_period_s;
    if (L->next_damp_time <= now)
      L->next_damp_time += L->o.damp_period_s * floor((now - L->next_damp_time) / L->o.damp_period_s + 1);
  }
  if (now >= L->next_status_time) {
    publish_status(L, now);
    L->next_status_time += L->o.status_period_s;
    if (L->next_status_time < now) L->next_status_time = now + L->o.status_period_s;
  }
}

double lcm_loop_next_deadline(const lcm_loop *L) {
  double t = L->next_status_time;
  if (L->have_state && L->last_state_time + L->o.hold_s < t) t = L->last_state_time + L->o.hold_s;
  if (L->damping && L->next_damp_time < t) t = L->next_damp_time;
  return t;
}

void lcm_loop_shutdown(lcm_loop *L, double now, int fault_kind) {
  if (fault_kind >= 0 && fault_kind < LCM_LOOP_NFAULT) fault(L, fault_kind, "exiting");
  L->damping = 1;
  if (L->damping_reason < 0) L->damping_reason = fault_kind;
  publish_damping(L, -1, LIBGAIT_COMMAND_T_MODE_DAMP, now);
  publish_status(L, now);
}
