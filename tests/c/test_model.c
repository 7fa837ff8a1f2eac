/* models/digit.xml: shape, layout, mass, motors, sites, the stand keyframe, the knee->tarsus coupling
 * against the achilles-rod geometry, contact filtering, standing under a joint PD for 5 s, and the
 * evidence for the chosen timestep (same trajectory at dt and dt/4). MuJoCo 2.2.2 directly. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "gait/layout.h"
#include "testlib.h"

#ifndef GAIT_DEFAULT_MODEL
#define GAIT_DEFAULT_MODEL "models/digit.xml"
#endif

static const char *joint_names[GAIT_NJ] = {
  "left-hip-roll", "left-hip-yaw", "left-hip-pitch", "left-knee", "left-shin", "left-tarsus",
  "left-toe-pitch", "left-toe-roll", "left-shoulder-roll", "left-shoulder-pitch", "left-shoulder-yaw",
  "left-elbow", "right-hip-roll", "right-hip-yaw", "right-hip-pitch", "right-knee", "right-shin",
  "right-tarsus", "right-toe-pitch", "right-toe-roll", "right-shoulder-roll", "right-shoulder-pitch",
  "right-shoulder-yaw", "right-elbow"};

/* Digit's motors (figures.json): name, the joint it drives in the reduced model, gear, ctrl limit */
static const struct { const char *name, *joint; double gear, ctrl; } motors[GAIT_NU] = {
  {"left-hip-roll", "left-hip-roll", 80, 1.4}, {"left-hip-yaw", "left-hip-yaw", 50, 1.4},
  {"left-hip-pitch", "left-hip-pitch", 16, 12.5}, {"left-knee", "left-knee", 16, 12.5},
  {"left-toe-A", "left-toe-pitch", 50, 0.9}, {"left-toe-B", "left-toe-roll", 50, 0.9},
  {"right-hip-roll", "right-hip-roll", 80, 1.4}, {"right-hip-yaw", "right-hip-yaw", 50, 1.4},
  {"right-hip-pitch", "right-hip-pitch", 16, 12.5}, {"right-knee", "right-knee", 16, 12.5},
  {"right-toe-A", "right-toe-pitch", 50, 0.9}, {"right-toe-B", "right-toe-roll", 50, 0.9},
  {"left-shoulder-roll", "left-shoulder-roll", 80, 1.4}, {"left-shoulder-pitch", "left-shoulder-pitch", 80, 1.4},
  {"left-shoulder-yaw", "left-shoulder-yaw", 50, 1.4}, {"left-elbow", "left-elbow", 80, 1.4},
  {"right-shoulder-roll", "right-shoulder-roll", 80, 1.4}, {"right-shoulder-pitch", "right-shoulder-pitch", 80, 1.4},
  {"right-shoulder-yaw", "right-shoulder-yaw", 50, 1.4}, {"right-elbow", "right-elbow", 80, 1.4}};

#define FIGURES_MASS 47.925414 /* sum of every body in figures.json */
#define ROD_LENGTH 0.5011944   /* achilles rod, ball to anchor at qpos0 (derive_coupling.py) */

static const char *sides[2] = {"left", "right"};

static int id_of(const mjModel *m, int type, const char *name) {
  int id = mj_name2id(m, type, name);
  CHECK(id >= 0, "missing %s", name);
  return id;
}

static double poly(const double *c, double x) { return c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4]))); }

static void test_shape(const mjModel *m) {
  CHECK(m->nq == GAIT_NQ && m->nv == GAIT_NV && m->nu == GAIT_NU, "nq=%d nv=%d nu=%d", m->nq, m->nv, m->nu);
  CHECK(m->njnt == 1 + GAIT_NJ, "njnt=%d", m->njnt);
  CHECK(m->jnt_type[0] == mjJNT_FREE && m->jnt_qposadr[0] == 0, "joint 0 must be the free base");
  for (int j = 0; j < GAIT_NJ && j + 1 < m->njnt; j++) {
    const char *n = mj_id2name(m, mjOBJ_JOINT, j + 1);
    CHECK(n && !strcmp(n, joint_names[j]), "joint %d is %s, expected %s", j, n ? n : "(null)", joint_names[j]);
    CHECK(m->jnt_type[j + 1] == mjJNT_HINGE, "%s is not a hinge", joint_names[j]);
    CHECK(m->jnt_qposadr[j + 1] == GAIT_QPOS_J(j) && m->jnt_dofadr[j + 1] == GAIT_QVEL_J(j), "%s address", joint_names[j]);
  }
  CHECK(!strcmp(mj_id2name(m, mjOBJ_BODY, m->jnt_bodyid[0]), "base"), "the free joint is not on body base");
  CHECK(id_of(m, mjOBJ_GEOM, "floor") >= 0, "floor");
}

static void test_motors(const mjModel *m) {
  for (int i = 0; i < GAIT_NU && i < m->nu; i++) {
    const char *n = mj_id2name(m, mjOBJ_ACTUATOR, i);
    CHECK(n && !strcmp(n, motors[i].name), "motor %d is %s, expected %s", i, n ? n : "(null)", motors[i].name);
    CHECK(m->actuator_trntype[i] == mjTRN_JOINT, "%s does not drive a joint", motors[i].name);
    const char *j = mj_id2name(m, mjOBJ_JOINT, m->actuator_trnid[2 * i]);
    CHECK(j && !strcmp(j, motors[i].joint), "%s drives %s, expected %s", motors[i].name, j ? j : "?", motors[i].joint);
    CHECK_NEAR(m->actuator_gear[6 * i], motors[i].gear, 1e-12);
    CHECK(m->actuator_ctrllimited[i], "%s is not ctrllimited", motors[i].name);
    CHECK_NEAR(m->actuator_ctrlrange[2 * i], -motors[i].ctrl, 1e-12);
    CHECK_NEAR(m->actuator_ctrlrange[2 * i + 1], motors[i].ctrl, 1e-12);
  }
  /* the driven joints keep the motor's reflected inertia (armature): toe joints take toe-A/B's */
  int tp = id_of(m, mjOBJ_JOINT, "left-toe-pitch"), kn = id_of(m, mjOBJ_JOINT, "left-knee");
  CHECK_NEAR(m->dof_armature[m->jnt_dofadr[tp]], 0.035, 1e-12);
  CHECK_NEAR(m->dof_armature[m->jnt_dofadr[kn]], 0.120576, 1e-12);
  CHECK_NEAR(m->dof_damping[m->jnt_dofadr[kn]], 1.0, 1e-12);
  CHECK_NEAR(m->dof_frictionloss[m->jnt_dofadr[kn]], 0.5, 1e-12);
}

static void test_mass(const mjModel *m) {
  double mass = mj_getTotalmass((mjModel *)m);
  printf("model: total mass %.4f kg (figures %.4f kg)\n", mass, FIGURES_MASS);
  CHECK(fabs(mass - 47.93) <= 0.01 * 47.93, "total mass %.4f kg not within 1%% of 47.93", mass);
}

/* the stand keyframe: soles flat on the floor, base at ~1 m, constraints satisfied exactly */
static void test_keyframe(const mjModel *m, mjData *d) {
  int key = id_of(m, mjOBJ_KEY, "stand");
  if (key < 0) return;
  mj_resetDataKeyframe(m, d, key);
  mj_forward(m, d);
  CHECK(fabs(d->qpos[2] - 1.0) < 0.02, "stand base height %.4f, expected about 1.0", d->qpos[2]);
  CHECK(fabs(d->qpos[3] - 1) < 1e-12, "stand base not upright");
  double foot_y[2] = {0, 0};
  for (int s = 0; s < 2; s++) {
    char name[32];
    snprintf(name, sizeof name, "%s-foot", sides[s]);
    int f = id_of(m, mjOBJ_SITE, name);
    if (f < 0) continue;
    const double *R = d->site_xmat + 9 * f; /* row-major: column k = local axis k in world */
    CHECK(R[8] > 1 - 1e-9, "%s z axis not up (z.z=%.9f)", name, R[8]);
    CHECK(R[0] > 1 - 1e-9, "%s x axis not forward (x.x=%.9f)", name, R[0]);
    CHECK(fabs(d->site_xpos[3 * f + 2]) < 1e-9, "%s at z=%.3g, not on the floor", name, d->site_xpos[3 * f + 2]);
    foot_y[s] = d->site_xpos[3 * f + 1];
    /* corner order: 0 toe-left, 1 toe-right, 2 heel-left, 3 heel-right (foot frame, x toe, y left) */
    double c[4][3];
    for (int k = 0; k < 4; k++) {
      snprintf(name, sizeof name, "%s-sole-%d", sides[s], k);
      int id = mj_name2id(m, mjOBJ_SITE, name);
      for (int i = 0; i < 3; i++) c[k][i] = id >= 0 ? d->site_xpos[3 * id + i] : 0;
    }
    CHECK(c[0][0] > c[2][0] + 0.2 && c[1][0] > c[3][0] + 0.2, "%s sole corners 0,1 not at the toe", sides[s]);
    CHECK(c[0][1] > c[1][1] + 0.05 && c[2][1] > c[3][1] + 0.05, "%s sole corners 0,2 not on the left", sides[s]);
    for (int i = 0; i < 2; i++)
      CHECK_NEAR(0.25 * (c[0][i] + c[1][i] + c[2][i] + c[3][i]), d->site_xpos[3 * f + i], 1e-9);
    for (int k = 0; k < 4; k++) {
      snprintf(name, sizeof name, "%s-sole-%d", sides[s], k);
      int c = id_of(m, mjOBJ_SITE, name);
      if (c < 0) continue;
      CHECK(fabs(d->site_xpos[3 * c + 2]) < 1e-9, "%s at z=%.3g, sole not flat on the floor", name, d->site_xpos[3 * c + 2]);
      char body[32];
      snprintf(body, sizeof body, "%s-toe-roll", sides[s]);
      CHECK(m->site_bodyid[c] == mj_name2id(m, mjOBJ_BODY, body), "%s not on %s", name, body);
      /* the sphere of the same name touches the floor exactly at the site */
      int g = id_of(m, mjOBJ_GEOM, name);
      if (g >= 0) CHECK_NEAR(d->geom_xpos[3 * g + 2] - m->geom_size[3 * g], 0.0, 1e-9);
    }
  }
  double width = foot_y[0] - foot_y[1];
  printf("model: stand base height %.4f m, sole centres %.4f m apart, knee %.4f rad\n", d->qpos[2], width,
         d->qpos[GAIT_QPOS_J(GAIT_J_L_KNEE)]);
  CHECK(width >= 0.25 && width <= 0.30, "feet %.3f m apart", width);
  /* every contact at the keyframe is a sole sphere on the floor, none penetrating (the spheres'
   * lowest points are at z = 0 above: whether an exact touch counts as a contact is rounding) */
  int floor = mj_name2id(m, mjOBJ_GEOM, "floor");
  for (int c = 0; c < d->ncon; c++) {
    int g1 = d->contact[c].geom1, g2 = d->contact[c].geom2, g = g1 == floor ? g2 : g1;
    const char *n = mj_id2name(m, mjOBJ_GEOM, g);
    CHECK((g1 == floor || g2 == floor) && n && strstr(n, "-sole-"), "unexpected contact %s", n ? n : "(unnamed)");
    CHECK(fabs(d->contact[c].dist) < 1e-9, "%s penetrates %.3g m at the keyframe", n ? n : "?", -d->contact[c].dist);
  }
  CHECK(d->ncon <= 8, "ncon %d at the keyframe", d->ncon);
  for (int s = 0; s < 2; s++) {
    char name[40];
    snprintf(name, sizeof name, "%s-achilles-coupling", sides[s]);
    int e = id_of(m, mjOBJ_EQUALITY, name);
    int knee = GAIT_QPOS_J(s ? GAIT_J_R_KNEE : GAIT_J_L_KNEE), tars = GAIT_QPOS_J(s ? GAIT_J_R_TARSUS : GAIT_J_L_TARSUS);
    if (e >= 0) CHECK(fabs(d->qpos[tars] - poly(m->eq_data + mjNEQDATA * e, d->qpos[knee])) < 1e-9, "%s violated at stand", name);
    CHECK(d->qpos[GAIT_QPOS_J(s ? GAIT_J_R_SHIN : GAIT_J_L_SHIN)] == 0, "%s shin not 0 at stand", sides[s]);
  }
  const char *site_names[] = {"imu", "left-hand", "right-hand"};
  for (int i = 0; i < 3; i++) id_of(m, mjOBJ_SITE, site_names[i]);
  CHECK(m->site_bodyid[mj_name2id(m, mjOBJ_SITE, "imu")] == mj_name2id(m, mjOBJ_BODY, "base"), "imu not on base");
}

/* The coupling in the model must keep the removed achilles rod at its length: the sites at the rod's
 * ball (hip-pitch body) and anchor (tarsus) stay ROD_LENGTH apart over the whole knee range. */
static void test_coupling_geometry(const mjModel *m, mjData *d) {
  for (int s = 0; s < 2; s++) {
    char ball[40], anchor[40], eq[40], kname[32];
    snprintf(ball, sizeof ball, "%s-achilles-ball", sides[s]);
    snprintf(anchor, sizeof anchor, "%s-achilles-anchor", sides[s]);
    snprintf(eq, sizeof eq, "%s-achilles-coupling", sides[s]);
    snprintf(kname, sizeof kname, "%s-knee", sides[s]);
    int b = id_of(m, mjOBJ_SITE, ball), a = id_of(m, mjOBJ_SITE, anchor), e = id_of(m, mjOBJ_EQUALITY, eq);
    int kj = id_of(m, mjOBJ_JOINT, kname);
    if (b < 0 || a < 0 || e < 0 || kj < 0) continue;
    CHECK(m->eq_type[e] == mjEQ_JOINT, "%s is not a joint equality", eq);
    CHECK(m->eq_obj1id[e] == kj + 2 && m->eq_obj2id[e] == kj, "%s must tie the tarsus (joint1) to the knee (joint2)", eq);
    int knee = m->jnt_qposadr[kj], tars = knee + 2;
    double worst = 0, lo = m->jnt_range[2 * kj], hi = m->jnt_range[2 * kj + 1];
    for (int i = 0; i <= 200; i++) {
      mj_resetData(m, d);
      d->qpos[knee] = lo + (hi - lo) * i / 200.0;
      d->qpos[tars] = poly(m->eq_data + mjNEQDATA * e, d->qpos[knee]);
      mj_kinematics(m, d);
      double v[3];
      mju_sub3(v, d->site_xpos + 3 * a, d->site_xpos + 3 * b);
      double err = fabs(mju_norm3(v) - ROD_LENGTH);
      if (err > worst) worst = err;
    }
    printf("model: %s rod length error over the knee range [%.3f, %.3f] rad: max %.2e m\n", sides[s], lo, hi, worst);
    /* the fit's angular residual (3e-5 rad) moves the anchor by a few micrometres */
    CHECK(worst < 2e-5, "%s coupling lets the achilles rod length change by %.3g m", sides[s], worst);
  }
}

/* robot geoms never collide with each other; only the sole spheres of the feet touch the floor */
static void test_contact_filter(const mjModel *m) {
  int floor = mj_name2id(m, mjOBJ_GEOM, "floor");
  int pairs = 0, soles = 0;
  for (int g1 = 0; g1 < m->ngeom; g1++) {
    if (g1 == floor) continue;
    const char *n1 = mj_id2name(m, mjOBJ_GEOM, g1);
    const char *b1 = mj_id2name(m, mjOBJ_BODY, m->geom_bodyid[g1]);
    int with_floor = (m->geom_contype[g1] & m->geom_conaffinity[floor]) || (m->geom_contype[floor] & m->geom_conaffinity[g1]);
    int sole = n1 && strstr(n1, "-sole-");
    soles += sole && with_floor;
    if (b1 && (strstr(b1, "toe") || strstr(b1, "tarsus")) && !sole)
      CHECK(!with_floor, "foot geom %d on %s can touch the floor (only the sole spheres may)", g1, b1);
    for (int g2 = g1 + 1; g2 < m->ngeom; g2++) {
      if (g2 == floor) continue;
      if ((m->geom_contype[g1] & m->geom_conaffinity[g2]) || (m->geom_contype[g2] & m->geom_conaffinity[g1])) pairs++;
    }
  }
  CHECK(pairs == 0, "%d robot geom pairs can collide with each other", pairs);
  CHECK(soles == 8, "%d sole spheres collide with the floor, expected 8", soles);

  /* MuJoCo checks only the listed pairs: each is a robot geom the filter lets touch the floor, and
   * each such geom is listed once, with the parameters MuJoCo's mixing gives its two geoms (what the
   * dynamic pairs had): condim and friction the larger, solref and solimp the solmix-weighted mean */
  CHECK(m->opt.collision == mjCOL_PAIR, "collision mode %d, expected predefined pairs", m->opt.collision);
  int listed = 0, sole_pairs = 0, touching = 0;
  for (int g = 0; g < m->ngeom; g++)
    if (g != floor && ((m->geom_contype[g] & m->geom_conaffinity[floor]) || (m->geom_contype[floor] & m->geom_conaffinity[g])))
      touching++;
  for (int p = 0; p < m->npair; p++) {
    int a = m->pair_geom1[p], b = m->pair_geom2[p];
    int g = a == floor ? b : a;
    CHECK((a == floor) != (b == floor), "pair %d is not robot-floor (%d, %d)", p, a, b);
    CHECK((m->geom_contype[g] & m->geom_conaffinity[floor]) || (m->geom_contype[floor] & m->geom_conaffinity[g]),
          "pair %d: geom %d is one the filter keeps off the floor", p, g);
    for (int q = 0; q < p; q++)
      CHECK(m->pair_geom1[q] != a || m->pair_geom2[q] != b, "pair %d listed twice", p);
    const char *n = mj_id2name(m, mjOBJ_GEOM, g);
    sole_pairs += n && strstr(n, "-sole-") != NULL;
    listed++;
    double w = m->geom_solmix[g] / (m->geom_solmix[g] + m->geom_solmix[floor]);
    CHECK(m->pair_dim[p] == (m->geom_condim[g] > m->geom_condim[floor] ? m->geom_condim[g] : m->geom_condim[floor]),
          "pair %d condim %d", p, m->pair_dim[p]);
    for (int k = 0; k < 2; k++)
      CHECK_NEAR(m->pair_solref[mjNREF * p + k], w * m->geom_solref[mjNREF * g + k] + (1 - w) * m->geom_solref[mjNREF * floor + k], 1e-12);
    for (int k = 0; k < mjNIMP; k++)
      CHECK_NEAR(m->pair_solimp[mjNIMP * p + k], w * m->geom_solimp[mjNIMP * g + k] + (1 - w) * m->geom_solimp[mjNIMP * floor + k], 1e-12);
    /* a pair's 5 frictions: tangential twice, torsional, rolling twice (a geom's 3) */
    const int axis[5] = {0, 0, 1, 2, 2};
    for (int k = 0; k < 5; k++)
      CHECK_NEAR(m->pair_friction[5 * p + k], fmax(m->geom_friction[3 * g + axis[k]], m->geom_friction[3 * floor + axis[k]]), 1e-12);
  }
  CHECK(listed == touching, "%d floor pairs listed for %d geoms that may touch the floor", listed, touching);
  CHECK(sole_pairs == 8, "%d sole pairs, expected 8", sole_pairs);
}

/* ---------------------------------------------------------------- simulation under a joint PD */

struct pd_run {
  double hmin, hmax, coupling_max, shin_max, pen_max, tilt_max;
  int nonfinite;
  double traj_base[3000][3];
  double traj_joint[3000][GAIT_NJ];
};

/* gains by motor class: stiffness at the ankles above m g h / 2 per foot so the PD can hold a
 * 48 kg, 1 m tall body; torques clamped to the motors' limits (gear x ctrlrange) */
static void pd_gains(const mjModel *m, int i, double *kp, double *kd) {
  double tmax = m->actuator_gear[6 * i] * m->actuator_ctrlrange[2 * i + 1];
  if (i >= 12) { *kp = 100; *kd = 5; }                /* arms */
  else if (tmax > 150) { *kp = 1500; *kd = 75; }      /* hip pitch, knee */
  else if (tmax > 60) { *kp = 800; *kd = 40; }        /* hip roll, yaw */
  else { *kp = 500; *kd = 10; }                       /* toes */
}

/* 1 kHz PD towards the stand keyframe; with `sway`, shoulder pitch swings +-0.6 rad and both hip rolls
 * +-0.06 rad at 1 Hz (weight shift); `drop` starts 2 cm above the floor (impact). */
static void pd_run(const mjModel *m0, double dt, double seconds, int sway, double drop, struct pd_run *r) {
  mjModel *m = mj_copyModel(NULL, m0);
  m->opt.timestep = dt;
  mjData *d = mj_makeData(m);
  int key = mj_name2id(m, mjOBJ_KEY, "stand");
  mj_resetDataKeyframe(m, d, key);
  d->qpos[2] += drop;
  mj_forward(m, d);
  const double *q0 = m->key_qpos + key * m->nq;
  int sub = (int)lround(0.001 / dt);
  int eq[2] = {mj_name2id(m, mjOBJ_EQUALITY, "left-achilles-coupling"), mj_name2id(m, mjOBJ_EQUALITY, "right-achilles-coupling")};
  memset(r, 0, sizeof *r);
  r->hmin = 1e9; r->hmax = -1e9;
  int ticks = (int)lround(seconds * 1000);
  for (int k = 0; k < ticks; k++) {
    double s = sway ? sin(2 * 3.14159265358979323846 * 1.0 * k * 0.001) : 0;
    for (int i = 0; i < m->nu; i++) {
      int j = m->actuator_trnid[2 * i], qa = m->jnt_qposadr[j], va = m->jnt_dofadr[j];
      double kp, kd, gear = m->actuator_gear[6 * i], tmax = gear * m->actuator_ctrlrange[2 * i + 1];
      pd_gains(m, i, &kp, &kd);
      double target = q0[qa];
      if (i == GAIT_M_L_SHOULDER_PITCH || i == GAIT_M_R_SHOULDER_PITCH) target += 0.6 * s;
      if (i == GAIT_M_L_HIP_ROLL || i == GAIT_M_R_HIP_ROLL) target += 0.06 * s;
      double tau = kp * (target - d->qpos[qa]) - kd * d->qvel[va];
      tau = tau > tmax ? tmax : (tau < -tmax ? -tmax : tau);
      d->ctrl[i] = tau / gear;
    }
    for (int n = 0; n < sub; n++) {
      mj_step(m, d);
      for (int c = 0; c < d->ncon; c++) if (-d->contact[c].dist > r->pen_max) r->pen_max = -d->contact[c].dist;
      for (int s2 = 0; s2 < 2; s2++) {
        int knee = GAIT_QPOS_J(s2 ? GAIT_J_R_KNEE : GAIT_J_L_KNEE), tars = GAIT_QPOS_J(s2 ? GAIT_J_R_TARSUS : GAIT_J_L_TARSUS);
        double v = fabs(d->qpos[tars] - poly(m->eq_data + mjNEQDATA * eq[s2], d->qpos[knee]));
        if (v > r->coupling_max) r->coupling_max = v;
        double sh = fabs(d->qpos[GAIT_QPOS_J(s2 ? GAIT_J_R_SHIN : GAIT_J_L_SHIN)]);
        if (sh > r->shin_max) r->shin_max = sh;
      }
    }
    for (int i = 0; i < m->nq; i++) if (!isfinite(d->qpos[i])) r->nonfinite = 1;
    for (int i = 0; i < m->nv; i++) if (!isfinite(d->qvel[i])) r->nonfinite = 1;
    if (r->nonfinite) break;
    double h = d->qpos[2];
    if (h < r->hmin) r->hmin = h;
    if (h > r->hmax) r->hmax = h;
    /* torso tilt: angle of the base z axis from vertical */
    double tilt = acos(fmin(1.0, d->xmat[9 * 1 + 8]));
    if (tilt > r->tilt_max) r->tilt_max = tilt;
    if (k < 3000) {
      memcpy(r->traj_base[k], d->qpos, 3 * sizeof(double));
      memcpy(r->traj_joint[k], d->qpos + 7, GAIT_NJ * sizeof(double));
    }
  }
  mj_deleteData(d);
  mj_deleteModel(m);
}

static void compare(const struct pd_run *a, const struct pd_run *b, int n, double *dbase, double *djoint) {
  *dbase = *djoint = 0;
  for (int k = 0; k < n; k++) {
    double e = 0;
    for (int c = 0; c < 3; c++) e += (a->traj_base[k][c] - b->traj_base[k][c]) * (a->traj_base[k][c] - b->traj_base[k][c]);
    if (sqrt(e) > *dbase) *dbase = sqrt(e);
    for (int j = 0; j < GAIT_NJ; j++) {
      double dj = fabs(a->traj_joint[k][j] - b->traj_joint[k][j]);
      if (dj > *djoint) *djoint = dj;
    }
  }
}

static struct pd_run runs[3]; /* large trajectories: keep them off the stack */

static void test_stand_pd(const mjModel *m) {
  struct pd_run *r = &runs[0];
  pd_run(m, m->opt.timestep, 5.0, 0, 0.0, r);
  int key = mj_name2id(m, mjOBJ_KEY, "stand");
  double h0 = m->key_qpos[key * m->nq + 2];
  printf("model: PD stand 5 s at dt %.4g: base height %.4f..%.4f m (start %.4f), torso tilt max %.4f rad, "
         "coupling violation max %.2e rad, shin max %.2e rad, penetration max %.2e m\n",
         m->opt.timestep, r->hmin, r->hmax, h0, r->tilt_max, r->coupling_max, r->shin_max, r->pen_max);
  CHECK(!r->nonfinite, "NaN/inf in the PD stand");
  CHECK(r->hmin >= h0 - 0.03 && r->hmax <= h0 + 0.03, "base height left %.3f +- 0.03 m: %.4f..%.4f", h0, r->hmin, r->hmax);
  CHECK(r->tilt_max < 0.1, "torso tilted %.3f rad", r->tilt_max);
}

/* The timestep: the same 1 kHz PD trajectory (arm swing and hip sway; then a 2 cm drop onto the floor)
 * at the model's dt and at dt/4 must agree within 1 mm of base position and 5 mrad of every joint,
 * with the coupling held within 1 mrad, the shin within 1 mrad and the soles sinking less than 2 mm
 * (5 mm at the drop's impact).
 * 2 dt is run too and only reported (it is not a candidate: the controller ticks at 1 ms). */
static void test_timestep(const mjModel *m) {
  double dt = m->opt.timestep;
  CHECK(fabs(0.001 / dt - lround(0.001 / dt)) < 1e-9, "timestep %.4g does not divide the 1 ms controller tick", dt);
  for (int drop = 0; drop < 2; drop++) {
    const char *what = drop ? "2 cm drop + PD" : "PD + arm swing + hip sway";
    pd_run(m, dt, 3.0, 1, drop ? 0.02 : 0.0, &runs[0]);
    pd_run(m, dt / 4, 3.0, 1, drop ? 0.02 : 0.0, &runs[1]);
    double db, dj;
    compare(&runs[0], &runs[1], 3000, &db, &dj);
    printf("model: %s, 3 s: dt %.4g vs dt/4: max base position difference %.2e m, max joint difference %.2e rad; "
           "at dt: coupling max %.2e rad, shin max %.2e rad, penetration max %.2e m, base %.4f..%.4f m\n",
           what, dt, db, dj, runs[0].coupling_max, runs[0].shin_max, runs[0].pen_max, runs[0].hmin, runs[0].hmax);
    CHECK(!runs[0].nonfinite && !runs[1].nonfinite, "NaN in the timestep comparison");
    CHECK(db < 1e-3, "%s: base trajectory at dt differs by %.3g m from dt/4", what, db);
    CHECK(dj < 5e-3, "%s: joint trajectory at dt differs by %.3g rad from dt/4", what, dj);
    CHECK(runs[0].coupling_max < 1e-3, "coupling violated by %.3g rad", runs[0].coupling_max);
    CHECK(runs[0].shin_max < 1e-3, "shin moved %.3g rad", runs[0].shin_max);
    /* quasi-static: under 2 mm; the impact of a 2 cm drop: under 5 mm (both far below a step height) */
    CHECK(runs[0].pen_max < (drop ? 5e-3 : 2e-3), "%s: soles sink %.3g m into the floor", what, runs[0].pen_max);
    pd_run(m, 2 * dt, 3.0, 1, drop ? 0.02 : 0.0, &runs[2]);
    if (runs[2].nonfinite) {
      printf("model: %s at 2 dt = %.4g: diverged (NaN)\n", what, 2 * dt);
    } else {
      compare(&runs[2], &runs[1], 3000, &db, &dj);
      printf("model: %s at 2 dt = %.4g vs dt/4: max base position difference %.2e m, joint %.2e rad\n", what, 2 * dt, db, dj);
    }
  }
}

int main(void) {
  /* the same default as libgait (gait_default_model_path): $GAIT_MODEL, else the build's models/digit.xml */
  const char *path = getenv("GAIT_MODEL");
  if (!path || !*path) path = GAIT_DEFAULT_MODEL;
  char err[1000] = "";
  mjModel *m = mj_loadXML(path, NULL, err, sizeof err);
  CHECK(m != NULL, "cannot load %s: %s", path, err);
  if (!m) return test_report("test_model");
  CHECK(mj_version() == 222, "MuJoCo %d, expected 2.2.2", mj_version());
  mjData *d = mj_makeData(m);
  test_shape(m);
  test_motors(m);
  test_mass(m);
  test_keyframe(m, d);
  test_coupling_geometry(m, d);
  test_contact_filter(m);
  test_stand_pd(m);
  test_timestep(m);
  mj_deleteData(d);
  mj_deleteModel(m);
  return test_report("test_model");
}
