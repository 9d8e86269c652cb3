"""Parameters of the two-arm rig: dataclass schemas, YAML loading, validation.

The schemas mirror ``models/testbed.yaml`` key for key (docs/model.md sections
2-6, SI units). :func:`load_rig` parses a file with Drake's YAML reader
(``pydrake.common.yaml.yaml_load_data``) and builds the dataclasses with a
strict loader driven by the type hints below, so that every problem is found
once, at load, and reported as a ``ValueError`` that names the dotted field
path, the bad value and the valid range, e.g.::

    models/testbed.yaml: bodies.B1.link.EI = -39.3 is out of range; valid: (0, inf)

Drake's ``yaml_load_typed`` is not used because it accepts what this loader
must reject (``2.0`` for an int, the string ``"39.3"`` for a float, lists of
any length) and does not report dotted paths.

The dataclasses are not frozen (the convention of Drake's YAML schemas) but
are to be treated as read-only: make modified copies with
``dataclasses.replace`` or the helpers :func:`scale_payload`,
:func:`scale_EI` and :func:`with_modes_per_link`, which validate their
result. Fixed-length vectors are tuples.

Conventions (docs/model.md section 3): a segment's first moment ``c`` and second moment
``J`` (polar, about z) are taken about its *inboard* end, along its axis.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydrake.common.yaml import yaml_load_data

from drake_flexloop.resources import default_rig_path

__all__ = [
    "DEFAULT_RIG_PATH",
    "RigidSegment",
    "FlexibleLink",
    "FlexibleBody",
    "Base",
    "Elbows",
    "Bodies",
    "Motors",
    "Options",
    "Flexibility",
    "StructuralDamping",
    "DAMPING_MODELS",
    "check_structural_damping",
    "Sensors",
    "Actuators",
    "ControllerParams",
    "LineTrajectory",
    "CircleTrajectory",
    "Trajectories",
    "RigParams",
    "load_rig",
    "load_rig_from_string",
    "build_dataclass",
    "validate_rig",
    "effective_b5_stator",
    "scale_payload",
    "scale_EI",
    "with_modes_per_link",
    "check_C1",
    "check_mu",
]

#: The rig of the paper, ``models/testbed.yaml`` at the repository root.
DEFAULT_RIG_PATH = default_rig_path()

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]
ElbowSide = Literal["outward", "inward"]


# --- Field rules ------------------------------------------------------------


@dataclass(frozen=True)
class _Interval:
    """Valid interval of a number (of each entry, for a tuple field)."""

    low: float
    high: float
    low_closed: bool
    high_closed: bool

    def ok(self, x: float) -> bool:
        above = x >= self.low if self.low_closed else x > self.low
        below = x <= self.high if self.high_closed else x < self.high
        return above and below

    def __str__(self) -> str:
        def fmt(v: float) -> str:
            return "inf" if math.isinf(v) else f"{v:g}"

        return (
            f"{'[' if self.low_closed else '('}{fmt(self.low)}, "
            f"{fmt(self.high)}{']' if self.high_closed else ')'}"
        )


@dataclass(frozen=True)
class _NonEmpty:
    """A string with at least one non-blank character."""

    def ok(self, s: str) -> bool:
        return bool(s.strip())

    def __str__(self) -> str:
        return "a non-empty string"


_POSITIVE = _Interval(0.0, math.inf, False, False)
_NONNEGATIVE = _Interval(0.0, math.inf, True, False)
_OPEN_UNIT = _Interval(0.0, 1.0, False, False)
_CLOSED_UNIT = _Interval(0.0, 1.0, True, True)


def _rule(rule: _Interval | _NonEmpty) -> Any:
    """A dataclass field (no default) whose value must satisfy ``rule``."""
    return field(metadata={"rule": rule})


def _rule_default(rule: _Interval | _NonEmpty, default: Any) -> Any:
    """A dataclass field with ``default`` whose value (unless null) must satisfy ``rule``."""
    return field(default=default, metadata={"rule": rule})


def _number(name: str, value) -> float:
    """``value`` as a float, else ValueError naming ``name`` (bool and strings are not numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r} has the wrong type; expected a number")
    return float(value)


def check_C1(C1, name: str = "C1") -> float:
    """The load share ``C1`` of arm 1 as a float in (0, 1) (eq. 28; C2 = 1 - C1), else ValueError.

    The paper excludes C1 = 0 and C2 = 0 (Section 4): each arm carries part
    of the load. ``name`` is the parameter's name in the message (for
    example ``controller.C1``).
    """
    x = _number(name, C1)
    if not (math.isfinite(x) and _OPEN_UNIT.ok(x)):
        raise ValueError(
            f"{name} = {C1!r} is out of range; valid: (0, 1) (load share of arm 1, C2 = 1 - C1; "
            "the paper disallows C1 = 0 and C2 = 0, Section 4)"
        )
    return x


def check_mu(mu, name: str = "mu") -> float:
    """The mu-tip parameter ``mu`` as a float in [0, 1] (eqs. 7-9), else ValueError.

    mu = 0 gives the joint-only output, mu = 1 the payload itself.
    """
    x = _number(name, mu)
    if not (math.isfinite(x) and _CLOSED_UNIT.ok(x)):
        raise ValueError(f"{name} = {mu!r} is out of range; valid: [0, 1] (eq. 7: mu = 0 joints only, 1 the payload)")
    return x


# --- Schemas ----------------------------------------------------------------


@dataclass
class RigidSegment:
    """A rigid segment: a rotor, a stator or the payload (Table 1).

    Moments are about the segment's inboard end, along its axis.
    """

    length: float = _rule(_POSITIVE)  # m, inboard end to outboard end
    mass: float = _rule(_POSITIVE)  # kg
    first_moment: float  # kg m, c
    second_moment: float = _rule(_NONNEGATIVE)  # kg m^2, J (polar, about z)

    @property
    def com_offset(self) -> float:
        """Distance c/m of the mass centre from the inboard end, in m."""
        return self.first_moment / self.mass

    @property
    def centroidal_inertia(self) -> float:
        """Polar moment of inertia about the mass centre, J - c^2/m, in kg m^2."""
        return self.second_moment - self.first_moment**2 / self.mass


@dataclass
class FlexibleLink:
    """A uniform Euler-Bernoulli link, clamped to its rotor (docs/model.md section 4)."""

    length: float = _rule(_POSITIVE)  # m
    mass: float = _rule(_POSITIVE)  # kg, spread uniformly over the length
    EI: float = _rule(_POSITIVE)  # N m^2, bending stiffness

    @property
    def mass_per_length(self) -> float:
        """Mass per unit length m/l, in kg/m."""
        return self.mass / self.length


@dataclass
class FlexibleBody:
    """One of B1, B2, B4, B5: rigid rotor + flexible link + rigid stator."""

    rotor: RigidSegment  # inboard, at the body's inboard joint
    link: FlexibleLink  # clamped to the rotor's outboard end
    stator: RigidSegment  # outboard, clamped to the link tip

    @property
    def length(self) -> float:
        """Joint-to-joint length of the body (undeformed), in m."""
        return self.rotor.length + self.link.length + self.stator.length


@dataclass
class Base:
    """The ground B0 between joint 1 and joint 6 (docs/model.md section 2)."""

    length: float = _rule(_POSITIVE)  # m, joint 1 to joint 6
    joint1_position: Vec2  # m, (x, y) of joint 1 in F0; a choice

    @property
    def joint6_position(self) -> Vec2:
        """(x, y) of joint 6 in F0, joint 1 minus (length, 0), in m."""
        x, y = self.joint1_position
        return (x - self.length, y)


@dataclass
class Elbows:
    """Elbow branch of each arm's inverse kinematics (docs/model.md section 2, a choice).

    ``"outward"``: arm 1's elbow (joint 2) lies on the x > 0 side of the line
    joint 1 - joint 3, and arm 2's elbow (joint 5) on the x < -0.6 side of
    the line joint 6 - joint 4; ``"inward"`` is the other branch.
    """

    arm1: ElbowSide  # "outward" or "inward", joint 2
    arm2: ElbowSide  # "outward" or "inward", joint 5


@dataclass
class Bodies:
    """The four flexible bodies, named as in the paper (B3 is the payload)."""

    B1: FlexibleBody  # arm 1, joint 1 to joint 2
    B2: FlexibleBody  # arm 1, joint 2 to joint 3
    B4: FlexibleBody  # arm 2, joint 4 to joint 5
    B5: FlexibleBody  # arm 2, joint 5 to joint 6

    @property
    def in_chain_order(self) -> tuple[FlexibleBody, FlexibleBody, FlexibleBody, FlexibleBody]:
        """(B1, B2, B4, B5), the order of the chain from ground to ground."""
        return (self.B1, self.B2, self.B4, self.B5)


@dataclass
class Motors:
    """Motor rotor inertias reflected through the gearheads (Table 2).

    They act on the *relative* joint rates:
    T_motor = 1/2 sum_n I_m,n thetadot_n^2.
    """

    rotor_inertia: Vec6 = _rule(_NONNEGATIVE)  # kg m^2, joints 1..6


@dataclass
class Options:
    """Readings of the tables where the paper is ambiguous (choices)."""

    # If true, the B5 stator's second moment already contains joint 6's motor
    # inertia; see effective_b5_stator(). false = tables as printed (docs/model.md section 3).
    count_joint6_motor_in_b5_stator: bool


#: The structural damping models of :class:`StructuralDamping` (docs/model.md section 11).
DAMPING_MODELS = ("none", "ratio", "rayleigh", "per_mode")
#: The fields of :class:`StructuralDamping` each model uses (the others must stay at their defaults).
_DAMPING_FIELDS = {"none": (), "ratio": ("ratio",), "rayleigh": ("rayleigh_alpha", "rayleigh_beta"),
                   "per_mode": ("ratios",)}


@dataclass
class StructuralDamping:
    """Structural damping D_ee of the elastic coordinates (docs/model.md section 11).

    ``model``: ``"none"`` (D = 0, the paper's), ``"ratio"`` (every mode of
    (K_ee, Mhat_ee) at the reference pose gets the damping ratio ``ratio``),
    ``"rayleigh"`` (D_ee = rayleigh_alpha Mhat_ee + rayleigh_beta K_ee) or
    ``"per_mode"`` (mode k, lowest first, gets ``ratios[k]``; the modes
    beyond the list take its last value). Only the fields of the chosen
    model may be set (checked by :func:`validate_rig`).
    """

    model: Literal["none", "ratio", "rayleigh", "per_mode"] = "none"
    ratio: float = field(default=0.0, metadata={"rule": _NONNEGATIVE})  # dimensionless, model "ratio"
    rayleigh_alpha: float = field(default=0.0, metadata={"rule": _NONNEGATIVE})  # 1/s, mass-proportional
    rayleigh_beta: float = field(default=0.0, metadata={"rule": _NONNEGATIVE})  # s, stiffness-proportional
    ratios: tuple[float, ...] = field(default=(), metadata={"rule": _NONNEGATIVE})  # dimensionless, lowest mode first


@dataclass
class Flexibility:
    """Assumed-mode discretisation of the links (docs/model.md section 4) and their damping (section 11)."""

    basis: str = _rule(_NonEmpty())  # basis name, e.g. "clamped_free" (checked by beam.py)
    modes_per_link: int = _rule(_NONNEGATIVE)  # count, for simulation
    analysis_modes_per_link: int = _rule(_NONNEGATIVE)  # count, for eigenproblem (22)
    # dimensionless: the constant-ratio case of `damping`, kept for existing files (> 0 only with damping.model none)
    modal_damping_ratio: float = field(default=0.0, metadata={"rule": _NONNEGATIVE})
    damping: StructuralDamping = field(default_factory=StructuralDamping)  # structural damping model

    def structural_damping(self) -> StructuralDamping:
        """The damping in force: ``damping``, or a positive ``modal_damping_ratio`` as the model "ratio"."""
        if self.damping.model == "none" and self.modal_damping_ratio > 0:
            return StructuralDamping(model="ratio", ratio=self.modal_damping_ratio)
        return self.damping


@dataclass
class Sensors:
    """Encoders and strain gauges of Section 6 of the paper (docs/model.md section 5)."""

    encoder_counts_per_rev: int = _rule(_POSITIVE)  # counts per joint revolution
    gauge_positions_link4: Vec3  # m from the root of link 4, in (0, link length)
    gauge_positions_link5: Vec3  # m from the root of link 5, in (0, link length)
    gauge_distance_from_neutral_axis: float = _rule(_POSITIVE)  # m; strain = this * v''
    strain_noise_std: float = _rule(_NONNEGATIVE)  # strain (dimensionless), per sample
    sample_period: float = _rule(_POSITIVE)  # s
    # Signal conditioning (docs/model.md sections 17-18); null = off (today's ideal chain).
    gauge_filter_cutoff: float | None = _rule_default(_POSITIVE, None)  # Hz, amplifier low-pass on the strains
    gauge_filter_order: int = 2  # 1 or 2 (2: damping gauge_filter_damping)
    gauge_filter_damping: float = _rule_default(_POSITIVE, 0.7071067811865476)  # dimensionless, 2nd order only
    adc_bits: int | None = None  # bits of the strain ADC, 1..32; with adc_range
    adc_range: float | None = _rule_default(_POSITIVE, None)  # strain, full scale +-adc_range
    encoder_rate_filter_cutoff: float | None = _rule_default(_POSITIVE, None)  # Hz, low-pass after differencing
    strain_rate_filter_cutoff: float | None = _rule_default(_POSITIVE, None)  # Hz, low-pass after differencing the strains


@dataclass
class Actuators:
    """The motors' torque loop and the joints' friction (docs/model.md sections 15-16); defaults off.

    ``torque_loop_bandwidth`` null and ``torque_limit`` null give the ideal
    torque source of the paper's model; zero friction gives frictionless joints.
    """

    torque_loop_bandwidth: float | None = _rule_default(_POSITIVE, None)  # Hz, first-order lag 1/(1 + s/(2 pi f))
    torque_limit: Vec6 | None = _rule_default(_POSITIVE, None)  # N m per joint, |tau| <= limit
    viscous_friction: Vec6 = _rule_default(_NONNEGATIVE, (0.0,) * 6)  # N m s/rad per joint
    coulomb_friction: Vec6 = _rule_default(_NONNEGATIVE, (0.0,) * 6)  # N m per joint
    coulomb_velocity_scale: float = _rule_default(_POSITIVE, 0.01)  # rad/s, tanh(thetadot / scale) smoothing


@dataclass
class ControllerParams:
    """The controller of eq. (54) and its gains by eq. (56) (docs/model.md section 6).

    The controller's payload model ``M_P`` is separate from the plant's.
    """

    M_P: Vec3 = _rule(_POSITIVE)  # kg, kg, kg m^2: diag of M_rhorho
    Omega_c: float = _rule(_POSITIVE)  # rad/s, closed-loop bandwidth in (56)
    zeta_paper: float = _rule(_POSITIVE)  # dimensionless, the paper's (infeasible in 56)
    zeta: float = _rule(_POSITIVE)  # dimensionless, the value used
    mu_line: float = _rule(_CLOSED_UNIT)  # dimensionless, mu of (9), line manoeuvre
    mu_circle: float = _rule(_CLOSED_UNIT)  # dimensionless, mu of (9), circle manoeuvre
    C1: float = _rule(_OPEN_UNIT)  # dimensionless, load share of arm 1

    @property
    def C2(self) -> float:
        """Load share of arm 2, C2 = 1 - C1 (the paper, after eq. 9)."""
        return 1.0 - self.C1


@dataclass
class LineTrajectory:
    """The line manoeuvre of docs/model.md section 7 (quintic in arm 1's joint angles)."""

    start: Vec3  # m, m, rad: payload [x, y, phi] at t = 0
    end: Vec3  # m, m, rad: payload [x, y, phi] at t = duration
    duration: float = _rule(_POSITIVE)  # s


@dataclass
class CircleTrajectory:
    """The circle manoeuvre of docs/model.md section 7 (phi = 0 throughout)."""

    center: Vec2  # m, (x, y)
    radius: float = _rule(_POSITIVE)  # m
    period: float = _rule(_POSITIVE)  # s, T (a choice: the paper gives none)


@dataclass
class Trajectories:
    """The two reference manoeuvres of the paper's experiments."""

    line: LineTrajectory
    circle: CircleTrajectory


@dataclass
class RigParams:
    """Everything about the rig: the top level of ``models/testbed.yaml``."""

    base: Base
    elbows: Elbows
    bodies: Bodies
    payload: RigidSegment  # B3; moments about joint 3 along the payload axis
    motors: Motors
    options: Options
    flexibility: Flexibility
    sensors: Sensors
    controller: ControllerParams
    reference_pose: Vec3  # m, m, rad: payload [x, y, phi] of Table 3
    trajectories: Trajectories
    actuators: Actuators = field(default_factory=Actuators)  # torque loop and friction (default: ideal)


# --- Strict loader ----------------------------------------------------------


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _type_name(schema: Any) -> str:
    if typing.get_origin(schema) is Literal:
        return " or ".join(repr(a) for a in typing.get_args(schema))
    return getattr(schema, "__name__", str(schema))


def _wrong_type(path: str, value: Any, expected: str) -> ValueError:
    hint = ""
    if isinstance(value, str) and expected in ("a float", "an int"):
        try:
            finite = math.isfinite(float(value))
        except ValueError:
            finite = False
        if finite:
            if "e" in value.lower():
                hint = (
                    " (YAML 1.1 reads an exponent number as a float only with a"
                    " '.' and a signed exponent: write 1.0e-6 or 1.0e+3)"
                )
            else:
                hint = " (a number in quotes is a string: drop the quotes)"
    return ValueError(
        f"{path} = {value!r} ({type(value).__name__}) has the wrong type;"
        f" expected {expected}{hint}"
    )


def _build(schema: Any, data: Any, path: str) -> Any:
    """Build a value of type ``schema`` from plain YAML data, strictly."""
    if dataclasses.is_dataclass(schema):
        where = path or "the top level"
        names = [f.name for f in dataclasses.fields(schema)]
        if not isinstance(data, dict):
            raise ValueError(
                f"{where}: expected a mapping with keys {', '.join(names)};"
                f" got {type(data).__name__} {data!r}"
            )
        for key in data:
            if key not in names:
                raise ValueError(
                    f"{_join(path, str(key))}: unknown key; valid keys of"
                    f" {where}: {', '.join(names)}"
                )
        hints = typing.get_type_hints(schema)
        kwargs = {}
        for f in dataclasses.fields(schema):
            sub = _join(path, f.name)
            if f.name not in data:
                if f.default is not dataclasses.MISSING:
                    kwargs[f.name] = f.default
                    continue
                if f.default_factory is not dataclasses.MISSING:
                    kwargs[f.name] = f.default_factory()
                    continue
                raise ValueError(f"{sub}: missing key (expected {_type_name(hints[f.name])})")
            value = _build(hints[f.name], data[f.name], sub)
            rule = f.metadata.get("rule")
            if rule is not None and value is not None:
                items = value if isinstance(value, tuple) else (value,)
                for i, item in enumerate(items):
                    if not rule.ok(item):
                        at = f"{sub}[{i}]" if isinstance(value, tuple) else sub
                        raise ValueError(f"{at} = {item!r} is out of range; valid: {rule}")
            kwargs[f.name] = value
        return schema(**kwargs)

    origin = typing.get_origin(schema)
    if origin is dict:
        # a mapping of names to numbers or lists of numbers (a law's parameters)
        if not isinstance(data, dict):
            raise _wrong_type(path, data, "a mapping of names to numbers or lists of numbers")
        out = {}
        for key, value in data.items():
            if not isinstance(key, str):
                raise ValueError(f"{path}: key {key!r} is not a name (a string)")
            sub = _join(path, key)
            out[key] = (tuple(_build(float, d, f"{sub}[{i}]") for i, d in enumerate(value))
                        if isinstance(value, (list, tuple)) else _build(float, value, sub))
        return out
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None and len(args) < len(typing.get_args(schema)):
            return None
        if len(args) == 1:
            return _build(args[0], data, path)
        raise TypeError(f"params.py: no loader for union type {schema!r} at {path}")
    if origin is tuple and typing.get_args(schema)[-1:] == (Ellipsis,):
        item = typing.get_args(schema)[0]
        if not isinstance(data, (list, tuple)):
            raise _wrong_type(path, data, f"a list of {_type_name(item)}s")
        return tuple(_build(item, d, f"{path}[{i}]") for i, d in enumerate(data))
    if origin is tuple:
        args = typing.get_args(schema)
        expected = f"a list of {len(args)} {_type_name(args[0])}s"
        if not isinstance(data, (list, tuple)):
            raise _wrong_type(path, data, expected)
        if len(data) != len(args):
            raise ValueError(
                f"{path} = {list(data)!r} has {len(data)} entries; expected {expected}"
            )
        return tuple(_build(a, d, f"{path}[{i}]") for i, (a, d) in enumerate(zip(args, data)))
    if origin is Literal:
        choices = typing.get_args(schema)
        if not isinstance(data, str) or data not in choices:
            raise ValueError(
                f"{path} = {data!r} is not a valid choice; valid: {_type_name(schema)}"
            )
        return data
    if schema is float:
        # int -> float is exact; bool is not a number here.
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise _wrong_type(path, data, "a float")
        if not math.isfinite(data):
            raise ValueError(f"{path} = {data!r} is out of range; valid: a finite number")
        return float(data)
    if schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise _wrong_type(path, data, "an int")
        return data
    if schema is bool:
        if not isinstance(data, bool):
            raise _wrong_type(path, data, "a bool (true or false)")
        return data
    if schema is str:
        if not isinstance(data, str):
            raise _wrong_type(path, data, "a string")
        return data
    raise TypeError(f"params.py: no loader for field type {schema!r} at {path}")


def build_dataclass(schema: Any, data: Any, path: str = "") -> Any:
    """Build the dataclass ``schema`` from plain YAML data with the strict rules of this module.

    Unknown keys, wrong types and (for fields without a default) missing keys
    raise ``ValueError`` naming the dotted field path. Fields with defaults may
    be omitted; ``X | None`` fields accept null; ``tuple[float, ...]`` takes a
    list of any length. Range rules in field metadata (``_rule``) are checked.
    """
    return _build(schema, data, path)


def _as_data(obj: Any) -> Any:
    """Plain data (dicts, lists, scalars) of a dataclass tree, for re-validation."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _as_data(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_as_data(x) for x in obj]
    return obj


# --- Checks across fields ---------------------------------------------------


def _check_segment(segment: RigidSegment, path: str, note: str = "") -> None:
    """Raise unless J >= c^2/m, i.e. the centroidal inertia is not negative."""
    m, c, J = segment.mass, segment.first_moment, segment.second_moment
    c2_over_m = c * c / m
    # Relative slack of a few ulps so that a point mass (J = c^2/m) passes.
    if J < c2_over_m * (1.0 - 1e-12):
        raise ValueError(
            f"{path}.second_moment = {J:.6g} kg m^2{note} is below"
            f" c^2/m = {c2_over_m:.6g} kg m^2 (first_moment c = {c:.6g} kg m,"
            f" mass m = {m:.6g} kg); valid: second_moment >= c^2/m"
            f" (a rigid segment's centroidal inertia cannot be negative)"
        )


def _effective_b5_stator(p: RigParams) -> RigidSegment:
    stator = p.bodies.B5.stator
    if not p.options.count_joint6_motor_in_b5_stator:
        return stator
    return dataclasses.replace(
        stator, second_moment=stator.second_moment - p.motors.rotor_inertia[5]
    )


def check_structural_damping(d: StructuralDamping, path: str = "flexibility.damping") -> StructuralDamping:
    """Raise ValueError naming the field unless ``d`` is a consistent damping description.

    Types and ranges are the loader's; this checks the model name, that only
    the chosen model's fields are set, and that ``per_mode`` has its list.
    """
    if d.model not in DAMPING_MODELS:
        raise ValueError(f"{path}.model = {d.model!r} is not a valid choice; valid: {', '.join(DAMPING_MODELS)}")
    defaults = StructuralDamping()
    for name in ("ratio", "rayleigh_alpha", "rayleigh_beta", "ratios"):
        value = getattr(d, name)
        if name not in _DAMPING_FIELDS[d.model] and value != getattr(defaults, name):
            users = [m for m, names in _DAMPING_FIELDS.items() if name in names]
            raise ValueError(f"{path}.{name} = {value!r} is not used by {path}.model = {d.model!r}; "
                             f"valid: leave it out, or set {path}.model to {users[0]!r}")
    if d.model == "per_mode" and len(d.ratios) == 0:
        raise ValueError(f"{path}.ratios = [] is empty; valid: a list of damping ratios >= 0, lowest mode first "
                         f"(the modes beyond the list take its last value)")
    return d


def _check_rig(p: RigParams) -> None:
    """Checks that involve more than one field (types and ranges are done)."""
    check_structural_damping(p.flexibility.damping)
    if p.flexibility.modal_damping_ratio > 0 and p.flexibility.damping.model != "none":
        raise ValueError(
            f"flexibility.modal_damping_ratio = {p.flexibility.modal_damping_ratio!r} and flexibility.damping.model = "
            f"{p.flexibility.damping.model!r} both set the structural damping; valid: one of them "
            "(modal_damping_ratio is the constant-ratio case: damping.model: ratio)"
        )
    for name in ("B1", "B2", "B4", "B5"):
        body = getattr(p.bodies, name)
        _check_segment(body.rotor, f"bodies.{name}.rotor")
        _check_segment(body.stator, f"bodies.{name}.stator")
    _check_segment(p.payload, "payload")
    if p.options.count_joint6_motor_in_b5_stator:
        _check_segment(
            _effective_b5_stator(p),
            "bodies.B5.stator",
            note=(
                f" less motors.rotor_inertia[5] = {p.motors.rotor_inertia[5]:.6g} kg m^2"
                " (options.count_joint6_motor_in_b5_stator is true)"
            ),
        )
    for field_name, body_name in (("gauge_positions_link4", "B4"), ("gauge_positions_link5", "B5")):
        positions = getattr(p.sensors, field_name)
        length = getattr(p.bodies, body_name).link.length
        for i, x in enumerate(positions):
            if not 0.0 < x < length:
                raise ValueError(
                    f"sensors.{field_name}[{i}] = {x!r} m is out of range;"
                    f" valid: (0, {length:g}) m, inside the link"
                    f" (bodies.{body_name}.link.length)"
                )
        if len(set(positions)) != len(positions):
            raise ValueError(
                f"sensors.{field_name} = {list(positions)!r} repeats a position;"
                f" valid: distinct positions (the strain fit needs them)"
            )
    _check_conditioning(p.sensors)


def _check_conditioning(s: Sensors) -> None:
    """The signal-conditioning fields of ``sensors`` (docs/model.md sections 17-18)."""
    if s.gauge_filter_order not in (1, 2):
        raise ValueError(f"sensors.gauge_filter_order = {s.gauge_filter_order!r} is out of range; valid: 1 or 2")
    if s.adc_bits is not None and not 1 <= s.adc_bits <= 32:
        raise ValueError(f"sensors.adc_bits = {s.adc_bits!r} is out of range; valid: an integer in [1, 32] or null")
    if (s.adc_bits is None) != (s.adc_range is None):
        raise ValueError(
            f"sensors.adc_bits = {s.adc_bits!r} and sensors.adc_range = {s.adc_range!r}: valid: both null"
            " (no ADC) or both set"
        )


# --- Public API -------------------------------------------------------------


def validate_rig(params: RigParams) -> RigParams:
    """Check a ``RigParams`` built or modified in code, as :func:`load_rig` does.

    Parameters
    ----------
    params : RigParams
        The parameters to check.

    Returns
    -------
    RigParams
        An equal copy with canonical types (Python floats, tuples).

    Raises
    ------
    ValueError
        If any field is missing, of the wrong type or out of range; the
        message names the dotted field path, the value and the valid range.
    """
    checked = _build(RigParams, _as_data(params), "")
    _check_rig(checked)
    return checked


#: The key of a rig file that names the file it amends (relative to its own folder).
EXTENDS_KEY = "extends"


def _deep_merge(base: dict, changes: dict) -> dict:
    """``base`` with ``changes`` applied: mappings merge key by key, anything else (lists too) replaces."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _rig_data(text: str, source: str, base_dir, seen: tuple) -> dict:
    """The YAML mapping of a rig file, with the file it ``extends`` merged underneath."""
    try:
        data = yaml_load_data(text)
    except Exception as err:  # yaml.YAMLError and its subclasses
        raise ValueError(f"{source}: malformed YAML: {err}") from err
    if not isinstance(data, dict) or EXTENDS_KEY not in data:
        return data
    data = dict(data)
    base = data.pop(EXTENDS_KEY)
    if not isinstance(base, str) or not base:
        raise ValueError(f"{source}: {EXTENDS_KEY} = {base!r} is not a file name; valid: a rig file's path")
    if base_dir is None:
        raise ValueError(f"{source}: {EXTENDS_KEY} = {base!r} needs the file's folder; valid: load it with load_rig(path)")
    base_path = (Path(base_dir) / base).resolve()
    if base_path in seen:
        raise ValueError(f"{source}: {EXTENDS_KEY} = {base!r} makes a cycle; valid: a file that does not extend this one")
    try:
        base_text = base_path.read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"{source}: {EXTENDS_KEY} = {base!r} cannot be read ({err.strerror}); "
                         f"valid: a rig file beside it") from None
    return _deep_merge(_rig_data(base_text, str(base_path), base_path.parent, seen + (base_path,)), data)


def load_rig_from_string(text: str, *, source: str = "<string>", base_dir=None) -> RigParams:
    """Parse and validate rig parameters from YAML text.

    Top-level keys that start with ``_`` are dropped before validation
    (Drake's convention for YAML anchors and templates).

    Parameters
    ----------
    text : str
        YAML with the keys of :class:`RigParams` (see ``models/testbed.yaml``).
    source : str, optional
        Name of the text's origin, put at the start of error messages.
    base_dir : path, optional
        The folder against which an ``extends: <file>`` key is resolved. A
        file with that key amends the named file: its mappings are merged
        into the base key by key, its other values (lists too) replace the
        base's (``models/rig.yaml`` extends ``models/testbed.yaml`` so).

    Returns
    -------
    RigParams

    Raises
    ------
    ValueError
        On malformed YAML, a missing or unknown key, a wrong type, a list of
        the wrong length or a value out of range. The message reads
        ``"<source>: <dotted.path> = <value> ...; valid: <range>"``.
    """
    data = _rig_data(text, source, base_dir, ())
    try:
        params = _build(RigParams, data, "")
        _check_rig(params)
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None
    return params


def load_rig(path: str | os.PathLike[str] | None = None) -> RigParams:
    """Load and validate the rig parameters from a YAML file.

    Parameters
    ----------
    path : str or os.PathLike, optional
        The file; by default :data:`DEFAULT_RIG_PATH`, the paper's rig
        (``models/testbed.yaml`` of the repository).

    Returns
    -------
    RigParams

    Raises
    ------
    ValueError
        As :func:`load_rig_from_string`, with the file name in the message.
    OSError
        If the file cannot be read.
    """
    path = Path(DEFAULT_RIG_PATH if path is None else path)
    return load_rig_from_string(path.read_text(encoding="utf-8"), source=str(path), base_dir=path.resolve().parent)


def effective_b5_stator(params: RigParams) -> RigidSegment:
    """The B5 stator as the dynamics should use it.

    When ``options.count_joint6_motor_in_b5_stator`` is true, Table 1's B5
    stator second moment is read as already containing joint 6's motor
    inertia (docs/model.md section 3), so that inertia (``motors.rotor_inertia[5]``) is
    subtracted here, and the motor term of joint 6 is kept in the kinetic
    energy as usual; otherwise the stator is returned unchanged.

    Parameters
    ----------
    params : RigParams

    Returns
    -------
    RigidSegment
        The B5 stator with ``second_moment`` in kg m^2 (a new object when
        changed; never the input modified).
    """
    return _effective_b5_stator(params)


def _positive_factor(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} = {value!r} has the wrong type; expected a float")
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r} is out of range; valid: (0, inf)")
    return float(value)


def scale_payload(params: RigParams, eps_P: float) -> RigParams:
    """A copy with the payload's mass, first and second moments times ``eps_P``.

    The mass centre stays where it is and the centroidal inertia scales by
    ``eps_P`` too: the family of payloads of Lemma 3 and Fig. 5.

    Parameters
    ----------
    params : RigParams
    eps_P : float
        Payload scale factor, dimensionless, > 0.

    Returns
    -------
    RigParams
        A validated copy; ``params`` is not modified.

    Raises
    ------
    ValueError
        If ``eps_P`` is not a finite number > 0.
    """
    eps_P = _positive_factor("eps_P", eps_P)
    pay = params.payload
    payload = dataclasses.replace(
        pay,
        mass=pay.mass * eps_P,
        first_moment=pay.first_moment * eps_P,
        second_moment=pay.second_moment * eps_P,
    )
    return validate_rig(dataclasses.replace(params, payload=payload))


def scale_EI(params: RigParams, factor: float) -> RigParams:
    """A copy with the bending stiffness EI of all four links times ``factor``.

    Parameters
    ----------
    params : RigParams
    factor : float
        Stiffness scale factor, dimensionless, > 0.

    Returns
    -------
    RigParams
        A validated copy; ``params`` is not modified.

    Raises
    ------
    ValueError
        If ``factor`` is not a finite number > 0.
    """
    factor = _positive_factor("factor", factor)
    bodies = params.bodies
    scaled = {
        name: dataclasses.replace(
            body, link=dataclasses.replace(body.link, EI=body.link.EI * factor)
        )
        for name, body in zip(("B1", "B2", "B4", "B5"), bodies.in_chain_order)
    }
    return validate_rig(dataclasses.replace(params, bodies=Bodies(**scaled)))


def with_modes_per_link(params: RigParams, n: int) -> RigParams:
    """A copy with ``flexibility.modes_per_link = n`` (the simulation count).

    Parameters
    ----------
    params : RigParams
    n : int
        Assumed modes per link, >= 0 (0 = rigid links). NumPy integers are
        accepted.

    Returns
    -------
    RigParams
        A validated copy; ``params`` is not modified.

    Raises
    ------
    ValueError
        If ``n`` is not an integer >= 0.
    """
    if isinstance(n, bool) or not hasattr(n, "__index__"):
        raise ValueError(
            f"flexibility.modes_per_link = {n!r} has the wrong type; expected an int"
        )
    flexibility = dataclasses.replace(params.flexibility, modes_per_link=int(n.__index__()))
    return validate_rig(dataclasses.replace(params, flexibility=flexibility))
