"""Validation of a whole set of rig parameters: the checks across fields, and :func:`validate_rig`.

Types and ranges of single fields are the strict loader's
(:mod:`drake_flexloop.model.strict_yaml`, with the rules of
:mod:`drake_flexloop.model.params`); the checks here involve more than one
field: a rigid segment's inertia against its mass and first moment, the
damping description, the gauges inside their links, the signal conditioning.
:func:`validate_rig` runs both on parameters built or modified in code, as
loading a file does (:mod:`drake_flexloop.model.rig_loading`).
"""

from __future__ import annotations

from drake_flexloop.model.params import (
    RigidSegment,
    RigParams,
    Sensors,
    check_structural_damping,
    effective_b5_stator,
)
from drake_flexloop.model.strict_files import shown
from drake_flexloop.model.strict_yaml import _as_data, _build

__all__ = ["validate_rig", "MIN_LINK_LENGTH"]

#: The shortest flexible link, m (the rig's are 0.36 to 0.41 m). Far below it a link's shape functions are
#: numerically degenerate (a 1 um link's mass matrix has a condition number near 1e17), so a shorter one is
#: refused as the length it is, not later as an ill-conditioned basis.
MIN_LINK_LENGTH = 1.0e-3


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


def _check_rig(p: RigParams) -> None:
    """Checks that involve more than one field (types and ranges are done)."""
    check_structural_damping(p.flexibility.damping)
    if p.flexibility.modal_damping_ratio > 0 and p.flexibility.damping.model != "none":
        raise ValueError(
            f"flexibility.modal_damping_ratio = {shown(p.flexibility.modal_damping_ratio)} and flexibility.damping.model = "
            f"{shown(p.flexibility.damping.model)} both set the structural damping; valid: one of them "
            "(modal_damping_ratio is the constant-ratio case: damping.model: ratio)"
        )
    for name in ("B1", "B2", "B4", "B5"):
        body = getattr(p.bodies, name)
        if body.link.length < MIN_LINK_LENGTH:
            raise ValueError(
                f"bodies.{name}.link.length = {body.link.length:g} m is shorter than a flexible link can be modelled "
                f"(its shape functions degenerate); valid: >= {MIN_LINK_LENGTH:g} m (rig_validation.MIN_LINK_LENGTH)"
            )
        _check_segment(body.rotor, f"bodies.{name}.rotor")
        _check_segment(body.stator, f"bodies.{name}.stator")
    _check_segment(p.payload, "payload")
    if p.options.count_joint6_motor_in_b5_stator:
        _check_segment(
            effective_b5_stator(p),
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
                    f"sensors.{field_name}[{i}] = {shown(x)} m is out of range;"
                    f" valid: (0, {length:g}) m, inside the link"
                    f" (bodies.{body_name}.link.length)"
                )
        if len(set(positions)) != len(positions):
            raise ValueError(
                f"sensors.{field_name} = {shown(list(positions))} repeats a position;"
                f" valid: distinct positions (the strain fit needs them)"
            )
    _check_conditioning(p.sensors)


def _check_conditioning(s: Sensors) -> None:
    """The signal-conditioning fields of ``sensors`` (docs/model.md sections 17-18)."""
    if s.gauge_filter_order not in (1, 2):
        raise ValueError(f"sensors.gauge_filter_order = {shown(s.gauge_filter_order)} is out of range; valid: 1 or 2")
    if s.adc_bits is not None and not 1 <= s.adc_bits <= 32:
        raise ValueError(f"sensors.adc_bits = {shown(s.adc_bits)} is out of range; valid: an integer in [1, 32] or null")
    if (s.adc_bits is None) != (s.adc_range is None):
        raise ValueError(
            f"sensors.adc_bits = {shown(s.adc_bits)} and sensors.adc_range = {shown(s.adc_range)}: valid: both null"
            " (no ADC) or both set"
        )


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
