"""Figures of the convergence studies: frequencies against modes per link, and the bases compared.

================================  ===================================================
figure                            drawn by (data from)
================================  ===================================================
``docs/convergence.png``          :func:`frequency_convergence_figure`
(``drake-flexloop convergence``)  (:mod:`drake_flexloop.analysis.frequency_convergence`)
``docs/basis_convergence.png``    :func:`basis_convergence_figure`
(``drake-flexloop bases``)        (:mod:`drake_flexloop.analysis.basis_convergence`)
================================  ===================================================

Figures are built without pyplot; :func:`drake_flexloop.plots.save` writes them.
Frequencies in Hz; N is the number of shape functions (modes) per link.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator

from drake_flexloop.analysis.basis_convergence import ACCEPTANCE_TOLERANCE, ConvergenceStudy
from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_HZ
from drake_flexloop.plots._labels import rho_text

__all__ = ["frequency_convergence_figure", "basis_convergence_figure"]


def frequency_convergence_figure(data: dict[str, Any]) -> Figure:
    """Convergence of the lowest frequencies with the number of modes per link N.

    Left: frequency versus N (log-log), one line per mode (``gid = "mode
    <k>"``), Table 3's values at N = 10 as black crosses. Right: the relative
    excess over the Richardson estimate ``f_inf`` (or over the finest N if
    there is none), with a dashed 1/N slope for reference.

    Parameters
    ----------
    data : dict
        Output of :func:`~drake_flexloop.analysis.frequency_convergence.frequency_convergence`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    Ns, f = data["modes_per_link"], data["frequencies_hz"]
    ext = data["extrapolated_hz"]
    ref = ext if ext is not None else f[-1]
    fig = Figure(figsize=(11.5, 4.6), layout="constrained")
    ax_f, ax_e = fig.subplots(1, 2)
    for k in range(f.shape[1]):
        ax_f.loglog(Ns, f[:, k], "-o", ms=3, label=f"mode {k + 1}", gid=f"mode {k + 1}")
        err = (f[:, k] - ref[k]) / ref[k]
        ok = err > 0  # the finest N gives zero when it is the reference
        ax_e.loglog(Ns[ok], err[ok], "-o", ms=3, gid=f"mode {k + 1}")
    k6 = min(f.shape[1], len(PAPER_TABLE3_HZ))
    ax_f.plot(np.full(k6, 10), PAPER_TABLE3_HZ[:k6], "x", color="black", ms=7, label="Table 3 (N = 10)",
              gid="table3")
    ax_f.set_ylabel("frequency (Hz)")
    ax_f.set_title(f"closed-loop frequencies, {data['basis']} basis, rho = {rho_text(data['rho'])}",
                   fontsize=10)
    _plain_log_ticks(ax_f.yaxis, (4, 5, 6, 8, 10, 15, 20, 30, 50, 80, 100, 150, 200, 300))
    all_err = (f - ref) / ref
    top = np.nanmax(np.where(all_err > 0, all_err, np.nan))
    n_ref = np.array([Ns[0], Ns[-1]], dtype=float)
    ax_e.loglog(n_ref, 1.2 * top * n_ref[0] / n_ref, "k--", lw=1, label="slope 1/N", gid="slope")
    if ext is not None:
        n1, n2 = data["extrapolated_from"]
        what = f"$f_\\infty$: Richardson estimate from N = {n1}, {n2}"
    else:
        what = f"$f_\\infty$ := f(N = {Ns[-1]})"
    ax_e.set_ylabel(r"$(f(N) - f_\infty) / f_\infty$")
    ax_e.set_title(f"relative excess ({what})", fontsize=10)
    ax_e.legend(fontsize=8, loc="upper right")
    for ax in (ax_f, ax_e):
        ax.set_xlabel("modes per link N")
        ax.grid(True, which="both", lw=0.4, alpha=0.5)
        _plain_log_ticks(ax.xaxis, (1, 2, 3, 5, 10, 20, 40, 80, 160))
    fig.legend(*ax_f.get_legend_handles_labels(), loc="outside right center", fontsize=8)
    return fig


def _plain_log_ticks(axis, candidates: Sequence[float]) -> None:
    """Label a log axis at the given round numbers, written plainly (no 10^k)."""
    axis.set_major_locator(FixedLocator(list(candidates)))
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


def basis_convergence_figure(study: ConvergenceStudy, *, floor: float = 1e-10) -> Figure:
    """Max relative error over the first six and the first ``n_modes`` modes against N, log y.

    One curve per basis; an 'x' marks the count where a basis became
    ill-conditioned or failed; the dashed line is the 0.25 % acceptance
    tolerance. Errors below ``floor`` (rounding) are drawn at ``floor``.
    Errors are relative to the study's reference frequencies (eq. 22 with the
    reference basis at its reference count), dimensionless.

    Parameters
    ----------
    study : ConvergenceStudy
        Output of :func:`~drake_flexloop.analysis.basis_convergence.convergence_study`.
    floor : float, optional
        Smallest error drawn (relative).

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: modes 1-6 and modes 1-``study.n_modes``.
    """
    fig = Figure(figsize=(10.0, 4.2), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    styles = {
        "clamped_free": ("C0", "o"),
        "loaded": ("C1", "s"),
        "clamped_free_static": ("C2", "^"),
        "craig_bampton": ("C3", "v"),
        "polynomial": ("C4", "D"),
        "legendre": ("C5", "."),
    }
    for ax, n in zip(axes, (6, study.n_modes), strict=True):
        for b in study.bases:
            seq = study.sequences[b]
            err = study.max_error(b, n)
            color, marker = styles.get(b, ("k", "x"))
            ax.semilogy(seq.counts, np.maximum(err, floor), marker=marker, ms=3, lw=1.2, color=color, label=b)
            fail = seq.first_failure()
            last = seq.last_meaningful_count()
            if fail is not None and last is not None:
                ax.semilogy([fail[0]], [np.maximum(err[seq.counts == last][0], floor)], "x", ms=9, mew=2,
                            color=color)
        ax.axhline(ACCEPTANCE_TOLERANCE, color="k", ls="--", lw=0.8)
        ax.set_xlabel("shape functions per link N")
        ax.set_title(f"max relative error, modes 1-{n}")
        ax.grid(True, which="major", alpha=0.3)
        ax.set_xlim(0, int(max(s.counts.max() for s in study.sequences.values())) + 1)
    axes[0].set_ylabel(f"|f / f_ref - 1| (f_ref: {study.reference_basis}, N = {study.reference_count})")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[1].text(0.98, ACCEPTANCE_TOLERANCE * 1.3, "0.25 %", transform=axes[1].get_yaxis_transform(),
                 ha="right", va="bottom", fontsize=8)
    return fig
