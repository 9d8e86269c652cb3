"""A law of one's own at the compiled loop's speed: six independent joint PD loops.

    theta_d = F_r^-1(rho_d)                  (both arms' rigid inverse kinematics)
    tau     = K_p wrap(theta_d - theta) - K_d theta_dot

K_p in N m/rad, K_d in N m s/rad, one per joint. A law is a function with the
signature of ``drake_flexloop.control.laws`` (the module docstring there says
what each argument holds):

    law(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out)

written in the Python numba compiles, writing ``out = [tau_hat (3), tau (6)]``
(this law has no task-space force: it leaves tau_hat at zero). Decorated with
``drake_flexloop.model.kernels.kernel`` it compiles once and is cached on disk
beside this file. ``joint_pd_parameters(rig, **params)`` turns the scenario's
``controller.params`` into the flat parameter array the law reads; here the
gains and the rig's inverse-kinematics parameters (so that the law needs no
rig of its own).

The scenario ``joint_pd.yaml`` beside this file runs it on the paper's L1:

    drake-flexloop simulate examples/own_law/joint_pd.yaml

The law controls the joint angles, not the payload: what the links bend moves
the payload off the path uncorrected, and without feedforward the joints lag
the path (the paper's eq. 54 closes the loop on the mu-tip instead). With
continuous sensors it is passive from tau to theta_dot and stable for any
K_p, K_d > 0.
"""

import numpy as np

from drake_flexloop.model.kernels import kernel
from drake_flexloop.model.kinematics_kernel import IK_OK, rigid_ik_beta
from drake_flexloop.model.task_space import task_space_parameters


@kernel
def joint_pd(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out):
    """tau (6, N m) of the joint PD law into out[3:9]; params = [K_p (6), K_d (6), the task-space parameters]."""
    beta = np.empty((2, 3))
    if rigid_ik_beta(params[12:], ref[0:3], beta) != IK_OK:
        raise ValueError("joint_pd: the desired payload pose is out of the rigid arms' reach")
    theta_d = np.empty(6)
    theta_d[0] = beta[0, 0]
    theta_d[1] = beta[0, 1] - beta[0, 0]
    theta_d[2] = beta[0, 2] - beta[0, 1]
    theta_d[3] = beta[1, 1] - beta[1, 2]
    theta_d[4] = beta[1, 0] - beta[1, 1]
    theta_d[5] = -beta[1, 0]
    for i in range(6):
        e = theta_d[i] - theta[i]
        e = e - 2.0 * np.pi * np.ceil((e - np.pi) / (2.0 * np.pi))  # to (-pi, pi]
        out[3 + i] = params[i] * e - params[6 + i] * theta_dot[i]


def joint_pd_parameters(rig, kp=300.0, kd=8.0):
    """[K_p (6), K_d (6), task-space parameters] from the gains (one number, or one per joint) and the rig."""
    kp = np.broadcast_to(np.asarray(kp, dtype=float), (6,))
    kd = np.broadcast_to(np.asarray(kd, dtype=float), (6,))
    if not (np.all(np.isfinite(kp)) and np.all(kp > 0) and np.all(np.isfinite(kd)) and np.all(kd > 0)):
        raise ValueError(f"kp = {kp.tolist()}, kd = {kd.tolist()}; valid: finite numbers > 0")
    return np.concatenate([kp, kd, task_space_parameters(rig)])
