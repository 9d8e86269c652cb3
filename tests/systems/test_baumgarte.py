"""The truth plant's loop-closure stabilisation: the closure error obeys Baumgarte's law in closed form."""

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.flexible_loop_plant import FlexibleLoopPlant

ALPHA = 40.0  # 1/s, Baumgarte rate of this test (not the default, so that the rate must be the one passed)


def test_closure_error_decays_as_critically_damped_baumgarte(rig_params):
    """From an open loop (g0 != 0, gdot0 = 0) every closure component follows g0 (1 + a t) e^(-a t), phi included.

    Lilly-Orin with Baumgarte imposes gddot + 2 a gdot + a^2 g = 0 on g = F_1 - F_2
    exactly (gddot = J_c qddot + Jdot_c qdot), whatever the torques and the elastic
    motion; the only error is the integrator's (accuracy 1e-7, relative to |g0|).
    """
    rig = build_rig(rig_params, modes_per_link=2)
    b = DiagramBuilder()
    plant = b.AddSystem(FlexibleLoopPlant(rig, baumgarte_rate=ALPHA))
    src = b.AddSystem(ConstantVectorSource(np.array([0.3, -0.2, 0.1, 0.0, 0.2, -0.1])))
    b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
    log = LogVectorOutput(plant.GetOutputPort("closure_error"), b, 0.005)
    d = b.Build()
    own = plant.CreateDefaultContext()
    qe0 = np.zeros(rig.n_e)
    qe0[0], qe0[3 * rig.N] = 3e-3, -2e-3
    plant.set_initial_pose(own, rig.reference_pose, q_e=qe0)
    x0 = own.get_continuous_state_vector().CopyToVector()
    x0[rig.n:] = 0.0  # at rest: gdot0 = J_c qdot = 0
    x0[5] += 2e-4  # joint 6 opens the loop by 0.2 mrad: g0 has x, y and phi parts
    x0[2] -= 1e-4
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    plant.GetMyMutableContextFromRoot(ctx).SetContinuousState(x0)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-7, max_step_size=1e-3), sim)
    sim.AdvanceTo(0.15)
    data = log.FindLog(ctx)
    t, g = data.sample_times(), data.data()
    g0 = g[:, 0]
    assert np.all(np.abs(g0) > 1e-6), g0  # each of x, y, phi is open at the start
    expected = g0[:, None] * (1 + ALPHA * t) * np.exp(-ALPHA * t)
    # the integrator keeps g to its relative accuracy (1e-7) of |g0|; 1e-6 |g0| is ten times that, while a
    # wrong Baumgarte term changes g by a fraction of |g0| within 1 / a = 25 ms
    np.testing.assert_allclose(g, expected, rtol=0, atol=1e-6 * np.abs(g0).max())
