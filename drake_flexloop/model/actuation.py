"""The joints' actuation: the motors' torque loop and the joint friction, one kernel per equation.

docs/model.md sections 15 and 16. Per joint n:

* the saturation of the command, ``u_n = clip(tau_command_n, -limit_n, limit_n)``
  (:func:`torque_saturation`; a limit of ``inf`` passes the command unchanged);
* the torque loop's first-order lag, ``T dtau_n/dt = u_n - tau_n``
  (:func:`torque_lag_rate`), and its exact solution under a held command,
  ``tau(t) = u + (tau(0) - u) exp(-t / T)`` (:func:`lagged_torque_into`, the
  form the discrete truth plant integrates);
* the friction torque, ``tau_f,n = -b_n thetadot_n - F_c,n tanh(thetadot_n / v_s)``
  (:func:`friction_torque_into`).

Each is a :func:`~drake_flexloop.model.kernels.kernel`: the float Drake
blocks (:class:`~drake_flexloop.systems.actuators.TorqueActuators`,
:class:`~drake_flexloop.systems.joint_friction.JointFriction`), the
discrete truth plant and the compiled closed loop call the compiled form; the
AutoDiffXd blocks call :func:`~drake_flexloop.model.kernels.generic` of the
same function (a clipped entry is then the constant bound, zero gradient; an
unclipped one passes its gradient; ``np.tanh`` is AutoDiffXd's own).
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kernels import kernel

__all__ = ["torque_saturation", "torque_lag_rate", "lagged_torque_into", "friction_torque_into"]


@kernel
def torque_saturation(tau_command, limit, out):
    """u = clip(tau_command, -limit, limit) (N m, per joint) into ``out`` (docs/model.md section 15): the
    amplifiers' current limit. A limit of inf passes the command unchanged (NaN passes as NaN, as np.clip's);
    a clipped entry is the bound itself (a constant: zero gradient on AutoDiffXd)."""
    for i in range(tau_command.shape[0]):
        c = tau_command[i]
        if c > limit[i]:
            out[i] = limit[i]
        elif c < -limit[i]:
            out[i] = -limit[i]
        else:
            out[i] = c


@kernel
def torque_lag_rate(u, tau, time_constant, out):
    """dtau/dt = (u - tau) / T (N m/s) of the torque loop's first-order lag ``T dtau/dt = u - tau`` into
    ``out`` (docs/model.md section 15): ``u`` the (saturated) command, ``tau`` the torque reaching the joints,
    ``time_constant`` T = 1 / (2 pi f_bw) s."""
    for i in range(u.shape[0]):
        out[i] = (u[i] - tau[i]) / time_constant


@kernel
def lagged_torque_into(out, tau, tau_m0, inv_tc, t):
    """out = tau + (tau_m0 - tau) exp(-t / T) (N m; inv_tc = 1 / T in 1/s): the exact solution of the torque
    loop's lag ``T dtau_m/dt = tau - tau_m`` (:func:`torque_lag_rate`) under the held command ``tau``, t s after
    tau_m0 (docs/model.md section 15)."""
    decay = np.exp(-inv_tc * t)
    for r in range(tau.shape[0]):
        out[r] = tau[r] + (tau_m0[r] - tau[r]) * decay


@kernel
def friction_torque_into(theta_dot, viscous, coulomb, velocity_scale, out):
    """tau_f = -b thetadot - F_c tanh(thetadot / v_s) (N m, per joint) into ``out`` (docs/model.md section 16):
    ``theta_dot`` the joint rates (rad/s), ``viscous`` b (N m s/rad), ``coulomb`` F_c (N m),
    ``velocity_scale`` v_s (rad/s)."""
    for i in range(theta_dot.shape[0]):
        out[i] = -viscous[i] * theta_dot[i] - coulomb[i] * np.tanh(theta_dot[i] / velocity_scale)
