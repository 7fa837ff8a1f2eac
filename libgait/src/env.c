/* The training environment (gait/env.h). Each environment runs its simulation loop in its own
 * thread: gait_tick calls the planner hook at each planner step, the hook publishes the observation
 * and waits for the caller's next request (an action, a reset or quit). The caller's side posts a
 * request and waits for the answer, so a batch posts all its actions first and the simulations run
 * in parallel. All buffers are allocated in make; mutexes and condition variables never allocate. */
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "gait/controller.h"
#include "gait/env.h"
#include "gait/plant.h"

enum { REQ_NONE = 0, REQ_RESET, REQ_ACTION, REQ_QUIT };

/* the 20 motor-driven joints: the initial-state noise goes there, not into the passive ones */
static const int DRIVEN[GAIT_NU] = {
  GAIT_J_L_HIP_ROLL, GAIT_J_L_HIP_YAW, GAIT_J_L_HIP_PITCH, GAIT_J_L_KNEE, GAIT_J_L_TOE_PITCH, GAIT_J_L_TOE_ROLL,
  GAIT_J_R_HIP_ROLL, GAIT_J_R_HIP_YAW, GAIT_J_R_HIP_PITCH, GAIT_J_R_KNEE, GAIT_J_R_TOE_PITCH, GAIT_J_R_TOE_ROLL,
  GAIT_J_L_SHOULDER_ROLL, GAIT_J_L_SHOULDER_PITCH, GAIT_J_L_SHOULDER_YAW, GAIT_J_L_ELBOW,
  GAIT_J_R_SHOULDER_ROLL, GAIT_J_R_SHOULDER_PITCH, GAIT_J_R_SHOULDER_YAW, GAIT_J_R_ELBOW};

struct gait_env {
  gait_env_config cfg;
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  const gait_net *encoder;
  gait_alip_params alip;
  int obs_dim;
  /* handoff between the caller and the environment's thread (all under mu) */
  pthread_t thread;
  int thread_ok;
  pthread_mutex_t mu;
  pthread_cond_t cv_req, cv_resp;
  int req;                     /* REQ_* waiting for the thread (atomic: also polled without mu) */
  uint64_t req_seed;
  int req_has_cmd, req_has_override;
  double req_cmd[2], req_action[4], req_override[2];
  int resp_ready;
  int resp_rc;
  double resp_obs[GAIT_ENV_OBS_MAX];
  gait_env_info resp_info;
  /* episode state (the thread's own) */
  int running;                 /* an episode is live: the thread waits in the hook for an action */
  uint64_t rng;
  double cmd[2];
  int redraw;                  /* draw the command again before the next tick (with cmd_change_prob) */
  long steps;
  long fallbacks;              /* QP fallback ticks this episode */
  double a_cur[4], a_prev[4];  /* a_k (in force) and a_{k-1} */
  double last_obs[GAIT_ENV_OBS_MAX];
  gait_env_info info;          /* being filled for the step in progress */
};

/* --- deterministic randomness: splitmix64, Box-Muller ------------------------------------------ */

static uint64_t rng_next(uint64_t *s) {
  uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
static double rng_uniform(uint64_t *s) { return (double)(rng_next(s) >> 11) * (1.0 / 9007199254740992.0); }
static double rng_normal(uint64_t *s) {
  double u1 = rng_uniform(s) + 0.5 / 9007199254740992.0, u2 = rng_uniform(s);
  return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

/* --- the pieces that are pure functions ----------------------------------------------------------- */

void gait_env_config_default(gait_env_config *c) {
  if (!c) return;
  memset(c, 0, sizeof *c);
  c->latent_n = 2;
  c->max_steps = 600;
  c->init_q_std = 0.02;
  c->init_v_std = 0.05;
  c->vx_min = -0.75; c->vx_max = 1.4;
  c->vy_min = -0.2; c->vy_max = 0.2;
  c->cmd_change_prob = 1.0 / 150.0;
  c->w_v = 0.6; c->w_L = 0.3; c->w_a = 0.1;
  c->action_bound[0] = 0.8; c->action_bound[1] = 0.8; c->action_bound[2] = 0.5; c->action_bound[3] = 0.5;
  c->wait_spin_us = 2000;
}

double gait_env_reward(const gait_env_config *c, const double vbar[2], const double vd[2], const double L_com[3],
                       const double a[4], const double a_prev[4], double terms[3]) {
  double ev = 0, eL = 0, ea = 0;
  for (int k = 0; k < 2; k++) ev += (vbar[k] - vd[k]) * (vbar[k] - vd[k]);
  for (int k = 0; k < 3; k++) eL += L_com[k] * L_com[k];
  for (int k = 0; k < 4; k++) ea += (a[k] - a_prev[k]) * (a[k] - a_prev[k]);
  const double r[3] = {exp(-ev), exp(-eL), exp(-ea)};
  if (terms) memcpy(terms, r, sizeof r);
  return c->w_v * r[0] + c->w_L * r[1] + c->w_a * r[2];
}

int gait_env_fallen(const double q[7]) {
  const double w = q[3], x = q[4], y = q[5], z = q[6];
  const double roll = atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y));
  double sp = 2 * (w * y - z * x);
  const double pitch = asin(sp > 1 ? 1 : (sp < -1 ? -1 : sp));
  return !(fabs(pitch) <= 1 && fabs(roll) <= 1 && q[2] >= 0.8);
}

static void draw_command(gait_env *e) {
  const gait_env_config *c = &e->cfg;
  e->cmd[0] = c->vx_min + (c->vx_max - c->vx_min) * rng_uniform(&e->rng);
  e->cmd[1] = c->vy_min + (c->vy_max - c->vy_min) * rng_uniform(&e->rng);
}

/* --- the thread's side ------------------------------------------------------------------------------ */

static void publish(gait_env *e, int rc, const double *obs, const gait_env_info *info) {
  pthread_mutex_lock(&e->mu);
  e->resp_rc = rc;
  if (obs) memcpy(e->resp_obs, obs, sizeof(double) * (size_t)e->obs_dim);
  if (info) e->resp_info = *info;
  e->resp_ready = 1;
  pthread_cond_signal(&e->cv_resp);
  pthread_mutex_unlock(&e->mu);
}

static int req_get(gait_env *e) { return __atomic_load_n(&e->req, __ATOMIC_ACQUIRE); }
static void req_set(gait_env *e, int r) { __atomic_store_n(&e->req, r, __ATOMIC_RELEASE); }

/* Polls for the next request for up to wait_spin_us before sleeping on the condition variable:
 * waking a thread whose core has gone idle cost this machine's VM ~0.6 ms (its virtual CPU halts),
 * about a sixth of a planner step. Yields while polling, so the caller's thread and other environments
 * still get the core. */
static void spin_for_request(gait_env *e) {
  const double budget = e->cfg.wait_spin_us * 1e-6;
  if (!(budget > 0)) return;
  struct timespec t0, t;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  for (;;) {
    for (int i = 0; i < 64; i++)
      if (req_get(e) != REQ_NONE) return;
    clock_gettime(CLOCK_MONOTONIC, &t);
    if ((double)(t.tv_sec - t0.tv_sec) + 1e-9 * (double)(t.tv_nsec - t0.tv_nsec) > budget) return;
    sched_yield();
  }
}

/* Waits for a request; an action is taken (consumed) here, anything else is left for the loop. */
static int wait_request(gait_env *e, double a[4]) {
  spin_for_request(e);
  pthread_mutex_lock(&e->mu);
  while (req_get(e) == REQ_NONE) pthread_cond_wait(&e->cv_req, &e->mu);
  int r = req_get(e);
  if (r == REQ_ACTION) {
    memcpy(a, e->req_action, sizeof e->req_action);
    if (e->req_has_override) {
      e->cmd[0] = e->req_override[0];
      e->cmd[1] = e->req_override[1];
      e->req_has_override = 0;
    }
    req_set(e, REQ_NONE);
  }
  pthread_mutex_unlock(&e->mu);
  return r;
}

/* The planner hook: the end of one environment step and the start of the next. */
static int env_plan(void *user, const gait_planner_input *in, double a[4]) {
  gait_env *e = user;
  gait_env_info *info = &e->info;
  double obs[GAIT_ENV_OBS_MAX];
  int rc = gait_latent_state(e->encoder, in, obs);
  if (rc) return rc;
  info->steps = e->steps;
  info->fallback_ticks = e->fallbacks;
  info->t = gait_plant_time(e->plant);
  memcpy(info->cmd, in->cmd_v, sizeof info->cmd);
  memcpy(info->vbar, in->vbar, sizeof info->vbar);
  memcpy(info->L_com, in->L_com, sizeof info->L_com);
  memcpy(info->base, in->base_pos, sizeof info->base);
  info->stance = in->stance;
  info->step_t = in->t;
  double alip[4];  /* the label is ALIP's action in the policy's frame, like the caller's actions */
  if (gait_alip_plan(&e->alip, in, alip) || gait_latent_from_action(in, alip, info->expert))
    memset(info->expert, 0, sizeof info->expert);
  if (e->steps > 0) {
    double terms[3];
    info->reward = gait_env_reward(&e->cfg, in->vbar, in->cmd_v, in->L_com, e->a_cur, e->a_prev, terms);
    info->r_v = terms[0]; info->r_L = terms[1]; info->r_a = terms[2];
  }
  memcpy(e->last_obs, obs, sizeof obs);
  if (e->steps >= e->cfg.max_steps) {
    info->done = info->truncated = 1;
    e->running = 0;
    publish(e, GAIT_OK, obs, info);
    return GAIT_E_STATE;  /* ends the tick; the loop waits for a reset */
  }
  publish(e, GAIT_OK, obs, info);
  double act[4];
  if (wait_request(e, act) != REQ_ACTION) return GAIT_E_STATE;  /* a reset or quit interrupts */
  memset(info, 0, sizeof *info);
  double u[4];  /* the caller's action, in the policy's frame (gait/latent.h), clipped */
  for (int k = 0; k < 4; k++) {
    double b = e->cfg.action_bound[k];
    double v = isfinite(act[k]) ? act[k] : 0.0;
    u[k] = v > b ? b : (v < -b ? -b : v);
  }
  if ((rc = gait_latent_to_action(in, u, a))) return rc;
  memcpy(e->a_prev, e->a_cur, sizeof e->a_prev);
  memcpy(e->a_cur, a, sizeof e->a_cur);  /* the reward's a_k - a_{k-1}: the controller's actions */
  e->steps++;
  e->redraw = 1;
  return GAIT_OK;
}

/* Ends the step in progress with a fall or failure (rc: its status, 0 for a fall). */
static void end_episode(gait_env *e, int rc) {
  gait_env_info *info = &e->info;
  gait_state s;
  gait_plant_state(e->plant, &s);
  info->done = info->fell = 1;
  info->error = rc;
  info->reward = info->r_v = info->r_L = info->r_a = 0;
  info->steps = e->steps;
  info->fallback_ticks = e->fallbacks;
  info->t = gait_plant_time(e->plant);
  memcpy(info->cmd, e->cmd, sizeof info->cmd);
  memcpy(info->base, s.qpos, sizeof info->base);
  e->running = 0;
  publish(e, GAIT_OK, e->last_obs, info);
}

static void run_episode(gait_env *e, uint64_t seed, int has_cmd, const double cmd[2]) {
  const gait_env_config *c = &e->cfg;
  e->rng = 0x67616974656e76ull ^ (seed * 0x9E3779B97F4A7C15ull);
  e->steps = 0;
  e->fallbacks = 0;
  memset(e->a_cur, 0, sizeof e->a_cur);
  memset(e->a_prev, 0, sizeof e->a_prev);
  memset(&e->info, 0, sizeof e->info);
  e->redraw = 0;
  double q0[GAIT_NQ], v0[GAIT_NV];
  memset(v0, 0, sizeof v0);
  gait_stand_pose(e->gm, q0);
  for (int i = 0; i < GAIT_NU; i++) q0[GAIT_QPOS_J(DRIVEN[i])] += c->init_q_std * rng_normal(&e->rng);
  v0[0] = c->init_v_std * rng_normal(&e->rng);
  v0[1] = c->init_v_std * rng_normal(&e->rng);
  if (has_cmd) { e->cmd[0] = cmd[0]; e->cmd[1] = cmd[1]; }
  else draw_command(e);
  gait_state s;
  int rc = gait_plant_reset(e->plant, q0, v0);
  if (!rc) rc = gait_plant_state(e->plant, &s);
  if (!rc) rc = gait_reset(e->gm, e->gd, &s);
  if (rc) { publish(e, rc, NULL, NULL); return; }
  e->running = 1;
  const double dt = gait_model_config(e->gm)->tick_dt;
  const long tick_limit = (long)(10 * gait_model_config(e->gm)->planner_dt / dt) + 10;
  long since_plan = 0;
  gait_output out;
  for (;;) {
    if (e->redraw) {
      e->redraw = 0;
      if (rng_uniform(&e->rng) < c->cmd_change_prob) draw_command(e);
    }
    gait_command gc = {GAIT_MODE_WALK, e->cmd[0], e->cmd[1], 0};
    gait_plant_prepare(e->plant);
    rc = gait_tick_plant(e->gm, e->gd, e->plant, &gc, &out);
    if (!e->running) return;                      /* truncated at max_steps: published */
    if (rc == GAIT_E_STATE) return;               /* interrupted by a reset or quit */
    if (rc && rc != GAIT_E_QP) { end_episode(e, rc); return; }
    if (out.fallback) e->fallbacks++;
    since_plan = out.planner_ran ? 0 : since_plan + 1;
    if (since_plan > tick_limit) { end_episode(e, GAIT_E_STATE); return; }
    gait_plant_set_torque(e->plant, out.tau);
    if ((rc = gait_plant_step(e->plant, dt))) { end_episode(e, rc); return; }
    gait_plant_state(e->plant, &s);
    if (gait_env_fallen(s.qpos)) { end_episode(e, 0); return; }
  }
}

static void *env_thread(void *arg) {
  gait_env *e = arg;
  for (;;) {
    pthread_mutex_lock(&e->mu);
    while (req_get(e) == REQ_NONE) pthread_cond_wait(&e->cv_req, &e->mu);
    int r = req_get(e);
    uint64_t seed = e->req_seed;
    int has_cmd = e->req_has_cmd;
    double cmd[2] = {e->req_cmd[0], e->req_cmd[1]};
    req_set(e, REQ_NONE);
    pthread_mutex_unlock(&e->mu);
    if (r == REQ_QUIT) break;
    if (r == REQ_ACTION) { publish(e, GAIT_E_STATE, NULL, NULL); continue; }  /* no episode */
    run_episode(e, seed, has_cmd, cmd);
  }
  return NULL;
}

/* --- the caller's side ------------------------------------------------------------------------------ */

static void post(gait_env *e, int req) {
  pthread_mutex_lock(&e->mu);
  req_set(e, req);
  e->resp_ready = 0;
  pthread_cond_signal(&e->cv_req);
  pthread_mutex_unlock(&e->mu);
}

static int wait_response(gait_env *e, double *obs, gait_env_info *info) {
  pthread_mutex_lock(&e->mu);
  while (!e->resp_ready) pthread_cond_wait(&e->cv_resp, &e->mu);
  e->resp_ready = 0;
  int rc = e->resp_rc;
  if (!rc && obs) memcpy(obs, e->resp_obs, sizeof(double) * (size_t)e->obs_dim);
  if (!rc && info) *info = e->resp_info;
  pthread_mutex_unlock(&e->mu);
  return rc;
}

static int env_post_reset(gait_env *e, uint64_t seed, const double cmd[2]) {
  if (cmd && (!isfinite(cmd[0]) || !isfinite(cmd[1]))) return GAIT_E_NONFINITE;
  pthread_mutex_lock(&e->mu);
  e->req_seed = seed;
  e->req_has_cmd = cmd != NULL;
  if (cmd) { e->req_cmd[0] = cmd[0]; e->req_cmd[1] = cmd[1]; }
  pthread_mutex_unlock(&e->mu);
  post(e, REQ_RESET);
  return GAIT_OK;
}

static void env_post_action(gait_env *e, const double a[4]) {
  pthread_mutex_lock(&e->mu);
  memcpy(e->req_action, a, sizeof e->req_action);
  pthread_mutex_unlock(&e->mu);
  post(e, REQ_ACTION);
}

int gait_env_make(const gait_env_config *cfg, gait_env **out, char *err, int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  gait_env_config c;
  if (cfg) c = *cfg; else gait_env_config_default(&c);
  int bad = c.max_steps < 1 || !(c.vx_max >= c.vx_min) || !(c.vy_max >= c.vy_min) || !(c.init_q_std >= 0) ||
            !(c.init_v_std >= 0) || !(c.cmd_change_prob >= 0 && c.cmd_change_prob <= 1);
  for (int k = 0; k < 4; k++) bad |= !(c.action_bound[k] > 0);
  bad |= !(c.wait_spin_us >= 0 && c.wait_spin_us <= 1e6);
  if (bad) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "bad environment configuration");
    return GAIT_E_INVAL;
  }
  gait_env *e = calloc(1, sizeof *e);
  if (!e) return GAIT_E_NOMEM;
  e->cfg = c;
  int rc = gait_net_find(GAIT_NET_ENCODER, c.latent_n, &e->encoder);
  if (rc) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "no encoder for latent size %d", c.latent_n);
    free(e);
    return rc;
  }
  e->obs_dim = GAIT_POLICY_IN(c.latent_n);
  gait_config gc;
  gait_config_default(&gc);
  gc.model_path = c.model_path;
  gc.planner = GAIT_PLANNER_ALIP;  /* the hook replaces it; no trained policy is needed to train one */
  gc.latent_n = c.latent_n;
  if ((rc = gait_model_load(&gc, &e->gm, err, errlen)) ||
      (rc = gait_plant_make(gait_model_config(e->gm)->model_path, &e->plant, err, errlen))) {
    gait_env_free(e);
    return rc;
  }
  if ((rc = gait_data_make(e->gm, &e->gd))) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "gait_data_make: %s (QP workspaces in use?)", gait_strerror(rc));
    gait_env_free(e);
    return rc;
  }
  gait_set_planner_hook(e->gd, env_plan, e);
  gait_alip_params_default(&e->alip);
  e->alip.step_width = gait_model_config(e->gm)->step_width;
  pthread_mutex_init(&e->mu, NULL);
  pthread_cond_init(&e->cv_req, NULL);
  pthread_cond_init(&e->cv_resp, NULL);
  if (pthread_create(&e->thread, NULL, env_thread, e)) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "cannot start the environment's thread");
    gait_env_free(e);
    return GAIT_E_NOMEM;
  }
  e->thread_ok = 1;
  *out = e;
  return GAIT_OK;
}

void gait_env_free(gait_env *e) {
  if (!e) return;
  if (e->thread_ok) {
    post(e, REQ_QUIT);
    pthread_join(e->thread, NULL);
    pthread_cond_destroy(&e->cv_req);
    pthread_cond_destroy(&e->cv_resp);
    pthread_mutex_destroy(&e->mu);
  }
  gait_data_free(e->gd);
  gait_plant_free(e->plant);
  gait_model_free(e->gm);
  free(e);
}

int gait_env_obs_dim(const gait_env *e) { return e ? e->obs_dim : 0; }

int gait_env_reset(gait_env *e, uint64_t seed, const double cmd[2], double *obs, gait_env_info *info) {
  if (!e || !obs) return GAIT_E_INVAL;
  int rc = env_post_reset(e, seed, cmd);
  if (rc) return rc;
  gait_env_info tmp;
  return wait_response(e, obs, info ? info : &tmp);
}

int gait_env_step(gait_env *e, const double a[4], double *obs, gait_env_info *info) {
  if (!e || !a || !obs) return GAIT_E_INVAL;
  env_post_action(e, a);
  gait_env_info tmp;
  return wait_response(e, obs, info ? info : &tmp);
}

int gait_env_set_command(gait_env *e, const double cmd[2]) {
  if (!e || !cmd) return GAIT_E_INVAL;
  if (!isfinite(cmd[0]) || !isfinite(cmd[1])) return GAIT_E_NONFINITE;
  pthread_mutex_lock(&e->mu);
  e->req_override[0] = cmd[0];
  e->req_override[1] = cmd[1];
  e->req_has_override = 1;
  pthread_mutex_unlock(&e->mu);
  return GAIT_OK;
}

/* --- batches -------------------------------------------------------------------------------------- */

#define ENVS_MAX 64
struct gait_envs {
  int n, obs_dim;
  gait_env *env[ENVS_MAX];
  uint64_t next_seed[ENVS_MAX];
};

int gait_envs_make(const gait_env_config *cfg, int n, gait_envs **out, char *err, int errlen) {
  if (!out || n < 1 || n > ENVS_MAX) return GAIT_E_INVAL;
  *out = NULL;
  gait_envs *v = calloc(1, sizeof *v);
  if (!v) return GAIT_E_NOMEM;
  gait_env_config c;
  if (cfg) c = *cfg; else gait_env_config_default(&c);
  /* more environments than cores: a polling thread would take a core from one still computing
   * (measured: 4 threads on 2 cores ran slower with polling, 2 on 2 faster) */
  long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
  if (ncpu > 0 && n > ncpu) c.wait_spin_us = 0;
  for (int i = 0; i < n; i++) {
    int rc = gait_env_make(&c, &v->env[i], err, errlen);
    if (rc) { gait_envs_free(v); return rc; }
    v->n = i + 1;
  }
  v->obs_dim = v->env[0]->obs_dim;
  *out = v;
  return GAIT_OK;
}

void gait_envs_free(gait_envs *v) {
  if (!v) return;
  for (int i = 0; i < v->n; i++) gait_env_free(v->env[i]);
  free(v);
}

int gait_envs_count(const gait_envs *v) { return v ? v->n : 0; }

int gait_envs_reset(gait_envs *v, uint64_t seed, double *obs, double *expert) {
  if (!v || !obs) return GAIT_E_INVAL;
  for (int i = 0; i < v->n; i++) {
    v->next_seed[i] = seed + (uint64_t)i;
    env_post_reset(v->env[i], v->next_seed[i], NULL);
  }
  int rc = GAIT_OK;
  gait_env_info tmp;
  for (int i = 0; i < v->n; i++) {
    int r = wait_response(v->env[i], obs + (size_t)i * v->obs_dim, &tmp);
    if (r && !rc) rc = r;
    if (expert) memcpy(expert + 4 * i, tmp.expert, sizeof tmp.expert);
    v->next_seed[i] += (uint64_t)v->n;
  }
  return rc;
}

int gait_envs_step(gait_envs *v, const double *actions, double *obs, double *expert, double *final_obs,
                   double *reward, int *done, gait_env_info *info) {
  if (!v || !actions || !obs || !reward || !done) return GAIT_E_INVAL;
  const int d = v->obs_dim;
  for (int i = 0; i < v->n; i++) env_post_action(v->env[i], actions + 4 * i);
  int rc = GAIT_OK;
  for (int i = 0; i < v->n; i++) {
    gait_env_info inf;
    double *o = obs + (size_t)i * d;
    int r = wait_response(v->env[i], o, &inf);
    if (r) { memset(&inf, 0, sizeof inf); inf.done = inf.fell = 1; inf.error = r; if (!rc) rc = r; }
    reward[i] = inf.reward;
    done[i] = inf.done;
    if (final_obs) memcpy(final_obs + (size_t)i * d, o, sizeof(double) * (size_t)d);
    if (info) info[i] = inf;
    if (expert) memcpy(expert + 4 * i, inf.expert, sizeof inf.expert);
    if (inf.done) {
      env_post_reset(v->env[i], v->next_seed[i], NULL);
      v->next_seed[i] += (uint64_t)v->n;
    }
  }
  gait_env_info tmp;
  for (int i = 0; i < v->n; i++)
    if (done[i]) {
      int r = wait_response(v->env[i], obs + (size_t)i * d, &tmp);
      if (r && !rc) rc = r;
      if (expert) memcpy(expert + 4 * i, tmp.expert, sizeof tmp.expert);
    }
  return rc;
}
