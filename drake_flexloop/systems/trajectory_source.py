"""TrajectorySource: the desired payload trajectory as a Drake system.

A Diagram with no inputs and three outputs, ``rho_d``, ``rhodot_d`` and
``rhoddot_d`` (3 each: m, m, rad and their first and second time
derivatives), for a manoeuvre of :mod:`drake_flexloop.control.trajectories`.

Inside, Drake's C++ ``TrajectorySource`` plays a ``PiecewisePolynomial``
with ``output_derivative_order=2`` (value, first and second derivative
stacked, 9 entries) into a ``Demultiplexer`` that splits them into the three
ports. The polynomial is the *quintic Hermite* interpolant of the
manoeuvre's analytic ``rho_d``, ``rhodot_d`` and ``rhoddot_d`` on a grid of
knots (default spacing 10 ms, with knots at every time where the manoeuvre's
third derivative may jump), so it is C^2 and matches value, rate and
acceleration at every knot. Its error on a smooth piece is bounded by
``h^6 max|rho^(6)| / (64 * 720)``. Measured for the paper's manoeuvres at
``h = 10 ms`` on a 1 ms grid: 1e-14 m in ``rho_d``, 4e-12 m/s in
``rhodot_d``, 3e-9 m/s^2 in ``rhoddot_d`` (the tests check 1e-12, 1e-10 and
1e-7). Before 0 and after the end the output holds the end values with zero
derivatives, as the manoeuvre does.

Why not a Python LeafSystem calling ``Manoeuvre.eval``: measured, one
evaluation of the three ports costs about 8 us here against about 100 us per
``eval`` in Python (the line needs arm 1's forward kinematics), and a
diagram evaluates them at every integrator stage.

With a complete reference (:mod:`drake_flexloop.systems.complete_reference`)
the source has three more outputs, ``rho_mud``, ``rhodot_mud`` (3 each) and
``tau_hat_e`` (3, N, N, N m): the reference's samples on its grid (1 ms by
default) played by a second ``TrajectorySource`` through the cubic spline
with continuous second derivatives (not-a-knot ends), each signal fitted
from its own samples (``rhodot_mud`` is the reference's rate of eq. 8, not
the spline's derivative); held at the last sample after the grid's end. Its
error on a 1 ms grid is below ``5 h^4 max|f^(4)| / 384``: 1e-9 m for a
1 cm elastic motion at 30 Hz.

The Diagram converts to AutoDiffXd (``ToAutoDiffXd``; the converted copy is
a plain ``Diagram_[AutoDiffXd]``), so a closed-loop diagram containing it can
be linearised.
"""

from __future__ import annotations

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer
from pydrake.systems.primitives import TrajectorySource as DrakeTrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_flexloop.control.trajectories import Manoeuvre
from drake_flexloop.systems.complete_reference import CompleteReference

__all__ = ["TrajectorySource", "quintic_hermite", "quintic_hermite_coefficients", "knot_times", "DEFAULT_KNOT_SPACING"]

#: Default knot spacing of the quintic Hermite fit, s.
DEFAULT_KNOT_SPACING = 0.01


def knot_times(manoeuvre: Manoeuvre, spacing: float = DEFAULT_KNOT_SPACING) -> np.ndarray:
    """Knots covering [0, duration] at most ``spacing`` apart, including every smooth-piece end."""
    if not (np.isfinite(spacing) and spacing > 0.0):
        raise ValueError(f"knot spacing = {spacing!r} s is out of range; valid: (0, inf)")
    ends = np.asarray(manoeuvre.smooth_pieces, dtype=float)
    parts = []
    for a, b in zip(ends[:-1], ends[1:]):
        n = max(1, int(np.ceil((b - a) / spacing - 1e-9)))
        parts.append(np.linspace(a, b, n + 1)[:-1])
    parts.append(ends[-1:])
    return np.concatenate(parts)


def quintic_hermite_coefficients(breaks, p, v, a) -> np.ndarray:
    """The coefficients (segments, m, 6) of :func:`quintic_hermite`: segment i is ``sum_k c[i, :, k] s^k``.

    ``s = t - breaks[i]`` in s; p, v, a (k, m) as for :func:`quintic_hermite` (checked there). The one
    home of the fit, for the PiecewisePolynomial and for compiled evaluators of it.
    """
    t = np.asarray(breaks, dtype=float)
    p, v, a = (np.asarray(x, dtype=float) for x in (p, v, a))
    h = np.diff(t)[:, None]
    p0, v0, a0 = p[:-1], v[:-1], a[:-1]
    # Residuals at the segment end of the Taylor part p0 + v0 s + a0 s^2 / 2.
    dp = p[1:] - (p0 + h * (v0 + 0.5 * h * a0))
    dv = v[1:] - (v0 + h * a0)
    da = a[1:] - a0
    c3 = (10.0 * dp - 4.0 * h * dv + 0.5 * h**2 * da) / h**3
    c4 = (-15.0 * dp + 7.0 * h * dv - h**2 * da) / h**4
    c5 = (6.0 * dp - 3.0 * h * dv + 0.5 * h**2 * da) / h**5
    return np.stack([p0, v0, 0.5 * a0, c3, c4, c5], axis=-1)


def quintic_hermite(breaks, p, v, a) -> PiecewisePolynomial:
    """The C^2 piecewise quintic matching values ``p``, rates ``v`` and accelerations ``a`` at ``breaks``.

    Parameters
    ----------
    breaks : (k,) increasing times, s
    p, v, a : (k, m) samples of the function and its first two derivatives

    Returns
    -------
    PiecewisePolynomial
        m x 1, one quintic per segment in the local time ``t - breaks[i]``.
    """
    t = np.asarray(breaks, dtype=float)
    p, v, a = (np.asarray(x, dtype=float) for x in (p, v, a))
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0.0):
        raise ValueError("breaks must be at least 2 strictly increasing times")
    if not (p.shape == v.shape == a.shape and p.ndim == 2 and p.shape[0] == t.size):
        raise ValueError(f"p, v, a must all be ({t.size}, m), got {p.shape}, {v.shape}, {a.shape}")
    coeffs = quintic_hermite_coefficients(t, p, v, a)
    polys = [
        np.array([[Polynomial(c)] for c in seg], dtype=object)
        for seg in coeffs
    ]
    return PiecewisePolynomial(polys, t.tolist())


class TrajectorySource(Diagram):
    """Desired payload trajectory: outputs ``rho_d``, ``rhodot_d``, ``rhoddot_d`` (3 each).

    Parameters
    ----------
    manoeuvre : Manoeuvre
        From :func:`drake_flexloop.control.trajectories.line_trajectory` or
        :func:`~drake_flexloop.control.trajectories.circle_trajectory`.
    knot_spacing : float
        Largest knot spacing of the quintic Hermite fit, s (default 10 ms).
    complete : CompleteReference, optional
        Adds the outputs ``rho_mud``, ``rhodot_mud`` and ``tau_hat_e`` (module docstring).
    """

    def __init__(self, manoeuvre: Manoeuvre, *, knot_spacing: float = DEFAULT_KNOT_SPACING,
                 complete: CompleteReference | None = None):
        Diagram.__init__(self)
        if not isinstance(manoeuvre, Manoeuvre):
            raise ValueError(f"manoeuvre must be a drake_flexloop.control.trajectories.Manoeuvre, got {type(manoeuvre).__name__}")
        self._manoeuvre = manoeuvre
        breaks = knot_times(manoeuvre, knot_spacing)
        samples = manoeuvre.eval(breaks)
        self._trajectory = quintic_hermite(breaks, *samples)
        self._breaks = np.asarray(breaks, dtype=float)
        self._coefficients = np.ascontiguousarray(quintic_hermite_coefficients(breaks, *samples))
        builder = DiagramBuilder()
        source = builder.AddNamedSystem(
            "piecewise_polynomial",
            DrakeTrajectorySource(self._trajectory, output_derivative_order=2, zero_derivatives_beyond_limits=True),
        )
        demux = builder.AddNamedSystem("split", Demultiplexer(9, 3))
        builder.Connect(source.get_output_port(), demux.get_input_port())
        builder.ExportOutput(demux.get_output_port(0), "rho_d")
        builder.ExportOutput(demux.get_output_port(1), "rhodot_d")
        builder.ExportOutput(demux.get_output_port(2), "rhoddot_d")
        self._complete = complete
        self._complete_breaks = np.zeros(0)
        self._complete_coefficients = np.zeros((0, 9, 4))
        if complete is not None:
            if not isinstance(complete, CompleteReference):
                raise ValueError(f"complete must be a CompleteReference, got {type(complete).__name__}")
            spline = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(complete.t, complete.signals.T)
            played = builder.AddNamedSystem("complete_reference", DrakeTrajectorySource(spline))
            # the spline's cubic pieces in ascending powers of t - t_i: value, rate and half the second
            # derivative at each segment's start (continuous there), a sixth of the third derivative (constant on
            # the segment) at its middle; Drake's own polynomials to rounding
            t = np.asarray(spline.get_segment_times(), dtype=float)
            mid = 0.5 * (t[:-1] + t[1:])
            self._complete_breaks = t
            self._complete_coefficients = np.ascontiguousarray(np.stack(
                [spline.vector_values(t[:-1]), spline.derivative(1).vector_values(t[:-1]),
                 spline.derivative(2).vector_values(t[:-1]) / 2.0, spline.derivative(3).vector_values(mid) / 6.0],
                axis=-1).transpose(1, 0, 2))
            split = builder.AddNamedSystem("split_complete", Demultiplexer(9, 3))
            builder.Connect(played.get_output_port(), split.get_input_port())
            for k, name in enumerate(("rho_mud", "rhodot_mud", "tau_hat_e")):
                builder.ExportOutput(split.get_output_port(k), name)
        builder.BuildInto(self)
        self.set_name("trajectory_source")

    @property
    def manoeuvre(self) -> Manoeuvre:
        """The manoeuvre this source plays."""
        return self._manoeuvre

    @property
    def complete(self) -> CompleteReference | None:
        """The complete reference this source plays, or None."""
        return self._complete

    @property
    def trajectory(self) -> PiecewisePolynomial:
        """The fitted 3 x 1 PiecewisePolynomial of rho_d (its derivatives give the other ports)."""
        return self._trajectory

    @property
    def quintic_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """(breaks (k,), coefficients (k - 1, 3, 6)) of the fit, as :func:`quintic_hermite_coefficients` (copies)."""
        return self._breaks.copy(), self._coefficients.copy()

    @property
    def complete_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """(breaks (k,), coefficients (k - 1, 9, 4)) of the complete reference's cubic spline (ascending powers
        of ``t - breaks[i]``; rows rho_mud, rhodot_mud, tau_hat_e), or empty arrays without one (copies)."""
        return self._complete_breaks.copy(), self._complete_coefficients.copy()

    @property
    def duration(self) -> float:
        """End time of the manoeuvre, s."""
        return float(self._manoeuvre.duration)
