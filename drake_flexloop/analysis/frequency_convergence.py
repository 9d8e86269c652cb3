"""Convergence of the closed-loop frequencies with the number of modes per link N.

The study behind ``drake-flexloop convergence`` and ``docs/convergence.md``:
:func:`frequency_convergence` solves eq. (22) at one pose for several N of
the model's basis and adds a Richardson estimate of the converged values;
:func:`convergence_markdown` writes the page (a table against Table 3 of the
paper and what it shows). The figure is
:func:`drake_flexloop.plots.convergence_figures.frequency_convergence_figure`.
The comparison of the bases with each other (``drake-flexloop bases``) is
:mod:`drake_flexloop.analysis.basis_convergence`.

Units: frequencies in Hz, lengths in m, angles in rad.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_flexloop.analysis.modal_sweeps import Progress, first_modes
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig import build_rig

__all__ = [
    "PAPER_TABLE3_HZ",
    "PAPER_TABLE3_EXPERIMENT_HZ",
    "frequency_convergence",
    "convergence_markdown",
]

#: Table 3 of the paper, numerical column: the first six closed-loop
#: frequencies at rho = [-0.3, 0.8, 0] with 10 clamped-free modes per link, Hz.
PAPER_TABLE3_HZ = (4.1, 5.4, 8.4, 9.8, 27.3, 29.6)
#: Table 3 of the paper, experimental column (sinusoidal torque sweeps), Hz.
PAPER_TABLE3_EXPERIMENT_HZ = (4.1, 4.6, 7.6, 7.6, 15.3, 15.2)


def frequency_convergence(
    params: RigParams,
    modes_per_link_values: Sequence[int],
    n_modes: int = 8,
    *,
    rho: Sequence[float] | None = None,
    basis: str | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """The lowest closed-loop frequencies for several numbers of modes per link.

    With nested bases (the first N clamped-free modes are among the first
    N + 1) eq. (22) is a Rayleigh-Ritz problem on growing subspaces, so each
    frequency can only fall as N grows. If the error behaves like c / N, two
    runs N_1 < N_2 give the Richardson estimate of the converged value
    ``f_inf = (N_2 f(N_2) - N_1 f(N_1)) / (N_2 - N_1)``; it is computed from
    the largest N and the largest N_1 <= N_2 / 2 (or the next largest N if
    there is none).

    Parameters
    ----------
    params : RigParams
    modes_per_link_values : sequence of int
        The N to run, each >= 1; sorted and de-duplicated.
    n_modes : int, optional
        Number of frequencies kept, lowest first (NaN where 4N < n_modes).
    rho : array_like (3,), optional
        Payload pose, m, m, rad; default the reference pose.
    basis : str, optional
        Assumed-mode basis; default ``params.flexibility.basis``.
    progress : callable, optional
        Called as ``progress(done, total)`` after each N.

    Returns
    -------
    dict
        ``modes_per_link`` (k,) int; ``frequencies_hz`` (k, n_modes);
        ``extrapolated_hz`` (n_modes,) or None if fewer than two N;
        ``extrapolated_from`` (N_1, N_2) or None; ``rho`` (3,); ``basis`` (str).
    """
    Ns = np.array(sorted({int(n) for n in modes_per_link_values}), dtype=int)
    if Ns.size == 0 or Ns[0] < 1:
        raise ValueError(f"modes_per_link_values must be integers >= 1, got {list(modes_per_link_values)!r}")
    rho = np.asarray(params.reference_pose if rho is None else rho, dtype=float)
    f = np.full((Ns.size, n_modes), np.nan)
    basis_name = params.flexibility.basis if basis is None else basis
    for i, N in enumerate(Ns):
        ma = modal_analysis(build_rig(params, modes_per_link=int(N), basis=basis_name), rho)
        f[i] = first_modes(ma.frequencies_hz, n_modes)
        if progress is not None:
            progress(i + 1, Ns.size)
    extrapolated, pair = None, None
    if Ns.size >= 2:
        # The finest N and the largest N <= N_max / 2 (widely spaced runs keep
        # the higher-order error terms out of the estimate), else the next finest.
        N2 = int(Ns[-1])
        halves = [int(n) for n in Ns[:-1] if 2 * n <= N2]
        N1 = halves[-1] if halves else int(Ns[-2])
        f1, f2 = f[list(Ns).index(N1)], f[-1]
        extrapolated = (N2 * f2 - N1 * f1) / (N2 - N1)
        pair = (N1, N2)
    return {"modes_per_link": Ns, "frequencies_hz": f, "extrapolated_hz": extrapolated,
            "extrapolated_from": pair, "rho": rho, "basis": basis_name}


def _convergence_prose(doubling, below: np.ndarray, rel10: np.ndarray, k6: int) -> str:
    """The paragraph under the convergence table, with its numbers filled in."""
    rate = " (doubling N halves the change: the last column is close to 2)" if doubling else ""
    if np.all(below > 0):
        worst = int(np.argmax(below))
        where = (
            f"the converged values lie below Table 3 (by {100 * below[worst]:.1f} % for mode"
            f" {worst + 1}, the most)."
        )
    else:
        bad = ", ".join(str(k + 1) for k in np.flatnonzero(below <= 0))
        where = f"the converged values of modes {bad} do not lie below Table 3."
    return (
        f"What it shows: the clamped-free basis converges slowly, like 1/N{rate}, because each"
        " link tip carries the stator's inertia and the next joint's force and moment while every"
        " clamped-free mode has zero curvature and shear at its free end, so no finite sum of them"
        " represents the loaded tip. Since the bases are nested, every frequency falls as N grows"
        f" (Rayleigh-Ritz), and {where} At the paper's 10 modes per link the first {k6} are within"
        f" {100 * rel10.max():.1f} % of Table 3."
    )


def convergence_markdown(
    data: dict[str, Any],
    table_modes_per_link: Sequence[int],
    *,
    figure_file: str | None = None,
    source: str = "models/testbed.yaml",
) -> str:
    """The convergence page ``docs/convergence.md``: table, Table 3, and what it shows.

    Parameters
    ----------
    data : dict
        Output of :func:`frequency_convergence`; must contain every N of
        ``table_modes_per_link`` and N = 10 (Table 3's count).
    table_modes_per_link : sequence of int
        The N shown as table columns (e.g. 2, 10, 20, 40).
    figure_file : str, optional
        File name of the convergence figure, linked relative to the page.
    source : str, optional
        The model file named on the page.

    Returns
    -------
    str
        Markdown text.
    """
    Ns = list(int(n) for n in data["modes_per_link"])
    f = data["frequencies_hz"]
    cols = [int(n) for n in table_modes_per_link]
    missing = [n for n in cols + [10] if n not in Ns]
    if missing:
        raise ValueError(f"data has no run at N = {missing}; it has N = {Ns}")
    row = {n: f[Ns.index(n)] for n in Ns}
    ext = data["extrapolated_hz"]
    n_modes = f.shape[1]
    table3 = list(PAPER_TABLE3_HZ) + [np.nan] * max(0, n_modes - len(PAPER_TABLE3_HZ))
    # Ratio of successive changes: exactly 2 for an error c/N when N doubles.
    doubling = [(a, a * 2, a * 4) for a in Ns if a * 2 in Ns and a * 4 in Ns]

    head = ["mode"] + [f"N = {n}" for n in cols]
    if ext is not None:
        head.append("N &rarr; &infin; (est.)")
    head += ["Table 3 (paper)", "N = 10 vs Table 3"]
    if doubling:
        a, b, c = doubling[-1]
        head.append(f"(f{a} &minus; f{b}) / (f{b} &minus; f{c})")
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for k in range(n_modes):
        cells = [str(k + 1)] + [f"{row[n][k]:.3f}" for n in cols]
        if ext is not None:
            cells.append(f"{ext[k]:.3f}")
        t3 = table3[k]
        if np.isfinite(t3):
            cells += [f"{t3:.1f}", f"{100 * (row[10][k] - t3) / t3:+.1f} %"]
        else:
            cells += ["&ndash;", "&ndash;"]
        if doubling:
            a, b, c = doubling[-1]
            cells.append(f"{(row[a][k] - row[b][k]) / (row[b][k] - row[c][k]):.2f}")
        lines.append("| " + " | ".join(cells) + " |")

    k6 = min(n_modes, len(PAPER_TABLE3_HZ))
    rel10 = np.abs(row[10][:k6] - np.asarray(PAPER_TABLE3_HZ[:k6])) / np.asarray(PAPER_TABLE3_HZ[:k6])
    N_max = Ns[-1]
    below_ref = ext if ext is not None else row[N_max]
    below = (np.asarray(PAPER_TABLE3_HZ[:k6]) - below_ref[:k6]) / np.asarray(PAPER_TABLE3_HZ[:k6])
    ext_words = (
        f"the Richardson estimate from N = {data['extrapolated_from'][0]} and"
        f" {data['extrapolated_from'][1]}, which assumes an error c/N"
        if ext is not None else f"N = {N_max}"
    )
    rho = data["rho"]
    parts = [
        "# Convergence of the closed-loop frequencies with modes per link",
        "",
        "<!-- Generated by `drake-flexloop convergence`; edit the generator"
        " (drake_flexloop/analysis/frequency_convergence.py: convergence_markdown), not this file. -->",
        "",
        f"Frequencies in Hz of the lowest {n_modes} closed-loop modes, eigenproblem (22),"
        f" at rho = [{rho[0]:g} m, {rho[1]:g} m, {rho[2]:g}] (Table 3's pose), joints free,"
        f" `{data['basis']}` basis, N modes per link, rig of `{source}`."
        f" The estimate column is {ext_words}.",
        "",
        *lines,
        "",
        _convergence_prose(doubling, below, rel10, k6),
        "",
    ]
    if figure_file:
        parts += [f"![Frequencies versus modes per link]({figure_file})", ""]
    parts += [
        "Regenerate this page and its figure with `.venv/bin/drake-flexloop convergence --out docs`.",
        "",
    ]
    return "\n".join(parts)
