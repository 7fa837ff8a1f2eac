/* The training environment (gait/env.h) and the latent planner (gait/latent.h): each reward term,
 * the termination test, same seed -> same trajectory, different seed -> different, truncation, no
 * allocation in step, the refusal of untrained policies, gait_latent_plan against its parts, and
 * the environment's tick on the plant's MuJoCo stages (gait_tick_plant) against gait_tick, and the
 * per-episode randomisation (config.rand): each draw within its range and acting on the plant, the
 * curriculum's scale 0 as the nominal world, and the default configuration against a recorded
 * trajectory. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <mujoco/mujoco.h>
#include "tsc_pattern.h"  /* TSC_QP_NWORK: the build's QP workspaces */
#include "gait/env.h"
#include "gait/gait.h"
#include "gait/plant.h"
#include "testlib.h"

#define STEPS 40

static void test_reward_terms(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  CHECK(c.w_v == 0.6 && c.w_L == 0.3 && c.w_a == 0.1, "paper's weights");
  const double zero2[2] = {0, 0}, zero3[3] = {0, 0, 0}, zero4[4] = {0, 0, 0, 0};
  double t[3];
  /* all errors zero: every term 1, reward the sum of the weights */
  CHECK_NEAR(gait_env_reward(&c, zero2, zero2, zero3, zero4, zero4, t), 1.0, 1e-12);
  CHECK_NEAR(t[0], 1.0, 0); CHECK_NEAR(t[1], 1.0, 0); CHECK_NEAR(t[2], 1.0, 0);
  /* velocity term alone: |vbar - vd|^2 = 0.3^2 + 0.4^2 = 0.25 */
  const double vb[2] = {1.0, 0.1}, vd[2] = {0.7, -0.3};
  double r = gait_env_reward(&c, vb, vd, zero3, zero4, zero4, t);
  CHECK_NEAR(t[0], exp(-0.25), 1e-12); CHECK_NEAR(t[1], 1.0, 0); CHECK_NEAR(t[2], 1.0, 0);
  CHECK_NEAR(r, 0.6 * exp(-0.25) + 0.4, 1e-12);
  /* angular momentum term alone: |L|^2 = 1 + 4 + 4 = 9 (all three components count) */
  const double L[3] = {1, -2, 2};
  r = gait_env_reward(&c, zero2, zero2, L, zero4, zero4, t);
  CHECK_NEAR(t[1], exp(-9.0), 1e-15); CHECK_NEAR(t[0], 1.0, 0);
  CHECK_NEAR(r, 0.6 + 0.3 * exp(-9.0) + 0.1, 1e-12);
  /* action-change term alone: |a - a_prev|^2 = 0.01 + 0.04 + 0.09 + 0.16 = 0.3 */
  const double a[4] = {0.3, -0.1, 0.5, 0.2}, ap[4] = {0.2, 0.1, 0.2, -0.2};
  r = gait_env_reward(&c, zero2, zero2, zero3, a, ap, t);
  CHECK_NEAR(t[2], exp(-0.3), 1e-12);
  CHECK_NEAR(r, 0.9 + 0.1 * exp(-0.3), 1e-12);
  /* the weights are the config's */
  c.w_v = 1; c.w_L = 0; c.w_a = 0;
  CHECK_NEAR(gait_env_reward(&c, vb, vd, L, a, ap, NULL), exp(-0.25), 1e-12);
  /* v_sigma scales the velocity error: 0.25 / 0.5^2 = 1 */
  CHECK(c.v_sigma == 1.0, "paper's velocity width 1 m/s");
  c.v_sigma = 0.5;
  CHECK_NEAR(gait_env_reward(&c, vb, vd, L, a, ap, t), exp(-1.0), 1e-12);
  CHECK_NEAR(t[1], exp(-9.0), 1e-15);
}

static void quat_rpy(double roll, double pitch, double q[4]) {
  double cr = cos(roll / 2), sr = sin(roll / 2), cp = cos(pitch / 2), sp = sin(pitch / 2);
  q[0] = cr * cp; q[1] = sr * cp; q[2] = cr * sp; q[3] = -sr * sp;
}

static void test_fallen(void) {
  double q[7] = {0, 0, 1.0, 1, 0, 0, 0};
  CHECK(!gait_fall_test(q, 0.0), "upright at 1 m");
  q[2] = 0.79;
  CHECK(gait_fall_test(q, 0.0), "base below 0.8 m");
  q[2] = 0.81;
  CHECK(!gait_fall_test(q, 0.0), "base above 0.8 m");
  quat_rpy(0, 0.95, q + 3);
  CHECK(!gait_fall_test(q, 0.0), "pitch 0.95 rad");
  quat_rpy(0, 1.05, q + 3);
  CHECK(gait_fall_test(q, 0.0), "pitch 1.05 rad");
  quat_rpy(-1.05, 0, q + 3);
  CHECK(gait_fall_test(q, 0.0), "roll -1.05 rad");
  quat_rpy(0.9, 0, q + 3);
  CHECK(!gait_fall_test(q, 0.0), "roll 0.9 rad");
  q[3] = 1; q[4] = q[5] = q[6] = 0;
  q[2] = 1.2;
  CHECK(gait_fall_test(q, 0.5) == GAIT_FELL_LOW, "0.7 m above ground at 0.5 m");
  CHECK(gait_fall_test(q, -0.3) == GAIT_UPRIGHT, "1.5 m above ground at -0.3 m");
}

typedef struct {
  double obs[STEPS + 1][GAIT_ENV_OBS_MAX], rew[STEPS], base[STEPS][3];
  int done_at;
} traj;

/* ALIP's own action at each step (a walking gait), with a seeded perturbation */
static int rollout(gait_env *e, uint64_t seed, traj *tr, long *allocs) {
  gait_env_info info;
  memset(tr, 0, sizeof *tr);
  tr->done_at = -1;
  const double cmd[2] = {0.4, 0.0};
  int rc = gait_env_reset(e, seed, cmd, tr->obs[0], &info);
  if (rc) return rc;
  double a[4];
  if (allocs) alloc_count_begin();
  for (int k = 0; k < STEPS; k++) {
    for (int i = 0; i < 4; i++) a[i] = info.expert[i] + 0.01 * sin(1.7 * k + i);
    if ((rc = gait_env_step(e, a, tr->obs[k + 1], &info))) break;
    tr->rew[k] = info.reward;
    memcpy(tr->base[k], info.base, sizeof info.base);
    if (info.done) { tr->done_at = k; break; }
  }
  if (allocs) *allocs = alloc_count_end();
  return rc;
}

static void test_determinism(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  c.cmd_change_prob = 0.2;  /* command changes inside the window are part of what must repeat */
  char err[600] = "";
  gait_env *e1 = NULL, *e2 = NULL;
  int rc = gait_env_make(&c, &e1, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  rc |= gait_env_make(&c, &e2, err, sizeof err);
  CHECK(rc == GAIT_OK, "second gait_env_make: %s", err);
  if (rc) { gait_env_free(e1); gait_env_free(e2); return; }
  CHECK(gait_env_obs_dim(e1) == 10, "obs dim N + 8 = 10, got %d", gait_env_obs_dim(e1));
  double obs[GAIT_ENV_OBS_MAX], a[4] = {0, 0, 0, 0};
  CHECK(gait_env_step(e1, a, obs, NULL) == GAIT_E_STATE, "step before reset refused");

  static traj t1, t2, t3;
  long allocs = -1;
  CHECK(rollout(e1, 7, &t1, &allocs) == GAIT_OK, "rollout 1");
  CHECK(rollout(e2, 7, &t2, NULL) == GAIT_OK, "rollout 2 (another environment, same seed)");
  CHECK(t1.done_at < 0, "walked %d steps without falling (fell at %d)", STEPS, t1.done_at);
  CHECK(allocs == 0, "%ld heap allocations in %d steps", allocs, STEPS);
  CHECK(!memcmp(&t1, &t2, sizeof t1), "same seed, same actions: identical trajectory");
  double moved = t1.base[STEPS - 1][0] - t1.base[0][0];
  CHECK(moved > 0.1, "the robot moved forward %.3f m in %d steps", moved, STEPS);
  /* used environments with the same history again agree (a reset mid-episode included), and a
   * used one repeats its fresh self: the reset also resets the QP solver's adapted rho */
  static traj t4, t5;
  CHECK(rollout(e1, 9, &t3, NULL) == GAIT_OK && rollout(e2, 9, &t4, NULL) == GAIT_OK, "rollouts 3, 4");
  CHECK(!memcmp(&t3, &t4, sizeof t3), "same history, same seed: identical trajectory");
  CHECK(rollout(e1, 7, &t5, NULL) == GAIT_OK, "rollout 7 again on the used environment");
  CHECK(!memcmp(&t1, &t5, sizeof t1), "a used environment reset to seed 7 repeats the fresh one");
  CHECK(rollout(e2, 8, &t3, NULL) == GAIT_OK, "rollout 5");
  CHECK(memcmp(t1.base, t3.base, sizeof t1.base) != 0, "another seed: another trajectory");
  double s = 0;
  for (int k = 0; k < STEPS; k++) s += t1.rew[k];
  CHECK(s > 0 && s <= STEPS, "rewards in (0, 1] per step: sum %.3f", s);
  gait_env_free(e1);
  gait_env_free(e2);
}

static void test_truncation_and_batch(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  c.max_steps = 5;
  char err[600] = "";
  gait_envs *v = NULL;
  int rc = gait_envs_make(&c, 2, &v, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_envs_make: %s", err);
  if (rc) return;
  double obs[2 * GAIT_ENV_OBS_MAX], fin[2 * GAIT_ENV_OBS_MAX], ex[8], rew[2];
  int done[2];
  gait_env_info info[2];
  CHECK(gait_envs_reset(v, 3, obs, ex) == GAIT_OK, "batch reset");
  int ended = -1;
  for (int k = 0; k < 6 && ended < 0; k++) {
    CHECK(gait_envs_step(v, ex, obs, ex, fin, rew, done, info) == GAIT_OK, "batch step %d", k);
    if (done[0] || done[1]) ended = k;
  }
  CHECK(ended == 4, "episodes of max_steps = 5 end at the 5th step (ended at %d)", ended);
  CHECK(done[0] && done[1] && info[0].truncated && info[1].truncated && !info[0].fell, "truncated, not fallen");
  CHECK(info[0].steps == 5, "5 steps counted, got %ld", info[0].steps);
  /* obs is the new episode's first state (a_prev = 0); fin the old one's last (a_prev = its action) */
  CHECK(obs[6] == 0 && obs[7] == 0 && obs[8] == 0 && obs[9] == 0, "restarted: a_prev = 0");
  CHECK(fin[6] != 0 || fin[7] != 0, "final observation carries the last action");
  /* the restarted episode takes actions again */
  CHECK(gait_envs_step(v, ex, obs, ex, fin, rew, done, info) == GAIT_OK && !done[0] && info[0].steps == 1,
        "new episode after truncation (steps %ld)", info[0].steps);
  gait_envs_free(v);
}

/* vx_weights: drawn commands fall only in weighted bins; bad weights are refused */
static void test_vx_weights(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  c.cmd_change_prob = 1;  /* a new command at every step */
  const double width = (c.vx_max - c.vx_min) / GAIT_ENV_VX_BINS;
  c.vx_weights[1] = -1;
  char err[600] = "";
  gait_env *e = NULL;
  CHECK(gait_env_make(&c, &e, err, sizeof err) == GAIT_E_INVAL && !e, "a negative weight is refused");
  c.vx_weights[1] = 0;
  c.vx_weights[2] = 1; c.vx_weights[6] = 3;
  int rc = gait_env_make(&c, &e, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  if (rc) return;
  double obs[GAIT_ENV_OBS_MAX];
  gait_env_info info;
  CHECK(gait_env_reset(e, 5, NULL, obs, &info) == GAIT_OK, "reset");
  int in2 = 0, in6 = 0, other = 0;
  for (int k = 0; k < 60; k++) {
    double a[4];
    memcpy(a, info.expert, sizeof a);
    if (info.done ? gait_env_reset(e, 100 + (uint64_t)k, NULL, obs, &info) : gait_env_step(e, a, obs, &info)) break;
    const int b = (int)floor((info.cmd[0] - c.vx_min) / width);
    in2 += b == 2; in6 += b == 6; other += b != 2 && b != 6;
  }
  CHECK(in2 + in6 + other == 60, "60 commands drawn (%d)", in2 + in6 + other);
  CHECK(other == 0 && in2 > 3 && in6 > in2, "commands in bins 2 / 6 / others: %d / %d / %d (weights 1 : 3)", in2, in6,
        other);
  const double bad[GAIT_ENV_VX_BINS] = {0, NAN, 0, 0, 0, 0, 0, 0}, one[GAIT_ENV_VX_BINS] = {0, 0, 0, 0, 0, 0, 0, 1};
  CHECK(gait_env_set_vx_weights(e, bad) == GAIT_E_INVAL, "a NaN weight is refused");
  CHECK(gait_env_set_vx_weights(e, one) == GAIT_OK, "set_vx_weights");
  other = 0;
  for (int k = 0; k < 10; k++) {
    double a[4];
    memcpy(a, info.expert, sizeof a);
    if (info.done ? gait_env_reset(e, 200 + (uint64_t)k, NULL, obs, &info) : gait_env_step(e, a, obs, &info)) break;
    other += info.cmd[0] < c.vx_max - width - 1e-12;
  }
  CHECK(other == 0, "after set_vx_weights, %d commands outside the last bin", other);
  gait_env_free(e);
}

/* init_alip_steps: episodes start after an ALIP warm-up at the command; a warm-up that falls is
 * started again standing; the privileged state comes with each observation. */
static void test_alip_start(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  c.init_alip_steps = -1;
  char err[600] = "";
  gait_env *e = NULL;
  CHECK(gait_env_make(&c, &e, err, sizeof err) == GAIT_E_INVAL && !e, "negative init_alip_steps refused");
  c.init_alip_steps = 100;
  int rc = gait_env_make(&c, &e, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  if (rc) return;
  double obs[GAIT_ENV_OBS_MAX], obs2[GAIT_ENV_OBS_MAX], priv[GAIT_ENV_PRIV_DIM];
  gait_env_info info;
  const double back[2] = {-0.6, 0};
  int moving = 0;
  for (uint64_t seed = 0; seed < 6; seed++) {
    CHECK(gait_env_reset(e, seed, back, obs, &info) == GAIT_OK, "reset %d", (int)seed);
    CHECK(info.steps == 0 && info.reward == 0, "the warm-up's steps are not the caller's");
    if (info.t > 0.6) {
      moving++;
      CHECK(info.vbar[0] < -0.25, "after %.2f s of ALIP at -0.6 m/s, vbar %.3f", info.t, info.vbar[0]);
      CHECK(obs[2 + 4] != 0 || obs[2 + 5] != 0, "a_prev is ALIP's last action, not 0");
    }
    CHECK(gait_env_priv(e, priv) == GAIT_OK && priv[GAIT_NX] >= 0 && priv[GAIT_NX] <= 1.0001 &&
          fabs(fabs(priv[GAIT_NX + 1]) - 1) < 1e-12 && fabs(priv[2] - 1) < 0.15,
          "privileged state: phase %.3f, stance %g, base height over the foot %.3f", priv[GAIT_NX], priv[GAIT_NX + 1], priv[2]);
    double a[4];
    memcpy(a, info.expert, sizeof a);
    CHECK(gait_env_step(e, a, obs, &info) == GAIT_OK && info.steps == 1 && !info.done, "first step");
  }
  CHECK(moving >= 3, "%d of 6 warm-ups longer than 0.6 s (U{0..100} steps)", moving);
  CHECK(gait_env_reset(e, 4, back, obs, &info) == GAIT_OK && gait_env_reset(e, 4, back, obs2, &info) == GAIT_OK &&
        !memcmp(obs, obs2, sizeof(double) * 10), "same seed, same warm-up");
  gait_env_free(e);
  /* at 3 m/s ALIP falls in a long warm-up: the episode starts standing instead */
  c.init_alip_steps = 400;
  CHECK(gait_env_make(&c, &e, err, sizeof err) == GAIT_OK, "gait_env_make: %s", err);
  const double fast[2] = {3.0, 0};
  int standing = 0;
  for (uint64_t seed = 0; seed < 3; seed++) {
    CHECK(gait_env_reset(e, seed, fast, obs, &info) == GAIT_OK, "reset at 3 m/s");
    if (info.t == 0) {
      standing++;
      CHECK(obs[6] == 0 && obs[7] == 0 && obs[8] == 0 && obs[9] == 0, "standing restart: a_prev = 0");
      double a[4];
      memcpy(a, info.expert, sizeof a);
      CHECK(gait_env_step(e, a, obs, &info) == GAIT_OK && info.steps == 1, "steps after the restart");
    }
  }
  CHECK(standing >= 1, "a fallen warm-up restarted standing (%d of 3)", standing);
  gait_env_free(e);
}

/* w_clamp takes w_clamp off a step's reward for each landing target the controller moved during it
 * (info.target_clamps' increase over the step) and changes nothing else */
static void test_clamp_penalty(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  CHECK(c.w_clamp == 0, "the paper's reward has no clamp penalty");
  c.w_clamp = -0.1;
  char err[600] = "";
  gait_env *e0 = NULL, *e1 = NULL;
  CHECK(gait_env_make(&c, &e1, err, sizeof err) == GAIT_E_INVAL && !e1, "negative w_clamp refused");
  c.w_clamp = 0;
  int rc = gait_env_make(&c, &e0, err, sizeof err);
  c.w_clamp = 0.25;
  rc |= gait_env_make(&c, &e1, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  if (rc) { gait_env_free(e0); gait_env_free(e1); return; }
  double o0[GAIT_ENV_OBS_MAX], o1[GAIT_ENV_OBS_MAX];
  gait_env_info i0, i1;
  const double cmd[2] = {0.3, 0};
  CHECK(gait_env_reset(e0, 3, cmd, o0, &i0) == GAIT_OK && gait_env_reset(e1, 3, cmd, o1, &i1) == GAIT_OK, "resets");
  long prev = 0, clamped_steps = 0, penalised = 0;
  for (int k = 0; k < STEPS; k++) {
    double a[4];
    memcpy(a, i0.expert, sizeof a);
    if (k % 10 >= 4 && k % 10 < 7) a[1] = -0.05;  /* a landing point across the stance foot */
    if (gait_env_step(e0, a, o0, &i0) || gait_env_step(e1, a, o1, &i1)) { CHECK(0, "step %d", k); break; }
    CHECK(!memcmp(o0, o1, sizeof(double) * 10) && i0.target_clamps == i1.target_clamps &&
          !memcmp(i0.base, i1.base, sizeof i0.base), "step %d: the penalty changes only the reward", k);
    const long d = i0.target_clamps - prev;
    prev = i0.target_clamps;
    if (i0.done) break;
    clamped_steps += d > 0;
    penalised += i0.reward - i1.reward > 0.2;
    CHECK_NEAR(i0.reward - i1.reward, 0.25 * (double)d, 1e-12);
  }
  CHECK(clamped_steps >= 3, "%ld steps with a clamped landing target", clamped_steps);
  CHECK(penalised == clamped_steps, "every clamped step penalised (%ld of %ld)", penalised, clamped_steps);
  gait_env_free(e0);
  gait_env_free(e1);
}

/* height_min..height_max: the commanded base height ramps at height_rate to a drawn goal, and the
 * controller follows it; bad ranges are refused */
static void test_height_commands(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  CHECK(c.height_min == 0 && c.height_max == 0 && c.height_rate == 0.1, "the paper's fixed height by default");
  char err[600] = "";
  gait_env *e = NULL;
  const double bad[][3] = {{0, 0.9, 0.1}, {0.9, 0.85, 0.1}, {0.4, 0.9, 0.1}, {0.9, 1.4, 0.1}, {0.85, 0.9, 0}};
  for (int i = 0; i < 5; i++) {
    c.height_min = bad[i][0]; c.height_max = bad[i][1]; c.height_rate = bad[i][2];
    CHECK(gait_env_make(&c, &e, err, sizeof err) == GAIT_E_INVAL && !e, "bad height range %d refused", i);
  }
  c.height_min = c.height_max = 0.85;  /* a single goal: the ramp 1.0 -> 0.85 m takes 1.5 s */
  c.height_rate = 0.1;
  c.cmd_change_prob = 0;
  int rc = gait_env_make(&c, &e, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  if (rc) return;
  double obs[GAIT_ENV_OBS_MAX];
  gait_env_info info;
  const double cmd[2] = {0.3, 0};
  CHECK(gait_env_reset(e, 1, cmd, obs, &info) == GAIT_OK, "reset");
  double z_half = 0, z_end = 0;
  for (int k = 0; k < 150 && !info.done; k++) {
    double a[4];
    memcpy(a, info.expert, sizeof a);
    CHECK(gait_env_step(e, a, obs, &info) == GAIT_OK, "step %d", k);
    if (k == 37) z_half = info.base[2];  /* 0.76 s: a goal of about 0.92 m */
    z_end = info.base[2];
  }
  CHECK(!info.done, "walked 3 s while lowering the base (fell at step %ld)", info.steps);
  CHECK(z_half < 0.96 && z_half > 0.88, "base at %.3f m half-way down the ramp", z_half);
  CHECK(fabs(z_end - 0.85) < 0.03, "base at %.3f m after the ramp to 0.85 m", z_end);
  gait_env_free(e);
}

static void test_latent_planner(void) {
  gait_latent lp;
  char err[600] = "";
  CHECK(gait_latent_init(&lp, 3, 1, err, sizeof err) == GAIT_E_INVAL, "N = 3 refused");
  /* an untrained policy header: refused unless allowed (policy_n8 stays untrained in this project
   * unless an N = 8 policy is trained; the check adapts to the header) */
  const gait_net *p8 = NULL;
  CHECK(gait_net_find(GAIT_NET_POLICY, 8, &p8) == GAIT_OK, "policy_n8 registered");
  int rc = gait_latent_init(&lp, 8, 0, err, sizeof err);
  if (p8 && !p8->trained) {
    CHECK(rc == GAIT_E_UNTRAINED && strstr(err, "untrained"), "untrained policy refused: rc %d '%s'", rc, err);
    gait_config cfg;
    gait_config_default(&cfg);
    cfg.planner = GAIT_PLANNER_LATENT;
    cfg.latent_n = 8;
    gait_model *gm = NULL;
    rc = gait_model_load(&cfg, &gm, err, sizeof err);
    CHECK(rc == GAIT_E_UNTRAINED && gm == NULL && strstr(err, "policy_n8"), "gait_model_load refuses: %d '%s'", rc, err);
    cfg.allow_untrained = 1;
    rc = gait_model_load(&cfg, &gm, err, sizeof err);
    CHECK(rc == GAIT_OK, "allow_untrained loads: %s", err);
    gait_model_free(gm);
  }
  CHECK(gait_latent_init(&lp, 2, 1, err, sizeof err) == GAIT_OK, "init N = 2 (allowed): %s", err);
  /* gait_latent_plan = policy(encoder(x), heading-frame errors, a_prev), lateral parts mirrored by
   * the swing side (left stance: the right foot swings, y counts towards -y) */
  gait_planner_input in;
  memset(&in, 0, sizeof in);
  for (int i = 0; i < GAIT_NX; i++) in.x[i] = 0.1 * sin(0.3 * i);
  in.yaw = 0.5;
  in.vbar[0] = 0.6; in.vbar[1] = 0.1;
  in.cmd_v[0] = 0.8; in.cmd_v[1] = -0.1;
  for (int i = 0; i < 4; i++) in.a_prev[i] = 0.05 * (i + 1);
  in.stance = GAIT_LEFT;
  double a[4], s[10], z[2], out[4];
  CHECK(gait_latent_plan(&lp, &in, a) == GAIT_OK, "plan");
  CHECK(gait_net_forward_d(lp.encoder, in.x, z) == GAIT_OK, "encoder");
  CHECK(gait_latent_state(lp.encoder, &in, s) == GAIT_OK, "state");
  CHECK_NEAR(s[0], z[0], 0); CHECK_NEAR(s[1], z[1], 0);
  const double c = cos(0.5), sn = sin(0.5);
  CHECK_NEAR(s[2], c * -0.2 + sn * 0.2, 1e-12);  /* e_vbar in the heading frame */
  CHECK_NEAR(s[3], -(-sn * -0.2 + c * 0.2), 1e-12);
  CHECK_NEAR(s[4], c * 0.8 + sn * -0.1, 1e-12);   /* v^d in the heading frame */
  CHECK_NEAR(s[5], -(-sn * 0.8 + c * -0.1), 1e-12);
  const double up[4] = {0.05, -0.10, 0.15, -0.20};
  for (int i = 0; i < 4; i++) CHECK_NEAR(s[6 + i], up[i], 1e-15);
  CHECK(gait_net_forward_d(lp.policy, s, out) == GAIT_OK, "policy");
  CHECK_NEAR(a[0], out[0], 0);
  CHECK_NEAR(a[1], -out[1], 0);
  CHECK_NEAR(a[2], out[2], 0);
  CHECK_NEAR(a[3], -out[3], 0);
  double u[4], a2[4], s2[10];
  CHECK(gait_latent_from_action(&in, a, u) == GAIT_OK, "from_action");
  for (int i = 0; i < 4; i++) CHECK_NEAR(u[i], out[i], 0);
  in.stance = GAIT_RIGHT;  /* the left foot swings: the heading frame as it is */
  CHECK(gait_latent_to_action(&in, out, a2) == GAIT_OK, "to_action, right stance");
  for (int i = 0; i < 4; i++) CHECK_NEAR(a2[i], out[i], 0);
  CHECK(gait_latent_state(lp.encoder, &in, s2) == GAIT_OK, "state, right stance");
  CHECK_NEAR(s2[3], -s[3], 1e-15); CHECK_NEAR(s2[5], -s[5], 1e-15);
  for (int i = 0; i < 4; i++) CHECK_NEAR(s2[6 + i], in.a_prev[i], 0);
  in.stance = 7;
  CHECK(gait_latent_to_action(&in, out, a2) == GAIT_E_INVAL, "no such stance");
  CHECK(gait_latent_state(lp.encoder, &in, s2) == GAIT_E_INVAL, "no such stance (state)");
  in.stance = GAIT_LEFT;
  in.x[3] = NAN;
  CHECK(gait_latent_plan(&lp, &in, a) == GAIT_E_NONFINITE, "NaN features refused");
}

/* Walks 1.5 s at 0.6 m/s on a plant; per tick the torques and the plant's state after the step.
 * staged 0: gait_plant_state + gait_tick; 1: gait_plant_prepare + gait_tick_plant; 2:
 * gait_plant_prepare + gait_plant_state + gait_tick. */
#define STAGED_TICKS 1500
typedef struct { double tau[STAGED_TICKS][GAIT_NU], qpos[STAGED_TICKS][GAIT_NQ], qvel[STAGED_TICKS][GAIT_NV]; int iters; } staged_run;

static int walk_plant(const gait_model *gm, const char *plant_model, int staged, staged_run *r) {
  char err[600] = "";
  gait_plant *p = NULL;
  gait_data *gd = NULL;
  int rc = gait_plant_make(plant_model, &p, err, sizeof err);
  if (!rc) rc = gait_data_make(gm, &gd);
  gait_state s;
  double q0[GAIT_NQ];
  if (!rc) rc = gait_stand_pose(gm, q0);
  if (!rc) rc = gait_plant_reset(p, q0, NULL);
  if (!rc) rc = gait_plant_state(p, &s);
  if (!rc) rc = gait_reset(gm, gd, &s);
  memset(r, 0, sizeof *r);
  const gait_command cmd = {GAIT_MODE_WALK, 0.6, 0.0, 0, 0};
  gait_output out;
  for (int k = 0; k < STAGED_TICKS && !rc; k++) {
    if (staged == 2) {
      rc = gait_plant_prepare(p);
      if (!rc) rc = gait_plant_state(p, &s);
      if (!rc) rc = gait_tick(gm, gd, &s, &cmd, &out);
    } else if (staged) {
      rc = gait_plant_prepare(p);
      if (!rc) rc = gait_tick_plant(gm, gd, p, &cmd, &out);
    } else {
      rc = gait_plant_state(p, &s);
      if (!rc) rc = gait_tick(gm, gd, &s, &cmd, &out);
    }
    if (rc == GAIT_E_QP) rc = GAIT_OK;
    if (rc) break;
    memcpy(r->tau[k], out.tau, sizeof out.tau);
    r->iters += out.qp_iter;
    rc = gait_plant_set_torque(p, out.tau);
    if (!rc) rc = gait_plant_step(p, gait_model_config(gm)->tick_dt);
    if (!rc) { gait_plant_state(p, &s); memcpy(r->qpos[k], s.qpos, sizeof s.qpos); memcpy(r->qvel[k], s.qvel, sizeof s.qvel); }
  }
  gait_data_free(gd);
  gait_plant_free(p);
  return rc;
}

static void test_staged_tick(void) {
  gait_config cfg;
  gait_config_default(&cfg);  /* the deployed N = 2 policy plans (its features read the base quaternion) */
  char err[600] = "";
  gait_model *gm = NULL;
  int rc = gait_model_load(&cfg, &gm, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_model_load: %s", err);
  if (rc) return;
  static staged_run a, b, c;
  const char *path = gait_model_config(gm)->model_path;
  CHECK(walk_plant(gm, path, 0, &a) == GAIT_OK, "walk with gait_tick");
  CHECK(walk_plant(gm, path, 1, &b) == GAIT_OK, "walk with gait_tick_plant");
  CHECK(a.iters > STAGED_TICKS, "the QP iterated (%d iterations)", a.iters);
  CHECK(a.qpos[STAGED_TICKS - 1][0] > 0.5, "walked %.2f m", a.qpos[STAGED_TICKS - 1][0]);
  CHECK(!memcmp(&a, &b, sizeof a), "the plant's stages give gait_tick's torques and trajectory, bit for bit");
  /* MuJoCo's kinematics normalise the base quaternion in qpos: a prepared plant still reports the
   * state from before (what gait_tick on an unprepared plant sees) */
  CHECK(walk_plant(gm, path, 2, &b) == GAIT_OK, "walk with gait_plant_prepare + gait_tick");
  CHECK(!memcmp(&a, &b, sizeof a), "a prepared plant reports the unprepared plant's state");

  /* a plant whose model differs (one joint's armature): its stages must not stand in for the
   * controller's own, so gait_tick_plant still equals gait_tick on that plant */
  FILE *f = fopen(path, "rb");
  char *xml = NULL;
  long n = 0;
  if (f && !fseek(f, 0, SEEK_END) && (n = ftell(f)) > 0 && !fseek(f, 0, SEEK_SET) && (xml = calloc(1, (size_t)n + 1)))
    n = (long)fread(xml, 1, (size_t)n, f);
  if (f) fclose(f);
  char *hit = xml ? strstr(xml, "armature=\"0.1728\"") : NULL;
  CHECK(hit != NULL, "the model has the hip-roll armature 0.1728 to change");
  char tmp[] = "/tmp/test_env_model_XXXXXX";
  int fd = hit ? mkstemp(tmp) : -1;
  if (fd >= 0) {
    memcpy(hit, "armature=\"0.3000\"", 17);
    FILE *g = fdopen(fd, "wb");
    int ok = g && fwrite(xml, 1, (size_t)n, g) == (size_t)n;
    if (g) fclose(g);
    CHECK(ok, "write %s", tmp);
    CHECK(walk_plant(gm, tmp, 0, &c) == GAIT_OK && walk_plant(gm, tmp, 1, &b) == GAIT_OK, "walks on the other model");
    CHECK(memcmp(a.tau, c.tau, sizeof a.tau) != 0, "the other model walks differently");
    CHECK(!memcmp(&c, &b, sizeof c), "another plant model: gait_tick_plant falls back to the controller's own terms");
    unlink(tmp);
  }
  free(xml);
  gait_model_free(gm);
}

/* A batch's results do not depend on how many threads step it: 3 environments on 1 thread and on 3
 * threads (more than this machine's 2 CPUs), through episode ends (max_steps 7) and restarts. */
static void test_batch_threads(void) {
  enum { NE = 3, K = 20 };
  gait_env_config c;
  gait_env_config_default(&c);
  c.max_steps = 7;
  c.cmd_change_prob = 0.2;
  char err[600] = "";
  gait_envs *v[2] = {NULL, NULL};
  const int threads[2] = {1, NE};
  for (int j = 0; j < 2; j++) {
    c.threads = threads[j];
    int rc = gait_envs_make(&c, NE, &v[j], err, sizeof err);
    CHECK(rc == GAIT_OK, "gait_envs_make (%d threads): %s", threads[j], err);
    if (rc) { gait_envs_free(v[0]); return; }
    CHECK(gait_envs_threads(v[j]) == threads[j], "%d threads asked, %d used", threads[j], gait_envs_threads(v[j]));
  }
  static double obs[2][K][NE * GAIT_ENV_OBS_MAX], fin[2][K][NE * GAIT_ENV_OBS_MAX], rew[2][K][NE];
  static int done[2][K][NE];
  double ex[2][NE * 4], a[NE * 4];
  for (int j = 0; j < 2; j++) CHECK(gait_envs_reset(v[j], 11, obs[j][0], ex[j]) == GAIT_OK, "reset %d", j);
  int ends = 0;
  for (int k = 1; k < K; k++)
    for (int j = 0; j < 2; j++) {
      for (int i = 0; i < NE * 4; i++) a[i] = ex[j][i] + 0.05 * sin(0.7 * k + i);
      CHECK(gait_envs_step(v[j], a, obs[j][k], ex[j], fin[j][k], rew[j][k], done[j][k], NULL) == GAIT_OK,
            "step %d on %d threads", k, threads[j]);
      if (j == 0) for (int i = 0; i < NE; i++) ends += done[0][k][i];
    }
  CHECK(ends == 2 * NE, "each environment's 7-step episode ended twice in 19 steps (%d ends)", ends);
  CHECK(!memcmp(obs[0], obs[1], sizeof obs[0]) && !memcmp(fin[0], fin[1], sizeof fin[0]) &&
        !memcmp(rew[0], rew[1], sizeof rew[0]) && !memcmp(done[0], done[1], sizeof done[0]),
        "1 thread and %d threads: identical observations, rewards and episode ends", NE);
  c.threads = -1;
  gait_envs *bad = NULL;
  CHECK(gait_envs_make(&c, 1, &bad, err, sizeof err) == GAIT_E_INVAL && !bad, "negative thread count refused");
  gait_envs_free(v[0]);
  gait_envs_free(v[1]);
}

/* A batch has no size cap of its own: the build's QP workspaces (make TSC_NWORK=N) bound it. A batch of
 * far more environments than them (past any fixed array a batch might have) is refused as the
 * workspaces' limit (GAIT_E_NOMEM, the workspaces named), not as a bad count, and leaves nothing
 * claimed: a batch of all of them is made right after. */
static void test_batch_size_is_the_builds(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  char err[600] = "";
  gait_envs *v = NULL;
  const int many = TSC_QP_NWORK + 1000;
  int rc = gait_envs_make(&c, many, &v, err, sizeof err);
  CHECK(rc == GAIT_E_NOMEM && !v && strstr(err, "QP workspaces"),
        "%d environments on a build of %d workspaces: %s (%d)", many, TSC_QP_NWORK, err, rc);
  gait_envs_free(v);
  v = NULL;
  rc = gait_envs_make(&c, TSC_QP_NWORK, &v, err, sizeof err);
  CHECK(rc == GAIT_OK && gait_envs_count(v) == TSC_QP_NWORK, "a batch of all %d workspaces: %s", TSC_QP_NWORK, err);
  gait_envs_free(v);
}

/* The plant's world and MJCF from the configuration: a bad world is refused with its field named; a
 * perturbed world (masses, delay, sensor and torque noise, a slope) still gives identical trajectories
 * for the same seed and no allocation, and not the default world's; the closed-loop plant runs under
 * the adapter, deterministically. */
static void test_world_config(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  char err[600] = "";
  gait_env *e1 = NULL, *e2 = NULL, *e0 = NULL;
  c.world.delay_ticks = -3;
  CHECK(gait_env_make(&c, &e1, err, sizeof err) == GAIT_E_INVAL && !e1 && strstr(err, "delay_ticks"),
        "a bad world is refused: %s", err);
  gait_env_config_default(&c);
  c.world.seed = 21;
  c.world.mass_scale = 1.05;
  c.world.delay_ticks = 2;
  c.world.torque_noise = 0.5;
  c.world.enc_noise = 0.002;
  c.world.gyro_noise = 0.01;
  c.world.vel_noise = 0.01;
  c.world.slope_pitch = 0.02;
  int rc = gait_env_make(&c, &e1, err, sizeof err);
  if (!rc) rc = gait_env_make(&c, &e2, err, sizeof err);
  gait_env_config d;
  gait_env_config_default(&d);
  if (!rc) rc = gait_env_make(&d, &e0, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make in a perturbed world: %s", err);
  if (!rc) {
    static traj t1, t2, t0;
    long allocs = -1;
    CHECK(rollout(e1, 5, &t1, &allocs) == GAIT_OK && rollout(e2, 5, &t2, NULL) == GAIT_OK &&
              rollout(e0, 5, &t0, NULL) == GAIT_OK, "rollouts");
    CHECK(!memcmp(&t1, &t2, sizeof t1), "perturbed world, same seed: identical trajectory");
    CHECK(memcmp(t1.base, t0.base, sizeof t1.base) != 0, "the perturbed world is not the default one");
    CHECK(allocs == 0, "%ld heap allocations in a perturbed world", allocs);
  }
  gait_env_free(e1); gait_env_free(e2); gait_env_free(e0);
  e1 = e2 = NULL;
  gait_env_config_default(&c);
  c.plant_path = "models/digit_closed.xml";
  c.max_steps = 25;
  if (access(c.plant_path, R_OK)) return;
  rc = gait_env_make(&c, &e1, err, sizeof err);
  if (!rc) rc = gait_env_make(&c, &e2, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make on the closed-loop plant: %s", err);
  if (!rc) {
    static traj t1, t2;
    CHECK(rollout(e1, 3, &t1, NULL) == GAIT_OK && rollout(e2, 3, &t2, NULL) == GAIT_OK, "closed-loop rollouts");
    CHECK(!memcmp(&t1, &t2, sizeof t1), "closed-loop plant, same seed: identical trajectory");
    int finite = 1;
    for (int k = 0; k < 10; k++) finite &= isfinite(t1.obs[k][0]) && isfinite(t1.base[k][2]);
    CHECK(finite, "finite observations on the closed-loop plant");
  }
  gait_env_free(e1); gait_env_free(e2);
}


/* --- per-episode randomisation (config.rand) ------------------------------------------------------- */

/* A rollout of the default configuration recorded before the randomisation existed (seed 7, command
 * 0.4 m/s, cmd_change_prob 0.2, ALIP's action + 0.01 sin(1.7 k + i)): with rand all zero the
 * environment must still give it bit for bit. */
static void test_recorded_default(void) {
  static const double rew0 = 0.5955000331821219, rew_last = 0.5789378506990321, base_x = 0.22261140142697408;
  gait_env_config c;
  gait_env_config_default(&c);
  c.cmd_change_prob = 0.2;
  char err[600] = "";
  gait_env *e = NULL;
  CHECK(gait_env_make(&c, &e, err, sizeof err) == GAIT_OK, "gait_env_make: %s", err);
  if (!e) return;
  static traj t;
  CHECK(rollout(e, 7, &t, NULL) == GAIT_OK, "rollout");
#ifdef GAIT_SAN
  /* the sanitizers' instrumentation changes the generated floating-point code, so a recording of the plain
   * build holds there only to rounding */
  const double tol = 1e-9;
#else
  const double tol = 0;
#endif
  CHECK(fabs(t.rew[0] - rew0) <= tol && fabs(t.rew[STEPS - 1] - rew_last) <= tol &&
            fabs(t.base[STEPS - 1][0] - base_x) <= tol,
        "the recorded trajectory: reward %.17g / %.17g (recorded %.17g / %.17g), base x %.17g (%.17g)", t.rew[0],
        t.rew[STEPS - 1], rew0, rew_last, t.base[STEPS - 1][0], base_x);
  gait_env_free(e);
}

static gait_env_range R(double lo, double hi) { gait_env_range r = {lo, hi}; return r; }

/* Every range of the world and pushes set (rough ground on a small heightfield). */
static void rand_all(gait_env_config *c) {
  gait_env_rand *r = &c->rand;
  r->push_prob = 1;
  r->push_force = R(-100, 60);
  r->push_dir = R(-0.3, 0.3);
  r->push_onset = R(0.2, 0.6);
  r->push_dur = R(0.1, 1.5);
  r->mass_scale = R(0.8, 1.2);
  r->com_rand = R(0, 0.02);
  r->friction = R(0.5, 1.5);
  r->delay_ticks = R(0, 4);
  r->enc_noise = R(0, 0.002);
  r->enc_bias = R(-0.01, 0.01);
  r->gyro_bias = R(-0.02, 0.02);
  r->vel_noise = R(0, 0.02);
  r->slope_pitch = R(-0.06, 0.06);
  r->slope_roll = R(-0.04, 0.04);
  r->rough_amplitude = R(0, 0.02);
  c->world.ground_extent = 6;
  c->world.ground_cell = 0.05;
}

static int in(double v, gait_env_range r) { return v >= r.lo - 1e-12 && v <= r.hi + 1e-12; }

static int sole_pair(const mjModel *m) {
  for (int i = 0; i < m->npair; i++) {
    const char *n1 = mj_id2name(m, mjOBJ_GEOM, m->pair_geom1[i]), *n2 = mj_id2name(m, mjOBJ_GEOM, m->pair_geom2[i]);
    if ((n1 && strstr(n1, "sole")) || (n2 && strstr(n2, "sole"))) return i;
  }
  return -1;
}

static void test_rand_draws(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  rand_all(&c);
  char err[600] = "";
  gait_env *e = NULL;
  int rc = gait_env_make(&c, &e, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make with every range: %s", err);
  if (rc) return;
  mjModel *src = NULL;  /* the parse the plant's model is restored from, for its nominal values */
  CHECK(gait_mjcf_load(NULL, &src, err, sizeof err) == GAIT_OK, "parse: %s", err);
  const gait_env_rand *r = &c.rand;
  double obs[GAIT_ENV_OBS_MAX];
  gait_env_info info;
  int pushes_neg = 0, pushes_pos = 0, delays[5] = {0};
  for (uint64_t seed = 0; seed < 24; seed++) {
    CHECK(gait_env_reset(e, seed, NULL, obs, &info) == GAIT_OK, "reset %d", (int)seed);
    gait_env_draw d;
    gait_env_drawn(e, &d);
    const gait_world *w = &d.world;
    const double f = hypot(d.push_force[0], d.push_force[1]), dir = atan2(d.push_force[1], d.push_force[0]);
    const double fs = fabs(dir) > 1.5707963267948966 ? -f : f;  /* the signed force along the drawn direction */
    CHECK(d.scale == 1 && d.push && in(fs, r->push_force) && in(d.push_onset, r->push_onset) &&
              in(d.push_dur, r->push_dur) && d.push_phase == -1,
          "seed %d: push %.1f N, onset %.3f s, %.3f s", (int)seed, fs, d.push_onset, d.push_dur);
    const double dd = fs < 0 ? atan2(-d.push_force[1], -d.push_force[0]) : dir;
    CHECK(in(dd, r->push_dir), "seed %d: push direction %.3f rad", (int)seed, dd);
    pushes_neg += fs < -50;
    pushes_pos += fs > 30;
    CHECK(in(w->mass_scale, r->mass_scale) && in(w->com_rand, r->com_rand) && in(w->friction, r->friction) &&
              w->delay_ticks >= 0 && w->delay_ticks <= 4 && in(w->enc_noise, r->enc_noise) &&
              in(w->enc_bias, r->enc_bias) && in(w->vel_noise, r->vel_noise) && in(w->slope_pitch, r->slope_pitch) &&
              in(w->slope_roll, r->slope_roll) && in(w->rough_amplitude, r->rough_amplitude),
          "seed %d: the world's draws within their ranges", (int)seed);
    for (int k = 0; k < 3; k++) CHECK(in(w->gyro_bias[k], r->gyro_bias), "gyro bias %d within", k);
    CHECK(w->mass_rand == 0 && w->gyro_noise == 0 && w->torque_noise == 0, "fields without a range stay config.world's");
    delays[w->delay_ticks]++;
    /* what the plant runs is the drawn world */
    const gait_plant *p = gait_env_plant(e);
    CHECK(!memcmp(gait_plant_world(p), w, sizeof *w), "seed %d: the plant's world is the drawn one", (int)seed);
    const mjModel *m = gait_plant_mjmodel(p);
    const int sp = sole_pair(m);
    CHECK(sp >= 0 && m->pair_friction[5 * sp] == w->friction, "the soles' friction %.3f is the draw %.3f",
          sp >= 0 ? m->pair_friction[5 * sp] : -1, w->friction);
    const int torso = mj_name2id(m, mjOBJ_BODY, "base");
    CHECK(torso > 0 && src && fabs(m->body_mass[torso] - src->body_mass[torso] * w->mass_scale) < 1e-12,
          "the base's mass %.4f = %.4f x %.4f", m->body_mass[torso], src ? src->body_mass[torso] : 0, w->mass_scale);
    double com_off = 0;  /* the bodies' centres of mass moved by at most com_rand, and moved */
    for (int b = 1; src && b < m->nbody; b++)
      for (int k = 0; k < 3; k++) com_off = fmax(com_off, fabs(m->body_ipos[3 * b + k] - src->body_ipos[3 * b + k]));
    CHECK(com_off <= w->com_rand + 1e-12 && (w->com_rand == 0 || com_off > 0.2 * w->com_rand),
          "CoM offsets up to %.4f m (com_rand %.4f)", com_off, w->com_rand);
    gait_state s, st;
    gait_plant_state(p, &s);
    gait_plant_true_state(p, &st);
    const double dq = s.qpos[GAIT_QPOS_J(0)] - st.qpos[GAIT_QPOS_J(0)];
    CHECK(fabs(dq - w->enc_bias) < 6 * w->enc_noise + 1e-12, "encoder reads bias %.4f + noise: %.4f", w->enc_bias, dq);
    /* the ground: a slope and rough ground in the heightfield */
    const double h2 = gait_plant_ground_height(p, 2, 0), hy = gait_plant_ground_height(p, 0, 0.4);
    CHECK(fabs(h2 - 2 * tan(w->slope_pitch)) <= w->rough_amplitude + 1e-3, "ground at x = 2 m: %.4f, slope %.4f",
          h2, w->slope_pitch);
    CHECK(fabs(hy - 0.4 * tan(w->slope_roll)) < 1e-3, "ground at y = 0.4 m (flat there): %.4f, roll %.4f", hy,
          w->slope_roll);
  }
  CHECK(pushes_neg > 0 && pushes_pos > 0, "pushes both ways over the paper's range (%d below -50 N, %d above 30 N)",
        pushes_neg, pushes_pos);
  int distinct = 0;
  for (int k = 0; k < 5; k++) distinct += delays[k] > 0;
  CHECK(distinct >= 4 && delays[4] > 0, "delays 0..4 drawn %d, %d, %d, %d, %d times", delays[0], delays[1], delays[2],
        delays[3], delays[4]);
  /* the steps of a randomised episode allocate nothing, and neither do its later resets */
  static traj t;
  long allocs = -1;
  CHECK(rollout(e, 30, &t, &allocs) == GAIT_OK && allocs == 0, "%ld heap allocations in randomised steps", allocs);
  alloc_count_begin();
  rc = gait_env_reset(e, 31, NULL, obs, &info);
  allocs = alloc_count_end();
  CHECK(rc == GAIT_OK && allocs == 0, "%ld heap allocations in a randomised reset", allocs);
  if (src) mj_deleteModel(src);
  gait_env_free(e);
}

/* The curriculum's scale 0 is the nominal world: without ground ranges the trajectory is the default
 * environment's bit for bit; with rough ground the heightfield is flat. */
static void test_rand_scale0(void) {
  gait_env_config c, d;
  gait_env_config_default(&c);
  gait_env_config_default(&d);
  rand_all(&c);
  c.rand.rough_amplitude = R(0, 0);
  c.world.ground_extent = d.world.ground_extent;
  c.world.ground_cell = d.world.ground_cell;
  c.rand.scale = 0;
  c.cmd_change_prob = d.cmd_change_prob = 0.2;
  char err[600] = "";
  gait_env *e = NULL, *e0 = NULL;
  int rc = gait_env_make(&c, &e, err, sizeof err);
  if (!rc) rc = gait_env_make(&d, &e0, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  if (!rc) {
    static traj t, t0;
    CHECK(rollout(e, 7, &t, NULL) == GAIT_OK && rollout(e0, 7, &t0, NULL) == GAIT_OK, "rollouts");
    CHECK(!memcmp(&t, &t0, sizeof t), "scale 0: the default environment's trajectory, bit for bit");
    gait_env_draw dr;
    gait_env_drawn(e, &dr);
    gait_world w = dr.world;
    w.seed = c.world.seed;
    CHECK(dr.scale == 0 && !memcmp(&w, &c.world, sizeof w), "scale 0 draws config.world (but its seed)");
    CHECK(dr.push && dr.push_force[0] == 0 && dr.push_force[1] == 0, "scale 0: a push of 0 N");
    /* scale 1 on the same seed: another trajectory */
    CHECK(gait_env_set_rand_scale(e, 1) == GAIT_OK && gait_env_set_rand_scale(e, 1.5) == GAIT_E_INVAL, "set scale");
    CHECK(rollout(e, 7, &t, NULL) == GAIT_OK && memcmp(t.base, t0.base, sizeof t.base) != 0, "scale 1 acts");
    /* the slope drawn tilts the floor plane: its normal is (-tan pitch, -tan roll, 1), normalised */
    gait_env_drawn(e, &dr);
    const mjModel *m = gait_plant_mjmodel(gait_env_plant(e));
    const mjData *md = gait_plant_mjdata(gait_env_plant(e));
    const int fl = mj_name2id(m, mjOBJ_GEOM, "floor");
    double n[3] = {-tan(dr.world.slope_pitch), -tan(dr.world.slope_roll), 1};
    const double nn = sqrt(n[0] * n[0] + n[1] * n[1] + 1);
    double dev = 0;
    for (int k = 0; k < 3; k++) dev = fmax(dev, fabs(md->geom_xmat[9 * fl + 3 * k + 2] - n[k] / nn));
    CHECK(fl >= 0 && dr.world.slope_pitch != 0 && dev < 1e-9, "the floor's normal is the drawn slope's (pitch %.4f, "
          "roll %.4f rad; off by %.2g)", dr.world.slope_pitch, dr.world.slope_roll, dev);
  }
  gait_env_free(e);
  gait_env_free(e0);
  e = NULL;
  gait_env_config_default(&c);
  rand_all(&c);
  c.rand.scale = 0;
  rc = gait_env_make(&c, &e, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make with rough ground: %s", err);
  if (rc) return;
  double obs[GAIT_ENV_OBS_MAX];
  CHECK(gait_env_reset(e, 3, NULL, obs, NULL) == GAIT_OK, "reset");
  double hmax = 0;
  for (double x = -5; x <= 5; x += 0.37)
    for (double y = -5; y <= 5; y += 0.41) hmax = fmax(hmax, fabs(gait_plant_ground_height(gait_env_plant(e), x, y)));
  CHECK(hmax < 1e-6, "scale 0: the heightfield is flat (|z| <= %.2g m)", hmax);
  CHECK(gait_env_set_rand_scale(e, 1) == GAIT_OK && gait_env_reset(e, 3, NULL, obs, NULL) == GAIT_OK, "scale 1");
  hmax = 0;
  for (double x = 1.5; x <= 5; x += 0.37) hmax = fmax(hmax, fabs(gait_plant_ground_height(gait_env_plant(e), x, 2.1)));
  CHECK(hmax > 1e-3, "scale 1: the ground is not flat (|z| up to %.4f m)", hmax);
  gait_env_free(e);
}

/* A push acts from its onset: before it the trajectory is the push-free one, after it the base is
 * pushed the push's way. Onset by phase: the push starts later, at the phase drawn. */
static void test_rand_push(void) {
  gait_env_config c, d;
  gait_env_config_default(&c);
  gait_env_config_default(&d);
  c.rand.push_prob = 1;
  c.rand.push_force = R(60, 60);
  c.rand.push_onset = R(0.3, 0.3);
  c.rand.push_dur = R(0.3, 0.3);
  char err[600] = "";
  gait_env *e = NULL, *e0 = NULL;
  int rc = gait_env_make(&c, &e, err, sizeof err);
  if (!rc) rc = gait_env_make(&d, &e0, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_env_make: %s", err);
  if (!rc) {
    static traj t, t0;
    CHECK(rollout(e, 4, &t, NULL) == GAIT_OK && rollout(e0, 4, &t0, NULL) == GAIT_OK, "rollouts");
    gait_env_draw dr;
    gait_env_drawn(e, &dr);
    CHECK(dr.push && dr.push_force[0] == 60 && dr.push_force[1] == 0 && dr.push_start >= 0.3 &&
              dr.push_start < 0.3 + 0.0015, "the push of 60 N started at %.4f s (onset 0.3 s)", dr.push_start);
    int first = -1;  /* the first step that differs */
    for (int k = 0; k < STEPS && first < 0; k++)
      if (memcmp(t.base[k], t0.base[k], sizeof t.base[k])) first = k;
    CHECK(first > 5, "identical before the push (first difference at step %d)", first);
    const double gain = (t.base[STEPS - 1][0] - t0.base[STEPS - 1][0]);
    CHECK(gain > 0.02, "pushed forward: %.3f m ahead of the push-free run", gain);
  }
  gait_env_free(e);
  /* by phase: in the step after the onset, later for a later phase */
  const double phases[3] = {0.1, 0.5, 0.9};
  double start[3] = {-1, -1, -1};
  for (int i = 0; i < 3; i++) {
    e = NULL;
    c.rand.push_phase = R(phases[i], phases[i]);
    rc = gait_env_make(&c, &e, err, sizeof err);
    CHECK(rc == GAIT_OK, "gait_env_make with a push phase: %s", err);
    if (rc) break;
    static traj t;
    CHECK(rollout(e, 4, &t, NULL) == GAIT_OK, "rollout");
    gait_env_draw dr;
    gait_env_drawn(e, &dr);
    start[i] = dr.push_start;
    CHECK(dr.push_phase == phases[i] && dr.push_start > 0.3, "the push at phase %.1f started at %.4f s (onset 0.3 s)",
          phases[i], dr.push_start);
    gait_env_free(e);
  }
  CHECK(start[0] < start[1] && start[1] < start[2] && start[2] - start[0] > 0.1 && start[2] - start[0] < 1,
        "later phases start later in the same step: %.3f, %.3f, %.3f s", start[0], start[1], start[2]);
  gait_env_free(e0);
}

/* The delay drawn is the plant's torque lag, and the plant's world changes without a new parse. */
static void test_rand_delay(void) {
  char err[600] = "";
  mjModel *src = NULL;
  CHECK(gait_mjcf_load(NULL, &src, err, sizeof err) == GAIT_OK, "parse: %s", err);
  if (!src) return;
  gait_world wide;
  gait_world_default(&wide);
  wide.delay_ticks = 6;
  gait_plant *p = NULL;
  CHECK(gait_plant_make_world_mj(src, &wide, &p, err, sizeof err) == GAIT_OK, "plant: %s", err);
  gait_env_config c;
  gait_env_config_default(&c);
  c.rand.delay_ticks = R(1, 6);
  gait_env *e = NULL;
  CHECK(gait_env_make(&c, &e, err, sizeof err) == GAIT_OK, "gait_env_make: %s", err);
  if (!p || !e) { gait_plant_free(p); gait_env_free(e); mj_deleteModel(src); return; }
  double obs[GAIT_ENV_OBS_MAX], q[GAIT_NQ];
  gait_state s;
  gait_plant_true_state(p, &s);
  memcpy(q, s.qpos, sizeof q);
  int seen[7] = {0};
  for (uint64_t seed = 0; seed < 8; seed++) {
    CHECK(gait_env_reset(e, seed, NULL, obs, NULL) == GAIT_OK, "reset");
    gait_env_draw d;
    gait_env_drawn(e, &d);
    const int k = d.world.delay_ticks;
    CHECK(k >= 1 && k <= 6 && gait_plant_world(gait_env_plant(e))->delay_ticks == k, "delay %d drawn", k);
    seen[k] = 1;
    /* that world on a plant of its own: a torque step reaches the joints k ticks later */
    CHECK(gait_plant_set_world(p, src, &d.world, err, sizeof err) == GAIT_OK, "set_world: %s", err);
    gait_plant_reset(p, q, NULL);
    double tau[GAIT_NU] = {0}, app[GAIT_NU];
    int lag = -1;
    for (int t = 0; t < 10 && lag < 0; t++) {
      tau[0] = 5;
      gait_plant_set_torque(p, tau);
      gait_plant_applied_torque(p, app);
      if (app[0] != 0) lag = t;
    }
    CHECK(lag == k, "the torque applied %d ticks after it was set (delay %d)", lag, k);
  }
  CHECK(seen[1] + seen[2] + seen[3] + seen[4] + seen[5] + seen[6] >= 3, "several delays drawn");
  gait_world w;
  gait_world_default(&w);
  w.delay_ticks = 7;
  CHECK(gait_plant_set_world(p, src, &w, err, sizeof err) == GAIT_E_INVAL && strstr(err, "delay"),
        "a delay longer than the plant was made for is refused: %s", err);
  w.delay_ticks = 0;
  w.rough_amplitude = 0.01;
  CHECK(gait_plant_set_world(p, src, &w, err, sizeof err) == GAIT_E_INVAL, "rough ground without a heightfield refused: %s", err);
  w.rough_amplitude = 0;
  w.mass_scale = 1.3;
  const int b = mj_name2id(src, mjOBJ_BODY, "base");
  CHECK(gait_plant_set_world(p, src, &w, err, sizeof err) == GAIT_OK &&
            gait_plant_mjmodel(p)->body_mass[b] == src->body_mass[b] * 1.3, "mass x 1.3");
  gait_world_default(&w);
  CHECK(gait_plant_set_world(p, src, &w, err, sizeof err) == GAIT_OK &&
            !memcmp(gait_plant_mjmodel(p)->buffer, src->buffer, (size_t)src->nbuffer),
        "the default world restores the parse byte for byte");
  gait_plant_free(p);
  gait_env_free(e);
  mj_deleteModel(src);
}

/* The ramp, the batch's records of finished episodes, and bad ranges. */
static void test_rand_batch(void) {
  gait_env_config c;
  gait_env_config_default(&c);
  c.rand.mass_scale = R(1.2, 1.2);
  c.rand.ramp_samples = 40;  /* 2 environments: s = 1 after 20 steps each */
  c.max_steps = 6;
  c.threads = 1;
  char err[600] = "";
  gait_envs *v = NULL;
  int rc = gait_envs_make(&c, 2, &v, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_envs_make: %s", err);
  if (!rc) {
    double obs[2 * GAIT_ENV_OBS_MAX], ex[8], fin[2 * GAIT_ENV_OBS_MAX], rew[2];
    int done[2];
    gait_env_info info[2];
    gait_env_draw cur[2], last[2], prev[2];
    CHECK(gait_envs_reset(v, 11, obs, ex) == GAIT_OK, "reset");
    gait_envs_drawn(v, cur, last);
    CHECK(cur[0].scale == 0 && cur[0].world.mass_scale == 1, "the ramp starts at 0: mass x %g", cur[0].world.mass_scale);
    int ends = 0;
    for (int k = 0; k < 30; k++) {
      gait_envs_drawn(v, prev, NULL);
      CHECK(gait_envs_step(v, ex, obs, ex, fin, rew, done, info) == GAIT_OK, "step %d", k);
      gait_envs_drawn(v, cur, last);
      if (done[0]) {
        ends++;
        CHECK(!memcmp(&last[0], &prev[0], sizeof last[0]), "the finished episode's draw is kept (step %d)", k);
        const double s = (k + 1) * 2 / 40.0;
        CHECK(fabs(cur[0].scale - (s < 1 ? s : 1)) < 1e-12 &&
                  fabs(cur[0].world.mass_scale - (1 + 0.2 * cur[0].scale)) < 1e-12,
              "after %d steps each, s = %.2f, mass x %.3f", k + 1, cur[0].scale, cur[0].world.mass_scale);
      }
    }
    CHECK(ends == 5, "5 episodes of 6 steps ended (%d)", ends);
    CHECK(gait_envs_set_rand_scale(v, 0.25) == GAIT_OK, "set the scale");
    for (int k = 0; k < 6; k++) gait_envs_step(v, ex, obs, ex, fin, rew, done, info);
    gait_envs_drawn(v, cur, NULL);
    CHECK(cur[1].scale == 0.25, "a scale set holds (%.3f)", cur[1].scale);
  }
  gait_envs_free(v);
  struct { const char *what; gait_env_config c; } bad[4];
  for (int i = 0; i < 4; i++) gait_env_config_default(&bad[i].c);
  bad[0].what = "mass_scale"; bad[0].c.rand.mass_scale = R(0.1, 1);
  bad[1].what = "delay_ticks"; bad[1].c.rand.delay_ticks = R(0, 2000);
  bad[2].what = "push_prob"; bad[2].c.rand.push_prob = 2;
  bad[3].what = "push_dur"; bad[3].c.rand.push_dur = R(0.5, 0.1);
  for (int i = 0; i < 4; i++) {
    gait_env *e = NULL;
    err[0] = 0;
    CHECK(gait_env_make(&bad[i].c, &e, err, sizeof err) == GAIT_E_INVAL && !e && strstr(err, bad[i].what),
          "a bad %s range is refused: %s", bad[i].what, err);
  }
}

int main(void) {
  test_reward_terms();
  test_fallen();
  test_latent_planner();
  test_determinism();
  test_truncation_and_batch();
  test_vx_weights();
  test_alip_start();
  test_clamp_penalty();
  test_height_commands();
  test_batch_threads();
  test_batch_size_is_the_builds();
  test_staged_tick();
  test_world_config();
  test_recorded_default();
  test_rand_draws();
  test_rand_scale0();
  test_rand_push();
  test_rand_delay();
  test_rand_batch();
  return test_report("env");
}
