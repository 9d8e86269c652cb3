"""Parameters of the two-arm rig: the dataclass schemas of ``models/*.yaml`` and their field rules.

The schemas mirror ``models/testbed.yaml`` key for key (docs/model.md sections
2-6, SI units). Each number field carries its valid range in its metadata
(``_rule``), which the strict loader checks (:mod:`drake_flexloop.model.strict_yaml`).
Where the other pieces live:

* :mod:`drake_flexloop.model.rig_loading`: :func:`~drake_flexloop.model.rig_loading.load_rig`
  and :func:`~drake_flexloop.model.rig_loading.load_rig_from_string` (a file, or YAML text, to a
  validated :class:`RigParams`; ``extends``);
* :mod:`drake_flexloop.model.rig_validation`: :func:`~drake_flexloop.model.rig_validation.validate_rig`
  and the checks across fields;
* :mod:`drake_flexloop.model.rig_variants`: modified, validated copies
  (``scale_payload``, ``scale_EI``, ``with_modes_per_link``).

Here besides the schemas: the range checks of the load share and the mu-tip
parameter (:func:`check_C1`, :func:`check_mu`) that every constructor uses,
the consistency check of a damping description (:func:`check_structural_damping`)
and the B5 stator as the dynamics read it (:func:`effective_b5_stator`).
``load_rig`` stays importable from this module, where the user's guide has
named it.

The dataclasses are not frozen (the convention of Drake's YAML schemas) but
are to be treated as read-only: make modified copies with
``dataclasses.replace`` or the helpers of :mod:`~drake_flexloop.model.rig_variants`,
which validate their result. Fixed-length vectors are tuples.

Conventions (docs/model.md section 3): a segment's first moment ``c`` and second moment
``J`` (polar, about z) are taken about its *inboard* end, along its axis.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

__all__ = [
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
    "effective_b5_stator",
    "check_C1",
    "check_mu",
]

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

    basis: str = _rule(_NonEmpty())  # basis name, e.g. "clamped_free" (checked by bases.make_basis)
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


# --- Checks and readings of one part ------------------------------------------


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
    stator = params.bodies.B5.stator
    if not params.options.count_joint6_motor_in_b5_stator:
        return stator
    return dataclasses.replace(
        stator, second_moment=stator.second_moment - params.motors.rotor_inertia[5]
    )


def __getattr__(name: str):
    """``load_rig`` at the path docs/guide.md gives (``drake_flexloop.model.params.load_rig``).

    Its home is :mod:`drake_flexloop.model.rig_loading`, which imports this
    module; it is looked up here on first use, so that neither module needs
    the other at import.
    """
    if name == "load_rig":
        from drake_flexloop.model.rig_loading import load_rig

        return load_rig
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
