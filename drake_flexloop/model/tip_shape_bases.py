"""Static tip-load shapes and the bases built on them: ``clamped_free_static`` and ``craig_bampton``.

The clamped-free modes alone never reproduce a static tip moment or tip
force (their tip curvature and shear vanish), and in the closed loop the
links' tips are loaded by the stators and the payload. The two bases here
start from the static tip-moment and tip-force shapes and add mode shapes:
the clamped-free modes (:class:`ClampedFreeStaticBasis`) or the modes of the
link clamped at both ends (:class:`CraigBamptonBasis`), orthogonalised in the
stiffness inner product (``_CombinationBasis``).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from drake_flexloop.model.beam_modes import ClampedFreeBasis, _ClampedClampedModes
from drake_flexloop.model.shape_basis import ShapeBasis, _CombinationBasis, register_basis

__all__ = ["ClampedFreeStaticBasis", "CraigBamptonBasis"]

FloatArray = NDArray[np.float64]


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
