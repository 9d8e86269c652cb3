"""(a) The residue test of positive realness (Newcomb 1966).

No pole in Re s > 0; every pole on the imaginary axis first order with a
Hermitian positive-semidefinite residue; ``G(jw) + G^H(jw) >= 0`` elsewhere
on the axis. For a lossless G (all poles on the axis, as eq. (29) with
zeta_s = 0) the last condition is ``D + D^T >= 0`` exactly (Hermitian axis
residues add nothing to the Hermitian part); otherwise it is checked on the
part of G off the axis with the refined frequency minimum of the passivity
index (:mod:`drake_flexloop.analysis.positive_real`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drake_flexloop.analysis.hermitian_part import (
    FREQUENCY_RTOL,
    HERMITIAN_RTOL,
    _grid_values,
    _refine_minima,
    _split,
    _square,
    _sub,
    as_modal,
    default_grid,
    gain_scale,
    rounding_scale,
)
from drake_flexloop.analysis.lti import norm2

__all__ = ["ResidueTestResult", "residue_test"]


@dataclass
class ResidueTestResult:
    """Verdict and evidence of the residue (Newcomb) test."""

    positive_real: bool
    rhp_poles: list  # poles with Re > 0
    axis_poles: list  # (frequency rad/s, simple, asymmetry_rel, min_eig_rel) per axis block
    all_simple: bool
    worst_frequency_hz: float | None  # of the axis residue with the largest asymmetry
    worst_asymmetry_rel: float  # ||R - R^H||_2 / max_k ||R_k||_2 (all blocks k) of that residue
    worst_min_eig_rel: float  # smallest eigenvalue of (R + R^H)/2 over the axis residues, / max_k ||R_k||
    D_sym_min_eig: float  # lambda_min(D + D^T)
    lossless: bool  # every pole on the axis: the test is then exactly Newcomb's
    off_axis_min: float | None  # min_w lambda_min(G_off + G_off^H + D + D^T) if not lossless
    off_axis_min_frequency_hz: float | None
    tolerances: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """The residue test's result as a JSON-ready dict."""
        return {
            "positive_real": self.positive_real,
            "lossless": self.lossless,
            "rhp_poles": [complex(p).__repr__() for p in self.rhp_poles],
            "n_axis_poles": len(self.axis_poles),
            "all_simple": self.all_simple,
            "worst_frequency_hz": self.worst_frequency_hz,
            "worst_asymmetry_rel": self.worst_asymmetry_rel,
            "worst_min_eig_rel": self.worst_min_eig_rel,
            "D_sym_min_eig": self.D_sym_min_eig,
            "off_axis_min": self.off_axis_min,
            "off_axis_min_frequency_hz": self.off_axis_min_frequency_hz,
            "tolerances": self.tolerances,
        }


def residue_test(sys, *, hermitian_rtol: float = HERMITIAN_RTOL, simple_tol: float = 1e-9,
                 frequency_rtol: float = FREQUENCY_RTOL, residue_scale: float | None = None) -> ResidueTestResult:
    """(a) The residue test (module docstring).

    Parameters
    ----------
    sys : StateSpace or ModalRealization
        Reduced to a minimal realisation first (a StateSpace).
    hermitian_rtol : float
        A residue R is Hermitian PSD if ``||R - R^H|| <= hermitian_rtol Rmax``
        and ``lambda_min((R + R^H) / 2) >= -hermitian_rtol Rmax`` with Rmax
        the largest residue's norm over all the blocks (the rounding of the
        realisation is absolute at that scale: with zeta_s > 0 the only axis
        residue is the rigid one, which a heavy payload makes small).
    residue_scale : float, optional
        Rmax, if given (for a subsystem of a larger system).
    simple_tol : float
        A pole is first order if the block's nilpotent part is below this
        (relative to ||A||: see :meth:`ModeBlock.nilpotency`).
    """
    real = as_modal(sys)
    _square(real)
    axis, stable, rhp = _split(real)
    res = [b.residue() for b in axis]
    # residue at +jw of a pair block; a real cluster at 0 has a real residue
    rmax = residue_scale if residue_scale is not None else max(
        [norm2(b.residue()) for b in real.blocks] + [1e-300])
    rows = []
    worst_asym, worst_f, worst_eig = 0.0, None, np.inf
    for b, r in zip(axis, res):
        asym = float(norm2(r - r.conj().T) / rmax)
        eig = float(np.linalg.eigvalsh(0.5 * (r + r.conj().T))[0] / rmax)
        simple = b.nilpotency() <= simple_tol
        f = abs(b.center) / (2 * np.pi)
        rows.append((abs(b.center), simple, asym, eig))
        if asym >= worst_asym:
            worst_asym, worst_f = asym, f
        worst_eig = min(worst_eig, eig)
    all_simple = all(r[1] for r in rows)
    Dsym = real.D + real.D.T
    dmin = float(np.linalg.eigvalsh(Dsym)[0]) if Dsym.size else 0.0
    dtol = frequency_rtol * max(norm2(real.D), gain_scale(real))
    lossless = not stable and not rhp
    off_min = off_f = None
    ok_off = dmin >= -dtol
    if stable and not rhp:
        off = _sub(real, stable)
        w, vals, _, norms = _grid_values(off, default_grid(off))
        wb, vb = _refine_minima(off, w, vals)
        tol_b = frequency_rtol * float(rounding_scale(off, [wb])[0])
        if dmin < vb:  # the minimum is at w -> infinity
            vb, wb, tol_b = dmin, np.inf, dtol
        off_min, off_f = float(vb), (None if not np.isfinite(wb) else float(wb / (2 * np.pi)))
        ok_off = vb >= -tol_b
    ok = (not rhp) and all_simple and worst_asym <= hermitian_rtol and worst_eig >= -hermitian_rtol and ok_off
    return ResidueTestResult(
        positive_real=bool(ok),
        rhp_poles=[b.center for b in rhp],
        axis_poles=rows,
        all_simple=all_simple,
        worst_frequency_hz=worst_f,
        worst_asymmetry_rel=float(worst_asym),
        worst_min_eig_rel=float(worst_eig if np.isfinite(worst_eig) else 0.0),
        D_sym_min_eig=dmin,
        lossless=lossless,
        off_axis_min=off_min,
        off_axis_min_frequency_hz=off_f,
        tolerances={"hermitian_rtol": hermitian_rtol, "simple_tol": simple_tol, "frequency_rtol": frequency_rtol},
    )
