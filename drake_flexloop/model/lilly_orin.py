"""Lilly-Orin, eqs. (10)-(12): the closed loop's constraint force, one kernel for both plants and both scalar types.

The truth plant's compiled dynamics (:mod:`drake_flexloop.model.dynamics_kernel`), its implicit stepper, the
design plant's rigid loop (compiled, and through :func:`drake_flexloop.model.dynamics.lilly_orin_multiplier`
for AutoDiffXd) and the numpy reference dynamics all call :func:`lilly_orin_from`.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kernels import kernel as _njit

__all__ = ["lilly_orin_from"]


@_njit
def _inv3(A):
    """Inverse of a 3x3 matrix by cofactors (any scalar type)."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    co0 = e * i - f * h
    co1 = f * g - d * i
    co2 = d * h - e * g
    det = a * co0 + b * co1 + c * co2
    out = np.empty((3, 3))
    out[0, 0] = co0 / det
    out[1, 0] = co1 / det
    out[2, 0] = co2 / det
    out[0, 1] = (c * h - b * i) / det
    out[1, 1] = (a * i - c * g) / det
    out[2, 1] = (b * g - a * h) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 2] = (c * d - a * f) / det
    out[2, 2] = (a * e - b * d) / det
    return out


@_njit
def lilly_orin_from(J, qdd_op, MinvJt, Jdv, g, gdot, alpha, qdd, lam):
    """Lilly-Orin, eqs. (10)-(12), with Baumgarte rate alpha: the one source of the constraint force.

    ``lambda = -(J M^-1 J^T)^-1 (J qddot_op + Jdot v + 2 alpha gdot + alpha^2 g)`` into ``lam`` (3) and
    ``qddot = qddot_op + M^-1 J^T lambda`` into ``qdd`` (n), from the open-chain accelerations ``qdd_op`` =
    M^-1 f (n), ``MinvJt`` = M^-1 J^T (n, 3), the 3-row constraint Jacobian ``J``, ``Jdv`` = Jdot v (3), the
    closure residual ``g`` and its rate ``gdot`` (3). Returns S^-1 = (J M^-1 J^T)^-1 (3, 3). With alpha = 0
    the loop obeys eq. (11) exactly, ``J qddot + Jdot v = 0``. Any scalar type.
    """
    n = qdd_op.shape[0]
    S = np.zeros((3, 3))
    for a in range(3):
        for p in range(n):
            ja = J[a, p]
            for b in range(3):
                S[a, b] = S[a, b] + ja * MinvJt[p, b]
    Sinv = _inv3(S)
    rhodd = np.empty(3)
    for a in range(3):
        acc = 0.0
        for p in range(n):
            acc = acc + J[a, p] * qdd_op[p]
        rhodd[a] = acc + Jdv[a] + 2.0 * alpha * gdot[a] + alpha * alpha * g[a]
    for a in range(3):
        acc = 0.0
        for b in range(3):
            acc = acc + Sinv[a, b] * rhodd[b]
        lam[a] = -acc
    for i in range(n):
        acc = 0.0
        for b in range(3):
            acc = acc + MinvJt[i, b] * lam[b]
        qdd[i] = qdd_op[i] + acc
    return Sinv
