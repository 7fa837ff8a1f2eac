/* The 50 Hz planner interface: the ALIP foot-placement planner and the latent-state policy
 * produce the same action a = (p_sw^x, p_sw^y, v_x, v_y), so either can drive the controller.
 *   a[0], a[1]: landing position of the swing foot relative to the base, m, in the heading frame
 *               (world axes rotated by the base yaw);
 *   a[2], a[3]: offsets added to the commanded base velocity, m/s, heading frame.
 * Dependency-free C99; no allocation. */
#ifndef GAIT_PLANNER_H
#define GAIT_PLANNER_H
#include "gait/api.h"
#include "gait/layout.h"
#ifdef __cplusplus
extern "C" {
#endif

/* What a planner sees at each planner step. The controller fills all of it; world frame unless
 * said otherwise. */
typedef struct {
  double t;                  /* time since the current step began, s */
  double T;                  /* step duration, s */
  int stance;                /* GAIT_LEFT or GAIT_RIGHT */
  double mass;               /* total robot mass, kg */
  double height;             /* commanded base height, m */
  double step_width;         /* nominal lateral foot spacing, m */
  double cmd_v[2];           /* desired velocity v^d, m/s */
  double vbar[2];            /* average base velocity (over the last step), m/s */
  double yaw;                /* base heading, rad */
  double base_pos[3], base_vel[3];
  double com[3], com_vel[3];
  double stance_foot[3];     /* stance sole centre */
  double swing_foot[3];      /* swing sole centre */
  double L_stance[3];        /* angular momentum about the stance sole centre, kg m^2/s */
  double L_com[3];           /* centroidal angular momentum, kg m^2/s */
  double a_prev[4];          /* the previous action */
  double x[GAIT_NX];         /* encoder input: state with base pose in the stance-foot frame */
  double cmd_wz;             /* commanded yaw rate, rad/s: cmd_v turns at this rate (world frame) */
} gait_planner_input;

/* ALIP planner settings. Every length is in the heading frame (world axes rotated by the base yaw).
 * The ALIP state of a plane is (x_c, L): the CoM relative to the stance sole centre and the angular
 * momentum about that point, both horizontal; H = CoM height above the stance sole, l = sqrt(g/H).
 * Per plane L is signed like m H v: sagittal L = L_y, lateral L = -L_x (x forward, y left, z up). */
typedef struct {
  double step_width;         /* m; nominal lateral spacing of the feet at touchdown (<= 0: use in->step_width) */
  double max_step_x;         /* m; limit on the landing point's distance ahead of / behind the CoM
                                predicted at touchdown (the physical reach of the leg) */
  double max_step_y;         /* m; limit on its lateral distance from the predicted CoM */
  double min_step_y;         /* m; the swing foot lands at least this far to its own side of the stance
                                foot, so the feet never cross (the controller enforces its own
                                gait_config.min_step_y on every planner's target as well) */
  double gravity;            /* m/s^2 (9.81) */
  double min_height;         /* m; CoM heights below this are rejected (GAIT_E_INVAL) */
  int target_mean_velocity;  /* 1 (default): L_des is the end-of-step momentum of the periodic ALIP gait
                                whose MEAN velocity is v^d (v^d scaled by (lT/2)/tanh(lT/2) ~ 1.13);
                                0: the paper's plain L_des = m H v^d (end-of-step velocity = v^d, the
                                mean over a step is then ~ 12 % lower) */
  int velocity_offsets;      /* 0: a[2] = a[3] = 0, the controller tracks v^d alone (pure ALIP);
                                1: a[2..3] = the instantaneous CoM velocity of the nominal periodic ALIP
                                gait at this phase minus v^d, so the velocity task follows the pendulum
                                instead of fighting it;
                                2 (default): a[2..3] = an integral correction i of the velocity: the momentum
                                target is built from v^d + i and the controller tracks v^d + i; i is
                                kept in the action itself: i = clamp(in->a_prev[2..3] + integral_rate
                                planner_dt clamp(v^d - in->vbar, +-integral_err_max), +-integral_max). Not in Gong & Grizzle:
                                it removes the steady offset a flat-footed robot gets from contact
                                torques the point-foot ALIP ignores */
  double vbar_gain;          /* >= 0; not in Gong & Grizzle: the momentum target is also built from
                                + vbar_gain (v^d - vbar), vbar the measured average velocity over
                                the last step (in->vbar): a proportional correction (default 0) */
  double integral_rate;      /* 1/s, for velocity_offsets 2 (default 1) */
  double integral_max;       /* m/s, for velocity_offsets 2 (default 0.4) */
  double integral_err_max;   /* m/s, for velocity_offsets 2: the integrated error is clipped to this,
                                so starts and speed changes do not wind it up (default 0.1) */
  double planner_dt;         /* s between planner calls, for velocity_offsets 2 (default 0.02) */
} gait_alip_params;

/* Defaults: step_width 0 (from the input), max_step_x 0.5, max_step_y 0.6, min_step_y 0.12, g 9.81,
 * min_height 0.3, target_mean_velocity 1, velocity_offsets 2, vbar_gain 0, integral_rate 1,
 * integral_max 0.4, integral_err_max 0.1, planner_dt 0.02. */
GAIT_API void gait_alip_params_default(gait_alip_params *p);

/* GAIT_OK when p is a valid parameter set, else GAIT_E_INVAL (NULL; NaN or inf in any field; gravity,
 * min_height, max_step_x or max_step_y <= 0; min_step_y < 0 or >= max_step_y; vbar_gain < 0;
 * velocity_offsets outside 0..2; with velocity_offsets 2: integral_rate or integral_max < 0,
 * planner_dt or integral_err_max <= 0). Run once when the parameters are set: gait_alip_plan does
 * not check them again. The controller checks its own at gait_model_load. */
GAIT_API int gait_alip_params_check(const gait_alip_params *p);

/* ALIP (Gong & Grizzle 2022): predicts the angular momentum about the stance contact at the end of
 * the step (closed-form cosh/sinh solution, L is continuous through touchdown) and places the swing
 * foot so that the NEXT step ends with the momentum the commanded velocity needs:
 *   sagittal  L_des = m H v_x^d                      (scaled as target_mean_velocity says)
 *   lateral   L_des = m H v_y^d +/- m H (W/2) l tanh(l T/2), + when the next stance foot is the right
 *             one (the CoM then moves left at its end), W the step width.
 * Turning (in->cmd_wz != 0, not in Gong & Grizzle's walking-straight form): L_des is meant in the
 * heading frame at the end of the next step, cmd_wz (tau + T) ahead of the current one (tau the
 * step's remaining time), and is rotated into the current frame by that angle; the velocity error
 * that the corrections integrate compares vbar with v^d turned back by cmd_wz T / 2 (vbar is the
 * mean over the last step). With cmd_wz = 0 neither changes anything.
 * Reads in->t, T, stance, mass, step_width (if p->step_width <= 0), cmd_v (world), cmd_wz, yaw,
 * base_pos, com, stance_foot, L_stance (its x and y); vbar (world) when vbar_gain > 0 or
 * velocity_offsets is 2, and then a_prev[2..3] too.
 * Writes a[0..1] = landing point minus the CURRENT base position, heading frame; a[2..3] offsets
 * (see velocity_offsets). Late in the step (t >= T) the prediction horizon is zero.
 * p must have passed gait_alip_params_check: the parameters are not checked here (bad ones give
 * meaningless placements, not an error).
 * Returns GAIT_OK, GAIT_E_INVAL (NULL, T <= 0, mass <= 0, bad stance, a negative step width, CoM
 * below min_height) or GAIT_E_NONFINITE (NaN/inf in anything it reads from in, or a non-finite
 * result); a[] is untouched on error. */
GAIT_API int gait_alip_plan(const gait_alip_params *p, const gait_planner_input *in, double a[4]);

/* The ALIP closed-form flow of one plane: state (x, L) after time dt (dt >= 0), for mass m, CoM
 * height H, gravity g. x' = L/(m H), L' = m g x. Exposed for tests and for the controller. */
GAIT_API int gait_alip_flow(double m, double H, double g, double dt, double x, double L, double *x_out,
                   double *L_out);

#ifdef __cplusplus
}
#endif
#endif
