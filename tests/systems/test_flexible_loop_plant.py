"""Tests of the truth plant, FlexibleLoopPlant: conservation, linearisation, and agreement with other models."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, InputPortSelection, OutputPortSelection
from pydrake.systems.primitives import ConstantVectorSource, Linearize, LogVectorOutput

from drake_flexloop.analysis.analysis_diagram import quiet_autodiff_pow
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.control.gains import gains_from_eq56
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_variants import scale_EI
from drake_flexloop.experiments.scenario import IntegratorConfig, PlantStepperConfig, load_scenario
from drake_flexloop.systems.flexible_loop_plant import FlexibleLoopPlant
from drake_flexloop.model.task_space import task_space_mass_matrix


def _free_plant(rig, tau=None, **kw):
    b = DiagramBuilder()
    plant = b.AddSystem(FlexibleLoopPlant(rig, **kw))
    src = b.AddSystem(ConstantVectorSource(np.zeros(6) if tau is None else tau))
    b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
    return b, plant


def test_energy_conserved_unforced(rig_params):
    """Unforced and undamped from a deformed state, energy is conserved to 1e-6 over 10 s and the loop stays closed to 1e-9 m."""
    rig = build_rig(rig_params, modes_per_link=2)
    b, plant = _free_plant(rig)
    le = LogVectorOutput(plant.GetOutputPort("energy"), b, 0.05)
    lc = LogVectorOutput(plant.GetOutputPort("closure_error"), b, 0.05)
    d = b.Build()
    sim = Simulator(d)
    # runge_kutta5 at 1e-9: its local error per step makes the energy drift
    # ~1e-7 over 10 s (an energy error scales with the integration error).
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-9, max_step_size=0.01), sim)
    ctx = sim.get_mutable_context()
    qe0 = np.zeros(rig.n_e)
    qe0[0], qe0[2 * rig.N] = 0.005, -0.003  # 5 mm and -3 mm modal amplitudes, links 1 and 4
    plant.set_initial_pose(ctx, rig.reference_pose, q_e=qe0)
    sim.AdvanceTo(10.0)
    E = le.FindLog(ctx).data()[0]
    assert E[0] > 0
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    # every closure component, phi included (rad; 1e-9 rad at the 0.6 m payload is 0.6 nm)
    assert np.max(np.abs(lc.FindLog(ctx).data())) < 1e-9


@pytest.mark.parametrize("N", [2, 10])
def test_linearize_at_rest_gives_modal_frequencies(rig_params, N):
    """Drake's Linearize of the truth plant at rest has eigenvalues +/- j omega_alpha of eq. (22), to 1e-6 relative."""
    rig = build_rig(rig_params, modes_per_link=N)
    plant = FlexibleLoopPlant(rig)
    ctx = plant.CreateDefaultContext()
    plant.set_initial_pose(ctx, rig.reference_pose)
    plant.GetInputPort("tau").FixValue(ctx, np.zeros(6))
    lin = Linearize(plant, ctx, input_port_index=plant.GetInputPort("tau").get_index(),
                    output_port_index=plant.GetOutputPort("rho").get_index(), equilibrium_check_tolerance=1e-9)
    ev = np.linalg.eigvals(lin.A())
    osc = np.sort(ev.imag[ev.imag > 1e-3])
    omega = modal_analysis(rig).omega
    # the linearisation also holds the rigid modes (s = 0) and the Baumgarte
    # modes (real, s = -50); the oscillatory ones are the elastic modes
    assert osc.size == omega.size
    np.testing.assert_allclose(osc, omega, rtol=1e-6)
    assert np.max(np.abs(ev.real[np.abs(ev.imag) > 1e-3])) < 1e-6 * omega.max()


def _s1(N=2, **kw):
    """S1; with an ``integrator`` given, on the continuous truth plant (the one Drake's integrator steps)."""
    sc = apply_overrides(load_scenario("s1_torque_pulse"), modes_per_link=N)
    if "integrator" in kw:
        kw.setdefault("plant_stepper", PlantStepperConfig(time_step=0.0))
    return dataclasses.replace(sc, **kw)


def test_lilly_orin_and_null_space_trajectories_agree():
    """Over S1, Lilly-Orin (10-12) and null-space (13-18) forward dynamics give the same payload path to 1e-8."""
    # the same fixed RK3 steps for both, so only the accelerations differ
    it = IntegratorConfig(scheme="runge_kutta3", accuracy=1e-3, max_step_size=5e-4, use_error_control=False)
    a = run_scenario(_s1(integrator=it, forward_dynamics="lilly_orin"))
    b = run_scenario(_s1(integrator=it, forward_dynamics="null_space"))
    np.testing.assert_allclose(a["rho"], b["rho"], atol=1e-8)
    np.testing.assert_allclose(a["q_e"], b["q_e"], atol=1e-8)


def test_stiff_truth_plant_follows_rigid_design_plant(rig_params):
    """With EI scaled up 1e4 times the truth plant follows the rigid design plant over S1 to 2e-5 m."""
    stiff = scale_EI(rig_params, 1e4)
    rig_t = build_rig(stiff, modes_per_link=2)
    it = IntegratorConfig(scheme="runge_kutta3", accuracy=1e-6, max_step_size=0.01)
    sc_t = _s1(integrator=it)
    r_t = run_scenario(sc_t, built=build_scenario(sc_t, rig=rig_t))
    sc_r = _s1(N=0, plant="design", integrator=IntegratorConfig(scheme="runge_kutta3", accuracy=1e-8, max_step_size=0.01))
    r_r = run_scenario(sc_r)
    # 100x stiffer links deflect 1e4 times less: tip deflections ~3e-7 m (vs 3 mm);
    # the payload paths then differ by that order, far inside 2e-5 m.
    n = min(len(r_t.t), len(r_r.t))
    np.testing.assert_allclose(r_t["rho"][:n, :2], r_r["rho"][:n, :2], atol=2e-5)


def _rigid_error_rate(rig_params, sc):
    """sigma: the slowest decay rate of the rigid error dynamics the controller is designed for (eqs. 54, 56).

    After the line rho_d is constant and the rigid error obeys M e'' + D e' + K e = 0 with
    D = M_P Lambda + K_d, K = K_d Lambda (paper feedforward, M_rhorho = M_P) or
    D = M Lambda + K_d (full), M = M_rhorho(rho_end) of eq. (39).
    """
    rig0 = build_rig(rig_params, modes_per_link=0)
    M = task_space_mass_matrix(rig0, np.asarray(sc.line.end))
    M_P = np.diag(rig_params.controller.M_P)
    Lam, K_d = gains_from_eq56(rig_params.controller.M_P, sc.controller.Omega_c, sc.controller.zeta)
    D = (M_P if sc.controller.feedforward == "paper" else M) @ Lam + K_d
    K = K_d @ Lam
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    return -np.max(np.linalg.eigvals(A).real)


@pytest.mark.parametrize("feedforward", ["paper", "full"])
def test_controller_on_truth_plant_settles(rig_params, feedforward):
    """On the truth plant the line settles as its closed loop linearised at rho_end predicts, at the rigid design rate.

    Two claims. (1) The closed loop linearised at rest at rho_end (Drake's Linearize of the
    scenario's own diagram) decays at the slowest rate sigma of the rigid error dynamics the
    gains are designed for, to 10 %: the flexible modes (4 Hz and up) barely move the rigid
    poles (about 1 rad/s). A controller whose error does not settle, or grows, has a pole
    near or right of 0 and fails. (2) From the simulated state at t0 = 2 s (end of the line),
    the nonlinear run's payload pose follows that linear prediction up to the second-order
    remainder: with delta the largest excursion (phi in rad, or x-y over the payload length
    L = 0.6 m), 2 delta^2 in phi and 2 L delta^2 in x-y. A first-order difference (a wrong
    gain, a phi error that drifts) exceeds that.
    """
    # the paper's rig: its diagram's state is the plant's (no gauge amplifier states)
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth", noise=False, sensors="ideal",
                         feedforward=feedforward, model="testbed.yaml")
    built = build_scenario(sc)
    plant, d = built.plant, built.diagram

    def rest_state(rho):
        own = plant.CreateDefaultContext()  # a context of its own, so the plant's context is the root
        plant.set_initial_pose(own, np.asarray(rho, dtype=float))
        return own.get_continuous_state_vector().CopyToVector()

    rho_end = np.asarray(sc.line.end)
    lctx = d.CreateDefaultContext()
    lctx.SetTime(sc.duration)  # past the line: rho_d = rho_end, rates zero
    xbar = rest_state(rho_end)
    plant.GetMyMutableContextFromRoot(lctx).SetContinuousState(xbar)
    with quiet_autodiff_pow():
        A = Linearize(d, lctx, input_port_index=InputPortSelection.kNoInput,
                      output_port_index=OutputPortSelection.kNoOutput, equilibrium_check_tolerance=1e-8).A()
    sigma = _rigid_error_rate(rig_params, sc)
    slowest = -np.max(np.linalg.eigvals(A).real)
    assert abs(slowest - sigma) < 0.1 * sigma, (slowest, sigma)

    sim = Simulator(d)
    ApplySimulatorConfig(sc.integrator.simulator_config(), sim)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    pc.SetContinuousState(rest_state(sc.line.start))
    sim.Initialize()
    t0 = sc.line.duration
    sim.AdvanceTo(t0)
    x0 = pc.get_continuous_state_vector().CopyToVector()
    out = plant.CreateDefaultContext()
    plant.GetInputPort("tau").FixValue(out, np.zeros(6))

    def rho(x):
        out.SetContinuousState(x)
        return plant.GetOutputPort("rho").Eval(out).copy()

    err, dev = [], []
    for t in np.linspace(t0, sc.duration, 9)[1:]:
        sim.AdvanceTo(t)
        x = pc.get_continuous_state_vector().CopyToVector()
        x_lin = xbar + scipy.linalg.expm(A * (t - t0)) @ (x0 - xbar)
        err.append(rho(x) - rho_end)
        dev.append(rho(x) - rho(x_lin))
    err, dev = np.array(err), np.array(dev)
    L = 0.6  # m, payload length (joint 3 to joint 4, Table 1: 0.598 m)
    delta = max(np.abs(err[:, 2]).max(), np.hypot(err[:, 0], err[:, 1]).max() / L, np.abs(x0 - xbar)[:6].max())
    assert np.abs(dev[:, 2]).max() < 2 * delta**2, (feedforward, dev, delta)
    assert np.hypot(dev[:, 0], dev[:, 1]).max() < 2 * L * delta**2, (feedforward, dev, delta)
