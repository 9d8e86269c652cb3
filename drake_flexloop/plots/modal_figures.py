"""Figures of the paper's Section 6: Figs. 4-7, the modal analysis of eq. (22).

Each figure function draws the data of one function of
:mod:`drake_flexloop.analysis.modal_sweeps` and returns a
:class:`matplotlib.figure.Figure`; figures are built without pyplot, so they
need no GUI backend and leave no global state behind;
:func:`drake_flexloop.plots.save` writes one to a PNG file.

=================================  ==========================================
paper                              figure (data)
=================================  ==========================================
Fig. 4, mode shapes at rho_ref     :func:`mode_shapes_figure`
                                   (:func:`~drake_flexloop.analysis.modal_sweeps.mode_shape_data`)
Fig. 5, J_alpha vs payload size    :func:`nodal_quality_vs_payload_scale_figure`
                                   (:func:`~drake_flexloop.analysis.modal_sweeps.nodal_quality_vs_payload_scale`)
Fig. 6, J_alpha vs y               :func:`nodal_quality_vs_y_figure`
                                   (:func:`~drake_flexloop.analysis.modal_sweeps.sweep_y`)
Fig. 7, frequencies vs y           :func:`frequencies_vs_y_figure`
                                   (:func:`~drake_flexloop.analysis.modal_sweeps.sweep_y`)
=================================  ==========================================

The convergence figures are in :mod:`drake_flexloop.plots.convergence_figures`.

Units: lengths in m, angles in rad, frequencies in Hz. ``J_alpha`` is the
payload nodal quality of eq. (55), dimensionless (zero for a perfect node).
Modes are numbered from 1 in ascending frequency at each point of a sweep.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_HZ
from drake_flexloop.analysis.modal_sweeps import mode_shape_data
from drake_flexloop.model.modal import ModalAnalysis
from drake_flexloop.model.rig import BODY_NAMES
from drake_flexloop.plots._labels import rho_text

__all__ = [
    "mode_shapes_figure",
    "nodal_quality_vs_payload_scale_figure",
    "nodal_quality_vs_y_figure",
    "frequencies_vs_y_figure",
]

# Drawing colours: arm 1 (B1, B2), the payload (B3), arm 2 (B4, B5).
_BODY_COLOURS = {"B1": "tab:blue", "B2": "tab:blue", "B3": "tab:red", "B4": "tab:green", "B5": "tab:green"}
_UNDEFORMED_GREY = "0.78"


# ---------------------------------------------------------------------------
# Fig. 4: mode shapes
# ---------------------------------------------------------------------------


def mode_shapes_figure(ma: ModalAnalysis, n_modes: int = 6, *, max_displacement: float = 0.08) -> Figure:
    """Fig. 4 of the paper: the lowest closed-loop mode shapes, in a 2 x 3 grid.

    Each panel shows the undeformed rig in light grey and the rig deformed in
    one mode in colour (arm 1 blue, payload red, arm 2 green; linearised
    displacements, see
    :func:`~drake_flexloop.analysis.modal_sweeps.mode_shape_data`), the ground
    joints 1 and 6 as black triangles, and is titled with the mode's
    frequency and its payload nodal quality J_alpha (eq. 55). Axes in m, equal
    aspect. Deformed lines carry ``gid = "deformed:<body>"``, undeformed ones
    ``"undeformed:<body>"``.

    Parameters
    ----------
    ma : ModalAnalysis
        Result of :func:`~drake_flexloop.model.modal.modal_analysis`.
    n_modes : int, optional
        Number of panels (modes), at most 6 for the 2 x 3 grid.
    max_displacement : float, optional
        Largest drawn displacement, m; see
        :func:`~drake_flexloop.analysis.modal_sweeps.mode_shape_data`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not 1 <= n_modes <= 6:
        raise ValueError(f"n_modes must be in 1..6 for the 2 x 3 grid, got {n_modes!r}")
    data = mode_shape_data(ma, n_modes, max_displacement=max_displacement)
    fig = Figure(figsize=(12.0, 6.9), layout="constrained")
    axes = fig.subplots(2, 3, sharex=True, sharey=True).ravel()
    every = [p for shape in [data["undeformed"], *data["deformed"]] for p in shape]
    pts = np.vstack(every + [data["ground_joints"]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.06 * float(np.max(hi - lo))
    for k, ax in enumerate(axes):
        if k >= len(data["deformed"]):
            ax.set_visible(False)
            continue
        g = data["ground_joints"]
        ax.plot(g[:, 0], g[:, 1], color="0.35", lw=3, solid_capstyle="butt", gid="base")
        for name, poly in zip(BODY_NAMES, data["undeformed"]):
            ax.plot(poly[:, 0], poly[:, 1], color=_UNDEFORMED_GREY, lw=2.0, gid=f"undeformed:{name}")
        for name, poly in zip(BODY_NAMES, data["deformed"][k]):
            lw = 3.5 if name == "B3" else 1.8
            ax.plot(poly[:, 0], poly[:, 1], color=_BODY_COLOURS[name], lw=lw, gid=f"deformed:{name}")
        joints = np.vstack([poly[-1] for poly in data["deformed"][k]])
        ax.plot(joints[:, 0], joints[:, 1], "o", ms=4, color="black", gid="joints")
        ax.plot(g[:, 0], g[:, 1], "^", ms=9, color="black", gid="ground_joints")
        f, J = data["frequencies_hz"][k], data["nodal_quality"][k]
        ax.set_title(rf"mode {k + 1}: {f:.2f} Hz, $J_\alpha$ = {J:.3f}")
        ax.set_aspect("equal")
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.grid(True, lw=0.4, alpha=0.5)
        if k % 3 == 0:
            ax.set_ylabel("y (m)")
        if k >= 3:
            ax.set_xlabel("x (m)")
    fig.suptitle(
        f"Fig. 4: closed-loop mode shapes at rho = {rho_text(data['rho'])}, "
        f"{data['modes_per_link']} modes per link (largest displacement drawn "
        f"{max_displacement:g} m; grey: undeformed)"
    )
    return fig


# ---------------------------------------------------------------------------
# Fig. 5: nodal quality versus payload size
# ---------------------------------------------------------------------------


def nodal_quality_vs_payload_scale_figure(data: dict[str, Any]) -> Figure:
    """Fig. 5 of the paper: payload nodal quality J_alpha versus payload scale eps_P.

    Log-log axes, one line per mode (``gid = "mode <k>"``); the rig's own
    payload (eps_P = 1) and the paper's bound 0.06 for modes 2, 5 and 6 are
    marked with dotted lines.

    Parameters
    ----------
    data : dict
        Output of :func:`~drake_flexloop.analysis.modal_sweeps.nodal_quality_vs_payload_scale`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    eps, J = data["eps_P"], data["nodal_quality"]
    for k in range(J.shape[1]):
        ax.loglog(eps, J[:, k], "-o", ms=3, label=f"mode {k + 1}", gid=f"mode {k + 1}")
    ax.axvline(1.0, color="0.5", ls=":", lw=1)
    ax.axhline(0.06, color="0.5", ls=":", lw=1)
    ax.text(eps.min(), 0.06, " 0.06", va="bottom", color="0.4", fontsize=8)
    ax.set_xlabel(r"payload scale $\epsilon_P$ (mass and inertia $\times\,\epsilon_P$)")
    ax.set_ylabel(r"nodal quality $J_\alpha$ (eq. 55)")
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    ax.legend(fontsize=8)
    ax.set_title(
        f"Fig. 5: nodal quality vs payload size, rho = {rho_text(data['rho'])}, "
        f"N = {data['modes_per_link']}",
        fontsize=10,
    )
    return fig


# ---------------------------------------------------------------------------
# Figs. 6 and 7: nodal quality and frequencies versus y
# ---------------------------------------------------------------------------


def _y_sweep_axes(data: dict[str, Any], values: np.ndarray, ylabel: str, title: str, logy: bool):
    fig = Figure(figsize=(8.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    for k in range(values.shape[1]):
        ax.plot(data["y"], values[:, k], "-o", ms=3, label=f"mode {k + 1}", gid=f"mode {k + 1}")
    if logy:
        # Less than a decade or so is shown: label the minor ticks too, as plain numbers.
        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _pos: f"{v:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(plain)
    ax.set_xlabel("payload y (m)")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", lw=0.4, alpha=0.5)
    note = ""
    if data["skipped"]:
        note = "; skipped y = " + ", ".join(f"{y:g}" for y, _ in data["skipped"])
    ax.set_title(
        f"{title}, x = {data['x']:g} m, phi = {data['phi']:g}, N = {data['modes_per_link']}{note}",
        fontsize=10,
    )
    return fig, ax


def nodal_quality_vs_y_figure(data: dict[str, Any]) -> Figure:
    """Fig. 6 of the paper: payload nodal quality J_alpha versus payload y.

    One line per mode (``gid = "mode <k>"``), log y axis; y positions that
    were skipped (unreachable or singular) are listed in the title.

    Parameters
    ----------
    data : dict
        Output of :func:`~drake_flexloop.analysis.modal_sweeps.sweep_y`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _y_sweep_axes(
        data, data["nodal_quality"], r"nodal quality $J_\alpha$ (eq. 55)", "Fig. 6: nodal quality vs y", True
    )
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig


def frequencies_vs_y_figure(data: dict[str, Any]) -> Figure:
    """Fig. 7 of the paper: closed-loop frequencies versus payload y.

    One line per mode (``gid = "mode <k>"``), log y axis so that the low
    modes stay legible; Table 3's numerical values, which belong to
    y = 0.8 m, are marked with black crosses (``gid = "table3"``).

    Parameters
    ----------
    data : dict
        Output of :func:`~drake_flexloop.analysis.modal_sweeps.sweep_y`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _y_sweep_axes(data, data["frequencies_hz"], "frequency (Hz)", "Fig. 7: frequencies vs y", True)
    k = min(data["frequencies_hz"].shape[1], len(PAPER_TABLE3_HZ))
    ax.plot(np.full(k, 0.8), PAPER_TABLE3_HZ[:k], "x", color="black", ms=7, label="Table 3 (y = 0.8 m)",
            gid="table3")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig
