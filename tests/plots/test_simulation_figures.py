"""Tests of drake_flexloop.plots.simulation_figures: the desired curves of Figs. 8, 9 and 12 and the figures' layout.

Runs are 0.2-0.3 s long (ideal sensors, 2 modes per link): the claims
checked (the desired curves are the paper's, every panel is drawn with
units) do not depend on the length of the run.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.signal
from matplotlib.figure import Figure

from drake_flexloop.plots import simulation_figures as sim_figures
from drake_flexloop.experiments.simulation import apply_overrides, manoeuvre_of, run_scenario
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.task_space import task_space_model
from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.experiments.scenario import load_scenario, load_scenario_from_string
from drake_flexloop.control.trajectories import static_desired_deflections

TORQUE_PULSE_YAML = """
name: pulse_test
manoeuvre: torque_pulse
torque_pulse: {joint: 2, torque: 0.5, t_on: 0.0, t_off: 0.1}
modes_per_link: 2
duration: 0.2
"""


@pytest.fixture(scope="module")
def line_run():
    """0.3 s of x_translation_c050 with ideal sensors."""
    return run_scenario(apply_overrides(load_scenario("x_translation_c050"), duration=0.3, sensors="ideal"))


@pytest.fixture(scope="module")
def sampled_run():
    """0.3 s of x_translation_c050 as in the scenario file: sampled, quantised, noisy sensors; paper feedforward."""
    return run_scenario(apply_overrides(load_scenario("x_translation_c050"), duration=0.3))


@pytest.fixture(scope="module")
def sampled_full_run():
    """0.3 s of x_translation_c050 with sampled sensors and the full feedforward (eqs. 39, 45)."""
    return run_scenario(apply_overrides(load_scenario("x_translation_c050"), duration=0.3, feedforward="full"))


@pytest.fixture(scope="module")
def line_run_c025():
    """0.3 s of x_translation_c025 with ideal sensors (a second run to overlay)."""
    return run_scenario(apply_overrides(load_scenario("x_translation_c025"), duration=0.3, sensors="ideal"))


@pytest.fixture(scope="module")
def circle_run():
    """0.3 s of the circle with ideal sensors."""
    return run_scenario(apply_overrides(load_scenario("circle"), duration=0.3, sensors="ideal"))


@pytest.fixture(scope="module")
def pulse_run():
    """0.2 s of an open-loop torque pulse on joint 2."""
    return run_scenario(load_scenario_from_string(TORQUE_PULSE_YAML))


def labels_have_units(ax):
    """Both axis labels of ``ax`` end with a unit in parentheses."""
    return all(lbl.rstrip().endswith(")") and "(" in lbl for lbl in (ax.get_xlabel(), ax.get_ylabel()))


def line_by_gid(ax, gid):
    """The one line of ``ax`` with this gid."""
    (line,) = [ln for ln in ax.get_lines() if ln.get_gid() == gid]
    return line


def test_desired_tip_deflections_are_the_static_solution_of_47(line_run):
    """desired_tip_deflections equals static_desired_deflections at logged rho_d and tau_hat, to 1e-15 m."""
    t, tip4, tip5 = sim_figures.desired_tip_deflections(line_run, max_points=None)
    s = line_run.signals
    ref = static_desired_deflections(line_run.rig, s["rho_d"], s["tau_hat"], C1=0.5)
    np.testing.assert_array_equal(t, line_run.t)
    np.testing.assert_allclose(tip4, ref.tip_link4, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tip5, ref.tip_link5, rtol=0, atol=1e-15)


def test_desired_tip_deflections_subsample_keeps_both_ends(line_run):
    """With max_points = 7 the static solution is taken at 7 samples including the first and last."""
    t, tip4, _ = sim_figures.desired_tip_deflections(line_run, max_points=7)
    assert len(t) == len(tip4) == 7
    assert t[0] == line_run.t[0] and t[-1] == line_run.t[-1]


def test_no_desired_deflections_without_a_reference(pulse_run):
    """An open-loop run has no rho_d or tau_hat, so no desired deflections and no desired joint angles."""
    assert sim_figures.desired_tip_deflections(pulse_run) is None
    assert sim_figures.desired_joint_angles(pulse_run) is None


def test_desired_joint_angles_start_at_the_plant_angles(line_run):
    """The run starts undeformed on the path, so theta_d(0) is the plant's theta(0) to 1e-9 rad."""
    theta_d = sim_figures.desired_joint_angles(line_run)
    assert theta_d.shape == (len(line_run.t), 6)
    np.testing.assert_allclose(theta_d[0], line_run.signals["theta"][0], rtol=0, atol=1e-9)
    ik = rigid_inverse_kinematics(line_run.rig, line_run.signals["rho_d"][-1])
    turns = (theta_d[-1] - ik) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), rtol=0, atol=1e-9)


def test_tracking_figure_has_five_labelled_panels(line_run):
    """Figs. 8/10/11: x, y, phi and two tip panels, each with desired and simulated curves and units."""
    fig = sim_figures.tracking_figure(line_run, max_points=50)
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == 5
    for j in range(3):
        np.testing.assert_array_equal(line_by_gid(axes[j], "desired").get_ydata(), line_run.signals["rho_d"][:, j])
        np.testing.assert_array_equal(line_by_gid(axes[j], "simulated").get_ydata(), line_run.signals["rho"][:, j])
    for ax, col in zip(axes[3:], (2, 3)):
        assert "(mm)" in ax.get_ylabel()
        np.testing.assert_allclose(line_by_gid(ax, "simulated").get_ydata(),
                                   1e3 * line_run.signals["tip_deflection"][:, col])
        assert len(line_by_gid(ax, "desired").get_ydata()) == 50
    assert axes[-1].get_xlabel() == "time (s)"
    assert all("(" in ax.get_ylabel() for ax in axes)
    assert "C1 = 0.5, C2 = 0.5" in fig.get_suptitle()


def test_joint_angles_figure_has_six_panels(line_run):
    """Fig. 9: one panel per joint, each with the rigid desired and the simulated angle, in rad."""
    fig = sim_figures.joint_angles_figure(line_run)
    axes = fig.get_axes()
    assert len(axes) == 6
    labels = sorted(ax.get_ylabel() for ax in axes)
    assert labels == [f"theta_{n} (rad)" for n in range(1, 7)]
    for ax in axes:
        assert {ln.get_gid() for ln in ax.get_lines()} == {"desired", "simulated"}


def test_circle_figure_has_path_pose_and_tip_panels(circle_run):
    """Fig. 12: an equal-scale x-y path and five time panels (x, y, phi, two tips), all with units."""
    fig = sim_figures.circle_figure(circle_run, max_points=20)
    axes = fig.get_axes()
    assert len(axes) == 6
    path = axes[0]
    assert path.get_xlabel() == "payload x (m)" and path.get_ylabel() == "payload y (m)"
    assert path.get_aspect() == 1.0
    np.testing.assert_array_equal(line_by_gid(path, "desired").get_xdata(), circle_run.signals["rho_d"][:, 0])
    assert all(labels_have_units(ax) for ax in axes)


def test_torque_pulse_figure_has_pose_and_four_tips(pulse_run):
    """The torque-pulse figure has x, y, phi and one panel with the tips of B1, B2, B4, B5, no desired curve."""
    fig = sim_figures.torque_pulse_figure(pulse_run)
    axes = fig.get_axes()
    assert len(axes) == 4
    assert {ln.get_gid() for ln in axes[3].get_lines()} == {"tip_B1", "tip_B2", "tip_B4", "tip_B5"}
    assert not any(ln.get_gid() == "desired" for ax in axes for ln in ax.get_lines())


def test_comparison_figure_overlays_each_labelled_run(line_run, line_run_c025):
    """tracking_comparison_figure draws one desired and one curve per run on x, y, phi, and tips with units."""
    fig = sim_figures.tracking_comparison_figure({"C1 = 0.5": line_run, "C1 = 0.25": line_run_c025}, max_points=20)
    axes = fig.get_axes()
    assert len(axes) == 5
    for ax in axes[:3]:
        assert sorted(ln.get_gid() for ln in ax.get_lines()) == ["desired", "simulated:C1 = 0.25",
                                                                 "simulated:C1 = 0.5"]
    for ax in axes[3:]:
        gids = {ln.get_gid() for ln in ax.get_lines()}
        assert gids == {"simulated:C1 = 0.5", "simulated:C1 = 0.25", "desired:C1 = 0.5", "desired:C1 = 0.25"}
        assert "(mm)" in ax.get_ylabel()


def test_comparison_figure_needs_a_run():
    """An empty mapping of runs is a ValueError."""
    with pytest.raises(ValueError, match="at least one"):
        sim_figures.tracking_comparison_figure({})


# ---------------------------------------------------------------------------
# tau_hat_d of (47): logged, feedforward or low-passed (issue 12 item 7)
# ---------------------------------------------------------------------------


def _legend_texts(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def _desired_rates(run):
    """rho_d, rhodot_d, rhoddot_d of the run's manoeuvre at the logged times, after checking rho_d is the logged one."""
    rho_d, rhodot_d, rhoddot_d = manoeuvre_of(run.scenario, run.rig).eval(run.t)
    np.testing.assert_allclose(rho_d, run.signals["rho_d"], rtol=0, atol=1e-12)
    return rho_d, rhodot_d, rhoddot_d


def test_sampled_runs_default_to_the_feedforward_source(sampled_run, line_run):
    """auto: the feedforward for sampled sensors, the logged tau_hat for ideal ones; a bad name is a ValueError."""
    assert sim_figures.static_source(sampled_run) == "feedforward"
    assert sim_figures.static_source(line_run) == "tau_hat"
    default = sim_figures.desired_tip_deflections(sampled_run, max_points=None)
    ff = sim_figures.desired_tip_deflections(sampled_run, max_points=None, source="feedforward")
    for a, b in zip(default, ff):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="valid: 'auto'"):
        sim_figures.desired_tip_deflections(sampled_run, source="raw")


def test_paper_feedforward_source_is_47_with_M_P_rhoddot_d(sampled_run):
    """source = feedforward, paper: static_desired_deflections with tau_hat_d = diag(M_P) rhoddot_d, to 1e-15 m."""
    _, _, rhoddot_d = _desired_rates(sampled_run)
    M_P = np.asarray(sampled_run.rig.params.controller.M_P)
    assert sampled_run.scenario.controller.M_P is None and sampled_run.scenario.controller.feedforward == "paper"
    tau_ff = rhoddot_d * M_P
    assert np.abs(tau_ff).max() > 0.1  # the manoeuvre accelerates within 0.3 s: not a trivial zero
    ref = static_desired_deflections(sampled_run.rig, sampled_run.signals["rho_d"], tau_ff, C1=0.5)
    t, tip4, tip5 = sim_figures.desired_tip_deflections(sampled_run, max_points=None, source="feedforward")
    np.testing.assert_array_equal(t, sampled_run.t)
    np.testing.assert_allclose(tip4, ref.tip_link4, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tip5, ref.tip_link5, rtol=0, atol=1e-15)


def test_full_feedforward_source_is_47_with_M_rhorho_and_C_rho(sampled_full_run):
    """source = feedforward, full: tau_hat_d = M_rhorho(rho_d) rhoddot_d + C_rho(rho_d, rhodot_d) rhodot_d, to 1e-12 m."""
    run = sampled_full_run
    rho_d, rhodot_d, rhoddot_d = _desired_rates(run)
    model0 = task_space_model(build_rig(run.rig.params, modes_per_link=0))
    tau_ff = []
    for r, rd, rdd in zip(rho_d, rhodot_d, rhoddot_d):
        M, C = model0.mass_and_coriolis(r, rd)
        tau_ff.append(M @ rdd + C @ rd)
    tau_ff = np.array(tau_ff)
    np.testing.assert_allclose(sim_figures.feedforward_tau_hat(run), tau_ff, rtol=1e-12, atol=1e-12)
    ref = static_desired_deflections(run.rig, run.signals["rho_d"], tau_ff, C1=0.5)
    t, tip4, tip5 = sim_figures.desired_tip_deflections(run, max_points=None, source="feedforward")
    np.testing.assert_allclose(tip4, ref.tip_link4, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tip5, ref.tip_link5, rtol=0, atol=1e-12)


@pytest.mark.parametrize("zero_phase", [False, True])
def test_low_pass_of_a_constant_is_the_constant(zero_phase):
    """Unit gain at DC: a constant (two columns) comes out unchanged to 1e-12, causal or zero-phase."""
    x = np.tile([3.5, -0.25], (400, 1))
    np.testing.assert_allclose(sim_figures.low_pass(x, 5e-3, 5.0, zero_phase=zero_phase), x, rtol=0, atol=1e-12)


def test_causal_low_pass_of_a_step_is_one_minus_exp():
    """Causal: a unit step at t = 0 (zeros before) gives 1 - exp(-(t + dt) / tau), tau = 1 / (2 pi f_c), to 1e-12."""
    dt, fc = 5e-3, 5.0
    tau = 1.0 / (2.0 * math.pi * fc)
    t = dt * np.arange(-50, 300)
    y = sim_figures.low_pass((t >= 0).astype(float), dt, fc, zero_phase=False)
    np.testing.assert_array_equal(y[t < 0], 0.0)
    np.testing.assert_allclose(y[t >= 0], 1.0 - np.exp(-(t[t >= 0] + dt) / tau), rtol=0, atol=1e-12)


def test_zero_phase_low_pass_of_a_step_is_the_symmetric_closed_form():
    """filtfilt of a unit step at t = 0: 1 - exp(-(t + dt)/tau) / (1 + a) after, exp(t/tau) / (1 + a) before.

    ``a = exp(-dt / tau)``; checked more than 10 tau from both ends of the
    record (where filtfilt's end padding has decayed below 1e-4), to 1e-9.
    """
    dt, fc = 5e-3, 5.0
    tau = 1.0 / (2.0 * math.pi * fc)
    a = math.exp(-dt / tau)
    t = dt * np.arange(-400, 400)
    y = sim_figures.low_pass((t >= 0).astype(float), dt, fc)
    expected = np.where(t >= 0, 1.0 - np.exp(-(t + dt) / tau) / (1.0 + a), np.exp(t / tau) / (1.0 + a))
    inner = (t > t[0] + 10 * tau) & (t < t[-1] - 10 * tau)
    np.testing.assert_allclose(y[inner], expected[inner], rtol=0, atol=1e-9)
    assert y[t == 0][0] == pytest.approx(1.0 - a / (1.0 + a), abs=1e-9)  # no lag: about 1/2 at the step


def test_filtered_source_is_47_with_tau_hat_through_filtfilt_at_the_rate_filter(sampled_run):
    """source = filtered: the logged tau_hat through filtfilt of the rig's 50 Hz encoder rate filter's pole."""
    assert sampled_run.rig.params.sensors.encoder_rate_filter_cutoff == 50.0  # models/rig.yaml
    assert sim_figures.tau_hat_cutoff_hz(sampled_run) == 50.0
    dt = sampled_run.scenario.log_period
    a = math.exp(-2.0 * math.pi * 50.0 * dt)
    tau_f = scipy.signal.filtfilt([1.0 - a], [1.0, -a], sampled_run.signals["tau_hat"], axis=0)
    ref = static_desired_deflections(sampled_run.rig, sampled_run.signals["rho_d"], tau_f, C1=0.5)
    _, tip4, tip5 = sim_figures.desired_tip_deflections(sampled_run, max_points=None, source="filtered")
    np.testing.assert_allclose(tip4, ref.tip_link4, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tip5, ref.tip_link5, rtol=0, atol=1e-15)


def test_filter_cutoff_is_the_models_encoder_rate_filter_when_set():
    """A model with sensors.encoder_rate_filter_cutoff = 40 Hz filters tau_hat at 40 Hz; without one (the paper's
    rig, testbed.yaml) at 5 Hz."""
    def fake(cutoff):
        return SimpleNamespace(rig=SimpleNamespace(params=SimpleNamespace(sensors=SimpleNamespace(
            encoder_rate_filter_cutoff=cutoff))))
    assert sim_figures.tau_hat_cutoff_hz(fake(40.0)) == 40.0
    assert sim_figures.tau_hat_cutoff_hz(fake(None)) == 5.0


def test_legend_names_the_source(sampled_run, line_run):
    """The desired tip curve's legend says which tau_hat_d solved (47), in the single and the overlay figures."""
    assert "desired (static, eq. 47, from feedforward)" in _legend_texts(sim_figures.tracking_figure(sampled_run).axes[3])
    assert "desired (static, eq. 47, from tau_hat)" in _legend_texts(sim_figures.tracking_figure(line_run).axes[3])
    fig = sim_figures.tracking_figure(sampled_run, source="filtered", max_points=20)
    assert "desired (static, eq. 47, from tau_hat low-passed at 50 Hz)" in _legend_texts(fig.axes[3])
    ax = sim_figures.tracking_comparison_figure({"sampled": sampled_run, "ideal": line_run}, max_points=20).axes[3]
    texts = _legend_texts(ax)
    assert "sampled, static, eq. 47, from feedforward" in texts
    assert "ideal, static, eq. 47, from tau_hat" in texts


def test_title_names_the_model_file(sampled_run):
    """The figure's title says which rig file ran (the summary's model): models/rig.yaml for the shipped experiments."""
    title = sim_figures.tracking_figure(sampled_run)._suptitle.get_text()
    assert title.splitlines()[0] == "Payload tracking and tip deflections: x_translation_c050 (models/rig.yaml)"
