"""Full flexible dynamics of the cut chain and constrained forward dynamics.

The motion equation (2) of the open chain cut at joint 6, in
``q = col{theta_1..theta_6, q_e}``::

    M(q) qddot + K q = [1 O]^T tau + f_non(q, qdot) + J_c^T lambda

* ``M(q)`` sums, over every mass element, ``m J_P^T J_P`` (translation of
  the rotor and stator mass centres and of the link's mass points) and
  ``J_cm a^T a`` (rotation of rotors, stators and payload, whose angular
  rates ``a . qdot`` have constant rows ``a`` in the plane), plus the motor
  rotor inertias on the *relative* joint rates:
  ``T_motor = 1/2 sum_n I_m,n thetadot_n^2`` (docs/model.md section 3).
* ``f_non = -sum m J_P^T (Jdot_P qdot)``, the quadratic velocity forces; it
  equals the Lagrangian form ``-Mdot qdot + 1/2 d(qdot^T M qdot)/dq``.
* ``K = blockdiag(O, K_ee)`` with ``K_ee`` from the beam model (eq. 3).

Constrained forward dynamics: Lilly-Orin (eqs. 10-12) with optional
Baumgarte stabilisation, and the null-space method (eqs. 13-18).
Units: rad, m, N m, kg m^2, s.

One source: M, f_non, J_c, Jdot_c qdot and g are the kernel
:func:`drake_flexloop.model.dynamics_kernel._assemble`; the functions here
call it compiled for float arrays and as its generic form
(:func:`drake_flexloop.model.kernels.generic`) for AutoDiffXd (object)
arrays, so the float simulation, ``Linearize`` and the tests evaluate the
same equations.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg
from pydrake.math import inv as drake_inv

from drake_flexloop.model.dynamics_kernel import (
    _assemble,
    _elastic_energy_kernel,
    _kernel,
    _kinetic_energy_kernel,
    kernel_arguments,
)
from drake_flexloop.model.kinematics import check_jacobian_invertible, checked_coordinates
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.lilly_orin import lilly_orin_from
from drake_flexloop.model.rig import Rig

__all__ = [
    "OpenChainTerms",
    "open_chain_terms",
    "mass_matrix",
    "nonlinear_forces",
    "stiffness_matrix",
    "kinetic_energy",
    "potential_energy",
    "ConstrainedAccel",
    "forward_dynamics_lilly_orin",
    "lilly_orin_multiplier",
    "forward_dynamics_null_space",
    "null_space_basis",
]


class OpenChainTerms(NamedTuple):
    """M(q), f_non(q, qdot) and the loop-closure data at one state (eq. 2).

    M : (n, n) mass matrix, kg m^2 (mixed units for elastic coordinates)
    f_non : (n,) quadratic velocity forces, or None if qdot was not given
    J_c : (3, n) closure Jacobian of eq. (14)
    Jc_dot_qdot : (3,) or None, Jdot_c qdot
    g : (3,) closure residual F_1 - F_2 (m, m, rad)
    """

    M: np.ndarray
    f_non: np.ndarray | None
    J_c: np.ndarray
    Jc_dot_qdot: np.ndarray | None
    g: np.ndarray


def _coordinates(rig: Rig, q, qdot=None, tau=None):
    """q, qdot, tau as arrays of their checked shapes (zeros for an absent qdot, tau), and whether all are
    float (the compiled kernels) or some hold objects (AutoDiffXd: the generic forms)."""
    q, qdot = checked_coordinates(rig, q, qdot)
    tau = np.zeros(6) if tau is None else _check_tau(tau)
    parts = (q, qdot, tau)
    if all(p.dtype != object for p in parts):
        return tuple(np.ascontiguousarray(p, dtype=float) for p in parts) + (True,)
    return parts + (False,)


def _assembled(rig: Rig, q, qdot, tau, damping, elastic_forces: bool):
    """:func:`~drake_flexloop.model.dynamics_kernel._assemble` at (q, qdot, tau): compiled for floats, generic
    for objects. Returns (M, f, J_c, Jdot_c qdot, g, gdot, floats)."""
    q, qdot, tau, floats = _coordinates(rig, q, qdot, tau)
    args = kernel_arguments(rig, damping, elastic_forces=elastic_forces)
    fn = _assemble if floats else generic(_assemble)
    return fn(*args, q, qdot, tau) + (floats,)


def open_chain_terms(rig: Rig, q, qdot=None) -> OpenChainTerms:
    """M(q), f_non(q, qdot), J_c, Jdot_c qdot and the closure residual (eqs. 2, 14).

    The kernel :func:`~drake_flexloop.model.dynamics_kernel._assemble` with tau, K_ee and D_ee zero (so its
    force is f_non): compiled for float arrays, its generic form for AutoDiffXd (object) arrays. f_non and
    Jdot_c qdot are None without qdot.
    """
    M, f, J_c, Jc_dot_qdot, g, _, _ = _assembled(rig, q, qdot, None, None, False)
    if qdot is None:
        return OpenChainTerms(M, None, J_c, None, g)
    return OpenChainTerms(M, f, J_c, Jc_dot_qdot, g)


def mass_matrix(rig: Rig, q):
    """M(q) of eq. (2), (n, n), symmetric positive definite."""
    return open_chain_terms(rig, q).M


def nonlinear_forces(rig: Rig, q, qdot):
    """f_non(q, qdot) of eq. (2): quadratic velocity forces, (n,)."""
    return open_chain_terms(rig, q, qdot).f_non


def stiffness_matrix(rig: Rig):
    """K = blockdiag(O_6, K_ee) of eq. (3), (n, n); K_ee in N m per unit q_e^2."""
    K = np.zeros((rig.n, rig.n))
    K[6:, 6:] = rig.K_ee
    return K


def kinetic_energy(rig: Rig, q, qdot):
    """T = 1/2 qdot^T M(q) qdot, J (the kernel ``_kinetic_energy_kernel``; floats or AutoDiffXd)."""
    q, qdot, _, floats = _coordinates(rig, q, qdot)
    fn = _kinetic_energy_kernel if floats else generic(_kinetic_energy_kernel)
    return fn(*kernel_arguments(rig), q, qdot)


def potential_energy(rig: Rig, q):
    """V = 1/2 q_e^T K_ee q_e, J (no gravity: the rig lies on a table; floats or AutoDiffXd)."""
    q, _, _, floats = _coordinates(rig, q)
    fn = _elastic_energy_kernel if floats else generic(_elastic_energy_kernel)
    return fn(np.ascontiguousarray(rig.K_ee), q)


class ConstrainedAccel(NamedTuple):
    """Result of a constrained forward-dynamics evaluation.

    qddot : (n,) accelerations
    lam : (3,) constraint force lambda of eq. (2) for J_c of eq. (14)
    g : (3,) closure residual at q
    gdot : (3,) closure rate J_c qdot
    """

    qddot: np.ndarray
    lam: np.ndarray | None
    g: np.ndarray
    gdot: np.ndarray


def _check_tau(tau):
    tau = np.asarray(tau)
    if tau.shape != (6,):
        raise ValueError(f"tau must hold 6 joint torques (N m), got shape {tau.shape}")
    return tau


def lilly_orin_multiplier(J_c, qdd_op, Minv_JcT, Jc_dot_qdot, g, gdot, *, baumgarte_rate: float = 0.0):
    """The constraint force lambda of Lilly-Orin, eqs. (10)-(12), with Baumgarte stabilisation.

    ``lambda = -Lambda rhoddot_op`` with ``Lambda = (J_c M^-1 J_c^T)^-1`` and
    ``rhoddot_op = J_c qddot_op + Jdot_c qdot + 2 a gdot + a^2 g`` (the
    closure error's acceleration under the open-chain motion
    ``qddot_op = M^-1 Q``, plus the Baumgarte terms for rate ``a``).

    Parameters: ``J_c`` (3, n); ``qdd_op`` = M^-1 Q (n,); ``Minv_JcT`` =
    M^-1 J_c^T (n, 3); ``Jc_dot_qdot`` (3,); the closure residual ``g`` and
    its rate ``gdot`` = J_c qdot (3,). Floats or AutoDiffXd: the kernel
    :func:`drake_flexloop.model.dynamics_kernel.lilly_orin_from`, compiled or
    its generic form.
    """
    parts = [np.asarray(x) for x in (J_c, qdd_op, Minv_JcT, Jc_dot_qdot, g, gdot)]
    floats = all(p.dtype == float for p in parts)
    n = parts[1].shape[0]
    qdd = np.empty(n, dtype=float if floats else object)
    lam = np.empty(3, dtype=float if floats else object)
    if floats:
        lilly_orin_from(*(np.ascontiguousarray(p) for p in parts), float(baumgarte_rate), qdd, lam)
    else:
        generic(lilly_orin_from)(*parts, baumgarte_rate, qdd, lam)
    return lam


def forward_dynamics_lilly_orin(rig: Rig, q, qdot, tau, *, baumgarte_rate: float = 0.0, damping=None):
    """Constrained accelerations by Lilly-Orin, eqs. (10)-(12).

    ``qddot = qddot_op + M^-1 J_c^T lambda`` with ``lambda = -Lambda rhoddot_op``,
    ``Lambda = (J_c M^-1 J_c^T)^-1``. With ``baumgarte_rate = a > 0`` the
    closure error obeys ``gddot + 2 a gdot + a^2 g = 0`` (Baumgarte), so a
    numerically drifting loop is pulled back closed; with 0 it obeys
    ``J_c qddot + Jdot_c qdot = 0`` exactly (eq. 11). ``damping`` is an
    optional (N_e, N_e) matrix D adding ``-D qdot_e``. Float or AutoDiffXd
    (object) arrays.
    """
    if baumgarte_rate < 0:
        raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
    q, qdot, tau, floats = _coordinates(rig, q, qdot, tau)
    args = kernel_arguments(rig, damping)
    if floats:  # the compiled kernel of the float truth plant, FastDynamics.accel
        return ConstrainedAccel(*_kernel(*args, q, qdot, tau, float(baumgarte_rate)))
    # AutoDiffXd: the generic form of the same assembly; M^-1 by Drake's inverse (no LAPACK on objects)
    M, Qf, J_c, Jc_dot_qdot, g, gdot = generic(_assemble)(*args, q, qdot, tau)
    Minv = drake_inv(M)
    qdd_op = Minv @ Qf
    Minv_JcT = Minv @ J_c.T
    lam = lilly_orin_multiplier(J_c, qdd_op, Minv_JcT, Jc_dot_qdot, g, gdot, baumgarte_rate=baumgarte_rate)
    qdd = qdd_op + Minv_JcT @ lam
    return ConstrainedAccel(qdd, lam, g, gdot)


def null_space_basis(rig: Rig, J_c):
    """R of eqs. (15)-(16) from the closed form (17): q = R z with z = col{theta_1, q_e}.

    ``R_hat_theta_r = J_2theta^-1 J_1theta``, ``R_hat_theta_e,1 = J_2theta^-1 J_1e``,
    ``R_hat_theta_e,2 = -J_2theta^-1 J_2e``. Shape (n, n - 3).
    """
    J_c = np.asarray(J_c, dtype=float)
    n = rig.n
    J2 = -J_c[:, 3:6]
    check_jacobian_invertible(J2, "J_2theta")
    R = np.zeros((n, n - 3))
    R[0:3, 0:3] = np.eye(3)
    R[6:, 3:] = np.eye(n - 6)
    # theta_2 = J_2theta^-1 (J_1theta theta_1 + J_1e q_1e - J_2e q_2e), and J_c = [J1t, -J2t, J1e, -J2e]
    rhs = np.concatenate([J_c[:, 0:3], J_c[:, 6:]], axis=1)
    R[3:6, :] = np.linalg.solve(J2, rhs)
    return R


def forward_dynamics_null_space(rig: Rig, q, qdot, tau, *, damping=None):
    """Constrained accelerations by the null-space method, eqs. (13)-(18).

    With ``qdot = R zdot`` and ``z = col{theta_1, q_e}``:
    ``M_zz zddot = R^T ([1 O]^T tau + f_non - K q - M Rdot zdot)``, where
    ``Rdot zdot = col{0, J_2theta^-1 Jdot_c qdot, 0}`` follows from
    differentiating ``J_c R zdot = 0``. Returns ``qddot = R zddot + Rdot zdot``.
    Float arrays.
    """
    M, Qf, J_c, Jc_dot_qdot, g, gdot, _ = _assembled(rig, q, qdot, tau, damping, True)
    R = null_space_basis(rig, J_c)
    Rdot_zdot = np.zeros(rig.n)
    Rdot_zdot[3:6] = np.linalg.solve(-J_c[:, 3:6], Jc_dot_qdot)
    M_zz = R.T @ M @ R
    rhs = R.T @ (Qf - M @ Rdot_zdot)
    zdd = scipy.linalg.solve(M_zz, rhs, assume_a="pos")
    qdd = R @ zdd + Rdot_zdot
    return ConstrainedAccel(qdd, None, g, gdot)

