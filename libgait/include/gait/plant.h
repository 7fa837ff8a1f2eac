/* The simulation layer (libgait_sim): the simulated robot, MuJoCo stepping an MJCF (models/digit.xml by
 * default) in a world (gait_world: the robot as built, its sensors and actuators, the ground). Used by
 * `gaitctl sim`, the robot side of `gaitctl sim --lcm` and the training environment; a robot process
 * links only the core (gait/gait.h) and never this. No allocation after make.
 *
 * The plant need not be the controller's model. Its state and torques are always Digit's reduced
 * layout (gait/layout.h: qpos 31, qvel 30, 20 motors). A plant MJCF of that shape is used as it is;
 * any other (models/digit_closed.xml: closed leg loops, springs) goes through an adapter that finds,
 * by name, the free joint `base`, the 24 joints (gait_joint_name's "l_hip_roll" is the MJCF's
 * "left-hip-roll") and the 20 motors (named as their joints, except "left-toe-A"/"left-toe-B" for the
 * motors of toe pitch and roll). The adapter reports the joints as their encoders measure them and
 * leaves out what the reduced state has no place for (heel springs, cranks, rods). A motor whose
 * plant actuator drives another joint than the reduced one (a toe crank) gets the motor torque that
 * gives the controller's joint torque through the loop closures: tau_motor = J^-T tau_joint, with J
 * the derivative of the actuated joints by the reduced ones under the `connect` equalities at the
 * plant's current state. */
#ifndef GAIT_PLANT_H
#define GAIT_PLANT_H
#include <stdint.h>
#include "gait/api.h"
#include "gait/controller.h"
#include "gait/fall.h"
#ifdef __cplusplus
extern "C" {
#endif

struct mjModel_;
struct mjData_;
typedef struct gait_plant gait_plant;

/* The world a plant simulates: what differs from the MJCF as written. gait_world_default gives the
 * value beside each field, which changes nothing: such a plant steps bit for bit as the MJCF alone.
 * Every random draw comes from `seed` (gait/rng.h): the same world gives the same plant and run. */
#define GAIT_WORLD_DELAY_MAX 1000  /* ticks */
typedef struct {
  uint64_t seed;              /* the draws below: body and encoder offsets, rough ground, noise (0) */
  /* the robot as built */
  double mass_scale;          /* every body's mass and inertia x this, 0.2..5 (1) */
  double mass_rand;           /* then each body's mass and inertia x (1 + U(-r, r)), 0..0.9 (0) */
  double com_rand;            /* each body's centre of mass moved by U(-c, c) on each axis, m, 0..0.2 (0) */
  double friction;            /* sliding friction of the soles on the ground, 0.01..5; 0: the model's (0) */
  double damping_scale;       /* every joint's damping x this, 0..100 (1) */
  double armature_scale;      /* every joint's armature x this, 0..100 (1) */
  /* the actuators */
  double torque_scale;        /* every motor's torque limit (ctrlrange) x this, 0.01..10 (1) */
  int delay_ticks;            /* a torque is applied this many gait_plant_set_torque calls after it was
                                 set, 0..GAIT_WORLD_DELAY_MAX; zero torque before (0) */
  double torque_noise;        /* normal noise on each applied motor torque, std, N m at the joint, 0..1000 (0) */
  /* the sensors, as gait_plant_state reports them: noise is normal, drawn afresh after every step
   * (std), bias is constant; the base position is reported exactly */
  double enc_noise, enc_bias; /* the 24 joint angles, rad, std 0..0.5, bias -0.5..0.5 (0, 0) */
  double enc_offset;          /* and each joint a fixed offset U(-o, o), rad, 0..0.5 (0) */
  double enc_vel_noise;       /* the 24 joint rates, std, rad/s, 0..50 (0) */
  double ori_noise;           /* base orientation: turned by a rotation vector (base frame) of this std
                                 per axis, rad, 0..0.5 (0) */
  double ori_bias[3];         /* and by this one, rad, each -0.5..0.5 (0) */
  double gyro_noise, gyro_bias[3]; /* base angular velocity (base frame), rad/s: std 0..10, bias -10..10 (0) */
  double vel_noise, vel_bias[3];   /* base linear velocity (world frame), m/s: std 0..10, bias -10..10 (0) */
  /* the ground (0 everywhere on the MJCF's flat floor): height z(x, y) = x tan(slope_pitch)
   * + y tan(slope_roll) + stairs + rough */
  double slope_pitch, slope_roll; /* rad, each -0.5..0.5 (0, 0): the ground rises along +x, +y */
  double step_height;         /* stairs: from x = step_distance on, the ground rises by step_height at
                                 every step_distance along +x; m, -0.5..0.5 (0) */
  double step_distance;       /* m, 0.1..ground_extent when step_height is not 0 (0) */
  double rough_amplitude;     /* rough ground: heights uniform in +-amplitude on a square lattice of
                                 rough_wavelength, smoothly interpolated; flat within 0.5 m of the
                                 origin, fully rough beyond 1 m; m, 0..0.5 (0) */
  double rough_wavelength;    /* m, 0.1..20 when rough_amplitude is not 0 (1) */
  double ground_extent;       /* stairs and rough ground are a heightfield over +-extent in x and y
                                 (there is no ground beyond), m, 1..100 (10) */
  double ground_cell;         /* its grid spacing, m, 0.005..1, at most 4 M points (0.02) */
} gait_world;

GAIT_API void gait_world_default(gait_world *w);
/* GAIT_OK, or GAIT_E_INVAL with a one-line reason in err (may be NULL) naming the field. */
GAIT_API int gait_world_check(const gait_world *w, char *err, int errlen);
/* 1 when w (NULL: the default) changes nothing of the MJCF, else 0. */
GAIT_API int gait_world_is_default(const gait_world *w);
/* Parses the plant MJCF path (NULL: gait_default_model_path()) with the world's ground (w NULL: the
 * default): a slope tilts the `floor` plane; stairs and rough ground replace it by a heightfield geom
 * of the same name, so the model's contact pairs keep working. Checks that the adapter can map it.
 * On success *out owns the model (mj_deleteModel); GAIT_E_MODEL or GAIT_E_INVAL with a reason in err
 * otherwise. The rest of the world is applied by gait_plant_make_world_mj. */
GAIT_API int gait_world_load(const char *path, const gait_world *w, struct mjModel_ **out, char *err, int errlen);


/* Parses model_path (NULL: gait_default_model_path()); the plant starts in the "stand" keyframe. */
GAIT_API int gait_plant_make(const char *model_path, gait_plant **out, char *err, int errlen);
/* The same from a model already parsed (copied), e.g. the controller's own (gait_model_mjmodel). */
GAIT_API int gait_plant_make_mj(const struct mjModel_ *mj, gait_plant **out);
/* The same in world w (NULL: the default; checked as gait_world_check). For _mj, mj comes from
 * gait_world_load with a world of the same ground (GAIT_E_MODEL otherwise); a batch of plants that
 * differ only in everything else (seed, masses, noise) shares one parse. Everything is allocated
 * here: the delay line holds delay_ticks torques. */
GAIT_API int gait_plant_make_world(const char *model_path, const gait_world *w, gait_plant **out, char *err,
                                   int errlen);
GAIT_API int gait_plant_make_world_mj(const struct mjModel_ *mj, const gait_world *w, gait_plant **out, char *err,
                                      int errlen);
/* The plant's world: the one it was made in, or the last gait_plant_set_world's. */
GAIT_API const gait_world *gait_plant_world(const gait_plant *p);
/* Puts the plant in world w, without parsing: the model is restored from src, the parse the plant was
 * made from (GAIT_E_MODEL if it is not), w is applied as at make, and the plant is reset to its
 * current true state (gait_plant_reset). w must fit the world the plant was made in (GAIT_E_INVAL and
 * a reason otherwise): delay_ticks at most its, a heightfield ground (stairs, rough) only if it had one,
 * with the same ground_extent and ground_cell, heights within its elevation range and a rough lattice
 * no larger; a slope on either ground. So a plant made in the widest world of a range takes any world
 * of that range (the training environment's per-episode worlds). Allocates nothing. */
GAIT_API int gait_plant_set_world(gait_plant *p, const struct mjModel_ *src, const gait_world *w, char *err,
                                  int errlen);
/* 1 when the plant's MJCF is not of the reduced layout and goes through the adapter (above). */
GAIT_API int gait_plant_adapted(const gait_plant *p);
/* Restarts the plant's noise streams (sensors, torques) at seed and draws the current state's sensor
 * noise again; gait_plant_reset restarts them at the last seed given (world.seed at make). */
GAIT_API int gait_plant_reseed(gait_plant *p, uint64_t seed);
/* The ground's height under (x, y), world frame, m (0 on the MJCF's floor). */
GAIT_API double gait_plant_ground_height(const gait_plant *p, double x, double y);
/* gait_fall_test of the true base pose against the ground under the base. */
GAIT_API gait_fall gait_plant_fallen(const gait_plant *p);
GAIT_API void gait_plant_free(gait_plant *p);
/* qvel may be NULL (zero velocity). Time restarts at 0, the delay line holds zeros, the noise streams
 * restart. On an adapted plant the joints the reduced state has no place for are solved to close the
 * loops (from the MJCF's "stand" keyframe on). On ground that is not flat the base is then moved up or
 * down so that the lowest sole contact point touches the ground. */
GAIT_API int gait_plant_reset(gait_plant *p, const double qpos[GAIT_NQ], const double qvel[GAIT_NV]);
/* The state as the robot's sensors report it (utime from simulation time): the world's sensor noise,
 * biases and encoder offsets on the true state. */
GAIT_API int gait_plant_state(const gait_plant *p, gait_state *s);
/* The true state, in the same layout. */
GAIT_API int gait_plant_true_state(const gait_plant *p, gait_state *s);
/* Joint torques in Digit's motor order. They enter the world's delay line; the one leaving it gets the
 * torque noise, is mapped onto the plant's actuators and clamped to the motors' limits. */
GAIT_API int gait_plant_set_torque(gait_plant *p, const double tau[GAIT_NU]);
/* The joint torques being applied, in Digit's motor order (after delay, noise and the limits; on an
 * adapted plant's linkage, J^T of its motor torques). */
GAIT_API int gait_plant_applied_torque(const gait_plant *p, double tau[GAIT_NU]);
/* External force (world frame, N) on the base, held until changed. */
GAIT_API int gait_plant_set_push(gait_plant *p, double fx, double fy, double fz);
/* A viewer's mouse perturbation: a wrench (world frame; force N, then torque N m, about the body's
 * centre of mass) on MuJoCo body `body`, on top of the push, held until changed; body <= 0 or a
 * NULL wrench removes it. Cleared by gait_plant_reset. */
GAIT_API int gait_plant_set_perturb(gait_plant *p, int body, const double wrench[6]);
/* Advance by dt seconds (a whole number of physics steps). GAIT_E_NONFINITE if the state blew up. */
GAIT_API int gait_plant_step(gait_plant *p, double dt);
/* Run MuJoCo's position and velocity stages at the current state now (mj_step1): the next
 * gait_plant_step then only completes its first physics step (mj_step2), with the same result. */
GAIT_API int gait_plant_prepare(gait_plant *p);
/* gait_tick on the plant's true state (gait_plant_state), for a controller driving this plant. After
 * gait_plant_prepare, when the plant reports its true state (no sensor noise, bias or offset) and
 * the controller's model is identical to the plant's (compared once per controller model), the robot-model terms are read from the plant's prepared MuJoCo data
 * (gait_tick_staged) instead of the controller's own pass over the same stages; otherwise it is a plain
 * gait_tick. Either way the output is bit-identical to gait_tick's (tests/c/test_env.c), and the status
 * is gait_tick's. The training environment ticks this way; `gaitctl sim` keeps gait_tick, whose time it
 * reports as the robot's controller cost. */
GAIT_API int gait_tick_plant(const gait_model *m, gait_data *d, gait_plant *p, const gait_command *cmd,
                    gait_output *out);
GAIT_API double gait_plant_time(const gait_plant *p);
GAIT_API double gait_plant_timestep(const gait_plant *p);
/* For renderers: the plant's own MuJoCo model and data (read-only use). */
GAIT_API const struct mjModel_ *gait_plant_mjmodel(const gait_plant *p);
GAIT_API const struct mjData_ *gait_plant_mjdata(const gait_plant *p);

#ifdef __cplusplus
}
#endif
#endif
