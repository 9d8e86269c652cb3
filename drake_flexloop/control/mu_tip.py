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

:func:`mu_tip_blend_into` is the blend of (8) and (9), a kernel
(:mod:`drake_flexloop.model.kernels`), and :func:`mu_tip_blend` applies it
to arrays; :func:`mu_tip_poses` and :func:`mu_tip_rates` are the gauge
estimator's kernels (the payload pose through arm 2 at the fitted link tips,
eq. 6, and the blends), which the estimator block, the compiled loop and the
complete reference call; :func:`mu_tip_pose` and :func:`mu_tip_rate`
evaluate (9) and (7) from the rig's coordinates. ``mu``
and ``C1`` are always passed by keyword. Units: m, rad and their rates.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.dynamics_kernel import _mv, check_shapes
from drake_flexloop.model.kernels import generic, kernel
from drake_flexloop.model.kinematics import arm_kinematics
from drake_flexloop.model.kinematics_kernel import _arm1_pose_rigid_into, _arm2_pose_from_tips_into
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.model.rig import Rig

__all__ = ["mu_tip_blend", "mu_tip_blend_into", "mu_tip_pose", "mu_tip_rate", "mu_tip_poses", "mu_tip_rates",
           "check_C1", "check_mu"]


@kernel
def mu_tip_blend_into(payload, arm1_rigid, arm2_rigid, mu, C1, out):
    """``out = mu payload + (1 - mu) [C1 arm1_rigid + C2 arm2_rigid]``, eqs. (8) and (9), elementwise over
    1-d arrays of any length (3 per pose). Any scalar type; the one source of the blend."""
    w1 = (1.0 - mu) * C1
    w2 = (1.0 - mu) * (1.0 - C1)
    for i in range(out.shape[0]):
        out[i] = mu * payload[i] + w1 * arm1_rigid[i] + w2 * arm2_rigid[i]


def mu_tip_blend(payload, arm1_rigid, arm2_rigid, *, mu: float, C1: float):
    """``mu payload + (1 - mu) [C1 arm1_rigid + C2 arm2_rigid]``, eqs. (8) and (9), by :func:`mu_tip_blend_into`.

    With poses (``rho``, ``F_1(theta_1, 0)``, ``F_2(theta_2, 0)``) this is
    ``rho_mu`` of eq. (9); with rates (``rho_dot``, ``J_1theta(theta_1, 0)
    theta_1_dot``, ``J_2theta(theta_2, 0) theta_2_dot``) it is eq. (8). Arrays
    of any (equal or broadcast) shape and scalar type; ``mu`` and ``C1`` are
    plain floats (checked by the caller once, with :func:`check_mu` and
    :func:`check_C1`).
    """
    a, b, c = np.broadcast_arrays(np.asarray(payload), np.asarray(arm1_rigid), np.asarray(arm2_rigid))
    floats = a.dtype == float and b.dtype == float and c.dtype == float
    if floats:
        out = np.empty(a.shape)
        mu_tip_blend_into(np.ascontiguousarray(a).ravel(), np.ascontiguousarray(b).ravel(),
                          np.ascontiguousarray(c).ravel(), float(mu), float(C1), out.reshape(-1))
        return out
    out = np.empty(a.shape, dtype=object)
    generic(mu_tip_blend_into)(a.ravel(), b.ravel(), c.ravel(), mu, C1, out.reshape(-1))
    return out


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


@kernel
def _mu_tip_poses(g, T_tip, mu, C1, theta, strain, out, jac):
    """[rho, rho_mu] (6) into ``out``, [J_2theta | J_2tip | J_1theta(., 0) | J_2theta(., 0)] (3, 13) into ``jac``."""
    tips = _mv(T_tip, strain)
    rho = np.empty(3)
    J2t = np.empty((3, 3))
    J2tip = np.empty((3, 4))
    _arm2_pose_from_tips_into(g, theta[3], theta[4], theta[5], tips[0], tips[1], tips[2], tips[3], rho, J2t, J2tip)
    F1 = np.empty(3)
    J1t0 = np.empty((3, 3))
    _arm1_pose_rigid_into(g, theta[0], theta[1], theta[2], F1, J1t0)
    F2 = np.empty(3)
    J2t0 = np.empty((3, 3))
    J2tip0 = np.empty((3, 4))
    _arm2_pose_from_tips_into(g, theta[3], theta[4], theta[5], 0.0, 0.0, 0.0, 0.0, F2, J2t0, J2tip0)
    for i in range(3):
        out[i] = rho[i]
    mu_tip_blend_into(rho, F1, F2, mu, C1, out[3:6])
    for i in range(3):
        for j in range(3):
            jac[i, j] = J2t[i, j]
            jac[i, 7 + j] = J1t0[i, j]
            jac[i, 10 + j] = J2t0[i, j]
        for j in range(4):
            jac[i, 3 + j] = J2tip[i, j]


@kernel
def _mu_tip_rates(T_tip, mu, C1, jac, theta_dot, strain_rate, out):
    """[rho_dot, rho_mu_dot] (6) into ``out`` from the Jacobians of :func:`_mu_tip_poses`."""
    tips_dot = _mv(T_tip, strain_rate)
    v1 = np.empty(3)
    v2 = np.empty(3)
    for i in range(3):
        rd = 0.0
        a = 0.0
        b = 0.0
        for j in range(3):
            rd = rd + jac[i, j] * theta_dot[3 + j]
            a = a + jac[i, 7 + j] * theta_dot[j]
            b = b + jac[i, 10 + j] * theta_dot[3 + j]
        for j in range(4):
            rd = rd + jac[i, 3 + j] * tips_dot[j]
        out[i] = rd
        v1[i] = a
        v2[i] = b
    mu_tip_blend_into(out[0:3], v1, v2, mu, C1, out[3:6])


def mu_tip_poses(geometry, T_tip, mu: float, C1: float, theta, strain, out, jac):
    """The estimator's poses from encoders and gauges, eqs. (6), (9), compiled: fills ``out`` (6,) and ``jac`` (3, 13).

    ``out = [rho, rho_mu]``: the payload pose of arm 2's kinematics at the
    fitted link tips ``T_tip strain`` (m, m, rad) and the mu-tip pose (9)
    with the rigid images ``F_i(theta_i, 0)``. ``jac`` receives
    ``[J_2theta | J_2tip | J_1theta(theta_1, 0) | J_2theta(theta_2, 0)]`` for
    :func:`mu_tip_rates`. ``geometry`` is
    :func:`~drake_flexloop.model.kinematics_kernel.arm_geometry`; ``T_tip``
    (4, 6) the gauge fit of
    :func:`~drake_flexloop.systems.mu_tip_estimator.tip_deflection_map`.
    """
    check_shapes("mu_tip_poses", geometry=(geometry, (12,)), T_tip=(T_tip, (4, 6)), theta=(theta, (6,)),
                 strain=(strain, (6,)), out=(out, (6,)), jac=(jac, (3, 13)))
    _mu_tip_poses(geometry, T_tip, mu, C1, theta, strain, out, jac)
    return out


def mu_tip_rates(T_tip, mu: float, C1: float, jac, theta_dot, strain_rate, out):
    """``[rho_dot, rho_mu_dot]`` (6,) into ``out``, compiled: the exact rate of the fitted rho and eq. (8).

    ``rho_dot = J_2theta theta_2_dot + J_2tip T_tip strain_rate``;
    ``rho_mu_dot = mu rho_dot + (1 - mu) [C1 J_1theta(theta_1, 0)
    theta_1_dot + C2 J_2theta(theta_2, 0) theta_2_dot]``, with ``jac`` from
    :func:`mu_tip_poses`. m/s, rad/s.
    """
    check_shapes("mu_tip_rates", T_tip=(T_tip, (4, 6)), jac=(jac, (3, 13)), theta_dot=(theta_dot, (6,)),
                 strain_rate=(strain_rate, (6,)), out=(out, (6,)))
    _mu_tip_rates(T_tip, mu, C1, jac, theta_dot, strain_rate, out)
    return out
