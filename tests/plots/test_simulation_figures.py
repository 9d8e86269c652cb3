"""Tests of drake_flexloop.plots.simulation_figures: the desired curves of Figs. 8, 9 and 12 and the figures' layout.

Runs are 0.2-0.3 s long (ideal sensors, 2 modes per link): the claims
checked (the desired curves are the paper's, every panel is drawn with
units) do not depend on the length of the run.
"""

import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from drake_flexloop.plots import simulation_figures as sim_figures
from drake_flexloop.experiments.simulation import apply_overrides, run_scenario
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
