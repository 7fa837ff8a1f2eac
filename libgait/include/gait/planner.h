/* The 50 Hz planner interface: the ALIP foot-placement planner and the latent-state policy
 * produce the same action a = (p_sw^x, p_sw^y, v_x, v_y), so either can drive the controller.
 *   a[0], a[1]: landing position of the swing foot relative to the base, m, in the heading frame
 *               (world axes rotated by the base yaw);
 *   a[2], a[3]: offsets added to the commanded base velocity, m/s, heading frame.
 * Dependency-free C99; no allocation. */
#ifndef GAIT_PLANNER_H
#define GAIT_PLANNER_H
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
} gait_planner_input;

typedef struct {
  double step_width;         /* m; lateral steps alternate about the commanded lateral motion */
  double max_step_x;         /* |p_sw^x| limit, m */
  double max_step_y;         /* |p_sw^y| limit (outer), m */
  double min_step_y;         /* inner limit so feet never cross, m */
} gait_alip_params;

void gait_alip_params_default(gait_alip_params *p);
/* ALIP (Gong & Grizzle 2022): predicts the angular momentum about the stance contact at the end of
 * the step and places the swing foot so that the next step ends with the momentum the commanded
 * velocity needs. Returns a gait_status. */
int gait_alip_plan(const gait_alip_params *p, const gait_planner_input *in, double a[4]);

#ifdef __cplusplus
}
#endif
#endif
