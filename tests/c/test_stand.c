/* Milestone (a): standing balance in double support under the task-space QP, 5 s in MuJoCo,
 * then a commanded height change; no QP fallback and no heap allocation inside gait_tick. */
#include <math.h>
#include <string.h>
#include "gait/gait.h"
#include "gait/plant.h"
#include "testlib.h"

int main(void) {
  gait_model *gm;
  gait_data *gd;
  gait_plant *plant;
  int rc = test_controller_setup(&gm, &gd, &plant);
  const gait_config cfg = rc ? (gait_config){0} : *gait_model_config(gm);
  if (rc) return test_report("test_stand");

  gait_state s;
  gait_output out;
  test_stand_start(gm, plant, &s);
  const double x0 = s.qpos[0], y0 = s.qpos[1];
  CHECK(gait_reset(gm, gd, &s) == GAIT_OK, "reset");
  gait_command cmd = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
  double zmin = 1e9, zmax = -1e9, tilt_max = 0, xy_drift = 0;
  long allocs = 0, iters = 0, ticks = 0;
  int tick_rc = GAIT_OK;
  for (int k = 0; k < 7000 && tick_rc == GAIT_OK; k++) {
    if (k == 5000) cmd.height = 0.95;   /* a height change the controller must follow */
    gait_plant_state(plant, &s);
    if (k >= 100) alloc_count_begin();
    tick_rc = gait_tick(gm, gd, &s, &cmd, &out);
    if (tick_rc == GAIT_E_QP) tick_rc = GAIT_OK;  /* counted in out.fallbacks */
    if (k >= 100) allocs += alloc_count_end();
    iters += out.qp_iter;
    ticks++;
    gait_plant_set_torque(plant, out.tau);
    if (gait_plant_step(plant, cfg.tick_dt)) { tick_rc = -1; break; }
    double z = s.qpos[2];
    if (k >= 1000 && k < 5000) { zmin = fmin(zmin, z); zmax = fmax(zmax, z); }
    /* tilt of the base z axis from vertical */
    const double *q = s.qpos + 3;
    double zz = 1 - 2 * (q[1] * q[1] + q[2] * q[2]);
    tilt_max = fmax(tilt_max, acos(fmin(1.0, zz)));
    xy_drift = fmax(xy_drift, hypot(s.qpos[0] - x0, s.qpos[1] - y0));
  }
  CHECK(tick_rc == GAIT_OK, "tick/step failed: %d", tick_rc);
  CHECK(out.fallbacks == 0, "%ld QP fallbacks", out.fallbacks);
  CHECK(zmin > 0.98 && zmax < 1.02, "base height left 1.0 +- 0.02 m: %.4f..%.4f", zmin, zmax);
  CHECK(fabs(s.qpos[2] - 0.95) < 0.01, "height command 0.95 m not reached: %.4f", s.qpos[2]);
  CHECK(tilt_max < 0.05, "torso tilt reached %.3f rad", tilt_max);
  CHECK(xy_drift < 0.05, "base drifted %.3f m", xy_drift);
  CHECK(allocs == 0, "%ld heap allocations inside gait_tick", allocs);
  printf("test_stand: height %.4f..%.4f m, tilt max %.4f rad, drift %.4f m, mean QP iterations %.1f\n",
         zmin, zmax, tilt_max, xy_drift, (double)iters / ticks);
  gait_data_free(gd);
  gait_plant_free(plant);
  gait_model_free(gm);
  return test_report("test_stand");
}
