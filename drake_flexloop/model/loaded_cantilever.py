"""Exact modes of a uniform cantilever carrying a rigid tip body: the ``loaded`` basis.

Each link of the rig carries its stator clamped to its tip (Table 1): a
rigid body with mass, first moment and second moment about the tip
(:class:`~drake_flexloop.model.shape_basis.TipBody`). :class:`LoadedCantileverBasis`
holds the exact modes of the link with that body, the full tip-body
coupling included; :func:`loaded_cantilever_beta_l` finds their
wavenumbers robustly for any number of modes (bisection on the
Wittrick-Williams count, then Brent's method on an overflow-free
determinant). The shapes are evaluated in the exponential form of
:mod:`drake_flexloop.model.beam_modes`.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from drake_flexloop.model.beam_modes import (
    _ExponentialModeBasis,
    _null_vectors,
    _root_rows,
    _tip_rows,
    clamped_clamped_beta_l,
)
from drake_flexloop.model.modal_integrals import _check_count, _read_only
from drake_flexloop.model.shape_basis import TipBody, register_basis

__all__ = ["LoadedCantileverBasis", "loaded_cantilever_beta_l"]

FloatArray = NDArray[np.float64]


def _loaded_tip_rows(z: FloatArray, mu: float, gamma: float, kappa: float) -> FloatArray:
    """The tip-body conditions as O(1) rows on (P, Q, R, S); shape (len(z), 2, 4).

    With u = x / l, z = beta l and omega^2 = EI z^4 / (rho l^4) the natural
    conditions at the tip (:class:`LoadedCantileverBasis`) are

        psi_uu  = z^4 (gamma psi + kappa psi_u)     (moment),
        psi_uuu = -z^4 (mu psi + gamma psi_u)       (shear);

    each row is divided by its largest power of z so that it stays O(1).
    """
    z = np.asarray(z, dtype=float)
    d = _tip_rows(z)
    zc = z[:, None]
    moment = (d[:, 2] - zc**2 * gamma * d[:, 0] - zc**3 * kappa * d[:, 1]) / (
        1.0 + zc**2 * abs(gamma) + zc**3 * kappa
    )
    shear = (d[:, 3] + zc * mu * d[:, 0] + zc**2 * gamma * d[:, 1]) / (1.0 + zc * mu + zc**2 * abs(gamma))
    return np.stack([moment, shear], axis=-2)


def _loaded_dynamic_stiffness(z: FloatArray, mu: float, gamma: float, kappa: float) -> FloatArray:
    """Dimensionless dynamic stiffness at the tip, beam plus tip body; shape (len(z), 2, 2).

    Maps the tip displacement and u-slope (V, V_u) of a clamped-root beam
    vibrating at z to the tip loads (-V_uuu, V_uu) (force l^3 / EI and
    moment l^2 / EI times l: the pair is work-conjugate to (V, V_u)), minus
    the tip body's inertia z^4 [[mu, gamma], [gamma, kappa]]. Symmetric; its
    poles are the clamped-clamped roots.
    """
    z = np.asarray(z, dtype=float)
    d = _tip_rows(z)
    A = np.concatenate([_root_rows(z), d[:, 0:1], d[:, 1:2]], axis=-2)  # (len(z), 4, 4)
    rhs = np.zeros((z.size, 4, 2))
    rhs[:, 2, 0] = 1.0  # V(1) = 1, V_u(1) = 0
    rhs[:, 3, 1] = 1.0 / z  # V(1) = 0, V_u(1) = z d_1 . coef = 1
    X = np.linalg.solve(A, rhs)  # (len(z), 4, 2)
    force = -(z**3)[:, None] * np.einsum("kj,kjc->kc", d[:, 3], X)
    moment = (z**2)[:, None] * np.einsum("kj,kjc->kc", d[:, 2], X)
    D = np.stack([force, moment], axis=-2)
    D = 0.5 * (D + np.swapaxes(D, -1, -2))
    z4 = (z**4)[:, None, None]
    return D - z4 * np.array([[mu, gamma], [gamma, kappa]])


def _loaded_eigenvalue_count(z: FloatArray, mu: float, gamma: float, kappa: float) -> np.ndarray:
    """Wittrick-Williams count: how many loaded-cantilever roots lie below each z.

    J(z) = J_0(z) + s{D(z)}: J_0 the clamped-clamped roots below z (the
    member with its tip node fixed), s the number of negative eigenvalues of
    the tip dynamic stiffness D of :func:`_loaded_dynamic_stiffness`
    (Wittrick and Williams, Q. J. Mech. Appl. Math. 24, 1971).
    """
    z = np.asarray(z, dtype=float)
    cc = clamped_clamped_beta_l(int(np.max(z) / np.pi) + 2)
    j0 = np.searchsorted(cc, z, side="left")
    D = _loaded_dynamic_stiffness(z, mu, gamma, kappa)
    # Eigenvalues of a symmetric 2 x 2: negative count from trace and determinant.
    tr = D[:, 0, 0] + D[:, 1, 1]
    det = D[:, 0, 0] * D[:, 1, 1] - D[:, 0, 1] ** 2
    s = np.where(det < 0.0, 1, np.where(tr < 0.0, 2, 0))
    return j0 + s


def _loaded_determinant(z: FloatArray, mu: float, gamma: float, kappa: float) -> FloatArray:
    """det [root rows; tip-body rows]: an O(1), overflow-free form of the frequency equation."""
    z = np.atleast_1d(np.asarray(z, dtype=float))
    return np.linalg.det(np.concatenate([_root_rows(z), _loaded_tip_rows(z, mu, gamma, kappa)], axis=-2))


# Stage 1 of the root finder stops when the count bracket is this narrow
# (relative to 1 + z); stage 2 widens a bracket without a sign change of the
# determinant by factors of 10 up to _LOADED_MAX_PAD (see below).
_LOADED_ISOLATION_WIDTH = 1e-9
_LOADED_MAX_PAD = 1e-5

_LOADED_ROOTS_CACHE: dict[tuple[float, float, float], FloatArray] = {}


def loaded_cantilever_beta_l(n: int, mu: float, gamma: float, kappa: float) -> FloatArray:
    """First ``n`` roots z = beta l of a uniform cantilever carrying a rigid tip body.

    Parameters
    ----------
    n : int
        Number of roots, >= 0.
    mu, gamma, kappa : float
        The tip body's mass, first moment and second moment about the tip,
        divided by rho l, rho l^2 and rho l^3 (rho the link's mass per
        length); mu, kappa >= 0 and mu kappa >= gamma^2.

    Returns
    -------
    numpy.ndarray
        Shape (n,), increasing; omega_i = z_i^2 sqrt(EI / (rho l^4)).

    Notes
    -----
    The frequency equation is det [root rows; tip rows] = 0 with the rows of
    :func:`_root_rows` and :func:`_loaded_tip_rows` (the full tip-body
    coupling: mass, first moment and second moment), an O(1) function for
    every z. Scanning it for sign changes could miss close pairs, so the
    roots are found in two stages:

    1. *Isolation.* The i-th root is the smallest z with count(z) >= i,
       count being the Wittrick-Williams count of
       :func:`_loaded_eigenvalue_count`, exact in exact arithmetic. A tip
       body lowers every root of the bare cantilever (min-max: it adds
       mass), so z_i < (i - 1/2) pi + 0.31 < (i + 1/2) pi brackets it. All
       roots are bisected together to a width of 1e-9 (1 + z).
    2. *Polishing.* The count loses accuracy right at a root near a
       clamped-clamped pole of the dynamic stiffness (where high roots lie:
       there one eigenvalue of D is huge and the other crosses zero), to
       about 1e-8 in z. So each isolated bracket is polished by Brent's
       method on the determinant, which has a simple zero there; if the
       determinant does not change sign over the bracket it is widened by
       factors of 10, up to 1e-5 (1 + z), and if that fails the bisection
       midpoint is kept.

    Results are cached per (mu, gamma, kappa).
    """
    n = _check_count(n, "n", 0)
    tip = TipBody(mu, gamma, kappa)  # validates finiteness and semidefiniteness
    key = (tip.mass, tip.first_moment, tip.second_moment)
    cached = _LOADED_ROOTS_CACHE.get(key)
    if cached is not None and cached.size >= n:
        return cached[:n].copy()
    m = max(n, 16, 0 if cached is None else 2 * cached.size)
    k = np.arange(1, m + 1)
    lo = np.zeros(m)
    hi = (k + 0.5) * np.pi
    for _ in range(200):
        if np.all(hi - lo <= _LOADED_ISOLATION_WIDTH * (1.0 + hi)):
            break
        mid = 0.5 * (lo + hi)
        above = _loaded_eigenvalue_count(mid, *key) >= k
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    roots = 0.5 * (lo + hi)
    f = lambda z: float(_loaded_determinant(z, *key)[0])  # noqa: E731
    for i in range(m):
        pad = 0.0
        while True:
            a = max(lo[i] - pad * (1.0 + lo[i]), 0.5 * lo[i])
            b = hi[i] + pad * (1.0 + hi[i])
            fa, fb = f(a), f(b)
            if fa == 0.0 or fb == 0.0 or np.sign(fa) != np.sign(fb):
                roots[i] = a if fa == 0.0 else b if fb == 0.0 else scipy.optimize.brentq(
                    f, a, b, xtol=4.0 * np.spacing(b), rtol=4.0 * np.finfo(float).eps
                )
                break
            pad = _LOADED_ISOLATION_WIDTH if pad == 0.0 else 10.0 * pad
            if pad > _LOADED_MAX_PAD:
                break
    roots = _read_only(roots)
    _LOADED_ROOTS_CACHE[key] = roots
    return roots[:n].copy()


@register_basis
class LoadedCantileverBasis(_ExponentialModeBasis):
    """Exact modes of a uniform cantilever carrying a rigid tip body (the stator).

    The link is clamped at x = 0 and carries at x = l a rigid body of mass m,
    first moment c and second moment J about the tip (:class:`~drake_flexloop.model.shape_basis.TipBody`).
    With rho the mass per length, omega^2 = EI beta^4 / rho, and variation of
    the Lagrangian, the tip conditions are

        EI psi''(l)  =  omega^2 (c psi(l) + J psi'(l)),
        EI psi'''(l) = -omega^2 (m psi(l) + c psi'(l)),

    the full tip-body coupling. The roots beta_i l come from
    :func:`loaded_cantilever_beta_l` (bisection on the Wittrick-Williams
    count, robust for any n) and the shapes from the null vector of the
    boundary-condition matrix, in the overflow-free exponential form of
    ``beam_modes._ExponentialModeBasis``. Normalisation: int_0^l psi_i^2 dx = l,
    psi_i''(0) > 0. The modes are orthogonal in the mass inner product
    *including the tip body*, int rho psi_i psi_j dx + t_i^T [[m, c], [c, J]] t_j
    = 0 for i != j with t = (psi(l), psi'(l)), and in the stiffness.

    With a zero tip body the basis is the clamped-free one; for the rig each
    link carries its own stator (``rig.build_rig`` passes it).

    Parameters
    ----------
    length : float
        Link length l, m.
    n : int
        Number of modes, >= 0.
    tip : TipBody
        The tip body, moments about the link tip.
    mass_per_length : float
        rho of the link, kg/m.

    Attributes
    ----------
    tip : TipBody
    mass_per_length : float
    mu, gamma, kappa : float
        m / (rho l), c / (rho l^2), J / (rho l^3).
    beta_l, beta : numpy.ndarray
        Roots z_i = beta_i l and wavenumbers beta_i (1/m), shape (n,).
    """

    name: ClassVar[str] = "loaded"

    def __init__(self, length: float, n: int, *, tip: TipBody, mass_per_length: float) -> None:
        super().__init__(length, n)
        if not isinstance(tip, TipBody):
            raise TypeError(f"tip must be a TipBody, got {type(tip).__name__}")
        rho = float(mass_per_length)
        if not math.isfinite(rho) or rho <= 0.0:
            raise ValueError(f"mass_per_length must be positive and finite (kg/m), got {mass_per_length!r}")
        self.tip: TipBody = tip
        self.mass_per_length: float = rho
        l = self.length
        self.mu: float = tip.mass / (rho * l)
        self.gamma: float = tip.first_moment / (rho * l**2)
        self.kappa: float = tip.second_moment / (rho * l**3)
        z = loaded_cantilever_beta_l(self.n, self.mu, self.gamma, self.kappa)
        A = np.concatenate([_root_rows(z), _loaded_tip_rows(z, self.mu, self.gamma, self.kappa)], axis=-2)
        self._set_modes(z, _null_vectors(A))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(length={self.length!r}, n={self.n!r}, tip={self.tip!r}, "
            f"mass_per_length={self.mass_per_length!r})"
        )

    @classmethod
    def from_options(
        cls,
        length: float,
        n: int,
        *,
        tip: TipBody | None = None,
        mass_per_length: float | None = None,
        EI: float | None = None,
    ) -> LoadedCantileverBasis:
        """Build from the options of :func:`~drake_flexloop.model.bases.make_basis`; needs ``tip``, ``mass_per_length``."""
        del EI  # the shapes do not depend on it
        if tip is None or mass_per_length is None:
            raise ValueError(
                "basis 'loaded' needs the tip body and the link's mass per length: "
                "make_basis('loaded', l, n, tip=TipBody(m, c, J), mass_per_length=rho)"
            )
        return cls(length, n, tip=tip, mass_per_length=mass_per_length)

    def natural_frequencies(self, EI: float) -> FloatArray:
        """omega_i = (beta_i l)^2 sqrt(EI / (rho l^4)), rad/s: the loaded cantilever's own."""
        return self.beta_l**2 * math.sqrt(float(EI) / (self.mass_per_length * self.length**4))
