/* The controller on its own model (models/digit.xml) standing and walking (ALIP and the latent N = 2
 * policy) on the closed-loop plant (models/digit_closed.xml) with its shin and heel springs free,
 * through the adapter: the rigid-equivalent state it reports and its drives' damping. */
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

/* Joint PD on the stand pose q0 with the left knee's target swinging 0.1 rad at 2 Hz; tick t of 1 ms. */
static void knee_swing_pd(const double *q0, const gait_state *s, int t, double tau[GAIT_NU]) {
  for (int i = 0; i < GAIT_NU; i++) {
    const int j = gait_motor_joint(i);
    double target = q0[GAIT_QPOS_J(j)];
    if (j == GAIT_J_L_KNEE) target += 0.1 * sin(4 * 3.14159265358979 * t * 0.001);
    tau[i] = 300 * (target - s->qpos[GAIT_QPOS_J(j)]) - 10 * s->qvel[GAIT_QVEL_J(j)];
  }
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
    knee_swing_pd(q0, &s, t, tau);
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

/* A planner at 0.5 m/s for 20 s on the closed plant, springs free; the distance within [lo, hi] m. */
static void test_walk(int planner, double lo, double hi) {
  char err[256];
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = planner;
  const char *name = planner == GAIT_PLANNER_ALIP ? "ALIP" : "latent N = 2";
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
  const int n = 20000;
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
  printf("closed walk: %s 0.5 m/s on %s, springs free: %s after %.3f s, %.3f m, QP fallbacks %ld, max spring deflection %.4f rad\n",
         name, CLOSED, fell ? "fell" : "upright", k * 0.001, dist, out.fallbacks, spring_max);
  CHECK(!fell, "%s walks 20 s without falling", name);
  CHECK(dist > lo && dist < hi, "%s: distance %.3f m in [%g, %g]", name, dist, lo, hi);
  CHECK(out.fallbacks == 0, "%s: no QP fallbacks (%ld)", name, out.fallbacks);
  CHECK(spring_max < 0.1, "%s: spring deflection %.4f rad stays within 0.1 rad (the heel spring's range is 0.105)", name, spring_max);
done:
  gait_plant_free(p);
  gait_data_free(gd);
  gait_model_free(gm);
}

/* The toe drives: the reduced layout drives each toe joint by one motor with that motor's damping;
 * on the closed plant the two cranks drive both toe joints through the rods. With no toe torque asked
 * and the toe joints moving, the cranks' torques and damping together give each toe joint its direct
 * drive's damping, -d qd, and nothing on the other. The rods' Jacobian comes from the plant itself: the
 * cranks' rates that reset solves for a unit rate of one toe joint. */
static void test_toe_damping(void) {
  char err[256];
  gait_plant *p = NULL;
  CHECK(gait_plant_make(CLOSED, &p, err, sizeof err) == GAIT_OK, "%s", err);
  if (!p) return;
  const mjModel *m = gait_plant_mjmodel(p);
  const mjData *d = gait_plant_mjdata(p);
  const int toe[2] = {GAIT_J_L_TOE_PITCH, GAIT_J_L_TOE_ROLL};
  const int crank[2] = {vadr(m, "left-toe-A"), vadr(m, "left-toe-B")};
  CHECK(crank[0] >= 0 && crank[1] >= 0, "the cranks left-toe-A, left-toe-B");
  if (crank[0] < 0 || crank[1] < 0) { gait_plant_free(p); return; }
  gait_state s;
  gait_plant_state(p, &s);
  double q0[GAIT_NQ], J[2][2];  /* J[l][k] = d crank l / d toe joint k */
  memcpy(q0, s.qpos, sizeof q0);
  for (int k = 0; k < 2; k++) {
    double v[GAIT_NV] = {0};
    v[GAIT_QVEL_J(toe[k])] = 1;
    CHECK(gait_plant_reset(p, q0, v) == GAIT_OK, "reset");
    for (int l = 0; l < 2; l++) J[l][k] = d->qvel[crank[l]];
  }
  const double qd[2] = {1.0, -0.5};
  double v[GAIT_NV] = {0};
  for (int k = 0; k < 2; k++) v[GAIT_QVEL_J(toe[k])] = qd[k];
  CHECK(gait_plant_reset(p, q0, v) == GAIT_OK, "reset");
  gait_plant_prepare(p);
  const double tau[GAIT_NU] = {0};
  CHECK(gait_plant_set_torque(p, tau) == GAIT_OK, "torque");
  double applied[GAIT_NU];
  gait_plant_applied_torque(p, applied);
  double worst = 0, reflected[2] = {0, 0};
  for (int k = 0; k < 2; k++) {
    int mi = -1;
    for (int i = 0; i < GAIT_NU; i++) if (gait_motor_joint(i) == toe[k]) mi = i;
    double net = mi >= 0 ? applied[mi] : 0;  /* the cranks' torques on toe joint k */
    for (int l = 0; l < 2; l++) {
      const double damp = -m->dof_damping[crank[l]] * d->qvel[crank[l]];
      net += J[l][k] * damp;
      reflected[k] += J[l][k] * damp;
    }
    worst = fmax(worst, fabs(net + m->dof_damping[crank[k]] * qd[k]));
  }
  printf("closed walk: toe rates (%.1f, %.1f) rad/s: the cranks' damping alone gives the toe joints (%.3f, %.3f) N m, with the drives' feedback within %.2g N m of the direct drives' (%.3f, %.3f)\n",
         qd[0], qd[1], reflected[0], reflected[1], worst, -m->dof_damping[crank[0]] * qd[0], -m->dof_damping[crank[1]] * qd[1]);
  CHECK(fabs(reflected[0] + m->dof_damping[crank[0]] * qd[0]) > 0.1, "the rods alone do not damp the toe as a direct drive");
  CHECK(worst < 1e-6, "each toe joint damped as its direct drive (%g N m off)", worst);
  gait_plant_free(p);
}

/* The rigid-equivalent state puts each foot where it is: the controller's model (digit.xml) at the
 * reported state has its sole sites at the closed plant's, while the springs are deflected by a stand
 * under load and by a knee that swings. */
static void test_feet_where_they_are(void) {
  char err[256];
  gait_plant *p = NULL;
  gait_config cfg;
  gait_config_default(&cfg);
  cfg.planner = GAIT_PLANNER_ALIP;
  gait_model *gm = NULL;
  CHECK(gait_model_load(&cfg, &gm, err, sizeof err) == GAIT_OK, "%s", err);
  CHECK(gait_plant_make(CLOSED, &p, err, sizeof err) == GAIT_OK, "%s", err);
  if (!p || !gm) goto done;
  const mjModel *m = gait_plant_mjmodel(p), *rm = gait_model_mjmodel(gm);
  const mjData *d = gait_plant_mjdata(p);
  mjData *rd = mj_makeData(rm), *pd = mj_makeData(m);  /* kinematics at the current state of each */
  const char *sites[2] = {"left-foot", "right-foot"};
  gait_state s;
  gait_plant_state(p, &s);
  double q0[GAIT_NQ], worst = 0, spring = 0;
  memcpy(q0, s.qpos, sizeof q0);
  const int shin = qadr(m, "left-shin"), heel = qadr(m, "left-heel-spring");
  for (int t = 0; t < 1000; t++) {
    gait_plant_state(p, &s);
    double tau[GAIT_NU];
    knee_swing_pd(q0, &s, t, tau);
    gait_plant_set_torque(p, tau);
    CHECK(gait_plant_step(p, 0.001) == GAIT_OK, "step");
    if (t % 50) continue;
    gait_plant_state(p, &s);
    memcpy(rd->qpos, s.qpos, sizeof s.qpos);
    mj_kinematics(rm, rd);
    memcpy(pd->qpos, d->qpos, sizeof(double) * (size_t)m->nq);
    mj_kinematics(m, pd);
    for (int k = 0; k < 2; k++) {
      const int a = mj_name2id(m, mjOBJ_SITE, sites[k]), b = mj_name2id(rm, mjOBJ_SITE, sites[k]);
      for (int i = 0; i < 3; i++) worst = fmax(worst, fabs(pd->site_xpos[3 * a + i] - rd->site_xpos[3 * b + i]));
    }
    spring = fmax(spring, fmax(fabs(d->qpos[shin]), fabs(d->qpos[heel])));
  }
  printf("closed walk: the reported state's feet within %.2g m of the plant's, springs deflected up to %.4f rad\n", worst, spring);
  CHECK(spring > 0.005, "the springs deflect (%g rad)", spring);
  CHECK(worst < 1e-8, "the reported feet are the plant's (%g m)", worst);
  mj_deleteData(rd);
  mj_deleteData(pd);
done:
  gait_plant_free(p);
  gait_model_free(gm);
}

/* The stand (no planner) on the closed plant for 10 s, and a knee motor kicked to 1 rad/s on top of
 * its spring at 4 s: the drives damp the motor's swing on its spring, which the controller's rigid
 * model does not see. */
static void test_stand(void) {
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
  const mjModel *m = gait_plant_mjmodel(p);
  mjData *d = (mjData *)gait_plant_mjdata(p);
  const int kv = vadr(m, "left-knee");
  gait_state s;
  gait_plant_state(p, &s);
  CHECK(gait_reset(gm, gd, &s) == GAIT_OK, "reset");
  const gait_command cmd = {GAIT_MODE_STAND, 0, 0, 0, 0};
  gait_output out;
  memset(&out, 0, sizeof out);
  int fell = 0, k;
  double late = 0, before = 0;
  for (k = 0; k < 10000 && !fell; k++) {
    if (k == 4000) d->qvel[kv] += 1.0;
    gait_plant_state(p, &s);
    const int rc = gait_tick(gm, gd, &s, &cmd, &out);
    CHECK(rc == GAIT_OK || rc == GAIT_E_QP, "tick %d: %s", k, gait_strerror(rc));
    gait_plant_set_torque(p, out.tau);
    if (gait_plant_step(p, 0.001) != GAIT_OK) { fell = 1; break; }
    fell = gait_plant_fallen(p) != GAIT_UPRIGHT;
    if (k >= 3500 && k < 4000) before = fmax(before, fabs(d->qvel[kv]));
    if (k >= 5000) late = fmax(late, fabs(d->qvel[kv]));
  }
  printf("closed walk: stand on %s: %s after %.3f s, QP fallbacks %ld, knee rate before the kick %.3f, from 1 s after it %.3f rad/s, feet %.3f m apart\n",
         CLOSED, fell ? "fell" : "upright", k * 0.001, out.fallbacks, before, late, out.feet_dy);
  CHECK(!fell, "stands 10 s");
  CHECK(out.fallbacks == 0, "no QP fallbacks (%ld)", out.fallbacks);
  CHECK(late < 0.05, "the kicked knee settles (%g rad/s from 1 s after the kick)", late);
  CHECK(fabs(out.feet_dy - 0.27) < 0.01, "the feet stay put (%.3f m apart)", out.feet_dy);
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
  test_feet_where_they_are();
  test_toe_damping();
  test_stand();
  /* ALIP walks at the command; the N = 2 policy misses constant speeds (0.42 m/s on the reduced plant,
   * about 0.7 here): a forward walk at half to one and a half times the command */
  test_walk(GAIT_PLANNER_ALIP, 9.5, 10.5);
  test_walk(GAIT_PLANNER_LATENT, 5.0, 15.0);
  return test_report("test_closed_walk");
}
