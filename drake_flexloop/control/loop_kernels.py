"""Compiled float twins of the estimator (eqs. 8, 9 with the gauge fit), the paper's control law (54), (28),
and the desired trajectory's piecewise quintic.

The closed loop evaluates the estimator and the controller at every
integrator stage with ideal sensors, and once per sample with the sampled
ones. Their reference forms (:class:`~drake_flexloop.systems.mu_tip_estimator.MuTipEstimator`
from :func:`~drake_flexloop.model.kinematics.arm2_pose_from_tips`,
:func:`~drake_flexloop.control.mu_tip.mu_tip_blend`;
:meth:`PassivityController.tau_hat_of` and
:func:`~drake_flexloop.control.load_sharing.load_sharing_torques`) run on
floats and AutoDiffXd alike, through numpy. The kernels here do the same
arithmetic compiled, in one call per evaluation, for the float systems; the
test suite checks them against the reference forms to round-off.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.dynamics_kernel import _mv, _njit, check_shapes
from drake_flexloop.model.kinematics_kernel import _arm1_pose_rigid_into, _arm2_pose_from_tips_into

__all__ = ["mu_tip_poses", "mu_tip_rates", "reference_at", "complete_at"]


@_njit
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
    w1 = (1.0 - mu) * C1
    w2 = (1.0 - mu) * (1.0 - C1)
    for i in range(3):
        out[i] = rho[i]
        out[3 + i] = mu * rho[i] + w1 * F1[i] + w2 * F2[i]
        for j in range(3):
            jac[i, j] = J2t[i, j]
            jac[i, 7 + j] = J1t0[i, j]
            jac[i, 10 + j] = J2t0[i, j]
        for j in range(4):
            jac[i, 3 + j] = J2tip[i, j]


@_njit
def _mu_tip_rates(T_tip, mu, C1, jac, theta_dot, strain_rate, out):
    """[rho_dot, rho_mu_dot] (6) into ``out`` from the Jacobians of :func:`_mu_tip_poses`."""
    tips_dot = _mv(T_tip, strain_rate)
    w1 = (1.0 - mu) * C1
    w2 = (1.0 - mu) * (1.0 - C1)
    for i in range(3):
        rd = 0.0
        v1 = 0.0
        v2 = 0.0
        for j in range(3):
            rd += jac[i, j] * theta_dot[3 + j]
            v1 += jac[i, 7 + j] * theta_dot[j]
            v2 += jac[i, 10 + j] * theta_dot[3 + j]
        for j in range(4):
            rd += jac[i, 3 + j] * tips_dot[j]
        out[i] = rd
        out[3 + i] = mu * rd + w1 * v1 + w2 * v2


def mu_tip_poses(geometry, T_tip, mu: float, C1: float, theta, strain, out, jac):
    """The estimator's poses from encoders and gauges, compiled: fills ``out`` (6,) and ``jac`` (3, 13).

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


@_njit
def _reference_at(breaks, coeffs, t, out):
    """[value, first, second derivative] (3 m) of the piecewise quintic at t into ``out``; see :func:`reference_at`."""
    n_seg, m = coeffs.shape[0], coeffs.shape[1]
    outside = t < breaks[0] or t > breaks[n_seg]
    if t <= breaks[0]:
        i, s = 0, 0.0
    elif t >= breaks[n_seg]:
        i, s = n_seg - 1, breaks[n_seg] - breaks[n_seg - 1]
    else:
        i = np.searchsorted(breaks, t, side="right") - 1
        if i > n_seg - 1:
            i = n_seg - 1
        s = t - breaks[i]
    for r in range(m):
        c = coeffs[i, r]
        out[r] = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        if outside:
            out[m + r] = 0.0
            out[2 * m + r] = 0.0
        else:
            out[m + r] = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
            out[2 * m + r] = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))


def reference_at(breaks, coeffs, t: float, out):
    """The desired trajectory at time t (s), compiled: fills ``out`` (3 m) with [rho_d, rhodot_d, rhoddot_d].

    The piecewise quintic of :class:`~drake_flexloop.systems.trajectory_source.TrajectorySource`
    (``quintic_pieces``: ``breaks`` (k,), ``coeffs`` (k - 1, m, 6)) by Horner's rule on the segment that holds
    t; before the first break and after the last, the end value with zero derivatives, as the source's
    ``zero_derivatives_beyond_limits``. m, m/s, m/s^2 (rad for phi).
    """
    k = np.shape(breaks)[0]
    m = np.shape(coeffs)[1] if np.ndim(coeffs) == 3 else -1
    check_shapes("reference_at", coeffs=(coeffs, (k - 1, m, 6)), out=(out, (3 * m,)))
    _reference_at(breaks, coeffs, float(t), out)
    return out


@_njit
def _complete_at(breaks, coeffs, t, ref):
    """The complete reference's [rho_mud, rhodot_mud, tau_hat_e] at t into ``ref[9:18]``; see :func:`complete_at`.
    Without one (``breaks`` empty), the paper's rigid reference: rho_mud = rho_d, rhodot_mud = rhodot_d (from
    ``ref[0:6]``), tau_hat_e = 0."""
    n_seg = coeffs.shape[0]
    if breaks.shape[0] == 0:
        for i in range(6):
            ref[9 + i] = ref[i]
        for i in range(3):
            ref[15 + i] = 0.0
        return
    if t <= breaks[0]:
        i, s = 0, 0.0
    elif t >= breaks[n_seg]:
        i, s = n_seg - 1, breaks[n_seg] - breaks[n_seg - 1]
    else:
        i = np.searchsorted(breaks, t, side="right") - 1
        if i > n_seg - 1:
            i = n_seg - 1
        s = t - breaks[i]
    for r in range(coeffs.shape[1]):
        c = coeffs[i, r]
        ref[9 + r] = c[0] + s * (c[1] + s * (c[2] + s * c[3]))


def complete_at(breaks, coeffs, t: float, ref):
    """The complete reference at time t (s), compiled: fills ``ref[9:18]`` with [rho_mud, rhodot_mud, tau_hat_e].

    The cubic spline :class:`~drake_flexloop.systems.trajectory_source.TrajectorySource` plays
    (``complete_pieces``: ``breaks`` (k,), ``coeffs`` (k - 1, 9, 4), ascending powers of t - breaks[i]), held
    at its ends as Drake's PiecewisePolynomial holds them; with ``breaks`` empty the rigid reference from
    ``ref[0:6]`` (rho_mud = rho_d, rhodot_mud = rhodot_d, tau_hat_e = 0). m, rad, N.
    """
    check_shapes("complete_at", ref=(ref, (18,)))
    _complete_at(breaks, coeffs, float(t), ref)
    return ref
