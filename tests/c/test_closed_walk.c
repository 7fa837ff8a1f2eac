/* The controller on its own model (models/digit.xml, ALIP) walking the closed-loop plant
 * (models/digit_closed.xml) with its shin and heel springs free, through the adapter. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>
#include <mujoco/mujoco.h>
#include "testlib.h"

static const char *CLOSED = "models/digit_closed.xml";

static int qadr(const mjModel *m, const char *joint) {
  const int j = mj_name2id(m, mjOBJ_JOINT, joint);
  return j < 0 ? -1 : m->jnt_qposadr[j];
}

static int vadr(const mjModel *m, const char *joint) {
  const int j = mj_name2id(m, mjOBJ_JOINT, joint);
  return j < 0 ? -1 : m->jnt_dofadr[j];
}

/* The adapter's passive rates: the shin's (a spring) is 0; the tarsus's is the loop's with the springs
 * held. With the springs locked (the model's inactive locks switched on) the plant's own tarsus rate is
 * that same rate, so the two agree up to the locks' constraint softness. */
static void test_passive_rates(void) {
  char err[256];
  gait_plant *p = NULL;
  CHECK(gait_plant_make(CLOSED, &p, err, sizeof err) == GAIT_OK, "%s", err);
  if (!p) return;
  mjModel *m = (mjModel *)gait_plant_mjmodel(p);
  for (int e = 0; e < m->neq; e++)
    if (m->eq_type[e] == mjEQ_JOINT) m->eq_active[e] = 1;
  const mjData *d = gait_plant_mjdata(p);
  const int tv = vadr(m, "left-tarsus");
  gait_state s;
  gait_plant_state(p, &s);
  double q0[GAIT_NQ];
  memcpy(q0, s.qpos, sizeof q0);
  double worst = 0, peak = 0;
  for (int t = 0; t < 500; t++) {
    gait_plant_state(p, &s);
    double tau[GAIT_NU];
    for (int i = 0; i < GAIT_NU; i++) {  /* a knee that swings, the rest held */
      const int j = gait_motor_joint(i);
      double target = q0[GAIT_QPOS_J(j)];
      if (j == GAIT_J_L_KNEE) target += 0.1 * sin(4 * 3.14159265358979 * t * 0.001);
      tau[i] = 300 * (target - s.qpos[GAIT_QPOS_J(j)]) - 10 * s.qvel[GAIT_QVEL_J(j)];
    }
    gait_plant_set_torque(p, tau);
    CHECK(gait_plant_step(p, 0.001) == GAIT_OK, "step");
    gait_plant_state(p, &s);
    CHECK(s.qvel[GAIT_QVEL_J(GAIT_J_L_SHIN)] == 0, "a spring's rate is reported as 0");
    worst = fmax(worst, fabs(s.qvel[GAIT_QVEL_J(GAIT_J_L_TARSUS)] - d->qvel[tv]));
    peak = fmax(peak, fabs(d->qvel[tv]));
  }
  printf("closed walk: springs locked, knee swinging: tarsus rate peak %.3f rad/s, adapter's rate within %.2g rad/s of the plant's\n",
         peak, worst);
  CHECK(peak > 0.3, "the tarsus moved (%g rad/s)", peak);
  CHECK(worst < 0.02 * peak, "the loop's tarsus rate is the plant's when the springs do not move (%g)", worst);
  gait_plant_free(p);
}

/* ALIP at 0.5 m/s for 4 s on the closed plant, springs free. */
static void test_walk(void) {
  char err[256];
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  gait_model *gm = NULL;
  gait_data *gd = NULL;
  gait_plant *p = NULL;
  CHECK(gait_model_load(&cfg, &gm, err, sizeof err) == GAIT_OK, "%s", err);
  if (gm) CHECK(gait_data_make(gm, &gd) == GAIT_OK, "data");
  CHECK(gait_plant_make(CLOSED, &p, err, sizeof err) == GAIT_OK, "%s", err);
  if (!gm || !gd || !p) goto done;
  CHECK(gait_plant_adapted(p), "the closed plant goes through the adapter");
  const mjModel *m = gait_plant_mjmodel(p);
  const mjData *d = gait_plant_mjdata(p);
  const char *springs[4] = {"left-shin", "right-shin", "left-heel-spring", "right-heel-spring"};
  int sq[4];
  for (int k = 0; k < 4; k++) sq[k] = qadr(m, springs[k]);
  gait_state s;
  gait_plant_state(p, &s);
  CHECK(gait_reset(gm, gd, &s) == GAIT_OK, "reset");
  const double x0 = s.qpos[0];
  const gait_command cmd = {GAIT_MODE_WALK, 0.5, 0, 0, 0};
  gait_output out;
  memset(&out, 0, sizeof out);
  const int n = 4000;
  int fell = 0, k;
  double spring_max = 0;
  for (k = 0; k < n && !fell; k++) {
    gait_plant_prepare(p);
    const int rc = gait_tick_plant(gm, gd, p, &cmd, &out);
    CHECK(rc == GAIT_OK || rc == GAIT_E_QP, "tick %d: %s", k, gait_strerror(rc));
    gait_plant_set_torque(p, out.tau);
    if (gait_plant_step(p, 0.001) != GAIT_OK) { fell = 1; break; }
    for (int i = 0; i < 4; i++) spring_max = fmax(spring_max, fabs(d->qpos[sq[i]]));
    fell = gait_plant_fallen(p) != GAIT_UPRIGHT;
  }
  gait_plant_state(p, &s);
  const double dist = s.qpos[0] - x0;
  printf("closed walk: ALIP 0.5 m/s on %s, springs free: %s after %.3f s, %.3f m, QP fallbacks %ld, max spring deflection %.4f rad\n",
         CLOSED, fell ? "fell" : "upright", k * 0.001, dist, out.fallbacks, spring_max);
  CHECK(!fell, "walks 4 s without falling");
  /* 0.5 m/s for 4 s from standing: the first step starts from rest */
  CHECK(dist > 1.6 && dist < 2.3, "distance %.3f m in [1.6, 2.3]", dist);
  CHECK(out.fallbacks == 0, "no QP fallbacks (%ld)", out.fallbacks);
  CHECK(spring_max < 0.1, "spring deflection %.4f rad stays within 0.1 rad (the heel spring's range is 0.105)", spring_max);
done:
  gait_plant_free(p);
  gait_data_free(gd);
  gait_model_free(gm);
}

int main(void) {
  if (access(CLOSED, R_OK)) {
    printf("closed walk: SKIP: no %s\n", CLOSED);
    return test_report("test_closed_walk");
  }
  test_passive_rates();
  test_walk();
  return test_report("test_closed_walk");
}
