"""Build and run the Drake Diagram of a scenario (``diagrams/*.yaml``).

The closed loop of the paper's experiments::

    TrajectorySource --rho_d, rhodot_d, rhoddot_d--> PassivityController --tau--> [hold] --> plant
    plant --theta, q_e (theta_dot, q_e_dot)--> SensorModel | IdealSensors
          --theta, theta_dot, strain, strain_rate--> MuTipEstimator
          --rho_mu, rho_mu_dot, rho, rho_dot--> PassivityController

with the plant either the design plant (rigid MultibodyPlant loop plus
eq. 46) or the truth plant (full flexible loop), and the open-loop torque
pulse of benchmark S1. With sampled sensors the controller is digital: a
ZeroOrderHold at the sensor period holds the torque between samples. :func:`run_scenario` simulates with the scenario's
integrator, logs every signal a figure needs, and returns the data with a
summary of the tracking errors.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, System
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from drake_flexloop.model.scalar_math import wrap_angle
from drake_flexloop.model.strict_files import shown
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.params import StructuralDamping
from drake_flexloop.model.rig import Rig, build_rig
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.model.rig_variants import with_modes_per_link
from drake_flexloop.experiments.guard import Progress, RunMonitor, SimulationDiverged, SimulationFailedError
from drake_flexloop.experiments.scenario import Scenario, model_label, resolve_model_path, with_model
from drake_flexloop.experiments.scenario import replace as replace_scenario
from drake_flexloop.systems.assembly import actuation_systems, add_feedback, add_plant, added_poles, plant_system, tau_input
from drake_flexloop.systems.compiled_loop import CompiledDigitalLoop, compiled_closed_loop, why_not_compiled
from drake_flexloop.systems.gauge_filter import gauge_filter_from_params
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator
from drake_flexloop.systems.sensor_model import SensorModel
from drake_flexloop.control.laws import LawError, check_law, law_parameters, law_state_size, load_law
from drake_flexloop.systems.law_controller import LawController
from drake_flexloop.systems.passivity_controller import PassivityController
from drake_flexloop.systems.complete_reference import DEFAULT_STEP, check_settle_duration, complete_reference
from drake_flexloop.systems.trajectory_source import TrajectorySource
from drake_flexloop.control.trajectories import CIRCLE_PERIODS, circle_trajectory, line_trajectory

__all__ = ["BuiltScenario", "SimulationResult", "build_scenario", "run_scenario", "apply_overrides", "scenario_rig", "check_fixed_step",
           "paper_controller", "reference_kind", "reference_source", "manoeuvre_end", "SimulationDiverged", "SimulationFailedError", "check_cost", "check_duration", "log_bytes", "log_channels", "MAX_LOG_BYTES", "manoeuvre_of",
           "uses_discrete_plant", "check_plant_stepper", "warm_up", "initial_pose"]


@dataclass
class BuiltScenario:
    """A scenario's Diagram and handles to its parts."""

    scenario: Scenario
    rig: Rig
    diagram: object
    plant: object
    controller: object | None
    estimator: object | None
    sensors: object | None
    source: object | None
    torque_source: object | None
    manoeuvre: object | None
    hold: object | None = None
    loggers: dict = field(default_factory=dict)
    build_time_s: float = 0.0
    compile_time_s: float = 0.0
    compiled_loop: bool = False


@dataclass
class SimulationResult:
    """Logged signals of one run (rows are samples at ``t``) and its summary."""

    scenario: Scenario
    rig: Rig
    t: np.ndarray  # (k,) s
    signals: dict  # name -> (k, m) array
    summary: dict
    reference: object | None = None  # the CompleteReference the run played, None with the rigid reference

    def __getitem__(self, name):
        return self.signals[name]


def apply_overrides(sc: Scenario, *, plant=None, sensors=None, noise=None, feedforward=None,
                    modes_per_link=None, basis=None, C1=None, mu=None, duration=None, estimator=None,
                    model=None, reference=None) -> Scenario:
    """A copy of the scenario with command-line overrides applied (None keeps a field).

    ``model`` replaces the scenario's rig file (a path; relative to the
    working directory), e.g. ``models/testbed.yaml`` for the paper's rig.

    Raises ValueError for an override the scenario does not use: the
    controller's (``feedforward``, ``reference``, ``C1``, ``mu``), the sensors'
    (``sensors``, ``noise``) and the estimator's (``estimator``) on the
    open-loop torque pulse; and for ``estimator = "exact"`` with sampled
    sensors (the exact mu-tip reads the plant's coordinates).
    """
    if sc.manoeuvre == "torque_pulse":
        unused = {k: v for k, v in dict(feedforward=feedforward, reference=reference, C1=C1, mu=mu, sensors=sensors,
                                        noise=noise, estimator=estimator).items()
                  if v is not None}
        if unused:
            names = ", ".join(f"{k} = {v!r}" for k, v in unused.items())
            raise ValueError(f"{names}: not used by the open-loop torque pulse {sc.name!r} (no controller, "
                             "no sensors, no estimator); valid overrides: plant, modes_per_link, basis, duration")
    top = dict(plant=plant, sensors=sensors, noise=noise, modes_per_link=modes_per_link, basis=basis, duration=duration,
               estimator=estimator)
    changes = {k: v for k, v in top.items() if v is not None}
    if duration is not None and sc.sample_times is not None:
        changes["sample_times"] = tuple(t for t in sc.sample_times if t <= duration)
    ctrl = {k: v for k, v in dict(feedforward=feedforward, reference=reference, C1=C1, mu=mu).items()
            if v is not None}
    if ctrl:
        changes["controller"] = dataclasses.replace(sc.controller, **ctrl)
    if model is not None:
        sc = with_model(sc, model)
    return replace_scenario(sc, **changes)


def scenario_rig(sc: Scenario, adjust=None) -> Rig:
    """The scenario's rig: its model file at its modes per link and basis, with its modal damping ratio;
    ``adjust`` (RigParams -> RigParams) changes the file's parameters first (a sweep's parameter errors)."""
    params = load_rig(resolve_model_path(sc))
    if adjust is not None:
        params = adjust(params)
    params = with_modes_per_link(params, sc.modes_per_link)
    if sc.modal_damping_ratio is not None:
        # the scenario's constant ratio replaces the model file's damping description (docs/model.md section 11)
        params = dataclasses.replace(
            params, flexibility=dataclasses.replace(params.flexibility, modal_damping_ratio=sc.modal_damping_ratio,
                                                    damping=StructuralDamping())
        )
    return build_rig(params, modes_per_link=sc.modes_per_link, basis=sc.basis)


def manoeuvre_of(sc: Scenario, rig: Rig):
    """The reference manoeuvre of a scenario (Section 6 line or circle; None for a torque pulse).

    The same object the run's ``TrajectorySource`` is built from
    (docs/model.md section 7); ``rig`` is the run's rig.
    """
    if sc.manoeuvre == "line":
        ln = sc.line
        return line_trajectory(rig, ln.start, ln.end, ln.duration)
    if sc.manoeuvre == "circle":
        ci = sc.circle
        return circle_trajectory(rig, ci.center, ci.radius, ci.period)
    return None


#: Stability limit |omega h| of explicit schemes on the imaginary axis (undamped modes).
_IMAG_AXIS_LIMIT = {"runge_kutta3": 3**0.5, "runge_kutta5": 3.3, "bogacki_shampine3": 3**0.5}


def uses_discrete_plant(sc: Scenario) -> bool:
    """True when the scenario runs the discrete truth plant: ``plant_stepper.time_step`` > 0 on the
    truth plant, with sampled sensors or an open-loop torque pulse (a torque that is held anyway)."""
    return (sc.plant == "truth" and sc.plant_stepper.time_step > 0
            and (sc.manoeuvre == "torque_pulse" or sc.sensors == "sampled"))


def _on_grid(t: float, h: float) -> bool:
    k = round(t / h)
    return abs(t - k * h) <= 1e-9 * max(1.0, abs(t))


def check_plant_stepper(sc: Scenario, rig: Rig) -> None:
    """Raise ValueError if the discrete truth plant's time step does not fit the scenario.

    With sampled sensors it stands in for the torque hold, so it must equal
    the sensors' sample period; the torque pulse's switching times, the
    duration and the sample times must lie on its time grid (the plant's
    state is exact only at the grid points).
    """
    if not uses_discrete_plant(sc):
        return
    h = sc.plant_stepper.time_step
    if sc.manoeuvre != "torque_pulse":
        T = float(rig.params.sensors.sample_period)
        if abs(h - T) > 1e-12 * T:
            raise ValueError(f"plant_stepper.time_step = {h!r} s with sampled sensors; valid: the sensors' sample "
                             f"period sensors.sample_period = {T!r} s (the plant holds the torque as the digital "
                             "controller does), or 0 for the continuous truth plant")
    checks = [("duration", sc.duration)]
    if sc.manoeuvre == "torque_pulse":
        checks += [("torque_pulse.t_on", sc.torque_pulse.t_on), ("torque_pulse.t_off", sc.torque_pulse.t_off)]
    checks += [(f"sample_times[{i}]", t) for i, t in enumerate(sc.sample_times or ())]
    for name, t in checks:
        if not _on_grid(t, h):
            raise ValueError(f"{name} = {t!r} s is off the discrete truth plant's time grid; valid: a multiple of "
                             f"plant_stepper.time_step = {h!r} s")


def check_fixed_step(sc: Scenario, rig: Rig) -> None:
    """Raise if a fixed-step explicit integrator would be unstable on the fastest elastic mode.

    Without error control, an explicit Runge-Kutta step h is stable for an
    undamped mode of frequency omega only while omega h stays inside the
    scheme's imaginary-axis limit (sqrt(3) for third order). The fastest mode
    comes from eq. (22) at the reference pose.
    """
    it = sc.integrator
    if it.use_error_control or it.scheme not in _IMAG_AXIS_LIMIT or rig.N == 0 or uses_discrete_plant(sc):
        return
    omega_max = float(modal_analysis(rig).omega.max())
    limit = _IMAG_AXIS_LIMIT[it.scheme]
    if omega_max * it.max_step_size >= limit:
        truth = (", or plant: truth (--plant truth: with sampled sensors the discrete truth plant steps any N)"
                 if sc.plant == "design" and sc.sensors == "sampled" else "")
        raise ValueError(
            f"integrator.max_step_size = {it.max_step_size} s is unstable for {it.scheme} without error control: "
            f"the fastest elastic mode ({omega_max / (2 * np.pi):.1f} Hz at {rig.N} modes per link) needs "
            f"max_step_size < {limit / omega_max:.3g} s; valid: (0, {limit / omega_max:.3g}) s, or use_error_control: "
            f"true{truth}"
        )


#: Stability polynomials R(z) of the fixed-step explicit schemes (coefficients of z^0, z^1, ...).
_STABILITY_POLYNOMIAL = {"runge_kutta3": [1, 1, 1 / 2, 1 / 6], "bogacki_shampine3": [1, 1, 1 / 2, 1 / 6],
                         "runge_kutta5": [1, 1, 1 / 2, 1 / 6, 1 / 24, 1 / 120, 1 / 600]}


def check_fixed_step_filters(sc: Scenario, rig: Rig) -> None:
    """Raise if a fixed-step explicit integrator would be unstable on the torque lag or the gauge filter.

    The poles of :func:`~drake_flexloop.systems.assembly.added_poles` (docs/model.md
    sections 15, 17) must satisfy |R(p h)| <= 1 for the scheme's stability polynomial R.
    """
    it = sc.integrator
    if it.use_error_control or it.scheme not in _STABILITY_POLYNOMIAL:
        return
    coeffs = _STABILITY_POLYNOMIAL[it.scheme][::-1]
    h = it.max_step_size
    for p in added_poles(rig):
        if abs(np.polyval(coeffs, p * h)) > 1.0:
            lo, hi = 0.0, h
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if abs(np.polyval(coeffs, p * mid)) <= 1.0 else (lo, mid)
            raise ValueError(
                f"integrator.max_step_size = {h} s is unstable for {it.scheme} without error control: the "
                f"torque lag or gauge filter pole {p.real:.4g}{p.imag:+.4g}i 1/s (actuators.torque_loop_bandwidth, "
                f"sensors.gauge_filter_cutoff) needs max_step_size < {lo:.3g} s; valid: (0, {lo:.3g}) s, "
                "or use_error_control: true"
            )


#: Most integrator steps a run may take at least (duration / max_step_size): 4000 for the paper's
#: experiments; 2e6 steps take half an hour or more on one core.
MAX_STEPS = 2_000_000
#: Wall time of one integrator step of the closed-loop diagram, s: measured about 1 ms per RK3 step
#: of L1 on the design plant with the 1 ms sensors (0.3 ms on the truth plant at N = 2).
STEP_COST_S = 1.0e-3
#: Runs whose estimated wall time exceeds this get a warning on stderr before they start, s.
WARN_WALL_S = 300.0
#: Most memory a run's logged signals may take, bytes (:func:`log_bytes`): 1 GB.
MAX_LOG_BYTES = 1_000_000_000


def log_channels(sc: Scenario) -> int:
    """The number of logged channels of a run, at most: rho_d, tau, tau_hat, rho_mu, rho_est, theta_meas, rho,
    theta, q_e (4 links of ``modes_per_link``) and closure_error."""
    return 3 + 6 + 3 + 3 + 3 + 6 + 3 + 6 + 4 * sc.modes_per_link + 3


def log_bytes(sc: Scenario) -> float:
    """The memory of a run's logs, bytes: its samples (duration / log_period, and one) times the channels
    (:func:`log_channels`, and one for the time stamps) times 8 bytes."""
    samples = sc.duration / sc.log_period + 1.0
    return samples * (log_channels(sc) + 1) * 8.0


def check_cost(sc: Scenario, *, stream=None) -> float:
    """The least number of integrator steps of a run (duration / max_step_size); refuse absurd runs.

    Raises ValueError naming ``duration`` and ``integrator.max_step_size``
    when the run needs more than :data:`MAX_STEPS` steps (a step can only be
    shorter than ``max_step_size``, so this is a lower bound), and naming
    ``log_period`` when its logs would take more than :data:`MAX_LOG_BYTES`
    (:func:`log_bytes`); warns on
    ``stream`` (default stderr) when the estimated wall time,
    :data:`STEP_COST_S` per step, exceeds :data:`WARN_WALL_S`.
    """
    import sys

    step, step_name = sc.integrator.max_step_size, "integrator.max_step_size"
    if uses_discrete_plant(sc):
        step, step_name = sc.plant_stepper.time_step, "plant_stepper.time_step"
    steps = sc.duration / step
    if steps > MAX_STEPS:
        raise ValueError(
            f"duration = {sc.duration:g} s with {step_name} = {step:g} s needs at "
            f"least {steps:.3g} steps (about {steps * STEP_COST_S / 3600:.3g} h of wall time at {1e3 * STEP_COST_S:g} ms "
            f"per step); valid: at most "
            f"{MAX_STEPS:.0e} steps: shorten duration or raise {step_name.split('.')[-1]}"
        )
    memory = log_bytes(sc)
    if memory > MAX_LOG_BYTES:
        samples = sc.duration / sc.log_period
        raise ValueError(
            f"log_period = {sc.log_period:g} s over duration = {sc.duration:g} s logs {samples:.3g} samples of "
            f"{log_channels(sc)} channels, about {memory / 1e9:.3g} GB; valid: at most {MAX_LOG_BYTES / 1e9:g} GB "
            f"of logs (simulation.MAX_LOG_BYTES): raise log_period to at least "
            f"{sc.duration * (log_channels(sc) + 1) * 8.0 / MAX_LOG_BYTES:.3g} s or shorten duration"
        )
    wall = steps * STEP_COST_S
    if wall > WARN_WALL_S:
        print(f"warning: {sc.name}: at least {steps:.3g} integrator steps, about {wall / 60:.0f} min of wall time",
              file=sys.stderr if stream is None else stream, flush=True)
    return steps


def check_duration(sc: Scenario, *, stream=None) -> None:
    """The run's duration checked before anything is built: its cost (:func:`check_cost`, the long-run warning
    on ``stream``) and, with the settled reference, the manoeuvre and the time to settle after it
    (:func:`~drake_flexloop.systems.complete_reference.check_settle_duration`). Raises ValueError."""
    check_cost(sc, stream=stream)
    end = manoeuvre_end(sc)
    if reference_kind(sc) == "settled" and end is not None:
        check_settle_duration(sc.duration, end)


def reference_kind(sc: Scenario) -> str:
    """The scenario's mu-tip reference: ``controller.reference``, or when null "rigid" (the paper's rho_mud =
    rho_d), "dynamic" with the flexible feedforward (its own elastic motion)."""
    c = sc.controller
    if c.reference is not None:
        return c.reference
    return "dynamic" if c.feedforward == "flexible" else "rigid"


def paper_controller(sc: Scenario, rig: Rig):
    """The scenario's controller: the paper's eq. (54) with its settings (C1, mu, gains, feedforward, reference),
    or with ``controller.law`` that law (:class:`~drake_flexloop.systems.law_controller.LawController`, its
    parameters from ``controller.params`` and ``rig``). Raises ``LawError`` (a ValueError) for a law that cannot
    run."""
    c = sc.controller
    if c.law is not None:
        law, module = load_law(c.law)
        fn_name = c.law.rsplit(":", 1)[1]
        params = law_parameters(module, fn_name, rig, c.params)
        n_z = law_state_size(module, fn_name)
        if n_z and sc.sensors != "sampled":
            raise LawError(f"controller.law = {c.law!r} has a state of its own ({fn_name}_STATE_SIZE = {n_z}), which "
                           f"steps once per sample; valid: sensors 'sampled' (got {sc.sensors!r})")
        check_law(law, params, c.law, n_z)
        return LawController(law, params, mu=c.mu, C1=c.C1, name=c.law.rsplit("/", 1)[-1],
                             complete=reference_kind(sc) != "rigid", state_size=n_z,
                             sample_period=rig.params.sensors.sample_period)
    M_P = c.M_P if c.M_P is not None else rig.params.controller.M_P
    rig0 = build_rig(rig.params, modes_per_link=0) if c.feedforward != "paper" else None
    reference = "rigid" if reference_kind(sc) == "rigid" else "complete"
    return PassivityController(rig, C1=c.C1, mu=c.mu, M_P=M_P, Omega_c=c.Omega_c, zeta=c.zeta,
                               feedforward=c.feedforward, reference=reference, rig0=rig0)


def reference_source(sc: Scenario, rig: Rig, manoeuvre=None, path_correction=None) -> TrajectorySource:
    """The scenario's :class:`TrajectorySource`: its manoeuvre and, with a complete reference (static, dynamic,
    settled, or the flexible feedforward's), that reference over the run's duration on a 1 ms grid;
    ``path_correction``: a learned correction of the flexible feedforward's path
    (:func:`~drake_flexloop.systems.complete_reference.complete_reference`)."""
    manoeuvre = manoeuvre_of(sc, rig) if manoeuvre is None else manoeuvre
    kind = reference_kind(sc)
    if kind == "rigid":
        if path_correction is not None:
            raise ValueError("path_correction needs the flexible feedforward; valid: controller.feedforward 'flexible'")
        return TrajectorySource(manoeuvre)
    c = sc.controller
    args = dict(C1=c.C1, mu=c.mu, feedforward=c.feedforward, kind="dynamic" if kind == "settled" else kind,
                settle=kind == "settled", duration=sc.duration, step=min(DEFAULT_STEP, sc.duration), M_P=c.M_P)
    # the plan depends on the rig, the manoeuvre and these settings only: one build per process for each
    probe = np.linspace(0.0, float(manoeuvre.duration), 9)
    key = None if path_correction is not None else repr((rig.params, rig.N, rig.basis_name, sc.manoeuvre,
                                                         sorted(args.items()),
                                                         np.asarray(manoeuvre.eval(probe)).tobytes()))
    plan = _PLANS.get(key) if key is not None else None
    if plan is None:
        plan = complete_reference(rig, manoeuvre, path_correction=path_correction, **args)
        if key is not None:
            _PLANS[key] = plan
            while len(_PLANS) > _PLANS_KEPT:
                _PLANS.pop(next(iter(_PLANS)))
    return TrajectorySource(manoeuvre, complete=plan)


#: Complete references built in this process, by what they depend on (reference_source); the oldest go first.
_PLANS: dict = {}
_PLANS_KEPT = 8


def _compiled_loop(sc: Scenario, rig: Rig, damping, design_rig: Rig):
    """The scenario's loop as one :class:`~drake_flexloop.systems.compiled_loop.CompiledClosedLoop` (or, on the
    discrete truth plant, :class:`~drake_flexloop.systems.compiled_loop.CompiledDigitalLoop`), or None when its
    blocks are not all the package's own (``why_not_compiled``); the plant and the estimator of ``rig``, the
    controller of ``design_rig``, as in the blocks' diagram."""
    if sc.manoeuvre == "torque_pulse" or sc.estimator != "gauges":
        return None
    discrete = uses_discrete_plant(sc)
    params = rig.params
    if rig.N == 0 or (sc.plant == "design" and sc.mass_matrix != "reference"):
        return None
    plant = plant_system(rig, sc.plant, mass_matrix=sc.mass_matrix, forward_dynamics=sc.forward_dynamics,
                         baumgarte_rate=sc.baumgarte_rate, damping=damping,
                         time_step=sc.plant_stepper.time_step if discrete else 0.0, accuracy=sc.plant_stepper.accuracy)
    c = sc.controller
    estimator = MuTipEstimator(rig, mu=c.mu, C1=c.C1, sensors=params.sensors)
    controller = paper_controller(sc, design_rig)
    gauge_filter = gauge_filter_from_params(rig)
    sensors = None
    if sc.sensors == "sampled":
        sensors = SensorModel(rig, params.sensors, noise=sc.noise, seed=sc.seed, strain_input=gauge_filter is not None)
    if discrete:
        gauge_filter = None  # the discrete truth plant integrates the amplifiers itself
    actuators, friction = actuation_systems(rig, plant)  # as add_plant puts them in front of the plant
    if why_not_compiled(plant, estimator, controller, sensors, gauge_filter, actuators, friction) is not None:
        return None
    source = reference_source(sc, design_rig, manoeuvre_of(sc, rig))  # as the blocks' diagram builds it
    g = sc.guard
    tip_bound = g.max_tip_deflection_fraction if g.enabled else math.inf
    if discrete:
        K, every = _substeps(sc, plant.time_step)
        return CompiledDigitalLoop(plant, estimator, controller, source, sensors, substeps=K, tip_bound=tip_bound,
                                   check_each_step=every, actuators=actuators)
    h = _own_step(sc, rig)
    K, every = (1, True) if h is None else _substeps(sc, h)
    return compiled_closed_loop(plant, estimator, controller, source, sensors, gauge_filter, step=h, substeps=K,
                                tip_bound=tip_bound, check_each_step=every, actuators=actuators, friction=friction)


#: The most steps the self-stepping loop takes per discrete update: a diverging run stops at most
#: (MAX_SUBSTEPS - 1) steps after the guard's check trips.
MAX_SUBSTEPS = 10


def _substeps(sc: Scenario, h: float) -> tuple[int, bool]:
    """(K, every): steps of h per discrete update of the self-stepping loop (or samples per update of the
    digital loop on the discrete truth plant), and whether the loop's ``state_check`` covers every step.

    K is the largest K <= MAX_SUBSTEPS whose grid K h holds every time the run reads the loop (the
    duration, the log period, the sample times) and every time the guard checks it, as the guard counts
    them on the h grid: its state check every ``check_period_s`` (m steps, rounded up), its closure and
    energy checks. So K changes none of what a run reads. With m = 1 the guard checks every step, and the
    loop's check sums up all K steps of an update; with m > 1 the guard checks every m-th step, K divides
    m, and the loop's check is of the update's last step, the one the guard checks at its end.
    """
    times = (sc.duration, sc.log_period, *(sc.sample_times or ()))
    if not all(_on_grid(t, h) for t in times):
        return 1, True
    counts = [round(t / h) for t in times]
    every = True
    if sc.guard.enabled:
        m = max(1, math.ceil(sc.guard.check_period_s / h - 1e-9))
        every = m == 1
        counts += [m] if m > 1 else []  # m = 1: every step checked, whatever K
        counts += [max(1, math.ceil(p / h - 1e-9)) for p in (sc.guard.closure_check_period_s,
                                                           sc.guard.energy_check_period_s)]
    k = 0
    for c in counts:
        k = math.gcd(k, int(c))
    k = max(k, 1)
    return max(d for d in range(1, MAX_SUBSTEPS + 1) if k % d == 0), every


def _own_step(sc: Scenario, rig: Rig) -> float | None:
    """The step h (s) with which the compiled loop steps itself, or None (Drake's integrator steps it).

    When the scenario asks for Drake's fixed-step RK3 (``runge_kutta3`` without error control), the
    loop takes the very steps of h = ``max_step_size`` that integrator would, by the same formulas,
    K steps per discrete update (:func:`_substeps`): one Python call per K steps instead of 3 K derivative
    evaluations, and the sensors' samples in the same update. It needs every time a run reads the
    state on the step grid (to a billionth of a step): the sample period (sampled sensors), the log
    period, the duration and the sample times; otherwise None. (Drake may order an event on the grid a
    rounding error after the step's; the loop's outputs then still show the state due at that time.)
    """
    it = sc.integrator
    if it.scheme != "runge_kutta3" or it.use_error_control:
        return None
    h = float(it.max_step_size)
    times = [sc.duration, sc.log_period, *(sc.sample_times or ())]
    if sc.sensors == "sampled":
        T = float(rig.params.sensors.sample_period)
        if abs(T - h) > 1e-12 * h:
            return None
    if not all(_on_grid(t, h) for t in times):
        return None
    return h


def _controller_system(controller, sc: Scenario, rig: Rig) -> System:
    """The Drake System of the ``controller=`` argument of :func:`build_scenario`: the argument itself, or what the
    callable ``controller(sc, rig)`` returns; TypeError naming the argument and what it is (or returned) when that
    is not a System, ValueError when the System has no 6-vector output port ``tau``."""
    if isinstance(controller, System):
        system, what = controller, f"controller = {_shown_system(controller)}"
    elif callable(controller):
        name = getattr(controller, "__qualname__", None) or type(controller).__name__
        system = controller(sc, rig)
        what = f"controller = {name} returned {_shown_system(system)}"
        if not isinstance(system, System):
            raise TypeError(f"{what} ({type(system).__name__}), not a Drake System; valid: a callable "
                            "controller(scenario, rig) that returns a Drake System with an output port 'tau' (6)")
    else:
        raise TypeError(f"controller = {shown(controller)} ({type(controller).__name__}) is neither a Drake System "
                        "nor a callable returning one; valid: a System with an output port 'tau' (6 joint torques, "
                        "N m), a callable controller(scenario, rig) returning one, or None for the paper's controller")
    if not system.HasOutputPort("tau"):
        ports = [system.get_output_port(i).get_name() for i in range(system.num_output_ports())]
        raise ValueError(f"{what} has no output port 'tau' (its output ports: {', '.join(ports) or 'none'}); valid: "
                         "a System with an output port 'tau' (6 joint torques, N m)")
    size = system.GetOutputPort("tau").size()
    if size != 6:
        raise ValueError(f"{what}: its output port 'tau' has size {size}; valid: 6 (joint torques, N m)")
    return system


def _shown_system(value) -> str:
    """A System by its class and name, anything else by :func:`~drake_flexloop.model.strict_files.shown`."""
    if isinstance(value, System):
        return f"{type(value).__name__} {value.get_name()!r}"
    return shown(value)


def build_scenario(sc: Scenario, *, rig: Rig | None = None, controller=None, warm: bool = True,
                   compiled_loop: bool = False, path_correction=None, design_rig: Rig | None = None) -> BuiltScenario:
    """Build the Diagram of a scenario and, with ``warm`` (the default), warm its compiled kernels up.

    By default the loop is built of separate blocks (plant, sensors,
    amplifiers, estimator, controller, source, hold), which a user can
    inspect, replace and linearise. With ``compiled_loop=True``, for running
    it: a loop made only of the package's own blocks (the paper's controller
    with its feedforward, the gauge estimator, ideal or sampled sensors, the
    design plant, the continuous truth plant, or the discrete truth plant
    with the sampled sensors; with the rig's torque loop and joint friction,
    if on) is built as one
    system (:mod:`drake_flexloop.systems.compiled_loop`), the same loop at
    several times the speed; ``built.plant``, ``.controller`` and
    ``.estimator`` are then that system and ``built.compiled_loop`` is True.
    Any other loop is built of blocks as before. The compiled loop is float
    only: it cannot be linearised.

    The warm-up (:func:`warm_up`) simulates a few milliseconds on a context
    of its own, so that no run compiles inside its timed part; pass
    ``warm=False`` to build only (for the rig, the diagram's structure, or a
    linearisation).

    ``controller``: the system that closes the loop instead of the paper's
    eq. (54) (:func:`paper_controller`): any Drake System with an output
    port ``tau`` (6, N m) whose input ports are named after the signals of
    :mod:`drake_flexloop.systems.assembly` (``rho_mu``, ``rho_mu_dot``,
    ``rho``, ``rho_dot``, ``theta``, ``theta_dot``, ``strain``,
    ``strain_rate``, ``rho_d``, ``rhodot_d``, ``rhoddot_d``; any subset). Or
    a callable ``controller(scenario, rig)`` returning one. An output port
    ``tau_hat`` (3) is logged when present. Ignored for the open-loop torque
    pulse.

    ``path_correction``: with the flexible feedforward, a correction of the
    path it inverts (a learned one: :mod:`drake_flexloop.experiments.learning`).
    ``design_rig``: the rig the paper's controller's models are built from
    (the full feedforward's rigid rig, the complete reference); default
    ``rig`` (the estimator and a controller of your own get ``rig``).
    A sweep's parameter errors give the plant an adjusted rig and the
    controller the nominal one.

    Raises ValueError (or UnreachablePoseError) for an unreachable
    trajectory, infeasible gains, out-of-range parameters or a controller
    whose ports cannot be fed; SimulationFailedError if the warm-up's few
    milliseconds already fail to integrate.
    """
    t0 = time.perf_counter()
    check_duration(sc)
    rig = scenario_rig(sc) if rig is None else rig
    check_fixed_step(sc, rig)
    discrete = uses_discrete_plant(sc)
    if not discrete:
        check_fixed_step_filters(sc, rig)
    check_plant_stepper(sc, rig)
    damping = rig.params.flexibility.structural_damping()
    design_rig = rig if design_rig is None else design_rig
    b = DiagramBuilder()
    loop = (_compiled_loop(sc, rig, damping, design_rig)
            if compiled_loop and controller is None and path_correction is None else None)
    if loop is not None:
        return _build_compiled(sc, rig, b, loop, t0, warm)
    plant = add_plant(b, rig, sc.plant, mass_matrix=sc.mass_matrix, forward_dynamics=sc.forward_dynamics,
                      baumgarte_rate=sc.baumgarte_rate, damping=damping,
                      time_step=sc.plant_stepper.time_step if discrete else 0.0, accuracy=sc.plant_stepper.accuracy)
    loggers = {}
    period = sc.log_period
    ctl = estimator = sensors = source = torque_source = manoeuvre = built_hold = None
    if sc.manoeuvre == "torque_pulse":
        tp = sc.torque_pulse
        tau0 = np.zeros(6)
        if tp.t_on == 0.0:
            tau0[tp.joint - 1] = tp.torque
        torque_source = b.AddNamedSystem("torque_profile", ConstantVectorSource(tau0))
        b.Connect(torque_source.get_output_port(), tau_input(plant))
        loggers["tau"] = LogVectorOutput(torque_source.get_output_port(), b, period)
    else:
        manoeuvre = manoeuvre_of(sc, rig)
        source = b.AddNamedSystem("trajectory", reference_source(sc, design_rig, manoeuvre, path_correction))
        system = paper_controller(sc, design_rig) if controller is None else _controller_system(controller, sc, rig)
        ctl = b.AddNamedSystem("controller", system)
        c = sc.controller
        fb = add_feedback(b, rig, ctl, mu=c.mu, C1=c.C1, sensors=sc.sensors, estimator=sc.estimator,
                          references=source, seed=sc.seed, noise=sc.noise, torque_hold=not discrete,
                          plant_strains=discrete and rig.params.sensors.gauge_filter_cutoff is not None)
        fb.connect_plant(b, plant)
        estimator, sensors, built_hold = fb.estimator, fb.sensors, fb.hold
        loggers["rho_d"] = LogVectorOutput(source.GetOutputPort("rho_d"), b, period)
        loggers["tau"] = LogVectorOutput(fb.tau, b, period)
        if ctl.HasOutputPort("tau_hat"):
            loggers["tau_hat"] = LogVectorOutput(ctl.GetOutputPort("tau_hat"), b, period)
        loggers["rho_mu"] = LogVectorOutput(estimator.GetOutputPort("rho_mu"), b, period)
        loggers["rho_est"] = LogVectorOutput(estimator.GetOutputPort("rho"), b, period)
        # the exact estimator has no sensors: the controller reads the plant's own theta
        measured = sensors if sensors is not None else plant
        loggers["theta_meas"] = LogVectorOutput(measured.GetOutputPort("theta"), b, period)
    for name in ("rho", "theta", "q_e", "closure_error"):
        loggers[name] = LogVectorOutput(plant.GetOutputPort(name), b, period)
    diagram = b.Build()
    diagram.set_name(sc.name)
    built = BuiltScenario(sc, rig, diagram, plant, ctl, estimator, sensors, source, torque_source,
                          manoeuvre, built_hold, loggers, time.perf_counter() - t0)
    if warm:
        t1 = time.perf_counter()
        warm_up(built)
        built.compile_time_s = time.perf_counter() - t1
    return built


def _build_compiled(sc: Scenario, rig: Rig, b: DiagramBuilder, loop, t0: float, warm: bool) -> BuiltScenario:
    """:func:`build_scenario` with the compiled closed loop: the loop and the run's loggers."""
    loop = b.AddNamedSystem("closed_loop", loop)
    period = sc.log_period
    loggers = {name: LogVectorOutput(loop.GetOutputPort(port), b, period)
               for name, port in (("rho_d", "rho_d"), ("tau", "tau"), ("tau_hat", "tau_hat"), ("rho_mu", "rho_mu"),
                                  ("rho_est", "rho_est"), ("theta_meas", "theta_meas"))}
    for name in ("rho", "theta", "q_e", "closure_error"):
        loggers[name] = LogVectorOutput(loop.GetOutputPort(name), b, period)
    diagram = b.Build()
    diagram.set_name(sc.name)
    built = BuiltScenario(sc, rig, diagram, loop, loop, loop, loop if sc.sensors == "sampled" else None, None, None,
                          manoeuvre_of(sc, rig), None, loggers, time.perf_counter() - t0, compiled_loop=True)
    if warm:
        t1 = time.perf_counter()
        warm_up(built)
        built.compile_time_s = time.perf_counter() - t1
    return built


def warm_up(built: BuiltScenario) -> None:
    """Compile (or load from numba's on-disk cache) every compiled kernel the run will call, before it starts.

    Simulates two sensor sample periods (2 ms for the rig), or one step of
    the discrete truth plant if that is longer, no further than the
    scenario's duration, on a context of its own from the start pose, under
    the scenario's integrator and the divergence guard: every continuous,
    sampled and monitoring path of the run is called. A controller that
    keeps state on itself (not in its context) sees these calls too. The first run after an install compiles the
    kernels (seconds); later runs load them from the cache (a fraction of a
    second). :func:`build_scenario` calls it and reports its time as
    ``compile_time_s``, apart from the simulation's ``wall_time_s``.
    """
    d, sc = built.diagram, built.scenario
    sim = Simulator(d)
    ApplySimulatorConfig(sc.integrator.simulator_config(), sim)
    ctx = sim.get_mutable_context()
    built.plant.set_initial_pose(ctx, initial_pose(sc, built))
    monitor = RunMonitor(built.plant, built.rig, sc.guard)
    monitor.start(ctx)
    sim.set_monitor(monitor)
    sim.Initialize()
    # the sensors' periodic sample, the torque hold and the discrete plant's step each happen at least once
    window = max(2.0 * float(built.rig.params.sensors.sample_period), float(sc.plant_stepper.time_step))
    try:
        sim.AdvanceTo(min(sc.duration, window))
    except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise SimulationFailedError(
            f"the warm-up before the run failed at t = {ctx.get_time():.4f} s ({type(err).__name__}: {first})",
            time_s=ctx.get_time(),
        ) from err


def initial_pose(sc: Scenario, built: BuiltScenario) -> np.ndarray:
    """The payload pose [x, y, phi] (m, m, rad) a run of ``sc`` starts from: the scenario's ``initial_pose``, else
    its manoeuvre's at t = 0, else the rig's reference pose."""
    if sc.initial_pose is not None:
        return np.asarray(sc.initial_pose, dtype=float)
    if built.manoeuvre is not None:
        return built.manoeuvre.eval(0.0)[0]
    return built.rig.reference_pose


def run_scenario(sc: Scenario, *, progress=False, built: BuiltScenario | None = None,
                 controller=None) -> SimulationResult:
    """Simulate a scenario and return its logs and summary.

    The summary has ``rms_error_m`` / ``max_error_m`` (Euclidean x-y error of
    the payload mass centre against rho_d), ``rms_error_phi_rad`` /
    ``max_error_phi_rad``, ``max_tip_deflection_m`` (largest |v(l)| of any
    link), ``closure_error_max_m``, ``wall_time_s``, ``sim_time_s``,
    ``realtime_factor``, ``build_time_s`` (building the diagram) and
    ``compile_time_s`` (:func:`warm_up`: compiling or loading the kernels,
    outside ``wall_time_s``); and, if the scenario lists
    ``sample_times``, ``samples`` with ``t`` and ``rho`` ([x, y, phi] per
    time). A torque pulse is integrated up to its switch times and restarted
    there, never stepped across.

    ``max_tip_deflection_m`` and ``closure_error_max_m`` are maxima over every
    integrator step (the run's monitor), not only over the logged samples;
    the tracking errors come from the logs, whose period the scenario loader
    bounds (``log_period``). ``status`` is ``"ok"``; ``seed`` is the noise seed;
    ``estimator`` the scenario's (``gauges`` or ``exact``; None for a torque pulse).

    ``progress``: True prints a progress line on stderr about once a second
    of wall time with the time left (or pass a :class:`~drake_flexloop.experiments.guard.Progress`).

    Raises
    ------
    SimulationDiverged
        When the divergence guard (the scenario's ``guard`` block) trips: the
        time, the quantity, its value and the bound are in the message.
    SimulationFailedError
        When the integrator fails (a non-finite derivative, a step too small).
    """
    built = build_scenario(sc, controller=controller, compiled_loop=True) if built is None else built
    rig = built.rig
    sim = Simulator(built.diagram)
    ApplySimulatorConfig(sc.integrator.simulator_config(), sim)
    ctx = sim.get_mutable_context()
    pc = built.plant.GetMyMutableContextFromRoot(ctx)
    built.plant.set_initial_pose(ctx, initial_pose(sc, built))
    prog = progress if isinstance(progress, Progress) else (Progress(sc.duration, sc.name) if progress else None)
    monitor = RunMonitor(built.plant, rig, sc.guard, prog)
    monitor.start(ctx)
    sim.set_monitor(monitor)
    sim.Initialize()
    tau0 = None
    if built.hold is not None:
        # Start the held torque at the controller's initial output, not at zero. It needs the
        # sensors' first sample, which Initialize takes (and Initialize has logged the hold's
        # default at t = 0: that log row is corrected below).
        tau0 = built.controller.GetOutputPort("tau").Eval(built.controller.GetMyContextFromRoot(ctx)).copy()
        built.hold.GetMyMutableContextFromRoot(ctx).SetDiscreteState(tau0)
    # Stop at every discontinuity of the input (torque pulse) and at the sample times.
    stops = {sc.duration}
    if sc.sample_times:
        stops.update(t for t in sc.sample_times if t > 0)
    if built.torque_source is not None:
        tp = sc.torque_pulse
        stops.update(t for t in (tp.t_on, tp.t_off) if 0 < t < sc.duration)
    samples = {}
    if sc.sample_times and 0.0 in sc.sample_times:
        samples[0.0] = built.plant.GetOutputPort("rho").Eval(pc).copy()
    t_wall = time.perf_counter()
    for t_stop in sorted(stops):
        try:
            status = sim.AdvanceTo(t_stop)
        except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as err:
            if prog is not None:
                prog.done(ctx.get_time())
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            t_fail = getattr(err, "time_s", None)  # a plant that steps several steps per update says which failed
            t_fail = ctx.get_time() if t_fail is None else t_fail
            raise SimulationFailedError(
                f"the integration failed at t = {t_fail:.4f} s ({type(err).__name__}: {first}); "
                "a diverging run usually ends so",
                time_s=t_fail,
            ) from err
        if monitor.tripped is not None:
            if prog is not None:
                prog.done(ctx.get_time())
            raise monitor.tripped
        if not status.succeeded():
            raise SimulationFailedError(f"the simulation stopped at t = {ctx.get_time():.4f} s: "
                                        f"{status.FormatMessage()}", time_s=ctx.get_time())
        if built.torque_source is not None:
            tp = sc.torque_pulse
            tau = np.zeros(6)
            if tp.t_on <= t_stop < tp.t_off:
                tau[tp.joint - 1] = tp.torque
            tsc = built.torque_source.GetMyMutableContextFromRoot(ctx)
            built.torque_source.get_mutable_source_value(tsc).set_value(tau)
        if sc.sample_times and t_stop in sc.sample_times:
            samples[t_stop] = built.plant.GetOutputPort("rho").Eval(pc).copy()
    wall = time.perf_counter() - t_wall
    if prog is not None:
        prog.done(ctx.get_time())
    signals = {}
    t = None
    for name, lg in built.loggers.items():
        log = lg.FindLog(ctx)
        if t is None:
            t = log.sample_times().copy()
        signals[name] = log.data().T.copy()
    signals = {k: v[: len(t)] for k, v in signals.items()}
    if tau0 is not None and len(t) and t[0] == 0.0:
        signals["tau"][0] = tau0  # the torque applied from t = 0 (logged before the hold was set)
    signals["tip_deflection"] = rig.tip_deflections(signals["q_e"])
    summary = _summary(sc, signals, wall, built.build_time_s, t)
    summary["compile_time_s"] = float(built.compile_time_s)
    # maxima over every step, not only the logged samples
    summary["max_tip_deflection_m"] = max(summary["max_tip_deflection_m"], monitor.max_tip_deflection_m)
    summary["closure_error_max_m"] = max(summary["closure_error_max_m"], monitor.max_closure_error_m)
    summary["max_energy_j"] = monitor.max_energy_j
    summary["seed"] = sc.seed
    summary["status"] = "ok"
    if built.controller is not None:
        summary["controller"] = getattr(built.controller, "law_name", None) or _system_class_name(built.controller)
        if summary["controller"] != "PassivityController":
            summary["feedforward"] = None  # the scenario's eq. (54) feedforward is not in the loop
            summary["reference"] = None
    summary["num_derivative_evaluations"] = int(sim.get_integrator().get_num_derivative_evaluations())
    summary["num_steps"] = int(sim.get_integrator().get_num_steps_taken())
    if hasattr(built.plant, "stepper_counts"):
        summary["plant_stepper"] = {"time_step_s": built.plant.time_step, "accuracy": built.plant.accuracy,
                                    **built.plant.stepper_counts(ctx)}
    else:
        summary["plant_stepper"] = None
    if sc.sample_times:
        ts = sorted(samples)
        summary["samples"] = {"t": ts, "rho": [samples[k].tolist() for k in ts]}
    played = getattr(built.source, "complete", None) if built.source is not None else getattr(
        built.plant, "complete_reference", None)  # the compiled loop plays its reference itself
    return SimulationResult(sc, rig, t, signals, summary, reference=played)


def _system_class_name(system) -> str:
    """The class name of a system, without the scalar-type suffix of a TemplateSystem."""
    name = type(system).__name__
    marker = "_\N{MATHEMATICAL BOLD SCRIPT CAPITAL T}"  # TemplateSystem instantiations: Name_<T>float<U>
    return name[: name.index(marker)] if marker in name else name


#: The window of the residual vibration: the run's last RESIDUAL_WINDOW_S, when the manoeuvre has ended before it.
RESIDUAL_WINDOW_S = 1.0


def manoeuvre_end(sc: Scenario) -> float | None:
    """When the scenario's manoeuvre ends, s (the line's duration, five circle periods); None for a torque pulse."""
    if sc.manoeuvre == "line":
        return float(sc.line.duration)
    if sc.manoeuvre == "circle":
        return CIRCLE_PERIODS * float(sc.circle.period)
    return None


def _residual_vibration(sc: Scenario, s: dict, t) -> float | None:
    """The residual vibration after the move: the RMS tip deflection of links 4 and 5 (the gauged links of
    Fig. 8) over the run's last second, m, from the logged samples; None when the run ends less than a second
    after the manoeuvre, or for a torque pulse or a rigid rig."""
    end = manoeuvre_end(sc)
    tips = s["tip_deflection"]
    if end is None or sc.duration < end + RESIDUAL_WINDOW_S - 1e-9 or not tips.size or sc.modes_per_link == 0:
        return None
    window = np.asarray(t) >= sc.duration - RESIDUAL_WINDOW_S - 1e-9
    return float(np.sqrt(np.mean(tips[window][:, 2:4] ** 2)))


def _summary(sc: Scenario, s: dict, wall: float, build_time: float, t) -> dict:
    out = {
        "scenario": sc.name,
        "model": model_label(sc),
        "plant": sc.plant,
        "feedforward": sc.controller.feedforward if sc.manoeuvre != "torque_pulse" else None,
        "reference": reference_kind(sc) if sc.manoeuvre != "torque_pulse" else None,
        "sensors": sc.sensors,
        "estimator": sc.estimator if sc.manoeuvre != "torque_pulse" else None,
        "noise": sc.noise,
        "modes_per_link": sc.modes_per_link,
        "C1": sc.controller.C1,
        "mu": sc.controller.mu,
    }
    if "rho_d" in s:
        err = s["rho"] - s["rho_d"]
        exy = np.hypot(err[:, 0], err[:, 1])
        ephi = np.abs(wrap_angle(err[:, 2]))
        out.update(
            rms_error_m=float(np.sqrt(np.mean(exy**2))),
            max_error_m=float(exy.max()),
            rms_error_phi_rad=float(np.sqrt(np.mean(ephi**2))),
            max_error_phi_rad=float(ephi.max()),
            final_error_m=float(exy[-1]),
            final_error_phi_rad=float(ephi[-1]),
        )
    out["residual_tip_rms_m"] = _residual_vibration(sc, s, t)
    out.update(
        max_tip_deflection_m=float(np.abs(s["tip_deflection"]).max()) if s["tip_deflection"].size else 0.0,
        closure_error_max_m=float(np.abs(s["closure_error"][:, :2]).max()),
        wall_time_s=float(wall),
        sim_time_s=float(sc.duration),
        realtime_factor=float(sc.duration / wall) if wall > 0 else float("inf"),
        build_time_s=float(build_time),
    )
    return out
