"""Tests of drake_flexloop.model.dynamics_kernel: the compiled kernel equals the numpy reference."""

import numpy as np
import pytest

from drake_flexloop.model import dynamics as dyn
from drake_flexloop.model.dynamics_kernel import FastDynamics
from drake_flexloop.model.modal import reference_configuration
from drake_flexloop.model.rig import build_rig


@pytest.mark.parametrize("N", [0, 1, 3])
def test_kernel_matches_numpy_lilly_orin(rig_params, N):
    """qddot, lambda, g and gdot of the compiled kernel equal dynamics.forward_dynamics_lilly_orin."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(20 + N)
    damping = np.diag(rng.uniform(0, 0.1, rig.n_e))
    fd = FastDynamics(rig, baumgarte_rate=30.0, damping=damping)
    for _ in range(3):
        q = reference_configuration(rig, [-0.3 + 0.1 * rng.uniform(-1, 1), 0.75, 0.1 * rng.uniform(-1, 1)])
        q[:6] += 0.01 * rng.standard_normal(6)  # off the constraint manifold: Baumgarte acts
        q[6:] = 0.01 * rng.standard_normal(rig.n_e)
        qdot = rng.standard_normal(rig.n)
        tau = rng.standard_normal(6)
        qdd, lam, g, gdot = fd.accel(q, qdot, tau)
        ref = dyn.forward_dynamics_lilly_orin(rig, q, qdot, tau, baumgarte_rate=30.0, damping=damping)
        # Same arithmetic in another order: round-off amplified by cond(M) (~1e6).
        np.testing.assert_allclose(qdd, ref.qddot, atol=1e-9 * np.max(np.abs(ref.qddot)))
        np.testing.assert_allclose(lam, ref.lam, atol=1e-9 * np.max(np.abs(ref.lam)))
        np.testing.assert_allclose(g, ref.g, atol=1e-14)
        np.testing.assert_allclose(gdot, ref.gdot, atol=1e-12)


def test_negative_baumgarte_rate_raises(rig_params):
    """A negative Baumgarte rate is rejected with a message naming it."""
    with pytest.raises(ValueError, match="baumgarte_rate"):
        FastDynamics(build_rig(rig_params, modes_per_link=1), baumgarte_rate=-1.0)


@pytest.mark.parametrize("N", [1, 3])
def test_compiled_energy_matches_numpy(rig_params, N):
    """FastDynamics.energy is dynamics' 1/2 qdot^T M qdot + 1/2 q_e^T K_ee q_e: the same sums in another order
    (round-off, 1e-12 relative)."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(40 + N)
    fd = FastDynamics(rig)
    for _ in range(3):
        q = reference_configuration(rig, [-0.3, 0.75, 0.1 * rng.uniform(-1, 1)])
        q[6:] = 0.01 * rng.standard_normal(rig.n_e)
        qdot = rng.standard_normal(rig.n)
        ref = dyn.kinetic_energy(rig, q, qdot) + dyn.potential_energy(rig, q)
        assert dyn.potential_energy(rig, q) > 1e-6 * ref  # the elastic term counts
        assert fd.energy(q, qdot) == pytest.approx(ref, rel=1e-12)
