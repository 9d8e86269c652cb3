"""Text shared by the figure titles of :mod:`drake_flexloop.plots`."""

from __future__ import annotations

from collections.abc import Sequence


def rho_text(rho: Sequence[float]) -> str:
    """A payload pose [x, y, phi] (m, m, rad) as title text, ``"[-0.3 m, 0.8 m, 0]"``."""
    x, y, phi = (float(v) for v in rho)
    return f"[{x:g} m, {y:g} m, {phi:g}]"
