"""Tests of the Drake diagram: the design plant's systems, and closed-loop runs of the paper's line."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Linearize

from drake_flexloop.model import dynamics as dyn
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.model.dynamics_kernel import rest_arm_jacobians
from drake_flexloop.model.kinematics import (arm_jacobians, constraint_jacobian, rigid_forward_kinematics,
                                            rigid_inverse_kinematics)
from drake_flexloop.model.modal import modal_analysis, reference_configuration
from drake_flexloop.model.rig import build_rig
from drake_flexloop.experiments.scenario import IntegratorConfig, load_scenario, load_scenario_from_string
from drake_flexloop.systems.design_plant import DesignPlant
from drake_flexloop.systems.flexible_modes import FlexibleModes
from drake_flexloop.systems.rigid_loop_plant import RigidLoopPlant


@pytest.fixture(scope="module")
def line():
    return load_scenario("x_translation_c050")


def _short(sc, duration=0.6, **kw):
    """A shorter, noise-free copy of a scenario (fast tests)."""
    return apply_overrides(sc, duration=duration, **kw)


# ---------------------------------------------------------------------------
# Systems with fixed inputs
# ---------------------------------------------------------------------------


def test_rigid_loop_plant_matches_null_space_dynamics(rig_params):
    """The MultibodyPlant loop's accelerations equal the null-space forward dynamics (13-18) of the rigid rig."""
    rig0 = build_rig(rig_params, modes_per_link=0)
    rl = RigidLoopPlant(rig0, baumgarte_rate=0.0)
    ctx = rl.CreateDefaultContext()
    rng = np.random.default_rng(30)
    q = reference_configuration(rig0, [-0.2, 0.75, 0.1])
    Jc = dyn.open_chain_terms(rig0, q).J_c
    qd = dyn.null_space_basis(rig0, Jc) @ rng.standard_normal(3)
    tau = rng.standard_normal(6)
    rl.set_configuration(ctx, q, qd)
    rl.GetInputPort("tau").FixValue(ctx, tau)
    xdot = rl.EvalTimeDerivatives(ctx).CopyToVector()
    ref = dyn.forward_dynamics_null_space(rig0, q, qd, tau).qddot
    # Two independent routes (Drake's articulated dynamics + Lilly-Orin vs the
    # null-space projection of the numpy model); B6's inertia cannot move.
    np.testing.assert_allclose(xdot[:6], qd, atol=0)
    np.testing.assert_allclose(xdot[6:], ref, atol=1e-9 * np.max(np.abs(ref)))


def test_rigid_loop_outputs(rig_params):
    """RigidLoopPlant reports the payload pose of the kinematics and a zero closure error on the loop."""
    rig0 = build_rig(rig_params, modes_per_link=0)
    rl = RigidLoopPlant(rig0)
    ctx = rl.CreateDefaultContext()
    rho = np.array([-0.25, 0.7, 0.05])
    rl.set_configuration(ctx, rigid_inverse_kinematics(rig0, rho))
    rl.GetInputPort("tau").FixValue(ctx, np.zeros(6))
    np.testing.assert_allclose(rl.GetOutputPort("rho").Eval(ctx), rho, atol=1e-12)
    assert np.max(np.abs(rl.GetOutputPort("closure_error").Eval(ctx))) < 1e-12


def test_flexible_modes_derivatives_match_eq46(rig_params):
    """FlexibleModes' qddot_e equals Mhat_ee^-1 (-J_ie^T J_itheta^-T tau_i - K_ee q_e) with Mhat_ee of (40)."""
    rig = build_rig(rig_params, modes_per_link=2)
    fm = FlexibleModes(rig)
    ctx = fm.CreateDefaultContext()
    rng = np.random.default_rng(31)
    theta = reference_configuration(rig, [-0.2, 0.8, 0.0])[:6]
    tau = rng.standard_normal(6)
    x = 1e-3 * rng.standard_normal(2 * rig.n_e)
    ctx.SetContinuousState(x)
    fm.GetInputPort("tau").FixValue(ctx, tau)
    fm.GetInputPort("theta_rigid").FixValue(ctx, theta)
    fm.GetInputPort("theta_dot_rigid").FixValue(ctx, np.zeros(6))
    xdot = fm.EvalTimeDerivatives(ctx).CopyToVector()
    q = np.r_[theta, np.zeros(rig.n_e)]
    J = arm_jacobians(rig, q)
    N2 = 2 * rig.N
    f = -np.r_[J["J_1e"].T @ np.linalg.solve(J["J_1theta"].T, tau[:3]), J["J_2e"].T @ np.linalg.solve(J["J_2theta"].T, tau[3:])]
    Mh = modal_analysis(rig).M_ee_hat  # "reference" option: at the rig's reference pose
    expected = np.linalg.solve(Mh, f - rig.K_ee @ x[: rig.n_e])
    np.testing.assert_allclose(xdot[: rig.n_e], x[rig.n_e:], atol=0)
    np.testing.assert_allclose(xdot[rig.n_e:], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # encoder angles: theta_rigid - J_itheta^-1 J_ie q_ie
    th = fm.GetOutputPort("theta").Eval(ctx)
    qe = x[: rig.n_e]
    corr = np.r_[np.linalg.solve(J["J_1theta"], J["J_1e"] @ qe[:N2]), np.linalg.solve(J["J_2theta"], J["J_2e"] @ qe[N2:])]
    np.testing.assert_allclose(th, theta - corr, atol=1e-14)


def test_fast_rigid_jacobians_match_the_chain(rig_params):
    """The compiled rigid-configuration Jacobians (the arm kernels from the link tips) equal the blocks
    [J_1theta, -J_2theta, J_1e, -J_2e] of the cut chain's constraint Jacobian (eq. 14) at q_e = 0."""
    rig = build_rig(rig_params, modes_per_link=3)
    q = reference_configuration(rig, [-0.1, 0.65, -0.1])
    Jc = constraint_jacobian(rig, q)
    sl = rig.slices()
    F = rest_arm_jacobians(rig, q[:6])
    chain = (Jc[:, sl["theta1"]], Jc[:, sl["q1e"]], -Jc[:, sl["theta2"]], -Jc[:, sl["q2e"]])
    for a, b in zip(chain, F):
        np.testing.assert_allclose(b, a, atol=1e-13)


def test_design_plant_converts_and_linearizes(rig_params):
    """Every system of the design plant converts to AutoDiffXd, and Linearize at rest succeeds."""
    rig = build_rig(rig_params, modes_per_link=2)
    b = DiagramBuilder()
    plant = b.AddSystem(DesignPlant(rig))
    b.ExportInput(plant.GetInputPort("tau"), "tau")
    b.ExportOutput(plant.GetOutputPort("rho"), "rho")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    plant.set_initial_pose(ctx, rig.reference_pose)
    d.get_input_port(0).FixValue(ctx, np.zeros(6))
    lin = Linearize(d, ctx, equilibrium_check_tolerance=1e-9)
    assert lin.A().shape == (12 + 2 * rig.n_e, 12 + 2 * rig.n_e)
    assert np.all(np.isfinite(lin.A()))
    # the flexible part's eigenvalues are +/- j omega of (K_ee, Mhat_ee): eq. (22)
    ev = np.linalg.eigvals(lin.A())
    omega = np.sort(np.abs(ev.imag[ev.imag > 1.0]))
    np.testing.assert_allclose(omega, modal_analysis(rig).omega, rtol=1e-8)


# ---------------------------------------------------------------------------
# Closed-loop runs
# ---------------------------------------------------------------------------


def test_rigid_loop_stays_closed_through_the_line(line):
    """Through the line manoeuvre the loop-closure error stays below 1e-8 m."""
    r = run_scenario(_short(line, duration=2.0, noise=False))
    assert r.summary["closure_error_max_m"] < 1e-8


def test_torques_split_as_C1_C2(line):
    """Each arm's task-space wrench J_itheta^-T tau_i equals C_i tau_hat (eq. 28)."""
    sc = _short(line, duration=0.3, sensors="ideal", C1=0.3)
    r = run_scenario(sc)
    rig = r.rig
    theta, tau, tau_hat = r["theta"], r["tau"], r["tau_hat"]
    for k in range(0, len(r.t), 7):
        J1, _, J2, _ = rest_arm_jacobians(rig, theta[k])
        w1 = np.linalg.solve(J1.T, tau[k, :3])
        w2 = np.linalg.solve(J2.T, tau[k, 3:])
        # the controller uses the same ideal encoder angles: exact to round-off
        np.testing.assert_allclose(w1, 0.3 * tau_hat[k], atol=1e-9 * max(1.0, np.abs(tau_hat[k]).max()))
        np.testing.assert_allclose(w2, 0.7 * tau_hat[k], atol=1e-9 * max(1.0, np.abs(tau_hat[k]).max()))


def test_same_seed_same_logs(line):
    """With the same seed the logs are bit-identical; a different seed changes them."""
    sc = _short(line, duration=0.15)
    a = run_scenario(sc)
    b = run_scenario(sc)
    c = run_scenario(dataclasses.replace(sc, seed=sc.seed + 1))
    for name in ("rho", "tau", "theta_meas"):
        assert np.array_equal(a[name], b[name])
    assert not np.array_equal(a["tau"], c["tau"])


def test_exactness_rigid_full_feedforward(line):
    """A rigid design plant with ideal sensors and the full feedforward tracks the line to 1e-5 m and 1e-5 rad."""
    sc = dataclasses.replace(
        apply_overrides(line, sensors="ideal", noise=False, feedforward="full", modes_per_link=0),
        integrator=IntegratorConfig(scheme="runge_kutta3", accuracy=1e-8, max_step_size=0.01),
    )
    r = run_scenario(sc)
    # The feedforward is the rig's exact rigid task-space model (39), (45); the
    # rigid mu-tip is rho itself; the only errors are the integrator's
    # (accuracy 1e-8) and the quintic trajectory fit (1e-14 m).
    assert r.summary["max_error_m"] < 1e-5
    assert r.summary["max_error_phi_rad"] < 1e-5


def test_paper_feedforward_tracking_is_equally_good_for_all_C1(line):
    """At C1 = 0.25, 0.5, 0.75 torques and mu-tip follow C1 (eqs. 28, 9), and the x-y RMS errors agree to 15 %.

    The 15 % is the paper's claim ("the payload tracking is as good as C1 = 0.5",
    Section 6); the load sharing itself is checked exactly in every run: each
    arm's task-space wrench J_itheta^-T tau_i is C_i tau_hat, and rho_mu = mu rho
    + (1 - mu) (C1 F_1(theta_1, 0) + C2 F_2(theta_2, 0)), both to round-off with
    ideal sensors (the controller and estimator read the same angles as the log).
    A controller or estimator that ignores C1 gives the same runs for all three
    and fails the exact checks. Noise-free and with ideal sensors: with the
    sampled encoders, quantisation (1.5 mrad steps, about 0.8 mm at the payload)
    makes each run's chatter differ by several mm, which would test the quantiser
    rather than the load sharing.
    """
    rms = []
    mu = line.controller.mu
    for C1 in (0.25, 0.5, 0.75):
        r = run_scenario(apply_overrides(line, noise=False, C1=C1, sensors="ideal"))
        rms.append(r.summary["rms_error_m"])
        rig = r.rig
        for k in range(0, len(r.t), 25):
            th, tau, tau_hat = r["theta_meas"][k], r["tau"][k], r["tau_hat"][k]
            J1, _, J2, _ = rest_arm_jacobians(rig, th)
            scale = max(1.0, np.abs(tau_hat).max())
            np.testing.assert_allclose(np.linalg.solve(J1.T, tau[:3]), C1 * tau_hat, atol=1e-9 * scale)
            np.testing.assert_allclose(np.linalg.solve(J2.T, tau[3:]), (1 - C1) * tau_hat, atol=1e-9 * scale)
            r1, r2 = rigid_forward_kinematics(rig, th)
            expected = mu * r["rho_est"][k] + (1 - mu) * (C1 * r1 + (1 - C1) * r2)
            np.testing.assert_allclose(r["rho_mu"][k], expected, atol=1e-12)
    rms = np.array(rms)
    assert rms.max() / rms.min() < 1.15, rms


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------


def test_unreachable_trajectory_raises(line):
    """A line that leaves the workspace raises a ValueError naming the trajectory."""
    sc = dataclasses.replace(line, line=dataclasses.replace(line.line, end=(0.8, 0.8, 0.0)))
    with pytest.raises(ValueError, match="line"):
        build_scenario(sc)


@pytest.mark.parametrize(
    "text, field",
    [
        ("name: x\ncontroller: {zeta: 0.4}\n", "controller.zeta"),
        ("name: x\ncontroller: {C1: 1.5}\n", "controller.C1"),
        ("name: x\ncontroller: {C1: 0.0}\n", "controller.C1"),
        ("name: x\ncontroller: {mu: -0.1}\n", "controller.mu"),
        ("name: x\nplant: wobbly\n", "plant"),
        ("name: x\nduration: fast\n", "duration"),
        ("name: x\nunknown_key: 1\n", "unknown_key"),
        ("controller: {C1: 0.5}\n", "name"),
        ("name: x\ncontroller: {C1: 0.5\n", "malformed"),
    ],
)
def test_malformed_scenarios_raise(text, field):
    """Out-of-range, unknown, missing and malformed scenario fields raise ValueError naming the field."""
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        load_scenario_from_string(text)


def test_zeta_below_one_message_explains(line):
    """The zeta < 1 error says why (eq. 56 has no real positive solution)."""
    with pytest.raises(ValueError, match="56"):
        load_scenario_from_string("name: x\ncontroller: {zeta: 0.4}\n")


def test_simulator_runs_design_plant_open_loop(rig_params):
    """The design plant under a constant torque keeps its loop closed to 1e-9 m over 0.3 s."""
    rig = build_rig(rig_params, modes_per_link=2)
    b = DiagramBuilder()
    plant = b.AddSystem(DesignPlant(rig))
    src = b.AddSystem(ConstantVectorSource(np.array([0.5, 0, 0, 0, 0, 0])))
    b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    plant.set_initial_pose(ctx, rig.reference_pose)
    sim.AdvanceTo(0.3)
    g = plant.GetOutputPort("closure_error").Eval(plant.GetMyContextFromRoot(ctx))
    assert np.max(np.abs(g)) < 1e-9


def test_unstable_fixed_step_raises(line):
    """A fixed RK3 step too long for the fastest elastic mode (10 modes per link) is refused, naming the field;
    on the design plant with sampled sensors the message names the truth plant, which steps any N."""
    with pytest.raises(ValueError, match="integrator.max_step_size") as err:
        build_scenario(apply_overrides(line, modes_per_link=10))
    assert ("--plant truth" in str(err.value)) == (line.plant == "design" and line.sensors == "sampled")
    build_scenario(apply_overrides(line, modes_per_link=10, plant="truth", sensors="sampled"))  # no edits needed
