"""The compiled SDIRK stepper of the truth plant (model/implicit_stepper.py), called directly."""

import numpy as np
import pytest

from drake_flexloop.model import implicit_stepper as st
from drake_flexloop.model.dynamics_kernel import FastDynamics
from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import load_rig


@pytest.fixture(scope="module")
def fast_rest():
    rig = build_rig(load_rig(), modes_per_link=4, basis="legendre")
    fast = FastDynamics(rig, baumgarte_rate=50.0, damping=np.zeros((rig.n_e, rig.n_e)))
    q = np.zeros(rig.n)
    q[:6] = rigid_inverse_kinematics(rig, rig.reference_pose)
    return fast, q


def _march(fast, q, *, carry: bool, steps: int = 12):
    """``steps`` intervals of 1 ms or 0.5 ms under changing torques, the Jacobian carried (as the plant does,
    renewed every 5)."""
    n = len(q)
    Jq, Jv = np.empty((n, n)), np.empty((n, n))
    c = st.StepperCarry.empty(n)
    x_q, x_v, h, eta = q.copy(), np.zeros(n), 1e-3, 1.0
    rng = np.random.default_rng(3)
    factors = []
    for k in range(steps):
        tau = rng.normal(scale=2.0, size=6)
        jac = (Jq, Jv, k % 5 != 0) + ((c,) if carry else ())
        H = 5e-4 if k % 3 == 2 else 1e-3
        x_q, x_v, h, eta, *_ = st.integrate_interval(fast, x_q, x_v, tau, H, min(h, H), rtol=1e-2, atol=1e-2,
                                                     eta=eta, jacobian=jac)
        factors.append(c.h_lu[0])
    return x_q, x_v, factors


def test_carried_factors_change_the_cost_not_the_answer(fast_rest):
    """Reusing the iteration matrix's LU factors across calls gives the same state bit for bit.

    The factors are those of the same Jacobian and step size, so every
    Newton iterate is the same; factors used for another step size (the
    0.5 ms intervals) change the iterates and the state, which the
    equality catches.
    """
    fast, q = fast_rest
    q1, v1, _ = _march(fast, q, carry=False)
    q2, v2, hs = _march(fast, q, carry=True)
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(v1, v2)
    assert 1e-3 in hs and 5e-4 in hs  # factors were kept for both lengths


def test_torque_lag_is_the_exact_first_order_solution():
    """lagged_torque: u + (tau0 - u) exp(-t/T): tau0 at t = 0, 1 - 1/e of the way at T, u as t grows."""
    u, tau0, T = np.array([1.0, -2.0, 0, 0, 0, 3.0]), np.zeros(6), 1e-3
    np.testing.assert_array_equal(st.lagged_torque(u, tau0, T, 0.0), tau0)
    np.testing.assert_allclose(st.lagged_torque(u, tau0, T, T), u * (1.0 - np.exp(-1.0)), rtol=1e-15)
    np.testing.assert_allclose(st.lagged_torque(u, tau0, T, 50 * T), u, rtol=0, atol=1e-15 * 3)
