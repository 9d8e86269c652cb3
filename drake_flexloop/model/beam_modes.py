"""Exact bending modes of a uniform Euler-Bernoulli beam: the paper's clamped-free basis.

The paper discretises each link with "the exact cantilevered free bending
modes of a uniform beam", two per link for simulation and ten per link for
the eigenproblem (22): :class:`ClampedFreeBasis`, the default basis. The
same overflow-free exponential form (``_ExponentialModeBasis``) gives the
modes of the link clamped at both ends (``_ClampedClampedModes``, the
fixed-interface modes of :class:`~drake_flexloop.model.tip_shape_bases.CraigBamptonBasis`)
and of the link carrying its stator
(:class:`~drake_flexloop.model.loaded_cantilever.LoadedCantileverBasis`).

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
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drake_flexloop.model.modal_integrals import _check_count, _read_only, gauss_legendre
from drake_flexloop.model.shape_basis import ShapeBasis, register_basis

__all__ = ["ClampedFreeBasis", "clamped_clamped_beta_l", "clamped_free_beta_l"]

FloatArray = NDArray[np.float64]

# Newton iterations for the roots of cos z + sech z = 0. The starting error
# is below 0.31 (mode 1) and the iteration converges quadratically, so six
# steps reach rounding for every mode; the loop also stops early.
_NEWTON_MAX_ITERATIONS = 50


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


def clamped_clamped_beta_l(n: int) -> FloatArray:
    """First ``n`` nonzero roots of the clamped-clamped equation 1 - cos z cosh z = 0.

    z_i = 4.7300, 7.8532, 10.9956, ... (Blevins, Table 8-1): the
    dimensionless wavenumbers of a uniform beam clamped at both ends. They
    are the fixed-interface modes of :class:`~drake_flexloop.model.tip_shape_bases.CraigBamptonBasis` and the
    member frequencies J_0 of the Wittrick-Williams count in
    :func:`~drake_flexloop.model.loaded_cantilever.loaded_cantilever_beta_l`.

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
