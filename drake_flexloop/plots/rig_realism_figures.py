"""Figures of the rig-realism study (:mod:`drake_flexloop.analysis.rig_realism`).

==========================================  =============================
figure                                      drawn by
==========================================  =============================
stability map of one scenario               :func:`stability_figure`
(variants x N: ok / diverged / not run)
linear growth rate against N, per variant   :func:`growth_figure`
tracking error and torque chatter against   :func:`sensitivity_figure`
encoder counts
==========================================  =============================

All take the :class:`~drake_flexloop.analysis.rig_realism.StudyRow` rows of
:func:`~drake_flexloop.analysis.rig_realism.run_cells`; :func:`write_report`
writes them with the texts of :mod:`drake_flexloop.analysis.rig_realism_report`
(``rig_realism.md``, ``rows.json``), the set of ``drake-flexloop realism``. Figures are built without pyplot;
:func:`drake_flexloop.plots.save` writes them at :data:`REALISM_DPI`.
Growth rates in 1/s, RMS errors in mm, torque chatter in N m.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from drake_flexloop.analysis.rig_realism import StudyRow, variants
from drake_flexloop.analysis.rig_realism_report import (REPORT_FILE, ROWS_FILE, figure_files, report_markdown,
                                                        rows_document)
from drake_flexloop.plots import save

__all__ = ["REALISM_DPI", "STATUS_COLOURS", "stability_figure", "growth_figure", "sensitivity_figure", "write_report"]

#: Resolution of the study's PNG files, dots per inch.
REALISM_DPI = 120
#: Colour of each nonlinear status in the stability maps.
STATUS_COLOURS = {"ok": "#7fc97f", "diverged": "#f0027f", "not run": "#d9d9d9", "failed": "#404040"}
_STATUSES = tuple(STATUS_COLOURS)


def _variant_order(rows) -> list[str]:
    present = list(dict.fromkeys(r.variant for r in rows))
    known = [v.name for v in variants() if v.name in present]
    return known + [n for n in present if n not in known]


def _annotation(row) -> str:
    if row.status == "ok":
        text = f"{row.rms_error_mm:.3g} mm"
    elif row.status == "diverged":
        text = f"{row.diverged_at_s:.3g} s"
    else:
        text = row.status
    g = row.linear_growth_per_s
    return text + ("" if g is None else f"\ng = {g:+.2g}/s")


def stability_figure(rows: Sequence, scenario: str) -> Figure:
    """The stability map of ``scenario``: variants (rows) x N (columns), coloured by the nonlinear status
    (:data:`STATUS_COLOURS`), each cell annotated with the RMS x-y error (ok) or the divergence time, and the
    linear growth rate g; an empty cell is one not in the rows."""
    rs = [r for r in rows if r.scenario == scenario]
    names = _variant_order(rs)
    Ns = sorted({r.N for r in rs})
    grid = np.full((len(names), len(Ns)), np.nan)
    fig = Figure(figsize=(max(6.0, 3.2 + 1.25 * len(Ns)), 1.6 + 0.55 * max(len(names), 1)), layout="constrained")
    ax = fig.subplots()
    by = {(r.variant, r.N): r for r in rs}
    for i, v in enumerate(names):
        for j, n in enumerate(Ns):
            r = by.get((v, n))
            if r is not None:
                grid[i, j] = _STATUSES.index(r.status) if r.status in _STATUSES else _STATUSES.index("failed")
                ax.text(j, i, _annotation(r), ha="center", va="center", fontsize=7,
                        color="white" if r.status == "failed" else "black", gid=f"{v} N={n}")
    cmap = ListedColormap([STATUS_COLOURS[s] for s in _STATUSES]).with_extremes(bad="white")
    ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, vmin=-0.5, vmax=len(_STATUSES) - 0.5, aspect="auto")
    ax.set_xticks(range(len(Ns)), [f"N = {n}" for n in Ns])
    ax.set_yticks(range(len(names)), names)
    ax.set_xticks(np.arange(-0.5, len(Ns)), minor=True)
    ax.set_yticks(np.arange(-0.5, len(names)), minor=True)
    ax.grid(which="minor", color="white", linewidth=2)
    ax.tick_params(which="minor", length=0)
    ax.set_xlabel("shape functions per link N")
    ax.set_title(f"{scenario}\nnonlinear run (colour; RMS error or divergence time), linear growth rate g",
                 fontsize=9)
    ax.legend(handles=[Patch(color=STATUS_COLOURS[s], label=s) for s in _STATUSES], loc="upper left",
              bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    return fig


def growth_figure(rows: Sequence, *, scenarios: Sequence[str] | None = None) -> Figure:
    """The sampled loop's largest growth rate g (1/s, symlog) against N, one line per variant
    (``gid`` the variant's name), one panel per scenario, with the zero line (above it: linearly unstable)."""
    scenarios = list(dict.fromkeys(r.scenario for r in rows)) if scenarios is None else list(scenarios)
    names = _variant_order(rows)
    n = max(len(scenarios), 1)
    cols = 2 if n > 1 else 1
    nrows = (n + cols - 1) // cols
    fig = Figure(figsize=(5.2 * cols + 2.2, 3.6 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, cols, sharex=True, squeeze=False)).ravel()
    markers = "osD^v<>xP*"
    for ax, s in zip(axes, scenarios):
        for k, v in enumerate(names):
            pts = sorted((r.N, r.linear_growth_per_s) for r in rows
                         if r.scenario == s and r.variant == v and r.linear_growth_per_s is not None)
            if pts:
                x, y = zip(*pts)
                ax.plot(x, y, "-", marker=markers[k % len(markers)], ms=4, label=v, gid=v)
        ax.axhline(0.0, color="black", linewidth=0.8)
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_title(s)
        ax.set_xlabel("shape functions per link N")
        ax.set_ylabel("growth rate max log|z| / T (1/s)")
        ax.grid(True, alpha=0.3)
    for ax in axes[len(scenarios):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside right upper", fontsize=8, frameon=False)
    fig.suptitle("1 ms sampled closed loop, largest growth rate over the manoeuvre's poses (> 0: unstable)")
    return fig


def sensitivity_figure(rows: Sequence) -> Figure:
    """RMS x-y tracking error (mm) and torque chatter (N m) against encoder counts per revolution (log2),
    one line per scenario and N (``gid`` ``"<scenario> N=<N>"``); a run that did not end ok is a cross at the
    foot of both panels."""
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    ax_e, ax_c = fig.subplots(1, 2, sharex=True)
    keys = list(dict.fromkeys((r.scenario, r.N, r.variant) for r in rows))
    for key in keys:
        rs = sorted((r for r in rows if (r.scenario, r.N, r.variant) == key), key=lambda r: r.encoder_counts)
        ok = [r for r in rs if r.status == "ok"]
        bad = [r for r in rs if r.status != "ok"]
        label = f"{key[0]} N={key[1]}" + ("" if key[2] == "rig" else f" {key[2]}")
        line = None
        for ax, attr in ((ax_e, "rms_error_mm"), (ax_c, "torque_chatter_nm")):
            line, = ax.plot([r.encoder_counts for r in ok], [getattr(r, attr) for r in ok], "-o", ms=4,
                            label=label, gid=label, color=None if line is None else line.get_color())
            if bad:
                tr = blended_transform_factory(ax.transData, ax.transAxes)
                ax.plot([r.encoder_counts for r in bad], [0.03] * len(bad), "x", ms=8, transform=tr,
                        color=line.get_color(), clip_on=False)
    for ax, what in ((ax_e, "RMS x-y tracking error (mm)"), (ax_c, "torque chatter, RMS change per sample (N m)")):
        ax.set_xscale("log", base=2)
        ax.set_ylim(bottom=0.0)
        ax.set_xlabel("encoder counts per revolution")
        ax.set_ylabel(what)
        ax.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize=8)
    fig.suptitle("Encoder resolution (x: a run that did not end ok)")
    return fig


def write_report(rows: Sequence[StudyRow], sensitivity: Sequence[StudyRow] = (), *,
                 path_of: Callable[[str], Path] | str | os.PathLike[str], scenarios: Sequence[str] | None = None,
                 wall_time_s: float, duration_s: float | None = None, command: str | None = None,
                 provenance: dict | None = None, accuracy_check: Sequence[StudyRow] = ()) -> list[str]:
    """Write ``rig_realism.md``, ``rows.json`` and the figures; returns the file names written.

    ``path_of(name)`` is where to write the file ``name`` (e.g.
    :meth:`drake_flexloop.cli.OutputSet.path`); a folder may be given instead.
    """
    if not callable(path_of):
        folder = Path(path_of)
        path_of = lambda name: folder / name  # noqa: E731
    scenarios = list(dict.fromkeys(r.scenario for r in rows)) if scenarios is None else list(scenarios)
    sens = list(sensitivity)
    figs = figure_files(scenarios, sensitivity=bool(sens))
    for s in scenarios:
        save(stability_figure(rows, s), path_of(figs[f"stability {s}"]), dpi=REALISM_DPI)
    save(growth_figure(rows, scenarios=scenarios), path_of(figs["growth"]), dpi=REALISM_DPI)
    if sens:
        save(sensitivity_figure(sens), path_of(figs["sensitivity"]), dpi=REALISM_DPI)
    doc = rows_document(rows, sens, scenarios=scenarios, wall_time_s=wall_time_s, duration_s=duration_s,
                        provenance=provenance, accuracy_check=accuracy_check)
    path_of(ROWS_FILE).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    path_of(REPORT_FILE).write_text(report_markdown(rows, sens, scenarios=scenarios, duration_s=duration_s,
                                                    command=command, accuracy_check=accuracy_check),
                                    encoding="utf-8")
    return [REPORT_FILE, ROWS_FILE, *figs.values()]
