/* Robot model terms for the task-space controller, computed with MuJoCo from (qpos, qvel).
 * Internal to libgait. A gait_robot owns one mjData (allocated once); gait_robot_update runs only
 * the pipeline stages it needs (kinematics, com positions, composite inertia, com velocities,
 * RNE without acceleration, passive forces, subtree momentum) and never allocates. */
#ifndef GAIT_ROBOT_H
#define GAIT_ROBOT_H
#include "gait/layout.h"
#ifdef __cplusplus
extern "C" {
#endif

struct mjModel_;
typedef struct gait_robot gait_robot;

#define GAIT_NPT 8       /* sole points: left-sole-0..3, right-sole-0..3 */
#define GAIT_MAX_EQ 4    /* passive-joint equalities: shin lock and tarsus coupling per leg */

/* A passive joint: q[j1] - q1_0 = sum_i c[i] (q[j2] - q2_0)^i; j2 < 0: locked (q[j1] - q1_0 = c[0]). */
typedef struct {
  int dof1, dof2;          /* qvel indices (dof2 -1 when locked) */
  int qpos1, qpos2;
  double q1_0, q2_0;
  double c[5];
  int leg;                 /* GAIT_LEFT / GAIT_RIGHT */
} gait_robot_eq;

typedef struct {
  double M[GAIT_NV * GAIT_NV];     /* mass matrix (incl. armature), row-major */
  double h[GAIT_NV];               /* bias: Coriolis + gravity - passive (damping, springs) */
  /* soles (site left-foot / right-foot, z up): world position, rotation (row-major, columns =
   * site axes), 6-D Jacobian (rows: linear 0-2, angular 3-5), J qdot and the drift dJ qdot */
  double foot_pos[2][3], foot_R[2][9];
  double foot_J[2][6 * GAIT_NV], foot_vel[2][6], foot_dJdq[2][6];
  double pt_pos[GAIT_NPT][3];      /* sole contact points */
  double pt_J[GAIT_NPT][3 * GAIT_NV];
  double base_pos[3], base_quat[4], base_R[9];
  double base_vel[3];              /* world */
  double base_omega[3];            /* base frame */
  double yaw;                      /* heading of the base x axis */
  double mass;
  double com[3], com_vel[3];
  double L_com[3];                 /* centroidal angular momentum, world */
  int neq;
  double eq_r[GAIT_MAX_EQ], eq_rd[GAIT_MAX_EQ];     /* residual and its rate */
  double eq_G[GAIT_MAX_EQ][GAIT_NV];                /* d residual / d qvel */
  double eq_drift[GAIT_MAX_EQ];                     /* Gdot qdot */
} gait_robot_terms;

/* The model must have nv = GAIT_NV, sites left-foot/right-foot and left-sole-0..3/right-sole-0..3,
 * and joint equalities only for passive joints. err gets a reason on failure. */
int gait_robot_make(const struct mjModel_ *m, gait_robot **out, char *err, int errlen);
void gait_robot_free(gait_robot *r);
int gait_robot_update(gait_robot *r, const double qpos[GAIT_NQ], const double qvel[GAIT_NV],
                      gait_robot_terms *t);
/* The same terms from another mjData of the same model (gait_robot_same_model) whose position and
 * velocity stages have run at its qpos/qvel, e.g. a plant after mj_step1: skips the robot's own pass
 * over those stages and gives bit-identical terms. Writes the data's subtree velocities. */
struct mjData_;
int gait_robot_update_staged(gait_robot *r, struct mjData_ *staged, gait_robot_terms *t);
/* 1 when m2 is the robot's model or an identical copy (sizes, options and every array). */
int gait_robot_same_model(const gait_robot *r, const struct mjModel_ *m2);
/* Angular momentum about a point p (world), from the terms. */
void gait_robot_L_about(const gait_robot_terms *t, const double p[3], double L[3]);
int gait_robot_neq(const gait_robot *r);
const gait_robot_eq *gait_robot_eqs(const gait_robot *r);
/* motor i -> qvel index of its joint, and its torque limit at the joint (N m) */
int gait_robot_motor_dof(const gait_robot *r, int i);
double gait_robot_tau_max(const gait_robot *r, int i);

#ifdef __cplusplus
}
#endif
#endif
