/* The robot, as examples/robot_loop.c sees it: replace these five functions with your robot's own
 * driver (encoders + state estimator in, motor torques out). examples/robot_sim.c implements them on
 * libgait's simulated Digit so that the example runs anywhere. */
#ifndef ROBOT_IO_H
#define ROBOT_IO_H
#include <gait/gait.h>

/* 0 on success; err gets a one-line reason. */
int robot_open(char *err, int errlen);
/* The newest state (gait_state: utime in us, qpos/qvel in gait/layout.h's order and frames). 0: a new
 * state; 1: none since the last call; < 0: the robot's link failed. */
int robot_read_state(gait_state *s);
/* Motor torques at the joints, N m, Digit's motor order. */
void robot_write_torques(const double tau[GAIT_NU]);
/* Hands the motors to the robot's own damping mode (its fallback when the controller stops). */
void robot_damp(void);
void robot_close(void);
#endif
