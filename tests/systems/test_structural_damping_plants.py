"""Structural damping in the plants (docs/model.md section 11).

* the truth plant's power balance with Rayleigh and per-mode damping:
  dE/dt = tau^T thetadot - qdot_e^T D qdot_e (the set-up of test_power_balance.py);
* Linearize of the design plant (and the truth plant) at the reference pose: each elastic
  eigenvalue pair has the prescribed damping ratio and frequency omega sqrt(1 - zeta^2);
* the default (model none) leaves a run bit-identical to the zero-damping code path
  (D = np.zeros, as modal_damping_matrix(rig, 0) gave before the damping models).
"""

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Integrator, Linearize

from drake_flexloop.experiments import simulation
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.model.modal import modal_analysis, modal_damping_ratios, structural_damping_matrix
from drake_flexloop.model.params import StructuralDamping
from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems import flexible_loop_plant, flexible_modes
from drake_flexloop.systems.assembly import add_plant
from drake_flexloop.systems.design_plant import DesignPlant
from drake_flexloop.systems.flexible_loop_plant import FlexibleLoopPlant

TAU = np.array([0.6, -0.4, 0.25, 0.15, -0.5, 0.35])  # N m, a fixed torque on every joint (test_power_balance.py's)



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
        out.SetFromVector([self._tau @ x[n:n + 6] - x[n + 6:] @ self._D @ x[n + 6:]])


RAYLEIGH = StructuralDamping(model="rayleigh", rayleigh_alpha=3.0, rayleigh_beta=4.0e-5)  # 1/s, s
PER_MODE = StructuralDamping(model="per_mode", ratios=(0.01, 0.03, 0.05))


@pytest.mark.parametrize("damping", [RAYLEIGH, PER_MODE], ids=["rayleigh", "per_mode"])
def test_truth_plant_power_balance_with_damping(rig_params, damping):
    """E(T) - E(0) = int (tau^T thetadot - qdot_e^T D qdot_e) dt, D the plant's own Rayleigh/per-mode matrix."""
    N, T = 2, 0.1
    rig = build_rig(rig_params, modes_per_link=N)
    D = structural_damping_matrix(rig, damping)
    b = DiagramBuilder()
    plant = add_plant(b, rig, "truth", damping=damping)
    np.testing.assert_array_equal(plant.parameters.damping_matrix, D)
    src = b.AddSystem(ConstantVectorSource(TAU))
    b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
    sup = b.AddSystem(_Supply(rig.n, TAU, D))
    b.Connect(plant.GetOutputPort("state"), sup.get_input_port(0))
    work = b.AddSystem(Integrator(1))
    b.Connect(sup.get_output_port(0), work.get_input_port(0))
    d = b.Build()
    own = plant.CreateDefaultContext()
    qe0 = np.zeros(rig.n_e)
    qe0[0], qe0[2 * N] = 4e-3, -2e-3  # m
    qed0 = np.zeros(rig.n_e)
    qed0[N] = 0.05  # m/s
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
    assert abs(dE) > 1e-2 * E0 and abs(W) > 1e-2 * E0 and dissipated > 1e-3 * E0
    # the tolerance of test_power_balance.py: 100 x the integrator accuracy, 1 % of the damping work
    scale = max(E0, abs(dE), abs(W))
    assert abs(dE - W) < 1e-5 * scale, (dE, W, E0, dissipated)


def _expected_zeta(d, omega):
    """The prescribed ratios, written out independently of the package (docs/model.md section 11)."""
    if d.model == "rayleigh":
        return 0.5 * (d.rayleigh_alpha / omega + d.rayleigh_beta * omega)
    if d.model == "per_mode":
        return np.array([d.ratios[min(k, len(d.ratios) - 1)] for k in range(omega.size)])
    return np.full(omega.size, d.ratio)


def _elastic_eigenvalues(A, n_modes):
    """The n_modes upper-half-plane eigenvalues of A with the largest |lambda| (elastic modes), by |lambda|."""
    ev = np.linalg.eigvals(A)
    up = ev[ev.imag > 1.0]
    up = up[np.argsort(np.abs(up))]
    assert up.size == n_modes, (up.size, n_modes)
    return up


@pytest.mark.parametrize("damping", [RAYLEIGH, PER_MODE, StructuralDamping("ratio", ratio=0.02)],
                         ids=["rayleigh", "per_mode", "ratio"])
def test_design_plant_linearises_to_the_prescribed_damping_ratios(rig_params, damping):
    """Linearize(DesignPlant): lambda = -zeta omega +- j omega sqrt(1 - zeta^2), zeta of the description."""
    rig = build_rig(rig_params, modes_per_link=2)
    b = DiagramBuilder()
    plant = b.AddSystem(DesignPlant(rig, damping=damping))
    b.ExportInput(plant.GetInputPort("tau"), "tau")
    b.ExportOutput(plant.GetOutputPort("rho"), "rho")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    plant.set_initial_pose(ctx, rig.reference_pose)
    d.get_input_port(0).FixValue(ctx, np.zeros(6))
    lin = Linearize(d, ctx, equilibrium_check_tolerance=1e-9)
    omega = modal_analysis(rig).omega
    zeta = _expected_zeta(damping, omega)
    np.testing.assert_allclose(modal_damping_ratios(damping, omega), zeta, rtol=1e-14)
    lam = _elastic_eigenvalues(lin.A(), omega.size)
    np.testing.assert_allclose(np.abs(lam), omega, rtol=1e-8)  # |lambda| = omega
    np.testing.assert_allclose(-lam.real / np.abs(lam), zeta, rtol=1e-7)


def test_truth_plant_linearises_to_the_prescribed_damping_ratios(rig_params):
    """Linearize(FlexibleLoopPlant) (AutoDiffXd, numpy reference): the same modal damping ratios."""
    rig = build_rig(rig_params, modes_per_link=2)
    plant = FlexibleLoopPlant(rig, damping=RAYLEIGH)
    ctx = plant.CreateDefaultContext()
    plant.set_initial_pose(ctx, rig.reference_pose)
    plant.get_input_port(0).FixValue(ctx, np.zeros(6))
    lin = Linearize(plant, ctx, equilibrium_check_tolerance=1e-9)
    omega = modal_analysis(rig).omega
    lam = _elastic_eigenvalues(lin.A(), omega.size)
    np.testing.assert_allclose(np.abs(lam), omega, rtol=1e-6)
    np.testing.assert_allclose(-lam.real / np.abs(lam), _expected_zeta(RAYLEIGH, omega), rtol=1e-5)


def _zero_damping(rig, damping=None, rho=None, *, modes=None):
    """The code path before the damping models: D = np.zeros (modal_damping_matrix(rig, 0))."""
    return np.zeros((rig.n_e, rig.n_e))


def _same_run(a, b):
    assert a.t.shape == b.t.shape and np.array_equal(a.t, b.t)
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name]), name
    skip = {"wall_time_s", "realtime_factor", "build_time_s", "compile_time_s"}
    sa = {k: v for k, v in a.summary.items() if k not in skip}
    sb = {k: v for k, v in b.summary.items() if k not in skip}
    assert sa == sb


@pytest.mark.parametrize("name, plant, duration", [("s1_torque_pulse", "truth", 0.7),
                                                   ("x_translation_c050", "design", 0.3)])
def test_default_none_is_bit_identical_to_zero_damping(monkeypatch, name, plant, duration):
    """The paper's model file (damping none) runs bit for bit as the zero-damping code path."""
    sc = simulation.apply_overrides(load_scenario(name), plant=plant, duration=duration, model="testbed.yaml")
    rig = simulation.scenario_rig(sc)
    assert rig.params.flexibility.structural_damping().model == "none"
    new = simulation.run_scenario(sc)
    monkeypatch.setattr(flexible_loop_plant, "structural_damping_matrix", _zero_damping)
    monkeypatch.setattr(flexible_modes, "structural_damping_matrix", _zero_damping)
    old = simulation.run_scenario(sc)
    _same_run(new, old)


def test_scenario_ratio_override_reaches_the_plant(rig_params):
    """A scenario's modal_damping_ratio is the constant ratio in the built plant (replacing the file's model)."""
    import dataclasses

    sc = dataclasses.replace(load_scenario("s1_torque_pulse"), modal_damping_ratio=0.02)
    built = simulation.build_scenario(sc)
    rig = built.rig
    assert rig.params.flexibility.structural_damping() == StructuralDamping("ratio", ratio=0.02)
    np.testing.assert_array_equal(built.plant.parameters.damping_matrix, structural_damping_matrix(rig, 0.02))
