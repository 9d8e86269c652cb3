"""Assumed-mode bases for a uniform Euler-Bernoulli link, and their modal integrals.

Each flexible link of the rig (Damaren, IJRR 19(3), 2000, Section 6; docs/model.md
section 4) bends in the plane with transverse deflection

    v(x, t) = sum_i q_i(t) psi_i(x),    0 <= x <= l,

where x is measured along the neutral axis from the rotor attachment (x = 0,
clamped: v = v' = 0) to the link tip (x = l, where the stator is clamped).
The paper discretises with "the exact cantilevered free bending modes of a
uniform beam", two per link for simulation and ten per link for the
eigenproblem (22). :class:`ClampedFreeBasis` provides them;
:class:`ShapeBasis` is the interface every assumed-mode basis implements, and
:func:`make_basis` builds one by name from a registry (the ``basis`` option,
``flexibility.basis`` of ``models/testbed.yaml``):

==========================  ==================================================
``clamped_free``            the paper's exact clamped-free modes (default)
``clamped_free_static``     static tip-moment and tip-force shapes, then
                            clamped-free modes (:class:`ClampedFreeStaticBasis`)
``craig_bampton``           static tip shapes, then clamped-clamped modes
                            (:class:`CraigBamptonBasis`)
``loaded``                  exact modes of the link carrying its stator as a
                            tip body (:class:`LoadedCantileverBasis`, needs
                            ``tip`` and ``mass_per_length``)
``polynomial``              monomials (x / l)^(i+1), the paper's open-chain
                            choice (:class:`PolynomialBasis`)
``legendre``                the same polynomial space, well conditioned
                            (:class:`LegendreBasis`)
==========================  ==================================================

The kinematics, dynamics and modal analysis use a basis only through its tip
values and slopes and its :class:`ModalIntegrals`, so every basis works there
unchanged. ``docs/basis_convergence.md`` compares their convergence in the
closed loop (issue #6).

Normalisation
-------------
With beta_i l the i-th root of 1 + cos(z) cosh(z) = 0 and

    sigma_i = (cosh beta_i l + cos beta_i l) / (sinh beta_i l + sin beta_i l),

the shapes are

    psi_i(x) = cosh(beta_i x) - cos(beta_i x)
               - sigma_i (sinh(beta_i x) - sin(beta_i x)),

dimensionless (q_i carries metres). This scaling gives

    int_0^l psi_i psi_j dx = l delta_ij,
    int_0^l psi_i'' psi_j'' dx = beta_i^4 l delta_ij,
    psi_i(l) = 2 (-1)^(i+1),

so for a link of mass per length rho the modal mass is rho l (the link mass)
for every mode and the modal stiffness is EI beta_i^4 l.

Numerical form
--------------
For high modes (beta l up to several hundred) cosh(beta x) and
sigma sinh(beta x) are both of size e^(beta l) / 2 while their difference is
O(1), so the textbook formula loses every digit (and overflows beyond
beta l ~ 710). With y = beta x, L = beta l and

    D = 1 - e^(-2L) + 2 sin(L) e^(-L)          (= 2 e^(-L) (sinh L + sin L)),
    sigma = (1 + e^(-2L) + 2 cos(L) e^(-L)) / D,
    1 - sigma = 2 e^(-L) (sin L - cos L - e^(-L)) / D,

the hyperbolic part is rewritten exactly as

    cosh y - sigma sinh y = A e^(y - L) + C e^(-y),
    A = (1 - sigma) e^L / 2 = (sin L - cos L - e^(-L)) / D,
    C = (1 + sigma) / 2,

in which every term is O(1) and no exponential has a positive argument.
Differentiating term by term,

    psi    =        A e^(y-L) + C e^(-y) - cos y + sigma sin y,
    psi'   = beta   (A e^(y-L) - C e^(-y) + sin y + sigma cos y),
    psi''  = beta^2 (A e^(y-L) + C e^(-y) + cos y - sigma sin y),
    psi''' = beta^3 (A e^(y-L) - C e^(-y) - sin y - sigma cos y).

Modal integrals (the rho- and EI-weighted integrals of 1, x and psi_i that
the link's mass matrix and stiffness are assembled from) are computed by
Gauss-Legendre quadrature, with a node count that makes them exact to
rounding; see :meth:`ShapeBasis.quadrature_points`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ClampedFreeBasis",
    "ClampedFreeStaticBasis",
    "CraigBamptonBasis",
    "LegendreBasis",
    "LoadedCantileverBasis",
    "PolynomialBasis",
    "TipBody",
    "clamped_clamped_beta_l",
    "loaded_cantilever_beta_l",
    "ModalIntegrals",
    "ShapeBasis",
    "available_bases",
    "clamped_free_beta_l",
    "gauss_legendre",
    "make_basis",
    "register_basis",
]

FloatArray = NDArray[np.float64]

# Evaluation points may overshoot [0, l] by this fraction of l (rounding in
# a caller's x = s * l); they are clipped to the interval. Beyond it: error.
_X_TOLERANCE = 1e-12

# Newton iterations for the roots of cos z + sech z = 0. The starting error
# is below 0.31 (mode 1) and the iteration converges quadratically, so six
# steps reach rounding for every mode; the loop also stops early.
_NEWTON_MAX_ITERATIONS = 50


def _read_only(array: np.ndarray) -> np.ndarray:
    """Mark ``array`` read-only (cached and shared arrays must not be edited)."""
    array.flags.writeable = False
    return array


def _check_length(length: float, name: str = "length") -> float:
    """Return ``length`` as a float, or raise ValueError naming ``name``."""
    value = float(length)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a positive finite length in m, got {length!r}")
    return value


def _check_count(n: int, name: str, minimum: int) -> int:
    """Return ``n`` as an int >= ``minimum``, or raise naming ``name``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(n).__name__}")
    if n < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {n}")
    return int(n)


def clamped_free_beta_l(n: int) -> FloatArray:
    """First ``n`` roots of the clamped-free frequency equation 1 + cos z cosh z = 0.

    The roots are the dimensionless wavenumbers beta_i l of the cantilever
    bending modes (docs/model.md section 4: 1.8751, 4.6941, 7.8548, 10.9955, ...);
    the natural frequencies of a uniform cantilever are
    omega_i = (beta_i l)^2 sqrt(EI / (rho l^4)).

    Parameters
    ----------
    n : int
        Number of roots, n >= 0.

    Returns
    -------
    numpy.ndarray
        Shape (n,), dimensionless, increasing; accurate to about 1e-15
        relative for every n.

    Notes
    -----
    Dividing by cosh z gives cos z + sech z = 0, which never overflows.
    Writing z = z0 + delta with z0 = (i - 1/2) pi, cos z = (-1)^i sin delta,
    so the equation solved by Newton's method is

        f(delta) = (-1)^i sin(delta) + sech(z0 + delta) = 0,

    starting from delta = 0. Solving for the small correction delta (about
    2 (-1)^(i+1) e^(-z0)) rather than z keeps delta to full relative
    precision; z0 + delta is formed once at the end.
    """
    n = _check_count(n, "n", 0)
    i = np.arange(1, n + 1, dtype=float)
    z0 = (i - 0.5) * np.pi
    sign = np.where(i % 2 == 0, 1.0, -1.0)  # (-1)^i
    delta = np.zeros(n)
    for _ in range(_NEWTON_MAX_ITERATIONS):
        z = z0 + delta
        e = np.exp(-z)
        sech = 2.0 * e / (1.0 + e * e)
        tanh = (1.0 - e * e) / (1.0 + e * e)
        f = sign * np.sin(delta) + sech
        df = sign * np.cos(delta) - sech * tanh
        step = f / df
        delta = delta - step
        if np.all(np.abs(step) <= 1e-17 * np.abs(z0 + delta)):
            break
    return z0 + delta


def gauss_legendre(n_points: int, length: float) -> tuple[FloatArray, FloatArray]:
    """Gauss-Legendre nodes and weights on [0, length].

    Parameters
    ----------
    n_points : int
        Number of nodes, >= 1. The rule integrates polynomials of degree
        up to 2 n_points - 1 exactly.
    length : float
        Interval length l, m.

    Returns
    -------
    x : numpy.ndarray
        Nodes in (0, l), m, shape (n_points,), increasing.
    w : numpy.ndarray
        Weights, m, shape (n_points,), summing to l.
    """
    n_points = _check_count(n_points, "n_points", 1)
    length = _check_length(length)
    t, w = np.polynomial.legendre.leggauss(n_points)
    half = 0.5 * length
    return half * (t + 1.0), half * w


@dataclass(frozen=True, eq=False)
class ModalIntegrals:
    """Mass and stiffness integrals of one uniform link in a shape basis.

    These are the link's contributions to the mass matrix and stiffness of
    the flexible open chain (eq. (2) of the paper): with phi(x) =
    col{1, x, psi_1(x), ..., psi_n(x)} the kinetic energy of a link whose
    points move as r(x) = r0 + x e1 + v(x) e2 in the rotating frame is a
    quadratic form in ``gram`` = int rho phi phi^T dx. Arrays are read-only.

    Attributes
    ----------
    mass : float
        m_L = int_0^l rho dx = rho l, kg.
    first_moment : float
        int_0^l rho x dx = rho l^2 / 2, kg m.
    second_moment : float
        int_0^l rho x^2 dx = rho l^3 / 3 (inertia about the joint), kg m^2.
    psi : numpy.ndarray
        int_0^l rho psi_i dx, shape (n,), kg (per unit q, in m).
    x_psi : numpy.ndarray
        int_0^l rho x psi_i dx, shape (n,), kg m.
    psi_psi : numpy.ndarray
        Modal mass matrix int_0^l rho psi_i psi_j dx, shape (n, n), kg.
    stiffness : numpy.ndarray
        Modal stiffness K_ij = EI int_0^l psi_i'' psi_j'' dx, shape (n, n),
        N/m (so that (1/2) q^T K q is the strain energy in J with q in m).
    gram : numpy.ndarray
        int rho phi phi^T dx, shape (n + 2, n + 2), assembled from the fields
        above (not an independent input):
        [[mass, first_moment, psi^T], [first_moment, second_moment, x_psi^T],
        [psi, x_psi, psi_psi]].
    """

    mass: float
    first_moment: float
    second_moment: float
    psi: FloatArray
    x_psi: FloatArray
    psi_psi: FloatArray
    stiffness: FloatArray
    gram: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        psi = np.array(self.psi, dtype=float).reshape(-1)
        n = psi.shape[0]
        x_psi = np.array(self.x_psi, dtype=float)
        psi_psi = np.array(self.psi_psi, dtype=float)
        stiffness = np.array(self.stiffness, dtype=float)
        if x_psi.shape != (n,):
            raise ValueError(f"x_psi must have shape ({n},), got {x_psi.shape}")
        if psi_psi.shape != (n, n):
            raise ValueError(f"psi_psi must have shape ({n}, {n}), got {psi_psi.shape}")
        if stiffness.shape != (n, n):
            raise ValueError(f"stiffness must have shape ({n}, {n}), got {stiffness.shape}")
        gram = np.empty((n + 2, n + 2))
        gram[0, 0] = self.mass
        gram[0, 1] = gram[1, 0] = self.first_moment
        gram[1, 1] = self.second_moment
        gram[0, 2:] = gram[2:, 0] = psi
        gram[1, 2:] = gram[2:, 1] = x_psi
        gram[2:, 2:] = psi_psi
        # Frozen dataclass: fields are set once here, through object.__setattr__.
        for name, value in (
            ("mass", float(self.mass)),
            ("first_moment", float(self.first_moment)),
            ("second_moment", float(self.second_moment)),
            ("psi", _read_only(psi)),
            ("x_psi", _read_only(x_psi)),
            ("psi_psi", _read_only(psi_psi)),
            ("stiffness", _read_only(stiffness)),
            ("gram", _read_only(gram)),
        ):
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        """Number of shape functions."""
        return int(self.psi.shape[0])

    @property
    def condition_number(self) -> float:
        """2-norm condition number of ``gram`` (the link's mass matrix in phi).

        Rounding in the mass data is amplified by up to this factor in the
        frequencies, so above ~1e10 (frequencies to ~1e-6 at best) a basis
        is no longer numerically meaningful; see ``drake_flexloop.analysis.basis_convergence``.
        """
        return float(np.linalg.cond(self.gram))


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
        Registry name of the basis (see :func:`make_basis`).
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
        """Build the basis from the options :func:`make_basis` passes.

        The default ignores ``tip``, ``mass_per_length`` and ``EI`` and calls
        ``cls(length, n)``; a basis whose shapes depend on the tip load
        (:class:`LoadedCantileverBasis`) overrides it.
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
    """Class decorator: make a :class:`ShapeBasis` subclass available to :func:`make_basis`.

    The class is registered under its ``name`` class attribute and is built
    by :func:`make_basis` through ``cls.from_options(length, n, tip=...,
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


def available_bases() -> tuple[str, ...]:
    """Registered basis names, sorted."""
    return tuple(sorted(_BASES))


def make_basis(
    name: str,
    length: float,
    n: int,
    *,
    tip: TipBody | None = None,
    mass_per_length: float | None = None,
    EI: float | None = None,
) -> ShapeBasis:
    """Build a registered assumed-mode basis by name (the ``basis`` model option).

    Parameters
    ----------
    name : str
        Registry name: ``"clamped_free"`` (the paper's choice, the default of
        ``models/testbed.yaml``), ``"clamped_free_static"``, ``"craig_bampton"``,
        ``"loaded"`` or ``"polynomial"``; see :func:`available_bases`.
    length : float
        Link length l, m.
    n : int
        Number of shape functions per link (paper: 2 for simulation, 10 for
        the eigenproblem (22)).
    tip : TipBody, optional
        The rigid body clamped to the link tip (the rig's stator), its
        moments about the tip. Used by ``"loaded"``, ignored by the others.
    mass_per_length : float, optional
        rho of the link, kg/m. Used by ``"loaded"`` (with ``tip``), ignored
        by the others.
    EI : float, optional
        Flexural rigidity, N m^2. No basis shape depends on it (the mode
        shapes of a uniform beam depend on EI only through the frequency);
        accepted so that callers can pass the whole link description.

    Raises
    ------
    ValueError
        If ``name`` is not registered (the message lists the valid names),
        or the basis needs ``tip`` and ``mass_per_length`` and they are missing.
    """
    try:
        cls = _BASES[name]
    except (KeyError, TypeError):
        valid = ", ".join(repr(b) for b in available_bases())
        raise ValueError(f"unknown basis {name!r}; valid values of basis: {valid}") from None
    return cls.from_options(length, n, tip=tip, mass_per_length=mass_per_length, EI=EI)


# -- the paper's basis ------------------------------------------------------


@register_basis
class ClampedFreeBasis(ShapeBasis):
    """Exact clamped-free bending modes of a uniform Euler-Bernoulli beam.

    The basis of the paper's Section 6 (and docs/model.md section 4):
    psi_i(x) = cosh b_i x - cos b_i x - sigma_i (sinh b_i x - sin b_i x),
    normalised so that int_0^l psi_i psi_j dx = l delta_ij and
    |psi_i(l)| = 2 (module docstring), and evaluated in the overflow-free
    exponential form, so any number of modes can be used.

    Parameters
    ----------
    length : float
        Link length l, m.
    n : int
        Number of modes, >= 0.

    Attributes
    ----------
    beta : numpy.ndarray
        Wavenumbers beta_i, 1/m, shape (n,); beta_i l = 1.8751, 4.6941, ...
    sigma : numpy.ndarray
        sigma_i = (cosh b_i l + cos b_i l) / (sinh b_i l + sin b_i l),
        dimensionless, shape (n,); tends to 1 as e^(-b_i l).
    """

    name: ClassVar[str] = "clamped_free"

    def __init__(self, length: float, n: int) -> None:
        super().__init__(length, n)
        beta_l = clamped_free_beta_l(self.n)
        sin_l, cos_l = np.sin(beta_l), np.cos(beta_l)
        e = np.exp(-beta_l)
        # D = 2 e^(-L) (sinh L + sin L): the common denominator, near 1.
        d = 1.0 - e * e + 2.0 * sin_l * e
        self.beta: FloatArray = _read_only(beta_l / self.length)
        self.sigma: FloatArray = _read_only((1.0 + e * e + 2.0 * cos_l * e) / d)
        # psi = A e^(y-L) + C e^(-y) - cos y + sigma sin y (module docstring).
        self._a: FloatArray = _read_only((sin_l - cos_l - e) / d)
        self._c: FloatArray = _read_only(0.5 * (1.0 + self.sigma))

    def _parts(self, x: FloatArray) -> tuple[FloatArray, ...]:
        """The O(1) terms A e^(y-L), C e^(-y), cos y and sin y, each (len(x), n)."""
        y = np.multiply.outer(x, self.beta)  # (len(x), n)
        grow = self._a * np.exp(np.multiply.outer(x - self.length, self.beta))
        decay = self._c * np.exp(-y)
        return grow, decay, np.cos(y), np.sin(y)

    def _values(self, x: FloatArray) -> FloatArray:
        grow, decay, cos_y, sin_y = self._parts(x)
        return grow + decay - cos_y + self.sigma * sin_y

    def _slopes(self, x: FloatArray) -> FloatArray:
        grow, decay, cos_y, sin_y = self._parts(x)
        return self.beta * (grow - decay + sin_y + self.sigma * cos_y)

    def _curvatures(self, x: FloatArray) -> FloatArray:
        grow, decay, cos_y, sin_y = self._parts(x)
        return self.beta**2 * (grow + decay + cos_y - self.sigma * sin_y)

    def third_derivatives(self, x: ArrayLike) -> FloatArray:
        """psi_i'''(x), 1/m^3, shape (len(x), n); EI v''' is the shear force.

        Zero at x = l for every mode (shear-free tip of the clamped-free beam).
        """
        grow, decay, cos_y, sin_y = self._parts(self._points(x))
        return self.beta**3 * (grow - decay - sin_y - self.sigma * cos_y)


# -- uniform-beam modes in the overflow-free exponential form ---------------
#
# A mode of a uniform Euler-Bernoulli beam at wavenumber beta is, with
# y = beta x, L = beta l and u = x / l,
#
#     psi = P e^(y-L) + Q e^(-y) + R cos y + S sin y,
#
# four functions that are O(1) on [0, l] for every L, so no coefficient is
# the difference of two exponentially large numbers (the textbook form
# cosh/sinh/cos/sin is the case P = (a + b) e^L / 2, Q = (a - b) / 2 and
# loses every digit for L beyond ~ 36). Boundary conditions are rows acting
# on col{P, Q, R, S}. At the clamped root, psi(0) = 0 and psi'(0) / beta = 0:
#
#     [e^(-L), 1, 1, 0] and [e^(-L), -1, 0, 1].
#
# At the tip u = 1 the k-th u-derivative is z^k d_k . col{P, Q, R, S} with
# z = beta l and the rows d_k of _tip_rows.


def _tip_rows(z: FloatArray) -> FloatArray:
    """d_k at u = 1 for k = 0..3: psi^(k)(1) = z^k d_k . (P, Q, R, S); shape (len(z), 4, 4)."""
    z = np.asarray(z, dtype=float)
    e = np.exp(-z)
    c, s = np.cos(z), np.sin(z)
    one = np.ones_like(z)
    return np.stack(
        [
            np.stack([one, e, c, s], axis=-1),
            np.stack([one, -e, -s, c], axis=-1),
            np.stack([one, e, -c, -s], axis=-1),
            np.stack([one, -e, s, -c], axis=-1),
        ],
        axis=-2,
    )


def _root_rows(z: FloatArray) -> FloatArray:
    """psi(0) = 0 and psi'(0) / beta = 0 as rows on (P, Q, R, S); shape (len(z), 2, 4)."""
    z = np.asarray(z, dtype=float)
    e = np.exp(-z)
    one, zero = np.ones_like(z), np.zeros_like(z)
    return np.stack(
        [np.stack([e, one, one, zero], axis=-1), np.stack([e, -one, zero, one], axis=-1)], axis=-2
    )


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


def clamped_clamped_beta_l(n: int) -> FloatArray:
    """First ``n`` nonzero roots of the clamped-clamped equation 1 - cos z cosh z = 0.

    z_i = 4.7300, 7.8532, 10.9956, ... (Blevins, Table 8-1): the
    dimensionless wavenumbers of a uniform beam clamped at both ends. They
    are the fixed-interface modes of :class:`CraigBamptonBasis` and the
    member frequencies J_0 of the Wittrick-Williams count in
    :func:`loaded_cantilever_beta_l`.

    Notes
    -----
    As in :func:`clamped_free_beta_l`: with z = z0 + delta, z0 = (i + 1/2) pi,
    cos z = -(-1)^i sin delta, and Newton's method solves
    f(delta) = -(-1)^i sin(delta) - sech(z0 + delta) = 0 from delta = 0
    (|delta| <= 0.018), to full relative precision in delta.
    """
    n = _check_count(n, "n", 0)
    i = np.arange(1, n + 1, dtype=float)
    z0 = (i + 0.5) * np.pi
    sign = np.where(i % 2 == 0, 1.0, -1.0)  # (-1)^i
    delta = np.zeros(n)
    for _ in range(_NEWTON_MAX_ITERATIONS):
        z = z0 + delta
        e = np.exp(-z)
        sech = 2.0 * e / (1.0 + e * e)
        tanh = (1.0 - e * e) / (1.0 + e * e)
        f = -sign * np.sin(delta) - sech
        df = -sign * np.cos(delta) + sech * tanh
        step = f / df
        delta = delta - step
        if np.all(np.abs(step) <= 1e-17 * np.abs(z0 + delta)):
            break
    return z0 + delta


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


class _ExponentialModeBasis(ShapeBasis):
    """Uniform-beam modes psi = P e^(y-L) + Q e^(-y) + R cos y + S sin y (not registered).

    Subclasses call :meth:`_set_modes` with the roots z_i = beta_i l and the
    unnormalised coefficients; this class normalises each mode to
    int_0^l psi^2 dx = l with psi''(0) > 0 (the clamped-free convention of
    the module docstring) and evaluates it without overflow.
    """

    def _set_modes(self, beta_l: FloatArray, coef: FloatArray) -> None:
        """Store wavenumbers beta_i = z_i / l and coefficients (4, n), then normalise."""
        self.beta_l: FloatArray = _read_only(np.array(beta_l, dtype=float))
        self.beta: FloatArray = _read_only(self.beta_l / self.length)
        self._coef = np.array(coef, dtype=float).reshape(4, self.n)
        if self.n:
            x, w = gauss_legendre(self.quadrature_points(), self.length)
            norm = np.sqrt((w @ self._values(x) ** 2) / self.length)
            root_curvature = self._curvatures(np.array([0.0]))[0]
            root_shear = self.third_derivatives(np.array([0.0]))[0]
            sign = np.where(
                np.abs(root_curvature) > 1e-8 * self.beta**2, np.sign(root_curvature), np.sign(root_shear)
            )
            self._coef = self._coef * (sign / norm)
        _read_only(self._coef)

    def _parts(self, x: FloatArray) -> tuple[FloatArray, ...]:
        """P e^(y-L), Q e^(-y), R cos y and S sin y, each (len(x), n)."""
        P, Q, R, S = self._coef
        y = np.multiply.outer(x, self.beta)
        grow = P * np.exp(np.multiply.outer(x - self.length, self.beta))
        return grow, Q * np.exp(-y), R * np.cos(y), S * np.sin(y), R * np.sin(y), S * np.cos(y)

    def _values(self, x: FloatArray) -> FloatArray:
        grow, decay, rc, ss, _, _ = self._parts(x)
        return grow + decay + rc + ss

    def _slopes(self, x: FloatArray) -> FloatArray:
        grow, decay, _, _, rs, sc = self._parts(x)
        return self.beta * (grow - decay - rs + sc)

    def _curvatures(self, x: FloatArray) -> FloatArray:
        grow, decay, rc, ss, _, _ = self._parts(x)
        return self.beta**2 * (grow + decay - rc - ss)

    def third_derivatives(self, x: ArrayLike) -> FloatArray:
        """psi_i'''(x), 1/m^3, shape (len(x), n); EI v''' is the shear force."""
        grow, decay, _, _, rs, sc = self._parts(self._points(x))
        return self.beta**3 * (grow - decay + rs - sc)


def _null_vectors(A: FloatArray) -> FloatArray:
    """Unit null vectors of a stack of singular 4 x 4 matrices, as columns (4, len)."""
    if A.shape[0] == 0:
        return np.zeros((4, 0))
    _, _, Vt = np.linalg.svd(A)
    return Vt[:, -1, :].T


class _ClampedClampedModes(_ExponentialModeBasis):
    """Modes of a uniform beam clamped at both ends (psi = psi' = 0 at 0 and l); not registered."""

    name: ClassVar[str] = "_clamped_clamped"

    def __init__(self, length: float, n: int) -> None:
        super().__init__(length, n)
        z = clamped_clamped_beta_l(self.n)
        d = _tip_rows(z)
        A = np.concatenate([_root_rows(z), d[:, 0:1], d[:, 1:2]], axis=-2)
        self._set_modes(z, _null_vectors(A))


@register_basis
class LoadedCantileverBasis(_ExponentialModeBasis):
    """Exact modes of a uniform cantilever carrying a rigid tip body (the stator).

    The link is clamped at x = 0 and carries at x = l a rigid body of mass m,
    first moment c and second moment J about the tip (:class:`TipBody`).
    With rho the mass per length, omega^2 = EI beta^4 / rho, and variation of
    the Lagrangian, the tip conditions are

        EI psi''(l)  =  omega^2 (c psi(l) + J psi'(l)),
        EI psi'''(l) = -omega^2 (m psi(l) + c psi'(l)),

    the full tip-body coupling. The roots beta_i l come from
    :func:`loaded_cantilever_beta_l` (bisection on the Wittrick-Williams
    count, robust for any n) and the shapes from the null vector of the
    boundary-condition matrix, in the overflow-free exponential form of
    :class:`_ExponentialModeBasis`. Normalisation: int_0^l psi_i^2 dx = l,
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
        """Build from :func:`make_basis` options; ``tip`` and ``mass_per_length`` are required."""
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


# -- static tip-load shapes and bases built on them -------------------------


def _static_shapes(x: FloatArray, length: float, order: int) -> FloatArray:
    """order-th derivative of the static tip-moment and tip-force shapes, in that order; (len(x), 2).

    s_M = u^2 is the deflection under a tip moment M = 2 EI / l^2
    (v = M x^2 / (2 EI)), s_F = u^2 (3 - u) / 2 the deflection under a tip
    force F = 3 EI / l^3 (v = F x^2 (3 l - x) / (6 EI)); u = x / l, both
    have unit tip deflection. Together they span x^2 and x^3.
    """
    u = x / length
    if order == 0:
        cols = (u * u, u * u * (3.0 - u) / 2.0)
    elif order == 1:
        cols = (2.0 * u / length, 1.5 * u * (2.0 - u) / length)
    elif order == 2:
        cols = (np.full_like(u, 2.0 / length**2), 3.0 * (1.0 - u) / length**2)
    else:
        cols = (np.zeros_like(u), np.full_like(u, -3.0 / length**3))
    return np.stack(cols, axis=-1)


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


def _modes_derivative(modes: ShapeBasis, x: FloatArray, order: int) -> FloatArray:
    """order-th derivative (0..3) of a mode basis at validated points."""
    if order == 0:
        return modes._values(x)
    if order == 1:
        return modes._slopes(x)
    if order == 2:
        return modes._curvatures(x)
    return modes.third_derivatives(x)


@register_basis
class ClampedFreeStaticBasis(_CombinationBasis):
    """The static tip-moment and tip-force shapes plus clamped-free modes.

    Composition for N functions (docs/model.md section 4; issue #6):

    * N = 1: the tip-moment shape s_M = u^2 alone (u = x / l);
    * N = 2: s_M and the tip-force shape s_F = u^2 (3 - u) / 2 (together
      they span x^2 and x^3);
    * N > 2: s_M, s_F and the clamped-free modes 1..N-2.

    The moment shape comes first because, alone, it is the better single
    function for the rig: at N = 1 it puts the four closed-loop frequencies
    within 2, 2, 35 and 30 % of the converged values, s_F alone within 18,
    15, 40 and 66 % (``docs/basis_convergence.md``): at the loop's first
    modes the link tips mostly rotate with the stators and the payload.

    The raw functions are Gram-Schmidt orthogonalised in that order in the
    stiffness inner product a(f, g) = int f'' g'' dx, then scaled to
    int_0^l psi^2 dx = l. Because s_M and s_F are static tip-load shapes,
    a(s_M, g) is proportional to g'(l) and a(s_F, g) to g(l): orthogonalised
    against them, psi_2 has zero tip slope and every psi_k, k > 2, zero tip
    deflection and slope (a clamped-free mode with its tip motion removed).
    The span, which is all Rayleigh-Ritz sees, is that of the raw functions;
    they are linearly independent because the clamped-free modes are not
    polynomials.

    The basis reproduces static tip moments (N >= 1) and tip forces (N >= 2)
    exactly, which the clamped-free modes alone never do (their tip
    curvature and shear vanish).
    """

    name: ClassVar[str] = "clamped_free_static"
    _mode_family: ClassVar[type] = ClampedFreeBasis

    def __init__(self, length: float, n: int) -> None:
        super().__init__(length, n)
        self._n_static = min(self.n, 2)
        self._modes = self._mode_family(self.length, max(self.n - 2, 0))
        self._orthogonalise()

    def _raw(self, x: FloatArray, order: int) -> FloatArray:
        """The static tip shapes (up to 2), then the modes of ``_mode_family``."""
        static = _static_shapes(x, self.length, order)[:, : self._n_static]
        return np.hstack([static, _modes_derivative(self._modes, x, order)])


@register_basis
class CraigBamptonBasis(ClampedFreeStaticBasis):
    """Static tip shapes plus clamped-clamped (fixed-interface) modes: Craig-Bampton for one link.

    The component-mode synthesis of Craig and Bampton (AIAA J. 6(7), 1968)
    applied to each link, whose interface with the rest of the loop is its
    tip (displacement and slope; the root is the body frame's clamp):

    * N = 1: the tip-moment shape s_M (as :class:`ClampedFreeStaticBasis`);
    * N = 2: s_M and s_F (the two constraint modes: they span every static
      tip displacement and slope, i.e. x^2 and x^3);
    * N > 2: s_M, s_F and the modes 1..N-2 of the link clamped at both ends.

    Orthogonalised as :class:`ClampedFreeStaticBasis` (stiffness
    Gram-Schmidt in that order, then int psi^2 dx = l). The clamped-clamped
    modes are already stiffness-orthogonal to s_M and s_F (they have zero tip
    deflection and slope), so they pass unchanged up to scale. For N <= 2 the
    basis equals ``clamped_free_static``; for N > 2 the internal functions are
    the exact modes of the link with its tip held, which is what the loop's
    tip loads leave to be represented once the static shapes carry the tip
    motion.
    """

    name: ClassVar[str] = "craig_bampton"
    _mode_family: ClassVar[type] = _ClampedClampedModes


@register_basis
class PolynomialBasis(ShapeBasis):
    """Monomials psi_i = (x / l)^(i+1), i = 1..n: the paper's open-chain choice.

    Damaren uses these for open chains and reports poor convergence for the
    closed loop; the basis is here to measure that. The integrals are the
    closed forms (exact up to one rounding per entry), with p = i + 1,
    q = j + 1:

        int psi_i dx = l / (p + 1),       int x psi_i dx = l^2 / (p + 2),
        int psi_i psi_j dx = l / (p + q + 1),
        int psi_i'' psi_j'' dx = p (p - 1) q (q - 1) / ((p + q - 3) l^3).

    The mass matrix is a Hilbert-type matrix: its condition number grows
    like e^(3.5 n), so beyond n ~ 8 the frequencies are dominated by rounding
    (see :attr:`ModalIntegrals.condition_number` and
    ``drake_flexloop.analysis.basis_convergence``). N = 2 spans x^2, x^3, the same space as
    the two static tip shapes.
    """

    name: ClassVar[str] = "polynomial"

    def _powers(self) -> FloatArray:
        return np.arange(2, self.n + 2, dtype=float)

    def _derivative(self, x: FloatArray, order: int) -> FloatArray:
        p = self._powers()
        u = (x / self.length)[:, None]
        coefficient = np.ones_like(p)
        for k in range(order):
            coefficient = coefficient * (p - k)
        # Where the coefficient vanishes (p < order) the exponent would be
        # negative; clip it so that 0 * u^0 = 0 also at u = 0.
        return coefficient * u ** np.maximum(p - order, 0.0) / self.length**order

    def _values(self, x: FloatArray) -> FloatArray:
        return self._derivative(x, 0)

    def _slopes(self, x: FloatArray) -> FloatArray:
        return self._derivative(x, 1)

    def _curvatures(self, x: FloatArray) -> FloatArray:
        return self._derivative(x, 2)

    def third_derivatives(self, x: ArrayLike) -> FloatArray:
        """psi_i'''(x), 1/m^3, shape (len(x), n)."""
        return self._derivative(self._points(x), 3)

    def _unit_integrals(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The closed forms of the class docstring (rho = EI = 1)."""
        l = self.length
        p = self._powers()
        pq = p[:, None] + p[None, :]
        curvature = p * (p - 1.0)
        return (
            l / (p + 1.0),
            l**2 / (p + 2.0),
            l / (pq + 1.0),
            np.outer(curvature, curvature) / ((pq - 3.0) * l**3),
        )


def _shifted_legendre(u: FloatArray, n: int, order: int) -> FloatArray:
    """d^order/du^order of P_k(2u - 1), k = 0..n-1; shape (len(u), n).

    Evaluated as the Legendre Vandermonde matrix times the Legendre
    differentiation matrix (the Legendre series of each derivative), so no
    power-basis coefficients (which grow like 5.8^k) appear.
    """
    if n == 0:
        return np.zeros((u.size, 0))
    t = 2.0 * u - 1.0
    if order == 0:
        return np.polynomial.legendre.legvander(t, n - 1)
    if order >= n:
        return np.zeros((u.size, n))
    derivative = np.polynomial.legendre.legder(np.eye(n), order, axis=0)  # (n - order, n)
    return np.polynomial.legendre.legvander(t, n - 1 - order) @ derivative * 2.0**order


@register_basis
class LegendreBasis(_CombinationBasis):
    """The span of ``polynomial`` (x^2 .. x^(N+1)) in a well-conditioned form.

    Raw functions u^2 P_k(2u - 1), k = 0..N-1 (u = x / l, P_k Legendre), in
    stiffness Gram-Schmidt as :class:`ClampedFreeStaticBasis`. They span
    exactly the monomials u^2 .. u^(N+1) of :class:`PolynomialBasis`, so
    Rayleigh-Ritz gives the same frequencies in exact arithmetic; but they
    are evaluated by the Legendre recurrence and are nearly orthogonal, so
    the mass matrix stays well conditioned for any N. The pair separates
    what the paper's polynomial *space* can do in the closed loop from what
    rounding in the monomials does (``docs/basis_convergence.md``). For
    N = 2 it spans x^2, x^3, like the two static tip shapes.
    """

    name: ClassVar[str] = "legendre"

    def __init__(self, length: float, n: int) -> None:
        super().__init__(length, n)
        self._orthogonalise()

    def quadrature_points(self) -> int:
        """Integrands are polynomials of degree <= 2 N + 2: N + 2 nodes are exact; 32 spare."""
        return self.n + 34

    def _raw(self, x: FloatArray, order: int) -> FloatArray:
        # (u^2 P)^(k) = u^2 P^(k) + 2 k u P^(k-1) + k (k - 1) P^(k-2), in u; / l^k for x.
        u = x / self.length
        n = self.n
        out = (u * u)[:, None] * _shifted_legendre(u, n, order)
        if order >= 1:
            out += 2.0 * order * u[:, None] * _shifted_legendre(u, n, order - 1)
        if order >= 2:
            out += order * (order - 1) * _shifted_legendre(u, n, order - 2)
        return out / self.length**order
