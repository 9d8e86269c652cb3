"""Power balance of the truth plant: dE/dt = tau^T thetadot - qdot_e^T D qdot_e, with torque and modal damping.

E is the plant's own ``energy`` output (kinetic + elastic); the right-hand side is integrated
alongside the plant by a Drake Integrator, from the plant's state and the known torque, so the
two sides share nothing but the state trajectory.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.flexible_loop_plant import FlexibleLoopPlant, modal_damping_matrix

TAU = np.array([0.6, -0.4, 0.25, 0.15, -0.5, 0.35])  # N m, a fixed torque on every joint
ZETA = 0.05  # modal damping ratio


class _Supply(LeafSystem):
    """p = tau^T thetadot - qdot_e^T D qdot_e from the plant's state [q, qdot] (W)."""

    def __init__(self, n, tau, D):
        super().__init__()
        self._n, self._tau, self._D = n, np.asarray(tau, float), np.asarray(D, float)
        self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("power", 1, self._calc)

    def _calc(self, context, out: BasicVector):
        x = self.get_input_port(0).Eval(context)
        n = self._n
        thd, qed = x[n:n + 6], x[n + 6:]
        out.SetFromVector([self._tau @ thd - qed @ self._D @ qed])


@pytest.mark.parametrize("N, T", [(2, 0.1), (10, 0.01)])
def test_energy_rate_equals_torque_power_minus_damping(rig_params, N, T):
    """Over a run with constant torque and modal damping, E(T) - E(0) = int (tau^T thetadot - qdot_e^T D qdot_e) dt."""
    rig = build_rig(rig_params, modes_per_link=N)
    D = modal_damping_matrix(rig, ZETA)
    # D is the damping the plant applies: symmetric PSD, diagonal 2 zeta omega in the mass-normalised modes
    np.testing.assert_allclose(D, D.T, atol=1e-12 * np.abs(D).max())
    b = DiagramBuilder()
    plant = b.AddSystem(FlexibleLoopPlant(rig, damping_ratio=ZETA))
    src = b.AddSystem(ConstantVectorSource(TAU))
    b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
    sup = b.AddSystem(_Supply(rig.n, TAU, D))
    b.Connect(plant.GetOutputPort("state"), sup.get_input_port(0))
    work = b.AddSystem(Integrator(1))
    b.Connect(sup.get_output_port(0), work.get_input_port(0))
    d = b.Build()
    # the initial state from a plant context of its own (that context is its own root)
    own = plant.CreateDefaultContext()
    qe0 = np.zeros(rig.n_e)
    qe0[0], qe0[2 * N] = 4e-3, -2e-3  # mm-size deflections of links 1 and 4 (m)
    qed0 = np.zeros(rig.n_e)
    qed0[N] = 0.05  # link 2's first shape function moving at 5 cm/s
    plant.set_initial_pose(own, rig.reference_pose, q_e=qe0, q_e_dot=qed0)
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    pc.SetContinuousState(own.get_continuous_state_vector().CopyToVector())
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-7, max_step_size=1e-3), sim)
    E0 = plant.GetOutputPort("energy").Eval(pc)[0]
    sim.AdvanceTo(T)
    E1 = plant.GetOutputPort("energy").Eval(pc)[0]
    W = work.get_output_port(0).Eval(work.GetMyContextFromRoot(ctx))[0]
    dE = E1 - E0
    x = pc.get_continuous_state_vector().CopyToVector()
    n = rig.n
    dissipated = abs(x[n + 6:] @ D @ x[n + 6:]) * T
    # Both sides, and the damping part, must move well beyond the tolerance for the check to mean anything.
    assert abs(dE) > 1e-2 * E0 and abs(W) > 1e-2 * E0 and dissipated > 1e-3 * E0
    # The constraint force does no work on the closed loop (J_c qdot = 0 up to the integrator's
    # drift, which Baumgarte removes); what is left is the integration error of E and of W, each
    # of order the integrator's relative accuracy (1e-7) times the energy scale: the tolerance is
    # 100 times that, and still 1 % of the damping work, which a wrong damping term would miss by.
    scale = max(E0, abs(dE), abs(W))
    assert abs(dE - W) < 1e-5 * scale, (dE, W, E0, dissipated)
