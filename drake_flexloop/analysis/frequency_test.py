"""(c) The frequency test of positive realness: ``lambda_min(G(jw) + G^H(jw))`` on a frequency grid.

The grid (:func:`~drake_flexloop.analysis.hermitian_part.default_grid`)
clusters around each pole and skips the imaginary-axis poles themselves; the
minimum is refined around its local minima.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_flexloop.analysis.hermitian_part import (
    FREQUENCY_RTOL,
    _grid_values,
    _refine_minima,
    _rigid_tol,
    _split,
    _square,
    as_modal,
    default_grid,
    rounding_scale,
)

__all__ = ["SweepResult", "frequency_sweep"]


@dataclass
class SweepResult:
    """lambda_min(G(jw) + G^H(jw)) on a grid (rad/s), with the refined minimum."""

    positive_real: bool
    w: np.ndarray  # rad/s
    min_eig: np.ndarray  # lambda_min(G + G^H) at w
    gain: np.ndarray  # ||G(jw)||_2
    min_value: float  # refined minimum of min_eig
    min_frequency_hz: float
    min_relative: float  # min over w of min_eig / (2 ||G(jw)||)
    n_points: int

    def as_dict(self) -> dict:
        """The frequency sweep's result as a JSON-ready dict."""
        return {
            "positive_real": self.positive_real,
            "min_eig": self.min_value,
            "min_frequency_hz": self.min_frequency_hz,
            "min_relative": self.min_relative,
            "n_points": self.n_points,
            "w_range_hz": [float(self.w[0] / (2 * np.pi)), float(self.w[-1] / (2 * np.pi))],
        }


def frequency_sweep(sys, w=None, *, frequency_rtol: float = FREQUENCY_RTOL, refine: bool = True) -> SweepResult:
    """(c) ``lambda_min(G(jw) + G^H(jw))`` over frequencies ``w`` (rad/s; default :func:`default_grid`).

    Positive real (on the grid) if no pole lies in Re s > 0 and every value
    is above ``-frequency_rtol ||G(jw)||``. Grid points on an imaginary-axis
    pole are dropped.
    """
    real = as_modal(sys)
    _square(real)
    axis, stable, rhp = _split(real)
    w = default_grid(real) if w is None else np.asarray(w, dtype=float)
    for b in axis:
        if abs(b.center) > _rigid_tol(b):
            w = w[np.abs(w - abs(b.center)) > 1e-9 * abs(b.center)]
    w = w[w > 0]
    w, vals, _, norms = _grid_values(real, w)
    rel = vals / (2 * np.maximum(norms, 1e-300))
    if refine:
        wb, vb = _refine_minima(real, w, vals)
    else:
        wb, vb = float(w[np.argmin(vals)]), float(np.min(vals))
    i = int(np.argmin(rel))
    tol_w = frequency_rtol * rounding_scale(real, w)
    ok = (not rhp) and bool(np.all(vals >= -tol_w)) and vb >= -frequency_rtol * float(rounding_scale(real, [wb])[0])
    return SweepResult(bool(ok), w, vals, norms, float(vb), float(wb / (2 * np.pi)), float(rel[i]), int(len(w)))
