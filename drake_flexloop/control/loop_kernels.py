"""Compiled evaluation of the reference a TrajectorySource plays: the quintic of rho_d and its derivatives, and
the complete reference's cubic spline (rho_mud, rhodot_mud, tau_hat_e).

:class:`~drake_flexloop.systems.trajectory_source.TrajectorySource` plays both
through Drake's C++ ``TrajectorySource``; the compiled loop evaluates the same
pieces (``quintic_pieces``, ``complete_pieces``) by Horner's rule here.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.dynamics_kernel import _njit, check_shapes

__all__ = ["reference_at", "complete_at"]


@_njit
def _segment(breaks, t):
    """(i, s): the piece of a piecewise polynomial on ``breaks`` that holds t and the local time t - breaks[i],
    s; before the first break the first piece at s = 0, after the last the last piece at its end."""
    n_seg = breaks.shape[0] - 1
    if t <= breaks[0]:
        return 0, 0.0
    if t >= breaks[n_seg]:
        return n_seg - 1, breaks[n_seg] - breaks[n_seg - 1]
    i = np.searchsorted(breaks, t, side="right") - 1
    if i > n_seg - 1:
        i = n_seg - 1
    return i, t - breaks[i]


@_njit
def _reference_at(breaks, coeffs, t, out):
    """[value, first, second derivative] (3 m) of the piecewise quintic at t into ``out``; see :func:`reference_at`."""
    n_seg, m = coeffs.shape[0], coeffs.shape[1]
    outside = t < breaks[0] or t > breaks[n_seg]
    i, s = _segment(breaks, t)
    for r in range(m):
        c = coeffs[i, r]
        out[r] = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        if outside:
            out[m + r] = 0.0
            out[2 * m + r] = 0.0
        else:
            out[m + r] = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
            out[2 * m + r] = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))


def reference_at(breaks, coeffs, t: float, out):
    """The desired trajectory at time t (s), compiled: fills ``out`` (3 m) with [rho_d, rhodot_d, rhoddot_d].

    The piecewise quintic of :class:`~drake_flexloop.systems.trajectory_source.TrajectorySource`
    (``quintic_pieces``: ``breaks`` (k,), ``coeffs`` (k - 1, m, 6)) by Horner's rule on the segment that holds
    t; before the first break and after the last, the end value with zero derivatives, as the source's
    ``zero_derivatives_beyond_limits``. m, m/s, m/s^2 (rad for phi).
    """
    k = np.shape(breaks)[0]
    m = np.shape(coeffs)[1] if np.ndim(coeffs) == 3 else -1
    check_shapes("reference_at", coeffs=(coeffs, (k - 1, m, 6)), out=(out, (3 * m,)))
    _reference_at(breaks, coeffs, float(t), out)
    return out


@_njit
def _complete_at(breaks, coeffs, t, ref):
    """The complete reference's [rho_mud, rhodot_mud, tau_hat_e] at t into ``ref[9:18]``; see :func:`complete_at`.
    Without one (``breaks`` empty), the paper's rigid reference: rho_mud = rho_d, rhodot_mud = rhodot_d (from
    ``ref[0:6]``), tau_hat_e = 0."""
    if breaks.shape[0] == 0:
        for i in range(6):
            ref[9 + i] = ref[i]
        for i in range(3):
            ref[15 + i] = 0.0
        return
    i, s = _segment(breaks, t)
    for r in range(coeffs.shape[1]):
        c = coeffs[i, r]
        ref[9 + r] = c[0] + s * (c[1] + s * (c[2] + s * c[3]))


def complete_at(breaks, coeffs, t: float, ref):
    """The complete reference at time t (s), compiled: fills ``ref[9:18]`` with [rho_mud, rhodot_mud, tau_hat_e].

    The cubic spline :class:`~drake_flexloop.systems.trajectory_source.TrajectorySource` plays
    (``complete_pieces``: ``breaks`` (k,), ``coeffs`` (k - 1, 9, 4), ascending powers of t - breaks[i]), held
    at its ends as Drake's PiecewisePolynomial holds them; with ``breaks`` empty the rigid reference from
    ``ref[0:6]`` (rho_mud = rho_d, rhodot_mud = rhodot_d, tau_hat_e = 0). m, rad, N.
    """
    check_shapes("complete_at", ref=(ref, (18,)))
    _complete_at(breaks, coeffs, float(t), ref)
    return ref
