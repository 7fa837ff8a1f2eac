/* The encoder's input x (61 values) from the robot state and the stance foot. C99, no allocation.
 *
 * The paper expresses the base position and orientation in the stance-foot frame so that the
 * encoder's inputs stay bounded while the robot walks away from the origin. libgait's definition,
 * with psi the stance foot's yaw (heading about world z), R_psi the rotation by psi about z and
 * q_psi = (cos psi/2, 0, 0, sin psi/2) its quaternion:
 *
 *   x[0..2]    base position in the foot frame:   R_psi^T (p_base - p_foot)
 *   x[3..6]    base orientation (w, x, y, z, MuJoCo's order): q_psi^{-1} (x) q_base, normalised
 *              to unit length and to w >= 0 (q and -q are the same rotation; the sign is fixed so
 *              the encoder never sees two codes for one pose)
 *   x[7..30]   the 24 joint positions, unchanged (qpos[7..30])
 *   x[31..33]  base linear velocity in the foot's heading frame: R_psi^T v_world (qvel[0..2] is
 *              world-frame in MuJoCo)
 *   x[34..36]  base angular velocity, unchanged (qvel[3..5], already in the base frame)
 *   x[37..60]  the 24 joint velocities, unchanged (qvel[6..29])
 *
 * Only the foot's yaw enters (not its pitch or roll), so a foot rocking on its edge does not swing
 * the whole frame. The result is invariant under any world yaw rotation plus translation applied
 * to robot and foot together. */
#ifndef GAIT_FEATURES_H
#define GAIT_FEATURES_H
#include "gait/api.h"
#include "gait/layout.h"
#ifdef __cplusplus
extern "C" {
#endif

/* GAIT_E_NONFINITE for a NaN/inf anywhere in the inputs, GAIT_E_INVAL for NULL or a base
 * quaternion of (near) zero length; x is untouched on error. */
GAIT_API int gait_features(const double qpos[GAIT_NQ], const double qvel[GAIT_NV], const double foot_pos[3],
                  double foot_yaw, double x[GAIT_NX]);

/* xm = the features of the robot's mirror image in the xz plane of the foot frame (x and xm may be the
 * same array): y, the quaternion's x and z parts and the angular rates about x and z change sign, and
 * the left and right joints trade places, each negated. The last holds because models/digit.xml
 * defines the right limb as the mirror image of the left, with mirrored joint axes: in symmetric
 * walking every right joint's angle is minus its left twin's at the same phase of the other stance
 * (measured on ALIP's gait: tests/c/test_features.c). Mirroring twice gives x back. GAIT_E_INVAL for
 * NULL. */
GAIT_API int gait_features_mirror(const double x[GAIT_NX], double xm[GAIT_NX]);

/* Yaw (rad, in (-pi, pi]) of a rotation given as MuJoCo's row-major 3x3 matrix (xmat), i.e. the
 * heading of the body's x axis projected on the ground: atan2(R[3], R[0]). */
GAIT_API int gait_yaw_from_xmat(const double R[9], double *yaw);
/* Yaw of a unit quaternion (w, x, y, z), same definition. */
GAIT_API int gait_yaw_from_quat(const double q[4], double *yaw);

#ifdef __cplusplus
}
#endif
#endif
