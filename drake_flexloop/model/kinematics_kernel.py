"""The arm kinematics the estimator, the law and the load sharing evaluate at every stage, as kernels.

``_arm2_pose_from_tips_into`` (``F_2`` of eq. 6 from the tip deflections and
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

__all__ = ["arm_geometry"]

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
