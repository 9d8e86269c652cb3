"""Scenario files (``diagrams/*.yaml``): the schema of an experiment and its loader.

A scenario names the manoeuvre, the controller settings (C1, mu, gains,
feedforward), the plant fidelity, the sensors, the noise seed, the modes per
link, the integrator and its accuracy, the duration and the sample times.
Every field has a unit comment; fields with defaults may be omitted. Loading
is strict (unknown keys, wrong types and out-of-range values raise
``ValueError`` naming the dotted field), with the loader of
:mod:`drake_flexloop.model.strict_yaml`.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from pydrake.systems.analysis import SimulatorConfig

from drake_flexloop.experiments.guard import GuardConfig
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.model.strict_files import load_yaml, read_text, shown
from drake_flexloop.model.strict_yaml import build_dataclass
from drake_flexloop.resources import data_dir, default_rig_path

__all__ = [
    "IntegratorConfig",
    "PlantStepperConfig",
    "ControllerConfig",
    "LineConfig",
    "CircleConfig",
    "TorquePulseConfig",
    "Scenario",
    "load_scenario",
    "load_scenario_from_string",
    "validate_scenario",
    "resolve_model_path",
    "model_label",
    "with_model",
    "find_scenario_file",
    "shipped_scenarios",
]

IntegrationScheme = Literal[
    "runge_kutta2", "runge_kutta3", "runge_kutta5", "bogacki_shampine3", "radau1", "radau3",
    "implicit_euler", "explicit_euler", "semi_explicit_euler", "velocity_implicit_euler",
]


@dataclass
class IntegratorConfig:
    """Integrator settings, turned into Drake's ``SimulatorConfig``."""

    scheme: IntegrationScheme = "runge_kutta3"  # Drake integration scheme name
    accuracy: float = 1.0e-5  # error-control accuracy (relative, Drake's convention)
    max_step_size: float = 0.01  # s
    use_error_control: bool = True

    def simulator_config(self) -> SimulatorConfig:
        """The equivalent Drake ``SimulatorConfig``."""
        return SimulatorConfig(
            integration_scheme=self.scheme,
            max_step_size=self.max_step_size,
            accuracy=self.accuracy,
            use_error_control=self.use_error_control,
            target_realtime_rate=0.0,
        )


@dataclass
class PlantStepperConfig:
    """The truth plant's own time stepping (docs/design.md, "The truth plant's integration").

    ``time_step`` > 0 runs the truth plant as a discrete system
    (:class:`~drake_flexloop.systems.flexible_loop_plant.DiscreteFlexibleLoopPlant`):
    every ``time_step`` it samples its torque and integrates over the step
    with its compiled L-stable implicit integrator to ``accuracy``, at a cost
    nearly independent of the modes per link. It then stands in for the
    torque hold of the sampled sensors, so with ``sensors: sampled`` it must
    equal the sensors' sample period. 0 runs the continuous truth plant with
    ``integrator``. Used by the truth plant with sampled sensors or a torque
    pulse; with ideal sensors (a continuous controller) and on the design
    plant the continuous plant and ``integrator`` are used.
    """

    time_step: float = 0.0  # s; 0: the continuous truth plant
    accuracy: float = 1.0e-4  # local error tolerance (relative and absolute, max norm over q and qdot)


@dataclass
class ControllerConfig:
    """The passivity-based controller of eq. (54)."""

    C1: float = 0.5  # load-sharing parameter in (0, 1); C2 = 1 - C1
    mu: float = 0.8  # mu-tip parameter in [0, 1] (eq. 7)
    Omega_c: float = 2.3  # rad/s, eq. (56)
    zeta: float = 1.0  # eq. (56); must be >= 1 (docs/model.md section 6); the paper's 0.4 is infeasible
    feedforward: Literal["paper", "full", "flexible"] = "paper"  # paper: M_rhorho = M_P, C_rho = 0; full: eqs. (39), (45); flexible: the design plant's exact inverse (docs/tracking.md)
    reference: Literal["rigid", "static", "dynamic", "settled"] | None = None  # rho_mud: rigid = rho_d (the paper's); static, dynamic: eq. (47); settled: flexible's, links at rest after the move (docs/tracking.md); null: rigid, or dynamic with flexible
    M_P: tuple[float, float, float] | None = None  # kg, kg, kg m^2; null: the model file's controller.M_P
    law: str | None = None  # "module:function": a law of one's own (control/laws.py) instead of eq. (54); module.py beside the file, or an importable module
    params: dict[str, float | tuple[float, ...]] | None = None  # the law's parameters (numbers or lists of numbers), by name


@dataclass
class LineConfig:
    """The straight-line manoeuvre (docs/model.md section 7)."""

    start: tuple[float, float, float] = (-0.6, 0.8, 0.0)  # m, m, rad
    end: tuple[float, float, float] = (0.0, 0.8, 0.0)  # m, m, rad
    duration: float = 2.0  # s


@dataclass
class CircleConfig:
    """The circle manoeuvre (docs/model.md section 7): acceleration half-circle, 3 circles, deceleration half-circle."""

    center: tuple[float, float] = (-0.3, 0.75)  # m
    radius: float = 0.15  # m
    period: float = 2.0  # s, T (a choice: the paper does not give it)


@dataclass
class TorquePulseConfig:
    """An open-loop joint-torque pulse (benchmark S1): tau_joint = torque on [t_on, t_off)."""

    joint: int = 1  # 1..6
    torque: float = 1.0  # N m about +z
    t_on: float = 0.0  # s
    t_off: float = 0.5  # s


@dataclass
class Scenario:
    """One experiment: what to simulate, with what, for how long."""

    name: str  # short identifier, used for output file names
    description: str = ""
    model: str | None = None  # rig file; a relative path is relative to the scenario file; null: the paper's rig
    plant: Literal["design", "truth"] = "design"  # design: rigid MBP loop + eq. (46); truth: full flexible loop
    manoeuvre: Literal["line", "circle", "torque_pulse"] = "line"
    line: LineConfig = field(default_factory=LineConfig)
    circle: CircleConfig = field(default_factory=CircleConfig)
    torque_pulse: TorquePulseConfig = field(default_factory=TorquePulseConfig)
    initial_pose: tuple[float, float, float] | None = None  # m, m, rad; null: the manoeuvre's start
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sensors: Literal["sampled", "ideal"] = "sampled"  # sampled: encoders + strain gauges at sample_period
    estimator: Literal["gauges", "exact"] = "gauges"  # gauges: the rig's strain-gauge fit; exact: eqs. (7), (9) from the plant's coordinates (ideal sensors only)
    noise: bool = True  # sensor noise on (sampling stays when off)
    seed: int = 0  # noise seed
    modes_per_link: int = 2  # shape functions per link (0: rigid rig)
    basis: str | None = None  # assumed-mode basis; null: the model file's flexibility.basis
    mass_matrix: Literal["reference", "current"] = "reference"  # where Mhat_ee of (40) is evaluated (design plant)
    forward_dynamics: Literal["lilly_orin", "null_space"] = "lilly_orin"  # truth plant: eqs. (10-12) or (13-18)
    baumgarte_rate: float = 50.0  # 1/s, loop-closure stabilisation (Lilly-Orin)
    modal_damping_ratio: float | None = None  # structural damping ratio; null: the model file's
    duration: float = 4.0  # s
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    plant_stepper: PlantStepperConfig = field(default_factory=PlantStepperConfig)  # truth plant's own stepping
    log_period: float = 0.005  # s, sampling of the logged signals
    sample_times: tuple[float, ...] | None = None  # s, times reported in the JSON "samples" block
    guard: GuardConfig = field(default_factory=GuardConfig)  # divergence guard bounds (experiments/guard.py)


def _range(cond: bool, path: str, value, valid: str):
    if not cond:
        raise ValueError(f"{path} = {shown(value)} is out of range; valid: {valid}")


#: A scenario name is used as a file name: letters, digits, '_', '-', '.', not starting with '.'.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
#: Largest log period: the tracking RMS is computed from the logged samples (maxima come from every step).
MAX_LOG_PERIOD = 0.01  # s


def validate_scenario(sc: Scenario) -> Scenario:
    """Check ranges across the scenario; raise ValueError naming the field."""
    if not isinstance(sc.name, str) or not NAME_PATTERN.fullmatch(sc.name):
        raise ValueError(
            f"name = {shown(sc.name)} is not a valid scenario name; valid: 1-100 letters, digits, '_', '-' or '.', "
            "not starting with '.' (it names the output files)"
        )
    c = sc.controller
    check_C1(c.C1, name="controller.C1")
    check_mu(c.mu, name="controller.mu")
    _range(c.Omega_c > 0, "controller.Omega_c", c.Omega_c, "(0, inf) rad/s")
    _range(c.zeta >= 1.0, "controller.zeta", c.zeta,
           "[1, inf): with diagonal K_d and Lambda, eq. (56) has no real positive solution for zeta < 1 (docs/model.md section 6)")
    if c.law is not None and c.feedforward != "paper":
        raise ValueError(f"controller.feedforward = {shown(c.feedforward)} with controller.law = {c.law!r}: a law of one's "
                         "own computes its own torques; valid: no feedforward key (or 'paper') with a law")
    if c.params is not None and c.law is None:
        raise ValueError("controller.params without controller.law: the parameters are a law's; valid: name the law "
                         "('module:function') or leave params out")
    if c.feedforward == "flexible" and c.reference not in (None, "dynamic", "settled"):
        raise ValueError(f"controller.reference = {shown(c.reference)} with controller.feedforward = 'flexible': the "
                         "flexible feedforward's reference is its own elastic motion; valid: 'dynamic', 'settled' "
                         "or null")
    if c.feedforward == "flexible" and sc.manoeuvre != "torque_pulse" and sc.estimator != "gauges":
        raise ValueError(f"controller.feedforward = 'flexible' with estimator = {shown(sc.estimator)}: its reference is "
                         "what the gauge estimator reads on the design plant's desired motion; valid: estimator "
                         "'gauges'")
    if c.reference == "settled" and c.feedforward != "flexible":
        raise ValueError(f"controller.reference = 'settled' with controller.feedforward = {shown(c.feedforward)}: only the "
                         "flexible feedforward carries the torques of the settled path; valid: feedforward 'flexible'")
    if c.M_P is not None:
        for i, m in enumerate(c.M_P):
            _range(m > 0, f"controller.M_P[{i}]", m, "(0, inf)")
    if sc.manoeuvre != "torque_pulse" and sc.estimator == "exact" and sc.sensors != "ideal":
        raise ValueError(
            f"estimator = 'exact' with sensors = {shown(sc.sensors)}: the exact mu-tip of eqs. (7), (9) reads the plant's "
            "coordinates, not sampled encoders and gauges; valid: sensors = 'ideal' with estimator = 'exact', "
            "or estimator = 'gauges'"
        )
    _range(sc.duration > 0, "duration", sc.duration, "(0, inf) s")
    _range(sc.modes_per_link >= 0, "modes_per_link", sc.modes_per_link, "integers >= 0")
    _range(0 < sc.log_period <= MAX_LOG_PERIOD, "log_period", sc.log_period,
           f"(0, {MAX_LOG_PERIOD:g}] s (the tracking errors are computed from the logged samples)")
    _range(sc.baumgarte_rate >= 0, "baumgarte_rate", sc.baumgarte_rate, "[0, inf) 1/s")
    if sc.modal_damping_ratio is not None:
        _range(sc.modal_damping_ratio >= 0, "modal_damping_ratio", sc.modal_damping_ratio, "[0, inf)")
    it = sc.integrator
    _range(it.accuracy > 0, "integrator.accuracy", it.accuracy, "(0, inf)")
    _range(it.max_step_size > 0, "integrator.max_step_size", it.max_step_size, "(0, inf) s")
    ps = sc.plant_stepper
    _range(ps.time_step >= 0 and ps.time_step < float("inf"), "plant_stepper.time_step", ps.time_step,
           "[0, inf) s (0: the continuous truth plant)")
    _range(0 < ps.accuracy < 0.1, "plant_stepper.accuracy", ps.accuracy, "(0, 0.1)")
    ln = sc.line
    _range(ln.duration > 0, "line.duration", ln.duration, "(0, inf) s")
    ci = sc.circle
    _range(ci.radius > 0, "circle.radius", ci.radius, "(0, inf) m")
    _range(ci.period > 0, "circle.period", ci.period, "(0, inf) s")
    tp = sc.torque_pulse
    _range(1 <= tp.joint <= 6, "torque_pulse.joint", tp.joint, "1..6")
    _range(0 <= tp.t_on < tp.t_off, "torque_pulse.t_off", tp.t_off, f"(t_on = {tp.t_on}, inf) s")
    g = sc.guard
    _range(g.max_tip_deflection_fraction > 0, "guard.max_tip_deflection_fraction", g.max_tip_deflection_fraction,
           "(0, inf) (of the link length)")
    _range(g.max_closure_error_m > 0, "guard.max_closure_error_m", g.max_closure_error_m, "(0, inf) m")
    _range(g.energy_factor >= 1, "guard.energy_factor", g.energy_factor, "[1, inf)")
    _range(g.energy_check_period_s > 0, "guard.energy_check_period_s", g.energy_check_period_s, "(0, inf) s")
    _range(g.check_period_s > 0, "guard.check_period_s", g.check_period_s, "(0, inf) s")
    _range(g.closure_check_period_s > 0, "guard.closure_check_period_s", g.closure_check_period_s, "(0, inf) s")
    if sc.sample_times is not None:
        for i, t in enumerate(sc.sample_times):
            _range(0 <= t <= sc.duration, f"sample_times[{i}]", t, f"[0, duration = {sc.duration}] s")
    return sc


def _resolve_law(sc: Scenario, base_dir: Path) -> Scenario:
    """``sc`` with ``controller.law``'s module made a file path when ``base_dir`` holds ``module.py``."""
    law = sc.controller.law
    if law is None or law.count(":") != 1:
        return sc
    mod, fn = law.split(":")
    path = Path(mod) if mod.endswith(".py") else Path(f"{mod.replace('.', '/')}.py")
    path = path if path.is_absolute() else base_dir / path
    if path.is_file():
        return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law=f"{path.resolve()}:{fn}"))
    return sc


def _resolve_model(sc: Scenario, base_dir: Path) -> Scenario:
    """``sc`` with ``model`` made absolute against ``base_dir``; ValueError if it names no file. A law's module
    beside the file is named by its path (:func:`_resolve_law`)."""
    sc = _resolve_law(sc, base_dir)
    if sc.model is None:
        return sc
    p = Path(sc.model).expanduser()
    if not p.is_absolute():
        p = (base_dir / p).resolve()
    if not p.is_file():
        what = ("is a directory" if p.is_dir() else
                "is not a regular file (a FIFO, a device or a symbolic link loop)" if os.path.lexists(p) else
                "does not exist")
        raise ValueError(f"model = {sc.model!r}: the rig file {str(p)!r} {what}; valid: a path to a rig YAML file "
                         "(relative paths are relative to the scenario file), or null for the paper's rig")
    return dataclasses.replace(sc, model=str(p))


def load_scenario_from_string(text: str, *, source: str = "<string>", base_dir=None) -> Scenario:
    """Parse and validate a scenario from YAML text.

    A relative ``model:`` path resolves against ``base_dir`` (the scenario
    file's folder; default the working directory).
    """
    data = load_yaml(text, source=source, drake_tags=True, private=False)  # StrictYamlError names the source
    try:
        sc = build_dataclass(Scenario, data)
        sc = validate_scenario(sc)
        return _resolve_model(sc, Path.cwd() if base_dir is None else Path(base_dir))
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def find_scenario_file(path) -> Path:
    """The scenario file of ``path``: a file path, else a name in the shipped ``diagrams/``.

    ``x_translation_c050`` and ``x_translation_c050.yaml`` both find the
    shipped file when no such file exists in the working directory.
    """
    p = Path(path).expanduser()
    if p.is_file():
        return p
    shipped = data_dir("diagrams")
    name = p.name if p.suffix == ".yaml" else f"{p.name}.yaml"
    if p.parent == Path(".") and (shipped / name).is_file():
        return shipped / name
    if p.is_dir():
        raise ValueError(f"scenario {str(path)!r} is a directory; valid: a scenario YAML file or a name in "
                         f"diagrams/ ({', '.join(shipped_scenarios())})")
    if os.path.lexists(p):  # a FIFO, a device, a symbolic link loop: the reader refuses it, naming what it is
        return p
    raise ValueError(f"scenario {str(path)!r} does not exist; valid: a scenario YAML file or a name in "
                     f"diagrams/ ({', '.join(shipped_scenarios())})")


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``diagrams/``."""
    return sorted(f.stem for f in data_dir("diagrams").glob("*.yaml"))


def load_scenario(path) -> Scenario:
    """Load a scenario file (a path, or a name of the shipped ``diagrams/``).

    The file is read by the strict reader (:mod:`drake_flexloop.model.strict_files`):
    a regular file of at most 1 MB in UTF-8, else ``StrictFileError`` (an
    ``OSError`` and a ``ValueError``) naming it and what is wrong."""
    p = find_scenario_file(path)
    text = read_text(p, what="scenario file", valid="a scenario YAML file")  # StrictFileError names it
    return load_scenario_from_string(text, source=str(path), base_dir=p.resolve().parent)


def resolve_model_path(sc: Scenario) -> Path:
    """The rig file of a scenario: its ``model`` (absolute after loading), else the paper's rig."""
    return default_rig_path() if sc.model is None else Path(sc.model)


def model_label(sc: Scenario) -> str:
    """The scenario's rig file as a summary names it: ``models/<name>`` for a shipped one (wherever the
    package is installed), else its path."""
    path = resolve_model_path(sc).resolve()
    if path.parent == data_dir("models").resolve():
        return f"models/{path.name}"
    return str(path)


def with_model(sc: Scenario, model) -> Scenario:
    """``sc`` with its rig file replaced by ``model``: a path (relative to the working directory), or
    a shipped file by name (``testbed.yaml``, ``models/rig.yaml``) when no such file is there."""
    p = Path(model).expanduser()
    shipped = data_dir("models") / p.name
    if not p.exists() and str(p.parent) in (".", "models") and shipped.is_file():
        p = shipped
    if not p.is_file():
        names = ", ".join(sorted(f.name for f in data_dir("models").glob("*.yaml")))
        raise ValueError(f"model = {str(model)!r} is not a file; valid: a rig YAML file (relative to the working "
                         f"directory) or a shipped one: {names}")
    return _resolve_model(dataclasses.replace(sc, model=str(p)), Path.cwd())


def replace(sc: Scenario, **changes) -> Scenario:
    """A validated copy of ``sc`` with top-level fields changed."""
    return validate_scenario(dataclasses.replace(sc, **changes))
