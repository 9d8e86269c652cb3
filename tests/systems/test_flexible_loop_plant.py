"""Tests of the truth plant, FlexibleLoopPlant: conservation, linearisation, and agreement with other models."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize, LogVectorOutput

from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.control.gains import gains_from_eq56
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.params import scale_EI
from drake_flexloop.model.rig import build_rig
from drake_flexloop.experiments.scenario import IntegratorConfig, load_scenario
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
    assert np.max(np.abs(lc.FindLog(ctx).data()[:2])) < 1e-9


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
    sc = apply_overrides(load_scenario("s1_torque_pulse"), modes_per_link=N)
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


@pytest.mark.parametrize("feedforward", ["paper", "full"])
def test_controller_on_truth_plant_settles(rig_params, feedforward):
    """On the truth plant the line (C1 = 0.5, noise-free) settles after 2 s as fast as the rigid closed loop allows.

    After t0 = 2 s rho_d is constant and the rigid error obeys the linear
    system M e'' + (M_P Lambda + K_d) e' + K_d Lambda e = 0 (paper
    feedforward, M_rhorho approximated by M_P) or M (e'' + Lambda e') +
    K_d (e' + Lambda e) = 0 (full), with M = M_rhorho(rho_end) of eq. (39)
    coupling the axes. Its slowest decay rate sigma comes from the eigenvalues
    of that system. Each mode obeys |e(t0 + T)| <= exp(-sigma T) (|e0| +
    |edot0 + sigma e0| T), so we require the final error, per axis, below 1.5
    times that bound with e0, edot0 from the run at t0: the factor covers the
    mixing of the axes' modes and the elastic residual. A controller that
    does not settle fails.
    """
    # Ideal sensors: with the 1 ms quantised encoders the run is chaotic at
    # round-off level (a 1e-15 m change of the start pose moves the RMS error
    # by tens of per cent, docs/design.md), so a bound on it would test luck.
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth", sensors="ideal", feedforward=feedforward)
    r = run_scenario(sc)
    rig0 = build_rig(rig_params, modes_per_link=0)
    M = task_space_mass_matrix(rig0, np.asarray(sc.line.end))
    M_P = np.diag(rig_params.controller.M_P)
    Lam, K_d = gains_from_eq56(rig_params.controller.M_P, sc.controller.Omega_c, sc.controller.zeta)
    if feedforward == "paper":
        D, K = M_P @ Lam + K_d, K_d @ Lam
    else:
        D, K = M @ Lam + K_d, K_d @ Lam
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    sigma = -np.max(np.linalg.eigvals(A).real)
    assert sigma > 0
    t0 = sc.line.duration
    T = sc.duration - t0
    err = r["rho"] - r["rho_d"]
    k0 = int(np.argmin(np.abs(r.t - t0)))
    e0 = err[k0]
    edot0 = (err[k0 + 1] - err[k0 - 1]) / (r.t[k0 + 1] - r.t[k0 - 1])
    for ax in (slice(0, 2), slice(2, 3)):
        e_a, ed_a = np.linalg.norm(e0[ax]), np.linalg.norm(edot0[ax] + sigma * e0[ax])
        bound = 1.5 * np.exp(-sigma * T) * (e_a + ed_a * T)
        assert np.linalg.norm(err[-1, ax]) < bound, (feedforward, ax, err[-1], bound, sigma)
