"""Controller gains Lambda and K_d from the paper's bandwidth rule, eq. (56).

The paper chooses the gains of the control law (54) so that

    K_d Lambda = Omega_c^2 M_P,     K_d + M_P Lambda = 2 zeta Omega_c M_P      (56)

with ``M_P = diag{m_P, m_P, J_P}``. With ``K_d`` and ``Lambda`` diagonal the
equations decouple per axis. Writing ``K_d = k m`` (``m`` the axis' entry of
``M_P``), they read ``k Lambda = Omega_c^2`` and ``k + Lambda = 2 zeta
Omega_c``, so ``Lambda`` and ``k`` are the two roots of

    x^2 - 2 zeta Omega_c x + Omega_c^2 = 0,   x = Omega_c (zeta -+ sqrt(zeta^2 - 1)).

This is the rigid error dynamics ``(M_P s + K_d)(s + Lambda) = M_P (s^2 +
2 zeta Omega_c s + Omega_c^2)``: a product of two first-order factors, whose
roots are real. So (56) has a real positive solution only for ``zeta >= 1``
(docs/model.md section 6); the paper's ``zeta = 0.4`` is infeasible, and the nearest
feasible choice is ``zeta = 1``: ``Lambda = Omega_c``, ``K_d = Omega_c M_P``.

Branch choice for ``zeta > 1``
------------------------------
Both assignments of the two roots satisfy (56). The default,
``branch="small_lambda"``, takes the *smaller* root for ``Lambda`` and the
larger for ``K_d / M_P``. Reasons:

* With the paper's feedforward (``M_rhorho = M_P``, ``C_rho = 0``) the law
  (54) is ``tau_hat = M_P rhoddot_d - (K_d + M_P Lambda) rhotildedot_mu -
  K_d Lambda rhotilde_mu``: only the sum and the product enter, which (56)
  fixes. The branch is then immaterial.
* With the full feedforward (``M_rhorho(rho)`` of eq. 39, larger than
  ``M_P``, above all in phi) the rigid error dynamics become
  ``M_rhorho s_dot + (C_rho + K_d) s = 0`` with ``s = rhotildedot +
  Lambda rhotilde``: poles at ``-Lambda`` and about ``-K_d / M_rhorho``.
  Putting the larger root in ``K_d`` keeps the second pole from becoming
  very slow when ``M_rhorho >> M_P``, and it puts more of the damping into
  the strictly passive feedback ``-K_d s_mu`` of (53), whose stability
  argument (52) needs no model, rather than into the model-based term
  ``M_rhorho Lambda rhotildedot_mu`` of the feedforward (48). It also keeps
  the velocity gain ``M_rhorho Lambda + K_d`` on the differenced rate
  measurement lower.

``branch="large_lambda"`` gives the other assignment.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

__all__ = ["gains_from_eq56", "BRANCHES"]

#: Names of the two root assignments of eq. (56) for zeta > 1.
BRANCHES = ("small_lambda", "large_lambda")


def _check_M_P(M_P) -> np.ndarray:
    """M_P as its (3,) diagonal, from a (3,) vector or a diagonal (3, 3) matrix."""
    try:
        arr = np.asarray(M_P, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"M_P must be 3 positive numbers (kg, kg, kg m^2), got {M_P!r}") from exc
    if arr.shape == (3, 3):
        if np.any(arr - np.diag(np.diag(arr))):
            raise ValueError(f"M_P must be diagonal (eq. 56 is solved per axis), got {arr.tolist()}")
        arr = np.diag(arr).copy()
    if arr.shape != (3,):
        raise ValueError(
            f"M_P must have shape (3,) (diag{{m_P, m_P, J_P}}) or be a diagonal (3, 3) matrix,"
            f" got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"M_P entries must be finite and > 0 (kg, kg, kg m^2), got {arr.tolist()}")
    return arr


def gains_from_eq56(
    M_P,
    Omega_c: float,
    zeta: float,
    *,
    branch: Literal["small_lambda", "large_lambda"] = "small_lambda",
) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal gains ``Lambda`` and ``K_d`` solving eq. (56).

    Parameters
    ----------
    M_P : array_like, (3,) or diagonal (3, 3)
        The controller's payload mass matrix diag{m_P, m_P, J_P}; kg, kg, kg m^2.
    Omega_c : float
        Closed-loop bandwidth, rad/s, > 0 (the paper: 2.3).
    zeta : float
        Damping ratio, >= 1 (the paper's 0.4 is infeasible, see the module
        docstring).
    branch : {"small_lambda", "large_lambda"}
        Which root of ``x^2 - 2 zeta Omega_c x + Omega_c^2`` is ``Lambda``
        when ``zeta > 1`` (both satisfy (56)); the other is ``K_d / M_P``.
        Irrelevant at ``zeta = 1``.

    Returns
    -------
    Lambda : (3, 3) ndarray
        Diagonal, 1/s.
    K_d : (3, 3) ndarray
        Diagonal, N s/m (x, y) and N m s/rad (phi).

    Raises
    ------
    ValueError
        For ``zeta < 1`` (no real solution), ``Omega_c <= 0``, non-positive
        ``M_P`` or an unknown ``branch``.
    """
    m = _check_M_P(M_P)
    if isinstance(Omega_c, bool) or not isinstance(Omega_c, (int, float, np.floating, np.integer)):
        raise ValueError(f"Omega_c must be a number (rad/s), got {Omega_c!r}")
    if not (math.isfinite(Omega_c) and Omega_c > 0.0):
        raise ValueError(f"Omega_c = {Omega_c!r} rad/s is out of range; valid: (0, inf)")
    if isinstance(zeta, bool) or not isinstance(zeta, (int, float, np.floating, np.integer)):
        raise ValueError(f"zeta must be a number, got {zeta!r}")
    if not math.isfinite(zeta) or zeta < 1.0:
        raise ValueError(
            f"zeta = {zeta!r} is out of range; valid: zeta >= 1. With K_d and Lambda diagonal,"
            " eq. (56) factors per axis as (M_P s + K_d)(s + Lambda), whose roots are real, so it"
            " has no real positive solution for zeta < 1; the paper's zeta = 0.4 is infeasible."
            f" The nearest feasible choice is zeta = 1, giving Lambda = Omega_c = {Omega_c:g} 1/s"
            " and K_d = Omega_c M_P (docs/model.md section 6)."
        )
    if branch not in BRANCHES:
        raise ValueError(f"branch = {branch!r} is not a valid choice; valid: {', '.join(BRANCHES)}")
    root = math.sqrt(zeta * zeta - 1.0)
    # The product of the roots is Omega_c^2: compute the small one from it,
    # which avoids cancellation in zeta - root for large zeta.
    large = Omega_c * (zeta + root)
    small = Omega_c * Omega_c / large
    lam, k = (small, large) if branch == "small_lambda" else (large, small)
    Lambda = np.diag(np.full(3, lam))
    K_d = np.diag(k * m)
    return Lambda, K_d
