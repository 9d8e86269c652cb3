"""Modified copies of the rig parameters, each validated: a scaled payload, scaled link stiffness, another mode count.

The parameter dataclasses (:mod:`drake_flexloop.model.params`) are to be
treated as read-only; these helpers return changed copies and check them
with :func:`~drake_flexloop.model.rig_validation.validate_rig`.
"""

from __future__ import annotations

import dataclasses
import math

from drake_flexloop.model.params import Bodies, RigParams
from drake_flexloop.model.rig_validation import validate_rig

__all__ = ["scale_payload", "scale_EI", "with_modes_per_link"]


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
