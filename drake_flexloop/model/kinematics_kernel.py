"""The arm kinematics the estimator, the law and the load sharing evaluate at every stage, as kernels.

:func:`rigid_ik_beta` (the rigid inverse kinematics of both arms, from the
per-arm table :func:`arm_table`, as absolute angles) with
:func:`theta_from_beta_into` (those angles as joint angles) is the one
inverse kinematics of the rig:
:func:`~drake_flexloop.model.kinematics.rigid_inverse_kinematics` is its
checked form, the law and :class:`~drake_flexloop.model.task_space.TaskSpaceModel`
call it. ``_arm2_pose_from_tips_into`` (``F_2`` of eq. 6 from the tip deflections and
slopes of links 4 and 5, with its Jacobians) and ``_arm1_pose_rigid_into``
(``F_1(theta_1, 0)`` and ``J_1theta``) write into caller-owned arrays; they
do not check their arguments (numba does not bound-check).
:func:`~drake_flexloop.model.kinematics.arm2_pose_from_tips` and
:func:`~drake_flexloop.model.kinematics.arm1_pose_rigid` are their checked
array forms (compiled for floats, the generic form of
:mod:`drake_flexloop.model.kernels` for AutoDiffXd), which hold the
equations in their docstrings. :func:`arm_geometry` packs the rig's lengths
the kernels read.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kernels import kernel as _njit
from drake_flexloop.model.kernels import wrap as _wrap
from drake_flexloop.model.rig import Rig

__all__ = ["arm_geometry", "arm_table", "rigid_ik_beta", "theta_from_beta_into", "arm_ik_into", "IK_OK",
           "IK_UNREACHABLE", "IK_SINGULAR", "N_ARMS", "ARM_STRIDE", "ARM_JOINT_MAP", "SINGULAR_SIN_TOL",
           "rigid_arm_poses_into"]

#: Slots of :func:`arm_geometry`.
_X4, _X5, _S4, _S5, _D3, _J6X, _J6Y, _L1, _L2, _XP, _J1X, _J1Y = range(12)


def arm_geometry(rig: Rig) -> np.ndarray:
    """The 12 lengths the compiled arm kinematics read, m.

    ``[X_4, X_5, l_s4, l_s5, L_P - x_P, j_6x, j_6y, L_1, L_2, x_P, j_1x, j_1y]``:
    tip-frame x of links 4 and 5 (rotor + link), their stator lengths, the
    payload from its mass centre to joint 4, joint 6's ground position, the
    rigid lengths of B1 and B2, the payload mass-centre offset from joint 3
    and joint 1's ground position.
    """
    return np.array([rig.tip_x[3], rig.tip_x[4], rig.stator_length[3], rig.stator_length[4],
                     rig.payload_length - rig.payload_com, rig.joint6_position[0], rig.joint6_position[1],
                     rig.body_length[0], rig.body_length[1], rig.payload_com, rig.joint1_position[0],
                     rig.joint1_position[1]], dtype=float)


@_njit
def _arm2_pose_from_tips_into(g, th4, th5, th6, v4, v5, vp4, vp5, rho, J_theta, J_tip):
    """F_2 (3) into rho, J_2theta (3, 3) into J_theta and d rho / d tips (3, 4) into J_tip.

    Eq. (6) through arm 2 (:func:`drake_flexloop.model.kinematics.arm2_pose_from_tips`
    has the equations); ``g`` is :func:`arm_geometry`.
    Angles rad, deflections m.
    """
    b5 = -th6 - vp5
    b4 = b5 - th5 - vp4
    b3 = b4 - th4
    c3, n3 = np.cos(b3), np.sin(b3)
    c4, n4 = np.cos(b4), np.sin(b4)
    c5, n5 = np.cos(b5), np.sin(b5)
    s4, s5 = g[_S4], g[_S5]
    d4x, d4y = g[_X4] + s4 * np.cos(vp4), v4 + s4 * np.sin(vp4)
    d5x, d5y = g[_X5] + s5 * np.cos(vp5), v5 + s5 * np.sin(vp5)
    W3x, W3y = g[_D3] * c3, g[_D3] * n3
    W4x, W4y = c4 * d4x - n4 * d4y, n4 * d4x + c4 * d4y
    W5x, W5y = c5 * d5x - n5 * d5y, n5 * d5x + c5 * d5y
    U4x, U4y = W3x + W4x, W3y + W4y
    U5x, U5y = U4x + W5x, U4y + W5y
    a4x, a4y = -s4 * np.sin(b4 + vp4), s4 * np.cos(b4 + vp4)
    a5x, a5y = -s5 * np.sin(b5 + vp5), s5 * np.cos(b5 + vp5)
    rho[0] = g[_J6X] - U5x
    rho[1] = g[_J6Y] - U5y
    rho[2] = _wrap(b3 - np.pi)
    J_theta[0, 0], J_theta[0, 1], J_theta[0, 2] = -W3y, -U4y, -U5y
    J_theta[1, 0], J_theta[1, 1], J_theta[1, 2] = W3x, U4x, U5x
    J_theta[2, 0], J_theta[2, 1], J_theta[2, 2] = -1.0, -1.0, -1.0
    J_tip[0, 0], J_tip[0, 1], J_tip[0, 2], J_tip[0, 3] = n4, n5, -U4y - a4x, -U5y - a5x
    J_tip[1, 0], J_tip[1, 1], J_tip[1, 2], J_tip[1, 3] = -c4, -c5, U4x - a4y, U5x - a5y
    J_tip[2, 0], J_tip[2, 1], J_tip[2, 2], J_tip[2, 3] = 0.0, 0.0, -1.0, -1.0


@_njit
def _arm1_pose_rigid_into(g, t1, t2, t3, rho, J_theta):
    """F_1(theta_1, 0) (3) into rho and J_1theta(theta_1, 0) (3, 3) into J_theta.

    Eq. (6) of the rigid arm 1 (:func:`drake_flexloop.model.kinematics.arm1_pose_rigid`);
    ``g`` is :func:`arm_geometry`. rad, m.
    """
    b1 = t1
    b2 = b1 + t2
    b3 = b2 + t3
    W1x, W1y = g[_L1] * np.cos(b1), g[_L1] * np.sin(b1)
    W2x, W2y = g[_L2] * np.cos(b2), g[_L2] * np.sin(b2)
    W3x, W3y = g[_XP] * np.cos(b3), g[_XP] * np.sin(b3)
    U2x, U2y = W2x + W3x, W2y + W3y
    U1x, U1y = W1x + U2x, W1y + U2y
    rho[0] = g[_J1X] + U1x
    rho[1] = g[_J1Y] + U1y
    rho[2] = _wrap(b3 - np.pi)
    J_theta[0, 0], J_theta[0, 1], J_theta[0, 2] = -U1y, -U2y, -W3y
    J_theta[1, 0], J_theta[1, 1], J_theta[1, 2] = U1x, U2x, W3x
    J_theta[2, 0], J_theta[2, 1], J_theta[2, 2] = 1.0, 1.0, 1.0


# ---------------------------------------------------------------------------
# Rigid inverse kinematics
# ---------------------------------------------------------------------------

#: Smallest |sin| of an elbow angle accepted before a pose counts as singular.
SINGULAR_SIN_TOL = 1e-4

#: Status of :func:`rigid_ik_beta` and :func:`arm_ik_into`.
IK_OK, IK_UNREACHABLE, IK_SINGULAR = 0, 1, 2

#: The arms of the rig.
N_ARMS = 2
#: Slots of one arm's row of :func:`arm_table`: its ground joint (2), s ell of its two bodies and of the payload
#: from the ground (3), the elbow side (1: 1.0 right of base -> wrist); rows of ``ARM_STRIDE`` entries.
_A_BASE, _A_SELL, _A_ELBOW, ARM_STRIDE = 0, 2, 5, 6

#: ``theta_i = ARM_JOINT_MAP[i] beta_i``: each arm's joint angles from its absolute angles listed from its
#: ground (arm 1: beta_1, beta_2, beta_3 to theta_1, theta_2, theta_3; arm 2: beta_5, beta_4, beta_3 to
#: theta_4 = beta_4 - beta_3, theta_5 = beta_5 - beta_4, theta_6 = -beta_5; docs/model.md section 2).
ARM_JOINT_MAP = np.array([
    [[1.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]],
    [[0.0, 1.0, -1.0], [1.0, -1.0, 0.0], [-1.0, 0.0, 0.0]],
])


def arm_table(rig: Rig) -> np.ndarray:
    """Each arm's rigid geometry as the inverse kinematics reads it: (N_ARMS * ARM_STRIDE,) floats.

    Row i (arm i + 1, listed from its ground joint): the ground joint's position (m), ``s ell`` of its two
    bodies and of the payload's mass centre from the wrist (m; ``s = +1`` for arm 1 from joint 1, ``-1`` for
    arm 2 from joint 6: ``(L_1, L_2, x_P)`` and ``-(L_5, L_4, L_P - x_P)``), and the elbow side (1.0: the elbow
    right of the line base -> wrist; the model file's "outward" for arm 1, "inward" for arm 2). The first
    entries of :func:`~drake_flexloop.model.task_space.task_space_parameters`.
    """
    L, x_P, L_P = rig.body_length, rig.payload_com, rig.payload_length
    out1, out2 = rig.elbow_outward
    rows = [
        [rig.joint1_position[0], rig.joint1_position[1], L[0], L[1], x_P, 1.0 if out1 else 0.0],
        [rig.joint6_position[0], rig.joint6_position[1], -L[4], -L[3], -(L_P - x_P), 0.0 if out2 else 1.0],
    ]
    return np.ascontiguousarray(np.array(rows, dtype=float).ravel())


@_njit
def _two_link_into(bx, by, wx, wy, L1, L2, right, out, k):
    """Planar two-link IK from the base (bx, by) to the wrist (wx, wy): the two links' absolute angles into
    ``out[k], out[k + 1]``; the elbow right of base -> wrist if ``right`` > 0.5. Returns an IK status; when the
    wrist is out of reach, the base-to-wrist distance (m) is in ``out[k]``."""
    dx = wx - bx
    dy = wy - by
    r = np.sqrt(dx * dx + dy * dy)
    if r > L1 + L2 or r < abs(L1 - L2):
        out[k] = r
        return IK_UNREACHABLE
    cg = (r * r - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if cg > 1.0:  # rounding at the reach limits only (checked above)
        cg = 1.0 + 0.0 * cg
    if cg < -1.0:
        cg = -1.0 + 0.0 * cg
    sg = np.sqrt(1.0 - cg * cg)
    if sg < SINGULAR_SIN_TOL:
        out[k] = sg
        return IK_SINGULAR
    if right < 0.5:
        sg = -sg
    # gamma > 0 turns the first link clockwise from base -> wrist: the elbow right of that line
    gamma = np.arctan2(sg, cg)
    b1 = np.arctan2(dy, dx) - np.arctan2(L2 * np.sin(gamma), L1 + L2 * np.cos(gamma))
    out[k] = b1
    out[k + 1] = b1 + gamma
    return IK_OK


@_njit
def arm_ik_into(kt, i, rho, c3, s3, beta_i):
    """The rigid inverse kinematics of arm ``i`` (0 or 1) into ``beta_i`` (3): the absolute angles of its two
    bodies from the ground and ``beta_3 = rho[2] + pi``, whose cosine and sine are ``c3``, ``s3``. ``kt`` is
    :func:`arm_table` (or a table that starts with it). Returns an IK status; on :data:`IK_UNREACHABLE`
    ``beta_i[0]`` is the base-to-wrist distance (m), on :data:`IK_SINGULAR` the elbow's |sin|. Any scalar type."""
    row = ARM_STRIDE * i
    sl_a = kt[row + _A_SELL]
    # the wrist: rho less the payload's s ell e(beta_3)
    wx = rho[0] - kt[row + _A_SELL + 2] * c3
    wy = rho[1] - kt[row + _A_SELL + 2] * s3
    status = _two_link_into(kt[row + _A_BASE], kt[row + _A_BASE + 1], wx, wy, abs(sl_a),
                            abs(kt[row + _A_SELL + 1]), kt[row + _A_ELBOW], beta_i, 0)
    if status != IK_OK:
        return status
    # an arm listed with s = -1 points its bodies back towards its ground
    if sl_a < 0.0:
        beta_i[0] = beta_i[0] + np.pi
        beta_i[1] = beta_i[1] + np.pi
    beta_i[2] = rho[2] + np.pi
    return IK_OK


@_njit
def rigid_ik_beta(kt, rho, beta):
    """The rigid inverse kinematics theta_i = F_ri^-1(rho) as absolute angles: ``beta`` (2, 3) [arm 1: beta_1,
    beta_2, beta_3; arm 2: beta_5, beta_4, beta_3] with beta_3 = phi + pi, for the payload pose ``rho`` (3:
    m, m, rad); ``kt`` is :func:`arm_table` or a table that starts with it (the task-space parameters).
    Returns :data:`IK_OK`, or the first failing arm's :data:`IK_UNREACHABLE` or :data:`IK_SINGULAR` (an arm
    straight or folded). Any scalar type (closed form: exact derivatives)."""
    b3 = rho[2] + np.pi
    c3 = np.cos(b3)
    s3 = np.sin(b3)
    for i in range(N_ARMS):
        status = arm_ik_into(kt, i, rho, c3, s3, beta[i])
        if status != IK_OK:
            return status
    return IK_OK


@_njit
def theta_from_beta_into(beta, theta):
    """Joint angles theta (6, rad, wrapped to (-pi, pi]) of the absolute angles ``beta`` (2, 3) of
    :func:`rigid_ik_beta`: ``theta_i = ARM_JOINT_MAP[i] beta_i``. Any scalar type."""
    for i in range(N_ARMS):
        for r in range(3):
            acc = 0.0
            for j in range(3):
                P = ARM_JOINT_MAP[i, r, j]
                if P != 0.0:
                    acc = acc + P * beta[i, j]
            theta[3 * i + r] = _wrap(acc)


@_njit
def rigid_arm_poses_into(g, theta, F, J):
    """F_i(theta_i, 0) (k, 2, 3) into ``F`` and J_itheta(theta_i, 0) (k, 2, 3, 3) into ``J`` of eq. (6) at each
    row of the joint angles ``theta`` (k, 6): ``_arm1_pose_rigid_into`` and ``_arm2_pose_from_tips_into`` at
    zero tip deflection, point by point. ``g`` is :func:`arm_geometry`; m, rad. Any scalar type."""
    J_tip = np.empty((3, 4))
    for r in range(theta.shape[0]):
        _arm1_pose_rigid_into(g, theta[r, 0], theta[r, 1], theta[r, 2], F[r, 0], J[r, 0])
        _arm2_pose_from_tips_into(g, theta[r, 3], theta[r, 4], theta[r, 5], 0.0, 0.0, 0.0, 0.0, F[r, 1], J[r, 1],
                                  J_tip)
