"""Data of the paper's Figs. 4-7: mode shapes and sweeps of the modal analysis of eq. (22).

Each function runs :func:`drake_flexloop.model.modal.modal_analysis` (once, or
at every point of a sweep) and returns plain arrays in a dict; the figures
that draw them are in :mod:`drake_flexloop.plots.modal_figures`.

=================================  ==========================================
paper                              data function
=================================  ==========================================
Fig. 4, mode shapes at rho_ref     :func:`mode_shape_data`
Fig. 5, J_alpha vs payload size    :func:`nodal_quality_vs_payload_scale`
Figs. 6 and 7, J_alpha and         :func:`sweep_y`
frequencies vs y
=================================  ==========================================

Units: lengths in m, angles in rad, frequencies in Hz. ``J_alpha`` is the
payload nodal quality of eq. (55), dimensionless (zero for a perfect node).
Modes are numbered from 1 in ascending frequency at each point of a sweep.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError, body_polylines
from drake_flexloop.model.modal import ModalAnalysis, modal_analysis
from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig import Rig, build_rig
from drake_flexloop.model.rig_variants import scale_payload

__all__ = [
    "Progress",
    "first_modes",
    "mode_shape_data",
    "nodal_quality_vs_payload_scale",
    "sweep_y",
]

#: A progress callback, called as ``progress(done, total)`` after each point.
Progress = Callable[[int, int], None]


def first_modes(values: np.ndarray, n_modes: int) -> np.ndarray:
    """The first ``n_modes`` entries of a per-mode array (frequencies in Hz, J_alpha, ...), NaN-padded.

    Modes are in ascending frequency (eq. 22), so these are the lowest
    ``n_modes``; where the rig has fewer elastic modes the rest are NaN, which
    keeps the rows of a sweep the same length.
    """
    out = np.full(n_modes, np.nan)
    k = min(n_modes, len(values))
    out[:k] = values[:k]
    return out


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
    multiplied by eps_P (:func:`~drake_flexloop.model.rig_variants.scale_payload`, the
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
        J[i] = first_modes(ma.nodal_quality, n_modes)
        f[i] = first_modes(ma.frequencies_hz, n_modes)
        if progress is not None:
            progress(i + 1, eps.size)
    return {"eps_P": eps, "nodal_quality": J, "frequencies_hz": f, "modes_per_link": N, "rho": rho}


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
            J.append(first_modes(ma.nodal_quality, n_modes))
            f.append(first_modes(ma.frequencies_hz, n_modes))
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
