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
is the static solution of eq. (47) (``Mhat_ee = O``, :func:`desired_tip_deflections`)
with one of three sources of ``tau_hat_d`` (:data:`TAU_HAT_SOURCES`; the
legend names it): the paper's logged ``tau_hat`` (``"tau_hat"``, the default
for ideal sensors, where it is clean); the feedforward (48) of the run's
controller on the desired trajectory (``"feedforward"``, the default for
sampled sensors, whose logged ``tau_hat`` chatters with the differenced
4096-count encoders); or the logged ``tau_hat`` low-passed (``"filtered"``,
:func:`low_pass_tau_hat`). It is left out (and the legend says so) for a
controller without a ``tau_hat`` output; the joint angles' is the rigid
inverse kinematics along the path (:func:`desired_joint_angles`).

Units on the axes: time in s, payload x and y in m, phi in rad, joint angles
in rad, tip deflections v(l) in mm. "Links 4 and 5" are the flexible links
of arm 2, bodies B4 and B5 (columns 2 and 3 of the logged
``tip_deflection``, whose columns are B1, B2, B4, B5).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import scipy.signal
from matplotlib.figure import Figure

from drake_flexloop.control.trajectories import Manoeuvre, static_desired_deflections
from drake_flexloop.experiments.simulation import SimulationResult, manoeuvre_of, paper_controller, reference_kind
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.sensor_model import rate_filter_coefficient

__all__ = [
    "DEFAULT_MAX_STATIC_POINTS",
    "DEFAULT_TAU_HAT_CUTOFF_HZ",
    "TAU_HAT_SOURCES",
    "manoeuvre_of",
    "low_pass",
    "tau_hat_cutoff_hz",
    "low_pass_tau_hat",
    "feedforward_tau_hat",
    "static_source",
    "static_label",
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

#: Sources of ``tau_hat_d`` in the static solution of (47); "auto" picks one per run (:func:`static_source`).
TAU_HAT_SOURCES = ("auto", "feedforward", "filtered", "tau_hat")

#: Cutoff of the "filtered" source when the model sets no ``sensors.encoder_rate_filter_cutoff``, Hz.
#: The x-translation's quintic (2 s) and the circle (period 2 s) have their content below about
#: 1.5 Hz, where the zero-phase first-order filter passes more than 91 % of the amplitude
#: (``1 / (1 + (f / f_c)^2)``); the chatter of the differenced encoders, at tens of Hz up to the
#: 100 Hz Nyquist rate of the 5 ms log, is cut by a factor 5 to 400.
DEFAULT_TAU_HAT_CUTOFF_HZ = 5.0

#: The legend's words for each source.
_SOURCE_WORDS = {"feedforward": "from feedforward", "filtered": "from tau_hat low-passed", "tau_hat": "from tau_hat"}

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


def low_pass(x, dt: float, cutoff_hz: float, *, zero_phase: bool = True) -> np.ndarray:
    """A first-order low-pass of the samples ``x`` (along axis 0), done with :mod:`scipy.signal`.

    The discrete filter ``y[n] = a y[n-1] + (1 - a) x[n]`` with the exact pole
    ``a = exp(-2 pi f_c dt)`` of the continuous ``1 / (1 + s / (2 pi f_c))``
    (unit gain at DC). Causal (``zero_phase=False``, :func:`scipy.signal.lfilter`
    started in steady state at the first sample, so a constant passes
    unchanged): a unit step at sample n0 > 0 (zeros before) gives
    ``1 - a^(n-n0+1)``, i.e. ``1 - exp(-(t - t0 + dt) / tau)`` with
    ``tau = 1 / (2 pi f_c)``. Zero-phase (default, :func:`scipy.signal.filtfilt`,
    forward then backward): no lag, squared magnitude ``1 / (1 + (f / f_c)^2)``
    (so -3 dB at 0.64 f_c), and a step at sample 0 gives
    ``1 - a^(n+1) / (1 + a)`` after it and ``a^|n| / (1 + a)`` before it,
    away from the ends (filtfilt pads the ends by odd reflection, 6 samples or
    fewer for a shorter record); it looks ahead in time, which is acceptable
    for a curve plotted after the run, not for a controller.

    Parameters
    ----------
    x : array_like (k,) or (k, m)
        Uniformly spaced samples.
    dt : float
        Sample period, s, > 0.
    cutoff_hz : float
        f_c, Hz, > 0.
    zero_phase : bool, optional

    Returns
    -------
    numpy.ndarray
        Same shape as ``x``, same units.
    """
    x = np.asarray(x, dtype=float)
    if not (dt > 0.0 and cutoff_hz > 0.0 and math.isfinite(dt) and math.isfinite(cutoff_hz)):
        raise ValueError(f"low_pass needs dt > 0 and cutoff_hz > 0, got dt = {dt!r} s, cutoff_hz = {cutoff_hz!r} Hz")
    a = rate_filter_coefficient(cutoff_hz, dt)  # the sensors' sampled first-order low-pass
    b_coef, a_coef = [1.0 - a], [1.0, -a]
    if zero_phase:
        return scipy.signal.filtfilt(b_coef, a_coef, x, axis=0, padlen=min(6, max(x.shape[0] - 1, 0)))
    zi = scipy.signal.lfilter_zi(b_coef, a_coef).reshape((1,) + (1,) * (x.ndim - 1)) * x[:1]
    return scipy.signal.lfilter(b_coef, a_coef, x, axis=0, zi=zi)[0]


def tau_hat_cutoff_hz(result: SimulationResult) -> float:
    """Cutoff of the "filtered" source, Hz: the model's ``sensors.encoder_rate_filter_cutoff`` if set.

    That is the rig's own low-pass on the differenced encoder rates, the
    chatter's origin; a model without one (the testbed's default) gets
    :data:`DEFAULT_TAU_HAT_CUTOFF_HZ` (5 Hz; the reason is given there).
    """
    cutoff = getattr(result.rig.params.sensors, "encoder_rate_filter_cutoff", None)
    return DEFAULT_TAU_HAT_CUTOFF_HZ if cutoff is None else float(cutoff)


def low_pass_tau_hat(result: SimulationResult, cutoff_hz: float | None = None) -> np.ndarray:
    """The logged ``tau_hat`` (k, 3; N, N, N m) through the zero-phase first-order :func:`low_pass`.

    ``cutoff_hz`` defaults to :func:`tau_hat_cutoff_hz`; the sample period is
    the log's (``log_period``, uniform). Raises ValueError for a run without
    a ``tau_hat`` log or with unevenly spaced log times.
    """
    if "tau_hat" not in result.signals:
        raise ValueError(f"{result.scenario.name}: no tau_hat logged (the controller has no tau_hat output)")
    t = np.asarray(result.t, dtype=float)
    x = result.signals["tau_hat"]
    if len(t) < 2:
        return np.array(x, dtype=float)
    dt = float(np.diff(t).mean())
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
        raise ValueError(f"{result.scenario.name}: the log times are not evenly spaced; cannot low-pass tau_hat")
    return low_pass(x, dt, tau_hat_cutoff_hz(result) if cutoff_hz is None else cutoff_hz)


def feedforward_tau_hat(result: SimulationResult, idx=None) -> np.ndarray:
    """The feedforward (48) of the run's eq. (54) controller on its desired trajectory, (k', 3) in N, N, N m.

    :meth:`PassivityController.tau_hat_of` of the scenario's controller
    (:func:`~drake_flexloop.experiments.simulation.paper_controller`: same
    ``M_P``, gains and ``feedforward``) with the mu-tip and payload on the
    path (``rho_mu = rho = rho_d``, ``rho_mu_dot = rho_dot = rhodot_d``), so
    the feedback (53) vanishes and what is left is the feedforward:
    ``M_P rhoddot_d`` ("paper") or ``M_rhorho(rho_d) rhoddot_d +
    C_rho(rho_d, rhodot_d) rhodot_d`` (eqs. 39, 45; "full"); with a complete
    reference (static, dynamic, settled, or the flexible feedforward) the
    reference's own ``tau_hat_d`` on its grid
    (:mod:`~drake_flexloop.systems.complete_reference`). ``rho_d`` is the
    logged one; ``rhodot_d`` and ``rhoddot_d`` (not logged) are the analytic
    rates of the run's manoeuvre (:func:`manoeuvre_of`, the object its
    ``TrajectorySource`` evaluates) at the logged times. Noise-free.

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run of the paper's controller.
    idx : array_like of int, optional
        Log samples to evaluate at (default all).

    Raises
    ------
    ValueError
        For an open-loop run or a run closed by another controller (its
        feedforward is not eq. 48's).
    """
    if "rho_d" not in result.signals:
        raise ValueError(f"{result.scenario.name}: an open-loop run has no desired trajectory and no feedforward")
    if result.summary.get("controller", "PassivityController") != "PassivityController":
        raise ValueError(f"{result.scenario.name}: closed by {result.summary['controller']}, not eq. (54): "
                         "no feedforward (48) to evaluate; valid sources: 'filtered', 'tau_hat'")
    idx = np.arange(len(result.t)) if idx is None else np.asarray(idx)
    if reference_kind(result.scenario) != "rigid":
        # the complete reference's own feedforward of the desired motion (tau_hat_d of eq. 47), on its grid
        plan = result.reference
        t = np.asarray(result.t)[idx]
        return np.array([np.interp(t, plan.t, plan.tau_hat_d[:, c]) for c in range(3)]).T
    ctl = paper_controller(result.scenario, result.rig)
    _, rhodot_d, rhoddot_d = manoeuvre_of(result.scenario, result.rig).eval(np.asarray(result.t)[idx])
    rho_d = result.signals["rho_d"][idx]
    return np.array([ctl.tau_hat_of(r, rd, r, rd, r, rd, rdd) for r, rd, rdd in zip(rho_d, rhodot_d, rhoddot_d)],
                    dtype=float).reshape(len(idx), 3)


def static_source(result: SimulationResult, source: str = "auto") -> str | None:
    """The source of ``tau_hat_d`` that :func:`desired_tip_deflections` uses for ``source``.

    ``"auto"``: ``"tau_hat"`` (the logged one, as in the paper) with ideal
    sensors; with sampled sensors ``"feedforward"`` for the paper's controller
    and ``"filtered"`` for another with a ``tau_hat`` output. None when the run
    has no static desired deflection (open loop, rigid rig, or no
    ``tau_hat`` output: :func:`static_missing_note`). An explicit source is
    returned as given (ValueError for one not in :data:`TAU_HAT_SOURCES`).
    """
    if source not in TAU_HAT_SOURCES:
        raise ValueError(f"source = {source!r} is not a valid choice; valid: {', '.join(map(repr, TAU_HAT_SOURCES))}")
    s = result.signals
    if "rho_d" not in s or "tau_hat" not in s or result.rig.N < 1:
        return None
    if source != "auto":
        return source
    if result.scenario.sensors == "ideal":
        return "tau_hat"
    if result.summary.get("controller", "PassivityController") == "PassivityController":
        return "feedforward"
    return "filtered"


def static_label(source: str, result: SimulationResult | None = None) -> str:
    """The legend text of the static desired curve, naming the source, e.g. "desired (static, eq. 47, from feedforward)".

    For ``"filtered"`` with a ``result`` the cutoff is given too.
    """
    words = _SOURCE_WORDS[source]
    if source == "filtered" and result is not None:
        words += f" at {tau_hat_cutoff_hz(result):g} Hz"
    return f"desired (static, eq. 47, {words})"


def desired_tip_deflections(
    result: SimulationResult, *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS, source: str = "auto"
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The "desired" tip deflections of links 4 and 5 (Fig. 8): the static solution of eq. (47).

    ``K_ee q_ed = -[C1 J_1e, C2 J_2e]^T tau_hat_d`` (``Mhat_ee = O`` in eq. 47),
    the Jacobians at the rigid configuration of the logged ``rho_d``
    (:func:`~drake_flexloop.control.trajectories.static_desired_deflections`),
    with ``tau_hat_d`` from ``source`` (:func:`static_source`):

    * ``"tau_hat"``: the logged ``tau_hat`` of eq. (54), as in the paper;
      clean with ideal sensors, noise with sampled ones (the differenced
      encoders make it chatter: up to 100 mm on a 20 mm tip deflection);
    * ``"feedforward"``: the feedforward (48) on the desired trajectory,
      :func:`feedforward_tau_hat` (noise-free);
    * ``"filtered"``: the logged ``tau_hat`` through a zero-phase first-order
      low-pass, :func:`low_pass_tau_hat` (cutoff :func:`tau_hat_cutoff_hz`);
    * ``"auto"`` (default): ``"tau_hat"`` for ideal sensors, ``"feedforward"``
      for sampled ones (``"filtered"`` if the controller is not eq. 54's).

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (it logs ``rho_d`` and ``tau_hat``).
    max_points : int or None, optional
        Evaluate at most this many evenly spaced samples (None: all); the
        filter runs on the whole log first.
    source : {"auto", "feedforward", "filtered", "tau_hat"}, optional

    Returns
    -------
    (t, tip_link4, tip_link5) or None
        Times (s) and v(l) of links B4 and B5 (m, not mm), each (k',); None
        for an open-loop run or a rigid rig (modes_per_link = 0), which have
        no desired deflection, and for a controller that has no ``tau_hat``
        output (nothing logged to solve (47) with; :func:`static_missing_note`).
    """
    src = static_source(result, source)
    if src is None:
        return None
    s = result.signals
    idx = _even_indices(len(result.t), max_points)
    if src == "feedforward":
        tau_hat_d = feedforward_tau_hat(result, idx)
    elif src == "filtered":
        tau_hat_d = low_pass_tau_hat(result)[idx]
    else:
        tau_hat_d = s["tau_hat"][idx]
    sd = static_desired_deflections(result.rig, s["rho_d"][idx], tau_hat_d, C1=result.scenario.controller.C1)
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
    model = result.summary.get("model") if isinstance(result.summary, dict) else None
    lines = [f"{what}: {sc.name}" + (f" ({model})" if model else ""),
             f"{sc.plant} plant, {sc.modes_per_link} modes per link"]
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


def _tip_axes(axes, result: SimulationResult, max_points: int | None, source: str) -> None:
    """Tip deflections of links 4 and 5 (mm): simulated and, if the run has one, the static "desired" of (47).

    The desired curve's legend names its ``tau_hat_d`` source (:func:`static_label`).
    """
    t, tips = result.t, result.signals["tip_deflection"]
    static = desired_tip_deflections(result, max_points=max_points, source=source)
    for ax, link, col in zip(axes, (4, 5), (TIP_COLUMNS["B4"], TIP_COLUMNS["B5"])):
        if static is not None:
            ax.plot(static[0], _M_TO_MM * static[link - 3], label=static_label(static_source(result, source), result),
                    gid="desired", **dict(_DESIRED, linewidth=0.9))
        elif (note := static_missing_note(result)) is not None:
            ax.plot([], [], label=note, gid="no_static", **dict(_DESIRED, linewidth=0.9))
        ax.plot(t, _M_TO_MM * tips[:, col], label="simulated", gid="simulated", **_SIMULATED)
        ax.set_ylabel(f"link {link} tip v(l) (mm)")
        ax.grid(True, alpha=0.3)


def tracking_figure(result: SimulationResult, *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS,
                    source: str = "auto") -> Figure:
    """Payload tracking and tip deflections of the x-translation (the paper's Figs. 8, 10 and 11).

    Five panels against time: payload x, y (m) and phi (rad), desired
    (``rho_d``) and simulated (the plant's ``rho``); and the tip deflections
    v(l) of links 4 and 5 (mm), simulated and "desired" (the static solution
    of eq. (47), :func:`desired_tip_deflections`; its legend names the source
    of ``tau_hat_d``: the logged ``tau_hat`` for ideal sensors, the
    feedforward (48) for sampled ones, by default).
    Fig. 8 is C1 = 0.5, Fig. 10 C1 = 0.25, Fig. 11 C1 = 0.75; the title says which.

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (any manoeuvre; the circle has :func:`circle_figure`).
    max_points : int or None, optional
        Samples of the static solution (see :func:`desired_tip_deflections`).
    source : {"auto", "feedforward", "filtered", "tau_hat"}, optional
        Source of ``tau_hat_d`` in (47) (see :func:`desired_tip_deflections`).

    Returns
    -------
    matplotlib.figure.Figure
        Five axes, top to bottom: x, y, phi, link 4 tip, link 5 tip.
    """
    fig = Figure(figsize=(8.0, 10.5), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    _pose_axes(axes[:3], result)
    _tip_axes(axes[3:], result, max_points, source)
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


def circle_figure(result: SimulationResult, *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS,
                  source: str = "auto") -> Figure:
    """Payload tracking and tip deflections of the circle (the paper's Fig. 12).

    The x-y path of the payload, desired and simulated, at equal scale; x, y
    (m) and phi (rad) against time; and the tip deflections of links 4 and 5
    (mm), simulated and the static "desired" of eq. (47) (legend: its source).

    Parameters
    ----------
    result : SimulationResult
        A closed-loop run (normally the circle scenario).
    max_points : int or None, optional
        Samples of the static solution (see :func:`desired_tip_deflections`).
    source : {"auto", "feedforward", "filtered", "tau_hat"}, optional
        Source of ``tau_hat_d`` in (47) (see :func:`desired_tip_deflections`).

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
    _tip_axes(tip_axes, result, max_points, source)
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
    results: Mapping[str, SimulationResult], *, max_points: int | None = DEFAULT_MAX_STATIC_POINTS,
    source: str = "auto",
) -> Figure:
    """Several labelled runs of one manoeuvre overlaid (e.g. design against truth plant), as in Fig. 8.

    Five panels against time: payload x, y (m), phi (rad) with the desired
    ``rho_d`` of the first run (dashed black) and each run's simulated
    ``rho``; and the tip deflections of links 4 and 5 (mm), each run's
    simulated curve (solid) and its own static "desired" of eq. (47)
    (dotted, same colour: it depends on the run's ``tau_hat_d``; the legend
    names each run's source, :func:`static_source`).

    Parameters
    ----------
    results : mapping of str to SimulationResult
        Label (the legend entry, e.g. ``"design"``, ``"truth"``) to run, at
        least one; the runs should share a manoeuvre.
    max_points : int or None, optional
        Samples of each static solution (see :func:`desired_tip_deflections`).
    source : {"auto", "feedforward", "filtered", "tau_hat"}, optional
        Source of ``tau_hat_d`` in (47) for every run (``"auto"``: per run).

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
        static = desired_tip_deflections(res, max_points=max_points, source=source)
        tips = res.signals["tip_deflection"]
        for k, (link, col) in enumerate(((4, TIP_COLUMNS["B4"]), (5, TIP_COLUMNS["B5"]))):
            ax = axes[3 + k]
            ax.plot(res.t, _M_TO_MM * tips[:, col], color=colour, linewidth=1.4, label=label,
                    gid=f"simulated:{label}")
            if static is not None:
                words = static_label(static_source(res, source), res).removeprefix("desired (")
                ax.plot(static[0], _M_TO_MM * static[1 + k], color=colour, linestyle=":", linewidth=1.2,
                        label=f"{label}, {words[:-1]}", gid=f"desired:{label}")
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
                           max_points: int | None = DEFAULT_MAX_STATIC_POINTS, source: str = "auto") -> Figure:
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
    source : {"auto", "feedforward", "filtered", "tau_hat"}, optional
        Source of ``tau_hat_d`` in (47) (see :func:`desired_tip_deflections`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    labelled = {f"{plant} plant, {ff} feedforward": run for (plant, ff), run in comparison["runs"].items()}
    fig = tracking_comparison_figure(labelled, max_points=max_points, source=source)
    fig.suptitle(f"{name}: desired, design plant and truth plant")
    return fig
