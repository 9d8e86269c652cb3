"""The load-sharing input map of eq. (28), one home for every caller.

The task-space force ``tau_hat`` (3: N, N, N m on the payload) is split
between the two arms in the fixed ratio C1 : C2 (C2 = 1 - C1)::

    tau = [C1 J_1theta(theta_1)  C2 J_2theta(theta_2)]^T tau_hat            (28)

with the rigid arm Jacobians at the joint angles (links undeformed, as in
the controller of eq. 54). Used by the controller
(:class:`~drake_flexloop.systems.passivity_controller.PassivityController`)
and by the analysis map
(:class:`~drake_flexloop.systems.analysis_systems.LoadSharing`).
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kinematics import rigid_arm_jacobians
from drake_flexloop.model.params import check_C1
from drake_flexloop.model.rig import Rig

__all__ = ["load_sharing_torques", "load_sharing_map", "check_C1"]


def load_sharing_map(J, C1: float):
    """The map of eq. (28), ``[C1 J_1theta  C2 J_2theta]^T`` (..., 6, 3), from the arms' rigid Jacobians ``J``
    (..., 2, 3, 3) (arm 1, arm 2): ``tau = load_sharing_map(J, C1) @ tau_hat``. Floats or AutoDiffXd."""
    J = np.asarray(J)
    return np.concatenate([C1 * np.swapaxes(J[..., 0, :, :], -1, -2), (1.0 - C1) * np.swapaxes(J[..., 1, :, :], -1, -2)],
                          axis=-2)


def load_sharing_torques(rig: Rig, theta, tau_hat, *, C1: float):
    """Joint torques ``tau`` (6, N m) of eq. (28) from ``tau_hat`` (3) at joint angles ``theta`` (6, rad).

    ``C1`` in (0, 1), by keyword, checked by the caller once (with
    :func:`check_C1`). Floats or AutoDiffXd.
    """
    return load_sharing_map(rigid_arm_jacobians(rig, theta), C1) @ tau_hat
