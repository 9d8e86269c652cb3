"""Pictures of the rig: a standalone HTML animation of a run, and a labelled drawing.

:func:`animation_html` turns a :class:`~drake_flexloop.experiments.simulation.SimulationResult`
into one self-contained HTML file with Drake's Meshcat recording
(``StartRecording``, ``PublishRecording``, ``StaticHtml``): the base, the six
motors, the rotor, deformed link and stator of each of B1, B2, B4 and B5, the
payload (pure orange, :data:`PAYLOAD_RGB`), the desired payload pose rho_d as
a green outline and the desired path. Meshcat animates transforms, not
geometry, so each flexible link is a chain of short capsules whose poses
follow v(x) frame by frame.

Exaggeration (:func:`exaggerated_polylines`): every body is drawn from its
inboard joint to its outboard joint as the package computes it
(:func:`drake_flexloop.model.kinematics.body_polylines`), and the part of its shape
that leaves the straight joint-to-joint chord is multiplied by ``K``. The
joints, and with them the payload, stay where the simulation puts them, so
the loop stays closed for any ``K``; ``K = 1`` draws the true shape.

The Meshcat server binds to ``localhost`` only (:data:`MESHCAT_HOST`) and is
deleted before :func:`animation_html` returns. The HTML carries the viewer's
JavaScript inline and loads nothing from the network.

:func:`rig_figure` is a labelled matplotlib drawing of the rig at one pose
(bodies, joints, rotors, stators, frames), used by ``docs/guide.md``.

Units: m, rad, s.
"""

from __future__ import annotations

import html
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_flexloop.model.kinematics import body_polylines, chain_state, rigid_inverse_kinematics
from drake_flexloop.model.rig import BODY_NAMES, FLEX_BODIES, PAYLOAD, Rig

__all__ = [
    "PAYLOAD_RGB",
    "DESIRED_RGB",
    "MESHCAT_HOST",
    "DEFAULT_EXAGGERATION",
    "DEFAULT_FPS",
    "DEFAULT_LINK_SEGMENTS",
    "AnimationFrames",
    "exaggerated_polylines",
    "animation_frames",
    "start_meshcat",
    "animation_html",
    "write_animation",
    "rig_figure",
]

#: Colour of the payload (pure orange, 0-255), chosen so a screenshot test can find it.
PAYLOAD_RGB = (255, 128, 0)
#: Colour of the desired payload pose rho_d (outline) and of the desired path.
DESIRED_RGB = (30, 170, 60)
#: The only interface the Meshcat server listens on.
MESHCAT_HOST = "localhost"
#: Default factor on the drawn deformation (tip deflections are millimetres to centimetres).
DEFAULT_EXAGGERATION = 10.0
#: Default frames per second of the recording.
DEFAULT_FPS = 30.0
#: Default number of capsules per flexible link.
DEFAULT_LINK_SEGMENTS = 12

_ARM1_RGB = (40, 90, 200)
_ARM2_RGB = (120, 60, 170)
_ROTOR_RGB = (70, 70, 80)
_STATOR_RGB = (110, 110, 120)
_MOTOR_RGB = (35, 35, 35)
_BASE_RGB = (150, 150, 150)

# Drawing sizes, m (widths in the plane, heights along z).
_LINK_RADIUS = 0.008
_ROTOR_WIDTH = 0.045
_STATOR_WIDTH = 0.055
_MOTOR_RADIUS = 0.030
_PAYLOAD_WIDTH = 0.09
_BASE_WIDTH = 0.06


def _rgba(rgb, alpha: float = 1.0):
    from pydrake.geometry import Rgba

    return Rgba(rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, alpha)


def exaggerated_polylines(rig: Rig, q, exaggerate: float = 1.0, n_link_points: int = 41) -> list[np.ndarray]:
    """Body polylines at q with the deformation from each joint-to-joint chord scaled by ``exaggerate``.

    For body b with end points p_in (inboard joint) and p_out (outboard
    joint), a point P of :func:`~drake_flexloop.model.kinematics.body_polylines`
    is split along the chord direction u and its normal n and redrawn as
    ``p_in + ((P - p_in).u) u + K ((P - p_in).n) n``. End points are kept
    exactly, so the chain still closes; ``K = 1`` returns the true shape.

    Returns five (k, 2) arrays in body order B1, B2, B3, B4, B5 (m).
    """
    if not (np.isfinite(exaggerate) and exaggerate > 0):
        raise ValueError(f"exaggerate must be a positive number, got {exaggerate}")
    out = []
    for pts in body_polylines(rig, q, n_link_points):
        p0, p1 = pts[0], pts[-1]
        chord = p1 - p0
        u = chord / np.hypot(*chord)
        n = np.array([-u[1], u[0]])
        d = pts - p0
        out.append(p0 + np.outer(d @ u, u) + exaggerate * np.outer(d @ n, n))
    return out


@dataclass(frozen=True)
class AnimationFrames:
    """Everything the animation draws, per frame (pure data; no Meshcat).

    Attributes
    ----------
    t : (F,) frame times, s
    polylines : list over frames of the five exaggerated body polylines
        (:func:`exaggerated_polylines`), m
    joints : (F, 6, 2) positions of joints 1..6, m
    rho : (F, 3) payload pose [x, y, phi] (m, m, rad)
    rho_d : (F, 3) desired payload pose, or None (open-loop runs)
    exaggerate : the factor K on the drawn deformation
    n_link_segments : capsules per flexible link
    max_tip_deflection : largest |v(l)| of any link over the frames, m (true, not exaggerated)
    """

    t: np.ndarray
    polylines: list
    joints: np.ndarray
    rho: np.ndarray
    rho_d: np.ndarray | None
    exaggerate: float
    n_link_segments: int
    max_tip_deflection: float


def _resample(t_log, values, t_frames):
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    return np.column_stack([np.interp(t_frames, t_log, values[:, j]) for j in range(values.shape[1])]) \
        if values.shape[1] else np.zeros((len(t_frames), 0))


def animation_frames(result, *, fps: float = DEFAULT_FPS, exaggerate: float = DEFAULT_EXAGGERATION,
                     n_link_segments: int = DEFAULT_LINK_SEGMENTS) -> AnimationFrames:
    """Resample a run's ``theta``, ``q_e``, ``rho`` and ``rho_d`` at ``fps`` and draw each frame.

    The configuration of a frame is ``q = col{theta, q_e}`` (the plant's
    joint angles and elastic coordinates, linearly interpolated between the
    logged samples).
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps}")
    if int(n_link_segments) < 1:
        raise ValueError(f"n_link_segments must be >= 1, got {n_link_segments}")
    rig = result.rig
    t_log = np.asarray(result.t, dtype=float)
    t_end = float(t_log[-1])
    n_frames = int(math.floor(t_end * fps + 1e-9)) + 1
    t = np.arange(n_frames) / fps
    s = result.signals
    theta = _resample(t_log, s["theta"], t)
    q_e = _resample(t_log, s["q_e"], t) if rig.N else np.zeros((n_frames, 0))
    rho = _resample(t_log, s["rho"], t)
    rho_d = _resample(t_log, s["rho_d"], t) if "rho_d" in s else None
    polylines, joints = [], np.zeros((n_frames, 6, 2))
    for k in range(n_frames):
        q = np.concatenate([theta[k], q_e[k]])
        polylines.append(exaggerated_polylines(rig, q, exaggerate, n_link_segments + 1))
        joints[k] = chain_state(rig, q).p
    tip = np.asarray(s.get("tip_deflection", np.zeros((1, 0))))
    max_tip = float(np.abs(tip).max()) if tip.size else 0.0
    return AnimationFrames(t, polylines, joints, rho, rho_d, float(exaggerate), int(n_link_segments), max_tip)


# ---------------------------------------------------------------------------
# Meshcat
# ---------------------------------------------------------------------------


def _planar_pose(xy, angle, z=0.0, *, along_z_axis=False):
    """RigidTransform at (x, y, z) rotated by ``angle`` about +z (and taking +z to the segment axis)."""
    from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

    R = RotationMatrix.MakeZRotation(angle)
    if along_z_axis:  # capsules and cylinders have their axis along z: turn it onto body x
        R = R @ RotationMatrix(RollPitchYaw(0.0, math.pi / 2, 0.0))
    return RigidTransform(R, [float(xy[0]), float(xy[1]), z])


def _segment_pose(a, b, z=0.0, *, along_z_axis=False):
    d = np.asarray(b) - np.asarray(a)
    return _planar_pose(0.5 * (np.asarray(a) + np.asarray(b)), math.atan2(d[1], d[0]), z, along_z_axis=along_z_axis)


def _payload_centre(rig: Rig, rho):
    """Geometric centre and axis angle of the payload box for a pose rho (mass centre, phi)."""
    beta = rho[2] + math.pi
    e = np.array([math.cos(beta), math.sin(beta)])
    j3 = np.asarray(rho[:2]) - rig.payload_com * e
    return j3 + 0.5 * rig.payload_length * e, beta


class _Scene:
    """The Meshcat paths of the rig and how to pose them at one frame."""

    ROOT = "/flexloop"

    def __init__(self, meshcat, rig: Rig, frames: AnimationFrames):
        from pydrake.geometry import Box, Capsule, Cylinder

        self.m = meshcat
        self.rig = rig
        self.frames = frames
        r = self.ROOT
        m = meshcat
        # base: joint 6 to joint 1, static
        j1, j6 = rig.joint1_position, rig.joint6_position
        L0 = float(np.hypot(*(j1 - j6)))
        m.SetObject(f"{r}/base", Box(L0 + 2 * _MOTOR_RADIUS, _BASE_WIDTH, 0.01), _rgba(_BASE_RGB))
        m.SetTransform(f"{r}/base", _segment_pose(j6, j1, -0.02))
        for j in range(6):
            m.SetObject(f"{r}/motors/joint{j + 1}", Cylinder(_MOTOR_RADIUS, 0.03), _rgba(_MOTOR_RGB))
        self.flex_paths = {}
        for b in FLEX_BODIES:
            name = BODY_NAMES[b]
            colour = _ARM1_RGB if b < PAYLOAD else _ARM2_RGB
            lengths = np.hypot(*np.diff(frames.polylines[0][b], axis=0).T)
            m.SetObject(f"{r}/{name}/rotor", Box(max(lengths[0], 1e-3), _ROTOR_WIDTH, 0.025), _rgba(_ROTOR_RGB))
            m.SetObject(f"{r}/{name}/stator", Box(max(lengths[-1], 1e-3), _STATOR_WIDTH, 0.025), _rgba(_STATOR_RGB))
            segs = []
            for i, length in enumerate(lengths[1:-1]):
                path = f"{r}/{name}/link/segment{i:02d}"
                m.SetObject(path, Capsule(_LINK_RADIUS, max(float(length), 1e-4)), _rgba(colour))
                segs.append(path)
            self.flex_paths[b] = segs
        m.SetObject(f"{r}/payload/body", Box(rig.payload_length, _PAYLOAD_WIDTH, 0.02), _rgba(PAYLOAD_RGB))
        if frames.rho_d is not None:
            self._desired_outline()
            path = np.column_stack([frames.rho_d[:, :2], np.full(len(frames.t), 0.03)]).T
            m.SetLine(f"{r}/desired_path", path, 2.0, _rgba(DESIRED_RGB))

    def _desired_outline(self):
        """rho_d as a rectangle outline the size of the payload plus a cross at the mass centre."""
        from pydrake.geometry import Box

        m, r, rig = self.m, self.ROOT, self.rig
        L, W, w, z = rig.payload_length + 0.02, _PAYLOAD_WIDTH + 0.02, 0.006, 0.04
        colour = _rgba(DESIRED_RGB)
        for name, size, xy in (
            ("top", (L, w, 0.004), (0.0, W / 2)), ("bottom", (L, w, 0.004), (0.0, -W / 2)),
            ("left", (w, W, 0.004), (-L / 2, 0.0)), ("right", (w, W, 0.004), (L / 2, 0.0)),
        ):
            m.SetObject(f"{r}/payload_desired/{name}", Box(*size), colour)
            m.SetTransform(f"{r}/payload_desired/{name}", _planar_pose(xy, 0.0, z))
        # cross at the desired mass centre, relative to the box centre (payload frame along the axis)
        dx = rig.payload_com - 0.5 * rig.payload_length
        for name, size in (("cross_x", (0.05, w, 0.004)), ("cross_y", (w, 0.05, 0.004))):
            m.SetObject(f"{r}/payload_desired/{name}", Box(*size), colour)
            m.SetTransform(f"{r}/payload_desired/{name}", _planar_pose((dx, 0.0), 0.0, z))

    def poses(self, k: int):
        """(path, RigidTransform) of every moving object at frame k."""
        f, r, rig = self.frames, self.ROOT, self.rig
        polys = f.polylines[k]
        out = []
        for j in range(6):
            out.append((f"{r}/motors/joint{j + 1}", _planar_pose(f.joints[k, j], 0.0, 0.0, along_z_axis=False)))
        for b, segs in self.flex_paths.items():
            pts = polys[b]
            name = BODY_NAMES[b]
            out.append((f"{r}/{name}/rotor", _segment_pose(pts[0], pts[1], 0.005)))
            out.append((f"{r}/{name}/stator", _segment_pose(pts[-2], pts[-1], 0.005)))
            for i, path in enumerate(segs):
                out.append((path, _segment_pose(pts[i + 1], pts[i + 2], 0.01, along_z_axis=True)))
        centre, beta = _payload_centre(rig, f.rho[k])
        out.append((f"{r}/payload", _planar_pose(centre, beta, 0.01)))
        if f.rho_d is not None:
            centre_d, beta_d = _payload_centre(rig, f.rho_d[k])
            out.append((f"{r}/payload_desired", _planar_pose(centre_d, beta_d, 0.0)))
        return out


def _camera(meshcat, frames: AnimationFrames, margin: float = 0.12):
    """An orthographic view of the rig's plane, framing everything the run visits.

    Drake's 2D render mode, in the configuration it documents (camera at
    world y = -1 looking along +y at the origin, world z up on the screen):
    the rig's plane is turned onto the world x-z plane (rig y up, rig z
    towards the camera) and centred on the origin by the transform of the
    scene root ``/flexloop``. (A camera placed above the rig looking down
    is turned by Meshcat's orbit controls, which keep looking at the origin.)
    """
    from pydrake.math import RigidTransform, RotationMatrix

    pts = [np.vstack(p) for p in frames.polylines]
    allp = np.vstack(pts + [frames.joints.reshape(-1, 2)])
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    # fill the 4:3 window without cutting anything off
    aspect = 4.0 / 3.0
    half = np.array([max(half[0], aspect * half[1]), max(half[1], half[0] / aspect)])
    X_WR = RigidTransform(RotationMatrix.MakeXRotation(math.pi / 2), [-centre[0], 0.0, -centre[1]])
    meshcat.SetTransform(_Scene.ROOT, X_WR)
    meshcat.Set2dRenderMode(RigidTransform([0.0, -1.0, 0.0]), -half[0], half[0], -half[1], half[1])


def _overlay(title: str, lines: Sequence[str]) -> str:
    """A small fixed HTML caption (no scripts, no network)."""
    body = "<br>".join(html.escape(s) for s in lines)
    return (
        '<div id="flexloop-caption" style="position:fixed;left:10px;top:10px;z-index:10;'
        "font:13px/1.35 sans-serif;color:#222;background:rgba(255,255,255,0.85);padding:6px 9px;"
        f'border:1px solid #bbb;border-radius:4px;pointer-events:none"><b>{html.escape(title)}</b><br>{body}</div>'
    )


def start_meshcat():
    """A Meshcat server that listens on ``localhost`` only (a free port from 7000 up), no stats plot.

    Drop every reference to it (``del``) to stop its server thread and close the socket.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    return Meshcat(MeshcatParams(host=MESHCAT_HOST, show_stats_plot=False))


def animation_html(result, *, exaggerate: float = DEFAULT_EXAGGERATION, fps: float = DEFAULT_FPS,
                   n_link_segments: int = DEFAULT_LINK_SEGMENTS, title: str | None = None) -> str:
    """The standalone HTML animation of a run (a :class:`~drake_flexloop.experiments.simulation.SimulationResult`).

    Starts a Meshcat server on ``localhost`` (:func:`start_meshcat`), draws
    the rig at the first frame, records one frame per ``1 / fps`` s of the
    run without sending them to any browser, publishes the recording, takes
    ``StaticHtml()`` and deletes the server before returning. The page opens
    at t = 0 and plays the run once (the Animations panel of "Open Controls"
    replays it); a caption names the run, the plant and the exaggeration.
    """
    frames = animation_frames(result, fps=fps, exaggerate=exaggerate, n_link_segments=n_link_segments)
    meshcat = start_meshcat()
    scene = None
    try:
        scene = _Scene(meshcat, result.rig, frames)
        for path, X in scene.poses(0):  # the still scene shows t = 0
            meshcat.SetTransform(path, X)
        _camera(meshcat, frames)
        meshcat.StartRecording(fps, set_visualizations_while_recording=False)
        for k, t in enumerate(frames.t):
            for path, X in scene.poses(k):
                meshcat.SetTransform(path, X, float(t))
        meshcat.StopRecording()
        meshcat.PublishRecording()
        page = meshcat.StaticHtml()
    finally:
        scene = None
        del meshcat  # the last reference: stops the server thread and closes its socket
    sc = result.scenario
    caption = [
        f"{sc.plant} plant, {sc.manoeuvre}, {result.rig.N} modes per link, {frames.t[-1]:g} s",
        f"deformation x{frames.exaggerate:g} about each joint-to-joint chord "
        f"(max tip deflection {1000 * frames.max_tip_deflection:.1f} mm)",
        "orange: payload" + (";  green outline and line: desired pose rho_d and its path"
                             if frames.rho_d is not None else ""),
    ]
    overlay = _overlay(title or sc.name, caption)
    head, sep, tail = page.rpartition("</body>")
    return head + overlay + sep + tail if sep else page + overlay


def write_animation(result, path: str | os.PathLike[str], **options) -> Path:
    """Write :func:`animation_html` of a run to ``path`` (parent directories created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(animation_html(result, **options), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------
# A labelled drawing of the rig (matplotlib)
# ---------------------------------------------------------------------------


def rig_figure(rig: Rig, rho=None, *, exaggerate: float = 1.0, q=None):
    """A labelled top view of the rig at payload pose rho (default: the reference pose of Table 3).

    Draws the base B0, the six joints (joint n turns by theta_n), each
    flexible body's rotor, link and stator (labelled on B2), the payload B3
    with its mass centre and the pose rho = [x, y, phi], and the frame F0.
    ``q`` (col{theta, q_e}) overrides the rigid configuration of rho, to show
    a deformed rig (with ``exaggerate``, as :func:`exaggerated_polylines`).
    Returns a :class:`matplotlib.figure.Figure`.
    """
    from matplotlib.figure import Figure

    rho = rig.reference_pose if rho is None else np.asarray(rho, dtype=float)
    if q is None:
        q = np.zeros(rig.n)
        q[:6] = rigid_inverse_kinematics(rig, rho)
    polys = exaggerated_polylines(rig, q, exaggerate, 41)
    p = chain_state(rig, q).p
    centre = p.mean(axis=0)

    def outward(pt, dist):
        d = np.asarray(pt) - centre
        return np.asarray(pt) + dist * d / np.hypot(*d)

    def hexc(rgb):
        return "#%02x%02x%02x" % tuple(rgb)

    fig = Figure(figsize=(7.4, 6.6))
    ax = fig.add_subplot()
    j1, j6 = rig.joint1_position, rig.joint6_position
    ax.plot([j6[0] - 0.04, j1[0] + 0.04], [j6[1], j1[1]], color=hexc(_BASE_RGB), lw=9, solid_capstyle="butt",
            zorder=1)
    ax.text(0.5 * (j1[0] + j6[0]), j1[1] - 0.05, f"base B0, {np.hypot(*(j1 - j6)):.3f} m", ha="center",
            va="top", fontsize=9)
    for b, pts in enumerate(polys):
        name = BODY_NAMES[b]
        if b == PAYLOAD:
            ax.plot(pts[:, 0], pts[:, 1], color=hexc(PAYLOAD_RGB), lw=12, solid_capstyle="butt", zorder=2)
            continue
        colour = hexc(_ARM1_RGB if b < PAYLOAD else _ARM2_RGB)
        ax.plot(pts[1:-1, 0], pts[1:-1, 1], color=colour, lw=2.5, zorder=3)
        ax.plot(pts[:2, 0], pts[:2, 1], color=hexc(_ROTOR_RGB), lw=7, solid_capstyle="butt", zorder=3)
        ax.plot(pts[-2:, 0], pts[-2:, 1], color=hexc(_STATOR_RGB), lw=8, solid_capstyle="butt", zorder=3)
        mid = pts[len(pts) // 2]
        ax.text(*outward(mid, -0.07), name, ha="center", va="center", fontsize=11, color=colour,
                fontweight="bold")
    # the parts of one flexible body, called out on B2 (joint 2 -> joint 3)
    b2 = polys[1]
    for label, pt, text_at in (
        ("rotor", 0.5 * (b2[0] + b2[1]), 0.5 * (b2[0] + b2[1]) + np.array([0.07, 0.09])),
        ("flexible link: v(x) from q_e", b2[len(b2) // 2], outward(b2[len(b2) // 2], 0.14)),
        ("stator", 0.5 * (b2[-2] + b2[-1]), outward(0.5 * (b2[-2] + b2[-1]), 0.14)),
    ):
        ax.annotate(label, pt, text_at, fontsize=8, color="0.25", ha="left", va="center",
                    arrowprops={"arrowstyle": "-", "color": "0.5", "lw": 0.7})
    for j in range(6):
        ax.plot(*p[j], "o", ms=10, mfc="white", mec="black", mew=1.5, zorder=5)
        ax.text(*outward(p[j], 0.085), f"joint {j + 1}\n$\\theta_{j + 1}$", fontsize=8, ha="center", va="center")
    # payload mass centre and pose
    beta3 = rho[2] + math.pi
    e3 = np.array([math.cos(beta3), math.sin(beta3)])
    com = p[2] + rig.payload_com * e3
    ax.plot(*com, "+", ms=14, mew=2, color="black", zorder=6)
    ax.annotate(f"payload B3: mass centre at\n$\\rho$ = [{rho[0]:g} m, {rho[1]:g} m, {rho[2]:g} rad]",
                com, com + np.array([0.0, -0.2]), ha="center", va="center", fontsize=9,
                arrowprops={"arrowstyle": "->", "color": "black", "lw": 0.8})
    # frame F0 at joint 1
    f0 = j1 + np.array([0.2, -0.2])  # drawn beside joint 1, where its origin is
    for vec, lab in (((0.1, 0.0), "x"), ((0.0, 0.1), "y")):
        tip = f0 + np.asarray(vec)
        ax.annotate("", tip, f0, arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.4})
        ax.text(*(tip + 0.025 * np.sign(vec)), lab, color="tab:red", fontsize=9, ha="center", va="center")
    ax.text(f0[0] - 0.02, f0[1], "axes of $F_0$\n(origin at joint 1)", color="tab:red", fontsize=8, ha="right",
            va="center")
    lo, hi = np.vstack(polys).min(axis=0), np.vstack(polys).max(axis=0)
    ax.set_xlim(lo[0] - 0.2, hi[0] + 0.45)
    ax.set_ylim(lo[1] - 0.25, hi[1] + 0.15)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, lw=0.3)
    ax.set_title(f"The rig at rho = [{rho[0]:g}, {rho[1]:g}, {rho[2]:g}]: arm 1 (B1, B2) blue, arm 2 (B4, B5) "
                 "purple;\nrotors dark grey, stators light grey, payload orange", fontsize=9)
    fig.tight_layout()
    return fig

