/* The simulated world (gait_world, gait/plant.h): each perturbation acts as asked, the default world
 * steps bit for bit as MuJoCo on the MJCF alone, the ground is what it says, falls are judged against
 * it, and the adapter presents models/digit_closed.xml as the reduced layout. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <mujoco/mujoco.h>
#include "gait/rng.h"
#include "testlib.h"

static const char *REDUCED = "models/digit.xml";
static const char *CLOSED = "models/digit_closed.xml";

static gait_plant *make(const char *path, const gait_world *w) {
  gait_plant *p = NULL;
  char err[300] = "";
  int rc = gait_plant_make_world(path, w, &p, err, sizeof err);
  CHECK(rc == GAIT_OK && p, "gait_plant_make_world(%s): %s", path, err);
  return p;
}

/* the stand keyframe of the reduced layout */
static void stand_pose(double q[GAIT_NQ]) {
  gait_plant *p = make(REDUCED, NULL);
  gait_state s;
  gait_plant_true_state(p, &s);
  memcpy(q, s.qpos, sizeof s.qpos);
  gait_plant_free(p);
}

/* the reduced model's torque limit of each motor */
static double tmax[GAIT_NU];
static void load_limits(void) {
  char err[300];
  mjModel *m = mj_loadXML(REDUCED, NULL, err, sizeof err);
  CHECK(m != NULL, "load %s: %s", REDUCED, err);
  for (int i = 0; m && i < GAIT_NU; i++) tmax[i] = m->actuator_gear[6 * i] * m->actuator_ctrlrange[2 * i + 1];
  mj_deleteModel(m);
}

/* test_model's joint PD stand towards q0 on the 20 motor joints from a reduced state, clamped to the
 * motors' limits */
static void pd(const gait_state *s, const double q0[GAIT_NQ], double tau[GAIT_NU]) {
  for (int i = 0; i < GAIT_NU; i++) {
    const int j = gait_motor_joint(i);
    double kp = 500, kd = 10;
    if (i >= 12) { kp = 100; kd = 5; }
    else if (tmax[i] > 150) { kp = 1500; kd = 75; }
    else if (tmax[i] > 60) { kp = 800; kd = 40; }
    double t = kp * (q0[GAIT_QPOS_J(j)] - s->qpos[GAIT_QPOS_J(j)]) - kd * s->qvel[GAIT_QVEL_J(j)];
    tau[i] = t > tmax[i] ? tmax[i] : (t < -tmax[i] ? -tmax[i] : t);
  }
}

/* --- the default world: MuJoCo on the MJCF alone ------------------------------------------------- */

static void test_default_is_mujoco(void) {
  char err[300];
  mjModel *m = mj_loadXML(REDUCED, NULL, err, sizeof err);
  CHECK(m != NULL, "load %s: %s", REDUCED, err);
  if (!m) return;
  mjData *d = mj_makeData(m);
  mj_resetDataKeyframe(m, d, mj_name2id(m, mjOBJ_KEY, "stand"));
  mj_forward(m, d);
  gait_world w;
  gait_world_default(&w);
  w.seed = 987654321;  /* a seed draws nothing by itself */
  CHECK(gait_world_is_default(&w) && gait_world_is_default(NULL), "the default world is the default");
  gait_plant *p = make(REDUCED, &w), *p0 = make(REDUCED, NULL);
  if (!p || !p0) return;
  CHECK(!gait_plant_adapted(p), "digit.xml is the reduced layout");
  double q0[GAIT_NQ];
  memcpy(q0, d->qpos, sizeof q0);
  int same = 1;
  for (int k = 0; k < 1500 && same; k++) {
    gait_state s, s0;
    gait_plant_state(p, &s);
    gait_plant_state(p0, &s0);
    same &= !memcmp(s.qpos, d->qpos, sizeof s.qpos) && !memcmp(s.qvel, d->qvel, sizeof s.qvel) &&
            !memcmp(&s, &s0, sizeof s);
    double tau[GAIT_NU];
    pd(&s, q0, tau);
    for (int i = 0; i < GAIT_NU; i++) {  /* what a MuJoCo user writes: ctrl = tau / gear, clamped */
      double u = tau[i] / m->actuator_gear[6 * i];
      d->ctrl[i] = fmin(fmax(u, m->actuator_ctrlrange[2 * i]), m->actuator_ctrlrange[2 * i + 1]);
    }
    mj_step(m, d);
    gait_plant_set_torque(p, tau);
    gait_plant_step(p, 0.001);
    gait_plant_set_torque(p0, tau);
    gait_plant_step(p0, 0.001);
  }
  CHECK(same, "the default world's plant steps bit for bit as mj_step on the MJCF (1500 ticks)");
  gait_plant_free(p);
  gait_plant_free(p0);
  mj_deleteData(d);
  mj_deleteModel(m);
}

/* --- range checks --------------------------------------------------------------------------------- */

static void test_check(void) {
  gait_world w;
  char err[200];
  gait_world_default(&w);
  CHECK(gait_world_check(&w, err, sizeof err) == GAIT_OK, "default passes");
#define BAD(field, stmt)                                                                        \
  do {                                                                                          \
    gait_world_default(&w);                                                                     \
    stmt;                                                                                       \
    err[0] = 0;                                                                                 \
    CHECK(gait_world_check(&w, err, sizeof err) == GAIT_E_INVAL && strstr(err, field) &&         \
              !strchr(err, '\n'), "%s: %s", #stmt, err);                                        \
    gait_plant *p = NULL;                                                                        \
    CHECK(gait_plant_make_world(REDUCED, &w, &p, err, sizeof err) == GAIT_E_INVAL && !p, "make refuses %s", #stmt); \
  } while (0)
  BAD("mass_scale", w.mass_scale = 0);
  BAD("mass_rand", w.mass_rand = 1);
  BAD("friction", w.friction = 0.001);
  BAD("friction", w.friction = -1);
  BAD("damping_scale", w.damping_scale = NAN);
  BAD("torque_scale", w.torque_scale = 0);
  BAD("delay_ticks", w.delay_ticks = -1);
  BAD("delay_ticks", w.delay_ticks = GAIT_WORLD_DELAY_MAX + 1);
  BAD("enc_noise", w.enc_noise = -0.1);
  BAD("gyro_bias[2]", w.gyro_bias[2] = INFINITY);
  BAD("slope_pitch", w.slope_pitch = 0.6);
  BAD("step_distance", w.step_height = 0.05);
  BAD("rough_wavelength", (w.rough_amplitude = 0.02, w.rough_wavelength = 0));
  BAD("ground_extent", (w.rough_amplitude = 0.02, w.ground_extent = 100, w.ground_cell = 0.01));
#undef BAD
}

/* --- the robot as built ------------------------------------------------------------------------- */

static double total_mass(const gait_plant *p) { return mj_getTotalmass(gait_plant_mjmodel(p)); }

static void test_mass(void) {
  gait_world w;
  gait_world_default(&w);
  gait_plant *p0 = make(REDUCED, &w);
  w.mass_scale = 1.3;
  gait_plant *p1 = make(REDUCED, &w);
  if (!p0 || !p1) return;
  const double m0 = total_mass(p0);
  CHECK_NEAR(total_mass(p1), 1.3 * m0, 1e-12 * m0);
  printf("world: total mass %.6f kg, x 1.3: %.6f kg\n", m0, total_mass(p1));
  /* random offsets: each body within its range, seeded */
  gait_world_default(&w);
  w.mass_rand = 0.2;
  w.com_rand = 0.01;
  w.seed = 7;
  gait_plant *a = make(REDUCED, &w), *b = make(REDUCED, &w);
  w.seed = 8;
  gait_plant *c = make(REDUCED, &w);
  if (!a || !b || !c) return;
  const mjModel *M0 = gait_plant_mjmodel(p0), *A = gait_plant_mjmodel(a), *B = gait_plant_mjmodel(b),
                *Cm = gait_plant_mjmodel(c);
  int in_range = 1, same = 1, differ = 0, moved = 0;
  for (int i = 1; i < M0->nbody; i++) {
    if (M0->body_mass[i] > 0) {
      const double r = A->body_mass[i] / M0->body_mass[i];
      in_range &= r >= 0.8 && r <= 1.2;
      in_range &= fabs(A->body_inertia[3 * i] / M0->body_inertia[3 * i] - r) < 1e-12;
    }
    for (int k = 0; k < 3; k++) {
      const double o = A->body_ipos[3 * i + k] - M0->body_ipos[3 * i + k];
      in_range &= fabs(o) <= 0.01;
      moved |= fabs(o) > 1e-4;
    }
    same &= A->body_mass[i] == B->body_mass[i] && A->body_ipos[3 * i] == B->body_ipos[3 * i];
    differ |= A->body_mass[i] != Cm->body_mass[i];
  }
  CHECK(in_range && moved, "each body's mass within x(1 +- 0.2), inertia with it, CoM within +-1 cm");
  CHECK(same && differ, "the offsets are the seed's: the same seed gives the same, another seed others");
  CHECK(fabs(total_mass(a) - m0) > 1e-3, "the random offsets change the total mass");
  gait_plant_free(p0); gait_plant_free(p1); gait_plant_free(a); gait_plant_free(b); gait_plant_free(c);
}

static void test_friction_damping_armature_limits(void) {
  gait_world w;
  gait_world_default(&w);
  gait_plant *p0 = make(REDUCED, &w);
  w.friction = 0.3;
  w.damping_scale = 2;
  w.armature_scale = 0.5;
  w.torque_scale = 0.8;
  gait_plant *p = make(REDUCED, &w);
  if (!p0 || !p) return;
  const mjModel *m0 = gait_plant_mjmodel(p0), *m = gait_plant_mjmodel(p);
  int soles = 0, others_same = 1;
  for (int i = 0; i < m->npair; i++) {
    const char *g1 = mj_id2name(m, mjOBJ_GEOM, m->pair_geom1[i]), *g2 = mj_id2name(m, mjOBJ_GEOM, m->pair_geom2[i]);
    if (g1 && g2 && strstr(g1, "floor")) g1 = g2;  /* MuJoCo puts the plane first */
    if (g1 && strstr(g1, "sole")) {
      soles++;
      CHECK(m->pair_friction[5 * i] == 0.3 && m->pair_friction[5 * i + 1] == 0.3, "sole pair %s friction", g1);
    } else others_same &= m->pair_friction[5 * i] == m0->pair_friction[5 * i];
  }
  CHECK(soles == 8 && others_same, "8 sole pairs get the friction (%d), the other pairs keep theirs", soles);
  for (int i = 0; i < m->nv; i++) {
    CHECK_NEAR(m->dof_damping[i], 2 * m0->dof_damping[i], 1e-15);
    CHECK_NEAR(m->dof_armature[i], 0.5 * m0->dof_armature[i], 1e-15);
  }
  /* the torque limit: a torque far beyond every limit is applied at 0.8 of the model's */
  double big[GAIT_NU], t[GAIT_NU];
  for (int i = 0; i < GAIT_NU; i++) big[i] = 1e4;
  gait_plant_set_torque(p, big);
  gait_plant_applied_torque(p, t);
  for (int i = 0; i < GAIT_NU; i++)
    CHECK_NEAR(t[i], 0.8 * m0->actuator_gear[6 * i] * m0->actuator_ctrlrange[2 * i + 1], 1e-9);
  gait_plant_free(p0);
  gait_plant_free(p);
}

/* --- actuators: delay and torque noise -------------------------------------------------------------- */

static void test_delay(void) {
  const int k = 7, n = 60;
  gait_world w;
  gait_world_default(&w);
  gait_plant *p0 = make(REDUCED, &w);
  w.delay_ticks = k;
  gait_plant *p = make(REDUCED, &w);
  if (!p0 || !p) return;
  double applied0[60][GAIT_NU], applied[60][GAIT_NU], ctrl0[60][GAIT_NU], ctrl[60][GAIT_NU];
  uint64_t rng = 42;
  double q0[GAIT_NQ];
  stand_pose(q0);
  for (int t = 0; t < n; t++) {
    gait_state s;
    gait_plant_true_state(p0, &s);
    double tau[GAIT_NU];
    pd(&s, q0, tau);
    for (int i = 0; i < GAIT_NU; i++) tau[i] += 5 * (2 * gait_rng_uniform(&rng) - 1);
    gait_plant_set_torque(p0, tau);
    gait_plant_set_torque(p, tau);
    gait_plant_applied_torque(p0, applied0[t]);
    gait_plant_applied_torque(p, applied[t]);
    memcpy(ctrl0[t], gait_plant_mjdata(p0)->ctrl, sizeof ctrl0[t]);
    memcpy(ctrl[t], gait_plant_mjdata(p)->ctrl, sizeof ctrl[t]);
    gait_plant_step(p0, 0.001);
    gait_plant_step(p, 0.001);
  }
  int zeros = 1, shifted = 1;
  for (int t = 0; t < n; t++)
    for (int i = 0; i < GAIT_NU; i++) {
      if (t < k) zeros &= applied[t][i] == 0 && ctrl[t][i] == 0;
      else shifted &= applied[t][i] == applied0[t - k][i] && ctrl[t][i] == ctrl0[t - k][i];
    }
  CHECK(zeros, "a delay of %d ticks applies zero torque for the first %d ticks", k, k);
  CHECK(shifted, "a delay of %d ticks applies the torques set %d ticks earlier, exactly", k, k);
  /* reset empties the delay line */
  double q[GAIT_NQ];
  stand_pose(q);
  gait_plant_reset(p, q, NULL);
  double t0[GAIT_NU], one[GAIT_NU];
  for (int i = 0; i < GAIT_NU; i++) one[i] = 1;
  gait_plant_set_torque(p, one);
  gait_plant_applied_torque(p, t0);
  CHECK(t0[0] == 0, "after reset the delay line holds zeros");
  gait_plant_free(p0);
  gait_plant_free(p);
}

/* sample standard deviation and mean */
static void stats(const double *x, int n, double *mean, double *sd) {
  double s = 0, s2 = 0;
  for (int i = 0; i < n; i++) s += x[i];
  *mean = s / n;
  for (int i = 0; i < n; i++) s2 += (x[i] - *mean) * (x[i] - *mean);
  *sd = sqrt(s2 / (n - 1));
}

/* The standard deviation of n normal samples has a relative standard error of 1/sqrt(2(n-1)); a
 * sample sd is accepted within 5 of those of the asked one, the mean within 5 standard errors
 * (sd/sqrt(n)) of the asked bias. */
static void check_normal(const char *what, const double *x, int n, double want_mean, double want_sd) {
  double mean, sd;
  stats(x, n, &mean, &sd);
  const double tol_sd = 5 * want_sd / sqrt(2.0 * (n - 1)), tol_mean = 5 * want_sd / sqrt((double)n);
  printf("world: %s: %d samples, mean %.6g (asked %g, tol %.2g), sd %.6g (asked %g, tol %.2g)\n", what, n, mean,
         want_mean, tol_mean, sd, want_sd, tol_sd);
  CHECK(fabs(sd - want_sd) <= tol_sd, "%s sd %g, asked %g", what, sd, want_sd);
  CHECK(fabs(mean - want_mean) <= tol_mean, "%s mean %g, asked %g", what, mean, want_mean);
}

#define NOISE_TICKS 1000
static void test_noise(void) {
  gait_world w;
  gait_world_default(&w);
  w.seed = 3;
  w.enc_noise = 0.01;
  w.enc_bias = 0.002;
  w.enc_vel_noise = 0.2;
  w.ori_noise = 0.005;
  w.ori_bias[1] = 0.01;
  w.gyro_noise = 0.03;
  w.gyro_bias[0] = -0.02;
  w.vel_noise = 0.05;
  w.vel_bias[2] = 0.1;
  w.torque_noise = 2.0;
  gait_plant *p = make(REDUCED, &w);
  if (!p) return;
  static double enc[NOISE_TICKS * GAIT_NJ], encv[NOISE_TICKS * GAIT_NJ], ori[3][NOISE_TICKS], gyro[3][NOISE_TICKS],
      vel[3][NOISE_TICKS], trq[NOISE_TICKS * GAIT_NU];
  double q0[GAIT_NQ];
  stand_pose(q0);
  for (int t = 0; t < NOISE_TICKS; t++) {
    gait_state s, tr;
    gait_plant_state(p, &s);
    gait_plant_true_state(p, &tr);
    for (int j = 0; j < GAIT_NJ; j++) {
      enc[t * GAIT_NJ + j] = s.qpos[GAIT_QPOS_J(j)] - tr.qpos[GAIT_QPOS_J(j)];
      encv[t * GAIT_NJ + j] = s.qvel[GAIT_QVEL_J(j)] - tr.qvel[GAIT_QVEL_J(j)];
    }
    double qi[4], dq[4], rv[3];  /* the reported orientation relative to the true one, base frame */
    mju_negQuat(qi, tr.qpos + 3);
    mju_mulQuat(dq, qi, s.qpos + 3);
    mju_quat2Vel(rv, dq, 1.0);
    for (int k = 0; k < 3; k++) {
      ori[k][t] = rv[k];
      gyro[k][t] = s.qvel[3 + k] - tr.qvel[3 + k];
      vel[k][t] = s.qvel[k] - tr.qvel[k];
    }
    CHECK(!memcmp(s.qpos, tr.qpos, 3 * sizeof(double)), "the base position is exact");
    double tau[GAIT_NU], ap[GAIT_NU];
    pd(&tr, q0, tau);
    gait_plant_set_torque(p, tau);
    gait_plant_applied_torque(p, ap);
    for (int i = 0; i < GAIT_NU; i++) trq[t * GAIT_NU + i] = ap[i] - tau[i];
    gait_plant_step(p, 0.001);
  }
  check_normal("encoder angle noise", enc, NOISE_TICKS * GAIT_NJ, 0.002, 0.01);
  check_normal("encoder rate noise", encv, NOISE_TICKS * GAIT_NJ, 0, 0.2);
  const char *ax = "xyz";
  for (int k = 0; k < 3; k++) {
    char what[64];
    snprintf(what, sizeof what, "orientation noise (%c)", ax[k]);
    check_normal(what, ori[k], NOISE_TICKS, k == 1 ? 0.01 : 0, 0.005);
    snprintf(what, sizeof what, "gyro noise (%c)", ax[k]);
    check_normal(what, gyro[k], NOISE_TICKS, k == 0 ? -0.02 : 0, 0.03);
    snprintf(what, sizeof what, "base velocity noise (%c)", ax[k]);
    check_normal(what, vel[k], NOISE_TICKS, k == 2 ? 0.1 : 0, 0.05);
  }
  check_normal("torque noise", trq, NOISE_TICKS * GAIT_NU, 0, 2.0);
  /* seeded: the same world gives the same readings; reseeding restarts the stream */
  gait_plant *p2 = make(REDUCED, &w);
  gait_state a, b;
  gait_plant_reseed(p, 11);
  gait_plant_reseed(p2, 11);
  gait_plant_reset(p, q0, NULL);
  gait_plant_reset(p2, q0, NULL);
  gait_plant_state(p, &a);
  gait_plant_state(p2, &b);
  CHECK(!memcmp(&a, &b, sizeof a), "the same seed gives the same sensor noise");
  gait_plant_free(p2);
  gait_plant_free(p);
  /* encoder offsets: fixed per joint, within the range, from the seed */
  gait_world_default(&w);
  w.seed = 5;
  w.enc_offset = 0.05;
  p = make(REDUCED, &w);
  if (!p) return;
  double off[GAIT_NJ], lo = 1, hi = -1;
  int fixed = 1;
  for (int t = 0; t < 20; t++) {
    gait_state s, tr;
    gait_plant_state(p, &s);
    gait_plant_true_state(p, &tr);
    for (int j = 0; j < GAIT_NJ; j++) {
      const double o = s.qpos[GAIT_QPOS_J(j)] - tr.qpos[GAIT_QPOS_J(j)];
      if (t == 0) off[j] = o;
      fixed &= fabs(o - off[j]) < 1e-12;
      lo = fmin(lo, o);
      hi = fmax(hi, o);
    }
    double z[GAIT_NU] = {0};
    gait_plant_set_torque(p, z);
    gait_plant_step(p, 0.001);
  }
  CHECK(fixed && lo >= -0.05 && hi <= 0.05 && hi - lo > 0.02, "encoder offsets fixed, within +-0.05 (%g..%g)", lo, hi);
  gait_plant_free(p);
}

/* --- the ground ------------------------------------------------------------------------------------- */

/* Stands the robot on the plant's ground for `ticks` under the joint PD from its stand. */
static void stand_on(gait_plant *p, int ticks) {
  double q0[GAIT_NQ];
  stand_pose(q0);
  for (int t = 0; t < ticks; t++) {
    gait_state s;
    gait_plant_true_state(p, &s);
    double tau[GAIT_NU];
    pd(&s, q0, tau);
    gait_plant_set_torque(p, tau);
    gait_plant_step(p, 0.001);
  }
}

static void test_slope(void) {
  gait_world w;
  gait_world_default(&w);
  w.slope_pitch = 0.12;
  w.slope_roll = -0.05;
  gait_plant *p = make(REDUCED, &w);
  if (!p) return;
  CHECK_NEAR(gait_plant_ground_height(p, 2, 3), 2 * tan(0.12) + 3 * tan(-0.05), 1e-15);
  stand_on(p, 300);
  double n[3] = {-tan(0.12), tan(0.05), 1};
  mju_normalize3(n);
  const mjModel *m = gait_plant_mjmodel(p);
  const mjData *d = gait_plant_mjdata(p);
  const int floor = mj_name2id(m, mjOBJ_GEOM, "floor");
  int contacts = 0;
  double worst = 0, worst_h = 0;
  for (int c = 0; c < d->ncon; c++) {
    const mjContact *k = d->contact + c;
    if (k->geom1 != floor && k->geom2 != floor) continue;
    contacts++;
    /* MuJoCo's contact normal points from geom1 to geom2 */
    const double sign = k->geom2 == floor ? -1 : 1;
    worst = fmax(worst, 1 - sign * mju_dot3(k->frame, n));
    worst_h = fmax(worst_h, fabs(k->pos[2] - gait_plant_ground_height(p, k->pos[0], k->pos[1])));
  }
  printf("world: slope pitch 0.12 roll -0.05 rad: %d floor contacts, 1 - n.n_asked at most %.3g, contact height off the ground by at most %.3g m\n",
         contacts, worst, worst_h);
  CHECK(contacts >= 4, "the robot stands on the slope (%d contacts)", contacts);
  CHECK(worst < 1e-12, "every contact's normal is the asked slope's normal (1 - cos %g)", worst);
  CHECK(worst_h < 2e-3, "the contacts lie on the ground (%g m)", worst_h);
  CHECK(gait_plant_fallen(p) == GAIT_UPRIGHT, "standing on the slope");
  gait_plant_free(p);
}

static void test_falls_against_terrain(void) {
  gait_world w;
  gait_world_default(&w);
  w.slope_pitch = 0.2;
  gait_plant *p = make(REDUCED, &w);
  if (!p) return;
  double q[GAIT_NQ];
  stand_pose(q);
  q[0] = -5;  /* down the slope: the ground is 1 m below z = 0 */
  gait_plant_reset(p, q, NULL);
  stand_on(p, 200);
  gait_state s;
  gait_plant_true_state(p, &s);
  const double g = gait_plant_ground_height(p, s.qpos[0], s.qpos[1]);
  printf("world: on the slope at x = %.2f: base z %.3f m, ground %.3f m\n", s.qpos[0], s.qpos[2], g);
  CHECK(g < -0.9 && s.qpos[2] - g > 0.9, "reset stood the robot on the ground down the slope");
  CHECK(gait_fall_test(s.qpos, 0.0) == GAIT_FELL_LOW, "judged against z = 0 it would have fallen");
  CHECK(gait_plant_fallen(p) == GAIT_UPRIGHT, "judged against the terrain it stands");
  /* up the slope, a base 0.5 m above the ground is a fall, though 1.5 m above z = 0 */
  q[0] = 5;
  gait_plant_reset(p, q, NULL);
  gait_plant_true_state(p, &s);
  double low[GAIT_NQ];
  memcpy(low, s.qpos, sizeof low);
  low[2] = gait_plant_ground_height(p, low[0], low[1]) + 0.5;
  gait_plant_reset(p, low, NULL);  /* lifted back onto the ground by the reset: so set it after */
  mjData *d = (mjData *)gait_plant_mjdata(p);
  d->qpos[2] = low[2];
  CHECK(gait_fall_test(d->qpos, 0.0) == GAIT_UPRIGHT && gait_plant_fallen(p) == GAIT_FELL_LOW,
        "a base 0.5 m above the slope is low, though 1.5 m above z = 0");
  gait_plant_free(p);
}

static void test_stairs_and_rough(void) {
  gait_world w;
  gait_world_default(&w);
  w.step_height = 0.04;
  w.step_distance = 0.6;
  w.ground_extent = 4;
  gait_plant *p = make(REDUCED, &w);
  if (!p) return;
  CHECK(mj_name2id(gait_plant_mjmodel(p), mjOBJ_HFIELD, "gait-ground") >= 0, "stairs are a heightfield");
  const double tol = 1e-6;  /* float heightfield samples of a 0.16 m range */
  CHECK_NEAR(gait_plant_ground_height(p, 0.3, 0.7), 0, tol);
  CHECK_NEAR(gait_plant_ground_height(p, 0.9, -1.2), 0.04, tol);
  CHECK_NEAR(gait_plant_ground_height(p, 1.5, 2.0), 0.08, tol);
  CHECK_NEAR(gait_plant_ground_height(p, -3.0, 0.0), 0, tol);
  /* MuJoCo sees the same ground: the robot stands on the first step */
  double q[GAIT_NQ];
  stand_pose(q);
  q[0] = 0.9;
  gait_plant_reset(p, q, NULL);
  stand_on(p, 300);
  const mjModel *m = gait_plant_mjmodel(p);
  const mjData *d = gait_plant_mjdata(p);
  int contacts = 0;
  double worst_h = 0;
  for (int c = 0; c < d->ncon; c++) {
    contacts++;
    worst_h = fmax(worst_h, fabs(d->contact[c].pos[2] - gait_plant_ground_height(p, d->contact[c].pos[0], d->contact[c].pos[1])));
  }
  gait_state s;
  gait_plant_true_state(p, &s);
  printf("world: on a 4 cm step: base z %.4f m, %d contacts, at most %.3g m off the ground\n", s.qpos[2], contacts, worst_h);
  CHECK(contacts >= 4 && worst_h < 2e-3, "the robot stands on the step's heightfield (%d contacts, %g m)", contacts, worst_h);
  CHECK(s.qpos[2] > 1.0 && gait_plant_fallen(p) == GAIT_UPRIGHT, "on the step, upright");
  (void)m;
  gait_plant_free(p);
  /* rough ground: within the amplitude, flat at the start (within 0.5 m; 0.45 m where no heightfield cell reaches the rough part), the seed's */
  gait_world_default(&w);
  w.rough_amplitude = 0.03;
  w.rough_wavelength = 0.5;
  w.ground_extent = 3;
  w.seed = 1;
  gait_plant *a = make(REDUCED, &w), *b = make(REDUCED, &w);
  w.seed = 2;
  gait_plant *c = make(REDUCED, &w);
  if (!a || !b || !c) return;
  double hmax = 0, flat = 0, diff = 0;
  int same = 1;
  for (double x = -2.9; x < 2.9; x += 0.037)
    for (double y = -2.9; y < 2.9; y += 0.041) {
      const double h = gait_plant_ground_height(a, x, y);
      hmax = fmax(hmax, fabs(h));
      if (hypot(x, y) < 0.45) flat = fmax(flat, fabs(h));
      same &= h == gait_plant_ground_height(b, x, y);
      diff = fmax(diff, fabs(h - gait_plant_ground_height(c, x, y)));
    }
  printf("world: rough ground amplitude 0.03 m: largest |z| %.4f m, within 0.5 m of the origin %.2g m\n", hmax, flat);
  CHECK(hmax <= 0.03 + 1e-6 && hmax > 0.015, "heights within the amplitude (%g)", hmax);
  CHECK(flat < 1e-6, "flat where the robot starts (%g)", flat);
  CHECK(same && diff > 0.01, "the seed's ground: the same seed the same, another another");
  gait_plant_free(a); gait_plant_free(b); gait_plant_free(c);
  /* one parse for plants that differ in seed: _mj with the loaded ground; a flat model is refused */
  mjModel *mj = NULL;
  char err[300];
  CHECK(gait_world_load(REDUCED, &w, &mj, err, sizeof err) == GAIT_OK, "gait_world_load: %s", err);
  gait_plant *e = NULL;
  CHECK(gait_plant_make_world_mj(mj, &w, &e, err, sizeof err) == GAIT_OK, "make from the loaded ground: %s", err);
  gait_plant_free(e);
  mjModel *flat_mj = mj_loadXML(REDUCED, NULL, err, sizeof err);
  e = NULL;
  CHECK(gait_plant_make_world_mj(flat_mj, &w, &e, err, sizeof err) == GAIT_E_MODEL && !e && strstr(err, "gait_world_load"),
        "a model without the world's ground is refused: %s", err);
  mj_deleteModel(flat_mj);
  mj_deleteModel(mj);
}

/* --- the closed-loop plant through the adapter ------------------------------------------------------ */

static void test_closed_adapter(void) {
  if (access(CLOSED, R_OK)) { printf("world: SKIP the adapter: no %s\n", CLOSED); return; }
  gait_plant *c = make(CLOSED, NULL), *r = make(REDUCED, NULL);
  if (!c || !r) return;
  CHECK(gait_plant_adapted(c), "digit_closed.xml goes through the adapter");
  gait_state sc, sr;
  gait_plant_state(c, &sc);
  gait_plant_state(r, &sr);
  double d0 = 0;
  for (int i = 0; i < GAIT_NQ; i++) d0 = fmax(d0, fabs(sc.qpos[i] - sr.qpos[i]));
  /* the reduced model's knee-tarsus quartic leaves up to 3.2e-5 rad against the loop it was fitted to
   * (models/digit.xml); the reset's loop solve takes it up in the heel spring, which the rigid-equivalent
   * reading puts back at rest */
  CHECK(d0 < 5e-5, "at the stand the adapter's state is the reduced stand within the coupling fit (%g)", d0);
  /* a pure toe-pitch torque reaches the toe through the rods: the cranks get J^-T of it (the model's
   * recorded stand linkage), and the toe joints get what was asked */
  double tau[GAIT_NU] = {0}, ap[GAIT_NU];
  tau[GAIT_M_L_TOE_A] = 10;
  tau[GAIT_M_L_TOE_B] = 3;
  gait_plant_set_torque(c, tau);
  gait_plant_applied_torque(c, ap);
  CHECK_NEAR(ap[GAIT_M_L_TOE_A], 10, 1e-9);
  CHECK_NEAR(ap[GAIT_M_L_TOE_B], 3, 1e-9);
  const mjModel *m = gait_plant_mjmodel(c);
  const int num = mj_name2id(m, mjOBJ_NUMERIC, "left-toe-linkage-stand");
  if (num >= 0) {
    const double *J = m->numeric_data + m->numeric_adr[num], det = J[0] * J[3] - J[1] * J[2];
    /* tau_AB = J^-T tau_pr */
    const double tA = (J[3] * 10 - J[2] * 3) / det, tB = (-J[1] * 10 + J[0] * 3) / det;
    const mjData *d = gait_plant_mjdata(c);
    const int a = mj_name2id(m, mjOBJ_ACTUATOR, "left-toe-A"), b = mj_name2id(m, mjOBJ_ACTUATOR, "left-toe-B");
    CHECK_NEAR(m->actuator_gear[6 * a] * d->ctrl[a], tA, 1e-5);
    CHECK_NEAR(m->actuator_gear[6 * b] * d->ctrl[b], tB, 1e-5);
  }
  /* standing 2 s under the same joint PD, each plant from its own reported state: the closed plant's
   * springs sag under the load (shin, heel spring; models/README.md), so its reported state matches the
   * reduced one within 2 cm of base height, 0.05 rad of torso tilt and 0.08 rad on every joint */
  double q0[GAIT_NQ];
  stand_pose(q0);
  for (int t = 0; t < 2000; t++) {
    gait_plant *ps[2] = {c, r};
    for (int k = 0; k < 2; k++) {
      gait_state s;
      gait_plant_state(ps[k], &s);
      double u[GAIT_NU];
      pd(&s, q0, u);
      gait_plant_set_torque(ps[k], u);
      CHECK(gait_plant_step(ps[k], 0.001) == GAIT_OK, "step");
    }
  }
  gait_plant_state(c, &sc);
  gait_plant_state(r, &sr);
  double worst_j = 0, rc, pc, rr, pr;
  int worst_at = 0;
  for (int j = 0; j < GAIT_NJ; j++)
    if (fabs(sc.qpos[GAIT_QPOS_J(j)] - sr.qpos[GAIT_QPOS_J(j)]) > worst_j) {
      worst_j = fabs(sc.qpos[GAIT_QPOS_J(j)] - sr.qpos[GAIT_QPOS_J(j)]);
      worst_at = j;
    }
  gait_roll_pitch(sc.qpos + 3, &rc, &pc);
  gait_roll_pitch(sr.qpos + 3, &rr, &pr);
  printf("world: standing 2 s, closed vs reduced plant: base z %.4f vs %.4f m, tilt %.4f vs %.4f rad, joints differ by at most %.4f rad (%s)\n",
         sc.qpos[2], sr.qpos[2], hypot(rc, pc), hypot(rr, pr), worst_j, gait_joint_name(worst_at));
  CHECK(fabs(sc.qpos[2] - sr.qpos[2]) < 0.02, "base height within 2 cm");
  CHECK(fabs(hypot(rc, pc) - hypot(rr, pr)) < 0.05, "tilt within 0.05 rad");
  CHECK(worst_j < 0.08, "every joint within 0.08 rad (%s: %g)", gait_joint_name(worst_at), worst_j);
  CHECK(gait_plant_fallen(c) == GAIT_UPRIGHT, "the closed plant stands");
  gait_plant_free(c);
  gait_plant_free(r);
}

/* --- nothing allocates after make ------------------------------------------------------------------- */

static void test_no_alloc(void) {
  gait_world w;
  gait_world_default(&w);
  w.delay_ticks = 3;
  w.torque_noise = 1;
  w.enc_noise = 0.001;
  w.ori_noise = 0.001;
  w.gyro_noise = 0.01;
  w.vel_noise = 0.01;
  w.slope_pitch = 0.05;
  const char *paths[2] = {REDUCED, CLOSED};
  for (int k = 0; k < 2; k++) {
    if (access(paths[k], R_OK)) continue;
    gait_plant *p = make(paths[k], &w);
    if (!p) continue;
    double q0[GAIT_NQ];
    stand_pose(q0);
    alloc_count_begin();
    for (int t = 0; t < 50; t++) {
      gait_state s;
      gait_plant_state(p, &s);
      double tau[GAIT_NU];
      pd(&s, q0, tau);
      gait_plant_prepare(p);
      gait_plant_set_torque(p, tau);
      gait_plant_step(p, 0.001);
      (void)gait_plant_fallen(p);
    }
    gait_plant_reset(p, q0, NULL);
    long n = alloc_count_end();
    CHECK(n == 0, "%s in a perturbed world: %ld allocations in 50 ticks and a reset", paths[k], n);
    gait_plant_free(p);
  }
}

int main(void) {
  load_limits();
  test_default_is_mujoco();
  test_check();
  test_mass();
  test_friction_damping_armature_limits();
  test_delay();
  test_noise();
  test_slope();
  test_falls_against_terrain();
  test_stairs_and_rough();
  test_closed_adapter();
  test_no_alloc();
  return test_report("test_world");
}
