"""The interface every assumed-mode basis of a link implements, and the registry of bases by name.

Each flexible link of the rig (Damaren, IJRR 19(3), 2000, Section 6; docs/model.md
section 4) bends in the plane with transverse deflection

    v(x, t) = sum_i q_i(t) psi_i(x),    0 <= x <= l,

where x is measured along the neutral axis from the rotor attachment (x = 0,
clamped: v = v' = 0) to the link tip (x = l, where the stator is clamped).
:class:`ShapeBasis` is the interface of a basis psi_1..psi_n: checked
evaluation of the shapes and their derivatives, the tip values and slopes,
and the cached :class:`~drake_flexloop.model.modal_integrals.ModalIntegrals`.
:class:`TipBody` describes the rigid body clamped to a link tip (the
stator), which a tip-loaded basis needs. :func:`register_basis` makes a
basis available by name to :func:`drake_flexloop.model.bases.make_basis`;
``_CombinationBasis`` is the common form of the bases built from raw
functions by stiffness Gram-Schmidt (:mod:`~drake_flexloop.model.tip_shape_bases`,
:mod:`~drake_flexloop.model.polynomial_bases`).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drake_flexloop.model.modal_integrals import (
    ModalIntegrals,
    _check_count,
    _check_length,
    _read_only,
    gauss_legendre,
)

__all__ = ["ShapeBasis", "TipBody", "register_basis"]

FloatArray = NDArray[np.float64]

# Evaluation points may overshoot [0, l] by this fraction of l (rounding in
# a caller's x = s * l); they are clipped to the interval. Beyond it: error.
_X_TOLERANCE = 1e-12


@dataclass(frozen=True)
class TipBody:
    """A rigid body clamped to a link tip (the rig's stator), moments about the tip.

    A point of the body at distance s beyond the tip, along the tip frame's
    axis, moves transversely by v(l) + s v'(l), so the body's kinetic energy
    is (1/2) [m vdot(l)^2 + 2 c vdot(l) vdot'(l) + J vdot'(l)^2]: the tip
    inertia matrix is [[m, c], [c, J]] on (v(l), v'(l)). Table 1 gives the
    stators' c and J about their inboard end, which is the link tip.

    Attributes
    ----------
    mass : float
        m, kg, >= 0.
    first_moment : float
        c = int s dm, kg m (about the link tip, along the link axis).
    second_moment : float
        J = int s^2 dm, kg m^2 (polar, about the link tip); J m >= c^2.
    """

    mass: float  # kg
    first_moment: float  # kg m, about the link tip
    second_moment: float  # kg m^2, about the link tip

    def __post_init__(self) -> None:
        for name in ("mass", "first_moment", "second_moment"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"tip.{name} must be finite, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)
        if self.mass < 0.0 or self.second_moment < 0.0:
            raise ValueError(
                f"tip.mass and tip.second_moment must be >= 0, got {self.mass}, {self.second_moment}"
            )
        # [[m, c], [c, J]] positive semidefinite (rounding slack 1e-12 relative).
        if self.first_moment**2 > self.mass * self.second_moment * (1.0 + 1e-12):
            raise ValueError(
                "tip inertia [[m, c], [c, J]] must be positive semidefinite (J m >= c^2), got "
                f"m = {self.mass}, c = {self.first_moment}, J = {self.second_moment}"
            )

    @property
    def inertia(self) -> FloatArray:
        """[[m, c], [c, J]], the tip inertia on (v(l), v'(l)); kg, kg m, kg m^2."""
        return np.array([[self.mass, self.first_moment], [self.first_moment, self.second_moment]])


class ShapeBasis(abc.ABC):
    """Abstract assumed-mode basis psi_1..psi_n on a link x in [0, l].

    Subclasses implement the unchecked evaluators ``_values``, ``_slopes`` and
    ``_curvatures`` on a validated 1-D float array; this class validates
    points, evaluates the tip, and computes and caches the modal integrals.
    Every shape must satisfy the clamped root conditions psi(0) = psi'(0) = 0
    of the paper's cantilevered elastic coordinates (Section 2).

    Attributes
    ----------
    length : float
        Link length l, m.
    n : int
        Number of shape functions (0 allowed: every evaluator then returns
        arrays with a zero-length last axis).
    name : str
        Registry name of the basis (see :func:`~drake_flexloop.model.bases.make_basis`).
    """

    name: ClassVar[str]

    def __init__(self, length: float, n: int) -> None:
        self.length: float = _check_length(length)
        self.n: int = _check_count(n, "n", 0)
        self._integrals_cache: dict[tuple[float, float], ModalIntegrals] = {}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(length={self.length!r}, n={self.n!r})"

    @classmethod
    def from_options(
        cls,
        length: float,
        n: int,
        *,
        tip: TipBody | None = None,
        mass_per_length: float | None = None,
        EI: float | None = None,
    ) -> ShapeBasis:
        """Build the basis from the options :func:`~drake_flexloop.model.bases.make_basis` passes.

        The default ignores ``tip``, ``mass_per_length`` and ``EI`` and calls
        ``cls(length, n)``; a basis whose shapes depend on the tip load
        (:class:`~drake_flexloop.model.loaded_cantilever.LoadedCantileverBasis`) overrides it.
        """
        del tip, mass_per_length, EI  # not used by a basis fixed by (l, n)
        return cls(length, n)

    # -- evaluation ---------------------------------------------------------

    def _points(self, x: ArrayLike) -> FloatArray:
        """Validate evaluation points: 1-D float array inside [0, l], m."""
        if np.iscomplexobj(x):
            raise TypeError("x must be real (metres along the link)")
        points = np.atleast_1d(np.asarray(x, dtype=float))
        if points.ndim != 1:
            raise ValueError(f"x must be a scalar or a 1-D array, got shape {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ValueError("x must be finite")
        slack = _X_TOLERANCE * self.length
        if points.size and (points.min() < -slack or points.max() > self.length + slack):
            raise ValueError(
                f"x must lie in [0, l] = [0, {self.length}] m, "
                f"got values in [{points.min()}, {points.max()}]"
            )
        return np.clip(points, 0.0, self.length)

    def values(self, x: ArrayLike) -> FloatArray:
        """Shape functions psi_i(x), dimensionless.

        Parameters
        ----------
        x : array_like
            Scalar or 1-D array of points along the link, m, in [0, l].

        Returns
        -------
        numpy.ndarray
            Shape (len(x), n); v(x) = values(x) @ q in m for q in m.
        """
        return self._values(self._points(x))

    def slopes(self, x: ArrayLike) -> FloatArray:
        """Slopes psi_i'(x), 1/m; v'(x) = slopes(x) @ q in rad. Shape (len(x), n)."""
        return self._slopes(self._points(x))

    def curvatures(self, x: ArrayLike) -> FloatArray:
        """Curvatures psi_i''(x), 1/m^2; v''(x) = curvatures(x) @ q in 1/m. Shape (len(x), n).

        The bending moment is EI v''(x) and the surface strain a strain gauge
        reads (Section 6) is -(h/2) v''(x) for a link of thickness h.
        """
        return self._curvatures(self._points(x))

    def tip_values(self) -> FloatArray:
        """psi_i(l), shape (n,): the stator translates with v(l) = tip_values() @ q."""
        return self._values(np.array([self.length]))[0]

    def tip_slopes(self) -> FloatArray:
        """psi_i'(l), 1/m, shape (n,): the stator rotates with v'(l) = tip_slopes() @ q."""
        return self._slopes(np.array([self.length]))[0]

    @abc.abstractmethod
    def _values(self, x: FloatArray) -> FloatArray:
        """psi(x) for validated points, shape (len(x), n)."""

    @abc.abstractmethod
    def _slopes(self, x: FloatArray) -> FloatArray:
        """psi'(x) for validated points, shape (len(x), n)."""

    @abc.abstractmethod
    def _curvatures(self, x: FloatArray) -> FloatArray:
        """psi''(x) for validated points, shape (len(x), n)."""

    # -- modal integrals ----------------------------------------------------

    def quadrature_points(self) -> int:
        """Gauss-Legendre node count that makes the modal integrals exact to rounding.

        The default suits shapes whose highest wavenumber is k ~ (n - 1/2) pi / l,
        like the clamped-free modes. The products psi_i psi_j and
        psi_i'' psi_j'' then contain e^(+-i 2k x) and, in the exponential
        boundary layers, e^(2k (x - l)). Mapped to t in [-1, 1] these are
        exp(i omega t) with omega = k l ~ n pi. Gauss-Legendre with N nodes
        has error ~ max_E |f| rho^(-2N) for f analytic inside the Bernstein
        ellipse E_rho; for exp(i omega t), max_E |f| = exp(omega (rho - 1/rho) / 2).
        With N = 3n the best rho (about 3.5) gives an error bound of about
        exp(-2.4 n), and the extra 32 nodes a further factor rho^(-64) ~ 1e-35,
        so the integrals are exact to rounding (1e-15 relative) for every n.
        Subclasses with other spectra override this.
        """
        return max(32, 3 * self.n + 32)

    def modal_integrals(self, mass_per_length: float, EI: float) -> ModalIntegrals:
        """Mass and stiffness integrals of a uniform link in this basis, cached.

        Parameters
        ----------
        mass_per_length : float
            rho = m_L / l of the link, kg/m (uniform).
        EI : float
            Flexural rigidity, N m^2 (docs/model.md: 39.3 N m^2 for the rig's links).

        Returns
        -------
        ModalIntegrals
            Read-only; the same object is returned for repeated
            (mass_per_length, EI).

        Notes
        -----
        The rigid moments rho l, rho l^2/2 and rho l^3/3 are exact closed
        forms; the integrals involving psi use :func:`gauss_legendre` with
        :meth:`quadrature_points` nodes. Symmetric matrices are symmetrised.
        """
        rho = float(mass_per_length)
        if not math.isfinite(rho) or rho <= 0.0:
            raise ValueError(
                f"mass_per_length must be positive and finite (kg/m), got {mass_per_length!r}"
            )
        ei = float(EI)
        if not math.isfinite(ei) or ei <= 0.0:
            raise ValueError(f"EI must be positive and finite (N m^2), got {EI!r}")
        key = (rho, ei)
        cached = self._integrals_cache.get(key)
        if cached is not None:
            return cached

        length = self.length
        psi, x_psi, psi_psi, stiffness = self._unit_integrals()
        integrals = ModalIntegrals(
            mass=rho * length,
            first_moment=rho * length**2 / 2.0,
            second_moment=rho * length**3 / 3.0,
            psi=rho * psi,
            x_psi=rho * x_psi,
            psi_psi=rho * 0.5 * (psi_psi + psi_psi.T),
            stiffness=ei * 0.5 * (stiffness + stiffness.T),
        )
        self._integrals_cache[key] = integrals
        return integrals

    def _unit_integrals(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """int psi, int x psi, int psi psi^T and int psi'' psi''^T over [0, l] (rho = EI = 1).

        Units m, m^2, m and 1/m^3. The default is Gauss-Legendre quadrature
        with :meth:`quadrature_points` nodes; a basis with closed forms
        overrides this.
        """
        x, w = gauss_legendre(self.quadrature_points(), self.length)
        psi = self._values(x)
        psi_dd = self._curvatures(x)
        return (
            w @ psi,
            (w * x) @ psi,
            (psi * w[:, None]).T @ psi,
            (psi_dd * w[:, None]).T @ psi_dd,
        )


# -- registry -------------------------------------------------------------

_BASES: dict[str, type[ShapeBasis]] = {}


def register_basis(cls: type[ShapeBasis]) -> type[ShapeBasis]:
    """Class decorator: make a :class:`ShapeBasis` subclass available to :func:`~drake_flexloop.model.bases.make_basis`.

    The class is registered under its ``name`` class attribute and is built
    by :func:`~drake_flexloop.model.bases.make_basis` through ``cls.from_options(length, n, tip=...,
    mass_per_length=..., EI=...)``; the default :meth:`ShapeBasis.from_options`
    ignores the keywords and calls ``cls(length, n)``.
    """
    if not (isinstance(cls, type) and issubclass(cls, ShapeBasis)):
        raise TypeError("register_basis expects a ShapeBasis subclass")
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{cls.__name__} needs a non-empty class attribute `name`")
    if name in _BASES and _BASES[name] is not cls:
        raise ValueError(f"basis name {name!r} is already registered to {_BASES[name].__name__}")
    _BASES[name] = cls
    return cls


# -- bases built from raw functions -------------------------------------------


class _CombinationBasis(ShapeBasis):
    """psi = raw C: fixed linear combinations of raw functions (not registered).

    Subclasses define ``_raw(x, order)`` (the raw functions' order-th
    derivatives, (len(x), n_raw)) and call :meth:`_orthogonalise`.
    """

    _coef: FloatArray

    @abc.abstractmethod
    def _raw(self, x: FloatArray, order: int) -> FloatArray:
        """The raw functions' order-th derivatives at x, (len(x), n_raw)."""

    def _orthogonalise(self) -> None:
        """C by Gram-Schmidt of the raw functions in the stiffness inner product, in order.

        Implemented as two passes of Cholesky-QR on the Jacobi-scaled
        stiffness Gram matrix (classical Gram-Schmidt with
        reorthogonalisation: the result is K-orthogonal to rounding even when
        the raw functions are nearly dependent), then each function is scaled
        to int_0^l psi^2 dx = l. Every psi_k is the raw function k minus its
        stiffness projection on raw functions 1..k-1.
        """
        x, w = gauss_legendre(self.quadrature_points(), self.length)
        raw_dd = self._raw(x, 2)
        K = (raw_dd * w[:, None]).T @ raw_dd
        C = np.diag(1.0 / np.sqrt(np.diag(K)))
        for _ in range(2):
            G = C.T @ K @ C
            L = np.linalg.cholesky(0.5 * (G + G.T))
            C = C @ np.linalg.inv(L).T
        psi = self._raw(x, 0) @ C
        C = C * np.sqrt(self.length / (w @ psi**2))
        self._coef = _read_only(C)

    def _values(self, x: FloatArray) -> FloatArray:
        return self._raw(x, 0) @ self._coef

    def _slopes(self, x: FloatArray) -> FloatArray:
        return self._raw(x, 1) @ self._coef

    def _curvatures(self, x: FloatArray) -> FloatArray:
        return self._raw(x, 2) @ self._coef

    def third_derivatives(self, x: ArrayLike) -> FloatArray:
        """psi_i'''(x), 1/m^3, shape (len(x), n); EI v''' is the shear force."""
        return self._raw(self._points(x), 3) @ self._coef
