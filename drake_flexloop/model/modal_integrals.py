"""Modal integrals of a uniform link in a shape basis, and the quadrature that computes them.

The kinematics, dynamics and modal analysis use an assumed-mode basis
(:mod:`drake_flexloop.model.shape_basis`) only through its tip values and
slopes and its :class:`ModalIntegrals`: the rho- and EI-weighted integrals
of 1, x and psi_i that the link's mass matrix and stiffness are assembled
from. Those involving psi are computed by Gauss-Legendre quadrature
(:func:`gauss_legendre`), with a node count that makes them exact to
rounding; see :meth:`~drake_flexloop.model.shape_basis.ShapeBasis.quadrature_points`.

The argument checks that every basis module shares (a link length, a
count) and the read-only marking of their cached arrays live here too: this
module is the one all of them import.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["ModalIntegrals", "gauss_legendre"]

FloatArray = NDArray[np.float64]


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
