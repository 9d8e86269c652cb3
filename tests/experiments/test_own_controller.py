"""A user's own controller in a scenario's diagram (``build_scenario`` / ``run_scenario(controller=...)``).

The wiring is checked against things built by hand: a constant-torque
controller must give the open-loop plant's trajectory under a
ConstantVectorSource, and the paper's controller passed explicitly must give
the default run bit for bit. Short runs (0.3 s) of L1 on the design plant.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff, ExtractGradient
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, ZeroOrderHold

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, paper_controller, run_scenario
from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.model.scalar_math import wrap_angle
from drake_flexloop.systems.assembly import add_plant

REPO_ROOT = Path(__file__).resolve().parents[2]
#: Summary entries that measure the machine, not the run.
TIMING_KEYS = {"wall_time_s", "realtime_factor", "build_time_s", "compile_time_s"}


@pytest.fixture(scope="module")
def l1_ideal():
    """L1 on the design plant with ideal sensors, 0.3 s."""
    return apply_overrides(load_scenario("x_translation_c050"), plant="design", sensors="ideal", duration=0.3)


@pytest.fixture(scope="module")
def paper_run(l1_ideal):
    return run_scenario(l1_ideal)


@pytest.fixture(scope="module")
def joint_run(l1_ideal):
    """The joint-space law below on the same scenario."""
    return run_scenario(l1_ideal, controller=lambda sc, rig: JointPD(rig))


class ConstantTorque(LeafSystem):
    """A controller with no inputs: ``tau`` = tau0 (6, N m)."""

    def __init__(self, tau0):
        super().__init__()
        self._tau0 = np.asarray(tau0, dtype=float)
        self.DeclareVectorOutputPort("tau", 6, lambda context, out: out.SetFromVector(self._tau0))


class JointPD(LeafSystem):
    """``tau = 200 wrap(F_r^-1(rho_d) - theta) - 5 theta_dot``: reads only theta, theta_dot, rho_d."""

    def __init__(self, rig):
        super().__init__()
        self._rig = rig
        self._theta = self.DeclareVectorInputPort("theta", 6)
        self._theta_dot = self.DeclareVectorInputPort("theta_dot", 6)
        self._rho_d = self.DeclareVectorInputPort("rho_d", 3)
        self.DeclareVectorOutputPort("tau", 6, self._calc)

    def _calc(self, context, out):
        theta_d = rigid_inverse_kinematics(self._rig, self._rho_d.Eval(context))
        error = wrap_angle(theta_d - self._theta.Eval(context))
        out.SetFromVector(200.0 * error - 5.0 * self._theta_dot.Eval(context))


class Ports(LeafSystem):
    """Inputs and an optional ``tau`` output as asked (sizes 3), for the error tests."""

    def __init__(self, inputs=(), tau=True):
        super().__init__()
        for name in inputs:
            self.DeclareVectorInputPort(name, 3)
        out = "tau" if tau else "torque"
        self.DeclareVectorOutputPort(out, 6, lambda context, o: o.SetFromVector(np.zeros(6)))


# ---------------------------------------------------------------------------
# (a) ports that cannot be fed
# ---------------------------------------------------------------------------


def test_controller_without_tau_is_a_value_error_naming_tau(l1_ideal):
    with pytest.raises(ValueError, match=r"no output port 'tau'"):
        build_scenario(l1_ideal, controller=Ports(("rho_d",), tau=False))


@pytest.mark.parametrize("name", ["rho_dd", "q_e"])
def test_input_nothing_provides_is_a_value_error_naming_it(l1_ideal, name):
    """An unknown name, and a plant signal that only the exact estimator offers, are both refused by name."""
    with pytest.raises(ValueError, match=rf"controller input port '{name}' is not provided; available: .*rho_mu"):
        build_scenario(l1_ideal, controller=Ports(("rho_d", name)))


def test_callable_controller_gets_the_scenario_and_its_rig(l1_ideal):
    """``controller(scenario, rig)`` is called once, with the scenario and the rig the diagram is built on."""
    seen = []

    def make(scenario, rig):
        seen.append((scenario, rig))
        return ConstantTorque(np.zeros(6))

    built = build_scenario(l1_ideal, controller=make)
    assert len(seen) == 1 and seen[0][0] is l1_ideal and seen[0][1] is built.rig
    assert isinstance(built.controller, ConstantTorque)


# ---------------------------------------------------------------------------
# (b) a joint-space law: same logs and summary as the paper's run
# ---------------------------------------------------------------------------


def test_joint_space_law_runs_with_the_papers_summary(joint_run, paper_run):
    res = joint_run
    s = res.summary
    assert s["controller"] == "JointPD"
    assert paper_run.summary["controller"] == "PassivityController"
    assert set(s) == set(paper_run.summary)
    # the same signals, less the controller's tau_hat, which this law has not
    assert set(res.signals) == set(paper_run.signals) - {"tau_hat"}
    assert res.t.shape == paper_run.t.shape
    # it does close the loop: the logged tau is the law's, and the payload starts to follow rho_d
    np.testing.assert_allclose(res["tau"][0], np.zeros(6), atol=1e-9)  # at rest on the path at t = 0
    assert np.abs(res["tau"]).max() > 0.1
    assert 0.0 < s["max_error_m"] < 0.05 and np.isfinite(s["max_tip_deflection_m"])


def _legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_figures_without_tau_hat_leave_the_static_deflections_out_and_say_so(joint_run, paper_run):
    """No tau_hat logged: no static curve of eq. (47), a legend entry instead; the paper's run is unchanged."""
    from drake_flexloop.plots.simulation_figures import (
        desired_tip_deflections,
        joint_angles_figure,
        tracking_comparison_figure,
        tracking_figure,
    )

    assert desired_tip_deflections(joint_run) is None
    assert desired_tip_deflections(paper_run) is not None
    for ax in tracking_figure(joint_run).axes[3:]:
        assert {ln.get_gid() for ln in ax.get_lines()} == {"simulated", "no_static"}
    assert any("no tau_hat" in text for text in _legend_texts(tracking_figure(joint_run).axes[3]))
    assert not any(ln.get_gid() == "no_static" for ax in tracking_figure(paper_run).axes for ln in ax.get_lines())
    joint_angles_figure(joint_run)
    ax = tracking_comparison_figure({"paper": paper_run, "own": joint_run}).axes[3]
    assert {ln.get_gid() for ln in ax.get_lines()} == {"simulated:paper", "desired:paper", "simulated:own",
                                                       "no_static:own"}
    assert any(text.startswith("own: ") and "no tau_hat" in text for text in _legend_texts(ax))


# ---------------------------------------------------------------------------
# (c) tau goes straight into the plant
# ---------------------------------------------------------------------------


def _open_loop_by_hand(sc, rig, tau0):
    """The plant alone under a ConstantVectorSource of tau0, started at rest at the line's start."""
    b = DiagramBuilder()
    plant = add_plant(b, rig, sc.plant, mass_matrix=sc.mass_matrix, forward_dynamics=sc.forward_dynamics,
                      baumgarte_rate=sc.baumgarte_rate, damping=rig.params.flexibility.structural_damping())
    src = b.AddSystem(ConstantVectorSource(np.asarray(tau0, dtype=float)))
    b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
    logs = {name: LogVectorOutput(plant.GetOutputPort(name), b, sc.log_period) for name in ("rho", "theta", "q_e")}
    diagram = b.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(sc.integrator.simulator_config(), sim)
    ctx = sim.get_mutable_context()
    plant.set_initial_pose(ctx, np.asarray(sc.line.start, dtype=float))
    sim.Initialize()
    sim.AdvanceTo(sc.duration)
    t = logs["rho"].FindLog(ctx).sample_times()
    return t, {name: lg.FindLog(ctx).data().T for name, lg in logs.items()}


@pytest.mark.parametrize("sensors", ["ideal", "sampled"])
def test_constant_torque_controller_equals_the_open_loop_plant(l1_ideal, sensors):
    """Constant tau0 in the closed-loop diagram gives the hand-built open-loop trajectory to 1e-9.

    With sampled sensors the torque also passes the hold, started at the
    controller's output, so a constant stays constant.
    """
    sc = apply_overrides(l1_ideal, sensors=sensors, duration=0.2)
    tau0 = np.array([0.4, -0.3, 0.2, 0.1, -0.25, 0.15])  # N m
    res = run_scenario(sc, controller=ConstantTorque(tau0))
    # row 0 of the held torque's log: see test_logged_held_torque_at_t0_is_the_applied_one
    first = 0 if sensors == "ideal" else 1
    np.testing.assert_array_equal(res["tau"][first:], np.tile(tau0, (len(res.t) - first, 1)))
    t, ref = _open_loop_by_hand(sc, res.rig, tau0)
    np.testing.assert_allclose(res.t, t, rtol=0, atol=1e-12)
    for name in ("rho", "theta", "q_e"):
        np.testing.assert_allclose(res[name], ref[name], rtol=0, atol=1e-9, err_msg=name)
    # the payload did move (the test is not comparing two rests)
    assert np.abs(ref["rho"][-1] - ref["rho"][0]).max() > 1e-3


class RampTorque(LeafSystem):
    """A controller with no inputs: ``tau = tau0 (1 + 10 t)`` (N m, t in s)."""

    def __init__(self, tau0):
        super().__init__()
        self._tau0 = np.asarray(tau0, dtype=float)
        self.DeclareVectorOutputPort(
            "tau", 6, lambda context, out: out.SetFromVector(self._tau0 * (1.0 + 10.0 * context.get_time())))


def test_sampled_sensors_hold_the_torque_over_each_sample_period(l1_ideal):
    """A time-varying tau with sampled sensors equals the plant under tau -> ZeroOrderHold(T) built by hand."""
    sc = apply_overrides(l1_ideal, sensors="sampled", duration=0.2)
    tau0 = np.array([0.4, -0.3, 0.2, 0.1, -0.25, 0.15])  # N m
    res = run_scenario(sc, controller=RampTorque(tau0))
    rig = res.rig
    T = rig.params.sensors.sample_period
    b = DiagramBuilder()
    plant = add_plant(b, rig, sc.plant, mass_matrix=sc.mass_matrix, forward_dynamics=sc.forward_dynamics,
                      baumgarte_rate=sc.baumgarte_rate, damping_ratio=rig.params.flexibility.modal_damping_ratio)
    ramp = b.AddSystem(RampTorque(tau0))
    hold = b.AddSystem(ZeroOrderHold(T, 6))
    b.Connect(ramp.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), plant.GetInputPort("tau"))
    log = LogVectorOutput(plant.GetOutputPort("rho"), b, sc.log_period)
    sim = Simulator(b.Build())
    ApplySimulatorConfig(sc.integrator.simulator_config(), sim)
    ctx = sim.get_mutable_context()
    plant.set_initial_pose(ctx, np.asarray(sc.line.start, dtype=float))
    hold.GetMyMutableContextFromRoot(ctx).SetDiscreteState(tau0)
    sim.Initialize()
    sim.AdvanceTo(sc.duration)
    np.testing.assert_allclose(res["rho"], log.FindLog(ctx).data().T, rtol=0, atol=1e-9)
    # the held torque is a staircase: it changes by tau0 10 T per sample, never in between
    steps = np.diff(res["tau"][1:], axis=0)
    np.testing.assert_allclose(steps, np.tile(tau0 * 10.0 * sc.log_period, (len(steps), 1)), rtol=0, atol=1e-12)


def test_logged_held_torque_at_t0_is_the_applied_one(l1_ideal):
    """With sampled sensors the plant gets tau0 from t = 0 (the trajectory test above), so the log should say so."""
    sc = apply_overrides(l1_ideal, sensors="sampled", duration=0.01)
    tau0 = np.array([0.4, -0.3, 0.2, 0.1, -0.25, 0.15])  # N m
    res = run_scenario(sc, controller=ConstantTorque(tau0))
    np.testing.assert_array_equal(res["tau"][0], tau0)


# ---------------------------------------------------------------------------
# (d) the paper's controller, explicitly
# ---------------------------------------------------------------------------


def _untimed(summary):
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}


def test_paper_controller_explicitly_is_bit_identical_to_the_default():
    """Both the callable and a System built on the run's rig; L1 as published (sampled, noisy)."""
    sc = apply_overrides(load_scenario("x_translation_c050"), duration=0.3)
    # the default loop of separate blocks (run_scenario's compiled loop is held to it in test_compiled_loop.py)
    default = run_scenario(sc, built=build_scenario(sc))
    by_callable = run_scenario(sc, controller=paper_controller)
    rig = build_scenario(sc, warm=False).rig
    built = build_scenario(sc, rig=rig, controller=paper_controller(sc, rig))
    by_system = run_scenario(sc, built=built)
    for other in (by_callable, by_system):
        assert _untimed(other.summary) == _untimed(default.summary)
        assert set(other.signals) == set(default.signals)
        for name, value in default.signals.items():
            np.testing.assert_array_equal(other.signals[name], value, err_msg=name)


# ---------------------------------------------------------------------------
# The example's law: scalar-convertible, with the right derivatives
# ---------------------------------------------------------------------------


def _example():
    path = REPO_ROOT / "examples" / "own_controller.py"
    spec = importlib.util.spec_from_file_location("own_controller_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_example_law_converts_to_autodiff_with_the_ik_derivative(l1_ideal):
    """JointSpacePD as AutoDiffXd: d tau / d rho_d = K_p d theta_d / d rho_d (central differences of the rigid IK)."""
    ex = _example()
    rig = build_scenario(l1_ideal, warm=False).rig
    kp, kd = 300.0, 10.0
    ctl = ex.JointSpacePD(rig, kp=kp, kd=kd)
    ad = ctl.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    rho_d = np.array([-0.3, 0.82, 0.05])
    theta = rigid_inverse_kinematics(rig, [-0.31, 0.8, 0.0])
    ad.GetInputPort("theta").FixValue(ctx, theta.astype(AutoDiffXd))
    ad.GetInputPort("theta_dot").FixValue(ctx, np.full(6, 0.1).astype(AutoDiffXd))
    ad.GetInputPort("rho_d").FixValue(ctx, InitializeAutoDiff(rho_d).ravel())
    tau = ad.GetOutputPort("tau").Eval(ctx)
    value = np.array([v.value() for v in tau])
    expected = kp * wrap_angle(rigid_inverse_kinematics(rig, rho_d) - theta) - kd * 0.1
    np.testing.assert_allclose(value, expected, rtol=0, atol=1e-10)
    h = 1e-6
    ik = lambda rho: rigid_inverse_kinematics(rig, rho)  # noqa: E731
    fd = np.stack([(ik(rho_d + h * e) - ik(rho_d - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(ExtractGradient(tau), kp * fd, rtol=0, atol=1e-5 * kp)
    # and the whole scenario diagram with it converts (so it can be linearised)
    built = build_scenario(l1_ideal, controller=lambda sc, rig: ex.JointSpacePD(rig, kp=kp, kd=kd))
    assert built.diagram.ToAutoDiffXd().num_input_ports() == 0



@pytest.mark.parametrize("flags", [["--kp", "-1"], ["--kd", "0"], ["--duration", "nan"], ["--sensors", "perfect"],
                                   ["--no-such-flag"]])
def test_example_bad_flags_exit_2_with_one_line(flags, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        _example().main(["--out", str(tmp_path / "out"), *flags])
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1 and "error" in err, err
    assert out == "" and not (tmp_path / "out").exists()


@pytest.mark.parametrize("port, size", [("theta", 3), ("rho_d", 2)])
def test_controller_port_of_the_wrong_size_is_refused(l1_ideal, port, size):
    """A controller input of the wrong size gives ValueError naming the port and the size it must have."""
    from pydrake.systems.framework import LeafSystem

    class WrongSize(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort(port, size)
            self.DeclareVectorOutputPort("tau", 6, lambda c, o: o.SetFromVector(np.zeros(6)))

    with pytest.raises(ValueError, match=rf"controller input port '{port}' has size {size}; valid: "):
        run_scenario(apply_overrides(l1_ideal, duration=0.01), controller=WrongSize())
