/* The training environment (libgait_env) of the latent-state gait policy: the same controller as `gaitctl sim`
 * (gait_tick at 1 kHz, task-space QP, MuJoCo plant) with the 50 Hz planner's action supplied by
 * the caller through the controller's planner hook, so training and deployment share one code path.
 *
 *   reset(seed, command) -> observation s_0
 *   step(a_k)            -> s_{k+1}, reward r_k, done, info
 *
 * An environment step is one planner step of the controller: the caller's action is what the
 * planner returns at that step, and the step ends at the controller's next planner call (every
 * planner_dt, and at each touchdown, exactly as the deployed latent planner is called).
 * Observation s = (z, e_vbar, v^d, a_{k-1}) from gait_latent_state (gait/latent.h): z is the
 * compiled encoder of weights/ on the controller's features, so training sees what deployment
 * computes. Reward (the paper's):
 *   r_k = w_v exp(-|vbar - v^d|^2) + w_L exp(-|L_CoM|^2) + w_a exp(-|a_k - a_{k-1}|^2)
 * (v_sigma, 1 m/s by default, widens or narrows the velocity term: exp(-|vbar - v^d|^2 / v_sigma^2);
 * the paper's is 1, under which a 0.3 m/s error costs only 9 % of the term; w_clamp > 0, not in the
 * paper, also subtracts w_clamp for each landing target of the step that the controller had to move
 * so that the feet do not cross)
 * with vbar, v^d and L_CoM (centroidal angular momentum) as the planner input has them at the
 * step's end, a_{k-1} the action before a_k (a_{-1} = 0; actions in the policy's frame). A step that ends in a fall earns 0.
 * Episodes end at a fall (gait_plant_fallen: gait_fall_test of gait/fall.h against the ground under the base),
 * a controller error, or after max_steps steps (truncated: s is then the state to bootstrap from).
 * Initial state: the stand keyframe with normal noise on the driven joints and the base velocity;
 * with init_alip_steps > 0, the ALIP planner then walks a number of planner steps drawn uniformly
 * from 0..init_alip_steps at the episode's command before the caller's first step, so episodes
 * also start at speed (reference-state initialisation; not in the paper, which starts standing).
 * Those steps are not the caller's: they earn no reward and do not count in steps or max_steps,
 * and an episode whose warm-up falls is started again standing (same seed, no warm-up).
 * The command is uniform over [vx_min, vx_max] x [vy_min, vy_max] (unless given at reset) and is
 * redrawn with probability cmd_change_prob at each step; with height_max > 0 (not in the paper) each
 * draw also moves the commanded base height to a new goal, in ramps of height_rate. Each episode may
 * also draw a push and the plant's world (config.rand, gait_env_rand below: none by default).
 *
 * Each environment owns its gait_model, gait_data and plant. Its simulation runs as a coroutine on
 * a stack of its own (the controller calls the planner from inside gait_tick, so the simulation
 * pauses in the hook until the next action): gait_env_step runs it on the calling thread, and a
 * batch (gait_envs) steps its environments on a pool of threads, the caller's among them, each
 * taking the next environment not yet stepped. Each environment claims one of the TSC's generated
 * QP workspaces (gait_tsc_capacity(), 8 by default). Nothing allocates after make. Results depend
 * only on the seed and the actions, never on thread timing or on which thread ran a step. One
 * environment or batch must not be used from two threads at once. */
#ifndef GAIT_ENV_H
#define GAIT_ENV_H
#include "gait/api.h"
#include <stddef.h>
#include <stdint.h>
#include "gait/latent.h"
#include "gait/plant.h"
#ifdef __cplusplus
extern "C" {
#endif

#define GAIT_ENV_OBS_MAX GAIT_POLICY_IN_MAX(GAIT_LATENT_MAX)
#define GAIT_ENV_THREADS_MAX 1024  /* config.threads at most */
#define GAIT_ENV_VX_BINS 8 /* equal bins of [vx_min, vx_max] that vx_weights weighs */
#define GAIT_ENV_FF_KNOTS 17 /* equally spaced commands vx_min..vx_max of expert_vx_ff */
/* The privileged state a critic may see beside the observation (never the policy: deployment has
 * only s): the encoder's input x (61, gait/features.h), the time into the current step over the step
 * duration, and the stance side (+1 right stance, -1 left: the policy frame's mirror sign). */
#define GAIT_ENV_PRIV_DIM (GAIT_NX + 2)

/* A range [lo, hi] of a per-episode draw (gait_env_rand); lo = hi = 0: not drawn. */
typedef struct { double lo, hi; } gait_env_range;

/* Per-episode randomisation: pushes and the plant's world. All zero (gait_env_config_default): none, and
 * the environment runs exactly as without it. Every draw comes from a stream of the episode's seed of its
 * own, so commands and initial states are those of the same seed without randomisation.
 *
 * The curriculum: a scale s in [0, 1] (scale; with ramp_samples > 0, min(1, samples / ramp_samples),
 * samples the environment steps its batch has taken: each environment's steps x the batch's size) moves
 * every draw from its nominal value: value = nominal + s (U(lo, hi) - nominal). The nominal values are
 * config.world's (a friction of 0 there: the model's sole friction), and 0 N for a push; s = 0 gives
 * config.world. A push's onset, phase, direction and duration are not scaled.
 *
 * The world of each episode is config.world with the drawn fields replaced, and its seed drawn (the
 * bodies' mass and CoM draws of mass_rand and com_rand, the sensor noise); it is applied to the plant
 * through gait_plant_set_world, the code path of `gaitctl sim`'s world, without parsing the model again:
 * the plant is made in the widest world of the ranges (its delay line, and for rough ground a heightfield
 * over the largest slopes and amplitude: each episode fills it). */
typedef struct {
  double scale;             /* s when ramp_samples is 0 (1) */
  double ramp_samples;      /* > 0: s ramps from 0 to 1 over this many of the batch's samples (0) */
  /* a push on the base: in an episode with probability push_prob, force U(push_force) N (scaled by s)
   * along the world-frame horizontal direction U(push_dir) rad from +x, from simulated time
   * U(push_onset) s after the reset for U(push_dur) s; with push_phase.hi > 0 it starts instead in the
   * first step that begins after that time (at its touchdown), at the first tick whose step phase (0 at
   * touchdown, 1 at the next) is at least U(push_phase) */
  double push_prob;
  gait_env_range push_force, push_dir, push_onset, push_dur, push_phase;
  /* the world (gait/plant.h's fields) */
  gait_env_range mass_scale, mass_rand, com_rand, friction;
  gait_env_range delay_ticks;   /* ticks: uniform over the range's integers (then scaled and rounded) */
  gait_env_range enc_noise, enc_bias, gyro_noise, gyro_bias, vel_noise, vel_bias, ori_noise, ori_bias;
                                /* a bias is drawn for each axis */
  gait_env_range slope_pitch, slope_roll, rough_amplitude;
} gait_env_rand;

/* What an episode drew (gait_env_drawn): for audits and tests. */
typedef struct {
  double scale;             /* the curriculum's s at the draw */
  int push;                 /* the episode has a push */
  double push_force[2];     /* N, world frame x, y */
  double push_onset, push_dur, push_phase; /* s, s, step phase (-1: by time only) */
  double push_start;        /* simulated time at which it started (-1: not yet) */
  gait_world world;         /* the plant's world in this episode */
} gait_env_draw;

typedef struct {
  const char *model_path;   /* the controller's MJCF; NULL: gait_default_model_path() */
  int latent_n;             /* 2, 4 or 8: which encoder of weights/ makes z */
  int policy_layout;        /* the observation's layout (gait_policy_layout, gait/mlp.h): the paper's (0,
                               the default) or the turning one, which appends the yaw-rate command */
  int max_steps;            /* planner steps per episode (600) */
  double init_q_std;        /* rad, noise on the driven joints about the stand keyframe (0.02) */
  double init_v_std;        /* m/s, noise on the base's horizontal velocity (0.05) */
  int init_alip_steps;      /* 0 (the default): start standing; K > 0: ALIP first walks U{0..K}
                               planner steps at the command (above) */
  double expert_integral;   /* 0 (the default): info.expert is ALIP on the executed a_{k-1}, whose
                               velocity offsets are its integral correction's state, so a caller that
                               executes other offsets (an imitation that zeroes them) resets that
                               correction every step; > 0: the expert keeps its own integral state over
                               the episode, as ALIP does when it walks itself, bounded by this (m/s;
                               ALIP's own bound is 0.4), so its landing points carry the correction
                               that makes the mean velocity the command's whatever offsets the caller
                               executes */
  double expert_vx_ff[GAIT_ENV_FF_KNOTS]; /* all 0 (the default): none; else the expert's integral
                               state is not a state but this function of the command: the velocity
                               correction along the heading (m/s) at the GAIT_ENV_FF_KNOTS equally spaced
                               commands vx_min..vx_max, linear between them and held past the ends,
                               with no lateral one. So the labels depend on nothing the policy does not
                               see (excludes expert_integral). `python -m train imitate --expert-ff`
                               measures it: where expert_integral's state settles at a held command */
  double vx_min, vx_max;    /* command range, m/s ([-0.75, 1.4]) */
  double vy_min, vy_max;    /* ([-0.2, 0.2]) */
  double wz_min, wz_max;    /* yaw-rate command range, rad/s, within +-GAIT_YAW_RATE_MAX ([0, 0], the
                               paper's: no turning, and no draw, so trajectories stay as without it);
                               drawn with each command, uniform; 0 for a command given at reset or
                               by gait_env_set_command */
  double cmd_change_prob;   /* per step (1/150: a new command every 3 s on average) */
  double cmd_hold_prob;     /* per episode: the probability that the episode keeps its first command
                               throughout (0, the default: every episode redraws with cmd_change_prob) */
  double vx_weights[GAIT_ENV_VX_BINS]; /* all 0 (the default): v_x^d uniform over its range; else a
                               drawn v_x^d falls in bin b with probability w_b / sum w, uniform within
                               it (a command curriculum: train/ppo.py --cmd-curriculum) */
  double height_min, height_max; /* m; both 0 (the default): the controller's base height (1.0 m)
                               throughout, the paper's; else each command draw also draws a base-height
                               goal uniform over [height_min, height_max] (within (0.5, 1.3)), which the
                               commanded height approaches from 1.0 m at height_rate */
  double height_rate;       /* m/s (0.1) */
  double w_v, w_L, w_a;     /* reward weights (0.6, 0.3, 0.1) */
  double v_sigma;           /* m/s, width of the velocity term (1: the paper's) */
  double w_clamp;           /* subtracted from a step's reward for each landing target the controller
                               moved during it to keep the feet from crossing (gait_config.min_step_y);
                               0, the default, is the paper's reward */
  double action_bound[4];   /* actions (policy frame) are clipped to +-bound (0.8, 0.8, 0.5, 0.5:
                               nets.py's scale) */
  double wait_spin_us;      /* a batch's pool threads poll this long for the next batch before
                               sleeping (2000; 0: sleep at once): waking a sleeping thread can cost
                               a large part of a planner step on a virtual machine. Does not change
                               any result. */
  int threads;              /* a batch's threads, the caller's included (0: one per online CPU);
                               never more than its environments. Does not change any result. */
  const char *plant_path;   /* the simulated robot's MJCF (gait/plant.h: another structure goes through
                               the adapter); NULL: model_path's */
  gait_world world;         /* the plant's world (gait_world_default: none); environment i of a batch
                               uses seed world.seed + i, and each episode restarts the plant's noise
                               streams from the episode's seed. Falls are judged against its ground. */
  gait_env_rand rand;       /* per-episode pushes and worlds (none) */
} gait_env_config;

GAIT_API void gait_env_config_default(gait_env_config *c);
/* sizeof(gait_env_config) and sizeof(gait_env_info): bindings check their own layouts against these */
GAIT_API size_t gait_env_config_size(void);
GAIT_API size_t gait_env_info_size(void);
GAIT_API size_t gait_env_draw_size(void);
GAIT_API int gait_env_priv_dim(void);  /* GAIT_ENV_PRIV_DIM, for bindings */

typedef struct {
  double reward, r_v, r_L, r_a;  /* reward and its unweighted terms */
  int done;                 /* the episode ended with this step */
  int fell;                 /* ... by a fall (or a controller error: see error) */
  int truncated;            /* ... at max_steps */
  int error;                /* gait_status of a controller/plant failure that ended it, else 0 */
  long steps;               /* planner steps taken in this episode */
  double t;                 /* simulated time, s */
  double cmd[2];            /* the command v^d, world frame */
  double vbar[2];           /* the controller's average base velocity, world frame */
  double L_com[3];          /* centroidal angular momentum, kg m^2/s */
  double base[3];           /* base position, m */
  double expert[4];         /* the ALIP planner's action on this same planner input, policy frame */
  long fallback_ticks;      /* QP fallback ticks in this episode */
  int stance;               /* the controller's stance foot (GAIT_LEFT / GAIT_RIGHT) at this step */
  double step_t;            /* time since that step's touchdown, s (hindsight labels, analysis) */
  long target_clamps;       /* landing targets the controller moved in this episode to keep the feet
                               from crossing (gait_config.min_step_y), up to the previous step */
  long retarget_limits;     /* retargets the controller shortened in this episode (gait_config.retarget_accel) */
  long ticks;               /* controller ticks in this episode */
  long qp_iters;            /* OSQP iterations in this episode, summed over its ticks: qp_iters /
                               ticks is what the QP cost per tick (a failing QP runs to max_iter) */
} gait_env_info;

typedef struct gait_env gait_env;

GAIT_API int gait_env_make(const gait_env_config *cfg, gait_env **out, char *err, int errlen);
GAIT_API void gait_env_free(gait_env *e);
/* Observation length N + 8. */
GAIT_API int gait_env_obs_dim(const gait_env *e);
/* Starts an episode. cmd NULL: drawn from the range. obs receives N + 8 values; info may be NULL. */
GAIT_API int gait_env_reset(gait_env *e, uint64_t seed, const double cmd[2], double *obs, gait_env_info *info);
/* One planner step with action a in the latent policy's frame (gait/latent.h: the swing foot's landing
 * point relative to the base in the heading frame, its lateral component positive towards the swing side;
 * then the base-velocity offsets), clipped to config.action_bound. GAIT_E_STATE when no episode runs
 * (never reset, or done). */
GAIT_API int gait_env_step(gait_env *e, const double a[4], double *obs, gait_env_info *info);
/* Overrides the command from the next step on (evaluation profiles); a reset drops an override not yet taken. */
GAIT_API int gait_env_set_command(gait_env *e, const double cmd[2]);
/* The privileged state (GAIT_ENV_PRIV_DIM values) of the last observation returned. */
GAIT_API int gait_env_priv(const gait_env *e, double *priv);
/* Replaces config.vx_weights for the commands drawn from now on. GAIT_E_INVAL unless every weight is
 * finite and >= 0. */
GAIT_API int gait_env_set_vx_weights(gait_env *e, const double w[GAIT_ENV_VX_BINS]);
/* Sets the curriculum's s (0..1, GAIT_E_INVAL otherwise) for the episodes started from now on, and
 * stops the ramp (config.rand.ramp_samples = 0). */
GAIT_API int gait_env_set_rand_scale(gait_env *e, double s);
/* What the episode in progress (the last reset's) drew. */
GAIT_API int gait_env_drawn(const gait_env *e, gait_env_draw *out);
/* The environment's plant (read-only use: its world, ground, applied torques). */
GAIT_API const gait_plant *gait_env_plant(const gait_env *e);

/* A batch of n environments stepped in parallel (config.threads threads); n has no cap of its own, but each
 * environment's controller claims one of the build's QP workspaces (make TSC_NWORK=N, 8 by default), so
 * a process holds at most that many (GAIT_E_NOMEM past it). A finished episode restarts at
 * once with the next seed of its environment (seed_i, seed_i + n, seed_i + 2n, ...); its step
 * returns the new episode's first observation in obs, and the finished episode's last observation
 * in final_obs (the bootstrap state when truncated). */
typedef struct gait_envs gait_envs;
GAIT_API int gait_envs_make(const gait_env_config *cfg, int n, gait_envs **out, char *err, int errlen);
GAIT_API void gait_envs_free(gait_envs *v);
GAIT_API int gait_envs_count(const gait_envs *v);
/* The threads that step the batch, the caller's included. */
GAIT_API int gait_envs_threads(const gait_envs *v);
/* gait_env_set_vx_weights on each environment of the batch (between steps). */
GAIT_API int gait_envs_set_vx_weights(gait_envs *v, const double w[GAIT_ENV_VX_BINS]);
/* gait_env_set_rand_scale on each environment of the batch (between steps). */
GAIT_API int gait_envs_set_rand_scale(gait_envs *v, double s);
/* The draws (n of them) of the episodes in progress, and (final, may be NULL) of the episodes each
 * environment's last step ended (where done; else the one in progress). */
GAIT_API int gait_envs_drawn(const gait_envs *v, gait_env_draw *draw, gait_env_draw *final);
/* The privileged state (n x GAIT_ENV_PRIV_DIM) of each observation the last reset or step returned
 * in obs, and (final_priv, may be NULL) of each last step's final_obs. */
GAIT_API int gait_envs_priv(const gait_envs *v, double *priv, double *final_priv);
/* obs: n x (N+8). seed: environment i starts from seed + i. expert (n x 4, may be NULL): the ALIP
 * planner's action for each returned observation (imitation data, baselines). */
GAIT_API int gait_envs_reset(gait_envs *v, uint64_t seed, double *obs, double *expert);
/* The same for a batch that is environments first..first+n-1 of a larger one of `total` (split across
 * processes): each environment's episode seeds are those it would have there (seed + first + i, then
 * + total per episode, and rand.ramp_samples counts `total` environments' samples); made with
 * world.seed + first, it steps as that batch's environment would. */
GAIT_API int gait_envs_reset_slice(gait_envs *v, uint64_t seed, int first, int total, double *obs, double *expert);
/* actions n x 4; obs, final_obs n x (N+8); expert n x 4 (for obs); reward n; done n; info n (the
 * finished step's). expert, final_obs and info may be NULL. */
GAIT_API int gait_envs_step(gait_envs *v, const double *actions, double *obs, double *expert, double *final_obs,
                   double *reward, int *done, gait_env_info *info);

/* The reward of one step (the formula above), for the environment and its tests. Terms go to
 * terms[3] = (r_v, r_L, r_a) when not NULL. */
GAIT_API double gait_env_reward(const gait_env_config *c, const double vbar[2], const double vd[2], const double L_com[3],
                       const double a[4], const double a_prev[4], double terms[3]);

#ifdef __cplusplus
}
#endif
#endif
