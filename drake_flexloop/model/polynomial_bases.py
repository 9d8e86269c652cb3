"""Polynomial bases of a link: the paper's monomials (``polynomial``) and their span in Legendre form (``legendre``).

Damaren uses monomials for open chains and reports poor convergence for the
closed loop; :class:`PolynomialBasis` is here to measure that, and
:class:`LegendreBasis` spans the same space in a well-conditioned form, so
that what the polynomial *space* can do is separated from what rounding in
the monomials does (``docs/basis_convergence.md``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from drake_flexloop.model.shape_basis import ShapeBasis, _CombinationBasis, register_basis

__all__ = ["LegendreBasis", "PolynomialBasis"]

FloatArray = NDArray[np.float64]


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
    (see :attr:`~drake_flexloop.model.modal_integrals.ModalIntegrals.condition_number` and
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
    stiffness Gram-Schmidt as :class:`~drake_flexloop.model.tip_shape_bases.ClampedFreeStaticBasis`. They span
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
