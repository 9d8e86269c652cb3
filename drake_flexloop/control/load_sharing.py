"""The load-sharing input map of eq. (28), one home for every caller.

The task-space force ``tau_hat`` (3: N, N, N m on the payload) is split
between the two arms in the fixed ratio C1 : C2 (C2 = 1 - C1)::

    tau = [C1 J_1theta(theta_1)  C2 J_2theta(theta_2)]^T tau_hat            (28)

with the rigid arm Jacobians at the joint angles (links undeformed, as in
the controller of eq. 54). :func:`load_sharing_into` is the equation, a
kernel (:mod:`drake_flexloop.model.kernels`): the compiled loop and the law
call it compiled, the AutoDiffXd systems its generic form;
:func:`load_sharing_map` (the matrix, any batch) and
:func:`load_sharing_torques` (at joint angles) are built on it.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kernels import generic, kernel
from drake_flexloop.model.kinematics import rigid_arm_jacobians
from drake_flexloop.model.params import check_C1
from drake_flexloop.model.rig import Rig

__all__ = ["load_sharing_into", "load_sharing_torques", "load_sharing_map", "check_C1"]


@kernel
def load_sharing_into(C1, J1, J2, tau_hat, tau):
    """Eq. (28): ``tau = [C1 J_1theta^T tau_hat, C2 J_2theta^T tau_hat]`` (6, N m) into ``tau`` from the arms'
    rigid Jacobians ``J1``, ``J2`` (3, 3) and ``tau_hat`` (3: N, N, N m). Any scalar type."""
    C2 = 1.0 - C1
    for i in range(3):
        a = 0.0
        b = 0.0
        for j in range(3):
            a = a + J1[j, i] * tau_hat[j]
            b = b + J2[j, i] * tau_hat[j]
        tau[i] = C1 * a
        tau[3 + i] = C2 * b


@kernel
def _map_along(C1, J, out):
    """:func:`load_sharing_map` of float Jacobians (k, 2, 3, 3) into ``out`` (k, 6, 3)."""
    e = np.zeros(3)
    tau = np.empty(6)
    for r in range(J.shape[0]):
        for k in range(3):
            e[k] = 1.0
            load_sharing_into(C1, J[r, 0], J[r, 1], e, tau)
            for i in range(6):
                out[r, i, k] = tau[i]
            e[k] = 0.0


def load_sharing_map(J, C1: float):
    """The map of eq. (28), ``[C1 J_1theta  C2 J_2theta]^T`` (..., 6, 3), from the arms' rigid Jacobians ``J``
    (..., 2, 3, 3) (arm 1, arm 2): ``tau = load_sharing_map(J, C1) @ tau_hat``; the columns are
    :func:`load_sharing_into` of the unit forces. Floats or AutoDiffXd."""
    J = np.asarray(J)
    batch = J.shape[:-3]
    flat = J.reshape((-1, 2, 3, 3))
    if J.dtype == float:
        out = np.empty((flat.shape[0], 6, 3))
        _map_along(float(C1), np.ascontiguousarray(flat), out)
    else:
        out = np.empty((flat.shape[0], 6, 3), dtype=object)
        generic(_map_along)(C1, flat, out)
    return out.reshape(batch + (6, 3))


def load_sharing_torques(rig: Rig, theta, tau_hat, *, C1: float):
    """Joint torques ``tau`` (6, N m) of eq. (28) from ``tau_hat`` (3) at joint angles ``theta`` (6, rad).

    ``C1`` in (0, 1), by keyword, checked by the caller once (with
    :func:`check_C1`). Floats or AutoDiffXd.
    """
    J = rigid_arm_jacobians(rig, theta)
    tau_hat = np.asarray(tau_hat)
    floats = J.dtype == float and tau_hat.dtype == float
    tau = np.empty(6, dtype=float if floats else object)
    (load_sharing_into if floats else generic(load_sharing_into))(C1, J[0], J[1], tau_hat, tau)
    return tau
