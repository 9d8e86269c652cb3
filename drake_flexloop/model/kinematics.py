"""Kinematics of the two-arm closed loop: FK, IK, Jacobians, loop closure.

Implements the forward kinematics maps ``rho = F_1(theta_1, q_1e) =
F_2(theta_2, q_2e)`` (Section 2 of the paper), the arm Jacobians
``J_1theta, J_1e, J_2theta, J_2e`` of eq. (6), the loop-closure constraint
``F_1 - F_2 = 0`` with its Jacobian ``J_c = [J_1theta, -J_2theta, J_1e,
-J_2e]`` of eq. (14) (equivalent to eq. (1)), the rigid inverse kinematics
of each arm, and the mu-tip pose of eq. (9).

Angles (docs/model.md section 2): ``beta_1 = theta_1``, ``beta_{n+1} = beta_n +
v_n'(l) + theta_{n+1}``; ``phi = beta_3 - pi``; closure asks ``beta_6 = 0``
and joint 6 at its ground position. Arm 2 is listed from the payload to the
ground, so ``F_2`` walks backwards from joint 6.

All functions accept float arrays; the chain functions also accept numpy
object arrays of ``pydrake`` AutoDiffXd (no ``np.linalg`` is used there).
Units: m, rad, m/s, rad/s.

One source: eq. (6) on the cut chain at a deformed configuration (poses,
Jacobians over the padded coordinates, biases Jdot qdot, closure residual) is
the kernel ``dynamics_kernel._cut_chain_arms``, which the truth plant's
eq. (2) calls too; :func:`arm_kinematics`, :func:`closure_residual`,
:func:`constraint_jacobian`, :func:`constraint_bias` and :func:`close_loop`
apply it (compiled for floats, generic for AutoDiffXd). From the link tips,
the arm kernels of :mod:`~drake_flexloop.model.kinematics_kernel`
(:func:`arm_jacobians`, :func:`arm2_pose_from_tips`, :func:`arm1_pose_rigid`).
:func:`chain_state` is a numpy position walk for drawing and tests only.
"""

from __future__ import annotations

from typing import NamedTuple

import math
import weakref

import numpy as np

from drake_flexloop.model.dynamics_kernel import _cut_chain_arms
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.kinematics_kernel import (ARM_STRIDE, IK_OK, IK_SINGULAR, IK_UNREACHABLE, N_ARMS,
                                                    SINGULAR_SIN_TOL, _arm1_pose_rigid_into,
                                                    _arm2_pose_from_tips_into, arm_geometry, arm_ik_into,
                                                    arm_poses_from_tips_into, arm_table, rigid_ik_beta,
                                                    theta_from_beta_into, tip_geometry, tip_maps)
from drake_flexloop.model.rig import PAYLOAD, Rig
from drake_flexloop.model.scalar_math import cos as _cos
from drake_flexloop.model.scalar_math import sin as _sin
from drake_flexloop.model.scalar_math import wrap_angle  # noqa: F401  (re-exported)

__all__ = [
    "checked_coordinates",
    "UnreachablePoseError",
    "SingularConfigurationError",
    "ChainState",
    "chain_state",
    "tip_frame_vectors",
    "ArmKinematics",
    "arm_kinematics",
    "payload_pose",
    "payload_pose_arm2",
    "arm_jacobians",
    "closure_residual",
    "constraint_jacobian",
    "constraint_bias",
    "rigid_inverse_kinematics",
    "rigid_ik_absolute",
    "SINGULAR_SIN_TOL",
    "rigid_forward_kinematics",
    "joint_positions",
    "close_loop",
    "body_polylines",
    "check_jacobian_invertible",
    "arm2_pose_from_tips",
    "arm1_pose_rigid",
    "rigid_arm_jacobians",
]

class UnreachablePoseError(ValueError):
    """A payload pose that an arm cannot reach."""


class SingularConfigurationError(ValueError):
    """A configuration where an arm Jacobian J_itheta is singular (straight or folded arm)."""


def _rot(beta):
    """Rotation matrices R(beta) of shape (..., 2, 2) for any scalar type."""
    c = _cos(beta)
    s = _sin(beta)
    R = np.empty(np.shape(beta) + (2, 2), dtype=object if np.asarray(c).dtype == object else float)
    R[..., 0, 0] = c
    R[..., 0, 1] = -s
    R[..., 1, 0] = s
    R[..., 1, 1] = c
    return R


def _padded_elastic(rig: Rig, q):
    """Elastic coordinates as a (5, N) array with a zero row for the payload."""
    q = np.asarray(q)
    Q = np.zeros((5, rig.N), dtype=q.dtype)
    if rig.N:
        Q[[0, 1, 3, 4]] = q[6:].reshape(4, rig.N)
    return Q


def tip_frame_vectors(rig: Rig, Q, s):
    """Body-frame position (5, 2) of the point at distance ``s[b]`` along each body's tip frame, m.

    ``r_b = (l_r + l_L + s cos v', v + s sin v')`` with ``v = psi(l).q_b``,
    ``v' = psi'(l).q_b`` (docs/model.md section 4: the stator translates with v(l) and
    rotates with v'(l)); ``Q`` (5, N) the elastic coordinates per body. For drawing and tests.
    """
    v = (Q * rig.psi_tip).sum(axis=-1)
    vp = (Q * rig.dpsi_tip).sum(axis=-1)
    return np.stack([rig.tip_x + s * _cos(vp), v + s * _sin(vp)], axis=-1)


class ChainState(NamedTuple):
    """Positions along the open chain cut at joint 6 (ground -> joint 1 -> B5), for drawing and tests.

    Attributes (padded coordinates, see :mod:`drake_flexloop.model.rig`)
    ----------
    q_pad : (n_pad,) coordinates
    Q : (5, N) elastic coordinates per body (payload row zero)
    beta : (5,) absolute body angles, rad
    R : (5, 2, 2) body rotations
    p : (6, 2) positions of joints 1..6 reached through the chain, m
    """

    q_pad: np.ndarray
    Q: np.ndarray
    beta: np.ndarray
    R: np.ndarray
    p: np.ndarray


def chain_state(rig: Rig, q) -> ChainState:
    """Joint positions of the cut chain at q by a numpy walk ``p_{b+1} = p_b + R(beta_b) d_b`` (eq. 6's
    positions; m, rad), floats or AutoDiffXd.

    For drawing (:func:`body_polylines`, :func:`joint_positions`, ``plots.animation``) and for tests, as a
    position walk independent of the kernel: the payload poses, Jacobians and biases of the production paths
    are :func:`arm_kinematics` (the kernel ``dynamics_kernel._cut_chain_arms``).
    """
    q = np.asarray(q)
    if q.shape != (rig.n,):
        raise ValueError(f"q must have shape ({rig.n},) for N = {rig.N} modes per link, got {q.shape}")
    q_pad = rig.pad(q)
    Q = _padded_elastic(rig, q)
    beta = rig.A @ q_pad
    R = _rot(beta)
    d = tip_frame_vectors(rig, Q, rig.stator_length)
    D = (R @ d[..., None])[..., 0]
    p = np.zeros((6, 2), dtype=D.dtype)
    p[0] = rig.joint1_position
    p[1:] = rig.joint1_position + np.cumsum(D, axis=0)
    return ChainState(q_pad, Q, beta, R, p)


class ArmKinematics(NamedTuple):
    """Payload pose through each arm, with Jacobians (padded) and biases.

    rho1, rho2 : (3,) F_1(theta_1, q_1e) and F_2(theta_2, q_2e), [x, y, phi]
    g : (3,) closure residual F_1 - F_2, angle wrapped (m, m, rad)
    J1, J2 : (3, n_pad) their Jacobians with respect to q_pad
    a1, a2 : (3,) or None, Jdot qdot of each
    """

    rho1: np.ndarray
    rho2: np.ndarray
    g: np.ndarray
    J1: np.ndarray
    J2: np.ndarray
    a1: np.ndarray | None
    a2: np.ndarray | None


def _chain_arguments(rig: Rig) -> tuple:
    """The rig's parameters of ``dynamics_kernel._cut_chain_arms``, made once per rig."""
    t = _CHAIN_ARGS.get(rig)
    if t is None:
        c = np.ascontiguousarray
        t = _CHAIN_ARGS[rig] = (
            int(rig.N), c(rig.tip_x, dtype=float), c(rig.stator_length, dtype=float), c(rig.psi_tip, dtype=float),
            c(rig.dpsi_tip, dtype=float), c(rig.A, dtype=float), c(rig.A_back, dtype=float),
            np.asarray(rig.joint1_position, dtype=float), np.asarray(rig.joint6_position, dtype=float),
            float(rig.payload_com), float(rig.payload_length))
    return t


_CHAIN_ARGS: "weakref.WeakKeyDictionary[Rig, tuple]" = weakref.WeakKeyDictionary()


def checked_coordinates(rig: Rig, q, qdot=None):
    """``q`` and ``qdot`` (zeros when absent) as arrays of shape (n,) = (6 + 4N,), or ValueError naming the one
    of another shape (rad, m per unit modal coordinate, and their rates)."""
    q = np.asarray(q)
    if q.shape != (rig.n,):
        raise ValueError(f"q must have shape ({rig.n},) for N = {rig.N} modes per link, got {q.shape}")
    qd = np.zeros(rig.n) if qdot is None else np.asarray(qdot)
    if qd.shape != (rig.n,):
        raise ValueError(f"qdot must have shape ({rig.n},), got {qd.shape}")
    return q, qd


def arm_kinematics(rig: Rig, q, qdot=None) -> ArmKinematics:
    """F_1 (forward from joint 1) and F_2 (backward from joint 6) of eq. (6) at a deformed q, with their
    Jacobians over the padded coordinates, biases Jdot qdot (None without qdot) and the closure residual.

    ``rho`` locates the payload mass centre; ``phi = beta_3 - pi`` wrapped to (-pi, pi] (m, m, rad). The kernel
    :func:`~drake_flexloop.model.dynamics_kernel._cut_chain_arms`, which the truth plant's eq. (2)
    (``dynamics_kernel._assemble``) calls: compiled for float arrays, its generic form for AutoDiffXd (object)
    arrays.
    """
    q, qd = checked_coordinates(rig, q, qdot)
    if q.dtype != object and qd.dtype != object:
        out = _cut_chain_arms(*_chain_arguments(rig), rig.pad(q.astype(float)), rig.pad(qd.astype(float)))
    else:
        out = generic(_cut_chain_arms)(*_chain_arguments(rig), rig.pad(q), rig.pad(qd))
    rho1, rho2, g, J1, J2, a1, a2 = out
    if qdot is None:
        a1 = a2 = None
    return ArmKinematics(rho1, rho2, g, J1, J2, a1, a2)


def payload_pose_arm2(rig: Rig, theta2, q2e=None):
    """F_2(theta_2, q_2e): payload pose [x, y, phi] (m, m, rad) through arm 2 (eq. 6)."""
    q = np.zeros(rig.n, dtype=np.asarray(theta2).dtype)
    q[3:6] = theta2
    if q2e is not None and rig.N:
        q[6 + 2 * rig.N:] = q2e
    return arm_kinematics(rig, q).rho2


def payload_pose(rig: Rig, q):
    """Payload pose rho = F_1(theta_1, q_1e), [x, y, phi] (m, m, rad)."""
    return arm_kinematics(rig, q).rho1


def arm_jacobians(rig: Rig, q):
    """J_1theta, J_1e, J_2theta, J_2e of eq. (6) at q, as a dict of (3, k) arrays.

    J_itheta is (3, 3) and J_ie is (3, 2N); rows are [x, y, phi]. A link enters F_i only through its tip
    deflection and slope, so ``J_ie = J_i,tip Psi_i``: the arm kernels
    (:func:`~drake_flexloop.model.kinematics_kernel.arm_poses_from_tips_into`, compiled for floats, its generic
    form for AutoDiffXd) at the tips ``Psi_i q_ie`` (:func:`~drake_flexloop.model.kinematics_kernel.tip_maps`).
    """
    q = np.asarray(q)
    if q.shape != (rig.n,):
        raise ValueError(f"q must have shape ({rig.n},) for N = {rig.N} modes per link, got {q.shape}")
    if q.dtype.kind in "iub":
        q = q.astype(float)
    floats = q.dtype == float
    dtype = float if floats else object
    Psi1, Psi2 = _tips(rig)
    ne2 = rig.n_e // 2
    tips = np.empty((N_ARMS, 4), dtype=dtype)
    tips[0] = Psi1 @ q[6:6 + ne2]
    tips[1] = Psi2 @ q[6 + ne2:]
    rho, Jt, Jtip = (np.empty((N_ARMS, 3), dtype=dtype), np.empty((N_ARMS, 3, 3), dtype=dtype),
                     np.empty((N_ARMS, 3, 4), dtype=dtype))
    fn = arm_poses_from_tips_into if floats else generic(arm_poses_from_tips_into)
    fn(np.ascontiguousarray(q[:6]) if floats else q[:6], tips, *_lengths(rig), rho, Jt, Jtip)
    return {"J_1theta": Jt[0], "J_1e": Jtip[0] @ Psi1, "J_2theta": Jt[1], "J_2e": Jtip[1] @ Psi2}


def _tips(rig: Rig):
    """:func:`~drake_flexloop.model.kinematics_kernel.tip_maps` of the rig, made once per rig."""
    t = _TIPS.get(rig)
    if t is None:
        t = _TIPS[rig] = tip_maps(rig)
    return t


def _lengths(rig: Rig):
    """:func:`~drake_flexloop.model.kinematics_kernel.tip_geometry` of the rig, made once per rig."""
    t = _LENGTHS.get(rig)
    if t is None:
        t = _LENGTHS[rig] = tip_geometry(rig)
    return t


_TIPS: "weakref.WeakKeyDictionary[Rig, tuple]" = weakref.WeakKeyDictionary()
_LENGTHS: "weakref.WeakKeyDictionary[Rig, tuple]" = weakref.WeakKeyDictionary()


def closure_residual(rig: Rig, q):
    """Loop-closure error g(q) = F_1 - F_2 (eq. 1 in the form of eq. 14), angle wrapped; m, m, rad.

    The residual of :func:`arm_kinematics` (the kernel ``dynamics_kernel._cut_chain_arms``); floats or
    AutoDiffXd."""
    return arm_kinematics(rig, q).g


def constraint_jacobian(rig: Rig, q):
    """J_c = [J_1theta, -J_2theta, J_1e, -J_2e] of eq. (14), shape (3, n): J1 - J2 of :func:`arm_kinematics`
    (the kernel ``dynamics_kernel._cut_chain_arms``) on the true coordinates."""
    ak = arm_kinematics(rig, q)
    return (ak.J1 - ak.J2)[:, rig.keep]


def constraint_bias(rig: Rig, q, qdot):
    """Jdot_c qdot, the velocity-product part of the constraint acceleration (eq. 11), (3,): a1 - a2 of
    :func:`arm_kinematics`."""
    ak = arm_kinematics(rig, q, qdot)
    return ak.a1 - ak.a2


def body_polylines(rig: Rig, q, n_link_points: int = 41):
    """World-frame polylines of the five bodies at q, for drawing (m).

    Each flexible body gives rotor root -> link root -> deflected link points
    -> link tip -> outboard joint (the stator is straight along the tip frame);
    the payload gives joint 3 -> joint 4. Returns a list of five (k, 2) arrays
    in body order B1, B2, B3, B4, B5.
    """
    q = np.asarray(q, dtype=float)
    cs = chain_state(rig, q)
    xi = np.linspace(0.0, 1.0, n_link_points)
    out = []
    flex_slot = {0: 0, 1: 1, 3: 2, 4: 3}
    for b in range(5):
        p, R = cs.p[b], cs.R[b]
        if b == PAYLOAD:
            pts = np.array([[0.0, 0.0], [rig.payload_length, 0.0]])
        else:
            bas = rig.bases[flex_slot[b]]
            x = xi * bas.length
            v = bas.values(x) @ cs.Q[b] if rig.N else np.zeros_like(x)
            link = np.column_stack([rig.rotor_length[b] + x, v])
            d = tip_frame_vectors(rig, cs.Q, rig.stator_length)
            pts = np.vstack([[0.0, 0.0], link, d[b]])
        out.append(p + pts @ R.T)
    return out


def close_loop(rig: Rig, q, qdot=None, *, tol: float = 1e-13, max_iter: int = 20):
    """Re-solve arm 2's joints so that the loop closes: F_2(theta_2, q_2e) = F_1(theta_1, q_1e).

    Newton iterations on theta_2 with J_2theta (eq. 6); theta_1 and q_e are
    kept. If ``qdot`` is given, thetadot_2 is set so that J_c qdot = 0:
    thetadot_2 = J_2theta^-1 (J_1theta thetadot_1 + J_1e qdot_1e - J_2e qdot_2e).
    Returns ``(q, qdot)`` (qdot None if not given).

    Raises SingularConfigurationError if J_2theta is singular, ValueError if
    the iteration does not converge (the deformation is too large to close).
    """
    q = np.array(q, dtype=float)
    for _ in range(max_iter):
        ak = arm_kinematics(rig, q)
        g = ak.g
        if np.max(np.abs(g)) < tol:
            break
        J2t = ak.J2[:, rig.keep][:, 3:6]
        check_jacobian_invertible(J2t, "J_2theta")
        q[3:6] += np.linalg.solve(J2t, g)
    else:
        raise ValueError(f"close_loop: closure residual {np.max(np.abs(g)):.3e} after {max_iter} iterations")
    if qdot is None:
        return q, None
    qdot = np.array(qdot, dtype=float)
    Jc = constraint_jacobian(rig, q)
    rest = Jc @ qdot - Jc[:, 3:6] @ qdot[3:6]
    qdot[3:6] = np.linalg.solve(-Jc[:, 3:6], rest)
    return q, qdot


def joint_positions(rig: Rig, q):
    """Positions of joints 1..6 reached through the chain from joint 1, (6, 2) in m.

    Joint 6's row is where the cut chain puts it; on the closed loop it equals
    the ground position.
    """
    return chain_state(rig, q).p


# ---------------------------------------------------------------------------
# Rigid inverse and forward kinematics
# ---------------------------------------------------------------------------

def _check_pose(rho):
    try:
        rho = np.asarray(rho, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rho must be [x, y, phi] numbers (m, m, rad), got {rho!r}") from exc
    if rho.shape != (3,):
        raise ValueError(f"rho must be [x, y, phi] (3 values, m, m, rad), got shape {rho.shape}")
    if not np.all(np.isfinite(rho)):
        raise ValueError(f"rho must be finite, got {rho.tolist()}")
    return rho


def _table(rig: Rig) -> np.ndarray:
    """:func:`~drake_flexloop.model.kinematics_kernel.arm_table` of the rig, made once per rig."""
    t = _TABLES.get(rig)
    if t is None:
        t = _TABLES[rig] = arm_table(rig)
    return t


_TABLES: "weakref.WeakKeyDictionary[Rig, np.ndarray]" = weakref.WeakKeyDictionary()


def _ik_failure(rig: Rig, rho) -> ValueError:
    """The error for a pose :func:`~drake_flexloop.model.kinematics_kernel.rigid_ik_beta` refuses: which arm,
    and why (its base-to-wrist distance against the reach, or its elbow's |sin|)."""
    kt = _table(rig)
    b3 = rho[2] + np.pi
    scratch = np.empty(3)
    for i in range(N_ARMS):
        status = arm_ik_into(kt, i, rho, np.cos(b3), np.sin(b3), scratch)
        arm = f"arm {i + 1}"
        L1, L2 = abs(kt[ARM_STRIDE * i + 2]), abs(kt[ARM_STRIDE * i + 3])
        if status == IK_UNREACHABLE:
            lo, hi = abs(L1 - L2), L1 + L2
            return UnreachablePoseError(
                f"payload pose rho = {np.round(rho, 6).tolist()} is unreachable for {arm}: "
                f"base-to-wrist distance {scratch[0]:.6f} m is outside [{lo:.6f}, {hi:.6f}] m")
        if status == IK_SINGULAR:
            return SingularConfigurationError(
                f"payload pose rho = {np.round(rho, 6).tolist()} puts {arm} straight or folded "
                f"(|sin(elbow)| = {scratch[0]:.2e} < {SINGULAR_SIN_TOL:g}): J_itheta is singular there")
    raise AssertionError("rigid_ik_beta refused a pose that each arm reaches")  # pragma: no cover


def rigid_ik_absolute(rig: Rig, rho) -> np.ndarray:
    """The rigid inverse kinematics as absolute angles (2, 3), rad: [arm 1: beta_1, beta_2, beta_3; arm 2:
    beta_5, beta_4, beta_3] with beta_3 = phi + pi (unwrapped), for a float payload pose rho = [x, y, phi]
    (m, m, rad). The kernel :func:`~drake_flexloop.model.kinematics_kernel.rigid_ik_beta` (compiled), with the
    errors of :func:`rigid_inverse_kinematics`."""
    rho = _check_pose(rho)
    beta = np.empty((2, 3))
    if rigid_ik_beta(_table(rig), rho, beta) != IK_OK:
        raise _ik_failure(rig, rho)
    return beta


def rigid_inverse_kinematics(rig: Rig, rho):
    """Rigid IK of both arms: theta (6,) in rad for a payload pose rho = [x, y, phi].

    Uses the rigid body lengths (joint to joint) and the elbow choices of the
    model file (docs/model.md section 2: "outward" puts arm 1's elbow on the x > 0 side of
    line joint1-joint3 and arm 2's on the x < -0.6 side of joint6-joint4).
    Angles are wrapped to (-pi, pi]. The kernels
    :func:`~drake_flexloop.model.kinematics_kernel.rigid_ik_beta` and
    :func:`~drake_flexloop.model.kinematics_kernel.theta_from_beta_into` (compiled; float poses).

    Raises
    ------
    UnreachablePoseError
        If an arm cannot reach the pose.
    SingularConfigurationError
        If an arm would be straight or folded (J_itheta singular).
    """
    beta = rigid_ik_absolute(rig, rho)
    theta = np.empty(6)
    theta_from_beta_into(beta, theta)
    return theta


def rigid_forward_kinematics(rig: Rig, theta):
    """F_1(theta_1, 0) and F_2(theta_2, 0): rigid payload poses through each arm, (3,) each."""
    theta = np.asarray(theta)
    q = np.zeros(rig.n, dtype=theta.dtype)
    q[:6] = theta
    ak = arm_kinematics(rig, q)
    return ak.rho1, ak.rho2


def check_jacobian_invertible(J, name: str, tol: float = 1e-8):
    """Raise SingularConfigurationError if the square Jacobian J is (near) singular."""
    s = np.linalg.svd(np.asarray(J, dtype=float), compute_uv=False)
    if not np.all(np.isfinite(s)) or s[-1] <= tol * max(s[0], 1e-300):
        raise SingularConfigurationError(
            f"{name} is singular at this configuration (singular values {s.tolist()})"
        )


def _geometry(rig: Rig) -> np.ndarray:
    """The arm lengths the kinematics kernels read (:func:`~drake_flexloop.model.kinematics_kernel.arm_geometry`),
    made once per rig."""
    g = _GEOMETRY.get(rig)
    if g is None:
        g = _GEOMETRY[rig] = arm_geometry(rig)
    return g


_GEOMETRY: "weakref.WeakKeyDictionary[Rig, np.ndarray]" = weakref.WeakKeyDictionary()


def arm2_pose_from_tips(rig: Rig, theta2, v_tip, vp_tip):
    """F_2 from the tip deflections and slopes of links 4 and 5, with Jacobians.

    ``F_2(theta_2, q_2e)`` (eq. 6) depends on a link's deflection only through
    its tip deflection ``v(l)`` and slope ``v'(l)``, because the stator is
    clamped to the link tip (docs/model.md section 4). Walking backwards from joint 6
    (``beta_6 = 0``)::

        beta_5 = -theta_6 - v_5',  beta_4 = beta_5 - theta_5 - v_4',
        beta_3 = beta_4 - theta_4,
        d_b = (l_r + l_L + l_s cos v_b', v_b + l_s sin v_b')   (b = 4, 5),
        (x, y) = j_6 - R(beta_5) d_5 - R(beta_4) d_4 - R(beta_3) (L_P - x_P, 0),
        phi = beta_3 - pi  (wrapped to (-pi, pi]).

    Any deflection profile (a cubic fit, assumed modes) gives the same pose
    as long as it has these tip values. The kernel
    ``kinematics_kernel._arm2_pose_from_tips_into`` evaluates it: compiled for
    floats, its generic form on numpy object arrays of AutoDiffXd.

    Parameters
    ----------
    rig : Rig
    theta2 : array_like, (3,)
        Joint angles theta_4, theta_5, theta_6, rad.
    v_tip : array_like, (2,)
        Tip deflections v_4(l_4), v_5(l_5), m.
    vp_tip : array_like, (2,)
        Tip slopes v_4'(l_4), v_5'(l_5), rad.

    Returns
    -------
    rho : (3,) payload pose [x, y, phi] (m, m, rad).
    J_theta : (3, 3) d rho / d theta_2 (J_2theta of eq. 6 at these tips).
    J_tip : (3, 4) d rho / d (v_4(l), v_5(l), v_4'(l), v_5'(l)), columns in
        that order (m/m, m/rad).
    """
    theta2 = np.asarray(theta2)
    v_tip = np.asarray(v_tip)
    vp_tip = np.asarray(vp_tip)
    for name, a, n in (("theta2", theta2, 3), ("v_tip", v_tip, 2), ("vp_tip", vp_tip, 2)):
        if a.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    theta2, v_tip, vp_tip = (a.astype(float) if a.dtype.kind in "iub" else a for a in (theta2, v_tip, vp_tip))
    floats = theta2.dtype == float and v_tip.dtype == float and vp_tip.dtype == float
    dtype = float if floats else object
    rho, J_theta, J_tip = np.empty(3, dtype=dtype), np.empty((3, 3), dtype=dtype), np.empty((3, 4), dtype=dtype)
    fn = _arm2_pose_from_tips_into if floats else generic(_arm2_pose_from_tips_into)
    fn(_geometry(rig), theta2[0], theta2[1], theta2[2], v_tip[0], v_tip[1], vp_tip[0], vp_tip[1], rho, J_theta, J_tip)
    return rho, J_theta, J_tip


def arm1_pose_rigid(rig: Rig, theta1):
    """F_1(theta_1, 0) and J_1theta(theta_1, 0) of eq. (6): rigid arm 1, (3,) and (3, 3).

    ``beta_1 = theta_1``, ``beta_2 = beta_1 + theta_2``, ``beta_3 = beta_2 +
    theta_3``; ``(x, y) = j_1 + L_1 e(beta_1) + L_2 e(beta_2) + x_P e(beta_3)``
    with the rigid body lengths L and ``e(b) = (cos b, sin b)``; ``phi =
    beta_3 - pi`` wrapped to (-pi, pi]. By the kernel
    ``kinematics_kernel._arm1_pose_rigid_into`` (compiled for floats, its
    generic form for AutoDiffXd object arrays); m, rad.
    """
    theta1 = np.asarray(theta1)
    if theta1.dtype.kind in "iub":
        theta1 = theta1.astype(float)
    if theta1.shape != (3,):
        raise ValueError(f"theta1 must have shape (3,), got {theta1.shape}")
    floats = theta1.dtype == float
    dtype = float if floats else object
    rho, J = np.empty(3, dtype=dtype), np.empty((3, 3), dtype=dtype)
    fn = _arm1_pose_rigid_into if floats else generic(_arm1_pose_rigid_into)
    fn(_geometry(rig), theta1[0], theta1[1], theta1[2], rho, J)
    return rho, J


def rigid_arm_jacobians(rig: Rig, theta):
    """J_1theta(theta_1, 0) and J_2theta(theta_2, 0) of eq. (6) at joint angles theta (6,), rad.

    The rigid arm Jacobians (links undeformed) that split the torques in the
    load sharing (28) and the controller (54): a (2, 3, 3) array
    ``[J_1theta, J_2theta]``, rows [x, y, phi]; floats or AutoDiffXd. From
    :func:`arm1_pose_rigid` and :func:`arm2_pose_from_tips` at zero tip
    deflection.
    """
    theta = np.asarray(theta)
    if theta.shape != (6,):
        raise ValueError(f"theta must have shape (6,), got {theta.shape}")
    zeros = np.zeros(2)
    _, J1 = arm1_pose_rigid(rig, theta[0:3])
    _, J2, _ = arm2_pose_from_tips(rig, theta[3:6], zeros, zeros)
    return np.stack([J1, J2])
