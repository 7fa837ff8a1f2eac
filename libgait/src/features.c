/* Encoder features (gait/features.h): base pose in the stance-foot frame. */
#include <math.h>
#include <stddef.h>
#include "gait/features.h"
#include "gait/status.h"

static int all_finite(const double *v, int n) {
  for (int i = 0; i < n; i++)
    if (!isfinite(v[i])) return 0;
  return 1;
}

int gait_features(const double qpos[GAIT_NQ], const double qvel[GAIT_NV], const double foot_pos[3],
                  double foot_yaw, double x[GAIT_NX]) {
  if (!qpos || !qvel || !foot_pos || !x) return GAIT_E_INVAL;
  if (!all_finite(qpos, GAIT_NQ) || !all_finite(qvel, GAIT_NV) || !all_finite(foot_pos, 3) || !isfinite(foot_yaw))
    return GAIT_E_NONFINITE;
  const double *q = qpos + 3;
  const double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(qn > 1e-9)) return GAIT_E_INVAL;
  const double c = cos(foot_yaw), s = sin(foot_yaw);
  /* position: R^T d, with R^T = [c s; -s c] in the ground plane */
  const double dx = qpos[0] - foot_pos[0], dy = qpos[1] - foot_pos[1];
  x[0] = c * dx + s * dy;
  x[1] = -s * dx + c * dy;
  x[2] = qpos[2] - foot_pos[2];
  /* orientation: (w1, 0, 0, z1) (x) q with w1 = cos(psi/2), z1 = -sin(psi/2) */
  const double w1 = cos(0.5 * foot_yaw), z1 = -sin(0.5 * foot_yaw);
  double r[4] = {w1 * q[0] - z1 * q[3], w1 * q[1] - z1 * q[2], w1 * q[2] + z1 * q[1], w1 * q[3] + z1 * q[0]};
  const double sg = (r[0] < 0 ? -1.0 : 1.0) / qn;
  for (int i = 0; i < 4; i++) x[3 + i] = sg * r[i];
  for (int j = 0; j < GAIT_NJ; j++) x[7 + j] = qpos[7 + j];
  /* velocities: linear into the heading frame, angular and joints as they are */
  x[31] = c * qvel[0] + s * qvel[1];
  x[32] = -s * qvel[0] + c * qvel[1];
  x[33] = qvel[2];
  for (int i = 3; i < GAIT_NV; i++) x[31 + i] = qvel[i];
  return GAIT_OK;
}

int gait_features_mirror(const double x[GAIT_NX], double xm[GAIT_NX]) {
  if (!x || !xm) return GAIT_E_INVAL;
  double t[GAIT_NX];
  /* base position, quaternion (w, x, y, z), linear and angular velocity */
  static const double base_q[7] = {1, -1, 1, 1, -1, 1, -1}, base_v[6] = {1, -1, 1, -1, 1, -1};
  for (int i = 0; i < 7; i++) t[i] = base_q[i] * x[i];
  for (int i = 0; i < 6; i++) t[31 + i] = base_v[i] * x[31 + i];
  /* joints: the tree is left leg, left arm (12), then the right ones in the same order */
  const int half = GAIT_NJ / 2;
  for (int j = 0; j < GAIT_NJ; j++) {
    const int twin = j < half ? j + half : j - half;
    t[7 + j] = -x[7 + twin];
    t[37 + j] = -x[37 + twin];
  }
  for (int i = 0; i < GAIT_NX; i++) xm[i] = t[i];
  return GAIT_OK;
}

int gait_yaw_from_xmat(const double R[9], double *yaw) {
  if (!R || !yaw) return GAIT_E_INVAL;
  if (!all_finite(R, 9)) return GAIT_E_NONFINITE;
  if (R[0] == 0 && R[3] == 0) return GAIT_E_INVAL; /* x axis vertical: no heading */
  *yaw = atan2(R[3], R[0]);
  return GAIT_OK;
}

int gait_yaw_from_quat(const double q[4], double *yaw) {
  if (!q || !yaw) return GAIT_E_INVAL;
  if (!all_finite(q, 4)) return GAIT_E_NONFINITE;
  const double w = q[0], a = q[1], b = q[2], d = q[3];
  /* first column of the rotation matrix: R[0] = 1 - 2(b^2 + d^2), R[3] = 2(ab + wd) */
  const double r0 = w * w + a * a - b * b - d * d, r3 = 2 * (a * b + w * d);
  if (r0 == 0 && r3 == 0) return GAIT_E_INVAL;
  *yaw = atan2(r3, r0);
  return GAIT_OK;
}
