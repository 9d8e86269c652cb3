"""Convergence of the closed-loop frequencies with the shape functions per link (issue #6).

The eigenproblem (22) of the paper (Damaren, IJRR 19(3), 2000) is a
Rayleigh-Ritz discretisation of the continuous loop: each link's deflection
is restricted to the span of N shape functions (:mod:`drake_flexloop.model.bases`).
Every Ritz frequency is an upper bound of the continuous one and falls as the
span grows, at a rate set by how well the span holds the link's loaded
deflection. The paper's clamped-free modes converge like 1/N (docs/model.md section 8:
every link tip carries the stator and the next joint's force and moment,
while each clamped-free mode has zero tip curvature and shear).

:func:`convergence_study` computes, for each registered basis, the first
eight frequencies at the reference pose for 1..40 functions per link, and the
converged values two independent ways:

* *Richardson extrapolation* of the clamped-free sequence: the observed
  order p from three counts N, 2N, 4N, then f_inf = f_4N - (f_2N - f_4N) /
  (2^p - 1) (:func:`richardson_extrapolate`), and a fit with the orders 1
  and 2 imposed (f = f_inf + a / N + b / N^2);
* the *best basis at a high count* (default ``legendre`` at 16 per link),
  which the study uses as the reference for the errors, because its own
  convergence (to ~1e-9) is far tighter than the extrapolation's.

A basis whose link Gram matrix int rho phi phi^T becomes too ill-conditioned
(``ILL_CONDITIONED``), or whose eigenproblem fails, is reported as such at
that count and not computed beyond it, rather than crashing the study.

Library functions return data; :func:`format_report` turns a study into
markdown, :func:`drake_flexloop.plots.convergence_figures.basis_convergence_figure`
draws it, and ``drake-flexloop bases`` (or
``benchmarks/bench_basis_convergence.py``) writes both to ``docs/``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_HZ
from drake_flexloop.model import bases as beam
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig import ILL_CONDITIONED, build_rig
from drake_flexloop.model.rig_loading import load_rig

__all__ = [
    "ACCEPTANCE_TOLERANCE",
    "BasisSequence",
    "ConvergenceStudy",
    "ILL_CONDITIONED",
    "RichardsonEstimate",
    "TABLE3_HZ",
    "convergence_study",
    "format_report",
    "richardson_extrapolate",
]

# ILL_CONDITIONED (model.rig): the largest admissible 2-norm condition number
# of a link's Gram matrix int rho phi phi^T. Rounding then perturbs the mass
# data by up to eps * cond ~ 2e-4 relative, ten times below the 0.25 % being
# judged; the monomial basis passes it at N = 7 (cond 4e11) and loses positive
# definiteness of the reduced mass matrix at N = 8 (cond 1.4e13).

#: The accuracy asked of a simulation basis (issue #6), relative.
ACCEPTANCE_TOLERANCE = 2.5e-3

#: Table 3 of the paper, numerical column (10 clamped-free modes per link), Hz.
TABLE3_HZ = np.array(PAPER_TABLE3_HZ)

#: Display order of the bases in tables and figures: the paper's first.
_ORDER = ("clamped_free", "loaded", "clamped_free_static", "craig_bampton", "polynomial", "legendre")


def _ordered(names: Iterable[str]) -> list[str]:
    names = list(names)
    known = [b for b in _ORDER if b in names]
    return known + sorted(b for b in names if b not in known)


@dataclass(frozen=True, eq=False)
class BasisSequence:
    """The first ``n_modes`` closed-loop frequencies of one basis against N.

    Attributes
    ----------
    basis : str
        Registry name (:func:`drake_flexloop.model.bases.available_bases`).
    counts : numpy.ndarray
        N, shape functions per link, shape (k,).
    frequencies_hz : numpy.ndarray
        Shape (k, n_modes), Hz; NaN where not computed, or where the model
        has fewer modes (4 N elastic modes in all).
    gram_condition : numpy.ndarray
        Shape (k,): the largest 2-norm condition number of the four links'
        Gram matrices int rho phi phi^T; NaN where not computed.
    status : tuple of str
        Per count: ``"ok"``, ``"ill-conditioned"`` (cond above the limit;
        frequencies not reported), ``"failed: <reason>"`` (the eigenproblem
        could not be solved) or ``"skipped"`` (after either of those).
    """

    basis: str
    counts: np.ndarray
    frequencies_hz: np.ndarray
    gram_condition: np.ndarray
    status: tuple[str, ...]

    def last_meaningful_count(self) -> int | None:
        """The largest N with status ``"ok"`` (None if there is none)."""
        ok = [int(n) for n, s in zip(self.counts, self.status, strict=True) if s == "ok"]
        return max(ok) if ok else None

    def first_failure(self) -> tuple[int, str] | None:
        """(N, status) of the first count that is not ``"ok"``, or None."""
        for n, s in zip(self.counts, self.status, strict=True):
            if s != "ok":
                return int(n), s
        return None


@dataclass(frozen=True)
class RichardsonEstimate:
    """Extrapolation of the clamped-free sequence from three counts N, r N, r^2 N.

    Attributes
    ----------
    counts : tuple of int
        The three counts (N_a, N_b, N_c), in geometric ratio r.
    order : numpy.ndarray
        Observed order p = log((f_a - f_b) / (f_b - f_c)) / log r per mode.
    extrapolated_hz : numpy.ndarray
        f_c - (f_b - f_c) / (r^p - 1), Hz.
    fixed_order_hz : numpy.ndarray
        f_inf of f = f_inf + a / N + b / N^2 through the three points (the
        orders 1 and 2 imposed instead of observed), Hz.
    """

    counts: tuple[int, int, int]
    order: np.ndarray
    extrapolated_hz: np.ndarray
    fixed_order_hz: np.ndarray


def richardson_extrapolate(f_a, f_b, f_c, ratio: float = 2.0):
    """Observed order and Richardson extrapolation from three counts in ratio ``ratio``.

    With e(N) ~ C N^-p, f_a, f_b, f_c at N, r N, r^2 N give
    p = log((f_a - f_b) / (f_b - f_c)) / log r and
    f_inf = f_c - (f_b - f_c) / (r^p - 1).

    Parameters
    ----------
    f_a, f_b, f_c : array_like
        The sequence at the three counts (same shape).
    ratio : float
        r > 1.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        p and f_inf, elementwise; NaN where the differences do not have
        one sign (no monotone power law to extrapolate).
    """
    f_a, f_b, f_c = (np.asarray(f, dtype=float) for f in (f_a, f_b, f_c))
    if not ratio > 1.0:
        raise ValueError(f"ratio must be > 1, got {ratio}")
    d1, d2 = f_a - f_b, f_b - f_c
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(d1 * d2 > 0, np.log(d1 / d2) / math.log(ratio), np.nan)
        f_inf = f_c - d2 / (ratio**p - 1.0)
    return p, f_inf


def _fixed_order_extrapolation(counts: Sequence[int], values: Sequence[np.ndarray]) -> np.ndarray:
    """f_inf of f = f_inf + a / N + b / N^2 through three (N, f) points."""
    n = np.asarray(counts, dtype=float)
    A = np.stack([np.ones(3), 1.0 / n, 1.0 / n**2], axis=1)
    return np.linalg.solve(A, np.stack(values))[0]


@dataclass(frozen=True, eq=False)
class ConvergenceStudy:
    """Closed-loop frequencies against shape functions per link, for several bases.

    Build it with :func:`convergence_study`. Frequencies in Hz, errors relative.

    Attributes
    ----------
    rho : numpy.ndarray
        Payload pose [x, y, phi], m, m, rad.
    n_modes : int
        Number of closed-loop modes followed.
    sequences : dict of str to BasisSequence
        One per basis.
    reference_basis, reference_count : str, int
        The basis and count that give ``reference_hz``.
    reference_hz : numpy.ndarray
        The converged frequencies the errors are measured against, (n_modes,).
    richardson : tuple of RichardsonEstimate
        Extrapolations of the clamped-free sequence (independent of the
        reference basis).
    clamped_free_hz : dict of int to numpy.ndarray
        The clamped-free frequencies at the Richardson counts.
    """

    rho: np.ndarray
    n_modes: int
    sequences: dict
    reference_basis: str
    reference_count: int
    reference_hz: np.ndarray
    richardson: tuple
    clamped_free_hz: dict

    @property
    def bases(self) -> list[str]:
        """Basis names in display order."""
        return _ordered(self.sequences)

    def relative_errors(self, basis: str) -> np.ndarray:
        """f / f_ref - 1 for ``basis``, shape (k, n_modes); NaN where not available."""
        return self.sequences[basis].frequencies_hz / self.reference_hz - 1.0

    def max_error(self, basis: str, n_modes: int) -> np.ndarray:
        """max |f / f_ref - 1| over the first ``n_modes`` modes, per count; NaN if any is missing."""
        err = np.abs(self.relative_errors(basis)[:, :n_modes])
        out = np.full(err.shape[0], np.nan)
        complete = ~np.any(np.isnan(err), axis=1)
        out[complete] = err[complete].max(axis=1)
        return out

    def error_at(self, basis: str, count: int, n_modes: int) -> float:
        """max |relative error| over the first ``n_modes`` modes at N = ``count`` (NaN if absent)."""
        seq = self.sequences[basis]
        idx = np.flatnonzero(seq.counts == count)
        return float(self.max_error(basis, n_modes)[idx[0]]) if idx.size else math.nan

    def first_count_within(self, basis: str, tolerance: float, n_modes: int) -> int | None:
        """Smallest N at which the first ``n_modes`` are all within ``tolerance`` (None if never)."""
        err = self.max_error(basis, n_modes)
        hit = np.flatnonzero(err <= tolerance)
        return int(self.sequences[basis].counts[hit[0]]) if hit.size else None

    def best_basis(self, count: int, n_modes: int) -> str:
        """The basis with the smallest max error over the first ``n_modes`` at N = ``count``."""
        scores = {b: self.error_at(b, count, n_modes) for b in self.bases}
        scores = {b: e for b, e in scores.items() if not math.isnan(e)}
        return min(scores, key=scores.get)


def _solve_sequence(
    params: RigParams,
    basis: str,
    counts: Sequence[int],
    n_modes: int,
    rho: np.ndarray,
    cond_limit: float,
    progress: Callable[[str], None] | None,
) -> BasisSequence:
    """Frequencies of one basis for each count, stopping at the first ill-conditioned or failed one."""
    k = len(counts)
    freqs = np.full((k, n_modes), np.nan)
    cond = np.full(k, np.nan)
    status: list[str] = []
    stopped = False
    for i, N in enumerate(counts):
        if stopped:
            status.append("skipped")
            continue
        rig = build_rig(params, modes_per_link=int(N), basis=basis, check_conditioning=False)
        # cond(rho W) = cond(W): the unit-density Gram matrix suffices.
        cond[i] = max(b.modal_integrals(1.0, 1.0).condition_number for b in rig.bases)
        if not cond[i] <= cond_limit:
            status.append("ill-conditioned")
            stopped = True
        else:
            try:
                f = modal_analysis(rig, rho).frequencies_hz
            except (np.linalg.LinAlgError, RuntimeError) as err:
                status.append(f"failed: {type(err).__name__}: {str(err).splitlines()[0]}")
                stopped = True
            else:
                m = min(n_modes, f.size)
                freqs[i, :m] = f[:m]
                status.append("ok")
        if progress is not None:
            progress(f"{basis} N={N}: {status[-1]} (cond {cond[i]:.1e})")
    return BasisSequence(
        basis=basis,
        counts=np.asarray(counts, dtype=int),
        frequencies_hz=freqs,
        gram_condition=cond,
        status=tuple(status),
    )


def convergence_study(
    params: RigParams | None = None,
    *,
    bases: Iterable[str] | None = None,
    counts: Iterable[int] = range(1, 41),
    n_modes: int = 8,
    rho=None,
    reference: tuple[str, int] = ("legendre", 16),
    richardson_counts: Sequence[tuple[int, int, int]] = ((10, 20, 40), (40, 80, 160)),
    cond_limit: float = ILL_CONDITIONED,
    progress: Callable[[str], None] | None = None,
) -> ConvergenceStudy:
    """Closed-loop frequencies at a pose for each basis and count, and their converged values.

    Parameters
    ----------
    params : RigParams, optional
        Default ``models/testbed.yaml``.
    bases : iterable of str, optional
        Basis names; default every registered basis.
    counts : iterable of int
        Shape functions per link, N >= 1 (default 1..40).
    n_modes : int
        Number of closed-loop modes followed (default 8).
    rho : array_like (3,), optional
        Payload pose [x, y, phi] in m, m, rad; default the reference pose of
        Table 3.
    reference : (str, int)
        Basis and count whose frequencies are the reference for the errors.
    richardson_counts : sequence of (int, int, int)
        Triples N, r N, r^2 N of clamped-free counts to extrapolate from.
    cond_limit : float
        Gram condition number above which a count is reported
        ``"ill-conditioned"`` and the basis is not computed further.
    progress : callable, optional
        Called with a one-line message after each solve.

    Returns
    -------
    ConvergenceStudy
    """
    params = load_rig() if params is None else params
    rho = np.asarray(params.reference_pose if rho is None else rho, dtype=float)
    names = _ordered(beam.available_bases() if bases is None else bases)
    for name in names:
        if name not in beam.available_bases():
            beam.make_basis(name, 1.0, 1)  # raises the ValueError that lists the valid names
    counts = sorted({int(n) for n in counts})
    if not counts or counts[0] < 1:
        raise ValueError(f"counts must be integers >= 1, got {counts}")
    sequences = {
        name: _solve_sequence(params, name, counts, n_modes, rho, cond_limit, progress) for name in names
    }

    ref_basis, ref_count = reference
    ref_f = modal_analysis(build_rig(params, modes_per_link=ref_count, basis=ref_basis), rho).frequencies_hz
    if ref_f.size < n_modes:
        raise ValueError(f"reference {reference} has only {ref_f.size} modes, fewer than n_modes = {n_modes}")
    if progress is not None:
        progress(f"reference {ref_basis} N={ref_count}: {np.round(ref_f[:n_modes], 4).tolist()} Hz")

    cf: dict[int, np.ndarray] = {}
    estimates = []
    for triple in richardson_counts:
        a, b, c = (int(n) for n in triple)
        if b * b != a * c or not a < b < c:
            raise ValueError(f"Richardson counts must be N, r N, r^2 N with r > 1, got {triple}")
        seq_cf = sequences.get("clamped_free")
        for N in (a, b, c):
            if N not in cf and seq_cf is not None and N in seq_cf.counts:
                i = int(np.flatnonzero(seq_cf.counts == N)[0])
                if seq_cf.status[i] == "ok":
                    cf[N] = seq_cf.frequencies_hz[i]
            if N not in cf:
                cf[N] = modal_analysis(build_rig(params, modes_per_link=N, basis="clamped_free"), rho).frequencies_hz[
                    :n_modes
                ]
                if progress is not None:
                    progress(f"clamped_free N={N} for Richardson extrapolation")
        p, f_inf = richardson_extrapolate(cf[a], cf[b], cf[c], ratio=b / a)
        estimates.append(
            RichardsonEstimate(
                counts=(a, b, c),
                order=p,
                extrapolated_hz=f_inf,
                fixed_order_hz=_fixed_order_extrapolation((a, b, c), (cf[a], cf[b], cf[c])),
            )
        )
    return ConvergenceStudy(
        rho=rho,
        n_modes=n_modes,
        sequences=sequences,
        reference_basis=ref_basis,
        reference_count=int(ref_count),
        reference_hz=np.asarray(ref_f[:n_modes], dtype=float),
        richardson=tuple(estimates),
        clamped_free_hz=cf,
    )


# -- presentation (no file I/O here) ------------------------------------------


#: Relative differences below this are rounding (the fast bases agree with
#: each other to about 1e-8 at high counts); tables print them as such.
ROUNDING_LEVEL = 5e-8


def _pct(x: float, digits: int = 3) -> str:
    """A relative error as a percentage with ``digits`` significant figures."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if abs(x) < ROUNDING_LEVEL:
        return f"<{100 * ROUNDING_LEVEL:.0e}"
    return f"{100.0 * x:.{digits}g}"


def format_report(
    study: ConvergenceStudy,
    *,
    table_counts: Sequence[int] = (1, 2, 4, 8),
    figure: str | None = "basis_convergence.png",
    command: str = "python benchmarks/bench_basis_convergence.py",
) -> str:
    """The markdown of ``docs/basis_convergence.md``: tables, findings and the recommendation."""
    tol = ACCEPTANCE_TOLERANCE
    ref = study.reference_hz
    nm = study.n_modes
    bases = study.bases
    lines: list[str] = []
    add = lines.append
    add("# Basis convergence: closed-loop frequencies against shape functions per link")
    add("")
    add(f"Generated by `{command}` (issue #6); do not edit by hand. Rig: `models/testbed.yaml`, "
        f"payload pose rho = {np.round(study.rho, 4).tolist()} (Table 3), joints free, "
        "eigenproblem (22). Errors are f / f_ref - 1 against the converged values below; every basis is a "
        "Rayleigh-Ritz discretisation, so its errors are positive up to rounding (~1e-8).")
    add("")
    add("## Bases (`flexibility.basis`, `--basis`)")
    add("")
    add("| basis | functions psi_1..psi_N on each link (u = x / l) |")
    add("|---|---|")
    descriptions = {
        "clamped_free": "exact clamped-free modes (the paper's; default)",
        "loaded": "exact modes of the link clamped at the root carrying its stator (m, c, J about the tip) "
                  "as a tip body",
        "clamped_free_static": "N = 1: tip-moment shape u^2; N = 2: + tip-force shape u^2 (3 - u) / 2; "
                               "N > 2: + clamped-free modes 1..N-2; stiffness Gram-Schmidt in that order",
        "craig_bampton": "as clamped_free_static with clamped-clamped (fixed-interface) modes 1..N-2 "
                         "instead of clamped-free ones",
        "polynomial": "monomials u^2 .. u^(N+1) (the paper's open-chain choice), closed-form integrals",
        "legendre": "the span of polynomial, as u^2 P_k(2u - 1) (Legendre), stiffness Gram-Schmidt: "
                    "well conditioned for any N",
    }
    for b in bases:
        add(f"| `{b}` | {descriptions.get(b, '')} |")
    add("")
    add("For N = 2, `clamped_free_static`, `craig_bampton`, `polynomial` and `legendre` span the same "
        "space, x^2 and x^3, so they give identical frequencies: the static tip-moment and tip-force "
        "deflections, and the space in which the paper fits the strain-gauge readings (Section 6).")
    add("")

    # -- converged values ---------------------------------------------------
    add("## Converged values")
    add("")
    head = ["mode", f"converged (Hz): `{study.reference_basis}`, N = {study.reference_count}"]
    for est in study.richardson:
        a, b, c = est.counts
        head.append(f"Richardson {a}/{b}/{c} (Hz)")
        head.append("observed order p")
        head.append(f"1/N + 1/N^2 fit {a}/{b}/{c} (Hz)")
    head.append("Table 3 (paper, Hz)")
    add("| " + " | ".join(head) + " |")
    add("|" + "---|" * len(head))
    for k in range(nm):
        row = [str(k + 1), f"{ref[k]:.5f}"]
        for est in study.richardson:
            row += [f"{est.extrapolated_hz[k]:.5f}", f"{est.order[k]:.3f}", f"{est.fixed_order_hz[k]:.5f}"]
        row.append(f"{TABLE3_HZ[k]:.1f}" if k < TABLE3_HZ.size else "")
        add("| " + " | ".join(row) + " |")
    add("")
    add("How they were obtained and confirmed:")
    add("")
    for est in study.richardson:
        a, b, c = est.counts
        dev = np.abs(est.extrapolated_hz / ref - 1.0)
        dev2 = np.abs(est.fixed_order_hz / ref - 1.0)
        add(f"* Richardson extrapolation of the `clamped_free` sequence at N = {a}, {b}, {c} (observed order "
            f"p per mode, then f_inf = f_{c} - (f_{b} - f_{c}) / (2^p - 1)) agrees with the converged values "
            f"within {_pct(dev.max())} % (worst mode {int(np.argmax(dev)) + 1}); with the orders 1 and 2 "
            f"imposed (f = f_inf + a / N + b / N^2) within {_pct(dev2.max())} %.")
    ref_seq = study.sequences.get(study.reference_basis)
    confirmations = []
    for b in bases:
        seq = study.sequences[b]
        n_last = seq.last_meaningful_count()
        if n_last is None or n_last < 8 or b == "clamped_free":
            continue
        err = study.error_at(b, n_last, nm)
        confirmations.append(f"`{b}` at N = {n_last}: {err:.1e}")
    if confirmations:
        add(f"* The other fast bases at their highest count agree with them to (max over the first {nm} "
            "modes, relative) " + "; ".join(confirmations) + ".")
    if ref_seq is not None and np.any(ref_seq.counts >= 8):
        add(f"* `{study.reference_basis}` itself settles: beyond N = 8 its frequencies change by less than "
            f"{np.nanmax(np.abs(study.relative_errors(study.reference_basis)[ref_seq.counts >= 8])):.0e} "
            "(rounding).")
    if study.richardson:
        last = study.richardson[-1]
        worst = np.argsort(-np.abs(last.extrapolated_hz / ref - 1.0))[:2]
        m1, m2 = sorted(int(k) for k in worst)
        add(f"* The Richardson estimates deviate most for modes {m1 + 1} and {m2 + 1} ({ref[m1]:.1f} and "
            f"{ref[m2]:.1f} Hz), whose observed orders ({last.order[m1]:.2f}, {last.order[m2]:.2f} at "
            f"{'/'.join(map(str, last.counts))}) are still far from the asymptotic 1: the clamped-free "
            "sequence is not yet in its asymptotic range there. Because the Ritz values of the fast bases are "
            "upper bounds that agree among independent bases to ~1e-8, they, not the extrapolation, are the "
            "reference; the extrapolation confirms them independently of every new basis.")
    cf10 = study.sequences.get("clamped_free")
    if cf10 is not None and 10 in cf10.counts:
        f10 = cf10.frequencies_hz[np.flatnonzero(cf10.counts == 10)[0], :6]
        add(f"* Table 3 for comparison: at 10 clamped-free modes per link this model gives "
            f"{np.round(f10, 2).tolist()} Hz (within {_pct(np.abs(f10 / TABLE3_HZ - 1).max(), 2)} % of the "
            f"paper's table); the converged values lie {_pct(np.min(1 - ref[:6] / f10), 2)} to "
            f"{_pct(np.max(1 - ref[:6] / f10), 2)} % below them.")
    add("")

    # -- the table at N = 1, 2, 4, 8 ------------------------------------------
    add(f"## Relative error (%) at N = {', '.join(map(str, table_counts))} shape functions per link")
    add("")
    add("'-': the mode does not exist (4 N elastic modes in all) or the count was not computed; "
        f"'<{100 * ROUNDING_LEVEL:.0e}': below rounding. cond(Gram): the largest 2-norm condition number of "
        f"the four links' int rho phi phi^T; above {ILL_CONDITIONED:.0e} the count is not used.")
    add("")
    head = ["basis", "N"] + [f"mode {k + 1}" for k in range(nm)] + ["max 1-6", f"max 1-{nm}", "cond(Gram)"]
    add("| " + " | ".join(head) + " |")
    add("|" + "---|" * len(head))
    for b in bases:
        seq = study.sequences[b]
        err = study.relative_errors(b)
        for N in table_counts:
            idx = np.flatnonzero(seq.counts == N)
            if not idx.size:
                continue
            i = idx[0]
            cells = [f"`{b}`", str(N)] + [_pct(e) for e in err[i]]
            cells += [_pct(study.error_at(b, N, 6)), _pct(study.error_at(b, N, nm))]
            if seq.status[i] == "skipped":
                cells.append("not computed")
            else:
                note = "" if seq.status[i] == "ok" else f" ({seq.status[i]})"
                cells.append(f"{seq.gram_condition[i]:.1e}{note}")
            add("| " + " | ".join(cells) + " |")
    add("")
    add(f"Smallest N that puts the first six, and the first {nm}, within {_pct(tol, 2)} %:")
    add("")
    add(f"| basis | first six | first {nm} | last N computed (why it stops) |")
    add("|---|---|---|---|")
    for b in bases:
        seq = study.sequences[b]
        n6 = study.first_count_within(b, tol, 6)
        n8 = study.first_count_within(b, tol, nm)
        fail = seq.first_failure()
        last = seq.last_meaningful_count()
        why = f"{last}" if fail is None else f"{last} ({fail[1]} at N = {fail[0]})"
        add(f"| `{b}` | {n6 if n6 is not None else 'not within N <= ' + str(seq.counts.max())} | "
            f"{n8 if n8 is not None else 'not within N <= ' + str(seq.counts.max())} | {why} |")
    add("")
    if figure:
        add(f"![max relative error over the first six and the first {nm} closed-loop modes against shape "
            f"functions per link]({figure})")
        add("")

    # -- findings and the recommendation ----------------------------------------
    add("## Findings")
    add("")
    best2 = study.best_basis(2, 6)
    best4 = study.best_basis(4, nm)
    e2 = study.error_at(best2, 2, 6)
    e4 = study.error_at(best4, 4, nm)
    same2 = [b for b in bases if abs(study.error_at(b, 2, 6) - e2) <= 1e-9]
    same4 = [b for b in bases if abs(study.error_at(b, 4, nm) - e4) <= 1e-9]
    add(f"* **Acceptance.** With 2 functions per link the best bases ({', '.join(f'`{b}`' for b in same2)}"
        f"{': one space' if len(same2) > 1 else ''}) give each of the first six frequencies within {_pct(e2)} % "
        f"({'meets' if e2 <= tol else 'misses'} the {_pct(tol, 2)} % asked). With 4, "
        f"{' and '.join(f'`{b}`' for b in same4)} give the first {nm} within {_pct(e4)} % "
        f"({'meets' if e4 <= tol else 'misses'} it). At N = 4 the first {nm} are within {_pct(tol, 2)} % for "
        + ", ".join(f"`{b}`" for b in bases if study.error_at(b, 4, nm) <= tol) + ".")
    for b in bases:
        if b in same2:
            continue
        n6 = study.first_count_within(b, tol, 6)
        reach = f"at N = {n6}" if n6 is not None else f"at no N <= {study.sequences[b].counts.max()}"
        add(f"* `{b}` at N = 2: first six within {_pct(study.error_at(b, 2, 6))} %; they reach "
            f"{_pct(tol, 2)} % {reach}.")
    poly = study.sequences.get("polynomial")
    if poly is not None:
        fail = poly.first_failure()
        last = poly.last_meaningful_count()
        leg = "legendre" in study.sequences
        text = (f"* **Polynomials.** The paper reports that polynomials converged poorly for the closed loop. "
                f"Here their space converges fastest of all (it spans x^2, x^3 at N = 2 and approximates the "
                f"smooth loaded deflection spectrally). What fails is the monomial form: the Gram matrix is "
                f"Hilbert-like, its condition number grows like e^(3.5 N)")
        if last is not None:
            text += f" ({poly.gram_condition[poly.counts == last][0]:.1e} at N = {last})"
        if fail is not None:
            text += f", and at N = {fail[0]} the study stops ({fail[1]})"
        text += "."
        if leg:
            text += (" `legendre`, the same space in a Legendre form, gives the same frequencies where the "
                     "monomials work and keeps converging beyond.")
        add(text)
    if "loaded" in study.sequences:
        err2 = study.relative_errors("loaded")[study.sequences["loaded"].counts == 2]
        if err2.size:
            err2 = err2[0]
            add("* **Loaded-cantilever modes** hold the stator's inertia exactly but not the next joint's "
                "force and moment, which the static shapes carry: at N = 2 modes 5-"
                f"{nm} are off by {_pct(np.nanmin(err2[4:nm]), 2)} to {_pct(np.nanmax(err2[4:nm]), 2)} %; from "
                f"N = 3 on they converge fast (first {nm} within {_pct(study.error_at('loaded', 4, nm), 2)} % "
                "at N = 4).")
    if "clamped_free" in study.sequences:
        n_max = int(study.sequences["clamped_free"].counts.max())
        add(f"* **Clamped-free modes** converge like 1/N (observed orders near 1): at N = {n_max} the first six "
            f"are still up to {_pct(study.error_at('clamped_free', n_max, 6), 2)} % high.")
    add("")
    add("## Recommendation")
    add("")
    rec = "legendre" if "legendre" in study.sequences else best2
    seq = study.sequences[rec]
    n_max = int(seq.counts.max())
    cond_max = seq.gram_condition[seq.counts == n_max][0]
    add(f"Use **`{rec}`** for simulation, with 2 functions per link (8 elastic coordinates, the paper's "
        "count): there it is the span of the static tip-moment and tip-force shapes, gives the first six "
        f"closed-loop frequencies within {_pct(study.error_at(rec, 2, 6))} % of the converged values, and "
        "makes the paper's x^2, x^3 strain-gauge fit exact for the model. Where modes 7 and 8 matter use "
        f"N = 4 (all eight within {_pct(study.error_at(rec, 4, nm))} %). Beyond N = 2 it converges fastest "
        f"of the bases, and its Gram condition number grows only algebraically ({cond_max:.0e} at "
        f"N = {n_max}), so it can be used at any N. `craig_bampton` and `clamped_free_static` are the same "
        "model at N = 2 and close behind at larger N. `clamped_free` stays the default of "
        "`models/testbed.yaml` so that Table 3 (10 modes per link) is reproduced as published.")
    add("")
    return "\n".join(line for line in lines if line is not None) + "\n"
