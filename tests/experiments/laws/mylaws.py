"""Laws for tests/experiments/test_own_law.py: bad ones the loader must refuse, and two that run.

A fixed file (not one written per test), so that numba's cache holds the loops compiled for the laws that run.
"""

import numpy as np

from drake_flexloop.model.kernels import kernel


def two_args(t, out):
    """Refused: two arguments where the law signature has ten."""
    out[3] = 1.0


def not_numba(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out):
    """Refused: a dict and a str added to a number, which numba cannot compile."""
    out[3] = {"a": 1}["a"] + "x"


def no_torque(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out):
    """Refused: writes tau_hat only, no joint torque."""
    out[0] = 1.0


def ok(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out):
    """Joint rate damping tau = -k theta_dot, a plain function (compiled on load), params = [k]."""
    for i in range(6):
        out[3 + i] = -params[0] * theta_dot[i]


integral_pd_STATE_SIZE = 6


@kernel
def integral_pd(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out):
    """A PID on the joints about the angles params[4:10]; its integral is the law's own state, one step per sample."""
    kp, ki, kd, T = params[0], params[1], params[2], params[3]
    for i in range(6):
        e = params[4 + i] - theta[i]
        state[i] = state[i] + T * e
        out[3 + i] = kp * e + ki * state[i] - kd * theta_dot[i]


def integral_pd_parameters(rig, kp=200.0, ki=400.0, kd=3.0, theta0=(0.0,) * 6):
    """[K_p, K_i, K_d, the sample period, theta0 (6)]."""
    return np.concatenate([[kp, ki, kd, rig.params.sensors.sample_period], np.asarray(theta0, dtype=float)])
