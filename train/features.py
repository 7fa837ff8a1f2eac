"""The encoder input: the state x = (qpos, qvel) with the base pose in the stance-foot frame.

With the stance sole's world pose (p_s, R_s) (site left-foot / right-foot, z up; R_s's columns are
the site axes):
  base position      R_s^T (p_base - p_s)
  base quaternion    q_s^* (x) q_base  (w, x, y, z; sign chosen with w >= 0, so it is continuous)
  base lin. velocity R_s^T v_base      (qvel[0:3] is world-frame in MuJoCo)
  base ang. velocity unchanged         (qvel[3:6] is already in the base frame)
  joints, joint rates unchanged.
So x does not grow with the distance walked or depend on the heading, and stays bounded.
Vectorised over rows (numpy); `names()` gives the 61 column names.
"""
import numpy as np

JOINTS = ["l_hip_roll", "l_hip_yaw", "l_hip_pitch", "l_knee", "l_shin", "l_tarsus", "l_toe_pitch", "l_toe_roll",
          "l_shoulder_roll", "l_shoulder_pitch", "l_shoulder_yaw", "l_elbow",
          "r_hip_roll", "r_hip_yaw", "r_hip_pitch", "r_knee", "r_shin", "r_tarsus", "r_toe_pitch", "r_toe_roll",
          "r_shoulder_roll", "r_shoulder_pitch", "r_shoulder_yaw", "r_elbow"]


def names():
    return (["base_x", "base_y", "base_z", "quat_w", "quat_x", "quat_y", "quat_z"] + JOINTS +
            ["base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz"] + [j + "_vel" for j in JOINTS])


def mat2quat(R):
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) (w, x, y, z), w >= 0.
    Per row, the branch of the largest quaternion component (no cancellation near 180 degrees)."""
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    c21, c02, c10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    p10, p02, p21 = R[..., 1, 0] + R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 2, 1] + R[..., 1, 2]
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(cand, axis=-1)
    s = 2 * np.sqrt(np.take_along_axis(cand, k[..., None], -1)[..., 0])  # 4 |q_k|
    q = np.stack([np.choose(k, [s / 4, c21 / s, c02 / s, c10 / s]),
                  np.choose(k, [c21 / s, s / 4, p10 / s, p02 / s]),
                  np.choose(k, [c02 / s, p10 / s, s / 4, p21 / s]),
                  np.choose(k, [c10 / s, p02 / s, p21 / s, s / 4])], -1)
    q *= np.where(q[..., :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_mul(a, b):
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], -1)


def stance_features(qpos, qvel, foot_p, foot_R):
    """(M, 31), (M, 30), (M, 3), (M, 9 row-major or 3x3) -> (M, 61)."""
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    qvel = np.atleast_2d(np.asarray(qvel, dtype=np.float64))
    p = np.atleast_2d(np.asarray(foot_p, dtype=np.float64))
    R = np.asarray(foot_R, dtype=np.float64).reshape(len(qpos), 3, 3)
    RT = np.swapaxes(R, -1, -2)
    x = np.concatenate([qpos, qvel], axis=1)
    x[:, 0:3] = np.einsum("mij,mj->mi", RT, qpos[:, 0:3] - p)
    qs = mat2quat(R)
    qs_conj = qs * np.array([1.0, -1, -1, -1])
    qb = qpos[:, 3:7] / np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
    qr = quat_mul(qs_conj, qb)
    x[:, 3:7] = qr * np.where(qr[:, :1] < 0, -1.0, 1.0)
    x[:, 31:34] = np.einsum("mij,mj->mi", RT, qvel[:, 0:3])
    return x
