/* The training environment (gait/env.h). Each environment's simulation loop is a coroutine on its
 * own stack (ucontext): gait_tick calls the planner hook at each planner step, and the hook publishes
 * the observation and switches back to whoever resumed the environment; the next resume brings the
 * next request (an action or a reset). gait_env_step resumes it on the calling thread. A batch
 * (gait_envs) hands its environments to a pool of threads, the caller's among them, that each take
 * the next environment not yet stepped: a thread that the host stalls delays one environment step,
 * not the batch, and there are no more threads than cores. All buffers and stacks are allocated in
 * make; mutexes and condition variables never allocate. */
#define _GNU_SOURCE  /* ucontext: dropped from POSIX.1-2008, still in glibc */
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>
#include <ucontext.h>
#include <unistd.h>
#include <mujoco/mujoco.h>
#include "gait/controller.h"
#include "gait/env.h"
#include "gait/plant.h"
#include "gait/clock.h"
#include "gait/fall.h"
#include "gait/rng.h"
#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/common_interface_defs.h>  /* ASan must be told when the stack changes */
#define ENV_ASAN 1
#endif

enum { REQ_NONE = 0, REQ_RESET, REQ_ACTION };

/* The coroutine's stack: an episode used 29 KiB of it (39 KiB under ASan), measured with a filled
 * stack; mapped at make, so only touched pages cost memory. */
#define ENV_STACK (1u << 20)

/* the 20 motor-driven joints: the initial-state noise goes there, not into the passive ones */

struct gait_env {
  gait_env_config cfg;
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  const gait_net *encoder;
  gait_alip_params alip;
  int obs_dim;
  /* the coroutine, and the request/response it is handed (owned by whoever resumed it) */
  ucontext_t ctx;
  ucontext_t *back;            /* the context that resumed it: where the hook switches to */
  void *stack;                 /* ENV_STACK bytes above a guard page */
#ifdef ENV_ASAN
  const void *back_bottom;
  size_t back_size;
#endif
  int req;                     /* REQ_* for the coroutine to take */
  uint64_t req_seed;
  int req_has_cmd, req_has_override;
  double req_cmd[2], req_action[4], req_override[2];
  int resp_rc;
  double resp_obs[GAIT_ENV_OBS_MAX];
  gait_env_info resp_info;
  /* episode state (the thread's own) */
  int running;                 /* an episode is live: the thread waits in the hook for an action */
  uint64_t rng;
  double cmd[2];
  double wz;                   /* commanded yaw rate (wz_min..wz_max; 0 for a command given) */
  double height, height_goal;  /* commanded base height and where it is going (height_max > 0) */
  int redraw;                  /* draw the command again before the next tick (with cmd_change_prob) */
  int hold;                    /* this episode keeps its first command (cmd_hold_prob) */
  long steps;
  long fallbacks;              /* QP fallback ticks this episode */
  long clamps;                 /* landing targets moved by min_step_y this episode */
  long clamps_at_step;         /* ... when the step in progress began (w_clamp's count is the difference) */
  long limits;                 /* retargets shortened by retarget_accel this episode */
  long ticks, qp_iters;        /* controller ticks and their OSQP iterations this episode */
  double a_cur[4], a_prev[4];  /* a_k (in force) and a_{k-1} */
  double expert_integ[2];      /* the expert's own velocity integral, heading frame (expert_integral) */
  int ff;                      /* config.expert_vx_ff is not all 0 */
  double last_obs[GAIT_ENV_OBS_MAX];
  double last_priv[GAIT_ENV_PRIV_DIM]; /* the privileged state of last_obs */
  long warm_left;              /* ALIP planner steps before the caller's first (init_alip_steps) */
  int answered;                /* this episode's reset has been answered (its first observation) */
  gait_env_info info;          /* being filled for the step in progress */
  /* per-episode randomisation (config.rand) */
  int randomise;               /* config.rand draws anything */
  const mjModel *plant_src;    /* the plant's parse, gait_plant_set_world's source (read only; a batch's
                                  environments share it) */
  mjModel *own_src;            /* ... when this environment owns it (gait_env_make) */
  uint64_t world_seed;         /* config.world.seed + the index in the batch */
  double friction0;            /* the model's sole friction: rand.friction's nominal without world.friction */
  int batch_n;                 /* environments in the batch (the ramp counts the batch's samples) */
  long samples;                /* the caller's steps over all episodes */
  gait_env_draw draw;          /* the episode's */
  int push_on;                 /* the push is being applied */
  int push_stance;             /* the stance at the last tick (-1: none yet) */
  int push_touchdown;          /* a touchdown came after the push's onset (onset by phase) */
};

/* --- the pieces that are pure functions ----------------------------------------------------------- */

size_t gait_env_config_size(void) { return sizeof(gait_env_config); }
size_t gait_env_info_size(void) { return sizeof(gait_env_info); }
int gait_env_priv_dim(void) { return GAIT_ENV_PRIV_DIM; }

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
  c->height_rate = 0.1;
  c->w_v = 0.6; c->w_L = 0.3; c->w_a = 0.1;
  c->v_sigma = 1.0;
  c->action_bound[0] = 0.8; c->action_bound[1] = 0.8; c->action_bound[2] = 0.5; c->action_bound[3] = 0.5;
  c->wait_spin_us = 2000;
  gait_world_default(&c->world);
  c->rand.scale = 1;
}

size_t gait_env_draw_size(void) { return sizeof(gait_env_draw); }

static double sole_friction(const mjModel *m);

static int range_on(gait_env_range r) { return r.lo != 0 || r.hi != 0; }

/* the world ranges, with the field each one draws (a bias: all three axes) */
typedef struct { const char *name; size_t range, field; int axes, is_int; } rand_field;
#define RF(f, axes, is_int) {#f, offsetof(gait_env_rand, f), offsetof(gait_world, f), axes, is_int}
static const rand_field RAND_FIELDS[] = {
  RF(mass_scale, 1, 0), RF(mass_rand, 1, 0), RF(com_rand, 1, 0), RF(friction, 1, 0), RF(delay_ticks, 1, 1),
  RF(enc_noise, 1, 0), RF(enc_bias, 1, 0), RF(gyro_noise, 1, 0), RF(gyro_bias, 3, 0), RF(vel_noise, 1, 0),
  RF(vel_bias, 3, 0), RF(ori_noise, 1, 0), RF(ori_bias, 3, 0), RF(slope_pitch, 1, 0), RF(slope_roll, 1, 0),
  RF(rough_amplitude, 1, 0),
};
#undef RF
#define NRAND_FIELDS (sizeof RAND_FIELDS / sizeof RAND_FIELDS[0])

static gait_env_range rand_range(const gait_env_rand *r, const rand_field *f) {
  return *(const gait_env_range *)((const char *)r + f->range);
}
static double world_get(const gait_world *w, const rand_field *f, int k) {
  return f->is_int ? *(const int *)((const char *)w + f->field) : ((const double *)((const char *)w + f->field))[k];
}
static void world_put(gait_world *w, const rand_field *f, int k, double v) {
  if (f->is_int) *(int *)((char *)w + f->field) = (int)lround(v);
  else ((double *)((char *)w + f->field))[k] = v;
}

static int rand_any(const gait_env_rand *r) {
  if (r->push_prob > 0) return 1;
  for (size_t i = 0; i < NRAND_FIELDS; i++) if (range_on(rand_range(r, &RAND_FIELDS[i]))) return 1;
  return 0;
}

/* The world with every drawn field at its range's lo (hi = 0) or hi (1): with config.world, the corners
 * that every drawn world lies between, field by field. */
static gait_world rand_corner(const gait_env_config *c, int hi) {
  gait_world w = c->world;
  for (size_t i = 0; i < NRAND_FIELDS; i++) {
    const rand_field *f = &RAND_FIELDS[i];
    const gait_env_range r = rand_range(&c->rand, f);
    if (range_on(r)) for (int k = 0; k < f->axes; k++) world_put(&w, f, k, hi ? r.hi : r.lo);
  }
  return w;
}

/* The widest world of the ranges, the one the plant is made in (gait_plant_set_world's bounds): the
 * longest delay, and the ground's largest slopes and rough amplitude (its heightfield's range). */
static gait_world rand_widest(const gait_env_config *c) {
  gait_world w = c->world;
  const gait_env_rand *r = &c->rand;
  if (range_on(r->delay_ticks)) w.delay_ticks = (int)fmax(w.delay_ticks, lround(fmax(r->delay_ticks.lo, r->delay_ticks.hi)));
  if (range_on(r->slope_pitch)) w.slope_pitch = fmax(fabs(w.slope_pitch), fmax(fabs(r->slope_pitch.lo), fabs(r->slope_pitch.hi)));
  if (range_on(r->slope_roll)) w.slope_roll = fmax(fabs(w.slope_roll), fmax(fabs(r->slope_roll.lo), fabs(r->slope_roll.hi)));
  if (range_on(r->rough_amplitude)) w.rough_amplitude = fmax(w.rough_amplitude, fmax(r->rough_amplitude.hi, r->rough_amplitude.lo));
  return w;
}

static int rand_check(const gait_env_config *c, char *err, int errlen) {
  const gait_env_rand *r = &c->rand;
  const gait_env_range *pr[] = {&r->push_force, &r->push_dir, &r->push_onset, &r->push_dur, &r->push_phase};
  const char *pn[] = {"push_force", "push_dir", "push_onset", "push_dur", "push_phase"};
  for (int i = 0; i < 5; i++)
    if (!(isfinite(pr[i]->lo) && isfinite(pr[i]->hi) && pr[i]->lo <= pr[i]->hi)) {
      if (err && errlen > 0) snprintf(err, (size_t)errlen, "rand.%s: lo and hi must be finite, lo <= hi", pn[i]);
      return GAIT_E_INVAL;
    }
  const char *bad = NULL;
  if (!(r->scale >= 0 && r->scale <= 1)) bad = "rand.scale must be in 0..1";
  else if (!(r->ramp_samples >= 0 && r->ramp_samples < 1e18)) bad = "rand.ramp_samples must be >= 0";
  else if (!(r->push_prob >= 0 && r->push_prob <= 1)) bad = "rand.push_prob must be in 0..1";
  else if (!(r->push_onset.lo >= 0 && r->push_dur.lo >= 0)) bad = "rand.push_onset and push_dur must be >= 0";
  else if (!(r->push_phase.lo >= 0 && r->push_phase.hi <= 1)) bad = "rand.push_phase must be within 0..1";
  else if (fabs(r->push_force.lo) > 1e5 || fabs(r->push_force.hi) > 1e5) bad = "rand.push_force must be within +-1e5 N";
  if (bad) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "%s", bad);
    return GAIT_E_INVAL;
  }
  for (size_t i = 0; i < NRAND_FIELDS; i++) {
    const gait_env_range g = rand_range(r, &RAND_FIELDS[i]);
    if (!(isfinite(g.lo) && isfinite(g.hi) && g.lo <= g.hi)) {
      if (err && errlen > 0) snprintf(err, (size_t)errlen, "rand.%s: lo and hi must be finite, lo <= hi", RAND_FIELDS[i].name);
      return GAIT_E_INVAL;
    }
  }
  if (!rand_any(r)) return GAIT_OK;
  for (int hi = 0; hi < 2; hi++) {
    const gait_world w = rand_corner(c, hi);
    char why[200] = "";
    if (gait_world_check(&w, why, sizeof why)) {
      if (err && errlen > 0) snprintf(err, (size_t)errlen, "rand: its ranges' %s ends: %s", hi ? "upper" : "lower", why);
      return GAIT_E_INVAL;
    }
  }
  const gait_world w = rand_widest(c);
  return gait_world_check(&w, err, errlen);
}

/* The curriculum's s now. */
static double rand_scale(const gait_env *e) {
  const gait_env_rand *r = &e->cfg.rand;
  if (!(r->ramp_samples > 0)) return r->scale;
  const double s = (double)e->samples * e->batch_n / r->ramp_samples;
  return s < 1 ? s : 1;
}

/* nominal + s (U(g) - nominal) */
static double draw_in(uint64_t *rng, gait_env_range g, double nominal, double s) {
  return nominal + s * (g.lo + (g.hi - g.lo) * gait_rng_uniform(rng) - nominal);
}

/* The episode's draws (e->draw) from its own stream of the seed. */
static void draw_episode(gait_env *e, uint64_t seed) {
  const gait_env_config *c = &e->cfg;
  const gait_env_rand *r = &c->rand;
  uint64_t rng = 0x72616e646f6dull ^ (seed * 0xC2B2AE3D27D4EB4Full);  /* "random" */
  gait_env_draw *d = &e->draw;
  const double s = rand_scale(e);
  memset(d, 0, sizeof *d);
  d->scale = s;
  d->push_phase = d->push_start = -1;
  gait_world w = c->world;
  w.seed = e->world_seed ^ gait_rng_next(&rng);
  for (size_t i = 0; i < NRAND_FIELDS; i++) {
    const rand_field *f = &RAND_FIELDS[i];
    const gait_env_range g = rand_range(r, f);
    if (!range_on(g)) continue;
    for (int k = 0; k < f->axes; k++) {
      double nominal = world_get(&c->world, f, k);
      if (f->field == offsetof(gait_world, friction) && nominal == 0) nominal = e->friction0;
      /* an integer field: uniform over the integers of the range */
      const double v = f->is_int ? nominal + s * (floor(ceil(g.lo) + (floor(g.hi) - ceil(g.lo) + 1) *
                                                        gait_rng_uniform(&rng)) - nominal)
                                 : draw_in(&rng, g, nominal, s);
      if (s > 0) world_put(&w, f, k, v);  /* s = 0: config.world itself (friction 0 stays the model's) */
    }
  }
  d->world = w;
  if (r->push_prob > 0 && gait_rng_uniform(&rng) < r->push_prob) {
    d->push = 1;
    const double f = draw_in(&rng, r->push_force, 0, s), dir = draw_in(&rng, r->push_dir, 0, 1);
    d->push_force[0] = f * cos(dir);
    d->push_force[1] = f * sin(dir);
    d->push_onset = draw_in(&rng, r->push_onset, 0, 1);
    d->push_dur = draw_in(&rng, r->push_dur, 0, 1);
    if (r->push_phase.hi > 0) d->push_phase = draw_in(&rng, r->push_phase, 0, 1);
  }
}

/* The push at tick time t with the controller's stance and step phase: starts and ends it on the plant.
 * By phase, it waits from the onset for the next touchdown (a change of stance), then for the phase. */
static void push_update(gait_env *e, double t, int stance, double phase) {
  gait_env_draw *d = &e->draw;
  const int stance_was = e->push_stance;
  e->push_stance = stance;
  if (!e->push_on) {
    if (d->push_start >= 0 || t < d->push_onset) return;
    if (d->push_phase >= 0) {
      if (!e->push_touchdown) {
        if (stance_was == stance || stance_was < 0) return;
        e->push_touchdown = 1;
      }
      if (phase < d->push_phase) return;
    }
    d->push_start = t;
    e->push_on = 1;
    gait_plant_set_push(e->plant, d->push_force[0], d->push_force[1], 0);
  }
  if (t >= d->push_start + d->push_dur) {
    e->push_on = 0;
    gait_plant_set_push(e->plant, 0, 0, 0);
  }
}

double gait_env_reward(const gait_env_config *c, const double vbar[2], const double vd[2], const double L_com[3],
                       const double a[4], const double a_prev[4], double terms[3]) {
  double ev = 0, eL = 0, ea = 0;
  for (int k = 0; k < 2; k++) ev += (vbar[k] - vd[k]) * (vbar[k] - vd[k]);
  for (int k = 0; k < 3; k++) eL += L_com[k] * L_com[k];
  for (int k = 0; k < 4; k++) ea += (a[k] - a_prev[k]) * (a[k] - a_prev[k]);
  const double r[3] = {exp(-ev / (c->v_sigma * c->v_sigma)), exp(-eL), exp(-ea)};
  if (terms) memcpy(terms, r, sizeof r);
  return c->w_v * r[0] + c->w_L * r[1] + c->w_a * r[2];
}


static int vx_weights_ok(const double w[GAIT_ENV_VX_BINS]) {
  for (int b = 0; b < GAIT_ENV_VX_BINS; b++)
    if (!(isfinite(w[b]) && w[b] >= 0)) return 0;
  return 1;
}

/* a base-height goal (height_max > 0 only: one draw more than the paper's environment) */
static void draw_height(gait_env *e) {
  const gait_env_config *c = &e->cfg;
  if (c->height_max > 0) e->height_goal = c->height_min + (c->height_max - c->height_min) * gait_rng_uniform(&e->rng);
}

static void draw_command(gait_env *e) {
  const gait_env_config *c = &e->cfg;
  double sum = 0;
  for (int b = 0; b < GAIT_ENV_VX_BINS; b++) sum += c->vx_weights[b];
  if (sum > 0) {
    /* a bin by its weight, then uniform within it (one more draw than the uniform case) */
    const double u = gait_rng_uniform(&e->rng) * sum;
    int b = 0;
    double acc = c->vx_weights[0];
    while (b < GAIT_ENV_VX_BINS - 1 && u >= acc) acc += c->vx_weights[++b];
    while (c->vx_weights[b] == 0) b--;  /* rounding past the last weighted bin */
    const double width = (c->vx_max - c->vx_min) / GAIT_ENV_VX_BINS;
    e->cmd[0] = c->vx_min + width * (b + gait_rng_uniform(&e->rng));
  } else {
    e->cmd[0] = c->vx_min + (c->vx_max - c->vx_min) * gait_rng_uniform(&e->rng);
  }
  e->cmd[1] = c->vy_min + (c->vy_max - c->vy_min) * gait_rng_uniform(&e->rng);
  /* drawn only from a range, so the default (0) keeps every other draw as it was */
  e->wz = c->wz_max > c->wz_min ? c->wz_min + (c->wz_max - c->wz_min) * gait_rng_uniform(&e->rng) : c->wz_min;
  draw_height(e);
}

/* --- the coroutine's side ------------------------------------------------------------------------- */

/* Hands the response to the context that resumed the environment and waits to be resumed with the
 * next request (then in e->req). */
static void publish(gait_env *e, int rc, const double *obs, const gait_env_info *info) {
  e->resp_rc = rc;
  if (obs) memcpy(e->resp_obs, obs, sizeof(double) * (size_t)e->obs_dim);
  if (info) e->resp_info = *info;
#ifdef ENV_ASAN
  void *fake = NULL;
  __sanitizer_start_switch_fiber(&fake, e->back_bottom, e->back_size);
  swapcontext(&e->ctx, e->back);
  __sanitizer_finish_switch_fiber(fake, &e->back_bottom, &e->back_size);
#else
  swapcontext(&e->ctx, e->back);
#endif
}

/* Takes the pending request; an action is consumed here, anything else is left for the loop. */
static int take_request(gait_env *e, double a[4]) {
  int r = e->req;
  if (r == REQ_ACTION) {
    memcpy(a, e->req_action, sizeof e->req_action);
    if (e->req_has_override) {
      e->cmd[0] = e->req_override[0];
      e->cmd[1] = e->req_override[1];
      e->wz = 0;
      e->req_has_override = 0;
    }
    e->req = REQ_NONE;
  }
  return r;
}

/* The planner hook: the end of one environment step and the start of the next. */
/* The episode's running counts and time into info. */
static void episode_counters(const gait_env *e, gait_env_info *info) {
  info->steps = e->steps;
  info->fallback_ticks = e->fallbacks;
  info->target_clamps = e->clamps;
  info->retarget_limits = e->limits;
  info->ticks = e->ticks;
  info->qp_iters = e->qp_iters;
  info->t = gait_plant_time(e->plant);
}

/* expert_vx_ff at the forward command vdx: linear between its knots, held past the ends */
static double ff_at(const gait_env_config *c, double vdx) {
  const int n = GAIT_ENV_FF_KNOTS - 1;
  const double width = (c->vx_max - c->vx_min) / n;
  if (!(width > 0) || vdx <= c->vx_min) return c->expert_vx_ff[0];
  if (vdx >= c->vx_max) return c->expert_vx_ff[n];
  double u = (vdx - c->vx_min) / width;
  int b = (int)u;
  if (b >= n) b = n - 1;
  u -= b;
  return (1 - u) * c->expert_vx_ff[b] + u * c->expert_vx_ff[b + 1];
}

static int env_plan(void *user, const gait_planner_input *in, double a[4]) {
  gait_env *e = user;
  gait_env_info *info = &e->info;
  if (e->warm_left > 0) {  /* the warm-up: ALIP walks, nobody is answered, nothing is counted */
    e->warm_left--;
    int rc = gait_alip_plan(&e->alip, in, a);
    if (rc) return rc;
    memcpy(e->a_cur, a, sizeof e->a_cur);  /* the first step's a_{k-1} */
    e->expert_integ[0] = a[2];  /* ALIP acts itself: its integral is its executed offsets */
    e->expert_integ[1] = a[3];
    e->fallbacks = e->ticks = e->qp_iters = 0;
    return GAIT_OK;
  }
  double obs[GAIT_ENV_OBS_MAX];
  int rc = gait_latent_state_layout(e->encoder, e->cfg.policy_layout, in, obs);
  if (rc) return rc;
  memcpy(e->last_priv, in->x, sizeof in->x);
  e->last_priv[GAIT_NX] = in->T > 0 ? in->t / in->T : 0;
  e->last_priv[GAIT_NX + 1] = in->stance == GAIT_RIGHT ? 1.0 : -1.0;
  e->answered = 1;
  episode_counters(e, info);
  memcpy(info->cmd, in->cmd_v, sizeof info->cmd);
  memcpy(info->vbar, in->vbar, sizeof info->vbar);
  memcpy(info->L_com, in->L_com, sizeof info->L_com);
  memcpy(info->base, in->base_pos, sizeof info->base);
  info->stance = in->stance;
  info->step_t = in->t;
  double alip[4];  /* the label is ALIP's action in the policy's frame, like the caller's actions */
  /* the labeller's integral state: a_{k-1}'s offsets, its own (expert_integral) or the command's
   * (expert_vx_ff) */
  gait_planner_input ein;
  const gait_planner_input *ain = in;
  gait_alip_params ep = e->alip;
  if (e->cfg.expert_integral > 0) {
    ein = *in;
    ein.a_prev[2] = e->expert_integ[0];
    ein.a_prev[3] = e->expert_integ[1];
    ain = &ein;
    ep.integral_max = e->cfg.expert_integral;
  }
  if (e->ff) {  /* the integral state is the command's correction, and ALIP does not integrate */
    ein = *in;
    const double vdx = cos(in->yaw) * in->cmd_v[0] + sin(in->yaw) * in->cmd_v[1];
    ein.a_prev[2] = ff_at(&e->cfg, vdx);
    ein.a_prev[3] = 0.0;
    ain = &ein;
    ep.integral_rate = 0.0;
  }
  if (gait_alip_plan(&ep, ain, alip) || gait_latent_from_action(in, alip, info->expert))
    memset(info->expert, 0, sizeof info->expert);
  else if (e->cfg.expert_integral > 0) {
    e->expert_integ[0] = alip[2];
    e->expert_integ[1] = alip[3];
  }
  if (e->steps > 0) {
    double terms[3];
    info->reward = gait_env_reward(&e->cfg, in->vbar, in->cmd_v, in->L_com, e->a_cur, e->a_prev, terms);
    info->r_v = terms[0]; info->r_L = terms[1]; info->r_a = terms[2];
    info->reward -= e->cfg.w_clamp * (double)(e->clamps - e->clamps_at_step);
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
  if (take_request(e, act) != REQ_ACTION) return GAIT_E_STATE;  /* a reset interrupts */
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
  e->clamps_at_step = e->clamps;  /* a_k's own clamp is counted in the ticks after this hook returns */
  e->steps++;
  e->samples++;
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
  episode_counters(e, info);
  memcpy(info->cmd, e->cmd, sizeof info->cmd);
  memcpy(info->base, s.qpos, sizeof info->base);
  e->running = 0;
  publish(e, GAIT_OK, e->last_obs, info);
}

/* Returns 1 when the ALIP warm-up fell (or failed) before the reset was answered: the caller then
 * runs the episode again with warm = 0. Otherwise everything is published from here. */
static int run_episode(gait_env *e, uint64_t seed, int has_cmd, const double cmd[2], int warm) {
  const gait_env_config *c = &e->cfg;
  e->rng = 0x67616974656e76ull ^ (seed * 0x9E3779B97F4A7C15ull);
  e->steps = 0;
  e->fallbacks = 0;
  e->clamps = 0;
  e->clamps_at_step = 0;
  e->limits = 0;
  e->ticks = 0;
  e->qp_iters = 0;
  memset(e->a_cur, 0, sizeof e->a_cur);
  memset(e->a_prev, 0, sizeof e->a_prev);
  memset(e->expert_integ, 0, sizeof e->expert_integ);
  memset(&e->info, 0, sizeof e->info);
  e->redraw = 0;
  double q0[GAIT_NQ], v0[GAIT_NV];
  memset(v0, 0, sizeof v0);
  gait_stand_pose(e->gm, q0);
  for (int i = 0; i < GAIT_NU; i++) q0[GAIT_QPOS_J(gait_motor_joint(i))] += c->init_q_std * gait_rng_normal(&e->rng);
  v0[0] = c->init_v_std * gait_rng_normal(&e->rng);
  v0[1] = c->init_v_std * gait_rng_normal(&e->rng);
  e->height = e->height_goal = 1.0;
  if (has_cmd) { e->cmd[0] = cmd[0]; e->cmd[1] = cmd[1]; e->wz = 0; draw_height(e); }
  else draw_command(e);
  /* drawn only when asked for, so the default keeps every other draw (and trajectory) as it was */
  e->hold = c->cmd_hold_prob > 0 && gait_rng_uniform(&e->rng) < c->cmd_hold_prob;
  e->warm_left = warm && c->init_alip_steps > 0 ? (long)(gait_rng_next(&e->rng) % (uint64_t)(c->init_alip_steps + 1)) : 0;
  e->answered = 0;
  const int warming = e->warm_left > 0;
  gait_state s;
  int rc = GAIT_OK;
  e->push_on = e->push_touchdown = 0;
  e->push_stance = -1;
  if (e->randomise) {  /* the episode's world on the plant (the push is applied in the loop) */
    draw_episode(e, seed);
    rc = gait_plant_set_world(e->plant, e->plant_src, &e->draw.world, NULL, 0);
    if (rc) { publish(e, rc, NULL, NULL); return 0; }
  }
  /* the plant's noise from the episode's seed (draws nothing in a world without noise) */
  gait_plant_reseed(e->plant, gait_plant_world(e->plant)->seed ^ (seed * 0xD1B54A32D192ED03ull));
  rc = gait_plant_reset(e->plant, q0, v0);
  if (!rc) rc = gait_plant_state(e->plant, &s);
  if (!rc) rc = gait_reset(e->gm, e->gd, &s);
  if (rc) { publish(e, rc, NULL, NULL); return 0; }
  e->running = 1;
  const double dt = gait_model_config(e->gm)->tick_dt;
  const long tick_limit = (long)(10 * gait_model_config(e->gm)->planner_dt / dt) + 10;
  long since_plan = 0;
  gait_output out;
  for (;;) {
    if (e->redraw) {
      e->redraw = 0;
      if (!e->hold && gait_rng_uniform(&e->rng) < c->cmd_change_prob) draw_command(e);
    }
    if (c->height_max > 0) {  /* ramp the commanded height towards its goal */
      const double step = c->height_rate * dt, gap = e->height_goal - e->height;
      e->height = fabs(gap) <= step ? e->height_goal : e->height + (gap > 0 ? step : -step);
    }
    gait_command gc = {GAIT_MODE_WALK, e->cmd[0], e->cmd[1], c->height_max > 0 ? e->height : 0, e->wz};
    gait_plant_prepare(e->plant);
    rc = gait_tick_plant(e->gm, e->gd, e->plant, &gc, &out);
    if (!e->running) return 0;                    /* truncated at max_steps: published */
    if (rc == GAIT_E_STATE && e->answered) return 0;  /* interrupted by a reset or quit */
    int end = -1;                                 /* >= 0: the episode ends, with this status (0: a fall) */
    if (!gait_tick_has_torque(rc)) end = rc;
    else {
      if (out.fallback) e->fallbacks++;
      e->clamps = out.target_clamps;
      e->limits = out.retarget_limits;
      e->ticks++;
      e->qp_iters += out.qp_iter;
      since_plan = out.planner_ran ? 0 : since_plan + 1;
      if (since_plan > tick_limit) end = GAIT_E_STATE;
      else {
        if (e->draw.push) push_update(e, gait_plant_time(e->plant), out.stance, out.phase);
        gait_plant_set_torque(e->plant, out.tau);
        if ((rc = gait_plant_step(e->plant, dt))) end = rc;
        else {
          if (gait_plant_fallen(e->plant) != GAIT_UPRIGHT) end = 0;
        }
      }
    }
    if (end >= 0) {
      if (warming && !e->answered) { e->running = 0; return 1; }  /* the warm-up fell: start again standing */
      end_episode(e, end);
      return 0;
    }
  }
}

/* The coroutine's body: serves requests until the environment is freed (its stack is then unmapped
 * with it, suspended; nothing on it owns anything). */
static void env_main(unsigned lo, unsigned hi) {
  gait_env *e = (gait_env *)(((uintptr_t)hi << 32) | (uintptr_t)lo);
#ifdef ENV_ASAN
  __sanitizer_finish_switch_fiber(NULL, &e->back_bottom, &e->back_size);
#endif
  for (;;) {
    int r = e->req;
    e->req = REQ_NONE;
    if (r == REQ_RESET) {  /* publishes */
      if (run_episode(e, e->req_seed, e->req_has_cmd, e->req_cmd, 1))
        run_episode(e, e->req_seed, e->req_has_cmd, e->req_cmd, 0);
    }
    else publish(e, GAIT_E_STATE, NULL, NULL);                                    /* no episode */
  }
}

/* --- the caller's side ------------------------------------------------------------------------------ */

/* Runs the environment on this thread until it publishes its response to the pending request. One
 * thread at a time per environment; any thread may resume it. */
static void resume(gait_env *e) {
  ucontext_t here;
  memset(&here, 0, sizeof here);  /* no uc_stack: ASan's swapcontext clears the shadow of the target's */
  e->back = &here;
#ifdef ENV_ASAN
  void *fake = NULL;
  __sanitizer_start_switch_fiber(&fake, (char *)e->stack, ENV_STACK);
  swapcontext(&here, &e->ctx);
  __sanitizer_finish_switch_fiber(fake, NULL, NULL);
#else
  swapcontext(&here, &e->ctx);
#endif
}

static int env_reset_here(gait_env *e, uint64_t seed, const double cmd[2]) {
  if (cmd && (!isfinite(cmd[0]) || !isfinite(cmd[1]))) return GAIT_E_NONFINITE;
  e->req_seed = seed;
  e->req_has_cmd = cmd != NULL;
  e->req_has_override = 0;  /* a set_command of the last episode: the new one starts on its own command */
  if (cmd) { e->req_cmd[0] = cmd[0]; e->req_cmd[1] = cmd[1]; }
  e->req = REQ_RESET;
  resume(e);
  return e->resp_rc;
}

static int env_step_here(gait_env *e, const double a[4]) {
  memcpy(e->req_action, a, sizeof e->req_action);
  e->req = REQ_ACTION;
  resume(e);
  return e->resp_rc;
}

static int check_config(const gait_env_config *cfg, char *err, int errlen) {
  const gait_env_config c = *cfg;
  int bad = c.max_steps < 1 || !(c.vx_max >= c.vx_min) || !(c.vy_max >= c.vy_min) || !(c.init_q_std >= 0) ||
            !(c.init_v_std >= 0) || !(c.cmd_change_prob >= 0 && c.cmd_change_prob <= 1) ||
            !(c.cmd_hold_prob >= 0 && c.cmd_hold_prob <= 1) || !(c.v_sigma > 0) ||
            !(c.w_clamp >= 0 && c.w_clamp < 1e6) ||
            !(c.wz_max >= c.wz_min && c.wz_min >= -GAIT_YAW_RATE_MAX && c.wz_max <= GAIT_YAW_RATE_MAX) ||
            !(c.height_min == 0 && c.height_max == 0 ? 1 : c.height_min > 0.5 && c.height_max < 1.3 &&
              c.height_min <= c.height_max && c.height_rate > 0 && c.height_rate <= 10);
  for (int k = 0; k < 4; k++) bad |= !(c.action_bound[k] > 0);
  bad |= !vx_weights_ok(c.vx_weights) || c.init_alip_steps < 0 || !gait_policy_in(1, c.policy_layout) ||
         !(c.expert_integral >= 0 && c.expert_integral <= 10);
  int ff = 0;
  for (int b = 0; b < GAIT_ENV_FF_KNOTS; b++) {
    bad |= !(fabs(c.expert_vx_ff[b]) <= 10);
    ff |= c.expert_vx_ff[b] != 0;
  }
  bad |= ff && c.expert_integral > 0;
  bad |= !(c.wait_spin_us >= 0 && c.wait_spin_us <= 1e6) || c.threads < 0 || c.threads > GAIT_ENV_THREADS_MAX;
  if (bad) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "bad environment configuration");
    return GAIT_E_INVAL;
  }
  int rc = gait_world_check(&c.world, err, errlen);
  return rc ? rc : rand_check(&c, err, errlen);
}

/* One environment on mj and plant_mj, the models its caller parsed once (copied into the controller and
 * the plant), the plant in the configuration's world with seed world.seed + index. */
static int env_make(const gait_env_config *cfg, const mjModel *mj, const mjModel *plant_mj, int index, gait_env **out,
                    char *err, int errlen) {
  const gait_env_config c = *cfg;
  gait_world world = rand_any(&c.rand) ? rand_widest(&c) : c.world;
  world.seed += (uint64_t)index;
  gait_env *e = calloc(1, sizeof *e);
  if (!e) return GAIT_E_NOMEM;
  e->cfg = c;
  int rc = gait_net_find(GAIT_NET_ENCODER, c.latent_n, &e->encoder);
  if (rc) {
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "no encoder for latent size %d", c.latent_n);
    free(e);
    return rc;
  }
  e->obs_dim = gait_policy_in(c.latent_n, c.policy_layout);
  gait_config gc;
  gait_config_default(&gc);
  gc.model_path = c.model_path;
  gc.planner = GAIT_PLANNER_ALIP;  /* the hook replaces it; no trained policy is needed to train one */
  gc.latent_n = c.latent_n;
  if ((rc = gait_model_load_mj(&gc, mj, &e->gm, err, errlen)) ||
      (rc = gait_plant_make_world_mj(plant_mj, &world, &e->plant, err, errlen))) {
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
  if ((rc = gait_alip_params_check(&e->alip))) { if (err && errlen > 0) snprintf(err, (size_t)errlen, "bad ALIP planner parameters"); gait_env_free(e); return rc; }
  /* the coroutine's stack, with an unmapped page below it: an overflow faults instead of
   * overwriting the heap */
  const size_t page = (size_t)sysconf(_SC_PAGESIZE);
  void *map = mmap(NULL, ENV_STACK + page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_STACK, -1, 0);
  if (map == MAP_FAILED || mprotect(map, page, PROT_NONE) || getcontext(&e->ctx)) {
    if (map != MAP_FAILED) munmap(map, ENV_STACK + page);
    if (err && errlen > 0) snprintf(err, (size_t)errlen, "cannot make the environment's stack");
    gait_env_free(e);
    return GAIT_E_NOMEM;
  }
  e->stack = (char *)map + page;
  e->ctx.uc_stack.ss_sp = e->stack;
  e->ctx.uc_stack.ss_size = ENV_STACK;
  e->ctx.uc_link = NULL;  /* env_main never returns */
  e->world_seed = world.seed;
  e->batch_n = 1;
  e->randomise = rand_any(&c.rand);
  for (int b = 0; b < GAIT_ENV_FF_KNOTS; b++) e->ff |= c.expert_vx_ff[b] != 0;
  e->draw.world = world;
  e->draw.scale = rand_scale(e);
  e->draw.push_phase = e->draw.push_start = -1;
  if (e->randomise) {
    e->plant_src = plant_mj;
    e->friction0 = sole_friction(plant_mj);
  }
  const uintptr_t ep = (uintptr_t)e;
  makecontext(&e->ctx, (void (*)(void))env_main, 2, (unsigned)(ep & 0xffffffffu), (unsigned)(ep >> 32));
  *out = e;
  return GAIT_OK;
}

/* The model's sole friction: that of the first contact pair of a sole sphere (the world's rule: a
 * sphere geom whose name holds "sole"), else the sphere's own. */
static double sole_friction(const mjModel *m) {
  int sole = -1;
  for (int g = 0; g < m->ngeom && sole < 0; g++) {
    const char *name = mj_id2name(m, mjOBJ_GEOM, g);
    if (name && strstr(name, "sole") && m->geom_type[g] == mjGEOM_SPHERE) sole = g;
  }
  if (sole < 0) return 1;
  for (int i = 0; i < m->npair; i++)
    if (m->pair_geom1[i] == sole || m->pair_geom2[i] == sole) return m->pair_friction[5 * i];
  return m->geom_friction[3 * sole];
}

/* The controller's model and the plant's (the same parse unless the plant has its own MJCF or ground;
 * with randomisation, the ground of the widest world). */
static int load_models(const gait_env_config *c, mjModel **mj, mjModel **plant_mj, char *err, int errlen) {
  *mj = *plant_mj = NULL;
  int rc = gait_mjcf_load(c->model_path, mj, err, errlen);
  if (rc) return rc;
  const gait_world wide = rand_any(&c->rand) ? rand_widest(c) : c->world;
  gait_world ground;  /* the parse depends on the ground only */
  gait_world_default(&ground);
  ground.slope_pitch = wide.slope_pitch;
  ground.slope_roll = wide.slope_roll;
  ground.step_height = wide.step_height;
  ground.step_distance = wide.step_distance;
  ground.rough_amplitude = wide.rough_amplitude;
  ground.rough_wavelength = wide.rough_wavelength;
  ground.ground_extent = wide.ground_extent;
  ground.ground_cell = wide.ground_cell;
  ground.seed = wide.seed;
  if (!c->plant_path && gait_world_is_default(&ground)) return GAIT_OK;
  return gait_world_load(c->plant_path ? c->plant_path : c->model_path, &wide, plant_mj, err, errlen);
}

static void free_models(mjModel *mj, mjModel *plant_mj) {
  if (mj) mj_deleteModel(mj);
  if (plant_mj) mj_deleteModel(plant_mj);
}

int gait_env_make(const gait_env_config *cfg, gait_env **out, char *err, int errlen) {
  if (!out) return GAIT_E_INVAL;
  *out = NULL;
  gait_env_config c;
  if (cfg) c = *cfg; else gait_env_config_default(&c);
  mjModel *mj = NULL, *plant_mj = NULL;
  int rc = check_config(&c, err, errlen);
  if (!rc) rc = load_models(&c, &mj, &plant_mj, err, errlen);
  if (!rc) rc = env_make(&c, mj, plant_mj ? plant_mj : mj, 0, out, err, errlen);
  if (!rc && (*out)->randomise) {  /* the plant's parse stays, the per-episode worlds' source */
    (*out)->own_src = plant_mj ? plant_mj : mj;
    if (plant_mj) plant_mj = NULL; else mj = NULL;
  }
  free_models(mj, plant_mj);
  return rc;
}

void gait_env_free(gait_env *e) {
  if (!e) return;
  if (e->stack) {
    const size_t page = (size_t)sysconf(_SC_PAGESIZE);
    munmap((char *)e->stack - page, ENV_STACK + page);
  }
  gait_data_free(e->gd);
  gait_plant_free(e->plant);
  gait_model_free(e->gm);
  if (e->own_src) mj_deleteModel(e->own_src);
  free(e);
}

int gait_env_obs_dim(const gait_env *e) { return e ? e->obs_dim : 0; }

int gait_env_reset(gait_env *e, uint64_t seed, const double cmd[2], double *obs, gait_env_info *info) {
  if (!e || !obs) return GAIT_E_INVAL;
  int rc = env_reset_here(e, seed, cmd);
  if (rc) return rc;
  memcpy(obs, e->resp_obs, sizeof(double) * (size_t)e->obs_dim);
  if (info) *info = e->resp_info;
  return GAIT_OK;
}

int gait_env_step(gait_env *e, const double a[4], double *obs, gait_env_info *info) {
  if (!e || !a || !obs) return GAIT_E_INVAL;
  int rc = env_step_here(e, a);
  if (rc) return rc;
  memcpy(obs, e->resp_obs, sizeof(double) * (size_t)e->obs_dim);
  if (info) *info = e->resp_info;
  return GAIT_OK;
}

int gait_env_set_command(gait_env *e, const double cmd[2]) {
  if (!e || !cmd) return GAIT_E_INVAL;
  if (!isfinite(cmd[0]) || !isfinite(cmd[1])) return GAIT_E_NONFINITE;
  e->req_override[0] = cmd[0];
  e->req_override[1] = cmd[1];
  e->req_has_override = 1;
  return GAIT_OK;
}

int gait_env_priv(const gait_env *e, double *priv) {
  if (!e || !priv) return GAIT_E_INVAL;
  memcpy(priv, e->last_priv, sizeof e->last_priv);
  return GAIT_OK;
}

int gait_env_set_vx_weights(gait_env *e, const double w[GAIT_ENV_VX_BINS]) {
  if (!e || !w || !vx_weights_ok(w)) return GAIT_E_INVAL;
  memcpy(e->cfg.vx_weights, w, sizeof e->cfg.vx_weights);
  return GAIT_OK;
}

int gait_env_set_rand_scale(gait_env *e, double s) {
  if (!e || !(s >= 0 && s <= 1)) return GAIT_E_INVAL;
  e->cfg.rand.scale = s;
  e->cfg.rand.ramp_samples = 0;
  return GAIT_OK;
}

int gait_env_drawn(const gait_env *e, gait_env_draw *out) {
  if (!e || !out) return GAIT_E_INVAL;
  *out = e->draw;
  return GAIT_OK;
}

const gait_plant *gait_env_plant(const gait_env *e) { return e ? e->plant : NULL; }

/* --- batches -------------------------------------------------------------------------------------- */

enum { JOB_RESET = 1, JOB_STEP };

struct gait_envs {
  int n, obs_dim;
  /* per environment, n of each, allocated by gait_envs_make (the batch has no size cap of its own: the
   * build's QP workspaces, make TSC_NWORK=N, bound the controllers of one process) */
  gait_env **env;
  uint64_t *next_seed;
  uint64_t seed_stride;        /* an environment's next episode seed is its last one + this */
  /* the batch in progress: what each environment's job reads and writes (its own rows only) */
  int job;
  const double *actions;
  double *obs, *expert, *final_obs, *reward;
  int *done;
  gait_env_info *info;
  double (*final_priv)[GAIT_ENV_PRIV_DIM];  /* of each last step's final_obs */
  gait_env_draw *final_draw;                 /* of each last step's episode */
  mjModel *src;                /* the plants' parse with randomisation (their worlds' source) */
  int *rc;
  int next;                    /* atomic: the next environment to take */
  int left;                    /* atomic: environments not finished */
  /* the pool: nthreads - 1 helpers beside the caller */
  int nthreads, nhelpers;
  double spin_us;
  pthread_t *helper;           /* nthreads - 1 */
  pthread_mutex_t mu;
  pthread_cond_t cv;
  unsigned gen;                /* atomic: batches started (a helper waits for it to change) */
  int quit;
};

static void job_reset(gait_envs *v, int i) {
  gait_env *e = v->env[i];
  int rc = env_reset_here(e, v->next_seed[i], NULL);
  v->next_seed[i] += v->seed_stride;
  v->rc[i] = rc;
  if (rc) return;
  memcpy(v->obs + (size_t)i * v->obs_dim, e->resp_obs, sizeof(double) * (size_t)v->obs_dim);
  if (v->expert) memcpy(v->expert + 4 * i, e->resp_info.expert, sizeof e->resp_info.expert);
}

/* One step of environment i and, when its episode ends, the reset that starts the next. */
static void job_step(gait_envs *v, int i) {
  gait_env *e = v->env[i];
  const int d = v->obs_dim;
  double *o = v->obs + (size_t)i * d;
  int rc = env_step_here(e, v->actions + 4 * i);
  gait_env_info inf = e->resp_info;
  if (rc) { memset(&inf, 0, sizeof inf); inf.done = inf.fell = 1; inf.error = rc; }
  else memcpy(o, e->resp_obs, sizeof(double) * (size_t)d);
  v->reward[i] = inf.reward;
  v->done[i] = inf.done;
  if (v->final_obs) memcpy(v->final_obs + (size_t)i * d, o, sizeof(double) * (size_t)d);
  if (v->info) v->info[i] = inf;
  if (v->expert) memcpy(v->expert + 4 * i, inf.expert, sizeof inf.expert);
  memcpy(v->final_priv[i], e->last_priv, sizeof e->last_priv);
  v->final_draw[i] = e->draw;
  if (inf.done) {
    int r = env_reset_here(e, v->next_seed[i], NULL);
    v->next_seed[i] += v->seed_stride;
    if (!r) {
      memcpy(o, e->resp_obs, sizeof(double) * (size_t)d);
      if (v->expert) memcpy(v->expert + 4 * i, e->resp_info.expert, sizeof e->resp_info.expert);
    }
    if (!rc) rc = r;
  }
  v->rc[i] = rc;
}

/* Takes environments of the batch until none is left (the caller and each helper). */
static void run_jobs(gait_envs *v) {
  for (;;) {
    int i = __atomic_fetch_add(&v->next, 1, __ATOMIC_ACQ_REL);
    if (i >= v->n) return;
    if (v->job == JOB_RESET) job_reset(v, i);
    else job_step(v, i);
    __atomic_fetch_sub(&v->left, 1, __ATOMIC_RELEASE);
  }
}


/* A helper polls for the next batch for spin_us before sleeping: waking a thread whose virtual CPU
 * has gone idle cost this VM ~0.6 ms, a sixth of a planner step. It yields while polling, so the
 * caller's thread still gets the core. */
static void *helper_main(void *arg) {
  gait_envs *v = arg;
  unsigned seen = 0;
  for (;;) {
    const int64_t t0 = gait_clock_ns();
    while (__atomic_load_n(&v->gen, __ATOMIC_ACQUIRE) == seen && 1e-3 * (double)(gait_clock_ns() - t0) < v->spin_us)
      sched_yield();
    pthread_mutex_lock(&v->mu);
    while (__atomic_load_n(&v->gen, __ATOMIC_ACQUIRE) == seen && !v->quit) pthread_cond_wait(&v->cv, &v->mu);
    int quit = v->quit;
    seen = __atomic_load_n(&v->gen, __ATOMIC_ACQUIRE);
    pthread_mutex_unlock(&v->mu);
    if (quit) return NULL;
    run_jobs(v);
  }
}

/* Runs the batch set up in v on the pool and waits for it; the first failing environment's status. */
static int run_batch(gait_envs *v, int job) {
  v->job = job;
  __atomic_store_n(&v->left, v->n, __ATOMIC_RELAXED);
  __atomic_store_n(&v->next, 0, __ATOMIC_RELEASE);
  if (v->nhelpers) {
    pthread_mutex_lock(&v->mu);
    __atomic_fetch_add(&v->gen, 1, __ATOMIC_RELEASE);
    pthread_cond_broadcast(&v->cv);
    pthread_mutex_unlock(&v->mu);
  }
  run_jobs(v);
  while (__atomic_load_n(&v->left, __ATOMIC_ACQUIRE) > 0) sched_yield();
  for (int i = 0; i < v->n; i++)
    if (v->rc[i]) return v->rc[i];
  return GAIT_OK;
}

static int online_cpus(void) {
  long n = sysconf(_SC_NPROCESSORS_ONLN);
  return n > 0 ? (int)n : 1;
}

int gait_envs_make(const gait_env_config *cfg, int n, gait_envs **out, char *err, int errlen) {
  if (!out || n < 1) return GAIT_E_INVAL;
  *out = NULL;
  gait_envs *v = calloc(1, sizeof *v);
  if (!v) return GAIT_E_NOMEM;
  const size_t un = (size_t)n;
  v->env = calloc(un, sizeof *v->env);
  v->next_seed = calloc(un, sizeof *v->next_seed);
  v->final_priv = calloc(un, sizeof *v->final_priv);
  v->final_draw = calloc(un, sizeof *v->final_draw);
  v->rc = calloc(un, sizeof *v->rc);
  v->helper = calloc(un, sizeof *v->helper);
  if (!v->env || !v->next_seed || !v->final_priv || !v->final_draw || !v->rc || !v->helper) {
    gait_envs_free(v);
    return GAIT_E_NOMEM;
  }
  gait_env_config c;
  if (cfg) c = *cfg; else gait_env_config_default(&c);
  mjModel *mj = NULL, *plant_mj = NULL;
  int rc = check_config(&c, err, errlen);
  if (!rc) rc = load_models(&c, &mj, &plant_mj, err, errlen);
  for (int i = 0; i < n && !rc; i++) {
    rc = env_make(&c, mj, plant_mj ? plant_mj : mj, i, &v->env[i], err, errlen);
    if (!rc) { v->n = i + 1; v->env[i]->batch_n = n; v->final_draw[i] = v->env[i]->draw; }
  }
  if (!rc && rand_any(&c.rand)) {  /* the plants' parse stays, the per-episode worlds' source */
    v->src = plant_mj ? plant_mj : mj;
    if (plant_mj) plant_mj = NULL; else mj = NULL;
  }
  free_models(mj, plant_mj);
  if (rc) { gait_envs_free(v); return rc; }
  v->obs_dim = v->env[0]->obs_dim;
  v->nthreads = c.threads > 0 ? c.threads : online_cpus();
  if (v->nthreads > n) v->nthreads = n;
  v->spin_us = c.wait_spin_us;
  pthread_mutex_init(&v->mu, NULL);
  pthread_cond_init(&v->cv, NULL);
  for (int k = 0; k < v->nthreads - 1; k++) {
    if (pthread_create(&v->helper[k], NULL, helper_main, v)) {
      if (err && errlen > 0) snprintf(err, (size_t)errlen, "cannot start the batch's threads");
      gait_envs_free(v);
      return GAIT_E_NOMEM;
    }
    v->nhelpers = k + 1;
  }
  *out = v;
  return GAIT_OK;
}

void gait_envs_free(gait_envs *v) {
  if (!v) return;
  if (v->nthreads) {
    pthread_mutex_lock(&v->mu);
    v->quit = 1;
    pthread_cond_broadcast(&v->cv);
    pthread_mutex_unlock(&v->mu);
    for (int k = 0; k < v->nhelpers; k++) pthread_join(v->helper[k], NULL);
    pthread_cond_destroy(&v->cv);
    pthread_mutex_destroy(&v->mu);
  }
  for (int i = 0; i < v->n; i++) gait_env_free(v->env[i]);
  if (v->src) mj_deleteModel(v->src);
  free(v->env);
  free(v->next_seed);
  free(v->final_priv);
  free(v->final_draw);
  free(v->rc);
  free(v->helper);
  free(v);
}

int gait_envs_count(const gait_envs *v) { return v ? v->n : 0; }

int gait_envs_threads(const gait_envs *v) { return v ? v->nthreads : 0; }

int gait_envs_set_vx_weights(gait_envs *v, const double w[GAIT_ENV_VX_BINS]) {
  if (!v || !w || !vx_weights_ok(w)) return GAIT_E_INVAL;
  for (int i = 0; i < v->n; i++) gait_env_set_vx_weights(v->env[i], w);
  return GAIT_OK;
}

int gait_envs_set_rand_scale(gait_envs *v, double s) {
  if (!v || !(s >= 0 && s <= 1)) return GAIT_E_INVAL;
  for (int i = 0; i < v->n; i++) gait_env_set_rand_scale(v->env[i], s);
  return GAIT_OK;
}

int gait_envs_drawn(const gait_envs *v, gait_env_draw *draw, gait_env_draw *final) {
  if (!v || !draw) return GAIT_E_INVAL;
  for (int i = 0; i < v->n; i++) {
    draw[i] = v->env[i]->draw;
    if (final) final[i] = v->final_draw[i];
  }
  return GAIT_OK;
}

int gait_envs_priv(const gait_envs *v, double *priv, double *final_priv) {
  if (!v || !priv) return GAIT_E_INVAL;
  for (int i = 0; i < v->n; i++) {
    memcpy(priv + (size_t)i * GAIT_ENV_PRIV_DIM, v->env[i]->last_priv, sizeof v->env[i]->last_priv);
    if (final_priv) memcpy(final_priv + (size_t)i * GAIT_ENV_PRIV_DIM, v->final_priv[i], sizeof v->final_priv[i]);
  }
  return GAIT_OK;
}

int gait_envs_reset(gait_envs *v, uint64_t seed, double *obs, double *expert) {
  return gait_envs_reset_slice(v, seed, 0, v ? v->n : 0, obs, expert);
}

int gait_envs_reset_slice(gait_envs *v, uint64_t seed, int first, int total, double *obs, double *expert) {
  if (!v || !obs || first < 0 || total < first + v->n) return GAIT_E_INVAL;
  for (int i = 0; i < v->n; i++) {
    v->next_seed[i] = seed + (uint64_t)first + (uint64_t)i;
    v->env[i]->batch_n = total;  /* rand.ramp_samples counts the whole batch's samples */
  }
  v->seed_stride = (uint64_t)total;
  v->obs = obs;
  v->expert = expert;
  return run_batch(v, JOB_RESET);
}

int gait_envs_step(gait_envs *v, const double *actions, double *obs, double *expert, double *final_obs,
                   double *reward, int *done, gait_env_info *info) {
  if (!v || !actions || !obs || !reward || !done) return GAIT_E_INVAL;
  v->actions = actions;
  v->obs = obs;
  v->expert = expert;
  v->final_obs = final_obs;
  v->reward = reward;
  v->done = done;
  v->info = info;
  return run_batch(v, JOB_STEP);
}
