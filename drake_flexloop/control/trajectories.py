"""Reference manoeuvres of the paper's experiments (Section 6, docs/model.md section 7).

* :func:`line_trajectory`: arm 1's three joint angles follow quintics with
  zero rate and acceleration at both ends, between the rigid inverse
  kinematics of the end poses; ``rho_d(t) = F_1(theta_1d(t), 0)``, so the
  path is close to, not exactly, a straight line.
* :func:`circle_trajectory`: a circle at constant ``phi = 0``: an
  accelerating semicircle, three circles at constant rate ``2 pi / T`` and a
  decelerating semicircle, ``5 T`` in all.
* :func:`static_desired_deflections`: the static solution of eq. (47), the
  "desired" curves of the tip-deflection plots (Fig. 8).

Both manoeuvres are objects with ``eval(t) -> (rho_d, rhodot_d, rhoddot_d)``
(analytic rates and accelerations) and ``theta_d(t)`` (the rigid joint
angles along the path, Fig. 9), held constant outside ``[0, duration]``.
Plain numpy, float. Units: m, rad, s.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
import scipy.linalg

from drake_flexloop.control.load_sharing import load_sharing_torques
from drake_flexloop.model.dynamics_kernel import flexible_modes_maps, tip_maps
from drake_flexloop.model.kinematics import (
    SINGULAR_SIN_TOL,
    SingularConfigurationError,
    UnreachablePoseError,
    rigid_inverse_kinematics,
)
from drake_flexloop.model.params import check_C1
from drake_flexloop.model.scalar_math import wrap_angle
from drake_flexloop.model.params import Trajectories
from drake_flexloop.model.rig import Rig
from drake_flexloop.model.task_space import task_space_model

__all__ = [
    "CIRCLE_PERIODS",
    "Manoeuvre",
    "LineManoeuvre",
    "CircleManoeuvre",
    "line_trajectory",
    "circle_trajectory",
    "manoeuvre_from_params",
    "quintic_blend",
    "circle_angle",
    "StaticDeflections",
    "static_desired_deflections",
]

#: Number of samples along a path at which reachability is checked at construction.
REACH_CHECK_SAMPLES = 721


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r} is out of range; valid: (0, inf)")
    return value


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from exc
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return arr


def quintic_blend(s):
    """The quintic 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] and its first two derivatives.

    It rises from 0 to 1 with zero first and second derivatives at both ends;
    ``s`` is clipped to [0, 1] (constant outside). Returns (b, b', b'').
    """
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    b = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
    db = 30.0 * s**2 * (1.0 - s) ** 2
    ddb = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return b, db, ddb


def circle_angle(t, T: float):
    """psi(t), psidot(t), psiddot(t) of the circle manoeuvre (docs/model.md section 7), rad, rad/s, rad/s^2.

    * ``[0, T]``: ``psi = pi/2 + pi t/T - sin(pi t/T)`` (accelerating semicircle);
    * ``[T, 4T]``: constant rate ``2 pi / T`` (three circles);
    * ``[4T, 5T]``: ``psi(t) = 9 pi - psi(5T - t)`` (decelerating semicircle,
      the paper's ``pi - psi`` read modulo 2 pi and made continuous);
    * constant ``pi/2`` before 0 and ``17 pi / 2`` after ``5T``.
    """
    t = np.asarray(t, dtype=float)
    w = math.pi / T

    def accel(tau):
        tau = np.clip(tau, 0.0, T)
        return (
            0.5 * math.pi + w * tau - np.sin(w * tau),
            w * (1.0 - np.cos(w * tau)),
            w * w * np.sin(w * tau),
        )

    p1, v1, a1 = accel(t)
    p3, v3, a3 = accel(5.0 * T - t)
    mid = (t > T) & (t < 4.0 * T)
    late = t >= 4.0 * T
    psi = np.where(mid, 1.5 * math.pi + 2.0 * w * (t - T), np.where(late, 9.0 * math.pi - p3, p1))
    psid = np.where(mid, 2.0 * w, np.where(late, v3, v1))
    psidd = np.where(mid, 0.0, np.where(late, -a3, a1))
    return psi, psid, psidd


class Manoeuvre(ABC):
    """A desired payload trajectory rho_d(t) with analytic derivatives.

    Attributes
    ----------
    duration : float
        End time, s; the trajectory starts at 0 and is constant (rates zero)
        outside [0, duration].
    smooth_pieces : tuple of float
        Times in [0, duration], including both ends, between which
        ``rho_d`` is infinitely smooth (its third derivative may jump at
        interior ones): where an interpolant should put breaks.
    """

    duration: float
    smooth_pieces: tuple

    def __init__(self, rig: Rig):
        self.rig = rig
        self._model = task_space_model(rig)

    @abstractmethod
    def _eval(self, t: np.ndarray):
        """rho_d, rhodot_d, rhoddot_d at times t (k,), each (k, 3)."""

    def eval(self, t):
        """Desired pose, rate and acceleration at time(s) t.

        Parameters
        ----------
        t : float or array_like (k,)
            Time, s.

        Returns
        -------
        rho_d, rhodot_d, rhoddot_d : (3,) each for scalar t, (k, 3) for an array
            [x, y, phi] in m, m, rad and their first and second time derivatives.
        """
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        out = self._eval(np.atleast_1d(t_arr).ravel())
        if scalar:
            return tuple(o[0] for o in out)
        return tuple(o.reshape(t_arr.shape + (3,)) for o in out)

    def theta_d(self, t):
        """Rigid joint angles theta (6,) or (k, 6) along the path, rad (Fig. 9).

        Both arms' rigid inverse kinematics of ``rho_d(t)`` (arm 1's quintic
        for the line); for an array of times the angles are unwrapped along
        the time axis so that each joint's curve is continuous.
        """
        t_arr = np.asarray(t, dtype=float)
        ts = np.atleast_1d(t_arr).ravel()
        theta = self._theta(ts)
        if theta.shape[0] > 1:
            theta = np.unwrap(theta, axis=0)
        if t_arr.ndim == 0:
            return theta[0]
        return theta.reshape(t_arr.shape + (6,))

    def _theta(self, ts: np.ndarray) -> np.ndarray:
        rho, _, _ = self._eval(ts)
        return np.array([rigid_inverse_kinematics(self.rig, r) for r in rho])

    def _check_path(self, what: str) -> None:
        """Raise unless both arms reach every sampled pose of [0, duration] away from singularities."""
        ts = np.linspace(0.0, self.duration, REACH_CHECK_SAMPLES)
        rho, _, _ = self._eval(ts)
        for t, r in zip(ts, rho):
            try:
                rigid_inverse_kinematics(self.rig, r)
            except (UnreachablePoseError, SingularConfigurationError) as err:
                raise type(err)(f"{what}: the path leaves the workspace at t = {t:.4g} s: {err}") from err


class LineManoeuvre(Manoeuvre):
    """The line manoeuvre; build it with :func:`line_trajectory`."""

    def __init__(self, rig: Rig, start, end, duration: float):
        super().__init__(rig)
        self.start = _vector("line_trajectory start", start, 3)
        self.end = _vector("line_trajectory end", end, 3)
        self.duration = _positive("line_trajectory duration", duration)
        self.smooth_pieces = (0.0, self.duration)
        ends = {}
        for name, pose in (("start", self.start), ("end", self.end)):
            try:
                ends[name] = rigid_inverse_kinematics(rig, pose)
            except (UnreachablePoseError, SingularConfigurationError) as err:
                raise type(err)(
                    f"line_trajectory {name} = {pose.tolist()} (m, m, rad) cannot be used: {err}"
                ) from err
        #: arm 1's joint angles at the start and the (shortest, wrapped) increment to the end, rad
        self.theta1_start = ends["start"][:3]
        self.theta1_delta = wrap_angle(ends["end"][:3] - ends["start"][:3])
        desc = f"line_trajectory from {self.start.tolist()} to {self.end.tolist()}"
        self._check_path(desc)

    def theta1(self, t):
        """Arm 1's quintic joint angles, rates and accelerations at times t, each (k, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        b, db, ddb = quintic_blend(t / self.duration)
        T = self.duration
        th = self.theta1_start + b[:, None] * self.theta1_delta
        thd = (db / T)[:, None] * self.theta1_delta
        thdd = (ddb / T**2)[:, None] * self.theta1_delta
        return th, thd, thdd

    def _eval(self, t):
        return self._model.arm_motion(1, *self.theta1(t))

    def _theta(self, ts):
        th1, _, _ = self.theta1(ts)
        rho, _, _ = self._eval(ts)
        th2 = np.array([rigid_inverse_kinematics(self.rig, r)[3:] for r in rho])
        return np.concatenate([th1, th2], axis=1)

    def _check_path(self, what: str) -> None:
        super()._check_path(what)
        # Arm 1 follows its quintic: check it stays away from its singularity (elbow straight/folded).
        # det J_1theta = L_1 L_2 sin(theta_2): the elbow angle must not reach 0 or pi.
        th1, _, _ = self.theta1(np.linspace(0.0, self.duration, REACH_CHECK_SAMPLES))
        sin_elbow = np.sin(th1[:, 1])
        if np.any(np.sign(sin_elbow) != np.sign(sin_elbow[0])) or np.min(np.abs(sin_elbow)) < SINGULAR_SIN_TOL:
            raise SingularConfigurationError(
                f"{what}: arm 1's joint path passes a singular configuration (elbow straight or folded)"
            )


#: The circle manoeuvre's length in periods T: T to speed up, three circles at speed, T to stop.
CIRCLE_PERIODS = 5.0


class CircleManoeuvre(Manoeuvre):
    """The circle manoeuvre; build it with :func:`circle_trajectory`."""

    def __init__(self, rig: Rig, center, radius: float, period: float):
        super().__init__(rig)
        self.center = _vector("circle_trajectory center", center, 2)
        self.radius = _positive("circle_trajectory radius", radius)
        self.period = _positive("circle_trajectory period", period)
        T = self.period
        self.duration = CIRCLE_PERIODS * T
        self.smooth_pieces = (0.0, T, 4.0 * T, self.duration)
        # The path covers the whole circle: check it at evenly spaced angles.
        psi = np.linspace(0.0, 2.0 * math.pi, REACH_CHECK_SAMPLES)
        for p in psi:
            pose = np.array([*(self.center + self.radius * np.array([math.cos(p), math.sin(p)])), 0.0])
            try:
                rigid_inverse_kinematics(rig, pose)
            except (UnreachablePoseError, SingularConfigurationError) as err:
                raise type(err)(
                    f"circle_trajectory center = {self.center.tolist()} m, radius = {self.radius:g} m:"
                    f" the circle leaves the workspace at psi = {p:.4f} rad: {err}"
                ) from err

    def _eval(self, t):
        psi, psid, psidd = circle_angle(t, self.period)
        c, s = np.cos(psi), np.sin(psi)
        r = self.radius
        z = np.zeros_like(psi)
        rho = np.stack([self.center[0] + r * c, self.center[1] + r * s, z], axis=-1)
        rhod = np.stack([-r * s * psid, r * c * psid, z], axis=-1)
        rhodd = np.stack(
            [-r * s * psidd - r * c * psid**2, r * c * psidd - r * s * psid**2, z], axis=-1
        )
        return rho, rhod, rhodd


def line_trajectory(rig: Rig, start, end, duration: float) -> LineManoeuvre:
    """The line manoeuvre of Section 6 (docs/model.md section 7).

    Parameters
    ----------
    rig : Rig
        The rig (its rigid geometry and elbow branches are used).
    start, end : array_like (3,)
        Payload poses [x, y, phi] at t = 0 and t = duration, m, m, rad.
    duration : float
        T, s, > 0.

    Raises
    ------
    UnreachablePoseError, SingularConfigurationError
        If an end pose is unreachable or singular for either arm, or if arm
        2 cannot follow the path (checked at 721 times); the message names
        the parameter.
    ValueError
        For non-finite poses or a non-positive duration.
    """
    return LineManoeuvre(rig, start, end, duration)


def circle_trajectory(rig: Rig, center, radius: float, period: float) -> CircleManoeuvre:
    """The circle manoeuvre of Section 6 (docs/model.md section 7): phi = 0, duration 5 period.

    Parameters
    ----------
    rig : Rig
    center : array_like (2,)
        Centre (x, y), m.
    radius : float
        m, > 0.
    period : float
        T, s, > 0: the time of each semicircle of the speed-up and slow-down
        phases and of each full circle at constant rate.

    Raises
    ------
    UnreachablePoseError, SingularConfigurationError
        If some pose of the circle (checked at 721 angles) is unreachable
        or singular; the message names center and radius.
    ValueError
        For a non-finite centre or a non-positive radius or period.
    """
    return CircleManoeuvre(rig, center, radius, period)


def manoeuvre_from_params(rig: Rig, trajectories: Trajectories, name: str) -> Manoeuvre:
    """The manoeuvre ``name`` ("line" or "circle") of the model file's ``trajectories`` block."""
    if name == "line":
        p = trajectories.line
        return line_trajectory(rig, p.start, p.end, p.duration)
    if name == "circle":
        p = trajectories.circle
        return circle_trajectory(rig, p.center, p.radius, p.period)
    raise ValueError(f"manoeuvre = {name!r} is not a valid choice; valid: 'line', 'circle'")


class StaticDeflections(NamedTuple):
    """Static solution of eq. (47) along a path.

    q_ed : (k, 4N) elastic coordinates (link order B1, B2, B4, B5)
    tip_link4, tip_link5 : (k,) tip deflections v(l) = psi(l) . q_e of links 4 and 5, m
    """

    q_ed: np.ndarray
    tip_link4: np.ndarray
    tip_link5: np.ndarray


def static_desired_deflections(rig: Rig, rho, tau_hat, *, C1: float) -> StaticDeflections:
    """The static solution of eq. (47), Mhat_ee = O: K_ee q_ed = -[C1 J_1e, C2 J_2e]^T tau_hat_d.

    These are the "desired" curves of the tip-deflection plots (Fig. 8),
    with ``tau_hat_d = tau_hat`` as in the paper.

    Parameters
    ----------
    rig : Rig
        A flexible rig (N >= 1); J_1e, J_2e are evaluated at the rigid
        configuration theta = F_r^-1(rho), q_e = 0.
    rho : array_like (3,) or (k, 3)
        Payload poses along the path, m, m, rad.
    tau_hat : array_like (3,) or (k, 3)
        tau_hat_d samples (N, N, N m).
    C1 : float
        Load share of arm 1, in (0, 1); C2 = 1 - C1.

    Returns
    -------
    StaticDeflections
    """
    if rig.N < 1:
        raise ValueError(f"static_desired_deflections needs a flexible rig (modes_per_link >= 1), got N = {rig.N}")
    C1 = check_C1(C1)
    rho = np.atleast_2d(np.asarray(rho, dtype=float))
    tau_hat = np.atleast_2d(np.asarray(tau_hat, dtype=float))
    if rho.shape[1:] != (3,) or tau_hat.shape != rho.shape:
        raise ValueError(f"rho and tau_hat must both be (k, 3), got {rho.shape} and {tau_hat.shape}")
    N = rig.N
    cho = scipy.linalg.cho_factor(rig.K_ee)
    q_ed = np.empty((rho.shape[0], 4 * N))
    maps = tip_maps(rig)
    for k, (r, th) in enumerate(zip(rho, tau_hat)):
        theta = rigid_inverse_kinematics(rig, r)
        # the design plant's force of eq. (46), G tau = -J_ie^T J_itheta^-T tau_i, with tau of eq. (28): at the
        # rigid configuration it is -[C1 J_1e  C2 J_2e]^T tau_hat
        G, _ = flexible_modes_maps(rig, theta, maps)
        q_ed[k] = scipy.linalg.cho_solve(cho, G @ load_sharing_torques(rig, theta, th, C1=C1))
    tips = rig.tip_deflections(q_ed)  # links B1, B2, B4, B5
    return StaticDeflections(q_ed, tips[:, 2], tips[:, 3])
