"""Transmission zeros of the mu-tip map tau_hat -> rhodot_mu (eq. 29) and how they move with mu.

Inverting a plant along a trajectory (a feedforward that makes the output
follow a path exactly) is stable only if its zeros are in the open left
half plane: a right-half-plane zero makes the exact inverse grow without
bound, and a stable inverse must then be non-causal. The mu-tip output of
eq. (7) interpolates between the collocated joint output (mu = 0, for which
G(s) is positive real and so has no zero in Re s > 0) and the payload
itself (mu = 1, a non-collocated output through the flexible links).
:func:`zeros_against_mu` follows the zeros of the linearised map at rest
over mu and finds where the first one crosses into Re s > 0.

:func:`transmission_zeros` computes the finite invariant zeros of a square
minimal realisation ``(A, B, C, D)`` as the finite generalised eigenvalues
of the Rosenbrock pencil ``[[A, B], [C, D]] - s [[I, 0], [0, 0]]``
(scipy's QZ with homogeneous eigenvalues ``(alpha, beta)``, an eigenvalue
finite when ``|beta| > rtol |alpha|``, i.e. ``|s| < 1 / rtol``). On a minimal
realisation these are the transmission zeros: the s where G(s) loses rank.
The rate output makes s = 0 a zero of every column of the rigid part
(``rhodot = s rho``); zeros within ``rtol`` of the origin are reported apart.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from drake_flexloop.analysis.analysis_diagram import linearize_analysis
from drake_flexloop.analysis.lti import StateSpace, norm2
from drake_flexloop.model.params import check_mu
from drake_flexloop.model.rig import Rig

__all__ = ["transmission_zeros", "mu_tip_zeros", "zeros_against_mu"]


def transmission_zeros(sys, *, rtol: float = 1e-9) -> np.ndarray:
    """The finite transmission zeros (1/s) of a square system (a StateSpace or a ModalRealization), sorted by
    real part (largest first): the finite generalised eigenvalues of its Rosenbrock pencil (module docstring).

    ``sys`` should be minimal (:func:`drake_flexloop.analysis.lti.minimal_realization`): an uncontrollable or
    unobservable mode is an invariant zero too. ValueError for a non-square system.
    """
    ss = sys if isinstance(sys, StateSpace) else sys.state_space()
    A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C, ss.D))
    n, m = A.shape[0], B.shape[1]
    if C.shape[0] != m:
        raise ValueError(f"transmission_zeros needs a square system; got {C.shape[0]} outputs, {m} inputs")
    if n == 0:
        return np.zeros(0, dtype=complex)
    L = np.block([[A, B], [C, D]])
    M = np.zeros_like(L)
    M[:n, :n] = np.eye(n)
    ab = scipy.linalg.eigvals(L, M, homogeneous_eigvals=True)
    alpha, beta = ab[0], ab[1]
    finite = np.abs(beta) > rtol * np.abs(alpha)
    z = alpha[finite] / beta[finite]
    return z[np.argsort(-z.real, kind="stable")]


def mu_tip_zeros(rig: Rig, plant: str = "truth", *, mu: float, C1: float = 0.5, rho=None,
                 rtol: float = 1e-9) -> dict:
    """The zeros of the map tau_hat -> rhodot_mu (eqs. 7, 28, 29) of ``plant`` linearised at rest at the payload
    pose ``rho`` (m, m, rad; default the reference pose), undamped.

    Returns ``{"zeros": array (1/s), "at_origin": int, "max_real": float (1/s, of the zeros off the origin),
    "rhp": int (zeros with Re s > tol), "tol": float (1/s)}``. A zero counts as at the origin within
    ``sqrt(rtol)`` times the realisation's size, as in the right half plane above that (the zeros of the
    undamped plant come in pairs on or near the imaginary axis, so their real parts carry that much rounding).
    """
    ss = linearize_analysis(rig, plant, mu=check_mu(mu), C1=C1, rho=rho).minimal.state_space()
    z = transmission_zeros(ss, rtol=rtol)
    tol = np.sqrt(rtol) * max(norm2(ss.A), 1.0)
    origin = np.abs(z) <= tol
    off = z[~origin]
    return {"zeros": z, "at_origin": int(origin.sum()), "max_real": float(off.real.max()) if len(off) else -np.inf,
            "rhp": int((off.real > tol).sum()), "tol": float(tol)}


def zeros_against_mu(rig: Rig, plant: str = "truth", *, mus, C1: float = 0.5, rho=None, refine: int = 20,
                     rtol: float = 1e-9) -> dict:
    """:func:`mu_tip_zeros` (with ``rtol``) on the grid ``mus`` and the smallest mu with a zero in Re s > 0,
    refined by bisection (``refine`` halvings) between the last grid point without and the first with one.

    Returns ``{"mu": [...], "max_real": [...], "rhp": [...], "zeros": [arrays], "first_rhp_mu": float or None}``.
    """
    mus = [float(m) for m in mus]
    rows = [mu_tip_zeros(rig, plant, mu=m, C1=C1, rho=rho, rtol=rtol) for m in mus]
    out = {"mu": mus, "max_real": [r["max_real"] for r in rows], "rhp": [r["rhp"] for r in rows],
           "zeros": [r["zeros"] for r in rows], "first_rhp_mu": None}
    k = next((i for i, r in enumerate(rows) if r["rhp"] > 0), None)
    if k is None:
        return out
    if k == 0:
        out["first_rhp_mu"] = mus[0]
        return out
    lo, hi = mus[k - 1], mus[k]
    for _ in range(refine):
        mid = 0.5 * (lo + hi)
        if mu_tip_zeros(rig, plant, mu=mid, C1=C1, rho=rho, rtol=rtol)["rhp"] > 0:
            hi = mid
        else:
            lo = mid
    out["first_rhp_mu"] = hi
    return out
