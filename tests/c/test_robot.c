/* Robot model terms (robot.cpp) against MuJoCo's full pipeline and finite differences. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <mujoco/mujoco.h>
#include "gait/gait.h"
#include "robot.h"
#include "testlib.h"

static double urand(unsigned *s) { *s = *s * 1103515245u + 12345u; return ((*s >> 8) & 0xffff) / 65535.0 * 2 - 1; }

static gait_robot_terms T0, T1;

int main(void) {
  char err[512] = "";
  mjModel *m = mj_loadXML(gait_default_model_path(), NULL, err, sizeof err);
  CHECK(m != NULL, "load: %s", err);
  if (!m) return test_report("test_robot");
  gait_robot *r = NULL;
  int rc = gait_robot_make(m, &r, err, sizeof err);
  CHECK(rc == GAIT_OK, "gait_robot_make: %s", err);
  if (rc) return test_report("test_robot");
  CHECK(gait_robot_neq(r) == 4, "passive-joint equalities: %d", gait_robot_neq(r));
  mjData *d = mj_makeData(m);
  int key = mj_name2id(m, mjOBJ_KEY, "stand");
  unsigned seed = 7;
  double qpos[GAIT_NQ], qvel[GAIT_NV];
  for (int trial = 0; trial < 3; trial++) {
    memcpy(qpos, m->key_qpos + key * m->nq, sizeof qpos);
    for (int i = 7; i < GAIT_NQ; i++) qpos[i] += 0.1 * urand(&seed);
    double w[3] = {0.1 * urand(&seed), 0.1 * urand(&seed), 0.3 * urand(&seed)};
    double dq[4];
    mju_axisAngle2Quat(dq, w, mju_normalize3(w));
    double qb[4];
    mju_mulQuat(qb, qpos + 3, dq);
    memcpy(qpos + 3, qb, sizeof qb);
    for (int i = 0; i < GAIT_NV; i++) qvel[i] = (i < 6 ? 0.5 : 1.5) * urand(&seed);
    alloc_count_begin();
    rc = gait_robot_update(r, qpos, qvel, &T0);
    long allocs = alloc_count_end();
    CHECK(rc == GAIT_OK && allocs == 0, "update rc %d, %ld allocations", rc, allocs);

    /* reference: MuJoCo's full forward pass */
    memcpy(d->qpos, qpos, sizeof qpos);
    memcpy(d->qvel, qvel, sizeof qvel);
    mj_forward(m, d);
    double M[GAIT_NV * GAIT_NV], e = 0;
    mj_fullM(m, M, d->qM);
    for (int i = 0; i < GAIT_NV * GAIT_NV; i++) e = fmax(e, fabs(M[i] - T0.M[i]));
    CHECK(e < 1e-10, "mass matrix differs by %g", e);
    e = 0;
    for (int i = 0; i < GAIT_NV; i++) e = fmax(e, fabs(d->qfrc_bias[i] - d->qfrc_passive[i] - T0.h[i]));
    CHECK(e < 1e-9, "bias differs by %g", e);
    static double jp[3 * GAIT_NV], jr[3 * GAIT_NV];
    int fs = mj_name2id(m, mjOBJ_SITE, "right-foot");
    mj_jacSite(m, d, jp, jr, fs);
    e = 0;
    for (int i = 0; i < 3 * GAIT_NV; i++) e = fmax(e, fmax(fabs(jp[i] - T0.foot_J[1][i]), fabs(jr[i] - T0.foot_J[1][3 * GAIT_NV + i])));
    CHECK(e < 1e-12, "foot Jacobian differs by %g", e);

    /* drift: d/dt (J qvel) along qvel with qacc = 0, by central differences */
    const double h = 1e-6;
    double qa[GAIT_NQ], qm[GAIT_NQ], va[2][6], vm[2][6];
    memcpy(qa, qpos, sizeof qa);
    memcpy(qm, qpos, sizeof qm);
    mj_integratePos(m, qa, qvel, h);
    mj_integratePos(m, qm, qvel, -h);
    gait_robot_update(r, qa, qvel, &T1);
    memcpy(va, T1.foot_vel, sizeof va);
    gait_robot_update(r, qm, qvel, &T1);
    memcpy(vm, T1.foot_vel, sizeof vm);
    e = 0;
    for (int s = 0; s < 2; s++)
      for (int k = 0; k < 6; k++) e = fmax(e, fabs((va[s][k] - vm[s][k]) / (2 * h) - T0.foot_dJdq[s][k]));
    CHECK(e < 1e-4, "foot drift dJ qdot differs from finite differences by %g", e);
    /* passive-joint drift the same way */
    gait_robot_update(r, qa, qvel, &T1);
    double rda[4];
    memcpy(rda, T1.eq_rd, sizeof rda);
    gait_robot_update(r, qm, qvel, &T1);
    e = 0;
    for (int i = 0; i < 4; i++) e = fmax(e, fabs((rda[i] - T1.eq_rd[i]) / (2 * h) - T0.eq_drift[i]));
    CHECK(e < 1e-4, "equality drift differs by %g", e);

    /* centroidal angular momentum: sum over bodies of I w + m (x - c) x v */
    double L[3] = {0, 0, 0}, P[3] = {0, 0, 0}, mass = 0;
    for (int b = 1; b < m->nbody; b++) {
      double v6[6], Iw[3], wl[3], rr[3], c[3];
      mj_objectVelocity(m, d, mjOBJ_BODY, b, v6, 0);
      const double *R = d->ximat + 9 * b;
      mju_rotVecMatT(wl, v6, R);
      for (int k = 0; k < 3; k++) wl[k] *= m->body_inertia[3 * b + k];
      mju_rotVecMat(Iw, wl, R);
      for (int k = 0; k < 3; k++) rr[k] = d->xipos[3 * b + k] - T0.com[k];
      mju_cross(c, rr, v6 + 3);
      for (int k = 0; k < 3; k++) { L[k] += Iw[k] + m->body_mass[b] * c[k]; P[k] += m->body_mass[b] * v6[3 + k]; }
      mass += m->body_mass[b];
    }
    for (int k = 0; k < 3; k++) {
      CHECK_NEAR(T0.L_com[k], L[k], 1e-9);
      CHECK_NEAR(T0.mass * T0.com_vel[k], P[k], 1e-9);
    }
    CHECK_NEAR(T0.mass, mass, 1e-9);
    /* about the stance point: L_p = L_c + (c - p) x m v */
    double p[3] = {0.1, -0.2, 0.0}, Lp[3];
    gait_robot_L_about(&T0, p, Lp);
    double Lref[3] = {0, 0, 0};
    for (int b = 1; b < m->nbody; b++) {
      double v6[6], Iw[3], wl[3], rr[3], c[3];
      mj_objectVelocity(m, d, mjOBJ_BODY, b, v6, 0);
      const double *R = d->ximat + 9 * b;
      mju_rotVecMatT(wl, v6, R);
      for (int k = 0; k < 3; k++) wl[k] *= m->body_inertia[3 * b + k];
      mju_rotVecMat(Iw, wl, R);
      for (int k = 0; k < 3; k++) rr[k] = d->xipos[3 * b + k] - p[k];
      mju_cross(c, rr, v6 + 3);
      for (int k = 0; k < 3; k++) Lref[k] += Iw[k] + m->body_mass[b] * c[k];
    }
    for (int k = 0; k < 3; k++) CHECK_NEAR(Lp[k], Lref[k], 1e-9);
  }
  /* the standing keyframe satisfies the passive-joint constraints and has the soles flat */
  memcpy(qpos, m->key_qpos + key * m->nq, sizeof qpos);
  memset(qvel, 0, sizeof qvel);
  gait_robot_update(r, qpos, qvel, &T0);
  for (int i = 0; i < T0.neq; i++) CHECK(fabs(T0.eq_r[i]) < 1e-3, "stand keyframe violates equality %d by %g", i, T0.eq_r[i]);
  for (int s = 0; s < 2; s++) CHECK(T0.foot_R[s][8] > 0.999, "sole %d not flat at the keyframe (z.z = %g)", s, T0.foot_R[s][8]);
  mj_deleteData(d);
  gait_robot_free(r);
  mj_deleteModel(m);
  return test_report("test_robot");
}
