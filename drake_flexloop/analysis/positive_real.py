"""Positive-real tests and the passivity index of a linear system (Sections 3-4 of the paper).

The map from ``tau_hat`` to ``rhodot_mu`` is passive if and only if its
transfer function G(s) is positive real: analytic in Re s > 0 and
``G(s) + G^H(s) >= 0`` there (the paper after eq. 30). Four tests, each
a plain function on a :class:`~drake_flexloop.analysis.lti.StateSpace` (or a
:class:`~drake_flexloop.analysis.lti.ModalRealization`) that returns its verdict
with the evidence, each in its module ((d) and :func:`positive_real_tests`,
which runs all four, are here; what they share is
:mod:`~drake_flexloop.analysis.hermitian_part`):

(a) :func:`~drake_flexloop.analysis.residue_test.residue_test` (Newcomb 1966): no pole in Re s > 0; every pole on
    the imaginary axis first order with a Hermitian positive-semidefinite
    residue; ``G(jw) + G^H(jw) >= 0`` elsewhere on the axis. For a lossless
    G (all poles on the axis, as eq. (29) with zeta_s = 0) the last
    condition is ``D + D^T >= 0`` exactly (Hermitian axis residues add
    nothing to the Hermitian part); otherwise it is checked on the part of
    G off the axis with the refined frequency minimum of (d).
(b) :func:`~drake_flexloop.analysis.kyp_lmi.kyp_test`: the positive-real lemma as an LMI, solved with Drake's
    ``MathematicalProgram`` and an SDP solver of the wheel (Clarabel by
    default; SCS and CSDP are accepted). Non-strict, so that the lossless
    case is feasible::

        P = P^T >= 0,  [A^T P + P A, P B - C^T; B^T P - C, -(D + D^T) + 2 nu I] <= 0,

    maximising nu (the largest nu with G - nu I positive real, see (d)).
    The answer is checked afterwards against the LMI, never trusted from a
    status flag: a returned P by the largest eigenvalue of the LMI matrix
    (tolerance ``kyp_lmi.LMI_RTOL``); an "infeasible" by a Farkas certificate
    ``Z = Re(v v^H) >= 0``, ``v = [(jw - A)^-1 B u; u]``, which gives
    ``<Z, LMI(P, nu)> = 2 nu |u|^2 - u^H (G + G^H)(jw) u > 0`` for *every* P
    (verified on the state-space data).
(c) :func:`~drake_flexloop.analysis.frequency_test.frequency_sweep`: the smallest eigenvalue of ``G(jw) + G^H(jw)``
    on a frequency grid that clusters around each pole and skips the
    imaginary-axis poles themselves, refined around its minima.
(d) :func:`passivity_index`: ``nu = (1/2) min_w lambda_min(G(jw) + G^H(jw))``
    and the frequency where it occurs; the largest nu for which G - nu I is
    positive real. A negative nu is a shortage of passivity. An axis pole
    with a non-Hermitian (or indefinite) residue makes nu = -inf: near it
    the Hermitian part has an eigenvalue ~ -|R - R^H| / |w - w_alpha|. The
    value is confirmed from both sides by the LMI (b) on G - nu I, which
    bounds it from below (a verified P proves G - nu_LMI I positive real),
    while the sweep bounds it from above, and by the Hamiltonian test
    (:mod:`~drake_flexloop.analysis.hamiltonian_test`) of
    ``G - nu I`` (no imaginary eigenvalue just below nu, some just above).

The tolerances, and the rounding of the pipeline that justifies them, are
described in :mod:`~drake_flexloop.analysis.hermitian_part`.
``residue_test``, ``kyp_test`` and ``frequency_sweep`` stay importable from
this module, where the user's guide (docs/guide.md) has named them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from drake_flexloop.analysis.frequency_test import SweepResult, frequency_sweep
from drake_flexloop.analysis.hamiltonian_test import hamiltonian_imaginary_eigenvalues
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
from drake_flexloop.analysis.kyp_lmi import KYP_MAX_FULL_STATES, KypResult, kyp_test
from drake_flexloop.analysis.lti import norm2
from drake_flexloop.analysis.residue_test import ResidueTestResult, residue_test

__all__ = [
    "PassivityIndexResult",
    "PositiveRealReport",
    "passivity_index",
    "positive_real_tests",
    # documented at this path in docs/guide.md; their homes are residue_test, kyp_lmi, frequency_test
    "residue_test",
    "kyp_test",
    "frequency_sweep",
]


# ---------------------------------------------------------------------------
# (d) Passivity index
# ---------------------------------------------------------------------------


@dataclass
class PassivityIndexResult:
    """nu = (1/2) min_w lambda_min(G(jw) + G^H(jw)) and its confirmations."""

    nu: float  # -inf if an axis residue is not Hermitian PSD (or a pole in Re s > 0)
    frequency_hz: float | None  # where the minimum occurs (None: at w -> infinity)
    reason: str
    lmi: KypResult | None  # max-nu LMI: its nu_max is a verified lower bound
    lmi_gap: float | None  # nu - nu_LMI (>= 0 up to rounding): the two-sided bound's width
    hamiltonian: dict | None  # imaginary Hamiltonian eigenvalues just below and just above nu
    confirmed: bool | None
    tolerance: float = 0.0  # nu >= -tolerance counts as positive real (rounding, see rounding_scale)

    @property
    def positive_real(self) -> bool:
        """nu >= 0 up to rounding: G itself is positive real."""
        return bool(np.isfinite(self.nu) and self.nu >= -self.tolerance)

    def as_dict(self) -> dict:
        """The passivity index's result as a JSON-ready dict."""
        return {
            "nu": None if not np.isfinite(self.nu) else self.nu,
            "nu_is_minus_infinity": bool(np.isneginf(self.nu)),
            "frequency_hz": self.frequency_hz,
            "reason": self.reason,
            "lmi_nu": None if self.lmi is None else self.lmi.nu_max,
            "lmi_status": None if self.lmi is None else self.lmi.status,
            "lmi_gap": self.lmi_gap,
            "hamiltonian": self.hamiltonian,
            "confirmed": self.confirmed,
            "tolerance": self.tolerance,
            "positive_real": self.positive_real,
        }


def passivity_index(sys, *, confirm: bool = True, lmi: bool = True, solver: str = "clarabel",
                    hermitian_rtol: float = HERMITIAN_RTOL, max_full_states: int = KYP_MAX_FULL_STATES,
                    delta_rel: float = 1e-6) -> PassivityIndexResult:
    """(d) The passivity index (module docstring).

    Parameters
    ----------
    confirm : bool
        Also run the LMI on G - nu I (max nu) and the Hamiltonian test at
        ``nu -+ delta`` with ``delta = delta_rel max(|nu|, gain scale)``.
    lmi : bool
        With ``confirm``, run the LMI (default); False confirms by the
        Hamiltonian test alone (``lmi`` is then None in the result), for
        sweeps where the SDP would cost most of a point.
    """
    real = as_modal(sys)
    _square(real)
    axis, stable, rhp = _split(real)
    if rhp:
        return PassivityIndexResult(-np.inf, None, "a pole in Re s > 0", None, None, None, True, 0.0)
    rscale = max([norm2(b.residue()) for b in real.blocks] + [1e-300])
    rt = residue_test(_sub(real, axis, D=np.zeros_like(real.D)), hermitian_rtol=hermitian_rtol, residue_scale=rscale)
    if not (rt.all_simple and rt.worst_asymmetry_rel <= hermitian_rtol and rt.worst_min_eig_rel >= -hermitian_rtol):
        why = ("an imaginary-axis pole is not simple" if not rt.all_simple else
               f"the residue at {rt.worst_frequency_hz:.6g} Hz is not Hermitian PSD (asymmetry "
               f"{rt.worst_asymmetry_rel:.3g} of the largest): near it lambda_min(G + G^H) ~ -|R - R^H| / |w - w_alpha|")
        kyp = kyp_test(real, solver=solver, max_full_states=max_full_states) if confirm and lmi else None
        return PassivityIndexResult(-np.inf, rt.worst_frequency_hz, why, kyp, None, None,
                                    None if kyp is None else (kyp.status == "infeasible"), 0.0)
    off = _sub(real, stable)
    dmin = float(np.linalg.eigvalsh(real.D + real.D.T)[0])
    if stable:
        w, vals, _, _ = _grid_values(off, default_grid(off), norms=False)
        wb, vb = _refine_minima(off, w, vals)
    else:
        wb, vb = None, np.inf
    if vb >= dmin:
        nu2, wmin, why = dmin, None, "minimum at w -> infinity: lambda_min(D + D^T)"
        tol = 0.5 * FREQUENCY_RTOL * max(norm2(real.D), gain_scale(real))
    else:
        nu2, wmin, why = vb, wb, "minimum of lambda_min(G + G^H) on the axis"
        tol = 0.5 * FREQUENCY_RTOL * float(rounding_scale(off, [wb])[0])
    nu = 0.5 * nu2
    fhz = None if wmin is None else float(wmin / (2 * np.pi))
    if not confirm:
        return PassivityIndexResult(float(nu), fhz, why, None, None, None, None, tol)
    kyp = kyp_test(real, solver=solver, nu_test=nu, max_full_states=max_full_states) if lmi else None
    gap = None if kyp is None or kyp.nu_max is None else float(nu - kyp.nu_max)
    delta = delta_rel * max(abs(nu), gain_scale(real))
    ham = None
    if stable and wmin is not None:
        below = hamiltonian_imaginary_eigenvalues(real, nu - delta, margin=delta)
        # just above nu the test needs D + D^T - 2 (nu + delta) I > 0; when nu is within delta of
        # lambda_min(D + D^T) / 2 that fails, and G - (nu + delta) I is not PR at w -> infinity anyway
        above = (hamiltonian_imaginary_eigenvalues(real, nu + delta, margin=delta) if nu + delta < 0.5 * dmin
                 else None)
        ham = {"delta": float(delta), "n_imaginary_below": int(len(below)),
               "n_imaginary_above": None if above is None else int(len(above)),
               "crossings_above_hz": None if above is None else (above / (2 * np.pi)).tolist()}
    ok_lmi = kyp is None or kyp.status == "skipped" or (kyp.status == "feasible" and gap is not None
                                                         and abs(gap) <= delta)
    ok_ham = ham is None or (ham["n_imaginary_below"] == 0 and (ham["n_imaginary_above"] is None
                                                                 or ham["n_imaginary_above"] > 0))
    confirmed = None if kyp is None and ham is None else bool(ok_lmi and ok_ham)  # None: nothing ran to confirm
    return PassivityIndexResult(float(nu), fhz, why, kyp, gap, ham, confirmed, tol)


# ---------------------------------------------------------------------------
# All four
# ---------------------------------------------------------------------------


@dataclass
class PositiveRealReport:
    """The four tests on one system."""

    residue: ResidueTestResult
    kyp: KypResult
    sweep: SweepResult
    index: PassivityIndexResult
    n_states: int
    timing: dict
    gain_scale: float  # a size of G (gain_scale), for the index's tolerance

    @property
    def positive_real(self) -> bool:
        """The residue test's verdict (the primary one)."""
        return self.residue.positive_real

    @property
    def verdicts(self) -> dict:
        """The four tests' positive-real verdicts by name."""
        nu = self.index.nu
        return {
            "residue": self.residue.positive_real,
            "kyp_lmi": self.kyp.positive_real,
            "frequency_sweep": self.sweep.positive_real,
            "passivity_index": self.index.positive_real,
        }

    @property
    def agree(self) -> bool:
        """True if the four tests give the same verdict."""
        v = [x for x in self.verdicts.values() if x is not None]
        return len(set(v)) == 1

    def as_dict(self) -> dict:
        """The report as a JSON-ready dict."""
        return {
            "positive_real": self.positive_real,
            "verdicts": self.verdicts,
            "verdicts_agree": self.agree,
            "residue": self.residue.as_dict(),
            "kyp_lmi": self.kyp.as_dict(),
            "frequency_sweep": self.sweep.as_dict(),
            "passivity_index": self.index.as_dict(),
            "n_states": self.n_states,
            "timing_s": self.timing,
        }


def positive_real_tests(sys, *, solver: str = "clarabel", max_full_states: int = KYP_MAX_FULL_STATES,
                        confirm_index: bool = True) -> PositiveRealReport:
    """Run (a)-(d) on ``sys`` and collect the verdicts and evidence."""
    real = as_modal(sys)
    _square(real)
    t = {}
    t0 = time.perf_counter()
    rt = residue_test(real)
    t["residue"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sw = frequency_sweep(real)
    t["frequency_sweep"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    w_witness = 2 * np.pi * sw.min_frequency_hz
    ky = kyp_test(real, solver=solver, max_full_states=max_full_states, witness=(w_witness, None))
    t["kyp_lmi"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ix = passivity_index(real, confirm=confirm_index, solver=solver, max_full_states=max_full_states)
    t["passivity_index"] = time.perf_counter() - t0
    return PositiveRealReport(rt, ky, sw, ix, real.n_states, t, gain_scale(real))
