"""Figures of the paper's Section 6 (Figs. 4-7) and of frequency convergence.

Each figure is split into a *data* function, which runs the modal analysis
(:func:`drake_flexloop.model.modal.modal_analysis`) and returns plain arrays, and a
*figure* function, which only draws those arrays and returns a
:class:`matplotlib.figure.Figure`. Figures are built without pyplot, so they
need no GUI backend and leave no global state behind; :func:`save` writes one
to a PNG file.

=================================  ==========================================
paper                              functions
=================================  ==========================================
Fig. 4, mode shapes at rho_ref     :func:`mode_shape_data`, :func:`mode_shapes_figure`
Fig. 5, J_alpha vs payload size    :func:`nodal_quality_vs_payload_scale`,
                                   :func:`nodal_quality_vs_payload_scale_figure`
Fig. 6, J_alpha vs y               :func:`sweep_y`, :func:`nodal_quality_vs_y_figure`
Fig. 7, frequencies vs y           :func:`sweep_y`, :func:`frequencies_vs_y_figure`
(docs) convergence with N          :func:`frequency_convergence`,
                                   :func:`frequency_convergence_figure`,
                                   :func:`convergence_markdown`
=================================  ==========================================

Units: lengths in m, angles in rad, frequencies in Hz. ``J_alpha`` is the
payload nodal quality of eq. (55), dimensionless (zero for a perfect node).
Modes are numbered from 1 in ascending frequency at each point of a sweep.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError, body_polylines
from drake_flexloop.model.modal import ModalAnalysis, modal_analysis
from drake_flexloop.model.params import RigParams, scale_payload
from drake_flexloop.model.rig import BODY_NAMES, Rig, build_rig

__all__ = [
    "PAPER_TABLE3_HZ",
    "PAPER_TABLE3_EXPERIMENT_HZ",
    "Progress",
    "save",
    "mode_shape_data",
    "mode_shapes_figure",
    "nodal_quality_vs_payload_scale",
    "nodal_quality_vs_payload_scale_figure",
    "sweep_y",
    "nodal_quality_vs_y_figure",
    "frequencies_vs_y_figure",
    "frequency_convergence",
    "frequency_convergence_figure",
    "convergence_markdown",
]

#: Table 3 of the paper, numerical column: the first six closed-loop
#: frequencies at rho = [-0.3, 0.8, 0] with 10 clamped-free modes per link, Hz.
PAPER_TABLE3_HZ = (4.1, 5.4, 8.4, 9.8, 27.3, 29.6)
#: Table 3 of the paper, experimental column (sinusoidal torque sweeps), Hz.
PAPER_TABLE3_EXPERIMENT_HZ = (4.1, 4.6, 7.6, 7.6, 15.3, 15.2)

#: A progress callback, called as ``progress(done, total)`` after each point.
Progress = Callable[[int, int], None]

# Drawing colours: arm 1 (B1, B2), the payload (B3), arm 2 (B4, B5).
_BODY_COLOURS = {"B1": "tab:blue", "B2": "tab:blue", "B3": "tab:red", "B4": "tab:green", "B5": "tab:green"}
_UNDEFORMED_GREY = "0.78"


def save(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 110) -> Path:
    """Write ``fig`` to a PNG file, creating missing parent directories.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or os.PathLike
        Output file; the format follows its suffix (``.png`` for the CLI).
    dpi : int, optional
        Resolution in dots per inch.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def _first_modes(values: np.ndarray, n_modes: int) -> np.ndarray:
    """The first ``n_modes`` entries of a per-mode array, NaN-padded if there are fewer."""
    out = np.full(n_modes, np.nan)
    k = min(n_modes, len(values))
    out[:k] = values[:k]
    return out


def _rho_text(rho: Sequence[float]) -> str:
    x, y, phi = (float(v) for v in rho)
    return f"[{x:g} m, {y:g} m, {phi:g}]"


# ---------------------------------------------------------------------------
# Fig. 4: mode shapes
# ---------------------------------------------------------------------------


def _polyline_velocities(rig: Rig, q0: np.ndarray, dq: np.ndarray) -> list[np.ndarray]:
    """Derivatives d/ds of the drawn polylines along q0 + s dq at s = 0, m per unit s.

    Central differences of :func:`~drake_flexloop.model.kinematics.body_polylines`
    with a step of 1e-5 rad (or m) in the largest coordinate: the truncation
    error, of relative size 1e-10, is far below anything a drawing shows.
    """
    h = 1e-5 / max(float(np.max(np.abs(dq))), 1e-300)
    plus = body_polylines(rig, q0 + h * dq)
    minus = body_polylines(rig, q0 - h * dq)
    return [(p - m) / (2.0 * h) for p, m in zip(plus, minus)]


def mode_shape_data(ma: ModalAnalysis, n_modes: int = 6, *, max_displacement: float = 0.08) -> dict[str, Any]:
    """Polylines of the undeformed rig and of the rig displaced in each mode (Fig. 4).

    A mode is drawn as a mode shape is in structural dynamics, by its
    *linearised* displacement field: every drawn point p(q) of the rig moves
    to ``p(q_bar) + s_alpha (dp/dq) q_alpha``, with ``q_alpha = R z_alpha``
    (eq. 16, mass-normalised by eq. 23). Because ``J_c q_alpha = 0``
    (eq. 14), the drawn loop stays closed: joint 6 stays on the ground. (The
    configuration ``q_bar + s_alpha q_alpha`` itself would miss the ground
    by a second-order amount, visibly so at drawing amplitudes, since the
    joints of some modes turn by tenths of a radian while their links bend
    back.) ``s_alpha`` makes the point that moves most move
    ``max_displacement`` metres, and its sign makes the largest elastic
    coordinate positive (a mode's sign is arbitrary; this makes the drawing
    reproducible).

    Parameters
    ----------
    ma : ModalAnalysis
        Result of :func:`~drake_flexloop.model.modal.modal_analysis`.
    n_modes : int, optional
        Number of modes, lowest first (at most ``N_e``).
    max_displacement : float, optional
        Largest drawn displacement, m (0.08 m is 8 % of the rig's size).

    Returns
    -------
    dict
        ``undeformed``: list of 5 (k, 2) polylines (B1, B2, B3, B4, B5), m;
        ``deformed``: one such list per mode; ``scale``: (n_modes,) the
        factors s_alpha; ``frequencies_hz``, ``nodal_quality``: (n_modes,);
        ``rho``: the pose (3,); ``modes_per_link``: N; ``ground_joints``:
        (2, 2) positions of joints 1 and 6, m.
    """
    if max_displacement <= 0:
        raise ValueError(f"max_displacement must be > 0 m, got {max_displacement!r}")
    rig = ma.rig
    n_modes = min(int(n_modes), rig.n_e)
    q0 = np.asarray(ma.q_bar, dtype=float)
    undeformed = body_polylines(rig, q0)
    deformed, scales = [], []
    for alpha in range(n_modes):
        dq = np.array(ma.q_modes[:, alpha], dtype=float)
        qe = dq[6:]
        if qe.size and qe[np.argmax(np.abs(qe))] < 0:
            dq = -dq
        vel = _polyline_velocities(rig, q0, dq)
        largest = max(float(np.max(np.linalg.norm(v, axis=1))) for v in vel)
        s = max_displacement / largest
        scales.append(s)
        deformed.append([u + s * v for u, v in zip(undeformed, vel)])
    return {
        "undeformed": undeformed,
        "deformed": deformed,
        "scale": np.asarray(scales),
        "frequencies_hz": np.asarray(ma.frequencies_hz[:n_modes], dtype=float),
        "nodal_quality": np.asarray(ma.nodal_quality[:n_modes], dtype=float),
        "rho": np.asarray(ma.rho, dtype=float),
        "modes_per_link": rig.N,
        "ground_joints": np.vstack([rig.joint1_position, rig.joint6_position]),
    }


def mode_shapes_figure(ma: ModalAnalysis, n_modes: int = 6, *, max_displacement: float = 0.08) -> Figure:
    """Fig. 4 of the paper: the lowest closed-loop mode shapes, in a 2 x 3 grid.

    Each panel shows the undeformed rig in light grey and the rig deformed in
    one mode in colour (arm 1 blue, payload red, arm 2 green; linearised
    displacements, see :func:`mode_shape_data`), the ground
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
        Largest drawn displacement, m; see :func:`mode_shape_data`.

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
        f"Fig. 4: closed-loop mode shapes at rho = {_rho_text(data['rho'])}, "
        f"{data['modes_per_link']} modes per link (largest displacement drawn "
        f"{max_displacement:g} m; grey: undeformed)"
    )
    return fig


# ---------------------------------------------------------------------------
# Fig. 5: nodal quality versus payload size
# ---------------------------------------------------------------------------


def nodal_quality_vs_payload_scale(
    params: RigParams,
    eps_values: Sequence[float],
    modes_per_link: int | None = None,
    n_modes: int = 6,
    *,
    rho: Sequence[float] | None = None,
    basis: str | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """J_alpha (eq. 55) and frequencies as the payload is scaled by eps_P (Fig. 5).

    For each eps_P the payload's mass, first and second moments are
    multiplied by eps_P (:func:`~drake_flexloop.model.params.scale_payload`, the
    family of Lemma 3) and the modal analysis is repeated at the same pose.

    Parameters
    ----------
    params : RigParams
    eps_values : sequence of float
        Payload scale factors eps_P > 0 (the paper spans about 0.1 to 100).
    modes_per_link : int, optional
        N; default ``params.flexibility.analysis_modes_per_link``.
    n_modes : int, optional
        Number of modes kept, lowest first.
    rho : array_like (3,), optional
        Payload pose [x, y, phi], m, m, rad; default the reference pose.
    basis : str, optional
        Assumed-mode basis; default ``params.flexibility.basis``.
    progress : callable, optional
        Called as ``progress(done, total)`` after each eps_P.

    Returns
    -------
    dict
        ``eps_P`` (k,); ``nodal_quality`` and ``frequencies_hz`` (k, n_modes),
        Hz; ``modes_per_link``; ``rho`` (3,).
    """
    N = params.flexibility.analysis_modes_per_link if modes_per_link is None else int(modes_per_link)
    eps = np.asarray(eps_values, dtype=float)
    rho = np.asarray(params.reference_pose if rho is None else rho, dtype=float)
    J = np.full((eps.size, n_modes), np.nan)
    f = np.full((eps.size, n_modes), np.nan)
    for i, e in enumerate(eps):
        rig = build_rig(scale_payload(params, float(e)), modes_per_link=N, basis=basis)
        ma = modal_analysis(rig, rho)
        J[i] = _first_modes(ma.nodal_quality, n_modes)
        f[i] = _first_modes(ma.frequencies_hz, n_modes)
        if progress is not None:
            progress(i + 1, eps.size)
    return {"eps_P": eps, "nodal_quality": J, "frequencies_hz": f, "modes_per_link": N, "rho": rho}


def nodal_quality_vs_payload_scale_figure(data: dict[str, Any]) -> Figure:
    """Fig. 5 of the paper: payload nodal quality J_alpha versus payload scale eps_P.

    Log-log axes, one line per mode (``gid = "mode <k>"``); the rig's own
    payload (eps_P = 1) and the paper's bound 0.06 for modes 2, 5 and 6 are
    marked with dotted lines.

    Parameters
    ----------
    data : dict
        Output of :func:`nodal_quality_vs_payload_scale`.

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
        f"Fig. 5: nodal quality vs payload size, rho = {_rho_text(data['rho'])}, "
        f"N = {data['modes_per_link']}",
        fontsize=10,
    )
    return fig


# ---------------------------------------------------------------------------
# Figs. 6 and 7: nodal quality and frequencies versus y
# ---------------------------------------------------------------------------


def sweep_y(
    params: RigParams,
    ys: Sequence[float],
    x: float = -0.3,
    phi: float = 0.0,
    modes_per_link: int | None = None,
    n_modes: int = 6,
    *,
    basis: str | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """J_alpha (eq. 55) and frequencies along the line rho = [x, y, phi] (Figs. 6, 7).

    The rig is built once and analysed at each y. A y at which either arm
    cannot reach the payload, or is straight or folded (singular J_itheta),
    is skipped and recorded in ``skipped`` rather than raising.

    Parameters
    ----------
    params : RigParams
    ys : sequence of float
        Payload y positions, m (the paper: 0.9 down to 0.3).
    x, phi : float, optional
        Fixed payload x, m, and orientation, rad (the paper: -0.3 and 0).
    modes_per_link : int, optional
        N; default ``params.flexibility.analysis_modes_per_link``.
    n_modes : int, optional
        Number of modes kept, lowest first.
    basis : str, optional
        Assumed-mode basis; default ``params.flexibility.basis``.
    progress : callable, optional
        Called as ``progress(done, total)`` after each y.

    Returns
    -------
    dict
        ``y`` (k,) the y analysed, m; ``nodal_quality`` and
        ``frequencies_hz`` (k, n_modes); ``skipped``: list of (y, reason);
        ``x``, ``phi``, ``modes_per_link``.
    """
    N = params.flexibility.analysis_modes_per_link if modes_per_link is None else int(modes_per_link)
    rig = build_rig(params, modes_per_link=N, basis=basis)
    ys = np.asarray(ys, dtype=float)
    kept, J, f, skipped = [], [], [], []
    for i, y in enumerate(ys):
        try:
            ma = modal_analysis(rig, [x, float(y), phi])
        except (UnreachablePoseError, SingularConfigurationError) as err:
            skipped.append((float(y), str(err)))
        else:
            kept.append(float(y))
            J.append(_first_modes(ma.nodal_quality, n_modes))
            f.append(_first_modes(ma.frequencies_hz, n_modes))
        if progress is not None:
            progress(i + 1, ys.size)
    shape = (len(kept), n_modes)
    return {
        "y": np.asarray(kept),
        "nodal_quality": np.asarray(J).reshape(shape),
        "frequencies_hz": np.asarray(f).reshape(shape),
        "skipped": skipped,
        "x": float(x),
        "phi": float(phi),
        "modes_per_link": N,
    }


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
        Output of :func:`sweep_y`.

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
        Output of :func:`sweep_y`.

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


# ---------------------------------------------------------------------------
# Convergence with the number of modes per link (docs/convergence.md)
# ---------------------------------------------------------------------------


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
        f[i] = _first_modes(ma.frequencies_hz, n_modes)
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


def frequency_convergence_figure(data: dict[str, Any]) -> Figure:
    """Convergence of the lowest frequencies with the number of modes per link N.

    Left: frequency versus N (log-log), one line per mode (``gid = "mode
    <k>"``), Table 3's values at N = 10 as black crosses. Right: the relative
    excess over the Richardson estimate ``f_inf`` (or over the finest N if
    there is none), with a dashed 1/N slope for reference.

    Parameters
    ----------
    data : dict
        Output of :func:`frequency_convergence`.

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
    ax_f.set_title(f"closed-loop frequencies, {data['basis']} basis, rho = {_rho_text(data['rho'])}",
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
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator

    axis.set_major_locator(FixedLocator(list(candidates)))
    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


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
        " (drake_flexloop/figures.py: convergence_markdown), not this file. -->",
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
