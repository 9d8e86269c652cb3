"""What the positive-real tests share: the modal form, G split at the imaginary axis, its Hermitian part there.

Every test of :mod:`drake_flexloop.analysis.positive_real` starts from a
minimal block-diagonal realisation with the lossless poles put exactly on
the imaginary axis (:func:`as_modal`), splits its blocks into those on the
axis, the stable ones and any in Re s > 0, and measures ``lambda_min(G(jw) +
G^H(jw))`` on a frequency grid (:func:`default_grid`) refined around its
minima, against the sizes of G that set the tolerances (:func:`gain_scale`,
:func:`rounding_scale`).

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

import numpy as np
import scipy.optimize

from drake_flexloop.analysis.lti import ModalRealization, ModeBlock, StateSpace, minimal_realization, norm2

__all__ = [
    "HERMITIAN_RTOL",
    "FREQUENCY_RTOL",
    "AXIS_RTOL",
    "as_modal",
    "gain_scale",
    "rounding_scale",
    "default_grid",
]

HERMITIAN_RTOL = 1e-8
FREQUENCY_RTOL = 1e-8
#: Relative real part below which a pole is on the imaginary axis.
AXIS_RTOL = 1e-6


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
