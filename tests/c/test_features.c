/* Encoder features: base pose in the stance-foot frame. */
#include <math.h>
#include <string.h>
#include "gait/features.h"
#include "gait/status.h"
#include "testlib.h"

#define PI_ 3.14159265358979323846

static void qmul(const double a[4], const double b[4], double r[4]) {
  r[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
  r[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
  r[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
  r[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* a walking-like state: base yawed by 0.7 rad, pitched and rolled a little, moving */
static void sample_state(double qpos[GAIT_NQ], double qvel[GAIT_NV], double foot[3], double *foot_yaw) {
  const double yaw = 0.7, pitch = 0.05, roll = -0.03;
  const double qz[4] = {cos(yaw / 2), 0, 0, sin(yaw / 2)}, qy[4] = {cos(pitch / 2), 0, sin(pitch / 2), 0},
               qx[4] = {cos(roll / 2), sin(roll / 2), 0, 0};
  double t[4];
  qmul(qz, qy, t);
  qmul(t, qx, qpos + 3);
  qpos[0] = 3.2; qpos[1] = -1.4; qpos[2] = 1.01;
  for (int j = 0; j < GAIT_NJ; j++) qpos[7 + j] = 0.1 * sin(1.0 + j);
  for (int i = 0; i < GAIT_NV; i++) qvel[i] = 0.3 * cos(0.5 + i);
  foot[0] = 3.1; foot[1] = -1.25; foot[2] = 0.02;
  *foot_yaw = 0.62;
}

static void test_invariance(void) {
  double qpos[GAIT_NQ], qvel[GAIT_NV], foot[3], fyaw, x0[GAIT_NX];
  sample_state(qpos, qvel, foot, &fyaw);
  CHECK(gait_features(qpos, qvel, foot, fyaw, x0) == GAIT_OK, "features");
  const double alphas[] = {0.4, -2.0, 3.0, PI_};
  for (int k = 0; k < 4; k++) {
    const double al = alphas[k], c = cos(al), s = sin(al), t[3] = {-7.5, 12.25, 0.3};
    const double qa[4] = {cos(al / 2), 0, 0, sin(al / 2)};
    double p2[GAIT_NQ], v2[GAIT_NV], f2[3], x1[GAIT_NX];
    memcpy(p2, qpos, sizeof p2);
    memcpy(v2, qvel, sizeof v2);
    /* move the whole world: rotate about z by al, then translate by t */
    p2[0] = c * qpos[0] - s * qpos[1] + t[0];
    p2[1] = s * qpos[0] + c * qpos[1] + t[1];
    p2[2] = qpos[2] + t[2];
    qmul(qa, qpos + 3, p2 + 3);
    v2[0] = c * qvel[0] - s * qvel[1];
    v2[1] = s * qvel[0] + c * qvel[1];
    f2[0] = c * foot[0] - s * foot[1] + t[0];
    f2[1] = s * foot[0] + c * foot[1] + t[1];
    f2[2] = foot[2] + t[2];
    double fy2 = fyaw + al;
    if (k == 3) fy2 -= 2 * PI_; /* the same heading written another way */
    CHECK(gait_features(p2, v2, f2, fy2, x1) == GAIT_OK, "features moved");
    double worst = 0;
    for (int i = 0; i < GAIT_NX; i++) worst = fmax(worst, fabs(x1[i] - x0[i]));
    CHECK(worst < 1e-12, "not invariant under yaw %g + translation: worst difference %g", al, worst);
  }
  /* and it is not invariant under moving the robot alone (the test can fail) */
  double p3[GAIT_NQ], x3[GAIT_NX];
  memcpy(p3, qpos, sizeof p3);
  p3[0] += 0.1;
  gait_features(p3, qvel, foot, fyaw, x3);
  CHECK(fabs(x3[0] - x0[0]) > 0.05, "moving the base did not change the features");
}

static void test_values(void) {
  double qpos[GAIT_NQ] = {0}, qvel[GAIT_NV] = {0}, x[GAIT_NX];
  const double yaw = PI_ / 2, foot[3] = {1, 2, 0.05};
  /* base 0.3 m ahead of the foot along the foot's heading (world +y), yawed like the foot */
  qpos[0] = 1; qpos[1] = 2.3; qpos[2] = 1.05;
  qpos[3] = cos(yaw / 2); qpos[6] = sin(yaw / 2);
  qvel[0] = 0; qvel[1] = 0.8; qvel[2] = -0.1; /* walking forward along the heading */
  qvel[3] = 0.2; qvel[4] = -0.3; qvel[5] = 0.4;
  qpos[7 + 5] = 0.25; qvel[6 + 7] = -1.5;
  CHECK(gait_features(qpos, qvel, foot, yaw, x) == GAIT_OK, "features");
  CHECK_NEAR(x[0], 0.3, 1e-12);
  CHECK_NEAR(x[1], 0, 1e-12);
  CHECK_NEAR(x[2], 1.0, 1e-12);
  CHECK_NEAR(x[3], 1, 1e-12);
  CHECK_NEAR(x[4], 0, 1e-12);
  CHECK_NEAR(x[5], 0, 1e-12);
  CHECK_NEAR(x[6], 0, 1e-12);
  CHECK_NEAR(x[7 + 5], 0.25, 0);
  CHECK_NEAR(x[31], 0.8, 1e-12);
  CHECK_NEAR(x[32], 0, 1e-12);
  CHECK_NEAR(x[33], -0.1, 0);
  CHECK_NEAR(x[34], 0.2, 0);
  CHECK_NEAR(x[35], -0.3, 0);
  CHECK_NEAR(x[36], 0.4, 0);
  CHECK_NEAR(x[37 + 7], -1.5, 0);
  /* a quaternion with the other sign and not unit length gives the same features */
  double x2[GAIT_NX];
  for (int i = 3; i < 7; i++) qpos[i] *= -2.0;
  CHECK(gait_features(qpos, qvel, foot, yaw, x2) == GAIT_OK, "features of -2q");
  for (int i = 0; i < GAIT_NX; i++) CHECK_NEAR(x2[i], x[i], 1e-12);
  /* base yawed 0.3 rad more than the foot: relative quaternion is that yaw */
  qpos[3] = cos((yaw + 0.3) / 2); qpos[4] = 0; qpos[5] = 0; qpos[6] = sin((yaw + 0.3) / 2);
  gait_features(qpos, qvel, foot, yaw, x);
  CHECK_NEAR(x[3], cos(0.15), 1e-12);
  CHECK_NEAR(x[6], sin(0.15), 1e-12);
}

/* the robot's mirror image in the world's xz plane: the base and foot across y = 0, the limbs traded */
static void mirror_world(const double qpos[GAIT_NQ], const double qvel[GAIT_NV], const double foot[3], double fyaw,
                         double mq[GAIT_NQ], double mv[GAIT_NV], double mfoot[3], double *mfyaw) {
  mq[0] = qpos[0]; mq[1] = -qpos[1]; mq[2] = qpos[2];
  mq[3] = qpos[3]; mq[4] = -qpos[4]; mq[5] = qpos[5]; mq[6] = -qpos[6];
  mv[0] = qvel[0]; mv[1] = -qvel[1]; mv[2] = qvel[2];
  mv[3] = -qvel[3]; mv[4] = qvel[4]; mv[5] = -qvel[5];
  for (int j = 0; j < GAIT_NJ; j++) {
    const int twin = (j + GAIT_NJ / 2) % GAIT_NJ;
    mq[7 + j] = -qpos[7 + twin];
    mv[6 + j] = -qvel[6 + twin];
  }
  mfoot[0] = foot[0]; mfoot[1] = -foot[1]; mfoot[2] = foot[2];
  *mfyaw = -fyaw;
}

static void test_mirror(void) {
  double qpos[GAIT_NQ], qvel[GAIT_NV], foot[3], fyaw, x[GAIT_NX], xm[GAIT_NX], xmm[GAIT_NX];
  sample_state(qpos, qvel, foot, &fyaw);
  CHECK(gait_features(qpos, qvel, foot, fyaw, x) == GAIT_OK, "features");
  CHECK(gait_features_mirror(x, xm) == GAIT_OK, "mirror");
  /* the features of the mirror-image robot are the mirrored features */
  double mq[GAIT_NQ], mv[GAIT_NV], mfoot[3], mfyaw, xw[GAIT_NX];
  mirror_world(qpos, qvel, foot, fyaw, mq, mv, mfoot, &mfyaw);
  CHECK(gait_features(mq, mv, mfoot, mfyaw, xw) == GAIT_OK, "features of the mirror image");
  for (int i = 0; i < GAIT_NX; i++) CHECK(fabs(xw[i] - xm[i]) < 1e-12, "x[%d]: %g, mirrored %g", i, xw[i], xm[i]);
  /* values: y and the hip roll trade sides with a sign; pitch and x stay */
  CHECK(xm[1] == -x[1] && xm[0] == x[0] && xm[5] == x[5] && xm[4] == -x[4], "base pose");
  CHECK(xm[7 + GAIT_J_R_HIP_ROLL] == -x[7 + GAIT_J_L_HIP_ROLL] && xm[7 + GAIT_J_L_ELBOW] == -x[7 + GAIT_J_R_ELBOW],
        "joints trade sides");
  CHECK(xm[37 + GAIT_J_L_KNEE] == -x[37 + GAIT_J_R_KNEE], "joint rates trade sides");
  /* an involution, and in place */
  CHECK(gait_features_mirror(xm, xmm) == GAIT_OK, "mirror twice");
  for (int i = 0; i < GAIT_NX; i++) CHECK(xmm[i] == x[i], "x[%d] not restored", i);
  CHECK(gait_features_mirror(xm, xm) == GAIT_OK, "in place");
  for (int i = 0; i < GAIT_NX; i++) CHECK(xm[i] == x[i], "in place: x[%d]", i);
  CHECK(gait_features_mirror(NULL, xm) == GAIT_E_INVAL && gait_features_mirror(x, NULL) == GAIT_E_INVAL, "NULL");
  alloc_count_begin();
  int rc = gait_features_mirror(x, xm);
  long n = alloc_count_end();
  CHECK(rc == GAIT_OK && n == 0, "rc %d, %ld allocations", rc, n);
}

static void test_yaw_helpers(void) {
  const double yaw = -2.5, q[4] = {cos(yaw / 2), 0, 0, sin(yaw / 2)};
  double y1 = 0, y2 = 0;
  CHECK(gait_yaw_from_quat(q, &y1) == GAIT_OK, "yaw of quat");
  CHECK_NEAR(y1, yaw, 1e-12);
  const double R[9] = {cos(yaw), -sin(yaw), 0, sin(yaw), cos(yaw), 0, 0, 0, 1};
  CHECK(gait_yaw_from_xmat(R, &y2) == GAIT_OK, "yaw of xmat");
  CHECK_NEAR(y2, yaw, 1e-12);
  const double Rv[9] = {0, 0, 1, 0, 1, 0, -1, 0, 0}; /* x axis straight down */
  CHECK(gait_yaw_from_xmat(Rv, &y2) == GAIT_E_INVAL, "vertical x axis");
  const double qn[4] = {NAN, 0, 0, 1};
  CHECK(gait_yaw_from_quat(qn, &y1) == GAIT_E_NONFINITE, "NaN quaternion");
}

static void test_bad_input(void) {
  double qpos[GAIT_NQ], qvel[GAIT_NV], foot[3], fyaw, x[GAIT_NX];
  sample_state(qpos, qvel, foot, &fyaw);
  for (int i = 0; i < GAIT_NX; i++) x[i] = 42;
  qvel[17] = NAN;
  CHECK(gait_features(qpos, qvel, foot, fyaw, x) == GAIT_E_NONFINITE, "NaN velocity");
  qvel[17] = 0;
  qpos[30] = INFINITY;
  CHECK(gait_features(qpos, qvel, foot, fyaw, x) == GAIT_E_NONFINITE, "inf joint");
  qpos[30] = 0;
  CHECK(gait_features(qpos, qvel, foot, NAN, x) == GAIT_E_NONFINITE, "NaN yaw");
  foot[1] = NAN;
  CHECK(gait_features(qpos, qvel, foot, fyaw, x) == GAIT_E_NONFINITE, "NaN foot");
  foot[1] = 0;
  double q0[4];
  memcpy(q0, qpos + 3, sizeof q0);
  qpos[3] = qpos[4] = qpos[5] = qpos[6] = 0;
  CHECK(gait_features(qpos, qvel, foot, fyaw, x) == GAIT_E_INVAL, "zero quaternion");
  for (int i = 0; i < GAIT_NX; i++) CHECK(x[i] == 42, "x written on error");
  memcpy(qpos + 3, q0, sizeof q0);
  CHECK(gait_features(NULL, qvel, foot, fyaw, x) == GAIT_E_INVAL, "NULL");
  alloc_count_begin();
  int rc = gait_features(qpos, qvel, foot, fyaw, x);
  long n = alloc_count_end();
  CHECK(rc == GAIT_OK && n == 0, "rc %d, %ld allocations", rc, n);
}

int main(void) {
  test_invariance();
  test_values();
  test_mirror();
  test_yaw_helpers();
  test_bad_input();
  return test_report("test_features");
}
