"""The mu-tip output of the paper: eqs. (7), (8) and (9), one home for each.

The controller does not feed back the payload pose ``rho`` itself but the
"mu-tip" pose, a blend of the payload and of the rigid images of the two
arms' joint angles::

    rho_mu = mu rho + (1 - mu) [C1 F_1(theta_1, 0) + C2 F_2(theta_2, 0)]      (9)

and its rate. Differentiating (9) exactly gives eq. (7),

    rho_mu_dot = C1 [J_1theta theta_1_dot + mu J_1e q_1e_dot]
                 + C2 [J_2theta theta_2_dot + mu J_2e q_2e_dot],               (7)

with the Jacobians of eq. (6) at the deformed configuration; the rig's
estimator uses eq. (8), the same blend applied to the rates,

    rho_mu_dot = mu rho_dot + (1 - mu) [C1 J_1theta(theta_1, 0) theta_1_dot
                                        + C2 J_2theta(theta_2, 0) theta_2_dot], (8)

under the paper's approximation ``J_itheta(theta_i, q_ie) ~ J_itheta(theta_i, 0)``.

:func:`mu_tip_blend` is the blend of (8) and (9); :func:`mu_tip_pose` and
:func:`mu_tip_rate` evaluate (9) and (7) from the rig's coordinates. ``mu``
and ``C1`` are always passed by keyword. Units: m, rad and their rates.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kinematics import arm_kinematics
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.model.rig import Rig

__all__ = ["mu_tip_blend", "mu_tip_pose", "mu_tip_rate", "check_C1", "check_mu"]


def mu_tip_blend(payload, arm1_rigid, arm2_rigid, *, mu: float, C1: float):
    """``mu payload + (1 - mu) [C1 arm1_rigid + C2 arm2_rigid]``, eqs. (8) and (9).

    With poses (``rho``, ``F_1(theta_1, 0)``, ``F_2(theta_2, 0)``) this is
    ``rho_mu`` of eq. (9); with rates (``rho_dot``, ``J_1theta(theta_1, 0)
    theta_1_dot``, ``J_2theta(theta_2, 0) theta_2_dot``) it is eq. (8). Any
    scalar type; ``mu`` and ``C1`` are plain floats (checked by the caller
    once, with :func:`check_mu` and :func:`check_C1`).
    """
    w1 = (1.0 - mu) * C1
    w2 = (1.0 - mu) * (1.0 - C1)
    return mu * payload + w1 * arm1_rigid + w2 * arm2_rigid


def mu_tip_pose(rig: Rig, q, *, mu: float, C1: float):
    """``rho_mu`` of eq. (9) at ``q = [theta, q_e]``, (3,) [x, y, phi] in m, m, rad.

    ``rho`` is the true payload pose ``F_1(theta_1, q_1e)``; the rigid images
    are ``F_1(theta_1, 0)`` and ``F_2(theta_2, 0)``. Floats or AutoDiffXd.
    """
    mu, C1 = check_mu(mu), check_C1(C1)
    q = np.asarray(q)
    q0 = np.zeros_like(q)
    q0[:6] = q[:6]
    ak, ak0 = arm_kinematics(rig, q), arm_kinematics(rig, q0)
    return mu_tip_blend(ak.rho1, ak0.rho1, ak0.rho2, mu=mu, C1=C1)


def mu_tip_rate(rig: Rig, q, qdot, *, mu: float, C1: float, kinematics=None):
    """``rho_mu_dot`` of eq. (7) at ``q = [theta, q_e]``, ``qdot``, (3,) in m/s, m/s, rad/s.

    The Jacobians are those of eq. (6) at the deformed configuration q.
    ``kinematics``: the :func:`~drake_flexloop.model.kinematics.arm_kinematics`
    of q if the caller has it already. Floats or AutoDiffXd.
    """
    ak = arm_kinematics(rig, q) if kinematics is None else kinematics
    qdot = np.asarray(qdot)
    J1 = ak.J1[:, rig.keep]
    J2 = ak.J2[:, rig.keep]
    sl = rig.slices()
    v1 = J1[:, sl["theta1"]] @ qdot[0:3]
    v2 = J2[:, sl["theta2"]] @ qdot[3:6]
    if rig.N:
        v1 = v1 + mu * (J1[:, sl["q1e"]] @ qdot[sl["q1e"]])
        v2 = v2 + mu * (J2[:, sl["q2e"]] @ qdot[sl["q2e"]])
    return C1 * v1 + (1.0 - C1) * v2
