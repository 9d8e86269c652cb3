"""The Hamiltonian test: where ``G(jw) + G^H(jw) - 2 nu I`` is singular, from the eigenvalues of a Hamiltonian matrix.

It confirms a passivity index nu (:func:`~drake_flexloop.analysis.positive_real.passivity_index`):
no imaginary eigenvalue just below nu, some just above.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.analysis.hermitian_part import _hermitian_min, _split, _sub, as_modal, gain_scale

__all__ = ["hamiltonian_imaginary_eigenvalues"]


def hamiltonian_imaginary_eigenvalues(sys, nu: float, *, margin: float | None = None) -> np.ndarray:
    """Frequencies (rad/s, > 0) where ``G(jw) + G^H(jw) - 2 nu I`` is singular, from the Hamiltonian.

    For the part of G off the imaginary axis (stable, ``R = D + D^T - 2 nu I > 0``)
    these are the imaginary eigenvalues of::

        [[A - B R^-1 C, -B R^-1 B^T], [C^T R^-1 C, -(A - B R^-1 C)^T]]

    (zeros of ``G(s) + G^T(-s) - 2 nu I``). For nu near 0, R^-1 is large and
    the computed real parts of those eigenvalues carry large rounding, so an
    eigenvalue is only a candidate (``|Re| <= 0.1 |lambda|``), accepted if
    ``lambda_min(G + G^H) - 2 nu`` at its frequency is below ``margin``
    (default ``1e-6`` of the gain scale): zero at a crossing, at least
    ``2 (nu_index - nu)`` if nu is below the index. None found means
    ``G - nu I`` has a Hermitian part of one sign on the whole axis:
    positive, since it tends to R > 0 as w -> infinity.
    """
    real = as_modal(sys)
    axis, stable, rhp = _split(real)
    if rhp:
        raise ValueError("the Hamiltonian test needs G without poles in Re s > 0")
    offr = _sub(real, stable)
    off = offr.state_space()
    m = off.n_inputs
    R = off.D + off.D.T - 2.0 * nu * np.eye(m)
    if np.linalg.eigvalsh(R)[0] <= 0:
        raise ValueError("the Hamiltonian test needs D + D^T - 2 nu I > 0")
    A, B, C = off.A, off.B, off.C
    Ri = np.linalg.inv(R)
    Ah = A - B @ Ri @ C
    Ham = np.block([[Ah, -B @ Ri @ B.T], [C.T @ Ri @ C, -Ah.T]])
    lam = np.linalg.eigvals(Ham)
    cand = lam[(lam.imag > 0) & (np.abs(lam.real) <= 0.1 * np.abs(lam))]
    if not len(cand):
        return np.zeros(0)
    w = np.unique(cand.imag)
    vals, _, _ = _hermitian_min(offr, w, nu)
    margin = 1e-6 * gain_scale(real) if margin is None else margin
    return w[vals <= margin]
