/* A robot process in miniature: links the core library alone (libgait.a, nothing of the simulation or
 * training layers) and runs the controller on states it makes itself, as a robot's loop would from its
 * encoders. mk/layers.mk builds it and checks its symbol table (no mj_step, no gait_plant_, no
 * gait_env), so this also proves that the core's API does not pull in the simulator. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "gait/gait.h"

static int failures;
#define EXPECT(cond, ...)                                                          \
  do {                                                                             \
    if (!(cond)) {                                                                 \
      fprintf(stderr, "core_only: %s:%d: ", __FILE__, __LINE__);                   \
      fprintf(stderr, __VA_ARGS__);                                                \
      fputc('\n', stderr);                                                         \
      failures++;                                                                  \
    }                                                                              \
  } while (0)

int main(void) {
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  gait_model *m = NULL;
  gait_data *d = NULL;
  char err[256] = "";
  int rc = gait_model_load(&cfg, &m, err, sizeof err);
  EXPECT(rc == GAIT_OK, "gait_model_load: %s", err);
  if (rc) return 1;
  rc = gait_data_make(m, &d);
  EXPECT(rc == GAIT_OK, "gait_data_make: %s", gait_strerror(rc));
  if (rc) return 1;
  gait_state s;
  memset(&s, 0, sizeof s);
  gait_stand_pose(m, s.qpos);
  EXPECT(gait_reset(m, d, &s) == GAIT_OK, "gait_reset");
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 0, 0};
  gait_output out;
  /* the standing pose held still: the controller answers with finite torques within the limits that
   * hold the robot's weight (the knees carry it) */
  gait_limits lim;
  EXPECT(gait_model_limits(m, &lim) == GAIT_OK, "gait_model_limits");
  double knee = 0;
  for (int k = 0; k < 200; k++) {
    s.utime += 1000;
    rc = gait_tick(m, d, &s, &cmd, &out);
    EXPECT(rc == GAIT_OK, "tick %d: %s", k, gait_strerror(rc));
    for (int i = 0; i < GAIT_NU; i++)
      EXPECT(isfinite(out.tau[i]) && fabs(out.tau[i]) <= lim.tau_max[i] + 1e-9, "tick %d motor %d: %g", k, i, out.tau[i]);
    knee = out.tau[GAIT_M_L_KNEE];
  }
  EXPECT(fabs(knee) > 1, "left knee torque %.3f N m: the controller is not holding the robot up", knee);
  /* the bus's DAMP mode: pure joint damping, zero at rest */
  cmd.mode = GAIT_MODE_DAMP;
  s.utime += 1000;
  EXPECT(gait_tick(m, d, &s, &cmd, &out) == GAIT_OK, "damp tick");
  for (int i = 0; i < GAIT_NU; i++) EXPECT(out.tau[i] == 0, "damping at rest: motor %d %g", i, out.tau[i]);
  gait_data_free(d);
  gait_model_free(m);
  printf("core_only: %s (left knee %.1f N m standing)\n", failures ? "FAILED" : "ok", knee);
  return failures ? 1 : 0;
}
