/* The task-space QP: its fixed sparsity pattern holds every entry the controller builds, several
 * controllers run side by side on their own generated workspaces (and the next one is refused),
 * and a QP that cannot be solved ends in the counted, bounded fallback command. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "gait/gait.h"
#include "gait/plant.h"
#include "robot.h"
#include "tsc.h"
#include "testlib.h"

#define NCTL 5

int main(void) {
  char err[600] = "";
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  gait_model *gm = NULL;
  int rc = gait_model_load(&cfg, &gm, err, sizeof err);
  CHECK(rc == GAIT_OK, "model: %s", err);
  gait_plant *plant[NCTL] = {0};
  gait_data *gd[NCTL] = {0};
  for (int i = 0; i < NCTL && !rc; i++) {
    rc = gait_plant_make(NULL, &plant[i], err, sizeof err);
    if (!rc) rc = gait_data_make(gm, &gd[i]);
  }
  CHECK(rc == GAIT_OK, "setup: %s %s", gait_strerror(rc), err);
  if (rc) return test_report("test_tsc");

  /* five controllers, interleaved tick by tick: 0 and 1 run the same walk and must agree bit for
   * bit; 2 stands. 3 and 4 follow 0's states (their torques are not applied) at a tolerance 1000x
   * tighter than the controller's: 3 on the full patterns only, 4 lean first, so that the lean
   * patterns' answers are compared with the full QP's on the same states without OSQP's own
   * tolerance in the way. Every QP's entries lie inside the generated pattern. */
  gait_tsc_set_lean(gait_data_tsc(gd[3]), 0);
  for (int i = 3; i < 5; i++)
    CHECK(gait_tsc_set_tolerance(gait_data_tsc(gd[i]), 1e-9, 100000) == GAIT_OK, "tolerance of controller %d", i);
  double q0[GAIT_NQ];
  gait_stand_pose(gm, q0);
  gait_state s[NCTL];
  gait_output out[NCTL];
  for (int i = 0; i < NCTL; i++) {
    gait_plant_reset(plant[i], q0, NULL);
    gait_plant_state(plant[i], &s[i]);
    gait_reset(gm, gd[i], &s[i]);
  }
  double outside = 0, diff = 0, lean_diff = 0, tol_diff = 0;
  long iter_lean = 0, iter_full = 0;
  for (int k = 0; k < 1500; k++) {
    for (int i = 0; i < NCTL; i++) {
      gait_command cmd = {k < 300 || i == 2 ? GAIT_MODE_STAND : GAIT_MODE_WALK, 0.4, 0.0, 1.0, 0};
      if (i >= 3) {
        rc = gait_tick(gm, gd[i], &s[0], &cmd, &out[i]);
        CHECK(rc == GAIT_OK, "tick %d of controller %d: %s", k, i, gait_strerror(rc));
        if (i == 4) {
          for (int j = 0; j < GAIT_NU; j++) {
            lean_diff = fmax(lean_diff, fabs(out[4].tau[j] - out[3].tau[j]));
            tol_diff = fmax(tol_diff, fabs(out[0].tau[j] - out[3].tau[j]));
          }
          iter_lean += out[4].qp_iter;
          iter_full += out[3].qp_iter;
        }
        continue;
      }
      gait_plant_state(plant[i], &s[i]);
      rc = gait_tick(gm, gd[i], &s[i], &cmd, &out[i]);
      CHECK(rc == GAIT_OK, "tick %d of controller %d: %s", k, i, gait_strerror(rc));
      outside = fmax(outside, gait_tsc_outside_pattern(gait_data_tsc(gd[i])));
      gait_plant_set_torque(plant[i], out[i].tau);
      gait_plant_step(plant[i], 1e-3);
    }
    for (int j = 0; j < GAIT_NU; j++) diff = fmax(diff, fabs(out[0].tau[j] - out[1].tau[j]));
    if (rc) break;
  }
  CHECK(outside == 0.0, "QP entries outside the generated pattern (dropped): %g", outside);
  CHECK(diff == 0.0, "two controllers on the same run differ by %g N m", diff);
  printf("test_tsc: on one walk's 1500 states at eps 1e-9, lean vs full patterns: torques differ by at most "
         "%.3g N m (QP iterations %ld vs %ld, lean solves redone in full %ld); the controller's own "
         "(eps 1e-3) torques vs full at 1e-9: at most %.3g N m\n", lean_diff, iter_lean, iter_full,
         gait_tsc_resolves(gait_data_tsc(gd[4])), tol_diff);
  CHECK(s[0].qpos[0] > 0.2, "walking controller moved only %.3f m", s[0].qpos[0]);
  CHECK(fabs(s[2].qpos[0] - q0[0]) < 0.05, "standing controller moved %.3f m", s[2].qpos[0] - q0[0]);
  CHECK(lean_diff < 0.05, "lean and full patterns' torques differ by %g N m at eps 1e-9", lean_diff);
  CHECK(out[0].fallbacks == 0 && out[2].fallbacks == 0 && out[3].fallbacks == 0 && out[4].fallbacks == 0,
        "fallbacks %ld %ld %ld %ld", out[0].fallbacks, out[2].fallbacks, out[3].fallbacks, out[4].fallbacks);

  /* a limit the lean pattern leaves out: the standing state with the left knee swinging fast asks
   * more than the knee motor holds; the lean solve breaks that limit, is solved again on the full
   * pattern, and its torques are the full QP's (same tight tolerance) with the knee at its limit */
  {
    gait_state fast = s[2];
    fast.qvel[GAIT_QVEL_J(GAIT_J_L_KNEE)] = 20.0;
    gait_command stand = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
    long before = gait_tsc_resolves(gait_data_tsc(gd[4]));
    int rc3 = gait_tick(gm, gd[3], &fast, &stand, &out[3]);
    int rc4 = gait_tick(gm, gd[4], &fast, &stand, &out[4]);
    CHECK(rc3 == GAIT_OK && rc4 == GAIT_OK && !out[3].fallback && !out[4].fallback, "ticks on the fast-knee state");
    double d = 0;
    for (int j = 0; j < GAIT_NU; j++) d = fmax(d, fabs(out[4].tau[j] - out[3].tau[j]));
    printf("test_tsc: fast knee: knee torque %.2f / %.2f N m, resolves %ld -> %ld, lean vs full %.3g N m\n",
           out[4].tau[GAIT_M_L_KNEE], out[3].tau[GAIT_M_L_KNEE], before, gait_tsc_resolves(gait_data_tsc(gd[4])), d);
    CHECK(gait_tsc_resolves(gait_data_tsc(gd[4])) == before + 1, "the lean solve was not redone in full");
    CHECK(fabs(out[3].tau[GAIT_M_L_KNEE]) > 199.9, "the knee is not at its 200 N m limit: %g", out[3].tau[GAIT_M_L_KNEE]);
    CHECK(d < 0.05, "resolved lean and full torques differ by %g N m", d);
  }

  /* the workspaces run out: capacity controllers at most, then a clear refusal */
  int cap = gait_tsc_capacity();
  CHECK(cap >= 2, "capacity %d", cap);
  gait_data *extra[64] = {0};
  int made = 0;
  for (int i = 0; i < cap + 1 && i < 64; i++)
    if (gait_data_make(gm, &extra[i]) == GAIT_OK) made++;
  CHECK(made == cap - NCTL, "made %d more controllers, expected %d", made, cap - NCTL);
  for (int i = 0; i < 64; i++) gait_data_free(extra[i]);
  gait_data *again = NULL;
  CHECK(gait_data_make(gm, &again) == GAIT_OK, "a freed workspace is not reusable");
  gait_data_free(again);

  /* fallback: joint rates no motor can hold make the QP infeasible; the command decays the last
   * torques into joint damping, stays within the limits, and is counted */
  gait_state bad = s[2];
  for (int j = 6; j < GAIT_NV; j++) bad.qvel[j] = (j % 2 ? 1 : -1) * 300.0;
  gait_command stand = {GAIT_MODE_STAND, 0, 0, 1.0, 0};
  long before = out[2].fallbacks;
  rc = gait_tick(gm, gd[2], &bad, &stand, &out[2]);
  CHECK(rc == GAIT_E_QP, "tick on the bad state: %s, expected the QP's failure", gait_strerror(rc));
  CHECK(out[2].fallback == 1 && out[2].fallbacks == before + 1, "fallback %d, count %ld", out[2].fallback, out[2].fallbacks);
  int finite = 1;
  for (int j = 0; j < GAIT_NU; j++) finite &= isfinite(out[2].tau[j]) && fabs(out[2].tau[j]) <= 400.0;
  CHECK(finite, "fallback torques not finite or beyond the largest motor limit");
  /* and the controller recovers on a sane state */
  gait_plant_state(plant[2], &s[2]);
  rc = gait_tick(gm, gd[2], &s[2], &stand, &out[2]);
  CHECK(rc == GAIT_OK && out[2].fallback == 0, "no recovery after the fallback (rc %d fallback %d)", rc, out[2].fallback);

  for (int i = 0; i < NCTL; i++) { gait_data_free(gd[i]); gait_plant_free(plant[i]); }
  gait_model_free(gm);
  return test_report("test_tsc");
}
