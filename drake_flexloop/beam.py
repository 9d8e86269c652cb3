"""Assumed-mode bases for a uniform Euler-Bernoulli link, and their modal integrals.

Each flexible link of the rig (Damaren, IJRR 19(3), 2000, Section 6; MODEL.md
section 4) bends in the plane with transverse deflection

    v(x, t) = sum_i q_i(t) psi_i(x),    0 <= x <= l,

where x is measured along the neutral axis from the rotor attachment (x = 0,
clamped: v = v' = 0) to the link tip (x = l, where the stator is clamped).
The paper discretises with "the exact cantilevered free bending modes of a
uniform beam", two per link for simulation and ten per link for the
eigenproblem (22). :class:`ClampedFreeBasis` provides them;
:class:`ShapeBasis` is the interface any other assumed-mode basis (static
tip-load shapes, tip-mass modes, polynomials) implements, and
:func:`make_basis` builds one by name from a registry.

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
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ClampedFreeBasis",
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
    bending modes (MODEL.md section 4: 1.8751, 4.6941, 7.8548, 10.9955, ...);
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
            Flexural rigidity, N m^2 (MODEL.md: 39.3 N m^2 for the rig's links).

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
        x, w = gauss_legendre(self.quadrature_points(), length)
        psi = self._values(x)
        psi_dd = self._curvatures(x)
        rho_w = rho * w
        psi_psi = (psi * rho_w[:, None]).T @ psi
        stiffness = ei * (psi_dd * w[:, None]).T @ psi_dd
        integrals = ModalIntegrals(
            mass=rho * length,
            first_moment=rho * length**2 / 2.0,
            second_moment=rho * length**3 / 3.0,
            psi=rho_w @ psi,
            x_psi=(rho_w * x) @ psi,
            psi_psi=0.5 * (psi_psi + psi_psi.T),
            stiffness=0.5 * (stiffness + stiffness.T),
        )
        self._integrals_cache[key] = integrals
        return integrals


# -- registry -------------------------------------------------------------

_BASES: dict[str, type[ShapeBasis]] = {}


def register_basis(cls: type[ShapeBasis]) -> type[ShapeBasis]:
    """Class decorator: make a :class:`ShapeBasis` subclass available to :func:`make_basis`.

    The class is registered under its ``name`` class attribute and must be
    constructible as ``cls(length, n)``.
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


def make_basis(name: str, length: float, n: int) -> ShapeBasis:
    """Build a registered assumed-mode basis by name (the ``basis`` model option).

    Parameters
    ----------
    name : str
        Registry name, e.g. ``"clamped_free"`` (the paper's choice).
    length : float
        Link length l, m.
    n : int
        Number of shape functions per link (paper: 2 for simulation, 10 for
        the eigenproblem (22)).

    Raises
    ------
    ValueError
        If ``name`` is not registered; the message lists the valid names.
    """
    try:
        cls = _BASES[name]
    except (KeyError, TypeError):
        valid = ", ".join(repr(b) for b in available_bases())
        raise ValueError(f"unknown basis {name!r}; valid values of basis: {valid}") from None
    return cls(length, n)


# -- the paper's basis ------------------------------------------------------


@register_basis
class ClampedFreeBasis(ShapeBasis):
    """Exact clamped-free bending modes of a uniform Euler-Bernoulli beam.

    The basis of the paper's Section 6 (and MODEL.md section 4):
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
