"""Figures of the tracking study (:mod:`drake_flexloop.experiments.tracking`).

=============================================  ============================
figure                                         drawn by
=============================================  ============================
desired and each option's payload path, after  :func:`paths_figure`
Fig. 8: x, y, phi against time and the x-y
error on a log scale
each option's x-y and phi RMS error as a       :func:`ratios_figure`
ratio to the paper's, per plant and sensors
=============================================  ============================

Both take the rows of :func:`~drake_flexloop.experiments.tracking.run_cases`;
:func:`write_report` writes them with ``tracking.md`` and ``rows.json``, the
set of ``drake-flexloop tracking``. Built without pyplot; m, mm, rad, mrad.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from drake_flexloop.experiments.tracking import (OPTIONS, group_of, option_label, option_of, path_errors,
                                                 present_options, report_markdown, rows_by_case)
from drake_flexloop.plots import save

__all__ = ["TRACKING_DPI", "REPORT_FILE", "ROWS_FILE", "paths_figure", "ratios_figure", "figure_files", "write_report",
           "learning_figure"]

#: Resolution of the study's PNG files, dots per inch.
TRACKING_DPI = 120
REPORT_FILE = "tracking.md"
ROWS_FILE = "rows.json"


def paths_figure(rows, scenario: str) -> Figure:
    """Fig. 8's task-space panels for one scenario: desired (dashed) and each option's payload x, y, phi
    against time, and the x-y error |rho_xy - rho_d,xy| (log scale), for the rows that kept their path."""
    kept = [r for r in rows if r["scenario"] == scenario and r.get("path") and r["status"] == "ok"]
    if not kept:
        raise ValueError(f"no run of {scenario} kept its path; valid: rows of tracking_cases(path_of=...)")
    fig = Figure(figsize=(8.0, 9.0), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    first = kept[0]
    t = np.asarray(first["path"]["t"])
    rho_d = np.asarray(first["path"]["rho_d"])
    scale = (1.0, 1.0, 1e3)
    for k, (ax, name) in enumerate(zip(axes[:3], ("x (m)", "y (m)", "phi (mrad)"))):
        ax.plot(t, scale[k] * rho_d[:, k], "k--", lw=1.5, label="desired")
        ax.set_ylabel(name)
    for r in sorted(kept, key=lambda r: OPTIONS.index(option_of(r))):
        label = option_label(r["feedforward"], r["reference"])
        tr = np.asarray(r["path"]["t"])
        rho = np.asarray(r["path"]["rho"])
        for k in range(3):
            axes[k].plot(tr, scale[k] * rho[:, k], lw=1.0, label=label)
        e = path_errors(r)
        axes[3].semilogy(tr, np.maximum(1e3 * np.hypot(e[:, 0], e[:, 1]), 1e-6), lw=1.0, label=label)
    axes[3].set_ylabel("x-y error (mm)")
    axes[3].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2)
    g = first
    fig.suptitle(f"{scenario}: payload path, {g['plant']} plant, N = {g['modes_per_link']}, "
                 f"{'ideal' if g['sensors'] == 'ideal' else '1 ms'} sensors")
    return fig


def ratios_figure(rows) -> Figure:
    """Each option's x-y and phi RMS error over the paper option's (log colour, annotated), one panel per
    scenario and error, options down and plant/sensors across."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    groups = list(dict.fromkeys(group_of(r)[1:] for r in rows))
    options = present_options(rows)
    by = rows_by_case(rows)
    fig = Figure(figsize=(4.0 + 1.4 * len(groups), 1.2 + 2.3 * len(scenarios) + 0.4 * len(options)),
                 layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(scenarios), 2, squeeze=False))
    norm = LogNorm(1e-2, 1e1)
    image = None
    for i, s in enumerate(scenarios):
        for j, (metric, what) in enumerate((("rms_error_m_ratio", "x-y RMS"), ("rms_error_phi_rad_ratio", "phi RMS"))):
            ax = axes[i, j]
            M = np.full((len(options), len(groups)), np.nan)
            for a, o in enumerate(options):
                for b, g in enumerate(groups):
                    r = by.get((s, *g, *o))
                    if r is not None and r.get(metric) is not None:
                        M[a, b] = r[metric]
            image = ax.imshow(np.clip(M, 1e-2, 1e1), cmap="RdYlGn_r", norm=norm, aspect="auto")
            for a in range(M.shape[0]):
                for b in range(M.shape[1]):
                    ax.text(b, a, "-" if np.isnan(M[a, b]) else f"{M[a, b]:.2g}", ha="center", va="center",
                            fontsize=7)
            ax.set_xticks(range(len(groups)),
                          [f"{p}\nN={n}\n{'ideal' if se == 'ideal' else '1 ms'}" for p, n, se in groups], fontsize=7)
            ax.set_yticks(range(len(options)), [option_label(*o) for o in options], fontsize=7)
            ax.set_title(f"{s}: {what} / paper's", fontsize=9)
    fig.colorbar(image, ax=axes, shrink=0.6, label="ratio to the paper's feedforward")
    return fig


def figure_files(rows) -> dict[str, str]:
    """The study's figure files: ``ratios`` and ``paths <scenario>`` for each scenario with kept paths."""
    files = {"ratios": "tracking_ratios.png"}
    for s in dict.fromkeys(r["scenario"] for r in rows if r.get("path")):
        files[f"paths {s}"] = f"tracking_paths_{s}.png"
    return files


def write_report(rows, *, path_of, command: str | None = None, wall_time_s: float | None = None,
                 provenance: dict | None = None) -> list[str]:
    """Write ``tracking.md``, ``rows.json`` and the figures; returns the file names written.

    ``path_of(name)`` is where to write the file ``name``; a folder may be given instead.
    """
    if not callable(path_of):
        folder = Path(path_of)
        path_of = lambda name: folder / name  # noqa: E731
    files = figure_files(rows)
    save(ratios_figure(rows), path_of(files["ratios"]), dpi=TRACKING_DPI)
    for key, name in files.items():
        if key.startswith("paths "):
            save(paths_figure(rows, key[len("paths "):]), path_of(name), dpi=TRACKING_DPI)
    doc = {"rows": rows, "wall_time_s": wall_time_s, "command": command, "provenance": provenance}
    path_of(ROWS_FILE).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    path_of(REPORT_FILE).write_text(report_markdown(rows, command=command, wall_time_s=wall_time_s),
                                    encoding="utf-8")
    return [REPORT_FILE, ROWS_FILE, *files.values()]


def learning_figure(result) -> Figure:
    """The iterative learning (:func:`drake_flexloop.experiments.learning.learn`): the x-y and phi RMS errors and
    the residual vibration per iteration (log scale), and the x-y error against time of the first and last runs."""
    rows = result.rows
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1)
    k = [r["iteration"] for r in rows]
    top.semilogy(k, [1e3 * r["rms_error_m"] for r in rows], "o-", label="x-y RMS error (mm)")
    top.semilogy(k, [1e3 * r["rms_error_phi_rad"] for r in rows], "s-", label="phi RMS error (mrad)")
    if all(r.get("residual_tip_rms_m") for r in rows):
        top.semilogy(k, [1e3 * r["residual_tip_rms_m"] for r in rows], "^-", label="residual vibration (mm)")
    top.set_xlabel("iteration")
    top.set_xticks(k)
    top.legend(fontsize=8)
    sc = result.scenario
    top.set_title(f"{sc.name}: learning the flexible feedforward's path, {sc.plant} plant, "
                  f"{'ideal' if sc.sensors == 'ideal' else '1 ms'} sensors")
    for err, label in ((result.first_error, "iteration 0"), (result.last_error, f"iteration {k[-1]}")):
        bottom.semilogy(result.t, np.maximum(1e3 * np.hypot(err[:, 0], err[:, 1]), 1e-6), lw=1.0, label=label)
    bottom.set_xlabel("t (s)")
    bottom.set_ylabel("x-y error (mm)")
    bottom.legend(fontsize=8)
    return fig
