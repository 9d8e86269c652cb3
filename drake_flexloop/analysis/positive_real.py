"""Positive-real tests and the passivity index of a linear system (Sections 3-4 of the paper).

The map from ``tau_hat`` to ``rhodot_mu`` is passive if and only if its
transfer function G(s) is positive real: analytic in Re s > 0 and
``G(s) + G^H(s) >= 0`` there (the paper after eq. 30). Four tests, each
a plain function on a :class:`~drake_flexloop.analysis.lti.StateSpace` (or a
:class:`~drake_flexloop.analysis.lti.ModalRealization`) that returns its verdict
with the evidence:

(a) :func:`residue_test` (Newcomb 1966): no pole in Re s > 0; every pole on
    the imaginary axis first order with a Hermitian positive-semidefinite
    residue; ``G(jw) + G^H(jw) >= 0`` elsewhere on the axis. For a lossless
    G (all poles on the axis, as eq. (29) with zeta_s = 0) the last
    condition is ``D + D^T >= 0`` exactly (Hermitian axis residues add
    nothing to the Hermitian part); otherwise it is checked on the part of
    G off the axis with the refined frequency minimum of (d).
(b) :func:`kyp_test`: the positive-real lemma as an LMI, solved with Drake's
    ``MathematicalProgram`` and an SDP solver of the wheel (Clarabel by
    default; SCS and CSDP are accepted). Non-strict, so that the lossless
    case is feasible::

        P = P^T >= 0,  [A^T P + P A, P B - C^T; B^T P - C, -(D + D^T) + 2 nu I] <= 0,

    maximising nu (the largest nu with G - nu I positive real, see (d)).
    The answer is checked afterwards against the LMI, never trusted from a
    status flag: a returned P by the largest eigenvalue of the LMI matrix
    (tolerance below); an "infeasible" by a Farkas certificate
    ``Z = Re(v v^H) >= 0``, ``v = [(jw - A)^-1 B u; u]``, which gives
    ``<Z, LMI(P, nu)> = 2 nu |u|^2 - u^H (G + G^H)(jw) u > 0`` for *every* P
    (verified on the state-space data).
(c) :func:`frequency_sweep`: the smallest eigenvalue of ``G(jw) + G^H(jw)``
    on a frequency grid that clusters around each pole and skips the
    imaginary-axis poles themselves, refined around its minima.
(d) :func:`passivity_index`: ``nu = (1/2) min_w lambda_min(G(jw) + G^H(jw))``
    and the frequency where it occurs; the largest nu for which G - nu I is
    positive real. A negative nu is a shortage of passivity. An axis pole
    with a non-Hermitian (or indefinite) residue makes nu = -inf: near it
    the Hermitian part has an eigenvalue ~ -|R - R^H| / |w - w_alpha|. The
    value is confirmed from both sides by the LMI (b) on G - nu I, which
    bounds it from below (a verified P proves G - nu_LMI I positive real),
    while the sweep bounds it from above, and by the Hamiltonian test of
    ``G - nu I`` (no imaginary eigenvalue just below nu, some just above).

Tolerances (relative; justified by the measured rounding of the pipeline):
Drake's linearisation of the rig and its minimal realisation reproduce the
modal residues to ~1e-10 and keep the design plant's exactly symmetric
residues symmetric to ~1e-11 of the largest one (tests/test_passivity*.py),
so a residue is called Hermitian when ``||R - R^H|| <= 1e-8`` of the largest
axis residue, 100 times that rounding and six orders below the truth plant's
asymmetry at mu = 0.8 (~0.08). The frequency tests compare
``lambda_min(G + G^H)`` with ``1e-8 ||G(jw)||``: the cancellation error of
``G + G^H`` is ~eps ||G||. The SDP solvers stop at a relative feasibility
of 1e-8; a returned P is accepted if the LMI's largest eigenvalue is below
``1e-7`` of the size of its terms.
"""

from __future__ import annotations

import functools

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
from pydrake.solvers import ClarabelSolver, CsdpSolver, MathematicalProgram, ScsSolver, SolverOptions

from drake_flexloop.analysis.lti import ModalRealization, ModeBlock, StateSpace, minimal_realization, norm2

__all__ = [
    "HERMITIAN_RTOL",
    "FREQUENCY_RTOL",
    "LMI_RTOL",
    "SOLVERS",
    "ResidueTestResult",
    "KypResult",
    "SweepResult",
    "PassivityIndexResult",
    "PositiveRealReport",
    "residue_test",
    "kyp_test",
    "frequency_sweep",
    "passivity_index",
    "hamiltonian_imaginary_eigenvalues",
    "positive_real_tests",
    "as_modal",
]

HERMITIAN_RTOL = 1e-8
FREQUENCY_RTOL = 1e-8
LMI_RTOL = 1e-7
#: Relative real part below which a pole is on the imaginary axis.
AXIS_RTOL = 1e-6
#: States of the off-axis part above which the full-P KYP LMI is skipped: the
#: wheel's SDP solvers scale like n^6 here (measured: 35 states 7 s with Clarabel).
KYP_MAX_FULL_STATES = 40
SOLVERS = {"clarabel": ClarabelSolver, "scs": ScsSolver, "csdp": CsdpSolver}


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------


def as_modal(sys) -> ModalRealization:
    """A minimal block-diagonal realisation of ``sys``, with its imaginary-axis poles put exactly on the axis.

    A StateSpace is reduced with :func:`~drake_flexloop.analysis.lti.minimal_realization`;
    a ModalRealization is taken as minimal. A block whose poles lie within
    ``AXIS_RTOL`` of the imaginary axis (a lossless mode; the rigid modes at
    s = 0) has the real part of its poles removed: ``A_k - Re(p) I`` (a
    pair) or ``0`` (a semisimple real cluster at 0). Rounding leaves real
    parts of ~1e-12 |p| there, and near such a pole they add a Hermitian
    part ``-2 Re(p) R / |w - w_k|^2`` that grows faster than any rounding of
    the residue, and would make an exactly lossless mode look active or
    lossy. Genuinely damped modes (zeta > AXIS_RTOL) are not touched.
    """
    if isinstance(sys, StateSpace):
        sys = minimal_realization(sys)
    if not isinstance(sys, ModalRealization):
        raise TypeError(f"expected a StateSpace or ModalRealization, got {type(sys).__name__}")
    blocks = []
    changed = False
    for b in sys.blocks:
        if _classify(b) == "axis":
            if b.is_pair:
                sigma = float(np.mean(b.poles.real))
                A = b.A - sigma * np.eye(b.dim)
                center = complex(0.0, abs(b.center.imag))
            else:
                A = np.zeros_like(b.A) if b.nilpotency() <= 1e-9 else b.A - b.center.real * np.eye(b.dim)
                center = 0j
            if not (np.array_equal(A, b.A) and center == b.center):
                changed = True
                b = ModeBlock(A=A, B=b.B, C=b.C, E=b.E, F=b.F, center=center, scale=b.scale,
                              b_scale=b.b_scale, c_scale=b.c_scale)
        blocks.append(b)
    return ModalRealization(tuple(blocks), sys.D, dict(sys.removed)) if changed else sys


def _square(real: ModalRealization):
    p, m = real.D.shape
    if p != m:
        raise ValueError(f"positive realness needs a square system; got {p} outputs and {m} inputs")


def _rigid_tol(blk: ModeBlock) -> float:
    return 1e-9 * blk.scale


def _classify(blk: ModeBlock) -> str:
    """'rhp', 'axis' or 'stable' for a block of a minimal realisation."""
    c = blk.center
    if blk.is_pair:
        if abs(c.real) <= AXIS_RTOL * abs(c):
            return "axis"
    elif abs(c.real) <= _rigid_tol(blk):
        return "axis"
    return "rhp" if c.real > 0 else "stable"


def _split(real: ModalRealization):
    axis, stable, rhp = [], [], []
    for b in real.blocks:
        {"axis": axis, "stable": stable, "rhp": rhp}[_classify(b)].append(b)
    return axis, stable, rhp


def _sub(real: ModalRealization, blocks, D=None) -> ModalRealization:
    return ModalRealization(tuple(blocks), real.D if D is None else D)


@functools.lru_cache(maxsize=4096)  # blocks are immutable and hash by identity; a test asks for each a few times
def _block_gain(b: ModeBlock) -> float:
    """Size of a block's transfer function numerator: max(||residue||, ||C_k|| ||B_k||).

    The second covers a defective block, whose residue at the cluster
    centre can vanish (1/(s+1)^2) while the block is not small.
    """
    return float(max(norm2(b.residue()), norm2(b.C) * norm2(b.B)))


def gain_scale(real: ModalRealization) -> float:
    """A size of G: max of ||D|| and (block gain) / |pole| over the blocks (|pole| -> omega_min for s = 0).

    The block gain is :func:`_block_gain`; this is about the peak of
    ``||G(jw)||`` away from resonances, the scale of the LMI's tolerance on nu.
    """
    freqs = [abs(b.center) for b in real.blocks if abs(b.center) > _rigid_tol(b)]
    w_min = min(freqs) if freqs else 1.0
    vals = [norm2(real.D)]
    for b in real.blocks:
        r = _block_gain(b)
        vals.append(r / max(abs(b.center), w_min if abs(b.center) <= _rigid_tol(b) else abs(b.center)))
    return float(max(max(vals), 1e-300))


def rounding_scale(real: ModalRealization, w) -> np.ndarray:
    """``||D|| + Rmax sum_k 1 / |jw - p_k|``: the size G(jw) would have if every residue were the largest.

    The rounding of the residues is absolute (~1e-10 of the largest one,
    whatever the mode), so near a weak mode ``G + G^H`` carries rounding of
    this size rather than of ``||G(jw)||``; the frequency tests compare with it.
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    rmax = max([_block_gain(b) for b in real.blocks] + [0.0])
    acc = np.zeros_like(w)
    for b in real.blocks:
        for p in b.poles:
            acc += 1.0 / np.maximum(np.abs(1j * w - p), 1e-300)
    return norm2(real.D) + rmax * acc


def _hermitian_min(real: ModalRealization, w, shift: float = 0.0, norms: bool = True, vectors: bool = True):
    """lambda_min(G(jw) + G^H(jw)) - 2 shift, its eigenvector (None with ``vectors=False``) and ||G(jw)|| (None
    with ``norms=False``), for an array w."""
    G = real.evaluate(1j * np.asarray(w, dtype=float))
    H = G + np.conj(np.swapaxes(G, 1, 2))
    if vectors:
        lam, vec = np.linalg.eigh(H)
        vec = vec[:, :, 0]
    else:
        lam, vec = np.linalg.eigvalsh(H), None
    return lam[:, 0] - 2.0 * shift, vec, np.linalg.norm(G, ord=2, axis=(1, 2)) if norms else None


def default_grid(real: ModalRealization, points_per_decade: int = 200, local_points: int = 24) -> np.ndarray:
    """Frequencies (rad/s) for the sweep: a log grid two decades beyond the poles plus points around each.

    Around each pole of frequency w_k and damping ratio z_k the grid adds
    ``w_k (1 + t max(z_k, 1e-4))`` for ``t`` in [-8, 8] (not t = 0 for a pole
    on the axis: the sweep must not hit it). Below the modes, the off-axis
    part's Hermitian part is ``H(w) = M0 + M0^T + w S1 - w^2 P2 + ...`` with
    ``G(jw) = M0 + jw M1 + (jw)^2 M2 + ...``, ``M_k = -C A^-(k+1) B``
    (``M0 = D - C A^-1 B``), ``S1 = j (M1 - M1^T)`` and ``P2 = M2 + M2^T``; when
    M0 + M0^T is singular its low-frequency dip sits near ``w* = ||S1|| /
    ||P2||``, which moves towards 0 as a nearly nodal G becomes nodal: two
    decades around w* are added.
    """
    freqs = [abs(b.center) for b in real.blocks if abs(b.center) > _rigid_tol(b)]
    if not freqs:
        freqs = [1.0]
    lo, hi = min(freqs) / 100.0, max(freqs) * 100.0
    k = max(int(points_per_decade * np.log10(hi / lo)), 10)
    grid = [np.logspace(np.log10(lo), np.log10(hi), k)]
    st = [b for b in real.blocks if _classify(b) == "stable"]
    if st:
        off = _sub(real, st).state_space()
        X1 = np.linalg.solve(off.A, off.B)
        X2 = np.linalg.solve(off.A, X1)
        X3 = np.linalg.solve(off.A, X2)
        M1, M2 = -off.C @ X2, -off.C @ X3
        S1, P2 = norm2(M1 - M1.T), norm2(M2 + M2.T)
        if S1 > 0 and P2 > 0:
            ws = S1 / P2
            grid.append(np.logspace(np.log10(ws) - 2, np.log10(ws) + 2, 4 * points_per_decade // 2))
    t = np.linspace(-8.0, 8.0, 2 * local_points + 1)
    t = t[t != 0.0]
    for b in real.blocks:
        wk = abs(b.center)
        if wk <= _rigid_tol(b):
            continue
        z = max(-b.center.real / wk, 1e-4)
        grid.append(wk * (1.0 + t * z))
        if _classify(b) != "axis":
            grid.append(np.array([abs(b.center.imag)]))
    g = np.unique(np.concatenate(grid))
    g = g[g > 0]
    # never sit on an axis pole
    for b in real.blocks:
        if _classify(b) == "axis" and abs(b.center) > _rigid_tol(b):
            g = g[np.abs(g - abs(b.center)) > 1e-9 * abs(b.center)]
    return g


def _grid_values(real: ModalRealization, w, max_extra_decades: int = 8, points_per_decade: int = 100,
                 norms: bool = True):
    """lambda_min(G + G^H) on ``w`` (with its eigenvectors and ||G||, or with ``norms=False`` without), the grid
    extended a decade at a time below its first point while the
    minimum sits there.

    Below the first mode the Hermitian part of a nearly nodal G dips like
    ``-w |K - K^T| + w^2 (...)`` with K the modes' static residue sum: the dip
    moves to w ~ |K - K^T| towards 0 as the asymmetry vanishes (Lemma 3), below
    any fixed grid.
    """
    w = np.asarray(w, dtype=float)
    want = norms  # the norms and the eigenvectors, or neither (the index needs only the values)
    vals, vec, norms = _hermitian_min(real, w, norms=want, vectors=want)
    for _ in range(max_extra_decades):
        if int(np.argmin(vals)) != 0:
            break
        lo = np.logspace(np.log10(w[0]) - 1, np.log10(w[0]), points_per_decade + 1)[:-1]
        v2, e2, n2 = _hermitian_min(real, lo, norms=want, vectors=want)
        w, vals = np.concatenate([lo, w]), np.concatenate([v2, vals])
        vec, norms = (np.concatenate([e2, vec]), np.concatenate([n2, norms])) if want else (None, None)
    return w, vals, vec, norms


def _refine_minima(real: ModalRealization, w, vals, n_candidates: int = 6, shift: float = 0.0):
    """Refine the smallest local minima of lambda_min(H(w)) by bounded search in log w."""
    idx = [i for i in range(len(w)) if (i == 0 or vals[i] <= vals[i - 1]) and (i == len(w) - 1 or vals[i] <= vals[i + 1])]
    idx = sorted(idx, key=lambda i: vals[i])[:n_candidates]
    best_w, best_v = w[int(np.argmin(vals))], float(np.min(vals))
    poles = [abs(b.center) for b in real.blocks if _classify(b) == "axis" and abs(b.center) > _rigid_tol(b)]
    for i in idx:
        lo, hi = w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)]
        for p in poles:  # keep the search off the imaginary-axis poles (relative 1e-6)
            if lo < p < hi:
                if w[i] < p:
                    hi = min(hi, p * (1 - 1e-6))
                else:
                    lo = max(lo, p * (1 + 1e-6))
        a, b = np.log(lo), np.log(hi)
        if b <= a:
            continue
        f = lambda lw: float(_hermitian_min(real, [np.exp(lw)], shift, norms=False, vectors=False)[0][0])  # noqa: E731
        r = scipy.optimize.minimize_scalar(f, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
        if r.fun < best_v:
            best_v, best_w = float(r.fun), float(np.exp(r.x))
    return best_w, best_v


# ---------------------------------------------------------------------------
# (a) Residue test
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# (c) Frequency sweep
# ---------------------------------------------------------------------------


@dataclass
class SweepResult:
    """lambda_min(G(jw) + G^H(jw)) on a grid (rad/s), with the refined minimum."""

    positive_real: bool
    w: np.ndarray  # rad/s
    min_eig: np.ndarray  # lambda_min(G + G^H) at w
    gain: np.ndarray  # ||G(jw)||_2
    min_value: float  # refined minimum of min_eig
    min_frequency_hz: float
    min_relative: float  # min over w of min_eig / (2 ||G(jw)||)
    n_points: int

    def as_dict(self) -> dict:
        """The frequency sweep's result as a JSON-ready dict."""
        return {
            "positive_real": self.positive_real,
            "min_eig": self.min_value,
            "min_frequency_hz": self.min_frequency_hz,
            "min_relative": self.min_relative,
            "n_points": self.n_points,
            "w_range_hz": [float(self.w[0] / (2 * np.pi)), float(self.w[-1] / (2 * np.pi))],
        }


def frequency_sweep(sys, w=None, *, frequency_rtol: float = FREQUENCY_RTOL, refine: bool = True) -> SweepResult:
    """(c) ``lambda_min(G(jw) + G^H(jw))`` over frequencies ``w`` (rad/s; default :func:`default_grid`).

    Positive real (on the grid) if no pole lies in Re s > 0 and every value
    is above ``-frequency_rtol ||G(jw)||``. Grid points on an imaginary-axis
    pole are dropped.
    """
    real = as_modal(sys)
    _square(real)
    axis, stable, rhp = _split(real)
    w = default_grid(real) if w is None else np.asarray(w, dtype=float)
    for b in axis:
        if abs(b.center) > _rigid_tol(b):
            w = w[np.abs(w - abs(b.center)) > 1e-9 * abs(b.center)]
    w = w[w > 0]
    w, vals, _, norms = _grid_values(real, w)
    rel = vals / (2 * np.maximum(norms, 1e-300))
    if refine:
        wb, vb = _refine_minima(real, w, vals)
    else:
        wb, vb = float(w[np.argmin(vals)]), float(np.min(vals))
    i = int(np.argmin(rel))
    tol_w = frequency_rtol * rounding_scale(real, w)
    ok = (not rhp) and bool(np.all(vals >= -tol_w)) and vb >= -frequency_rtol * float(rounding_scale(real, [wb])[0])
    return SweepResult(bool(ok), w, vals, norms, float(vb), float(wb / (2 * np.pi)), float(rel[i]), int(len(w)))


# ---------------------------------------------------------------------------
# Hamiltonian test
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# (b) KYP LMI
# ---------------------------------------------------------------------------


@dataclass
class KypResult:
    """Verdict and evidence of the KYP LMI test."""

    positive_real: bool | None  # None: not decided (skipped, or the solver's answer did not check)
    status: str  # "feasible", "infeasible", "skipped", "unverified"
    solver: str
    nu_max: float | None  # the largest nu found feasible (a verified lower bound of the passivity index)
    lmi_max_eig: float | None  # largest eigenvalue of the LMI matrix at the returned (P, nu)
    lmi_tolerance: float | None
    P_min_eig: float | None  # smallest eigenvalue of the returned P (> 0 for a minimal system)
    certificate: dict | None  # Farkas certificate of infeasibility at nu_test, verified
    parametrisation: str  # "commutant (lossless)" or "full" (+ the off-axis part)
    n_variables: int
    solve_time_s: float
    nu_test: float  # the verdict is "feasible at nu = nu_test" (0 for positive realness)
    note: str = ""
    P: np.ndarray | None = None

    def as_dict(self) -> dict:
        """The KYP LMI's result as a JSON-ready dict."""
        return {
            "positive_real": self.positive_real,
            "status": self.status,
            "solver": self.solver,
            "nu_max": self.nu_max,
            "lmi_max_eig": self.lmi_max_eig,
            "lmi_tolerance": self.lmi_tolerance,
            "P_min_eig": self.P_min_eig,
            "certificate": self.certificate,
            "parametrisation": self.parametrisation,
            "n_variables": self.n_variables,
            "solve_time_s": self.solve_time_s,
            "nu_test": self.nu_test,
            "note": self.note,
        }


def _solver_options(solver: str):
    """Tighter stopping tolerances for Clarabel.

    The largest nu often sits where the lossless part pins it (nu = 0 for a
    strictly proper positive-real G): on the central path nu trails the
    barrier parameter, and Clarabel's default absolute gap 1e-8 stops it
    at nu ~ -1e-6 (measured on the 83-state truth plant at mu = 0); at 1e-12
    it converges in two more iterations.
    """
    opts = SolverOptions()
    if solver == "clarabel":
        for key in ("tol_gap_abs", "tol_gap_rel"):
            opts.SetOption(ClarabelSolver.id(), key, 1e-12)
        opts.SetOption(ClarabelSolver.id(), "tol_feas", 1e-10)
    return opts


def _sym_basis(k: int):
    """Basis S_i of k x k symmetric matrices (E_aa; E_ab + E_ba)."""
    out = []
    for a in range(k):
        for b in range(a, k):
            S = np.zeros((k, k))
            S[a, b] = S[b, a] = 1.0
            out.append(S)
    return out


def _commutant_basis(blk: ModeBlock):
    """Basis of {S = S^T : A^T S + S A = 0} for a lossless block (null space of the Lyapunov map)."""
    k = blk.dim
    basis = _sym_basis(k)
    L = np.column_stack([(blk.A.T @ S + S @ blk.A).ravel() for S in basis])
    _, s, Vt = np.linalg.svd(L)  # L is (k^2, k(k+1)/2): len(s) = k(k+1)/2
    null = Vt[s <= 1e-8 * blk.scale]
    out = []
    for v in null:
        S = sum(c * Si for c, Si in zip(v, basis))
        if np.trace(S) < 0:
            S = -S
        out.append(S)
    return out


def _lmi_matrix(A, B, C, D, P, nu):
    m = B.shape[1]
    return np.block([[A.T @ P + P @ A, P @ B - C.T], [B.T @ P - C, -(D + D.T) + 2.0 * nu * np.eye(m)]])


def _farkas_certificate(real: ModalRealization, nu_test: float, w: float, u: np.ndarray) -> dict:
    """Check ``Z = Re(v v^H)``, ``v = [(jw - A)^-1 B u; u]`` against the LMI at nu_test (state space)."""
    ss = real.state_space()
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    n = A.shape[0]
    x = np.linalg.solve(1j * w * np.eye(n) - A, B @ u)
    v = np.concatenate([x, u])
    Z = np.real(np.outer(v, v.conj()))
    Z11, Z12 = Z[:n, :n], Z[:n, n:]
    adj = A @ Z11 + Z11 @ A.T + B @ Z12.T + Z12 @ B.T  # <Z, LMI(P)> = <adj, P> + <Z, L0>
    L0 = _lmi_matrix(A, B, C, D, np.zeros((n, n)), nu_test)
    inner0 = float(np.sum(Z * L0))
    scale = max(norm2(A) * norm2(Z11), norm2(B) * norm2(Z12), 1e-300)
    adj_rel = float(norm2(adj) / scale)
    # <Z, L0> = 2 nu |u|^2 - u^H (G + G^H) u; its rounding is ~ eps (||C|| ||x|| ||u|| + ||D|| |u|^2)
    nu_ = np.linalg.norm(u)
    inner_scale = (2 * norm2(C) * np.linalg.norm(x) * nu_
                   + (norm2(D + D.T) + 2 * abs(nu_test)) * nu_**2)
    valid = inner0 > 1e-8 * inner_scale and adj_rel <= 1e-8
    return {"frequency_hz": float(w / (2 * np.pi)), "inner_product": inner0,
            "inner_product_rel": float(inner0 / max(inner_scale, 1e-300)), "adjoint_rel": adj_rel, "valid": bool(valid)}


def kyp_test(sys, *, solver: str = "clarabel", nu_test: float = 0.0, lmi_rtol: float = LMI_RTOL,
             max_full_states: int = KYP_MAX_FULL_STATES, witness=None,
             hermitian_rtol: float = HERMITIAN_RTOL) -> KypResult:
    """(b) The KYP LMI (module docstring): maximise nu, then check the answer against the LMI.

    Structure, without loss of generality. Order the minimal realisation's
    states as (axis part, off-axis part) and take P block diagonal: the axis
    part's Hermitian part vanishes on the axis, so G - nu I is positive
    real iff the axis residues are Hermitian PSD and the off-axis part
    minus nu I is positive real, and then the block-diagonal P of the two
    parts' certificates is one. On the axis part every feasible P satisfies
    ``A^T P + P A = 0`` (``x^T P x`` cannot decrease along the lossless,
    recurrent trajectories without being constant), so P ranges over that
    commutant (one number per mode, a symmetric 3 x 3 for the rigid modes).
    A zero diagonal block of a negative-semidefinite matrix forces its
    off-diagonal blocks to zero, so the axis rows of the LMI are exactly the
    linear equalities ``P_ax B_ax = C_ax^T`` with ``P_ax >= 0``: imposed as
    such, they leave the SDP an interior (the lossless LMI itself has none,
    which stalls interior-point solvers short of nu = 0). What remains is
    the LMI of the off-axis part, with a full symmetric P (skipped above
    ``max_full_states`` states: the solvers of the wheel scale like n^6
    here), and ``-(D + D^T) + 2 nu I <= 0`` when G is lossless.

    Parameters
    ----------
    sys : StateSpace or ModalRealization
    solver : {"clarabel", "scs", "csdp"}
    nu_test : float
        The verdict is feasibility at nu = nu_test: 0 asks "is G positive real".
    lmi_rtol : float
        A returned (P, nu) passes if the assembled LMI's largest eigenvalue
        is at most ``lmi_rtol`` times the largest norm of its terms; it is
        feasible at ``nu_test`` if also ``nu >= nu_test - lmi_rtol g`` with
        ``g`` the gain scale of G.
    witness : (w, u), optional
        Frequency (rad/s) and vector (None: the eigenvector of the smallest
        eigenvalue of G + G^H there) for the Farkas certificate; default the
        minimiser of the sweep (c).
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver = {solver!r} is not a valid choice; valid: {', '.join(SOLVERS)}")
    real = as_modal(sys)
    _square(real)
    axis, stable, rhp = _split(real)
    m = real.D.shape[0]
    t0 = time.perf_counter()
    param = ("commutant equalities (axis part)" if axis else "") + (" + full P (off-axis part)" if stable else "")
    param = param.strip(" +") or "none (static)"
    if rhp:
        return KypResult(False, "infeasible", solver, None, None, None, None, None, param, 0, 0.0, nu_test,
                         note="a pole in Re s > 0: no P >= 0 has A^T P + P A <= 0 on its mode")
    n_off = sum(b.dim for b in stable)
    if n_off > max_full_states:
        return KypResult(None, "skipped", solver, None, None, None, None, None, param, 0, 0.0, nu_test,
                         note=f"off-axis part has {n_off} states > max_full_states = {max_full_states}: a full-P SDP of "
                              f"{n_off * (n_off + 1) // 2} variables is beyond the wheel's solvers in reasonable time")
    ordered = _sub(real, list(axis) + list(stable))
    ss = ordered.state_space()
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    n = A.shape[0]
    n_ax = n - n_off
    g = gain_scale(real)
    prog = MathematicalProgram()
    nu = prog.NewContinuousVariables(1, "nu")
    # --- axis part: P_ax = sum x_i S_i over each block's commutant
    ax_basis = []  # (offset, dim, [S_i])
    off = 0
    for b in axis:
        ax_basis.append((off, b.dim, _commutant_basis(b)))
        off += b.dim
    n_x = sum(len(Sb) for _, _, Sb in ax_basis)
    x = prog.NewContinuousVariables(n_x, "p_axis") if n_x else np.zeros(0, dtype=object)
    if n_ax:
        # P_ax B_ax = C_ax^T, block by block. The equations carry the rounding of
        # the residues (~1e-10 of the largest): for a block whose residue is Hermitian
        # to hermitian_rtol of the largest residue (the residue test's criterion) the
        # least-squares residual is projected out (exactly inconsistent equalities
        # would stall the solver); the check of the assembled P against the full LMI
        # below sees the true C.
        rscale = max([norm2(b.residue()) for b in real.blocks] + [1e-300])
        k = 0
        for (o, d, Sb), blk in zip(ax_basis, axis):
            Bk, Ck = B[o:o + d], C[:, o:o + d]
            if not Sb:  # P_ax = 0 on this block: feasible only if C_k = 0
                if np.any(Ck):
                    return KypResult(False, "infeasible", solver, None, None, None, None, None, param, 0,
                                     time.perf_counter() - t0, nu_test,
                                     note="an axis block admits only P = 0, but its output map is not zero")
                continue
            Aeq = np.column_stack([(Si @ Bk).ravel() for Si in Sb])
            rhs = Ck.T.ravel()
            x_ls = np.linalg.lstsq(Aeq, rhs, rcond=None)[0]
            Rk = blk.residue()
            if norm2(Rk - Rk.conj().T) <= hermitian_rtol * rscale:
                rhs = Aeq @ x_ls
            prog.AddLinearEqualityConstraint(Aeq, rhs, x[k:k + len(Sb)])
            prog.AddLinearMatrixInequalityConstraint([np.zeros((d, d))] + Sb, x[k:k + len(Sb)])
            k += len(Sb)
    # --- off-axis part: full P, LMI of size n_off + m
    Ao, Bo, Co = A[n_ax:, n_ax:], B[n_ax:], C[:, n_ax:]
    y = prog.NewContinuousVariables(n_off * (n_off + 1) // 2, "p_off") if n_off else np.zeros(0, dtype=object)
    off_basis = _sym_basis(n_off)
    L0 = -_lmi_matrix(Ao, Bo, Co, D, np.zeros((n_off, n_off)), 0.0)
    Ls = [-(_lmi_matrix(Ao, Bo, Co, D, S, 0.0) + L0) for S in off_basis]
    Lnu = np.zeros((n_off + m, n_off + m))
    Lnu[n_off:, n_off:] = -2.0 * np.eye(m)
    prog.AddLinearMatrixInequalityConstraint([L0] + Ls + [Lnu], np.concatenate([y, nu]))
    prog.AddLinearCost(-nu[0])
    result = SOLVERS[solver]().Solve(prog, None, _solver_options(solver))
    t_solve = time.perf_counter() - t0
    status = result.get_solution_result().name
    n_var = n_x + len(y) + 1
    if not result.is_success():
        cert = _certify(real, nu_test, witness)
        if cert is not None and cert["valid"]:
            return KypResult(False, "infeasible", solver, None, None, None, None, cert, param, n_var, t_solve,
                             nu_test, note=f"solver status {status}; infeasibility certified")
        return KypResult(None, "unverified", solver, None, None, None, None, cert, param, n_var, t_solve, nu_test,
                         note=f"solver status {status} and no valid infeasibility certificate")
    xs = result.GetSolution(x) if n_x else np.zeros(0)
    ys = result.GetSolution(y) if n_off else np.zeros(0)
    nus = float(result.GetSolution(nu)[0])
    P = np.zeros((n, n))
    k = 0
    for o, d, Sb in ax_basis:
        for Si in Sb:
            P[o:o + d, o:o + d] += xs[k] * Si
            k += 1
    for c, Si in zip(ys, off_basis):
        P[n_ax:, n_ax:] += c * Si
    # check against the full LMI (not the reduced one that was solved)
    M = _lmi_matrix(A, B, C, D, P, nus)
    lmax = float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1])
    terms = max(2 * norm2(A.T @ P), norm2(P @ B) + norm2(C),
                norm2(D + D.T), 2 * abs(nus), 1e-300)
    tol = lmi_rtol * terms
    pmin = float(np.linalg.eigvalsh(P)[0]) if n else 0.0
    ptol = lmi_rtol * max(norm2(P), 1e-300)
    if not (lmax <= tol and pmin >= -ptol):
        return KypResult(None, "unverified", solver, nus, lmax, tol, pmin, None, param, n_var, t_solve, nu_test,
                         note=f"solver status {status}: the returned P does not satisfy the LMI", P=P)
    feasible_at_test = nus >= nu_test - lmi_rtol * g
    cert = None if feasible_at_test else _certify(real, nu_test, witness)
    if not feasible_at_test and not (cert and cert["valid"]):
        return KypResult(None, "unverified", solver, nus, lmax, tol, pmin, cert, param, n_var, t_solve, nu_test,
                         note=f"solver status {status}: nu_max < nu_test but no valid certificate at nu_test", P=P)
    return KypResult(bool(feasible_at_test), "feasible", solver, nus, lmax, tol, pmin, cert, param, n_var, t_solve,
                     nu_test, note=f"solver status {status}", P=P)


def _certify(real: ModalRealization, nu_test: float, witness):
    if witness is None:
        sw = frequency_sweep(real)
        w = 2 * np.pi * sw.min_frequency_hz
    else:
        w = float(witness[0])
    _, vec, _ = _hermitian_min(real, [w], nu_test)
    u = vec[0] if witness is None or len(witness) < 2 or witness[1] is None else np.asarray(witness[1], dtype=complex)
    return _farkas_certificate(real, nu_test, w, u)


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
