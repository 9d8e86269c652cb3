"""The complete reference of Section 5.1: the desired elastic motion q_ed of eq. (47) and rho_mud.

The paper defines, along a desired payload path rho_d(t), the elastic
motion the feedforward tau_hat_d excites (eq. 47),

    Mhat_ee qddot_ed + K_ee q_ed = -[C1 J_1e  C2 J_2e]^T tau_hat_d,            (47)

and the mu-tip reference that goes with it,
``rhodot_mud = rhodot_d - (1 - mu) [C1 J_1e qdot_1ed + C2 J_2e qdot_2ed]``;
its experiments then approximate ``rho_mud = rho_d``. This module computes
the complete reference offline, on a time grid, for the Drake source that
plays it (:class:`~drake_flexloop.systems.trajectory_source.TrajectorySource`):

* ``kind = "static"``: Mhat_ee = O in (47), ``K_ee q_ed = force``;
* ``kind = "dynamic"``: (47) itself, with the design plant's structural
  damping ``D_ee qdot_ed`` added (zero in the paper's rig), from rest at t = 0;
* ``feedforward = "flexible"``: the exact inverse of the design plant
  (docs/model.md section 10) along rho_d: the torques that make its payload
  follow rho_d exactly, together with the elastic motion they excite.

The elastic force is the design plant's (:func:`~drake_flexloop.model.dynamics_kernel.flexible_modes_maps`):
``G(theta_r) tau`` with ``tau = [C1 J_1theta(theta_1), C2 J_2theta(theta_2)]^T tau_hat``
(28) at the *encoder* angles ``theta = theta_r - H(theta_r) q_e``, theta_r
the rigid inverse kinematics of rho_d. Because the encoder angles depend on
q_ed, (47) is solved by fixed-point passes over the whole path (each a
linear time-varying solve; the coupling is of the order of the joint
deflections, a few per cent, so a pass gains about two digits).

Which tau_hat_d drives (47):

* ``"paper"``: ``M_P rhoddot_d``; ``"full"``: ``M_rhorho(rho_d) rhoddot_d +
  C_rho(rho_d, rhodot_d) rhodot_d`` (eqs. 39, 45), the zero-error values of
  each feedforward;
* ``"flexible"``: the torque that moves the design plant's rigid loop along
  rho_d: its payload obeys ``M_rhorho rhoddot + C_rho rhodot =
  sum_i J_itheta(theta_ir)^-T tau_i`` (the virtual work of the joint torques
  through the rigid closed loop), so ``W tau_hat = M_rhorho rhoddot_d +
  C_rho rhodot_d`` with ``W = sum_i C_i J_itheta(theta_ir)^-T
  J_itheta(theta_i)^T``, theta the encoder angles. W = I without deflection.

The design plant has no transmission zero in the right half plane for any
mu (its tau_hat -> payload map is the rigid loop's, with (46) hanging off it;
``drake_flexloop.analysis.zeros``), so this inversion is causal: the elastic
motion is integrated forward from rest. The truth plant's payload output
(mu = 1) has right-half-plane zeros, which is why the flexible feedforward
inverts the design model and the loop closes on the mu-tip
(docs/tracking.md).

The mu-tip reference:

* ``"static"``, ``"dynamic"``: eq. (9) on the desired motion,
  ``rho_mud = mu rho_d + (1 - mu) [C1 F_1(theta_1, 0) + C2 F_2(theta_2, 0)]``
  at the desired encoder angles, and its rate by eq. (8). To first order in
  q_e this is the paper's ``rho_d - (1 - mu) [C1 J_1e q_1ed + C2 J_2e
  q_2ed]``; at mu = 1 it is rho_d exactly.
* ``"flexible"``: what the loop's own estimator
  (:class:`~drake_flexloop.systems.mu_tip_estimator.MuTipEstimator`, the
  gauge fit, behind the amplifiers' filter when the rig has one) reads when
  the design plant moves along the desired motion: the exact inverse of the
  design plant as the controller sees it. It differs from eq. (9) on the
  desired motion by mu times the estimator's second-order misreading of the
  design plant's payload (its encoder angles are a first-order map, section
  10 of docs/model.md): about 1e-4 m at 1 cm of tip deflection.

The flexible feedforward enters the controller as ``tau_hat_e``, the part of
the inverse torque that the rigid task-space model of the ``full``
feedforward does not give: ``tau_hat_d - [M_rhorho(rho) rhoddot_d +
C_rho(rho, rhodot) rhodot_d]`` at the estimator's reading of the desired
motion. With rigid links it is zero, and ``flexible`` is ``full``.

Units: s, m, rad, N, N m. Plain numpy and the package's compiled kernels.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.interpolate import CubicSpline

from drake_flexloop.control.load_sharing import load_sharing_map
from drake_flexloop.control.mu_tip import mu_tip_blend, mu_tip_poses, mu_tip_rates
from drake_flexloop.control.trajectories import Manoeuvre
from drake_flexloop.model.dynamics_kernel import _njit, flexible_modes_maps, tip_maps
from drake_flexloop.model.kinematics_kernel import arm_geometry
from drake_flexloop.model.modal import modal_analysis, structural_damping_matrix
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.model.rig import Rig, build_rig
from drake_flexloop.model.task_space import task_space_model
from drake_flexloop.systems.gauge_filter import gauge_filter_matrices
from drake_flexloop.systems.mu_tip_estimator import tip_deflection_map
from drake_flexloop.systems.passivity_controller import FEEDFORWARDS
from drake_flexloop.systems.sensor_model import gauge_strain_matrix

__all__ = [
    "CompleteReference",
    "complete_reference",
    "check_settle_duration",
    "foh_propagator",
    "DEFAULT_STEP",
]

#: Default grid step of the complete reference, s (the rig's sample period).
DEFAULT_STEP = 1.0e-3
#: The settled reference: the design model's modes below SETTLE_CUTOFF_HZ come to rest SETTLE_TIME_S after the
#: manoeuvre's end, by a payload-path correction made of bumps of half-width SETTLE_BUMP_HALF_WIDTH_S over the
#: last SETTLE_LEAD_S of the move and the settling time; phi weighs in the correction's norm as an arc at
#: SETTLE_PHI_LENGTH_M; at most SETTLE_ITERATIONS corrections, until the terminal modal state is SETTLE_TOL of
#: the uncorrected one.
SETTLE_TIME_S = 0.5
SETTLE_LEAD_S = 0.5
SETTLE_CUTOFF_HZ = 30.0
SETTLE_BUMP_HALF_WIDTH_S = 0.08
SETTLE_PHI_LENGTH_M = 0.1
SETTLE_ITERATIONS = 6
SETTLE_TOL = 1.0e-3
#: Largest fixed-point passes over the path, and the relative change in q_ed at which they stop.
MAX_PASSES = 30
PASS_TOL = 1.0e-12


@dataclass(frozen=True)
class CompleteReference:
    """The complete reference on a time grid (module docstring); arrays have one row per grid time.

    Attributes
    ----------
    t : (k,) s, from 0 to the duration in even steps of at most ``step``
    kind : "static" or "dynamic" (the flexible feedforward's is dynamic)
    feedforward : "paper", "full" or "flexible"
    mu, C1 : the mu-tip's (9) and the load share (28)
    rho_d, rhodot_d, rhoddot_d : (k, 3) the desired payload path, m, rad and rates
    q_e, q_e_dot : (k, 4N) the desired elastic motion q_ed of eq. (47) and its rate
    theta, theta_dot : (k, 6) the desired encoder angles ``theta_r - H q_ed`` and rates, rad, rad/s
    tau_hat_d : (k, 3) the feedforward of the desired motion that drives (47), N, N, N m
    tau_hat_e : (k, 3) its part beyond the rigid task-space model (flexible; zero otherwise), N, N, N m
    rho_mud, rhodot_mud : (k, 3) the mu-tip reference and its rate
    passes : fixed-point passes the elastic motion took
    tip_link4, tip_link5 : (k,) tip deflections v(l) of links 4 and 5 along q_ed, m
    settled : whether the path was corrected so that the design model's links come to rest ("settled")
    path_correction : (k, 3) the correction of the payload path (settled, learned), m, m, rad (zeros without)
    """

    t: np.ndarray
    kind: str
    feedforward: str
    mu: float
    C1: float
    rho_d: np.ndarray
    rhodot_d: np.ndarray
    rhoddot_d: np.ndarray
    q_e: np.ndarray
    q_e_dot: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    tau_hat_d: np.ndarray
    tau_hat_e: np.ndarray
    rho_mud: np.ndarray
    rhodot_mud: np.ndarray
    passes: int
    tip_link4: np.ndarray
    tip_link5: np.ndarray
    settled: bool = False
    path_correction: np.ndarray | None = None

    @property
    def signals(self) -> np.ndarray:
        """(k, 9): [rho_mud, rhodot_mud, tau_hat_e], the source's three outputs."""
        return np.hstack([self.rho_mud, self.rhodot_mud, self.tau_hat_e])


def foh_propagator(A, B, h: float):
    """(Phi, Gamma0, Gamma1) of ``x' = A x + B u`` over a step h with u linear in time (first-order hold).

    ``x(t + h) = Phi x(t) + Gamma0 u(t) + Gamma1 (u(t + h) - u(t))``, exact for
    a u that is linear on the step: the blocks of ``expm([[A h, B h, 0], [0,
    0, I], [0, 0, 0]])``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    E = np.zeros((n + 2 * m, n + 2 * m))
    E[:n, :n] = A * h
    E[:n, n:n + m] = B * h
    E[n:n + m, n + m:] = np.eye(m)
    F = scipy.linalg.expm(E)
    return F[:n, :n], F[:n, n:n + m], F[:n, n + m:]


def _propagate(Phi, G0, G1, u, x0):
    """States (k, n) of the FOH recursion from x0 under inputs u (k, m); or (k, n, p) for p input sets u (k, m, p)."""
    k = u.shape[0]
    x = np.empty((k,) + x0.shape)
    x[0] = x0
    U = u.reshape(k, u.shape[1], -1)  # (k, m, p), p = 1 for one input set
    drive = G0 @ U[:-1] + G1 @ np.diff(U, axis=0)  # (k - 1, n, p)
    _recursion(np.ascontiguousarray(Phi, dtype=float), drive, x.reshape(k, x0.shape[0], -1))  # a view of x
    return x


@_njit
def _recursion(Phi, drive, x):
    """x[i + 1] = Phi x[i] + drive[i] in place, x (k, n, p) with x[0] given, compiled (loops, no allocation)."""
    k, n, p = x.shape
    for i in range(k - 1):
        for a in range(n):
            for c in range(p):
                acc = drive[i, a, c]
                for b in range(n):
                    acc += Phi[a, b] * x[i, b, c]
                x[i + 1, a, c] = acc


def _grid(duration: float, step: float) -> tuple[np.ndarray, float]:
    """An even grid from 0 to ``duration`` with the largest step not above ``step``: (times, its step)."""
    n = max(1, int(math.ceil(duration / step - 1e-9)))
    return np.linspace(0.0, duration, n + 1), duration / n


def check_settle_duration(duration: float, manoeuvre_s: float) -> float:
    """The time the settled reference has its links at rest by, s: the manoeuvre's end ``manoeuvre_s`` and
    :data:`SETTLE_TIME_S`. ValueError, naming ``duration`` and the least valid one, when a run of ``duration``
    s ends before it."""
    end = manoeuvre_s + SETTLE_TIME_S
    if duration < end - 1e-9:
        raise ValueError(f"duration = {duration:g} s is too short to settle; valid: at least {end:g} s, the "
                         f"manoeuvre's {manoeuvre_s:g} s and {SETTLE_TIME_S:g} s at rest")
    return end


def complete_reference(rig: Rig, manoeuvre: Manoeuvre, *, C1: float, mu: float, feedforward: str = "full",
                       kind: str = "dynamic", duration: float | None = None, step: float = DEFAULT_STEP,
                       M_P=None, rig0: Rig | None = None, damping=None, reference_pose=None,
                       settle: bool = False, path_correction=None) -> CompleteReference:
    """The complete reference of the manoeuvre (module docstring), on a grid of ``step`` from 0 to ``duration``.

    Parameters
    ----------
    rig : Rig
        The controller's rig (its modes per link; N = 0 gives no elastic motion).
    manoeuvre : Manoeuvre
        The desired payload path.
    C1, mu : float
        Load share (28), in (0, 1), and the mu of eq. (9), in [0, 1].
    feedforward : {"paper", "full", "flexible"}
        Which tau_hat_d drives eq. (47) (module docstring).
    kind : {"static", "dynamic"}
        Mhat_ee = O or eq. (47) itself; ``"flexible"`` needs ``"dynamic"``.
    duration : float, optional
        End of the grid, s (default the manoeuvre's); past the manoeuvre's end
        the path is at rest and the dynamic elastic motion rings down.
    step : float
        Grid step, s (default 1 ms).
    M_P : array_like (3,), optional
        diag{m_P, m_P, J_P} of the paper feedforward (default the model file's).
    rig0 : Rig, optional
        The rigid rig (N = 0) of the task-space model (default built from ``rig.params``).
    damping : StructuralDamping, optional
        The elastic damping of the dynamic solution (default the rig's, as the design plant).
    reference_pose : array_like (3,), optional
        Where Mhat_ee of eq. (40) and D_ee are evaluated (default the rig's, as the design plant).
    settle : bool
        The flexible feedforward only: correct the payload path so that the design model's modes below
        :data:`SETTLE_CUTOFF_HZ` are at rest :data:`SETTLE_TIME_S` after the manoeuvre (module docstring);
        ``duration`` must reach that far.
    path_correction : callable, optional
        The flexible feedforward only: ``delta(t) -> (delta, deltadot, deltaddot)``, each (k, 3) for times t
        (k,), m, m, rad and rates: invert the design plant along ``rho_d + delta`` instead of rho_d (a
        learned correction, :mod:`drake_flexloop.experiments.learning`); the settled correction, if asked
        for, is computed on top of it.

    Raises
    ------
    ValueError
        For an unknown choice, mu or C1 out of range, a non-positive step or
        duration, or fixed-point passes that do not settle.
    """
    C1 = check_C1(C1)
    mu = check_mu(mu)
    if feedforward not in FEEDFORWARDS:
        raise ValueError(f"feedforward = {feedforward!r} is not a valid choice; valid: {', '.join(FEEDFORWARDS)}")
    if kind not in ("static", "dynamic"):
        raise ValueError(f"kind = {kind!r} is not a valid choice; valid: 'static', 'dynamic'")
    if path_correction is not None and feedforward != "flexible":
        raise ValueError(f"path_correction with feedforward {feedforward!r}: only the flexible feedforward carries "
                         "the corrected path's torques; valid: feedforward 'flexible'")
    if settle and feedforward != "flexible":
        raise ValueError(f"settle with feedforward {feedforward!r}: only the flexible feedforward carries the "
                         "corrected path's torques; valid: feedforward 'flexible'")
    if feedforward == "flexible" and kind != "dynamic":
        raise ValueError(f"kind = {kind!r} with feedforward 'flexible': its elastic motion is the dynamic one; "
                         "valid: 'dynamic'")
    duration = float(manoeuvre.duration if duration is None else duration)
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration = {duration!r} s is out of range; valid: (0, inf)")
    if not (math.isfinite(step) and 0.0 < step <= duration):
        raise ValueError(f"step = {step!r} s is out of range; valid: (0, duration = {duration:g} s]")
    rig0 = build_rig(rig.params, modes_per_link=0) if rig0 is None else rig0
    M_P = np.asarray(rig.params.controller.M_P if M_P is None else M_P, dtype=float)
    t, step = _grid(duration, step)
    rho_d, rhodot_d, rhoddot_d = manoeuvre.eval(t)
    model = task_space_model(rig0)
    n_e = rig.n_e
    lti = None
    if n_e:
        pose = rig.reference_pose if reference_pose is None else np.asarray(reference_pose, dtype=float)
        ma = modal_analysis(rig, pose)
        D = structural_damping_matrix(rig, rig.params.flexibility.structural_damping() if damping is None else damping,
                                      pose, modes=ma)
        lti = _ElasticModel(ma.M_ee_hat, D, rig.K_ee, _gauge_filter(rig) if feedforward == "flexible" else None, step)
    plan = functools.partial(_desired_motion, rig, model, lti, t, C1=C1, feedforward=feedforward, kind=kind,
                             M_P=M_P)
    path = (rho_d, rhodot_d, rhoddot_d, manoeuvre.theta_d(t))
    if path_correction is not None:
        parts = [np.asarray(x, dtype=float) for x in path_correction(t)]
        if len(parts) != 3 or any(x.shape != (t.size, 3) or not np.all(np.isfinite(x)) for x in parts):
            raise ValueError(f"path_correction must return three finite ({t.size}, 3) arrays (delta and its two "
                             "rates) for the grid's times")
        path = _corrected_path(rig, path, *parts)
    end = check_settle_duration(duration, float(manoeuvre.duration)) if settle else None
    if settle and n_e:  # a rigid rig has nothing to settle
        path, m = _settled_path(rig, plan, lti, t, path, end, C1)
    else:
        m = plan(*path)
    correction = path[0] - rho_d
    q, qd, theta, theta_dot, tau_hat_d = m["q"], m["qd"], m["theta"], m["theta_dot"], m["tau_hat"]
    k = t.size
    rho_mud = np.empty((k, 3))
    rhodot_mud = np.empty((k, 3))
    tau_hat_e = np.zeros((k, 3))
    if feedforward == "flexible":
        S = gauge_strain_matrix(rig, rig.params.sensors)
        if lti is None or lti.n_f == 0:
            strain, strain_rate = q @ S.T, qd @ S.T
        else:
            z = m["z"]
            zdot = z @ lti.filt[0].T + q @ lti.filt[1].T
            strain, strain_rate = z[:, :6], zdot[:, :6]
        geometry, T_tip = arm_geometry(rig), tip_deflection_map(rig)
        out, jac, rates = np.empty(6), np.empty((3, 13)), np.empty(6)
        for i in range(k):
            mu_tip_poses(geometry, T_tip, mu, C1, theta[i], strain[i], out, jac)
            mu_tip_rates(T_tip, mu, C1, jac, theta_dot[i], strain_rate[i], rates)
            rho_mud[i], rhodot_mud[i] = out[3:], rates[3:]
            # the controller's rigid part uses the manoeuvre's rho_d: the path's correction is in tau_hat_e
            M, C = model.mass_and_coriolis(out[:3], rates[:3])
            tau_hat_e[i] = tau_hat_d[i] - (M @ rhoddot_d[i] + C @ rhodot_d[i])
    else:
        F, J = model.rigid_arm_poses(theta)
        rho_mud[:] = mu_tip_blend(rho_d, F[:, 0], F[:, 1], mu=mu, C1=C1)  # eq. (9)
        rhodot_mud[:] = mu_tip_blend(rhodot_d, np.einsum("kij,kj->ki", J[:, 0], theta_dot[:, :3]),
                                     np.einsum("kij,kj->ki", J[:, 1], theta_dot[:, 3:]), mu=mu, C1=C1)  # eq. (8)
    tips = rig.tip_deflections(q)  # links B1, B2, B4, B5
    return CompleteReference(t, kind, feedforward, mu, C1, rho_d, rhodot_d, rhoddot_d, q, qd, theta, theta_dot,
                             tau_hat_d, tau_hat_e, rho_mud, rhodot_mud, m["passes"], tips[:, 2], tips[:, 3],
                             bool(settle), correction)


class _ElasticModel:
    """Eq. (47) with damping as x' = A x + B f, x = [q_e, qdot_e, amplifier states]; its hold propagator on the grid."""

    def __init__(self, Mhat, D, K, filt, step: float):
        n_e = K.shape[0]
        self.n_e, self.filt = n_e, filt
        self.n_f = 0 if filt is None else filt[0].shape[0]
        self.Mhat = Mhat
        # [q_e, qdot_e] and, for the estimator's reading, the amplifiers' states driven by q_e: one LTI
        # system, so the first-order hold on the force is the only approximation
        Minv = np.linalg.inv(Mhat)
        n_x = 2 * n_e + self.n_f
        A = np.zeros((n_x, n_x))
        A[:n_e, n_e:2 * n_e] = np.eye(n_e)
        A[n_e:2 * n_e, :n_e] = -Minv @ K
        A[n_e:2 * n_e, n_e:2 * n_e] = -Minv @ D
        if self.n_f:
            A[2 * n_e:, :n_e] = filt[1]
            A[2 * n_e:, 2 * n_e:] = filt[0]
        B = np.zeros((n_x, n_e))
        B[n_e:2 * n_e] = Minv
        self.prop = foh_propagator(A, B, step)
        self.cho = scipy.linalg.cho_factor(K)
        w2, Phi = scipy.linalg.eigh(K, Mhat)  # the design model's modes, Phi^T Mhat Phi = I
        self.omega, self.Phi = np.sqrt(np.maximum(w2, 0.0)), Phi

    def propagate(self, force):
        """States (k, n_x) from rest under the forces (k, n_e) (or (k, n_e, m): m inputs at once)."""
        return _propagate(*self.prop, force, np.zeros((self.prop[0].shape[0],) + force.shape[2:]))


def _desired_motion(rig, model, lti, t, rho, rhod, rhodd, theta_r, *, C1, feedforward, kind, M_P):
    """The design plant's motion along a payload path (module docstring): q_ed, its rate, the amplifier states,
    the encoder angles and rates, the feedforward tau_hat_d, the fixed-point passes."""
    k = t.size
    C2 = 1.0 - C1
    _, J_r = model.rigid_arm_poses(theta_r)  # (k, 2, 3, 3)
    Jinv_r = np.linalg.inv(J_r)
    theta_dot_r = np.concatenate([np.einsum("kij,kj->ki", Jinv_r[:, 0], rhod),
                                  np.einsum("kij,kj->ki", Jinv_r[:, 1], rhod)], axis=1)
    if feedforward == "paper":
        Ms = Cs = None
        tau_base = rhodd * M_P
    else:
        Ms, Cs = model.mass_and_coriolis_along(theta_r, rho, rhod)  # (k, 3, 3): M_rhorho (39), C_rho (45)
        tau_base = np.einsum("kij,kj->ki", Ms, rhodd) + np.einsum("kij,kj->ki", Cs, rhod)
    n_e = rig.n_e
    if n_e:
        tips = tip_maps(rig)
        maps = [flexible_modes_maps(rig, th, tips) for th in theta_r]
        G = np.array([m[0] for m in maps])  # (k, n_e, 6)
        H = np.array([m[1] for m in maps])  # (k, 6, n_e)
    else:
        G = np.zeros((k, 0, 6))
        H = np.zeros((k, 6, 0))

    def drive(q):
        """tau_hat_d (k, 3) and the elastic force G tau (k, n_e) at the elastic motion q (k, n_e)."""
        theta = theta_r - np.einsum("kij,kj->ki", H, q)
        J = model.rigid_arm_poses(theta)[1] if n_e else J_r
        if feedforward == "flexible":
            W = C1 * np.einsum("kji,klj->kil", Jinv_r[:, 0], J[:, 0]) + C2 * np.einsum("kji,klj->kil", Jinv_r[:, 1],
                                                                                          J[:, 1])
            tau_hat = np.linalg.solve(W, tau_base[..., None])[..., 0]
        else:
            tau_hat = tau_base
        tau = np.einsum("kij,kj->ki", load_sharing_map(J, C1), tau_hat)  # eq. (28)
        return tau_hat, np.einsum("kij,kj->ki", G, tau)

    q = np.zeros((k, n_e))
    qd = np.zeros((k, n_e))
    z = np.zeros((k, 0))
    passes = 0
    if n_e:
        scale = 0.0
        for passes in range(1, MAX_PASSES + 1):
            _, force = drive(q)
            if kind == "dynamic":
                x = lti.propagate(force)
                q_new, qd, z = x[:, :n_e], x[:, n_e:2 * n_e], x[:, 2 * n_e:]
            else:
                q_new = scipy.linalg.cho_solve(lti.cho, force.T).T
            change = np.max(np.abs(q_new - q))
            q = q_new
            scale = max(scale, np.max(np.abs(q)))
            if change <= PASS_TOL * max(scale, 1e-300):
                break
        else:
            raise ValueError(f"the elastic motion of eq. (47) did not settle in {MAX_PASSES} passes "
                             f"(last change {change:.3g} of {scale:.3g})")
        if kind == "static":
            qd = CubicSpline(t, q, axis=0)(t, 1)
    tau_hat, _ = drive(q)
    return {"q": q, "qd": qd, "z": z, "theta": theta_r - np.einsum("kij,kj->ki", H, q),
            "theta_dot": theta_dot_r - np.einsum("kij,kj->ki", H, qd), "tau_hat": tau_hat, "passes": passes,
            "G": G, "J_r": J_r, "M": Ms, "C": Cs}


def _gauge_filter(rig: Rig):
    """(A_f, B_f) of the gauge amplifiers (dz/dt = A_f z + B_f q_e; the strain is z[:6]), or None without them."""
    sensors = rig.params.sensors
    if sensors.gauge_filter_cutoff is None:
        return None
    return gauge_filter_matrices(gauge_strain_matrix(rig, sensors), sensors.gauge_filter_cutoff,
                                 sensors.gauge_filter_order, sensors.gauge_filter_damping)


def _bumps(t, centres, half_width):
    """Values and first two time derivatives (k, m) of the bumps (1 - u^2)^3, u = (t - c) / w, zero for |u| > 1
    (the value and both derivatives vanish at |u| = 1)."""
    u = (t[:, None] - centres[None, :]) / half_width
    inside = np.abs(u) < 1.0
    v = np.where(inside, 1.0 - u * u, 0.0)
    b = v**3
    db = np.where(inside, -6.0 * u * v * v, 0.0) / half_width
    ddb = np.where(inside, -6.0 * v * v + 24.0 * u * u * v, 0.0) / half_width**2
    return b, db, ddb


def _corrected_path(rig, path, delta, ddelta, dddelta):
    """(rho, rhodot, rhoddot, theta_r) of the path plus a correction with its two rates, (k, 3) each; the rigid
    inverse kinematics redone where the correction is not zero, continuous with the path's angles."""
    from drake_flexloop.model.kinematics import rigid_inverse_kinematics
    from drake_flexloop.model.scalar_math import wrap_angle

    rho0, rhod0, rhodd0, theta0 = path
    rho = rho0 + delta
    theta = theta0.copy()
    for i in np.flatnonzero(np.any(delta != 0.0, axis=1)):
        theta[i] = theta0[i] + wrap_angle(rigid_inverse_kinematics(rig, rho[i]) - theta0[i])
    return rho, rhod0 + ddelta, rhodd0 + dddelta, theta


def _settled_path(rig, plan, lti, t, path, end, C1):
    """The path plus the least correction that leaves the design model's modes below SETTLE_CUTOFF_HZ at rest
    at ``end`` (module docstring, "settled"), and the plan along it."""
    k = t.size
    i_end = min(int(np.searchsorted(t, end - 1e-9)), k - 1)
    keep = lti.omega < 2.0 * math.pi * SETTLE_CUTOFF_HZ
    modal = lti.Phi[:, keep].T @ lti.Mhat  # eta = Phi^T Mhat q
    w_keep = lti.omega[keep]
    n_e = lti.n_e

    def residual(m):
        return np.concatenate([w_keep * (modal @ m["q"][i_end]), modal @ m["qd"][i_end]])

    start = max(0.0, end - SETTLE_TIME_S - SETTLE_LEAD_S)
    hw = SETTLE_BUMP_HALF_WIDTH_S
    centres = np.arange(start + hw, end - hw + 1e-9, hw / 2.0)
    b, db, ddb = _bumps(t, centres, hw)  # (k, m)
    n_b = centres.size
    m0 = plan(*path)
    r = residual(m0)
    r0 = float(np.linalg.norm(r))
    if r0 == 0.0:
        return path, m0
    # the linear map from the bump weights to the terminal modal state: force = G L(theta_r) (M delta'' + C delta')
    share = load_sharing_map(m0["J_r"], C1)  # (k, 6, 3): eq. (28) at the rigid configuration
    Ms, Cs = m0["M"], m0["C"]  # the task-space model along the path, from the plan
    A = np.empty((r.size, 3 * n_b))
    for c in range(3):
        tau_hat = Ms[:, :, c, None] * ddb[:, None, :] + Cs[:, :, c, None] * db[:, None, :]  # (k, 3, n_b)
        force = np.einsum("kij,kjl,klm->kim", m0["G"], share, tau_hat)
        x = lti.propagate(force)[i_end]  # (n_x, n_b)
        A[:, c * n_b:(c + 1) * n_b] = np.vstack([w_keep[:, None] * (modal @ x[:n_e]), modal @ x[n_e:2 * n_e]])
    # the least correction: min int |delta_xy|^2 + (l delta_phi)^2 dt subject to the terminal state
    gram = (b.T @ b) * (t[1] - t[0])
    weight = np.array([1.0, 1.0, SETTLE_PHI_LENGTH_M**2])
    Qinv = np.kron(np.diag(1.0 / weight), np.linalg.inv(gram + 1e-12 * np.trace(gram) / n_b * np.eye(n_b)))
    step = Qinv @ A.T @ np.linalg.pinv(A @ Qinv @ A.T)
    coef = np.zeros(3 * n_b)
    cur = path
    for _ in range(SETTLE_ITERATIONS):
        coef = coef - step @ r
        C3 = coef.reshape(3, n_b)
        cur = _corrected_path(rig, path, b @ C3.T, db @ C3.T, ddb @ C3.T)
        m = plan(*cur)
        r = residual(m)
        if np.linalg.norm(r) <= SETTLE_TOL * r0:
            break
    else:
        raise ValueError(f"the settling correction did not bring the modes to rest: the terminal modal state is "
                         f"{np.linalg.norm(r) / r0:.3g} of the uncorrected one after {SETTLE_ITERATIONS} steps")
    return cur, m
