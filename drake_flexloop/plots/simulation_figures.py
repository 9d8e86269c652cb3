"""Figures of simulated runs, after the paper's Figs. 8-12 (Section 6).

Each figure function takes one :class:`~drake_flexloop.experiments.simulation.SimulationResult`
(or a labelled set of them) and returns a :class:`matplotlib.figure.Figure`,
built without pyplot; :func:`drake_flexloop.plots.save` writes it. The
"desired" curves are computed by the data functions here from the run's own
scenario and logs, so a result alone is enough:

=========================================  =======================================
paper                                      function
=========================================  =======================================
Figs. 8, 10, 11: x-translation, any C1     :func:`tracking_figure`
Fig. 9: joint angles, x-translation        :func:`joint_angles_figure`
Fig. 12: circle                            :func:`circle_figure`
(benchmark S1) open-loop torque pulse      :func:`torque_pulse_figure`
(design against truth) overlaid runs       :func:`tracking_comparison_figure`
(design against truth) both feedforwards   :func:`design_vs_truth_figure`
=========================================  =======================================

Desired curves: the payload's is the logged ``rho_d``; the tip deflections'
is the static solution of eq. (47) (``Mhat_ee = O``) with ``tau_hat_d`` the
logged ``tau_hat``, as in the paper (:func:`desired_tip_deflections`), left
out (and the legend says so) for a controller without a ``tau_hat`` output; the
joint angles' is the rigid inverse kinematics along the path
(:func:`desired_joint_angles`).

Units on the axes: time in s, payload x and y in m, phi in rad, joint angles
in rad, tip deflections v(l) in mm. "Links 4 and 5" are the flexible links
of arm 2, bodies B4 and B5 (columns 2 and 3 of the logged
``tip_deflection``, whose columns are B1, B2, B4, B5).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from drake_flexloop.control.trajectories import Manoeuvre, static_desired_deflections
from drake_flexloop.experiments.simulation import SimulationResult, manoeuvre_of
from drake_flexloop.model.rig import Rig

__all__ = [
    "DEFAULT_MAX_STATIC_POINTS",
    "manoeuvre_of",
    "desired_tip_deflections",
    "static_missing_note",
    "desired_joint_angles",
    "tracking_figure",
    "joint_angles_figure",
    "circle_figure",
    "torque_pulse_figure",
    "tracking_comparison_figure",
    "design_vs_truth_figure",
]

#: The static solution of (47) costs an inverse kinematics and a Jacobian per
#: sample: it is evaluated on at most this many evenly spaced log samples.
DEFAULT_MAX_STATIC_POINTS = 600

#: Columns of the logged ``tip_deflection`` (links B1, B2, B4, B5).
TIP_COLUMNS = {"B1": 0, "B2": 1, "B4": 2, "B5": 3}

_M_TO_MM = 1.0e3
_DESIRED = dict(color="k", linestyle="--", linewidth=1.2)
_SIMULATED = dict(color="tab:blue", linewidth=1.4)
_POSE_LABELS = ("payload x (m)", "payload y (m)", "payload phi (rad)")


def _even_indices(k: int, max_points: int | None) -> np.ndarray:
    """At most ``max_points`` evenly spaced indices of ``range(k)``, first and last included."""
    if max_points is None or k <= max_points:
        return np.arange(k)
    return np.unique(np.linspace(0, k - 1, max(2, max_points)).round().astype(int))


def desired_tip_deflections(
    result: SimulationResult, *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The "desired" tip deflections of links 4 and 5 (Fig. 8): the static solution of eq. (47).

    ``K_ee q_ed = -[C1 J_1e, C2 J_2e]^T tau_hat_d`` with ``tau_hat_d`` the
    logged ``tau_hat`` and the Jacobians at the rigid configuration of the
    logged ``rho_d`` (:func:`~drake_flexloop.control.trajectories.static_desired_deflections`).

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (it logs ``rho_d`` and ``tau_hat``).
    max_points : int or None, optional
        Evaluate at most this many evenly spaced samples (None: all).

    Returns
    -------
    (t, tip_link4, tip_link5) or None
        Times (s) and v(l) of links B4 and B5 (m), each (k',); None for an
        open-loop run or a rigid rig (modes_per_link = 0), which have no
        desired deflection, and for a controller that has no ``tau_hat``
        output (nothing logged to solve (47) with; :func:`static_missing_note`).
    """
    s = result.signals
    if "rho_d" not in s or "tau_hat" not in s or result.rig.N < 1:
        return None
    idx = _even_indices(len(result.t), max_points)
    sd = static_desired_deflections(result.rig, s["rho_d"][idx], s["tau_hat"][idx], C1=result.scenario.controller.C1)
    return result.t[idx], sd.tip_link4, sd.tip_link5


def static_missing_note(result: SimulationResult) -> str | None:
    """The legend text for a closed-loop run without static desired deflections, else None.

    A controller other than eq. (54) need not have a ``tau_hat`` output; its
    run then has no ``tau_hat`` log and :func:`desired_tip_deflections`
    returns None although the run is closed-loop on a flexible rig. The
    figures leave the static curve out and put this note in the legend.
    """
    s = result.signals
    if "rho_d" in s and "tau_hat" not in s and result.rig.N >= 1:
        return "no static desired (eq. 47): controller has no tau_hat"
    return None


def desired_joint_angles(result: SimulationResult, manoeuvre: Manoeuvre | None = None) -> np.ndarray | None:
    """The rigid desired joint angles theta_d(t) at the logged times (Fig. 9), (k, 6) in rad.

    Both arms' rigid inverse kinematics along the path
    (:meth:`~drake_flexloop.control.trajectories.Manoeuvre.theta_d`), each joint
    shifted by a whole number of turns so that it starts within pi of the
    simulated angle (the two may be reported on different 2 pi branches).

    Parameters
    ----------
    result : SimulationResult
    manoeuvre : Manoeuvre, optional
        The run's manoeuvre; default :func:`manoeuvre_of` the result's scenario.

    Returns
    -------
    numpy.ndarray or None
        None for an open-loop run (no manoeuvre).
    """
    man = manoeuvre_of(result.scenario, result.rig) if manoeuvre is None else manoeuvre
    if man is None:
        return None
    theta_d = np.asarray(man.theta_d(result.t), dtype=float).reshape(len(result.t), 6)
    turns = np.round((result.signals["theta"][0] - theta_d[0]) / (2.0 * math.pi))
    return theta_d + 2.0 * math.pi * turns


def _title(result: SimulationResult, what: str) -> str:
    """Two title lines: what and which run; the controller settings."""
    sc = result.scenario
    lines = [f"{what}: {sc.name}", f"{sc.plant} plant, {sc.modes_per_link} modes per link"]
    if "rho_d" in result.signals:  # closed loop: the sensors and the controller matter
        c = sc.controller
        noise = "" if sc.noise or sc.sensors == "ideal" else ", no noise"
        lines[1] += (f", {sc.sensors} sensors{noise}; C1 = {c.C1:g}, C2 = {1.0 - c.C1:g}, mu = {c.mu:g},"
                     f" {c.feedforward} feedforward")
    return "\n".join(lines)


def _pose_axes(axes, result: SimulationResult, *, desired: bool = True) -> None:
    """x, y, phi against time on three axes: desired (dashed) and simulated."""
    t, s = result.t, result.signals
    for j, ax in enumerate(axes):
        if desired and "rho_d" in s:
            ax.plot(t, s["rho_d"][:, j], label="desired", gid="desired", **_DESIRED)
        ax.plot(t, s["rho"][:, j], label="simulated", gid="simulated", **_SIMULATED)
        ax.set_ylabel(_POSE_LABELS[j])
        ax.grid(True, alpha=0.3)


def _tip_axes(axes, result: SimulationResult, static=None) -> None:
    """Tip deflections of links 4 and 5 (mm): simulated and, if given, the static "desired" of (47)."""
    t, tips = result.t, result.signals["tip_deflection"]
    for ax, link, col in zip(axes, (4, 5), (TIP_COLUMNS["B4"], TIP_COLUMNS["B5"])):
        if static is not None:
            ax.plot(static[0], _M_TO_MM * static[link - 3], label="desired (static, eq. 47)", gid="desired",
                    **dict(_DESIRED, linewidth=0.9))
        elif (note := static_missing_note(result)) is not None:
            ax.plot([], [], label=note, gid="no_static", **dict(_DESIRED, linewidth=0.9))
        ax.plot(t, _M_TO_MM * tips[:, col], label="simulated", gid="simulated", **_SIMULATED)
        ax.set_ylabel(f"link {link} tip v(l) (mm)")
        ax.grid(True, alpha=0.3)


def tracking_figure(result: SimulationResult, *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS) -> Figure:
    """Payload tracking and tip deflections of the x-translation (the paper's Figs. 8, 10 and 11).

    Five panels against time: payload x, y (m) and phi (rad), desired
    (``rho_d``) and simulated (the plant's ``rho``); and the tip deflections
    v(l) of links 4 and 5 (mm), simulated and "desired" (the static solution
    of eq. (47) with ``tau_hat_d = tau_hat``, :func:`desired_tip_deflections`).
    Fig. 8 is C1 = 0.5, Fig. 10 C1 = 0.25, Fig. 11 C1 = 0.75; the title says which.

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (any manoeuvre; the circle has :func:`circle_figure`).
    max_points : int or None, optional
        Samples of the static solution (see :func:`desired_tip_deflections`).

    Returns
    -------
    matplotlib.figure.Figure
        Five axes, top to bottom: x, y, phi, link 4 tip, link 5 tip.
    """
    fig = Figure(figsize=(8.0, 10.5), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    _pose_axes(axes[:3], result)
    _tip_axes(axes[3:], result, desired_tip_deflections(result, max_points=max_points))
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="best", fontsize="small")
    axes[3].legend(loc="best", fontsize="small")
    fig.suptitle(_title(result, "Payload tracking and tip deflections"), fontsize="medium")
    return fig


def joint_angles_figure(result: SimulationResult, manoeuvre: Manoeuvre | None = None) -> Figure:
    """The six joint angles, simulated against the rigid desired ones (the paper's Fig. 9).

    Simulated: the plant's ``theta`` (true joint angles, relative to the
    deformed tip frame of the previous link, as an encoder reads them).
    Desired: the rigid inverse kinematics of the path,
    :func:`desired_joint_angles`. The paper expects them not to agree well:
    the links bend, so the joints of the flexible loop differ from the
    rigid ones that put the payload on the path.

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run.
    manoeuvre : Manoeuvre, optional
        Its manoeuvre; default :func:`manoeuvre_of` the result's scenario.

    Returns
    -------
    matplotlib.figure.Figure
        Six axes in a 3 x 2 grid: arm 1 (joints 1-3) on the left, arm 2
        (joints 4-6) on the right, angles in rad.
    """
    theta_d = desired_joint_angles(result, manoeuvre)
    theta = result.signals["theta"]
    fig = Figure(figsize=(10.0, 8.0), layout="constrained")
    grid = fig.subplots(3, 2, sharex=True)
    for n in range(6):
        ax = grid[n % 3, n // 3]
        if theta_d is not None:
            ax.plot(result.t, theta_d[:, n], label="desired (rigid)", gid="desired", **_DESIRED)
        ax.plot(result.t, theta[:, n], label="simulated", gid="simulated", **_SIMULATED)
        ax.set_ylabel(f"theta_{n + 1} (rad)")
        ax.grid(True, alpha=0.3)
    for ax in grid[-1]:
        ax.set_xlabel("time (s)")
    grid[0, 0].set_title("arm 1", fontsize="medium")
    grid[0, 1].set_title("arm 2", fontsize="medium")
    grid[0, 0].legend(loc="best", fontsize="small")
    fig.suptitle(_title(result, "Joint angles"), fontsize="medium")
    return fig


def circle_figure(result: SimulationResult, *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS) -> Figure:
    """Payload tracking and tip deflections of the circle (the paper's Fig. 12).

    The x-y path of the payload, desired and simulated, at equal scale; x, y
    (m) and phi (rad) against time; and the tip deflections of links 4 and 5
    (mm), simulated and the static "desired" of eq. (47).

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (normally the circle scenario).
    max_points : int or None, optional
        Samples of the static solution (see :func:`desired_tip_deflections`).

    Returns
    -------
    matplotlib.figure.Figure
        Six axes: the x-y path (top left), x, y, phi (left column below it,
        then right column) and the two tip deflections.
    """
    s = result.signals
    fig = Figure(figsize=(11.0, 9.0), layout="constrained")
    grid = fig.subplots(3, 2)
    ax_path = grid[0, 0]
    if "rho_d" in s:
        ax_path.plot(s["rho_d"][:, 0], s["rho_d"][:, 1], label="desired", gid="desired", **_DESIRED)
    ax_path.plot(s["rho"][:, 0], s["rho"][:, 1], label="simulated", gid="simulated", **_SIMULATED)
    ax_path.plot(*s["rho"][0, :2], "o", color="tab:blue", markersize=4, label="start")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.set_xlabel("payload x (m)")
    ax_path.set_ylabel("payload y (m)")
    ax_path.grid(True, alpha=0.3)
    ax_path.legend(loc="best", fontsize="small")
    pose_axes = [grid[1, 0], grid[2, 0], grid[0, 1]]
    tip_axes = [grid[1, 1], grid[2, 1]]
    _pose_axes(pose_axes, result)
    _tip_axes(tip_axes, result, desired_tip_deflections(result, max_points=max_points))
    for ax in pose_axes + tip_axes:
        ax.set_xlabel("time (s)")
    tip_axes[0].legend(loc="best", fontsize="small")
    fig.suptitle(_title(result, "Payload tracking and tip deflections"), fontsize="medium")
    return fig


def torque_pulse_figure(result: SimulationResult) -> Figure:
    """Open-loop response to a joint-torque pulse (benchmark S1): payload pose and tip deflections.

    No desired curves: the run has no reference. Four panels against time:
    payload x, y (m), phi (rad), and the tip deflections v(l) of all four
    flexible links B1, B2, B4, B5 (mm), with the pulse's on-interval shaded.

    Parameters
    ----------
    result : SimulationResult
        A run of a ``manoeuvre: torque_pulse`` scenario.

    Returns
    -------
    matplotlib.figure.Figure
        Four axes, top to bottom: x, y, phi, tip deflections.
    """
    tp = result.scenario.torque_pulse
    fig = Figure(figsize=(8.0, 9.0), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    _pose_axes(axes[:3], result, desired=False)
    tips = result.signals["tip_deflection"]
    for name, col in TIP_COLUMNS.items():
        axes[3].plot(result.t, _M_TO_MM * tips[:, col], label=f"link {name[1:]}", gid=f"tip_{name}")
    axes[3].set_ylabel("tip v(l) (mm)")
    axes[3].grid(True, alpha=0.3)
    axes[3].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    t_end = min(tp.t_off, float(result.t[-1])) if len(result.t) else tp.t_off
    for ax in axes:
        ax.axvspan(tp.t_on, t_end, color="0.9", zorder=0)
    fig.suptitle(
        _title(result, "Open-loop torque pulse")
        + f"; {tp.torque:g} N m on joint {tp.joint} for t in [{tp.t_on:g}, {tp.t_off:g}) s",
        fontsize="medium",
    )
    return fig


def tracking_comparison_figure(
    results: Mapping[str, SimulationResult], *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS
) -> Figure:
    """Several labelled runs of one manoeuvre overlaid (e.g. design against truth plant), as in Fig. 8.

    Five panels against time: payload x, y (m), phi (rad) with the desired
    ``rho_d`` of the first run (dashed black) and each run's simulated
    ``rho``; and the tip deflections of links 4 and 5 (mm), each run's
    simulated curve (solid) and its own static "desired" of eq. (47)
    (dotted, same colour: it depends on the run's ``tau_hat``).

    Parameters
    ----------
    results : mapping of str to SimulationResult
        Label (the legend entry, e.g. ``"design"``, ``"truth"``) to run, at
        least one; the runs should share a manoeuvre.
    max_points : int or None, optional
        Samples of each static solution (see :func:`desired_tip_deflections`).

    Returns
    -------
    matplotlib.figure.Figure
        Five axes, top to bottom: x, y, phi, link 4 tip, link 5 tip.

    Raises
    ------
    ValueError
        If ``results`` is empty.
    """
    if not results:
        raise ValueError("tracking_comparison_figure needs at least one result")
    fig = Figure(figsize=(8.0, 10.5), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    first = next(iter(results.values()))
    if "rho_d" in first.signals:
        for j in range(3):
            axes[j].plot(first.t, first.signals["rho_d"][:, j], label="desired", gid="desired", **_DESIRED)
    colours = [f"C{i}" for i in range(10)]
    for i, (label, res) in enumerate(results.items()):
        colour = colours[i % len(colours)]
        for j in range(3):
            axes[j].plot(res.t, res.signals["rho"][:, j], color=colour, linewidth=1.4, label=label,
                         gid=f"simulated:{label}")
        static = desired_tip_deflections(res, max_points=max_points)
        tips = res.signals["tip_deflection"]
        for k, (link, col) in enumerate(((4, TIP_COLUMNS["B4"]), (5, TIP_COLUMNS["B5"]))):
            ax = axes[3 + k]
            ax.plot(res.t, _M_TO_MM * tips[:, col], color=colour, linewidth=1.4, label=label,
                    gid=f"simulated:{label}")
            if static is not None:
                ax.plot(static[0], _M_TO_MM * static[1 + k], color=colour, linestyle=":", linewidth=1.2,
                        label=f"{label}, static (eq. 47)", gid=f"desired:{label}")
            elif (note := static_missing_note(res)) is not None:
                ax.plot([], [], color=colour, linestyle=":", linewidth=1.2, label=f"{label}: {note}",
                        gid=f"no_static:{label}")
    for j, ax in enumerate(axes):
        ax.set_ylabel(_POSE_LABELS[j] if j < 3 else f"link {j + 1} tip v(l) (mm)")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="best", fontsize="small")
    axes[3].legend(loc="best", fontsize="small")
    sc = first.scenario
    fig.suptitle(f"Payload tracking and tip deflections, {sc.manoeuvre}:\n{', '.join(results)}", fontsize="medium")
    return fig


def design_vs_truth_figure(comparison: Mapping, name: str, *,
                           max_points: int | None = DEFAULT_MAX_STATIC_POINTS) -> Figure:
    """The runs of a design-against-truth comparison overlaid, as in Fig. 8.

    :func:`tracking_comparison_figure` of every (plant, feedforward) run,
    labelled ``"<plant> plant, <feedforward> feedforward"``, titled with the
    scenario's name. Units as there: payload x, y in m, phi in rad, tip
    deflections of links 4 and 5 in mm, time in s.

    Parameters
    ----------
    comparison : dict
        Output of :func:`drake_flexloop.experiments.design_vs_truth.compare_plants`.
    name : str
        The scenario's name, for the title.
    max_points : int or None, optional
        Samples of each static solution of eq. (47) (see :func:`desired_tip_deflections`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    labelled = {f"{plant} plant, {ff} feedforward": run for (plant, ff), run in comparison["runs"].items()}
    fig = tracking_comparison_figure(labelled, max_points=max_points)
    fig.suptitle(f"{name}: desired, design plant and truth plant")
    return fig
